//! Running a scenario with the in-process plant.

use super::metrics::{self, Verdict};
use super::Scenario;
use crate::inproc::{Record, Simulation};
use std::collections::BTreeMap;
use tandem_hal::msg::{HostMessage, OperatorCommand, PlanTarget, PlannerMessage};
use tandem_kernel::{GantryConfig, KernelConfig};

/// The result of one scenario.
pub struct Outcome {
    /// Recorded ticks.
    pub records: Vec<Record>,
    /// Metrics.
    pub metrics: BTreeMap<String, f64>,
    /// Criteria verdicts.
    pub verdicts: Vec<Verdict>,
    /// State transitions as text.
    pub transitions: Vec<String>,
    /// Why the run failed before its end (a process died, a timeout), if it
    /// did; the records, metrics and verdicts cover what ran.
    pub failure: Option<String>,
    /// The joint turn of a `[contact]` scenario (its 200 Hz samples and
    /// actions), for the report.
    pub contact: Option<super::contact::ContactTrace>,
    /// The assisting planner's workspace and what it did (an `[assist]`
    /// scenario), for the report.
    pub assist: Option<(crate::assist_plan::Workspace, super::assist::AssistLog)>,
}

/// The kernel configuration a scenario asks for, checked.
pub fn kernel_config(s: &Scenario) -> anyhow::Result<KernelConfig> {
    s.robot()
        .and_then(|r| {
            r.kernel(s.kernel)
                .map_err(|e| anyhow::anyhow!("kernel: {e}"))
        })
        .map_err(|e| anyhow::anyhow!("scenario `{}`: {e}", s.name))?;
    Ok(s.kernel)
}

/// The planner message of a scenario event's plan.
pub fn plan_message(seq: u32, p: &super::PlanSpec) -> anyhow::Result<PlannerMessage> {
    let mut m = PlannerMessage {
        sequence: seq,
        mode: 255,
        ..PlannerMessage::default()
    };
    if let Some(mode) = p.mode {
        m.mode = mode as u8;
    }
    m.n_targets = p.targets.len() as u8;
    for (d, t) in m.targets.iter_mut().zip(p.targets.iter()) {
        *d = PlanTarget {
            position: t.position,
            relevance: t.relevance,
            id: 0,
            enabled: u8::from(t.enabled),
            reserved: [0; 3],
        };
    }
    Ok(m)
}

/// The orientation plan of a scenario event (plan layout 3, `None` without
/// one): one full constraint per waypoint on the 3 DoFs φ, at rest.
pub fn orientation_message(seq: u32, p: &super::PlanSpec) -> Option<PlannerMessage> {
    use tandem_hal::msg::{constraint_kind, plan_layout, PlanConstraint};
    if p.orientation.is_empty() {
        return None;
    }
    let mut m = PlannerMessage {
        sequence: seq,
        mode: 255,
        layout: plan_layout::ORIENTATION,
        n_dofs: 3,
        n_constraints: p.orientation.len() as u8,
        ..PlannerMessage::default()
    };
    for (c, w) in m.constraints.iter_mut().zip(p.orientation.iter()) {
        *c = PlanConstraint {
            time: w.time,
            ..PlanConstraint::default()
        };
        for i in 0..3 {
            c.kind[i] = constraint_kind::FULL;
            c.position[i] = w.rotation[i];
        }
    }
    Some(m)
}

/// The messages of a scenario event's plan, in send order, numbered from
/// `*seq + 1`: the mode and target message (unless the plan is only an
/// orientation plan), then the orientation plan.
pub fn plan_messages(seq: &mut u32, p: &super::PlanSpec) -> anyhow::Result<Vec<PlannerMessage>> {
    let mut out = Vec::new();
    if p.orientation.is_empty() || p.mode.is_some() || !p.targets.is_empty() {
        *seq += 1;
        out.push(plan_message(*seq, p)?);
    }
    if !p.orientation.is_empty() {
        *seq += 1;
        out.extend(orientation_message(*seq, p));
    }
    Ok(out)
}

/// Run a scenario in process; `progress` is called about every simulated second.
pub fn run(s: &Scenario, progress: impl FnMut(f64)) -> anyhow::Result<Outcome> {
    if let Some(c) = &s.contact {
        return super::contact::run(s, c, progress);
    }
    run_inner(s, progress, None, None).map(|(outcome, _)| outcome)
}

/// [`run`], with the pixel camera's sample frames (`[vision] source =
/// "pixels"`) written to `frames`.
pub fn run_with_frames(
    s: &Scenario,
    progress: impl FnMut(f64),
    frames: Option<&std::path::Path>,
) -> anyhow::Result<Outcome> {
    if let Some(c) = &s.contact {
        return super::contact::run(s, c, progress);
    }
    run_inner(s, progress, None, frames).map(|(outcome, _)| outcome)
}

/// A recorded session of a scenario's first `ticks` ticks (at most its
/// duration): the session file (header + events, `tandem_kernel::record`)
/// and the telemetry stream the kernel published (`u16` length + postcard
/// per record), which a replay must reproduce byte for byte.
pub fn record(s: &Scenario, ticks: u64) -> anyhow::Result<(Vec<u8>, Vec<u8>)> {
    let (_, rec) = run_inner(s, |_| {}, Some(ticks), None)?;
    rec.ok_or_else(|| anyhow::anyhow!("no recording"))
}

/// A session file and its telemetry stream ([`record`]).
type Recording = (Vec<u8>, Vec<u8>);

fn run_inner(
    s: &Scenario,
    mut progress: impl FnMut(f64),
    record: Option<u64>,
    frames: Option<&std::path::Path>,
) -> anyhow::Result<(Outcome, Option<Recording>)> {
    let cfg = kernel_config(s)?;
    let robot = s.robot()?;
    if record.is_some() && robot.chain.is_some() {
        anyhow::bail!(
            "scenario `{}`: a recorded session (tandem record, the firmware replay) is the gantry's; robot.kind = \"{}\" is not recorded",
            s.name,
            robot.kind.name()
        );
    }
    let mut sim = Simulation::for_robot(cfg, &robot, s.plant, s.human.clone(), s.seed)?;
    sim.record_every = s.record_every;
    sim.tap_vision = s.assist.is_some();
    if let Some(v) = &s.vision {
        let start = [s.plant.start[0], s.plant.start[1]];
        sim.vision = Some(
            crate::inproc::VisionSim::new(v, s.seed, start, frames)
                .map_err(|e| anyhow::anyhow!("scenario `{}`: [vision]: {e:#}", s.name))?,
        );
    }
    let mut assist = match &s.assist {
        Some(a) => {
            let camera = s.vision.as_ref().map(|v| v.camera).unwrap_or_default();
            Some(
                super::assist::AssistPlanner::new(a, camera, cfg.trajectory.limits[0])
                    .map_err(|e| anyhow::anyhow!("scenario `{}`: [assist]: {e:#}", s.name))?,
            )
        }
        None => None,
    };
    let mut cues = s.handover.as_ref().map(super::handover::CueSource::new);
    let mut memory = match &s.task {
        Some(t) => {
            if let Some(n) = t.network()? {
                sim.kernel.set_intention_network(n);
            }
            Some(t.memory()?)
        }
        None => None,
    };
    let mut events: Vec<_> = s.events.iter().collect();
    events.sort_by(|a, b| a.at.total_cmp(&b.at));
    let mut next = 0;
    let mut n = (s.duration / tandem_kernel::TICK_PERIOD_S).round() as u64;
    if let Some(limit) = record {
        n = n.min(limit);
        sim.recorder = Some(crate::record::Recorder::default());
    }
    let mut transitions = Vec::new();
    let mut last = sim.kernel.state();
    let mut seq = 0u32;
    for k in 0..n {
        let t = sim.plant.time();
        while let Some(e) = events.get(next) {
            if e.at > t + 1e-9 {
                break;
            }
            if let Some(p) = &e.plan {
                for m in plan_messages(&mut seq, p)? {
                    sim.send(HostMessage::Plan(m));
                }
            } else {
                seq += 1;
            }
            if let Some(o) = e.operator {
                let code = o as u8;
                sim.send(HostMessage::Operator(OperatorCommand {
                    sequence: seq,
                    code,
                    mode: 0,
                    reserved: [0; 2],
                }));
            }
            next += 1;
        }
        if let Some(c) = cues.as_mut().and_then(|c| c.poll(sim.plant.time_ns())) {
            sim.send(HostMessage::Handover(c));
        }
        if let Some(wm) = memory.as_mut() {
            // Every 5 ms of kernel time, from the kernel's telemetry.
            if k % 5 == 0 {
                let tel = *sim.kernel.telemetry();
                wm.update(t, &tel.x_meas, super::task::speed(&tel.v_cmd));
                if let Some(set) = wm.changed_set(tandem_hal::Instant(sim.plant.time_ns())) {
                    sim.send(HostMessage::Behaviours(set));
                }
            }
        }
        if let Some(a) = assist.as_mut() {
            // The planner reads the kernel's latest telemetry and the
            // vision summaries the camera sent it, as the planner process
            // does over iceoryx2.
            if let Some(m) = a.on_telemetry(t, sim.kernel.telemetry()) {
                sim.send(HostMessage::Plan(m));
            }
        }
        let r = sim.step();
        if let Some(a) = assist.as_mut() {
            for v in sim.vision_tap.drain(..) {
                a.on_vision(t, &v);
            }
        }
        if r.state != last {
            let tr = sim.kernel.last_transition();
            transitions.push(format!(
                "t = {:7.3} s  {} -> {}  ({})",
                t,
                tr.from.name(),
                tr.to.name(),
                tr.reason
            ));
            last = r.state;
        }
        if k % 1000 == 0 {
            progress(t);
        }
    }
    let recording = match sim.recorder.take() {
        Some(rec) => {
            rec.check()?;
            let header = tandem_kernel::record::SessionHeader {
                kernel: cfg,
                gantry: GantryConfig::default(),
                ticks: u32::try_from(n).unwrap_or(u32::MAX),
            };
            let file = crate::record::session_file(&header, &rec.events.borrow())?;
            Some((file, rec.telemetry.into_inner()))
        }
        None => None,
    };
    let failure = sim.vision.as_ref().and_then(|v| v.failure.clone());
    let outcome = finish_with(
        s,
        std::mem::take(&mut sim.records),
        transitions,
        failure,
        assist.map(|a| (a.workspace().clone(), a.log)),
    );
    // The node ends (its input closes) before the report is written.
    sim.vision = None;
    Ok((outcome, recording))
}

/// Metrics and verdicts of a run's records (in-process or multi-process).
pub fn finish(
    s: &Scenario,
    records: Vec<Record>,
    transitions: Vec<String>,
    failure: Option<String>,
) -> Outcome {
    finish_with(s, records, transitions, failure, None)
}

/// [`finish`], with the assisting planner's workspace and log (an
/// `[assist]` scenario): its metrics join the run's before the verdicts.
pub fn finish_with(
    s: &Scenario,
    records: Vec<Record>,
    transitions: Vec<String>,
    failure: Option<String>,
    assist: Option<(crate::assist_plan::Workspace, super::assist::AssistLog)>,
) -> Outcome {
    let dt = tandem_kernel::TICK_PERIOD_S * s.record_every as f64;
    let goal = s
        .events
        .iter()
        .filter_map(|e| e.plan.as_ref())
        .filter_map(|p| p.targets.iter().rev().find(|t| t.enabled))
        .next_back()
        .map(|t| [t.position[0], t.position[1]]);
    let mut metrics = metrics::compute(&records, dt, goal);
    if let Some(h) = &s.handover {
        metrics.extend(h.metrics(&records, s.duration));
    }
    if let Some(t) = &s.task {
        // The section was checked when the scenario loaded.
        if let Ok((m, _)) = t.metrics(&records) {
            metrics.extend(m);
        }
    }
    if let (Some(a), Some((ws, log))) = (&s.assist, &assist) {
        metrics.extend(super::assist::metrics(
            a,
            ws,
            log,
            records.iter().map(|r| r.pose),
        ));
    }
    if let Some(chain) = s.robot().ok().and_then(|r| r.chain) {
        metrics.extend(super::arm::metrics(&chain, &records));
    }
    let verdicts = metrics::judge(s, &metrics);
    Outcome {
        records,
        metrics,
        verdicts,
        transitions,
        failure,
        contact: None,
        assist,
    }
}
