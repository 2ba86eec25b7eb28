//! Bus-load budget: worst-case bits and time per control cycle.
//!
//! Classic CAN, 11-bit identifier, worst-case bit stuffing and the 3-bit
//! interframe space (design §9):
//!
//! ```text
//! bits = 47 + 8n + ⌊(34 + 8n − 1)/4⌋          n = payload bytes (0…8)
//! ```
//!
//! 34 + 8n bits (SOF to CRC) are subject to stuffing, at worst one stuff bit
//! per 4 bits after the first; 47 is the fixed overhead including the CRC
//! delimiter, ACK, EOF and interframe space. 135 bits for 8 bytes, 55 for a
//! SYNC.
//!
//! CAN FD (ISO 11898-1:2015), 11-bit identifier, bit-rate switch on:
//!
//! ```text
//! arbitration phase (nominal rate): SOF, ID(11), RRS, IDE, FDF, res, BRS = 17 bits
//!                                   + ⌊(17 − 1)/4⌋ = 4 stuff bits
//!                                   + CRC delimiter, ACK, ACK delimiter, EOF(7), IFS(3) = 13 bits
//! data phase (data rate):           ESI, DLC(4), 8n data bits
//!                                   + ⌊(22 + 8n − 1)/4⌋ − 4 dynamic stuff bits
//!                                   + stuff count (4) + CRC (17 for n ≤ 16, else 21)
//!                                   + fixed stuff bits (6 for CRC17, 7 for CRC21)
//! ```
//!
//! The 22 + 8n bits from SOF to the end of the data field are dynamically
//! stuffed; the stuff bits of the arbitration phase are counted at the slower
//! nominal rate (the worst case). Without bit-rate switching both phases run
//! at the nominal rate. `n` must be a valid CAN FD length (0–8, 12, 16, 20,
//! 24, 32, 48, 64); other sizes are rounded up, as the controller pads them.
//!
//! A frame sent every `period_cycles` cycles contributes 1/period of its time
//! to each cycle (heartbeats). Load = time per cycle / cycle time.

use serde::Deserialize;
use std::fmt::Write as _;

/// Frame format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// Classic CAN 2.0A.
    Classic,
    /// CAN FD (with bit-rate switch if the bus has a data bit rate).
    Fd,
}

/// The bus.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusSpec {
    /// Interface the configuration is for (documentation; e.g. "vcan0").
    #[serde(default)]
    pub interface: Option<String>,
    /// Nominal (arbitration) bit rate, bit/s.
    pub nominal_bitrate: f64,
    /// CAN FD data-phase bit rate, bit/s; absent = classic CAN bus.
    #[serde(default)]
    pub data_bitrate: Option<f64>,
    /// Control cycle rate, Hz.
    pub cycle_hz: f64,
}

/// One periodic frame (or `count` identical frames, one per node).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameSpec {
    /// Name for the report.
    pub name: String,
    /// Payload bytes.
    pub bytes: usize,
    /// Classic or FD.
    pub format: Format,
    /// How many such frames (e.g. one per joint).
    #[serde(default = "one")]
    pub count: u32,
    /// Sent once every this many cycles.
    #[serde(default = "one")]
    pub period_cycles: u32,
}

fn one() -> u32 {
    1
}

/// A bus-load configuration (`tandem bus-load --config FILE`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadConfig {
    /// The bus.
    pub bus: BusSpec,
    /// The frames.
    #[serde(rename = "frame")]
    pub frames: Vec<FrameSpec>,
}

/// Worst-case bits of a classic frame with `n` ≤ 8 payload bytes.
pub fn classic_bits(n: usize) -> u64 {
    let n = n as u64;
    47 + 8 * n + (34 + 8 * n - 1) / 4
}

/// Worst-case bits of a CAN FD frame: `(nominal-rate bits, data-rate bits)`.
pub fn fd_bits(n: usize) -> (u64, u64) {
    let n = bus_fd_len(n) as u64;
    let arb_stuff = (17 - 1) / 4;
    let total_stuff = (22 + 8 * n - 1) / 4;
    let (crc, fsb) = if n <= 16 { (17, 6) } else { (21, 7) };
    let nominal = 17 + arb_stuff + 13;
    let data = 1 + 4 + 8 * n + (total_stuff - arb_stuff) + 4 + crc + fsb;
    (nominal, data)
}

fn bus_fd_len(n: usize) -> usize {
    tandem_canopen::frame::fd_length_for(n).unwrap_or(64)
}

/// One row of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameLoad {
    /// Frame name.
    pub name: String,
    /// Bits at the nominal rate, per frame.
    pub nominal_bits: u64,
    /// Bits at the data rate, per frame.
    pub data_bits: u64,
    /// Time of one frame, s.
    pub frame_time: f64,
    /// Time per cycle of all `count` frames averaged over their period, s.
    pub time_per_cycle: f64,
}

/// The budget of a configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Budget {
    /// Per-frame rows.
    pub frames: Vec<FrameLoad>,
    /// Bus time used per cycle, s.
    pub time_per_cycle: f64,
    /// Cycle time, s.
    pub cycle_time: f64,
    /// Load = time per cycle / cycle time.
    pub load: f64,
}

/// Verdict on a budget.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// ≤ 80 %.
    Ok,
    /// > 80 %, ≤ 100 %.
    Warn,
    /// > 100 %: does not fit.
    Refuse,
}

impl LoadConfig {
    /// Parse TOML.
    pub fn from_toml(s: &str) -> anyhow::Result<Self> {
        Ok(toml::from_str(s)?)
    }

    /// Compute the budget; errors name the offending field.
    pub fn budget(&self) -> anyhow::Result<Budget> {
        let b = &self.bus;
        anyhow::ensure!(
            b.nominal_bitrate.is_finite() && b.nominal_bitrate > 0.0,
            "bus.nominal_bitrate must be > 0"
        );
        anyhow::ensure!(
            b.cycle_hz.is_finite() && b.cycle_hz > 0.0,
            "bus.cycle_hz must be > 0"
        );
        if let Some(d) = b.data_bitrate {
            anyhow::ensure!(
                d.is_finite() && d >= b.nominal_bitrate,
                "bus.data_bitrate must be ≥ bus.nominal_bitrate"
            );
        }
        let mut rows = Vec::new();
        let mut total = 0.0;
        for f in &self.frames {
            anyhow::ensure!(
                f.period_cycles >= 1,
                "frame {}: period_cycles must be ≥ 1",
                f.name
            );
            let (nominal_bits, data_bits, frame_time) = match f.format {
                Format::Classic => {
                    anyhow::ensure!(
                        f.bytes <= 8,
                        "frame {}: a classic frame carries at most 8 bytes",
                        f.name
                    );
                    let bits = classic_bits(f.bytes);
                    (bits, 0, bits as f64 / b.nominal_bitrate)
                }
                Format::Fd => {
                    anyhow::ensure!(
                        f.bytes <= 64,
                        "frame {}: a CAN FD frame carries at most 64 bytes",
                        f.name
                    );
                    let data_rate = b.data_bitrate.ok_or_else(|| {
                        anyhow::anyhow!(
                            "frame {}: CAN FD frame on a classic bus (set bus.data_bitrate)",
                            f.name
                        )
                    })?;
                    let (n, d) = fd_bits(f.bytes);
                    (n, d, n as f64 / b.nominal_bitrate + d as f64 / data_rate)
                }
            };
            let per_cycle = frame_time * f64::from(f.count) / f64::from(f.period_cycles);
            total += per_cycle;
            rows.push(FrameLoad {
                name: f.name.clone(),
                nominal_bits,
                data_bits,
                frame_time,
                time_per_cycle: per_cycle,
            });
        }
        let cycle_time = 1.0 / b.cycle_hz;
        Ok(Budget {
            frames: rows,
            time_per_cycle: total,
            cycle_time,
            load: total / cycle_time,
        })
    }
}

impl Budget {
    /// Ok / warn (> 80 %) / refuse (> 100 %).
    pub fn verdict(&self) -> Verdict {
        if self.load > 1.0 {
            Verdict::Refuse
        } else if self.load > 0.8 {
            Verdict::Warn
        } else {
            Verdict::Ok
        }
    }

    /// A human-readable table.
    pub fn report(&self, cfg: &LoadConfig) -> String {
        let mut s = String::new();
        let b = &cfg.bus;
        let _ = writeln!(
            s,
            "bus {}: nominal {:.0} kbit/s, data {}, cycle {:.0} Hz ({:.1} µs)",
            b.interface.as_deref().unwrap_or("-"),
            b.nominal_bitrate / 1e3,
            b.data_bitrate
                .map(|d| format!("{:.0} kbit/s", d / 1e3))
                .unwrap_or_else(|| "classic".into()),
            b.cycle_hz,
            self.cycle_time * 1e6
        );
        let _ = writeln!(
            s,
            "{:<22} {:>5} {:>9} {:>9} {:>10} {:>12}",
            "frame", "count", "nom bits", "data bits", "frame µs", "µs / cycle"
        );
        for (row, f) in self.frames.iter().zip(&cfg.frames) {
            let count = if f.period_cycles == 1 {
                format!("{}", f.count)
            } else {
                format!("{}/{}", f.count, f.period_cycles)
            };
            let _ = writeln!(
                s,
                "{:<22} {:>5} {:>9} {:>9} {:>10.2} {:>12.2}",
                row.name,
                count,
                row.nominal_bits,
                row.data_bits,
                row.frame_time * 1e6,
                row.time_per_cycle * 1e6
            );
        }
        let _ = writeln!(
            s,
            "total {:.2} µs per cycle = {:.0} nominal-bit times; load {:.1} %",
            self.time_per_cycle * 1e6,
            self.time_per_cycle * b.nominal_bitrate,
            self.load * 100.0
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_matches_spec() {
        assert_eq!(classic_bits(8), 135);
        assert_eq!(classic_bits(0), 55);
        // n = 1: 47 + 8 + ⌊41/4⌋ = 65 (heartbeat); n = 2: 47 + 16 + ⌊49/4⌋ = 75 (NMT).
        assert_eq!(classic_bits(1), 65);
        assert_eq!(classic_bits(2), 75);
    }

    #[test]
    fn fd_by_hand() {
        // n = 12: nominal 17 + 4 + 13 = 34; stuffable 22 + 96 = 118 → ⌊117/4⌋ = 29, 25 in the
        // data phase; data 1 + 4 + 96 + 25 + 4 + 17 + 6 = 153.
        assert_eq!(fd_bits(12), (34, 153));
        // n = 20: ⌊181/4⌋ = 45 → 41; data 1 + 4 + 160 + 41 + 4 + 21 + 7 = 238.
        assert_eq!(fd_bits(20), (34, 238));
        // n = 64: ⌊533/4⌋ = 133 → 129; data 1 + 4 + 512 + 129 + 4 + 21 + 7 = 678.
        assert_eq!(fd_bits(64), (34, 678));
        // n = 10 is padded to 12.
        assert_eq!(fd_bits(10), fd_bits(12));
        // n = 0: ⌊21/4⌋ = 5 → 1; data 1 + 4 + 0 + 1 + 4 + 17 + 6 = 33.
        assert_eq!(fd_bits(0), (34, 33));
    }

    fn cfg(s: &str) -> LoadConfig {
        LoadConfig::from_toml(s).unwrap()
    }

    #[test]
    fn spec_example_does_not_fit_classic() {
        // design §9: 4 joints × 2 eight-byte frames + F/T (two 8-byte frames for six
        // 16-bit values… one is enough to overflow) + SYNC at 1 Mbit/s, 1 kHz:
        // 55 + 9 × 135 = 1270 bits = 127 %.
        let c = cfg(r#"
            [bus]
            nominal_bitrate = 1e6
            cycle_hz = 1000
            [[frame]]
            name = "SYNC"
            bytes = 0
            format = "classic"
            [[frame]]
            name = "PDO"
            bytes = 8
            format = "classic"
            count = 9
        "#);
        let b = c.budget().unwrap();
        assert!((b.time_per_cycle - 1270e-6).abs() < 1e-12);
        assert!((b.load - 1.27).abs() < 1e-9);
        assert_eq!(b.verdict(), Verdict::Refuse);
    }

    #[test]
    fn fd_budget_by_hand() {
        // SYNC 55 µs + 8 × (34/1 + 153/5) µs + (34 + 238/5) µs + 5 × 65 µs / 100 = 656.65 µs.
        let c = cfg(r#"
            [bus]
            nominal_bitrate = 1e6
            data_bitrate = 5e6
            cycle_hz = 1000
            [[frame]]
            name = "SYNC"
            bytes = 0
            format = "classic"
            [[frame]]
            name = "PDO"
            bytes = 12
            format = "fd"
            count = 8
            [[frame]]
            name = "FT"
            bytes = 20
            format = "fd"
            [[frame]]
            name = "HB"
            bytes = 1
            format = "classic"
            count = 5
            period_cycles = 100
        "#);
        let b = c.budget().unwrap();
        assert!(
            (b.time_per_cycle - 656.65e-6).abs() < 1e-10,
            "{}",
            b.time_per_cycle
        );
        assert_eq!(b.verdict(), Verdict::Ok);
    }

    #[test]
    fn warn_band_and_bad_configs() {
        // 7 × 135 = 945 bits at 1 Mbit/s, 1 kHz → 94.5 %: warned.
        let c = cfg("[bus]\nnominal_bitrate = 1e6\ncycle_hz = 1000\n[[frame]]\nname='a'\nbytes=8\nformat='classic'\ncount=7\n");
        let b = c.budget().unwrap();
        assert!((b.load - 0.945).abs() < 1e-9);
        assert_eq!(b.verdict(), Verdict::Warn);
        let fd_on_classic = cfg("[bus]\nnominal_bitrate = 1e6\ncycle_hz = 1000\n[[frame]]\nname='a'\nbytes=12\nformat='fd'\n");
        assert!(fd_on_classic.budget().is_err());
        let big_classic = cfg("[bus]\nnominal_bitrate = 1e6\ncycle_hz = 1000\n[[frame]]\nname='a'\nbytes=9\nformat='classic'\n");
        assert!(big_classic.budget().is_err());
        assert!(LoadConfig::from_toml("[bus]\nnominal_bitrate = 1e6\ncycle_hz = 1000\nbogus = 1\n[[frame]]\nname='a'\nbytes=1\nformat='classic'\n").is_err());
    }

    #[test]
    fn shipped_configs() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../bus/");
        let d =
            LoadConfig::from_toml(&std::fs::read_to_string(format!("{root}default.toml")).unwrap())
                .unwrap();
        let b = d.budget().unwrap();
        assert_eq!(b.verdict(), Verdict::Ok, "{}", b.report(&d));
        let c = LoadConfig::from_toml(
            &std::fs::read_to_string(format!("{root}classic-1mbit.toml")).unwrap(),
        )
        .unwrap();
        let cb = c.budget().unwrap();
        assert_eq!(cb.verdict(), Verdict::Refuse);
        // Every frame on the wire: SYNC with its counter byte 65 + 9 × 135 +
        // 5 heartbeats × 65 / 100 cycles = 1283.25 bits = 128.3 %.
        assert!(
            (cb.time_per_cycle - 1283.25e-6).abs() < 1e-12,
            "{}",
            cb.report(&c)
        );
        assert!(
            (b.time_per_cycle - 666.65e-6).abs() < 1e-12,
            "{}",
            b.report(&d)
        );
        // The serial-arm buses (docs/joint-bus.md "Serial arms"), by hand:
        // a 12-byte FD PDO is 34 bits at 1 Mbit/s + 153 data-phase bits, the
        // 20-byte wrench 34 + 238; SYNC 65 µs; heartbeats 65 µs / 100 cycles.
        let by_hand = |joints: f64, ft: bool, data_mbit: f64| {
            let pdo = 34.0 + 153.0 / data_mbit;
            let wrench = if ft { 34.0 + 238.0 / data_mbit } else { 0.0 };
            let nodes = joints + if ft { 1.0 } else { 0.0 };
            (65.0 + 2.0 * joints * pdo + wrench + nodes * 0.65) * 1e-6
        };
        for (file, joints, ft, mbit, verdict) in [
            ("ur5e-fd-5mbit.toml", 6.0, true, 5.0, Verdict::Warn),
            ("ur5e-fd-8mbit.toml", 6.0, true, 8.0, Verdict::Ok),
            ("iiwa-fd-5mbit.toml", 7.0, true, 5.0, Verdict::Refuse),
            ("iiwa-fd-8mbit.toml", 7.0, true, 8.0, Verdict::Warn),
            ("iiwa-bus-a-fd-5mbit.toml", 4.0, true, 5.0, Verdict::Ok),
            ("iiwa-bus-b-fd-5mbit.toml", 3.0, false, 5.0, Verdict::Ok),
        ] {
            let c =
                LoadConfig::from_toml(&std::fs::read_to_string(format!("{root}{file}")).unwrap())
                    .unwrap();
            let b = c.budget().unwrap();
            assert_eq!(b.verdict(), verdict, "{file}: {}", b.report(&c));
            let want = by_hand(joints, ft, mbit);
            assert!(
                (b.time_per_cycle - want).abs() < 1e-12,
                "{file}: {} against {want}",
                b.time_per_cycle
            );
        }
        // Every shipped configuration counts the SYNC counter byte and the
        // heartbeats of every node: each joint and the F/T node.
        for entry in std::fs::read_dir(root).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().and_then(|e| e.to_str()) != Some("toml") {
                continue;
            }
            let cfg = LoadConfig::from_toml(&std::fs::read_to_string(&path).unwrap()).unwrap();
            let budget = cfg.budget().unwrap();
            let row = |prefix: &str| {
                budget
                    .frames
                    .iter()
                    .find(|f| f.name.starts_with(prefix))
                    .unwrap_or_else(|| panic!("{}: no {prefix} frame", path.display()))
            };
            assert_eq!(row("SYNC").nominal_bits, 65, "{}", path.display());
            let spec = |prefix: &str| cfg.frames.iter().find(|f| f.name.starts_with(prefix));
            let joints = spec("RPDO1").map_or(0, |f| f.count);
            let nodes = joints + u32::from(spec("TPDO1 (F/T").is_some());
            let hb = row("heartbeat");
            assert!(
                (hb.time_per_cycle - f64::from(nodes) * 65e-6 / 100.0).abs() < 1e-12,
                "{}",
                path.display()
            );
        }
    }
}
