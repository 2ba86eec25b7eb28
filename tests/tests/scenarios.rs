//! The scenario files run in process; their criteria are checked from the
//! recorded telemetry (not from the report text).

use std::path::PathBuf;
use tandem_sim::scenario::run::run;
use tandem_sim::scenario::Scenario;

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
        assert_eq!(o.failure, None, "{}", v.name);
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

/// The OpenCV vision node is there (else the test is skipped, unless
/// `TANDEM_REQUIRE_VISION` is set, as `cargo xtask test` does).
fn vision_node() -> bool {
    match tandem_sim::pixel_camera::check_node() {
        Ok(_) => true,
        Err(e) if std::env::var_os("TANDEM_REQUIRE_VISION").is_some() => {
            panic!("the vision node is required: {e:#}")
        }
        Err(e) => {
            eprintln!("SKIPPED: {e:#}");
            false
        }
    }
}

/// Seed 000 Fig. 7a-b from pixels: rendered frames through the OpenCV L–K
/// node open the gate and the robot follows, both ways.
#[test]
fn co_carry_from_pixels_meets_its_criteria_both_ways() {
    if vision_node() {
        check_all_criteria("pixels-co-carry-left-right.toml");
        check_all_criteria("pixels-co-carry-right-left.toml");
    }
}

/// Seed 000 Fig. 7c from pixels: the robot moves < 1 mm, the gate never opens.
#[test]
fn false_positive_from_pixels_meets_its_criteria() {
    if vision_node() {
        check_all_criteria("pixels-false-positive.toml");
    }
}

/// Stop-and-go from pixels: T = 0 after every stop, three openings.
#[test]
fn stop_and_go_from_pixels_meets_its_criteria() {
    if vision_node() {
        check_all_criteria("pixels-stop-and-go.toml");
    }
}

/// The same carry from pixels and from points: the pixel camera's summaries
/// really drive the gate (it opens a few frames after the motion starts in
/// both) and are not the point camera's.
#[test]
fn the_pixel_camera_drives_the_gate_like_the_point_camera() {
    if !vision_node() {
        return;
    }
    let px = load("pixels-co-carry-left-right.toml");
    let mut pt = px.clone();
    if let Some(v) = pt.vision.as_mut() {
        v.source = tandem_sim::pixel_camera::VisionSource::Points;
    }
    let a = run(&px, |_| {}).unwrap();
    let b = run(&pt, |_| {}).unwrap();
    let (da, db) = (a.metrics["gate_open_delay"], b.metrics["gate_open_delay"]);
    assert!(
        da.is_finite() && db.is_finite() && (da - db).abs() < 0.2,
        "{da} {db}"
    );
    assert_ne!(a.metrics["trust_max"], b.metrics["trust_max"]);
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
        assert!(
            f > 0.2,
            "{}: the partner must push to move the object ({f} N)",
            v.name
        );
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
        eprintln!(
            "{}: {flips} sign changes of dv_x in {} ticks",
            v.name,
            dv.len()
        );
        assert!(
            flips * 5 < dv.len(),
            "{}: command chatters ({flips} of {})",
            v.name,
            dv.len()
        );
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
fn contention_waypoints_meets_its_criteria_and_wp4_wins_past_wp3() {
    let s = load("contention-waypoints.toml");
    let task = s.task.clone().unwrap();
    let wm = task.memory().unwrap();
    let id = |name: &str| wm.nodes().iter().position(|n| n.name == name).unwrap() as u32;
    let (wp3, wp4) = (task.waypoints["WP-3"], id("reach(4)"));
    let ids: Vec<u32> = (1..=5).map(|k| id(&format!("reach({k})"))).collect();
    let mut wins = Vec::new();
    for (variant, v) in s.expand() {
        let o = run(&v, |_| {}).unwrap();
        for verdict in &o.verdicts {
            assert!(verdict.pass, "{}: {:?}", v.name, verdict);
        }
        // From the telemetry itself: the winner is always one of the five
        // behaviours; in target-guided, WP4's first win comes once the end
        // effector has passed WP3 and left its 5 cm neighbourhood; the more
        // weight on guidance, the earlier that first win.
        let mut first = None;
        for r in &o.records {
            let w = r.telemetry.winner_id;
            assert!(w == u32::MAX || ids.contains(&w), "winner {w}");
            if w == wp4 && first.is_none() {
                first = Some((r.t, r.telemetry.x_meas));
            }
        }
        let (t, at) = first.unwrap_or_else(|| panic!("{variant:?}: WP4 never won"));
        if variant.as_deref() == Some("target-guided") {
            let d = ((at[0] - wp3[0]).powi(2) + (at[1] - wp3[1]).powi(2)).sqrt();
            assert!(
                at[0] > wp3[0] && d >= 0.05,
                "target-guided: WP4 won at {at:?}"
            );
        }
        wins.push(t);
    }
    // expand() order: target-guided, balanced, human-guided.
    assert!(
        wins[2] <= wins[1] && wins[1] < wins[0],
        "first wins {wins:?}"
    );
}

/// Seed 003's tapping with contention, one scenario file: in every mode
/// the end effector rests at the holes in `order`, read from the
/// telemetry's measured pose (rest within 2 cm for 0.3 s, the tap of the
/// schema), independently of the working memory's own facts; the winner is
/// always one of the five approach behaviours; only guided and proactive
/// modes let the robot lead (g_a > 0.5 at some point). Returns per variant
/// the partner's effort (∫|f_h| dt of the plant's true force) and the time
/// of the fifth rest.
fn tapping_with_contention(file: &str, order: [usize; 5]) -> Vec<(String, f64, f64)> {
    let s = load(file);
    let task = s.task.clone().unwrap();
    let wm = task.memory().unwrap();
    let id = |name: &str| wm.nodes().iter().position(|n| n.name == name).unwrap() as u32;
    let approaches: Vec<u32> = (1..=5).map(|k| id(&format!("approach({k})"))).collect();
    let holes: Vec<[f64; 4]> = (1..=5)
        .map(|k| task.waypoints[&format!("{k}.approach")])
        .collect();
    let mut out = Vec::new();
    for (variant, v) in s.expand() {
        let o = run(&v, |_| {}).unwrap();
        for verdict in &o.verdicts {
            assert!(verdict.pass, "{}: {:?}", v.name, verdict);
        }
        let dt = o.records[1].t - o.records[0].t;
        let mut visited: Vec<usize> = Vec::new();
        let mut done_at = f64::NAN;
        let mut rest = [0.0f64; 5];
        let mut led = false;
        for r in &o.records {
            let t = &r.telemetry;
            let w = t.winner_id;
            assert!(w == u32::MAX || approaches.contains(&w), "winner {w}");
            led |= t.autonomy_gain > 0.5;
            for (k, h) in holes.iter().enumerate() {
                let d = ((t.x_meas[0] - h[0]).powi(2) + (t.x_meas[1] - h[1]).powi(2)).sqrt();
                rest[k] = if d <= 0.02 { rest[k] + dt } else { 0.0 };
                if rest[k] >= 0.3 && !visited.contains(&(k + 1)) {
                    visited.push(k + 1);
                    done_at = r.t;
                }
            }
        }
        let name = variant.unwrap_or_default();
        assert_eq!(visited, order.to_vec(), "{name}");
        assert_eq!(led, name != "passive", "{name}");
        out.push((name, effort(&o.records, dt), done_at));
    }
    out
}

#[test]
fn tapping_contention_taps_every_hole_in_the_partners_order_in_every_mode() {
    tapping_with_contention("tapping-contention.toml", [3, 1, 5, 2, 4]);
}

/// With the partner going nearest-first, Table 3's ordering holds from the
/// records themselves: effort and the time of the fifth tap, proactive <
/// guided < passive (expand() order: passive, guided, proactive).
#[test]
fn tapping_table3_orders_effort_and_time_as_the_paper() {
    let m = tapping_with_contention("tapping-table3.toml", [5, 1, 4, 3, 2]);
    let names: Vec<&str> = m.iter().map(|(n, _, _)| n.as_str()).collect();
    assert_eq!(names, ["passive", "guided", "proactive"]);
    let (passive, guided, proactive) = (&m[0], &m[1], &m[2]);
    assert!(
        proactive.1 < guided.1 && guided.1 < passive.1,
        "effort {m:?}"
    );
    assert!(proactive.2 < guided.2 && guided.2 < passive.2, "time {m:?}");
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

/// ∫|f_h| dt of the partner's true force (the plant's, not the kernel's
/// estimate), from the records.
fn effort(records: &[tandem_sim::inproc::Record], dt: f64) -> f64 {
    records
        .iter()
        .map(|r| {
            (r.human_force[0].powi(2) + r.human_force[1].powi(2) + r.human_force[2].powi(2)).sqrt()
                * dt
        })
        .sum()
}

/// The five targets of the tapping plan.
fn tapping_targets(s: &Scenario) -> Vec<[f64; 2]> {
    s.events
        .iter()
        .filter_map(|e| e.plan.as_ref())
        .flat_map(|p| p.targets.iter().map(|t| [t.position[0], t.position[1]]))
        .collect()
}

/// When the object first settled within `tol` of each target in turn
/// (each after the previous one), from the true pose and velocity.
fn visits(records: &[tandem_sim::inproc::Record], targets: &[[f64; 2]], tol: f64) -> Vec<f64> {
    let mut out = Vec::new();
    for r in records {
        let Some(g) = targets.get(out.len()) else {
            break;
        };
        let d = (r.pose[0] - g[0]).hypot(r.pose[1] - g[1]);
        if d < tol && r.velocity[0].hypot(r.velocity[1]) < 0.02 {
            out.push(r.t);
        }
    }
    out
}

#[test]
fn tapping_modes_visit_all_targets_with_the_papers_effort_ordering() {
    let s = load("tapping-modes.toml");
    let targets = tapping_targets(&s);
    assert_eq!(targets.len(), 5);
    let dt = tandem_kernel::TICK_PERIOD_S * s.record_every as f64;
    let mut effort_of = std::collections::BTreeMap::new();
    let mut time_of = std::collections::BTreeMap::new();
    for (variant, v) in s.expand() {
        let name = variant.unwrap();
        let o = run(&v, |_| {}).unwrap();
        for verdict in &o.verdicts {
            assert!(
                verdict.pass,
                "{}: {:?} = {}",
                v.name, verdict.criterion, verdict.value
            );
        }
        assert!(o
            .records
            .iter()
            .all(|r| r.telemetry.state != tandem_hal::msg::KernelState::Fault as u8));
        // Every target is visited, in the partner's order.
        let at = visits(&o.records, &targets, 0.015);
        assert_eq!(at.len(), 5, "{name}: visited {at:?}");
        let e = effort(&o.records, dt);
        assert!((e - o.metrics["effort"]).abs() < 1e-9 * e.max(1.0));
        effort_of.insert(name.clone(), e);
        time_of.insert(name.clone(), at[4]);
        let ga: Vec<f64> = o
            .records
            .iter()
            .map(|r| r.telemetry.autonomy_gain)
            .collect();
        match name.as_str() {
            // Passive: the robot never acts on its own.
            "passive" => assert!(ga.iter().all(|g| *g == 0.0)),
            // Guided: after each reached target g_a returns to 0 (the robot
            // waits for guidance) and rises to 1 again — five assisted moves.
            "guided" => {
                let rises = ga.windows(2).filter(|w| w[0] < 0.5 && w[1] >= 0.5).count();
                let drops = ga
                    .windows(2)
                    .filter(|w| w[0] > 0.05 && w[1] <= 0.05)
                    .count();
                assert_eq!(rises, 5, "guided assists each of the five moves");
                assert!(drops >= 4, "guided waits after each target: {drops}");
            }
            // Proactive: full autonomy from the first target to the last,
            // without waiting in between.
            "proactive" => {
                let from = o
                    .records
                    .iter()
                    .position(|r| r.telemetry.autonomy_gain >= 0.999)
                    .unwrap();
                let to = o
                    .records
                    .iter()
                    .rposition(|r| r.telemetry.target == 4)
                    .unwrap();
                assert!(o.records[from..to]
                    .iter()
                    .all(|r| r.telemetry.autonomy_gain >= 0.999));
            }
            other => panic!("unexpected variant {other}"),
        }
        // The kernel went through its targets in order in the assisted modes.
        if name != "passive" {
            let mut seen: Vec<i16> = o.records.iter().map(|r| r.telemetry.target).collect();
            seen.dedup();
            assert_eq!(seen, vec![-1, 0, 1, 2, 3, 4, -1], "{name}");
        }
    }
    // Seed 003 Table 3: proactive < guided < passive effort (29.20 < 52.44 <
    // 97.35 N·s) and execution time (88.44 < 89.87 < 93.33 s).
    let (p, g, a) = (
        effort_of["proactive"],
        effort_of["guided"],
        effort_of["passive"],
    );
    assert!(
        p < g && g < a,
        "effort proactive {p}, guided {g}, passive {a}"
    );
    // The paper's reduction: about 50 % (guided) and 70 % (proactive).
    assert!(g / a < 0.85 && p / a < 0.5, "ratios {} {}", g / a, p / a);
    let (p, g, a) = (time_of["proactive"], time_of["guided"], time_of["passive"]);
    assert!(
        p < g && g < a,
        "last target at proactive {p}, guided {g}, passive {a}"
    );
}

#[test]
fn a_partner_who_insists_on_his_own_timing_fights_a_leading_robot() {
    // The same proactive session with a partner who does not let the robot
    // lead (yield_to_lead = 0): he pushes on top of a robot that already
    // goes his way and brakes it when it is early, so he spends more.
    let s = load("tapping-modes.toml");
    let (_, mut v) = s
        .expand()
        .into_iter()
        .find(|(n, _)| n.as_deref() == Some("proactive"))
        .unwrap();
    let dt = tandem_kernel::TICK_PERIOD_S * s.record_every as f64;
    let yielding = effort(&run(&v, |_| {}).unwrap().records, dt);
    v.human.yield_to_lead = 0.0;
    let stiff = effort(&run(&v, |_| {}).unwrap().records, dt);
    assert!(
        stiff > 1.5 * yielding,
        "stiff {stiff} vs yielding {yielding}"
    );
}

/// Seed 001 Table III: (row, B(s') printed, z, z·B(s') printed, level code,
/// decision code). Levels: 2 very low, 4 high, 5 very high; 1 grab, 2 recede.
const TABLE_III: [(&str, f64, f64, f64, u8, u8); 6] = [
    ("row1", 1.0, 0.8, 0.8, 5, 1),
    ("row2", 0.67, 0.8, 0.536, 4, 1),
    ("row3", 0.67, 0.25, 0.168, 2, 2),
    ("row4", 0.0, 1.0, 0.0, 2, 2),
    ("row5", 0.67, 0.5, 0.335, 2, 2),
    ("row6", 0.67, 0.95, 0.637, 4, 1),
];

#[test]
fn handover_reproduces_table_iii_in_the_closed_loop() {
    let s = load("handover.toml");
    let h = s.handover.clone().unwrap();
    let o = run(&s, |_| {}).unwrap();
    for verdict in &o.verdicts {
        assert!(verdict.pass, "{:?} = {}", verdict.criterion, verdict.value);
    }
    // The telemetry at the end of each row's phase, against the table.
    let end_of = |label: &str| {
        let i = h
            .phases
            .iter()
            .position(|p| p.label.as_deref() == Some(label))
            .unwrap();
        let (from, to) = (
            h.phases[i].at,
            h.phases.get(i + 1).map_or(s.duration, |p| p.at),
        );
        let phase = o
            .records
            .iter()
            .filter(|r| r.t >= from && r.t < to)
            .collect::<Vec<_>>();
        assert!(phase.len() > 50, "{label}");
        phase
    };
    for (row, b, z, product, level, decision) in TABLE_III {
        let phase = end_of(row);
        let p = &h.phases[h
            .phases
            .iter()
            .position(|p| p.label.as_deref() == Some(row))
            .unwrap()];
        // The scenario's cues are the row's: z and the pose cues that give B.
        assert_eq!(p.force, z, "{row}");
        let n = [p.arm_extended, p.palm_downward, p.held_at_end]
            .iter()
            .filter(|c| **c)
            .count();
        assert!(
            (n as f64 / 3.0 - b).abs() <= 0.005,
            "{row}: {n} cues for B = {b}"
        );
        let t = phase.last().unwrap().telemetry;
        assert!(
            (t.handover_tau - product).abs() <= 0.005,
            "{row}: τ {} vs {product}",
            t.handover_tau
        );
        assert_eq!(t.handover_level, level, "{row}");
        assert_eq!(t.handover_decision, decision, "{row}");
        // Steady through the phase once the first cue of it arrived.
        let settled = &phase[phase.len() / 2..];
        assert!(
            settled.iter().all(|r| r.telemetry.handover_level == level),
            "{row}"
        );
    }
    // The episode: each recede row ends in s4, a let-go returns to s0, the
    // grab takes the object (s3) and the final let-go ends the hand-over (s5).
    let state = |label: &str| end_of(label).last().unwrap().telemetry.handover_state;
    for r in ["row4", "row3", "row5"] {
        assert_eq!(state(r), 4, "{r}");
        // Once receded the robot stays away while the cues say recede.
        let phase = end_of(r);
        let first = phase
            .iter()
            .position(|x| x.telemetry.handover_state == 4)
            .unwrap();
        assert!(
            phase[first..]
                .iter()
                .all(|x| x.telemetry.handover_state == 4),
            "{r}"
        );
    }
    for g in ["gap1", "gap2", "gap3"] {
        assert_eq!(state(g), 0, "{g}");
    }
    for r in ["row2", "row6", "row1"] {
        assert_eq!(state(r), 3, "{r}");
    }
    assert_eq!(state("release"), 5);
    assert_eq!(o.records.last().unwrap().telemetry.host_rejects, 0);
}

#[test]
fn handover_keys_are_checked() {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/handover.toml"),
    )
    .unwrap();
    let bad = text.replacen("holding = true\n", "holding = true\ngrip = 0.3\n", 1);
    let e = Scenario::from_toml(&bad, "test").unwrap_err().to_string();
    assert!(e.contains("grip"), "{e}");
    let bad = text.replacen("at = 2.0", "at = 0.7", 1);
    let e = Scenario::from_toml(&bad, "test").unwrap_err().to_string();
    assert!(e.contains("handover.phases[2].at"), "{e}");
    let bad = text.replacen(
        "metric = \"handover_tau.row4\"",
        "metric = \"handover_tau.row9\"",
        1,
    );
    let e = Scenario::from_toml(&bad, "test").unwrap_err().to_string();
    assert!(e.contains("handover_tau.row9"), "{e}");
}

#[test]
fn co_carry_around_an_obstacle_meets_its_criteria_and_the_plans_avoid_it() {
    check_all_criteria("co-carry-obstacle.toml");
    let s = load("co-carry-obstacle.toml");
    let o = run(&s, |_| {}).unwrap();
    let (ws, log) = o.assist.as_ref().expect("the planner's log");
    assert!(!log.applied.is_empty());
    // Every applied plan's sampled trajectory keeps the clearance, and the
    // planner grew trees for at least one of them (the post is in the way).
    for a in &log.applied {
        assert!(
            a.trajectory.iter().all(|p| ws.is_free(*p)),
            "t = {}",
            a.requested
        );
    }
    assert!(log.applied.iter().any(|a| a.stats.tree_vertices > 0));
    // The straight carry would have entered the clearance: the robot's
    // motion went around.
    let straight = o
        .records
        .iter()
        .map(|r| ws.distance([0.0, r.intended[1]]) - ws.clearance)
        .fold(f64::INFINITY, f64::min);
    assert!(straight < 0.0, "{straight}");
    assert!(o.metrics["assist_min_clearance"] >= 0.0);
    assert_eq!(o.metrics["assist_plans_late"], log.late as f64);
}
