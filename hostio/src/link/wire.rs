//! The wire format: every sample is a [`Wire<T>`] payload (the hal message,
//! unchanged, `#[repr(transparent)]`) plus a [`WireHeader`] user header that
//! names the message type and layout, so that a publisher with a stale or
//! foreign layout is rejected per sample, not only when it opens the service.
//!
//! iceoryx2 itself refuses to open a service whose payload type name, size
//! or alignment differ from the creator's; the header catches what it cannot
//! see (a layout change that keeps size and name, a publisher that forgot to
//! fill the header).

use iceoryx2::prelude::ZeroCopySend;
use tandem_hal::msg::{
    BehaviourSet, HandoverCues, OperatorCommand, PlannerMessage, PlantTruth, Telemetry,
    VisionSummary,
};

/// Magic number of [`WireHeader::magic`]: `"TNDM"` little-endian.
pub const WIRE_MAGIC: u32 = u32::from_le_bytes(*b"TNDM");

/// The user header of every tandem sample. `#[repr(C)]`, 16 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C)]
pub struct WireHeader {
    /// [`WIRE_MAGIC`].
    pub magic: u32,
    /// The message kind ([`WireMessage::KIND`]).
    pub kind: u16,
    /// The layout version of that kind ([`WireMessage::LAYOUT`]).
    pub layout: u16,
    /// `size_of` the payload in bytes.
    pub size: u32,
    /// Padding, zero.
    pub reserved: u32,
}

// SAFETY: `WireHeader` is `#[repr(C)]` plain old data (four integers, no
// pointers, no references, no drop glue); every bit pattern is a valid value,
// so it can live in shared memory and be read by another process.
unsafe impl ZeroCopySend for WireHeader {
    unsafe fn type_name() -> &'static str {
        "tandem::WireHeader"
    }
}

impl WireHeader {
    /// The header a sender of `T` writes.
    pub const fn of<T: WireMessage>() -> Self {
        WireHeader {
            magic: WIRE_MAGIC,
            kind: T::KIND,
            layout: T::LAYOUT,
            size: core::mem::size_of::<T>() as u32,
            reserved: 0,
        }
    }
    /// Whether this header announces exactly `T`.
    pub fn matches<T: WireMessage>(&self) -> bool {
        *self == Self::of::<T>()
    }
}

/// A hal message that travels over iceoryx2.
pub trait WireMessage: Copy + core::fmt::Debug + 'static {
    /// Stable cross-language type name (Python uses the same string).
    const TYPE_NAME: &'static str;
    /// Message kind code in [`WireHeader::kind`].
    const KIND: u16;
    /// Layout version, bumped whenever the struct changes.
    const LAYOUT: u16;
}

impl WireMessage for VisionSummary {
    const TYPE_NAME: &'static str = "tandem::VisionSummary";
    const KIND: u16 = 1;
    const LAYOUT: u16 = 1;
}
impl WireMessage for PlannerMessage {
    const TYPE_NAME: &'static str = "tandem::PlannerMessage";
    const KIND: u16 = 2;
    /// 2: `layout`, `n_dofs`, 16 constraints of 8 DoFs (plan layouts 1
    /// and 2 in one struct, `tandem_hal::msg::plan_layout`).
    const LAYOUT: u16 = 2;
}
impl WireMessage for OperatorCommand {
    const TYPE_NAME: &'static str = "tandem::OperatorCommand";
    const KIND: u16 = 3;
    const LAYOUT: u16 = 1;
}
impl WireMessage for Telemetry {
    const TYPE_NAME: &'static str = "tandem::Telemetry";
    const KIND: u16 = 4;
    const LAYOUT: u16 = tandem_hal::msg::TELEMETRY_VERSION;
}
impl WireMessage for PlantTruth {
    const TYPE_NAME: &'static str = "tandem::PlantTruth";
    const KIND: u16 = 5;
    /// 2: `hand_velocity` added.
    const LAYOUT: u16 = 2;
}

impl WireMessage for BehaviourSet {
    const TYPE_NAME: &'static str = "tandem::BehaviourSet";
    const KIND: u16 = 7;
    const LAYOUT: u16 = tandem_hal::msg::BEHAVIOURS_VERSION;
}

impl WireMessage for HandoverCues {
    const TYPE_NAME: &'static str = "tandem::HandoverCues";
    const KIND: u16 = 6;
    const LAYOUT: u16 = 1;
}

/// A hal message as an iceoryx2 payload.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(transparent)]
pub struct Wire<T: WireMessage>(pub T);

// SAFETY: `Wire<T>` is `#[repr(transparent)]` over a hal message type. Every
// `WireMessage` is a `#[repr(C)]`, fixed-size struct of integers, floats and
// arrays of them (see `tandem_hal::msg`): plain old data with no pointers,
// references, heap ownership or drop glue, valid for every bit pattern of its
// integer fields (enumerations travel as raw codes). It is therefore
// meaningful in another process's address space.
unsafe impl<T: WireMessage> ZeroCopySend for Wire<T> {
    unsafe fn type_name() -> &'static str {
        T::TYPE_NAME
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_match_the_python_ctypes_structs() {
        // The sizes the Python example's ctypes structs have (checked there too).
        assert_eq!(core::mem::size_of::<WireHeader>(), 16);
        assert_eq!(core::mem::size_of::<VisionSummary>(), 56);
        assert_eq!(core::mem::align_of::<VisionSummary>(), 8);
        assert_eq!(core::mem::size_of::<Wire<VisionSummary>>(), 56);
        assert_eq!(core::mem::size_of::<PlantTruth>(), 128);
        // stamp u64, sequence u32, four u8 cues, force f64: no padding.
        assert_eq!(core::mem::size_of::<HandoverCues>(), 24);
        assert_eq!(core::mem::align_of::<HandoverCues>(), 8);
        // stamp, sequence u32 + 4 bytes, m_h, 8 × (target 32 + t_i 8 + id 4 + 4).
        assert_eq!(core::mem::size_of::<tandem_hal::msg::Behaviour>(), 48);
        assert_eq!(core::mem::size_of::<BehaviourSet>(), 24 + 8 * 48);
    }

    #[test]
    fn header_matches_only_its_own_kind() {
        let h = WireHeader::of::<VisionSummary>();
        assert!(h.matches::<VisionSummary>());
        assert!(!h.matches::<PlannerMessage>());
        let mut bad = h;
        bad.layout += 1;
        assert!(!bad.matches::<VisionSummary>());
    }
}
