//! Yoshikawa's manipulability of a serial arm and its gradient (design §13).
//!
//! With the 6 × N geometric Jacobian J ([`super::jacobian`]; column
//! Jᵢ = [vᵢ; zᵢ], vᵢ = zᵢ × (p_F − pᵢ) its linear part, zᵢ the axis of
//! joint i), the manipulability is w = √det(J Jᵀ): the volume of the
//! ellipsoid of flange twists that unit joint speeds reach, zero at a
//! singularity. J Jᵀ = L Lᵀ by a 6 × 6 Cholesky factorisation, so
//! w = Π Lᵢᵢ; [`super::dls`] reuses the same factor for its solve.
//!
//! **The gradient, analytically.** By Jacobi's formula for the derivative
//! of a determinant (the two halves of ∂(J Jᵀ) are each other's
//! transposes, and the square root halves the factor 2),
//!
//! ```text
//! ∂w/∂q_k = w · tr( (J Jᵀ)⁻¹ (∂J/∂q_k) Jᵀ ) = w · Σᵢ mᵢ · ∂Jᵢ/∂q_k,   mᵢ = (J Jᵀ)⁻¹ Jᵢ = [aᵢ; bᵢ].
//! ```
//!
//! For revolute joints the derivative of a column is a cross product of
//! the columns themselves (joint k turns everything after it about z_k):
//!
//! ```text
//! ∂Jᵢ/∂q_k = [z_k × vᵢ ; z_k × zᵢ]   for k ≤ i,
//! ∂Jᵢ/∂q_k = [zᵢ × v_k ; 0]          for k > i
//! ```
//!
//! (the Hessian of the geometric Jacobian as in Haviland & Corke, 2023).
//! Rather than forming its N² columns, the triple product's cyclic symmetry
//! a · (b × c) = b · (c × a) separates the sum into one suffix and one
//! prefix sum:
//!
//! ```text
//! ∂w/∂q_k = w · ( z_k · Σ_{i ≥ k} cᵢ  +  v_k · Σ_{i < k} dᵢ ),   cᵢ = vᵢ × aᵢ + zᵢ × bᵢ,   dᵢ = aᵢ × zᵢ,
//! ```
//!
//! so ∇w costs N solves with the factor already computed and three cross
//! products per joint. It is exact up to rounding: the tests compare it
//! with central differences of w computed by a dense determinant. Where
//! J Jᵀ is numerically singular (the factorisation fails) neither w's
//! factor nor the gradient exist, and [`Chain::manipulability`] returns
//! `None`.

use super::chain::{ArmError, Chain};
use super::forward::check_q;

/// w = √det(J Jᵀ) and its gradient ∇w at one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Manipulability<const N: usize> {
    /// w (m³ for a six-row J with three linear rows in m).
    pub value: f64,
    /// ∂w/∂qᵢ per joint (w's unit per rad).
    pub gradient: [f64; N],
}

impl<const N: usize> Chain<N> {
    /// The manipulability and its analytic gradient at `q` (rad); `None`
    /// where J Jᵀ is numerically singular (its Cholesky factorisation
    /// fails). A non-finite `q` is an error naming the joint.
    pub fn manipulability(&self, q: &[f64; N]) -> Result<Option<Manipulability<N>>, ArmError> {
        check_q(q)?;
        let cols = self.sweep(q).columns();
        Ok(cholesky6(&outer_sum(&cols), 0.0).map(|l| {
            let value = l.det_l();
            Manipulability {
                value,
                gradient: gradient(&cols, &l, value),
            }
        }))
    }
}

/// a × b.
#[inline(always)]
fn cross([a0, a1, a2]: [f64; 3], [b0, b1, b2]: [f64; 3]) -> [f64; 3] {
    [a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0]
}

/// a · b.
#[inline(always)]
fn dot([a0, a1, a2]: [f64; 3], [b0, b1, b2]: [f64; 3]) -> f64 {
    a0 * b0 + a1 * b1 + a2 * b2
}

/// ∇w from the columns of J, the Cholesky factor `l` of J Jᵀ (unshifted)
/// and w = det L (the formula of the module docs).
#[inline]
pub(super) fn gradient<const N: usize>(cols: &[[f64; 6]; N], l: &Chol6, w: f64) -> [f64; N] {
    let mut g = [0.0; N];
    let mut c = [[0.0; 3]; N];
    // Forward: cᵢ, and the prefix part v_k · Σ_{i<k} dᵢ.
    let mut prefix = [0.0; 3];
    for ((gk, ck), col) in g.iter_mut().zip(c.iter_mut()).zip(cols.iter()) {
        let [vx, vy, vz, zx, zy, zz] = *col;
        let [ax, ay, az, bx, by, bz] = solve6(l, col);
        let (v, z, a, b) = ([vx, vy, vz], [zx, zy, zz], [ax, ay, az], [bx, by, bz]);
        *gk = dot(v, prefix);
        let d = cross(a, z);
        for (p, di) in prefix.iter_mut().zip(d) {
            *p += di;
        }
        let (ca, cb) = (cross(v, a), cross(z, b));
        *ck = [ca[0] + cb[0], ca[1] + cb[1], ca[2] + cb[2]];
    }
    // Backward: the suffix part z_k · Σ_{i≥k} cᵢ.
    let mut suffix = [0.0; 3];
    for ((gk, ck), col) in g.iter_mut().zip(c.iter()).zip(cols.iter()).rev() {
        for (s, ci) in suffix.iter_mut().zip(ck) {
            *s += ci;
        }
        let [_, _, _, zx, zy, zz] = *col;
        *gk = w * (*gk + dot([zx, zy, zz], suffix));
    }
    g
}

/// The lower triangle of Σₖ cₖ cₖᵀ over the columns: J Jᵀ (symmetric;
/// the upper triangle is left 0, [`cholesky6`] reads only the lower).
#[inline]
pub(super) fn outer_sum<const N: usize>(cols: &[[f64; 6]; N]) -> [[f64; 6]; 6] {
    let mut a = [[0.0; 6]; 6];
    let [[a00, ..], [a10, a11, ..], [a20, a21, a22, ..], [a30, a31, a32, a33, ..], [a40, a41, a42, a43, a44, _], [a50, a51, a52, a53, a54, a55]] =
        &mut a;
    for &[c0, c1, c2, c3, c4, c5] in cols.iter() {
        *a00 += c0 * c0;
        *a10 += c1 * c0;
        *a11 += c1 * c1;
        *a20 += c2 * c0;
        *a21 += c2 * c1;
        *a22 += c2 * c2;
        *a30 += c3 * c0;
        *a31 += c3 * c1;
        *a32 += c3 * c2;
        *a33 += c3 * c3;
        *a40 += c4 * c0;
        *a41 += c4 * c1;
        *a42 += c4 * c2;
        *a43 += c4 * c3;
        *a44 += c4 * c4;
        *a50 += c5 * c0;
        *a51 += c5 * c1;
        *a52 += c5 * c2;
        *a53 += c5 * c3;
        *a54 += c5 * c4;
        *a55 += c5 * c5;
    }
    a
}

/// The Cholesky factor L Lᵀ of a 6 × 6 symmetric positive definite
/// matrix: L's lower triangle (row-major) and the reciprocals of its
/// diagonal.
#[derive(Debug, Clone, Copy)]
pub(super) struct Chol6 {
    l: [[f64; 6]; 6],
    inv: [f64; 6],
}

impl Chol6 {
    /// det(L) = √det(A).
    pub(super) fn det_l(&self) -> f64 {
        let [i0, i1, i2, i3, i4, i5] = self.inv;
        1.0 / (i0 * i1 * i2 * i3 * i4 * i5)
    }
}

/// A pivot: √v when v is finite and > 0.
#[inline]
fn pivot(v: f64) -> Option<f64> {
    // NaN fails both comparisons.
    if v > 0.0 && v < f64::INFINITY {
        Some(libm::sqrt(v))
    } else {
        None
    }
}

/// The factor of `a + shift I` from `a`'s lower triangle, or `None` when a
/// pivot is not finite and > 0. Written out for 6 × 6 (no indexing).
#[inline]
pub(super) fn cholesky6(a: &[[f64; 6]; 6], shift: f64) -> Option<Chol6> {
    let [[a00, ..], [a10, a11, ..], [a20, a21, a22, ..], [a30, a31, a32, a33, ..], [a40, a41, a42, a43, a44, _], [a50, a51, a52, a53, a54, a55]] =
        *a;
    let l00 = pivot(a00 + shift)?;
    let i0 = 1.0 / l00;
    let l10 = a10 * i0;
    let l11 = pivot(a11 + shift - l10 * l10)?;
    let i1 = 1.0 / l11;
    let l20 = a20 * i0;
    let l21 = (a21 - l20 * l10) * i1;
    let l22 = pivot(a22 + shift - l20 * l20 - l21 * l21)?;
    let i2 = 1.0 / l22;
    let l30 = a30 * i0;
    let l31 = (a31 - l30 * l10) * i1;
    let l32 = (a32 - l30 * l20 - l31 * l21) * i2;
    let l33 = pivot(a33 + shift - l30 * l30 - l31 * l31 - l32 * l32)?;
    let i3 = 1.0 / l33;
    let l40 = a40 * i0;
    let l41 = (a41 - l40 * l10) * i1;
    let l42 = (a42 - l40 * l20 - l41 * l21) * i2;
    let l43 = (a43 - l40 * l30 - l41 * l31 - l42 * l32) * i3;
    let l44 = pivot(a44 + shift - l40 * l40 - l41 * l41 - l42 * l42 - l43 * l43)?;
    let i4 = 1.0 / l44;
    let l50 = a50 * i0;
    let l51 = (a51 - l50 * l10) * i1;
    let l52 = (a52 - l50 * l20 - l51 * l21) * i2;
    let l53 = (a53 - l50 * l30 - l51 * l31 - l52 * l32) * i3;
    let l54 = (a54 - l50 * l40 - l51 * l41 - l52 * l42 - l53 * l43) * i4;
    let l55 = pivot(a55 + shift - l50 * l50 - l51 * l51 - l52 * l52 - l53 * l53 - l54 * l54)?;
    let i5 = 1.0 / l55;
    Some(Chol6 {
        l: [
            [l00, 0.0, 0.0, 0.0, 0.0, 0.0],
            [l10, l11, 0.0, 0.0, 0.0, 0.0],
            [l20, l21, l22, 0.0, 0.0, 0.0],
            [l30, l31, l32, l33, 0.0, 0.0],
            [l40, l41, l42, l43, l44, 0.0],
            [l50, l51, l52, l53, l54, l55],
        ],
        inv: [i0, i1, i2, i3, i4, i5],
    })
}

/// y with L Lᵀ y = b (forward then back substitution), written out.
#[inline]
pub(super) fn solve6(c: &Chol6, b: &[f64; 6]) -> [f64; 6] {
    let [[_, ..], [l10, ..], [l20, l21, ..], [l30, l31, l32, ..], [l40, l41, l42, l43, ..], [l50, l51, l52, l53, l54, _]] =
        c.l;
    let [i0, i1, i2, i3, i4, i5] = c.inv;
    let [b0, b1, b2, b3, b4, b5] = *b;
    let z0 = b0 * i0;
    let z1 = (b1 - l10 * z0) * i1;
    let z2 = (b2 - l20 * z0 - l21 * z1) * i2;
    let z3 = (b3 - l30 * z0 - l31 * z1 - l32 * z2) * i3;
    let z4 = (b4 - l40 * z0 - l41 * z1 - l42 * z2 - l43 * z3) * i4;
    let z5 = (b5 - l50 * z0 - l51 * z1 - l52 * z2 - l53 * z3 - l54 * z4) * i5;
    let y5 = z5 * i5;
    let y4 = (z4 - l54 * y5) * i4;
    let y3 = (z3 - l43 * y4 - l53 * y5) * i3;
    let y2 = (z2 - l32 * y3 - l42 * y4 - l52 * y5) * i2;
    let y1 = (z1 - l21 * y2 - l31 * y3 - l41 * y4 - l51 * y5) * i1;
    let y0 = (z0 - l10 * y1 - l20 * y2 - l30 * y3 - l40 * y4 - l50 * y5) * i0;
    [y0, y1, y2, y3, y4, y5]
}

#[cfg(test)]
mod tests {
    use super::super::arms;
    use nalgebra::SMatrix;

    /// w by a dense determinant (nalgebra's LU), independent of the
    /// Cholesky path.
    fn w_dense<const N: usize>(c: &super::Chain<N>, q: &[f64; N]) -> f64 {
        let (_, j) = c.forward_jacobian(q).unwrap();
        let a: SMatrix<f64, 6, 6> = j * j.transpose();
        a.determinant().max(0.0).sqrt()
    }

    #[test]
    fn gradient_matches_central_differences_at_one_pose() {
        let c = arms::iiwa14_r820().unwrap();
        let q = [0.3, -0.7, 1.1, -1.4, 0.5, 0.9, -0.2];
        let m = c.manipulability(&q).unwrap().unwrap();
        assert!((m.value - w_dense(&c, &q)).abs() < 1e-14);
        let h = 1e-6;
        for k in 0..7 {
            let (mut qp, mut qm) = (q, q);
            qp[k] += h;
            qm[k] -= h;
            let fd = (w_dense(&c, &qp) - w_dense(&c, &qm)) / (2.0 * h);
            assert!(
                (m.gradient[k] - fd).abs() < 1e-8,
                "joint {k}: {} vs {fd}",
                m.gradient[k]
            );
        }
    }

    #[test]
    fn singular_is_none_and_non_finite_is_an_error() {
        let c = arms::iiwa14_r820().unwrap();
        // Straight up with joints 1, 3, 5 and 7 on one line: rank 4.
        assert_eq!(c.manipulability(&[0.0; 7]).unwrap(), None);
        let mut q = [0.0; 7];
        q[2] = f64::NAN;
        assert!(c.manipulability(&q).is_err());
    }
}
