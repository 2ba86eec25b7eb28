//! Task-level target selection (seed 003, Executive System; design §12):
//! the working memory's enabled behaviours compete for the arm, each with a
//! target, a planned trajectory to it and an intention network reading the
//! partner's guidance against that trajectory.
//!
//! Every 200 Hz stage, for each candidate i ([`TaskStage::step`]):
//!
//! 1. the end effector's nearest point on the candidate's path
//!    ([`path`]) gives d_h and the motion direction, and d(i) = d_h + the
//!    arc length left;
//! 2. every `intention_divider`-th stage (2: 100 Hz, the rate of the paper's
//!    data), its LSTM takes the snapshot (d_p, d_h, ‖F‖) and the sequence
//!    rule gives the class and s_h(i) ([`crate::intention`]);
//! 3. eq. 3–5 give c_{i,i}, eq. 1 the activation μ_i = t_i + c_{i,i}, eq. 2
//!    the winner among the enabled behaviours that contend for the arm
//!    ([`contention`]).
//!
//! A candidate's path is planned when it first appears, from the commanded
//! state of that moment, and again (for every candidate, with fresh
//! intention state: a new trajectory is a new sequence) when a target is
//! reached ([`TaskStage::replan`]). A switch of winner does not re-plan: the
//! executive hands the new target to the trajectory generator from the
//! commanded state, so x_d, ẋ_d and ẍ_d stay continuous.
//!
//! No allocation: at most [`MAX_BEHAVIOURS`] candidates.

pub mod bench_support;
pub mod contention;
pub mod path;

pub use contention::{Balance, ContentionConfig};
pub use path::{CandidatePath, Nearest, Point, PATH_SEGMENTS};

use crate::blend::Selection;
use crate::config::ConfigError;
use crate::intention::{
    human_score, Class, Network, SequenceRule, SequenceState, Snapshot, State, CLASSES,
};
use crate::setpoint::Setpoint;
use crate::TaskVector;
use heapless::Vec;
use tandem_hal::msg::{Behaviour, BehaviourSet, Telemetry, MAX_BEHAVIOURS};

/// The task stage's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct TaskConfig {
    /// d_MAX and λ of eq. 4–5.
    pub contention: ContentionConfig,
    /// λ and Δ of the intention sequence rule.
    pub rule: SequenceRule,
    /// Run the intention networks every n-th 200 Hz stage (2: 100 Hz).
    pub intention_divider: u8,
    /// m_h until a behaviour set gives one (eq. 3).
    pub balance: Balance,
}

impl Default for TaskConfig {
    fn default() -> Self {
        TaskConfig {
            contention: ContentionConfig::default(),
            rule: SequenceRule::default(),
            intention_divider: 2,
            balance: Balance::default(),
        }
    }
}

impl TaskConfig {
    /// Check the ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.contention.validate()?;
        self.rule.validate()?;
        if self.intention_divider == 0 {
            return Err(ConfigError::new("task.intention_divider", "must be ≥ 1"));
        }
        Ok(())
    }
}

/// Why a behaviour set was refused (the previous one stays in force).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum SetError {
    /// More than [`MAX_BEHAVIOURS`] entries.
    Count,
    /// m_h outside [0, 1] or not finite.
    HumanWeight,
    /// A target or t_i is not finite (entry index).
    NonFinite(usize),
    /// A flag is neither 0 nor 1 (entry index).
    Flag(usize),
    /// Two entries have the same id (the second's index).
    DuplicateId(usize),
}

impl core::fmt::Display for SetError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SetError::Count => write!(f, "more than {MAX_BEHAVIOURS} behaviours"),
            SetError::HumanWeight => write!(f, "human_weight must be in [0, 1]"),
            SetError::NonFinite(i) => write!(f, "behaviour {i}: a value is not finite"),
            SetError::Flag(i) => write!(f, "behaviour {i}: enabled/contends must be 0 or 1"),
            SetError::DuplicateId(i) => write!(f, "behaviour {i}: id used twice"),
        }
    }
}

/// Check a behaviour set's values (the host link checks the same).
pub fn check_set(set: &BehaviourSet) -> Result<(), SetError> {
    let n = usize::from(set.count);
    if n > MAX_BEHAVIOURS {
        return Err(SetError::Count);
    }
    if !(set.human_weight.is_finite() && (0.0..=1.0).contains(&set.human_weight)) {
        return Err(SetError::HumanWeight);
    }
    for (i, b) in set.behaviours.iter().take(n).enumerate() {
        if !b
            .target
            .iter()
            .chain([b.task_influence].iter())
            .all(|v| v.is_finite())
        {
            return Err(SetError::NonFinite(i));
        }
        if b.enabled > 1 || b.contends > 1 {
            return Err(SetError::Flag(i));
        }
        if set.behaviours.iter().take(i).any(|o| o.id == b.id) {
            return Err(SetError::DuplicateId(i));
        }
    }
    Ok(())
}

/// One behaviour in contention and what the stage computed for it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// The behaviour as the working memory sent it.
    pub behaviour: Behaviour,
    /// Its planned path.
    pub path: CandidatePath,
    lstm: State,
    sequence: SequenceState,
    /// The latest class probabilities (C, D_C, O, D_O).
    pub probabilities: [f64; CLASSES],
    /// s_h(i).
    pub human_score: f64,
    /// d(i), m.
    pub distance: f64,
    /// a_i (eq. 4).
    pub accessibility: f64,
    /// h_i (eq. 5).
    pub human_influence: f64,
    /// μ_i (eq. 1).
    pub activation: f64,
    /// Its target was reached since the set arrived (it cannot win until a
    /// new set enables it again).
    pub done: bool,
}

impl Candidate {
    fn new(behaviour: Behaviour, path: CandidatePath) -> Self {
        Candidate {
            behaviour,
            path,
            lstm: State::new(),
            sequence: SequenceState::new(),
            probabilities: [0.0; CLASSES],
            human_score: 0.0,
            distance: path.length(),
            accessibility: 0.0,
            human_influence: 0.0,
            activation: behaviour.task_influence,
            done: false,
        }
    }

    /// The class the sequence rule assigns now.
    pub fn class(&self) -> Option<crate::intention::Class> {
        self.sequence.class()
    }

    /// Eligible for eq. 2.
    pub fn eligible(&self) -> bool {
        self.behaviour.enabled == 1 && self.behaviour.contends == 1 && !self.done
    }
}

/// The task stage: the candidates, their networks' state, the winner.
#[derive(Debug, Clone)]
pub struct TaskStage {
    cfg: TaskConfig,
    network: Option<Network<'static>>,
    candidates: Vec<Candidate, MAX_BEHAVIOURS>,
    human_weight: f64,
    winner: Option<usize>,
    stages: u32,
}

fn xyz(v: &TaskVector) -> Point {
    [v[0], v[1], v[2]]
}

impl TaskStage {
    /// A stage with no candidates and no intention network (s_h = 0 until
    /// one is set with [`TaskStage::set_network`]).
    pub fn new(cfg: TaskConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(TaskStage {
            cfg,
            network: None,
            candidates: Vec::new(),
            human_weight: cfg.balance.human_weight(),
            winner: None,
            stages: 0,
        })
    }

    /// The intention network every candidate runs (checked table).
    pub fn set_network(&mut self, network: Network<'static>) {
        self.network = Some(network);
        for c in self.candidates.iter_mut() {
            c.lstm.reset();
            c.sequence.reset();
        }
    }

    /// True with an intention network.
    pub fn has_network(&self) -> bool {
        self.network.is_some()
    }

    /// True while a behaviour set with at least one entry is in force.
    pub fn active(&self) -> bool {
        !self.candidates.is_empty()
    }

    /// Take a new behaviour set. Behaviours with the id and target of one in
    /// force keep its path and intention state (and its `done` mark);
    /// others are planned from `from`, `duration(target)` s long. A refused
    /// set leaves the previous one in force. A count of 0 ends contention.
    pub fn set(
        &mut self,
        set: &BehaviourSet,
        from: &Setpoint,
        duration: impl Fn(&TaskVector) -> f64,
    ) -> Result<(), SetError> {
        check_set(set)?;
        self.human_weight = set.human_weight;
        let winner_id = self.winner_id();
        let mut next: Vec<Candidate, MAX_BEHAVIOURS> = Vec::new();
        for b in set.behaviours.iter().take(usize::from(set.count)) {
            let kept = self
                .candidates
                .iter()
                .find(|c| c.behaviour.id == b.id && c.behaviour.target == b.target);
            let c = match kept {
                Some(c) => Candidate {
                    behaviour: *b,
                    ..*c
                },
                None => Candidate::new(
                    *b,
                    CandidatePath::plan(from, &b.target, duration(&b.target)),
                ),
            };
            // Cannot fail: at most MAX_BEHAVIOURS entries (checked).
            let _ = next.push(c);
        }
        self.candidates = next;
        // The winner keeps its place if it is still there.
        self.winner =
            winner_id.and_then(|id| self.candidates.iter().position(|c| c.behaviour.id == id));
        Ok(())
    }

    /// Plan every candidate's path afresh from `from` (a new phase of the
    /// task: a target was reached), with fresh intention state.
    pub fn replan(&mut self, from: &Setpoint, duration: impl Fn(&TaskVector) -> f64) {
        for c in self.candidates.iter_mut() {
            let t = c.behaviour.target;
            *c = Candidate {
                done: c.done,
                ..Candidate::new(c.behaviour, CandidatePath::plan(from, &t, duration(&t)))
            };
        }
    }

    /// Mark candidate `i` as reached.
    pub fn mark_done(&mut self, i: usize) {
        if let Some(c) = self.candidates.get_mut(i) {
            c.done = true;
        }
    }

    /// End contention.
    pub fn clear(&mut self) {
        self.candidates.clear();
        self.winner = None;
    }

    /// One 200 Hz stage with the end effector at `ee` and the human force
    /// `force` (both x, y, z, world frame): update every candidate and
    /// return the winner (index into the set), `None` when none is eligible.
    pub fn step(&mut self, ee: &TaskVector, force: &TaskVector) -> Option<usize> {
        self.stages = self.stages.wrapping_add(1);
        let run_intention = self
            .stages
            .is_multiple_of(u32::from(self.cfg.intention_divider));
        let (ee, f) = (xyz(ee), xyz(force));
        let fnorm = libm::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
        let cc = self.cfg.contention;
        for c in self.candidates.iter_mut() {
            let n = c.path.nearest(&ee);
            c.distance = n.distance + n.remaining;
            c.accessibility = contention::accessibility(c.distance, cc.d_max);
            if let (true, Some(net)) = (run_intention, self.network.as_ref()) {
                let snap = Snapshot {
                    angle: path::angle_between(&f, &n.direction),
                    distance: n.distance,
                    force: fnorm,
                };
                if let Some(y) = net.step(&mut c.lstm, &snap) {
                    c.probabilities = y;
                    let class = c.sequence.update(&self.cfg.rule, &y);
                    c.human_score = human_score(&y, class);
                }
            }
            c.human_influence = contention::human_influence(c.human_score, cc.lambda);
            let external =
                contention::external(self.human_weight, c.human_influence, c.accessibility);
            c.activation =
                contention::activation(&[(1.0, c.behaviour.task_influence), (1.0, external)]);
        }
        self.winner =
            contention::winner(self.candidates.iter().map(|c| (c.activation, c.eligible())));
        self.winner
    }

    /// The winner of the latest stage.
    pub fn winner(&self) -> Option<usize> {
        self.winner
    }

    /// How the partner's guidance stands to the winner (for the blending):
    /// recognised when its h_i (eq. 5) is above 0, opposed when the
    /// sequence rule assigned Opposite or Deviation Opposite, unselected
    /// with no winner, else unconfirmed.
    pub fn selection(&self) -> Selection {
        let Some(c) = self.winner.and_then(|i| self.candidates.get(i)) else {
            return Selection::Unselected;
        };
        match c.class() {
            Some(Class::Opposite | Class::DeviationOpposite) => Selection::Opposed,
            _ if c.human_influence > 0.0 => Selection::Recognised,
            _ => Selection::Unconfirmed,
        }
    }

    /// The winner's behaviour id.
    pub fn winner_id(&self) -> Option<u32> {
        self.winner
            .and_then(|i| self.candidates.get(i))
            .map(|c| c.behaviour.id)
    }

    /// The candidates, in the set's order.
    pub fn candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    /// m_h in force.
    pub fn human_weight(&self) -> f64 {
        self.human_weight
    }

    /// Write activations, scores, accessibility, classes and the winner.
    pub fn write_telemetry(&self, t: &mut Telemetry) {
        t.activations = [0.0; MAX_BEHAVIOURS];
        t.human_scores = [0.0; MAX_BEHAVIOURS];
        t.accessibility = [0.0; MAX_BEHAVIOURS];
        t.intention = [0; MAX_BEHAVIOURS];
        for (k, c) in self.candidates.iter().enumerate() {
            if let Some(v) = t.activations.get_mut(k) {
                *v = c.activation;
            }
            if let Some(v) = t.human_scores.get_mut(k) {
                *v = c.human_score;
            }
            if let Some(v) = t.accessibility.get_mut(k) {
                *v = c.accessibility;
            }
            if let Some(v) = t.intention.get_mut(k) {
                *v = c.class().map_or(0, |c| 1 + c as u8);
            }
        }
        t.winner_id = self.winner_id().unwrap_or(u32::MAX);
    }
}
