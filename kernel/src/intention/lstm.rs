//! The LSTM intention classifier of seed 003 (§ "Operator intention
//! estimation"), evaluated from a flattened, checked weight table.
//!
//! Symbols: the input snapshot `h_t = (d_p, d_h, ‖F‖)` ([`Snapshot`]),
//! normalised as `x = (h_t − mean) · scale`; the hidden state `h` and the
//! cell `c` (H values each, zero at the start of a sequence); the gates in
//! Keras' order i (input), f (forget), c (candidate cell), o (output):
//!
//! ```text
//! z  = x·W + h·U + b                     (4H values, gate g at g·H … g·H+H−1)
//! i  = σ(z_i)   f = σ(z_f)   g = tanh(z_c)   o = σ(z_o)
//! c' = f ⊙ c + i ⊙ g        h' = o ⊙ tanh(c')
//! y  = softmax(h'·W_d + b_d)              (the four class probabilities)
//! ```
//!
//! σ is the logistic function. This is Keras 3's `LSTM` (activation tanh,
//! recurrent activation sigmoid) followed by a `Dense` softmax layer, the
//! network the paper trained (design §12).
//!
//! The table file ("TDLS", version 1, little-endian):
//!
//! ```text
//! header, 16 bytes:
//!   0  magic    b"TDLS"
//!   4  version  u16 = 1
//!   6  inputs   u8  = 3
//!   7  classes  u8  = 4
//!   8  hidden   u16, 1 ..= MAX_HIDDEN
//!  10  reserved u16 = 0
//!  12  crc32    u32: CRC-32 (IEEE, as zlib.crc32) of the body
//! body, f64 each:
//!   input_mean × 3, input_scale × 3,
//!   W × 3 × 4H (row-major), U × H × 4H (row-major), b × 4H,
//!   W_d × H × 4 (row-major), b_d × 4
//! ```
//!
//! [`Network::from_bytes`] checks the header, the exact length, the
//! checksum and that every weight is finite, once; the steps then read the
//! weights straight from the buffer (no copy, no alignment requirement), so
//! the same code runs on a table in flash (`include_bytes!`) and on one
//! loaded at run time.

use crate::forest::format::crc32;
use core::fmt;

/// Inputs per snapshot: d_p, d_h, ‖F‖.
pub const INPUTS: usize = 3;
/// Output classes (see [`Class`]).
pub const CLASSES: usize = 4;
/// Largest hidden layer a table may have (Table 1 of seed 003 goes to 24).
pub const MAX_HIDDEN: usize = 24;
/// Magic bytes of a table file.
pub const MAGIC: [u8; 4] = *b"TDLS";
/// The format version this kernel reads.
pub const VERSION: u16 = 1;
/// Header length in bytes.
pub const HEADER_LEN: usize = 16;

/// The four intention classes, in the network's output order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Class {
    /// Concorde (C): the guidance follows the trajectory.
    Concorde = 0,
    /// Deviation Concorde (D_C): the partner modifies the trajectory but
    /// keeps the target.
    DeviationConcorde = 1,
    /// Opposite (O): the guidance opposes the motion.
    Opposite = 2,
    /// Deviation Opposite (D_O): the partner deviates away from the target.
    DeviationOpposite = 3,
}

impl Class {
    /// Every class, in output order.
    pub const ALL: [Class; CLASSES] = [
        Class::Concorde,
        Class::DeviationConcorde,
        Class::Opposite,
        Class::DeviationOpposite,
    ];

    /// The output index.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// A short, stable name (`c`, `dc`, `o`, `do`).
    pub const fn name(self) -> &'static str {
        match self {
            Class::Concorde => "c",
            Class::DeviationConcorde => "dc",
            Class::Opposite => "o",
            Class::DeviationOpposite => "do",
        }
    }

    /// True for the two classes in which the partner keeps the target.
    pub const fn keeps_target(self) -> bool {
        matches!(self, Class::Concorde | Class::DeviationConcorde)
    }
}

/// One interaction snapshot, the network's input.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Snapshot {
    /// d_p: angle between the human force and the planned motion, rad, [0, π].
    pub angle: f64,
    /// d_h: distance from the end effector to the closest point of the
    /// candidate trajectory, m.
    pub distance: f64,
    /// ‖F‖: magnitude of the human force, N.
    pub force: f64,
}

impl Snapshot {
    /// The snapshot as the input vector.
    pub const fn to_array(&self) -> [f64; INPUTS] {
        [self.angle, self.distance, self.force]
    }
}

/// Why a table was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum TableError {
    /// Shorter than the header.
    TooShort,
    /// The magic bytes are not `TDLS`.
    BadMagic,
    /// Another format version.
    Version(u16),
    /// Another number of inputs or classes than 3 and 4.
    Shape {
        /// Inputs in the header.
        inputs: u8,
        /// Classes in the header.
        classes: u8,
    },
    /// A hidden size of 0 or above [`MAX_HIDDEN`].
    Hidden(u16),
    /// The reserved field is not zero.
    Reserved,
    /// The body is not the length the header's sizes give.
    Length {
        /// Bytes the sizes need after the header.
        expected: usize,
        /// Bytes there are.
        actual: usize,
    },
    /// The body's CRC-32 differs from the header's.
    Checksum {
        /// In the header.
        stored: u32,
        /// Of the body.
        computed: u32,
    },
    /// A weight (or a normalisation value) is NaN or infinite; the index is
    /// the f64's position in the body.
    NonFinite(usize),
}

impl fmt::Display for TableError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TableError::TooShort => write!(f, "shorter than the {HEADER_LEN}-byte header"),
            TableError::BadMagic => write!(f, "not an LSTM table (magic is not \"TDLS\")"),
            TableError::Version(v) => {
                write!(f, "format version {v}, this kernel reads version {VERSION}")
            }
            TableError::Shape { inputs, classes } => write!(
                f,
                "{inputs} inputs and {classes} classes, the classifier has {INPUTS} and {CLASSES}"
            ),
            TableError::Hidden(h) => write!(f, "hidden size {h}, must be 1 to {MAX_HIDDEN}"),
            TableError::Reserved => write!(f, "reserved header field is not zero"),
            TableError::Length { expected, actual } => write!(
                f,
                "body is {actual} bytes, the header's sizes need {expected}"
            ),
            TableError::Checksum { stored, computed } => write!(
                f,
                "checksum mismatch: header {stored:#010x}, body {computed:#010x}"
            ),
            TableError::NonFinite(i) => write!(f, "weight {i} of the body is not finite"),
        }
    }
}

/// Bytes of the body for hidden size `h`.
pub const fn body_len(h: usize) -> usize {
    8 * (2 * INPUTS + INPUTS * 4 * h + h * 4 * h + 4 * h + h * CLASSES + CLASSES)
}

/// A checked weight table (a view of the bytes).
#[derive(Debug, Clone, Copy)]
pub struct Network<'a> {
    hidden: usize,
    mean: [f64; INPUTS],
    scale: [f64; INPUTS],
    w: &'a [u8],
    u: &'a [u8],
    b: &'a [u8],
    wd: &'a [u8],
    bd: [f64; CLASSES],
}

fn le_f64(b: &[u8]) -> f64 {
    let mut a = [0u8; 8];
    for (d, s) in a.iter_mut().zip(b) {
        *d = *s;
    }
    f64::from_le_bytes(a)
}

/// Split `n` bytes off the front of `rest`.
fn take<'a>(rest: &mut &'a [u8], n: usize) -> &'a [u8] {
    let (head, tail) = rest.split_at_checked(n).unwrap_or((rest, &[]));
    *rest = tail;
    head
}

impl<'a> Network<'a> {
    /// Check a table file (see the [module documentation](self)).
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self, TableError> {
        let (header, body) = bytes
            .split_at_checked(HEADER_LEN)
            .ok_or(TableError::TooShort)?;
        let u16_at = |i: usize| {
            u16::from_le_bytes([
                header.get(i).copied().unwrap_or(0),
                header.get(i + 1).copied().unwrap_or(0),
            ])
        };
        if header.get(..4) != Some(&MAGIC[..]) {
            return Err(TableError::BadMagic);
        }
        let version = u16_at(4);
        if version != VERSION {
            return Err(TableError::Version(version));
        }
        let (inputs, classes) = (
            header.get(6).copied().unwrap_or(0),
            header.get(7).copied().unwrap_or(0),
        );
        if usize::from(inputs) != INPUTS || usize::from(classes) != CLASSES {
            return Err(TableError::Shape { inputs, classes });
        }
        let hidden = u16_at(8);
        if hidden == 0 || usize::from(hidden) > MAX_HIDDEN {
            return Err(TableError::Hidden(hidden));
        }
        if u16_at(10) != 0 {
            return Err(TableError::Reserved);
        }
        let h = usize::from(hidden);
        let expected = body_len(h);
        if body.len() != expected {
            return Err(TableError::Length {
                expected,
                actual: body.len(),
            });
        }
        let stored = u32::from(u16_at(12)) | u32::from(u16_at(14)) << 16;
        let computed = crc32(body);
        if stored != computed {
            return Err(TableError::Checksum { stored, computed });
        }
        if let Some(i) = body.chunks_exact(8).position(|c| !le_f64(c).is_finite()) {
            return Err(TableError::NonFinite(i));
        }
        let mut rest = body;
        let vec3 = |rest: &mut &'a [u8]| {
            let mut v = [0.0; INPUTS];
            for (d, c) in v.iter_mut().zip(take(rest, 8 * INPUTS).chunks_exact(8)) {
                *d = le_f64(c);
            }
            v
        };
        let mean = vec3(&mut rest);
        let scale = vec3(&mut rest);
        let w = take(&mut rest, 8 * INPUTS * 4 * h);
        let u = take(&mut rest, 8 * h * 4 * h);
        let b = take(&mut rest, 8 * 4 * h);
        let wd = take(&mut rest, 8 * h * CLASSES);
        let mut bd = [0.0; CLASSES];
        for (d, c) in bd
            .iter_mut()
            .zip(take(&mut rest, 8 * CLASSES).chunks_exact(8))
        {
            *d = le_f64(c);
        }
        Ok(Network {
            hidden: h,
            mean,
            scale,
            w,
            u,
            b,
            wd,
            bd,
        })
    }

    /// H, the hidden layer's size.
    pub const fn hidden(&self) -> usize {
        self.hidden
    }

    /// One step: advance `state` with snapshot `input` and return the four
    /// class probabilities (they sum to 1 up to rounding). A non-finite
    /// input is not advanced and gives `None`; the state is unchanged.
    pub fn step(&self, state: &mut State, input: &Snapshot) -> Option<[f64; CLASSES]> {
        let raw = input.to_array();
        if !raw.iter().all(|v| v.is_finite()) {
            return None;
        }
        let h = self.hidden;
        let mut x = [0.0; INPUTS];
        for ((x, r), (m, s)) in x
            .iter_mut()
            .zip(raw)
            .zip(self.mean.iter().zip(self.scale.iter()))
        {
            *x = (r - m) * s;
        }
        // z = b + x·W + h·U, accumulated row by row (rows are contiguous).
        let mut z = [0.0; 4 * MAX_HIDDEN];
        let z = z.get_mut(..4 * h)?;
        for (zj, c) in z.iter_mut().zip(self.b.chunks_exact(8)) {
            *zj = le_f64(c);
        }
        // (`max(1)`: h ≥ 1 was checked at load; a zero chunk size could panic.)
        let row = (8 * 4 * h).max(1);
        let rows = self
            .w
            .chunks_exact(row)
            .zip(x.iter())
            .chain(self.u.chunks_exact(row).zip(state.h.iter()));
        for (row, &xk) in rows {
            for (zj, c) in z.iter_mut().zip(row.chunks_exact(8)) {
                *zj += xk * le_f64(c);
            }
        }
        let (zi, rest) = z.split_at_checked(h)?;
        let (zf, rest) = rest.split_at_checked(h)?;
        let (zc, zo) = rest.split_at_checked(h)?;
        let mut h_new = [0.0; MAX_HIDDEN];
        for ((((c, hn), &i), &f), (&g, &o)) in state
            .c
            .iter_mut()
            .zip(h_new.iter_mut())
            .zip(zi)
            .zip(zf)
            .zip(zc.iter().zip(zo))
        {
            let c_new = sigmoid(f) * *c + sigmoid(i) * libm::tanh(g);
            *c = c_new;
            *hn = sigmoid(o) * libm::tanh(c_new);
        }
        state.h = h_new;
        // y = softmax(h'·W_d + b_d)
        let mut logits = self.bd;
        for (row, &hj) in self.wd.chunks_exact(8 * CLASSES).zip(state.h.iter()) {
            for (l, c) in logits.iter_mut().zip(row.chunks_exact(8)) {
                *l += hj * le_f64(c);
            }
        }
        let max = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut y = [0.0; CLASSES];
        let mut sum = 0.0;
        for (y, l) in y.iter_mut().zip(logits) {
            *y = libm::exp(l - max);
            sum += *y;
        }
        for y in y.iter_mut() {
            *y /= sum;
        }
        Some(y)
    }
}

/// The logistic function 1 / (1 + e^(−z)), without overflow for large |z|.
fn sigmoid(z: f64) -> f64 {
    if z >= 0.0 {
        1.0 / (1.0 + libm::exp(-z))
    } else {
        let e = libm::exp(z);
        e / (1.0 + e)
    }
}

/// One network's recurrent state (h, c); zero at the start of a sequence.
/// Entries beyond the network's hidden size stay zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    h: [f64; MAX_HIDDEN],
    c: [f64; MAX_HIDDEN],
}

impl Default for State {
    fn default() -> Self {
        State::new()
    }
}

impl State {
    /// The state at the start of a sequence.
    pub const fn new() -> Self {
        State {
            h: [0.0; MAX_HIDDEN],
            c: [0.0; MAX_HIDDEN],
        }
    }

    /// Back to the start of a sequence.
    pub fn reset(&mut self) {
        *self = State::new();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A table with hidden size `h` and weights from a small LCG.
    fn table(h: usize, seed: u64) -> [u8; HEADER_LEN + body_len(4)] {
        assert_eq!(h, 4);
        let mut out = [0u8; HEADER_LEN + body_len(4)];
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let n = body_len(h) / 8;
        for k in 0..n {
            let v = if k < 3 {
                0.1 * k as f64
            } else if k < 6 {
                1.0
            } else {
                next()
            };
            out[HEADER_LEN + 8 * k..HEADER_LEN + 8 * k + 8].copy_from_slice(&v.to_le_bytes());
        }
        out[..4].copy_from_slice(&MAGIC);
        out[4..6].copy_from_slice(&VERSION.to_le_bytes());
        out[6] = 3;
        out[7] = 4;
        out[8..10].copy_from_slice(&(h as u16).to_le_bytes());
        let crc = crc32(&out[HEADER_LEN..]);
        out[12..16].copy_from_slice(&crc.to_le_bytes());
        out
    }

    #[test]
    fn a_table_is_checked_once_and_every_fault_is_named() {
        let t = table(4, 1);
        assert_eq!(Network::from_bytes(&t).unwrap().hidden(), 4);
        assert_eq!(
            Network::from_bytes(&t[..10]).unwrap_err(),
            TableError::TooShort
        );
        let mut bad = t;
        bad[0] = b'X';
        assert_eq!(Network::from_bytes(&bad).unwrap_err(), TableError::BadMagic);
        let mut bad = t;
        bad[4] = 2;
        assert_eq!(
            Network::from_bytes(&bad).unwrap_err(),
            TableError::Version(2)
        );
        let mut bad = t;
        bad[6] = 5;
        assert!(matches!(
            Network::from_bytes(&bad),
            Err(TableError::Shape { inputs: 5, .. })
        ));
        let mut bad = t;
        bad[8] = 0;
        assert_eq!(
            Network::from_bytes(&bad).unwrap_err(),
            TableError::Hidden(0)
        );
        assert!(matches!(
            Network::from_bytes(&t[..t.len() - 8]),
            Err(TableError::Length { .. })
        ));
        let mut bad = t;
        bad[HEADER_LEN + 100] ^= 1;
        assert!(matches!(
            Network::from_bytes(&bad),
            Err(TableError::Checksum { .. })
        ));
        // A NaN with a matching checksum is still refused.
        let mut bad = t;
        bad[HEADER_LEN + 8 * 7..HEADER_LEN + 8 * 8].copy_from_slice(&f64::NAN.to_le_bytes());
        let crc = crc32(&bad[HEADER_LEN..]);
        bad[12..16].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(
            Network::from_bytes(&bad).unwrap_err(),
            TableError::NonFinite(7)
        );
    }

    /// The same step written out with explicit indices, as an independent
    /// reading of the equations in the module documentation (hidden size 4).
    #[allow(clippy::needless_range_loop)] // indices on purpose: the equations as written
    fn reference(t: &[u8], hs: &mut [f64; 4], cs: &mut [f64; 4], x: [f64; 3]) -> [f64; 4] {
        const H: usize = 4;
        let f = |k: usize| {
            f64::from_le_bytes(
                t[HEADER_LEN + 8 * k..HEADER_LEN + 8 * k + 8]
                    .try_into()
                    .unwrap(),
            )
        };
        let mut xn = [0.0; 3];
        for k in 0..3 {
            xn[k] = (x[k] - f(k)) * f(3 + k);
        }
        let w0 = 6;
        let u0 = w0 + 3 * 4 * H;
        let b0 = u0 + H * 4 * H;
        let d0 = b0 + 4 * H;
        let bd0 = d0 + H * 4;
        let mut z = [0.0; 4 * H];
        for j in 0..4 * H {
            z[j] = f(b0 + j);
            for k in 0..3 {
                z[j] += xn[k] * f(w0 + k * 4 * H + j);
            }
            for m in 0..H {
                z[j] += hs[m] * f(u0 + m * 4 * H + j);
            }
        }
        let sig = |v: f64| 1.0 / (1.0 + libm::exp(-v));
        for j in 0..H {
            cs[j] = sig(z[H + j]) * cs[j] + sig(z[j]) * libm::tanh(z[2 * H + j]);
            hs[j] = sig(z[3 * H + j]) * libm::tanh(cs[j]);
        }
        let mut e = [0.0; 4];
        for c in 0..4 {
            let mut l = f(bd0 + c);
            for j in 0..H {
                l += hs[j] * f(d0 + j * 4 + c);
            }
            e[c] = libm::exp(l);
        }
        let s: f64 = e.iter().sum();
        [e[0] / s, e[1] / s, e[2] / s, e[3] / s]
    }

    #[test]
    fn steps_match_the_equations_written_out() {
        let t = table(4, 7);
        let net = Network::from_bytes(&t).unwrap();
        let mut st = State::new();
        let (mut hs, mut cs) = ([0.0; 4], [0.0; 4]);
        for k in 0..200 {
            let x = [
                libm::fabs(libm::sin(k as f64 * 0.07)) * 3.0,
                0.01 * (k % 13) as f64,
                20.0 * libm::cos(k as f64 * 0.05),
            ];
            let snap = Snapshot {
                angle: x[0],
                distance: x[1],
                force: x[2],
            };
            let y = net.step(&mut st, &snap).unwrap();
            let r = reference(&t, &mut hs, &mut cs, x);
            for c in 0..4 {
                assert!((y[c] - r[c]).abs() < 1e-12, "step {k} class {c}");
            }
            assert!((y.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
        // A NaN input leaves the state alone.
        let before = st;
        assert!(net
            .step(
                &mut st,
                &Snapshot {
                    angle: f64::NAN,
                    ..Snapshot::default()
                }
            )
            .is_none());
        assert_eq!(st, before);
    }
}
