//! `tandem run [SCENARIO…]`: run scenarios and write a report.
//!
//! Each scenario (a TOML file, see `scenarios/README.md`) runs the way it
//! would on a robot: plant, kernel, vision and planner as separate
//! processes joined by the joint bus and iceoryx2 ([`crate::session`]), in
//! real time. `--in-process` runs the same scenario with kernel, plant and
//! partner in this process ([`tandem_sim::inproc`]), deterministic and faster
//! than real time. The telemetry, plots and criteria go into the report
//! folder (`index.html` at the top). Every scenario file, `--max-seconds`,
//! `--bus` and the report folder (created, checked writable) are checked
//! before any process starts. Exit codes ([`crate::io`]): 0 every criterion
//! passed, 1 a criterion or a run failed, 2 a usage or input error (naming
//! the file, the key and the problem; e.g. a bad `--bus`, or a bus another
//! session holds) before anything started, 130 / 143 / 129 interrupted by
//! SIGINT / SIGTERM / SIGHUP ([`crate::exit`]): the scenario running is
//! stopped (the kernel with its protective stop), none of the rest is
//! started, and the report, marked interrupted, is written. The report is
//! written in every case but a usage or input error.

use crate::report;
use anyhow::Context;
use clap::Args;
use std::collections::BTreeMap;
use std::path::PathBuf;
use tandem_sim::scenario::metrics::Verdict;
use tandem_sim::scenario::run::Outcome;
use tandem_sim::scenario::Scenario;

use tandem_sim::scenario::DEFAULT_SCENARIO;

/// Options of `tandem run`.
#[derive(Debug, Args)]
#[command(after_long_help = concat!(
    "Telemetry CSV columns (REPORT/NAME/telemetry.csv):\n",
    "  see `tandem run --help-columns`"
))]
pub struct RunArgs {
    /// Scenario files (TOML). Without any, the default lateral co-carry.
    pub scenarios: Vec<PathBuf>,
    /// Report folder (created if missing; checked writable before anything starts).
    #[arg(long, default_value = "reports/latest")]
    pub report: PathBuf,
    /// Shorten every scenario to at most this many seconds (for quick checks).
    #[arg(long)]
    pub max_seconds: Option<f64>,
    /// Print the telemetry CSV columns and exit.
    #[arg(long)]
    pub help_columns: bool,
    /// Run kernel, plant and partner in this process, in simulated time
    /// (deterministic, faster than real time), instead of as processes.
    #[arg(long)]
    pub in_process: bool,
    /// Joint bus of the processes: `auto` (vcan0 if it exists, else a
    /// shared-memory bus of this run), an existing CAN interface (`vcan0`),
    /// or `shm:NAME` (NAME of A-Z a-z 0-9 _ -; refused while another session
    /// holds it). Checked before anything starts; removed at the end.
    #[arg(long, default_value = "auto")]
    pub bus: String,
    /// Host stalls (ms) the kernel process tolerates before a feedback or
    /// sensor timeout faults it; 0 = the real-time settings (K = 3). This
    /// machine class stalls even SCHED_FIFO processes by tens of ms under
    /// load (`tandem jitter`), which a real-time target does not.
    #[arg(long, default_value_t = 50)]
    pub stall_tolerance_ms: u32,
}

/// How `run_scenarios` runs each scenario.
#[derive(Debug, Clone)]
pub enum Runner {
    /// Kernel, plant and partner in this process ([`tandem_sim::scenario::run::run`]).
    InProcess,
    /// Plant, kernel, vision and planner as processes ([`crate::session::orchestrate`]).
    Processes(crate::session::orchestrate::ProcOptions),
}

/// A scenario to run, with the source text its child processes load.
#[derive(Debug, Clone)]
pub struct Source {
    /// The scenario as parsed (possibly shortened).
    pub scenario: Scenario,
    /// Its TOML text.
    pub text: String,
    /// `--max-seconds`, if given.
    pub max_seconds: Option<f64>,
}

impl Source {
    /// Parse `text` (named `origin` in errors), shortened to `max_seconds`.
    pub fn new(text: &str, origin: &str, max_seconds: Option<f64>) -> anyhow::Result<Self> {
        let mut scenario = Scenario::from_toml(text, origin)?;
        if let Some(m) = max_seconds {
            scenario.shorten(m)?;
        }
        Ok(Source {
            scenario,
            text: text.to_owned(),
            max_seconds,
        })
    }
}

struct Done {
    scenario: Scenario,
    outcome: Result<(Outcome, RunInfo), String>,
    plots: Vec<String>,
    frames: Vec<String>,
}

/// What a multi-process run adds to the [`Outcome`] for the report.
#[derive(Debug, Default)]
pub struct RunInfo {
    /// `bus: …` and `NAME: exit status …` per process (empty in process).
    pub processes: Vec<String>,
    /// The kernel's end line, if it wrote one.
    pub end: Option<crate::session::record::KernelLine>,
    /// The stop signal that interrupted the run, if one did.
    pub interrupted: Option<i32>,
}

/// What [`run_scenarios_until`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Summary {
    /// Every criterion and ordering passed and no run failed.
    pub ok: bool,
    /// The stop signal that interrupted the runs, if one did.
    pub interrupted: Option<i32>,
}

/// The pixel camera's sample frames in `sub/frames/` (`frames/NAME.png`,
/// sorted), at most eight spread over the run.
fn sample_frames(sub: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(sub.join("frames"))
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png"))
        .collect();
    names.sort();
    let step = names.len().div_ceil(8).max(1);
    names
        .into_iter()
        .step_by(step)
        .map(|n| format!("frames/{n}"))
        .collect()
}

/// Run one expanded scenario with `runner`; `sub` is its report folder.
fn run_one(
    runner: &Runner,
    src: &Source,
    variant: Option<&str>,
    s: &Scenario,
    sub: &std::path::Path,
    quiet: bool,
) -> anyhow::Result<(Outcome, RunInfo)> {
    let dot = |_: &str| {
        if !quiet {
            use std::io::Write;
            print!(".");
            let _ = std::io::stdout().flush();
        }
    };
    // The sample frames are this run's only.
    let _ = std::fs::remove_dir_all(sub.join("frames"));
    match runner {
        Runner::InProcess => {
            let frames = sub.join("frames");
            tandem_sim::scenario::run::run_with_frames(s, |_| dot(""), Some(&frames))
                .map(|o| (o, RunInfo::default()))
        }
        Runner::Processes(opts) => {
            let file = sub.join("scenario.toml");
            crate::io::write_atomic(&file, src.text.as_bytes())?;
            let session = crate::session::SessionArgs {
                session: Some(file),
                variant: variant.map(str::to_owned),
                max_seconds: src.max_seconds,
            };
            let r = crate::session::orchestrate::run(s, &session, sub, opts, |line| {
                if line.starts_with("progress") {
                    dot(line);
                }
            })?;
            let mut processes = vec![format!("bus: {}", r.bus)];
            processes.extend(r.processes);
            let info = RunInfo {
                processes,
                end: r.end,
                interrupted: r.interrupted,
            };
            let assist = match &s.assist {
                // the session planner's log of the assisting planner
                Some(a) => Some(assist_log(a, sub)?),
                None => None,
            };
            let mut o = tandem_sim::scenario::run::finish_with(
                s,
                r.records,
                r.transitions,
                r.failure,
                assist,
            );
            if let Some(c) = &s.contact {
                // the session planner's log of the joint turn
                let log = sub.join("contact.json");
                match std::fs::read(&log)
                    .map_err(anyhow::Error::from)
                    .and_then(|b| Ok(serde_json::from_slice(&b)?))
                {
                    Ok(l) => o = tandem_sim::scenario::contact::with_turn(s, c, o, l),
                    Err(e) => {
                        o.failure.get_or_insert_with(|| {
                            format!("the planner left no turn log {}: {e}", log.display())
                        });
                    }
                }
            }
            Ok((o, info))
        }
    }
}

/// Run scenarios and write the report; returns whether every criterion passed.
pub fn run_scenarios(
    sources: &[Source],
    runner: &Runner,
    dir: &std::path::Path,
    quiet: bool,
) -> anyhow::Result<bool> {
    Ok(run_scenarios_until(sources, runner, dir, quiet, None)?.ok)
}

/// [`run_scenarios`], stopping at a stop signal recorded in `interrupt` (or
/// in the runner's [`crate::session::orchestrate::ProcOptions::interrupt`]):
/// the scenario running is stopped, the rest are reported as not run, and
/// the report is marked interrupted.
pub fn run_scenarios_until(
    sources: &[Source],
    runner: &Runner,
    dir: &std::path::Path,
    quiet: bool,
    interrupt: Option<&crate::session::lifetime::Interrupt>,
) -> anyhow::Result<Summary> {
    crate::io::ensure_writable_dir(dir, "report folder")?;
    let interrupt = interrupt.or(match runner {
        Runner::Processes(o) => o.interrupt.as_ref(),
        Runner::InProcess => None,
    });
    let mut interrupted: Option<i32> = None;
    let mut done: Vec<Done> = Vec::new();
    let mut order_lines = Vec::new();
    let mut all_ok = true;
    for src in sources {
        let base = &src.scenario;
        let mut by_variant: BTreeMap<String, BTreeMap<String, f64>> = BTreeMap::new();
        for (variant, s) in base.expand() {
            if let Some(sig) = interrupted.or_else(|| interrupt.and_then(|i| i.signal())) {
                interrupted = Some(sig);
                all_ok = false;
                if !quiet {
                    println!("{:<36}  not run (interrupted)", s.name);
                }
                done.push(Done {
                    scenario: s,
                    outcome: Err(format!(
                        "not run: the run was interrupted by {}",
                        crate::session::lifetime::signal_name(sig)
                    )),
                    plots: Vec::new(),
                    frames: Vec::new(),
                });
                continue;
            }
            if !quiet {
                use std::io::Write;
                print!("{:<36} ", s.name);
                let _ = std::io::stdout().flush();
            }
            let sub = dir.join(&s.name);
            std::fs::create_dir_all(&sub)
                .with_context(|| format!("creating report folder {}", sub.display()))?;
            let outcome = run_one(runner, src, variant.as_deref(), &s, &sub, quiet);
            let mut plots = Vec::new();
            let mut frames = Vec::new();
            let outcome = match outcome {
                Ok((o, info)) => {
                    if info.interrupted.is_some() {
                        interrupted = info.interrupted;
                    }
                    report::csv::write(&sub.join("telemetry.csv"), &o.records)?;
                    let hist = match &info.end {
                        Some(crate::session::record::KernelLine::End {
                            exec_histogram, ..
                        }) => report::plots::Timing::AllTicks(exec_histogram),
                        _ => report::plots::Timing::Recorded,
                    };
                    plots = report::plots::all(&sub, &s, &o.records, hist)?;
                    if let Some(c) = &o.contact {
                        plots.extend(report::contact::plots(&sub, c, &o.records)?);
                    }
                    if let Some((ws, log)) = &o.assist {
                        plots.extend(report::plots::assist_run(&sub, ws, log, &o.records)?);
                    }
                    frames = sample_frames(&sub);
                    let ok = o.verdicts.iter().all(|v| v.pass) && o.failure.is_none();
                    all_ok &= ok;
                    if !quiet {
                        println!(" {}", if ok { "pass" } else { "FAIL" });
                        if let Some(f) = &o.failure {
                            println!("    run failed: {f}");
                        }
                        for v in &o.verdicts {
                            let unit = report::html::unit(&v.criterion.metric);
                            println!(
                                "    {:<4} {:<20} = {:>10} {}  {}",
                                if v.pass { "ok" } else { "FAIL" },
                                v.criterion.metric,
                                report::html::value(v.value),
                                unit,
                                bound(v)
                            );
                        }
                    }
                    if let Some(vn) = &variant {
                        by_variant.insert(vn.clone(), o.metrics.clone());
                    }
                    Ok((o, info))
                }
                Err(e) => {
                    all_ok = false;
                    if !quiet {
                        println!(" run failed: {e:#}");
                    }
                    Err(format!("{e:#}"))
                }
            };
            done.push(Done {
                scenario: s,
                outcome,
                plots,
                frames,
            });
        }
        for o in &base.orderings {
            let vals: Vec<f64> = o
                .ascending
                .iter()
                .map(|v| {
                    by_variant
                        .get(v)
                        .and_then(|m| m.get(&o.metric))
                        .copied()
                        .unwrap_or(f64::NAN)
                })
                .collect();
            let ok = vals.windows(2).all(|w| w[0] < w[1]) && vals.iter().all(|v| v.is_finite());
            all_ok &= ok;
            let line = format!(
                "{}: {} ascending {}: {} — {}",
                base.name,
                o.metric,
                o.ascending.join(" < "),
                vals.iter()
                    .map(|v| format!("{v:.3}"))
                    .collect::<Vec<_>>()
                    .join(" < "),
                if ok { "pass" } else { "FAIL" }
            );
            if !quiet {
                println!("  ordering {line}");
            }
            order_lines.push(line);
        }
    }
    let reports: Vec<report::html::ScenarioReport<'_>> = done
        .iter()
        .map(|d| match &d.outcome {
            Ok((o, info)) => report::html::ScenarioReport {
                scenario: &d.scenario,
                metrics: &o.metrics,
                verdicts: &o.verdicts,
                transitions: &o.transitions,
                error: o.failure.clone(),
                processes: &info.processes,
                counters: match &info.end {
                    Some(crate::session::record::KernelLine::End { counters, .. }) => {
                        report::html::counter_rows(counters)
                    }
                    _ => Vec::new(),
                },
                plots: &d.plots,
                frames: d.frames.clone(),
                memory: d
                    .scenario
                    .task
                    .as_ref()
                    .and_then(|t| t.metrics(&o.records).ok())
                    .map(|(_, wm)| wm.to_html()),
            },
            Err(e) => report::html::ScenarioReport {
                scenario: &d.scenario,
                metrics: &EMPTY,
                verdicts: &[],
                transitions: &[],
                error: Some(e.clone()),
                processes: &[],
                counters: Vec::new(),
                plots: &[],
                memory: None,
                frames: Vec::new(),
            },
        })
        .collect();
    let title = match interrupted {
        Some(sig) => format!(
            "tandem run report (interrupted by {})",
            crate::session::lifetime::signal_name(sig)
        ),
        None => "tandem run report".to_owned(),
    };
    let mut html = report::html::render(&title, &reports);
    if let Some(sig) = interrupted {
        let name = crate::session::lifetime::signal_name(sig);
        html = html.replacen(
            "<h2>Summary</h2>",
            &format!(
                "<p class=\"interrupted\"><strong>Interrupted by {name}.</strong> The scenario running was stopped (the kernel with its protective stop, in its transitions); the scenarios after it were not run.</p><h2>Summary</h2>"
            ),
            1,
        );
    }
    if !order_lines.is_empty() {
        let extra: String = order_lines
            .iter()
            .map(|l| format!("<li>{l}</li>"))
            .collect();
        html = html.replacen(
            "<h2>Summary</h2>",
            &format!("<h2>Orderings</h2><ul>{extra}</ul><h2>Summary</h2>"),
            1,
        );
    }
    crate::io::write_atomic(&dir.join("index.html"), html.as_bytes())?;
    Ok(Summary {
        ok: all_ok,
        interrupted,
    })
}

static EMPTY: BTreeMap<String, f64> = BTreeMap::new();

fn bound(v: &Verdict) -> String {
    match (v.criterion.min, v.criterion.max) {
        (Some(a), Some(b)) => format!("in [{a}, {b}]"),
        (Some(a), None) => format!(">= {a}"),
        (None, Some(b)) => format!("<= {b}"),
        (None, None) => String::new(),
    }
}

/// The workspace and the session planner's log (`assist.json`) of an
/// `[assist]` run as processes.
pub fn assist_log(
    a: &tandem_sim::scenario::assist::AssistSection,
    dir: &std::path::Path,
) -> anyhow::Result<(
    tandem_sim::assist_plan::Workspace,
    tandem_sim::scenario::assist::AssistLog,
)> {
    let ws = a.load_workspace()?;
    let path = dir.join("assist.json");
    let bytes = std::fs::read(&path)
        .with_context(|| format!("the session planner's assist log {}", path.display()))?;
    let log = serde_json::from_slice(&bytes)
        .with_context(|| format!("the session planner's assist log {}", path.display()))?;
    Ok((ws, log))
}

/// `tandem run`.
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    if args.help_columns {
        println!("{}", report::csv::columns_help());
        return Ok(());
    }
    // Bad input is refused here, before any process starts (exit code 2):
    // every scenario file, --max-seconds, --bus, the report folder.
    // From here on a stop signal ends the run in order (docs/sessions.md).
    let interrupt = crate::session::lifetime::Interrupt::install()?;
    let mut bus_claim = None;
    if !args.in_process {
        let choice =
            tandem_hostio::bus::BusChoice::parse(&args.bus).map_err(crate::io::input_error)?;
        if let (tandem_hostio::bus::BusChoice::Shm(name), true) = (&choice, args.bus != "auto") {
            bus_claim = Some(
                crate::session::lifetime::BusClaim::claim(name).map_err(crate::io::input_error)?,
            );
        }
    }
    let mut sources = Vec::new();
    if args.scenarios.is_empty() {
        sources.push(
            Source::new(DEFAULT_SCENARIO, "default scenario", args.max_seconds)
                .map_err(crate::io::input_error)?,
        );
    }
    for p in &args.scenarios {
        let text = crate::io::read_text(p)?;
        sources.push(
            Source::new(&text, &p.display().to_string(), args.max_seconds)
                .map_err(crate::io::input_error)?,
        );
    }
    // A scenario from pixels needs the OpenCV vision node.
    for (p, src) in args.scenarios.iter().zip(&sources) {
        let vision = src.scenario.vision;
        if vision.is_some_and(|v| v.source == tandem_sim::pixel_camera::VisionSource::Pixels) {
            tandem_sim::pixel_camera::check_node().map_err(|e| {
                crate::io::input_error(format!(
                    "{}: [vision] source = \"pixels\": {e:#}",
                    p.display()
                ))
            })?;
        }
    }
    crate::io::ensure_writable_dir(&args.report, "report folder")?;
    let runner = if args.in_process {
        Runner::InProcess
    } else {
        Runner::Processes(crate::session::orchestrate::ProcOptions {
            bus: args.bus.clone(),
            stall_tolerance_ms: args.stall_tolerance_ms,
            interrupt: Some(interrupt.clone()),
            bus_claimed: bus_claim.is_some(),
            ..Default::default()
        })
    };
    let how = match &runner {
        Runner::InProcess => "kernel, plant and partner in one process, simulated time".to_owned(),
        Runner::Processes(o) => format!(
            "plant, kernel, vision and planner as processes in real time, joint bus {}",
            match tandem_hostio::bus::BusChoice::resolve(&o.bus) {
                tandem_hostio::bus::BusChoice::Shm(_) if o.bus == "auto" =>
                    "auto: shared memory (no vcan0 here)".to_owned(),
                c => format!("{c}"),
            }
        ),
    };
    println!(
        "tandem run: {} scenario(s), {how}; report in {}",
        sources.len(),
        args.report.display()
    );
    let summary = run_scenarios_until(&sources, &runner, &args.report, false, Some(&interrupt))?;
    drop(bus_claim);
    let index = args.report.join("index.html");
    println!("report: {}", index.display());
    if let Some(sig) = summary.interrupted {
        return Err(crate::exit::Exit::interrupted(
            sig,
            format!(
                "interrupted by {}: the session was stopped; the report is marked interrupted ({})",
                crate::session::lifetime::signal_name(sig),
                index.display()
            ),
        ));
    }
    if !summary.ok {
        anyhow::bail!("a criterion failed (see the report)");
    }
    Ok(())
}
