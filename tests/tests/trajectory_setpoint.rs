//! The trajectory generator as the kernel's setpoint source, closed loop:
//! a planner constraint set drives x_d smoothly (within the configured
//! limits, continuous at 1 kHz) and the plant follows it to the goal.

use tandem_hal::msg::{
    constraint_kind, HostMessage, KernelState, Mode, PlanConstraint, PlannerMessage,
};
use tandem_kernel::{GantryConfig, KernelConfig};
use tandem_sim::inproc::Simulation;
use tandem_sim::plant::human::{HumanParams, Intent};
use tandem_sim::plant::PlantParams;

#[test]
fn planner_constraints_drive_a_continuous_minimum_jerk_setpoint() {
    let mut cfg = KernelConfig {
        auto_enable: true,
        ..KernelConfig::default()
    };
    cfg.force.deadband = [0.05, 0.05, 0.05, 0.005, 0.005, 0.005];
    let limits = cfg.trajectory.limits;
    let human = HumanParams {
        intent: Intent::Absent,
        ..HumanParams::default()
    };
    let mut s = Simulation::new(
        cfg,
        GantryConfig::default(),
        PlantParams::default(),
        human,
        7,
    )
    .unwrap();
    s.run_for(0.3);
    assert_eq!(s.kernel.state(), KernelState::Active);
    let goal = [0.10, 0.05, 0.0, 0.0];
    let mut plan = PlannerMessage {
        sequence: 1,
        mode: Mode::Proactive as u8,
        n_constraints: 2,
        ..PlannerMessage::default()
    };
    plan.constraints[0] = PlanConstraint::task(
        0.6,
        [
            constraint_kind::PARTIAL,
            constraint_kind::FREE,
            constraint_kind::FREE,
            constraint_kind::FREE,
        ],
        [0.04, 0.0, 0.0, 0.0],
        [0.0; 4],
        [0.0; 4],
    );
    plan.constraints[1] =
        PlanConstraint::task(1.5, [constraint_kind::FULL; 4], goal, [0.0; 4], [0.0; 4]);
    s.send(HostMessage::Plan(plan));
    let dt = 1e-3;
    let mut prev: Option<([f64; 4], [f64; 4])> = None;
    let mut peak_v: f64 = 0.0;
    for _ in 0..4000 {
        s.step();
        let t = s.hal.host.latest.expect("telemetry");
        if let Some((px, pv)) = prev {
            for i in 0..4 {
                let dv = (t.v_des[i] - pv[i]).abs();
                let dx = (t.x_des[i] - px[i]).abs();
                // |Δẋ_d| ≤ a_max dt, |Δx_d| ≤ v_max dt (limits hold, samples are continuous)
                assert!(
                    dv <= limits[i].acceleration * dt * (1.0 + 1e-9) + 1e-12,
                    "axis {i}: Δv {dv}"
                );
                assert!(
                    dx <= limits[i].velocity * dt * (1.0 + 1e-9) + 1e-12,
                    "axis {i}: Δx {dx}"
                );
            }
        }
        peak_v = peak_v.max(t.v_des[0].abs());
        prev = Some((t.x_des, t.v_des));
    }
    let t = s.hal.host.latest.unwrap();
    for (i, (x, g)) in t.x_des.iter().zip(goal.iter()).enumerate() {
        assert!((x - g).abs() < 1e-9, "x_d[{i}] = {x} at the end");
        assert_eq!(t.v_des[i], 0.0);
    }
    assert!(
        peak_v > 0.05 && peak_v <= limits[0].velocity * (1.0 + 1e-9),
        "peak {peak_v}"
    );
    let p = s.plant.pose();
    assert!(
        (p[0] - goal[0]).abs() < 0.02 && (p[1] - goal[1]).abs() < 0.02,
        "plant at {p:?}"
    );
    assert_eq!(s.kernel.state(), KernelState::Active);
}

/// Plan layout 2 with the object task's 8 DoFs (design §11): the kernel's
/// second generator instance follows it, its x_d goes out in telemetry, the
/// task-space setpoint is untouched; malformed messages are refused whole
/// and counted.
#[test]
fn object_task_plans_in_layout_2_drive_the_object_setpoint() {
    use tandem_hal::msg::{plan_layout, MAX_PLAN_DOFS, PLAN_CAPACITY};
    let cfg = KernelConfig {
        auto_enable: true,
        ..KernelConfig::default()
    };
    let human = HumanParams {
        intent: Intent::Absent,
        ..HumanParams::default()
    };
    let mut s = Simulation::new(
        cfg,
        GantryConfig::default(),
        PlantParams::default(),
        human,
        7,
    )
    .unwrap();
    s.run_for(0.3);
    let x0 = s.hal.host.latest.expect("telemetry").x_des;
    // 16 constraints: DoF d rises to 0.01·(d + 1) through partial knots
    let goal: [f64; MAX_PLAN_DOFS] = core::array::from_fn(|d| 0.01 * (d + 1) as f64);
    let mut plan = PlannerMessage {
        sequence: 1,
        mode: 255,
        layout: plan_layout::DOFS,
        n_dofs: MAX_PLAN_DOFS as u8,
        n_constraints: PLAN_CAPACITY as u8,
        ..PlannerMessage::default()
    };
    for (i, c) in plan.constraints.iter_mut().enumerate() {
        let f = (i + 1) as f64 / PLAN_CAPACITY as f64;
        c.time = 0.1 * (i + 1) as f64;
        c.kind = [constraint_kind::PARTIAL; MAX_PLAN_DOFS];
        c.position = goal.map(|g| g * f);
    }
    if let Some(last) = plan.constraints.last_mut() {
        last.kind = [constraint_kind::FULL; MAX_PLAN_DOFS];
    }
    let rejects = s.hal.host.latest.expect("telemetry").host_rejects;
    // malformed: a DoF count of 9, an unknown layout, a set DoF beyond n_dofs
    let mut bad = plan;
    bad.n_dofs = 9;
    s.send(HostMessage::Plan(bad));
    let mut bad = plan;
    bad.layout = 7;
    s.send(HostMessage::Plan(bad));
    let mut bad = plan;
    bad.n_dofs = 6;
    s.send(HostMessage::Plan(bad));
    s.run_for(0.01);
    let t = s.hal.host.latest.expect("telemetry");
    assert_eq!(t.host_rejects, rejects + 3);
    assert_eq!(t.object_plans, 0);
    assert_eq!(t.object_x_des, [0.0; MAX_PLAN_DOFS]);
    s.send(HostMessage::Plan(plan));
    let mut peak = [0.0f64; MAX_PLAN_DOFS];
    for _ in 0..2500 {
        s.step();
        let t = s.hal.host.latest.expect("telemetry");
        for (p, v) in peak.iter_mut().zip(t.object_v_des) {
            *p = p.max(v.abs());
        }
    }
    let t = s.hal.host.latest.expect("telemetry");
    assert_eq!(t.object_plans, 1);
    assert_eq!(t.object_rejects, 0);
    assert_eq!(t.object_motion, 0, "at rest at the end");
    for d in 0..MAX_PLAN_DOFS {
        assert!(
            (t.object_x_des[d] - goal[d]).abs() < 1e-9,
            "dof {d}: {} vs {}",
            t.object_x_des[d],
            goal[d]
        );
        assert!(peak[d] > 0.0 && peak[d] <= cfg.object_task.limits[d].velocity);
    }
    // the task-space setpoint did not move
    assert_eq!(t.x_des, x0);
    assert_eq!(t.host_rejects, rejects + 3);
}
