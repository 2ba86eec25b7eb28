//! The representative workload of the task-stage benchmarks (criterion,
//! callgrind): eight candidates on a circle of 0.3 m around the origin, all
//! enabled and contending, each with the shipped intention network, the
//! networks stepping in every stage. Public so the bench and the
//! instruction-count binary measure the same thing; not part of the stable
//! API.

use super::{TaskConfig, TaskStage};
use crate::intention::{Network, DEFAULT_TABLE};
use crate::setpoint::Setpoint;
use crate::TaskVector;
use tandem_hal::msg::{Behaviour, BehaviourSet, MAX_BEHAVIOURS};

/// The benchmark's stage, with the shipped network when `network`
/// (`None` if the shipped table does not check, which its own test rules
/// out).
pub fn bench_stage(network: bool) -> Option<TaskStage> {
    let mut s = TaskStage::new(TaskConfig {
        intention_divider: 1,
        ..TaskConfig::default()
    })
    .ok()?;
    if network {
        s.set_network(Network::from_bytes(DEFAULT_TABLE).ok()?);
    }
    let mut set = BehaviourSet {
        sequence: 1,
        count: MAX_BEHAVIOURS as u8,
        mode: 255,
        human_weight: 0.4,
        ..BehaviourSet::default()
    };
    for (i, b) in set.behaviours.iter_mut().enumerate() {
        let a = i as f64 * core::f64::consts::TAU / MAX_BEHAVIOURS as f64;
        *b = Behaviour {
            target: [0.3 * libm::cos(a), 0.3 * libm::sin(a), 0.05, 0.0],
            task_influence: 0.1 * i as f64,
            id: i as u32,
            enabled: 1,
            contends: 1,
            reserved: [0; 2],
        };
    }
    s.set(&set, &Setpoint::at_rest([0.0; 4]), |_| 1.0).ok()?;
    Some(s)
}

/// The end effector and the human force of stage `k`: a push along +x
/// with a wobble, the end effector moving out along x.
pub fn bench_input(k: u64) -> (TaskVector, TaskVector) {
    let t = (k % 400) as f64 * 0.005;
    (
        [0.1 * t, 0.02 * libm::sin(t), 0.05, 0.0],
        [8.0, 2.0 * libm::cos(3.0 * t), 0.0, 0.0],
    )
}
