//! Scenario files: what a run does and how it is judged.
//!
//! A scenario is a TOML file (see `scenarios/README.md` for every key):
//! the partner model, the plant, the kernel's mode, timed events (planner
//! results, operator commands) and the criteria the run must meet. Unknown
//! keys, missing values and impossible parameters are refused with the key
//! and the reason.

pub mod arm;
pub mod assist;
pub mod contact;
pub mod handover;
pub mod metrics;
pub mod ranges;
pub mod run;
pub mod task;

use crate::plant::human::HumanParams;
use crate::plant::PlantParams;
use serde::Deserialize;
use std::path::Path;
use tandem_hal::msg::{Mode, OperatorCode};
use tandem_kernel::{FollowerKind, KernelConfig};

/// The default scenario (`scenarios/co-carry-lateral.toml`): what `tandem
/// run` and `tandem kernel` play when they are given no file.
pub const DEFAULT_SCENARIO: &str = include_str!("../../../scenarios/co-carry-lateral.toml");

/// The partner of the default scenario.
pub fn default_human() -> HumanParams {
    Scenario::from_toml(DEFAULT_SCENARIO, "default scenario")
        .map(|s| s.human)
        .unwrap_or_default()
}

/// The kernel's configuration as a scenario starts from it: the kernel's
/// own defaults ([`KernelConfig::default`]) except that following starts
/// without an operator command (`auto_enable = true`). A scenario's
/// `[kernel]` table is laid over this, key by key, and deserialized into
/// [`KernelConfig`] with the kernel's own names (`scenarios/README.md`).
pub fn default_kernel() -> KernelConfig {
    KernelConfig {
        auto_enable: true,
        ..KernelConfig::default()
    }
}

/// Check a kernel configuration the way the kernel does when it is built
/// ([`tandem_kernel::Kernel::new`]); the error names the key under `kernel.`.
pub fn check_kernel(cfg: &KernelConfig) -> anyhow::Result<()> {
    let gantry = tandem_kernel::Gantry::new(tandem_kernel::GantryConfig::default())
        .map_err(|e| anyhow::anyhow!("gantry: {e}"))?;
    tandem_kernel::Kernel::<_, 4>::new(*cfg, gantry)
        .map(|_| ())
        .map_err(|e| anyhow::anyhow!("kernel: {e}"))
}

/// Deep merge of TOML tables: every key of `over` replaces (or, for a
/// table, is merged into) the same key of `base`.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// `[kernel.admittance]` as per-axis arrays: `mass`, `damping` (D) or
/// `damping_ratio` (ζ), `stiffness`, each `[x, y, z]` or `[x, y, z, yaw]`
/// (with three values, yaw keeps its default), rewritten into the kernel's
/// `axes = [{ mass, damping, stiffness }, …]`.
fn admittance_arrays(over: &mut toml::Table) -> Result<(), String> {
    const KEYS: [&str; 4] = ["mass", "damping", "damping_ratio", "stiffness"];
    let Some(toml::Value::Table(adm)) = over.get_mut("admittance") else {
        return Ok(());
    };
    if !KEYS.iter().any(|k| adm.contains_key(*k)) {
        return Ok(());
    }
    if adm.contains_key("axes") {
        return Err("kernel.admittance: give either `axes` or the per-axis arrays (`mass`, `damping` or `damping_ratio`, `stiffness`), not both".into());
    }
    if adm.contains_key("damping") && adm.contains_key("damping_ratio") {
        return Err(
            "kernel.admittance: give either `damping` (D) or `damping_ratio` (ζ), not both".into(),
        );
    }
    let defaults =
        toml::Value::try_from(default_kernel().admittance.axes).map_err(|e| e.to_string())?;
    let toml::Value::Array(mut axes) = defaults else {
        return Err("kernel.admittance: default axes".into());
    };
    for key in KEYS {
        let Some(v) = adm.remove(key) else { continue };
        let values = match &v {
            toml::Value::Array(a) if a.len() == 3 || a.len() == 4 => a.clone(),
            toml::Value::Array(a) => {
                return Err(format!(
                    "kernel.admittance.{key}: 3 values (x, y, z) or 4 (x, y, z, yaw), got {}",
                    a.len()
                ))
            }
            _ => {
                return Err(format!(
                    "kernel.admittance.{key}: an array [x, y, z] or [x, y, z, yaw]"
                ))
            }
        };
        for (axis, x) in axes.iter_mut().zip(values) {
            let Some(t) = axis.as_table_mut() else {
                continue;
            };
            match key {
                "damping" => {
                    t.insert(
                        "damping".into(),
                        toml::Value::Table(toml::Table::from_iter([(
                            "coefficient".to_string(),
                            x,
                        )])),
                    );
                }
                "damping_ratio" => {
                    t.insert(
                        "damping".into(),
                        toml::Value::Table(toml::Table::from_iter([("ratio".to_string(), x)])),
                    );
                }
                k => {
                    t.insert(k.into(), x);
                }
            }
        }
    }
    adm.insert("axes".into(), toml::Value::Array(axes));
    Ok(())
}

/// `[kernel]`: the scenario's table laid over [`default_kernel`]; an unknown
/// key or a value of the wrong type is refused by name.
fn kernel_over_defaults<'de, D: serde::Deserializer<'de>>(d: D) -> Result<KernelConfig, D::Error> {
    use serde::de::Error;
    let mut over = toml::Table::deserialize(d)?;
    admittance_arrays(&mut over).map_err(D::Error::custom)?;
    let mut base = toml::Table::try_from(default_kernel()).map_err(D::Error::custom)?;
    merge(&mut base, over);
    KernelConfig::deserialize(toml::Value::Table(base)).map_err(D::Error::custom)
}

/// A target of a planner event.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// Pose `[x, y, z, yaw]`.
    pub position: [f64; 4],
    /// May be selected.
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Task-structure term t_i.
    #[serde(default)]
    pub relevance: f64,
}

fn yes() -> bool {
    true
}

/// A planner result sent at a time.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanSpec {
    /// New mode, if any: `passive`, `guided` or `proactive`.
    pub mode: Option<Mode>,
    /// New target list, if any.
    #[serde(default)]
    pub targets: Vec<TargetSpec>,
    /// An orientation plan (plan layout 3, an arm with
    /// `[kernel.orientation] enabled = true`), if any: rest-to-rest
    /// waypoints of the flange orientation.
    #[serde(default)]
    pub orientation: Vec<OrientationWaypoint>,
}

/// A waypoint of an orientation plan: the flange orientation `rotation`
/// (the rotation vector φ, rad, world frame, relative to the orientation
/// the arm had at the enable: q = exp(φ) ⊗ q_ref), reached at rest `time`
/// seconds after the kernel applies the plan.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrientationWaypoint {
    /// s after the plan is applied (> 0, increasing).
    pub time: f64,
    /// φ, rad.
    pub rotation: [f64; 3],
}

/// A timed event.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Event {
    /// Time, s.
    pub at: f64,
    /// A planner result.
    pub plan: Option<PlanSpec>,
    /// An operator command: `enable`, `hold`, `resume`, `reset` or `disable`.
    pub operator: Option<OperatorCode>,
}

/// A pass/fail criterion on one metric.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Criterion {
    /// Metric name (see [`metrics::METRICS`]).
    pub metric: String,
    /// Lower bound (inclusive).
    pub min: Option<f64>,
    /// Upper bound (inclusive).
    pub max: Option<f64>,
    /// What the criterion means, for the report.
    #[serde(default)]
    pub description: String,
}

/// A variant of a scenario: the same session with other kernel settings
/// (e.g. one per mode or per follower), reported side by side.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// Variant name (appended to the scenario name).
    pub name: String,
    /// Mode override.
    pub mode: Option<Mode>,
    /// Follower override.
    pub follower: Option<FollowerKind>,
    /// Balance override of the `[task]` section (m_h of seed 003 eq. 3).
    pub balance: Option<tandem_kernel::task::Balance>,
    /// The partner's targets of the `[contact]` section for this variant
    /// (replacing the section's).
    pub partner_targets: Option<Vec<contact::TargetAt>>,
    /// Criteria of this variant only (added to the scenario's).
    #[serde(default)]
    pub criteria: Vec<Criterion>,
}

/// A criterion across variants: the metric must increase in the given order.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ordering {
    /// Metric name.
    pub metric: String,
    /// Variant names, from the smallest value to the largest.
    pub ascending: Vec<String>,
    /// What it means.
    #[serde(default)]
    pub description: String,
}

/// A scenario.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (the report folder).
    pub name: String,
    /// What it shows.
    #[serde(default)]
    pub description: String,
    /// The experiment of the source papers it reproduces.
    #[serde(default)]
    pub paper: String,
    /// Simulated duration, s.
    pub duration: f64,
    /// Noise seed.
    #[serde(default)]
    pub seed: u64,
    /// Record every this many ticks.
    #[serde(default = "five")]
    pub record_every: u64,
    /// The kernel's configuration ([`default_kernel`] with the file's
    /// `[kernel]` table laid over it).
    #[serde(default = "default_kernel", deserialize_with = "kernel_over_defaults")]
    pub kernel: KernelConfig,
    /// The machine: the gantry (default) or a serial arm
    /// ([`crate::robot`]).
    #[serde(default)]
    pub robot: crate::robot::RobotSection,
    /// The plant.
    #[serde(default)]
    pub plant: PlantParams,
    /// The partner.
    #[serde(default)]
    pub human: HumanParams,
    /// The simulated camera (absent: no vision).
    pub vision: Option<crate::camera::VisionConfig>,
    /// Hand-over cues of the partner over time (absent: none; seed 001).
    pub handover: Option<handover::HandoverSection>,
    /// The working memory driving the kernel's contention (absent: none;
    /// seed 003).
    pub task: Option<task::TaskSection>,
    /// Seed 002's joint turn (absent: none): the object, the partner, the
    /// planner and the cues.
    pub contact: Option<contact::ContactSection>,
    /// The assisting planner fed live (absent: none; seed 000 eq. 12–17):
    /// the workspace, the deadline, the planner's settings.
    pub assist: Option<assist::AssistSection>,
    /// Timed events.
    #[serde(default)]
    pub events: Vec<Event>,
    /// Criteria.
    #[serde(default)]
    pub criteria: Vec<Criterion>,
    /// Variants (empty: one run).
    #[serde(default)]
    pub variants: Vec<Variant>,
    /// Orderings across variants.
    #[serde(default)]
    pub orderings: Vec<Ordering>,
}

fn five() -> u64 {
    5
}

impl Scenario {
    /// The runs this scenario expands to: itself, or one per variant with
    /// the variant's overrides and the name `NAME-VARIANT`.
    pub fn expand(&self) -> Vec<(Option<String>, Scenario)> {
        if self.variants.is_empty() {
            return vec![(None, self.clone())];
        }
        self.variants
            .iter()
            .map(|v| {
                let mut s = self.clone();
                s.name = format!("{}-{}", self.name, v.name);
                if let Some(m) = v.mode {
                    s.kernel.mode = m;
                }
                if let Some(f) = v.follower {
                    s.kernel.follower = f;
                }
                if let (Some(p), Some(c)) = (&v.partner_targets, s.contact.as_mut()) {
                    c.partner.targets = p.clone();
                }
                if let (Some(b), Some(t)) = (v.balance, s.task.as_mut()) {
                    t.balance = b;
                    t.human_weight = None;
                }
                s.criteria.extend(v.criteria.iter().cloned());
                s.variants.clear();
                s.orderings.clear();
                (Some(v.name.clone()), s)
            })
            .collect()
    }

    /// Shorten to at most `max` seconds (events after the end are dropped).
    pub fn shorten(&mut self, max: f64) -> anyhow::Result<()> {
        anyhow::ensure!(
            max.is_finite() && max > 0.0,
            "--max-seconds: must be finite and > 0 s, got {max}"
        );
        self.duration = self.duration.min(max);
        let end = self.duration;
        self.events.retain(|e| e.at <= end);
        Ok(())
    }

    /// Parse and validate a scenario from TOML text; `origin` names it in
    /// errors. The checks, in order: TOML syntax; a planner script
    /// (`[[step]]` tables) is named as such; unknown keys and wrong types;
    /// every number within its plausible range ([`ranges`]); the kernel's
    /// own checks and the rest of [`Scenario::validate`].
    pub fn from_toml(text: &str, origin: &str) -> anyhow::Result<Self> {
        let s = Self::parse(text, origin)?;
        s.validate().map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
        Ok(s)
    }

    /// Syntax, keys, types and ranges (no [`Scenario::validate`]).
    fn parse(text: &str, origin: &str) -> anyhow::Result<Self> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
        if table.contains_key("step") && !table.contains_key("duration") {
            anyhow::bail!(
                "{origin}: a planner script (`[[step]]` tables, for `tandem planner --scenario FILE`), not a scenario"
            );
        }
        let s: Scenario = toml::from_str(text).map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
        ranges::check(&table).map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
        Ok(s)
    }

    /// Load a scenario file (a `[task]` section's relative paths are
    /// relative to its folder).
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let origin = path.display().to_string();
        let mut s = Self::parse(&text, &origin)?;
        if let Some(t) = s.task.as_mut() {
            t.base = task::base_of(path);
        }

        s.validate().map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
        Ok(s)
    }

    /// True when `name` is a metric of this scenario: one of
    /// [`metrics::METRICS`], or a phase metric of its `[handover]` section.
    pub fn knows_metric(&self, name: &str) -> bool {
        metrics::METRICS.iter().any(|(m, _)| *m == name)
            || self.handover.as_ref().is_some_and(|h| h.knows_metric(name))
            || (self.task.is_some() && task::TASK_METRICS.iter().any(|(m, _)| *m == name))
            || (self.contact.is_some() && contact::CONTACT_METRICS.iter().any(|(m, _)| *m == name))
            || (self.assist.is_some() && assist::ASSIST_METRICS.iter().any(|(m, _)| *m == name))
            || (self.robot.kind != crate::robot::RobotKind::Gantry
                && arm::ARM_METRICS.iter().any(|(m, _)| *m == name))
    }

    /// The scenario's robot, resolved against `plant.start` (an arm's
    /// start joints solved from its seed posture); the error names the key.
    pub fn robot(&self) -> anyhow::Result<crate::robot::Robot> {
        crate::robot::Robot::resolve(&self.robot, &self.plant.start)
    }

    /// Check every parameter; the error names the key.
    pub fn validate(&self) -> anyhow::Result<()> {
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            anyhow::bail!("name: must be non-empty, letters, digits, '-' or '_'");
        }
        if !(self.duration.is_finite() && self.duration > 0.0 && self.duration <= 600.0) {
            anyhow::bail!("duration: must be in (0, 600] s, got {}", self.duration);
        }
        if self.record_every == 0 {
            anyhow::bail!("record_every: must be >= 1");
        }
        let robot = self.robot()?;
        if robot.chain.is_some() {
            if self.plant.drive != crate::plant::drive::DriveParams::default() {
                anyhow::bail!("plant.drive: an arm's drives come from its joint table (robot.kind = \"{}\"); leave [plant.drive] out", robot.kind.name());
            }
            for (present, what) in [
                (self.contact.is_some(), "a [contact] section"),
                (self.assist.is_some(), "an [assist] section"),
                (
                    self.vision
                        .as_ref()
                        .is_some_and(|v| v.source == crate::pixel_camera::VisionSource::Pixels),
                    "a pixel camera ([vision] source = \"pixels\")",
                ),
            ] {
                if present {
                    anyhow::bail!(
                        "robot.kind: the {} runs no scenario with {what} (those are the gantry's)",
                        robot.kind.name()
                    );
                }
            }
        }
        robot
            .kernel(self.kernel)
            .map(|_| ())
            .map_err(|e| anyhow::anyhow!("kernel: {e}"))?;
        if !(self.plant.object_mass.is_finite() && self.plant.object_mass >= 0.0) {
            anyhow::bail!("plant.object_mass: must be finite and >= 0");
        }
        self.human.validate().map_err(anyhow::Error::msg)?;
        if let Some(v) = &self.vision {
            v.validate().map_err(|e| anyhow::anyhow!("vision: {e}"))?;
        }
        if let Some(h) = &self.handover {
            h.validate(self.duration)?;
        }
        if let Some(t) = &self.task {
            t.validate()?;
        }
        if let Some(c) = &self.contact {
            for (present, what) in [
                (!self.events.is_empty(), "[[events]]"),
                (self.task.is_some(), "a [task] section"),
                (self.handover.is_some(), "a [handover] section"),
                (self.vision.is_some(), "a [vision] section"),
            ] {
                if present {
                    anyhow::bail!("contact: a [contact] scenario cannot have {what} (the joint turn drives the session alone)");
                }
            }
            c.validate(self.duration)?;
            for (i, v) in self.variants.iter().enumerate() {
                if let Some(p) = &v.partner_targets {
                    let mut c = c.clone();
                    c.partner.targets = p.clone();
                    c.validate(self.duration)
                        .map_err(|e| anyhow::anyhow!("variants[{i}].partner_targets: {e}"))?;
                }
            }
        }
        if let Some(a) = &self.assist {
            if self.contact.is_some() {
                anyhow::bail!("assist: a [contact] scenario cannot have an [assist] section");
            }
            if self.vision.is_none() {
                anyhow::bail!("assist: the assisting planner is fed by the vision summaries: the scenario needs a [vision] section");
            }
            if !self.kernel.trust_gating {
                anyhow::bail!("assist: the planner plans while the trust gate is open: set `trust_gating = true` in [kernel]");
            }
            a.validate(self.duration)?;
        }
        if self.contact.is_none() {
            if let Some(i) = self
                .variants
                .iter()
                .position(|v| v.partner_targets.is_some())
            {
                anyhow::bail!(
                    "variants[{i}].partner_targets: the scenario has no [contact] section"
                );
            }
        }
        for (i, e) in self.events.iter().enumerate() {
            if !(e.at.is_finite() && e.at >= 0.0 && e.at <= self.duration) {
                anyhow::bail!("events[{i}].at: must be within [0, duration]");
            }
            match (&e.plan, &e.operator) {
                (Some(p), None) => {
                    if !p.orientation.is_empty() {
                        let arm6 = self.robot.kind != crate::robot::RobotKind::Gantry
                            && self.kernel.orientation.enabled;
                        if !arm6 {
                            anyhow::bail!("events[{i}].plan.orientation: an orientation plan needs an arm ([robot]) with `[kernel.orientation] enabled = true`");
                        }
                        if p.orientation.len() > tandem_hal::msg::MAX_PLAN_CONSTRAINTS {
                            anyhow::bail!(
                                "events[{i}].plan.orientation: at most {} waypoints",
                                tandem_hal::msg::MAX_PLAN_CONSTRAINTS
                            );
                        }
                        let mut last = 0.0;
                        for (j, w) in p.orientation.iter().enumerate() {
                            if !(w.time.is_finite() && w.time > last) {
                                anyhow::bail!("events[{i}].plan.orientation[{j}].time: must be finite and later than the one before (the first > 0)");
                            }
                            if !w.rotation.iter().all(|v| v.is_finite()) {
                                anyhow::bail!("events[{i}].plan.orientation[{j}].rotation: must be finite");
                            }
                            last = w.time;
                        }
                    }
                    if p.targets.len() > tandem_hal::msg::MAX_TARGETS {
                        anyhow::bail!(
                            "events[{i}].plan.targets: at most {} targets",
                            tandem_hal::msg::MAX_TARGETS
                        );
                    }
                    if p.targets
                        .iter()
                        .any(|t| !t.position.iter().all(|v| v.is_finite()))
                    {
                        anyhow::bail!("events[{i}].plan.targets: positions must be finite");
                    }
                }
                (None, Some(OperatorCode::SetMode)) => anyhow::bail!(
                    "events[{i}].operator: `set-mode` carries no mode here; change the mode with `plan = {{ mode = … }}`"
                ),
                (None, Some(_)) => {}
                _ => anyhow::bail!("events[{i}]: needs exactly one of `plan` or `operator`"),
            }
        }
        for (i, v) in self.variants.iter().enumerate() {
            if v.name.is_empty()
                || !v
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                anyhow::bail!("variants[{i}].name: must be non-empty, letters, digits, '-' or '_'");
            }
            if v.balance.is_some() && self.task.is_none() {
                anyhow::bail!("variants[{i}].balance: the scenario has no [task] section");
            }
            for (j, c) in v.criteria.iter().enumerate() {
                if !self.knows_metric(&c.metric) {
                    anyhow::bail!(
                        "variants[{i}].criteria[{j}].metric: unknown metric `{}`",
                        c.metric
                    );
                }
                if c.min.is_none() && c.max.is_none() {
                    anyhow::bail!("variants[{i}].criteria[{j}]: needs `min` or `max`");
                }
            }
        }
        for (i, o) in self.orderings.iter().enumerate() {
            if !self.knows_metric(&o.metric) {
                anyhow::bail!("orderings[{i}].metric: unknown metric `{}`", o.metric);
            }
            for n in &o.ascending {
                if !self.variants.iter().any(|v| &v.name == n) {
                    anyhow::bail!("orderings[{i}].ascending: no variant named `{n}`");
                }
            }
        }
        for (i, c) in self.criteria.iter().enumerate() {
            if !self.knows_metric(&c.metric) {
                anyhow::bail!(
                    "criteria[{i}].metric: unknown metric `{}` (known: {})",
                    c.metric,
                    metrics::names()
                );
            }
            if c.min.is_none() && c.max.is_none() {
                anyhow::bail!("criteria[{i}]: needs `min` or `max`");
            }
            if let (Some(a), Some(b)) = (c.min, c.max) {
                if a > b {
                    anyhow::bail!("criteria[{i}]: min > max");
                }
            }
        }
        Ok(())
    }
}
