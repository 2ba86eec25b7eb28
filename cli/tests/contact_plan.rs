//! `tandem contact-plan`: the plan of a shipped object printed, and every
//! bad input refused with exit code 2 and a message naming the cause.

use std::path::{Path, PathBuf};
use std::process::Command;

fn object(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/objects")
        .join(name)
}

/// Run `tandem contact-plan ARGS`; returns (exit code, stdout, stderr).
fn plan(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .arg("contact-plan")
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn prints_the_plan_of_a_half_turn() {
    for name in ["box.toml", "l-shape.toml"] {
        let o = object(name);
        let (code, out, err) = plan(&[
            "--object",
            o.to_str().unwrap(),
            "--goal",
            "180",
            "--goal",
            "-180",
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(out.contains("states expanded of 6400"), "{out}");
        let last = out.lines().last().unwrap();
        assert!(last.contains("180°, R"), "{out}");
        assert!(out.contains("rotate") && out.contains("hand"), "{out}");
    }
    let o = object("box.toml");
    let (code, out, _) = plan(&[
        "--object",
        o.to_str().unwrap(),
        "--goal",
        "90",
        "--constraints",
    ]);
    assert_eq!(code, 0);
    // a contact change's constraints: partial knots (~) then the full one
    assert!(out.contains("~") && out.contains("+"), "{out}");
}

#[test]
fn bad_input_exits_2_naming_the_cause() {
    let o = object("box.toml");
    let o = o.to_str().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (
            &["--object", "no/such.toml", "--goal", "90"],
            "no/such.toml: cannot read",
        ),
        (
            &["--object", o, "--goal", "45"],
            "--goal 45: not a multiple of the angle step 30°",
        ),
        (
            &["--object", o, "--goal", "720"],
            "goal 720° is beyond the angle limit ±360°",
        ),
        (
            &["--object", o, "--goal", "180", "--torque-limit", "1"],
            "goal unreachable: from the start only -30° … 30° can be reached",
        ),
        (
            &[
                "--object",
                o,
                "--goal",
                "90",
                "--start-right",
                "0",
                "--start-left",
                "4",
            ],
            "the start state breaks a rule: left hand not left of the right hand",
        ),
        (
            &["--object", o, "--goal", "90", "--step", "7"],
            "--step: angle_step_deg: 7 does not divide 360",
        ),
    ];
    for (args, want) in cases {
        let (code, out, err) = plan(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(out.is_empty(), "{args:?}: no plan printed");
        assert!(!err.contains("panicked"));
    }
}
