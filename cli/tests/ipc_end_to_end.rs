//! Vision process → host link (this test process, polling at 1 kHz) →
//! telemetry → a telemetry-viewer process, all over iceoryx2.

mod common;
use common::*;
use std::time::Duration;
use tandem_hostio::link::IpcConfig;

#[test]
fn vision_summaries_reach_the_host_link_and_telemetry_leaves_it() {
    let inst = instance("e2e");
    let ipc = IpcConfig::new(&inst).unwrap();
    let mut kernel = Consumer::open(&ipc);
    // The object moves along world −x at 0.05 m/s, 1.2 m below a camera with
    // f_x = 600 px: the pinhole flow is u̇ = 600·(−0.05)/1.2 = −25 px/s, v̇ = 0,
    // so Ō = ±π (leftward in the image).
    let _truth = tandem(
        &[
            "truth-sim",
            "--instance",
            &inst,
            "--motion",
            "line",
            "--magnitude",
            "0.05",
            "--heading-deg",
            "180",
        ],
        &[],
    );
    let _vision = tandem(
        &["vision", "--instance", &inst, "--rate", "30", "--seed", "3"],
        &[],
    );
    let mut viewer = tandem(
        &[
            "telemetry",
            "--instance",
            &inst,
            "--count",
            "300",
            "--timeout",
            "10",
            "--counters",
        ],
        &[],
    );

    assert!(
        kernel.pump_until(Duration::from_secs(15), |k| k.vision.len() >= 5),
        "no vision within 15 s: {:?}",
        kernel.errors
    );
    let first = kernel.vision.len();
    kernel.pump_for(Duration::from_secs(2));
    let in_two_seconds = kernel.vision.len() - first;
    // 30 Hz nominal; generous bounds for a loaded 2-core machine.
    assert!(
        (40..=75).contains(&in_two_seconds),
        "{in_two_seconds} summaries in 2 s at 30 Hz"
    );

    let seqs: Vec<u32> = kernel.vision.iter().map(|(_, v)| v.sequence).collect();
    assert!(
        seqs.windows(2).all(|w| w[1] > w[0]),
        "sequences increase: {seqs:?}"
    );
    for (_, v) in &kernel.vision {
        assert!(v.inliers <= v.tracked && v.tracked <= 40, "{v:?}");
        assert_eq!(v.moving, 1, "{v:?}");
        assert!(
            angle_dist(v.mean_direction, std::f64::consts::PI) < 0.5,
            "leftward: {v:?}"
        );
        // Per-point flow noise 0.3 px·√2·30 Hz ≈ 13 px/s; the frame mean of
        // ~34 inliers scatters by ~3 px/s (measured): ±15 is 5σ.
        assert!(
            (v.mean_flow[0] + 25.0).abs() < 15.0 && v.mean_flow[1].abs() < 15.0,
            "pinhole flow −25 px/s: {v:?}"
        );
        assert!(v.coherence > 0.5, "{v:?}");
    }
    let mean_u: f64 = kernel
        .vision
        .iter()
        .map(|(_, v)| v.mean_flow[0])
        .sum::<f64>()
        / kernel.vision.len() as f64;
    assert!((mean_u + 25.0).abs() < 2.0, "average flow {mean_u}");
    assert!(kernel.rejected.is_empty(), "{:?}", kernel.rejected);

    // Telemetry crossed to the viewer process.
    // The viewer exits after 300 samples; keep ticking until it does.
    let mut status = None;
    kernel.pump_until(Duration::from_secs(10), |_| {
        status = viewer.child.try_wait().ok().flatten();
        status.is_some()
    });
    let status = status.expect("viewer finished within 10 s");
    assert!(status.success(), "viewer: {:?}", viewer.stderr_lines());
    let lines = viewer.stdout_lines();
    let ticks: Vec<u64> = lines
        .iter()
        .filter(|l| l.starts_with("telemetry "))
        .filter_map(|l| {
            l.split_whitespace()
                .find_map(|w| w.strip_prefix("tick="))
                .and_then(|t| t.parse().ok())
        })
        .collect();
    assert_eq!(ticks.len(), 300);
    assert!(
        ticks.windows(2).all(|w| w[1] > w[0]),
        "telemetry ticks increase"
    );
    let s = kernel.link.stats();
    assert!(s.telemetry_sent >= 300 && s.telemetry_dropped == 0, "{s:?}");
    // `--counters`: a counters line after each sample, with the link's
    // counts filled in by the publishing link; vision's only grow.
    let accepted: Vec<u64> = lines
        .iter()
        .filter(|l| l.starts_with("counters "))
        .filter_map(|l| {
            l.split_whitespace()
                .find_map(|w| w.strip_prefix("link.vision.accepted="))
                .and_then(|t| t.parse().ok())
        })
        .collect();
    assert_eq!(accepted.len(), 300, "{:?}", lines.last());
    assert!(accepted.windows(2).all(|w| w[1] >= w[0]));
    let last = *accepted.last().unwrap();
    assert!(last > 0 && last <= s.vision.accepted, "{last} vs {s:?}");
    assert!(
        lines.iter().all(|l| !l.contains("link.reject.")),
        "no rejections"
    );
}
