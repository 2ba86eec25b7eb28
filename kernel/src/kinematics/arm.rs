//! A serial arm behind the kernel's [`Kinematics`] trait (design §13).
//!
//! The kernel's task space stays `x = [x, y, z, ψ]`. For an arm:
//!
//! - **Task pose of the flange** ([`Kinematics::forward`]): `[x, y, z]` is
//!   the flange origin ⁰p_F (forward kinematics of [`super::forward`]); the
//!   yaw is the **heading of the flange x axis**, ψ = atan2(R₂₁, R₁₁) (R =
//!   ⁰R_F, its first column projected on the world x–y plane), in [−π, π].
//!   It turns with a rotation about world z: heading(Rz(a) R) =
//!   heading(R) + a. With the tool axis (flange z) vertical — pointing down
//!   or up — the flange x axis is horizontal, and ψ is the turn about the
//!   tool axis (its sign flips between pointing down and up). With the
//!   tool axis horizontal the flange x axis may tilt out of the plane; ψ is
//!   ill-conditioned as it nears vertical and, exactly vertical, is
//!   atan2(±0, ±0) (0 or ±π): deterministic, finite, meaningless. No roll
//!   or pitch is extracted anywhere.
//! - **Joint command** ([`Kinematics::command`], once per tick of Δt): one
//!   [`Dls::step`] from the arm's own last commanded joints q_c (and q̇_c)
//!   towards the flange twist
//!
//!   ```text
//!   v = ẋ_{1..3} + k_x (x⁻_{1..3} − p(q_c))
//!   ω = ψ̇ ẑ − k_R R(q_c) e_R,   e_R = error(R_d, R(q_c)),   R_d = Rz(ψ⁻ − ψ_ref) R_ref
//!   ```
//!
//!   with the commanded task state x, ẋ and x⁻ = x − ẋ Δt (ψ⁻ its yaw):
//!   q_c was commanded for the previous tick, and the step moves the flange
//!   from there over Δt, so its error is taken against where the commanded
//!   motion was a tick ago (against x itself, a constant velocity would be
//!   followed one tick ahead, by ẋ Δt). R_ref is the reference
//!   orientation (the flange's at construction, or at the last
//!   [`Kinematics::sync`]), ψ_ref its heading: R_d keeps R_ref's tilt (its
//!   roll and pitch, so to speak) and has the commanded heading ψ, which
//!   may run past ±π (R_d is the same either way).
//!   `e_R` is [`crate::orientation::error`] (body frame; R e_R is the same
//!   vector in base coordinates). The position feedback k_x and the
//!   orientation regulation k_R ([`ArmGains`], 1/s) correct what the
//!   linearisation and the limits leave; each is used as min(k, 1/Δt) (at
//!   most a dead-beat correction). q_c, q̇_c become the step's command,
//!   which is always within the joint limits and finite
//!   ([`Dls::step`]). How the step was conditioned (regular, near-singular,
//!   singular; held joints, scales, residuals) is [`ArmKinematics::last_step`].
//! - **Measurement** ([`Kinematics::measure`]): the task pose and ⁰R_F of
//!   the measured joints from one forward kinematics. The F/T sensor sits
//!   at the flange, its frame the flange frame, so the force pipeline gets
//!   ⁰R_F, not the yaw-only default; the orientation stage gets it too.
//! - **6-D mode** (the kernel's orientation stage, design §14;
//!   [`Kinematics::ORIENTATION`] is true): after [`Kinematics::set_orientation_command`] with
//!   `(q_c, ω)` — ω in the **world frame** — the orientation half of the
//!   twist becomes
//!
//!   ```text
//!   ω_twist = ω − k_R R(q_c) e_R,   e_R = error(R_d, R(q_c)),   R_d = exp(−ω Δt) q_c
//!   ```
//!
//!   (R_d is where the commanded orientation was a tick ago, as x⁻ is for
//!   the position), and the commanded yaw ψ and ψ̇ are not used. `inverse`
//!   and `inverse_velocity` use the same R_d (Δt = 0) and ω.
//! - **Seeding** ([`Kinematics::sync`]): q_c = the measured joints (clamped
//!   into the limits: meant for a reading at most a rounding outside),
//!   q̇_c = 0, R_ref = the flange orientation there. The first `command`
//!   after a sync (or after construction) holds: it returns (q_c, 0)
//!   without a step. The executive syncs in every tick before Active, so
//!   an arm does not move before the enable — not even the redundant arm's
//!   self-motion, which would turn the iiwa's elbow at a standing flange —
//!   and the enable's tick holds too; the steps begin with the first tick
//!   after it.
//! - **Position IK** ([`Kinematics::inverse`], not used by the kernel,
//!   whose write phase calls `command`): a bounded iterative solve from
//!   q_c: at most [`INVERSE_ITERATIONS`] damped-least-squares steps of
//!   Δt = 1 s towards the whole pose error (the same R_d), with the same
//!   chain, damping and limits and no self-motion; `Ok` when the error is
//!   below [`INVERSE_TOLERANCE`] (m and rad), else
//!   [`KinematicsError::NotConverged`]. It does not change q_c.
//!   [`Kinematics::inverse_velocity`] is the damped least-squares joint
//!   velocity of the twist [ẋ_{1..3}; ψ̇ ẑ] at q_c (no feedback; Δt = 1 s,
//!   so only the speed limits and the position limits one second ahead
//!   bind).

use super::chain::{ArmError, ChainError};
use super::dls::{Dls, DlsConfig, DlsStep};
use super::forward::Pose;
use super::{Kinematics, KinematicsError};
use crate::num::clamp;
use crate::orientation::{error, exp, Orientation, OrientationCommand, Vec3};
use crate::TaskVector;
use nalgebra::{Rotation3, UnitQuaternion};

/// The most steps of [`Kinematics::inverse`] for an arm.
pub const INVERSE_ITERATIONS: usize = 64;

/// The position (m) and orientation (rad) error at which
/// [`Kinematics::inverse`] for an arm has converged.
pub const INVERSE_TOLERANCE: f64 = 1e-9;

/// Feedback gains of [`ArmKinematics`] (1/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmGains {
    /// k_x ≥ 0: position error → flange linear velocity.
    pub position: f64,
    /// k_R ≥ 0: orientation error → flange angular velocity.
    pub orientation: f64,
}

impl Default for ArmGains {
    /// k_x = k_R = 20/s: an error decays by 2 % per 1 kHz tick (time
    /// constant 50 ms), well inside the dead-beat bound 1/Δt.
    fn default() -> Self {
        ArmGains {
            position: 20.0,
            orientation: 20.0,
        }
    }
}

/// A serial arm as [`Kinematics`]: differential IK with state (see the
/// module doc). Construct with [`ArmKinematics::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmKinematics<const N: usize> {
    dls: Dls<N>,
    /// The same chain and damping without self-motion (for `inverse`).
    solver: Dls<N>,
    gains: ArmGains,
    q: [f64; N],
    qd: [f64; N],
    reference: Orientation,
    reference_yaw: f64,
    last: Option<DlsStep<N>>,
    /// The next command holds q_c (set by construction and `sync`).
    hold: bool,
    /// The orientation stage's command (6-D mode); None: R_d from the
    /// commanded yaw.
    orientation_command: Option<OrientationCommand>,
}

/// ψ = atan2(R₂₁, R₁₁): the heading of the flange x axis.
fn heading(pose: &Pose) -> f64 {
    libm::atan2(pose.rotation.m21, pose.rotation.m11)
}

/// `[x, y, z, ψ]` of a flange pose; non-finite is an error.
fn task_pose(pose: &Pose) -> Result<TaskVector, KinematicsError> {
    let p = pose.translation;
    let x = [p.x, p.y, p.z, heading(pose)];
    if x.iter().all(|v| v.is_finite()) {
        Ok(x)
    } else {
        Err(KinematicsError::NonFinite)
    }
}

fn orientation_of(pose: &Pose) -> Orientation {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(pose.rotation))
}

fn arm_error(e: ArmError) -> KinematicsError {
    match e {
        ArmError::NonFinite { .. } | ArmError::NonFiniteResult => KinematicsError::NonFinite,
        ArmError::OutsideLimits { joint } => KinematicsError::JointLimit(joint),
        ArmError::InvalidPeriod => KinematicsError::InvalidPeriod,
        ArmError::Unsolvable => KinematicsError::Singular,
    }
}

fn gain_error(field: &'static str) -> ChainError {
    ChainError {
        joint: None,
        field,
        problem: "must be finite and >= 0",
    }
}

impl<const N: usize> ArmKinematics<N> {
    /// An arm from its differential IK, the gains (finite, ≥ 0) and the
    /// initial commanded joints `q0` (finite, within the limits; the
    /// reference orientation is the flange's there).
    pub fn new(dls: Dls<N>, gains: ArmGains, q0: [f64; N]) -> Result<Self, ChainError> {
        for (field, v) in [
            ("arm.gains.position", gains.position),
            ("arm.gains.orientation", gains.orientation),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(gain_error(field));
            }
        }
        let chain = *dls.chain();
        if let Some(j) = chain.outside_limits(&q0) {
            return Err(ChainError {
                joint: Some(j),
                field: "arm.q0",
                problem: "must be finite and within the joint's position limits",
            });
        }
        let solver = Dls::new(
            chain,
            DlsConfig {
                joint_limit_gain: 0.0,
                posture_gain: 0.0,
                manipulability_gain: 0.0,
                ..*dls.config()
            },
        )?;
        let pose = chain.forward(&q0).map_err(|_| ChainError {
            joint: None,
            field: "arm.q0",
            problem: "forward kinematics failed",
        })?;
        Ok(ArmKinematics {
            dls,
            solver,
            gains,
            q: q0,
            qd: [0.0; N],
            reference: orientation_of(&pose),
            reference_yaw: heading(&pose),
            last: None,
            hold: true,
            orientation_command: None,
        })
    }

    /// The differential IK.
    pub fn dls(&self) -> &Dls<N> {
        &self.dls
    }

    /// The gains.
    pub fn gains(&self) -> &ArmGains {
        &self.gains
    }

    /// The last commanded joint positions and velocities (q_c, q̇_c).
    pub fn joints(&self) -> (&[f64; N], &[f64; N]) {
        (&self.q, &self.qd)
    }

    /// The reference orientation R_ref and its heading ψ_ref.
    pub fn reference(&self) -> (Orientation, f64) {
        (self.reference, self.reference_yaw)
    }

    /// The desired flange orientation R_d = Rz(ψ − ψ_ref) R_ref for the
    /// commanded heading ψ.
    pub fn desired_orientation(&self, yaw: f64) -> Orientation {
        UnitQuaternion::from_axis_angle(&Vec3::z_axis(), yaw - self.reference_yaw) * self.reference
    }

    /// The orientation stage's command in use (6-D mode), None before
    /// the first [`Kinematics::set_orientation_command`].
    pub fn orientation_command(&self) -> Option<&OrientationCommand> {
        self.orientation_command.as_ref()
    }

    /// The desired orientation a time `lead` before the command and the
    /// angular velocity feed-forward (world frame): with an orientation
    /// command, exp(−ω lead) q_c and ω (the commanded yaw ψ and ψ̇ are not
    /// used); else Rz(ψ − ψ_ref) R_ref and ψ̇ ẑ.
    fn desired(
        &self,
        yaw: f64,
        yaw_rate: f64,
        lead: f64,
    ) -> Result<(Orientation, Vec3), KinematicsError> {
        match &self.orientation_command {
            Some(c) => {
                let back =
                    exp(&(c.angular_velocity * (-lead))).map_err(|_| KinematicsError::NonFinite)?;
                Ok((back * c.orientation, c.angular_velocity))
            }
            None => Ok((self.desired_orientation(yaw), Vec3::new(0.0, 0.0, yaw_rate))),
        }
    }

    /// The last [`Dls::step`] of [`Kinematics::command`] (its conditioning,
    /// held joints, scales, residuals); None before the first step (a
    /// holding command is not a step).
    pub fn last_step(&self) -> Option<&DlsStep<N>> {
        self.last.as_ref()
    }

    /// The flange twist of the module doc at `q` for the commanded `x`,
    /// `xdot` with the gains `kx`, `kr` (already bounded), the error taken
    /// against `x − xdot·lead`.
    fn twist(
        &self,
        q: &[f64; N],
        x: &TaskVector,
        xdot: &TaskVector,
        (kx, kr): (f64, f64),
        lead: f64,
    ) -> Result<[f64; 6], KinematicsError> {
        if !(x.iter().chain(xdot.iter()).all(|v| v.is_finite())) {
            return Err(KinematicsError::NonFinite);
        }
        let pose = self.dls.chain().forward(q).map_err(arm_error)?;
        let [vx, vy, vz, yaw_rate] = *xdot;
        // Where the commanded motion was a tick ago (see the module doc).
        let [px, py, pz, yaw] = [
            x[0] - vx * lead,
            x[1] - vy * lead,
            x[2] - vz * lead,
            x[3] - yaw_rate * lead,
        ];
        let p = pose.translation;
        let (desired, feed_forward) = self.desired(yaw, yaw_rate, lead)?;
        let e = error(&desired, &orientation_of(&pose)).map_err(|_| KinematicsError::NonFinite)?;
        let mut w = pose.rotation * e * (-kr);
        if self.orientation_command.is_some() {
            w += feed_forward;
        } else {
            // (as before the orientation stage, to the bit)
            w.z += yaw_rate;
        }
        let twist = [
            vx + kx * (px - p.x),
            vy + kx * (py - p.y),
            vz + kx * (pz - p.z),
            w.x,
            w.y,
            w.z,
        ];
        if twist.iter().all(|v| v.is_finite()) {
            Ok(twist)
        } else {
            Err(KinematicsError::NonFinite)
        }
    }
}

impl<const N: usize> Kinematics<N> for ArmKinematics<N> {
    fn forward(&self, q: &[f64; N]) -> Result<TaskVector, KinematicsError> {
        task_pose(&self.dls.chain().forward(q).map_err(arm_error)?)
    }

    fn inverse(&self, x: &TaskVector) -> Result<[f64; N], KinematicsError> {
        let mut q = self.q;
        for _ in 0..INVERSE_ITERATIONS {
            let twist = self.twist(&q, x, &[0.0; 4], (1.0, 1.0), 0.0)?;
            let (lin, ang) = twist.split_at(3);
            let norm = |v: &[f64]| libm::sqrt(v.iter().map(|c| c * c).sum::<f64>());
            if norm(lin) <= INVERSE_TOLERANCE && norm(ang) <= INVERSE_TOLERANCE {
                return Ok(q);
            }
            q = self
                .solver
                .step(&q, &[0.0; N], &twist, 1.0)
                .map_err(arm_error)?
                .q;
        }
        Err(KinematicsError::NotConverged)
    }

    fn inverse_velocity(
        &self,
        x: &TaskVector,
        xdot: &TaskVector,
    ) -> Result<[f64; N], KinematicsError> {
        if !(x.iter().chain(xdot.iter()).all(|v| v.is_finite())) {
            return Err(KinematicsError::NonFinite);
        }
        let [vx, vy, vz, yaw_rate] = *xdot;
        let (_, w) = self.desired(x[3], yaw_rate, 0.0)?;
        let twist = [vx, vy, vz, w.x, w.y, w.z];
        let step = self
            .solver
            .step(&self.q, &self.qd, &twist, 1.0)
            .map_err(arm_error)?;
        Ok(step.qd)
    }

    fn command(
        &mut self,
        x: &TaskVector,
        xdot: &TaskVector,
        dt: f64,
    ) -> Result<([f64; N], [f64; N]), KinematicsError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(KinematicsError::InvalidPeriod);
        }
        if self.hold {
            if !(x.iter().chain(xdot.iter()).all(|v| v.is_finite())) {
                return Err(KinematicsError::NonFinite);
            }
            self.hold = false;
            return Ok((self.q, [0.0; N]));
        }
        let kx = self.gains.position.min(1.0 / dt);
        let kr = self.gains.orientation.min(1.0 / dt);
        let twist = self.twist(&self.q, x, xdot, (kx, kr), dt)?;
        let step = self
            .dls
            .step(&self.q, &self.qd, &twist, dt)
            .map_err(arm_error)?;
        self.q = step.q;
        self.qd = step.qd;
        self.last = Some(step);
        Ok((step.q, step.qd))
    }

    /// The arm commands its flange orientation (design §14).
    const ORIENTATION: bool = true;

    /// The flange's task pose (as [`forward`](Kinematics::forward)) and
    /// its orientation ⁰R_F, from one forward kinematics of the chain (the
    /// F/T sensor sits at the flange, its frame the flange frame); the
    /// orientation is `None` where it is not finite.
    fn measure(&self, q: &[f64; N]) -> Result<(TaskVector, Option<Orientation>), KinematicsError> {
        let pose = self.dls.chain().forward(q).map_err(arm_error)?;
        let x = task_pose(&pose)?;
        let r = orientation_of(&pose);
        Ok((x, r.coords.iter().all(|v| v.is_finite()).then_some(r)))
    }

    /// From now on `command` regulates the flange to `command` (R_d = q_c,
    /// the feed-forward its world-frame ω), not to the commanded yaw. A
    /// non-finite command is ignored (the previous one is kept).
    fn set_orientation_command(&mut self, command: &OrientationCommand) {
        if command
            .orientation
            .coords
            .iter()
            .chain(command.angular_velocity.iter())
            .all(|v| v.is_finite())
        {
            self.orientation_command = Some(*command);
        }
    }

    fn sync(&mut self, q: &[f64; N]) {
        if !q.iter().all(|v| v.is_finite()) {
            return;
        }
        let mut qc = *q;
        for (qi, l) in qc.iter_mut().zip(self.dls.chain().limits().iter()) {
            *qi = clamp(*qi, l.position_min, l.position_max);
        }
        if let Ok(pose) = self.dls.chain().forward(&qc) {
            self.q = qc;
            self.qd = [0.0; N];
            self.reference = orientation_of(&pose);
            self.reference_yaw = heading(&pose);
            self.hold = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::arms;
    use super::super::dls::Conditioning;
    use super::*;
    use crate::orientation::exp;

    fn iiwa() -> ArmKinematics<7> {
        let dls = Dls::new(arms::iiwa14_r820().unwrap(), arms::IIWA14_DLS).unwrap();
        ArmKinematics::new(dls, ArmGains::default(), arms::IIWA14_DLS.preferred_posture).unwrap()
    }

    const Q: [f64; 7] = [0.1, 0.7, 0.0, -1.4, 0.0, 1.0, 0.2];

    #[test]
    fn constructor_checks_gains_and_q0() {
        let dls = *iiwa().dls();
        let q0 = arms::IIWA14_DLS.preferred_posture;
        for (gains, field) in [
            (
                ArmGains {
                    position: -1.0,
                    orientation: 1.0,
                },
                "arm.gains.position",
            ),
            (
                ArmGains {
                    position: 1.0,
                    orientation: f64::NAN,
                },
                "arm.gains.orientation",
            ),
        ] {
            assert_eq!(ArmKinematics::new(dls, gains, q0).unwrap_err().field, field);
        }
        let mut bad = q0;
        bad[3] = 3.0;
        let e = ArmKinematics::new(dls, ArmGains::default(), bad).unwrap_err();
        assert_eq!((e.joint, e.field), (Some(3), "arm.q0"));
    }

    #[test]
    fn heading_turns_with_world_z_and_is_the_tool_turn_when_vertical() {
        let arm = iiwa();
        let pose = arm.dls().chain().forward(&Q).unwrap();
        let psi = heading(&pose);
        for a in [0.3, -1.2, 2.5] {
            let rz = exp(&(Vec3::z() * a))
                .unwrap()
                .to_rotation_matrix()
                .into_inner();
            let turned = Pose {
                rotation: rz * pose.rotation,
                translation: pose.translation,
            };
            let d = heading(&turned) - psi - a;
            let d = libm::remainder(d, 2.0 * core::f64::consts::PI);
            assert!(d.abs() < 1e-12, "{a}: {d}");
        }
        // Tool axis pointing down, R = Rx(π) Rz(θ): the flange x axis is
        // (cos θ, −sin θ, 0), so ψ = −θ (the turn about the tool axis,
        // sign flipped).
        let theta = 0.4;
        let r =
            exp(&(Vec3::x() * core::f64::consts::PI)).unwrap() * exp(&(Vec3::z() * theta)).unwrap();
        let down = Pose {
            rotation: r.to_rotation_matrix().into_inner(),
            translation: Vec3::zeros(),
        };
        assert!((heading(&down) + theta).abs() < 1e-12);
        // Tool axis horizontal with the flange x axis vertical: finite.
        let r = exp(&(Vec3::y() * -core::f64::consts::FRAC_PI_2)).unwrap();
        let side = Pose {
            rotation: r.to_rotation_matrix().into_inner(),
            translation: Vec3::zeros(),
        };
        assert!(heading(&side).is_finite());
    }

    #[test]
    fn sync_seeds_joints_and_reference() {
        let mut arm = iiwa();
        arm.sync(&Q);
        assert_eq!(arm.joints(), (&Q, &[0.0; 7]));
        let pose = arm.dls().chain().forward(&Q).unwrap();
        let (r, psi) = arm.reference();
        assert!((r.to_rotation_matrix().into_inner() - pose.rotation).norm() < 1e-12);
        assert_eq!(psi, heading(&pose));
        // At the reference yaw the desired orientation is the reference.
        assert!(arm.desired_orientation(psi).angle_to(&r) < 1e-12);
        // Outside the limits: clamped; non-finite: ignored.
        let mut out = Q;
        out[1] = 5.0;
        arm.sync(&out);
        assert_eq!(
            arm.joints().0[1],
            arm.dls().chain().limits()[1].position_max
        );
        let before = arm;
        let mut nan = Q;
        nan[0] = f64::NAN;
        arm.sync(&nan);
        assert_eq!(arm, before);
    }

    #[test]
    fn command_holds_a_pose_and_rejects_bad_input() {
        let mut arm = iiwa();
        arm.sync(&Q);
        assert!(arm.last_step().is_none());
        let x = arm.forward(&Q).unwrap();
        // The first command after the sync holds, whatever it is asked.
        let held = arm.command(&x, &[0.3, 0.0, 0.0, 0.0], 1e-3).unwrap();
        assert_eq!(held, (Q, [0.0; 7]));
        assert!(arm.last_step().is_none());
        let (q, qd) = arm.command(&x, &[0.0; 4], 1e-3).unwrap();
        assert_ne!(q, Q, "the second steps (the iiwa's self-motion)");
        // The only motion is the null-space self-motion: the flange stays.
        let x1 = arm.forward(&q).unwrap();
        for i in 0..4 {
            assert!((x1[i] - x[i]).abs() < 1e-8, "{x1:?} vs {x:?}");
        }
        assert_eq!(arm.joints(), (&q, &qd));
        let st = arm.last_step().unwrap();
        assert_eq!(st.q, q);
        assert_eq!(
            arm.command(&x, &[0.0; 4], 0.0),
            Err(KinematicsError::InvalidPeriod)
        );
        let mut bad = x;
        bad[2] = f64::INFINITY;
        assert_eq!(
            arm.command(&bad, &[0.0; 4], 1e-3),
            Err(KinematicsError::NonFinite)
        );
        // A failed command leaves the state as it was.
        assert_eq!(arm.joints(), (&q, &qd));
    }

    /// With an orientation command the flange goes to q_c with the
    /// commanded world ω; the commanded yaw and its rate are not used.
    #[test]
    fn orientation_command_replaces_the_yaw() {
        let mut arm = iiwa();
        arm.sync(&Q);
        assert!(arm.orientation_command().is_none());
        let x = arm.forward(&Q).unwrap();
        let r0 = arm.measure(&Q).unwrap().1.unwrap();
        let pose = arm.dls().chain().forward(&Q).unwrap();
        assert!((r0.to_rotation_matrix().into_inner() - pose.rotation).norm() < 1e-12);
        let w = Vec3::new(0.2, -0.1, 0.15);
        let dt = 1e-3;
        arm.command(&x, &[0.0; 4], dt).unwrap(); // the hold after the sync
        let mut q_c = r0;
        let mut q = Q;
        // 0.5 s: the step from rest to ω lags (the joints' acceleration
        // limits) and the regulation (k_R = 20/s) takes that up.
        for _ in 0..500 {
            q_c = exp(&(w * dt)).unwrap() * q_c;
            arm.set_orientation_command(&OrientationCommand {
                orientation: q_c,
                angular_velocity: w,
            });
            // a yaw far off and turning: ignored
            let mut xy = x;
            xy[3] += 1.0;
            q = arm.command(&xy, &[0.0, 0.0, 0.0, 0.5], dt).unwrap().0;
        }
        let r = arm.measure(&q).unwrap().1.unwrap();
        // (what the damped step leaves: 2e-6 rad measured)
        assert!(r.angle_to(&q_c) < 1e-5, "{}", r.angle_to(&q_c));
        assert!(r.angle_to(&r0) > 0.1, "it turned");
        let p = arm.dls().chain().forward(&q).unwrap().translation;
        assert!((p - pose.translation).norm() < 1e-5);
        // A non-finite command is ignored.
        let before = *arm.orientation_command().unwrap();
        arm.set_orientation_command(&OrientationCommand {
            orientation: q_c,
            angular_velocity: Vec3::new(f64::NAN, 0.0, 0.0),
        });
        assert_eq!(arm.orientation_command(), Some(&before));
    }

    #[test]
    fn singular_pose_is_reported_and_the_command_stays_in_limits() {
        // Upright and stretched (q = 0): the iiwa's elbow singularity.
        let mut arm = iiwa();
        arm.sync(&[0.0; 7]);
        let x = arm.forward(&[0.0; 7]).unwrap();
        arm.command(&x, &[0.0; 4], 1e-3).unwrap();
        let (q, qd) = arm.command(&x, &[0.0, 0.0, -0.2, 0.0], 1e-3).unwrap();
        let st = arm.last_step().unwrap();
        assert_ne!(st.conditioning, Conditioning::Regular);
        for ((qi, vi), l) in q.iter().zip(qd.iter()).zip(arm.dls().chain().limits()) {
            assert!(qi.is_finite() && vi.is_finite());
            assert!(*qi >= l.position_min && *qi <= l.position_max);
            assert!(vi.abs() <= l.velocity_max);
        }
    }

    #[test]
    fn inverse_solves_from_the_stored_joints() {
        let mut arm = iiwa();
        arm.sync(&Q);
        let target = [0.15, 0.75, 0.1, -1.3, 0.05, 0.9, 0.3];
        // inverse solves for the position and R_d (the reference tilt with
        // the commanded heading): make the target's orientation the
        // reference, so that the pose is reachable exactly.
        arm.reference = orientation_of(&arm.dls().chain().forward(&target).unwrap());
        arm.reference_yaw = heading(&arm.dls().chain().forward(&target).unwrap());
        let x = arm.forward(&target).unwrap();
        let q = arm.inverse(&x).unwrap();
        let pose = arm.dls().chain().forward(&q).unwrap();
        let want = arm.dls().chain().forward(&target).unwrap();
        assert!((pose.translation - want.translation).norm() < 1e-9);
        assert!((pose.rotation - want.rotation).norm() < 1e-8);
        assert_eq!(arm.joints().0, &Q, "inverse does not move the state");
        // Out of reach: no convergence within the bound.
        assert_eq!(
            arm.inverse(&[3.0, 0.0, 0.5, 0.0]),
            Err(KinematicsError::NotConverged)
        );
    }

    #[test]
    fn inverse_velocity_realises_the_twist() {
        let mut arm = iiwa();
        arm.sync(&Q);
        let x = arm.forward(&Q).unwrap();
        let xdot = [0.05, -0.02, 0.03, 0.1];
        let qd = arm.inverse_velocity(&x, &xdot).unwrap();
        // J q̇ by central differences of the kinematics' own FK.
        let h = 1e-6;
        let (mut qp, mut qm) = (Q, Q);
        for i in 0..7 {
            qp[i] += h * qd[i];
            qm[i] -= h * qd[i];
        }
        let c = arm.dls().chain();
        let (pp, pm) = (c.forward(&qp).unwrap(), c.forward(&qm).unwrap());
        let v = (pp.translation - pm.translation) / (2.0 * h);
        for (a, b) in v.iter().zip(xdot.iter()) {
            assert!((a - b).abs() < 1e-7, "{v:?}");
        }
        // ω = ψ̇ ẑ: R_m⁻¹ R_p ≈ exp(ω 2h) in the world frame.
        let rp =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(pp.rotation));
        let rm =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(pm.rotation));
        let w = (rp * rm.inverse()).scaled_axis() / (2.0 * h);
        assert!((w - Vec3::new(0.0, 0.0, 0.1)).norm() < 1e-7, "{w:?}");
    }
}
