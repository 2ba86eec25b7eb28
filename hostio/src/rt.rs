//! The real-time settings of the measuring thread, through `libc`, each
//! with its outcome (applied, or the reason it was refused).
//!
//! A deployment of the kernel loop on Linux does the same, in this order:
//! CPU affinity, `SCHED_FIFO` at a fixed priority, timer slack 1 ns (only
//! matters if `SCHED_FIFO` was refused), `/dev/cpu_dma_latency` held at 0
//! (no deep C-states), `mlockall(MCL_CURRENT | MCL_FUTURE)` and a prefaulted
//! stack, then an absolute-time `clock_nanosleep` loop.

use serde::Serialize;
use std::fs::File;
use std::io::Write;

/// The outcome of one real-time setting.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Setting {
    /// What was asked (e.g. `SCHED_FIFO priority 80`).
    pub name: String,
    /// True when it was applied.
    pub applied: bool,
    /// What happened (`ok`, `not requested`, or the error and its meaning).
    pub detail: String,
    /// True when a refusal of this setting makes the figures non-real-time.
    pub essential: bool,
}

impl Setting {
    fn ok(name: String, essential: bool) -> Self {
        Self {
            name,
            applied: true,
            detail: "ok".into(),
            essential,
        }
    }
    fn refused(name: String, detail: String, essential: bool) -> Self {
        Self {
            name,
            applied: false,
            detail,
            essential,
        }
    }
}

/// `errno` of the last failed call as a readable error.
fn last_os_error() -> std::io::Error {
    std::io::Error::last_os_error()
}

/// Explain an error number for the settings that need privileges.
fn explain(err: &std::io::Error, what: &str) -> String {
    let hint = match err.raw_os_error() {
        Some(libc::EPERM) => format!(
            " — {what} needs root, CAP_SYS_NICE, or an RLIMIT_RTPRIO ≥ the priority (`ulimit -r`, /etc/security/limits.conf `rtprio`)"
        ),
        Some(libc::ENOMEM) | Some(libc::EAGAIN) if what == "mlockall" => {
            " — RLIMIT_MEMLOCK is too small (`ulimit -l`) or CAP_IPC_LOCK is missing".to_string()
        }
        Some(libc::EINVAL) if what == "affinity" => " — no such online CPU".to_string(),
        Some(libc::EACCES) | Some(libc::ENOENT) if what == "cpu_dma_latency" => {
            " — needs root (write access to /dev/cpu_dma_latency)".to_string()
        }
        _ => String::new(),
    };
    format!("{err}{hint}")
}

/// Pin the calling thread to one CPU.
pub fn set_affinity(cpu: Option<usize>) -> Setting {
    let Some(cpu) = cpu else {
        return Setting {
            name: "CPU affinity".into(),
            applied: false,
            detail: "not requested".into(),
            essential: false,
        };
    };
    let name = format!("CPU affinity {cpu}");
    if cpu >= libc::CPU_SETSIZE as usize {
        return Setting::refused(name, format!("CPU {cpu} ≥ CPU_SETSIZE"), false);
    }
    // SAFETY: cpu_set_t is plain data; CPU_SET is bounds-checked above;
    // sched_setaffinity reads `size_of::<cpu_set_t>()` bytes of `set`.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Setting::ok(name, false)
    } else {
        Setting::refused(name, explain(&last_os_error(), "affinity"), false)
    }
}

/// Switch the calling thread to `SCHED_FIFO` at `priority`.
pub fn set_fifo(priority: i32) -> Setting {
    let name = format!("SCHED_FIFO priority {priority}");
    // SAFETY: plain calls on the current thread with a valid sched_param.
    let (min, max) = unsafe {
        (
            libc::sched_get_priority_min(libc::SCHED_FIFO),
            libc::sched_get_priority_max(libc::SCHED_FIFO),
        )
    };
    if priority < min || priority > max {
        return Setting::refused(name, format!("priority outside {min}..={max}"), true);
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pthread_self() is the calling thread; param outlives the call.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Setting::ok(name, true)
    } else {
        Setting::refused(
            name,
            explain(&std::io::Error::from_raw_os_error(rc), "SCHED_FIFO"),
            true,
        )
    }
}

/// Set the nice value of process `pid` (0: the calling process) — a
/// stronger claim on the CPU under normal scheduling (`SCHED_OTHER`), e.g.
/// for a camera pipeline that shares a loaded machine with the kernel.
/// Lowering it below 0 needs root or CAP_SYS_NICE.
pub fn set_nice(pid: u32, nice: i32) -> Setting {
    let name = format!("nice {nice} for PID {pid}");
    // SAFETY: a plain system call with integer arguments.
    let rc = unsafe { libc::setpriority(libc::PRIO_PROCESS, libc::id_t::from(pid), nice) };
    if rc == 0 {
        Setting::ok(name, false)
    } else {
        let e = last_os_error();
        let detail = match e.raw_os_error() {
            Some(libc::EPERM) | Some(libc::EACCES) => {
                format!("{e} — a negative nice value needs root or CAP_SYS_NICE")
            }
            _ => e.to_string(),
        };
        Setting::refused(name, detail, false)
    }
}

/// Switch the calling thread back to normal scheduling (`SCHED_OTHER`), e.g.
/// when a real-time loop is asked to stop and must not keep the CPU.
pub fn set_normal() -> Setting {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pthread_self() is the calling thread; param outlives the call.
    let rc =
        unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &param) };
    if rc == 0 {
        Setting::ok("SCHED_OTHER".to_string(), true)
    } else {
        Setting::refused(
            "SCHED_OTHER".to_string(),
            explain(&std::io::Error::from_raw_os_error(rc), "SCHED_OTHER"),
            true,
        )
    }
}

/// Set the calling thread's timer slack to 1 ns (the default 50 µs delays
/// every wake-up of a non-real-time thread; `SCHED_FIFO` threads ignore it).
pub fn set_timer_slack() -> Setting {
    let name = "timer slack 1 ns".to_string();
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument.
    let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
    if rc == 0 {
        Setting::ok(name, false)
    } else {
        Setting::refused(name, last_os_error().to_string(), false)
    }
}

/// Hold `/dev/cpu_dma_latency` at 0 µs while the returned file is open
/// (the PM QoS request cyclictest makes too).
pub fn hold_cpu_dma_latency() -> (Setting, Option<File>) {
    let name = "/dev/cpu_dma_latency = 0 µs".to_string();
    let result = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .and_then(|mut f| f.write_all(&0i32.to_ne_bytes()).map(|()| f));
    match result {
        Ok(f) => (Setting::ok(name, false), Some(f)),
        Err(e) => (
            Setting::refused(name, explain(&e, "cpu_dma_latency"), false),
            None,
        ),
    }
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
pub fn lock_memory() -> Setting {
    let name = "mlockall(MCL_CURRENT | MCL_FUTURE)".to_string();
    // SAFETY: mlockall has no memory-safety preconditions.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        Setting::ok(name, true)
    } else {
        Setting::refused(name, explain(&last_os_error(), "mlockall"), true)
    }
}

/// Undo [`lock_memory`] (after the measured loop, before anything allocates
/// freely again).
pub fn unlock_memory() {
    // SAFETY: munlockall has no preconditions.
    unsafe {
        libc::munlockall();
    }
}

/// Bytes of stack [`prefault_stack`] touches.
pub const PREFAULT_BYTES: usize = 256 * 1024;

/// Touch [`PREFAULT_BYTES`] of the calling thread's stack so that the loop
/// never page-faults on it.
#[inline(never)]
pub fn prefault_stack() -> Setting {
    let mut buf = [0u8; PREFAULT_BYTES];
    for i in (0..PREFAULT_BYTES).step_by(4096) {
        if let Some(b) = buf.get_mut(i) {
            // SAFETY: `b` is a valid, aligned &mut u8.
            unsafe { std::ptr::write_volatile(b, 1) };
        }
    }
    std::hint::black_box(&buf);
    Setting::ok(
        format!("stack prefaulted ({} KiB)", PREFAULT_BYTES / 1024),
        false,
    )
}

/// `CLOCK_MONOTONIC` now, ns ([`crate::link::monotonic_now`]).
#[inline]
pub fn now_ns() -> u64 {
    crate::link::monotonic_now().as_nanos()
}

/// Sleep until `CLOCK_MONOTONIC` reaches `deadline_ns` (absolute time:
/// `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`), resuming after
/// signals. Returns at once when the deadline has passed.
#[inline]
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: ts is valid; the remainder pointer may be null for TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// The scheduling policy of the calling thread, as a name (for the report).
pub fn current_policy() -> &'static str {
    // SAFETY: sched_getscheduler(0) queries the calling thread.
    match unsafe { libc::sched_getscheduler(0) } {
        libc::SCHED_FIFO => "SCHED_FIFO",
        libc::SCHED_RR => "SCHED_RR",
        libc::SCHED_OTHER => "SCHED_OTHER",
        libc::SCHED_BATCH => "SCHED_BATCH",
        libc::SCHED_IDLE => "SCHED_IDLE",
        _ => "unknown",
    }
}
