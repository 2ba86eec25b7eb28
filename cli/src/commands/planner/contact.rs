//! `tandem planner --session FILE` for a `[contact]` scenario (seed 002's
//! joint turn, design §11): the interaction layer, A* and the constraints
//! run here, against the partner model of `tandem_contact::turn`, every
//! 5 ms of **kernel** time (the telemetry's tick); each started action's
//! constraints go to the kernel over the iceoryx2 plan channel as a plan in
//! plan layout 2, and the object and the hands follow the kernel's
//! object-task x_d from the telemetry. The turn's samples and actions, on
//! the kernel's clock, go to `--contact-log FILE` (JSON) for the report.
//!
//! The partner model runs in this process, not in the plant: the hands'
//! wrench cues have no channel from the plant to the planner.

use anyhow::{Context, Result};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use tandem_contact::constraints::{plan_message, task_pose, ActionConstraints, TASK_DOFS};
use tandem_contact::turn::{simulate_with, Executor, TurnError};
use tandem_hal::msg::{KernelState, PlannerMessage, Telemetry};
use tandem_hostio::link::{Channel, Endpoint, IpcConfig, Receiver, Sender};
use tandem_sim::scenario::contact::{ContactSection, PlanWatch, TurnLog};
use tandem_sim::scenario::Scenario;

/// The kernel's object task over iceoryx2.
struct Remote<'a> {
    endpoint: &'a Endpoint,
    stop: &'a AtomicBool,
    plans: Sender<PlannerMessage>,
    telemetry: Receiver<Telemetry>,
    latest: Telemetry,
    watch: PlanWatch,
    /// Each sample's kernel time (s): the tick of the telemetry the
    /// sample's decisions read (at the end of its 5 ms), so an action that
    /// starts when the previous one is seen at rest starts, on the kernel's
    /// clock, no earlier than the kernel was at rest. (The time at the start
    /// of the sample was up to a host stall earlier: the box-turn test then
    /// saw the end of a rotation inside the next contact change.)
    times: Vec<f64>,
    /// Give up when the kernel's clock passes this (s).
    end: f64,
}

fn kernel_time(t: &Telemetry) -> f64 {
    t.tick as f64 * tandem_kernel::TICK_PERIOD_S
}

impl Remote<'_> {
    /// Wait until the kernel's telemetry shows a tick at or after `tick`.
    fn wait_for(&mut self, tick: u64) -> Result<(), TurnError> {
        loop {
            while let Some(r) = self
                .telemetry
                .receive()
                .map_err(|e| TurnError::Constraints(format!("telemetry: {e}")))?
            {
                if tandem_hostio::link::validate::check_header::<Telemetry>(&r.header).is_ok()
                    && r.payload.tick >= self.latest.tick
                {
                    self.latest = r.payload;
                }
            }
            if self.latest.tick >= tick {
                return Ok(());
            }
            if kernel_time(&self.latest) > self.end {
                return Err(TurnError::Constraints(
                    "the scenario's duration ended".into(),
                ));
            }
            if self.stop.load(Ordering::Relaxed)
                || self
                    .endpoint
                    .node()
                    .wait(core::time::Duration::from_millis(1))
                    .is_err()
            {
                return Err(TurnError::Constraints("stopped".into()));
            }
        }
    }

    /// One sample's 5 ms of kernel time.
    fn pass(&mut self) -> Result<Telemetry, TurnError> {
        self.wait_for(self.latest.tick + 5)?;
        self.times.push(kernel_time(&self.latest));
        if self.latest.state == KernelState::Fault as u8 {
            return Err(TurnError::Constraints("the kernel went to Fault".into()));
        }
        Ok(self.latest)
    }
}

impl Executor for Remote<'_> {
    fn start(&mut self, ac: &ActionConstraints, _from: &[f64; TASK_DOFS]) -> Result<(), TurnError> {
        let sequence = self.watch.begin(&self.latest);
        let m = plan_message(
            ac,
            self.watch.origin(),
            sequence,
            tandem_hostio::link::monotonic_now(),
        );
        self.plans
            .send(&m)
            .map_err(|e| TurnError::Constraints(format!("plan channel: {e}")))?;
        Ok(())
    }

    fn advance(&mut self) -> Result<([f64; TASK_DOFS], bool), TurnError> {
        let t = self.pass()?;
        // over iceoryx2 a plan may wait behind a host stall: 1 s
        self.watch.follow(&t, 200)
    }

    fn idle(&mut self) -> Result<(), TurnError> {
        self.pass().map(|_| ())
    }
}

/// Run the turn of `s` (its `[contact]` section `c`) against the kernel
/// and write its log to `log`; then linger until stopped or `linger` s.
pub fn run(
    ipc: &IpcConfig,
    s: &Scenario,
    c: &ContactSection,
    log: Option<&Path>,
    linger: Option<f64>,
) -> Result<()> {
    let planner = c.planner()?;
    let start = c.start(&planner)?;
    let script = c.script()?;
    let endpoint = Endpoint::open(ipc, "tandem-planner")?;
    let stop = crate::session::stop_flag()?;
    let plans = endpoint.sender::<PlannerMessage>(Channel::Planner)?;
    let telemetry = endpoint.receiver::<Telemetry>(Channel::Telemetry)?;
    println!(
        "tandem planner: joint turn of scenario {} ({} partner target(s)), on the kernel's clock",
        s.name,
        script.targets.len()
    );
    let mut remote = Remote {
        endpoint: &endpoint,
        stop: &stop,
        plans,
        telemetry,
        latest: Telemetry::default(),
        watch: PlanWatch::new(task_pose(&planner, start, 0.0)),
        times: Vec::new(),
        end: s.duration,
    };
    // the turn's clock starts when the kernel is active
    let ready = loop {
        if let Err(e) = remote.wait_for(remote.latest.tick + 1) {
            break Err(e);
        }
        if remote.latest.state == KernelState::Active as u8 {
            break Ok(());
        }
    };
    let t0 = kernel_time(&remote.latest);
    let turn = match ready {
        Ok(()) => simulate_with(
            &planner,
            start,
            c.cues,
            &script,
            (s.duration - t0).max(0.0),
            &mut remote,
        ),
        Err(e) => Err(e),
    };
    let times = std::mem::take(&mut remote.times);
    let result = TurnLog::of(turn, t0, Some(&times));
    match &result.failure {
        None => println!(
            "tandem planner: turn done at t={:.3} ({} actions, {} plans)",
            kernel_time(&remote.latest),
            result.executed.len(),
            result.plans_made
        ),
        Some(f) => println!("tandem planner: {f}"),
    }
    if let Some(p) = log {
        let text = serde_json::to_vec(&result).context("the turn's log")?;
        crate::io::write_atomic(p, &text)?;
    }
    let done = std::time::Instant::now();
    while !stop.load(Ordering::Relaxed)
        && endpoint
            .node()
            .wait(core::time::Duration::from_millis(20))
            .is_ok()
        && linger.is_none_or(|l| done.elapsed().as_secs_f64() < l)
    {}
    Ok(())
}
