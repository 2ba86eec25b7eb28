//! The kernel driving a serial arm through its `Kinematics` trait (design
//! §13): `Kernel<ArmKinematics<7>, 7>` (iiwa 14 R820) and
//! `Kernel<ArmKinematics<6>, 6>` (UR5e) on the HAL mock with ideal joints
//! reach Active and follow a constant push (admittance). Every tick, an
//! independent forward kinematics of the commanded joints (the published
//! classic DH tables, evaluated here with nalgebra's homogeneous matrices,
//! not the kernel's modified-DH sweep) tracks the kernel's commanded task
//! position and heading, the flange tilt stays at the reference, and the
//! joints stay finite and within their limits.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use core::f64::consts::{FRAC_PI_2, PI};
use nalgebra::{Matrix3, Matrix4, Rotation3, UnitQuaternion, Vector3};
use tandem_hal::mock::{ConstantSensor, IdealJoints, MockHal};
use tandem_hal::msg::KernelState;
use tandem_hal::Wrench;
use tandem_kernel::kinematics::{arms, ArmGains, ArmKinematics, Conditioning, Dls, Kinematics};
use tandem_kernel::{Kernel, KernelConfig, Reason};

/// Classic DH rows (d, a, α) as published (see `kinematics::arms`).
const IIWA_CLASSIC: [(f64, f64, f64); 7] = [
    (0.36, 0.0, -FRAC_PI_2),
    (0.0, 0.0, FRAC_PI_2),
    (0.42, 0.0, FRAC_PI_2),
    (0.0, 0.0, -FRAC_PI_2),
    (0.40, 0.0, -FRAC_PI_2),
    (0.0, 0.0, FRAC_PI_2),
    (0.126, 0.0, 0.0),
];
const UR5E_CLASSIC: [(f64, f64, f64); 6] = [
    (0.1625, 0.0, FRAC_PI_2),
    (0.0, -0.425, 0.0),
    (0.0, -0.3922, 0.0),
    (0.1333, 0.0, FRAC_PI_2),
    (0.0997, 0.0, -FRAC_PI_2),
    (0.0996, 0.0, 0.0),
];

/// Tᵢ = Rz(θᵢ) Tz(dᵢ) Tx(aᵢ) Rx(αᵢ), multiplied out.
fn classic_fk(rows: &[(f64, f64, f64)], q: &[f64]) -> Matrix4<f64> {
    let mut t = Matrix4::identity();
    for (&(d, a, alpha), &th) in rows.iter().zip(q.iter()) {
        let (ct, st) = (th.cos(), th.sin());
        let (ca, sa) = (alpha.cos(), alpha.sin());
        #[rustfmt::skip]
        let ti = Matrix4::new(
            ct, -st * ca, st * sa, a * ct,
            st, ct * ca, -ct * sa, a * st,
            0.0, sa, ca, d,
            0.0, 0.0, 0.0, 1.0,
        );
        t *= ti;
    }
    t
}

fn rotation(t: &Matrix4<f64>) -> Matrix3<f64> {
    t.fixed_view::<3, 3>(0, 0).into_owned()
}

/// The angle of the rotation Aᵀ B (rad), from its quaternion.
fn angle_between(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let r = Rotation3::from_matrix_unchecked(a.transpose() * b);
    UnitQuaternion::from_rotation_matrix(&r).angle()
}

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
/// with `push` (force N, torque about z N·m) for `n` ticks, checking every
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
