//! Bad input to `tandem replay forest | trust | handover`: each is refused
//! with exit code 2 and a message naming the file, the 1-based line and the
//! column; no output file (and no temporary file) is left behind.

use std::path::{Path, PathBuf};
use std::process::Command;

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("replay_examples")
}

fn tables() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim/data/default_forest.tdf")
}

/// A fresh, empty folder for one test.
fn folder(tag: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("replay-bad-{tag}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run `tandem ARGS`; returns (exit code, stderr).
fn tandem(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn files(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

const WRENCH: &str = "fx,fy,fz,tx,ty,tz\n";
const VISION: &str = "stamp_ns,sequence,tracked,inliers,moving,flow_u,flow_v,direction,coherence\n";
const CUES: &str =
    "stamp_ns,sequence,is_holding_object,arm_extended,palm_downward,held_at_end,force\n";

/// `replay CMD` over `input` text: exit 2, stderr contains every `want`,
/// and the folder holds only the input afterwards.
fn refused(cmd: &str, tag: &str, input: &str, want: &[&str]) {
    let d = folder(tag);
    let i = d.join("in.csv");
    std::fs::write(&i, input).unwrap();
    let o = d.join("out.csv");
    let mut args = vec!["replay", cmd, "--input", i.to_str().unwrap()];
    args.extend(["--output", o.to_str().unwrap()]);
    let t = tables();
    let leaves = d.join("leaves.csv");
    if cmd == "forest" {
        args.extend(["--tables", t.to_str().unwrap()]);
        args.extend(["--leaves", leaves.to_str().unwrap()]);
    }
    let (code, err) = tandem(&args);
    assert_eq!(code, 2, "{cmd} {tag}: {err}");
    for w in want {
        assert!(err.contains(w), "{cmd} {tag}: `{w}` not in {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(files(&d), ["in.csv"], "{cmd} {tag}: left behind");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn forest_bad_inputs() {
    refused("forest", "f-empty", "", &["in.csv: the file is empty"]);
    refused(
        "forest",
        "f-header",
        WRENCH,
        &["in.csv: no data rows (only a header)"],
    );
    refused(
        "forest",
        "f-column",
        "fx,fy,fz,tx,ty\n1,2,3,4,5\n",
        &["no `tz` column (the header is `fx,fy,fz,tx,ty`)"],
    );
    // A non-finite value after good rows: line 4 (a comment line counts), no partial output.
    refused(
        "forest",
        "f-nan",
        &format!("{WRENCH}1,0,0,0,0,0\n# note\n2,0,inf,0,0,0\n"),
        &["in.csv line 4, column `fz`: `inf` is not finite"],
    );
    refused(
        "forest",
        "f-text",
        &format!("{WRENCH}1,0,0,0,0,0\n1,x,0,0,0,0\n"),
        &["in.csv line 3, column `fy`: `x` is not a number"],
    );
    refused(
        "forest",
        "f-short",
        &format!("{WRENCH}1,0,0,0,0,0\n1,0,0\n"),
        &["in.csv line 3: 3 fields where the header has 6"],
    );
}

#[test]
fn trust_bad_inputs() {
    refused("trust", "t-empty", "", &["the file is empty"]);
    refused(
        "trust",
        "t-header",
        VISION,
        &["no data rows (only a header)"],
    );
    refused(
        "trust",
        "t-negative",
        &format!("{VISION}1000,0,50,46,0,0,0,0,0.2\n1033,1,-5,46,0,0,0,0,0.2\n"),
        &["in.csv line 3, column `tracked`: `-5` is not a whole number in range"],
    );
    refused(
        "trust",
        "t-text",
        &format!("{VISION}1000,0,50,46,0,abc,0,0,0.2\n"),
        &["in.csv line 2, column `flow_u`: `abc` is not a number"],
    );
    refused(
        "trust",
        "t-missing",
        "stamp_ns,sequence\n1,2\n",
        &["in.csv line 2", "missing field `tracked`"],
    );
    refused(
        "trust",
        "t-short",
        &format!("{VISION}1000,0,50\n"),
        &["in.csv line 2: 3 fields where the header has 9"],
    );
}

#[test]
fn handover_bad_inputs() {
    refused("handover", "h-empty", "", &["the file is empty"]);
    refused(
        "handover",
        "h-header",
        CUES,
        &["no data rows (only a header)"],
    );
    refused(
        "handover",
        "h-fraction",
        &format!("{CUES}1000,0,1,1,1,1,0.8\n2000,1,0.5,1,1,1,0.8\n"),
        &["in.csv line 3, column `is_holding_object`: `0.5` is not a whole number in range"],
    );
    refused(
        "handover",
        "h-range",
        &format!("{CUES}1000,0,1,1,1,300,0.8\n"),
        &["in.csv line 2, column `held_at_end`: `300` is not a whole number in range"],
    );
}

#[test]
fn bad_paths_name_the_path_and_the_operation() {
    let d = folder("paths");
    let vision = examples().join("vision.csv");
    let missing = d.join("missing.csv");
    let (code, err) = tandem(&[
        "replay",
        "trust",
        "--input",
        missing.to_str().unwrap(),
        "--output",
        d.join("o.csv").to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains(&format!("reading {}: No such file", missing.display())),
        "{err}"
    );
    // The output's folder does not exist / is a file / the output is a folder.
    let file = d.join("file");
    std::fs::write(&file, "").unwrap();
    for (out, want) in [
        (d.join("none/o.csv"), "No such file or directory"),
        (file.join("o.csv"), "Not a directory"),
        (d.clone(), "it is a folder"),
    ] {
        for cmd in ["trust", "forest"] {
            let input = if cmd == "trust" {
                vision.clone()
            } else {
                let w = d.join("w.csv");
                std::fs::write(&w, format!("{WRENCH}1,0,0,0,0,0\n")).unwrap();
                w
            };
            let t = tables();
            let mut args = vec!["replay", cmd, "--input", input.to_str().unwrap()];
            args.extend(["--output", out.to_str().unwrap()]);
            if cmd == "forest" {
                args.extend(["--tables", t.to_str().unwrap()]);
            }
            let (code, err) = tandem(&args);
            assert_eq!(code, 2, "{err}");
            assert!(
                err.contains(&format!("creating {}: {want}", out.display())),
                "{cmd}: {err}"
            );
        }
    }
    // A forest table file that is not one.
    let (code, err) = tandem(&[
        "replay",
        "forest",
        "--tables",
        vision.to_str().unwrap(),
        "--input",
        d.join("w.csv").to_str().unwrap(),
        "--output",
        d.join("o.csv").to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains(&format!("reading forest tables {}", vision.display())),
        "{err}"
    );
    assert!(!d.join("o.csv").exists());
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn forest_streams_a_good_input() {
    let d = folder("f-good");
    let i = d.join("in.csv");
    std::fs::write(
        &i,
        format!("# wrenches\n{WRENCH}1,0,0,0,0,0\n\n0,2,0,0,0,0\n"),
    )
    .unwrap();
    let o = d.join("out.csv");
    let l = d.join("leaves.csv");
    let (code, err) = tandem(&[
        "replay",
        "forest",
        "--tables",
        tables().to_str().unwrap(),
        "--input",
        i.to_str().unwrap(),
        "--output",
        o.to_str().unwrap(),
        "--leaves",
        l.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&o).unwrap();
    assert_eq!(text.lines().count(), 3, "{text}");
    assert!(text.starts_with("vx,vy,vz\n"));
    assert_eq!(std::fs::read_to_string(&l).unwrap().lines().count(), 3);
    assert_eq!(files(&d), ["in.csv", "leaves.csv", "out.csv"]);
    std::fs::remove_dir_all(&d).ok();
}
