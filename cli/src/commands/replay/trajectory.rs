//! `tandem replay trajectory`: run the minimum-jerk receding-horizon
//! generator (kernel `trajectory`, design §6) over a constraint file, exactly
//! as the kernel does (a 200 Hz step every 5 ticks, a sample every 1 ms
//! tick), and write the sampled trajectory.

use anyhow::{anyhow, bail, Result};
use clap::{Args, ValueEnum};
use std::io::Write;
use std::path::PathBuf;
use tandem_kernel::trajectory::{
    Constraint, DofConstraint, DofLimits, DofState, Generator, GeneratorConfig, LimitPolicy, Plan,
    PlanError, PlanEvent,
};
use tandem_kernel::{AXES, SLOW_DIVIDER, TICK_PERIOD_S};

/// The `--help` text: the file formats.
pub const LONG_ABOUT: &str =
    "Sample the minimum-jerk receding-horizon trajectory (design §6) of a constraint \
file at 1 kHz exactly as the kernel runs it: the plan is applied at t = 0 from the initial \
state (the t = 0 row is that state), a 200 Hz step every 5 ms advances along the solved \
optimum, a sample every 1 ms.

INPUT (CSV, '#' starts a comment, header optional), one row per constraint and DoF,
in time order (rows with the same time form one constraint):
  time_s,dof,kind,position,velocity,acceleration
    time_s        constraint time in s from the start (> 0); rows at time 0 set the
                  initial state (kind full; DoFs without one start at rest at 0)
    dof           0-based DoF index (< 4: x, y, z, yaw), once per time
    kind          full | partial | free (free: no knot for that DoF at that time)
    position      position (m or rad); empty for free
    velocity      velocity, full only (must be empty for partial and free)
    acceleration  acceleration, full only (must be empty for partial and free)
  Errors name the input line and column; an input without rows is an error.

LIMITS: --max-velocity/--max-acceleration/--max-jerk (default: none, i.e. 1e12).
  --policy stretch multiplies all constraint times by the smallest factor (<= 20) that
  keeps the whole trajectory, its stop included, within them; --policy reject refuses
  a plan that does not (the initial state is then brought to rest, see END).

END: after a DoF's last knot (or after a refused plan, from the initial state) the DoF
  stops on the time-optimal jerk-limited profile: jerk +-J, |acceleration| <= A, from
  the state the knot leaves to rest, then holds. It never accelerates without bound.

OUTPUT (CSV, header line), one row per 1 kHz tick from t = 0 to --duration:
  t_s,p0,v0,a0,p1,v1,a1,...   position, velocity, acceleration of each DoF at t_s
  The default --duration is the time until every DoF is at rest (the stretched plan
  and its stop) plus 0.5 s; at most 3600 s. The file is written to a temporary name
  beside --output and renamed when complete: no partial output is left on any error.";

/// Constraint capacity of the offline replay.
pub const REPLAY_CAPACITY: usize = 32;

/// What to do when the plan exceeds a limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PolicyArg {
    /// Refuse the plan (the initial state is then brought to rest within the limits).
    Reject,
    /// Stretch all constraint times by the smallest factor that satisfies the limits.
    Stretch,
}

/// Arguments of `tandem replay trajectory`.
#[derive(Debug, Args)]
pub struct TrajectoryArgs {
    /// Constraint file (CSV, see above).
    #[arg(long)]
    pub input: PathBuf,
    /// Output file (CSV, see above).
    #[arg(long)]
    pub output: PathBuf,
    /// Number of DoFs written (1..=4).
    #[arg(long, default_value_t = AXES)]
    pub dofs: usize,
    /// Length of the output in s, at most 3600 (default: until every DoF is at rest,
    /// the stretched plan and its stop, + 0.5 s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Velocity limit per DoF (default: none).
    #[arg(long)]
    pub max_velocity: Option<f64>,
    /// Acceleration limit per DoF (default: none).
    #[arg(long)]
    pub max_acceleration: Option<f64>,
    /// Jerk limit per DoF (default: none).
    #[arg(long)]
    pub max_jerk: Option<f64>,
    /// Limit policy.
    #[arg(long, value_enum, default_value_t = PolicyArg::Stretch)]
    pub policy: PolicyArg,
    /// Maximum horizon in s (last constraint time; the kernel's default is 30 s).
    #[arg(long, default_value_t = 60.0)]
    pub max_horizon: f64,
}

/// The longest output the replay writes, s (3.6 million rows).
pub const MAX_DURATION_S: f64 = 3600.0;

/// The parsed input: the initial state and the plan's constraints.
pub struct ParsedPlan {
    /// Initial state per DoF.
    pub initial: [DofState; AXES],
    /// Constraints in time order.
    pub constraints: Vec<Constraint<AXES>>,
    /// The input line of each constraint's first row.
    pub lines: Vec<u64>,
}

/// One input line's comma-separated fields (the format has no quoting).
type Fields<'t> = Vec<&'t str>;

fn field<'t>(rec: &Fields<'t>, i: usize) -> &'t str {
    rec.get(i).copied().map(str::trim).unwrap_or("")
}

const COLUMNS: [&str; 6] = [
    "time_s",
    "dof",
    "kind",
    "position",
    "velocity",
    "acceleration",
];

fn number(rec: &Fields<'_>, i: usize, line: u64) -> Result<f64> {
    let s = field(rec, i);
    let what = COLUMNS.get(i).copied().unwrap_or("value");
    if s.is_empty() {
        bail!("line {line}: column {what} is empty");
    }
    let v: f64 = s
        .parse()
        .map_err(|_| anyhow!("line {line}: column {what}: `{s}` is not a number"))?;
    if !v.is_finite() {
        bail!("line {line}: column {what}: {s} is not finite");
    }
    Ok(v)
}

/// Parse a constraint file (errors name the line and the column).
pub fn parse(text: &str) -> Result<ParsedPlan> {
    let mut initial = [DofState::default(); AXES];
    let mut initial_set = [false; AXES];
    let mut constraints: Vec<Constraint<AXES>> = Vec::new();
    let mut lines: Vec<u64> = Vec::new();
    let mut seen = [false; AXES]; // DoFs given at the current time
    let mut last: Option<(f64, u64)> = None;
    for (i, raw) in text.lines().enumerate() {
        let line = i as u64 + 1;
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let rec: Fields<'_> = trimmed.split(',').collect();
        if field(&rec, 0) == "time_s" || rec.iter().all(|f| f.trim().is_empty()) {
            continue;
        }
        if rec.len() > COLUMNS.len() {
            bail!(
                "line {line}: {} columns, expected at most {} ({})",
                rec.len(),
                COLUMNS.len(),
                COLUMNS.join(",")
            );
        }
        let time = number(&rec, 0, line)?;
        if time < 0.0 {
            bail!("line {line}: column time_s: {time} s is negative");
        }
        let dof: usize = field(&rec, 1).parse().map_err(|_| {
            anyhow!(
                "line {line}: column dof: `{}` is not a DoF index",
                field(&rec, 1)
            )
        })?;
        if dof >= AXES {
            bail!("line {line}: column dof: {dof} is out of range (0..{AXES})");
        }
        if let Some((t_prev, l_prev)) = last {
            if time < t_prev {
                bail!(
                    "line {line}: time {time} s is before {t_prev} s (line {l_prev}); rows must be in time order"
                );
            }
            if time > t_prev {
                seen = [false; AXES];
            }
        }
        if std::mem::replace(&mut seen[dof], true) {
            bail!("line {line}: DoF {dof} is given twice at {time} s");
        }
        last = Some((time, line));
        let kind = field(&rec, 2).to_ascii_lowercase();
        let filled = |i: usize| !field(&rec, i).is_empty();
        let dc = match kind.as_str() {
            "free" | "partial" => {
                for i in [4, 5] {
                    if filled(i) {
                        bail!(
                            "line {line}: column {}: a {kind} row fixes no {}; leave it empty",
                            COLUMNS[i],
                            COLUMNS[i]
                        );
                    }
                }
                if kind == "free" {
                    if filled(3) {
                        bail!("line {line}: column position: a free row fixes no position; leave it empty");
                    }
                    DofConstraint::Free
                } else {
                    DofConstraint::Partial {
                        position: number(&rec, 3, line)?,
                    }
                }
            }
            "full" => DofConstraint::Full(DofState {
                position: number(&rec, 3, line)?,
                velocity: number(&rec, 4, line)?,
                acceleration: number(&rec, 5, line)?,
            }),
            other => {
                bail!("line {line}: column kind: unknown kind `{other}` (full | partial | free)")
            }
        };
        if time == 0.0 {
            match dc {
                DofConstraint::Full(s) => {
                    initial[dof] = s;
                    initial_set[dof] = true;
                }
                _ => bail!("line {line}: the initial state (time 0) must be full"),
            }
            continue;
        }
        match constraints.last_mut() {
            Some(c) if c.time == time => c.dofs[dof] = dc,
            _ => {
                let mut c = Constraint::free(time);
                c.dofs[dof] = dc;
                constraints.push(c);
                lines.push(line);
            }
        }
    }
    if constraints.is_empty() && !initial_set.iter().any(|&b| b) {
        bail!("no constraint rows (the input is empty or has only a header)");
    }
    Ok(ParsedPlan {
        initial,
        constraints,
        lines,
    })
}

/// A plan error with the constraint index replaced by its input line.
fn plan_error(e: PlanError, lines: &[u64]) -> anyhow::Error {
    let index = match e {
        PlanError::NonFiniteTime { index }
        | PlanError::PastTime { index, .. }
        | PlanError::NonIncreasingTime { index, .. }
        | PlanError::NonFiniteValue { index, .. }
        | PlanError::HorizonTooLong { index, .. } => Some(index),
        _ => None,
    };
    match index.and_then(|i| lines.get(i)) {
        Some(line) => anyhow!("line {line}: {e}"),
        None => anyhow!("plan: {e}"),
    }
}

/// The replay as a stream of rows: the generator started at t = 0, then
/// one row per 1 kHz tick.
pub struct Replay {
    generator: Generator<AXES, REPLAY_CAPACITY>,
    /// What applying the plan at t = 0 did.
    pub event: PlanEvent,
    /// Ticks to write after t = 0.
    pub ticks: u64,
    tick: u64,
    dofs: usize,
}

impl Replay {
    /// Check the arguments, apply the plan at t = 0 and size the output.
    pub fn new(parsed: &ParsedPlan, args: &TrajectoryArgs) -> Result<Self> {
        if !(1..=AXES).contains(&args.dofs) {
            bail!("--dofs must be in 1..={AXES}");
        }
        for (name, v) in [
            ("--max-velocity", args.max_velocity),
            ("--max-acceleration", args.max_acceleration),
            ("--max-jerk", args.max_jerk),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    bail!("{name} must be finite and > 0 (got {v})");
                }
            }
        }
        let lim = |x: Option<f64>| x.unwrap_or(1e12);
        let limits = [DofLimits {
            velocity: lim(args.max_velocity),
            acceleration: lim(args.max_acceleration),
            jerk: lim(args.max_jerk),
        }; AXES];
        let policy = match args.policy {
            PolicyArg::Reject => LimitPolicy::Reject,
            PolicyArg::Stretch => LimitPolicy::Stretch {
                max_iterations: 40,
                max_factor: 20.0,
            },
        };
        let cfg = GeneratorConfig::new(args.max_horizon, limits, policy)
            .map_err(|e| anyhow!("--max-horizon: {e}"))?;
        if parsed.constraints.len() > REPLAY_CAPACITY {
            bail!(
                "{} constraints (distinct times > 0); the replay holds at most {REPLAY_CAPACITY}",
                parsed.constraints.len()
            );
        }
        let plan = Plan::<AXES, REPLAY_CAPACITY>::new(&parsed.constraints)
            .map_err(|e| plan_error(e, &parsed.lines))?;
        let mut generator = Generator::new(cfg, parsed.initial);
        let event = generator.apply_at(plan, 0.0);
        if let PlanEvent::Rejected(e @ PlanError::HorizonTooLong { .. }) = event {
            return Err(plan_error(e, &parsed.lines));
        }
        let duration = match args.duration {
            Some(d) => d,
            None => generator.time_to_rest() + 0.5,
        };
        if !(duration.is_finite() && (0.0..=MAX_DURATION_S).contains(&duration)) {
            bail!(
                "--duration must be in 0..={MAX_DURATION_S} s (got {duration}){}",
                if args.duration.is_none() {
                    "; the plan and its stop are longer, give a shorter plan"
                } else {
                    ""
                }
            );
        }
        Ok(Replay {
            generator,
            event,
            ticks: (duration / TICK_PERIOD_S).round() as u64,
            tick: 0,
            dofs: args.dofs,
        })
    }

    /// The next row `[t, p0, v0, a0, …]` (first `dofs` DoFs), None after the
    /// last tick.
    pub fn next_row(&mut self) -> Option<Vec<f64>> {
        if self.tick > self.ticks {
            return None;
        }
        let tick = self.tick;
        self.tick += 1;
        let phase = tick % u64::from(SLOW_DIVIDER);
        if phase == 0 && tick > 0 {
            self.generator.step();
        }
        let s = self.generator.sample(phase as f64 * TICK_PERIOD_S);
        let mut row = Vec::with_capacity(1 + 3 * self.dofs);
        row.push(tick as f64 * TICK_PERIOD_S);
        for d in s.iter().take(self.dofs) {
            row.extend([d.position, d.velocity, d.acceleration]);
        }
        Some(row)
    }
}

/// Run the command.
pub fn run(args: &TrajectoryArgs) -> Result<()> {
    use crate::io::{input_error, read_text, OutputFile};
    let text = read_text(&args.input)?;
    let parsed =
        parse(&text).map_err(|e| input_error(format!("{}: {e:#}", args.input.display())))?;
    let mut replay = Replay::new(&parsed, args).map_err(input_error)?;
    match replay.event {
        PlanEvent::Rejected(e) => {
            log::warn!("plan rejected: {e}; the initial state is brought to rest within the limits")
        }
        PlanEvent::Stretched { factor } => {
            log::info!("plan stretched by {factor:.6} to meet the limits")
        }
        _ => log::info!("plan applied ({} constraints)", parsed.constraints.len()),
    }
    let mut out = OutputFile::create(&args.output)?;
    let mut header = String::from("t_s");
    for d in 0..args.dofs {
        header.push_str(&format!(",p{d},v{d},a{d}"));
    }
    writeln!(out, "{header}")?;
    let mut rows = 0u64;
    let mut line = String::new();
    while let Some(row) = replay.next_row() {
        line.clear();
        for (i, v) in row.iter().enumerate() {
            if i > 0 {
                line.push(',');
            }
            line.push_str(&format!("{v:.12}"));
        }
        writeln!(out, "{line}")?;
        rows += 1;
    }
    out.commit()?;
    log::info!("wrote {rows} samples to {}", args.output.display());
    Ok(())
}
