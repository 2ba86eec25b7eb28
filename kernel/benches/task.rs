//! Cost of the 200 Hz task stage (issue 14): eight candidates, each running
//! the shipped LSTM (hidden 16) and the contention; one LSTM step alone;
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
use tandem_kernel::hal::msg::{Behaviour, BehaviourSet, MAX_BEHAVIOURS};
use tandem_kernel::intention::{Network, Snapshot, State, DEFAULT_TABLE};
use tandem_kernel::setpoint::Setpoint;
use tandem_kernel::task::{TaskConfig, TaskStage};

fn stage(network: bool) -> TaskStage {
    let mut s = TaskStage::new(TaskConfig {
        intention_divider: 1,
        ..TaskConfig::default()
    })
    .unwrap();
    if network {
        s.set_network(Network::from_bytes(DEFAULT_TABLE).unwrap());
    }
    let mut set = BehaviourSet {
        sequence: 1,
        count: MAX_BEHAVIOURS as u8,
        mode: 255,
        human_weight: 0.4,
        ..BehaviourSet::default()
    };
    for (i, b) in set.behaviours.iter_mut().enumerate() {
        let a = i as f64 * core::f64::consts::TAU / MAX_BEHAVIOURS as f64;
        *b = Behaviour {
            target: [0.3 * libm::cos(a), 0.3 * libm::sin(a), 0.05, 0.0],
            task_influence: 0.1 * i as f64,
            id: i as u32,
            enabled: 1,
            contends: 1,
            reserved: [0; 2],
        };
    }
    s.set(&set, &Setpoint::at_rest([0.0; 4]), |_| 1.0).unwrap();
    s
}

fn bench(c: &mut Criterion) {
    for (name, network) in [
        (
            "task_stage 8 candidates, LSTM (hidden 16) + contention",
            true,
        ),
        ("task_stage 8 candidates, contention only", false),
    ] {
        c.bench_function(name, |b| {
            let mut s = stage(network);
            let mut k = 0u64;
            b.iter(|| {
                k += 1;
                let t = (k % 400) as f64 * 0.005;
                let ee = [0.1 * t, 0.02 * libm::sin(t), 0.05, 0.0];
                let f = [8.0, 2.0 * libm::cos(3.0 * t), 0.0, 0.0];
                black_box(s.step(black_box(&ee), black_box(&f)))
            })
        });
    }
    c.bench_function("lstm_step (hidden 16)", |b| {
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
