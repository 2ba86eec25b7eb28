//! The simulated serial arm (issue 18) against independent oracles: an
//! independent classic-DH forward kinematics written here from the arms'
//! published tables (not the kernel's modified-DH chain), central finite
//! differences for the joint loads (virtual work), and the scenarios' own
//! criteria in process.

// Matrix code reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use std::path::Path;
use tandem_hal::{DriveRequest, JointCommand};
use tandem_sim::inproc::Simulation;
use tandem_sim::plant::human::{HumanParams, Intent};
use tandem_sim::plant::{Plant, PlantParams};
use tandem_sim::robot::{Robot, RobotKind, RobotSection};
use tandem_sim::scenario::Scenario;

use std::f64::consts::FRAC_PI_2;

#[path = "support/arm_scenarios.rs"]
mod arm_scenarios;
use arm_scenarios::ARM_SCENARIOS;

/// Classic DH (d, a, α) of the KUKA LBR iiwa 14 R820 and the UR5e, as
/// published (the kernel's tables are the modified form of these).
const IIWA: [(f64, f64, f64); 7] = [
    (0.36, 0.0, -FRAC_PI_2),
    (0.0, 0.0, FRAC_PI_2),
    (0.42, 0.0, FRAC_PI_2),
    (0.0, 0.0, -FRAC_PI_2),
    (0.40, 0.0, -FRAC_PI_2),
    (0.0, 0.0, FRAC_PI_2),
    (0.126, 0.0, 0.0),
];
const UR5E: [(f64, f64, f64); 6] = [
    (0.1625, 0.0, FRAC_PI_2),
    (0.0, -0.425, 0.0),
    (0.0, -0.3922, 0.0),
    (0.1333, 0.0, FRAC_PI_2),
    (0.0997, 0.0, -FRAC_PI_2),
    (0.0996, 0.0, 0.0),
];

type M4 = [[f64; 4]; 4];

fn mul(a: &M4, b: &M4) -> M4 {
    let mut c = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            c[i][j] = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// Flange transform by classic DH: Rz(θ) Tz(d) Tx(a) Rx(α) per joint.
fn fk(table: &[(f64, f64, f64)], q: &[f64]) -> M4 {
    let mut m: M4 = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    for (&(d, a, al), &t) in table.iter().zip(q) {
        let (st, ct, sa, ca) = (t.sin(), t.cos(), al.sin(), al.cos());
        let row: M4 = [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ];
        m = mul(&m, &row);
    }
    m
}

fn scenario(file: &str) -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios")
            .join(file),
    )
    .unwrap()
}

fn hold(plant: &Plant, q: &[f64]) -> Vec<JointCommand> {
    (0..plant.joints())
        .map(|j| JointCommand {
            position: q[j],
            velocity: 0.0,
            request: DriveRequest::EnableOperation,
        })
        .collect()
}

/// An arm held at its start under a constant push at the flange (no object
/// mass): each drive's effort is −F·∂p/∂q_j (virtual work, by central
/// differences of the independent FK), the sensor measures Rᵀ F with R the
/// independent FK's rotation, and the plant's pose is the independent FK's
/// flange position and heading.
fn loads_and_sensor(
    kind: RobotKind,
    table: &[(f64, f64, f64)],
    start: [f64; 4],
    posture: Vec<f64>,
) {
    let section = RobotSection {
        kind,
        posture_deg: Some(posture),
    };
    let robot = Robot::resolve(&section, &start).unwrap();
    let force = [12.0, -7.0, 25.0, 0.0];
    let human = HumanParams {
        intent: Intent::ConstantForce {
            force,
            start: 0.0,
            duration: 100.0,
        },
        tremor_amplitude: 0.0,
        ..HumanParams::default()
    };
    let params = PlantParams {
        object_mass: 0.0,
        start,
        ..PlantParams::default()
    };
    let mut plant = Plant::enabled_robot(params, human, 1, &robot);
    let cmds = hold(&plant, &robot.start_joints);
    for _ in 0..1500 {
        plant.step(&cmds, 1e-3);
    }
    let q = plant.joint_positions();
    let m = fk(table, &q);
    // Pose: position and heading of the independent FK.
    let pose = plant.pose();
    for i in 0..3 {
        assert!((pose[i] - m[i][3]).abs() < 1e-12, "{kind:?} pose[{i}]");
    }
    assert!(
        (pose[3] - m[1][0].atan2(m[0][0])).abs() < 1e-12,
        "{kind:?} heading"
    );
    // Joint loads: virtual work.
    let h = 1e-6;
    let fb = plant.feedback();
    for j in 0..q.len() {
        let (mut qp, mut qm) = (q.clone(), q.clone());
        qp[j] += h;
        qm[j] -= h;
        let (a, b) = (fk(table, &qp), fk(table, &qm));
        let tau: f64 = (0..3)
            .map(|i| force[i] * (a[i][3] - b[i][3]) / (2.0 * h))
            .sum();
        let effort = fb[j].effort;
        assert!(
            (effort + tau).abs() < 1e-3 * (1.0 + tau.abs()),
            "{kind:?} joint {j}: effort {effort} vs −F·∂p/∂q = {}",
            -tau
        );
        // At rest: the drive's own terms (m a + b v) are negligible.
        assert!(fb[j].velocity.abs() < 1e-6);
    }
    // Sensor: Rᵀ F at the flange, no torque.
    let w = plant.sensor_truth();
    for i in 0..3 {
        let f: f64 = (0..3).map(|k| m[k][i] * force[k]).sum();
        assert!((w.force[i] - f).abs() < 1e-9, "{kind:?} sensor force[{i}]");
        assert!(w.torque[i].abs() < 1e-12);
    }
}

#[test]
fn the_iiwa_plant_loads_its_joints_by_virtual_work_and_senses_at_the_flange() {
    loads_and_sensor(
        RobotKind::Iiwa,
        &IIWA,
        [0.55, -0.2, 0.45, FRAC_PI_2],
        vec![0.0, 30.0, 0.0, -60.0, 0.0, 90.0, 90.0],
    );
}

#[test]
fn the_ur5e_plant_loads_its_joints_by_virtual_work_and_senses_at_the_flange() {
    loads_and_sensor(
        RobotKind::Ur5e,
        &UR5E,
        [-0.5, 0.0, 0.4, FRAC_PI_2],
        vec![-19.446, -76.594, 121.242, -224.648, -70.554, 0.0],
    );
}

/// Every arm scenario meets its criteria in process (the same criteria as
/// the gantry's co-carry and co-manipulation, and the wrist scenario's), and
/// the co-manipulation orderings hold (seed 004 Fig. 15: the forests need
/// less force than the admittance).
#[test]
fn every_arm_scenario_meets_its_criteria_in_process() {
    for file in ARM_SCENARIOS {
        let s = scenario(file);
        let mut mean_force = std::collections::BTreeMap::new();
        for (variant, v) in s.expand() {
            let o = tandem_sim::scenario::run::run(&v, |_| {}).unwrap();
            assert_eq!(o.failure, None, "{}", v.name);
            for c in &o.verdicts {
                assert!(
                    c.pass,
                    "{}: {} = {} violates {:?}",
                    v.name, c.criterion.metric, c.value, c.criterion
                );
            }
            if let Some(n) = variant {
                mean_force.insert(n, o.metrics["mean_force"]);
            }
        }
        for o in &s.orderings {
            let vals: Vec<f64> = o.ascending.iter().map(|n| mean_force[n]).collect();
            assert!(
                vals.windows(2).all(|w| w[0] < w[1]),
                "{file}: {} {:?} = {vals:?}",
                o.metric,
                o.ascending
            );
        }
    }
}

/// Solve the 6 × 6 system `J x = v` (columns `cols`) by Gaussian
/// elimination with partial pivoting; `None` when singular to rounding.
fn solve6(cols: &[[f64; 6]], v: &[f64; 6]) -> Option<[f64; 6]> {
    let mut m: Vec<Vec<f64>> = (0..6)
        .map(|r| (0..6).map(|c| cols[c][r]).chain([v[r]]).collect())
        .collect();
    for k in 0..6 {
        let p = (k..6).max_by(|&x, &y| m[x][k].abs().total_cmp(&m[y][k].abs()))?;
        m.swap(p, k);
        if m[k][k].abs() < 1e-14 {
            return None;
        }
        for r in 0..6 {
            if r != k {
                let f = m[r][k] / m[k][k];
                for c in k..7 {
                    m[r][c] -= f * m[k][c];
                }
            }
        }
    }
    Some(std::array::from_fn(|i| m[i][6] / m[i][i]))
}

/// The wrist scenario shows the damping at work: near the alignment the
/// exact (undamped) inverse of the commanded flange twist — the kernel's
/// commanded task velocity with the tilt held, at the commanded joints —
/// asks a joint for more than its speed limit, while the kernel's damped
/// command never exceeds any limit.
#[test]
fn near_the_wrist_alignment_the_damping_caps_what_the_exact_inverse_would_command() {
    let s = scenario("ur5e-wrist-singularity.toml");
    let o = tandem_sim::scenario::run::run(&s, |_| {}).unwrap();
    let chain = s.robot().unwrap().chain.unwrap();
    let vmax: Vec<f64> = chain.limits().iter().map(|l| l.velocity_max).collect();
    let (mut undamped, mut damped): (f64, f64) = (0.0, 0.0);
    for w in o.records.windows(2) {
        let (a, b) = (&w[0].telemetry, &w[1].telemetry);
        if a.state != tandem_hal::msg::KernelState::Active as u8 {
            continue;
        }
        let dt = (b.tick - a.tick) as f64 * 1e-3;
        let (_, cols) = chain.forward_jacobian(&a.q_cmd[..6]).unwrap();
        let v = a.v_cmd;
        let twist = [v[0], v[1], v[2], 0.0, 0.0, v[3]];
        if let Some(qd) = solve6(&cols, &twist) {
            for i in 0..6 {
                undamped = undamped.max(qd[i].abs() / vmax[i]);
            }
        }
        for i in 0..6 {
            damped = damped.max((b.q_cmd[i] - a.q_cmd[i]).abs() / (dt * vmax[i]));
        }
    }
    assert!(o.metrics["min_manipulability"] < 0.01);
    assert!(o.metrics["damped_time"] > 0.5);
    assert!(
        undamped > 1.0,
        "the exact inverse stays within the limits: {undamped}"
    );
    assert!(
        damped <= 1.0,
        "a damped command exceeds a speed limit: {damped}"
    );
    eprintln!("undamped {undamped:.3} damped {damped:.3}");
}

#[test]
fn arm_scenario_errors_name_the_key() {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/ur5e-co-carry-lateral.toml"),
    )
    .unwrap();
    let cases: [(&str, &str, &str); 5] = [
        (
            "kind = \"ur5e\"",
            "kind = \"puma\"",
            "unknown variant `puma`",
        ),
        (
            "posture_deg = [0.0, -90.0, 90.0, -90.0, -90.0, 0.0]",
            "posture_deg = [0.0, -90.0, 90.0, -90.0, -90.0]",
            "robot.posture_deg: the ur5e has 6 joints, got 5 angles",
        ),
        (
            "posture_deg = [0.0, -90.0, 90.0, -90.0, -90.0, 0.0]",
            "posture_deg = [0.0, -90.0, 400.0, -90.0, -90.0, 0.0]",
            "robot.posture_deg[2]: 400° is outside joint 3's limits",
        ),
        (
            "start = [-0.45, -0.3, 0.35, 1.5707963267948966]",
            "start = [-2.45, -0.3, 0.35, 1.5707963267948966]",
            "plant.start: the ur5e cannot reach",
        ),
        (
            "[kernel]",
            "[plant.drive]\nomega = 100.0\n\n[kernel]",
            "plant.drive: an arm's drives come from its joint table",
        ),
    ];
    for (from, to, want) in cases {
        assert!(base.contains(from), "{from}");
        let text = base.replacen(from, to, 1);
        let e = format!("{:#}", Scenario::from_toml(&text, "arm.toml").unwrap_err());
        assert!(e.contains(want), "{to}: {e}");
    }
}

/// An orientation plan needs an arm with its orientation stage: refused by
/// name on the gantry and with the stage off; bad waypoints are refused.
#[test]
fn orientation_plan_errors_name_the_key() {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/iiwa-carry-and-turn.toml"),
    )
    .unwrap();
    let needs = "events[1].plan.orientation: an orientation plan needs an arm";
    let cases: [(&str, &str, &str); 4] = [
        ("[kernel.orientation]\nenabled = true", "", needs),
        (
            "kind = \"iiwa\"",
            "kind = \"gantry\"",
            "robot.posture_deg: the gantry has no posture",
        ),
        (
            "{ time = 2.0, rotation = [0.0, 0.3, 0.0] }",
            "{ time = 0.0, rotation = [0.0, 0.3, 0.0] }",
            "events[1].plan.orientation[0].time: must be finite and later",
        ),
        (
            "{ time = 2.0, rotation = [0.0, 0.3, 0.0] }",
            "{ time = 2.0, rotation = [0.0, nan, 0.0] }",
            "[events[1].plan.orientation[0]] rotation[1] = NaN: outside the plausible range",
        ),
    ];
    for (from, to, want) in cases {
        assert!(base.contains(from), "{from}");
        let text = base.replacen(from, to, 1);
        let e = format!("{:#}", Scenario::from_toml(&text, "turn.toml").unwrap_err());
        assert!(e.contains(want), "{to}: {e}");
    }
    // The layout-3 message: one full constraint per waypoint, at rest.
    let s = scenario("iiwa-carry-and-turn.toml");
    let p = s.events[1].plan.as_ref().unwrap();
    let mut seq = 4;
    let m = tandem_sim::scenario::run::plan_messages(&mut seq, p).unwrap();
    assert_eq!(
        (m.len(), seq),
        (1, 5),
        "an orientation-only plan is one message"
    );
    let m = m[0];
    assert_eq!(m.layout, tandem_hal::msg::plan_layout::ORIENTATION);
    assert_eq!(
        (m.n_dofs, m.n_constraints, m.mode, m.sequence),
        (3, 1, 255, 5)
    );
    let c = m.constraints[0];
    assert_eq!(c.time, 2.0);
    assert_eq!(&c.position[..4], &[0.0, 0.3, 0.0, 0.0]);
    assert_eq!(&c.kind[..4], &[2, 2, 2, 0]);
    assert!(c
        .velocity
        .iter()
        .chain(c.acceleration.iter())
        .all(|v| *v == 0.0));
}

/// A recorded session (the firmware replay's input) is the gantry's: an
/// arm scenario is refused by name instead of recorded wrong.
#[test]
fn an_arm_session_is_not_recorded() {
    let s = scenario("iiwa-co-carry-lateral.toml");
    let e = format!(
        "{:#}",
        tandem_sim::scenario::run::record(&s, 100).unwrap_err()
    );
    assert!(e.contains("robot.kind = \"iiwa\" is not recorded"), "{e}");
}

#[test]
fn the_arm_simulation_starts_at_the_scenario_start() {
    let s = scenario("iiwa-co-manipulation.toml");
    let robot = s.robot().unwrap();
    let sim = Simulation::for_robot(s.kernel, &robot, s.plant, s.human.clone(), s.seed).unwrap();
    let p = sim.plant.pose();
    for i in 0..4 {
        assert!((p[i] - s.plant.start[i]).abs() < 1e-8);
    }
}

/// The 6-D task space end to end (`iiwa-tilt.toml`): the commanded tilt of
/// the tool axis follows the rotational admittance M ω̇ + D ω = τ(t) of the
/// partner's twist profile, solved here densely (RK4, 0.1 ms) with the
/// force pipeline's torque deadband taken off τ — an independent reference
/// of what the kernel's orientation stage integrates on SO(3) from the
/// simulated sensor at the flange.
#[test]
fn the_tilt_follows_the_rotational_admittance() {
    let s = scenario("iiwa-tilt.toml");
    let o = tandem_sim::scenario::run::run(&s, |_| {}).unwrap();
    assert!(o.verdicts.iter().all(|v| v.pass));
    let chain = s.robot().unwrap().chain.unwrap();
    let axis = s.kernel.orientation.admittance.axes[0];
    let m = axis.mass;
    let tandem_kernel::admittance::Damping::Coefficient(d) = axis.damping else {
        panic!("the scenario gives D directly");
    };
    let delta = s.kernel.force.deadband[3];
    let tau = |t: f64| -> f64 {
        let v: f64 = s.human.twist.iter().map(|w| w.at(t)[0]).sum();
        v.signum() * (v.abs() - delta).max(0.0)
    };
    // Reference: θ, ω from t = 0 (the twist starts after the enable).
    let h = 1e-4;
    let f = |t: f64, w: f64| (tau(t) - d * w) / m;
    let mut reference = Vec::new();
    let (mut th, mut w, mut t) = (0.0f64, 0.0f64, 0.0f64);
    while t < s.duration {
        reference.push((t, th));
        let k1 = f(t, w);
        let k2 = f(t + h / 2.0, w + h / 2.0 * k1);
        let k3 = f(t + h / 2.0, w + h / 2.0 * k2);
        let k4 = f(t + h, w + h * k3);
        th += h / 6.0 * (w + 2.0 * (w + h / 2.0 * k1) + 2.0 * (w + h / 2.0 * k2) + (w + h * k3));
        w += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        t += h;
    }
    let theta_at = |t: f64| reference[((t / h).round() as usize).min(reference.len() - 1)].1;
    let z0 = {
        let (p, _) = chain
            .forward_jacobian(&o.records[0].telemetry.q_cmd[..7])
            .unwrap();
        [p.rotation[(0, 2)], p.rotation[(1, 2)], p.rotation[(2, 2)]]
    };
    let peak = theta_at(3.0);
    assert!(peak > 0.3, "reference tilt {peak}");
    let mut worst: f64 = 0.0;
    for r in &o.records {
        let (p, _) = chain.forward_jacobian(&r.telemetry.q_cmd[..7]).unwrap();
        let z = [p.rotation[(0, 2)], p.rotation[(1, 2)], p.rotation[(2, 2)]];
        // Signed tilt about world x: z turns from z0 towards −y for +τ_x.
        let cross_x = z0[1] * z[2] - z0[2] * z[1];
        let dot = z0[0] * z[0] + z0[1] * z[1] + z0[2] * z[2];
        let theta = cross_x.atan2(dot);
        worst = worst.max((theta - theta_at(r.t)).abs());
    }
    // The force low-pass (5 ms of lag), the limiter's approach lag and the
    // sensor noise, against a 0.33 rad swing (measured: 1.0e-3 rad).
    assert!(worst < 0.01 * peak, "worst |θ − θ_ref| = {worst} of {peak}");
    eprintln!("tilt: peak {peak:.4} rad, worst deviation {worst:.2e} rad");
}
