//! Shared helpers of the multi-process host-link tests: real `tandem`
//! processes, a kernel-side consumer loop in the test process, unique
//! instances per test (so tests run in parallel), bounded waits everywhere.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant as StdInstant};
use tandem_hal::msg::{
    HostMessage, OperatorCommand, PlannerMessage, Telemetry, VisionSummary, TELEMETRY_VERSION,
};
use tandem_hal::HostLink;
use tandem_hostio::link::{HostLinkConfig, IoxHostLink, IpcConfig, LinkError};

/// A unique instance name for this test.
pub fn instance(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "{tag}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// A `tandem` child process, SIGKILLed when dropped.
pub struct Proc {
    pub child: Child,
    pub stderr: Option<mpsc::Receiver<String>>,
    pub stdout: Option<mpsc::Receiver<String>>,
}

fn lines<R: std::io::Read + Send + 'static>(r: R) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(r).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// Spawn `tandem ARGS…` with `--instance` and optional extra env.
pub fn tandem(args: &[&str], env: &[(&str, &str)]) -> Proc {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tandem"));
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    cmd.env("RUST_LOG", "info");
    for (k, v) in env {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().expect("spawn tandem");
    let stderr = child.stderr.take().map(lines);
    let stdout = child.stdout.take().map(lines);
    Proc {
        child,
        stderr,
        stdout,
    }
}

impl Proc {
    /// SIGKILL (std's `Child::kill` sends SIGKILL on Unix) and reap.
    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
    /// Wait for the exit, at most `timeout`; kills on timeout.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let t0 = StdInstant::now();
        while t0.elapsed() < timeout {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        self.kill9();
        None
    }
    /// Every stdout line so far.
    pub fn stdout_lines(&self) -> Vec<String> {
        self.stdout
            .as_ref()
            .map(|r| r.try_iter().collect())
            .unwrap_or_default()
    }
    /// Every stderr line so far.
    pub fn stderr_lines(&self) -> Vec<String> {
        self.stderr
            .as_ref()
            .map(|r| r.try_iter().collect())
            .unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill9();
    }
}

/// The kernel side in the test process: the host link polled every ~1 ms
/// with a telemetry sample published per tick.
pub struct Consumer {
    pub link: IoxHostLink,
    pub vision: Vec<(StdInstant, VisionSummary)>,
    pub plans: Vec<(StdInstant, PlannerMessage)>,
    pub operator: Vec<OperatorCommand>,
    pub rejected: Vec<LinkError>,
    pub errors: Vec<LinkError>,
    pub tick: u64,
}

impl Consumer {
    pub fn open(ipc: &IpcConfig) -> Self {
        let link = IoxHostLink::open(ipc, HostLinkConfig::default()).expect("open host link");
        Consumer {
            link,
            vision: vec![],
            plans: vec![],
            operator: vec![],
            rejected: vec![],
            errors: vec![],
            tick: 0,
        }
    }

    /// One 1 kHz tick: drain the link (bounded), publish telemetry.
    pub fn tick(&mut self) {
        self.link.begin_tick();
        for _ in 0..64 {
            match self.link.poll() {
                Ok(Some(HostMessage::Vision(v))) => self.vision.push((StdInstant::now(), v)),
                Ok(Some(HostMessage::Plan(p))) => self.plans.push((StdInstant::now(), p)),
                Ok(Some(HostMessage::Operator(o))) => self.operator.push(o),
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(e @ LinkError::Rejected { .. }) => self.rejected.push(e),
                Err(e) => {
                    self.errors.push(e);
                    break;
                }
            }
        }
        let t = Telemetry {
            version: TELEMETRY_VERSION,
            tick: self.tick,
            stamp: tandem_hostio::link::monotonic_now(),
            host_rejects: self.rejected.len() as u32,
            ..Telemetry::default()
        };
        self.link
            .publish(&t)
            .expect("publish never fails on a full transport");
        self.tick += 1;
        std::thread::sleep(Duration::from_millis(1));
    }

    /// Tick for `d`.
    pub fn pump_for(&mut self, d: Duration) {
        let t0 = StdInstant::now();
        while t0.elapsed() < d {
            self.tick();
        }
    }

    /// Tick until `done` or `timeout`; returns whether `done` became true.
    pub fn pump_until(
        &mut self,
        timeout: Duration,
        mut done: impl FnMut(&Consumer) -> bool,
    ) -> bool {
        let t0 = StdInstant::now();
        while t0.elapsed() < timeout {
            if done(self) {
                return true;
            }
            self.tick();
        }
        done(self)
    }
}

/// Wrapped angular distance in [0, π].
pub fn angle_dist(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(2.0 * std::f64::consts::PI);
    d.min(2.0 * std::f64::consts::PI - d)
}
