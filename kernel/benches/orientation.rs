//! Orientation (design §14): one rotational-admittance tick (K = 0 and
//! K > 0, the ω of every tick turning) and one angular-limiter tick that
//! keeps the braking invariant active (a demand on the velocity ball that
//! changes direction every 200 ticks).
//!
//! `cargo bench -p tandem-kernel --bench orientation`.
// Measurement code: unwraps and indexing are fine here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use tandem_kernel::admittance::{AxisAdmittance, Damping};
use tandem_kernel::orientation::admittance::{RotationalAdmittance, RotationalAdmittanceConfig};
use tandem_kernel::orientation::limits::{AngularLimiter, AngularLimits};
use tandem_kernel::orientation::Vec3;

fn axis(m: f64, d: f64, k: f64) -> AxisAdmittance {
    AxisAdmittance {
        mass: m,
        damping: Damping::Coefficient(d),
        stiffness: k,
    }
}

fn admittance(c: &mut Criterion, name: &str, k: f64) {
    let cfg = RotationalAdmittanceConfig {
        axes: [axis(0.5, 2.0, k), axis(1.0, 0.5, k), axis(0.25, 3.0, k)],
    };
    let mut a = RotationalAdmittance::new(&cfg, 1e-3).unwrap();
    let taus = [
        Vec3::new(0.7, 1.3, -0.9),
        Vec3::new(-1.0, 0.2, 0.5),
        Vec3::new(0.1, -0.8, 1.2),
    ];
    c.bench_function(&format!("orientation_admittance_step_{name}"), |b| {
        let mut n = 0usize;
        b.iter(|| {
            n = n.wrapping_add(1);
            black_box(a.step(black_box(&taus[(n / 300) % taus.len()])))
        })
    });
}

fn bench(c: &mut Criterion) {
    admittance(c, "k0", 0.0);
    admittance(c, "k20", 20.0);
    let mut l = AngularLimiter::new(AngularLimits::default(), 1e-3).unwrap();
    let demands = [
        Vec3::new(3.0, 3.0, 0.0),
        Vec3::new(-3.0, 0.0, 3.0),
        Vec3::new(0.0, -3.0, -1.0),
    ];
    c.bench_function("orientation_angular_limiter_step", |b| {
        let mut n = 0usize;
        b.iter(|| {
            n = n.wrapping_add(1);
            black_box(l.step(black_box(&demands[(n / 200) % demands.len()]), false))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
