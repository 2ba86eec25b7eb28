//! Joint space ↔ task space.
//!
//! The kernel controls the task-space vector `x = [x, y, z, ψ]` (ψ: yaw about
//! world z). A [`Kinematics`] implementation maps the `J` joint positions `q`
//! to `x` and back. The first implementation is the Cartesian [`Gantry`]: one
//! joint per task axis, `x_i = s_i q_i + o_i` with sign/scale `s_i` and
//! offset `o_i`, and joint limits.
//!
//! Serial arms (design §13) have their own submodules: the parameter table
//! ([`chain`]: modified DH rows, flange row, joint limits, checked by
//! [`Chain::new`]), forward kinematics ([`forward`]), the geometric
//! Jacobian ([`jacobian`]), the manipulability and its gradient
//! ([`manipulability`]), differential IK by damped least squares with
//! null-space motion and joint limits ([`dls`]), and the shipped tables of
//! the KUKA LBR iiwa 14 R820 and the UR5e ([`arms`]). The joint count is a
//! const generic; nothing allocates. [`ArmKinematics`] ([`arm`]) puts such
//! an arm behind [`Kinematics`], so the kernel drives it like the gantry.
//!
//! **State.** [`Kinematics::command`] (the executive's write phase) takes
//! `&mut self`, so a mapping may carry state from tick to tick (the arm
//! keeps its last commanded joints); its default is [`Kinematics::inverse`]
//! and [`Kinematics::inverse_velocity`], which is all the stateless gantry
//! uses. [`Kinematics::sync`] (default: nothing) seeds that state from the
//! measured joints while the kernel is not yet commanding motion.
//!
//! **Orientation.** [`Kinematics::measure`] gives the task pose and, for a
//! mapping with one, the measured orientation from one evaluation: the
//! F/T sensor's orientation the force pipeline uses (without one, the yaw
//! Rz(ψ)). A mapping with a full orientation (an arm) implements it, sets
//! [`Kinematics::ORIENTATION`] and implements
//! [`Kinematics::set_orientation_command`], so the kernel can run its
//! orientation stage (design §14) and hand it the commanded orientation
//! before each [`Kinematics::command`]; the defaults (false, none, ignore)
//! leave the gantry as it was.

pub mod arm;
pub mod arms;
pub mod chain;
pub mod dls;
pub mod forward;
pub mod jacobian;
pub mod manipulability;

pub use arm::{ArmGains, ArmKinematics};
pub use chain::{ArmError, Chain, ChainError, ChainSpec, DhRow, JointLimits};
pub use dls::{Conditioning, Dls, DlsConfig, DlsStep, SpeedBound};
pub use forward::{Frames, Pose};
pub use jacobian::Jacobian;
pub use manipulability::Manipulability;

use crate::config::{finite, ConfigError};
use crate::orientation::{Orientation, OrientationCommand};
use crate::TaskVector;

/// Why a kinematic map failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum KinematicsError {
    /// An input was NaN or infinite.
    NonFinite,
    /// The pose needs a joint outside its limits (joint index).
    JointLimit(usize),
    /// The configuration is singular here.
    Singular,
    /// The period Δt of a [`Kinematics::command`] is not finite and > 0.
    InvalidPeriod,
    /// An iterative solve did not reach its tolerance within its bound.
    NotConverged,
}

impl core::fmt::Display for KinematicsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            KinematicsError::NonFinite => f.write_str("non-finite input"),
            KinematicsError::JointLimit(j) => write!(f, "joint {j} outside its limits"),
            KinematicsError::Singular => f.write_str("singular configuration"),
            KinematicsError::InvalidPeriod => f.write_str("the period must be finite and > 0"),
            KinematicsError::NotConverged => f.write_str("the iterative solve did not converge"),
        }
    }
}

/// A kinematic model with `J` joints.
pub trait Kinematics<const J: usize> {
    /// Forward kinematics: task pose of the joint positions.
    fn forward(&self, q: &[f64; J]) -> Result<TaskVector, KinematicsError>;
    /// Inverse kinematics: joint positions for a task pose.
    fn inverse(&self, x: &TaskVector) -> Result<[f64; J], KinematicsError>;
    /// Joint velocities for a task velocity `xdot` at pose `x`.
    fn inverse_velocity(
        &self,
        x: &TaskVector,
        xdot: &TaskVector,
    ) -> Result<[f64; J], KinematicsError>;

    /// The joint command `(q, q̇)` for the commanded task state `x`, `xdot`
    /// of a tick of `dt` seconds; the executive's write phase calls it once
    /// per tick. The default is `(inverse(x), inverse_velocity(x, xdot))`
    /// and ignores `dt`; a mapping with state (a serial arm integrating its
    /// differential IK) overrides it.
    fn command(
        &mut self,
        x: &TaskVector,
        xdot: &TaskVector,
        dt: f64,
    ) -> Result<([f64; J], [f64; J]), KinematicsError> {
        let _ = dt;
        let q = self.inverse(x)?;
        let qd = self.inverse_velocity(x, xdot)?;
        Ok((q, qd))
    }

    /// Seed the mapping's state from the measured joints `q`. The executive
    /// calls it every tick in which every joint reported while the kernel is
    /// in `Init`, `Taring` or `Ready` (so the last call is in the tick of
    /// the enable). The default does nothing.
    fn sync(&mut self, q: &[f64; J]) {
        let _ = q;
    }

    /// The measured task pose of the joints `q` and, for a mapping that
    /// has one, the measured orientation of the controlled frame (an arm:
    /// its flange, where the force/torque sensor sits), both from one
    /// evaluation of the kinematics. The read phase calls it once per
    /// complete joint reading. The orientation turns the force pipeline's
    /// wrench into the world frame and feeds the orientation stage; where
    /// it is `None` (the default: the gantry, whose sensor only yaws with
    /// the task pose) the pipeline uses the rotation by ψ = `x[3]` about
    /// world z ([`yaw_quaternion`](crate::force::yaw_quaternion)). The
    /// default is `(forward(q), None)`.
    fn measure(&self, q: &[f64; J]) -> Result<(TaskVector, Option<Orientation>), KinematicsError> {
        Ok((self.forward(q)?, None))
    }

    /// True for a mapping that commands a full orientation (design §14):
    /// it measures one ([`measure`](Self::measure))
    /// and takes one ([`set_orientation_command`](Self::set_orientation_command)),
    /// so the kernel may run its orientation stage
    /// ([`OrientationConfig::enabled`](crate::orientation::OrientationConfig::enabled)).
    /// Default false (the gantry: `Kernel::new` refuses the stage).
    const ORIENTATION: bool = false;

    /// The orientation stage's command for the next [`command`](Self::command):
    /// the commanded orientation q_c and its angular velocity in the world
    /// frame. The write phase calls it before every `command` while the
    /// stage runs (and never otherwise). The default ignores it.
    fn set_orientation_command(&mut self, command: &OrientationCommand) {
        let _ = command;
    }
}

/// Parameters of a Cartesian gantry (x, y, z, yaw: one joint per axis).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct GantryConfig {
    /// Scale s_i (task units per joint unit); must be non-zero.
    pub scale: [f64; 4],
    /// Offset o_i (task units).
    pub offset: [f64; 4],
    /// Lower joint limits.
    pub joint_min: [f64; 4],
    /// Upper joint limits.
    pub joint_max: [f64; 4],
}

impl Default for GantryConfig {
    /// Unit scale, zero offset, ±1 m prismatic and ±π yaw.
    fn default() -> Self {
        GantryConfig {
            scale: [1.0; 4],
            offset: [0.0; 4],
            joint_min: [-1.0, -1.0, -1.0, -core::f64::consts::PI],
            joint_max: [1.0, 1.0, 1.0, core::f64::consts::PI],
        }
    }
}

/// A Cartesian gantry. Construct with [`Gantry::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gantry {
    cfg: GantryConfig,
}

impl Gantry {
    /// A validated gantry.
    pub fn new(cfg: GantryConfig) -> Result<Self, ConfigError> {
        const S: [&str; 4] = [
            "gantry.scale[x]",
            "gantry.scale[y]",
            "gantry.scale[z]",
            "gantry.scale[yaw]",
        ];
        const O: [&str; 4] = [
            "gantry.offset[x]",
            "gantry.offset[y]",
            "gantry.offset[z]",
            "gantry.offset[yaw]",
        ];
        const L: [&str; 4] = [
            "gantry.joint_min[x]",
            "gantry.joint_min[y]",
            "gantry.joint_min[z]",
            "gantry.joint_min[yaw]",
        ];
        let rows = S
            .iter()
            .zip(O.iter())
            .zip(L.iter())
            .zip(cfg.scale.iter().zip(cfg.offset.iter()))
            .zip(cfg.joint_min.iter().zip(cfg.joint_max.iter()));
        for ((((sn, on), ln), (s, o)), (lo, hi)) in rows {
            finite(sn, *s)?;
            if *s == 0.0 {
                return Err(ConfigError::new(sn, "must be non-zero"));
            }
            finite(on, *o)?;
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(ConfigError::new(
                    ln,
                    "joint limits must be finite with min < max",
                ));
            }
        }
        Ok(Gantry { cfg })
    }

    /// The configuration.
    pub fn config(&self) -> &GantryConfig {
        &self.cfg
    }
}

impl Kinematics<4> for Gantry {
    fn forward(&self, q: &[f64; 4]) -> Result<TaskVector, KinematicsError> {
        let mut x = [0.0; 4];
        for (i, xi) in x.iter_mut().enumerate() {
            let qi = q.get(i).copied().unwrap_or(f64::NAN);
            let s = self.cfg.scale.get(i).copied().unwrap_or(1.0);
            let o = self.cfg.offset.get(i).copied().unwrap_or(0.0);
            *xi = s * qi + o;
            if !xi.is_finite() {
                return Err(KinematicsError::NonFinite);
            }
        }
        Ok(x)
    }

    fn inverse(&self, x: &TaskVector) -> Result<[f64; 4], KinematicsError> {
        let mut q = [0.0; 4];
        for (i, qi) in q.iter_mut().enumerate() {
            let xi = x.get(i).copied().unwrap_or(f64::NAN);
            let s = self.cfg.scale.get(i).copied().unwrap_or(1.0);
            let o = self.cfg.offset.get(i).copied().unwrap_or(0.0);
            *qi = (xi - o) / s;
            if !qi.is_finite() {
                return Err(KinematicsError::NonFinite);
            }
            let lo = self
                .cfg
                .joint_min
                .get(i)
                .copied()
                .unwrap_or(f64::NEG_INFINITY);
            let hi = self.cfg.joint_max.get(i).copied().unwrap_or(f64::INFINITY);
            if *qi < lo || *qi > hi {
                return Err(KinematicsError::JointLimit(i));
            }
        }
        Ok(q)
    }

    fn inverse_velocity(
        &self,
        _x: &TaskVector,
        xdot: &TaskVector,
    ) -> Result<[f64; 4], KinematicsError> {
        let mut qd = [0.0; 4];
        for (i, v) in qd.iter_mut().enumerate() {
            let s = self.cfg.scale.get(i).copied().unwrap_or(1.0);
            *v = xdot.get(i).copied().unwrap_or(f64::NAN) / s;
            if !v.is_finite() {
                return Err(KinematicsError::NonFinite);
            }
        }
        Ok(qd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_limits() {
        let g = Gantry::new(GantryConfig {
            scale: [2.0, -1.0, 0.5, 1.0],
            offset: [0.1, 0.2, 0.3, 0.0],
            ..GantryConfig::default()
        })
        .unwrap();
        let q = [0.25, -0.5, 0.75, 1.0];
        let x = g.forward(&q).unwrap();
        assert_eq!(x, [0.6, 0.7, 0.675, 1.0]);
        let q2 = g.inverse(&x).unwrap();
        for i in 0..4 {
            assert!((q[i] - q2[i]).abs() < 1e-15);
        }
        assert_eq!(
            g.inverse(&[10.0, 0.0, 0.3, 0.0]),
            Err(KinematicsError::JointLimit(0))
        );
        assert_eq!(
            g.forward(&[f64::NAN, 0.0, 0.0, 0.0]),
            Err(KinematicsError::NonFinite)
        );
        assert_eq!(
            g.inverse_velocity(&x, &[1.0, 1.0, 1.0, 1.0]).unwrap(),
            [0.5, -1.0, 2.0, 1.0]
        );
    }

    #[test]
    fn default_command_is_inverse_and_inverse_velocity_bit_for_bit() {
        let mut g = Gantry::new(GantryConfig {
            scale: [2.0, -1.0, 0.5, 3.0],
            offset: [0.1, 0.2, 0.3, 0.0],
            ..GantryConfig::default()
        })
        .unwrap();
        let x = [0.31, 0.55, 0.42, 0.7];
        let v = [0.1, -0.2, 0.3, 0.05];
        let before = g;
        g.sync(&[0.5, 0.5, 0.5, 0.5]);
        assert_eq!(g, before, "sync does nothing by default");
        let (q, qd) = g.command(&x, &v, 1e-3).unwrap();
        let (q2, qd2) = (g.inverse(&x).unwrap(), g.inverse_velocity(&x, &v).unwrap());
        for i in 0..4 {
            assert_eq!(q[i].to_bits(), q2[i].to_bits());
            assert_eq!(qd[i].to_bits(), qd2[i].to_bits());
        }
        assert_eq!(
            g.command(&[10.0, 0.0, 0.3, 0.0], &v, 1e-3),
            Err(KinematicsError::JointLimit(0))
        );
    }

    #[test]
    fn rejects_zero_scale() {
        let cfg = GantryConfig {
            scale: [1.0, 0.0, 1.0, 1.0],
            ..GantryConfig::default()
        };
        assert_eq!(Gantry::new(cfg).unwrap_err().field, "gantry.scale[y]");
    }
}
