//! One quintic piece: the quintic Hermite polynomial through two full states.
//!
//! On a piece of duration h, with local time s ∈ [0, h],
//! `x(s) = c₀ + c₁ s + c₂ s² + c₃ s³ + c₄ s⁴ + c₅ s⁵`. Given the states
//! (p₀, v₀, a₀) at s = 0 and (p₁, v₁, a₁) at s = h, and D = p₁ − p₀:
//!
//! ```text
//! c₀ = p₀,  c₁ = v₀,  c₂ = a₀/2
//! c₃ = [ 20 D − (12 v₀ +  8 v₁) h − (3 a₀ −   a₁) h² ] / (2 h³)
//! c₄ = [−30 D + (16 v₀ + 14 v₁) h + (3 a₀ − 2 a₁) h² ] / (2 h⁴)
//! c₅ = [ 12 D −  6 (v₀ +  v₁) h + (  a₁ −   a₀) h² ] / (2 h⁵)
//! ```
//!
//! This is the unique minimiser of ∫ x‴² on the piece with those end states
//! (seed 002 §V, design §6).

use super::DofState;

/// A quintic polynomial in local time, valid on `[0, duration]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Quintic {
    /// Coefficients c₀ … c₅ of `x(s) = Σ cᵢ sⁱ`.
    pub coeffs: [f64; 6],
    /// Duration h of the piece in s (`f64::INFINITY` for the open-ended tail).
    pub duration: f64,
}

/// Position, velocity, acceleration and jerk of a piece at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Derivatives {
    /// x.
    pub position: f64,
    /// x′.
    pub velocity: f64,
    /// x″.
    pub acceleration: f64,
    /// x‴.
    pub jerk: f64,
}

impl Quintic {
    /// The quintic Hermite piece of duration `h > 0` from `start` to `end`.
    pub fn hermite(start: &DofState, end: &DofState, h: f64) -> Self {
        let (p0, v0, a0) = (start.position, start.velocity, start.acceleration);
        let (p1, v1, a1) = (end.position, end.velocity, end.acceleration);
        let d = p1 - p0;
        let ih = 1.0 / h;
        let q = 0.5 * ih * ih; // 1 / (2 h²)
        let di = d * ih;
        let c3 = (20.0 * di - (12.0 * v0 + 8.0 * v1) - (3.0 * a0 - a1) * h) * q;
        let c4 = (-30.0 * di + (16.0 * v0 + 14.0 * v1) + (3.0 * a0 - 2.0 * a1) * h) * q * ih;
        let c5 = (12.0 * di - 6.0 * (v0 + v1) + (a1 - a0) * h) * q * ih * ih;
        Quintic {
            coeffs: [p0, v0, 0.5 * a0, c3, c4, c5],
            duration: h,
        }
    }

    /// The zero-jerk continuation of `state`: `p + v s + a s²/2`, open-ended.
    pub fn coast(state: &DofState) -> Self {
        Quintic {
            coeffs: [
                state.position,
                state.velocity,
                0.5 * state.acceleration,
                0.0,
                0.0,
                0.0,
            ],
            duration: f64::INFINITY,
        }
    }

    /// Position, velocity and acceleration at local time `s` (Horner).
    #[inline]
    pub fn state(&self, s: f64) -> DofState {
        let [c0, c1, c2, c3, c4, c5] = self.coeffs;
        let p = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))));
        let v = c1 + s * (2.0 * c2 + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)));
        let a = 2.0 * c2 + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5));
        DofState {
            position: p,
            velocity: v,
            acceleration: a,
        }
    }

    /// Position, velocity, acceleration and jerk at local time `s`.
    pub fn derivatives(&self, s: f64) -> Derivatives {
        let st = self.state(s);
        Derivatives {
            position: st.position,
            velocity: st.velocity,
            acceleration: st.acceleration,
            jerk: self.jerk(s),
        }
    }

    /// Jerk x‴ at local time `s`.
    #[inline]
    pub fn jerk(&self, s: f64) -> f64 {
        let [_, _, _, c3, c4, c5] = self.coeffs;
        6.0 * c3 + s * (24.0 * c4 + s * 60.0 * c5)
    }

    /// ∫₀ʰ x‴(s)² ds over the piece (0 for an open-ended tail, whose jerk is 0).
    ///
    /// x‴ is quadratic, so three-point Gauss–Legendre is exact.
    pub fn jerk_cost(&self) -> f64 {
        if !self.duration.is_finite() {
            return 0.0;
        }
        let h = self.duration;
        let r = libm::sqrt(0.6);
        let nodes = [
            (0.5 * h * (1.0 - r), 5.0 / 9.0),
            (0.5 * h, 8.0 / 9.0),
            (0.5 * h * (1.0 + r), 5.0 / 9.0),
        ];
        nodes
            .iter()
            .map(|&(s, w)| w * self.jerk(s) * self.jerk(s))
            .sum::<f64>()
            * 0.5
            * h
    }

    /// The constant-jerk piece from `state` with jerk `jerk`, lasting
    /// `duration` s: `p + v s + a s²/2 + j s³/6` (a cubic; the stop profile
    /// after the last knot is made of these).
    pub fn constant_jerk(state: &DofState, jerk: f64, duration: f64) -> Self {
        Quintic {
            coeffs: [
                state.position,
                state.velocity,
                0.5 * state.acceleration,
                jerk / 6.0,
                0.0,
                0.0,
            ],
            duration,
        }
    }

    /// Upper bounds of |x′|, |x″| and |x‴| on `[0, duration]` (finite
    /// duration; zero otherwise): the largest Bernstein coefficient of each
    /// derivative on the piece (the polynomial lies in the convex hull of
    /// its Bernstein coefficients; the first and last are its end values).
    /// About 40 operations, against a few hundred for [`peaks`](Self::peaks):
    /// a limit check needs the exact peak only where the bound exceeds it.
    pub fn bounds(&self) -> super::Peaks {
        let h = self.duration;
        if !h.is_finite() || h < 0.0 {
            return super::Peaks::default();
        }
        let [_, c1, c2, c3, c4, c5] = self.coeffs;
        let (h2, h3) = (h * h, h * h * h);
        let max_abs = |xs: &[f64]| xs.iter().fold(0.0f64, |m, &x| m.max(libm::fabs(x)));
        // x′(hu) = Σ b_k u^k, degree 4
        let (b0, b1, b2, b3, b4) = (
            c1,
            2.0 * c2 * h,
            3.0 * c3 * h2,
            4.0 * c4 * h3,
            5.0 * c5 * h3 * h,
        );
        let velocity = max_abs(&[
            b0,
            b0 + 0.25 * b1,
            b0 + 0.5 * b1 + b2 / 6.0,
            b0 + 0.75 * b1 + 0.5 * b2 + 0.25 * b3,
            b0 + b1 + b2 + b3 + b4,
        ]);
        // x″(hu), degree 3
        let (d0, d1, d2, d3) = (2.0 * c2, 6.0 * c3 * h, 12.0 * c4 * h2, 20.0 * c5 * h3);
        let acceleration = max_abs(&[
            d0,
            d0 + d1 / 3.0,
            d0 + (2.0 * d1 + d2) / 3.0,
            d0 + d1 + d2 + d3,
        ]);
        // x‴(hu), degree 2
        let (e0, e1, e2) = (6.0 * c3, 24.0 * c4 * h, 60.0 * c5 * h2);
        let jerk = max_abs(&[e0, e0 + 0.5 * e1, e0 + e1 + e2]);
        super::Peaks {
            velocity,
            acceleration,
            jerk,
        }
    }

    /// The largest |x′|, |x″| and |x‴| on `[0, min(duration, until)]`.
    pub fn peaks(&self, until: f64) -> super::Peaks {
        self.peaks_on(0.0, until)
    }

    /// The largest |x′|, |x″| and |x‴| on `[from, min(duration, until)]`
    /// (empty, all zero, when the interval is).
    ///
    /// Exact up to rounding: |x‴| (quadratic) peaks at the ends or where
    /// x⁗ = 0; |x″| (cubic) at the ends or at the real roots of the
    /// quadratic x‴ (closed form); |x′| (quartic) at the ends or at the roots
    /// of the cubic x″, each bracketed between consecutive roots of x‴ (where
    /// x″ is monotone) and found by Newton's method safeguarded by bisection
    /// (at most `ROOT_ITERATIONS` steps; it converges quadratically, in
    /// 3–6 steps, to the bracket's rounding).
    pub fn peaks_on(&self, from: f64, until: f64) -> super::Peaks {
        let hi_end = if self.duration < until {
            self.duration
        } else {
            until
        };
        let lo_end = if from > 0.0 { from } else { 0.0 };
        let mut out = super::Peaks::default();
        if !(hi_end.is_finite() && lo_end.is_finite()) || hi_end < lo_end {
            return out;
        }
        let [_, _, c2, c3, c4, c5] = self.coeffs;
        // x″ and x‴ together (Horner)
        let acc_jerk = |s: f64| {
            let a = 2.0 * c2 + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5));
            let j = 6.0 * c3 + s * (24.0 * c4 + s * 60.0 * c5);
            (a, j)
        };
        let consider = |s: f64, out: &mut super::Peaks| {
            let st = self.state(s);
            out.velocity = out.velocity.max(libm::fabs(st.velocity));
            out.acceleration = out.acceleration.max(libm::fabs(st.acceleration));
            out.jerk = out.jerk.max(libm::fabs(self.jerk(s)));
        };
        consider(lo_end, &mut out);
        consider(hi_end, &mut out);
        if c3 == 0.0 && c4 == 0.0 && c5 == 0.0 {
            return out; // constant acceleration: the ends bound everything
        }
        let inside = |s: f64| s > lo_end && s < hi_end;
        // x⁗ = 24 c₄ + 120 c₅ s = 0
        if c5 != 0.0 {
            let s = -24.0 * c4 / (120.0 * c5);
            if inside(s) {
                consider(s, &mut out);
            }
        }
        // Roots of x‴ = 6 c₃ + 24 c₄ s + 60 c₅ s² in (lo, hi): extrema of x″.
        let [q0, q1] = quadratic_roots(60.0 * c5, 24.0 * c4, 6.0 * c3);
        let q0 = q0.filter(|&s| inside(s));
        let q1 = q1.filter(|&s| inside(s));
        let (lo_cut, hi_cut) = match (q0, q1) {
            (Some(a), Some(b)) => (a.min(b), a.max(b)),
            (Some(a), None) | (None, Some(a)) => (a, a),
            (None, None) => (hi_end, hi_end),
        };
        consider(lo_cut, &mut out);
        consider(hi_cut, &mut out);
        // x″ is monotone between consecutive cuts: safeguarded Newton for
        // its root (an extremum of x′).
        for (mut lo, mut hi) in [(lo_end, lo_cut), (lo_cut, hi_cut), (hi_cut, hi_end)] {
            let (flo, _) = acc_jerk(lo);
            let (fhi, _) = acc_jerk(hi);
            let brackets = flo * fhi < 0.0; // false for NaN
            if !brackets {
                continue; // no sign change
            }
            let rising = flo < 0.0;
            let mut s = 0.5 * (lo + hi);
            for _ in 0..ROOT_ITERATIONS {
                let (f, df) = acc_jerk(s);
                if f == 0.0 {
                    break;
                }
                if (f < 0.0) == rising {
                    lo = s;
                } else {
                    hi = s;
                }
                let newton = s - f / df;
                let next = if newton > lo && newton < hi {
                    newton
                } else {
                    0.5 * (lo + hi)
                };
                if libm::fabs(next - s) <= 1e-15 * (1.0 + libm::fabs(s)) {
                    s = next;
                    break;
                }
                s = next;
            }
            consider(s, &mut out);
        }
        out
    }
}

/// Most Newton/bisection steps when locating a velocity extremum.
pub const ROOT_ITERATIONS: u32 = 48;

/// Real roots of `a s² + b s + c` (numerically stable form).
fn quadratic_roots(a: f64, b: f64, c: f64) -> [Option<f64>; 2] {
    let scale = libm::fabs(a).max(libm::fabs(b)).max(libm::fabs(c));
    if scale == 0.0 || !scale.is_finite() {
        return [None, None];
    }
    let (a, b, c) = (a / scale, b / scale, c / scale);
    if libm::fabs(a) < 1e-14 {
        if libm::fabs(b) < 1e-300 {
            return [None, None];
        }
        return [Some(-c / b), None];
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return [None, None];
    }
    let q = -0.5 * (b + libm::copysign(libm::sqrt(disc), b));
    let r1 = q / a;
    let r2 = if q != 0.0 { c / q } else { r1 };
    [Some(r1), Some(r2)]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn st(p: f64, v: f64, a: f64) -> DofState {
        DofState {
            position: p,
            velocity: v,
            acceleration: a,
        }
    }

    #[test]
    fn hermite_hits_both_end_states() {
        let q = Quintic::hermite(&st(1.0, -2.0, 3.0), &st(-0.5, 0.7, -4.0), 1.3);
        let s0 = q.state(0.0);
        let s1 = q.state(1.3);
        for (got, want) in [
            (s0.position, 1.0),
            (s0.velocity, -2.0),
            (s0.acceleration, 3.0),
            (s1.position, -0.5),
            (s1.velocity, 0.7),
            (s1.acceleration, -4.0),
        ] {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
    }

    #[test]
    fn peaks_match_dense_sampling() {
        let q = Quintic::hermite(&st(0.0, 1.0, -3.0), &st(2.0, -1.0, 5.0), 2.0);
        let p = q.peaks(f64::INFINITY);
        let mut dense = super::super::Peaks::default();
        for i in 0..=200_000 {
            let s = 2.0 * i as f64 / 200_000.0;
            let d = q.derivatives(s);
            dense.velocity = dense.velocity.max(d.velocity.abs());
            dense.acceleration = dense.acceleration.max(d.acceleration.abs());
            dense.jerk = dense.jerk.max(d.jerk.abs());
        }
        assert!(
            p.velocity >= dense.velocity - 1e-12 && p.velocity - dense.velocity < 1e-6,
            "{p:?} {dense:?}"
        );
        assert!(
            p.acceleration >= dense.acceleration - 1e-12
                && p.acceleration - dense.acceleration < 1e-6
        );
        assert!(p.jerk >= dense.jerk - 1e-12 && p.jerk - dense.jerk < 1e-6);
    }

    #[test]
    fn bounds_bound_the_dense_peaks_and_are_exact_at_the_ends() {
        for (a, b, h) in [
            (st(0.0, 1.0, -3.0), st(2.0, -1.0, 5.0), 2.0),
            (st(0.3, 0.0, 0.0), st(0.3, 0.0, 0.0), 0.7),
            (st(-1.0, 0.2, 0.1), st(1.0, 0.0, 0.0), 0.01),
        ] {
            let q = Quintic::hermite(&a, &b, h);
            let bound = q.bounds();
            let exact = q.peaks(f64::INFINITY);
            let tol = |x: f64| 1e-9 * (1.0 + x.abs());
            assert!(bound.velocity >= exact.velocity - tol(exact.velocity));
            assert!(bound.acceleration >= exact.acceleration - tol(exact.acceleration));
            assert!(bound.jerk >= exact.jerk - tol(exact.jerk));
        }
        // a constant-velocity piece: the bound is exact
        let q = Quintic::hermite(&st(0.0, 1.0, 0.0), &st(1.0, 1.0, 0.0), 1.0);
        assert!((q.bounds().velocity - 1.0).abs() < 1e-12);
    }

    #[test]
    fn jerk_cost_matches_fine_quadrature() {
        let q = Quintic::hermite(&st(0.0, 1.0, -3.0), &st(2.0, -1.0, 5.0), 1.7);
        let n = 100_000;
        let h = 1.7 / n as f64;
        let mid: f64 = (0..n)
            .map(|i| q.jerk((i as f64 + 0.5) * h).powi(2) * h)
            .sum();
        assert!((q.jerk_cost() - mid).abs() / mid < 1e-8);
    }
}
