//! The object task (design §11): a second instance of the minimum-jerk
//! [`Generator`], `N` DoFs and `C` constraints, for the plans in plan
//! layout 2 with more DoFs than the task space — the object-centred task
//! space of the contact planner (object rotation, each hand's pose relative
//! to the object, object height; 8 DoFs, up to 16 constraints per action).
//!
//! It is the same generator code as the task-space source (a different
//! const-generic instance, not a second code path). Its DoFs are offsets
//! from the pose at the start of the session: the source starts at zero,
//! at rest, and the planner sends every position relative to that pose (the
//! generator is linear, so the trajectory is the planner's shifted). It
//! does not drive the task-space arm: its desired state x_d, ẋ_d goes out
//! in telemetry (`object_x_des`, `object_v_des`) for the hands' controller
//! (in simulation, the plant's object-and-hands model). A staged plan is
//! applied at the next 200 Hz stage (plans that exceed the limits are
//! rejected, not stretched: the planner's timing is meant to hold, and a
//! stretched action would no longer match its prerequisites). In Fault it
//! stops on the jerk-limited stop profile and drops any plan.
//!
//! The instance costs about 29 kB of kernel memory, so it is built with the
//! crate feature `object-task` only (the host's simulation and processes
//! enable it; the firmware does not): without it [`ObjectTask`] has 0 DoFs
//! and 0 constraints and refuses every object-task plan (its DoFs lie
//! beyond the generator's), the same code with other constants.

use super::{
    DofLimits, DofState, Generator, GeneratorConfig, LimitPolicy, Motion, Plan, PlanError,
    PlanEvent,
};
use crate::config::{positive, ConfigError};
use tandem_hal::msg::{PlannerMessage, Telemetry, MAX_PLAN_DOFS};

/// Parameters of the object task (validated by [`PlanSource::new`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct ObjectTaskConfig {
    /// Limits per DoF (rad or m, per s, s², s³): rotation, left hand u, z,
    /// ψ, right hand u, z, ψ, height.
    pub limits: [DofLimits; MAX_PLAN_DOFS],
    /// Largest constraint time of a plan, s.
    pub max_horizon: f64,
}

impl Default for ObjectTaskConfig {
    fn default() -> Self {
        let lin = DofLimits {
            velocity: 2.0,
            acceleration: 20.0,
            jerk: 500.0,
        };
        let ang = DofLimits {
            velocity: 6.0,
            acceleration: 60.0,
            jerk: 1500.0,
        };
        ObjectTaskConfig {
            limits: [ang, lin, lin, ang, lin, lin, ang, lin],
            max_horizon: 30.0,
        }
    }
}

/// DoFs of the kernel's object task: [`MAX_PLAN_DOFS`] with the
/// `object-task` feature, else 0 (every object-task plan is refused:
/// its DoFs lie beyond the generator's).
#[cfg(feature = "object-task")]
pub const OBJECT_DOFS: usize = MAX_PLAN_DOFS;
/// DoFs of the kernel's object task: [`MAX_PLAN_DOFS`] with the
/// `object-task` feature, else 0 (every object-task plan is refused:
/// its DoFs lie beyond the generator's).
#[cfg(not(feature = "object-task"))]
pub const OBJECT_DOFS: usize = 0;
/// Constraints of the kernel's object task:
/// [`PLAN_CAPACITY`](tandem_hal::msg::PLAN_CAPACITY) with the
/// `object-task` feature, else 0.
#[cfg(feature = "object-task")]
pub const OBJECT_CAPACITY: usize = tandem_hal::msg::PLAN_CAPACITY;
/// Constraints of the kernel's object task:
/// [`PLAN_CAPACITY`](tandem_hal::msg::PLAN_CAPACITY) with the
/// `object-task` feature, else 0.
#[cfg(not(feature = "object-task"))]
pub const OBJECT_CAPACITY: usize = 0;

/// The kernel's object task: 8 DoFs and 16 constraints with the
/// `object-task` feature (the same generator code, another instance).
pub type ObjectTask = PlanSource<OBJECT_DOFS, OBJECT_CAPACITY>;

/// A plan-only setpoint source of `N` DoFs and `C` constraints.
#[derive(Debug, Clone)]
pub struct PlanSource<const N: usize, const C: usize> {
    generator: Generator<N, C>,
    /// A plan was staged or is running since the last stop.
    active: bool,
    applied: u32,
    rejected: u32,
}

impl<const N: usize, const C: usize> PlanSource<N, C> {
    /// Validate the configuration and build a source at zero, at rest.
    pub fn new(limits: [DofLimits; N], max_horizon: f64) -> Result<Self, ConfigError> {
        let cfg = GeneratorConfig::new(max_horizon, limits, LimitPolicy::Reject)?;
        Ok(PlanSource {
            generator: Generator::new(cfg, [DofState::default(); N]),
            active: false,
            applied: 0,
            rejected: 0,
        })
    }

    /// Decode and stage the constraint set of a planner message for the
    /// next [`step`](Self::step). `Ok(false)` when it carries none.
    pub fn set_plan_message(&mut self, msg: &PlannerMessage) -> Result<bool, PlanError> {
        match self.decode(msg)? {
            Some(plan) => {
                self.stage(plan);
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// Decode and check (structure, horizon) the constraint set of a
    /// planner message without staging it. `Ok(None)` when it carries none.
    pub fn decode(&self, msg: &PlannerMessage) -> Result<Option<Plan<N, C>>, PlanError> {
        if N == 0 || C == 0 {
            // built without the object task: nothing to decode into (and
            // no code for it in the firmware)
            return match msg.n_constraints {
                0 => Ok(None),
                n => Err(PlanError::TooManyConstraints {
                    count: usize::from(n),
                    capacity: 0,
                }),
            };
        }
        let Some(plan) = Plan::<N, C>::from_message(msg)? else {
            return Ok(None);
        };
        let max = self.generator.config().max_horizon();
        if let Some((index, c)) = plan
            .constraints()
            .iter()
            .enumerate()
            .find(|(_, c)| c.time > max)
        {
            return Err(PlanError::HorizonTooLong {
                index,
                time: c.time,
                max,
            });
        }
        Ok(Some(plan))
    }

    /// Stage a decoded plan for the next [`step`](Self::step) (it replaces
    /// a staged one).
    pub fn stage(&mut self, plan: Plan<N, C>) {
        if N == 0 || C == 0 {
            return;
        }
        if self.generator.set_plan(plan).is_ok() {
            self.active = true;
        }
    }

    /// The 200 Hz update: advance and apply a staged plan (a plan the
    /// limits refuse is counted and dropped; the motion goes on). Returns
    /// what happened to the staged plan.
    pub fn step(&mut self) -> PlanEvent {
        if N == 0 || C == 0 {
            return PlanEvent::None;
        }
        let event = self.generator.step().plan;
        match event {
            PlanEvent::Applied | PlanEvent::Stretched { .. } => {
                self.applied = self.applied.saturating_add(1);
            }
            PlanEvent::Rejected(_) => self.rejected = self.rejected.saturating_add(1),
            PlanEvent::None => {}
        }
        event
    }

    /// Drop any plan and stop from the state at the last step (once per
    /// plan: a stopped source is left alone).
    pub fn stop(&mut self) {
        if N == 0 || C == 0 {
            return;
        }
        if self.active {
            let s = self.generator.sample(0.0);
            self.generator.reset(s);
            self.active = false;
        }
    }

    /// Drop any plan and start again at zero, at rest (a new reference:
    /// the orientation source's re-base at the enable).
    pub fn reset(&mut self) {
        if N == 0 || C == 0 {
            return;
        }
        self.generator.reset([DofState::default(); N]);
        self.active = false;
    }

    /// The desired state `dt` s after the last step.
    pub fn sample(&self, dt: f64) -> [DofState; N] {
        if N == 0 || C == 0 {
            return [DofState::default(); N];
        }
        self.generator.sample(dt)
    }

    /// Where the motion stands.
    pub fn motion(&self) -> Motion {
        if N == 0 || C == 0 {
            return Motion::Finished;
        }
        self.generator.motion()
    }

    /// Plans applied and plans the limits rejected, so far.
    pub fn counts(&self) -> (u32, u32) {
        (self.applied, self.rejected)
    }

    /// Fill the object-task fields of the telemetry (`dt` s after the last
    /// step).
    pub fn write_telemetry(&self, t: &mut Telemetry, dt: f64) {
        let s = self.sample(dt);
        for ((x, v), d) in t
            .object_x_des
            .iter_mut()
            .zip(t.object_v_des.iter_mut())
            .zip(s.iter())
        {
            *x = d.position;
            *v = d.velocity;
        }
        t.object_plans = self.applied;
        t.object_rejects = self.rejected;
        t.object_motion = match self.motion() {
            Motion::Working => 1,
            Motion::Stopping => 2,
            Motion::Finished => 0,
        };
    }
}

impl ObjectTask {
    /// The kernel's instance from its configuration.
    pub fn from_config(cfg: &ObjectTaskConfig) -> Result<Self, ConfigError> {
        positive("object_task.max_horizon", cfg.max_horizon)?;
        for l in &cfg.limits {
            positive("object_task.limits.velocity", l.velocity)?;
            positive("object_task.limits.acceleration", l.acceleration)?;
            positive("object_task.limits.jerk", l.jerk)?;
        }
        let first = cfg.limits.first().copied().unwrap_or(DofLimits {
            velocity: 1.0,
            acceleration: 1.0,
            jerk: 1.0,
        });
        let limits = core::array::from_fn(|i| cfg.limits.get(i).copied().unwrap_or(first));
        Self::new(limits, cfg.max_horizon)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_hal::msg::{constraint_kind, plan_layout};

    fn plan() -> PlannerMessage {
        let mut m = PlannerMessage {
            layout: plan_layout::DOFS,
            n_dofs: MAX_PLAN_DOFS as u8,
            n_constraints: 1,
            ..PlannerMessage::default()
        };
        if let Some(c) = m.constraints.first_mut() {
            c.time = 0.5;
            c.kind = [constraint_kind::FULL; MAX_PLAN_DOFS];
            c.position = [0.01; MAX_PLAN_DOFS];
        }
        m
    }

    /// With the feature the object task runs the plan; without it (the
    /// firmware) it refuses it and its telemetry stays zero.
    #[test]
    fn the_object_task_runs_or_refuses_by_feature() {
        let mut o = ObjectTask::from_config(&ObjectTaskConfig::default()).unwrap();
        let r = o.set_plan_message(&plan());
        for _ in 0..200 {
            o.step();
        }
        let mut t = Telemetry::default();
        o.write_telemetry(&mut t, 0.0);
        if cfg!(feature = "object-task") {
            assert_eq!(r, Ok(true));
            assert_eq!(o.counts(), (1, 0));
            assert!(t.object_x_des.iter().all(|x| (x - 0.01).abs() < 1e-12));
        } else {
            assert_eq!(
                r,
                Err(PlanError::TooManyConstraints {
                    count: 1,
                    capacity: 0
                })
            );
            assert_eq!(o.counts(), (0, 0));
            assert_eq!(t.object_x_des, [0.0; MAX_PLAN_DOFS]);
        }
        // an empty constraint set is no plan either way
        let mut empty = plan();
        empty.n_constraints = 0;
        assert_eq!(o.set_plan_message(&empty), Ok(false));
    }
}
