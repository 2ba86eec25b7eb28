//! The working memory of seed 003's Executive System (host side; design
//! §11): a rooted graph of allocated tasks, expanded from a schema file
//! down to concrete behaviours, whose pre- and postconditions are monitored
//! against the world; the enabled behaviours with targets go to the
//! kernel's contention as a [`BehaviourSet`].
//!
//! **Schema file** (TOML, `scenarios/schemas/`): `root` names the task the
//! memory allocates, and each `[[task]]` is a node or a template:
//!
//! ```toml
//! root = "tapping"
//! [[task]]
//! name = "tappingTask(ID)"          # a template: `ID` is bound by a reference
//! postcondition = "tapped(ID)"
//! subtasks = ["approach(ID)", "executeTapping(ID)"]
//! [[task]]
//! name = "approach(ID)"
//! precondition = "tool(tap) and not busy"
//! postcondition = "waypoint(ID.approach).reached"
//! target = "ID.approach"            # a waypoint of the scenario: a concrete behaviour
//! contends = true                   # it needs the arm (eq. 2)
//! ```
//!
//! Keys: `name`, `precondition`, `postcondition` (conditions, [`expr`];
//! empty is true / never), `subtasks` (names; `foo(3)` instantiates the
//! template `foo(ID)` with `ID` = `3` in every string of it), `weight`
//! (w of the task-based influence, default 1), `target` (a waypoint name),
//! `contends` (default false), `process` (a host process the node runs
//! while enabled: `{ kind = "latch", fact = "tapped(ID)", after = 0.3 }`
//! makes the fact true for good once the node has been enabled for `after`
//! s — the tapping operation).
//!
//! **Facts of the world**, recomputed at every update: `tool(T)` for each
//! mounted tool; `waypoint(W).reached` when the end effector is within
//! `reach_radius` of waypoint W and slower than `reach_speed`; `busy` when
//! it is within `busy_radius` of the target of a behaviour whose task is
//! not yet accomplished; and the facts the processes latched.
//!
//! **Evaluation** (seed 003: "preconditions and postconditions ... are
//! continuously monitored"): a node is *done* when its postcondition holds
//! (non-empty), *enabled* when its parent is enabled, its precondition
//! holds and it is not done. Activations: the root's is its weight; an
//! enabled child's is its weight times its parent's, a disabled node's 0.
//! A concrete behaviour's task-based influence t_i (eq. 1) is what it
//! inherits: its weight times its parent's activation.

pub mod expr;

use anyhow::{bail, Context, Result};
use expr::Expr;
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use tandem_hal::msg::{Behaviour, BehaviourSet, MAX_BEHAVIOURS};

/// A node process: what the host does while the node is enabled.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Process {
    /// Make `fact` true for good once the node has been enabled for
    /// `after` s without a break (an operation that takes that long).
    Latch {
        /// The fact (template parameters substituted).
        fact: String,
        /// s.
        after: f64,
    },
}

/// One `[[task]]` of a schema file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Name, e.g. `approach(ID)` for a template.
    pub name: String,
    /// When the node may run (empty: always).
    #[serde(default)]
    pub precondition: String,
    /// When it is accomplished (empty: never by itself).
    #[serde(default)]
    pub postcondition: String,
    /// Children.
    #[serde(default)]
    pub subtasks: Vec<String>,
    /// w of the influence it inherits from its parent.
    #[serde(default = "one")]
    pub weight: f64,
    /// A waypoint name: the node is a concrete behaviour with this target.
    #[serde(default)]
    pub target: Option<String>,
    /// It needs the arm (eq. 2).
    #[serde(default)]
    pub contends: bool,
    /// A host process it runs while enabled.
    #[serde(default)]
    pub process: Option<Process>,
}

fn one() -> f64 {
    1.0
}

/// A schema file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schema {
    /// The task allocated at the start.
    pub root: String,
    /// The nodes and templates.
    #[serde(rename = "task")]
    pub tasks: Vec<TaskSpec>,
}

impl Schema {
    /// Read a schema file; errors name the file and the key.
    pub fn load(path: &Path) -> Result<Schema> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading schema {}", path.display()))?;
        toml::from_str(&text).map_err(|e| anyhow::anyhow!("schema {}: {e}", path.display()))
    }
}

/// The world the memory watches: the scenario's part.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// Named waypoints `[x, y, z, yaw]`.
    pub waypoints: BTreeMap<String, [f64; 4]>,
    /// Tools mounted on the flange (facts `tool(T)`).
    #[serde(default)]
    pub tools: Vec<String>,
    /// `waypoint(W).reached` within this distance, m.
    #[serde(default = "reach_radius")]
    pub reach_radius: f64,
    /// … and below this speed, m/s.
    #[serde(default = "reach_speed")]
    pub reach_speed: f64,
    /// `busy` within this distance of a pending behaviour's target, m.
    #[serde(default = "busy_radius")]
    pub busy_radius: f64,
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

/// One allocated node of the memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// Instantiated name, e.g. `approach(3)`.
    pub name: String,
    /// Its precondition, as written (instantiated).
    pub precondition: String,
    /// Its postcondition, as written (instantiated).
    pub postcondition: String,
    pre: Expr,
    post: Option<Expr>,
    /// Parent node index (`None` for the root).
    pub parent: Option<usize>,
    /// Child node indices.
    pub children: Vec<usize>,
    /// w.
    pub weight: f64,
    /// Target waypoint (a concrete behaviour).
    pub target: Option<String>,
    /// Needs the arm.
    pub contends: bool,
    process: Option<Process>,
    /// The precondition holds.
    pub pre_ok: bool,
    /// The postcondition holds.
    pub done: bool,
    /// Enabled (parent enabled, precondition, not done).
    pub enabled: bool,
    /// Activation.
    pub activation: f64,
    enabled_since: Option<f64>,
}

/// The working memory.
#[derive(Debug, Clone)]
pub struct WorkingMemory {
    nodes: Vec<Node>,
    world: WorldSpec,
    latched: BTreeSet<String>,
    /// Facts latched so far, in order, with the time.
    pub log: Vec<(f64, String)>,
    behaviours: Vec<usize>,
    human_weight: f64,
    mode: u8,
    sequence: u32,
    last_sent: Option<BehaviourSet>,
}

/// Substitute whole-word `param` by `value` in `s`.
fn bind(s: &str, param: &str, value: &str) -> String {
    let mut out = String::new();
    let mut word = String::new();
    let flush = |w: &mut String, out: &mut String| {
        if w == param {
            out.push_str(value);
        } else {
            out.push_str(w);
        }
        w.clear();
    };
    for ch in s.chars() {
        if ch.is_alphanumeric() || ch == '_' {
            word.push(ch);
        } else {
            flush(&mut word, &mut out);
            out.push(ch);
        }
    }
    flush(&mut word, &mut out);
    out
}

/// `foo(ARG)` → (`foo`, `ARG`).
fn split_call(name: &str) -> Option<(&str, &str)> {
    let (head, rest) = name.split_once('(')?;
    let arg = rest.strip_suffix(')')?;
    Some((head, arg))
}

impl WorkingMemory {
    /// Allocate `schema`'s root and expand it recursively down to concrete
    /// behaviours. Errors name the node: an unknown subtask, a bad
    /// condition, an unknown waypoint, more than [`MAX_BEHAVIOURS`]
    /// behaviours with targets, a cycle.
    pub fn new(schema: &Schema, world: WorldSpec, human_weight: f64, mode: u8) -> Result<Self> {
        let mut wm = WorkingMemory {
            nodes: Vec::new(),
            world,
            latched: BTreeSet::new(),
            log: Vec::new(),
            behaviours: Vec::new(),
            human_weight,
            mode,
            sequence: 0,
            last_sent: None,
        };
        if !(human_weight.is_finite() && (0.0..=1.0).contains(&human_weight)) {
            bail!("task: human_weight {human_weight} is outside [0, 1]");
        }
        for (k, v) in &wm.world.waypoints {
            if !v.iter().all(|x| x.is_finite()) {
                bail!("task.waypoints.{k}: not finite");
            }
        }
        wm.expand(schema, &schema.root, None, 0)?;
        wm.behaviours = (0..wm.nodes.len())
            .filter(|&i| wm.nodes[i].target.is_some())
            .collect();
        if wm.behaviours.len() > MAX_BEHAVIOURS {
            bail!(
                "schema: {} behaviours with targets, the kernel's contention takes at most {MAX_BEHAVIOURS}",
                wm.behaviours.len()
            );
        }
        Ok(wm)
    }

    fn expand(
        &mut self,
        schema: &Schema,
        name: &str,
        parent: Option<usize>,
        depth: usize,
    ) -> Result<usize> {
        if depth > 32 {
            bail!("schema: `{name}` is nested more than 32 deep (a cycle?)");
        }
        let spec = schema
            .tasks
            .iter()
            .find(|t| t.name == name)
            .cloned()
            .or_else(|| {
                let (head, arg) = split_call(name)?;
                schema.tasks.iter().find_map(|t| {
                    let (th, param) = split_call(&t.name)?;
                    (th == head && param.chars().all(|c| c.is_ascii_uppercase()))
                        .then(|| instantiate(t, param, arg))
                })
            })
            .ok_or_else(|| anyhow::anyhow!("schema: no task or template named `{name}`"))?;
        let pre = Expr::parse(&spec.precondition)
            .map_err(|e| anyhow::anyhow!("schema: `{name}` precondition: {e}"))?;
        let post = if spec.postcondition.trim().is_empty() {
            None
        } else {
            Some(
                Expr::parse(&spec.postcondition)
                    .map_err(|e| anyhow::anyhow!("schema: `{name}` postcondition: {e}"))?,
            )
        };
        if let Some(t) = &spec.target {
            if !self.world.waypoints.contains_key(t) {
                bail!(
                    "schema: `{name}` targets waypoint `{t}`, which task.waypoints does not name"
                );
            }
        }
        if !spec.weight.is_finite() || spec.weight < 0.0 {
            bail!("schema: `{name}` weight must be finite and ≥ 0");
        }
        if let Some(Process::Latch { after, .. }) = &spec.process {
            if !after.is_finite() || *after < 0.0 {
                bail!("schema: `{name}` process.after must be finite and ≥ 0");
            }
        }
        let idx = self.nodes.len();
        self.nodes.push(Node {
            name: name.to_string(),
            precondition: spec.precondition.clone(),
            postcondition: spec.postcondition.clone(),
            pre,
            post,
            parent,
            children: Vec::new(),
            weight: spec.weight,
            target: spec.target.clone(),
            contends: spec.contends,
            process: spec.process.clone(),
            pre_ok: false,
            done: false,
            enabled: false,
            activation: 0.0,
            enabled_since: None,
        });
        for sub in &spec.subtasks {
            let c = self.expand(schema, sub, Some(idx), depth + 1)?;
            self.nodes[idx].children.push(c);
        }
        Ok(idx)
    }

    /// The nodes, root first (depth-first order).
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The facts that hold with the end effector at `ee` moving at `speed`.
    fn facts(&self, ee: &[f64; 4], speed: f64) -> BTreeSet<String> {
        let mut f = self.latched.clone();
        for t in &self.world.tools {
            f.insert(format!("tool({t})"));
        }
        let dist = |w: &[f64; 4]| {
            ((ee[0] - w[0]).powi(2) + (ee[1] - w[1]).powi(2) + (ee[2] - w[2]).powi(2)).sqrt()
        };
        for (name, w) in &self.world.waypoints {
            if dist(w) <= self.world.reach_radius && speed <= self.world.reach_speed {
                f.insert(format!("waypoint({name}).reached"));
            }
        }
        // busy: near the target of a behaviour whose task is not accomplished.
        let busy = self.behaviours.iter().any(|&i| {
            let n = &self.nodes[i];
            let pending = !self.task_done(i, &f);
            let near = n
                .target
                .as_ref()
                .and_then(|t| self.world.waypoints.get(t))
                .is_some_and(|w| dist(w) <= self.world.busy_radius);
            pending && near
        });
        if busy {
            f.insert("busy".into());
        }
        f
    }

    /// Whether the nearest ancestor of node `i` with a postcondition (the
    /// behaviour's task) is accomplished.
    fn task_done(&self, i: usize, facts: &BTreeSet<String>) -> bool {
        let mut p = self.nodes[i].parent;
        while let Some(k) = p {
            if let Some(post) = &self.nodes[k].post {
                return post.eval(facts);
            }
            p = self.nodes[k].parent;
        }
        false
    }

    /// Monitor the world at time `t` (s): the end effector at `ee`, moving
    /// at `speed` m/s. Runs the processes of enabled nodes.
    pub fn update(&mut self, t: f64, ee: &[f64; 4], speed: f64) {
        for _ in 0..2 {
            // Twice: a fact a process latches this update is seen by the
            // conditions in the same update.
            let facts = self.facts(ee, speed);
            for i in 0..self.nodes.len() {
                let parent_enabled = self.nodes[i].parent.is_none_or(|p| self.nodes[p].enabled);
                let parent_act = self.nodes[i]
                    .parent
                    .map_or(1.0, |p| self.nodes[p].activation);
                let n = &mut self.nodes[i];
                n.pre_ok = n.pre.eval(&facts);
                n.done = n.post.as_ref().is_some_and(|p| p.eval(&facts));
                n.enabled = parent_enabled && n.pre_ok && !n.done;
                n.activation = if n.enabled {
                    n.weight * parent_act
                } else {
                    0.0
                };
                if n.enabled {
                    n.enabled_since.get_or_insert(t);
                } else {
                    n.enabled_since = None;
                }
            }
            let mut new = Vec::new();
            for n in &self.nodes {
                if let (Some(Process::Latch { fact, after }), Some(since)) =
                    (&n.process, n.enabled_since)
                {
                    if t - since >= *after - 1e-9 && !self.latched.contains(fact) {
                        new.push(fact.clone());
                    }
                }
            }
            if new.is_empty() {
                break;
            }
            for f in new {
                self.latched.insert(f.clone());
                self.log.push((t, f));
            }
        }
    }

    /// The behaviour set for the kernel now (every behaviour with a target,
    /// enabled or not, in node order; ids are node indices).
    pub fn behaviour_set(&self) -> BehaviourSet {
        let mut s = BehaviourSet {
            sequence: self.sequence,
            count: self.behaviours.len() as u8,
            mode: self.mode,
            human_weight: self.human_weight,
            ..BehaviourSet::default()
        };
        for (d, &i) in s.behaviours.iter_mut().zip(&self.behaviours) {
            let n = &self.nodes[i];
            let parent_act = n.parent.map_or(1.0, |p| self.nodes[p].activation);
            *d = Behaviour {
                target: n
                    .target
                    .as_ref()
                    .and_then(|t| self.world.waypoints.get(t))
                    .copied()
                    .unwrap_or_default(),
                task_influence: if n.enabled {
                    n.weight * parent_act
                } else {
                    0.0
                },
                id: i as u32,
                enabled: u8::from(n.enabled),
                contends: u8::from(n.contends),
                reserved: [0; 2],
            };
        }
        s
    }

    /// The set to send, if it differs from the last one sent (then it gets
    /// the next sequence number and counts as sent).
    pub fn changed_set(&mut self, stamp: tandem_hal::Instant) -> Option<BehaviourSet> {
        let mut s = self.behaviour_set();
        let same = self.last_sent.as_ref().is_some_and(|l| {
            BehaviourSet {
                stamp: s.stamp,
                sequence: s.sequence,
                ..*l
            } == s
        });
        if same {
            return None;
        }
        self.sequence = self.sequence.wrapping_add(1);
        s.sequence = self.sequence;
        s.stamp = stamp;
        self.last_sent = Some(s);
        Some(s)
    }

    /// The facts latched so far, in order.
    pub fn latched_in_order(&self) -> Vec<String> {
        self.log.iter().map(|(_, f)| f.clone()).collect()
    }

    /// The memory as HTML: a nested list, each node green when enabled,
    /// grey when done, red when disabled, with its precondition in green
    /// (holds) or red (does not) — seed 003 Fig. 8's picture.
    pub fn to_html(&self) -> String {
        fn esc(s: &str) -> String {
            s.replace('&', "&amp;")
                .replace('<', "&lt;")
                .replace('>', "&gt;")
        }
        fn node(wm: &WorkingMemory, i: usize, out: &mut String) {
            let n = &wm.nodes[i];
            let (class, state) = if n.done {
                ("wm-done", "done")
            } else if n.enabled {
                ("wm-on", "enabled")
            } else {
                ("wm-off", "disabled")
            };
            out.push_str(&format!(
                "<li class=\"{class}\"><b>{}</b> <small>{state}</small>",
                esc(&n.name)
            ));
            if !n.precondition.trim().is_empty() {
                out.push_str(&format!(
                    " <span class=\"{}\">[{}]</span>",
                    if n.pre_ok { "wm-pre-ok" } else { "wm-pre-no" },
                    esc(&n.precondition)
                ));
            }
            if !n.children.is_empty() {
                out.push_str("<ul>");
                for &c in &n.children {
                    node(wm, c, out);
                }
                out.push_str("</ul>");
            }
            out.push_str("</li>");
        }
        let mut out = String::from("<ul class=\"wm\">");
        if !self.nodes.is_empty() {
            node(self, 0, &mut out);
        }
        out.push_str("</ul>");
        out
    }
}

fn instantiate(t: &TaskSpec, param: &str, arg: &str) -> TaskSpec {
    let b = |s: &str| bind(s, param, arg);
    TaskSpec {
        name: b(&t.name),
        precondition: b(&t.precondition),
        postcondition: b(&t.postcondition),
        subtasks: t.subtasks.iter().map(|s| b(s)).collect(),
        weight: t.weight,
        target: t.target.as_deref().map(b),
        contends: t.contends,
        process: t.process.as_ref().map(|p| match p {
            Process::Latch { fact, after } => Process::Latch {
                fact: b(fact),
                after: *after,
            },
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tapping() -> (Schema, WorldSpec) {
        let schema: Schema =
            toml::from_str(include_str!("../../../scenarios/schemas/tapping.toml")).unwrap();
        let mut waypoints = BTreeMap::new();
        for (i, p) in [
            [0.25, 0.1],
            [0.0, 0.25],
            [-0.25, 0.1],
            [-0.15, -0.2],
            [0.15, -0.2],
        ]
        .iter()
        .enumerate()
        {
            waypoints.insert(format!("{}.approach", i + 1), [p[0], p[1], 0.0, 0.0]);
        }
        let world = WorldSpec {
            waypoints,
            tools: vec!["tap".into()],
            reach_radius: 0.02,
            reach_speed: 0.05,
            busy_radius: 0.05,
        };
        (schema, world)
    }

    #[test]
    fn the_tapping_schema_expands_and_follows_the_world() {
        let (schema, world) = tapping();
        let mut wm = WorkingMemory::new(&schema, world, 0.4, 255).unwrap();
        let names: Vec<&str> = wm.nodes().iter().map(|n| n.name.as_str()).collect();
        for id in 1..=5 {
            for n in [
                format!("tappingTask({id})"),
                format!("approach({id})"),
                format!("executeTapping({id})"),
                format!("monitorTapping({id})"),
            ] {
                assert!(names.contains(&n.as_str()), "{n} in {names:?}");
            }
        }
        assert!(names.contains(&"monitorWp") && names.contains(&"hcStream"));
        // Away from every hole: the five approaches are enabled, equal t_i.
        wm.update(0.0, &[0.0, 0.0, 0.0, 0.0], 0.0);
        let s = wm.behaviour_set();
        assert_eq!(s.count, 5);
        for b in &s.behaviours[..5] {
            assert_eq!((b.enabled, b.contends), (1, 1));
            assert_eq!(b.task_influence, 1.0);
        }
        // At hole 3 (index 2) and at rest: busy, so no approach; the
        // tapping runs for 0.3 s, then hole 3 is done and the others are
        // enabled again.
        let h3 = [-0.25, 0.1, 0.0, 0.0];
        wm.update(1.0, &h3, 0.0);
        let s = wm.behaviour_set();
        assert!(s.behaviours[..5].iter().all(|b| b.enabled == 0), "{s:?}");
        let exec = wm
            .nodes()
            .iter()
            .find(|n| n.name == "executeTapping(3)")
            .unwrap();
        assert!(exec.enabled);
        wm.update(1.2, &h3, 0.0);
        assert!(wm.latched_in_order().is_empty());
        wm.update(1.31, &h3, 0.0);
        assert_eq!(wm.latched_in_order(), vec!["tapped(3)".to_string()]);
        let s = wm.behaviour_set();
        let enabled: Vec<u8> = s.behaviours[..5].iter().map(|b| b.enabled).collect();
        assert_eq!(enabled, vec![1, 1, 0, 1, 1]);
        assert!(
            wm.nodes()
                .iter()
                .find(|n| n.name == "tappingTask(3)")
                .unwrap()
                .done
        );
        // Only changes are sent, each with the next sequence number.
        let a = wm.changed_set(tandem_hal::Instant(1)).unwrap();
        assert!(wm.changed_set(tandem_hal::Instant(2)).is_none());
        wm.update(2.0, &[0.0, 0.0, 0.0, 0.0], 0.0);
        assert!(wm.changed_set(tandem_hal::Instant(3)).is_none());
        wm.update(2.1, &[0.25, 0.1, 0.0, 0.0], 0.2); // near hole 1, moving: busy, not reached
        let b = wm.changed_set(tandem_hal::Instant(4)).unwrap();
        assert_eq!(b.sequence, a.sequence + 1);
        let html = wm.to_html();
        assert!(html.contains("wm-done") && html.contains("tappingTask(3)"));
    }

    #[test]
    fn bad_schemas_are_named() {
        let (mut schema, world) = tapping();
        schema.tasks[0].subtasks.push("nosuch(1)".into());
        let e = WorkingMemory::new(&schema, world.clone(), 0.4, 255).unwrap_err();
        assert!(e.to_string().contains("nosuch(1)"), "{e}");
        let (mut schema, _) = tapping();
        let a = schema
            .tasks
            .iter_mut()
            .find(|t| t.name == "approach(ID)")
            .unwrap();
        a.precondition = "tool(tap) and".into();
        let e = WorkingMemory::new(&schema, world.clone(), 0.4, 255).unwrap_err();
        assert!(e.to_string().contains("`approach(1)` precondition"), "{e}");
        let mut w = world.clone();
        w.waypoints.remove("4.approach");
        let (schema, _) = tapping();
        let e = WorkingMemory::new(&schema, w, 0.4, 255).unwrap_err();
        assert!(e.to_string().contains("4.approach"), "{e}");
        let e = WorkingMemory::new(&schema, world, 1.5, 255).unwrap_err();
        assert!(e.to_string().contains("human_weight"), "{e}");
    }
}
