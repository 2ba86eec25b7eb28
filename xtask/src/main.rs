//! `cargo xtask …`: project automation (the cargo-xtask convention).
//!
//! `cargo xtask help` lists the commands ([`COMMANDS`]). The two tiers:
//! - `cargo xtask check`: the fast tier (a few minutes): fmt, clippy, rustdoc
//!   with warnings denied, unit tests.
//! - `cargo xtask test`: everything, with its own set-up (what CI runs).
//!
//! Steps run in order and stop at the first failure; each prints what it
//! does. A failing command prints `xtask: error: …` with its causes and
//! exits 1; a usage error prints the usage and exits 2.
//!
//! Package names: host-side packages are found through their targets
//! ([`package_with`]: "the package with the `dbc` test"), so that moving a
//! target between crates or renaming a crate needs no change here. The only
//! names written down are the `no_std` crates in [`EMBEDDED_PACKAGES`].

mod bench_kernel;
mod bench_trajectory;
mod firmware;
mod layers;
mod load_soak;

use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

mod vcan;
mod vm;

/// The `no_std` crates with the kernel lint wall (`[lints.clippy]` in their
/// manifests: no unwrap/expect/panic/unchecked indexing), built and linted
/// for [`EMBEDDED_TARGET`] as well as for the host. The one place package
/// names are written down.
pub const EMBEDDED_PACKAGES: &[&str] = &["tandem-hal", "tandem-canopen", "tandem-kernel"];

/// The embedded target the kernel runs on.
pub const EMBEDDED_TARGET: &str = "thumbv7em-none-eabihf";

/// A command-line mistake: printed with the usage, exit code 2.
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// A `cargo xtask` command.
pub struct Cmd {
    /// Its name on the command line.
    pub name: &'static str,
    /// Another name for it, if any.
    pub alias: Option<&'static str>,
    /// Arguments it takes, for the usage (empty: none).
    pub args: &'static str,
    /// One line for the usage.
    pub about: &'static str,
    /// Runs it with the arguments after its name; returns the exit code.
    pub run: fn(&[String]) -> Result<i32>,
}

/// Run a command that takes no arguments.
fn no_args(args: &[String], f: fn() -> Result<()>) -> Result<i32> {
    if let Some(a) = args.first() {
        return Err(UsageError(format!("unexpected argument `{a}`")).into());
    }
    f().map(|()| 0)
}

/// Every command, in the order of the usage.
pub const COMMANDS: &[Cmd] = &[
    Cmd {
        name: "check",
        alias: None,
        args: "",
        about: "fast tier, minutes: layering, fmt, clippy, rustdoc -D warnings, unit tests",
        run: |a| no_args(a, check),
    },
    Cmd {
        name: "test",
        alias: None,
        args: "",
        about:
            "everything (what CI runs): check's static steps, MSRV, embedded, all tests, example 1",
        run: |a| no_args(a, test),
    },
    Cmd {
        name: "layers",
        alias: None,
        args: "",
        about: "check the crates' dependency direction (hal ← kernel ← sim ← hostio ← cli)",
        run: |a| no_args(a, layers::layers),
    },
    Cmd {
        name: "msrv",
        alias: None,
        args: "",
        about: "cargo check --workspace --all-targets at workspace.package.rust-version",
        run: |a| no_args(a, msrv),
    },
    Cmd {
        name: "build-embedded",
        alias: None,
        args: "",
        about: "release build of the no_std crates for thumbv7em-none-eabihf",
        run: |a| {
            no_args(a, || {
                setup_targets()?;
                build_embedded()
            })
        },
    },
    Cmd {
        name: "vcan-tests",
        alias: None,
        args: "",
        about: "SocketCAN test binaries on a real vcan0 (native, or in the QEMU VM)",
        run: |a| no_args(a, vcan::vcan_tests),
    },
    Cmd {
        name: "test-forest",
        alias: None,
        args: "",
        about: "forest pytest suite (tools/forest/tests) against the release `tandem`",
        run: |a| no_args(a, forest_python_tests),
    },
    Cmd {
        name: "test-intention",
        alias: None,
        args: "",
        about: "intention pytest suite (tools/intention/tests) against the release `tandem`",
        run: |a| no_args(a, intention_python_tests),
    },
    Cmd {
        name: "test-vision",
        alias: None,
        args: "",
        about: "vision pytest suite (tools/vision/tests: OpenCV flow against the renderer)",
        run: |a| no_args(a, vision_python_tests),
    },
    Cmd {
        name: "bench-kinematics",
        alias: None,
        args: "",
        about: "serial-arm kinematics vs Pinocchio (tools/kinematics/bench.py)",
        run: |a| {
            no_args(a, || {
                setup_python_kinematics()?;
                run(Command::new(venv_python()).args(["tools/kinematics/bench.py"]))
            })
        },
    },
    Cmd {
        name: "test-kinematics",
        alias: None,
        args: "",
        about: "serial-arm FK and Jacobian against Pinocchio (pytest, tools/kinematics/tests)",
        run: |a| no_args(a, kinematics_python_tests),
    },
    Cmd {
        name: "python",
        alias: None,
        args: "",
        about: ".venv/ with the bus tests' Python packages",
        run: |a| no_args(a, setup_python),
    },
    Cmd {
        name: "setup-python",
        alias: None,
        args: "",
        about: ".venv/ with every Python package the tests use (bus + tools/forest + tools/intention + tools/vision + tools/kinematics)",
        run: |a| {
            no_args(a, || {
                setup_python()?;
                setup_python_forest()?;
                setup_python_intention()?;
                setup_python_vision()?;
                setup_python_kinematics()
            })
        },
    },
    Cmd {
        name: "vm-setup",
        alias: None,
        args: "",
        about: "install QEMU, build the VM image (Debian kernel, initramfs) in .vm/",
        run: |a| no_args(a, vm::cli_setup),
    },
    Cmd {
        name: "vm-run",
        alias: None,
        args: "[OPTS] -- CMD…",
        about: "run one command in the VM (host chroot with vcan0); see vm-run --help",
        run: vm::cli_run,
    },
    Cmd {
        name: "bench-kernel",
        alias: None,
        args: "",
        about: "kernel tick benchmarks: callgrind, footprint, criterion",
        run: |a| no_args(a, bench_kernel::bench_kernel),
    },
    Cmd {
        name: "bench-trajectory",
        alias: None,
        args: "",
        about: "trajectory generator vs Ruckig: criterion, wall times, callgrind",
        run: |a| no_args(a, bench_trajectory::bench_trajectory),
    },
    Cmd {
        name: "bench-forest",
        alias: None,
        args: "",
        about: "the forest benchmark table (tools/forest/bench.py)",
        run: |a| no_args(a, bench_forest),
    },
    Cmd {
        name: "bench-intention",
        alias: None,
        args: "",
        about: "the intention inference benchmark (tools/intention/bench.py)",
        run: |a| no_args(a, bench_intention),
    },
    Cmd {
        name: "intention-sweep",
        alias: None,
        args: "",
        about: "the intention LSTM sweep (tools/intention/train.py); rewrites kernel/data/intention-default.tdls",
        run: |a| no_args(a, intention_sweep),
    },
    Cmd {
        name: "forest-default",
        alias: None,
        args: "",
        about: "regenerate the shipped default forest (data/default_forest.tdf)",
        run: |a| no_args(a, forest_default),
    },
    Cmd {
        name: "load-soak",
        alias: None,
        args: load_soak::ARGS,
        about: "every scenario as processes with every core busy, N times (default 10)",
        run: load_soak::load_soak,
    },
    Cmd {
        name: "firmware",
        alias: None,
        args: "[--write-docs]",
        about: "the kernel on Cortex-M7/M4F in QEMU: byte-identical replays, no-panic check, budget table",
        run: firmware::firmware,
    },
    Cmd {
        name: "help",
        alias: Some("--help"),
        args: "",
        about: "print this usage (also --help, -h)",
        run: |_| {
            print!("{}", usage());
            Ok(0)
        },
    },
];

/// The usage text: every command with its line.
pub fn usage() -> String {
    let label = |c: &Cmd| {
        let mut l = c.name.to_string();
        if !c.args.is_empty() {
            l.push(' ');
            l.push_str(c.args);
        }
        l
    };
    let width = COMMANDS
        .iter()
        .map(|c| label(c).chars().count())
        .max()
        .unwrap_or(0);
    let mut s = String::from("usage: cargo xtask <COMMAND> [ARGS]\n\ncommands:\n");
    for c in COMMANDS {
        let l = label(c);
        let pad = width - l.chars().count();
        s.push_str(&format!("  {l}{:pad$}  {}\n", "", c.about));
    }
    s.push_str(
        "\n`cargo xtask check` before a commit; `cargo xtask test` is what CI runs (.ci/run).\n",
    );
    s
}

/// Find a command by name or alias (`-h` is `help` too).
pub fn find_command(name: &str) -> Option<&'static Cmd> {
    let name = if name == "-h" { "help" } else { name };
    COMMANDS
        .iter()
        .find(|c| c.name == name || c.alias == Some(name))
}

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

/// `cargo metadata --no-deps` of the workspace.
pub fn metadata() -> Result<Value> {
    let out = cargo()
        .args(["metadata", "--no-deps", "--format-version", "1"])
        .current_dir(root())
        .stderr(std::process::Stdio::inherit())
        .output()
        .context("spawning cargo metadata")?;
    if !out.status.success() {
        bail!("cargo metadata failed ({})", out.status);
    }
    serde_json::from_slice(&out.stdout).context("parsing cargo metadata")
}

/// A workspace package, as [`package_with`] finds it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Package {
    /// Its name (for `-p`).
    pub name: String,
    /// The folder of its `Cargo.toml`.
    pub dir: PathBuf,
}

/// The packages of `cargo metadata` output with a target of this kind
/// (`bin`, `test`, `example`, `bench`) and name.
pub fn packages_with(meta: &Value, kind: &str, target: &str) -> Vec<Package> {
    let mut found = Vec::new();
    for pkg in meta["packages"].as_array().into_iter().flatten() {
        let has = pkg["targets"].as_array().into_iter().flatten().any(|t| {
            t["name"] == target
                && t["kind"]
                    .as_array()
                    .is_some_and(|k| k.iter().any(|k| k == kind))
        });
        if has {
            let manifest = PathBuf::from(pkg["manifest_path"].as_str().unwrap_or_default());
            found.push(Package {
                name: pkg["name"].as_str().unwrap_or_default().to_string(),
                dir: manifest.parent().map(Path::to_path_buf).unwrap_or_default(),
            });
        }
    }
    found
}

/// The workspace package that has the target `kind` `target` (e.g. the
/// `test` `dbc`): host-side targets are found this way, not by package name.
pub fn package_with(kind: &str, target: &str) -> Result<Package> {
    let meta = metadata()?;
    let mut found = packages_with(&meta, kind, target);
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => bail!("no workspace package has a {kind} target named `{target}`"),
        _ => bail!(
            "several workspace packages have a {kind} target named `{target}`: {:?}",
            found.iter().map(|p| &p.name).collect::<Vec<_>>()
        ),
    }
}

/// `-p P` for each of [`EMBEDDED_PACKAGES`].
fn embedded_package_args() -> Vec<&'static str> {
    EMBEDDED_PACKAGES.iter().flat_map(|p| ["-p", *p]).collect()
}

pub fn setup_targets() -> Result<()> {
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
    run(cargo()
        .args(["build", "--release"])
        .args(embedded_package_args())
        .args(["--target", EMBEDDED_TARGET]))
}

/// `cargo fmt --all -- --check`.
fn fmt_check() -> Result<()> {
    run(cargo().args(["fmt", "--all", "--", "--check"]))
        .context("formatting differs from rustfmt's (run `cargo fmt --all`)")
}

/// Clippy on every target of every workspace package, warnings denied.
fn clippy_workspace() -> Result<()> {
    run(cargo().args([
        "clippy",
        "--workspace",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ]))
}

/// The kernel's lint wall (no unwrap/expect/panic/unchecked indexing), on
/// the libraries of [`EMBEDDED_PACKAGES`], for the host and the embedded
/// target.
fn clippy() -> Result<()> {
    run(cargo()
        .arg("clippy")
        .args(embedded_package_args())
        .args(["--lib", "--", "-D", "warnings"]))?;
    run(cargo().arg("clippy").args(embedded_package_args()).args([
        "--lib",
        "--target",
        EMBEDDED_TARGET,
        "--",
        "-D",
        "warnings",
    ]))
}

/// `cargo doc --workspace --no-deps` with rustdoc's warnings denied
/// (broken intra-doc links, unclosed HTML, …).
fn doc() -> Result<()> {
    let mut flags = std::env::var("RUSTDOCFLAGS").unwrap_or_default();
    if !flags.is_empty() {
        flags.push(' ');
    }
    flags.push_str("-D warnings");
    run(cargo()
        .args(["doc", "--workspace", "--no-deps"])
        .env("RUSTDOCFLAGS", flags))
}

/// The fast tests: every library's and binary's unit tests (no integration
/// tests, no doctests), and xtask's own.
fn unit_tests() -> Result<()> {
    run(cargo().args([
        "test",
        "--workspace",
        "--exclude",
        "xtask",
        "--lib",
        "--bins",
    ]))?;
    run(cargo().args(["test", "-p", "xtask"]))
}

// ---- MSRV -------------------------------------------------------------------

/// `rust-version` of `[workspace.package]` in a root `Cargo.toml`.
pub fn workspace_rust_version(manifest: &str) -> Option<String> {
    let mut in_section = false;
    for line in manifest.lines() {
        let line = line.split('#').next().unwrap_or_default().trim();
        if line.starts_with('[') {
            in_section =
                line.trim_start_matches('[').trim_end_matches(']').trim() == "workspace.package";
            continue;
        }
        if !in_section {
            continue;
        }
        if let Some((key, value)) = line.split_once('=') {
            if key.trim() == "rust-version" {
                let v = value.trim().trim_matches('"').trim();
                return (!v.is_empty()).then(|| v.to_string());
            }
        }
    }
    None
}

/// The installed rustup toolchain for a declared `rust-version` ("1.95" or
/// "1.95.0"), from `rustup toolchain list` output: a toolchain named
/// `1.95.N-<host>` (for "1.95": the highest N installed).
pub fn toolchain_for(version: &str, toolchain_list: &str) -> Option<String> {
    let want: Vec<u32> = version
        .split('.')
        .map(|p| p.parse().ok())
        .collect::<Option<_>>()?;
    if want.len() < 2 || want.len() > 3 {
        return None;
    }
    let mut best: Option<(u32, String)> = None;
    for line in toolchain_list.lines() {
        let Some(name) = line.split_whitespace().next() else {
            continue;
        };
        let channel = name.split('-').next().unwrap_or_default();
        let Some(have) = channel
            .split('.')
            .map(|p| p.parse::<u32>().ok())
            .collect::<Option<Vec<u32>>>()
        else {
            continue;
        };
        if have.len() != 3 || have[..want.len()] != want[..] {
            continue;
        }
        if best.as_ref().is_none_or(|(patch, _)| have[2] > *patch) {
            best = Some((have[2], name.to_string()));
        }
    }
    best.map(|(_, name)| name)
}

/// `cargo xtask msrv`: `cargo check --workspace --all-targets` with the
/// toolchain of the declared `workspace.package.rust-version`, so that the
/// declaration is what is actually built.
fn msrv() -> Result<()> {
    let manifest_path = root().join("Cargo.toml");
    let manifest = std::fs::read_to_string(&manifest_path)
        .with_context(|| format!("reading {}", manifest_path.display()))?;
    let version = workspace_rust_version(&manifest)
        .context("the root Cargo.toml declares no [workspace.package] rust-version")?;
    let list = Command::new("rustup")
        .args(["toolchain", "list"])
        .output()
        .context("running `rustup toolchain list` (the MSRV build needs rustup)")?;
    let list = String::from_utf8_lossy(&list.stdout);
    let Some(toolchain) = toolchain_for(&version, &list) else {
        let installed: Vec<&str> = list
            .lines()
            .filter_map(|l| l.split_whitespace().next())
            .collect();
        bail!(
            "MSRV: the workspace declares rust-version = \"{version}\" (root Cargo.toml, \
             [workspace.package]), but no rustup toolchain {version}{} is installed \
             (installed: {}); install it with `rustup toolchain install {version}` or \
             change the declaration to a version that is built",
            if version.matches('.').count() == 1 {
                ".x"
            } else {
                ""
            },
            installed.join(", ")
        );
    };
    eprintln!("xtask: MSRV {version} (workspace.package.rust-version): toolchain {toolchain}");
    let rustup_run = |args: &[&str]| {
        let mut c = Command::new("rustup");
        c.args(["run", &toolchain]).args(args);
        // Whatever toolchain runs xtask must not leak into the MSRV build.
        for var in ["RUSTUP_TOOLCHAIN", "CARGO", "RUSTC", "RUSTDOC"] {
            c.env_remove(var);
        }
        c
    };
    run(&mut rustup_run(&["rustc", "--version"]))?;
    run(&mut rustup_run(&[
        "cargo",
        "check",
        "--workspace",
        "--all-targets",
    ]))
    .with_context(|| format!("the workspace does not build with its declared MSRV {version}"))
}

/// Install the Debian package `package` with apt (as root, or through
/// `sudo -n`) when `probe` does not run; an error if it still does not.
pub fn apt_install_if_missing(package: &str, probe: &[&str]) -> Result<()> {
    let have = || {
        probe
            .split_first()
            .is_some_and(|(c, a)| Command::new(c).args(a).output().is_ok())
    };
    if have() {
        return Ok(());
    }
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
    if apt(&["install", "-y", "-q", package]).is_err() {
        apt(&["update", "-q"])?;
        apt(&["install", "-y", "-q", package])?;
    }
    if !have() {
        bail!("{package} installed but `{}` does not run", probe.join(" "));
    }
    Ok(())
}

/// `cyclictest` (Debian package `rt-tests`) for the `tandem jitter` tests:
/// installed with apt when missing (as root, or through `sudo -n`), and
/// required from then on (`TANDEM_REQUIRE_CYCLICTEST`), so that its test
/// cannot skip silently.
fn setup_rt_tests() -> Result<()> {
    apt_install_if_missing("rt-tests", &["cyclictest", "--help"])?;
    std::env::set_var("TANDEM_REQUIRE_CYCLICTEST", "1");
    Ok(())
}

fn xtask_tests() -> Result<()> {
    run(cargo().args(["test", "-p", "xtask"]))
}

/// The README's example 1 runs as it says: the kernel on the mock HAL goes
/// Active, and the partner's push along +x moves it along +x.
fn example_minimal_hal() -> Result<()> {
    let mut cmd = cargo();
    cmd.args([
        "run",
        "-q",
        "-p",
        "tandem-kernel",
        "--example",
        "01_minimal_hal",
    ])
    .current_dir(root());
    eprintln!("xtask: $ {:?}", cmd);
    let out = cmd.output().context("spawning the example")?;
    let text = String::from_utf8_lossy(&out.stdout);
    print!("{text}");
    if !out.status.success() {
        bail!("example 01_minimal_hal failed with {}", out.status);
    }
    let last = text.lines().last().unwrap_or_default();
    let x: f64 = last
        .split("x = ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .with_context(|| format!("example 01_minimal_hal: no `x = …` in its last line `{last}`"))?;
    if !last.contains("active") || x <= 0.0 {
        bail!("example 01_minimal_hal: expected an active kernel moved along +x, got `{last}`");
    }
    Ok(())
}

fn workspace_tests() -> Result<()> {
    // The scenarios from pixels run the OpenCV vision node.
    setup_python_vision()?;
    run(cargo()
        .args(["test", "--workspace", "--exclude", "xtask"])
        .env("TANDEM_REQUIRE_VISION", "1"))
}

/// The iceoryx2 version the Python example needs (same as the Rust crate).
const ICEORYX2_PYPI: &str = "iceoryx2==0.10.0";

/// The Python example against the host link, with the venv required.
fn ipc_python_test() -> Result<()> {
    // The OpenCV vision node is one of the publishers it runs.
    setup_python_vision()?;
    let pkg = package_with("test", "ipc_python")?;
    run(cargo()
        .args(["test", "-p", &pkg.name, "--test", "ipc_python"])
        .env("TANDEM_REQUIRE_PYTHON", "1"))
}

/// Python packages the bus tests use (cantools for the DBC, python-can for
/// the SocketCAN interoperability check; canopen for the third-party master
/// of the `vcan_canopen` test).
const PY_PACKAGES: [&str; 4] = [
    "cantools==45.1.0",
    "python-can==4.6.1",
    "canopen==2.4.1",
    ICEORYX2_PYPI,
];

/// Create `.venv/` with the bus tests' Python packages (idempotent).
fn setup_python() -> Result<()> {
    let venv = root().join(".venv");
    let py = venv_python();
    if !py.exists() {
        let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
        run(Command::new(python).args(["-m", "venv"]).arg(&venv))?;
    }
    let check = Command::new(&py)
        .args(["-c", "import cantools, can, canopen, iceoryx2, importlib.metadata as m; assert m.version('iceoryx2') == '0.10.0'"])
        .status();
    if !check.map(|s| s.success()).unwrap_or(false) {
        run(Command::new(&py)
            .args(["-m", "pip", "install", "--quiet"])
            .args(PY_PACKAGES))?;
    }
    Ok(())
}

/// The DBC against the codec through cantools.
fn dbc_tests() -> Result<()> {
    let pkg = package_with("test", "dbc")?;
    run(cargo().args([
        "test",
        "-p",
        &pkg.name,
        "--features",
        &format!("{}/python-tests", pkg.name),
        "--test",
        "dbc",
    ]))
}

// ---- forest (issue 5) -------------------------------------------------------

fn venv_python() -> PathBuf {
    root().join(".venv").join("bin").join("python")
}

/// Install the pinned tools/forest requirements into `.venv` (once per
/// requirements file content).
fn setup_python_forest() -> Result<()> {
    install_requirements("tools/forest/requirements.txt", ".tandem-requirements")
}

/// Install the pinned tools/intention requirements (Keras, JAX, ONNX
/// Runtime) into `.venv` (once per requirements file content).
fn setup_python_intention() -> Result<()> {
    install_requirements(
        "tools/intention/requirements.txt",
        ".tandem-requirements-intention",
    )
}

/// Install the pinned tools/vision requirements (OpenCV) into `.venv` (once
/// per requirements file content).
fn setup_python_vision() -> Result<()> {
    install_requirements(
        "tools/vision/requirements.txt",
        ".tandem-vision-requirements",
    )
}

/// Install the pinned tools/kinematics requirements (Pinocchio) into
/// `.venv` (once per requirements file content).
fn setup_python_kinematics() -> Result<()> {
    install_requirements(
        "tools/kinematics/requirements.txt",
        ".tandem-kinematics-requirements",
    )
}

/// The serial-arm agreement tests (pytest, tools/kinematics/tests): the
/// kernel's FK and Jacobian (`kinematics_dump` example) against Pinocchio
/// and the published DH tables.
fn kinematics_python_tests() -> Result<()> {
    setup_python_kinematics()?;
    let pkg = package_with("example", "kinematics_dump")?;
    run(cargo().args(["build", "-p", &pkg.name, "--example", "kinematics_dump"]))?;
    run(Command::new(venv_python())
        .args(["-m", "pytest", "-q", "tools/kinematics/tests"])
        .env(
            "TANDEM_KINEMATICS_DUMP",
            target_dir().join("debug/examples/kinematics_dump"),
        ))
}

/// `pip install -r REQ` into `.venv` (created if missing) unless
/// `.venv/STAMP` holds the file's current content.
fn install_requirements(req: &str, stamp: &str) -> Result<()> {
    let req = root().join(req);
    let want =
        std::fs::read_to_string(&req).with_context(|| format!("reading {}", req.display()))?;
    let stamp = root().join(".venv").join(stamp);
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(want.as_str())
        && venv_python().exists()
    {
        return Ok(());
    }
    if !venv_python().exists() {
        let py = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
        run(Command::new(py).args(["-m", "venv", ".venv"]))?;
    }
    run(Command::new(venv_python()).args(["-m", "pip", "install", "-q", "--upgrade", "pip"]))?;
    run(Command::new(venv_python())
        .args(["-m", "pip", "install", "-q", "-r"])
        .arg(&req))?;
    std::fs::write(&stamp, want)?;
    Ok(())
}

/// The OpenCV vision node's tests (pytest, tools/vision/tests): flow against
/// the renderer's ground truth, the summary, the node's sources, the trust
/// of rendered clips through the release `tandem replay trust`.
fn vision_python_tests() -> Result<()> {
    setup_python()?;
    setup_python_vision()?;
    let tandem = release_tandem()?;
    run(Command::new(venv_python())
        .args(["-m", "pytest", "-q", "tools/vision/tests"])
        .env("TANDEM_BIN", &tandem))
}

/// Build the release `tandem` binary (the Python tools drive it) and return its path.
fn release_tandem() -> Result<PathBuf> {
    let pkg = package_with("bin", "tandem")?;
    run(cargo().args(["build", "--release", "-p", &pkg.name, "--bin", "tandem"]))?;
    Ok(target_dir().join("release/tandem"))
}

/// The scikit-learn agreement, WRF and table-file tests (pytest), against
/// the release `tandem` binary.
fn forest_python_tests() -> Result<()> {
    setup_python_forest()?;
    let tandem = release_tandem()?;
    run(Command::new(venv_python())
        .args(["-m", "pytest", "-q", "tools/forest/tests"])
        .env("TANDEM_BIN", &tandem))
}

/// The intention classifier's tests (pytest: kernel LSTM against Keras in
/// float64, TDLS v1 format, generator), against the release `tandem`.
fn intention_python_tests() -> Result<()> {
    setup_python_intention()?;
    let tandem = release_tandem()?;
    run(Command::new(venv_python())
        .args(["-m", "pytest", "-q", "tools/intention/tests"])
        .env("TANDEM_BIN", &tandem))
}

/// The intention inference benchmark (tools/intention/bench.py: ONNX
/// Runtime and Keras/JAX single steps).
fn bench_intention() -> Result<()> {
    setup_python_intention()?;
    run(Command::new(venv_python()).args(["tools/intention/bench.py"]))
}

/// The Table 1-style sweep of tools/intention/train.py (hidden 8 and 16,
/// train_steps 1 to 120, the FF baseline): the table goes to
/// `target/intention-sweep.md`, the network with the best validation
/// accuracy to `kernel/data/intention-default.tdls`.
fn intention_sweep() -> Result<()> {
    setup_python_intention()?;
    let table = target_dir().join("intention-sweep.md");
    run(Command::new(venv_python())
        .args([
            "tools/intention/train.py",
            "--sweep",
            "--hidden",
            "8",
            "16",
            "--steps",
            "1",
            "5",
            "10",
            "20",
            "40",
            "120",
            "--epochs",
            "40",
            "--ff-epochs",
            "40",
            "--out",
            "kernel/data/intention-default.tdls",
        ])
        .arg("--table")
        .arg(&table))
}

/// The workspace's target folder (`CARGO_TARGET_DIR`, else `target/`).
pub fn target_dir() -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(t) if !t.is_empty() => root().join(t),
        _ => root().join("target"),
    }
}

/// The shipped default forest: `data/default_forest.tdf` of the one
/// workspace package that has it.
fn default_forest_path() -> Result<PathBuf> {
    let meta = metadata()?;
    let mut found: Vec<PathBuf> = meta["packages"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|p| {
            Path::new(p["manifest_path"].as_str()?)
                .parent()
                .map(Path::to_path_buf)
        })
        .map(|d| d.join("data/default_forest.tdf"))
        .filter(|f| f.exists())
        .collect();
    match found.len() {
        1 => Ok(found.remove(0)),
        n => bail!(
            "expected one workspace package with data/default_forest.tdf, found {n}: {found:?}"
        ),
    }
}

/// Regenerate the shipped default forest (`data/default_forest.tdf` of the
/// package that embeds it).
fn forest_default() -> Result<()> {
    let out = default_forest_path()?;
    setup_python_forest()?;
    let tandem = release_tandem()?;
    let demos = root().join("target/forest-demos");
    run(Command::new(&tandem)
        .args(["demos", "--seed", "4", "--out"])
        .arg(&demos))?;
    run(Command::new(venv_python())
        .args([
            "tools/forest/train.py",
            "--follower",
            "human",
            "--trees",
            "20",
            "--depth",
            "8",
            "--shape",
            "per-axis",
        ])
        .arg("--demos")
        .arg(&demos)
        .arg("--bytes")
        .arg(&out))
}

/// The forest benchmark table (tools/forest/bench.py drives criterion,
/// callgrind, emlearn and scikit-learn).
fn bench_forest() -> Result<()> {
    setup_python_forest()?;
    run(Command::new(venv_python()).args(["tools/forest/bench.py"]))
}

/// A named step of `check` or `test`.
type Step = (&'static str, fn() -> Result<()>);

/// Run steps in order, numbered, stopping at the first failure; then one
/// line per step with its time.
fn run_steps(what: &str, steps: &[Step]) -> Result<()> {
    let total = Instant::now();
    let mut times = Vec::new();
    for (i, (name, step)) in steps.iter().enumerate() {
        eprintln!("xtask: {what} [{}/{}] {name}", i + 1, steps.len());
        let t = Instant::now();
        step().with_context(|| format!("{what} step {}/{} `{name}` failed", i + 1, steps.len()))?;
        times.push((name, t.elapsed()));
    }
    for (name, t) in &times {
        eprintln!("xtask: {what}: {name} {:.1} s", t.as_secs_f64());
    }
    eprintln!(
        "xtask: all {} {what} steps passed in {:.1} s",
        steps.len(),
        total.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Static checks shared by `check` and `test`.
const STATIC_STEPS: [Step; 6] = [
    ("rustup target for the embedded build", setup_targets),
    ("crate layering (cargo metadata)", layers::layers),
    ("fmt --check", fmt_check),
    (
        "clippy --workspace --all-targets -D warnings",
        clippy_workspace,
    ),
    ("lint wall on the no_std crates (host and embedded)", clippy),
    ("doc --workspace --no-deps, rustdoc -D warnings", doc),
];

/// `cargo xtask check`: the fast tier.
fn check() -> Result<()> {
    let mut steps = STATIC_STEPS.to_vec();
    steps.push(("unit tests (--lib --bins) and xtask's own", unit_tests));
    run_steps("check", &steps)
}

/// `cargo xtask test`: everything.
fn test() -> Result<()> {
    let mut steps = STATIC_STEPS.to_vec();
    steps.extend_from_slice(&[
        (
            "MSRV build (workspace.package.rust-version)",
            msrv as fn() -> Result<()>,
        ),
        ("cyclictest for the jitter tests", setup_rt_tests),
        ("release build for the embedded target", build_embedded),
        (".venv with the bus tests' Python packages", setup_python),
        ("cargo test --workspace", workspace_tests),
        ("xtask's own tests", xtask_tests),
        ("example 01_minimal_hal runs", example_minimal_hal),
        ("DBC against the codec (cantools)", dbc_tests),
        ("SocketCAN tests on vcan0", vcan::vcan_tests),
        ("Python example against the host link", ipc_python_test),
        ("forest Python tests", forest_python_tests),
        ("intention classifier Python tests", intention_python_tests),
        ("vision Python tests (OpenCV flow)", vision_python_tests),
        (
            "serial-arm kinematics against Pinocchio",
            kinematics_python_tests,
        ),
        (
            "firmware in QEMU: byte-identical replays on Cortex-M7 and M4F, no-panic check",
            firmware_replays,
        ),
    ]);
    run_steps("test", &steps)
}

/// The firmware step of `test` (`cargo xtask firmware`).
fn firmware_replays() -> Result<()> {
    firmware::firmware(&[]).map(|_| ())
}

/// Print a usage error with the usage and exit 2.
fn usage_exit(msg: &str) -> ! {
    eprintln!("xtask: {msg}\n");
    eprint!("{}", usage());
    std::process::exit(2)
}

/// No anyhow `main`: a usage error prints the usage (exit 2), any other
/// error `xtask: error:` and its causes (exit 1), never a backtrace.
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(name) = args.first() else {
        usage_exit("no command given");
    };
    let Some(cmd) = find_command(name) else {
        usage_exit(&format!("unknown command `{name}`"));
    };
    match (cmd.run)(args.get(1..).unwrap_or_default()) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            if let Some(u) = e.downcast_ref::<UsageError>() {
                let sub = if cmd.name == "vm-run" {
                    vm::RUN_USAGE.to_string()
                } else {
                    String::new()
                };
                if sub.is_empty() {
                    usage_exit(&format!("{}: {u}", cmd.name));
                }
                eprintln!("xtask: {}: {u}\n{sub}", cmd.name);
                std::process::exit(2)
            }
            eprintln!("xtask: error: {e}");
            for cause in e.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            std::process::exit(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usage_lists_every_command() {
        let u = usage();
        for c in COMMANDS {
            assert!(u.contains(&format!("  {}", c.name)), "{} missing", c.name);
            assert!(!c.about.is_empty() && !c.about.contains('\n'));
        }
        assert!(find_command("--help").is_some_and(|c| c.name == "help"));
        assert!(find_command("-h").is_some_and(|c| c.name == "help"));
        assert!(find_command("tset").is_none());
        let mut names: Vec<_> = COMMANDS.iter().map(|c| c.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), COMMANDS.len());
    }

    #[test]
    fn extra_arguments_are_usage_errors() {
        let e = no_args(&["--frobnicate".into()], || Ok(())).unwrap_err();
        assert!(e.downcast_ref::<UsageError>().is_some());
        assert_eq!(no_args(&[], || Ok(())).unwrap(), 0);
    }

    #[test]
    fn reads_the_workspace_rust_version() {
        let m = "[package]\nrust-version = \"1.70\"\n[workspace.package]\nversion = \"0.1.0\"\nrust-version = \"1.95\" # MSRV\n[workspace.dependencies]\nrust-version = \"9\"\n";
        assert_eq!(workspace_rust_version(m).as_deref(), Some("1.95"));
        assert_eq!(workspace_rust_version("[workspace]\nmembers = []\n"), None);
        let root = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
        assert!(workspace_rust_version(&root).is_some());
    }

    #[test]
    fn maps_the_msrv_to_an_installed_toolchain() {
        let list = "stable-x86_64-unknown-linux-gnu (active, default)\nnightly-x86_64-unknown-linux-gnu\n1.95.0-x86_64-unknown-linux-gnu\n1.95.2-x86_64-unknown-linux-gnu\n1.9.0-x86_64-unknown-linux-gnu\n";
        assert_eq!(
            toolchain_for("1.95", list).as_deref(),
            Some("1.95.2-x86_64-unknown-linux-gnu")
        );
        assert_eq!(
            toolchain_for("1.95.0", list).as_deref(),
            Some("1.95.0-x86_64-unknown-linux-gnu")
        );
        assert_eq!(toolchain_for("1.85", list), None);
        assert_eq!(
            toolchain_for("1.9", list).as_deref(),
            Some("1.9.0-x86_64-unknown-linux-gnu")
        );
        assert_eq!(toolchain_for("stable", list), None);
        assert_eq!(toolchain_for("1", list), None);
    }

    #[test]
    fn finds_packages_by_target() {
        let meta: Value = serde_json::from_str(
            r#"{"packages":[
                {"name":"a","manifest_path":"/w/a/Cargo.toml","targets":[{"name":"tandem","kind":["bin"]},{"name":"dbc","kind":["test"]}]},
                {"name":"b","manifest_path":"/w/b/Cargo.toml","targets":[{"name":"dbc","kind":["bench"]}]}]}"#,
        )
        .unwrap();
        assert_eq!(
            packages_with(&meta, "test", "dbc"),
            vec![Package {
                name: "a".into(),
                dir: "/w/a".into()
            }]
        );
        assert_eq!(packages_with(&meta, "bench", "dbc")[0].name, "b");
        assert!(packages_with(&meta, "example", "dbc").is_empty());
    }
}
