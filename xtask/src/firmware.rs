//! `cargo xtask firmware [--write-docs]`: the kernel on Cortex-M in QEMU
//! (`firmware/`, design §10).
//!
//! 1. Records three sessions in process with the host build (`tandem
//!    record`: a co-carry, a trust-gated vision run, a WRF forest follower)
//!    and checks that the host replays each byte for byte (`tandem replay
//!    session --expect`).
//! 2. For each board (MPS2 AN500 Cortex-M7 with a double-precision FPU,
//!    AN386 Cortex-M4F with single precision), builds the firmware with
//!    each session embedded, runs it in QEMU (`-icount shift=0`: one
//!    instruction per virtual ns) and fails on any byte of difference
//!    between the telemetry it writes and the host's.
//! 3. The no-panic check: the `no-panic` binary (the kernel with every
//!    stage on, over a HAL the compiler cannot see through) must contain no
//!    call into core's panic machinery; the same binary with an injected
//!    panic must (so the check is shown to catch one).
//! 4. Prints the budget table (instructions per 1 kHz and 200 Hz tick,
//!    tick stack, flash and RAM, `size_of::<Kernel>`); `--write-docs`
//!    writes it to `docs/firmware-budget.md`.

use crate::{cargo, root, run, UsageError};
use anyhow::{bail, Context, Result};
use object::{Object, ObjectSection, ObjectSymbol};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

struct Board {
    key: &'static str,
    machine: &'static str,
    cpu: &'static str,
    feature: &'static str,
    label: &'static str,
}

const BOARDS: [Board; 2] = [
    Board {
        key: "an500",
        machine: "mps2-an500",
        cpu: "cortex-m7",
        feature: "board-an500",
        label: "Cortex-M7 (MPS2 AN500), FPv5 double precision",
    },
    Board {
        key: "an386",
        machine: "mps2-an386",
        cpu: "cortex-m4",
        feature: "board-an386",
        label: "Cortex-M4F (MPS2 AN386), FPv4 single precision: f64 in software",
    },
];

/// (name, scenario, variant)
const SESSIONS: [(&str, &str, Option<&str>); 3] = [
    ("co-carry", "scenarios/co-carry-lateral.toml", None),
    ("trust-vision", "scenarios/false-positive.toml", None),
    (
        "forest-wrf",
        "scenarios/co-manipulation-followers.toml",
        Some("wrf"),
    ),
];

/// Ticks recorded per session (4 s: taring, enable and the interaction).
const TICKS: u64 = 4000;

/// Longest a QEMU run may take (wall time).
const QEMU_TIMEOUT: Duration = Duration::from_secs(900);

fn out_dir() -> PathBuf {
    root().join("target/firmware-replay")
}

/// `qemu-system-arm` (Debian package `qemu-system-arm`), installed with
/// apt when missing (as root, or through `sudo -n`).
pub fn setup_qemu() -> Result<()> {
    crate::apt_install_if_missing("qemu-system-arm", &["qemu-system-arm", "--version"])
}

fn firmware_cmd(board: &Board, target_dir: &str) -> Command {
    let mut c = cargo();
    c.current_dir(root().join("firmware"));
    c.env("RUSTFLAGS", format!("-C target-cpu={}", board.cpu))
        .env(
            "CARGO_TARGET_DIR",
            root().join("target/firmware").join(target_dir),
        )
        .args(["build", "--release", "--target", crate::EMBEDDED_TARGET]);
    c
}

fn elf_path(target_dir: &str, bin: &str) -> PathBuf {
    root()
        .join("target/firmware")
        .join(target_dir)
        .join(crate::EMBEDDED_TARGET)
        .join("release")
        .join(bin)
}

/// Build the replay firmware for `board` with `session` embedded.
fn build_replay(board: &Board, session: &Path) -> Result<PathBuf> {
    let mut c = firmware_cmd(board, board.key);
    c.env("TANDEM_SESSION", session).args([
        "--features",
        board.feature,
        "--bin",
        "tandem-firmware",
    ]);
    run_in(&mut c, &root().join("firmware"))?;
    Ok(elf_path(board.key, "tandem-firmware"))
}

fn run_in(cmd: &mut Command, dir: &Path) -> Result<()> {
    eprintln!("xtask: $ (in {}) {:?}", dir.display(), cmd);
    let status = cmd.current_dir(dir).status().context("spawning")?;
    if !status.success() {
        bail!("{:?} failed with {status}", cmd);
    }
    Ok(())
}

/// Run `elf` on `board` in QEMU inside `dir`; its stdout.
fn qemu(board: &Board, elf: &Path, dir: &Path) -> Result<String> {
    std::fs::create_dir_all(dir)?;
    let _ = std::fs::remove_file(dir.join("telemetry.bin"));
    let mut c = Command::new("qemu-system-arm");
    c.args([
        "-M",
        board.machine,
        "-cpu",
        board.cpu,
        "-nographic",
        "-monitor",
        "none",
        "-serial",
        "none",
        "-semihosting-config",
        "enable=on,target=native",
        "-icount",
        "shift=0",
        "-kernel",
    ])
    .arg(elf)
    .current_dir(dir)
    .stdout(std::process::Stdio::piped())
    .stderr(std::process::Stdio::piped());
    eprintln!("xtask: $ (in {}) {:?}", dir.display(), c);
    let mut child = c.spawn().context("spawning qemu-system-arm")?;
    let start = Instant::now();
    loop {
        if child.try_wait()?.is_some() {
            break;
        }
        if start.elapsed() > QEMU_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            bail!("QEMU did not finish within {:?}", QEMU_TIMEOUT);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let out = child.wait_with_output()?;
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    if !out.status.success() {
        bail!(
            "the firmware failed on {} ({}):\n{stdout}\n{stderr}",
            board.machine,
            out.status
        );
    }
    Ok(stdout)
}

/// The `key=value` fields of the firmware's `budget …` line.
fn budget_fields(stdout: &str) -> Result<BTreeMap<String, String>> {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("budget "))
        .context("the firmware printed no budget line")?;
    let mut out = BTreeMap::new();
    let mut rest = line.trim_start_matches("budget ");
    while let Some(eq) = rest.find('=') {
        let key = rest[..eq].trim().to_string();
        rest = &rest[eq + 1..];
        let (value, next) = if let Some(r) = rest.strip_prefix('"') {
            let end = r.find('"').unwrap_or(r.len());
            (r[..end].to_string(), r.get(end + 1..).unwrap_or(""))
        } else {
            let end = rest.find(' ').unwrap_or(rest.len());
            (rest[..end].to_string(), &rest[end..])
        };
        out.insert(key, value);
        rest = next;
    }
    Ok(out)
}

fn num(f: &BTreeMap<String, String>, key: &str) -> Result<u64> {
    f.get(key)
        .and_then(|v| v.parse().ok())
        .with_context(|| format!("budget line without `{key}`"))
}

/// Flash (code + read-only data + initialised data) and RAM (data + bss)
/// of an ELF, and the size of the symbol named `exclude` (the embedded
/// session), bytes.
fn elf_sizes(elf: &Path, exclude: &str) -> Result<(u64, u64, u64)> {
    let data = std::fs::read(elf).with_context(|| format!("reading {}", elf.display()))?;
    let file = object::File::parse(&*data).context("parsing the firmware ELF")?;
    let (mut flash, mut ram) = (0u64, 0u64);
    for s in file.sections() {
        let name = s.name().unwrap_or("");
        match name {
            ".vector_table" | ".text" | ".rodata" => flash += s.size(),
            ".data" => {
                flash += s.size();
                ram += s.size();
            }
            ".bss" | ".uninit" => ram += s.size(),
            _ => {}
        }
    }
    let excluded = file
        .symbols()
        .filter(|s| s.name().is_ok_and(|n| n.contains(exclude)))
        .map(|s| s.size())
        .max()
        .unwrap_or(0);
    Ok((flash, ram, excluded))
}

/// Calls (Thumb-2 `BL`, `B.W`) into core's panic machinery from any
/// function that is not itself part of it, in a linked ELF: `(caller,
/// callee)`. Data inside functions (literal pools, marked by `$d` mapping
/// symbols) is skipped.
fn panic_calls(elf: &Path) -> Result<Vec<(String, String)>> {
    let data = std::fs::read(elf).with_context(|| format!("reading {}", elf.display()))?;
    let file = object::File::parse(&*data).context("parsing the ELF")?;
    let text = file.section_by_name(".text").context("no .text")?;
    let (base, bytes) = (text.address(), text.data()?);
    let is_panic = |n: &str| {
        n.contains("9panicking")
            || n.contains("_fail")
            || n.contains("unwrap_failed")
            || n.contains("expect_failed")
            || n.contains("rust_begin_unwind")
    };
    let mut funcs: Vec<(u64, u64, String)> = Vec::new();
    let mut data_marks: Vec<(u64, bool)> = Vec::new(); // (addr, is_data)
    for s in file.symbols() {
        let name = s.name().unwrap_or("").to_string();
        if name == "$d" || name.starts_with("$d.") {
            data_marks.push((s.address(), true));
        } else if name == "$t" || name.starts_with("$t.") {
            data_marks.push((s.address(), false));
        } else if s.kind() == object::SymbolKind::Text && s.size() > 0 {
            funcs.push((s.address() & !1, s.size(), name));
        }
    }
    data_marks.sort();
    let name_at = |addr: u64| {
        funcs
            .iter()
            .find(|(a, size, _)| addr >= *a && addr < a + size)
            .map(|(_, _, n)| n.clone())
    };
    let in_data = |addr: u64| {
        let i = data_marks.partition_point(|(a, _)| *a <= addr);
        i > 0 && data_marks[i - 1].1
    };
    let mut out = Vec::new();
    for (start, size, caller) in &funcs {
        if is_panic(caller) || caller.contains("3fmt") {
            continue;
        }
        let mut pc = *start;
        while pc + 4 <= start + size {
            let off = (pc - base) as usize;
            let Some(h1) = bytes.get(off..off + 2) else {
                break;
            };
            let h1 = u16::from_le_bytes([h1[0], h1[1]]);
            let wide = matches!(h1 >> 11, 0b11101..=0b11111);
            if in_data(pc) {
                // skip to where code resumes (the next `$t` mapping symbol)
                let next = data_marks
                    .iter()
                    .find(|(a, d)| *a > pc && !*d)
                    .map(|(a, _)| *a);
                match next {
                    Some(a) => pc = a,
                    None => break,
                }
                continue;
            }
            if wide {
                if let Some(h2) = bytes.get(off + 2..off + 4) {
                    let h2 = u16::from_le_bytes([h2[0], h2[1]]);
                    // BL (T1) or B.W (T4): 11110 S imm10 | 1 1/0 J1 1 J2 imm11
                    if h1 >> 11 == 0b11110 && (h2 & 0xD000 == 0xD000 || h2 & 0xD000 == 0x9000) {
                        let s = u32::from(h1 >> 10 & 1);
                        let j1 = u32::from(h2 >> 13 & 1);
                        let j2 = u32::from(h2 >> 11 & 1);
                        let i1 = !(j1 ^ s) & 1;
                        let i2 = !(j2 ^ s) & 1;
                        let imm = (s << 24)
                            | (i1 << 23)
                            | (i2 << 22)
                            | (u32::from(h1 & 0x3ff) << 12)
                            | (u32::from(h2 & 0x7ff) << 1);
                        let imm = ((imm << 7) as i32 >> 7) as i64;
                        let target = (pc as i64 + 4 + imm) as u64;
                        if let Some(callee) = name_at(target) {
                            if is_panic(&callee) && !caller.contains("9panicking") {
                                out.push((caller.clone(), callee));
                            }
                        }
                    }
                }
                pc += 4;
            } else {
                pc += 2;
            }
        }
    }
    Ok(out)
}

/// The no-panic check on `board`: the kernel's control path links without
/// any call into the panic machinery; an injected panic is found.
fn no_panic_check(board: &Board) -> Result<(u64, u64)> {
    let dir = format!("{}-no-panic", board.key);
    let mut c = firmware_cmd(board, &dir);
    c.args(["--features", "no-panic-check", "--bin", "no-panic"]);
    run_in(&mut c, &root().join("firmware"))?;
    let elf = elf_path(&dir, "no-panic");
    let calls = panic_calls(&elf)?;
    if !calls.is_empty() {
        bail!(
            "the kernel's control path can panic on {}: {}",
            board.machine,
            calls
                .iter()
                .map(|(a, b)| format!("{a} -> {b}"))
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    let (flash, ram, _) = elf_sizes(&elf, "\u{0}")?;
    // the same target folder: only the firmware crate is rebuilt
    let mut c = firmware_cmd(board, &dir);
    c.args(["--features", "inject-panic", "--bin", "no-panic"]);
    run_in(&mut c, &root().join("firmware"))?;
    if panic_calls(&elf_path(&dir, "no-panic"))?.is_empty() {
        bail!("the no-panic check did not find the injected panic: it cannot fail");
    }
    eprintln!(
        "xtask: no-panic check on {}: no panic path; the injected one is found",
        board.machine
    );
    Ok((flash, ram))
}

/// Run everything; see the module documentation.
pub fn firmware(args: &[String]) -> Result<i32> {
    let write_docs = match args {
        [] => false,
        [a] if a == "--write-docs" => true,
        _ => return Err(UsageError("usage: cargo xtask firmware [--write-docs]".into()).into()),
    };
    crate::setup_targets()?;
    setup_qemu()?;
    let dir = out_dir();
    std::fs::create_dir_all(&dir)?;
    // 1. record and replay on the host
    run(cargo().args(["build", "-p", "tandem-cli", "--bin", "tandem"]))?;
    let tandem = root().join("target/debug/tandem");
    for (name, scenario, variant) in SESSIONS {
        let mut c = Command::new(&tandem);
        c.arg("record")
            .arg(root().join(scenario))
            .args(["--ticks", &TICKS.to_string()])
            .arg("--output")
            .arg(dir.join(format!("{name}.ses")))
            .arg("--telemetry")
            .arg(dir.join(format!("{name}.tel")));
        if let Some(v) = variant {
            c.args(["--variant", v]);
        }
        run(&mut c)?;
        run(Command::new(&tandem)
            .args(["replay", "session", "--input"])
            .arg(dir.join(format!("{name}.ses")))
            .arg("--expect")
            .arg(dir.join(format!("{name}.tel"))))?;
    }
    // 2. each board, each session, byte for byte
    let mut rows = Vec::new();
    let mut sizes = Vec::new();
    for board in &BOARDS {
        let np = no_panic_check(board)?;
        for (name, _, _) in SESSIONS {
            let elf = build_replay(board, &dir.join(format!("{name}.ses")))?;
            let run_dir = dir.join(board.key).join(name);
            let stdout = qemu(board, &elf, &run_dir)?;
            let got = std::fs::read(run_dir.join("telemetry.bin"))
                .context("the firmware wrote no telemetry.bin")?;
            let want = std::fs::read(dir.join(format!("{name}.tel")))?;
            if got != want {
                let at = got
                    .iter()
                    .zip(want.iter())
                    .position(|(a, b)| a != b)
                    .unwrap_or(got.len().min(want.len()));
                bail!(
                    "{name} on {}: the telemetry differs from the host's at byte {at} ({} vs {} bytes)",
                    board.machine,
                    got.len(),
                    want.len()
                );
            }
            eprintln!(
                "xtask: {name} on {}: telemetry identical to the host's ({} bytes)",
                board.machine,
                want.len()
            );
            let f = budget_fields(&stdout)?;
            if num(&f, "calibration_insn")?.abs_diff(30_000) > 80 {
                bail!("the instruction count is not calibrated: {f:?}");
            }
            rows.push((board, name, f));
            if name == "co-carry" {
                let (flash, ram, session) = elf_sizes(&elf, "SESSION")?;
                sizes.push((board, flash - session, ram, np));
            }
        }
    }
    // 3. the table
    let mut t = String::new();
    t.push_str("| board | session | 1 kHz tick mean / max (instructions) | 200 Hz tick mean / max | tick stack (bytes) |\n|---|---|---|---|---|\n");
    for (board, name, f) in &rows {
        t.push_str(&format!(
            "| {} | {name} | {} / {} | {} / {} | {} |\n",
            board.key,
            num(f, "fast_mean_insn")?,
            num(f, "fast_max_insn")?,
            num(f, "slow_mean_insn")?,
            num(f, "slow_max_insn")?,
            num(f, "tick_stack_bytes")?,
        ));
    }
    t.push_str("\n| board | replay firmware flash without the session (bytes) | its RAM (bytes) | kernel + minimal HAL, no-panic build: flash / RAM (bytes) | `size_of::<Kernel<Gantry, 4>>()` |\n|---|---|---|---|---|\n");
    for (board, flash, ram, (npf, npr)) in &sizes {
        let kernel = rows
            .iter()
            .find(|(b, _, _)| b.key == board.key)
            .map(|(_, _, f)| num(f, "kernel_bytes"))
            .transpose()?
            .unwrap_or(0);
        t.push_str(&format!(
            "| {} | {flash} | {ram} | {npf} / {npr} | {kernel} |\n",
            board.key
        ));
    }
    println!("{t}");
    if write_docs {
        let page = root().join("docs/firmware-budget.md");
        let text = format!(
            "# Firmware budget (generated)\n\nGenerated by `cargo xtask firmware --write-docs` on {} \
             (QEMU `-icount shift=0`: instructions, not time; {} ticks per session; see \
             [porting.md](porting.md) for what the figures mean and the goals).\n\n\
             Boards: {}.\n\n{t}",
            today(),
            TICKS,
            BOARDS
                .iter()
                .map(|b| format!("`{}` {}", b.key, b.label))
                .collect::<Vec<_>>()
                .join("; ")
        );
        std::fs::write(&page, text).with_context(|| format!("writing {}", page.display()))?;
        eprintln!("xtask: wrote {}", page.display());
    }
    Ok(0)
}

fn today() -> String {
    Command::new("date")
        .arg("+%Y-%m-%d")
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}
