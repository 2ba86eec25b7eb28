//! The forest table check: one test per defect, plus hand-computed
//! predictions of a small forest in both forms.
// Test and measurement code: unwraps, indexing and panics are fine here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use tandem_kernel::forest::format::{crc32, KIND_MULTI, KIND_PER_AXIS};
use tandem_kernel::forest::{
    Combine, Forest, InputError, Model, Native, Node, Parts, TableError, LEAF, LEAF_FEATURE,
    LINK_OFFSET_SHIFT, MAX_LINK_OFFSET,
};

#[derive(Clone)]
struct F {
    n_out: u32,
    c0: Vec<f32>,
    node_off: Vec<u32>,
    leaf_off: Vec<u32>,
    node: Vec<Node>,
    leaf: Vec<f32>,
    weight: Vec<f32>,
}

/// A split: threshold, feature, distance `d` to the left child (right = `d + 1`).
fn split(thr: f32, feature: u16, d: u16) -> Node {
    Node::split(thr, feature, d)
}

/// A leaf node holding `value` (a value's bits or a leaf row), distance 0.
fn leafn(value: u32) -> Node {
    Node::leaf(value)
}

impl F {
    fn set(&mut self, i: usize, n: Node) {
        self.node[i] = n;
    }
    /// Change node `i`'s link.
    fn relink(&mut self, i: usize, f: impl Fn(u16) -> u16) {
        let n = self.node[i];
        self.node[i] = Node::new(n.value(), f(n.link()));
    }
}

/// Tree 0: x0 <= 0.5 ? (x1 <= -1 ? a : b) : c. Tree 1: a single leaf d.
/// Nodes, siblings adjacent: 0 split (children 1, 2), 1 split (children
/// 3, 4), 2 = c (row 2), 3 = a (row 0), 4 = b (row 1); tree 1: 5 = d (row 3).
/// One output: no leaf rows, the leaf nodes hold the values.
fn small(n_out: usize, scale: f32) -> F {
    let vals = |v: f32| (0..n_out).map(|o| v * scale + o as f32).collect::<Vec<_>>();
    let mut leaf = vec![];
    for v in [1.0, 2.0, 3.0, 7.0] {
        leaf.extend(vals(v));
    }
    let one = n_out == 1;
    let lv = |row: u32| {
        if one {
            leafn(leaf[row as usize].to_bits())
        } else {
            leafn(row)
        }
    };
    let nodes = [
        split(0.5, 0, 1),
        split(-1.0, 1, 2),
        lv(2),
        lv(0),
        lv(1),
        lv(3),
    ];
    F {
        n_out: n_out as u32,
        c0: (0..n_out).map(|o| 0.5 + o as f32).collect(),
        node_off: vec![0, 5, 6],
        leaf_off: if one { vec![0, 0, 0] } else { vec![0, 3, 4] },
        node: nodes.to_vec(),
        leaf: if one { vec![] } else { leaf.clone() },
        weight: (0..2 * n_out).map(|i| 0.25 + i as f32 * 0.125).collect(),
    }
}

fn body(f: &F, out: &mut Vec<u8>) {
    let n_trees = f.node_off.len().saturating_sub(1) as u32;
    for v in [
        n_trees,
        f.node.len() as u32,
        (f.leaf.len() / f.n_out.max(1) as usize) as u32,
        f.n_out,
    ] {
        out.extend(v.to_le_bytes());
    }
    f.c0.iter().for_each(|v| out.extend(v.to_le_bytes()));
    f.node_off.iter().for_each(|v| out.extend(v.to_le_bytes()));
    f.leaf_off.iter().for_each(|v| out.extend(v.to_le_bytes()));
    f.node.iter().for_each(|n| {
        out.extend(n.value().to_le_bytes());
        out.extend(n.link().to_le_bytes());
    });
    f.leaf.iter().for_each(|v| out.extend(v.to_le_bytes()));
    f.weight.iter().for_each(|v| out.extend(v.to_le_bytes()));
}

fn encode(kind: u8, forests: &[F]) -> Vec<u8> {
    let mut b = vec![];
    forests.iter().for_each(|f| body(f, &mut b));
    let mut out = b"TDFR".to_vec();
    out.extend(4u16.to_le_bytes());
    out.extend([kind, 0]);
    out.extend((b.len() as u32).to_le_bytes());
    out.extend(crc32(&b).to_le_bytes());
    out.extend(b);
    out
}

fn multi(f: F) -> Vec<u8> {
    encode(KIND_MULTI, &[f])
}

fn load(bytes: &[u8]) -> Result<Model<'_, tandem_kernel::forest::LittleEndian>, TableError> {
    Model::from_bytes(bytes, Combine::Mean)
}

fn rejects(f: F) -> TableError {
    load(&multi(f)).unwrap_err()
}

#[test]
fn node_is_six_bytes() {
    assert_eq!(std::mem::size_of::<Node>(), Node::BYTES);
    assert_eq!(Node::BYTES, 6);
    let n = Node::split(0.5, 3, 17);
    assert_eq!((n.value(), n.link()), (0.5f32.to_bits(), 3 | 17 << 3));
    assert_eq!(
        Node::from_le_bytes([1, 2, 3, 4, 5, 6]),
        Node::new(0x0403_0201, 0x0605)
    );
    assert_eq!(Node::leaf(9).link(), LEAF_FEATURE);
}

#[test]
fn crc32_matches_the_standard_check_value() {
    assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
}

#[test]
fn small_forest_predicts_by_hand_both_combines_both_shapes() {
    let bytes = multi(small(3, 1.0));
    let m = load(&bytes).unwrap();
    let f = m.forest(0).unwrap();
    assert_eq!(
        (f.n_trees(), f.n_nodes(), f.n_leaves(), f.depth()),
        (2, 6, 4, 2)
    );
    // x0 = 0.5 (equal to the threshold) goes left; x1 = -1 goes left: leaf a=1
    let p = m.predict(&[0.5, -1.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    assert_eq!(p, [(1.0 + 7.0) / 2.0, (2.0 + 8.0) / 2.0, (3.0 + 9.0) / 2.0]);
    // x0 just above 0.5 in f32 goes right: c=3
    let above = f64::from(f32::from_bits(0.5f32.to_bits() + 1));
    assert_eq!(
        m.predict(&[above, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap()[0],
        (3.0 + 7.0) / 2.0
    );
    // x1 = -0.9 goes right at node 1: b=2
    assert_eq!(
        m.predict(&[0.0, -0.9, 0.0, 0.0, 0.0, 0.0]).unwrap()[0],
        (2.0 + 7.0) / 2.0
    );
    // Weighted: w = [0.25, 0.375, 0.5 | 0.625, 0.75, 0.875] (tree-major), c0 = 0.5, 1.5, 2.5
    let w = m
        .with_combine(Combine::Weighted)
        .predict(&[0.0, -0.9, 0.0, 0.0, 0.0, 0.0])
        .unwrap();
    assert_eq!(
        w,
        [
            0.25 * 2.0 + 0.625 * 7.0 + 0.5,
            0.375 * 3.0 + 0.75 * 8.0 + 1.5,
            0.5 * 4.0 + 0.875 * 9.0 + 2.5
        ]
    );
    // apply: the leaf nodes reached, tree-local (b is node 4 of tree 0, d node 0 of tree 1)
    let mut leaves = [0u32; 2];
    f.apply(&[0.0, -0.9, 0.0, 0.0, 0.0, 0.0], &mut leaves);
    assert_eq!(leaves, [4, 0]);

    // per-axis: three single-output forests with different scales
    let bytes = encode(
        KIND_PER_AXIS,
        &[small(1, 1.0), small(1, 10.0), small(1, 100.0)],
    );
    let m = load(&bytes).unwrap();
    assert_eq!(
        m.predict(&[0.0, -2.0, 0.0, 0.0, 0.0, 0.0]).unwrap(),
        [4.0, 40.0, 400.0]
    );
    let f = m.forest(1).unwrap();
    assert_eq!(
        (f.n_trees(), f.n_nodes(), f.n_leaves(), f.depth()),
        (2, 6, 4, 2)
    );
    let mut leaves = [0u32; 2];
    f.apply(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], &mut leaves);
    assert_eq!(leaves, [2, 0]);
}

#[test]
fn static_form_equals_byte_form() {
    let s = small(3, 1.0);
    let native = Forest::<Native>::new(parts(&s)).unwrap();
    let a = Model::multi(native, Combine::Weighted).unwrap();
    let bytes = multi(s.clone());
    let b = Model::from_bytes(&bytes, Combine::Weighted).unwrap();
    let axes = [small(1, 1.0), small(1, 10.0), small(1, 100.0)];
    let forests = axes
        .each_ref()
        .map(|f| Forest::<Native>::new(parts(f)).unwrap());
    let c = Model::per_axis(forests, Combine::Weighted).unwrap();
    let bytes = encode(KIND_PER_AXIS, &axes);
    let d = Model::from_bytes(&bytes, Combine::Weighted).unwrap();
    for x0 in [-1.0, 0.5, 0.6] {
        for x1 in [-2.0, -1.0, 0.0] {
            let x = [x0, x1, 0.0, 0.0, 0.0, 0.0];
            assert_eq!(a.predict(&x).unwrap(), b.predict(&x).unwrap());
            assert_eq!(c.predict(&x).unwrap(), d.predict(&x).unwrap());
        }
    }
}

fn parts(s: &F) -> Parts<'_, Native> {
    Parts {
        n_outputs: s.n_out as usize,
        node_offset: &s.node_off,
        leaf_offset: &s.leaf_off,
        node: &s.node,
        leaf: &s.leaf,
        weight: &s.weight,
        c0: &s.c0,
    }
}

#[test]
fn non_finite_input_rejected_before_inference() {
    let bytes = multi(small(3, 1.0));
    let m = load(&bytes).unwrap();
    assert_eq!(
        m.predict(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]),
        Err(InputError::NonFinite { feature: 1 })
    );
    assert_eq!(
        m.predict(&[0.0, 0.0, 0.0, 0.0, 0.0, f64::INFINITY]),
        Err(InputError::NonFinite { feature: 5 })
    );
    // finite in f64 but overflows f32
    assert_eq!(
        m.predict(&[1e300, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Err(InputError::NonFinite { feature: 0 })
    );
}

// ---- header defects ------------------------------------------------------

#[test]
fn rejects_bad_magic() {
    let mut b = multi(small(3, 1.0));
    b[0] = b'X';
    assert_eq!(load(&b).unwrap_err(), TableError::BadMagic);
    assert_eq!(load(&[]).unwrap_err(), TableError::BadMagic);
}

#[test]
fn rejects_bad_version() {
    // versions 1, 2 and 3 (other node layouts) are refused
    let mut b = multi(small(3, 1.0));
    for v in [1u8, 2, 3, 5] {
        b[4] = v;
        assert_eq!(
            load(&b).unwrap_err(),
            TableError::BadVersion { found: v.into() }
        );
    }
}

#[test]
fn rejects_reserved_header_byte() {
    let mut b = multi(small(3, 1.0));
    b[7] = 1;
    assert_eq!(
        load(&b).unwrap_err(),
        TableError::ReservedHeader { found: 1 }
    );
}

#[test]
fn rejects_bad_kind() {
    let b = encode(9, &[small(3, 1.0)]);
    assert_eq!(load(&b).unwrap_err(), TableError::BadKind { found: 9 });
}

#[test]
fn rejects_bad_length() {
    let mut b = multi(small(3, 1.0));
    b.pop();
    assert!(matches!(
        load(&b).unwrap_err(),
        TableError::BadLength { .. }
    ));
}

#[test]
fn rejects_bad_checksum() {
    let mut b = multi(small(3, 1.0));
    let n = b.len();
    b[n - 1] ^= 1; // flip a bit in the last weight
    assert!(matches!(
        load(&b).unwrap_err(),
        TableError::BadChecksum { .. }
    ));
}

#[test]
fn rejects_truncated_section() {
    let mut f = small(3, 1.0);
    f.weight.pop(); // header still consistent, the body ends inside `weight`
    assert_eq!(
        rejects(f),
        TableError::Truncated {
            forest: 0,
            section: "weight"
        }
    );
}

#[test]
fn rejects_trailing_bytes() {
    // a multi-output file carrying two forests
    let b = encode(KIND_MULTI, &[small(3, 1.0), small(3, 1.0)]);
    assert!(matches!(
        load(&b).unwrap_err(),
        TableError::TrailingBytes { .. }
    ));
}

#[test]
fn rejects_wrong_outputs_for_kind() {
    let b = encode(KIND_MULTI, &[small(1, 1.0)]);
    assert_eq!(load(&b).unwrap_err(), TableError::BadOutputs { found: 1 });
    let mut f = small(3, 1.0);
    f.n_out = 4;
    assert_eq!(rejects(f), TableError::BadOutputs { found: 4 });
}

// ---- table defects -------------------------------------------------------

#[test]
fn rejects_no_trees() {
    let mut f = small(3, 1.0);
    f.node_off = vec![0];
    f.leaf_off = vec![0];
    f.node.clear();
    f.leaf.clear();
    f.weight.clear();
    assert_eq!(rejects(f), TableError::NoTrees);
}

#[test]
fn rejects_bad_offsets() {
    let mut f = small(3, 1.0);
    f.node_off = vec![0, 3, 2];
    assert!(matches!(
        rejects(f),
        TableError::BadOffsets {
            column: "node_offset",
            ..
        }
    ));
    let mut f = small(3, 1.0);
    f.leaf_off = vec![1, 3, 4];
    assert!(matches!(
        rejects(f),
        TableError::BadOffsets {
            column: "leaf_offset",
            ..
        }
    ));
}

#[test]
fn rejects_tree_without_leaf() {
    let mut f = small(3, 1.0);
    f.leaf_off = vec![0, 4, 4];
    assert_eq!(rejects(f), TableError::BadTreeSize { tree: 1 });
}

#[test]
fn rejects_tree_without_node() {
    let mut f = small(3, 1.0);
    f.node.pop();
    f.node_off = vec![0, 5, 5];
    assert_eq!(rejects(f), TableError::BadTreeSize { tree: 1 });
}

#[test]
fn rejects_leaf_rows_with_one_output() {
    // One output keeps its values in the leaf nodes: a `leaf` column is an error.
    let mut f = small(1, 1.0);
    f.leaf = vec![1.0, 2.0, 3.0, 7.0];
    f.leaf_off = vec![0, 3, 4];
    let e = Forest::<Native>::new(parts(&f)).unwrap_err();
    assert_eq!(
        e,
        TableError::SizeMismatch {
            column: "leaf",
            expected: 0,
            found: 4
        }
    );
}

#[test]
fn rejects_right_child_out_of_range() {
    let mut f = small(3, 1.0);
    f.set(1, split(-1.0, 1, 3)); // children 4 and 5; node 5 is tree 1's
    assert_eq!(
        rejects(f),
        TableError::ChildOutOfRange {
            tree: 0,
            node: Some(1),
            child: 5
        }
    );
}

#[test]
fn rejects_left_child_out_of_range() {
    let mut f = small(3, 1.0);
    f.set(0, split(0.5, 0, 5)); // node 5 is tree 1's
    assert_eq!(
        rejects(f),
        TableError::ChildOutOfRange {
            tree: 0,
            node: Some(0),
            child: 5
        }
    );
}

#[test]
fn rejects_leaf_row_out_of_range() {
    let mut f = small(3, 1.0);
    f.set(3, leafn(3)); // row 3 is tree 1's
    assert_eq!(
        rejects(f),
        TableError::ChildOutOfRange {
            tree: 0,
            node: Some(3),
            child: LEAF | 3
        }
    );
}

#[test]
fn rejects_leaf_node_not_pointing_at_itself() {
    let mut f = small(3, 1.0);
    f.relink(2, |l| l | 1 << LINK_OFFSET_SHIFT); // distance 1
    assert_eq!(rejects(f), TableError::BadLeafNode { tree: 0, node: 2 });
}

#[test]
fn rejects_cycle() {
    // node 0's children are nodes 0 and 1: a self-loop. (A back edge to an
    // earlier node cannot be written: the distance is unsigned.)
    let mut f = small(3, 1.0);
    f.set(0, split(0.5, 0, 0));
    assert_eq!(rejects(f), TableError::Cyclic { tree: 0, node: 0 });
    let mut f = small(1, 1.0);
    f.set(1, split(-1.0, 1, 0));
    assert_eq!(rejects(f), TableError::Cyclic { tree: 0, node: 1 });
}

#[test]
fn rejects_shared_nodes() {
    // Nodes 1 and 2 both have children 3, 4: a DAG, not a tree.
    let mut f = small(3, 1.0);
    f.set(2, split(2.0, 2, 1));
    assert_eq!(rejects(f), TableError::NotATree { tree: 0 });
}

#[test]
fn rejects_feature_out_of_range() {
    let mut f = small(3, 1.0);
    f.relink(1, |l| l | 6); // 1 | 6 = 7
    assert_eq!(
        rejects(f),
        TableError::BadFeature {
            tree: 0,
            node: 1,
            feature: 7
        }
    );
}

#[test]
fn link_holds_the_largest_distance() {
    // A split whose children are MAX_LINK_OFFSET nodes after it is
    // accepted (the leaf nodes in between are unreachable, which the check
    // allows: it rejects sharing and depth, not unused nodes).
    let d = MAX_LINK_OFFSET as u16;
    assert_eq!(d, 8191);
    let n = MAX_LINK_OFFSET + 2;
    let mut node = vec![leafn(1.0f32.to_bits()); n];
    node[0] = split(0.0, 0, d);
    node[n - 1] = leafn(2.0f32.to_bits());
    let s = F {
        n_out: 1,
        c0: vec![0.0],
        node_off: vec![0, n as u32],
        leaf_off: vec![0, 0],
        node,
        leaf: vec![],
        weight: vec![1.0],
    };
    let f = Forest::<Native>::new(parts(&s)).unwrap();
    assert_eq!(f.depth(), 1);
    let m = Model::per_axis([f, f, f], Combine::Mean).unwrap();
    assert_eq!(m.predict(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap()[0], 2.0);
    assert_eq!(m.predict(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap()[0], 1.0);
}

#[test]
fn rejects_non_finite_threshold() {
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut f = small(3, 1.0);
        f.set(0, split(bad, 0, 1));
        assert_eq!(
            rejects(f),
            TableError::NonFiniteThreshold { tree: 0, node: 0 }
        );
    }
}

#[test]
fn rejects_non_finite_leaf() {
    let mut f = small(3, 1.0);
    f.leaf[3 * 2 + 1] = f32::NAN;
    assert_eq!(rejects(f), TableError::NonFiniteLeaf { leaf: 2 });
}

#[test]
fn rejects_non_finite_leaf_value_in_a_node() {
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut f = small(1, 1.0);
        f.set(4, leafn(bad.to_bits()));
        let b = encode(KIND_PER_AXIS, &[small(1, 1.0), f, small(1, 1.0)]);
        assert_eq!(
            load(&b).unwrap_err(),
            TableError::NonFiniteLeafNode { tree: 0, node: 4 }
        );
    }
}

#[test]
fn rejects_non_finite_weight_and_c0() {
    let mut f = small(3, 1.0);
    f.weight[4] = f32::INFINITY;
    assert_eq!(rejects(f), TableError::NonFiniteWeight { index: 4 });
    let mut f = small(3, 1.0);
    f.c0[2] = f32::NAN;
    assert_eq!(rejects(f), TableError::NonFiniteWeight { index: 8 });
}

#[test]
fn rejects_size_mismatch_in_static_form() {
    let s = small(3, 1.0);
    let short = &s.weight[..5];
    let e = Forest::<Native>::new(Parts {
        weight: short,
        ..parts(&s)
    })
    .unwrap_err();
    assert_eq!(
        e,
        TableError::SizeMismatch {
            column: "weight",
            expected: 6,
            found: 5
        }
    );
    assert!(e.to_string().contains("weight"));
}

#[test]
fn errors_say_what_and_where() {
    let mut f = small(3, 1.0);
    f.relink(1, |l| l | 7);
    let msg = rejects(f).to_string();
    assert!(
        msg.contains("tree 0") && msg.contains("node 1") && msg.contains("feature 7"),
        "{msg}"
    );
}
