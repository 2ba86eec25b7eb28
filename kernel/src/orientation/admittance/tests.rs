use super::*;
use crate::admittance::Damping;
use crate::orientation::Quaternion;
use proptest::prelude::*;

const H: f64 = 1e-3;

fn axis(m: f64, d: f64, k: f64) -> AxisAdmittance {
    AxisAdmittance {
        mass: m,
        damping: Damping::Coefficient(d),
        stiffness: k,
    }
}

fn model(axes: [AxisAdmittance; 3], h: f64) -> RotationalAdmittance {
    RotationalAdmittance::new(&RotationalAdmittanceConfig { axes }, h).unwrap()
}

/// Closed-form step response of M θ̈ + D θ̇ + K θ = τ from rest
/// (K = 0 or underdamped; the tests use only those).
fn step_response(m: f64, d: f64, k: f64, tau: f64, t: f64) -> (f64, f64) {
    if k == 0.0 {
        let a = d / m;
        let x = tau / d * (t - (1.0 - (-a * t).exp()) / a);
        let v = tau / d * (1.0 - (-a * t).exp());
        return (x, v);
    }
    let wn = (k / m).sqrt();
    let z = d / (2.0 * (m * k).sqrt());
    assert!(z < 1.0);
    let xs = tau / k;
    let wd = wn * (1.0 - z * z).sqrt();
    let e = (-z * wn * t).exp();
    let x = xs * (1.0 - e * ((wd * t).cos() + z * wn / wd * (wd * t).sin()));
    let v = xs * e * (wn * wn / wd) * (wd * t).sin();
    (x, v)
}

fn q_of(phi: Vec3) -> Orientation {
    exp(&phi).unwrap()
}

#[test]
fn single_body_axis_reduces_to_the_scalar_admittance() {
    // Unequal gains on the three axes, stiffness on two; a torque about one
    // body axis at a time, from a tilted rest orientation. The motion stays
    // about that axis and equals the scalar closed form.
    let axes = [
        axis(0.5, 0.4, 30.0),
        axis(2.0, 1.0, 0.0),
        axis(0.8, 2.0, 12.0),
    ];
    let rest = q_of(Vec3::new(0.3, -1.1, 0.5));
    for (i, tau) in [(0usize, 9.0), (1, -1.5), (2, 4.0)] {
        let mut a = model(axes, H);
        a.set_rest(rest).unwrap();
        a.set_state(rest, Vec3::zeros()).unwrap();
        let mut t_vec = Vec3::zeros();
        t_vec[i] = tau;
        let ax = axes[i];
        let Damping::Coefficient(d) = ax.damping else {
            unreachable!()
        };
        let mut worst: f64 = 0.0;
        for n in 1..=2000 {
            let st = a.step(&t_vec).state;
            let t = n as f64 * H;
            let (x, v) = step_response(ax.mass, d, ax.stiffness, tau, t);
            // The angle from the orientation itself, about the body axis.
            let mut want = Vec3::zeros();
            want[i] = x;
            let q_want = rest * q_of(want);
            worst = worst.max(st.orientation.angle_to(&q_want));
            assert!((st.angular_velocity[i] - v).abs() < 1e-12 * v.abs().max(1.0));
            for j in 0..3 {
                if j != i {
                    // Rounding only: θ's off-axis parts are those of the
                    // log of a rounded product (they reach about 1e-14 rad/s here; bound 1e-12).
                    assert!(
                        st.angular_velocity[j].abs() < 1e-12,
                        "{:?}",
                        st.angular_velocity
                    );
                }
            }
            if ax.stiffness > 0.0 {
                assert!((st.error[i] - x).abs() < 1e-12, "axis {i} n={n}");
            }
        }
        assert!(worst < 1e-12, "axis {i}: {worst}");
    }
}

#[test]
fn isotropic_gains_about_any_axis_are_exact() {
    // Equal M, D, K on all axes and τ along a generic axis u: θ, ω, τ stay
    // parallel, J_r⁻¹(θ) ω = ω, and the scheme is the scalar closed form.
    let (m, d, k) = (0.6, 1.2, 20.0);
    let u = Vec3::new(2.0, -1.0, 2.0) / 3.0;
    let tau = 25.0; // θ_∞ = 1.25 rad, overshoot below π
    let mut a = model([axis(m, d, k); 3], H);
    let rest = q_of(Vec3::new(-0.4, 0.2, 0.9));
    a.set_rest(rest).unwrap();
    a.set_state(rest, Vec3::zeros()).unwrap();
    for n in 1..=3000 {
        let st = a.step(&(u * tau)).state;
        let (x, v) = step_response(m, d, k, tau, n as f64 * H);
        assert!((st.error - u * x).norm() < 1e-11, "n={n} {:?}", st.error);
        assert!((st.angular_velocity - u * v).norm() < 1e-11);
    }
}

#[test]
fn mass_damper_with_torque_along_omega_and_equal_rates_is_exact() {
    // K = 0, D/M equal on all axes (different M), ω₀ ∥ τ/D: ω keeps its
    // direction; the angle is the closed form.
    let axes = [
        axis(1.0, 2.0, 0.0),
        axis(0.5, 1.0, 0.0),
        axis(2.0, 4.0, 0.0),
    ];
    let u = Vec3::new(1.0, 2.0, 2.0) / 3.0;
    let s = 1.5; // ω_∞ = s u
    let tau = Vec3::new(2.0 * u.x, 1.0 * u.y, 4.0 * u.z) * s;
    let w0 = 0.4;
    let mut a = model(axes, H);
    let q0 = q_of(Vec3::new(0.1, 0.2, 0.3));
    a.set_state(q0, u * w0).unwrap();
    let rate = 2.0;
    for n in 1..=1500 {
        let st = a.step(&tau).state;
        let t = n as f64 * H;
        let w = s + (w0 - s) * (-rate * t).exp();
        let angle = s * t + (w0 - s) * (1.0 - (-rate * t).exp()) / rate;
        assert!((st.angular_velocity - u * w).norm() < 1e-13);
        let want = q0 * q_of(u * angle);
        assert!(st.orientation.angle_to(&want) < 1e-12, "n={n}");
    }
}

#[test]
fn mass_damper_angular_velocity_is_exact_for_any_motion() {
    // K = 0: ω_i(t) = ω_∞,i + (ω₀,i − ω_∞,i) e^{−t D_i/M_i}, whatever the
    // orientation does.
    let axes = [
        axis(0.5, 2.0, 0.0),
        axis(1.0, 0.5, 0.0),
        axis(2.0, 6.0, 0.0),
    ];
    let tau = Vec3::new(1.0, -2.0, 0.5);
    let w0 = Vec3::new(-3.0, 1.0, 2.0);
    let mut a = model(axes, H);
    a.set_state(q_of(Vec3::new(1.0, 0.0, -1.0)), w0).unwrap();
    for n in 1..=2000 {
        let st = a.step(&tau).state;
        let t = n as f64 * H;
        for i in 0..3 {
            let Damping::Coefficient(d) = axes[i].damping else {
                unreachable!()
            };
            let r = d / axes[i].mass;
            let inf = tau[i] / d;
            let w = inf + (w0[i] - inf) * (-r * t).exp();
            assert!((st.angular_velocity[i] - w).abs() < 1e-13, "i={i} n={n}");
            let acc = -r * (w0[i] - inf) * (-r * t).exp();
            assert!((st.angular_acceleration[i] - acc).abs() < 1e-11);
        }
    }
}

#[test]
fn static_equilibrium_is_kept() {
    let axes = [
        axis(0.5, 1.0, 8.0),
        axis(1.0, 2.0, 3.0),
        axis(0.3, 0.2, 5.0),
    ];
    let theta = Vec3::new(0.5, -0.7, 1.1);
    let tau = Vec3::new(8.0 * theta.x, 3.0 * theta.y, 5.0 * theta.z);
    let mut a = model(axes, H);
    let rest = q_of(Vec3::new(0.0, 0.4, 0.0));
    a.set_rest(rest).unwrap();
    a.set_state(rest * q_of(theta), Vec3::zeros()).unwrap();
    for _ in 0..5000 {
        let st = a.step(&tau).state;
        // Rounding only (it accumulates to about 5e-14 rad here).
        assert!((st.error - theta).norm() < 1e-12, "{:?}", st);
        assert!(st.angular_velocity.norm() < 1e-12, "{:?}", st);
    }
}

/// The continuous model's state derivative, for the dense reference solve:
/// q̇ = ½ q ⊗ (0, ω), ω̇ = (τ − Dω − Kθ)/M with θ = log(q_rest⁻¹ q) taken
/// from nalgebra (an independent log).
fn rhs(
    axes: &[AxisModel; 3],
    rest: &Orientation,
    tau: &Vec3,
    q: &Quaternion<f64>,
    w: &Vec3,
) -> (Quaternion<f64>, Vec3) {
    let qn = Orientation::new_normalize(*q);
    let theta = (rest.inverse() * qn).scaled_axis();
    let dq = q * Quaternion::from_imag(*w) * 0.5;
    let dw = Vec3::from_fn(|i, _| {
        (tau[i] - axes[i].damping * w[i] - axes[i].stiffness * theta[i]) / axes[i].mass
    });
    (dq, dw)
}

/// RK4 with step `dt` from `(q0, w0)` over `t`, sampled every `every` steps.
fn reference(
    axes: &[AxisModel; 3],
    rest: &Orientation,
    tau: &Vec3,
    q0: &Orientation,
    w0: &Vec3,
    dt: f64,
    steps: usize,
) -> (Orientation, Vec3) {
    let mut q = q0.into_inner();
    let mut w = *w0;
    for _ in 0..steps {
        let (k1q, k1w) = rhs(axes, rest, tau, &q, &w);
        let (k2q, k2w) = rhs(
            axes,
            rest,
            tau,
            &(q + k1q * (dt / 2.0)),
            &(w + k1w * (dt / 2.0)),
        );
        let (k3q, k3w) = rhs(
            axes,
            rest,
            tau,
            &(q + k2q * (dt / 2.0)),
            &(w + k2w * (dt / 2.0)),
        );
        let (k4q, k4w) = rhs(axes, rest, tau, &(q + k3q * dt), &(w + k3w * dt));
        q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (dt / 6.0);
        w += (k1w + k2w * 2.0 + k3w * 2.0 + k4w) * (dt / 6.0);
    }
    (Orientation::new_normalize(q), w)
}

/// Errors (orientation angle, ‖Δω‖) after `t_end` against the dense
/// reference, for each tick length in `hs`.
fn errors_vs_reference(
    axes: [AxisAdmittance; 3],
    hs: &[f64],
    t_end: f64,
    without_drift: bool,
) -> [(f64, f64); 4] {
    let rest = q_of(Vec3::new(0.2, 0.5, -0.3));
    let q0 = rest * q_of(Vec3::new(0.6, -0.4, 0.3));
    let w0 = Vec3::new(2.0, -1.5, 3.0);
    let tau = Vec3::new(0.7, 1.3, -0.9);
    let dense = 1e-6;
    let m = model(axes, hs[0]);
    let (q_ref, w_ref) = reference(
        &m.axes(),
        &rest,
        &tau,
        &q0,
        &w0,
        dense,
        (t_end / dense).round() as usize,
    );
    let mut out = [(0.0, 0.0); 4];
    for (o, &h) in out.iter_mut().zip(hs) {
        let mut a = model(axes, h);
        a.without_drift = without_drift;
        a.set_rest(rest).unwrap();
        a.set_state(q0, w0).unwrap();
        let n = (t_end / h).round() as usize;
        let mut st = *a.state();
        for _ in 0..n {
            st = a.step(&tau).state;
        }
        let dq = error(&q_ref, &st.orientation).unwrap().norm();
        *o = (dq, (st.angular_velocity - w_ref).norm());
    }
    out
}

fn order(e_coarse: f64, e_fine: f64) -> f64 {
    (e_coarse / e_fine).log2()
}

#[test]
fn mass_damper_multi_axis_is_fourth_order_in_the_orientation() {
    // Unequal rates, τ not along ω: ω(t) turns within each tick; ω is exact
    // and the Magnus increment leaves a global O(h⁴) orientation error.
    let axes = [
        axis(0.5, 2.0, 0.0),
        axis(1.0, 0.5, 0.0),
        axis(0.25, 3.0, 0.0),
    ];
    let hs = [0.04, 0.02, 0.01, 1e-3];
    let e = errors_vs_reference(axes, &hs, 0.4, false);
    for (h, (_, ew)) in hs.iter().zip(e.iter()) {
        assert!(*ew < 1e-9, "h={h}: ω error {ew}");
    }
    let p1 = order(e[0].0, e[1].0);
    let p2 = order(e[1].0, e[2].0);
    assert!(p1 > 3.7 && p2 > 3.7, "{p1} {p2}");
    assert!(e[3].0 < 1e-10, "at 1 kHz: {}", e[3].0);
}

#[test]
fn stiffness_multi_axis_is_second_order() {
    // K > 0 on unequal axes: the kinematics linearised about the current
    // error leave a global O(h²) error.
    let axes = [
        axis(0.5, 1.0, 20.0),
        axis(1.0, 0.5, 8.0),
        axis(0.25, 0.8, 5.0),
    ];
    let hs = [0.04, 0.02, 0.01, 1e-3];
    let e = errors_vs_reference(axes, &hs, 0.4, false);
    let p1 = order(e[0].1, e[1].1);
    let p2 = order(e[1].1, e[2].1);
    let q1 = order(e[0].0, e[1].0);
    let q2 = order(e[1].0, e[2].0);
    assert!(
        p1 > 1.8 && p2 > 1.8 && q1 > 1.8 && q2 > 1.8,
        "{p1} {p2} {q1} {q2}"
    );
    assert!(e[3].0 < 1e-5 && e[3].1 < 1e-4, "at 1 kHz: {:?}", e[3]);
}

#[test]
fn without_the_drift_term_stiffness_is_first_order() {
    // The same run with θ̇ ≈ ω over the tick (c = 0): ω is O(h²) locally,
    // O(h) globally — the drift c is what makes the scheme second order.
    let axes = [
        axis(0.5, 1.0, 20.0),
        axis(1.0, 0.5, 8.0),
        axis(0.25, 0.8, 5.0),
    ];
    let hs = [0.04, 0.02, 0.01, 1e-3];
    let e = errors_vs_reference(axes, &hs, 0.4, true);
    let p1 = order(e[0].1, e[1].1);
    let p2 = order(e[1].1, e[2].1);
    assert!(p1 < 1.3 && p2 < 1.3 && p1 > 0.7 && p2 > 0.7, "{p1} {p2}");
    let with = errors_vs_reference(axes, &hs, 0.4, false);
    assert!(
        with[3].1 * 10.0 < e[3].1,
        "at 1 kHz: {} vs {}",
        with[3].1,
        e[3].1
    );
}

#[test]
fn invalid_configs_name_the_field() {
    let mut c = RotationalAdmittanceConfig::default();
    c.axes[1].mass = -1.0;
    assert_eq!(
        RotationalAdmittance::new(&c, H).unwrap_err().field,
        "rotational_admittance.mass[y]"
    );
    let mut c = RotationalAdmittanceConfig::default();
    c.axes[2].stiffness = f64::NAN;
    assert_eq!(
        RotationalAdmittance::new(&c, H).unwrap_err().field,
        "rotational_admittance.stiffness[z]"
    );
    let mut c = RotationalAdmittanceConfig::default();
    c.axes[0].damping = Damping::Coefficient(0.0);
    assert_eq!(
        RotationalAdmittance::new(&c, H).unwrap_err().field,
        "rotational_admittance.damping[x]"
    );
    let c = RotationalAdmittanceConfig::default();
    assert_eq!(
        RotationalAdmittance::new(&c, 0.0).unwrap_err().field,
        "rotational_admittance.dt"
    );
    // The translational names are unchanged by the shared constructor.
    let mut t = crate::admittance::AdmittanceConfig::default();
    t.axes[3].mass = 0.0;
    assert_eq!(
        crate::admittance::Admittance::new(&t, H).unwrap_err().field,
        "admittance.mass[yaw]"
    );
}

#[test]
fn non_finite_inputs_are_refused_or_flagged() {
    let mut a = RotationalAdmittance::new(&RotationalAdmittanceConfig::default(), H).unwrap();
    let before = *a.state();
    let bad_q = Orientation::new_unchecked(Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
    assert!(a.set_state(bad_q, Vec3::zeros()).is_err());
    assert!(a
        .set_state(Orientation::identity(), Vec3::new(f64::INFINITY, 0.0, 0.0))
        .is_err());
    assert!(a.set_rest(bad_q).is_err());
    assert_eq!(*a.state(), before);
    let s = a.step(&Vec3::new(f64::NAN, 1.0, 0.0));
    assert!(s.non_finite_torque && !s.held);
    assert_eq!(s.state.angular_velocity[0], 0.0);
    assert!(s.state.angular_velocity[1] > 0.0);
    // A torque too large for f64 arithmetic: the state holds.
    let s = a.step(&Vec3::new(f64::MAX, f64::MAX, -f64::MAX));
    assert!(s.held && !s.non_finite_torque);
    assert_eq!(s.state.angular_velocity, Vec3::zeros());
    assert!(s.state.orientation.coords.iter().all(|c| c.is_finite()));
    assert!(s.state.angular_velocity.iter().all(|c| c.is_finite()));
}

fn any_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -20.0f64..20.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => -1e300f64..1e300,
    ]
}

fn any_axis() -> impl Strategy<Value = AxisAdmittance> {
    (
        0.05f64..5.0,
        0.01f64..20.0,
        prop_oneof![Just(0.0), 0.0f64..200.0],
    )
        .prop_map(|(m, d, k)| axis(m, d, k))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn outputs_are_finite_and_unit(
        axes in proptest::array::uniform3(any_axis()),
        taus in proptest::collection::vec(proptest::array::uniform3(any_value()), 1..200),
        rest in proptest::array::uniform3(-3.0f64..3.0),
    ) {
        let mut a = model(axes, H);
        a.set_rest(q_of(Vec3::from(rest))).unwrap();
        for t in taus {
            for _ in 0..5 {
                let s = a.step(&Vec3::from(t)).state;
                prop_assert!((s.orientation.norm() - 1.0).abs() < 1e-14);
                prop_assert!(s.orientation.coords.iter().all(|c| c.is_finite()));
                prop_assert!(s.angular_velocity.iter().all(|c| c.is_finite()));
                prop_assert!(s.angular_acceleration.iter().all(|c| c.is_finite()));
                prop_assert!(s.error.iter().all(|c| c.is_finite()));
                prop_assert!(s.error.norm() <= core::f64::consts::PI + 1e-12);
            }
        }
    }
}
