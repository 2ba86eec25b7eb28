//! # tandem-hal
//!
//! The hardware abstraction the tandem kernel runs behind, in the
//! embedded-hal style: small traits with one concern each ([`Clock`],
//! [`ForceTorqueSensor`], [`JointBus`], [`HostLink`]), each with an error type
//! whose [`Error::kind`] maps to the `#[non_exhaustive]` [`ErrorKind`], and the
//! plain data types that cross them.
//!
//! The crate is `no_std` and allocation-free. Every message type that can
//! arrive from another process ([`msg`]) is `#[repr(C)]`, fixed size, and holds
//! only integers and floats: enumerations travel as raw codes and are decoded
//! by checked conversions, so a corrupt payload can be rejected but never
//! produce an invalid value.
//!
//! Units are SI throughout: metres, radians, seconds, newtons, newton-metres.
//! Times are [`Instant`]s: nanoseconds of a monotonic clock.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod error;
pub mod joint;
#[cfg(feature = "mock")]
pub mod mock;
pub mod msg;
pub mod pose;
#[cfg(feature = "record")]
pub mod record;
pub mod time;
pub mod traits;
pub mod wrench;

pub use error::{Error, ErrorKind};
pub use joint::{DriveRequest, DriveState, JointCommand, JointFeedback};
pub use pose::{Pose, Quaternion};
pub use time::{Duration, Instant};
pub use traits::{Clock, ForceTorqueSensor, Hal, HalParts, HostLink, JointBus, Parts};
pub use wrench::{Wrench, WrenchSample};

/// Number of task-space axes the kernel controls: x, y, z (metres) and yaw
/// about z (radians).
pub const AXES: usize = 4;

/// Task-space vector: `[x, y, z, yaw]`, or the matching rates/forces
/// (`[F_x, F_y, F_z, τ_z]` for generalised forces).
pub type TaskVector = [f64; AXES];
