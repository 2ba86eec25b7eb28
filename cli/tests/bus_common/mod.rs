//! Shared pieces of the bus tests: the plant as a real child process, and a
//! 1 kHz kernel-side loop over the HAL implementations.
#![allow(dead_code)]

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tandem_hal::{DriveRequest, ForceTorqueSensor, JointBus, JointCommand, JointFeedback};
use tandem_hostio::bus::ft::CanForceTorque;
use tandem_hostio::bus::joint_bus::{
    BusCounters, BusFault, CanJointBus, JointBusConfig, JointBusError,
};
use tandem_hostio::bus::{BusChoice, BusPort};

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

/// The control cycle of the test loops, chosen once per test binary and
/// printed:
/// - `TANDEM_BUS_CYCLE_US` when set (µs);
/// - else, in the harness's emulated VM (`TANDEM_IN_VM=1`, set by
///   `cargo xtask vm-run`) when its clock is the host's
///   (`TANDEM_VM_CLOCK=realtime`): the cycle [`calibrate_vm_cycle`]
///   measures, since an emulated CPU on a loaded host cannot hold 1 kHz
///   against the host's clock;
/// - else 1000 µs = 1 kHz: natively, and in the VM whose clock is the
///   instruction count (`TANDEM_VM_CLOCK=icount:…`, the harness's default),
///   where 1 kHz is guest time.
pub fn cycle() -> Duration {
    static CYCLE: std::sync::OnceLock<Duration> = std::sync::OnceLock::new();
    *CYCLE.get_or_init(|| {
        let clock = vm_clock();
        if let Ok(v) = std::env::var("TANDEM_BUS_CYCLE_US") {
            let us = v
                .parse::<u64>()
                .unwrap_or_else(|_| panic!("TANDEM_BUS_CYCLE_US={v} is not an integer"));
            let c = Duration::from_micros(us.max(100));
            eprintln!(
                "bus tests: control cycle {} µs (TANDEM_BUS_CYCLE_US){}",
                c.as_micros(),
                clock.as_deref().map_or(String::new(), |k| format!(", VM clock {k}"))
            );
            return c;
        }
        match clock.as_deref() {
            Some("realtime") => {
                let iface = std::env::var("TANDEM_CAN_IFACE").unwrap_or_else(|_| "vcan0".into());
                calibrate_vm_cycle(&iface)
            }
            Some(k) => {
                eprintln!(
                    "bus tests: IN THE EMULATED VM: control cycle 1000 µs of GUEST time; the VM's clock is \
                     {k} (QEMU instruction counting: 1 instruction = 2^shift ns), so every timing figure \
                     below is guest time of an emulated CPU, not real time"
                );
                Duration::from_micros(1000)
            }
            None => Duration::from_micros(1000),
        }
    })
}

/// `TANDEM_IN_VM=1`: the test runs inside the harness's emulated (TCG) VM.
pub fn in_vm() -> bool {
    std::env::var("TANDEM_IN_VM").is_ok_and(|v| v == "1")
}

/// In the VM: how its clock runs (`TANDEM_VM_CLOCK`: `realtime` or
/// `icount:OPTIONS`; a VM that does not say is taken as `realtime`).
pub fn vm_clock() -> Option<String> {
    in_vm().then(|| std::env::var("TANDEM_VM_CLOCK").unwrap_or_else(|_| "realtime".into()))
}

/// SCHED_FIFO priority of the test plant: above the kernel-side loop's (50).
/// The plant stands in for drive hardware, which answers a SYNC whatever
/// the master's CPU is doing; on a single (emulated) CPU this priority is
/// what makes it so.
pub const PLANT_RT_PRIORITY: i32 = 60;

fn spawn_plant_dt(bus: &str, dt: Duration, extra: &[&str], env: &[(&str, &str)]) -> Plant {
    let dt = format!("{}", dt.as_secs_f64());
    let prio = PLANT_RT_PRIORITY.to_string();
    let child = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["plant", "--bus", bus, "--dt", &dt, "--rt-priority", &prio])
        .args(extra)
        .envs(env.iter().copied())
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn tandem plant");
    Plant(child)
}

pub fn spawn_plant_env(bus: &str, extra: &[&str], env: &[(&str, &str)]) -> Plant {
    spawn_plant_dt(bus, cycle(), extra, env)
}

/// The VM's control cycle, measured: a 3 s run of the real loop (plant
/// process, kernel side, round-trip wait) at a 20 ms cycle records how long
/// each cycle's work takes (read, write, SYNC→feedback round trip); the
/// cycle is 3 × the 99.9th percentile of that, rounded up to 0.5 ms, at
/// least 1 ms and at most 20 ms. Printed loudly: a VM pass is a pass at this
/// cycle, not at 1 kHz.
pub fn calibrate_vm_cycle(iface: &str) -> Duration {
    let probe = Duration::from_millis(20);
    let mut plant = spawn_plant_dt(iface, probe, &[], &[]);
    let o = LoopOptions {
        measure_round_trip: true,
        stop_on_fault: true,
        ..LoopOptions::new(4, Duration::from_secs(3))
    };
    let r = run_loop_at(&BusChoice::SocketCan(iface.into()), &mut plant, &o, probe);
    drop(plant);
    assert_eq!(r.fault, None, "VM cycle calibration run faulted: {r:?}");
    // The first cycles fault in code pages over 9p: not the steady state.
    let steady = r.busy_ns.get(25.min(r.busy_ns.len())..).unwrap_or_default();
    let busy = percentile_of(steady, 0.999);
    let step = 500_000u64;
    let ns = (3 * busy).div_ceil(step) * step;
    let c = Duration::from_nanos(ns.clamp(1_000_000, 20_000_000));
    eprintln!(
        "bus tests: IN THE EMULATED VM on the host's clock: control cycle {} µs ({:.0} Hz), NOT 1 kHz — \
         calibrated: {} cycles at {} ms (first 25 left out), work per cycle (read + write + SYNC→feedback) median {:.0} µs, \
         p99.9 {:.0} µs, max {:.0} µs; cycle = 3 × p99.9 rounded up to 0.5 ms (1…20 ms)",
        c.as_micros(),
        1.0 / c.as_secs_f64(),
        r.cycles,
        probe.as_millis(),
        percentile_of(steady, 0.5) as f64 / 1e3,
        busy as f64 / 1e3,
        percentile_of(steady, 1.0) as f64 / 1e3,
    );
    c
}

pub fn percentile_of(v: &[u64], q: f64) -> u64 {
    let mut v = v.to_vec();
    v.sort_unstable();
    if v.is_empty() {
        return 0;
    }
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i.min(v.len() - 1)]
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
    /// With `log_feedback`, every command written: (cycle, joint, position, velocity).
    pub command_log: Vec<(u64, usize, f64, f64)>,
    /// Ticks that started more than a cycle late (the loop then re-phases
    /// instead of firing the missed ticks back to back).
    pub tick_overruns: u64,
    /// Per cycle: ns from the tick to the end of its work (read, write and,
    /// with `measure_round_trip`, the wait for the feedback).
    pub busy_ns: Vec<u64>,
    /// The cycle the loop ran at.
    pub cycle: Duration,
}

impl RunReport {
    pub fn percentile(&self, q: f64) -> u64 {
        percentile_of(&self.round_trips_ns, q)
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
    /// Stop when this becomes true (checked every cycle).
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

impl LoopOptions {
    /// `joints` joints for `duration`, default bus configuration, stop on fault.
    pub fn new(joints: usize, duration: Duration) -> Self {
        LoopOptions {
            joints,
            duration,
            cfg: JointBusConfig::default(),
            kill_after: None,
            stop_on_fault: true,
            log_feedback: false,
            measure_round_trip: false,
            stop: None,
        }
    }
}

/// Start the joint bus, then run the 1 kHz loop: read feedback and the F/T
/// sample, command a slow 2 cm sine on every joint, write.
/// One bus run at a time: parallel runs compete for the two cores and
/// would measure each other.
pub static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

pub fn run_loop(choice: &BusChoice, plant: &mut Plant, o: &LoopOptions) -> RunReport {
    run_loop_at(choice, plant, o, cycle())
}

/// [`run_loop`] at the cycle `period`.
pub fn run_loop_at(
    choice: &BusChoice,
    plant: &mut Plant,
    o: &LoopOptions,
    period: Duration,
) -> RunReport {
    set_timer_slack();
    let rt = tandem_hostio::rt::set_fifo(50).applied;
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
    let mut report = RunReport {
        cycle: period,
        ..Default::default()
    };
    let mut hold = vec![0.0; o.joints];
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
            // More than a cycle late: skip the missed ticks (no SYNC burst
            // the drives could not answer in time) and re-phase.
            report.tick_overruns += 1;
            next = now;
        }
        let tick = Instant::now();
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
        // The reference is a function of the loop's own clock (cycles ×
        // period), as the kernel's is: a cycle the OS delays shifts the sine
        // instead of making it jump, so a busy machine cannot fake a
        // tracking error.
        let ts = cycle as f64 * period.as_secs_f64();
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
        if o.log_feedback && report.fault.is_none() {
            for (j, c) in commands.iter().enumerate() {
                report.command_log.push((cycle, j, c.position, c.velocity));
            }
        }
        let _ = jb.write(&commands);
        if o.measure_round_trip {
            jb.wait_feedback(period.mul_f64(0.9));
            report.round_trips_ns.extend(jb.round_trips().flatten());
        }
        report.busy_ns.push(tick.elapsed().as_nanos() as u64);
        cycle += 1;
        if t >= o.duration
            || o.stop
                .as_ref()
                .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
        {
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
        "{tag}: cycle {} µs{}; {} cycles in {:.2} s; SYNC→feedback round trip median {:.1} µs, p99 {:.1} µs, max {:.1} µs; \
         {:.0} frames/s on the bus (kernel side rx {} + tx {}); misses {}; late {}; duplicates {}; lost {}; tick overruns {}; fault {:?}",
        r.cycle.as_micros(),
        match (r.cycle != Duration::from_millis(1), vm_clock()) {
            (true, _) => " (NOT 1 kHz)".to_string(),
            (false, Some(k)) if k.starts_with("icount") => {
                " of guest time (instruction-counted VM: all times below are guest time)".to_string()
            }
            _ => String::new(),
        },
        r.cycles,
        r.elapsed.as_secs_f64(),
        r.percentile(0.5) as f64 / 1e3,
        r.percentile(0.99) as f64 / 1e3,
        r.percentile(1.0) as f64 / 1e3,
        frames as f64 / r.elapsed.as_secs_f64(),
        r.counters.received,
        r.counters.cycles * 5,
        r.counters.deadline_misses,
        r.counters.late,
        r.counters.duplicates,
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
pub fn signals_of(m: &tandem_canopen::Message) -> (String, Vec<(&'static str, f64)>) {
    use tandem_canopen::{Message, Node};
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
        Message::Sync(c) => (
            "SYNC".into(),
            c.map(|c| ("SyncCounter", c as f64)).into_iter().collect(),
        ),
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
        // The DBC has the heartbeat of the master (node 0x7F) only.
        Message::OtherHeartbeat { id, state } => (
            if id == 0x7F {
                "HEARTBEAT_MASTER".into()
            } else {
                format!("HEARTBEAT_{id:#04x}")
            },
            vec![("NmtState", state as u8 as f64)],
        ),
        Message::SdoRequest { node, data } | Message::SdoResponse { node, data } => {
            let label = match Node::from_id(node) {
                Some(n) => node_name(n),
                None => format!("{node:#04x}"),
            };
            let dir = if matches!(*m, Message::SdoRequest { .. }) {
                "RX"
            } else {
                "TX"
            };
            (
                format!("SDO_{dir}_{label}"),
                vec![
                    ("CommandSpecifier", data[0] as f64),
                    ("Index", u16::from_le_bytes([data[1], data[2]]) as f64),
                    ("SubIndex", data[3] as f64),
                    (
                        "Data",
                        u32::from_le_bytes([data[4], data[5], data[6], data[7]]) as f64,
                    ),
                ],
            )
        }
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
