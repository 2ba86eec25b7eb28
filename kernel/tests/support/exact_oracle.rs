//! An exact oracle of the minimum-jerk problem of one DoF (design §6):
//! the dense optimality system — 6 power-basis coefficients per piece in
//! local time; the initial state; position (and, at full knots, velocity
//! and acceleration) at every knot; continuity of x…x⁗ at partial knots
//! (C⁴, the stationarity conditions); the natural end x‴ = x⁗ = 0 after a
//! last partial knot — solved by Gaussian elimination in exact rational
//! arithmetic (`num-rational` over `num-bigint`). Every f64 input is an
//! exact dyadic rational, so the coefficients are the exact optimum of the
//! problem as given; only their final rounding to f64 is inexact.
//!
//! Independent of the generator: no block-tridiagonal formulas, no
//! re-anchoring, no floating point in the solve. Shared (by `#[path]`) by
//! the kernel's and the replay CLI's tests.
#![allow(dead_code, clippy::indexing_slicing, clippy::needless_range_loop)]

use num_bigint::BigInt;
use num_rational::BigRational;
use num_traits::{One, ToPrimitive, Zero};

/// One knot of the oracle: time (s from the initial state), position, and
/// the velocity and acceleration when full.
#[derive(Debug, Clone, Copy)]
pub struct Knot {
    /// Time, s.
    pub t: f64,
    /// Position.
    pub p: f64,
    /// Some((v, a)) for a full knot.
    pub va: Option<(f64, f64)>,
}

fn q(x: f64) -> BigRational {
    BigRational::from_float(x).expect("finite input")
}

/// The exact solution: per piece its start time and coefficients (f64,
/// rounded once from the exact values).
pub struct Solution {
    starts: Vec<f64>,
    ends: Vec<f64>,
    coeffs: Vec<[f64; 6]>,
}

/// d-th derivative row of Σ cᵢ sⁱ at s.
fn deriv(d: usize, s: &BigRational) -> [BigRational; 6] {
    core::array::from_fn(|i| {
        if i < d {
            BigRational::zero()
        } else {
            let mut f = BigInt::one();
            for k in 0..d {
                f *= BigInt::from(i - k);
            }
            let mut pow = BigRational::one();
            for _ in 0..(i - d) {
                pow *= s;
            }
            BigRational::from_integer(f) * pow
        }
    })
}

/// Solve exactly from `(p0, v0, a0)` through `knots` (times strictly
/// increasing, > 0). Empty knots give no pieces.
pub fn solve(p0: f64, v0: f64, a0: f64, knots: &[Knot]) -> Solution {
    let n = knots.len();
    let m = 6 * n;
    let mut a: Vec<Vec<BigRational>> = vec![vec![BigRational::zero(); m + 1]; m];
    let mut r = 0usize;
    let put = |a: &mut Vec<Vec<BigRational>>,
               r: usize,
               piece: usize,
               row: &[BigRational; 6],
               sign: i32| {
        for i in 0..6 {
            let v = if sign > 0 {
                row[i].clone()
            } else {
                -row[i].clone()
            };
            a[r][6 * piece + i] += v;
        }
    };
    if n > 0 {
        let zero = BigRational::zero();
        for (d, val) in [(0, p0), (1, v0), (2, a0)] {
            put(&mut a, r, 0, &deriv(d, &zero), 1);
            a[r][m] = q(val);
            r += 1;
        }
    }
    let mut t_prev = BigRational::zero();
    for (j, k) in knots.iter().enumerate() {
        let tk = q(k.t);
        let h = &tk - &t_prev;
        let last = j + 1 == n;
        let zero = BigRational::zero();
        put(&mut a, r, j, &deriv(0, &h), 1);
        a[r][m] = q(k.p);
        r += 1;
        match (k.va, last) {
            (Some((v, acc)), _) => {
                put(&mut a, r, j, &deriv(1, &h), 1);
                a[r][m] = q(v);
                r += 1;
                put(&mut a, r, j, &deriv(2, &h), 1);
                a[r][m] = q(acc);
                r += 1;
                if !last {
                    for (d, val) in [(0, k.p), (1, v), (2, acc)] {
                        put(&mut a, r, j + 1, &deriv(d, &zero), 1);
                        a[r][m] = q(val);
                        r += 1;
                    }
                }
            }
            (None, true) => {
                for d in [3, 4] {
                    put(&mut a, r, j, &deriv(d, &h), 1);
                    r += 1;
                }
            }
            (None, false) => {
                put(&mut a, r, j + 1, &deriv(0, &zero), 1);
                a[r][m] = q(k.p);
                r += 1;
                for d in 1..=4 {
                    put(&mut a, r, j, &deriv(d, &h), 1);
                    put(&mut a, r, j + 1, &deriv(d, &zero), -1);
                    r += 1;
                }
            }
        }
        t_prev = tk;
    }
    assert_eq!(r, m);
    // Gaussian elimination, exact: any non-zero pivot will do.
    for col in 0..m {
        let piv = (col..m)
            .find(|&i| !a[i][col].is_zero())
            .expect("the optimality system is regular");
        a.swap(col, piv);
        let inv = a[col][col].recip();
        for c in col..=m {
            a[col][c] = &a[col][c] * &inv;
        }
        for i in 0..m {
            if i != col && !a[i][col].is_zero() {
                let f = a[i][col].clone();
                for c in col..=m {
                    let d = &f * &a[col][c];
                    a[i][c] -= d;
                }
            }
        }
    }
    let mut starts = Vec::with_capacity(n);
    let mut ends = Vec::with_capacity(n);
    let mut coeffs = Vec::with_capacity(n);
    let mut prev = 0.0;
    for (j, k) in knots.iter().enumerate() {
        starts.push(prev);
        ends.push(k.t);
        coeffs.push(core::array::from_fn(|i| {
            a[6 * j + i][m].to_f64().expect("finite")
        }));
        prev = k.t;
    }
    Solution {
        starts,
        ends,
        coeffs,
    }
}

impl Solution {
    /// Time of the last knot (0 without knots).
    pub fn end(&self) -> f64 {
        self.ends.last().copied().unwrap_or(0.0)
    }

    /// (x, x′, x″) at `t` in [0, end()].
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let j = self
            .ends
            .iter()
            .position(|&e| t < e)
            .unwrap_or(self.ends.len().saturating_sub(1));
        let c = &self.coeffs[j];
        let s = t - self.starts[j];
        let p = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))));
        let v = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])));
        let a = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]));
        (p, v, a)
    }
}
