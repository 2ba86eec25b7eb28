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

fn main() {
    let n: u32 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(2000);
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
        let x = Snapshot {
            angle: 0.3 + 0.1 * libm::sin(k as f64 * 0.1),
            distance: 0.01,
            force: 10.0,
        };
        acc += black_box(one_lstm_step(&net, &mut st, black_box(&x))).unwrap()[0];
    }
    println!(
        "{n} stages (winner index sum {wins}); {n} LSTM steps (mean p_c {:.4})",
        acc / n as f64
    );
}
