//! One flattened forest: the struct-of-arrays tables, their one-time check,
//! and the traversal.
//!
//! Layout (per forest of `T` trees, `N` internal nodes, `L` leaves, `O`
//! outputs):
//!
//! | column | length | meaning |
//! |---|---|---|
//! | `node_offset` | T + 1 | tree t's internal nodes are `node_offset[t] .. node_offset[t+1]` |
//! | `leaf_offset` | T + 1 | tree t's leaves are `leaf_offset[t] .. leaf_offset[t+1]` |
//! | `root` | T | tree t's root, a *child reference* (below) |
//! | `feature` | N | split feature, `< 6` (F_x, F_y, F_z, T_x, T_y, T_z) |
//! | `threshold` | N | `x <= threshold` goes left (f32, see SPEC §8) |
//! | `left`, `right` | N | child references |
//! | `leaf` | L · O | leaf values, output-minor |
//! | `weight` | T · O | WRF weights `w_j` per output, tree-minor (eq. 7) |
//! | `c0` | O | WRF offset `C_0` per output (eq. 7) |
//!
//! A child reference is tree-local: bit 15 set means leaf `r & 0x7FFF` of
//! the tree, otherwise internal node `r` of the tree. Internal nodes are in
//! depth-first order, so a child's index is always greater than its parent's
//! (scikit-learn's own node order has this property).

use super::column::{Column, Repr};
use core::fmt;
use core::marker::PhantomData;

/// Number of input features (the wrench `[F_x, F_y, F_z, T_x, T_y, T_z]`).
pub const FEATURES: usize = 6;
/// Maximum number of outputs of one forest.
pub const MAX_OUTPUTS: usize = 3;
/// Leaf flag in a child reference.
pub const LEAF: u16 = 0x8000;
/// Maximum internal nodes (and leaves) per tree.
pub const MAX_TREE_NODES: usize = 0x7FFF;
/// Maximum root-to-leaf depth accepted (number of splits on a path).
pub const MAX_DEPTH: usize = 48;
/// Trees evaluated in lock-step (independent chains for the CPU to overlap).
const LANES: usize = 8;

/// The columns of one forest, before the check.
#[derive(Debug, Clone, Copy)]
#[allow(missing_docs)]
pub struct Parts<'a, R: Repr<'a>> {
    pub n_outputs: usize,
    pub node_offset: R::U32,
    pub leaf_offset: R::U32,
    pub root: R::U16,
    pub feature: R::U8,
    pub threshold: R::F32,
    pub left: R::U16,
    pub right: R::U16,
    pub leaf: R::F32,
    pub weight: R::F32,
    pub c0: R::F32,
}

/// Why a table was rejected: what is wrong and where.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum TableError {
    /// The file does not start with the magic bytes `TDFR`.
    BadMagic,
    /// Unsupported format version.
    BadVersion {
        /// Version found in the header.
        found: u16,
    },
    /// Unknown model kind byte in the header.
    BadKind {
        /// Kind found.
        found: u8,
    },
    /// The header's body length does not match the buffer.
    BadLength {
        /// Length the header declares.
        declared: usize,
        /// Length present.
        actual: usize,
    },
    /// CRC-32 of the body does not match the header.
    BadChecksum {
        /// CRC in the header.
        expected: u32,
        /// CRC computed.
        computed: u32,
    },
    /// The buffer ends inside a section.
    Truncated {
        /// Forest index in the file.
        forest: usize,
        /// Section being read.
        section: &'static str,
    },
    /// Bytes left after the last forest.
    TrailingBytes {
        /// How many.
        count: usize,
    },
    /// A column's length does not match the sizes.
    SizeMismatch {
        /// The column.
        column: &'static str,
        /// Length expected from the sizes.
        expected: usize,
        /// Length found.
        found: usize,
    },
    /// Number of outputs is 0 or larger than [`MAX_OUTPUTS`], or wrong for the model kind.
    BadOutputs {
        /// Outputs found.
        found: usize,
    },
    /// A forest without trees.
    NoTrees,
    /// Per-tree offsets do not start at 0, decrease, or do not end at the column length.
    BadOffsets {
        /// `"node_offset"` or `"leaf_offset"`.
        column: &'static str,
        /// Tree where it goes wrong.
        tree: usize,
    },
    /// A tree with more than [`MAX_TREE_NODES`] nodes or leaves, or no leaf.
    BadTreeSize {
        /// The tree.
        tree: usize,
    },
    /// A child (or root) reference points past the tree's nodes or leaves.
    ChildOutOfRange {
        /// The tree.
        tree: usize,
        /// Tree-local internal node holding the reference (`None`: the root reference).
        node: Option<usize>,
        /// The reference.
        child: u16,
    },
    /// A child does not come after its parent: the tree may be cyclic.
    Cyclic {
        /// The tree.
        tree: usize,
        /// Tree-local internal node.
        node: usize,
    },
    /// A root-to-leaf path longer than [`MAX_DEPTH`], or nodes shared by several paths.
    NotATree {
        /// The tree.
        tree: usize,
    },
    /// A split feature index `>= 6`.
    BadFeature {
        /// The tree.
        tree: usize,
        /// Tree-local internal node.
        node: usize,
        /// Feature found.
        feature: u8,
    },
    /// A NaN or infinite threshold.
    NonFiniteThreshold {
        /// The tree.
        tree: usize,
        /// Tree-local internal node.
        node: usize,
    },
    /// A NaN or infinite leaf value.
    NonFiniteLeaf {
        /// Global leaf index.
        leaf: usize,
    },
    /// A NaN or infinite weight or `C_0`.
    NonFiniteWeight {
        /// Index in the weight column (`T·O` = the `C_0` entries).
        index: usize,
    },
}

impl fmt::Display for TableError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use TableError::*;
        match *self {
            BadMagic => write!(f, "not a tandem forest table (magic `TDFR` missing)"),
            BadVersion { found } => write!(
                f,
                "unsupported table version {found} (supported: {})",
                super::format::VERSION
            ),
            BadKind { found } => {
                write!(f, "unknown model kind {found} (1 per-axis, 2 multi-output)")
            }
            BadLength { declared, actual } => {
                write!(
                    f,
                    "header declares a body of {declared} bytes but {actual} are present"
                )
            }
            BadChecksum { expected, computed } => {
                write!(
                    f,
                    "checksum mismatch: header {expected:#010x}, body {computed:#010x}"
                )
            }
            Truncated { forest, section } => {
                write!(f, "forest {forest}: data ends inside `{section}`")
            }
            TrailingBytes { count } => write!(f, "{count} bytes after the last forest"),
            SizeMismatch {
                column,
                expected,
                found,
            } => {
                write!(
                    f,
                    "column `{column}` has {found} entries, sizes say {expected}"
                )
            }
            BadOutputs { found } => {
                write!(f, "{found} outputs (expected 1 per axis or 3 multi-output)")
            }
            NoTrees => write!(f, "forest has no trees"),
            BadOffsets { column, tree } => {
                write!(f, "`{column}` is not a valid offset table at tree {tree}")
            }
            BadTreeSize { tree } => write!(
                f,
                "tree {tree}: no leaf, or more than {MAX_TREE_NODES} nodes or leaves"
            ),
            ChildOutOfRange {
                tree,
                node: Some(n),
                child,
            } => {
                write!(
                    f,
                    "tree {tree} node {n}: child reference {child:#06x} out of range"
                )
            }
            ChildOutOfRange {
                tree,
                node: None,
                child,
            } => {
                write!(f, "tree {tree}: root reference {child:#06x} out of range")
            }
            Cyclic { tree, node } => write!(
                f,
                "tree {tree} node {node}: child not after its parent (cycle)"
            ),
            NotATree { tree } => {
                write!(
                    f,
                    "tree {tree}: deeper than {MAX_DEPTH} or nodes reached by several paths"
                )
            }
            BadFeature {
                tree,
                node,
                feature,
            } => {
                write!(
                    f,
                    "tree {tree} node {node}: feature {feature} >= {FEATURES}"
                )
            }
            NonFiniteThreshold { tree, node } => {
                write!(f, "tree {tree} node {node}: threshold not finite")
            }
            NonFiniteLeaf { leaf } => write!(f, "leaf value {leaf} not finite"),
            NonFiniteWeight { index } => write!(f, "weight/C_0 entry {index} not finite"),
        }
    }
}

/// A checked forest: every index it can follow is in range and every path
/// ends at a leaf within [`depth`](Forest::depth) steps.
#[derive(Debug, Clone, Copy)]
pub struct Forest<'a, R: Repr<'a>> {
    p: Parts<'a, R>,
    n_trees: usize,
    depth: usize,
    _r: PhantomData<R>,
}

fn check_len(column: &'static str, found: usize, expected: usize) -> Result<(), TableError> {
    if found == expected {
        Ok(())
    } else {
        Err(TableError::SizeMismatch {
            column,
            expected,
            found,
        })
    }
}

fn check_offsets<C: Column<u32>>(
    column: &'static str,
    off: &C,
    total: usize,
) -> Result<(), TableError> {
    let mut prev = 0usize;
    for t in 0..off.len() {
        let v = off.at(t).unwrap_or(u32::MAX) as usize;
        if (t == 0 && v != 0) || v < prev || v > total || v - prev > MAX_TREE_NODES {
            return Err(TableError::BadOffsets {
                column,
                tree: t.saturating_sub(1),
            });
        }
        prev = v;
    }
    if prev != total {
        return Err(TableError::BadOffsets {
            column,
            tree: off.len().saturating_sub(2),
        });
    }
    Ok(())
}

impl<'a, R: Repr<'a>> Forest<'a, R> {
    /// Check `parts` once (sizes, offsets, child ranges, order, depth, features,
    /// finiteness) and wrap them.
    pub fn new(p: Parts<'a, R>) -> Result<Self, TableError> {
        let o = p.n_outputs;
        if o == 0 || o > MAX_OUTPUTS {
            return Err(TableError::BadOutputs { found: o });
        }
        let n_trees = p.root.len();
        if n_trees == 0 {
            return Err(TableError::NoTrees);
        }
        let n_nodes = p.feature.len();
        check_len("node_offset", p.node_offset.len(), n_trees + 1)?;
        check_len("leaf_offset", p.leaf_offset.len(), n_trees + 1)?;
        check_len("threshold", p.threshold.len(), n_nodes)?;
        check_len("left", p.left.len(), n_nodes)?;
        check_len("right", p.right.len(), n_nodes)?;
        if p.leaf.len() % o != 0 {
            return Err(TableError::SizeMismatch {
                column: "leaf",
                expected: p.leaf.len() / o * o,
                found: p.leaf.len(),
            });
        }
        let n_leaves = p.leaf.len() / o;
        check_len("weight", p.weight.len(), n_trees * o)?;
        check_len("c0", p.c0.len(), o)?;
        check_offsets("node_offset", &p.node_offset, n_nodes)?;
        check_offsets("leaf_offset", &p.leaf_offset, n_leaves)?;
        for i in 0..p.leaf.len() {
            if !p.leaf.at(i).is_some_and(f32::is_finite) {
                return Err(TableError::NonFiniteLeaf { leaf: i / o });
            }
        }
        for i in 0..p.weight.len() {
            if !p.weight.at(i).is_some_and(f32::is_finite) {
                return Err(TableError::NonFiniteWeight { index: i });
            }
        }
        for i in 0..o {
            if !p.c0.at(i).is_some_and(f32::is_finite) {
                return Err(TableError::NonFiniteWeight {
                    index: n_trees * o + i,
                });
            }
        }
        let mut depth = 0;
        for t in 0..n_trees {
            depth = depth.max(Self::check_tree(&p, t)?);
        }
        Ok(Forest {
            p,
            n_trees,
            depth,
            _r: PhantomData,
        })
    }

    /// Check one tree, return its depth.
    fn check_tree(p: &Parts<'a, R>, t: usize) -> Result<usize, TableError> {
        let nb = p.node_offset.at(t).unwrap_or(0) as usize;
        let ni = (p.node_offset.at(t + 1).unwrap_or(0) as usize).saturating_sub(nb);
        let lb = p.leaf_offset.at(t).unwrap_or(0) as usize;
        let nl = (p.leaf_offset.at(t + 1).unwrap_or(0) as usize).saturating_sub(lb);
        if nl == 0 {
            return Err(TableError::BadTreeSize { tree: t });
        }
        let in_range = |r: u16| {
            if r & LEAF != 0 {
                usize::from(r & !LEAF) < nl
            } else {
                usize::from(r) < ni
            }
        };
        let root = p.root.at(t).unwrap_or(u16::MAX);
        if !in_range(root) {
            return Err(TableError::ChildOutOfRange {
                tree: t,
                node: None,
                child: root,
            });
        }
        for n in 0..ni {
            let g = nb + n;
            let feature = p.feature.at(g).unwrap_or(u8::MAX);
            if usize::from(feature) >= FEATURES {
                return Err(TableError::BadFeature {
                    tree: t,
                    node: n,
                    feature,
                });
            }
            if !p.threshold.at(g).is_some_and(f32::is_finite) {
                return Err(TableError::NonFiniteThreshold { tree: t, node: n });
            }
            for c in [
                p.left.at(g).unwrap_or(u16::MAX),
                p.right.at(g).unwrap_or(u16::MAX),
            ] {
                if !in_range(c) {
                    return Err(TableError::ChildOutOfRange {
                        tree: t,
                        node: Some(n),
                        child: c,
                    });
                }
                if c & LEAF == 0 && usize::from(c) <= n {
                    return Err(TableError::Cyclic { tree: t, node: n });
                }
            }
        }
        // Depth-first walk with a bounded stack: every path at most MAX_DEPTH
        // splits, and at most ni + nl visits (more means nodes are shared).
        let mut stack = [(0u16, 0usize); MAX_DEPTH + 1];
        let mut sp = 0usize;
        let mut visits = 0usize;
        let mut depth = 0usize;
        let push = |stack: &mut [(u16, usize); MAX_DEPTH + 1], sp: &mut usize, r: u16, d: usize| {
            match stack.get_mut(*sp) {
                Some(slot) if d <= MAX_DEPTH => {
                    *slot = (r, d);
                    *sp += 1;
                    Ok(())
                }
                _ => Err(TableError::NotATree { tree: t }),
            }
        };
        push(&mut stack, &mut sp, root, 0)?;
        while sp > 0 {
            sp -= 1;
            let (r, d) = stack.get(sp).copied().unwrap_or((LEAF, 0));
            visits += 1;
            if visits > ni + nl {
                return Err(TableError::NotATree { tree: t });
            }
            if r & LEAF != 0 {
                depth = depth.max(d);
                continue;
            }
            let g = nb + usize::from(r);
            push(&mut stack, &mut sp, p.right.at(g).unwrap_or(LEAF), d + 1)?;
            push(&mut stack, &mut sp, p.left.at(g).unwrap_or(LEAF), d + 1)?;
        }
        Ok(depth)
    }

    /// Number of trees `T`.
    pub fn n_trees(&self) -> usize {
        self.n_trees
    }
    /// Number of outputs per leaf.
    pub fn n_outputs(&self) -> usize {
        self.p.n_outputs
    }
    /// Number of internal nodes.
    pub fn n_nodes(&self) -> usize {
        self.p.feature.len()
    }
    /// Number of leaves.
    pub fn n_leaves(&self) -> usize {
        self.p.leaf.len() / self.p.n_outputs
    }
    /// Longest root-to-leaf path (splits).
    pub fn depth(&self) -> usize {
        self.depth
    }
    /// WRF weight `w_j` of tree `tree` for output `out`.
    pub fn weight(&self, tree: usize, out: usize) -> Option<f32> {
        if out >= self.p.n_outputs {
            return None;
        }
        self.p
            .weight
            .at(tree.checked_mul(self.p.n_outputs)?.checked_add(out)?)
    }
    /// WRF offset `C_0` for output `out`.
    pub fn c0(&self, out: usize) -> Option<f32> {
        self.p.c0.at(out)
    }

    /// Tree-local leaf reached by `x` in every tree, written to `out`
    /// (`out.len()` trees at most). Same numbering as the exporter's leaf map.
    pub fn apply(&self, x: &[f32; FEATURES], out: &mut [u16]) {
        let x8 = pad(x);
        for (t, slot) in out.iter_mut().enumerate().take(self.n_trees) {
            let mut c = self.p.root.at(t).unwrap_or(LEAF);
            let nb = self.p.node_offset.at(t).unwrap_or(0) as usize;
            for _ in 0..self.depth {
                c = self.step(&x8, nb, c);
            }
            *slot = c & !LEAF;
        }
    }

    /// One step from reference `c` (stays put on a leaf).
    #[inline(always)]
    fn step(&self, x8: &[f32; 8], nb: usize, c: u16) -> u16 {
        let g = nb + usize::from(c);
        let f = usize::from(self.p.feature.at(g).unwrap_or(0));
        let v = x8.get(f & 7).copied().unwrap_or(0.0);
        let thr = self.p.threshold.at(g).unwrap_or(0.0);
        let next = if v <= thr {
            self.p.left.at(g)
        } else {
            self.p.right.at(g)
        };
        if c & LEAF != 0 {
            c
        } else {
            next.unwrap_or(LEAF)
        }
    }

    /// Visit every tree's leaf, in tree order: `f(tree, global_leaf)`.
    #[inline(always)]
    pub(super) fn for_each_leaf(&self, x: &[f32; FEATURES], mut f: impl FnMut(usize, usize)) {
        let x8 = pad(x);
        let mut t0 = 0;
        while t0 < self.n_trees {
            let mut c = [LEAF; LANES];
            let mut nb = [0usize; LANES];
            let lanes = (self.n_trees - t0).min(LANES);
            for k in 0..LANES {
                if k < lanes {
                    if let (Some(cs), Some(ns)) = (c.get_mut(k), nb.get_mut(k)) {
                        *cs = self.p.root.at(t0 + k).unwrap_or(LEAF);
                        *ns = self.p.node_offset.at(t0 + k).unwrap_or(0) as usize;
                    }
                }
            }
            for _ in 0..self.depth {
                for (cs, ns) in c.iter_mut().zip(nb.iter()) {
                    *cs = self.step(&x8, *ns, *cs);
                }
            }
            for (k, cs) in c.iter().enumerate().take(lanes) {
                let lb = self.p.leaf_offset.at(t0 + k).unwrap_or(0) as usize;
                f(t0 + k, lb + usize::from(cs & !LEAF));
            }
            t0 += LANES;
        }
    }

    /// Leaf value `out` of global leaf `g`.
    #[inline(always)]
    pub(super) fn leaf_value(&self, g: usize, out: usize) -> f32 {
        self.p.leaf.at(g * self.p.n_outputs + out).unwrap_or(0.0)
    }
    /// Weight column entry, `tree · O + out`.
    #[inline(always)]
    pub(super) fn weight_at(&self, tree: usize, out: usize) -> f32 {
        self.p
            .weight
            .at(tree * self.p.n_outputs + out)
            .unwrap_or(0.0)
    }
}

#[inline(always)]
fn pad(x: &[f32; FEATURES]) -> [f32; 8] {
    [x[0], x[1], x[2], x[3], x[4], x[5], 0.0, 0.0]
}
