//! `tandem plant --session FILE`: the scenario's plant on the joint bus —
//! its object and sensor, start pose, noise seed and partner — plus what
//! only a simulation has: the partner's hands published at 200 Hz on the
//! truth channel (for `tandem vision`'s camera, which watches the hands),
//! and the true state after every SYNC written to the record.

use crate::commands::IpcArgs;
use crate::session::record::{PlantLine, Recorder};
use anyhow::Result;
use std::path::Path;
use std::time::Duration;
use tandem_hal::msg::PlantTruth;
use tandem_hostio::bus::BusChoice;
use tandem_hostio::link::{Channel, Endpoint};
use tandem_hostio::node::plant::{self, PlantOptions, PlantStats, SyncState};
use tandem_sim::scenario::Scenario;

/// Run the plant of `s` (overriding `opts`' partner, physics, start and seed).
pub fn run_session(
    bus: &BusChoice,
    mut opts: PlantOptions,
    s: &Scenario,
    ipc: &IpcArgs,
    record: Option<&Path>,
) -> Result<PlantStats> {
    s.human.validate().map_err(anyhow::Error::msg)?;
    opts.human = s.human.clone();
    opts.physics = s.plant;
    opts.initial_positions = s.plant.start.to_vec();
    opts.seed = s.seed;
    let robot = s.robot()?;
    if robot.chain.is_some() {
        // The scenario's arm: its drives, on nodes 1…n.
        opts.joints = robot.joints();
        opts.robot = Some(robot);
    }
    let ipc = ipc.config()?;
    let endpoint = Endpoint::open(&ipc, "tandem-plant")?;
    // After the iceoryx2 node (which installs its own handler): ours chains to it.
    opts.stop = Some(crate::session::stop_flag()?);
    let mut truth = endpoint.sender::<PlantTruth>(Channel::Truth)?;
    let mut rec = match record {
        Some(p) => Some(Recorder::<PlantLine>::spawn(p, 1 << 16)?),
        None => None,
    };
    let decimation = ((0.005 / opts.dt).round() as u64).max(1);
    let mut seq = 0u32;
    let mut failure: Option<anyhow::Error> = None;
    let mut observe = |st: &SyncState| {
        if failure.is_some() {
            return;
        }
        let now = tandem_hostio::link::monotonic_now();
        let r = (|| -> Result<()> {
            if st.sync % decimation == 1 || decimation == 1 {
                truth.send(&PlantTruth {
                    stamp: now,
                    sequence: seq,
                    reserved: 0,
                    object_pose: st.pose,
                    object_velocity: st.velocity,
                    hand_position: st.hands.0,
                    hand_velocity: st.hands.1,
                })?;
                seq = seq.wrapping_add(1);
            }
            if let Some(w) = rec.as_mut() {
                w.send(PlantLine {
                    mono_ns: now.as_nanos(),
                    sync: st.sync,
                    t: st.t,
                    pose: st.pose,
                    velocity: st.velocity,
                    human_force: st.human_force,
                    intended: st.intended,
                    intended_velocity: st.intended_velocity,
                });
            }
            Ok(())
        })();
        if let Err(e) = r {
            failure = Some(e);
        }
    };
    let locked = tandem_hostio::rt::lock_memory();
    println!("tandem plant: {}: {}", locked.name, locked.detail);
    let stats = plant::run_observed(bus, &opts, &mut observe)?;
    if let Some(e) = failure {
        return Err(e.context("the plant's truth publisher or record"));
    }
    if let Some(w) = rec {
        let dropped = w.finish()?;
        anyhow::ensure!(
            dropped == 0,
            "the record dropped {dropped} lines (its writer fell behind)"
        );
    }
    Ok(stats)
}

/// `tandem plant` arguments.
#[derive(Debug, clap::Args)]
pub struct PlantArgs {
    /// Bus: `auto` (vcan0 if it exists, else shared memory), an interface
    /// name (`vcan0`, `can0`), or `shm:NAME`.
    #[arg(long, default_value = "auto")]
    pub bus: String,
    /// Number of joint drives (nodes 1…n). With `--session`, a scenario
    /// whose `[robot]` is an arm sets it to the arm's joint count.
    #[arg(long, default_value_t = 4)]
    pub joints: usize,
    /// Leave out the F/T sensor node.
    #[arg(long)]
    pub no_ft: bool,
    /// Stop after this many seconds (default: until SIGTERM, SIGINT or
    /// SIGHUP). Either way the plant prints its counters as it stops.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Producer heartbeat time, ms: every node's power-on value of object
    /// 0x1017 (0 = no heartbeat, at most 65535); a master may change it
    /// over SDO, NMT reset communication restores it.
    #[arg(long, default_value_t = 100)]
    pub heartbeat_ms: u64,
    /// Scripted events: `fault:J:SYNC[:CODE]`, `mute:J:SYNC`, `exit:SYNC`.
    #[arg(long)]
    pub inject: Vec<plant::Injection>,
    /// SYNC period the drive dynamics assume, s (the kernel's cycle time).
    #[arg(long, default_value_t = 1e-3)]
    pub dt: f64,
    /// SCHED_FIFO priority of the plant's loop (0 = normal scheduling).
    #[arg(long, default_value_t = 40)]
    pub rt_priority: i32,
    /// Play the plant of a scenario: its object, sensor, start pose and
    /// partner; publishes the partner's hands on the truth channel for
    /// `tandem vision` (see [`crate::session`]).
    #[command(flatten)]
    pub session: crate::session::SessionArgs,
    /// IPC options (the truth channel, with `--session`).
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// With `--session`: write the plant's true state after every SYNC here (JSON lines).
    #[arg(long, requires = "session")]
    pub record: Option<std::path::PathBuf>,
}

/// Run `tandem plant`.
pub fn run(args: PlantArgs) -> anyhow::Result<()> {
    let session = args.session.load()?;
    // Standalone, SIGTERM, SIGINT and SIGHUP end the loop as `--duration`
    // does, so the counters are printed either way; the handlers are in
    // place before the first line. (A session's plant installs them after
    // its iceoryx2 node, whose handler ours chains to.)
    let stop = match session {
        None => Some(crate::session::stop_flag()?),
        Some(_) => None,
    };
    let choice = BusChoice::resolve(&args.bus);
    println!("tandem plant: bus {choice}");
    if args.rt_priority > 0 {
        let ok = tandem_hostio::rt::set_fifo(args.rt_priority).applied;
        println!(
            "tandem plant: SCHED_FIFO {}: {}",
            args.rt_priority,
            if ok {
                "on"
            } else {
                "not permitted, normal scheduling"
            }
        );
    }
    let opts = plant::PlantOptions {
        joints: args.joints,
        ft: !args.no_ft,
        heartbeat_period: Duration::from_millis(args.heartbeat_ms.max(1)),
        duration: args.duration.map(Duration::from_secs_f64),
        injections: args.inject,
        dt: args.dt,
        ..Default::default()
    };
    let stats = match session {
        None => plant::run(&choice, &plant::PlantOptions { stop, ..opts })?,
        Some(s) => run_session(&choice, opts, &s, &args.ipc, args.record.as_deref())?,
    };
    println!("tandem plant: {stats:?}");
    Ok(())
}
