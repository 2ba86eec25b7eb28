//! The interaction layer (design §11, seed 002 §III) on synthetic wrench
//! sequences: deferral while unclear, filtering and dwell against spikes,
//! the goal set from the intention, execution synchronisation (no action
//! before its prerequisite), replanning on a change of mind.

use std::path::Path;
use tandem_contact::interaction::{
    prerequisite, CueConfig, Decision, Direction, Intention, Interaction, Prerequisite,
    WrenchSample,
};
use tandem_contact::planner::{Action, Hand, Planner, PlannerConfig};
use tandem_contact::Object;

const HALF: f64 = 23.0; // N: each hand's share of the box's 46 N

fn layer() -> Interaction {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/objects/box.toml");
    let planner = Planner::new(Object::from_file(&p).unwrap(), PlannerConfig::default()).unwrap();
    let start = planner.default_start().unwrap();
    Interaction::new(planner, start, CueConfig::default()).unwrap()
}

fn holding() -> WrenchSample {
    WrenchSample {
        right_normal: HALF,
        left_normal: HALF,
        torque: 0.0,
    }
}

fn unloaded(h: Hand) -> WrenchSample {
    match h {
        Hand::Right => WrenchSample {
            right_normal: 0.5,
            left_normal: 2.0 * HALF,
            torque: 0.4,
        },
        Hand::Left => WrenchSample {
            right_normal: 2.0 * HALF,
            left_normal: 0.5,
            torque: -0.4,
        },
    }
}

fn load(d: Direction) -> WrenchSample {
    WrenchSample {
        torque: 5.0 * d.sign() as f64,
        ..holding()
    }
}

/// `n` samples of `w` (5 ms each); panics if any starts an action.
fn feed(l: &mut Interaction, w: WrenchSample, n: usize) -> Vec<Decision> {
    (0..n).map(|_| l.update(w).unwrap().decision).collect()
}

/// Feed `w` until the intention is `want` (at most `max` samples); no
/// action may start before.
fn until(l: &mut Interaction, w: WrenchSample, want: Intention, max: usize) -> usize {
    for k in 1..=max {
        let u = l.update(w).unwrap();
        if u.intention == want {
            return k;
        }
        assert!(
            !matches!(u.decision, Decision::Start(_)),
            "started before the intention"
        );
    }
    panic!("no {want:?} after {max} samples");
}

#[test]
fn defers_while_the_intention_is_unclear() {
    let mut l = layer();
    for d in feed(&mut l, holding(), 100) {
        assert_eq!(d, Decision::Idle);
    }
    assert_eq!(l.estimator().intention(), Intention::Ready);
    assert!(l.replanner().goal().is_none());
    // the partner lets go: nothing is clear, nothing happens
    for d in feed(&mut l, WrenchSample::default(), 100) {
        assert_eq!(d, Decision::Idle);
    }
    assert_eq!(l.estimator().intention(), Intention::None);
    assert!(l.replanner().goal().is_none());
}

#[test]
fn spikes_are_filtered_and_a_cue_must_dwell() {
    let mut l = layer();
    feed(&mut l, holding(), 60);
    // a 15 ms spike of a fully unloaded right hand, three times
    for _ in 0..3 {
        feed(&mut l, unloaded(Hand::Right), 3);
        feed(&mut l, holding(), 20);
    }
    assert_eq!(l.estimator().intention(), Intention::Ready);
    // held for less than the dwell (0.2 s): still not an intention
    feed(&mut l, unloaded(Hand::Right), 30);
    assert_ne!(l.estimator().intention(), Intention::Rotate(Direction::Ccw));
    assert!(l.replanner().goal().is_none());
}

/// The right hand unloads (seed 002 Fig. 6-2): counter-clockwise, the goal
/// is the next abstract state (+90° = 3 steps of 30°); a rotation waits
/// for the partner's load in the direction.
#[test]
fn a_clear_cue_sets_the_goal_and_actions_wait_for_their_prerequisite() {
    let mut l = layer();
    feed(&mut l, holding(), 60);
    let mut replans = 0;
    let mut first = None;
    for _ in 0..80 {
        let u = l.update(unloaded(Hand::Right)).unwrap();
        replans += u.replanned as usize;
        if u.intention == Intention::Rotate(Direction::Ccw) && first.is_none() {
            first = Some(u.decision);
        }
        if let Decision::Start(a) = u.decision {
            // only a regrasp of the unloaded right hand may start now
            assert!(
                matches!(
                    a,
                    Action::ChangeContact {
                        hand: Hand::Right,
                        ..
                    }
                ),
                "{a:?}"
            );
            break;
        }
    }
    assert_eq!(replans, 1);
    assert_eq!(l.replanner().goal().unwrap().angles, [3].into());
    assert!(first.is_some());
}

/// A partner who answers every wait with the cue it asks for: the robot
/// turns the box by 90°, every action starting only when its prerequisite
/// holds on the filtered wrench (the robot takes the initiative as soon
/// as it does).
fn run_to_goal(l: &mut Interaction, change_of_mind_after: Option<usize>) -> Vec<Action> {
    let mut done = Vec::new();
    let mut asked: Option<Prerequisite> = None;
    let mut answer_in = 0usize;
    let mut steps = 0;
    let mut changed = false;
    while steps < 20_000 {
        steps += 1;
        // the change of mind: torque the other way until the robot replans
        let minded = change_of_mind_after == Some(done.len()) && !changed && l.running().is_none();
        let w = if minded {
            load(Direction::Cw)
        } else {
            holding()
        };
        let w = match (l.running(), asked) {
            (Some(Action::ChangeContact { hand, .. }), _) => unloaded(hand),
            (Some(Action::Rotate { from, to }), _) => load(if to > from {
                Direction::Ccw
            } else {
                Direction::Cw
            }),
            (None, _) if minded => w,
            (None, Some(p)) if answer_in == 0 => match p {
                Prerequisite::PartnerLoad(d) => load(d),
                Prerequisite::HandUnloaded(h) => unloaded(h),
                Prerequisite::ClearIntention => w,
            },
            _ => w,
        };
        answer_in = answer_in.saturating_sub(1);
        let u = l.update(w).unwrap();
        if minded && u.replanned {
            changed = true;
        }
        match u.decision {
            Decision::Start(a) => {
                let (_, ok) = prerequisite(a, &l.estimator().filtered(), l.estimator().config());
                assert!(ok, "{a:?} started before its prerequisite");
                asked = None;
                // the action takes 40 samples
                for _ in 0..40 {
                    let w = match a {
                        Action::ChangeContact { hand, .. } => unloaded(hand),
                        Action::Rotate { from, to } => load(if to > from {
                            Direction::Ccw
                        } else {
                            Direction::Cw
                        }),
                    };
                    assert_eq!(
                        l.update(w).unwrap().decision,
                        Decision::Idle,
                        "no action starts while one runs"
                    );
                }
                l.action_done();
                done.push(a);
            }
            Decision::Wait(p) => {
                if asked != Some(p) {
                    asked = Some(p);
                    // the partner answers after 30 samples
                    answer_in = 30;
                }
            }
            Decision::Idle => {
                if l.replanner().goal().is_none() && !done.is_empty() {
                    return done;
                }
            }
        }
    }
    panic!("no goal after {steps} samples: {done:?}");
}

#[test]
fn executes_a_quarter_turn_synchronised_with_the_partner() {
    let mut l = layer();
    feed(&mut l, holding(), 60);
    let k = until(
        &mut l,
        unloaded(Hand::Right),
        Intention::Rotate(Direction::Ccw),
        200,
    );
    // the filter (τ 50 ms) and the dwell (0.2 s) at 5 ms a sample
    assert!((55..=75).contains(&k), "{k} samples");
    let done = run_to_goal(&mut l, None);
    assert_eq!(l.replanner().state().angle, 3);
    assert_eq!(l.estimator().abstract_state(), 1);
    assert_eq!(l.estimator().intention(), Intention::None, "fulfilled");
    assert!(done.iter().any(|a| matches!(a, Action::Rotate { .. })));
    assert!(
        done.iter()
            .any(|a| matches!(a, Action::ChangeContact { .. })),
        "the quarter turn includes a regrasp: {done:?}"
    );
}

/// The partner changes his mind after the first action: torque the other
/// way for the dwell → clockwise, a new goal (−90°), a new plan from the
/// state reached; the robot gets there.
#[test]
fn a_change_of_mind_replans_to_the_new_goal() {
    let mut l = layer();
    feed(&mut l, holding(), 60);
    until(
        &mut l,
        unloaded(Hand::Right),
        Intention::Rotate(Direction::Ccw),
        200,
    );
    assert_eq!(l.replanner().goal().unwrap().angles, [3].into());
    run_to_goal(&mut l, Some(1));
    assert_eq!(l.replanner().plans_made(), 2);
    assert_eq!(l.replanner().state().angle, -3);
    assert_eq!(l.estimator().abstract_state(), -1);
}

/// An intention whose goal the planner cannot reach (a torque limit the
/// box's grasps cannot meet beyond ±30°): the error comes once, then the
/// robot defers.
#[test]
fn an_unreachable_goal_is_reported_once_and_the_robot_defers() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/objects/box.toml");
    let cfg = PlannerConfig {
        torque_limit: 1.0,
        ..PlannerConfig::default()
    };
    let planner = Planner::new(Object::from_file(&p).unwrap(), cfg).unwrap();
    let start = planner.default_start().unwrap();
    let mut l = Interaction::new(planner, start, CueConfig::default()).unwrap();
    feed(&mut l, holding(), 60);
    let mut errors = Vec::new();
    for _ in 0..200 {
        match l.update(unloaded(Hand::Right)) {
            Ok(u) => assert_eq!(u.decision, Decision::Idle),
            Err(e) => errors.push(e.to_string()),
        }
    }
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(errors[0].starts_with("goal unreachable"), "{}", errors[0]);
    assert!(l.replanner().goal().is_none());
}

#[test]
fn bad_parameters_name_the_key() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/objects/box.toml");
    let planner = Planner::new(Object::from_file(&p).unwrap(), PlannerConfig::default()).unwrap();
    let start = planner.default_start().unwrap();
    let e = Interaction::new(
        planner.clone(),
        start,
        CueConfig {
            unload_threshold: 9.0,
            ..CueConfig::default()
        },
    )
    .unwrap_err();
    assert!(
        e.starts_with("load_threshold: 8 must be finite and > unload_threshold 9"),
        "{e}"
    );
    let e = Interaction::new(
        planner,
        start,
        CueConfig {
            state_step_deg: 45.0,
            ..CueConfig::default()
        },
    )
    .unwrap_err();
    assert!(
        e.contains("state_step_deg: 45 is not a whole number of planner steps"),
        "{e}"
    );
}
