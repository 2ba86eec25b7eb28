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

impl Event {
    /// The HAL call's name, as [`RecordError::Desync`] names it.
    pub fn name(&self) -> &'static str {
        match self {
            Event::Now(_) => "now",
            Event::JointsRead(..) => "joints-read",
            Event::JointsWrite(_) => "joints-write",
            Event::Sensor(_) => "sensor",
            Event::Poll(_) => "poll",
            Event::Publish(_) => "publish",
        }
    }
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

    /// The next event's payload, which must be of the variant `tag`
    /// (`expected` names it). Only that variant's payload is decoded: a
    /// whole [`Event`] is as large as its largest variant (a host message
    /// of several kB), and building one for every clock reading made
    /// playback copy kilobytes per HAL call.
    fn next<T: serde::de::DeserializeOwned>(
        &mut self,
        tag: Tag,
        expected: &'static str,
    ) -> Result<T, RecordError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        let at = self.pos;
        let r = decode_as::<T>(self.data, at, tag, expected);
        match r {
            Ok((payload, next)) => {
                self.pos = next;
                Ok(payload)
            }
            Err(e) => {
                self.error = Some(e);
                Err(e)
            }
        }
    }
}

/// postcard's variant index of each [`Event`] variant (declaration order;
/// the `event_tags_match_the_encoding` test checks them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Tag {
    Now = 0,
    JointsRead = 1,
    JointsWrite = 2,
    Sensor = 3,
    Poll = 4,
    Publish = 5,
}

/// The payload of the event at `at`, which must have the variant `tag`,
/// and the offset after the event.
fn decode_as<T: serde::de::DeserializeOwned>(
    data: &[u8],
    at: usize,
    tag: Tag,
    expected: &'static str,
) -> Result<(T, usize), RecordError> {
    let prefix = data.get(at..at + 2).ok_or(RecordError::End)?;
    let n = usize::from(u16::from_le_bytes([
        prefix.first().copied().unwrap_or(0),
        prefix.get(1).copied().unwrap_or(0),
    ]));
    let body = data
        .get(at + 2..at + 2 + n)
        .ok_or(RecordError::Corrupt { at })?;
    // The variant index is a varint; every index here is below 128, so it
    // is the body's first byte.
    match body.first() {
        Some(&b) if b == tag as u8 => {}
        Some(&b) if b < 6 => return Err(RecordError::Desync { at, expected }),
        _ => return Err(RecordError::Corrupt { at }),
    }
    let payload = body.get(1..).ok_or(RecordError::Corrupt { at })?;
    let value = postcard::from_bytes(payload).map_err(|_| RecordError::Corrupt { at })?;
    Ok((value, at + 2 + n))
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

/// The payload of [`Event::JointsRead`].
type RecordedRead = (
    Result<(), ErrorKind>,
    heapless::Vec<JointFeedback, MAX_RECORDED_JOINTS>,
);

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
        replayed(
            self.0
                .borrow_mut()
                .next::<Result<Instant, ErrorKind>>(Tag::Now, "now")?,
        )
    }
}

impl ForceTorqueSensor for PlayerSensor<'_, '_> {
    type Error = PlaybackError;
    fn read(&mut self) -> Result<Option<WrenchSample>, PlaybackError> {
        replayed(
            self.0
                .borrow_mut()
                .next::<Result<Option<WrenchSample>, ErrorKind>>(Tag::Sensor, "sensor")?,
        )
    }
}

impl JointBus for PlayerJoints<'_, '_> {
    type Error = PlaybackError;
    fn read(&mut self, feedback: &mut [JointFeedback]) -> Result<(), PlaybackError> {
        let (r, fb) = self
            .player
            .borrow_mut()
            .next::<RecordedRead>(Tag::JointsRead, "joints-read")?;
        for (o, f) in feedback.iter_mut().zip(fb.iter()) {
            *o = *f;
        }
        replayed(r)
    }
    fn write(&mut self, commands: &[JointCommand]) -> Result<(), PlaybackError> {
        self.commands.clear();
        for c in commands.iter().take(MAX_RECORDED_JOINTS) {
            let _ = self.commands.push(*c);
        }
        replayed(
            self.player
                .borrow_mut()
                .next::<Result<(), ErrorKind>>(Tag::JointsWrite, "joints-write")?,
        )
    }
}

impl<F: FnMut(&Telemetry)> HostLink for PlayerHost<'_, '_, F> {
    type Error = PlaybackError;
    fn poll(&mut self) -> Result<Option<HostMessage>, PlaybackError> {
        replayed(
            self.player
                .borrow_mut()
                .next::<Result<Option<HostMessage>, ErrorKind>>(Tag::Poll, "poll")?,
        )
    }
    fn publish(&mut self, telemetry: &Telemetry) -> Result<(), PlaybackError> {
        (self.sink)(telemetry);
        replayed(
            self.player
                .borrow_mut()
                .next::<Result<(), ErrorKind>>(Tag::Publish, "publish")?,
        )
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

    /// [`Tag`] is postcard's variant index of each [`Event`] variant.
    #[test]
    fn event_tags_match_the_encoding() {
        let events = [
            (Event::Now(Ok(Instant(7))), Tag::Now),
            (
                Event::JointsRead(Ok(()), heapless::Vec::new()),
                Tag::JointsRead,
            ),
            (
                Event::JointsWrite(Err(ErrorKind::Timeout)),
                Tag::JointsWrite,
            ),
            (Event::Sensor(Ok(None)), Tag::Sensor),
            (Event::Poll(Ok(None)), Tag::Poll),
            (Event::Publish(Ok(())), Tag::Publish),
        ];
        let mut out = [0u8; 256];
        for (event, tag) in &events {
            let mut pos = 0;
            encode(event, &mut out, &mut pos).unwrap();
            assert_eq!(out[2], *tag as u8, "{event:?}");
        }
    }

    /// A call of another kind than the recording holds next is a desync
    /// naming the call and the offset; a truncated event is corrupt; the
    /// player then stays failed.
    #[test]
    fn another_call_than_recorded_is_a_desync() {
        let mut out = [0u8; 64];
        let mut pos = 0;
        encode(&Event::Now(Ok(Instant(5))), &mut out, &mut pos).unwrap();
        encode(&Event::Publish(Ok(())), &mut out, &mut pos).unwrap();
        let player = RefCell::new(Player::new(&out[..pos]));
        let mut clock = PlayerClock(&player);
        assert_eq!(clock.now(), Ok(Instant(5)));
        let mut sensor = PlayerSensor(&player);
        let at = 2 + 3; // after the first event: prefix, then tag, Ok and the varint 5
        assert_eq!(
            sensor.read(),
            Err(PlaybackError::Player(RecordError::Desync {
                at,
                expected: "sensor"
            }))
        );
        // The player stays failed with the first error.
        assert_eq!(clock.now().unwrap_err().kind(), ErrorKind::Other);
        // A body cut short.
        let player = RefCell::new(Player::new(&out[..3]));
        assert_eq!(
            PlayerClock(&player).now(),
            Err(PlaybackError::Player(RecordError::Corrupt { at: 0 }))
        );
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
