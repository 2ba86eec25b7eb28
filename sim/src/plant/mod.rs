//! The simulated plant: what a real robot cell would be. This is the one
//! plant model of tandem: the in-process runner ([`crate::inproc`]) steps it
//! directly, and `tandem plant` (`tandem_hostio::node`) steps the same
//! model behind the joint bus, one SYNC at a time.
//!
//! - [`human`]: the human partner — an intended path, the arm's own
//!   compliance, its reaction to the robot, optional tremor and shaking;
//! - [`drive`]: CiA 402 joint drives in cyclic synchronous position mode
//!   (state machine, second-order position loop with limits, viscous
//!   friction, following-error, position and over-current faults);
//! - [`sensor`]: the six-axis force/torque sensor with bias, noise and
//!   injectable faults;
//! - [`Plant`]: the carried object rigidly held by the gantry's end effector,
//!   with the human pushing on it, integrated at a fixed step.
//!
//! Joints 0–3 are the gantry's x, y, z (m) and yaw (rad); a plant may have
//! more joints (up to [`tandem_canopen::MAX_JOINTS`]), which carry no load.
//!
//! **A serial arm** ([`Plant::for_robot`], design §13): one position-
//! controlled drive per arm joint (rad; limits from the joint table), the
//! object rigidly at the flange. The pose the partner feels is the flange's
//! `[x, y, z, ψ]` (forward kinematics of the drives' positions, ψ the
//! heading of the flange x axis); the object's acceleration is the flange's
//! over the last step (finite difference of J q̇); each drive carries
//! `J_jᵀ w` of the object's wrench `w = [f_w; τ_w]` (its column of the
//! geometric Jacobian), `τ_w = τ_t + (0, 0, τ_z)` with the partner's twist
//! τ_t (`[[human.twist]]`, torques about world axes; the object's own
//! rotational inertia is not modelled); the sensor at the flange measures
//! `Rᵀ f_w` and `Rᵀ τ_w` with R the flange rotation. (The gantry's sensor
//! measures the twist too, rotated by its yaw; only its yaw joint moves
//! under it.)
//!
//! Physics of the object (mass `m_o`, at the end effector):
//! `m_o ẍ = f_h + f_r + m_o g`, with f_r the force the robot applies. What
//! the object exerts on the robot is
//! `f_w = −f_r = f_h − m_o ẍ − m_o g e_z` (world frame). It loads the
//! drives (their effort is `m ẍ + b ẋ − f_w`) and, rotated into the sensor
//! frame by the yaw joint (`Rᵀ f_w`), is what the wrist sensor measures
//! (plus its bias and noise); the kernel's tare removes `m_o g` and the bias.
//! Within one step the drives are loaded with the acceleration of the step
//! before (semi-implicit), and the sensor sees the state after the step.

pub mod drive;
pub mod human;
pub mod sensor;

use crate::robot::{ArmChain, Robot};
use drive::{Drive, DriveParams};
use human::Human;
use sensor::{FtSensor, SensorParams};
use tandem_canopen::{cia402, Emergency, JointRpdo, JointTpdo};
use tandem_hal::{Instant, JointCommand, JointFeedback, Wrench, WrenchSample};
use tandem_kernel::force::GRAVITY;

/// Parameters of the plant.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantParams {
    /// Mass of the carried object, kg.
    pub object_mass: f64,
    /// Initial end-effector pose `[x, y, z, yaw]`.
    pub start: [f64; 4],
    /// The drives (every joint alike).
    pub drive: DriveParams,
    /// The sensor.
    pub sensor: SensorParams,
}

impl Default for PlantParams {
    fn default() -> Self {
        PlantParams {
            object_mass: 2.0,
            start: [0.0; 4],
            drive: DriveParams::default(),
            sensor: SensorParams::default(),
        }
    }
}

/// What one step did to one joint: the drive's TPDO and, on a new fault
/// (or a fault reset), its EMCY.
pub type JointAnswer = (JointTpdo, Option<Emergency>);

/// The simulated plant: the drives, the object, the human and the sensor.
#[derive(Debug)]
pub struct Plant {
    params: PlantParams,
    drives: Vec<Drive>,
    /// Each drive's parameters (the gantry's: `params.drive` for all).
    drive_params: Vec<DriveParams>,
    /// A serial arm's chain (`None`: the gantry).
    arm: Option<ArmChain>,
    /// The arm's flange twist `[v; ω]` (base frame) after the last step.
    flange_velocity: [f64; 6],
    /// The arm's flange linear acceleration over the last step.
    flange_acceleration: [f64; 3],
    human: Human,
    sensor: FtSensor,
    t_ns: u64,
    last_human_force: [f64; 4],
    /// The partner's torque about the world axes in the last step
    /// (`[[human.twist]]`, on top of the τ_z of `last_human_force`).
    last_twist: [f64; 3],
    /// What the object exerts on the robot after the last step (world frame).
    last_reaction: [f64; 4],
}

/// `a + b`, except that a zero `b` leaves `a` as it is (bit for bit: a
/// scenario without a twist measures exactly what it did before twists).
fn plus(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        a
    } else {
        a + b
    }
}

impl Plant {
    /// A plant of `joints` drives (at least the four of the gantry are
    /// modelled; extra joints start at 0) at rest at `params.start`, its
    /// drives powered up in "not ready to switch on", as on a real bus.
    pub fn new(params: PlantParams, human: Human, seed: u64, joints: usize) -> Self {
        let n = joints.clamp(1, tandem_canopen::MAX_JOINTS);
        let drives = (0..n)
            .map(|i| Drive::new(params.drive, params.start.get(i).copied().unwrap_or(0.0)))
            .collect();
        let m = params.object_mass;
        Plant {
            params,
            drives,
            drive_params: vec![params.drive; n],
            arm: None,
            flange_velocity: [0.0; 6],
            flange_acceleration: [0.0; 3],
            human,
            sensor: FtSensor::new(params.sensor, seed),
            t_ns: 0,
            last_human_force: [0.0; 4],
            last_twist: [0.0; 3],
            last_reaction: [0.0, 0.0, -m * GRAVITY, 0.0],
        }
    }

    /// The plant of `robot` (design §13 for an arm): the gantry as
    /// [`Plant::new`] with four joints; an arm's joints at its start joints,
    /// each drive from the joint table ([`ArmChain::drive_params`]), the
    /// object at the flange, the partner starting at the flange's pose.
    /// Drives powered up in "not ready to switch on".
    pub fn for_robot(
        params: PlantParams,
        human: crate::plant::human::HumanParams,
        seed: u64,
        robot: &Robot,
    ) -> Self {
        let Some(chain) = robot.chain else {
            let mut p = params;
            p.start = std::array::from_fn(|i| robot.start_joints.get(i).copied().unwrap_or(0.0));
            return Plant::new(p, Human::new(human, p.start), seed, 4);
        };
        let drive_params = chain.drive_params();
        let drives = drive_params
            .iter()
            .zip(robot.start_joints.iter())
            .map(|(d, q)| Drive::new(*d, *q))
            .collect();
        let m = params.object_mass;
        let mut p = Plant {
            params,
            drives,
            drive_params,
            arm: Some(chain),
            flange_velocity: [0.0; 6],
            flange_acceleration: [0.0; 3],
            human: Human::new(human.clone(), params.start),
            sensor: FtSensor::new(params.sensor, seed),
            t_ns: 0,
            last_human_force: [0.0; 4],
            last_twist: [0.0; 3],
            last_reaction: [0.0, 0.0, -m * GRAVITY, 0.0],
        };
        let start = p.pose();
        p.params.start = start;
        p.human = Human::new(human, start);
        p
    }

    /// The four gantry drives already taken through the CiA 402 enable
    /// sequence (shutdown → switch on → enable operation), the state a
    /// master leaves them in after its start-up: what the in-process runner
    /// starts from.
    pub fn enabled(params: PlantParams, human: Human, seed: u64) -> Self {
        let mut p = Plant::new(params, human, seed, 4);
        p.enable_all();
        p
    }

    /// [`Plant::for_robot`] with every drive enabled (as [`Plant::enabled`]).
    pub fn enabled_robot(
        params: PlantParams,
        human: crate::plant::human::HumanParams,
        seed: u64,
        robot: &Robot,
    ) -> Self {
        let mut p = Plant::for_robot(params, human, seed, robot);
        p.enable_all();
        p
    }

    fn enable_all(&mut self) {
        for d in &mut self.drives {
            for request in [
                tandem_hal::DriveRequest::Disable,
                tandem_hal::DriveRequest::Shutdown,
                tandem_hal::DriveRequest::SwitchOn,
                tandem_hal::DriveRequest::EnableOperation,
            ] {
                d.on_rpdo(&JointRpdo {
                    controlword: cia402::controlword_for(request),
                    target_position: d.position(),
                    velocity_offset: 0.0,
                    torque_offset: 0.0,
                });
                // At rest with the target at the position: the drive does not move.
                let _ = d.on_sync(0.0, 0.0);
            }
        }
    }

    /// The parameters of joint `j`'s drive (a power-on reset restores them).
    pub fn drive_params(&self, j: usize) -> DriveParams {
        self.drive_params
            .get(j)
            .copied()
            .unwrap_or(self.params.drive)
    }

    /// The arm's chain (`None`: the gantry).
    pub fn arm(&self) -> Option<&ArmChain> {
        self.arm.as_ref()
    }

    /// The joint positions.
    pub fn joint_positions(&self) -> Vec<f64> {
        self.drives.iter().map(Drive::position).collect()
    }

    /// The joint velocities.
    pub fn joint_velocities(&self) -> Vec<f64> {
        self.drives.iter().map(Drive::velocity).collect()
    }

    /// The arm's flange pose and Jacobian columns at the drives' positions.
    fn arm_kinematics(&self) -> Option<(tandem_kernel::kinematics::Pose, Vec<[f64; 6]>)> {
        let chain = self.arm.as_ref()?;
        chain.forward_jacobian(&self.joint_positions())
    }

    /// The arm's flange twist J q̇ at the drives' state.
    fn arm_twist(&self) -> [f64; 6] {
        let Some((_, cols)) = self.arm_kinematics() else {
            return [0.0; 6];
        };
        let mut t = [0.0; 6];
        for (c, d) in cols.iter().zip(self.drives.iter()) {
            for (ti, ci) in t.iter_mut().zip(c.iter()) {
                *ti += ci * d.velocity();
            }
        }
        t
    }

    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.drives.len()
    }

    /// Simulated time, ns.
    pub fn time_ns(&self) -> u64 {
        self.t_ns
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.t_ns as f64 * 1e-9
    }

    fn axis(&self, f: impl Fn(&Drive) -> f64) -> [f64; 4] {
        std::array::from_fn(|i| self.drives.get(i).map_or(0.0, &f))
    }

    /// The true end-effector (= object) pose `[x, y, z, ψ]`: the gantry's
    /// joints, or the arm's flange position and heading (design §13).
    pub fn pose(&self) -> [f64; 4] {
        if self.arm.is_some() {
            return match self.arm_kinematics() {
                Some((pose, _)) => [
                    pose.translation[0],
                    pose.translation[1],
                    pose.translation[2],
                    crate::robot::heading(&pose),
                ],
                None => [f64::NAN; 4],
            };
        }
        self.axis(Drive::position)
    }

    /// The true end-effector velocity `[v, ω_z]` (the arm's flange twist's
    /// linear part and its angular rate about world z).
    pub fn velocity(&self) -> [f64; 4] {
        if self.arm.is_some() {
            let t = self.flange_velocity;
            return [t[0], t[1], t[2], t[5]];
        }
        self.axis(Drive::velocity)
    }

    /// The force the human applied in the last step (world frame, `[F, τ_z]`).
    pub fn human_force(&self) -> [f64; 4] {
        self.last_human_force
    }

    /// The human partner.
    pub fn human(&self) -> &Human {
        &self.human
    }

    /// The drive of joint `j`.
    pub fn drive(&self, j: usize) -> Option<&Drive> {
        self.drives.get(j)
    }

    /// Mutable access to the drive of joint `j` (set-points, fault injection).
    pub fn drive_mut(&mut self, j: usize) -> Option<&mut Drive> {
        self.drives.get_mut(j)
    }

    /// Mutable access to the sensor (fault injection).
    pub fn sensor_mut(&mut self) -> &mut FtSensor {
        &mut self.sensor
    }

    /// Feedback of the joints at the current time (entries beyond the
    /// plant's joints are the default).
    pub fn feedback(&self) -> [JointFeedback; tandem_canopen::MAX_JOINTS] {
        let stamp = Instant(self.t_ns);
        std::array::from_fn(|i| match self.drives.get(i) {
            Some(d) => {
                let tpdo = d.tpdo();
                JointFeedback {
                    position: tpdo.position,
                    velocity: tpdo.velocity,
                    effort: tpdo.effort,
                    drive: d.state(),
                    stamp,
                    fresh: true,
                }
            }
            None => JointFeedback::default(),
        })
    }

    /// The true wrench in the sensor frame after the last step: `Rᵀ f_w`.
    pub fn sensor_truth(&self) -> Wrench {
        let fw = self.last_reaction;
        if self.arm.is_some() {
            // At the flange: R = ⁰R_F, force Rᵀ f, torque Rᵀ τ_w.
            let Some((pose, _)) = self.arm_kinematics() else {
                return Wrench {
                    force: [f64::NAN; 3],
                    torque: [f64::NAN; 3],
                };
            };
            let r = pose.rotation;
            let f = [fw[0], fw[1], fw[2]];
            let tw = self.last_twist;
            let tau = [tw[0], tw[1], plus(fw[3], tw[2])];
            let rt = |v: [f64; 3]| -> [f64; 3] {
                std::array::from_fn(|i| (0..3).map(|k| r[(k, i)] * v[k]).sum())
            };
            return Wrench {
                force: rt(f),
                torque: rt(tau),
            };
        }
        let yaw = self.drives.get(3).map_or(0.0, Drive::position);
        let (s, c) = (yaw.sin(), yaw.cos());
        let tw = self.last_twist;
        let torque = if tw[0] == 0.0 && tw[1] == 0.0 {
            [0.0, 0.0, plus(fw[3], tw[2])]
        } else {
            [
                c * tw[0] + s * tw[1],
                -s * tw[0] + c * tw[1],
                plus(fw[3], tw[2]),
            ]
        };
        Wrench {
            force: [c * fw[0] + s * fw[1], -s * fw[0] + c * fw[1], fw[2]],
            torque,
        }
    }

    /// What the sensor measures now (truth plus bias, noise and any
    /// injected fault), stamped with the plant's time.
    pub fn sample(&mut self) -> WrenchSample {
        let truth = self.sensor_truth();
        self.sensor.measure(Instant(self.t_ns), truth)
    }

    /// One step of `dt` seconds, the drives of the joints for which
    /// `stepped(j)` holds taking their newest set-point (a CANopen SYNC):
    /// the partner observes the object and pushes, the object's reaction
    /// loads the drives, every stepped drive runs its state machine and
    /// dynamics. Returns each joint's answer (`None` for a joint not stepped).
    pub fn sync(&mut self, dt: f64, stepped: impl Fn(usize) -> bool) -> Vec<Option<JointAnswer>> {
        let t = self.time();
        let pose = self.pose();
        let vel = self.velocity();
        // The partner feels the object first (goal progress, reaction to the
        // robot), then pushes.
        self.human.observe(t, &pose, &vel);
        let fh = self.human.force(t, &pose, &vel);
        self.last_human_force = fh;
        self.last_twist = self.human.torque(t);
        let load = self.joint_loads(&self.reaction(fh));
        let answers = self
            .drives
            .iter_mut()
            .enumerate()
            .map(|(j, d)| stepped(j).then(|| d.on_sync(dt, -load.get(j).copied().unwrap_or(0.0))))
            .collect();
        if self.arm.is_some() {
            let before = self.flange_velocity;
            self.flange_velocity = self.arm_twist();
            if dt > 0.0 {
                self.flange_acceleration =
                    std::array::from_fn(|i| (self.flange_velocity[i] - before[i]) / dt);
            }
        }
        self.last_reaction = self.reaction(fh);
        self.t_ns += (dt * 1e9).round() as u64;
        answers
    }

    /// What each drive carries of the object's wrench `f_w` (world frame,
    /// `[F, τ_z]`) and the partner's twist τ_t: the gantry's joint j takes
    /// component j (the yaw joint τ_z + τ_t,z; its structure takes τ_t,x
    /// and τ_t,y); an arm's joint takes `J_jᵀ [F; τ_t,x, τ_t,y, τ_z + τ_t,z]`
    /// (its Jacobian column).
    pub fn joint_loads(&self, fw: &[f64; 4]) -> Vec<f64> {
        let tw = self.last_twist;
        if self.arm.is_none() {
            return vec![fw[0], fw[1], fw[2], plus(fw[3], tw[2])];
        }
        let w = [fw[0], fw[1], fw[2], tw[0], tw[1], plus(fw[3], tw[2])];
        match self.arm_kinematics() {
            Some((_, cols)) => cols
                .iter()
                .map(|c| c.iter().zip(w.iter()).map(|(a, b)| a * b).sum())
                .collect(),
            None => vec![0.0; self.drives.len()],
        }
    }

    /// `f_w = f_h − m_o ẍ − m_o g e_z` with the drives' current
    /// accelerations (an arm: the flange's over the last step).
    fn reaction(&self, fh: [f64; 4]) -> [f64; 4] {
        let m = self.params.object_mass;
        let a = if self.arm.is_some() {
            let a = self.flange_acceleration;
            [a[0], a[1], a[2], 0.0]
        } else {
            self.axis(Drive::acceleration)
        };
        [
            fh[0] - m * a[0],
            fh[1] - m * a[1],
            fh[2] - m * GRAVITY - m * a[2],
            fh[3],
        ]
    }

    /// Advance by `dt` seconds under the kernel's joint commands (the
    /// in-process runner, which is its own CANopen master): each command
    /// becomes the drive's RPDO — the request's controlword, the target
    /// position and the velocity feed-forward — and then every drive steps.
    /// As the bus master does after a fault, a request to enable operation
    /// of a drive that is not enabled walks the CiA 402 enable sequence one
    /// step per call (shutdown → switch on → enable operation).
    pub fn step(&mut self, commands: &[JointCommand], dt: f64) {
        use tandem_hal::{DriveRequest, DriveState};
        for (d, c) in self.drives.iter_mut().zip(commands) {
            let request = match (c.request, d.state()) {
                (DriveRequest::EnableOperation, DriveState::OperationEnabled) => c.request,
                (DriveRequest::EnableOperation, state) => {
                    cia402::next_enable_step(state).unwrap_or(c.request)
                }
                (request, _) => request,
            };
            d.on_rpdo(&JointRpdo {
                controlword: cia402::controlword_for(request),
                target_position: c.position,
                velocity_offset: c.velocity,
                torque_offset: 0.0,
            });
        }
        let _ = self.sync(dt, |_| true);
    }
}
