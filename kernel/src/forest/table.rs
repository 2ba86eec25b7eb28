//! One flattened forest: the tables, their one-time check, and the
//! traversal.
//!
//! Layout (per forest of `T` trees, `N` internal nodes, `L` leaves, `O`
//! outputs):
//!
//! | column | length | meaning |
//! |---|---|---|
//! | `node_offset` | T + 1 | tree t's internal nodes are `node_offset[t] .. node_offset[t+1]` |
//! | `leaf_offset` | T + 1 | tree t's leaves are `leaf_offset[t] .. leaf_offset[t+1]` |
//! | `root` | T | tree t's root, a *reference*: bit 31 ([`LEAF`]) set = leaf `r & !LEAF`, else internal node `r` |
//! | `node` | N | one packed 8-byte internal node (below) |
//! | `leaf` | L · O | leaf values, output-minor |
//! | `weight` | T · O | WRF weights `w_j` per output, tree-minor (eq. 7) |
//! | `c0` | O | WRF offset `C_0` per output (eq. 7) |
//!
//! A node is one `u64` (8 bytes, so a 64-byte cache line holds 8 nodes and a
//! whole split is one load):
//!
//! | bits | field |
//! |---|---|
//! | 0–31 | threshold, `f32` bits: `x <= threshold` goes left (SPEC §8) |
//! | 32–34 | split feature, `< 6` (F_x, F_y, F_z, T_x, T_y, T_z) |
//! | 35 | `Lf`: the left child is a leaf |
//! | 36 | `Rf`: the right child is a leaf |
//! | 37–39 | reserved, zero |
//! | 40–63 | `e`, a forest-wide node or leaf index (24 bits) |
//!
//! Indices are forest-wide (a traversal carries one `u32` per tree, no
//! per-tree base), and the check confines every reference of tree t to
//! tree t's own nodes and leaves. Internal nodes are stored in pre-order
//! (node, left subtree, right subtree) and leaves left to right, so only one
//! child needs an index:
//!
//! | `Lf` `Rf` | left child | right child |
//! |---|---|---|
//! | 0 0 | node `i + 1` | node `e` |
//! | 0 1 | node `i + 1` | leaf `e` |
//! | 1 0 | leaf `e` | node `i + 1` |
//! | 1 1 | leaf `e` | leaf `e + 1` |
//!
//! The left (or only internal) child sits right after its parent, usually
//! in the same cache line. Every internal child comes after its parent;
//! the check rejects anything else, so no walk can loop.

use super::column::{Column, Repr};
use core::fmt;
use core::marker::PhantomData;

/// Number of input features (the wrench `[F_x, F_y, F_z, T_x, T_y, T_z]`).
pub const FEATURES: usize = 6;
/// Maximum number of outputs of one forest.
pub const MAX_OUTPUTS: usize = 3;
/// Leaf flag in a root reference (and in the traversal's state).
pub const LEAF: u32 = 0x8000_0000;
/// Maximum internal nodes (and leaves) per forest (24-bit index `e`).
pub const MAX_TREE_NODES: usize = 0x00FF_FFFF;
/// Node bit: the left child is a leaf.
pub const NODE_LEFT_LEAF: u64 = 1 << 35;
/// Node bit: the right child is a leaf.
pub const NODE_RIGHT_LEAF: u64 = 1 << 36;
/// Node bits that must be zero.
pub const NODE_RESERVED: u64 = 0b111 << 37;
/// Shift of the index `e` in a node.
pub const NODE_INDEX_SHIFT: u32 = 40;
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
    pub root: R::U32,
    pub node: R::U64,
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
    /// A tree without a leaf.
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
        child: u32,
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
    /// Reserved bits 37–39 of a node are not zero.
    ReservedBits {
        /// The tree.
        tree: usize,
        /// Tree-local internal node.
        node: usize,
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
                "tree {tree}: no leaf"
            ),
            ChildOutOfRange {
                tree,
                node: Some(n),
                child,
            } => {
                write!(
                    f,
                    "tree {tree} node {n}: child reference {child:#010x} out of range"
                )
            }
            ChildOutOfRange {
                tree,
                node: None,
                child,
            } => {
                write!(f, "tree {tree}: root reference {child:#010x} out of range")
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
            ReservedBits { tree, node } => {
                write!(f, "tree {tree} node {node}: reserved bits 37-39 not zero")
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
        if (t == 0 && v != 0) || v < prev || v > total || v > MAX_TREE_NODES {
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

/// The split of a packed node: `(threshold, feature)`.
#[inline(always)]
fn split(n: u64) -> (f32, usize) {
    (f32::from_bits(n as u32), ((n >> 32) & 7) as usize)
}

/// The child references `(left, right)` of internal node `i` (forest-wide),
/// decoded as in the module table. Leaf references carry [`LEAF`].
#[inline(always)]
pub fn children(i: u32, n: u64) -> (u32, u32) {
    let e = (n >> NODE_INDEX_SHIFT) as u32;
    let next = i.wrapping_add(1);
    match (n & NODE_LEFT_LEAF != 0, n & NODE_RIGHT_LEAF != 0) {
        (false, false) => (next, e),
        (false, true) => (next, LEAF | e),
        (true, false) => (LEAF | e, next),
        (true, true) => (LEAF | e, LEAF | e.wrapping_add(1)),
    }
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
        let n_nodes = p.node.len();
        check_len("node_offset", p.node_offset.len(), n_trees + 1)?;
        check_len("leaf_offset", p.leaf_offset.len(), n_trees + 1)?;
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
        let in_range = |r: u32| {
            if r & LEAF != 0 {
                ((r & !LEAF) as usize).wrapping_sub(lb) < nl
            } else {
                (r as usize).wrapping_sub(nb) < ni
            }
        };
        let root = p.root.at(t).unwrap_or(u32::MAX);
        if !in_range(root) {
            return Err(TableError::ChildOutOfRange {
                tree: t,
                node: None,
                child: root,
            });
        }
        for n in 0..ni {
            let node = p.node.at(nb + n).unwrap_or(u64::MAX);
            let (thr, feature) = split(node);
            if feature >= FEATURES {
                return Err(TableError::BadFeature {
                    tree: t,
                    node: n,
                    feature: feature as u8,
                });
            }
            if node & NODE_RESERVED != 0 {
                return Err(TableError::ReservedBits { tree: t, node: n });
            }
            if !thr.is_finite() {
                return Err(TableError::NonFiniteThreshold { tree: t, node: n });
            }
            let (l, r) = children((nb + n) as u32, node);
            for c in [l, r] {
                if !in_range(c) {
                    return Err(TableError::ChildOutOfRange {
                        tree: t,
                        node: Some(n),
                        child: c,
                    });
                }
                if c & LEAF == 0 && (c as usize) <= nb + n {
                    return Err(TableError::Cyclic { tree: t, node: n });
                }
            }
        }
        // Depth-first walk with a bounded stack: every path at most MAX_DEPTH
        // splits, and at most ni + nl visits (more means nodes are shared).
        let mut stack = [(0u32, 0usize); MAX_DEPTH + 1];
        let mut sp = 0usize;
        let mut visits = 0usize;
        let mut depth = 0usize;
        let push = |stack: &mut [(u32, usize); MAX_DEPTH + 1], sp: &mut usize, r: u32, d: usize| {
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
            let (l, rr) = children(r, p.node.at(r as usize).unwrap_or(0));
            push(&mut stack, &mut sp, rr, d + 1)?;
            push(&mut stack, &mut sp, l, d + 1)?;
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
        self.p.node.len()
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
    pub fn apply(&self, x: &[f32; FEATURES], out: &mut [u32]) {
        let x8 = pad(x);
        for (t, slot) in out.iter_mut().enumerate().take(self.n_trees) {
            let mut c = self.p.root.at(t).unwrap_or(LEAF);
            for _ in 0..self.depth {
                c = self.step(&x8, c);
            }
            let lb = self.p.leaf_offset.at(t).unwrap_or(0);
            *slot = (c & !LEAF).wrapping_sub(lb);
        }
    }

    /// One step from reference `c` (stays put on a leaf). One 8-byte load;
    /// the child is chosen with bit arithmetic, not branches (a split's
    /// outcome is data, a branch on it mispredicts about half the time).
    #[inline(always)]
    fn step(&self, x8: &[f32; 8], c: u32) -> u32 {
        let n = self.p.node.at((c & !LEAF) as usize).unwrap_or(0);
        let (thr, f) = split(n);
        let v = x8.get(f).copied().unwrap_or(0.0);
        let e = (n >> NODE_INDEX_SHIFT) as u32;
        let lf = ((n >> 35) & 1) as u32;
        let rf = ((n >> 36) & 1) as u32;
        let g = u32::from(v <= thr) ^ 1; // 1: go right (also for NaN)
        let ng = g ^ 1;
        // the chosen child is a leaf / is addressed by e (module table)
        let leaf = (lf & ng) | (rf & g);
        let use_e = (lf & ng) | (g & (rf | (lf ^ 1)));
        let m = use_e.wrapping_neg();
        let idx = (e.wrapping_add(g & rf & lf) & m) | (c.wrapping_add(1) & !m);
        let next = idx | (leaf << 31);
        let stay = (c >> 31).wrapping_neg();
        (c & stay) | (next & !stay)
    }

    /// Visit every tree's leaf, in tree order: `f(tree, global_leaf)`.
    #[inline(always)]
    pub(super) fn for_each_leaf(&self, x: &[f32; FEATURES], mut f: impl FnMut(usize, usize)) {
        let x8 = pad(x);
        let mut t0 = 0;
        while t0 < self.n_trees {
            let mut c = [LEAF; LANES];
            let lanes = (self.n_trees - t0).min(LANES);
            for (k, cs) in c.iter_mut().enumerate().take(lanes) {
                *cs = self.p.root.at(t0 + k).unwrap_or(LEAF);
            }
            for _ in 0..self.depth {
                if c.iter().fold(LEAF, |a, &r| a & r) != 0 {
                    break; // every lane at its leaf
                }
                for cs in c.iter_mut() {
                    *cs = self.step(&x8, *cs);
                }
            }
            for (k, cs) in c.iter().enumerate().take(lanes) {
                f(t0 + k, (cs & !LEAF) as usize);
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
