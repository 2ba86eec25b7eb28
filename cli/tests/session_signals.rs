//! One session, one lifetime: `tandem run` (the real binary) stopped by a
//! signal, or losing a child to SIGKILL, leaves no process and nothing in
//! `/dev/shm` behind, and still writes its report. Waits are hang guards
//! only (generous bounds on events, never timed assertions on behaviour),
//! except the 2 s in which the session's processes must be gone.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const EXE: &str = env!("CARGO_BIN_EXE_tandem");

fn scenario(name: &str) -> String {
    format!("{}/../scenarios/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tandem-signals-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// `tandem run ARGS…` as the leader of its own process group (as a shell
/// would start it), its output to files in `dir`.
fn start(dir: &Path, args: &[&str]) -> Child {
    use std::os::unix::process::CommandExt;
    std::fs::create_dir_all(dir).unwrap();
    let out = std::fs::File::create(dir.join("stdout.txt")).unwrap();
    let err = std::fs::File::create(dir.join("stderr.txt")).unwrap();
    Command::new(EXE)
        .arg("run")
        .args(args)
        .arg("--report")
        .arg(dir.join("report"))
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .env("RUST_LOG", "warn")
        .process_group(0)
        .spawn()
        .unwrap()
}

/// Wait (hang guard) until the kernel of scenario `name` runs its loop.
fn wait_for_loop(run: &mut Child, dir: &Path, name: &str) {
    let log = dir.join("report").join(name).join("logs/kernel.log");
    let t = Instant::now();
    loop {
        if std::fs::read_to_string(&log).is_ok_and(|t| t.contains("loop starts")) {
            return;
        }
        if let Ok(Some(s)) = run.try_wait() {
            panic!("tandem run ended ({s}) before the kernel's loop started");
        }
        assert!(
            t.elapsed() < Duration::from_secs(90),
            "the kernel never started"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `(pid, pgid, name)` of every process whose parent is `parent`.
fn children_of(parent: u32) -> Vec<(u32, u32, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // pid (comm) state ppid pgrp …
        let Some(rest) = stat.rsplit_once(") ").map(|x| x.1) else {
            continue;
        };
        let f: Vec<&str> = rest.split_whitespace().collect();
        if f.get(1).and_then(|p| p.parse::<u32>().ok()) == Some(parent) {
            let cmd = std::fs::read_to_string(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let name = cmd.split('\0').nth(1).unwrap_or("").to_owned();
            out.push((pid, f[2].parse().unwrap_or(0), name));
        }
    }
    out
}

/// Whether `pid` exists and is not a zombie.
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| s.rsplit_once(") ").map(|x| x.1.starts_with('Z')))
        .is_some_and(|zombie| !zombie)
}

/// Whether any process of group `pgid` exists and is not a zombie.
fn group_alive(pgid: u32) -> bool {
    std::fs::read_dir("/proc").unwrap().flatten().any(|e| {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            return false;
        };
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .ok()
            .and_then(|s| {
                let rest = s.rsplit_once(") ")?.1.to_owned();
                let f: Vec<&str> = rest.split_whitespace().collect();
                Some(f.first() != Some(&"Z") && f.get(2)?.parse::<u32>().ok()? == pgid)
            })
            .unwrap_or(false)
    })
}

/// Wait for `run` to exit (hang guard); its exit code.
fn wait_exit(run: &mut Child) -> i32 {
    use std::os::unix::process::ExitStatusExt;
    let t = Instant::now();
    loop {
        if let Some(s) = run.try_wait().unwrap() {
            return s.code().unwrap_or_else(|| 128 + s.signal().unwrap_or(0));
        }
        if t.elapsed() > Duration::from_secs(120) {
            let _ = run.kill();
            panic!("tandem run did not end");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Nothing of session PID `pid` is left in /dev/shm or iceoryx2's folder.
fn assert_no_resources(pid: u32) {
    let tag = format!("run-{pid}-");
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(&tag))
        .collect();
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
    if let Ok(d) = std::fs::read_dir("/tmp/iceoryx2") {
        let left: Vec<String> = d
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(&tag))
            .collect();
        assert!(left.is_empty(), "left in iceoryx2's folder: {left:?}");
    }
}

/// The session's processes (and their group) are gone within 2 s of the
/// parent's exit.
fn assert_no_processes(children: &[(u32, u32, String)]) {
    let t = Instant::now();
    while children.iter().any(|c| alive(c.0) || group_alive(c.1)) {
        assert!(
            t.elapsed() < Duration::from_secs(2),
            "left running: {:?}",
            children
                .iter()
                .filter(|c| alive(c.0))
                .map(|c| &c.2)
                .collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

#[test]
fn a_stop_signal_stops_the_session_with_a_protective_stop_and_an_interrupted_report() {
    let cases = [
        (libc::SIGTERM, false, "SIGTERM"),
        (libc::SIGINT, false, "SIGINT"),
        (libc::SIGINT, true, "SIGINT"),
        (libc::SIGHUP, false, "SIGHUP"),
    ];
    for (sig, to_group, name) in cases {
        let dir = out_dir(&format!("{name}-{to_group}"));
        let mut run = start(
            &dir,
            &[
                &scenario("stop-and-go.toml"),
                &scenario("false-positive.toml"),
            ],
        );
        let pid = run.id();
        wait_for_loop(&mut run, &dir, "stop-and-go");
        let children = children_of(pid);
        assert!(children.len() >= 4, "{children:?}");
        // The children run in a group of their own (a Ctrl-C at the
        // terminal reaches only `tandem run`).
        assert!(children.iter().all(|c| c.1 != pid && c.1 == children[0].1));
        // SAFETY: kill(2) on our own child (or its group) with a valid signal.
        unsafe {
            if to_group {
                libc::killpg(pid as libc::pid_t, sig);
            } else {
                libc::kill(pid as libc::pid_t, sig);
            }
        }
        let code = wait_exit(&mut run);
        let ctx = format!(
            "{name} to the {}",
            if to_group { "group" } else { "parent" }
        );
        assert_eq!(code, 128 + sig, "{ctx}: {}", read(&dir.join("stderr.txt")));
        assert_no_processes(&children);
        assert_no_resources(pid);
        let html = read(&dir.join("report/index.html"));
        assert!(html.contains(&format!("Interrupted by {name}")), "{ctx}");
        assert!(
            html.contains("stop-requested") && html.contains("protective stop on"),
            "{ctx}: the kernel's protective stop is not in the report"
        );
        assert!(html.contains("not run: the run was interrupted"), "{ctx}");
        let err = read(&dir.join("stderr.txt"));
        assert!(
            err.contains(&format!("interrupted by {name}")),
            "{ctx}: {err}"
        );
        // The second scenario was never started.
        assert!(!dir.join("report/false-positive/logs").exists(), "{ctx}");
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn a_child_killed_ends_the_session_naming_it_and_leaves_nothing() {
    for victim in ["plant", "kernel", "vision", "planner"] {
        let dir = out_dir(&format!("kill-{victim}"));
        let mut run = start(&dir, &[&scenario("stop-and-go.toml")]);
        let pid = run.id();
        wait_for_loop(&mut run, &dir, "stop-and-go");
        let children = children_of(pid);
        let target = children
            .iter()
            .find(|c| c.2 == victim)
            .unwrap_or_else(|| panic!("no {victim} among {children:?}"));
        // SAFETY: kill(2) on a process of our own session.
        unsafe {
            libc::kill(target.0 as libc::pid_t, libc::SIGKILL);
        }
        let code = wait_exit(&mut run);
        assert_eq!(code, 1, "{victim}: {}", read(&dir.join("stderr.txt")));
        assert_no_processes(&children);
        assert_no_resources(pid);
        let msg = format!("the {victim} process was killed by SIGKILL (signal 9)");
        let out = read(&dir.join("stdout.txt"));
        assert!(out.contains(&msg), "{victim}: {out}");
        let html = read(&dir.join("report/index.html"));
        assert!(html.contains(&msg), "{victim}: not in the report");
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn bad_bus_values_are_refused_before_anything_starts() {
    for (bus, says) in [
        ("bogus", "no network interface bogus"),
        ("can99", "no network interface can99"),
        ("shm:../x", "shared-memory bus name"),
        ("lo", "not a CAN interface"),
    ] {
        let dir = out_dir(&format!("bus-{}", bus.replace(['/', ':', '.'], "_")));
        let mut run = start(&dir, &[&scenario("false-positive.toml"), "--bus", bus]);
        let code = wait_exit(&mut run);
        let err = read(&dir.join("stderr.txt"));
        assert_eq!(code, 2, "--bus {bus}: {err}");
        assert!(
            err.contains(says) && err.contains("--bus"),
            "--bus {bus}: {err}"
        );
        assert!(
            !dir.join("report").exists(),
            "--bus {bus}: a report was started"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn a_bus_in_use_by_another_session_is_refused_with_its_owners_pid() {
    let bus = format!("shm:signals-test-{}", std::process::id());
    let dir_a = out_dir("owner");
    let mut a = start(&dir_a, &[&scenario("stop-and-go.toml"), "--bus", &bus]);
    wait_for_loop(&mut a, &dir_a, "stop-and-go");
    let dir_b = out_dir("second");
    let mut b = start(&dir_b, &[&scenario("false-positive.toml"), "--bus", &bus]);
    let code = wait_exit(&mut b);
    let err = read(&dir_b.join("stderr.txt"));
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("in use by another tandem session")
            && err.contains(&format!("PID {}", a.id())),
        "{err}"
    );
    assert!(children_of(b.id()).is_empty());
    // SAFETY: kill(2) on our own child.
    unsafe {
        libc::kill(a.id() as libc::pid_t, libc::SIGTERM);
    }
    assert_eq!(wait_exit(&mut a), 143);
    let name = bus.trim_start_matches("shm:");
    assert!(!tandem_hostio::bus::shm::path_for(name).exists());
    assert!(!tandem_cli::session::lifetime::owner_path(name).exists());
    assert_no_resources(a.id());
    std::fs::remove_dir_all(&dir_a).ok();
    std::fs::remove_dir_all(&dir_b).ok();
}

#[test]
fn a_standalone_plant_stopped_by_sigterm_prints_its_counters() {
    let bus = format!("shm:plantterm{}", std::process::id());
    let mut plant = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["plant", "--bus", &bus, "--rt-priority", "0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Its first line (the bus) comes after its stop handlers are in place.
    let mut reader = std::io::BufReader::new(plant.stdout.take().unwrap());
    let mut first = String::new();
    std::io::BufRead::read_line(&mut reader, &mut first).unwrap();
    assert!(first.starts_with("tandem plant: bus"), "{first}");
    unsafe { libc::kill(plant.id() as i32, libc::SIGTERM) };
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut reader, &mut rest).unwrap();
    let out = plant.wait_with_output().unwrap();
    let stdout = rest;
    assert!(
        out.status.success(),
        "{:?}: {stdout} {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout
            .lines()
            .any(|l| l.starts_with("tandem plant: PlantStats {")),
        "{stdout}"
    );
}
