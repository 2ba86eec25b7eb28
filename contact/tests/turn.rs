//! The simulated joint turn (seed 002 Fig. 6–7): the box turned upside
//! down with a reactive partner, and a change of mind mid-turn. The
//! criteria of issue 15's `box-turn`: the object ends at the goal
//! rotation; the partner's torque during every robot regrasp stays below
//! the limit; no action starts before its prerequisite holds; the
//! replanning variant reaches the new goal.

use std::path::Path;
use tandem_contact::constraints::DOF_ROTATION;
use tandem_contact::interaction::{CueConfig, Intention};
use tandem_contact::planner::{Action, Planner, PlannerConfig};
use tandem_contact::turn::{simulate, PartnerScript, TurnResult};
use tandem_contact::Object;

fn planner() -> Planner {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/objects/box.toml");
    Planner::new(Object::from_file(&p).unwrap(), PlannerConfig::default()).unwrap()
}

fn check_criteria(p: &Planner, r: &TurnResult) {
    assert!(
        r.max_regrasp_torque <= p.config().torque_limit + 1e-9,
        "partner torque {} N·m during a regrasp",
        r.max_regrasp_torque
    );
    for e in &r.executed {
        assert!(
            e.raw_prerequisite,
            "{e:?} started before its prerequisite held"
        );
        // the robot defers: no action starts while the intention is unclear
        let s = r
            .samples
            .iter()
            .find(|s| (s.t - e.start).abs() < 1e-9)
            .unwrap();
        assert!(
            matches!(s.intention, Intention::Rotate(_)),
            "{e:?} at {:?}",
            s.intention
        );
    }
    // no two actions overlap
    for w in r.executed.windows(2) {
        assert!(w[1].start >= w[0].end, "{:?} overlaps {:?}", w[1], w[0]);
    }
    // the object rotation follows the generator and ends at the goal
    let last = r.samples.last().unwrap();
    let goal = r.end_state.angle as f64 * p.step_rad();
    assert!((last.pose[DOF_ROTATION] - goal).abs() < 1e-9);
}

#[test]
fn the_box_is_turned_upside_down() {
    let p = planner();
    let start = p.default_start().unwrap();
    let script = PartnerScript {
        targets: vec![(1.0, 2)],
        reaction: 0.3,
        effort: 5.0,
    };
    let r = simulate(&p, start, CueConfig::default(), &script, 120.0).unwrap();
    assert_eq!(r.end_state.angle, 6, "180°");
    check_criteria(&p, &r);
    assert_eq!(r.plans_made, 2, "one plan per quarter turn");
    assert!(r
        .executed
        .iter()
        .any(|e| matches!(e.action, Action::ChangeContact { .. })));
    // nothing happens before the partner's first cue
    assert!(r.executed[0].start > 1.0);
    eprintln!(
        "box upside down: {} actions in {:.2} s, max partner torque in a regrasp {:.2} N·m",
        r.executed.len(),
        r.samples.last().unwrap().t,
        r.max_regrasp_torque
    );
}

#[test]
fn a_change_of_mind_mid_turn_reaches_the_new_goal() {
    let p = planner();
    let start = p.default_start().unwrap();
    // counter-clockwise by 180° at first, then back to −90° after 3 s
    let script = PartnerScript {
        targets: vec![(1.0, 2), (3.0, -1)],
        reaction: 0.3,
        effort: 5.0,
    };
    let r = simulate(&p, start, CueConfig::default(), &script, 120.0).unwrap();
    assert_eq!(r.end_state.angle, -3, "−90°");
    check_criteria(&p, &r);
    assert!(r.plans_made >= 2, "replanned");
    // it had started counter-clockwise
    assert!(r
        .executed
        .iter()
        .any(|e| matches!(e.action, Action::Rotate { from: 0, to: 1 })));
}
