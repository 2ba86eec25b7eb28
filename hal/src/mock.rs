//! Deterministic mock parts for tests, examples and benchmarks (feature
//! `mock`).
//!
//! No system calls and no allocation: the clock is a counter advanced by a
//! fixed step per call, the drives are ideal (feedback = last command), the
//! sensor returns a configured wrench, and the host link is a fixed queue
//! that keeps the latest telemetry. Every part can be told to fail so a test
//! can drive each fault path of the kernel:
//!
//! | part | normal behaviour | injected faults |
//! |---|---|---|
//! | [`StepClock`] | `+step` per [`now`](Clock::now) | error, jump (also backwards) |
//! | [`ConstantSensor`] | the configured wrench, every read | no sample, sensor flag, error |
//! | [`PushSensor`] | a slowly varying push (the bench load) | — |
//! | [`FnSensor`] | whatever a closure returns | whatever the closure returns |
//! | [`IdealJoints`] | feedback = last command, fresh, operation enabled | read/write error, stale feedback, drive state, position offset |
//! | [`NullHost`] | nothing to poll unless queued; keeps the latest telemetry | poll/publish error |
//!
//! [`MockHal`] puts the four together in a [`Parts`]:
//!
//! ```
//! use tandem_hal::mock::MockHal;
//! use tandem_hal::{Clock, Hal};
//!
//! let mut hal = MockHal::default();
//! let t0 = hal.parts().clock.now();
//! let t1 = hal.parts().clock.now();
//! assert_eq!(t1.unwrap().as_nanos() - t0.unwrap().as_nanos(), 500_000);
//! ```

use crate::error::{Error, ErrorKind};
use crate::joint::{DriveState, JointCommand, JointFeedback};
use crate::msg::{
    HostMessage, Mode, OperatorCode, OperatorCommand, Telemetry, MAX_TELEMETRY_JOINTS,
};
use crate::time::{Duration, Instant};
use crate::traits::{Clock, ForceTorqueSensor, HostLink, JointBus, Parts};
use crate::wrench::{Wrench, WrenchSample};
use core::convert::Infallible;

/// The four default mock parts: a 500 µs step clock, a zero-wrench sensor,
/// four ideal joints at zero and an empty host link.
pub type MockHal = Parts<StepClock, ConstantSensor, IdealJoints, NullHost>;

/// An injected clock failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockFault(pub ErrorKind);

impl Error for ClockFault {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

/// An injected force/torque sensor failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SensorFault(pub ErrorKind);

impl Error for SensorFault {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

/// An injected joint-bus failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusFault(pub ErrorKind);

impl Error for BusFault {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

/// An injected host-link failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkFault(pub ErrorKind);

impl Error for LinkFault {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

// ---- clock ------------------------------------------------------------------

/// A clock that advances a fixed step on every call to [`now`](Clock::now).
///
/// The kernel reads the clock twice per tick (start and end), so the default
/// step of 500 µs gives a 1 ms tick period and a 500 µs execution time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepClock {
    now: u64,
    step: u64,
    fail: Option<ErrorKind>,
}

impl StepClock {
    /// The default step, ns (two calls per tick → a 1 ms period).
    pub const DEFAULT_STEP_NS: u64 = 500_000;

    /// A clock at 0 advancing `step_ns` per call.
    pub const fn new(step_ns: u64) -> Self {
        StepClock {
            now: 0,
            step: step_ns,
            fail: None,
        }
    }

    /// The time the last call returned (0 before the first call).
    pub const fn current(&self) -> Instant {
        Instant(self.now)
    }

    /// The step per call, ns.
    pub const fn step(&self) -> u64 {
        self.step
    }

    /// Change the step per call.
    pub fn set_step(&mut self, step_ns: u64) {
        self.step = step_ns;
    }

    /// Move the clock forward by `d` without a call (a late tick).
    pub fn advance(&mut self, d: Duration) {
        self.now = self.now.saturating_add(d.as_nanos());
    }

    /// Set the clock to `t`; an earlier `t` makes the clock go backwards.
    pub fn set(&mut self, t: Instant) {
        self.now = t.as_nanos();
    }

    /// Fail every call with `kind` (`None`: work again).
    pub fn fail_with(&mut self, kind: Option<ErrorKind>) {
        self.fail = kind;
    }
}

impl Default for StepClock {
    fn default() -> Self {
        StepClock::new(StepClock::DEFAULT_STEP_NS)
    }
}

impl Clock for StepClock {
    type Error = ClockFault;
    fn now(&mut self) -> Result<Instant, ClockFault> {
        if let Some(kind) = self.fail {
            return Err(ClockFault(kind));
        }
        self.now = self.now.saturating_add(self.step);
        Ok(Instant(self.now))
    }
}

// ---- sensors ------------------------------------------------------------------

/// What a [`ConstantSensor`] does on each read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SensorBehaviour {
    /// Return the configured wrench.
    #[default]
    Sample,
    /// Return `Ok(None)`: no new sample.
    Silent,
    /// Return the configured wrench with the sensor's own fault flag set.
    Flagged,
    /// Return an error of this kind.
    Fail(ErrorKind),
}

/// A sensor returning a configured wrench on every read, stamped 1 ms apart.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ConstantSensor {
    /// The wrench every sample carries (may be set to non-finite values).
    pub wrench: Wrench,
    /// What the next reads do.
    pub behaviour: SensorBehaviour,
    reads: u64,
}

impl ConstantSensor {
    /// A sensor returning `wrench`.
    pub const fn new(wrench: Wrench) -> Self {
        ConstantSensor {
            wrench,
            behaviour: SensorBehaviour::Sample,
            reads: 0,
        }
    }

    /// Reads so far (including silent and failing ones).
    pub const fn reads(&self) -> u64 {
        self.reads
    }
}

impl ForceTorqueSensor for ConstantSensor {
    type Error = SensorFault;
    fn read(&mut self) -> Result<Option<WrenchSample>, SensorFault> {
        self.reads = self.reads.saturating_add(1);
        let sample = |sensor_fault| WrenchSample {
            stamp: Instant(self.reads.saturating_mul(1_000_000)),
            wrench: self.wrench,
            sensor_fault,
        };
        match self.behaviour {
            SensorBehaviour::Sample => Ok(Some(sample(false))),
            SensorBehaviour::Silent => Ok(None),
            SensorBehaviour::Flagged => Ok(Some(sample(true))),
            SensorBehaviour::Fail(kind) => Err(SensorFault(kind)),
        }
    }
}

/// A sensor returning a slowly varying push (period 4000 reads, ±8 N in x,
/// ±4 N in y, ±0.8 N·m about z): the benchmark load.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PushSensor(pub u64);

impl ForceTorqueSensor for PushSensor {
    type Error = Infallible;
    fn read(&mut self) -> Result<Option<WrenchSample>, Infallible> {
        self.0 = self.0.wrapping_add(1);
        let phase = (self.0 % 4000) as f64 / 4000.0 * core::f64::consts::TAU;
        let f = 8.0 * libm::sin(phase);
        Ok(Some(WrenchSample {
            stamp: Instant(self.0.wrapping_mul(1_000_000)),
            wrench: Wrench {
                force: [f, 0.5 * f, 0.0],
                torque: [0.0, 0.0, 0.1 * f],
            },
            sensor_fault: false,
        }))
    }
}

/// A scripted sensor: every read calls the closure with the read count
/// (1 for the first read).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FnSensor<F> {
    script: F,
    reads: u64,
}

impl<F> FnSensor<F>
where
    F: FnMut(u64) -> Result<Option<WrenchSample>, SensorFault>,
{
    /// A sensor driven by `script`.
    pub const fn new(script: F) -> Self {
        FnSensor { script, reads: 0 }
    }
}

impl<F> ForceTorqueSensor for FnSensor<F>
where
    F: FnMut(u64) -> Result<Option<WrenchSample>, SensorFault>,
{
    type Error = SensorFault;
    fn read(&mut self) -> Result<Option<WrenchSample>, SensorFault> {
        self.reads = self.reads.saturating_add(1);
        (self.script)(self.reads)
    }
}

// ---- joints -------------------------------------------------------------------

/// Ideal drives: the feedback is the last command (plus an optional offset),
/// fresh every read, in the configured drive state (operation enabled).
///
/// Up to [`MAX_TELEMETRY_JOINTS`] joints; faults are injected with
/// [`fail_read`](Self::fail_read), [`fail_write`](Self::fail_write),
/// [`set_stale`](Self::set_stale), [`set_drive`](Self::set_drive) and
/// [`set_offset`](Self::set_offset).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdealJoints {
    n: usize,
    feedback: [JointFeedback; MAX_TELEMETRY_JOINTS],
    offset: [f64; MAX_TELEMETRY_JOINTS],
    commands: [JointCommand; MAX_TELEMETRY_JOINTS],
    drive: DriveState,
    stale: bool,
    read_fail: Option<ErrorKind>,
    write_fail: Option<ErrorKind>,
    writes: u64,
}

impl IdealJoints {
    /// `n` joints at zero (clamped to `1..=MAX_TELEMETRY_JOINTS`).
    pub fn new(n: usize) -> Self {
        IdealJoints {
            n: n.clamp(1, MAX_TELEMETRY_JOINTS),
            feedback: [JointFeedback::default(); MAX_TELEMETRY_JOINTS],
            offset: [0.0; MAX_TELEMETRY_JOINTS],
            commands: [JointCommand::default(); MAX_TELEMETRY_JOINTS],
            drive: DriveState::OperationEnabled,
            stale: false,
            read_fail: None,
            write_fail: None,
            writes: 0,
        }
    }

    /// Joints at `positions` (one per joint, at most `MAX_TELEMETRY_JOINTS`).
    pub fn at(positions: &[f64]) -> Self {
        let mut j = IdealJoints::new(positions.len());
        for (fb, p) in j.feedback.iter_mut().zip(positions.iter()) {
            fb.position = *p;
        }
        j
    }

    /// The number of joints.
    pub const fn len(&self) -> usize {
        self.n
    }

    /// Always false: there is at least one joint.
    pub const fn is_empty(&self) -> bool {
        false
    }

    /// The commands of the latest write (one per joint).
    pub fn commands(&self) -> &[JointCommand] {
        self.commands.get(..self.n).unwrap_or(&[])
    }

    /// The feedback the next read returns (before the offset).
    pub fn feedback(&self) -> &[JointFeedback] {
        self.feedback.get(..self.n).unwrap_or(&[])
    }

    /// Successful writes so far.
    pub const fn writes(&self) -> u64 {
        self.writes
    }

    /// Fail every read with `kind` (`None`: work again).
    pub fn fail_read(&mut self, kind: Option<ErrorKind>) {
        self.read_fail = kind;
    }

    /// Fail every write with `kind` (`None`: work again).
    pub fn fail_write(&mut self, kind: Option<ErrorKind>) {
        self.write_fail = kind;
    }

    /// While `stale`, reads succeed but deliver nothing (no entry fresh).
    pub fn set_stale(&mut self, stale: bool) {
        self.stale = stale;
    }

    /// The drive state every joint reports (default operation enabled).
    pub fn set_drive(&mut self, drive: DriveState) {
        self.drive = drive;
    }

    /// Add `offset` to the measured position of `joint` (a following error);
    /// false if there is no such joint.
    pub fn set_offset(&mut self, joint: usize, offset: f64) -> bool {
        match self.offset.get_mut(..self.n).and_then(|o| o.get_mut(joint)) {
            Some(o) => {
                *o = offset;
                true
            }
            None => false,
        }
    }
}

impl Default for IdealJoints {
    /// Four joints (the gantry's x, y, z, yaw) at zero.
    fn default() -> Self {
        IdealJoints::new(crate::AXES)
    }
}

impl JointBus for IdealJoints {
    type Error = BusFault;
    fn read(&mut self, out: &mut [JointFeedback]) -> Result<(), BusFault> {
        if let Some(kind) = self.read_fail {
            return Err(BusFault(kind));
        }
        if self.stale {
            return Ok(());
        }
        let src = self.feedback.iter().zip(self.offset.iter()).take(self.n);
        for (o, (f, off)) in out.iter_mut().zip(src) {
            *o = *f;
            o.position = f.position + off;
            o.fresh = true;
            o.drive = self.drive;
        }
        Ok(())
    }

    fn write(&mut self, commands: &[JointCommand]) -> Result<(), BusFault> {
        if let Some(kind) = self.write_fail {
            return Err(BusFault(kind));
        }
        let dst = self.feedback.iter_mut().zip(self.commands.iter_mut());
        for ((f, last), c) in dst.take(self.n).zip(commands.iter()) {
            f.position = c.position;
            f.velocity = c.velocity;
            *last = *c;
        }
        self.writes = self.writes.saturating_add(1);
        Ok(())
    }
}

// ---- host link ------------------------------------------------------------------

/// Messages a [`NullHost`] can hold for [`poll`](HostLink::poll).
pub const HOST_QUEUE: usize = 32;

/// A host link with nothing to say unless messages are queued; it keeps the
/// latest telemetry.
#[derive(Debug, Clone, Default)]
pub struct NullHost {
    queue: heapless::Deque<Result<HostMessage, ErrorKind>, HOST_QUEUE>,
    latest: Option<Telemetry>,
    begun: u64,
    published: u64,
    sequence: u32,
    poll_fail: Option<ErrorKind>,
    publish_fail: Option<ErrorKind>,
}

impl NullHost {
    /// An empty link.
    pub const fn new() -> Self {
        NullHost {
            queue: heapless::Deque::new(),
            latest: None,
            begun: 0,
            published: 0,
            sequence: 0,
            poll_fail: None,
            publish_fail: None,
        }
    }

    /// Queue `msg` for a later poll; false (and dropped) if the queue is full.
    pub fn push(&mut self, msg: HostMessage) -> bool {
        self.queue.push_back(Ok(msg)).is_ok()
    }

    /// Queue a message that fails when polled with `kind` (what a real link
    /// reports for a rejected message); false if the queue is full.
    pub fn push_error(&mut self, kind: ErrorKind) -> bool {
        self.queue.push_back(Err(kind)).is_ok()
    }

    /// [`HostLink::begin_tick`] calls so far.
    pub const fn ticks_begun(&self) -> u64 {
        self.begun
    }

    /// Queue an operator command (numbered in order); false if the queue is full.
    pub fn operator(&mut self, code: OperatorCode, mode: Mode) -> bool {
        self.sequence = self.sequence.wrapping_add(1);
        self.push(HostMessage::Operator(OperatorCommand {
            sequence: self.sequence,
            code: code as u8,
            mode: mode as u8,
            reserved: [0; 2],
        }))
    }

    /// Messages still queued.
    pub fn pending(&self) -> usize {
        self.queue.len()
    }

    /// The latest telemetry published.
    pub const fn latest(&self) -> Option<&Telemetry> {
        self.latest.as_ref()
    }

    /// Telemetry samples published so far.
    pub const fn published(&self) -> u64 {
        self.published
    }

    /// Fail every poll with `kind` (`None`: work again).
    pub fn fail_poll(&mut self, kind: Option<ErrorKind>) {
        self.poll_fail = kind;
    }

    /// Fail every publish with `kind` (`None`: work again).
    pub fn fail_publish(&mut self, kind: Option<ErrorKind>) {
        self.publish_fail = kind;
    }
}

impl HostLink for NullHost {
    type Error = LinkFault;
    fn begin_tick(&mut self) {
        self.begun = self.begun.saturating_add(1);
    }
    fn poll(&mut self) -> Result<Option<HostMessage>, LinkFault> {
        if let Some(kind) = self.poll_fail {
            return Err(LinkFault(kind));
        }
        self.queue.pop_front().transpose().map_err(LinkFault)
    }

    fn publish(&mut self, telemetry: &Telemetry) -> Result<(), LinkFault> {
        if let Some(kind) = self.publish_fail {
            return Err(LinkFault(kind));
        }
        self.latest = Some(*telemetry);
        self.published = self.published.saturating_add(1);
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::indexing_slicing)]
mod tests {
    use super::*;
    use crate::traits::Hal;

    #[test]
    fn step_clock_steps_and_fails() {
        let mut c = StepClock::new(10);
        assert_eq!(c.now(), Ok(Instant(10)));
        assert_eq!(c.now(), Ok(Instant(20)));
        c.fail_with(Some(ErrorKind::Device));
        assert_eq!(c.now(), Err(ClockFault(ErrorKind::Device)));
        c.fail_with(None);
        c.set(Instant(5));
        assert_eq!(c.now(), Ok(Instant(15)));
        assert_eq!(c.current(), Instant(15));
    }

    #[test]
    fn ideal_joints_echo_commands_and_inject_faults() {
        let mut j = IdealJoints::at(&[0.1, 0.2]);
        let mut fb = [JointFeedback::default(); 2];
        assert_eq!(j.read(&mut fb), Ok(()));
        assert_eq!(fb[1].position, 0.2);
        assert!(fb[0].fresh && fb[0].drive == DriveState::OperationEnabled);
        let c = JointCommand {
            position: 0.5,
            velocity: 1.0,
            request: crate::DriveRequest::EnableOperation,
        };
        assert_eq!(j.write(&[c, c]), Ok(()));
        assert_eq!(j.commands(), &[c, c]);
        assert!(j.set_offset(0, 0.01));
        assert!(!j.set_offset(2, 0.01));
        let mut fb = [JointFeedback::default(); 2];
        assert_eq!(j.read(&mut fb), Ok(()));
        assert_eq!(fb[0].position, 0.51);
        assert_eq!(fb[1].position, 0.5);
        j.set_stale(true);
        let mut fb = [JointFeedback::default(); 2];
        assert_eq!(j.read(&mut fb), Ok(()));
        assert!(!fb[0].fresh);
        j.fail_read(Some(ErrorKind::Timeout));
        assert_eq!(j.read(&mut fb), Err(BusFault(ErrorKind::Timeout)));
        j.fail_write(Some(ErrorKind::Overflow));
        assert_eq!(j.write(&[c, c]), Err(BusFault(ErrorKind::Overflow)));
        assert_eq!(j.writes(), 1);
    }

    #[test]
    fn sensors_return_what_they_are_told() {
        let w = Wrench::from_array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]);
        let mut s = ConstantSensor::new(w);
        assert_eq!(s.read().ok().flatten().map(|x| x.wrench), Some(w));
        s.behaviour = SensorBehaviour::Silent;
        assert_eq!(s.read(), Ok(None));
        s.behaviour = SensorBehaviour::Flagged;
        assert_eq!(s.read().ok().flatten().map(|x| x.sensor_fault), Some(true));
        s.behaviour = SensorBehaviour::Fail(ErrorKind::Disconnected);
        assert_eq!(s.read(), Err(SensorFault(ErrorKind::Disconnected)));
        assert_eq!(s.reads(), 4);
        let mut f = FnSensor::new(|n| {
            if n > 1 {
                Ok(None)
            } else {
                Err(SensorFault(ErrorKind::Other))
            }
        });
        assert!(f.read().is_err());
        assert_eq!(f.read(), Ok(None));
        let mut p = PushSensor::default();
        assert!(p
            .read()
            .ok()
            .flatten()
            .is_some_and(|x| x.wrench.is_finite()));
    }

    #[test]
    fn null_host_queues_and_keeps_telemetry() {
        let mut hal = MockHal::default();
        let parts = hal.parts();
        assert_eq!(parts.host.poll(), Ok(None));
        assert!(parts.host.operator(OperatorCode::Enable, Mode::Passive));
        assert_eq!(parts.host.pending(), 1);
        assert!(matches!(parts.host.poll(), Ok(Some(HostMessage::Operator(c))) if c.sequence == 1));
        let t = Telemetry {
            tick: 7,
            ..Telemetry::default()
        };
        assert_eq!(parts.host.publish(&t), Ok(()));
        assert_eq!(parts.host.latest().map(|t| t.tick), Some(7));
        assert_eq!(parts.host.published(), 1);
        parts.host.fail_poll(Some(ErrorKind::Disconnected));
        assert_eq!(parts.host.poll(), Err(LinkFault(ErrorKind::Disconnected)));
        parts.host.fail_publish(Some(ErrorKind::Overflow));
        assert!(parts.host.publish(&t).is_err());
        for _ in 0..HOST_QUEUE {
            assert!(parts.host.operator(OperatorCode::Hold, Mode::Passive));
        }
        assert!(!parts.host.operator(OperatorCode::Hold, Mode::Passive));
    }
}
