//! Why the kernel changed state.
//!
//! Every transition of the state machine (design §2) records one [`Reason`].
//! Its [`code`](Reason::code) is what the telemetry carries
//! ([`tandem_hal::msg::Telemetry::last_reason`] and `fault_reason`).

/// The reason of a state transition or a protective stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u16)]
#[non_exhaustive]
pub enum Reason {
    /// No transition yet.
    #[default]
    None = 0,
    // ---- lifecycle -------------------------------------------------------
    /// First tick: start taring.
    Startup = 1,
    /// The sensor bias is estimated.
    TareComplete = 2,
    /// Operator enabled following.
    OperatorEnable = 3,
    /// Operator requested a hold.
    OperatorHold = 4,
    /// Operator resumed from hold.
    OperatorResume = 5,
    /// Operator reset the fault (re-tare follows).
    OperatorReset = 6,
    /// Operator disabled following.
    OperatorDisable = 7,
    /// The trust gate closed: hold.
    GateClosed = 8,
    /// The trust gate opened: follow.
    GateOpened = 9,
    /// The joint drives reached operation enabled.
    DrivesEnabled = 10,
    /// Ready → Active without an operator (configured `auto_enable`).
    AutoEnable = 11,
    // ---- faults (protective stop) -----------------------------------------
    /// K consecutive force/torque samples were rejected (NaN/Inf/out of range).
    SensorRejects = 20,
    /// The force/torque sensor reported an error.
    SensorError = 21,
    /// No force/torque sample arrived within the deadline.
    SensorTimeout = 22,
    /// The interaction force exceeded its limit.
    ForceLimit = 23,
    /// The tare saw motion or too much spread (sensor not stationary).
    TareUnstable = 24,
    /// The clock failed or went backwards.
    ClockError = 25,
    /// A non-finite value appeared inside the control chain.
    NonFinite = 26,
    /// Forward or inverse kinematics failed (singular or out of reach).
    Kinematics = 27,
    /// The joint bus reported an error.
    BusError = 28,
    /// A joint's feedback missed its deadline K cycles in a row.
    FeedbackTimeout = 29,
    /// A drive reported a fault (EMCY or fault state).
    DriveFault = 30,
    /// A drive's heartbeat was lost.
    HeartbeatLost = 31,
    /// Too many overruns in a row.
    Overrun = 32,
    /// The measured pose left the workspace box by more than the tolerance.
    Workspace = 33,
    /// The following error between command and measurement is too large.
    FollowingError = 34,
    /// The host link failed.
    HostLink = 35,
    /// A protective stop requested from outside the control chain (a
    /// supervisor; the kernel process on SIGTERM, SIGINT or SIGHUP).
    StopRequested = 36,
}

impl Reason {
    /// The raw code carried in telemetry.
    pub const fn code(self) -> u16 {
        self as u16
    }

    /// True for reasons that put the kernel in Fault.
    pub const fn is_fault(self) -> bool {
        (self as u16) >= 20
    }

    /// Decode a raw code.
    pub const fn from_code(code: u16) -> Option<Self> {
        Some(match code {
            0 => Reason::None,
            1 => Reason::Startup,
            2 => Reason::TareComplete,
            3 => Reason::OperatorEnable,
            4 => Reason::OperatorHold,
            5 => Reason::OperatorResume,
            6 => Reason::OperatorReset,
            7 => Reason::OperatorDisable,
            8 => Reason::GateClosed,
            9 => Reason::GateOpened,
            10 => Reason::DrivesEnabled,
            11 => Reason::AutoEnable,
            20 => Reason::SensorRejects,
            21 => Reason::SensorError,
            22 => Reason::SensorTimeout,
            23 => Reason::ForceLimit,
            24 => Reason::TareUnstable,
            25 => Reason::ClockError,
            26 => Reason::NonFinite,
            27 => Reason::Kinematics,
            28 => Reason::BusError,
            29 => Reason::FeedbackTimeout,
            30 => Reason::DriveFault,
            31 => Reason::HeartbeatLost,
            32 => Reason::Overrun,
            33 => Reason::Workspace,
            34 => Reason::FollowingError,
            35 => Reason::HostLink,
            36 => Reason::StopRequested,
            _ => return None,
        })
    }

    /// A short, stable name for logs and reports.
    pub const fn name(self) -> &'static str {
        match self {
            Reason::None => "none",
            Reason::Startup => "startup",
            Reason::TareComplete => "tare-complete",
            Reason::OperatorEnable => "operator-enable",
            Reason::OperatorHold => "operator-hold",
            Reason::OperatorResume => "operator-resume",
            Reason::OperatorReset => "operator-reset",
            Reason::OperatorDisable => "operator-disable",
            Reason::GateClosed => "gate-closed",
            Reason::GateOpened => "gate-opened",
            Reason::DrivesEnabled => "drives-enabled",
            Reason::AutoEnable => "auto-enable",
            Reason::SensorRejects => "sensor-rejects",
            Reason::SensorError => "sensor-error",
            Reason::SensorTimeout => "sensor-timeout",
            Reason::ForceLimit => "force-limit",
            Reason::TareUnstable => "tare-unstable",
            Reason::ClockError => "clock-error",
            Reason::NonFinite => "non-finite",
            Reason::Kinematics => "kinematics",
            Reason::BusError => "bus-error",
            Reason::FeedbackTimeout => "feedback-timeout",
            Reason::DriveFault => "drive-fault",
            Reason::HeartbeatLost => "heartbeat-lost",
            Reason::Overrun => "overrun",
            Reason::Workspace => "workspace",
            Reason::FollowingError => "following-error",
            Reason::HostLink => "host-link",
            Reason::StopRequested => "stop-requested",
        }
    }
}

impl core::fmt::Display for Reason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip() {
        for code in 0..=u16::MAX {
            if let Some(r) = Reason::from_code(code) {
                assert_eq!(r.code(), code);
            }
        }
        assert_eq!(Reason::from_code(35), Some(Reason::HostLink));
        assert_eq!(Reason::from_code(36), Some(Reason::StopRequested));
        assert_eq!(Reason::from_code(37), None);
        assert!(Reason::ForceLimit.is_fault());
        assert!(!Reason::GateClosed.is_fault());
    }
}
