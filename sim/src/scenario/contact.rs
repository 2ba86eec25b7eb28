//! A scenario's `[contact]` section: seed 002's joint turn (design §11) —
//! the partner and the robot turn an object, the robot's interaction layer
//! reads the partner's intention from the force cues, the A* planner plans
//! the contact changes and rotations, and each started action's
//! constraints go to the **kernel's object task** as a plan in plan
//! layout 2; the object and the hands follow the kernel's object-task x_d
//! (telemetry `object_x_des`), and the partner model
//! ([`tandem_contact::turn`]) reacts to them with the wrench cues.
//!
//! ```toml
//! [contact]
//! object = "box"                 # a shipped object (scenarios/objects/NAME.toml) or a file path (relative: to the working directory)
//! start = { right = 0, left = 1 } # contact indices at 0°; default: the lowest valid grasp
//! [contact.partner]
//! targets = [{ at = 1.0, rotation_deg = 180.0 }]   # a later entry: a change of mind
//! reaction = 0.3                 # s
//! effort = 5.0                   # N·m
//! [contact.planner]              # PlannerConfig keys (docs/contact.md)
//! [contact.cues]                 # CueConfig keys (docs/contact.md)
//! ```
//!
//! The metrics ([`CONTACT_METRICS`]) are computed from the recorded data:
//! the kernel's telemetry (object-task x_d, ẋ_d, plan counters) and the
//! plant's partner model (the wrench cues, the partner's torque), not from
//! the interaction layer's own decisions.

use super::metrics::{self};
use super::run::Outcome;
use super::Scenario;
use crate::inproc::Simulation;
use anyhow::{Context, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use tandem_contact::constraints::{
    hand_dof, plan_message, task_pose, ActionConstraints, DOF_ROTATION, TASK_DOFS,
};
use tandem_contact::interaction::{CueConfig, WrenchSample};
use tandem_contact::planner::{Action, Goal, Hand, Planner, PlannerConfig, State};
use tandem_contact::turn::{
    simulate_with, Executed, Executor, PartnerScript, TurnError, TurnSample,
};
use tandem_contact::Object;
use tandem_hal::msg::{HostMessage, KernelState};
use tandem_kernel::GantryConfig;

/// The shipped objects, by name.
pub const OBJECTS: &[(&str, &str)] = &[
    ("box", include_str!("../../../scenarios/objects/box.toml")),
    (
        "l-shape",
        include_str!("../../../scenarios/objects/l-shape.toml"),
    ),
];

/// The metrics of a scenario with a `[contact]` section.
pub const CONTACT_METRICS: &[(&str, &str)] = &[
    (
        "contact_final_rotation_deg",
        "the object's rotation at the end, from the kernel's object-task x_d, deg",
    ),
    (
        "contact_goal_error_deg",
        "|final rotation − the partner's last target|, deg",
    ),
    (
        "contact_max_rotation_deg",
        "the largest rotation of the object during the run (kernel x_d), deg",
    ),
    (
        "contact_min_rotation_deg",
        "the smallest rotation of the object during the run (kernel x_d), deg",
    ),
    (
        "contact_max_regrasp_torque",
        "largest torque the partner supplies while a robot hand changes contact, N·m",
    ),
    (
        "contact_supporting_hand_moves",
        "recorded ticks in which a hand moves (kernel ẋ_d) while it carries load (normal force above the unload threshold)",
    ),
    (
        "contact_rotations_before_load",
        "rotations whose motion starts (kernel ẋ_d) without the partner's torque in that direction at or above the threshold",
    ),
    (
        "contact_moves_before_cue",
        "recorded ticks with object-task motion before the partner's first target",
    ),
    (
        "contact_actions",
        "actions the robot carried out (rotations and contact changes)",
    ),
    (
        "contact_plans_applied",
        "object-task plans the kernel applied (telemetry)",
    ),
    (
        "contact_plan_rejects",
        "object-task plans the kernel refused (telemetry: limits, host rejects)",
    ),
    (
        "contact_plans_made",
        "A* plans made by the interaction layer (the first and every replanning)",
    ),
];

fn reaction() -> f64 {
    0.3
}
fn effort() -> f64 {
    5.0
}

/// A partner target: at time `at` he wants the object at `rotation_deg`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetAt {
    /// Time, s (after the kernel is active).
    pub at: f64,
    /// Rotation, deg (a multiple of `[contact.cues] state_step_deg`).
    pub rotation_deg: f64,
}

/// The partner.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartnerSpec {
    /// What he wants, over time.
    pub targets: Vec<TargetAt>,
    /// Reaction time to a wait of the robot, s.
    #[serde(default = "reaction")]
    pub reaction: f64,
    /// Torque he applies in a rotation direction, N·m.
    #[serde(default = "effort")]
    pub effort: f64,
}

/// Start contacts at 0°.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    /// Right hand's contact index.
    pub right: usize,
    /// Left hand's contact index.
    pub left: usize,
}

/// The `[contact]` section.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSection {
    /// A shipped object's name ([`OBJECTS`]) or an object file's path
    /// (a relative one from the working directory, as `tandem contact-plan
    /// --object` reads it).
    pub object: String,
    /// Start contacts (default: the planner's lowest valid grasp at 0°).
    pub start: Option<StartSpec>,
    /// The partner.
    pub partner: PartnerSpec,
    /// Planner parameters.
    #[serde(default)]
    pub planner: PlannerConfig,
    /// Cue filter and thresholds.
    #[serde(default)]
    pub cues: CueConfig,
}

impl ContactSection {
    /// The object.
    pub fn object(&self) -> Result<Object> {
        if let Some((name, text)) = OBJECTS.iter().find(|(n, _)| *n == self.object) {
            return Object::from_toml(text, &format!("contact.object `{name}`"))
                .map_err(|e| anyhow::anyhow!("{e}"));
        }
        Object::from_file(&PathBuf::from(&self.object))
            .map_err(|e| anyhow::anyhow!("contact.object: {e}"))
    }

    /// The planner.
    pub fn planner(&self) -> Result<Planner> {
        self.planner
            .validate()
            .map_err(|e| anyhow::anyhow!("contact.planner.{e}"))?;
        Planner::new(self.object()?, self.planner)
            .map_err(|e| anyhow::anyhow!("contact.object `{}`: {e}", self.object))
    }

    /// The start state.
    pub fn start(&self, p: &Planner) -> Result<State> {
        match self.start {
            Some(s) => {
                let n = p.object().contacts.len();
                anyhow::ensure!(
                    s.right < n && s.left < n,
                    "contact.start: contact indices must be below {n} (the object's contacts)"
                );
                Ok(State {
                    angle: 0,
                    right: s.right,
                    left: s.left,
                })
            }
            None => p.default_start().ok_or_else(|| {
                anyhow::anyhow!(
                    "contact.object `{}`: no pair of contact points holds the object at 0° under the planner's rules",
                    self.object
                )
            }),
        }
    }

    /// The partner script in abstract states.
    pub fn script(&self) -> Result<PartnerScript> {
        let step = self.cues.state_step_deg;
        let mut targets = Vec::new();
        let mut last = f64::NEG_INFINITY;
        for (i, t) in self.partner.targets.iter().enumerate() {
            anyhow::ensure!(
                t.at.is_finite() && t.at >= 0.0 && t.at > last,
                "contact.partner.targets[{i}].at: must be >= 0 and after the previous target, got {}",
                t.at
            );
            last = t.at;
            let k = t.rotation_deg / step;
            anyhow::ensure!(
                k.is_finite() && (k - k.round()).abs() < 1e-9,
                "contact.partner.targets[{i}].rotation_deg: {} is not a multiple of the abstract state step {step}°",
                t.rotation_deg
            );
            targets.push((t.at, k.round() as i32));
        }
        anyhow::ensure!(
            !targets.is_empty(),
            "contact.partner.targets: at least one target"
        );
        for (k, v) in [
            ("reaction", self.partner.reaction),
            ("effort", self.partner.effort),
        ] {
            anyhow::ensure!(
                v.is_finite() && v > 0.0,
                "contact.partner.{k}: must be > 0, got {v}"
            );
        }
        Ok(PartnerScript {
            targets,
            reaction: self.partner.reaction,
            effort: self.partner.effort,
        })
    }

    /// Check every parameter, and that every target is reachable from the
    /// start (the planner's error names what makes it unreachable).
    pub fn validate(&self, duration: f64) -> Result<()> {
        self.cues
            .validate()
            .map_err(|e| anyhow::anyhow!("contact.cues.{e}"))?;
        let p = self.planner()?;
        let start = self.start(&p)?;
        let script = self.script()?;
        let per_state = self.cues.state_step_deg / self.planner.angle_step_deg;
        anyhow::ensure!(
            (per_state - per_state.round()).abs() < 1e-9 && per_state >= 1.0,
            "contact.cues.state_step_deg: {}° must be a whole number of planner angle steps ({}°)",
            self.cues.state_step_deg,
            self.planner.angle_step_deg
        );
        for (i, (at, target)) in script.targets.iter().enumerate() {
            anyhow::ensure!(
                *at < duration,
                "contact.partner.targets[{i}].at: {at} s is not within the duration {duration} s"
            );
            let angles = [target * per_state.round() as i32].into_iter().collect();
            p.plan(start, &Goal { angles }).map_err(|e| {
                anyhow::anyhow!(
                    "contact.partner.targets[{i}] ({}°): unreachable with object `{}`: {e}",
                    self.partner.targets[i].rotation_deg,
                    self.object
                )
            })?;
        }
        Ok(())
    }
}

/// What a contact run leaves for the metrics and the report.
#[derive(Debug, Clone)]
pub struct ContactTrace {
    /// The 200 Hz samples of the turn, `t` on the plant's clock.
    pub samples: Vec<TurnSample>,
    /// The actions, times on the plant's clock, with the state each starts
    /// from and its constraints.
    pub actions: Vec<(Executed, State, ActionConstraints)>,
    /// The start state.
    pub start: State,
    /// The task pose at the start (the object task's origin).
    pub origin: [f64; TASK_DOFS],
    /// When the turn began (plant time, s).
    pub t0: f64,
    /// A* plans made.
    pub plans_made: usize,
    /// The planner.
    pub planner: Planner,
    /// The cue thresholds.
    pub cues: CueConfig,
    /// The partner's targets (plant time s, deg).
    pub targets: Vec<(f64, f64)>,
}

/// What an executor that runs the actions on a kernel's object task (in
/// process, or `tandem planner --session` over iceoryx2) reads from the
/// kernel's telemetry: whether the action's plan was applied or refused,
/// the object task's pose, and whether the action has ended.
#[derive(Debug, Clone, Copy)]
pub struct PlanWatch {
    origin: [f64; TASK_DOFS],
    sequence: u32,
    applied_before: u32,
    rejects_before: u32,
    waited: u32,
}

impl PlanWatch {
    /// Watch plans of an object task whose x_d is relative to `origin`.
    pub fn new(origin: [f64; TASK_DOFS]) -> Self {
        PlanWatch {
            origin,
            sequence: 0,
            applied_before: 0,
            rejects_before: 0,
            waited: 0,
        }
    }

    /// The task pose the object task's x_d is relative to.
    pub fn origin(&self) -> &[f64; TASK_DOFS] {
        &self.origin
    }

    /// A new action's plan is about to be sent, with `t` the latest
    /// telemetry; returns its sequence number.
    pub fn begin(&mut self, t: &tandem_hal::msg::Telemetry) -> u32 {
        self.applied_before = t.object_plans;
        self.rejects_before = t.object_rejects.saturating_add(t.host_rejects);
        self.sequence = self.sequence.wrapping_add(1);
        self.waited = 0;
        self.sequence
    }

    /// One 5 ms sample of the running action from telemetry `t`: the task
    /// pose and whether the action has ended (plan applied, object task at
    /// rest). An error when the kernel refused the plan, or did not apply
    /// it within `patience` samples.
    pub fn follow(
        &mut self,
        t: &tandem_hal::msg::Telemetry,
        patience: u32,
    ) -> Result<([f64; TASK_DOFS], bool), TurnError> {
        if t.object_rejects.saturating_add(t.host_rejects) > self.rejects_before {
            return Err(TurnError::Constraints(
                "the kernel refused an object-task plan".into(),
            ));
        }
        let mut pose = self.origin;
        for (p, x) in pose.iter_mut().zip(t.object_x_des) {
            *p += x;
        }
        let applied = t.object_plans > self.applied_before;
        if !applied {
            self.waited += 1;
            if self.waited > patience {
                return Err(TurnError::Constraints(format!(
                    "the kernel did not apply the object-task plan within {} ms",
                    u64::from(patience) * 5
                )));
            }
        }
        Ok((pose, applied && t.object_motion == 0))
    }
}

/// Runs the actions on the kernel's object task of an in-process
/// simulation: sends each action's constraints as a layout-2 plan and
/// follows the telemetry's object-task x_d.
struct KernelExecutor<'a> {
    sim: &'a mut Simulation,
    watch: PlanWatch,
}

impl KernelExecutor<'_> {
    fn telemetry(&self) -> tandem_hal::msg::Telemetry {
        *self.sim.kernel.telemetry()
    }
}

impl Executor for KernelExecutor<'_> {
    fn start(&mut self, ac: &ActionConstraints, _from: &[f64; TASK_DOFS]) -> Result<(), TurnError> {
        let t = self.telemetry();
        let sequence = self.watch.begin(&t);
        let m = plan_message(
            ac,
            self.watch.origin(),
            sequence,
            tandem_hal::Instant(self.sim.plant.time_ns()),
        );
        self.sim.send(HostMessage::Plan(m));
        Ok(())
    }

    fn idle(&mut self) -> Result<(), TurnError> {
        for _ in 0..5 {
            self.sim.step();
        }
        if self.telemetry().state == KernelState::Fault as u8 {
            return Err(TurnError::Constraints("the kernel went to Fault".into()));
        }
        Ok(())
    }

    fn advance(&mut self) -> Result<([f64; TASK_DOFS], bool), TurnError> {
        for _ in 0..5 {
            self.sim.step();
        }
        let t = self.telemetry();
        if t.state == KernelState::Fault as u8 {
            return Err(TurnError::Constraints(
                "the kernel went to Fault during an action".into(),
            ));
        }
        // in process the plan arrives with the next tick: 50 ms is ample
        self.watch.follow(&t, 10)
    }
}

/// Run a scenario with a `[contact]` section in process.
pub fn run(s: &Scenario, c: &ContactSection, mut progress: impl FnMut(f64)) -> Result<Outcome> {
    let cfg = super::run::kernel_config(s)?;
    let planner = c.planner()?;
    let start = c.start(&planner)?;
    let script = c.script()?;
    let mut sim = Simulation::new(
        cfg,
        GantryConfig::default(),
        s.plant,
        s.human.clone(),
        s.seed,
    )?;
    sim.record_every = s.record_every;
    // tare and enable first: the turn's clock starts in Active
    let mut warm = 0u32;
    while sim.kernel.state() != KernelState::Active && warm < 3000 {
        sim.step();
        warm += 1;
    }
    let t0 = sim.plant.time();
    let origin = task_pose(&planner, start, 0.0);
    let limit = (s.duration - t0).max(0.0);
    let mut exec = KernelExecutor {
        sim: &mut sim,
        watch: PlanWatch::new(origin),
    };
    progress(t0);
    let turn = simulate_with(&planner, start, c.cues, &script, limit, &mut exec);
    let log = TurnLog::of(turn, t0, None);
    let mut transitions = Vec::new();
    let tr = sim.kernel.last_transition();
    if tr.to != KernelState::Init {
        transitions.push(format!(
            "t = {:7.3} s  {} -> {}  ({})",
            tr.tick as f64 * tandem_kernel::TICK_PERIOD_S,
            tr.from.name(),
            tr.to.name(),
            tr.reason
        ));
    }
    progress(sim.plant.time());
    let records = std::mem::take(&mut sim.records);
    let o = super::run::finish(s, records, transitions, None);
    Ok(with_turn(s, c, o, log))
}

/// What the turn's driver leaves: its samples and actions, `t` on the
/// kernel's clock (in process: the plant's). The session planner writes it
/// as JSON for the report.
#[derive(Debug, Clone, serde::Serialize, Deserialize)]
pub struct TurnLog {
    /// The 200 Hz samples.
    pub samples: Vec<TurnSample>,
    /// The actions.
    pub executed: Vec<Executed>,
    /// A* plans made.
    pub plans_made: usize,
    /// When the turn began (s).
    pub t0: f64,
    /// Why the turn did not complete, if it did not.
    pub failure: Option<String>,
}

impl TurnLog {
    /// The log of a turn that began at `t0`; `times`, when given, are the
    /// samples' own times (the kernel's, one per sample), else
    /// `t0 + the turn's time`.
    pub fn of(
        turn: Result<tandem_contact::turn::TurnResult, TurnError>,
        t0: f64,
        times: Option<&[f64]>,
    ) -> TurnLog {
        match turn {
            Ok(r) => {
                let at = |i: usize, t: f64| times.and_then(|v| v.get(i).copied()).unwrap_or(t + t0);
                // the samples' times map the turn's clock to the kernel's
                let map: Vec<(f64, f64)> = r
                    .samples
                    .iter()
                    .enumerate()
                    .map(|(i, x)| (x.t, at(i, x.t)))
                    .collect();
                let kernel_time = |t: f64| {
                    let i = map.partition_point(|m| m.0 < t - 1e-9);
                    map.get(i).map_or(t + t0, |m| m.1)
                };
                TurnLog {
                    executed: r
                        .executed
                        .iter()
                        .map(|e| Executed {
                            start: kernel_time(e.start),
                            end: kernel_time(e.end),
                            ..e.clone()
                        })
                        .collect(),
                    samples: r
                        .samples
                        .into_iter()
                        .zip(map.iter())
                        .map(|(x, m)| TurnSample { t: m.1, ..x })
                        .collect(),
                    plans_made: r.plans_made,
                    t0,
                    failure: None,
                }
            }
            Err(e) => TurnLog {
                samples: Vec::new(),
                executed: Vec::new(),
                plans_made: 0,
                t0,
                failure: Some(format!("the turn did not complete: {e}")),
            },
        }
    }
}

/// The outcome `o` of a `[contact]` scenario's run with its turn: the
/// trace, the contact metrics and the verdicts (a failed turn is the run's
/// failure).
pub fn with_turn(s: &Scenario, c: &ContactSection, mut o: Outcome, log: TurnLog) -> Outcome {
    if let Some(f) = &log.failure {
        o.failure.get_or_insert_with(|| f.clone());
    }
    match trace_of(c, log) {
        Ok(Some(t)) => {
            o.metrics.extend(metrics_of(&t, &o.records));
            o.verdicts = metrics::judge(s, &o.metrics);
            o.contact = Some(t);
        }
        Ok(None) => {}
        Err(e) => {
            o.failure.get_or_insert_with(|| format!("{e:#}"));
        }
    }
    o
}

/// The trace of a turn's log (`None` for a turn that did not complete).
pub fn trace_of(c: &ContactSection, log: TurnLog) -> Result<Option<ContactTrace>> {
    if log.failure.is_some() {
        return Ok(None);
    }
    let planner = c.planner()?;
    let start = c.start(&planner)?;
    let mut state = start;
    let mut actions = Vec::new();
    for e in log.executed {
        let ac = tandem_contact::constraints::action_constraints(&planner, state, e.action, 0.0)
            .context("replaying the actions")?;
        let from = state;
        state = apply(state, e.action);
        actions.push((e, from, ac));
    }
    Ok(Some(ContactTrace {
        samples: log.samples,
        actions,
        start,
        origin: task_pose(&planner, start, 0.0),
        t0: log.t0,
        plans_made: log.plans_made,
        planner,
        cues: c.cues,
        targets: c
            .partner
            .targets
            .iter()
            .map(|t| (t.at + log.t0, t.rotation_deg))
            .collect(),
    }))
}

/// The state after `a`.
pub fn apply(s: State, a: Action) -> State {
    match a {
        Action::Rotate { to, .. } => State { angle: to, ..s },
        Action::ChangeContact {
            hand: Hand::Right,
            to,
            ..
        } => State { right: to, ..s },
        Action::ChangeContact {
            hand: Hand::Left,
            to,
            ..
        } => State { left: to, ..s },
    }
}

/// The wrench cue in force at `t`: the last turn sample at or before it
/// (a sample's wrench holds for its 5 ms).
fn wrench_at(samples: &[TurnSample], t: f64) -> Option<WrenchSample> {
    let i = samples.partition_point(|s| s.t <= t + 1e-9);
    samples.get(i.checked_sub(1)?).map(|s| s.wrench)
}

/// The contact metrics of a run from its records (kernel telemetry) and
/// the plant's partner samples.
pub fn metrics_of(t: &ContactTrace, records: &[crate::inproc::Record]) -> BTreeMap<String, f64> {
    let mut m = BTreeMap::new();
    let rot = |r: &crate::inproc::Record| {
        (t.origin[DOF_ROTATION] + r.telemetry.object_x_des[DOF_ROTATION]).to_degrees()
    };
    let last = records.last();
    let final_deg = last.map_or(f64::NAN, rot);
    m.insert("contact_final_rotation_deg".into(), final_deg);
    let goal = t.targets.last().map_or(f64::NAN, |x| x.1);
    m.insert("contact_goal_error_deg".into(), (final_deg - goal).abs());
    let rots: Vec<f64> = records.iter().map(rot).collect();
    m.insert(
        "contact_max_rotation_deg".into(),
        rots.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    m.insert(
        "contact_min_rotation_deg".into(),
        rots.iter().copied().fold(f64::INFINITY, f64::min),
    );
    m.insert(
        "contact_max_regrasp_torque".into(),
        t.samples
            .iter()
            .map(|s| s.regrasp_torque)
            .fold(0.0, f64::max),
    );
    let moving = |v: f64| v.abs() > 1e-6;
    let mut supporting = 0.0;
    let mut before_load = 0.0;
    let mut before_cue = 0.0;
    let first_cue = t.targets.first().map_or(f64::INFINITY, |x| x.0);
    let mut rotating = false;
    for r in records {
        let v = &r.telemetry.object_v_des;
        let any = v.iter().any(|x| moving(*x));
        if any && r.t < first_cue {
            before_cue += 1.0;
        }
        let Some(w) = wrench_at(&t.samples, r.t) else {
            continue;
        };
        for (hand, normal) in [(Hand::Left, w.left_normal), (Hand::Right, w.right_normal)] {
            let d = hand_dof(hand);
            let hand_moves = v
                .get(d..d + 3)
                .is_some_and(|x| x.iter().any(|y| moving(*y)));
            if hand_moves && normal > t.cues.unload_threshold {
                supporting += 1.0;
            }
        }
        let wr = v.get(DOF_ROTATION).copied().unwrap_or(0.0);
        if moving(wr) && !rotating {
            // a rotation starts: the partner's torque that way
            if w.torque * wr.signum() < t.cues.torque_threshold {
                before_load += 1.0;
            }
        }
        rotating = moving(wr);
    }
    m.insert("contact_supporting_hand_moves".into(), supporting);
    m.insert("contact_rotations_before_load".into(), before_load);
    m.insert("contact_moves_before_cue".into(), before_cue);
    m.insert("contact_actions".into(), t.actions.len() as f64);
    let tel = last.map(|r| r.telemetry).unwrap_or_default();
    m.insert("contact_plans_applied".into(), f64::from(tel.object_plans));
    m.insert(
        "contact_plan_rejects".into(),
        f64::from(tel.object_rejects) + f64::from(tel.host_rejects),
    );
    m.insert("contact_plans_made".into(), t.plans_made as f64);
    m
}
