//! `tandem run [SCENARIO…]`: run scenarios and write a report.
//!
//! Each scenario (a TOML file, see `scenarios/README.md`) runs the kernel
//! against the simulated plant — for now kernel, plant and partner in one
//! process, joined by [`crate::inproc`] — and its telemetry, plots and
//! criteria go into the report folder (`index.html` at the top). The exit
//! code is non-zero when a criterion fails or a run fails; the report is
//! written in every case.

use crate::report;
use crate::scenario::metrics::Verdict;
use crate::scenario::run::Outcome;
use crate::scenario::Scenario;
use clap::Args;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The default scenario (used when `tandem run` gets no file).
pub const DEFAULT_SCENARIO: &str = include_str!("../../scenarios/co-carry-lateral.toml");

/// Options of `tandem run`.
#[derive(Debug, Args)]
#[command(after_long_help = concat!(
    "Telemetry CSV columns (REPORT/NAME/telemetry.csv):\n",
    "  see `tandem run --help-columns`"
))]
pub struct RunArgs {
    /// Scenario files (TOML). Without any, the default lateral co-carry.
    pub scenarios: Vec<PathBuf>,
    /// Report folder.
    #[arg(long, default_value = "reports/latest")]
    pub report: PathBuf,
    /// Shorten every scenario to at most this many seconds (for quick checks).
    #[arg(long)]
    pub max_seconds: Option<f64>,
    /// Print the telemetry CSV columns and exit.
    #[arg(long)]
    pub help_columns: bool,
}

struct Done {
    scenario: Scenario,
    outcome: Result<Outcome, String>,
}

/// Run scenarios and write the report; returns whether every criterion passed.
pub fn run_scenarios(
    scenarios: &[Scenario],
    dir: &std::path::Path,
    quiet: bool,
) -> anyhow::Result<bool> {
    std::fs::create_dir_all(dir)?;
    let mut done: Vec<Done> = Vec::new();
    let mut order_lines = Vec::new();
    let mut all_ok = true;
    for base in scenarios {
        let mut by_variant: BTreeMap<String, BTreeMap<String, f64>> = BTreeMap::new();
        for (variant, s) in base.expand() {
            if !quiet {
                use std::io::Write;
                print!("{:<36} ", s.name);
                let _ = std::io::stdout().flush();
            }
            let outcome = crate::scenario::run::run(&s, |_| {
                if !quiet {
                    use std::io::Write;
                    print!(".");
                    let _ = std::io::stdout().flush();
                }
            });
            let outcome = match outcome {
                Ok(o) => {
                    let sub = dir.join(&s.name);
                    std::fs::create_dir_all(&sub)?;
                    report::csv::write(&sub.join("telemetry.csv"), &o.records)?;
                    report::plots::all(&sub, &o.records)?;
                    let ok = o.verdicts.iter().all(|v| v.pass);
                    all_ok &= ok;
                    if !quiet {
                        println!(" {}", if ok { "pass" } else { "FAIL" });
                        for v in &o.verdicts {
                            println!(
                                "    {:<4} {:<20} = {:>10.4}  {}",
                                if v.pass { "ok" } else { "FAIL" },
                                v.criterion.metric,
                                v.value,
                                bound(v)
                            );
                        }
                    }
                    if let Some(vn) = &variant {
                        by_variant.insert(vn.clone(), o.metrics.clone());
                    }
                    Ok(o)
                }
                Err(e) => {
                    all_ok = false;
                    if !quiet {
                        println!(" run failed: {e:#}");
                    }
                    Err(format!("{e:#}"))
                }
            };
            done.push(Done {
                scenario: s,
                outcome,
            });
        }
        for o in &base.orderings {
            let vals: Vec<f64> = o
                .ascending
                .iter()
                .map(|v| {
                    by_variant
                        .get(v)
                        .and_then(|m| m.get(&o.metric))
                        .copied()
                        .unwrap_or(f64::NAN)
                })
                .collect();
            let ok = vals.windows(2).all(|w| w[0] < w[1]) && vals.iter().all(|v| v.is_finite());
            all_ok &= ok;
            let line = format!(
                "{}: {} ascending {}: {} — {}",
                base.name,
                o.metric,
                o.ascending.join(" < "),
                vals.iter()
                    .map(|v| format!("{v:.3}"))
                    .collect::<Vec<_>>()
                    .join(" < "),
                if ok { "pass" } else { "FAIL" }
            );
            if !quiet {
                println!("  ordering {line}");
            }
            order_lines.push(line);
        }
    }
    let reports: Vec<report::html::ScenarioReport<'_>> = done
        .iter()
        .map(|d| match &d.outcome {
            Ok(o) => report::html::ScenarioReport {
                scenario: &d.scenario,
                metrics: &o.metrics,
                verdicts: &o.verdicts,
                transitions: &o.transitions,
                error: None,
            },
            Err(e) => report::html::ScenarioReport {
                scenario: &d.scenario,
                metrics: &EMPTY,
                verdicts: &[],
                transitions: &[],
                error: Some(e.clone()),
            },
        })
        .collect();
    let mut html = report::html::render("tandem run report", &reports);
    if !order_lines.is_empty() {
        let extra: String = order_lines
            .iter()
            .map(|l| format!("<li>{l}</li>"))
            .collect();
        html = html.replacen(
            "<h2>Summary</h2>",
            &format!("<h2>Orderings</h2><ul>{extra}</ul><h2>Summary</h2>"),
            1,
        );
    }
    std::fs::write(dir.join("index.html"), html)?;
    Ok(all_ok)
}

static EMPTY: BTreeMap<String, f64> = BTreeMap::new();

fn bound(v: &Verdict) -> String {
    match (v.criterion.min, v.criterion.max) {
        (Some(a), Some(b)) => format!("in [{a}, {b}]"),
        (Some(a), None) => format!(">= {a}"),
        (None, Some(b)) => format!("<= {b}"),
        (None, None) => String::new(),
    }
}

/// `tandem run`.
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    if args.help_columns {
        println!("{}", report::csv::columns_help());
        return Ok(());
    }
    let mut scenarios = Vec::new();
    if args.scenarios.is_empty() {
        scenarios.push(Scenario::from_toml(DEFAULT_SCENARIO, "default scenario")?);
    }
    for p in &args.scenarios {
        scenarios.push(Scenario::load(p)?);
    }
    if let Some(m) = args.max_seconds {
        for s in scenarios.iter_mut() {
            s.duration = s.duration.min(m);
            s.events.retain(|e| e.at <= s.duration);
        }
    }
    println!(
        "tandem run: {} scenario(s), kernel and plant in one process; report in {}",
        scenarios.len(),
        args.report.display()
    );
    let ok = run_scenarios(&scenarios, &args.report, false)?;
    println!("report: {}", args.report.join("index.html").display());
    if !ok {
        anyhow::bail!("a criterion failed (see the report)");
    }
    Ok(())
}

/// The partner of the default scenario.
pub fn default_human() -> crate::sim::human::HumanParams {
    Scenario::from_toml(DEFAULT_SCENARIO, "default scenario")
        .map(|s| s.human)
        .unwrap_or_default()
}
