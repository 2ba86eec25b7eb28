//! Phase 2, **lifecycle**: the state machine (design §2). Every transition
//! records a [`Reason`]; a fault is a protective stop that only an operator
//! reset leaves, and the drive request of the write phase follows from it.
//!
//! ```text
//! Init ─first feedback→ Taring ─tare done→ Ready ─enable→ Active ⇄ Hold
//!   any ─fault→ Fault ─reset→ Taring
//! ```

use super::{Kernel, Transition};
use crate::kinematics::Kinematics;
use crate::reason::Reason;
use crate::AXES;
use tandem_hal::msg::{KernelState, Mode, OperatorCode};
use tandem_hal::DriveRequest;

impl<K: Kinematics<J>, const J: usize> Kernel<K, J> {
    /// The transitions a tick takes by itself: Init → Taring once every
    /// joint reported, Taring → Ready when tared, Ready → Active on a
    /// pending or automatic enable; and the count-down of the fault-reset
    /// request.
    pub(super) fn advance_lifecycle(&mut self) {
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
    }

    /// The drive request of this tick: a fault reset while one is pending, a
    /// quick stop in a protective stop caused by the drives or the bus,
    /// else enable operation.
    pub(super) fn drive_request(&self) -> DriveRequest {
        if self.fault_reset_left > 0 {
            DriveRequest::FaultReset
        } else if self.state == KernelState::Fault
            && matches!(
                self.fault_reason,
                Reason::DriveFault
                    | Reason::HeartbeatLost
                    | Reason::BusError
                    | Reason::FeedbackTimeout
                    | Reason::FollowingError
                    | Reason::StopRequested
            )
        {
            DriveRequest::QuickStop
        } else {
            DriveRequest::EnableOperation
        }
    }

    pub(super) fn transition(&mut self, to: KernelState, reason: Reason) {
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

    pub(super) fn fault(&mut self, reason: Reason) {
        if self.state != KernelState::Fault {
            self.transition(KernelState::Fault, reason);
        }
    }

    /// A protective stop requested from outside the control chain (a
    /// supervisor, or the kernel process asked to stop by a signal): Fault
    /// with [`Reason::StopRequested`], the commanded motion brought to rest
    /// and the drives told to quick-stop. Only an operator reset leaves it.
    pub fn protective_stop(&mut self) {
        self.fault(Reason::StopRequested);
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

    pub(super) fn reset_after_fault(&mut self) {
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

    pub(super) fn joints_ready(&self) -> bool {
        self.seen.iter().all(|s| *s)
    }
}
