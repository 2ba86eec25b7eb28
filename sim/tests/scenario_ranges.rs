//! Every scenario number within a physically plausible range, refused by
//! its key path with the allowed range; the per-axis admittance arrays;
//! a planner script named as such; every shipped scenario accepted.

use tandem_kernel::admittance::Damping;
use tandem_sim::scenario::Scenario;

const BASE: &str = "name = \"ranges\"\nduration = 2.0\n";

fn err(extra: &str) -> String {
    match Scenario::from_toml(&format!("{BASE}{extra}"), "s.toml") {
        Ok(_) => panic!("accepted: {extra}"),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn absurd_numbers_are_refused_by_key_and_range() {
    for (extra, want) in [
        (
            "[plant]\nobject_mass = 1e300\n",
            "s.toml: [plant] object_mass = 1e300: outside the plausible range [0, 200] kg",
        ),
        (
            "[plant.drive]\nomega = 0.0\n",
            "s.toml: [plant.drive] omega = 0: outside the plausible range [1, 5000] rad/s",
        ),
        (
            "[human]\nstiffness = [300.0, 1e9, 300.0, 5.0]\n",
            "[human] stiffness[1] = 1e9: outside the plausible range [0, 1e5] N/m",
        ),
        (
            "[human]\ntremor_frequency = 1e4\n",
            "[human] tremor_frequency = 10000: outside the plausible range [0, 100] Hz",
        ),
        (
            "[human]\nmax_force = -1.0\n",
            "[human] max_force = -1: outside the plausible range [0.1, 1000] N",
        ),
        (
            "[kernel.blend]\nkp = [1e12, 60.0, 60.0, 4.0]\n",
            "[kernel.blend] kp[0] = 1e12: outside the plausible range [0, 1e5]",
        ),
        (
            "[kernel.force]\ncutoff_hz = 1e6\n",
            "[kernel.force] cutoff_hz = 1e6: outside the plausible range [0.1, 500] Hz",
        ),
        (
            "record_every = 100000\n",
            "record_every = 1e5: outside the plausible range [1, 1000] ticks",
        ),
        (
            "[vision]\nrate_hz = 1e5\n",
            "[vision] rate_hz = 1e5: outside the plausible range [0.1, 1000] Hz",
        ),
        (
            "[handover]\nrate_hz = 10.0\n[[handover.phases]]\nat = 0.0\nholding = true\nforce = 1e9\n",
            "[handover.phases[0]] force = 1e9: outside the plausible range [-10, 10]",
        ),
    ] {
        let e = err(extra);
        assert!(e.contains(want), "{extra}: {e}");
    }
}

#[test]
fn the_admittance_takes_per_axis_arrays() {
    let s = Scenario::from_toml(
        &format!(
            "{BASE}[kernel.admittance]\nmass = [5.0, 6.0, 7.0]\ndamping = [20.0, 21.0, 22.0, 3.0]\n"
        ),
        "s.toml",
    )
    .unwrap();
    let a = s.kernel.admittance.axes;
    assert_eq!(
        [a[0].mass, a[1].mass, a[2].mass, a[3].mass],
        [5.0, 6.0, 7.0, 0.5]
    );
    assert_eq!(a[3].damping, Damping::Coefficient(3.0));
    let s = Scenario::from_toml(
        &format!(
            "{BASE}[kernel.admittance]\ndamping_ratio = [1.0, 1.0, 1.0, 1.0]\nstiffness = [100.0, 100.0, 100.0, 1.0]\n"
        ),
        "s.toml",
    )
    .unwrap();
    assert_eq!(s.kernel.admittance.axes[0].damping, Damping::Ratio(1.0));
    assert_eq!(s.kernel.admittance.axes[3].stiffness, 1.0);
    assert!(err("[kernel.admittance]\nmass = [1.0, 2.0]\n")
        .contains("kernel.admittance.mass: 3 values (x, y, z) or 4 (x, y, z, yaw), got 2"));
    assert!(err("[kernel.admittance]\nmass = [1e9, 1.0, 1.0]\n")
        .contains("[kernel.admittance] mass[0] = 1e9: outside the plausible range"));
    assert!(
        err("[kernel.admittance]\nmass = [1.0, 1.0, 1.0]\naxes = []\n")
            .contains("either `axes` or the per-axis arrays")
    );
}

#[test]
fn a_planner_script_is_named_as_such() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/planner/planner_demo.toml"
    ))
    .unwrap();
    let e = format!("{:#}", Scenario::from_toml(&text, "p.toml").unwrap_err());
    assert!(e.contains("p.toml: a planner script"), "{e}");
}

#[test]
fn every_shipped_scenario_is_accepted() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios");
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            Scenario::load(&p).unwrap();
            n += 1;
        }
    }
    assert!(n >= 6);
}
