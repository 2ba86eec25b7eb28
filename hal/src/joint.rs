//! Joint feedback and commands.
//!
//! The drive state machine is the one of CANopen CiA 402 (design §9); the
//! kernel requests transitions with [`DriveRequest`] and observes the result
//! in [`JointFeedback::drive`].

use crate::time::Instant;

/// CiA 402 power-drive-system state, as decoded from a statusword.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum DriveState {
    /// Not ready to switch on (internal initialisation).
    #[default]
    NotReadyToSwitchOn = 0,
    /// Switch on disabled.
    SwitchOnDisabled = 1,
    /// Ready to switch on.
    ReadyToSwitchOn = 2,
    /// Switched on (power stage on, no torque).
    SwitchedOn = 3,
    /// Operation enabled: following set-points.
    OperationEnabled = 4,
    /// Quick stop active: decelerating on the quick-stop ramp.
    QuickStopActive = 5,
    /// Fault reaction active.
    FaultReactionActive = 6,
    /// Fault: needs a fault reset.
    Fault = 7,
}

impl DriveState {
    /// Decode a raw state code (see the discriminants); `None` for an unknown code.
    pub const fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            0 => DriveState::NotReadyToSwitchOn,
            1 => DriveState::SwitchOnDisabled,
            2 => DriveState::ReadyToSwitchOn,
            3 => DriveState::SwitchedOn,
            4 => DriveState::OperationEnabled,
            5 => DriveState::QuickStopActive,
            6 => DriveState::FaultReactionActive,
            7 => DriveState::Fault,
            _ => return None,
        })
    }
    /// A short, stable name.
    pub const fn name(self) -> &'static str {
        match self {
            DriveState::NotReadyToSwitchOn => "not-ready-to-switch-on",
            DriveState::SwitchOnDisabled => "switch-on-disabled",
            DriveState::ReadyToSwitchOn => "ready-to-switch-on",
            DriveState::SwitchedOn => "switched-on",
            DriveState::OperationEnabled => "operation-enabled",
            DriveState::QuickStopActive => "quick-stop-active",
            DriveState::FaultReactionActive => "fault-reaction-active",
            DriveState::Fault => "fault",
        }
    }
}

/// What the kernel asks a drive to do this cycle (mapped to a CiA 402
/// controlword by the bus implementation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum DriveRequest {
    /// Disable voltage (go to switch on disabled).
    #[default]
    Disable = 0,
    /// Shutdown → ready to switch on.
    Shutdown = 1,
    /// Switch on → switched on.
    SwitchOn = 2,
    /// Enable operation and follow the set-point.
    EnableOperation = 3,
    /// Quick stop.
    QuickStop = 4,
    /// Fault reset (rising edge of controlword bit 7).
    FaultReset = 5,
}

/// The latest feedback of one joint.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct JointFeedback {
    /// Actual position (m for prismatic, rad for revolute joints).
    pub position: f64,
    /// Actual velocity.
    pub velocity: f64,
    /// Actual effort (N or N·m).
    pub effort: f64,
    /// Drive state decoded from the statusword.
    pub drive: DriveState,
    /// When this feedback was received.
    pub stamp: Instant,
    /// True when this feedback arrived since the previous read (fresh this cycle).
    pub fresh: bool,
}

/// The command to one joint for this cycle (cyclic synchronous position).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct JointCommand {
    /// Target position.
    pub position: f64,
    /// Velocity feed-forward (offset).
    pub velocity: f64,
    /// Requested drive transition.
    pub request: DriveRequest,
}
