//! The no-panic check: the kernel — built, configured with every stage on
//! (the WRF forest follower, trust gating, the trajectory, hand-over
//! trust), and ticked forever on a HAL whose values the compiler cannot
//! know — optimised with fat LTO. `cargo xtask firmware` then scans the
//! linked binary for any call (Thumb-2 `BL`/`B.W`) into core's panic
//! machinery (`core::panicking::*`, the `*_fail` index checks,
//! `unwrap_failed`, the panic handler) from a function outside it, and
//! fails on one; it builds the binary once more with the `inject-panic`
//! feature and fails if the scan does not find that panic, so the check is
//! shown to catch one.
//!
//! Each loop also runs one damped-least-squares step of each shipped serial
//! arm (iiwa 14 R820, UR5e; design §13) on inputs the compiler cannot know,
//! so the scan covers the arm kinematics too (not yet on the tick's path).
//!
//! (A panic handler calling an undefined symbol, the usual link-time
//! trick, does not work here: core keeps `panic`/`panic_fmt` and the
//! handler in the image although nothing calls them, so the link would
//! always fail.)
//!
//! Built with `log/max_level_off` (feature `no-panic-check`): the log
//! messages' float formatting (`core::fmt`) has panic paths of its own, so
//! the claim is about the control path, not about logging.
#![no_std]
#![no_main]

use core::hint::black_box;
use core::ptr::{read_volatile, write_volatile};
use cortex_m_rt::entry;
use tandem_hal::msg::{HostMessage, Telemetry};
use tandem_hal::{
    Clock, DriveState, ErrorKind, ForceTorqueSensor, HostLink, Instant, JointBus, JointCommand,
    JointFeedback, Parts, Wrench, WrenchSample,
};
use tandem_kernel::forest::{Combine, LittleEndian, Model};
use tandem_kernel::kinematics::{arms, Dls};
use tandem_kernel::{FollowerKind, Gantry, GantryConfig, Kernel, KernelConfig};

static FOREST: &[u8] = include_bytes!("../../../sim/data/default_forest.tdf");

/// Inputs the compiler cannot see through.
static mut INPUT: [f64; 8] = [0.0; 8];
static mut SINK: u64 = 0;

fn input(i: usize) -> f64 {
    // SAFETY: a plain volatile read of a static the program never writes
    // concurrently (single core, no interrupt touches it).
    unsafe { read_volatile(core::ptr::addr_of!(INPUT).cast::<f64>().add(i % 8)) }
}

struct Clk(u64);
impl Clock for Clk {
    type Error = ErrorKind;
    fn now(&mut self) -> Result<Instant, ErrorKind> {
        self.0 += black_box(500_000);
        if input(7) > 1e30 {
            return Err(ErrorKind::Other);
        }
        Ok(Instant(self.0))
    }
}

struct Sensor(u64);
impl ForceTorqueSensor for Sensor {
    type Error = ErrorKind;
    fn read(&mut self) -> Result<Option<WrenchSample>, ErrorKind> {
        self.0 += 1_000_000;
        Ok(Some(WrenchSample {
            stamp: Instant(self.0),
            wrench: Wrench::from_array([
                input(0),
                input(1),
                input(2),
                input(3),
                input(4),
                input(5),
            ]),
            sensor_fault: input(6) > 0.5,
        }))
    }
}

struct Joints([JointCommand; 4], u64);
impl JointBus for Joints {
    type Error = ErrorKind;
    fn read(&mut self, out: &mut [JointFeedback]) -> Result<(), ErrorKind> {
        self.1 += 1_000_000;
        for (o, c) in out.iter_mut().zip(self.0.iter()) {
            *o = JointFeedback {
                position: c.position + input(6),
                velocity: c.velocity,
                effort: input(5),
                drive: DriveState::OperationEnabled,
                stamp: Instant(self.1),
                fresh: true,
            };
        }
        Ok(())
    }
    fn write(&mut self, commands: &[JointCommand]) -> Result<(), ErrorKind> {
        for (s, c) in self.0.iter_mut().zip(commands.iter()) {
            *s = *c;
        }
        Ok(())
    }
}

struct Host(u32);
impl HostLink for Host {
    type Error = ErrorKind;
    fn poll(&mut self) -> Result<Option<HostMessage>, ErrorKind> {
        self.0 = self.0.wrapping_add(1);
        // Every kind of message, with contents the compiler cannot know.
        Ok(match black_box(self.0 % 8) {
            0 => Some(HostMessage::Vision(black_box(Default::default()))),
            1 => Some(HostMessage::Plan(black_box(Default::default()))),
            2 => Some(HostMessage::Operator(black_box(Default::default()))),
            3 => Some(HostMessage::Handover(black_box(Default::default()))),
            _ => None,
        })
    }
    fn publish(&mut self, t: &Telemetry) -> Result<(), ErrorKind> {
        // SAFETY: single-core write of a private static.
        unsafe { write_volatile(core::ptr::addr_of_mut!(SINK), t.tick ^ t.x_cmd[0].to_bits()) };
        Ok(())
    }
}

#[entry]
fn main() -> ! {
    let mut cfg = black_box(KernelConfig::default());
    cfg.auto_enable = true;
    cfg.trust_gating = black_box(true);
    cfg.follower = black_box(FollowerKind::Wrf);
    let Ok(gantry) = Gantry::new(black_box(GantryConfig::default())) else {
        loop {}
    };
    let Ok(mut kernel) = Kernel::new(cfg, gantry) else {
        loop {}
    };
    if let Ok(m) =
        Model::<LittleEndian>::from_bytes(black_box(FOREST), black_box(Combine::Weighted))
    {
        kernel.set_forest_follower(Some((
            m,
            tandem_kernel::regulator::RegulatorConfig::seed004(),
        )));
    }
    let mut hal = Parts::new(
        Clk(0),
        Sensor(0),
        Joints([JointCommand::default(); 4], 0),
        Host(0),
    );
    #[cfg(feature = "inject-panic")]
    {
        let v = [1u8; 4];
        let i = black_box(7usize);
        black_box(v[i]); // an index the compiler cannot check: a panic path
    }
    let (Ok(iiwa), Ok(ur5e)) = (arms::iiwa14_r820(), arms::ur5e()) else {
        loop {}
    };
    let (Ok(iiwa), Ok(ur5e)) = (
        Dls::new(iiwa, black_box(arms::IIWA14_DLS)),
        Dls::new(ur5e, black_box(arms::UR5E_DLS)),
    ) else {
        loop {}
    };
    let mut k = 0usize;
    loop {
        black_box(kernel.tick(&mut hal));
        k = k.wrapping_add(1);
        let q7: [f64; 7] = core::array::from_fn(|i| input(k + i));
        let q6: [f64; 6] = core::array::from_fn(|i| input(k + 2 * i));
        let v6: [f64; 6] = core::array::from_fn(|i| input(k + 3 * i));
        let dt = input(k + 5);
        if let Ok(r) = iiwa.step(&q7, &black_box([0.0; 7]), &v6, dt) {
            black_box(r);
        }
        if let Ok(r) = ur5e.step(&q6, &black_box(q6), &v6, dt) {
            black_box(r);
        }
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {
        cortex_m::asm::udf();
    }
}
