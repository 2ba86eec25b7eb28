//! Phase 1, **read**: the clock, the joint feedback (with its supervision
//! and forward kinematics), the force/torque sample through the force
//! pipeline (rotated with the orientation of [`Kinematics::measure`] of the
//! measured joints), and the host messages.

use super::{Kernel, MAX_HOST_MESSAGES_PER_TICK};
use crate::force::{rotation_matrix, ForceFault, ForceOutput, SampleOutcome};
use crate::kinematics::Kinematics;
use crate::reason::Reason;
use crate::trajectory::PlanError;
use crate::{TaskVector, AXES, TICK_PERIOD_NS};
use tandem_hal::msg::{
    plan_layout, BehaviourSet, HostMessage, KernelState, Mode, OperatorCode, PlanTarget,
    PlannerMessage, MAX_PLAN_CONSTRAINTS, MAX_TARGETS,
};
use tandem_hal::{
    Clock, DriveState, Error as _, ErrorKind, ForceTorqueSensor, HostLink, Instant, JointBus,
};

/// A message's mode code: `Some(None)` for 255 (keep the mode),
/// `Some(Some(m))` for a mode, `None` for an unknown code (refused).
fn mode_change(code: u8) -> Option<Option<Mode>> {
    match code {
        255 => Some(None),
        c => Mode::from_code(c).map(Some),
    }
}

/// What the read phase sensed.
pub(super) struct Sensed {
    /// The force pipeline's output (`None` after a sensor fault).
    pub(super) force: Option<ForceOutput>,
    /// The human force f_h in the task frame (zero until tared).
    pub(super) f_h: TaskVector,
    /// The processed torque in the world frame, R_s τ_s (zero until tared
    /// and after a sensor fault): the orientation stage's input.
    pub(super) torque: [f64; 3],
}

impl<K: Kinematics<J>, const J: usize> Kernel<K, J> {
    /// Read the clock: the tick's start, late and missed ticks, the tick
    /// counter. Returns `(start, tick)`, `tick` the index of this tick.
    pub(super) fn read_clock<C: Clock>(&mut self, clock: &mut C) -> (Instant, u64) {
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
        (start, tick)
    }

    /// Read the joint feedback and supervise it (deadlines, drive faults,
    /// bus errors); update the measured pose.
    pub(super) fn read_joints<B: JointBus>(&mut self, joints: &mut B) {
        for fb in self.feedback.iter_mut() {
            fb.fresh = false;
        }
        match joints.read(&mut self.feedback) {
            Ok(()) => self.bus_error_run = 0,
            Err(e) => self.bus_error(e.kind()),
        }
        self.supervise_joints();
    }

    /// Read the force/torque sensor and run the force pipeline.
    pub(super) fn read_sensor<S: ForceTorqueSensor>(&mut self, sensor: &mut S) -> Sensed {
        let sample = match sensor.read() {
            Ok(s) => s,
            Err(_) => {
                self.fault(Reason::SensorError);
                None
            }
        };
        // The sensor's orientation at the last complete joint reading (an
        // arm: the flange's full rotation; the gantry: the yaw x[3]).
        let orientation = match &self.orientation_meas {
            Some(r) => {
                let c = r.quaternion();
                tandem_hal::Quaternion {
                    w: c.w,
                    x: c.i,
                    y: c.j,
                    z: c.k,
                }
            }
            None => crate::force::yaw_quaternion(self.x_meas[3]),
        };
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
        let torque = match &force {
            Some(o) if o.tared && self.orientation.is_some() => {
                let r = rotation_matrix(&orientation);
                let t = o.wrench.torque;
                r.map(|row| row[0] * t[0] + row[1] * t[1] + row[2] * t[2])
            }
            _ => [0.0; 3],
        };
        Sensed { force, f_h, torque }
    }

    /// Start the link's tick ([`HostLink::begin_tick`]) and handle up to
    /// [`MAX_HOST_MESSAGES_PER_TICK`] polls. A poll that fails (a rejected
    /// message, a failed receive) is counted and the reading goes on: one
    /// bad publisher must not keep the other channels' messages waiting
    /// (design §10). Only `Ok(None)` or the budget ends the reading.
    pub(super) fn read_host<L: HostLink>(&mut self, host: &mut L) {
        host.begin_tick();
        for _ in 0..MAX_HOST_MESSAGES_PER_TICK {
            match host.poll() {
                Ok(Some(msg)) => self.handle_message(&msg),
                Ok(None) => break,
                Err(e) => {
                    self.counters.host_rejects = self.counters.host_rejects.saturating_add(1);
                    if e.kind() != ErrorKind::Malformed {
                        self.counters.host_errors = self.counters.host_errors.saturating_add(1);
                    }
                }
            }
        }
    }

    /// A planner message: its targets to the target list, its constraint
    /// set to the task-space source (layout 1; layout 2 with at most the
    /// task's 4 DoFs), to the object task (layout 2 with more DoFs,
    /// design §11) or to the orientation stage's setpoint (layout 3,
    /// design §14; refused without the stage, [`PlanError::LayoutDisabled`]).
    /// Refused whole (and counted in `host_rejects`, the reason logged)
    /// when any field is malformed.
    pub(super) fn handle_plan(&mut self, plan: &PlannerMessage) -> bool {
        let n_c = plan.n_constraints as usize;
        let n_t = plan.n_targets as usize;
        let (Some(dofs), Some(capacity)) = (plan.dofs(), plan.capacity()) else {
            return false; // unknown layout
        };
        if n_c > capacity || n_t > MAX_TARGETS || plan.reserved != [0; 7] {
            return false;
        }
        let orientation = plan.layout == plan_layout::ORIENTATION;
        let object = !orientation && dofs > AXES;
        if !object && n_c > MAX_PLAN_CONSTRAINTS {
            return false;
        }
        // decoded before anything changes: a refused message changes nothing
        let object_plan = if object {
            match self.object.decode(plan) {
                Ok(p) => p,
                Err(e) => {
                    log::warn!("tandem: object-task plan rejected: {e}");
                    return false;
                }
            }
        } else {
            None
        };
        let orientation_plan = if orientation {
            let decoded = match self.orientation.as_ref() {
                Some(stage) => stage.decode_plan(plan),
                None => Err(PlanError::LayoutDisabled { code: plan.layout }),
            };
            match decoded {
                Ok(p) => p,
                Err(e) => {
                    log::warn!("tandem: orientation plan rejected: {e}");
                    return false;
                }
            }
        } else {
            None
        };
        let Some(mode) = mode_change(plan.mode) else {
            return false;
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
        if let Some(p) = object_plan {
            // The object task: applied at the next 200 Hz step (limits
            // checked there, a refusal counted in telemetry).
            self.object.stage(p);
        } else if orientation {
            // The orientation setpoint: applied at the next 200 Hz step in
            // Active (limits checked there); the translational plan and
            // the contention go on.
            if let (Some(p), Some(stage)) = (orientation_plan, self.orientation.as_mut()) {
                stage.stage_plan(p);
            }
        } else if n_c > 0 {
            // The constraint set goes to the trajectory generator (applied at
            // the next 200 Hz step; invalid plans are refused and counted).
            let from = self.commanded_setpoint();
            let at = self.command_age();
            match self.hold.set_plan_message(plan, &from, at) {
                Ok(_) => {}
                Err(e) => {
                    log::warn!("tandem: plan rejected: {e}");
                    return false;
                }
            }
            // A planner's constraint set takes over from the contention.
            self.task.clear();
            self.target_index = None;
        }
        if let Some(m) = mode {
            self.set_mode(m);
        }
        self.last_plan_sequence = Some(plan.sequence);
        true
    }

    /// A behaviour set of the working memory (seed 003): the candidates of
    /// the contention, their targets the target list. Refused whole when a
    /// value is out of range or the mode code is unknown.
    pub(super) fn handle_behaviours(&mut self, set: &BehaviourSet) -> bool {
        let Some(mode) = mode_change(set.mode) else {
            return false;
        };
        let from = self.commanded_setpoint();
        let duration = self.move_duration(&from);
        if let Err(e) = self.task.set(set, &from, duration) {
            log::warn!("tandem: behaviour set rejected: {e}");
            return false;
        }
        if self.state != KernelState::Active {
            self.task_replan = true;
        }
        self.targets.clear();
        for b in set.behaviours.iter().take(usize::from(set.count)) {
            let _ = self.targets.push(PlanTarget {
                position: b.target,
                relevance: b.task_influence,
                id: b.id,
                enabled: b.enabled,
                reserved: [0; 3],
            });
        }
        // The winner keeps the arm if it is still in the set (at its new
        // index); else the next stage's contention chooses. An empty set
        // ends contention and the move.
        self.target_index = self.task.winner();
        if set.count == 0 {
            self.hold.clear();
        }
        if let Some(m) = mode {
            self.set_mode(m);
        }
        true
    }

    pub(super) fn handle_message(&mut self, msg: &HostMessage) {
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
            HostMessage::Behaviours(set) => self.handle_behaviours(set),
        };
        if !ok {
            self.counters.host_rejects = self.counters.host_rejects.saturating_add(1);
        }
    }

    pub(super) fn bus_error(&mut self, kind: ErrorKind) {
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
    pub(super) fn supervise_joints(&mut self) {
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
            if matches!(
                self.state,
                KernelState::Init | KernelState::Taring | KernelState::Ready
            ) {
                self.kin.sync(&q);
            }
            match self.kin.measure(&q) {
                Ok((x, r)) => {
                    self.x_meas = x;
                    self.orientation_meas = r;
                    if self.orientation.is_some() && r.is_none() {
                        self.fault(Reason::Kinematics);
                    }
                }
                Err(_) => self.fault(Reason::Kinematics),
            }
        }
    }
}
