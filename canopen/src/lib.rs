//! The joint-bus frame codec: a fixed-mapping subset of CANopen (CiA 301)
//! with the CiA 402 drive profile in cyclic synchronous position mode
//! (design §9), plus the force/torque sensor node, and the default SDO
//! protocol and server ([`sdo`]). The PDO layouts are the mappings
//! [`RPDO1_MAPPING`], [`TPDO1_MAPPING`] and [`WRENCH_MAPPING`] as a device's
//! objects 0x1600 / 0x1A00 state them.
//!
//! ## Nodes and COB-IDs
//!
//! Joint `j` (0-based, `j < MAX_JOINTS`) is node `j + 1`; the F/T sensor is
//! node [`FT_NODE_ID`]. COB-IDs: NMT `0x000`, SYNC `0x080`, EMCY
//! `0x080 + node`, TPDO1 `0x180 + node`, RPDO1 `0x200 + node`, heartbeat
//! `0x700 + node`; the default SDO of any node id 1…127 (request `0x600 +
//! node`, response `0x580 + node`, classic, 8 bytes: [`sdo`]) and the
//! heartbeat of any other node id (a master's: [`Message::OtherHeartbeat`]).
//! Any other identifier (TPDO2–4, RPDO2–4, other nodes' PDOs, extended
//! identifiers) is an [`DecodeError::UnknownCobId`].
//!
//! ## Fixed PDO mapping (little-endian, scaled integers)
//!
//! | frame | format | bytes | signals (offset: type × scale unit) |
//! |---|---|---|---|
//! | RPDO1 joint | FD | 12 | 0: controlword u16; 2: target position i32 × 1e-6 m; 6: velocity offset i32 × 1e-6 m/s; 10: torque offset i16 × 0.1 N |
//! | TPDO1 joint | FD | 12 | 0: statusword u16; 2: actual position i32 × 1e-6 m; 6: actual velocity i24 × 1e-5 m/s; 9: actual effort i24 × 1e-2 N |
//! | TPDO1 F/T | FD | 20 | 0/3/6: F_x/F_y/F_z i24 × 1e-3 N; 9/12/15: τ_x/τ_y/τ_z i24 × 1e-4 N·m; 18: status u8 (bit 0 fault); 19: counter u8 |
//! | EMCY | classic | 8 | 0: error code u16; 2: error register u8; 3–7: manufacturer bytes |
//! | heartbeat | classic | 1 | NMT state (0 boot-up, 4 stopped, 5 operational, 0x7F pre-operational) |
//! | NMT | classic | 2 | command, node (0 = all) |
//! | SYNC | classic | 0 or 1 | optional counter |
//! | SDO request / response | classic | 8 | CiA 301 default SDO ([`sdo`]) |
//!
//! The PDOs are CAN FD because the design §9 mapping (statusword, position,
//! velocity and effort; the six wrench components) needs more than 8 bytes
//! per frame, and because CAN FD's faster data phase is what makes 4 joints ×
//! 2 PDOs + F/T + SYNC fit in 1 ms (`bus/default.toml`, `tandem bus-load`).
//! Units are metres for prismatic joints; a revolute joint uses the same
//! counts as radians (and N·m for effort).
//!
//! Decoding is checked: a frame becomes a [`Message`] or a [`DecodeError`]
//! (extended or remote frame, unknown COB-ID, wrong length, FD where classic
//! is expected and the reverse, a value outside its range such as an
//! unknown NMT state or a statusword that matches no CiA 402 state). It never
//! panics. [`decode`] works with any [`embedded_can::Frame`]: a payload longer
//! than 8 bytes marks a CAN FD frame; [`decode_parts`] takes the FD flag
//! explicitly for backends that know it.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]
// Unit tests may unwrap, index and panic (the Cargo lints deny it everywhere else).
#![cfg_attr(
    test,
    allow(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod cia402;
pub mod frame;
pub mod sdo;

pub use frame::BusFrame;

use embedded_can::{Frame, Id, StandardId};
use tandem_hal::wrench::Wrench;

/// Joints the fixed mapping addresses (nodes 1 to 8).
pub const MAX_JOINTS: usize = 8;
/// Node id of the force/torque sensor.
pub const FT_NODE_ID: u8 = 0x10;

/// COB-ID of NMT.
pub const COB_NMT: u16 = 0x000;
/// COB-ID of SYNC.
pub const COB_SYNC: u16 = 0x080;
/// Function code of EMCY (+ node id).
pub const COB_EMCY: u16 = 0x080;
/// Function code of TPDO1 (+ node id).
pub const COB_TPDO1: u16 = 0x180;
/// Function code of RPDO1 (+ node id).
pub const COB_RPDO1: u16 = 0x200;
/// Function code of the heartbeat (+ node id).
pub const COB_HEARTBEAT: u16 = 0x700;

/// The joint RPDO1 mapping as CiA 301 object 0x1600 holds it (index << 16
/// | sub << 8 | bits): controlword 0x6040, target position 0x607A,
/// velocity offset 0x60B1, torque offset 0x60B2.
pub const RPDO1_MAPPING: [u32; 4] = [0x6040_0010, 0x607A_0020, 0x60B1_0020, 0x60B2_0010];
/// The joint TPDO1 mapping (object 0x1A00): statusword 0x6041, position
/// actual 0x6064, velocity actual 0x606C (24 bits), torque actual 0x6077
/// (24 bits).
pub const TPDO1_MAPPING: [u32; 4] = [0x6041_0010, 0x6064_0020, 0x606C_0018, 0x6077_0018];
/// The F/T node's TPDO1 mapping (object 0x1A00): 0x2200 sub 1–6 (F_x…τ_z,
/// 24 bits each), status 0x2201, counter 0x2202.
pub const WRENCH_MAPPING: [u32; 8] = [
    0x2200_0118,
    0x2200_0218,
    0x2200_0318,
    0x2200_0418,
    0x2200_0518,
    0x2200_0618,
    0x2201_0008,
    0x2202_0008,
];
/// 0x1000 of a CiA 402 drive: profile 402 (0x192) in the low 16 bits.
pub const DEVICE_PROFILE_402: u32 = 0x0192;
/// 0x1000 of the F/T node: CiA 404 measuring device (0x194) in the low 16 bits.
pub const DEVICE_PROFILE_404: u32 = 0x0194;

/// Payload bytes of a joint RPDO1.
pub const RPDO_LEN: usize = 12;
/// Payload bytes of a joint TPDO1.
pub const TPDO_LEN: usize = 12;
/// Payload bytes of the F/T TPDO1.
pub const WRENCH_LEN: usize = 20;
/// Payload bytes of an EMCY.
pub const EMCY_LEN: usize = 8;

/// Scale of positions: metres (or radians) per count.
pub const POSITION_SCALE: f64 = 1e-6;
/// Scale of the RPDO velocity offset: m/s per count.
pub const VELOCITY_OFFSET_SCALE: f64 = 1e-6;
/// Scale of the RPDO torque offset: N per count.
pub const TORQUE_OFFSET_SCALE: f64 = 0.1;
/// Scale of the TPDO actual velocity: m/s per count.
pub const VELOCITY_SCALE: f64 = 1e-5;
/// Scale of the TPDO actual effort: N per count.
pub const EFFORT_SCALE: f64 = 1e-2;
/// Scale of the F/T forces: N per count.
pub const FORCE_SCALE: f64 = 1e-3;
/// Scale of the F/T torques: N·m per count.
pub const TORQUE_SCALE: f64 = 1e-4;
/// F/T status bit 0: the sensor reports saturation or an internal fault.
pub const FT_STATUS_FAULT: u8 = 1;

const I24_MAX: i32 = (1 << 23) - 1;
const I24_MIN: i32 = -(1 << 23);

/// A node on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Node {
    /// Joint drive with this 0-based index (node id = index + 1).
    Joint(u8),
    /// The force/torque sensor.
    ForceTorque,
}

impl Node {
    /// The CANopen node id.
    pub const fn id(self) -> u8 {
        match self {
            Node::Joint(j) => j + 1,
            Node::ForceTorque => FT_NODE_ID,
        }
    }
    /// The node with this id, or `None` if the mapping has no such node.
    pub const fn from_id(id: u8) -> Option<Node> {
        if id >= 1 && id as usize <= MAX_JOINTS {
            Some(Node::Joint(id - 1))
        } else if id == FT_NODE_ID {
            Some(Node::ForceTorque)
        } else {
            None
        }
    }
}

/// NMT command specifier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtCommand {
    /// Start remote node (→ operational).
    Start = 0x01,
    /// Stop remote node.
    Stop = 0x02,
    /// Enter pre-operational.
    EnterPreOperational = 0x80,
    /// Reset node.
    ResetNode = 0x81,
    /// Reset communication.
    ResetCommunication = 0x82,
}

impl NmtCommand {
    /// Decode the command byte.
    pub const fn from_code(c: u8) -> Option<Self> {
        Some(match c {
            0x01 => NmtCommand::Start,
            0x02 => NmtCommand::Stop,
            0x80 => NmtCommand::EnterPreOperational,
            0x81 => NmtCommand::ResetNode,
            0x82 => NmtCommand::ResetCommunication,
            _ => return None,
        })
    }
}

/// NMT state reported in a heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtState {
    /// Boot-up message.
    BootUp = 0x00,
    /// Stopped.
    Stopped = 0x04,
    /// Operational (PDOs active).
    Operational = 0x05,
    /// Pre-operational.
    PreOperational = 0x7F,
}

impl NmtState {
    /// Decode the state byte.
    pub const fn from_code(c: u8) -> Option<Self> {
        Some(match c {
            0x00 => NmtState::BootUp,
            0x04 => NmtState::Stopped,
            0x05 => NmtState::Operational,
            0x7F => NmtState::PreOperational,
            _ => return None,
        })
    }
}

/// An emergency message (CiA 301 EMCY).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Emergency {
    /// Emergency error code (e.g. 0x8611 following error, 0x2310 over-current;
    /// 0x0000 = error reset / no error).
    pub code: u16,
    /// Error register (object 0x1001).
    pub register: u8,
    /// Manufacturer-specific bytes.
    pub manufacturer: [u8; 5],
}

/// EMCY error codes the simulated drives use (CiA 402 / CiA 301).
pub mod emcy_code {
    /// Error reset or no error.
    pub const NO_ERROR: u16 = 0x0000;
    /// Following error too large (CiA 402).
    pub const FOLLOWING_ERROR: u16 = 0x8611;
    /// Software position limit.
    pub const POSITION_LIMIT: u16 = 0x8612;
    /// Continuous over-current.
    pub const OVER_CURRENT: u16 = 0x2310;
    /// Heartbeat / life-guard error (communication).
    pub const HEARTBEAT: u16 = 0x8130;
    /// Protocol error: PDO not processed due to length error.
    pub const PDO_LENGTH: u16 = 0x8210;
    /// Generic error.
    pub const GENERIC: u16 = 0x1000;
    /// Velocity offset beyond the drive's maximum velocity (velocity speed
    /// controller, CiA 402).
    pub const VELOCITY_LIMIT: u16 = 0x8400;
    /// Torque offset beyond the drive's maximum torque (torque control, CiA 402).
    pub const TORQUE_LIMIT: u16 = 0x8300;
    /// Communication: the connection to the master was aborted (NMT stop or
    /// pre-operational while operation enabled, abort connection option 1).
    pub const COMMUNICATION: u16 = 0x8100;

    /// A short name for a code (`"unknown"` for codes not listed here).
    pub const fn name(code: u16) -> &'static str {
        match code {
            NO_ERROR => "no-error",
            FOLLOWING_ERROR => "following-error",
            POSITION_LIMIT => "position-limit",
            OVER_CURRENT => "over-current",
            HEARTBEAT => "heartbeat",
            PDO_LENGTH => "pdo-length",
            GENERIC => "generic",
            VELOCITY_LIMIT => "velocity-limit",
            TORQUE_LIMIT => "torque-limit",
            COMMUNICATION => "communication",
            _ => "unknown",
        }
    }
}

/// RPDO1 of a joint: the cyclic synchronous position set-point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointRpdo {
    /// CiA 402 controlword.
    pub controlword: u16,
    /// Target position (m or rad).
    pub target_position: f64,
    /// Velocity feed-forward (m/s or rad/s).
    pub velocity_offset: f64,
    /// Effort feed-forward (N or N·m).
    pub torque_offset: f64,
}

/// TPDO1 of a joint: status and actual values.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointTpdo {
    /// CiA 402 statusword.
    pub statusword: u16,
    /// Actual position.
    pub position: f64,
    /// Actual velocity.
    pub velocity: f64,
    /// Actual effort.
    pub effort: f64,
}

impl JointTpdo {
    /// The drive state the statusword shows (checked at decoding, so a
    /// decoded TPDO always has one).
    pub fn state(&self) -> Option<tandem_hal::joint::DriveState> {
        cia402::state_from_statusword(self.statusword)
    }
}

/// TPDO1 of the F/T sensor node.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WrenchTpdo {
    /// The wrench in the sensor frame.
    pub wrench: Wrench,
    /// Status bits ([`FT_STATUS_FAULT`]).
    pub status: u8,
    /// Sample counter, wrapping.
    pub counter: u8,
}

/// One decoded frame of the joint bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Message {
    /// NMT command to `node` (0 = all nodes).
    Nmt {
        /// The command.
        command: NmtCommand,
        /// Addressed node id, 0 for all.
        node: u8,
    },
    /// SYNC, with the optional counter.
    Sync(Option<u8>),
    /// Emergency from a node.
    Emcy {
        /// The sender.
        node: Node,
        /// The message.
        emcy: Emergency,
    },
    /// Heartbeat of a node.
    Heartbeat {
        /// The sender.
        node: Node,
        /// Its NMT state.
        state: NmtState,
    },
    /// Set-point to joint `joint` (0-based).
    Rpdo {
        /// Joint index.
        joint: u8,
        /// The PDO.
        pdo: JointRpdo,
    },
    /// Feedback of joint `joint` (0-based).
    Tpdo {
        /// Joint index.
        joint: u8,
        /// The PDO.
        pdo: JointTpdo,
    },
    /// A wrench sample of the F/T node.
    Wrench(WrenchTpdo),
    /// Heartbeat of a node outside the mapping (node id 1…127 other than
    /// the joints and the F/T node: e.g. a master's heartbeat).
    OtherHeartbeat {
        /// The sender's node id.
        id: u8,
        /// Its NMT state.
        state: NmtState,
    },
    /// An SDO request to node `node` (1…127, COB-ID `0x600 + node`); decode
    /// the 8 bytes with [`sdo::Request::decode`].
    SdoRequest {
        /// Addressed node id.
        node: u8,
        /// The frame's 8 bytes.
        data: [u8; 8],
    },
    /// An SDO response of node `node` (COB-ID `0x580 + node`); decode the
    /// 8 bytes with [`sdo::Response::decode`].
    SdoResponse {
        /// Answering node id.
        node: u8,
        /// The frame's 8 bytes.
        data: [u8; 8],
    },
}

/// Why a frame was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum DecodeError {
    /// A 29-bit identifier: the mapping uses 11-bit identifiers only.
    ExtendedId,
    /// A remote (RTR) frame.
    RemoteFrame,
    /// No message of the mapping has this COB-ID.
    UnknownCobId(u16),
    /// The payload length does not match the mapping.
    WrongLength {
        /// COB-ID of the frame.
        cob_id: u16,
        /// Expected payload bytes.
        expected: u8,
        /// Received payload bytes.
        got: u8,
    },
    /// A CAN FD frame where the mapping has a classic frame.
    FdWhereClassic(u16),
    /// A classic frame where the mapping has a CAN FD frame.
    ClassicWhereFd(u16),
    /// A field holds a value outside its range.
    OutOfRange {
        /// COB-ID of the frame.
        cob_id: u16,
        /// The offending signal.
        signal: &'static str,
    },
}

impl DecodeError {
    /// A short, stable name of the error class.
    pub const fn name(&self) -> &'static str {
        match self {
            DecodeError::ExtendedId => "extended-id",
            DecodeError::RemoteFrame => "remote-frame",
            DecodeError::UnknownCobId(_) => "unknown-cob-id",
            DecodeError::WrongLength { .. } => "wrong-length",
            DecodeError::FdWhereClassic(_) => "fd-where-classic",
            DecodeError::ClassicWhereFd(_) => "classic-where-fd",
            DecodeError::OutOfRange { .. } => "out-of-range",
        }
    }
}

impl core::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DecodeError::ExtendedId => f.write_str("extended identifier"),
            DecodeError::RemoteFrame => f.write_str("remote frame"),
            DecodeError::UnknownCobId(id) => write!(f, "unknown COB-ID {id:#05x}"),
            DecodeError::WrongLength {
                cob_id,
                expected,
                got,
            } => {
                write!(
                    f,
                    "COB-ID {cob_id:#05x}: {got} payload bytes, expected {expected}"
                )
            }
            DecodeError::FdWhereClassic(id) => write!(
                f,
                "COB-ID {id:#05x}: CAN FD frame where classic is expected"
            ),
            DecodeError::ClassicWhereFd(id) => write!(
                f,
                "COB-ID {id:#05x}: classic frame where CAN FD is expected"
            ),
            DecodeError::OutOfRange { cob_id, signal } => {
                write!(f, "COB-ID {cob_id:#05x}: {signal} out of range")
            }
        }
    }
}

impl core::error::Error for DecodeError {}

impl tandem_hal::Error for DecodeError {
    fn kind(&self) -> tandem_hal::ErrorKind {
        tandem_hal::ErrorKind::Malformed
    }
}

/// Why a message could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum EncodeError {
    /// A value is not finite or does not fit its field.
    OutOfRange(&'static str),
    /// The node id or joint index is not in the mapping.
    BadNode,
    /// The frame type cannot hold this frame (e.g. a classic-only type and
    /// a CAN FD message).
    FrameType,
}

impl core::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EncodeError::OutOfRange(s) => write!(f, "{s} is not finite or out of range"),
            EncodeError::BadNode => f.write_str("node not in the mapping"),
            EncodeError::FrameType => f.write_str("frame type cannot carry this frame"),
        }
    }
}

impl core::error::Error for EncodeError {}

impl tandem_hal::Error for EncodeError {
    fn kind(&self) -> tandem_hal::ErrorKind {
        tandem_hal::ErrorKind::Malformed
    }
}

/// An encoded frame before it is put into a concrete frame type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Encoded {
    /// 11-bit COB-ID.
    pub cob_id: u16,
    /// True for a CAN FD frame.
    pub fd: bool,
    /// Payload bytes used.
    pub len: usize,
    /// Payload.
    pub data: [u8; 64],
}

impl Encoded {
    /// The payload.
    pub fn payload(&self) -> &[u8] {
        self.data.get(..self.len).unwrap_or(&[])
    }
    /// Into any [`embedded_can::Frame`]. Types that infer CAN FD from the
    /// payload length (socketcan's `CanAnyFrame`, [`BusFrame`]) get the
    /// right format; a classic-only type refuses FD payloads.
    pub fn to_frame<F: Frame>(&self) -> Result<F, EncodeError> {
        let id = StandardId::new(self.cob_id).ok_or(EncodeError::BadNode)?;
        F::new(id, self.payload()).ok_or(EncodeError::FrameType)
    }
}

fn quantise(
    v: f64,
    scale: f64,
    min: i64,
    max: i64,
    signal: &'static str,
) -> Result<i64, EncodeError> {
    if !v.is_finite() {
        return Err(EncodeError::OutOfRange(signal));
    }
    let q = libm::round(v / scale);
    if q < min as f64 || q > max as f64 {
        return Err(EncodeError::OutOfRange(signal));
    }
    Ok(q as i64)
}

/// A CANopen node id (1…127).
fn any_node(id: u8) -> Result<u8, EncodeError> {
    if (1..=127).contains(&id) {
        Ok(id)
    } else {
        Err(EncodeError::BadNode)
    }
}

fn put(buf: &mut [u8; 64], at: usize, bytes: &[u8]) {
    if let Some(dst) = buf.get_mut(at..at + bytes.len()) {
        dst.copy_from_slice(bytes);
    }
}

fn put_i24(buf: &mut [u8; 64], at: usize, v: i64) {
    let b = (v as i32).to_le_bytes();
    put(buf, at, b.get(..3).unwrap_or(&[0, 0, 0]));
}

fn get_u16(d: &[u8], at: usize) -> u16 {
    let mut b = [0u8; 2];
    if let Some(s) = d.get(at..at + 2) {
        b.copy_from_slice(s);
    }
    u16::from_le_bytes(b)
}

fn get_i16(d: &[u8], at: usize) -> i16 {
    get_u16(d, at) as i16
}

fn get_i32(d: &[u8], at: usize) -> i32 {
    let mut b = [0u8; 4];
    if let Some(s) = d.get(at..at + 4) {
        b.copy_from_slice(s);
    }
    i32::from_le_bytes(b)
}

fn get_i24(d: &[u8], at: usize) -> i32 {
    let mut b = [0u8; 4];
    if let Some(s) = d.get(at..at + 3) {
        if let Some(dst) = b.get_mut(1..4) {
            dst.copy_from_slice(s);
        }
    }
    // Little-endian 24 bits shifted into the top of an i32, then arithmetic shift back.
    i32::from_le_bytes(b) >> 8
}

fn get_u8(d: &[u8], at: usize) -> u8 {
    d.get(at).copied().unwrap_or(0)
}

impl Message {
    /// The COB-ID this message travels on.
    pub fn cob_id(&self) -> Result<u16, EncodeError> {
        let joint_node = |j: u8| -> Result<u16, EncodeError> {
            if usize::from(j) < MAX_JOINTS {
                Ok(u16::from(j) + 1)
            } else {
                Err(EncodeError::BadNode)
            }
        };
        Ok(match *self {
            Message::Nmt { .. } => COB_NMT,
            Message::Sync(_) => COB_SYNC,
            Message::Emcy { node, .. } => {
                COB_EMCY + u16::from(Node::from_id(node.id()).ok_or(EncodeError::BadNode)?.id())
            }
            Message::Heartbeat { node, .. } => {
                COB_HEARTBEAT
                    + u16::from(Node::from_id(node.id()).ok_or(EncodeError::BadNode)?.id())
            }
            Message::Rpdo { joint, .. } => COB_RPDO1 + joint_node(joint)?,
            Message::Tpdo { joint, .. } => COB_TPDO1 + joint_node(joint)?,
            Message::Wrench(_) => COB_TPDO1 + u16::from(FT_NODE_ID),
            Message::OtherHeartbeat { id, .. } => COB_HEARTBEAT + u16::from(any_node(id)?),
            Message::SdoRequest { node, .. } => sdo::COB_SDO_RX + u16::from(any_node(node)?),
            Message::SdoResponse { node, .. } => sdo::COB_SDO_TX + u16::from(any_node(node)?),
        })
    }

    /// Encode into COB-ID and payload.
    pub fn encode(&self) -> Result<Encoded, EncodeError> {
        let cob_id = self.cob_id()?;
        let mut d = [0u8; 64];
        let (len, fd) = match *self {
            Message::Nmt { command, node } => {
                d[0] = command as u8;
                d[1] = node;
                (2, false)
            }
            Message::Sync(None) => (0, false),
            Message::Sync(Some(c)) => {
                d[0] = c;
                (1, false)
            }
            Message::Emcy { emcy, .. } => {
                put(&mut d, 0, &emcy.code.to_le_bytes());
                d[2] = emcy.register;
                put(&mut d, 3, &emcy.manufacturer);
                (EMCY_LEN, false)
            }
            Message::Heartbeat { state, .. } | Message::OtherHeartbeat { state, .. } => {
                d[0] = state as u8;
                (1, false)
            }
            Message::SdoRequest { data, .. } | Message::SdoResponse { data, .. } => {
                put(&mut d, 0, &data);
                (sdo::SDO_LEN, false)
            }
            Message::Rpdo { pdo, .. } => {
                put(&mut d, 0, &pdo.controlword.to_le_bytes());
                let p = quantise(
                    pdo.target_position,
                    POSITION_SCALE,
                    i32::MIN.into(),
                    i32::MAX.into(),
                    "target_position",
                )?;
                put(&mut d, 2, &(p as i32).to_le_bytes());
                let v = quantise(
                    pdo.velocity_offset,
                    VELOCITY_OFFSET_SCALE,
                    i32::MIN.into(),
                    i32::MAX.into(),
                    "velocity_offset",
                )?;
                put(&mut d, 6, &(v as i32).to_le_bytes());
                let t = quantise(
                    pdo.torque_offset,
                    TORQUE_OFFSET_SCALE,
                    i16::MIN.into(),
                    i16::MAX.into(),
                    "torque_offset",
                )?;
                put(&mut d, 10, &(t as i16).to_le_bytes());
                (RPDO_LEN, true)
            }
            Message::Tpdo { pdo, .. } => {
                if cia402::state_from_statusword(pdo.statusword).is_none() {
                    return Err(EncodeError::OutOfRange("statusword"));
                }
                put(&mut d, 0, &pdo.statusword.to_le_bytes());
                let p = quantise(
                    pdo.position,
                    POSITION_SCALE,
                    i32::MIN.into(),
                    i32::MAX.into(),
                    "position",
                )?;
                put(&mut d, 2, &(p as i32).to_le_bytes());
                let v = quantise(
                    pdo.velocity,
                    VELOCITY_SCALE,
                    I24_MIN.into(),
                    I24_MAX.into(),
                    "velocity",
                )?;
                put_i24(&mut d, 6, v);
                let e = quantise(
                    pdo.effort,
                    EFFORT_SCALE,
                    I24_MIN.into(),
                    I24_MAX.into(),
                    "effort",
                )?;
                put_i24(&mut d, 9, e);
                (TPDO_LEN, true)
            }
            Message::Wrench(w) => {
                const NAMES: [&str; 6] = [
                    "force_x", "force_y", "force_z", "torque_x", "torque_y", "torque_z",
                ];
                for (i, (v, name)) in w.wrench.to_array().iter().zip(NAMES).enumerate() {
                    let scale = if i < 3 { FORCE_SCALE } else { TORQUE_SCALE };
                    let q = quantise(*v, scale, I24_MIN.into(), I24_MAX.into(), name)?;
                    put_i24(&mut d, 3 * i, q);
                }
                if w.status & !FT_STATUS_FAULT != 0 {
                    return Err(EncodeError::OutOfRange("status"));
                }
                d[18] = w.status;
                d[19] = w.counter;
                (WRENCH_LEN, true)
            }
        };
        Ok(Encoded {
            cob_id,
            fd,
            len,
            data: d,
        })
    }

    /// Encode into any [`embedded_can::Frame`] (see [`Encoded::to_frame`]).
    pub fn to_frame<F: Frame>(&self) -> Result<F, EncodeError> {
        self.encode()?.to_frame()
    }
}

/// Decode any [`embedded_can::Frame`]; a payload of more than 8 bytes is
/// taken as CAN FD.
pub fn decode<F: Frame>(frame: &F) -> Result<Message, DecodeError> {
    let data = frame.data();
    decode_parts(frame.id(), frame.is_remote_frame(), data.len() > 8, data)
}

/// Decode a frame given its parts; `fd` says whether it is a CAN FD frame.
pub fn decode_parts(id: Id, remote: bool, fd: bool, data: &[u8]) -> Result<Message, DecodeError> {
    let cob = match id {
        Id::Standard(s) => s.as_raw(),
        Id::Extended(_) => return Err(DecodeError::ExtendedId),
    };
    if remote {
        return Err(DecodeError::RemoteFrame);
    }
    let function = cob & 0x780;
    let node_id = (cob & 0x07F) as u8;
    let classic = |expected: &[usize]| -> Result<(), DecodeError> {
        if fd {
            return Err(DecodeError::FdWhereClassic(cob));
        }
        if expected.contains(&data.len()) {
            Ok(())
        } else {
            Err(DecodeError::WrongLength {
                cob_id: cob,
                expected: expected.last().copied().unwrap_or(0) as u8,
                got: data.len().min(255) as u8,
            })
        }
    };
    let fd_len = |expected: usize| -> Result<(), DecodeError> {
        if !fd {
            return Err(DecodeError::ClassicWhereFd(cob));
        }
        if data.len() == expected {
            Ok(())
        } else {
            Err(DecodeError::WrongLength {
                cob_id: cob,
                expected: expected as u8,
                got: data.len().min(255) as u8,
            })
        }
    };
    let out_of_range = |signal| DecodeError::OutOfRange {
        cob_id: cob,
        signal,
    };
    if cob == COB_NMT {
        classic(&[2])?;
        let command = NmtCommand::from_code(get_u8(data, 0)).ok_or(out_of_range("nmt_command"))?;
        let node = get_u8(data, 1);
        if node != 0 && Node::from_id(node).is_none() {
            return Err(out_of_range("nmt_node"));
        }
        return Ok(Message::Nmt { command, node });
    }
    if cob == COB_SYNC {
        classic(&[0, 1])?;
        return Ok(Message::Sync(data.first().copied()));
    }
    // The default SDO and the heartbeat of any node id 1…127.
    if node_id != 0 && matches!(function, sdo::COB_SDO_RX | sdo::COB_SDO_TX) {
        classic(&[sdo::SDO_LEN])?;
        let mut bytes = [0u8; 8];
        if let Some(s) = data.get(..8) {
            bytes.copy_from_slice(s);
        }
        return Ok(if function == sdo::COB_SDO_RX {
            Message::SdoRequest {
                node: node_id,
                data: bytes,
            }
        } else {
            Message::SdoResponse {
                node: node_id,
                data: bytes,
            }
        });
    }
    if node_id != 0 && function == COB_HEARTBEAT && Node::from_id(node_id).is_none() {
        classic(&[1])?;
        let state = NmtState::from_code(get_u8(data, 0)).ok_or(out_of_range("nmt_state"))?;
        return Ok(Message::OtherHeartbeat { id: node_id, state });
    }
    let node = Node::from_id(node_id).ok_or(DecodeError::UnknownCobId(cob))?;
    match (function, node) {
        (COB_EMCY, _) => {
            classic(&[EMCY_LEN])?;
            let mut manufacturer = [0u8; 5];
            if let Some(s) = data.get(3..8) {
                manufacturer.copy_from_slice(s);
            }
            Ok(Message::Emcy {
                node,
                emcy: Emergency {
                    code: get_u16(data, 0),
                    register: get_u8(data, 2),
                    manufacturer,
                },
            })
        }
        (COB_HEARTBEAT, _) => {
            classic(&[1])?;
            let state = NmtState::from_code(get_u8(data, 0)).ok_or(out_of_range("nmt_state"))?;
            Ok(Message::Heartbeat { node, state })
        }
        (COB_RPDO1, Node::Joint(joint)) => {
            fd_len(RPDO_LEN)?;
            Ok(Message::Rpdo {
                joint,
                pdo: JointRpdo {
                    controlword: get_u16(data, 0),
                    target_position: f64::from(get_i32(data, 2)) * POSITION_SCALE,
                    velocity_offset: f64::from(get_i32(data, 6)) * VELOCITY_OFFSET_SCALE,
                    torque_offset: f64::from(get_i16(data, 10)) * TORQUE_OFFSET_SCALE,
                },
            })
        }
        (COB_TPDO1, Node::Joint(joint)) => {
            fd_len(TPDO_LEN)?;
            let statusword = get_u16(data, 0);
            if cia402::state_from_statusword(statusword).is_none() {
                return Err(out_of_range("statusword"));
            }
            Ok(Message::Tpdo {
                joint,
                pdo: JointTpdo {
                    statusword,
                    position: f64::from(get_i32(data, 2)) * POSITION_SCALE,
                    velocity: f64::from(get_i24(data, 6)) * VELOCITY_SCALE,
                    effort: f64::from(get_i24(data, 9)) * EFFORT_SCALE,
                },
            })
        }
        (COB_TPDO1, Node::ForceTorque) => {
            fd_len(WRENCH_LEN)?;
            let mut a = [0.0; 6];
            for (i, v) in a.iter_mut().enumerate() {
                let scale = if i < 3 { FORCE_SCALE } else { TORQUE_SCALE };
                *v = f64::from(get_i24(data, 3 * i)) * scale;
            }
            let status = get_u8(data, 18);
            if status & !FT_STATUS_FAULT != 0 {
                return Err(out_of_range("ft_status"));
            }
            Ok(Message::Wrench(WrenchTpdo {
                wrench: Wrench::from_array(a),
                status,
                counter: get_u8(data, 19),
            }))
        }
        _ => Err(DecodeError::UnknownCobId(cob)),
    }
}

#[cfg(test)]
mod tests;
