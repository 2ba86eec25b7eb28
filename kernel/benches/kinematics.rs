//! Serial-arm kinematics (design §13): forward kinematics, FK + geometric
//! Jacobian, and one full damped-least-squares step (FK + Jacobian +
//! damping + null space + limits) for the iiwa 14 R820 and the UR5e, over
//! a cycle of 1024 configurations inside the joint limits.
//!
//! `cargo bench -p tandem-kernel --bench kinematics` (Pinocchio's figures
//! on the same workload: `cargo xtask bench-kinematics`).
// Test and measurement code: unwraps, indexing and panics are fine here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use tandem_kernel::kinematics::{arms, Dls, DlsConfig};

#[path = "../examples/support/kinematics_workload.rs"]
mod workload;

fn arm<const N: usize>(c: &mut Criterion, name: &str, dls: Dls<N>) {
    let qs = workload::configurations(dls.chain());
    let chain = *dls.chain();
    c.bench_function(&format!("kinematics_{name}_forward"), |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % qs.len();
            black_box(chain.forward(black_box(&qs[k])))
        })
    });
    c.bench_function(&format!("kinematics_{name}_forward_jacobian"), |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % qs.len();
            black_box(chain.forward_jacobian(black_box(&qs[k])))
        })
    });
    c.bench_function(&format!("kinematics_{name}_dls_step"), |b| {
        let mut k = 0;
        let prev = [0.0; N];
        b.iter(|| {
            k = (k + 1) % qs.len();
            black_box(dls.step(
                black_box(&qs[k]),
                black_box(&prev),
                black_box(&workload::TWIST),
                1e-3,
            ))
        })
    });
}

fn bench(c: &mut Criterion) {
    let cfg: DlsConfig<7> = arms::IIWA14_DLS;
    arm(
        c,
        "iiwa14",
        Dls::new(arms::iiwa14_r820().unwrap(), cfg).unwrap(),
    );
    arm(
        c,
        "ur5e",
        Dls::new(arms::ur5e().unwrap(), arms::UR5E_DLS).unwrap(),
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
