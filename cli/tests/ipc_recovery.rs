//! SIGKILL and restart of the vision and planner processes while the kernel
//! side (this test process) keeps running; start-up clean-up of dead nodes;
//! the planner's plan in force reaches a kernel side that starts late.

mod common;
use common::*;
use std::time::{Duration, Instant};
use tandem_hostio::link::endpoint::count_dead_nodes;
use tandem_hostio::link::IpcConfig;

#[test]
fn vision_killed_and_restarted_is_picked_up_without_touching_the_kernel_side() {
    let inst = instance("rvis");
    let ipc = IpcConfig::new(&inst).unwrap();
    let mut kernel = Consumer::open(&ipc);
    let _truth = tandem(
        &["truth-sim", "--instance", &inst, "--motion", "sweep"],
        &[],
    );
    let mut vision = tandem(&["vision", "--instance", &inst, "--rate", "50"], &[]);
    assert!(
        kernel.pump_until(Duration::from_secs(15), |k| k.vision.len() >= 10),
        "first vision: {:?}",
        kernel.errors
    );

    vision.kill9();
    let killed_at = Instant::now();
    let before = kernel.vision.len();
    kernel.pump_for(Duration::from_millis(1000));
    let late = kernel
        .vision
        .iter()
        .filter(|(t, _)| t.duration_since(killed_at) > Duration::from_millis(50))
        .count();
    assert_eq!(late, 0, "nothing arrives from a dead process");
    assert!(
        kernel.vision.len() - before <= 4,
        "at most the buffered samples"
    );
    // The kernel side sees staleness: nothing accepted for ~1 s.
    let s = kernel.link.stats();
    let age =
        tandem_hostio::link::monotonic_now().saturating_since(s.vision.last_accepted.unwrap());
    assert!(age.as_secs_f64() > 0.9, "vision age {age:?}");

    let _vision2 = tandem(&["vision", "--instance", &inst, "--rate", "50"], &[]);
    let restarted = kernel.vision.len();
    assert!(
        kernel.pump_until(Duration::from_secs(15), |k| k.vision.len()
            >= restarted + 10),
        "vision after restart: {:?}",
        kernel.errors
    );
    let new: Vec<u32> = kernel
        .vision
        .iter()
        .skip(restarted)
        .map(|(_, v)| v.sequence)
        .collect();
    assert!(
        new[0] < 10,
        "a restarted node starts its sequence afresh: {new:?}"
    );
    assert!(
        new.windows(2).all(|w| w[1] == w[0] + 1),
        "consecutive: {new:?}"
    );
    let s = kernel.link.stats();
    assert_eq!(s.vision.publisher_changes, 1, "{s:?}");
    assert_eq!(
        s.rejected_total(),
        0,
        "a restart is not a fault: {:?}",
        kernel.rejected
    );
    assert!(kernel.errors.is_empty(), "{:?}", kernel.errors);
    // The killed node's resources are gone (the restarted node, or any
    // other node created meanwhile, cleaned them at start).
    assert_eq!(count_dead_nodes(&ipc), 0);
}

const SCENARIO: &str = r#"
[[step]]
at = 0.0
mode = "guided"

[[step]]
at = 0.2
[[step.constraint]]
time = 1.0
kind = "full"
position = [0.6, 0.0, 0.8, 0.0]

[[step]]
at = 0.4
[[step.constraint]]
time = 0.5
kind = "partial"
position = [0.7, 0.1, 0.8, 0.0]
[[step.constraint]]
time = 1.5
kind = "full"
position = [0.8, 0.1, 0.8, 0.0]
"#;

#[test]
fn planner_killed_leaves_the_plan_in_force_and_a_restart_is_picked_up() {
    let inst = instance("rplan");
    let ipc = IpcConfig::new(&inst).unwrap();
    let dir = std::env::temp_dir().join(format!("tandem-{inst}"));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("scenario.toml");
    std::fs::write(&scenario, SCENARIO).unwrap();
    let scenario = scenario.to_str().unwrap();

    let mut kernel = Consumer::open(&ipc);
    let mut planner = tandem(
        &["planner", "--instance", &inst, "--scenario", scenario],
        &[],
    );
    assert!(
        kernel.pump_until(Duration::from_secs(15), |k| k.plans.len() >= 3),
        "plans: {:?}",
        kernel.errors
    );
    let last = kernel.plans[2].1;
    assert_eq!(
        (
            kernel.plans[0].1.mode,
            kernel.plans[1].1.n_constraints,
            last.n_constraints
        ),
        (1, 1, 2)
    );
    assert_eq!(last.constraints[1].position[..4], [0.8, 0.1, 0.8, 0.0]);

    planner.kill9();
    kernel.pump_for(Duration::from_millis(500));
    assert_eq!(
        kernel.plans.len(),
        3,
        "no message after the planner died: the last plan holds"
    );
    assert!(kernel.errors.is_empty() && kernel.rejected.is_empty());

    let _planner2 = tandem(
        &["planner", "--instance", &inst, "--scenario", scenario],
        &[],
    );
    assert!(
        kernel.pump_until(Duration::from_secs(15), |k| k.plans.len() >= 6),
        "plans after restart"
    );
    let again: Vec<u32> = kernel
        .plans
        .iter()
        .skip(3)
        .map(|(_, p)| p.sequence)
        .collect();
    assert_eq!(again, vec![0, 1, 2]);
    let replayed = kernel.plans[5].1;
    assert_eq!(
        (replayed.n_constraints, replayed.constraints),
        (last.n_constraints, last.constraints)
    );
    let s = kernel.link.stats();
    assert_eq!(
        (
            s.planner.accepted,
            s.planner.publisher_changes,
            s.rejected_total()
        ),
        (6, 1, 0),
        "{s:?}"
    );

    // A kernel side that (re)starts now gets the plan in force from the
    // planner's one-sample history.
    drop(kernel);
    let mut late = Consumer::open(&ipc);
    assert!(
        late.pump_until(Duration::from_secs(5), |k| !k.plans.is_empty()),
        "history sample"
    );
    assert_eq!(late.plans[0].1.sequence, 2);
    assert_eq!(late.plans[0].1.n_constraints, 2);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_restarted_node_cleans_up_its_dead_predecessor_at_start() {
    // Its own iceoryx2 root, so no other test's node creation can clean up first.
    let inst = instance("clean");
    let dir = std::env::temp_dir().join(format!("tandem-{inst}"));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg_file = dir.join("iceoryx2.toml");
    std::fs::write(
        &cfg_file,
        format!(
            "[global]\nroot-path = \"{}/\"\nprefix = \"tandem_\"\n",
            dir.display()
        ),
    )
    .unwrap();
    let cfg = cfg_file.to_str().unwrap();
    let ipc = IpcConfig::from_file(&inst, &cfg_file).unwrap();

    let mut kernel = Consumer::open(&ipc);
    let mut vision = tandem(
        &[
            "vision",
            "--instance",
            &inst,
            "--iox2-config",
            cfg,
            "--builtin-motion",
            "line",
        ],
        &[],
    );
    assert!(
        kernel.pump_until(Duration::from_secs(15), |k| k.vision.len() >= 3),
        "vision with an explicit config file"
    );
    vision.kill9();
    assert_eq!(
        count_dead_nodes(&ipc),
        1,
        "the killed vision node is listed as dead"
    );

    let second = tandem(
        &[
            "vision",
            "--instance",
            &inst,
            "--iox2-config",
            cfg,
            "--builtin-motion",
            "line",
        ],
        &[],
    );
    let n = kernel.vision.len();
    assert!(
        kernel.pump_until(Duration::from_secs(15), |k| k.vision.len() >= n + 3),
        "second vision"
    );
    assert_eq!(count_dead_nodes(&ipc), 0, "cleaned at start");
    let log = second.stderr_lines().join("\n");
    assert!(
        log.contains("found 1 dead iceoryx2 node(s) at start"),
        "start-up report: {log}"
    );
    drop(second);
    drop(kernel);
    let _ = std::fs::remove_dir_all(dir);
}
