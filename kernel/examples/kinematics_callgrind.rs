//! Instruction counts of the serial-arm kinematics under callgrind
//! (design §13), on the workload of `benches/kinematics.rs`:
//!
//! ```sh
//! cargo build --release -p tandem-kernel --example kinematics_callgrind
//! valgrind --tool=callgrind target/release/examples/kinematics_callgrind dls iiwa14 0
//! valgrind --tool=callgrind target/release/examples/kinematics_callgrind dls iiwa14 10000
//! ```
//!
//! The difference of the two totals divided by the count is the cost of one
//! call (`forward`, `fkj`: forward + Jacobian, `dls`: one full DLS step)
//! for `iiwa14` or `ur5e`. With a fourth argument `time` it instead times
//! five runs of COUNT calls and prints the best ns per call, the method of
//! the Pinocchio C++ harness (`tools/kinematics/bench_pinocchio.cpp`).
//! `tools/kinematics/bench.py` does both.
// Test and measurement code: unwraps, indexing and panics are fine here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::hint::black_box;

use tandem_kernel::kinematics::{arms, Dls};

#[path = "support/kinematics_workload.rs"]
mod workload;

fn calls<const N: usize>(dls: &Dls<N>, qs: &[[f64; N]], what: &str, n: usize) -> f64 {
    let prev = [0.0; N];
    let mut acc = 0.0;
    for k in 0..n {
        let q = black_box(&qs[k % qs.len()]);
        acc += match what {
            "forward" => dls.chain().forward(q).unwrap().translation.x,
            "fkj" => dls.chain().forward_jacobian(q).unwrap().1[(0, 0)],
            _ => dls.step(q, &prev, &workload::TWIST, 1e-3).unwrap().qd[0],
        };
    }
    acc
}

fn run<const N: usize>(dls: &Dls<N>, what: &str, n: usize, timed: bool) -> f64 {
    let qs = workload::configurations(dls.chain());
    if !timed {
        return calls(dls, &qs, what, n);
    }
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = std::time::Instant::now();
        black_box(calls(dls, &qs, what, n));
        best = best.min(t.elapsed().as_nanos() as f64 / n as f64);
    }
    best
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: kinematics_callgrind (forward|fkj|dls) (iiwa14|ur5e) COUNT [time]";
    let (Some(what), Some(arm), Some(n)) =
        (a.first(), a.get(1), a.get(2).and_then(|n| n.parse().ok()))
    else {
        eprintln!("{usage}");
        std::process::exit(2);
    };
    let timed = match a.get(3).map(String::as_str) {
        None => false,
        Some("time") => true,
        Some(_) => {
            eprintln!("{usage}");
            std::process::exit(2);
        }
    };
    if !matches!(what.as_str(), "forward" | "fkj" | "dls") {
        eprintln!("{usage}");
        std::process::exit(2);
    }
    let acc = match arm.as_str() {
        "iiwa14" => run(
            &Dls::new(arms::iiwa14_r820().unwrap(), arms::IIWA14_DLS).unwrap(),
            what,
            n,
            timed,
        ),
        "ur5e" => run(
            &Dls::new(arms::ur5e().unwrap(), arms::UR5E_DLS).unwrap(),
            what,
            n,
            timed,
        ),
        _ => {
            eprintln!("{usage}");
            std::process::exit(2);
        }
    };
    println!("{acc}");
}
