//! Forward kinematics of a [`Chain`] (design §13): the flange pose ⁰T_F =
//! ⁰T₁(q₁) · ¹T₂(q₂) ⋯ ᴺ⁻¹T_N(q_N) · ᴺT_F.
//!
//! One sweep from the base composes the rows in place. With the columns
//! (u, v, w) of the rotation so far and the origin p, one row
//! (cα, sα of α_{i−1}; cθ, sθ of θᵢ) is
//!
//! ```text
//! x' = u,  y' = cα v + sα w,  z' = −sα v + cα w          (· Rot_x(α))
//! p ← p + a u + d z'                                      (Trans_x(a), Trans_z(d))
//! u ← cθ x' + sθ y',  v ← −sθ x' + cθ y',  w ← z'         (· Rot_z(θ))
//! ```
//!
//! and the sweep also keeps each joint's axis zᵢ = w and origin pᵢ = p for
//! the Jacobian ([`crate::kinematics::jacobian`]).

use nalgebra::{Matrix3, Vector3};

use super::chain::ArmError;
use super::chain::Chain;

/// A rigid transform: `rotation` (orthonormal, the frame's axes as columns
/// in base coordinates) and `translation` (its origin in the base frame, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation matrix ⁰R_F.
    pub rotation: Matrix3<f64>,
    /// Origin ⁰p_F, m.
    pub translation: Vector3<f64>,
}

/// The joint frames of one sweep: each joint's axis and origin, and the
/// flange pose, all in base coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frames<const N: usize> {
    /// zᵢ: the unit axis of joint i.
    pub axes: [Vector3<f64>; N],
    /// pᵢ: the origin of frame i (a point on joint i's axis), m.
    pub origins: [Vector3<f64>; N],
    /// The flange pose.
    pub flange: Pose,
}

/// The first non-finite joint position, if any.
pub(crate) fn check_q<const N: usize>(q: &[f64; N]) -> Result<(), ArmError> {
    match q.iter().position(|v| !v.is_finite()) {
        Some(joint) => Err(ArmError::NonFinite {
            input: "q",
            index: joint,
        }),
        None => Ok(()),
    }
}

struct Frame {
    u: Vector3<f64>,
    v: Vector3<f64>,
    w: Vector3<f64>,
    p: Vector3<f64>,
}

impl Frame {
    #[inline(always)]
    fn row(&mut self, (ca, sa): (f64, f64), a: f64, d: f64, (ct, st): (f64, f64)) {
        let y = self.v * ca + self.w * sa;
        let z = self.w * ca - self.v * sa;
        self.p += self.u * a + z * d;
        let u = self.u * ct + y * st;
        self.v = y * ct - self.u * st;
        self.u = u;
        self.w = z;
    }

    fn pose(&self) -> Pose {
        Pose {
            rotation: Matrix3::from_columns(&[self.u, self.v, self.w]),
            translation: self.p,
        }
    }
}

impl<const N: usize> Chain<N> {
    /// Every joint frame and the flange pose at `q` (rad). A non-finite
    /// `q` is an error naming the joint. Positions outside the limits are
    /// computed (forward kinematics is defined everywhere).
    #[inline]
    pub fn frames(&self, q: &[f64; N]) -> Result<Frames<N>, ArmError> {
        check_q(q)?;
        Ok(self.sweep(q))
    }

    /// The sweep of [`Chain::frames`] for a `q` already checked finite.
    #[inline]
    pub(crate) fn sweep(&self, q: &[f64; N]) -> Frames<N> {
        let mut f = Frame {
            u: Vector3::x(),
            v: Vector3::y(),
            w: Vector3::z(),
            p: Vector3::zeros(),
        };
        let mut axes = [Vector3::zeros(); N];
        let mut origins = [Vector3::zeros(); N];
        for ((((row, tw), qi), axis), origin) in self
            .rows()
            .iter()
            .zip(self.twist.iter())
            .zip(q.iter())
            .zip(axes.iter_mut())
            .zip(origins.iter_mut())
        {
            let (s, c) = libm::sincos(qi + row.theta_offset);
            f.row(*tw, row.a, row.d, (c, s));
            *axis = f.w;
            *origin = f.p;
        }
        self.flange_row(&mut f);
        Frames {
            axes,
            origins,
            flange: f.pose(),
        }
    }

    #[inline(always)]
    fn flange_row(&self, f: &mut Frame) {
        let fl = self.flange();
        let (ftw, fth) = self.flange_trig;
        f.row(ftw, fl.a, fl.d, fth);
    }

    /// The flange pose at `q` (rad); a non-finite `q` is an error naming the
    /// joint.
    pub fn forward(&self, q: &[f64; N]) -> Result<Pose, ArmError> {
        check_q(q)?;
        let mut f = Frame {
            u: Vector3::x(),
            v: Vector3::y(),
            w: Vector3::z(),
            p: Vector3::zeros(),
        };
        for ((row, tw), qi) in self.rows().iter().zip(self.twist.iter()).zip(q.iter()) {
            let (s, c) = libm::sincos(qi + row.theta_offset);
            f.row(*tw, row.a, row.d, (c, s));
        }
        self.flange_row(&mut f);
        Ok(f.pose())
    }
}

#[cfg(test)]
mod tests {
    use super::super::chain::{ChainSpec, DhRow, JointLimits};
    use super::*;

    /// A planar two-link arm (l₁ = 0.5, l₂ = 0.3): the textbook closed form.
    fn planar() -> Chain<2> {
        Chain::new(ChainSpec {
            rows: [
                DhRow::new(0.0, 0.0, 0.0, 0.0),
                DhRow::new(0.0, 0.5, 0.0, 0.0),
            ],
            flange: DhRow::new(0.0, 0.3, 0.0, 0.0),
            limits: [JointLimits::symmetric(3.0, 1.0, 1.0); 2],
        })
        .unwrap()
    }

    #[test]
    fn planar_two_link_matches_the_closed_form() {
        let c = planar();
        for &(a, b) in &[(0.0, 0.0), (0.3, -1.2), (2.0, 0.7)] {
            let p = c.forward(&[a, b]).unwrap();
            let x = 0.5 * libm::cos(a) + 0.3 * libm::cos(a + b);
            let y = 0.5 * libm::sin(a) + 0.3 * libm::sin(a + b);
            assert!((p.translation - Vector3::new(x, y, 0.0)).norm() < 1e-15);
            assert!((p.rotation[(0, 0)] - libm::cos(a + b)).abs() < 1e-15);
            assert!((p.rotation.determinant() - 1.0).abs() < 1e-14);
        }
    }

    #[test]
    fn non_finite_joint_is_an_error_naming_it() {
        let e = planar().forward(&[0.0, f64::NAN]).unwrap_err();
        assert_eq!(
            e,
            ArmError::NonFinite {
                input: "q",
                index: 1
            }
        );
    }
}
