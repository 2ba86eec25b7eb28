//! The autonomous torque of the orientation stage: the rotational half of
//! the shared-force blending (design §5, §14).
//!
//! Symbols (those of [`orientation`](super) and [`super::setpoint`]):
//! `q_d, ω_d` the desired orientation and world angular velocity of the
//! orientation setpoint, `q_c` the commanded orientation and `R_c ω_c` its
//! angular velocity in the world frame, `K_p,R, K_d,R` isotropic gains, `g_a`
//! the translational blender's autonomy gain of the same tick
//! ([`crate::blend`]: 0 in passive mode, without a translational setpoint,
//! while the guidance opposes the winner; 1 in proactive mode and in
//! guided mode once it assists; ramped in between):
//!
//! ```text
//! e_R = log(q_d ⊗ q_c⁻¹)                               world frame
//! τ_a = g_a · sat(K_p,R e_R + K_d,R (ω_d − R_c ω_c), τ_a,max)     (O3)
//! τ   = τ' + τ_a                                       τ' the limited human torque
//! ```
//!
//! `e_R` is the rotation that takes q_c onto q_d, written in the world
//! frame; `sat` scales the vector to the norm `τ_a,max` (the direction is
//! kept). τ goes through the body frame of q_c into the rotational
//! admittance as the human torque alone did before. The torque trip acts
//! on the human torque only. Without an orientation setpoint (no layout-3
//! plan since the enable) τ_a is not computed and τ = τ' exactly.

use super::{log, Orientation, Vec3};
use crate::config::{non_negative, positive, ConfigError};

/// Gains of the autonomous torque (`orientation.blend`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct OrientationBlendConfig {
    /// K_p,R, N·m/rad (≥ 0).
    pub kp: f64,
    /// K_d,R, N·m·s/rad (≥ 0).
    pub kd: f64,
    /// τ_a,max: the largest ‖K_p,R e_R + K_d,R (ω_d − ω_c)‖, N·m (> 0).
    pub max_torque: f64,
}

impl Default for OrientationBlendConfig {
    /// The translational blend's yaw gains and bound: 4 N·m/rad,
    /// 2 N·m·s/rad, 3 N·m.
    fn default() -> Self {
        OrientationBlendConfig {
            kp: 4.0,
            kd: 2.0,
            max_torque: 3.0,
        }
    }
}

impl OrientationBlendConfig {
    /// Check every field; errors name it (`orientation.blend.kp`, …).
    pub fn validate(&self) -> Result<(), ConfigError> {
        non_negative("orientation.blend.kp", self.kp)?;
        non_negative("orientation.blend.kd", self.kd)?;
        positive("orientation.blend.max_torque", self.max_torque)
    }

    /// τ_a of (O3), world frame, for autonomy gain `gain` (clamped to
    /// [0, 1]; not finite: 0), the desired `(q_d, ω_d)` and the commanded
    /// `(q_c, R_c ω_c)`. Zero when an input is not finite.
    pub fn autonomous_torque(
        &self,
        gain: f64,
        desired: &Orientation,
        desired_velocity: &Vec3,
        commanded: &Orientation,
        commanded_velocity: &Vec3,
    ) -> Vec3 {
        let g = if gain.is_finite() {
            crate::num::clamp(gain, 0.0, 1.0)
        } else {
            0.0
        };
        if g == 0.0 {
            return Vec3::zeros();
        }
        let Ok(e) = log(&(desired * commanded.inverse())) else {
            return Vec3::zeros();
        };
        let t = e * self.kp + (desired_velocity - commanded_velocity) * self.kd;
        let n = super::norm(&t);
        if !n.is_finite() {
            return Vec3::zeros();
        }
        let t = if n > self.max_torque {
            t * (self.max_torque / n)
        } else {
            t
        };
        t * g
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::orientation::exp;

    /// Against the closed form: a rotation of q_c by −φ about a world axis
    /// from q_d gives e_R = φ (world frame, whatever q_d), and (O3) is then
    /// a sum of two vectors; the bound scales the norm; g_a scales it.
    #[test]
    fn torque_is_the_closed_form() {
        let cfg = OrientationBlendConfig::default();
        let qd = exp(&Vec3::new(0.4, -1.1, 0.7)).unwrap();
        let phi = Vec3::new(0.1, 0.05, -0.2);
        let qc = exp(&(-phi)).unwrap() * qd;
        let (wd, wc) = (Vec3::new(0.2, 0.0, 0.1), Vec3::new(-0.1, 0.3, 0.0));
        let t = cfg.autonomous_torque(0.5, &qd, &wd, &qc, &wc);
        let want = (phi * 4.0 + (wd - wc) * 2.0) * 0.5;
        assert!((t - want).norm() < 1e-14, "{t} vs {want}");
        // saturated: the norm is the bound, the direction kept
        let big = exp(&Vec3::new(0.0, 0.0, -2.0)).unwrap() * qd;
        let t = cfg.autonomous_torque(1.0, &qd, &Vec3::zeros(), &big, &Vec3::zeros());
        assert!((t - Vec3::new(0.0, 0.0, 3.0)).norm() < 1e-14, "{t}");
        // g_a = 0, NaN gain, non-finite velocity: none
        let zero = Vec3::zeros();
        assert_eq!(cfg.autonomous_torque(0.0, &qd, &wd, &qc, &wc), zero);
        assert_eq!(cfg.autonomous_torque(f64::NAN, &qd, &wd, &qc, &wc), zero);
        let nan = Vec3::new(f64::NAN, 0.0, 0.0);
        assert_eq!(cfg.autonomous_torque(1.0, &qd, &nan, &qc, &wc), zero);
    }

    #[test]
    fn invalid_gains_name_the_field() {
        let c = OrientationBlendConfig {
            kp: -1.0,
            ..OrientationBlendConfig::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "orientation.blend.kp");
        let c = OrientationBlendConfig {
            kd: f64::INFINITY,
            ..OrientationBlendConfig::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "orientation.blend.kd");
        let c = OrientationBlendConfig {
            max_torque: 0.0,
            ..OrientationBlendConfig::default()
        };
        assert_eq!(
            c.validate().unwrap_err().field,
            "orientation.blend.max_torque"
        );
    }
}
