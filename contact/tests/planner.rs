//! The A* contact-change planner (design §11): optimal against an
//! exhaustive uniform-cost search, every edge of every plan obeys every
//! rule of seed 002 §IV (stated independently in `support`), the heuristic
//! admissible and monotone on every edge, replanning, unreachable goals.

mod support;

use proptest::prelude::*;
use std::path::Path;
use support::{cost_to_goal, edge_obeys_rules, random_case};
use tandem_contact::planner::{
    Action, Goal, Hand, PlanError, Planner, PlannerConfig, Replanner, Rule, State,
};
use tandem_contact::Object;

fn shipped(name: &str) -> Object {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/objects")
        .join(name);
    Object::from_file(&p).expect("shipped object loads")
}

/// A* and Dijkstra agree on the optimal cost (or both find no plan) on 300
/// random objects, configurations and goals, and enough of them have a
/// plan for the comparison to mean something.
#[test]
fn astar_cost_equals_uniform_cost_search() {
    let (mut solved, mut unsolved, mut cases) = (0, 0, 0);
    for seed in 0..300 {
        let Some(c) = random_case(seed) else { continue };
        cases += 1;
        let a = c.planner.plan(c.start, &c.goal);
        let u = c.planner.plan_uniform_cost(c.start, &c.goal);
        match (&a, &u) {
            (Ok(a), Ok(u)) => {
                assert_eq!(a.cost_us, u.cost_us, "seed {seed}");
                let sum: u64 = a.actions.iter().map(|x| c.planner.action_cost(x)).sum();
                assert_eq!(
                    sum, a.cost_us,
                    "seed {seed}: the cost is the sum of the actions'"
                );
                assert!(a.expanded <= u.expanded, "seed {seed}: A* expanded more");
                solved += 1;
            }
            (Err(ea), Err(eu)) => {
                assert_eq!(ea, eu, "seed {seed}");
                unsolved += 1;
            }
            _ => panic!("seed {seed}: A* {a:?} vs uniform cost {u:?}"),
        }
    }
    assert!(cases >= 250, "{cases} cases with a valid start");
    assert!(
        solved >= 60,
        "only {solved} solvable cases ({unsolved} not)"
    );
    eprintln!("{cases} cases: {solved} solved, {unsolved} without a plan");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    /// Every successor along every plan obeys every rule; the plan starts
    /// at the start and ends at a goal angle.
    #[test]
    fn every_edge_of_every_plan_obeys_every_rule(seed in any::<u64>()) {
        let Some(c) = random_case(seed) else { return Ok(()) };
        let Ok(plan) = c.planner.plan(c.start, &c.goal) else { return Ok(()) };
        prop_assert_eq!(plan.states[0], c.start);
        prop_assert!(c.goal.angles.contains(&plan.states.last().unwrap().angle));
        prop_assert_eq!(plan.actions.len() + 1, plan.states.len());
        for w in plan.states.windows(2) {
            if let Err(e) = edge_obeys_rules(&c.planner, w[0], w[1]) {
                prop_assert!(false, "{:?} → {:?}: {}", w[0], w[1], e);
            }
        }
    }

    /// Every edge the planner generates from the reachable states obeys
    /// every rule, and the heuristic is monotone on it and admissible at
    /// every state (checked against the exact cost-to-goal).
    #[test]
    fn heuristic_admissible_and_monotone_on_every_edge(seed in any::<u64>()) {
        let Some(c) = random_case(seed) else { return Ok(()) };
        let p = &c.planner;
        let reach = p.reachable(c.start);
        let exact = cost_to_goal(p, c.start, &c.goal);
        for s in &reach {
            let h = p.heuristic(*s, &c.goal);
            if let Some(&d) = exact.get(s) {
                prop_assert!(h <= d, "{:?}: h {} > cost-to-goal {}", s, h, d);
            }
            if c.goal.angles.contains(&s.angle) {
                prop_assert_eq!(h, 0);
            }
            for (t, cost) in p.successors(*s) {
                if let Err(e) = edge_obeys_rules(p, *s, t) {
                    prop_assert!(false, "{:?} → {:?}: {}", s, t, e);
                }
                prop_assert!(h <= cost + p.heuristic(t, &c.goal), "{:?} → {:?} not monotone", s, t);
            }
        }
    }
}

/// Random objects are not all that the rules reject: the states of every
/// shipped object's 180° plan obey them too, both hands under the object
/// where the friction cone requires it.
#[test]
fn shipped_objects_turn_upside_down() {
    for name in ["box.toml", "l-shape.toml"] {
        let p = Planner::new(shipped(name), PlannerConfig::default()).unwrap();
        let start = p.default_start().unwrap();
        let plan = p.plan(start, &Goal::angle(6)).unwrap();
        assert_eq!(plan.states.last().unwrap().angle, 6, "{name}");
        for w in plan.states.windows(2) {
            edge_obeys_rules(&p, w[0], w[1]).unwrap();
        }
        let u = p.plan_uniform_cost(start, &Goal::angle(6)).unwrap();
        assert_eq!(plan.cost_us, u.cost_us, "{name}");
    }
}

/// A lower partner-torque limit (seed 002 Fig. 9) makes the L-shape's
/// 180° plan dearer (the stationary hand must stay nearer under the COM),
/// and every contact change of the plan keeps the partner's torque within
/// the lower limit.
#[test]
fn lower_torque_limit_keeps_the_partner_torque_below_it() {
    let object = shipped("l-shape.toml");
    let high = Planner::new(object.clone(), PlannerConfig::default()).unwrap();
    let cfg = PlannerConfig {
        torque_limit: 3.0,
        ..PlannerConfig::default()
    };
    let low = Planner::new(object, cfg).unwrap();
    let start = low.default_start().unwrap();
    let goal = Goal {
        angles: [-6, 6].into(),
    };
    let ph = high.plan(start, &goal).unwrap();
    let pl = low.plan(start, &goal).unwrap();
    assert!(pl.cost_us > ph.cost_us, "{} vs {}", pl.cost_us, ph.cost_us);
    let w = low.object().mass * cfg.gravity * cfg.load_share;
    let mut changes = 0;
    for (s, a) in pl.states.iter().zip(&pl.actions) {
        if let Action::ChangeContact { hand, .. } = a {
            let stationary = if *hand == Hand::Right {
                s.left
            } else {
                s.right
            };
            let (pos, _) = low.world_at(stationary, s.angle as f64 * low.step_rad());
            assert!(w * pos[0].abs() <= 3.0 + 1e-9, "{s:?} {a:?}");
            changes += 1;
        }
    }
    assert!(changes >= 2);
}

/// The goal set changes mid-sequence: the replanner plans from the state
/// reached, and the new plan is the optimal one from there.
#[test]
fn replanning_when_the_goal_changes_mid_sequence() {
    let p = Planner::new(shipped("box.toml"), PlannerConfig::default()).unwrap();
    let start = p.default_start().unwrap();
    let mut r = Replanner::new(p.clone(), start);
    assert!(r.set_goal(Some(Goal::angle(6))).unwrap());
    assert!(
        !r.set_goal(Some(Goal::angle(6))).unwrap(),
        "same goal: no replanning"
    );
    let mut done = 0;
    while done < 3 {
        r.complete_action().unwrap();
        done += 1;
    }
    let here = r.state();
    assert_ne!(here, start);
    assert!(r.set_goal(Some(Goal::angle(-3))).unwrap());
    assert_eq!(r.plans_made(), 2);
    let fresh = p.plan(here, &Goal::angle(-3)).unwrap();
    assert_eq!(r.remaining(), &fresh.actions[..]);
    while r.complete_action().is_some() {}
    assert!(r.at_goal());
    assert_eq!(r.state().angle, -3);
}

#[test]
fn unreachable_goals_say_why() {
    let p = Planner::new(shipped("box.toml"), PlannerConfig::default()).unwrap();
    let start = p.default_start().unwrap();
    let e = p.plan(start, &Goal::angle(13)).unwrap_err();
    assert!(matches!(e, PlanError::GoalBeyondLimit { .. }));
    assert!(
        e.to_string()
            .contains("goal 390° is beyond the angle limit ±360°"),
        "{e}"
    );

    // no friction: no hand can let go, so the object cannot turn past the
    // first grasp's range
    let mut slippery = shipped("box.toml");
    slippery.friction = 0.0;
    let p0 = Planner::new(slippery, PlannerConfig::default()).unwrap();
    let s0 = State {
        angle: 0,
        right: 4,
        left: 0,
    };
    let e = p0.plan(s0, &Goal::angle(6)).unwrap_err();
    let m = e.to_string();
    assert!(m.starts_with("goal unreachable"), "{m}");
    assert!(
        m.contains("friction cone") || m.contains("support the COM"),
        "{m}"
    );

    // hands that must be 1 m apart cannot hold a 0.64 m box at all
    let wide = Planner::new(
        shipped("box.toml"),
        PlannerConfig {
            min_hand_distance: 1.0,
            ..PlannerConfig::default()
        },
    )
    .unwrap();
    let e = wide.plan(s0, &Goal::angle(6)).unwrap_err();
    assert_eq!(
        e,
        PlanError::InvalidStart {
            rule: Rule::HandDistance
        }
    );
    let e = wide
        .plan(
            State {
                angle: 0,
                right: 40,
                left: 0,
            },
            &Goal::angle(6),
        )
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("right hand contact 40 does not exist (the object has 16: 0 … 15)"),
        "{e}"
    );
    let e = Planner::new(
        shipped("box.toml"),
        PlannerConfig {
            angle_step_deg: 7.0,
            ..PlannerConfig::default()
        },
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("angle_step_deg: 7 does not divide 360"),
        "{e}"
    );
}
