//! Rotational admittance on SO(3) (design §14).
//!
//! Per body axis i (x, y, z of the orientation's own frame, see
//! [`orientation`](super)), with virtual inertia `M_i > 0`, damping
//! `D_i ≥ 0` and stiffness `K_i ≥ 0`:
//!
//! ```text
//! M_i ω̇_i + D_i ω_i + K_i θ_i = τ_i,     θ = log(q_rest⁻¹ ⊗ q),     Ṙ = R [ω]×
//! ```
//!
//! `ω` is the body-frame angular velocity, `τ` the body-frame torque (held
//! over the tick), `θ` the rotation-vector error to the rest orientation
//! `q_rest`. The virtual dynamics are chosen per axis and linear in ω: there
//! is no gyroscopic term `ω × Mω` (a rigid body's Euler equation would have
//! one; the admittance prescribes a behaviour, it does not model a body).
//! The kinematics of θ are `θ̇ = J_r⁻¹(θ) ω` with the inverse right Jacobian
//! `J_r⁻¹(θ) = I + ½[θ]× + β(θ)[θ]×²`, `β = 1/θ² − cot(θ/2)/(2θ)`.
//!
//! **Discretisation, and where it is exact.** The state is `(q, ω)`; θ is
//! always re-read from `q` with the log map, so the orientation is
//! integrated on SO(3) only and nothing drifts in θ-coordinates. One tick of
//! length h:
//!
//! 1. Per axis, the exact zero-order-hold model of the translational
//!    admittance ([`AxisModel`], design §4) advances `[θ_i, ω_i]` under τ_i,
//!    with the kinematics linearised about the current error: over the tick
//!    `θ̇ = ω + c`, `c = (J_r⁻¹(θ_k) − I) ω_k` held constant (an extra input
//!    column `∫₀ʰ e^{A s} ds [1, 0]ᵀ`, also from the 3×3 exponential). This
//!    gives `ω_{k+1}`, the exact integral `Ω₁ = ∫ω dt` of the model's ω(t),
//!    and ω(t) at the two Gauss points `t_{1,2} = (½ ∓ √3/6) h`.
//! 2. The orientation: `q_{k+1} = q_k ⊗ exp(Ω)`, with the fourth-order
//!    Magnus increment `Ω = Ω₁ + (√3/12) h² ω(t₁) × ω(t₂)`.
//!
//! Exact (to rounding) cases, each a test:
//!
//! - **K = 0, ω:** the ω-dynamics are linear and decoupled per axis, so
//!   `ω_{k+1}` is exact for any gains and any motion.
//! - **The orientation when ω(t) keeps its direction over the tick:** then
//!   all ω(t) commute, the Magnus series stops at Ω₁ and `exp(Ω₁)` is exact.
//!   This holds for a rotation about one body axis (any gains), and for
//!   equal rates `D_i/M_i` (K = 0) with τ parallel to ω_k or τ = 0 or
//!   ω_k = 0. Equal rates alone are not enough (with τ not parallel to ω_k,
//!   ω(t) = ω_∞ + (ω_k − ω_∞) e^{−t D/M} turns from ω_k toward ω_∞ = τ/D),
//!   nor is τ along ω alone (unequal rates turn ω off the shared direction).
//! - **K > 0:** the log map makes the dynamics nonlinear and no exact
//!   discretisation in closed form exists. The scheme is exact when
//!   `J_r⁻¹(θ) ω = ω` over the tick, i.e. ω ∥ θ: a rotation about one body
//!   axis (any gains) or about any axis with isotropic gains (equal M, D, K)
//!   and τ ∥ θ ∥ ω. A static equilibrium `Kθ = τ` is kept (to rounding).
//!
//! Otherwise the error is of order: the Magnus increment has local error
//! O(h⁵) in the orientation for a given ω(t); with K = 0, ω(t) is exact, so
//! the orientation error is globally O(h⁴); with K > 0, the frozen drift `c`
//! leaves an O(h³) local error in ω, so the state error is globally O(h²).
//! The tests measure both orders against a dense RK4 solve (1 µs steps) of
//! the quaternion ODE.
//!
//! A non-finite torque component is treated as zero for that axis and
//! flagged; a state that would turn non-finite (a torque too large for
//! `f64`) is not taken: the orientation holds, ω and ω̇ are zeroed, and the
//! step says so. Every output is finite and `q` is unit to rounding.
//!
//! In the kernel's tick it runs inside the orientation stage
//! ([`stage`](super::stage)), re-based each tick on the commanded state.

use super::{error, exp, NonFinite, Orientation, Vec3};
pub(crate) use crate::admittance::AxisFields;
use crate::admittance::{expm3, AxisAdmittance, AxisModel};
use crate::config::ConfigError;

/// The body axes' names in configuration errors.
const FIELDS: [AxisFields; 3] = [
    AxisFields {
        mass: "rotational_admittance.mass[x]",
        damping: "rotational_admittance.damping[x]",
        stiffness: "rotational_admittance.stiffness[x]",
        dt: "rotational_admittance.dt",
    },
    AxisFields {
        mass: "rotational_admittance.mass[y]",
        damping: "rotational_admittance.damping[y]",
        stiffness: "rotational_admittance.stiffness[y]",
        dt: "rotational_admittance.dt",
    },
    AxisFields {
        mass: "rotational_admittance.mass[z]",
        damping: "rotational_admittance.damping[z]",
        stiffness: "rotational_admittance.stiffness[z]",
        dt: "rotational_admittance.dt",
    },
];

/// Lower Gauss–Legendre node on [0, 1]: ½ − √3/6.
const GAUSS_1: f64 = 0.5 - 0.288_675_134_594_812_9;
/// Upper Gauss–Legendre node on [0, 1]: ½ + √3/6.
const GAUSS_2: f64 = 0.5 + 0.288_675_134_594_812_9;
/// The Magnus commutator weight √3/12.
const MAGNUS_W: f64 = 0.144_337_567_297_406_43;

/// Configuration of the rotational admittance: one axis per body axis
/// `[x, y, z]` (the translational [`AxisAdmittance`], in kg·m², N·m·s/rad,
/// N·m/rad).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct RotationalAdmittanceConfig {
    /// Per body axis `[x, y, z]`.
    pub axes: [AxisAdmittance; 3],
}

impl Default for RotationalAdmittanceConfig {
    /// The yaw axis' co-carrying default on every axis: 0.5 kg·m²,
    /// 2 N·m·s/rad, no stiffness.
    fn default() -> Self {
        RotationalAdmittanceConfig {
            axes: [AxisAdmittance::mass_damper(0.5, 2.0); 3],
        }
    }
}

/// One axis' exact model at one sample time t of the tick: the ZOH model
/// for τ plus the column `∫₀ᵗ e^{A s} ds [1, 0]ᵀ` for the drift `c` of θ.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sampled {
    model: AxisModel,
    drift: [f64; 2],
}

impl Sampled {
    fn new(axis: &AxisAdmittance, t: f64, fields: &AxisFields) -> Result<Self, ConfigError> {
        let model = AxisModel::with_fields(axis, t, fields)?;
        let (m, d, k) = (model.mass, model.damping, model.stiffness);
        let aug = [[0.0, t, t], [-k / m * t, -d / m * t, 0.0], [0.0, 0.0, 0.0]];
        let [[_, _, d0], [_, _, d1], _] = expm3(&aug);
        if !(d0.is_finite() && d1.is_finite()) {
            return Err(ConfigError::new(
                fields.mass,
                "gains give a non-finite discretisation",
            ));
        }
        Ok(Sampled {
            model,
            drift: [d0, d1],
        })
    }

    /// `[θ, ω]` at t from `e = [θ_k, ω_k]`, torque τ and drift c.
    #[inline]
    fn step(&self, e: [f64; 2], tau: f64, c: f64) -> [f64; 2] {
        let s = self.model.step(e, tau);
        [s[0] + self.drift[0] * c, s[1] + self.drift[1] * c]
    }
}

/// The state of the rotational admittance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotationalState {
    /// Orientation q (body → world).
    pub orientation: Orientation,
    /// Body-frame angular velocity ω (rad/s).
    pub angular_velocity: Vec3,
    /// Body-frame angular acceleration ω̇ of the continuous model at this
    /// state (rad/s²), under the last tick's torque (zero torque after
    /// [`RotationalAdmittance::set_state`] or `set_rest`).
    pub angular_acceleration: Vec3,
    /// The error θ = log(q_rest⁻¹ ⊗ q) to the rest orientation (rad).
    pub error: Vec3,
}

impl Default for RotationalState {
    fn default() -> Self {
        RotationalState {
            orientation: Orientation::identity(),
            angular_velocity: Vec3::zeros(),
            angular_acceleration: Vec3::zeros(),
            error: Vec3::zeros(),
        }
    }
}

/// What happened in one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotationalStep {
    /// The new state.
    pub state: RotationalState,
    /// A torque component was not finite; it was taken as zero.
    pub non_finite_torque: bool,
    /// The new state would not have been finite; the orientation held and
    /// ω, ω̇ were zeroed.
    pub held: bool,
}

/// The inverse right Jacobian applied to ω, minus ω:
/// `(J_r⁻¹(θ) − I) ω = ½ θ×ω + β(θ) θ×(θ×ω)`.
fn drift(theta: &Vec3, omega: &Vec3) -> Vec3 {
    let t = super::norm(theta);
    let beta = if t < 1e-2 {
        let t2 = t * t;
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        let half = 0.5 * t;
        1.0 / (t * t) - libm::cos(half) / (2.0 * t * libm::sin(half))
    };
    let tw = theta.cross(omega);
    tw * 0.5 + theta.cross(&tw) * beta
}

/// The rotational admittance. Construct with [`RotationalAdmittance::new`].
#[derive(Debug, Clone)]
pub struct RotationalAdmittance {
    h: f64,
    /// Per axis: the models at h, at the lower and the upper Gauss point.
    full: [Sampled; 3],
    early: [Sampled; 3],
    late: [Sampled; 3],
    rest: Orientation,
    state: RotationalState,
    /// Tests only: leave out the drift c (θ̇ ≈ ω), to show what it buys.
    #[cfg(test)]
    without_drift: bool,
}

impl RotationalAdmittance {
    /// Validate the configuration and discretise it for step `h`; errors name
    /// the field (`rotational_admittance.mass[y]`, …).
    pub fn new(cfg: &RotationalAdmittanceConfig, h: f64) -> Result<Self, ConfigError> {
        Self::with_fields(cfg, h, &FIELDS)
    }

    /// [`new`](Self::new), reporting errors under the given field names
    /// (the kernel's `orientation.admittance.…`).
    pub(crate) fn with_fields(
        cfg: &RotationalAdmittanceConfig,
        h: f64,
        fields: &[AxisFields; 3],
    ) -> Result<Self, ConfigError> {
        let [ax, ay, az] = &cfg.axes;
        let [fx, fy, fz] = fields;
        let at = |t: f64| -> Result<[Sampled; 3], ConfigError> {
            Ok([
                Sampled::new(ax, t, fx)?,
                Sampled::new(ay, t, fy)?,
                Sampled::new(az, t, fz)?,
            ])
        };
        let full = at(h)?;
        Ok(RotationalAdmittance {
            h,
            full,
            early: at(GAUSS_1 * h)?,
            late: at(GAUSS_2 * h)?,
            rest: Orientation::identity(),
            state: RotationalState::default(),
            #[cfg(test)]
            without_drift: false,
        })
    }

    /// The exact per-axis ZOH model over one tick (the translational
    /// [`AxisModel`]).
    pub fn axes(&self) -> [AxisModel; 3] {
        let [x, y, z] = &self.full;
        [x.model, y.model, z.model]
    }

    /// The tick length h (s).
    pub fn dt(&self) -> f64 {
        self.h
    }

    /// The rest orientation.
    pub fn rest(&self) -> &Orientation {
        &self.rest
    }

    /// Set the rest orientation q_rest (used by axes with K > 0). A
    /// non-finite quaternion is refused and the old rest kept.
    pub fn set_rest(&mut self, rest: Orientation) -> Result<(), NonFinite> {
        let e = error(&rest, &self.state.orientation)?;
        self.rest = rest;
        self.state.error = e;
        self.refresh_acceleration(&Vec3::zeros());
        Ok(())
    }

    /// Overwrite the state (on enable, or after the limits changed ω). A
    /// non-finite input is refused and the state kept.
    pub fn set_state(&mut self, orientation: Orientation, omega: Vec3) -> Result<(), NonFinite> {
        if !omega.iter().all(|c| c.is_finite()) {
            return Err(NonFinite {
                what: "angular velocity",
            });
        }
        let e = error(&self.rest, &orientation)?;
        self.state.orientation = orientation;
        self.state.angular_velocity = omega;
        self.state.error = e;
        self.refresh_acceleration(&Vec3::zeros());
        Ok(())
    }

    /// The current state.
    pub fn state(&self) -> &RotationalState {
        &self.state
    }

    fn refresh_acceleration(&mut self, tau: &Vec3) {
        let s = &mut self.state;
        for (i, f) in self.full.iter().enumerate() {
            if let (Some(a), Some(th), Some(w), Some(t)) = (
                s.angular_acceleration.get_mut(i),
                s.error.get(i),
                s.angular_velocity.get(i),
                tau.get(i),
            ) {
                *a = f.model.acceleration([*th, *w], *t);
            }
        }
    }

    /// Advance one tick under the body-frame torque `tau` (held over the
    /// tick).
    pub fn step(&mut self, tau: &Vec3) -> RotationalStep {
        let mut non_finite_torque = false;
        let tau = tau.map(|t| {
            if t.is_finite() {
                t
            } else {
                non_finite_torque = true;
                0.0
            }
        });
        let s = self.state;
        let c = drift(&s.error, &s.angular_velocity);
        #[cfg(test)]
        let c = if self.without_drift { Vec3::zeros() } else { c };
        let mut omega_next = Vec3::zeros();
        let mut integral = Vec3::zeros();
        let mut w1 = Vec3::zeros();
        let mut w2 = Vec3::zeros();
        for i in 0..3 {
            if let (Some(f), Some(e1), Some(e2), Some(th), Some(w), Some(t), Some(ci)) = (
                self.full.get(i),
                self.early.get(i),
                self.late.get(i),
                s.error.get(i),
                s.angular_velocity.get(i),
                tau.get(i),
                c.get(i),
            ) {
                let e = [*th, *w];
                let n = f.step(e, *t, *ci);
                if let (Some(o), Some(g), Some(a), Some(b)) = (
                    omega_next.get_mut(i),
                    integral.get_mut(i),
                    w1.get_mut(i),
                    w2.get_mut(i),
                ) {
                    *o = n[1];
                    // θ̇ = ω + c in the model, so ∫ω = Δθ − c h.
                    *g = (n[0] - *th) - *ci * self.h;
                    *a = e1.step(e, *t, *ci)[1];
                    *b = e2.step(e, *t, *ci)[1];
                }
            }
        }
        let omega_inc = integral + w1.cross(&w2) * (MAGNUS_W * self.h * self.h);
        let next = exp(&omega_inc).and_then(|d| {
            let q = Orientation::new_normalize(s.orientation.into_inner() * d.into_inner());
            let e = error(&self.rest, &q)?;
            Ok((q, e))
        });
        let ok = omega_next.iter().all(|v| v.is_finite());
        let held = match (next, ok) {
            (Ok((q, e)), true) => {
                self.state.orientation = q;
                self.state.error = e;
                self.state.angular_velocity = omega_next;
                self.refresh_acceleration(&tau);
                if self
                    .state
                    .angular_acceleration
                    .iter()
                    .all(|v| v.is_finite())
                {
                    false
                } else {
                    self.state.angular_velocity = Vec3::zeros();
                    self.state.angular_acceleration = Vec3::zeros();
                    true
                }
            }
            _ => {
                self.state.angular_velocity = Vec3::zeros();
                self.state.angular_acceleration = Vec3::zeros();
                true
            }
        };
        RotationalStep {
            state: self.state,
            non_finite_torque,
            held,
        }
    }
}

#[cfg(test)]
mod tests;
