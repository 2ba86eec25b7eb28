//! CiA 402 drive profile: statusword decoding and controlword encoding.
//!
//! Statusword bits (CiA 402 object 0x6041): 0 ready to switch on, 1 switched
//! on, 2 operation enabled, 3 fault, 4 voltage enabled, 5 quick stop (active
//! low), 6 switch on disabled, 7 warning, 9 remote, 10 target reached,
//! 12 drive follows the command value and 13 following error (cyclic
//! synchronous position mode), 14–15
//! manufacturer-specific — tandem's drives echo there the two low bits of
//! the CiA 301 SYNC counter of the SYNC a TPDO answers ([`SW_SYNC_ECHO`]),
//! so the master can tell a late answer to an earlier SYNC from an on-time
//! one. The state is decoded from bits 0–3, 5, 6 with the masks of CiA 402
//! table 30.
//!
//! Controlword bits (object 0x6040, design §9): 0 switch on, 1 enable voltage,
//! 2 quick stop (active low), 3 enable operation, 7 fault reset (rising edge).

use tandem_hal::joint::{DriveRequest, DriveState};

/// Statusword bit 4: voltage enabled.
pub const SW_VOLTAGE_ENABLED: u16 = 1 << 4;
/// Statusword bit 7: warning.
pub const SW_WARNING: u16 = 1 << 7;
/// Statusword bit 9: remote (the drive follows the bus).
pub const SW_REMOTE: u16 = 1 << 9;
/// Statusword bit 10: target reached.
pub const SW_TARGET_REACHED: u16 = 1 << 10;
/// Statusword bit 12 (cyclic synchronous position mode): the drive follows
/// the command value (target position, offsets) — set while operation is
/// enabled in CSP.
pub const SW_FOLLOWS_COMMAND: u16 = 1 << 12;
/// Statusword bit 13: following error (CSP mode).
pub const SW_FOLLOWING_ERROR: u16 = 1 << 13;

/// Statusword bits 14–15 (manufacturer-specific in CiA 402): the SYNC
/// counter's two low bits of the SYNC this TPDO answers (tandem's drives).
pub const SW_SYNC_ECHO: u16 = 0b11 << 14;

/// `sw` with bits 14–15 set to the two low bits of the SYNC counter `counter`.
pub const fn with_sync_echo(sw: u16, counter: u8) -> u16 {
    (sw & !SW_SYNC_ECHO) | (((counter & 0b11) as u16) << 14)
}

/// The SYNC-counter echo (0…3) in statusword bits 14–15.
pub const fn sync_echo(sw: u16) -> u8 {
    ((sw & SW_SYNC_ECHO) >> 14) as u8
}

/// Controlword bit 0: switch on.
pub const CW_SWITCH_ON: u16 = 1 << 0;
/// Controlword bit 1: enable voltage.
pub const CW_ENABLE_VOLTAGE: u16 = 1 << 1;
/// Controlword bit 2: quick stop (active low: 0 requests a quick stop).
pub const CW_QUICK_STOP: u16 = 1 << 2;
/// Controlword bit 3: enable operation.
pub const CW_ENABLE_OPERATION: u16 = 1 << 3;
/// Controlword bit 7: fault reset (acts on the rising edge).
pub const CW_FAULT_RESET: u16 = 1 << 7;

/// The drive state a statusword shows, or `None` when bits 0–3, 5, 6 match
/// no CiA 402 state.
pub const fn state_from_statusword(sw: u16) -> Option<DriveState> {
    let s4f = sw & 0x4F;
    let s6f = sw & 0x6F;
    if s4f == 0x00 {
        Some(DriveState::NotReadyToSwitchOn)
    } else if s4f == 0x40 {
        Some(DriveState::SwitchOnDisabled)
    } else if s6f == 0x21 {
        Some(DriveState::ReadyToSwitchOn)
    } else if s6f == 0x23 {
        Some(DriveState::SwitchedOn)
    } else if s6f == 0x27 {
        Some(DriveState::OperationEnabled)
    } else if s6f == 0x07 {
        Some(DriveState::QuickStopActive)
    } else if s4f == 0x0F {
        Some(DriveState::FaultReactionActive)
    } else if s4f == 0x08 {
        Some(DriveState::Fault)
    } else {
        None
    }
}

/// The state bits (0–3, 5, 6) of the statusword for `state`; combine with
/// the flag bits (`SW_*`).
pub const fn statusword_for_state(state: DriveState) -> u16 {
    match state {
        DriveState::NotReadyToSwitchOn => 0x0000,
        DriveState::SwitchOnDisabled => 0x0040,
        DriveState::ReadyToSwitchOn => 0x0021,
        DriveState::SwitchedOn => 0x0023,
        DriveState::OperationEnabled => 0x0027,
        DriveState::QuickStopActive => 0x0007,
        DriveState::FaultReactionActive => 0x000F,
        DriveState::Fault => 0x0008,
    }
}

/// The controlword that requests `request`. A fault reset acts on the rising
/// edge of bit 7: the master must send a controlword without bit 7 before it
/// (any other request does).
pub const fn controlword_for(request: DriveRequest) -> u16 {
    match request {
        DriveRequest::Disable => 0x0000,
        DriveRequest::Shutdown => CW_ENABLE_VOLTAGE | CW_QUICK_STOP,
        DriveRequest::SwitchOn => CW_ENABLE_VOLTAGE | CW_QUICK_STOP | CW_SWITCH_ON,
        DriveRequest::EnableOperation => {
            CW_ENABLE_VOLTAGE | CW_QUICK_STOP | CW_SWITCH_ON | CW_ENABLE_OPERATION
        }
        DriveRequest::QuickStop => CW_ENABLE_VOLTAGE,
        DriveRequest::FaultReset => CW_FAULT_RESET,
    }
}

/// The device-control command a controlword carries (CiA 402 table 28), as
/// the drive sees it. `previous` is the controlword of the previous cycle
/// (for the fault-reset edge).
pub const fn request_from_controlword(cw: u16, previous: u16) -> DriveRequest {
    if cw & CW_FAULT_RESET != 0 && previous & CW_FAULT_RESET == 0 {
        DriveRequest::FaultReset
    } else if cw & CW_ENABLE_VOLTAGE == 0 {
        DriveRequest::Disable
    } else if cw & CW_QUICK_STOP == 0 {
        DriveRequest::QuickStop
    } else if cw & CW_SWITCH_ON == 0 {
        DriveRequest::Shutdown
    } else if cw & CW_ENABLE_OPERATION == 0 {
        DriveRequest::SwitchOn
    } else {
        DriveRequest::EnableOperation
    }
}

/// A fault reset: the rising edge of controlword bit 7 (`previous` is the
/// previous cycle's controlword). It acts only in fault.
pub const fn fault_reset_edge(cw: u16, previous: u16) -> bool {
    cw & CW_FAULT_RESET != 0 && previous & CW_FAULT_RESET == 0
}

/// The device-control command of controlword bits 0–3 (CiA 402 table 28),
/// bit 7 aside: what a drive that is not in fault obeys. Controlword 0x80
/// is therefore "disable voltage" outside fault, not a no-op — bit 7 never
/// hides the command of bits 0–3 (see [`fault_reset_edge`] for fault).
pub const fn command_from_controlword(cw: u16) -> DriveRequest {
    if cw & CW_ENABLE_VOLTAGE == 0 {
        DriveRequest::Disable
    } else if cw & CW_QUICK_STOP == 0 {
        DriveRequest::QuickStop
    } else if cw & CW_SWITCH_ON == 0 {
        DriveRequest::Shutdown
    } else if cw & CW_ENABLE_OPERATION == 0 {
        DriveRequest::SwitchOn
    } else {
        DriveRequest::EnableOperation
    }
}

/// The request that moves a drive in `state` one step toward operation
/// enabled (the enable sequence of CiA 402: fault → fault reset →
/// switch on disabled → shutdown → ready → switch on → switched on → enable).
/// `None` when the drive is operation enabled already, or in a transient
/// state it leaves by itself (not ready, fault reaction).
pub const fn next_enable_step(state: DriveState) -> Option<DriveRequest> {
    match state {
        DriveState::Fault => Some(DriveRequest::FaultReset),
        DriveState::SwitchOnDisabled | DriveState::QuickStopActive => Some(DriveRequest::Shutdown),
        DriveState::ReadyToSwitchOn => Some(DriveRequest::SwitchOn),
        DriveState::SwitchedOn => Some(DriveRequest::EnableOperation),
        DriveState::OperationEnabled
        | DriveState::NotReadyToSwitchOn
        | DriveState::FaultReactionActive => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STATES: [DriveState; 8] = [
        DriveState::NotReadyToSwitchOn,
        DriveState::SwitchOnDisabled,
        DriveState::ReadyToSwitchOn,
        DriveState::SwitchedOn,
        DriveState::OperationEnabled,
        DriveState::QuickStopActive,
        DriveState::FaultReactionActive,
        DriveState::Fault,
    ];

    #[test]
    fn statusword_round_trips_with_any_flags() {
        for s in STATES {
            for flags in [
                0,
                SW_VOLTAGE_ENABLED,
                SW_WARNING | SW_REMOTE,
                SW_TARGET_REACHED | SW_FOLLOWING_ERROR,
                0xFF90,
            ] {
                assert_eq!(
                    state_from_statusword(statusword_for_state(s) | flags),
                    Some(s),
                    "{s:?} {flags:#x}"
                );
            }
        }
    }

    #[test]
    fn sync_echo_round_trips_and_leaves_the_state_alone() {
        for c in 0..=255u8 {
            for sw in [0x0237u16, 0x0218, 0xFFFF, 0x0000] {
                let e = with_sync_echo(sw, c);
                assert_eq!(sync_echo(e), c % 4);
                assert_eq!(e & !SW_SYNC_ECHO, sw & !SW_SYNC_ECHO);
                assert_eq!(state_from_statusword(e), state_from_statusword(sw));
            }
        }
        assert_eq!(with_sync_echo(0x0237, 3), 0xC237);
    }

    #[test]
    fn statusword_table_values_from_cia402() {
        // Typical values printed by drive manuals (CiA 402 table 30 with bit 4/9 set).
        assert_eq!(
            state_from_statusword(0x0250),
            Some(DriveState::SwitchOnDisabled)
        );
        assert_eq!(
            state_from_statusword(0x0231),
            Some(DriveState::ReadyToSwitchOn)
        );
        assert_eq!(state_from_statusword(0x0233), Some(DriveState::SwitchedOn));
        assert_eq!(
            state_from_statusword(0x0237),
            Some(DriveState::OperationEnabled)
        );
        assert_eq!(
            state_from_statusword(0x0217),
            Some(DriveState::QuickStopActive)
        );
        assert_eq!(state_from_statusword(0x0218), Some(DriveState::Fault));
        // 0x0001: ready bit without quick-stop bit 5 matches no state.
        assert_eq!(state_from_statusword(0x0001), None);
        assert_eq!(state_from_statusword(0x0003), None);
    }

    #[test]
    fn controlword_values_and_decoding() {
        assert_eq!(controlword_for(DriveRequest::Shutdown), 0x06);
        assert_eq!(controlword_for(DriveRequest::SwitchOn), 0x07);
        assert_eq!(controlword_for(DriveRequest::EnableOperation), 0x0F);
        assert_eq!(controlword_for(DriveRequest::QuickStop), 0x02);
        assert_eq!(controlword_for(DriveRequest::Disable), 0x00);
        assert_eq!(controlword_for(DriveRequest::FaultReset), 0x80);
        for r in [
            DriveRequest::Disable,
            DriveRequest::Shutdown,
            DriveRequest::SwitchOn,
            DriveRequest::EnableOperation,
            DriveRequest::QuickStop,
            DriveRequest::FaultReset,
        ] {
            assert_eq!(request_from_controlword(controlword_for(r), 0), r);
        }
        // Holding bit 7 high is not a second reset.
        assert_eq!(request_from_controlword(0x80, 0x80), DriveRequest::Disable);
        // Outside fault, bit 7 never hides bits 0–3: 0x80 is disable voltage,
        // 0x8F enable operation.
        assert!(fault_reset_edge(0x80, 0x0F));
        assert!(!fault_reset_edge(0x80, 0x80));
        assert_eq!(command_from_controlword(0x80), DriveRequest::Disable);
        assert_eq!(
            command_from_controlword(0x8F),
            DriveRequest::EnableOperation
        );
        assert_eq!(command_from_controlword(0x82), DriveRequest::QuickStop);
    }
}
