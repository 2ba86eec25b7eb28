//! The executive: the 1 kHz tick, the 200 Hz stage, the state machine and
//! timing (design §2).
//!
//! [`Kernel::tick`] is called every millisecond by whoever owns the timer.
//! One call is one tick — a late or missed tick is counted, never caught up
//! with a burst. Each tick runs the ros2_control-style cycle:
//!
//! ```text
//! read   clock → joint feedback (forward kinematics) → F/T sample → host messages
//! update force pipeline → [200 Hz stage every 5th tick] → blending → admittance → safety
//!        → [orientation stage, 6-D mode]
//! write  inverse kinematics → joint commands → telemetry
//! ```
//!
//! State machine, every transition with a recorded [`Reason`]:
//!
//! ```text
//! Init ─first feedback→ Taring ─tare done→ Ready ─enable→ Active ⇄ Hold
//!   any ─fault→ Fault ─reset→ Taring
//! ```
//!
//! `Fault` is a protective stop: the commanded motion decelerates to rest
//! inside the safety limits and holds; only an explicit reset leaves it.
//! Logging goes through `log` on transitions only, never per tick.

//!
//! # Phases
//!
//! One type, [`Kernel`], with its `impl` split over one file per phase (as
//! smoltcp splits `Interface::poll`, and as ros2_control separates
//! read / update / write). [`Kernel::tick`] calls them in order:
//!
//! | phase | file | does |
//! |---|---|---|
//! | read | `read.rs` | clock (late/missed ticks), joint feedback and its supervision, forward kinematics, F/T sample through the force pipeline, host messages |
//! | lifecycle | `lifecycle.rs` | the state machine: start-up, tare, enable, hold, protective stop with its [`Reason`], reset; the drive request |
//! | update | `update.rs` | the 200 Hz stage (trust, trajectory, targets) and the 1 kHz chain: blending, follower, safety limits, following error; in 6-D mode the orientation stage ([`crate::orientation::stage`]) |
//! | write | `write.rs` | (6-D mode: the commanded orientation to the kinematics) inverse kinematics, joint commands, bus write, execution time |
//! | publish | `publish.rs` | telemetry |
//!
//! Every phase may put the kernel in Fault; the later phases of the same
//! tick then already see the protective stop (the update phase commands a
//! stop, the write phase a quick stop where the drives need one).

mod lifecycle;
mod publish;
mod read;
mod update;
mod write;

use crate::admittance::{Admittance, AdmittanceConfig};
use crate::blend::{BlendConfig, Blender};
use crate::config::{positive, ConfigError};
use crate::force::{ForceConfig, ForcePipeline};
use crate::forest::{Combine, LittleEndian, Model};
use crate::kinematics::Kinematics;
use crate::orientation::{Orientation, OrientationConfig, OrientationStage};
use crate::reason::Reason;
use crate::regulator::{Regulator, RegulatorConfig};
use crate::safety::{SafetyConfig, SafetyLimiter};
use crate::setpoint::Setpoint;
use update::ForestFollower;

use crate::trust::{
    HandoverAssessment, HandoverConfig, HandoverEpisode, HandoverTrust, TrustConfig, TrustStage,
};

use crate::task::{TaskConfig, TaskStage};
use crate::trajectory::{ObjectTask, ObjectTaskConfig, TrajectoryConfig, TrajectorySource};
use crate::{TaskVector, AXES, TICK_PERIOD_S};
use heapless::Vec;
use tandem_hal::msg::{
    KernelState, Mode, PlanTarget, Telemetry, VisionSummary, MAX_TARGETS, MAX_TELEMETRY_JOINTS,
    TELEMETRY_VERSION,
};
use tandem_hal::{Hal, Instant, JointFeedback};

/// Host-link polls per tick at most (what is still pending waits for the
/// next tick): five inbound channels times the Linux host link's default
/// budget of four messages per channel and tick.
pub const MAX_HOST_MESSAGES_PER_TICK: usize = 20;

/// Vision summaries queued for the next 200 Hz stage at most (older ones
/// beyond this are dropped and show up as a sequence gap, i.e. a null).
pub const MAX_PENDING_VISION: usize = 4;

/// Timing supervision.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct TimingConfig {
    /// Execution-time budget of one tick, ns; longer is an overrun.
    pub budget_ns: u64,
    /// A tick starting later than period + tolerance after the previous one is late.
    pub late_tolerance_ns: u64,
    /// Consecutive overruns that make a fault (0: count only).
    pub max_consecutive_overruns: u32,
}

impl Default for TimingConfig {
    fn default() -> Self {
        TimingConfig {
            budget_ns: 500_000,
            late_tolerance_ns: 250_000,
            max_consecutive_overruns: 0,
        }
    }
}

/// Joint-bus supervision.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct BusConfig {
    /// K: consecutive cycles without fresh feedback from a joint that make a fault.
    pub feedback_misses: u32,
    /// Ticks allowed for the first feedback of every joint after start-up or reset.
    pub startup_ticks: u32,
    /// Consecutive bus errors (read or write) that make a fault.
    pub max_consecutive_errors: u32,
    /// Largest distance between commanded and measured pose (m, translational norm).
    pub max_following_error: f64,
    /// Ticks the fault-reset request is held after a reset.
    pub fault_reset_ticks: u32,
}

impl Default for BusConfig {
    fn default() -> Self {
        BusConfig {
            feedback_misses: 5,
            startup_ticks: 2000,
            max_consecutive_errors: 5,
            max_following_error: 0.1,
            fault_reset_ticks: 20,
        }
    }
}

/// Everything the kernel needs, validated by [`Kernel::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct KernelConfig {
    /// The force pipeline.
    pub force: ForceConfig,
    /// The admittance.
    pub admittance: AdmittanceConfig,
    /// The blending.
    pub blend: BlendConfig,
    /// The safety layer.
    pub safety: SafetyConfig,
    /// Timing supervision.
    pub timing: TimingConfig,
    /// Joint-bus supervision.
    pub bus: BusConfig,
    /// Go from Ready to Active without an operator enable.
    pub auto_enable: bool,
    /// Initial interaction mode.
    pub mode: Mode,
    /// Publish telemetry every this many ticks (≥ 1).
    pub telemetry_every: u32,
    /// A target counts as reached within this distance (m).
    pub reach_tolerance: f64,
    /// … and below this speed (m/s).
    pub reach_speed: f64,
    /// The co-carry trust stage (design §7): validation, model, gate, assist.
    pub trust: TrustConfig,
    /// Gate the follower output by the trust gate: while the gate is closed
    /// the follow velocity ramps to zero and the kernel holds
    /// (`Active → Hold`, reason `gate-closed`; back with `gate-opened`).
    /// Off: trust is computed and reported but does not act.
    pub trust_gating: bool,
    /// The hand-over trust (seed 001).
    pub handover: HandoverConfig,

    /// The minimum-jerk trajectory generator (the setpoint source).
    pub trajectory: TrajectoryConfig,

    /// The object task: the generator's instance for object-centred plans
    /// (plan layout 2, more DoFs than the task space; design §11).
    pub object_task: ObjectTaskConfig,

    /// Task-level target selection among the working memory's behaviours
    /// (seed 003 eq. 1–5, design §12).
    pub task: TaskConfig,

    /// The follower law. The kernel follows with the admittance until a
    /// learned model is installed with [`Kernel::set_forest_follower`]; the
    /// host installs the forest this names ([`FollowerKind::combine`]).
    pub follower: FollowerKind,

    /// The orientation stage: the 6-D task space of a serial arm (design
    /// §14; [`crate::orientation::stage`]). Off by default; refused for a
    /// kinematics without orientation (the gantry).
    pub orientation: OrientationConfig,
}

/// The follower law: the velocity the kernel follows the human with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum FollowerKind {
    /// The admittance M ẍ + D ẋ + K (x − x_rest) = f (seed 003 eq. 6).
    #[default]
    Admittance,
    /// A random forest, the mean of the trees (seed 004 eq. 6), tracked by
    /// the PI regulator.
    Rf,
    /// A weighted random forest (seed 004 eq. 7), tracked by the PI regulator.
    Wrf,
}

impl FollowerKind {
    /// The forest's combination rule, `None` for the admittance.
    pub const fn combine(self) -> Option<Combine> {
        match self {
            FollowerKind::Admittance => None,
            FollowerKind::Rf => Some(Combine::Mean),
            FollowerKind::Wrf => Some(Combine::Weighted),
        }
    }

    /// A short, stable name (as in a scenario file).
    pub const fn name(self) -> &'static str {
        match self {
            FollowerKind::Admittance => "admittance",
            FollowerKind::Rf => "rf",
            FollowerKind::Wrf => "wrf",
        }
    }
}

impl Default for KernelConfig {
    fn default() -> Self {
        KernelConfig {
            force: ForceConfig::default(),
            admittance: AdmittanceConfig::default(),
            blend: BlendConfig::default(),
            safety: SafetyConfig::default(),
            timing: TimingConfig::default(),
            bus: BusConfig::default(),
            auto_enable: false,
            mode: Mode::Passive,
            telemetry_every: 1,
            reach_tolerance: 0.01,
            reach_speed: 0.02,
            trust: TrustConfig::default(),
            trust_gating: false,
            handover: HandoverConfig::default(),

            trajectory: TrajectoryConfig::default(),
            object_task: ObjectTaskConfig::default(),
            task: TaskConfig::default(),
            follower: FollowerKind::Admittance,
            orientation: OrientationConfig::default(),
        }
    }
}

/// Counters of everything that went wrong but did not (yet) stop the kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Counters {
    /// Ticks executed.
    pub ticks: u64,
    /// Ticks whose execution exceeded the budget.
    pub overruns: u32,
    /// Ticks that started late.
    pub late_ticks: u32,
    /// Periods skipped entirely.
    pub missed_ticks: u32,
    /// Force/torque samples rejected.
    pub sensor_rejects: u32,
    /// Host-link polls that failed: rejected messages and failed receives.
    pub host_rejects: u32,
    /// Of those, the failed receives (errors other than `Malformed`).
    pub host_errors: u32,
    /// Joint-bus errors.
    pub bus_errors: u32,
    /// Joint feedback deadlines missed (summed over joints).
    pub feedback_misses: u32,
    /// Telemetry samples the host link could not take.
    pub telemetry_drops: u32,
}

/// What one tick did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickReport {
    /// State after the tick.
    pub state: KernelState,
    /// True when the 200 Hz stage ran in this tick.
    pub slow_stage: bool,
    /// Safety flags of this tick.
    pub safety_flags: u32,
    /// Execution time of this tick (ns, up to the joint write).
    pub exec_ns: u64,
    /// True when the active target's trajectory restarted from the
    /// commanded state in this tick (guided mode took up the partner's
    /// guidance, or proactive mode leads again after it yielded; design
    /// §12). x_d then continues the commanded motion, not its own
    /// previous sample.
    pub restarted: bool,
}

/// A recorded state transition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transition {
    /// Tick at which it happened.
    pub tick: u64,
    /// Previous state.
    pub from: KernelState,
    /// New state.
    pub to: KernelState,
    /// Why.
    pub reason: Reason,
}

/// The kernel: `K` the kinematics with `J` joints. Construct with [`Kernel::new`].
pub struct Kernel<K: Kinematics<J>, const J: usize> {
    cfg: KernelConfig,
    kin: K,
    state: KernelState,
    last_transition: Transition,
    fault_reason: Reason,
    force: ForcePipeline,
    admittance: Admittance,
    blender: Blender,
    safety: SafetyLimiter,
    hold: TrajectorySource,
    /// The object task (plan layout 2 with more DoFs than the task space).
    object: ObjectTask,
    targets: Vec<PlanTarget, MAX_TARGETS>,
    target_index: Option<usize>,
    task: TaskStage,
    /// The candidates' paths were planned outside Active (from a commanded
    /// state that is not yet the robot's): re-plan them at the first stage
    /// in Active.
    task_replan: bool,
    /// The human force f_h of the tick being updated (for the task stage).
    f_h: TaskVector,
    last_vision: Option<VisionSummary>,
    last_plan_sequence: Option<u32>,
    feedback: [JointFeedback; J],
    seen: [bool; J],
    misses: [u32; J],
    startup_ticks: u32,
    bus_error_run: u32,
    fault_reset_left: u32,
    overrun_run: u32,
    q_cmd: [f64; J],
    x_meas: TaskVector,
    counters: Counters,
    last_start: Option<Instant>,
    exec_max_ns: u64,
    telemetry: Telemetry,
    pending_enable: bool,
    trust: TrustStage,
    pending_vision: Vec<(VisionSummary, Instant), MAX_PENDING_VISION>,
    handover: HandoverTrust,
    handover_episode: HandoverEpisode,
    handover_last: Option<HandoverAssessment>,
    forest: Option<ForestFollower>,
    /// Tick whose 200 Hz stage ran last.
    stage_tick: Option<u64>,
    /// Tick whose update produced the commanded state.
    command_tick: Option<u64>,
    /// x_d, ẋ_d, ẍ_d of the last update (None when idle or not active).
    setpoint: Option<Setpoint>,
    /// The orientation stage (6-D mode), None when not enabled.
    orientation: Option<OrientationStage>,
    /// The measured orientation of the last complete joint reading
    /// (`Kinematics::measure`; None for the gantry): the force pipeline's
    /// sensor orientation and the orientation stage's measurement.
    orientation_meas: Option<Orientation>,
}

impl<K: Kinematics<J>, const J: usize> Kernel<K, J> {
    /// Validate the configuration and build a kernel in `Init`. An invalid
    /// configuration never builds a kernel.
    pub fn new(cfg: KernelConfig, kinematics: K) -> Result<Self, ConfigError> {
        let h = TICK_PERIOD_S;
        if J == 0 || J > MAX_TELEMETRY_JOINTS {
            return Err(ConfigError::new(
                "kernel.joints",
                "must be 1..=MAX_TELEMETRY_JOINTS",
            ));
        }
        if cfg.telemetry_every == 0 {
            return Err(ConfigError::new("kernel.telemetry_every", "must be >= 1"));
        }
        positive("kernel.reach_tolerance", cfg.reach_tolerance)?;
        positive("kernel.reach_speed", cfg.reach_speed)?;
        positive("bus.max_following_error", cfg.bus.max_following_error)?;
        if cfg.bus.feedback_misses == 0 {
            return Err(ConfigError::new("bus.feedback_misses", "must be >= 1"));
        }
        if cfg.bus.max_consecutive_errors == 0 {
            return Err(ConfigError::new(
                "bus.max_consecutive_errors",
                "must be >= 1",
            ));
        }
        if cfg.timing.budget_ns == 0 {
            return Err(ConfigError::new("timing.budget_ns", "must be > 0"));
        }
        let force = ForcePipeline::new(cfg.force, h)?;
        let admittance = Admittance::new(&cfg.admittance, h)?;
        let mut blender = Blender::new(cfg.blend, h)?;
        blender.set_mode(cfg.mode);
        let safety = SafetyLimiter::new(cfg.safety, h)?;
        let trust = TrustStage::new(cfg.trust)?;
        let handover = HandoverTrust::new(cfg.handover)?;
        // Validated whether enabled or not (an invalid configuration never
        // builds a kernel); built only when enabled.
        let orientation = OrientationStage::new(&cfg.orientation, h)?;
        if cfg.orientation.enabled && !K::ORIENTATION {
            return Err(ConfigError::new(
                "orientation.enabled",
                "the kinematics has no orientation (only a serial arm's has)",
            ));
        }
        let orientation = cfg.orientation.enabled.then_some(orientation);
        Ok(Kernel {
            cfg,
            kin: kinematics,
            state: KernelState::Init,
            last_transition: Transition {
                tick: 0,
                from: KernelState::Init,
                to: KernelState::Init,
                reason: Reason::None,
            },
            fault_reason: Reason::None,
            force,
            admittance,
            blender,
            safety,
            hold: TrajectorySource::new(&cfg.trajectory)?,
            object: ObjectTask::from_config(&cfg.object_task)?,
            targets: Vec::new(),
            target_index: None,
            task: TaskStage::new(cfg.task)?,
            task_replan: false,
            f_h: [0.0; AXES],
            last_vision: None,
            last_plan_sequence: None,
            feedback: [JointFeedback::default(); J],
            seen: [false; J],
            misses: [0; J],
            startup_ticks: 0,
            bus_error_run: 0,
            fault_reset_left: 0,
            overrun_run: 0,
            q_cmd: [0.0; J],
            x_meas: [0.0; AXES],
            counters: Counters::default(),
            last_start: None,
            exec_max_ns: 0,
            telemetry: Telemetry {
                version: TELEMETRY_VERSION,
                ..Telemetry::default()
            },
            pending_enable: false,
            trust,
            pending_vision: Vec::new(),
            handover,
            handover_episode: HandoverEpisode::new(),
            handover_last: None,
            forest: None,
            stage_tick: None,
            command_tick: None,
            setpoint: None,
            orientation,
            orientation_meas: None,
        })
    }

    /// Give every behaviour in contention an intention network (seed 003;
    /// a checked table, e.g. [`crate::intention::DEFAULT_TABLE`]). Without
    /// one, s_h is 0 and accessibility and the task alone decide.
    pub fn set_intention_network(&mut self, network: crate::intention::Network<'static>) {
        self.task.set_network(network);
    }

    /// The task stage: the behaviours in contention, their activations and
    /// the winner.
    pub fn task(&self) -> &TaskStage {
        &self.task
    }

    /// The current state.
    pub fn state(&self) -> KernelState {
        self.state
    }

    /// The latest transition.
    pub fn last_transition(&self) -> Transition {
        self.last_transition
    }

    /// The reason of the active fault (`Reason::None` outside Fault).
    pub fn fault_reason(&self) -> Reason {
        self.fault_reason
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The telemetry of the latest tick.
    pub fn telemetry(&self) -> &Telemetry {
        &self.telemetry
    }

    /// The configuration.
    pub fn config(&self) -> &KernelConfig {
        &self.cfg
    }

    /// Use a (weighted) random forest as the follower law instead of the
    /// admittance (seed 004 eq. 5–7, Table 1): the forest predicts the
    /// velocity from the processed 6-D wrench `[F_x, F_y, F_z, τ_x, τ_y, τ_z]`
    /// (forces and τ_z in the world frame), a PI regulator with gross/fine
    /// gains switched at the XY distance to the active target tracks it, and
    /// the result goes through the trust gate and the safety layer like the
    /// admittance's output. `None` returns to the admittance.
    pub fn set_forest_follower(
        &mut self,
        follower: Option<(Model<'static, LittleEndian>, RegulatorConfig)>,
    ) {
        self.forest = follower.map(|(model, cfg)| ForestFollower {
            model,
            regulator: Regulator::new(cfg),
            rejects: 0,
        });
    }

    /// True when the forest is the follower law.
    pub fn forest_follower(&self) -> bool {
        self.forest.is_some()
    }

    /// The follower law in use: the admittance, or the installed forest's
    /// kind.
    pub fn follower(&self) -> FollowerKind {
        match self.forest.as_ref().map(|f| f.model.combine()) {
            None => FollowerKind::Admittance,
            Some(Combine::Mean) => FollowerKind::Rf,
            Some(Combine::Weighted) => FollowerKind::Wrf,
        }
    }

    /// Wrench samples the forest follower refused (non-finite as f32).
    pub fn forest_rejects(&self) -> u32 {
        self.forest.as_ref().map(|f| f.rejects).unwrap_or(0)
    }

    /// The interaction mode.
    pub fn mode(&self) -> Mode {
        self.blender.mode()
    }

    /// The latest valid vision summary (for the trust stage).
    pub fn last_vision(&self) -> Option<&VisionSummary> {
        self.last_vision.as_ref()
    }

    /// The trust stage (T, w_d, gate, reasons, reject counts).
    pub fn trust(&self) -> &TrustStage {
        &self.trust
    }

    /// The latest hand-over assessment and the episode state.
    pub fn handover(&self) -> (Option<&HandoverAssessment>, &HandoverEpisode) {
        (self.handover_last.as_ref(), &self.handover_episode)
    }

    /// The commanded task state `(x, v, a)`.
    pub fn command(&self) -> (TaskVector, TaskVector, TaskVector) {
        self.safety.state()
    }

    /// The desired state x_d, ẋ_d, ẍ_d of the last tick (the trajectory's
    /// 1 kHz sample the blending used), None when no trajectory is engaged
    /// or the kernel is not active.
    pub fn setpoint(&self) -> Option<Setpoint> {
        self.setpoint
    }

    /// The measured task pose.
    pub fn measured_pose(&self) -> TaskVector {
        self.x_meas
    }

    /// The kinematic model (for a serial arm: its commanded joints and the
    /// conditioning of its last step).
    pub fn kinematics(&self) -> &K {
        &self.kin
    }

    /// The orientation stage (the commanded q_c, ω_c, the last limited
    /// torque and limiter flags); None unless `orientation.enabled`.
    pub fn orientation(&self) -> Option<&OrientationStage> {
        self.orientation.as_ref()
    }

    /// The measured orientation of the controlled frame (an arm's flange)
    /// at the last complete joint reading ([`Kinematics::measure`]); None
    /// for a kinematics without one (the gantry) and before the first
    /// reading.
    pub fn measured_orientation(&self) -> Option<Orientation> {
        self.orientation_meas
    }

    /// One 1 kHz tick: read → lifecycle → update → write → publish (see
    /// the [module documentation](self)).
    pub fn tick<H: Hal>(&mut self, hal: &mut H) -> TickReport {
        let parts = hal.parts();
        let (clock, sensor, joints, host) = (parts.clock, parts.sensor, parts.joints, parts.host);

        // ---- read -----------------------------------------------------------
        let (start, tick) = self.read_clock(clock);
        self.read_joints(joints);
        let sensed = self.read_sensor(sensor);
        self.read_host(host);

        // ---- lifecycle --------------------------------------------------------
        self.advance_lifecycle();

        // ---- update ----------------------------------------------------------
        let upd = self.update(tick, sensed.force.as_ref(), &sensed.f_h);
        self.update_orientation(&sensed.torque, &upd);
        if upd.slow {
            // the object task (design §11): stops in Fault
            if self.state == KernelState::Fault {
                self.object.stop();
            }
            self.object.step();
        }

        // ---- write -----------------------------------------------------------
        let cmds = self.write_joints(joints, &upd.out);
        let exec = self.finish_timing(clock, start);

        // ---- publish ---------------------------------------------------------
        self.publish(host, tick, start, exec, &sensed.f_h, &upd, &cmds);

        TickReport {
            state: self.state,
            slow_stage: upd.slow,
            safety_flags: upd.out.flags,
            exec_ns: exec,
            restarted: upd.restarted,
        }
    }
}
