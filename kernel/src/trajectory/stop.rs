//! The stop after a DoF's last knot: the time-optimal jerk-limited profile
//! from any state (p₀, v₀, a₀) to rest (design §6, "after the last knot").
//!
//! With the jerk limit J and the acceleration limit A of the DoF, the
//! profile has at most three constant-jerk phases: the acceleration ramps
//! at ±J to a peak −σ·a_p opposing the motion, holds there if the peak is
//! clamped at A, and ramps back to zero at ∓J, arriving exactly at v = 0.
//! σ is the sign of v_r = v₀ + a₀|a₀|/(2J), the velocity reached by ramping
//! a₀ straight to zero; the unclamped peak solves Δv = −v₀:
//!
//! ```text
//! a_p² = a₀²/2 + J|v_r| − σ a₀|a₀|/2,   a_p ← min(a_p, A)
//! t₁ = |σ′a_p − a₀| / J   (σ′ = −σ, the braking direction)
//! t₂ = (|v₁| − A²/(2J)) / A   (only when clamped; v₁ after phase 1)
//! t₃ = a_p / J
//! ```
//!
//! Every phase obeys |x‴| ≤ J and, when |a₀| ≤ A, |x″| ≤ A. The peak |x′|
//! is max(|v₀|, |v₀ + a₀²/(2J)|) when a₀ first drives the velocity away
//! from zero (the state's own momentum, which no profile within J can
//! avoid), else |v₀|. Then the DoF holds its final position at rest.

use super::quintic::Quintic;
use super::{DofLimits, DofState, Peaks};

/// Constant-jerk phases of a stop (at most three).
pub const STOP_PHASES: usize = 3;

/// A stop profile in local time from the moment it starts.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stop {
    phases: [Quintic; STOP_PHASES],
    ends: [f64; STOP_PHASES],
    n: usize,
    rest: f64,
}

fn advance(s: &DofState, jerk: f64, t: f64) -> DofState {
    let q = Quintic::constant_jerk(s, jerk, t);
    q.state(t)
}

impl Stop {
    /// The stop from `state` under `limits` (velocity is not used: the stop
    /// only reduces |v| once the acceleration opposes it). A state at rest
    /// has no phases. Non-finite inputs give a hold at the finite position
    /// (or 0).
    pub fn from_state(state: &DofState, limits: &DofLimits) -> Self {
        let mut out = Stop {
            rest: if state.position.is_finite() {
                state.position
            } else {
                0.0
            },
            ..Stop::default()
        };
        let (v0, a0) = (state.velocity, state.acceleration);
        let (amax, j) = (limits.acceleration, limits.jerk);
        if !(state.is_finite() && amax > 0.0 && j > 0.0 && amax.is_finite() && j.is_finite())
            || (v0 == 0.0 && a0 == 0.0)
        {
            return out;
        }
        let v_r = v0 + a0 * libm::fabs(a0) / (2.0 * j);
        let mut phases: [(f64, f64); STOP_PHASES] = [(0.0, 0.0); STOP_PHASES];
        let mut n = 0usize;
        let mut push = |jerk: f64, t: f64| {
            if t > 0.0 {
                if let Some(slot) = phases.get_mut(n) {
                    *slot = (jerk, t);
                    n += 1;
                }
            }
        };
        if v_r == 0.0 {
            // ramping a₀ to zero lands exactly at rest
            push(-libm::copysign(j, a0), libm::fabs(a0) / j);
        } else {
            let sigma = if v_r > 0.0 { 1.0 } else { -1.0 };
            let b = -sigma; // braking direction
            let ba0 = b * a0; // a₀ along the braking direction
            let ap2 = 0.5 * a0 * a0 + j * libm::fabs(v_r) + 0.5 * ba0 * libm::fabs(a0);
            let ap_free = libm::sqrt(if ap2 > 0.0 { ap2 } else { 0.0 });
            if ap_free <= amax {
                push(b * j, (ap_free - ba0) / j);
                push(-b * j, ap_free / j);
            } else {
                // ramp to the clamp (down if a₀ already exceeds it), hold, ramp out
                let t1 = libm::fabs(amax - ba0) / j;
                push(if ba0 <= amax { b * j } else { -b * j }, t1);
                let s1 = advance(state, if ba0 <= amax { b * j } else { -b * j }, t1);
                // velocity still to remove after the final ramp (A²/(2J))
                let left = libm::fabs(s1.velocity) - amax * amax / (2.0 * j);
                push(0.0, if left > 0.0 { left / amax } else { 0.0 });
                push(-b * j, amax / j);
            }
        }
        let mut s = *state;
        let mut t_end = 0.0;
        for (k, (jerk, t)) in phases.iter().take(n).enumerate() {
            if let (Some(q), Some(e)) = (out.phases.get_mut(k), out.ends.get_mut(k)) {
                *q = Quintic::constant_jerk(&s, *jerk, *t);
                t_end += t;
                *e = t_end;
            }
            s = advance(&s, *jerk, *t);
        }
        out.n = n;
        out.rest = s.position;
        out
    }

    /// Duration of the stop (0 at rest).
    pub fn duration(&self) -> f64 {
        self.ends
            .get(self.n.wrapping_sub(1))
            .copied()
            .unwrap_or(0.0)
    }

    /// The position held after the stop.
    pub fn rest_position(&self) -> f64 {
        self.rest
    }

    /// State at local time `t ≥ 0` (holding at rest after the stop).
    #[inline]
    pub fn state_at(&self, t: f64) -> DofState {
        let mut start = 0.0;
        for (q, &end) in self.phases.iter().zip(self.ends.iter()).take(self.n) {
            if t < end {
                return q.state(t - start);
            }
            start = end;
        }
        DofState::at(self.rest)
    }

    /// Jerk at local time `t ≥ 0`.
    pub fn jerk_at(&self, t: f64) -> f64 {
        let mut start = 0.0;
        for (q, &end) in self.phases.iter().zip(self.ends.iter()).take(self.n) {
            if t < end {
                return q.jerk(t - start);
            }
            start = end;
        }
        0.0
    }

    /// Peak |v|, |a|, |jerk| of the stop from local time `from`.
    pub fn peaks_from(&self, from: f64) -> Peaks {
        let mut out = Peaks::default();
        let mut start = 0.0;
        for (q, &end) in self.phases.iter().zip(self.ends.iter()).take(self.n) {
            if end > from {
                out = out.max(&q.peaks_on(from - start, f64::INFINITY));
            }
            start = end;
        }
        out
    }

    /// The constant-jerk phases.
    pub fn phases(&self) -> &[Quintic] {
        self.phases.get(..self.n).unwrap_or(&[])
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]
mod tests {
    use super::*;

    const L: DofLimits = DofLimits {
        velocity: 1.0,
        acceleration: 2.0,
        jerk: 10.0,
    };

    fn check(state: DofState) {
        let stop = Stop::from_state(&state, &L);
        let end = stop.state_at(stop.duration());
        assert_eq!(end, DofState::at(stop.rest_position()));
        // arrives at rest continuously: the last phase ends at v = a = 0
        if let Some(last) = stop.phases().last() {
            let s = last.state(last.duration);
            assert!(s.velocity.abs() < 1e-12, "{state:?}: v_end {}", s.velocity);
            assert!(
                s.acceleration.abs() < 1e-12,
                "{state:?}: a_end {}",
                s.acceleration
            );
        }
        // continuous at the start
        let s0 = stop.state_at(0.0);
        assert!((s0.position - state.position).abs() < 1e-15);
        assert!((s0.velocity - state.velocity).abs() < 1e-15);
        assert!((s0.acceleration - state.acceleration).abs() < 1e-15);
        let p = stop.peaks_from(0.0);
        assert!(p.jerk <= L.jerk * (1.0 + 1e-12));
        if state.acceleration.abs() <= L.acceleration {
            assert!(
                p.acceleration <= L.acceleration * (1.0 + 1e-12),
                "{state:?}: {p:?}"
            );
        }
        // dense check of the peaks and of continuity between phases
        let n = 20_000;
        let mut prev = stop.state_at(0.0);
        for i in 1..=n {
            let t = stop.duration() * 1.1 * i as f64 / n as f64;
            let s = stop.state_at(t);
            assert!(s.velocity.abs() <= p.velocity + 1e-12);
            assert!(
                (s.acceleration - prev.acceleration).abs()
                    <= L.jerk * 1.1 * stop.duration() / n as f64 + 1e-12
            );
            prev = s;
        }
    }

    #[test]
    fn stops_from_every_kind_of_state() {
        for &(v, a) in &[
            (0.5, 0.0),
            (-0.5, 0.0),
            (0.5, 1.5),
            (0.5, -1.5),
            (-0.2, 1.9),
            (0.9, 0.0),
            (0.01, -2.0),
            (0.0, 1.0),
            (0.0, -2.0),
            (0.3, 3.0),
            (-0.3, -3.0),
            (0.05, -1.0), // ramps a to zero exactly at rest? close to it
        ] {
            check(DofState {
                position: 0.1,
                velocity: v,
                acceleration: a,
            });
        }
    }

    #[test]
    fn clamped_stop_takes_the_closed_form_time() {
        // from v₀ = 1 at rest acceleration: t = v/A + A/J = 0.5 + 0.2
        let stop = Stop::from_state(
            &DofState {
                position: 0.0,
                velocity: 1.0,
                acceleration: 0.0,
            },
            &L,
        );
        assert!((stop.duration() - 0.7).abs() < 1e-12, "{}", stop.duration());
        // distance v²/(2A) + v A/(2J) = 0.25 + 0.1
        assert!((stop.rest_position() - 0.35).abs() < 1e-12);
    }

    #[test]
    fn unclamped_stop_takes_the_closed_form_time() {
        // v₀ = 0.1: a_p = √(J v₀) = 1 < A, t = 2 a_p / J = 0.2, distance v₀ t / 2
        let stop = Stop::from_state(
            &DofState {
                position: 0.0,
                velocity: 0.1,
                acceleration: 0.0,
            },
            &L,
        );
        assert!((stop.duration() - 0.2).abs() < 1e-12);
        assert!((stop.rest_position() - 0.01).abs() < 1e-12);
    }
}
