//! Orientation on SO(3): unit quaternions, the exponential and logarithm
//! maps to the rotation vector, the orientation error and the exact
//! integration of a constant angular velocity (design §14).
//!
//! Symbols, used by this module and its children:
//!
//! - `q` — an orientation, a unit quaternion (nalgebra's
//!   [`UnitQuaternion`]); `R(q)` its rotation matrix, mapping body-frame
//!   coordinates to world-frame coordinates. `q` and `−q` are the same
//!   orientation.
//! - `φ` — a rotation vector, `φ = θ u` with angle `θ = ‖φ‖` and unit axis
//!   `u`. `exp(φ)` is the rotation by `θ` about `u`; `log(q)` is its
//!   inverse, with `θ ∈ [0, π]`.
//! - `ω` — an angular velocity in the **body frame** (the frame of `q`).
//!
//! **Frame convention (body, right multiplication), used everywhere in the
//! orientation modules:** velocities and errors are body-frame vectors and
//! act on the right, `Ṙ = R [ω]×`. Hence
//!
//! ```text
//! q_{k+1} = q_k ⊗ exp(ω h)          (constant ω over a tick of length h, exact)
//! e_R     = log(q_d⁻¹ ⊗ q)          (= log(R_dᵀ R), the error of q to q_d)
//! ```
//!
//! `e_R` is the rotation that takes the desired frame onto the actual one,
//! written in the desired frame — and, because it is the axis of `R_dᵀ R`
//! (which leaves its own axis fixed), equally in the actual body frame. It
//! does not change when the world frame does (`q → g q`, `q_d → g q_d`), and
//! it turns with the body frame (`q → q p`, `q_d → q_d p` give
//! `e_R → R(p)ᵀ e_R`). No Euler angles appear anywhere.
//!
//! **Robustness.** [`log()`] uses `θ = 2 atan2(‖v‖, w)` (as nalgebra's
//! `scaled_axis` does) and a series for `θ/‖v‖` when `‖v‖` is small;
//! [`exp()`] a series for `sin(θ/2)/θ` when θ is small. Both are accurate to
//! rounding at every angle and never divide by zero. nalgebra's
//! `from_scaled_axis` and `scaled_axis` are the tests' reference; the
//! kernel's own maps add what a control law needs on top: a non-finite
//! input is an error (nalgebra passes NaN on), the norm cannot overflow
//! (nalgebra's `from_scaled_axis` of a rotation vector of size 1e300
//! returns NaN), and the π choice below is stated and tested.
//!
//! **The π ambiguity.** A rotation by exactly π about `u` is also one by π
//! about `−u`. [`log()`] first picks the quaternion sign with `w ≥ 0` (so
//! θ ≤ π); when `w = 0` exactly (θ = π) it keeps the sign of the vector part
//! as stored. The result is deterministic and finite, but the error's
//! direction flips as the rotation crosses π: a stiffness acting on `e_R`
//! turns the shorter way, and its restoring torque is bounded by `K π`.
//!
//! The executive runs these in its 1 kHz tick through the orientation
//! stage ([`stage`], the 6-D task space of a serial arm, off by default);
//! its orientation setpoints (plans in layout 3, [`setpoint`]) pull q_c
//! through the autonomous torque ([`blend`]) — those two work in the
//! **world frame**, as a planner states a turn. Design §14 lists what is
//! not built yet (orientation telemetry and a workspace limit).

pub mod admittance;
pub mod blend;
pub mod limits;
pub mod setpoint;
pub mod stage;

pub use stage::{OrientationCommand, OrientationConfig, OrientationStage};

pub use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// An orientation (body → world), a unit quaternion.
pub type Orientation = UnitQuaternion<f64>;

/// A rotation vector or a body-frame angular quantity (rad, rad/s, N·m …).
pub type Vec3 = Vector3<f64>;

/// A non-finite value reached an orientation function.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NonFinite {
    /// Which input was not finite.
    pub what: &'static str,
}

impl core::fmt::Display for NonFinite {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "non-finite {}", self.what)
    }
}

/// Below this angle (rad) the series for `sin(θ/2)/θ` is used; its first
/// neglected term is below 1e-20 relative there.
const EXP_SERIES_BELOW: f64 = 1e-3;
/// Below this ratio `‖v‖/w` the series for `atan(x)/x` is used; its first
/// neglected term is below 2e-19 relative there.
const LOG_SERIES_BELOW: f64 = 1e-3;

fn vec_is_finite(v: &Vec3) -> bool {
    v.iter().all(|c| c.is_finite())
}

fn quat_is_finite(q: &Orientation) -> bool {
    q.coords.iter().all(|c| c.is_finite())
}

/// The Euclidean norm without overflow for finite vectors of any size.
pub(crate) fn norm(v: &Vec3) -> f64 {
    let s = v.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if s == 0.0 || !s.is_finite() {
        return s;
    }
    let w = v / s;
    s * libm::sqrt(w.dot(&w))
}

/// `exp(φ)`: the orientation that rotates by `‖φ‖` about `φ/‖φ‖` (the
/// identity for φ = 0). Errors when a component is not finite.
pub fn exp(phi: &Vec3) -> Result<Orientation, NonFinite> {
    if !vec_is_finite(phi) {
        return Err(NonFinite {
            what: "rotation vector",
        });
    }
    let theta = norm(phi);
    let half = 0.5 * theta;
    // k = sin(θ/2)/θ
    let k = if theta < EXP_SERIES_BELOW {
        let t2 = theta * theta;
        0.5 - t2 / 48.0 + t2 * t2 / 3840.0
    } else if theta.is_finite() {
        libm::sin(half) / theta
    } else {
        0.0
    };
    let w = libm::cos(half);
    let q = Quaternion::new(w, k * phi.x, k * phi.y, k * phi.z);
    // |q| = 1 to rounding already; normalising removes the rounding drift.
    Ok(UnitQuaternion::new_normalize(q))
}

/// `log(q)`: the rotation vector `θ u` with `θ ∈ [0, π]` (the π ambiguity is
/// resolved as the module doc says). Errors when a component is not finite.
pub fn log(q: &Orientation) -> Result<Vec3, NonFinite> {
    if !quat_is_finite(q) {
        return Err(NonFinite { what: "quaternion" });
    }
    let (mut w, mut v) = (q.w, q.imag());
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let s = norm(&v);
    if s == 0.0 {
        return Ok(Vec3::zeros());
    }
    // θ/s with θ = 2 atan2(s, w).
    let factor = if w > 0.0 && s < LOG_SERIES_BELOW * w {
        let x = s / w;
        let x2 = x * x;
        2.0 / w * (1.0 - x2 / 3.0 + x2 * x2 / 5.0)
    } else {
        2.0 * libm::atan2(s, w) / s
    };
    Ok(v * factor)
}

/// The orientation error `e_R = log(q_d⁻¹ ⊗ q)` of `actual` to `desired`
/// (body frame, see the module doc).
pub fn error(desired: &Orientation, actual: &Orientation) -> Result<Vec3, NonFinite> {
    if !quat_is_finite(desired) {
        return Err(NonFinite {
            what: "desired orientation",
        });
    }
    log(&(desired.inverse() * actual))
}

/// Exact integration of a constant body-frame angular velocity `ω` over
/// `h` seconds: `q ⊗ exp(ω h)`. Errors when an input is not finite.
pub fn integrate(q: &Orientation, omega: &Vec3, h: f64) -> Result<Orientation, NonFinite> {
    if !quat_is_finite(q) {
        return Err(NonFinite { what: "quaternion" });
    }
    if !h.is_finite() {
        return Err(NonFinite { what: "time step" });
    }
    let step = exp(&(omega * h))?;
    let out = UnitQuaternion::new_normalize(q.into_inner() * step.into_inner());
    if quat_is_finite(&out) {
        Ok(out)
    } else {
        Err(NonFinite {
            what: "angular velocity",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;
    use proptest::prelude::*;

    fn skew(v: &Vec3) -> Matrix3<f64> {
        Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
    }

    /// Rodrigues' formula, the closed form of exp on rotation matrices.
    fn rodrigues(phi: &Vec3) -> Matrix3<f64> {
        let t = phi.norm();
        if t == 0.0 {
            return Matrix3::identity();
        }
        let k = skew(&(phi / t));
        Matrix3::identity() + k * t.sin() + k * k * (1.0 - t.cos())
    }

    fn rot_dist(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
        (a - b).abs().max()
    }

    #[test]
    fn exp_matches_rodrigues_and_nalgebra() {
        for phi in [
            Vec3::new(0.3, -0.2, 0.9),
            Vec3::new(1e-9, 2e-9, -1e-9),
            Vec3::new(0.0, 0.0, 3.0),
            Vec3::new(2.0, 2.0, -1.0),
            Vec3::new(1e-4, 0.0, 5e-4),
        ] {
            let q = exp(&phi).unwrap();
            let r = q.to_rotation_matrix().into_inner();
            assert!(rot_dist(&r, &rodrigues(&phi)) < 1e-15 * 8.0, "{phi:?}");
            let n = UnitQuaternion::from_scaled_axis(phi);
            assert!(q.coords.metric_distance(&n.coords) < 1e-15 * 4.0, "{phi:?}");
        }
    }

    #[test]
    fn exp_of_zero_is_identity_and_non_finite_errors() {
        assert_eq!(exp(&Vec3::zeros()).unwrap(), UnitQuaternion::identity());
        assert!(exp(&Vec3::new(f64::NAN, 0.0, 0.0)).is_err());
        assert!(exp(&Vec3::new(0.0, f64::INFINITY, 0.0)).is_err());
        let bad = UnitQuaternion::new_unchecked(Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
        assert!(log(&bad).is_err());
        assert!(integrate(&UnitQuaternion::identity(), &Vec3::x(), f64::NAN).is_err());
        assert!(error(&bad, &UnitQuaternion::identity()).is_err());
    }

    #[test]
    fn log_is_accurate_near_zero() {
        // θ = 2e-9: exp then log returns φ to rounding.
        let phi = Vec3::new(1e-9, -1e-9, 1e-9);
        let back = log(&exp(&phi).unwrap()).unwrap();
        assert!((back - phi).norm() <= 1e-15 * phi.norm(), "{back:?}");
        // Either side of both series thresholds: round trip to rounding.
        for t in [
            EXP_SERIES_BELOW * 0.9999,
            EXP_SERIES_BELOW * 1.0001,
            2.0 * LOG_SERIES_BELOW * 0.9999,
            2.0 * LOG_SERIES_BELOW * 1.0001,
        ] {
            let phi = Vec3::new(0.6, 0.0, 0.8) * t;
            let q = exp(&phi).unwrap();
            let r = q.to_rotation_matrix().into_inner();
            assert!(rot_dist(&r, &rodrigues(&phi)) < 4e-16, "{t}");
            assert!((log(&q).unwrap() - phi).norm() < 1e-18, "{t}");
        }
    }

    #[test]
    fn log_near_and_at_pi() {
        // Just below π: the angle and axis come back.
        for d in [1e-3, 1e-8, 1e-12] {
            let u = Vec3::new(1.0, 2.0, -2.0) / 3.0;
            let phi = u * (core::f64::consts::PI - d);
            let back = log(&exp(&phi).unwrap()).unwrap();
            assert!((back - phi).norm() < 1e-13, "d={d}: {back:?}");
        }
        // Exactly π (w = 0): the stored vector part's sign is kept.
        let q = UnitQuaternion::new_unchecked(Quaternion::new(0.0, 0.0, 0.0, 1.0));
        let v = log(&q).unwrap();
        assert!((v - Vec3::new(0.0, 0.0, core::f64::consts::PI)).norm() < 1e-15);
        let q = UnitQuaternion::new_unchecked(Quaternion::new(0.0, 0.0, 0.0, -1.0));
        let v = log(&q).unwrap();
        assert!((v + Vec3::new(0.0, 0.0, core::f64::consts::PI)).norm() < 1e-15);
        // Just past π: the shorter way, θ ≤ π, axis flipped.
        let phi = Vec3::z() * (core::f64::consts::PI + 0.1);
        let v = log(&exp(&phi).unwrap()).unwrap();
        assert!((v + Vec3::z() * (core::f64::consts::PI - 0.1)).norm() < 1e-14);
        // −q is the same orientation and has the same log.
        let q = exp(&Vec3::new(0.4, 0.1, -0.3)).unwrap();
        let neg = UnitQuaternion::new_unchecked(-q.into_inner());
        assert!((log(&neg).unwrap() - log(&q).unwrap()).norm() < 1e-15);
    }

    #[test]
    fn norm_does_not_overflow() {
        let v = Vec3::new(1e300, -1e300, 0.0);
        assert!((norm(&v) / 1e300 - core::f64::consts::SQRT_2).abs() < 1e-15);
        assert_eq!(norm(&Vec3::zeros()), 0.0);
        assert!((norm(&Vec3::new(3e-200, 4e-200, 0.0)) / 5e-200 - 1.0).abs() < 1e-15);
        // A huge finite rotation vector still gives a unit quaternion;
        // nalgebra's norm overflows there and its map returns NaN.
        let big = Vec3::new(1e300, 1e300, 1e300);
        let q = exp(&big).unwrap();
        assert!((q.norm() - 1.0).abs() < 1e-15);
        assert!(q.coords.iter().all(|c| c.is_finite()));
        let n = UnitQuaternion::from_scaled_axis(big);
        assert!(n.coords.iter().any(|c| !c.is_finite()));
    }

    #[test]
    fn integrate_is_exact_for_constant_omega() {
        // Against Rodrigues: R(q₀) exp([ω h]×).
        let q0 = exp(&Vec3::new(0.2, -0.7, 0.4)).unwrap();
        let w = Vec3::new(3.0, -1.0, 2.0);
        let h = 0.05;
        let q1 = integrate(&q0, &w, h).unwrap();
        let want = q0.to_rotation_matrix().into_inner() * rodrigues(&(w * h));
        assert!(rot_dist(&q1.to_rotation_matrix().into_inner(), &want) < 1e-15 * 8.0);
        // And against a dense RK4 of q̇ = ½ q ⊗ (0, ω) (body frame).
        let mut q = q0.into_inner();
        let n = 50_000;
        let dt = h / n as f64;
        let f = |q: &Quaternion<f64>| q * Quaternion::from_imag(w) * 0.5;
        for _ in 0..n {
            let k1 = f(&q);
            let k2 = f(&(q + k1 * (dt / 2.0)));
            let k3 = f(&(q + k2 * (dt / 2.0)));
            let k4 = f(&(q + k3 * dt));
            q += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        }
        assert!((q - q1.into_inner()).norm() < 1e-13);
    }

    fn angle(max: f64) -> impl Strategy<Value = Vec3> {
        (
            -1.0f64..1.0,
            -1.0f64..1.0,
            -1.0f64..1.0,
            prop_oneof![0.0f64..max, 0.0f64..1e-6, Just(0.0)],
        )
            .prop_map(|(x, y, z, t)| {
                let v = Vec3::new(x, y, z);
                let n = v.norm();
                if n < 1e-9 {
                    Vec3::zeros()
                } else {
                    v / n * t
                }
            })
    }

    fn orientation() -> impl Strategy<Value = Orientation> {
        angle(core::f64::consts::PI - 2e-3).prop_map(|p| exp(&p).unwrap())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn exp_log_round_trip(phi in angle(core::f64::consts::PI - 1e-6)) {
            let q = exp(&phi).unwrap();
            prop_assert!((q.norm() - 1.0).abs() < 1e-15);
            let back = log(&q).unwrap();
            prop_assert!((back - phi).norm() <= 1e-14 * phi.norm().max(1e-9), "{:?} {:?}", phi, back);
            // log ∘ exp on the quaternion side too (up to the sign of q).
            let again = exp(&back).unwrap();
            prop_assert!(again.angle_to(&q) < 1e-7 || again.coords.metric_distance(&q.coords) < 1e-14);
        }

        #[test]
        fn log_agrees_with_nalgebra_away_from_zero(phi in angle(3.1)) {
            prop_assume!(phi.norm() > 1e-2);
            let q = UnitQuaternion::from_scaled_axis(phi);
            prop_assert!((log(&q).unwrap() - q.scaled_axis()).norm() < 1e-12);
        }

        #[test]
        fn error_is_invariant_to_the_world_frame(g in orientation(), qd in orientation(), q in orientation()) {
            let e = error(&qd, &q).unwrap();
            let eg = error(&(g * qd), &(g * q)).unwrap();
            prop_assume!(e.norm() < 3.1); // away from the π flip
            prop_assert!((e - eg).norm() < 1e-12, "{:?} {:?}", e, eg);
        }

        #[test]
        fn error_turns_with_the_body_frame(p in orientation(), qd in orientation(), q in orientation()) {
            let e = error(&qd, &q).unwrap();
            prop_assume!(e.norm() < 3.1);
            let ep = error(&(qd * p), &(q * p)).unwrap();
            let want = p.inverse() * e; // R(p)ᵀ e
            prop_assert!((ep - want).norm() < 1e-12, "{:?} {:?}", ep, want);
        }

        #[test]
        fn error_recovers_the_applied_rotation(qd in orientation(), phi in angle(3.1)) {
            // q = q_d exp(φ) ⇒ e_R = φ.
            let q = qd * exp(&phi).unwrap();
            prop_assert!((error(&qd, &q).unwrap() - phi).norm() < 1e-12);
        }

        #[test]
        fn integrate_stays_unit_and_finite(q in orientation(), w in proptest::array::uniform3(-1e6f64..1e6), h in 0.0f64..0.1) {
            let q1 = integrate(&q, &Vec3::from(w), h).unwrap();
            prop_assert!((q1.norm() - 1.0).abs() < 1e-15 * 4.0);
            prop_assert!(q1.coords.iter().all(|c| c.is_finite()));
        }
    }
}
