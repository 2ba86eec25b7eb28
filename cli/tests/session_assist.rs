//! The co-carry around an obstacle (`scenarios/co-carry-obstacle.toml`) as
//! processes: the session planner subscribes to the vision channel, plans
//! with RRT-Connect while the kernel's trust gate is open and sends each
//! plan over the iceoryx2 plan channel (layout 1, proactive); its log comes
//! back in `assist.json`. Every criterion passes, checked from the kernel's
//! records and the plant's true pose (`session_load` runs it again under a
//! CPU hog with every other scenario).

use std::path::PathBuf;
use tandem_cli::commands::run::{assist_log, Source};
use tandem_cli::session::orchestrate::{run, ProcOptions};
use tandem_cli::session::SessionArgs;
use tandem_sim::scenario::run::finish_with;

#[test]
fn the_co_carry_around_an_obstacle_meets_its_criteria_as_processes() {
    let file = "co-carry-obstacle.toml";
    let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios")).join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    let src = Source::new(&text, file, None).unwrap();
    let s = src.scenario.clone();
    let dir = std::env::temp_dir().join(format!("tandem-session-assist-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let opts = ProcOptions {
        exe: Some(PathBuf::from(env!("CARGO_BIN_EXE_tandem"))),
        ..ProcOptions::default()
    };
    let session = SessionArgs {
        session: Some(path.clone()),
        variant: None,
        max_seconds: None,
    };
    let r = run(&s, &session, &dir, &opts, |_| {}).unwrap();
    assert_eq!(r.failure, None, "{:?}", r.processes);
    let (ws, log) = assist_log(s.assist.as_ref().unwrap(), &dir).unwrap();
    assert!(!log.applied.is_empty());
    for a in &log.applied {
        assert!(
            a.trajectory.iter().all(|p| ws.is_free(*p)),
            "t = {}",
            a.requested
        );
    }
    let o = finish_with(&s, r.records, r.transitions, r.failure, Some((ws, log)));
    for v in &o.verdicts {
        assert!(
            v.pass,
            "{} = {} violates {:?}",
            v.criterion.metric, v.value, v.criterion
        );
    }
    assert_eq!(
        o.metrics["assist_plans_applied"],
        o.assist.as_ref().unwrap().1.applied.len() as f64
    );
    std::fs::remove_dir_all(&dir).ok();
}
