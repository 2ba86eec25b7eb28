//! An independent forward kinematics of the shipped arms, for the kernel's
//! arm tests: the classic (distal) DH tables as published, multiplied out
//! with nalgebra — not the kernel's modified-DH chain.

#![allow(dead_code)] // each test file uses its own part

use core::f64::consts::FRAC_PI_2;
use nalgebra::{Matrix3, Matrix4, Rotation3, UnitQuaternion, Vector3};

/// Classic DH rows (d, a, α) as published (see `kinematics::arms`).
pub const IIWA_CLASSIC: [(f64, f64, f64); 7] = [
    (0.36, 0.0, -FRAC_PI_2),
    (0.0, 0.0, FRAC_PI_2),
    (0.42, 0.0, FRAC_PI_2),
    (0.0, 0.0, -FRAC_PI_2),
    (0.40, 0.0, -FRAC_PI_2),
    (0.0, 0.0, FRAC_PI_2),
    (0.126, 0.0, 0.0),
];
pub const UR5E_CLASSIC: [(f64, f64, f64); 6] = [
    (0.1625, 0.0, FRAC_PI_2),
    (0.0, -0.425, 0.0),
    (0.0, -0.3922, 0.0),
    (0.1333, 0.0, FRAC_PI_2),
    (0.0997, 0.0, -FRAC_PI_2),
    (0.0996, 0.0, 0.0),
];

/// Tᵢ = Rz(θᵢ) Tz(dᵢ) Tx(aᵢ) Rx(αᵢ), multiplied out.
pub fn classic_fk(rows: &[(f64, f64, f64)], q: &[f64]) -> Matrix4<f64> {
    let mut t = Matrix4::identity();
    for (&(d, a, alpha), &th) in rows.iter().zip(q.iter()) {
        let (ct, st) = (th.cos(), th.sin());
        let (ca, sa) = (alpha.cos(), alpha.sin());
        #[rustfmt::skip]
        let ti = Matrix4::new(
            ct, -st * ca, st * sa, a * ct,
            st, ct * ca, -ct * sa, a * st,
            0.0, sa, ca, d,
            0.0, 0.0, 0.0, 1.0,
        );
        t *= ti;
    }
    t
}

pub fn rotation(t: &Matrix4<f64>) -> Matrix3<f64> {
    t.fixed_view::<3, 3>(0, 0).into_owned()
}

/// The angle of the rotation Aᵀ B (rad), from its quaternion.
pub fn angle_between(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let r = Rotation3::from_matrix_unchecked(a.transpose() * b);
    UnitQuaternion::from_rotation_matrix(&r).angle()
}

/// The origin of a transform.
pub fn origin(t: &Matrix4<f64>) -> Vector3<f64> {
    Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)])
}
