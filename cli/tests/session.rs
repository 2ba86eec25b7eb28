//! `tandem run` as processes: plant, kernel, vision and planner started
//! from the real `tandem` binary, joined by a shared-memory joint bus and
//! iceoryx2 — no mocks. Criteria are checked on the merged telemetry, and
//! the physics is checked against the same scenario run in one process.

use std::path::PathBuf;
use tandem_cli::commands::run::Source;
use tandem_cli::session::orchestrate::{run, ProcOptions};
use tandem_cli::session::SessionArgs;
use tandem_hal::msg::KernelState;
use tandem_sim::scenario::run::{finish, run as run_in_process};

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tandem-session-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A run's own shared-memory bus is gone when the run has ended.
fn assert_bus_removed(bus: &str) {
    if let Some(name) = bus.strip_prefix("shm:") {
        let f = tandem_hostio::bus::shm::path_for(name);
        assert!(!f.exists(), "{} left behind", f.display());
    }
}

fn opts() -> ProcOptions {
    ProcOptions {
        exe: Some(PathBuf::from(env!("CARGO_BIN_EXE_tandem"))),
        ..ProcOptions::default()
    }
}

fn source(file: &str, max_seconds: Option<f64>) -> (Source, SessionArgs, PathBuf) {
    let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios")).join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    let src = Source::new(&text, file, max_seconds).unwrap();
    let session = SessionArgs {
        session: Some(path.clone()),
        variant: None,
        max_seconds,
    };
    (src, session, path)
}

#[test]
fn stop_and_go_runs_as_four_processes_and_meets_its_criteria() {
    let (src, session, _) = source("stop-and-go.toml", None);
    let s = &src.scenario;
    let dir = out_dir("stopgo");
    let r = run(s, &session, &dir, &opts(), |_| {}).unwrap();
    assert_eq!(r.failure, None, "processes: {:?}", r.processes);
    assert_bus_removed(&r.bus);
    for p in ["plant", "vision", "planner", "kernel"] {
        assert!(
            r.processes.iter().any(|l| l.starts_with(p)),
            "{p} missing: {:?}",
            r.processes
        );
    }
    assert!(
        r.bus.starts_with("shm:") || r.bus.starts_with("vcan"),
        "{}",
        r.bus
    );
    // One record per `record_every` ticks of the scenario, all merged with plant truth.
    let expected = (s.duration * 1000.0 / s.record_every as f64) as usize;
    assert!(
        r.records.len() >= expected - 2 && r.records.len() <= expected + 2,
        "{} records, expected {expected}",
        r.records.len()
    );
    // The trust gate can only open if the camera's summaries crossed two
    // processes (plant → truth → vision → kernel).
    assert!(r.records.iter().any(|x| x.telemetry.gate_open != 0));
    // The records carry the host link's counters: the vision channel's
    // accepted count only grows, and the last one matches the end line's.
    let vision = |x: &tandem_hal::msg::Telemetry| x.link[3].accepted;
    assert!(r
        .records
        .windows(2)
        .all(|w| vision(&w[1].telemetry) >= vision(&w[0].telemetry)));
    let last = r.records.last().map(|x| vision(&x.telemetry)).unwrap_or(0);
    assert!(last > 20, "vision accepted {last}");
    match &r.end {
        Some(tandem_cli::session::record::KernelLine::End { counters, .. }) => {
            let at_end = counters["telemetry"]["link.vision.accepted"]
                .as_u64()
                .unwrap();
            assert!(at_end >= u64::from(last), "{at_end} < {last}");
            assert_eq!(
                counters["telemetry"]["link.vision.accepted"],
                counters["host link"]["vision"]["accepted"]
            );
        }
        other => panic!("no end line: {other:?}"),
    }
    let o = finish(s, r.records, r.transitions, r.failure);
    for v in &o.verdicts {
        assert!(v.pass, "{} = {} fails", v.criterion.metric, v.value);
    }
    // The same physics as in one process (different noise draws, thread
    // timing and bus delays; the partner's path dominates).
    let inproc = run_in_process(s, |_| {}).unwrap();
    let a = o.metrics["max_displacement"];
    let b = inproc.metrics["max_displacement"];
    assert!((a - b).abs() < 0.05, "processes {a} vs in-process {b}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_plant_that_dies_ends_the_run_with_its_status_and_the_kernel_in_fault() {
    let (src, session, _) = source("co-carry-lateral.toml", Some(6.0));
    let dir = out_dir("kill");
    let o = ProcOptions {
        plant_args: vec!["--inject".into(), "exit:2500".into()],
        ..opts()
    };
    let started = std::time::Instant::now();
    let r = run(&src.scenario, &session, &dir, &o, |_| {}).unwrap();
    assert_bus_removed(&r.bus);
    let f = r.failure.clone().expect("the run must fail");
    assert!(f.contains("plant process ended with exit status 3"), "{f}");
    // Bounded: it ends at the death plus the grace period, not the duration.
    assert!(started.elapsed().as_secs_f64() < 30.0);
    let last = r
        .records
        .last()
        .expect("the record up to the death is kept");
    assert_eq!(
        KernelState::from_code(last.telemetry.state),
        Some(KernelState::Fault)
    );
    assert!(
        r.transitions
            .iter()
            .any(|t| t.contains("active -> fault") && t.contains("feedback-timeout")),
        "{:?}",
        r.transitions
    );
    // The bus latched the drives' silence as the reason, too.
    assert!(
        r.transitions
            .iter()
            .any(|t| t.contains("fault: Some(FeedbackDeadline")
                || t.contains("fault: Some(HeartbeatLost")),
        "{:?}",
        r.transitions
    );
    // The report of a failed run is still written, with the failure in it.
    let out = finish(&src.scenario, r.records, r.transitions, r.failure);
    assert!(out.failure.is_some());
    assert_eq!(out.metrics["fault"], 1.0);
    std::fs::remove_dir_all(&dir).ok();
}

// Every scenario file as processes: tests/session_load.rs (under a CPU hog on each core).
