//! The safety layer: the last stage before the output (design §2).
//!
//! It owns the commanded task state `(x, v, a)` and advances it each tick
//! toward the velocity `v_d` the follower asks for, so that whatever comes in
//! — including NaN, infinities and huge values — what goes out satisfies,
//! per axis i and tick h:
//!
//! - `|v_i| ≤ v_max,i` and `|a_i| ≤ a_max,i` (with `a = (v_{k} − v_{k−1})/h`);
//! - `|Δa_i|/h ≤ j_max,i` in normal operation; when a harder limit (the
//!   workspace) needs a larger change, it is taken and flagged
//!   ([`safety_flag::JERK_OVERRIDDEN`]);
//! - `x_min,i ≤ x_i ≤ x_max,i` (a workspace box; braking toward a wall starts
//!   early enough to stop inside it);
//! - every value is finite.
//!
//! Further checks, each a typed flag in the telemetry (libfranka's reflex
//! flags in spirit): the interaction force `‖F_h‖` above its limit trips a
//! protective stop ([`SafetyTrip::Force`]); the mechanical power `|f_h · v_d|`
//! above its limit scales `v_d` down.
//!
//! Velocity tracking is jerk-limited: the acceleration demand is
//! `a* = sign(e) · min(√(2 j |e|), |e|/h)` with `e = v_d − v`, then limited to
//! `a ± j h` and `±a_max`.

use crate::config::{positive, ConfigError};
use crate::{TaskVector, AXES};
use tandem_hal::msg::safety_flag;

/// Limits of the safety layer.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct SafetyConfig {
    /// Velocity limit per axis (m/s, rad/s).
    pub max_velocity: TaskVector,
    /// Acceleration limit per axis.
    pub max_acceleration: TaskVector,
    /// Jerk limit per axis.
    pub max_jerk: TaskVector,
    /// Workspace box, lower corner.
    pub workspace_min: TaskVector,
    /// Workspace box, upper corner.
    pub workspace_max: TaskVector,
    /// Interaction force limit ‖F_h‖ (N): above it, protective stop.
    pub max_force: f64,
    /// Interaction torque limit |τ_z| (N·m): above it, protective stop.
    pub max_torque: f64,
    /// Power limit |f_h · v| (W).
    pub max_power: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            max_velocity: [0.5, 0.5, 0.3, 1.0],
            max_acceleration: [2.0, 2.0, 1.5, 4.0],
            max_jerk: [40.0, 40.0, 30.0, 80.0],
            workspace_min: [-0.8, -0.8, -0.3, -3.0],
            workspace_max: [0.8, 0.8, 0.5, 3.0],
            max_force: 120.0,
            max_torque: 15.0,
            max_power: 40.0,
        }
    }
}

const VMAX: [&str; 4] = [
    "safety.max_velocity[x]",
    "safety.max_velocity[y]",
    "safety.max_velocity[z]",
    "safety.max_velocity[yaw]",
];
const AMAX: [&str; 4] = [
    "safety.max_acceleration[x]",
    "safety.max_acceleration[y]",
    "safety.max_acceleration[z]",
    "safety.max_acceleration[yaw]",
];
const JMAX: [&str; 4] = [
    "safety.max_jerk[x]",
    "safety.max_jerk[y]",
    "safety.max_jerk[z]",
    "safety.max_jerk[yaw]",
];
const WS: [&str; 4] = [
    "safety.workspace[x]",
    "safety.workspace[y]",
    "safety.workspace[z]",
    "safety.workspace[yaw]",
];

impl SafetyConfig {
    /// Check every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for i in 0..AXES {
            let get = |names: &[&'static str; 4], v: &TaskVector| {
                (
                    names.get(i).copied().unwrap_or("safety"),
                    v.get(i).copied().unwrap_or(f64::NAN),
                )
            };
            let (n, v) = get(&VMAX, &self.max_velocity);
            positive(n, v)?;
            let (n, v) = get(&AMAX, &self.max_acceleration);
            positive(n, v)?;
            let (n, v) = get(&JMAX, &self.max_jerk);
            positive(n, v)?;
            let (n, lo) = get(&WS, &self.workspace_min);
            let (_, hi) = get(&WS, &self.workspace_max);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(ConfigError::new(n, "must be finite with min < max"));
            }
        }
        positive("safety.max_force", self.max_force)?;
        positive("safety.max_torque", self.max_torque)?;
        positive("safety.max_power", self.max_power)?;
        Ok(())
    }
}

/// A safety trip: the kernel must go to a protective stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum SafetyTrip {
    /// ‖F_h‖ above the force limit.
    Force,
    /// |τ_z| above the torque limit.
    Torque,
}

/// Inputs of one safety step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyInput {
    /// The velocity the follower wants (ignored when `stop`).
    pub desired_velocity: TaskVector,
    /// The processed human force (for the force and power limits).
    pub human_force: TaskVector,
    /// Decelerate to rest and hold (hold, ready, fault).
    pub stop: bool,
}

/// Output of one safety step: the command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SafetyOutput {
    /// Commanded position.
    pub position: TaskVector,
    /// Commanded velocity.
    pub velocity: TaskVector,
    /// Commanded acceleration.
    pub acceleration: TaskVector,
    /// [`safety_flag`] bits that acted this tick.
    pub flags: u32,
    /// A trip that requires a protective stop.
    pub trip: Option<SafetyTrip>,
}

/// The safety layer. Construct with [`SafetyLimiter::new`].
#[derive(Debug, Clone)]
pub struct SafetyLimiter {
    cfg: SafetyConfig,
    h: f64,
    x: TaskVector,
    v: TaskVector,
    a: TaskVector,
}

impl SafetyLimiter {
    /// A limiter at rest at the origin (call [`reset`](Self::reset) with the
    /// measured pose before use).
    pub fn new(cfg: SafetyConfig, h: f64) -> Result<Self, ConfigError> {
        cfg.validate()?;
        positive("safety.dt", h)?;
        Ok(SafetyLimiter {
            cfg,
            h,
            x: [0.0; AXES],
            v: [0.0; AXES],
            a: [0.0; AXES],
        })
    }

    /// The limits.
    pub fn config(&self) -> &SafetyConfig {
        &self.cfg
    }

    /// Put the commanded state at rest at `x` (clamped into the workspace;
    /// non-finite entries keep the previous value).
    pub fn reset(&mut self, x: &TaskVector) {
        for i in 0..AXES {
            if let (Some(p), Some(xi), Some(lo), Some(hi)) = (
                self.x.get_mut(i),
                x.get(i),
                self.cfg.workspace_min.get(i),
                self.cfg.workspace_max.get(i),
            ) {
                if xi.is_finite() {
                    *p = crate::num::clamp(*xi, *lo, *hi);
                }
            }
        }
        self.v = [0.0; AXES];
        self.a = [0.0; AXES];
    }

    /// The commanded state.
    pub fn state(&self) -> (TaskVector, TaskVector, TaskVector) {
        (self.x, self.v, self.a)
    }

    /// True when the commanded velocity and acceleration are zero.
    pub fn at_rest(&self) -> bool {
        self.v.iter().chain(self.a.iter()).all(|v| *v == 0.0)
    }

    /// The largest speed toward a wall at distance `d` from which a
    /// jerk- and acceleration-limited stop ends inside the wall.
    fn braking_speed(d: f64, a_max: f64, j_max: f64, h: f64) -> f64 {
        if d <= 0.0 {
            return 0.0;
        }
        // Stopping distance from speed v with a ramp-in of the deceleration
        // (t_j = a/j) and the current acceleration still to be removed, plus
        // discretisation: d(v) ≤ v²/(2a) + v·c with c = 2 t_j + 2 h.
        let c = 2.0 * a_max / j_max + 2.0 * h;
        a_max * (-c + libm::sqrt(c * c + 2.0 * d / a_max))
    }

    /// One tick.
    pub fn step(&mut self, input: &SafetyInput) -> SafetyOutput {
        let mut flags = 0u32;
        let h = self.h;
        // Force and torque limits (trip → protective stop).
        let fh = input.human_force;
        let fh_ok = fh.iter().all(|v| v.is_finite());
        if !fh_ok {
            flags |= safety_flag::NON_FINITE;
        }
        let fnorm = if fh_ok {
            libm::sqrt(fh[0] * fh[0] + fh[1] * fh[1] + fh[2] * fh[2])
        } else {
            0.0
        };
        let trip = if fnorm > self.cfg.max_force {
            flags |= safety_flag::FORCE;
            Some(SafetyTrip::Force)
        } else if fh_ok && fh[3].abs() > self.cfg.max_torque {
            flags |= safety_flag::FORCE;
            Some(SafetyTrip::Torque)
        } else {
            None
        };
        let stop = input.stop || trip.is_some();

        // Desired velocity: finite, power- and velocity-limited.
        let mut vd = [0.0; AXES];
        if !stop {
            for (d, s) in vd.iter_mut().zip(input.desired_velocity.iter()) {
                if s.is_finite() {
                    *d = *s;
                } else {
                    flags |= safety_flag::NON_FINITE;
                }
            }
            if fh_ok {
                let p: f64 = fh.iter().zip(vd.iter()).map(|(f, v)| f * v).sum();
                if p.abs() > self.cfg.max_power {
                    let s = self.cfg.max_power / p.abs();
                    vd.iter_mut().for_each(|v| *v *= s);
                    flags |= safety_flag::POWER;
                }
            }
        }

        let mut out = SafetyOutput {
            trip,
            ..SafetyOutput::default()
        };
        for i in 0..AXES {
            let (Some(x), Some(v), Some(a), Some(vdi)) =
                (self.x.get(i), self.v.get(i), self.a.get(i), vd.get(i))
            else {
                continue;
            };
            let (x, v, a) = (*x, *v, *a);
            let vmax = self.cfg.max_velocity.get(i).copied().unwrap_or(0.0);
            let amax = self.cfg.max_acceleration.get(i).copied().unwrap_or(0.0);
            let jmax = self.cfg.max_jerk.get(i).copied().unwrap_or(0.0);
            let lo = self.cfg.workspace_min.get(i).copied().unwrap_or(0.0);
            let hi = self.cfg.workspace_max.get(i).copied().unwrap_or(0.0);

            let mut target = *vdi;
            if target.abs() > vmax {
                target = crate::num::clamp(target, -vmax, vmax);
                flags |= safety_flag::VELOCITY;
            }
            let up = Self::braking_speed(hi - x, amax, jmax, h);
            let down = Self::braking_speed(x - lo, amax, jmax, h);
            if target > up {
                target = up;
                flags |= safety_flag::WORKSPACE;
            } else if target < -down {
                target = -down;
                flags |= safety_flag::WORKSPACE;
            }

            // Jerk-limited tracking of the target velocity.
            let e = target - v;
            let a_star = if e == 0.0 {
                0.0
            } else {
                e.signum() * libm::sqrt(2.0 * jmax * e.abs()).min(e.abs() / h)
            };
            let mut a_new = a_star;
            let (jlo, jhi) = (a - jmax * h, a + jmax * h);
            if a_new < jlo || a_new > jhi {
                a_new = crate::num::clamp(a_new, jlo, jhi);
                flags |= safety_flag::JERK;
            }
            if a_new.abs() > amax {
                a_new = crate::num::clamp(a_new, -amax, amax);
                flags |= safety_flag::ACCELERATION;
            }
            let mut v_new = v + a_new * h;
            if v_new.abs() > vmax {
                v_new = crate::num::clamp(v_new, -vmax, vmax);
                a_new = (v_new - v) / h;
                flags |= safety_flag::VELOCITY;
            }
            let mut x_new = x + 0.5 * (v + v_new) * h;
            // Hard guarantee of the box: never leave it.
            if x_new > hi || x_new < lo {
                x_new = crate::num::clamp(x_new, lo, hi);
                let v_fit = 2.0 * (x_new - x) / h - v;
                let v_lim = crate::num::clamp(
                    crate::num::clamp(v_fit, v - amax * h, v + amax * h),
                    -vmax,
                    vmax,
                );
                v_new = v_lim;
                a_new = (v_new - v) / h;
                flags |= safety_flag::WORKSPACE | safety_flag::JERK_OVERRIDDEN;
            }
            // Never emit anything non-finite: hold the last good state.
            if !(x_new.is_finite() && v_new.is_finite() && a_new.is_finite()) {
                x_new = x;
                v_new = 0.0;
                a_new = 0.0;
                flags |= safety_flag::NON_FINITE;
            }
            if let (Some(px), Some(pv), Some(pa)) = (
                out.position.get_mut(i),
                out.velocity.get_mut(i),
                out.acceleration.get_mut(i),
            ) {
                *px = x_new;
                *pv = v_new;
                *pa = a_new;
            }
        }
        self.x = out.position;
        self.v = out.velocity;
        self.a = out.acceleration;
        out.flags = flags;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const H: f64 = 1e-3;

    fn limiter() -> SafetyLimiter {
        SafetyLimiter::new(SafetyConfig::default(), H).unwrap()
    }

    fn check(cfg: &SafetyConfig, prev: &SafetyOutput, o: &SafetyOutput) {
        for i in 0..AXES {
            assert!(
                o.position[i].is_finite()
                    && o.velocity[i].is_finite()
                    && o.acceleration[i].is_finite()
            );
            assert!(
                o.velocity[i].abs() <= cfg.max_velocity[i] * (1.0 + 1e-12),
                "v {:?}",
                o.velocity
            );
            assert!(
                o.acceleration[i].abs() <= cfg.max_acceleration[i] * (1.0 + 1e-9),
                "a {:?}",
                o.acceleration
            );
            let dv = (o.velocity[i] - prev.velocity[i]) / H;
            assert!(
                dv.abs() <= cfg.max_acceleration[i] * (1.0 + 1e-9) + 1e-9,
                "dv/h {dv}"
            );
            assert!(o.position[i] >= cfg.workspace_min[i] && o.position[i] <= cfg.workspace_max[i]);
        }
    }

    #[test]
    fn tracks_a_velocity_within_limits_and_jerk() {
        let cfg = SafetyConfig::default();
        let mut s = limiter();
        let mut prev = SafetyOutput::default();
        let mut a_prev = 0.0;
        for k in 0..1000 {
            let vd = if k < 300 { 0.3 } else { -0.2 };
            let o = s.step(&SafetyInput {
                desired_velocity: [vd, 0.0, 0.0, 0.0],
                human_force: [0.0; 4],
                stop: false,
            });
            check(&cfg, &prev, &o);
            let j = (o.acceleration[0] - a_prev) / H;
            assert!(j.abs() <= cfg.max_jerk[0] * 2.0 + 1e-6, "jerk {j}");
            a_prev = o.acceleration[0];
            prev = o;
        }
        assert!((prev.velocity[0] + 0.2).abs() < 1e-9);
    }

    #[test]
    fn brakes_before_the_wall() {
        let cfg = SafetyConfig::default();
        let mut s = limiter();
        let mut prev = SafetyOutput::default();
        let mut overridden = false;
        for _ in 0..6000 {
            let o = s.step(&SafetyInput {
                desired_velocity: [10.0, -10.0, 10.0, 10.0],
                human_force: [0.0; 4],
                stop: false,
            });
            check(&cfg, &prev, &o);
            overridden |= o.flags & safety_flag::JERK_OVERRIDDEN != 0;
            prev = o;
        }
        assert!(
            !overridden,
            "the soft braking should keep the box without overriding jerk"
        );
        assert!(prev.position[0] > cfg.workspace_max[0] - 0.01);
        assert!(prev.position[1] < cfg.workspace_min[1] + 0.01);
        assert!(prev.velocity.iter().all(|v| v.abs() < 1e-3));
    }

    #[test]
    fn force_trip_and_stop() {
        let mut s = limiter();
        for _ in 0..300 {
            s.step(&SafetyInput {
                desired_velocity: [0.4, 0.0, 0.0, 0.0],
                human_force: [0.0; 4],
                stop: false,
            });
        }
        let o = s.step(&SafetyInput {
            desired_velocity: [0.4, 0.0, 0.0, 0.0],
            human_force: [200.0, 0.0, 0.0, 0.0],
            stop: false,
        });
        assert_eq!(o.trip, Some(SafetyTrip::Force));
        assert!(o.flags & safety_flag::FORCE != 0);
        let mut o = o;
        for _ in 0..2000 {
            o = s.step(&SafetyInput {
                desired_velocity: [0.4, 0.0, 0.0, 0.0],
                human_force: [0.0; 4],
                stop: true,
            });
        }
        assert!(s.at_rest(), "{:?}", o);
    }

    #[test]
    fn power_limit_scales_velocity() {
        let cfg = SafetyConfig {
            max_power: 5.0,
            ..SafetyConfig::default()
        };
        let mut s = SafetyLimiter::new(cfg, H).unwrap();
        let mut o = SafetyOutput::default();
        for _ in 0..2000 {
            o = s.step(&SafetyInput {
                desired_velocity: [0.4, 0.0, 0.0, 0.0],
                human_force: [50.0, 0.0, 0.0, 0.0],
                stop: false,
            });
        }
        assert!(o.flags & safety_flag::POWER != 0);
        assert!((o.velocity[0] - 0.1).abs() < 1e-9, "{}", o.velocity[0]);
    }

    #[test]
    fn invalid_limits_name_the_field() {
        let mut c = SafetyConfig::default();
        c.max_jerk[2] = 0.0;
        assert_eq!(
            SafetyLimiter::new(c, H).unwrap_err().field,
            "safety.max_jerk[z]"
        );
        let mut c = SafetyConfig::default();
        c.workspace_min[1] = 2.0;
        assert_eq!(
            SafetyLimiter::new(c, H).unwrap_err().field,
            "safety.workspace[y]"
        );
    }

    fn any_value() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => -2.0f64..2.0,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(f64::NEG_INFINITY),
            1 => -1e300f64..1e300,
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn output_always_finite_and_inside_limits(
            seq in proptest::collection::vec((proptest::array::uniform4(any_value()), proptest::array::uniform4(any_value()), any::<bool>()), 1..400),
            start in proptest::array::uniform4(-0.7f64..0.7),
        ) {
            let cfg = SafetyConfig::default();
            let mut s = limiter();
            s.reset(&start);
            let mut prev = SafetyOutput { position: start, ..SafetyOutput::default() };
            for (vd, f, stop) in seq {
                // Hold each demand for a while so the walls are reached.
                for _ in 0..20 {
                    let o = s.step(&SafetyInput { desired_velocity: vd, human_force: f, stop });
                    check(&cfg, &prev, &o);
                    prev = o;
                }
            }
        }
    }
}
