//! The interaction layer (design §11, seed 002 §III): the partner's
//! intention from filtered, thresholded force cues over a state graph of
//! abstract object states, the goal set it implies, and the execution
//! synchronisation of the planned actions (mixed initiative: defer while
//! the intention is unclear, take the initiative once it is clear).
//!
//! Sign conventions: the partner's torque about the rotation axis is
//! positive counter-clockwise as the robot sees the plane (the planner's
//! positive angle). A partner who starts turning counter-clockwise lifts
//! the object's right side, so the robot's right hand unloads first
//! (seed 002 Fig. 6-2); clockwise unloads the left hand.

use crate::planner::{Action, Goal, Hand, PlanError, Planner, Replanner, State};
use serde::Deserialize;

/// One wrench measurement as the interaction layer sees it.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct WrenchSample {
    /// Normal force the object presses on the right hand (N, ≥ 0 when loaded).
    pub right_normal: f64,
    /// Normal force on the left hand (N).
    pub left_normal: f64,
    /// The partner's torque about the rotation axis beyond what holds the
    /// object still (N·m, + counter-clockwise; the robot knows the static
    /// part from its grasp and subtracts it).
    pub torque: f64,
}

/// Filter and threshold parameters.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CueConfig {
    /// Sample period (s, > 0).
    pub dt: f64,
    /// Time constant of the first-order low-pass on every channel (s, ≥ 0).
    pub filter_time_constant: f64,
    /// A hand carries the object at or above this normal force (N).
    pub load_threshold: f64,
    /// A hand is unloaded at or below this normal force (N, < `load_threshold`).
    pub unload_threshold: f64,
    /// The partner loads the object in a direction at or above this torque (N·m).
    pub torque_threshold: f64,
    /// Below this |torque| the partner applies no torque (N·m, < `torque_threshold`).
    pub torque_release: f64,
    /// A cue must hold this long before it counts (s, ≥ 0).
    pub dwell: f64,
    /// The angle of one abstract object state (deg; seed 002: 90).
    pub state_step_deg: f64,
}

impl Default for CueConfig {
    fn default() -> Self {
        CueConfig {
            dt: 0.005,
            filter_time_constant: 0.05,
            load_threshold: 8.0,
            unload_threshold: 3.0,
            torque_threshold: 3.0,
            torque_release: 1.0,
            dwell: 0.2,
            state_step_deg: 90.0,
        }
    }
}

impl CueConfig {
    /// Check the parameters; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        let fin = |k: &str, v: f64, lo: f64| {
            if v.is_finite() && v >= lo {
                Ok(())
            } else {
                Err(format!("{k}: {v} must be finite and ≥ {lo}"))
            }
        };
        fin("dt", self.dt, f64::MIN_POSITIVE)?;
        fin("filter_time_constant", self.filter_time_constant, 0.0)?;
        fin("unload_threshold", self.unload_threshold, 0.0)?;
        fin("torque_release", self.torque_release, 0.0)?;
        fin("dwell", self.dwell, 0.0)?;
        fin("state_step_deg", self.state_step_deg, f64::MIN_POSITIVE)?;
        if !(self.load_threshold.is_finite() && self.load_threshold > self.unload_threshold) {
            return Err(format!(
                "load_threshold: {} must be finite and > unload_threshold {}",
                self.load_threshold, self.unload_threshold
            ));
        }
        if !(self.torque_threshold.is_finite() && self.torque_threshold > self.torque_release) {
            return Err(format!(
                "torque_threshold: {} must be finite and > torque_release {}",
                self.torque_threshold, self.torque_release
            ));
        }
        Ok(())
    }
}

/// A rotation direction as the robot sees the plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Direction {
    /// Counter-clockwise (positive angle).
    Ccw,
    /// Clockwise (negative angle).
    Cw,
}

impl Direction {
    /// +1 or −1.
    pub const fn sign(self) -> i32 {
        match self {
            Direction::Ccw => 1,
            Direction::Cw => -1,
        }
    }
    /// The hand that unloads first when the partner starts this rotation.
    pub const fn unloading_hand(self) -> Hand {
        match self {
            Direction::Ccw => Hand::Right,
            Direction::Cw => Hand::Left,
        }
    }
}

/// The partner's estimated intention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Intention {
    /// Unclear: the robot defers.
    None,
    /// The partner holds the object with the robot, still.
    Ready,
    /// The partner wants to rotate the object this way.
    Rotate(Direction),
}

/// A cue as the filtered wrench shows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cue {
    /// Both hands loaded, no torque.
    Holding,
    /// This hand is unloaded while the other carries the object.
    Unloaded(Hand),
    /// The partner loads the object in this direction.
    Torque(Direction),
    /// Nothing clear.
    Unclear,
}

/// An edge of the abstract state graph: from one object state to the next
/// one in `direction`, with the cues expected before it is taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transition {
    /// From this abstract state (multiples of `state_step_deg`).
    pub from: i32,
    /// To this one.
    pub to: i32,
    /// The rotation direction.
    pub direction: Direction,
    /// The cue that shows the partner's intention (a hand unloads).
    pub intention_cue: Cue,
    /// The cue that must precede the rotation itself (the partner's load in
    /// the direction).
    pub start_cue: Cue,
}

/// The state transition graph of abstract object states (seed 002 §III):
/// rotations in `state_step_deg` intervals within ±`limit` states.
#[derive(Debug, Clone, PartialEq)]
pub struct StateGraph {
    /// The largest |abstract state|.
    pub limit: i32,
}

impl StateGraph {
    /// The transitions out of abstract state `s`.
    pub fn transitions(&self, s: i32) -> Vec<Transition> {
        [Direction::Ccw, Direction::Cw]
            .into_iter()
            .filter(|d| (s + d.sign()).abs() <= self.limit)
            .map(|d| Transition {
                from: s,
                to: s + d.sign(),
                direction: d,
                intention_cue: Cue::Unloaded(d.unloading_hand()),
                start_cue: Cue::Torque(d),
            })
            .collect()
    }
}

/// The filtered wrench, its cue, and the intention with its dwell logic.
#[derive(Debug, Clone)]
pub struct IntentionEstimator {
    config: CueConfig,
    graph: StateGraph,
    filtered: Option<WrenchSample>,
    abstract_state: i32,
    candidate: Intention,
    candidate_time: f64,
    intention: Intention,
}

impl IntentionEstimator {
    /// An estimator at abstract state 0.
    pub fn new(config: CueConfig, graph: StateGraph) -> Result<Self, String> {
        config.validate()?;
        Ok(IntentionEstimator {
            config,
            graph,
            filtered: None,
            abstract_state: 0,
            candidate: Intention::None,
            candidate_time: 0.0,
            intention: Intention::None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CueConfig {
        &self.config
    }

    /// The filtered wrench (zero before the first sample).
    pub fn filtered(&self) -> WrenchSample {
        self.filtered.unwrap_or_default()
    }

    /// The current abstract object state.
    pub fn abstract_state(&self) -> i32 {
        self.abstract_state
    }

    /// The object reached abstract state `s`: a rotation intention that
    /// led there is fulfilled and cleared.
    pub fn set_abstract_state(&mut self, s: i32) {
        if s != self.abstract_state {
            self.abstract_state = s;
            self.intention = Intention::None;
            self.candidate = Intention::None;
            self.candidate_time = 0.0;
        }
    }

    /// The current intention.
    pub fn intention(&self) -> Intention {
        self.intention
    }

    /// The cue of a filtered wrench; `running`: the robot's action in
    /// progress, whose own cues do not count (the moving hand's unloading
    /// during a regrasp, the partner's load in the direction of a rotation).
    pub fn cue(&self, w: &WrenchSample, running: Option<Action>) -> Cue {
        let c = &self.config;
        let moving = match running {
            Some(Action::ChangeContact { hand, .. }) => Some(hand),
            _ => None,
        };
        let rotating = match running {
            Some(Action::Rotate { from, to }) => Some(if to > from {
                Direction::Ccw
            } else {
                Direction::Cw
            }),
            _ => None,
        };
        if w.torque >= c.torque_threshold && rotating != Some(Direction::Ccw) {
            return Cue::Torque(Direction::Ccw);
        }
        if w.torque <= -c.torque_threshold && rotating != Some(Direction::Cw) {
            return Cue::Torque(Direction::Cw);
        }
        let loaded = |f: f64| f >= c.load_threshold;
        let unloaded = |f: f64| f <= c.unload_threshold;
        if moving.is_none() {
            if unloaded(w.right_normal) && loaded(w.left_normal) {
                return Cue::Unloaded(Hand::Right);
            }
            if unloaded(w.left_normal) && loaded(w.right_normal) {
                return Cue::Unloaded(Hand::Left);
            }
        }
        if loaded(w.right_normal) && loaded(w.left_normal) && w.torque.abs() <= c.torque_release {
            return Cue::Holding;
        }
        Cue::Unclear
    }

    /// One sample: filter, cue, intention. A new intention needs its cue to
    /// hold `dwell`; an intention to rotate stays until the partner's torque
    /// the other way holds `dwell` (a change of mind) or the object reaches
    /// the next abstract state.
    pub fn update(&mut self, sample: WrenchSample, running: Option<Action>) -> Intention {
        let c = self.config;
        let alpha = c.dt / (c.filter_time_constant + c.dt);
        let f = match self.filtered {
            None => sample,
            Some(f) => WrenchSample {
                right_normal: f.right_normal + alpha * (sample.right_normal - f.right_normal),
                left_normal: f.left_normal + alpha * (sample.left_normal - f.left_normal),
                torque: f.torque + alpha * (sample.torque - f.torque),
            },
        };
        self.filtered = Some(f);
        let cue = self.cue(&f, running);
        let out = self.graph.transitions(self.abstract_state);
        let shown = match cue {
            Cue::Holding => Intention::Ready,
            Cue::Unclear => Intention::None,
            Cue::Unloaded(_) | Cue::Torque(_) => out
                .iter()
                .find(|t| t.intention_cue == cue || t.start_cue == cue)
                .map_or(Intention::None, |t| Intention::Rotate(t.direction)),
        };
        if shown == self.candidate {
            self.candidate_time += c.dt;
        } else {
            self.candidate = shown;
            self.candidate_time = c.dt;
        }
        let held = self.candidate_time >= c.dwell - 1e-12;
        match (self.intention, shown) {
            // a rotation intention is kept through unclear and holding phases
            (Intention::Rotate(_), Intention::None | Intention::Ready) => {}
            // once a rotation is intended, a hand unloading is the cue for
            // the robot's regrasp, not a change of mind: only the partner's
            // torque the other way changes it
            (Intention::Rotate(d), Intention::Rotate(e))
                if d != e && !matches!(cue, Cue::Torque(_)) => {}
            (_, s) if held => self.intention = s,
            _ => {}
        }
        self.intention
    }

    /// The goal set of an intention: the next abstract state in the
    /// direction, in planner steps of `step_deg`.
    pub fn goal(&self, intention: Intention, step_deg: f64) -> Option<Goal> {
        let Intention::Rotate(d) = intention else {
            return None;
        };
        let t = self
            .graph
            .transitions(self.abstract_state)
            .into_iter()
            .find(|t| t.direction == d)?;
        let steps = (t.to as f64 * self.config.state_step_deg / step_deg).round() as i32;
        Some(Goal::angle(steps))
    }
}

/// What must hold before an action starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Prerequisite {
    /// The partner's intention must be clear (the robot defers).
    ClearIntention,
    /// The partner must load the object in this direction.
    PartnerLoad(Direction),
    /// This hand must not support the object.
    HandUnloaded(Hand),
}

/// The synchronisation decision for the next action.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Nothing to do (no goal, or the goal is reached).
    Idle,
    /// The next action waits for this.
    Wait(Prerequisite),
    /// Start this action now.
    Start(Action),
}

/// The prerequisite of `action` in the sensor feedback, and whether the
/// filtered wrench `w` satisfies it.
pub fn prerequisite(action: Action, w: &WrenchSample, c: &CueConfig) -> (Prerequisite, bool) {
    match action {
        Action::Rotate { from, to } => {
            let d = if to > from {
                Direction::Ccw
            } else {
                Direction::Cw
            };
            (
                Prerequisite::PartnerLoad(d),
                w.torque * d.sign() as f64 >= c.torque_threshold,
            )
        }
        Action::ChangeContact { hand, .. } => {
            let f = match hand {
                Hand::Right => w.right_normal,
                Hand::Left => w.left_normal,
            };
            (Prerequisite::HandUnloaded(hand), f <= c.unload_threshold)
        }
    }
}

/// One step's outcome of [`Interaction::update`].
#[derive(Debug, Clone, PartialEq)]
pub struct Update {
    /// The intention after this sample.
    pub intention: Intention,
    /// A new plan was made on this sample (the goal set changed).
    pub replanned: bool,
    /// The decision for the next action.
    pub decision: Decision,
}

/// The interaction layer: intention → goal set → planner, and the
/// synchronised execution of the plan.
#[derive(Debug, Clone)]
pub struct Interaction {
    estimator: IntentionEstimator,
    replanner: Replanner,
    running: Option<Action>,
    failed: Option<Goal>,
}

impl Interaction {
    /// The layer for `planner`, the robot holding at `start`.
    pub fn new(planner: Planner, start: State, config: CueConfig) -> Result<Self, String> {
        let per_state = config.state_step_deg / planner.config().angle_step_deg;
        if (per_state - per_state.round()).abs() > 1e-9 || per_state < 1.0 {
            return Err(format!(
                "state_step_deg: {} is not a whole number of planner steps ({}°)",
                config.state_step_deg,
                planner.config().angle_step_deg
            ));
        }
        let limit = (planner.limit_steps() as f64 / per_state).floor() as i32;
        let estimator = IntentionEstimator::new(config, StateGraph { limit })?;
        Ok(Interaction {
            estimator,
            replanner: Replanner::new(planner, start),
            running: None,
            failed: None,
        })
    }

    /// The estimator.
    pub fn estimator(&self) -> &IntentionEstimator {
        &self.estimator
    }

    /// The replanner (current state, goal, plan).
    pub fn replanner(&self) -> &Replanner {
        &self.replanner
    }

    /// The action being executed, if any.
    pub fn running(&self) -> Option<Action> {
        self.running
    }

    /// One sample. While an action runs no new action starts; a change of
    /// the goal set re-plans from the state the running action will reach
    /// (it completes first). A goal the planner cannot reach is returned as
    /// the error once; the robot then defers (no plan, `Idle`) until the
    /// goal set changes.
    pub fn update(&mut self, sample: WrenchSample) -> Result<Update, PlanError> {
        let intention = self.estimator.update(sample, self.running);
        let goal = self
            .estimator
            .goal(intention, self.replanner.planner().config().angle_step_deg);
        let mut replanned = false;
        if self.running.is_none()
            && goal.is_some()
            && goal.as_ref() != self.replanner.goal()
            && goal != self.failed
        {
            match self.replanner.set_goal(goal.clone()) {
                Ok(r) => {
                    replanned = r;
                    self.failed = None;
                }
                Err(e) => {
                    // reported once; the robot defers until the goal changes
                    self.failed = goal;
                    return Err(e);
                }
            }
        }
        let decision = if self.running.is_some() {
            Decision::Idle
        } else if !matches!(intention, Intention::Rotate(_)) {
            if self.replanner.next_action().is_some() {
                Decision::Wait(Prerequisite::ClearIntention)
            } else {
                Decision::Idle
            }
        } else {
            match self.replanner.next_action() {
                None => Decision::Idle,
                Some(a) => {
                    let (p, ok) =
                        prerequisite(a, &self.estimator.filtered(), self.estimator.config());
                    if ok {
                        self.running = Some(a);
                        Decision::Start(a)
                    } else {
                        Decision::Wait(p)
                    }
                }
            }
        };
        Ok(Update {
            intention,
            replanned,
            decision,
        })
    }

    /// The running action finished: the state moves on; reaching a new
    /// abstract state clears the fulfilled intention.
    pub fn action_done(&mut self) -> Option<Action> {
        self.running.take()?;
        let a = self.replanner.complete_action();
        let per_state = self.estimator.config().state_step_deg
            / self.replanner.planner().config().angle_step_deg;
        let angle = self.replanner.state().angle;
        if (angle as f64 / per_state).fract() == 0.0 {
            self.estimator
                .set_abstract_state((angle as f64 / per_state) as i32);
        }
        if self.replanner.at_goal() {
            let _ = self.replanner.set_goal(None);
        }
        a
    }
}
