//! Validation at the host link: every message is checked here before it can
//! reach the kernel, and every rejection is counted with its reason.
//!
//! Checks, in order:
//! 1. the [`WireHeader`] names exactly the expected
//!    type and layout ([`RejectReason::TypeMismatch`]);
//! 2. the sequence number, per publisher: a repeat is a
//!    [`RejectReason::Duplicate`], an older one [`RejectReason::SequenceBackwards`],
//!    a jump of more than one a [`RejectReason::SequenceGap`] (the lost
//!    messages are counted; whether the message after the gap is delivered is
//!    the channel's [`GapPolicy`]). A new publisher (a restarted process)
//!    starts a new sequence;
//! 3. the timestamp, across publishers: it must increase strictly
//!    ([`RejectReason::StampNotIncreasing`]), not lie in the future by more
//!    than [`Limits::max_future`] and not be older than [`Limits::max_age`];
//! 4. the values: finite, in range, valid codes, zero padding.

use super::wire::{WireHeader, WireMessage};
use core::f64::consts::PI;
use tandem_hal::msg::{
    constraint_kind, plan_layout, BehaviourSet, HandoverCues, Mode, OperatorCode, OperatorCommand,
    PlannerMessage, VisionSummary, MAX_PLAN_DOFS, MAX_TARGETS,
};
use tandem_hal::{Duration, Instant};

/// Why a message was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum RejectReason {
    /// The header names another type, layout or size.
    TypeMismatch,
    /// The same sequence number as the previous message of this publisher.
    Duplicate,
    /// A sequence number older than the previous one of this publisher.
    SequenceBackwards,
    /// The sequence number jumped (messages were lost) and the channel's
    /// policy rejects the first message after a gap.
    SequenceGap,
    /// The timestamp is not after the previous accepted one.
    StampNotIncreasing,
    /// The timestamp lies in the future.
    StampInFuture,
    /// The timestamp is older than the allowed age.
    StampTooOld,
    /// A NaN or infinite value.
    NonFinite,
    /// A count, angle or magnitude outside its range, or an inconsistent
    /// combination (inliers > tracked, moving with no inliers,
    /// non-increasing plan times).
    OutOfRange,
    /// An unknown enumeration code.
    BadCode,
    /// Non-zero padding (a sign of a layout mismatch).
    Padding,
}

impl RejectReason {
    /// Every reason, in counter order.
    pub const ALL: [RejectReason; 11] = [
        RejectReason::TypeMismatch,
        RejectReason::Duplicate,
        RejectReason::SequenceBackwards,
        RejectReason::SequenceGap,
        RejectReason::StampNotIncreasing,
        RejectReason::StampInFuture,
        RejectReason::StampTooOld,
        RejectReason::NonFinite,
        RejectReason::OutOfRange,
        RejectReason::BadCode,
        RejectReason::Padding,
    ];
    /// Number of reasons.
    pub const COUNT: usize = Self::ALL.len();

    /// Index into a counter array.
    pub fn index(self) -> usize {
        Self::ALL.iter().position(|r| *r == self).unwrap_or(0)
    }

    /// A short, stable name.
    pub const fn name(self) -> &'static str {
        match self {
            RejectReason::TypeMismatch => "type-mismatch",
            RejectReason::Duplicate => "duplicate",
            RejectReason::SequenceBackwards => "sequence-backwards",
            RejectReason::SequenceGap => "sequence-gap",
            RejectReason::StampNotIncreasing => "stamp-not-increasing",
            RejectReason::StampInFuture => "stamp-in-future",
            RejectReason::StampTooOld => "stamp-too-old",
            RejectReason::NonFinite => "non-finite",
            RejectReason::OutOfRange => "out-of-range",
            RejectReason::BadCode => "bad-code",
            RejectReason::Padding => "padding",
        }
    }
}

impl core::fmt::Display for RejectReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// What to do with the first message after a sequence gap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GapPolicy {
    /// Reject it ([`RejectReason::SequenceGap`]) and resynchronise, so the
    /// next message is accepted: the kernel never compares two frames that
    /// were not consecutive.
    Reject,
    /// Deliver it; the lost messages are still counted.
    Accept,
}

/// Ranges the host link accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Most points a vision frame may report.
    pub max_points: u32,
    /// Largest mean flow magnitude, px/s.
    pub max_flow_px_s: f64,
    /// How far a stamp may lie ahead of the host link's clock.
    pub max_future: Duration,
    /// How old a stamp may be when it arrives.
    pub max_age: Duration,
    /// Latest constraint time of a plan, s.
    pub max_plan_time: f64,
    /// Largest |position|, |velocity|, |acceleration| component of a plan.
    pub max_plan_value: f64,
    /// Gap policy of the vision channel.
    pub vision_gaps: GapPolicy,
    /// Gap policy of the planner and operator channels.
    pub command_gaps: GapPolicy,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_points: 10_000,
            max_flow_px_s: 1.0e5,
            max_future: Duration::from_millis(50),
            max_age: Duration::from_millis(1_000),
            max_plan_time: 600.0,
            max_plan_value: 1.0e3,
            vision_gaps: GapPolicy::Reject,
            command_gaps: GapPolicy::Accept,
        }
    }
}

/// Per-channel ordering state.
#[derive(Debug, Clone, Copy, Default)]
pub struct Ordering {
    publisher: Option<u128>,
    last_sequence: u32,
    last_stamp: Option<Instant>,
    /// Messages lost according to sequence gaps.
    pub lost: u64,
    /// Times a new publisher took over (a restarted process).
    pub publisher_changes: u64,
}

impl Ordering {
    /// Check the sequence number of a message from `publisher`; updates the
    /// sequence state (not the stamp: see [`Ordering::check_stamp`]).
    pub fn check_sequence(
        &mut self,
        publisher: u128,
        sequence: u32,
        gaps: GapPolicy,
    ) -> Result<(), RejectReason> {
        if self.publisher != Some(publisher) {
            if self.publisher.is_some() {
                self.publisher_changes += 1;
            }
            self.publisher = Some(publisher);
            self.last_sequence = sequence;
            return Ok(());
        }
        let step = sequence.wrapping_sub(self.last_sequence);
        if step == 0 {
            return Err(RejectReason::Duplicate);
        }
        if step > u32::MAX / 2 {
            return Err(RejectReason::SequenceBackwards);
        }
        self.last_sequence = sequence;
        if step > 1 {
            self.lost += u64::from(step - 1);
            if gaps == GapPolicy::Reject {
                return Err(RejectReason::SequenceGap);
            }
        }
        Ok(())
    }

    /// Check a stamp against the previous accepted one and the clock.
    pub fn check_stamp(
        &self,
        stamp: Instant,
        now: Instant,
        limits: &Limits,
    ) -> Result<(), RejectReason> {
        if let Some(last) = self.last_stamp {
            if stamp <= last {
                return Err(RejectReason::StampNotIncreasing);
            }
        }
        if stamp > now.saturating_add(limits.max_future) {
            return Err(RejectReason::StampInFuture);
        }
        if now.saturating_since(stamp) > limits.max_age {
            return Err(RejectReason::StampTooOld);
        }
        Ok(())
    }

    /// Record the stamp of an accepted message.
    pub fn accept_stamp(&mut self, stamp: Instant) {
        self.last_stamp = Some(stamp);
    }
}

/// Check that a header announces exactly `T`.
pub fn check_header<T: WireMessage>(header: &WireHeader) -> Result<(), RejectReason> {
    if header.matches::<T>() {
        Ok(())
    } else {
        Err(RejectReason::TypeMismatch)
    }
}

fn finite(values: &[f64]) -> Result<(), RejectReason> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(RejectReason::NonFinite)
    }
}

fn within(values: &[f64], bound: f64) -> Result<(), RejectReason> {
    if values.iter().all(|v| v.abs() <= bound) {
        Ok(())
    } else {
        Err(RejectReason::OutOfRange)
    }
}

/// Check the values of a vision summary.
pub fn check_vision(v: &VisionSummary, limits: &Limits) -> Result<(), RejectReason> {
    if v.reserved != [0; 3] {
        return Err(RejectReason::Padding);
    }
    if v.moving > 1 {
        return Err(RejectReason::BadCode);
    }
    finite(&[
        v.mean_flow[0],
        v.mean_flow[1],
        v.mean_direction,
        v.coherence,
    ])?;
    if v.tracked > limits.max_points || v.inliers > v.tracked {
        return Err(RejectReason::OutOfRange);
    }
    if v.moving == 1 && v.inliers == 0 {
        return Err(RejectReason::OutOfRange);
    }
    // (−π, π], with a rounding allowance; atan2 can return −π exactly.
    if v.mean_direction.abs() > PI + 1e-9 {
        return Err(RejectReason::OutOfRange);
    }
    if !(0.0..=1.0 + 1e-9).contains(&v.coherence) {
        return Err(RejectReason::OutOfRange);
    }
    if v.mean_flow[0].hypot(v.mean_flow[1]) > limits.max_flow_px_s {
        return Err(RejectReason::OutOfRange);
    }
    Ok(())
}

/// Check the values of a planner message (design §6: times > 0 and strictly
/// increasing, finite values, at most the capacity) in either plan layout
/// (`tandem_hal::msg::plan_layout`): an unknown layout code is a
/// [`RejectReason::BadCode`]; a DoF count outside the layout's range (layout
/// 1: 0, layout 2: 1..=8, layout 3: 3) or more constraints than its
/// capacity (8, 16, 8)
/// [`RejectReason::OutOfRange`]; a kind code or value set beyond the DoF
/// count [`RejectReason::Padding`] (entries past `n_constraints` are not
/// looked at).
pub fn check_plan(p: &PlannerMessage, limits: &Limits) -> Result<(), RejectReason> {
    if p.reserved != [0; 7] {
        return Err(RejectReason::Padding);
    }
    if p.mode != 255 && Mode::from_code(p.mode).is_none() {
        return Err(RejectReason::BadCode);
    }
    let (Some(dofs), Some(capacity)) = (p.dofs(), p.capacity()) else {
        return Err(RejectReason::BadCode);
    };
    let dofs_ok = match p.layout {
        plan_layout::TASK => p.n_dofs == 0,
        plan_layout::ORIENTATION => usize::from(p.n_dofs) == dofs,
        _ => (1..=MAX_PLAN_DOFS).contains(&dofs),
    };
    if !dofs_ok {
        return Err(RejectReason::OutOfRange);
    }
    let n_c = usize::from(p.n_constraints);
    let n_t = usize::from(p.n_targets);
    if n_c > capacity || n_t > MAX_TARGETS {
        return Err(RejectReason::OutOfRange);
    }
    let mut previous = 0.0;
    for c in p.constraints.iter().take(n_c) {
        let unused = |i: usize| {
            c.kind.get(i).is_some_and(|k| *k != constraint_kind::FREE)
                || c.position.get(i).is_some_and(|v| *v != 0.0)
                || c.velocity.get(i).is_some_and(|v| *v != 0.0)
                || c.acceleration.get(i).is_some_and(|v| *v != 0.0)
        };
        if (dofs..MAX_PLAN_DOFS).any(unused) {
            return Err(RejectReason::Padding);
        }
        if c.kind.iter().any(|k| *k > constraint_kind::FULL) {
            return Err(RejectReason::BadCode);
        }
        finite(&[c.time])?;
        finite(&c.position)?;
        finite(&c.velocity)?;
        finite(&c.acceleration)?;
        if c.time <= previous || c.time > limits.max_plan_time {
            return Err(RejectReason::OutOfRange);
        }
        within(&c.position, limits.max_plan_value)?;
        within(&c.velocity, limits.max_plan_value)?;
        within(&c.acceleration, limits.max_plan_value)?;
        previous = c.time;
    }
    for t in p.targets.iter().take(n_t) {
        if t.reserved != [0; 3] {
            return Err(RejectReason::Padding);
        }
        if t.enabled > 1 {
            return Err(RejectReason::BadCode);
        }
        finite(&t.position)?;
        finite(&[t.relevance])?;
        within(&t.position, limits.max_plan_value)?;
    }
    Ok(())
}

/// Check an operator command.
pub fn check_operator(c: &OperatorCommand) -> Result<(), RejectReason> {
    if c.reserved != [0; 2] {
        return Err(RejectReason::Padding);
    }
    match OperatorCode::from_code(c.code) {
        None => Err(RejectReason::BadCode),
        Some(OperatorCode::SetMode) if Mode::from_code(c.mode).is_none() => {
            Err(RejectReason::BadCode)
        }
        Some(_) => Ok(()),
    }
}

/// Check a behaviour set (seed 003): count, m_h in [0, 1], finite targets
/// and task influences, 0/1 flags, unique ids, the mode code, zero padding.
pub fn check_behaviours(b: &BehaviourSet) -> Result<(), RejectReason> {
    if b.reserved != [0; 2]
        || b.behaviours
            .iter()
            .take(usize::from(b.count))
            .any(|x| x.reserved != [0; 2])
    {
        return Err(RejectReason::Padding);
    }
    if b.mode != 255 && Mode::from_code(b.mode).is_none() {
        return Err(RejectReason::BadCode);
    }
    match tandem_kernel::task::check_set(b) {
        Ok(()) => Ok(()),
        Err(tandem_kernel::task::SetError::NonFinite(_)) => Err(RejectReason::NonFinite),
        Err(tandem_kernel::task::SetError::Flag(_)) => Err(RejectReason::BadCode),
        Err(_) => Err(RejectReason::OutOfRange),
    }
}

/// Check hand-over cues (seed 001): each cue is 0 or 1, the force finite.
/// A force outside [0, 1] is a valid observation — the kernel grades it
/// "too low" (design §7) — so it passes.
pub fn check_handover(c: &HandoverCues) -> Result<(), RejectReason> {
    if [
        c.is_holding_object,
        c.arm_extended,
        c.palm_downward,
        c.held_at_end,
    ]
    .iter()
    .any(|v| *v > 1)
    {
        return Err(RejectReason::BadCode);
    }
    finite(&[c.force])
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_hal::msg::PlanConstraint;

    #[test]
    fn handover_cues_need_binary_cues_and_a_finite_force() {
        let good = HandoverCues {
            stamp: Instant(1_000),
            sequence: 1,
            is_holding_object: 1,
            arm_extended: 1,
            palm_downward: 0,
            held_at_end: 1,
            force: 0.8,
        };
        assert_eq!(check_handover(&good), Ok(()));
        // Out of [0, 1] is graded by the kernel, not refused here.
        assert_eq!(check_handover(&HandoverCues { force: 1.5, ..good }), Ok(()));
        assert_eq!(
            check_handover(&HandoverCues {
                force: -0.2,
                ..good
            }),
            Ok(())
        );
        assert_eq!(
            check_handover(&HandoverCues {
                force: f64::NAN,
                ..good
            }),
            Err(RejectReason::NonFinite)
        );
        for i in 0..4 {
            let mut c = good;
            *[
                &mut c.is_holding_object,
                &mut c.arm_extended,
                &mut c.palm_downward,
                &mut c.held_at_end,
            ][i] = 2;
            assert_eq!(check_handover(&c), Err(RejectReason::BadCode), "cue {i}");
        }
    }

    fn good_vision() -> VisionSummary {
        VisionSummary {
            stamp: Instant(1_000),
            sequence: 1,
            tracked: 40,
            inliers: 36,
            moving: 1,
            reserved: [0; 3],
            mean_flow: [-30.0, 1.0],
            mean_direction: (1.0f64).atan2(-30.0),
            coherence: 0.97,
        }
    }

    #[test]
    fn a_good_summary_passes_and_each_defect_is_named() {
        let l = Limits::default();
        assert_eq!(check_vision(&good_vision(), &l), Ok(()));
        type Case = (fn(&mut VisionSummary), RejectReason);
        let cases: [Case; 9] = [
            (|v| v.mean_flow[0] = f64::NAN, RejectReason::NonFinite),
            (|v| v.coherence = f64::INFINITY, RejectReason::NonFinite),
            (|v| v.mean_direction = 3.2, RejectReason::OutOfRange),
            (|v| v.coherence = 1.5, RejectReason::OutOfRange),
            (|v| v.coherence = -0.1, RejectReason::OutOfRange),
            (|v| v.inliers = 41, RejectReason::OutOfRange),
            (|v| v.tracked = 20_000, RejectReason::OutOfRange),
            (|v| v.moving = 2, RejectReason::BadCode),
            (|v| v.reserved[1] = 7, RejectReason::Padding),
        ];
        for (mutate, reason) in cases {
            let mut v = good_vision();
            mutate(&mut v);
            assert_eq!(check_vision(&v, &l), Err(reason), "{v:?}");
        }
        let mut still = good_vision();
        still.inliers = 0;
        assert_eq!(check_vision(&still, &l), Err(RejectReason::OutOfRange));
        still.moving = 0;
        assert_eq!(check_vision(&still, &l), Ok(()));
    }

    #[test]
    fn sequences_restart_with_a_new_publisher_and_gaps_follow_the_policy() {
        let mut o = Ordering::default();
        assert_eq!(o.check_sequence(7, 10, GapPolicy::Reject), Ok(()));
        assert_eq!(o.check_sequence(7, 11, GapPolicy::Reject), Ok(()));
        assert_eq!(
            o.check_sequence(7, 11, GapPolicy::Reject),
            Err(RejectReason::Duplicate)
        );
        assert_eq!(
            o.check_sequence(7, 9, GapPolicy::Reject),
            Err(RejectReason::SequenceBackwards)
        );
        assert_eq!(
            o.check_sequence(7, 14, GapPolicy::Reject),
            Err(RejectReason::SequenceGap)
        );
        assert_eq!(o.lost, 2);
        // resynchronised after the gap
        assert_eq!(o.check_sequence(7, 15, GapPolicy::Reject), Ok(()));
        assert_eq!(o.check_sequence(7, 17, GapPolicy::Accept), Ok(()));
        assert_eq!(o.lost, 3);
        // restarted process: new publisher id, sequence from 0
        assert_eq!(o.check_sequence(8, 0, GapPolicy::Reject), Ok(()));
        assert_eq!(o.publisher_changes, 1);
        // wrap-around is a step of one
        let mut w = Ordering::default();
        assert_eq!(w.check_sequence(1, u32::MAX, GapPolicy::Reject), Ok(()));
        assert_eq!(w.check_sequence(1, 0, GapPolicy::Reject), Ok(()));
    }

    #[test]
    fn stamps_must_increase_and_be_recent() {
        let l = Limits::default();
        let mut o = Ordering::default();
        let now = Instant(10_000_000_000);
        assert_eq!(o.check_stamp(Instant(9_990_000_000), now, &l), Ok(()));
        o.accept_stamp(Instant(9_990_000_000));
        assert_eq!(
            o.check_stamp(Instant(9_990_000_000), now, &l),
            Err(RejectReason::StampNotIncreasing)
        );
        assert_eq!(
            o.check_stamp(Instant(9_000_000_000), now, &l),
            Err(RejectReason::StampNotIncreasing)
        );
        assert_eq!(
            o.check_stamp(Instant(10_100_000_000), now, &l),
            Err(RejectReason::StampInFuture)
        );
        let fresh = Ordering::default();
        assert_eq!(
            fresh.check_stamp(Instant(8_000_000_000), now, &l),
            Err(RejectReason::StampTooOld)
        );
    }

    fn plan(times: &[f64]) -> PlannerMessage {
        let mut p = PlannerMessage {
            mode: 255,
            n_constraints: times.len() as u8,
            ..Default::default()
        };
        for (c, t) in p.constraints.iter_mut().zip(times) {
            *c = PlanConstraint {
                time: *t,
                kind: [
                    constraint_kind::FULL,
                    constraint_kind::FULL,
                    constraint_kind::FULL,
                    constraint_kind::FULL,
                    0,
                    0,
                    0,
                    0,
                ],
                ..Default::default()
            };
        }
        p
    }

    #[test]
    fn plans_need_positive_increasing_times_and_valid_codes() {
        let l = Limits::default();
        assert_eq!(check_plan(&plan(&[0.5, 1.0, 2.0]), &l), Ok(()));
        assert_eq!(
            check_plan(&plan(&[0.5, 0.5]), &l),
            Err(RejectReason::OutOfRange)
        );
        assert_eq!(check_plan(&plan(&[0.0]), &l), Err(RejectReason::OutOfRange));
        assert_eq!(
            check_plan(&plan(&[f64::NAN]), &l),
            Err(RejectReason::NonFinite)
        );
        let mut p = plan(&[1.0]);
        p.constraints[0].position[2] = f64::NEG_INFINITY;
        assert_eq!(check_plan(&p, &l), Err(RejectReason::NonFinite));
        let mut p = plan(&[1.0]);
        p.constraints[0].kind[3] = 9;
        assert_eq!(check_plan(&p, &l), Err(RejectReason::BadCode));
        let mut p = plan(&[1.0]);
        p.n_constraints = 9;
        assert_eq!(check_plan(&p, &l), Err(RejectReason::OutOfRange));
        let mut p = plan(&[1.0]);
        p.mode = 3;
        assert_eq!(check_plan(&p, &l), Err(RejectReason::BadCode));
        // entries past n_constraints are not looked at
        let mut p = plan(&[1.0]);
        p.constraints[5].time = f64::NAN;
        assert_eq!(check_plan(&p, &l), Ok(()));
    }

    #[test]
    fn plan_layouts_are_checked() {
        use tandem_hal::msg::{plan_layout, PLAN_CAPACITY};
        let l = Limits::default();
        // layout 1: DoFs beyond 4 are padding, n_dofs must be 0, 8 at most
        let mut p = plan(&[1.0]);
        p.constraints[0].kind[4] = constraint_kind::PARTIAL;
        assert_eq!(check_plan(&p, &l), Err(RejectReason::Padding));
        let mut p = plan(&[1.0]);
        p.constraints[0].velocity[7] = 1.0;
        assert_eq!(check_plan(&p, &l), Err(RejectReason::Padding));
        let mut p = plan(&[1.0]);
        p.n_dofs = 4;
        assert_eq!(check_plan(&p, &l), Err(RejectReason::OutOfRange));
        let times: Vec<f64> = (1..=PLAN_CAPACITY).map(|i| 0.1 * i as f64).collect();
        assert_eq!(check_plan(&plan(&times), &l), Err(RejectReason::OutOfRange));
        // layout 2: 8 DoFs, 16 constraints
        let mut p = plan(&times);
        p.layout = plan_layout::DOFS;
        p.n_dofs = 8;
        for c in p.constraints.iter_mut() {
            c.kind = [constraint_kind::PARTIAL; 8];
            c.position = [0.25; 8];
        }
        assert_eq!(check_plan(&p, &l), Ok(()));
        for n_dofs in [0, 9, 255] {
            let mut q = p;
            q.n_dofs = n_dofs;
            assert_eq!(check_plan(&q, &l), Err(RejectReason::OutOfRange));
        }
        let mut q = p;
        q.n_dofs = 7;
        assert_eq!(check_plan(&q, &l), Err(RejectReason::Padding));
        let mut q = p;
        q.n_constraints = PLAN_CAPACITY as u8 + 1;
        assert_eq!(check_plan(&q, &l), Err(RejectReason::OutOfRange));
        let mut q = p;
        q.constraints[15].position[7] = f64::NAN;
        assert_eq!(check_plan(&q, &l), Err(RejectReason::NonFinite));
        let mut q = p;
        q.constraints[3].kind[6] = 3;
        assert_eq!(check_plan(&q, &l), Err(RejectReason::BadCode));
        let mut q = p;
        q.constraints[9].time = q.constraints[8].time;
        assert_eq!(check_plan(&q, &l), Err(RejectReason::OutOfRange));
        let mut q = p;
        q.constraints[2].position[5] = 1e9;
        assert_eq!(check_plan(&q, &l), Err(RejectReason::OutOfRange));
        for layout in [0, 4, 255] {
            let mut q = p;
            q.layout = layout;
            assert_eq!(check_plan(&q, &l), Err(RejectReason::BadCode));
        }
        let mut q = p;
        q.reserved[6] = 1;
        assert_eq!(check_plan(&q, &l), Err(RejectReason::Padding));
        // layout 3: an orientation plan, exactly 3 DoFs, 8 constraints at most
        let mut o = plan(&[1.0, 2.0]);
        o.layout = plan_layout::ORIENTATION;
        o.n_dofs = 3;
        for c in o.constraints.iter_mut().take(2) {
            c.kind = [constraint_kind::FREE; 8];
            c.position = [0.0; 8];
            c.kind[..3].copy_from_slice(&[constraint_kind::FULL; 3]);
            c.position[..3].copy_from_slice(&[0.3, -0.1, 0.2]);
        }
        assert_eq!(check_plan(&o, &l), Ok(()));
        for n_dofs in [0, 2, 4, 8] {
            let mut q = o;
            q.n_dofs = n_dofs;
            assert_eq!(check_plan(&q, &l), Err(RejectReason::OutOfRange));
        }
        let mut q = o;
        q.constraints[1].position[3] = 0.5;
        assert_eq!(check_plan(&q, &l), Err(RejectReason::Padding));
        let mut q = o;
        q.n_constraints = tandem_hal::msg::MAX_PLAN_CONSTRAINTS as u8 + 1;
        assert_eq!(check_plan(&q, &l), Err(RejectReason::OutOfRange));
    }

    #[test]
    fn operator_codes_are_checked() {
        assert_eq!(
            check_operator(&OperatorCommand {
                sequence: 1,
                code: 0,
                mode: 0,
                reserved: [0; 2]
            }),
            Ok(())
        );
        assert_eq!(
            check_operator(&OperatorCommand {
                sequence: 1,
                code: 9,
                mode: 0,
                reserved: [0; 2]
            }),
            Err(RejectReason::BadCode)
        );
        assert_eq!(
            check_operator(&OperatorCommand {
                sequence: 1,
                code: 4,
                mode: 7,
                reserved: [0; 2]
            }),
            Err(RejectReason::BadCode)
        );
    }
}
