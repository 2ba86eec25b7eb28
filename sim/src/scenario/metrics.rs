//! Metrics computed from a run's records, and criteria checks.
//!
//! Every metric is read off the record of what the kernel saw and did, on
//! the kernel's own clock: a record's `t` is its tick × 1 ms, its state and
//! signals are the kernel's telemetry, and the plant's truth paired with it
//! is the state after the SYNC the kernel had sent (paired by SYNC count in
//! a multi-process run, never by host time). No metric reads a time gap
//! between records: the partner's motion is his intended velocity in each
//! record, not a difference of poses. A host stall therefore cannot turn
//! into a stop; it shows as the kernel's late and missed ticks
//! (`late_ticks`, `missed_ticks`).

use super::{Criterion, Scenario};
use crate::inproc::Record;
use std::collections::BTreeMap;
use tandem_hal::msg::KernelState;

/// Known metrics and what they measure.
pub const METRICS: &[(&str, &str)] = &[
    (
        "max_displacement",
        "largest xy distance of the object from its start, m",
    ),
    (
        "final_displacement",
        "xy distance of the object from its start at the end, m",
    ),
    ("peak_force", "largest |f_h| seen by the kernel, N"),
    (
        "mean_force",
        "mean |f_h| seen by the kernel while active, N",
    ),
    ("effort", "impulse of the true human force, ∫|f_h| dt, N·s"),
    (
        "execution_time",
        "time between the first and last instant the object moves faster than 1 cm/s, s",
    ),
    (
        "lag_rms",
        "RMS xy distance between the partner's intended pose and the object while active, m",
    ),
    ("fault", "1 when the run ended in Fault, else 0"),
    ("active_fraction", "fraction of the run spent in Active"),
    ("trust_max", "largest trust value T"),
    (
        "gate_open_fraction",
        "fraction of the run with the trust gate open",
    ),
    (
        "gate_open_delay",
        "time from the partner's first motion to the first gate opening, s (∞ if never)",
    ),
    ("max_exec_us", "worst tick execution time, µs"),
    ("gate_openings", "number of times the trust gate opened"),
    (
        "trust_zero_after_stop",
        "longest time from a stop of the partner's motion until T = 0, s (∞ if it never dropped)",
    ),
    (
        "final_target_error",
        "xy distance of the object at the end from the last target of the last plan, m",
    ),
    (
        "late_ticks",
        "ticks the kernel started late (host stalls; 0 in one process)",
    ),
    (
        "missed_ticks",
        "1 ms slots the kernel skipped (host stalls, never caught up; 0 in one process)",
    ),
];

/// The metric names, comma-separated.
pub fn names() -> String {
    METRICS.iter().map(|m| m.0).collect::<Vec<_>>().join(", ")
}

fn norm2(a: f64, b: f64) -> f64 {
    (a * a + b * b).sqrt()
}

/// Compute every metric; `goal` is the last target of the scenario's plans.
pub fn compute(records: &[Record], dt: f64, goal: Option<[f64; 2]>) -> BTreeMap<String, f64> {
    let mut m = BTreeMap::new();
    let Some(first) = records.first() else {
        return m;
    };
    let start = first.pose;
    let mut max_disp: f64 = 0.0;
    let (mut peak, mut fsum, mut nact, mut effort, mut lag2) = (0.0f64, 0.0, 0usize, 0.0, 0.0);
    let (mut t_first_move, mut t_last_move) = (None, None);
    let (mut trust_max, mut gate_n, mut max_exec) = (0.0f64, 0usize, 0u32);
    let mut t_intent_move = None;
    let mut t_gate = None;
    for r in records {
        let t = &r.telemetry;
        max_disp = max_disp.max(norm2(r.pose[0] - start[0], r.pose[1] - start[1]));
        let f =
            (t.human_force[0].powi(2) + t.human_force[1].powi(2) + t.human_force[2].powi(2)).sqrt();
        peak = peak.max(f);
        effort += (r.human_force[0].powi(2) + r.human_force[1].powi(2) + r.human_force[2].powi(2))
            .sqrt()
            * dt;
        if t.state == KernelState::Active as u8 {
            nact += 1;
            fsum += f;
            lag2 += (r.intended[0] - r.pose[0]).powi(2) + (r.intended[1] - r.pose[1]).powi(2);
        }
        if norm2(r.velocity[0], r.velocity[1]) > 0.01 {
            t_first_move.get_or_insert(r.t);
            t_last_move = Some(r.t);
        }
        if t_intent_move.is_none() && norm2(r.intended_velocity[0], r.intended_velocity[1]) > 0.01 {
            t_intent_move = Some(r.t);
        }
        if t.gate_open != 0 && t_gate.is_none() {
            t_gate = Some(r.t);
        }
        trust_max = trust_max.max(t.trust);
        gate_n += usize::from(t.gate_open != 0);
        max_exec = max_exec.max(t.exec_ns);
    }
    let last = records.last().unwrap_or(first);
    let n = records.len() as f64;
    // Gate openings and trust after stops of the partner.
    let mut openings = 0u32;
    let mut worst_drop: f64 = 0.0;
    let mut stop_at: Option<f64> = None;
    // The partner moves when his intended speed in the plane exceeds 1 cm/s
    // (read off each record, so that uneven record spacing cannot fake a stop).
    let moving = |i: usize| {
        records
            .get(i)
            .is_some_and(|r| norm2(r.intended_velocity[0], r.intended_velocity[1]) > 0.01)
    };
    for i in 1..records.len() {
        let (a, b) = (&records[i - 1], &records[i]);
        if a.telemetry.gate_open == 0 && b.telemetry.gate_open != 0 {
            openings += 1;
        }
        if moving(i - 1) && !moving(i) {
            stop_at = Some(b.t);
        }
        if let Some(t0) = stop_at {
            if b.telemetry.trust == 0.0 {
                worst_drop = worst_drop.max(b.t - t0);
                stop_at = None;
            }
        }
    }
    if stop_at.is_some() {
        worst_drop = f64::INFINITY;
    }
    m.insert("gate_openings".into(), f64::from(openings));
    m.insert("trust_zero_after_stop".into(), worst_drop);
    m.insert(
        "final_target_error".into(),
        goal.map(|g| norm2(last.pose[0] - g[0], last.pose[1] - g[1]))
            .unwrap_or(f64::NAN),
    );
    m.insert("max_displacement".into(), max_disp);
    m.insert(
        "final_displacement".into(),
        norm2(last.pose[0] - start[0], last.pose[1] - start[1]),
    );
    m.insert("peak_force".into(), peak);
    m.insert(
        "mean_force".into(),
        if nact > 0 { fsum / nact as f64 } else { 0.0 },
    );
    m.insert("effort".into(), effort);
    m.insert(
        "execution_time".into(),
        match (t_first_move, t_last_move) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        },
    );
    m.insert(
        "lag_rms".into(),
        if nact > 0 {
            (lag2 / nact as f64).sqrt()
        } else {
            0.0
        },
    );
    m.insert(
        "fault".into(),
        f64::from(u8::from(last.telemetry.state == KernelState::Fault as u8)),
    );
    m.insert("active_fraction".into(), nact as f64 / n);
    m.insert("trust_max".into(), trust_max);
    m.insert("gate_open_fraction".into(), gate_n as f64 / n);
    m.insert(
        "gate_open_delay".into(),
        match (t_intent_move, t_gate) {
            (Some(a), Some(b)) => b - a,
            _ => f64::INFINITY,
        },
    );
    m.insert("max_exec_us".into(), f64::from(max_exec) * 1e-3);
    m.insert("late_ticks".into(), f64::from(last.telemetry.late_ticks));
    m.insert(
        "missed_ticks".into(),
        f64::from(last.telemetry.missed_ticks),
    );
    m
}

/// The outcome of one criterion.
#[derive(Debug, Clone)]
pub struct Verdict {
    /// The criterion.
    pub criterion: Criterion,
    /// The metric's value.
    pub value: f64,
    /// Whether it passed.
    pub pass: bool,
}

/// Check a scenario's criteria against its metrics.
pub fn judge(s: &Scenario, metrics: &BTreeMap<String, f64>) -> Vec<Verdict> {
    s.criteria
        .iter()
        .map(|c| {
            let value = metrics.get(&c.metric).copied().unwrap_or(f64::NAN);
            let pass = value.is_finite() || value == f64::INFINITY && c.max.is_none();
            let pass =
                pass && c.min.is_none_or(|lo| value >= lo) && c.max.is_none_or(|hi| value <= hi);
            Verdict {
                criterion: c.clone(),
                value,
                pass,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_hal::msg::Telemetry;

    /// The partner moves along y at 0.1 m/s until `t_stop`, then stands;
    /// the kernel's trust is 0.5 while he moves and drops to 0 `lag` s after
    /// he stops. Records every 5 ms.
    fn run(t_stop: f64, lag: f64, stutter: bool) -> Vec<Record> {
        (0..400)
            .map(|k| {
                let t = k as f64 * 0.005;
                let moving = t < t_stop;
                let y = 0.1 * t.min(t_stop);
                // A busy machine can pair two kernel records with the same
                // plant line: the intended pose repeats (and then jumps).
                let y_rec = if stutter && moving && k % 7 == 3 {
                    0.1 * (t - 0.005)
                } else {
                    y
                };
                Record {
                    t,
                    telemetry: Telemetry {
                        trust: if t < t_stop + lag { 0.5 } else { 0.0 },
                        ..Telemetry::default()
                    },
                    pose: [0.0, y, 0.0, 0.0],
                    velocity: [0.0; 4],
                    human_force: [0.0; 4],
                    intended: [0.0, y_rec, 0.0, 0.0],
                    intended_velocity: [0.0, if moving { 0.1 } else { 0.0 }, 0.0, 0.0],
                }
            })
            .collect()
    }

    #[test]
    fn trust_zero_after_stop_is_the_lag_from_the_partners_stop() {
        let m = compute(&run(1.0, 0.15, false), 0.005, None);
        let d = m["trust_zero_after_stop"];
        assert!((d - 0.15).abs() < 0.006, "{d}");
    }

    #[test]
    fn repeated_plant_samples_do_not_fake_a_stop() {
        // Differencing the intended pose would see a stop at each repeat and
        // report the time from the first one (≈ 1 s earlier) to T = 0.
        let m = compute(&run(1.0, 0.15, true), 0.005, None);
        let d = m["trust_zero_after_stop"];
        assert!((d - 0.15).abs() < 0.006, "{d}");
    }

    #[test]
    fn a_host_stall_is_counted_and_is_not_a_stop() {
        // The kernel misses 14 slots at t = 0.5 s (a host stall): its tick
        // count, and so the records' time, skips nothing; the telemetry
        // counts the missed slots. The partner keeps moving throughout.
        let mut r = run(1.0, 0.15, false);
        for rec in r.iter_mut().filter(|x| x.t >= 0.5) {
            rec.telemetry.missed_ticks = 14;
            rec.telemetry.late_ticks = 1;
        }
        let m = compute(&r, 0.005, None);
        assert!((m["trust_zero_after_stop"] - 0.15).abs() < 0.006);
        assert_eq!(m["missed_ticks"], 14.0);
        assert_eq!(m["late_ticks"], 1.0);
    }

    #[test]
    fn a_trust_that_never_drops_is_infinite() {
        let m = compute(&run(1.0, 10.0, false), 0.005, None);
        assert!(m["trust_zero_after_stop"].is_infinite());
    }
}
