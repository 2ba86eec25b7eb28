//! A deterministic HAL for benchmarks and instruction counts.
//!
//! No system calls on the hot path: the clock is a counter advanced by a
//! fixed step per call, the drives are ideal (feedback = last command), the
//! sensor returns a slowly varying push, and the host link is empty. The
//! kernel therefore runs its full chain every tick (Active state, passive
//! following, one 200 Hz stage every fifth tick).

use tandem_hal::mock::{IdealJoints, NullHost, PushSensor, StepClock};
use tandem_hal::Parts;
use tandem_kernel::kinematics::ArmKinematics;
use tandem_kernel::{Gantry, GantryConfig, Kernel, KernelConfig, Kinematics};

/// The bench HAL: the HAL mock's step clock (+500 µs per call, two calls per
/// tick → 1 ms period), its slowly varying push, its ideal drives (feedback
/// = last command) and its null host link.
pub type BenchHal = Parts<StepClock, PushSensor, IdealJoints, NullHost>;

/// The bench kernels' configuration: enabled on its own, an unbounded
/// time budget, a short tare that tolerates the bench push.
fn bench_config() -> KernelConfig {
    let mut cfg = KernelConfig {
        auto_enable: true,
        ..KernelConfig::default()
    };
    cfg.timing.budget_ns = u64::MAX;
    cfg.force.tare_samples = 10;
    cfg.force.tare_max_spread = 100.0;
    cfg
}

/// A kernel that is Active after [`warm_up`], with an unbounded time budget.
pub fn bench_kernel() -> Kernel<Gantry, 4> {
    let g = Gantry::new(GantryConfig::default()).expect("default gantry is valid");
    Kernel::new(bench_config(), g).expect("bench config is valid")
}

/// Tick until the kernel is Active (a few dozen ticks).
pub fn warm_up<K: Kinematics<J>, const J: usize>(k: &mut Kernel<K, J>, hal: &mut BenchHal) {
    for _ in 0..100 {
        k.tick(hal);
    }
    assert_eq!(
        k.state(),
        tandem_hal::msg::KernelState::Active,
        "bench kernel did not become active"
    );
}

/// The iiwa's joints at the bench start (0.1 rad, 40°, 0, −80°, 0, 60°,
/// 0.2 rad): tool pointing down-ish, elbow bent, away from singularities
/// and limits.
pub const IIWA_BENCH_START: [f64; 7] = [0.1, 40.0 * DEG, 0.0, -80.0 * DEG, 0.0, 60.0 * DEG, 0.2];

const DEG: f64 = core::f64::consts::PI / 180.0;

/// The bench kernel ([`bench_kernel`]'s settings) for the KUKA LBR iiwa 14
/// R820: `Kernel<ArmKinematics<7>, 7>` with the shipped differential IK, a
/// workspace box around the arm's reach, and its bench HAL with the ideal
/// drives at [`IIWA_BENCH_START`].
pub fn bench_arm_kernel() -> (Kernel<ArmKinematics<7>, 7>, BenchHal) {
    use tandem_kernel::kinematics::{arms, ArmGains, Dls};
    let mut cfg = bench_config();
    cfg.safety.workspace_min = [-1.5, -1.5, -0.5, -10.0];
    cfg.safety.workspace_max = [1.5, 1.5, 1.5, 10.0];
    let chain = arms::iiwa14_r820().expect("shipped iiwa table is valid");
    let dls = Dls::new(chain, arms::IIWA14_DLS).expect("shipped iiwa IK is valid");
    let arm = ArmKinematics::new(dls, ArmGains::default(), IIWA_BENCH_START)
        .expect("bench start is within the limits");
    let hal = BenchHal {
        joints: IdealJoints::at(&IIWA_BENCH_START),
        ..BenchHal::default()
    };
    (Kernel::new(cfg, arm).expect("bench config is valid"), hal)
}
