//! The Python example (`examples/python/vision_publisher.py`, iceoryx2 from
//! PyPI) and the OpenCV vision node (`tools/vision/node.py`) publish vision
//! summaries that this test's host link receives and validates. Needs the
//! repo's `.venv` (created by `cargo xtask test`, with OpenCV by
//! `cargo xtask setup-python`); with `TANDEM_REQUIRE_PYTHON=1` (set by
//! xtask) a missing venv or package is a failure.

mod common;
use common::*;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;
use tandem_hostio::link::{IpcConfig, RejectReason};

fn python() -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf();
    let py = root.join(".venv/bin/python");
    let ok = py.exists()
        && Command::new(&py)
            .args(["-c", "import iceoryx2"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
    if ok {
        Some(py)
    } else if std::env::var_os("TANDEM_REQUIRE_PYTHON").is_some() {
        panic!(
            "{} with iceoryx2 is required (run `cargo xtask test`)",
            py.display()
        );
    } else {
        eprintln!("SKIPPED: no .venv with iceoryx2; `cargo xtask test` creates it");
        None
    }
}

#[test]
fn python_vision_summaries_pass_the_host_link() {
    let Some(py) = python() else { return };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf();
    let inst = instance("py");
    let ipc = IpcConfig::new(&inst).unwrap();
    let mut kernel = Consumer::open(&ipc);
    let mut child = Command::new(py)
        .arg(root.join("examples/python/vision_publisher.py"))
        .args([
            "--instance",
            &inst,
            "--count",
            "60",
            "--rate",
            "100",
            "--faults",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut status = None;
    kernel.pump_until(Duration::from_secs(30), |_| {
        status = child.try_wait().ok().flatten();
        status.is_some()
    });
    kernel.pump_for(Duration::from_millis(50));
    let out = child.wait_with_output().unwrap();
    assert!(
        status.is_some_and(|s| s.success()),
        "python: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    // 60 good summaries, each with the example's closed-form values.
    assert_eq!(kernel.vision.len(), 60, "{:?}", kernel.link.stats().vision);
    for (_, v) in &kernel.vision {
        let u = -50.0 - f64::from(v.sequence);
        assert_eq!(v.mean_flow, [u, 3.0]);
        assert_eq!(v.mean_direction, 3.0f64.atan2(u));
        assert_eq!(
            (v.tracked, v.inliers, v.moving, v.coherence),
            (40, 38, 1, 0.9)
        );
    }
    let s = kernel.link.stats().vision;
    assert_eq!(
        (
            s.rejected_for(RejectReason::NonFinite),
            s.rejected_for(RejectReason::Duplicate),
            s.rejected_total()
        ),
        (1, 1, 2),
        "{s:?}"
    );
}

/// `tools/vision/node.py` (OpenCV L–K on rendered frames) publishes
/// summaries that the host link accepts: every frame's summary arrives,
/// none is rejected, and each says "moving left" as the rendered motion
/// does (−0.2 m/s at 2 mm/px: −100 px/s).
#[test]
fn opencv_vision_node_summaries_pass_the_host_link() {
    let Some(py) = python() else { return };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf();
    if Command::new(&py)
        .args(["-c", "import cv2"])
        .status()
        .map_or(true, |s| !s.success())
    {
        if std::env::var_os("TANDEM_REQUIRE_PYTHON").is_some() {
            panic!(
                "{} lacks cv2 (run `cargo xtask setup-python`)",
                py.display()
            );
        }
        eprintln!("SKIPPED: no cv2 in .venv; `cargo xtask setup-python` installs it");
        return;
    }
    let inst = instance("cv");
    let ipc = IpcConfig::new(&inst).unwrap();
    let mut kernel = Consumer::open(&ipc);
    let mut child = Command::new(py)
        .arg(root.join("tools/vision/node.py"))
        .args([
            "--render",
            "steady-left",
            "--count",
            "20",
            "--prerender",
            "--instance",
            &inst,
            "--wait",
            "20",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut status = None;
    kernel.pump_until(Duration::from_secs(120), |_| {
        status = child.try_wait().ok().flatten();
        status.is_some()
    });
    kernel.pump_for(Duration::from_millis(50));
    if status.is_none() {
        let _ = child.kill();
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        status.is_some_and(|s| s.success()),
        "node.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let printed = String::from_utf8_lossy(&out.stdout).lines().count();
    assert_eq!(printed, 19, "one summary per frame after the first");
    assert_eq!(kernel.vision.len(), 19, "{:?}", kernel.link.stats().vision);
    assert_eq!(kernel.link.stats().vision.rejected_total(), 0);
    for (i, (_, v)) in kernel.vision.iter().enumerate() {
        assert_eq!(v.sequence, i as u32);
        assert_eq!(v.moving, 1);
        assert!(v.inliers >= 150 && v.inliers <= v.tracked, "{v:?}");
        assert!((v.mean_flow[0] + 100.0).abs() < 5.0, "{v:?}");
        assert!(angle_dist(v.mean_direction, std::f64::consts::PI) < 0.05);
    }
}

/// Benchmark, not a test (`-- --ignored --nocapture`): capture-to-kernel
/// latency of `tools/vision/node.py` at 640×480, 200 points, 30 Hz — the
/// host link's receive time (polled every 1 ms, as the kernel does) minus
/// the summary's capture stamp (mid-exposure, which includes the simulated
/// camera's exposure / 2 + readout). Prints percentiles; asserts only that
/// summaries arrived.
#[test]
#[ignore = "benchmark: run with -- --ignored --nocapture"]
fn bench_capture_to_kernel_latency() {
    use tandem_hal::msg::HostMessage;
    use tandem_hal::HostLink;
    let Some(py) = python() else { return };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf();
    let frames: usize = std::env::var("TANDEM_BENCH_FRAMES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(301);
    let inst = instance("cvb");
    let ipc = IpcConfig::new(&inst).unwrap();
    let mut link = tandem_hostio::link::IoxHostLink::open(
        &ipc,
        tandem_hostio::link::HostLinkConfig::default(),
    )
    .unwrap();
    let mut child = Command::new(py)
        .arg(root.join("tools/vision/node.py"))
        .args(["--render", "lateral", "--prerender", "--instance", &inst])
        .args(["--count", &frames.to_string(), "--wait", "120"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Drain stdout while it runs (a full pipe would stall the node).
    let mut stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut s).map(|_| s)
    });
    let mut lat_ms = Vec::new();
    let t0 = std::time::Instant::now();
    while t0.elapsed() < Duration::from_secs(600) {
        while let Ok(Some(m)) = link.poll() {
            if let HostMessage::Vision(v) = m {
                let now = tandem_hostio::link::monotonic_now();
                lat_ms.push(now.saturating_since(v.stamp).as_nanos() as f64 * 1e-6);
            }
        }
        if child.try_wait().ok().flatten().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let _ = child.kill();
    let _ = child.wait();
    let out = reader.join().unwrap().unwrap();
    let process: Vec<f64> = out
        .lines()
        .filter_map(|l| {
            let i = l.find("\"process_ms\": ")? + 14;
            l[i..].trim_end_matches('}').trim().parse().ok()
        })
        .collect();
    assert!(lat_ms.len() > frames / 2, "received {}", lat_ms.len());
    let pct = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * p).round() as usize]
    };
    let mut p = process;
    println!(
        "capture-to-kernel ms over {} summaries: median {:.2} p90 {:.2} p99 {:.2} max {:.2}",
        lat_ms.len(),
        pct(&mut lat_ms, 0.5),
        pct(&mut lat_ms, 0.9),
        pct(&mut lat_ms, 0.99),
        pct(&mut lat_ms, 1.0)
    );
    println!(
        "node's frame-to-summary ms (same run): median {:.2} p90 {:.2} p99 {:.2} max {:.2}",
        pct(&mut p, 0.5),
        pct(&mut p, 0.9),
        pct(&mut p, 0.99),
        pct(&mut p, 1.0)
    );
}
