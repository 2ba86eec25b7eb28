//! Columns of the flattened tables: typed slices (`&'static` generated
//! source) or little-endian bytes (a loaded table file), behind one trait so
//! validation and inference are the same code for both forms.

use super::table::Node;
use core::marker::PhantomData;

/// A read-only column of `T`: bounds-checked access, nothing else.
pub trait Column<T>: Copy + core::fmt::Debug {
    /// Number of elements.
    fn len(&self) -> usize;
    /// True when the column has no element.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Element `i`, or `None` past the end.
    fn at(&self, i: usize) -> Option<T>;
}

impl<T: Copy + core::fmt::Debug> Column<T> for &[T] {
    #[inline(always)]
    fn len(&self) -> usize {
        <[T]>::len(self)
    }
    #[inline(always)]
    fn at(&self, i: usize) -> Option<T> {
        self.get(i).copied()
    }
}

/// A column of little-endian `T` stored in a byte slice (no alignment needed).
#[derive(Debug)]
pub struct Le<'a, T> {
    bytes: &'a [u8],
    _t: PhantomData<T>,
}

impl<T> Clone for Le<'_, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Le<'_, T> {}

impl<'a, T> Le<'a, T> {
    /// A column over `bytes` (its length must be a multiple of `size_of::<T>()`;
    /// a partial trailing element is ignored).
    pub const fn new(bytes: &'a [u8]) -> Self {
        Le {
            bytes,
            _t: PhantomData,
        }
    }
}

macro_rules! le_column {
    ($t:ty, $n:expr) => {
        impl Column<$t> for Le<'_, $t> {
            #[inline(always)]
            fn len(&self) -> usize {
                self.bytes.len() / $n
            }
            #[inline(always)]
            fn at(&self, i: usize) -> Option<$t> {
                let start = i.checked_mul($n)?;
                let s = self.bytes.get(start..start.checked_add($n)?)?;
                let mut b = [0u8; $n];
                b.copy_from_slice(s);
                Some(<$t>::from_le_bytes(b))
            }
        }
    };
}
le_column!(u32, 4);
le_column!(f32, 4);

impl Column<Node> for Le<'_, Node> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.bytes.len() / Node::BYTES
    }
    #[inline(always)]
    fn at(&self, i: usize) -> Option<Node> {
        let start = i.checked_mul(Node::BYTES)?;
        let s = self.bytes.get(start..start.checked_add(Node::BYTES)?)?;
        let mut b = [0u8; Node::BYTES];
        b.copy_from_slice(s);
        Some(Node::from_le_bytes(b))
    }
}

/// How a table stores its columns.
pub trait Repr<'a> {
    /// `u32` column (per-tree offsets).
    type U32: Column<u32>;
    /// Node column.
    type Node: Column<Node>;
    /// `f32` column (leaves, weights, `C_0`).
    type F32: Column<f32>;
}

/// Typed slices, e.g. `&'static` arrays generated as Rust source.
#[derive(Debug, Clone, Copy)]
pub enum Native {}
impl<'a> Repr<'a> for Native {
    type U32 = &'a [u32];
    type Node = &'a [Node];
    type F32 = &'a [f32];
}

/// Little-endian bytes of a loaded table file.
#[derive(Debug, Clone, Copy)]
pub enum LittleEndian {}
impl<'a> Repr<'a> for LittleEndian {
    type U32 = Le<'a, u32>;
    type Node = Le<'a, Node>;
    type F32 = Le<'a, f32>;
}
