//! Phase 4, **write**: the joint command of the commanded task state
//! ([`Kinematics::command`]) with this tick's drive request, the bus
//! write; then the execution time of the tick (up to the write) against its budget.

use super::Kernel;
use crate::kinematics::Kinematics;
use crate::reason::Reason;
use crate::safety::SafetyOutput;
use crate::TICK_PERIOD_S;
use tandem_hal::{Clock, Error as _, Instant, JointBus, JointCommand};

impl<K: Kinematics<J>, const J: usize> Kernel<K, J> {
    /// Compute and write this tick's joint commands from the safety output;
    /// returns them.
    pub(super) fn write_joints<B: JointBus>(
        &mut self,
        joints: &mut B,
        out: &SafetyOutput,
    ) -> [JointCommand; J] {
        let mut cmds = [JointCommand::default(); J];
        if let Some(stage) = &self.orientation {
            self.kin.set_orientation_command(&stage.command());
        }
        let ik = self
            .kin
            .command(&out.position, &out.velocity, TICK_PERIOD_S);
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
        let request = self.drive_request();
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
        cmds
    }

    /// The execution time of the tick that started at `start`, ns (0 if the
    /// clock fails); counts overruns and faults on too many in a row.
    pub(super) fn finish_timing<C: Clock>(&mut self, clock: &mut C, start: Instant) -> u64 {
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
        exec
    }
}
