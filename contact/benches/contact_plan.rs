//! Planning time of the A* contact-change planner (design §11) for a full
//! 180° turn of the shipped box (`scenarios/objects/box.toml`, 30° steps,
//! default parameters), and the same turn by uniform-cost search for
//! comparison; prints the plan's state counts first.
//!
//! `cargo bench -p tandem-contact --bench contact_plan`

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::path::Path;
use tandem_contact::planner::{Goal, Planner, PlannerConfig};
use tandem_contact::Object;

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/objects/box.toml");
    let object = Object::from_file(&path).unwrap();
    let planner = Planner::new(object, PlannerConfig::default()).unwrap();
    let start = planner.default_start().unwrap();
    let goal = Goal::angle(6);
    let plan = planner.plan(start, &goal).unwrap();
    let ucs = planner.plan_uniform_cost(start, &goal).unwrap();
    let reachable = planner.reachable(start).len();
    eprintln!(
        "box 180°: {} actions, {:.3} s; A* expanded {} states, uniform cost {}; {} reachable of {} states",
        plan.actions.len(),
        plan.cost_us as f64 * 1e-6,
        plan.expanded,
        ucs.expanded,
        reachable,
        planner.state_space()
    );
    c.bench_function("contact_plan box 180° (A*)", |b| {
        b.iter(|| planner.plan(black_box(start), black_box(&goal)).unwrap())
    });
    c.bench_function("contact_plan box 180° (uniform cost)", |b| {
        b.iter(|| {
            planner
                .plan_uniform_cost(black_box(start), black_box(&goal))
                .unwrap()
        })
    });
    c.bench_function("Planner::new box (precomputed paths and costs)", |b| {
        b.iter(|| {
            Planner::new(
                black_box(planner.object().clone()),
                PlannerConfig::default(),
            )
            .unwrap()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
