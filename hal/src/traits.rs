//! The HAL traits. Each has one concern and its own error type.

use crate::error::Error;
use crate::joint::{JointCommand, JointFeedback};
use crate::msg::{HostMessage, Telemetry};
use crate::time::Instant;
use crate::wrench::WrenchSample;

/// A monotonic clock.
pub trait Clock {
    /// Error type.
    type Error: Error;
    /// The current time. Must never go backwards.
    fn now(&mut self) -> Result<Instant, Self::Error>;
}

/// A six-axis force/torque sensor.
pub trait ForceTorqueSensor {
    /// Error type.
    type Error: Error;
    /// The newest sample, or `Ok(None)` when no new sample has arrived since
    /// the previous call. Never blocks.
    fn read(&mut self) -> Result<Option<WrenchSample>, Self::Error>;
}

/// The joint drives.
pub trait JointBus {
    /// Error type.
    type Error: Error;
    /// Fill `feedback` (one entry per joint, in joint order) with the newest
    /// feedback; entries that did not update keep `fresh == false`. Never blocks.
    fn read(&mut self, feedback: &mut [JointFeedback]) -> Result<(), Self::Error>;
    /// Send this cycle's commands (one per joint) and the cycle's
    /// synchronisation (a CANopen SYNC on a CAN bus). Never blocks.
    fn write(&mut self, commands: &[JointCommand]) -> Result<(), Self::Error>;
}

/// The link to the host processes (vision, planner, operator, telemetry).
///
/// Per tick the kernel calls [`HostLink::begin_tick`] once, then
/// [`HostLink::poll`] until `Ok(None)` or its own message budget is spent;
/// an `Err` (a rejected message, a failed receive) does not end the tick's
/// reading. A link with several inbound channels should serve them fairly
/// (the Linux host link gives each a budget per tick and rotates the order),
/// so that one flooded channel cannot delay another.
pub trait HostLink {
    /// Error type.
    type Error: Error;
    /// A new tick's reading begins: a link that shares a per-tick budget
    /// among its channels resets it here. The default does nothing.
    fn begin_tick(&mut self) {}
    /// The next pending message, or `Ok(None)` when none is pending (or
    /// every channel with messages has spent this tick's budget). Never
    /// blocks.
    fn poll(&mut self) -> Result<Option<HostMessage>, Self::Error>;
    /// Publish telemetry. Never blocks: if the transport is full the sample
    /// is dropped (and the implementation may count it).
    fn publish(&mut self, telemetry: &Telemetry) -> Result<(), Self::Error>;
}

/// Mutable access to every part of a HAL at once.
pub struct HalParts<'a, C, S, J, H> {
    /// The clock.
    pub clock: &'a mut C,
    /// The force/torque sensor.
    pub sensor: &'a mut S,
    /// The joint bus.
    pub joints: &'a mut J,
    /// The host link.
    pub host: &'a mut H,
}

/// A complete hardware abstraction: the four parts the kernel needs.
pub trait Hal {
    /// The clock.
    type Clock: Clock;
    /// The force/torque sensor.
    type Sensor: ForceTorqueSensor;
    /// The joint bus.
    type Joints: JointBus;
    /// The host link.
    type Host: HostLink;
    /// Borrow all parts at once.
    fn parts(&mut self) -> HalParts<'_, Self::Clock, Self::Sensor, Self::Joints, Self::Host>;
}

/// A [`Hal`] made of four owned parts: the one implementation of the trait
/// every HAL needs (the host's in-process, bench and bus HALs, the mock).
///
/// ```
/// # use tandem_hal::{Hal, Parts};
/// fn ticks<C, S, J, H>(hal: &mut Parts<C, S, J, H>)
/// where
///     Parts<C, S, J, H>: Hal,
/// {
///     let _parts = hal.parts();
/// }
/// ```
#[derive(Debug, Clone, Default)]
pub struct Parts<C, S, J, H> {
    /// The clock.
    pub clock: C,
    /// The force/torque sensor.
    pub sensor: S,
    /// The joint bus.
    pub joints: J,
    /// The host link.
    pub host: H,
}

impl<C, S, J, H> Parts<C, S, J, H> {
    /// The four parts.
    pub const fn new(clock: C, sensor: S, joints: J, host: H) -> Self {
        Parts {
            clock,
            sensor,
            joints,
            host,
        }
    }
}

impl<C: Clock, S: ForceTorqueSensor, J: JointBus, H: HostLink> Hal for Parts<C, S, J, H> {
    type Clock = C;
    type Sensor = S;
    type Joints = J;
    type Host = H;
    fn parts(&mut self) -> HalParts<'_, C, S, J, H> {
        HalParts {
            clock: &mut self.clock,
            sensor: &mut self.sensor,
            joints: &mut self.joints,
            host: &mut self.host,
        }
    }
}
