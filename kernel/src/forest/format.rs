//! The loadable table file, version 4 (all integers and floats little-endian).
//! Older versions are refused: version 1 had separate
//! `feature`/`threshold`/`left`/`right` columns, version 2 packed splits
//! only, version 3 packed splits and leaf nodes into 8 bytes each with a
//! 24-bit absolute child index and every leaf value in the `leaf` column;
//! version 4 has 6-byte nodes, a 32-bit value and a 16-bit link (feature
//! and the child's distance from the node), and keeps a single-output
//! forest's leaf values in its leaf nodes (see [`table`](super::table)).
//!
//! ```text
//! header, 16 bytes:
//!   0  magic    b"TDFR"
//!   4  version  u16 = 4
//!   6  kind     u8: 1 = per-axis (3 forests, 1 output each), 2 = multi-output (1 forest, 3 outputs)
//!   7  reserved u8 = 0
//!   8  body_len u32: bytes after the header
//!  12  crc32    u32: CRC-32 (IEEE, as zlib.crc32) of the body
//! body: the forests one after another, each:
//!   n_trees u32, n_nodes u32, n_leaves u32 (rows of `leaf`; 0 for one output), n_outputs u32
//!   c0          f32 × n_outputs
//!   node_offset u32 × (n_trees + 1)
//!   leaf_offset u32 × (n_trees + 1)      (all 0 for one output)
//!   node        (value u32, link u16) × n_nodes, 6 bytes each
//!               value: threshold bits; leaf value bits (1 output) or leaf row
//!               link:  feature bits 0-2, child distance bits 3-15
//!   leaf        f32 × n_leaves × n_outputs
//!   weight      f32 × n_trees × n_outputs
//! ```
//!
//! [`Model::from_bytes`](super::Model::from_bytes) checks the header, the
//! checksum and every section once; the columns then read straight from the
//! buffer (no copy, no alignment requirement).
//!
//! This module is the layout only (constants and checksum); the reader that
//! checks a buffer against it is `load` (private), so the table module can
//! name the format's version without the two importing each other.

/// Magic bytes at the start of a table file.
pub const MAGIC: [u8; 4] = *b"TDFR";
/// The format version this kernel reads.
pub const VERSION: u16 = 4;
/// Header length in bytes.
pub const HEADER_LEN: usize = 16;
/// Kind byte: three single-output forests (x, y, z).
pub const KIND_PER_AXIS: u8 = 1;
/// Kind byte: one forest with three outputs.
pub const KIND_MULTI: u8 = 2;

/// CRC-32 (IEEE 802.3, reflected, as zlib's `crc32`), bitwise: run once at load.
pub fn crc32(data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            let mask = (crc & 1).wrapping_neg();
            crc = (crc >> 1) ^ (0xEDB8_8320 & mask);
        }
    }
    !crc
}
