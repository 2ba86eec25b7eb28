//! The report of a passing and a failing run, rendered from synthetic
//! records (no processes): units on every metric, no NaN/inf, transitions
//! and counters as tables, the failure's log preformatted, and plot files
//! only for the signals that act.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tandem_cli::report::{html, plots};
use tandem_hal::msg::{KernelState, Telemetry};
use tandem_sim::inproc::Record;
use tandem_sim::scenario::run::finish;
use tandem_sim::scenario::Scenario;

fn folder(tag: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("report-{tag}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scenario(extra: &str) -> Scenario {
    Scenario::from_toml(
        &format!(
            "name = \"synthetic\"\nduration = 4.0\n[[criteria]]\nmetric = \"max_displacement\"\nmax = 0.5\n[[criteria]]\nmetric = \"gate_open_delay\"\nmax = 1.0\n{extra}"
        ),
        "synthetic.toml",
    )
    .unwrap()
}

/// 4 s at 200 Hz: the object moves 0.2 m along x; g_a > 0 only from 2 s on
/// when `assist`.
fn records(assist: bool) -> Vec<Record> {
    (0..800)
        .map(|i| {
            let t = i as f64 * 0.005;
            let x = 0.2 * (t / 4.0);
            let g = if assist && t >= 2.0 { 0.5 } else { 0.0 };
            Record {
                t,
                telemetry: Telemetry {
                    tick: i * 5,
                    state: KernelState::Active as u8,
                    human_force: [5.0, 0.0, 0.0, 0.0],
                    autonomous_force: [30.0, -30.0, 0.0, 0.0],
                    autonomy_gain: g,
                    v_cmd: [0.05, 0.0, 0.0, 0.0],
                    exec_ns: 20_000 + (i as u32 % 7) * 1000,
                    target: -1,
                    ..Telemetry::default()
                },
                pose: [x, 0.0, 0.0, 0.0],
                velocity: [0.05, 0.0, 0.0, 0.0],
                human_force: [5.0, 0.0, 0.0, 0.0],
                intended: [x, 0.0, 0.0, 0.0],
                intended_velocity: [0.05, 0.0, 0.0, 0.0],
            }
        })
        .collect()
}

fn svgs(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn a_passing_and_a_failing_run() {
    let dir = folder("pass-fail");
    // Passing run: no vision, passive (g_a = 0), admittance; a histogram of
    // every tick with a slow tick the records do not hold.
    let s = scenario("");
    let o = finish(
        &s,
        records(false),
        vec![
            "t =   0.000 s  init -> taring  (start)".into(),
            "t =   0.250 s  taring -> active  (auto-enable)".into(),
            "kernel: 4000 ticks, 0 late, 0 missed, worst tick 526.0 µs; joint bus: BusCounters { cycles: 4000 }; fault: None".into(),
        ],
        None,
    );
    let pass = dir.join("pass");
    std::fs::create_dir_all(&pass).unwrap();
    let hist = [(20_000u64, 3990u64), (30_000, 9), (526_000, 1)];
    let written = plots::all(&pass, &s, &o.records, plots::Timing::AllTicks(&hist)).unwrap();
    assert_eq!(written, ["positions", "forces", "modes", "timing"]);
    assert_eq!(
        svgs(&pass),
        ["forces.svg", "modes.svg", "positions.svg", "timing.svg"],
        "no trust plot without vision, no follower plot for the admittance"
    );
    let forces = std::fs::read_to_string(pass.join("forces.svg")).unwrap();
    assert!(!forces.contains("f_a"), "f_a is not applied (g_a = 0)");
    let timing = std::fs::read_to_string(pass.join("timing.svg")).unwrap();
    assert!(
        timing.contains("every tick: 4000 ticks, worst 526.0"),
        "the histogram of every tick"
    );
    let counters = serde_json::json!({
        "joint bus": { "cycles": 4000, "lost": 0 },
        "host link": { "vision": { "accepted": 120, "last_accepted": null, "rejected": [0, 3, 0] } },
    });
    let processes = vec!["bus: shm:x".to_owned(), "kernel: exit status 0".to_owned()];

    // Failing run: the child's log (with markup characters) and a single record.
    let fs = scenario("[vision]\nrate_hz = 30.0\n");
    let log = "the plant process ended with exit status 3 before the kernel finished:\n    line <1>\n    line & 2";
    let fo = finish(&fs, records(false)[..1].to_vec(), vec![], Some(log.into()));
    let fail = dir.join("fail");
    std::fs::create_dir_all(&fail).unwrap();
    let fwritten = plots::all(&fail, &fs, &fo.records, plots::Timing::Recorded).unwrap();
    assert!(fwritten.is_empty(), "no empty plots for a failed run");
    assert!(svgs(&fail).is_empty());

    let page = html::render(
        "t",
        &[
            html::ScenarioReport {
                scenario: &s,
                metrics: &o.metrics,
                verdicts: &o.verdicts,
                transitions: &o.transitions,
                error: None,
                processes: &processes,
                counters: html::counter_rows(&counters),
                plots: &written,
                memory: None,
                frames: vec!["frames/frame_00030.png".to_owned()],
            },
            html::ScenarioReport {
                scenario: &fs,
                metrics: &fo.metrics,
                verdicts: &fo.verdicts,
                transitions: &fo.transitions,
                error: fo.failure.clone(),
                processes: &[],
                counters: Vec::new(),
                plots: &fwritten,
                memory: None,
                frames: Vec::new(),
            },
        ],
    );
    std::fs::write(dir.join("index.html"), &page).unwrap();
    for bad in ["NaN", "inf", "BusCounters"] {
        assert!(!page.contains(bad), "`{bad}` in the page");
    }
    // Units on the metrics and criteria.
    assert!(
        page.contains("<tr><td>max_displacement</td><td class=\"num\">0.1998</td><td>m</td></tr>"),
        "{page}"
    );
    assert!(page.contains("<td>peak_force</td><td class=\"num\">5.0000</td><td>N</td>"));
    assert!(page.contains(
        "<td>max_displacement</td><td class=\"num\">0.1998</td><td>≤ 0.5</td><td>m</td>"
    ));
    // A scenario from pixels: its sample frames, once.
    assert_eq!(page.matches("<h3>Camera frames</h3>").count(), 1);
    assert!(page.contains(&format!("<img src=\"{}/frames/frame_00030.png\"", s.name)));
    // Not applicable: the gate never opened (no vision).
    assert!(page.contains("<td>gate_open_delay</td><td class=\"num\">— (never)</td><td>s</td>"));
    // Tables: transitions, processes, counters.
    assert!(page.contains(
        "<tr><td class=\"num\">0.250</td><td>taring</td><td>active</td><td>auto-enable</td></tr>"
    ));
    assert!(page.contains("<tr><td>kernel</td><td>exit status 0</td></tr>"));
    assert!(page.contains(
        "<table><tr><th colspan=\"2\">joint bus</th></tr><tr><td>cycles</td><td class=\"num\">4000</td></tr>"
    ));
    assert!(page.contains("<tr><td>vision.rejected</td><td class=\"num\">3 (0, 3, 0)</td></tr>"));
    assert!(!page.contains("last_accepted"));
    assert!(page.contains("<li>kernel: 4000 ticks, 0 late, 0 missed, worst tick 526.0 µs</li>"));
    // The failure: preformatted, escaped, line breaks kept; no images.
    assert!(page.contains(
        "<pre class=\"fail\">the plant process ended with exit status 3 before the kernel finished:\n    line &lt;1&gt;\n    line &amp; 2</pre>"
    ));
    let fail_section = &page[page.rfind("<h2 id=\"synthetic\">").unwrap()..];
    assert!(!fail_section.contains("<img"));
    // The passing run's plots and its one sample frame.
    assert_eq!(page.matches("<img").count(), 5);
    let _ = BTreeMap::<String, f64>::new();
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn plots_show_only_the_signals_that_act() {
    let dir = folder("acting");
    // Guided with g_a > 0 from 2 s: f_a drawn, labelled, only there.
    let s = scenario("[kernel]\nmode = \"guided\"\n");
    let d = dir.join("guided");
    std::fs::create_dir_all(&d).unwrap();
    plots::all(&d, &s, &records(true), plots::Timing::Recorded).unwrap();
    let forces = std::fs::read_to_string(d.join("forces.svg")).unwrap();
    assert!(
        forces.contains("f_a x (where g_a &gt; 0)") || forces.contains("f_a x (where g_a > 0)")
    );
    let modes = std::fs::read_to_string(d.join("modes.svg")).unwrap();
    assert!(modes.contains("autonomy gain g_a"));
    let timing = std::fs::read_to_string(d.join("timing.svg")).unwrap();
    assert!(timing.contains("recorded ticks only"));
    // A forest follower: its own output, not the blend's f_a.
    let s = scenario("[kernel]\nmode = \"guided\"\nfollower = \"rf\"\n");
    let d = dir.join("rf");
    std::fs::create_dir_all(&d).unwrap();
    let w = plots::all(&d, &s, &records(true), plots::Timing::Recorded).unwrap();
    assert!(w.contains(&"follower".to_string()));
    let forces = std::fs::read_to_string(d.join("forces.svg")).unwrap();
    assert!(!forces.contains("f_a"));
    // Vision: the trust plot.
    let s = scenario("[vision]\nrate_hz = 30.0\n");
    let d = dir.join("vision");
    std::fs::create_dir_all(&d).unwrap();
    let w = plots::all(&d, &s, &records(false), plots::Timing::Recorded).unwrap();
    assert!(w.contains(&"trust".to_string()));
    assert!(
        !w.contains(&"arm".to_string()),
        "the gantry has no arm plot"
    );
    // A serial arm: the arm plot (manipulability, joint speed, tilt).
    let s = scenario(
        "[robot]\nkind = \"ur5e\"\n[plant]\nstart = [-0.45, -0.3, 0.35, 1.5707963267948966]\n[kernel.safety]\nworkspace_min = [-1.0, -1.0, 0.0, -7.0]\nworkspace_max = [1.0, 1.0, 1.2, 7.0]\n",
    );
    let d = dir.join("arm");
    std::fs::create_dir_all(&d).unwrap();
    let q = s.robot().unwrap().start_joints;
    let mut r = records(false);
    for (i, rec) in r.iter_mut().enumerate() {
        for (j, qj) in q.iter().enumerate() {
            // Joint 0 turns at 0.5 rad/s (a speed ratio of 0.5/π), the others hold.
            rec.telemetry.q_cmd[j] = *qj + if j == 0 { 0.5 * i as f64 * 0.005 } else { 0.0 };
        }
    }
    let w = plots::all(&d, &s, &r, plots::Timing::Recorded).unwrap();
    assert!(w.contains(&"arm".to_string()));
    let arm = std::fs::read_to_string(d.join("arm.svg")).unwrap();
    for label in [
        "manipulability w",
        "damping threshold",
        "largest joint speed",
        "tilt",
    ] {
        assert!(arm.contains(label), "{label}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
