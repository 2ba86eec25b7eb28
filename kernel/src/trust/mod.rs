//! Trust: whether, and how far, the robot follows its partner (design §7).
//!
//! Two modes, from two papers:
//!
//! * **co-carry** (seed 000): from the vision summary of the human's motion,
//!   the robot-trusting-human value T (eq. 8–11) decides, through a gate
//!   (eq. 13–14), whether the robot follows (eq. 12, 15–17). Smooth,
//!   continuous motion raises T and opens the gate; a reversal (shaking), a
//!   stop, a rejected or stale frame sets w_d = 0, so T = 0 and the gate
//!   closes at once.
//! * **hand-over** (seed 001): from pose cues and grip force, the trust τ is
//!   graded and the robot grabs or recedes ([`handover`]).
//!
//! One module per concept:
//!
//! | module | concept | source |
//! |---|---|---|
//! | [`vision`] | validation of [`VisionSummary`], reject reasons and counts | design §7 |
//! | [`model`] | C̃_H, w_d, T (eq. 8–11) | seed 000 |
//! | [`gate`] | seed-strict / hysteresis gate, follower-gain ramp | seed 000 eq. 13–14 |
//! | [`assist`] | follow signal: force follower or calibrated flow | seed 000 eq. 12, 15–17 |
//! | [`handover`] | B(s'), τ = z·B, levels, grab/recede, s₀–s₅ | seed 001 eq. 1–6 |
//!
//! [`TrustStage`] joins the co-carry parts the way the kernel runs them: on
//! every new vision summary (200 Hz stage) [`TrustStage::on_vision`]; every
//! 200 Hz tick [`TrustStage::poll`] (staleness); every control tick
//! [`TrustStage::step`] (the gain ramp) and [`TrustStage::follow`] (the gated
//! follow velocity). [`TrustStage::telemetry`] gives T, w_d, the gate, its
//! last reason and the gain.

pub mod assist;
pub mod gate;
pub mod handover;
pub mod model;
pub mod vision;

use tandem_hal::msg::{Telemetry, VisionSummary};
use tandem_hal::{Instant, TaskVector};

use crate::config::ConfigError;

pub use assist::{Assist, AssistConfig, FollowSource, VisionCalibration};
pub use gate::{GateConfig, GateEvent, GatePolicy, GateReason, TrustGate};
pub use handover::{
    HandoverAssessment, HandoverConfig, HandoverDecision, HandoverEpisode, HandoverState,
    HandoverTrust, TrustLevel,
};
pub use model::{
    AngleDifference, Discriminant, FirstFrame, ModelConfig, NullCause, Observation,
    PerformanceTerm, TrustModel, TrustUpdate,
};
pub use vision::{RejectCounts, VisionConfig, VisionReject, VisionSample, VisionValidator};

/// Configuration of the co-carry trust stage.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct TrustConfig {
    /// Vision validation and staleness.
    pub vision: VisionConfig,
    /// The trust model.
    pub model: ModelConfig,
    /// The gate and its gain ramp.
    pub gate: GateConfig,
    /// The follow signal.
    pub assist: AssistConfig,
}

impl TrustConfig {
    /// Check every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.vision.validate()?;
        self.model.validate()?;
        self.gate.validate()
    }
}

/// The outcome of one trust update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrustReport {
    /// The model update (T, T(t−1), C̃, w_d and its reason).
    pub update: TrustUpdate,
    /// The gate after it.
    pub gate: GateEvent,
    /// The accepted sample, if any.
    pub sample: Option<VisionSample>,
}

/// The trust state for telemetry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrustTelemetry {
    /// T ∈ [0, ½].
    pub trust: f64,
    /// w_d (0 or 1).
    pub w_d: u8,
    /// Why w_d has its value.
    pub discriminant: Discriminant,
    /// The gate is open.
    pub gate_open: bool,
    /// Why the gate last changed.
    pub gate_reason: GateReason,
    /// Follower gain g_f ∈ [0, 1].
    pub follow_gain: f64,
    /// Rejected vision summaries so far.
    pub rejects: u32,
}

/// The co-carry trust stage: validator, model, gate and assist.
#[derive(Debug, Clone)]
pub struct TrustStage {
    validator: VisionValidator,
    model: TrustModel,
    gate: TrustGate,
    assist: Assist,
    /// Stamp of the latest accepted frame.
    last_valid: Option<Instant>,
    /// A stale null has been applied since `last_valid`.
    stale: bool,
    /// Stale periods so far (entries into `stale`).
    stale_periods: u32,
    /// Flow of the latest accepted moving frame (cleared on null).
    flow: Option<[f64; 2]>,
    last_report: Option<TrustReport>,
}

impl TrustStage {
    /// A stage with T = 0 and the gate closed.
    pub fn new(config: TrustConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(TrustStage {
            validator: VisionValidator::new(config.vision)?,
            model: TrustModel::new(config.model)?,
            gate: TrustGate::new(config.gate)?,
            assist: Assist::new(config.assist),
            last_valid: None,
            stale: false,
            stale_periods: 0,
            flow: None,
            last_report: None,
        })
    }

    /// Handle a new vision summary received at kernel time `now`: validate
    /// it, advance T, update the gate.
    pub fn on_vision(&mut self, msg: &VisionSummary, now: Instant) -> TrustReport {
        let (observation, sample) = match self.validator.check(msg, now) {
            Ok(s) => {
                self.last_valid = Some(s.stamp);
                self.stale = false;
                if s.moving {
                    (
                        Observation::Moving {
                            direction: s.direction,
                            coherence: s.coherence,
                        },
                        Some(s),
                    )
                } else {
                    (Observation::Null(NullCause::Stopped), Some(s))
                }
            }
            Err(r) => (Observation::Null(NullCause::Rejected(r)), None),
        };
        self.apply(observation, sample)
    }

    /// The staleness check, once per 200 Hz tick: when no valid frame has
    /// arrived for longer than the timeout, apply one null update (T = 0,
    /// gate closed with reason `stale`). Returns that update, else `None`.
    pub fn poll(&mut self, now: Instant) -> Option<TrustReport> {
        let timeout = self.validator.config().stale_timeout;
        let overdue = match self.last_valid {
            Some(t) => now.saturating_since(t) > timeout,
            // Never had vision: T is 0 and the gate closed already.
            None => false,
        };
        if overdue && !self.stale {
            self.stale = true;
            self.stale_periods = self.stale_periods.saturating_add(1);
            Some(self.apply(Observation::Null(NullCause::Stale), None))
        } else {
            None
        }
    }

    fn apply(&mut self, observation: Observation, sample: Option<VisionSample>) -> TrustReport {
        self.flow = match observation {
            Observation::Moving { .. } => sample.map(|s| s.flow),
            Observation::Null(_) => None,
        };
        let update = self.model.update(observation);
        let gate = self.gate.update(&update);
        let report = TrustReport {
            update,
            gate,
            sample,
        };
        self.last_report = Some(report);
        report
    }

    /// Advance the follower-gain ramp one control period; returns g_f.
    pub fn step(&mut self) -> f64 {
        self.gate.step()
    }

    /// The gated follow velocity g_f · v, with v the force follower's output
    /// (`force_follower`) or the calibrated flow velocity, by configuration.
    pub fn follow(&self, force_follower: &TaskVector) -> TaskVector {
        self.assist
            .follow(self.gate.follow_gain(), force_follower, self.flow)
    }

    /// Close the gate now (the kernel left Active, operator hold, …).
    pub fn close_gate(&mut self) -> bool {
        self.gate.close()
    }

    /// Forget the trust history and the input bookkeeping; the gate closes.
    pub fn reset(&mut self) {
        self.validator.reset();
        self.model.reset();
        self.gate.close();
        self.last_valid = None;
        self.stale = false;
        self.flow = None;
        self.last_report = None;
    }

    /// T.
    pub fn trust(&self) -> f64 {
        self.model.trust()
    }

    /// The gate.
    pub fn gate(&self) -> &TrustGate {
        &self.gate
    }

    /// The validator (reject counts).
    pub fn validator(&self) -> &VisionValidator {
        &self.validator
    }

    /// Stale periods so far: how often no valid frame arrived within the
    /// staleness timeout (each period counts once; kept across
    /// [`TrustStage::reset`], like the reject counts).
    pub fn stale_periods(&self) -> u32 {
        self.stale_periods
    }

    /// The model.
    pub fn model(&self) -> &TrustModel {
        &self.model
    }

    /// The latest report, if any update happened.
    pub fn last_report(&self) -> Option<&TrustReport> {
        self.last_report.as_ref()
    }

    /// The state for telemetry.
    pub fn telemetry(&self) -> TrustTelemetry {
        let last = self.model.last();
        TrustTelemetry {
            trust: self.model.trust(),
            w_d: if last.w_d() > 0.5 { 1 } else { 0 },
            discriminant: last.discriminant,
            gate_open: self.gate.is_open(),
            gate_reason: self.gate.reason(),
            follow_gain: self.gate.follow_gain(),
            rejects: self.validator.rejects().total(),
        }
    }

    /// Write T, w_d, the gate and the gain into `t`.
    pub fn write_telemetry(&self, t: &mut Telemetry) {
        let s = self.telemetry();
        t.trust = s.trust;
        t.trust_wd = s.w_d;
        t.gate_open = s.gate_open as u8;
        t.follow_gain = s.follow_gain;
        t.gate_stale_periods = self.stale_periods;
        t.vision_rejects = self.validator.rejects().counts();
    }
}
