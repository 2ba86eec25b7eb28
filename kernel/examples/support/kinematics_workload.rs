//! The benchmark workload of the serial-arm kinematics, shared by the
//! criterion bench (`benches/kinematics.rs`), the callgrind example
//! (`examples/kinematics_callgrind.rs`) and mirrored by the Pinocchio C++
//! harness of `tools/kinematics/bench.py`: configuration k has joint i at
//! `lo + (hi − lo) · frac((k + 1) · √pᵢ)` (pᵢ the i-th prime, a Weyl
//! sequence inside the position limits), k = 0 … CONFIGS − 1.

use tandem_kernel::kinematics::Chain;

/// Configurations in the cycle.
pub const CONFIGS: usize = 1024;

/// The twist of the DLS step: 5 cm/s, −2 cm/s, 3 cm/s, 0.1 rad/s about y.
pub const TWIST: [f64; 6] = [0.05, -0.02, 0.03, 0.0, 0.1, 0.0];

const PRIMES: [f64; 8] = [2.0, 3.0, 5.0, 7.0, 11.0, 13.0, 17.0, 19.0];

/// The CONFIGS configurations of a chain.
pub fn configurations<const N: usize>(c: &Chain<N>) -> Vec<[f64; N]> {
    (0..CONFIGS)
        .map(|k| {
            let mut q = [0.0; N];
            for ((qi, l), p) in q.iter_mut().zip(c.limits()).zip(PRIMES) {
                let g = ((k + 1) as f64 * p.sqrt()).fract();
                *qi = l.position_min + (l.position_max - l.position_min) * g;
            }
            q
        })
        .collect()
}
