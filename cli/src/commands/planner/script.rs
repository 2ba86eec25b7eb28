//! `tandem planner --scenario FILE`: sends constraint sets, target lists and
//! mode changes from a TOML scenario at given times (seconds after start).
//! Later issues add search-based planners behind the same channel.
//!
//! ```toml
//! [[step]]
//! at = 0.0
//! mode = "guided"            # optional: passive | guided | proactive
//!
//! [[step]]
//! at = 0.5
//! [[step.constraint]]
//! time = 1.5                 # s after the kernel applies the plan
//! kind = "full"              # or per DoF: ["full", "partial", "free", "full"]
//! position = [0.6, 0.0, 0.8, 0.0]
//! velocity = [0.0, 0.0, 0.0, 0.0]        # optional, full constraints
//! acceleration = [0.0, 0.0, 0.0, 0.0]    # optional, full constraints
//! [[step.target]]
//! id = 1
//! position = [0.9, 0.2, 0.8, 0.0]
//! relevance = 1.0            # optional, default 1
//! enabled = true             # optional, default true
//! ```
//!
//! Every step must hold at least one of `mode`, `constraint`, `target`. The
//! checks of [`tandem_hostio::link::validate::check_plan`] run on every message
//! before it is sent, so a scenario the kernel would reject fails at load.

use anyhow::{bail, ensure, Context, Result};
use serde::Deserialize;
use tandem_hal::msg::{
    constraint_kind, Mode, PlanConstraint, PlanTarget, PlannerMessage, MAX_PLAN_CONSTRAINTS,
    MAX_TARGETS,
};
use tandem_hostio::link::validate::{check_plan, Limits};
use tandem_hostio::link::{monotonic_now, Channel, Endpoint, IpcConfig};

/// A scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The steps, sent in order of `at`.
    pub step: Vec<Step>,
}

/// One planner message.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// Send time, s after the planner starts.
    pub at: f64,
    /// New interaction mode.
    pub mode: Option<String>,
    /// New constraint set.
    #[serde(default)]
    pub constraint: Vec<ConstraintSpec>,
    /// New target list.
    #[serde(default)]
    pub target: Vec<TargetSpec>,
}

/// A constraint kind for all DoF or per DoF.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum KindSpec {
    /// The same kind for every DoF.
    All(String),
    /// One kind per DoF `[x, y, z, yaw]`.
    PerAxis([String; 4]),
}

/// One constraint.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    /// Time relative to plan application (s).
    pub time: f64,
    /// Kind(s).
    pub kind: KindSpec,
    /// Position `[x, y, z, yaw]`.
    pub position: [f64; 4],
    /// Velocity (full constraints).
    #[serde(default)]
    pub velocity: [f64; 4],
    /// Acceleration (full constraints).
    #[serde(default)]
    pub acceleration: [f64; 4],
}

/// One target.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// Caller's id.
    pub id: u32,
    /// Pose `[x, y, z, yaw]`.
    pub position: [f64; 4],
    /// Task-structure term.
    #[serde(default = "one")]
    pub relevance: f64,
    /// Selectable.
    #[serde(default = "yes")]
    pub enabled: bool,
}

fn one() -> f64 {
    1.0
}
fn yes() -> bool {
    true
}

fn kind_code(s: &str) -> Result<u8> {
    Ok(match s {
        "free" => constraint_kind::FREE,
        "partial" => constraint_kind::PARTIAL,
        "full" => constraint_kind::FULL,
        other => bail!("unknown constraint kind {other:?} (free, partial, full)"),
    })
}

fn mode_code(s: &str) -> Result<u8> {
    Ok(match s {
        "passive" => Mode::Passive as u8,
        "guided" => Mode::Guided as u8,
        "proactive" => Mode::Proactive as u8,
        other => bail!("unknown mode {other:?} (passive, guided, proactive)"),
    })
}

impl Step {
    /// The message of this step (stamp and sequence are filled when sent).
    pub fn message(&self) -> Result<PlannerMessage> {
        ensure!(
            self.at.is_finite() && self.at >= 0.0,
            "step at = {} must be ≥ 0",
            self.at
        );
        ensure!(
            self.mode.is_some() || !self.constraint.is_empty() || !self.target.is_empty(),
            "step at {} s is empty",
            self.at
        );
        ensure!(
            self.constraint.len() <= MAX_PLAN_CONSTRAINTS,
            "at most {MAX_PLAN_CONSTRAINTS} constraints per step"
        );
        ensure!(
            self.target.len() <= MAX_TARGETS,
            "at most {MAX_TARGETS} targets per step"
        );
        let mut m = PlannerMessage {
            mode: 255,
            ..PlannerMessage::default()
        };
        if let Some(mode) = &self.mode {
            m.mode = mode_code(mode)?;
        }
        for (slot, c) in m.constraints.iter_mut().zip(&self.constraint) {
            let kind = match &c.kind {
                KindSpec::All(k) => [kind_code(k)?; 4],
                KindSpec::PerAxis(ks) => {
                    let mut out = [0u8; 4];
                    for (o, k) in out.iter_mut().zip(ks) {
                        *o = kind_code(k)?;
                    }
                    out
                }
            };
            *slot = PlanConstraint::task(c.time, kind, c.position, c.velocity, c.acceleration);
        }
        for (slot, t) in m.targets.iter_mut().zip(&self.target) {
            *slot = PlanTarget {
                position: t.position,
                relevance: t.relevance,
                id: t.id,
                enabled: u8::from(t.enabled),
                reserved: [0; 3],
            };
        }
        m.n_constraints = self.constraint.len() as u8;
        m.n_targets = self.target.len() as u8;
        check_plan(&m, &Limits::default()).map_err(|r| {
            anyhow::anyhow!(
                "step at {} s: the kernel would reject this plan: {r}",
                self.at
            )
        })?;
        Ok(m)
    }
}

impl Scenario {
    /// Parse and check a scenario.
    pub fn parse(text: &str) -> Result<Self> {
        let mut s: Scenario = toml::from_str(text)?;
        ensure!(!s.step.is_empty(), "a scenario needs at least one [[step]]");
        for st in &s.step {
            st.message()?;
        }
        s.step.sort_by(|a, b| a.at.total_cmp(&b.at));
        Ok(s)
    }

    /// Load a scenario file.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("scenario {}", path.display()))
    }
}

/// Send the scenario's steps at their times, then stay alive (the plan
/// holds; the planner's history sample serves late subscribers) until
/// `linger` seconds after the last step (forever if `None`) or a signal.
pub fn run_planner(ipc: &IpcConfig, scenario: &Scenario, linger: Option<f64>) -> Result<()> {
    let endpoint = Endpoint::open(ipc, "tandem-planner")?;
    let mut sender = endpoint.sender::<PlannerMessage>(Channel::Planner)?;
    let start = monotonic_now();
    let tick = core::time::Duration::from_millis(1);
    let mut seq = 0u32;
    log::info!(
        "planner: {} step(s) on {}",
        scenario.step.len(),
        ipc.service_path(Channel::Planner)
    );
    for step in &scenario.step {
        let mut msg = step.message()?;
        while monotonic_now().saturating_since(start).as_secs_f64() < step.at {
            if endpoint.node().wait(tick).is_err() {
                return Ok(());
            }
            sender.update_connections()?;
        }
        msg.stamp = monotonic_now();
        msg.sequence = seq;
        seq = seq.wrapping_add(1);
        sender.send(&msg)?;
        log::info!(
            "planner: sent step at {:.3} s (sequence {})",
            step.at,
            msg.sequence
        );
    }
    let end = monotonic_now();
    while endpoint
        .node()
        .wait(core::time::Duration::from_millis(20))
        .is_ok()
    {
        // Hand the plan in force (history 1) to subscribers that join late.
        sender.update_connections()?;
        if let Some(l) = linger {
            if monotonic_now().saturating_since(end).as_secs_f64() >= l {
                break;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEMO: &str = r#"
[[step]]
at = 0.2
[[step.constraint]]
time = 1.0
kind = ["full", "partial", "free", "full"]
position = [0.6, 0.1, 0.8, 0.0]
[[step.target]]
id = 3
position = [0.9, 0.2, 0.8, 0.0]

[[step]]
at = 0.0
mode = "guided"
"#;

    #[test]
    fn a_scenario_becomes_planner_messages_in_time_order() {
        let s = Scenario::parse(DEMO).unwrap();
        assert_eq!(s.step[0].at, 0.0);
        let m0 = s.step[0].message().unwrap();
        assert_eq!(
            (m0.mode, m0.n_constraints, m0.n_targets),
            (Mode::Guided as u8, 0, 0)
        );
        let m1 = s.step[1].message().unwrap();
        assert_eq!((m1.mode, m1.n_constraints, m1.n_targets), (255, 1, 1));
        assert_eq!(m1.constraints[0].kind, [2, 1, 0, 2, 0, 0, 0, 0]);
        assert_eq!(m1.constraints[0].position[..4], [0.6, 0.1, 0.8, 0.0]);
        assert_eq!(
            (
                m1.targets[0].id,
                m1.targets[0].enabled,
                m1.targets[0].relevance
            ),
            (3, 1, 1.0)
        );
    }

    #[test]
    fn scenarios_the_kernel_would_reject_fail_at_load() {
        let bad_times = "[[step]]\nat = 0\n[[step.constraint]]\ntime = 1.0\nkind = \"full\"\nposition = [0,0,0,0]\n[[step.constraint]]\ntime = 0.5\nkind = \"full\"\nposition = [0,0,0,0]\n";
        assert!(Scenario::parse(bad_times)
            .unwrap_err()
            .to_string()
            .contains("reject"));
        assert!(Scenario::parse("[[step]]\nat = 0\nmode = \"sideways\"\n").is_err());
        assert!(Scenario::parse("[[step]]\nat = 1\n").is_err());
    }
}
