//! Hand-over trust (seed 001 eq. 1–6, Table III, design §7).
//!
//! Symbols:
//!
//! * C_i ∈ {0, 1}: the cues of seed 001 Table I — `is_holding_object`, and
//!   the k = 3 pose cues `arm_extended`, `palm_downward`, `held_at_end`;
//! * b(s) = ΣC_i / k, the belief of the current state (eq. 1);
//! * B(s') = (O/pr) · ΣC_i / k, the belief that the human holds the object
//!   with the intention to deliver (state s₂), after the Bayes update of
//!   eq. 2–4; O/pr = O(s', a, z) / pr(z | a, b) is the observation likelihood
//!   over its normaliser, 1 by default ([`HandoverConfig::observation_ratio`]);
//!   as in the seed, B is not capped (so with O/pr > 1 it can exceed 1;
//!   [`HandoverConfig::cap_belief`] caps it);
//! * z ∈ [0, 1]: the normalised grip force (the observation);
//! * τ = z · B(s')  (eq. 5–6).
//!
//! Not holding, or z outside [0, 1], grades the trust [`TrustLevel::TooLow`]
//! with no belief computed. Otherwise the levels (design §7, reproducing seed
//! 001 Table III) are very low < 0.4 ≤ low < 0.5 ≤ high < 0.75 ≤ very high,
//! and the robot grabs (a₀) at high or above, else recedes (a₁).
//!
//! States (seed 001 §III-B): s₀ no one holds the object, s₁ the human holds
//! it with no intention to deliver, s₂ … with the intention to deliver,
//! s₃ the robot holds it, s₄ the robot does not hold it (it receded),
//! s₅ terminal. [`HandoverEpisode`] tracks them: s₀ while nothing is held;
//! s₁/s₂ while the human holds (s₂ when B(s') ≥ ½); a grab moves to s₃, a
//! recede from s₁/s₂ to s₄; s₃ → s₅ when the human lets go (hand-over
//! done); s₄ stays while the cues still grade recede (the robot stays
//! away, rather than re-entering s₁/s₂ and receding again on every
//! observation), goes back to s₁/s₂ when they grade grab (the robot then
//! acts on that settled estimate), and to s₀ when the human lets go;
//! s₅ stays until [`HandoverEpisode::reset`].
//!
//! Table III's STATE column is the true state of the experiment (its fifth
//! row is s₁ with B = 0.67); the estimate here is the argmax belief.

use tandem_hal::msg::HandoverCues;
use tandem_hal::Instant;

use crate::config::{positive, ConfigError};

/// Number of pose cues k.
pub const POSE_CUES: usize = 3;

/// Graded hand-over trust.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u8)]
#[non_exhaustive]
pub enum TrustLevel {
    /// Not holding, or the force outside [0, 1], or rejected cues.
    TooLow = 1,
    /// τ < 0.4.
    VeryLow = 2,
    /// 0.4 ≤ τ < 0.5.
    Low = 3,
    /// 0.5 ≤ τ < 0.75.
    High = 4,
    /// τ ≥ 0.75.
    VeryHigh = 5,
}

impl TrustLevel {
    /// Lower edge of [`TrustLevel::Low`].
    pub const LOW: f64 = 0.4;
    /// Lower edge of [`TrustLevel::High`].
    pub const HIGH: f64 = 0.5;
    /// Lower edge of [`TrustLevel::VeryHigh`].
    pub const VERY_HIGH: f64 = 0.75;

    /// The level of τ.
    pub fn of(tau: f64) -> TrustLevel {
        if !tau.is_finite() {
            TrustLevel::TooLow
        } else if tau >= Self::VERY_HIGH {
            TrustLevel::VeryHigh
        } else if tau >= Self::HIGH {
            TrustLevel::High
        } else if tau >= Self::LOW {
            TrustLevel::Low
        } else {
            TrustLevel::VeryLow
        }
    }

    /// Raw code (telemetry `handover_level`; 0 there means none).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// A short, stable name.
    pub const fn name(self) -> &'static str {
        match self {
            TrustLevel::TooLow => "too-low",
            TrustLevel::VeryLow => "very-low",
            TrustLevel::Low => "low",
            TrustLevel::High => "high",
            TrustLevel::VeryHigh => "very-high",
        }
    }
}

/// The robot's action (seed 001: A = [a₀ grab, a₁ recede]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum HandoverDecision {
    /// a₀: move to the object and grasp it.
    Grab = 1,
    /// a₁: move away.
    Recede = 2,
}

impl HandoverDecision {
    /// Raw code (telemetry `handover_decision`; 0 there means none).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// A short, stable name.
    pub const fn name(self) -> &'static str {
        match self {
            HandoverDecision::Grab => "grab",
            HandoverDecision::Recede => "recede",
        }
    }
}

/// The hand-over POMDP states s₀–s₅.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum HandoverState {
    /// s₀: no one holds the object.
    #[default]
    NoOneHolding = 0,
    /// s₁: the human holds it, no intention to deliver.
    HumanHoldingNoIntent = 1,
    /// s₂: the human holds it, intending to deliver.
    HumanHoldingIntent = 2,
    /// s₃: the robot holds it.
    RobotHolding = 3,
    /// s₄: the robot does not hold it (receded).
    RobotNotHolding = 4,
    /// s₅: terminal.
    Terminal = 5,
}

impl HandoverState {
    /// The index i of s_i.
    pub const fn index(self) -> u8 {
        self as u8
    }

    /// `s0` … `s5`.
    pub const fn name(self) -> &'static str {
        match self {
            HandoverState::NoOneHolding => "s0",
            HandoverState::HumanHoldingNoIntent => "s1",
            HandoverState::HumanHoldingIntent => "s2",
            HandoverState::RobotHolding => "s3",
            HandoverState::RobotNotHolding => "s4",
            HandoverState::Terminal => "s5",
        }
    }
}

/// Why hand-over cues were rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
#[non_exhaustive]
pub enum CuesReject {
    /// A cue is neither 0 nor 1.
    BadCue = 0,
    /// The force is NaN or infinite.
    NonFiniteForce = 1,
    /// The stamp is not after the previous accepted one.
    TimestampBackwards = 2,
    /// The sequence number repeats or goes back.
    DuplicateSequence = 3,
    /// Sequence numbers were skipped.
    MissingSequence = 4,
    /// The sequence number went back but the stamp moved forward: the
    /// publisher restarted. The next cues are accepted; these are rejected.
    SequenceRestart = 5,
}

impl CuesReject {
    /// A short, stable name.
    pub const fn name(self) -> &'static str {
        match self {
            CuesReject::BadCue => "bad-cue",
            CuesReject::NonFiniteForce => "non-finite-force",
            CuesReject::TimestampBackwards => "timestamp-backwards",
            CuesReject::DuplicateSequence => "duplicate-sequence",
            CuesReject::MissingSequence => "missing-sequence",
            CuesReject::SequenceRestart => "sequence-restart",
        }
    }
}

impl core::fmt::Display for CuesReject {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// Parameters of the hand-over trust.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct HandoverConfig {
    /// O(s', a, z) / pr(z | a, b), > 0 (1 by default).
    pub observation_ratio: f64,
    /// Cap B(s') at 1. The seed does not (eq. 4 as printed, the default:
    /// false); with `observation_ratio` > 1 its B exceeds 1 for enough cues
    /// and τ = z·B grows with it. Cap it to read B strictly as a
    /// probability, as a normalised Bayes update would give.
    pub cap_belief: bool,
}

impl Default for HandoverConfig {
    fn default() -> Self {
        HandoverConfig {
            observation_ratio: 1.0,
            cap_belief: false,
        }
    }
}

impl HandoverConfig {
    /// Check every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("trust.handover.observation_ratio", self.observation_ratio)
    }
}

/// The assessment of one set of cues.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandoverAssessment {
    /// B(s'), `None` when not computed (not holding, force out of range, rejected).
    pub belief: Option<f64>,
    /// z as received.
    pub force: f64,
    /// τ = z · B(s') (0 when the belief is not computed).
    pub tau: f64,
    /// The graded level.
    pub level: TrustLevel,
    /// Grab at high or above, else recede.
    pub decision: HandoverDecision,
    /// The estimated current state: s₀ (not holding), s₁ or s₂.
    pub estimate: HandoverState,
    /// Set when the cues were rejected (then level too-low, decision recede).
    pub rejected: Option<CuesReject>,
}

/// τ and its grade for a given belief B(s') ≥ 0 (not capped here, see
/// [`HandoverConfig::cap_belief`]) and force z (eq. 5).
pub fn grade(belief: f64, force: f64) -> (f64, TrustLevel, HandoverDecision) {
    if !(belief.is_finite() && force.is_finite() && (0.0..=1.0).contains(&force)) {
        return (0.0, TrustLevel::TooLow, HandoverDecision::Recede);
    }
    let tau = force * belief.max(0.0);
    let level = TrustLevel::of(tau);
    let decision = if level >= TrustLevel::High {
        HandoverDecision::Grab
    } else {
        HandoverDecision::Recede
    };
    (tau, level, decision)
}

fn cue(code: u8) -> Result<bool, CuesReject> {
    match code {
        0 => Ok(false),
        1 => Ok(true),
        _ => Err(CuesReject::BadCue),
    }
}

/// The hand-over trust evaluator (stateless apart from input bookkeeping).
#[derive(Debug, Clone)]
pub struct HandoverTrust {
    config: HandoverConfig,
    last_sequence: Option<u32>,
    last_stamp: Option<Instant>,
    rejects: u32,
}

impl HandoverTrust {
    /// A new evaluator.
    pub fn new(config: HandoverConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(HandoverTrust {
            config,
            last_sequence: None,
            last_stamp: None,
            rejects: 0,
        })
    }

    /// Rejected cue sets so far.
    pub fn rejects(&self) -> u32 {
        self.rejects
    }

    /// B(s') = (O/pr) · ΣC_i / k for the pose cues (capped at 1 with
    /// [`HandoverConfig::cap_belief`]).
    pub fn belief(&self, arm_extended: bool, palm_downward: bool, held_at_end: bool) -> f64 {
        let sum = [arm_extended, palm_downward, held_at_end]
            .iter()
            .filter(|&&c| c)
            .count() as f64;
        let b = self.config.observation_ratio * sum / POSE_CUES as f64;
        if self.config.cap_belief {
            b.min(1.0)
        } else {
            b
        }
    }

    /// Assess cues without sequence/time checks (pure function of the cues).
    pub fn assess(&self, cues: &HandoverCues) -> HandoverAssessment {
        match self.assess_inner(cues) {
            Ok(a) => a,
            Err(r) => Self::rejected(cues.force, r),
        }
    }

    /// Validate the order of `cues` and assess them; a rejection is counted
    /// and graded too-low / recede.
    pub fn update(&mut self, cues: &HandoverCues) -> HandoverAssessment {
        let r = self
            .check_order(cues)
            .and_then(|()| self.assess_inner(cues));
        match r {
            Ok(a) => a,
            Err(reason) => {
                self.rejects = self.rejects.saturating_add(1);
                Self::rejected(cues.force, reason)
            }
        }
    }

    fn rejected(force: f64, reason: CuesReject) -> HandoverAssessment {
        HandoverAssessment {
            belief: None,
            force,
            tau: 0.0,
            level: TrustLevel::TooLow,
            decision: HandoverDecision::Recede,
            estimate: HandoverState::NoOneHolding,
            rejected: Some(reason),
        }
    }

    fn check_order(&mut self, cues: &HandoverCues) -> Result<(), CuesReject> {
        if let Some(last) = self.last_sequence {
            let d = cues.sequence.wrapping_sub(last);
            if d >= 1 << 31 && self.last_stamp.is_some_and(|t| cues.stamp > t) {
                self.last_sequence = Some(cues.sequence);
                return Err(CuesReject::SequenceRestart);
            }
            if d == 0 || d >= 1 << 31 {
                return Err(CuesReject::DuplicateSequence);
            }
            self.last_sequence = Some(cues.sequence);
            if d > 1 {
                return Err(CuesReject::MissingSequence);
            }
        } else {
            self.last_sequence = Some(cues.sequence);
        }
        if let Some(last) = self.last_stamp {
            if cues.stamp <= last {
                return Err(CuesReject::TimestampBackwards);
            }
        }
        self.last_stamp = Some(cues.stamp);
        Ok(())
    }

    fn assess_inner(&self, cues: &HandoverCues) -> Result<HandoverAssessment, CuesReject> {
        let holding = cue(cues.is_holding_object)?;
        let arm = cue(cues.arm_extended)?;
        let palm = cue(cues.palm_downward)?;
        let end = cue(cues.held_at_end)?;
        let z = cues.force;
        if !z.is_finite() {
            return Err(CuesReject::NonFiniteForce);
        }
        if !holding || !(0.0..=1.0).contains(&z) {
            return Ok(HandoverAssessment {
                belief: None,
                force: z,
                tau: 0.0,
                level: TrustLevel::TooLow,
                decision: HandoverDecision::Recede,
                estimate: if holding {
                    HandoverState::HumanHoldingNoIntent
                } else {
                    HandoverState::NoOneHolding
                },
                rejected: None,
            });
        }
        let b = self.belief(arm, palm, end);
        let (tau, level, decision) = grade(b, z);
        let estimate = if b >= 0.5 {
            HandoverState::HumanHoldingIntent
        } else {
            HandoverState::HumanHoldingNoIntent
        };
        Ok(HandoverAssessment {
            belief: Some(b),
            force: z,
            tau,
            level,
            decision,
            estimate,
            rejected: None,
        })
    }
}

/// The state machine of one hand-over episode over s₀–s₅.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HandoverEpisode {
    state: HandoverState,
}

impl HandoverEpisode {
    /// A new episode in s₀.
    pub fn new() -> Self {
        HandoverEpisode::default()
    }

    /// The current state.
    pub fn state(&self) -> HandoverState {
        self.state
    }

    /// Back to s₀.
    pub fn reset(&mut self) {
        self.state = HandoverState::NoOneHolding;
    }

    /// Advance on one assessment; returns the new state.
    pub fn step(&mut self, a: &HandoverAssessment) -> HandoverState {
        use HandoverState::*;
        let human_holds = matches!(a.estimate, HumanHoldingIntent | HumanHoldingNoIntent);
        self.state = match self.state {
            Terminal => Terminal,
            RobotHolding => {
                if human_holds {
                    RobotHolding
                } else {
                    Terminal
                }
            }
            NoOneHolding | HumanHoldingNoIntent | HumanHoldingIntent | RobotNotHolding => {
                if !human_holds {
                    NoOneHolding
                } else if self.state == RobotNotHolding && a.decision == HandoverDecision::Recede {
                    RobotNotHolding
                } else if matches!(self.state, HumanHoldingNoIntent | HumanHoldingIntent) {
                    // The robot acts on a settled estimate.
                    match a.decision {
                        HandoverDecision::Grab => RobotHolding,
                        HandoverDecision::Recede => RobotNotHolding,
                    }
                } else {
                    a.estimate
                }
            }
        };
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cues(holding: u8, arm: u8, palm: u8, end: u8, force: f64) -> HandoverCues {
        HandoverCues {
            stamp: Instant::from_nanos(0),
            sequence: 0,
            is_holding_object: holding,
            arm_extended: arm,
            palm_downward: palm,
            held_at_end: end,
            force,
        }
    }

    /// Seed 001 Table III: (STATE, B(s'), z, z·B(s'), level).
    const TABLE_III: [(u8, f64, f64, f64, TrustLevel); 6] = [
        (2, 1.0, 0.8, 0.8, TrustLevel::VeryHigh),
        (2, 0.67, 0.8, 0.536, TrustLevel::High),
        (2, 0.67, 0.25, 0.168, TrustLevel::VeryLow),
        (1, 0.0, 1.0, 0.0, TrustLevel::VeryLow),
        (1, 0.67, 0.5, 0.335, TrustLevel::VeryLow),
        (2, 0.67, 0.95, 0.637, TrustLevel::High),
    ];

    #[test]
    fn table_iii_from_the_printed_beliefs() {
        for (i, &(_, b, z, product, level)) in TABLE_III.iter().enumerate() {
            let (tau, l, d) = grade(b, z);
            // The table prints the product to three decimals.
            assert!(
                (tau - product).abs() <= 5e-4 + 1e-9,
                "row {i}: {tau} vs {product}"
            );
            assert_eq!(l, level, "row {i}");
            assert_eq!(
                d == HandoverDecision::Grab,
                level >= TrustLevel::High,
                "row {i}"
            );
        }
    }

    #[test]
    fn table_iii_from_the_cues() {
        // B = 0.67 in the table is 2 of the k = 3 pose cues (2/3 printed to
        // two decimals), 1.0 is 3 of 3 and 0 is 0 of 3.
        let h = HandoverTrust::new(HandoverConfig::default()).unwrap();
        for (i, &(_, b, z, product, level)) in TABLE_III.iter().enumerate() {
            let n = libm::round(b * 3.0) as u8;
            let c = cues(1, (n >= 1) as u8, (n >= 2) as u8, (n >= 3) as u8, z);
            let a = h.assess(&c);
            let belief = a.belief.unwrap();
            assert!((belief - b).abs() <= 0.005, "row {i}: B {belief}");
            // The product differs from the table only by B's rounding (≤ 0.005 z).
            assert!(
                (a.tau - product).abs() <= 0.005 * z + 5e-4,
                "row {i}: {} vs {product}",
                a.tau
            );
            assert_eq!(a.level, level, "row {i}");
        }
    }

    #[test]
    fn level_edges() {
        assert_eq!(TrustLevel::of(0.399_999), TrustLevel::VeryLow);
        assert_eq!(TrustLevel::of(0.4), TrustLevel::Low);
        assert_eq!(TrustLevel::of(0.5), TrustLevel::High);
        assert_eq!(TrustLevel::of(0.75), TrustLevel::VeryHigh);
        assert_eq!(grade(1.0, 0.5).2, HandoverDecision::Grab);
        assert_eq!(grade(1.0, 0.49).2, HandoverDecision::Recede);
    }

    #[test]
    fn not_holding_or_bad_force_is_too_low() {
        let h = HandoverTrust::new(HandoverConfig::default()).unwrap();
        for c in [
            cues(0, 1, 1, 1, 0.9),
            cues(1, 1, 1, 1, -0.1),
            cues(1, 1, 1, 1, 1.2),
        ] {
            let a = h.assess(&c);
            assert_eq!(a.level, TrustLevel::TooLow);
            assert_eq!(a.decision, HandoverDecision::Recede);
            assert_eq!(a.belief, None);
            assert_eq!(a.rejected, None);
        }
    }

    #[test]
    fn rejects_bad_cues_and_order() {
        let mut h = HandoverTrust::new(HandoverConfig::default()).unwrap();
        assert_eq!(
            h.update(&cues(2, 1, 1, 1, 0.9)).rejected,
            Some(CuesReject::BadCue)
        );
        let mut c = cues(1, 1, 1, 1, f64::NAN);
        c.sequence = 1;
        c.stamp = Instant::from_nanos(10);
        assert_eq!(h.update(&c).rejected, Some(CuesReject::NonFiniteForce));
        c.force = 0.9;
        assert_eq!(h.update(&c).rejected, Some(CuesReject::DuplicateSequence));
        c.sequence = 2;
        assert_eq!(h.update(&c).rejected, Some(CuesReject::TimestampBackwards));
        c.sequence = 5;
        c.stamp = Instant::from_nanos(20);
        assert_eq!(h.update(&c).rejected, Some(CuesReject::MissingSequence));
        c.sequence = 6;
        c.stamp = Instant::from_nanos(30);
        let a = h.update(&c);
        assert_eq!(a.rejected, None);
        assert_eq!(a.decision, HandoverDecision::Grab);
        assert_eq!(h.rejects(), 5);
        // The cue publisher restarts and counts from 0, later in time: one
        // rejection, then its cues are accepted again.
        c.sequence = 0;
        c.stamp = Instant::from_nanos(40);
        assert_eq!(h.update(&c).rejected, Some(CuesReject::SequenceRestart));
        c.sequence = 1;
        c.stamp = Instant::from_nanos(50);
        assert_eq!(h.update(&c).rejected, None);
        // An old message replayed (older stamp) is still refused.
        c.sequence = 0;
        c.stamp = Instant::from_nanos(45);
        assert_eq!(h.update(&c).rejected, Some(CuesReject::DuplicateSequence));
        assert!(HandoverTrust::new(HandoverConfig {
            observation_ratio: 0.0,
            ..HandoverConfig::default()
        })
        .is_err());
    }

    #[test]
    fn observation_ratio_scales_the_belief_and_the_cap_is_an_option() {
        let h = HandoverTrust::new(HandoverConfig {
            observation_ratio: 1.2,
            ..HandoverConfig::default()
        })
        .unwrap();
        assert!((h.belief(true, true, false) - 0.8).abs() < 1e-12);
        assert!((h.belief(true, true, true) - 1.2).abs() < 1e-12);
        // the case: ratio 1.5, 3/3 cues, z = 0.4 → τ = 0.6, high, grab
        let h = HandoverTrust::new(HandoverConfig {
            observation_ratio: 1.5,
            ..HandoverConfig::default()
        })
        .unwrap();
        let a = h.assess(&cues(1, 1, 1, 1, 0.4));
        assert!((a.tau - 0.6).abs() < 1e-12, "{a:?}");
        assert_eq!(a.decision, HandoverDecision::Grab);
        let capped = HandoverTrust::new(HandoverConfig {
            observation_ratio: 1.5,
            cap_belief: true,
        })
        .unwrap();
        assert_eq!(capped.belief(true, true, true), 1.0);
        let a = capped.assess(&cues(1, 1, 1, 1, 0.4));
        assert!((a.tau - 0.4).abs() < 1e-12);
        assert_eq!(a.decision, HandoverDecision::Recede);
    }

    #[test]
    fn episode_walks_the_states() {
        use HandoverState::*;
        let h = HandoverTrust::new(HandoverConfig::default()).unwrap();
        let mut e = HandoverEpisode::new();
        let none = h.assess(&cues(0, 0, 0, 0, 0.0));
        let weak = h.assess(&cues(1, 1, 0, 0, 0.9)); // B = 1/3 → s1, recede
        let good = h.assess(&cues(1, 1, 1, 1, 0.8)); // B = 1 → s2, grab
        assert_eq!(e.step(&none), NoOneHolding);
        assert_eq!(e.step(&weak), HumanHoldingNoIntent);
        assert_eq!(e.step(&weak), RobotNotHolding);
        // Receded, and the cues still say recede: the robot stays away.
        assert_eq!(e.step(&weak), RobotNotHolding);
        assert_eq!(e.step(&weak), RobotNotHolding);
        assert_eq!(e.step(&good), HumanHoldingIntent);
        assert_eq!(e.step(&good), RobotHolding);
        assert_eq!(e.step(&good), RobotHolding);
        assert_eq!(e.step(&none), Terminal);
        assert_eq!(e.step(&good), Terminal);
        e.reset();
        assert_eq!(e.state(), NoOneHolding);
    }
}
