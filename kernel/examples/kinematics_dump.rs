//! The shipped serial-arm tables and their forward kinematics and Jacobian
//! as text, for the Pinocchio agreement test (`tools/kinematics/tests`):
//!
//! ```sh
//! cargo run -p tandem-kernel --example kinematics_dump -- table iiwa14
//! cargo run -p tandem-kernel --example kinematics_dump -- fk ur5e < q.csv
//! ```
//!
//! `table ARM` prints the chain as JSON (`rows` and `flange`: `[alpha, a,
//! d, theta_offset]`; `limits`: `[position_min, position_max,
//! velocity_max, acceleration_max]`). `fk ARM` reads one configuration per
//! line (N comma-separated joint positions, rad) and prints for each one
//! line: the flange rotation (9 values, row-major), its origin (3), and the
//! 6 × N geometric Jacobian (row-major), comma-separated in Rust's
//! shortest round-trip notation. ARM is `iiwa14` or `ur5e`. A malformed
//! line is an error naming the line; nothing is printed for it or after it.
// Test tooling: indexing the fixed-size pose and Jacobian is in bounds.
#![allow(clippy::indexing_slicing)]

use std::io::{BufRead, Write};
use std::process::ExitCode;

use tandem_kernel::kinematics::{arms, Chain};

fn table<const N: usize>(c: &Chain<N>) -> String {
    let row = |r: &tandem_kernel::kinematics::DhRow| {
        format!(
            "[{:e}, {:e}, {:e}, {:e}]",
            r.alpha, r.a, r.d, r.theta_offset
        )
    };
    let rows: Vec<String> = c.rows().iter().map(row).collect();
    let limits: Vec<String> = c
        .limits()
        .iter()
        .map(|l| {
            format!(
                "[{:e}, {:e}, {:e}, {:e}]",
                l.position_min, l.position_max, l.velocity_max, l.acceleration_max
            )
        })
        .collect();
    format!(
        "{{\"rows\": [{}], \"flange\": {}, \"limits\": [{}]}}",
        rows.join(", "),
        row(c.flange()),
        limits.join(", ")
    )
}

fn fk<const N: usize>(c: &Chain<N>) -> Result<(), String> {
    let stdin = std::io::stdin();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for (n, line) in stdin.lock().lines().enumerate() {
        let line = line.map_err(|e| format!("stdin line {}: {e}", n + 1))?;
        if line.trim().is_empty() {
            continue;
        }
        let vals: Result<Vec<f64>, _> = line.split(',').map(|v| v.trim().parse::<f64>()).collect();
        let vals = vals.map_err(|e| format!("stdin line {}: not a number list: {e}", n + 1))?;
        let q: [f64; N] = vals.as_slice().try_into().map_err(|_| {
            format!(
                "stdin line {}: expected {N} joint positions, got {}",
                n + 1,
                vals.len()
            )
        })?;
        let (pose, j) = c
            .forward_jacobian(&q)
            .map_err(|e| format!("stdin line {}: {e}", n + 1))?;
        let mut fields: Vec<String> = Vec::with_capacity(12 + 6 * N);
        for r in 0..3 {
            for k in 0..3 {
                fields.push(format!("{:e}", pose.rotation[(r, k)]));
            }
        }
        fields.extend(pose.translation.iter().map(|v| format!("{v:e}")));
        for r in 0..6 {
            for k in 0..N {
                fields.push(format!("{:e}", j[(r, k)]));
            }
        }
        writeln!(out, "{}", fields.join(",")).map_err(|e| format!("stdout: {e}"))?;
    }
    out.flush().map_err(|e| format!("stdout: {e}"))
}

fn run(args: &[String]) -> Result<(), String> {
    let usage = "usage: kinematics_dump (table|fk) (iiwa14|ur5e)";
    let [cmd, arm] = args else {
        return Err(usage.into());
    };
    match (cmd.as_str(), arm.as_str()) {
        ("table", "iiwa14") => {
            println!(
                "{}",
                table(&arms::iiwa14_r820().map_err(|e| e.to_string())?)
            );
            Ok(())
        }
        ("table", "ur5e") => {
            println!("{}", table(&arms::ur5e().map_err(|e| e.to_string())?));
            Ok(())
        }
        ("fk", "iiwa14") => fk(&arms::iiwa14_r820().map_err(|e| e.to_string())?),
        ("fk", "ur5e") => fk(&arms::ur5e().map_err(|e| e.to_string())?),
        _ => Err(format!("unknown command or arm `{cmd} {arm}`; {usage}")),
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("kinematics_dump: {e}");
            ExitCode::FAILURE
        }
    }
}
