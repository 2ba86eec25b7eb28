//! The kernel driving a serial arm through its `Kinematics` trait (design
//! §13): `Kernel<ArmKinematics<7>, 7>` (iiwa 14 R820) and
//! `Kernel<ArmKinematics<6>, 6>` (UR5e) on the HAL mock with ideal joints
//! reach Active and follow a constant push (admittance). Every tick, an
//! independent forward kinematics of the commanded joints (the published
//! classic DH tables, evaluated here with nalgebra's homogeneous matrices,
//! not the kernel's modified-DH sweep) tracks the kernel's commanded task
//! position and heading, the flange tilt stays at the reference, and the
//! joints stay finite and within their limits. The force/torque sensor sits
//! at the flange, so the tests apply their world wrench through the sensor
//! frame (Rᵀ of it, R from the independent FK).
//!
//! The second half runs the orientation stage (design §14, 6-D mode): a
//! world torque at the flange turns it by the closed form of the
//! rotational admittance, within the angular limits, with a protective
//! stop above the trip.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use core::f64::consts::PI;
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use tandem_hal::mock::{ConstantSensor, IdealJoints, MockHal};
use tandem_hal::msg::KernelState;
use tandem_hal::Wrench;
use tandem_kernel::kinematics::{arms, ArmGains, ArmKinematics, Conditioning, Dls, Kinematics};
use tandem_kernel::{Kernel, KernelConfig, Reason};

#[path = "support/classic_dh.rs"]
mod classic_dh;
use classic_dh::{angle_between, classic_fk, rotation, IIWA_CLASSIC, UR5E_CLASSIC};

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// The gantry's default workspace box is too small for an arm: a box
/// around both arms' reach (the flange's heading unbounded in ±π and more).
fn config() -> KernelConfig {
    let mut cfg = KernelConfig::default();
    cfg.force.tare_samples = 10;
    cfg.auto_enable = true;
    cfg.safety.workspace_min = [-1.5, -1.5, -0.5, -10.0];
    cfg.safety.workspace_max = [1.5, 1.5, 1.5, 10.0];
    cfg
}

/// A sensor bias the tare removes.
const BIAS: [f64; 6] = [3.0, -2.0, 5.0, 0.1, 0.0, -0.05];

/// What a run measured: the worst tracking errors and the travel.
#[derive(Debug, Default)]
struct Worst {
    position: f64,
    heading: f64,
    tilt: f64,
    travel: f64,
    yaw_travel: f64,
    yaw_end: f64,
    ticks_active: usize,
    regular: usize,
    damped: usize,
    fault: Option<Reason>,
}

/// Run the arm kernel from `start` (the mock's joints, different from the
/// arm's construction posture `q0`): check the start-up sync, then push
/// with `push` (force N and torque about z N·m in the start's yaw frame
/// Rz(ψ₀), turning with the heading) for `n` ticks, checking every
/// tick against the independent FK, until the kernel leaves Active.
fn run<const N: usize>(
    dls: Dls<N>,
    rows: &[(f64, f64, f64)],
    q0: [f64; N],
    start: [f64; N],
    push: [f64; 4],
    n: usize,
) -> Worst {
    let arm = ArmKinematics::new(dls, ArmGains::default(), q0).unwrap();
    let mut k: Kernel<ArmKinematics<N>, N> = Kernel::new(config(), arm).unwrap();
    let mut h = MockHal {
        joints: IdealJoints::at(&start),
        sensor: ConstantSensor::new(Wrench::from_array(BIAS)),
        ..MockHal::default()
    };
    let limits = *dls.chain().limits();
    let mut w = Worst::default();
    // Reach Active; the arm is synced to the measured joints, not q0.
    for _ in 0..200 {
        k.tick(&mut h);
        let q: Vec<f64> = h.joints.commands().iter().map(|c| c.position).collect();
        assert_eq!(q, start, "no motion before Active");
        if k.state() == KernelState::Active {
            break;
        }
    }
    assert_eq!(k.state(), KernelState::Active, "{:?}", k.last_transition());
    let (q_sync, _) = k.kinematics().joints();
    // Nothing moved before the enable, nor in its tick: the commanded
    // joints are the measured ones, not q0.
    assert_eq!(q_sync, &start, "synced");
    assert!(q0
        .iter()
        .zip(start.iter())
        .any(|(a, b)| (a - b).abs() > 0.1));
    let r_ref = rotation(&classic_fk(rows, &start));
    let yaw_ref = r_ref[(1, 0)].atan2(r_ref[(0, 0)]);
    let x0 = k.command().0;
    // The push as the yaw-only sensor frame Rz(ψ) saw it: in the world,
    // Rz(ψ) [F; 0, 0, τ_z], turning with the heading. The sensor sits at the
    // flange (the kernel rotates its reading by the flange rotation R), so
    // the sensor-frame wrench is Rᵀ Rz(ψ) of it, R and ψ at the start.
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_ref).into_inner();
    let f_s = r_ref.transpose() * rz * Vector3::new(push[0], push[1], push[2]);
    let t_s = r_ref.transpose() * Vector3::new(0.0, 0.0, push[3]);
    let mut wrench = BIAS;
    for i in 0..3 {
        wrench[i] += f_s[i];
        wrench[3 + i] += t_s[i];
    }
    h.sensor.wrench = Wrench::from_array(wrench);
    for i in 0..n {
        k.tick(&mut h);
        if k.state() != KernelState::Active {
            w.fault = Some(k.fault_reason());
            break;
        }
        w.ticks_active += 1;
        let q: Vec<f64> = h.joints.commands().iter().map(|c| c.position).collect();
        for (j, (qj, l)) in q.iter().zip(limits.iter()).enumerate() {
            assert!(qj.is_finite(), "tick {i} joint {j}");
            assert!(
                *qj >= l.position_min && *qj <= l.position_max,
                "tick {i} joint {j}: {qj}"
            );
        }
        for c in h.joints.commands() {
            assert!(c.velocity.is_finite());
        }
        let t = classic_fk(rows, &q);
        let x = k.command().0;
        let p = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
        let e = (p - Vector3::new(x[0], x[1], x[2])).norm();
        w.position = w.position.max(e);
        let r = rotation(&t);
        let yaw = r[(1, 0)].atan2(r[(0, 0)]);
        w.heading = w.heading.max(wrap(yaw - x[3]).abs());
        // The desired orientation Rz(ψ − ψ_ref) R_ref, built here.
        let rd =
            Rotation3::from_axis_angle(&Vector3::z_axis(), x[3] - yaw_ref).into_inner() * r_ref;
        w.tilt = w.tilt.max(angle_between(&rd, &r));
        w.travel = w
            .travel
            .max((Vector3::new(x[0] - x0[0], x[1] - x0[1], x[2] - x0[2])).norm());
        w.yaw_travel = w.yaw_travel.max((x[3] - x0[3]).abs());
        w.yaw_end = x[3];
        match k.kinematics().last_step().unwrap().conditioning {
            Conditioning::Regular => w.regular += 1,
            _ => w.damped += 1,
        }
    }
    w
}

fn deg(x: f64) -> f64 {
    x.to_radians()
}

#[test]
fn iiwa_follows_a_push_through_the_kernel() {
    let dls = Dls::new(arms::iiwa14_r820().unwrap(), arms::IIWA14_DLS).unwrap();
    let q0 = arms::IIWA14_DLS.preferred_posture;
    // Tool pointing down-ish, elbow bent: away from singularities.
    let start = [0.1, deg(40.0), 0.0, deg(-80.0), 0.0, deg(60.0), 0.2];
    let w = run(dls, &IIWA_CLASSIC, q0, start, [10.0, -6.0, 4.0, 0.5], 3000);
    println!("iiwa: {w:?}");
    assert!(w.travel > 0.1, "the push moved the flange: {w:?}");
    assert!(w.yaw_travel > 0.05, "and turned it: {w:?}");
    // The commanded yaw runs past π; the heading check wraps, R_d does not
    // need to.
    assert!(w.yaw_end > PI, "{w:?}");
    assert_eq!((w.ticks_active, w.fault), (3000, None), "{w:?}");
    assert!(w.position < 2e-5, "{w:?}");
    assert!(w.heading < 2e-5, "{w:?}");
    assert!(w.tilt < 2e-5, "{w:?}");
    assert_eq!(w.regular, w.ticks_active, "{w:?}");
}

#[test]
fn ur5e_follows_a_push_through_the_kernel() {
    let dls = Dls::new(arms::ur5e().unwrap(), arms::UR5E_DLS).unwrap();
    let q0 = arms::UR5E_DLS.preferred_posture;
    let start = [0.2, deg(-100.0), deg(80.0), deg(-70.0), deg(-90.0), 0.1];
    let w = run(dls, &UR5E_CLASSIC, q0, start, [0.0, 8.0, -4.0, -0.5], 3000);
    println!("ur5e: {w:?}");
    assert!(w.travel > 0.1, "the push moved the flange: {w:?}");
    assert!(w.yaw_travel > 0.05, "and turned it: {w:?}");
    assert_eq!((w.ticks_active, w.fault), (3000, None), "{w:?}");
    assert!(w.position < 2e-5, "{w:?}");
    assert!(w.heading < 2e-5, "{w:?}");
    assert!(w.tilt < 2e-5, "{w:?}");
    assert_eq!(w.regular, w.ticks_active, "{w:?}");
}

/// Pushed out of its reach, the UR5e's elbow stretches: the steps are
/// reported near-singular (damped), the joints stay finite and within
/// their limits, the flange falls behind the commanded motion and the
/// kernel stops on its following error.
#[test]
fn ur5e_pushed_out_of_reach_is_damped_and_stops_on_following_error() {
    let dls = Dls::new(arms::ur5e().unwrap(), arms::UR5E_DLS).unwrap();
    let q0 = arms::UR5E_DLS.preferred_posture;
    let start = [0.2, deg(-100.0), deg(80.0), deg(-70.0), deg(-90.0), 0.1];
    let w = run(dls, &UR5E_CLASSIC, q0, start, [-8.0, 6.0, 4.0, -0.5], 3000);
    println!("ur5e out of reach: {w:?}");
    assert!(w.damped > 0, "{w:?}");
    assert_eq!(w.fault, Some(Reason::FollowingError), "{w:?}");
    assert!(w.ticks_active < 3000);
}

/// The task pose of `forward` is the independent FK's flange origin and
/// x-axis heading.
#[test]
fn forward_is_flange_origin_and_heading() {
    let dls = Dls::new(arms::ur5e().unwrap(), arms::UR5E_DLS).unwrap();
    let arm =
        ArmKinematics::new(dls, ArmGains::default(), arms::UR5E_DLS.preferred_posture).unwrap();
    for q in [
        [0.3, -1.2, 1.1, -0.4, 0.7, 2.0],
        [-2.0, -0.3, 2.5, 1.0, -1.5, -0.6],
    ] {
        let x = arm.forward(&q).unwrap();
        let t = classic_fk(&UR5E_CLASSIC, &q);
        for i in 0..3 {
            assert!((x[i] - t[(i, 3)]).abs() < 1e-12, "{x:?}");
        }
        assert!((x[3] - t[(1, 0)].atan2(t[(0, 0)])).abs() < 1e-12);
    }
}

/// The F/T sensor sits at the flange: with the tool pointing down (flange
/// z = −world z, an Rx(π) about the heading) the kernel rotates the
/// sensor-frame reading by the full flange rotation, so the world force
/// and world τ_z it reports (telemetry `human_force`, the force
/// pipeline's `ForceOutput::task`) are the world push the test applies
/// through the sensor frame (Rᵀ of it, R from the independent classic-DH
/// FK). With the yaw-only orientation Rz(ψ) the vertical force and τ_z
/// would come out with the wrong sign.
#[test]
fn an_arm_pointing_down_measures_a_world_push() {
    fn check<const N: usize>(dls: Dls<N>, rows: &[(f64, f64, f64)], q0: [f64; N], start: [f64; N]) {
        let r = rotation(&classic_fk(rows, &start));
        assert!(r[(2, 2)] < -0.999, "the tool points down: {r}");
        let arm = ArmKinematics::new(dls, ArmGains::default(), q0).unwrap();
        let mut cfg = config();
        cfg.auto_enable = false; // stays in Ready: nothing moves
        cfg.force.deadband = [0.0; 6];
        let mut k: Kernel<ArmKinematics<N>, N> = Kernel::new(cfg, arm).unwrap();
        let mut h = MockHal {
            joints: IdealJoints::at(&start),
            sensor: ConstantSensor::new(Wrench::from_array(BIAS)),
            ..MockHal::default()
        };
        for _ in 0..50 {
            k.tick(&mut h);
        }
        assert_eq!(k.state(), KernelState::Ready);
        let f_w = Vector3::new(6.0, -4.0, 9.0);
        let t_w = Vector3::new(0.3, -0.2, 0.7);
        let (f_s, t_s) = (r.transpose() * f_w, r.transpose() * t_w);
        let mut wrench = BIAS;
        for i in 0..3 {
            wrench[i] += f_s[i];
            wrench[3 + i] += t_s[i];
        }
        h.sensor.wrench = Wrench::from_array(wrench);
        // The 30 Hz low-pass settles to rounding within 1 s.
        for _ in 0..1000 {
            k.tick(&mut h);
        }
        assert_eq!(k.state(), KernelState::Ready);
        let got = k.telemetry().human_force;
        let want = [f_w.x, f_w.y, f_w.z, t_w.z];
        for (g, w) in got.iter().zip(want.iter()) {
            assert!((g - w).abs() < 1e-9, "{got:?} vs {want:?}");
        }
    }
    let start = [0.1, deg(40.0), 0.0, deg(-80.0), 0.0, deg(60.0), 0.2];
    check(
        Dls::new(arms::iiwa14_r820().unwrap(), arms::IIWA14_DLS).unwrap(),
        &IIWA_CLASSIC,
        arms::IIWA14_DLS.preferred_posture,
        start,
    );
    let start = [0.2, deg(-100.0), deg(80.0), deg(-70.0), deg(-90.0), 0.1];
    check(
        Dls::new(arms::ur5e().unwrap(), arms::UR5E_DLS).unwrap(),
        &UR5E_CLASSIC,
        arms::UR5E_DLS.preferred_posture,
        start,
    );
}

// ---- the orientation stage: 6-D task space (design §14) -------------------

use tandem_kernel::orientation::limits::AngularLimits;
use tandem_kernel::orientation::OrientationConfig;

/// The mock joints' positions (the last command, the next feedback).
fn joints_of(h: &MockHal) -> Vec<f64> {
    h.joints.commands().iter().map(|c| c.position).collect()
}

/// A 6-D configuration: the orientation stage on, the default rotational
/// admittance (isotropic 0.5 kg·m², 2 N·m·s/rad, K = 0), `limits`; no
/// deadband and a 499 Hz low-pass, so the processed torque is the applied
/// one but for a fraction of a tick.
fn config_6d(limits: AngularLimits) -> KernelConfig {
    let mut cfg = config();
    cfg.force.deadband = [0.0; 6];
    cfg.force.cutoff_hz = 499.0;
    cfg.orientation = OrientationConfig {
        enabled: true,
        limits,
        ..OrientationConfig::default()
    };
    cfg
}

/// Limits the runs of the closed-form test do not reach.
const WIDE: AngularLimits = AngularLimits {
    max_velocity: 5.0,
    max_acceleration: 100.0,
    max_jerk: 1e6,
    max_torque: 10.0,
    trip_torque: 15.0,
};

/// What a 6-D run measured, tick by tick, with the independent FK.
#[derive(Debug, Default)]
struct Run6 {
    /// Per tick while Active: the flange's rotation angle from the start
    /// (rad), its angular speed (finite difference of the FK's rotations,
    /// rad/s), the flange position's distance from the start (m), and the
    /// angle between the FK's rotation axis and the torque's.
    angle: Vec<f64>,
    speed: Vec<f64>,
    drift: f64,
    axis_error: f64,
    /// Ticks after the kernel left Active, their measured speeds.
    after: Vec<f64>,
    fault: Option<Reason>,
    /// The commanded yaw x[3] moved by at most this.
    yaw_moved: f64,
    /// ‖ω_c‖ of the orientation stage after the kernel left Active.
    after_cmd: Vec<f64>,
}

/// Run an arm in 6-D mode from `start`: reach Active, then apply the world
/// torque `torque(t)` (N·m, world frame, t from the first pushed tick) at
/// the flange — through the sensor frame, Rᵀ τ with R the independent FK's
/// flange rotation of the joints the kernel reads — for `n` ticks or until
/// the kernel leaves Active, then `after` ticks more.
fn run_6d<const N: usize>(
    dls: Dls<N>,
    rows: &[(f64, f64, f64)],
    start: [f64; N],
    cfg: KernelConfig,
    torque: impl Fn(f64) -> Vector3<f64>,
    n: usize,
    after: usize,
) -> Run6 {
    let arm = ArmKinematics::new(dls, ArmGains::default(), start).unwrap();
    let mut k: Kernel<ArmKinematics<N>, N> = Kernel::new(cfg, arm).unwrap();
    let mut h = MockHal {
        joints: IdealJoints::at(&start),
        sensor: ConstantSensor::new(Wrench::from_array(BIAS)),
        ..MockHal::default()
    };
    let limits = *dls.chain().limits();
    for _ in 0..200 {
        k.tick(&mut h);
        if k.state() == KernelState::Active {
            break;
        }
    }
    assert_eq!(k.state(), KernelState::Active, "{:?}", k.last_transition());
    let t0 = classic_fk(rows, &start);
    let (r0, p0) = (
        rotation(&t0),
        Vector3::new(t0[(0, 3)], t0[(1, 3)], t0[(2, 3)]),
    );
    let yaw0 = k.command().0[3];
    let mut run = Run6::default();
    let mut r_prev = r0;
    for i in 0..n + after {
        let r = rotation(&classic_fk(rows, &joints_of(&h)));
        let tau = if run.fault.is_none() {
            torque(i as f64 * 1e-3)
        } else {
            Vector3::zeros()
        };
        let t_s = r.transpose() * tau;
        let mut wrench = BIAS;
        for j in 0..3 {
            wrench[3 + j] += t_s[j];
        }
        h.sensor.wrench = Wrench::from_array(wrench);
        k.tick(&mut h);
        let q = joints_of(&h);
        for (j, (qj, l)) in q.iter().zip(limits.iter()).enumerate() {
            assert!(qj.is_finite(), "tick {i} joint {j}");
            assert!(
                *qj >= l.position_min && *qj <= l.position_max,
                "tick {i} joint {j}: {qj}"
            );
        }
        let t = classic_fk(rows, &q);
        let r = rotation(&t);
        let speed = angle_between(&r_prev, &r) / 1e-3;
        r_prev = r;
        run.yaw_moved = run.yaw_moved.max((k.command().0[3] - yaw0).abs());
        if run.fault.is_none() && k.state() == KernelState::Active && i < n {
            let rel = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                r * r0.transpose(),
            ));
            run.angle.push(rel.angle());
            run.speed.push(speed);
            if let Some(axis) = rel.axis() {
                if rel.angle() > 1e-3 && tau.norm() > 0.0 {
                    let e = axis.into_inner().cross(&tau.normalize()).norm();
                    run.axis_error = run.axis_error.max(e);
                }
            }
            let p = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
            run.drift = run.drift.max((p - p0).norm());
        } else {
            if run.fault.is_none() {
                run.fault = Some(k.fault_reason());
            }
            run.after.push(speed);
            run.after_cmd
                .push(k.orientation().unwrap().angular_velocity().norm());
        }
    }
    run
}

/// θ(t) = (τ/D)(t − (M/D)(1 − e^{−tD/M})): the rotation angle of
/// M ω̇ + D ω = τ from rest (isotropic gains, K = 0, a constant world
/// torque: the rotation stays about the torque's axis).
fn closed_form(tau: f64, t: f64) -> f64 {
    let (m, d) = (0.5, 2.0);
    tau / d * (t - m / d * (1.0 - (-t * d / m).exp()))
}

/// The largest |θ_measured(t) − θ(t)| − 2e-5 rad over the run, in units
/// of the tick's rotation ω(t)·h (ω(t) = (τ/D)(1 − e^{−tD/M})), t = (i + 1) h
/// after the i-th pushed tick.
fn closed_form_error(angle: &[f64], tau: f64) -> f64 {
    let mut worst: f64 = f64::NEG_INFINITY;
    for (i, a) in angle.iter().enumerate() {
        let t = (i + 1) as f64 * 1e-3;
        let omega = tau / 2.0 * (1.0 - (-t * 4.0).exp());
        worst = worst.max(((a - closed_form(tau, t)).abs() - 2e-5) / (omega * 1e-3));
    }
    worst
}

fn iiwa_dls() -> Dls<7> {
    Dls::new(arms::iiwa14_r820().unwrap(), arms::IIWA14_DLS).unwrap()
}
fn ur5e_dls() -> Dls<6> {
    Dls::new(arms::ur5e().unwrap(), arms::UR5E_DLS).unwrap()
}
/// The runs' start postures (tool pointing down), as in the 4-axis runs.
fn iiwa_start() -> [f64; 7] {
    [0.1, deg(40.0), 0.0, deg(-80.0), 0.0, deg(60.0), 0.2]
}
fn ur5e_start() -> [f64; 6] {
    [0.2, deg(-100.0), deg(80.0), deg(-70.0), deg(-90.0), 0.1]
}

/// (a), (d): a constant world torque about a horizontal axis, well inside
/// the limits: the measured flange turns about that axis (to 1e-4 rad)
/// by the closed form, to within ½ ω(t)·h + 2e-5 rad — the stage holds
/// each tick's end velocity ω(t) over the tick (a rectangle rule, ½ ω h
/// ahead of the integral; the 499 Hz low-pass gives back a twentieth of a
/// tick), 2e-5 rad for the arm's regulation. Measured: 0.41 ω h. The
/// flange origin holds (the 4-axis chain sees no force) to 1e-5 m.
fn closed_form_case<const N: usize>(
    dls: Dls<N>,
    rows: &[(f64, f64, f64)],
    start: [f64; N],
    axis: Vector3<f64>,
) -> f64 {
    let tau = 0.8;
    let run = run_6d(dls, rows, start, config_6d(WIDE), |_| axis * tau, 1500, 0);
    assert_eq!(run.fault, None, "{:?}", run.fault);
    assert_eq!(run.angle.len(), 1500);
    let worst = closed_form_error(&run.angle, tau);
    let end = closed_form(tau, 1.5);
    println!(
        "closed form: worst {worst:.3} ω(t)h + 2e-5 rad (end {end:.3} rad); drift {:.3e} m; axis {:.3e}",
        run.drift, run.axis_error
    );
    assert!(end > 0.3, "it turned: {end}");
    assert!(worst < 0.5, "{worst}");
    assert!(run.drift < 1e-5, "{}", run.drift);
    assert!(run.axis_error < 1e-4, "{}", run.axis_error);
    worst
}

#[test]
fn iiwa_6d_turns_by_the_closed_form_under_a_world_torque() {
    closed_form_case(iiwa_dls(), &IIWA_CLASSIC, iiwa_start(), Vector3::x());
}

#[test]
fn ur5e_6d_turns_by_the_closed_form_under_a_world_torque() {
    closed_form_case(ur5e_dls(), &UR5E_CLASSIC, ur5e_start(), Vector3::y());
}

/// In 6-D mode a torque about world z turns the flange about z by the
/// closed form, and the 4-axis chain's yaw x[3] does not move (its human
/// torque is zeroed).
#[test]
fn iiwa_6d_yaw_is_the_orientation_stage_s() {
    let tau = 0.8;
    let run = run_6d(
        iiwa_dls(),
        &IIWA_CLASSIC,
        iiwa_start(),
        config_6d(WIDE),
        |_| Vector3::z() * tau,
        1000,
        0,
    );
    assert_eq!(run.fault, None);
    let worst = closed_form_error(&run.angle, tau);
    assert!(worst < 0.5, "{worst}");
    assert!(run.axis_error < 1e-4, "{}", run.axis_error);
    assert_eq!(run.yaw_moved, 0.0);
}

/// (b), (d): a torque whose admittance speed τ/D = 1.5 rad/s is above the
/// 1 rad/s limit: the measured flange's angular speed never exceeds it by
/// more than 1e-3 rad/s (the arm's regulation), and it reaches it.
fn speed_limit_case<const N: usize>(
    dls: Dls<N>,
    rows: &[(f64, f64, f64)],
    start: [f64; N],
    axis: Vector3<f64>,
) -> f64 {
    let limits = AngularLimits::default();
    assert_eq!(limits.max_velocity, 1.0);
    let run = run_6d(dls, rows, start, config_6d(limits), |_| axis * 3.0, 1500, 0);
    assert_eq!(run.fault, None, "{:?}", run.fault);
    let top = run.speed.iter().cloned().fold(0.0, f64::max);
    println!("speed limit: top {top:.6} rad/s");
    assert!(top <= 1.0 + 1e-3, "{top}");
    assert!(top > 0.999, "{top}");
    top
}

#[test]
fn iiwa_6d_keeps_the_angular_speed_limit() {
    speed_limit_case(
        iiwa_dls(),
        &IIWA_CLASSIC,
        iiwa_start(),
        Vector3::new(1.0, 1.0, 0.0).normalize(),
    );
}

#[test]
fn ur5e_6d_keeps_the_angular_speed_limit() {
    speed_limit_case(
        ur5e_dls(),
        &UR5E_CLASSIC,
        ur5e_start(),
        Vector3::new(0.0, -1.0, 0.0),
    );
}

/// (c), (d): a torque ramping from 0 to 20 N·m over 2 s about a horizontal
/// axis: at the 15 N·m trip (τ_z = 0, so the translational torque limit
/// does not see it) the kernel stops with `force-limit`, turning near the
/// speed limit; the joints stay finite and within their limits (checked
/// every tick), the commanded ω brakes to 0 within the angular limits, and
/// the measured flange comes to rest.
fn trip_case<const N: usize>(
    dls: Dls<N>,
    rows: &[(f64, f64, f64)],
    start: [f64; N],
    axis: Vector3<f64>,
) {
    let cfg = config_6d(AngularLimits::default());
    let run = run_6d(dls, rows, start, cfg, |t| axis * (10.0 * t), 3000, 1000);
    assert_eq!(run.fault, Some(Reason::ForceLimit));
    let t_trip = run.angle.len() as f64 * 1e-3;
    assert!((t_trip - 1.5).abs() < 0.01, "tripped at {t_trip} s");
    let before = *run.speed.last().unwrap();
    assert!(before > 0.9, "turning when it tripped: {before}");
    // Braking: α ≤ 4 rad/s² and jerk ≤ 80 rad/s³ from 1 rad/s: at rest
    // within 1/4 + 4/80 s; the measured speed never rises.
    // The commanded ω: braked within α_max (‖ω‖ changes by at most
    // α_max h a tick, never above its speed at the trip), exactly at rest
    // within 0.4 s and from then on. (The jerk-limited approach to zero
    // overshoots it: ‖ω‖ comes back up to 2.0e-3 rad/s, then settles.)
    let mut prev = before;
    for (i, w) in run.after_cmd.iter().enumerate() {
        assert!(*w <= before, "tick {i}: {w}");
        assert!(
            (prev - w).abs() <= 4.0 * 1e-3 * (1.0 + 1e-9),
            "tick {i}: {prev} → {w}"
        );
        prev = *w;
    }
    let stopped = run.after_cmd.iter().rposition(|w| *w != 0.0).unwrap() + 1;
    let turn = run
        .after_cmd
        .windows(2)
        .position(|w| w[1] > w[0])
        .unwrap_or(stopped);
    let reversal = run.after_cmd[turn..].iter().cloned().fold(0.0, f64::max);
    assert!(reversal < 5e-3, "{reversal}");
    assert!(stopped < 400, "{stopped}");
    // The measured flange follows it to rest (the arm's regulation,
    // 50 ms time constant, settles the rest).
    let settle = 600;
    let rest = run.after[settle..].iter().cloned().fold(0.0, f64::max);
    println!("trip: before {before}, stopped after {stopped} ticks (reversal {reversal:.2e}), measured speed from {settle} ticks {rest:.3e}");
    assert!(rest < 1e-6, "{rest}");
    let top = run.after.iter().cloned().fold(0.0, f64::max);
    assert!(top <= before + 1e-3, "{top} vs {before}");
    for w in run.after.windows(2) {
        assert!((w[1] - w[0]) / 1e-3 <= 4.0 * 1.01 + 0.5, "{w:?}");
    }
}

#[test]
fn iiwa_6d_trips_on_torque_and_brakes() {
    trip_case(iiwa_dls(), &IIWA_CLASSIC, iiwa_start(), Vector3::x());
}

#[test]
fn ur5e_6d_trips_on_torque_and_brakes() {
    trip_case(
        ur5e_dls(),
        &UR5E_CLASSIC,
        ur5e_start(),
        Vector3::new(1.0, -1.0, 0.0).normalize(),
    );
}

/// (e), (f): configuration errors name the field; the gantry refuses the
/// orientation stage.
#[test]
fn orientation_config_errors_name_the_field() {
    let arm = || ArmKinematics::new(ur5e_dls(), ArmGains::default(), ur5e_start()).unwrap();
    let mut cfg = config_6d(AngularLimits::default());
    cfg.orientation.admittance.axes[1].mass = -1.0;
    let e = Kernel::new(cfg, arm()).err().unwrap();
    assert_eq!(e.field, "orientation.admittance.mass[y]");
    let mut cfg = config_6d(AngularLimits::default());
    cfg.orientation.limits.max_velocity = 0.0;
    assert_eq!(
        Kernel::new(cfg, arm()).err().unwrap().field,
        "orientation.limits.max_velocity"
    );
    let mut cfg = config_6d(AngularLimits::default());
    cfg.orientation.limits.trip_torque = 5.0;
    assert_eq!(
        Kernel::new(cfg, arm()).err().unwrap().field,
        "orientation.limits.trip_torque"
    );
    // Validated also when not enabled.
    let mut cfg = config();
    cfg.orientation.admittance.axes[2].stiffness = f64::NAN;
    assert_eq!(
        Kernel::new(cfg, arm()).err().unwrap().field,
        "orientation.admittance.stiffness[z]"
    );
    assert!(Kernel::new(config_6d(AngularLimits::default()), arm()).is_ok());

    use tandem_kernel::kinematics::{Gantry, GantryConfig};
    let gantry = Gantry::new(GantryConfig::default()).unwrap();
    let mut cfg = KernelConfig::default();
    cfg.orientation.enabled = true;
    let e = Kernel::new(cfg, gantry).err().unwrap();
    assert_eq!(e.field, "orientation.enabled");
    assert!(Kernel::new(KernelConfig::default(), gantry).is_ok());
}

/// With stiffness (isotropic M = 0.5, D = 2, K = 4: ζ = 0.707) a constant
/// world torque about a horizontal axis turns the flange to θ_∞ = τ/K from
/// where it was at the enable (the rest orientation), along the
/// underdamped closed form θ(t) = θ_∞ (1 − e^{−ζω_n t}(cos ω_d t +
/// ζ/√(1−ζ²) sin ω_d t)), to within 2e-4 rad (the rectangle rule's half
/// tick, now fed back through K; measured 9.7e-5 rad) and to 1e-5 rad at
/// the end of 8 s (measured 2.7e-8 rad).
#[test]
fn iiwa_6d_stiffness_pulls_back_to_the_enable_orientation() {
    use tandem_kernel::admittance::{AxisAdmittance, Damping};
    let (m, d, kk, tau) = (0.5, 2.0, 4.0, 0.8);
    let mut cfg = config_6d(WIDE);
    cfg.orientation.admittance.axes = [AxisAdmittance {
        mass: m,
        damping: Damping::Coefficient(d),
        stiffness: kk,
    }; 3];
    let run = run_6d(
        iiwa_dls(),
        &IIWA_CLASSIC,
        iiwa_start(),
        cfg,
        |_| Vector3::x() * tau,
        8000,
        0,
    );
    assert_eq!(run.fault, None);
    let (wn, zeta) = ((kk / m).sqrt(), d / (2.0 * (kk * m).sqrt()));
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    let theta = |t: f64| {
        tau / kk
            * (1.0
                - (-zeta * wn * t).exp()
                    * ((wd * t).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * t).sin()))
    };
    let worst = run
        .angle
        .iter()
        .enumerate()
        .map(|(i, a)| (a - theta((i + 1) as f64 * 1e-3)).abs())
        .fold(0.0, f64::max);
    let end = (run.angle.last().unwrap() - tau / kk).abs();
    println!(
        "stiffness: worst {worst:.3e} rad, end {end:.3e} rad, drift {:.3e} m",
        run.drift
    );
    assert!(worst < 2e-4, "{worst}");
    assert!(end < 1e-5, "{end}");
    assert!(run.axis_error < 1e-4, "{}", run.axis_error);
}

/// An operator hold while turning: the commanded ω
/// brakes to exactly 0 within the limits although the torque is still
/// applied; the torque is still checked in Hold: above the trip it is a
/// protective stop with `force-limit`.
#[test]
fn iiwa_6d_holds_and_still_trips_in_hold() {
    use tandem_hal::msg::OperatorCode;
    let arm = ArmKinematics::new(iiwa_dls(), ArmGains::default(), iiwa_start()).unwrap();
    let mut k: Kernel<ArmKinematics<7>, 7> =
        Kernel::new(config_6d(AngularLimits::default()), arm).unwrap();
    let mut h = MockHal {
        joints: IdealJoints::at(&iiwa_start()),
        sensor: ConstantSensor::new(Wrench::from_array(BIAS)),
        ..MockHal::default()
    };
    let push = |k: &mut Kernel<ArmKinematics<7>, 7>, h: &mut MockHal, tau: Vector3<f64>| {
        let r = rotation(&classic_fk(&IIWA_CLASSIC, &joints_of(h)));
        let t_s = r.transpose() * tau;
        let mut wrench = BIAS;
        for j in 0..3 {
            wrench[3 + j] += t_s[j];
        }
        h.sensor.wrench = Wrench::from_array(wrench);
        k.tick(h);
    };
    for _ in 0..200 {
        push(&mut k, &mut h, Vector3::zeros());
    }
    assert_eq!(k.state(), KernelState::Active);
    let tau = Vector3::x() * 3.0;
    for _ in 0..1000 {
        push(&mut k, &mut h, tau);
    }
    // (0.82 rad/s after 1 s: the limiter's jerk-limited approach to a
    // demand one admittance step ahead, see design §14)
    let w0 = k.orientation().unwrap().angular_velocity().norm();
    assert!(w0 > 0.5, "{w0}");
    assert!(k.operator(OperatorCode::Hold, None));
    let mut prev = w0;
    let mut stopped = None;
    for i in 0..1000 {
        push(&mut k, &mut h, tau);
        assert_eq!(k.state(), KernelState::Hold);
        let w = k.orientation().unwrap().angular_velocity().norm();
        // (α ramps down at the jerk limit first: ω may still grow a little)
        assert!(
            (prev - w).abs() <= 4e-3 * (1.0 + 1e-9) && w <= 1.0,
            "{i}: {prev} → {w}"
        );
        if w == 0.0 && stopped.is_none() {
            stopped = Some(i);
        }
        prev = w;
    }
    assert!(stopped.unwrap() < 400, "{stopped:?}");
    assert_eq!(prev, 0.0);
    // The flange stands still under the torque (the iiwa's elbow may
    // still move in its null space).
    let before = rotation(&classic_fk(&IIWA_CLASSIC, &joints_of(&h)));
    for _ in 0..100 {
        push(&mut k, &mut h, tau);
    }
    let after = rotation(&classic_fk(&IIWA_CLASSIC, &joints_of(&h)));
    let moved = angle_between(&before, &after);
    assert!(moved < 1e-8, "{moved}");
    push(&mut k, &mut h, Vector3::x() * 16.0);
    assert_eq!(k.state(), KernelState::Fault);
    assert_eq!(k.fault_reason(), Reason::ForceLimit);
}

/// The torque trip also acts before Active (here in Ready, tared, not
/// enabled): 16 N·m about a horizontal axis is a protective stop with
/// `force-limit`; 14 N·m is not.
#[test]
fn ur5e_6d_trips_in_ready() {
    let run = |tau: f64| {
        let arm = ArmKinematics::new(ur5e_dls(), ArmGains::default(), ur5e_start()).unwrap();
        let mut cfg = config_6d(AngularLimits::default());
        cfg.auto_enable = false;
        let mut k: Kernel<ArmKinematics<6>, 6> = Kernel::new(cfg, arm).unwrap();
        let mut h = MockHal {
            joints: IdealJoints::at(&ur5e_start()),
            sensor: ConstantSensor::new(Wrench::from_array(BIAS)),
            ..MockHal::default()
        };
        for _ in 0..50 {
            k.tick(&mut h);
        }
        assert_eq!(k.state(), KernelState::Ready);
        let r = rotation(&classic_fk(&UR5E_CLASSIC, &ur5e_start()));
        let t_s = r.transpose() * Vector3::y() * tau;
        let mut wrench = BIAS;
        for j in 0..3 {
            wrench[3 + j] += t_s[j];
        }
        h.sensor.wrench = Wrench::from_array(wrench);
        for _ in 0..20 {
            k.tick(&mut h);
        }
        (k.state(), k.fault_reason())
    };
    assert_eq!(run(16.0), (KernelState::Fault, Reason::ForceLimit));
    assert_eq!(run(14.0), (KernelState::Ready, Reason::None));
}

/// The trust gate scales the rotation as it scales the translation: with
/// `trust_gating` the kernel holds while the gate is closed (no turn under
/// the torque), and once a partner's vision opens it, the follower gain
/// g_f of each tick (telemetry `follow_gain`) bounds the commanded turn:
/// from rest, ‖ω_c,k+1‖ ≤ g_f,k (‖ω_c,k‖ + ‖τ‖ h / M) — the admittance's
/// one step from ω_c under τ, scaled — while g_f ramps from 0 to 1.
#[test]
fn iiwa_6d_rotation_is_gated_by_trust() {
    use tandem_hal::msg::{HostMessage, VisionSummary};
    let mut cfg = config_6d(WIDE);
    cfg.trust_gating = true;
    let arm = ArmKinematics::new(iiwa_dls(), ArmGains::default(), iiwa_start()).unwrap();
    let mut k: Kernel<ArmKinematics<7>, 7> = Kernel::new(cfg, arm).unwrap();
    let mut h = MockHal {
        joints: IdealJoints::at(&iiwa_start()),
        sensor: ConstantSensor::new(Wrench::from_array(BIAS)),
        ..MockHal::default()
    };
    let push = |k: &mut Kernel<ArmKinematics<7>, 7>, h: &mut MockHal| {
        // no torque until tared (the tare would take it for the bias)
        let tau = match k.state() {
            KernelState::Active | KernelState::Hold => Vector3::x() * 0.8,
            _ => Vector3::zeros(),
        };
        let r = rotation(&classic_fk(&IIWA_CLASSIC, &joints_of(h)));
        let t_s = r.transpose() * tau;
        let mut wrench = BIAS;
        for j in 0..3 {
            wrench[3 + j] += t_s[j];
        }
        h.sensor.wrench = Wrench::from_array(wrench);
        k.tick(h);
    };
    for _ in 0..100 {
        push(&mut k, &mut h);
    }
    assert_eq!(k.state(), KernelState::Hold, "the gate is closed");
    assert_eq!(k.last_transition().reason, Reason::GateClosed);
    assert_eq!(k.orientation().unwrap().angular_velocity().norm(), 0.0);
    let mut bounded = 0;
    let mut partial = 0;
    let mut prev = 0.0;
    let mut opened = false;
    for frame in 0..40u32 {
        let v = VisionSummary {
            stamp: h.clock.current(),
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
            push(&mut k, &mut h);
            let w = k.orientation().unwrap().angular_velocity().norm();
            if k.state() == KernelState::Active {
                opened = true;
                let g = k.telemetry().follow_gain;
                assert!(
                    w <= g * (prev + 0.8 * 1e-3 / 0.5) * (1.0 + 1e-9) + 1e-15,
                    "ω {w} > g {g} × ({prev} + τh/M)"
                );
                bounded += 1;
                if g > 0.0 && g < 0.5 && w > 0.0 {
                    partial += 1;
                }
            } else if !opened {
                assert_eq!(w, 0.0, "no turn while held");
            }
            prev = w;
        }
    }
    assert!(opened, "the gate opened");
    assert!(bounded > 100 && partial > 5, "{bounded} {partial}");
    assert!(prev > 0.1, "and it turns once g_f = 1: {prev}");
}
