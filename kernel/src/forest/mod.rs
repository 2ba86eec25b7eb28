//! Random Forest and Weighted Random Forest regression from the wrench to a
//! Cartesian velocity (seed 004 eq. 5–7, design §8), evaluated exactly as
//! scikit-learn's `RandomForestRegressor.predict` would.
//!
//! Symbols: the input `X = [F_x, F_y, F_z, T_x, T_y, T_z]` (eq. 5), the
//! output `ΔẎ = [ẏ_x, ẏ_y, ẏ_z]`; `h_j(X)` is the value of the leaf tree `j`
//! sends `X` to, `T` the number of trees.
//!
//! - plain RF (eq. 6): `h(X) = (1/T) Σ_j h_j(X)`;
//! - WRF (eq. 7): `P*(X) = Σ_j w_j h_j(X) + C_0`, with weights fitted by
//!   Algorithm 4.1 on a dataset the trees were not trained on
//!   (`fit_wrf` in `tools/forest/forestlib.py`).
//!
//! Tables: one 6-byte node, a 32-bit value (threshold; a leaf node's value
//! or row) and a 16-bit link (feature and the distance to the left child,
//! the right child next to it; leaf nodes point at themselves) — one
//! record, one compare and two adds per step.
//!
//! Two shapes: [`Shape::PerAxis`] (the paper's three single-output models,
//! one per axis) and [`Shape::Multi`] (one multi-output forest: one traversal,
//! three leaf values). Two forms of the same tables ([`table`]): `&'static`
//! arrays generated as Rust source ([`Native`]) and a loadable, versioned
//! byte buffer ([`format`], [`LittleEndian`]). Both go through the same
//! one-time check ([`Forest::new`]); after it no index can leave its table
//! and no traversal can loop (every tree is walked at most
//! [`Forest::depth`] steps).
//!
//! Exactness: scikit-learn casts the input to `float32` and compares
//! `x <= threshold` against a `float64` threshold. The exporter stores the
//! largest `f32` not above that threshold, so `x32 <= t32 ⇔ x32 <= t64`: the
//! same leaf for every input. Leaf values are stored as `f32` (in the leaf
//! node for one output, in the `leaf` column for several) and summed in
//! `f64` in tree order, then divided by `T` — the same arithmetic as
//! scikit-learn, so the prediction differs from scikit-learn's only by the
//! `f32` rounding of the leaf values.

pub mod column;
pub mod format;
mod load;
pub mod table;

pub use column::{Column, Le, LittleEndian, Native, Repr};
pub use table::{
    Forest, Node, Parts, TableError, FEATURES, LEAF, LEAF_FEATURE, LINK_OFFSET_SHIFT, MAX_DEPTH,
    MAX_LINK_OFFSET, MAX_OUTPUTS, MAX_TREE_NODES,
};

use core::fmt;

/// Number of velocity outputs (x, y, z).
pub const OUTPUTS: usize = 3;

/// How the trees' outputs are combined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum Combine {
    /// Plain Random Forest, the mean of the trees (eq. 6).
    #[default]
    Mean,
    /// Weighted Random Forest, `Σ w_j h_j + C_0` (eq. 7).
    Weighted,
}

/// The forests of a velocity model.
#[derive(Debug, Clone, Copy)]
pub enum Shape<'a, R: Repr<'a>> {
    /// One single-output forest per axis (x, y, z), as in the paper.
    PerAxis([Forest<'a, R>; OUTPUTS]),
    /// One forest with three outputs.
    Multi(Forest<'a, R>),
}

/// An input was rejected before inference.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum InputError {
    /// Feature `feature` is NaN or infinite (or overflows `f32`).
    NonFinite {
        /// Index of the feature (0–5: F_x … T_z).
        feature: usize,
    },
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InputError::NonFinite { feature } => {
                write!(f, "forest input feature {feature} is not a finite f32")
            }
        }
    }
}

/// A checked velocity model: shape plus combination rule.
#[derive(Debug, Clone, Copy)]
pub struct Model<'a, R: Repr<'a>> {
    shape: Shape<'a, R>,
    combine: Combine,
}

impl<'a, R: Repr<'a>> Model<'a, R> {
    /// Three single-output forests (x, y, z).
    pub fn per_axis(
        forests: [Forest<'a, R>; OUTPUTS],
        combine: Combine,
    ) -> Result<Self, TableError> {
        if let Some(f) = forests.iter().find(|f| f.n_outputs() != 1) {
            return Err(TableError::BadOutputs {
                found: f.n_outputs(),
            });
        }
        Ok(Model {
            shape: Shape::PerAxis(forests),
            combine,
        })
    }

    /// One three-output forest.
    pub fn multi(forest: Forest<'a, R>, combine: Combine) -> Result<Self, TableError> {
        if forest.n_outputs() != OUTPUTS {
            return Err(TableError::BadOutputs {
                found: forest.n_outputs(),
            });
        }
        Ok(Model {
            shape: Shape::Multi(forest),
            combine,
        })
    }

    /// The forests.
    pub fn shape(&self) -> &Shape<'a, R> {
        &self.shape
    }

    /// The combination rule.
    pub fn combine(&self) -> Combine {
        self.combine
    }

    /// The same tables with another combination rule.
    pub fn with_combine(self, combine: Combine) -> Self {
        Model { combine, ..self }
    }

    /// Forest `i` (0..3 per-axis, 0 multi-output).
    pub fn forest(&self, i: usize) -> Option<&Forest<'a, R>> {
        match &self.shape {
            Shape::PerAxis(f) => f.get(i),
            Shape::Multi(f) => (i == 0).then_some(f),
        }
    }

    /// Predicted velocity for a wrench `[F_x, F_y, F_z, T_x, T_y, T_z]`:
    /// the input is cast to `f32` (as scikit-learn does) and rejected if any
    /// component is not finite.
    pub fn predict(&self, wrench: &[f64; FEATURES]) -> Result<[f64; OUTPUTS], InputError> {
        let mut x = [0f32; FEATURES];
        for (i, (d, s)) in x.iter_mut().zip(wrench.iter()).enumerate() {
            *d = *s as f32;
            if !d.is_finite() {
                return Err(InputError::NonFinite { feature: i });
            }
        }
        Ok(self.predict_f32(&x))
    }

    /// Predicted velocity for an already-`f32`, finite input (a non-finite
    /// input still cannot index out of range; it just goes right at every split).
    pub fn predict_f32(&self, x: &[f32; FEATURES]) -> [f64; OUTPUTS] {
        let mut out = [0f64; OUTPUTS];
        match &self.shape {
            Shape::PerAxis(forests) => {
                for (o, f) in out.iter_mut().zip(forests.iter()) {
                    let mut acc = [0f64; 1];
                    combine_into(f, x, self.combine, &mut acc);
                    *o = acc[0];
                }
            }
            Shape::Multi(f) => combine_into(f, x, self.combine, &mut out),
        }
        out
    }
}

#[inline(always)]
fn combine_into<'a, R: Repr<'a>, const O: usize>(
    f: &Forest<'a, R>,
    x: &[f32; FEATURES],
    c: Combine,
    out: &mut [f64; O],
) {
    let mut acc = [0f64; O];
    match c {
        Combine::Mean => {
            f.for_each_leaf(x, |_, g| {
                for (o, a) in acc.iter_mut().enumerate() {
                    *a += f64::from(f.leaf_value::<O>(g, o));
                }
            });
            let t = f.n_trees() as f64;
            for (d, a) in out.iter_mut().zip(acc.iter()) {
                *d = a / t;
            }
        }
        Combine::Weighted => {
            f.for_each_leaf(x, |tree, g| {
                for (o, a) in acc.iter_mut().enumerate() {
                    *a += f64::from(f.weight_at::<O>(tree, o)) * f64::from(f.leaf_value::<O>(g, o));
                }
            });
            for (o, (d, a)) in out.iter_mut().zip(acc.iter()).enumerate() {
                *d = a + f64::from(f.c0(o).unwrap_or(0.0));
            }
        }
    }
}

impl<'a> Model<'a, LittleEndian> {
    /// Check a table file once (header, version, checksum, sizes, every
    /// table) and view it in place.
    pub fn from_bytes(bytes: &'a [u8], combine: Combine) -> Result<Self, TableError> {
        let (kind, body) = load::header(bytes)?;
        let mut r = load::Reader::new(body);
        let model = if kind == format::KIND_PER_AXIS {
            let x = r.forest()?;
            let y = r.forest()?;
            let z = r.forest()?;
            Model::per_axis([x, y, z], combine)?
        } else {
            Model::multi(r.forest()?, combine)?
        };
        r.finish()?;
        Ok(model)
    }
}
