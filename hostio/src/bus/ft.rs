//! The kernel side of the F/T sensor node: [`CanForceTorque`] implements
//! [`tandem_hal::ForceTorqueSensor`] over a [`BusPort`]. It keeps the newest
//! wrench TPDO, counts gaps in the sample counter, malformed frames and
//! heartbeat loss; an EMCY or a lost heartbeat is an error with its reason.

use super::{monotonic_ns, BusPort, PortError};
use std::time::Duration;
use tandem_canopen::{decode_parts, Message, Node, FT_STATUS_FAULT};
use tandem_hal::{ErrorKind, Instant, WrenchSample};

/// An error of [`CanForceTorque`].
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum FtError {
    /// No heartbeat from the F/T node within the timeout.
    HeartbeatLost,
    /// EMCY from the F/T node.
    Emergency {
        /// EMCY code.
        code: u16,
    },
    /// Transport failure.
    Port(String),
}

impl std::fmt::Display for FtError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FtError::HeartbeatLost => f.write_str("F/T node: heartbeat lost"),
            FtError::Emergency { code } => write!(f, "F/T node: EMCY {code:#06x}"),
            FtError::Port(e) => write!(f, "F/T bus transport: {e}"),
        }
    }
}

impl std::error::Error for FtError {}

impl tandem_hal::Error for FtError {
    fn kind(&self) -> ErrorKind {
        match self {
            FtError::HeartbeatLost => ErrorKind::Disconnected,
            FtError::Emergency { .. } => ErrorKind::Device,
            FtError::Port(_) => ErrorKind::Other,
        }
    }
}

/// Counters of the F/T consumer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct FtCounters {
    /// Samples received.
    pub samples: u64,
    /// Samples missing according to the counter.
    pub gaps: u64,
    /// Frames that did not decode.
    pub bad_frames: u64,
}

/// [`tandem_hal::ForceTorqueSensor`] over the F/T node's frames.
pub struct CanForceTorque<P: BusPort> {
    port: P,
    heartbeat_timeout: Duration,
    last_heartbeat: u64,
    last_counter: Option<u8>,
    newest: Option<WrenchSample>,
    counters: FtCounters,
    error: Option<FtError>,
}

impl<P: BusPort> CanForceTorque<P> {
    /// A consumer on `port` with this heartbeat timeout (the clock starts now).
    pub fn new(port: P, heartbeat_timeout: Duration) -> Self {
        CanForceTorque {
            port,
            heartbeat_timeout,
            last_heartbeat: monotonic_ns(),
            last_counter: None,
            newest: None,
            counters: FtCounters::default(),
            error: None,
        }
    }
    /// The counters.
    pub fn counters(&self) -> FtCounters {
        self.counters
    }
}

impl<P: BusPort> tandem_hal::ForceTorqueSensor for CanForceTorque<P> {
    type Error = FtError;

    fn read(&mut self) -> Result<Option<WrenchSample>, FtError> {
        loop {
            let frame = match self.port.try_recv() {
                Ok(Some(f)) => f,
                Ok(None) => break,
                Err(PortError::ErrorFrame(_)) => continue,
                Err(e) => return Err(FtError::Port(e.to_string())),
            };
            let now = monotonic_ns();
            match decode_parts(
                embedded_can::Frame::id(&frame),
                embedded_can::Frame::is_remote_frame(&frame),
                frame.is_fd(),
                embedded_can::Frame::data(&frame),
            ) {
                Ok(Message::Wrench(w)) => {
                    if let Some(prev) = self.last_counter {
                        self.counters.gaps +=
                            u64::from(w.counter.wrapping_sub(prev).wrapping_sub(1));
                    }
                    self.last_counter = Some(w.counter);
                    self.counters.samples += 1;
                    self.newest = Some(WrenchSample {
                        stamp: Instant::from_nanos(now),
                        wrench: w.wrench,
                        sensor_fault: w.status & FT_STATUS_FAULT != 0,
                    });
                }
                Ok(Message::Heartbeat {
                    node: Node::ForceTorque,
                    ..
                }) => self.last_heartbeat = now,
                Ok(Message::Emcy {
                    node: Node::ForceTorque,
                    emcy,
                }) if emcy.code != 0 => {
                    self.error
                        .get_or_insert(FtError::Emergency { code: emcy.code });
                }
                Ok(_) => {}
                Err(_) => self.counters.bad_frames += 1,
            }
        }
        if monotonic_ns().saturating_sub(self.last_heartbeat)
            > self.heartbeat_timeout.as_nanos() as u64
        {
            self.error.get_or_insert(FtError::HeartbeatLost);
        }
        if let Some(e) = &self.error {
            return Err(e.clone());
        }
        Ok(self.newest.take())
    }
}
