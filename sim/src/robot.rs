//! Which robot a scenario drives: the Cartesian gantry or a serial arm
//! (design §13, docs/arm-scenarios.md).
//!
//! A scenario's `[robot]` section names the machine (`kind = "gantry"`,
//! `"iiwa"` for the KUKA LBR iiwa 14 R820, `"ur5e"`) and, for an arm, the
//! seed posture (`posture_deg`, one angle per joint). The arm starts where
//! the scenario's `plant.start = [x, y, z, ψ]` puts the flange: the start
//! joints are the kernel's own position IK ([`Kinematics::inverse`] of
//! [`ArmKinematics`]) from the seed posture, which keeps the seed's tilt of
//! the flange and sets its heading ψ. A start the arm cannot reach from its
//! seed is refused, naming `plant.start`.
//!
//! [`Robot`] is the resolved choice (the chain and the start joints) that
//! the plant ([`crate::plant::Plant`]) and the kernel ([`RobotKernel`])
//! are built from, in process and in the `tandem plant` / `tandem kernel`
//! processes alike.

use crate::plant::drive::DriveParams;
use serde::{Deserialize, Serialize};
use tandem_hal::msg::{KernelState, Telemetry};
use tandem_hal::Hal;
use tandem_kernel::kinematics::{arms, ArmGains, ArmKinematics, Chain, Dls, DlsConfig, Pose};
use tandem_kernel::{Gantry, GantryConfig, Kernel, KernelConfig, Kinematics, TickReport};

/// The machine of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RobotKind {
    /// The Cartesian gantry (x, y, z, yaw; one joint per task axis).
    #[default]
    Gantry,
    /// KUKA LBR iiwa 14 R820, 7 joints.
    Iiwa,
    /// Universal Robots UR5e, 6 joints.
    Ur5e,
}

impl RobotKind {
    /// The name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            RobotKind::Gantry => "gantry",
            RobotKind::Iiwa => "iiwa",
            RobotKind::Ur5e => "ur5e",
        }
    }

    /// The number of joints (drives on the bus).
    pub fn joints(self) -> usize {
        match self {
            RobotKind::Gantry => 4,
            RobotKind::Iiwa => 7,
            RobotKind::Ur5e => 6,
        }
    }
}

/// A scenario's `[robot]` section.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// The machine.
    #[serde(default)]
    pub kind: RobotKind,
    /// An arm's seed posture, degrees, one per joint (default: the arm's
    /// preferred posture of its differential IK, tool pointing down).
    pub posture_deg: Option<Vec<f64>>,
}

/// How far an arm drive's software position limits lie beyond the joint
/// table's, rad (1.7°).
pub const DRIVE_LIMIT_MARGIN: f64 = 0.03;

/// A serial arm's chain, whichever its joint count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArmChain {
    /// The iiwa's 7 joints.
    Iiwa(Chain<7>),
    /// The UR5e's 6 joints.
    Ur5e(Chain<6>),
}

/// Forward kinematics and the Jacobian's columns at `q` (any length; the
/// chain's own count is used, missing entries are NaN and fail).
fn fk_columns<const N: usize>(c: &Chain<N>, q: &[f64]) -> Option<(Pose, Vec<[f64; 6]>)> {
    let qa: [f64; N] = std::array::from_fn(|i| q.get(i).copied().unwrap_or(f64::NAN));
    let (pose, j) = c.forward_jacobian(&qa).ok()?;
    let cols = (0..N).map(|i| std::array::from_fn(|r| j[(r, i)])).collect();
    Some((pose, cols))
}

impl ArmChain {
    /// The chain of an arm kind (`None` for the gantry).
    pub fn of(kind: RobotKind) -> Option<Self> {
        match kind {
            RobotKind::Gantry => None,
            // The shipped tables are checked by the kernel's own tests.
            RobotKind::Iiwa => arms::iiwa14_r820().ok().map(ArmChain::Iiwa),
            RobotKind::Ur5e => arms::ur5e().ok().map(ArmChain::Ur5e),
        }
    }

    /// The joint count.
    pub fn joints(&self) -> usize {
        match self {
            ArmChain::Iiwa(_) => 7,
            ArmChain::Ur5e(_) => 6,
        }
    }

    /// The flange pose and the geometric Jacobian's columns `[v; ω]`
    /// (base frame) at `q`; `None` if `q` is not finite.
    pub fn forward_jacobian(&self, q: &[f64]) -> Option<(Pose, Vec<[f64; 6]>)> {
        match self {
            ArmChain::Iiwa(c) => fk_columns(c, q),
            ArmChain::Ur5e(c) => fk_columns(c, q),
        }
    }

    /// Per joint: position limits (rad), speed and acceleration limits.
    pub fn limits(&self) -> Vec<tandem_kernel::kinematics::JointLimits> {
        match self {
            ArmChain::Iiwa(c) => c.limits().to_vec(),
            ArmChain::Ur5e(c) => c.limits().to_vec(),
        }
    }

    /// w = √det(J Jᵀ) at `q` (0 where it is not finite).
    pub fn manipulability(&self, q: &[f64]) -> f64 {
        let Some((_, cols)) = self.forward_jacobian(q) else {
            return 0.0;
        };
        // J Jᵀ = Σ_j c_j c_jᵀ over the Jacobian's columns.
        let jjt = cols.iter().fold(nalgebra::Matrix6::<f64>::zeros(), |m, c| {
            let v = nalgebra::Vector6::from_column_slice(c);
            m + v * v.transpose()
        });
        let det = jjt.determinant();
        if det.is_finite() && det > 0.0 {
            det.sqrt()
        } else {
            0.0
        }
    }

    /// The damping threshold w₀ of the arm's shipped differential IK.
    pub fn damping_threshold(&self) -> f64 {
        match self {
            ArmChain::Iiwa(_) => arms::IIWA14_DLS.manipulability_threshold,
            ArmChain::Ur5e(_) => arms::UR5E_DLS.manipulability_threshold,
        }
    }

    /// The drives of the arm's joints: the joint table's position limits
    /// widened by [`DRIVE_LIMIT_MARGIN`] (a drive's own software limits lie
    /// beyond the controller's, so its position loop may settle onto a
    /// commanded limit without faulting), its speed limits, an acceleration limit above the kernel's (the drive tracks
    /// what the kernel commands), a quick stop at the kernel's 10 rad/s²,
    /// 0.05 rad following-error limit, and a reflected link inertia and
    /// viscous friction of the order of a collaborative arm's.
    pub fn drive_params(&self) -> Vec<DriveParams> {
        self.limits()
            .iter()
            .map(|l| DriveParams {
                omega: 150.0,
                zeta: 1.0,
                max_velocity: l.velocity_max,
                max_acceleration: 4.0 * l.acceleration_max,
                quick_stop_deceleration: l.acceleration_max,
                following_error_limit: 0.05,
                position_limits: [
                    l.position_min - DRIVE_LIMIT_MARGIN,
                    l.position_max + DRIVE_LIMIT_MARGIN,
                ],
                mass: 0.5,
                friction: 2.0,
                max_effort: 300.0,
            })
            .collect()
    }
}

/// ψ = atan2(R₂₁, R₁₁): the heading of the flange x axis, as the kernel's
/// arm reports it (design §13).
pub fn heading(pose: &Pose) -> f64 {
    pose.rotation[(1, 0)].atan2(pose.rotation[(0, 0)])
}

/// The resolved robot of a scenario: what the plant and the kernel are
/// built from.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// The machine.
    pub kind: RobotKind,
    /// The arm's chain (`None`: the gantry).
    pub chain: Option<ArmChain>,
    /// The joints at the start (the gantry's: the start pose itself).
    pub start_joints: Vec<f64>,
    /// The arm's seed posture (rad; empty for the gantry).
    pub seed: Vec<f64>,
}

fn arm_kinematics<const N: usize>(
    chain: Chain<N>,
    cfg: DlsConfig<N>,
    q0: &[f64],
) -> anyhow::Result<ArmKinematics<N>> {
    let q: [f64; N] = std::array::from_fn(|i| q0.get(i).copied().unwrap_or(f64::NAN));
    let dls = Dls::new(chain, cfg).map_err(|e| anyhow::anyhow!("robot: {e}"))?;
    ArmKinematics::new(dls, ArmGains::default(), q).map_err(|e| anyhow::anyhow!("robot: {e}"))
}

/// The start joints reaching `start` from the seed posture.
fn solve_start<const N: usize>(
    chain: Chain<N>,
    cfg: DlsConfig<N>,
    seed: &[f64],
    start: &[f64; 4],
    kind: RobotKind,
) -> anyhow::Result<Vec<f64>> {
    let arm =
        arm_kinematics(chain, cfg, seed).map_err(|e| anyhow::anyhow!("robot.posture_deg: {e}"))?;
    let q = arm.inverse(start).map_err(|e| {
        anyhow::anyhow!(
            "plant.start: the {} cannot reach [{:.3}, {:.3}, {:.3}, {:.3}] from robot.posture_deg with the seed's tilt ({e})",
            kind.name(),
            start[0],
            start[1],
            start[2],
            start[3]
        )
    })?;
    Ok(q.to_vec())
}

impl Robot {
    /// Resolve a `[robot]` section against the scenario's start pose.
    pub fn resolve(section: &RobotSection, start: &[f64; 4]) -> anyhow::Result<Self> {
        let kind = section.kind;
        let Some(chain) = ArmChain::of(kind) else {
            anyhow::ensure!(
                section.posture_deg.is_none(),
                "robot.posture_deg: the gantry has no posture (its joints are the task axes)"
            );
            return Ok(Robot {
                kind,
                chain: None,
                start_joints: start.to_vec(),
                seed: Vec::new(),
            });
        };
        let n = chain.joints();
        let seed: Vec<f64> = match &section.posture_deg {
            Some(p) => {
                anyhow::ensure!(
                    p.len() == n,
                    "robot.posture_deg: the {} has {n} joints, got {} angles",
                    kind.name(),
                    p.len()
                );
                for (i, (v, l)) in p.iter().zip(chain.limits()).enumerate() {
                    let r = v.to_radians();
                    anyhow::ensure!(
                        v.is_finite() && r >= l.position_min && r <= l.position_max,
                        "robot.posture_deg[{i}]: {v}° is outside joint {}'s limits [{:.1}°, {:.1}°]",
                        i + 1,
                        l.position_min.to_degrees(),
                        l.position_max.to_degrees()
                    );
                }
                p.iter().map(|v| v.to_radians()).collect()
            }
            None => match chain {
                ArmChain::Iiwa(_) => arms::IIWA14_DLS.preferred_posture.to_vec(),
                ArmChain::Ur5e(_) => arms::UR5E_DLS.preferred_posture.to_vec(),
            },
        };
        let start_joints = match chain {
            ArmChain::Iiwa(c) => solve_start(c, arms::IIWA14_DLS, &seed, start, kind)?,
            ArmChain::Ur5e(c) => solve_start(c, arms::UR5E_DLS, &seed, start, kind)?,
        };
        Ok(Robot {
            kind,
            chain: Some(chain),
            start_joints,
            seed,
        })
    }

    /// The gantry at `start`.
    pub fn gantry(start: &[f64; 4]) -> Self {
        Robot {
            kind: RobotKind::Gantry,
            chain: None,
            start_joints: start.to_vec(),
            seed: Vec::new(),
        }
    }

    /// The joint count.
    pub fn joints(&self) -> usize {
        self.kind.joints()
    }

    /// The kernel for this robot with configuration `cfg`: the gantry with
    /// its default parameters, or the arm's [`ArmKinematics`] with its
    /// shipped differential IK, seeded at the start joints.
    pub fn kernel(&self, cfg: KernelConfig) -> anyhow::Result<RobotKernel> {
        let err = |e: tandem_kernel::ConfigError| anyhow::anyhow!("{e}");
        Ok(match self.chain {
            None => {
                let g = Gantry::new(GantryConfig::default()).map_err(err)?;
                RobotKernel::Gantry(Box::new(Kernel::new(cfg, g).map_err(err)?))
            }
            Some(ArmChain::Iiwa(c)) => {
                let arm = arm_kinematics(c, arms::IIWA14_DLS, &self.start_joints)?;
                RobotKernel::Iiwa(Box::new(Kernel::new(cfg, arm).map_err(err)?))
            }
            Some(ArmChain::Ur5e(c)) => {
                let arm = arm_kinematics(c, arms::UR5E_DLS, &self.start_joints)?;
                RobotKernel::Ur5e(Box::new(Kernel::new(cfg, arm).map_err(err)?))
            }
        })
    }
}

/// The kernel of whichever robot: one type for the runners, whose kernel
/// is `Kernel<K, J>` with the robot's kinematics `K` and joint count `J`.
pub enum RobotKernel {
    /// The gantry's kernel.
    Gantry(Box<Kernel<Gantry, 4>>),
    /// The iiwa's kernel.
    Iiwa(Box<Kernel<ArmKinematics<7>, 7>>),
    /// The UR5e's kernel.
    Ur5e(Box<Kernel<ArmKinematics<6>, 6>>),
}

/// `$body` with `$k` bound to the kernel inside `$self`, whichever it is.
#[macro_export]
macro_rules! with_kernel {
    ($self:expr, $k:ident => $body:expr) => {
        match $self {
            $crate::robot::RobotKernel::Gantry($k) => $body,
            $crate::robot::RobotKernel::Iiwa($k) => $body,
            $crate::robot::RobotKernel::Ur5e($k) => $body,
        }
    };
}

impl RobotKernel {
    /// One tick ([`Kernel::tick`]).
    pub fn tick<H: Hal>(&mut self, hal: &mut H) -> TickReport {
        with_kernel!(self, k => k.tick(hal))
    }

    /// The latest telemetry.
    pub fn telemetry(&self) -> &Telemetry {
        with_kernel!(self, k => k.telemetry())
    }

    /// The state.
    pub fn state(&self) -> KernelState {
        with_kernel!(self, k => k.state())
    }

    /// The last transition.
    pub fn last_transition(&self) -> tandem_kernel::executive::Transition {
        with_kernel!(self, k => k.last_transition())
    }

    /// The counters.
    pub fn counters(&self) -> &tandem_kernel::Counters {
        with_kernel!(self, k => k.counters())
    }

    /// Install the intention network.
    pub fn set_intention_network(&mut self, n: tandem_kernel::intention::Network<'static>) {
        with_kernel!(self, k => k.set_intention_network(n))
    }

    /// Install (or remove) the learned follower.
    pub fn set_forest_follower(
        &mut self,
        f: Option<(
            tandem_kernel::forest::Model<'static, tandem_kernel::forest::LittleEndian>,
            tandem_kernel::regulator::RegulatorConfig,
        )>,
    ) {
        with_kernel!(self, k => k.set_forest_follower(f))
    }

    /// The follower law the configuration names.
    pub fn follower_config(&self) -> tandem_kernel::FollowerKind {
        with_kernel!(self, k => k.config().follower)
    }

    /// The kernel's configuration.
    pub fn config(&self) -> &KernelConfig {
        with_kernel!(self, k => k.config())
    }

    /// The follower law in use.
    pub fn follower(&self) -> tandem_kernel::FollowerKind {
        with_kernel!(self, k => k.follower())
    }

    /// The latest valid vision summary.
    pub fn last_vision(&self) -> Option<&tandem_hal::msg::VisionSummary> {
        with_kernel!(self, k => k.last_vision())
    }

    /// An operator command.
    pub fn operator(
        &mut self,
        code: tandem_hal::msg::OperatorCode,
        mode: Option<tandem_hal::msg::Mode>,
    ) -> bool {
        with_kernel!(self, k => k.operator(code, mode))
    }

    /// A protective stop.
    pub fn protective_stop(&mut self) {
        with_kernel!(self, k => k.protective_stop())
    }

    /// Why the last fault happened.
    pub fn fault_reason(&self) -> tandem_kernel::Reason {
        with_kernel!(self, k => k.fault_reason())
    }

    /// The commanded task state `(x, ẋ, ẍ)`.
    pub fn command(
        &self,
    ) -> (
        tandem_kernel::TaskVector,
        tandem_kernel::TaskVector,
        tandem_kernel::TaskVector,
    ) {
        with_kernel!(self, k => k.command())
    }

    /// The trust stage.
    pub fn trust(&self) -> &tandem_kernel::trust::TrustStage {
        with_kernel!(self, k => k.trust())
    }

    /// True when the forest is the follower law.
    pub fn forest_follower(&self) -> bool {
        with_kernel!(self, k => k.forest_follower())
    }

    /// Wrench samples the forest follower refused.
    pub fn forest_rejects(&self) -> u32 {
        with_kernel!(self, k => k.forest_rejects())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arm_start_reaches_the_start_pose_with_the_seed_tilt() {
        // iiwa: preferred posture's flange at (0.61, 0, 0.598), tool down.
        let start = [0.55, -0.2, 0.45, 3.0];
        let r = Robot::resolve(
            &RobotSection {
                kind: RobotKind::Iiwa,
                posture_deg: None,
            },
            &start,
        )
        .unwrap();
        let chain = r.chain.unwrap();
        let (pose, _) = chain.forward_jacobian(&r.start_joints).unwrap();
        for (p, s) in pose.translation.iter().zip(start.iter()) {
            assert!((p - s).abs() < 1e-8);
        }
        assert!((heading(&pose) - 3.0).abs() < 1e-8);
        // Tool still pointing down (the seed's tilt).
        assert!((pose.rotation[(2, 2)] + 1.0).abs() < 1e-8);
        let far = Robot::resolve(
            &RobotSection {
                kind: RobotKind::Ur5e,
                posture_deg: None,
            },
            &[3.0, 0.0, 0.4, 1.5],
        )
        .unwrap_err();
        assert!(format!("{far}").starts_with("plant.start: the ur5e cannot reach"));
        let bad = Robot::resolve(
            &RobotSection {
                kind: RobotKind::Ur5e,
                posture_deg: Some(vec![0.0; 7]),
            },
            &start,
        )
        .unwrap_err();
        assert_eq!(
            format!("{bad}"),
            "robot.posture_deg: the ur5e has 6 joints, got 7 angles"
        );
    }

    #[test]
    fn manipulability_vanishes_at_the_ur5e_wrist_alignment() {
        let c = ArmChain::of(RobotKind::Ur5e).unwrap();
        let d = |v: f64| v.to_radians();
        let regular = [d(-19.4), d(-76.6), d(121.2), d(-224.6), d(-70.6), d(-90.0)];
        let aligned = [d(-90.0), d(-76.6), d(121.2), d(-224.6), 0.0, d(-90.0)];
        assert!(c.manipulability(&regular) > 0.04);
        assert!(c.manipulability(&aligned) < 1e-9);
    }

    #[test]
    fn manipulability_is_the_kernels_through_another_factorisation() {
        // nalgebra's LU determinant of J Jᵀ here, the kernel's Cholesky
        // factor (checked against Pinocchio) there.
        let ArmChain::Iiwa(k) = ArmChain::of(RobotKind::Iiwa).unwrap() else {
            unreachable!()
        };
        let c = ArmChain::Iiwa(k);
        for i in 0..200 {
            let q: [f64; 7] =
                std::array::from_fn(|j| ((i * 7 + j) as f64 * 0.618_034).fract() * 3.0 - 1.5);
            let ours = c.manipulability(&q);
            let theirs = k.manipulability(&q).unwrap().map_or(0.0, |m| m.value);
            assert!(
                (ours - theirs).abs() <= 1e-9 * (1.0 + theirs),
                "{q:?}: {ours} vs {theirs}"
            );
        }
    }
}
