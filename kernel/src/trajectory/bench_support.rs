//! The representative workload of the trajectory benchmarks (criterion,
//! callgrind): 6 DoF, 4 constraints per plan mixing partial and full
//! constraints. Public so the benches and the instruction-count binary
//! measure the same thing; not part of the stable API.

use super::*;

/// DoFs of the benchmark.
pub const BENCH_DOF: usize = 6;
/// Constraint capacity of the benchmark.
pub const BENCH_CAP: usize = 4;

/// The benchmark's generator type.
pub type BenchGenerator = Generator<BENCH_DOF, BENCH_CAP>;

/// A plan of 4 constraints: partial, partial, full (in motion), full (rest);
/// the first DoF's knots are free at the second time (per-DoF knots differ).
/// `k` varies the targets.
pub fn fresh_plan(k: u32) -> Plan<BENCH_DOF, BENCH_CAP> {
    let w = f64::from(k % 97) * 1e-3;
    let at = |i: usize, base: f64| base + w + 0.01 * i as f64;
    let mut c0 = Constraint::free(0.3);
    let mut c1 = Constraint::free(0.6);
    let mut c2 = Constraint::free(0.9);
    let mut c3 = Constraint::free(1.4);
    for i in 0..BENCH_DOF {
        if let (Some(d0), Some(d1), Some(d2), Some(d3)) = (
            c0.dofs.get_mut(i),
            c1.dofs.get_mut(i),
            c2.dofs.get_mut(i),
            c3.dofs.get_mut(i),
        ) {
            *d0 = DofConstraint::Partial {
                position: at(i, 0.05),
            };
            *d1 = if i == 0 {
                DofConstraint::Free
            } else {
                DofConstraint::Partial {
                    position: at(i, 0.12),
                }
            };
            *d2 = DofConstraint::Full(DofState {
                position: at(i, 0.2),
                velocity: 0.05,
                acceleration: 0.0,
            });
            *d3 = DofConstraint::Full(DofState::at(at(i, 0.25)));
        }
    }
    Plan::new(&[c0, c1, c2, c3]).unwrap_or_default()
}

/// A generator in steady receding-horizon operation: the plan's 4
/// constraints lie 10–40 s ahead (so thousands of steps keep all 4).
pub fn bench_generator() -> BenchGenerator {
    let limits = [DofLimits {
        velocity: 10.0,
        acceleration: 100.0,
        jerk: 1000.0,
    }; BENCH_DOF];
    let cfg = GeneratorConfig::new(60.0, limits, LimitPolicy::Reject);
    let Ok(cfg) = cfg else {
        return Generator::new(
            GeneratorConfig::new(1.0, limits, LimitPolicy::Reject)
                .unwrap_or_else(|_| unreachable_config()),
            [DofState::default(); BENCH_DOF],
        );
    };
    let mut g = Generator::new(cfg, [DofState::default(); BENCH_DOF]);
    let long = fresh_plan(0).scaled(1.0 / 0.035); // 0.3 … 1.4 s → ≈ 8.6 … 40 s
    let _ = g.set_plan(long);
    let _ = g.step();
    g
}

/// A generator whose limits the fresh plans exceed (velocity 0.1 m/s), with
/// `Stretch` (30 bisection steps, factor up to 40): every new plan pays the
/// stretch search.
pub fn stretch_generator() -> BenchGenerator {
    let limits = [DofLimits {
        velocity: 0.1,
        acceleration: 100.0,
        jerk: 1000.0,
    }; BENCH_DOF];
    let policy = LimitPolicy::Stretch {
        max_iterations: 30,
        max_factor: 40.0,
    };
    match GeneratorConfig::new(60.0, limits, policy) {
        Ok(cfg) => Generator::new(cfg, [DofState::default(); BENCH_DOF]),
        Err(_) => bench_generator(),
    }
}

fn unreachable_config() -> GeneratorConfig<BENCH_DOF> {
    // The constants above are valid; this exists only to avoid a panic path.
    GeneratorConfig {
        max_horizon: 1.0,
        limits: [DofLimits {
            velocity: 1.0,
            acceleration: 1.0,
            jerk: 1.0,
        }; BENCH_DOF],
        policy: LimitPolicy::Reject,
    }
}
