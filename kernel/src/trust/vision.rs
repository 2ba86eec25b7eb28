//! Validation of the vision summary (seed 000 §3.3, design §7 "bad input").
//!
//! The vision node sends one [`VisionSummary`] per camera frame: the mean
//! Lucas–Kanade flow V̄ = (V̄_x, V̄_y) of the inlier points in px/s, its
//! circular mean direction Ō = atan2(ΣV_y, ΣV_x) (seed 000 eq. 7, with the
//! design §7 correction) and the mean resultant length R ∈ [0, 1] of the point
//! directions (the flow's coherence).
//!
//! [`VisionValidator::check`] accepts a summary only when it is internally
//! consistent and in order; otherwise it returns a [`VisionReject`] reason,
//! counts it, and the caller treats the frame as **null** (C_H = null, so
//! w_d = 0 and T = 0): a bad frame can only lower trust, never raise it.
//!
//! Checks, in order:
//!
//! 1. sequence: a repeat ([`VisionReject::DuplicateSequence`]), an older
//!    number ([`VisionReject::OutOfOrderSequence`]) or a gap
//!    ([`VisionReject::MissingSequence`]; the gap-revealing frame is rejected,
//!    the stream resynchronises on it so the next frame is accepted);
//! 2. time: a stamp not after the previous accepted one
//!    ([`VisionReject::TimestampBackwards`]), ahead of the kernel clock by
//!    more than `max_future` ([`VisionReject::FutureStamp`]), or already older
//!    than the staleness timeout ([`VisionReject::Stale`]);
//! 3. content: non-finite flow, zero tracked points or inliers, more inliers
//!    than tracked points, a moving flag other than 0/1, Ō outside [−π, π],
//!    R outside [0, 1], or Ō disagreeing with atan2(V̄_y, V̄_x) by more than
//!    `direction_tolerance` while the flow is faster than `min_speed`.

use core::f64::consts::PI;

use tandem_hal::msg::VisionSummary;
use tandem_hal::{Duration, Instant};

use crate::config::{non_negative, positive, ConfigError};

/// Why a vision summary was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
#[non_exhaustive]
pub enum VisionReject {
    /// The mean flow has a NaN or infinite component.
    NonFiniteFlow = 0,
    /// No tracked points, or no inliers.
    NoPoints = 1,
    /// More inliers than tracked points.
    InliersExceedTracked = 2,
    /// The mean direction is non-finite or outside [−π, π].
    DirectionOutOfRange = 3,
    /// The coherence is non-finite or outside [0, 1].
    CoherenceOutOfRange = 4,
    /// The `moving` flag is neither 0 nor 1.
    BadMovingFlag = 5,
    /// The mean direction disagrees with the direction of the mean flow.
    DirectionMismatch = 6,
    /// The stamp is not after the previous accepted stamp.
    TimestampBackwards = 7,
    /// The stamp lies in the future of the kernel clock.
    FutureStamp = 8,
    /// The frame is older than the staleness timeout on arrival.
    Stale = 9,
    /// The sequence number repeats the previous one.
    DuplicateSequence = 10,
    /// The sequence number is older than the previous one.
    OutOfOrderSequence = 11,
    /// One or more sequence numbers were skipped.
    MissingSequence = 12,
    /// The sequence number went back but the stamp moved forward: the
    /// publisher restarted and counts from scratch. The validator follows
    /// the new count (the next frame is accepted); this frame is rejected,
    /// so a restarted camera earns trust again from zero.
    SequenceRestart = 13,
}

/// Number of [`VisionReject`] variants (size of the counters).
pub const VISION_REJECT_KINDS: usize = 14;
// Telemetry carries the counters in this order and size.
const _: () = assert!(VISION_REJECT_KINDS == tandem_hal::msg::VISION_REJECT_REASONS);

impl VisionReject {
    /// Every reason, in code order.
    pub const ALL: [VisionReject; VISION_REJECT_KINDS] = [
        VisionReject::NonFiniteFlow,
        VisionReject::NoPoints,
        VisionReject::InliersExceedTracked,
        VisionReject::DirectionOutOfRange,
        VisionReject::CoherenceOutOfRange,
        VisionReject::BadMovingFlag,
        VisionReject::DirectionMismatch,
        VisionReject::TimestampBackwards,
        VisionReject::FutureStamp,
        VisionReject::Stale,
        VisionReject::DuplicateSequence,
        VisionReject::OutOfOrderSequence,
        VisionReject::MissingSequence,
        VisionReject::SequenceRestart,
    ];

    /// The raw code.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// A short, stable name.
    pub const fn name(self) -> &'static str {
        match self {
            VisionReject::NonFiniteFlow => "non-finite-flow",
            VisionReject::NoPoints => "no-points",
            VisionReject::InliersExceedTracked => "inliers-exceed-tracked",
            VisionReject::DirectionOutOfRange => "direction-out-of-range",
            VisionReject::CoherenceOutOfRange => "coherence-out-of-range",
            VisionReject::BadMovingFlag => "bad-moving-flag",
            VisionReject::DirectionMismatch => "direction-mismatch",
            VisionReject::TimestampBackwards => "timestamp-backwards",
            VisionReject::FutureStamp => "future-stamp",
            VisionReject::Stale => "stale",
            VisionReject::DuplicateSequence => "duplicate-sequence",
            VisionReject::OutOfOrderSequence => "out-of-order-sequence",
            VisionReject::MissingSequence => "missing-sequence",
            VisionReject::SequenceRestart => "sequence-restart",
        }
    }
}

impl core::fmt::Display for VisionReject {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// Parameters of the vision validation.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct VisionConfig {
    /// Below this flow speed (px/s) the human counts as stopped (C_H = null),
    /// whatever the `moving` flag says; the direction check is skipped too.
    pub min_speed: f64,
    /// Largest accepted wrapped difference between Ō and atan2(V̄_y, V̄_x), rad.
    pub direction_tolerance: f64,
    /// Largest accepted lead of a stamp over the kernel clock.
    pub max_future: Duration,
    /// Staleness timeout: no valid frame for longer than this counts as null
    /// (design §7); a frame older than this on arrival is rejected.
    pub stale_timeout: Duration,
}

impl Default for VisionConfig {
    /// 1 px/s, 0.1 rad, 5 ms, 200 ms (six frames at 30 fps).
    fn default() -> Self {
        VisionConfig {
            min_speed: 1.0,
            direction_tolerance: 0.1,
            max_future: Duration::from_millis(5),
            stale_timeout: Duration::from_millis(200),
        }
    }
}

impl VisionConfig {
    /// Check every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        non_negative("trust.vision.min_speed", self.min_speed)?;
        positive("trust.vision.direction_tolerance", self.direction_tolerance)?;
        if self.stale_timeout.as_nanos() == 0 {
            return Err(ConfigError::new(
                "trust.vision.stale_timeout",
                "must be > 0",
            ));
        }
        Ok(())
    }
}

/// A summary that passed validation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionSample {
    /// Capture time.
    pub stamp: Instant,
    /// Sequence number.
    pub sequence: u32,
    /// The human moves: the `moving` flag is set and |V̄| ≥ `min_speed`.
    pub moving: bool,
    /// Mean flow V̄ in px/s (image frame).
    pub flow: [f64; 2],
    /// Circular mean direction Ō in (−π, π] (−π is mapped to π).
    pub direction: f64,
    /// Mean resultant length R ∈ [0, 1].
    pub coherence: f64,
}

/// Rejections per [`VisionReject`] reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RejectCounts {
    counts: [u32; VISION_REJECT_KINDS],
}

impl RejectCounts {
    /// Rejections for `reason`.
    pub fn get(&self, reason: VisionReject) -> u32 {
        self.counts
            .get(reason.code() as usize)
            .copied()
            .unwrap_or(0)
    }

    /// Every reason's count, indexed by [`VisionReject::code`].
    pub fn counts(&self) -> [u32; VISION_REJECT_KINDS] {
        self.counts
    }

    /// All rejections.
    pub fn total(&self) -> u32 {
        self.counts.iter().fold(0u32, |a, &c| a.saturating_add(c))
    }

    fn add(&mut self, reason: VisionReject) {
        if let Some(c) = self.counts.get_mut(reason.code() as usize) {
            *c = c.saturating_add(1);
        }
    }
}

/// The wrapped angular distance |a − b| on the circle, in [0, π].
pub fn wrapped_distance(a: f64, b: f64) -> f64 {
    let d = libm::fmod(libm::fabs(a - b), 2.0 * PI);
    if d > PI {
        2.0 * PI - d
    } else {
        d
    }
}

/// The validator: sequence and time bookkeeping plus the content checks.
#[derive(Debug, Clone)]
pub struct VisionValidator {
    config: VisionConfig,
    last_sequence: Option<u32>,
    last_stamp: Option<Instant>,
    rejects: RejectCounts,
    accepted: u32,
}

impl VisionValidator {
    /// A validator that has seen no frame yet.
    pub fn new(config: VisionConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(VisionValidator {
            config,
            last_sequence: None,
            last_stamp: None,
            rejects: RejectCounts::default(),
            accepted: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &VisionConfig {
        &self.config
    }

    /// Rejections so far, per reason.
    pub fn rejects(&self) -> &RejectCounts {
        &self.rejects
    }

    /// Frames accepted so far.
    pub fn accepted(&self) -> u32 {
        self.accepted
    }

    /// Forget the sequence and time history (e.g. after the vision node restarts).
    pub fn reset(&mut self) {
        self.last_sequence = None;
        self.last_stamp = None;
    }

    /// Validate `msg`, received at kernel time `now`. A rejection is counted.
    pub fn check(
        &mut self,
        msg: &VisionSummary,
        now: Instant,
    ) -> Result<VisionSample, VisionReject> {
        let r = self.check_inner(msg, now);
        match r {
            Ok(_) => self.accepted = self.accepted.saturating_add(1),
            Err(reason) => self.rejects.add(reason),
        }
        r
    }

    fn check_inner(
        &mut self,
        msg: &VisionSummary,
        now: Instant,
    ) -> Result<VisionSample, VisionReject> {
        // 1. Sequence.
        if let Some(last) = self.last_sequence {
            let d = msg.sequence.wrapping_sub(last);
            if d == 0 {
                return Err(VisionReject::DuplicateSequence);
            }
            if d >= 1 << 31 {
                if self.last_stamp.is_some_and(|t| msg.stamp > t) {
                    self.last_sequence = Some(msg.sequence);
                    return Err(VisionReject::SequenceRestart);
                }
                return Err(VisionReject::OutOfOrderSequence);
            }
            self.last_sequence = Some(msg.sequence);
            if d > 1 {
                return Err(VisionReject::MissingSequence);
            }
        } else {
            self.last_sequence = Some(msg.sequence);
        }
        // 2. Time.
        if msg.stamp > now.saturating_add(self.config.max_future) {
            return Err(VisionReject::FutureStamp);
        }
        if let Some(last) = self.last_stamp {
            if msg.stamp <= last {
                return Err(VisionReject::TimestampBackwards);
            }
        }
        self.last_stamp = Some(msg.stamp);
        if now.saturating_since(msg.stamp) > self.config.stale_timeout {
            return Err(VisionReject::Stale);
        }
        // 3. Content.
        let [u, v] = msg.mean_flow;
        if !(u.is_finite() && v.is_finite()) {
            return Err(VisionReject::NonFiniteFlow);
        }
        if msg.tracked == 0 || msg.inliers == 0 {
            return Err(VisionReject::NoPoints);
        }
        if msg.inliers > msg.tracked {
            return Err(VisionReject::InliersExceedTracked);
        }
        let flag = match msg.moving {
            0 => false,
            1 => true,
            _ => return Err(VisionReject::BadMovingFlag),
        };
        let dir = msg.mean_direction;
        if !(dir.is_finite() && (-PI..=PI).contains(&dir)) {
            return Err(VisionReject::DirectionOutOfRange);
        }
        let coherence = msg.coherence;
        if !(coherence.is_finite() && (0.0..=1.0).contains(&coherence)) {
            return Err(VisionReject::CoherenceOutOfRange);
        }
        let speed = libm::hypot(u, v);
        let fast = speed >= self.config.min_speed && speed > 0.0;
        if fast && wrapped_distance(libm::atan2(v, u), dir) > self.config.direction_tolerance {
            return Err(VisionReject::DirectionMismatch);
        }
        Ok(VisionSample {
            stamp: msg.stamp,
            sequence: msg.sequence,
            moving: flag && fast,
            flow: [u, v],
            direction: if dir == -PI { PI } else { dir },
            coherence,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(seq: u32, ms: u64, dir: f64) -> VisionSummary {
        VisionSummary {
            stamp: Instant::from_nanos(ms * 1_000_000),
            sequence: seq,
            tracked: 40,
            inliers: 36,
            moving: 1,
            reserved: [0; 3],
            mean_flow: [100.0 * libm::cos(dir), 100.0 * libm::sin(dir)],
            mean_direction: dir,
            coherence: 0.95,
        }
    }

    fn now(ms: u64) -> Instant {
        Instant::from_nanos(ms * 1_000_000 + 1_000_000)
    }

    #[test]
    fn wrapped_distance_is_the_short_way_round() {
        assert!((wrapped_distance(PI - 0.1, -PI + 0.1) - 0.2).abs() < 1e-12);
        assert!((wrapped_distance(0.3, -0.3) - 0.6).abs() < 1e-12);
        assert!((wrapped_distance(0.0, PI) - PI).abs() < 1e-12);
        assert!((wrapped_distance(7.0 * PI + 0.5, 0.5) - PI).abs() < 1e-9);
    }

    #[test]
    fn accepts_a_clean_stream_and_maps_minus_pi() {
        let mut v = VisionValidator::new(VisionConfig::default()).unwrap();
        for k in 0..10u32 {
            let s = v
                .check(&frame(k, 33 * k as u64, 0.2), now(33 * k as u64))
                .unwrap();
            assert!(s.moving);
        }
        let s = v.check(&frame(10, 330, -PI), now(330)).unwrap();
        assert_eq!(s.direction, PI);
        assert_eq!(v.accepted(), 11);
        assert_eq!(v.rejects().total(), 0);
    }

    #[test]
    fn rejects_each_kind_of_bad_content() {
        type Corrupt = fn(&mut VisionSummary);
        let cases: [(Corrupt, VisionReject); 10] = [
            (|m| m.mean_flow[0] = f64::NAN, VisionReject::NonFiniteFlow),
            (
                |m| m.mean_flow[1] = f64::INFINITY,
                VisionReject::NonFiniteFlow,
            ),
            (|m| m.tracked = 0, VisionReject::NoPoints),
            (|m| m.inliers = 0, VisionReject::NoPoints),
            (
                |m| m.inliers = m.tracked + 1,
                VisionReject::InliersExceedTracked,
            ),
            (
                |m| m.mean_direction = 3.5,
                VisionReject::DirectionOutOfRange,
            ),
            (
                |m| m.mean_direction = f64::NAN,
                VisionReject::DirectionOutOfRange,
            ),
            (|m| m.coherence = 1.5, VisionReject::CoherenceOutOfRange),
            (|m| m.moving = 2, VisionReject::BadMovingFlag),
            (|m| m.mean_direction = 1.0, VisionReject::DirectionMismatch),
        ];
        for (i, (corrupt, reason)) in cases.iter().enumerate() {
            let mut v = VisionValidator::new(VisionConfig::default()).unwrap();
            let mut m = frame(1, 10, 0.0);
            corrupt(&mut m);
            assert_eq!(v.check(&m, now(10)), Err(*reason), "case {i}");
            assert_eq!(v.rejects().get(*reason), 1);
            assert_eq!(v.rejects().total(), 1);
            // The stream goes on: the next frame is accepted.
            assert!(
                v.check(&frame(2, 43, 0.0), now(43)).is_ok(),
                "case {i} recovers"
            );
        }
    }

    #[test]
    fn a_restarted_publisher_is_followed_after_one_rejected_frame() {
        let mut v = VisionValidator::new(VisionConfig::default()).unwrap();
        for k in 0..5u32 {
            let t = 1000 + 33 * u64::from(k);
            assert!(v.check(&frame(500 + k, t, 0.0), now(t)).is_ok());
        }
        // The camera node restarts and counts from 0 again, later in time.
        assert_eq!(
            v.check(&frame(0, 1400, 0.0), now(1400)),
            Err(VisionReject::SequenceRestart)
        );
        assert!(v.check(&frame(1, 1433, 0.0), now(1433)).is_ok());
        assert!(v.check(&frame(2, 1466, 0.0), now(1466)).is_ok());
        // An old frame replayed (older stamp) is still out of order.
        assert_eq!(
            v.check(&frame(1, 1200, 0.0), now(1500)),
            Err(VisionReject::OutOfOrderSequence)
        );
        assert_eq!(v.rejects().get(VisionReject::SequenceRestart), 1);
    }

    #[test]
    fn rejects_order_and_time_faults() {
        let mut v = VisionValidator::new(VisionConfig::default()).unwrap();
        assert!(v.check(&frame(5, 100, 0.0), now(100)).is_ok());
        assert_eq!(
            v.check(&frame(5, 133, 0.0), now(133)),
            Err(VisionReject::DuplicateSequence)
        );
        // Older sequence, stamp not newer: out of order (a newer stamp would
        // be a restarted publisher, see the next test).
        assert_eq!(
            v.check(&frame(4, 100, 0.0), now(133)),
            Err(VisionReject::OutOfOrderSequence)
        );
        assert_eq!(
            v.check(&frame(6, 90, 0.0), now(133)),
            Err(VisionReject::TimestampBackwards)
        );
        assert_eq!(
            v.check(&frame(9, 166, 0.0), now(166)),
            Err(VisionReject::MissingSequence)
        );
        // Resynchronised on 9.
        assert!(v.check(&frame(10, 200, 0.0), now(200)).is_ok());
        assert_eq!(
            v.check(&frame(11, 300, 0.0), now(210)),
            Err(VisionReject::FutureStamp)
        );
        assert_eq!(
            v.check(&frame(12, 233, 0.0), now(600)),
            Err(VisionReject::Stale)
        );
        assert_eq!(v.rejects().total(), 6);
        // Sequence numbers wrap.
        let mut w = VisionValidator::new(VisionConfig::default()).unwrap();
        assert!(w.check(&frame(u32::MAX, 10, 0.0), now(10)).is_ok());
        assert!(w.check(&frame(0, 43, 0.0), now(43)).is_ok());
    }

    #[test]
    fn slow_flow_is_not_moving() {
        let mut v = VisionValidator::new(VisionConfig::default()).unwrap();
        let mut m = frame(1, 10, 0.5);
        m.mean_flow = [0.1, 0.0];
        // Too slow for the direction check, and not moving.
        let s = v.check(&m, now(10)).unwrap();
        assert!(!s.moving);
    }

    #[test]
    fn rejects_bad_config() {
        let c = VisionConfig {
            min_speed: -1.0,
            ..VisionConfig::default()
        };
        assert_eq!(
            VisionValidator::new(c).unwrap_err().field,
            "trust.vision.min_speed"
        );
        let c = VisionConfig {
            stale_timeout: Duration::ZERO,
            ..VisionConfig::default()
        };
        assert_eq!(
            VisionValidator::new(c).unwrap_err().field,
            "trust.vision.stale_timeout"
        );
    }
}
