//! `tandem plant --bus IFACE`: the simulated robot on the far side of the
//! joint bus, as its own process — one CiA 402 [`Drive`](tandem_sim::plant::drive::Drive) per joint and the
//! [`FtNode`], each a CANopen node with NMT state, an object dictionary
//! behind its default SDO server ([`super::od`]), heartbeat producer and
//! consumer, and EMCY producer.
//!
//! Per SYNC: every drive steps its dynamics by `dt` (in any NMT state: a
//! quick stop ramps down in pre-operational too) after applying the newest
//! RPDO1 (taken only in NMT operational with RPDO1 valid and mapped), and,
//! in operational with TPDO1 valid and due (its transmission type: every
//! n-th SYNC), answers with its TPDO1, echoing the SYNC counter's two low
//! bits in statusword bits 14–15; a new fault sends an EMCY (not in
//! stopped); the F/T node sends its wrench.
//!
//! NMT (CiA 301 / 402): start → operational; stop → stopped (no PDO, SDO
//! or EMCY); enter pre-operational → pre-operational (SDO, no PDO). Leaving
//! operational by stop, pre-operational or reset communication while a
//! drive is operation enabled is an abort connection: object 0x6007 (0 no
//! action, 1 fault with EMCY 0x8100, 2 disable voltage, 3 quick stop), so
//! the next start does not resume operation enabled without the enable
//! sequence (except with option 0). Reset communication: the communication
//! objects 0x1000–0x1FFF to their power-on values, boot-up, pre-operational.
//! Reset node (application reset): the drive's power-on state (not ready
//! to switch on → switch on disabled at the next SYNC, set-points cleared,
//! parameters and every object back to the defaults), then as reset
//! communication. Heartbeat consumer (0x1016): once the watched node's
//! heartbeat has been heard, silence for longer than the consumer time is
//! an EMCY 0x8130 and, for a drive, the same abort connection.
//!
//! Physics: the simulation's one plant model, [`tandem_sim::plant::Plant`]
//! (the CiA 402 drives, the object, the partner, the F/T sensor), stepped
//! once per SYNC with [`Plant::sync`] — the same model and the same step the
//! in-process runner uses; this module adds only what a bus has: NMT state,
//! the dictionaries and SDO, heartbeats, EMCY, PDO framing.
//! Heartbeats go out every producer heartbeat time (0x1017, default
//! `heartbeat_period`) and immediately on an NMT state change. Test hooks
//! (`--inject`) fault a drive, silence a node's TPDOs, or kill the process
//! at a given SYNC count.

use super::ft_node::FtNode;
use super::od::{Comm, Device, DriveObjects, Objects};
use crate::bus::{BusChoice, BusPort};
use std::time::{Duration, Instant};
use tandem_canopen::{
    cia402, decode_parts, emcy_code, sdo, Emergency, Message, NmtCommand, NmtState, Node,
    WrenchTpdo, MAX_JOINTS,
};
use tandem_sim::plant::human::Human;
use tandem_sim::plant::Plant;

/// A scripted event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Injection {
    /// Fault joint `joint` with EMCY `code` at SYNC `at`.
    Fault {
        /// Joint index.
        joint: usize,
        /// SYNC count.
        at: u64,
        /// EMCY code.
        code: u16,
    },
    /// From SYNC `at` on, joint `joint` sends no TPDO.
    Mute {
        /// Joint index.
        joint: usize,
        /// SYNC count.
        at: u64,
    },
    /// Exit the process (as if killed) at SYNC `at`.
    Exit {
        /// SYNC count.
        at: u64,
    },
}

impl std::str::FromStr for Injection {
    type Err = anyhow::Error;
    /// `fault:JOINT:SYNC[:CODE]`, `mute:JOINT:SYNC`, `exit:SYNC`.
    fn from_str(s: &str) -> anyhow::Result<Self> {
        let parts: Vec<&str> = s.split(':').collect();
        let num = |i: usize| -> anyhow::Result<u64> {
            let p = parts
                .get(i)
                .ok_or_else(|| anyhow::anyhow!("--inject {s}: missing field {i}"))?;
            let p = p.trim();
            Ok(if let Some(h) = p.strip_prefix("0x") {
                u64::from_str_radix(h, 16)?
            } else {
                p.parse()?
            })
        };
        Ok(match parts.first().copied() {
            Some("fault") => Injection::Fault {
                joint: num(1)? as usize,
                at: num(2)?,
                code: if parts.len() > 3 {
                    num(3)? as u16
                } else {
                    emcy_code::FOLLOWING_ERROR
                },
            },
            Some("mute") => Injection::Mute {
                joint: num(1)? as usize,
                at: num(2)?,
            },
            Some("exit") => Injection::Exit { at: num(1)? },
            _ => anyhow::bail!(
                "--inject {s}: expected fault:J:SYNC[:CODE], mute:J:SYNC or exit:SYNC"
            ),
        })
    }
}

/// Options of the plant process.
#[derive(Debug, Clone)]
pub struct PlantOptions {
    /// Number of joints (nodes 1…n).
    pub joints: usize,
    /// Simulate the F/T node.
    pub ft: bool,
    /// SYNC period the dynamics assume, s.
    pub dt: f64,
    /// Heartbeat producer period.
    pub heartbeat_period: Duration,
    /// Stop after this long (None = run until killed).
    pub duration: Option<Duration>,
    /// Scripted events.
    pub injections: Vec<Injection>,
    /// Initial joint positions, m (missing entries are 0).
    pub initial_positions: Vec<f64>,
    /// Noise seed.
    pub seed: u64,
    /// The human partner (default: idle, holding the object where it starts).
    pub human: tandem_sim::plant::human::HumanParams,
    /// The carried object, the drives (`[plant.drive]`) and the sensor (its
    /// `start` is not used: the drives start at `initial_positions`).
    pub physics: tandem_sim::plant::PlantParams,
    /// Set (e.g. by a SIGTERM handler) to end the run cleanly.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// A serial arm instead of the gantry (`tandem_sim::robot`): its joints
    /// (then `joints` must equal the arm's count), drives and start joints;
    /// `initial_positions` is then not used.
    pub robot: Option<tandem_sim::robot::Robot>,
}

/// The plant's state after one SYNC, for observers (truth publisher, recorder).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyncState {
    /// SYNCs handled so far (this one included).
    pub sync: u64,
    /// Plant time after this SYNC's step, s (`sync × dt`).
    pub t: f64,
    /// Joint positions `[x, y, z, yaw]` before the step (the pose the human pushed on).
    pub pose: [f64; 4],
    /// Joint velocities before the step.
    pub velocity: [f64; 4],
    /// The human's force and yaw torque on the object.
    pub human_force: [f64; 4],
    /// The partner's intended pose.
    pub intended: [f64; 4],
    /// The partner's intended velocity.
    pub intended_velocity: [f64; 4],
    /// What a camera sees of the partner's hands: position `[x, y, z]`
    /// (intended motion plus any shake) and velocity.
    pub hands: ([f64; 3], [f64; 3]),
}

impl Default for PlantOptions {
    fn default() -> Self {
        PlantOptions {
            joints: 4,
            ft: true,
            dt: 1e-3,
            heartbeat_period: Duration::from_millis(100),
            duration: None,
            injections: vec![],
            initial_positions: vec![],
            seed: 1,
            human: tandem_sim::plant::human::HumanParams::default(),
            physics: tandem_sim::plant::PlantParams::default(),
            stop: None,
            robot: None,
        }
    }
}

/// What a plant run did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PlantStats {
    /// SYNCs handled.
    pub syncs: u64,
    /// Frames sent.
    pub sent: u64,
    /// Frames received.
    pub received: u64,
    /// Frames that did not decode.
    pub bad_frames: u64,
    /// Frames the transport dropped.
    pub send_errors: u64,
}

struct NodeState {
    node: Node,
    nmt: NmtState,
    muted: bool,
    comm: Comm,
    app: DriveObjects,
    sdo: sdo::Server,
    next_heartbeat: Instant,
    /// When the consumer heartbeat's producer (0x1016) was last heard.
    consumer_seen: Option<Instant>,
}

/// SDO server timeout of a segmented transfer the client leaves.
pub const SDO_TIMEOUT: Duration = Duration::from_secs(1);

impl NodeState {
    fn new(node: Node, heartbeat_ms: u16, now: Instant) -> Self {
        NodeState {
            node,
            nmt: NmtState::PreOperational,
            muted: false,
            comm: Comm::defaults(device(node), node.id(), heartbeat_ms),
            app: DriveObjects::default(),
            sdo: sdo::Server::new(SDO_TIMEOUT.as_micros() as u64),
            next_heartbeat: now,
            consumer_seen: None,
        }
    }

    /// NMT reset communication: the communication objects to their
    /// power-on values, no transfer in progress, consumer not armed.
    fn reset_communication(&mut self, heartbeat_ms: u16, now: Instant) {
        self.comm = Comm::defaults(device(self.node), self.node.id(), heartbeat_ms);
        self.sdo.reset();
        self.consumer_seen = None;
        self.next_heartbeat = now;
    }
}

fn device(node: Node) -> Device {
    match node {
        Node::Joint(_) => Device::Drive,
        Node::ForceTorque => Device::ForceTorque,
    }
}

fn heartbeat_ms(d: Duration) -> u16 {
    d.as_millis().min(u128::from(u16::MAX)) as u16
}

/// Run the plant on `bus` until `duration` passes (or forever).
pub fn run(bus: &BusChoice, opts: &PlantOptions) -> anyhow::Result<PlantStats> {
    run_observed(bus, opts, &mut |_| {})
}

/// [`run`], calling `observer` after every SYNC's step (and until
/// `duration` passes, `opts.stop` is set, or forever).
pub fn run_observed(
    bus: &BusChoice,
    opts: &PlantOptions,
    observer: &mut dyn FnMut(&SyncState),
) -> anyhow::Result<PlantStats> {
    anyhow::ensure!(
        opts.joints >= 1 && opts.joints <= MAX_JOINTS,
        "--joints must be 1…{MAX_JOINTS}"
    );
    anyhow::ensure!(opts.dt > 0.0 && opts.dt.is_finite(), "--dt must be > 0");
    anyhow::ensure!(
        opts.heartbeat_period.as_millis() <= u128::from(u16::MAX),
        "--heartbeat-ms {} is too long: object 0x1017 holds 0…65535 ms",
        opts.heartbeat_period.as_millis()
    );
    let mut port = bus.open()?;
    eprintln!(
        "tandem plant: {} joints{} on {}",
        opts.joints,
        if opts.ft { " + F/T node" } else { "" },
        port.describe()
    );
    let mut physics = opts.physics;
    let mut plant = match opts.robot.as_ref().filter(|r| r.chain.is_some()) {
        Some(robot) => {
            anyhow::ensure!(
                opts.joints == robot.joints(),
                "--joints {}: the {} has {} joints",
                opts.joints,
                robot.kind.name(),
                robot.joints()
            );
            Plant::for_robot(physics, opts.human.clone(), opts.seed, robot)
        }
        None => {
            physics.start =
                std::array::from_fn(|i| opts.initial_positions.get(i).copied().unwrap_or(0.0));
            let mut plant = Plant::new(
                physics,
                Human::new(opts.human.clone(), physics.start),
                opts.seed,
                opts.joints,
            );
            for j in 4..opts.joints {
                if let (Some(d), Some(&p)) = (plant.drive_mut(j), opts.initial_positions.get(j)) {
                    *d = tandem_sim::plant::drive::Drive::new(physics.drive, p);
                }
            }
            plant
        }
    };
    let hb_ms = heartbeat_ms(opts.heartbeat_period);
    let start = Instant::now();
    let mut nodes: Vec<NodeState> = (0..opts.joints)
        .map(|j| Node::Joint(j as u8))
        .chain(opts.ft.then_some(Node::ForceTorque))
        .map(|node| NodeState::new(node, hb_ms, start))
        .collect();
    let mut ft = FtNode::new();
    let mut last_wrench: Option<WrenchTpdo> = None;
    let mut stats = PlantStats::default();
    let send = |port: &mut Box<dyn BusPort>, m: Message, stats: &mut PlantStats| match m
        .to_frame::<tandem_canopen::BusFrame>()
        .map_err(anyhow::Error::from)
        .and_then(|f| Ok(port.send(&f)?))
    {
        Ok(()) => stats.sent += 1,
        Err(_) => stats.send_errors += 1,
    };
    for n in &nodes {
        send(
            &mut port,
            Message::Heartbeat {
                node: n.node,
                state: NmtState::BootUp,
            },
            &mut stats,
        );
    }
    loop {
        port.wait(Duration::from_millis(2))?;
        while let Some(frame) = port.try_recv().unwrap_or(None) {
            stats.received += 1;
            let msg = match decode_parts(
                embedded_can::Frame::id(&frame),
                embedded_can::Frame::is_remote_frame(&frame),
                frame.is_fd(),
                embedded_can::Frame::data(&frame),
            ) {
                Ok(m) => m,
                Err(_) => {
                    stats.bad_frames += 1;
                    continue;
                }
            };
            match msg {
                Message::Nmt { command, node } => {
                    let now = Instant::now();
                    for n in nodes
                        .iter_mut()
                        .filter(|n| node == 0 || n.node.id() == node)
                    {
                        let new = match command {
                            NmtCommand::Start => NmtState::Operational,
                            NmtCommand::Stop => NmtState::Stopped,
                            NmtCommand::EnterPreOperational
                            | NmtCommand::ResetNode
                            | NmtCommand::ResetCommunication => NmtState::PreOperational,
                        };
                        let power_on = match n.node {
                            Node::Joint(j) => plant.drive_params(usize::from(j)),
                            Node::ForceTorque => physics.drive,
                        };
                        let drive = match n.node {
                            Node::Joint(j) => plant.drive_mut(usize::from(j)),
                            Node::ForceTorque => None,
                        };
                        // Leaving operational (stop, pre-operational, reset
                        // communication) aborts the master's connection:
                        // CiA 402 object 0x6007.
                        let mut emcy = None;
                        if new != NmtState::Operational && command != NmtCommand::ResetNode {
                            if let Some(d) = drive {
                                emcy = d
                                    .abort_connection(n.app.abort_option, emcy_code::COMMUNICATION);
                            }
                        } else if command == NmtCommand::ResetNode {
                            // Application reset: the drive's power-on state
                            // and the dictionary's defaults.
                            if let Some(d) = drive {
                                d.power_on_reset(power_on);
                            }
                            if n.node == Node::ForceTorque {
                                ft = FtNode::new();
                                last_wrench = None;
                            }
                            n.app = DriveObjects::default();
                        }
                        if matches!(
                            command,
                            NmtCommand::ResetNode | NmtCommand::ResetCommunication
                        ) {
                            n.reset_communication(hb_ms, now);
                            send(
                                &mut port,
                                Message::Heartbeat {
                                    node: n.node,
                                    state: NmtState::BootUp,
                                },
                                &mut stats,
                            );
                        }
                        if new == NmtState::Stopped {
                            // No SDO in stopped: a transfer in progress ends
                            // without an answer.
                            n.sdo.reset();
                        }
                        if new != n.nmt {
                            n.nmt = new;
                            send(
                                &mut port,
                                Message::Heartbeat {
                                    node: n.node,
                                    state: new,
                                },
                                &mut stats,
                            );
                        }
                        // No EMCY in stopped (CiA 301).
                        if let (Some(e), false) = (emcy, n.nmt == NmtState::Stopped) {
                            send(
                                &mut port,
                                Message::Emcy {
                                    node: n.node,
                                    emcy: e,
                                },
                                &mut stats,
                            );
                        }
                    }
                }
                Message::Heartbeat { node, .. } => {
                    consumer_heard(&mut nodes, node.id());
                }
                Message::OtherHeartbeat { id, .. } => {
                    consumer_heard(&mut nodes, id);
                }
                Message::SdoRequest { node, data } => {
                    let Some(n) = nodes.iter_mut().find(|n| n.node.id() == node) else {
                        continue;
                    };
                    // No SDO in stopped (CiA 301).
                    if n.nmt == NmtState::Stopped {
                        continue;
                    }
                    let now_us = start.elapsed().as_micros() as u64;
                    let heartbeat_before = n.comm.heartbeat_ms;
                    let (drive, app) = match n.node {
                        Node::Joint(j) => (plant.drive_mut(usize::from(j)), Some(&mut n.app)),
                        Node::ForceTorque => (None, None),
                    };
                    let mut objects = Objects {
                        device: device(n.node),
                        comm: &mut n.comm,
                        nmt: n.nmt,
                        drive,
                        app,
                        wrench: last_wrench,
                    };
                    let answer = n.sdo.handle(&data, &mut objects, now_us);
                    if n.comm.heartbeat_ms != heartbeat_before {
                        n.next_heartbeat = Instant::now();
                    }
                    if let Some(r) = answer {
                        send(
                            &mut port,
                            Message::SdoResponse {
                                node,
                                data: r.encode(),
                            },
                            &mut stats,
                        );
                    }
                }
                Message::Rpdo { joint, pdo } => {
                    let j = usize::from(joint);
                    let operational = nodes
                        .get(j)
                        .is_some_and(|n| n.nmt == NmtState::Operational && n.comm.rpdo1_active());
                    if let (Some(d), true) = (plant.drive_mut(j), operational) {
                        d.on_rpdo(&pdo);
                    }
                }
                Message::Sync(counter) => {
                    stats.syncs += 1;
                    for inj in &opts.injections {
                        match *inj {
                            Injection::Fault { joint, at, code } if at == stats.syncs => {
                                if let Some(d) = plant.drive_mut(joint) {
                                    d.inject_fault(code);
                                }
                            }
                            Injection::Mute { joint, at } if at == stats.syncs => {
                                if let Some(n) = nodes.get_mut(joint) {
                                    n.muted = true;
                                }
                            }
                            Injection::Exit { at } if at == stats.syncs => {
                                eprintln!("tandem plant: exiting at SYNC {at} (--inject exit)");
                                std::process::exit(3);
                            }
                            _ => {}
                        }
                    }
                    let t = plant.time();
                    let pose = plant.pose();
                    let vel = plant.velocity();
                    // Every drive steps (it is a machine, whatever its NMT
                    // state); only operational nodes send PDOs.
                    let answers = plant.sync(opts.dt, |_| true);
                    let (ip, iv) = plant.human().intended(t);
                    let (sp, sv) = plant.human().shake(t);
                    observer(&SyncState {
                        sync: stats.syncs,
                        t: plant.time(),
                        pose,
                        velocity: vel,
                        human_force: plant.human_force(),
                        intended: ip,
                        intended_velocity: iv,
                        hands: (
                            [ip[0] + sp[0], ip[1] + sp[1], ip[2] + sp[2]],
                            [iv[0] + sv[0], iv[1] + sv[1], iv[2] + sv[2]],
                        ),
                    });
                    for (j, answer) in answers.into_iter().enumerate() {
                        let (Some(n), Some((mut tpdo, emcy))) = (nodes.get(j), answer) else {
                            continue;
                        };
                        let tpdo_due =
                            n.nmt == NmtState::Operational && n.comm.tpdo1_due(stats.syncs);
                        // Which SYNC this answers (statusword bits 14–15), so the
                        // master can tell a late answer from an on-time one.
                        tpdo.statusword =
                            cia402::with_sync_echo(tpdo.statusword, counter.unwrap_or(0));
                        // EMCY first: a drive reports the fault as it happens,
                        // before its next TPDO (not in stopped, CiA 301).
                        if let (Some(e), false) = (emcy, n.nmt == NmtState::Stopped) {
                            send(
                                &mut port,
                                Message::Emcy {
                                    node: n.node,
                                    emcy: e,
                                },
                                &mut stats,
                            );
                        }
                        if !n.muted && tpdo_due {
                            send(
                                &mut port,
                                Message::Tpdo {
                                    joint: j as u8,
                                    pdo: tpdo,
                                },
                                &mut stats,
                            );
                        }
                    }
                    if let Some(n) = nodes.iter().find(|n| n.node == Node::ForceTorque) {
                        if n.nmt == NmtState::Operational && n.comm.tpdo1_due(stats.syncs) {
                            let w = ft.encode(&plant.sample());
                            last_wrench = Some(w);
                            if !n.muted {
                                send(&mut port, Message::Wrench(w), &mut stats);
                            }
                        }
                    }
                }
                _ => {}
            }
        }
        let now = Instant::now();
        let now_us = start.elapsed().as_micros() as u64;
        for n in &mut nodes {
            // Producer heartbeat (0x1017; 0 = off).
            if n.comm.heartbeat_ms > 0 && now >= n.next_heartbeat {
                send(
                    &mut port,
                    Message::Heartbeat {
                        node: n.node,
                        state: n.nmt,
                    },
                    &mut stats,
                );
                let period = Duration::from_millis(u64::from(n.comm.heartbeat_ms));
                n.next_heartbeat += period;
                if n.next_heartbeat < now {
                    n.next_heartbeat = now + period;
                }
            }
            // A segmented SDO transfer the client left.
            if let Some(r) = n.sdo.poll(now_us) {
                send(
                    &mut port,
                    Message::SdoResponse {
                        node: n.node.id(),
                        data: r.encode(),
                    },
                    &mut stats,
                );
            }
            // Consumer heartbeat (0x1016): the producer went silent.
            if let (Some((_, timeout)), Some(seen)) = (n.comm.consumer(), n.consumer_seen) {
                if now.duration_since(seen) > timeout {
                    n.consumer_seen = None;
                    let drive = match n.node {
                        Node::Joint(j) => plant.drive_mut(usize::from(j)),
                        Node::ForceTorque => None,
                    };
                    let emcy = drive
                        .and_then(|d| d.abort_connection(n.app.abort_option, emcy_code::HEARTBEAT))
                        .unwrap_or(Emergency {
                            code: emcy_code::HEARTBEAT,
                            // Error register bit 4: communication error.
                            register: 0x11,
                            manufacturer: [0; 5],
                        });
                    if n.nmt != NmtState::Stopped {
                        send(&mut port, Message::Emcy { node: n.node, emcy }, &mut stats);
                    }
                }
            }
        }
        if opts.duration.is_some_and(|d| start.elapsed() >= d)
            || opts
                .stop
                .as_ref()
                .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
        {
            break;
        }
    }
    Ok(stats)
}

/// A heartbeat from node `id`: every node whose consumer heartbeat
/// (0x1016) watches `id` is (re-)armed.
fn consumer_heard(nodes: &mut [NodeState], id: u8) {
    let now = Instant::now();
    for n in nodes {
        if n.comm.consumer().is_some_and(|(p, _)| p == id) {
            n.consumer_seen = Some(now);
        }
    }
}
