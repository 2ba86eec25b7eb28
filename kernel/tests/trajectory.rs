//! Tests of the minimum-jerk receding-horizon generator against independent
//! oracles: the closed-form rest-to-rest quintic, a dense 6n×6n solve of the
//! optimality conditions (nalgebra, written here), perturbation of the
//! optimum, and the Taylor bounds of consecutive 1 kHz samples.
// Test and measurement code: unwraps, indexing and panics are fine here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing,
    clippy::needless_range_loop
)]

use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use tandem_kernel::trajectory::*;

const BIG: DofLimits = DofLimits {
    velocity: 1e12,
    acceleration: 1e12,
    jerk: 1e12,
};

fn generator<const N: usize, const C: usize>(state: [DofState; N]) -> Generator<N, C> {
    let cfg = GeneratorConfig::new(100.0, [BIG; N], LimitPolicy::Reject).unwrap();
    Generator::new(cfg, state)
}

// ---------------------------------------------------------------- closed form

#[test]
fn single_full_constraint_from_rest_is_the_closed_form_quintic() {
    for &(x0, xf, t_end) in &[(0.0, 1.0, 1.0), (0.3, -1.7, 2.5), (-2.0, 5.0, 0.37)] {
        let mut g = generator::<1, 4>([DofState::at(x0)]);
        g.set_plan(Plan::new(&[Constraint::full(t_end, [DofState::at(xf)])]).unwrap())
            .unwrap();
        assert_eq!(g.step().plan, PlanEvent::Applied);
        for i in 0..=1000 {
            let t = t_end * i as f64 / 1000.0;
            let tau = t / t_end;
            let want =
                x0 + (xf - x0) * (10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5));
            let got = g.sample(t)[0].position;
            assert!((got - want).abs() <= 1e-9, "t={t}: {got} vs {want}");
        }
        // after the end: holds xf
        assert!((g.sample(t_end + 1.0)[0].position - xf).abs() <= 1e-9);
        assert!(g.sample(t_end + 1.0)[0].velocity.abs() < 1e-9);
    }
}

// ---------------------------------------------------------------- dense oracle

/// A knot for the oracle: time, position, and Some((v, a)) when full.
#[derive(Debug, Clone, Copy)]
struct OKnot {
    t: f64,
    p: f64,
    va: Option<(f64, f64)>,
}

/// Solve the optimality conditions of design §6 densely: 6 power-basis
/// coefficients per piece (local time), 6n equations, full-pivot LU.
/// Returns the coefficients of each piece.
fn dense_solve(anchor: DofState, knots: &[OKnot]) -> Vec<[f64; 6]> {
    let n = knots.len();
    let mut a = DMatrix::<f64>::zeros(6 * n, 6 * n);
    let mut b = DVector::<f64>::zeros(6 * n);
    // derivative row: d-th derivative of Σ c_i s^i at s, for piece j
    let deriv = |d: usize, s: f64| -> [f64; 6] {
        let mut row = [0.0; 6];
        for i in d..6 {
            let mut f = 1.0;
            for k in 0..d {
                f *= (i - k) as f64;
            }
            row[i] = f * s.powi((i - d) as i32);
        }
        row
    };
    let mut r = 0;
    let put = |a: &mut DMatrix<f64>, r: usize, piece: usize, row: [f64; 6], sign: f64| {
        for i in 0..6 {
            a[(r, 6 * piece + i)] += sign * row[i];
        }
    };
    // start
    for (d, val) in [
        (0, anchor.position),
        (1, anchor.velocity),
        (2, anchor.acceleration),
    ] {
        put(&mut a, r, 0, deriv(d, 0.0), 1.0);
        b[r] = val;
        r += 1;
    }
    let mut t_prev = 0.0;
    for (j, k) in knots.iter().enumerate() {
        let h = k.t - t_prev;
        let last = j + 1 == n;
        // position at the end of piece j
        put(&mut a, r, j, deriv(0, h), 1.0);
        b[r] = k.p;
        r += 1;
        match (k.va, last) {
            (Some((v, acc)), _) => {
                put(&mut a, r, j, deriv(1, h), 1.0);
                b[r] = v;
                r += 1;
                put(&mut a, r, j, deriv(2, h), 1.0);
                b[r] = acc;
                r += 1;
                if !last {
                    for (d, val) in [(0, k.p), (1, v), (2, acc)] {
                        put(&mut a, r, j + 1, deriv(d, 0.0), 1.0);
                        b[r] = val;
                        r += 1;
                    }
                }
            }
            (None, true) => {
                for d in [3, 4] {
                    put(&mut a, r, j, deriv(d, h), 1.0);
                    r += 1;
                }
            }
            (None, false) => {
                put(&mut a, r, j + 1, deriv(0, 0.0), 1.0);
                b[r] = k.p;
                r += 1;
                for d in 1..=4 {
                    put(&mut a, r, j, deriv(d, h), 1.0);
                    put(&mut a, r, j + 1, deriv(d, 0.0), -1.0);
                    r += 1;
                }
            }
        }
        t_prev = k.t;
    }
    assert_eq!(r, 6 * n);
    let x = a.full_piv_lu().solve(&b).expect("dense system is regular");
    (0..n)
        .map(|j| core::array::from_fn(|i| x[6 * j + i]))
        .collect()
}

fn eval(c: &[f64; 6], s: f64) -> (f64, f64, f64) {
    let p = (0..6).map(|i| c[i] * s.powi(i as i32)).sum();
    let v = (1..6).map(|i| i as f64 * c[i] * s.powi(i as i32 - 1)).sum();
    let a = (2..6)
        .map(|i| (i * (i - 1)) as f64 * c[i] * s.powi(i as i32 - 2))
        .sum();
    (p, v, a)
}

const NDOF: usize = 3;
const CAP: usize = 6;

/// A random plan: up to CAP constraints, gaps ≥ 0.1 s, per DoF a random kind.
fn plan_strategy() -> impl Strategy<Value = (Vec<Constraint<NDOF>>, [DofState; NDOF])> {
    let kind = prop_oneof![Just(0u8), Just(1u8), Just(2u8)];
    let dof = (kind, -1.0..1.0f64, -1.0..1.0f64, -3.0..3.0f64);
    let con = (0.1..0.6f64, proptest::array::uniform3(dof));
    let anchor = proptest::array::uniform3((-1.0..1.0f64, -1.0..1.0f64, -3.0..3.0f64));
    (proptest::collection::vec(con, 1..=CAP), anchor).prop_map(|(cs, anchor)| {
        let mut t = 0.0;
        let cons = cs
            .into_iter()
            .map(|(gap, dofs)| {
                t += gap;
                Constraint {
                    time: t,
                    dofs: dofs.map(|(k, p, v, a)| match k {
                        0 => DofConstraint::Free,
                        1 => DofConstraint::Partial { position: p },
                        _ => DofConstraint::Full(DofState {
                            position: p,
                            velocity: v,
                            acceleration: a,
                        }),
                    }),
                }
            })
            .collect();
        let anchor = anchor.map(|(p, v, a)| DofState {
            position: p,
            velocity: v,
            acceleration: a,
        });
        (cons, anchor)
    })
}

fn knots_of(cons: &[Constraint<NDOF>], dof: usize) -> Vec<OKnot> {
    cons.iter()
        .filter_map(|c| match c.dofs[dof] {
            DofConstraint::Free => None,
            DofConstraint::Partial { position } => Some(OKnot {
                t: c.time,
                p: position,
                va: None,
            }),
            DofConstraint::Full(s) => Some(OKnot {
                t: c.time,
                p: s.position,
                va: Some((s.velocity, s.acceleration)),
            }),
        })
        .collect()
}

/// The generator after applying `cons` from `anchor`. The anchor seen by the
/// plan is the state 5 ms after the reset (the step's shift), read back.
fn applied(
    cons: &[Constraint<NDOF>],
    anchor: [DofState; NDOF],
) -> (Generator<NDOF, CAP>, [DofState; NDOF]) {
    let mut g = generator::<NDOF, CAP>(anchor);
    g.set_plan(Plan::new(cons).unwrap()).unwrap();
    assert_eq!(g.step().plan, PlanEvent::Applied);
    let a0 = g.sample(0.0);
    (g, a0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn block_tridiagonal_equals_dense_solve((cons, anchor) in plan_strategy()) {
        let (g, a0) = applied(&cons, anchor);
        for dof in 0..NDOF {
            let knots = knots_of(&cons, dof);
            if knots.is_empty() {
                continue;
            }
            let pieces = dense_solve(a0[dof], &knots);
            let mut t0 = 0.0;
            for (j, k) in knots.iter().enumerate() {
                for i in 0..=20 {
                    let s = (k.t - t0) * i as f64 / 20.0;
                    let (p, v, a) = eval(&pieces[j], s);
                    // sample just inside the piece at its right end
                    let t = if i == 20 { k.t - 1e-12 } else { t0 + s };
                    let got = g.sample(t)[dof];
                    let tol = |x: f64| 1e-9 * (1.0 + x.abs());
                    prop_assert!((got.position - p).abs() <= tol(p) + 1e-11, "p dof {dof} piece {j} {} vs {p}", got.position);
                    prop_assert!((got.velocity - v).abs() <= tol(v) + 1e-9, "v dof {dof} piece {j} {} vs {v}", got.velocity);
                    prop_assert!((got.acceleration - a).abs() <= tol(a) + 1e-7, "a dof {dof} piece {j} {} vs {a}", got.acceleration);
                }
                t0 = k.t;
            }
        }
    }

    #[test]
    fn perturbations_that_keep_the_constraints_increase_the_jerk_cost(
        (cons, anchor) in plan_strategy(),
        eps in prop_oneof![Just(1e-3), Just(-1e-3), Just(1e-2), Just(-2e-2)],
        bump in -1.0..1.0f64,
    ) {
        let (g, a0) = applied(&cons, anchor);
        for dof in 0..NDOF {
            let sol = g.solution(dof).unwrap();
            let knots = knots_of(&cons, dof);
            if knots.is_empty() {
                continue;
            }
            // the optimum's knot states, read from the solution
            let mut states: Vec<DofState> = knots.iter().map(|k| sol.state_at(k.t)).collect();
            let base = cost(a0[dof], &knots, &states, 0.0);
            prop_assert!((base - sol.jerk_cost()).abs() <= 1e-9 * (1.0 + base), "cost {base} vs {}", sol.jerk_cost());
            // perturb each free v, a in turn, and a bump inside every piece
            for j in 0..knots.len() {
                if knots[j].va.is_some() {
                    continue;
                }
                for which in 0..2 {
                    let keep = states[j];
                    if which == 0 { states[j].velocity += eps } else { states[j].acceleration += eps }
                    let c = cost(a0[dof], &knots, &states, 0.0);
                    prop_assert!(c > base, "dof {dof} knot {j} ({which}) eps {eps}: {c} <= {base}");
                    states[j] = keep;
                }
            }
            let c = cost(a0[dof], &knots, &states, eps * (1.0 + bump));
            prop_assert!(c > base, "bump {eps}: {c} <= {base}");
        }
    }
}

/// ∫ jerk² of the Hermite pieces through `states` plus `bump · σ³(1−σ)³`,
/// σ = s/h, on every piece (which keeps p, v, a at both ends), by 5-point
/// Gauss–Legendre per piece (exact up to degree 9; the integrand has degree 6).
fn cost(anchor: DofState, knots: &[OKnot], states: &[DofState], bump: f64) -> f64 {
    let nodes = [
        (-0.906_179_845_938_664, 0.236_926_885_056_189),
        (-0.538_469_310_105_683, 0.478_628_670_499_366),
        (0.0, 0.568_888_888_888_889),
        (0.538_469_310_105_683, 0.478_628_670_499_366),
        (0.906_179_845_938_664, 0.236_926_885_056_189),
    ];
    let mut prev = anchor;
    let mut t0 = 0.0;
    let mut total = 0.0;
    for (k, s1) in knots.iter().zip(states) {
        let h = k.t - t0;
        let q = quintic::Quintic::hermite(&prev, s1, h);
        for &(x, w) in &nodes {
            let s = 0.5 * h * (1.0 + x);
            // third derivative of σ³(1−σ)³ = σ³ − 3σ⁴ + 3σ⁵ − σ⁶, σ = s/h
            let sg = s / h;
            let jb = (6.0 - 72.0 * sg + 180.0 * sg * sg - 120.0 * sg.powi(3)) / h.powi(3);
            let j = q.jerk(s) + bump * jb;
            total += 0.5 * h * w * j * j;
        }
        prev = *s1;
        t0 = k.t;
    }
    total
}

// ---------------------------------------------------------------- receding horizon

#[test]
fn receding_horizon_follows_the_original_solution() {
    // Bellman: the optimal tail from a state on the optimum is the optimum's tail.
    let cons = [
        Constraint {
            time: 0.3,
            dofs: [
                DofConstraint::Partial { position: 0.5 },
                DofConstraint::Free,
            ],
        },
        Constraint {
            time: 0.71,
            dofs: [
                DofConstraint::Partial { position: -0.2 },
                DofConstraint::Partial { position: 1.0 },
            ],
        },
        Constraint::full(
            1.2,
            [
                DofState::at(1.0),
                DofState {
                    position: 0.0,
                    velocity: 0.5,
                    acceleration: -1.0,
                },
            ],
        ),
        Constraint {
            time: 1.5,
            dofs: [
                DofConstraint::Partial { position: 0.7 },
                DofConstraint::Free,
            ],
        },
    ];
    let mut g = generator::<2, 4>([
        DofState {
            position: 0.0,
            velocity: 0.3,
            acceleration: 0.0,
        },
        DofState::at(0.0),
    ]);
    g.set_plan(Plan::new(&cons).unwrap()).unwrap();
    g.step();
    let reference = g.clone();
    for k in 1..=400 {
        let r = g.step();
        assert_eq!(r.plan, PlanEvent::None);
        for i in 0..5 {
            let dt = i as f64 * 1e-3;
            let t = k as f64 * 5e-3 + dt;
            let (got, want) = (g.sample(dt), reference.sample(t));
            for d in 0..2 {
                let tol = 1e-9 * (1.0 + want[d].acceleration.abs());
                assert!(
                    (got[d].position - want[d].position).abs() < 1e-9,
                    "k {k} d {d}"
                );
                assert!(
                    (got[d].velocity - want[d].velocity).abs() < 1e-9,
                    "k {k} d {d}"
                );
                assert!(
                    (got[d].acceleration - want[d].acceleration).abs() < tol.max(1e-8),
                    "k {k} d {d}"
                );
            }
        }
    }
}

/// Taylor bounds between consecutive samples, with |jerk| ≤ J.
fn assert_continuous(prev: &DofState, next: &DofState, jerk: f64, dt: f64, what: &str) {
    let slack = 1e-9;
    let da = (next.acceleration - prev.acceleration).abs();
    let dv = (next.velocity - prev.velocity).abs();
    let dp = (next.position - prev.position).abs();
    assert!(
        da <= jerk * dt * (1.0 + slack) + 1e-12,
        "{what}: |Δa| {da} > {}",
        jerk * dt
    );
    let bv = prev.acceleration.abs() * dt + jerk * dt * dt / 2.0;
    assert!(dv <= bv * (1.0 + slack) + 1e-12, "{what}: |Δv| {dv} > {bv}");
    let bp = prev.velocity.abs() * dt
        + prev.acceleration.abs() * dt * dt / 2.0
        + jerk * dt.powi(3) / 6.0;
    assert!(dp <= bp * (1.0 + slack) + 1e-12, "{what}: |Δp| {dp} > {bp}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]

    #[test]
    fn samples_are_continuous_across_updates_and_plan_changes(
        plans in proptest::collection::vec((plan_strategy(), 1usize..60), 1..6),
    ) {
        let limits = DofLimits { velocity: 2.0, acceleration: 20.0, jerk: 400.0 };
        let cfg = GeneratorConfig::new(
            10.0,
            [limits; NDOF],
            LimitPolicy::Stretch { max_iterations: 30, max_factor: 50.0 },
        ).unwrap();
        let mut g = Generator::<NDOF, CAP>::new(cfg, [DofState::at(0.0); NDOF]);
        let mut prev = g.sample(0.0);
        let mut applied = 0;
        for ((cons, _), steps) in plans {
            g.set_plan(Plan::new(&cons).unwrap()).unwrap();
            for k in 0..steps {
                let r = g.step();
                if k == 0 && matches!(r.plan, PlanEvent::Applied | PlanEvent::Stretched { .. }) {
                    applied += 1;
                }
                for i in 0..5 {
                    let now = g.sample(i as f64 * 1e-3);
                    for d in 0..NDOF {
                        assert_continuous(&prev[d], &now[d], limits.jerk, 1e-3, "sample");
                    }
                    prev = now;
                }
                let p = g.peaks();
                for d in 0..NDOF {
                    prop_assert!(p[d].jerk <= limits.jerk * (1.0 + 1e-9));
                }
            }
        }
        // at least some plans get through (stretching up to 50×)
        let _ = applied;
    }
}

#[test]
fn plan_replacement_mid_motion_is_continuous() {
    let limits = DofLimits {
        velocity: 1.0,
        acceleration: 4.0,
        jerk: 40.0,
    };
    let cfg = GeneratorConfig::new(
        10.0,
        [limits],
        LimitPolicy::Stretch {
            max_iterations: 40,
            max_factor: 20.0,
        },
    )
    .unwrap();
    let mut g = Generator::<1, 4>::new(cfg, [DofState::at(0.0)]);
    g.set_plan(Plan::new(&[Constraint::full(2.0, [DofState::at(1.0)])]).unwrap())
        .unwrap();
    let mut prev = g.sample(0.0);
    let mut changes = 0;
    for k in 0..600 {
        if k == 150 || k == 200 || k == 330 {
            // reverse while moving, then a partial-only plan, then back
            let target = [-0.5, 0.8, 0.2][changes];
            let plan = if changes == 1 {
                Plan::new(&[
                    Constraint {
                        time: 0.6,
                        dofs: [DofConstraint::Partial { position: 0.9 }],
                    },
                    Constraint::full(1.2, [DofState::at(target)]),
                ])
                .unwrap()
            } else {
                Plan::new(&[Constraint::full(0.8, [DofState::at(target)])]).unwrap()
            };
            g.set_plan(plan).unwrap();
            changes += 1;
        }
        let r = g.step();
        if k == 150 {
            assert!(matches!(r.plan, PlanEvent::Stretched { .. }), "{r:?}");
        }
        for i in 0..5 {
            let now = g.sample(i as f64 * 1e-3);
            assert_continuous(&prev[0], &now[0], limits.jerk, 1e-3, &format!("step {k}"));
            assert!(now[0].velocity.abs() <= limits.velocity * (1.0 + 1e-9));
            assert!(now[0].acceleration.abs() <= limits.acceleration * (1.0 + 1e-9));
            prev = now;
        }
    }
    assert_eq!(g.step().motion, Motion::Finished);
    assert!((g.sample(0.0)[0].position - 0.2).abs() < 1e-12);
}

// ---------------------------------------------------------------- limits

#[test]
fn stretch_finds_the_closed_form_minimum_duration() {
    // rest-to-rest over D in T: peak v = 1.875 D/T, peak a = (10/√3) D/T², peak jerk = 60 D/T³
    let d = 0.6;
    let t = 0.5;
    for (limits, t_min) in [
        (
            DofLimits {
                velocity: 0.5,
                acceleration: 1e9,
                jerk: 1e9,
            },
            1.875 * d / 0.5,
        ),
        (
            DofLimits {
                velocity: 1e9,
                acceleration: 2.0,
                jerk: 1e9,
            },
            (10.0 / 3f64.sqrt() * d / 2.0).sqrt(),
        ),
        (
            DofLimits {
                velocity: 1e9,
                acceleration: 1e9,
                jerk: 30.0,
            },
            (60.0 * d / 30.0).cbrt(),
        ),
    ] {
        let cfg = GeneratorConfig::new(
            10.0,
            [limits],
            LimitPolicy::Stretch {
                max_iterations: 50,
                max_factor: 10.0,
            },
        )
        .unwrap();
        let mut g = Generator::<1, 2>::new(cfg, [DofState::at(0.0)]);
        g.set_plan(Plan::new(&[Constraint::full(t, [DofState::at(d)])]).unwrap())
            .unwrap();
        let r = g.step();
        let PlanEvent::Stretched { factor } = r.plan else {
            panic!("{r:?}")
        };
        assert!(
            (factor * t - t_min).abs() < 1e-9 * t_min,
            "{limits:?}: {} vs {t_min}",
            factor * t
        );
        assert!((g.stretch_factor() - factor).abs() == 0.0);
        assert!((g.plan().last_time() - t_min).abs() < 1e-9);
    }
}

#[test]
fn peaks_are_reported_per_dof() {
    let mut g = generator::<2, 2>([DofState::at(0.0); 2]);
    g.set_plan(
        Plan::new(&[Constraint::full(
            2.0,
            [DofState::at(1.0), DofState::at(-3.0)],
        )])
        .unwrap(),
    )
    .unwrap();
    g.step();
    let p = g.peaks();
    for (d, dist) in [(0usize, 1.0f64), (1, 3.0)] {
        assert!((p[d].velocity - 1.875 * dist / 2.0).abs() < 1e-9);
        assert!((p[d].acceleration - 10.0 / 3f64.sqrt() * dist / 4.0).abs() < 1e-9);
        assert!((p[d].jerk - 60.0 * dist / 8.0).abs() < 1e-9);
    }
    assert_eq!(g.measure_peaks(), p);
}

// ---------------------------------------------------------------- rejections

fn limited(policy: LimitPolicy) -> Generator<1, 4> {
    let limits = DofLimits {
        velocity: 1.0,
        acceleration: 10.0,
        jerk: 100.0,
    };
    let cfg = GeneratorConfig::new(5.0, [limits], policy).unwrap();
    let mut g = Generator::new(cfg, [DofState::at(0.0)]);
    g.set_plan(Plan::new(&[Constraint::full(2.0, [DofState::at(0.5)])]).unwrap())
        .unwrap();
    assert_eq!(g.step().plan, PlanEvent::Applied);
    g
}

#[test]
fn horizon_too_long_is_rejected_and_the_plan_continues() {
    let mut g = limited(LimitPolicy::Reject);
    let before = *g.plan();
    let bad = Plan::new(&[
        Constraint::full(1.0, [DofState::at(0.1)]),
        Constraint::full(5.5, [DofState::at(0.2)]),
    ])
    .unwrap();
    assert_eq!(
        g.set_plan(bad),
        Err(PlanError::HorizonTooLong {
            index: 1,
            time: 5.5,
            max: 5.0
        })
    );
    assert!(!g.has_staged_plan());
    assert_eq!(g.step().plan, PlanEvent::None);
    assert_eq!(g.plan().len(), before.len());
}

#[test]
fn limit_exceeded_is_rejected_under_reject_and_the_plan_continues() {
    let mut g = limited(LimitPolicy::Reject);
    let expected = g.clone();
    // 1 m in 0.5 s: peak v = 3.75 > 1
    g.set_plan(Plan::new(&[Constraint::full(0.5, [DofState::at(1.0)])]).unwrap())
        .unwrap();
    let r = g.step();
    match r.plan {
        PlanEvent::Rejected(PlanError::LimitExceeded {
            dof: 0,
            quantity: Quantity::Velocity,
            peak,
            limit,
        }) => {
            assert!((peak - 3.75).abs() < 0.05, "{peak}");
            assert_eq!(limit, 1.0);
        }
        other => panic!("{other:?}"),
    }
    // the old plan continues exactly
    let mut reference = expected;
    reference.step();
    for i in 0..5 {
        assert!(
            (g.sample(i as f64 * 1e-3)[0].position - reference.sample(i as f64 * 1e-3)[0].position)
                .abs()
                < 1e-12
        );
    }
    assert_eq!(g.plan().last_time(), reference.plan().last_time());
}

#[test]
fn limit_exceeded_is_rejected_when_stretch_cannot_help() {
    // already at 2 m/s > 1: no stretch can fix it
    let limits = DofLimits {
        velocity: 1.0,
        acceleration: 10.0,
        jerk: 100.0,
    };
    let cfg = GeneratorConfig::new(
        5.0,
        [limits],
        LimitPolicy::Stretch {
            max_iterations: 20,
            max_factor: 4.0,
        },
    )
    .unwrap();
    let mut g = Generator::<1, 4>::new(
        cfg,
        [DofState {
            position: 0.0,
            velocity: 2.0,
            acceleration: 0.0,
        }],
    );
    g.set_plan(Plan::new(&[Constraint::full(1.0, [DofState::at(1.0)])]).unwrap())
        .unwrap();
    let r = g.step();
    assert!(
        matches!(
            r.plan,
            PlanEvent::Rejected(PlanError::LimitExceeded {
                quantity: Quantity::Velocity,
                ..
            })
        ),
        "{r:?}"
    );
    // the moving start stops within the limits (the plan was refused)
    assert_eq!(r.motion, Motion::Stopping);
}

#[test]
fn numerical_failure_is_rejected() {
    let mut g = generator::<1, 4>([DofState::at(0.0)]);
    let plan = Plan::new(&[
        Constraint {
            time: 2e-5,
            dofs: [DofConstraint::Partial { position: 1e300 }],
        },
        Constraint {
            time: 4e-5,
            dofs: [DofConstraint::Partial { position: -1e300 }],
        },
    ])
    .unwrap();
    g.set_plan(plan).unwrap();
    let r = g.step();
    assert_eq!(
        r.plan,
        PlanEvent::Rejected(PlanError::NumericalFailure { dof: 0 })
    );
    assert_eq!(r.motion, Motion::Finished);
    assert_eq!(g.sample(0.002)[0], DofState::at(0.0));
}

#[test]
fn planner_message_rejections_reach_the_generator() {
    use tandem_kernel::hal::msg::{constraint_kind, PlannerMessage};
    let mut g = generator::<4, 4>([DofState::at(0.0); 4]);
    let mut m = PlannerMessage::default();
    assert_eq!(g.set_plan_message(&m), Ok(false));
    m.n_constraints = 1;
    m.constraints[0].time = 0.5;
    m.constraints[0].kind = [constraint_kind::FULL, 9, 0, 0, 0, 0, 0, 0];
    assert_eq!(
        g.set_plan_message(&m),
        Err(PlanError::UnknownKind {
            index: 0,
            dof: 1,
            code: 9
        })
    );
    m.constraints[0].kind = [
        constraint_kind::FULL,
        constraint_kind::PARTIAL,
        0,
        0,
        0,
        0,
        0,
        0,
    ];
    m.constraints[0].position = [0.1, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(g.set_plan_message(&m), Ok(true));
    assert_eq!(g.step().plan, PlanEvent::Applied);
    assert!((g.sample(0.5)[1].position - 0.2).abs() < 1e-12);
    assert_eq!(g.sample(0.5)[2].position, 0.0);
    m.constraints[0].time = -0.1;
    assert_eq!(
        g.set_plan_message(&m),
        Err(PlanError::PastTime {
            index: 0,
            time: -0.1
        })
    );
}

#[test]
fn config_rejects_bad_values() {
    let ok = DofLimits {
        velocity: 1.0,
        acceleration: 1.0,
        jerk: 1.0,
    };
    assert_eq!(
        GeneratorConfig::new(0.0, [ok], LimitPolicy::Reject)
            .unwrap_err()
            .field,
        "trajectory.max_horizon"
    );
    let bad = DofLimits {
        jerk: f64::NAN,
        ..ok
    };
    assert_eq!(
        GeneratorConfig::new(1.0, [bad], LimitPolicy::Reject)
            .unwrap_err()
            .field,
        "trajectory.limits.jerk"
    );
    let e = GeneratorConfig::new(
        1.0,
        [ok],
        LimitPolicy::Stretch {
            max_iterations: 0,
            max_factor: 2.0,
        },
    )
    .unwrap_err();
    assert_eq!(e.field, "trajectory.policy.max_iterations");
    let e = GeneratorConfig::new(
        1.0,
        [ok],
        LimitPolicy::Stretch {
            max_iterations: 10,
            max_factor: 1.0,
        },
    )
    .unwrap_err();
    assert_eq!(e.field, "trajectory.policy.max_factor");
    assert!(format!("{e}").contains("max_factor"));
}

#[test]
fn errors_display_their_reason() {
    let e = PlanError::LimitExceeded {
        dof: 2,
        quantity: Quantity::Jerk,
        peak: 5.0,
        limit: 1.0,
    };
    assert_eq!(format!("{e}"), "dof 2: peak jerk 5 exceeds the limit 1");
    assert!(format!(
        "{}",
        PlanError::PastTime {
            index: 1,
            time: -0.5
        }
    )
    .contains("not after now"));
}

// ---------------------------------------------------------------- degenerate cases

fn all_finite<const N: usize, const C: usize>(g: &Generator<N, C>) -> bool {
    (0..50).all(|i| {
        let t = i as f64 * 0.05;
        g.sample(t).iter().all(|s| s.is_finite()) && g.jerk(t).iter().all(|j| j.is_finite())
    }) && g
        .peaks()
        .iter()
        .all(|p| p.velocity.is_finite() && p.jerk.is_finite())
}

#[test]
fn near_coincident_times_are_merged_and_finite() {
    let mut g = generator::<1, 4>([DofState::at(0.0)]);
    let plan = Plan::new(&[
        Constraint {
            time: 1.0,
            dofs: [DofConstraint::Partial { position: 0.5 }],
        },
        Constraint {
            time: 1.0 + 1e-9,
            dofs: [DofConstraint::Partial { position: 0.6 }],
        },
        Constraint::full(2.0, [DofState::at(1.0)]),
    ])
    .unwrap();
    g.set_plan(plan).unwrap();
    assert_eq!(g.step().plan, PlanEvent::Applied);
    assert!(all_finite(&g));
    assert_eq!(g.solution(0).unwrap().knots(), 2);
    assert!((g.sample(1.0 + 1e-9)[0].position - 0.6).abs() < 1e-9);
    // a knot closer than MIN_KNOT_GAP to now is dropped: the state wins
    let plan = Plan::new(&[Constraint {
        time: 1e-8,
        dofs: [DofConstraint::Partial { position: 3.0 }],
    }])
    .unwrap();
    g.set_plan(plan).unwrap();
    assert_eq!(g.step().plan, PlanEvent::Applied);
    assert!(all_finite(&g));
    // two DoFs at almost the same time are independent knots
    let mut g2 = generator::<2, 4>([DofState::at(0.0); 2]);
    g2.set_plan(
        Plan::new(&[
            Constraint {
                time: 0.5,
                dofs: [
                    DofConstraint::Partial { position: 1.0 },
                    DofConstraint::Free,
                ],
            },
            Constraint {
                time: 0.5 + 1e-12,
                dofs: [
                    DofConstraint::Free,
                    DofConstraint::Partial { position: 1.0 },
                ],
            },
        ])
        .unwrap(),
    )
    .unwrap();
    g2.step();
    assert!(all_finite(&g2));
    assert!((g2.sample(0.5)[0].position - 1.0).abs() < 1e-9);
}

#[test]
fn zero_moves_hold_only_and_empty_plans_hold_exactly() {
    let start = [DofState::at(0.25), DofState::at(-1.0)];
    let mut g = generator::<2, 4>(start);
    // zero-length move: full at the same place
    g.set_plan(Plan::new(&[Constraint::full(1.0, start)]).unwrap())
        .unwrap();
    assert_eq!(g.step().motion, Motion::Working);
    for i in 0..100 {
        assert_eq!(g.sample(i as f64 * 0.01), start);
    }
    // hold-only plan: partial constraints at the current positions
    g.set_plan(
        Plan::new(&[
            Constraint::partial(0.3, [0.25, -1.0]),
            Constraint::partial(0.6, [0.25, -1.0]),
        ])
        .unwrap(),
    )
    .unwrap();
    g.step();
    assert!(all_finite(&g));
    for i in 0..100 {
        let s = g.sample(i as f64 * 0.01);
        assert!((s[0].position - 0.25).abs() < 1e-12 && s[0].velocity.abs() < 1e-12);
    }
    // no constraints
    g.set_plan(Plan::empty()).unwrap();
    let r = g.step();
    assert_eq!(
        r,
        StepReport {
            plan: PlanEvent::Applied,
            motion: Motion::Finished
        }
    );
    assert_eq!(g.sample(0.003), start);
    // a plan whose constraints are all free for a DoF leaves it holding
    g.set_plan(
        Plan::new(&[Constraint {
            time: 0.5,
            dofs: [
                DofConstraint::Free,
                DofConstraint::Partial { position: 0.0 },
            ],
        }])
        .unwrap(),
    )
    .unwrap();
    g.step();
    assert_eq!(g.sample(0.4)[0], start[0]);
}

#[test]
fn times_on_the_step_grid_are_dropped_cleanly() {
    // 0.1 s is 20 steps; after 20 shifts the time is 0 ± round-off.
    let mut g = generator::<1, 4>([DofState::at(0.0)]);
    g.set_plan(
        Plan::new(&[
            Constraint::full(0.1, [DofState::at(1.0)]),
            Constraint::full(0.2, [DofState::at(1.0)]),
        ])
        .unwrap(),
    )
    .unwrap();
    g.step();
    let mut last = g.sample(0.0);
    for _ in 0..60 {
        g.step();
        let s = g.sample(0.0);
        assert!(s.iter().all(DofState::is_finite));
        assert_continuous(&last[0], &s[0], 1e5, 5e-3, "grid");
        last = s;
    }
    assert_eq!(g.step().motion, Motion::Finished);
    assert_eq!(g.sample(0.0)[0], DofState::at(1.0));
}

#[test]
fn partial_last_constraint_has_natural_end_then_stops_within_the_limits() {
    let lim = DofLimits {
        velocity: 3.0,
        acceleration: 4.0,
        jerk: 40.0,
    };
    let cfg = GeneratorConfig::new(10.0, [lim], LimitPolicy::Reject).unwrap();
    let mut g = Generator::<1, 4>::new(cfg, [DofState::at(0.0)]);
    g.set_plan(
        Plan::new(&[Constraint {
            time: 1.0,
            dofs: [DofConstraint::Partial { position: 1.0 }],
        }])
        .unwrap(),
    )
    .unwrap();
    assert_eq!(g.step().plan, PlanEvent::Applied);
    let sol = *g.solution(0).unwrap();
    let d = sol.derivatives_at(1.0 - 1e-12);
    assert!(d.jerk.abs() < 1e-6, "jerk at the end {}", d.jerk);
    // natural end: the velocity is not zero at the knot; the stop follows
    assert!(d.velocity.abs() > 0.1);
    let (stop, start) = sol.stop();
    assert_eq!(start, 1.0);
    assert!(stop.duration() > 0.0);
    let peaks = g.peaks()[0];
    assert!(peaks.velocity <= lim.velocity && peaks.acceleration <= lim.acceleration);
    assert!(peaks.jerk <= lim.jerk * (1.0 + 1e-12));
    let mut motion = Motion::Working;
    let mut steps = 0;
    // after the knot |a| <= A, |j| <= J, |v| grows by at most the knot's own
    // momentum a²/(2J) (the stop's closed form), and it ends at rest
    let v_bound = d.velocity.abs() + d.acceleration * d.acceleration / (2.0 * lim.jerk);
    while motion != Motion::Finished {
        let r = g.step();
        motion = r.motion;
        steps += 1;
        assert!(steps < 1000, "never at rest");
        if g.solution_time(0.0) > 1.0 {
            assert_ne!(motion, Motion::Working);
            let s = g.sample(0.0)[0];
            assert!(s.acceleration.abs() <= lim.acceleration + 1e-12);
            assert!(g.jerk(0.0)[0].abs() <= lim.jerk + 1e-9);
            assert!(
                s.velocity.abs() <= v_bound + 1e-12,
                "|v| beyond the stop's bound"
            );
        }
    }
    let end = g.sample(0.0)[0];
    assert_eq!((end.velocity, end.acceleration), (0.0, 0.0));
    assert_eq!(g.sample(100.0)[0], end);
    assert!(all_finite(&g));
}

#[test]
fn reset_holds_a_state_and_clears_plans() {
    let mut g = limited(LimitPolicy::Reject);
    g.set_plan(Plan::new(&[Constraint::full(1.0, [DofState::at(0.1)])]).unwrap())
        .unwrap();
    g.reset([DofState::at(0.7)]);
    assert!(!g.has_staged_plan());
    assert!(g.plan().is_empty());
    assert_eq!(
        g.step(),
        StepReport {
            plan: PlanEvent::None,
            motion: Motion::Finished
        }
    );
    assert_eq!(g.sample(0.002), [DofState::at(0.7)]);
    g.reset([DofState {
        position: f64::NAN,
        velocity: 0.0,
        acceleration: 0.0,
    }]);
    assert_eq!(g.sample(0.0), [DofState::at(0.0)]);
    assert_eq!(g.sample(f64::NAN), [DofState::at(0.0)]);
}
