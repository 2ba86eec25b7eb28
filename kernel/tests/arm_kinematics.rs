//! Property tests of the serial-arm differential IK (design §13) on the
//! shipped iiwa 14 R820 and UR5e: the command is always finite and within
//! the joint limits; a closed loop on the DLS reaches a pose away from
//! singularities to a tight bound, and the iiwa's self-motion does not
//! carry it into the damped region; at singular poses the joint speed stays
//! within its limit; a non-finite input is an error, never a NaN command;
//! the analytic manipulability gradient agrees with central differences.
// Tests may unwrap, index and panic (the Cargo lints deny it in the kernel).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use nalgebra::SMatrix;
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use tandem_kernel::kinematics::{arms, Chain, Conditioning, Dls, DlsConfig, DlsStep, Pose};

fn iiwa() -> Dls<7> {
    Dls::new(arms::iiwa14_r820().unwrap(), arms::IIWA14_DLS).unwrap()
}

fn ur5e() -> Dls<6> {
    Dls::new(arms::ur5e().unwrap(), arms::UR5E_DLS).unwrap()
}

/// Joint positions in [min + margin, max − margin] from unit draws.
fn within<const N: usize>(c: &Chain<N>, u: &[f64], margin: f64) -> [f64; N] {
    let mut q = [0.0; N];
    for (i, l) in c.limits().iter().enumerate() {
        let lo = l.position_min + margin;
        let hi = l.position_max - margin;
        q[i] = lo + u[i] * (hi - lo);
    }
    q
}

fn assert_command_ok<const N: usize>(c: &Chain<N>, r: &DlsStep<N>, prev: &[f64; N], dt: f64) {
    for (i, l) in c.limits().iter().enumerate() {
        assert!(
            r.q[i].is_finite() && r.qd[i].is_finite(),
            "joint {i} not finite"
        );
        assert!(
            r.q[i] >= l.position_min && r.q[i] <= l.position_max,
            "joint {i}: q {} outside [{}, {}]",
            r.q[i],
            l.position_min,
            l.position_max
        );
        assert!(
            r.qd[i].abs() <= l.velocity_max,
            "joint {i}: speed {} > {}",
            r.qd[i],
            l.velocity_max
        );
        if r.overridden & (1 << i) == 0 {
            assert!(
                (r.qd[i] - prev[i]).abs() <= l.acceleration_max * dt * (1.0 + 1e-12),
                "joint {i}: acceleration {} > {}",
                (r.qd[i] - prev[i]).abs() / dt,
                l.acceleration_max
            );
        }
    }
    assert!((0.0..=1.0).contains(&r.velocity_scale));
    assert!((0.0..=1.0).contains(&r.acceleration_scale));
    assert!(r.damping >= 0.0 && r.manipulability >= 0.0);
}

/// The rotation vector of R (log map), for the small errors of the loop.
fn rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    let c = ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    let angle = c.acos();
    let v = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    if angle < 1e-9 {
        v / 2.0
    } else {
        v * (angle / (2.0 * angle.sin()))
    }
}

/// The outcome of a [`track`] run.
struct Tracked {
    /// Final position error, m.
    ep: f64,
    /// Final rotation error, rad.
    er: f64,
    /// A joint was held at a position bound on the way.
    held: bool,
    /// A step was damped (w < w₀) on the way.
    damped: bool,
    /// The smallest w seen.
    w_min: f64,
}

/// Run a P loop on the pose for `steps` ms.
fn track<const N: usize>(d: &Dls<N>, q0: [f64; N], target: &Pose, steps: usize) -> Tracked {
    let dt = 1e-3;
    let gain = 8.0;
    let mut q = q0;
    let mut qd = [0.0; N];
    let mut last = (f64::INFINITY, f64::INFINITY);
    let mut held = false;
    let mut damped = false;
    let mut w_min = f64::INFINITY;
    for _ in 0..steps {
        let p = d.chain().forward(&q).unwrap();
        let ep = target.translation - p.translation;
        let er = rotation_vector(&(target.rotation * p.rotation.transpose()));
        last = (ep.norm(), er.norm());
        let t = [
            gain * ep.x,
            gain * ep.y,
            gain * ep.z,
            gain * er.x,
            gain * er.y,
            gain * er.z,
        ];
        let r = d.step(&q, &qd, &t, dt).unwrap();
        assert_command_ok(d.chain(), &r, &qd, dt);
        held |= r.held != 0;
        damped |= r.damping > 0.0;
        w_min = w_min.min(r.manipulability);
        q = r.q;
        qd = r.qd;
    }
    Tracked {
        ep: last.0,
        er: last.1,
        held,
        damped,
        w_min,
    }
}

fn any_twist(scale_v: f64, scale_w: f64) -> impl Strategy<Value = [f64; 6]> {
    (
        prop::array::uniform3(-1.0..1.0f64),
        prop::array::uniform3(-1.0..1.0f64),
    )
        .prop_map(move |(v, w)| {
            [
                v[0] * scale_v,
                v[1] * scale_v,
                v[2] * scale_v,
                w[0] * scale_w,
                w[1] * scale_w,
                w[2] * scale_w,
            ]
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Any state within the limits, any previous velocity (up to twice the
    /// speed limit), any twist up to 100 m/s and 100 rad/s, any period in
    /// [0.1, 10] ms: the command is finite, within the position and speed
    /// limits, and within the acceleration limit wherever it is not
    /// reported overridden.
    #[test]
    fn iiwa_commands_stay_within_limits(
        u in prop::collection::vec(0.0..=1.0f64, 7),
        p in prop::collection::vec(-2.0..=2.0f64, 7),
        t in any_twist(100.0, 100.0),
        dt in 1e-4..1e-2f64,
    ) {
        let d = iiwa();
        let q = within(d.chain(), &u, 0.0);
        let mut prev = [0.0; 7];
        for (i, l) in d.chain().limits().iter().enumerate() {
            prev[i] = p[i] * l.velocity_max;
        }
        let r = d.step(&q, &prev, &t, dt).unwrap();
        assert_command_ok(d.chain(), &r, &prev, dt);
    }

    #[test]
    fn ur5e_commands_stay_within_limits(
        u in prop::collection::vec(0.0..=1.0f64, 6),
        p in prop::collection::vec(-2.0..=2.0f64, 6),
        t in any_twist(100.0, 100.0),
        dt in 1e-4..1e-2f64,
    ) {
        let d = ur5e();
        let q = within(d.chain(), &u, 0.0);
        let mut prev = [0.0; 6];
        for (i, l) in d.chain().limits().iter().enumerate() {
            prev[i] = p[i] * l.velocity_max;
        }
        let r = d.step(&q, &prev, &t, dt).unwrap();
        assert_command_ok(d.chain(), &r, &prev, dt);
    }

    /// A non-finite element anywhere in the input is an error naming it.
    #[test]
    fn non_finite_input_is_an_error(which in 0usize..3, index in 0usize..6, bad in prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY])) {
        let d = ur5e();
        let mut q = arms::UR5E_DLS.preferred_posture;
        let mut prev = [0.0; 6];
        let mut t = [0.0; 6];
        let name = ["q", "qd_prev", "twist"][which];
        match which {
            0 => q[index] = bad,
            1 => prev[index] = bad,
            _ => t[index] = bad,
        }
        let e = d.step(&q, &prev, &t, 1e-3).unwrap_err();
        prop_assert_eq!(e, tandem_kernel::kinematics::ArmError::NonFinite { input: name, index });
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Away from singularities (w ≥ 2 w₀ at start and target) and from the
    /// joint limits (0.4 rad inside at the start, no joint held on the
    /// way), a 1 kHz P loop (gain 8 /s) on the DLS reaches a pose up to
    /// 0.1 rad per joint away in 3 s: the UR5e (no step damped on the way)
    /// to within 1 nm and 1 nrad (at most 6e-12 m, 1.2e-11 rad seen in 200
    /// cases); the iiwa, whose self-motion (up to a quarter of the speed
    /// limits) goes on and drifts the flange by O(|q̇|² Δt) per step for the
    /// loop to correct, to within 10 µm and 50 µrad (see
    /// `iiwa_tracking_survey` for the largest seen). The iiwa's run never
    /// becomes damped: below w₁ its self-motion turns to the manipulability
    /// gradient, so it cannot carry the arm below w₀ by itself (without
    /// that term it did: `iiwa_self_motion_regression_case`).
    #[test]
    fn iiwa_tracks_a_pose_away_from_singularities(
        u in prop::collection::vec(0.0..=1.0f64, 7),
        dq in prop::collection::vec(-0.1..=0.1f64, 7),
    ) {
        let d = iiwa();
        let q0 = within(d.chain(), &u, 0.4);
        let mut qt = q0;
        for (a, b) in qt.iter_mut().zip(&dq) { *a += b; }
        let w = |q: &[f64; 7]| d.step(q, &[0.0; 7], &[0.0; 6], 1e-3).unwrap().manipulability;
        prop_assume!(w(&q0) >= 2.0 * arms::IIWA14_DLS.manipulability_threshold);
        prop_assume!(w(&qt) >= 2.0 * arms::IIWA14_DLS.manipulability_threshold);
        let target = d.chain().forward(&qt).unwrap();
        let t = track(&d, q0, &target, 3000);
        // Away from the joint limits too: a joint held at its bound is a
        // transient the acceleration limits of the others may not absorb.
        prop_assume!(!t.held);
        prop_assert!(!t.damped, "damped on the way: w down to {}", t.w_min);
        prop_assert!(t.ep < 1e-5 && t.er < 5e-5, "errors {:.3e} m, {:.3e} rad", t.ep, t.er);
    }

    #[test]
    fn ur5e_tracks_a_pose_away_from_singularities(
        u in prop::collection::vec(0.0..=1.0f64, 6),
        dq in prop::collection::vec(-0.1..=0.1f64, 6),
    ) {
        let d = ur5e();
        // The UR5e's ±2π range holds every singular family: draw within ±π.
        let q0: [f64; 6] = core::array::from_fn(|i| -3.0 + 6.0 * u[i]);
        let mut qt = q0;
        for (a, b) in qt.iter_mut().zip(&dq) { *a += b; }
        let w = |q: &[f64; 6]| d.step(q, &[0.0; 6], &[0.0; 6], 1e-3).unwrap().manipulability;
        prop_assume!(w(&q0) >= 2.0 * arms::UR5E_DLS.manipulability_threshold);
        prop_assume!(w(&qt) >= 2.0 * arms::UR5E_DLS.manipulability_threshold);
        let target = d.chain().forward(&qt).unwrap();
        let t = track(&d, q0, &target, 3000);
        // Away from the joint limits too: a joint held at its bound is a
        // transient the acceleration limits of the others may not absorb.
        prop_assume!(!t.held && !t.damped);
        prop_assert!(t.ep < 1e-9 && t.er < 1e-9, "errors {:.3e} m, {:.3e} rad", t.ep, t.er);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    /// UR5e at its wrist (q5 = 0) and elbow (q3 = 0) singularities (the
    /// shoulder singularity, wrist centre on the base axis, is no single
    /// joint value and is not drawn). Any twist up to 2 m/s and 3 rad/s,
    /// from rest and held for 200 ms: damped at the start, and every command
    /// within the speed (and all other) limits.
    #[test]
    fn ur5e_at_singularities_keeps_the_speed_limit(
        u in prop::collection::vec(0.0..=1.0f64, 6),
        which in prop::sample::select(vec![2usize, 4]),
        t in any_twist(2.0, 3.0),
    ) {
        let d = ur5e();
        let mut q: [f64; 6] = core::array::from_fn(|i| -3.0 + 6.0 * u[i]);
        q[which] = 0.0;
        let first = d.step(&q, &[0.0; 6], &t, 1e-3).unwrap();
        prop_assert_ne!(first.conditioning, Conditioning::Regular);
        prop_assert!(first.damping > 0.0);
        let mut prev = [0.0; 6];
        for _ in 0..200 {
            let r = d.step(&q, &prev, &t, 1e-3).unwrap();
            assert_command_ok(d.chain(), &r, &prev, 1e-3);
            q = r.q;
            prev = r.qd;
        }
    }

    /// iiwa stretched (q4 = 0), or stretched with q2 = q6 = 0 as well
    /// (joints 1, 3, 5 and 7 on one line): as for the UR5e.
    #[test]
    fn iiwa_at_singularities_keeps_the_speed_limit(
        u in prop::collection::vec(0.0..=1.0f64, 7),
        all in any::<bool>(),
        t in any_twist(2.0, 3.0),
    ) {
        let d = iiwa();
        let mut q = within(d.chain(), &u, 0.0);
        q[3] = 0.0;
        if all {
            q[1] = 0.0;
            q[5] = 0.0;
        }
        let first = d.step(&q, &[0.0; 7], &t, 1e-3).unwrap();
        prop_assert_ne!(first.conditioning, Conditioning::Regular);
        prop_assert!(first.damping > 0.0);
        let mut prev = [0.0; 7];
        for _ in 0..200 {
            let r = d.step(&q, &prev, &t, 1e-3).unwrap();
            assert_command_ok(d.chain(), &r, &prev, 1e-3);
            q = r.q;
            prev = r.qd;
        }
    }
}

/// Pushed straight through the UR5e's wrist singularity at constant twist:
/// the damping rises and falls, every command stays within the speed limit.
#[test]
fn ur5e_driven_through_wrist_alignment() {
    let d = ur5e();
    let mut q = [0.0, -1.2, 1.5, -1.0, 0.3, 0.0];
    let mut prev = [0.0; 6];
    // Joint 5 towards and past 0 through a joint-space motion mapped to a twist.
    let (_, j) = d.chain().forward_jacobian(&q).unwrap();
    let push = j * nalgebra::SVector::<f64, 6>::from_column_slice(&[0.0, 0.0, 0.0, 0.0, -0.5, 0.0]);
    let t: [f64; 6] = core::array::from_fn(|i| push[i]);
    let mut damped = 0;
    for _ in 0..2000 {
        let r = d.step(&q, &prev, &t, 1e-3).unwrap();
        assert_command_ok(d.chain(), &r, &prev, 1e-3);
        if r.conditioning != Conditioning::Regular {
            damped += 1;
        }
        q = r.q;
        prev = r.qd;
    }
    assert!(damped > 0, "never near the singularity");
}

/// w by a dense determinant of J Jᵀ (nalgebra's LU), independent of the
/// kernel's Cholesky path: the oracle of the gradient tests.
fn w_dense<const N: usize>(c: &Chain<N>, q: &[f64; N]) -> f64 {
    let (_, j) = c.forward_jacobian(q).unwrap();
    let a: SMatrix<f64, 6, 6> = j * j.transpose();
    a.determinant().max(0.0).sqrt()
}

/// The largest difference between the analytic ∇w and central differences
/// (h = 1e-5) of [`w_dense`], relative to max(|∇w|∞, w); `None` where the
/// kernel reports J Jᵀ singular.
fn gradient_error<const N: usize>(c: &Chain<N>, q: &[f64; N]) -> Option<(f64, f64)> {
    let m = c.manipulability(q).unwrap()?;
    let h = 1e-5;
    let mut err: f64 = 0.0;
    let mut scale = m.value;
    for (k, g) in m.gradient.iter().enumerate() {
        let (mut qp, mut qm) = (*q, *q);
        qp[k] += h;
        qm[k] -= h;
        let fd = (w_dense(c, &qp) - w_dense(c, &qm)) / (2.0 * h);
        err = err.max((g - fd).abs());
        scale = scale.max(g.abs());
    }
    Some((m.value, err / scale))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// The analytic gradient of w (Hessian columns as cross products, the
    /// Cholesky factor of J Jᵀ) agrees with central differences of w
    /// computed by a dense determinant, anywhere in the joint ranges with
    /// w ≥ 1e-2 (half the iiwa's w₀; nearer a singularity w curves so
    /// sharply that the differences themselves lose their accuracy): to
    /// 1e-7 of the gradient's scale (the largest seen: `gradient_survey`).
    #[test]
    fn iiwa_manipulability_gradient_matches_central_differences(
        u in prop::collection::vec(0.0..=1.0f64, 7),
    ) {
        let c = arms::iiwa14_r820().unwrap();
        let q = within(&c, &u, 0.0);
        let (w, e) = gradient_error(&c, &q).unwrap();
        prop_assume!(w >= 1e-2);
        prop_assert!((w - w_dense(&c, &q)).abs() < 1e-12 * w.max(1.0));
        prop_assert!(e < 1e-7, "relative error {e:.3e} at w {w:.4}");
    }

    #[test]
    fn ur5e_manipulability_gradient_matches_central_differences(
        u in prop::collection::vec(0.0..=1.0f64, 6),
    ) {
        let c = arms::ur5e().unwrap();
        let q = within(&c, &u, 0.0);
        let (w, e) = gradient_error(&c, &q).unwrap();
        prop_assume!(w >= 1e-2);
        prop_assert!((w - w_dense(&c, &q)).abs() < 1e-12 * w.max(1.0));
        prop_assert!(e < 1e-7, "relative error {e:.3e} at w {w:.4}");
    }
}

/// The saved regression case of `iiwa_tracks_a_pose_away_from_singularities`
/// (`arm_kinematics.proptest-regressions`, 2026-12-15): joint 1 0.4 rad
/// from its lower limit, the target the start pose. Its joint-limit and
/// posture motion alone carried w from 0.053 below w₀ = 0.02 (0.0187 in
/// 3 s) and the damping then left 0.18 mm of error. With the shipped
/// settings (the gradient below w₁) every step stays undamped, w stays
/// above 0.022 and the loop holds the pose to within 10 nm, 100 nrad.
#[test]
fn iiwa_self_motion_regression_case() {
    let u = [
        0.0,
        0.279354169894478,
        0.1309855482995711,
        0.983790622273151,
        0.0,
        0.45798754881719084,
        0.9228596880099877,
    ];
    let run = |cfg: DlsConfig<7>| {
        let d = Dls::new(arms::iiwa14_r820().unwrap(), cfg).unwrap();
        let q0 = within(d.chain(), &u, 0.4);
        let target = d.chain().forward(&q0).unwrap();
        track(&d, q0, &target, 3000)
    };
    let mut off = arms::IIWA14_DLS;
    off.manipulability_gain = 0.0;
    let t = run(off);
    assert!(t.damped && t.w_min < 0.019, "w_min {}", t.w_min);
    assert!(t.ep > 1e-4, "{:.3e} m", t.ep);
    let t = run(arms::IIWA14_DLS);
    assert!(!t.damped && t.w_min > 0.022, "w_min {}", t.w_min);
    assert!(
        t.ep < 1e-8 && t.er < 1e-7,
        "{:.3e} m, {:.3e} rad",
        t.ep,
        t.er
    );
}

/// A seeded survey (no proptest shrinking, reproducible figures for
/// docs/kinematics.md) of the iiwa tracking cases drawn as in
/// `iiwa_tracks_a_pose_away_from_singularities`, with and without the
/// manipulability gradient: without it some runs become damped; with it
/// none does. Slow in a debug build:
/// `cargo test --release -p tandem-kernel --test arm_kinematics -- --ignored --nocapture iiwa_tracking_survey`.
#[test]
#[ignore]
fn iiwa_tracking_survey() {
    let cases = 3000;
    let mut off = arms::IIWA14_DLS;
    off.manipulability_gain = 0.0;
    let mut damped_on = 0;
    let mut damped_off = 0;
    for (name, cfg) in [("with", arms::IIWA14_DLS), ("without", off)] {
        let d = Dls::new(arms::iiwa14_r820().unwrap(), cfg).unwrap();
        let mut rng = Lcg(1);
        let (mut n, mut held, mut damped) = (0, 0, 0);
        let (mut ep, mut er, mut w_min, mut ep_damped) = (0.0f64, 0.0f64, f64::INFINITY, 0.0f64);
        while n < cases {
            let u: [f64; 7] = core::array::from_fn(|_| rng.next());
            let dq: [f64; 7] = core::array::from_fn(|_| -0.1 + 0.2 * rng.next());
            let q0 = within(d.chain(), &u, 0.4);
            let qt: [f64; 7] = core::array::from_fn(|i| q0[i] + dq[i]);
            let w = |q: &[f64; 7]| {
                d.step(q, &[0.0; 7], &[0.0; 6], 1e-3)
                    .unwrap()
                    .manipulability
            };
            if w(&q0) < 2.0 * cfg.manipulability_threshold
                || w(&qt) < 2.0 * cfg.manipulability_threshold
            {
                continue;
            }
            n += 1;
            let target = d.chain().forward(&qt).unwrap();
            let t = track(&d, q0, &target, 3000);
            if t.held {
                held += 1;
                continue;
            }
            w_min = w_min.min(t.w_min);
            if t.damped {
                damped += 1;
                ep_damped = ep_damped.max(t.ep);
            } else {
                ep = ep.max(t.ep);
                er = er.max(t.er);
            }
        }
        println!(
            "{name} the gradient: {cases} cases, {held} held, {damped} damped (largest error {ep_damped:.2e} m); \
             undamped: largest errors {ep:.2e} m, {er:.2e} rad; smallest w {w_min:.4}"
        );
        if name == "with" {
            damped_on = damped;
        } else {
            damped_off = damped;
        }
    }
    assert_eq!(damped_on, 0);
    assert!(damped_off > 0);
}

/// The largest relative gradient error of 10 000 uniform configurations
/// with w ≥ 1e-2 per arm (the figure in the gradient property tests):
/// `cargo test --release -p tandem-kernel --test arm_kinematics -- --ignored --nocapture gradient_survey`.
#[test]
#[ignore]
fn gradient_survey() {
    fn survey<const N: usize>(c: &Chain<N>) -> f64 {
        let mut rng = Lcg(2);
        let mut worst: f64 = 0.0;
        for _ in 0..10_000 {
            let u: [f64; N] = core::array::from_fn(|_| rng.next());
            if let Some((w, e)) = gradient_error(c, &within(c, &u, 0.0)) {
                if w >= 1e-2 {
                    worst = worst.max(e);
                }
            }
        }
        worst
    }
    let iiwa = survey(&arms::iiwa14_r820().unwrap());
    let ur5e = survey(&arms::ur5e().unwrap());
    println!("largest relative gradient error: iiwa {iiwa:.2e}, UR5e {ur5e:.2e}");
    assert!(iiwa < 1e-7 && ur5e < 1e-7);
}

/// A 64-bit linear congruential generator (Knuth's MMIX constants) for the
/// seeded surveys: uniform draws in [0, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}
