//! The joint bus on the host: transports ("ports") that carry CAN and CAN FD
//! frames between processes, and the kernel-side HAL over them.
//!
//! - [`BusPort`]: one attachment to a bus. Every attachment sees every frame
//!   the other attachments send, as on a CAN bus (a port does not receive
//!   its own frames).
//! - [`socketcan_port`]: SocketCAN (`vcan0`, `can0`, …) with a CAN FD raw
//!   socket, through the `socketcan` crate's embedded-can frames.
//! - [`shm`]: a shared-memory bus for machines without CAN: a memory-mapped
//!   file under `/dev/shm` holding a lock-free ring.
//! - [`joint_bus`], [`ft`]: the HAL implementations ([`tandem_hal::JointBus`],
//!   [`tandem_hal::ForceTorqueSensor`]) over a port.
//! - the far side (the simulated drives and the F/T node as CANopen nodes)
//!   is [`crate::node`].
//! - [`load`]: the bus-load budget (`tandem bus-load`).
//!
//! `--bus` selection ([`BusChoice`]): `vcan0`/`can1`/… opens SocketCAN,
//! `shm:NAME` the shared-memory bus `/dev/shm/tandem-bus-NAME`, `auto` (the
//! default) picks `vcan0` when that interface exists, else `shm:default`.

pub mod ft;
pub mod joint_bus;
pub mod load;
pub mod shm;
pub mod socketcan_port;

use std::time::Duration;
use tandem_canopen::BusFrame;

/// Monotonic nanoseconds (CLOCK_MONOTONIC), the time base every bus process
/// shares on one machine ([`crate::link::monotonic_now`]).
pub fn monotonic_ns() -> u64 {
    crate::link::monotonic_now().as_nanos()
}

/// A failure of the transport itself.
#[derive(Debug)]
#[non_exhaustive]
pub enum PortError {
    /// Operating-system error.
    Io(std::io::Error),
    /// The controller reports bus-off.
    BusOff,
    /// An error frame (not bus-off) was received; the bits are SocketCAN's
    /// error class.
    ErrorFrame(u32),
    /// The transmit queue is full; the frame was dropped.
    TxFull,
}

impl std::fmt::Display for PortError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PortError::Io(e) => write!(f, "i/o: {e}"),
            PortError::BusOff => f.write_str("bus off"),
            PortError::ErrorFrame(c) => write!(f, "error frame (class {c:#x})"),
            PortError::TxFull => f.write_str("transmit queue full"),
        }
    }
}

impl std::error::Error for PortError {}

impl From<std::io::Error> for PortError {
    fn from(e: std::io::Error) -> Self {
        PortError::Io(e)
    }
}

/// One attachment to a CAN bus.
pub trait BusPort: Send {
    /// Send a frame. Never blocks: a full queue is [`PortError::TxFull`].
    fn send(&mut self, frame: &BusFrame) -> Result<(), PortError>;
    /// The next received frame, or `Ok(None)`. Never blocks.
    fn try_recv(&mut self) -> Result<Option<BusFrame>, PortError>;
    /// Block until a frame may be available or `timeout` passes.
    fn wait(&mut self, timeout: Duration) -> Result<(), PortError>;
    /// Frames this port lost because it read too slowly (ring overrun).
    fn lost(&self) -> u64 {
        0
    }
    /// A description for logs (`socketcan:vcan0`, `shm:default`).
    fn describe(&self) -> String;
}

/// Which bus to use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BusChoice {
    /// A SocketCAN interface.
    SocketCan(String),
    /// The shared-memory bus with this name.
    Shm(String),
}

impl BusChoice {
    /// Resolve a `--bus` argument: `auto`, `shm:NAME`, `shm`, or an interface
    /// name. `auto` prefers `vcan0` when it exists.
    pub fn resolve(arg: &str) -> BusChoice {
        if arg == "auto" {
            if interface_exists("vcan0") {
                BusChoice::SocketCan("vcan0".into())
            } else {
                BusChoice::Shm("default".into())
            }
        } else if arg == "shm" {
            BusChoice::Shm("default".into())
        } else if let Some(name) = arg.strip_prefix("shm:") {
            BusChoice::Shm(name.into())
        } else {
            BusChoice::SocketCan(arg.into())
        }
    }

    /// Check a `--bus` argument before anything opens it: `auto`, `shm`,
    /// `shm:NAME` with NAME of `[A-Za-z0-9_-]` (1 to 64 characters), or the
    /// name of an existing CAN network interface (`/sys/class/net/NAME`
    /// with type 280, `ARPHRD_CAN`). The error says what is wrong with it.
    pub fn parse(arg: &str) -> Result<BusChoice, String> {
        if let Some(name) = arg.strip_prefix("shm:") {
            if name.is_empty()
                || name.len() > 64
                || !name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(format!(
                    "--bus {arg:?}: a shared-memory bus name must be 1 to 64 characters of A-Z a-z 0-9 _ - (it names /dev/shm/tandem-bus-NAME)"
                ));
            }
            return Ok(BusChoice::Shm(name.into()));
        }
        if arg == "auto" || arg == "shm" {
            return Ok(Self::resolve(arg));
        }
        let valid_name = !arg.is_empty()
            && arg.len() <= 15
            && !arg.contains('/')
            && arg != "."
            && arg != ".."
            && !arg.chars().any(char::is_whitespace);
        if !valid_name {
            return Err(format!(
                "--bus {arg:?}: expected auto, shm, shm:NAME or a CAN interface name (at most 15 characters, no '/')"
            ));
        }
        if !interface_exists(arg) {
            return Err(format!(
                "--bus {arg:?}: no network interface {arg} on this machine (expected auto, shm, shm:NAME or an existing CAN interface such as vcan0)"
            ));
        }
        let kind = std::fs::read_to_string(
            std::path::Path::new("/sys/class/net")
                .join(arg)
                .join("type"),
        )
        .unwrap_or_default();
        if kind.trim() != "280" {
            return Err(format!(
                "--bus {arg:?}: network interface {arg} is not a CAN interface (type {}, CAN is 280)",
                kind.trim()
            ));
        }
        Ok(BusChoice::SocketCan(arg.into()))
    }

    /// Open a new attachment.
    pub fn open(&self) -> anyhow::Result<Box<dyn BusPort>> {
        Ok(match self {
            BusChoice::SocketCan(iface) => Box::new(socketcan_port::SocketCanPort::open(iface)?),
            BusChoice::Shm(name) => Box::new(shm::ShmPort::open(name)?),
        })
    }
}

impl std::fmt::Display for BusChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BusChoice::SocketCan(i) => write!(f, "socketcan:{i}"),
            BusChoice::Shm(n) => write!(f, "shm:{n} ({})", shm::path_for(n).display()),
        }
    }
}

/// True when a network interface of this name exists.
pub fn interface_exists(name: &str) -> bool {
    std::path::Path::new("/sys/class/net").join(name).exists()
}

impl BusPort for Box<dyn BusPort> {
    fn send(&mut self, frame: &BusFrame) -> Result<(), PortError> {
        (**self).send(frame)
    }
    fn try_recv(&mut self) -> Result<Option<BusFrame>, PortError> {
        (**self).try_recv()
    }
    fn wait(&mut self, timeout: Duration) -> Result<(), PortError> {
        (**self).wait(timeout)
    }
    fn lost(&self) -> u64 {
        (**self).lost()
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
}

#[cfg(test)]
mod parse_tests {
    use super::BusChoice;

    #[test]
    fn bus_arguments_are_checked_before_use() {
        assert_eq!(
            BusChoice::parse("shm:a-1_B"),
            Ok(BusChoice::Shm("a-1_B".into()))
        );
        assert!(BusChoice::parse("auto").is_ok());
        assert!(BusChoice::parse("shm").is_ok());
        for bad in [
            "shm:../x", "shm:", "shm:a b", "bogus", "can99", "a/b", "", "..",
        ] {
            let e = BusChoice::parse(bad).unwrap_err();
            assert!(e.starts_with(&format!("--bus {bad:?}")), "{e}");
        }
        // `lo` exists everywhere and is not CAN.
        assert!(BusChoice::parse("lo")
            .unwrap_err()
            .contains("not a CAN interface"));
    }
}
