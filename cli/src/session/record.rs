//! The records the session processes write (JSON lines, one object per
//! line) and their merge into [`tandem_sim::inproc::Record`]s for the metrics and
//! the report.
//!
//! - The kernel writes a [`KernelLine::Tick`] every `record_every` ticks
//!   (telemetry plus the `CLOCK_MONOTONIC` time the tick started), a
//!   [`KernelLine::Transition`] on every state change, and a
//!   [`KernelLine::End`] with its counters when it stops.
//! - The plant writes a [`PlantLine`] after every SYNC: the true state the
//!   kernel cannot see (object pose and velocity, the human's force, the
//!   partner's intended pose).
//!
//! Merging is on the kernel's clock, not the host's: each kernel tick gets
//! the plant's state after the last SYNC the kernel had sent before the tick
//! (the state that tick read back), matched by SYNC count — the kernel
//! records how many SYNCs its joint bus had sent, the plant how many it
//! handled. So a host stall of either process (which moves the monotonic
//! stamps, not the SYNC count) cannot pair a tick with the wrong plant
//! state, and cannot turn into a false stop of the partner; the kernel's
//! late and missed ticks report the stall (design §4, docs/sessions.md).

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::path::Path;
use tandem_hal::msg::Telemetry;
use tandem_sim::inproc::Record;

/// One line of the kernel's record.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub enum KernelLine {
    /// A recorded tick.
    Tick {
        /// `CLOCK_MONOTONIC` at the tick's start, ns.
        mono_ns: u64,
        /// SYNCs the joint bus had sent before this tick (the pairing key
        /// with the plant's [`PlantLine::sync`]).
        #[serde(default)]
        sync: u64,
        /// The kernel's telemetry of the tick.
        telemetry: Box<Telemetry>,
    },
    /// A state transition.
    Transition {
        /// Kernel time (tick × 1 ms), s.
        t: f64,
        /// The transition as text (`from -> to (reason)`, plus the bus's detail on a bus fault).
        text: String,
    },
    /// The kernel stopped.
    End {
        /// Ticks run.
        ticks: u64,
        /// Late ticks (started more than the tolerance after their slot).
        late_ticks: u32,
        /// Ticks missed (slots skipped, never caught up).
        missed_ticks: u32,
        /// Worst tick execution time, ns.
        exec_max_ns: u32,
        /// The joint bus's counters and any latched fault, as text.
        bus: String,
        /// The F/T node's counters, as text.
        ft: String,
        /// The host link's counters, as text.
        link: String,
        /// Every tick's execution time (not only the recorded ticks):
        /// `(ns, count)` per non-empty bucket of an HDR histogram (3
        /// significant digits; `ns` is the bucket's highest value). Empty in
        /// records of older versions.
        #[serde(default)]
        exec_histogram: Vec<(u64, u64)>,
        /// The counters by part (`kernel`, `joint bus`, `F/T sensor`, `host
        /// link`) as JSON objects, for the report's table. Null in records
        /// of older versions.
        #[serde(default)]
        counters: serde_json::Value,
        /// The signal that stopped the kernel (a protective stop), if one did.
        #[serde(default)]
        stopped_by: Option<String>,
    },
}

/// One line of the plant's record (after each SYNC's step).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct PlantLine {
    /// `CLOCK_MONOTONIC` when the SYNC was handled, ns.
    pub mono_ns: u64,
    /// SYNC count.
    pub sync: u64,
    /// Plant time, s.
    pub t: f64,
    /// Object pose (joint positions).
    pub pose: [f64; 4],
    /// Object velocity.
    pub velocity: [f64; 4],
    /// The human's force and yaw torque.
    pub human_force: [f64; 4],
    /// The partner's intended pose.
    pub intended: [f64; 4],
    /// The partner's intended velocity.
    pub intended_velocity: [f64; 4],
}

/// A JSON-lines writer.
pub struct LineWriter {
    out: std::io::BufWriter<std::fs::File>,
}

impl LineWriter {
    /// Create (truncate) `path`.
    pub fn create(path: &Path) -> Result<Self> {
        let f =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        Ok(LineWriter {
            out: std::io::BufWriter::with_capacity(1 << 20, f),
        })
    }

    /// Append one line.
    pub fn write<T: Serialize>(&mut self, line: &T) -> Result<()> {
        serde_json::to_writer(&mut self.out, line)?;
        self.out.write_all(b"\n")?;
        Ok(())
    }

    /// Flush to the file.
    pub fn flush(&mut self) -> Result<()> {
        self.out.flush()?;
        Ok(())
    }
}

/// A JSON-lines writer on its own thread, so that a real-time loop never
/// waits for the file system (a write can block for milliseconds when the
/// machine is busy writing elsewhere). [`Recorder::send`] never blocks: when
/// the queue is full the line is dropped and counted.
pub struct Recorder<T: Send + 'static> {
    tx: Option<std::sync::mpsc::SyncSender<T>>,
    worker: Option<std::thread::JoinHandle<Result<()>>>,
    dropped: u64,
}

impl<T: Send + 'static> Recorder<T> {
    /// Start writing to `path` (created or truncated), queueing up to `capacity` lines.
    pub fn spawn(path: &Path, capacity: usize) -> Result<Self>
    where
        T: Serialize,
    {
        let w = LineWriter::create(path)?;
        Self::spawn_with(
            capacity,
            (w, 0u64),
            |(w, n), line: T| {
                w.write(&line)?;
                *n += 1;
                if *n % 256 == 0 {
                    w.flush()?;
                }
                Ok(())
            },
            |(w, _)| w.flush(),
        )
    }

    /// The general form: the thread owns `state`, calls `handle` for each
    /// queued item and `end` once the queue is closed.
    pub fn spawn_with<S: Send + 'static>(
        capacity: usize,
        mut state: S,
        mut handle: impl FnMut(&mut S, T) -> Result<()> + Send + 'static,
        end: impl FnOnce(&mut S) -> Result<()> + Send + 'static,
    ) -> Result<Self> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<T>(capacity);
        let worker =
            std::thread::Builder::new()
                .name("recorder".into())
                .spawn(move || -> Result<()> {
                    for item in rx {
                        handle(&mut state, item)?;
                    }
                    end(&mut state)
                })?;
        Ok(Recorder {
            tx: Some(tx),
            worker: Some(worker),
            dropped: 0,
        })
    }

    /// Queue a line (dropped and counted if the queue is full).
    pub fn send(&mut self, line: T) {
        let full = match self.tx.as_ref() {
            Some(tx) => tx.try_send(line).is_err(),
            None => true,
        };
        if full {
            self.dropped += 1;
        }
    }

    /// Lines dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Write everything queued and close the file.
    pub fn finish(mut self) -> Result<u64> {
        drop(self.tx.take());
        match self.worker.take().map(|w| w.join()) {
            Some(Ok(r)) => r?,
            Some(Err(_)) => anyhow::bail!("the recorder thread panicked"),
            None => {}
        }
        Ok(self.dropped)
    }
}

/// Read a JSON-lines file. A last line cut short (a process killed while
/// writing) is dropped; any other bad line is an error naming it.
pub fn read_lines<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Vec<T>> {
    let f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let lines: Vec<String> = std::io::BufReader::new(f)
        .lines()
        .collect::<std::io::Result<_>>()
        .with_context(|| format!("reading {}", path.display()))?;
    let n = lines.len();
    let mut out = Vec::with_capacity(n);
    for (i, l) in lines.iter().enumerate() {
        match serde_json::from_str(l) {
            Ok(v) => out.push(v),
            Err(_) if i + 1 == n => break,
            Err(e) => anyhow::bail!("{}:{}: {e}", path.display(), i + 1),
        }
    }
    Ok(out)
}

/// What the kernel's record holds, split by kind.
#[derive(Debug, Default)]
pub struct KernelRecord {
    /// `(sync, telemetry)` of the recorded ticks: the SYNCs sent before
    /// the tick, and its telemetry.
    pub ticks: Vec<(u64, Telemetry)>,
    /// Transitions as report text (`t = …  from -> to (reason)`).
    pub transitions: Vec<String>,
    /// The end summary, if the kernel got to write it.
    pub end: Option<KernelLine>,
}

impl KernelRecord {
    /// Split the lines.
    pub fn from_lines(lines: Vec<KernelLine>) -> Self {
        let mut r = KernelRecord::default();
        for l in lines {
            match l {
                KernelLine::Tick {
                    sync, telemetry, ..
                } => r.ticks.push((sync, *telemetry)),
                KernelLine::Transition { t, text } => {
                    r.transitions.push(format!("t = {t:7.3} s  {text}"));
                }
                end @ KernelLine::End { .. } => r.end = Some(end),
            }
        }
        r
    }
}

/// Join the kernel's ticks `(sync, telemetry)` with the plant's truth: each
/// tick takes the plant line of the last SYNC sent before it (the newest
/// line with `sync` at most the tick's; the first line, for ticks before the
/// plant's first SYNC). `t` is the kernel's time, tick × 1 ms. Host time
/// (the monotonic stamps) plays no part.
pub fn merge(kernel: &[(u64, Telemetry)], plant: &[PlantLine]) -> Vec<Record> {
    let mut j = 0usize;
    kernel
        .iter()
        .map(|(sync, tel)| {
            while plant.get(j + 1).is_some_and(|p| p.sync <= *sync) {
                j += 1;
            }
            let p = plant.get(j);
            Record {
                t: tel.tick as f64 * tandem_kernel::TICK_PERIOD_S,
                telemetry: *tel,
                pose: p.map_or(tel.x_meas, |p| p.pose),
                velocity: p.map_or([0.0; 4], |p| p.velocity),
                human_force: p.map_or([0.0; 4], |p| p.human_force),
                intended: p.map_or(tel.x_meas, |p| p.intended),
                intended_velocity: p.map_or([0.0; 4], |p| p.intended_velocity),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant(sync: u64, x: f64) -> PlantLine {
        PlantLine {
            mono_ns: sync * 1_000_000,
            sync,
            t: 0.0,
            pose: [x, 0.0, 0.0, 0.0],
            velocity: [0.0; 4],
            human_force: [0.0; 4],
            intended: [0.0; 4],
            intended_velocity: [0.0; 4],
        }
    }

    fn tick(tick: u64) -> Telemetry {
        Telemetry {
            tick,
            ..Telemetry::default()
        }
    }

    #[test]
    fn merge_takes_the_plant_line_of_the_last_sync_before_each_tick() {
        let p = [plant(1, 1.0), plant(2, 2.0), plant(3, 3.0)];
        let k = [(0, tick(0)), (2, tick(1)), (2, tick(2)), (9, tick(3))];
        let r = merge(&k, &p);
        let xs: Vec<f64> = r.iter().map(|r| r.pose[0]).collect();
        assert_eq!(xs, [1.0, 2.0, 2.0, 3.0]);
        assert_eq!(r[2].t, 0.002);
    }

    #[test]
    fn a_host_stall_does_not_shift_the_pairing() {
        // The plant stalls 14 ms after SYNC 5 and then works off the SYNCs
        // that queued up: its stamps bunch, its SYNC count does not. Pairing
        // by stamp would give ticks 6..19 the state of SYNC 5 (a "stop").
        let mut p: Vec<PlantLine> = (1..=30).map(|s| plant(s, s as f64)).collect();
        for l in p.iter_mut().filter(|l| l.sync > 5 && l.sync <= 20) {
            l.mono_ns = 20_000_000 + l.sync * 1000;
        }
        let k: Vec<(u64, Telemetry)> = (0..30).map(|i| (i, tick(i))).collect();
        let r = merge(&k, &p);
        for (i, rec) in r.iter().enumerate().skip(1) {
            assert_eq!(rec.pose[0], i as f64, "tick {i}");
        }
    }

    #[test]
    fn a_cut_last_line_is_dropped_and_others_are_errors() {
        let dir = std::env::temp_dir().join(format!("tandem-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.jsonl");
        let mut w = LineWriter::create(&path).unwrap();
        w.write(&plant(1, 1.0)).unwrap();
        w.write(&plant(2, 2.0)).unwrap();
        w.flush().unwrap();
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("{\"mono_ns\": 3, \"sy");
        std::fs::write(&path, &text).unwrap();
        let lines: Vec<PlantLine> = read_lines(&path).unwrap();
        assert_eq!(lines.len(), 2);
        let bad = text.replacen("{\"mono_ns\":1", "{\"mono_ns\":\"x\"", 1);
        std::fs::write(&path, bad).unwrap();
        let e = read_lines::<PlantLine>(&path).unwrap_err().to_string();
        assert!(e.contains(":1:"), "{e}");
        let tel = KernelLine::Tick {
            mono_ns: 5,
            sync: 4,
            telemetry: Box::new(tick(7)),
        };
        let back: KernelLine = serde_json::from_str(&serde_json::to_string(&tel).unwrap()).unwrap();
        assert!(
            matches!(back, KernelLine::Tick { mono_ns: 5, sync: 4, telemetry } if telemetry.tick == 7)
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
