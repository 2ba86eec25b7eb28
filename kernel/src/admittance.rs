//! Admittance control (seed 003 eq. 6, corrected in design §4).
//!
//! Per task-space axis i, with mass `M_i > 0`, damping `D_i ≥ 0`, stiffness
//! `K_i ≥ 0` and rest position `x_rest,i`:
//!
//! ```text
//! M_i ẍ_i + D_i ẋ_i + K_i (x_i − x_rest,i) = f_tot,i
//! ```
//!
//! (the seed prints `f = M p + D ṗ + K p̈`, which swaps M and K). D is given
//! directly or as a damping ratio ζ, `D = 2ζ√(MK)` (ros2_controllers'
//! convention; it needs K > 0). With the error state `e = [x − x_rest, ẋ]`,
//! `ė = A e + B f`, `A = [[0, 1], [−K/M, −D/M]]`, `B = [0, 1/M]`. The force is
//! held over a tick of length h (zero-order hold), so the exact discrete
//! system is
//!
//! ```text
//! e_{k+1} = Φ e_k + Γ f_k,    Φ = e^{A h},   Γ = ∫₀ʰ e^{A s} ds B
//! ```
//!
//! Φ and Γ are the blocks of `exp([[A, B], [0, 0]] h)`, computed once when the
//! configuration is built (scaling and squaring of a Taylor
//! series, accurate to rounding for every stable gain set: under-,
//! critically- and over-damped, and K = 0; no case analysis, so no
//! cancellation near critical damping). Each tick is then a 2×2 multiply per axis, and the
//! discrete response equals the continuous one at the sample instants.

use crate::config::{finite, non_negative, positive, ConfigError};
use crate::{TaskVector, AXES};

/// How the damping of an axis is specified.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum Damping {
    /// D directly (N·s/m or N·m·s/rad).
    Coefficient(f64),
    /// Damping ratio ζ: D = 2ζ√(MK) (needs K > 0).
    Ratio(f64),
}

/// One axis of the admittance.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct AxisAdmittance {
    /// Virtual mass M (kg or kg·m²).
    pub mass: f64,
    /// Virtual damping.
    pub damping: Damping,
    /// Virtual stiffness K (N/m or N·m/rad); 0 for a pure mass–damper.
    pub stiffness: f64,
}

impl AxisAdmittance {
    /// A pure mass–damper (K = 0), the usual co-carrying setting.
    pub const fn mass_damper(mass: f64, damping: f64) -> Self {
        AxisAdmittance {
            mass,
            damping: Damping::Coefficient(damping),
            stiffness: 0.0,
        }
    }
}

/// Configuration of the task-space admittance.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct AdmittanceConfig {
    /// Per axis `[x, y, z, yaw]`.
    pub axes: [AxisAdmittance; AXES],
}

impl Default for AdmittanceConfig {
    /// Co-carrying defaults: 10 kg / 40 N·s/m translation, 0.5 kg·m² /
    /// 2 N·m·s/rad yaw, no stiffness.
    fn default() -> Self {
        AdmittanceConfig {
            axes: [
                AxisAdmittance::mass_damper(10.0, 40.0),
                AxisAdmittance::mass_damper(10.0, 40.0),
                AxisAdmittance::mass_damper(10.0, 40.0),
                AxisAdmittance::mass_damper(0.5, 2.0),
            ],
        }
    }
}

const MASS: [&str; 4] = [
    "admittance.mass[x]",
    "admittance.mass[y]",
    "admittance.mass[z]",
    "admittance.mass[yaw]",
];
const DAMP: [&str; 4] = [
    "admittance.damping[x]",
    "admittance.damping[y]",
    "admittance.damping[z]",
    "admittance.damping[yaw]",
];
const STIFF: [&str; 4] = [
    "admittance.stiffness[x]",
    "admittance.stiffness[y]",
    "admittance.stiffness[z]",
    "admittance.stiffness[yaw]",
];

/// The field names an axis model's configuration errors report: the
/// translational admittance passes `admittance.mass[x]` …, the rotational
/// one (design §14) `rotational_admittance.mass[x]` ….
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AxisFields {
    /// The mass field.
    pub mass: &'static str,
    /// The damping field.
    pub damping: &'static str,
    /// The stiffness field.
    pub stiffness: &'static str,
    /// The tick length's field.
    pub dt: &'static str,
}

/// The exact discrete model of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisModel {
    /// M.
    pub mass: f64,
    /// D (resolved from a ratio if needed).
    pub damping: f64,
    /// K.
    pub stiffness: f64,
    /// Φ = e^{A h}.
    pub phi: [[f64; 2]; 2],
    /// Γ = ∫₀ʰ e^{A s} ds B.
    pub gamma: [f64; 2],
}

impl AxisModel {
    /// Build the exact ZOH model of task axis `i` (`[x, y, z, yaw]`) for
    /// step `h`; errors name `admittance.…[axis]`.
    pub fn new(axis: &AxisAdmittance, h: f64, i: usize) -> Result<Self, ConfigError> {
        let fields = AxisFields {
            mass: MASS.get(i).copied().unwrap_or("admittance.mass"),
            damping: DAMP.get(i).copied().unwrap_or("admittance.damping"),
            stiffness: STIFF.get(i).copied().unwrap_or("admittance.stiffness"),
            dt: "admittance.dt",
        };
        Self::with_fields(axis, h, &fields)
    }

    /// Build the exact ZOH model of one axis for step `h`, reporting errors
    /// under the given field names (shared by the translational and the
    /// rotational admittance).
    pub fn with_fields(
        axis: &AxisAdmittance,
        h: f64,
        fields: &AxisFields,
    ) -> Result<Self, ConfigError> {
        let (mf, df, kf) = (fields.mass, fields.damping, fields.stiffness);
        positive(mf, axis.mass)?;
        non_negative(kf, axis.stiffness)?;
        let d = match axis.damping {
            Damping::Coefficient(d) => {
                non_negative(df, d)?;
                d
            }
            Damping::Ratio(z) => {
                non_negative(df, z)?;
                if axis.stiffness <= 0.0 {
                    return Err(ConfigError::new(df, "a damping ratio needs stiffness > 0"));
                }
                2.0 * z * libm::sqrt(axis.mass * axis.stiffness)
            }
        };
        finite(df, d)?;
        if d == 0.0 && axis.stiffness == 0.0 {
            return Err(ConfigError::new(
                df,
                "damping and stiffness both zero: the axis would drift without bound",
            ));
        }
        positive(fields.dt, h)?;
        let (m, k) = (axis.mass, axis.stiffness);
        let aug = [
            [0.0, h, 0.0],
            [-k / m * h, -d / m * h, h / m],
            [0.0, 0.0, 0.0],
        ];
        let [[e00, e01, e02], [e10, e11, e12], _] = expm3(&aug);
        let phi = [[e00, e01], [e10, e11]];
        let gamma = [e02, e12];
        if !phi
            .iter()
            .flatten()
            .chain(gamma.iter())
            .all(|v| v.is_finite())
        {
            return Err(ConfigError::new(
                mf,
                "gains give a non-finite discretisation",
            ));
        }
        Ok(AxisModel {
            mass: m,
            damping: d,
            stiffness: k,
            phi,
            gamma,
        })
    }

    /// One exact step of the error state `[x − x_rest, ẋ]` under force `f`.
    #[inline]
    pub fn step(&self, e: [f64; 2], f: f64) -> [f64; 2] {
        [
            self.phi[0][0] * e[0] + self.phi[0][1] * e[1] + self.gamma[0] * f,
            self.phi[1][0] * e[0] + self.phi[1][1] * e[1] + self.gamma[1] * f,
        ]
    }

    /// The acceleration the continuous model has at error state `e` under `f`.
    #[inline]
    pub fn acceleration(&self, e: [f64; 2], f: f64) -> f64 {
        (f - self.damping * e[1] - self.stiffness * e[0]) / self.mass
    }
}

/// Matrix exponential of a 3×3 matrix by scaling and squaring of a Taylor
/// series (summed until a term no longer changes the sum). nalgebra's own
/// `Matrix::exp` is only available with its `std` feature, so the kernel
/// carries this small version (nalgebra still does the arithmetic).
pub(crate) fn expm3(a: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    use nalgebra::Matrix3;
    let m = Matrix3::from_fn(|i, j| a.get(i).and_then(|r| r.get(j)).copied().unwrap_or(0.0));
    let mut s = 0u32;
    let mut scaled = m;
    while scaled.lp_norm(1) > 0.125 && s < 60 {
        scaled *= 0.5;
        s += 1;
    }
    let mut sum = Matrix3::<f64>::identity();
    let mut term = Matrix3::<f64>::identity();
    for n in 1..30 {
        term = term * scaled / f64::from(n);
        let next = sum + term;
        if next == sum {
            break;
        }
        sum = next;
    }
    for _ in 0..s {
        sum = sum * sum;
    }
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = sum.get((i, j)).copied().unwrap_or(f64::NAN);
        }
    }
    out
}

/// The state of one admittance step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AdmittanceState {
    /// Position x.
    pub position: TaskVector,
    /// Velocity ẋ.
    pub velocity: TaskVector,
    /// Acceleration ẍ (of the continuous model at the new state).
    pub acceleration: TaskVector,
}

/// The task-space admittance. Construct with [`Admittance::new`].
#[derive(Debug, Clone)]
pub struct Admittance {
    axes: [AxisModel; AXES],
    rest: TaskVector,
    state: AdmittanceState,
}

impl Admittance {
    /// Validate the configuration and discretise it for step `h`.
    pub fn new(cfg: &AdmittanceConfig, h: f64) -> Result<Self, ConfigError> {
        let mut axes = [AxisModel {
            mass: 1.0,
            damping: 0.0,
            stiffness: 0.0,
            phi: [[1.0, 0.0], [0.0, 1.0]],
            gamma: [0.0; 2],
        }; AXES];
        for (i, (m, a)) in axes.iter_mut().zip(cfg.axes.iter()).enumerate() {
            *m = AxisModel::new(a, h, i)?;
        }
        Ok(Admittance {
            axes,
            rest: [0.0; AXES],
            state: AdmittanceState::default(),
        })
    }

    /// The discrete model of each axis.
    pub fn axes(&self) -> &[AxisModel; AXES] {
        &self.axes
    }

    /// Set the rest position x_rest (used only by axes with K > 0); non-finite
    /// entries are ignored.
    pub fn set_rest(&mut self, rest: TaskVector) {
        for (r, v) in self.rest.iter_mut().zip(rest.iter()) {
            if v.is_finite() {
                *r = *v;
            }
        }
    }

    /// Overwrite the state (after the safety layer limited it, or on enable);
    /// non-finite entries are replaced by zero velocity / the old position.
    pub fn set_state(&mut self, position: TaskVector, velocity: TaskVector) {
        for i in 0..AXES {
            if let (Some(p), Some(v), Some(sp), Some(sv)) = (
                position.get(i),
                velocity.get(i),
                self.state.position.get_mut(i),
                self.state.velocity.get_mut(i),
            ) {
                if p.is_finite() {
                    *sp = *p;
                }
                *sv = if v.is_finite() { *v } else { 0.0 };
            }
        }
    }

    /// The current state.
    pub fn state(&self) -> &AdmittanceState {
        &self.state
    }

    /// Advance one tick under the total force `f_tot` (held over the tick).
    /// A non-finite force component is treated as zero for that axis.
    pub fn step(&mut self, f_tot: &TaskVector) -> AdmittanceState {
        for i in 0..AXES {
            if let (Some(m), Some(f), Some(r), Some(p), Some(v), Some(a)) = (
                self.axes.get(i),
                f_tot.get(i),
                self.rest.get(i),
                self.state.position.get_mut(i),
                self.state.velocity.get_mut(i),
                self.state.acceleration.get_mut(i),
            ) {
                let f = if f.is_finite() { *f } else { 0.0 };
                let e = m.step([*p - *r, *v], f);
                *p = e[0] + *r;
                *v = e[1];
                *a = m.acceleration(e, f);
            }
        }
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 1e-3;

    /// Continuous step response of M ẍ + D ẋ + K x = F from rest, closed form.
    fn step_response(m: f64, d: f64, k: f64, f: f64, t: f64) -> (f64, f64) {
        if k == 0.0 {
            let a = d / m;
            let x = f / d * (t - (1.0 - (-a * t).exp()) / a);
            let v = f / d * (1.0 - (-a * t).exp());
            return (x, v);
        }
        let wn = (k / m).sqrt();
        let z = d / (2.0 * (m * k).sqrt());
        let xs = f / k;
        if (z - 1.0).abs() < 1e-12 {
            let x = xs * (1.0 - (1.0 + wn * t) * (-wn * t).exp());
            let v = xs * wn * wn * t * (-wn * t).exp();
            (x, v)
        } else if z < 1.0 {
            let wd = wn * (1.0 - z * z).sqrt();
            let e = (-z * wn * t).exp();
            let x = xs * (1.0 - e * ((wd * t).cos() + z * wn / wd * (wd * t).sin()));
            let v = xs * e * (wn * wn / wd) * (wd * t).sin();
            (x, v)
        } else {
            let s = (z * z - 1.0).sqrt();
            let r1 = -wn * (z - s);
            let r2 = -wn * (z + s);
            // x = xs (1 + (r2 e^{r1 t} − r1 e^{r2 t})/(r1 − r2))
            let x = xs * (1.0 + (r2 * (r1 * t).exp() - r1 * (r2 * t).exp()) / (r1 - r2));
            let v = xs * (r1 * r2 * ((r1 * t).exp() - (r2 * t).exp())) / (r1 - r2);
            (x, v)
        }
    }

    /// Continuous impulse-like response: free response from v(0) = v0.
    fn free_response(m: f64, d: f64, k: f64, v0: f64, t: f64) -> (f64, f64) {
        // The free response from (0, v0) equals (v0 M / F) times the
        // derivative of the step response: x = v0·m/F · v_step(t).
        let f = 1.0;
        let (_, vs) = step_response(m, d, k, f, t);
        let dt = 1e-7;
        let (_, vs2) = step_response(m, d, k, f, t + dt);
        let (_, vs1) = step_response(m, d, k, f, (t - dt).max(0.0));
        let acc = (vs2 - vs1) / (t + dt - (t - dt).max(0.0));
        (v0 * m * vs, v0 * m * acc)
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    fn check_step(m: f64, d: f64, k: f64) {
        let axis = AxisAdmittance {
            mass: m,
            damping: Damping::Coefficient(d),
            stiffness: k,
        };
        let model = AxisModel::new(&axis, H, 0).unwrap();
        let f = 7.5;
        let mut e = [0.0, 0.0];
        for n in 1..=3000 {
            e = model.step(e, f);
            let (x, v) = step_response(m, d, k, f, n as f64 * H);
            assert!(
                rel(e[0], x) <= 1e-9 || (e[0] - x).abs() < 1e-15,
                "x n={n} {} vs {x} ({m},{d},{k})",
                e[0]
            );
            assert!(
                rel(e[1], v) <= 1e-9 || (e[1] - v).abs() < 1e-13,
                "v n={n} {} vs {v}",
                e[1]
            );
        }
    }

    #[test]
    fn zoh_step_equals_continuous_underdamped() {
        check_step(2.0, 3.0, 400.0); // ζ ≈ 0.053
    }

    #[test]
    fn zoh_step_equals_continuous_critically_damped() {
        let (m, k) = (2.0, 400.0);
        check_step(m, 2.0 * (m * k).sqrt(), k);
    }

    #[test]
    fn zoh_step_equals_continuous_overdamped() {
        check_step(2.0, 200.0, 50.0);
    }

    #[test]
    fn zoh_step_equals_continuous_mass_damper() {
        check_step(10.0, 40.0, 0.0);
    }

    #[test]
    fn zoh_impulse_equals_continuous() {
        // An impulse J applied in one tick-long force leaves the state
        // Γ·J/h; after that the free response. Compare the free response
        // from the initial velocity v0 with the exact discrete propagation.
        for &(m, d, k) in &[(2.0, 3.0, 400.0), (2.0, 200.0, 50.0), (10.0, 40.0, 0.0)] {
            let axis = AxisAdmittance {
                mass: m,
                damping: Damping::Coefficient(d),
                stiffness: k,
            };
            let model = AxisModel::new(&axis, H, 0).unwrap();
            let v0 = 0.3;
            let mut e = [0.0, v0];
            for n in 1..=1000 {
                e = model.step(e, 0.0);
                let t = n as f64 * H;
                let (x, _) = free_response(m, d, k, v0, t);
                // finite-difference oracle for v; x is exact
                assert!(
                    rel(e[0], x) <= 1e-9 || (e[0] - x).abs() < 1e-14,
                    "({m},{d},{k}) n={n}: {} vs {x}",
                    e[0]
                );
            }
        }
    }

    #[test]
    fn damping_ratio_resolves() {
        let axis = AxisAdmittance {
            mass: 4.0,
            damping: Damping::Ratio(0.7),
            stiffness: 100.0,
        };
        let m = AxisModel::new(&axis, H, 0).unwrap();
        assert!((m.damping - 2.0 * 0.7 * 20.0).abs() < 1e-12);
    }

    #[test]
    fn invalid_configs_name_the_field() {
        let mut c = AdmittanceConfig::default();
        c.axes[2].mass = 0.0;
        assert_eq!(
            Admittance::new(&c, H).unwrap_err().field,
            "admittance.mass[z]"
        );
        let mut c = AdmittanceConfig::default();
        c.axes[1].damping = Damping::Coefficient(f64::NAN);
        assert_eq!(
            Admittance::new(&c, H).unwrap_err().field,
            "admittance.damping[y]"
        );
        let mut c = AdmittanceConfig::default();
        c.axes[3].stiffness = -1.0;
        assert_eq!(
            Admittance::new(&c, H).unwrap_err().field,
            "admittance.stiffness[yaw]"
        );
        let mut c = AdmittanceConfig::default();
        c.axes[0].damping = Damping::Ratio(0.7);
        assert_eq!(
            Admittance::new(&c, H).unwrap_err().field,
            "admittance.damping[x]"
        );
        let mut c = AdmittanceConfig::default();
        c.axes[0].damping = Damping::Coefficient(0.0);
        assert_eq!(
            Admittance::new(&c, H).unwrap_err().field,
            "admittance.damping[x]"
        );
    }

    #[test]
    fn steady_velocity_is_force_over_damping() {
        let mut a = Admittance::new(&AdmittanceConfig::default(), H).unwrap();
        let mut s = AdmittanceState::default();
        for _ in 0..10000 {
            s = a.step(&[20.0, 0.0, 0.0, 0.0]);
        }
        assert!((s.velocity[0] - 0.5).abs() < 1e-9);
        assert!(s.acceleration[0].abs() < 1e-6);
    }
}
