//! `cargo xtask load-soak [--runs N] [--release]`: every scenario of
//! `scenarios/` as processes (`tandem run`), N times in a row (default 10),
//! each run while a busy loop occupies every core of the machine (one
//! thread per core, started before and stopped after each `tandem run`).
//! Prints a table: per scenario, the runs that passed and the kernel's worst
//! late and missed tick counts (the host stalls it saw); exits 1 if any run
//! failed a criterion. Reports go to `target/load-soak/run-K/`. The result
//! of a soak is kept in docs/sessions.md.

use crate::{package_with, root, run, target_dir, UsageError};
use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The arguments' usage.
pub const ARGS: &str = "[--runs N] [--release]";

/// Per scenario: runs passed, runs, worst late ticks, worst missed ticks.
#[derive(Debug, Default, Clone, Copy)]
struct Tally {
    passed: u32,
    runs: u32,
    late: u64,
    missed: u64,
}

/// `late L missed M` from a kernel log's end line.
fn late_missed(log: &str) -> Option<(u64, u64)> {
    let line = log
        .lines()
        .rev()
        .find(|l| l.starts_with("tandem kernel: stopped"))?;
    let after = |key: &str| -> Option<u64> {
        let i = line.find(key)? + key.len();
        line[i..]
            .split(|c: char| !c.is_ascii_digit())
            .next()?
            .parse()
            .ok()
    };
    Some((after("late ")?, after("missed ")?))
}

fn scenario_files() -> Result<Vec<PathBuf>> {
    let dir = root().join("scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter(|p| !p.ends_with("planner_demo.toml"))
        .collect();
    files.sort();
    Ok(files)
}

/// Run the soak.
pub fn load_soak(args: &[String]) -> Result<i32> {
    let mut runs = 10u32;
    let mut release = false;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--runs" => {
                runs = it
                    .next()
                    .and_then(|v| v.parse().ok())
                    .filter(|n| *n >= 1)
                    .ok_or_else(|| UsageError("--runs needs a whole number >= 1".into()))?;
            }
            "--release" => release = true,
            other => return Err(UsageError(format!("unexpected argument `{other}`")).into()),
        }
    }
    let pkg = package_with("bin", "tandem")?;
    let mut build = crate::cargo();
    build.args(["build", "-p", &pkg.name, "--bin", "tandem"]);
    if release {
        build.arg("--release");
    }
    run(&mut build)?;
    let exe = target_dir()
        .join(if release { "release" } else { "debug" })
        .join("tandem");
    let files = scenario_files()?;
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let out = target_dir().join("load-soak");
    let mut tally: BTreeMap<String, Tally> = BTreeMap::new();
    let mut failed_runs = 0u32;
    for k in 1..=runs {
        let report = out.join(format!("run-{k}"));
        let _ = std::fs::remove_dir_all(&report);
        eprintln!(
            "xtask: load-soak run {k}/{runs}: {} scenario files, {cores} busy cores",
            files.len()
        );
        let stop = Arc::new(AtomicBool::new(false));
        let hogs: Vec<_> = (0..cores)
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
        let output = std::process::Command::new(&exe)
            .arg("run")
            .args(&files)
            .arg("--report")
            .arg(&report)
            .current_dir(root())
            .output();
        stop.store(true, Ordering::Relaxed);
        for h in hogs {
            let _ = h.join();
        }
        let output = output.with_context(|| format!("running {}", exe.display()))?;
        let stdout = String::from_utf8_lossy(&output.stdout);
        print!("{stdout}");
        if !output.status.success() {
            failed_runs += 1;
        }
        for line in stdout.lines() {
            let mut words = line.split_whitespace();
            let (Some(name), Some(last)) = (words.next(), line.split_whitespace().last()) else {
                continue;
            };
            if line.starts_with(' ') || !(last == "pass" || last == "FAIL") {
                continue;
            }
            let t = tally.entry(name.to_owned()).or_default();
            t.runs += 1;
            t.passed += u32::from(last == "pass");
            let log = std::fs::read_to_string(report.join(name).join("logs/kernel.log"))
                .unwrap_or_default();
            if let Some((l, m)) = late_missed(&log) {
                t.late = t.late.max(l);
                t.missed = t.missed.max(m);
            }
        }
    }
    println!("\nload-soak: {runs} run(s) of every scenario as processes, {cores} cores busy");
    println!("| scenario | passed | worst late ticks | worst missed ticks |");
    println!("|---|---|---|---|");
    for (name, t) in &tally {
        println!(
            "| {name} | {}/{} | {} | {} |",
            t.passed, t.runs, t.late, t.missed
        );
    }
    println!("runs with a failure: {failed_runs}/{runs}");
    Ok(i32::from(failed_runs > 0))
}

#[cfg(test)]
mod tests {
    use super::late_missed;

    #[test]
    fn the_kernels_end_line_gives_late_and_missed() {
        let log = "x\ntandem kernel: stopped after 12020 ticks in ready; late 40 missed 54; Counters { }\n";
        assert_eq!(late_missed(log), Some((40, 54)));
        assert_eq!(late_missed("nothing"), None);
    }
}
