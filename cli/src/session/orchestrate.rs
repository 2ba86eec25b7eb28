//! `tandem run`'s process orchestration: one scenario run as four
//! processes — plant, kernel, vision (when the scenario has a camera) and
//! planner — started from this binary, joined by the joint bus and
//! iceoryx2, each with its own log in the report folder.
//!
//! - Start: stale resources of sessions that are gone are removed
//!   ([`lifetime::sweep_stale`]); the shared-memory bus is claimed
//!   ([`lifetime::BusClaim`]); the session's iceoryx2 configuration (its own
//!   prefix and root folder) is written to `iceoryx2.toml` in the scenario's
//!   report folder and every child loads it. Then plant, vision, planner,
//!   then the kernel (which waits for the drives' heartbeats), all in one
//!   process group of their own, each with `PR_SET_PDEATHSIG` (SIGTERM for
//!   the kernel, so it makes its protective stop; SIGKILL for the others).
//! - Progress: the kernel's status lines (one per second) are passed on.
//! - Stop: the kernel ends itself after the scenario's duration; then the
//!   others get SIGTERM and [`STOP_TIMEOUT`] to exit, then SIGKILL.
//! - Interrupt (SIGINT, SIGTERM, SIGHUP to `tandem run`, see
//!   [`ProcOptions::interrupt`]): the kernel gets SIGTERM (its protective
//!   stop, recorded) and [`INTERRUPT_KERNEL_TIMEOUT`], the others SIGTERM and
//!   [`INTERRUPT_TIMEOUT`], then the group SIGKILL; the run is marked
//!   interrupted ([`ProcRun::interrupted`]).
//! - Failure: a child that exits before the kernel is done, a kernel that
//!   does not start within [`START_TIMEOUT`] or does not finish within the
//!   duration plus [`RUN_MARGIN`], or a kernel exiting non-zero ends the
//!   run with that reason (the child's name and how it ended, the last lines
//!   of its log). Whatever was recorded up to then still goes into the report.
//! - End, however it ends: no process of the group is left, the bus file and
//!   its lock are removed, and so is every iceoryx2 resource of the session
//!   ([`tandem_hostio::link::config::remove_session_resources`]).

use super::lifetime::{self, BusClaim, Interrupt};
use super::SessionArgs;
use crate::session::record::{self, KernelLine, KernelRecord, PlantLine};
use anyhow::{Context, Result};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tandem_hostio::bus::BusChoice;
use tandem_sim::inproc::Record;
use tandem_sim::scenario::Scenario;

/// Time the kernel has to report that its loop started.
pub const START_TIMEOUT: Duration = Duration::from_secs(40);
/// Time beyond the scenario's duration before the run is declared hung.
pub const RUN_MARGIN: Duration = Duration::from_secs(30);
/// Time the kernel keeps running after another process died (so that its
/// reaction — the fault and protective stop — is in the record).
pub const GRACE: Duration = Duration::from_secs(1);
/// Time a child has to exit after SIGTERM.
pub const STOP_TIMEOUT: Duration = Duration::from_secs(5);
/// On an interrupt: time the kernel has for its protective stop and record.
pub const INTERRUPT_KERNEL_TIMEOUT: Duration = Duration::from_millis(1200);
/// On an interrupt: time the other children have after SIGTERM.
pub const INTERRUPT_TIMEOUT: Duration = Duration::from_millis(400);

/// How to run the processes.
#[derive(Debug, Clone)]
pub struct ProcOptions {
    /// The joint bus (`auto`, an interface, `shm:NAME`).
    pub bus: String,
    /// The `tandem` binary to start (default: this executable).
    pub exe: Option<PathBuf>,
    /// `tandem kernel --stall-tolerance-ms` (0: the real-time settings).
    pub stall_tolerance_ms: u32,
    /// Extra arguments for the plant (e.g. `--inject exit:3000`).
    pub plant_args: Vec<String>,
    /// Set by a stop signal to the caller (`tandem run` installs it): the
    /// run stops at once, the kernel with its protective stop.
    pub interrupt: Option<Interrupt>,
    /// The caller already holds the claim of an explicit `shm:NAME` bus
    /// (for all its runs); otherwise each run claims its bus.
    pub bus_claimed: bool,
}

impl Default for ProcOptions {
    fn default() -> Self {
        ProcOptions {
            bus: "auto".into(),
            exe: None,
            stall_tolerance_ms: 50,
            plant_args: Vec::new(),
            interrupt: None,
            bus_claimed: false,
        }
    }
}

/// What a multi-process run produced.
#[derive(Debug)]
pub struct ProcRun {
    /// Merged records (kernel telemetry with the plant's truth).
    pub records: Vec<Record>,
    /// Kernel transitions as text.
    pub transitions: Vec<String>,
    /// Why the run failed, if it did.
    pub failure: Option<String>,
    /// The bus used.
    pub bus: String,
    /// One line per process: name, exit status.
    pub processes: Vec<String>,
    /// The kernel's end line (its counters and every tick's execution-time
    /// histogram), if it wrote one.
    pub end: Option<KernelLine>,
    /// The stop signal that interrupted the run, if one did.
    pub interrupted: Option<i32>,
}

struct Proc {
    name: &'static str,
    child: Child,
    log: PathBuf,
    status: Option<ExitStatus>,
}

impl Proc {
    fn poll(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().ok().flatten();
        }
        self.status
    }

    /// SIGTERM, wait up to `timeout`, then SIGKILL. Returns a note if it had to be killed.
    fn stop(&mut self, timeout: Duration) -> Option<String> {
        if self.poll().is_some() {
            return None;
        }
        // SAFETY: kill(2) on our own child's pid with a valid signal number.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM);
        }
        let t = Instant::now();
        while t.elapsed() < timeout {
            if self.poll().is_some() {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        self.status = self.child.wait().ok();
        Some(format!(
            "{} did not stop within {timeout:?} of SIGTERM and was killed",
            self.name
        ))
    }

    fn tail(&self, n: usize) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(n)..].join("\n    ")
    }
}

fn describe(s: Option<ExitStatus>) -> String {
    use std::os::unix::process::ExitStatusExt;
    match s {
        None => "still running".into(),
        Some(s) => match (s.code(), s.signal()) {
            (Some(c), _) => format!("exit status {c}"),
            (None, Some(sig)) => {
                format!("killed by {} (signal {sig})", lifetime::signal_name(sig))
            }
            _ => format!("{s}"),
        },
    }
}

/// How a child ended, as a sentence part: `ended with exit status 3`, `was
/// killed by SIGKILL (signal 9)`.
fn ended(s: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match s.signal() {
        Some(_) => format!("was {}", describe(Some(s))),
        None => format!("ended with {}", describe(Some(s))),
    }
}

fn spawn(
    exe: &Path,
    name: &'static str,
    args: &[String],
    logs: &Path,
    pipe_stdout: bool,
    group: u32,
) -> Result<Proc> {
    let log = logs.join(format!("{name}.log"));
    // Truncate, then append: stderr (this handle) and the stdout relay share the file.
    std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
    let out = std::fs::OpenOptions::new().append(true).open(&log)?;
    let err = out.try_clone()?;
    let mut cmd = Command::new(exe);
    cmd.args(args)
        .stdin(Stdio::null())
        .stderr(Stdio::from(err))
        .env(
            "RUST_LOG",
            std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
        );
    if pipe_stdout {
        cmd.stdout(Stdio::piped());
    } else {
        cmd.stdout(Stdio::from(out));
    }
    // The kernel makes its protective stop when this process dies; the
    // others just die.
    let death = if name == "kernel" {
        libc::SIGTERM
    } else {
        libc::SIGKILL
    };
    lifetime::child_setup(&mut cmd, group, death);
    let child = cmd
        .spawn()
        .with_context(|| format!("starting the {name} process ({})", exe.display()))?;
    Ok(Proc {
        name,
        child,
        log,
        status: None,
    })
}

/// Run `s` as processes. `scenario_file` holds the scenario's source (the
/// children load it with `--session`); `variant` names the variant of it
/// that `s` is. `dir` receives `logs/` and the records. `progress` gets
/// each status line of the kernel.
pub fn run(
    s: &Scenario,
    session: &SessionArgs,
    dir: &Path,
    opts: &ProcOptions,
    mut progress: impl FnMut(&str),
) -> Result<ProcRun> {
    static RUNS: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let k = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let instance = format!("run-{}-{k}", std::process::id());
    let choice = BusChoice::parse(&opts.bus).map_err(anyhow::Error::msg)?;
    let bus = match choice {
        BusChoice::Shm(_) if opts.bus == "auto" => format!("shm:tandem-{instance}"),
        _ => opts.bus.clone(),
    };
    let mut start_notes = lifetime::sweep_stale();
    // The shared-memory bus is this session's until it ends (and removed then).
    let _claim = match BusChoice::resolve(&bus) {
        BusChoice::Shm(name) if !(opts.bus_claimed && bus == opts.bus) => {
            Some(BusClaim::claim(&name)?)
        }
        _ => None,
    };
    // An explicit bus held by the caller: a fresh bus file per run.
    let _fresh = match BusChoice::resolve(&bus) {
        BusChoice::Shm(name) if opts.bus_claimed && bus == opts.bus => {
            let f = tandem_hostio::bus::shm::path_for(&name);
            let _ = std::fs::remove_file(&f);
            Some(RemoveOnDrop(f))
        }
        _ => None,
    };
    let ipc_cfg = tandem_hostio::link::IpcConfig::new(&instance)?.for_session(&instance)?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let ipc_file = dir.join("iceoryx2.toml");
    ipc_cfg.write_file(&ipc_file)?;
    // However the run ends: its iceoryx2 resources go (after its processes).
    let _ipc_cleanup = IpcCleanup(ipc_cfg);
    let exe = match &opts.exe {
        Some(e) => e.clone(),
        None => std::env::current_exe().context("locating the tandem binary")?,
    };
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs)?;
    let kernel_rec = dir.join("kernel.jsonl");
    let plant_rec = dir.join("plant.jsonl");
    let _ = std::fs::remove_file(&kernel_rec);
    let _ = std::fs::remove_file(&plant_rec);
    let sess = session.to_args();
    let ipc = [
        "--instance".to_string(),
        instance.clone(),
        "--iox2-config".to_string(),
        ipc_file.display().to_string(),
    ];
    // Every child bounds its own life too, in case this process dies.
    let life = format!(
        "{:.0}",
        s.duration + (START_TIMEOUT + RUN_MARGIN).as_secs_f64()
    );
    let with = |head: &[&str], extra: &[String]| -> Vec<String> {
        head.iter()
            .map(|x| x.to_string())
            .chain(sess.iter().cloned())
            .chain(ipc.iter().cloned())
            .chain(extra.iter().cloned())
            .collect()
    };

    let mut procs: Vec<Proc> = Vec::new();
    let mut failure: Option<String> = None;
    // The session's process group: led by the first child (the plant).
    let mut group = 0u32;
    let started = (|| -> Result<()> {
        procs.push(spawn(
            &exe,
            "plant",
            &with(
                &["plant", "--bus", &bus],
                &[
                    vec![
                        "--record".into(),
                        plant_rec.display().to_string(),
                        "--duration".into(),
                        life.clone(),
                    ],
                    opts.plant_args.clone(),
                ]
                .concat(),
            ),
            &logs,
            false,
            0,
        )?);
        group = procs[0].child.id();
        if let Some(v) = &s.vision {
            let mut extra = vec!["--duration".to_string(), life.clone()];
            if v.source == tandem_sim::pixel_camera::VisionSource::Pixels {
                extra.push("--frames".into());
                extra.push(dir.join("frames").display().to_string());
            }
            procs.push(spawn(
                &exe,
                "vision",
                &with(&["vision"], &extra),
                &logs,
                false,
                group,
            )?);
        }
        let mut planner_args = vec!["--linger".to_string(), life.clone()];
        if s.contact.is_some() {
            let log = dir.join("contact.json");
            let _ = std::fs::remove_file(&log);
            planner_args.extend(["--contact-log".to_string(), log.display().to_string()]);
        }
        if s.assist.is_some() {
            let log = dir.join("assist.json");
            let _ = std::fs::remove_file(&log);
            planner_args.extend(["--assist-log".to_string(), log.display().to_string()]);
        }
        procs.push(spawn(
            &exe,
            "planner",
            &with(&["planner"], &planner_args),
            &logs,
            false,
            group,
        )?);
        procs.push(spawn(
            &exe,
            "kernel",
            &with(
                &["kernel", "--bus", &bus],
                &[
                    "--record".into(),
                    kernel_rec.display().to_string(),
                    "--stall-tolerance-ms".into(),
                    opts.stall_tolerance_ms.to_string(),
                ],
            ),
            &logs,
            true,
            group,
        )?);
        Ok(())
    })();
    if let Err(e) = started {
        failure = Some(format!("{e:#}"));
    }

    // The kernel's stdout: to its log and, line by line, to the monitor.
    let (tx, rx) = mpsc::channel::<String>();
    if let Some(kp) = procs.iter_mut().find(|p| p.name == "kernel") {
        if let Some(out) = kp.child.stdout.take() {
            let log = kp.log.clone();
            std::thread::spawn(move || {
                use std::io::Write;
                let mut f = std::fs::OpenOptions::new().append(true).open(log).ok();
                for line in BufReader::new(out).lines().map_while(Result::ok) {
                    if let Some(f) = f.as_mut() {
                        let _ = writeln!(f, "{line}");
                    }
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            });
        }
    }

    let t_start = Instant::now();
    let mut loop_started: Option<Instant> = None;
    let run_limit = Duration::from_secs_f64(s.duration) + RUN_MARGIN;
    let mut died: Option<Instant> = None;
    let mut interrupted: Option<i32> = None;
    loop {
        if let Some(sig) = opts.interrupt.as_ref().and_then(Interrupt::signal) {
            interrupted = Some(sig);
            failure = Some(format!(
                "interrupted by {}: the session was stopped (the kernel with a protective stop)",
                lifetime::signal_name(sig)
            ));
            break;
        }
        // After a child died, let the kernel react (its fault is the point
        // of a protective stop) for GRACE before stopping it.
        if failure.is_some() && died.is_none_or(|d| d.elapsed() >= GRACE) {
            break;
        }
        while let Ok(line) = rx.try_recv() {
            if line.contains("loop starts") {
                loop_started = Some(Instant::now());
            }
            progress(&line);
        }
        let mut kernel_done = false;
        for p in procs.iter_mut() {
            if failure.is_some() && p.name != "kernel" {
                continue;
            }
            if let Some(st) = p.poll() {
                if p.name == "kernel" {
                    kernel_done = true;
                    if !st.success() && failure.is_none() {
                        failure = Some(format!(
                            "the kernel process {}:\n    {}",
                            ended(st),
                            p.tail(6)
                        ));
                    }
                } else {
                    failure = Some(format!(
                        "the {} process {} before the kernel finished:\n    {}",
                        p.name,
                        ended(st),
                        p.tail(6)
                    ));
                    died = Some(Instant::now());
                }
            }
        }
        if kernel_done {
            break;
        }
        match loop_started {
            _ if failure.is_some() => {}
            None if t_start.elapsed() > START_TIMEOUT => {
                failure = Some(format!(
                    "the kernel did not start its loop within {START_TIMEOUT:?} (bus start-up; see logs/kernel.log)"
                ));
            }
            Some(t) if t.elapsed() > run_limit => {
                failure = Some(format!(
                    "the kernel did not finish within the scenario's {} s plus {RUN_MARGIN:?}",
                    s.duration
                ));
            }
            _ => {}
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // Kernel first (it makes its protective stop and writes its record on
    // SIGTERM), then the others; then nothing of the group may be left.
    let mut notes = Vec::new();
    procs.sort_by_key(|p| p.name != "kernel");
    for p in procs.iter_mut() {
        let timeout = match (interrupted, p.name) {
            (None, _) => STOP_TIMEOUT,
            (Some(_), "kernel") => INTERRUPT_KERNEL_TIMEOUT,
            (Some(_), _) => INTERRUPT_TIMEOUT,
        };
        if let Some(n) = p.stop(timeout) {
            notes.push(n);
        }
    }
    if lifetime::group_alive(group) {
        lifetime::signal_group(group, libc::SIGKILL);
        notes.push("processes of the session's group were left and were killed".into());
    }
    while let Ok(line) = rx.try_recv() {
        progress(&line);
    }
    let processes: Vec<String> = procs
        .iter()
        .map(|p| format!("{}: {}", p.name, describe(p.status)))
        .collect();

    let kernel = if kernel_rec.exists() {
        KernelRecord::from_lines(record::read_lines::<KernelLine>(&kernel_rec)?)
    } else {
        KernelRecord::default()
    };
    let plant: Vec<PlantLine> = if plant_rec.exists() {
        record::read_lines(&plant_rec)?
    } else {
        Vec::new()
    };
    if let (
        Some(KernelLine::End {
            stopped_by: Some(sig),
            ..
        }),
        Some(f),
    ) = (&kernel.end, failure.as_mut())
    {
        f.push_str(&format!(
            "\n    the kernel recorded its protective stop on {sig}"
        ));
    }
    if failure.is_none() && kernel.end.is_none() {
        failure = Some("the kernel's record has no end line".into());
    }
    if failure.is_none() && plant.is_empty() {
        failure = Some("the plant recorded nothing".into());
    }
    if let (Some(f), false) = (failure.as_mut(), notes.is_empty()) {
        f.push_str(&format!("\n    {}", notes.join("\n    ")));
    }
    let mut transitions = std::mem::take(&mut start_notes)
        .into_iter()
        .map(|n| format!("start-up: {n}"))
        .collect::<Vec<_>>();
    transitions.extend(kernel.transitions);
    if let Some(KernelLine::End {
        ticks,
        late_ticks,
        missed_ticks,
        exec_max_ns,
        bus: b,
        stopped_by,
        ..
    }) = &kernel.end
    {
        transitions.push(format!(
            "kernel: {ticks} ticks, {late_ticks} late, {missed_ticks} missed, worst tick {:.1} µs{}; joint bus: {b}",
            *exec_max_ns as f64 * 1e-3,
            stopped_by
                .as_ref()
                .map_or(String::new(), |s| format!("; protective stop on {s}"))
        ));
    }
    let records = record::merge(&kernel.ticks, &plant);
    Ok(ProcRun {
        records,
        transitions,
        failure,
        bus,
        processes,
        end: kernel.end,
        interrupted,
    })
}

/// Removes a file when dropped.
struct RemoveOnDrop(PathBuf);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Removes a session's iceoryx2 resources when dropped.
struct IpcCleanup(tandem_hostio::link::IpcConfig);

impl Drop for IpcCleanup {
    fn drop(&mut self) {
        tandem_hostio::link::config::remove_session_resources(&self.0);
    }
}
