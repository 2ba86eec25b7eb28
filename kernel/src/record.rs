//! A recorded session: what a kernel was configured with and every result
//! its HAL gave it (design §10, `tandem_hal::record`).
//!
//! Layout (all little-endian):
//!
//! ```text
//! magic  b"TNDMSES2"                      8 bytes
//! header length n                         u32
//! header  postcard(SessionHeader)         n bytes
//! crc32   CRC-32 (IEEE, as zlib.crc32) of the events   u32
//! events  (u16 length + postcard(Event))* to the end
//! ```
//!
//! [`parse`] checks the checksum, so a corrupted file is refused instead of
//! replayed (version 1 had none).
//!
//! A replay builds the kernel from the header (the gantry and the kernel
//! configuration; a forest follower is the shipped default model, named by
//! `KernelConfig::follower`), plays the events through
//! `tandem_hal::record::Player`, and compares the telemetry it publishes.

use crate::{ConfigError, Gantry, GantryConfig, Kernel, KernelConfig};

/// First bytes of a session file.
pub const SESSION_MAGIC: [u8; 8] = *b"TNDMSES2";

/// What the recorded kernel was built with.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SessionHeader {
    /// The kernel's configuration.
    pub kernel: KernelConfig,
    /// The gantry's configuration.
    pub gantry: GantryConfig,
    /// Ticks recorded.
    pub ticks: u32,
}

/// Why a session file was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum SessionError {
    /// It does not start with [`SESSION_MAGIC`].
    Magic,
    /// It ends inside the header.
    Truncated,
    /// The header does not decode.
    Header,
    /// The output buffer is too small.
    Full,
    /// The events' CRC-32 differs from the one in the file.
    Checksum,
}

impl core::fmt::Display for SessionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            SessionError::Magic => "not a tandem session (bad magic)",
            SessionError::Truncated => "truncated session header",
            SessionError::Header => "session header does not decode",
            SessionError::Full => "buffer too small",
            SessionError::Checksum => "the events' checksum does not match (a corrupted file)",
        })
    }
}

/// Split a session file into its header and its events.
pub fn parse(file: &[u8]) -> Result<(SessionHeader, &[u8]), SessionError> {
    let magic = file.get(..8).ok_or(SessionError::Truncated)?;
    if magic != SESSION_MAGIC {
        return Err(SessionError::Magic);
    }
    let len = file.get(8..12).ok_or(SessionError::Truncated)?;
    let n = u32::from_le_bytes([
        len.first().copied().unwrap_or(0),
        len.get(1).copied().unwrap_or(0),
        len.get(2).copied().unwrap_or(0),
        len.get(3).copied().unwrap_or(0),
    ]) as usize;
    let body = file.get(12..12 + n).ok_or(SessionError::Truncated)?;
    let header = postcard::from_bytes(body).map_err(|_| SessionError::Header)?;
    let crc = file.get(12 + n..16 + n).ok_or(SessionError::Truncated)?;
    let stored = u32::from_le_bytes([
        crc.first().copied().unwrap_or(0),
        crc.get(1).copied().unwrap_or(0),
        crc.get(2).copied().unwrap_or(0),
        crc.get(3).copied().unwrap_or(0),
    ]);
    let events = file.get(16 + n..).ok_or(SessionError::Truncated)?;
    if crate::forest::format::crc32(events) != stored {
        return Err(SessionError::Checksum);
    }
    Ok((header, events))
}

/// Write the CRC-32 of the events into a complete session file (after
/// [`write_header`] and the events): the file is then what [`parse`] takes.
pub fn seal(file: &mut [u8]) -> Result<(), SessionError> {
    let len = file.get(8..12).ok_or(SessionError::Truncated)?;
    let n = u32::from_le_bytes([
        len.first().copied().unwrap_or(0),
        len.get(1).copied().unwrap_or(0),
        len.get(2).copied().unwrap_or(0),
        len.get(3).copied().unwrap_or(0),
    ]) as usize;
    let crc = crate::forest::format::crc32(file.get(16 + n..).ok_or(SessionError::Truncated)?);
    file.get_mut(12 + n..16 + n)
        .ok_or(SessionError::Truncated)?
        .copy_from_slice(&crc.to_le_bytes());
    Ok(())
}

/// Write the magic, the length, the header and a zero checksum into `out`;
/// the number of bytes written (the events follow; [`seal`] then writes
/// the checksum).
pub fn write_header(header: &SessionHeader, out: &mut [u8]) -> Result<usize, SessionError> {
    let body = out.get_mut(12..).ok_or(SessionError::Full)?;
    let n = postcard::to_slice(header, body)
        .map_err(|_| SessionError::Full)?
        .len();
    let head = out.get_mut(..12).ok_or(SessionError::Full)?;
    let (magic, len) = head.split_at_mut(8);
    magic.copy_from_slice(&SESSION_MAGIC);
    len.copy_from_slice(
        &u32::try_from(n)
            .map_err(|_| SessionError::Full)?
            .to_le_bytes(),
    );
    out.get_mut(12 + n..16 + n)
        .ok_or(SessionError::Full)?
        .copy_from_slice(&[0; 4]);
    Ok(16 + n)
}

/// The kernel a session was recorded with (the forest follower, if the
/// configuration names one, is installed by the caller from the same
/// tables as the recording's).
pub fn kernel(header: &SessionHeader) -> Result<Kernel<Gantry, 4>, ConfigError> {
    Kernel::new(header.kernel, Gantry::new(header.gantry)?)
}
