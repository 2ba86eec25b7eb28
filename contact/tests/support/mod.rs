//! Random objects, configurations and an independent statement of the
//! rules of seed 002 §IV for the planner tests.

#![allow(dead_code)]

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::collections::{BTreeMap, BinaryHeap};
use std::f64::consts::PI;
use tandem_contact::planner::{Goal, Planner, PlannerConfig, State, LEFT_OF_RIGHT_MARGIN};
use tandem_contact::Object;

/// A random case: a planner, a valid start and a goal.
pub struct Case {
    pub planner: Planner,
    pub start: State,
    pub goal: Goal,
}

fn fmt_pt(p: [f64; 2]) -> String {
    format!("[{:.6}, {:.6}]", p[0], p[1])
}

/// A random star-shaped polygon (convex or not) with random contacts,
/// written as an object file and loaded through the loader.
pub fn random_object(rng: &mut StdRng) -> Object {
    let n = rng.random_range(4..=8);
    // increasing angles round the origin with gaps of 1 … 3 parts: a
    // simple, star-shaped polygon
    let gaps: Vec<f64> = (0..n).map(|_| rng.random_range(1.0..3.0)).collect();
    let sum: f64 = gaps.iter().sum();
    let offset = rng.random_range(0.0..2.0 * PI);
    let angles: Vec<f64> = gaps
        .iter()
        .scan(0.0, |acc, g| {
            let a = *acc;
            *acc += g / sum * 2.0 * PI;
            Some(offset + a)
        })
        .collect();
    let outline: Vec<[f64; 2]> = angles
        .iter()
        .map(|a| {
            let r = rng.random_range(0.15..0.45);
            [r * a.cos(), r * a.sin()]
        })
        .collect();
    let com = [rng.random_range(-0.05..0.05), rng.random_range(-0.05..0.05)];
    let k = rng.random_range(6..=14);
    let mut contacts = Vec::new();
    for _ in 0..k {
        let e = rng.random_range(0..outline.len());
        let (a, b) = (outline[e], outline[(e + 1) % outline.len()]);
        let t = rng.random_range(0.1..0.9);
        let p = [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t];
        if contacts
            .iter()
            .all(|q: &[f64; 2]| (q[0] - p[0]).hypot(q[1] - p[1]) > 0.01)
        {
            contacts.push(p);
        }
    }
    let text = format!(
        "mass = {}\nfriction = {}\ncom = {}\noutline = [{}]\n{}",
        rng.random_range(2.0..15.0),
        rng.random_range(0.3..1.0),
        fmt_pt(com),
        outline
            .iter()
            .map(|p| fmt_pt(*p))
            .collect::<Vec<_>>()
            .join(", "),
        contacts
            .iter()
            .map(|p| format!("[[contacts]]\npoint = {}\n", fmt_pt(*p)))
            .collect::<String>()
    );
    Object::from_toml(&text, "random.toml").expect("a random object loads")
}

/// A random configuration around the defaults.
pub fn random_config(rng: &mut StdRng) -> PlannerConfig {
    let step = [30.0, 45.0, 60.0, 90.0][rng.random_range(0..4)];
    PlannerConfig {
        angle_step_deg: step,
        angle_limit_deg: step * rng.random_range(2..=8) as f64,
        min_hand_distance: rng.random_range(0.05..0.3),
        torque_limit: rng.random_range(1.0..30.0),
        load_share: rng.random_range(0.3..1.0),
        rotation_speed_deg: rng.random_range(10.0..60.0),
        hand_speed: rng.random_range(0.1..0.5),
        regrasp_time: rng.random_range(0.0..1.0),
        rotation_substeps: rng.random_range(1..=4),
        ..PlannerConfig::default()
    }
}

/// A random case whose start is valid (None if the object has no valid
/// grasp at 0°).
pub fn random_case(seed: u64) -> Option<Case> {
    let mut rng = StdRng::seed_from_u64(seed);
    let object = random_object(&mut rng);
    let config = random_config(&mut rng);
    let planner = Planner::new(object, config).expect("a valid config");
    let n = planner.object().contacts.len();
    let valid: Vec<State> = (0..n)
        .flat_map(|right| {
            (0..n).map(move |left| State {
                angle: 0,
                right,
                left,
            })
        })
        .filter(|s| planner.check_state(*s).is_ok())
        .collect();
    if valid.is_empty() {
        return None;
    }
    let start = valid[rng.random_range(0..valid.len())];
    let lim = planner.limit_steps();
    let goals = rng.random_range(1..=2);
    let goal = Goal {
        angles: (0..goals).map(|_| rng.random_range(-lim..=lim)).collect(),
    };
    Some(Case {
        planner,
        start,
        goal,
    })
}

/// The world position and outward normal of contact `c` at `angle` rad.
fn world(p: &Planner, c: usize, angle: f64) -> ([f64; 2], [f64; 2]) {
    let k = p.object().contacts[c];
    let (s, co) = angle.sin_cos();
    let r = |v: [f64; 2]| [co * v[0] - s * v[1], s * v[0] + co * v[1]];
    (r(k.point), r(k.normal))
}

/// The angle of `v` relative to straight up, in (−π, π].
fn from_up(v: [f64; 2]) -> f64 {
    // up is (0, 1): angle measured counter-clockwise from it
    let a = v[1].atan2(v[0]) - PI / 2.0;
    let mut a = a % (2.0 * PI);
    if a <= -PI {
        a += 2.0 * PI;
    }
    if a > PI {
        a -= 2.0 * PI;
    }
    a
}

/// Independent statement: can pushes in the two friction cones (around
/// −n, half-angle atan μ) sum to straight up? Angular intervals relative to
/// up: yes when one contains up, or rays on either side sum to less than π.
fn cones_hold_weight(n1: [f64; 2], n2: [f64; 2], mu: f64) -> bool {
    let alpha = mu.atan();
    let sides = |n: [f64; 2]| {
        let c = from_up([-n[0], -n[1]]);
        let (lo, hi) = (c - alpha, c + alpha);
        if lo <= 0.0 && hi >= 0.0 {
            return (Some(0.0), Some(0.0));
        }
        // the interval wrapped into (−π, π]: at most two pieces
        let mut pieces = vec![(lo.max(-PI), hi.min(PI))];
        if hi > PI {
            pieces.push((-PI, hi - 2.0 * PI));
        }
        if lo < -PI {
            pieces.push((lo + 2.0 * PI, PI));
        }
        // smallest angle on the counter-clockwise (+) and clockwise (−) side
        let mut pos: Option<f64> = None;
        let mut neg: Option<f64> = None;
        for (a, b) in pieces {
            if a > b {
                continue;
            }
            if a > 0.0 {
                pos = Some(pos.map_or(a, |p: f64| p.min(a)));
            }
            if b < 0.0 {
                neg = Some(neg.map_or(-b, |p: f64| p.min(-b)));
            }
        }
        (pos, neg)
    };
    let (p1, n1s) = sides(n1);
    let (p2, n2s) = sides(n2);
    if p1 == Some(0.0) || p2 == Some(0.0) {
        return true;
    }
    // rays on opposite sides of up, less than π apart, span it (1e-9: the
    // planner's own test is exact up to rounding)
    let ok =
        |p: Option<f64>, n: Option<f64>| matches!((p, n), (Some(p), Some(n)) if p + n < PI + 1e-9);
    ok(p1, n2s) || ok(p2, n1s)
}

/// Is a two-hand grasp valid at `angle` rad (left of right, distance,
/// support of the COM)?
fn grasp_ok(p: &Planner, right: usize, left: usize, angle: f64) -> bool {
    let cfg = p.config();
    let (pr, nr) = world(p, right, angle);
    let (pl, nl) = world(p, left, angle);
    pr[0] - pl[0] >= LEFT_OF_RIGHT_MARGIN
        && (pr[0] - pl[0]).hypot(pr[1] - pl[1]) >= cfg.min_hand_distance
        && pl[0] <= 0.0
        && pr[0] >= 0.0
        && cones_hold_weight(nr, nl, p.object().friction)
}

/// Every rule of seed 002 §IV on the edge `a → b`, stated independently of
/// the planner's code; `Err` names the broken rule.
pub fn edge_obeys_rules(p: &Planner, a: State, b: State) -> Result<(), String> {
    let cfg = p.config();
    let step = cfg.angle_step_deg.to_radians();
    let lim = p.limit_steps();
    if b.angle.abs() > lim {
        return Err("angle limit".into());
    }
    let rot = (b.angle - a.angle).abs() == 1 && a.right == b.right && a.left == b.left;
    let change = a.angle == b.angle && ((a.right != b.right) != (a.left != b.left));
    if !rot && !change {
        return Err("not one rotation step or one hand's contact change".into());
    }
    if rot {
        // both hands hold throughout the rotation
        for j in 0..=cfg.rotation_substeps {
            let t = a.angle as f64
                + (b.angle - a.angle) as f64 * j as f64 / cfg.rotation_substeps as f64;
            if !grasp_ok(p, a.right, a.left, t * step) {
                return Err(format!(
                    "grasp breaks during the rotation at {}°",
                    t * cfg.angle_step_deg
                ));
            }
        }
        return Ok(());
    }
    let stationary = if a.right != b.right { a.left } else { a.right };
    let (ps, ns) = world(p, stationary, a.angle as f64 * step);
    let mu = p.object().friction;
    // the angle between the upward force and the push −n at most atan μ
    let angle_off = (-ns[1]).clamp(-1.0, 1.0).acos();
    if angle_off > mu.atan() + 1e-9 {
        return Err("stationary hand's friction cone exceeded".into());
    }
    let w = p.object().mass * cfg.gravity * cfg.load_share;
    if w * ps[0].abs() > cfg.torque_limit + 1e-9 {
        return Err(format!(
            "partner torque {} N·m over the limit",
            w * ps[0].abs()
        ));
    }
    if !grasp_ok(p, b.right, b.left, b.angle as f64 * step) {
        return Err("the new grasp breaks a rule".into());
    }
    Ok(())
}

/// Cost-to-goal of every state from which the goal is reachable within
/// the states reachable from `start` (Dijkstra on the reversed graph).
pub fn cost_to_goal(p: &Planner, start: State, goal: &Goal) -> BTreeMap<State, u64> {
    let reach = p.reachable(start);
    let mut rev: BTreeMap<State, Vec<(State, u64)>> = BTreeMap::new();
    for s in &reach {
        for (t, c) in p.successors(*s) {
            rev.entry(t).or_default().push((*s, c));
        }
    }
    let mut dist = BTreeMap::new();
    let mut heap = BinaryHeap::new();
    for s in reach.iter().filter(|s| goal.angles.contains(&s.angle)) {
        dist.insert(*s, 0u64);
        heap.push(std::cmp::Reverse((0u64, *s)));
    }
    while let Some(std::cmp::Reverse((d, s))) = heap.pop() {
        if dist.get(&s).is_some_and(|&x| x < d) {
            continue;
        }
        for (u, c) in rev.get(&s).into_iter().flatten() {
            let nd = d + c;
            if dist.get(u).is_none_or(|&x| nd < x) {
                dist.insert(*u, nd);
                heap.push(std::cmp::Reverse((nd, *u)));
            }
        }
    }
    dist
}
