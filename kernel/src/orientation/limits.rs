//! Angular limits: angular velocity, acceleration and jerk of the commanded
//! body-frame angular velocity, and the torque into the rotational
//! admittance (design §14).
//!
//! The translational safety layer (design §2) limits each axis on its own;
//! a rotation has no meaningful per-axis bound (the axes are those of a
//! moving frame), so these limits act on norms and keep the direction.
//! [`AngularLimiter`] owns the commanded `(ω, α)` and moves it each tick h
//! toward the demanded ω_d so that, whatever comes in:
//!
//! - `‖ω‖ ≤ ω_max` (the demand is scaled onto the ball, direction kept);
//! - `‖α‖ ≤ α_max` with `α_k = (ω_k − ω_{k−1})/h`;
//! - `‖α_k − α_{k−1}‖/h ≤ j_max`;
//! - every value is finite.
//!
//! The step mirrors the translational one in norms: with `e = ω_target − ω`,
//! the acceleration demand is `a* = e/‖e‖ · min(√(2 j_max ‖e‖), ‖e‖/h)`; its
//! change from α is scaled to at most `j_max h` (direction of the change
//! kept), then α to at most `α_max` (a projection onto a ball that contains
//! the previous α, so it does not enlarge the change: projections onto a
//! convex set are non-expansive).
//!
//! In 3-D the acceleration can lag behind a turning `e`, and the velocity
//! would then overshoot the ball by more than a jerk-limited α can catch (a
//! plain projection of ω onto the ball broke the jerk bound by up to 6.6×
//! in the tracking test). So the limiter keeps a **braking invariant**:
//! from every commanded state, ramping α down to zero at `j_max` (direction
//! fixed: α − j h â, α − 2 j h â, …) keeps ω inside the ball. A candidate α
//! that breaks it is pulled back toward the braking step (which keeps it by
//! construction) by bisection along the segment between them; both ends lie
//! in the jerk and acceleration balls, so the result does too. The velocity
//! bound then never needs more than the jerk bound allows;
//! [`angular_flag::JERK_OVERRIDDEN`] remains only as the report of a final
//! rounding guard (no test has raised it).
//!
//! [`AngularLimiter::limit_torque`] scales the torque `τ` to at most
//! `τ_max` (direction kept) and reports a protective-stop request when
//! `‖τ‖` exceeds `τ_trip` (the translational layer's torque trip, now on the
//! torque's norm).
//!
//! In the kernel's tick it runs inside the orientation stage
//! ([`stage`](super::stage)), on the body-frame ω of the commanded
//! orientation.

use super::{norm, Vec3};
use crate::config::{positive, ConfigError};

/// What acted in one angular-limit step, as bits. The bits with a
/// translational meaning have the values of `tandem_hal::msg::safety_flag`.
pub mod angular_flag {
    /// ‖ω‖ was limited.
    pub const VELOCITY: u32 = 1 << 0;
    /// ‖α‖ was limited.
    pub const ACCELERATION: u32 = 1 << 1;
    /// The change of α was limited by the jerk bound.
    pub const JERK: u32 = 1 << 2;
    /// A non-finite value was caught (and replaced by zero).
    pub const NON_FINITE: u32 = 1 << 6;
    /// The velocity bound needed a change of α above the jerk bound.
    pub const JERK_OVERRIDDEN: u32 = 1 << 7;
    /// ‖τ‖ was scaled down to τ_max.
    pub const TORQUE: u32 = 1 << 16;
    /// ‖τ‖ exceeded τ_trip: a protective stop is requested.
    pub const TORQUE_TRIP: u32 = 1 << 17;
}

/// The angular limits.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct AngularLimits {
    /// ω_max (rad/s).
    pub max_velocity: f64,
    /// α_max (rad/s²).
    pub max_acceleration: f64,
    /// j_max (rad/s³).
    pub max_jerk: f64,
    /// τ_max (N·m): larger torques are scaled down to it.
    pub max_torque: f64,
    /// τ_trip ≥ τ_max (N·m): above it, a protective stop is requested.
    pub trip_torque: f64,
}

impl Default for AngularLimits {
    /// The translational layer's yaw limits (1 rad/s, 4 rad/s², 80 rad/s³,
    /// 15 N·m trip), with the torque saturating at 10 N·m.
    fn default() -> Self {
        AngularLimits {
            max_velocity: 1.0,
            max_acceleration: 4.0,
            max_jerk: 80.0,
            max_torque: 10.0,
            trip_torque: 15.0,
        }
    }
}

impl AngularLimits {
    /// Check every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_with(&FIELDS)
    }

    /// [`validate`](Self::validate), reporting errors under the given
    /// field names.
    pub(crate) fn validate_with(&self, f: &LimitFields) -> Result<(), ConfigError> {
        positive(f.max_velocity, self.max_velocity)?;
        positive(f.max_acceleration, self.max_acceleration)?;
        positive(f.max_jerk, self.max_jerk)?;
        positive(f.max_torque, self.max_torque)?;
        positive(f.trip_torque, self.trip_torque)?;
        if self.trip_torque < self.max_torque {
            return Err(ConfigError::new(f.trip_torque, "must be >= max_torque"));
        }
        Ok(())
    }
}

/// The names [`AngularLimits`]' fields are reported under.
pub(crate) struct LimitFields {
    pub(crate) max_velocity: &'static str,
    pub(crate) max_acceleration: &'static str,
    pub(crate) max_jerk: &'static str,
    pub(crate) max_torque: &'static str,
    pub(crate) trip_torque: &'static str,
    pub(crate) dt: &'static str,
}

/// The standalone names (`angular_limits.…`).
const FIELDS: LimitFields = LimitFields {
    max_velocity: "angular_limits.max_velocity",
    max_acceleration: "angular_limits.max_acceleration",
    max_jerk: "angular_limits.max_jerk",
    max_torque: "angular_limits.max_torque",
    trip_torque: "angular_limits.trip_torque",
    dt: "angular_limits.dt",
};

/// The commanded angular motion of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AngularCommand {
    /// Commanded body-frame angular velocity ω (rad/s).
    pub velocity: Vec3,
    /// Commanded angular acceleration α = (ω_k − ω_{k−1})/h (rad/s²).
    pub acceleration: Vec3,
    /// [`angular_flag`] bits that acted.
    pub flags: u32,
}

/// A limited torque.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LimitedTorque {
    /// The torque to use: finite, ‖τ‖ ≤ τ_max (zero if the input was not
    /// finite).
    pub torque: Vec3,
    /// [`angular_flag`] bits: `TORQUE`, `TORQUE_TRIP`, `NON_FINITE`.
    pub flags: u32,
    /// ‖τ‖ exceeded τ_trip, or τ was not finite: stop.
    pub trip: bool,
}

/// `v` scaled to norm at most `r` (direction kept); `true` if it was.
fn onto_ball(v: Vec3, r: f64) -> (Vec3, bool) {
    let n = norm(&v);
    if n > r {
        (v * (r / n), true)
    } else {
        (v, false)
    }
}

/// The angular limiter. Construct with [`AngularLimiter::new`].
#[derive(Debug, Clone)]
pub struct AngularLimiter {
    cfg: AngularLimits,
    h: f64,
    omega: Vec3,
    alpha: Vec3,
}

impl AngularLimiter {
    /// A limiter at rest.
    pub fn new(cfg: AngularLimits, h: f64) -> Result<Self, ConfigError> {
        Self::with_fields(cfg, h, &FIELDS)
    }

    /// [`new`](Self::new), reporting errors under the given field names
    /// (the kernel's `orientation.limits.…`).
    pub(crate) fn with_fields(
        cfg: AngularLimits,
        h: f64,
        fields: &LimitFields,
    ) -> Result<Self, ConfigError> {
        cfg.validate_with(fields)?;
        positive(fields.dt, h)?;
        Ok(AngularLimiter {
            cfg,
            h,
            omega: Vec3::zeros(),
            alpha: Vec3::zeros(),
        })
    }

    /// The limits.
    pub fn config(&self) -> &AngularLimits {
        &self.cfg
    }

    /// Put the commanded motion at rest.
    pub fn reset(&mut self) {
        self.omega = Vec3::zeros();
        self.alpha = Vec3::zeros();
    }

    /// The commanded `(ω, α)`.
    pub fn state(&self) -> (Vec3, Vec3) {
        (self.omega, self.alpha)
    }

    /// One tick toward the demanded angular velocity `demand` (toward zero
    /// when `stop`, or when the demand is not finite — flagged).
    pub fn step(&mut self, demand: &Vec3, stop: bool) -> AngularCommand {
        let mut flags = 0u32;
        let (h, c) = (self.h, self.cfg);
        let mut target = Vec3::zeros();
        if !stop {
            if demand.iter().all(|v| v.is_finite()) {
                target = *demand;
            } else {
                flags |= angular_flag::NON_FINITE;
            }
        }
        let (target, hit) = onto_ball(target, c.max_velocity);
        if hit {
            flags |= angular_flag::VELOCITY;
        }
        let (w, a) = (self.omega, self.alpha);
        let e = target - w;
        let en = norm(&e);
        let a_star = if en > 0.0 {
            e * (libm::sqrt(2.0 * c.max_jerk * en).min(en / h) / en)
        } else {
            Vec3::zeros()
        };
        let jh = c.max_jerk * h;
        let (da, hit) = onto_ball(a_star - a, jh);
        if hit {
            flags |= angular_flag::JERK;
        }
        let (mut a_new, hit) = onto_ball(a + da, c.max_acceleration);
        if hit {
            flags |= angular_flag::ACCELERATION;
        }
        // Keep the braking invariant: ramping α down to zero at j_max from
        // the new state stays inside the velocity ball. The candidate is
        // taken if it keeps it; else the largest fraction of the way from
        // the braking step (which always keeps it) toward the candidate
        // that does, by bisection.
        if !self.brakes_inside(&w, &a_new) {
            flags |= angular_flag::VELOCITY;
            let an = norm(&a);
            let brake = if an > jh {
                a * (1.0 - jh / an)
            } else {
                Vec3::zeros()
            };
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if self.brakes_inside(&w, &(brake + (a_new - brake) * mid)) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            a_new = brake + (a_new - brake) * lo;
        }
        let mut w_new = w + a_new * h;
        // Rounding guard: the invariant keeps ‖ω‖ ≤ ω_max to rounding.
        let (w_ball, out) = onto_ball(w_new, c.max_velocity);
        if out {
            w_new = w_ball;
            a_new = (w_new - w) / h;
            if norm(&(a_new - a)) > jh * (1.0 + 1e-9) {
                flags |= angular_flag::JERK_OVERRIDDEN;
            }
        }
        let (w_new, a_new) = if w_new.iter().chain(a_new.iter()).all(|v| v.is_finite()) {
            (w_new, a_new)
        } else {
            // Unreachable with finite state; kept as the last guard.
            flags |= angular_flag::NON_FINITE;
            (w, Vec3::zeros())
        };
        self.omega = w_new;
        self.alpha = a_new;
        AngularCommand {
            velocity: w_new,
            acceleration: a_new,
            flags,
        }
    }

    /// Whether, after a step with acceleration `alpha` from `omega`, the
    /// discrete ramp of α down to zero at j_max (α − j h â, α − 2 j h â, …)
    /// keeps ω inside the velocity ball. The ramp moves ω along a straight
    /// line, so checking its two ends suffices (the norm is convex).
    fn brakes_inside(&self, omega: &Vec3, alpha: &Vec3) -> bool {
        let (h, jh, vmax) = (self.h, self.cfg.max_jerk * self.h, self.cfg.max_velocity);
        let next = omega + alpha * h;
        let an = norm(alpha);
        // S = Σ_{i≥1} max(‖α‖ − i j h, 0) = n ‖α‖ − j h n(n+1)/2, n = ⌊‖α‖/(j h)⌋.
        let n = libm::floor(an / jh);
        let sum = n * an - jh * n * (n + 1.0) * 0.5;
        let end = if an > 0.0 {
            next + alpha * (h * sum.max(0.0) / an)
        } else {
            next
        };
        // A margin of 1e-12 relative keeps rounding off the ball's edge.
        let r = vmax * (1.0 - 1e-12);
        norm(&next) <= r && norm(&end) <= r
    }

    /// Limit the torque `tau` into the rotational admittance.
    pub fn limit_torque(&self, tau: &Vec3) -> LimitedTorque {
        if !tau.iter().all(|v| v.is_finite()) {
            return LimitedTorque {
                torque: Vec3::zeros(),
                flags: angular_flag::NON_FINITE,
                trip: true,
            };
        }
        let mut flags = 0;
        let n = norm(tau);
        let trip = n > self.cfg.trip_torque;
        if trip {
            flags |= angular_flag::TORQUE_TRIP;
        }
        let (torque, hit) = onto_ball(*tau, self.cfg.max_torque);
        if hit {
            flags |= angular_flag::TORQUE;
        }
        LimitedTorque {
            torque,
            flags,
            trip,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const H: f64 = 1e-3;

    fn limiter() -> AngularLimiter {
        AngularLimiter::new(AngularLimits::default(), H).unwrap()
    }

    /// The guarantees of the module doc, checked on one step.
    fn check(c: &AngularLimits, prev: &AngularCommand, o: &AngularCommand) {
        assert!(o
            .velocity
            .iter()
            .chain(o.acceleration.iter())
            .all(|v| v.is_finite()));
        assert!(
            o.velocity.norm() <= c.max_velocity * (1.0 + 1e-12),
            "{:?}",
            o
        );
        assert!(
            o.acceleration.norm() <= c.max_acceleration * (1.0 + 1e-12),
            "{:?}",
            o
        );
        let dw = (o.velocity - prev.velocity) / H;
        assert!((dw - o.acceleration).norm() <= 1e-9 * c.max_acceleration.max(1.0));
        // The braking invariant keeps the jerk bound always: no override.
        let j = (o.acceleration - prev.acceleration).norm() / H;
        assert!(j <= c.max_jerk * (1.0 + 1e-9), "jerk {j} {:?}", o);
        assert_eq!(o.flags & angular_flag::JERK_OVERRIDDEN, 0, "{:?}", o);
    }

    #[test]
    fn tracks_a_demand_within_limits() {
        let c = AngularLimits::default();
        let mut s = limiter();
        let mut prev = AngularCommand::default();
        let demands = [
            Vec3::new(0.5, -0.3, 0.2),
            Vec3::new(-0.9, 0.2, 0.1),
            Vec3::new(3.0, 3.0, 0.0), // above ω_max: scaled onto the ball
            Vec3::new(-3.0, 0.0, 3.0),
            Vec3::zeros(),
        ];
        for d in demands {
            for _ in 0..2000 {
                let o = s.step(&d, false);
                check(&c, &prev, &o);
                prev = o;
            }
            let (want, _) = onto_ball(d, c.max_velocity);
            assert!(
                (prev.velocity - want).norm() < 1e-9,
                "{:?} vs {want:?}",
                prev.velocity
            );
        }
    }

    #[test]
    fn limits_act_on_norms_and_keep_the_direction() {
        // A demand above ω_max along a generic axis: the command ends on the
        // ball, on that axis; on the way α stays along the same axis.
        let c = AngularLimits::default();
        let mut s = limiter();
        let u = Vec3::new(1.0, -2.0, 2.0) / 3.0;
        let mut saw = 0;
        for _ in 0..3000 {
            let o = s.step(&(u * 10.0), false);
            saw |= o.flags;
            assert!((o.velocity.cross(&u)).norm() < 1e-12);
            assert!((o.acceleration.cross(&u)).norm() < 1e-9);
        }
        let (w, a) = s.state();
        assert!((w - u * c.max_velocity).norm() < 1e-12);
        assert!(a.norm() < 1e-9);
        // On a single axis the norms are the per-axis values: α reached
        // α_max and the jerk bound acted.
        assert!(saw & angular_flag::VELOCITY != 0);
        assert!(saw & angular_flag::ACCELERATION != 0);
        assert!(saw & angular_flag::JERK != 0);
    }

    #[test]
    fn jerk_bounds_the_ramp_time_like_the_closed_form() {
        // From rest to α_max under jerk j takes α_max/j: the first ticks of a
        // large demand ramp α by exactly j h per tick.
        let c = AngularLimits::default();
        let mut s = limiter();
        let u = Vec3::new(0.0, 0.6, 0.8);
        for k in 1..=10 {
            let o = s.step(&(u * 5.0), false);
            assert!((o.acceleration.norm() - c.max_jerk * H * k as f64).abs() < 1e-9);
        }
    }

    #[test]
    fn stop_and_non_finite_demands_decelerate_to_rest() {
        let mut s = limiter();
        for _ in 0..1000 {
            s.step(&Vec3::new(0.7, 0.0, 0.0), false);
        }
        let o = s.step(&Vec3::new(f64::NAN, 0.0, 0.0), false);
        assert!(o.flags & angular_flag::NON_FINITE != 0);
        for _ in 0..3000 {
            s.step(&Vec3::new(0.7, 0.0, 0.0), true);
        }
        let (w, a) = s.state();
        assert!(w.norm() < 1e-12 && a.norm() < 1e-9, "{w:?} {a:?}");
    }

    #[test]
    fn torque_is_scaled_and_trips() {
        let s = limiter();
        let t = s.limit_torque(&Vec3::new(3.0, 4.0, 0.0));
        assert_eq!(
            (t.torque, t.flags, t.trip),
            (Vec3::new(3.0, 4.0, 0.0), 0, false)
        );
        let t = s.limit_torque(&Vec3::new(0.0, 6.0, 8.0)); // 10 N·m: at the limit
        assert_eq!(t.flags, 0);
        let t = s.limit_torque(&Vec3::new(0.0, 7.2, 9.6)); // 12 N·m
        assert!((t.torque - Vec3::new(0.0, 6.0, 8.0)).norm() < 1e-12);
        assert_eq!((t.flags, t.trip), (angular_flag::TORQUE, false));
        let t = s.limit_torque(&Vec3::new(0.0, 12.0, 16.0)); // 20 N·m
        assert!((t.torque.norm() - 10.0).abs() < 1e-12);
        assert_eq!(t.flags, angular_flag::TORQUE | angular_flag::TORQUE_TRIP);
        assert!(t.trip);
        let t = s.limit_torque(&Vec3::new(f64::INFINITY, 0.0, 0.0));
        assert_eq!(
            (t.torque, t.flags, t.trip),
            (Vec3::zeros(), angular_flag::NON_FINITE, true)
        );
    }

    #[test]
    fn invalid_limits_name_the_field() {
        let c = AngularLimits {
            max_jerk: 0.0,
            ..AngularLimits::default()
        };
        assert_eq!(
            AngularLimiter::new(c, H).unwrap_err().field,
            "angular_limits.max_jerk"
        );
        let c = AngularLimits {
            trip_torque: 5.0,
            ..AngularLimits::default()
        };
        assert_eq!(
            AngularLimiter::new(c, H).unwrap_err().field,
            "angular_limits.trip_torque"
        );
        let c = AngularLimits {
            max_velocity: f64::NAN,
            ..AngularLimits::default()
        };
        assert_eq!(
            AngularLimiter::new(c, H).unwrap_err().field,
            "angular_limits.max_velocity"
        );
        assert_eq!(
            AngularLimiter::new(AngularLimits::default(), -1.0)
                .unwrap_err()
                .field,
            "angular_limits.dt"
        );
    }

    fn any_value() -> impl Strategy<Value = f64> {
        prop_oneof![
            6 => -3.0f64..3.0,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(f64::NEG_INFINITY),
            1 => -1e300f64..1e300,
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn outputs_always_finite_and_inside_limits(
            seq in proptest::collection::vec((proptest::array::uniform3(any_value()), any::<bool>()), 1..200),
            torque in proptest::array::uniform3(any_value()),
            (v, a, j) in (0.05f64..5.0, 0.1f64..40.0, 1.0f64..2000.0),
        ) {
            let c = AngularLimits { max_velocity: v, max_acceleration: a, max_jerk: j, ..AngularLimits::default() };
            let mut s = AngularLimiter::new(c, H).unwrap();
            let mut prev = AngularCommand::default();
            for (d, stop) in seq {
                for _ in 0..10 {
                    let o = s.step(&Vec3::from(d), stop);
                    check(&c, &prev, &o);
                    prev = o;
                }
            }
            let t = s.limit_torque(&Vec3::from(torque));
            prop_assert!(t.torque.iter().all(|v| v.is_finite()));
            prop_assert!(t.torque.norm() <= c.max_torque * (1.0 + 1e-12));
            let n = Vec3::from(torque).norm();
            prop_assert_eq!(t.trip, !n.is_finite() || n > c.trip_torque);
        }
    }
}
