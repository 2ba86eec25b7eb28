//! Seed 002's joint turn (`scenarios/box-turn.toml`, design §11) in
//! process: both variants meet their criteria, and the criteria are checked
//! again here from the recorded data by other means — the kernel's
//! telemetry (the object task's x_d and ẋ_d, its plan counters, its state)
//! against the plant's partner samples (the wrench cues) and the actions'
//! times. The metrics themselves are shown able to fail on doctored data.

#[path = "support/box_turn.rs"]
mod checks;

use checks::independent_checks;
use std::path::PathBuf;
use tandem_contact::planner::Action;
use tandem_sim::scenario::contact::metrics_of;
use tandem_sim::scenario::run::{run, Outcome};
use tandem_sim::scenario::Scenario;

fn runs() -> Vec<(String, Outcome)> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/box-turn.toml");
    let s = Scenario::load(&p).unwrap();
    s.expand()
        .into_iter()
        .map(|(v, sc)| (v.unwrap(), run(&sc, |_| {}).unwrap()))
        .collect()
}

#[test]
fn the_box_turn_meets_its_criteria_in_process_checked_from_the_records() {
    let runs = runs();
    assert_eq!(runs.len(), 2);
    for (variant, o) in &runs {
        assert!(o.failure.is_none(), "{variant}: {:?}", o.failure);
        for v in &o.verdicts {
            assert!(
                v.pass,
                "{variant}: {} = {} violates {:?}",
                v.criterion.metric, v.value, v.criterion
            );
        }
        let goal = if variant == "change-of-mind" {
            -90.0
        } else {
            180.0
        };
        independent_checks(variant, o, goal);
        let c = o.contact.as_ref().unwrap();
        assert!(c
            .actions
            .iter()
            .any(|(e, ..)| matches!(e.action, Action::ChangeContact { .. })));
        if variant == "change-of-mind" {
            // it had rotated counter-clockwise before the change of mind
            let first = c
                .actions
                .iter()
                .find(|(e, ..)| matches!(e.action, Action::Rotate { .. }))
                .unwrap();
            assert!(matches!(first.0.action, Action::Rotate { from: 0, to: 1 }));
            assert!(first.0.start < c.targets[1].0, "started before the change");
        }
    }

    // the metrics can fail: doctored cues make them count violations
    let (_, o) = &runs[0];
    let c = o.contact.as_ref().unwrap();
    let mut no_load = c.clone();
    for s in no_load.samples.iter_mut() {
        s.wrench.torque = 0.0;
    }
    let m = metrics_of(&no_load, &o.records);
    assert!(m["contact_rotations_before_load"] >= 1.0, "{m:?}");
    let mut loaded = c.clone();
    for s in loaded.samples.iter_mut() {
        s.wrench.left_normal = 50.0;
        s.wrench.right_normal = 50.0;
    }
    let m = metrics_of(&loaded, &o.records);
    assert!(m["contact_supporting_hand_moves"] >= 1.0, "{m:?}");
    let mut early = c.clone();
    early.targets[0].0 = 1e9;
    let m = metrics_of(&early, &o.records);
    assert!(m["contact_moves_before_cue"] >= 1.0, "{m:?}");
}
