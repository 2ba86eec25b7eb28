//! The Linux HAL's host link over iceoryx2 ([`IoxHostLink`]).
//!
//! **Fair polling.** The five inbound channels (operator, planner, hand-over
//! cues, vision, behaviours) are served round robin: each [`HostLink::poll`] call starts
//! at the channel after the one served last, makes at most one `receive()`
//! per channel until one yields a message or a rejection, and returns it.
//! [`HostLink::begin_tick`] (the kernel calls it once per tick) gives every
//! channel a fresh budget of [`HostLinkConfig::channel_budget`] messages
//! (accepted or rejected) and moves the first channel of the tick on by one,
//! so the order rotates every tick. A channel that spent its budget is
//! skipped until the next tick; `Ok(None)` means every channel is empty or
//! spent. With the kernel's budget of polls per tick at least channels ×
//! budget, a flood on one channel costs every other channel nothing: each
//! one's pending message is read in the same tick (design §10). Callers that
//! never call `begin_tick` get the budget once, then only `Ok(None)`.
//!
//! Nothing here waits: iceoryx2's publish-subscribe has no wake-up of its own
//! (design §10), and the subscriber is only ever polled.
//!
//! A message that fails validation ([`super::validate`]) is dropped, counted
//! in [`LinkStats`], and reported as `Err(LinkError::Rejected)` (kind
//! `Malformed`) so that the kernel can count host rejects too; the next
//! `poll` continues with the next channel.
//!
//! **Counters in telemetry.** [`HostLink::publish`] copies the kernel's sample
//! and fills in the link's own counters (`Telemetry::link` per channel:
//! accepted, rejected, lost, late; `Telemetry::link_rejects` per reason)
//! before it sends it, so every telemetry reader sees them.
//!
//! Telemetry is published with `DiscardData` on a safe-overflow service: when
//! no sample memory is free the sample is dropped and counted, never waited for.

use super::clock::monotonic_now;
use super::config::{Channel, IpcConfig};
use super::endpoint::{CleanupReport, Endpoint, Received, Receiver, Sender, Sent};
use super::error::LinkError;
use super::validate::{self, GapPolicy, Limits, Ordering, RejectReason};
use tandem_hal::msg::{
    BehaviourSet, ChannelCounters, HandoverCues, HostMessage, OperatorCommand, PlannerMessage,
    Telemetry, VisionSummary, HOST_CHANNELS, LINK_REJECT_REASONS,
};
use tandem_hal::{HostLink, Instant};

/// Counters of one inbound channel.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct ChannelStats {
    /// Messages delivered to the kernel.
    pub accepted: u64,
    /// Messages rejected, per [`RejectReason::index`].
    pub rejected: [u64; RejectReason::COUNT],
    /// Messages lost according to sequence gaps.
    pub lost: u64,
    /// Times a new publisher took over (a restarted process).
    pub publisher_changes: u64,
    /// `receive()` failures.
    pub receive_errors: u64,
    /// When the last message was accepted (host link clock).
    pub last_accepted: Option<Instant>,
}

impl ChannelStats {
    /// All rejections.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.iter().sum()
    }
    /// Rejections for one reason.
    pub fn rejected_for(&self, reason: RejectReason) -> u64 {
        self.rejected.get(reason.index()).copied().unwrap_or(0)
    }
}

/// Counters of the host link.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct LinkStats {
    /// Vision channel.
    pub vision: ChannelStats,
    /// Planner channel.
    pub planner: ChannelStats,
    /// Operator channel.
    pub operator: ChannelStats,
    /// Hand-over cue channel.
    pub handover: ChannelStats,
    /// Behaviour-set channel (the working memory).
    pub behaviours: ChannelStats,
    /// Telemetry samples published.
    pub telemetry_sent: u64,
    /// Telemetry samples dropped (no free sample memory).
    pub telemetry_dropped: u64,
    /// Start-up clean-up of dead nodes.
    pub cleanup: CleanupReport,
}

impl LinkStats {
    /// All rejections on every channel.
    pub fn rejected_total(&self) -> u64 {
        self.vision.rejected_total()
            + self.planner.rejected_total()
            + self.operator.rejected_total()
            + self.handover.rejected_total()
            + self.behaviours.rejected_total()
    }
}

/// Settings of the host link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HostLinkConfig {
    /// Validation ranges and gap policies.
    pub limits: Limits,
    /// Publish every n-th telemetry sample (1: every tick).
    pub telemetry_decimation: u32,
    /// Messages (accepted or rejected) each inbound channel may deliver per
    /// tick (at least 1). The default, [`DEFAULT_CHANNEL_BUDGET`], times the
    /// five channels is the kernel's polls per tick.
    pub channel_budget: u32,
}

/// Default of [`HostLinkConfig::channel_budget`].
pub const DEFAULT_CHANNEL_BUDGET: u32 = 4;

impl Default for HostLinkConfig {
    fn default() -> Self {
        HostLinkConfig {
            limits: Limits::default(),
            telemetry_decimation: 1,
            channel_budget: DEFAULT_CHANNEL_BUDGET,
        }
    }
}

/// The inbound channels, in [`Telemetry::link`] order.
pub const INBOUND: [Channel; HOST_CHANNELS] = [
    Channel::Operator,
    Channel::Planner,
    Channel::Handover,
    Channel::Vision,
    Channel::Behaviours,
];
const _: () = assert!(RejectReason::COUNT == LINK_REJECT_REASONS);

/// The kernel's host link over iceoryx2 shared memory.
pub struct IoxHostLink {
    endpoint: Endpoint,
    vision: Receiver<VisionSummary>,
    planner: Receiver<PlannerMessage>,
    operator: Receiver<OperatorCommand>,
    handover: Receiver<HandoverCues>,
    behaviours: Receiver<BehaviourSet>,
    telemetry: Sender<Telemetry>,
    order: [Ordering; INBOUND.len()],
    config: HostLinkConfig,
    stats: LinkStats,
    publish_calls: u64,
    /// The channel (index into [`INBOUND`]) the next poll tries first.
    cursor: usize,
    /// The channel the current tick started with (rotates every tick).
    first: usize,
    /// Messages each channel delivered this tick.
    used: [u32; INBOUND.len()],
}

impl core::fmt::Debug for IoxHostLink {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("IoxHostLink")
            .field("endpoint", &self.endpoint)
            .field("stats", &self.stats)
            .finish()
    }
}

impl IoxHostLink {
    /// Open the kernel's side: create the node `tandem-kernel` (cleaning up
    /// dead nodes first), open the vision, planner, operator and hand-over
    /// subscribers and the telemetry publisher.
    pub fn open(ipc: &IpcConfig, config: HostLinkConfig) -> Result<Self, LinkError> {
        let endpoint = Endpoint::open(ipc, "tandem-kernel")?;
        let vision = endpoint.receiver::<VisionSummary>(Channel::Vision)?;
        let planner = endpoint.receiver::<PlannerMessage>(Channel::Planner)?;
        let operator = endpoint.receiver::<OperatorCommand>(Channel::Operator)?;
        let handover = endpoint.receiver::<HandoverCues>(Channel::Handover)?;
        let behaviours = endpoint.receiver::<BehaviourSet>(Channel::Behaviours)?;
        let telemetry = endpoint.sender::<Telemetry>(Channel::Telemetry)?;
        let stats = LinkStats {
            cleanup: endpoint.cleanup(),
            ..LinkStats::default()
        };
        Ok(IoxHostLink {
            endpoint,
            vision,
            planner,
            operator,
            handover,
            behaviours,
            telemetry,
            order: [Ordering::default(); INBOUND.len()],
            config: HostLinkConfig {
                telemetry_decimation: config.telemetry_decimation.max(1),
                channel_budget: config.channel_budget.max(1),
                ..config
            },
            stats,
            publish_calls: 0,
            cursor: 0,
            first: 0,
            used: [0; INBOUND.len()],
        })
    }

    /// The counters.
    pub fn stats(&self) -> LinkStats {
        let mut s = self.stats;
        for (i, c) in INBOUND.iter().enumerate() {
            if let Some(o) = self.order.get(i) {
                let cs = Self::channel_stats_mut(&mut s, *c);
                cs.lost = o.lost;
                cs.publisher_changes = o.publisher_changes;
            }
        }
        s
    }

    /// Publishers currently attached to a channel (dead ones count until
    /// they are cleaned up).
    pub fn publishers(&self, channel: Channel) -> usize {
        match channel {
            Channel::Vision => self.vision.service().publishers(),
            Channel::Planner => self.planner.service().publishers(),
            Channel::Operator => self.operator.service().publishers(),
            Channel::Handover => self.handover.service().publishers(),
            Channel::Behaviours => self.behaviours.service().publishers(),
            _ => 0,
        }
    }

    /// Write the link's counters into a telemetry sample
    /// ([`Telemetry::link`], [`Telemetry::link_rejects`]), saturating at
    /// `u32::MAX`.
    pub fn fill_counters(&self, t: &mut Telemetry) {
        let s = self.stats();
        let sat = |v: u64| u32::try_from(v).unwrap_or(u32::MAX);
        for (dst, c) in t.link.iter_mut().zip(INBOUND) {
            let cs = match c {
                Channel::Vision => &s.vision,
                Channel::Planner => &s.planner,
                Channel::Handover => &s.handover,
                Channel::Behaviours => &s.behaviours,
                _ => &s.operator,
            };
            *dst = ChannelCounters {
                accepted: sat(cs.accepted),
                rejected: sat(cs.rejected_total()),
                lost: sat(cs.lost),
                late: sat(cs.rejected_for(RejectReason::StampTooOld)),
            };
        }
        for (i, dst) in t.link_rejects.iter_mut().enumerate() {
            let n: u64 = [
                &s.operator,
                &s.planner,
                &s.handover,
                &s.vision,
                &s.behaviours,
            ]
            .iter()
            .map(|c| c.rejected.get(i).copied().unwrap_or(0))
            .sum();
            *dst = sat(n);
        }
    }

    /// The node of this link.
    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    fn channel_stats_mut(s: &mut LinkStats, channel: Channel) -> &mut ChannelStats {
        match channel {
            Channel::Vision => &mut s.vision,
            Channel::Planner => &mut s.planner,
            Channel::Handover => &mut s.handover,
            Channel::Behaviours => &mut s.behaviours,
            _ => &mut s.operator,
        }
    }

    fn gaps(&self, channel: Channel) -> GapPolicy {
        match channel {
            // The kernel's hand-over trust refuses the cue after a gap
            // itself; the link delivers it so that it is counted there once.
            Channel::Vision => self.config.limits.vision_gaps,
            _ => self.config.limits.command_gaps,
        }
    }

    /// One `receive()` on `channel`, validated.
    fn poll_channel(
        &mut self,
        slot: usize,
        channel: Channel,
    ) -> Result<Option<HostMessage>, LinkError> {
        let limits = self.config.limits;
        let gaps = self.gaps(channel);
        let received = match channel {
            Channel::Vision => self.vision.receive().map(|r| r.map(Incoming::Vision)),
            Channel::Planner => self.planner.receive().map(|r| r.map(Incoming::Plan)),
            Channel::Handover => self.handover.receive().map(|r| r.map(Incoming::Handover)),
            Channel::Behaviours => self
                .behaviours
                .receive()
                .map(|r| r.map(Incoming::Behaviours)),
            _ => self.operator.receive().map(|r| r.map(Incoming::Operator)),
        };
        let incoming = match received {
            Ok(Some(m)) => m,
            Ok(None) => return Ok(None),
            Err(e) => {
                Self::channel_stats_mut(&mut self.stats, channel).receive_errors += 1;
                return Err(e);
            }
        };
        let now = monotonic_now();
        let Some(order) = self.order.get_mut(slot) else {
            return Ok(None);
        };
        let verdict = incoming.validate(order, now, &limits, gaps);
        let stats = Self::channel_stats_mut(&mut self.stats, channel);
        match verdict {
            Ok(msg) => {
                stats.accepted += 1;
                stats.last_accepted = Some(now);
                Ok(Some(msg))
            }
            Err(reason) => {
                if let Some(n) = stats.rejected.get_mut(reason.index()) {
                    *n += 1;
                }
                log::debug!("{} message rejected: {reason}", channel.name());
                Err(LinkError::Rejected { channel, reason })
            }
        }
    }
}

#[allow(clippy::large_enum_variant)] // short-lived, on the stack; boxing would allocate per message
enum Incoming {
    Vision(Received<VisionSummary>),
    Plan(Received<PlannerMessage>),
    Operator(Received<OperatorCommand>),
    Handover(Received<HandoverCues>),
    Behaviours(Received<BehaviourSet>),
}

impl Incoming {
    fn validate(
        self,
        order: &mut Ordering,
        now: Instant,
        limits: &Limits,
        gaps: GapPolicy,
    ) -> Result<HostMessage, RejectReason> {
        match self {
            Incoming::Vision(r) => {
                validate::check_header::<VisionSummary>(&r.header)?;
                order.check_sequence(r.publisher, r.payload.sequence, gaps)?;
                order.check_stamp(r.payload.stamp, now, limits)?;
                validate::check_vision(&r.payload, limits)?;
                order.accept_stamp(r.payload.stamp);
                Ok(HostMessage::Vision(r.payload))
            }
            Incoming::Plan(r) => {
                validate::check_header::<PlannerMessage>(&r.header)?;
                order.check_sequence(r.publisher, r.payload.sequence, gaps)?;
                // A plan's stamp only has to increase: the planner's history
                // sample may legitimately be old when the kernel (re)starts.
                order.check_stamp(
                    r.payload.stamp,
                    now,
                    &Limits {
                        max_age: tandem_hal::Duration(u64::MAX),
                        ..*limits
                    },
                )?;
                validate::check_plan(&r.payload, limits)?;
                order.accept_stamp(r.payload.stamp);
                Ok(HostMessage::Plan(r.payload))
            }
            Incoming::Operator(r) => {
                validate::check_header::<OperatorCommand>(&r.header)?;
                order.check_sequence(r.publisher, r.payload.sequence, gaps)?;
                validate::check_operator(&r.payload)?;
                Ok(HostMessage::Operator(r.payload))
            }
            Incoming::Handover(r) => {
                validate::check_header::<HandoverCues>(&r.header)?;
                order.check_sequence(r.publisher, r.payload.sequence, gaps)?;
                order.check_stamp(r.payload.stamp, now, limits)?;
                validate::check_handover(&r.payload)?;
                order.accept_stamp(r.payload.stamp);
                Ok(HostMessage::Handover(r.payload))
            }
            Incoming::Behaviours(r) => {
                validate::check_header::<BehaviourSet>(&r.header)?;
                order.check_sequence(r.publisher, r.payload.sequence, gaps)?;
                // Like a plan: the set in force may be old when the kernel
                // starts (one-sample history); its stamp only has to increase.
                order.check_stamp(
                    r.payload.stamp,
                    now,
                    &Limits {
                        max_age: tandem_hal::Duration(u64::MAX),
                        ..*limits
                    },
                )?;
                validate::check_behaviours(&r.payload)?;
                order.accept_stamp(r.payload.stamp);
                Ok(HostMessage::Behaviours(r.payload))
            }
        }
    }
}

impl HostLink for IoxHostLink {
    type Error = LinkError;

    fn begin_tick(&mut self) {
        self.used = [0; INBOUND.len()];
        self.first = (self.first + 1) % INBOUND.len();
        self.cursor = self.first;
    }

    fn poll(&mut self) -> Result<Option<HostMessage>, LinkError> {
        let budget = self.config.channel_budget;
        for k in 0..INBOUND.len() {
            let slot = (self.cursor + k) % INBOUND.len();
            let (Some(channel), Some(used)) = (INBOUND.get(slot).copied(), self.used.get(slot))
            else {
                continue;
            };
            if *used >= budget {
                continue;
            }
            let r = self.poll_channel(slot, channel);
            if matches!(r, Ok(None)) {
                continue;
            }
            // A message, a rejection or a failed receive: it costs the
            // channel one of its budget, and the next poll starts after it.
            if let Some(u) = self.used.get_mut(slot) {
                *u += 1;
            }
            self.cursor = (slot + 1) % INBOUND.len();
            return r;
        }
        Ok(None)
    }

    fn publish(&mut self, telemetry: &Telemetry) -> Result<(), LinkError> {
        self.publish_calls += 1;
        if !(self.publish_calls - 1).is_multiple_of(u64::from(self.config.telemetry_decimation)) {
            return Ok(());
        }
        let mut sample = *telemetry;
        self.fill_counters(&mut sample);
        match self.telemetry.send(&sample)? {
            Sent::Delivered(_) => self.stats.telemetry_sent += 1,
            Sent::Dropped => self.stats.telemetry_dropped += 1,
        }
        Ok(())
    }
}
