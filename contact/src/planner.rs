//! The A* contact-change planner (design §11, seed 002 §IV).
//!
//! A search state is `(angle, right, left)` (seed 002 Fig. 3): the object's
//! rotation in multiples of [`PlannerConfig::angle_step_deg`] about the
//! fixed axis through its COM, and the contact point each hand holds.
//! An edge is either a rotation by one step with both hands holding, or one
//! hand moving to another contact point at a fixed angle. Every edge obeys
//! the rules of [`Rule`]; its cost is the movement time in µs. The
//! heuristic, the remaining angle to the nearest goal angle at the
//! rotation speed, is admissible and monotone, so A* (the `pathfinding`
//! crate) returns an optimal plan.

use crate::geometry::{self, Vec2};
use crate::object::Object;
use serde::Deserialize;
use std::cell::Cell;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fmt;

/// Which hand.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub enum Hand {
    /// The robot's right hand.
    Right,
    /// The robot's left hand.
    Left,
}

impl Hand {
    /// "right" or "left".
    pub const fn name(self) -> &'static str {
        match self {
            Hand::Right => "right",
            Hand::Left => "left",
        }
    }
}

/// A search state (seed 002 Fig. 3).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub struct State {
    /// Object rotation in angle steps (counter-clockwise as the robot sees it).
    pub angle: i32,
    /// Contact index of the right hand.
    pub right: usize,
    /// Contact index of the left hand.
    pub left: usize,
}

/// One step of a plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Action {
    /// Rotate the object by one angle step, both hands holding.
    Rotate {
        /// Angle (steps) before.
        from: i32,
        /// Angle (steps) after (`from ± 1`).
        to: i32,
    },
    /// Move one hand from one contact point to another.
    ChangeContact {
        /// The moving hand.
        hand: Hand,
        /// Contact index before.
        from: usize,
        /// Contact index after.
        to: usize,
    },
}

/// How far (m) the left hand must at least be to the left of the right
/// hand (horizontally): hands stacked one above the other do not count.
pub const LEFT_OF_RIGHT_MARGIN: f64 = 1e-3;

/// The rules of seed 002 §IV that a state or an edge can break. (Two more
/// hold by construction of the successors: both hands hold during a
/// rotation, and only one hand changes contact at a time.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Rule {
    /// The left hand must be to the left of the right hand (smaller u, by at
    /// least [`LEFT_OF_RIGHT_MARGIN`]).
    LeftOfRight,
    /// The hands must be at least `min_hand_distance` apart.
    HandDistance,
    /// With both hands in contact they must support the COM: the COM lies
    /// horizontally between them, and contact forces inside both friction
    /// cones can carry the weight.
    SupportCom,
    /// During a contact change the stationary hand alone carries the
    /// robot's share of the weight: the vertical force must lie in its
    /// friction cone.
    FrictionCone,
    /// During the robot's contact change the partner must supply the torque
    /// of the weight about the stationary hand: at most `torque_limit`.
    PartnerTorque,
    /// The object stays within `±angle_limit_deg`.
    AngleLimit,
    /// A contact change needs a hand path round the object
    /// ([`crate::path::hand_path`]); none with at most
    /// [`crate::path::MAX_VIAS`] via points exists between the two contacts.
    HandPath,
}

impl Rule {
    /// A short description for messages.
    pub const fn describe(self) -> &'static str {
        match self {
            Rule::LeftOfRight => "left hand not left of the right hand",
            Rule::HandDistance => "hands closer than the minimum distance",
            Rule::SupportCom => "the hands do not support the COM",
            Rule::FrictionCone => "the stationary hand's friction cone would be exceeded",
            Rule::PartnerTorque => "the partner's torque would exceed the limit",
            Rule::AngleLimit => "beyond the angle limit",
            Rule::HandPath => "no hand path between the contacts",
        }
    }
}

/// The planner's parameters (all SI, angles in degrees).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// The rotation step (deg, > 0; 360 must be a whole number of steps).
    pub angle_step_deg: f64,
    /// The object stays within ±this (deg, ≥ one step).
    pub angle_limit_deg: f64,
    /// Minimum distance between the hands' contact points (m, > 0).
    pub min_hand_distance: f64,
    /// Largest torque the partner supplies while the robot changes contact
    /// (N·m, > 0; seed 002 Fig. 9).
    pub torque_limit: f64,
    /// The share of the object's weight on the robot's hands (0 … 1]; the
    /// partner carries the rest.
    pub load_share: f64,
    /// Gravity (m/s²).
    pub gravity: f64,
    /// Rotation speed (deg/s, > 0): a rotation step costs step/speed.
    pub rotation_speed_deg: f64,
    /// Hand speed (m/s, > 0) along a contact change's path.
    pub hand_speed: f64,
    /// Fixed part of a contact change (s, ≥ 0): release and grasp.
    pub regrasp_time: f64,
    /// How far a hand leaves and approaches a contact along its normal (m, > 0).
    pub approach: f64,
    /// Sub-steps at which a rotation's rules are checked (≥ 1).
    pub rotation_substeps: u32,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            angle_step_deg: 30.0,
            angle_limit_deg: 360.0,
            min_hand_distance: 0.2,
            torque_limit: 15.0,
            load_share: 0.5,
            gravity: 9.81,
            rotation_speed_deg: 30.0,
            hand_speed: 0.25,
            regrasp_time: 0.5,
            approach: 0.05,
            rotation_substeps: 4,
        }
    }
}

impl PlannerConfig {
    /// Check every parameter; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |k: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{k}: {v} must be finite and > 0"))
            }
        };
        pos("angle_step_deg", self.angle_step_deg)?;
        let steps = 360.0 / self.angle_step_deg;
        if (steps - steps.round()).abs() > 1e-9 {
            return Err(format!(
                "angle_step_deg: {} does not divide 360",
                self.angle_step_deg
            ));
        }
        if !(self.angle_limit_deg.is_finite() && self.angle_limit_deg >= self.angle_step_deg) {
            return Err(format!(
                "angle_limit_deg: {} must be finite and ≥ angle_step_deg",
                self.angle_limit_deg
            ));
        }
        if self.angle_limit_deg / self.angle_step_deg > 1e5 {
            return Err("angle_limit_deg: more than 100000 steps".into());
        }
        pos("min_hand_distance", self.min_hand_distance)?;
        pos("torque_limit", self.torque_limit)?;
        if !(self.load_share > 0.0 && self.load_share <= 1.0) {
            return Err(format!("load_share: {} must be in (0, 1]", self.load_share));
        }
        pos("gravity", self.gravity)?;
        pos("rotation_speed_deg", self.rotation_speed_deg)?;
        pos("hand_speed", self.hand_speed)?;
        if !(self.regrasp_time.is_finite() && self.regrasp_time >= 0.0) {
            return Err(format!(
                "regrasp_time: {} must be finite and ≥ 0",
                self.regrasp_time
            ));
        }
        pos("approach", self.approach)?;
        if self.rotation_substeps == 0 {
            return Err("rotation_substeps: must be ≥ 1".into());
        }
        Ok(())
    }
}

/// The goal: any state whose angle is one of these (in steps).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Goal {
    /// Goal angles in steps (not empty).
    pub angles: BTreeSet<i32>,
}

impl Goal {
    /// A goal of one angle (steps).
    pub fn angle(a: i32) -> Goal {
        Goal {
            angles: BTreeSet::from([a]),
        }
    }
}

/// A plan: the states from the start to a goal state and the actions
/// between them.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactPlan {
    /// The states, the start first.
    pub states: Vec<State>,
    /// `actions[i]` leads from `states[i]` to `states[i + 1]`.
    pub actions: Vec<Action>,
    /// Total movement time (µs).
    pub cost_us: u64,
    /// States whose successors the search generated.
    pub expanded: usize,
}

/// Why no plan.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanError {
    /// The configuration (or a hand-built object) is invalid; the message
    /// names the key.
    Config(String),
    /// The start state names a contact the object does not have.
    UnknownContact {
        /// The hand.
        hand: Hand,
        /// The index.
        index: usize,
        /// How many contacts the object has.
        count: usize,
    },
    /// The start state breaks a rule.
    InvalidStart {
        /// The rule.
        rule: Rule,
    },
    /// The goal set is empty.
    EmptyGoal,
    /// A goal angle lies beyond the angle limit.
    GoalBeyondLimit {
        /// The angle (deg).
        angle_deg: f64,
        /// The limit (deg).
        limit_deg: f64,
    },
    /// No state at any goal angle satisfies the rules.
    NoValidGoalState {
        /// The goal angles (deg).
        angles_deg: Vec<f64>,
        /// How many contact pairs break each rule (first broken rule each).
        broken: BTreeMap<Rule, usize>,
    },
    /// Valid goal states exist but none is reachable from the start.
    Unreachable {
        /// The reachable angles, lowest and highest (deg).
        reachable_deg: (f64, f64),
        /// The rules that block the edges leaving the reachable states
        /// (count per first broken rule).
        blocked: BTreeMap<Rule, usize>,
    },
}

fn counts(m: &BTreeMap<Rule, usize>) -> String {
    let mut v: Vec<_> = m.iter().collect();
    v.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    v.iter()
        .map(|(r, n)| format!("{} ({n})", r.describe()))
        .collect::<Vec<_>>()
        .join(", ")
}

impl fmt::Display for PlanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlanError::Config(m) => write!(f, "planner configuration: {m}"),
            PlanError::UnknownContact { hand, index, count } => write!(
                f,
                "start: {} hand contact {index} does not exist (the object has {count}: 0 … {})",
                hand.name(),
                count.saturating_sub(1)
            ),
            PlanError::InvalidStart { rule } => {
                write!(f, "the start state breaks a rule: {}", rule.describe())
            }
            PlanError::EmptyGoal => write!(f, "no goal angle given"),
            PlanError::GoalBeyondLimit {
                angle_deg,
                limit_deg,
            } => write!(
                f,
                "goal {angle_deg}° is beyond the angle limit ±{limit_deg}°"
            ),
            PlanError::NoValidGoalState { angles_deg, broken } => write!(
                f,
                "goal unreachable: at {} no pair of contact points satisfies the rules: {}",
                angles_deg
                    .iter()
                    .map(|a| format!("{a}°"))
                    .collect::<Vec<_>>()
                    .join(", "),
                counts(broken)
            ),
            PlanError::Unreachable {
                reachable_deg,
                blocked,
            } => write!(
                f,
                "goal unreachable: from the start only {}° … {}° can be reached; the edges out of those states are blocked by: {}",
                reachable_deg.0,
                reachable_deg.1,
                counts(blocked)
            ),
        }
    }
}

impl std::error::Error for PlanError {}

/// The planner for one object and configuration. Building it precomputes
/// the contacts' positions at every angle.
#[derive(Debug, Clone)]
pub struct Planner {
    object: Object,
    config: PlannerConfig,
    step: f64,
    limit_steps: i32,
    /// World positions and normals per angle index (angle + limit) and contact.
    world: Vec<Vec<(Vec2, Vec2)>>,
    rotation_cost: u64,
    change_cost: Vec<Vec<Option<u64>>>,
    paths: Vec<Vec<Option<Vec<Vec2>>>>,
    weight: f64,
    cos_cone: f64,
}

fn secs_to_us(s: f64) -> u64 {
    (s * 1e6).round().max(1.0) as u64
}

/// True when `v` lies in the convex cone of the rays `rays` (2-D: in the
/// cone of some pair, or along one).
fn in_cone(v: Vec2, rays: &[Vec2]) -> bool {
    const EPS: f64 = 1e-12;
    for (i, &a) in rays.iter().enumerate() {
        if geometry::cross(a, v).abs() <= EPS && geometry::dot(a, v) > 0.0 {
            return true;
        }
        for &b in &rays[i + 1..] {
            let d = geometry::cross(a, b);
            if d.abs() <= EPS {
                continue;
            }
            let s = geometry::cross(v, b) / d;
            let t = geometry::cross(a, v) / d;
            if s >= -EPS && t >= -EPS {
                return true;
            }
        }
    }
    false
}

impl Planner {
    /// A planner for `object` with `config` (checked).
    pub fn new(object: Object, config: PlannerConfig) -> Result<Planner, PlanError> {
        config.validate().map_err(PlanError::Config)?;
        // an object built by hand rather than loaded: the loader's invariants
        if object.outline.len() < 3
            || object.contacts.len() < 2
            || !(object.mass.is_finite() && object.mass > 0.0)
            || !(object.friction.is_finite() && object.friction >= 0.0)
        {
            return Err(PlanError::Config(format!(
                "object {}: needs ≥ 3 outline vertices, ≥ 2 contacts, a finite mass > 0 and friction ≥ 0 (load it with Object::from_file)",
                object.name
            )));
        }
        let step = config.angle_step_deg.to_radians();
        let limit_steps = (config.angle_limit_deg / config.angle_step_deg + 1e-9).floor() as i32;
        let world = (-limit_steps..=limit_steps)
            .map(|k| {
                let a = k as f64 * step;
                object
                    .contacts
                    .iter()
                    .map(|c| (geometry::rotate(c.point, a), geometry::rotate(c.normal, a)))
                    .collect()
            })
            .collect();
        let rotation_cost = secs_to_us(config.angle_step_deg / config.rotation_speed_deg);
        let n = object.contacts.len();
        let paths: Vec<Vec<Option<Vec<Vec2>>>> = (0..n)
            .map(|a| {
                (0..n)
                    .map(|b| {
                        crate::path::hand_path(
                            &object,
                            a,
                            b,
                            config.approach,
                            2.0 * config.approach,
                        )
                    })
                    .collect()
            })
            .collect();
        // the movement time: the fixed part plus the path (the lift-off
        // from A included) at the hand speed
        let change_cost = paths
            .iter()
            .map(|row| {
                row.iter()
                    .map(|p| {
                        p.as_ref().map(|p| {
                            secs_to_us(
                                config.regrasp_time
                                    + (config.approach + crate::path::length(p))
                                        / config.hand_speed,
                            )
                        })
                    })
                    .collect()
            })
            .collect();
        let weight = object.mass * config.gravity * config.load_share;
        let cos_cone = 1.0 / (1.0 + object.friction * object.friction).sqrt();
        Ok(Planner {
            object,
            config,
            step,
            limit_steps,
            world,
            rotation_cost,
            change_cost,
            paths,
            weight,
            cos_cone,
        })
    }

    /// The object.
    pub fn object(&self) -> &Object {
        &self.object
    }

    /// The configuration.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// The angle limit in steps.
    pub fn limit_steps(&self) -> i32 {
        self.limit_steps
    }

    /// The angle step in rad.
    pub fn step_rad(&self) -> f64 {
        self.step
    }

    /// The cost of one rotation step (µs).
    pub fn rotation_cost(&self) -> u64 {
        self.rotation_cost
    }

    /// The cost of moving a hand from contact `a` to contact `b` (µs);
    /// `None` when no hand path joins them.
    pub fn change_cost(&self, a: usize, b: usize) -> Option<u64> {
        self.change_cost[a][b]
    }

    /// The hand path from contact `a` to `b` (see [`crate::path`]).
    pub fn hand_path(&self, a: usize, b: usize) -> Option<&[Vec2]> {
        self.paths[a][b].as_deref()
    }

    /// Degrees of an angle in steps.
    pub fn degrees(&self, steps: i32) -> f64 {
        steps as f64 * self.config.angle_step_deg
    }

    /// The number of states (angles × contact pairs), valid or not.
    pub fn state_space(&self) -> usize {
        (2 * self.limit_steps as usize + 1) * self.object.contacts.len().pow(2)
    }

    /// Position and normal of contact `c` in the world frame at the angle
    /// `angle` (rad), the COM at the origin.
    pub fn world_at(&self, c: usize, angle: f64) -> (Vec2, Vec2) {
        let k = &self.object.contacts[c];
        (
            geometry::rotate(k.point, angle),
            geometry::rotate(k.normal, angle),
        )
    }

    fn cached(&self, angle: i32, c: usize) -> (Vec2, Vec2) {
        self.world[(angle + self.limit_steps) as usize][c]
    }

    /// The static rules of two hands holding at `right`, `left` (world
    /// positions and normals, COM at the origin).
    fn check_pair(&self, right: (Vec2, Vec2), left: (Vec2, Vec2)) -> Result<(), Rule> {
        let (pr, nr) = right;
        let (pl, nl) = left;
        if pr[0] - pl[0] < LEFT_OF_RIGHT_MARGIN {
            return Err(Rule::LeftOfRight);
        }
        if geometry::norm(geometry::sub(pr, pl)) < self.config.min_hand_distance {
            return Err(Rule::HandDistance);
        }
        // The COM (the origin) horizontally between the hands.
        if pl[0] > 0.0 || pr[0] < 0.0 {
            return Err(Rule::SupportCom);
        }
        // Pushes inside both friction cones can balance the weight.
        let mu = self.object.friction;
        let mut rays = [[0.0; 2]; 4];
        for (i, n) in [nr, nl].into_iter().enumerate() {
            let push = [-n[0], -n[1]];
            let t = [-push[1], push[0]];
            rays[2 * i] = geometry::add(push, geometry::scale(t, mu));
            rays[2 * i + 1] = geometry::sub(push, geometry::scale(t, mu));
        }
        if !in_cone([0.0, 1.0], &rays) {
            return Err(Rule::SupportCom);
        }
        Ok(())
    }

    /// Check a state against the static rules (angle limit, left of right,
    /// hand distance, support of the COM).
    pub fn check_state(&self, s: State) -> Result<(), Rule> {
        if s.angle.abs() > self.limit_steps {
            return Err(Rule::AngleLimit);
        }
        self.check_pair(self.cached(s.angle, s.right), self.cached(s.angle, s.left))
    }

    /// Check the edge `from → to` against every rule, assuming `from` is a
    /// valid state. `Ok(Some(action))` for a valid edge, `Ok(None)` when it
    /// is no edge at all (more than one thing changes), `Err(rule)` for the
    /// first rule it breaks.
    pub fn check_edge(&self, from: State, to: State) -> Result<Option<Action>, Rule> {
        let d = to.angle - from.angle;
        let moved_r = from.right != to.right;
        let moved_l = from.left != to.left;
        if d.abs() == 1 && !moved_r && !moved_l {
            if to.angle.abs() > self.limit_steps {
                return Err(Rule::AngleLimit);
            }
            let n = self.config.rotation_substeps;
            for j in 1..=n {
                let a = (from.angle as f64 + d as f64 * j as f64 / n as f64) * self.step;
                self.check_pair(self.world_at(from.right, a), self.world_at(from.left, a))?;
            }
            return Ok(Some(Action::Rotate {
                from: from.angle,
                to: to.angle,
            }));
        }
        if d != 0 || moved_r == moved_l {
            return Ok(None);
        }
        let (hand, stationary, a, b) = if moved_r {
            (Hand::Right, from.left, from.right, to.right)
        } else {
            (Hand::Left, from.right, from.left, to.left)
        };
        let (ps, ns) = self.cached(from.angle, stationary);
        // The stationary hand carries the weight share vertically: the
        // upward push must lie in its friction cone.
        if -ns[1] < self.cos_cone - 1e-12 {
            return Err(Rule::FrictionCone);
        }
        if self.weight * ps[0].abs() > self.config.torque_limit {
            return Err(Rule::PartnerTorque);
        }
        self.check_state(to)?;
        if self.change_cost[a][b].is_none() {
            return Err(Rule::HandPath);
        }
        Ok(Some(Action::ChangeContact {
            hand,
            from: a,
            to: b,
        }))
    }

    /// The cost of a valid action (µs; `u64::MAX` for a contact change
    /// without a hand path, which is no valid action).
    pub fn action_cost(&self, a: &Action) -> u64 {
        match *a {
            Action::Rotate { .. } => self.rotation_cost,
            Action::ChangeContact { from, to, .. } => {
                self.change_cost[from][to].unwrap_or(u64::MAX)
            }
        }
    }

    /// Every candidate edge out of `s` (valid or not): the two rotations and
    /// every single-hand contact change.
    pub fn candidates(&self, s: State) -> impl Iterator<Item = State> + '_ {
        let n = self.object.contacts.len();
        let rot = [1, -1].into_iter().map(move |d| State {
            angle: s.angle + d,
            ..s
        });
        let right = (0..n)
            .filter(move |&c| c != s.right)
            .map(move |c| State { right: c, ..s });
        let left = (0..n)
            .filter(move |&c| c != s.left)
            .map(move |c| State { left: c, ..s });
        rot.chain(right).chain(left)
    }

    /// The valid successors of a valid state with their costs (µs).
    pub fn successors(&self, s: State) -> Vec<(State, u64)> {
        self.candidates(s)
            .filter_map(|t| match self.check_edge(s, t) {
                Ok(Some(a)) => Some((t, self.action_cost(&a))),
                _ => None,
            })
            .collect()
    }

    /// The heuristic (µs): the angle to the nearest goal angle at the
    /// rotation speed — every rotation step costs exactly that much and
    /// nothing else changes the angle, so it never overestimates and it
    /// changes by at most an edge's cost along an edge.
    pub fn heuristic(&self, s: State, goal: &Goal) -> u64 {
        goal.angles
            .iter()
            .map(|g| (g - s.angle).unsigned_abs() as u64)
            .min()
            .unwrap_or(0)
            * self.rotation_cost
    }

    fn check_start_goal(&self, start: State, goal: &Goal) -> Result<(), PlanError> {
        let count = self.object.contacts.len();
        for (hand, index) in [(Hand::Right, start.right), (Hand::Left, start.left)] {
            if index >= count {
                return Err(PlanError::UnknownContact { hand, index, count });
            }
        }
        if goal.angles.is_empty() {
            return Err(PlanError::EmptyGoal);
        }
        for &g in &goal.angles {
            if g.abs() > self.limit_steps {
                return Err(PlanError::GoalBeyondLimit {
                    angle_deg: self.degrees(g),
                    limit_deg: self.config.angle_limit_deg,
                });
            }
        }
        self.check_state(start)
            .map_err(|rule| PlanError::InvalidStart { rule })
    }

    /// An optimal plan from `start` to any state at a goal angle (A*).
    pub fn plan(&self, start: State, goal: &Goal) -> Result<ContactPlan, PlanError> {
        self.check_start_goal(start, goal)?;
        let expanded = Cell::new(0usize);
        let found = pathfinding::directed::astar::astar(
            &start,
            |s| {
                expanded.set(expanded.get() + 1);
                self.successors(*s)
            },
            |s| self.heuristic(*s, goal),
            |s| goal.angles.contains(&s.angle),
        );
        match found {
            Some((states, cost_us)) => Ok(self.to_plan(states, cost_us, expanded.get())),
            None => Err(self.explain(start, goal)),
        }
    }

    /// The same by uniform-cost search (Dijkstra, no heuristic): the
    /// exhaustive reference for the tests.
    pub fn plan_uniform_cost(&self, start: State, goal: &Goal) -> Result<ContactPlan, PlanError> {
        self.check_start_goal(start, goal)?;
        let expanded = Cell::new(0usize);
        let found = pathfinding::directed::dijkstra::dijkstra(
            &start,
            |s| {
                expanded.set(expanded.get() + 1);
                self.successors(*s)
            },
            |s| goal.angles.contains(&s.angle),
        );
        match found {
            Some((states, cost_us)) => Ok(self.to_plan(states, cost_us, expanded.get())),
            None => Err(self.explain(start, goal)),
        }
    }

    /// Every state reachable from a valid `start` (breadth first).
    pub fn reachable(&self, start: State) -> BTreeSet<State> {
        let mut seen = BTreeSet::from([start]);
        let mut todo = VecDeque::from([start]);
        while let Some(s) = todo.pop_front() {
            for (t, _) in self.successors(s) {
                if seen.insert(t) {
                    todo.push_back(t);
                }
            }
        }
        seen
    }

    fn to_plan(&self, states: Vec<State>, cost_us: u64, expanded: usize) -> ContactPlan {
        let actions = states
            .windows(2)
            .filter_map(|w| self.check_edge(w[0], w[1]).ok().flatten())
            .collect();
        ContactPlan {
            states,
            actions,
            cost_us,
            expanded,
        }
    }

    fn explain(&self, start: State, goal: &Goal) -> PlanError {
        let n = self.object.contacts.len();
        let mut broken = BTreeMap::new();
        let mut any_valid = false;
        for &g in &goal.angles {
            for right in 0..n {
                for left in 0..n {
                    match self.check_state(State {
                        angle: g,
                        right,
                        left,
                    }) {
                        Ok(()) => any_valid = true,
                        Err(r) => *broken.entry(r).or_insert(0) += 1,
                    }
                }
            }
        }
        if !any_valid {
            return PlanError::NoValidGoalState {
                angles_deg: goal.angles.iter().map(|&g| self.degrees(g)).collect(),
                broken,
            };
        }
        let reach = self.reachable(start);
        let lo = reach.iter().map(|s| s.angle).min().unwrap_or(start.angle);
        let hi = reach.iter().map(|s| s.angle).max().unwrap_or(start.angle);
        let mut blocked = BTreeMap::new();
        for s in &reach {
            for t in self.candidates(*s) {
                if reach.contains(&t) {
                    continue;
                }
                if let Err(r) = self.check_edge(*s, t) {
                    *blocked.entry(r).or_insert(0) += 1;
                }
            }
        }
        PlanError::Unreachable {
            reachable_deg: (self.degrees(lo), self.degrees(hi)),
            blocked,
        }
    }

    /// The start state that holds the object with the hands at the two
    /// valid contacts of the lowest total height at angle 0, the cheapest
    /// partner torque first — a convenient default start.
    pub fn default_start(&self) -> Option<State> {
        let n = self.object.contacts.len();
        let mut best: Option<(f64, State)> = None;
        for right in 0..n {
            for left in 0..n {
                let s = State {
                    angle: 0,
                    right,
                    left,
                };
                if self.check_state(s).is_err() {
                    continue;
                }
                let (pr, _) = self.cached(0, right);
                let (pl, _) = self.cached(0, left);
                // lowest, then widest grasp
                let score = pr[1] + pl[1] - 1e-3 * (pr[0] - pl[0]);
                if best.is_none_or(|(b, _)| score < b - 1e-12) {
                    best = Some((score, s));
                }
            }
        }
        best.map(|(_, s)| s)
    }
}

/// Keeps the current plan of an executing sequence and replans when the
/// goal set changes (seed 002 §III: the interaction layer re-plans once the
/// partner's intention changes).
#[derive(Debug, Clone)]
pub struct Replanner {
    planner: Planner,
    state: State,
    goal: Option<Goal>,
    plan: Option<ContactPlan>,
    next: usize,
    replans: usize,
}

impl Replanner {
    /// Start at `state` with no goal.
    pub fn new(planner: Planner, state: State) -> Replanner {
        Replanner {
            planner,
            state,
            goal: None,
            plan: None,
            next: 0,
            replans: 0,
        }
    }

    /// The planner.
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    /// The state reached (after the last completed action).
    pub fn state(&self) -> State {
        self.state
    }

    /// The goal, if any.
    pub fn goal(&self) -> Option<&Goal> {
        self.goal.as_ref()
    }

    /// How many plans were made.
    pub fn plans_made(&self) -> usize {
        self.replans
    }

    /// Set the goal set (or none). An unchanged goal keeps the plan; a new
    /// one plans from the current state (`Ok(true)`). On an error the goal
    /// is cleared and there is no plan.
    pub fn set_goal(&mut self, goal: Option<Goal>) -> Result<bool, PlanError> {
        if goal == self.goal {
            return Ok(false);
        }
        self.goal = goal;
        self.plan = None;
        self.next = 0;
        let Some(g) = &self.goal else {
            return Ok(false);
        };
        match self.planner.plan(self.state, g) {
            Ok(p) => {
                self.plan = Some(p);
                self.replans += 1;
                Ok(true)
            }
            Err(e) => {
                self.goal = None;
                Err(e)
            }
        }
    }

    /// The next action of the plan, if any.
    pub fn next_action(&self) -> Option<Action> {
        self.plan.as_ref()?.actions.get(self.next).copied()
    }

    /// The remaining actions.
    pub fn remaining(&self) -> &[Action] {
        match &self.plan {
            Some(p) => p.actions.get(self.next..).unwrap_or(&[]),
            None => &[],
        }
    }

    /// The next action was carried out: move on to its end state.
    pub fn complete_action(&mut self) -> Option<Action> {
        let p = self.plan.as_ref()?;
        let a = *p.actions.get(self.next)?;
        self.state = p.states[self.next + 1];
        self.next += 1;
        Some(a)
    }

    /// True when the goal is set and reached.
    pub fn at_goal(&self) -> bool {
        self.goal
            .as_ref()
            .is_some_and(|g| g.angles.contains(&self.state.angle))
    }
}
