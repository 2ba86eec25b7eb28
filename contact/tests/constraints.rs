//! Plans as minimum-jerk constraints (design §11): the kernel's generator,
//! run host side with the task space's 8 DoFs as the kernel runs it,
//! makes hand paths that never penetrate the outline and arrive along the
//! contact normal; rotations keep the grasp.

use std::path::Path;
use tandem_contact::constraints::{
    action_constraints, hand_dof, plan_constraints, sample_action, task_pose, DOF_HEIGHT,
    DOF_ROTATION, TASK_DOFS,
};
use tandem_contact::geometry::{self, clearance};
use tandem_contact::planner::{Action, Goal, Hand, Planner, PlannerConfig, State};
use tandem_contact::Object;
use tandem_kernel::trajectory::DofConstraint;

fn planner(name: &str) -> Planner {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/objects")
        .join(name);
    Planner::new(Object::from_file(&p).unwrap(), PlannerConfig::default()).unwrap()
}

/// Lateral offset from B's normal line allowed within the approach
/// distance of B (m).
const LATERAL: f64 = 1e-3;
/// Largest angle between the hand's velocity and −n_B over the closing
/// stretch (from approach/2 to approach/10 off the surface, deg).
const HEADING_DEG: f64 = 5.0;

struct Measured {
    min_clearance: f64,
    max_lateral: f64,
    max_heading_deg: f64,
}

/// Run a contact change and measure its path: the smallest signed
/// clearance from the outline over every 1 kHz sample; within the
/// approach distance of B the lateral offset from B's normal line; over
/// the closing stretch the heading error of the velocity against −n_B.
fn measure(p: &Planner, from: State, hand: Hand, to: usize) -> Measured {
    let a = match hand {
        Hand::Right => from.right,
        Hand::Left => from.left,
    };
    let action = Action::ChangeContact { hand, from: a, to };
    let ac = action_constraints(p, from, action, 0.9)
        .unwrap_or_else(|e| panic!("{from:?} {action:?}: {e}"));
    let start = task_pose(p, from, 0.9);
    let samples = sample_action(&start, &ac).unwrap();
    let i = hand_dof(hand);
    let kb = p.object().contacts[to];
    let c = p.config().approach;
    let mut m = Measured {
        min_clearance: f64::INFINITY,
        max_lateral: 0.0,
        max_heading_deg: 0.0,
    };
    for x in &samples {
        let q = [x[i].position, x[i + 1].position];
        // the hand is at A at first and at B at last: on the outline
        m.min_clearance = m.min_clearance.min(clearance(&p.object().outline, q).max(
            if geometry::norm(geometry::sub(q, kb.point)) < 1e-9 {
                0.0
            } else {
                f64::NEG_INFINITY
            },
        ));
        let d = geometry::sub(q, kb.point);
        let along = geometry::dot(d, kb.normal);
        if along <= c && geometry::norm(d) <= 1.5 * c {
            m.max_lateral = m.max_lateral.max(geometry::cross(kb.normal, d).abs());
            let v = [x[i].velocity, x[i + 1].velocity];
            if (0.1 * c..=0.5 * c).contains(&along) && geometry::norm(v) > 1e-3 {
                let cosang = geometry::dot(v, [-kb.normal[0], -kb.normal[1]]) / geometry::norm(v);
                m.max_heading_deg = m
                    .max_heading_deg
                    .max(cosang.clamp(-1.0, 1.0).acos().to_degrees());
            }
        }
        // everything but the moving hand holds still
        for d in (0..TASK_DOFS).filter(|&d| d != i && d != i + 1 && d != i + 2) {
            assert!(
                (x[d].position - start[d]).abs() < 1e-12,
                "{action:?}: dof {d} moved"
            );
        }
    }
    let last = samples.last().unwrap();
    assert!(
        (last[i].position - kb.point[0]).abs() < 1e-9
            && (last[i + 1].position - kb.point[1]).abs() < 1e-9
    );
    assert!(
        last[i].velocity.abs() < 1e-9 && last[i + 1].velocity.abs() < 1e-9,
        "at rest at B"
    );
    m
}

fn assert_good(what: &str, m: &Measured) {
    assert!(
        m.min_clearance >= -1e-9,
        "{what}: penetrates the outline by {} m",
        -m.min_clearance
    );
    assert!(
        m.max_lateral <= LATERAL,
        "{what}: {} m off B's normal line",
        m.max_lateral
    );
    assert!(
        m.max_heading_deg <= HEADING_DEG,
        "{what}: arrives {}° off the normal",
        m.max_heading_deg
    );
}

/// Every contact change between any two contacts of both shipped objects
/// (the other hand anywhere: the path is in the object frame), sampled at
/// 1 kHz from the kernel's generator.
#[test]
fn every_contact_change_stays_outside_and_arrives_along_the_normal() {
    for name in ["box.toml", "l-shape.toml"] {
        let p = planner(name);
        let n = p.object().contacts.len();
        let (mut worst_clear, mut worst_lat, mut worst_head) = (f64::INFINITY, 0.0f64, 0.0f64);
        for a in 0..n {
            for b in (0..n).filter(|&b| b != a) {
                let from = State {
                    angle: 0,
                    right: a,
                    left: (a + 1) % n,
                };
                let m = measure(&p, from, Hand::Right, b);
                assert_good(&format!("{name} {a} → {b}"), &m);
                worst_clear = worst_clear.min(m.min_clearance);
                worst_lat = worst_lat.max(m.max_lateral);
                worst_head = worst_head.max(m.max_heading_deg);
            }
        }
        eprintln!("{name}: min clearance {worst_clear:e} m, lateral ≤ {worst_lat:.2e} m, heading ≤ {worst_head:.3}°");
    }
}

/// The 180° plans of both objects as constraint sets: a contact change has
/// partial knots and one full constraint at B; a rotation turns the object
/// by one step with the hands fixed relative to it.
#[test]
fn plan_actions_become_constraints() {
    for name in ["box.toml", "l-shape.toml"] {
        let p = planner(name);
        let start = p.default_start().unwrap();
        let plan = p.plan(start, &Goal::angle(6)).unwrap();
        let acs = plan_constraints(&p, &plan.states, &plan.actions, 0.9).unwrap();
        assert_eq!(acs.len(), plan.actions.len());
        for (k, ac) in acs.iter().enumerate() {
            let s = plan.states[k];
            let t = plan.states[k + 1];
            let cs = ac.plan.constraints();
            let last = cs.last().unwrap();
            assert!((last.time - ac.duration).abs() < 1e-12);
            let end = task_pose(&p, t, 0.9);
            for (d, (dof, want)) in last.dofs.iter().zip(end).enumerate() {
                let DofConstraint::Full(st) = *dof else {
                    panic!("last constraint not full")
                };
                // the orientation may be unwrapped by 2π
                let diff = (st.position - want) / std::f64::consts::TAU;
                assert!(
                    (diff - diff.round()).abs() < 1e-12,
                    "{name} action {k} dof {d}"
                );
                assert_eq!((st.velocity, st.acceleration), (0.0, 0.0));
            }
            let samples = sample_action(&task_pose(&p, s, 0.9), ac).unwrap();
            match ac.action {
                Action::Rotate { from, to } => {
                    assert_eq!(cs.len(), 1);
                    let (a0, a1) = (from as f64 * p.step_rad(), to as f64 * p.step_rad());
                    for x in &samples {
                        let f = (x[DOF_ROTATION].position - a0) / (a1 - a0);
                        assert!((-1e-9..=1.0 + 1e-9).contains(&f), "rotation overshoots");
                        for d in 1..TASK_DOFS {
                            assert!((x[d].position - samples[0][d].position).abs() < 1e-12);
                        }
                        assert!((x[DOF_HEIGHT].position - 0.9).abs() < 1e-12);
                    }
                }
                Action::ChangeContact { .. } => {
                    assert!(cs.len() >= 5, "lift-off, via, two approach knots, arrival");
                    assert!(cs[..cs.len() - 1]
                        .iter()
                        .all(|c| c.dofs.iter().all(|d| !matches!(d, DofConstraint::Full(_)))));
                }
            }
        }
    }
}
