//! Verdicts that do not depend on the machine's load: every scenario file in
//! `scenarios/` runs as processes (plant, kernel, vision, planner from the
//! real `tandem` binary), one after another, through the same
//! `run_scenarios` as `tandem run`, while a CPU hog — a busy loop on every
//! core of the machine — runs for the whole time; every criterion and
//! ordering must pass, as it does in one process. The metrics read the
//! kernel's own clock and state (sim/src/scenario/metrics.rs), so a host
//! stall shows as late and missed ticks, never as a failed verdict.
//!
//! `cargo xtask load-soak --runs N` runs the same N times in a row
//! (docs/sessions.md has the result).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use tandem_cli::commands::run::{run_scenarios, Runner, Source};
use tandem_cli::session::orchestrate::ProcOptions;

/// A busy loop on each of `n` threads until dropped.
struct Hog {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<u64>>,
}

impl Hog {
    fn start(n: usize) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..n)
            .map(|_| {
                let stop = Arc::clone(&stop);
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        x = std::hint::black_box(
                            x.wrapping_mul(6364136223846793005).wrapping_add(1),
                        );
                    }
                    x
                })
            })
            .collect();
        Hog { stop, threads }
    }
}

impl Drop for Hog {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

fn scenario_files() -> Vec<PathBuf> {
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios"));
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        // Not a session scenario: the planner's own step format.
        .filter(|p| !p.ends_with("planner_demo.toml"))
        // Seed 002's joint turn: its two variants take ≈ 65 s of real time
        // as processes (the kernel runs the scenario's 32 s each); it has
        // its own processes test, `session_box_turn`.
        .filter(|p| !p.ends_with("box-turn.toml"))
        // The serial arms (`[robot]`): six files, ≈ 110 s as processes; they
        // have their own processes test, `session_arm`.
        .filter(|p| {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            !(name.starts_with("iiwa-") || name.starts_with("ur5e-"))
        })
        .collect();
    files.sort();
    files
}

#[test]
fn every_scenario_meets_its_criteria_as_processes_with_every_core_loaded() {
    let files = scenario_files();
    assert!(files.len() >= 10, "{files:?}");
    let mut sources: Vec<Source> = files
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p).unwrap();
            Source::new(&text, &p.display().to_string(), None).unwrap()
        })
        .collect();
    // The scenarios from pixels need the OpenCV vision node (`cargo xtask
    // test` installs it and sets TANDEM_REQUIRE_VISION).
    let pixels = |s: &Source| {
        s.scenario
            .vision
            .is_some_and(|v| v.source == tandem_sim::pixel_camera::VisionSource::Pixels)
    };
    assert!(sources.iter().filter(|s| pixels(s)).count() >= 4);
    if let Err(e) = tandem_sim::pixel_camera::check_node() {
        assert!(
            std::env::var_os("TANDEM_REQUIRE_VISION").is_none(),
            "the vision node is required: {e:#}"
        );
        eprintln!("SKIPPED the scenarios from pixels: {e:#}");
        sources.retain(|s| !pixels(s));
    }
    let out = std::env::temp_dir().join(format!("tandem-session-load-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let runner = Runner::Processes(ProcOptions {
        exe: Some(PathBuf::from(env!("CARGO_BIN_EXE_tandem"))),
        ..ProcOptions::default()
    });
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let ok = {
        let _hog = Hog::start(cores);
        run_scenarios(&sources, &runner, &out, false).unwrap()
    };
    assert!(
        ok,
        "a criterion failed under load: see {}",
        out.join("index.html").display()
    );
    std::fs::remove_dir_all(&out).ok();
}
