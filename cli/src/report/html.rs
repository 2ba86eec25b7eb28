//! `index.html`: one section per scenario with its criteria, metrics (each
//! with its unit; "—" where a metric does not apply), transitions and
//! counters as tables, the failure (the child's log preformatted) and the
//! plots that were written.

use std::collections::BTreeMap;
use std::fmt::Write;
use tandem_sim::scenario::metrics::Verdict;
use tandem_sim::scenario::Scenario;

/// What the report needs of one scenario's run.
pub struct ScenarioReport<'a> {
    /// The scenario.
    pub scenario: &'a Scenario,
    /// Its metrics.
    pub metrics: &'a BTreeMap<String, f64>,
    /// Its criteria verdicts.
    pub verdicts: &'a [Verdict],
    /// State transitions as text lines (`t = … s  from -> to  (reason)…`).
    pub transitions: &'a [String],
    /// A failure that ended the run early, if any (may hold log lines).
    pub error: Option<String>,
    /// How the run ran: the bus and each process's exit status (empty for
    /// an in-process run).
    pub processes: &'a [String],
    /// Counters `(part, counter, value)` ([`counter_rows`]).
    pub counters: Vec<(String, String, String)>,
    /// The plots written under `NAME/` (file stems), in order.
    pub plots: &'a [String],
    /// The working memory at the end of a `[task]` run, as HTML
    /// (`tandem_sim::task::WorkingMemory::to_html`).
    pub memory: Option<String>,
    /// Sample camera frames under `NAME/` (a scenario from pixels: the
    /// vision node's PNGs with the tracked points and flow arrows).
    pub frames: Vec<String>,
}

/// Escape text for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The unit of a metric (of [`tandem_sim::scenario::metrics::METRICS`], or a
/// hand-over phase metric `handover_….LABEL`): an SI unit, `1` for a plain
/// number, or what the number is (`count`, `flag`, `code`; the meaning
/// column says which codes). Empty for a metric this table does not know.
pub fn unit(metric: &str) -> &'static str {
    match metric.split('.').next().unwrap_or(metric) {
        "max_displacement" | "final_displacement" | "lag_rms" | "final_target_error" => "m",
        "peak_force" | "mean_force" => "N",
        "effort" => "N·s",
        "execution_time" | "gate_open_delay" | "trust_zero_after_stop" => "s",
        "max_exec_us" => "µs",
        "fault" => "flag",
        "active_fraction" | "gate_open_fraction" => "fraction",
        "trust_max" | "handover_tau" => "1",
        "gate_openings" => "count",
        "late_ticks" | "missed_ticks" => "ticks",
        "handover_level" | "handover_decision" => "code",
        "handover_state" => "state",
        "contact_final_rotation_deg"
        | "contact_goal_error_deg"
        | "contact_max_rotation_deg"
        | "contact_min_rotation_deg" => "deg",
        "contact_max_regrasp_torque" => "N·m",
        "contact_supporting_hand_moves" | "contact_moves_before_cue" => "records",
        "contact_rotations_before_load"
        | "contact_actions"
        | "contact_plans_applied"
        | "contact_plan_rejects"
        | "contact_plans_made" => "count",
        "assist_min_clearance" | "assist_goal_error" => "m",
        "assist_max_planning_ms" => "ms",
        "min_manipulability" | "max_joint_speed_ratio" => "1",
        "damped_time" => "s",
        "min_joint_margin" | "max_tilt" | "final_tilt" => "rad",
        "assist_plans_requested"
        | "assist_plans_applied"
        | "assist_plans_late"
        | "assist_plans_failed"
        | "assist_tree_vertices" => "count",
        _ => "",
    }
}

/// A metric's value: 4 decimals; "—" where it does not apply (NaN) and
/// "— (never)" for an infinite time (the event never happened).
pub fn value(v: f64) -> String {
    if v.is_nan() {
        "—".into()
    } else if v.is_infinite() {
        "— (never)".into()
    } else {
        format!("{v:.4}")
    }
}

/// Rows `(part, counter, value)` of the kernel's counters (the JSON object
/// of its end line: one member per part, nested objects flattened with `.`).
pub fn counter_rows(counters: &serde_json::Value) -> Vec<(String, String, String)> {
    fn flat(part: &str, key: &str, v: &serde_json::Value, out: &mut Vec<(String, String, String)>) {
        use serde_json::Value as V;
        match v {
            V::Object(m) => {
                for (k, x) in m {
                    // A time stamp, not a counter.
                    if k == "last_accepted" {
                        continue;
                    }
                    let k = if key.is_empty() {
                        k.clone()
                    } else {
                        format!("{key}.{k}")
                    };
                    flat(part, &k, x, out);
                }
            }
            // Per-reason counts: the total, and the list when any is non-zero.
            V::Array(a) => {
                let total: u64 = a.iter().filter_map(V::as_u64).sum();
                let text = if total == 0 {
                    "0".to_owned()
                } else {
                    let items: Vec<String> = a.iter().map(|x| x.to_string()).collect();
                    format!("{total} ({})", items.join(", "))
                };
                out.push((part.into(), key.into(), text));
            }
            V::Null => out.push((part.into(), key.into(), "—".into())),
            V::String(s) => out.push((part.into(), key.into(), s.clone())),
            x => out.push((part.into(), key.into(), x.to_string())),
        }
    }
    let mut out = Vec::new();
    if let serde_json::Value::Object(m) = counters {
        for (part, v) in m {
            flat(part, "", v, &mut out);
        }
    }
    out
}

/// A transition line split into (time, from, to, reason and detail); `None`
/// for a line of another form.
fn transition(line: &str) -> Option<(String, String, String, String)> {
    let rest = line.strip_prefix("t =")?;
    let (t, rest) = rest.split_once(" s  ")?;
    let (from, rest) = rest.split_once(" -> ")?;
    let (to, reason) = match rest.split_once("  (") {
        Some((to, r)) => (to, r),
        None => (rest, ""),
    };
    let reason = match reason.split_once(')') {
        Some((r, detail)) => format!("{r}{detail}"),
        None => reason.to_owned(),
    };
    Some((
        t.trim().to_owned(),
        from.trim().to_owned(),
        to.trim().to_owned(),
        reason,
    ))
}

fn bound(v: &Verdict) -> String {
    match (v.criterion.min, v.criterion.max) {
        (Some(a), Some(b)) if a == b => format!("= {a}"),
        (Some(a), Some(b)) => format!("[{a}, {b}]"),
        (Some(a), None) => format!("≥ {a}"),
        (None, Some(b)) => format!("≤ {b}"),
        (None, None) => String::new(),
    }
}

/// Render the index page.
pub fn render(title: &str, runs: &[ScenarioReport<'_>]) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>{}</title><style>\
         body{{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}}\
         table{{border-collapse:collapse;margin:0.5em 0}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:left;vertical-align:top}}\
         td.num{{text-align:right;font-variant-numeric:tabular-nums}}\
         .pass{{color:#070;font-weight:bold}}.fail{{color:#b00;font-weight:bold}}img{{max-width:100%;border:1px solid #eee}}\
         pre{{white-space:pre-wrap;overflow-wrap:anywhere;background:#f6f6f6;padding:0.6em;border:1px solid #ddd}}\
         .counters{{display:flex;flex-wrap:wrap;gap:0 1.5em;align-items:flex-start}}\
         pre.fail{{font-weight:normal;color:#600;background:#fff3f3;border-color:#e0b0b0}}\
         .wm-on>b{{color:#070}}.wm-off>b{{color:#b00}}.wm-done>b{{color:#888}}.wm-pre-ok{{color:#070}}.wm-pre-no{{color:#b00}}\
         </style></head><body><h1>{}</h1>",
        esc(title),
        esc(title)
    );
    h.push_str("<h2>Summary</h2><table><tr><th>scenario</th><th>paper</th><th>criteria</th><th>result</th></tr>");
    for r in runs {
        let ok = r.error.is_none() && r.verdicts.iter().all(|v| v.pass);
        let passed = r.verdicts.iter().filter(|v| v.pass).count();
        let _ = write!(
            h,
            "<tr><td><a href=\"#{n}\">{n}</a></td><td>{p}</td><td>{passed}/{total}</td><td class=\"{c}\">{t}</td></tr>",
            n = esc(&r.scenario.name),
            p = esc(&r.scenario.paper),
            total = r.verdicts.len(),
            c = if ok { "pass" } else { "fail" },
            t = if ok { "PASS" } else { "FAIL" }
        );
    }
    h.push_str("</table>");
    for r in runs {
        let n = esc(&r.scenario.name);
        let _ = write!(
            h,
            "<h2 id=\"{n}\">{n}</h2><p>{}</p>",
            esc(&r.scenario.description)
        );
        if let Some(e) = &r.error {
            let _ = write!(
                h,
                "<p class=\"fail\">run failed:</p><pre class=\"fail\">{}</pre>",
                esc(e)
            );
        }
        h.push_str("<h3>Criteria</h3><table><tr><th>metric</th><th>value</th><th>bound</th><th>unit</th><th>meaning</th><th></th></tr>");
        for v in r.verdicts {
            let _ = write!(
                h,
                "<tr><td>{}</td><td class=\"num\">{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"{}\">{}</td></tr>",
                esc(&v.criterion.metric),
                value(v.value),
                esc(&bound(v)),
                esc(unit(&v.criterion.metric)),
                esc(&v.criterion.description),
                if v.pass { "pass" } else { "fail" },
                if v.pass { "pass" } else { "FAIL" }
            );
        }
        h.push_str("</table>");
        if !r.metrics.is_empty() {
            h.push_str(
                "<h3>Metrics</h3><table><tr><th>metric</th><th>value</th><th>unit</th></tr>",
            );
            for (k, v) in r.metrics {
                let _ = write!(
                    h,
                    "<tr><td>{}</td><td class=\"num\">{}</td><td>{}</td></tr>",
                    esc(k),
                    value(*v),
                    esc(unit(k))
                );
            }
            h.push_str("</table>");
        }
        let mut other = Vec::new();
        let rows: Vec<_> = r
            .transitions
            .iter()
            .filter_map(|t| {
                let p = transition(t);
                if p.is_none() {
                    other.push(t.as_str());
                }
                p
            })
            .collect();
        if !rows.is_empty() {
            h.push_str("<h3>Transitions</h3><table><tr><th>t [s]</th><th>from</th><th>to</th><th>reason</th></tr>");
            for (t, from, to, reason) in rows {
                let _ = write!(
                    h,
                    "<tr><td class=\"num\">{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                    esc(&t),
                    esc(&from),
                    esc(&to),
                    esc(&reason)
                );
            }
            h.push_str("</table>");
        }
        if !r.processes.is_empty() {
            h.push_str("<h3>Processes</h3><table><tr><th>process</th><th>ended with</th></tr>");
            for p in r.processes {
                let (name, status) = p.split_once(": ").unwrap_or((p, ""));
                let _ = write!(h, "<tr><td>{}</td><td>{}</td></tr>", esc(name), esc(status));
            }
            h.push_str("</table>");
        }
        // Lines of another form (the kernel's summary): without the raw
        // counter text when the counters table below has them.
        let notes: Vec<&str> = other
            .iter()
            .map(|l| match l.split_once("; joint bus: ") {
                Some((head, _)) if !r.counters.is_empty() => head,
                _ => l,
            })
            .collect();
        if !notes.is_empty() {
            h.push_str("<ul>");
            for l in notes {
                let _ = write!(h, "<li>{}</li>", esc(l));
            }
            h.push_str("</ul>");
        }
        if !r.counters.is_empty() {
            // One small table per part, side by side.
            h.push_str("<h3>Counters</h3><div class=\"counters\">");
            let mut part: Option<&str> = None;
            for (p, k, v) in &r.counters {
                if part != Some(p.as_str()) {
                    if part.is_some() {
                        h.push_str("</table>");
                    }
                    let _ = write!(h, "<table><tr><th colspan=\"2\">{}</th></tr>", esc(p));
                    part = Some(p);
                }
                let _ = write!(
                    h,
                    "<tr><td>{}</td><td class=\"num\">{}</td></tr>",
                    esc(k),
                    esc(v)
                );
            }
            h.push_str("</table></div>");
        }
        if let Some(m) = &r.memory {
            h.push_str(
                "<h3>Working memory at the end</h3><p><small>green: enabled · grey: done · \
                 red: disabled; a precondition in green holds, in red it does not (seed 003 Fig. 8)</small></p>",
            );
            h.push_str(m);
        }
        if !r.plots.is_empty() {
            h.push_str("<h3>Plots</h3>");
        }
        for plot in r.plots {
            let p = esc(plot);
            let _ = write!(h, "<h4>{p}</h4><img src=\"{n}/{p}.svg\" alt=\"{p}\">");
        }
        if !r.frames.is_empty() {
            h.push_str(
                "<h3>Camera frames</h3><p><small>rendered frames as the OpenCV node tracked them \
                 (seed 000 Fig. 6): kept points with their Lucas–Kanade flow, inliers green, \
                 outliers red, arrows 5× the displacement since the previous frame</small></p><div>",
            );
            for f in &r.frames {
                let f = esc(f);
                let _ = write!(
                    h,
                    "<figure style=\"display:inline-block;margin:4px\"><img src=\"{n}/{f}\" alt=\"{f}\" style=\"width:320px\"><figcaption><small>{f}</small></figcaption></figure>"
                );
            }
            h.push_str("</div>");
        }
        let _ = write!(h, "<p><a href=\"{n}/telemetry.csv\">telemetry.csv</a>");
        if !r.processes.is_empty() {
            let _ = write!(h, " · logs: <a href=\"{n}/logs/\">{n}/logs/</a>");
        }
        h.push_str("</p>");
    }
    h.push_str("</body></html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_metric_has_a_unit() {
        for (m, _) in tandem_sim::scenario::metrics::METRICS {
            assert!(!unit(m).is_empty(), "{m} has no unit");
        }
        for (m, _) in tandem_sim::scenario::assist::ASSIST_METRICS {
            assert!(!unit(m).is_empty(), "{m} has no unit");
        }
        for (m, _) in tandem_sim::scenario::arm::ARM_METRICS {
            assert!(!unit(m).is_empty(), "{m} has no unit");
        }
        assert_eq!(unit("handover_level.give"), "code");
    }

    #[test]
    fn transitions_split_into_columns() {
        let t = transition("t =   1.234 s  active -> fault  (feedback-timeout); joint bus: x");
        assert_eq!(
            t,
            Some((
                "1.234".into(),
                "active".into(),
                "fault".into(),
                "feedback-timeout; joint bus: x".into()
            ))
        );
        assert_eq!(transition("kernel: 5 ticks"), None);
        assert_eq!(value(f64::NAN), "—");
        assert_eq!(value(f64::INFINITY), "— (never)");
    }
}
