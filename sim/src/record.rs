//! Recording a kernel session's HAL calls (`tandem_hal::record`), for the
//! bit-identical replay on the host and on a microcontroller (design §10).
//!
//! [`Recorded`] wraps one HAL part and appends the result of every call to
//! a shared [`Recorder`]; [`Simulation::step`](crate::inproc::Simulation::step)
//! ticks the kernel through four of them when the simulation has a
//! recorder. [`session_file`] puts the kernel's configuration in front of
//! the events.

use std::cell::RefCell;
use tandem_hal::msg::{HostMessage, Telemetry};
use tandem_hal::record::{encode, telemetry_bytes, Event, MAX_EVENT_BYTES};
use tandem_hal::{
    Clock, Error, ForceTorqueSensor, HostLink, Instant, JointBus, JointCommand, JointFeedback,
    WrenchSample,
};
use tandem_kernel::record::{write_header, SessionHeader};

/// Every recorded call, and every published telemetry record.
#[derive(Debug, Default)]
pub struct Recorder {
    /// The events, encoded (`u16` length + postcard each).
    pub events: RefCell<Vec<u8>>,
    /// The published telemetry, encoded the same way
    /// ([`telemetry_stream_push`]).
    pub telemetry: RefCell<Vec<u8>>,
    /// The first call whose result could not be encoded (its kind and its
    /// index in call order), or `None`. [`Recorder::check`] turns it into
    /// an error, so a recording never silently lacks an event.
    pub lost: std::cell::Cell<Option<(&'static str, usize)>>,
    calls: std::cell::Cell<usize>,
}

impl Recorder {
    fn push(&self, event: &Event) {
        let mut buf = [0u8; MAX_EVENT_BYTES + 2];
        let mut pos = 0;
        let call = self.calls.get();
        self.calls.set(call + 1);
        match encode(event, &mut buf, &mut pos) {
            Ok(()) => self
                .events
                .borrow_mut()
                .extend_from_slice(buf.get(..pos).unwrap_or(&[])),
            // Larger than the format's maximum: a defect of the format, kept
            // to be reported by `check`.
            Err(_) => self.lose(event.name(), call),
        }
    }

    fn lose(&self, kind: &'static str, call: usize) {
        if self.lost.get().is_none() {
            self.lost.set(Some((kind, call)));
        }
    }

    /// `Err` naming the first call whose result could not be recorded.
    pub fn check(&self) -> anyhow::Result<()> {
        match self.lost.get() {
            None => Ok(()),
            Some((kind, call)) => anyhow::bail!(
                "recording: the result of HAL call {call} (`{kind}`) does not fit an event \
                 ({MAX_EVENT_BYTES} bytes); the session would not replay"
            ),
        }
    }
}

/// Append one telemetry record to a telemetry stream: `u16` length +
/// postcard bytes (the unit the replay check compares).
///
/// `Err` if the record does not fit [`MAX_EVENT_BYTES`]; nothing is
/// appended then.
pub fn telemetry_stream_push(stream: &mut Vec<u8>, t: &Telemetry) -> anyhow::Result<()> {
    let mut buf = [0u8; MAX_EVENT_BYTES];
    let b = telemetry_bytes(t, &mut buf).map_err(|e| {
        anyhow::anyhow!("telemetry record does not fit {MAX_EVENT_BYTES} bytes: {e:?}")
    })?;
    stream.extend_from_slice(&(b.len() as u16).to_le_bytes());
    stream.extend_from_slice(b);
    Ok(())
}

/// One HAL part whose calls are recorded.
#[derive(Debug)]
pub struct Recorded<'a, 'r, T> {
    inner: &'a mut T,
    recorder: &'r Recorder,
}

impl<'a, 'r, T> Recorded<'a, 'r, T> {
    /// Wrap `inner`, recording into `recorder`.
    pub fn new(inner: &'a mut T, recorder: &'r Recorder) -> Self {
        Recorded { inner, recorder }
    }
}

impl<C: Clock> Clock for Recorded<'_, '_, C> {
    type Error = C::Error;
    fn now(&mut self) -> Result<Instant, C::Error> {
        let r = self.inner.now();
        self.recorder
            .push(&Event::Now(r.as_ref().map(|t| *t).map_err(Error::kind)));
        r
    }
}

impl<S: ForceTorqueSensor> ForceTorqueSensor for Recorded<'_, '_, S> {
    type Error = S::Error;
    fn read(&mut self) -> Result<Option<WrenchSample>, S::Error> {
        let r = self.inner.read();
        self.recorder
            .push(&Event::Sensor(r.as_ref().map(|s| *s).map_err(Error::kind)));
        r
    }
}

impl<J: JointBus> JointBus for Recorded<'_, '_, J> {
    type Error = J::Error;
    fn read(&mut self, feedback: &mut [JointFeedback]) -> Result<(), J::Error> {
        let r = self.inner.read(feedback);
        let fb = feedback.iter().copied().collect();
        self.recorder.push(&Event::JointsRead(
            r.as_ref().map(|_| ()).map_err(Error::kind),
            fb,
        ));
        r
    }
    fn write(&mut self, commands: &[JointCommand]) -> Result<(), J::Error> {
        let r = self.inner.write(commands);
        self.recorder.push(&Event::JointsWrite(
            r.as_ref().map(|_| ()).map_err(Error::kind),
        ));
        r
    }
}

impl<H: HostLink> HostLink for Recorded<'_, '_, H> {
    type Error = H::Error;
    fn begin_tick(&mut self) {
        // Not an event: it returns nothing, so a replay has nothing to check.
        self.inner.begin_tick();
    }
    fn poll(&mut self) -> Result<Option<HostMessage>, H::Error> {
        let r = self.inner.poll();
        self.recorder
            .push(&Event::Poll(r.as_ref().map(|m| *m).map_err(Error::kind)));
        r
    }
    fn publish(&mut self, telemetry: &Telemetry) -> Result<(), H::Error> {
        if telemetry_stream_push(&mut self.recorder.telemetry.borrow_mut(), telemetry).is_err() {
            let call = self.recorder.calls.get();
            self.recorder.lose("telemetry", call);
        }
        let r = self.inner.publish(telemetry);
        self.recorder
            .push(&Event::Publish(r.as_ref().map(|_| ()).map_err(Error::kind)));
        r
    }
}

/// A session file: the header, then the recorded events.
pub fn session_file(header: &SessionHeader, events: &[u8]) -> anyhow::Result<Vec<u8>> {
    let mut out = vec![0u8; 64 * 1024];
    let n = write_header(header, &mut out).map_err(|e| anyhow::anyhow!("session header: {e}"))?;
    out.truncate(n);
    out.extend_from_slice(events);
    tandem_kernel::record::seal(&mut out).map_err(|e| anyhow::anyhow!("session: {e}"))?;
    Ok(out)
}

/// Replay a session file on this machine: build the kernel from its
/// header (with the shipped forest when it names a learned follower), play
/// the events, and return the telemetry stream the kernel published. An
/// error names what failed: the header, the configuration, or the
/// playback (a desync means the kernel asked for another call than the
/// recording holds next).
pub fn replay(file: &[u8]) -> anyhow::Result<Vec<u8>> {
    use tandem_hal::record::{Player, PlayerClock, PlayerHost, PlayerJoints, PlayerSensor};
    let (header, events) =
        tandem_kernel::record::parse(file).map_err(|e| anyhow::anyhow!("session: {e}"))?;
    let mut kernel = tandem_kernel::record::kernel(&header)
        .map_err(|e| anyhow::anyhow!("session configuration: {e}"))?;
    if let Some(f) = crate::forest_model::follower(header.kernel.follower)
        .map_err(|e| anyhow::anyhow!("default forest: {e:?}"))?
    {
        kernel.set_forest_follower(Some(f));
    }
    let player = RefCell::new(Player::new(events));
    let mut stream = Vec::new();
    let mut sink_error = None;
    {
        let mut hal = tandem_hal::Parts::new(
            PlayerClock(&player),
            PlayerSensor(&player),
            PlayerJoints {
                player: &player,
                commands: heapless::Vec::new(),
            },
            PlayerHost {
                player: &player,
                sink: |t: &Telemetry| {
                    if sink_error.is_none() {
                        sink_error = telemetry_stream_push(&mut stream, t).err();
                    }
                },
            },
        );
        for _ in 0..header.ticks {
            kernel.tick(&mut hal);
        }
    }
    if let Some(e) = sink_error {
        return Err(e.context("replay"));
    }
    let p = player.into_inner();
    if let Some(e) = p.error() {
        anyhow::bail!("playback failed at byte {}: {e:?}", p.position());
    }
    if !p.finished() {
        anyhow::bail!(
            "playback ended at byte {} of {}: events left over",
            p.position(),
            events.len()
        );
    }
    Ok(stream)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A session with a planner message (0.5 s into
    /// `co-manipulation-followers`) replays to the same telemetry. A plan
    /// message is the largest event; until the event bound grew with it,
    /// the recorder dropped it and the replay ran without the plan.
    #[test]
    fn a_session_with_a_plan_replays_identically() {
        let text = include_str!("../../scenarios/co-manipulation-followers.toml");
        let base = crate::scenario::Scenario::from_toml(text, "co-manipulation-followers").unwrap();
        let s = base.expand().remove(0).1;
        let (file, telemetry) = crate::scenario::run::record(&s, 700).unwrap();
        let replayed = replay(&file).unwrap();
        assert_eq!(replayed.len(), telemetry.len());
        let first = replayed.iter().zip(&telemetry).position(|(a, b)| a != b);
        assert_eq!(first, None, "telemetry differs at byte {first:?}");
    }

    /// A recorded in-process session replays to the same telemetry, byte
    /// for byte, on the same machine.
    #[test]
    fn a_recorded_session_replays_identically() {
        let s = crate::scenario::Scenario::from_toml(crate::scenario::DEFAULT_SCENARIO, "default")
            .unwrap();
        let (file, telemetry) = crate::scenario::run::record(&s, 1500).unwrap();
        assert!(telemetry.len() > 1000 * 50);
        let replayed = replay(&file).unwrap();
        assert!(replayed == telemetry, "telemetry differs");
        // A corrupted byte anywhere in the events is refused, not replayed
        // silently (the events' CRC-32).
        for k in 1..8 {
            let mut bad = file.clone();
            let at = bad.len() * k / 8;
            bad[at] ^= 0xff;
            let e = replay(&bad).unwrap_err();
            assert!(e.to_string().contains("checksum"), "byte {at}: {e}");
        }
    }
}
