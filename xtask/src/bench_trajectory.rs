//! `cargo xtask bench-trajectory`: the trajectory generator's figures next
//! to Ruckig's in one run — criterion times, callgrind instruction counts,
//! and Ruckig (PyPI `ruckig`, in `.venv/`) measured by
//! `tools/bench/ruckig_bench.py` on the same machine, then the ratios.

use crate::{cargo, root, run};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::process::Command;

/// The pinned Ruckig version.
const RUCKIG: &str = "ruckig==0.19.4";

fn venv_python() -> PathBuf {
    root().join(".venv/bin/python")
}

/// Create `.venv/` (if missing) and install Ruckig into it.
pub fn setup_ruckig() -> Result<()> {
    if !venv_python().exists() {
        run(Command::new("python3").args(["-m", "venv", ".venv"]))?;
    }
    run(Command::new(venv_python()).args(["-m", "pip", "install", "--quiet", RUCKIG]))
}

/// Total instructions of one process under callgrind, optionally collected
/// only inside `toggle` (a function-name pattern).
fn callgrind_total(cmd: &[String], toggle: Option<&str>) -> Result<u64> {
    let out_file =
        std::env::temp_dir().join(format!("tandem-traj-callgrind-{}.out", std::process::id()));
    let mut c = Command::new("valgrind");
    c.args([
        "--tool=callgrind",
        &format!("--callgrind-out-file={}", out_file.display()),
    ]);
    if let Some(t) = toggle {
        c.arg(format!("--toggle-collect={t}"));
    }
    c.args(cmd).current_dir(root());
    let out = c
        .output()
        .context("running valgrind (apt-get install valgrind)")?;
    let _ = std::fs::remove_file(&out_file);
    let text = String::from_utf8_lossy(&out.stderr);
    match text
        .lines()
        .find_map(|l| l.split("Collected :").nth(1))
        .and_then(|v| v.trim().parse().ok())
    {
        Some(n) => Ok(n),
        None => bail!("callgrind printed no total:\n{text}"),
    }
}

/// The median point estimate (ns) criterion stored for `id`.
fn criterion_median_ns(id: &str) -> Result<f64> {
    let path = root()
        .join("target/criterion")
        .join(id)
        .join("new/estimates.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    json_number(&text, "median", "point_estimate")
        .with_context(|| format!("no median in {}", path.display()))
}

/// The number after `"inner":` inside the object following `"outer":`, or
/// after `"outer":` itself when `inner` is empty (enough JSON for the two
/// flat files read here).
fn json_number(text: &str, outer: &str, inner: &str) -> Option<f64> {
    let rest = text.split(&format!("\"{outer}\"")).nth(1)?;
    let rest = if inner.is_empty() {
        rest
    } else {
        rest.split(&format!("\"{inner}\"")).nth(1)?
    };
    let rest = rest.trim_start().strip_prefix(':')?.trim_start();
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c)))
        .unwrap_or(rest.len());
    rest.get(..end)?.parse().ok()
}

/// Run everything and print the table.
pub fn bench_trajectory() -> Result<()> {
    setup_ruckig()?;
    // 1. criterion (short run)
    run(cargo().args([
        "bench",
        "-p",
        "tandem-kernel",
        "--bench",
        "trajectory",
        "--",
        "--warm-up-time",
        "1",
        "--measurement-time",
        "3",
    ]))?;
    let step_ns = criterion_median_ns("trajectory_step_6dof_4c")?;
    let new_plan_ns = criterion_median_ns("trajectory_new_plan_6dof_4c")?;
    let sample_ns = criterion_median_ns("trajectory_sample_6dof")?;
    let stretched_ns = criterion_median_ns("trajectory_new_plan_stretched_6dof_4c")?;
    // 2. Ruckig wall times (same machine, same run)
    let py = venv_python().display().to_string();
    let script = "tools/bench/ruckig_bench.py".to_string();
    let out = Command::new(&py)
        .args([&script, "--cycles", "20000"])
        .current_dir(root())
        .output()?;
    if !out.status.success() {
        bail!(
            "ruckig_bench.py failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let json = String::from_utf8_lossy(&out.stdout).to_string();
    let ruckig_calc_us =
        json_number(&json, "fresh_calculation_us_median", "").context("ruckig json")?;
    let ruckig_fresh_wall_ns =
        json_number(&json, "fresh_update_wall_ns_median", "").context("ruckig json")?;
    let ruckig_steady_ns =
        json_number(&json, "steady_update_wall_ns_mean", "").context("ruckig json")?;
    // 3. instruction counts
    run(cargo().args([
        "build",
        "--release",
        "-p",
        "tandem-kernel",
        "--example",
        "trajectory_callgrind",
    ]))?;
    let exe = root()
        .join("target/release/examples/trajectory_callgrind")
        .display()
        .to_string();
    let per = |what: &str, n: u64| -> Result<f64> {
        let total = callgrind_total(
            &[exe.clone(), what.into(), n.to_string()],
            Some(&format!("trajectory_callgrind::measure_{what}")),
        )?;
        Ok(total as f64 / n as f64)
    };
    let ir_step = per("step", 1000)?;
    let ir_new_plan = per("new_plan", 1000)?;
    let ir_sample = per("sample", 10_000)?;
    // Ruckig: stripped wheel, so difference of two whole-process runs
    // (includes the Python loop and the binding).
    let ruckig_ir = |mode: &str, n1: u64, n2: u64| -> Result<f64> {
        let run_n = |n: u64| {
            callgrind_total(
                &[
                    py.clone(),
                    script.clone(),
                    "--mode".into(),
                    mode.into(),
                    "--cycles".into(),
                    n.to_string(),
                ],
                None,
            )
        };
        Ok((run_n(n2)? as f64 - run_n(n1)? as f64) / (n2 - n1) as f64)
    };
    let ir_ruckig_fresh = ruckig_ir("fresh", 200, 1200)?;
    let ir_ruckig_steady = ruckig_ir("steady", 2000, 22_000)?;

    println!();
    println!(
        "trajectory generator vs Ruckig {} (6 DoF; tandem: 4 constraints)",
        RUCKIG.trim_start_matches("ruckig==")
    );
    println!("| call | tandem | Ruckig | ratio tandem/Ruckig |");
    println!("|---|---|---|---|");
    let ruckig_calc_ns = ruckig_calc_us * 1e3;
    println!(
        "| new plan every cycle (validate, solve, limit check) vs fresh calculation (time) | {new_plan_ns:.0} ns | {ruckig_calc_ns:.0} ns (calculation_duration) | {:.3} |",
        new_plan_ns / ruckig_calc_ns
    );
    println!(
        "| new plan every cycle vs fresh update (time) | {new_plan_ns:.0} ns | {ruckig_fresh_wall_ns:.0} ns (Python call) | {:.3} |",
        new_plan_ns / ruckig_fresh_wall_ns
    );
    println!(
        "| new plan that must be stretched (scan + 30 bisections) vs fresh calculation (time) | {stretched_ns:.0} ns | {ruckig_calc_ns:.0} ns | {:.3} |",
        stretched_ns / ruckig_calc_ns
    );
    println!(
        "| 200 Hz step (advance along the optimum) vs fresh calculation (time) | {step_ns:.0} ns | {ruckig_calc_ns:.0} ns | {:.3} |",
        step_ns / ruckig_calc_ns
    );
    println!(
        "| 1 kHz sample vs steady update (time) | {sample_ns:.1} ns | {ruckig_steady_ns:.1} ns (Python call) | {:.3} |",
        sample_ns / ruckig_steady_ns
    );
    println!(
        "| new plan vs fresh (instructions) | {ir_new_plan:.0} | {ir_ruckig_fresh:.0} (incl. Python loop) | {:.3} |",
        ir_new_plan / ir_ruckig_fresh
    );
    println!("| 200 Hz step (instructions) | {ir_step:.0} | | |");
    println!(
        "| sample vs steady (instructions) | {ir_sample:.0} | {ir_ruckig_steady:.0} (incl. Python loop) | {:.3} |",
        ir_sample / ir_ruckig_steady
    );
    println!(
        "targets: new plan ≤ 0.5 × Ruckig fresh calculation; sample ≤ 1 × Ruckig steady update"
    );
    Ok(())
}
