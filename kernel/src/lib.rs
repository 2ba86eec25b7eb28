//! # tandem-kernel
//!
//! A fixed-rate control kernel for physical human–robot collaboration. It is
//! `no_std`, never allocates, contains no `unsafe`, and runs behind the
//! traits of [`tandem_hal`].
//!
//! Every millisecond, [`Kernel::tick`](executive::Kernel::tick) runs the
//! 1 kHz chain (design §2):
//!
//! ```text
//! sense (force pipeline) → follow (admittance) → blend (f_h + g_a f_a)
//!       → safety limits → inverse kinematics → joint commands
//! ```
//!
//! and every fifth tick the 200 Hz stage (trajectory re-solve, trust, target
//! and mode logic). The modules are one concept each:
//!
//! | module | concept | source |
//! |---|---|---|
//! | [`force`] | tare, tool gravity compensation, low-pass, deadband, validity | design §3 |
//! | [`admittance`] | M ẍ + D ẋ + K (x − x_rest) = f, exact ZOH | seed 003 eq. 6, design §4 |
//! | [`blend`] | f_tot = f_h + g_a f_a, modes | seed 003 eq. 7, design §5 |
//! | [`ramp`] | jerk-limited ramp for gains | design §5 |
//! | [`trajectory`] | minimum-jerk receding horizon, full/partial constraints | seed 002 §V, design §6 |
//! | [`setpoint`] | the source of x_d, ẋ_d, ẍ_d | design §5–6 |
//! | [`safety`] | velocity/acceleration/jerk/workspace/force/power limits | design §2 |
//! | [`kinematics`] | joint ↔ task space; serial arms: DH table, FK, Jacobian, DLS | design §13 |
//! | [`orientation`] | SO(3): exp/log, orientation error, rotational admittance, angular limits, the orientation stage of the tick (6-D mode for an arm) | design §14 |
//! | [`trust`] | trust model, gate, assist, hand-over trust | seed 000 eq. 8–17, seed 001, design §7 |
//! | [`executive`] | the tick, the state machine, timing | design §2 |
//! | [`forest`] | RF / WRF regression wrench → velocity, flattened tables | seed 004 eq. 5–7, design §8 |
//! | [`regulator`] | PI on the predicted velocity, gross/fine gains | seed 004 Table 1, design §8 |
//! | [`intention`] | LSTM intention classes from guidance, the sequence rule | seed 003, design §12 |
//! | [`task`] | behaviours in contention: paths, activations, the winner | seed 003 eq. 1–5, design §12 |
//!
//! All arithmetic of the control chain is `f64`.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]
// Unit tests may unwrap, index and panic (the Cargo lints deny it everywhere).
#![cfg_attr(
    test,
    allow(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod admittance;
pub mod blend;
pub mod config;
pub mod executive;
pub mod force;
pub mod forest;
pub mod intention;
pub mod kinematics;
pub mod num;
pub mod orientation;
pub mod ramp;
pub mod reason;
#[cfg(feature = "record")]
pub mod record;
pub mod regulator;
pub mod safety;
pub mod setpoint;
pub mod task;
pub mod trajectory;
pub mod trust;

pub use config::ConfigError;
pub use executive::{Counters, FollowerKind, Kernel, KernelConfig, TickReport};
pub use kinematics::{Gantry, GantryConfig, Kinematics};
pub use reason::Reason;
pub use tandem_hal as hal;
pub use tandem_hal::{TaskVector, AXES};

/// The 1 kHz period in seconds.
pub const TICK_PERIOD_S: f64 = 1e-3;
/// The 1 kHz period in nanoseconds.
pub const TICK_PERIOD_NS: u64 = 1_000_000;
/// The 200 Hz stage runs every this many ticks.
pub const SLOW_DIVIDER: u32 = 5;
/// The 200 Hz period in seconds.
pub const SLOW_PERIOD_S: f64 = TICK_PERIOD_S * SLOW_DIVIDER as f64;
