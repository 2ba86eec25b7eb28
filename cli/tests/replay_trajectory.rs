//! Runs `tandem replay trajectory` (the real binary) on the example plan and
//! checks the output against closed forms and the exact oracle.
#![allow(clippy::needless_range_loop)]

use std::process::Command;

fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// Run `tandem replay trajectory --input FILE EXTRA…` and return the
/// output's header and rows.
fn replay(input: &str, extra: &[&str]) -> (String, Vec<Vec<f64>>) {
    let out = std::env::temp_dir().join(format!(
        "tandem_replay_{}_{}.csv",
        std::process::id(),
        input.replace('/', "_")
    ));
    let status = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["replay", "trajectory", "--input"])
        .arg(root().join(input))
        .arg("--output")
        .arg(&out)
        .args(extra)
        .status()
        .unwrap();
    assert!(status.success());
    let text = std::fs::read_to_string(&out).unwrap();
    let _ = std::fs::remove_file(&out);
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

#[test]
fn replay_trajectory_of_the_example_plan() {
    let (header, rows) = replay("scenarios/trajectory_regrasp.csv", &[]);
    assert_eq!(header, "t_s,p0,v0,a0,p1,v1,a1,p2,v2,a2,p3,v3,a3");
    assert_eq!(rows.len(), 2101); // 0 … 2.1 s at 1 kHz
    for r in &rows {
        let t: f64 = r[0];
        // DoF 0 (x) and 3 (yaw) only have the final full constraint at 1.6 s
        // from rest: the closed-form rest-to-rest quintic.
        let tau = (t / 1.6).min(1.0);
        let s = 10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5);
        assert!((r[1] - 0.3 * s).abs() < 1e-9, "x at {t}: {}", r[1]);
        assert!((r[10] - 0.5 * s).abs() < 1e-9, "yaw at {t}: {}", r[10]);
        assert!(r.iter().all(|v| v.is_finite()));
    }
    // the partial constraints are met at their times
    let at = |t: f64| &rows[(t * 1000.0).round() as usize];
    assert!((at(0.4)[7] - 0.16).abs() < 1e-9);
    assert!((at(0.8)[4] + 0.05).abs() < 1e-9);
    assert!((at(0.8)[7] - 0.22).abs() < 1e-9);
    assert!((at(1.6)[7] - 0.12).abs() < 1e-9 && at(1.6)[8].abs() < 1e-9);
    // consecutive samples are continuous (bounded steps)
    for w in rows.windows(2) {
        for d in 0..4 {
            assert!((w[1][1 + 3 * d] - w[0][1 + 3 * d]).abs() < 1e-3);
        }
    }
}

#[test]
fn replay_trajectory_help_documents_the_columns() {
    let out = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["replay", "trajectory", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    for col in [
        "time_s,dof,kind,position,velocity,acceleration",
        "t_s,p0,v0,a0,p1,v1,a1",
    ] {
        assert!(help.contains(col), "{help}");
    }
}

/// `examples/02-replay-csv`: the command of its README, on its `knots.csv`.
#[test]
fn the_numbered_replay_example_runs_as_its_readme_says() {
    let (header, rows) = replay(
        "examples/02-replay-csv/knots.csv",
        &["--dofs", "3", "--duration", "2.5"],
    );
    assert_eq!(header, "t_s,p0,v0,a0,p1,v1,a1,p2,v2,a2");
    assert_eq!(rows.len(), 2501); // 0 … 2.5 s at 1 kHz
    let at = |t: f64| &rows[(t * 1000.0).round() as usize];
    // At rest 10 cm up at the start.
    assert_eq!(
        &at(0.0)[1..],
        &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.10, 0.0, 0.0]
    );
    // The partial constraints hold at their times.
    assert!((at(0.5)[7] - 0.18).abs() < 1e-9, "{}", at(0.5)[7]);
    assert!((at(1.2)[1] - 0.30).abs() < 1e-9, "{}", at(1.2)[1]);
    assert!((at(1.2)[7] - 0.20).abs() < 1e-9, "{}", at(1.2)[7]);
    // y has only its two full constraints: the rest-to-rest quintic to 5 cm.
    for r in rows.iter().filter(|r| r[0] <= 2.0) {
        let tau = r[0] / 2.0;
        let s = 10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5);
        assert!((r[4] - 0.05 * s).abs() < 1e-9, "y at {}: {}", r[0], r[4]);
    }
    // At rest at the place pose from 2.0 s on.
    for r in rows.iter().filter(|r| r[0] >= 2.0) {
        for (i, p) in [(1, 0.40), (4, 0.05), (7, 0.12)] {
            assert!((r[i] - p).abs() < 1e-9, "p at {}: {}", r[0], r[i]);
            assert!(
                r[i + 1].abs() < 1e-9 && r[i + 2].abs() < 1e-6,
                "rest at {}",
                r[0]
            );
        }
    }
}

// ------------------------------------------------ exact from any state (issue 13)

#[path = "../../kernel/tests/support/exact_oracle.rs"]
mod exact_oracle;

/// Run the replay on `csv` (written to a temporary input); Ok(rows) on
/// success, Err(stderr) on failure — after checking that a failure leaves
/// no output file (nor a temporary one) behind.
fn replay_text(csv: &str, extra: &[&str]) -> Result<Vec<Vec<f64>>, String> {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let dir = std::env::temp_dir().join(format!(
        "tandem_replay_text_{}_{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("plan.csv");
    let output = dir.join("out.csv");
    std::fs::write(&input, csv).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["replay", "trajectory", "--input"])
        .arg(&input)
        .arg("--output")
        .arg(&output)
        .args(extra)
        .output()
        .unwrap();
    let result = if out.status.success() {
        let text = std::fs::read_to_string(&output).unwrap();
        Ok(text
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect())
    } else {
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n != "plan.csv")
            .collect();
        assert!(left.is_empty(), "a failed replay left {left:?}");
        assert_eq!(out.status.code(), Some(2), "bad input exits 2");
        Err(String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let _ = std::fs::remove_dir_all(&dir);
    result
}

/// The moving start: the t = 0 row is the initial state and every
/// row is the exact optimum from it.
#[test]
fn a_moving_start_is_honoured_exactly() {
    let rows = replay_text(
        "0,0,full,0.1,0.5,-1.0\n1.0,0,full,0.3,0,0\n",
        &["--dofs", "1"],
    )
    .unwrap();
    assert_eq!(&rows[0][1..], &[0.1, 0.5, -1.0]);
    let o = exact_oracle::solve(
        0.1,
        0.5,
        -1.0,
        &[exact_oracle::Knot {
            t: 1.0,
            p: 0.3,
            va: Some((0.0, 0.0)),
        }],
    );
    for r in rows.iter().filter(|r| r[0] <= 1.0) {
        let (p, v, a) = o.at(r[0]);
        assert!(
            (r[1] - p).abs() <= 1e-9 && (r[2] - v).abs() <= 1e-8 && (r[3] - a).abs() <= 1e-7,
            "t {}: {:?} vs {:?}",
            r[0],
            &r[1..],
            (p, v, a)
        );
    }
}

/// Random moving starts, 1–4 DoFs, knots 1 µs–1 ms after re-solve
/// instants, full and partial, through the CLI against the exact oracle.
#[test]
fn random_plans_through_the_cli_match_the_exact_optimum() {
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for case in 0..12 {
        let dofs = 1 + case % 4;
        let mut csv = String::new();
        let mut initial = Vec::new();
        for d in 0..dofs {
            let (p, v, a) = (rnd() * 2.0 - 1.0, rnd() * 1.6 - 0.8, rnd() * 6.0 - 3.0);
            csv.push_str(&format!("0,{d},full,{p:e},{v:e},{a:e}\n"));
            initial.push((p, v, a));
        }
        let n = 1 + (rnd() * 8.0) as usize;
        let mut t = 0.0f64;
        let mut knots: Vec<Vec<exact_oracle::Knot>> = vec![Vec::new(); dofs];
        for _ in 0..n {
            let base = (t / 5e-3).floor() * 5e-3 + (1.0 + (rnd() * 40.0).floor()) * 5e-3;
            let off = if rnd() < 0.6 {
                10f64.powf(-6.0 + 3.0 * rnd())
            } else {
                rnd() * 4.9e-3 + 1e-6
            };
            t = base + off;
            for d in 0..dofs {
                let p = rnd() * 2.0 - 1.0;
                match (rnd() * 3.0) as u32 {
                    0 => {}
                    1 => {
                        csv.push_str(&format!("{t:e},{d},partial,{p:e},,\n"));
                        knots[d].push(exact_oracle::Knot { t, p, va: None });
                    }
                    _ => {
                        let (v, a) = (rnd() - 0.5, rnd() * 4.0 - 2.0);
                        csv.push_str(&format!("{t:e},{d},full,{p:e},{v:e},{a:e}\n"));
                        knots[d].push(exact_oracle::Knot {
                            t,
                            p,
                            va: Some((v, a)),
                        });
                    }
                }
            }
        }
        let rows = replay_text(&csv, &["--dofs", &dofs.to_string()]).unwrap();
        for d in 0..dofs {
            let (p0, v0, a0) = initial[d];
            let row0 = &rows[0][1 + 3 * d..4 + 3 * d];
            for (got, want) in row0.iter().zip([p0, v0, a0]) {
                // the output has 12 decimals
                assert!(
                    (got - want).abs() <= 5e-13,
                    "case {case}: t = 0 row {row0:?}"
                );
            }
            if knots[d].is_empty() {
                continue;
            }
            let o = exact_oracle::solve(p0, v0, a0, &knots[d]);
            for r in rows.iter().filter(|r| r[0] <= o.end()) {
                let (p, v, a) = o.at(r[0]);
                let e = (
                    (r[1 + 3 * d] - p).abs(),
                    (r[2 + 3 * d] - v).abs(),
                    (r[3 + 3 * d] - a).abs(),
                );
                // the output has 12 decimals
                assert!(
                    e.0 <= 1e-9 && e.1 <= 1e-8 && e.2 <= 1e-7,
                    "case {case}, DoF {d}, t {}: errors {e:?}\n{csv}",
                    r[0]
                );
            }
        }
    }
}

/// Stretched plans are written to their end; every DoF ends at rest within
/// the limits, and never accelerates without bound after a partial last knot.
#[test]
fn the_default_duration_covers_the_stretched_plan_and_its_stop() {
    let rows = replay_text(
        "1.0,0,full,0.6,0,0\n",
        &["--dofs", "1", "--max-velocity", "0.3"],
    )
    .unwrap();
    let last = rows.last().unwrap();
    assert!(
        (last[1] - 0.6).abs() < 1e-9 && last[2] == 0.0 && last[3] == 0.0,
        "{last:?}"
    );
    assert!(rows.iter().all(|r| r[2].abs() <= 0.3 + 1e-9));
    // a partial last knot leaves the DoF moving: it stops within the limits
    let lim = [
        "--dofs",
        "1",
        "--max-velocity",
        "2",
        "--max-acceleration",
        "3",
        "--max-jerk",
        "30",
    ];
    let rows = replay_text("0,0,full,0.5,0,0\n0.5,0,partial,-0.2,,\n", &lim).unwrap();
    let last = rows.last().unwrap();
    assert_eq!((last[2], last[3]), (0.0, 0.0), "at rest at the end");
    // the last 0.5 s hold one position
    assert!(rows[rows.len() - 500..]
        .iter()
        .all(|r| r[1] == last[1] && r[2] == 0.0));
    for w in rows.windows(2) {
        assert!(
            w[1][3].abs() <= 3.0 + 1e-9,
            "|a| within the limit at {}",
            w[1][0]
        );
        assert!(
            (w[1][3] - w[0][3]).abs() <= 30.0 * 1e-3 * (1.0 + 1e-6) + 1e-9,
            "jerk at {}",
            w[1][0]
        );
        assert!(
            w[1][2].abs() <= 2.0 + 1e-9,
            "|v| within the limit at {}",
            w[1][0]
        );
    }
}

/// `--policy reject` with a moving start brings it to rest within the limits.
#[test]
fn reject_brings_a_moving_start_to_rest() {
    let args = [
        "--dofs",
        "1",
        "--policy",
        "reject",
        "--max-velocity",
        "0.3",
        "--max-acceleration",
        "1",
        "--max-jerk",
        "5",
    ];
    let rows = replay_text("0,0,full,0,0.2,0.5\n0.2,0,full,1,0,0\n", &args).unwrap();
    let last = rows.last().unwrap();
    assert_eq!((last[2], last[3]), (0.0, 0.0));
    // v₀ + a₀²/(2J): the momentum the limits cannot avoid, and no more
    let v_peak = 0.2 + 0.25 / 10.0;
    assert!(rows
        .iter()
        .all(|r| r[2] <= v_peak + 1e-9 && r[3].abs() <= 1.0 + 1e-9));
    assert!(
        rows.iter().all(|r| r[1] < 0.1),
        "it does not go to the refused target"
    );
}

#[test]
fn bad_constraint_files_are_refused_naming_the_line() {
    for (csv, extra, want) in [
        (
            "0.5,0,partial,0.1,0.2,\n",
            &[][..],
            "line 1: column velocity",
        ),
        (
            "0.5,0,partial,0.1,,0.3\n",
            &[],
            "line 1: column acceleration",
        ),
        (
            "# c\n0.5,0,full,0.1,0,0\n0.2,0,full,0.3,0,0\n",
            &[],
            "line 3: time 0.2 s is before 0.5 s (line 2)",
        ),
        (
            "0.5,0,full,0.1,0,0\n0.5,0,partial,0.3,,\n",
            &[],
            "line 2: DoF 0 is given twice",
        ),
        (
            "0.5,0,full,abc,0,0\n",
            &[],
            "line 1: column position: `abc` is not a number",
        ),
        (
            "0.5,7,full,0,0,0\n",
            &[],
            "line 1: column dof: 7 is out of range",
        ),
        (
            "0.5,0,full,NaN,0,0\n",
            &[],
            "line 1: column position: NaN is not finite",
        ),
        ("", &[], "no constraint rows"),
        (
            "time_s,dof,kind,position,velocity,acceleration\n",
            &[],
            "no constraint rows",
        ),
        (
            "0.5,0,full,0.1,0,0\n",
            &["--duration", "1e9"],
            "--duration must be in 0..=3600",
        ),
        (
            "70,0,full,0.1,0,0\n",
            &[],
            "line 1: constraint 0: time 70 s",
        ),
    ] {
        let err = replay_text(csv, extra).unwrap_err();
        assert!(err.contains(want), "{csv:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
