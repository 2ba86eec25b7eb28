//! The exact minimum-jerk solve for one DoF (design §6, seed 002 §V).
//!
//! Knots t₀ = 0 < t₁ < … < t_m with states q_k = (p_k, v_k, a_k). The anchor
//! q₀ and full knots are known; at a partial knot only p_k is, and u_k =
//! (v_k, a_k) is unknown. With J = Σ ∫ x‴² over the quintic Hermite pieces
//! (see [`quintic`](super::quintic)), integration by parts gives
//!
//! ```text
//! ½ ∂J/∂v_k = x⁗_R(t_k⁺) − x⁗_L(t_k⁻),   ½ ∂J/∂a_k = x‴_L(t_k⁻) − x‴_R(t_k⁺)
//! ```
//!
//! so stationarity is exactly the C⁴ condition at interior partial knots and,
//! at a last partial knot (no right piece), the natural end x‴ = x⁗ = 0.
//! For a left piece of length h (D_L = p_k − p_{k−1}) and a right piece of
//! length g (D_R = p_{k+1} − p_k) the equations are
//!
//! ```text
//! A_k u_{k−1} + B_k u_k + C_k u_{k+1} = r_k
//! A_k = [ 168/h³  24/h² ;  −24/h²  −3/h ]
//! B_k = [ 192/h³ + 192/g³   36/g² − 36/h² ;  36/g² − 36/h²   9/h + 9/g ]
//! C_k = [ 168/g³  −24/g² ;  24/g²  −3/g ]
//! r_k = [ 360 (D_L/h⁴ + D_R/g⁴) ;  60 (D_R/g³ − D_L/h³) ]
//! ```
//!
//! (the g terms vanish at a last partial knot). The matrix is ½ the Hessian
//! of J in the unknowns — symmetric positive definite — so block Gaussian
//! elimination without pivoting (the block Thomas algorithm) is stable. Known
//! neighbours (the anchor, full knots) move to the right-hand side, which
//! splits the system into independent chains. Cost: O(m), no heap.

use super::quintic::Quintic;
use super::stop::Stop;
use super::{DofLimits, DofState};

/// One knot of one DoF.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Knot {
    /// Time in s after the anchor (strictly increasing, > 0).
    pub time: f64,
    /// The state; velocity and acceleration are outputs at partial knots.
    pub state: DofState,
    /// True for a full constraint.
    pub full: bool,
}

type M2 = [f64; 4]; // row-major [m00, m01, m10, m11]
type V2 = [f64; 2];

#[inline]
fn mul_mv(m: &M2, v: &V2) -> V2 {
    [m[0] * v[0] + m[1] * v[1], m[2] * v[0] + m[3] * v[1]]
}
#[inline]
fn mul_mm(a: &M2, b: &M2) -> M2 {
    [
        a[0] * b[0] + a[1] * b[2],
        a[0] * b[1] + a[1] * b[3],
        a[2] * b[0] + a[3] * b[2],
        a[2] * b[1] + a[3] * b[3],
    ]
}

/// Solve v, a at the partial knots of `knots` in place. `C` sizes the
/// workspace; knots beyond it are ignored. Returns false if a pivot is
/// singular or a value non-finite (the knots are then unspecified).
#[allow(clippy::indexing_slicing)] // fixed-size 2×2 arrays, constant indices only
pub fn solve_knots<const C: usize>(anchor: &DofState, knots: &mut [Knot]) -> bool {
    let m = knots.len().min(C);
    let mut ms = [[0.0f64; 4]; C];
    let mut ys = [[0.0f64; 2]; C];
    let mut prev_t = 0.0;
    let mut prev_p = anchor.position;
    let mut prev_u: V2 = [anchor.velocity, anchor.acceleration];
    let mut prev_partial = false;
    let mut prev_m: M2 = [0.0; 4];
    let mut prev_y: V2 = [0.0; 2];
    for k in 0..m {
        let (Some(knot), Some(mk), Some(yk)) =
            (knots.get(k).copied(), ms.get_mut(k), ys.get_mut(k))
        else {
            return false;
        };
        if knot.full {
            prev_t = knot.time;
            prev_p = knot.state.position;
            prev_u = [knot.state.velocity, knot.state.acceleration];
            prev_partial = false;
            continue;
        }
        let ih = 1.0 / (knot.time - prev_t);
        let (ih2, dl) = (ih * ih, knot.state.position - prev_p);
        let ih3 = ih2 * ih;
        let a: M2 = [168.0 * ih3, 24.0 * ih2, -24.0 * ih2, -3.0 * ih];
        let mut b: M2 = [192.0 * ih3, -36.0 * ih2, -36.0 * ih2, 9.0 * ih];
        let mut r: V2 = [360.0 * dl * ih3 * ih, -60.0 * dl * ih3];
        let mut c: M2 = [0.0; 4];
        if let Some(nx) = knots.get(k + 1).filter(|_| k + 1 < m) {
            let ig = 1.0 / (nx.time - knot.time);
            let (ig2, dr) = (ig * ig, nx.state.position - knot.state.position);
            let ig3 = ig2 * ig;
            b[0] += 192.0 * ig3;
            b[1] += 36.0 * ig2;
            b[2] += 36.0 * ig2;
            b[3] += 9.0 * ig;
            r[0] += 360.0 * dr * ig3 * ig;
            r[1] += 60.0 * dr * ig3;
            c = [168.0 * ig3, -24.0 * ig2, 24.0 * ig2, -3.0 * ig];
            if nx.full {
                let cu = mul_mv(&c, &[nx.state.velocity, nx.state.acceleration]);
                r = [r[0] - cu[0], r[1] - cu[1]];
                c = [0.0; 4];
            }
        }
        if prev_partial {
            let am = mul_mm(&a, &prev_m);
            let ay = mul_mv(&a, &prev_y);
            b = [b[0] - am[0], b[1] - am[1], b[2] - am[2], b[3] - am[3]];
            r = [r[0] - ay[0], r[1] - ay[1]];
        } else {
            let au = mul_mv(&a, &prev_u);
            r = [r[0] - au[0], r[1] - au[1]];
        }
        let det = b[0] * b[3] - b[1] * b[2];
        if !(det.is_finite() && det != 0.0) {
            return false;
        }
        let id = 1.0 / det;
        let binv: M2 = [b[3] * id, -b[1] * id, -b[2] * id, b[0] * id];
        *mk = mul_mm(&binv, &c);
        *yk = mul_mv(&binv, &r);
        prev_m = *mk;
        prev_y = *yk;
        prev_t = knot.time;
        prev_p = knot.state.position;
        prev_partial = true;
    }
    // back substitution: u_k = y_k − M_k u_{k+1}
    let mut next_u: V2 = [0.0; 2];
    // indexed from the end (a reversed zip of three iterators keeps an
    // `unreachable!` the optimiser cannot remove: design §10)
    for k in (0..m).rev() {
        let (Some(knot), Some(mk), Some(yk)) = (knots.get_mut(k), ms.get(k), ys.get(k)) else {
            return false;
        };
        if knot.full {
            next_u = [0.0; 2];
            continue;
        }
        let mu = mul_mv(mk, &next_u);
        let u = [yk[0] - mu[0], yk[1] - mu[1]];
        if !(u[0].is_finite() && u[1].is_finite()) {
            return false;
        }
        knot.state.velocity = u[0];
        knot.state.acceleration = u[1];
        next_u = u;
    }
    true
}

/// The solution for one DoF in solution time τ (τ = 0 when it was built):
/// one quintic per interval between knots, then the [`Stop`] from the last
/// knot's state (or from the anchor when there is no knot), then rest.
///
/// Before the last knot this is the exact minimum-jerk optimum. The
/// receding horizon does not rebuild it at each 200 Hz step: re-solving
/// from a state on the optimum reproduces the optimum (Bellman), so a step
/// only advances τ, and the solution stays the one solved from the exact
/// initial state (no re-anchoring rounding, whatever the knot times).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DofSolution<const C: usize> {
    pieces: [Quintic; C],
    ends: [f64; C],
    n: usize,
    stop: Stop,
    tail_start: f64,
    /// Index of the first piece not yet passed (a search hint, see
    /// [`advance_to`](Self::advance_to)).
    first: usize,
}

impl<const C: usize> DofSolution<C> {
    /// Stop from `state` under `limits` (then hold): no knots.
    pub fn stop_from(state: &DofState, limits: &DofLimits) -> Self {
        DofSolution {
            pieces: [Quintic::default(); C],
            ends: [0.0; C],
            n: 0,
            stop: Stop::from_state(state, limits),
            tail_start: 0.0,
            first: 0,
        }
    }

    /// Hold `position` at rest: no knots.
    pub fn hold(position: f64) -> Self {
        Self::stop_from(
            &DofState::at(position),
            &DofLimits {
                velocity: 1.0,
                acceleration: 1.0,
                jerk: 1.0,
            },
        )
    }

    /// Rebuild from the anchor (at τ = 0) and solved knots; the stop after
    /// the last knot uses `limits`.
    pub fn build(&mut self, anchor: &DofState, knots: &[Knot], limits: &DofLimits) {
        let mut prev_t = 0.0;
        let mut prev = *anchor;
        let mut n = 0;
        // indexed, not a zip of three iterators (whose adapter keeps an
        // `unreachable!` the optimiser cannot remove: design §10)
        for (i, knot) in knots.iter().enumerate().take(C) {
            let (Some(piece), Some(end)) = (self.pieces.get_mut(i), self.ends.get_mut(i)) else {
                break;
            };
            *piece = Quintic::hermite(&prev, &knot.state, knot.time - prev_t);
            *end = knot.time;
            prev_t = knot.time;
            prev = knot.state;
            n += 1;
        }
        self.n = n;
        self.stop = Stop::from_state(&prev, limits);
        self.tail_start = prev_t;
        self.first = 0;
    }

    /// Note that time has reached τ = `t` (monotone in use): later lookups
    /// at or after `t` start from the piece containing it. Lookups before it
    /// stay correct (they search).
    #[inline]
    pub fn advance_to(&mut self, t: f64) {
        while self.first < self.n && self.ends.get(self.first).is_some_and(|&e| e <= t) {
            self.first += 1;
        }
    }

    /// The pieces before the stop.
    pub fn pieces(&self) -> &[Quintic] {
        self.pieces.get(..self.n).unwrap_or(&[])
    }

    /// End times (τ) of the pieces.
    pub fn piece_ends(&self) -> &[f64] {
        self.ends.get(..self.n).unwrap_or(&[])
    }

    /// The stop after the last knot, and its start time τ.
    pub fn stop(&self) -> (&Stop, f64) {
        (&self.stop, self.tail_start)
    }

    /// Time τ of the last knot (0 when there is none).
    pub fn end_time(&self) -> f64 {
        self.tail_start
    }

    /// Time τ at which the DoF is at rest for good (the stop's end).
    pub fn rest_time(&self) -> f64 {
        self.tail_start + self.stop.duration()
    }

    /// Number of knots.
    pub fn knots(&self) -> usize {
        self.n
    }

    /// Knots after τ = `t`.
    pub fn knots_after(&self, t: f64) -> usize {
        self.n - self.piece_ends().partition_point(|&e| e <= t)
    }

    /// The piece containing τ = `t` and its start time, or None in the stop.
    #[inline]
    fn piece_at(&self, t: f64) -> Option<(&Quintic, f64)> {
        let ends = self.piece_ends();
        let start_of = |i: usize| match i.checked_sub(1) {
            Some(j) => ends.get(j).copied().unwrap_or(0.0),
            None => 0.0,
        };
        let mut i = self.first;
        if t >= start_of(i) {
            while ends.get(i).is_some_and(|&e| e <= t) {
                i += 1;
            }
        } else {
            i = ends.partition_point(|&e| e <= t);
        }
        let piece = self.pieces.get(i).filter(|_| i < self.n)?;
        Some((piece, start_of(i)))
    }

    /// Position, velocity and acceleration at τ = `t ≥ 0`.
    #[inline]
    pub fn state_at(&self, t: f64) -> DofState {
        match self.piece_at(t) {
            Some((piece, start)) => piece.state(t - start),
            None => self.stop.state_at(t - self.tail_start),
        }
    }

    /// Position, velocity, acceleration and jerk at τ = `t ≥ 0`.
    pub fn derivatives_at(&self, t: f64) -> super::quintic::Derivatives {
        match self.piece_at(t) {
            Some((piece, start)) => piece.derivatives(t - start),
            None => {
                let s = self.stop.state_at(t - self.tail_start);
                super::quintic::Derivatives {
                    position: s.position,
                    velocity: s.velocity,
                    acceleration: s.acceleration,
                    jerk: self.stop.jerk_at(t - self.tail_start),
                }
            }
        }
    }

    /// Peak |v|, |a|, |jerk| from τ = `from` on, the stop included.
    pub fn peaks_from(&self, from: f64) -> super::Peaks {
        let mut out = self.stop.peaks_from(from - self.tail_start);
        let mut start = 0.0;
        for (piece, &end) in self.pieces().iter().zip(self.piece_ends()) {
            if end > from {
                out = out.max(&piece.peaks_on(from - start, f64::INFINITY));
            }
            start = end;
        }
        out
    }

    /// Peak |v|, |a|, |jerk| of the whole solution (from τ = 0).
    pub fn peaks(&self) -> super::Peaks {
        self.peaks_from(0.0)
    }

    /// The first limit the whole solution (from τ = 0, the stop included)
    /// exceeds by more than the relative `slack`, with its exact peak; None
    /// when within. Each piece is checked on its Bernstein bounds first and
    /// exactly only where a bound exceeds a limit.
    pub fn exceeds(&self, limits: &DofLimits, slack: f64) -> Option<(super::Quantity, f64)> {
        use super::Quantity;
        // above the limit, or NaN
        let over = |peak: f64, limit: f64| {
            matches!(
                peak.partial_cmp(&(limit * (1.0 + slack))),
                Some(core::cmp::Ordering::Greater) | None
            )
        };
        for q in self.pieces().iter().chain(self.stop.phases().iter()) {
            let b = q.bounds();
            let any_over = over(b.velocity, limits.velocity)
                || over(b.acceleration, limits.acceleration)
                || over(b.jerk, limits.jerk);
            if !any_over {
                continue;
            }
            let p = q.peaks(f64::INFINITY);
            for (quantity, peak, limit) in [
                (Quantity::Velocity, p.velocity, limits.velocity),
                (Quantity::Acceleration, p.acceleration, limits.acceleration),
                (Quantity::Jerk, p.jerk, limits.jerk),
            ] {
                if over(peak, limit) {
                    return Some((quantity, peak));
                }
            }
        }
        None
    }

    /// ∫ x‴² over the pieces (τ = 0 to the last knot).
    pub fn jerk_cost(&self) -> f64 {
        self.pieces().iter().map(Quintic::jerk_cost).sum()
    }

    /// True when every coefficient is finite.
    pub fn is_finite(&self) -> bool {
        self.pieces()
            .iter()
            .chain(self.stop.phases().iter())
            .all(|q| q.coeffs.iter().all(|c| c.is_finite()))
            && self.stop.rest_position().is_finite()
    }
}
