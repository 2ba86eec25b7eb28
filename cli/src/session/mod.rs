//! One co-carry session as separate processes, the way it runs on a robot:
//!
//! ```text
//!   tandem plant ──(joint bus: vcan0 or shared memory)── tandem kernel
//!        │ truth (iceoryx2)                                 ▲  │ telemetry
//!        ▼                                                  │  ▼
//!   tandem vision ──── vision summaries (iceoryx2) ─────────┘  tandem planner
//!                                     plans, operator commands ┘ (iceoryx2)
//! ```
//!
//! - [`crate::commands::kernel`]: `tandem kernel`, the kernel at 1 kHz behind a HAL made of
//!   the real parts — [`tandem_hostio::bus::joint_bus::CanJointBus`] and
//!   [`tandem_hostio::bus::ft::CanForceTorque`] on the joint bus,
//!   [`tandem_hostio::link::IoxHostLink`] to the host processes, `CLOCK_MONOTONIC`.
//! - `tandem plant --session FILE`: the drives, the F/T node, the object and
//!   the partner of the scenario ([`tandem_hostio::node::plant`]); it publishes the
//!   partner's hands as [`tandem_hal::msg::PlantTruth`] for the camera.
//! - `tandem vision --session FILE`: the simulated camera of the scenario.
//! - `tandem planner --session FILE`: the scenario's timed events, sent on
//!   the kernel's clock ([`crate::commands::planner::session`]).
//! - [`orchestrate`]: `tandem run` starts the four, shows progress, stops
//!   them, and merges their records ([`record`]) into the report.
//!
//! Every process that plays a part of a scenario takes the same
//! [`SessionArgs`] (`--session FILE [--variant NAME] [--max-seconds S]`), so
//! each one can also be started by hand in its own terminal.

pub mod lifetime;
pub mod orchestrate;
pub mod record;

use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use tandem_sim::scenario::Scenario;

/// Which scenario (and variant) a session process plays its part of.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SessionArgs {
    /// Scenario file (TOML) of the session this process is part of.
    #[arg(long = "session")]
    pub session: Option<PathBuf>,
    /// The scenario's variant (required when it has variants).
    #[arg(long, requires = "session")]
    pub variant: Option<String>,
    /// Shorten the scenario to at most this many seconds.
    #[arg(long, requires = "session")]
    pub max_seconds: Option<f64>,
}

impl SessionArgs {
    /// The scenario these options select, if any.
    pub fn load(&self) -> Result<Option<Scenario>> {
        let Some(path) = &self.session else {
            return Ok(None);
        };
        let text = crate::io::read_text(path)?;
        let base = Scenario::from_toml(&text, &path.display().to_string())
            .map_err(crate::io::input_error)?;
        select(&base, self.variant.as_deref(), self.max_seconds)
            .map(Some)
            .map_err(crate::io::input_error)
    }

    /// The command-line arguments that select the same scenario in a child.
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        if let Some(p) = &self.session {
            a.push("--session".into());
            a.push(p.display().to_string());
        }
        if let Some(v) = &self.variant {
            a.push("--variant".into());
            a.push(v.clone());
        }
        if let Some(m) = self.max_seconds {
            a.push("--max-seconds".into());
            a.push(m.to_string());
        }
        a
    }
}

/// The run of `base` named by `variant`, shortened to `max_seconds`.
pub fn select(
    base: &Scenario,
    variant: Option<&str>,
    max_seconds: Option<f64>,
) -> Result<Scenario> {
    let runs = base.expand();
    let mut s = match (variant, runs.len()) {
        (None, 1) => runs
            .into_iter()
            .next()
            .map(|r| r.1)
            .context("scenario expands to no run")?,
        (None, _) => bail!(
            "scenario `{}` has variants ({}): name one with --variant",
            base.name,
            base.variants
                .iter()
                .map(|v| v.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        (Some(v), _) => match runs.into_iter().find(|r| r.0.as_deref() == Some(v)) {
            Some(r) => r.1,
            None => bail!("scenario `{}` has no variant `{v}`", base.name),
        },
    };
    if let Some(m) = max_seconds {
        s.shorten(m)?;
    }
    Ok(s)
}

/// How long a session process may take to end after a stop signal before
/// its [`lifetime::exit_guard`] ends it.
pub const EXIT_GRACE: std::time::Duration = std::time::Duration::from_millis(1500);

/// A flag set by SIGTERM, SIGINT or SIGHUP: the session processes end their
/// loop, write their records and exit 0 when it is set; one still running
/// [`EXIT_GRACE`] later exits anyway ([`lifetime::exit_guard`]).
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in lifetime::STOP_SIGNALS {
        signal_hook::flag::register(sig, Arc::clone(&flag))
            .with_context(|| format!("installing the handler of signal {sig}"))?;
    }
    lifetime::stop_signal(EXIT_GRACE)?;
    Ok(flag)
}
