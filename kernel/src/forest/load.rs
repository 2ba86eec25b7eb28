//! Reading a table file ([`format`](super::format)): the header check and
//! the cursor that views each forest's sections in place and checks them
//! ([`Forest::new`]).

use super::column::{Le, LittleEndian};
use super::format::{crc32, HEADER_LEN, KIND_MULTI, KIND_PER_AXIS, MAGIC, VERSION};
use super::table::{Forest, Node, Parts, TableError, MAX_OUTPUTS};

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    let s = b.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes([
        *s.first()?,
        *s.get(1)?,
        *s.get(2)?,
        *s.get(3)?,
    ]))
}

/// Check the header; return `(kind, body)`.
pub(super) fn header(bytes: &[u8]) -> Result<(u8, &[u8]), TableError> {
    if bytes.get(0..4) != Some(&MAGIC[..]) {
        return Err(TableError::BadMagic);
    }
    let version = match bytes.get(4..6) {
        Some(&[a, b]) => u16::from_le_bytes([a, b]),
        _ => return Err(TableError::BadMagic),
    };
    if version != VERSION {
        return Err(TableError::BadVersion { found: version });
    }
    let kind = bytes.get(6).copied().unwrap_or(0);
    if kind != KIND_PER_AXIS && kind != KIND_MULTI {
        return Err(TableError::BadKind { found: kind });
    }
    if let Some(found) = bytes.get(7).copied().filter(|b| *b != 0) {
        return Err(TableError::ReservedHeader { found });
    }
    let declared = u32_at(bytes, 8).ok_or(TableError::BadLength {
        declared: 0,
        actual: 0,
    })? as usize;
    let body = bytes.get(HEADER_LEN..).unwrap_or(&[]);
    if declared != body.len() {
        return Err(TableError::BadLength {
            declared,
            actual: body.len(),
        });
    }
    let expected = u32_at(bytes, 12).unwrap_or(0);
    let computed = crc32(body);
    if expected != computed {
        return Err(TableError::BadChecksum { expected, computed });
    }
    Ok((kind, body))
}

/// Cursor over the body.
pub(super) struct Reader<'a> {
    body: &'a [u8],
    pos: usize,
    forest: usize,
}

impl<'a> Reader<'a> {
    pub(super) fn new(body: &'a [u8]) -> Self {
        Reader {
            body,
            pos: 0,
            forest: 0,
        }
    }

    fn take(
        &mut self,
        section: &'static str,
        count: usize,
        size: usize,
    ) -> Result<&'a [u8], TableError> {
        let err = TableError::Truncated {
            forest: self.forest,
            section,
        };
        let len = count.checked_mul(size).ok_or(err)?;
        let end = self.pos.checked_add(len).ok_or(err)?;
        let s = self.body.get(self.pos..end).ok_or(err)?;
        self.pos = end;
        Ok(s)
    }

    fn count(&mut self, section: &'static str) -> Result<usize, TableError> {
        let s = self.take(section, 1, 4)?;
        Ok(u32_at(s, 0).unwrap_or(0) as usize)
    }

    /// Read and check the next forest.
    pub(super) fn forest(&mut self) -> Result<Forest<'a, LittleEndian>, TableError> {
        let n_trees = self.count("n_trees")?;
        let n_nodes = self.count("n_nodes")?;
        let n_leaves = self.count("n_leaves")?;
        let n_outputs = self.count("n_outputs")?;
        if n_outputs == 0 || n_outputs > MAX_OUTPUTS {
            return Err(TableError::BadOutputs { found: n_outputs });
        }
        let c0 = Le::new(self.take("c0", n_outputs, 4)?);
        let t1 = n_trees.checked_add(1).ok_or(TableError::NoTrees)?;
        let node_offset = Le::new(self.take("node_offset", t1, 4)?);
        let leaf_offset = Le::new(self.take("leaf_offset", t1, 4)?);
        let node = Le::new(self.take("node", n_nodes, Node::BYTES)?);
        let n_leaf_values = n_leaves
            .checked_mul(n_outputs)
            .ok_or(TableError::Truncated {
                forest: self.forest,
                section: "leaf",
            })?;
        let leaf = Le::new(self.take("leaf", n_leaf_values, 4)?);
        let n_weights = n_trees
            .checked_mul(n_outputs)
            .ok_or(TableError::Truncated {
                forest: self.forest,
                section: "weight",
            })?;
        let weight = Le::new(self.take("weight", n_weights, 4)?);
        self.forest += 1;
        Forest::new(Parts {
            n_outputs,
            node_offset,
            leaf_offset,
            node,
            leaf,
            weight,
            c0,
        })
    }

    /// Fail if bytes remain.
    pub(super) fn finish(&self) -> Result<(), TableError> {
        match self.body.len() - self.pos.min(self.body.len()) {
            0 => Ok(()),
            count => Err(TableError::TrailingBytes { count }),
        }
    }
}
