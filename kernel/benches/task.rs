//! Cost of the 200 Hz task stage (issue 14): eight candidates, each running
//! the shipped LSTM and the contention; one LSTM step alone;
//! the contention without networks.
//!
//! `cargo bench -p tandem-kernel --bench task`
// Test and measurement code: unwraps, indexing and panics are fine here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use tandem_kernel::intention::{Network, Snapshot, State, DEFAULT_TABLE};
use tandem_kernel::task::bench_support::{bench_input, bench_stage};

fn bench(c: &mut Criterion) {
    for (name, network) in [
        ("task_stage 8 candidates, LSTM + contention", true),
        ("task_stage 8 candidates, contention only", false),
    ] {
        c.bench_function(name, |b| {
            let mut s = bench_stage(network).unwrap();
            let mut k = 0u64;
            b.iter(|| {
                k += 1;
                let (ee, f) = bench_input(k);
                black_box(s.step(black_box(&ee), black_box(&f)))
            })
        });
    }
    c.bench_function("lstm_step (shipped network)", |b| {
        let net = Network::from_bytes(DEFAULT_TABLE).unwrap();
        let mut st = State::new();
        let mut k = 0u64;
        b.iter(|| {
            k += 1;
            let x = Snapshot {
                angle: 0.3 + 0.1 * libm::sin(k as f64 * 0.1),
                distance: 0.01,
                force: 10.0,
            };
            black_box(net.step(&mut st, black_box(&x)))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
