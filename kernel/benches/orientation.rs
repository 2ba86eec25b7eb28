//! Orientation (design §14): one rotational-admittance tick (K = 0 and
//! K > 0, the ω of every tick turning) and one angular-limiter tick that
//! keeps the braking invariant active (a demand on the velocity ball that
//! changes direction every 200 ticks). The orientation stage's step
//! (limit the torque, admittance, limiter, integrate, the command), and a
//! whole kernel tick of the iiwa on the HAL mock in 4-axis and in 6-D mode
//! (the arm holding under a constant sensor reading).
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
use tandem_hal::mock::{ConstantSensor, IdealJoints, MockHal};
use tandem_hal::msg::KernelState;
use tandem_hal::Wrench;
use tandem_kernel::admittance::{AxisAdmittance, Damping};
use tandem_kernel::kinematics::{arms, ArmGains, ArmKinematics, Dls};
use tandem_kernel::orientation::admittance::{RotationalAdmittance, RotationalAdmittanceConfig};
use tandem_kernel::orientation::limits::{AngularLimiter, AngularLimits};
use tandem_kernel::orientation::{OrientationConfig, OrientationStage, Vec3};
use tandem_kernel::{Kernel, KernelConfig};

fn stage(c: &mut Criterion) {
    let cfg = OrientationConfig {
        enabled: true,
        ..OrientationConfig::default()
    };
    let mut s = OrientationStage::new(&cfg, 1e-3).unwrap();
    let taus = [
        Vec3::new(3.0, 1.0, 0.0),
        Vec3::new(-2.0, 0.5, 1.0),
        Vec3::new(0.1, -3.0, -1.0),
    ];
    c.bench_function("orientation_stage_step", |b| {
        let mut n = 0usize;
        b.iter(|| {
            n = n.wrapping_add(1);
            s.limit_torque(black_box(&taus[(n / 200) % taus.len()]));
            black_box(s.step(black_box(1.0), false));
            black_box(s.command())
        })
    });
}

fn kernel_tick(c: &mut Criterion, name: &str, six_d: bool) {
    let dls = Dls::new(arms::iiwa14_r820().unwrap(), arms::IIWA14_DLS).unwrap();
    let start = [0.1, 0.7, 0.0, -1.4, 0.0, 1.0, 0.2];
    let arm = ArmKinematics::new(dls, ArmGains::default(), start).unwrap();
    let mut cfg = KernelConfig::default();
    cfg.force.tare_samples = 10;
    cfg.auto_enable = true;
    cfg.safety.workspace_min = [-1.5, -1.5, -0.5, -10.0];
    cfg.safety.workspace_max = [1.5, 1.5, 1.5, 10.0];
    cfg.orientation.enabled = six_d;
    let mut k: Kernel<ArmKinematics<7>, 7> = Kernel::new(cfg, arm).unwrap();
    let mut h = MockHal {
        joints: IdealJoints::at(&start),
        sensor: ConstantSensor::new(Wrench::from_array([3.0, -2.0, 5.0, 0.1, 0.0, -0.05])),
        ..MockHal::default()
    };
    for _ in 0..100 {
        k.tick(&mut h);
    }
    assert_eq!(k.state(), KernelState::Active);
    c.bench_function(name, |b| b.iter(|| black_box(k.tick(&mut h))));
    assert_eq!(k.state(), KernelState::Active);
}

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
    stage(c);
    kernel_tick(c, "kernel_tick_iiwa_4d", false);
    kernel_tick(c, "kernel_tick_iiwa_6d", true);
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
