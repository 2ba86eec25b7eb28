//! # tandem-sim
//!
//! The simulation of a tandem robot cell, with no process, bus or
//! command-line code in it (no clap, iceoryx2 or socketcan):
//!
//! - [`plant`]: the ONE plant model — CiA 402 drives with friction, the
//!   carried object, the human partner and the F/T sensor — that every
//!   runner steps, in process or behind the joint bus;
//! - [`camera`]: the simulated overhead camera and tracker that turn the
//!   partner's hands into vision summaries;
//! - [`demos`]: synthetic co-manipulation demonstrations (seed 004 protocol)
//!   for the forest follower, and [`forest_model`]: the default trained
//!   forest shipped in `data/`;
//! - [`inproc`]: the in-process HAL that joins a kernel to the plant;
//! - [`scenario`]: the scenario file format, its metrics and criteria, and
//!   the in-process runner;
//! - [`record`]: recording a session's HAL calls for the bit-identical
//!   replay on the host and on a microcontroller;
//! - [`task`]: seed 003's working memory (schemas, conditions, the
//!   behaviour sets for the kernel's contention).
#![warn(missing_docs)]

pub mod assist_plan;
pub mod camera;
pub mod demos;
pub mod forest_model;
pub mod inproc;
pub mod pixel_camera;
pub mod plant;
pub mod record;
pub mod robot;
pub mod scenario;
pub mod task;
