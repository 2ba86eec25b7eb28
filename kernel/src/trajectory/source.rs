//! The trajectory generator as the kernel's setpoint source (x_d, ẋ_d, ẍ_d
//! for the shared-force blending, design §5–6), in task space `[x, y, z, yaw]`.
//!
//! Planner constraint sets go to the generator as plans; a selected target
//! (seed 003 targets) becomes a one-constraint plan — full, at rest, at the
//! target after `approach_time`, stretched to the limits. The executive
//! steps it in the 200 Hz stage and samples it every tick.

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

    /// Move to `target` and stop there. `from` is the commanded state, `at`
    /// s after the last 200 Hz step instant (negative when before it): an
    /// idle source starts exactly there and now; an engaged one re-plans at
    /// its next step. False (and nothing changes) for a non-finite target or
    /// a plan the limits refuse.
    pub fn set_target(&mut self, target: TaskVector, from: &Setpoint, at: f64) -> bool {
        if !target.iter().all(|v| v.is_finite()) {
            return false;
        }
        let Ok(plan) = Plan::new(&[Constraint::full(
            self.approach_time,
            target.map(DofState::at),
        )]) else {
            return false;
        };
        match self.start_or_stage(plan, from, at) {
            Ok(()) => {
                self.goal = Some(target);
                true
            }
            Err(_) => false,
        }
    }

    /// Apply (idle source, from `from` at `at` as in
    /// [`set_target`](Self::set_target)) or stage the constraint set of a
    /// planner message. `Ok(false)` when it carries none. The goal becomes
    /// the last constrained position per axis (axes the plan leaves free
    /// keep the current goal or `from`).
    pub fn set_plan_message(
        &mut self,
        msg: &PlannerMessage,
        from: &Setpoint,
        at: f64,
    ) -> Result<bool, PlanError> {
        let Some(plan) = Plan::<AXES, MAX_PLAN_CONSTRAINTS>::from_message(msg)? else {
            return Ok(false);
        };
        self.start_or_stage(plan, from, at)?;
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
    }

    /// Where the current plan ends (for target-reached checks), if engaged.
    pub fn target(&self) -> Option<TaskVector> {
        if self.engaged {
            self.goal
        } else {
            None
        }
    }

    /// The 200 Hz update (nothing when idle).
    pub fn step(&mut self) -> Option<StepReport> {
        if !self.engaged {
            return None;
        }
        let r = self.generator.step();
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
