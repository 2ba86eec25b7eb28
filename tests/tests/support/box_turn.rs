//! Independent checks of the box-turn criteria from a run's records (the
//! kernel's telemetry) and the partner's samples; shared by the in-process
//! test (`tests/tests/box_turn.rs`) and the processes test
//! (`cli/tests/session_box_turn.rs`).

use tandem_contact::constraints::{hand_dof, DOF_ROTATION};
use tandem_contact::geometry;
use tandem_contact::planner::{Action, Hand};
use tandem_hal::msg::KernelState;
use tandem_sim::inproc::Record;
use tandem_sim::scenario::contact::ContactTrace;
use tandem_sim::scenario::run::Outcome;

/// The records inside `[a, b]`.
fn within(records: &[Record], a: f64, b: f64) -> impl Iterator<Item = &Record> {
    records.iter().filter(move |r| r.t >= a && r.t <= b)
}

pub fn independent_checks(name: &str, o: &Outcome, goal_deg: f64) {
    let c: &ContactTrace = o.contact.as_ref().expect("a contact trace");
    let rec = &o.records;
    assert!(rec.len() > 100, "{name}: {} records", rec.len());
    // no fault, ever; the kernel applied one object-task plan per action
    assert!(rec
        .iter()
        .all(|r| r.telemetry.state != KernelState::Fault as u8));
    let last = rec.last().unwrap().telemetry;
    assert_eq!(last.object_plans as usize, c.actions.len(), "{name}");
    assert_eq!(last.object_rejects, 0);
    assert_eq!(last.host_rejects, 0);
    // the object ends at the goal (kernel x_d), at rest
    let end = (c.origin[DOF_ROTATION] + last.object_x_des[DOF_ROTATION]).to_degrees();
    assert!((end - goal_deg).abs() < 1e-6, "{name}: ends at {end}°");
    assert_eq!(last.object_motion, 0);
    let cues = c.cues;
    let first_cue = c.targets[0].0;
    for (e, from, ac) in &c.actions {
        // the robot waits for the partner's cue
        assert!(
            e.start > first_cue,
            "{name}: {:?} before the first cue",
            e.action
        );
        let at_start = c
            .samples
            .iter()
            .rev()
            .find(|s| s.t <= e.start + 1e-9)
            .unwrap();
        match e.action {
            Action::Rotate { from: a, to } => {
                // it rotates only with the load in the rotation direction
                let sign = if to > a { 1.0 } else { -1.0 };
                assert!(
                    at_start.wrench.torque * sign >= cues.torque_threshold,
                    "{name}: rotation {a}→{to} at {} s with torque {}",
                    e.start,
                    at_start.wrench.torque
                );
                // both hands hold still relative to the object meanwhile
                for r in within(rec, e.start, e.end) {
                    for h in [Hand::Left, Hand::Right] {
                        let d = hand_dof(h);
                        assert!(
                            r.telemetry.object_v_des[d..d + 3]
                                .iter()
                                .all(|v| v.abs() < 1e-9),
                            "{name}: a hand moves during a rotation at {} s",
                            r.t
                        );
                    }
                }
            }
            Action::ChangeContact { hand, .. } => {
                let other = if hand == Hand::Left {
                    Hand::Right
                } else {
                    Hand::Left
                };
                // the moving hand carries no load for the whole change
                for s in c.samples.iter().filter(|s| s.t >= e.start && s.t <= e.end) {
                    let n = match hand {
                        Hand::Left => s.wrench.left_normal,
                        Hand::Right => s.wrench.right_normal,
                    };
                    assert!(
                        n <= cues.unload_threshold,
                        "{name}: {:?} hand carries {n} N while moving at {} s",
                        hand,
                        s.t
                    );
                }
                // the object and the other hand stay still; the moving hand
                // (kernel x_d) never enters the object's outline
                let outline = &c.planner.object().outline;
                let d = hand_dof(hand);
                let o_d = hand_dof(other);
                for r in within(rec, e.start, e.end) {
                    let v = &r.telemetry.object_v_des;
                    assert!(
                        v[DOF_ROTATION].abs() < 1e-9 && v[7].abs() < 1e-9,
                        "{name}: the object moves during a contact change at {} s: {v:?}",
                        r.t
                    );
                    assert!(
                        v[o_d..o_d + 3].iter().all(|x| x.abs() < 1e-9),
                        "{name}: the other hand moves during a contact change at {} s: {v:?}",
                        r.t
                    );
                    let p = [
                        c.origin[d] + r.telemetry.object_x_des[d],
                        c.origin[d + 1] + r.telemetry.object_x_des[d + 1],
                    ];
                    assert!(
                        geometry::clearance(outline, p) > -1e-6,
                        "{name}: hand inside the object at {p:?}, {} s",
                        r.t
                    );
                }
                let _ = (from, ac);
            }
        }
    }
}
