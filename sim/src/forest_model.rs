//! The default trained forest shipped with the repository, so the main job
//! runs without Python.
//!
//! `sim/data/default_forest.tdf` (table format v4, per-axis, 20 trees of
//! depth ≤ 8 per axis, WRF weights): trained by `tools/forest/train.py` on the
//! synthetic human-like demonstrations of `tandem demos --seed 4` with the
//! dataset roles of seed 004 Fig. 9. Regenerate with
//! `cargo xtask forest-default`.

use tandem_kernel::forest::{Combine, LittleEndian, Model, TableError};
use tandem_kernel::regulator::RegulatorConfig;
use tandem_kernel::FollowerKind;

/// The shipped table file.
pub static DEFAULT_TABLES: &[u8] = include_bytes!("../data/default_forest.tdf");

/// The shipped model, checked.
pub fn default_model(combine: Combine) -> Result<Model<'static, LittleEndian>, TableError> {
    Model::from_bytes(DEFAULT_TABLES, combine)
}

/// The learned follower a kernel configuration names
/// ([`tandem_kernel::KernelConfig::follower`]): the shipped model with its
/// combination rule and seed 004's regulator gains; `None` for the admittance.
pub fn follower(
    kind: FollowerKind,
) -> Result<Option<(Model<'static, LittleEndian>, RegulatorConfig)>, TableError> {
    match kind.combine() {
        None => Ok(None),
        Some(combine) => Ok(Some((default_model(combine)?, RegulatorConfig::seed004()))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_forest_loads_and_follows_a_push() {
        for combine in [Combine::Mean, Combine::Weighted] {
            let m = default_model(combine).unwrap();
            assert_eq!(m.forest(0).unwrap().n_trees(), 20);
            let rest = m.predict(&[0.0; 6]).unwrap();
            assert!(rest.iter().all(|v| v.abs() < 0.01), "{rest:?}");
            // a 5 N push along +x (the demonstrations' sensor sees no lever-arm
            // torque, like the simulated robot's): the human-like follower's
            // law gives 5^0.9 / 30 ≈ 0.14 m/s, the forest somewhat less (the
            // follower's lag and delay blur it)
            let f = 5.0;
            let push = m.predict(&[f, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
            assert!(push[0] > 0.05 && push[1].abs() < push[0] / 3.0, "{push:?}");
            let pull = m.predict(&[0.0, -f, 0.0, 0.0, 0.0, 0.0]).unwrap();
            assert!(pull[1] < -0.01, "{pull:?}");
            assert!(m.predict(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]).is_err());
        }
    }
}
