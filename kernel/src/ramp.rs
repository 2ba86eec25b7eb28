//! A jerk-limited ramp for gains and set-points.
//!
//! The autonomy gain g_a of the blending (design §5) and the follower gain of
//! the trust gate (design §7) may only change smoothly. This ramp realises that
//! with three stages whose bounds are provable in discrete time:
//!
//! 1. a rate limiter: `u_k = u_{k−1} + clamp(target − u_{k−1}, ±V h)`;
//! 2. a moving average over `n₁ = t_a / h` samples: `y₁ = MA_{n₁}(u)`;
//! 3. a moving average over `n₂ = t_j / h` samples: `y = MA_{n₂}(y₁)`.
//!
//! With h the step, V the rate, t_a and t_j the window lengths:
//!
//! * `|Δy|/h ≤ V` (velocity),
//! * `|Δ²y|/h² ≤ 2V / t_a` (acceleration; `V / t_a` unless the target reverses
//!   while the rate limiter is still moving),
//! * `|Δ³y|/h³ ≤ 4V / (t_a t_j)` (jerk; `2V/(t_a t_j)` likewise).
//!
//! Because every stage is an average of earlier values, the output never
//! leaves the range of the targets it was given: a gain ramped between 0 and 1
//! stays in [0, 1] with no clamp (and so no hidden jerk). The cost is a fixed
//! delay of `(t_a + t_j)/2` and two inline buffers of `N` samples.

use crate::config::{positive, ConfigError};

/// Parameters of a [`JerkLimitedRamp`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct RampConfig {
    /// Rate V in units per second (a full 0 → 1 change takes at least 1/V s).
    pub rate: f64,
    /// Length t_a of the first averaging window in s (sets the acceleration bound).
    pub accel_time: f64,
    /// Length t_j of the second averaging window in s (sets the jerk bound).
    pub jerk_time: f64,
}

impl Default for RampConfig {
    /// 0 → 1 in 0.5 s + 2 × 50 ms of smoothing.
    fn default() -> Self {
        RampConfig {
            rate: 2.0,
            accel_time: 0.05,
            jerk_time: 0.05,
        }
    }
}

impl RampConfig {
    /// The velocity, acceleration and jerk bounds this configuration
    /// guarantees (worst case, including target reversals).
    pub fn bounds(&self) -> RampBounds {
        RampBounds {
            velocity: self.rate,
            acceleration: 2.0 * self.rate / self.accel_time,
            jerk: 4.0 * self.rate / (self.accel_time * self.jerk_time),
        }
    }
}

/// Bounds guaranteed by a [`RampConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RampBounds {
    /// Maximum |dy/dt|.
    pub velocity: f64,
    /// Maximum |d²y/dt²|.
    pub acceleration: f64,
    /// Maximum |d³y/dt³|.
    pub jerk: f64,
}

/// A ring buffer with a running sum (re-summed exactly once per lap so the
/// sum cannot drift). The running sum's rounding can still put the mean a
/// few ulps outside the range of the values it averages (e.g. −1.6e-20 for
/// a gain ramping down to 0, found by the trust property test), so the
/// mean is kept inside `[lo, hi]`, a range that holds every value in the
/// buffer (exact at each lap, widened by each push): this only ever
/// removes rounding, never changes a correct mean.
#[derive(Debug, Clone)]
struct Window<const N: usize> {
    buf: [f64; N],
    len: usize,
    idx: usize,
    sum: f64,
    lo: f64,
    hi: f64,
}

impl<const N: usize> Window<N> {
    fn new(len: usize, value: f64) -> Self {
        let len = len.clamp(1, N.max(1));
        Window {
            buf: [value; N],
            len,
            idx: 0,
            sum: value * len as f64,
            lo: value,
            hi: value,
        }
    }

    fn fill(&mut self, value: f64) {
        self.buf = [value; N];
        self.sum = value * self.len as f64;
        self.idx = 0;
        self.lo = value;
        self.hi = value;
    }

    fn push(&mut self, v: f64) -> f64 {
        if let Some(slot) = self.buf.get_mut(self.idx) {
            self.sum += v - *slot;
            *slot = v;
        }
        self.lo = self.lo.min(v);
        self.hi = self.hi.max(v);
        self.idx += 1;
        if self.idx >= self.len {
            self.idx = 0;
            let live = self.buf.iter().take(self.len);
            self.sum = live.clone().sum();
            (self.lo, self.hi) = live.fold((v, v), |(lo, hi), &x| (lo.min(x), hi.max(x)));
        }
        // max/min rather than clamp: never panics, even on NaN.
        (self.sum / self.len as f64).max(self.lo).min(self.hi)
    }
}

/// A jerk-limited ramp with averaging windows of at most `N` samples.
#[derive(Debug, Clone)]
pub struct JerkLimitedRamp<const N: usize> {
    target: f64,
    step: f64,
    u: f64,
    w1: Window<N>,
    w2: Window<N>,
    /// Last three outputs, newest first.
    y: [f64; 3],
    dt: f64,
}

impl<const N: usize> JerkLimitedRamp<N> {
    /// A ramp resting at `initial`, stepped every `dt` seconds.
    ///
    /// Errors name the field: a non-positive or non-finite value, or a window
    /// longer than `N` samples.
    pub fn new(config: &RampConfig, dt: f64, initial: f64) -> Result<Self, ConfigError> {
        positive("ramp.rate", config.rate)?;
        positive("ramp.accel_time", config.accel_time)?;
        positive("ramp.jerk_time", config.jerk_time)?;
        positive("ramp.dt", dt)?;
        if !initial.is_finite() {
            return Err(ConfigError::new("ramp.initial", "must be finite"));
        }
        let n1 = libm::round(config.accel_time / dt);
        let n2 = libm::round(config.jerk_time / dt);
        if n1 < 1.0 || n1 > N as f64 {
            return Err(ConfigError::new(
                "ramp.accel_time",
                "window must be 1..=N samples",
            ));
        }
        if n2 < 1.0 || n2 > N as f64 {
            return Err(ConfigError::new(
                "ramp.jerk_time",
                "window must be 1..=N samples",
            ));
        }
        Ok(JerkLimitedRamp {
            target: initial,
            step: config.rate * dt,
            u: initial,
            w1: Window::new(n1 as usize, initial),
            w2: Window::new(n2 as usize, initial),
            y: [initial; 3],
            dt,
        })
    }

    /// Set the value to approach. A non-finite target is ignored (returns false).
    pub fn set_target(&mut self, target: f64) -> bool {
        if target.is_finite() {
            self.target = target;
            true
        } else {
            false
        }
    }

    /// The value being approached.
    pub fn target(&self) -> f64 {
        self.target
    }

    /// Jump to `value` at rest (no ramp). For initialisation and resets only.
    pub fn reset(&mut self, value: f64) {
        if value.is_finite() {
            self.target = value;
            self.u = value;
            self.w1.fill(value);
            self.w2.fill(value);
            self.y = [value; 3];
        }
    }

    /// Advance one step and return the new output.
    pub fn step(&mut self) -> f64 {
        let d = crate::num::clamp(self.target - self.u, -self.step, self.step);
        self.u += d;
        let y1 = self.w1.push(self.u);
        let y = self.w2.push(y1);
        self.y = [y, self.y[0], self.y[1]];
        y
    }

    /// The current output.
    pub fn value(&self) -> f64 {
        self.y[0]
    }

    /// Backward-difference rate of the output.
    pub fn velocity(&self) -> f64 {
        (self.y[0] - self.y[1]) / self.dt
    }

    /// Backward-difference second derivative of the output.
    pub fn acceleration(&self) -> f64 {
        (self.y[0] - 2.0 * self.y[1] + self.y[2]) / (self.dt * self.dt)
    }

    /// True when the output equals the target and is at rest.
    pub fn is_settled(&self) -> bool {
        self.u == self.target && self.y.iter().all(|&v| (v - self.target).abs() <= 1e-12)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(cfg: RampConfig, targets: &[(usize, f64)], steps: usize) -> [f64; 4000] {
        let dt = 1e-3;
        let mut r = JerkLimitedRamp::<128>::new(&cfg, dt, 0.0).unwrap();
        let mut out = [0.0; 4000];
        for (k, o) in out.iter_mut().enumerate().take(steps) {
            for &(at, t) in targets {
                if at == k {
                    r.set_target(t);
                }
            }
            *o = r.step();
        }
        out
    }

    fn check_bounds(cfg: RampConfig, y: &[f64]) {
        let dt = 1e-3;
        let b = cfg.bounds();
        for w in y.windows(4) {
            let v = (w[3] - w[2]) / dt;
            let a = (w[3] - 2.0 * w[2] + w[1]) / (dt * dt);
            let j = (w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]) / (dt * dt * dt);
            assert!(v.abs() <= b.velocity * (1.0 + 1e-9) + 1e-9, "v {v}");
            assert!(a.abs() <= b.acceleration * (1.0 + 1e-9) + 1e-6, "a {a}");
            assert!(
                j.abs() <= b.jerk * (1.0 + 1e-9) + 1e-3,
                "j {j} > {}",
                b.jerk
            );
        }
    }

    #[test]
    fn reaches_target_and_stays_in_range() {
        let cfg = RampConfig::default();
        let y = run(cfg, &[(10, 1.0)], 2000);
        assert!((y[1999] - 1.0).abs() < 1e-12);
        assert!(y.iter().take(2000).all(|&v| (0.0..=1.0).contains(&v)));
        // Monotone for a single step of the target.
        assert!(y.windows(2).take(1999).all(|w| w[1] >= w[0] - 1e-15));
        check_bounds(cfg, &y[..2000]);
    }

    #[test]
    fn jerk_limited_under_reversals() {
        let cfg = RampConfig {
            rate: 4.0,
            accel_time: 0.02,
            jerk_time: 0.03,
        };
        let y = run(
            cfg,
            &[(0, 1.0), (90, 0.0), (130, 1.0), (140, 0.2), (700, 0.9)],
            4000,
        );
        check_bounds(cfg, &y);
        assert!(y.iter().all(|&v| (0.0..=1.0).contains(&v)));
    }

    #[test]
    fn the_jerk_bound_is_attained_closely() {
        // Not a loose bound: a reversal gets within a factor 2 of it.
        let cfg = RampConfig {
            rate: 4.0,
            accel_time: 0.02,
            jerk_time: 0.02,
        };
        let y = run(cfg, &[(0, 1.0), (100, 0.0)], 1000);
        let dt = 1e-3;
        let jmax = y
            .windows(4)
            .take(990)
            .map(|w| ((w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]) / (dt * dt * dt)).abs())
            .fold(0.0, f64::max);
        assert!(jmax > 0.45 * cfg.bounds().jerk, "{jmax}");
    }

    #[test]
    fn rejects_bad_config() {
        let dt = 1e-3;
        let bad = RampConfig {
            rate: f64::NAN,
            ..RampConfig::default()
        };
        assert_eq!(
            JerkLimitedRamp::<64>::new(&bad, dt, 0.0).unwrap_err().field,
            "ramp.rate"
        );
        let long = RampConfig {
            accel_time: 1.0,
            ..RampConfig::default()
        };
        assert_eq!(
            JerkLimitedRamp::<64>::new(&long, dt, 0.0)
                .unwrap_err()
                .field,
            "ramp.accel_time"
        );
    }

    #[test]
    fn ignores_non_finite_target() {
        let mut r = JerkLimitedRamp::<64>::new(&RampConfig::default(), 1e-3, 0.5).unwrap();
        assert!(!r.set_target(f64::NAN));
        for _ in 0..10 {
            assert_eq!(r.step(), 0.5);
        }
    }
}
