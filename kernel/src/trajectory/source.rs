//! The trajectory generator as the kernel's setpoint source (x_d, ẋ_d, ẍ_d
//! for the shared-force blending, design §5–6), in task space `[x, y, z, yaw]`.
//!
//! Planner constraint sets go to the generator as plans; a selected target
//! (seed 003 targets) becomes a one-constraint plan — full, at rest, at the
//! target after `approach_time`, stretched to the limits. The executive
//! steps it in the 200 Hz stage and samples it every tick.
//!
//! **Stop, then go.** A move to a target that no stretch makes feasible from
//! the state it starts in (the partner drove the robot faster than the
//! trajectory limits, or x_d cruises at a limit in another direction: the
//! state's own momentum already breaks them) is not refused: x_d brakes on
//! the time-optimal jerk-limited [stop](super::stop) from that state, and
//! the move starts from rest at the first 200 Hz step where every DoF is
//! at rest (design §6). x_d, ẋ_d and ẍ_d stay continuous through both
//! hand-overs.

use super::{Constraint, DofConstraint};
use super::{
    DofLimits, DofState, Generator, GeneratorConfig, LimitPolicy, Plan, PlanError, PlanEvent,
    StepReport,
};
use crate::config::{positive, ConfigError};
use crate::setpoint::Setpoint;
use crate::{TaskVector, AXES};
use tandem_hal::msg::{PlannerMessage, MAX_PLAN_CONSTRAINTS};

/// Parameters of the trajectory setpoint source (validated by
/// [`TrajectorySource::new`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct TrajectoryConfig {
    /// Limits per task axis (m, m/s, … ; rad for yaw).
    pub limits: [DofLimits; AXES],
    /// Largest constraint time of a plan, s.
    pub max_horizon: f64,
    /// Largest stretch factor of a plan that exceeds the limits.
    pub max_stretch: f64,
    /// Bisection iterations of the stretch.
    pub stretch_iterations: u32,
    /// Nominal time to reach a selected target, s (stretched to the limits).
    pub approach_time: f64,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        let lin = DofLimits {
            velocity: 0.25,
            acceleration: 1.0,
            jerk: 5.0,
        };
        let yaw = DofLimits {
            velocity: 0.5,
            acceleration: 2.0,
            jerk: 10.0,
        };
        TrajectoryConfig {
            limits: [lin, lin, lin, yaw],
            max_horizon: 30.0,
            max_stretch: 40.0,
            stretch_iterations: 30,
            approach_time: 0.5,
        }
    }
}

/// The generator in the kernel: 4 task axes, planner-message capacity.
pub type TaskGenerator = Generator<AXES, MAX_PLAN_CONSTRAINTS>;

/// The minimum-jerk setpoint source.
#[derive(Debug, Clone)]
pub struct TrajectorySource {
    generator: TaskGenerator,
    engaged: bool,
    goal: Option<TaskVector>,
    approach_time: f64,
    last: Option<StepReport>,
    /// A target staged on the engaged generator (its move is checked at the
    /// next step).
    staged_target: Option<TaskVector>,
    /// A target whose move starts once the stop in progress reaches rest.
    pending: Option<TaskVector>,
    /// Brake at the next step (from x_d's own state there).
    brake: bool,
}

fn states(sp: &Setpoint) -> [DofState; AXES] {
    let mut out = [DofState::default(); AXES];
    for (i, o) in out.iter_mut().enumerate() {
        let g = |v: &TaskVector| v.get(i).copied().unwrap_or(0.0);
        *o = DofState {
            position: g(&sp.position),
            velocity: g(&sp.velocity),
            acceleration: g(&sp.acceleration),
        };
    }
    out
}

impl TrajectorySource {
    /// Validate `cfg` and build an idle source.
    pub fn new(cfg: &TrajectoryConfig) -> Result<Self, ConfigError> {
        positive("trajectory.approach_time", cfg.approach_time)?;
        let gcfg = GeneratorConfig::new(
            cfg.max_horizon,
            cfg.limits,
            LimitPolicy::Stretch {
                max_iterations: cfg.stretch_iterations,
                max_factor: cfg.max_stretch,
            },
        )?;
        Ok(TrajectorySource {
            generator: Generator::new(gcfg, [DofState::default(); AXES]),
            engaged: false,
            goal: None,
            approach_time: cfg.approach_time,
            last: None,
            staged_target: None,
            pending: None,
            brake: false,
        })
    }

    /// Start from `from` if idle: `from` is the state `at` s after the
    /// generator's last 200 Hz step instant (negative when it precedes it).
    /// True when the source was idle (and now starts exactly at `from`); an
    /// engaged source continues from its own state, so x_d stays
    /// continuous.
    fn engage(&mut self, from: &Setpoint, at: f64) -> bool {
        if self.engaged {
            return false;
        }
        self.generator.reset_at(states(from), at);
        self.engaged = true;
        true
    }

    /// Apply `plan` now from `from` at `at` when the source was idle (the
    /// trajectory starts exactly at `from`, its times relative to that
    /// instant), else stage it for the next step (times relative to it).
    fn start_or_stage(
        &mut self,
        plan: Plan<AXES, MAX_PLAN_CONSTRAINTS>,
        from: &Setpoint,
        at: f64,
    ) -> Result<(), PlanError> {
        if self.engage(from, at) {
            match self.generator.apply_at(plan, at) {
                PlanEvent::Rejected(e) => {
                    self.engaged = false;
                    Err(e)
                }
                event => {
                    self.last = Some(StepReport {
                        plan: event,
                        motion: self.generator.motion(),
                    });
                    Ok(())
                }
            }
        } else {
            self.generator.set_plan(plan)
        }
    }

    /// The one-constraint plan of a move to `target` (at rest there after
    /// `approach_time`, stretched by the generator when needed).
    fn target_plan(
        &self,
        target: &TaskVector,
    ) -> Result<Plan<AXES, MAX_PLAN_CONSTRAINTS>, PlanError> {
        Plan::new(&[Constraint::full(
            self.approach_time,
            target.map(DofState::at),
        )])
    }

    /// Move to `target` and stop there. `from` is the commanded state, `at`
    /// s after the last 200 Hz step instant (negative when before it): an
    /// idle source starts exactly there and now; an engaged one re-plans at
    /// its next step. A move the limits refuse from a moving state is made
    /// stop-then-go (the module's doc). False (and nothing changes) for a
    /// non-finite target or a plan refused for another reason.
    pub fn set_target(&mut self, target: TaskVector, from: &Setpoint, at: f64) -> bool {
        if !target.iter().all(|v| v.is_finite()) {
            return false;
        }
        let Ok(plan) = self.target_plan(&target) else {
            return false;
        };
        let was_engaged = self.engaged;
        match self.start_or_stage(plan, from, at) {
            Ok(()) => {
                self.goal = Some(target);
                self.pending = None;
                self.staged_target = was_engaged.then_some(target);
                true
            }
            Err(PlanError::LimitExceeded { .. }) if !was_engaged => {
                // Idle, and `from` moves too fast for any stretch of the
                // move: brake from exactly there, go once at rest.
                self.engage(from, at);
                self.goal = Some(target);
                self.pending = Some(target);
                self.staged_target = None;
                true
            }
            Err(_) => false,
        }
    }

    /// Bring x_d to rest from the commanded state `from` (at `at`, as in
    /// [`set_target`](Self::set_target)) on the time-optimal jerk-limited
    /// stop, and hold where it ends: what "hold where the robot is" means
    /// for a robot in motion. An engaged source restarts from `from`.
    pub fn stop_from(&mut self, from: &Setpoint, at: f64) {
        self.clear();
        self.engage(from, at);
        let rest = self.generator.sample(self.generator.time_to_rest());
        let mut goal = from.position;
        for (g, d) in goal.iter_mut().zip(rest.iter()) {
            *g = d.position;
        }
        self.goal = Some(goal);
    }

    /// Bring x_d to rest from its own state at the next step (on the
    /// time-optimal jerk-limited stop, so x_d, ẋ_d and ẍ_d stay continuous)
    /// and hold there: for a task with no winner. Nothing when idle.
    pub fn brake(&mut self) {
        if self.engaged {
            self.brake = true;
            self.pending = None;
            self.staged_target = None;
        }
    }

    /// The target whose move waits for the stop in progress (stop, then go).
    pub fn pending_target(&self) -> Option<TaskVector> {
        self.pending
    }

    /// Apply (idle source, from `from` at `at` as in
    /// [`set_target`](Self::set_target)) or stage the constraint set of a
    /// planner message (layout 1 or 2; layout 3, an orientation plan, is
    /// [`PlanError::LayoutDisabled`] here). `Ok(false)` when it carries none. The goal becomes
    /// the last constrained position per axis (axes the plan leaves free
    /// keep the current goal or `from`).
    pub fn set_plan_message(
        &mut self,
        msg: &PlannerMessage,
        from: &Setpoint,
        at: f64,
    ) -> Result<bool, PlanError> {
        if msg.layout == tandem_hal::msg::plan_layout::ORIENTATION {
            // the orientation stage's (design §14), not the task space's
            return Err(PlanError::LayoutDisabled { code: msg.layout });
        }
        let Some(plan) = Plan::<AXES, MAX_PLAN_CONSTRAINTS>::from_message(msg)? else {
            return Ok(false);
        };
        self.start_or_stage(plan, from, at)?;
        self.pending = None;
        self.staged_target = None;
        let mut goal = self.goal.unwrap_or(from.position);
        for c in plan.constraints() {
            for (g, d) in goal.iter_mut().zip(c.dofs.iter()) {
                match d {
                    DofConstraint::Partial { position } => *g = *position,
                    DofConstraint::Full(s) => *g = s.position,
                    DofConstraint::Free => {}
                }
            }
        }
        self.goal = Some(goal);
        Ok(true)
    }

    /// Stop providing a setpoint.
    pub fn clear(&mut self) {
        self.engaged = false;
        self.goal = None;
        self.pending = None;
        self.staged_target = None;
        self.brake = false;
    }

    /// Where the current plan ends (for target-reached checks), if engaged.
    pub fn target(&self) -> Option<TaskVector> {
        if self.engaged {
            self.goal
        } else {
            None
        }
    }

    /// The 200 Hz update (nothing when idle). A staged target move the
    /// limits refuse from the generator's own state turns into stop, then
    /// go (its report then shows no plan event); a pending move starts at
    /// the step where x_d is at rest, and its report shows how it was
    /// applied.
    pub fn step(&mut self) -> Option<StepReport> {
        if !self.engaged {
            return None;
        }
        let mut r = self.generator.step();
        if core::mem::take(&mut self.brake) {
            let now = self.generator.sample(0.0);
            self.generator.reset_at(now, 0.0);
            let rest = self.generator.sample(self.generator.time_to_rest());
            let mut goal = self.goal.unwrap_or_default();
            for (g, d) in goal.iter_mut().zip(rest.iter()) {
                *g = d.position;
            }
            self.goal = Some(goal);
            r = StepReport {
                plan: PlanEvent::None,
                motion: self.generator.motion(),
            };
        }
        if let Some(target) = self.staged_target.take() {
            if let PlanEvent::Rejected(PlanError::LimitExceeded { .. }) = r.plan {
                // Brake from x_d's own state at this step instant.
                let now = self.generator.sample(0.0);
                self.generator.reset_at(now, 0.0);
                self.pending = Some(target);
                r = StepReport {
                    plan: PlanEvent::None,
                    motion: self.generator.motion(),
                };
            }
        }
        if let Some(target) = self.pending {
            if self.generator.time_to_rest() <= 0.0 {
                self.pending = None;
                let event = match self.target_plan(&target) {
                    Ok(plan) => self.generator.apply_at(plan, 0.0),
                    Err(e) => PlanEvent::Rejected(e),
                };
                r = StepReport {
                    plan: event,
                    motion: self.generator.motion(),
                };
            }
        }
        self.last = Some(r);
        Some(r)
    }

    /// The desired state `dt` s after the last step, `None` when idle.
    pub fn sample(&self, dt: f64) -> Option<Setpoint> {
        if !self.engaged {
            return None;
        }
        let s = self.generator.sample(dt);
        let mut sp = Setpoint::default();
        for (i, d) in s.iter().enumerate() {
            if let (Some(p), Some(v), Some(a)) = (
                sp.position.get_mut(i),
                sp.velocity.get_mut(i),
                sp.acceleration.get_mut(i),
            ) {
                *p = d.position;
                *v = d.velocity;
                *a = d.acceleration;
            }
        }
        Some(sp)
    }

    /// The report of the last step.
    pub fn last_report(&self) -> Option<StepReport> {
        self.last
    }

    /// The generator.
    pub fn generator(&self) -> &TaskGenerator {
        &self.generator
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = crate::TICK_PERIOD_S;

    /// Every 1 kHz sample of a run, checked as it comes: x_d, ẋ_d, ẍ_d
    /// between consecutive samples move no more than one tick at the jerk
    /// limit (plus the state's own motion) allows; and after the first
    /// sample at rest, every limit holds.
    struct Track {
        limits: DofLimits,
        last: Option<Setpoint>,
        rested: bool,
        peak_before_rest: [f64; 3],
        rejected: bool,
    }

    impl Track {
        fn new(limits: DofLimits) -> Self {
            Track {
                limits,
                last: None,
                rested: false,
                peak_before_rest: [0.0; 3],
                rejected: false,
            }
        }

        fn push(&mut self, b: Setpoint) {
            let l = self.limits;
            if let Some(a) = self.last {
                for i in 0..3 {
                    let dv = (b.velocity[i] - a.velocity[i]).abs();
                    let da = (b.acceleration[i] - a.acceleration[i]).abs();
                    let dx = (b.position[i] - a.position[i]).abs();
                    assert!(da <= l.jerk * DT * 1.0001 + 1e-12, "ẍ jumps by {da}");
                    assert!(dv <= a.acceleration[i].abs() * DT + l.jerk * DT * DT + 1e-9);
                    assert!(
                        dx <= a.velocity[i].abs() * DT + a.acceleration[i].abs() * DT * DT + 1e-9
                    );
                }
            }
            if b.velocity[..3].iter().all(|v| v.abs() < 1e-12) {
                self.rested = true;
            }
            for i in 0..3 {
                if self.rested {
                    assert!(b.velocity[i].abs() <= l.velocity * (1.0 + 1e-6));
                    assert!(b.acceleration[i].abs() <= l.acceleration * (1.0 + 1e-6));
                } else {
                    self.peak_before_rest[i] = self.peak_before_rest[i].max(b.velocity[i].abs());
                }
            }
            self.last = Some(b);
        }

        /// Step `src` through `stages` 200 Hz stages, sampling every tick.
        fn run(&mut self, src: &mut TrajectorySource, stages: usize) -> Setpoint {
            for _ in 0..stages {
                if let Some(r) = src.step() {
                    self.rejected |= matches!(r.plan, PlanEvent::Rejected(_));
                }
                for k in 0..5 {
                    self.push(src.sample(k as f64 * DT).unwrap());
                }
            }
            self.last.unwrap()
        }
    }

    fn moving(v: [f64; 3]) -> Setpoint {
        let mut sp = Setpoint::default();
        sp.velocity[..3].copy_from_slice(&v);
        sp
    }

    #[test]
    fn a_move_from_a_state_beyond_the_limits_is_stop_then_go() {
        let cfg = TrajectoryConfig::default();
        let mut src = TrajectorySource::new(&cfg).unwrap();
        // Dragged at 0.4 m/s along y (limit 0.25): no stretch of a move to
        // a target behind can hold the limits from here.
        let from = moving([0.0, 0.4, 0.0]);
        let target = [0.2, -0.1, 0.0, 0.0];
        let mut probe = TrajectorySource::new(&cfg).unwrap();
        let plan = probe.target_plan(&target).unwrap();
        let refused = probe.start_or_stage(plan, &from, 0.0);
        assert!(
            matches!(refused, Err(PlanError::LimitExceeded { .. })),
            "{refused:?}"
        );
        assert!(src.set_target(target, &from, 0.0));
        assert_eq!(src.pending_target(), Some(target));
        assert_eq!(src.target(), Some(target));
        // It starts exactly at `from` and brakes first.
        assert_eq!(src.sample(0.0).unwrap().velocity, from.velocity);
        let mut t = Track::new(cfg.limits[0]);
        for k in 0..5 {
            t.push(src.sample(k as f64 * DT).unwrap());
        }
        let end = t.run(&mut src, 2000);
        assert!(!t.rejected);
        assert!(t.rested);
        assert_eq!(src.pending_target(), None);
        // |ẏ| never rose above where it started; x did not move before rest.
        assert!(t.peak_before_rest[1] <= 0.4 + 1e-12 && t.peak_before_rest[0] < 1e-12);
        for (p, g) in end.position.iter().zip(target.iter()).take(3) {
            assert!((p - g).abs() < 1e-9, "{:?}", end.position);
        }
    }

    #[test]
    fn a_staged_move_the_limits_refuse_brakes_and_then_goes() {
        let cfg = TrajectoryConfig::default();
        let mut src = TrajectorySource::new(&cfg).unwrap();
        // Engaged from 0.4 m/s (over the limit): braking toward A.
        assert!(src.set_target([0.0, -0.2, 0.0, 0.0], &moving([0.0, 0.4, 0.0]), 0.0));
        let mut t = Track::new(cfg.limits[0]);
        for k in 0..5 {
            t.push(src.sample(k as f64 * DT).unwrap());
        }
        let braking = t.run(&mut src, 10);
        assert!(braking.velocity[1] > 0.25, "still over the limit");
        // A new target while braking: the generator refuses the staged
        // move from its own state (over the limit) ...
        let target = [0.3, 0.1, 0.0, 0.0];
        let mut probe = src.clone();
        assert!(probe.set_target(target, &braking, 4.0 * DT));
        probe.staged_target = None;
        assert!(matches!(
            probe.step().unwrap().plan,
            PlanEvent::Rejected(PlanError::LimitExceeded { .. })
        ));
        // ... and the source makes it stop, then go.
        assert!(src.set_target(target, &braking, 4.0 * DT));
        let end = t.run(&mut src, 3000);
        assert!(!t.rejected, "the refused move became stop, then go");
        assert!(t.rested);
        assert_eq!(src.pending_target(), None);
        for (p, g) in end.position.iter().zip(target.iter()).take(3) {
            assert!((p - g).abs() < 1e-9, "{:?}", end.position);
        }
    }

    #[test]
    fn brake_comes_to_rest_continuously_and_holds() {
        let cfg = TrajectoryConfig::default();
        let mut src = TrajectorySource::new(&cfg).unwrap();
        assert!(src.set_target([0.5, 0.3, 0.0, 0.0], &Setpoint::default(), 0.0));
        let mut t = Track::new(cfg.limits[0]);
        t.run(&mut src, 150);
        src.brake();
        let end = t.run(&mut src, 400);
        assert!(!t.rejected);
        assert!(end.velocity.iter().all(|v| v.abs() < 1e-12));
        assert!(
            end.position[0] < 0.5 - 0.01,
            "stopped short of the old target"
        );
        let goal = src.target().unwrap();
        for (g, p) in goal.iter().zip(end.position.iter()).take(3) {
            assert!((g - p).abs() < 1e-9);
        }
        // Idle: nothing to brake.
        let mut idle = TrajectorySource::new(&cfg).unwrap();
        idle.brake();
        assert!(idle.step().is_none());
    }

    #[test]
    fn stop_from_holds_where_the_stop_ends() {
        let cfg = TrajectoryConfig::default();
        let mut src = TrajectorySource::new(&cfg).unwrap();
        let mut from = moving([0.1, 0.0, 0.0]);
        from.position[0] = 0.2;
        src.stop_from(&from, 0.0);
        let goal = src.target().unwrap();
        // v₀ = 0.1, a₀ = 0 under A = 1, J = 5: it travels on a little.
        assert!(goal[0] > 0.2 && goal[0] < 0.2 + 0.1 * 0.5, "{goal:?}");
        let end = Track::new(cfg.limits[0]).run(&mut src, 200);
        assert!((end.position[0] - goal[0]).abs() < 1e-12);
        // At rest it is a plain hold.
        let mut at_rest = TrajectorySource::new(&cfg).unwrap();
        at_rest.stop_from(&Setpoint::default(), 0.0);
        assert_eq!(at_rest.target(), Some([0.0; AXES]));
    }
}
