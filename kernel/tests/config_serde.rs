//! The kernel's configuration through serde (feature `serde`): a TOML
//! snippet is a `KernelConfig`, gaps keep the defaults, the defaults
//! round-trip, and unknown keys or values are refused by name.
#![cfg(feature = "serde")]
// Tests may unwrap, index and panic (the Cargo lints deny it in the kernel).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use tandem_hal::msg::Mode;
use tandem_kernel::admittance::Damping;
use tandem_kernel::executive::BusConfig;
use tandem_kernel::force::ForceConfig;
use tandem_kernel::forest::Combine;
use tandem_kernel::trust::{GatePolicy, PerformanceTerm};
use tandem_kernel::{FollowerKind, Kernel, KernelConfig};

#[test]
fn a_toml_snippet_is_a_kernel_config() {
    let cfg: KernelConfig = toml::from_str(
        r#"
        auto_enable = true
        mode = "guided"
        follower = "wrf"
        trust_gating = true

        [force]
        tare_samples = 50
        deadband = [0.2, 0.2, 0.2, 0.02, 0.02, 0.02]

        [timing]
        budget_ns = 400000

        [admittance]
        axes = [
            { mass = 8.0, damping = { coefficient = 30.0 }, stiffness = 0.0 },
            { mass = 8.0, damping = { ratio = 1.0 }, stiffness = 100.0 },
            { mass = 8.0, damping = { coefficient = 30.0 }, stiffness = 0.0 },
            { mass = 0.5, damping = { coefficient = 2.0 }, stiffness = 0.0 },
        ]

        [trust.model]
        w_h = 0.7
        w_p = 0.3
        performance = "intention"
        first_frame = "continuous"

        [trust.gate]
        policy = "seed-strict"
        t_open = 0.3
        t_close = 0.1
        confirm = 2

        [trust.vision]
        stale_timeout = 100000000

        [trust.assist.source.vision]
        metres_per_pixel = 0.001
        rotation = [[1.0, 0.0], [0.0, 1.0]]
        "#,
    )
    .unwrap();
    assert!(cfg.auto_enable && cfg.trust_gating);
    assert_eq!(cfg.mode, Mode::Guided);
    assert_eq!(cfg.follower, FollowerKind::Wrf);
    assert_eq!(cfg.follower.combine(), Some(Combine::Weighted));
    assert_eq!(cfg.force.tare_samples, 50);
    assert_eq!(cfg.force.deadband[3], 0.02);
    // untouched keys keep their defaults
    assert_eq!(cfg.force.range, ForceConfig::default().range);
    assert_eq!(cfg.bus, BusConfig::default());
    assert_eq!(cfg.timing.budget_ns, 400_000);
    assert_eq!(cfg.timing.late_tolerance_ns, 250_000);
    assert_eq!(cfg.admittance.axes[1].damping, Damping::Ratio(1.0));
    assert_eq!(cfg.admittance.axes[1].stiffness, 100.0);
    assert_eq!(cfg.trust.model.w_h, 0.7);
    assert_eq!(cfg.trust.model.performance, PerformanceTerm::Intention);
    assert_eq!(
        cfg.trust.model.first_frame,
        tandem_kernel::trust::FirstFrame::Continuous
    );
    assert_eq!(cfg.trust.gate.policy, GatePolicy::SeedStrict);
    assert_eq!((cfg.trust.gate.t_open, cfg.trust.gate.t_close), (0.3, 0.1));
    assert_eq!(cfg.trust.gate.confirm, 2);
    assert_eq!(cfg.trust.vision.stale_timeout.as_nanos(), 100_000_000);
    assert!(matches!(
        cfg.trust.assist.source,
        tandem_kernel::trust::FollowSource::Vision(c) if c.metres_per_pixel() == 0.001
    ));
    // and it is a valid one
    let k = Kernel::new(cfg, tandem_kernel::Gantry::new(Default::default()).unwrap());
    assert!(k.is_ok());
    // the defaults round-trip
    let text = toml::to_string(&KernelConfig::default()).unwrap();
    let back: KernelConfig = toml::from_str(&text).unwrap();
    assert_eq!(back, KernelConfig::default());
    let empty: KernelConfig = toml::from_str("").unwrap();
    assert_eq!(empty, KernelConfig::default());
}

#[test]
fn unknown_keys_and_bad_values_are_refused_by_name() {
    let e = toml::from_str::<KernelConfig>("auto_enabel = true").unwrap_err();
    assert!(e.to_string().contains("auto_enabel"), "{e}");
    let e = toml::from_str::<KernelConfig>("[trust.gate]\nt_opne = 0.3").unwrap_err();
    assert!(e.to_string().contains("t_opne"), "{e}");
    let e = toml::from_str::<KernelConfig>("follower = \"svm\"").unwrap_err();
    assert!(e.to_string().contains("svm"), "{e}");
    // a calibration is checked on the way in
    let e = toml::from_str::<KernelConfig>(
        "[trust.assist.source.vision]\nmetres_per_pixel = 0.001\nrotation = [[2.0, 0.0], [0.0, 1.0]]",
    )
    .unwrap_err();
    assert!(e.to_string().contains("orthonormal"), "{e}");
}

/// The orientation stage's section (design §14): gaps keep the defaults
/// (off), unknown keys are refused by name.
#[test]
fn the_orientation_section() {
    use tandem_kernel::orientation::OrientationConfig;
    let cfg: KernelConfig = toml::from_str(
        r#"
        [orientation]
        enabled = true

        [orientation.limits]
        max_velocity = 0.5
        "#,
    )
    .unwrap();
    assert!(cfg.orientation.enabled);
    assert_eq!(cfg.orientation.limits.max_velocity, 0.5);
    let d = OrientationConfig::default();
    assert!(!d.enabled);
    assert_eq!(cfg.orientation.limits.trip_torque, d.limits.trip_torque);
    assert_eq!(cfg.orientation.admittance, d.admittance);
    let e = toml::from_str::<KernelConfig>("[orientation]\nenabeld = true").unwrap_err();
    assert!(e.to_string().contains("enabeld"), "{e}");
    let e = toml::from_str::<KernelConfig>("[orientation.limits]\nmax_speed = 1.0").unwrap_err();
    assert!(e.to_string().contains("max_speed"), "{e}");
}

/// The orientation setpoints' and blend's sections (design §14): gaps keep
/// the defaults, unknown keys are refused by name.
#[test]
fn the_orientation_setpoint_and_blend_sections() {
    use tandem_kernel::orientation::OrientationConfig;
    let cfg: KernelConfig = toml::from_str(
        r#"
        [orientation.setpoint]
        max_horizon = 12.0
        limits = [
            { velocity = 0.4, acceleration = 1.0, jerk = 5.0 },
            { velocity = 0.5, acceleration = 2.0, jerk = 10.0 },
            { velocity = 0.6, acceleration = 3.0, jerk = 15.0 },
        ]

        [orientation.blend]
        kp = 6.0
        "#,
    )
    .unwrap();
    let d = OrientationConfig::default();
    assert_eq!(cfg.orientation.setpoint.max_horizon, 12.0);
    assert_eq!(cfg.orientation.setpoint.limits[2].jerk, 15.0);
    assert_eq!(cfg.orientation.blend.kp, 6.0);
    assert_eq!(cfg.orientation.blend.kd, d.blend.kd);
    assert_eq!(cfg.orientation.blend.max_torque, d.blend.max_torque);
    assert_eq!(
        (d.blend.kp, d.blend.kd, d.blend.max_torque),
        (4.0, 2.0, 3.0)
    );
    let e = toml::from_str::<KernelConfig>("[orientation.blend]\nkv = 1.0").unwrap_err();
    assert!(e.to_string().contains("kv"), "{e}");
    let e = toml::from_str::<KernelConfig>("[orientation.setpoint]\nhorizon = 1.0").unwrap_err();
    assert!(e.to_string().contains("horizon"), "{e}");
}
