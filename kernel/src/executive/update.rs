//! Phase 3, **update**: the 200 Hz stage every fifth tick (trust and the
//! trust gate, trajectory step, target progress), then the 1 kHz chain:
//! setpoint sample → blending → follower (admittance or learned forest,
//! scaled by the trust gate) → safety limits → following-error check.
//! Also the target and mode logic the host messages and the stage share.
//!
//! In 6-D mode (`orientation.enabled`, an arm) the 4-axis chain gets the
//! human force with τ_z zeroed — its yaw holds — and the orientation stage
//! ([`crate::orientation::stage`]) follows the human's torque after it.

use super::Kernel;
use crate::blend::{BlendInput, BlendOutput, Selection};
use crate::force::ForceOutput;
use crate::forest::{LittleEndian, Model};
use crate::kinematics::Kinematics;
use crate::reason::Reason;
use crate::regulator::Regulator;
use crate::safety::{SafetyInput, SafetyOutput, SafetyTrip};
use crate::setpoint::Setpoint;
use crate::{TaskVector, AXES, SLOW_DIVIDER, TICK_PERIOD_S};
use tandem_hal::msg::{KernelState, Mode, PlanTarget, MAX_TARGETS};

/// The learned follower (seed 004): a forest maps the wrench to a velocity,
/// a PI regulator with gross/fine gains tracks it.
pub(super) struct ForestFollower {
    pub(super) model: Model<'static, LittleEndian>,
    pub(super) regulator: Regulator,
    pub(super) rejects: u32,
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

/// What the update phase computed, for the write and publish phases.
pub(super) struct Update {
    /// True when the 200 Hz stage ran.
    pub(super) slow: bool,
    /// Time since the trajectory's last 200 Hz step, s.
    pub(super) phase_dt: f64,
    /// The blending of this tick.
    pub(super) blend: BlendOutput,
    /// The trust gate's follower gain.
    pub(super) follow_gain: f64,
    /// The safety layer's output: the commanded task state.
    pub(super) out: SafetyOutput,
    /// The active target's trajectory restarted from the commanded state
    /// in this tick ([`TickReport::restarted`](super::TickReport::restarted)).
    pub(super) restarted: bool,
}

fn norm3(v: &TaskVector) -> f64 {
    libm::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
}

impl<K: Kinematics<J>, const J: usize> Kernel<K, J> {
    /// The 200 Hz stage (every fifth tick) and the 1 kHz chain of tick
    /// number `tick`, on the human force `f_h` of the read phase.
    pub(super) fn update(
        &mut self,
        tick: u64,
        force: Option<&ForceOutput>,
        f_h: &TaskVector,
    ) -> Update {
        let f_h = *f_h;
        self.f_h = f_h;
        // In 6-D mode the orientation stage owns the rotation: the 4-axis
        // chain's yaw gets no human torque and holds (design §14).
        let f_chain = if self.orientation.is_some() {
            [f_h[0], f_h[1], f_h[2], 0.0]
        } else {
            f_h
        };
        let slow = tick.is_multiple_of(u64::from(SLOW_DIVIDER));
        if slow {
            self.slow_stage();
        }
        let active = self.state == KernelState::Active;
        let (x_c, v_c, _) = self.safety.state();
        // 1 kHz sample of the trajectory, (tick mod 5) ms after its last step
        let phase_dt = (tick % u64::from(SLOW_DIVIDER)) as f64 * TICK_PERIOD_S;
        let mut sp: Option<Setpoint> = if active {
            self.hold.sample(phase_dt)
        } else {
            None
        };
        let selection = if self.task.active() {
            self.task.selection()
        } else {
            Selection::Plan
        };
        let mut blend = self.blender.step(&BlendInput {
            position: &x_c,
            velocity: &v_c,
            setpoint: sp.as_ref(),
            human_force: &f_chain,
            selection,
        });
        let mut restarted = false;
        if blend.engaged {
            // Guided mode took up the human's guidance: the target is
            // selected now, so its trajectory starts from where the robot is
            // and did not run ahead while the robot waited (seed 003, low
            // level control); f_a of this tick is against the new x_d.
            restarted = self.restart_target_trajectory();
            sp = self.hold.sample(phase_dt);
            blend = self.blender.recompute(
                &BlendInput {
                    position: &x_c,
                    velocity: &v_c,
                    setpoint: sp.as_ref(),
                    human_force: &f_chain,
                    selection,
                },
                &blend,
            );
        }
        let follow_gain = self.trust.step();
        let desired = if active {
            self.admittance.set_state(x_c, v_c);
            let v = match self.forest.as_mut() {
                None => self.admittance.step(&blend.total_force).velocity,
                Some(ff) => ff.velocity(force, sp.as_ref(), &x_c, &v_c),
            };
            if self.cfg.trust_gating {
                // design §7: the gate's jerk-limited follower gain scales the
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
        self.command_tick = Some(tick);
        self.setpoint = sp;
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
        Update {
            slow,
            phase_dt,
            blend,
            follow_gain,
            out,
            restarted,
        }
    }

    /// The orientation stage of this tick (6-D mode; see
    /// [`crate::orientation::stage`]): in every state the world torque
    /// `torque` (R_s τ_s) is limited and a torque above the trip stops the
    /// kernel ([`Reason::ForceLimit`]); before Active q_c follows the
    /// measured orientation (and the orientation setpoint re-bases there);
    /// in Active, Hold and Fault the stage steps — following the torque in
    /// Active (scaled by the trust gate's `follow_gain` with
    /// `trust_gating`) plus the autonomous torque toward the orientation
    /// setpoint at the blender's autonomy gain of this tick
    /// (`upd.blend.autonomy_gain`), braking otherwise. The setpoint steps
    /// in the 200 Hz stage (`upd.slow`) in Active, and stops (then steps)
    /// in Fault; in Hold it does not advance, as the translational one.
    pub(super) fn update_orientation(&mut self, torque: &[f64; 3], upd: &Update) {
        let follow_gain = upd.follow_gain;
        let Some(stage) = self.orientation.as_mut() else {
            return;
        };
        match self.state {
            KernelState::Init | KernelState::Taring | KernelState::Ready => {
                if let Some(r) = &self.orientation_meas {
                    stage.follow(r);
                }
                // checked in every state, as the safety layer checks the force
                if stage
                    .limit_torque(&crate::orientation::Vec3::from(*torque))
                    .trip
                {
                    self.fault(Reason::ForceLimit);
                }
            }
            KernelState::Active | KernelState::Hold | KernelState::Fault => {
                let active = self.state == KernelState::Active;
                if upd.slow && self.state != KernelState::Hold {
                    if !active {
                        stage.stop_setpoint();
                    }
                    if let crate::trajectory::PlanEvent::Rejected(e) = stage.step_setpoint() {
                        log::warn!("tandem: orientation plan not applied: {e}");
                    }
                }
                let limited = stage.limit_torque(&crate::orientation::Vec3::from(*torque));
                let gain = if self.cfg.trust_gating {
                    follow_gain
                } else {
                    1.0
                };
                stage.step_blended(
                    gain,
                    upd.blend.autonomy_gain,
                    upd.phase_dt,
                    !active || limited.trip,
                );
                if limited.trip {
                    self.fault(Reason::ForceLimit);
                }
            }
        }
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
        // A planner's target list takes over from the contention.
        self.task.clear();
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

    pub(super) fn select_next_target(&mut self, after: Option<usize>) {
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
                let at = self.command_age();
                if self.guided_waiting() {
                    // Guided waits for the partner to select the move: x_d
                    // holds where the robot is until the guidance is taken
                    // up (then `restart_target_trajectory`).
                    self.hold.stop_from(&from, at);
                } else {
                    self.hold.set_target(p, &from, at);
                }
            }
            None => self.hold.clear(),
        }
    }

    pub(super) fn guided_waiting(&self) -> bool {
        self.blender.mode() == Mode::Guided
            && self.blender.guided_phase() == crate::blend::GuidedPhase::Waiting
    }

    /// Change the interaction mode; an active target's x_d follows: toward
    /// the target (passive, proactive) or holding where the robot is
    /// (guided, which then waits for guidance).
    pub(super) fn set_mode(&mut self, mode: Mode) {
        if mode == self.blender.mode() {
            return;
        }
        self.blender.set_mode(mode);
        if self.target_index.is_none() {
            return;
        }
        if self.guided_waiting() {
            let from = self.commanded_setpoint();
            let at = self.command_age();
            self.hold.stop_from(&from, at);
        } else {
            self.restart_target_trajectory();
        }
    }

    /// Plan the move to the active target afresh from the commanded state
    /// (a planner's constraint set, which has no target index, is kept);
    /// false when there is no active target.
    pub(super) fn restart_target_trajectory(&mut self) -> bool {
        let Some(p) = self
            .target_index
            .and_then(|i| self.targets.get(i))
            .map(|t| t.position)
        else {
            return false;
        };
        let from = self.commanded_setpoint();
        let at = self.command_age();
        self.hold.clear();
        self.hold.set_target(p, &from, at);
        true
    }

    /// When the commanded state (the safety output of the last update) was,
    /// relative to the last 200 Hz stage, in s: inside tick k, −1 ms once
    /// its stage has run, else ((k − 1) mod 5) ms; between ticks, ((k − 1)
    /// mod 5) ms after tick k − 1. An idle trajectory starts there, so x_d,
    /// ẋ_d and ẍ_d continue the commanded motion across the engage tick.
    pub(super) fn command_age(&self) -> f64 {
        match (self.command_tick, self.stage_tick) {
            (Some(c), Some(s)) => (c as i64).wrapping_sub(s as i64) as f64 * TICK_PERIOD_S,
            _ => 0.0,
        }
    }

    /// The commanded state as a setpoint (where an idle trajectory starts).
    pub(super) fn commanded_setpoint(&self) -> Setpoint {
        let (x, v, a) = self.safety.state();
        Setpoint {
            position: x,
            velocity: v,
            acceleration: a,
        }
    }

    /// The trust part of the 200 Hz stage: run trust on the vision
    /// summaries that arrived since the last stage, check staleness, and
    /// (with `trust_gating`) move between Active and Hold with the gate.
    pub(super) fn trust_stage(&mut self) {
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

    /// The duration of a candidate's planned move from `from` (design §12):
    /// the trajectory's approach time, stretched so that a rest-to-rest
    /// minimum-jerk move keeps the trajectory's velocity, acceleration and
    /// jerk limits on every axis (peaks 1.875 D/T, 5.7735 D/T², 60 D/T³).
    pub(super) fn move_duration(&self, from: &Setpoint) -> impl Fn(&TaskVector) -> f64 {
        let (p0, t0) = (from.position, self.cfg.trajectory.approach_time);
        let limits = self.cfg.trajectory.limits;
        move |target: &TaskVector| {
            let mut t = t0;
            for ((a, b), l) in target.iter().zip(p0.iter()).zip(limits.iter()) {
                let d = libm::fabs(a - b);
                if l.velocity > 0.0 {
                    t = t.max(1.875 * d / l.velocity);
                }
                if l.acceleration > 0.0 {
                    t = t.max(libm::sqrt(5.773_502_691_896_258 * d / l.acceleration));
                }
                if l.jerk > 0.0 {
                    t = t.max(libm::cbrt(60.0 * d / l.jerk));
                }
            }
            t
        }
    }

    /// Make behaviour `w` (an index of the set) the winner's target. A
    /// running trajectory takes the new target at its next step from its
    /// own state, so x_d, ẋ_d and ẍ_d stay continuous; an idle one starts
    /// from the commanded state. While guided mode waits for guidance the
    /// trajectory comes to rest where x_d is instead.
    fn select_target(&mut self, w: Option<usize>) {
        self.target_index = w;
        let Some(p) = w.and_then(|i| self.targets.get(i)).map(|t| t.position) else {
            // No winner: no target is selected; x_d comes to rest (and the
            // blending nullifies f_a, `Selection::Unselected`).
            self.hold.brake();
            return;
        };
        let from = self.commanded_setpoint();
        let at = self.command_age();
        let goal = if self.guided_waiting() {
            self.setpoint.map_or(from.position, |s| s.position)
        } else {
            p
        };
        self.hold.set_target(goal, &from, at);
    }

    /// The 200 Hz stage: trust, then (with a behaviour set) the contention,
    /// the trajectory step, target progress.
    pub(super) fn slow_stage(&mut self) {
        self.stage_tick = Some(self.counters.ticks.wrapping_sub(1));
        self.trust_stage();
        if self.state != KernelState::Active {
            return;
        }
        if self.task.active() {
            if self.task_replan {
                // Planned before Active: from where the robot is now.
                self.task_replan = false;
                let from = self.commanded_setpoint();
                let duration = self.move_duration(&from);
                self.task.replan(&from, duration);
            }
            let w = self.task.step(&self.x_meas, &self.f_h);
            if w != self.target_index {
                self.select_target(w);
            }
        }
        if let Some(r) = self.hold.step() {
            if let crate::trajectory::PlanEvent::Rejected(e) = r.plan {
                log::warn!("tandem: trajectory plan not applied: {e}");
                if self.task.active() {
                    // The winner's move was refused (the running plan goes
                    // on): it is not the target, and the next stage offers
                    // it again.
                    self.target_index = None;
                }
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
            if self.task.active() {
                // A new phase of the task: the reached behaviour is out until
                // the working memory enables it again, every candidate's path
                // starts here, and the next stage's contention chooses.
                if let Some(i) = self.target_index.take() {
                    self.task.mark_done(i);
                }
                let from = self.commanded_setpoint();
                let duration = self.move_duration(&from);
                self.task.replan(&from, duration);
                self.hold.stop_from(&from, self.command_age());
            } else if let Some(i) = self.target_index {
                self.select_next_target(Some(i));
            }
        }
    }
}
