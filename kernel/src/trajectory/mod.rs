//! Minimum-jerk receding-horizon trajectory generation (design §6, seed 002 §V).
//!
//! Per degree of freedom (DoF), with times relative to the instant a plan
//! is applied (t = 0), the generator finds the trajectory x(t) that
//! minimises the squared jerk `J = ∫ x‴(t)² dt` subject to
//!
//! - the **full** state (p₀, v₀, a₀) at t = 0 (the anchor: the given
//!   initial state, or the current solution's state),
//! - **full** constraints: x, x′, x″ fixed at t_k,
//! - **partial** constraints: x fixed at t_k (x′, x″ left to the optimum).
//!
//! The optimum is piecewise quintic ([`quintic`]); the only unknowns are
//! x′ and x″ at the partial knots, found by a block-tridiagonal solve with
//! 2×2 blocks in O(knots), no heap ([`solve`]). At an interior partial knot the
//! trajectory is C⁴; at a last partial knot the natural end x‴ = x⁗ = 0
//! holds. After a DoF's last knot it stops on the time-optimal jerk-limited
//! profile to rest ([`stop`]; reported as [`Motion::Stopping`]), then holds:
//! it never accelerates without bound.
//!
//! The [`Generator`] runs it as a receding horizon at 200 Hz: every
//! [`step`](Generator::step) advances 5 ms along the solved optimum (by
//! Bellman's principle re-solving from a state on it would reproduce it, so
//! nothing is re-solved and no rounding is re-anchored) and applies a
//! staged plan from the state there; between steps
//! [`sample`](Generator::sample) evaluates the solution at 1 kHz. New
//! [`Plan`]s are staged by [`set_plan`](Generator::set_plan) and applied at
//! the next step, or at once from a given state with
//! [`reset_at`](Generator::reset_at) + [`apply_at`](Generator::apply_at)
//! (the first sample is then that state exactly), subject to the configured
//! limits ([`LimitPolicy`]: reject, or stretch all constraint times by the
//! smallest factor that satisfies them).
//!
//! ```
//! use tandem_kernel::trajectory::*;
//! let limits = [DofLimits { velocity: 1.0, acceleration: 5.0, jerk: 50.0 }; 2];
//! let config = GeneratorConfig::new(10.0, limits, LimitPolicy::Reject).unwrap();
//! let mut generator = Generator::<2, 4>::new(config, [DofState::default(); 2]);
//! let goal = Constraint::full(1.0, [DofState::at(0.2), DofState::at(-0.1)]);
//! generator.set_plan(Plan::new(&[goal]).unwrap()).unwrap();
//! let report = generator.step();
//! assert_eq!(report.plan, PlanEvent::Applied);
//! let setpoint = generator.sample(0.001); // 1 ms after the step
//! assert!(setpoint[0].position > 0.0);
//! ```

#[doc(hidden)]
pub mod bench_support;
pub mod generator;
pub mod object;
pub mod plan;
pub mod quintic;
pub mod solve;
pub mod source;
pub mod stop;

pub use generator::{
    DofLimits, Generator, GeneratorConfig, LimitPolicy, Motion, PlanEvent, StepReport,
    MIN_KNOT_GAP, STRETCH_SCAN,
};
pub use object::{ObjectTask, ObjectTaskConfig, PlanSource, OBJECT_CAPACITY, OBJECT_DOFS};
pub use plan::{Constraint, DofConstraint, Plan, PlanError, Quantity};
pub use source::{TrajectoryConfig, TrajectorySource};

/// Position, velocity and acceleration of one DoF.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DofState {
    /// x.
    pub position: f64,
    /// x′.
    pub velocity: f64,
    /// x″.
    pub acceleration: f64,
}

impl DofState {
    /// At rest at `position`.
    pub const fn at(position: f64) -> Self {
        DofState {
            position,
            velocity: 0.0,
            acceleration: 0.0,
        }
    }
    /// True when all three values are finite.
    pub fn is_finite(&self) -> bool {
        self.position.is_finite() && self.velocity.is_finite() && self.acceleration.is_finite()
    }
}

/// Peak magnitudes of a solution for one DoF.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Peaks {
    /// max |x′|.
    pub velocity: f64,
    /// max |x″|.
    pub acceleration: f64,
    /// max |x‴|.
    pub jerk: f64,
}

impl Peaks {
    /// The element-wise maximum.
    pub fn max(&self, other: &Peaks) -> Peaks {
        Peaks {
            velocity: self.velocity.max(other.velocity),
            acceleration: self.acceleration.max(other.acceleration),
            jerk: self.jerk.max(other.jerk),
        }
    }
}
