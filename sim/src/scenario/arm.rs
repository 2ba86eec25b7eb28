//! Metrics of a serial arm's run (design §13): read off the kernel's
//! commanded joints in each record's telemetry (`q_cmd`, on the kernel's own
//! tick clock) with the arm's chain evaluated on the host — so they are the
//! same in process and as processes.

use crate::inproc::Record;
use crate::robot::ArmChain;
use std::collections::BTreeMap;
use tandem_hal::msg::KernelState;

/// The arm metrics and what they measure.
pub const ARM_METRICS: &[(&str, &str)] = &[
    (
        "min_manipulability",
        "smallest manipulability w = √det(J Jᵀ) of the commanded joints while active",
    ),
    (
        "damped_time",
        "time the commanded joints spent below the differential IK's damping threshold w₀ while active, s",
    ),
    (
        "max_joint_speed_ratio",
        "largest |Δq_i| / (Δt · v_max,i) between consecutive records while active (1 = at the joint's speed limit)",
    ),
    (
        "min_joint_margin",
        "smallest distance of a commanded joint to its position limit while active, rad",
    ),
    (
        "max_tilt",
        "largest angle between the commanded tool axis (flange z) and its direction at the first active record, rad",
    ),
    (
        "final_tilt",
        "that angle at the last active record, rad",
    ),
];

fn joints(r: &Record, n: usize) -> Vec<f64> {
    r.telemetry.q_cmd.iter().take(n).copied().collect()
}

/// The metrics of [`ARM_METRICS`] over `records` (every record's `q_cmd`).
pub fn metrics(chain: &ArmChain, records: &[Record]) -> BTreeMap<String, f64> {
    let n = chain.joints();
    let limits = chain.limits();
    let w0 = chain.damping_threshold();
    let active: Vec<&Record> = records
        .iter()
        .filter(|r| r.telemetry.state == KernelState::Active as u8)
        .collect();
    let mut min_w = f64::INFINITY;
    let mut damped = 0.0;
    let mut speed: f64 = 0.0;
    let mut margin = f64::INFINITY;
    let mut tilt: f64 = 0.0;
    let mut last_tilt: f64 = 0.0;
    let mut axis0: Option<[f64; 3]> = None;
    let mut prev: Option<(u64, Vec<f64>)> = None;
    for r in &active {
        let q = joints(r, n);
        let w = chain.manipulability(&q);
        min_w = min_w.min(w);
        if let Some((t0, q0)) = &prev {
            let dt = r.telemetry.tick.saturating_sub(*t0) as f64 * tandem_kernel::TICK_PERIOD_S;
            if dt > 0.0 {
                if w < w0 {
                    damped += dt;
                }
                for ((a, b), l) in q.iter().zip(q0.iter()).zip(limits.iter()) {
                    speed = speed.max((a - b).abs() / (dt * l.velocity_max));
                }
            }
        }
        for (qi, l) in q.iter().zip(limits.iter()) {
            margin = margin.min((qi - l.position_min).min(l.position_max - qi));
        }
        if let Some((pose, _)) = chain.forward_jacobian(&q) {
            let z = [
                pose.rotation[(0, 2)],
                pose.rotation[(1, 2)],
                pose.rotation[(2, 2)],
            ];
            let z0 = *axis0.get_or_insert(z);
            let c = (z[0] * z0[0] + z[1] * z0[1] + z[2] * z0[2]).clamp(-1.0, 1.0);
            last_tilt = c.acos();
            tilt = tilt.max(last_tilt);
        }
        prev = Some((r.telemetry.tick, q));
    }
    let mut m = BTreeMap::new();
    if active.is_empty() {
        return m;
    }
    m.insert("min_manipulability".into(), min_w);
    m.insert("damped_time".into(), damped);
    m.insert("max_joint_speed_ratio".into(), speed);
    m.insert("min_joint_margin".into(), margin);
    m.insert("max_tilt".into(), tilt);
    m.insert("final_tilt".into(), last_tilt);
    m
}
