//! # tandem-cli
//!
//! The `tandem` command (`src/main.rs`) and what only it needs:
//!
//! - [`commands`]: one file per command, each with its arguments and `run`;
//! - [`session`]: a scenario as separate processes — what every process of a
//!   session shares, the orchestration of `tandem run`, and the records;
//! - [`io`]: atomic output files, CSV input with line and column in its
//!   errors, input errors and the exit codes;
//! - [`report`]: CSV, SVG plots and the HTML summary of a run;
//! - [`exit`]: the exit codes;
//! - [`counters`]: the telemetry's counters, named, for every place that
//!   prints them;
//! - [`benchhal`]: the deterministic kernel set-up that `tandem jitter` and
//!   the benchmarks tick.
//!
//! The simulation itself is [`tandem_sim`]; buses, the host link and
//! real-time set-up are [`tandem_hostio`]. Nothing depends on this crate.
#![warn(missing_docs)]

pub mod benchhal;
pub mod commands;
pub mod counters;
pub mod exit;
pub mod io;
pub mod report;
pub mod session;
