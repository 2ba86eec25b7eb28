//! Error classification shared by every HAL trait.

/// What went wrong, independent of the implementation (the embedded-hal
/// `ErrorKind` pattern). Implementations map their own errors onto it so the
/// kernel can react without knowing the concrete type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum ErrorKind {
    /// No data was available when it was needed (deadline missed).
    Timeout,
    /// The peer (process, node, device) is gone or not connected.
    Disconnected,
    /// Data arrived but could not be decoded or failed validation.
    Malformed,
    /// A transmit queue or buffer is full; the data was dropped, not queued.
    Overflow,
    /// The device reports a fault of its own (e.g. CAN bus-off, drive fault).
    Device,
    /// The request is not supported by this implementation.
    Unsupported,
    /// Anything else.
    Other,
}

impl ErrorKind {
    /// A short, stable name for logs and telemetry.
    pub const fn name(self) -> &'static str {
        match self {
            ErrorKind::Timeout => "timeout",
            ErrorKind::Disconnected => "disconnected",
            ErrorKind::Malformed => "malformed",
            ErrorKind::Overflow => "overflow",
            ErrorKind::Device => "device",
            ErrorKind::Unsupported => "unsupported",
            ErrorKind::Other => "other",
        }
    }
}

impl core::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// An error returned by a HAL implementation.
pub trait Error: core::fmt::Debug {
    /// The implementation-independent classification of this error.
    fn kind(&self) -> ErrorKind;
}

impl Error for ErrorKind {
    fn kind(&self) -> ErrorKind {
        *self
    }
}

impl Error for core::convert::Infallible {
    fn kind(&self) -> ErrorKind {
        match *self {}
    }
}
