//! The serial-arm scenario files (`scenarios/`), checked in process by
//! `sim/tests/arm_plant.rs` and as processes by `cli/tests/session_arm.rs`.

/// The arm scenarios.
pub const ARM_SCENARIOS: [&str; 7] = [
    "iiwa-co-carry-lateral.toml",
    "ur5e-co-carry-lateral.toml",
    "iiwa-co-manipulation.toml",
    "ur5e-co-manipulation.toml",
    "ur5e-wrist-singularity.toml",
    "iiwa-tilt.toml",
    "iiwa-carry-and-turn.toml",
];
