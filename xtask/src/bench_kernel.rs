//! `cargo xtask bench-kernel`: the kernel tick's figures in one run —
//! criterion times, callgrind instruction counts, size and stack.

use crate::{cargo, package_with, run, target_dir};
use anyhow::{bail, Context, Result};
use std::process::Command;

fn callgrind(exe: &std::path::Path, function: &str, n: u64) -> Result<u64> {
    callgrind_args(exe, function, &[n.to_string()])
}

fn callgrind_args(exe: &std::path::Path, function: &str, args: &[String]) -> Result<u64> {
    let out_file = std::env::temp_dir().join(format!("tandem-callgrind-{function}.out"));
    let out = Command::new("valgrind")
        .args([
            "--tool=callgrind",
            &format!("--callgrind-out-file={}", out_file.display()),
        ])
        .arg(format!("--toggle-collect=kernel_ticks::{function}"))
        .arg(exe)
        .args(args)
        .output()
        .context("running valgrind (is it installed? apt-get install valgrind)")?;
    let text = String::from_utf8_lossy(&out.stderr);
    let collected = text
        .lines()
        .find_map(|l| l.split("Collected :").nth(1))
        .and_then(|v| v.trim().parse::<u64>().ok());
    let _ = std::fs::remove_file(&out_file);
    match collected {
        Some(c) => Ok(c),
        None => bail!("callgrind printed no total:\n{text}"),
    }
}

/// Run the kernel benchmarks and print the figures.
pub fn bench_kernel() -> Result<()> {
    // The packages are found by their targets (their names change).
    let ticks = package_with("example", "kernel_ticks")?;
    let footprint = package_with("example", "kernel_footprint")?;
    let tick_bench = package_with("bench", "tick")?;
    run(cargo().args([
        "build",
        "--release",
        "-p",
        &ticks.name,
        "-p",
        &footprint.name,
        "--example",
        "kernel_ticks",
        "--example",
        "kernel_footprint",
    ]))?;
    let exe = target_dir().join("release/examples/kernel_ticks");
    let n = 10_000u64;
    let fast = callgrind(&exe, "fast_tick", n)? as f64 / (n as f64 * 0.8);
    let slow = callgrind(&exe, "slow_tick", n)? as f64 / (n as f64 * 0.2);
    let arm_args = [n.to_string(), "iiwa".to_string()];
    let arm_fast = callgrind_args(&exe, "fast_tick_arm", &arm_args)? as f64 / (n as f64 * 0.8);
    let arm_slow = callgrind_args(&exe, "slow_tick_arm", &arm_args)? as f64 / (n as f64 * 0.2);
    run(&mut Command::new(
        target_dir().join("release/examples/kernel_footprint"),
    ))?;
    run(cargo().args([
        "bench",
        "-p",
        &tick_bench.name,
        "--bench",
        "tick",
        "--",
        "--warm-up-time",
        "1",
        "--measurement-time",
        "3",
    ]))?;
    println!("instructions per tick (callgrind, x86_64 release): 1 kHz tick {fast:.0}, 200 Hz tick {slow:.0}");
    println!("instructions per tick, KUKA LBR iiwa 14 R820 (Kernel<ArmKinematics<7>, 7>): 1 kHz tick {arm_fast:.0}, 200 Hz tick {arm_slow:.0}");
    Ok(())
}
