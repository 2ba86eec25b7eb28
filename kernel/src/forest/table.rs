//! One flattened forest: the tables, their one-time check, and the
//! traversal.
//!
//! Layout (per forest of `T` trees, `N` nodes — splits and leaves — `L`
//! leaf rows, `O` outputs):
//!
//! | column | length | meaning |
//! |---|---|---|
//! | `node_offset` | T + 1 | tree t's nodes are `node_offset[t] .. node_offset[t+1]`, its root first |
//! | `leaf_offset` | T + 1 | tree t's leaf rows are `leaf_offset[t] .. leaf_offset[t+1]` of `leaf` (all 0 when `O` = 1) |
//! | `node` | N | one 6-byte [`Node`] (below) |
//! | `leaf` | L · O | leaf values, output-minor; empty when `O` = 1 (the values are in the nodes) |
//! | `weight` | T · O | WRF weights `w_j` per output, tree-minor (eq. 7) |
//! | `c0` | O | WRF offset `C_0` per output (eq. 7) |
//!
//! A node is 6 bytes, a 32-bit value and a 16-bit link (unaligned, packed:
//! a 64-byte cache line holds 10⅔ nodes), so a step is one bounds check
//! and one 6-byte record:
//!
//! | field, bits | split node | leaf node |
//! |---|---|---|
//! | value 0–31 | threshold, `f32` bits: `x <= threshold` goes left (design §8) | `O` = 1: the leaf value, `f32` bits; `O` > 1: its row in `leaf` (forest-wide) |
//! | link 0–2 | feature `f < 6` (F_x, F_y, F_z, T_x, T_y, T_z) | [`LEAF_FEATURE`] = 6 |
//! | link 3–15 | `d ≥ 1`: the left child is this node + `d`, the right child + `d + 1` | `d = 0`: the node itself |
//!
//! Siblings are adjacent (one cache line, almost always) and a child's
//! distance `d` from its parent is at most [`MAX_LINK_OFFSET`] = 8191: the
//! exporter lays each tree out depth-first by sibling pairs (a pair, then
//! the left child's subtree, then the right child's), so a left child's
//! children are 2 nodes after it and a right child's come after its
//! sibling's subtree — `d` < the tree's node count, and every tree of at
//! most 8192 nodes (every tree of depth ≤ 12) fits. The layout keeps a path
//! going left in nearby lines; measured faster than breadth-first here
//! (docs/forest.md, kernel section). The traversal pads the input with
//! `x[6] = −∞`: at a leaf node `−∞ <= value` holds (the check keeps the
//! value finite, a row's bits are a finite `f32`), so it "goes left" to
//! itself (`d = 0`) and stays. Every step is then the same branch-free
//! `i ← i + d + (x[f] > t)`, and after [`Forest::depth`] steps every tree
//! is at its leaf — no leaf flag to test, no early exit.
//!
//! The check confines every index of tree t to tree t's own nodes and
//! leaves, requires `d ≥ 1` at a split (children after their parent, so no
//! walk can loop) and `d = 0` at a leaf node, and walks every tree once to
//! bound its depth.

use super::column::{Column, Repr};
use core::fmt;
use core::marker::PhantomData;

/// Number of input features (the wrench `[F_x, F_y, F_z, T_x, T_y, T_z]`).
pub const FEATURES: usize = 6;
/// Maximum number of outputs of one forest.
pub const MAX_OUTPUTS: usize = 3;
/// Flag marking a leaf row (not a node) in [`TableError::ChildOutOfRange`].
pub const LEAF: u32 = 0x8000_0000;
/// Maximum nodes (and leaf rows) per forest.
pub const MAX_TREE_NODES: usize = 0x00FF_FFFF;
/// Feature field (link bits 0–2) of a leaf node.
pub const LEAF_FEATURE: u16 = 6;
/// Shift of the child distance `d` in a node's link.
pub const LINK_OFFSET_SHIFT: u32 = 3;
/// Largest child distance `d` a node's link holds (13 bits).
pub const MAX_LINK_OFFSET: usize = (u16::MAX >> LINK_OFFSET_SHIFT) as usize;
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
    pub node: R::Node,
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
    /// A child index points outside the tree's nodes, or a leaf node's row
    /// (flagged with [`LEAF`]) outside the tree's leaves.
    ChildOutOfRange {
        /// The tree.
        tree: usize,
        /// Tree-local node holding the index.
        node: Option<usize>,
        /// The index (forest-wide; `LEAF | row` for a leaf row).
        child: u32,
    },
    /// A split whose child distance `d` is 0 (its left child would be
    /// itself): the walk could loop.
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
    /// A leaf node whose child distance `d` is not 0 (it does not point at itself).
    BadLeafNode {
        /// The tree.
        tree: usize,
        /// Tree-local node.
        node: usize,
    },
    /// The header's reserved byte (offset 7) is not zero.
    ReservedHeader {
        /// Byte found.
        found: u8,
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
    /// A NaN or infinite leaf value in the `leaf` column.
    NonFiniteLeaf {
        /// Global leaf row.
        leaf: usize,
    },
    /// A NaN or infinite leaf value held in a leaf node (one output).
    NonFiniteLeafNode {
        /// The tree.
        tree: usize,
        /// Tree-local leaf node.
        node: usize,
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
            BadTreeSize { tree } => write!(f, "tree {tree}: no leaf"),
            ChildOutOfRange {
                tree,
                node: Some(n),
                child,
            } => {
                write!(f, "tree {tree} node {n}: index {child:#010x} out of range")
            }
            ChildOutOfRange {
                tree,
                node: None,
                child,
            } => {
                write!(f, "tree {tree}: index {child:#010x} out of range")
            }
            Cyclic { tree, node } => write!(
                f,
                "tree {tree} node {node}: split with child distance 0 (a cycle)"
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
            ReservedHeader { found } => {
                write!(f, "header byte 7 (reserved) is {found}, must be 0")
            }
            BadLeafNode { tree, node } => {
                write!(
                    f,
                    "tree {tree} node {node}: leaf node does not point at itself"
                )
            }
            NonFiniteThreshold { tree, node } => {
                write!(f, "tree {tree} node {node}: threshold not finite")
            }
            NonFiniteLeaf { leaf } => write!(f, "leaf value {leaf} not finite"),
            NonFiniteLeafNode { tree, node } => {
                write!(f, "tree {tree} node {node}: leaf value not finite")
            }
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
    n_leaves: usize,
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

/// One node: a 32-bit value (threshold bits; a leaf node's value bits or
/// row) and a 16-bit link (feature bits 0–2, child distance `d` bits 3–15),
/// 6 bytes, packed (the table file stores the same 6 bytes little-endian).
#[repr(C, packed)]
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Node {
    value: u32,
    link: u16,
}

impl Node {
    /// Bytes per node.
    pub const BYTES: usize = 6;
    /// A leaf node holding `+0.0` (row 0): where a missing index leads.
    pub const LEAF: Node = Node::new(0, LEAF_FEATURE);

    /// A node from its value and link.
    pub const fn new(value: u32, link: u16) -> Self {
        Node { value, link }
    }
    /// A split: threshold, feature, distance `d` to the left child.
    pub const fn split(threshold: f32, feature: u16, d: u16) -> Self {
        Node::new(threshold.to_bits(), feature | d << LINK_OFFSET_SHIFT)
    }
    /// A leaf node holding `value` (an `f32`'s bits or a leaf row).
    pub const fn leaf(value: u32) -> Self {
        Node::new(value, LEAF_FEATURE)
    }
    /// The 32-bit value.
    #[inline(always)]
    pub const fn value(self) -> u32 {
        self.value
    }
    /// The 16-bit link.
    #[inline(always)]
    pub const fn link(self) -> u16 {
        self.link
    }
    /// From the 6 little-endian bytes of a table file.
    #[inline(always)]
    pub const fn from_le_bytes(b: [u8; 6]) -> Self {
        Node::new(
            u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            u16::from_le_bytes([b[4], b[5]]),
        )
    }
}

impl fmt::Debug for Node {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (value, link) = (self.value(), self.link());
        f.debug_struct("Node")
            .field("value", &format_args!("{value:#010x}"))
            .field("feature", &feature(link))
            .field("d", &distance(link))
            .finish()
    }
}

/// The feature (bits 0–2) of a node link.
#[inline(always)]
fn feature(link: u16) -> u16 {
    link & 7
}

/// The child distance `d` (bits 3–15) of a node link.
#[inline(always)]
fn distance(link: u16) -> u32 {
    u32::from(link >> LINK_OFFSET_SHIFT)
}

impl<'a, R: Repr<'a>> Forest<'a, R> {
    /// Check `parts` once (sizes, offsets, child ranges, order, depth, features,
    /// finiteness) and wrap them.
    pub fn new(p: Parts<'a, R>) -> Result<Self, TableError> {
        let o = p.n_outputs;
        if o == 0 || o > MAX_OUTPUTS {
            return Err(TableError::BadOutputs { found: o });
        }
        let n_trees = p.node_offset.len().saturating_sub(1);
        if n_trees == 0 {
            return Err(TableError::NoTrees);
        }
        let n_nodes = p.node.len();
        check_len("leaf_offset", p.leaf_offset.len(), n_trees + 1)?;
        if o == 1 {
            // One output: the values are in the leaf nodes.
            check_len("leaf", p.leaf.len(), 0)?;
        } else if p.leaf.len() % o != 0 {
            return Err(TableError::SizeMismatch {
                column: "leaf",
                expected: p.leaf.len() / o * o,
                found: p.leaf.len(),
            });
        }
        let n_rows = p.leaf.len() / o;
        check_len("weight", p.weight.len(), n_trees * o)?;
        check_len("c0", p.c0.len(), o)?;
        check_offsets("node_offset", &p.node_offset, n_nodes)?;
        check_offsets("leaf_offset", &p.leaf_offset, n_rows)?;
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
        let mut n_leaves = 0;
        for t in 0..n_trees {
            let (d, l) = Self::check_tree(&p, t)?;
            depth = depth.max(d);
            n_leaves += l;
        }
        Ok(Forest {
            p,
            n_trees,
            n_leaves,
            depth,
            _r: PhantomData,
        })
    }

    /// Check one tree, return its depth and number of leaf nodes.
    fn check_tree(p: &Parts<'a, R>, t: usize) -> Result<(usize, usize), TableError> {
        let nb = p.node_offset.at(t).unwrap_or(0) as usize;
        let nn = (p.node_offset.at(t + 1).unwrap_or(0) as usize).saturating_sub(nb);
        let lb = p.leaf_offset.at(t).unwrap_or(0) as usize;
        let nl = (p.leaf_offset.at(t + 1).unwrap_or(0) as usize).saturating_sub(lb);
        let one = p.n_outputs == 1;
        if nn == 0 || (!one && nl == 0) {
            return Err(TableError::BadTreeSize { tree: t });
        }
        let node_in = |g: usize| g.wrapping_sub(nb) < nn;
        let mut leaves = 0;
        for n in 0..nn {
            let g = nb + n;
            let node = p.node.at(g).unwrap_or(Node::new(u32::MAX, u16::MAX));
            let (value, link) = (node.value(), node.link());
            let f = feature(link);
            if f > LEAF_FEATURE {
                return Err(TableError::BadFeature {
                    tree: t,
                    node: n,
                    feature: f as u8,
                });
            }
            let d = distance(link) as usize;
            if f == LEAF_FEATURE {
                if d != 0 {
                    return Err(TableError::BadLeafNode { tree: t, node: n });
                }
                leaves += 1;
                if one {
                    if !f32::from_bits(value).is_finite() {
                        return Err(TableError::NonFiniteLeafNode { tree: t, node: n });
                    }
                } else if (value as usize).wrapping_sub(lb) >= nl {
                    // (a row < MAX_TREE_NODES: its bits are a finite f32)
                    return Err(TableError::ChildOutOfRange {
                        tree: t,
                        node: Some(n),
                        child: value | LEAF,
                    });
                }
                continue;
            }
            if !f32::from_bits(value).is_finite() {
                return Err(TableError::NonFiniteThreshold { tree: t, node: n });
            }
            if d == 0 {
                return Err(TableError::Cyclic { tree: t, node: n });
            }
            for e in [g + d, g + d + 1] {
                if !node_in(e) {
                    return Err(TableError::ChildOutOfRange {
                        tree: t,
                        node: Some(n),
                        child: e as u32,
                    });
                }
            }
        }
        if !one && leaves == 0 {
            return Err(TableError::BadTreeSize { tree: t });
        }
        // Depth-first walk with a bounded stack: every path at most MAX_DEPTH
        // splits, and at most nn visits (more means nodes are shared).
        let mut stack = [(0usize, 0usize); MAX_DEPTH + 1];
        let mut sp = 0usize;
        let mut visits = 0usize;
        let mut depth = 0usize;
        let push =
            |stack: &mut [(usize, usize); MAX_DEPTH + 1], sp: &mut usize, g: usize, d: usize| {
                match stack.get_mut(*sp) {
                    Some(slot) if d <= MAX_DEPTH => {
                        *slot = (g, d);
                        *sp += 1;
                        Ok(())
                    }
                    _ => Err(TableError::NotATree { tree: t }),
                }
            };
        push(&mut stack, &mut sp, nb, 0)?;
        while sp > 0 {
            sp -= 1;
            let (g, d) = stack.get(sp).copied().unwrap_or((nb, 0));
            visits += 1;
            if visits > nn {
                return Err(TableError::NotATree { tree: t });
            }
            let link = p.node.at(g).unwrap_or(Node::LEAF).link();
            if feature(link) == LEAF_FEATURE {
                depth = depth.max(d);
                continue;
            }
            let e = g + distance(link) as usize;
            push(&mut stack, &mut sp, e + 1, d + 1)?;
            push(&mut stack, &mut sp, e, d + 1)?;
        }
        Ok((depth, leaves))
    }

    /// Number of trees `T`.
    pub fn n_trees(&self) -> usize {
        self.n_trees
    }
    /// Number of outputs per leaf.
    pub fn n_outputs(&self) -> usize {
        self.p.n_outputs
    }
    /// Number of nodes (splits and leaf nodes).
    pub fn n_nodes(&self) -> usize {
        self.p.node.len()
    }
    /// Number of leaf nodes.
    pub fn n_leaves(&self) -> usize {
        self.n_leaves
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

    /// The leaf node reached by `x` in every tree, as its index among the
    /// tree's nodes (tree-local), written to `out` (`out.len()` trees at
    /// most). Same numbering as the exporter's leaf map.
    pub fn apply(&self, x: &[f32; FEATURES], out: &mut [u32]) {
        let x8 = pad(x);
        for (t, slot) in out.iter_mut().enumerate().take(self.n_trees) {
            let nb = self.p.node_offset.at(t).unwrap_or(0);
            let mut g = nb;
            for _ in 0..self.depth {
                g = self.step(&x8, g);
            }
            *slot = g.wrapping_sub(nb);
        }
    }

    /// One step from node `g`: `g + d` (left) or `g + d + 1` (right); a
    /// leaf node's `d` is 0 and its padded input `−∞` always goes left.
    /// One 6-byte record, one compare, two adds.
    #[inline(always)]
    fn step(&self, x8: &[f32; 8], g: u32) -> u32 {
        // (After the check every index is in range; one that was not would stay put.)
        let Some(n) = self.p.node.at(g as usize) else {
            return g;
        };
        let (thr, link) = (f32::from_bits(n.value()), n.link());
        let v = x8
            .get(usize::from(feature(link)))
            .copied()
            .unwrap_or(f32::NEG_INFINITY);
        g.wrapping_add(distance(link))
            .wrapping_add(u32::from(v <= thr) ^ 1)
    }

    /// Visit every tree's leaf, in tree order: `f(tree, value)` with the
    /// leaf node's value (see [`Forest::leaf_value`]).
    #[inline(always)]
    pub(super) fn for_each_leaf(&self, x: &[f32; FEATURES], mut f: impl FnMut(usize, u32)) {
        let x8 = pad(x);
        let mut t0 = 0;
        while t0 < self.n_trees {
            let mut g = [0u32; LANES];
            let lanes = (self.n_trees - t0).min(LANES);
            for (k, gs) in g.iter_mut().enumerate().take(lanes) {
                *gs = self.p.node_offset.at(t0 + k).unwrap_or(0);
            }
            for _ in 0..self.depth {
                for gs in g.iter_mut() {
                    *gs = self.step(&x8, *gs);
                }
            }
            for (k, gs) in g.iter().enumerate().take(lanes) {
                f(
                    t0 + k,
                    self.p.node.at(*gs as usize).unwrap_or(Node::LEAF).value(),
                );
            }
            t0 += LANES;
        }
    }

    /// Leaf value `out` of a leaf node whose value is `v`: `v` itself (one
    /// output) or row `v` of `leaf`. `O` is the forest's number of outputs
    /// (the [`Model`](super::Model) constructors check it; with another `O`
    /// the values are wrong, never out of bounds).
    #[inline(always)]
    pub(super) fn leaf_value<const O: usize>(&self, v: u32, out: usize) -> f32 {
        if O == 1 {
            f32::from_bits(v)
        } else {
            self.p.leaf.at(v as usize * O + out).unwrap_or(0.0)
        }
    }
    /// Weight column entry, `tree · O + out` (`O` as for `leaf_value`).
    #[inline(always)]
    pub(super) fn weight_at<const O: usize>(&self, tree: usize, out: usize) -> f32 {
        self.p.weight.at(tree * O + out).unwrap_or(0.0)
    }
}

/// The input padded to 8 lanes; `x[6] = x[7] = −∞` sends a leaf node to itself.
#[inline(always)]
fn pad(x: &[f32; FEATURES]) -> [f32; 8] {
    [
        x[0],
        x[1],
        x[2],
        x[3],
        x[4],
        x[5],
        f32::NEG_INFINITY,
        f32::NEG_INFINITY,
    ]
}
