//! The robot-assisting-human planner (seed 000 eq. 12–17 and Algorithm 1,
//! design §7): the partner's displacement gives the executable waypoints,
//! RRT-Connect plans between neighbouring waypoints around the obstacles of
//! a workspace file, the path is shortened and becomes the constraints of
//! the kernel's minimum-jerk generator (partial via-points, a full rest
//! constraint at the end).
//!
//! * **Waypoints** (eq. 15–17): the robot's displacement equals the
//!   human's, ΔS_R = ΔS_H, so from the robot's position P₀ the waypoints are
//!   P_{j+1} = P_j + ΔS_H(t_j), ΔS_H the partner's displacement over each
//!   interval (the metric flow velocity × Δt while the trust gate is open).
//!   Planning is in the table plane (x, y); z and yaw are held.
//! * **RRT-Connect** ([`rrt::dual_rrt_connect`], the `rrt` crate): two trees
//!   rooted at P_j and P_{j+1} grow towards each other with steps of
//!   `extend_length`, on samples drawn from this module's seeded RNG (so a
//!   plan is reproducible from its seed). The crate checks only its
//!   vertices, and the path it returns leaves out the vertex where the trees
//!   met; so every segment of its path is checked here densely (every
//!   `check_step`), and a segment that is not free is planned again with
//!   half the extend length (up to [`RrtConfig::repairs`] times).
//! * **Algorithm 1**: a waypoint that cannot be reached (inside an obstacle,
//!   outside the workspace, or no connection within `max_tries`) is skipped
//!   and counted; planning goes on from the last reached point to the next
//!   waypoint.
//! * **Shortening**, of each segment between two waypoints (so the path
//!   still passes every reached waypoint): random shortcuts (two path
//!   points joined when the straight segment is free), then a greedy pass
//!   from the start, drawn from the same seeded RNG — not the
//!   crate's `smooth_path`, which draws from the thread's RNG (not
//!   reproducible) and checks its segments only every `extend_length`.
//! * **Constraints**: the shortened path's inner points become partial
//!   (position-only) via-points and its end a full rest constraint; the
//!   times follow the arc length at the nominal speed. A minimum-jerk curve
//!   through via-points cuts or overshoots corners, so the generator's
//!   trajectory is sampled (every `check_step` of arc, at least every 5 ms;
//!   from the state the kernel will start it from, [`to_plan_from`], or
//!   from rest) and checked against the obstacles; a collision inserts the midpoints of
//!   the path's segments as further via-points, up to the message's
//!   [`MAX_PLAN_CONSTRAINTS`].
//!
//! Obstacles are inflated by the workspace's `clearance` (the held object's
//! half-size plus a margin): "free" means at least `clearance` from every
//! obstacle and inside the bounds by `clearance`. The path keeps a further
//! [`RrtConfig::margin`]; the sampled trajectory must keep `clearance`.

use anyhow::{bail, ensure, Context, Result};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Deserialize;
use std::cell::RefCell;
use std::path::Path;
use tandem_hal::msg::{constraint_kind, PlanConstraint, PlannerMessage, MAX_PLAN_CONSTRAINTS};
use tandem_hal::Instant;
use tandem_kernel::trajectory::{
    Constraint, DofLimits, DofState, Generator, GeneratorConfig, LimitPolicy, Plan,
};

/// One obstacle in the table plane (m).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Obstacle {
    /// An axis-aligned box `min`..`max`.
    Box {
        /// Lower corner `[x, y]`.
        min: [f64; 2],
        /// Upper corner `[x, y]`.
        max: [f64; 2],
    },
    /// A disc.
    Circle {
        /// Centre `[x, y]`.
        centre: [f64; 2],
        /// Radius (> 0).
        radius: f64,
    },
}

impl Obstacle {
    /// Euclidean distance from `p` to the obstacle (0 inside).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        match *self {
            Obstacle::Box { min, max } => {
                let dx = (min[0] - p[0]).max(p[0] - max[0]).max(0.0);
                let dy = (min[1] - p[1]).max(p[1] - max[1]).max(0.0);
                dx.hypot(dy)
            }
            Obstacle::Circle { centre, radius } => {
                ((p[0] - centre[0]).hypot(p[1] - centre[1]) - radius).max(0.0)
            }
        }
    }
}

/// The planning workspace: bounds, clearance and obstacles (a TOML file).
///
/// ```toml
/// min = [0.0, -0.6]        # bounds of the table plane (m)
/// max = [1.4, 0.6]
/// clearance = 0.05         # required distance to obstacles and bounds (m)
/// [[obstacle]]
/// kind = "box"
/// min = [0.6, -0.1]
/// max = [0.7, 0.3]
/// [[obstacle]]
/// kind = "circle"
/// centre = [1.0, -0.2]
/// radius = 0.08
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Workspace {
    /// Lower bounds `[x, y]` (m).
    pub min: [f64; 2],
    /// Upper bounds `[x, y]` (m).
    pub max: [f64; 2],
    /// Required distance to every obstacle and to the bounds (m, ≥ 0).
    #[serde(default)]
    pub clearance: f64,
    /// The obstacles.
    #[serde(default, rename = "obstacle")]
    pub obstacles: Vec<Obstacle>,
}

impl Workspace {
    /// Parse and check a workspace; errors name `origin` and the key.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self> {
        let ws: Workspace =
            toml::from_str(text).with_context(|| format!("{origin}: not a workspace file"))?;
        ws.validate().with_context(|| origin.to_string())?;
        Ok(ws)
    }

    /// Read a workspace file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading workspace file {}", path.display()))?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Check the values (every one finite, bounds ordered, sizes positive).
    pub fn validate(&self) -> Result<()> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        ensure!(
            finite(&self.min) && finite(&self.max),
            "min, max: must be finite"
        );
        ensure!(
            self.min[0] < self.max[0] && self.min[1] < self.max[1],
            "min {:?} must be below max {:?} on both axes",
            self.min,
            self.max
        );
        ensure!(
            self.clearance.is_finite() && self.clearance >= 0.0,
            "clearance: {} must be ≥ 0",
            self.clearance
        );
        for (i, o) in self.obstacles.iter().enumerate() {
            match *o {
                Obstacle::Box { min, max } => ensure!(
                    finite(&min) && finite(&max) && min[0] < max[0] && min[1] < max[1],
                    "obstacle {}: box min {min:?} must be finite and below max {max:?}",
                    i + 1
                ),
                Obstacle::Circle { centre, radius } => ensure!(
                    finite(&centre) && radius.is_finite() && radius > 0.0,
                    "obstacle {}: circle centre must be finite and radius {radius} > 0",
                    i + 1
                ),
            }
        }
        Ok(())
    }

    /// Distance from `p` to the nearest obstacle or bound (negative outside the bounds).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let bounds = (p[0] - self.min[0])
            .min(self.max[0] - p[0])
            .min(p[1] - self.min[1])
            .min(self.max[1] - p[1]);
        self.obstacles
            .iter()
            .map(|o| o.distance(p))
            .fold(bounds, f64::min)
    }

    /// `p` is at least `clearance` (plus `extra`) from every obstacle and bound.
    pub fn is_free_with(&self, p: [f64; 2], extra: f64) -> bool {
        p[0].is_finite() && p[1].is_finite() && self.distance(p) >= self.clearance + extra
    }

    /// `p` is at least `clearance` from every obstacle and bound.
    pub fn is_free(&self, p: [f64; 2]) -> bool {
        self.is_free_with(p, 0.0)
    }

    /// Every point of the segment a–b, sampled every `step` (and both ends),
    /// is free by `clearance + extra`.
    pub fn segment_free(&self, a: [f64; 2], b: [f64; 2], step: f64, extra: f64) -> bool {
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = (len / step.max(1e-6)).ceil().clamp(1.0, 1e6) as usize;
        (0..=n).all(|i| {
            let s = i as f64 / n as f64;
            self.is_free_with([a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])], extra)
        })
    }
}

/// eq. 15–17: waypoints from the robot's start P₀ and the partner's
/// successive displacements ΔS_H (m): P_{j+1} = P_j + ΔS_H(t_j).
pub fn waypoints(start: [f64; 2], displacements: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(displacements.len() + 1);
    let mut p = start;
    out.push(p);
    for d in displacements {
        p = [p[0] + d[0], p[1] + d[1]];
        out.push(p);
    }
    out
}

/// Planner settings.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RrtConfig {
    /// RRT-Connect step (m).
    pub extend_length: f64,
    /// RRT-Connect iterations per segment.
    pub max_tries: usize,
    /// Re-plans of a segment whose dense check fails (halving the step).
    pub repairs: usize,
    /// Shortcut attempts on the whole path.
    pub shortcut_tries: usize,
    /// Dense check spacing along segments and trajectories (m).
    pub check_step: f64,
    /// Extra distance the path keeps beyond the workspace's clearance (m):
    /// room for the minimum-jerk curve to cut the path's corners, whose
    /// trajectory only has to keep the clearance.
    pub margin: f64,
    /// Nominal speed along the path (m/s) for the constraint times.
    pub speed: f64,
    /// Random seed.
    pub seed: u64,
}

impl Default for RrtConfig {
    fn default() -> Self {
        RrtConfig {
            extend_length: 0.05,
            max_tries: 4000,
            repairs: 3,
            shortcut_tries: 200,
            check_step: 0.002,
            margin: 0.02,
            speed: 0.15,
            seed: 1,
        }
    }
}

impl RrtConfig {
    /// Check the values.
    pub fn validate(&self) -> Result<()> {
        ensure!(
            self.extend_length.is_finite() && self.extend_length > 0.0,
            "extend_length: {} must be > 0",
            self.extend_length
        );
        ensure!(self.max_tries >= 1, "max_tries must be ≥ 1");
        ensure!(
            self.check_step.is_finite() && self.check_step > 0.0,
            "check_step: {} must be > 0",
            self.check_step
        );
        ensure!(
            self.margin.is_finite() && self.margin >= 0.0,
            "margin: {} must be ≥ 0",
            self.margin
        );
        ensure!(
            self.speed.is_finite() && self.speed > 0.0,
            "speed: {} must be > 0",
            self.speed
        );
        Ok(())
    }
}

/// What one planning call did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, Deserialize)]
pub struct PlanStats {
    /// Vertices the RRT-Connect trees grew (both trees, every segment and repair).
    pub tree_vertices: usize,
    /// Collision checks the trees made.
    pub tree_checks: usize,
    /// Segments re-planned after a failed dense check.
    pub repairs: usize,
    /// Waypoints skipped (unreachable), by index.
    pub skipped: Vec<usize>,
    /// Path points before shortening (start included).
    pub raw_points: usize,
}

/// A planned, shortened path through the reachable waypoints.
#[derive(Debug, Clone, PartialEq)]
pub struct AssistPath {
    /// From the start to the last reached waypoint.
    pub points: Vec<[f64; 2]>,
    /// What it took.
    pub stats: PlanStats,
}

fn rrt_segment(
    ws: &Workspace,
    a: [f64; 2],
    b: [f64; 2],
    extend: f64,
    cfg: &RrtConfig,
    rng: &RefCell<StdRng>,
    stats: &mut PlanStats,
) -> Option<Vec<[f64; 2]>> {
    if ws.segment_free(a, b, cfg.check_step, cfg.margin) {
        return Some(vec![a, b]);
    }
    // An edge of the crate's trees is at most `extend` long; it is checked
    // afterwards, densely.
    let (lo, hi) = (ws.min, ws.max);
    let checks = std::cell::Cell::new(0usize);
    let free = std::cell::Cell::new(0usize);
    let path = rrt::dual_rrt_connect(
        &a,
        &b,
        |q: &[f64]| {
            checks.set(checks.get() + 1);
            let ok = ws.is_free_with([q[0], q[1]], cfg.margin);
            if ok {
                free.set(free.get() + 1);
            }
            ok
        },
        || {
            let mut r = rng.borrow_mut();
            vec![r.random_range(lo[0]..hi[0]), r.random_range(lo[1]..hi[1])]
        },
        extend,
        cfg.max_tries,
    )
    .ok()?;
    stats.tree_checks += checks.get();
    stats.tree_vertices += free.get() + 2;
    Some(path.into_iter().map(|q| [q[0], q[1]]).collect())
}

fn plan_segment(
    ws: &Workspace,
    a: [f64; 2],
    b: [f64; 2],
    cfg: &RrtConfig,
    rng: &RefCell<StdRng>,
    stats: &mut PlanStats,
) -> Option<Vec<[f64; 2]>> {
    let mut extend = cfg.extend_length;
    for attempt in 0..=cfg.repairs {
        let path = rrt_segment(ws, a, b, extend, cfg, rng, stats)?;
        if path
            .windows(2)
            .all(|w| ws.segment_free(w[0], w[1], cfg.check_step, cfg.margin))
        {
            return Some(path);
        }
        if attempt < cfg.repairs {
            stats.repairs += 1;
        }
        extend *= 0.5;
    }
    None
}

/// Shortcut the path: `tries` random pairs (i, j > i + 1) joined when the
/// straight segment is free; the ends are kept.
pub fn shorten(
    path: &[[f64; 2]],
    ws: &Workspace,
    tries: usize,
    step: f64,
    margin: f64,
    rng: &mut StdRng,
) -> Vec<[f64; 2]> {
    let mut p = path.to_vec();
    for _ in 0..tries {
        if p.len() < 3 {
            break;
        }
        let i = rng.random_range(0..p.len() - 2);
        let j = rng.random_range(i + 2..p.len());
        if ws.segment_free(p[i], p[j], step, margin) {
            p.drain(i + 1..j);
        }
    }
    // Then greedily from the start: the farthest visible point each time.
    let mut out = vec![p[0]];
    let mut i = 0;
    while i + 1 < p.len() {
        let mut j = p.len() - 1;
        while j > i + 1 && !ws.segment_free(p[i], p[j], step, margin) {
            j -= 1;
        }
        out.push(p[j]);
        i = j;
    }
    out
}

/// Algorithm 1: RRT-Connect between neighbouring waypoints (skipping the
/// unreachable ones), joined and shortened. Deterministic for a seed.
pub fn plan_path(ws: &Workspace, waypoints: &[[f64; 2]], cfg: &RrtConfig) -> Result<AssistPath> {
    cfg.validate()?;
    ws.validate()?;
    let Some(&start) = waypoints.first() else {
        bail!("no waypoints");
    };
    ensure!(
        waypoints
            .iter()
            .all(|w| w[0].is_finite() && w[1].is_finite()),
        "waypoints must be finite"
    );
    ensure!(
        ws.is_free_with(start, cfg.margin),
        "the start {start:?} is not free (inside an obstacle or within clearance + margin)"
    );
    let rng = RefCell::new(StdRng::seed_from_u64(cfg.seed));
    let mut stats = PlanStats::default();
    let mut points = vec![start];
    let mut at = start;
    for (j, &w) in waypoints.iter().enumerate().skip(1) {
        if !ws.is_free_with(w, cfg.margin) {
            stats.skipped.push(j);
            continue;
        }
        match plan_segment(ws, at, w, cfg, &rng, &mut stats) {
            Some(seg) => {
                stats.raw_points += seg.len() - 1;
                // Shortened per segment: the path still passes every
                // reached waypoint (ΔS_R = ΔS_H, eq. 17).
                let seg = shorten(
                    &seg,
                    ws,
                    cfg.shortcut_tries,
                    cfg.check_step,
                    cfg.margin,
                    &mut rng.borrow_mut(),
                );
                points.extend(seg.into_iter().skip(1));
                at = w;
            }
            None => stats.skipped.push(j),
        }
    }
    stats.raw_points += 1;
    Ok(AssistPath { points, stats })
}

/// The generator settings the planner checks its trajectories with.
pub fn check_generator(limits: DofLimits) -> Result<GeneratorConfig<4>> {
    GeneratorConfig::new(
        30.0,
        [limits; 4],
        LimitPolicy::Stretch {
            max_iterations: 30,
            max_factor: 40.0,
        },
    )
    .map_err(|e| anyhow::anyhow!("generator limits: {e:?}"))
}

/// Constraints for `points` (partial via-points, full rest at the end),
/// timed by arc length at `speed`, z and yaw held at `hold`.
pub fn constraints(points: &[[f64; 2]], speed: f64, hold: [f64; 2]) -> Vec<Constraint<4>> {
    let mut t = 0.0;
    let mut out = Vec::new();
    for (k, w) in points.windows(2).enumerate() {
        let len = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        t += (len / speed).max(0.05);
        let p = [w[1][0], w[1][1], hold[0], hold[1]];
        out.push(if k + 2 == points.len() {
            Constraint::full(t, p.map(DofState::at))
        } else {
            Constraint::partial(t, p)
        });
    }
    out
}

/// Sample the generator's trajectory for `plan` from rest at `start`
/// (every 5 ms step, `substeps` samples per step) until it has finished.
pub fn sample_trajectory(
    config: GeneratorConfig<4>,
    start: [f64; 4],
    plan: &[Constraint<4>],
    substeps: usize,
) -> Result<Vec<[f64; 2]>> {
    sample_trajectory_from(config, start.map(DofState::at), plan, substeps)
}

/// [`sample_trajectory`] from the state `start` (positions, velocities,
/// accelerations per DoF).
pub fn sample_trajectory_from(
    config: GeneratorConfig<4>,
    start: [DofState; 4],
    plan: &[Constraint<4>],
    substeps: usize,
) -> Result<Vec<[f64; 2]>> {
    let mut g = Generator::<4, MAX_PLAN_CONSTRAINTS>::new(config, start);
    let p = Plan::new(plan).map_err(|e| anyhow::anyhow!("plan: {e}"))?;
    g.set_plan(p).map_err(|e| anyhow::anyhow!("plan: {e}"))?;
    let mut out = Vec::new();
    let n = substeps.max(1);
    for _ in 0..200_000 {
        let r = g.step();
        if let tandem_kernel::trajectory::StepReport {
            plan: tandem_kernel::trajectory::PlanEvent::Rejected(e),
            ..
        } = r
        {
            bail!("the generator rejected the plan: {e}");
        }
        for i in 0..n {
            let s = g.sample(0.005 * i as f64 / n as f64);
            out.push([s[0].position, s[1].position]);
        }
        if matches!(g.motion(), tandem_kernel::trajectory::Motion::Finished) {
            return Ok(out);
        }
    }
    bail!("the trajectory did not finish")
}

/// A path turned into a plan whose minimum-jerk trajectory is collision-free.
#[derive(Debug, Clone, PartialEq)]
pub struct AssistPlan {
    /// The via-points used (after any refinement), start first.
    pub points: Vec<[f64; 2]>,
    /// The constraints (times from the plan's application).
    pub constraints: Vec<Constraint<4>>,
    /// The sampled trajectory (x, y) it was checked with.
    pub trajectory: Vec<[f64; 2]>,
}

/// Constraints for `path` whose generator trajectory (sampled densely)
/// stays free; refines the via-points (segment midpoints) until it does or
/// the message is full.
pub fn to_plan(
    ws: &Workspace,
    path: &[[f64; 2]],
    hold: [f64; 2],
    cfg: &RrtConfig,
    limits: DofLimits,
) -> Result<AssistPlan> {
    to_plan_from(ws, path, None, hold, cfg, limits)
}

/// [`to_plan`], with the trajectory checked from the state the kernel will
/// start it from: `from` = the commanded `[x, y]` positions, velocities
/// and accelerations (the kernel applies a plan from its commanded state,
/// which is moving while the partner carries), or from rest at the path's
/// start when `None`. A check from rest misses how far a minimum-jerk
/// trajectory that starts moving swings out before it turns.
pub fn to_plan_from(
    ws: &Workspace,
    path: &[[f64; 2]],
    from: Option<[DofState; 2]>,
    hold: [f64; 2],
    cfg: &RrtConfig,
    limits: DofLimits,
) -> Result<AssistPlan> {
    ensure!(path.len() >= 2, "the path has no segment");
    let gen = check_generator(limits)?;
    let mut points = path.to_vec();
    loop {
        ensure!(
            points.len() - 1 <= MAX_PLAN_CONSTRAINTS,
            "the path needs {} constraints, a plan holds {MAX_PLAN_CONSTRAINTS}",
            points.len() - 1
        );
        let c = constraints(&points, cfg.speed, hold);
        // Substeps so that consecutive samples are ≤ check_step apart at the speed limit.
        let sub = ((limits.velocity * 0.005) / cfg.check_step).ceil().max(1.0) as usize;
        let start = match from {
            Some([x, y]) => [x, y, DofState::at(hold[0]), DofState::at(hold[1])],
            None => [points[0][0], points[0][1], hold[0], hold[1]].map(DofState::at),
        };
        let traj = sample_trajectory_from(gen, start, &c, sub)?;
        if traj.iter().all(|p| ws.is_free(*p)) {
            return Ok(AssistPlan {
                points,
                constraints: c,
                trajectory: traj,
            });
        }
        if points.len() > MAX_PLAN_CONSTRAINTS {
            bail!("the minimum-jerk trajectory through the path meets an obstacle and the plan is full");
        }
        // Insert midpoints of the longest segments while there is room.
        let mut segs: Vec<(f64, usize)> = points
            .windows(2)
            .enumerate()
            .map(|(i, w)| ((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]), i))
            .collect();
        segs.sort_by(|a, b| b.0.total_cmp(&a.0));
        let room = MAX_PLAN_CONSTRAINTS - (points.len() - 1);
        let mut split: Vec<usize> = segs.iter().take(room).map(|s| s.1).collect();
        split.sort_unstable();
        for i in split.into_iter().rev() {
            let (a, b) = (points[i], points[i + 1]);
            points.insert(i + 1, [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])]);
        }
    }
}

/// The plan as a planner message (mode kept, no targets).
pub fn message(plan: &AssistPlan, stamp: Instant, sequence: u32) -> Result<PlannerMessage> {
    ensure!(
        plan.constraints.len() <= MAX_PLAN_CONSTRAINTS,
        "{} constraints > {MAX_PLAN_CONSTRAINTS}",
        plan.constraints.len()
    );
    let mut m = PlannerMessage {
        stamp,
        sequence,
        mode: 255,
        n_constraints: plan.constraints.len() as u8,
        ..PlannerMessage::default()
    };
    for (slot, c) in m.constraints.iter_mut().zip(&plan.constraints) {
        let mut pc = PlanConstraint {
            time: c.time,
            ..PlanConstraint::default()
        };
        for (d, dof) in c.dofs.iter().enumerate() {
            match dof {
                tandem_kernel::trajectory::DofConstraint::Free => {
                    pc.kind[d] = constraint_kind::FREE
                }
                tandem_kernel::trajectory::DofConstraint::Partial { position } => {
                    pc.kind[d] = constraint_kind::PARTIAL;
                    pc.position[d] = *position;
                }
                tandem_kernel::trajectory::DofConstraint::Full(s) => {
                    pc.kind[d] = constraint_kind::FULL;
                    pc.position[d] = s.position;
                    pc.velocity[d] = s.velocity;
                    pc.acceleration[d] = s.acceleration;
                }
            }
        }
        *slot = pc;
    }
    Ok(m)
}

/// One planning request for [`AsyncPlanner`].
#[derive(Debug, Clone)]
pub struct PlanRequest {
    /// The workspace.
    pub workspace: Workspace,
    /// The waypoints (the robot's position first).
    pub waypoints: Vec<[f64; 2]>,
    /// z and yaw held during the motion.
    pub hold: [f64; 2],
    /// Planner settings.
    pub config: RrtConfig,
    /// The generator's limits the trajectory is checked with.
    pub limits: DofLimits,
    /// The plan is useful only if it is ready by then (the kernel's clock).
    pub deadline: Instant,
}

/// A finished request: the plan or why there is none, and its statistics.
#[derive(Debug, Clone)]
pub struct PlanOutcome {
    /// The plan (and the path's statistics), or the planner's error.
    pub result: std::result::Result<(AssistPlan, PlanStats), String>,
    /// When the worker finished (the kernel's clock).
    pub finished: Instant,
}

/// Plans on a worker thread so that the caller (the planner process's loop,
/// never the kernel) does not wait: [`AsyncPlanner::submit`] starts a
/// request, [`AsyncPlanner::poll`] returns a finished one. A result that
/// finished after its request's deadline is dropped and counted
/// ([`AsyncPlanner::late`]); a request submitted while one is running
/// replaces it (the running one's result is dropped as superseded).
#[derive(Debug)]
pub struct AsyncPlanner {
    tx: std::sync::mpsc::Sender<(u64, PlanOutcome, Instant)>,
    rx: std::sync::mpsc::Receiver<(u64, PlanOutcome, Instant)>,
    current: u64,
    late: u64,
    superseded: u64,
    clock: fn() -> Instant,
}

impl AsyncPlanner {
    /// A planner whose workers stamp their results with `clock`.
    pub fn new(clock: fn() -> Instant) -> Self {
        let (tx, rx) = std::sync::mpsc::channel();
        AsyncPlanner {
            tx,
            rx,
            current: 0,
            late: 0,
            superseded: 0,
            clock,
        }
    }

    /// Start planning `req` on a new worker thread.
    pub fn submit(&mut self, req: PlanRequest) -> Result<()> {
        self.current += 1;
        let id = self.current;
        let tx = self.tx.clone();
        let clock = self.clock;
        std::thread::Builder::new()
            .name("tandem-assist-plan".into())
            .spawn(move || {
                let result = plan_path(&req.workspace, &req.waypoints, &req.config)
                    .and_then(|p| {
                        to_plan(&req.workspace, &p.points, req.hold, &req.config, req.limits)
                            .map(|plan| (plan, p.stats))
                    })
                    .map_err(|e| format!("{e:#}"));
                let outcome = PlanOutcome {
                    result,
                    finished: clock(),
                };
                // The receiver may be gone (planner shut down): nothing to do.
                let _ = tx.send((id, outcome, req.deadline));
            })
            .context("starting the planning thread")?;
        Ok(())
    }

    /// A result of the latest request that finished by its deadline, if
    /// one has arrived; never waits.
    pub fn poll(&mut self) -> Option<PlanOutcome> {
        while let Ok((id, outcome, deadline)) = self.rx.try_recv() {
            if id != self.current {
                self.superseded += 1;
            } else if outcome.finished > deadline {
                self.late += 1;
            } else {
                return Some(outcome);
            }
        }
        None
    }

    /// Like [`AsyncPlanner::poll`], but waits up to `timeout` for a result
    /// (for a planner process with nothing else to do).
    pub fn wait(&mut self, timeout: std::time::Duration) -> Option<PlanOutcome> {
        let end = std::time::Instant::now() + timeout;
        loop {
            if let Some(o) = self.poll() {
                return Some(o);
            }
            let left = end.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return None;
            }
            match self.rx.recv_timeout(left) {
                Ok((id, outcome, deadline)) => {
                    if id != self.current {
                        self.superseded += 1;
                    } else if outcome.finished > deadline {
                        self.late += 1;
                        return None;
                    } else {
                        return Some(outcome);
                    }
                }
                Err(_) => return None,
            }
        }
    }

    /// Results dropped because they finished after their deadline.
    pub fn late(&self) -> u64 {
        self.late
    }

    /// Results dropped because a newer request replaced theirs.
    pub fn superseded(&self) -> u64 {
        self.superseded
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: DofLimits = DofLimits {
        velocity: 0.25,
        acceleration: 1.0,
        jerk: 5.0,
    };

    fn wall() -> Workspace {
        Workspace::from_toml(
            include_str!("../../examples/workspaces/co-carry-obstacle.toml"),
            "co-carry-obstacle.toml",
        )
        .unwrap()
    }

    /// Dense oracle: every 0.5 mm along every segment at least `clearance` free.
    fn polyline_free(ws: &Workspace, p: &[[f64; 2]], extra: f64) -> bool {
        p.windows(2)
            .all(|w| ws.segment_free(w[0], w[1], 0.0005, extra))
    }

    /// A plan checked from rest can swing into an obstacle when the kernel
    /// starts it moving: the robot carried sideways at 0.2 m/s, a straight
    /// path ahead, an obstacle where the minimum-jerk trajectory from the
    /// moving state swings out. `to_plan` (checked from rest) accepts it
    /// and its trajectory from the moving state hits the obstacle;
    /// `to_plan_from` with that state refines the plan until the trajectory
    /// from the moving state is free.
    #[test]
    fn a_plan_is_checked_from_the_state_the_kernel_starts_it_from() {
        let cfg = RrtConfig {
            speed: 0.25,
            ..RrtConfig::default()
        };
        let path = [[0.0, 0.0], [0.0, 0.3]];
        let moving = [
            DofState {
                position: 0.0,
                velocity: 0.2,
                acceleration: 0.0,
            },
            DofState::at(0.0),
        ];
        let gen = check_generator(LIMITS).unwrap();
        let c = constraints(&path, cfg.speed, [0.8, 0.0]);
        let start = [moving[0], moving[1], DofState::at(0.8), DofState::at(0.0)];
        let swing = sample_trajectory_from(gen, start, &c, 4).unwrap();
        let (i, xmax) = swing
            .iter()
            .enumerate()
            .map(|(i, p)| (i, p[0]))
            .fold((0, f64::MIN), |a, b| if b.1 > a.1 { b } else { a });
        assert!(xmax > 0.03, "the swing-out is {xmax} m");
        let y = swing[i][1];
        // A post of 5 mm radius centred on the swing's farthest point, 5 mm
        // clearance: the straight path (x = 0) passes it with room to spare.
        let ws = Workspace::from_toml(
            &format!(
                "min = [-0.5, -0.5]\nmax = [0.5, 0.5]\nclearance = 0.005\n[[obstacle]]\nkind = \"circle\"\ncentre = [{xmax}, {y}]\nradius = 0.005\n"
            ),
            "swing.toml",
        )
        .unwrap();
        let from_rest = to_plan(&ws, &path, [0.8, 0.0], &cfg, LIMITS).unwrap();
        let actual = sample_trajectory_from(gen, start, &from_rest.constraints, 4).unwrap();
        assert!(
            actual.iter().any(|p| !ws.is_free(*p)),
            "the trajectory from the moving state should meet the post"
        );
        // Checked from the moving state: refined (via-points inserted)
        // until the trajectory the kernel will run is free.
        let p = to_plan_from(&ws, &path, Some(moving), [0.8, 0.0], &cfg, LIMITS).unwrap();
        assert!(p.points.len() > path.len());
        let run = sample_trajectory_from(gen, start, &p.constraints, 4).unwrap();
        assert!(run.iter().all(|q| ws.is_free(*q)));
    }

    #[test]
    fn waypoints_follow_the_partners_displacement() {
        let w = waypoints([0.2, 0.0], &[[0.1, 0.0], [0.1, 0.05], [-0.02, 0.0]]);
        assert_eq!(w.len(), 4);
        for (a, b) in w
            .iter()
            .zip([[0.2, 0.0], [0.3, 0.0], [0.4, 0.05], [0.38, 0.05]])
        {
            assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
        }
    }

    #[test]
    fn the_path_goes_around_the_obstacles_and_the_trajectory_too() {
        let ws = wall();
        let cfg = RrtConfig::default();
        // The partner carries the object to the right along y = 0, through the box.
        let wps = waypoints([0.25, 0.0], &[[0.3, 0.0], [0.3, 0.0], [0.3, 0.0]]);
        let path = plan_path(&ws, &wps, &cfg).unwrap();
        assert!(path.stats.skipped.is_empty(), "{:?}", path.stats);
        assert_eq!(path.points.first(), Some(&[0.25, 0.0]));
        assert!((path.points.last().unwrap()[0] - 1.15).abs() < 1e-12);
        assert!(polyline_free(&ws, &path.points, cfg.margin));
        assert!(path.stats.tree_vertices > 2 && path.points.len() < path.stats.raw_points);
        let plan = to_plan(&ws, &path.points, [0.8, 0.0], &cfg, LIMITS).unwrap();
        assert!(plan.trajectory.len() > 100);
        let end = plan.trajectory.last().unwrap();
        assert!(
            (end[0] - 1.15).abs() < 1e-9 && end[1].abs() < 1e-9,
            "{end:?}"
        );
        // The sampled minimum-jerk trajectory, not only the waypoints.
        let worst = plan
            .trajectory
            .iter()
            .map(|p| ws.distance(*p))
            .fold(f64::INFINITY, f64::min);
        assert!(worst >= ws.clearance, "closest approach {worst}");
        // Samples are dense: consecutive samples ≤ 2 mm apart.
        assert!(plan
            .trajectory
            .windows(2)
            .all(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) <= 0.002));
        // The message: partial via-points, a full rest constraint at the end.
        let m = message(&plan, Instant(5), 3).unwrap();
        let n = usize::from(m.n_constraints);
        assert_eq!(n, plan.constraints.len());
        assert!(m.constraints[..n - 1]
            .iter()
            .all(|c| c.kind[..4] == [constraint_kind::PARTIAL; 4]));
        assert_eq!(m.constraints[n - 1].kind[..4], [constraint_kind::FULL; 4]);
        let back = Plan::<4, MAX_PLAN_CONSTRAINTS>::from_message(&m)
            .unwrap()
            .unwrap();
        assert_eq!(back, Plan::new(&plan.constraints).unwrap());
    }

    #[test]
    fn planning_is_deterministic_for_a_seed() {
        let ws = wall();
        let wps = waypoints([0.3, 0.0], &[[0.9, 0.0]]);
        let cfg = RrtConfig::default();
        let a = plan_path(&ws, &wps, &cfg).unwrap();
        let b = plan_path(&ws, &wps, &cfg).unwrap();
        assert_eq!(a, b);
        let other: Vec<_> = (2..8)
            .map(|seed| plan_path(&ws, &wps, &RrtConfig { seed, ..cfg }).unwrap())
            .collect();
        assert!(other.iter().any(|o| o.stats != a.stats), "the seed matters");
        for o in &other {
            assert!(polyline_free(&ws, &o.points, cfg.margin));
        }
    }

    #[test]
    fn unreachable_waypoints_are_skipped_and_counted() {
        let ws = wall();
        // Waypoint 2 is inside the box; waypoint 4 outside the bounds.
        let wps = [[0.3, 0.0], [0.5, 0.0], [0.7, 0.0], [0.9, 0.0], [1.6, 0.0]];
        let path = plan_path(&ws, &wps, &RrtConfig::default()).unwrap();
        assert_eq!(path.stats.skipped, vec![2, 4]);
        assert_eq!(path.points.last(), Some(&[0.9, 0.0]));
        let e = plan_path(&ws, &[[0.7, 0.0]], &RrtConfig::default()).unwrap_err();
        assert!(e.to_string().contains("start"), "{e}");
    }

    #[test]
    fn random_workspaces_give_collision_free_trajectories() {
        let mut rng = StdRng::seed_from_u64(42);
        let (mut ok, mut total) = (0, 0);
        for case in 0..12 {
            let mut ws = Workspace {
                min: [0.0, -0.6],
                max: [1.4, 0.6],
                clearance: 0.04,
                obstacles: vec![],
            };
            for _ in 0..4 {
                let c = [rng.random_range(0.4..1.0), rng.random_range(-0.4..0.4)];
                let h = [rng.random_range(0.03..0.1), rng.random_range(0.03..0.2)];
                ws.obstacles.push(Obstacle::Box {
                    min: [c[0] - h[0], c[1] - h[1]],
                    max: [c[0] + h[0], c[1] + h[1]],
                });
            }
            let wps = [[0.15, 0.0], [1.25, 0.0]];
            total += 1;
            let cfg = RrtConfig {
                seed: case,
                ..RrtConfig::default()
            };
            let Ok(path) = plan_path(&ws, &wps, &cfg) else {
                continue;
            };
            if !path.stats.skipped.is_empty() {
                continue;
            }
            assert!(polyline_free(&ws, &path.points, cfg.margin), "case {case}");
            if let Ok(plan) = to_plan(&ws, &path.points, [0.8, 0.0], &cfg, LIMITS) {
                assert!(
                    plan.trajectory.iter().all(|p| ws.is_free(*p)),
                    "case {case}"
                );
                ok += 1;
            }
        }
        assert!(ok * 4 >= total * 3, "{ok} of {total} planned");
    }

    fn request(deadline: Instant) -> PlanRequest {
        PlanRequest {
            workspace: wall(),
            waypoints: waypoints([0.25, 0.0], &[[0.6, 0.0]]),
            hold: [0.8, 0.0],
            config: RrtConfig::default(),
            limits: LIMITS,
            deadline,
        }
    }

    #[test]
    fn a_late_plan_is_dropped_and_counted() {
        // The clock reads 10 s: a deadline at 5 s has always passed, one at
        // u64::MAX never does (no wall-clock timing in the test).
        let mut p = AsyncPlanner::new(|| Instant(10_000_000_000));
        p.submit(request(Instant(5_000_000_000))).unwrap();
        assert!(p.wait(std::time::Duration::from_secs(60)).is_none());
        assert_eq!(p.late(), 1);
        p.submit(request(Instant(u64::MAX))).unwrap();
        let o = p.wait(std::time::Duration::from_secs(60)).expect("in time");
        let (plan, stats) = o.result.unwrap();
        assert!(stats.skipped.is_empty());
        assert!(plan.trajectory.iter().all(|q| wall().is_free(*q)));
        assert_eq!(p.late(), 1);
        // A newer request supersedes a running one.
        p.submit(request(Instant(u64::MAX))).unwrap();
        p.submit(request(Instant(u64::MAX))).unwrap();
        assert!(p.wait(std::time::Duration::from_secs(60)).is_some());
        let mut tries = 0;
        while p.superseded() == 0 && tries < 600 {
            std::thread::sleep(std::time::Duration::from_millis(100));
            assert!(p.poll().is_none());
            tries += 1;
        }
        assert_eq!((p.superseded(), p.late()), (1, 1));
    }

    /// Benchmark, not a test (`cargo test -p tandem-sim --release --lib
    /// bench_random_workspaces -- --ignored --nocapture`): success rate and
    /// planning time over 100 random workspaces (6 boxes and 2 discs each,
    /// kept off the 5 waypoints on the line y = 0 from x = 0.1 to 1.3).
    /// The benchmark's random workspace of one case (6 boxes and 2 discs,
    /// kept off the 5 waypoints on y = 0) and its waypoints.
    fn random_case(rng: &mut StdRng) -> (Workspace, Vec<[f64; 2]>) {
        let mut ws = Workspace {
            min: [0.0, -0.6],
            max: [1.4, 0.6],
            clearance: 0.04,
            obstacles: vec![],
        };
        let wps: Vec<[f64; 2]> = (0..5).map(|i| [0.1 + 0.3 * f64::from(i), 0.0]).collect();
        while ws.obstacles.len() < 8 {
            let c = [rng.random_range(0.3..1.1), rng.random_range(-0.45..0.45)];
            let o = if ws.obstacles.len() < 6 {
                let h = [rng.random_range(0.02..0.08), rng.random_range(0.03..0.2)];
                Obstacle::Box {
                    min: [c[0] - h[0], c[1] - h[1]],
                    max: [c[0] + h[0], c[1] + h[1]],
                }
            } else {
                Obstacle::Circle {
                    centre: c,
                    radius: rng.random_range(0.03..0.1),
                }
            };
            // Obstacles keep off the waypoints (clearance + margin + 1 cm).
            if wps.iter().all(|w| o.distance(*w) > 0.04 + 0.02 + 0.01) {
                ws.obstacles.push(o);
            }
        }
        (ws, wps)
    }

    /// Benchmark export, not a test (`TANDEM_BENCH_EXPORT=FILE cargo test
    /// -p tandem-sim --release --lib export_random_workspaces -- --ignored`):
    /// the 100 workspaces of [`bench_random_workspaces`] as JSON, each with
    /// this crate's RRT-Connect path planning alone (`plan_path`: every
    /// segment, shortcuts; no minimum-jerk step) — its success, time and
    /// tree size — for `tools/vision/bench_ompl.py`, which runs OMPL's
    /// RRTConnect on the same segments.
    #[test]
    #[ignore = "benchmark"]
    fn export_random_workspaces() {
        let Some(out) = std::env::var_os("TANDEM_BENCH_EXPORT") else {
            panic!("set TANDEM_BENCH_EXPORT=FILE");
        };
        let mut rng = StdRng::seed_from_u64(2026);
        let mut cases = Vec::new();
        for case in 0..100u64 {
            let (ws, wps) = random_case(&mut rng);
            let cfg = RrtConfig {
                seed: case,
                ..RrtConfig::default()
            };
            let t = std::time::Instant::now();
            let r = plan_path(&ws, &wps, &cfg);
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let (ok, vertices) = match &r {
                Ok(p) => (p.stats.skipped.is_empty(), p.stats.tree_vertices),
                Err(_) => (false, 0),
            };
            let obstacles: Vec<serde_json::Value> = ws
                .obstacles
                .iter()
                .map(|o| match *o {
                    Obstacle::Box { min, max } => {
                        serde_json::json!({"kind": "box", "min": min, "max": max})
                    }
                    Obstacle::Circle { centre, radius } => {
                        serde_json::json!({"kind": "circle", "centre": centre, "radius": radius})
                    }
                })
                .collect();
            cases.push(serde_json::json!({
                "case": case, "min": ws.min, "max": ws.max, "clearance": ws.clearance,
                "margin": cfg.margin, "extend_length": cfg.extend_length, "check_step": cfg.check_step,
                "max_tries": cfg.max_tries, "obstacles": obstacles, "waypoints": wps,
                "tandem": {"ok": ok, "ms": ms, "tree_vertices": vertices},
            }));
        }
        std::fs::write(out, serde_json::to_string(&cases).unwrap()).unwrap();
    }

    #[test]
    #[ignore = "benchmark"]
    fn bench_random_workspaces() {
        let mut rng = StdRng::seed_from_u64(2026);
        let (mut ok, mut times, mut vertices) = (0, Vec::new(), Vec::new());
        let mut failures = Vec::new();
        let n = 100;
        for case in 0..n {
            let (ws, wps) = random_case(&mut rng);
            let cfg = RrtConfig {
                seed: case,
                ..RrtConfig::default()
            };
            let t = std::time::Instant::now();
            let r = plan_path(&ws, &wps, &cfg)
                .and_then(|p| to_plan(&ws, &p.points, [0.8, 0.0], &cfg, LIMITS).map(|q| (p, q)));
            let dt = t.elapsed().as_secs_f64() * 1e3;
            match r {
                Ok((p, q)) => {
                    assert!(q.trajectory.iter().all(|x| ws.is_free(*x)));
                    if p.stats.skipped.is_empty() {
                        ok += 1;
                        times.push(dt);
                        vertices.push(p.stats.tree_vertices as f64);
                    } else {
                        failures.push(format!("case {case}: skipped {:?}", p.stats.skipped));
                    }
                }
                Err(e) => failures.push(format!("case {case}: {e:#}")),
            }
        }
        times.sort_by(f64::total_cmp);
        vertices.sort_by(f64::total_cmp);
        let med = |v: &[f64]| v.get(v.len() / 2).copied().unwrap_or(f64::NAN);
        println!(
            "random workspaces: {ok}/{n} planned (every waypoint reached, trajectory free); planning+check ms median {:.2} max {:.2}; tree vertices median {}; failures: {failures:?}",
            med(&times),
            times.last().copied().unwrap_or(f64::NAN),
            med(&vertices)
        );
    }

    #[test]
    fn bad_workspace_files_name_the_problem() {
        for (text, want) in [
            ("min = [0.0, 0.0]\nmax = [1.0]\n", "not a workspace file"),
            ("min = [0.0, 0.0]\nmax = [1.0, 1.0]\nfoo = 1\n", "unknown field `foo`"),
            ("min = [1.0, 0.0]\nmax = [0.0, 1.0]\n", "must be below max"),
            ("min = [0.0, 0.0]\nmax = [1.0, 1.0]\nclearance = -1\n", "clearance"),
            (
                "min = [0.0, 0.0]\nmax = [1.0, 1.0]\n[[obstacle]]\nkind = \"circle\"\ncentre = [0.5, 0.5]\nradius = 0\n",
                "obstacle 1",
            ),
            (
                "min = [0.0, 0.0]\nmax = [1.0, 1.0]\n[[obstacle]]\nkind = \"cone\"\n",
                "not a workspace file",
            ),
        ] {
            let e = Workspace::from_toml(text, "ws.toml").unwrap_err();
            let msg = format!("{e:#}");
            assert!(msg.contains("ws.toml") && msg.contains(want), "{msg}");
        }
        let e = Workspace::load(Path::new("/nonexistent/ws.toml")).unwrap_err();
        assert!(format!("{e:#}").contains("reading workspace file"));
    }
}
