//! The serial-arm scenarios (issue 18) as processes: `tandem plant` runs
//! the arm's six or seven CiA 402 drives and the F/T node on the joint bus,
//! `tandem kernel` drives them through `Kernel<ArmKinematics<N>, N>`, and
//! every scenario meets the criteria it meets in process
//! (`sim/tests/arm_plant.rs`), with the co-manipulation orderings (the
//! forests need less force than the admittance). `iiwa-carry-and-turn`
//! sends two plans (targets, then an orientation plan in layout 3): it
//! failed here while the session planner sent every event's plan with
//! stamp 0, which the host link refuses the second time
//! (`stamp-not-increasing`).

use std::collections::BTreeMap;
use std::path::PathBuf;
use tandem_cli::commands::run::Source;
use tandem_cli::session::orchestrate::{run, ProcOptions};
use tandem_cli::session::SessionArgs;
use tandem_sim::scenario::run::finish;

#[path = "../../sim/tests/support/arm_scenarios.rs"]
mod arm_scenarios;
use arm_scenarios::ARM_SCENARIOS;

#[test]
fn every_arm_scenario_meets_its_criteria_as_processes() {
    let dir = std::env::temp_dir().join(format!("tandem-session-arm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = ProcOptions {
        exe: Some(PathBuf::from(env!("CARGO_BIN_EXE_tandem"))),
        ..ProcOptions::default()
    };
    for file in ARM_SCENARIOS {
        let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios")).join(file);
        let text = std::fs::read_to_string(&path).unwrap();
        let src = Source::new(&text, file, None).unwrap();
        let mut mean_force = BTreeMap::new();
        for (variant, s) in src.scenario.expand() {
            let sub = dir.join(&s.name);
            std::fs::create_dir_all(&sub).unwrap();
            let session = SessionArgs {
                session: Some(path.clone()),
                variant: variant.clone(),
                max_seconds: None,
            };
            let r = run(&s, &session, &sub, &opts, |_| {}).unwrap();
            assert_eq!(r.failure, None, "{}: {:?}", s.name, r.processes);
            let o = finish(&s, r.records, r.transitions, r.failure);
            for v in &o.verdicts {
                assert!(
                    v.pass,
                    "{}: {} = {} violates {:?}",
                    s.name, v.criterion.metric, v.value, v.criterion
                );
            }
            // The arm's metrics were computed from the kernel's records.
            assert!(o.metrics.contains_key("min_manipulability"), "{}", s.name);
            if let Some(n) = variant {
                mean_force.insert(n, o.metrics["mean_force"]);
            }
        }
        for o in &src.scenario.orderings {
            let vals: Vec<f64> = o.ascending.iter().map(|n| mean_force[n]).collect();
            assert!(
                vals.windows(2).all(|w| w[0] < w[1]),
                "{file}: {} {:?} = {vals:?}",
                o.metric,
                o.ascending
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
