//! Target contention (seed 003 eq. 1–5, design §11): the winner is always an
//! eligible behaviour of highest activation, and a switch of winner never
//! makes the setpoint (x_d, ẋ_d, ẍ_d) jump — checked on the task stage alone
//! and on the whole kernel over random behaviour sets and partner pushes.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use proptest::prelude::*;
use tandem_hal::mock::{ConstantSensor, MockHal};
use tandem_hal::msg::{
    Behaviour, BehaviourSet, HostMessage, KernelState, Mode, OperatorCode, MAX_BEHAVIOURS,
};
use tandem_hal::Wrench;
use tandem_kernel::forest::format::crc32;
use tandem_kernel::intention::lstm::{body_len, HEADER_LEN, MAGIC, VERSION};
use tandem_kernel::intention::Network;
use tandem_kernel::setpoint::Setpoint;
use tandem_kernel::task::{TaskConfig, TaskStage};
use tandem_kernel::{Gantry, GantryConfig, Kernel, KernelConfig};

const H: usize = 4;

/// A TDLS table with hidden size 4 and weights from a seeded LCG, leaked to
/// `'static` (a test may keep a few).
fn network(seed: u64) -> Network<'static> {
    let mut bytes = vec![0u8; HEADER_LEN + body_len(H)];
    let mut s = seed;
    let n = body_len(H) / 8;
    for k in 0..n {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let r = ((s >> 11) as f64 / (1u64 << 53) as f64) * 4.0 - 2.0;
        // mean 0, scale 1 (k < 6), then the weights.
        let v = if k < 3 {
            0.0
        } else if k < 6 {
            1.0
        } else {
            r
        };
        bytes[HEADER_LEN + 8 * k..HEADER_LEN + 8 * k + 8].copy_from_slice(&v.to_le_bytes());
    }
    bytes[..4].copy_from_slice(&MAGIC);
    bytes[4..6].copy_from_slice(&VERSION.to_le_bytes());
    bytes[6] = 3;
    bytes[7] = 4;
    bytes[8..10].copy_from_slice(&(H as u16).to_le_bytes());
    let crc = crc32(&bytes[HEADER_LEN..]);
    bytes[12..16].copy_from_slice(&crc.to_le_bytes());
    let leaked: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    Network::from_bytes(leaked).unwrap()
}

#[derive(Debug, Clone)]
struct Entry {
    target: [f64; 3],
    t_i: f64,
    enabled: bool,
    contends: bool,
}

fn entry() -> impl Strategy<Value = Entry> {
    (
        prop::array::uniform3(-0.4..0.4f64),
        0.0..0.6f64,
        prop::bool::weighted(0.8),
        prop::bool::weighted(0.8),
    )
        .prop_map(|(target, t_i, enabled, contends)| Entry {
            target,
            t_i,
            enabled,
            contends,
        })
}

fn set(entries: &[Entry], sequence: u32, m_h: f64) -> BehaviourSet {
    let mut s = BehaviourSet {
        sequence,
        count: entries.len() as u8,
        mode: 255,
        human_weight: m_h,
        ..BehaviourSet::default()
    };
    for (i, e) in entries.iter().enumerate() {
        s.behaviours[i] = Behaviour {
            target: [
                e.target[0],
                e.target[1],
                e.target[2].clamp(-0.25, 0.45),
                0.0,
            ],
            task_influence: e.t_i,
            id: 10 + i as u32,
            enabled: e.enabled as u8,
            contends: e.contends as u8,
            reserved: [0; 2],
        };
    }
    s
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn the_winner_is_always_an_eligible_behaviour_of_highest_activation(
        entries in prop::collection::vec(entry(), 1..=MAX_BEHAVIOURS),
        m_h in 0.0..=1.0f64,
        seed in any::<u64>(),
        walk in prop::collection::vec((prop::array::uniform3(-0.02..0.02f64), prop::array::uniform3(-25.0..25.0f64)), 10..80),
    ) {
        let mut stage = TaskStage::new(TaskConfig { intention_divider: 1, ..TaskConfig::default() }).unwrap();
        stage.set_network(network(seed));
        let from = Setpoint::at_rest([0.0; 4]);
        stage.set(&set(&entries, 1, m_h), &from, |_| 1.0).unwrap();
        let mut ee = [0.0; 4];
        for (k, (step, force)) in walk.iter().enumerate() {
            for a in 0..3 { ee[a] += step[a]; }
            let f = [force[0], force[1], force[2], 0.0];
            if k == walk.len() / 2 {
                stage.mark_done(k % entries.len());
            }
            let w = stage.step(&ee, &f);
            let c = stage.candidates();
            let eligible: Vec<usize> = (0..c.len()).filter(|&i| c[i].eligible()).collect();
            match w {
                None => prop_assert!(eligible.is_empty()),
                Some(i) => {
                    prop_assert!(c[i].eligible(), "winner {i} not eligible");
                    for &j in &eligible {
                        prop_assert!(c[i].activation >= c[j].activation);
                    }
                }
            }
            for x in c {
                prop_assert!(x.activation.is_finite());
                prop_assert!((0.0..=1.0).contains(&x.accessibility));
                prop_assert!((0.0..=1.0).contains(&x.human_score));
            }
        }
    }
}

type K = Kernel<Gantry, 4>;

fn active(mode: Mode) -> (K, MockHal) {
    let mut cfg = KernelConfig::default();
    cfg.force.tare_samples = 10;
    cfg.mode = mode;
    cfg.task.intention_divider = 1;
    let mut k: K = Kernel::new(cfg, Gantry::new(GantryConfig::default()).unwrap()).unwrap();
    let mut h = MockHal {
        joints: tandem_hal::mock::IdealJoints::at(&[0.0, 0.0, 0.1, 0.0]),
        sensor: ConstantSensor::new(Wrench::from_array([0.0; 6])),
        ..MockHal::default()
    };
    for _ in 0..100 {
        k.tick(&mut h);
        if k.state() == KernelState::Ready {
            break;
        }
    }
    assert!(h.host.operator(OperatorCode::Enable, mode));
    k.tick(&mut h);
    assert_eq!(k.state(), KernelState::Active);
    (k, h)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn a_switch_of_winner_never_makes_the_setpoint_jump(
        entries in prop::collection::vec(entry(), 2..=6),
        m_h in 0.0..=1.0f64,
        seed in any::<u64>(),
        pushes in prop::collection::vec((prop::array::uniform2(-20.0..20.0f64), 100usize..600), 2..5),
        reweigh in prop::collection::vec(0.0..0.8f64, 6),
        proactive in any::<bool>(),
    ) {
        let mode = if proactive { Mode::Proactive } else { Mode::Passive };
        let (mut k, mut h) = active(mode);
        k.set_intention_network(network(seed));
        let mut entries = entries;
        for e in entries.iter_mut() {
            e.enabled = true;
            e.contends = true;
        }
        assert!(h.host.push(HostMessage::Behaviours(set(&entries, 1, m_h))));
        let limits = k.config().trajectory.limits;
        let mut last: Option<(u64, Setpoint)> = None;
        let mut tick = 0u64;
        let mut last_winner = None;
        let mut switches = 0;
        let mut restarts = 0u32;
        for (n, (push, ticks)) in pushes.iter().enumerate() {
            h.sensor.wrench.force[0] = push[0];
            h.sensor.wrench.force[1] = push[1];
            if n == 1 {
                // The working memory changes the task influences midway, and
                // gives one behaviour that is not winning an influence no
                // other can match (μ ≤ t_i + 1): a switch in every case.
                for (e, w) in entries.iter_mut().zip(reweigh.iter()) {
                    e.t_i = *w;
                }
                let winner = k.task().winner().unwrap_or(0);
                let other = (winner + 1) % entries.len();
                entries[other].t_i = 3.0;
                assert!(h.host.push(HostMessage::Behaviours(set(&entries, 2, m_h))));
            }
            for _ in 0..*ticks {
                let (x_c, v_c, a_c) = k.command();
                let report = k.tick(&mut h);
                prop_assert_eq!(k.state(), KernelState::Active);
                if report.restarted {
                    // Proactive mode leads again after it yielded: x_d
                    // restarts from the commanded state (design §12), so it
                    // continues the robot's motion instead of its own.
                    prop_assert!(proactive, "a restart in passive mode");
                    restarts += 1;
                    last = Some((tick, Setpoint { position: x_c, velocity: v_c, acceleration: a_c }));
                }
                let w = k.task().winner_id();
                if w != last_winner && last_winner.is_some() && w.is_some() {
                    switches += 1;
                }
                last_winner = w;
                let sp = k.setpoint();
                tick += 1;
                if let (Some((at, a)), Some(b)) = (last, sp) {
                    // One tick's Taylor bounds: x_d and ẋ_d continue by the
                    // trapezoid rule to within what a jerk-limited motion
                    // allows, ẍ_d changes by at most the jerk limit.
                    let dt = (tick - at) as f64 * 1e-3;
                    for (d, l) in limits.iter().enumerate() {
                        let j = l.jerk * 1.01;
                        let x_pred = a.position[d] + 0.5 * (a.velocity[d] + b.velocity[d]) * dt;
                        let v_pred = a.velocity[d] + 0.5 * (a.acceleration[d] + b.acceleration[d]) * dt;
                        prop_assert!((b.position[d] - x_pred).abs() <= j * dt * dt * dt + 1e-12,
                            "x_d jumps on axis {d}: {a:?} -> {b:?}");
                        prop_assert!((b.velocity[d] - v_pred).abs() <= j * dt * dt + 1e-12,
                            "xdot_d jumps on axis {d}: {a:?} -> {b:?}");
                        prop_assert!((b.acceleration[d] - a.acceleration[d]).abs() <= j * dt + 1e-9,
                            "xddot_d jumps on axis {d}: {a:?} -> {b:?}");
                    }
                }
                if let Some(b) = sp {
                    last = Some((tick, b));
                }
            }
        }
        // The telemetry names the winner the stage chose.
        let t = k.telemetry();
        prop_assert_eq!(t.winner_id, k.task().winner_id().unwrap_or(u32::MAX));
        prop_assert!(switches >= 1, "no switch happened");
        prop_assert!(restarts <= switches + pushes.len() as u32, "{restarts} restarts");
    }
}

#[test]
fn the_nearest_target_wins_without_guidance_and_a_heavier_task_influence_overrides_it() {
    let (mut k, mut h) = active(Mode::Proactive);
    let near = Entry {
        target: [0.05, 0.0, 0.1],
        t_i: 0.0,
        enabled: true,
        contends: true,
    };
    let far = Entry {
        target: [0.3, 0.3, 0.1],
        t_i: 0.0,
        enabled: true,
        contends: true,
    };
    assert!(h.host.push(HostMessage::Behaviours(set(
        &[far.clone(), near.clone()],
        1,
        0.4
    ))));
    for _ in 0..10 {
        k.tick(&mut h);
    }
    // a_i alone (no network: s_h = 0): the near one (index 1, id 11).
    assert_eq!(k.task().winner_id(), Some(11));
    assert_eq!(k.telemetry().target, 1);
    let a = k.task().candidates()[1].accessibility;
    let d = k.task().candidates()[1].distance;
    assert!(
        (a - (1.0 - d)).abs() < 1e-12,
        "eq. 4 with d_MAX = 1 m: {a} vs {d}"
    );
    // μ = t_i + (1 − m_h) a: give the far one t_i = 0.6.
    let far2 = Entry { t_i: 0.6, ..far };
    assert!(h
        .host
        .push(HostMessage::Behaviours(set(&[far2, near], 2, 0.4))));
    for _ in 0..10 {
        k.tick(&mut h);
    }
    assert_eq!(k.task().winner_id(), Some(10));
    let c = &k.task().candidates()[0];
    assert!((c.activation - (0.6 + 0.6 * c.accessibility)).abs() < 1e-12);
    assert_eq!(k.telemetry().winner_id, 10);
    // The robot heads there and reaches it; then it is out of contention.
    for _ in 0..6000 {
        k.tick(&mut h);
        if k.task().candidates()[0].done {
            break;
        }
    }
    assert!(k.task().candidates()[0].done, "far target reached");
    for _ in 0..10 {
        k.tick(&mut h);
    }
    assert_eq!(k.task().winner_id(), Some(11), "the other one next");
}

#[test]
fn a_bad_set_is_refused_whole_and_counted() {
    let (mut k, mut h) = active(Mode::Passive);
    let e = Entry {
        target: [0.1, 0.0, 0.1],
        t_i: 0.0,
        enabled: true,
        contends: true,
    };
    let mut bad = set(&[e.clone(), e.clone()], 1, 0.4);
    bad.behaviours[1].id = bad.behaviours[0].id;
    assert!(h.host.push(HostMessage::Behaviours(bad)));
    let mut nan = set(std::slice::from_ref(&e), 2, 0.4);
    nan.behaviours[0].target[1] = f64::NAN;
    assert!(h.host.push(HostMessage::Behaviours(nan)));
    assert!(h.host.push(HostMessage::Behaviours(set(
        std::slice::from_ref(&e),
        3,
        1.5
    ))));
    let mut mode = set(&[e], 4, 0.4);
    mode.mode = 9;
    assert!(h.host.push(HostMessage::Behaviours(mode)));
    k.tick(&mut h);
    assert_eq!(k.counters().host_rejects, 4);
    assert!(!k.task().active());
}
