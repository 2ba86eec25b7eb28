//! The telemetry CSV of a run.

use std::io::Write;
use tandem_hal::msg::{KernelState, Mode};
use tandem_kernel::Reason;
use tandem_sim::inproc::Record;

/// The columns, in order, with their meaning (also printed by `tandem run --help`).
pub const COLUMNS: &[(&str, &str)] = &[
    ("t", "simulated time, s"),
    (
        "state",
        "kernel state (init, taring, ready, active, hold, fault)",
    ),
    ("reason", "reason of the latest transition"),
    ("mode", "interaction mode (passive, guided, proactive)"),
    (
        "fh_x",
        "processed human force F_x seen by the kernel, N (world frame)",
    ),
    ("fh_y", "processed human force F_y, N"),
    ("fh_z", "processed human force F_z, N"),
    ("fa_x", "autonomous force f_a x, N"),
    ("fa_y", "autonomous force f_a y, N"),
    ("x_cmd", "commanded x, m"),
    ("y_cmd", "commanded y, m"),
    ("z_cmd", "commanded z, m"),
    ("vx_cmd", "commanded x velocity, m/s"),
    ("vy_cmd", "commanded y velocity, m/s"),
    ("x_des", "plan x_d, m"),
    ("y_des", "plan y_d, m"),
    ("x_true", "true object x (plant), m"),
    ("y_true", "true object y (plant), m"),
    ("fh_true_x", "true human force x (plant), N"),
    ("fh_true_y", "true human force y (plant), N"),
    ("autonomy_gain", "g_a"),
    ("follow_gain", "follower gain of the trust gate"),
    ("trust", "robot-trusting-human value T"),
    ("trust_wd", "direction weight w_d"),
    ("gate_open", "1 when the trust gate is open"),
    ("target", "index of the active target, -1 for none"),
    (
        "handover_level",
        "hand-over trust level code: 0 none, 1 too-low, 2 very-low, 3 low, 4 high, 5 very-high",
    ),
    (
        "handover_decision",
        "hand-over decision code: 0 none, 1 grab, 2 recede",
    ),
    ("safety_flags", "safety-layer flag bits"),
    ("exec_ns", "execution time of the tick, ns"),
    (
        "handover_tau",
        "hand-over trust τ = z·B(s') of the latest cues",
    ),
    ("handover_state", "hand-over episode state index (s0–s5)"),
];

/// Write the records as CSV.
pub fn write(path: &std::path::Path, records: &[Record]) -> anyhow::Result<()> {
    let mut w = crate::io::OutputFile::create(path)?;
    let header: Vec<&str> = COLUMNS.iter().map(|c| c.0).collect();
    writeln!(w, "{}", header.join(","))?;
    for r in records {
        let t = &r.telemetry;
        writeln!(
            w,
            "{:.4},{},{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.4},{:.4},{:.4},{:.4},{:.5},{},{},{},{},{},{},{},{:.4},{}",
            r.t,
            KernelState::from_code(t.state).map(|s| s.name()).unwrap_or("?"),
            Reason::from_code(t.last_reason).map(|s| s.name()).unwrap_or("?"),
            Mode::from_code(t.mode).map(|s| s.name()).unwrap_or("?"),
            t.human_force[0],
            t.human_force[1],
            t.human_force[2],
            t.autonomous_force[0],
            t.autonomous_force[1],
            t.x_cmd[0],
            t.x_cmd[1],
            t.x_cmd[2],
            t.v_cmd[0],
            t.v_cmd[1],
            t.x_des[0],
            t.x_des[1],
            r.pose[0],
            r.pose[1],
            r.human_force[0],
            r.human_force[1],
            t.autonomy_gain,
            t.follow_gain,
            t.trust,
            t.trust_wd,
            t.gate_open,
            t.target,
            t.handover_level,
            t.handover_decision,
            t.safety_flags,
            t.exec_ns,
            t.handover_tau,
            t.handover_state,
        )?;
    }
    w.commit()
}

/// The column documentation as text (for `--help`).
pub fn columns_help() -> String {
    COLUMNS
        .iter()
        .map(|(n, d)| format!("  {n:<18} {d}"))
        .collect::<Vec<_>>()
        .join("\n")
}
