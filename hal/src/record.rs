//! A kernel session's inputs, tick by tick, and the HAL that plays them back.
//!
//! Everything the kernel learns from its HAL in a tick is the result of a
//! HAL call: the clock readings, the joint feedback, the wrench sample, the
//! host messages, and the success or failure of the joint write and the
//! telemetry publish. A [`Event`] records one call's result; a session is
//! the events in call order. Played back through [`Player`] and its four
//! parts ([`PlayerClock`], [`PlayerSensor`], [`PlayerJoints`],
//! [`PlayerHost`]), a kernel with the same configuration sees exactly what
//! the recorded one saw, so its outputs must be identical — on the host and
//! on a microcontroller (`firmware/`, design §10).
//!
//! Encoding: each event is `u16` little-endian length + the event in
//! [postcard](https://docs.rs/postcard) (serde's compact binary format;
//! floats as their IEEE bytes, so bit-exact). A session file adds a header
//! defined by its user (the kernel's configuration, see
//! `tandem_kernel::record`). No allocation: [`encode`] writes into a given
//! buffer; [`Player`] reads a byte slice in place.

use crate::error::{Error, ErrorKind};
use crate::joint::{JointCommand, JointFeedback};
use crate::msg::{HostMessage, Telemetry};
use crate::time::Instant;
use crate::traits::{Clock, ForceTorqueSensor, HostLink, JointBus};
use crate::wrench::WrenchSample;
use core::cell::RefCell;

/// Largest number of joints a [`Event::JointsRead`] carries.
pub const MAX_RECORDED_JOINTS: usize = 16;

/// Largest encoded event (bytes), the length prefix excluded.
///
/// Twice the largest event in memory. postcard writes a float as its 8
/// bytes and an integer as a varint of at most 1.5× its width (a `u16` in 3
/// bytes), and skips padding, so every event fits; the unit test
/// `the_largest_events_fit` encodes the largest ones with every integer at
/// its maximum. (It was 2048 bytes until the plan message grew to 16
/// constraints of 8 DoFs: a full plan did not fit, and the recorder
/// dropped it.)
pub const MAX_EVENT_BYTES: usize = 2 * core::mem::size_of::<Event>();

// The length prefix is a u16.
const _: () = assert!(MAX_EVENT_BYTES <= u16::MAX as usize);

/// The result of one HAL call.
// One event is decoded at a time, on the stack; there is no heap to box
// the large variants into (no_std, no alloc).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Event {
    /// `Clock::now`.
    Now(Result<Instant, ErrorKind>),
    /// `JointBus::read`: its result and the feedback it left in the
    /// kernel's buffer (one entry per joint).
    JointsRead(
        Result<(), ErrorKind>,
        heapless::Vec<JointFeedback, MAX_RECORDED_JOINTS>,
    ),
    /// `JointBus::write`.
    JointsWrite(Result<(), ErrorKind>),
    /// `ForceTorqueSensor::read`.
    Sensor(Result<Option<WrenchSample>, ErrorKind>),
    /// `HostLink::poll`.
    Poll(Result<Option<HostMessage>, ErrorKind>),
    /// `HostLink::publish`.
    Publish(Result<(), ErrorKind>),
}

/// Why an encode or a playback failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum RecordError {
    /// The output buffer is too small.
    Full,
    /// The bytes do not decode as an event (truncated or corrupt).
    Corrupt {
        /// Byte offset of the event.
        at: usize,
    },
    /// The recording ended before the kernel stopped asking.
    End,
    /// The kernel asked for something else than the recording holds next
    /// (the kernel's configuration or code differs from the recorded one).
    Desync {
        /// Byte offset of the event.
        at: usize,
        /// What the kernel called.
        expected: &'static str,
    },
}

impl Error for RecordError {
    fn kind(&self) -> ErrorKind {
        match self {
            RecordError::Full => ErrorKind::Overflow,
            RecordError::Corrupt { .. } => ErrorKind::Malformed,
            RecordError::End => ErrorKind::Disconnected,
            RecordError::Desync { .. } => ErrorKind::Other,
        }
    }
}

/// Append `event` to `out` at `*pos` (length prefix + postcard), advancing
/// `*pos`.
pub fn encode(event: &Event, out: &mut [u8], pos: &mut usize) -> Result<(), RecordError> {
    let start = *pos;
    let body = out.get_mut(start + 2..).ok_or(RecordError::Full)?;
    let n = postcard::to_slice(event, body)
        .map_err(|_| RecordError::Full)?
        .len();
    let len = u16::try_from(n).map_err(|_| RecordError::Full)?;
    let prefix = out.get_mut(start..start + 2).ok_or(RecordError::Full)?;
    prefix.copy_from_slice(&len.to_le_bytes());
    *pos = start + 2 + n;
    Ok(())
}

/// The event at `at` in `data` and the offset after it.
pub fn decode(data: &[u8], at: usize) -> Result<(Event, usize), RecordError> {
    let prefix = data.get(at..at + 2).ok_or(RecordError::End)?;
    let n = usize::from(u16::from_le_bytes([
        prefix.first().copied().unwrap_or(0),
        prefix.get(1).copied().unwrap_or(0),
    ]));
    let body = data
        .get(at + 2..at + 2 + n)
        .ok_or(RecordError::Corrupt { at })?;
    let event = postcard::from_bytes(body).map_err(|_| RecordError::Corrupt { at })?;
    Ok((event, at + 2 + n))
}

/// Plays a recording's events back, in order, to the four player parts.
#[derive(Debug)]
pub struct Player<'a> {
    data: &'a [u8],
    pos: usize,
    error: Option<RecordError>,
}

impl<'a> Player<'a> {
    /// Play the events in `data` (without the session header).
    pub const fn new(data: &'a [u8]) -> Self {
        Player {
            data,
            pos: 0,
            error: None,
        }
    }

    /// True when every event has been played.
    pub fn finished(&self) -> bool {
        self.pos >= self.data.len()
    }

    /// The first playback error, if any (the parts then return errors).
    pub fn error(&self) -> Option<RecordError> {
        self.error
    }

    /// Byte offset of the next event.
    pub fn position(&self) -> usize {
        self.pos
    }

    fn next(&mut self, expected: &'static str) -> Result<Event, RecordError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        match decode(self.data, self.pos) {
            Ok((event, next)) => {
                let at = self.pos;
                self.pos = next;
                let matches = matches!(
                    (&event, expected),
                    (Event::Now(_), "now")
                        | (Event::JointsRead(..), "joints-read")
                        | (Event::JointsWrite(_), "joints-write")
                        | (Event::Sensor(_), "sensor")
                        | (Event::Poll(_), "poll")
                        | (Event::Publish(_), "publish")
                );
                if matches {
                    Ok(event)
                } else {
                    let e = RecordError::Desync { at, expected };
                    self.error = Some(e);
                    Err(e)
                }
            }
            Err(e) => {
                self.error = Some(e);
                Err(e)
            }
        }
    }
}

/// What a player part returns on failure: the error the recorded call
/// returned (the kernel sees the same [`ErrorKind`]), or the player's own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlaybackError {
    /// The recorded call failed with this kind.
    Recorded(ErrorKind),
    /// The playback itself failed.
    Player(RecordError),
}

impl Error for PlaybackError {
    fn kind(&self) -> ErrorKind {
        match self {
            PlaybackError::Recorded(k) => *k,
            PlaybackError::Player(e) => e.kind(),
        }
    }
}

impl From<RecordError> for PlaybackError {
    fn from(e: RecordError) -> Self {
        PlaybackError::Player(e)
    }
}

fn replayed<T>(r: Result<T, ErrorKind>) -> Result<T, PlaybackError> {
    r.map_err(PlaybackError::Recorded)
}

/// An event of another kind than asked for (cannot follow a successful
/// `next`, which checks the kind).
const MISMATCH: PlaybackError = PlaybackError::Player(RecordError::End);

/// The clock part of a [`Player`].
#[derive(Debug)]
pub struct PlayerClock<'p, 'a>(pub &'p RefCell<Player<'a>>);
/// The sensor part of a [`Player`].
#[derive(Debug)]
pub struct PlayerSensor<'p, 'a>(pub &'p RefCell<Player<'a>>);
/// The joint-bus part of a [`Player`]; it keeps the kernel's latest commands.
#[derive(Debug)]
pub struct PlayerJoints<'p, 'a> {
    /// The player.
    pub player: &'p RefCell<Player<'a>>,
    /// The commands of the latest write.
    pub commands: heapless::Vec<JointCommand, MAX_RECORDED_JOINTS>,
}
/// The host-link part of a [`Player`]; each published telemetry goes to
/// `sink`.
pub struct PlayerHost<'p, 'a, F: FnMut(&Telemetry)> {
    /// The player.
    pub player: &'p RefCell<Player<'a>>,
    /// Receives every published telemetry record.
    pub sink: F,
}

impl Clock for PlayerClock<'_, '_> {
    type Error = PlaybackError;
    fn now(&mut self) -> Result<Instant, PlaybackError> {
        match self.0.borrow_mut().next("now")? {
            Event::Now(r) => replayed(r),
            _ => Err(MISMATCH),
        }
    }
}

impl ForceTorqueSensor for PlayerSensor<'_, '_> {
    type Error = PlaybackError;
    fn read(&mut self) -> Result<Option<WrenchSample>, PlaybackError> {
        match self.0.borrow_mut().next("sensor")? {
            Event::Sensor(r) => replayed(r),
            _ => Err(MISMATCH),
        }
    }
}

impl JointBus for PlayerJoints<'_, '_> {
    type Error = PlaybackError;
    fn read(&mut self, feedback: &mut [JointFeedback]) -> Result<(), PlaybackError> {
        match self.player.borrow_mut().next("joints-read")? {
            Event::JointsRead(r, fb) => {
                for (o, f) in feedback.iter_mut().zip(fb.iter()) {
                    *o = *f;
                }
                replayed(r)
            }
            _ => Err(MISMATCH),
        }
    }
    fn write(&mut self, commands: &[JointCommand]) -> Result<(), PlaybackError> {
        self.commands.clear();
        for c in commands.iter().take(MAX_RECORDED_JOINTS) {
            let _ = self.commands.push(*c);
        }
        match self.player.borrow_mut().next("joints-write")? {
            Event::JointsWrite(r) => replayed(r),
            _ => Err(MISMATCH),
        }
    }
}

impl<F: FnMut(&Telemetry)> HostLink for PlayerHost<'_, '_, F> {
    type Error = PlaybackError;
    fn poll(&mut self) -> Result<Option<HostMessage>, PlaybackError> {
        match self.player.borrow_mut().next("poll")? {
            Event::Poll(r) => replayed(r),
            _ => Err(MISMATCH),
        }
    }
    fn publish(&mut self, telemetry: &Telemetry) -> Result<(), PlaybackError> {
        (self.sink)(telemetry);
        match self.player.borrow_mut().next("publish")? {
            Event::Publish(r) => replayed(r),
            _ => Err(MISMATCH),
        }
    }
}

/// The canonical bytes of one telemetry record (postcard), the unit the
/// replay check compares byte for byte; `Err(Full)` if `out` is too small.
pub fn telemetry_bytes<'o>(t: &Telemetry, out: &'o mut [u8]) -> Result<&'o mut [u8], RecordError> {
    postcard::to_slice(t, out).map_err(|_| RecordError::Full)
}

#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::msg::{
        BehaviourSet, PlanConstraint, PlanTarget, PlannerMessage, MAX_PLAN_DOFS, PLAN_CAPACITY,
    };

    /// Every integer at its maximum (the longest varints), every float
    /// non-zero.
    fn largest_plan() -> PlannerMessage {
        let c = PlanConstraint {
            time: f64::MAX,
            kind: [u8::MAX; MAX_PLAN_DOFS],
            position: [-1.5e300; MAX_PLAN_DOFS],
            velocity: [1.0; MAX_PLAN_DOFS],
            acceleration: [f64::MIN_POSITIVE; MAX_PLAN_DOFS],
        };
        let mut m = PlannerMessage {
            stamp: Instant(u64::MAX),
            sequence: u32::MAX,
            mode: u8::MAX,
            n_constraints: u8::MAX,
            n_targets: u8::MAX,
            layout: u8::MAX,
            n_dofs: u8::MAX,
            reserved: [u8::MAX; 7],
            constraints: [c; PLAN_CAPACITY],
            ..PlannerMessage::default()
        };
        for t in m.targets.iter_mut() {
            *t = PlanTarget {
                position: [3.0; crate::AXES],
                relevance: 2.0,
                id: u32::MAX,
                enabled: u8::MAX,
                reserved: [u8::MAX; 3],
            };
        }
        m
    }

    /// The largest events encode within [`MAX_EVENT_BYTES`] and decode to
    /// themselves; a smaller buffer is `Full`, not a silent truncation.
    #[test]
    fn the_largest_events_fit() {
        let mut behaviours = BehaviourSet {
            stamp: Instant(u64::MAX),
            sequence: u32::MAX,
            count: u8::MAX,
            mode: u8::MAX,
            human_weight: 0.5,
            ..BehaviourSet::default()
        };
        for b in behaviours.behaviours.iter_mut() {
            b.id = u32::MAX;
            b.task_influence = 1.0;
        }
        let feedback = JointFeedback {
            position: 1.0,
            velocity: 2.0,
            effort: 3.0,
            stamp: Instant(u64::MAX),
            fresh: true,
            ..JointFeedback::default()
        };
        let mut joints = heapless::Vec::new();
        for _ in 0..MAX_RECORDED_JOINTS {
            assert!(joints.push(feedback).is_ok());
        }
        let events = [
            Event::Poll(Ok(Some(HostMessage::Plan(largest_plan())))),
            Event::Poll(Ok(Some(HostMessage::Behaviours(behaviours)))),
            Event::JointsRead(Ok(()), joints),
        ];
        let mut out = [0u8; MAX_EVENT_BYTES + 2];
        for event in &events {
            let mut pos = 0;
            encode(event, &mut out, &mut pos).unwrap();
            assert!(pos - 2 <= MAX_EVENT_BYTES, "{pos}");
            let (back, end) = decode(&out, 0).unwrap();
            assert_eq!(&back, event);
            assert_eq!(end, pos);
            // A buffer one byte short is refused.
            let mut short = [0u8; MAX_EVENT_BYTES + 2];
            let mut p = 0;
            assert_eq!(
                encode(event, &mut short[..pos - 1], &mut p),
                Err(RecordError::Full)
            );
        }
        // The full plan is far beyond the old 2048-byte bound.
        let mut pos = 0;
        encode(&events[0], &mut out, &mut pos).unwrap();
        assert!(pos > 2048 + 2, "{pos}");
    }
}
