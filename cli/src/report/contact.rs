//! The plots of a joint turn (a `[contact]` scenario, seed 002 Fig. 7):
//!
//! - `contact-cues.svg`: the force cues (both hands' normal forces, the
//!   partner's torque) with the thresholds, and the estimated intention as
//!   shaded segments (ready, rotate counter-clockwise, rotate clockwise;
//!   unshaded: unclear);
//! - `contact-states.svg`: the planned state sequence as carried out — the
//!   object's angle (in the planner's steps) and each hand's contact index
//!   over time, with the object's rotation from the kernel's object-task
//!   x_d;
//! - `contact-hands.svg`: the object's outline and contact points, each
//!   contact change's hand path as the kernel's object-task x_d drew it (in
//!   the object frame), and its constraints (partial: circles, full:
//!   squares).

use super::plots::{legend, lines, Series};
use plotters::prelude::*;
use std::path::Path;
use tandem_contact::constraints::{hand_dof, DOF_ROTATION};
use tandem_contact::interaction::{Direction, Intention};
use tandem_contact::planner::{Action, Hand};
use tandem_kernel::trajectory::DofConstraint;
use tandem_sim::inproc::Record;
use tandem_sim::scenario::contact::{apply, ContactTrace};

const WIDTH: u32 = 900;

fn err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

/// Write the turn's plots under `dir`; returns their stems.
pub fn plots(dir: &Path, c: &ContactTrace, records: &[Record]) -> anyhow::Result<Vec<String>> {
    if c.samples.len() < 2 {
        return Ok(Vec::new());
    }
    cues(&dir.join("contact-cues.svg"), c)?;
    states(&dir.join("contact-states.svg"), c, records)?;
    hands(&dir.join("contact-hands.svg"), c, records)?;
    Ok(vec![
        "contact-cues".into(),
        "contact-states".into(),
        "contact-hands".into(),
    ])
}

fn intention_color(i: Intention) -> Option<RGBColor> {
    match i {
        Intention::None => None,
        Intention::Ready => Some(RGBColor(215, 240, 215)),
        Intention::Rotate(Direction::Ccw) => Some(RGBColor(210, 225, 250)),
        Intention::Rotate(Direction::Cw) => Some(RGBColor(250, 225, 200)),
    }
}

fn cues(path: &Path, c: &ContactTrace) -> anyhow::Result<()> {
    let s = &c.samples;
    let pick = |f: &dyn Fn(&tandem_contact::turn::TurnSample) -> f64| {
        s.iter().map(|x| (x.t, f(x))).collect::<Vec<_>>()
    };
    let (t0, t1) = (s[0].t, s[s.len() - 1].t.max(s[0].t + 1e-3));
    let flat = |v: f64| vec![(t0, v), (t1, v)];
    let k = &c.cues;
    let series: Vec<Series<'_>> = vec![
        (
            "right hand normal [N]",
            RGBColor(200, 30, 30),
            pick(&|x| x.wrench.right_normal),
        ),
        (
            "left hand normal [N]",
            RGBColor(30, 30, 200),
            pick(&|x| x.wrench.left_normal),
        ),
        (
            "partner torque [N·m]",
            RGBColor(20, 140, 20),
            pick(&|x| x.wrench.torque),
        ),
        (
            "load threshold",
            RGBColor(120, 120, 120),
            flat(k.load_threshold),
        ),
        (
            "unload threshold",
            RGBColor(170, 170, 170),
            flat(k.unload_threshold),
        ),
        (
            "± torque threshold",
            RGBColor(90, 160, 90),
            flat(k.torque_threshold),
        ),
        ("", RGBColor(90, 160, 90), flat(-k.torque_threshold)),
    ];
    let mut y0 = f64::INFINITY;
    let mut y1 = f64::NEG_INFINITY;
    for (_, _, pts) in &series {
        for &(_, y) in pts {
            if y.is_finite() {
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    let pad = ((y1 - y0) * 0.08).max(1e-3);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let legend_rows = 4u32;
    let height = 340 + legend_rows * 22 + 10;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (top, bottom) = root.split_vertically(340);
        let mut chart = ChartBuilder::on(&top)
            .caption(
                "force cues, thresholds and the estimated intention (shaded)",
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc("N, N·m")
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        // intention segments
        let mut i = 0;
        while i < s.len() {
            let it = s[i].intention;
            let mut j = i;
            while j + 1 < s.len() && s[j + 1].intention == it {
                j += 1;
            }
            if let Some(col) = intention_color(it) {
                let end = s.get(j + 1).map_or(s[j].t, |x| x.t);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(s[i].t, y0), (end, y1)],
                        col.filled(),
                    )))
                    .map_err(err)?;
            }
            i = j + 1;
        }
        for (_, color, pts) in &series {
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
                .map_err(err)?;
        }
        let entries: Vec<(&str, RGBColor)> = series
            .iter()
            .filter(|x| !x.0.is_empty())
            .map(|x| (x.0, x.1))
            .chain([
                ("intention: ready", RGBColor(150, 210, 150)),
                ("intention: rotate ccw", RGBColor(140, 170, 240)),
                ("intention: rotate cw", RGBColor(240, 170, 110)),
            ])
            .collect();
        legend(&bottom, &entries)?;
        root.present().map_err(err)?;
    }
    crate::io::write_atomic(path, svg.as_bytes())
}

fn states(path: &Path, c: &ContactTrace, records: &[Record]) -> anyhow::Result<()> {
    let t_end = c.samples.last().map_or(c.t0, |s| s.t);
    let mut state = c.start;
    let mut angle = vec![(c.t0, state.angle as f64)];
    let mut right = vec![(c.t0, state.right as f64)];
    let mut left = vec![(c.t0, state.left as f64)];
    for (e, ..) in &c.actions {
        let next = apply(state, e.action);
        // the new state holds from the action's end
        angle.push((e.end, state.angle as f64));
        angle.push((e.end, next.angle as f64));
        right.push((e.end, state.right as f64));
        right.push((e.end, next.right as f64));
        left.push((e.end, state.left as f64));
        left.push((e.end, next.left as f64));
        state = next;
    }
    for v in [&mut angle, &mut right, &mut left] {
        let last = v.last().map_or(0.0, |x| x.1);
        v.push((t_end, last));
    }
    let step = c.planner.step_rad();
    let kernel: Vec<(f64, f64)> = records
        .iter()
        .filter(|r| r.t >= c.t0)
        .map(|r| {
            (
                r.t,
                (c.origin[DOF_ROTATION] + r.telemetry.object_x_des[DOF_ROTATION]) / step,
            )
        })
        .collect();
    lines(
        path,
        "planned state sequence: object angle (steps) and contact indices",
        "angle step / contact index",
        &[
            ("object angle (state)", RGBColor(20, 140, 20), angle),
            ("object angle (kernel x_d)", RGBColor(120, 200, 120), kernel),
            ("right hand contact", RGBColor(200, 30, 30), right),
            ("left hand contact", RGBColor(30, 30, 200), left),
        ],
    )
}

fn hands(path: &Path, c: &ContactTrace, records: &[Record]) -> anyhow::Result<()> {
    let obj = c.planner.object();
    let mut outline = obj.outline.clone();
    if let Some(first) = outline.first().copied() {
        outline.push(first);
    }
    let mut x0 = f64::INFINITY;
    let mut x1 = f64::NEG_INFINITY;
    let mut y0 = f64::INFINITY;
    let mut y1 = f64::NEG_INFINITY;
    let mut grow = |p: [f64; 2]| {
        if p[0].is_finite() && p[1].is_finite() {
            x0 = x0.min(p[0]);
            x1 = x1.max(p[0]);
            y0 = y0.min(p[1]);
            y1 = y1.max(p[1]);
        }
    };
    // the moving hand's path per contact change, from the kernel's x_d
    let mut paths: Vec<(Hand, Vec<(f64, f64)>)> = Vec::new();
    let mut partial = Vec::new();
    let mut full = Vec::new();
    for (e, _, ac) in &c.actions {
        let Action::ChangeContact { hand, .. } = e.action else {
            continue;
        };
        let d = hand_dof(hand);
        let pts: Vec<(f64, f64)> = records
            .iter()
            .filter(|r| r.t >= e.start && r.t <= e.end)
            .map(|r| {
                (
                    c.origin[d] + r.telemetry.object_x_des[d],
                    c.origin[d + 1] + r.telemetry.object_x_des[d + 1],
                )
            })
            .collect();
        for p in &pts {
            grow([p.0, p.1]);
        }
        paths.push((hand, pts));
        for k in ac.plan.constraints() {
            match (k.dofs[d], k.dofs[d + 1]) {
                (DofConstraint::Full(u), DofConstraint::Full(z)) => {
                    full.push((u.position, z.position))
                }
                (
                    DofConstraint::Partial { position: u },
                    DofConstraint::Partial { position: z },
                ) => partial.push((u, z)),
                _ => {}
            }
        }
    }
    for p in &outline {
        grow(*p);
    }
    let span = (x1 - x0).max(y1 - y0).max(1e-3) * 0.55;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 690)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (top, bottom) = root.split_vertically(620);
        let mut chart = ChartBuilder::on(&top)
            .caption(
                "hand paths of the contact changes (kernel x_d, object frame) and their constraints",
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(cx - span * 1.3..cx + span * 1.3, cy - span..cy + span)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("u [m]")
            .y_desc("z [m]")
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                outline.iter().map(|p| (p[0], p[1])),
                BLACK.stroke_width(2),
            ))
            .map_err(err)?;
        chart
            .draw_series(
                obj.contacts
                    .iter()
                    .map(|k| Cross::new((k.point[0], k.point[1]), 5, RGBColor(90, 90, 90))),
            )
            .map_err(err)?;
        for (hand, pts) in &paths {
            let col = match hand {
                Hand::Right => RGBColor(200, 30, 30),
                Hand::Left => RGBColor(30, 30, 200),
            };
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), col.stroke_width(2)))
                .map_err(err)?;
        }
        chart
            .draw_series(
                partial
                    .iter()
                    .map(|p| Circle::new(*p, 4, RGBColor(20, 140, 20).stroke_width(2))),
            )
            .map_err(err)?;
        let h = span * 0.012;
        chart
            .draw_series(full.iter().map(|p| {
                Rectangle::new(
                    [(p.0 - h, p.1 - h), (p.0 + h, p.1 + h)],
                    RGBColor(140, 20, 140).filled(),
                )
            }))
            .map_err(err)?;
        legend(
            &bottom,
            &[
                ("object outline", BLACK),
                ("contact points (×)", RGBColor(90, 90, 90)),
                ("right hand path", RGBColor(200, 30, 30)),
                ("left hand path", RGBColor(30, 30, 200)),
                ("partial constraints (○)", RGBColor(20, 140, 20)),
                ("full constraints (■)", RGBColor(140, 20, 140)),
            ],
        )?;
        root.present().map_err(err)?;
    }
    crate::io::write_atomic(path, svg.as_bytes())
}
