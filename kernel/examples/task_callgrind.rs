//! Instruction counts of the task stage under callgrind (issue 14):
//!
//! ```sh
//! cargo build --release -p tandem-kernel --example task_callgrind
//! valgrind --tool=callgrind --toggle-collect='*stage_with_intention*' \
//!     target/release/examples/task_callgrind 2000
//! valgrind --tool=callgrind --toggle-collect='*one_lstm_step*' \
//!     target/release/examples/task_callgrind 2000
//! ```
//!
//! Collected instructions divided by the count (the argument) is the cost
//! of one 200 Hz task stage with 8 candidates, each running the shipped
//! LSTM and the contention, or of one LSTM step alone.
//!
//! `task_callgrind time [ITERS] [REPEATS]` times the same two calls with
//! the wall clock instead (`tools/intention/bench.py` runs it next to ONNX
//! Runtime and Keras, in the same run): `REPEATS` runs of `ITERS` calls
//! each, and prints one line per call, `stage <median ns> <min ns>` and
//! `lstm <median ns> <min ns>`, per call.
// Test and measurement code: unwraps, indexing and panics are fine here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::hint::black_box;

use tandem_kernel::intention::{Network, Snapshot, State, DEFAULT_TABLE};
use tandem_kernel::task::bench_support::{bench_input, bench_stage};
use tandem_kernel::task::TaskStage;

#[inline(never)]
fn stage_with_intention(s: &mut TaskStage, ee: &[f64; 4], f: &[f64; 4]) -> Option<usize> {
    s.step(ee, f)
}

#[inline(never)]
fn one_lstm_step(n: &Network<'_>, st: &mut State, x: &Snapshot) -> Option<[f64; 4]> {
    n.step(st, x)
}

/// Median and minimum over `repeats` runs of `iters` calls of `f`, in ns
/// per call.
fn time_calls(iters: u32, repeats: u32, mut f: impl FnMut(u32)) -> (f64, f64) {
    for k in 0..iters.div_ceil(10) {
        f(k);
    }
    let mut runs: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let t0 = std::time::Instant::now();
            for k in 0..iters {
                f(k);
            }
            t0.elapsed().as_nanos() as f64 / f64::from(iters.max(1))
        })
        .collect();
    runs.sort_by(f64::total_cmp);
    (runs[runs.len() / 2], runs[0])
}

fn snapshot(k: u32) -> Snapshot {
    Snapshot {
        angle: 0.3 + 0.1 * libm::sin(k as f64 * 0.1),
        distance: 0.01,
        force: 10.0,
    }
}

fn timed(iters: u32, repeats: u32) {
    let mut s = bench_stage(true).unwrap();
    let (m, n) = time_calls(iters, repeats, |k| {
        let (ee, f) = bench_input(u64::from(k));
        black_box(stage_with_intention(&mut s, black_box(&ee), black_box(&f)));
    });
    println!("stage {m:.1} {n:.1}");
    let net = Network::from_bytes(DEFAULT_TABLE).unwrap();
    let mut st = State::new();
    let (m, n) = time_calls(iters, repeats, |k| {
        black_box(one_lstm_step(&net, &mut st, black_box(&snapshot(k))));
    });
    println!("lstm {m:.1} {n:.1}");
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("time") {
        let iters = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(2000);
        let repeats = args.get(3).and_then(|a| a.parse().ok()).unwrap_or(7);
        timed(iters, repeats);
        return;
    }
    let n: u32 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(2000);
    let mut s = bench_stage(true).unwrap();
    let mut wins = 0usize;
    for k in 0..u64::from(n) {
        let (ee, f) = bench_input(k);
        wins += black_box(stage_with_intention(&mut s, black_box(&ee), black_box(&f))).unwrap_or(0);
    }
    let net = Network::from_bytes(DEFAULT_TABLE).unwrap();
    let mut st = State::new();
    let mut acc = 0.0;
    for k in 0..n {
        acc += black_box(one_lstm_step(&net, &mut st, black_box(&snapshot(k)))).unwrap()[0];
    }
    println!(
        "{n} stages (winner index sum {wins}); {n} LSTM steps (mean p_c {:.4})",
        acc / n as f64
    );
}
