//! `tandem run`: a co-carry session, in process for now (kernel and plant
//! joined by [`crate::inproc`]), with a printed summary and an optional
//! telemetry CSV.

use crate::inproc::Simulation;
use crate::sim::human::{HumanParams, Intent, Waypoint};
use crate::sim::PlantParams;
use clap::Args;
use std::io::Write;
use tandem_hal::msg::KernelState;
use tandem_kernel::{GantryConfig, KernelConfig};

/// Options of `tandem run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Simulated duration, s.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the telemetry of every tick to this CSV file.
    #[arg(long)]
    pub csv: Option<std::path::PathBuf>,
}

/// The default co-carry: after the tare the partner carries the object
/// 0.4 m along +x in 3 s, pauses, and carries it back.
pub fn default_human() -> HumanParams {
    let w = |t: f64, x: f64| Waypoint {
        t,
        pose: [x, 0.0, 0.0, 0.0],
    };
    HumanParams {
        intent: Intent::Path {
            waypoints: vec![w(1.0, 0.0), w(4.0, 0.4), w(5.5, 0.4), w(8.5, 0.0)],
        },
        tremor_amplitude: 0.5,
        ..HumanParams::default()
    }
}

/// Summary statistics of a run.
#[derive(Debug, Clone, Copy, Default)]
pub struct Summary {
    /// Simulated seconds.
    pub seconds: f64,
    /// Peak ‖f_h‖ measured by the kernel, N.
    pub peak_force: f64,
    /// Mean ‖f_h‖ while active, N.
    pub mean_force: f64,
    /// RMS distance between the partner's intended and the robot's pose while active, m.
    pub rms_lag: f64,
    /// Peak commanded speed, m/s.
    pub peak_speed: f64,
    /// Mean tick execution time, ns.
    pub mean_exec_ns: f64,
    /// Worst tick execution time, ns.
    pub max_exec_ns: u32,
}

/// Run the default session and print its summary.
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    let cfg = KernelConfig {
        auto_enable: true,
        ..KernelConfig::default()
    };
    let mut sim = Simulation::new(
        cfg,
        GantryConfig::default(),
        PlantParams::default(),
        default_human(),
        args.seed,
    )?;
    println!(
        "tandem run: in-process co-carry ({} s simulated; kernel and plant in one process)",
        args.seconds
    );
    let mut writer = match &args.csv {
        Some(p) => Some(std::io::BufWriter::new(std::fs::File::create(p)?)),
        None => None,
    };
    if let Some(w) = writer.as_mut() {
        writeln!(w, "t,state,fh_x,fh_y,x_cmd,y_cmd,v_cmd_x,x_true,x_intended,autonomy_gain,exec_ns,safety_flags")?;
    }
    let n = (args.seconds / tandem_kernel::TICK_PERIOD_S).round() as u64;
    let mut s = Summary {
        seconds: args.seconds,
        ..Summary::default()
    };
    let (mut fsum, mut lag2, mut active_n, mut exec_sum) = (0.0, 0.0, 0u64, 0u64);
    let mut last_state = KernelState::Init;
    for _ in 0..n {
        let r = sim.step();
        let t = *sim.kernel.telemetry();
        let f =
            (t.human_force[0].powi(2) + t.human_force[1].powi(2) + t.human_force[2].powi(2)).sqrt();
        s.peak_force = s.peak_force.max(f);
        exec_sum += r.exec_ns;
        let (xi, _) = sim.plant.human().intended(sim.plant.time());
        if r.state == KernelState::Active {
            active_n += 1;
            fsum += f;
            let p = sim.plant.pose();
            lag2 += (xi[0] - p[0]).powi(2) + (xi[1] - p[1]).powi(2);
        }
        s.peak_speed = s
            .peak_speed
            .max((t.v_cmd[0].powi(2) + t.v_cmd[1].powi(2) + t.v_cmd[2].powi(2)).sqrt());
        if r.state != last_state {
            let tr = sim.kernel.last_transition();
            println!(
                "  t = {:6.3} s  {} -> {}  ({})",
                sim.plant.time(),
                tr.from.name(),
                tr.to.name(),
                tr.reason
            );
            last_state = r.state;
        }
        if let Some(w) = writer.as_mut() {
            writeln!(
                w,
                "{:.4},{},{:.4},{:.4},{:.6},{:.6},{:.6},{:.6},{:.6},{:.4},{},{}",
                sim.plant.time(),
                KernelState::from_code(t.state)
                    .map(|s| s.name())
                    .unwrap_or("?"),
                t.human_force[0],
                t.human_force[1],
                t.x_cmd[0],
                t.x_cmd[1],
                t.v_cmd[0],
                sim.plant.pose()[0],
                xi[0],
                t.autonomy_gain,
                t.exec_ns,
                t.safety_flags
            )?;
        }
    }
    s.mean_force = if active_n > 0 {
        fsum / active_n as f64
    } else {
        0.0
    };
    s.rms_lag = if active_n > 0 {
        (lag2 / active_n as f64).sqrt()
    } else {
        0.0
    };
    s.mean_exec_ns = exec_sum as f64 / n.max(1) as f64;
    s.max_exec_ns = sim.kernel.telemetry().exec_max_ns;
    let c = sim.kernel.counters();
    println!("summary:");
    println!("  final state           {}", sim.kernel.state().name());
    println!(
        "  peak / mean |f_h|     {:.2} N / {:.2} N",
        s.peak_force, s.mean_force
    );
    println!("  RMS lag behind human  {:.2} mm", s.rms_lag * 1e3);
    println!("  peak commanded speed  {:.3} m/s", s.peak_speed);
    println!(
        "  tick exec mean / max  {:.0} ns / {} ns",
        s.mean_exec_ns, s.max_exec_ns
    );
    println!(
        "  counters              ticks {} overruns {} late {} sensor-rejects {} host-rejects {} bus-errors {}",
        c.ticks, c.overruns, c.late_ticks, c.sensor_rejects, c.host_rejects, c.bus_errors
    );
    if sim.kernel.state() == KernelState::Fault {
        anyhow::bail!(
            "the session ended in a protective stop: {}",
            sim.kernel.fault_reason()
        );
    }
    Ok(())
}
