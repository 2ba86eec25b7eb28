//! Criterion benches of the trajectory generator: one 200 Hz step (it
//! advances along the solved optimum; no re-solve), a new plan every cycle
//! for 6 DoF with 4 constraints, and one 1 kHz sample (see docs/trajectory.md and the dated Ruckig comparison in docs/benchmarks/).
//!
//! Run: `cargo bench -p tandem-kernel --bench trajectory`
// Test and measurement code: unwraps, indexing and panics are fine here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use tandem_kernel::trajectory::bench_support::{bench_generator, fresh_plan, stretch_generator};
use tandem_kernel::trajectory::PlanEvent;

fn benches(c: &mut Criterion) {
    let mut g = bench_generator();
    c.bench_function("trajectory/step_6dof_4c", |b| {
        b.iter(|| {
            // steady receding-horizon step; re-arm the plan when it runs out
            if g.plan().len() < 4 {
                g = bench_generator();
            }
            black_box(g.step())
        })
    });
    let mut g = bench_generator();
    let mut k = 0u32;
    c.bench_function("trajectory/new_plan_6dof_4c", |b| {
        b.iter(|| {
            // a new plan every cycle (validation + solve + exact peaks + limit check)
            k = k.wrapping_add(1);
            let _ = g.set_plan(fresh_plan(k));
            black_box(g.step())
        })
    });
    let mut g = stretch_generator();
    let mut k = 0u32;
    c.bench_function("trajectory/new_plan_stretched_6dof_4c", |b| {
        b.iter(|| {
            // a new plan every cycle that exceeds the velocity limit: the
            // 16-point scan and 30 bisection steps of `Stretch`
            k = k.wrapping_add(1);
            let _ = g.set_plan(fresh_plan(k));
            let r = g.step();
            debug_assert!(matches!(r.plan, PlanEvent::Stretched { .. }));
            black_box(r)
        })
    });
    let g = bench_generator();
    let mut i = 0u32;
    c.bench_function("trajectory/sample_6dof", |b| {
        b.iter(|| {
            i = (i + 1) % 5;
            black_box(g.sample(black_box(i as f64 * 1e-3)))
        })
    });
}

criterion_group!(trajectory, benches);
criterion_main!(trajectory);
