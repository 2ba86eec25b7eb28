//! `Kernel::tick` on the HAL mock: start-up, every lifecycle transition,
//! every fault path the executive implements with its `Reason`, the
//! protective stop, and reset/recovery. Time is the kernel's own (its tick
//! counter and the mock clock), never wall time.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use core::f64::consts::PI;
use tandem_hal::mock::{ConstantSensor, MockHal, SensorBehaviour, StepClock};
use tandem_hal::msg::{
    HostMessage, KernelState, Mode, OperatorCode, PlanTarget, Telemetry, VisionSummary,
};
use tandem_hal::{DriveRequest, DriveState, Duration, ErrorKind, Instant, Wrench};
use tandem_kernel::{Gantry, GantryConfig, Kernel, KernelConfig, Reason, TickReport};

type K = Kernel<Gantry, 4>;

/// Where the mock joints start (inside the workspace and joint limits).
const HOME: [f64; 4] = [0.1, -0.2, 0.05, 0.3];

fn config() -> KernelConfig {
    let mut cfg = KernelConfig::default();
    cfg.force.tare_samples = 10;
    cfg
}

fn kernel(cfg: KernelConfig) -> K {
    Kernel::new(cfg, Gantry::new(GantryConfig::default()).unwrap()).unwrap()
}

fn hal() -> MockHal {
    MockHal {
        joints: tandem_hal::mock::IdealJoints::at(&HOME),
        // a constant bias the tare removes
        sensor: ConstantSensor::new(Wrench::from_array([3.0, -2.0, 5.0, 0.1, 0.0, -0.05])),
        ..MockHal::default()
    }
}

/// Every number the kernel puts out is finite, the raw sample's echo
/// included.
fn finite(t: &Telemetry) -> bool {
    let arrays = [
        &t.wrench_raw[..],
        &t.human_force[..],
        &t.autonomous_force[..],
        &t.x_cmd[..],
        &t.v_cmd[..],
        &t.a_cmd[..],
        &t.x_meas[..],
        &t.x_des[..],
        &t.v_des[..],
        &t.q_cmd[..],
    ];
    arrays.iter().all(|a| a.iter().all(|v| v.is_finite()))
        && [t.autonomy_gain, t.follow_gain, t.trust, t.handover_tau]
            .iter()
            .all(|v| v.is_finite())
}

/// One tick, checking that nothing the kernel put out is NaN/Inf and that
/// the telemetry is the kernel's latest.
fn tick(k: &mut K, h: &mut MockHal) -> TickReport {
    let r = k.tick(h);
    let t = k.telemetry();
    assert!(finite(t), "non-finite telemetry at tick {}: {t:?}", t.tick);
    assert_eq!(t.state, r.state as u8);
    assert!(h
        .joints
        .commands()
        .iter()
        .all(|c| c.position.is_finite() && c.velocity.is_finite()));
    r
}

fn ticks(k: &mut K, h: &mut MockHal, n: usize) {
    for _ in 0..n {
        tick(k, h);
    }
}

/// Tick until the kernel is in `state`, at most `max` ticks; returns the ticks taken.
fn until(k: &mut K, h: &mut MockHal, state: KernelState, max: usize) -> usize {
    for n in 1..=max {
        if tick(k, h).state == state {
            return n;
        }
    }
    panic!(
        "not {} after {max} ticks (state {}, fault {:?})",
        state.name(),
        k.state().name(),
        k.fault_reason()
    );
}

fn enable(h: &mut MockHal) {
    assert!(h.host.operator(OperatorCode::Enable, Mode::Passive));
}

fn op(h: &mut MockHal, code: OperatorCode) {
    assert!(h.host.operator(code, Mode::Passive));
}

/// A kernel ticked to Active through Taring and Ready.
fn active() -> (K, MockHal) {
    let mut k = kernel(config());
    let mut h = hal();
    until(&mut k, &mut h, KernelState::Ready, 50);
    enable(&mut h);
    tick(&mut k, &mut h);
    assert_eq!(k.state(), KernelState::Active);
    (k, h)
}

/// Tick until Fault (at most `max` ticks) and check the protective stop's
/// reason and transition.
fn expect_fault(k: &mut K, h: &mut MockHal, reason: Reason, max: usize) {
    let from = k.state();
    until(k, h, KernelState::Fault, max);
    assert_eq!(k.fault_reason(), reason);
    let tr = k.last_transition();
    assert_eq!(
        (tr.from, tr.to, tr.reason),
        (from, KernelState::Fault, reason)
    );
    // the tick counter advances after the clock is read: a clock fault is
    // stamped with the previous count
    let at = if reason == Reason::ClockError {
        k.counters().ticks - 1
    } else {
        k.counters().ticks
    };
    assert_eq!(tr.tick, at);
    assert_eq!(k.telemetry().fault_reason, reason.code());
    assert_eq!(k.telemetry().last_reason, reason.code());
}

/// In Fault: the commanded motion comes to rest and the command holds.
fn expect_stopped(k: &mut K, h: &mut MockHal, request: DriveRequest) {
    ticks(k, h, 300);
    assert_eq!(k.state(), KernelState::Fault);
    let (x, v, a) = k.command();
    assert!(
        v.iter().chain(a.iter()).all(|c| *c == 0.0),
        "v {v:?} a {a:?}"
    );
    let held = h.joints.commands().to_vec();
    tick(k, h);
    assert_eq!(h.joints.commands(), &held[..], "command not held");
    assert!(held
        .iter()
        .all(|c| c.request == request && c.velocity == 0.0));
    assert_eq!(k.command().0, x);
}

/// Clear the fault with an operator reset and come back to Active.
fn recover(k: &mut K, h: &mut MockHal) {
    op(h, OperatorCode::Reset);
    tick(k, h);
    assert_eq!(k.state(), KernelState::Taring);
    assert_eq!(k.last_transition().reason, Reason::OperatorReset);
    assert_eq!(k.fault_reason(), Reason::None);
    assert!(h
        .joints
        .commands()
        .iter()
        .all(|c| c.request == DriveRequest::FaultReset));
    until(k, h, KernelState::Ready, 50);
    assert_eq!(k.last_transition().reason, Reason::TareComplete);
    ticks(k, h, 25); // the fault-reset request ends after 20 ticks
    assert!(h
        .joints
        .commands()
        .iter()
        .all(|c| c.request == DriveRequest::EnableOperation));
    enable(h);
    tick(k, h);
    assert_eq!(k.state(), KernelState::Active);
}

// ---- start-up and lifecycle ----------------------------------------------------

#[test]
fn starts_up_through_taring_and_ready_to_active() {
    let mut k = kernel(config());
    let mut h = hal();
    assert_eq!(k.state(), KernelState::Init);
    let r = tick(&mut k, &mut h);
    assert_eq!(r.state, KernelState::Taring);
    assert!(r.slow_stage, "tick 0 runs the 200 Hz stage");
    let tr = k.last_transition();
    assert_eq!(
        (tr.tick, tr.from, tr.to, tr.reason),
        (1, KernelState::Init, KernelState::Taring, Reason::Startup)
    );
    // the measured pose is the joints' and the command starts there
    assert_eq!(k.measured_pose(), HOME);
    assert_eq!(k.command().0, HOME);
    // 10 tare samples
    let n = until(&mut k, &mut h, KernelState::Ready, 50);
    assert!((10..=12).contains(&n), "tared in {n} ticks");
    assert_eq!(k.last_transition().reason, Reason::TareComplete);
    // Ready holds until enabled
    ticks(&mut k, &mut h, 20);
    assert_eq!(k.state(), KernelState::Ready);
    enable(&mut h);
    let r = tick(&mut k, &mut h);
    assert_eq!(r.state, KernelState::Active);
    assert_eq!(k.last_transition().reason, Reason::OperatorEnable);
    // the bias is tared away: no force, no motion
    ticks(&mut k, &mut h, 100);
    assert_eq!(k.telemetry().human_force, [0.0; 4]);
    assert_eq!(k.command().0, HOME);
    let q: Vec<f64> = h.joints.commands().iter().map(|c| c.position).collect();
    assert_eq!(q, HOME);
    // the kernel's clock: 1 ms per tick on the 500 µs step clock
    let t = k.telemetry();
    assert_eq!(t.tick + 1, k.counters().ticks);
    assert_eq!(t.stamp, Instant(1_000_000 * t.tick + 500_000));
    assert_eq!(t.exec_ns, 500_000);
    assert_eq!(h.host.latest().map(|l| l.tick), Some(t.tick));
    assert_eq!(h.host.published(), k.counters().ticks);
    assert_eq!(*k.counters(), {
        tandem_kernel::Counters {
            ticks: k.counters().ticks,
            ..Default::default()
        }
    });
}

#[test]
fn slow_stage_runs_every_fifth_tick() {
    let mut k = kernel(config());
    let mut h = hal();
    let slow: Vec<bool> = (0..11).map(|_| tick(&mut k, &mut h).slow_stage).collect();
    let expected: Vec<bool> = (0..11).map(|i| i % 5 == 0).collect();
    assert_eq!(slow, expected);
}

#[test]
fn auto_enable_goes_active_without_an_operator() {
    let mut cfg = config();
    cfg.auto_enable = true;
    let mut k = kernel(cfg);
    let mut h = hal();
    until(&mut k, &mut h, KernelState::Active, 50);
    let tr = k.last_transition();
    assert_eq!(
        (tr.from, tr.reason),
        (KernelState::Ready, Reason::AutoEnable)
    );
}

#[test]
fn an_enable_while_taring_is_kept_for_ready() {
    let mut k = kernel(config());
    let mut h = hal();
    tick(&mut k, &mut h);
    assert_eq!(k.state(), KernelState::Taring);
    enable(&mut h);
    tick(&mut k, &mut h);
    assert_eq!(k.state(), KernelState::Taring);
    until(&mut k, &mut h, KernelState::Active, 50);
    let tr = k.last_transition();
    assert_eq!(
        (tr.from, tr.reason),
        (KernelState::Ready, Reason::OperatorEnable)
    );
}

#[test]
fn hold_resume_disable_and_the_refused_commands() {
    let (mut k, mut h) = active();
    op(&mut h, OperatorCode::Hold);
    tick(&mut k, &mut h);
    assert_eq!(k.state(), KernelState::Hold);
    assert_eq!(k.last_transition().reason, Reason::OperatorHold);
    // an enable does not apply in Hold (and is not a reject either)
    enable(&mut h);
    tick(&mut k, &mut h);
    assert_eq!(k.state(), KernelState::Hold);
    op(&mut h, OperatorCode::Resume);
    tick(&mut k, &mut h);
    assert_eq!(k.state(), KernelState::Active);
    assert_eq!(k.last_transition().reason, Reason::OperatorResume);
    op(&mut h, OperatorCode::Disable);
    tick(&mut k, &mut h);
    assert_eq!(k.state(), KernelState::Ready);
    assert_eq!(k.last_transition().reason, Reason::OperatorDisable);
    // Hold → Ready too
    enable(&mut h);
    op(&mut h, OperatorCode::Hold);
    op(&mut h, OperatorCode::Disable);
    tick(&mut k, &mut h);
    let tr = k.last_transition();
    assert_eq!((tr.from, tr.to), (KernelState::Hold, KernelState::Ready));
    // a reset outside Fault does nothing
    op(&mut h, OperatorCode::Reset);
    tick(&mut k, &mut h);
    assert_eq!(k.state(), KernelState::Ready);
    assert_eq!(k.counters().host_rejects, 0);
    // direct API, same rules
    assert!(!k.operator(OperatorCode::Resume, None));
    assert!(k.operator(OperatorCode::Enable, None));
    assert_eq!(k.state(), KernelState::Active);
    assert!(k.operator(OperatorCode::SetMode, Some(Mode::Proactive)));
    assert_eq!(k.mode(), Mode::Proactive);
    assert!(!k.operator(OperatorCode::SetMode, None));
}

#[test]
fn the_human_force_moves_the_robot_and_a_hold_stops_it() {
    let (mut k, mut h) = active();
    h.sensor.wrench.force[0] += 10.0; // push +x
    ticks(&mut k, &mut h, 300);
    let (x, v, _) = k.command();
    assert!(x[0] > HOME[0] + 0.01 && v[0] > 0.0, "x {x:?} v {v:?}");
    assert!(k.telemetry().human_force[0] > 5.0);
    assert_eq!(h.joints.commands()[0].position, x[0]);
    op(&mut h, OperatorCode::Hold);
    ticks(&mut k, &mut h, 500);
    assert_eq!(k.state(), KernelState::Hold);
    let (x_hold, v, a) = k.command();
    assert_eq!(v, [0.0; 4]);
    assert_eq!(a, [0.0; 4]);
    tick(&mut k, &mut h);
    assert_eq!(k.command().0, x_hold);
}

#[test]
fn a_target_is_approached_and_reached() {
    let (mut k, mut h) = active();
    assert!(k.operator(OperatorCode::SetMode, Some(Mode::Proactive)));
    let goal = [0.2, -0.1, 0.05, 0.3];
    assert!(k.set_targets(&[PlanTarget {
        position: goal,
        relevance: 1.0,
        id: 1,
        enabled: 1,
        reserved: [0; 3],
    }]));
    assert_eq!(k.telemetry().target, -1, "published next tick");
    tick(&mut k, &mut h);
    assert_eq!(k.telemetry().target, 0);
    ticks(&mut k, &mut h, 4000);
    let x = k.command().0;
    let d = ((x[0] - goal[0]).powi(2) + (x[1] - goal[1]).powi(2)).sqrt();
    assert!(d < 0.01, "x {x:?}");
    assert_eq!(k.telemetry().target, -1, "reached: no next target");
    // invalid target lists are refused
    let bad = PlanTarget {
        position: [f64::NAN, 0.0, 0.0, 0.0],
        ..PlanTarget::default()
    };
    assert!(!k.set_targets(&[bad]));
}

#[test]
fn trust_gating_holds_while_the_gate_is_closed_and_follows_when_it_opens() {
    let mut cfg = config();
    cfg.trust_gating = true;
    let mut k = kernel(cfg);
    let mut h = hal();
    until(&mut k, &mut h, KernelState::Ready, 50);
    enable(&mut h);
    tick(&mut k, &mut h);
    assert_eq!(k.state(), KernelState::Active);
    // no vision: the gate is closed, the first 200 Hz stage holds
    until(&mut k, &mut h, KernelState::Hold, 10);
    assert_eq!(k.last_transition().reason, Reason::GateClosed);
    assert_eq!(k.telemetry().gate_open, 0);
    // a smooth partner moving right at 30 Hz opens it
    let mut opened = None;
    for frame in 0..40u32 {
        let now = h.clock.current();
        let v = VisionSummary {
            stamp: now,
            sequence: frame,
            tracked: 50,
            inliers: 45,
            moving: 1,
            reserved: [0; 3],
            mean_flow: [120.0, 0.0],
            mean_direction: 0.0,
            coherence: 0.97,
        };
        assert!(h.host.push(HostMessage::Vision(v)));
        for _ in 0..33 {
            tick(&mut k, &mut h);
            if opened.is_none() && k.state() == KernelState::Active {
                opened = Some(frame);
            }
        }
    }
    let frame = opened.expect("gate never opened");
    assert!((3..10).contains(&frame), "opened on frame {frame}");
    assert_eq!(k.last_transition().reason, Reason::GateOpened);
    assert_eq!(k.telemetry().gate_open, 1);
    assert!(k.telemetry().follow_gain > 0.99);
    assert_eq!(k.counters().host_rejects, 0);
    // the partner stops sending: stale vision closes the gate again
    until(&mut k, &mut h, KernelState::Hold, 5000);
    assert_eq!(k.last_transition().reason, Reason::GateClosed);
    let _ = PI;
}

// ---- faults ----------------------------------------------------------------------

#[test]
fn sensor_error_is_a_protective_stop_and_reset_recovers() {
    let (mut k, mut h) = active();
    h.sensor.behaviour = SensorBehaviour::Fail(ErrorKind::Disconnected);
    expect_fault(&mut k, &mut h, Reason::SensorError, 1);
    h.sensor.behaviour = SensorBehaviour::Sample;
    expect_stopped(&mut k, &mut h, DriveRequest::EnableOperation);
    recover(&mut k, &mut h);
}

#[test]
fn a_silent_sensor_times_out() {
    let (mut k, mut h) = active();
    h.sensor.behaviour = SensorBehaviour::Silent;
    let n = until(&mut k, &mut h, KernelState::Fault, 100);
    assert_eq!(n, k.config().force.timeout_ticks as usize);
    assert_eq!(k.fault_reason(), Reason::SensorTimeout);
    h.sensor.behaviour = SensorBehaviour::Sample;
    expect_stopped(&mut k, &mut h, DriveRequest::EnableOperation);
    recover(&mut k, &mut h);
}

#[test]
fn non_finite_samples_are_rejected_then_a_fault() {
    let (mut k, mut h) = active();
    let good = h.sensor.wrench;
    h.sensor.wrench.force[1] = f64::NAN;
    let n = until(&mut k, &mut h, KernelState::Fault, 100);
    // The raw echo carries the sample's finite components and 0 for the NaN.
    assert_eq!(k.telemetry().wrench_raw[0], good.force[0]);
    assert_eq!(k.telemetry().wrench_raw[1], 0.0, "no NaN leaves the kernel");
    assert_eq!(k.telemetry().human_force, [0.0; 4]);
    assert_eq!(n, k.config().force.max_consecutive_rejects as usize);
    assert_eq!(k.fault_reason(), Reason::SensorRejects);
    // the K-th rejection is the fault, reported as such and not counted
    assert_eq!(
        k.counters().sensor_rejects,
        k.config().force.max_consecutive_rejects - 1
    );
    h.sensor.wrench = good;
    expect_stopped(&mut k, &mut h, DriveRequest::EnableOperation);
    recover(&mut k, &mut h);
}

#[test]
fn flagged_and_out_of_range_samples_are_rejected() {
    let (mut k, mut h) = active();
    h.sensor.behaviour = SensorBehaviour::Flagged;
    expect_fault(&mut k, &mut h, Reason::SensorRejects, 100);
    let (mut k, mut h) = active();
    h.sensor.wrench.force[2] = 1e4;
    expect_fault(&mut k, &mut h, Reason::SensorRejects, 100);
}

#[test]
fn a_shaking_sensor_fails_the_tare() {
    let mut k = kernel(config());
    let mut h = hal();
    tick(&mut k, &mut h);
    assert_eq!(k.state(), KernelState::Taring);
    let mut sign = 1.0;
    for _ in 0..50 {
        sign = -sign;
        h.sensor.wrench.force[0] = 20.0 * sign;
        if tick(&mut k, &mut h).state == KernelState::Fault {
            break;
        }
    }
    assert_eq!(k.state(), KernelState::Fault);
    assert_eq!(k.fault_reason(), Reason::TareUnstable);
    assert_eq!(k.last_transition().from, KernelState::Taring);
}

#[test]
fn too_much_force_or_torque_is_a_protective_stop() {
    let (mut k, mut h) = active();
    h.sensor.wrench.force[1] += 200.0;
    expect_fault(&mut k, &mut h, Reason::ForceLimit, 200);
    expect_stopped(&mut k, &mut h, DriveRequest::EnableOperation);
    let (mut k, mut h) = active();
    h.sensor.wrench.torque[2] += 25.0;
    expect_fault(&mut k, &mut h, Reason::ForceLimit, 200);
    h.sensor.wrench.torque[2] -= 25.0;
    expect_stopped(&mut k, &mut h, DriveRequest::EnableOperation);
    recover(&mut k, &mut h);
}

#[test]
fn a_failing_clock_is_a_fault() {
    let (mut k, mut h) = active();
    h.clock.fail_with(Some(ErrorKind::Device));
    expect_fault(&mut k, &mut h, Reason::ClockError, 1);
    h.clock.fail_with(None);
    ticks(&mut k, &mut h, 10);
    recover(&mut k, &mut h);
}

#[test]
fn a_clock_going_backwards_is_a_fault() {
    let (mut k, mut h) = active();
    let now = h.clock.current();
    h.clock.set(Instant(now.as_nanos() - 5_000_000));
    expect_fault(&mut k, &mut h, Reason::ClockError, 1);
}

#[test]
fn late_ticks_are_counted_not_caught_up() {
    let (mut k, mut h) = active();
    let before = k.counters().ticks;
    h.clock.advance(Duration::from_millis(3));
    tick(&mut k, &mut h);
    let c = *k.counters();
    assert_eq!((c.late_ticks, c.missed_ticks), (1, 3));
    assert_eq!(c.ticks, before + 1);
    assert_eq!(k.telemetry().late_ticks, 1);
    assert_eq!(k.state(), KernelState::Active);
}

#[test]
fn consecutive_overruns_are_a_fault_when_configured() {
    let mut cfg = config();
    cfg.timing.max_consecutive_overruns = 3;
    let mut k = kernel(cfg);
    let mut h = hal();
    until(&mut k, &mut h, KernelState::Ready, 50);
    enable(&mut h);
    tick(&mut k, &mut h);
    h.clock = StepClock::new(600_000); // exec 600 µs > 500 µs budget
    h.clock
        .set(Instant(k.telemetry().stamp.as_nanos() + 500_000));
    tick(&mut k, &mut h);
    tick(&mut k, &mut h);
    assert_eq!(k.counters().overruns, 2);
    assert_eq!(k.state(), KernelState::Active);
    tick(&mut k, &mut h);
    assert_eq!(k.state(), KernelState::Fault);
    assert_eq!(k.fault_reason(), Reason::Overrun);
    assert_eq!(k.telemetry().exec_max_ns, 600_000);
    // without the limit they are only counted
    let (mut k, mut h) = active();
    h.clock.set_step(600_000);
    ticks(&mut k, &mut h, 10);
    assert_eq!(k.state(), KernelState::Active);
    assert_eq!(k.counters().overruns, 10);
}

#[test]
fn joint_bus_errors_by_kind() {
    // an unclassified error faults after K in a row …
    let (mut k, mut h) = active();
    h.joints.fail_read(Some(ErrorKind::Overflow));
    let n = until(&mut k, &mut h, KernelState::Fault, 100);
    assert_eq!(n, k.config().bus.max_consecutive_errors as usize);
    assert_eq!(k.fault_reason(), Reason::BusError);
    h.joints.fail_read(None);
    expect_stopped(&mut k, &mut h, DriveRequest::QuickStop);
    recover(&mut k, &mut h);
    // … fewer are counted and forgotten
    h.joints.fail_write(Some(ErrorKind::Other));
    ticks(&mut k, &mut h, 3);
    h.joints.fail_write(None);
    ticks(&mut k, &mut h, 10);
    assert_eq!(k.state(), KernelState::Active);
    // the classified ones are immediate
    for (kind, reason) in [
        (ErrorKind::Disconnected, Reason::HeartbeatLost),
        (ErrorKind::Device, Reason::DriveFault),
        (ErrorKind::Timeout, Reason::FeedbackTimeout),
    ] {
        let (mut k, mut h) = active();
        h.joints.fail_write(Some(kind));
        expect_fault(&mut k, &mut h, reason, 1);
        h.joints.fail_write(None);
        expect_stopped(&mut k, &mut h, DriveRequest::QuickStop);
        recover(&mut k, &mut h);
    }
}

#[test]
fn stale_joint_feedback_times_out() {
    let (mut k, mut h) = active();
    h.joints.set_stale(true);
    let n = until(&mut k, &mut h, KernelState::Fault, 100);
    assert_eq!(n, k.config().bus.feedback_misses as usize);
    assert_eq!(k.fault_reason(), Reason::FeedbackTimeout);
    assert_eq!(k.counters().feedback_misses, 4 * n as u32);
    h.joints.set_stale(false);
    expect_stopped(&mut k, &mut h, DriveRequest::QuickStop);
    recover(&mut k, &mut h);
}

#[test]
fn joints_that_never_report_time_out_at_start_up() {
    let mut cfg = config();
    cfg.bus.startup_ticks = 30;
    let mut k = kernel(cfg);
    let mut h = hal();
    h.joints.set_stale(true);
    let n = until(&mut k, &mut h, KernelState::Fault, 100);
    assert_eq!(n, 31);
    assert_eq!(k.fault_reason(), Reason::FeedbackTimeout);
    assert_eq!(k.last_transition().from, KernelState::Init);
    // no known pose: the drives are commanded what they reported (nothing
    // yet: the default feedback), at rest, with a quick stop
    assert!(h
        .joints
        .commands()
        .iter()
        .all(|c| c.position == 0.0 && c.velocity == 0.0 && c.request == DriveRequest::QuickStop));
}

#[test]
fn a_drive_fault_stops_and_the_fault_reset_clears_it() {
    let (mut k, mut h) = active();
    h.joints.set_drive(DriveState::Fault);
    expect_fault(&mut k, &mut h, Reason::DriveFault, 1);
    expect_stopped(&mut k, &mut h, DriveRequest::QuickStop);
    // the drives leave Fault on the fault-reset request
    h.joints.set_drive(DriveState::OperationEnabled);
    recover(&mut k, &mut h);
}

#[test]
fn a_following_error_is_a_protective_stop() {
    let (mut k, mut h) = active();
    assert!(h.joints.set_offset(1, 0.15));
    expect_fault(&mut k, &mut h, Reason::FollowingError, 1);
    assert!(h.joints.set_offset(1, 0.0));
    expect_stopped(&mut k, &mut h, DriveRequest::QuickStop);
    recover(&mut k, &mut h);
}

#[test]
fn joints_outside_the_kinematics_are_a_fault() {
    let (mut k, mut h) = active();
    assert!(h.joints.set_offset(0, f64::INFINITY));
    expect_fault(&mut k, &mut h, Reason::Kinematics, 1);
    assert!(h.joints.set_offset(0, 0.0));
    ticks(&mut k, &mut h, 10);
    recover(&mut k, &mut h);
}

#[test]
fn host_link_errors_and_bad_messages_are_counted_not_faults() {
    let (mut k, mut h) = active();
    h.host.fail_poll(Some(ErrorKind::Disconnected));
    ticks(&mut k, &mut h, 3);
    // A failing poll does not end the tick's reading (another channel may
    // still deliver), so a link that fails every poll spends the budget.
    let max = tandem_kernel::executive::MAX_HOST_MESSAGES_PER_TICK as u32;
    assert_eq!(k.counters().host_rejects, 3 * max);
    assert_eq!(k.counters().host_errors, 3 * max);
    h.host.fail_poll(None);
    h.host.fail_publish(Some(ErrorKind::Overflow));
    let published = h.host.published();
    ticks(&mut k, &mut h, 4);
    assert_eq!(k.counters().telemetry_drops, 4);
    assert_eq!(h.host.published(), published);
    h.host.fail_publish(None);
    // an unknown operator code and an unknown mode are refused
    assert!(h
        .host
        .push(HostMessage::Operator(tandem_hal::msg::OperatorCommand {
            sequence: 99,
            code: 42,
            mode: 0,
            reserved: [0; 2],
        })));
    assert!(h
        .host
        .push(HostMessage::Operator(tandem_hal::msg::OperatorCommand {
            sequence: 100,
            code: OperatorCode::SetMode as u8,
            mode: 9,
            reserved: [0; 2],
        })));
    // a non-finite vision summary too
    assert!(h.host.push(HostMessage::Vision(VisionSummary {
        mean_direction: f64::NAN,
        ..VisionSummary::default()
    })));
    tick(&mut k, &mut h);
    assert_eq!(k.counters().host_rejects, 3 * max + 3);
    assert_eq!(k.telemetry().host_rejects, 3 * max + 3);
    assert_eq!(
        k.counters().host_errors,
        3 * max,
        "the refusals are not link errors"
    );
    assert_eq!(k.state(), KernelState::Active);
    assert_eq!(k.mode(), Mode::Passive);
    assert!(k.last_vision().is_none());
}

#[test]
fn at_most_max_host_messages_per_tick() {
    let (mut k, mut h) = active();
    let max = tandem_kernel::executive::MAX_HOST_MESSAGES_PER_TICK;
    for _ in 0..max + 4 {
        assert!(h.host.operator(OperatorCode::SetMode, Mode::Guided));
    }
    let begun = h.host.ticks_begun();
    tick(&mut k, &mut h);
    assert_eq!(h.host.ticks_begun(), begun + 1, "one begin_tick per tick");
    assert_eq!(h.host.pending(), 4);
    assert_eq!(k.mode(), Mode::Guided);
}

#[test]
fn a_rejected_message_does_not_end_the_ticks_reading() {
    // Before: the first rejected message ended the tick's reading, so a
    // flood of bad messages kept every valid one behind it waiting.
    let (mut k, mut h) = active();
    for _ in 0..5 {
        assert!(h.host.push_error(ErrorKind::Malformed));
    }
    assert!(h.host.push_error(ErrorKind::Disconnected));
    assert!(h.host.operator(OperatorCode::SetMode, Mode::Proactive));
    tick(&mut k, &mut h);
    assert_eq!(h.host.pending(), 0);
    assert_eq!(
        k.mode(),
        Mode::Proactive,
        "the valid message behind the rejects"
    );
    assert_eq!(k.counters().host_rejects, 6);
    assert_eq!(k.counters().host_errors, 1);
    assert_eq!(k.telemetry().host_rejects, 6);
    assert_eq!(k.telemetry().host_errors, 1);
}

#[test]
fn a_fault_during_a_push_decelerates_to_rest_inside_the_limits() {
    let (mut k, mut h) = active();
    h.sensor.wrench.force[0] += 15.0;
    ticks(&mut k, &mut h, 400);
    let v0 = k.command().1[0];
    assert!(v0 > 0.05, "moving: {v0}");
    h.sensor.behaviour = SensorBehaviour::Fail(ErrorKind::Other);
    expect_fault(&mut k, &mut h, Reason::SensorError, 1);
    let s = k.config().safety;
    let (a_max, v_max, j_max) = (s.max_acceleration[0], s.max_velocity[0], s.max_jerk[0]);
    let (_, mut v_last, mut a_last) = k.command();
    for _ in 0..1000 {
        tick(&mut k, &mut h);
        let (_, v, a) = k.command();
        // jerk-limited: v may still rise while a ramps down, then falls to rest
        // (at most a small undershoot below rest)
        assert!(v[0] >= -1e-3 && v[0] <= v_max + 1e-12, "v {}", v[0]);
        if a_last[0] <= 0.0 && v_last[0] > 0.0 {
            assert!(v[0] <= v_last[0] + 1e-12, "v {} after {}", v[0], v_last[0]);
        }
        assert!(a[0].abs() <= a_max + 1e-9);
        assert!((a[0] - a_last[0]).abs() <= j_max * 1e-3 + 1e-9);
        (v_last, a_last) = (v, a);
    }
    assert_eq!(v_last, [0.0; 4]);
    assert_eq!(k.state(), KernelState::Fault);
}

/// A fingerprint of every telemetry record of a scripted run (push, target,
/// modes, hold, a fault and its reset), compared with the one the kernel
/// produced before its executive was split by phase. A deliberate change
/// of the control chain's numbers changes it: update the constant then.
#[test]
fn telemetry_fingerprint_is_unchanged() {
    let mut cfg = config();
    cfg.auto_enable = true;
    let mut k = kernel(cfg);
    let mut h = hal();
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut mix = |v: u64| {
        for b in v.to_le_bytes() {
            hash ^= u64::from(b);
            hash = hash.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for i in 0..6000u32 {
        match i {
            100 => h.sensor.wrench.force[0] += 12.0,
            600 => h.sensor.wrench.force[1] -= 6.0,
            900 => {
                h.sensor.wrench = Wrench::from_array([3.0, -2.0, 5.0, 0.1, 0.0, -0.05]);
                assert!(k.set_targets(&[
                    PlanTarget {
                        position: [0.3, 0.1, 0.05, 0.3],
                        relevance: 1.0,
                        id: 1,
                        enabled: 1,
                        reserved: [0; 3],
                    },
                    PlanTarget {
                        position: [-0.1, 0.2, 0.1, 0.0],
                        relevance: 0.5,
                        id: 2,
                        enabled: 1,
                        reserved: [0; 3],
                    },
                ]));
                assert!(h.host.operator(OperatorCode::SetMode, Mode::Proactive));
            }
            2500 => assert!(h.host.operator(OperatorCode::Hold, Mode::Proactive)),
            2700 => assert!(h.host.operator(OperatorCode::Resume, Mode::Proactive)),
            3000 => assert!(h.host.operator(OperatorCode::SetMode, Mode::Guided)),
            3100 => h.sensor.wrench.force[1] += 8.0,
            4000 => h.sensor.behaviour = SensorBehaviour::Silent,
            4100 => h.sensor.behaviour = SensorBehaviour::Sample,
            4200 => assert!(h.host.operator(OperatorCode::Reset, Mode::Guided)),
            _ => {}
        }
        let r = tick(&mut k, &mut h);
        mix(r.state as u64 | (r.safety_flags as u64) << 8 | (r.slow_stage as u64) << 40);
        let t = *k.telemetry();
        for v in t
            .x_cmd
            .iter()
            .chain(t.v_cmd.iter())
            .chain(t.a_cmd.iter())
            .chain(t.x_des.iter())
            .chain(t.v_des.iter())
            .chain(t.human_force.iter())
            .chain(t.autonomous_force.iter())
            .chain(t.q_cmd.iter())
            .chain([t.autonomy_gain, t.follow_gain, t.trust].iter())
        {
            mix(v.to_bits());
        }
        mix(u64::from(t.last_reason) | u64::from(t.fault_reason) << 16 | (t.target as u64) << 32);
        for c in h.joints.commands() {
            mix(c.position.to_bits() ^ c.velocity.to_bits().rotate_left(7) ^ c.request as u64);
        }
    }
    assert_eq!(k.state(), KernelState::Active);
    assert_eq!(hash, FINGERPRINT, "telemetry fingerprint {hash:#018x}");
}

// Changed 2026-12-15: an idle trajectory now starts exactly at the commanded
// state (it ran 5 ms ahead before, issue "trajectory exact from any state").
// Changed again 2026-12-15: "hold where the robot is" (guided mode waiting,
// a reached target) brakes on the time-optimal stop from the commanded
// state instead of planning back to the position it had (design §12).
const FINGERPRINT: u64 = 0xb5d7_0568_ac36_c4d3;

/// A target selected while the robot moves under the partner's force: the
/// trajectory starts from the commanded state, so x_d, ẋ_d and ẍ_d at the
/// engage tick continue the commanded motion of the tick before (within
/// the Taylor bounds of one 1 ms tick at the trajectory's jerk limit), at
/// every phase of the 200 Hz grid.
#[test]
fn a_plan_engaged_mid_motion_continues_the_commanded_state() {
    let jerk = KernelConfig::default().trajectory.limits[0].jerk;
    let dt = tandem_kernel::TICK_PERIOD_S;
    for phase in 0..5u64 {
        let (mut k, mut h) = active();
        h.sensor.wrench.force[0] += 6.0;
        h.sensor.wrench.force[1] -= 4.0;
        ticks(&mut k, &mut h, 400);
        while k.counters().ticks % 5 != phase {
            tick(&mut k, &mut h);
        }
        assert!(k.setpoint().is_none(), "no trajectory before the target");
        let (x, v, a) = k.command();
        assert!(
            v[0].abs() > 1e-3 && a[0].abs() > 0.0,
            "the robot moves: v {v:?} a {a:?}"
        );
        assert!(k.set_targets(&[PlanTarget {
            position: [0.3, 0.1, 0.05, 0.0],
            relevance: 1.0,
            id: 1,
            enabled: 1,
            reserved: [0; 3],
        }]));
        tick(&mut k, &mut h);
        let sp = k.setpoint().expect("the trajectory is engaged");
        for i in 0..tandem_kernel::AXES {
            let (p_want, v_want) = (x[i] + v[i] * dt + 0.5 * a[i] * dt * dt, v[i] + a[i] * dt);
            let (ep, ev, ea) = (
                (sp.position[i] - p_want).abs(),
                (sp.velocity[i] - v_want).abs(),
                (sp.acceleration[i] - a[i]).abs(),
            );
            assert!(
                ep <= jerk * dt.powi(3) / 6.0 + 1e-15
                    && ev <= jerk * dt * dt / 2.0 + 1e-15
                    && ea <= jerk * dt + 1e-12,
                "phase {phase}, axis {i}: x_d jumps by {ep:e} m, {ev:e} m/s, {ea:e} m/s²"
            );
        }
        // and it stays continuous tick to tick afterwards
        let mut prev = sp;
        for _ in 0..20 {
            tick(&mut k, &mut h);
            let s = k.setpoint().unwrap();
            for i in 0..tandem_kernel::AXES {
                let ea = (s.acceleration[i] - prev.acceleration[i]).abs();
                assert!(ea <= jerk * dt * (1.0 + 1e-9), "axis {i}: ẍ_d jumps {ea}");
            }
            prev = s;
        }
    }
}

#[test]
fn a_requested_protective_stop_quick_stops_the_drives_until_a_reset() {
    let (mut k, mut h) = active();
    k.protective_stop();
    assert_eq!(k.state(), KernelState::Fault);
    assert_eq!(k.fault_reason(), Reason::StopRequested);
    let tr = k.last_transition();
    assert_eq!(
        (tr.from, tr.to, tr.reason),
        (
            KernelState::Active,
            KernelState::Fault,
            Reason::StopRequested
        )
    );
    expect_stopped(&mut k, &mut h, DriveRequest::QuickStop);
    // A second request changes nothing; only a reset leaves it.
    k.protective_stop();
    assert_eq!(k.last_transition().reason, Reason::StopRequested);
    recover(&mut k, &mut h);
}
