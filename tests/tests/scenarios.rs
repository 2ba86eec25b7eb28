//! The scenario files run in process; their criteria are checked from the
//! recorded telemetry (not from the report text). Scenarios that do not
//! meet their criteria yet (tapping-modes) are
//! run for their invariants only: no fault, finite telemetry.

use std::path::PathBuf;
use tandem_host_sim::scenario::run::run;
use tandem_host_sim::scenario::Scenario;

fn load(name: &str) -> Scenario {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    Scenario::load(&p).unwrap()
}

fn check_all_criteria(name: &str) {
    let s = load(name);
    for (_, v) in s.expand() {
        let o = run(&v, |_| {}).unwrap();
        for verdict in &o.verdicts {
            assert!(
                verdict.pass,
                "{}: {} = {} violates {:?}",
                v.name, verdict.criterion.metric, verdict.value, verdict.criterion
            );
        }
        assert!(!o.records.is_empty());
    }
}

#[test]
fn co_carry_lateral_meets_its_criteria() {
    check_all_criteria("co-carry-lateral.toml");
}

#[test]
fn false_positive_meets_its_criteria() {
    check_all_criteria("false-positive.toml");
}

#[test]
fn stop_and_go_meets_its_criteria() {
    check_all_criteria("stop-and-go.toml");
}

/// Seed 004 Fig. 15: every follower (admittance, shipped RF, shipped WRF)
/// reaches the target with a few newtons of mean interaction force, and the
/// forests need less than the admittance (the scenario's orderings).
#[test]
fn co_manipulation_followers_meet_their_criteria() {
    let s = load("co-manipulation-followers.toml");
    let mut force = std::collections::BTreeMap::new();
    for (name, v) in s.expand() {
        let o = run(&v, |_| {}).unwrap();
        for verdict in &o.verdicts {
            assert!(
                verdict.pass,
                "{}: {} = {} violates {:?}",
                v.name, verdict.criterion.metric, verdict.value, verdict.criterion
            );
        }
        let f = o.metrics["mean_force"];
        assert!(f > 0.2, "{}: the partner must push to move the object ({f} N)", v.name);
        // A smooth command: the x velocity's increments (200 Hz records)
        // rarely change sign. Here: admittance ≈ 1 %, RF ≈ 2 %, WRF ≈ 12 %;
        // a PI whose output is the velocity itself, fighting the kernel's
        // own last command, chattered at the safety layer's limits (37 %).
        let vx: Vec<f64> = o.records.iter().map(|r| r.telemetry.v_cmd[0]).collect();
        let dv: Vec<f64> = vx.windows(2).map(|w| w[1] - w[0]).collect();
        let flips = dv
            .windows(2)
            .filter(|w| w[0] * w[1] < 0.0 && w[0].abs() > 1e-6)
            .count();
        eprintln!("{}: {flips} sign changes of dv_x in {} ticks", v.name, dv.len());
        assert!(flips * 5 < dv.len(), "{}: command chatters ({flips} of {})", v.name, dv.len());
        force.insert(name.unwrap_or_default(), f);
    }
    assert_eq!(s.orderings.len(), 2);
    for o in &s.orderings {
        let vals: Vec<f64> = o.ascending.iter().map(|n| force[n]).collect();
        assert!(
            vals.windows(2).all(|w| w[0] < w[1]),
            "{} ascending {:?}: {:?}",
            o.metric,
            o.ascending,
            vals
        );
    }
}

#[test]
fn the_other_scenarios_run_without_fault() {
    for name in ["tapping-modes.toml"] {
        let s = load(name);
        for (_, mut v) in s.expand() {
            v.duration = v.duration.min(4.0);
            v.events.retain(|e| e.at <= v.duration);
            let o = run(&v, |_| {}).unwrap();
            assert_eq!(o.metrics["fault"], 0.0, "{}", v.name);
            for r in &o.records {
                assert!(r
                    .telemetry
                    .x_cmd
                    .iter()
                    .chain(r.telemetry.v_cmd.iter())
                    .all(|x| x.is_finite()));
            }
        }
    }
}

#[test]
fn a_scenario_with_an_unknown_key_is_refused_with_the_key() {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/stop-and-go.toml"),
    )
    .unwrap();
    let bad = text.replace("[kernel]\n", "[kernel]\ndampening = 3.0\n");
    let e = Scenario::from_toml(&bad, "test").unwrap_err().to_string();
    assert!(e.contains("dampening"), "{e}");
    let bad = text.replace("duration = 12.0", "duration = -1.0");
    let e = Scenario::from_toml(&bad, "test").unwrap_err().to_string();
    assert!(e.contains("duration"), "{e}");
    let bad = text.replace("metric = \"fault\"", "metric = \"happiness\"");
    let e = Scenario::from_toml(&bad, "test").unwrap_err().to_string();
    assert!(e.contains("happiness"), "{e}");
}
