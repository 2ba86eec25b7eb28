//! Evidence for the trust module (issue 4, design §7): fixed points of eq. 10,
//! the wrapped vs raw angle difference, shaking, stops, staleness, bad input,
//! and a property test over arbitrary summaries.
// Test and measurement code: unwraps, indexing and panics are fine here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::f64::consts::PI;

use proptest::prelude::*;
use tandem_kernel::hal::msg::VisionSummary;
use tandem_kernel::hal::{Duration, Instant};
use tandem_kernel::trust::{
    AngleDifference, Discriminant, FirstFrame, GateConfig, GatePolicy, GateReason, ModelConfig,
    NullCause, PerformanceTerm, TrustConfig, TrustStage, VisionReject,
};

/// The fixed point of T = 1 − 1/(½T + ½C + 1) in closed form: multiplying
/// out gives T² + (1 + C)T − C = 0.
fn fixed_point(c: f64) -> f64 {
    (-(1.0 + c) + ((1.0 + c) * (1.0 + c) + 4.0 * c).sqrt()) / 2.0
}

/// A small deterministic normal generator (xorshift64* + Box–Muller).
struct Noise(u64);
impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self, sigma: f64) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        sigma * (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    }
}

const FRAME_NS: u64 = 33_333_333;

/// A clean summary for frame `k` moving in direction `dir` at 120 px/s.
fn frame(k: u32, dir: f64) -> VisionSummary {
    let dir = (dir + PI).rem_euclid(2.0 * PI) - PI; // into [−π, π)
    let speed = 120.0;
    VisionSummary {
        stamp: Instant::from_nanos(1_000_000_000 + k as u64 * FRAME_NS),
        sequence: k,
        tracked: 50,
        inliers: 45,
        moving: 1,
        reserved: [0; 3],
        mean_flow: [speed * dir.cos(), speed * dir.sin()],
        mean_direction: dir,
        coherence: 0.97,
    }
}

fn arrival(m: &VisionSummary) -> Instant {
    Instant::from_nanos(m.stamp.as_nanos() + 2_000_000)
}

fn stage(model: ModelConfig) -> TrustStage {
    TrustStage::new(TrustConfig {
        model,
        ..TrustConfig::default()
    })
    .unwrap()
}

/// Run directions through a stage; return T after each frame.
fn run(stage: &mut TrustStage, dirs: &[f64]) -> Vec<f64> {
    dirs.iter()
        .enumerate()
        .map(|(k, &d)| {
            let m = frame(k as u32, d);
            stage.on_vision(&m, arrival(&m)).update.trust
        })
        .collect()
}

fn noisy_leftward(n: usize, sigma: f64, seed: u64) -> Vec<f64> {
    let mut g = Noise(seed);
    (0..n).map(|_| PI + g.normal(sigma)).collect()
}

#[test]
fn steady_rightward_converges_to_0_281() {
    let mut s = stage(ModelConfig::default());
    let t = run(&mut s, &[0.0; 200]);
    let expect = (17f64.sqrt() - 3.0) / 4.0;
    assert!((expect - 0.281).abs() < 5e-4);
    assert!((fixed_point(0.5) - expect).abs() < 1e-15);
    assert!((t[199] - expect).abs() < 1e-12, "{}", t[199]);
    // Monotone rise from 0 (first frame sets the reference direction).
    assert_eq!(t[0], 0.0);
    assert!(t.windows(2).all(|w| w[1] >= w[0]));
}

#[test]
fn steady_leftward_with_noise_converges_to_sqrt2_minus_1() {
    // σ = 0.2 rad on Ō, as in design §7's check: Ō flips between +π and −π.
    let dirs = noisy_leftward(400, 0.2, 7);
    let flips = dirs
        .windows(2)
        .filter(|w| (w[0] > PI) != (w[1] > PI))
        .count();
    assert!(flips > 100, "the noise must cross ±π often ({flips})");
    let mut s = stage(ModelConfig::default());
    let t = run(&mut s, &dirs);
    let tail = &t[50..];
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    // C̃ = 1 − |ε|/2π ≈ 0.975 on average here, fixed point ≈ 0.409; the
    // noiseless fixed point is √2 − 1.
    assert!((fixed_point(1.0) - (2f64.sqrt() - 1.0)).abs() < 1e-15);
    assert!((mean - (2f64.sqrt() - 1.0)).abs() < 0.01, "mean {mean}");
    assert!(tail.iter().all(|&x| x > 0.39), "never drops");
    // Noiseless leftward reaches √2 − 1 to rounding.
    let mut s = stage(ModelConfig::default());
    let t = run(&mut s, &[PI; 200]);
    assert!((t[199] - (2f64.sqrt() - 1.0)).abs() < 1e-12);
}

#[test]
fn raw_difference_zeroes_noisy_leftward_trust_wrapped_does_not() {
    let dirs = noisy_leftward(400, 0.2, 11);
    let raw = ModelConfig {
        difference: AngleDifference::Raw,
        ..ModelConfig::default()
    };
    let t_raw = run(&mut stage(raw), &dirs);
    let t_wrapped = run(&mut stage(ModelConfig::default()), &dirs);
    let zeros = |t: &[f64]| t.iter().skip(1).filter(|&&x| x == 0.0).count();
    // design §7: about half the samples (24 of 50 there).
    let z_raw = zeros(&t_raw);
    assert!(z_raw > 120 && z_raw < 280, "raw zeroes {z_raw} of 399");
    assert_eq!(zeros(&t_wrapped), 0);
    // The same data with the raw difference on a 50-sample window, as design §7 checked.
    let z50 = t_raw.iter().skip(1).take(50).filter(|&&x| x == 0.0).count();
    assert!((15..=35).contains(&z50), "{z50} of 50");
}

#[test]
fn literal_eq9_jumps_at_pi_and_halves_leftward_trust() {
    // Why the default evaluates eq. 9 on its continuous branch: with
    // Ō ∈ (−π, π] as printed, C̃ flips between ≈ 1 and ≈ 0 on the noise.
    let dirs = noisy_leftward(400, 0.2, 5);
    let lit = ModelConfig {
        performance: PerformanceTerm::Intention,
        ..ModelConfig::default()
    };
    let t = run(&mut stage(lit), &dirs);
    let mean = t[50..].iter().sum::<f64>() / 350.0;
    assert!(mean < 0.33, "literal mean {mean}");
    // Rightward, both agree.
    let a = run(&mut stage(lit), &[0.0; 100]);
    let b = run(&mut stage(ModelConfig::default()), &[0.0; 100]);
    assert_eq!(a, b);
}

#[test]
fn coherence_term_is_direction_independent() {
    let coh = ModelConfig {
        performance: PerformanceTerm::Coherence,
        ..ModelConfig::default()
    };
    let right = run(&mut stage(coh), &[0.0; 200]);
    let left = run(&mut stage(coh), &[PI; 200]);
    assert_eq!(right, left);
    assert!((right[199] - fixed_point(0.97)).abs() < 1e-12);
}

#[test]
fn shaking_keeps_trust_zero_and_gate_closed() {
    for policy in [GatePolicy::Hysteresis, GatePolicy::SeedStrict] {
        let cfg = TrustConfig {
            gate: GateConfig {
                policy,
                ..GateConfig::default()
            },
            ..TrustConfig::default()
        };
        let mut s = TrustStage::new(cfg).unwrap();
        let mut g = Noise(3);
        for k in 0..300u32 {
            // Reversal every frame, with noise, around a lateral axis.
            let dir = if k % 2 == 0 { 0.0 } else { PI } + g.normal(0.3);
            let m = frame(k, dir);
            let r = s.on_vision(&m, arrival(&m));
            assert_eq!(r.update.trust, 0.0, "{policy:?} frame {k}");
            assert!(!r.gate.open);
            for _ in 0..33 {
                assert_eq!(s.step(), 0.0);
            }
        }
        assert_eq!(s.follow(&[0.3, 0.0, 0.0, 0.0]), [0.0; 4]);
    }
}

#[test]
fn a_stop_drops_trust_to_zero_within_one_update() {
    let mut s = stage(ModelConfig::default());
    run(&mut s, &[0.0; 30]);
    assert!(s.gate().is_open());
    let mut m = frame(30, 0.0);
    m.moving = 0;
    let r = s.on_vision(&m, arrival(&m));
    assert_eq!(r.update.trust, 0.0);
    assert_eq!(
        r.update.discriminant,
        Discriminant::Null(NullCause::Stopped)
    );
    assert!(!r.gate.open && r.gate.changed);
    assert_eq!(r.gate.reason, GateReason::Stopped);
    // A "moving" frame whose flow is below the minimum speed is a stop too.
    let mut s = stage(ModelConfig::default());
    run(&mut s, &[0.0; 30]);
    let mut m = frame(30, 0.0);
    m.mean_flow = [0.5, 0.0];
    assert_eq!(s.on_vision(&m, arrival(&m)).update.trust, 0.0);
}

#[test]
fn stale_vision_closes_the_gate_within_the_timeout() {
    let mut s = stage(ModelConfig::default());
    run(&mut s, &[0.0; 30]);
    assert!(s.gate().is_open());
    let last = frame(29, 0.0).stamp;
    let timeout = TrustConfig::default().vision.stale_timeout;
    // The kernel polls at 200 Hz from the last frame on.
    let mut closed_at = None;
    for k in 1..200u64 {
        let now = Instant::from_nanos(last.as_nanos() + k * 5_000_000);
        if let Some(r) = s.poll(now) {
            assert_eq!(r.update.trust, 0.0);
            assert_eq!(r.gate.reason, GateReason::Stale);
            closed_at = Some(now);
            break;
        }
        assert!(s.gate().is_open(), "closed early at {k}");
    }
    let at = closed_at.expect("gate closed");
    let age = at.saturating_since(last);
    assert!(
        age > timeout && age <= Duration::from_nanos(timeout.as_nanos() + 5_000_000),
        "{age:?}"
    );
    assert!(!s.gate().is_open());
    // Only once, and one stale period however long it lasts.
    assert_eq!(s.stale_periods(), 1);
    for k in 1..100u64 {
        assert!(s
            .poll(Instant::from_nanos(at.as_nanos() + k * 5_000_000))
            .is_none());
    }
    assert_eq!(s.stale_periods(), 1);
    let mut t = tandem_hal::msg::Telemetry::default();
    s.write_telemetry(&mut t);
    assert_eq!(t.gate_stale_periods, 1);
    // The gain ramps to zero and the robot holds.
    for _ in 0..1000 {
        s.step();
    }
    assert!(s.gate().holding());
    // A valid frame ends the period; the next silence is a second one.
    let m = frame(30, 0.0);
    let _ = s.on_vision(&m, arrival(&m));
    let later = (1..200u64)
        .map(|k| Instant::from_nanos(m.stamp.as_nanos() + k * 5_000_000))
        .find(|now| s.poll(*now).is_some());
    assert!(later.is_some(), "stale again");
    assert_eq!(s.stale_periods(), 2);
}

#[test]
fn a_restarted_camera_closes_the_gate_once_and_earns_it_back() {
    let mut s = stage(ModelConfig::default());
    for k in 0..30u32 {
        let m = frame(k, 0.0);
        s.on_vision(&m, arrival(&m));
    }
    assert!(s.gate().is_open());
    // The camera node restarts: its sequence starts at 0 again, its stamps
    // go on. Without resynchronising, every frame until sequence 30 would
    // be refused (and the gate stay shut for 30 frames; for hours of frames
    // after a long run).
    let mut reopened = None;
    for j in 0..20u32 {
        let mut m = frame(30 + j, 0.0);
        m.sequence = j;
        let r = s.on_vision(&m, arrival(&m));
        if j == 0 {
            assert!(r.sample.is_none(), "the restart frame is refused");
            assert!(!r.gate.open, "and closes the gate");
        } else if r.gate.open {
            reopened.get_or_insert(j);
        }
    }
    // Accepted again from the next frame on: opens as a fresh start does
    // (frame 4 of the new stream).
    assert_eq!(reopened, Some(5));
}

#[test]
fn a_smooth_partner_opens_the_gate_and_the_gain_ramps_to_one() {
    let mut s = stage(ModelConfig::default());
    let mut opened = None;
    for k in 0..60u32 {
        let m = frame(k, 0.0);
        if s.on_vision(&m, arrival(&m)).gate.changed {
            opened.get_or_insert(k);
        }
        for _ in 0..33 {
            s.step();
        }
    }
    // T = 0, 0.2, 0.259, 0.275, 0.279: ≥ 0.25 on frames 2, 3 and 4 → opens
    // on frame 4 with the default 3 confirmations.
    assert_eq!(opened, Some(4));
    assert_eq!(s.gate().reason(), GateReason::TrustConfirmed);
    assert!((s.gate().follow_gain() - 1.0).abs() < 1e-12);
    assert_eq!(s.follow(&[0.3, -0.1, 0.0, 0.0]), [0.3, -0.1, 0.0, 0.0]);
}

#[test]
fn three_confirmations_keep_a_6hz_shake_out_in_every_camera_phase() {
    // A 6 Hz lateral shake seen at 30 fps: runs of 2–3 frames per direction
    // (83 ms half periods, 33 ms frames). Leftward frames give T = 1/3, 0.4
    // on the first continuous updates (the first frame of a run is not
    // continuous). How many frames of a run fall in one half period depends
    // on the camera's phase: try 40 phases across a frame. Two confirmations
    // (design §7 as written) open the gate in most phases; three in none,
    // since a run of 2–3 frames has at most 2 continuous updates. This holds
    // for a camera with a steady frame rate only: frames that arrive in a
    // burst (a camera catching up) give extra updates.
    let dirs = |phase: f64| -> Vec<f64> {
        (1..300)
            .map(|k| {
                let t = k as f64 / 30.0 + phase;
                let d = (2.0 * PI * 6.0 * t).sin() - (2.0 * PI * 6.0 * (t - 1.0 / 30.0)).sin();
                if d > 0.0 {
                    0.0
                } else {
                    PI
                }
            })
            .collect()
    };
    let opens = |confirm: u8, phase: f64| {
        let cfg = TrustConfig {
            gate: GateConfig {
                confirm,
                ..GateConfig::default()
            },
            ..TrustConfig::default()
        };
        let mut s = TrustStage::new(cfg).unwrap();
        dirs(phase)
            .iter()
            .enumerate()
            .filter(|(k, &d)| {
                let m = frame(*k as u32, d);
                s.on_vision(&m, arrival(&m)).gate.open
            })
            .count()
    };
    let phases: Vec<f64> = (0..40).map(|i| i as f64 / 40.0 / 30.0).collect();
    let phases_opening = |confirm: u8| phases.iter().filter(|&&p| opens(confirm, p) > 0).count();
    assert!(phases_opening(2) > 20, "{}", phases_opening(2));
    assert_eq!(phases_opening(3), 0);
    assert_eq!(GateConfig::default().confirm, 3);
}

#[test]
fn seed_strict_shuts_assistance_off_once_trust_converges() {
    let cfg = TrustConfig {
        gate: GateConfig {
            policy: GatePolicy::SeedStrict,
            ..GateConfig::default()
        },
        ..TrustConfig::default()
    };
    let mut s = TrustStage::new(cfg).unwrap();
    let mut open = Vec::new();
    for k in 0..200u32 {
        let m = frame(k, 0.0);
        open.push(s.on_vision(&m, arrival(&m)).gate.open);
    }
    assert!(open[1], "opens while T rises");
    assert!(!open[199], "closed once T has converged");
    assert_eq!(s.gate().reason(), GateReason::NotRising);
}

#[test]
fn every_kind_of_bad_input_is_rejected_counted_and_nulls_trust() {
    type Corrupt = fn(&mut VisionSummary);
    let cases: [(Corrupt, VisionReject); 9] = [
        (
            |m| m.mean_flow = [f64::NAN, 0.0],
            VisionReject::NonFiniteFlow,
        ),
        (
            |m| m.mean_flow = [0.0, f64::NEG_INFINITY],
            VisionReject::NonFiniteFlow,
        ),
        (|m| m.inliers = 0, VisionReject::NoPoints),
        (|m| m.tracked = 0, VisionReject::NoPoints),
        (|m| m.inliers = 99, VisionReject::InliersExceedTracked),
        (
            |m| m.mean_direction = 4.0,
            VisionReject::DirectionOutOfRange,
        ),
        (
            |m| m.stamp = Instant::from_nanos(5),
            VisionReject::TimestampBackwards,
        ),
        (|m| m.sequence -= 1, VisionReject::DuplicateSequence),
        (|m| m.sequence += 3, VisionReject::MissingSequence),
    ];
    for (i, (corrupt, reason)) in cases.iter().enumerate() {
        let mut s = stage(ModelConfig::default());
        run(&mut s, &[0.0; 30]);
        assert!(s.trust() > 0.28 && s.gate().is_open());
        let mut m = frame(30, 0.0);
        corrupt(&mut m);
        let r = s.on_vision(&m, arrival(&m));
        assert_eq!(
            r.update.discriminant,
            Discriminant::Null(NullCause::Rejected(*reason)),
            "case {i}"
        );
        assert_eq!(r.update.trust, 0.0, "case {i}");
        assert!(!r.gate.open, "case {i}");
        assert_eq!(r.gate.reason, GateReason::Rejected);
        assert_eq!(s.validator().rejects().get(*reason), 1, "case {i}");
        assert_eq!(s.telemetry().rejects, 1);
        // Telemetry carries the count under the reason's code, and only there.
        let mut t = tandem_hal::msg::Telemetry::default();
        s.write_telemetry(&mut t);
        for (code, n) in t.vision_rejects.iter().enumerate() {
            let want = u32::from(code == reason.code() as usize);
            assert_eq!(*n, want, "case {i}, code {code}");
        }
    }
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -1e3..1e3f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => -4.0..4.0f64,
        1 => any::<f64>(),
    ]
}

prop_compose! {
    fn any_summary()(
        stamp in 0u64..2_000_000_000, sequence in 0u32..400, tracked in 0u32..60, inliers in 0u32..60,
        moving in prop_oneof![4 => 0u8..2, 1 => any::<u8>()],
        u in any_f64(), v in any_f64(), dir in any_f64(), coherence in any_f64(),
    ) -> VisionSummary {
        VisionSummary {
            stamp: Instant::from_nanos(stamp), sequence, tracked, inliers, moving, reserved: [0; 3],
            mean_flow: [u, v], mean_direction: dir, coherence,
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Arbitrary summaries (mixed with valid ones) never make T non-finite
    /// or leave [0, 1); the gain stays in [0, 1]; a rejected summary never
    /// raises T.
    #[test]
    fn arbitrary_summaries_keep_trust_bounded(
        msgs in proptest::collection::vec((any_summary(), any::<bool>(), 0u64..400_000_000), 1..80),
        w_h in 0.0..=1.0f64,
        perf in 0usize..3, raw in any::<bool>(), strict in any::<bool>(),
    ) {
        let model = ModelConfig {
            w_h, w_p: 1.0 - w_h,
            performance: [PerformanceTerm::IntentionSymmetric, PerformanceTerm::Intention, PerformanceTerm::Coherence][perf],
            difference: if raw { AngleDifference::Raw } else { AngleDifference::Wrapped },
            first_frame: if strict { FirstFrame::Continuous } else { FirstFrame::Reference },
        };
        let gate = GateConfig { policy: if strict { GatePolicy::SeedStrict } else { GatePolicy::Hysteresis }, ..GateConfig::default() };
        let mut s = TrustStage::new(TrustConfig { model, gate, ..TrustConfig::default() }).unwrap();
        let mut now = 0u64;
        for (k, (m, valid, lag)) in msgs.iter().enumerate() {
            // Half the time a valid frame continues the stream, so T can grow.
            let m = if *valid { frame(k as u32 + 1000, m.mean_direction.clamp(-3.0, 3.0)) } else { *m };
            now = now.max(m.stamp.as_nanos()) + lag;
            let before = s.trust();
            let r = s.on_vision(&m, Instant::from_nanos(now));
            let t = r.update.trust;
            prop_assert!(t.is_finite() && (0.0..1.0).contains(&t), "T = {t}");
            if r.sample.is_none() {
                prop_assert!(t <= before);
                prop_assert_eq!(t, 0.0);
            }
            let _ = s.poll(Instant::from_nanos(now));
            for _ in 0..5 {
                let g = s.step();
                prop_assert!(g.is_finite() && (0.0..=1.0).contains(&g), "g = {g:e}");
            }
            let tel = s.telemetry();
            prop_assert!(tel.trust.is_finite() && (0.0..1.0).contains(&tel.trust));
            prop_assert!(s.follow(&[1.0, 1.0, 0.0, 0.0]).iter().all(|x| x.is_finite()));
        }
    }
}
