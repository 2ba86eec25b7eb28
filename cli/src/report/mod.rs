//! Reports of a run: telemetry CSV, SVG plots and an `index.html` summary.
//!
//! The report folder of a run holds, per scenario `NAME`:
//!
//! - `NAME/telemetry.csv` — one row per recorded tick; columns in
//!   [`csv::COLUMNS`];
//! - the plots of the signals that act ([`plots::all`]): `positions.svg`,
//!   `forces.svg`, `modes.svg` always; `follower.svg` (RF/WRF followers),
//!   `trust.svg` (scenarios with vision), `timing.svg` (every tick of the
//!   kernel process), `handover.svg` (hand-over cues), `arm.svg` (a serial
//!   arm: manipulability with w₀, joint speed / limit, tilt); none for a run with
//!   fewer than two records;
//! - for a joint turn (`[contact]` scenario), [`contact::plots`]:
//!   `contact-cues.svg`, `contact-states.svg`, `contact-hands.svg`;
//!
//! and `index.html` ([`html::render`]) with a summary row per scenario and,
//! per scenario, its criteria and metrics with units ("—" where a metric
//! does not apply), transitions, processes and counters as tables, a
//! failure with the child's log preformatted, and the plots written. Every
//! file is written atomically ([`crate::io::OutputFile`]).

pub mod contact;
pub mod csv;
pub mod html;
pub mod plots;
