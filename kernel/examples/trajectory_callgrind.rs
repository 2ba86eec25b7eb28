//! Instruction-count driver for the trajectory generator, run under
//! valgrind callgrind with `--toggle-collect` on the `measure_*` functions
//! (`cargo xtask bench-trajectory` does this).
//!
//! `trajectory_callgrind step|new_plan|sample ITERATIONS`
// Test and measurement code: unwraps, indexing and panics are fine here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::hint::black_box;
use tandem_kernel::trajectory::bench_support::{bench_generator, fresh_plan, BenchGenerator};

#[inline(never)]
fn measure_step(g: &mut BenchGenerator, n: u32) {
    for _ in 0..n {
        black_box(g.step());
    }
}

#[inline(never)]
fn measure_new_plan(g: &mut BenchGenerator, n: u32) {
    for k in 0..n {
        let _ = g.set_plan(fresh_plan(k));
        black_box(g.step());
    }
}

#[inline(never)]
fn measure_sample(g: &BenchGenerator, n: u32) {
    for i in 0..n {
        black_box(g.sample(black_box(f64::from(i % 5) * 1e-3)));
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let what = args.get(1).map(String::as_str).unwrap_or("step");
    let n: u32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let mut g = bench_generator();
    match what {
        "step" => measure_step(&mut g, n),
        "new_plan" => measure_new_plan(&mut g, n),
        "sample" => measure_sample(&g, n),
        _ => eprintln!("usage: trajectory_callgrind step|new_plan|sample N"),
    }
}
