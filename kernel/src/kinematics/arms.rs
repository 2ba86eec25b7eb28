//! Shipped parameter tables (design §13): the KUKA LBR iiwa 14 R820
//! (7 joints) and the Universal Robots UR5e (6 joints).
//!
//! Both arms are published in the classic (distal) DH convention; a classic
//! table (θᵢ, dᵢ, aᵢ, αᵢ) becomes the modified one of [`super::chain`] by
//! moving each (aᵢ, αᵢ) down one row: row i + 1 gets α_i, a_i, row 1 gets
//! α₀ = a₀ = 0, and the last (a_N, α_N) is the flange row (zero for both
//! arms). The Pinocchio test (`tools/kinematics`) evaluates the published
//! classic tables directly and checks them against these rows.
//!
//! **LBR iiwa 14 R820.** Link lengths from KUKA's specification
//! ("LBR iiwa 7 R800, LBR iiwa 14 R820", axis data and dimensions):
//! base–shoulder d_bs = 0.36 m, shoulder–elbow d_se = 0.42 m,
//! elbow–wrist d_ew = 0.40 m, wrist–flange d_wf = 0.126 m (the same sums
//! as the joint origins of the `iiwa_stack` URDF: 0.1575 + 0.2025,
//! 0.2045 + 0.2155, 0.1845 + 0.2155, 0.081 + 0.045). Classic DH, as used by
//! Faria et al., "Position-based kinematics for 7-DoF serial manipulators
//! with global configuration control, joint limit and singularity
//! avoidance", Mech. Mach. Theory 121 (2018), Table 1:
//!
//! | i | dᵢ | aᵢ | αᵢ |
//! |---|---|---|---|
//! | 1 | 0.36 | 0 | −π/2 |
//! | 2 | 0 | 0 | π/2 |
//! | 3 | 0.42 | 0 | π/2 |
//! | 4 | 0 | 0 | −π/2 |
//! | 5 | 0.40 | 0 | −π/2 |
//! | 6 | 0 | 0 | π/2 |
//! | 7 | 0.126 | 0 | 0 |
//!
//! Joint ranges ±170°, ±120°, ±170°, ±120°, ±170°, ±120°, ±175° and speeds
//! 85, 85, 100, 75, 130, 135, 135 °/s (KUKA's specification, LBR iiwa 14
//! R820). KUKA publishes no joint accelerations: 10 rad/s² for every joint
//! is this project's choice.
//!
//! **UR5e.** Universal Robots' published "DH parameters for calculations of
//! kinematics and dynamics" for the UR5e (classic DH):
//!
//! | i | dᵢ | aᵢ | αᵢ |
//! |---|---|---|---|
//! | 1 | 0.1625 | 0 | π/2 |
//! | 2 | 0 | −0.425 | 0 |
//! | 3 | 0 | −0.3922 | 0 |
//! | 4 | 0.1333 | 0 | π/2 |
//! | 5 | 0.0997 | 0 | −π/2 |
//! | 6 | 0.0996 | 0 | 0 |
//!
//! Joint ranges ±360° and speeds 180 °/s for every joint (UR5e technical
//! specifications). UR publishes no joint accelerations: 10 rad/s² for
//! every joint is this project's choice.

use core::f64::consts::{FRAC_PI_2, PI};

use super::chain::{Chain, ChainError, ChainSpec, DhRow, JointLimits};
use super::dls::DlsConfig;

const fn deg(x: f64) -> f64 {
    x * PI / 180.0
}

/// The iiwa's joint limits (positions, speeds: KUKA; accelerations: ours).
const IIWA_LIMITS: [JointLimits; 7] = [
    JointLimits::symmetric(deg(170.0), deg(85.0), 10.0),
    JointLimits::symmetric(deg(120.0), deg(85.0), 10.0),
    JointLimits::symmetric(deg(170.0), deg(100.0), 10.0),
    JointLimits::symmetric(deg(120.0), deg(75.0), 10.0),
    JointLimits::symmetric(deg(170.0), deg(130.0), 10.0),
    JointLimits::symmetric(deg(120.0), deg(135.0), 10.0),
    JointLimits::symmetric(deg(175.0), deg(135.0), 10.0),
];

/// The KUKA LBR iiwa 14 R820 in modified DH (see the module docs).
pub const IIWA14_R820: ChainSpec<7> = ChainSpec {
    rows: [
        DhRow::new(0.0, 0.0, 0.36, 0.0),
        DhRow::new(-FRAC_PI_2, 0.0, 0.0, 0.0),
        DhRow::new(FRAC_PI_2, 0.0, 0.42, 0.0),
        DhRow::new(FRAC_PI_2, 0.0, 0.0, 0.0),
        DhRow::new(-FRAC_PI_2, 0.0, 0.40, 0.0),
        DhRow::new(-FRAC_PI_2, 0.0, 0.0, 0.0),
        DhRow::new(FRAC_PI_2, 0.0, 0.126, 0.0),
    ],
    flange: DhRow::new(0.0, 0.0, 0.0, 0.0),
    limits: IIWA_LIMITS,
};

/// The Universal Robots UR5e in modified DH (see the module docs).
pub const UR5E: ChainSpec<6> = ChainSpec {
    rows: [
        DhRow::new(0.0, 0.0, 0.1625, 0.0),
        DhRow::new(FRAC_PI_2, 0.0, 0.0, 0.0),
        DhRow::new(0.0, -0.425, 0.0, 0.0),
        DhRow::new(0.0, -0.3922, 0.1333, 0.0),
        DhRow::new(FRAC_PI_2, 0.0, 0.0997, 0.0),
        DhRow::new(-FRAC_PI_2, 0.0, 0.0996, 0.0),
    ],
    flange: DhRow::new(0.0, 0.0, 0.0, 0.0),
    limits: [JointLimits::symmetric(2.0 * PI, PI, 10.0); 6],
};

/// The checked iiwa 14 R820 chain.
pub fn iiwa14_r820() -> Result<Chain<7>, ChainError> {
    Chain::new(IIWA14_R820)
}

/// The checked UR5e chain.
pub fn ur5e() -> Result<Chain<6>, ChainError> {
    Chain::new(UR5E)
}

/// Differential-IK settings for the iiwa: damping from w < w₀ = 0.02
/// (its manipulability is about 0.1 in the preferred posture and in most
/// of the workspace), λ_max = 0.05, joint-limit avoidance and the preferred
/// posture (0, 30°, 0, −60°, 0, 90°, 0) in the null space, and below
/// w₁ = 0.04 = 2 w₀ the manipulability gradient with k_w = 10 (the values
/// and the tests that chose them: docs/kinematics.md).
pub const IIWA14_DLS: DlsConfig<7> = DlsConfig {
    manipulability_threshold: 0.02,
    max_damping: 0.05,
    joint_limit_gain: 0.5,
    posture_gain: 0.2,
    preferred_posture: [0.0, deg(30.0), 0.0, deg(-60.0), 0.0, deg(90.0), 0.0],
    manipulability_gain: 10.0,
    manipulability_band: 0.04,
};

/// Differential-IK settings for the UR5e: w₀ = 0.01, λ_max = 0.05; a
/// 6-joint arm has no null space, so the gains are zero and unused (and
/// w₁ = 2 w₀ only satisfies the check).
pub const UR5E_DLS: DlsConfig<6> = DlsConfig {
    manipulability_threshold: 0.01,
    max_damping: 0.05,
    joint_limit_gain: 0.0,
    posture_gain: 0.0,
    preferred_posture: [0.0, deg(-90.0), deg(90.0), deg(-90.0), deg(-90.0), 0.0],
    manipulability_gain: 0.0,
    manipulability_band: 0.02,
};

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn shipped_tables_are_valid() {
        assert!(iiwa14_r820().is_ok());
        assert!(ur5e().is_ok());
    }

    #[test]
    fn iiwa_zero_pose_stands_upright_at_1_26_m() {
        let p = iiwa14_r820().unwrap().forward(&[0.0; 7]).unwrap();
        assert!((p.translation - Vector3::new(0.0, 0.0, 0.36 + 0.42 + 0.4 + 0.126)).norm() < 1e-15);
        assert!((p.rotation - nalgebra::Matrix3::identity()).norm() < 1e-15);
    }

    #[test]
    fn ur5e_zero_pose_is_stretched_along_minus_x() {
        // q = 0: upper arm and forearm along −x of the base, the wrist
        // offsets d4 along −y (after α = π/2) and d5 down, d6 along −y.
        let p = ur5e().unwrap().forward(&[0.0; 6]).unwrap();
        let want = Vector3::new(-0.425 - 0.3922, -0.1333 - 0.0996, 0.1625 - 0.0997);
        assert!((p.translation - want).norm() < 1e-15, "{:?}", p.translation);
    }
}
