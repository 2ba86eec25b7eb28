//! Plans as minimum-jerk constraints (design §11, seed 002 §V, Fig. 4–5).
//!
//! The task space is object-centred (seed 002 Fig. 4), [`TASK_DOFS`] = 8
//! DoFs of the kernel's [`Generator`]:
//!
//! | DoF | meaning |
//! |---|---|
//! | 0 | object rotation φ (rad) about the fixed axis through the COM |
//! | 1, 2, 3 | left hand relative to the object: u, z (m), orientation ψ (rad) |
//! | 4, 5, 6 | right hand relative to the object: u, z (m), orientation ψ (rad) |
//! | 7 | object height (m) |
//!
//! A hand's pose relative to the object is its contact point and, as
//! orientation, the direction it pushes (the inward normal). Each action
//! becomes one constraint set, times relative to the action's start:
//!
//! - **rotation**: one full constraint at the action's end, φ at the next
//!   angle at rest; the hands (relative to the object) and the height are
//!   held by full constraints at their values;
//! - **contact change A → B** (Fig. 5): a partial constraint lifting the hand
//!   off along A's normal, a partial constraint that curves the path away
//!   from the object, two partial constraints on B's normal line (at
//!   2·approach and approach) so that the hand arrives along the normal
//!   without slip, and the full constraint at B at rest; everything else is
//!   held by that full constraint.

use crate::geometry::{self, Vec2};
use crate::planner::{Action, Hand, Planner, State};
use tandem_kernel::trajectory::{
    Constraint, DofConstraint, DofLimits, DofState, Generator, GeneratorConfig, LimitPolicy, Plan,
    PlanEvent,
};

/// DoFs of the object-centred task space.
pub const TASK_DOFS: usize = 8;
/// Constraints per action at most: a contact change subdivides its path
/// (design §11) to use up to all of them.
pub const ACTION_CONSTRAINTS: usize = 16;
/// DoF index of the object rotation.
pub const DOF_ROTATION: usize = 0;
/// DoF index of the object height.
pub const DOF_HEIGHT: usize = 7;

/// The first DoF (u) of a hand's pose; z and ψ follow.
pub const fn hand_dof(hand: Hand) -> usize {
    match hand {
        Hand::Left => 1,
        Hand::Right => 4,
    }
}

/// The generator that runs these constraints.
pub type TaskGenerator = Generator<TASK_DOFS, ACTION_CONSTRAINTS>;

/// One action's constraint set.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionConstraints {
    /// The action.
    pub action: Action,
    /// Its duration (s): the planner's cost.
    pub duration: f64,
    /// The constraint set, times relative to the action's start.
    pub plan: Plan<TASK_DOFS, ACTION_CONSTRAINTS>,
    /// For a contact change: the moving hand's path in the object frame
    /// (lift-off, via points, far and near approach, arrival; the
    /// constraints subdivide it).
    pub path: Vec<Vec2>,
}

/// Why an action could not be turned into constraints.
#[derive(Debug, Clone, PartialEq)]
pub enum ConstraintError {
    /// The kernel refused the constraint set.
    Plan(tandem_kernel::trajectory::PlanError),
    /// No via point found that keeps the sampled path outside the outline.
    NoClearPath {
        /// The hand.
        hand: Hand,
        /// From contact.
        from: usize,
        /// To contact.
        to: usize,
    },
}

impl std::fmt::Display for ConstraintError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ConstraintError::Plan(e) => write!(f, "the trajectory generator refused the constraints: {e}"),
            ConstraintError::NoClearPath { hand, from, to } => write!(
                f,
                "no collision-free path for the {} hand from contact {from} to {to} (the outline is too non-convex there)",
                hand.name()
            ),
        }
    }
}

impl std::error::Error for ConstraintError {}

/// The task-space pose (positions) of a state at `height`.
pub fn task_pose(planner: &Planner, s: State, height: f64) -> [f64; TASK_DOFS] {
    let mut x = [0.0; TASK_DOFS];
    x[DOF_ROTATION] = s.angle as f64 * planner.step_rad();
    for (hand, c) in [(Hand::Left, s.left), (Hand::Right, s.right)] {
        let k = planner.object().contacts[c];
        let i = hand_dof(hand);
        x[i] = k.point[0];
        x[i + 1] = k.point[1];
        x[i + 2] = (-k.normal[1]).atan2(-k.normal[0]);
    }
    x[DOF_HEIGHT] = height;
    x
}

/// Limits for the task-space generator that the default planner timing
/// stays within (the check runs the real generator with `Reject`).
pub fn default_limits() -> [DofLimits; TASK_DOFS] {
    let lin = DofLimits {
        velocity: 2.0,
        acceleration: 20.0,
        jerk: 500.0,
    };
    let ang = DofLimits {
        velocity: 6.0,
        acceleration: 60.0,
        jerk: 1500.0,
    };
    [ang, lin, lin, ang, lin, lin, ang, lin]
}

fn unwrap_near(angle: f64, reference: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    angle - ((angle - reference) / tau).round() * tau
}

/// The constraint set of one action from state `from` (object height
/// `height`). A contact change's via point is pushed outward until the
/// sampled trajectory keeps at least `approach / 4` outside the outline
/// (checked by running the generator).
pub fn action_constraints(
    planner: &Planner,
    from: State,
    action: Action,
    height: f64,
) -> Result<ActionConstraints, ConstraintError> {
    let duration = planner.action_cost(&action) as f64 * 1e-6;
    let start = task_pose(planner, from, height);
    match action {
        Action::Rotate { to, .. } => {
            let mut end = start;
            end[DOF_ROTATION] = to as f64 * planner.step_rad();
            let plan = Plan::new(&[Constraint::full(duration, end.map(DofState::at))])
                .map_err(ConstraintError::Plan)?;
            Ok(ActionConstraints {
                action,
                duration,
                plan,
                path: Vec::new(),
            })
        }
        Action::ChangeContact {
            hand,
            from: a,
            to: b,
        } => {
            let obj = planner.object();
            let c = planner.config().approach;
            let kb = obj.contacts[b];
            let mut end = start;
            let i = hand_dof(hand);
            end[i] = kb.point[0];
            end[i + 1] = kb.point[1];
            end[i + 2] = unwrap_near((-kb.normal[1]).atan2(-kb.normal[0]), start[i + 2]);
            for k in 2..=OFFSET_TRIES + 1 {
                let path = if k == 2 {
                    planner.hand_path(a, b).map(<[Vec2]>::to_vec)
                } else {
                    crate::path::hand_path(obj, a, b, c, k as f64 * c)
                };
                let Some(path) = path else { break };
                let ac =
                    change_constraints(action, duration, &end, i, obj.contacts[a].point, path)?;
                if min_clearance(planner, &start, &ac, i, a, b)? >= c / 4.0 {
                    return Ok(ac);
                }
            }
            Err(ConstraintError::NoClearPath {
                hand,
                from: a,
                to: b,
            })
        }
    }
}

/// Further partial knots on B's normal line between B + c·n_B and B, as
/// fractions of c: they keep the last stretch of the approach on the line.
pub const CLOSING_KNOTS: [f64; 1] = [0.5];

/// Hull offsets tried for a contact change: 2c, 3c, … (c = approach).
pub const OFFSET_TRIES: usize = 3;

/// The constraint set of a contact change along `path` (`[lift, vias…,
/// far, near, B]`): partial knots at times proportional to the arc length
/// from A, the full constraint `end` at `duration`.
fn change_constraints(
    action: Action,
    duration: f64,
    end: &[f64; TASK_DOFS],
    i: usize,
    from: Vec2,
    path: Vec<Vec2>,
) -> Result<ActionConstraints, ConstraintError> {
    // The partial knots: the path from the lift-off to B + 2c·n_B
    // subdivided evenly (a long segment between two partial knots lets the
    // minimum-jerk curve swing wide), then the two approach knots.
    let (route, approach) = path.split_at(path.len() - 2);
    let (near, b) = (approach[0], approach[1]);
    let closing: Vec<Vec2> = CLOSING_KNOTS
        .iter()
        .map(|f| geometry::add(b, geometry::scale(geometry::sub(near, b), *f)))
        .collect();
    let mut knots = subdivide(route, ACTION_CONSTRAINTS - 2 - closing.len());
    knots.push(near);
    knots.extend_from_slice(&closing);
    let mut full = vec![from];
    full.extend_from_slice(&knots);
    full.push(b);
    // Time along the path: proportional to the arc length (a slower
    // lift-off or approach makes the hand overshoot where the speed changes).
    let weighted: Vec<f64> = full
        .windows(2)
        .map(|w| geometry::norm(geometry::sub(w[1], w[0])))
        .collect();
    let total: f64 = weighted.iter().sum();
    let mut cs = Vec::with_capacity(knots.len() + 1);
    let mut s = 0.0;
    for (k, p) in knots.iter().enumerate() {
        s += weighted[k];
        let mut con = Constraint::<TASK_DOFS>::free(duration * s / total);
        con.dofs[i] = DofConstraint::Partial { position: p[0] };
        con.dofs[i + 1] = DofConstraint::Partial { position: p[1] };
        cs.push(con);
    }
    cs.push(Constraint::full(duration, end.map(DofState::at)));
    let plan = Plan::new(&cs).map_err(ConstraintError::Plan)?;
    Ok(ActionConstraints {
        action,
        duration,
        plan,
        path,
    })
}

/// Longest piece (m) of a contact change's route between two partial knots
/// when the capacity allows: shorter pieces pin the polyline's corners
/// and raise the jerk, longer ones let the curve swing wide.
pub const KNOT_SPACING: f64 = 0.1;

/// At most `max` points along the polyline `route` (its vertices kept),
/// each segment cut into equal pieces of at most [`KNOT_SPACING`], or as
/// short as `max` allows.
fn subdivide(route: &[Vec2], max: usize) -> Vec<Vec2> {
    let lens: Vec<f64> = route
        .windows(2)
        .map(|w| geometry::norm(geometry::sub(w[1], w[0])))
        .collect();
    let mut h = KNOT_SPACING;
    loop {
        let counts: Vec<usize> = lens
            .iter()
            .map(|l| ((l / h - 1e-9).ceil() as usize).max(1))
            .collect();
        if counts.iter().sum::<usize>() < max || counts.iter().all(|&c| c == 1) {
            let mut out = vec![route[0]];
            for (w, n) in route.windows(2).zip(counts) {
                for j in 1..=n {
                    out.push(geometry::add(
                        w[0],
                        geometry::scale(geometry::sub(w[1], w[0]), j as f64 / n as f64),
                    ));
                }
            }
            return out;
        }
        h *= 1.25;
    }
}

/// The smallest clearance of the sampled hand path from the outline,
/// outside the approach distance of both contacts (there the approach
/// lines decide, checked by the tests).
fn min_clearance(
    planner: &Planner,
    start: &[f64; TASK_DOFS],
    ac: &ActionConstraints,
    i: usize,
    a: usize,
    b: usize,
) -> Result<f64, ConstraintError> {
    let obj = planner.object();
    let c = planner.config().approach;
    let (pa, pb) = (obj.contacts[a].point, obj.contacts[b].point);
    Ok(sample_action(start, ac)?
        .iter()
        .map(|x| {
            let p = [x[i].position, x[i + 1].position];
            if geometry::norm(geometry::sub(p, pb)) < c || geometry::norm(geometry::sub(p, pa)) < c
            {
                f64::INFINITY
            } else {
                geometry::clearance(&obj.outline, p)
            }
        })
        .fold(f64::INFINITY, f64::min))
}

/// Every action of a plan as constraints, in order (the first from the
/// plan's start).
pub fn plan_constraints(
    planner: &Planner,
    states: &[State],
    actions: &[Action],
    height: f64,
) -> Result<Vec<ActionConstraints>, ConstraintError> {
    states
        .iter()
        .zip(actions)
        .map(|(s, a)| action_constraints(planner, *s, *a, height))
        .collect()
}

/// Run the kernel's generator on one action as the kernel does — the plan
/// applied from rest at `start`, a 200 Hz step every 5 ms, a sample every
/// 1 ms — until the end of the action; returns the 1 kHz samples (the
/// first is `start`).
pub fn sample_action(
    start: &[f64; TASK_DOFS],
    ac: &ActionConstraints,
) -> Result<Vec<[DofState; TASK_DOFS]>, ConstraintError> {
    let config = GeneratorConfig::new(ac.duration + 1.0, default_limits(), LimitPolicy::Reject)
        .map_err(|_| {
            ConstraintError::Plan(tandem_kernel::trajectory::PlanError::NumericalFailure { dof: 0 })
        })?;
    let mut g = TaskGenerator::new(config, start.map(DofState::at));
    g.reset_at(start.map(DofState::at), 0.0);
    match g.apply_at(ac.plan, 0.0) {
        PlanEvent::Applied | PlanEvent::Stretched { .. } | PlanEvent::None => {}
        PlanEvent::Rejected(e) => return Err(ConstraintError::Plan(e)),
    }
    let ticks = (ac.duration * 1000.0).ceil() as usize;
    let mut out = Vec::with_capacity(ticks + 1);
    for k in 0..=ticks {
        if k > 0 && k % 5 == 0 {
            g.step();
        }
        out.push(g.sample((k % 5) as f64 * 1e-3));
    }
    Ok(out)
}

/// An action's constraint set as a planner message in plan layout 2 (the
/// object task, design §11): [`TASK_DOFS`] DoFs, every position an offset
/// from `origin` (the task pose at the start of the session, where the
/// kernel's object task starts), mode unchanged, no targets.
pub fn plan_message(
    ac: &ActionConstraints,
    origin: &[f64; TASK_DOFS],
    sequence: u32,
    stamp: tandem_kernel::hal::Instant,
) -> tandem_kernel::hal::msg::PlannerMessage {
    use tandem_kernel::hal::msg::{constraint_kind, plan_layout, PlannerMessage};
    let mut m = PlannerMessage {
        stamp,
        sequence,
        mode: 255,
        layout: plan_layout::DOFS,
        n_dofs: TASK_DOFS as u8,
        n_constraints: ac.plan.len() as u8,
        ..PlannerMessage::default()
    };
    for (slot, c) in m.constraints.iter_mut().zip(ac.plan.constraints()) {
        slot.time = c.time;
        for (d, (dof, o)) in c.dofs.iter().zip(origin).enumerate() {
            let (kind, p, v, a) = match *dof {
                DofConstraint::Free => (constraint_kind::FREE, 0.0, 0.0, 0.0),
                DofConstraint::Partial { position } => {
                    (constraint_kind::PARTIAL, position - o, 0.0, 0.0)
                }
                DofConstraint::Full(s) => (
                    constraint_kind::FULL,
                    s.position - o,
                    s.velocity,
                    s.acceleration,
                ),
            };
            if let (Some(k), Some(pp), Some(vv), Some(aa)) = (
                slot.kind.get_mut(d),
                slot.position.get_mut(d),
                slot.velocity.get_mut(d),
                slot.acceleration.get_mut(d),
            ) {
                *k = kind;
                *pp = p;
                *vv = v;
                *aa = a;
            }
        }
    }
    m
}
