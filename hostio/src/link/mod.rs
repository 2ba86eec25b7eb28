//! # The host link over iceoryx2
//!
//! The kernel's host side receives vision summaries, planner results and
//! operator commands from separate processes over zero-copy shared memory
//! (iceoryx2 0.10 publish-subscribe) and publishes its telemetry the same
//! way, without ever blocking the 1 kHz loop.
//!
//! - [`config`]: the one place for the iceoryx2 configuration, the service
//!   names (`tandem/<instance>/<channel>`) and each channel's QoS;
//! - [`wire`]: the payload wrapper ([`wire::Wire`]) and the per-sample type
//!   header ([`wire::WireHeader`]); the hal stays free of iceoryx2;
//! - [`endpoint`]: nodes (with start-up clean-up of dead nodes), services,
//!   typed never-blocking senders and receivers;
//! - [`validate`]: the checks every inbound message passes before the kernel
//!   sees it, with the reasons they are rejected;
//! - [`host`]: [`IoxHostLink`], the `tandem_hal::HostLink` implementation;
//! - [`clock`]: `CLOCK_MONOTONIC`, the clock all processes stamp with.
//!
//! Recovery: a subscriber keeps working when its publisher's process dies;
//! a restarted publisher (new node, new publisher id) is picked up by the
//! next `receive()` with no action on the kernel side, and its sequence
//! numbers start afresh. The restarted process's node cleans up the dead
//! node's resources when it is created ([`endpoint::Endpoint::open`]).

pub mod clock;
pub mod config;
pub mod endpoint;
pub mod error;
pub mod host;
pub mod validate;
pub mod wire;

pub use clock::{monotonic_now, MonotonicClock};
pub use config::{Channel, IpcConfig, Qos};
pub use endpoint::{Endpoint, Receiver, Sender, Sent};
pub use error::LinkError;
pub use host::{
    ChannelStats, HostLinkConfig, IoxHostLink, LinkStats, DEFAULT_CHANNEL_BUDGET, INBOUND,
};
pub use validate::{GapPolicy, Limits, RejectReason};
pub use wire::{Wire, WireHeader, WireMessage};
