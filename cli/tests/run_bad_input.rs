//! Bad input to `tandem run` is refused before anything starts: exit code
//! 2, a message naming the file, the key or the folder, and no report
//! folder or process left behind.

use std::path::{Path, PathBuf};
use std::process::Command;

fn folder(tag: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("run-bad-{tag}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .arg("run")
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

#[test]
fn bad_scenarios_and_report_folders_exit_2_before_anything_starts() {
    let d = folder("all");
    let report = d.join("report");
    let r = report.to_str().unwrap();
    let mass = d.join("mass.toml");
    std::fs::write(
        &mass,
        "name = \"m\"\nduration = 2.0\n[plant]\nobject_mass = 1e300\n",
    )
    .unwrap();
    let unknown = d.join("unknown.toml");
    std::fs::write(&unknown, "name = \"u\"\nduration = 2.0\n[human]\nmas = 1\n").unwrap();
    let planner =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/planner/planner_demo.toml");
    let missing = d.join("missing.toml");
    let good = scenarios().join("handover.toml");
    let file = d.join("file");
    std::fs::write(&file, "").unwrap();
    let in_file = file.join("r");
    let contact = |tag: &str, body: &str| {
        let p = d.join(format!("{tag}.toml"));
        std::fs::write(
            &p,
            format!("name = \"c\"\nduration = 10.0\n[contact]\nobject = \"box\"\n{body}"),
        )
        .unwrap();
        p
    };
    let step = contact(
        "step",
        "[contact.partner]\ntargets = [{ at = 1.0, rotation_deg = 45.0 }]\n",
    );
    let torque = contact(
        "torque",
        "[contact.planner]\ntorque_limit = 0.5\n[contact.partner]\ntargets = [{ at = 1.0, rotation_deg = 180.0 }]\n",
    );
    let start = contact(
        "start",
        "start = { right = 0, left = 99 }\n[contact.partner]\ntargets = [{ at = 1.0, rotation_deg = 90.0 }]\n",
    );
    let events = contact(
        "events",
        "[contact.partner]\ntargets = [{ at = 1.0, rotation_deg = 90.0 }]\n[[events]]\nat = 1.0\noperator = \"hold\"\n",
    );
    let no_object = d.join("no-object.toml");
    std::fs::write(
        &no_object,
        "name = \"c\"\nduration = 10.0\n[contact]\nobject = \"nope.toml\"\n[contact.partner]\ntargets = [{ at = 1.0, rotation_deg = 90.0 }]\n",
    )
    .unwrap();
    let cases: Vec<(Vec<&str>, String)> = vec![
        (
            vec!["--in-process", events.to_str().unwrap(), "--report", r],
            format!(
                "{}: contact: a [contact] scenario cannot have [[events]] (the joint turn drives the session alone)",
                events.display()
            ),
        ),
        (
            vec!["--in-process", step.to_str().unwrap(), "--report", r],
            format!(
                "{}: contact.partner.targets[0].rotation_deg: 45 is not a multiple of the abstract state step 90°",
                step.display()
            ),
        ),
        (
            vec!["--in-process", torque.to_str().unwrap(), "--report", r],
            format!(
                "{}: contact.partner.targets[0] (180°): unreachable with object `box`: goal unreachable: from the start only -30° … 30° can be reached; the edges out of those states are blocked by: the partner's torque would exceed the limit",
                torque.display()
            ),
        ),
        (
            vec!["--in-process", start.to_str().unwrap(), "--report", r],
            "contact.start: contact indices must be below 16".into(),
        ),
        (
            vec!["--in-process", no_object.to_str().unwrap(), "--report", r],
            "contact.object: nope.toml: cannot read".into(),
        ),
        (
            vec![mass.to_str().unwrap(), "--report", r],
            format!(
                "{}: [plant] object_mass = 1e300: outside the plausible range [0, 200] kg",
                mass.display()
            ),
        ),
        (
            vec![unknown.to_str().unwrap(), "--report", r],
            "unknown field `mas`".into(),
        ),
        (
            vec![planner.to_str().unwrap(), "--report", r],
            "a planner script".into(),
        ),
        (
            vec![missing.to_str().unwrap(), "--report", r],
            format!("reading {}: No such file or directory", missing.display()),
        ),
        (
            vec![good.to_str().unwrap(), "--report", "/proc/x"],
            "creating report folder /proc/x: No such file or directory".into(),
        ),
        (
            vec![
                good.to_str().unwrap(),
                "--report",
                in_file.to_str().unwrap(),
            ],
            format!(
                "creating report folder {}: Not a directory",
                in_file.display()
            ),
        ),
    ];
    for (args, want) in cases {
        let (code, err) = run(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(&want), "{args:?}: `{want}` not in {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!report.exists(), "{args:?} created the report folder");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// A scenario from pixels whose vision node cannot run is refused before
/// anything starts, naming the file, the key and what is missing.
#[test]
fn a_pixel_scenario_without_its_vision_node_exits_2() {
    let d = folder("pixels");
    let report = d.join("report");
    let scenario = scenarios().join("pixels-false-positive.toml");
    let s = scenario.display().to_string();
    let missing = d.join("no-node.py");
    let no_cv2 = d.join("python-without-cv2");
    // An interpreter that fails to import anything: as a Python without OpenCV.
    std::fs::write(
        &no_cv2,
        "#!/bin/sh\necho \"ModuleNotFoundError: No module named 'cv2'\" >&2\nexit 1\n",
    )
    .unwrap();
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&no_cv2, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    let cases = [
        (
            ("TANDEM_VISION_NODE", missing.display().to_string()),
            format!(
                "{s}: [vision] source = \"pixels\": TANDEM_VISION_NODE={}: no such file",
                missing.display()
            ),
        ),
        (
            ("TANDEM_PYTHON", no_cv2.display().to_string()),
            format!(
                "{s}: [vision] source = \"pixels\": the vision node's Python {} lacks OpenCV or numpy (ModuleNotFoundError: No module named 'cv2')",
                no_cv2.display()
            ),
        ),
    ];
    for in_process in [true, false] {
        for ((key, value), want) in &cases {
            let mut cmd = Command::new(env!("CARGO_BIN_EXE_tandem"));
            cmd.arg("run").arg(&scenario).arg("--report").arg(&report);
            if in_process {
                cmd.arg("--in-process");
            }
            let out = cmd
                .env("RUST_LOG", "warn")
                .env(key, value)
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{key}: {err}");
            assert!(err.contains(want.as_str()), "`{want}` not in {err}");
            assert!(!report.exists(), "{key} created the report folder");
        }
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn bad_assist_sections_name_the_key() {
    let d = folder("assist");
    let report = d.join("report");
    let r = report.to_str().unwrap();
    let good = std::fs::read_to_string(scenarios().join("co-carry-obstacle.toml")).unwrap();
    let case = |tag: &str, from: &str, to: &str| {
        assert!(good.contains(from), "{from}");
        let p = d.join(format!("{tag}.toml"));
        std::fs::write(&p, good.replacen(from, to, 1)).unwrap();
        p
    };
    let cases = [
        (
            case("deadline", "deadline = 0.3", "deadline = 0.0"),
            "assist.deadline: 0 s must be in (0, duration]",
        ),
        (
            case(
                "workspace",
                "workspace = \"obstacle\"",
                "workspace = \"no-such-ws.toml\"",
            ),
            "assist.workspace `no-such-ws.toml`",
        ),
        (
            case("horizon", "horizon = 1.2", "horizon = 3.0"),
            "assist.horizon: 3 s must be ≥ waypoint_interval and at most 4 of them",
        ),
        (
            case("margin", "margin = 0.05", "margin = -1.0"),
            "assist.rrt.margin: -1 must be ≥ 0",
        ),
        (
            case("gating", "trust_gating = true", "trust_gating = false"),
            "assist: the planner plans while the trust gate is open",
        ),
        (
            case("unknown", "deadline = 0.3", "deadline = 0.3\ndeadlin = 1.0"),
            "unknown field `deadlin`",
        ),
    ];
    for (p, want) in &cases {
        let (code, err) = run(&[p.to_str().unwrap(), "--in-process", "--report", r]);
        assert_eq!(code, 2, "{}: {err}", p.display());
        assert!(err.contains(&p.display().to_string()), "{err}");
        assert!(err.contains(want), "want {want:?} in {err}");
        assert!(!report.exists(), "{}", p.display());
    }
    assert!(!report.exists());
}
