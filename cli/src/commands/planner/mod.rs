//! `tandem planner`: sends plans and mode changes to the kernel over the
//! host link — either a planner scenario's steps at their wall-clock times
//! ([`script`]) or a session scenario's `[[events]]` on the kernel's clock
//! ([`session`]).

pub mod contact;
pub mod script;
pub mod session;

use crate::commands::IpcArgs;
use anyhow::Result;
use std::path::PathBuf;

/// `tandem planner` arguments.
#[derive(Debug, clap::Args)]
pub struct PlannerArgs {
    /// IPC options.
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// The planner scenario (TOML, see [`script`]).
    #[arg(long, required_unless_present = "session")]
    pub scenario: Option<PathBuf>,
    /// Instead: send a session scenario's `[[events]]` on the kernel's clock (see [`session`]).
    #[command(flatten)]
    pub session: crate::session::SessionArgs,
    /// Exit this many seconds after the last step (default: run until killed).
    #[arg(long)]
    pub linger: Option<f64>,
    /// For a session scenario with a `[contact]` section: write the turn's samples and actions (JSON) here (see [`contact`]).
    #[arg(long, requires = "session")]
    pub contact_log: Option<PathBuf>,
    /// For a session scenario with an `[assist]` section: write the assisting planner's log (JSON: plans applied with their paths and tree sizes, late, failed) here when the planner ends.
    #[arg(long, requires = "session")]
    pub assist_log: Option<PathBuf>,
}

/// Run `tandem planner`.
pub fn run(args: PlannerArgs) -> Result<()> {
    match (args.session.load()?, args.scenario) {
        (Some(s), _) => match &s.contact {
            Some(c) => contact::run(
                &args.ipc.config()?,
                &s,
                c,
                args.contact_log.as_deref(),
                args.linger,
            ),
            None => session::run(
                &args.ipc.config()?,
                &s,
                args.linger,
                args.assist_log.as_deref(),
            ),
        },
        (None, Some(p)) => script::run_planner(
            &args.ipc.config()?,
            &script::Scenario::load(&p)?,
            args.linger,
        ),
        (None, None) => anyhow::bail!("planner: give --scenario or --session"),
    }
}
