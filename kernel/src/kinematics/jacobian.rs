//! The geometric Jacobian of a [`Chain`] at the flange (design §13).
//!
//! For revolute joint i with axis zᵢ and origin pᵢ (from the forward sweep,
//! [`Chain::frames`]) and the flange origin p_F, column i is
//!
//! ```text
//! Jᵢ = [ zᵢ × (p_F − pᵢ) ; zᵢ ]
//! ```
//!
//! so J q̇ = [v; ω]: the linear velocity of the flange origin and the
//! angular velocity of the flange, both in base coordinates (Pinocchio's
//! `LOCAL_WORLD_ALIGNED` frame Jacobian; linear rows first).

use nalgebra::{ArrayStorage, SMatrix};

use super::chain::ArmError;
use super::chain::Chain;
use super::forward::{Frames, Pose};

/// A 6 × N geometric Jacobian: rows vx, vy, vz, ωx, ωy, ωz.
pub type Jacobian<const N: usize> = SMatrix<f64, 6, N>;

impl<const N: usize> Frames<N> {
    /// The geometric Jacobian of these frames at the flange origin.
    #[inline]
    pub fn jacobian(&self) -> Jacobian<N> {
        Jacobian::from_array_storage(ArrayStorage(self.columns()))
    }

    /// The Jacobian's columns [vx, vy, vz, ωx, ωy, ωz].
    #[inline]
    pub(crate) fn columns(&self) -> [[f64; 6]; N] {
        let pe = self.flange.translation;
        let mut cols = [[0.0; 6]; N];
        for ((col, z), p) in cols
            .iter_mut()
            .zip(self.axes.iter())
            .zip(self.origins.iter())
        {
            let lin = z.cross(&(pe - p));
            *col = [lin.x, lin.y, lin.z, z.x, z.y, z.z];
        }
        cols
    }
}

impl<const N: usize> Chain<N> {
    /// The flange pose and the geometric Jacobian at `q` (rad), from one
    /// sweep; a non-finite `q` is an error naming the joint.
    pub fn forward_jacobian(&self, q: &[f64; N]) -> Result<(Pose, Jacobian<N>), ArmError> {
        let f = self.frames(q)?;
        Ok((f.flange, f.jacobian()))
    }
}

#[cfg(test)]
mod tests {
    use super::super::arms;
    use nalgebra::{SVector, Vector3};

    /// J q̇ agrees with central differences of the forward kinematics.
    #[test]
    fn jacobian_matches_finite_differences() {
        let c = arms::iiwa14_r820().unwrap();
        let q = [0.3, -0.7, 1.1, -1.4, 0.5, 0.9, -0.2];
        let (_, j) = c.forward_jacobian(&q).unwrap();
        let h = 1e-6;
        for k in 0..7 {
            let mut qp = q;
            let mut qm = q;
            qp[k] += h;
            qm[k] -= h;
            let tp = c.forward(&qp).unwrap();
            let tm = c.forward(&qm).unwrap();
            let v = (tp.translation - tm.translation) / (2.0 * h);
            // ω̂ = Ṙ Rᵀ.
            let w = (tp.rotation - tm.rotation) / (2.0 * h)
                * c.forward(&q).unwrap().rotation.transpose();
            let omega = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
            let mut e = SVector::<f64, 6>::zeros();
            e.fixed_rows_mut::<3>(0).copy_from(&v);
            e.fixed_rows_mut::<3>(3).copy_from(&omega);
            assert!((j.column(k) - e).norm() < 1e-8, "column {k}");
        }
    }
}
