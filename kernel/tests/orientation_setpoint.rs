//! Orientation setpoints (design §14): plans in layout 3, the orientation
//! source (the minimum-jerk generator with N = 3) and the autonomous
//! torque τ_a = g_a (K_p,R e_R + K_d,R (ω_d − ω_c)).
//!
//! Oracles: the quintic minimum-jerk closed form φ*·(10τ³ − 15τ⁴ + 6τ⁵)
//! for a rest-to-rest plan; on the iiwa 14 (HAL mock, ideal joints) an
//! independent forward kinematics (the published classic DH table with
//! nalgebra's homogeneous matrices, as in `arm_executive.rs`) measures the
//! flange, whose world-frame rotation since the enable must become
//! exp(φ*).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic,
    clippy::needless_range_loop
)]

use tandem_hal::mock::{ConstantSensor, IdealJoints, MockHal};
use tandem_hal::msg::{
    constraint_kind, plan_layout, HostMessage, KernelState, Mode, PlanConstraint, PlannerMessage,
};
use tandem_hal::Wrench;
use tandem_kernel::kinematics::{arms, ArmGains, ArmKinematics, Dls};
use tandem_kernel::orientation::setpoint::{OrientationSetpoint, OrientationSetpointConfig};
use tandem_kernel::orientation::{exp, OrientationConfig, Vec3};
use tandem_kernel::{Gantry, GantryConfig, Kernel, KernelConfig};

#[path = "support/classic_dh.rs"]
mod classic_dh;
use classic_dh::{angle_between, classic_fk, origin, rotation, IIWA_CLASSIC};

fn joints_of(h: &MockHal) -> Vec<f64> {
    h.joints.commands().iter().map(|c| c.position).collect()
}

/// The quintic minimum-jerk closed form, position and velocity of s(t/T).
fn min_jerk(t: f64, big_t: f64) -> (f64, f64) {
    let u = (t / big_t).clamp(0.0, 1.0);
    let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
    let ds = if t >= big_t || t <= 0.0 {
        0.0
    } else {
        30.0 * u * u * (1.0 - u) * (1.0 - u) / big_t
    };
    (s, ds)
}

/// A layout-3 message: one full constraint at `t` on φ = `phi`, at rest.
fn rest_to_rest(seq: u32, t: f64, phi: [f64; 3]) -> PlannerMessage {
    let mut m = PlannerMessage {
        sequence: seq,
        mode: 255,
        layout: plan_layout::ORIENTATION,
        n_dofs: 3,
        n_constraints: 1,
        ..PlannerMessage::default()
    };
    let c = &mut m.constraints[0];
    c.time = t;
    for d in 0..3 {
        c.kind[d] = constraint_kind::FULL;
        c.position[d] = phi[d];
    }
    m
}

/// (a) The source alone: a rest-to-rest plan to φ* in T s is the quintic
/// minimum-jerk closed form on every component, at the 200 Hz steps and at
/// the 1 kHz samples between them, about one axis and about a general one;
/// q_d = exp(φ_d) ⊗ q_ref and, φ keeping its direction, ω_d = φ̇_d.
#[test]
fn a_rest_to_rest_plan_is_the_quintic_closed_form() {
    let q_ref = exp(&Vec3::new(0.3, -1.2, 0.5)).unwrap();
    for phi in [[0.0, 0.0, 0.8], [0.3, -0.5, 0.2]] {
        let big_t = 3.0;
        let mut s = OrientationSetpoint::new(&OrientationSetpointConfig::default()).unwrap();
        s.rebase(&q_ref);
        assert!(s.sample(0.0).is_none(), "no setpoint before a plan");
        let plan = s.decode(&rest_to_rest(1, big_t, phi)).unwrap().unwrap();
        s.stage(plan);
        let (mut knot, mut between, mut omega) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..700 {
            s.step(); // the plan is applied at the first step: t = 5k ms
            for dt_ms in 0..5 {
                let t = k as f64 * 5e-3 + dt_ms as f64 * 1e-3;
                let dt = dt_ms as f64 * 1e-3;
                let r = s.rotation(dt);
                let (c, dc) = min_jerk(t, big_t);
                for d in 0..3 {
                    let e = (r[d].position - phi[d] * c).abs();
                    if dt_ms == 0 {
                        knot = knot.max(e);
                    } else {
                        between = between.max(e);
                    }
                }
                let want_phi = Vec3::new(phi[0], phi[1], phi[2]) * c;
                let d = s.sample(dt).unwrap();
                let q_want = exp(&want_phi).unwrap() * q_ref;
                assert!(d.orientation.angle_to(&q_want) < 1e-12, "t {t}");
                let w_want = Vec3::new(phi[0], phi[1], phi[2]) * dc;
                omega = omega.max((d.angular_velocity - w_want).norm());
            }
        }
        println!("{phi:?}: knots {knot:e}, between {between:e}, ω_d {omega:e}");
        assert!(knot < 1e-14, "{phi:?}: at the knots {knot:e}");
        assert!(between < 1e-14, "{phi:?}: between {between:e}");
        assert!(omega < 1e-14, "{phi:?}: ω_d {omega:e}");
    }
}

fn iiwa_dls() -> Dls<7> {
    Dls::new(arms::iiwa14_r820().unwrap(), arms::IIWA14_DLS).unwrap()
}

fn iiwa_start() -> [f64; 7] {
    let deg = |x: f64| x.to_radians();
    [0.1, deg(40.0), 0.0, deg(-80.0), 0.0, deg(60.0), 0.2]
}

const BIAS: [f64; 6] = [3.0, -2.0, 5.0, 0.1, 0.0, -0.05];

fn config_6d(mode: Mode) -> KernelConfig {
    let mut cfg = KernelConfig::default();
    cfg.force.tare_samples = 10;
    cfg.auto_enable = true;
    cfg.safety.workspace_min = [-1.5, -1.5, -0.5, -10.0];
    cfg.safety.workspace_max = [1.5, 1.5, 1.5, 10.0];
    cfg.force.deadband = [0.0; 6];
    cfg.force.cutoff_hz = 499.0;
    cfg.mode = mode;
    cfg.orientation = OrientationConfig {
        enabled: true,
        ..OrientationConfig::default()
    };
    cfg
}

type Iiwa = Kernel<ArmKinematics<7>, 7>;

fn iiwa(cfg: KernelConfig) -> (Iiwa, MockHal) {
    let arm = ArmKinematics::new(iiwa_dls(), ArmGains::default(), iiwa_start()).unwrap();
    let k = Kernel::new(cfg, arm).unwrap();
    let h = MockHal {
        joints: IdealJoints::at(&iiwa_start()),
        sensor: ConstantSensor::new(Wrench::from_array(BIAS)),
        ..MockHal::default()
    };
    (k, h)
}

fn to_active(k: &mut Iiwa, h: &mut MockHal) {
    for _ in 0..200 {
        k.tick(h);
        if k.state() == KernelState::Active {
            return;
        }
    }
    panic!("not Active: {:?}", k.last_transition());
}

/// A layout-1 plan that holds the commanded position (a translational
/// setpoint, so that g_a follows the mode).
fn hold_here(k: &Iiwa, seq: u32) -> PlannerMessage {
    let mut m = PlannerMessage {
        sequence: seq,
        mode: 255,
        n_constraints: 1,
        ..PlannerMessage::default()
    };
    m.constraints[0] = PlanConstraint::task(
        0.5,
        [constraint_kind::FULL; 4],
        k.command().0,
        [0.0; 4],
        [0.0; 4],
    );
    m
}

/// What an orientation run measured with the independent FK.
struct Run {
    /// Final angle between the flange's world rotation since the enable
    /// and exp(φ*), rad.
    final_error: f64,
    /// Largest angle of the flange from its enable orientation, rad.
    max_turn: f64,
    /// Largest distance of the flange origin from its enable position, m.
    drift: f64,
    /// Largest ‖τ_a‖, N·m.
    max_torque: f64,
    /// φ_d at the end (the plan ran).
    phi_end: [f64; 3],
}

/// An iiwa in 6-D mode, `mode`, no human torque: a translational hold
/// plan, 1 s for g_a to ramp, then an orientation plan to φ* in 3 s, then
/// `settle` s.
fn orientation_run(mode: Mode, phi: [f64; 3], settle: f64) -> Run {
    let (mut k, mut h) = iiwa(config_6d(mode));
    to_active(&mut k, &mut h);
    let t0 = classic_fk(&IIWA_CLASSIC, &joints_of(&h));
    let (r0, p0) = (rotation(&t0), origin(&t0));
    assert!(h.host.push(HostMessage::Plan(hold_here(&k, 1))));
    let mut run = Run {
        final_error: 0.0,
        max_turn: 0.0,
        drift: 0.0,
        max_torque: 0.0,
        phi_end: [0.0; 3],
    };
    let rejects = k.counters().host_rejects;
    let n = ((1.0 + 3.0 + settle) * 1000.0) as usize;
    for i in 0..n {
        if i == 1000 {
            assert!(h.host.push(HostMessage::Plan(rest_to_rest(2, 3.0, phi))));
        }
        k.tick(&mut h);
        assert_eq!(k.state(), KernelState::Active, "{:?}", k.last_transition());
        let t = classic_fk(&IIWA_CLASSIC, &joints_of(&h));
        run.max_turn = run.max_turn.max(angle_between(&r0, &rotation(&t)));
        run.drift = run.drift.max((origin(&t) - p0).norm());
        let stage = k.orientation().unwrap();
        run.max_torque = run.max_torque.max(stage.autonomous_torque().norm());
    }
    assert_eq!(k.counters().host_rejects, rejects, "both plans accepted");
    let t = classic_fk(&IIWA_CLASSIC, &joints_of(&h));
    let rel = rotation(&t) * r0.transpose();
    let want = exp(&Vec3::new(phi[0], phi[1], phi[2]))
        .unwrap()
        .to_rotation_matrix()
        .into_inner();
    run.final_error = angle_between(&want, &rel);
    let r = k.orientation().unwrap().setpoint().rotation(0.0);
    run.phi_end = [r[0].position, r[1].position, r[2].position];
    run
}

const PHI_STAR: [f64; 3] = [0.2, -0.3, 0.25];

/// (b) Proactive, no human torque: the flange's world rotation since the
/// enable (independent FK) converges to exp(φ*) — within 1e-4 rad 6 s
/// after the plan's end (the closed loop M ω̇ + (D + K_d) ω = K_p e has its
/// slow pole at 1.17 /s) — and the flange origin holds within 1e-4 m.
#[test]
fn proactive_turns_the_iiwa_to_the_planned_orientation() {
    let run = orientation_run(Mode::Proactive, PHI_STAR, 6.0);
    for d in 0..3 {
        assert!((run.phi_end[d] - PHI_STAR[d]).abs() < 1e-12);
    }
    println!(
        "proactive: final {:e} rad, drift {:e} m, max τ_a {} N·m",
        run.final_error, run.drift, run.max_torque
    );
    assert!(run.final_error < 1e-4, "final error {:e}", run.final_error);
    assert!(run.drift < 1e-4, "position drift {:e}", run.drift);
    assert!(run.max_torque > 0.1 && run.max_torque <= 3.0 + 1e-12);
}

/// (c) Passive: g_a = 0, so the same plan does not turn the arm (τ_a = 0
/// on every tick), though φ_d runs to φ*.
#[test]
fn passive_does_not_turn_the_iiwa() {
    let run = orientation_run(Mode::Passive, PHI_STAR, 0.5);
    for d in 0..3 {
        assert!((run.phi_end[d] - PHI_STAR[d]).abs() < 1e-12, "the plan ran");
    }
    assert_eq!(run.max_torque, 0.0);
    assert!(run.max_turn < 1e-9, "turned by {:e}", run.max_turn);
}

/// (d) A layout-3 plan on the gantry and on an arm without the stage is
/// rejected (counted in `host_rejects`), and so are malformed ones on an
/// arm with the stage; a valid one is accepted.
#[test]
fn layout_3_plans_are_validated() {
    // Three kernels (and their mock HALs with queued plans) in one debug
    // frame overflow the test thread's default 2 MiB stack: run it on a
    // thread with room.
    std::thread::Builder::new()
        .stack_size(32 << 20)
        .spawn(layout_3_plans_are_validated_body)
        .unwrap()
        .join()
        .unwrap();
}

fn layout_3_plans_are_validated_body() {
    let good = |seq| rest_to_rest(seq, 2.0, [0.1, 0.0, -0.1]);
    // gantry
    let mut cfg = KernelConfig::default();
    cfg.force.tare_samples = 10;
    let mut g: Kernel<Gantry, 4> =
        Kernel::new(cfg, Gantry::new(GantryConfig::default()).unwrap()).unwrap();
    let mut gh = MockHal {
        joints: IdealJoints::at(&[0.1, -0.2, 0.05, 0.3]),
        ..MockHal::default()
    };
    g.tick(&mut gh);
    let before = g.counters().host_rejects;
    assert!(gh.host.push(HostMessage::Plan(good(1))));
    g.tick(&mut gh);
    assert_eq!(g.counters().host_rejects, before + 1, "gantry");
    let mut task = good(2);
    task.layout = plan_layout::TASK;
    task.n_dofs = 0;
    assert!(gh.host.push(HostMessage::Plan(task)));
    g.tick(&mut gh);
    assert_eq!(
        g.counters().host_rejects,
        before + 1,
        "a layout-1 plan is fine"
    );
    // arm, stage disabled
    let mut cfg = config_6d(Mode::Proactive);
    cfg.orientation.enabled = false;
    let (mut k, mut h) = iiwa(cfg);
    to_active(&mut k, &mut h);
    let before = k.counters().host_rejects;
    assert!(h.host.push(HostMessage::Plan(good(1))));
    k.tick(&mut h);
    assert_eq!(k.counters().host_rejects, before + 1, "stage disabled");
    assert!(h.host.push(HostMessage::Plan(hold_here(&k, 2))));
    k.tick(&mut h);
    assert_eq!(
        k.counters().host_rejects,
        before + 1,
        "a layout-1 plan is fine"
    );
    // arm with the stage: malformed plans
    let (mut k, mut h) = iiwa(config_6d(Mode::Proactive));
    to_active(&mut k, &mut h);
    let mut bad = Vec::new();
    for n_dofs in [0, 2, 4, 8] {
        let mut m = good(0);
        m.n_dofs = n_dofs;
        bad.push(("n_dofs", m));
    }
    let mut m = good(0);
    m.constraints[0].position[1] = f64::NAN;
    bad.push(("non-finite", m));
    let mut m = good(0);
    m.constraints[0].velocity[2] = f64::INFINITY;
    bad.push(("non-finite velocity", m));
    let mut m = good(0);
    m.n_constraints = 2;
    m.constraints[1] = m.constraints[0];
    bad.push(("times not increasing", m));
    let mut m = good(0);
    m.constraints[0].time = 0.0;
    bad.push(("time not after now", m));
    let mut m = good(0);
    m.constraints[0].time = 30.5;
    bad.push(("beyond the horizon", m));
    let mut m = good(0);
    m.constraints[0].kind[3] = constraint_kind::PARTIAL;
    bad.push(("a fourth DoF", m));
    let mut m = good(0);
    m.constraints[0].kind[0] = 7;
    bad.push(("unknown kind", m));
    let mut m = good(0);
    m.n_constraints = 9;
    for (i, c) in m.constraints.iter_mut().enumerate().take(9) {
        c.time = 0.5 * (i + 1) as f64;
        c.kind[0] = constraint_kind::PARTIAL;
    }
    bad.push(("more than 8 constraints", m));
    for (seq, (what, mut m)) in bad.into_iter().enumerate() {
        m.sequence = 10 + seq as u32;
        let before = k.counters().host_rejects;
        assert!(h.host.push(HostMessage::Plan(m)));
        k.tick(&mut h);
        assert_eq!(k.counters().host_rejects, before + 1, "{what}");
    }
    for _ in 0..10 {
        k.tick(&mut h);
    }
    assert!(!k.orientation().unwrap().setpoint().planned());
    let before = k.counters().host_rejects;
    assert!(h.host.push(HostMessage::Plan(good(100))));
    for _ in 0..10 {
        k.tick(&mut h);
    }
    assert_eq!(k.counters().host_rejects, before, "the valid plan");
    assert!(k.orientation().unwrap().setpoint().planned());
    // a plan beyond the limits is refused when applied (counted there)
    let fast = rest_to_rest(101, 0.2, [1.0, 0.0, 0.0]);
    assert!(h.host.push(HostMessage::Plan(fast)));
    for _ in 0..10 {
        k.tick(&mut h);
    }
    assert_eq!(k.orientation().unwrap().setpoint().counts(), (1, 1));
}

/// (e) Configuration errors name the field, through the kernel.
#[test]
fn setpoint_and_blend_config_errors_name_the_field() {
    let field = |edit: &dyn Fn(&mut KernelConfig)| {
        let mut cfg = config_6d(Mode::Proactive);
        edit(&mut cfg);
        let arm = ArmKinematics::new(iiwa_dls(), ArmGains::default(), iiwa_start()).unwrap();
        match Kernel::new(cfg, arm) {
            Ok(_) => "",
            Err(e) => e.field,
        }
    };
    assert_eq!(field(&|_| {}), "");
    assert_eq!(
        field(&|c| c.orientation.setpoint.limits[1].jerk = 0.0),
        "orientation.setpoint.limits[y].jerk"
    );
    assert_eq!(
        field(&|c| c.orientation.setpoint.limits[0].acceleration = f64::NAN),
        "orientation.setpoint.limits[x].acceleration"
    );
    assert_eq!(
        field(&|c| c.orientation.setpoint.max_horizon = 0.0),
        "orientation.setpoint.max_horizon"
    );
    assert_eq!(
        field(&|c| c.orientation.blend.kp = -1.0),
        "orientation.blend.kp"
    );
    assert_eq!(
        field(&|c| c.orientation.blend.kd = f64::NAN),
        "orientation.blend.kd"
    );
    assert_eq!(
        field(&|c| c.orientation.blend.max_torque = 0.0),
        "orientation.blend.max_torque"
    );
    // validated also when the stage is off
    assert_eq!(
        field(&|c| {
            c.orientation.enabled = false;
            c.orientation.blend.kp = f64::INFINITY;
        }),
        "orientation.blend.kp"
    );
}

/// The source across the kernel's states (design §14): a plan sent before
/// the enable waits and starts at the first 200 Hz stage in Active, from
/// the enable orientation (q_ref = q_c then); in Hold φ_d does not advance
/// and a resume keeps q_ref; in Fault the plan is dropped and φ_d stops
/// within the setpoint limits (acceleration 2 rad/s², jerk 10 rad/s³) on
/// the jerk-limited stop profile, short of φ*.
#[test]
fn the_source_waits_holds_and_stops_with_the_kernel() {
    use tandem_hal::msg::OperatorCode;
    let mut cfg = config_6d(Mode::Proactive);
    cfg.auto_enable = false;
    let (mut k, mut h) = iiwa(cfg);
    for _ in 0..100 {
        k.tick(&mut h);
    }
    assert_eq!(k.state(), KernelState::Ready);
    assert!(h
        .host
        .push(HostMessage::Plan(rest_to_rest(1, 3.0, PHI_STAR))));
    for _ in 0..20 {
        k.tick(&mut h);
    }
    let sp = |k: &Iiwa| k.orientation().unwrap().setpoint().clone();
    assert!(!sp(&k).planned(), "waits for the enable");
    assert!(k.operator(OperatorCode::Enable, None));
    for _ in 0..10 {
        k.tick(&mut h);
    }
    assert!(sp(&k).planned(), "started in Active");
    let q_ref = *sp(&k).reference();
    assert!(q_ref.angle_to(&k.measured_orientation().unwrap()) < 1e-6);
    // Hold: φ_d stands; resume: q_ref kept
    for _ in 0..1000 {
        k.tick(&mut h);
    }
    assert!(k.operator(OperatorCode::Hold, None));
    k.tick(&mut h);
    let held = sp(&k).rotation(0.0);
    assert!(held[0].velocity.abs() > 1e-3, "moving when held");
    for _ in 0..200 {
        k.tick(&mut h);
    }
    assert_eq!(sp(&k).rotation(0.0), held);
    assert!(k.operator(OperatorCode::Resume, None));
    for _ in 0..200 {
        k.tick(&mut h);
    }
    assert_eq!(*sp(&k).reference(), q_ref);
    assert_ne!(sp(&k).rotation(0.0), held);
    // Fault mid-plan: the stop profile
    k.protective_stop();
    let mut prev = sp(&k).rotation(0.0);
    let (mut a_max, mut j_max) = (0.0f64, 0.0f64);
    // rotation(0.0) is the state at the last 200 Hz step: compared every
    // fifth tick, one step apart
    for i in 0..3000 {
        k.tick(&mut h);
        if i % 5 != 4 {
            continue;
        }
        let r = sp(&k).rotation(0.0);
        for d in 0..3 {
            a_max = a_max.max(r[d].acceleration.abs());
            j_max = j_max.max((r[d].acceleration - prev[d].acceleration).abs() / 5e-3);
        }
        prev = r;
    }
    assert_eq!(k.state(), KernelState::Fault);
    println!("fault stop: |φ̈| ≤ {a_max}, |Δφ̈|/h ≤ {j_max}");
    assert!(a_max <= 2.0 * (1.0 + 1e-9) && j_max <= 10.0 * (1.0 + 1e-6));
    for d in 0..3 {
        assert_eq!(prev[d].velocity, 0.0, "at rest");
        assert!((prev[d].position - PHI_STAR[d]).abs() > 1e-2, "short of φ*");
    }
    assert_eq!(sp(&k).motion(), tandem_kernel::trajectory::Motion::Finished);
}

/// Only the orientation source takes layout 3: the task-space source and a
/// generator's `set_plan_message` refuse it (a layout-3 plan must never
/// move x, y, z), and the orientation source refuses the other layouts.
#[test]
fn layout_3_goes_to_the_orientation_source_only() {
    use tandem_kernel::trajectory::{
        DofLimits, DofState, Generator, GeneratorConfig, LimitPolicy, PlanError, TrajectoryConfig,
        TrajectorySource,
    };
    let m = rest_to_rest(1, 2.0, [0.1, 0.0, -0.1]);
    let refused = Err(PlanError::LayoutDisabled { code: 3 });
    let mut src = TrajectorySource::new(&TrajectoryConfig::default()).unwrap();
    let from = tandem_kernel::setpoint::Setpoint::default();
    assert_eq!(src.set_plan_message(&m, &from, 0.0), refused);
    let l = DofLimits {
        velocity: 1.0,
        acceleration: 1.0,
        jerk: 1.0,
    };
    let cfg = GeneratorConfig::new(30.0, [l; 3], LimitPolicy::Reject).unwrap();
    let mut g: Generator<3, 8> = Generator::new(cfg, [DofState::default(); 3]);
    assert_eq!(g.set_plan_message(&m), refused);
    let s = OrientationSetpoint::new(&OrientationSetpointConfig::default()).unwrap();
    assert!(s.decode(&m).unwrap().is_some());
    let mut other = m;
    other.layout = plan_layout::DOFS;
    assert_eq!(
        s.decode(&other),
        Err(PlanError::LayoutDisabled {
            code: plan_layout::DOFS
        })
    );
}
