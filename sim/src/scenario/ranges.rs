//! Physically plausible ranges of every number a scenario file can hold.
//!
//! [`check`] walks the file's own TOML (the values the user wrote, not the
//! defaults) and refuses any number outside its range, naming the key path
//! (`[plant] object_mass`), the value and the allowed range with its unit.
//! Keys listed in [`RANGES`] have a range of their own; any other number
//! must be finite and within ±[`GENERIC_LIMIT`] (times in ns within
//! [`NS_LIMIT`]), so that no absurd value reaches a process. The kernel's
//! own checks ([`super::check_kernel`]) and [`super::Scenario::validate`]
//! (orderings, times within the duration, …) still run after these.

/// A range: key pattern (`[]` stands for any index), inclusive min and max, unit.
pub type Range = (&'static str, f64, f64, &'static str);

/// Any number without a range of its own: finite, |x| at most this.
pub const GENERIC_LIMIT: f64 = 1e6;
/// Keys in nanoseconds (`…_ns`, and the kernel's vision timeouts): at most this (100 s).
pub const NS_LIMIT: f64 = 1e11;

/// The ranges of the scenario keys (`scenarios/README.md` documents them).
pub const RANGES: &[Range] = &[
    // Top level.
    ("duration", 1e-3, 600.0, "s"),
    ("record_every", 1.0, 1000.0, "ticks"),
    ("seed", 0.0, 9.2e18, ""),
    // [plant]
    ("plant.object_mass", 0.0, 200.0, "kg"),
    ("plant.start[]", -10.0, 10.0, "m (yaw: rad)"),
    ("plant.drive.omega", 1.0, 5000.0, "rad/s"),
    ("plant.drive.zeta", 0.05, 10.0, ""),
    ("plant.drive.max_velocity", 1e-3, 20.0, "m/s"),
    ("plant.drive.max_acceleration", 1e-3, 500.0, "m/s²"),
    ("plant.drive.quick_stop_deceleration", 1e-3, 500.0, "m/s²"),
    ("plant.drive.following_error_limit", 1e-4, 1.0, "m"),
    ("plant.drive.position_limits[]", -100.0, 100.0, "m"),
    ("plant.drive.mass", 0.01, 1000.0, "kg"),
    ("plant.drive.friction", 0.0, 1e4, "N·s/m"),
    ("plant.drive.max_effort", 1.0, 1e5, "N"),
    ("plant.sensor.bias[]", -1000.0, 1000.0, "N (torques: N·m)"),
    ("plant.sensor.force_noise", 0.0, 100.0, "N"),
    ("plant.sensor.torque_noise", 0.0, 10.0, "N·m"),
    // [human]
    ("human.stiffness[]", 0.0, 1e5, "N/m (yaw: N·m/rad)"),
    ("human.damping[]", 0.0, 1e4, "N·s/m (yaw: N·m·s/rad)"),
    ("human.max_force", 0.1, 1000.0, "N"),
    ("human.yield_to_lead", 0.0, 1.0, ""),
    ("human.tremor_amplitude", 0.0, 100.0, "N"),
    ("human.tremor_frequency", 0.0, 100.0, "Hz"),
    ("human.shake.amplitude", 0.0, 1.0, "m"),
    ("human.shake.frequency", 0.0, 50.0, "Hz"),
    ("human.shake.start", 0.0, 600.0, "s"),
    ("human.shake.duration", 0.0, 600.0, "s"),
    ("human.shake.direction", -7.0, 7.0, "rad"),
    ("human.intent.force[]", -1000.0, 1000.0, "N (yaw: N·m)"),
    ("human.intent.start", 0.0, 600.0, "s"),
    ("human.intent.duration", 0.0, 600.0, "s"),
    ("human.intent.waypoints[].t", 0.0, 600.0, "s"),
    (
        "human.intent.waypoints[].pose[]",
        -10.0,
        10.0,
        "m (yaw: rad)",
    ),
    ("human.intent.goals[][]", -10.0, 10.0, "m (yaw: rad)"),
    ("human.intent.move_time", 0.01, 600.0, "s"),
    ("human.intent.dwell", 0.0, 600.0, "s"),
    ("human.intent.tolerance", 1e-4, 1.0, "m"),
    ("human.intent.reach_speed", 1e-4, 10.0, "m/s"),
    // [vision]
    ("vision.rate_hz", 0.1, 1000.0, "Hz"),
    ("vision.truth_timeout", 1e-3, 60.0, "s"),
    ("vision.camera.fx", 1.0, 1e5, "px"),
    ("vision.camera.fy", 1.0, 1e5, "px"),
    ("vision.camera.cx", 0.0, 1e5, "px"),
    ("vision.camera.cy", 0.0, 1e5, "px"),
    ("vision.camera.width", 1.0, 1e5, "px"),
    ("vision.camera.height", 1.0, 1e5, "px"),
    ("vision.camera.position[]", -100.0, 100.0, "m"),
    ("vision.camera.noise_px", 0.0, 1000.0, "px"),
    ("vision.camera.drop_prob", 0.0, 1.0, ""),
    ("vision.camera.outlier_prob", 0.0, 1.0, ""),
    ("vision.camera.outlier_flow_px_s", 0.0, 1e6, "px/s"),
    ("vision.tracker.object_size[]", 1e-3, 10.0, "m"),
    ("vision.tracker.grid[]", 1.0, 1000.0, "points"),
    ("vision.tracker.outlier_k", 0.0, 100.0, ""),
    ("vision.tracker.min_outlier_radius_px_s", 0.0, 1e6, "px/s"),
    ("vision.tracker.moving_threshold_px_s", 0.0, 1e6, "px/s"),
    // [handover]
    ("handover.rate_hz", 1.0, 1000.0, "Hz"),
    ("handover.phases[].at", 0.0, 600.0, "s"),
    ("handover.phases[].force", -10.0, 10.0, "(normalised)"),
    // [[events]]
    ("events[].at", 0.0, 600.0, "s"),
    (
        "events[].plan.targets[].position[]",
        -10.0,
        10.0,
        "m (yaw: rad)",
    ),
    ("events[].plan.targets[].relevance", -1e3, 1e3, ""),
    // [kernel] (the kernel's own checks run afterwards)
    (
        "kernel.admittance.axes[].mass",
        1e-3,
        1000.0,
        "kg (yaw: kg·m²)",
    ),
    (
        "kernel.admittance.axes[].damping.coefficient",
        0.0,
        1e5,
        "N·s/m (yaw: N·m·s/rad)",
    ),
    ("kernel.admittance.axes[].damping.ratio", 0.0, 100.0, ""),
    (
        "kernel.admittance.axes[].stiffness",
        0.0,
        1e6,
        "N/m (yaw: N·m/rad)",
    ),
    ("kernel.admittance.mass[]", 1e-3, 1000.0, "kg (yaw: kg·m²)"),
    (
        "kernel.admittance.damping[]",
        0.0,
        1e5,
        "N·s/m (yaw: N·m·s/rad)",
    ),
    ("kernel.admittance.damping_ratio[]", 0.0, 100.0, ""),
    (
        "kernel.admittance.stiffness[]",
        0.0,
        1e6,
        "N/m (yaw: N·m/rad)",
    ),
    ("kernel.blend.kp[]", 0.0, 1e5, "N/m (yaw: N·m/rad)"),
    ("kernel.blend.kd[]", 0.0, 1e4, "N·s/m (yaw: N·m·s/rad)"),
    ("kernel.blend.guidance_force", 0.0, 1000.0, "N"),
    ("kernel.blend.max_autonomous_force", 0.0, 1000.0, "N"),
    ("kernel.blend.ramp.rate", 0.0, 1000.0, "1/s"),
    ("kernel.blend.ramp.accel_time", 0.0, 60.0, "s"),
    ("kernel.blend.ramp.jerk_time", 0.0, 60.0, "s"),
    ("kernel.force.cutoff_hz", 0.1, 500.0, "Hz"),
    ("kernel.force.deadband[]", 0.0, 100.0, "N (torques: N·m)"),
    ("kernel.force.range[]", 0.0, 1e4, "N (torques: N·m)"),
    ("kernel.force.tool_mass", 0.0, 200.0, "kg"),
    ("kernel.force.tool_cog[]", -10.0, 10.0, "m"),
    (
        "kernel.safety.max_velocity[]",
        0.0,
        20.0,
        "m/s (yaw: rad/s)",
    ),
    (
        "kernel.safety.max_acceleration[]",
        0.0,
        500.0,
        "m/s² (yaw: rad/s²)",
    ),
    ("kernel.safety.max_jerk[]", 0.0, 1e5, "m/s³ (yaw: rad/s³)"),
    ("kernel.safety.max_force", 0.0, 1e4, "N"),
    ("kernel.safety.max_torque", 0.0, 1000.0, "N·m"),
    ("kernel.safety.max_power", 0.0, 1e5, "W"),
    (
        "kernel.safety.workspace_min[]",
        -100.0,
        100.0,
        "m (yaw: rad)",
    ),
    (
        "kernel.safety.workspace_max[]",
        -100.0,
        100.0,
        "m (yaw: rad)",
    ),
    ("kernel.reach_tolerance", 0.0, 1.0, "m"),
    ("kernel.reach_speed", 0.0, 10.0, "m/s"),
    ("kernel.trajectory.max_horizon", 0.0, 600.0, "s"),
    ("kernel.trajectory.approach_time", 0.0, 600.0, "s"),
    (
        "kernel.trajectory.limits[].velocity",
        0.0,
        20.0,
        "m/s (yaw: rad/s)",
    ),
    (
        "kernel.trajectory.limits[].acceleration",
        0.0,
        500.0,
        "m/s²",
    ),
    ("kernel.trajectory.limits[].jerk", 0.0, 1e5, "m/s³"),
    ("kernel.trust.vision.min_speed", 0.0, 1e6, "px/s"),
    ("kernel.trust.vision.stale_timeout", 0.0, NS_LIMIT, "ns"),
    ("kernel.trust.vision.max_future", 0.0, NS_LIMIT, "ns"),
    ("kernel.trust.gate.step_period", 0.0, 10.0, "s"),
    ("kernel.trust.gate.ramp.rate", 0.0, 1000.0, "1/s"),
    ("kernel.trust.gate.ramp.accel_time", 0.0, 60.0, "s"),
    ("kernel.trust.gate.ramp.jerk_time", 0.0, 60.0, "s"),
    ("kernel.timing.budget_ns", 0.0, NS_LIMIT, "ns"),
    ("kernel.timing.late_tolerance_ns", 0.0, NS_LIMIT, "ns"),
];

/// Keys whose numbers are not physical quantities (criterion bounds may be
/// anything finite).
const FREE: &[&str] = &["criteria[].min", "criteria[].max"];

/// The pattern of a key path: indices replaced by `[]`.
fn pattern(path: &str) -> String {
    let mut out = String::with_capacity(path.len());
    let mut in_index = false;
    for c in path.chars() {
        match c {
            '[' => {
                in_index = true;
                out.push_str("[]");
            }
            ']' => in_index = false,
            _ if in_index => {}
            c => out.push(c),
        }
    }
    out
}

/// `[section] key` for a dotted key path (`plant.drive.omega` →
/// `[plant.drive] omega`; a top-level key stays as it is).
pub fn display_key(path: &str) -> String {
    // The last `.` outside brackets splits the table from the key.
    let mut depth = 0;
    let mut split = None;
    for (i, c) in path.char_indices() {
        match c {
            '[' => depth += 1,
            ']' => depth -= 1,
            '.' if depth == 0 => split = Some(i),
            _ => {}
        }
    }
    match split {
        Some(i) => format!("[{}] {}", &path[..i], &path[i + 1..]),
        None => path.to_owned(),
    }
}

fn fmt_num(x: f64) -> String {
    if x != 0.0 && (x.abs() >= 1e5 || x.abs() < 1e-3) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// Check one number at `path`.
pub fn check_value(path: &str, v: f64) -> anyhow::Result<()> {
    let p = pattern(path);
    if FREE.contains(&p.as_str()) {
        if v.is_finite() {
            return Ok(());
        }
        anyhow::bail!("{} = {v}: must be finite", display_key(path));
    }
    let (lo, hi, unit) = match RANGES.iter().find(|r| r.0 == p) {
        Some(r) => (r.1, r.2, r.3),
        None if p.ends_with("_ns") => (0.0, NS_LIMIT, "ns"),
        None => (-GENERIC_LIMIT, GENERIC_LIMIT, ""),
    };
    if v.is_finite() && (lo..=hi).contains(&v) {
        return Ok(());
    }
    let unit = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    anyhow::bail!(
        "{} = {}: outside the plausible range [{}, {}]{unit}",
        display_key(path),
        fmt_num(v),
        fmt_num(lo),
        fmt_num(hi)
    )
}

/// Check every number of a scenario's TOML (see the module docs).
pub fn check(table: &toml::Table) -> anyhow::Result<()> {
    fn walk(path: &str, v: &toml::Value) -> anyhow::Result<()> {
        match v {
            toml::Value::Integer(i) => check_value(path, *i as f64),
            toml::Value::Float(f) => check_value(path, *f),
            toml::Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    walk(&format!("{path}[{i}]"), x)?;
                }
                Ok(())
            }
            toml::Value::Table(t) => {
                for (k, x) in t {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    walk(&p, x)?;
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
    walk("", &toml::Value::Table(table.clone()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_and_messages() {
        assert_eq!(pattern("a.b[3].c[10]"), "a.b[].c[]");
        assert_eq!(display_key("plant.object_mass"), "[plant] object_mass");
        assert_eq!(display_key("duration"), "duration");
        assert_eq!(
            display_key("kernel.admittance.axes[0].mass"),
            "[kernel.admittance.axes[0]] mass"
        );
        let e = check_value("plant.object_mass", 1e300)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "[plant] object_mass = 1e300: outside the plausible range [0, 200] kg"
        );
        let e = check_value("kernel.force.some_new_key", f64::NAN)
            .unwrap_err()
            .to_string();
        assert!(e.contains("[-1e6, 1e6]"), "{e}");
        assert!(check_value("criteria[2].max", 1e300).is_ok());
        assert!(check_value("kernel.timing.budget_ns", 500_000.0).is_ok());
    }

    #[test]
    fn every_range_is_ordered() {
        for r in RANGES {
            assert!(r.1 < r.2, "{}", r.0);
        }
    }
}
