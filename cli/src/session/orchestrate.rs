//! `tandem run`'s process orchestration: one scenario run as four
//! processes — plant, kernel, vision (when the scenario has a camera) and
//! planner — started from this binary, joined by the joint bus and
//! iceoryx2, each with its own log in the report folder.
//!
//! - Start: plant, vision, planner, then the kernel (which waits for the
//!   drives' heartbeats). Each run gets its own iceoryx2 instance and, on
//!   the shared-memory bus, its own bus, so runs never see each other.
//! - Progress: the kernel's status lines (one per second) are passed on.
//! - Stop: the kernel ends itself after the scenario's duration; then the
//!   others get SIGTERM and [`STOP_TIMEOUT`] to exit, then SIGKILL.
//! - Failure: a child that exits before the kernel is done, a kernel that
//!   does not start within [`START_TIMEOUT`] or does not finish within the
//!   duration plus [`RUN_MARGIN`], or a kernel exiting non-zero ends the
//!   run with that reason (the child's name and exit status, the last lines
//!   of its log). Whatever was recorded up to then still goes into the report.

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
}

impl Default for ProcOptions {
    fn default() -> Self {
        ProcOptions {
            bus: "auto".into(),
            exe: None,
            stall_tolerance_ms: 50,
            plant_args: Vec::new(),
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

    /// SIGTERM, wait up to `STOP_TIMEOUT`, then SIGKILL. Returns a note if it had to be killed.
    fn stop(&mut self) -> Option<String> {
        if self.poll().is_some() {
            return None;
        }
        // SAFETY: kill(2) on our own child's pid with a valid signal number.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM);
        }
        let t = Instant::now();
        while t.elapsed() < STOP_TIMEOUT {
            if self.poll().is_some() {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        self.status = self.child.wait().ok();
        Some(format!(
            "{} did not stop within {:?} of SIGTERM and was killed",
            self.name, STOP_TIMEOUT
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
            (None, Some(sig)) => format!("killed by signal {sig}"),
            _ => format!("{s}"),
        },
    }
}

fn spawn(
    exe: &Path,
    name: &'static str,
    args: &[String],
    logs: &Path,
    pipe_stdout: bool,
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

/// Removes a file when dropped.
struct RemoveOnDrop(Option<PathBuf>);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// The file of a `shm:NAME` bus.
fn shm_path(bus: &str) -> Option<PathBuf> {
    match BusChoice::resolve(bus) {
        BusChoice::Shm(name) => Some(tandem_hostio::bus::shm::path_for(&name)),
        _ => None,
    }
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
    let bus = match BusChoice::resolve(&opts.bus) {
        BusChoice::Shm(_) if opts.bus == "auto" => format!("shm:tandem-{instance}"),
        _ => opts.bus.clone(),
    };
    // The shared-memory bus this run made for itself is removed when the
    // run ends, however it ends (a bus the caller named is the caller's).
    let _own_bus = RemoveOnDrop(if bus != opts.bus {
        shm_path(&bus)
    } else {
        None
    });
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
    let ipc = ["--instance".to_string(), instance.clone()];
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
        )?);
        if s.vision.is_some() {
            procs.push(spawn(
                &exe,
                "vision",
                &with(&["vision"], &["--duration".into(), life.clone()]),
                &logs,
                false,
            )?);
        }
        procs.push(spawn(
            &exe,
            "planner",
            &with(&["planner"], &["--linger".into(), life.clone()]),
            &logs,
            false,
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
    loop {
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
                            "the kernel process ended with {}:\n    {}",
                            describe(Some(st)),
                            p.tail(6)
                        ));
                    }
                } else {
                    failure = Some(format!(
                        "the {} process ended with {} before the kernel finished:\n    {}",
                        p.name,
                        describe(Some(st)),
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
    // Kernel first (it writes its record on SIGTERM), then the others.
    let mut notes = Vec::new();
    procs.sort_by_key(|p| p.name != "kernel");
    for p in procs.iter_mut() {
        if let Some(n) = p.stop() {
            notes.push(n);
        }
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
    if failure.is_none() && kernel.end.is_none() {
        failure = Some("the kernel's record has no end line".into());
    }
    if failure.is_none() && plant.is_empty() {
        failure = Some("the plant recorded nothing".into());
    }
    if let (Some(f), false) = (failure.as_mut(), notes.is_empty()) {
        f.push_str(&format!("\n    {}", notes.join("\n    ")));
    }
    let mut transitions = kernel.transitions;
    if let Some(KernelLine::End {
        ticks,
        late_ticks,
        missed_ticks,
        exec_max_ns,
        bus: b,
        ..
    }) = &kernel.end
    {
        transitions.push(format!(
            "kernel: {ticks} ticks, {late_ticks} late, {missed_ticks} missed, worst tick {:.1} µs; joint bus: {b}",
            *exec_max_ns as f64 * 1e-3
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
    })
}
