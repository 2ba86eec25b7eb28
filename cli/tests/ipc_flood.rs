//! A flood of malformed messages on one host-link channel delays no other
//! channel: for every ordered pair of inbound channels (flooded, quiet), the
//! real kernel (`Kernel::tick` over the iceoryx2 host link, mock clock,
//! sensor and joints) accepts every valid message of the quiet channel in
//! the tick it was published, while the flooded channel delivers at most its
//! per-tick budget (20 ordered pairs of the five channels). The criterion is the kernel's own ticks, not wall time:
//! each message is published before the tick that must read it.
//!
//! The flood rates: 3 malformed messages per 1 ms tick (the 3 kHz case the
//! issue reported, where 43 of 45 vision summaries were never accepted), and
//! 12 per tick, three times the channel budget.

use tandem_hal::mock::{ConstantSensor, IdealJoints, StepClock};
use tandem_hal::msg::{
    Behaviour, BehaviourSet, HandoverCues, Mode, OperatorCode, OperatorCommand, PlannerMessage,
    Telemetry, VisionSummary, HOST_CHANNELS,
};
use tandem_hal::{Duration, Parts};
use tandem_hostio::link::{
    monotonic_now, Channel, Endpoint, HostLinkConfig, IoxHostLink, IpcConfig, Limits, Sender,
    DEFAULT_CHANNEL_BUDGET,
};
use tandem_kernel::{Gantry, GantryConfig, Kernel, KernelConfig};

mod common;

const CHANNELS: [Channel; HOST_CHANNELS] = [
    Channel::Operator,
    Channel::Planner,
    Channel::Handover,
    Channel::Vision,
    Channel::Behaviours,
];

/// Where `Telemetry::link` and `LinkStats` count `channel`.
fn slot(channel: Channel) -> usize {
    CHANNELS.iter().position(|c| *c == channel).unwrap()
}

/// One publisher per channel type.
enum Pub {
    Operator(Sender<OperatorCommand>),
    Planner(Sender<PlannerMessage>),
    Handover(Sender<HandoverCues>),
    Vision(Sender<VisionSummary>),
    Behaviours(Sender<BehaviourSet>),
}

impl Pub {
    fn open(ep: &Endpoint, channel: Channel) -> Pub {
        match channel {
            Channel::Operator => Pub::Operator(ep.sender(channel).unwrap()),
            Channel::Planner => Pub::Planner(ep.sender(channel).unwrap()),
            Channel::Handover => Pub::Handover(ep.sender(channel).unwrap()),
            Channel::Behaviours => Pub::Behaviours(ep.sender(channel).unwrap()),
            _ => Pub::Vision(ep.sender(channel).unwrap()),
        }
    }

    /// Publish message number `seq`, valid or malformed (each channel's own
    /// kind of malformed: an unknown code, a NaN).
    fn send(&mut self, seq: u32, valid: bool) {
        let stamp = monotonic_now();
        let sent = match self {
            Pub::Operator(s) => s.send(&OperatorCommand {
                sequence: seq,
                code: if valid {
                    OperatorCode::SetMode as u8
                } else {
                    200
                },
                mode: Mode::Guided as u8,
                reserved: [0; 2],
            }),
            Pub::Planner(s) => s.send(&PlannerMessage {
                stamp,
                sequence: seq,
                mode: if valid { Mode::Guided as u8 } else { 77 },
                ..PlannerMessage::default()
            }),
            Pub::Handover(s) => s.send(&HandoverCues {
                stamp,
                sequence: seq,
                is_holding_object: 1,
                arm_extended: 1,
                palm_downward: 0,
                held_at_end: 1,
                force: if valid { 0.8 } else { f64::NAN },
            }),
            Pub::Vision(s) => s.send(&VisionSummary {
                stamp,
                sequence: seq,
                tracked: 40,
                inliers: 38,
                moving: 1,
                reserved: [0; 3],
                mean_flow: [if valid { -100.0 } else { f64::NAN }, 2.0],
                mean_direction: 2.0f64.atan2(-100.0),
                coherence: 0.95,
            }),
            Pub::Behaviours(s) => {
                let mut set = BehaviourSet {
                    stamp,
                    sequence: seq,
                    count: 1,
                    mode: 255,
                    human_weight: if valid { 0.4 } else { f64::NAN },
                    ..BehaviourSet::default()
                };
                set.behaviours[0] = Behaviour {
                    target: [0.2, 0.1, 0.05, 0.0],
                    task_influence: 0.1,
                    id: 1,
                    enabled: 1,
                    contends: 1,
                    reserved: [0; 2],
                };
                s.send(&set)
            }
        };
        sent.unwrap();
    }
}

type Hal = Parts<StepClock, ConstantSensor, IdealJoints, IoxHostLink>;

fn run_pair(flooded: Channel, quiet: Channel, per_tick: u32) {
    let inst = common::instance("flood");
    let ipc = IpcConfig::new(&inst).unwrap();
    // Stamps are checked against the wall clock; a generous age keeps a
    // descheduled test thread from turning into a rejection.
    let config = HostLinkConfig {
        limits: Limits {
            max_age: Duration::from_millis(60_000),
            ..Limits::default()
        },
        ..HostLinkConfig::default()
    };
    let host = IoxHostLink::open(&ipc, config).unwrap();
    let publishers = Endpoint::open(&ipc, "tandem-flood-test").unwrap();
    let mut flood = Pub::open(&publishers, flooded);
    let mut valid = Pub::open(&publishers, quiet);
    let telemetry = publishers
        .receiver::<Telemetry>(Channel::Telemetry)
        .unwrap();
    let mut hal: Hal = Parts {
        clock: StepClock::default(),
        sensor: ConstantSensor::default(),
        joints: IdealJoints::at(&[0.1, -0.2, 0.05, 0.3]),
        host,
    };
    let mut kernel: Kernel<Gantry, 4> = Kernel::new(
        KernelConfig::default(),
        Gantry::new(GantryConfig::default()).unwrap(),
    )
    .unwrap();
    let (f, q) = (slot(flooded), slot(quiet));
    let (mut flood_seq, mut valid_seq) = (0u32, 0u32);
    let ticks = 400;
    for tick in 0..ticks {
        for _ in 0..per_tick {
            flood.send(flood_seq, false);
            flood_seq += 1;
        }
        // 30 Hz next to the 1 kHz tick: every 33rd tick.
        let sent_valid = tick % 33 == 0;
        if sent_valid {
            valid.send(valid_seq, true);
            valid_seq += 1;
        }
        let rejected_before = hal.host.stats().rejected_total();
        kernel.tick(&mut hal);
        let s = hal.host.stats();
        let counters = [s.operator, s.planner, s.handover, s.vision, s.behaviours];
        assert_eq!(
            counters[q].accepted,
            u64::from(valid_seq),
            "{} flooded by {} at {per_tick}/tick: valid message {} not read in tick {tick}",
            quiet.name(),
            flooded.name(),
            valid_seq.saturating_sub(1),
        );
        assert_eq!(counters[q].rejected_total(), 0, "{:?}", counters[q]);
        let rejected_now = s.rejected_total() - rejected_before;
        assert!(
            rejected_now <= u64::from(DEFAULT_CHANNEL_BUDGET),
            "{} delivered {rejected_now} in one tick",
            flooded.name()
        );
        // The kernel counted each rejection the link reported to it.
        assert_eq!(
            u64::from(kernel.counters().host_rejects),
            s.rejected_total(),
            "tick {tick}"
        );
        // The kernel leaves the link's counters to the link.
        assert_eq!(kernel.telemetry().link, [Default::default(); HOST_CHANNELS]);
        // The sample the link published carries them, as of this tick.
        let mut last = None;
        while let Some(r) = telemetry.receive().unwrap() {
            last = Some(r.payload);
        }
        let t = last.expect("telemetry published this tick");
        assert_eq!(t.tick, tick);
        for (i, c) in counters.iter().enumerate() {
            assert_eq!(u64::from(t.link[i].accepted), c.accepted, "tick {tick}");
            assert_eq!(u64::from(t.link[i].rejected), c.rejected_total());
            assert_eq!(u64::from(t.link[i].lost), c.lost);
        }
        let by_reason: u64 = t.link_rejects.iter().map(|n| u64::from(*n)).sum();
        assert_eq!(by_reason, s.rejected_total());
    }
    let s = hal.host.stats();
    let counters = [s.operator, s.planner, s.handover, s.vision, s.behaviours];
    assert!(counters[f].rejected_total() > 0, "the flood arrived");
    assert_eq!(counters[f].accepted, 0);
    assert_eq!(u64::from(valid_seq), counters[q].accepted);
}

#[test]
fn a_flood_on_one_channel_delays_no_other_channel() {
    for flooded in CHANNELS {
        for quiet in CHANNELS {
            if flooded != quiet {
                run_pair(flooded, quiet, 3);
            }
        }
    }
}

#[test]
fn a_flood_above_the_budget_is_capped_per_tick() {
    // Vision is what the issue lost; the operator flood is what caused it.
    run_pair(
        Channel::Operator,
        Channel::Vision,
        3 * DEFAULT_CHANNEL_BUDGET,
    );
    run_pair(
        Channel::Vision,
        Channel::Planner,
        3 * DEFAULT_CHANNEL_BUDGET,
    );
}
