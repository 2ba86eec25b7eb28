//! The simulated plant: what a real robot cell would be.
//!
//! - [`human`]: the human partner — an intended path, the arm's own
//!   compliance, its reaction to the robot, optional tremor and shaking;
//! - [`drive`]: joint drives in cyclic synchronous position mode (second-order
//!   position loops with limits);
//! - [`sensor`]: the six-axis force/torque sensor with bias, noise and
//!   injectable faults;
//! - [`Plant`]: the carried object rigidly held by the gantry's end effector,
//!   with the human pushing on it, integrated at a fixed step.
//!
//! Physics of the object (mass `m_o`, at the end effector):
//! `m_o ẍ = f_h + f_r + m_o g`, with f_r the force the robot applies. The
//! wrist sensor measures what the object exerts on the robot,
//! `−f_r = f_h + m_o g − m_o ẍ` (plus the sensor's bias and noise); the
//! kernel's tare removes `m_o g` and the bias.

pub mod drive;
pub mod human;
pub mod sensor;

use drive::{Drive, DriveParams};
use human::Human;
use sensor::{FtSensor, SensorParams};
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
    /// The drives.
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

/// The simulated plant: four drives (x, y, z, yaw), the object, the human
/// and the sensor.
#[derive(Debug)]
pub struct Plant {
    params: PlantParams,
    drives: [Drive; 4],
    human: Human,
    sensor: FtSensor,
    t_ns: u64,
    last_human_force: [f64; 4],
    last_accel: [f64; 4],
}

impl Plant {
    /// A plant at rest at `params.start` with the given human.
    pub fn new(params: PlantParams, human: Human, seed: u64) -> Self {
        let drives = [0, 1, 2, 3].map(|i| Drive::new(params.drive, params.start[i]));
        Plant {
            params,
            drives,
            human,
            sensor: FtSensor::new(params.sensor, seed),
            t_ns: 0,
            last_human_force: [0.0; 4],
            last_accel: [0.0; 4],
        }
    }

    /// Simulated time, ns.
    pub fn time_ns(&self) -> u64 {
        self.t_ns
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.t_ns as f64 * 1e-9
    }

    /// The true end-effector (= object) pose.
    pub fn pose(&self) -> [f64; 4] {
        [0, 1, 2, 3].map(|i| self.drives[i].position())
    }

    /// The true end-effector velocity.
    pub fn velocity(&self) -> [f64; 4] {
        [0, 1, 2, 3].map(|i| self.drives[i].velocity())
    }

    /// The force the human applied in the last step (world frame, `[F, τ_z]`).
    pub fn human_force(&self) -> [f64; 4] {
        self.last_human_force
    }

    /// The human partner.
    pub fn human(&self) -> &Human {
        &self.human
    }

    /// Mutable access to the sensor (fault injection).
    pub fn sensor_mut(&mut self) -> &mut FtSensor {
        &mut self.sensor
    }

    /// Feedback of every joint at the current time.
    pub fn feedback(&self) -> [JointFeedback; 4] {
        let stamp = Instant(self.t_ns);
        [0, 1, 2, 3].map(|i| self.drives[i].feedback(stamp))
    }

    /// The sensor sample at the current time (sensor frame = world frame
    /// rotated by yaw).
    pub fn sample(&mut self) -> WrenchSample {
        let m = self.params.object_mass;
        let fh = self.last_human_force;
        let a = self.last_accel;
        // What the object exerts on the robot, world frame.
        let fw = [
            fh[0] - m * a[0],
            fh[1] - m * a[1],
            fh[2] - m * GRAVITY - m * a[2],
        ];
        let yaw = self.drives[3].position();
        let (s, c) = (yaw.sin(), yaw.cos());
        // World → sensor: Rᵀ.
        let fs = [c * fw[0] + s * fw[1], -s * fw[0] + c * fw[1], fw[2]];
        let w = Wrench {
            force: fs,
            torque: [0.0, 0.0, fh[3]],
        };
        self.sensor.measure(Instant(self.t_ns), w)
    }

    /// Advance by `dt` seconds under the joint commands.
    pub fn step(&mut self, commands: &[JointCommand], dt: f64) {
        let t = self.time();
        let pose = self.pose();
        let vel = self.velocity();
        self.human.observe(t, &pose, &vel);
        self.last_human_force = self.human.force(t, &pose, &vel);
        for (i, d) in self.drives.iter_mut().enumerate() {
            if let Some(c) = commands.get(i) {
                d.command(c);
            }
            self.last_accel[i] = d.step(dt);
        }
        self.t_ns += (dt * 1e9).round() as u64;
    }
}
