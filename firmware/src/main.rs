//! The tandem kernel on a Cortex-M: a recorded session (`tandem record`)
//! replayed from memory through the HAL player (`tandem_hal::record`), one
//! kernel tick per 1 kHz SysTick interrupt, the published telemetry written
//! to a host file over semihosting for the byte-for-byte comparison with
//! the host build, and a budget line (instructions per tick, stack, sizes).
//!
//! Boards (QEMU): MPS2 AN500 (Cortex-M7, double-precision FPU, built with
//! `-C target-cpu=cortex-m7`) and AN386 (Cortex-M4F, single-precision FPU:
//! f64 in software, `-C target-cpu=cortex-m4`). `cargo xtask firmware`
//! builds, runs and checks both.
//!
//! Why a plain SysTick handler and not RTIC: there is one periodic task and
//! no shared resource between priorities; the kernel's state lives in the
//! handler's own `static mut` (which cortex-m-rt hands out as a unique
//! `&mut`), so no lock, no framework and no `unsafe` is needed for it.
//!
//! `unsafe` in this crate (and only here, never in the kernel): the
//! semihosting file calls, and painting/reading the stack region.
#![no_std]
#![no_main]

use core::cell::RefCell;
use core::fmt::Write as _;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use cortex_m_rt::{entry, exception};
use cortex_m_semihosting::{debug, hio};
use tandem_hal::record::{Player, PlayerClock, PlayerHost, PlayerJoints, PlayerSensor};
use tandem_hal::Parts;
use tandem_kernel::forest::{LittleEndian, Model};
use tandem_kernel::{Gantry, Kernel};

mod semihost;

include!(concat!(env!("OUT_DIR"), "/session_len.rs"));

/// The recorded session, read-only data in flash (see `memory.x`).
static SESSION: [u8; SESSION_LEN] = *include_bytes!(concat!(env!("OUT_DIR"), "/session.bin"));

/// The shipped default forest (the host's `tandem_sim::forest_model`).
static FOREST: &[u8] = include_bytes!("../../sim/data/default_forest.tdf");

/// The board's name and its SysTick (processor) clock.
#[cfg(feature = "board-an500")]
const BOARD: (&str, u32) = ("mps2-an500 (Cortex-M7, FPv5-D16)", 25_000_000);
#[cfg(all(feature = "board-an386", not(feature = "board-an500")))]
const BOARD: (&str, u32) = ("mps2-an386 (Cortex-M4F, FPv4-SP)", 25_000_000);
#[cfg(not(any(feature = "board-an500", feature = "board-an386")))]
const BOARD: (&str, u32) = ("unspecified board", 25_000_000);

/// SysTick reload for 1 kHz.
const RELOAD: u32 = BOARD.1 / 1000 - 1;

/// Room for the telemetry stream (u16 length + postcard per record).
const TELEMETRY_CAP: usize = 3328 * 1024;

/// Per-tick cost, in SysTick counts (× 1e9 / SYSCLK instructions when QEMU
/// runs with `-icount shift=0`, one instruction per virtual ns).
struct Stats {
    fast: (u64, u64, u64), // (count, sum, max) of 1 kHz-only ticks
    slow: (u64, u64, u64), // … of ticks that ran the 200 Hz stage
    logged: u64,           // ticks that logged (excluded: semihosting time)
    wrapped: u64,          // ticks during which SysTick reloaded (measured across one reload)
}

struct Run {
    kernel: Kernel<Gantry, 4>,
    player: RefCell<Player<'static>>,
    ticks: u32,
    done: u32,
}

fn fail(what: &str) -> ! {
    if let Ok(mut e) = hio::hstderr() {
        let _ = writeln!(e, "tandem-firmware: {what}");
    }
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

fn start() -> Run {
    let (header, events) = match tandem_kernel::record::parse(&SESSION) {
        Ok(x) => x,
        Err(_) => fail("no valid session embedded (build with TANDEM_SESSION=<file>)"),
    };
    let mut kernel = match tandem_kernel::record::kernel(&header) {
        Ok(k) => k,
        Err(_) => fail("the session's configuration is refused"),
    };
    if let Some(combine) = header.kernel.follower.combine() {
        match Model::<LittleEndian>::from_bytes(FOREST, combine) {
            Ok(m) => kernel.set_forest_follower(Some((
                m,
                tandem_kernel::regulator::RegulatorConfig::seed004(),
            ))),
            Err(_) => fail("the default forest does not load"),
        }
    }
    Run {
        kernel,
        player: RefCell::new(Player::new(events)),
        ticks: header.ticks,
        done: 0,
    }
}

fn elapsed(t0: u32, t1: u32, wrapped: &mut u64) -> u64 {
    if t0 >= t1 {
        u64::from(t0 - t1)
    } else {
        *wrapped += 1;
        u64::from(t0) + u64::from(RELOAD + 1 - t1)
    }
}

/// Everything the SysTick handler keeps between ticks.
struct State {
    run: Option<Run>,
    len: usize,
    overflow: bool,
    stats: Stats,
    tick_stack: usize,
}

#[exception]
fn SysTick() {
    // zero-initialised, so in .bss (not a 2 MiB image in flash)
    static mut TELEMETRY: [u8; TELEMETRY_CAP] = [0; TELEMETRY_CAP];
    static mut STATE: State = State {
        run: None,
        len: 0,
        overflow: false,
        stats: Stats {
            fast: (0, 0, 0),
            slow: (0, 0, 0),
            logged: 0,
            wrapped: 0,
        },
        tick_stack: 0,
    };
    step(STATE, TELEMETRY);
}

/// Build the kernel from the session (once; it takes more stack than a
/// tick, so it has its own frame, and the stack is painted after it).
#[inline(never)]
fn init(slot: &mut Option<Run>) {
    *slot = Some(start());
}

/// One tick of the kernel through the player; every published telemetry
/// record is appended to the buffer.
#[inline(never)]
fn tick_once(
    run: &mut Run,
    telemetry: &mut [u8],
    len: &mut usize,
    overflow: &mut bool,
) -> tandem_kernel::TickReport {
    let mut hal = Parts::new(
        PlayerClock(&run.player),
        PlayerSensor(&run.player),
        PlayerJoints {
            player: &run.player,
            commands: heapless::Vec::new(),
        },
        PlayerHost {
            player: &run.player,
            sink: |t: &tandem_hal::msg::Telemetry| {
                let at = *len;
                let ok = telemetry.get_mut(at + 2..).and_then(|body| {
                    tandem_hal::record::telemetry_bytes(t, body)
                        .ok()
                        .map(|b| b.len())
                });
                match (ok, telemetry.get_mut(at..at + 2)) {
                    (Some(n), Some(prefix)) => {
                        prefix.copy_from_slice(&(n as u16).to_le_bytes());
                        *len = at + 2 + n;
                    }
                    _ => *overflow = true,
                }
            },
        },
    );
    run.kernel.tick(&mut hal)
}

#[inline(never)]
fn step(st: &mut State, telemetry: &mut [u8]) {
    if st.run.is_none() {
        init(&mut st.run);
        paint::paint();
    }
    let Some(run) = st.run.as_mut() else {
        return;
    };
    if run.done >= run.ticks {
        return;
    }
    let logs_before = logger::count();
    let sp_entry = cortex_m::register::msp::read() as usize;
    let t0 = SYST::get_current();
    let report = tick_once(run, telemetry, &mut st.len, &mut st.overflow);
    let t1 = SYST::get_current();
    let stats = &mut st.stats;
    let cost = elapsed(t0, t1, &mut stats.wrapped);
    if logger::count() != logs_before {
        stats.logged += 1;
    } else {
        let s = if report.slow_stage {
            &mut stats.slow
        } else {
            &mut stats.fast
        };
        s.0 += 1;
        s.1 += cost;
        s.2 = s.2.max(cost);
    }
    st.tick_stack = st.tick_stack.max(sp_entry.saturating_sub(paint::deepest()));
    run.done += 1;
    if run.done >= run.ticks {
        finish(st, telemetry);
    }
}

/// The end: check the playback, write the telemetry, print the budget, exit.
#[inline(never)]
fn finish(st: &mut State, telemetry: &[u8]) {
    let Some(run) = st.run.as_ref() else {
        fail("no run");
    };
    {
        let player = run.player.borrow();
        if player.error().is_some() || !player.finished() {
            fail("playback failed: the kernel asked for other calls than the recording holds");
        }
    }
    if st.overflow {
        fail("telemetry buffer full");
    }
    if semihost::write_file("telemetry.bin\0", telemetry.get(..st.len).unwrap_or(&[])).is_err() {
        fail("cannot write telemetry.bin over semihosting");
    }
    let insn = |counts: u64| counts * (1_000_000_000 / u64::from(BOARD.1));
    let mean = |(n, sum, _): (u64, u64, u64)| if n == 0 { 0 } else { sum / n };
    let stats = &st.stats;
    let calibration = calibrate();
    if let Ok(mut out) = hio::hstdout() {
        let _ = writeln!(
            out,
            "budget board=\"{}\" ticks={} fast_ticks={} fast_mean_insn={} fast_max_insn={} \
             slow_ticks={} slow_mean_insn={} slow_max_insn={} logged_ticks={} systick_wraps={} \
             tick_stack_bytes={} stack_bytes={} kernel_bytes={} telemetry_bytes={} \
             calibration_insn={}",
            BOARD.0,
            run.ticks,
            stats.fast.0,
            insn(mean(stats.fast)),
            insn(stats.fast.2),
            stats.slow.0,
            insn(mean(stats.slow)),
            insn(stats.slow.2),
            stats.logged,
            stats.wrapped,
            st.tick_stack,
            paint::used(),
            core::mem::size_of::<Kernel<Gantry, 4>>(),
            st.len,
            calibration,
        );
    }
    debug::exit(debug::EXIT_SUCCESS);
}

/// The measurement checked on a loop of known length: 10 000 iterations of
/// `nop; subs; bne` (30 000 instructions) read through the same SysTick
/// counts as a tick.
#[inline(never)]
fn calibrate() -> u64 {
    let t0 = SYST::get_current();
    let mut n: u32 = 10_000;
    // SAFETY: a counted loop of three instructions per iteration.
    unsafe {
        core::arch::asm!(
            "2:",
            "nop",
            "subs {n}, {n}, #1",
            "bne 2b",
            n = inout(reg) n,
            options(nomem, nostack)
        );
    }
    let _ = n;
    let t1 = SYST::get_current();
    let mut w = 0;
    elapsed(t0, t1, &mut w) * (1_000_000_000 / u64::from(BOARD.1))
}

#[entry]
fn main() -> ! {
    paint::paint();
    logger::init();
    let Some(mut core) = cortex_m::Peripherals::take() else {
        fail("peripherals taken twice")
    };
    core.SYST.set_clock_source(SystClkSource::Core);
    core.SYST.set_reload(RELOAD);
    core.SYST.clear_current();
    core.SYST.enable_counter();
    core.SYST.enable_interrupt();
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    if let Ok(mut e) = hio::hstderr() {
        let _ = writeln!(e, "tandem-firmware: panic: {info}");
    }
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

/// The `log` facade routed to semihosting stderr; counts its lines so the
/// budget leaves out ticks that logged (semihosting time is not the
/// kernel's).
mod logger {
    use core::fmt::Write as _;
    use core::sync::atomic::{AtomicU32, Ordering};
    use cortex_m_semihosting::hio;

    static LINES: AtomicU32 = AtomicU32::new(0);
    struct Semihost;
    static LOGGER: Semihost = Semihost;

    impl log::Log for Semihost {
        fn enabled(&self, m: &log::Metadata) -> bool {
            m.level() <= log::Level::Info
        }
        fn log(&self, r: &log::Record) {
            if self.enabled(r.metadata()) {
                LINES.fetch_add(1, Ordering::Relaxed);
                if let Ok(mut e) = hio::hstderr() {
                    let _ = writeln!(e, "[{}] {}", r.level(), r.args());
                }
            }
        }
        fn flush(&self) {}
    }

    /// Install the logger (Info and above).
    pub fn init() {
        if log::set_logger(&LOGGER).is_ok() {
            log::set_max_level(log::LevelFilter::Info);
        }
    }

    /// Lines logged so far.
    pub fn count() -> u32 {
        LINES.load(Ordering::Relaxed)
    }
}

/// Stack painting: fill the free RAM between the end of `.bss` and the
/// stack pointer with a pattern at start; the deepest overwritten word at
/// the end is the worst stack use (the main stack: `main`, the SysTick
/// handler and everything a tick calls).
mod paint {
    const PATTERN: u32 = 0xDEAD_BEEF;
    extern "C" {
        static __sheap: u32;
        static _stack_start: u32;
    }

    fn bounds() -> (usize, usize) {
        // Only the addresses of the linker symbols are taken.
        (
            core::ptr::addr_of!(__sheap) as usize,
            core::ptr::addr_of!(_stack_start) as usize,
        )
    }

    /// Paint from the end of `.bss` to 256 bytes below the current stack
    /// pointer.
    pub fn paint() {
        let (lo, _) = bounds();
        let sp = cortex_m::register::msp::read() as usize - 256;
        let mut p = (lo + 3) & !3;
        while p < sp {
            // SAFETY: [lo, sp) is free RAM between .bss and the live stack.
            unsafe { core::ptr::write_volatile(p as *mut u32, PATTERN) };
            p += 4;
        }
    }

    /// The lowest address the stack has reached since `paint`.
    pub fn deepest() -> usize {
        let (lo, hi) = bounds();
        let mut p = (lo + 3) & !3;
        // SAFETY: reads of the painted region.
        while p < hi && unsafe { core::ptr::read_volatile(p as *const u32) } == PATTERN {
            p += 4;
        }
        p
    }

    /// Bytes of stack used at the deepest point since `paint`, from the
    /// top of the stack.
    pub fn used() -> usize {
        bounds().1 - deepest()
    }
}
