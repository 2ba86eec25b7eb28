//! A joint drive in cyclic synchronous position mode.
//!
//! The position loop is second order: `q̈ = ω²(q_c − q) + 2ζω(q̇_c − q̇)`,
//! with the acceleration and velocity limited, integrated semi-implicitly.
//! The drive runs a CiA 402-like state machine reduced to what the kernel's
//! requests need: it follows the set-point only in operation enabled.

use tandem_hal::{DriveRequest, DriveState, Instant, JointCommand, JointFeedback};

/// Drive parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveParams {
    /// Position-loop bandwidth ω/2π, Hz.
    pub bandwidth_hz: f64,
    /// Position-loop damping ratio ζ.
    pub damping: f64,
    /// Acceleration limit.
    pub max_acceleration: f64,
    /// Velocity limit.
    pub max_velocity: f64,
    /// Effective moving mass (for the effort feedback).
    pub mass: f64,
}

impl Default for DriveParams {
    fn default() -> Self {
        DriveParams {
            bandwidth_hz: 25.0,
            damping: 1.0,
            max_acceleration: 20.0,
            max_velocity: 2.0,
            mass: 8.0,
        }
    }
}

/// One simulated drive.
#[derive(Debug, Clone)]
pub struct Drive {
    p: DriveParams,
    q: f64,
    qd: f64,
    qdd: f64,
    cmd: f64,
    cmd_v: f64,
    state: DriveState,
}

impl Drive {
    /// A drive at rest at `q0`, switched on and enabled.
    pub fn new(p: DriveParams, q0: f64) -> Self {
        Drive {
            p,
            q: q0,
            qd: 0.0,
            qdd: 0.0,
            cmd: q0,
            cmd_v: 0.0,
            state: DriveState::OperationEnabled,
        }
    }

    /// Position.
    pub fn position(&self) -> f64 {
        self.q
    }

    /// Velocity.
    pub fn velocity(&self) -> f64 {
        self.qd
    }

    /// Take this cycle's command.
    pub fn command(&mut self, c: &JointCommand) {
        self.state = match (self.state, c.request) {
            (DriveState::Fault, DriveRequest::FaultReset) => DriveState::SwitchOnDisabled,
            (DriveState::Fault, _) => DriveState::Fault,
            (_, DriveRequest::QuickStop) => DriveState::QuickStopActive,
            (_, DriveRequest::EnableOperation) => DriveState::OperationEnabled,
            (_, DriveRequest::Disable) => DriveState::SwitchOnDisabled,
            (s, _) => s,
        };
        if c.position.is_finite() && c.velocity.is_finite() {
            if self.state != DriveState::OperationEnabled {
                self.cmd = self.q;
                self.cmd_v = 0.0;
            } else {
                self.cmd = c.position;
                self.cmd_v = c.velocity;
            }
        }
    }

    /// Advance by `dt`; returns the acceleration.
    pub fn step(&mut self, dt: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * self.p.bandwidth_hz;
        let (target, target_v) = match self.state {
            DriveState::OperationEnabled => (self.cmd, self.cmd_v),
            _ => (self.q + self.qd * 0.0, 0.0),
        };
        let mut a = if self.state == DriveState::OperationEnabled {
            w * w * (target - self.q) + 2.0 * self.p.damping * w * (target_v - self.qd)
        } else {
            // quick stop / disabled: brake to rest
            -self.qd / dt
        };
        a = a.clamp(-self.p.max_acceleration, self.p.max_acceleration);
        self.qd = (self.qd + a * dt).clamp(-self.p.max_velocity, self.p.max_velocity);
        self.q += self.qd * dt;
        self.qdd = a;
        a
    }

    /// Feedback for the kernel.
    pub fn feedback(&self, stamp: Instant) -> JointFeedback {
        JointFeedback {
            position: self.q,
            velocity: self.qd,
            effort: self.p.mass * self.qdd,
            drive: self.state,
            stamp,
            fresh: true,
        }
    }
}
