//! The kernel side of the joint bus: [`CanJointBus`] implements
//! [`tandem_hal::JointBus`] over any [`BusPort`].
//!
//! - Start-up ([`CanJointBus::start`], before the control loop): wait for
//!   every joint's heartbeat; commission each drive over its default SDO
//!   ([`JointBusConfig::commission`]: 0x1000 must be a CiA 402 device,
//!   0x1018 identity read and logged, the RPDO1/TPDO1 mapping 0x1600/0x1A00
//!   and COB-IDs 0x1400/0x1800 must be the codec's,
//!   [`tandem_canopen::RPDO1_MAPPING`] / [`tandem_canopen::TPDO1_MAPPING`];
//!   then 0x6060 = 8 (cyclic synchronous position) and 0x1017 = the producer
//!   heartbeat time are written; with [`JointBusConfig::commission_ft`] the
//!   F/T node too (CiA 404, its wrench TPDO1, 0x1017); any difference is a
//!   [`JointBusError::Commissioning`] naming the node and the object); NMT
//!   start; then the CiA 402 enable sequence (fault reset → shutdown →
//!   switch on → enable operation, one step per 1 ms SYNC cycle, set-point =
//!   the actual position so nothing jumps).
//! - Every cycle, [`JointBus::write`](tandem_hal::JointBus::write): one RPDO1 per joint, then SYNC.
//!   [`JointBus::read`](tandem_hal::JointBus::read) (next cycle): drain the bus; each joint's TPDO1 must
//!   have arrived since the last SYNC — a joint that misses this deadline K
//!   cycles in a row, a heartbeat older than the heartbeat timeout, an EMCY,
//!   a drive in fault, bus-off, or more error frames than the threshold
//!   latch a [`BusFault`] with its reason; from then on every RPDO is a
//!   quick stop, and `read` returns the fault (feedback is still filled in)
//!   until [`CanJointBus::reset`].
//! - Bad frames (wrong length, unknown COB-ID, FD where classic expected,
//!   values out of range), duplicated or late feedback and commands that
//!   cannot be encoded are counted in [`BusCounters`] and ignored.
//! - Late versus on time: each SYNC carries the CiA 301 SYNC counter
//!   (1…240) and the drives echo its two low bits in statusword bits 14–15
//!   ([`tandem_canopen::cia402::SW_SYNC_ECHO`]). A TPDO that answers
//!   an earlier SYNC than the latest — by its echo and the order of the
//!   joint's answers, [`answered_sync`] — is *late* (counted, ignored, and
//!   its SYNC's deadline was missed), not this cycle's feedback.
//!   A second on-time TPDO of a joint within one cycle is a *duplicate*.
//!   Without the echo ([`JointBusConfig::sync_counter`] off) a late TPDO
//!   cannot be told from an on-time one and is taken as the next cycle's.

use super::{monotonic_ns, BusPort, PortError};
use std::time::Duration;
use tandem_canopen::cia402::{self, controlword_for, next_enable_step};
use tandem_canopen::sdo::{AbortCode, Request, Response};
use tandem_canopen::{
    decode_parts, BusFrame, DecodeError, JointRpdo, Message, NmtCommand, NmtState, Node,
};
use tandem_hal::{DriveRequest, DriveState, ErrorKind, Instant, JointCommand, JointFeedback};

/// Configuration of the kernel-side joint bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointBusConfig {
    /// Joints (nodes 1…n).
    pub joints: usize,
    /// K: consecutive missed feedback deadlines that fault a joint.
    pub deadline_misses: u32,
    /// Heartbeat consumer timeout.
    pub heartbeat_timeout: Duration,
    /// Error frames tolerated before a fault.
    pub error_frame_threshold: u32,
    /// Time allowed for NMT start and the enable sequence.
    pub start_timeout: Duration,
    /// Send the SYNC counter and match each TPDO to its SYNC by the echo in
    /// statusword bits 14–15 (tandem's simulated drives echo it). Turn off
    /// for drives that do not: SYNC goes out without a counter and any TPDO
    /// after a SYNC is taken as its answer.
    pub sync_counter: bool,
    /// Commission every drive over SDO in [`CanJointBus::start`] (device
    /// type, identity, PDO mapping, mode of operation, producer heartbeat).
    /// Turn off for drives without an SDO server.
    pub commission: bool,
    /// The producer heartbeat time commissioning writes to 0x1017 (whole
    /// ms; must be shorter than `heartbeat_timeout`).
    pub producer_heartbeat: Duration,
    /// How long commissioning waits for each SDO answer.
    pub sdo_timeout: Duration,
    /// Commissioning also checks the F/T sensor node ([`tandem_canopen::FT_NODE_ID`]):
    /// 0x1000 a CiA 404 device, the wrench TPDO1 COB-ID and mapping
    /// [`tandem_canopen::WRENCH_MAPPING`], and writes its 0x1017.
    pub commission_ft: bool,
}

impl Default for JointBusConfig {
    fn default() -> Self {
        JointBusConfig {
            joints: 4,
            deadline_misses: 3,
            heartbeat_timeout: Duration::from_millis(250),
            error_frame_threshold: 16,
            start_timeout: Duration::from_secs(5),
            sync_counter: true,
            commission: true,
            producer_heartbeat: Duration::from_millis(100),
            sdo_timeout: Duration::from_secs(1),
            commission_ft: false,
        }
    }
}

/// Why the bus latched a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum BusFault {
    /// Joint's feedback missed its deadline this many cycles in a row.
    FeedbackDeadline {
        /// Joint index.
        joint: usize,
        /// Consecutive misses.
        misses: u32,
    },
    /// No heartbeat from this node within the timeout.
    HeartbeatLost {
        /// Node id.
        node: u8,
    },
    /// A node reports an NMT state other than operational.
    NodeNotOperational {
        /// Node id.
        node: u8,
    },
    /// EMCY from a drive.
    Emergency {
        /// Joint index.
        joint: usize,
        /// EMCY error code.
        code: u16,
        /// Error register.
        register: u8,
    },
    /// The drive's statusword shows fault (reaction) without an EMCY.
    DriveFault {
        /// Joint index.
        joint: usize,
    },
    /// The CAN controller is bus-off.
    BusOff,
    /// More error frames than the threshold.
    ErrorFrames {
        /// Error frames seen.
        count: u32,
    },
    /// Start-up did not finish in time.
    StartTimeout {
        /// Joints not operation enabled (bit j = joint j).
        pending: u32,
    },
}

impl BusFault {
    /// The HAL error kind of this fault.
    pub fn kind(&self) -> ErrorKind {
        match self {
            BusFault::FeedbackDeadline { .. } | BusFault::StartTimeout { .. } => ErrorKind::Timeout,
            BusFault::HeartbeatLost { .. } | BusFault::NodeNotOperational { .. } => {
                ErrorKind::Disconnected
            }
            BusFault::Emergency { .. }
            | BusFault::DriveFault { .. }
            | BusFault::BusOff
            | BusFault::ErrorFrames { .. } => ErrorKind::Device,
        }
    }
}

impl std::fmt::Display for BusFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BusFault::FeedbackDeadline { joint, misses } => write!(
                f,
                "joint {joint}: feedback missed {misses} deadlines in a row"
            ),
            BusFault::HeartbeatLost { node } => write!(f, "node {node}: heartbeat lost"),
            BusFault::NodeNotOperational { node } => write!(f, "node {node}: not NMT operational"),
            BusFault::Emergency {
                joint,
                code,
                register,
            } => write!(
                f,
                "joint {joint}: EMCY {code:#06x} ({}), error register {register:#04x}",
                tandem_canopen::emcy_code::name(*code)
            ),
            BusFault::DriveFault { joint } => write!(f, "joint {joint}: drive in fault"),
            BusFault::BusOff => f.write_str("bus off"),
            BusFault::ErrorFrames { count } => write!(f, "{count} error frames"),
            BusFault::StartTimeout { pending } => {
                write!(f, "start-up timed out (joints pending: {pending:#b})")
            }
        }
    }
}

/// An error of [`CanJointBus`].
#[derive(Debug)]
#[non_exhaustive]
pub enum JointBusError {
    /// A latched fault (see [`BusFault`]).
    Fault(BusFault),
    /// A command could not be encoded (non-finite or out of range); that
    /// joint's set-point was not sent.
    BadCommand {
        /// Joint index.
        joint: usize,
    },
    /// The number of commands or feedback slots is not the number of joints.
    JointCount {
        /// Expected.
        expected: usize,
        /// Given.
        got: usize,
    },
    /// The transport's queue is full; frames were dropped.
    TxFull,
    /// The transport failed.
    Port(String),
    /// Commissioning over SDO: the device at `node` differs from what the
    /// bus expects at object `index`:`sub`, or does not answer.
    Commissioning {
        /// Node id.
        node: u8,
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
        /// What is wrong.
        problem: CommissionProblem,
    },
}

/// What commissioning found wrong with one object of a device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommissionProblem {
    /// No SDO answer within the timeout.
    NoAnswer,
    /// The device aborted the transfer.
    Abort(AbortCode),
    /// The value differs from the expected one.
    Differs {
        /// What the bus expects.
        expected: u32,
        /// What the device has.
        got: u32,
    },
    /// An answer that is not the expedited one expected.
    BadResponse,
}

impl std::fmt::Display for CommissionProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CommissionProblem::NoAnswer => f.write_str("no SDO answer"),
            CommissionProblem::Abort(c) => write!(f, "{c}"),
            CommissionProblem::Differs { expected, got } => {
                write!(f, "expected {expected:#010x}, the device has {got:#010x}")
            }
            CommissionProblem::BadResponse => f.write_str("unexpected SDO answer"),
        }
    }
}

impl std::fmt::Display for JointBusError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            JointBusError::Fault(b) => write!(f, "joint bus fault: {b}"),
            JointBusError::BadCommand { joint } => {
                write!(f, "joint {joint}: command not encodable")
            }
            JointBusError::JointCount { expected, got } => {
                write!(f, "{got} joints given, bus has {expected}")
            }
            JointBusError::TxFull => f.write_str("transmit queue full"),
            JointBusError::Port(e) => write!(f, "bus transport: {e}"),
            JointBusError::Commissioning {
                node,
                index,
                sub,
                problem,
            } => write!(
                f,
                "commissioning node {node} (joint {}), object {index:#06x}:{sub:02x}: {problem}",
                node.saturating_sub(1)
            ),
        }
    }
}

impl std::error::Error for JointBusError {}

/// Object `index:sub` of `node` holds `got` where commissioning expects
/// `expected`.
fn differs(node: u8, index: u16, sub: u8, expected: u32, got: u32) -> JointBusError {
    JointBusError::Commissioning {
        node,
        index,
        sub,
        problem: CommissionProblem::Differs { expected, got },
    }
}

impl tandem_hal::Error for JointBusError {
    fn kind(&self) -> ErrorKind {
        match self {
            JointBusError::Fault(b) => b.kind(),
            JointBusError::BadCommand { .. } => ErrorKind::Malformed,
            JointBusError::JointCount { .. } => ErrorKind::Unsupported,
            JointBusError::TxFull => ErrorKind::Overflow,
            JointBusError::Port(_) => ErrorKind::Other,
            JointBusError::Commissioning {
                problem: CommissionProblem::NoAnswer,
                ..
            } => ErrorKind::Timeout,
            JointBusError::Commissioning { .. } => ErrorKind::Unsupported,
        }
    }
}

/// Counters of everything the bus ignored or noticed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct BusCounters {
    /// Cycles (SYNCs sent).
    pub cycles: u64,
    /// Frames received.
    pub received: u64,
    /// TPDOs received in time.
    pub feedback: u64,
    /// Frames with a wrong length.
    pub wrong_length: u64,
    /// Frames with an unknown COB-ID (or extended / remote).
    pub unknown_id: u64,
    /// FD frames where classic is expected, or the reverse.
    pub wrong_format: u64,
    /// Frames with a value out of range.
    pub out_of_range: u64,
    /// A second on-time TPDO of one joint within one cycle (ignored).
    pub duplicates: u64,
    /// TPDOs answering an earlier SYNC than the latest, by their SYNC-counter
    /// echo (ignored; that SYNC's deadline was missed).
    pub late: u64,
    /// Deadline misses (all joints).
    pub deadline_misses: u64,
    /// Error frames.
    pub error_frames: u64,
    /// Frames lost by the transport (ring overrun).
    pub lost: u64,
    /// Frames that could not be sent.
    pub tx_dropped: u64,
    /// Commands rejected (not encodable).
    pub bad_commands: u64,
}

#[derive(Debug, Clone, Copy, Default)]
struct JointSlot {
    feedback: JointFeedback,
    seen_once: bool,
    this_cycle: bool,
    misses: u32,
    last_heartbeat: Option<u64>,
    nmt: Option<NmtState>,
    round_trip_ns: Option<u64>,
    /// Sequence number (1, 2, … = `BusCounters::cycles` when it was sent)
    /// of the SYNC this joint's latest TPDO answered, when known.
    answered: Option<u64>,
}

/// Which SYNC (sequence number, 1, 2, …) a TPDO with the two-bit SYNC-counter
/// echo `echo` answers, given the latest SYNC sent, `latest`, and the SYNC the
/// joint's previous TPDO answered, `previous`. `None`: a second answer to
/// `previous` (a duplicate).
///
/// The counter runs 1…240 and 240 is a multiple of 4, so the echo of SYNC
/// number s is s mod 4. A drive answers its SYNCs in order, one TPDO each,
/// so the answer after `previous` is the next SYNC with that echo
/// (`previous` + 1 normally; + 2 or + 3 if the drive skipped some) — which
/// tells a backlog of answers after a stall (the drive had missed 4 or more
/// SYNCs, and then answers them all) from on-time ones although the echo
/// repeats every 4 SYNCs. Without a usable `previous` (the first TPDO, or
/// one that would answer a SYNC not sent yet) it answers the latest SYNC
/// with that echo.
pub fn answered_sync(echo: u8, latest: u64, previous: Option<u64>) -> Option<u64> {
    let echo = u64::from(echo & 0b11);
    if let Some(p) = previous {
        let d = (echo + 4 - p % 4) % 4;
        if d == 0 {
            return None;
        }
        if p + d <= latest {
            return Some(p + d);
        }
    }
    let k = (latest % 4 + 4 - echo) % 4;
    Some(latest.saturating_sub(k))
}

/// [`tandem_hal::JointBus`] over CANopen / CiA 402 on a [`BusPort`].
pub struct CanJointBus<P: BusPort> {
    port: P,
    cfg: JointBusConfig,
    joints: Vec<JointSlot>,
    counters: BusCounters,
    fault: Option<BusFault>,
    sync_at: Option<u64>,
    started_at: u64,
    /// The latest SDO response (node, bytes), for the commissioning client.
    sdo_reply: Option<(u8, [u8; 8])>,
}

impl<P: BusPort> CanJointBus<P> {
    /// A bus over `port` (nothing is sent until [`Self::start`]).
    pub fn new(port: P, cfg: JointBusConfig) -> anyhow::Result<Self> {
        anyhow::ensure!(
            cfg.joints >= 1 && cfg.joints <= tandem_canopen::MAX_JOINTS,
            "joints must be 1…8"
        );
        anyhow::ensure!(cfg.deadline_misses >= 1, "deadline_misses must be ≥ 1");
        anyhow::ensure!(
            !cfg.commission
                || (cfg.producer_heartbeat < cfg.heartbeat_timeout
                    && cfg.producer_heartbeat.as_millis() >= 1
                    && cfg.producer_heartbeat.as_millis() <= u128::from(u16::MAX)),
            "producer_heartbeat ({:?}) must be 1…65535 ms and shorter than heartbeat_timeout ({:?})",
            cfg.producer_heartbeat,
            cfg.heartbeat_timeout
        );
        Ok(CanJointBus {
            port,
            joints: vec![JointSlot::default(); cfg.joints],
            cfg,
            counters: BusCounters::default(),
            fault: None,
            sync_at: None,
            started_at: monotonic_ns(),
            sdo_reply: None,
        })
    }

    /// The counters.
    pub fn counters(&self) -> BusCounters {
        let mut c = self.counters;
        c.lost = self.port.lost();
        c
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<BusFault> {
        self.fault
    }

    /// SYNC-to-feedback round trip of each joint's TPDO for the latest SYNC
    /// (`None` while it has not arrived), ns.
    pub fn round_trips(&self) -> impl Iterator<Item = Option<u64>> + '_ {
        self.joints
            .iter()
            .map(|j| if j.this_cycle { j.round_trip_ns } else { None })
    }

    /// Clear a latched fault (the explicit reset of design §2). The drives stay
    /// in quick stop / fault until [`Self::start`] runs the enable sequence again.
    pub fn reset(&mut self) {
        self.fault = None;
        for j in &mut self.joints {
            j.misses = 0;
            j.answered = None;
        }
    }

    /// The transport.
    pub fn port_mut(&mut self) -> &mut P {
        &mut self.port
    }

    fn send(&mut self, m: Message) -> Result<(), JointBusError> {
        let f: BusFrame = m
            .to_frame()
            .map_err(|_| JointBusError::BadCommand { joint: 0 })?;
        match self.port.send(&f) {
            Ok(()) => Ok(()),
            Err(PortError::TxFull) => {
                self.counters.tx_dropped += 1;
                Err(JointBusError::TxFull)
            }
            Err(e) => Err(JointBusError::Port(e.to_string())),
        }
    }

    fn latch(&mut self, f: BusFault) {
        if self.fault.is_none() {
            log::error!("joint bus: {f}; quick-stopping every drive");
            self.fault = Some(f);
            // Tell the drives at once, do not wait for the next write.
            for j in 0..self.cfg.joints {
                let pdo = JointRpdo {
                    controlword: controlword_for(DriveRequest::QuickStop),
                    target_position: self.joints.get(j).map_or(0.0, |s| s.feedback.position),
                    ..Default::default()
                };
                let _ = self.send(Message::Rpdo {
                    joint: j as u8,
                    pdo,
                });
            }
        }
    }

    /// Drain the bus and update joint state. `running`: faults of the
    /// control loop (drive fault, EMCY, NMT state) latch.
    fn drain(&mut self, running: bool) -> Result<(), JointBusError> {
        let mut drive_fault = None;
        loop {
            let frame = match self.port.try_recv() {
                Ok(Some(f)) => f,
                Ok(None) => break,
                Err(PortError::BusOff) => {
                    self.latch(BusFault::BusOff);
                    continue;
                }
                Err(PortError::ErrorFrame(_)) => {
                    self.counters.error_frames += 1;
                    if self.counters.error_frames > u64::from(self.cfg.error_frame_threshold) {
                        self.latch(BusFault::ErrorFrames {
                            count: self.counters.error_frames as u32,
                        });
                    }
                    continue;
                }
                Err(e) => return Err(JointBusError::Port(e.to_string())),
            };
            self.counters.received += 1;
            let now = monotonic_ns();
            let msg = decode_parts(
                embedded_can::Frame::id(&frame),
                embedded_can::Frame::is_remote_frame(&frame),
                frame.is_fd(),
                embedded_can::Frame::data(&frame),
            );
            match msg {
                Err(e) => match e {
                    DecodeError::WrongLength { .. } => self.counters.wrong_length += 1,
                    DecodeError::FdWhereClassic(_) | DecodeError::ClassicWhereFd(_) => {
                        self.counters.wrong_format += 1
                    }
                    DecodeError::OutOfRange { .. } => self.counters.out_of_range += 1,
                    _ => self.counters.unknown_id += 1,
                },
                Ok(Message::Tpdo { joint, pdo }) => {
                    let Some(slot) = self.joints.get_mut(usize::from(joint)) else {
                        continue;
                    };
                    let drive = pdo.state().unwrap_or(DriveState::Fault);
                    let faulted =
                        matches!(drive, DriveState::Fault | DriveState::FaultReactionActive);
                    // Which SYNC does it answer (by the echo, in order)?
                    let answers = if self.cfg.sync_counter {
                        let a = answered_sync(
                            cia402::sync_echo(pdo.statusword),
                            self.counters.cycles,
                            slot.answered,
                        );
                        if a.is_some() {
                            slot.answered = a;
                        }
                        a
                    } else {
                        Some(self.counters.cycles)
                    };
                    // In the control loop, once a SYNC is out: is this the answer to it?
                    if running && self.sync_at.is_some() {
                        let late = answers.is_some_and(|a| a < self.counters.cycles);
                        let duplicate = answers.is_none() || slot.this_cycle;
                        if late || duplicate {
                            if late {
                                self.counters.late += 1;
                            } else {
                                self.counters.duplicates += 1;
                            }
                            // Ignored as feedback, but a drive reporting a fault is a fault.
                            if faulted {
                                drive_fault.get_or_insert(usize::from(joint));
                            }
                            continue;
                        }
                    }
                    slot.this_cycle = true;
                    slot.seen_once = true;
                    slot.feedback = JointFeedback {
                        position: pdo.position,
                        velocity: pdo.velocity,
                        effort: pdo.effort,
                        drive,
                        stamp: Instant::from_nanos(now),
                        fresh: true,
                    };
                    slot.round_trip_ns = self.sync_at.map(|s| now.saturating_sub(s));
                    self.counters.feedback += 1;
                    if running && faulted {
                        // Latched after the drain, so that an EMCY in the same batch names the reason.
                        drive_fault.get_or_insert(usize::from(joint));
                    }
                }
                Ok(Message::Heartbeat {
                    node: Node::Joint(j),
                    state,
                }) => {
                    if let Some(slot) = self.joints.get_mut(usize::from(j)) {
                        slot.last_heartbeat = Some(now);
                        slot.nmt = Some(state);
                        if running && state != NmtState::Operational {
                            self.latch(BusFault::NodeNotOperational { node: j + 1 });
                        }
                    }
                }
                Ok(Message::Emcy {
                    node: Node::Joint(j),
                    emcy,
                }) => {
                    if usize::from(j) < self.cfg.joints && emcy.code != 0 {
                        self.latch(BusFault::Emergency {
                            joint: usize::from(j),
                            code: emcy.code,
                            register: emcy.register,
                        });
                    }
                }
                Ok(Message::SdoResponse { node, data }) => self.sdo_reply = Some((node, data)),
                // Other nodes' traffic (F/T node, another master): not ours.
                Ok(_) => {}
            }
        }
        if let Some(joint) = drive_fault {
            self.latch(BusFault::DriveFault { joint });
        }
        Ok(())
    }

    fn check_heartbeats(&mut self) {
        let now = monotonic_ns();
        let timeout = self.cfg.heartbeat_timeout.as_nanos() as u64;
        for j in 0..self.cfg.joints {
            let last = self
                .joints
                .get(j)
                .and_then(|s| s.last_heartbeat)
                .unwrap_or(self.started_at);
            if now.saturating_sub(last) > timeout {
                self.latch(BusFault::HeartbeatLost { node: j as u8 + 1 });
                return;
            }
        }
    }

    fn send_cycle(&mut self, rpdos: &[JointRpdo]) -> Result<(), JointBusError> {
        let mut result = Ok(());
        for (j, pdo) in rpdos.iter().enumerate() {
            if let Err(e) = self.send(Message::Rpdo {
                joint: j as u8,
                pdo: *pdo,
            }) {
                result = Err(e);
            }
        }
        for s in &mut self.joints {
            s.this_cycle = false;
        }
        // SYNC number `seq` carries the CiA 301 counter (seq − 1) mod 240 + 1:
        // it starts at 1 and wraps after the overflow value 240, a multiple
        // of 4, so its two low bits are seq mod 4 (see [`answered_sync`]).
        let seq = self.counters.cycles + 1;
        let counter = ((seq - 1) % 240 + 1) as u8;
        self.sync_at = Some(monotonic_ns());
        self.send(Message::Sync(self.cfg.sync_counter.then_some(counter)))?;
        self.counters.cycles = seq;
        result
    }

    /// NMT start and the CiA 402 enable sequence; blocks up to
    /// `start_timeout`, cycling at 1 ms. On success every drive is operation
    /// enabled holding its actual position.
    pub fn start(&mut self) -> Result<(), JointBusError> {
        let deadline = std::time::Instant::now() + self.cfg.start_timeout;
        self.started_at = monotonic_ns();
        // 1. Every node alive (any heartbeat), then NMT start to all.
        while self.joints.iter().any(|j| j.last_heartbeat.is_none()) {
            self.drain(false)?;
            if std::time::Instant::now() > deadline {
                let pending = self.pending_mask(|j| j.last_heartbeat.is_none());
                return Err(JointBusError::Fault(BusFault::StartTimeout { pending }));
            }
            let _ = self.port.wait(Duration::from_millis(5));
        }
        // 2. Commissioning over SDO (the nodes are pre-operational).
        if self.cfg.commission {
            for j in 0..self.cfg.joints {
                self.commission(j as u8 + 1)?;
            }
            if self.cfg.commission_ft {
                self.commission_ft()?;
            }
        }
        self.send(Message::Nmt {
            command: NmtCommand::Start,
            node: 0,
        })?;
        // 3. Enable sequence, one step per cycle.
        let mut previous_cw = vec![0u16; self.cfg.joints];
        loop {
            std::thread::sleep(Duration::from_millis(1));
            self.drain(false)?;
            let states: Vec<Option<DriveState>> = self
                .joints
                .iter()
                .map(|j| j.seen_once.then_some(j.feedback.drive))
                .collect();
            if states
                .iter()
                .all(|s| *s == Some(DriveState::OperationEnabled))
            {
                break;
            }
            if std::time::Instant::now() > deadline {
                let pending = self.pending_mask(|j| {
                    !(j.seen_once && j.feedback.drive == DriveState::OperationEnabled)
                });
                return Err(JointBusError::Fault(BusFault::StartTimeout { pending }));
            }
            let rpdos: Vec<JointRpdo> = states
                .iter()
                .zip(&self.joints)
                .zip(previous_cw.iter_mut())
                .map(|((s, slot), prev)| {
                    let request = match s {
                        Some(DriveState::OperationEnabled) => DriveRequest::EnableOperation,
                        Some(s) => next_enable_step(*s).unwrap_or(DriveRequest::Disable),
                        None => DriveRequest::Disable,
                    };
                    let mut cw = controlword_for(request);
                    // A fault reset needs a rising edge of bit 7.
                    if request == DriveRequest::FaultReset && *prev & cw != 0 {
                        cw = 0;
                    }
                    *prev = cw;
                    JointRpdo {
                        controlword: cw,
                        target_position: slot.feedback.position,
                        ..Default::default()
                    }
                })
                .collect();
            self.send_cycle(&rpdos)?;
        }
        for j in &mut self.joints {
            j.misses = 0;
            j.this_cycle = false;
        }
        self.sync_at = None;
        Ok(())
    }

    /// For measurements and tests, not for the control tick (it blocks):
    /// after a [`JointBus::write`](tandem_hal::JointBus::write), wait up to `timeout` until every joint's
    /// TPDO for that SYNC has arrived, so that [`Self::round_trips`] holds
    /// arrival times. The feedback stays pending for the next `read`.
    pub fn wait_feedback(&mut self, timeout: Duration) -> bool {
        let end = std::time::Instant::now() + timeout;
        loop {
            if self.drain(true).is_err() {
                return false;
            }
            if self.joints.iter().all(|j| j.this_cycle) {
                return true;
            }
            let now = std::time::Instant::now();
            if now >= end {
                return false;
            }
            let _ = self.port.wait((end - now).min(Duration::from_micros(200)));
        }
    }

    /// One SDO request to `node` and its answer.
    fn sdo(
        &mut self,
        node: u8,
        request: Request,
        index: u16,
        sub: u8,
    ) -> Result<Response, JointBusError> {
        self.sdo_reply = None;
        self.send(Message::SdoRequest {
            node,
            data: request.encode(),
        })?;
        let end = std::time::Instant::now() + self.cfg.sdo_timeout;
        loop {
            self.drain(false)?;
            if let Some((n, data)) = self.sdo_reply.take() {
                if n == node {
                    return Response::decode(&data).map_err(|_| JointBusError::Commissioning {
                        node,
                        index,
                        sub,
                        problem: CommissionProblem::BadResponse,
                    });
                }
            }
            let now = std::time::Instant::now();
            if now >= end {
                return Err(JointBusError::Commissioning {
                    node,
                    index,
                    sub,
                    problem: CommissionProblem::NoAnswer,
                });
            }
            let _ = self.port.wait((end - now).min(Duration::from_millis(1)));
        }
    }

    /// An expedited SDO upload of a value of up to 4 bytes.
    pub fn sdo_upload(&mut self, node: u8, index: u16, sub: u8) -> Result<u32, JointBusError> {
        let err = |problem| JointBusError::Commissioning {
            node,
            index,
            sub,
            problem,
        };
        match self.sdo(node, Request::InitiateUpload { index, sub }, index, sub)? {
            Response::UploadExpedited {
                index: i,
                sub: s,
                data,
                len,
            } if i == index && s == sub => {
                let mut b = [0u8; 4];
                for (d, v) in b.iter_mut().zip(data.iter().take(usize::from(len))) {
                    *d = *v;
                }
                Ok(u32::from_le_bytes(b))
            }
            Response::Abort { code, .. } => Err(err(CommissionProblem::Abort(code))),
            Response::UploadSegmented { .. } => {
                // Longer than this client reads: abort the transfer.
                let _ = self.send(Message::SdoRequest {
                    node,
                    data: Request::Abort {
                        index,
                        sub,
                        code: AbortCode::GENERAL,
                    }
                    .encode(),
                });
                Err(err(CommissionProblem::BadResponse))
            }
            _ => Err(err(CommissionProblem::BadResponse)),
        }
    }

    /// An expedited SDO download of `value` (1…4 bytes).
    pub fn sdo_download(
        &mut self,
        node: u8,
        index: u16,
        sub: u8,
        value: &[u8],
    ) -> Result<(), JointBusError> {
        match self.sdo(
            node,
            Request::expedited_download(index, sub, value),
            index,
            sub,
        )? {
            Response::DownloadInitiated { index: i, sub: s } if i == index && s == sub => Ok(()),
            Response::Abort { code, .. } => Err(JointBusError::Commissioning {
                node,
                index,
                sub,
                problem: CommissionProblem::Abort(code),
            }),
            _ => Err(JointBusError::Commissioning {
                node,
                index,
                sub,
                problem: CommissionProblem::BadResponse,
            }),
        }
    }

    /// Commission one drive (see the module docs).
    fn commission(&mut self, node: u8) -> Result<(), JointBusError> {
        let device_type = self.check_device_type(node, tandem_canopen::DEVICE_PROFILE_402)?;
        let vendor = self.sdo_upload(node, 0x1018, 1)?;
        let product = self.sdo_upload(node, 0x1018, 2)?;
        log::info!("joint bus: node {node}: CiA 402 device type {device_type:#010x}, vendor {vendor:#010x}, product {product:#010x}");
        let id = u32::from(node);
        self.check_pdo(
            node,
            0x1400,
            0x1600,
            &tandem_canopen::RPDO1_MAPPING,
            u32::from(tandem_canopen::COB_RPDO1) + id,
        )?;
        self.check_pdo(
            node,
            0x1800,
            0x1A00,
            &tandem_canopen::TPDO1_MAPPING,
            u32::from(tandem_canopen::COB_TPDO1) + id,
        )?;
        // Cyclic synchronous position mode; the producer heartbeat time.
        self.sdo_download(node, 0x6060, 0, &[8])?;
        self.write_heartbeat(node)
    }

    /// Commission the F/T node: CiA 404, the wrench TPDO1, 0x1017.
    fn commission_ft(&mut self) -> Result<(), JointBusError> {
        let node = tandem_canopen::FT_NODE_ID;
        self.check_device_type(node, tandem_canopen::DEVICE_PROFILE_404)?;
        self.check_pdo(
            node,
            0x1800,
            0x1A00,
            &tandem_canopen::WRENCH_MAPPING,
            u32::from(tandem_canopen::COB_TPDO1) + u32::from(node),
        )?;
        self.write_heartbeat(node)
    }

    /// 0x1000 must name device `profile` (its low 16 bits); the device type.
    fn check_device_type(&mut self, node: u8, profile: u32) -> Result<u32, JointBusError> {
        let device_type = self.sdo_upload(node, 0x1000, 0)?;
        if device_type & 0xFFFF != profile {
            return Err(differs(node, 0x1000, 0, profile, device_type & 0xFFFF));
        }
        Ok(device_type)
    }

    /// One PDO: its communication object `comm` holds the valid (bit 31
    /// clear), 11-bit COB-ID `cob`, and its mapping object `map` exactly
    /// `expected`.
    fn check_pdo(
        &mut self,
        node: u8,
        comm: u16,
        map: u16,
        expected: &[u32],
        cob: u32,
    ) -> Result<(), JointBusError> {
        let got = self.sdo_upload(node, comm, 1)?;
        if got & 0xBFFF_FFFF != cob {
            return Err(differs(node, comm, 1, cob, got));
        }
        let n = self.sdo_upload(node, map, 0)?;
        if n != expected.len() as u32 {
            return Err(differs(node, map, 0, expected.len() as u32, n));
        }
        for (k, e) in expected.iter().enumerate() {
            let sub = k as u8 + 1;
            let got = self.sdo_upload(node, map, sub)?;
            if got != *e {
                return Err(differs(node, map, sub, *e, got));
            }
        }
        Ok(())
    }

    /// The producer heartbeat time 0x1017 (ms, at most 65535).
    fn write_heartbeat(&mut self, node: u8) -> Result<(), JointBusError> {
        let ms = self
            .cfg
            .producer_heartbeat
            .as_millis()
            .min(u128::from(u16::MAX)) as u16;
        self.sdo_download(node, 0x1017, 0, &ms.to_le_bytes())
    }

    fn pending_mask(&self, f: impl Fn(&JointSlot) -> bool) -> u32 {
        self.joints
            .iter()
            .enumerate()
            .filter(|(_, j)| f(j))
            .fold(0, |m, (i, _)| m | 1 << i)
    }
}

impl<P: BusPort> tandem_hal::JointBus for CanJointBus<P> {
    type Error = JointBusError;

    fn read(&mut self, feedback: &mut [JointFeedback]) -> Result<(), Self::Error> {
        if feedback.len() != self.cfg.joints {
            return Err(JointBusError::JointCount {
                expected: self.cfg.joints,
                got: feedback.len(),
            });
        }
        self.drain(true)?;
        if self.sync_at.is_some() {
            for j in 0..self.cfg.joints {
                let Some(slot) = self.joints.get_mut(j) else {
                    continue;
                };
                if slot.this_cycle {
                    slot.misses = 0;
                } else {
                    slot.misses += 1;
                    self.counters.deadline_misses += 1;
                    if slot.misses >= self.cfg.deadline_misses {
                        let misses = slot.misses;
                        self.latch(BusFault::FeedbackDeadline { joint: j, misses });
                    }
                }
            }
        }
        self.check_heartbeats();
        for (out, slot) in feedback.iter_mut().zip(&mut self.joints) {
            *out = slot.feedback;
            out.fresh = slot.this_cycle;
            slot.feedback.fresh = false;
        }
        match self.fault {
            Some(f) => Err(JointBusError::Fault(f)),
            None => Ok(()),
        }
    }

    fn write(&mut self, commands: &[JointCommand]) -> Result<(), Self::Error> {
        if commands.len() != self.cfg.joints {
            return Err(JointBusError::JointCount {
                expected: self.cfg.joints,
                got: commands.len(),
            });
        }
        let mut bad = None;
        let mut rpdos = Vec::with_capacity(commands.len());
        for (j, (c, slot)) in commands.iter().zip(&self.joints).enumerate() {
            let request = if self.fault.is_some() {
                DriveRequest::QuickStop
            } else {
                c.request
            };
            let pdo = JointRpdo {
                controlword: controlword_for(request),
                target_position: c.position,
                velocity_offset: c.velocity,
                torque_offset: 0.0,
            };
            let ok = Message::Rpdo {
                joint: j as u8,
                pdo,
            }
            .encode()
            .is_ok();
            if ok {
                rpdos.push(pdo);
            } else {
                // Not encodable (NaN, out of range): hold the actual position instead.
                self.counters.bad_commands += 1;
                bad.get_or_insert(j);
                rpdos.push(JointRpdo {
                    controlword: controlword_for(DriveRequest::QuickStop),
                    target_position: slot.feedback.position,
                    ..Default::default()
                });
            }
        }
        self.send_cycle(&rpdos)?;
        match bad {
            Some(joint) => Err(JointBusError::BadCommand { joint }),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::answered_sync;

    #[test]
    fn answers_in_order_tell_a_backlog_from_on_time_feedback() {
        // On time: previous answered 9, SYNC 10 is out, echo 10 mod 4.
        assert_eq!(answered_sync(2, 10, Some(9)), Some(10));
        // Late by one: SYNC 11 is out, the answer to 10 arrives.
        assert_eq!(answered_sync(2, 11, Some(9)), Some(10));
        // A stall: the drive missed SYNCs 10…14 and answers them all after
        // SYNC 14 went out. 10 has the echo of 14, but follows 9: late.
        let mut prev = Some(9);
        let mut got = vec![];
        for s in 10..=14u64 {
            let a = answered_sync((s % 4) as u8, 14, prev);
            got.push(a);
            prev = a;
        }
        assert_eq!(got, [10, 11, 12, 13, 14].map(Some));
        // A second answer to the same SYNC: a duplicate.
        assert_eq!(answered_sync(2, 10, Some(10)), None);
        // The drive skipped SYNC 10: the answer to 11 follows 9.
        assert_eq!(answered_sync(3, 11, Some(9)), Some(11));
        // No history: the latest SYNC with that echo.
        assert_eq!(answered_sync(2, 10, None), Some(10));
        assert_eq!(answered_sync(1, 10, None), Some(9));
        assert_eq!(answered_sync(3, 10, None), Some(7));
        assert_eq!(answered_sync(3, 1, None), Some(0));
        // An echo that would answer a SYNC not sent yet: resynchronised.
        assert_eq!(answered_sync(3, 10, Some(9)), Some(7));
        // Exhaustive: on time and late by 1…3 are exact after any in-order history.
        for latest in 4..1000u64 {
            for lag in 0..4 {
                let s = latest - lag;
                assert_eq!(answered_sync((s % 4) as u8, latest, Some(s - 1)), Some(s));
            }
        }
    }
}
