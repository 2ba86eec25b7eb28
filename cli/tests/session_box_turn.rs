//! Seed 002's joint turn (`scenarios/box-turn.toml`) as processes: the
//! session planner runs the interaction layer, A* and the constraints and
//! sends each action's constraints over the iceoryx2 plan channel (plan
//! layout 2, validated by the kernel process's host link); the kernel's
//! object task runs them and its x_d comes back in telemetry. Both
//! variants meet every criterion, checked again from the kernel's records
//! by the same independent checks as the in-process test. (The action
//! sequence is not compared with the in-process run's: the turn's clock
//! follows the kernel's telemetry, so a host stall may shift a change of
//! mind relative to the actions.)

#[path = "../../tests/tests/support/box_turn.rs"]
mod checks;

use std::path::PathBuf;
use tandem_cli::commands::run::Source;
use tandem_cli::session::orchestrate::{run, ProcOptions};
use tandem_cli::session::SessionArgs;
use tandem_sim::scenario::contact::with_turn;
use tandem_sim::scenario::run::finish;

#[test]
fn the_box_turn_meets_its_criteria_as_processes() {
    let file = "box-turn.toml";
    let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios")).join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    let src = Source::new(&text, file, None).unwrap();
    let dir = std::env::temp_dir().join(format!("tandem-session-box-turn-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = ProcOptions {
        exe: Some(PathBuf::from(env!("CARGO_BIN_EXE_tandem"))),
        ..ProcOptions::default()
    };
    for (variant, s) in src.scenario.expand() {
        let variant = variant.unwrap();
        let sub = dir.join(&variant);
        std::fs::create_dir_all(&sub).unwrap();
        let session = SessionArgs {
            session: Some(path.clone()),
            variant: Some(variant.clone()),
            max_seconds: None,
        };
        let r = run(&s, &session, &sub, &opts, |_| {}).unwrap();
        assert_eq!(r.failure, None, "{variant}: {:?}", r.processes);
        let o = finish(&s, r.records, r.transitions, r.failure);
        let log = std::fs::read(sub.join("contact.json")).unwrap();
        let o = with_turn(
            &s,
            s.contact.as_ref().unwrap(),
            o,
            serde_json::from_slice(&log).unwrap(),
        );
        assert_eq!(o.failure, None, "{variant}");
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
        checks::independent_checks(&variant, &o, goal);
    }
    std::fs::remove_dir_all(&dir).ok();
}
