//! Orientation setpoints: the desired flange orientation of a plan in
//! layout 3 (design §14).
//!
//! The source is one more const-generic instance of the minimum-jerk
//! [`Generator`](crate::trajectory::Generator), the object task's
//! [`PlanSource`] with `N = 3` DoFs and
//! [`MAX_PLAN_CONSTRAINTS`] constraints — the same code as the
//! task-space and the object-task sources, not a second code path. Symbols
//! (those of [`orientation`](super)):
//!
//! - `q_ref` — the *reference orientation*: the commanded flange
//!   orientation q_c when the kernel last entered Active (the enable; the
//!   stage follows the measured flange before it, and every
//!   [`follow`](super::OrientationStage::follow) re-bases here). A resume
//!   from Hold keeps it.
//! - `φ_d, φ̇_d, φ̈_d` — the generator's state: the desired rotation vector
//!   relative to `q_ref`, **in the world frame**, and its first two time
//!   derivatives (rad, rad/s, rad/s²). It starts at φ = 0, at rest, at the
//!   re-base. A plan in layout 3
//!   ([`plan_layout::ORIENTATION`](tandem_hal::msg::plan_layout::ORIENTATION))
//!   constrains its three components `[φx, φy, φz]` exactly as a layout-2
//!   plan constrains its DoFs.
//! - `θ = ‖φ_d‖`, `[φ]×` the cross-product matrix of φ.
//!
//! ```text
//! q_d = exp(φ_d) ⊗ q_ref                                              (O1)
//! ω_d = J_l(φ_d) φ̇_d                                    world frame   (O2)
//! J_l(φ) = I + (1 − cos θ)/θ² [φ]× + (θ − sin θ)/θ³ [φ]×²
//! ```
//!
//! (O2) is the world-frame angular velocity of (O1): `Ṙ_d R_dᵀ = [J_l(φ_d)
//! φ̇_d]×` with J_l the *left Jacobian* of SO(3) (q_ref is constant). When
//! φ keeps its direction (φ̇ ∥ φ, e.g. a rest-to-rest move about one axis),
//! `[φ]× φ̇ = 0` and ω_d = φ̇_d exactly. Near θ = 0 the two coefficients
//! are evaluated as `2 sin²(θ/2)/θ²` and a series (no cancellation, no
//! division by zero).
//!
//! **Timing**, as the translational source: the executive steps the
//! generator in the 200 Hz stage while the kernel is Active (a staged plan
//! is applied at the next step, its times relative to it; a plan the limits
//! refuse is counted and dropped, the motion goes on: the limit policy is
//! `Reject`, as the object task's) and samples it every tick, `(tick mod
//! 5)` ms after its last step. In Hold it does not advance. In Fault it
//! drops every plan and stops on the time-optimal jerk-limited stop
//! profile ([`crate::trajectory::stop`]). A plan that arrives before the
//! enable waits and starts at the first stage in Active.
//!
//! The limits are per component of φ (velocity, acceleration, jerk); they
//! bound ‖φ̇_d‖ by √3 times the velocity limit. The angular limiter
//! ([`super::limits`]) still bounds the commanded ω_c whatever the plan.

use super::{exp, Orientation, Vec3};
use crate::config::{positive, ConfigError};
use crate::trajectory::{DofLimits, DofState, Motion, Plan, PlanError, PlanEvent, PlanSource};
use nalgebra::Matrix3;
use tandem_hal::msg::{PlannerMessage, MAX_PLAN_CONSTRAINTS, ORIENTATION_PLAN_DOFS};

/// The orientation plan: 3 DoFs (φx, φy, φz), 8 constraints at most.
pub type OrientationPlan = Plan<ORIENTATION_PLAN_DOFS, MAX_PLAN_CONSTRAINTS>;

/// The orientation source's generator instance.
pub type OrientationSource = PlanSource<ORIENTATION_PLAN_DOFS, MAX_PLAN_CONSTRAINTS>;

/// Configuration of the orientation setpoints (`orientation.setpoint`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct OrientationSetpointConfig {
    /// Limits per component of φ: `[φx, φy, φz]` (rad/s, rad/s², rad/s³).
    pub limits: [DofLimits; ORIENTATION_PLAN_DOFS],
    /// Largest constraint time of a plan, s.
    pub max_horizon: f64,
}

impl Default for OrientationSetpointConfig {
    /// The translational source's yaw limits on every component: 0.5 rad/s,
    /// 2 rad/s², 10 rad/s³; a 30 s horizon.
    fn default() -> Self {
        let l = DofLimits {
            velocity: 0.5,
            acceleration: 2.0,
            jerk: 10.0,
        };
        OrientationSetpointConfig {
            limits: [l; ORIENTATION_PLAN_DOFS],
            max_horizon: 30.0,
        }
    }
}

const LIMIT_FIELDS: [[&str; 3]; ORIENTATION_PLAN_DOFS] = [
    [
        "orientation.setpoint.limits[x].velocity",
        "orientation.setpoint.limits[x].acceleration",
        "orientation.setpoint.limits[x].jerk",
    ],
    [
        "orientation.setpoint.limits[y].velocity",
        "orientation.setpoint.limits[y].acceleration",
        "orientation.setpoint.limits[y].jerk",
    ],
    [
        "orientation.setpoint.limits[z].velocity",
        "orientation.setpoint.limits[z].acceleration",
        "orientation.setpoint.limits[z].jerk",
    ],
];

impl OrientationSetpointConfig {
    /// Check every field; errors name it
    /// (`orientation.setpoint.limits[y].jerk`, `orientation.setpoint.max_horizon`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (l, [v, a, j]) in self.limits.iter().zip(LIMIT_FIELDS.iter()) {
            positive(v, l.velocity)?;
            positive(a, l.acceleration)?;
            positive(j, l.jerk)?;
        }
        positive("orientation.setpoint.max_horizon", self.max_horizon)
    }
}

/// The desired orientation of one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesiredOrientation {
    /// q_d = exp(φ_d) ⊗ q_ref (O1).
    pub orientation: Orientation,
    /// ω_d = J_l(φ_d) φ̇_d, world frame, rad/s (O2).
    pub angular_velocity: Vec3,
    /// φ_d, φ̇_d, φ̈_d per component.
    pub rotation: [DofState; ORIENTATION_PLAN_DOFS],
}

/// Below this angle (rad) `(θ − sin θ)/θ³` is its series (four terms; the
/// first neglected one is below 3e-16 relative there).
const JL_SERIES_BELOW: f64 = 0.1;
/// Below this angle (rad) `2 sin²(θ/2)/θ²` is its series.
const JL_HALF_SERIES_BELOW: f64 = 1e-3;

/// The left Jacobian of SO(3), `J_l(φ)` of (O2).
pub fn left_jacobian(phi: &Vec3) -> Matrix3<f64> {
    let theta = super::norm(phi);
    let t2 = theta * theta;
    let a = if theta < JL_HALF_SERIES_BELOW {
        0.5 - t2 / 24.0 + t2 * t2 / 720.0
    } else {
        let s = libm::sin(0.5 * theta);
        2.0 * s * s / t2
    };
    let b = if theta < JL_SERIES_BELOW {
        1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0 - t2 * t2 * t2 / 362_880.0
    } else {
        (theta - libm::sin(theta)) / (t2 * theta)
    };
    let k = phi.cross_matrix();
    Matrix3::identity() + k * a + k * k * b
}

/// The orientation source: the generator instance, the reference
/// orientation and a plan waiting for the next stage.
#[derive(Debug, Clone)]
pub struct OrientationSetpoint {
    source: OrientationSource,
    reference: Orientation,
    pending: Option<OrientationPlan>,
    /// A plan was applied since the last re-base: the setpoint exists.
    planned: bool,
}

impl OrientationSetpoint {
    /// Validate `cfg` (field names `orientation.setpoint.…`) and build a
    /// source at φ = 0, at rest, with the identity as reference.
    pub fn new(cfg: &OrientationSetpointConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(OrientationSetpoint {
            source: OrientationSource::new(cfg.limits, cfg.max_horizon)?,
            reference: Orientation::identity(),
            pending: None,
            planned: false,
        })
    }

    /// Re-base: `q_ref = reference`, φ back to zero at rest, a running plan
    /// dropped (a plan waiting for its first stage is kept). A non-finite
    /// quaternion is ignored.
    pub fn rebase(&mut self, reference: &Orientation) {
        if !reference.coords.iter().all(|v| v.is_finite()) {
            return;
        }
        self.reference = *reference;
        if self.planned {
            self.source.reset();
            self.planned = false;
        }
    }

    /// Decode and check (structure, DoF count 3, horizon) the constraint
    /// set of a layout-3 planner message without staging it; `Ok(None)`
    /// when it carries none.
    pub fn decode(&self, msg: &PlannerMessage) -> Result<Option<OrientationPlan>, PlanError> {
        if msg.layout != tandem_hal::msg::plan_layout::ORIENTATION {
            return Err(PlanError::LayoutDisabled { code: msg.layout });
        }
        self.source.decode(msg)
    }

    /// Stage a decoded plan for the next [`step`](Self::step) (it replaces
    /// one staged before).
    pub fn stage(&mut self, plan: OrientationPlan) {
        self.pending = Some(plan);
    }

    /// The 200 Hz step (Active, and Fault after [`stop`](Self::stop)):
    /// advance 5 ms and apply a staged plan from the state there.
    pub fn step(&mut self) -> PlanEvent {
        if let Some(plan) = self.pending.take() {
            self.source.stage(plan);
        }
        let event = self.source.step();
        if matches!(event, PlanEvent::Applied | PlanEvent::Stretched { .. }) {
            self.planned = true;
        }
        event
    }

    /// Drop every plan and stop from the state at the last step on the
    /// jerk-limited stop profile (Fault).
    pub fn stop(&mut self) {
        self.pending = None;
        self.source.stop();
    }

    /// φ_d, φ̇_d, φ̈_d `dt` s after the last step.
    pub fn rotation(&self, dt: f64) -> [DofState; ORIENTATION_PLAN_DOFS] {
        self.source.sample(dt)
    }

    /// The desired orientation `dt` s after the last step, (O1) and (O2);
    /// `None` when no plan was applied since the re-base (then there is no
    /// orientation setpoint and no autonomous torque).
    pub fn sample(&self, dt: f64) -> Option<DesiredOrientation> {
        if !self.planned {
            return None;
        }
        let rotation = self.source.sample(dt);
        let [x, y, z] = rotation;
        let phi = Vec3::new(x.position, y.position, z.position);
        let rate = Vec3::new(x.velocity, y.velocity, z.velocity);
        let q = exp(&phi).ok()?;
        let orientation = Orientation::new_normalize(q.into_inner() * self.reference.into_inner());
        let angular_velocity = left_jacobian(&phi) * rate;
        if !angular_velocity.iter().all(|v| v.is_finite()) {
            return None;
        }
        Some(DesiredOrientation {
            orientation,
            angular_velocity,
            rotation,
        })
    }

    /// q_ref.
    pub fn reference(&self) -> &Orientation {
        &self.reference
    }

    /// True once a plan was applied since the last re-base.
    pub fn planned(&self) -> bool {
        self.planned
    }

    /// Where the motion stands.
    pub fn motion(&self) -> Motion {
        self.source.motion()
    }

    /// Plans applied and plans the limits refused, since the start.
    pub fn counts(&self) -> (u32, u32) {
        self.source.counts()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::orientation::log;

    /// (O2) against a central finite difference of (O1): ω ≈ log(q(t+δ)
    /// q(t−δ)⁻¹) / 2δ, for φ(t) = a + b t (a general, turning direction),
    /// at angles either side of the series thresholds and near π.
    #[test]
    fn left_jacobian_is_the_world_angular_velocity() {
        let b = Vec3::new(0.3, -0.5, 0.2);
        for theta in [0.0, 5e-4, 2e-3, 0.05, 0.2, 1.0, 2.5, 3.0] {
            let a = Vec3::new(0.6, 0.0, -0.8) * theta;
            let q = |t: f64| exp(&(a + b * t)).unwrap();
            let d = 1e-5;
            let fd = log(&(q(d) * q(-d).inverse())).unwrap() / (2.0 * d);
            let w = left_jacobian(&a) * b;
            assert!((fd - w).norm() < 1e-9, "θ {theta}: {fd} vs {w}");
        }
        // along φ it is the identity
        let phi = Vec3::new(1.0, 2.0, -2.0) * 0.4;
        assert!((left_jacobian(&phi) * phi - phi).norm() < 1e-15);
    }

    #[test]
    fn invalid_config_names_the_field() {
        let mut cfg = OrientationSetpointConfig::default();
        cfg.limits[1].jerk = 0.0;
        assert_eq!(
            OrientationSetpoint::new(&cfg).unwrap_err().field,
            "orientation.setpoint.limits[y].jerk"
        );
        let mut cfg = OrientationSetpointConfig::default();
        cfg.limits[2].velocity = f64::NAN;
        assert_eq!(
            OrientationSetpoint::new(&cfg).unwrap_err().field,
            "orientation.setpoint.limits[z].velocity"
        );
        let cfg = OrientationSetpointConfig {
            max_horizon: -1.0,
            ..OrientationSetpointConfig::default()
        };
        assert_eq!(
            OrientationSetpoint::new(&cfg).unwrap_err().field,
            "orientation.setpoint.max_horizon"
        );
    }
}
