//! `tandem assist-plan`: the robot-assisting-human planner of seed 000 as a
//! command ([`tandem_sim::assist_plan`], design §7). The waypoints are the
//! robot's start plus the partner's successive displacements (eq. 15–17);
//! RRT-Connect plans between neighbouring waypoints around the obstacles of
//! a workspace file, the path is shortened and becomes minimum-jerk
//! constraints (partial via-points, a full rest constraint at the end),
//! checked on the sampled trajectory.
//!
//! Planning runs on a worker thread with a deadline (`--deadline`, s after
//! the request): a plan that finishes later is dropped and counted, never
//! sent. With `--send` the plan goes to the kernel over the host link's
//! plan channel (the kernel polls that channel; planning never runs in the
//! kernel's loop). Prints one JSON object: the path, the waypoints skipped,
//! the trees' vertices and collision checks, the planning time, whether the
//! plan was late, and the constraints.

use crate::commands::IpcArgs;
use crate::io::input_error;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use tandem_hal::msg::PlannerMessage;
use tandem_hostio::link::validate::{check_plan, Limits};
use tandem_hostio::link::{monotonic_now, Channel, Endpoint};
use tandem_kernel::trajectory::DofLimits;
use tandem_sim::assist_plan::{
    message, waypoints, AsyncPlanner, PlanRequest, RrtConfig, Workspace,
};

/// `tandem assist-plan` arguments.
#[derive(Debug, clap::Args)]
pub struct AssistPlanArgs {
    /// IPC options (with --send).
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// The workspace file (TOML: `min`, `max`, `clearance`, `[[obstacle]]`).
    #[arg(long)]
    pub workspace: PathBuf,
    /// The robot's start `X,Y` (m).
    #[arg(long, value_parser = parse_xy)]
    pub start: [f64; 2],
    /// One displacement `DX,DY` of the partner (m); repeat in order.
    #[arg(long = "displacement", value_parser = parse_xy, required = true)]
    pub displacements: Vec<[f64; 2]>,
    /// Height z (m) and yaw (rad) held during the motion, `Z,YAW`.
    #[arg(long, value_parser = parse_xy, default_value = "0.8,0")]
    pub hold: [f64; 2],
    /// Nominal speed along the path (m/s).
    #[arg(long, default_value_t = 0.15)]
    pub speed: f64,
    /// RRT-Connect step (m).
    #[arg(long, default_value_t = 0.05)]
    pub extend_length: f64,
    /// Random seed of the planner.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The plan must be ready this many seconds after the request, else it is dropped.
    #[arg(long, default_value_t = 1.0)]
    pub deadline: f64,
    /// Send the plan on the plan channel (`tandem/<instance>/planner`).
    #[arg(long)]
    pub send: bool,
    /// Also draw the plan as SVG here: the obstacles, the waypoints, the
    /// shortened path and the sampled trajectory, the trees' size in the title.
    #[arg(long)]
    pub svg: Option<PathBuf>,
}

fn parse_xy(s: &str) -> std::result::Result<[f64; 2], String> {
    let v: Vec<&str> = s.split(',').collect();
    let [a, b] = v.as_slice() else {
        return Err(format!("`{s}`: expected two numbers `A,B`"));
    };
    let f = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("`{s}`: `{t}` is not a finite number"))
    };
    Ok([f(a)?, f(b)?])
}

/// Run `tandem assist-plan`.
pub fn run(args: AssistPlanArgs) -> Result<()> {
    let ws = Workspace::load(&args.workspace).map_err(input_error)?;
    if !(args.deadline.is_finite() && args.deadline > 0.0 && args.deadline <= 3600.0) {
        return Err(input_error(format!(
            "--deadline: {} must be in (0, 3600] s",
            args.deadline
        )));
    }
    let config = RrtConfig {
        speed: args.speed,
        extend_length: args.extend_length,
        seed: args.seed,
        ..RrtConfig::default()
    };
    config
        .validate()
        .map_err(|e| input_error(format!("--speed/--extend-length: {e:#}")))?;
    let limits = DofLimits {
        velocity: 0.25,
        acceleration: 1.0,
        jerk: 5.0,
    };
    let wps = waypoints(args.start, &args.displacements);
    let requested = monotonic_now();
    let deadline = requested.saturating_add(tandem_hal::Duration::from_nanos(
        (args.deadline * 1e9) as u64,
    ));
    let mut planner = AsyncPlanner::new(monotonic_now);
    planner.submit(PlanRequest {
        workspace: ws.clone(),
        waypoints: wps.clone(),
        hold: args.hold,
        config,
        limits,
        deadline,
    })?;
    // Wait past the deadline by a grace period so that a late result is
    // seen (and counted) rather than lost with the process.
    let outcome = planner.wait(core::time::Duration::from_secs_f64(args.deadline + 5.0));
    let planning_ms = monotonic_now().saturating_since(requested).as_nanos() as f64 * 1e-6;
    let late = planner.late();
    let mut report = serde_json::json!({
        "waypoints": wps,
        "late_plans": late,
        "planning_ms": planning_ms,
    });
    let Some(outcome) = outcome else {
        println!("{report}");
        if late > 0 {
            bail!(
                "the plan finished after its deadline ({} s): dropped",
                args.deadline
            );
        }
        bail!("no plan within the deadline plus 5 s");
    };
    let (plan, stats) = match outcome.result {
        Ok(r) => r,
        Err(e) => {
            println!("{report}");
            return Err(input_error(format!("{}: {e}", args.workspace.display())));
        }
    };
    let msg: PlannerMessage = message(&plan, monotonic_now(), 0)?;
    check_plan(&msg, &Limits::default())
        .map_err(|r| anyhow::anyhow!("the plan fails the host link's checks: {r:?}"))?;
    report["path"] = serde_json::json!(plan.points);
    report["skipped_waypoints"] = serde_json::json!(stats.skipped);
    report["tree_vertices"] = serde_json::json!(stats.tree_vertices);
    report["tree_checks"] = serde_json::json!(stats.tree_checks);
    report["repairs"] = serde_json::json!(stats.repairs);
    report["raw_points"] = serde_json::json!(stats.raw_points);
    report["constraints"] = serde_json::json!(plan
        .constraints
        .iter()
        .map(|c| serde_json::json!({"time": c.time}))
        .collect::<Vec<_>>());
    report["min_trajectory_clearance_m"] = serde_json::json!(plan
        .trajectory
        .iter()
        .map(|p| ws.distance(*p))
        .fold(f64::INFINITY, f64::min));
    if let Some(svg) = &args.svg {
        crate::report::plots::assist_plan(svg, &ws, &wps, &plan, &stats, planning_ms)
            .with_context(|| format!("--svg {}", svg.display()))?;
        report["svg"] = serde_json::json!(svg.display().to_string());
    }
    if args.send {
        let ipc = args.ipc.config()?;
        let endpoint = Endpoint::open(&ipc, "tandem-assist-plan")?;
        let mut sender = endpoint.sender::<PlannerMessage>(Channel::Planner)?;
        sender
            .send(&msg)
            .with_context(|| format!("sending on {}", ipc.service_path(Channel::Planner)))?;
        report["sent_on"] = serde_json::json!(ipc.service_path(Channel::Planner));
    }
    println!("{report}");
    Ok(())
}
