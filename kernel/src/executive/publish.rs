//! Phase 5, **publish**: fill the telemetry record of the tick and hand
//! it to the host link every `telemetry_every` ticks (a full link drops it
//! and counts the drop).

use super::update::Update;
use super::Kernel;
use crate::kinematics::Kinematics;
use crate::setpoint::Setpoint;
use crate::TaskVector;
use tandem_hal::msg::{MAX_TELEMETRY_JOINTS, TELEMETRY_VERSION};
use tandem_hal::{HostLink, Instant, JointCommand};

impl<K: Kinematics<J>, const J: usize> Kernel<K, J> {
    /// Fill the telemetry of tick `tick` (started at `start`, executed in
    /// `exec` ns) and publish it when due.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn publish<L: HostLink>(
        &mut self,
        host: &mut L,
        tick: u64,
        start: Instant,
        exec: u64,
        f_h: &TaskVector,
        upd: &Update,
        cmds: &[JointCommand; J],
    ) {
        let (out, blend, phase_dt, follow_gain) =
            (&upd.out, &upd.blend, upd.phase_dt, upd.follow_gain);
        let f_h = *f_h;
        // A rejected sample may hold NaN or ∞; telemetry never carries
        // them (its rejection is counted in `sensor_rejects`).
        let raw = self
            .force
            .last_raw()
            .to_array()
            .map(|v| if v.is_finite() { v } else { 0.0 });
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
        t.host_errors = self.counters.host_errors;
        t.bus_errors = self.counters.bus_errors;
        self.trust.write_telemetry(t);
        self.task.write_telemetry(t);
        self.object.write_telemetry(t, phase_dt);
        if !self.cfg.trust_gating {
            t.follow_gain = 1.0;
        } else {
            t.follow_gain = follow_gain;
        }
        t.handover_level = self.handover_last.map(|a| a.level.code()).unwrap_or(0);
        t.handover_decision = self.handover_last.map(|a| a.decision.code()).unwrap_or(0);
        t.handover_tau = self.handover_last.map(|a| a.tau).unwrap_or(0.0);
        t.handover_state = self.handover_episode.state().index();
        if tick.is_multiple_of(u64::from(self.cfg.telemetry_every))
            && host.publish(&self.telemetry).is_err()
        {
            self.counters.telemetry_drops = self.counters.telemetry_drops.saturating_add(1);
        }
    }
}
