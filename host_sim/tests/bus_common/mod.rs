//! Shared pieces of the bus tests: the plant as a real child process, and a
//! 1 kHz kernel-side loop over the HAL implementations.
#![allow(dead_code)]

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tandem_hal::{DriveRequest, ForceTorqueSensor, JointBus, JointCommand, JointFeedback};
use tandem_host_sim::bus::ft::CanForceTorque;
use tandem_host_sim::bus::joint_bus::{
    BusCounters, BusFault, CanJointBus, JointBusConfig, JointBusError,
};
use tandem_host_sim::bus::{BusChoice, BusPort};

/// The plant process; killed on drop.
pub struct Plant(pub Child);

impl Drop for Plant {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

pub fn spawn_plant(bus: &str, extra: &[&str]) -> Plant {
    spawn_plant_env(bus, extra, &[])
}

/// The control cycle of the test loops: `TANDEM_BUS_CYCLE_US` (default
/// 1000 µs = 1 kHz). Only for hosts that cannot hold 1 kHz (an emulated VM).
pub fn cycle() -> Duration {
    let us = std::env::var("TANDEM_BUS_CYCLE_US")
        .ok()
        .map(|v| {
            v.parse::<u64>()
                .unwrap_or_else(|_| panic!("TANDEM_BUS_CYCLE_US={v} is not an integer"))
        })
        .unwrap_or(1000);
    Duration::from_micros(us.max(100))
}

pub fn spawn_plant_env(bus: &str, extra: &[&str], env: &[(&str, &str)]) -> Plant {
    let dt = format!("{}", cycle().as_secs_f64());
    let child = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["plant", "--bus", bus, "--dt", &dt])
        .args(extra)
        .envs(env.iter().copied())
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn tandem plant");
    Plant(child)
}

pub fn set_timer_slack() {
    // SAFETY: PR_SET_TIMERSLACK takes an unsigned long and touches no memory.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1000 as libc::c_ulong) };
}

/// One TPDO the kernel side received: (cycle, joint, position, velocity, effort).
pub type FeedbackRecord = (u64, usize, f64, f64, f64);

#[derive(Debug, Default)]
pub struct RunReport {
    pub cycles: u64,
    pub counters: BusCounters,
    pub fault: Option<BusFault>,
    pub fault_after: Option<Duration>,
    pub round_trips_ns: Vec<u64>,
    pub elapsed: Duration,
    pub max_tracking_error: f64,
    pub ft_samples: u64,
    pub ft_gaps: u64,
    pub ft_bad: u64,
    pub ft_mean_fz: f64,
    pub feedback_log: Vec<FeedbackRecord>,
    pub tick_overruns: u64,
}

impl RunReport {
    pub fn percentile(&self, q: f64) -> u64 {
        let mut v = self.round_trips_ns.clone();
        v.sort_unstable();
        if v.is_empty() {
            return 0;
        }
        let i = ((v.len() - 1) as f64 * q).round() as usize;
        v[i.min(v.len() - 1)]
    }
}

pub struct LoopOptions {
    pub joints: usize,
    pub duration: Duration,
    pub cfg: JointBusConfig,
    /// Kill the plant after this long (and keep running until a fault or `duration`).
    pub kill_after: Option<Duration>,
    pub stop_on_fault: bool,
    pub log_feedback: bool,
    /// After each write, block until the feedback is in (measures the true
    /// SYNC-to-feedback round trip; the loop's timing is otherwise unchanged).
    pub measure_round_trip: bool,
}

/// Start the joint bus, then run the 1 kHz loop: read feedback and the F/T
/// sample, command a slow 2 cm sine on every joint, write.
/// One bus run at a time: parallel runs compete for the two cores and
/// would measure each other.
pub static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

pub fn run_loop(choice: &BusChoice, plant: &mut Plant, o: &LoopOptions) -> RunReport {
    set_timer_slack();
    let rt = tandem_host_sim::bus::try_realtime(50);
    eprintln!(
        "kernel-side loop: SCHED_FIFO {}",
        if rt { "on" } else { "not permitted" }
    );
    let jport: Box<dyn BusPort> = choice.open().expect("open joint port");
    let fport: Box<dyn BusPort> = choice.open().expect("open F/T port");
    // Start-up is bounded generously: an emulated VM on a busy host is slow to schedule.
    let mut jb = CanJointBus::new(
        jport,
        JointBusConfig {
            joints: o.joints,
            start_timeout: Duration::from_secs(30),
            ..o.cfg
        },
    )
    .unwrap();
    let mut ft = CanForceTorque::new(fport, o.cfg.heartbeat_timeout);
    jb.start().expect("start-up: NMT start and enable sequence");
    let mut fb = vec![JointFeedback::default(); o.joints];
    // The first read after start establishes the hold positions.
    let mut report = RunReport::default();
    let mut hold = vec![0.0; o.joints];
    let period = cycle();
    let t0 = Instant::now();
    let mut next = t0;
    let mut cycle = 0u64;
    let mut fz_sum = 0.0;
    let mut fz_n = 0u64;
    let mut killed_at = None;
    loop {
        let now = Instant::now();
        if now < next {
            std::thread::sleep(next - now);
        } else if now > next + period {
            report.tick_overruns += 1;
        }
        next += period;
        let t = t0.elapsed();
        if let Some(k) = o.kill_after {
            if killed_at.is_none() && t >= k {
                let _ = plant.0.kill();
                killed_at = Some(Instant::now());
            }
        }
        let r = jb.read(&mut fb);
        if cycle == 0 {
            for (h, f) in hold.iter_mut().zip(&fb) {
                *h = f.position;
            }
        }
        if o.log_feedback {
            for (j, f) in fb.iter().enumerate() {
                if f.fresh {
                    report
                        .feedback_log
                        .push((cycle, j, f.position, f.velocity, f.effort));
                }
            }
        }
        match ft.read() {
            Ok(Some(s)) => {
                fz_sum += s.wrench.force[2];
                fz_n += 1;
            }
            Ok(None) => {}
            Err(_) => {}
        }
        if let Err(JointBusError::Fault(f)) = r {
            if report.fault.is_none() {
                report.fault = Some(f);
                report.fault_after = killed_at.map(|k| k.elapsed());
            }
            if o.stop_on_fault {
                break;
            }
        }
        let ts = t.as_secs_f64();
        let w = 2.0 * std::f64::consts::PI * 0.5;
        // x and y move; z and yaw hold (so F_z is the object's weight plus the sensor bias).
        let amp = |j: usize| if j < 2 { 0.02 } else { 0.0 };
        let commands: Vec<JointCommand> = hold
            .iter()
            .enumerate()
            .map(|(j, h)| JointCommand {
                position: h + amp(j) * (w * ts).sin(),
                velocity: amp(j) * w * (w * ts).cos(),
                request: DriveRequest::EnableOperation,
            })
            .collect();
        if cycle > 10 && report.fault.is_none() {
            // Feedback lags the command by one cycle plus the drive's own loop.
            let prev = ts - period.as_secs_f64();
            for (j, (f, h)) in fb.iter().zip(&hold).enumerate() {
                let e = (f.position - (h + amp(j) * (w * prev).sin())).abs();
                report.max_tracking_error = report.max_tracking_error.max(e);
            }
        }
        let _ = jb.write(&commands);
        if o.measure_round_trip {
            jb.wait_feedback(period.mul_f64(0.9));
            report.round_trips_ns.extend(jb.round_trips().flatten());
        }
        cycle += 1;
        if t >= o.duration {
            break;
        }
    }
    // Give the last feedback time to arrive, then account for it.
    std::thread::sleep(Duration::from_millis(5));
    let _ = jb.read(&mut fb);
    report.cycles = cycle;
    report.elapsed = t0.elapsed();
    report.counters = jb.counters();
    if report.fault.is_none() {
        report.fault = jb.fault();
    }
    let c = ft.counters();
    report.ft_samples = c.samples;
    report.ft_gaps = c.gaps;
    report.ft_bad = c.bad_frames;
    report.ft_mean_fz = if fz_n > 0 {
        fz_sum / fz_n as f64
    } else {
        f64::NAN
    };
    report
}

pub fn print_report(tag: &str, r: &RunReport) {
    let frames = r.counters.received + r.counters.cycles * 5; // received + sent (4 RPDO + SYNC)
    eprintln!(
        "{tag}: cycle {} µs; {} cycles in {:.2} s; SYNC→feedback round trip median {:.1} µs, p99 {:.1} µs, max {:.1} µs; \
         {:.0} frames/s on the bus (kernel side rx {} + tx {}); misses {}; lost {}; tick overruns {}; fault {:?}",
        cycle().as_micros(),
        r.cycles,
        r.elapsed.as_secs_f64(),
        r.percentile(0.5) as f64 / 1e3,
        r.percentile(0.99) as f64 / 1e3,
        r.percentile(1.0) as f64 / 1e3,
        frames as f64 / r.elapsed.as_secs_f64(),
        r.counters.received,
        r.counters.cycles * 5,
        r.counters.deadline_misses,
        r.counters.lost,
        r.tick_overruns,
        r.fault
    );
}

pub fn env_secs(var: &str, default: f64) -> Duration {
    let s = std::env::var(var).ok().map(|v| {
        v.parse::<f64>()
            .unwrap_or_else(|_| panic!("{var}={v} is not a number"))
    });
    Duration::from_secs_f64(s.unwrap_or(default))
}

pub fn repo_root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The venv's python (created by `cargo xtask test` / `cargo xtask python`),
/// or `TANDEM_PYTHON`. Missing is a failure, never a skip.
pub fn python() -> std::path::PathBuf {
    if let Ok(p) = std::env::var("TANDEM_PYTHON") {
        return p.into();
    }
    let p = repo_root().join(".venv/bin/python");
    assert!(
        p.exists(),
        "{} missing: run `cargo xtask python` (creates .venv with cantools, python-can, canopen)",
        p.display()
    );
    p
}

/// Run `bus/dbc_tool.py ARGS` with `stdin`; the JSON lines it prints.
pub fn dbc_tool(args: &[&str], stdin: &str) -> Vec<serde_json::Value> {
    use std::io::Write;
    let root = repo_root();
    let mut child = Command::new(python())
        .arg(root.join("bus/dbc_tool.py"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn python");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "dbc_tool {args:?} failed");
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

pub fn dbc_path() -> String {
    repo_root().join("bus/tandem.dbc").display().to_string()
}

/// Physical signal values of a decoded Rust message, named as in the DBC.
pub fn signals_of(m: &tandem_hal::canopen::Message) -> (String, Vec<(&'static str, f64)>) {
    use tandem_hal::canopen::{Message, Node};
    let node_name = |n: Node| match n {
        Node::Joint(j) => format!("J{}", j + 1),
        Node::ForceTorque => "FT".to_string(),
    };
    match *m {
        Message::Nmt { command, node } => (
            "NMT".into(),
            vec![
                ("NMT_Command", command as u8 as f64),
                ("NMT_Node", node as f64),
            ],
        ),
        Message::Sync(_) => ("SYNC".into(), vec![]),
        Message::Emcy { node, emcy } => {
            let mut b = [0u8; 8];
            b[..5].copy_from_slice(&emcy.manufacturer);
            (
                format!("EMCY_{}", node_name(node)),
                vec![
                    ("ErrorCode", emcy.code as f64),
                    ("ErrorRegister", emcy.register as f64),
                    ("Manufacturer", u64::from_le_bytes(b) as f64),
                ],
            )
        }
        Message::Heartbeat { node, state } => (
            format!("HEARTBEAT_{}", node_name(node)),
            vec![("NmtState", state as u8 as f64)],
        ),
        Message::Rpdo { joint, pdo } => (
            format!("RPDO1_J{}", joint + 1),
            vec![
                ("Controlword", pdo.controlword as f64),
                ("TargetPosition", pdo.target_position),
                ("VelocityOffset", pdo.velocity_offset),
                ("TorqueOffset", pdo.torque_offset),
            ],
        ),
        Message::Tpdo { joint, pdo } => (
            format!("TPDO1_J{}", joint + 1),
            vec![
                ("Statusword", pdo.statusword as f64),
                ("ActualPosition", pdo.position),
                ("ActualVelocity", pdo.velocity),
                ("ActualEffort", pdo.effort),
            ],
        ),
        Message::Wrench(w) => (
            "TPDO1_FT".into(),
            vec![
                ("ForceX", w.wrench.force[0]),
                ("ForceY", w.wrench.force[1]),
                ("ForceZ", w.wrench.force[2]),
                ("TorqueX", w.wrench.torque[0]),
                ("TorqueY", w.wrench.torque[1]),
                ("TorqueZ", w.wrench.torque[2]),
                ("Status", w.status as f64),
                ("Counter", w.counter as f64),
            ],
        ),
    }
}

/// |a − b| within a relative 1e-12 or an absolute 1e-9.
pub fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9_f64.max(1e-12 * a.abs().max(b.abs()))
}
