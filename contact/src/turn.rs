//! A simulated joint turn (seed 002 Fig. 6–7, design §11): a reactive
//! partner model, the interaction layer and the planner at 200 Hz, each
//! started action run through the kernel's generator in the object-centred
//! task space. It is the core of a `box-turn` scenario: deterministic, no
//! processes.
//!
//! The partner wants the object at an abstract state (a multiple of 90°)
//! given by a script (`(time, target)` pairs; a later entry is a change of
//! mind). He shows which way by tilting the object (the robot's hand on
//! that side unloads), answers the robot's waits after a reaction time —
//! the load in the rotation direction the robot asks for while it pursues
//! his goal (a plan may turn back a step to regrasp), his own direction
//! when it pursues another one; shifting the load off the hand the robot
//! wants to move — and holds the object still otherwise. The
//! hands' normal forces follow the lever rule of the weight share W about
//! the COM; during a regrasp the stationary hand carries W and the partner
//! the torque `W·|u_s|`. The torque channel of the wrench is the partner's
//! effort beyond holding the object still (the robot knows the static part
//! from its grasp and subtracts it).

use crate::constraints::{
    action_constraints, sample_action, task_pose, ActionConstraints, TASK_DOFS,
};
use crate::interaction::{
    prerequisite, CueConfig, Decision, Direction, Intention, Interaction, Prerequisite,
    WrenchSample,
};
use crate::planner::{Action, Hand, PlanError, Planner, State};
use tandem_kernel::trajectory::DofState;

/// The partner's script and reactions.
#[derive(Debug, Clone, PartialEq)]
pub struct PartnerScript {
    /// `(time s, target abstract state)`, time increasing; before the first
    /// entry the partner only holds.
    pub targets: Vec<(f64, i32)>,
    /// Reaction time to a wait of the robot (s).
    pub reaction: f64,
    /// The torque he applies in a rotation direction (N·m).
    pub effort: f64,
}

/// One 200 Hz sample of the simulation.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TurnSample {
    /// Time (s).
    pub t: f64,
    /// The measured wrench.
    pub wrench: WrenchSample,
    /// The estimated intention.
    pub intention: Intention,
    /// What the robot waits for, if it waits.
    pub waiting: Option<Prerequisite>,
    /// The action running, if any.
    pub running: Option<Action>,
    /// The task-space pose (object rotation, hands relative to the object,
    /// height; the generator's output).
    pub pose: [f64; TASK_DOFS],
    /// The partner's torque holding the object during a robot regrasp (N·m,
    /// 0 otherwise).
    pub regrasp_torque: f64,
}

/// One executed action.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Executed {
    /// The action.
    pub action: Action,
    /// Start and end time (s).
    pub start: f64,
    /// End time (s).
    pub end: f64,
    /// The raw (unfiltered) wrench at the start satisfied the
    /// prerequisite as well as the filtered one.
    pub raw_prerequisite: bool,
}

/// The outcome of a simulated turn.
#[derive(Debug, Clone, PartialEq)]
pub struct TurnResult {
    /// Every 200 Hz sample.
    pub samples: Vec<TurnSample>,
    /// The actions, in order.
    pub executed: Vec<Executed>,
    /// Plans made (the first and every replanning).
    pub plans_made: usize,
    /// The state at the end.
    pub end_state: State,
    /// The largest partner torque during any robot regrasp (N·m).
    pub max_regrasp_torque: f64,
}

/// Why a simulation stopped short.
#[derive(Debug, Clone, PartialEq)]
pub enum TurnError {
    /// The planner found no plan.
    Plan(PlanError),
    /// An action's constraints failed.
    Constraints(String),
    /// The partner's last target was not reached within the time.
    Timeout {
        /// The time limit (s).
        limit: f64,
        /// The state reached.
        state: State,
    },
}

impl std::fmt::Display for TurnError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TurnError::Plan(e) => write!(f, "{e}"),
            TurnError::Constraints(e) => write!(f, "{e}"),
            TurnError::Timeout { limit, state } => write!(
                f,
                "the partner's target was not reached within {limit} s (at {state:?})"
            ),
        }
    }
}

impl std::error::Error for TurnError {}

/// What runs a started action's constraints: the generator here
/// ([`LocalExecutor`]) or the kernel's object task (a `box-turn` session
/// sends them over the plan channel and follows the kernel's x_d).
pub trait Executor {
    /// Start `ac` from `from` (the task pose of the state it starts in,
    /// at rest).
    fn start(&mut self, ac: &ActionConstraints, from: &[f64; TASK_DOFS]) -> Result<(), TurnError>;
    /// Advance 5 ms (one 200 Hz sample): the task pose now and whether the
    /// action has ended (at rest at its last constraint).
    fn advance(&mut self) -> Result<([f64; TASK_DOFS], bool), TurnError>;
    /// 5 ms pass with no action running.
    fn idle(&mut self) -> Result<(), TurnError> {
        Ok(())
    }
}

/// The generator in this process, sampled at 1 kHz (the default of
/// [`simulate`]).
#[derive(Debug, Default)]
pub struct LocalExecutor {
    motion: Option<(Vec<[DofState; TASK_DOFS]>, usize)>,
}

impl Executor for LocalExecutor {
    fn start(&mut self, ac: &ActionConstraints, from: &[f64; TASK_DOFS]) -> Result<(), TurnError> {
        let traj = sample_action(from, ac).map_err(|e| TurnError::Constraints(e.to_string()))?;
        self.motion = Some((traj, 0));
        Ok(())
    }

    fn advance(&mut self) -> Result<([f64; TASK_DOFS], bool), TurnError> {
        let Some((traj, at)) = &mut self.motion else {
            return Err(TurnError::Constraints("no action running".into()));
        };
        *at += 5;
        let last = traj.len().saturating_sub(1);
        let pose = traj
            .get((*at).min(last))
            .map(|s| s.map(|d| d.position))
            .ok_or_else(|| TurnError::Constraints("empty trajectory".into()))?;
        let done = *at >= last;
        if done {
            self.motion = None;
        }
        Ok((pose, done))
    }
}

/// The hands' normal forces holding the weight `w` still at state `s`:
/// the lever rule about the COM (clamped to the hands' order).
fn static_split(p: &Planner, s: State, w: f64) -> (f64, f64) {
    let a = s.angle as f64 * p.step_rad();
    let ur = p.world_at(s.right, a).0[0];
    let ul = p.world_at(s.left, a).0[0];
    let span = (ur - ul).max(1e-9);
    let fr = (w * (-ul) / span).clamp(0.0, w);
    (fr, w - fr)
}

fn unloaded_wrench(h: Hand, w: f64) -> WrenchSample {
    match h {
        Hand::Right => WrenchSample {
            right_normal: 0.0,
            left_normal: w,
            torque: 0.0,
        },
        Hand::Left => WrenchSample {
            right_normal: w,
            left_normal: 0.0,
            torque: 0.0,
        },
    }
}

fn direction_of(a: &Action) -> Option<Direction> {
    match *a {
        Action::Rotate { from, to } if to > from => Some(Direction::Ccw),
        Action::Rotate { .. } => Some(Direction::Cw),
        Action::ChangeContact { .. } => None,
    }
}

/// Simulate the turn from `start` until the partner's last target is
/// reached and the robot idles (or `limit` s), the actions run by the
/// generator in this process.
pub fn simulate(
    planner: &Planner,
    start: State,
    cues: CueConfig,
    script: &PartnerScript,
    limit: f64,
) -> Result<TurnResult, TurnError> {
    simulate_with(
        planner,
        start,
        cues,
        script,
        limit,
        &mut LocalExecutor::default(),
    )
}

/// [`simulate`] with the actions run by `exec`.
pub fn simulate_with(
    planner: &Planner,
    start: State,
    cues: CueConfig,
    script: &PartnerScript,
    limit: f64,
    exec: &mut dyn Executor,
) -> Result<TurnResult, TurnError> {
    let dt = cues.dt;
    let per_state = (cues.state_step_deg / planner.config().angle_step_deg).round() as i32;
    let w = planner.object().mass * planner.config().gravity * planner.config().load_share;
    let mut layer =
        Interaction::new(planner.clone(), start, cues).map_err(TurnError::Constraints)?;
    let height = 0.0;
    let mut pose = task_pose(planner, start, height);
    let mut samples = Vec::new();
    let mut executed: Vec<Executed> = Vec::new();
    // an action is running on the executor
    let mut moving = false;
    let mut waiting: Option<(Prerequisite, f64)> = None;
    let mut max_regrasp_torque: f64 = 0.0;
    let steps = (limit / dt).ceil() as usize;
    for k in 0..=steps {
        let t = k as f64 * dt;
        let state = layer.replanner().state();
        let target = script
            .targets
            .iter()
            .rev()
            .find(|(at, _)| *at <= t + 1e-12)
            .map(|x| x.1);
        let here = layer.estimator().abstract_state();
        let desire = target.and_then(|g| match g.cmp(&here) {
            std::cmp::Ordering::Greater => Some(Direction::Ccw),
            std::cmp::Ordering::Less => Some(Direction::Cw),
            std::cmp::Ordering::Equal => None,
        });
        // the partner
        let (fr, fl) = static_split(planner, state, w);
        let hold = WrenchSample {
            right_normal: fr,
            left_normal: fl,
            torque: 0.0,
        };
        let mut regrasp_torque = 0.0;
        let raw = match layer.running() {
            Some(Action::ChangeContact { hand, .. }) => {
                let a = state.angle as f64 * planner.step_rad();
                let stationary = if hand == Hand::Right {
                    state.left
                } else {
                    state.right
                };
                regrasp_torque = w * planner.world_at(stationary, a).0[0].abs();
                unloaded_wrench(hand, w)
            }
            Some(a @ Action::Rotate { .. }) => WrenchSample {
                torque: script.effort * direction_of(&a).map_or(0.0, |d| d.sign() as f64),
                ..hold
            },
            None => {
                let reacted = waiting.is_some_and(|(_, since)| t - since >= script.reaction);
                match (desire, waiting) {
                    (None, _) => hold,
                    (Some(d), Some((Prerequisite::PartnerLoad(e), _))) if reacted => {
                        // while the robot pursues his goal he follows its
                        // lead (a plan may turn back a step to regrasp);
                        // otherwise he pushes his own way (a change of mind)
                        let shared = layer.estimator().intention() == Intention::Rotate(d);
                        let way = if shared { e } else { d };
                        WrenchSample {
                            torque: script.effort * way.sign() as f64,
                            ..hold
                        }
                    }
                    (Some(_), Some((Prerequisite::HandUnloaded(h), _))) if reacted => {
                        unloaded_wrench(h, w)
                    }
                    (Some(d), _) => match layer.estimator().intention() {
                        // the robot has it the other way: he pushes his way
                        Intention::Rotate(e) if e != d => WrenchSample {
                            torque: script.effort * d.sign() as f64,
                            ..hold
                        },
                        Intention::Rotate(_) => hold,
                        // show the intention: tilt, his side's hand unloads
                        _ => unloaded_wrench(d.unloading_hand(), w),
                    },
                }
            }
        };
        max_regrasp_torque = max_regrasp_torque.max(regrasp_torque);
        // the robot
        if !moving {
            exec.idle()?;
        } else {
            let (p, done) = exec.advance()?;
            pose = p;
            if done {
                moving = false;
                if let Some(e) = executed.last_mut() {
                    e.end = t;
                }
                layer.action_done();
            }
        }
        let u = layer.update(raw).map_err(TurnError::Plan)?;
        let mut now_waiting = None;
        match u.decision {
            Decision::Start(a) => {
                let (_, raw_ok) = prerequisite(a, &raw, layer.estimator().config());
                let ac = action_constraints(planner, layer.replanner().state(), a, height)
                    .map_err(|e| TurnError::Constraints(e.to_string()))?;
                exec.start(&ac, &task_pose(planner, layer.replanner().state(), height))?;
                moving = true;
                executed.push(Executed {
                    action: a,
                    start: t,
                    end: t,
                    raw_prerequisite: raw_ok,
                });
                waiting = None;
            }
            Decision::Wait(p) => {
                if waiting.map(|x| x.0) != Some(p) {
                    waiting = Some((p, t));
                }
                now_waiting = Some(p);
            }
            Decision::Idle => {
                if layer.running().is_none() {
                    waiting = None;
                }
            }
        }
        samples.push(TurnSample {
            t,
            wrench: raw,
            intention: u.intention,
            waiting: now_waiting,
            running: layer.running(),
            pose,
            regrasp_torque,
        });
        let final_target = script.targets.last().map(|x| x.1);
        let done = final_target.is_some_and(|g| {
            t >= script.targets.last().map_or(0.0, |x| x.0)
                && layer.replanner().state().angle == g * per_state
                && layer.running().is_none()
        });
        if done {
            return Ok(TurnResult {
                samples,
                executed,
                plans_made: layer.replanner().plans_made(),
                end_state: layer.replanner().state(),
                max_regrasp_torque,
            });
        }
    }
    Err(TurnError::Timeout {
        limit,
        state: layer.replanner().state(),
    })
}
