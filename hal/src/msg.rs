//! Messages that cross the host link.
//!
//! Every type here is `#[repr(C)]`, fixed size, and made of integers and
//! floats only, so it can be transferred zero-copy between processes.
//! Enumerations travel as raw codes (`u8`/`u16`) and are decoded with checked
//! conversions (`from_code`), never transmuted. Validation of the values
//! (finite, in range, ordered) happens at the receiving host link and again in
//! the kernel module that consumes them.

use crate::time::Instant;
use crate::AXES;

/// Capacity of one planner constraint set in plan layouts 1 and 3 (and of the
/// kernel's task-space generator).
pub const MAX_PLAN_CONSTRAINTS: usize = 8;
/// Capacity of [`PlannerMessage::constraints`]: the constraints of one
/// plan in layout 2 at most.
pub const PLAN_CAPACITY: usize = 16;
/// DoFs one [`PlanConstraint`] carries at most (layout 2's DoF count).
pub const MAX_PLAN_DOFS: usize = 8;
/// Plan layout codes of [`PlannerMessage::layout`].
pub mod plan_layout {
    /// The task-space plan: DoFs `[x, y, z, yaw]` (the first 4 entries of
    /// each constraint, the rest free and zero), at most
    /// [`MAX_PLAN_CONSTRAINTS`](super::MAX_PLAN_CONSTRAINTS) constraints,
    /// `n_dofs` zero.
    pub const TASK: u8 = 1;
    /// A plan of `n_dofs` ∈ 1..=[`MAX_PLAN_DOFS`](super::MAX_PLAN_DOFS)
    /// DoFs (entries beyond free and zero), at most
    /// [`PLAN_CAPACITY`](super::PLAN_CAPACITY) constraints. With `n_dofs`
    /// equal to the task space's 4 axes and at most 8 constraints it is a
    /// task-space plan; with more DoFs it is an object-task plan (the
    /// object-centred task space of design §11).
    pub const DOFS: u8 = 2;
    /// An orientation plan for a serial arm's flange (the kernel's
    /// orientation stage, design §14): the
    /// [`ORIENTATION_PLAN_DOFS`](super::ORIENTATION_PLAN_DOFS) = 3 DoFs
    /// `φ = [φx, φy, φz]` (entries 0, 1, 2; the rest free and zero), the
    /// rotation vector (rad; velocities rad/s, accelerations rad/s²) of the
    /// desired flange orientation relative to the *reference orientation*
    /// `q_ref`, **in the world frame**: `q_d = exp(φ) ⊗ q_ref`. `q_ref` is
    /// the commanded flange orientation when the kernel last entered Active
    /// (the enable; a resume from Hold keeps it), so `φ = 0` is where the
    /// flange was then. `n_dofs` must be 3, at most
    /// [`MAX_PLAN_CONSTRAINTS`](super::MAX_PLAN_CONSTRAINTS) constraints;
    /// kinds, times and values as in layout 2. A kernel without its
    /// orientation stage (the gantry, or `orientation.enabled = false`)
    /// refuses the plan.
    pub const ORIENTATION: u8 = 3;
}
/// DoFs of a plan in [`plan_layout::ORIENTATION`]: the rotation vector's
/// three components.
pub const ORIENTATION_PLAN_DOFS: usize = 3;
/// Capacity of one planner target list.
pub const MAX_TARGETS: usize = 8;
/// Joints carried in telemetry.
pub const MAX_TELEMETRY_JOINTS: usize = 8;
/// Version of the telemetry layout; bumped on every change.
pub const TELEMETRY_VERSION: u16 = 4;
/// Inbound host-link channels counted in [`Telemetry::link`], in this
/// order: operator, planner, hand-over cues, vision, behaviours.
pub const HOST_CHANNELS: usize = 5;
/// Host-link rejection reasons counted in [`Telemetry::link_rejects`] (the
/// Linux host link's `RejectReason` order; it checks the count at compile
/// time).
pub const LINK_REJECT_REASONS: usize = 11;
/// Kernel vision rejection reasons counted in [`Telemetry::vision_rejects`]
/// (the kernel's `VisionReject` codes; it checks the count at compile time).
pub const VISION_REJECT_REASONS: usize = 14;

/// Counters of one inbound host-link channel, as telemetry carries them.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C)]
pub struct ChannelCounters {
    /// Messages delivered to the kernel.
    pub accepted: u32,
    /// Messages rejected (every reason).
    pub rejected: u32,
    /// Messages lost according to the publisher's sequence numbers.
    pub lost: u32,
    /// Messages rejected because they arrived older than the allowed age
    /// (also counted in `rejected`).
    pub late: u32,
}

/// Interaction mode of the shared-force blending (design §5, seed 003).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
#[repr(u8)]
pub enum Mode {
    /// g_a = 0: the robot only follows the human.
    #[default]
    Passive = 0,
    /// The robot assists toward a target selected by human guidance, then
    /// waits for guidance again.
    Guided = 1,
    /// The robot moves on to the next enabled target by itself.
    Proactive = 2,
}

impl Mode {
    /// Decode a raw code.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Mode::Passive),
            1 => Some(Mode::Guided),
            2 => Some(Mode::Proactive),
            _ => None,
        }
    }
    /// A short, stable name.
    pub const fn name(self) -> &'static str {
        match self {
            Mode::Passive => "passive",
            Mode::Guided => "guided",
            Mode::Proactive => "proactive",
        }
    }
}

/// The kernel's lifecycle state (design §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum KernelState {
    /// Constructed, not yet ticked.
    #[default]
    Init = 0,
    /// Estimating the force/torque sensor bias; the robot holds.
    Taring = 1,
    /// Tared and holding; waits for an enable command.
    Ready = 2,
    /// Following the human and the plan.
    Active = 3,
    /// Holding position (operator request or closed trust gate); the force
    /// limits still apply.
    Hold = 4,
    /// Protective stop: decelerate to rest and hold; leaving needs a reset.
    Fault = 5,
}

impl KernelState {
    /// Decode a raw code.
    pub const fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            0 => KernelState::Init,
            1 => KernelState::Taring,
            2 => KernelState::Ready,
            3 => KernelState::Active,
            4 => KernelState::Hold,
            5 => KernelState::Fault,
            _ => return None,
        })
    }
    /// A short, stable name.
    pub const fn name(self) -> &'static str {
        match self {
            KernelState::Init => "init",
            KernelState::Taring => "taring",
            KernelState::Ready => "ready",
            KernelState::Active => "active",
            KernelState::Hold => "hold",
            KernelState::Fault => "fault",
        }
    }
}

/// Operator / supervisor command codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
#[repr(u8)]
pub enum OperatorCode {
    /// Ready → Active.
    Enable = 0,
    /// Active → Hold.
    Hold = 1,
    /// Hold → Active.
    Resume = 2,
    /// Fault → Taring (re-tare, then Ready).
    Reset = 3,
    /// Change the interaction mode.
    SetMode = 4,
    /// Any state except Fault → Ready (stop following, hold).
    Disable = 5,
}

impl OperatorCode {
    /// Decode a raw code.
    pub const fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            0 => OperatorCode::Enable,
            1 => OperatorCode::Hold,
            2 => OperatorCode::Resume,
            3 => OperatorCode::Reset,
            4 => OperatorCode::SetMode,
            5 => OperatorCode::Disable,
            _ => return None,
        })
    }
}

/// A command from the operator or supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct OperatorCommand {
    /// Sequence number (monotonic per publisher).
    pub sequence: u32,
    /// [`OperatorCode`] as a raw code.
    pub code: u8,
    /// [`Mode`] as a raw code, for [`OperatorCode::SetMode`].
    pub mode: u8,
    /// Padding, zero.
    pub reserved: [u8; 2],
}

/// The vision node's summary of the tracked points for one camera frame
/// (seed 000 §III: Lucas–Kanade flow of points on the carried object).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct VisionSummary {
    /// Capture time of the frame, on the kernel's clock.
    pub stamp: Instant,
    /// Frame sequence number, incremented by one per frame.
    pub sequence: u32,
    /// Points tracked in this frame.
    pub tracked: u32,
    /// Points kept after outlier rejection (≤ `tracked`).
    pub inliers: u32,
    /// 1 when the tracker judges the human to be moving, else 0.
    pub moving: u8,
    /// Padding, zero.
    pub reserved: [u8; 3],
    /// Mean flow velocity `[u, v]` of the inliers in image coordinates, px/s.
    pub mean_flow: [f64; 2],
    /// Circular mean direction Ō of the inlier flow, `atan2(ΣV_y, ΣV_x)`,
    /// in (−π, π].
    pub mean_direction: f64,
    /// Mean resultant length of the inlier flow directions, in [0, 1]
    /// (1: all points move the same way).
    pub coherence: f64,
}

/// Hand-over cues for one observation (seed 001 Table I–II): the pose cues
/// C_i from the vision / wearable system and the normalised grip force z.
///
/// Each cue is 1 (true) or 0 (false); any other code is rejected by the
/// kernel. `force` is the observation z of seed 001 eq. 5, the grip force
/// normalised to [0, 1]; a value outside [0, 1] grades the trust "too low"
/// (design §7), a non-finite one is rejected.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct HandoverCues {
    /// Observation time, on the kernel's clock.
    pub stamp: Instant,
    /// Sequence number, incremented by one per observation.
    pub sequence: u32,
    /// C_is_holding_object: the human holds an object.
    pub is_holding_object: u8,
    /// C_arm_extended: the human's arm is extended toward the robot.
    pub arm_extended: u8,
    /// C_palm_downward: the human's palm faces downward.
    pub palm_downward: u8,
    /// C_held_at_end: the object is held at one end.
    pub held_at_end: u8,
    /// Normalised grip force z ∈ [0, 1].
    pub force: f64,
}

/// Constraint kind codes for [`PlanConstraint::kind`].
pub mod constraint_kind {
    /// This DoF is not constrained at this time.
    pub const FREE: u8 = 0;
    /// Position only.
    pub const PARTIAL: u8 = 1;
    /// Position, velocity and acceleration.
    pub const FULL: u8 = 2;
}

/// One constraint of a plan: a time and, per DoF, a kind and values (DoF
/// `d` is entry `d`; the plan's [`plan_layout`] says how many are used,
/// the entries beyond must be free and zero).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PlanConstraint {
    /// Time of the constraint in s, relative to the moment the kernel applies
    /// the plan (must be > 0 and strictly increasing within a plan).
    pub time: f64,
    /// Per DoF: [`constraint_kind`] code.
    pub kind: [u8; MAX_PLAN_DOFS],
    /// Per DoF: position.
    pub position: [f64; MAX_PLAN_DOFS],
    /// Per DoF: velocity (full constraints only).
    pub velocity: [f64; MAX_PLAN_DOFS],
    /// Per DoF: acceleration (full constraints only).
    pub acceleration: [f64; MAX_PLAN_DOFS],
}

impl PlanConstraint {
    /// A task-space constraint (plan layout 1): kinds and values of the 4
    /// axes `[x, y, z, yaw]`, the other DoFs free and zero.
    pub fn task(
        time: f64,
        kind: [u8; AXES],
        position: [f64; AXES],
        velocity: [f64; AXES],
        acceleration: [f64; AXES],
    ) -> Self {
        let mut c = PlanConstraint {
            time,
            ..PlanConstraint::default()
        };
        for (d, s) in c.kind.iter_mut().zip(kind) {
            *d = s;
        }
        for (d, s) in c.position.iter_mut().zip(position) {
            *d = s;
        }
        for (d, s) in c.velocity.iter_mut().zip(velocity) {
            *d = s;
        }
        for (d, s) in c.acceleration.iter_mut().zip(acceleration) {
            *d = s;
        }
        c
    }
}

/// A candidate target for target selection (seed 003 eq. 1–5).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PlanTarget {
    /// Target pose as a task vector `[x, y, z, yaw]`.
    pub position: [f64; AXES],
    /// Task-structure term t_i of the activation (seed 003 eq. 1).
    pub relevance: f64,
    /// Caller's identifier.
    pub id: u32,
    /// 1 when the target may be selected.
    pub enabled: u8,
    /// Padding, zero.
    pub reserved: [u8; 3],
}

/// Capacity of a [`BehaviourSet`]: the candidates in contention at once.
pub const MAX_BEHAVIOURS: usize = 8;
/// Version of the [`BehaviourSet`] layout; bumped on every change.
pub const BEHAVIOURS_VERSION: u16 = 1;

/// One enabled concrete behaviour of the working memory, with the target it
/// moves the arm to (seed 003, Executive System).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Behaviour {
    /// Target pose as a task vector `[x, y, z, yaw]`.
    pub target: [f64; AXES],
    /// Task-based influence t_i = Σ_{j≠i} w_{i,j} c_j (seed 003 eq. 1),
    /// what the working memory's other nodes contribute.
    pub task_influence: f64,
    /// The working-memory node's identifier (kept across sets: a behaviour
    /// with the same id and target keeps its intention state).
    pub id: u32,
    /// 1 when its preconditions hold, 0 when not (it cannot win).
    pub enabled: u8,
    /// 1 when it contends for the arm (eq. 2); 0 for behaviours that do
    /// not need it (they are reported, never selected).
    pub contends: u8,
    /// Padding, zero.
    pub reserved: [u8; 2],
}

/// The working memory's enabled behaviours, for the kernel's contention
/// (seed 003 eq. 1–5). Replaces the previous set.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct BehaviourSet {
    /// When the working memory sent it.
    pub stamp: Instant,
    /// Sequence number (monotonic per publisher).
    pub sequence: u32,
    /// Valid entries in `behaviours` (0: contention off, the planner's
    /// target list, if any, applies again).
    pub count: u8,
    /// [`Mode`] code, or 255 to keep the current mode.
    pub mode: u8,
    /// Padding, zero.
    pub reserved: [u8; 2],
    /// m_h ∈ [0, 1], the balance between human guidance and accessibility
    /// (eq. 3; m_a = 1 − m_h).
    pub human_weight: f64,
    /// The behaviours.
    pub behaviours: [Behaviour; MAX_BEHAVIOURS],
}

/// A planner result: optionally a new mode, a constraint set and a target list.
///
/// [`Default`] is an empty message in layout 1 ([`plan_layout::TASK`]),
/// every other field zero.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PlannerMessage {
    /// When the planner sent it.
    pub stamp: Instant,
    /// Sequence number (monotonic per publisher).
    pub sequence: u32,
    /// [`Mode`] code, or 255 to keep the current mode.
    pub mode: u8,
    /// Number of valid entries in `constraints` (0: keep the current plan).
    pub n_constraints: u8,
    /// Number of valid entries in `targets` (0: keep the current list).
    pub n_targets: u8,
    /// The constraint set's [`plan_layout`] code.
    pub layout: u8,
    /// DoFs of the constraint set in layout 2 (1..=[`MAX_PLAN_DOFS`]); 0 in
    /// layout 1; 3 in layout 3.
    pub n_dofs: u8,
    /// Padding, zero.
    pub reserved: [u8; 7],
    /// The constraint set.
    pub constraints: [PlanConstraint; PLAN_CAPACITY],
    /// The target list.
    pub targets: [PlanTarget; MAX_TARGETS],
}

impl Default for PlannerMessage {
    fn default() -> Self {
        PlannerMessage {
            stamp: Instant::default(),
            sequence: 0,
            mode: 0,
            n_constraints: 0,
            n_targets: 0,
            layout: plan_layout::TASK,
            n_dofs: 0,
            reserved: [0; 7],
            constraints: [PlanConstraint::default(); PLAN_CAPACITY],
            targets: [PlanTarget::default(); MAX_TARGETS],
        }
    }
}

impl PlannerMessage {
    /// DoFs of the constraint set: 4 (the task axes) in layout 1, `n_dofs`
    /// in layout 2, 3 in layout 3 (whatever `n_dofs` says: the receiver
    /// checks that it is 3), `None` for an unknown layout code.
    pub const fn dofs(&self) -> Option<usize> {
        match self.layout {
            plan_layout::TASK => Some(AXES),
            plan_layout::DOFS => Some(self.n_dofs as usize),
            plan_layout::ORIENTATION => Some(ORIENTATION_PLAN_DOFS),
            _ => None,
        }
    }
    /// Constraints the layout allows at most, `None` for an unknown code.
    pub const fn capacity(&self) -> Option<usize> {
        match self.layout {
            plan_layout::TASK => Some(MAX_PLAN_CONSTRAINTS),
            plan_layout::DOFS => Some(PLAN_CAPACITY),
            plan_layout::ORIENTATION => Some(MAX_PLAN_CONSTRAINTS),
            _ => None,
        }
    }
}

/// A message from the host side to the kernel.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum HostMessage {
    /// A vision summary.
    Vision(VisionSummary),
    /// A planner result.
    Plan(PlannerMessage),
    /// An operator command.
    Operator(OperatorCommand),
    /// Hand-over cues (seed 001).
    Handover(HandoverCues),
    /// The working memory's behaviours in contention (seed 003).
    Behaviours(BehaviourSet),
}

/// Safety-layer flags (in the spirit of libfranka's reflex flags). A flag is
/// set in the telemetry of every tick in which that limit acted.
pub mod safety_flag {
    /// The task-space velocity was clamped.
    pub const VELOCITY: u32 = 1 << 0;
    /// The task-space acceleration was clamped.
    pub const ACCELERATION: u32 = 1 << 1;
    /// The task-space jerk was clamped.
    pub const JERK: u32 = 1 << 2;
    /// The workspace box stopped the motion.
    pub const WORKSPACE: u32 = 1 << 3;
    /// The interaction force exceeded its limit (protective stop).
    pub const FORCE: u32 = 1 << 4;
    /// The mechanical power F·v exceeded its limit; velocity was scaled.
    pub const POWER: u32 = 1 << 5;
    /// A non-finite value was caught before the output.
    pub const NON_FINITE: u32 = 1 << 6;
    /// A jerk bound had to be violated to keep a harder limit (workspace or
    /// velocity) — reported, never silent.
    pub const JERK_OVERRIDDEN: u32 = 1 << 7;
}

/// The kernel's telemetry, published every tick (or decimated by the host link).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct Telemetry {
    /// [`TELEMETRY_VERSION`].
    pub version: u16,
    /// The reason code of the latest state transition (kernel `Reason` code).
    pub last_reason: u16,
    /// The reason code of the active fault, 0 when not in Fault.
    pub fault_reason: u16,
    /// [`KernelState`] code.
    pub state: u8,
    /// [`Mode`] code.
    pub mode: u8,
    /// Bitwise OR of [`safety_flag`]s that acted this tick.
    pub safety_flags: u32,
    /// Tick counter.
    pub tick: u64,
    /// Time at the start of the tick.
    pub stamp: Instant,
    /// Raw sensor wrench `[F, τ]` (sensor frame) of the newest sample; a
    /// non-finite component (a rejected sample) reads 0.
    pub wrench_raw: [f64; 6],
    /// Processed human force in task space `[F_x, F_y, F_z, τ_z]` (world frame).
    pub human_force: [f64; AXES],
    /// Autonomous force f_a.
    pub autonomous_force: [f64; AXES],
    /// Commanded task pose.
    pub x_cmd: [f64; AXES],
    /// Commanded task velocity.
    pub v_cmd: [f64; AXES],
    /// Commanded task acceleration.
    pub a_cmd: [f64; AXES],
    /// Measured task pose (forward kinematics of the joint feedback).
    pub x_meas: [f64; AXES],
    /// Desired pose x_d of the plan.
    pub x_des: [f64; AXES],
    /// Desired velocity ẋ_d of the plan.
    pub v_des: [f64; AXES],
    /// Joint position commands.
    pub q_cmd: [f64; MAX_TELEMETRY_JOINTS],
    /// Autonomy gain g_a ∈ [0, 1].
    pub autonomy_gain: f64,
    /// Follower gain (trust gate ramp) ∈ [0, 1].
    pub follow_gain: f64,
    /// Robot-trusting-human value T ∈ [0, 1).
    pub trust: f64,
    /// Index of the active target, −1 for none.
    pub target: i16,
    /// Trust direction weight w_d (0 or 1).
    pub trust_wd: u8,
    /// 1 when the trust gate is open.
    pub gate_open: u8,
    /// Hand-over trust level code (0 = none).
    pub handover_level: u8,
    /// Hand-over decision code (0 = none).
    pub handover_decision: u8,
    /// Number of joints in `q_cmd`.
    pub n_joints: u8,
    /// Hand-over episode state s0–s5 (its index; 0 also before any cues).
    pub handover_state: u8,
    /// Execution time of the previous tick, ns.
    pub exec_ns: u32,
    /// Worst execution time so far, ns.
    pub exec_max_ns: u32,
    /// Ticks whose execution exceeded the budget.
    pub overruns: u32,
    /// Ticks that started late (period exceeded by more than the tolerance).
    pub late_ticks: u32,
    /// Periods skipped entirely (never caught up).
    pub missed_ticks: u32,
    /// Rejected force/torque samples.
    pub sensor_rejects: u32,
    /// Rejected host messages.
    pub host_rejects: u32,
    /// Joint-bus errors.
    pub bus_errors: u32,
    /// Hand-over trust τ = z·B(s') of the latest cues (seed 001 eq. 5; 0
    /// when not computed or before any cues).
    pub handover_tau: f64,
    /// Vision summaries the kernel's trust stage rejected, per reason code
    /// (the kernel's `VisionReject`, [`VISION_REJECT_REASONS`] of them).
    pub vision_rejects: [u32; VISION_REJECT_REASONS],
    /// Stale periods of the trust gate: how often no valid vision arrived
    /// within the staleness timeout (each period counts once, however long).
    pub gate_stale_periods: u32,
    /// Host-link errors other than rejected messages (a failed receive);
    /// `host_rejects` counts both.
    pub host_errors: u32,
    /// Host-link counters per inbound channel (operator, planner, hand-over
    /// cues, vision, behaviours). The kernel leaves them zero; the Linux host link fills
    /// them in as it publishes the sample.
    pub link: [ChannelCounters; HOST_CHANNELS],
    /// Host-link rejections per reason over every channel (the Linux host
    /// link's `RejectReason` order; filled in by it like [`Telemetry::link`]).
    pub link_rejects: [u32; LINK_REJECT_REASONS],
    /// Explicit padding (always 0).
    pub reserved: u32,
    /// Activation μ_i of each behaviour in contention (seed 003 eq. 1), in
    /// the order of the behaviour set; 0 beyond its count.
    pub activations: [f64; MAX_BEHAVIOURS],
    /// Human score s_h(i) of each behaviour (the LSTM's, design §11).
    pub human_scores: [f64; MAX_BEHAVIOURS],
    /// Accessibility a_i of each behaviour (eq. 4).
    pub accessibility: [f64; MAX_BEHAVIOURS],
    /// Intention class of each behaviour: 0 none yet, 1 + the class index
    /// (1 Concorde, 2 Deviation Concorde, 3 Opposite, 4 Deviation Opposite).
    pub intention: [u8; MAX_BEHAVIOURS],
    /// The winning behaviour's id, `u32::MAX` for none (eq. 2).
    pub winner_id: u32,
    /// Explicit padding (always 0).
    pub reserved2: u32,
    /// Desired state x_d of the object task (plan layout 2 with more DoFs
    /// than the task space, design §11): offsets from the session's start
    /// pose, in the plan's DoF order; 0 when no such plan ever ran.
    pub object_x_des: [f64; MAX_PLAN_DOFS],
    /// Desired velocity ẋ_d of the object task.
    pub object_v_des: [f64; MAX_PLAN_DOFS],
    /// Object-task plans applied so far.
    pub object_plans: u32,
    /// Object-task plans the limits rejected when applied (the link and the
    /// kernel's decoding reject malformed ones before; those count in
    /// `host_rejects`).
    pub object_rejects: u32,
    /// Object-task motion: 0 at rest, 1 knots ahead, 2 stopping.
    pub object_motion: u8,
    /// Explicit padding (always 0).
    pub reserved3: [u8; 7],
}

/// The simulated plant's ground truth, published by the plant simulation for
/// the simulated camera (`tandem vision`). Not used by the kernel: a real
/// robot has no such channel; the kernel only ever sees [`VisionSummary`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct PlantTruth {
    /// Simulation time of this state, on the kernel's clock.
    pub stamp: Instant,
    /// Sequence number (monotonic per publisher).
    pub sequence: u32,
    /// Padding, zero.
    pub reserved: u32,
    /// Object pose `[x, y, z, yaw]` in the world frame (m, rad).
    pub object_pose: [f64; AXES],
    /// Object velocity `[ẋ, ẏ, ż, yaw rate]` in the world frame (m/s, rad/s).
    pub object_velocity: [f64; AXES],
    /// The human's hand position `[x, y, z]` on the object, world frame (m):
    /// what a camera watching the partner sees (the intended motion plus any
    /// shake), which is not the object's pose when the robot holds still.
    pub hand_position: [f64; 3],
    /// The hand's velocity `[ẋ, ẏ, ż]`, world frame (m/s).
    pub hand_velocity: [f64; 3],
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The three plan layouts' DoF counts and capacities; an unknown code
    /// has neither.
    #[test]
    fn plan_layouts_dofs_and_capacity() {
        let mut p = PlannerMessage::default();
        assert_eq!((p.dofs(), p.capacity()), (Some(AXES), Some(8)));
        p.layout = plan_layout::DOFS;
        p.n_dofs = 6;
        assert_eq!((p.dofs(), p.capacity()), (Some(6), Some(PLAN_CAPACITY)));
        p.layout = plan_layout::ORIENTATION;
        assert_eq!(
            (p.dofs(), p.capacity()),
            (Some(3), Some(MAX_PLAN_CONSTRAINTS))
        );
        p.layout = 4;
        assert_eq!((p.dofs(), p.capacity()), (None, None));
    }
}
