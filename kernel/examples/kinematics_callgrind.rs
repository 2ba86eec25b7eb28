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
//! for `iiwa14` or `ur5e`. `tools/kinematics/bench.py` does this.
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

fn run<const N: usize>(dls: &Dls<N>, what: &str, n: usize) -> f64 {
    let qs = workload::configurations(dls.chain());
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

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: kinematics_callgrind (forward|fkj|dls) (iiwa14|ur5e) COUNT";
    let (Some(what), Some(arm), Some(n)) =
        (a.first(), a.get(1), a.get(2).and_then(|n| n.parse().ok()))
    else {
        eprintln!("{usage}");
        std::process::exit(2);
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
        ),
        "ur5e" => run(
            &Dls::new(arms::ur5e().unwrap(), arms::UR5E_DLS).unwrap(),
            what,
            n,
        ),
        _ => {
            eprintln!("{usage}");
            std::process::exit(2);
        }
    };
    println!("{acc}");
}
