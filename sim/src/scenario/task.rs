//! A scenario's `[task]` section: seed 003's working memory
//! ([`crate::task`]) driving the kernel's contention, and the task metrics.
//!
//! ```toml
//! [task]
//! schema = "tapping"          # a shipped schema (scenarios/schemas/NAME.toml) or a path to one
//! tools = ["tap"]
//! balance = "balanced"        # target-guided (85–15) | balanced (60–40) | human-guided (25–75)
//! human_weight = 0.4          # m_h instead of a named balance
//! network = "default"         # the intention network: "default" (shipped), "none", or a TDLS file
//! order = ["tapped(3)", "tapped(1)"]   # the partner's order, for `task_order_ok`
//! [task.waypoints]
//! "1.approach" = [0.25, 0.1, 0.0, 0.0]
//! ```
//!
//! Relative paths are relative to the scenario file. The memory is updated
//! every 5 ms of kernel time from the measured pose and the commanded speed
//! in the kernel's telemetry, in process and in `tandem planner --session`
//! alike; the metrics replay it over the run's records, so both modes are
//! judged the same way.

use crate::inproc::Record;
use crate::task::{Schema, WorkingMemory, WorldSpec};
use anyhow::Result;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tandem_kernel::task::Balance;

/// The shipped schemas, by name.
pub const SCHEMAS: &[(&str, &str)] = &[
    (
        "tapping",
        include_str!("../../../scenarios/schemas/tapping.toml"),
    ),
    (
        "waypoints",
        include_str!("../../../scenarios/schemas/waypoints.toml"),
    ),
];

/// The `[task]` section.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSection {
    /// A shipped schema's name or a schema file's path.
    pub schema: String,
    /// Named waypoints.
    pub waypoints: BTreeMap<String, [f64; 4]>,
    /// Mounted tools.
    #[serde(default)]
    pub tools: Vec<String>,
    /// The balance (m_h of eq. 3), unless `human_weight` is given.
    #[serde(default)]
    pub balance: Balance,
    /// m_h directly.
    pub human_weight: Option<f64>,
    /// `default`, `none` or a TDLS file.
    #[serde(default = "default_network")]
    pub network: String,
    /// The order in which the partner wants the facts latched.
    #[serde(default)]
    pub order: Vec<String>,
    /// `waypoint(W).reached` within this distance, m.
    #[serde(default = "reach_radius")]
    pub reach_radius: f64,
    /// … and below this speed, m/s.
    #[serde(default = "reach_speed")]
    pub reach_speed: f64,
    /// `busy` within this distance of a pending target, m.
    #[serde(default = "busy_radius")]
    pub busy_radius: f64,
    /// One behaviour to follow closely (seed 003 Fig. 4): the `watch_*`
    /// metrics.
    pub watch: Option<Watch>,
    /// The scenario file's folder (set when loading a file).
    #[serde(skip)]
    pub base: Option<PathBuf>,
}

/// The behaviour the `watch_*` metrics follow.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Watch {
    /// The behaviour's node name, e.g. `reach(4)`.
    pub behaviour: String,
    /// A waypoint whose distance at the first win is `watch_near_distance`.
    pub near: String,
}

fn default_network() -> String {
    "default".into()
}
fn reach_radius() -> f64 {
    0.02
}
fn reach_speed() -> f64 {
    0.05
}
fn busy_radius() -> f64 {
    0.05
}

/// Metrics of a `[task]` scenario.
pub const TASK_METRICS: &[(&str, &str)] = &[
    (
        "task_facts",
        "facts the working memory's processes latched (holes tapped)",
    ),
    (
        "task_order_ok",
        "1 when the facts were latched in the order `task.order` lists, else 0",
    ),
    ("task_time", "time of the last latched fact, s (∞ if none)"),
    (
        "winner_switches",
        "times the contention's winner changed to another behaviour",
    ),
    (
        "watch_first_win",
        "time the watched behaviour first wins the contention, s (∞ if never)",
    ),
    (
        "watch_score_time",
        "time its human score s_h first exceeds λ, s (∞ if never)",
    ),
    ("watch_win_delay", "watch_first_win − watch_score_time, s"),
    (
        "watch_near_distance",
        "distance from the end effector to the `near` waypoint at the first win, m",
    ),
];

impl TaskSection {
    fn path(&self, p: &str) -> PathBuf {
        match &self.base {
            Some(b) => b.join(p),
            None => PathBuf::from(p),
        }
    }

    /// The schema.
    pub fn load_schema(&self) -> Result<Schema> {
        if let Some((_, text)) = SCHEMAS.iter().find(|(n, _)| *n == self.schema) {
            return toml::from_str(text)
                .map_err(|e| anyhow::anyhow!("task.schema `{}`: {e}", self.schema));
        }
        Schema::load(&self.path(&self.schema)).map_err(|e| anyhow::anyhow!("task.schema: {e}"))
    }

    /// m_h.
    pub fn human_weight(&self) -> f64 {
        self.human_weight
            .unwrap_or_else(|| self.balance.human_weight())
    }

    /// A fresh working memory for a run.
    pub fn memory(&self) -> Result<WorkingMemory> {
        let world = WorldSpec {
            waypoints: self.waypoints.clone(),
            tools: self.tools.clone(),
            reach_radius: self.reach_radius,
            reach_speed: self.reach_speed,
            busy_radius: self.busy_radius,
        };
        WorkingMemory::new(&self.load_schema()?, world, self.human_weight(), 255)
            .map_err(|e| anyhow::anyhow!("task: {e}"))
    }

    /// The intention network's table bytes (`None` for `none`), leaked to
    /// `'static` for the kernel (once per run).
    pub fn network_bytes(&self) -> Result<Option<&'static [u8]>> {
        match self.network.as_str() {
            "none" => Ok(None),
            "default" => Ok(Some(tandem_kernel::intention::DEFAULT_TABLE)),
            p => {
                let path = self.path(p);
                let bytes = std::fs::read(&path).map_err(|e| {
                    anyhow::anyhow!("task.network: reading {}: {e}", path.display())
                })?;
                Ok(Some(Box::leak(bytes.into_boxed_slice())))
            }
        }
    }

    /// The checked intention network.
    pub fn network(&self) -> Result<Option<tandem_kernel::intention::Network<'static>>> {
        match self.network_bytes()? {
            None => Ok(None),
            Some(b) => tandem_kernel::intention::Network::from_bytes(b)
                .map(Some)
                .map_err(|e| anyhow::anyhow!("task.network `{}`: {e}", self.network)),
        }
    }

    /// Check the section (schema, waypoints, network, numbers).
    pub fn validate(&self) -> Result<()> {
        if let Some(m) = self.human_weight {
            anyhow::ensure!(
                m.is_finite() && (0.0..=1.0).contains(&m),
                "task.human_weight: must be in [0, 1], got {m}"
            );
        }
        for (k, v) in [
            ("reach_radius", self.reach_radius),
            ("reach_speed", self.reach_speed),
            ("busy_radius", self.busy_radius),
        ] {
            anyhow::ensure!(v.is_finite() && v > 0.0, "task.{k}: must be > 0, got {v}");
        }
        let wm = self.memory()?;
        self.network()?;
        if let Some(w) = &self.watch {
            anyhow::ensure!(
                wm.nodes()
                    .iter()
                    .any(|n| n.name == w.behaviour && n.target.is_some()),
                "task.watch.behaviour: no behaviour with a target named `{}`",
                w.behaviour
            );
            anyhow::ensure!(
                self.waypoints.contains_key(&w.near),
                "task.watch.near: no waypoint `{}`",
                w.near
            );
        }
        Ok(())
    }

    /// Replay the memory over a run's records (every record, at its time,
    /// from its telemetry's measured pose and commanded speed): the task
    /// metrics and the memory at the end.
    pub fn metrics(&self, records: &[Record]) -> Result<(BTreeMap<String, f64>, WorkingMemory)> {
        let mut wm = self.memory()?;
        let mut switches = 0.0;
        let mut last_winner = None;
        let watched = self.watch.as_ref().and_then(|w| {
            let id = wm.nodes().iter().position(|n| n.name == w.behaviour)? as u32;
            let slot = wm
                .behaviour_set()
                .behaviours
                .iter()
                .position(|b| b.id == id)?;
            let near = *self.waypoints.get(&w.near)?;
            Some((id, slot, near))
        });
        let (mut first_win, mut score_time, mut near_d) = (f64::INFINITY, f64::INFINITY, f64::NAN);
        let lambda = tandem_kernel::task::ContentionConfig::default().lambda;
        for r in records {
            let t = &r.telemetry;
            wm.update(r.t, &t.x_meas, speed(&t.v_cmd));
            let w = (t.winner_id != u32::MAX).then_some(t.winner_id);
            if w.is_some() && last_winner.is_some() && w != last_winner {
                switches += 1.0;
            }
            if w.is_some() {
                last_winner = w;
            }
            if let Some((id, slot, near)) = watched {
                if score_time.is_infinite() && t.human_scores.get(slot).is_some_and(|s| *s > lambda)
                {
                    score_time = r.t;
                }
                if first_win.is_infinite() && w == Some(id) {
                    first_win = r.t;
                    near_d = ((t.x_meas[0] - near[0]).powi(2)
                        + (t.x_meas[1] - near[1]).powi(2)
                        + (t.x_meas[2] - near[2]).powi(2))
                    .sqrt();
                }
            }
        }
        let latched = wm.latched_in_order();
        let mut m = BTreeMap::new();
        m.insert("task_facts".into(), latched.len() as f64);
        m.insert(
            "task_order_ok".into(),
            f64::from(u8::from(!self.order.is_empty() && latched == self.order)),
        );
        m.insert(
            "task_time".into(),
            wm.log.last().map_or(f64::INFINITY, |(t, _)| *t),
        );
        m.insert("winner_switches".into(), switches);
        if watched.is_some() {
            m.insert("watch_first_win".into(), first_win);
            m.insert("watch_score_time".into(), score_time);
            m.insert("watch_win_delay".into(), first_win - score_time);
            m.insert("watch_near_distance".into(), near_d);
        }
        Ok((m, wm))
    }
}

/// The xyz speed of a task velocity.
pub fn speed(v: &[f64; 4]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Where a scenario file's relative paths start.
pub fn base_of(path: &Path) -> Option<PathBuf> {
    path.parent().map(Path::to_path_buf)
}
