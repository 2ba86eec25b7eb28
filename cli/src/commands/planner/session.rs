//! `tandem planner --session FILE`: the scenario's timed events — plans
//! (targets, mode changes) and operator commands, and the partner's
//! hand-over cues of a `[handover]` section (seed 001, at its rate, until the
//! scenario's end; stamped on the monotonic clock) — sent over the host link
//! at their times **on the kernel's clock**: the planner follows the
//! kernel's telemetry and sends an event once the kernel's tick count has
//! reached it (`tick × 1 ms ≥ at`). So the event lands within a tick or two
//! of where the in-process runner puts it, however late each process
//! started. Events are checked before anything is sent (the same checks as
//! the in-process runner), so a bad scenario fails at load.
//!
//! A `[task]` scenario's working memory (seed 003) runs here too: every
//! 5 ms of kernel time it is updated from the telemetry's measured pose and
//! commanded speed, and a behaviour set that changed goes to the kernel on
//! the `behaviours` channel — what the in-process runner does.
//!
//! An `[assist]` scenario's assisting planner runs here too
//! ([`tandem_sim::scenario::assist`]): it subscribes to the vision channel
//! (the summaries the kernel also reads) and follows the telemetry's gate;
//! each plan goes on the plan channel as soon as it is planned (planning
//! takes this process's time, never the kernel's), a plan whose planning
//! took longer than the deadline is dropped and counted, and the planner's
//! log is written as JSON to `--assist-log` when the process ends.

use anyhow::Result;
use std::sync::atomic::Ordering;
use tandem_hal::msg::{OperatorCommand, PlannerMessage, Telemetry};
use tandem_hostio::link::{Channel, Endpoint, IpcConfig};
use tandem_sim::scenario::Scenario;

/// One message the planner will send.
#[derive(Debug, Clone)]
enum Out {
    Plan(Box<PlannerMessage>),
    Operator(OperatorCommand),
}

/// Build the scenario's messages in send order: `(at, message)`.
fn messages(s: &Scenario) -> Result<Vec<(f64, Out)>> {
    let mut events: Vec<_> = s.events.iter().collect();
    events.sort_by(|a, b| a.at.total_cmp(&b.at));
    let (mut plan_seq, mut op_seq) = (0u32, 0u32);
    let mut out = Vec::new();
    for e in events {
        if let Some(p) = &e.plan {
            for m in tandem_sim::scenario::run::plan_messages(&mut plan_seq, p)? {
                out.push((e.at, Out::Plan(Box::new(m))));
            }
        }
        if let Some(o) = &e.operator {
            op_seq += 1;
            out.push((
                e.at,
                Out::Operator(OperatorCommand {
                    sequence: op_seq,
                    code: *o as u8,
                    mode: 0,
                    reserved: [0; 2],
                }),
            ));
        }
    }
    Ok(out)
}

/// Run the session planner until every event is sent and `linger` seconds
/// pass, or a termination signal.
pub fn run(
    ipc: &IpcConfig,
    s: &Scenario,
    linger: Option<f64>,
    assist_log: Option<&std::path::Path>,
) -> Result<()> {
    let msgs = messages(s)?;
    let endpoint = Endpoint::open(ipc, "tandem-planner")?;
    // After the iceoryx2 node (which installs its own handler): ours chains to it.
    let stop = crate::session::stop_flag()?;
    let mut plans = endpoint.sender::<PlannerMessage>(Channel::Planner)?;
    let mut ops = endpoint.sender::<OperatorCommand>(Channel::Operator)?;
    let telemetry = endpoint.receiver::<Telemetry>(Channel::Telemetry)?;
    let mut memory = match &s.task {
        Some(t) => Some((
            t.memory()?,
            endpoint.sender::<tandem_hal::msg::BehaviourSet>(Channel::Behaviours)?,
        )),
        None => None,
    };
    let mut last_memory_tick: Option<u64> = None;
    let mut assist = match &s.assist {
        Some(a) => {
            let camera = s.vision.as_ref().map(|v| v.camera).unwrap_or_default();
            let p = tandem_sim::scenario::assist::AssistPlanner::new(
                a,
                camera,
                s.kernel.trajectory.limits[0],
            )?;
            Some((
                p,
                endpoint.receiver::<tandem_hal::msg::VisionSummary>(Channel::Vision)?,
            ))
        }
        None => None,
    };
    let mut cues = match &s.handover {
        Some(h) => Some((
            tandem_sim::scenario::handover::CueSource::new(h),
            endpoint.sender::<tandem_hal::msg::HandoverCues>(Channel::Handover)?,
        )),
        None => None,
    };
    println!(
        "tandem planner: {} event message(s) of scenario {}, on the kernel's clock",
        msgs.len(),
        s.name
    );
    let mut next = 0usize;
    let mut kernel_t: Option<f64> = None;
    let mut done_at: Option<std::time::Instant> = None;
    loop {
        if endpoint
            .node()
            .wait(core::time::Duration::from_millis(1))
            .is_err()
            || stop.load(Ordering::Relaxed)
        {
            break;
        }
        while let Some(r) = telemetry.receive()? {
            if tandem_hostio::link::validate::check_header::<Telemetry>(&r.header).is_ok() {
                let tel = r.payload;
                let t = tel.tick as f64 * tandem_kernel::TICK_PERIOD_S;
                kernel_t = Some(kernel_t.map_or(t, |k: f64| k.max(t)));
                if let Some((a, _)) = assist.as_mut() {
                    if let Some(mut m) = a.on_telemetry(t, &tel) {
                        m.stamp = tandem_hostio::link::monotonic_now();
                        plans.send(&m)?;
                    }
                }
                if let Some((wm, tx)) = memory.as_mut() {
                    if last_memory_tick.is_none_or(|l| tel.tick >= l + 5) {
                        last_memory_tick = Some(tel.tick);
                        wm.update(
                            t,
                            &tel.x_meas,
                            tandem_sim::scenario::task::speed(&tel.v_cmd),
                        );
                        if let Some(set) = wm.changed_set(tandem_hostio::link::monotonic_now()) {
                            tx.send(&set)?;
                        }
                    }
                }
            }
        }
        if let Some((a, rx)) = assist.as_mut() {
            while let Some(r) = rx.receive()? {
                let ok = tandem_hostio::link::validate::check_header::<
                    tandem_hal::msg::VisionSummary,
                >(&r.header)
                .is_ok();
                if let (true, Some(t)) = (ok, kernel_t) {
                    a.on_vision(t, &r.payload);
                }
            }
        }
        let Some(t) = kernel_t else { continue };
        if let Some((src, tx)) = cues.as_mut() {
            if let Some(mut c) = src.poll((t * 1e9).round() as u64) {
                c.stamp = tandem_hostio::link::monotonic_now();
                tx.send(&c)?;
            }
        }
        while let Some((at, m)) = msgs.get(next) {
            if *at > t + 1e-9 {
                break;
            }
            match m {
                Out::Plan(p) => {
                    // Stamped as it goes out: the host link refuses a plan
                    // whose stamp does not increase (with every event's
                    // stamp 0, the second plan of a scenario was refused).
                    let mut m = **p;
                    m.stamp = tandem_hostio::link::monotonic_now();
                    plans.send(&m)?;
                }
                Out::Operator(o) => {
                    ops.send(o)?;
                }
            }
            println!("tandem planner: t={t:.3} sent the event due at {at:.3}");
            next += 1;
        }
        if next == msgs.len()
            && ((cues.is_none() && memory.is_none() && assist.is_none()) || t >= s.duration)
        {
            let d = *done_at.get_or_insert_with(std::time::Instant::now);
            if linger.is_some_and(|l| d.elapsed().as_secs_f64() >= l) {
                break;
            }
        }
    }
    if let (Some((a, _)), Some(path)) = (&assist, assist_log) {
        let json = serde_json::to_vec(&a.log)?;
        crate::io::write_atomic(path, &json)?;
        println!(
            "tandem planner: assist: {} plan(s) applied, {} late, {} failed",
            a.log.applied.len(),
            a.log.late,
            a.log.failed
        );
    }
    Ok(())
}
