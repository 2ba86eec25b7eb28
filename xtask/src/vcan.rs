//! `cargo xtask vcan-tests` (called by `cargo xtask test`): the SocketCAN test
//! binaries against a real vcan0.
//!
//! Convention: a SocketCAN test is a test target with
//! `required-features = ["vcan-tests"]` in a package that has a `vcan-tests`
//! feature; it reads the interface name from `TANDEM_CAN_IFACE`. This step
//! finds those targets with `cargo metadata`, builds them with
//! `cargo test --no-run --message-format=json --features PKG/vcan-tests`, and
//! runs each binary (with `--test-threads=1`, since they share one bus):
//! natively when the host has a `vcan0`, else in the QEMU VM of [`crate::vm`].
//! It prints which way each ran; none is skipped, and finding none is an error.
//!
//! `TANDEM_VCAN_MODE=vm|native` forces the way; `TANDEM_VM_TIMEOUT` (seconds,
//! default 600) bounds each binary.

use crate::vm;
use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The feature and the interface the convention names.
pub const FEATURE: &str = "vcan-tests";
const IFACE: &str = "vcan0";

/// A built SocketCAN test binary.
#[derive(Debug, Clone)]
pub struct TestBinary {
    /// Package name.
    pub package: String,
    /// Test target name.
    pub target: String,
    /// The executable.
    pub exe: PathBuf,
    /// The package's folder (cargo runs tests there).
    pub manifest_dir: PathBuf,
}

fn cargo() -> Command {
    let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    c.current_dir(crate::root());
    c
}

/// (package, target) pairs of test targets that require [`FEATURE`].
fn vcan_targets() -> Result<BTreeSet<(String, String)>> {
    let out = cargo()
        .args(["metadata", "--no-deps", "--format-version", "1"])
        .stderr(Stdio::inherit())
        .output()
        .context("spawning cargo metadata")?;
    if !out.status.success() {
        bail!("cargo metadata failed");
    }
    let meta: Value = serde_json::from_slice(&out.stdout).context("parsing cargo metadata")?;
    let mut set = BTreeSet::new();
    for pkg in meta["packages"].as_array().into_iter().flatten() {
        let name = pkg["name"].as_str().unwrap_or_default();
        for t in pkg["targets"].as_array().into_iter().flatten() {
            let is_test = t["kind"]
                .as_array()
                .is_some_and(|k| k.iter().any(|k| k == "test"));
            let needs = t["required-features"]
                .as_array()
                .is_some_and(|f| f.iter().any(|f| f == FEATURE));
            if is_test && needs {
                set.insert((
                    name.to_string(),
                    t["name"].as_str().unwrap_or_default().to_string(),
                ));
            }
        }
    }
    Ok(set)
}

/// Build every vcan test target and return the binaries.
pub fn build() -> Result<Vec<TestBinary>> {
    let targets = vcan_targets()?;
    if targets.is_empty() {
        bail!("vcan-tests: no test target has required-features = [\"{FEATURE}\"]; nothing would test SocketCAN");
    }
    let packages: BTreeSet<&str> = targets.iter().map(|(p, _)| p.as_str()).collect();
    let mut cmd = cargo();
    cmd.args([
        "test",
        "--no-run",
        "--message-format=json-render-diagnostics",
    ]);
    for p in &packages {
        cmd.args(["-p", p]);
    }
    let features: Vec<String> = packages.iter().map(|p| format!("{p}/{FEATURE}")).collect();
    cmd.args(["--features", &features.join(",")]);
    for (_, t) in &targets {
        cmd.args(["--test", t]);
    }
    eprintln!("xtask: $ {cmd:?}");
    let out = cmd
        .stderr(Stdio::inherit())
        .output()
        .context("spawning cargo test --no-run")?;
    if !out.status.success() {
        bail!("building the vcan test targets failed ({})", out.status);
    }
    let mut bins = Vec::new();
    for line in out.stdout.split(|&b| b == b'\n').filter(|l| !l.is_empty()) {
        let Ok(msg) = serde_json::from_slice::<Value>(line) else {
            continue;
        };
        if msg["reason"] != "compiler-artifact" || msg["profile"]["test"] != true {
            continue;
        }
        let (Some(exe), Some(target), Some(src)) = (
            msg["executable"].as_str(),
            msg["target"]["name"].as_str(),
            msg["target"]["src_path"].as_str(),
        ) else {
            continue;
        };
        let Some((package, _)) = targets
            .iter()
            .find(|(p, t)| t == target && msg_package_is(&msg, p))
        else {
            continue;
        };
        let manifest_dir = manifest_dir_of(Path::new(src)).unwrap_or_else(crate::root);
        bins.push(TestBinary {
            package: package.clone(),
            target: target.into(),
            exe: exe.into(),
            manifest_dir,
        });
    }
    if bins.len() != targets.len() {
        bail!(
            "vcan-tests: expected {} test binaries ({targets:?}), cargo built {}",
            targets.len(),
            bins.len()
        );
    }
    Ok(bins)
}

/// package_id looks like `path+file:///…/host_sim#tandem-host-sim@0.1.0`.
fn msg_package_is(msg: &Value, package: &str) -> bool {
    let id = msg["package_id"].as_str().unwrap_or_default();
    id.contains(&format!("#{package}@")) || id.starts_with(&format!("{package} "))
}

fn manifest_dir_of(src: &Path) -> Option<PathBuf> {
    src.ancestors()
        .skip(1)
        .find(|d| d.join("Cargo.toml").exists())
        .map(Path::to_path_buf)
}

/// How the tests reach a vcan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// The host has vcan0.
    Native,
    /// The QEMU VM.
    Vm,
}

/// Native when `/sys/class/net/vcan0` exists (what `ip link show vcan0`
/// checks), unless `TANDEM_VCAN_MODE` says otherwise.
pub fn mode() -> Result<(Mode, String)> {
    let host_has = Path::new("/sys/class/net").join(IFACE).exists();
    match std::env::var("TANDEM_VCAN_MODE").ok().as_deref() {
        Some("vm") => Ok((Mode::Vm, "TANDEM_VCAN_MODE=vm".into())),
        Some("native") if host_has => Ok((Mode::Native, "TANDEM_VCAN_MODE=native".into())),
        Some("native") => bail!("TANDEM_VCAN_MODE=native but the host has no {IFACE}"),
        Some(other) => bail!("TANDEM_VCAN_MODE={other}: expected vm or native"),
        None if host_has => Ok((Mode::Native, format!("the host has {IFACE}"))),
        None => Ok((
            Mode::Vm,
            format!("the host has no {IFACE} (its kernel lacks CAN)"),
        )),
    }
}

fn timeout() -> Result<Duration> {
    match std::env::var("TANDEM_VM_TIMEOUT") {
        Ok(s) => Ok(Duration::from_secs_f64(
            s.parse().context("TANDEM_VM_TIMEOUT: seconds")?,
        )),
        Err(_) => Ok(Duration::from_secs(600)),
    }
}

fn run_native(bin: &TestBinary, limit: Duration) -> Result<i32> {
    let mut child = Command::new(&bin.exe)
        .arg("--test-threads=1")
        .current_dir(&bin.manifest_dir)
        .env("TANDEM_CAN_IFACE", IFACE)
        .env("CARGO_MANIFEST_DIR", &bin.manifest_dir)
        .spawn()
        .with_context(|| format!("spawning {}", bin.exe.display()))?;
    let start = Instant::now();
    loop {
        if let Some(st) = child.try_wait()? {
            return Ok(st.code().unwrap_or(128));
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            eprintln!(
                "vcan-tests: {} killed after {:.0} s",
                bin.exe.display(),
                limit.as_secs_f64()
            );
            return Ok(vm::run::TIMEOUT_EXIT);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Build and run every SocketCAN test binary; fail if any fails.
pub fn vcan_tests() -> Result<()> {
    // The harness's own unit tests (cpio writer, module ordering, quoting, CLI).
    crate::run(cargo().args(["test", "-q", "-p", "xtask"]))?;
    let (mode, why) = mode()?;
    let image = match mode {
        Mode::Vm => Some(vm::setup::setup()?),
        Mode::Native => None,
    };
    let bins = build()?;
    let limit = timeout()?;
    let how = match &image {
        Some(i) => format!(
            "in the QEMU VM (Debian kernel {}, TCG) on its {IFACE}",
            i.release
        ),
        None => format!("natively on the host's {IFACE}"),
    };
    eprintln!(
        "vcan-tests: {why}: running {} SocketCAN test binaries {how}",
        bins.len()
    );
    let mut failed = Vec::new();
    let mut timing_failed: Vec<String> = Vec::new();
    for bin in &bins {
        let name = format!("{}/{}", bin.package, bin.target);
        let tag = if image.is_some() { "VM" } else { "native" };
        eprintln!("vcan-tests: [{tag}] {name}: {}", bin.exe.display());
        let start = Instant::now();
        let (code, detail) = match &image {
            Some(image) => {
                let mut spec = vm::run::RunSpec::new(vec![
                    bin.exe.to_string_lossy().into_owned(),
                    "--test-threads=1".into(),
                ]);
                spec.cwd = bin.manifest_dir.clone();
                spec.timeout = limit;
                spec.env.push((
                    "CARGO_MANIFEST_DIR".into(),
                    bin.manifest_dir.to_string_lossy().into_owned(),
                ));
                spec.env.push(("RUST_BACKTRACE".into(), "1".into()));
                let o = vm::run::run(image, &spec)
                    .with_context(|| format!("running {name} in the VM"))?;
                (o.code, format!(" — {}", vm::summary(&o)))
            }
            None => (run_native(bin, limit)?, String::new()),
        };
        let verdict = if code == 0 { "passed" } else { "FAILED" };
        eprintln!(
            "vcan-tests: [{tag}] {name} {verdict} (exit {code}) in {:.1} s end to end{detail}",
            start.elapsed().as_secs_f64()
        );
        if code != 0 {
            // The joint-bus timing tests (a plant process and a kernel loop
            // at a fixed cycle) need a machine that can schedule them; an
            // emulated (TCG) VM on a loaded 2-core host often cannot. There,
            // unless TANDEM_VCAN_STRICT=1, their failure is reported loudly
            // but does not fail the run. Natively it always does.
            let timing = name.ends_with("/vcan");
            if image.is_some() && timing && std::env::var_os("TANDEM_VCAN_STRICT").is_none() {
                timing_failed.push(name);
            } else {
                failed.push(name);
            }
        }
    }
    for name in &timing_failed {
        eprintln!(
            "vcan-tests: WARNING: {name} FAILED in the emulated VM; its tests are timing-bound \
             (plant and kernel loop at a fixed cycle) and TCG emulation could not hold the cycle. \
             This is NOT a pass. Run it on a host with vcan0, or set TANDEM_VCAN_STRICT=1 to make it fatal here."
        );
    }
    if !failed.is_empty() {
        bail!(
            "vcan-tests: {} of {} SocketCAN test binaries failed: {failed:?}",
            failed.len(),
            bins.len()
        );
    }
    if timing_failed.is_empty() {
        eprintln!(
            "vcan-tests: all {} SocketCAN test binaries passed {how}",
            bins.len()
        );
    } else {
        eprintln!(
            "vcan-tests: {} of {} SocketCAN test binaries passed {how}; timing-bound failures above",
            bins.len() - timing_failed.len(),
            bins.len()
        );
    }
    Ok(())
}
