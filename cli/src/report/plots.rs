//! SVG plots of a run (plotters, SVG backend).
//!
//! Every plot has its legend below the plotting area (never over the
//! data), and shows only signals that act: f_a only at the ticks where
//! g_a > 0 (the blend applies it), the forest follower's own output for
//! RF/WRF runs instead of the blend's f_a, the trust plot only for a
//! scenario with vision, the hand-over plot only when cues arrived. The
//! timing histogram counts every tick when the kernel process kept a
//! histogram of all of them ([`Timing::AllTicks`]), else the recorded ticks.

use plotters::prelude::*;
use std::path::Path;
use tandem_kernel::FollowerKind;
use tandem_sim::inproc::Record;
use tandem_sim::scenario::Scenario;

/// A named series; a non-finite y is a gap in the line.
pub type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

/// The tick execution times the timing histogram is drawn from.
#[derive(Debug, Clone, Copy)]
pub enum Timing<'a> {
    /// Every tick's execution time: `(ns, count)` buckets (the kernel
    /// process's histogram, [`crate::session::record::KernelLine::End`]).
    AllTicks(&'a [(u64, u64)]),
    /// Only the recorded ticks (in-process runs, or a kernel record
    /// without a histogram).
    Recorded,
}

fn err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

fn bounds(series: &[Series<'_>]) -> (f64, f64, f64, f64) {
    let mut x0 = f64::INFINITY;
    let mut x1 = f64::NEG_INFINITY;
    let mut y0 = f64::INFINITY;
    let mut y1 = f64::NEG_INFINITY;
    for (_, _, pts) in series {
        for &(x, y) in pts {
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    if !x0.is_finite() {
        return (0.0, 1.0, -1.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.08).max(1e-6);
    (x0, x1, y0 - pad, y1 + pad)
}

/// The runs of finite points of a series (a non-finite y splits it).
fn segments(pts: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut cur = Vec::new();
    for &(x, y) in pts {
        if x.is_finite() && y.is_finite() {
            cur.push((x, y));
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

const WIDTH: u32 = 900;
const CHART_HEIGHT: u32 = 340;
const LEGEND_COLUMNS: usize = 3;
const LEGEND_ROW: u32 = 22;

/// Draw the legend entries in `area` (below the chart), three per row.
pub(crate) fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[(&str, RGBColor)],
) -> anyhow::Result<()> {
    let col_w = (WIDTH as i32 - 80) / LEGEND_COLUMNS as i32;
    for (i, (name, color)) in entries.iter().enumerate() {
        let x = 70 + (i % LEGEND_COLUMNS) as i32 * col_w;
        let y = 6 + (i / LEGEND_COLUMNS) as i32 * LEGEND_ROW as i32;
        area.draw(&PathElement::new(
            vec![(x, y + 7), (x + 22, y + 7)],
            color.stroke_width(3),
        ))
        .map_err(err)?;
        area.draw(&Text::new(
            name.to_string(),
            (x + 30, y),
            ("sans-serif", 14).into_font(),
        ))
        .map_err(err)?;
    }
    Ok(())
}

/// A line chart of several series against time, the legend below it.
pub fn lines(path: &Path, title: &str, y_label: &str, series: &[Series<'_>]) -> anyhow::Result<()> {
    let rows = series.len().div_ceil(LEGEND_COLUMNS) as u32;
    let height = CHART_HEIGHT + rows * LEGEND_ROW + 10;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (top, bottom) = root.split_vertically(CHART_HEIGHT);
        let (x0, x1, y0, y1) = bounds(series);
        let mut chart = ChartBuilder::on(&top)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(y_label)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        for (_, color, pts) in series {
            for seg in segments(pts) {
                chart
                    .draw_series(LineSeries::new(seg, color.stroke_width(2)))
                    .map_err(err)?;
            }
        }
        let entries: Vec<(&str, RGBColor)> = series.iter().map(|s| (s.0, s.1)).collect();
        legend(&bottom, &entries)?;
        root.present().map_err(err)?;
    }
    crate::io::write_atomic(path, svg.as_bytes())
}

/// A histogram of tick execution times, µs, from `(ns, count)` buckets.
pub fn timing(path: &Path, buckets: &[(u64, u64)], title: &str) -> anyhow::Result<()> {
    let total: u64 = buckets.iter().map(|b| b.1).sum();
    let max_ns = buckets.iter().map(|b| b.0).max().unwrap_or(0);
    // The x range: up to the worst tick, so that the tail is visible.
    let hi = (max_ns as f64 * 1e-3).max(1.0);
    let bins = 80usize;
    let w = hi / bins as f64;
    let mut counts = vec![0u64; bins + 1];
    for &(ns, n) in buckets {
        let b = ((ns as f64 * 1e-3 / w) as usize).min(bins);
        counts[b] += n;
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 340)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let ymax = counts.iter().copied().max().unwrap_or(1).max(1);
        // A log count axis: the rare slow ticks stay visible next to the bulk.
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{title}: {total} ticks, worst {:.1} µs",
                    max_ns as f64 * 1e-3
                ),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..hi + w, (0.5f64..ymax as f64 * 2.0).log_scale())
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("tick execution time [µs]")
            .y_desc("ticks (log)")
            .y_label_formatter(&|v| format!("{v:.0}"))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(
                counts
                    .iter()
                    .enumerate()
                    .filter(|(_, c)| **c > 0)
                    .map(|(i, c)| {
                        let x = i as f64 * w;
                        // From 0.5 so that a bin of one tick has a visible bar.
                        Rectangle::new([(x, 0.5), (x + w * 0.9, *c as f64)], BLUE.mix(0.6).filled())
                    }),
            )
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    crate::io::write_atomic(path, svg.as_bytes())
}

/// The plots of one scenario's run into `dir`; returns the names written
/// (`NAME` for `dir/NAME.svg`), in report order. A run with fewer than two
/// records gets no plot at all.
pub fn all(
    dir: &Path,
    scenario: &Scenario,
    records: &[Record],
    timing_from: Timing<'_>,
) -> anyhow::Result<Vec<String>> {
    let mut written = Vec::new();
    if records.len() < 2 {
        return Ok(written);
    }
    let pick = |f: &dyn Fn(&Record) -> f64| records.iter().map(|r| (r.t, f(r))).collect::<Vec<_>>();
    let acts = |f: &dyn Fn(&Record) -> bool| records.iter().any(f);
    let svg = |name: &str| dir.join(format!("{name}.svg"));

    // Positions.
    let des = |i: usize| {
        pick(&|r| {
            if r.telemetry.target >= 0 || r.telemetry.autonomy_gain > 0.0 {
                r.telemetry.x_des[i]
            } else {
                f64::NAN
            }
        })
    };
    let mut pos: Vec<Series<'_>> = vec![
        ("x true", RGBColor(200, 30, 30), pick(&|r| r.pose[0])),
        ("y true", RGBColor(30, 30, 200), pick(&|r| r.pose[1])),
        (
            "x intent (partner)",
            RGBColor(230, 150, 150),
            pick(&|r| r.intended[0]),
        ),
        (
            "y intent (partner)",
            RGBColor(150, 150, 230),
            pick(&|r| r.intended[1]),
        ),
    ];
    if acts(&|r| r.telemetry.target >= 0 || r.telemetry.autonomy_gain > 0.0) {
        pos.push(("x_d (plan)", RGBColor(120, 0, 0), des(0)));
        pos.push(("y_d (plan)", RGBColor(0, 0, 120), des(1)));
    }
    lines(
        &svg("positions"),
        "positions, partner's intent and targets",
        "m",
        &pos,
    )?;
    written.push("positions".into());

    // Forces: f_a only where the blend applies it (g_a > 0), never for the
    // forest followers (they do not use it).
    let forest = matches!(
        scenario.kernel.follower,
        FollowerKind::Rf | FollowerKind::Wrf
    );
    let mut forces: Vec<Series<'_>> = vec![
        (
            "f_h x (kernel)",
            RGBColor(200, 30, 30),
            pick(&|r| r.telemetry.human_force[0]),
        ),
        (
            "f_h y (kernel)",
            RGBColor(230, 130, 30),
            pick(&|r| r.telemetry.human_force[1]),
        ),
        (
            "f_h x (true)",
            RGBColor(120, 60, 60),
            pick(&|r| r.human_force[0]),
        ),
        (
            "f_h y (true)",
            RGBColor(120, 100, 60),
            pick(&|r| r.human_force[1]),
        ),
    ];
    let applied = |i: usize| {
        pick(&|r| {
            if r.telemetry.autonomy_gain > 0.0 {
                r.telemetry.autonomous_force[i]
            } else {
                f64::NAN
            }
        })
    };
    if !forest && acts(&|r| r.telemetry.autonomy_gain > 0.0) {
        forces.push(("f_a x (where g_a > 0)", RGBColor(30, 30, 200), applied(0)));
        forces.push(("f_a y (where g_a > 0)", RGBColor(30, 150, 200), applied(1)));
    }
    lines(&svg("forces"), "human and robot forces", "N", &forces)?;
    written.push("forces".into());

    if forest {
        let name = match scenario.kernel.follower {
            FollowerKind::Rf => "RF",
            _ => "WRF",
        };
        lines(
            &svg("follower"),
            &format!("{name} follower: commanded velocity"),
            "m/s",
            &[
                (
                    "vx_cmd",
                    RGBColor(200, 30, 30),
                    pick(&|r| r.telemetry.v_cmd[0]),
                ),
                (
                    "vy_cmd",
                    RGBColor(30, 30, 200),
                    pick(&|r| r.telemetry.v_cmd[1]),
                ),
            ],
        )?;
        written.push("follower".into());
    }

    if scenario.vision.is_some() {
        let mut trust: Vec<Series<'_>> = vec![
            (
                "trust T",
                RGBColor(200, 30, 30),
                pick(&|r| r.telemetry.trust),
            ),
            (
                "gate open (1)",
                RGBColor(30, 30, 200),
                pick(&|r| f64::from(r.telemetry.gate_open)),
            ),
        ];
        if scenario.kernel.trust_gating {
            trust.push((
                "follower gain",
                RGBColor(30, 150, 30),
                pick(&|r| r.telemetry.follow_gain),
            ));
        }
        lines(
            &svg("trust"),
            "trust T, gate and follower gain",
            "T, gate, gain",
            &trust,
        )?;
        written.push("trust".into());
    }

    let mut modes: Vec<Series<'_>> = vec![
        (
            "state (0 init … 3 active, 4 hold, 5 fault)",
            RGBColor(200, 30, 30),
            pick(&|r| f64::from(r.telemetry.state)),
        ),
        (
            "mode (0 passive, 1 guided, 2 proactive)",
            RGBColor(30, 30, 200),
            pick(&|r| f64::from(r.telemetry.mode)),
        ),
    ];
    if acts(&|r| r.telemetry.target >= 0) {
        modes.push((
            "target index (−1 none)",
            RGBColor(30, 150, 30),
            pick(&|r| f64::from(r.telemetry.target)),
        ));
    }
    if acts(&|r| r.telemetry.autonomy_gain > 0.0) {
        modes.push((
            "autonomy gain g_a",
            RGBColor(150, 100, 0),
            pick(&|r| r.telemetry.autonomy_gain),
        ));
    }
    lines(&svg("modes"), "kernel state and mode", "code", &modes)?;
    written.push("modes".into());

    if let Some(chain) = scenario.robot().ok().and_then(|r| r.chain) {
        arm(&svg("arm"), &chain, records)?;
        written.push("arm".into());
    }

    let (buckets, title) = match timing_from {
        Timing::AllTicks(b) if !b.is_empty() => (b.to_vec(), "tick execution time, every tick"),
        _ => {
            let mut b: Vec<(u64, u64)> = records
                .iter()
                .map(|r| (u64::from(r.telemetry.exec_ns), 1))
                .collect();
            b.sort_unstable();
            (b, "tick execution time, recorded ticks only")
        }
    };
    if buckets.iter().any(|b| b.0 > 0) {
        timing(&svg("timing"), &buckets, title)?;
        written.push("timing".into());
    }

    if records.iter().any(|r| r.telemetry.handover_level != 0) {
        handover(&svg("handover"), records)?;
        written.push("handover".into());
    }

    if let Some(task) = &scenario.task {
        if records.iter().any(|r| r.telemetry.winner_id != u32::MAX) {
            contention(dir, task, records)?;
            written.push("activations".into());
            written.push("intention".into());
        }
    }
    Ok(written)
}

/// A serial arm's run (`[robot]`): the manipulability w of the commanded
/// joints with the damping threshold w₀, the largest joint speed as a
/// fraction of its limit between consecutive records, and the tilt of the
/// commanded tool axis from its first direction (rad) — the arm metrics of
/// `tandem_sim::scenario::arm` over time.
pub fn arm(
    path: &Path,
    chain: &tandem_sim::robot::ArmChain,
    records: &[Record],
) -> anyhow::Result<()> {
    let n = chain.joints();
    let limits = chain.limits();
    let q = |r: &Record| {
        r.telemetry
            .q_cmd
            .iter()
            .take(n)
            .copied()
            .collect::<Vec<f64>>()
    };
    let w0 = chain.damping_threshold();
    let mut manip = Vec::new();
    let mut speed = Vec::new();
    let mut tilt = Vec::new();
    let mut axis0: Option<[f64; 3]> = None;
    for (i, r) in records.iter().enumerate() {
        let qi = q(r);
        manip.push((r.t, chain.manipulability(&qi)));
        let ratio = match i.checked_sub(1).and_then(|j| records.get(j)) {
            Some(p) => {
                let dt = r.telemetry.tick.saturating_sub(p.telemetry.tick) as f64
                    * tandem_kernel::TICK_PERIOD_S;
                let qp = q(p);
                if dt > 0.0 {
                    qi.iter()
                        .zip(qp.iter())
                        .zip(limits.iter())
                        .map(|((a, b), l)| (a - b).abs() / (dt * l.velocity_max))
                        .fold(0.0, f64::max)
                } else {
                    f64::NAN
                }
            }
            None => f64::NAN,
        };
        speed.push((r.t, ratio));
        let angle = chain.forward_jacobian(&qi).map_or(f64::NAN, |(pose, _)| {
            let z = [
                pose.rotation[(0, 2)],
                pose.rotation[(1, 2)],
                pose.rotation[(2, 2)],
            ];
            let z0 = *axis0.get_or_insert(z);
            (z[0] * z0[0] + z[1] * z0[1] + z[2] * z0[2])
                .clamp(-1.0, 1.0)
                .acos()
        });
        tilt.push((r.t, angle));
    }
    let threshold: Vec<(f64, f64)> = records.iter().map(|r| (r.t, w0)).collect();
    lines(
        path,
        "arm: manipulability of the commanded joints, joint speed, tilt",
        "w, speed / limit, rad",
        &[
            ("manipulability w", RGBColor(200, 30, 30), manip),
            ("damping threshold w₀", RGBColor(230, 150, 150), threshold),
            (
                "largest joint speed / its limit",
                RGBColor(30, 30, 200),
                speed,
            ),
            ("tilt of the tool axis (rad)", RGBColor(30, 150, 30), tilt),
        ],
    )
}

/// Seed 003 Fig. 4: every behaviour's activation μ_i and human score s_h(i)
/// over time, named by its working-memory node (written for `[task]` runs
/// in which a behaviour won).
pub fn contention(
    dir: &Path,
    task: &tandem_sim::scenario::task::TaskSection,
    records: &[Record],
) -> anyhow::Result<()> {
    const PALETTE: [RGBColor; 8] = [
        RGBColor(200, 30, 30),
        RGBColor(30, 30, 200),
        RGBColor(30, 150, 30),
        RGBColor(200, 120, 0),
        RGBColor(150, 0, 150),
        RGBColor(0, 150, 150),
        RGBColor(100, 100, 100),
        RGBColor(120, 60, 0),
    ];
    let wm = task.memory()?;
    let set = wm.behaviour_set();
    let names: Vec<String> = set
        .behaviours
        .iter()
        .take(usize::from(set.count))
        .map(|b| {
            wm.nodes()
                .get(b.id as usize)
                .map_or_else(|| format!("#{}", b.id), |n| n.name.clone())
        })
        .collect();
    let series = |f: &dyn Fn(&tandem_hal::msg::Telemetry, usize) -> f64| -> Vec<Series<'_>> {
        names
            .iter()
            .enumerate()
            .map(|(k, n)| {
                (
                    n.as_str(),
                    PALETTE[k % PALETTE.len()],
                    records.iter().map(|r| (r.t, f(&r.telemetry, k))).collect(),
                )
            })
            .collect()
    };
    lines(
        &dir.join("activations.svg"),
        "behaviour activations μ_i = t_i + m_h h_i + m_a a_i (the winner has the highest)",
        "μ",
        &series(&|t, k| t.activations.get(k).copied().unwrap_or(f64::NAN)),
    )?;
    lines(
        &dir.join("intention.svg"),
        "human score s_h(i) of each behaviour (LSTM, sequence rule)",
        "s_h",
        &series(&|t, k| t.human_scores.get(k).copied().unwrap_or(f64::NAN)),
    )
}

/// The hand-over trust over time (seed 001): τ, the level, the decision and
/// the episode state (written only when the run had hand-over cues).
pub fn handover(path: &Path, records: &[Record]) -> anyhow::Result<()> {
    let pick = |f: &dyn Fn(&Record) -> f64| records.iter().map(|r| (r.t, f(r))).collect::<Vec<_>>();
    lines(
        path,
        "hand-over trust",
        "τ / code",
        &[
            (
                "τ = z·B(s')",
                RGBColor(200, 30, 30),
                pick(&|r| r.telemetry.handover_tau),
            ),
            (
                "level (1 too low … 5 very high)",
                RGBColor(30, 30, 200),
                pick(&|r| f64::from(r.telemetry.handover_level)),
            ),
            (
                "decision (1 grab, 2 recede)",
                RGBColor(30, 150, 30),
                pick(&|r| f64::from(r.telemetry.handover_decision)),
            ),
            (
                "episode state s0–s5",
                RGBColor(150, 100, 0),
                pick(&|r| f64::from(r.telemetry.handover_state)),
            ),
        ],
    )
}

/// The assisting planner's plan in the table plane (`tandem assist-plan
/// --svg`): the workspace bounds, the obstacles (grey) and their clearance
/// (light), the waypoints P_j (eq. 15–17), the shortened RRT-Connect path's
/// via-points and the sampled minimum-jerk trajectory; the title gives the
/// trees' size.
pub fn assist_plan(
    path: &Path,
    ws: &tandem_sim::assist_plan::Workspace,
    waypoints: &[[f64; 2]],
    plan: &tandem_sim::assist_plan::AssistPlan,
    stats: &tandem_sim::assist_plan::PlanStats,
    planning_ms: f64,
) -> anyhow::Result<()> {
    let title = format!(
        "RRT-Connect: {} tree vertices, {} collision checks, {} repairs, {} skipped, {:.1} ms",
        stats.tree_vertices,
        stats.tree_checks,
        stats.repairs,
        stats.skipped.len(),
        planning_ms
    );
    draw_assist(path, ws, waypoints, plan, &title, &[])
}

/// An extra line of an assist plot: legend, colour, width, points.
type AssistLine<'a> = (&'a str, RGBColor, u32, Vec<(f64, f64)>);

fn draw_assist(
    path: &Path,
    ws: &tandem_sim::assist_plan::Workspace,
    waypoints: &[[f64; 2]],
    plan: &tandem_sim::assist_plan::AssistPlan,
    title: &str,
    extra: &[AssistLine<'_>],
) -> anyhow::Result<()> {
    use tandem_sim::assist_plan::Obstacle;
    let (w, h) = (ws.max[0] - ws.min[0], ws.max[1] - ws.min[1]);
    let px_per_m = (f64::from(WIDTH) - 90.0) / w;
    let chart_h = ((h * px_per_m) as u32 + 80).clamp(200, 1200);
    let mut entries = vec![
        ("obstacle (clearance light)", RGBColor(120, 120, 120)),
        ("waypoints P_j", RGBColor(200, 30, 30)),
        ("shortened path (via-points)", RGBColor(30, 30, 200)),
        ("minimum-jerk trajectory", RGBColor(30, 150, 30)),
    ];
    entries.extend(
        extra
            .iter()
            .filter(|e| !e.0.is_empty())
            .map(|(l, c, _, _)| (*l, *c)),
    );
    let rows = entries.len().div_ceil(LEGEND_COLUMNS) as u32;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, chart_h + rows * LEGEND_ROW + 10))
            .into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (top, bottom) = root.split_vertically(chart_h);
        let mut chart = ChartBuilder::on(&top)
            .caption(title, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(ws.min[0]..ws.max[0], ws.min[1]..ws.max[1])
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        let c = ws.clearance;
        for o in &ws.obstacles {
            match *o {
                Obstacle::Box { min, max } => {
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(min[0] - c, min[1] - c), (max[0] + c, max[1] + c)],
                            RGBColor(225, 225, 225).filled(),
                        )))
                        .map_err(err)?;
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(min[0], min[1]), (max[0], max[1])],
                            RGBColor(120, 120, 120).filled(),
                        )))
                        .map_err(err)?;
                }
                Obstacle::Circle { centre, radius } => {
                    let disc = |r: f64, color: RGBColor| {
                        let pts: Vec<(f64, f64)> = (0..=64)
                            .map(|k| {
                                let a = f64::from(k) / 64.0 * std::f64::consts::TAU;
                                (centre[0] + r * a.cos(), centre[1] + r * a.sin())
                            })
                            .collect();
                        Polygon::new(pts, color.filled())
                    };
                    chart
                        .draw_series([
                            disc(radius + c, RGBColor(225, 225, 225)),
                            disc(radius, RGBColor(120, 120, 120)),
                        ])
                        .map_err(err)?;
                }
            }
        }
        for (_, color, width, pts) in extra {
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(*width)))
                .map_err(err)?;
        }
        let traj: Vec<(f64, f64)> = plan.trajectory.iter().map(|p| (p[0], p[1])).collect();
        chart
            .draw_series(LineSeries::new(traj, entries[3].1.stroke_width(2)))
            .map_err(err)?;
        let via: Vec<(f64, f64)> = plan.points.iter().map(|p| (p[0], p[1])).collect();
        chart
            .draw_series(LineSeries::new(via.clone(), entries[2].1.stroke_width(1)))
            .map_err(err)?;
        chart
            .draw_series(
                via.iter()
                    .map(|&p| Circle::new(p, 3, entries[2].1.filled())),
            )
            .map_err(err)?;
        chart
            .draw_series(
                waypoints
                    .iter()
                    .map(|p| Cross::new((p[0], p[1]), 6, entries[1].1.stroke_width(2))),
            )
            .map_err(err)?;
        legend(&bottom, &entries)?;
        root.present().map_err(err)?;
    }
    crate::io::write_atomic(path, svg.as_bytes())
}

/// `assist.svg` of an `[assist]` run: the workspace, the partner's
/// waypoints integrated from the vision summaries (eq. 15–17), the applied
/// plan whose trees were largest (its via-points and sampled minimum-jerk
/// trajectory), the other applied plans' trajectories (light) and the
/// object's true path; the title gives the plan counts and the shown plan's
/// tree sizes. `None` when no plan was applied.
pub fn assist_run(
    dir: &Path,
    ws: &tandem_sim::assist_plan::Workspace,
    log: &tandem_sim::scenario::assist::AssistLog,
    records: &[Record],
) -> anyhow::Result<Option<String>> {
    let Some(shown) = log
        .applied
        .iter()
        .max_by_key(|a| (a.stats.tree_vertices, a.points.len()))
    else {
        return Ok(None);
    };
    let title = format!(
        "{} plans applied, {} late, {} failed; shown (t = {:.2} s): {} tree vertices, {} checks, {:.1} ms",
        log.applied.len(),
        log.late,
        log.failed,
        shown.requested,
        shown.stats.tree_vertices,
        shown.stats.tree_checks,
        shown.planning_ms
    );
    let mut extra: Vec<AssistLine<'_>> = vec![(
        "object (true)",
        RGBColor(0, 0, 0),
        1,
        records.iter().map(|r| (r.pose[0], r.pose[1])).collect(),
    )];
    for a in log.applied.iter().filter(|a| !std::ptr::eq(*a, shown)) {
        // One legend entry for all of them.
        let label = if extra.len() == 1 {
            "other plans' trajectories"
        } else {
            ""
        };
        extra.push((
            label,
            RGBColor(170, 220, 170),
            1,
            a.trajectory.iter().map(|p| (p[0], p[1])).collect(),
        ));
    }
    let file = "assist.svg";
    let plan = tandem_sim::assist_plan::AssistPlan {
        points: shown.points.clone(),
        constraints: Vec::new(),
        trajectory: shown.trajectory.clone(),
    };
    draw_assist(&dir.join(file), ws, &log.waypoints, &plan, &title, &extra)?;
    Ok(Some(file.to_string()))
}
