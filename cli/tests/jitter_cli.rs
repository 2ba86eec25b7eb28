//! `tandem jitter` end to end: the real binary, the real clock and
//! scheduler, the real cyclictest when installed. The assertions are on
//! structure and internal consistency (percentiles ordered, every cycle in
//! both histograms, cycles + skipped periods = periods in every block, the
//! blocks' figures adding up to the pooled ones, the loop and cyclictest
//! measured in alternation, the run lasting at least its periods), never on
//! how fast this machine is.

use serde_json::Value;
use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_tandem");

/// A report file in its own folder under the temp dir, removed with the
/// folder when the test is done with it.
struct TmpJson(PathBuf);

impl Drop for TmpJson {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
        if let Some(dir) = self.0.parent() {
            let _ = std::fs::remove_dir(dir);
        }
    }
}

fn tmp_json(name: &str) -> TmpJson {
    // One folder per file: tests run in parallel, and each removes its own.
    let dir =
        std::env::temp_dir().join(format!("tandem-jitter-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    TmpJson(dir.join(name))
}

fn run(args: &[&str]) -> (Output, Duration) {
    let t = Instant::now();
    let out = Command::new(BIN).args(args).output().unwrap();
    (out, t.elapsed())
}

fn u(v: &Value, path: &str) -> u64 {
    v.pointer(path)
        .and_then(Value::as_u64)
        .unwrap_or_else(|| panic!("{path} missing or not an integer in {v}"))
}

/// Percentiles present and ordered; returns the sample count.
fn check_percentiles(v: &Value, at: &str) -> u64 {
    let min = u(v, &format!("{at}/min_ns"));
    let p50 = u(v, &format!("{at}/p50_ns"));
    let p99 = u(v, &format!("{at}/p99_ns"));
    let p999 = u(v, &format!("{at}/p99_9_ns"));
    let max = u(v, &format!("{at}/max_ns"));
    let mean = v
        .pointer(&format!("{at}/mean_ns"))
        .and_then(Value::as_f64)
        .unwrap();
    assert!(
        min <= p50 && p50 <= p99 && p99 <= p999 && p999 <= max,
        "{at} not ordered: {v}"
    );
    assert!(
        min as f64 <= mean * 1.001 && mean <= max as f64 * 1.001,
        "{at} mean outside [min, max]: {v}"
    );
    // Below the histogram's ceiling (10 s): nothing saturated.
    assert!(max < 10_000_000_000, "{at} saturated: {v}");
    u(v, &format!("{at}/samples"))
}

/// The checks common to every run of the tandem loop.
fn check_tandem(v: &Value, stdout: &str, periods: u64) {
    assert_eq!(u(v, "/tandem/periods"), periods);
    let cycles = u(v, "/tandem/cycles");
    assert!((1..=periods).contains(&cycles), "{v}");
    assert_eq!(
        cycles + u(v, "/tandem/skipped_periods"),
        periods,
        "every period is either run or skipped"
    );
    assert!(
        u(v, "/tandem/late_cycles") <= u(v, "/tandem/skipped_periods"),
        "a late cycle skips ≥ 1 period"
    );
    assert_eq!(check_percentiles(v, "/tandem/wakeup_latency"), cycles);
    assert_eq!(check_percentiles(v, "/tandem/tick_execution"), cycles);
    // A kernel tick does real work: it takes more than zero time.
    assert!(u(v, "/tandem/tick_execution/p50_ns") > 0);
    assert_eq!(v["tandem"]["final_state"], "Active");
    assert_eq!(u(v, "/tandem/ticks_not_active"), 0);

    // The settings: every one is reported, and "real-time" means the
    // essential ones (SCHED_FIFO, mlockall) were applied.
    let settings = v["settings"].as_array().unwrap();
    let names: Vec<&str> = settings
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert!(
        names.iter().any(|n| n.starts_with("SCHED_FIFO priority")),
        "{names:?}"
    );
    assert!(names.iter().any(|n| n.starts_with("mlockall")), "{names:?}");
    let essential_ok = settings
        .iter()
        .filter(|s| s["essential"] == true)
        .all(|s| s["applied"] == true);
    assert_eq!(v["realtime"], essential_ok);
    let fifo = settings
        .iter()
        .find(|s| s["name"].as_str().unwrap().starts_with("SCHED_FIFO"))
        .unwrap();
    assert_eq!(
        v["tandem"]["policy"] == "SCHED_FIFO",
        fifo["applied"] == true,
        "{v}"
    );
    for s in settings {
        if s["applied"] == false && s["detail"] != "not requested" {
            assert!(
                stdout.contains(&format!("REFUSED  {}", s["name"].as_str().unwrap())),
                "{stdout}"
            );
        }
    }
    assert_eq!(
        stdout.contains("NOT real-time figures"),
        !essential_ok,
        "{stdout}"
    );

    // Machine share during the loop (when /proc/stat is readable): fractions.
    if let Some(c) = v["cpu_during_tandem"].as_object() {
        for k in ["busy", "steal"] {
            let x = c[k].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&x), "{k} = {x}");
        }
        assert!(
            stdout.contains("all CPUs during the tandem loop: "),
            "{stdout}"
        );
    }

    // The printed table.
    for heading in [
        "wake-up latency, µs",
        "tick execution time, µs",
        "p50",
        "p99",
        "p99.9",
        "max",
    ] {
        assert!(stdout.contains(heading), "missing {heading:?} in\n{stdout}");
    }
    assert!(
        stdout.contains(&format!("cycles: {cycles} of {periods} periods")),
        "{stdout}"
    );
}

fn f(v: &Value, path: &str) -> f64 {
    v.pointer(path)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("{path} missing or not a number in {v}"))
}

/// The blocks: `blocks` of them, numbered, alternating which runs first,
/// each with its own consistent loop figures, adding up to the pooled ones.
fn check_blocks(v: &Value, blocks: u64, per_block: u64) -> &Vec<Value> {
    assert_eq!(u(v, "/blocks"), blocks);
    assert_eq!(u(v, "/periods_per_block"), per_block);
    assert_eq!(u(v, "/tandem/periods"), blocks * per_block);
    let list = v["block_figures"].as_array().unwrap();
    assert_eq!(list.len() as u64, blocks, "{v}");
    let mut cycles = 0;
    let mut skipped = 0;
    let mut samples = 0;
    for (i, b) in list.iter().enumerate() {
        let n = i as u64 + 1;
        assert_eq!(u(b, "/block"), n);
        assert_eq!(
            b["first"],
            if n % 2 == 1 { "tandem" } else { "cyclictest" },
            "{b}"
        );
        let c = u(b, "/tandem/cycles");
        assert_eq!(c + u(b, "/tandem/skipped_periods"), per_block, "{b}");
        assert_eq!(check_percentiles(b, "/tandem/wakeup_latency"), c);
        assert_eq!(check_percentiles(b, "/tandem/tick_execution"), c);
        assert!(f(b, "/tandem/start_s") <= f(b, "/tandem/end_s"), "{b}");
        cycles += c;
        skipped += u(b, "/tandem/skipped_periods");
        samples += u(b, "/tandem/wakeup_latency/samples");
        // Blocks follow one another.
        if i > 0 {
            let prev = &list[i - 1];
            let prev_end = f(prev, "/tandem/end_s").max(
                prev["cyclictest"]
                    .pointer("/end_s")
                    .and_then(Value::as_f64)
                    .unwrap_or(0.0),
            );
            assert!(prev_end <= f(b, "/tandem/start_s"), "{prev}\n{b}");
        }
    }
    assert_eq!(cycles, u(v, "/tandem/cycles"));
    assert_eq!(skipped, u(v, "/tandem/skipped_periods"));
    assert_eq!(samples, u(v, "/tandem/wakeup_latency/samples"));
    list
}

#[test]
fn jitter_without_cyclictest() {
    let json = tmp_json("no-ct.json");
    let (out, elapsed) = run(&[
        "jitter",
        "--blocks",
        "2",
        "--block-seconds",
        "0.5",
        "--no-cyclictest",
        "--json",
        json.0.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Absolute deadlines t0 + k·1 ms, k = 1..=500 in each of 2 blocks: the
    // loop cannot end before its last deadline.
    assert!(
        elapsed >= Duration::from_secs(1),
        "finished in {elapsed:?}: the loop did not sleep"
    );
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json.0).unwrap()).unwrap();
    check_tandem(&v, &stdout, 1000);
    for b in check_blocks(&v, 2, 500) {
        assert!(b["cyclictest"].is_null() && b["ratio"].is_null(), "{b}");
    }
    assert!(v["cyclictest"].is_null());
    assert!(v["ratio"].is_null());
    assert!(v["ratio_spread"].is_null());
    assert!(!stdout.contains("ratio per block"), "{stdout}");
    assert!(v["cyclictest_error"]
        .as_str()
        .unwrap()
        .contains("--no-cyclictest"));
    assert!(
        stdout.contains("cyclictest: not run (--no-cyclictest)"),
        "{stdout}"
    );
}

fn cyclictest_installed() -> bool {
    Command::new("cyclictest").arg("--help").output().is_ok()
}

#[test]
fn jitter_with_cyclictest() {
    if !cyclictest_installed() {
        assert!(
            std::env::var_os("TANDEM_REQUIRE_CYCLICTEST").is_none(),
            "cyclictest is required (TANDEM_REQUIRE_CYCLICTEST) but not installed"
        );
        eprintln!("skipped: cyclictest not installed (apt-get install rt-tests)");
        return;
    }
    let json = tmp_json("ct.json");
    let (out, _) = run(&[
        "jitter",
        "--blocks",
        "3",
        "--block-seconds",
        "0.2",
        "--period-us",
        "500",
        "--json",
        json.0.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json.0).unwrap()).unwrap();
    check_tandem(&v, &stdout, 1200);
    let blocks = check_blocks(&v, 3, 400);
    if v["tandem"]["policy"] == "SCHED_FIFO" {
        // With the privileges tandem had, cyclictest must have run too, in
        // every block.
        let c = &v["cyclictest"];
        assert!(
            c.is_object(),
            "cyclictest did not run: {}",
            v["cyclictest_error"]
        );
        assert_eq!(c["command"], "cyclictest -m -p 80 -i 500 -l 400 -q -N -v");
        assert_eq!(u(&v, "/cyclictest/cycles_reported"), 1200);
        let n = check_percentiles(&v, "/cyclictest/wakeup_latency");
        // -v can drop the last few samples at exit, never add any.
        assert!((1..=1200).contains(&n), "{n}");
        let pct = [
            ("p50", "p50_ns"),
            ("p99", "p99_ns"),
            ("p99_9", "p99_9_ns"),
            ("max", "max_ns"),
        ];
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(1.0);
        for (r, p) in pct {
            let t = u(&v, &format!("/tandem/wakeup_latency/{p}")) as f64;
            let cy = u(&v, &format!("/cyclictest/wakeup_latency/{p}")) as f64;
            let ratio = f(&v, &format!("/ratio/{r}"));
            assert!(close(ratio, t / cy), "{r}: {ratio} vs {t}/{cy}");
        }
        // Alternation: in each block one measurement ends before the other
        // starts, in the order the block names.
        let mut sum_ct = 0;
        for b in blocks {
            let (ts, te) = (f(b, "/tandem/start_s"), f(b, "/tandem/end_s"));
            let (cs, ce) = (f(b, "/cyclictest/start_s"), f(b, "/cyclictest/end_s"));
            assert!(cs <= ce, "{b}");
            if b["first"] == "tandem" {
                assert!(te <= cs, "loop first: {b}");
            } else {
                assert!(ce <= ts, "cyclictest first: {b}");
            }
            let m = check_percentiles(b, "/cyclictest/wakeup_latency");
            assert!((1..=400).contains(&m), "{b}");
            assert_eq!(u(b, "/cyclictest/cycles_reported"), 400);
            sum_ct += m;
            for (r, p) in pct {
                let t = u(b, &format!("/tandem/wakeup_latency/{p}")) as f64;
                let cy = u(b, &format!("/cyclictest/wakeup_latency/{p}")) as f64;
                assert!(close(f(b, &format!("/ratio/{r}")), t / cy), "{b}");
            }
        }
        assert_eq!(sum_ct, n, "the pooled cyclictest histogram is the blocks'");
        // The spread: median and range of the blocks' ratios.
        assert_eq!(u(&v, "/ratio_spread/blocks"), 3);
        for (r, _) in pct {
            let mut x: Vec<f64> = blocks
                .iter()
                .map(|b| f(b, &format!("/ratio/{r}")))
                .collect();
            x.sort_by(f64::total_cmp);
            assert_eq!(f(&v, &format!("/ratio_spread/{r}/min")), x[0]);
            assert_eq!(f(&v, &format!("/ratio_spread/{r}/median")), x[1]);
            assert_eq!(f(&v, &format!("/ratio_spread/{r}/max")), x[2]);
        }
        assert!(stdout.contains("ratio tandem/cyclictest"), "{stdout}");
        assert!(stdout.contains("  cyclictest, all blocks  "), "{stdout}");
        for line in [
            "ratio per block",
            "  block 1 (tandem first)",
            "  block 2 (cyclictest first)",
            "  block 3 (tandem first)",
            "  median of 3 blocks",
            "  min–max",
        ] {
            assert!(stdout.contains(line), "missing {line:?} in\n{stdout}");
        }
    } else {
        // Without privileges cyclictest refuses to run; that is reported.
        assert!(v["cyclictest"].is_null());
        let e = v["cyclictest_error"].as_str().unwrap();
        assert!(e.contains("failed"), "{e}");
        assert!(stdout.contains(&format!("cyclictest: {e}")), "{stdout}");
    }
}

/// When the tests run as root, run the binary once more as `nobody`
/// (setpriv, all capabilities dropped): the real refusals, reported, and
/// the run still completes.
#[test]
fn jitter_without_privileges_runs_and_says_so() {
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    let setpriv = Command::new("setpriv").arg("--version").output().is_ok();
    if !(root && setpriv) {
        eprintln!("skipped: needs root and setpriv (the unprivileged path is then covered by the other tests)");
        return;
    }
    let out = Command::new("setpriv")
        .args([
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
            "--inh-caps=-all",
            BIN,
        ])
        .args([
            "jitter",
            "--blocks",
            "1",
            "--block-seconds",
            "0.2",
            "--no-cyclictest",
        ])
        .current_dir("/")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("REFUSED  SCHED_FIFO priority 80: Operation not permitted"),
        "{stdout}"
    );
    assert!(
        stdout.contains("policy in the loop: SCHED_OTHER"),
        "{stdout}"
    );
    assert!(stdout.contains("real-time: NO"), "{stdout}");
    assert!(stdout.contains("NOT real-time figures"), "{stdout}");
    assert!(stdout.contains("cycles: "), "{stdout}");
}

#[test]
fn jitter_rejects_bad_arguments() {
    for (args, needle) in [
        (&["jitter", "--block-seconds", "0"][..], "--block-seconds"),
        (&["jitter", "--block-seconds", "nan"][..], "--block-seconds"),
        (
            &["jitter", "--blocks", "100000", "--block-seconds", "1"][..],
            "--block-seconds",
        ),
        (&["jitter", "--blocks", "0"][..], "--blocks"),
        (&["jitter", "--priority", "100"][..], "--priority"),
        (&["jitter", "--period-us", "5"][..], "--period-us"),
    ] {
        let (out, _) = run(args);
        assert!(!out.status.success(), "{args:?} accepted");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}
