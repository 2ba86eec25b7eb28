//! Runs the kernel for N ticks on the deterministic bench HAL, for
//! instruction counting with callgrind:
//!
//! ```sh
//! cargo build --release -p tandem-cli --example kernel_ticks
//! valgrind --tool=callgrind --toggle-collect='kernel_ticks::fast_tick' target/release/examples/kernel_ticks 10000
//! valgrind --tool=callgrind --toggle-collect='kernel_ticks::slow_tick' target/release/examples/kernel_ticks 10000
//! ```
//!
//! With a second argument `iiwa` the kernel is the KUKA LBR iiwa 14 R820's
//! (`Kernel<ArmKinematics<7>, 7>`) and the functions are `fast_tick_arm` and
//! `slow_tick_arm`. (`cargo xtask bench-kernel` runs all four and prints
//! instructions per tick.)

use std::hint::black_box;
use tandem_cli::benchhal::{bench_arm_kernel, bench_kernel, warm_up, BenchHal};
use tandem_kernel::kinematics::ArmKinematics;
use tandem_kernel::{Gantry, Kernel, TickReport};

#[inline(never)]
fn fast_tick_arm(k: &mut Kernel<ArmKinematics<7>, 7>, hal: &mut BenchHal) -> TickReport {
    k.tick(hal)
}

#[inline(never)]
fn slow_tick_arm(k: &mut Kernel<ArmKinematics<7>, 7>, hal: &mut BenchHal) -> TickReport {
    black_box(2u8);
    k.tick(hal)
}

fn run_arm(n: u64) {
    let (k, mut hal) = bench_arm_kernel();
    let mut k = Box::new(k);
    warm_up(&mut k, &mut hal);
    let (mut fast, mut slow) = (0u64, 0u64);
    for _ in 0..n {
        let r = if k.counters().ticks % 5 == 0 {
            slow_tick_arm(&mut k, &mut hal)
        } else {
            fast_tick_arm(&mut k, &mut hal)
        };
        if r.slow_stage {
            slow += 1;
        } else {
            fast += 1;
        }
        black_box(r);
    }
    assert_eq!(
        k.state(),
        tandem_hal::msg::KernelState::Active,
        "{} after {} ticks; x = {:?}",
        k.last_transition().reason,
        k.counters().ticks,
        k.telemetry().x_meas
    );
    println!("iiwa fast_ticks {fast} slow_ticks {slow}");
}

#[inline(never)]
fn fast_tick(k: &mut Kernel<Gantry, 4>, hal: &mut BenchHal) -> TickReport {
    k.tick(hal)
}

#[inline(never)]
fn slow_tick(k: &mut Kernel<Gantry, 4>, hal: &mut BenchHal) -> TickReport {
    // A body that differs from `fast_tick`, so the linker cannot fold the two.
    black_box(1u8);
    k.tick(hal)
}

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000);
    if std::env::args().nth(2).as_deref() == Some("iiwa") {
        run_arm(n);
        return;
    }
    let mut k = Box::new(bench_kernel());
    let mut hal = BenchHal::default();
    warm_up(&mut k, &mut hal);
    let (mut fast, mut slow) = (0u64, 0u64);
    for _ in 0..n {
        // The next tick is a 200 Hz tick when the counter is a multiple of 5.
        let r = if k.counters().ticks % 5 == 0 {
            slow_tick(&mut k, &mut hal)
        } else {
            fast_tick(&mut k, &mut hal)
        };
        if r.slow_stage {
            slow += 1;
        } else {
            fast += 1;
        }
        black_box(r);
    }
    println!("fast_ticks {fast} slow_ticks {slow}");
}
