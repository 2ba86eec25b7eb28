//! An in-process HAL: the kernel and the simulated [`Plant`] joined directly,
//! with no bus and no shared memory in between.
//!
//! [`Simulation`] runs the loop at simulated time: per 1 ms step the plant's
//! feedback and sensor sample are staged, the kernel ticks, and the plant
//! integrates the commands. The clock is the simulated time plus the real
//! time elapsed inside the tick, so the kernel's execution-time measurement
//! is real while the schedule is exact.

use crate::plant::human::{Human, HumanParams};
use crate::plant::{Plant, PlantParams};
use crate::robot::{Robot, RobotKernel};
use std::collections::VecDeque;
use std::convert::Infallible;
use tandem_hal::msg::{HostMessage, Telemetry};
use tandem_hal::{
    Clock, ForceTorqueSensor, HostLink, Instant, JointBus, JointCommand, JointFeedback, Parts,
    WrenchSample,
};
use tandem_kernel::{Gantry, GantryConfig, Kernel, KernelConfig, TickReport};

/// The kernel for the simulated gantry.
pub type GantryKernel = Kernel<Gantry, 4>;

/// Simulated time plus real time inside the tick.
///
/// The first reading of a tick is exactly the simulated time of the tick
/// (so tick starts are exactly 1 ms apart and never go backwards, however
/// the host schedules this process); later readings in the same tick add the
/// real time elapsed since that first reading, so the kernel's execution-time
/// measurement is real.
#[derive(Debug)]
pub struct SimClock {
    /// Simulated time at the start of the tick, ns.
    pub base_ns: u64,
    /// Real time of the first reading in this tick (`None`: not read yet).
    pub tick_start: Option<std::time::Instant>,
}

impl SimClock {
    /// A clock at simulated time zero.
    pub fn new() -> Self {
        SimClock {
            base_ns: 0,
            tick_start: None,
        }
    }

    /// Start a new tick at simulated time `ns`.
    pub fn begin_tick(&mut self, ns: u64) {
        self.base_ns = ns;
        self.tick_start = None;
    }
}

impl Default for SimClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for SimClock {
    type Error = Infallible;
    fn now(&mut self) -> Result<Instant, Infallible> {
        match self.tick_start {
            None => {
                self.tick_start = Some(std::time::Instant::now());
                Ok(Instant(self.base_ns))
            }
            Some(t0) => Ok(Instant(self.base_ns + t0.elapsed().as_nanos() as u64)),
        }
    }
}

/// The sensor side: one staged sample per tick.
#[derive(Debug, Default)]
pub struct SimSensor {
    /// The sample the next `read` returns.
    pub pending: Option<WrenchSample>,
}

impl ForceTorqueSensor for SimSensor {
    type Error = Infallible;
    fn read(&mut self) -> Result<Option<WrenchSample>, Infallible> {
        Ok(self.pending.take())
    }
}

/// The joint side: staged feedback, captured commands.
#[derive(Debug, Default)]
pub struct SimJoints {
    /// The feedback the next `read` returns (the first J entries are read).
    pub feedback: [JointFeedback; tandem_canopen::MAX_JOINTS],
    /// The commands of the latest `write` (the first J entries).
    pub commands: [JointCommand; tandem_canopen::MAX_JOINTS],
    /// When true, no fresh feedback is delivered (fault injection).
    pub drop_feedback: bool,
}

impl JointBus for SimJoints {
    type Error = Infallible;
    fn read(&mut self, out: &mut [JointFeedback]) -> Result<(), Infallible> {
        if !self.drop_feedback {
            for (o, f) in out.iter_mut().zip(self.feedback.iter()) {
                *o = *f;
            }
        }
        Ok(())
    }
    fn write(&mut self, commands: &[JointCommand]) -> Result<(), Infallible> {
        for (c, n) in self.commands.iter_mut().zip(commands.iter()) {
            *c = *n;
        }
        Ok(())
    }
}

/// A host link made of two queues.
#[derive(Debug, Default)]
pub struct QueueHostLink {
    /// Messages waiting for the kernel.
    pub inbox: VecDeque<HostMessage>,
    /// The latest telemetry.
    pub latest: Option<Telemetry>,
}

impl HostLink for QueueHostLink {
    type Error = Infallible;
    fn poll(&mut self) -> Result<Option<HostMessage>, Infallible> {
        Ok(self.inbox.pop_front())
    }
    fn publish(&mut self, t: &Telemetry) -> Result<(), Infallible> {
        self.latest = Some(*t);
        Ok(())
    }
}

/// The in-process HAL: the simulation's clock, sensor, joints and host
/// link as [`tandem_hal::Parts`].
pub type InProcHal = Parts<SimClock, SimSensor, SimJoints, QueueHostLink>;

/// One recorded tick: the telemetry plus the plant's ground truth.
#[derive(Debug, Clone, Copy)]
pub struct Record {
    /// Simulated time, s.
    pub t: f64,
    /// The kernel's telemetry of this tick.
    pub telemetry: Telemetry,
    /// True object pose.
    pub pose: [f64; 4],
    /// True object velocity.
    pub velocity: [f64; 4],
    /// True human force.
    pub human_force: [f64; 4],
    /// The partner's intended pose.
    pub intended: [f64; 4],
    /// The partner's intended velocity (what the metrics call moving or
    /// stopped: a property of each record, not of the spacing between
    /// records, which a busy machine makes uneven in a multi-process run).
    pub intended_velocity: [f64; 4],
}

/// The simulated camera in process: it watches the partner's hands (their
/// intended motion plus any shake) at a fixed frame rate and sends the
/// tracker's summary to the kernel, as the `tandem vision` node does over
/// iceoryx2. Watching the hands rather than the held object matters: a
/// robot holding still would otherwise hide the partner's motion.
///
/// With `source = "pixels"` the frames are rendered and tracked by the
/// OpenCV node, a child process ([`crate::pixel_camera`]), in lock step
/// with the simulated time.
pub struct VisionSim {
    backend: VisionBackend,
    period_ticks: u64,
    sequence: u32,
    /// Why the pixel camera stopped, if it did (the run is then a failure).
    pub failure: Option<String>,
}

enum VisionBackend {
    Points {
        camera: Box<crate::camera::SimCamera<rand::rngs::StdRng>>,
        tracker: crate::camera::TrackerConfig,
    },
    Pixels(crate::pixel_camera::PixelCamera),
}

impl VisionSim {
    /// A camera at `rate_hz` (frames per second, ≤ 1000): the point-level
    /// tracker or, with `source = "pixels"`, the OpenCV node over the
    /// plant's `start` (`[x, y]`), writing its sample frames to `frames`.
    pub fn new(
        config: &crate::camera::VisionConfig,
        seed: u64,
        start: [f64; 2],
        frames: Option<&std::path::Path>,
    ) -> anyhow::Result<Self> {
        use rand::SeedableRng;
        config.validate()?;
        let backend = match config.source {
            crate::pixel_camera::VisionSource::Points => {
                let rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x5eed_c0de);
                VisionBackend::Points {
                    camera: Box::new(crate::camera::SimCamera::new(
                        config.camera,
                        &config.tracker,
                        rng,
                    )?),
                    tracker: config.tracker,
                }
            }
            crate::pixel_camera::VisionSource::Pixels => VisionBackend::Pixels(
                crate::pixel_camera::PixelCamera::spawn(config, start, seed, frames)?,
            ),
        };
        let period_ticks = ((1.0 / config.rate_hz) / tandem_kernel::TICK_PERIOD_S)
            .round()
            .max(1.0) as u64;
        Ok(VisionSim {
            backend,
            period_ticks,
            sequence: 0,
            failure: None,
        })
    }

    /// The pixel camera's frame-to-summary times (ms); empty for points.
    pub fn process_ms(&self) -> &[f64] {
        match &self.backend {
            VisionBackend::Pixels(c) => &c.process_ms,
            VisionBackend::Points { .. } => &[],
        }
    }

    fn frame(&mut self, plant: &Plant) -> Option<HostMessage> {
        let t = plant.time();
        let (p, v) = plant.human().intended(t);
        let (sp, sv) = plant.human().shake(t);
        let pose = [p[0] + sp[0], p[1] + sp[1], p[2], p[3]];
        let vel = [v[0] + sv[0], v[1] + sv[1], v[2], v[3]];
        let dt = self.period_ticks as f64 * tandem_kernel::TICK_PERIOD_S;
        match &mut self.backend {
            VisionBackend::Points { camera, tracker } => {
                let frame = camera.observe(&pose, &vel, dt);
                let summary = crate::camera::summarise(&frame.flows, tracker);
                self.sequence = self.sequence.wrapping_add(1);
                Some(HostMessage::Vision(
                    summary.to_message(Instant(plant.time_ns()), self.sequence),
                ))
            }
            VisionBackend::Pixels(cam) => {
                if self.failure.is_some() {
                    return None;
                }
                match cam.frame(Instant(plant.time_ns()), [pose[0], pose[1], pose[3]]) {
                    Ok(m) => m.map(HostMessage::Vision),
                    Err(e) => {
                        self.failure = Some(format!("{e:#}"));
                        None
                    }
                }
            }
        }
    }
}

/// Kernel + plant + in-process HAL.
pub struct Simulation {
    /// The plant.
    pub plant: Plant,
    /// The kernel (of the scenario's robot).
    pub kernel: RobotKernel,
    /// The HAL.
    pub hal: InProcHal,
    /// Recorded ticks (every `record_every` ticks; 0: none).
    pub records: Vec<Record>,
    /// Recording decimation.
    pub record_every: u64,
    /// The in-process camera, if the scenario has vision.
    pub vision: Option<VisionSim>,
    /// When set, every HAL call of every tick is recorded here
    /// ([`crate::record`]).
    pub recorder: Option<crate::record::Recorder>,
    /// When true, every vision summary sent to the kernel is also kept in
    /// [`Simulation::vision_tap`] (for an in-process planner).
    pub tap_vision: bool,
    /// The vision summaries sent since the caller last drained it.
    pub vision_tap: Vec<tandem_hal::msg::VisionSummary>,
    ticks: u64,
}

impl Simulation {
    /// Build a simulation; an invalid kernel configuration is an error
    /// naming the field. A configuration that names a learned follower
    /// (`follower = rf | wrf`) gets the shipped forest
    /// ([`crate::forest_model::follower`]).
    pub fn new(
        kernel: KernelConfig,
        gantry: GantryConfig,
        plant: PlantParams,
        human: HumanParams,
        seed: u64,
    ) -> anyhow::Result<Self> {
        human.validate().map_err(anyhow::Error::msg)?;
        let gantry = Gantry::new(gantry).map_err(|e| anyhow::anyhow!("{e}"))?;
        let kernel = RobotKernel::Gantry(Box::new(
            Kernel::new(kernel, gantry).map_err(|e| anyhow::anyhow!("{e}"))?,
        ));
        let plant = Plant::enabled(plant, Human::new(human, plant.start), seed);
        Self::assemble(kernel, plant)
    }

    /// A simulation of `robot` (the gantry with its default parameters, or
    /// a serial arm; [`crate::robot`]); errors as [`Simulation::new`].
    pub fn for_robot(
        kernel: KernelConfig,
        robot: &Robot,
        plant: PlantParams,
        human: HumanParams,
        seed: u64,
    ) -> anyhow::Result<Self> {
        human.validate().map_err(anyhow::Error::msg)?;
        let kernel = robot.kernel(kernel)?;
        let plant = Plant::enabled_robot(plant, human, seed, robot);
        Self::assemble(kernel, plant)
    }

    fn assemble(mut kernel: RobotKernel, plant: Plant) -> anyhow::Result<Self> {
        let follower = crate::forest_model::follower(kernel.follower_config())
            .map_err(|e| anyhow::anyhow!("default forest: {e:?}"))?;
        if follower.is_some() {
            kernel.set_forest_follower(follower);
        }
        let hal = InProcHal {
            clock: SimClock::new(),
            sensor: SimSensor::default(),
            joints: SimJoints::default(),
            host: QueueHostLink::default(),
        };
        Ok(Simulation {
            plant,
            kernel,
            hal,
            records: Vec::new(),
            record_every: 1,
            vision: None,
            recorder: None,
            tap_vision: false,
            vision_tap: Vec::new(),
            ticks: 0,
        })
    }

    /// Queue a host message for the kernel.
    pub fn send(&mut self, msg: HostMessage) {
        self.hal.host.inbox.push_back(msg);
    }

    /// One 1 ms step.
    pub fn step(&mut self) -> TickReport {
        if let Some(v) = self.vision.as_mut() {
            if self.ticks.is_multiple_of(v.period_ticks) {
                if let Some(msg) = v.frame(&self.plant) {
                    if let (true, HostMessage::Vision(s)) = (self.tap_vision, &msg) {
                        self.vision_tap.push(*s);
                    }
                    self.hal.host.inbox.push_back(msg);
                }
            }
        }
        self.hal.joints.feedback = self.plant.feedback();
        self.hal.sensor.pending = Some(self.plant.sample());
        self.hal.clock.begin_tick(self.plant.time_ns());
        let report = match self.recorder.as_ref() {
            None => self.kernel.tick(&mut self.hal),
            Some(rec) => {
                use crate::record::Recorded;
                let mut hal = Parts::new(
                    Recorded::new(&mut self.hal.clock, rec),
                    Recorded::new(&mut self.hal.sensor, rec),
                    Recorded::new(&mut self.hal.joints, rec),
                    Recorded::new(&mut self.hal.host, rec),
                );
                self.kernel.tick(&mut hal)
            }
        };
        let cmds = self.hal.joints.commands;
        if self.record_every > 0 && self.ticks.is_multiple_of(self.record_every) {
            self.records.push(Record {
                t: self.plant.time(),
                telemetry: *self.kernel.telemetry(),
                pose: self.plant.pose(),
                velocity: self.plant.velocity(),
                human_force: self.plant.human_force(),
                intended: self.plant.human().intended(self.plant.time()).0,
                intended_velocity: self.plant.human().intended(self.plant.time()).1,
            });
        }
        self.plant.step(&cmds, tandem_kernel::TICK_PERIOD_S);
        self.ticks += 1;
        report
    }

    /// Run for `seconds` of simulated time.
    pub fn run_for(&mut self, seconds: f64) {
        let n = (seconds / tandem_kernel::TICK_PERIOD_S).round() as u64;
        for _ in 0..n {
            self.step();
        }
    }

    /// Run until the kernel reaches `state` or `timeout` s pass; true if reached.
    pub fn run_until_state(&mut self, state: tandem_hal::msg::KernelState, timeout: f64) -> bool {
        let n = (timeout / tandem_kernel::TICK_PERIOD_S).round() as u64;
        for _ in 0..n {
            if self.step().state == state {
                return true;
            }
        }
        false
    }
}
