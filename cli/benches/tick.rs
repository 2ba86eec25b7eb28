//! Criterion: one 1 kHz tick and one 200 Hz tick of the kernel (full chain,
//! Active, passive following) on the deterministic bench HAL, for the
//! gantry and for the KUKA LBR iiwa 14 R820 (`_iiwa`: forward kinematics,
//! Jacobian and one damped-least-squares step in every tick).
//!
//! `cargo bench -p tandem-cli --bench tick`

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::time::{Duration, Instant};
use tandem_cli::benchhal::{bench_arm_kernel, bench_kernel, warm_up, BenchHal};

fn arm_ticks(c: &mut Criterion) {
    let (mut k, mut hal) = bench_arm_kernel();
    warm_up(&mut k, &mut hal);
    for (name, want_slow) in [("tick_1khz_iiwa", false), ("tick_200hz_iiwa", true)] {
        c.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                let mut n = 0;
                while n < iters {
                    if k.state() != tandem_hal::msg::KernelState::Active {
                        // The bench push has a small mean after the tare:
                        // over millions of ticks the arm drifts to the edge
                        // of its reach and stops (following error). Start
                        // afresh, untimed: only Active ticks are measured.
                        (k, hal) = bench_arm_kernel();
                        warm_up(&mut k, &mut hal);
                    }
                    let t0 = Instant::now();
                    let r = k.tick(black_box(&mut hal));
                    let dt = t0.elapsed();
                    if r.slow_stage == want_slow && r.state == tandem_hal::msg::KernelState::Active
                    {
                        total += dt;
                        n += 1;
                    }
                }
                total
            })
        });
    }
}

fn ticks(c: &mut Criterion) {
    let mut k = bench_kernel();
    let mut hal = BenchHal::default();
    warm_up(&mut k, &mut hal);
    // Time only ticks of one kind (a 200 Hz tick runs the slow stage too).
    for (name, want_slow) in [("tick_1khz", false), ("tick_200hz", true)] {
        c.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                let mut n = 0;
                while n < iters {
                    let t0 = Instant::now();
                    let r = k.tick(black_box(&mut hal));
                    let dt = t0.elapsed();
                    if r.slow_stage == want_slow {
                        total += dt;
                        n += 1;
                    }
                }
                total
            })
        });
    }
}

criterion_group!(benches, ticks, arm_ticks);
criterion_main!(benches);
