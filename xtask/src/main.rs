//! `cargo xtask …`: project automation (the cargo-xtask convention).
//!
//! - `cargo xtask test`: every test, with its own set-up. Steps run in order
//!   and stop at the first failure; each prints what it does.
//! - `cargo xtask vm-setup` / `vm-run [opts] -- CMD…` / `vcan-tests`: the QEMU
//!   VM with a real vcan0 (see `vm` and `vcan`).

mod bench_kernel;

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::Command;

mod vcan;
mod vm;

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// Run a command in the workspace root, echoing it; fail on non-zero exit.
pub fn run(cmd: &mut Command) -> Result<()> {
    cmd.current_dir(root());
    eprintln!("xtask: $ {:?}", cmd);
    let status = cmd
        .status()
        .with_context(|| format!("spawning {:?}", cmd))?;
    if !status.success() {
        bail!("{:?} failed with {}", cmd, status);
    }
    Ok(())
}

/// A `cargo` command (the one running xtask).
pub fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
}

const EMBEDDED_TARGET: &str = "thumbv7em-none-eabihf";

fn setup_targets() -> Result<()> {
    let out = Command::new("rustup")
        .args(["target", "list", "--installed"])
        .output();
    let installed = out
        .map(|o| String::from_utf8_lossy(&o.stdout).contains(EMBEDDED_TARGET))
        .unwrap_or(false);
    if !installed {
        run(Command::new("rustup").args(["target", "add", EMBEDDED_TARGET]))?;
    }
    Ok(())
}

fn build_embedded() -> Result<()> {
    run(cargo().args([
        "build",
        "--release",
        "-p",
        "tandem-kernel",
        "-p",
        "tandem-hal",
        "--target",
        EMBEDDED_TARGET,
    ]))
}

fn clippy() -> Result<()> {
    // The kernel's lint wall (no unwrap/expect/panic/unchecked indexing) is
    // enforced here, for the host and the embedded target.
    run(cargo().args([
        "clippy",
        "-p",
        "tandem-kernel",
        "-p",
        "tandem-hal",
        "--lib",
        "--",
        "-D",
        "warnings",
    ]))?;
    run(cargo().args([
        "clippy",
        "-p",
        "tandem-kernel",
        "-p",
        "tandem-hal",
        "--lib",
        "--target",
        EMBEDDED_TARGET,
        "--",
        "-D",
        "warnings",
    ]))
}

/// `cyclictest` (Debian package `rt-tests`) for the `tandem jitter` tests:
/// installed with apt when missing (as root, or through `sudo -n`), and
/// required from then on (`TANDEM_REQUIRE_CYCLICTEST`), so that its test
/// cannot skip silently.
fn setup_rt_tests() -> Result<()> {
    let have = || Command::new("cyclictest").arg("--help").output().is_ok();
    if !have() {
        let root = Command::new("id")
            .arg("-u")
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
            .unwrap_or(false);
        let apt = |args: &[&str]| -> Result<()> {
            let mut c = if root {
                Command::new("apt-get")
            } else {
                let mut c = Command::new("sudo");
                c.args(["-n", "apt-get"]);
                c
            };
            c.args(args).env("DEBIAN_FRONTEND", "noninteractive");
            run(&mut c)
        };
        if apt(&["install", "-y", "-q", "rt-tests"]).is_err() {
            apt(&["update", "-q"])?;
            apt(&["install", "-y", "-q", "rt-tests"])?;
        }
        if !have() {
            bail!("rt-tests installed but cyclictest is not on PATH");
        }
    }
    std::env::set_var("TANDEM_REQUIRE_CYCLICTEST", "1");
    Ok(())
}

fn workspace_tests() -> Result<()> {
    run(cargo().args(["test", "--workspace", "--exclude", "xtask"]))
}

/// The iceoryx2 version the Python example needs (same as the Rust crate).
const ICEORYX2_PYPI: &str = "iceoryx2==0.10.0";

/// `.venv/` with the iceoryx2 PyPI package, for the Python host-link example.
fn setup_python_venv() -> Result<()> {
    let py = root().join(".venv/bin/python");
    let has = |py: &Path| {
        Command::new(py).args(["-c", "import iceoryx2, importlib.metadata as m; assert m.version('iceoryx2') == '0.10.0'"]).status().is_ok_and(|s| s.success())
    };
    if py.exists() && has(&py) {
        return Ok(());
    }
    let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
    run(Command::new(python).args(["-m", "venv", ".venv"]))?;
    run(Command::new(&py).args(["-m", "pip", "install", "--quiet", ICEORYX2_PYPI]))
}

/// The Python example against the host link, with the venv required.
fn ipc_python_test() -> Result<()> {
    run(cargo().args(["test", "-p", "tandem-host-sim", "--test", "ipc_python"]).env("TANDEM_REQUIRE_PYTHON", "1"))
}

fn test() -> Result<()> {
    setup_targets()?;
    setup_rt_tests()?;
    build_embedded()?;
    clippy()?;
    setup_python_venv()?;
    workspace_tests()?;
    vcan::vcan_tests()?;
    ipc_python_test()?;
    eprintln!("xtask: all test steps passed");
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("test") => test(),
        Some("bench-kernel") => bench_kernel::bench_kernel(),
        Some("build-embedded") => {
            setup_targets()?;
            build_embedded()
        }
        Some("vm-setup") => vm::cli_setup(),
        Some("vm-run") => {
            let code = vm::cli_run(args.get(1..).unwrap_or_default())?;
            std::process::exit(code)
        }
        Some("vcan-tests") => vcan::vcan_tests(),
        _ => {
            eprintln!("usage: cargo xtask <test|build-embedded|bench-kernel|vm-setup|vm-run|vcan-tests>");
            bail!("unknown or missing xtask command")
        }
    }
}
