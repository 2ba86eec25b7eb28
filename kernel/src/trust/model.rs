//! The robot-trusting-human model (seed 000 eq. 8–11, design §7).
//!
//! Symbols:
//!
//! * Ō(t): the circular mean direction of the human's motion (the angle of
//!   the mean flow vector, in (−π, π]);
//! * C_H(t) = Ō(t)/π, the carrying intention, **null** when the human stops
//!   or there is no valid observation (eq. 8);
//! * C̃_H(t) ∈ [0, 1], the performance term (eq. 9 signed, or its symmetric
//!   form, see [`PerformanceTerm`]);
//! * w_d ∈ {0, 1}, the discriminant (eq. 11): 1 when |Ō(t) − Ō(t−1)| ≤ π/2,
//!   0 on a larger change of direction or when C_H(t) is null;
//! * w_h, w_p ∈ [0, 1] with w_h + w_p = 1: weights of trust history and
//!   present performance;
//! * T(t) = 1 − 1 / (w_d [w_h T(t−1) + w_p C̃_H(t)] + 1)   (eq. 10).
//!
//! Decisions (design §7): Ō is a circular mean; |Ō(t) − Ō(t−1)| is the wrapped
//! angular distance in [0, π] ([`AngleDifference::Wrapped`]; the literal raw
//! difference is kept as [`AngleDifference::Raw`] for comparison only).
//! Since the bracket is ≤ 1, T ≤ ½; for w_h = w_p = ½ the fixed point is
//! √2 − 1 ≈ 0.414 for C̃ = 1 and (√17 − 3)/4 ≈ 0.281 for C̃ = ½.
//!
//! A moving frame with no previous direction (the first frame, or the first
//! after a null) has no Ō(t−1) for eq. 11: by default it only sets the
//! reference direction, w_d = 0 ([`Discriminant::FirstFrame`]); see
//! [`FirstFrame`] for the alternative.

use core::f64::consts::{FRAC_PI_2, PI};

use super::vision::{wrapped_distance, VisionReject};
use crate::config::{in_range, ConfigError};

/// The performance term C̃_H(t) of eq. 10.
///
/// Fixed points of eq. 10 for a steady motion with w_d = 1 and w_h = w_p = ½
/// (T* solves T² + (1 + C̃)T − C̃ = 0): C̃ = 1 → √2 − 1 ≈ 0.414; ¾ → 0.356;
/// ½ → 0.281; ¼ → 0.175; 0 → 0. So, leftward (Ō = π) and rightward (Ō = 0)
/// motions give 0.414 and 0.281 under both intention terms; a motion
/// toward the image's −y (Ō = −π/2) gives 0.175 under [`Intention`](Self::Intention)
/// (C̃ = ¼) and 0.356 under [`IntentionSymmetric`](Self::IntentionSymmetric)
/// (C̃ = ¾).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum PerformanceTerm {
    /// Seed 000 eq. 9 as printed: C̃_H = ½(Ō/π + 1), signed, Ō ∈ (−π, π].
    /// It jumps from ≈ 0 to ≈ 1 where Ō crosses ±π (a leftward motion
    /// flips there on noise) and ranks downward (Ō < 0) motions below
    /// rightward ones.
    Intention,
    /// The symmetric term C̃_H = ½(|Ō|/π + 1): eq. 9 on Ō ∈ [0, π] and its
    /// mirror image below the image's x axis. Continuous at ±π, so a
    /// leftward motion does not flicker between the two ends of the range;
    /// the default (design §7) because the partner's carrying direction,
    /// not its sign convention in the image, should set the trust.
    #[default]
    IntentionSymmetric,
    /// The flow's coherence R ∈ [0, 1] (mean resultant length of the point
    /// directions): independent of the direction of motion.
    Coherence,
}

impl PerformanceTerm {
    /// A short, stable name (the serde and CLI spelling).
    pub const fn name(self) -> &'static str {
        match self {
            PerformanceTerm::Intention => "intention",
            PerformanceTerm::IntentionSymmetric => "intention-symmetric",
            PerformanceTerm::Coherence => "coherence",
        }
    }

    /// C̃ for direction `direction` ∈ (−π, π] and coherence `coherence` ∈ [0, 1].
    pub fn evaluate(self, direction: f64, coherence: f64) -> f64 {
        let c = match self {
            PerformanceTerm::Intention => 0.5 * (direction / PI + 1.0),
            PerformanceTerm::IntentionSymmetric => 0.5 * (libm::fabs(direction) / PI + 1.0),
            PerformanceTerm::Coherence => coherence,
        };
        if c.is_finite() {
            crate::num::clamp(c, 0.0, 1.0)
        } else {
            0.0
        }
    }
}

/// What eq. 11 gives a moving frame with no Ō(t−1) (the first frame, or the
/// first after a null); the seed does not say.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum FirstFrame {
    /// w_d = 0: the frame only sets the reference direction
    /// ([`Discriminant::FirstFrame`]). One frame is no evidence of a
    /// continuous motion, so trust waits for a second; it costs one frame
    /// (33 ms at 30 Hz) at the start and after every stop. The default.
    #[default]
    Reference,
    /// w_d = 1: a frame with nothing to contradict it counts as continuous
    /// ([`Discriminant::Continuous`]); trust starts one frame earlier.
    Continuous,
}

impl FirstFrame {
    /// A short, stable name (the serde and CLI spelling).
    pub const fn name(self) -> &'static str {
        match self {
            FirstFrame::Reference => "reference",
            FirstFrame::Continuous => "continuous",
        }
    }
}

/// How |Ō(t) − Ō(t−1)| of eq. 11 is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum AngleDifference {
    /// The wrapped angular distance in [0, π] (design §7).
    #[default]
    Wrapped,
    /// The literal raw difference of the two angles: a leftward motion whose
    /// direction flips between +π and −π on noise reads as a reversal. For
    /// comparison only.
    Raw,
}

/// Parameters of the trust model.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct ModelConfig {
    /// Weight of the trust history, w_h ∈ [0, 1].
    pub w_h: f64,
    /// Weight of the present performance, w_p ∈ [0, 1], w_h + w_p = 1.
    pub w_p: f64,
    /// The performance term C̃.
    pub performance: PerformanceTerm,
    /// The angle difference of eq. 11.
    pub difference: AngleDifference,
    /// w_d of a moving frame with no previous direction.
    pub first_frame: FirstFrame,
}

impl Default for ModelConfig {
    /// w_h = w_p = ½, the symmetric C̃, wrapped difference, the first frame
    /// as reference (design §7).
    fn default() -> Self {
        ModelConfig {
            w_h: 0.5,
            w_p: 0.5,
            performance: PerformanceTerm::IntentionSymmetric,
            difference: AngleDifference::Wrapped,
            first_frame: FirstFrame::Reference,
        }
    }
}

impl ModelConfig {
    /// Tolerance on w_h + w_p = 1.
    pub const WEIGHT_SUM_TOLERANCE: f64 = 1e-9;

    /// Check every field: both weights in [0, 1] and summing to 1.
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range("trust.model.w_h", self.w_h, 0.0, 1.0)?;
        in_range("trust.model.w_p", self.w_p, 0.0, 1.0)?;
        if libm::fabs(self.w_h + self.w_p - 1.0) > Self::WEIGHT_SUM_TOLERANCE {
            return Err(ConfigError::new(
                "trust.model.w_p",
                "w_h + w_p must equal 1",
            ));
        }
        Ok(())
    }
}

/// Why C_H(t) is null.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum NullCause {
    /// The human stopped (not moving, or slower than the minimum speed).
    Stopped,
    /// The vision summary was rejected.
    Rejected(VisionReject),
    /// No valid vision within the staleness timeout.
    Stale,
}

/// One observation for the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Observation {
    /// The human moves in direction Ō with coherence R.
    Moving {
        /// Ō ∈ (−π, π].
        direction: f64,
        /// R ∈ [0, 1].
        coherence: f64,
    },
    /// C_H(t) = null.
    Null(NullCause),
}

/// The value of w_d and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Discriminant {
    /// w_d = 1: |Ō(t) − Ō(t−1)| ≤ π/2.
    Continuous,
    /// w_d = 0: |Ō(t) − Ō(t−1)| > π/2 (reversal, shaking).
    Reversal,
    /// w_d = 0: no Ō(t−1) yet; this frame sets the reference direction.
    FirstFrame,
    /// w_d = 0: C_H(t) = null.
    Null(NullCause),
}

impl Discriminant {
    /// w_d as a number.
    pub const fn w_d(self) -> f64 {
        match self {
            Discriminant::Continuous => 1.0,
            _ => 0.0,
        }
    }
}

/// The result of one model update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrustUpdate {
    /// T(t) ∈ [0, ½].
    pub trust: f64,
    /// T(t−1).
    pub previous: f64,
    /// C̃_H(t) (0 when null).
    pub performance: f64,
    /// w_d and its reason.
    pub discriminant: Discriminant,
}

impl TrustUpdate {
    /// The state before any observation: T = 0, null.
    pub const INITIAL: TrustUpdate = TrustUpdate {
        trust: 0.0,
        previous: 0.0,
        performance: 0.0,
        discriminant: Discriminant::Null(NullCause::Stopped),
    };

    /// w_d as a number.
    pub const fn w_d(&self) -> f64 {
        self.discriminant.w_d()
    }
}

/// Eq. 10 for given w_d, w_h, T(t−1), w_p, C̃.
pub fn trust_step(w_d: f64, w_h: f64, previous: f64, w_p: f64, performance: f64) -> f64 {
    let t = 1.0 - 1.0 / (w_d * (w_h * previous + w_p * performance) + 1.0);
    if t.is_finite() {
        crate::num::clamp(t, 0.0, 0.5)
    } else {
        0.0
    }
}

/// The robot-trusting-human model state.
#[derive(Debug, Clone)]
pub struct TrustModel {
    config: ModelConfig,
    trust: f64,
    last_direction: Option<f64>,
    last: TrustUpdate,
}

impl TrustModel {
    /// A model with T = 0 and no history.
    pub fn new(config: ModelConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(TrustModel {
            config,
            trust: 0.0,
            last_direction: None,
            last: TrustUpdate::INITIAL,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The current T.
    pub fn trust(&self) -> f64 {
        self.trust
    }

    /// The latest update.
    pub fn last(&self) -> &TrustUpdate {
        &self.last
    }

    /// Forget the history: T = 0, no reference direction.
    pub fn reset(&mut self) {
        self.trust = 0.0;
        self.last_direction = None;
        self.last = TrustUpdate::INITIAL;
    }

    /// Advance eq. 10 by one observation.
    pub fn update(&mut self, observation: Observation) -> TrustUpdate {
        let previous = self.trust;
        let (discriminant, performance) = match observation {
            Observation::Null(cause) => {
                self.last_direction = None;
                (Discriminant::Null(cause), 0.0)
            }
            Observation::Moving {
                direction,
                coherence,
            } => {
                let performance = self.config.performance.evaluate(direction, coherence);
                let d = match self.last_direction {
                    None => match self.config.first_frame {
                        FirstFrame::Reference => Discriminant::FirstFrame,
                        FirstFrame::Continuous => Discriminant::Continuous,
                    },
                    Some(prev) => {
                        let diff = match self.config.difference {
                            AngleDifference::Wrapped => wrapped_distance(direction, prev),
                            AngleDifference::Raw => libm::fabs(direction - prev),
                        };
                        // A NaN difference fails this test and reads as a reversal.
                        if diff <= FRAC_PI_2 {
                            Discriminant::Continuous
                        } else {
                            Discriminant::Reversal
                        }
                    }
                };
                self.last_direction = if direction.is_finite() {
                    Some(direction)
                } else {
                    None
                };
                (d, performance)
            }
        };
        let trust = trust_step(
            discriminant.w_d(),
            self.config.w_h,
            previous,
            self.config.w_p,
            performance,
        );
        self.trust = trust;
        self.last = TrustUpdate {
            trust,
            previous,
            performance,
            discriminant,
        };
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moving(direction: f64) -> Observation {
        Observation::Moving {
            direction,
            coherence: 1.0,
        }
    }

    #[test]
    fn performance_terms() {
        let p = PerformanceTerm::IntentionSymmetric;
        assert_eq!(p.evaluate(0.0, 0.3), 0.5);
        assert_eq!(p.evaluate(PI, 0.3), 1.0);
        assert_eq!(p.evaluate(FRAC_PI_2, 0.3), 0.75);
        assert!((p.evaluate(-PI + 1e-3, 0.3) - 1.0).abs() < 1e-3);
        let l = PerformanceTerm::Intention;
        assert_eq!(l.evaluate(PI, 0.3), 1.0);
        assert!(l.evaluate(-PI + 1e-3, 0.3) < 1e-3);
        assert_eq!(PerformanceTerm::Coherence.evaluate(1.0, 0.3), 0.3);
    }

    #[test]
    fn first_steps_match_hand_computation() {
        // T1 = 0 (first frame sets the reference), T2 = 1 − 1/(½·0 + ½·½ + 1) = 0.2,
        // T3 = 1 − 1/(½·0.2 + ¼ + 1) = 1 − 1/1.35.
        let mut m = TrustModel::new(ModelConfig::default()).unwrap();
        assert_eq!(m.update(moving(0.0)).trust, 0.0);
        assert!((m.update(moving(0.0)).trust - 0.2).abs() < 1e-15);
        assert!((m.update(moving(0.0)).trust - (1.0 - 1.0 / 1.35)).abs() < 1e-15);
    }

    #[test]
    fn weights_must_sum_to_one() {
        let c = ModelConfig {
            w_h: 0.5,
            w_p: 0.6,
            ..ModelConfig::default()
        };
        assert_eq!(TrustModel::new(c).unwrap_err().field, "trust.model.w_p");
        let c = ModelConfig {
            w_h: -0.1,
            w_p: 1.1,
            ..ModelConfig::default()
        };
        assert_eq!(TrustModel::new(c).unwrap_err().field, "trust.model.w_h");
        let c = ModelConfig {
            w_h: f64::NAN,
            ..ModelConfig::default()
        };
        assert!(TrustModel::new(c).is_err());
        let c = ModelConfig {
            w_h: 0.0,
            w_p: 1.0,
            ..ModelConfig::default()
        };
        assert!(TrustModel::new(c).is_ok());
    }

    #[test]
    fn null_zeroes_trust_and_the_reference() {
        let mut m = TrustModel::new(ModelConfig::default()).unwrap();
        for _ in 0..20 {
            m.update(moving(0.1));
        }
        assert!(m.trust() > 0.25);
        let u = m.update(Observation::Null(NullCause::Stopped));
        assert_eq!(u.trust, 0.0);
        assert_eq!(u.w_d(), 0.0);
        assert_eq!(m.update(moving(0.1)).discriminant, Discriminant::FirstFrame);
    }

    #[test]
    fn the_continuous_first_frame_starts_trust_one_frame_earlier() {
        let cfg = ModelConfig {
            first_frame: FirstFrame::Continuous,
            ..ModelConfig::default()
        };
        let mut m = TrustModel::new(cfg).unwrap();
        // T1 = 1 − 1/(½·0 + ½·½ + 1) = 0.2 at once
        let u = m.update(moving(0.0));
        assert_eq!(u.discriminant, Discriminant::Continuous);
        assert!((u.trust - 0.2).abs() < 1e-15);
    }

    /// The fixed points documented on [`PerformanceTerm`]: the positive
    /// root of T² + (1 + C̃)T − C̃ = 0.
    #[test]
    fn steady_motions_reach_the_documented_fixed_points() {
        let root = |c: f64| 0.5 * (-(1.0 + c) + libm::sqrt((1.0 + c) * (1.0 + c) + 4.0 * c));
        for (term, direction, c, t_star) in [
            (PerformanceTerm::Intention, PI, 1.0, 0.414),
            (PerformanceTerm::Intention, 0.0, 0.5, 0.281),
            (PerformanceTerm::Intention, -FRAC_PI_2, 0.25, 0.175),
            (PerformanceTerm::IntentionSymmetric, PI, 1.0, 0.414),
            (PerformanceTerm::IntentionSymmetric, 0.0, 0.5, 0.281),
            (PerformanceTerm::IntentionSymmetric, -FRAC_PI_2, 0.75, 0.356),
        ] {
            let mut m = TrustModel::new(ModelConfig {
                performance: term,
                ..ModelConfig::default()
            })
            .unwrap();
            for _ in 0..200 {
                m.update(moving(direction));
            }
            assert!((m.trust() - root(c)).abs() < 1e-12, "{term:?} {direction}");
            assert!((m.trust() - t_star).abs() < 5e-4, "{term:?}: {}", m.trust());
        }
    }
}
