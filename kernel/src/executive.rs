//! The executive: the 1 kHz tick, the 200 Hz stage, the state machine and
//! timing (SPEC §2).
//!
//! [`Kernel::tick`] is called every millisecond by whoever owns the timer.
//! One call is one tick — a late or missed tick is counted, never caught up
//! with a burst. Each tick runs the ros2_control-style cycle:
//!
//! ```text
//! read   clock → joint feedback (forward kinematics) → F/T sample → host messages
//! update force pipeline → [200 Hz stage every 5th tick] → blending → admittance → safety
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

use crate::admittance::{Admittance, AdmittanceConfig};
use crate::blend::{BlendConfig, BlendInput, Blender};
use crate::config::{positive, ConfigError};
use crate::force::{yaw_quaternion, ForceConfig, ForceFault, ForcePipeline, SampleOutcome};
use crate::forest::{LittleEndian, Model};
use crate::kinematics::Kinematics;
use crate::reason::Reason;
use crate::regulator::{Regulator, RegulatorConfig};
use crate::safety::{SafetyConfig, SafetyInput, SafetyLimiter, SafetyTrip};

use crate::trust::{
    HandoverAssessment, HandoverConfig, HandoverEpisode, HandoverTrust, TrustConfig, TrustStage,
};

use crate::setpoint::Setpoint;
use crate::trajectory::{TrajectoryConfig, TrajectorySource};
use crate::{TaskVector, AXES, SLOW_DIVIDER, TICK_PERIOD_NS, TICK_PERIOD_S};
use heapless::Vec;
use tandem_hal::msg::{
    HostMessage, KernelState, Mode, OperatorCode, PlanTarget, PlannerMessage, Telemetry,
    VisionSummary, MAX_PLAN_CONSTRAINTS, MAX_TARGETS, MAX_TELEMETRY_JOINTS, TELEMETRY_VERSION,
};
use tandem_hal::{
    Clock, DriveRequest, DriveState, Error as _, ErrorKind, ForceTorqueSensor, Hal, HostLink,
    Instant, JointBus, JointCommand, JointFeedback,
};

/// Host messages handled per tick at most (the rest wait for the next tick).
pub const MAX_HOST_MESSAGES_PER_TICK: usize = 8;

/// Vision summaries queued for the next 200 Hz stage at most (older ones
/// beyond this are dropped and show up as a sequence gap, i.e. a null).
pub const MAX_PENDING_VISION: usize = 4;

/// Timing supervision.
#[derive(Debug, Clone, Copy, PartialEq)]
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
    /// The co-carry trust stage (SPEC §7): validation, model, gate, assist.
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
        }
    }
}

/// Counters of everything that went wrong but did not (yet) stop the kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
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
    /// Host messages rejected.
    pub host_rejects: u32,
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
    targets: Vec<PlanTarget, MAX_TARGETS>,
    target_index: Option<usize>,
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
}

/// The learned follower (seed 004): a forest maps the wrench to a velocity,
/// a PI regulator with gross/fine gains tracks it.
struct ForestFollower {
    model: Model<'static, LittleEndian>,
    regulator: Regulator,
    rejects: u32,
}

impl ForestFollower {
    /// The follow velocity: the forest's prediction from the processed 6-D
    /// wrench (forces and τ_z in the world frame), tracked by the PI
    /// regulator whose gains switch at the XY distance to the setpoint.
    fn velocity(
        &mut self,
        force: Option<&crate::force::ForceOutput>,
        setpoint: Option<&Setpoint>,
        x_c: &TaskVector,
        v_c: &TaskVector,
    ) -> TaskVector {
        let wrench = match force {
            Some(o) if o.tared => [
                o.task[0],
                o.task[1],
                o.task[2],
                o.wrench.torque[0],
                o.wrench.torque[1],
                o.task[3],
            ],
            _ => [0.0; 6],
        };
        let xy = setpoint.map_or(f64::MAX, |s| {
            let (dx, dy) = (s.position[0] - x_c[0], s.position[1] - x_c[1]);
            libm::sqrt(dx * dx + dy * dy)
        });
        let predicted = match self.model.predict(&wrench) {
            Ok(v) => v,
            Err(_) => {
                self.rejects = self.rejects.saturating_add(1);
                return [0.0; AXES];
            }
        };
        match self
            .regulator
            .update(&predicted, &[v_c[0], v_c[1], v_c[2]], xy, TICK_PERIOD_S)
        {
            Ok(u) => [u[0], u[1], u[2], 0.0],
            Err(_) => [0.0; AXES],
        }
    }
}

fn norm3(v: &TaskVector) -> f64 {
    libm::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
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
            targets: Vec::new(),
            target_index: None,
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
        })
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

    /// The measured task pose.
    pub fn measured_pose(&self) -> TaskVector {
        self.x_meas
    }

    fn transition(&mut self, to: KernelState, reason: Reason) {
        let from = self.state;
        if from == to {
            return;
        }
        if to == KernelState::Fault {
            self.fault_reason = reason;
            log::warn!("tandem: {} -> fault: {}", from.name(), reason.name());
        } else {
            if from == KernelState::Fault {
                self.fault_reason = Reason::None;
            }
            log::info!(
                "tandem: {} -> {} ({})",
                from.name(),
                to.name(),
                reason.name()
            );
        }
        if to == KernelState::Active {
            let (x, v, _) = self.safety.state();
            self.admittance.set_state(x, v);
        }
        if matches!(
            to,
            KernelState::Hold | KernelState::Fault | KernelState::Ready
        ) {
            self.blender.target_reached();
        }
        self.state = to;
        self.last_transition = Transition {
            tick: self.counters.ticks,
            from,
            to,
            reason,
        };
    }

    fn fault(&mut self, reason: Reason) {
        if self.state != KernelState::Fault {
            self.transition(KernelState::Fault, reason);
        }
    }

    /// Apply an operator command (the same as one arriving over the host link).
    /// Returns false if it does not apply in the current state.
    pub fn operator(&mut self, code: OperatorCode, mode: Option<Mode>) -> bool {
        match (code, self.state) {
            (OperatorCode::Enable, KernelState::Ready) => {
                self.transition(KernelState::Active, Reason::OperatorEnable);
                true
            }
            (OperatorCode::Enable, KernelState::Taring | KernelState::Init) => {
                self.pending_enable = true;
                true
            }
            (OperatorCode::Hold, KernelState::Active) => {
                self.transition(KernelState::Hold, Reason::OperatorHold);
                true
            }
            (OperatorCode::Resume, KernelState::Hold) => {
                self.transition(KernelState::Active, Reason::OperatorResume);
                true
            }
            (OperatorCode::Disable, KernelState::Active | KernelState::Hold) => {
                self.transition(KernelState::Ready, Reason::OperatorDisable);
                true
            }
            (OperatorCode::Reset, KernelState::Fault) => {
                self.reset_after_fault();
                true
            }
            (OperatorCode::SetMode, _) => match mode {
                Some(m) => {
                    self.set_mode(m);
                    true
                }
                None => false,
            },
            _ => false,
        }
    }

    fn reset_after_fault(&mut self) {
        self.seen = [false; J];
        self.misses = [0; J];
        self.startup_ticks = 0;
        self.bus_error_run = 0;
        self.overrun_run = 0;
        self.fault_reset_left = self.cfg.bus.fault_reset_ticks;
        self.blender.reset_gain();
        // After a protective stop nothing earned before it is trusted: the
        // trust history is cleared and the gate closes; the learned
        // follower's integrator restarts.
        self.trust.reset();
        if let Some(ff) = self.forest.as_mut() {
            ff.regulator.reset();
        }
        self.force.start_tare();
        self.transition(KernelState::Taring, Reason::OperatorReset);
    }

    /// Replace the target list (as a planner message would). Non-finite or
    /// too many targets are refused.
    pub fn set_targets(&mut self, targets: &[PlanTarget]) -> bool {
        if targets.len() > MAX_TARGETS
            || !targets.iter().all(|t| {
                t.position
                    .iter()
                    .chain([t.relevance].iter())
                    .all(|v| v.is_finite())
            })
        {
            return false;
        }
        self.targets.clear();
        for t in targets {
            if self.targets.push(*t).is_err() {
                return false;
            }
        }
        self.target_index = None;
        self.select_next_target(None);
        true
    }

    fn select_next_target(&mut self, after: Option<usize>) {
        let start = after.map(|i| i + 1).unwrap_or(0);
        let next = self
            .targets
            .iter()
            .enumerate()
            .skip(start)
            .find(|(_, t)| t.enabled != 0)
            .map(|(i, _)| i);
        self.target_index = next;
        match next.and_then(|i| self.targets.get(i)) {
            Some(t) => {
                let p = t.position;
                let from = self.commanded_setpoint();
                if self.guided_waiting() {
                    // Guided waits for the partner to select the move: x_d
                    // holds where the robot is until the guidance is taken
                    // up (then `restart_target_trajectory`).
                    self.hold.clear();
                    self.hold.set_target(from.position, &from);
                } else {
                    self.hold.set_target(p, &from);
                }
            }
            None => self.hold.clear(),
        }
    }

    fn guided_waiting(&self) -> bool {
        self.blender.mode() == Mode::Guided
            && self.blender.guided_phase() == crate::blend::GuidedPhase::Waiting
    }

    /// Change the interaction mode; an active target's x_d follows: toward
    /// the target (passive, proactive) or holding where the robot is
    /// (guided, which then waits for guidance).
    fn set_mode(&mut self, mode: Mode) {
        if mode == self.blender.mode() {
            return;
        }
        self.blender.set_mode(mode);
        if self.target_index.is_none() {
            return;
        }
        if self.guided_waiting() {
            let from = self.commanded_setpoint();
            self.hold.clear();
            self.hold.set_target(from.position, &from);
        } else {
            self.restart_target_trajectory();
        }
    }

    /// Plan the move to the active target afresh from the commanded state
    /// (a planner's constraint set, which has no target index, is kept).
    fn restart_target_trajectory(&mut self) {
        let Some(p) = self
            .target_index
            .and_then(|i| self.targets.get(i))
            .map(|t| t.position)
        else {
            return;
        };
        let from = self.commanded_setpoint();
        self.hold.clear();
        self.hold.set_target(p, &from);
    }

    fn handle_plan(&mut self, plan: &PlannerMessage) -> bool {
        let n_c = plan.n_constraints as usize;
        let n_t = plan.n_targets as usize;
        if n_c > MAX_PLAN_CONSTRAINTS || n_t > MAX_TARGETS {
            return false;
        }
        let mode = match plan.mode {
            255 => None,
            c => match Mode::from_code(c) {
                Some(m) => Some(m),
                None => return false,
            },
        };
        if let Some(seq) = self.last_plan_sequence {
            if plan.sequence == seq {
                return false; // duplicate
            }
        }
        if n_t > 0 {
            let Some(ts) = plan.targets.get(..n_t) else {
                return false;
            };
            if !self.set_targets(ts) {
                return false;
            }
        }
        if n_c > 0 {
            // The constraint set goes to the trajectory generator (applied at
            // the next 200 Hz step; invalid plans are refused and counted).
            let from = self.commanded_setpoint();
            match self.hold.set_plan_message(plan, &from) {
                Ok(_) => {}
                Err(e) => {
                    log::warn!("tandem: plan rejected: {e}");
                    return false;
                }
            }
            self.target_index = None;
        }
        if let Some(m) = mode {
            self.set_mode(m);
        }
        self.last_plan_sequence = Some(plan.sequence);
        true
    }

    fn handle_message(&mut self, msg: &HostMessage) {
        let ok = match msg {
            HostMessage::Operator(cmd) => match OperatorCode::from_code(cmd.code) {
                Some(code) => {
                    let mode = Mode::from_code(cmd.mode);
                    if code == OperatorCode::SetMode && mode.is_none() {
                        false
                    } else {
                        self.operator(code, mode);
                        true
                    }
                }
                None => false,
            },
            HostMessage::Plan(plan) => self.handle_plan(plan),
            HostMessage::Vision(v) => {
                // Every summary goes to the trust stage, which validates and
                // counts it by reason; a full queue drops the oldest.
                let now = self.last_start.unwrap_or_default();
                if self.pending_vision.is_full() && !self.pending_vision.is_empty() {
                    self.pending_vision.remove(0);
                }
                let _ = self.pending_vision.push((*v, now));
                if v.mean_flow.iter().all(|f| f.is_finite())
                    && v.mean_direction.is_finite()
                    && v.coherence.is_finite()
                {
                    self.last_vision = Some(*v);
                    true
                } else {
                    false
                }
            }
            HostMessage::Handover(c) => {
                let a = self.handover.update(c);
                self.handover_episode.step(&a);
                self.handover_last = Some(a);
                a.rejected.is_none()
            }
        };
        if !ok {
            self.counters.host_rejects = self.counters.host_rejects.saturating_add(1);
        }
    }

    fn bus_error(&mut self, kind: ErrorKind) {
        self.counters.bus_errors = self.counters.bus_errors.saturating_add(1);
        self.bus_error_run = self.bus_error_run.saturating_add(1);
        let reason = match kind {
            ErrorKind::Disconnected => Some(Reason::HeartbeatLost),
            ErrorKind::Device => Some(Reason::DriveFault),
            ErrorKind::Timeout => Some(Reason::FeedbackTimeout),
            _ => None,
        };
        if let Some(r) = reason {
            self.fault(r);
        } else if self.bus_error_run >= self.cfg.bus.max_consecutive_errors {
            self.fault(Reason::BusError);
        }
    }

    /// Check this cycle's joint feedback: deadlines, drive faults; update x_meas.
    fn supervise_joints(&mut self) {
        let mut all_seen = true;
        let mut timed_out = false;
        let mut drive_fault = false;
        for ((fb, seen), miss) in self
            .feedback
            .iter()
            .zip(self.seen.iter_mut())
            .zip(self.misses.iter_mut())
        {
            if fb.fresh {
                *seen = true;
                *miss = 0;
            } else if *seen {
                *miss = miss.saturating_add(1);
                self.counters.feedback_misses = self.counters.feedback_misses.saturating_add(1);
                if *miss >= self.cfg.bus.feedback_misses {
                    timed_out = true;
                }
            }
            all_seen &= *seen;
            if *seen
                && matches!(
                    fb.drive,
                    DriveState::Fault | DriveState::FaultReactionActive
                )
            {
                drive_fault = true;
            }
        }
        if !all_seen {
            self.startup_ticks = self.startup_ticks.saturating_add(1);
            if self.startup_ticks > self.cfg.bus.startup_ticks {
                timed_out = true;
            }
        }
        if timed_out {
            self.fault(Reason::FeedbackTimeout);
        }
        if drive_fault && self.fault_reset_left == 0 {
            self.fault(Reason::DriveFault);
        }
        if all_seen {
            let mut q = [0.0; J];
            for (qi, fb) in q.iter_mut().zip(self.feedback.iter()) {
                *qi = fb.position;
            }
            match self.kin.forward(&q) {
                Ok(x) => self.x_meas = x,
                Err(_) => self.fault(Reason::Kinematics),
            }
        }
    }

    /// The commanded state as a setpoint (where an idle trajectory starts).
    fn commanded_setpoint(&self) -> Setpoint {
        let (x, v, a) = self.safety.state();
        Setpoint {
            position: x,
            velocity: v,
            acceleration: a,
        }
    }

    fn joints_ready(&self) -> bool {
        self.seen.iter().all(|s| *s)
    }

    /// The trust part of the 200 Hz stage: run trust on the vision
    /// summaries that arrived since the last stage, check staleness, and
    /// (with `trust_gating`) move between Active and Hold with the gate.
    fn trust_stage(&mut self) {
        for (v, at) in self.pending_vision.iter() {
            self.trust.on_vision(v, *at);
        }
        self.pending_vision.clear();
        let now = self.last_start.unwrap_or_default();
        let _ = self.trust.poll(now);
        if !self.cfg.trust_gating {
            return;
        }
        let gate = self.trust.gate();
        match self.state {
            KernelState::Active if !gate.is_open() && gate.holding() => {
                self.transition(KernelState::Hold, Reason::GateClosed);
            }
            KernelState::Hold
                if gate.is_open() && self.last_transition.reason == Reason::GateClosed =>
            {
                self.transition(KernelState::Active, Reason::GateOpened);
            }
            _ => {}
        }
    }

    /// The 200 Hz stage: trust, then target progress (trajectory hook in here).
    fn slow_stage(&mut self) {
        self.trust_stage();
        if self.state != KernelState::Active {
            return;
        }
        if let Some(r) = self.hold.step() {
            if let crate::trajectory::PlanEvent::Rejected(e)
            | crate::trajectory::PlanEvent::Dropped(e) = r.plan
            {
                log::warn!("tandem: trajectory plan not applied: {e}");
            }
        }
        // The goal is the active target (x_d may be holding where the robot
        // waits in guided mode), else the end of a planner's constraint set.
        let target = self
            .target_index
            .and_then(|i| self.targets.get(i))
            .map(|t| t.position);
        let Some(goal) = target.or_else(|| self.hold.target()) else {
            return;
        };
        let (x, v, _) = self.safety.state();
        let mut d = [0.0; AXES];
        for ((di, a), b) in d.iter_mut().zip(goal.iter()).zip(x.iter()) {
            *di = a - b;
        }
        if norm3(&d) < self.cfg.reach_tolerance
            && norm3(&v) < self.cfg.reach_speed
            && self.blender.autonomy_gain() > 0.5
        {
            self.blender.target_reached();
            if let Some(i) = self.target_index {
                self.select_next_target(Some(i));
            }
        }
    }

    /// One 1 kHz tick.
    pub fn tick<H: Hal>(&mut self, hal: &mut H) -> TickReport {
        let parts = hal.parts();
        let (clock, sensor, joints, host) = (parts.clock, parts.sensor, parts.joints, parts.host);

        // ---- read -----------------------------------------------------------
        let start = match clock.now() {
            Ok(t) => t,
            Err(_) => {
                self.fault(Reason::ClockError);
                self.last_start
                    .map(|t| t.saturating_add(tandem_hal::Duration(TICK_PERIOD_NS)))
                    .unwrap_or_default()
            }
        };
        if let Some(prev) = self.last_start {
            match start.checked_since(prev) {
                Some(dt) => {
                    let dt = dt.as_nanos();
                    if dt > TICK_PERIOD_NS + self.cfg.timing.late_tolerance_ns {
                        self.counters.late_ticks = self.counters.late_ticks.saturating_add(1);
                        let missed = (dt + TICK_PERIOD_NS / 2) / TICK_PERIOD_NS;
                        let missed = missed.saturating_sub(1);
                        self.counters.missed_ticks = self
                            .counters
                            .missed_ticks
                            .saturating_add(u32::try_from(missed).unwrap_or(u32::MAX));
                    }
                }
                None => self.fault(Reason::ClockError),
            }
        }
        self.last_start = Some(start);
        let tick = self.counters.ticks;
        self.counters.ticks = tick.wrapping_add(1);

        for fb in self.feedback.iter_mut() {
            fb.fresh = false;
        }
        match joints.read(&mut self.feedback) {
            Ok(()) => self.bus_error_run = 0,
            Err(e) => self.bus_error(e.kind()),
        }
        self.supervise_joints();

        let sample = match sensor.read() {
            Ok(s) => s,
            Err(_) => {
                self.fault(Reason::SensorError);
                None
            }
        };
        let orientation = yaw_quaternion(self.x_meas[3]);
        let force = match self.force.process(sample.as_ref(), &orientation) {
            Ok(o) => Some(o),
            Err(f) => {
                self.fault(match f {
                    ForceFault::ConsecutiveRejects => Reason::SensorRejects,
                    ForceFault::Timeout => Reason::SensorTimeout,
                    ForceFault::TareUnstable => Reason::TareUnstable,
                });
                None
            }
        };
        if let Some(o) = &force {
            if matches!(o.outcome, SampleOutcome::Rejected(_)) {
                self.counters.sensor_rejects = self.counters.sensor_rejects.saturating_add(1);
            }
        }
        let f_h: TaskVector = match (&force, self.state) {
            (Some(o), _) if o.tared => o.task,
            _ => [0.0; AXES],
        };

        for _ in 0..MAX_HOST_MESSAGES_PER_TICK {
            match host.poll() {
                Ok(Some(msg)) => self.handle_message(&msg),
                Ok(None) => break,
                Err(_) => {
                    self.counters.host_rejects = self.counters.host_rejects.saturating_add(1);
                    break;
                }
            }
        }

        // ---- lifecycle --------------------------------------------------------
        match self.state {
            KernelState::Init if self.joints_ready() => {
                self.safety.reset(&self.x_meas);
                self.admittance.set_state(self.x_meas, [0.0; AXES]);
                self.force.start_tare();
                self.transition(KernelState::Taring, Reason::Startup);
            }
            KernelState::Taring if self.force.is_tared() => {
                self.transition(KernelState::Ready, Reason::TareComplete);
            }
            KernelState::Ready => {
                if self.pending_enable {
                    self.pending_enable = false;
                    self.transition(KernelState::Active, Reason::OperatorEnable);
                } else if self.cfg.auto_enable {
                    self.transition(KernelState::Active, Reason::AutoEnable);
                }
            }
            _ => {}
        }
        if self.fault_reset_left > 0 {
            self.fault_reset_left -= 1;
        }

        // ---- update ----------------------------------------------------------
        let slow = tick % u64::from(SLOW_DIVIDER) == 0;
        if slow {
            self.slow_stage();
        }
        let active = self.state == KernelState::Active;
        let (x_c, v_c, _) = self.safety.state();
        // 1 kHz sample of the trajectory, (tick mod 5) ms after its last step
        let phase_dt = (tick % u64::from(SLOW_DIVIDER)) as f64 * TICK_PERIOD_S;
        let sp: Option<Setpoint> = if active {
            self.hold.sample(phase_dt)
        } else {
            None
        };
        let mut blend = self.blender.step(&BlendInput {
            position: &x_c,
            velocity: &v_c,
            setpoint: sp.as_ref(),
            human_force: &f_h,
        });
        if blend.engaged {
            // Guided mode took up the human's guidance: the target is
            // selected now, so its trajectory starts from where the robot is
            // and did not run ahead while the robot waited (seed 003, low
            // level control); f_a of this tick is against the new x_d.
            self.restart_target_trajectory();
            let sp = self.hold.sample(phase_dt);
            blend = self.blender.recompute(
                &BlendInput {
                    position: &x_c,
                    velocity: &v_c,
                    setpoint: sp.as_ref(),
                    human_force: &f_h,
                },
                &blend,
            );
        }
        let follow_gain = self.trust.step();
        let desired = if active {
            self.admittance.set_state(x_c, v_c);
            let v = match self.forest.as_mut() {
                None => self.admittance.step(&blend.total_force).velocity,
                Some(ff) => ff.velocity(force.as_ref(), sp.as_ref(), &x_c, &v_c),
            };
            if self.cfg.trust_gating {
                // SPEC §7: the gate's jerk-limited follower gain scales the
                // follow signal (the admittance output, or the calibrated
                // flow velocity in vision-only work).
                self.trust.follow(&v)
            } else {
                v
            }
        } else {
            [0.0; AXES]
        };
        let out = self.safety.step(&SafetyInput {
            desired_velocity: desired,
            human_force: f_h,
            stop: !active,
        });
        if let Some(trip) = out.trip {
            self.fault(match trip {
                SafetyTrip::Force | SafetyTrip::Torque => Reason::ForceLimit,
            });
        }
        if self.joints_ready() && self.state != KernelState::Init {
            let mut e = [0.0; AXES];
            for ((ei, a), b) in e
                .iter_mut()
                .zip(out.position.iter())
                .zip(self.x_meas.iter())
            {
                *ei = a - b;
            }
            if norm3(&e) > self.cfg.bus.max_following_error {
                self.fault(Reason::FollowingError);
            }
        }

        // ---- write -----------------------------------------------------------
        let mut cmds = [JointCommand::default(); J];
        let ik = self
            .kin
            .inverse(&out.position)
            .and_then(|q| Ok((q, self.kin.inverse_velocity(&out.position, &out.velocity)?)));
        match ik {
            Ok((q, qd)) if q.iter().chain(qd.iter()).all(|v| v.is_finite()) => {
                self.q_cmd = q;
                for ((c, q), qd) in cmds.iter_mut().zip(q.iter()).zip(qd.iter()) {
                    c.position = *q;
                    c.velocity = *qd;
                }
            }
            Ok(_) => {
                self.fault(Reason::NonFinite);
                for (c, q) in cmds.iter_mut().zip(self.q_cmd.iter()) {
                    c.position = *q;
                }
            }
            Err(_) => {
                self.fault(Reason::Kinematics);
                for (c, q) in cmds.iter_mut().zip(self.q_cmd.iter()) {
                    c.position = *q;
                }
            }
        }
        let request = if self.fault_reset_left > 0 {
            DriveRequest::FaultReset
        } else if self.state == KernelState::Fault
            && matches!(
                self.fault_reason,
                Reason::DriveFault
                    | Reason::HeartbeatLost
                    | Reason::BusError
                    | Reason::FeedbackTimeout
                    | Reason::FollowingError
            )
        {
            DriveRequest::QuickStop
        } else {
            DriveRequest::EnableOperation
        };
        for c in cmds.iter_mut() {
            c.request = request;
        }
        if !self.joints_ready() {
            // No known pose yet: command what the drives report.
            for (c, fb) in cmds.iter_mut().zip(self.feedback.iter()) {
                c.position = fb.position;
                c.velocity = 0.0;
            }
        }
        match joints.write(&cmds) {
            Ok(()) => {}
            Err(e) => self.bus_error(e.kind()),
        }

        let exec = clock
            .now()
            .ok()
            .and_then(|t| t.checked_since(start))
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        if exec > self.cfg.timing.budget_ns {
            self.counters.overruns = self.counters.overruns.saturating_add(1);
            self.overrun_run = self.overrun_run.saturating_add(1);
            let k = self.cfg.timing.max_consecutive_overruns;
            if k > 0 && self.overrun_run >= k {
                self.fault(Reason::Overrun);
            }
        } else {
            self.overrun_run = 0;
        }
        self.exec_max_ns = self.exec_max_ns.max(exec);

        // ---- telemetry ---------------------------------------------------------
        let raw = self.force.last_raw().to_array();
        let (_, _, a_c) = self.safety.state();
        let t = &mut self.telemetry;
        t.version = TELEMETRY_VERSION;
        t.last_reason = self.last_transition.reason.code();
        t.fault_reason = self.fault_reason.code();
        t.state = self.state as u8;
        t.mode = self.blender.mode() as u8;
        t.safety_flags = out.flags;
        t.tick = tick;
        t.stamp = start;
        t.wrench_raw = raw;
        t.human_force = f_h;
        t.autonomous_force = blend.autonomous_force;
        t.x_cmd = out.position;
        t.v_cmd = out.velocity;
        t.a_cmd = a_c;
        t.x_meas = self.x_meas;
        let spd = self
            .hold
            .sample(phase_dt)
            .unwrap_or(Setpoint::at_rest(out.position));
        t.x_des = spd.position;
        t.v_des = spd.velocity;
        t.q_cmd = [0.0; MAX_TELEMETRY_JOINTS];
        for (d, s) in t.q_cmd.iter_mut().zip(cmds.iter()) {
            *d = s.position;
        }
        t.n_joints = J as u8;
        t.autonomy_gain = blend.autonomy_gain;
        t.target = self
            .target_index
            .and_then(|i| i16::try_from(i).ok())
            .unwrap_or(-1);
        t.exec_ns = u32::try_from(exec).unwrap_or(u32::MAX);
        t.exec_max_ns = u32::try_from(self.exec_max_ns).unwrap_or(u32::MAX);
        t.overruns = self.counters.overruns;
        t.late_ticks = self.counters.late_ticks;
        t.missed_ticks = self.counters.missed_ticks;
        t.sensor_rejects = self.counters.sensor_rejects;
        t.host_rejects = self.counters.host_rejects;
        t.bus_errors = self.counters.bus_errors;
        self.trust.write_telemetry(t);
        if !self.cfg.trust_gating {
            t.follow_gain = 1.0;
        } else {
            t.follow_gain = follow_gain;
        }
        t.handover_level = self.handover_last.map(|a| a.level.code()).unwrap_or(0);
        t.handover_decision = self.handover_last.map(|a| a.decision.code()).unwrap_or(0);
        t.handover_tau = self.handover_last.map(|a| a.tau).unwrap_or(0.0);
        t.handover_state = self.handover_episode.state().index();
        if tick % u64::from(self.cfg.telemetry_every) == 0 && host.publish(&self.telemetry).is_err()
        {
            self.counters.telemetry_drops = self.counters.telemetry_drops.saturating_add(1);
        }

        TickReport {
            state: self.state,
            slow_stage: slow,
            safety_flags: out.flags,
            exec_ns: exec,
        }
    }
}
