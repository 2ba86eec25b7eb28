//! `tandem contact-plan`: the A* contact-change plan (design §11,
//! [`tandem_contact::planner`]) for an object file and a goal rotation,
//! printed one action a line; with `--constraints`, each action's
//! minimum-jerk constraints as well.

use crate::io::input_error;
use std::path::PathBuf;
use tandem_contact::constraints::{action_constraints, TASK_DOFS};
use tandem_contact::planner::{Action, Goal, Planner, PlannerConfig, State};
use tandem_contact::Object;
use tandem_kernel::trajectory::DofConstraint;

/// `tandem contact-plan` arguments.
#[derive(Debug, clap::Args)]
pub struct ContactPlanArgs {
    /// Object file (TOML: outline, mass, COM, contacts, friction; e.g. `scenarios/objects/box.toml`).
    #[arg(long)]
    pub object: PathBuf,
    /// Goal rotation in degrees, counter-clockwise as the robot sees the object (a multiple of the angle step); repeat for a goal set (any of them).
    #[arg(long, required = true, allow_negative_numbers = true)]
    pub goal: Vec<f64>,
    /// Planner parameters (TOML with any of the keys of docs/contact.md; the rest default).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override the angle step (deg).
    #[arg(long)]
    pub step: Option<f64>,
    /// Override the partner-torque limit during the robot's contact changes (N·m).
    #[arg(long)]
    pub torque_limit: Option<f64>,
    /// Right hand's start contact (index in the object file, from 0); default: the lowest valid grasp at 0°.
    #[arg(long, requires = "start_left")]
    pub start_right: Option<usize>,
    /// Left hand's start contact.
    #[arg(long, requires = "start_right")]
    pub start_left: Option<usize>,
    /// Also print each action's constraints of the minimum-jerk generator.
    #[arg(long)]
    pub constraints: bool,
}

fn load_config(args: &ContactPlanArgs) -> anyhow::Result<PlannerConfig> {
    let mut cfg = match &args.config {
        None => PlannerConfig::default(),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| input_error(format!("{}: cannot read: {e}", p.display())))?;
            toml::from_str::<PlannerConfig>(&text).map_err(|e| {
                input_error(format!("{}: {}", p.display(), e.to_string().trim_end()))
            })?
        }
    };
    if let Some(s) = args.step {
        cfg.angle_step_deg = s;
    }
    if let Some(t) = args.torque_limit {
        cfg.torque_limit = t;
    }
    cfg.validate().map_err(|e| {
        // name where the bad value came from: the flag or the file
        let from = if e.starts_with("angle_step_deg") && args.step.is_some() {
            "--step".to_string()
        } else if e.starts_with("torque_limit") && args.torque_limit.is_some() {
            "--torque-limit".to_string()
        } else if let Some(p) = &args.config {
            p.display().to_string()
        } else {
            "planner parameters".to_string()
        };
        input_error(format!("{from}: {e}"))
    })?;
    Ok(cfg)
}

/// Run `tandem contact-plan`. Bad input (object file, configuration, start,
/// a goal not on the angle grid) and an unreachable goal exit with 2 and a
/// message naming the cause.
pub fn run(args: ContactPlanArgs) -> anyhow::Result<()> {
    let object = Object::from_file(&args.object).map_err(input_error)?;
    let cfg = load_config(&args)?;
    let planner = Planner::new(object, cfg).map_err(input_error)?;
    let mut angles = std::collections::BTreeSet::new();
    for &g in &args.goal {
        let steps = g / cfg.angle_step_deg;
        if !steps.is_finite() || (steps - steps.round()).abs() > 1e-9 {
            return Err(input_error(format!(
                "--goal {g}: not a multiple of the angle step {}°",
                cfg.angle_step_deg
            )));
        }
        angles.insert(steps.round() as i32);
    }
    let start = match (args.start_right, args.start_left) {
        (Some(right), Some(left)) => State {
            angle: 0,
            right,
            left,
        },
        _ => planner.default_start().ok_or_else(|| {
            input_error(format!(
                "{}: no pair of contact points holds the object at 0° under the planner's rules",
                args.object.display()
            ))
        })?,
    };
    let plan = planner
        .plan(start, &Goal { angles })
        .map_err(|e| input_error(format!("{}: {e}", args.object.display())))?;
    let obj = planner.object();
    println!(
        "object {} ({} contacts), step {}°, torque limit {} N·m",
        obj.name,
        obj.contacts.len(),
        cfg.angle_step_deg,
        cfg.torque_limit
    );
    println!(
        "{} actions, {:.3} s, {} states expanded of {}",
        plan.actions.len(),
        plan.cost_us as f64 * 1e-6,
        plan.expanded,
        planner.state_space()
    );
    let show = |s: &State| format!("({}°, R{}, L{})", planner.degrees(s.angle), s.right, s.left);
    println!("   t [s]  state");
    let mut t = 0.0;
    println!("{t:8.3}  {}", show(&plan.states[0]));
    for (i, a) in plan.actions.iter().enumerate() {
        t += planner.action_cost(a) as f64 * 1e-6;
        let what = match *a {
            Action::Rotate { from, to } => format!(
                "rotate {}° → {}°",
                planner.degrees(from),
                planner.degrees(to)
            ),
            Action::ChangeContact { hand, from, to } => {
                format!("{} hand {from} → {to}", hand.name())
            }
        };
        println!("{t:8.3}  {}  {what}", show(&plan.states[i + 1]));
        if args.constraints {
            let ac = action_constraints(&planner, plan.states[i], *a, 0.0)
                .map_err(|e| anyhow::anyhow!("action {i}: {e}"))?;
            for c in ac.plan.constraints() {
                let dofs: Vec<String> = (0..TASK_DOFS)
                    .map(|d| match c.dofs[d] {
                        DofConstraint::Free => "-".to_string(),
                        DofConstraint::Partial { position } => format!("{position:.3}~"),
                        DofConstraint::Full(s) => format!("{:.3}", s.position),
                    })
                    .collect();
                println!("            +{:.3} s  [{}]", c.time, dofs.join(" "));
            }
        }
    }
    Ok(())
}
