//! The assisting planner fed live (seed 000 eq. 12–17 and Algorithm 1,
//! design §7): a scenario's `[assist]` section.
//!
//! ```toml
//! [assist]
//! workspace = "obstacle"     # a shipped workspace (scenarios/workspaces/NAME.toml) or a file path (relative: to the working directory)
//! deadline = 0.3             # s: a plan not ready this long after its request is dropped and counted
//! replan_period = 0.25       # s between planning requests while the gate is open
//! waypoint_interval = 0.1    # s of the partner's displacement per waypoint (eq. 15–17)
//! goal = [0.0, 0.3]          # optional: where the partner carries to (the `assist_goal_error` metric)
//! [assist.rrt]               # optional: the planner's settings (`tandem assist-plan --config`)
//! margin = 0.03
//! ```
//!
//! While the kernel's trust gate is open (its telemetry's `gate_open`),
//! the partner's displacement ΔS_H is integrated from the vision summaries
//! (the mean flow through the point camera's model: v = flow · depth / f,
//! image v pointing along −y; zero when the summary is not `moving`); every
//! `waypoint_interval` a waypoint P_{j+1} = P_j + ΔS_H is added, P₀ the
//! robot's measured position when the gate opened. Every `replan_period`
//! the new waypoints are planned with RRT-Connect from the robot's measured
//! position around the workspace's obstacles ([`crate::assist_plan`]), the
//! path is shortened and sent as layout-1 constraints (partial via-points,
//! a full rest constraint at the end) with mode **proactive**: the kernel's
//! autonomy gain is then 1 while the plan's x_d exists, so the robot pulls
//! the object along the path around the obstacle while the partner's force
//! still moves it through the admittance (guided would wait for a push over
//! the guidance threshold at every plan's end and let go in between).
//!
//! Planning never blocks the kernel: in process the simulation does not
//! advance while the planner works, so the plan reaches the kernel in the
//! tick it was requested in and the run does not depend on the planning
//! time; a planner process plans in its own time and sends at once. Either
//! way a plan whose planning took longer than `deadline` (wall clock) is
//! dropped and counted (`assist_plans_late`).

use crate::assist_plan::{self, PlanStats, RrtConfig, Workspace};
use crate::camera::CameraConfig;
use anyhow::{ensure, Context, Result};
use serde::Deserialize;
use tandem_hal::msg::{Mode, PlannerMessage, Telemetry, VisionSummary};
use tandem_hal::Instant;
use tandem_kernel::trajectory::DofLimits;

/// The shipped workspaces, by name.
pub const WORKSPACES: &[(&str, &str)] = &[(
    "obstacle",
    include_str!("../../../scenarios/workspaces/obstacle.toml"),
)];

/// The metrics of a scenario with an `[assist]` section.
pub const ASSIST_METRICS: &[(&str, &str)] = &[
    ("assist_plans_requested", "planning requests while the gate was open"),
    ("assist_plans_applied", "plans sent to the kernel in time"),
    (
        "assist_plans_late",
        "plans dropped because planning took longer than the deadline",
    ),
    (
        "assist_plans_failed",
        "requests with no plan (start not free, no reachable waypoint, trajectory not free)",
    ),
    (
        "assist_min_clearance",
        "smallest distance of the object's true position to an obstacle, minus the workspace's clearance, m (< 0: inside the clearance)",
    ),
    (
        "assist_goal_error",
        "distance of the object's true position at the end to the section's goal, m",
    ),
    (
        "assist_tree_vertices",
        "RRT-Connect tree vertices over every applied plan",
    ),
    (
        "assist_max_planning_ms",
        "longest planning time of a request, ms (wall clock)",
    ),
];

/// The `[assist]` section.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AssistSection {
    /// A shipped workspace name or a workspace file path.
    pub workspace: String,
    /// Planning deadline, s.
    pub deadline: f64,
    /// Time between planning requests while the gate is open, s.
    #[serde(default = "default_replan")]
    pub replan_period: f64,
    /// Partner's displacement per waypoint, s.
    #[serde(default = "default_interval")]
    pub waypoint_interval: f64,
    /// How far ahead each request plans, s of the partner's displacement
    /// at its mean velocity (eq. 12: x_H = V̄_x t).
    #[serde(default = "default_horizon")]
    pub horizon: f64,
    /// The partner's goal (metric only).
    #[serde(default)]
    pub goal: Option<[f64; 2]>,
    /// Planner settings.
    #[serde(default)]
    pub rrt: RrtConfig,
}

fn default_replan() -> f64 {
    0.25
}
fn default_interval() -> f64 {
    0.1
}
fn default_horizon() -> f64 {
    1.0
}

impl AssistSection {
    /// The workspace (shipped by name, else read from the path).
    pub fn load_workspace(&self) -> Result<Workspace> {
        if let Some((_, text)) = WORKSPACES.iter().find(|(n, _)| *n == self.workspace) {
            return Workspace::from_toml(text, &format!("shipped workspace `{}`", self.workspace));
        }
        Workspace::load(std::path::Path::new(&self.workspace))
    }

    /// Check the values; errors name the key.
    pub fn validate(&self, duration: f64) -> Result<()> {
        let ws = self
            .load_workspace()
            .with_context(|| format!("assist.workspace `{}`", self.workspace))?;
        ensure!(
            self.deadline.is_finite() && self.deadline > 0.0 && self.deadline <= duration,
            "assist.deadline: {} s must be in (0, duration]",
            self.deadline
        );
        ensure!(
            self.replan_period.is_finite() && self.replan_period >= 0.01,
            "assist.replan_period: {} s must be ≥ 0.01",
            self.replan_period
        );
        ensure!(
            self.waypoint_interval.is_finite() && self.waypoint_interval >= 0.005,
            "assist.waypoint_interval: {} s must be ≥ 0.005",
            self.waypoint_interval
        );
        ensure!(
            self.horizon.is_finite()
                && self.horizon >= self.waypoint_interval
                && self.horizon / self.waypoint_interval <= 4.0 + 1e-9,
            "assist.horizon: {} s must be ≥ waypoint_interval and at most 4 of them (a plan holds 8 constraints; each waypoint's segment may need several)",
            self.horizon
        );
        if let Some(g) = self.goal {
            ensure!(
                g[0].is_finite() && g[1].is_finite(),
                "assist.goal: must be finite"
            );
            ensure!(
                (ws.min[0]..=ws.max[0]).contains(&g[0]) && (ws.min[1]..=ws.max[1]).contains(&g[1]),
                "assist.goal: {g:?} is outside the workspace's bounds"
            );
        }
        self.rrt
            .validate()
            .map_err(|e| anyhow::anyhow!("assist.rrt.{e}"))?;
        Ok(())
    }
}

/// One applied plan, for the report.
#[derive(Debug, Clone, serde::Serialize, Deserialize)]
pub struct AppliedPlan {
    /// When it was requested (kernel time, s).
    pub requested: f64,
    /// The waypoints planned through (the robot's position first).
    pub waypoints: Vec<[f64; 2]>,
    /// The plan's via-points (start first).
    pub points: Vec<[f64; 2]>,
    /// Its sampled minimum-jerk trajectory (x, y), checked against the obstacles.
    pub trajectory: Vec<[f64; 2]>,
    /// Its tree sizes.
    pub stats: PlanStats,
    /// Planning time, ms.
    pub planning_ms: f64,
}

/// What the planner did in a run (the session planner writes it as JSON).
#[derive(Debug, Clone, Default, serde::Serialize, Deserialize)]
pub struct AssistLog {
    /// Requests.
    pub requested: u64,
    /// Plans sent in time.
    pub applied: Vec<AppliedPlan>,
    /// Plans dropped as late.
    pub late: u64,
    /// Requests without a plan, with the reason of the last one.
    pub failed: u64,
    /// The last failure.
    pub last_failure: Option<String>,
    /// Longest planning time, ms.
    pub max_planning_ms: f64,
    /// Every waypoint of the run (the partner's displacement from P₀).
    pub waypoints: Vec<[f64; 2]>,
}

/// The live planner: fed with vision summaries and telemetry, it returns
/// the plans to send.
pub struct AssistPlanner {
    section: AssistSection,
    ws: Workspace,
    camera: CameraConfig,
    limits: DofLimits,
    open: bool,
    /// The current episode's waypoints (absolute, P₀ first).
    waypoints: Vec<[f64; 2]>,
    displacement: [f64; 2],
    interval_start: f64,
    velocity: [f64; 2],
    last_vision: Option<f64>,
    /// Recent metric velocities (time, v) for the mean V̄.
    recent: std::collections::VecDeque<(f64, [f64; 2])>,
    next_request: f64,
    pending: Option<(f64, PlannerMessage)>,
    sequence: u32,
    /// What it did.
    pub log: AssistLog,
}

impl AssistPlanner {
    /// A planner for a checked section; `camera` converts the flow to metric
    /// velocity, `limits` are the kernel's trajectory limits (x, y).
    pub fn new(section: &AssistSection, camera: CameraConfig, limits: DofLimits) -> Result<Self> {
        let ws = section.load_workspace()?;
        Ok(AssistPlanner {
            section: section.clone(),
            ws,
            camera,
            limits,
            open: false,
            waypoints: Vec::new(),
            displacement: [0.0; 2],
            interval_start: 0.0,
            velocity: [0.0; 2],
            last_vision: None,
            recent: std::collections::VecDeque::new(),
            next_request: 0.0,
            pending: None,
            sequence: 0x4000_0000,
            log: AssistLog::default(),
        })
    }

    /// The workspace.
    pub fn workspace(&self) -> &Workspace {
        &self.ws
    }

    /// The partner's metric velocity from a summary (eq. 12: x_H = V̄_x t).
    pub fn metric_velocity(&self, v: &VisionSummary) -> [f64; 2] {
        if v.moving == 0 {
            return [0.0; 2];
        }
        let z = self.camera.position[2];
        [
            v.mean_flow[0] * z / self.camera.fx,
            -v.mean_flow[1] * z / self.camera.fy,
        ]
    }

    /// A vision summary at simulated time `t` (s).
    pub fn on_vision(&mut self, t: f64, v: &VisionSummary) {
        if self.open {
            if let Some(t0) = self.last_vision {
                let dt = (t - t0).clamp(0.0, 0.2);
                self.displacement[0] += self.velocity[0] * dt;
                self.displacement[1] += self.velocity[1] * dt;
            }
        }
        self.velocity = self.metric_velocity(v);
        self.last_vision = Some(t);
        self.recent.push_back((t, self.velocity));
        while self
            .recent
            .front()
            .is_some_and(|(t0, _)| t - t0 > self.section.waypoint_interval)
        {
            self.recent.pop_front();
        }
    }

    /// The kernel's telemetry at simulated time `t` (s): returns a plan to
    /// send now, if one is due.
    pub fn on_telemetry(&mut self, t: f64, tel: &Telemetry) -> Option<PlannerMessage> {
        let open = tel.gate_open != 0;
        let here = [tel.x_meas[0], tel.x_meas[1]];
        if open && !self.open {
            self.waypoints = vec![here];
            self.log.waypoints.push(here);
            self.displacement = [0.0; 2];
            self.interval_start = t;
            self.next_request = t + self.section.replan_period;
        }
        if !open && self.open {
            self.pending = None;
        }
        self.open = open;
        if open {
            if t - self.interval_start >= self.section.waypoint_interval {
                // eq. 15–17: P_{j+1} = P_j + ΔS_H.
                if let Some(&p) = self.waypoints.last() {
                    let next = [p[0] + self.displacement[0], p[1] + self.displacement[1]];
                    if self.displacement[0].hypot(self.displacement[1]) > 1e-4 {
                        self.waypoints.push(next);
                        self.log.waypoints.push(next);
                    }
                }
                self.displacement = [0.0; 2];
                self.interval_start = t;
            }
            if t >= self.next_request {
                self.next_request = t + self.section.replan_period;
                // The kernel applies the plan from its commanded state.
                let from = [0, 1].map(|i| tandem_kernel::trajectory::DofState {
                    position: tel.x_cmd[i],
                    velocity: tel.v_cmd[i],
                    acceleration: tel.a_cmd[i],
                });
                self.request(t, here, from, [tel.x_meas[2], tel.x_meas[3]]);
            }
        }
        match self.pending {
            Some((ready, m)) if t >= ready => {
                self.pending = None;
                Some(m)
            }
            _ => None,
        }
    }

    /// The partner's mean velocity V̄ over the last `waypoint_interval`.
    fn mean_velocity(&self) -> [f64; 2] {
        let n = self.recent.len().max(1) as f64;
        let s = self
            .recent
            .iter()
            .fold([0.0; 2], |a, (_, v)| [a[0] + v[0], a[1] + v[1]]);
        [s[0] / n, s[1] / n]
    }

    /// Plan from `here` through the partner's predicted displacement over
    /// the horizon: P_k = here + V̄ · k · waypoint_interval (eq. 12, 15–17).
    fn request(
        &mut self,
        t: f64,
        here: [f64; 2],
        from: [tandem_kernel::trajectory::DofState; 2],
        hold: [f64; 2],
    ) {
        let v = self.mean_velocity();
        let speed = v[0].hypot(v[1]);
        if speed < 0.01 {
            return; // the partner holds still: nothing to plan
        }
        self.log.requested += 1;
        let dt = self.section.waypoint_interval;
        let n = (self.section.horizon / dt).round().max(1.0) as usize;
        let mut wps = vec![here];
        wps.extend((1..=n).map(|k| {
            let s = k as f64 * dt;
            [here[0] + v[0] * s, here[1] + v[1] * s]
        }));
        // The last waypoint inside an obstacle's clearance would only be
        // skipped (Algorithm 1) and the plan would stop short of it: it moves
        // on along V̄ to the first free point within three horizons, where
        // the partner will be once past the obstacle.
        if let Some(last) = wps.last_mut() {
            let step = 0.02 / speed;
            let mut s = n as f64 * dt;
            while !self.ws.is_free_with(*last, self.section.rrt.margin)
                && s < 3.0 * self.section.horizon
            {
                s += step;
                *last = [here[0] + v[0] * s, here[1] + v[1] * s];
            }
        }
        let mut cfg = self.section.rrt;
        // The trajectory's timing follows the partner's pace (a little
        // faster: x_d starts from the kernel's commanded setpoint, behind).
        cfg.speed = (2.0 * speed).min(cfg.speed);
        // A robot pushed into the margin (never the clearance) still plans:
        // the margin shrinks to what it has left.
        let room = self.ws.distance(here) - self.ws.clearance;
        if room < cfg.margin {
            cfg.margin = (room - 1e-4).max(0.0);
        }
        let started = std::time::Instant::now();
        let result = assist_plan::plan_path(&self.ws, &wps, &cfg).and_then(|p| {
            ensure!(p.points.len() >= 2, "no reachable waypoint");
            let plan = assist_plan::to_plan_from(
                &self.ws,
                &p.points,
                Some(from),
                hold,
                &cfg,
                self.limits,
            )?;
            Ok((plan, p.stats))
        });
        let ms = started.elapsed().as_secs_f64() * 1e3;
        self.log.max_planning_ms = self.log.max_planning_ms.max(ms);
        let (plan, stats) = match result {
            Ok(r) => r,
            Err(e) => {
                self.log.failed += 1;
                self.log.last_failure = Some(format!("t = {t:.3} s: {e:#}"));
                return;
            }
        };
        if ms * 1e-3 > self.section.deadline {
            self.log.late += 1;
            return;
        }
        self.sequence = self.sequence.wrapping_add(1);
        let stamp = Instant((t * 1e9) as u64);
        let Ok(mut m) = assist_plan::message(&plan, stamp, self.sequence) else {
            self.log.failed += 1;
            return;
        };
        m.mode = Mode::Proactive as u8;
        // Sent as soon as it is planned: in process the simulation waited
        // for the planner (so a run does not depend on the planning time),
        // a planner process sends it at once.
        self.pending = Some((t, m));
        self.log.applied.push(AppliedPlan {
            requested: t,
            waypoints: wps,
            points: plan.points,
            trajectory: plan.trajectory,
            stats,
            planning_ms: ms,
        });
    }
}

/// The `[assist]` metrics of a run's records and planner log.
pub fn metrics(
    section: &AssistSection,
    ws: &Workspace,
    log: &AssistLog,
    poses: impl Iterator<Item = [f64; 4]>,
) -> Vec<(String, f64)> {
    let mut min_clear = f64::INFINITY;
    let mut last = None;
    for p in poses {
        let d = ws
            .obstacles
            .iter()
            .map(|o| o.distance([p[0], p[1]]))
            .fold(f64::INFINITY, f64::min);
        min_clear = min_clear.min(d - ws.clearance);
        last = Some(p);
    }
    let mut out = vec![
        ("assist_plans_requested".into(), log.requested as f64),
        ("assist_plans_applied".into(), log.applied.len() as f64),
        ("assist_plans_late".into(), log.late as f64),
        ("assist_plans_failed".into(), log.failed as f64),
        (
            "assist_tree_vertices".into(),
            log.applied
                .iter()
                .map(|a| a.stats.tree_vertices)
                .sum::<usize>() as f64,
        ),
        ("assist_max_planning_ms".into(), log.max_planning_ms),
    ];
    if min_clear.is_finite() {
        out.push(("assist_min_clearance".into(), min_clear));
    }
    if let (Some(g), Some(p)) = (section.goal, last) {
        out.push(("assist_goal_error".into(), (p[0] - g[0]).hypot(p[1] - g[1])));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn section(deadline: f64) -> AssistSection {
        AssistSection {
            workspace: "obstacle".into(),
            deadline,
            replan_period: 0.25,
            waypoint_interval: 0.3,
            horizon: 1.2,
            goal: Some([0.0, 0.3]),
            rrt: RrtConfig::default(),
        }
    }

    /// The partner moving along +y at 0.15 m/s, seen by the default camera
    /// model, the gate open; the robot at `y`. Returns the plans sent.
    fn drive(p: &mut AssistPlanner, y: f64) -> Vec<PlannerMessage> {
        let cam = CameraConfig::default();
        let flow_v = -0.15 * cam.fy / cam.position[2];
        let mut out = Vec::new();
        for k in 0..60 {
            let t = 1.0 + k as f64 * 0.01;
            let v = VisionSummary {
                moving: 1,
                mean_flow: [0.0, flow_v],
                ..VisionSummary::default()
            };
            p.on_vision(t, &v);
            // Holding at y: measured and commanded (what a plan starts
            // from) alike, at rest.
            let tel = Telemetry {
                gate_open: 1,
                x_meas: [0.0, y, 0.0, 0.0],
                x_cmd: [0.0, y, 0.0, 0.0],
                ..Telemetry::default()
            };
            out.extend(p.on_telemetry(t, &tel));
        }
        out
    }

    #[test]
    fn the_summaries_give_the_partners_velocity_and_a_proactive_plan_around_the_post() {
        let s = section(5.0);
        s.validate(10.0).unwrap();
        let mut p = AssistPlanner::new(
            &s,
            CameraConfig::default(),
            DofLimits {
                velocity: 0.25,
                acceleration: 1.0,
                jerk: 5.0,
            },
        )
        .unwrap();
        let sent = drive(&mut p, -0.2);
        assert!(!sent.is_empty());
        let m = sent[0];
        assert_eq!(m.mode, Mode::Proactive as u8);
        assert!(m.n_constraints >= 1 && m.n_targets == 0);
        assert_eq!(p.log.applied.len(), sent.len());
        assert_eq!(p.log.late, 0);
        let a = &p.log.applied[0];
        // planned ahead: past the post, which the straight line touches
        let end = a.points.last().unwrap();
        assert!(end[1] > 0.05, "{end:?}");
        assert!(a.trajectory.iter().all(|q| p.workspace().is_free(*q)));
        assert!(!p.workspace().segment_free([0.0, -0.2], *end, 0.002, 0.0));
        // the metric velocity through the camera model
        let v = p.mean_velocity();
        assert!((v[1] - 0.15).abs() < 1e-9 && v[0].abs() < 1e-12, "{v:?}");
    }

    #[test]
    fn a_plan_later_than_the_deadline_is_dropped_and_counted() {
        let s = section(1e-9);
        let mut p = AssistPlanner::new(
            &s,
            CameraConfig::default(),
            DofLimits {
                velocity: 0.25,
                acceleration: 1.0,
                jerk: 5.0,
            },
        )
        .unwrap();
        let sent = drive(&mut p, -0.2);
        assert!(sent.is_empty());
        assert!(p.log.late >= 1);
        assert!(p.log.applied.is_empty());
        assert_eq!(p.log.requested, p.log.late + p.log.failed);
    }

    #[test]
    fn a_closed_gate_plans_nothing() {
        let mut p = AssistPlanner::new(
            &section(5.0),
            CameraConfig::default(),
            DofLimits {
                velocity: 0.25,
                acceleration: 1.0,
                jerk: 5.0,
            },
        )
        .unwrap();
        for k in 0..100 {
            let t = k as f64 * 0.01;
            assert!(p.on_telemetry(t, &Telemetry::default()).is_none());
        }
        assert_eq!(p.log.requested, 0);
    }
}
