//! One session, one lifetime: what makes the processes of a `tandem run`
//! end with it, and what makes its resources go with them (docs/sessions.md,
//! "Lifetime and signals").
//!
//! - [`Interrupt`]: SIGINT, SIGTERM and SIGHUP to `tandem run` are recorded
//!   (the signal's number), not fatal; the orchestration stops the session
//!   in order and the run exits `128 + signal`.
//! - [`child_setup`]: every child is started in the session's own process
//!   group (so a Ctrl-C at the terminal reaches only `tandem run`, which
//!   stops the children in order, and the whole group can be signalled at
//!   once) with `PR_SET_PDEATHSIG`, so it dies with `tandem run` whatever
//!   kills it (SIGKILL included).
//! - [`stop_signal`] and [`exit_guard`] (in the children): a stop signal ends
//!   the child's loop; if the child has not exited a moment later, it exits
//!   anyway.
//! - [`BusClaim`] and [`sweep_stale`]: a shared-memory bus is claimed with a
//!   lock file holding the owner's PID (a second session on the same bus is
//!   refused, naming that PID) and removed at the end; the buses and iceoryx2
//!   resources of sessions whose process is gone are removed at the next start.

use anyhow::{Context, Result};
use std::os::fd::AsRawFd;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tandem_hostio::link::config as iox;

/// The signals that stop a session (and a session process).
pub const STOP_SIGNALS: [i32; 3] = [libc::SIGINT, libc::SIGTERM, libc::SIGHUP];

/// The name of a signal (`SIGTERM`), or `signal N`.
pub fn signal_name(sig: i32) -> String {
    match sig {
        libc::SIGINT => "SIGINT".into(),
        libc::SIGTERM => "SIGTERM".into(),
        libc::SIGHUP => "SIGHUP".into(),
        libc::SIGKILL => "SIGKILL".into(),
        libc::SIGSEGV => "SIGSEGV".into(),
        libc::SIGABRT => "SIGABRT".into(),
        libc::SIGQUIT => "SIGQUIT".into(),
        libc::SIGPIPE => "SIGPIPE".into(),
        n => format!("signal {n}"),
    }
}

/// The stop signal a process received, if any (0 = none yet).
#[derive(Debug, Clone, Default)]
pub struct Interrupt(Arc<AtomicUsize>);

impl Interrupt {
    /// Record SIGINT, SIGTERM and SIGHUP from now on (instead of their
    /// default action, or the SIG_IGN a background job inherits).
    pub fn install() -> Result<Self> {
        let flag = Arc::new(AtomicUsize::new(0));
        for sig in STOP_SIGNALS {
            signal_hook::flag::register_usize(sig, Arc::clone(&flag), sig as usize)
                .with_context(|| format!("installing the handler of {}", signal_name(sig)))?;
        }
        Ok(Interrupt(flag))
    }

    /// The signal received, if any.
    pub fn signal(&self) -> Option<i32> {
        match self.0.load(Ordering::Relaxed) {
            0 => None,
            s => Some(s as i32),
        }
    }

    /// Whether a stop signal arrived.
    pub fn is_set(&self) -> bool {
        self.signal().is_some()
    }
}

/// The stop signal of a session child: [`Interrupt::install`] plus an
/// [`exit_guard`] of `grace`.
pub fn stop_signal(grace: Duration) -> Result<Interrupt> {
    let i = Interrupt::install()?;
    exit_guard(&i, grace);
    Ok(i)
}

/// Exit the process (status `128 + signal`) if it is still running `grace`
/// after a stop signal: a child whose loop is blocked (bus start-up, a
/// wait) must still end with its session.
pub fn exit_guard(interrupt: &Interrupt, grace: Duration) {
    let i = interrupt.clone();
    let _ = std::thread::Builder::new()
        .name("exit-guard".into())
        .spawn(move || loop {
            if let Some(sig) = i.signal() {
                std::thread::sleep(grace);
                eprintln!(
                    "{}: still running {grace:?} after {}; exiting",
                    std::env::args().nth(1).unwrap_or_default(),
                    signal_name(sig)
                );
                std::process::exit(128 + sig);
            }
            std::thread::sleep(Duration::from_millis(10));
        });
}

/// Prepare `cmd` as a child of this session: in process group `group` (0:
/// a new group led by the child) and with `death_signal` delivered to it
/// when this process dies (`PR_SET_PDEATHSIG`; a child whose parent died
/// before the call exits at once). Linux sends the death signal when the
/// *thread* that spawned the child ends, so spawn from a thread that lives
/// as long as the session (`tandem run`: the main thread).
pub fn child_setup(cmd: &mut Command, group: u32, death_signal: i32) {
    use std::os::unix::process::CommandExt;
    cmd.process_group(group as i32);
    // SAFETY: getpid at fork time of the parent; the closure runs in the
    // forked child before exec and calls only async-signal-safe functions
    // (prctl, getppid, _exit), allocating nothing.
    let parent = unsafe { libc::getpid() };
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                death_signal as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                libc::_exit(128 + death_signal);
            }
            Ok(())
        });
    }
}

/// Send `sig` to every process of group `group` (no-op for 0).
pub fn signal_group(group: u32, sig: i32) {
    if group > 0 {
        // SAFETY: killpg(2) with a valid signal number; an empty group is ESRCH.
        unsafe {
            libc::killpg(group as libc::pid_t, sig);
        }
    }
}

/// Whether any process of group `group` still exists.
pub fn group_alive(group: u32) -> bool {
    // SAFETY: signal 0 only checks for existence and permission.
    group > 0
        && (unsafe { libc::killpg(group as libc::pid_t, 0) } == 0
            || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM))
}

/// Whether process `pid` exists.
pub fn pid_alive(pid: u32) -> bool {
    let Ok(p) = libc::pid_t::try_from(pid) else {
        return false;
    };
    // SAFETY: signal 0 only checks for existence and permission.
    p > 0
        && (unsafe { libc::kill(p, 0) } == 0
            || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM))
}

/// The lock file of shared-memory bus `name`: `/dev/shm/tandem-bus-NAME.owner`.
pub fn owner_path(name: &str) -> PathBuf {
    let bus = tandem_hostio::bus::shm::path_for(name);
    let mut s = bus.into_os_string();
    s.push(".owner");
    PathBuf::from(s)
}

/// A session's claim on a shared-memory bus: the bus's lock file, locked
/// (`flock`) and holding this process's PID, for as long as the session
/// runs. Dropping it removes the bus and the lock file.
#[derive(Debug)]
pub struct BusClaim {
    lock: Option<std::fs::File>,
    lock_path: PathBuf,
    bus_path: PathBuf,
}

/// Why a bus could not be claimed.
#[derive(Debug)]
pub enum ClaimError {
    /// Another live session holds it.
    InUse {
        /// The bus name.
        name: String,
        /// The owner's PID, if it could be read.
        pid: Option<u32>,
    },
    /// The lock file could not be made.
    Io(String),
}

impl std::fmt::Display for ClaimError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ClaimError::InUse { name, pid } => write!(
                f,
                "--bus shm:{name}: the bus is in use by another tandem session ({}); give another name or let it end",
                pid.map_or("owner PID unknown".into(), |p| format!("PID {p}"))
            ),
            ClaimError::Io(e) => f.write_str(e),
        }
    }
}

impl std::error::Error for ClaimError {}

fn try_lock(f: &std::fs::File) -> bool {
    // SAFETY: flock(2) on an open file descriptor we own.
    unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) == 0 }
}

/// The file at `path` is the one open as `f` (not unlinked or replaced).
fn same_file(f: &std::fs::File, path: &Path) -> bool {
    match (f.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
        _ => false,
    }
}

impl BusClaim {
    /// Claim bus `name`. A bus file left by a session that is gone is
    /// removed first (the session starts on an empty bus).
    pub fn claim(name: &str) -> Result<Self, ClaimError> {
        let lock_path = owner_path(name);
        let bus_path = tandem_hostio::bus::shm::path_for(name);
        let io = |e: std::io::Error| {
            ClaimError::Io(format!(
                "creating the lock file {}: {e}",
                lock_path.display()
            ))
        };
        for _ in 0..10 {
            let mut f = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&lock_path)
                .map_err(io)?;
            if !try_lock(&f) {
                let pid = std::fs::read_to_string(&lock_path)
                    .ok()
                    .and_then(|t| t.trim().parse().ok());
                return Err(ClaimError::InUse {
                    name: name.into(),
                    pid,
                });
            }
            // A sweep of another process may have removed the file between
            // our open and our lock: then lock the new one.
            if !same_file(&f, &lock_path) {
                continue;
            }
            let _ = std::fs::remove_file(&bus_path);
            use std::io::{Seek, Write};
            f.set_len(0).map_err(io)?;
            f.seek(std::io::SeekFrom::Start(0)).map_err(io)?;
            write!(f, "{}", std::process::id()).map_err(io)?;
            return Ok(BusClaim {
                lock: Some(f),
                lock_path,
                bus_path,
            });
        }
        Err(ClaimError::Io(format!(
            "{}: could not be locked (it keeps changing)",
            lock_path.display()
        )))
    }
}

impl Drop for BusClaim {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.bus_path);
        let _ = std::fs::remove_file(&self.lock_path);
        drop(self.lock.take());
    }
}

/// The PID in a session instance name `run-<PID>-<k>`.
fn instance_pid(instance: &str) -> Option<u32> {
    let rest = instance.strip_prefix("run-")?;
    let (pid, k) = rest.split_once('-')?;
    k.parse::<u32>().ok()?;
    pid.parse().ok()
}

/// Remove what sessions that are gone left behind: shared-memory buses whose
/// lock file is not held by a live session (or, without a lock file, named
/// after a `tandem run` PID that no longer exists), and the iceoryx2
/// resources (`/dev/shm/tandem_run-<PID>-<k>_…`, the session's root folder)
/// of sessions whose `tandem run` PID no longer exists. Returns one line per
/// session cleaned.
pub fn sweep_stale() -> Vec<String> {
    let mut notes = Vec::new();
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return notes;
    };
    let names: Vec<String> = dir
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    let mut instances = std::collections::BTreeSet::new();
    for n in &names {
        if let Some(bus) = n.strip_prefix("tandem-bus-") {
            if let Some(bus) = bus.strip_suffix(".owner") {
                let p = Path::new("/dev/shm").join(n);
                let Ok(f) = std::fs::OpenOptions::new().read(true).write(true).open(&p) else {
                    continue;
                };
                if try_lock(&f) && same_file(&f, &p) {
                    let pid = std::fs::read_to_string(&p).unwrap_or_default();
                    let _ = std::fs::remove_file(tandem_hostio::bus::shm::path_for(bus));
                    let _ = std::fs::remove_file(&p);
                    notes.push(format!(
                        "removed the shared-memory bus shm:{bus} of a tandem session that is gone (PID {})",
                        pid.trim()
                    ));
                }
            } else if let Some(inst) = bus.strip_prefix("tandem-") {
                let has_owner = names.iter().any(|m| *m == format!("{n}.owner"));
                if let Some(pid) = instance_pid(inst).filter(|p| !has_owner && !pid_alive(*p)) {
                    let _ = std::fs::remove_file(Path::new("/dev/shm").join(n));
                    notes.push(format!(
                        "removed the shared-memory bus shm:tandem-{inst} of a tandem session that is gone (PID {pid})"
                    ));
                }
            }
        } else if let Some(rest) = n.strip_prefix(iox::RESOURCE_PREFIX) {
            // tandem_run-<PID>-<k>_…
            if let Some((inst, _)) = rest.split_once('_') {
                if instance_pid(inst).is_some() {
                    instances.insert(inst.to_owned());
                }
            }
        }
    }
    // Session root folders whose files in /dev/shm are already gone.
    if let Ok(base) = tandem_hostio::link::IpcConfig::builtin_iceoryx() {
        let root = iox::session_root(&base, "x");
        if let Some(parent) = root.parent() {
            if let Ok(dir) = std::fs::read_dir(parent) {
                for e in dir.flatten() {
                    let n = e.file_name().to_string_lossy().into_owned();
                    if let Some(inst) = n.strip_prefix(iox::RESOURCE_PREFIX) {
                        if instance_pid(inst).is_some() {
                            instances.insert(inst.to_owned());
                        }
                    }
                }
            }
        }
        for inst in instances {
            let Some(pid) = instance_pid(&inst).filter(|p| !pid_alive(*p)) else {
                continue;
            };
            let cfg = tandem_hostio::link::IpcConfig::with_iceoryx(&inst, base.clone())
                .and_then(|c| c.for_session(&inst));
            if let Ok(cfg) = cfg {
                let removed = iox::remove_session_resources(&cfg);
                if !removed.is_empty() {
                    notes.push(format!(
                        "removed {} iceoryx2 resource(s) of tandem session {inst} that is gone (PID {pid})",
                        removed.len()
                    ));
                }
            }
        }
    }
    notes
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instance_names_give_their_pid() {
        assert_eq!(instance_pid("run-123-0"), Some(123));
        assert_eq!(instance_pid("run-123"), None);
        assert_eq!(instance_pid("probe-9"), None);
    }

    #[test]
    fn a_bus_is_claimed_once_and_the_second_claim_names_the_owner() {
        let name = format!("claim-test-{}", std::process::id());
        let a = BusClaim::claim(&name).unwrap();
        // flock locks are per open file: a second open in this process conflicts too.
        let e = BusClaim::claim(&name).unwrap_err().to_string();
        assert!(e.contains(&format!("PID {}", std::process::id())), "{e}");
        std::fs::write(tandem_hostio::bus::shm::path_for(&name), b"x").unwrap();
        drop(a);
        assert!(!owner_path(&name).exists());
        assert!(!tandem_hostio::bus::shm::path_for(&name).exists());
    }

    #[test]
    fn a_lock_file_nobody_holds_is_stale_and_swept() {
        let name = format!("stale-test-{}", std::process::id());
        std::fs::write(owner_path(&name), b"999999").unwrap();
        std::fs::write(tandem_hostio::bus::shm::path_for(&name), b"x").unwrap();
        let notes = sweep_stale();
        assert!(
            notes
                .iter()
                .any(|n| n.contains(&name) && n.contains("999999")),
            "{notes:?}"
        );
        assert!(!owner_path(&name).exists());
        assert!(!tandem_hostio::bus::shm::path_for(&name).exists());
    }
}
