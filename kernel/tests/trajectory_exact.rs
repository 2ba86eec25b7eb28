//! The receding-horizon generator against the exact oracle
//! (`support/exact_oracle.rs`: the dense optimality system in rational
//! arithmetic): from random moving initial states (non-zero v, a), for 1–4
//! DoFs and 1 to capacity knots, at random times that include 1 µs–1 ms
//! after the 5 ms re-solve instants, full and partial, every 1 kHz sample
//! up to each DoF's last knot is within 1e-9 m, 1e-8 m/s, 1e-7 m/s² (plus
//! 1e-10 of the DoF's own peak |x|, |v|, |a|: f64's precision for the
//! 1e3 m/s and 1e4 m/s² that random plans reach) of the exact optimum from
//! the initial state — and the t = 0 sample is the initial state itself.
// Test code: unwraps, indexing and panics are fine here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

#[path = "support/exact_oracle.rs"]
mod exact_oracle;

use proptest::prelude::*;
use tandem_kernel::trajectory::*;
use tandem_kernel::{SLOW_DIVIDER, TICK_PERIOD_S};

const BIG: DofLimits = DofLimits {
    velocity: 1e12,
    acceleration: 1e12,
    jerk: 1e12,
};
/// The kernel's plan capacity.
const CAP: usize = tandem_hal::msg::MAX_PLAN_CONSTRAINTS;

const TOL_P: f64 = 1e-9;
const TOL_V: f64 = 1e-8;
const TOL_A: f64 = 1e-7;
/// Relative slack on top of the absolute tolerances.
const REL: f64 = 1e-10;

/// One DoF's part of a random constraint: 0 free, 1 partial, 2 full.
type Kinds = Vec<u8>;

#[derive(Debug, Clone)]
struct Case {
    initial: Vec<(f64, f64, f64)>,
    times: Vec<f64>,
    kinds: Vec<Kinds>,
    values: Vec<Vec<(f64, f64, f64)>>,
}

/// Knot times: each on a 5 ms re-solve instant plus 1 µs–1 ms, or
/// anywhere; strictly increasing with gaps ≥ 15 ms.
fn times_strategy(n: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(
        (
            1u32..60,
            prop_oneof![
                // 1 µs … 1 ms after a re-solve instant (log-uniform)
                (-6.0f64..-3.0).prop_map(|e| 10f64.powf(e)),
                // anywhere in the 5 ms period
                (1e-6f64..4.999e-3),
            ],
        ),
        n,
    )
    .prop_map(|steps| {
        let mut t = 0.0;
        let mut out = Vec::new();
        for (k, off) in steps {
            let base = (t / 5e-3f64).floor() * 5e-3 + f64::from(k) * 5e-3;
            let next = base + off;
            // at least 15 ms after the previous knot (a plausible plan: ±1 m
            // between knots a fraction of a millisecond apart asks for
            // 1e3 m/s), keeping the offset from the 5 ms grid
            let next = if next - t < 0.015 { next + 0.015 } else { next };
            out.push(next);
            t = next;
        }
        out
    })
}

fn case_strategy(dofs: usize) -> impl Strategy<Value = Case> {
    (1..=CAP).prop_flat_map(move |n| {
        (
            prop::collection::vec((-1.0f64..1.0, -0.8f64..0.8, -3.0f64..3.0), dofs),
            times_strategy(n),
            prop::collection::vec(prop::collection::vec(0u8..3, dofs), n),
            prop::collection::vec(
                prop::collection::vec((-1.0f64..1.0, -0.5f64..0.5, -2.0f64..2.0), dofs),
                n,
            ),
        )
            .prop_map(|(initial, times, kinds, values)| Case {
                initial,
                times,
                kinds,
                values,
            })
    })
}

fn plan_of<const N: usize>(case: &Case) -> Plan<N, CAP> {
    let cons: Vec<Constraint<N>> = case
        .times
        .iter()
        .enumerate()
        .map(|(k, &t)| {
            let mut c = Constraint::free(t);
            for d in 0..N {
                let (p, v, a) = case.values[k][d];
                c.dofs[d] = match case.kinds[k][d] {
                    0 => DofConstraint::Free,
                    1 => DofConstraint::Partial { position: p },
                    _ => DofConstraint::Full(DofState {
                        position: p,
                        velocity: v,
                        acceleration: a,
                    }),
                };
            }
            c
        })
        .collect();
    Plan::new(&cons).unwrap()
}

fn oracle_knots(case: &Case, dof: usize) -> Vec<exact_oracle::Knot> {
    case.times
        .iter()
        .enumerate()
        .filter_map(|(k, &t)| {
            let (p, v, a) = case.values[k][dof];
            match case.kinds[k][dof] {
                0 => None,
                1 => Some(exact_oracle::Knot { t, p, va: None }),
                _ => Some(exact_oracle::Knot {
                    t,
                    p,
                    va: Some((v, a)),
                }),
            }
        })
        .collect()
}

/// Run the generator as the kernel and the replay do — start exactly at
/// the initial state with the plan applied at t = 0, a step every 5 ticks,
/// a sample every tick — and compare with the oracle. Returns the worst
/// errors (position, velocity, acceleration).
fn check<const N: usize>(case: &Case) -> Result<(f64, f64, f64), TestCaseError> {
    let initial: [DofState; N] = core::array::from_fn(|d| {
        let (p, v, a) = case.initial[d];
        DofState {
            position: p,
            velocity: v,
            acceleration: a,
        }
    });
    let cfg = GeneratorConfig::new(1e3, [BIG; N], LimitPolicy::Reject).unwrap();
    let mut g = Generator::<N, CAP>::new(cfg, initial);
    let event = g.apply_at(plan_of::<N>(case), 0.0);
    prop_assert_eq!(event, PlanEvent::Applied);
    prop_assert_eq!(
        g.sample(0.0),
        initial,
        "the t = 0 sample is the initial state"
    );
    let oracles: Vec<_> = (0..N)
        .map(|d| {
            let (p, v, a) = case.initial[d];
            exact_oracle::solve(p, v, a, &oracle_knots(case, d))
        })
        .collect();
    let end = oracles.iter().map(|o| o.end()).fold(0.0, f64::max);
    let ticks = (end / TICK_PERIOD_S).ceil() as u64;
    // each DoF's scale: the peak |x|, |v|, |a| of its exact optimum
    let scale: Vec<(f64, f64, f64)> = oracles
        .iter()
        .map(|o| {
            (0..=ticks)
                .map(|k| k as f64 * TICK_PERIOD_S)
                .filter(|&t| t <= o.end() && o.end() > 0.0)
                .map(|t| o.at(t))
                .fold((0.0f64, 0.0f64, 0.0f64), |m, (p, v, a)| {
                    (m.0.max(p.abs()), m.1.max(v.abs()), m.2.max(a.abs()))
                })
        })
        .collect();
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    for tick in 0..=ticks {
        let phase = tick % u64::from(SLOW_DIVIDER);
        if phase == 0 && tick > 0 {
            g.step();
        }
        let t = tick as f64 * TICK_PERIOD_S;
        let s = g.sample(phase as f64 * TICK_PERIOD_S);
        for d in 0..N {
            if t > oracles[d].end() || oracles[d].end() == 0.0 {
                continue;
            }
            let (p, v, a) = oracles[d].at(t);
            let e = (
                (s[d].position - p).abs(),
                (s[d].velocity - v).abs(),
                (s[d].acceleration - a).abs(),
            );
            worst = (worst.0.max(e.0), worst.1.max(e.1), worst.2.max(e.2));
            // absolute tolerances, plus f64's relative precision on the
            // DoF's own scale for the huge values random plans reach
            // (|v| ~ 1e3 m/s, |a| ~ 1e4 m/s² between knots a fraction of a
            // millisecond apart)
            let (sp, sv, sa) = scale[d];
            prop_assert!(
                e.0 <= TOL_P + REL * sp && e.1 <= TOL_V + REL * sv && e.2 <= TOL_A + REL * sa,
                "DoF {d} at t = {t}: errors {e:?} (got {:?}, want {:?})",
                s[d],
                (p, v, a)
            );
        }
    }
    Ok(worst)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn one_dof_matches_the_exact_optimum(case in case_strategy(1)) {
        check::<1>(&case)?;
    }

    #[test]
    fn two_dofs_match_the_exact_optimum(case in case_strategy(2)) {
        check::<2>(&case)?;
    }

    #[test]
    fn three_dofs_match_the_exact_optimum(case in case_strategy(3)) {
        check::<3>(&case)?;
    }

    #[test]
    fn four_dofs_match_the_exact_optimum(case in case_strategy(4)) {
        check::<4>(&case)?;
    }
}

/// The two cases of the issue that found the defects: a moving start (the
/// t = 0 row was rolled 5 ms forward) and a knot 3 µs after a re-solve
/// instant (5.4e-8 m off).
#[test]
fn the_reported_cases_are_exact() {
    let moving = Case {
        initial: vec![(0.1, 0.5, -1.0)],
        times: vec![1.0],
        kinds: vec![vec![2]],
        values: vec![vec![(0.3, 0.0, 0.0)]],
    };
    let w = check::<1>(&moving).unwrap();
    assert!(w.0 < 1e-12, "{w:?}");
    let near = Case {
        initial: vec![(0.0, 0.0, 0.0)],
        times: vec![0.300003, 1.0],
        kinds: vec![vec![1], vec![1]],
        values: vec![vec![(0.2, 0.0, 0.0)], vec![(0.5, 0.0, 0.0)]],
    };
    let w = check::<1>(&near).unwrap();
    assert!(w.0 < 1e-11, "{w:?}");
}

/// Replacing the plan mid-motion is the same problem from the state the
/// generator had at that step: the oracle from that state agrees.
#[test]
fn a_plan_applied_mid_motion_is_the_exact_optimum_from_that_state() {
    let cfg = GeneratorConfig::new(100.0, [BIG; 1], LimitPolicy::Reject).unwrap();
    let mut g = Generator::<1, CAP>::new(
        cfg,
        [DofState {
            position: 0.0,
            velocity: 0.3,
            acceleration: 1.0,
        }],
    );
    g.apply_at(
        Plan::new(&[
            Constraint::partial(0.4, [0.2]),
            Constraint::full(1.0, [DofState::at(0.5)]),
        ])
        .unwrap(),
        0.0,
    );
    for _ in 0..37 {
        g.step();
    }
    let before = g.sample(0.005)[0];
    let h = 4e-6;
    let p1 = before.position + before.velocity * h + 0.5 * before.acceleration * h * h + 1e-12;
    let knots = [
        exact_oracle::Knot {
            t: h,
            p: p1,
            va: None,
        },
        exact_oracle::Knot {
            t: 0.35,
            p: -0.1,
            va: Some((0.0, 0.0)),
        },
    ];
    g.set_plan(
        Plan::new(&[
            Constraint::partial(knots[0].t, [knots[0].p]),
            Constraint::full(knots[1].t, [DofState::at(-0.1)]),
        ])
        .unwrap(),
    )
    .unwrap();
    assert_eq!(g.step().plan, PlanEvent::Applied);
    let anchor = g.sample(0.0)[0];
    assert_eq!(anchor, before, "the new plan starts where the old one was");
    let o = exact_oracle::solve(
        anchor.position,
        anchor.velocity,
        anchor.acceleration,
        &knots,
    );
    for tick in 0..=350u64 {
        let phase = tick % 5;
        if phase == 0 && tick > 0 {
            g.step();
        }
        let t = tick as f64 * 1e-3;
        let s = g.sample(phase as f64 * 1e-3)[0];
        let (p, v, a) = o.at(t);
        assert!(
            (s.position - p).abs() <= TOL_P,
            "t {t}: {} vs {p}",
            s.position
        );
        assert!(
            (s.velocity - v).abs() <= TOL_V,
            "t {t}: {} vs {v}",
            s.velocity
        );
        assert!(
            (s.acceleration - a).abs() <= TOL_A,
            "t {t}: {} vs {a}",
            s.acceleration
        );
    }
}
