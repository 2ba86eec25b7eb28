//! # tandem-host-sim
//!
//! The Linux host side of tandem:
//!
//! - [`sim`]: the simulated plant — the carried object, the human partner,
//!   the drives and the force/torque sensor;
//! - [`inproc`]: an in-process HAL that joins the kernel to the plant
//!   directly (no bus, no shared memory), for closed-loop tests and the
//!   default run;
//! - [`link`]: the host link over iceoryx2 (vision, planner, operator in;
//!   telemetry out) and the nodes that use it (`tandem vision`, `planner`);

//! - [`demos`]: synthetic co-manipulation demonstrations (seed 004 protocol)
//!   for the forest follower;
//! - [`forest_model`]: the default trained forest follower shipped in `data/`;
//! - [`replay`]: offline tools that run one kernel module over a CSV file;
//! - [`run`]: `tandem run`;
//! - [`jitter`]: `tandem jitter`, the kernel loop's timing jitter against cyclictest;
//! - the `tandem` binary (`src/main.rs`) exposing all of it.
#![warn(missing_docs)]

pub mod benchhal;
pub mod bus;
pub mod inproc;
pub mod jitter;
pub mod link;
pub mod nodes;

pub mod demos;
pub mod forest_model;
pub mod replay;
pub mod report;
pub mod run;
pub mod scenario;
pub mod session;
pub mod sim;
