//! The CiA 301 SDO protocol: the default SDO's requests and responses
//! (expedited and segmented upload and download, abort) and a server state
//! machine over any [`Dictionary`]. Fixed-size, no allocation.
//!
//! Frames are classic, 8 bytes: a request travels on COB-ID
//! [`COB_SDO_RX`]` + node` (client → server), a response on
//! [`COB_SDO_TX`]` + node`. Byte 0 is the command specifier, bytes 1–2 the
//! index (little-endian) and byte 3 the sub-index of an initiate or abort
//! frame. Block transfer is not supported: a block request is answered
//! with the abort [`AbortCode::COMMAND`].
//!
//! The [`Server`] transfers values of up to [`MAX_VALUE`] bytes: at most 4
//! expedited, longer ones segmented (7 bytes per segment, with the toggle
//! bit checked). A segmented transfer the client does not continue within
//! the server's timeout is aborted with [`AbortCode::TIMEOUT`] by
//! [`Server::poll`].

/// Function code of the default SDO's server → client frames (+ node id).
pub const COB_SDO_TX: u16 = 0x580;
/// Function code of the default SDO's client → server frames (+ node id).
pub const COB_SDO_RX: u16 = 0x600;
/// Payload bytes of every SDO frame.
pub const SDO_LEN: usize = 8;
/// The longest value the [`Server`] uploads or downloads, bytes.
pub const MAX_VALUE: usize = 64;

/// A CiA 301 SDO abort code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AbortCode(pub u32);

impl AbortCode {
    /// Toggle bit not alternated.
    pub const TOGGLE: AbortCode = AbortCode(0x0503_0000);
    /// SDO protocol timed out.
    pub const TIMEOUT: AbortCode = AbortCode(0x0504_0000);
    /// Client/server command specifier not valid or unknown.
    pub const COMMAND: AbortCode = AbortCode(0x0504_0001);
    /// Out of memory (the value is longer than the server's buffer).
    pub const OUT_OF_MEMORY: AbortCode = AbortCode(0x0504_0005);
    /// Unsupported access to an object.
    pub const UNSUPPORTED_ACCESS: AbortCode = AbortCode(0x0601_0000);
    /// Attempt to read a write-only object.
    pub const WRITE_ONLY: AbortCode = AbortCode(0x0601_0001);
    /// Attempt to write a read-only object.
    pub const READ_ONLY: AbortCode = AbortCode(0x0601_0002);
    /// Object does not exist in the object dictionary.
    pub const NO_OBJECT: AbortCode = AbortCode(0x0602_0000);
    /// Object cannot be mapped to the PDO.
    pub const NOT_MAPPABLE: AbortCode = AbortCode(0x0604_0041);
    /// The number and length of the objects to be mapped would exceed the PDO length.
    pub const PDO_LENGTH: AbortCode = AbortCode(0x0604_0042);
    /// General parameter incompatibility reason.
    pub const INCOMPATIBLE: AbortCode = AbortCode(0x0604_0043);
    /// Data type does not match, length of service parameter does not match.
    pub const LENGTH_MISMATCH: AbortCode = AbortCode(0x0607_0010);
    /// Data type does not match, length of service parameter too high.
    pub const LENGTH_TOO_HIGH: AbortCode = AbortCode(0x0607_0012);
    /// Data type does not match, length of service parameter too low.
    pub const LENGTH_TOO_LOW: AbortCode = AbortCode(0x0607_0013);
    /// Sub-index does not exist.
    pub const NO_SUBINDEX: AbortCode = AbortCode(0x0609_0011);
    /// Invalid value for parameter (download only).
    pub const INVALID_VALUE: AbortCode = AbortCode(0x0609_0030);
    /// Value of parameter written too high.
    pub const VALUE_TOO_HIGH: AbortCode = AbortCode(0x0609_0031);
    /// Value of parameter written too low.
    pub const VALUE_TOO_LOW: AbortCode = AbortCode(0x0609_0032);
    /// Maximum value is less than minimum value.
    pub const MAX_BELOW_MIN: AbortCode = AbortCode(0x0609_0036);
    /// General error.
    pub const GENERAL: AbortCode = AbortCode(0x0800_0000);
    /// Data cannot be transferred or stored because of the present device state.
    pub const DEVICE_STATE: AbortCode = AbortCode(0x0800_0022);

    /// A short name of the code (`"unknown"` for codes not listed here).
    pub const fn name(self) -> &'static str {
        match self.0 {
            0x0503_0000 => "toggle-bit",
            0x0504_0000 => "timeout",
            0x0504_0001 => "unknown-command",
            0x0504_0005 => "out-of-memory",
            0x0601_0000 => "unsupported-access",
            0x0601_0001 => "write-only",
            0x0601_0002 => "read-only",
            0x0602_0000 => "no-object",
            0x0604_0041 => "not-mappable",
            0x0604_0042 => "pdo-length",
            0x0604_0043 => "incompatible",
            0x0607_0010 => "length-mismatch",
            0x0607_0012 => "length-too-high",
            0x0607_0013 => "length-too-low",
            0x0609_0011 => "no-subindex",
            0x0609_0030 => "invalid-value",
            0x0609_0031 => "value-too-high",
            0x0609_0032 => "value-too-low",
            0x0609_0036 => "max-below-min",
            0x0800_0000 => "general",
            0x0800_0022 => "device-state",
            _ => "unknown",
        }
    }
}

impl core::fmt::Display for AbortCode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "SDO abort {:#010x} ({})", self.0, self.name())
    }
}

/// A frame that is no SDO request or response this codec knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct UnknownCommand(pub u8);

/// A client → server SDO frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Request {
    /// Initiate download (write). `data` of `len` bytes is the value of an
    /// expedited transfer (`len` = 0: segmented, `size` the announced length
    /// if any).
    InitiateDownload {
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
        /// Expedited value (`len` bytes of it).
        data: [u8; 4],
        /// Bytes of `data` used; 0 for a segmented download.
        len: u8,
        /// Announced length of a segmented download (or of an expedited one).
        size: Option<u32>,
    },
    /// A segment of a segmented download.
    DownloadSegment {
        /// Toggle bit.
        toggle: bool,
        /// Segment data (`len` bytes of it).
        data: [u8; 7],
        /// Bytes of `data` used (0…7).
        len: u8,
        /// No more segments follow.
        last: bool,
    },
    /// Initiate upload (read).
    InitiateUpload {
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
    },
    /// Request the next segment of a segmented upload.
    UploadSegment {
        /// Toggle bit.
        toggle: bool,
    },
    /// The client aborts the transfer.
    Abort {
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
        /// Reason.
        code: AbortCode,
    },
}

/// A server → client SDO frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Response {
    /// Expedited upload: the value in the initiate response.
    UploadExpedited {
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
        /// Value (`len` bytes of it).
        data: [u8; 4],
        /// Bytes used (1…4).
        len: u8,
    },
    /// Segmented upload follows; `size` bytes in total.
    UploadSegmented {
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
        /// Length of the value.
        size: u32,
    },
    /// A segment of a segmented upload.
    UploadSegment {
        /// Toggle bit.
        toggle: bool,
        /// Segment data (`len` bytes of it).
        data: [u8; 7],
        /// Bytes used (0…7).
        len: u8,
        /// The last segment.
        last: bool,
    },
    /// Download initiated (or, expedited, done).
    DownloadInitiated {
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
    },
    /// A download segment was taken.
    DownloadSegment {
        /// Toggle bit of the segment it confirms.
        toggle: bool,
    },
    /// The server aborts the transfer.
    Abort {
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
        /// Reason.
        code: AbortCode,
    },
}

fn multiplexer(d: &[u8; 8]) -> (u16, u8) {
    (u16::from_le_bytes([d[1], d[2]]), d[3])
}

fn put_multiplexer(d: &mut [u8; 8], index: u16, sub: u8) {
    let [lo, hi] = index.to_le_bytes();
    d[1] = lo;
    d[2] = hi;
    d[3] = sub;
}

fn tail4(d: &[u8; 8]) -> [u8; 4] {
    [d[4], d[5], d[6], d[7]]
}

fn tail7(d: &[u8; 8]) -> [u8; 7] {
    [d[1], d[2], d[3], d[4], d[5], d[6], d[7]]
}

fn put_tail7(d: &mut [u8; 8], data: &[u8; 7]) {
    let [a, b, c, e, f, g, h] = *data;
    d[1] = a;
    d[2] = b;
    d[3] = c;
    d[4] = e;
    d[5] = f;
    d[6] = g;
    d[7] = h;
}

fn put_tail4(d: &mut [u8; 8], data: &[u8; 4]) {
    let [a, b, c, e] = *data;
    d[4] = a;
    d[5] = b;
    d[6] = c;
    d[7] = e;
}

impl Request {
    /// Decode a request frame.
    pub fn decode(d: &[u8; 8]) -> Result<Request, UnknownCommand> {
        let cs = d[0];
        let (index, sub) = multiplexer(d);
        Ok(match cs >> 5 {
            0 => Request::DownloadSegment {
                toggle: cs & 0x10 != 0,
                data: tail7(d),
                len: 7 - ((cs >> 1) & 0x07),
                last: cs & 0x01 != 0,
            },
            1 => {
                let expedited = cs & 0x02 != 0;
                let sized = cs & 0x01 != 0;
                let (len, size) = match (expedited, sized) {
                    (true, true) => {
                        let len = 4 - ((cs >> 2) & 0x03);
                        (len, Some(u32::from(len)))
                    }
                    // Expedited without a size: "unspecified number of bytes", taken as 4.
                    (true, false) => (4, None),
                    (false, true) => (0, Some(u32::from_le_bytes(tail4(d)))),
                    (false, false) => (0, None),
                };
                Request::InitiateDownload {
                    index,
                    sub,
                    data: if expedited { tail4(d) } else { [0; 4] },
                    len,
                    size,
                }
            }
            2 => Request::InitiateUpload { index, sub },
            3 => Request::UploadSegment {
                toggle: cs & 0x10 != 0,
            },
            4 => Request::Abort {
                index,
                sub,
                code: AbortCode(u32::from_le_bytes(tail4(d))),
            },
            _ => return Err(UnknownCommand(cs)),
        })
    }

    /// Encode into a frame's 8 bytes.
    pub fn encode(&self) -> [u8; 8] {
        let mut d = [0u8; 8];
        match *self {
            Request::InitiateDownload {
                index,
                sub,
                data,
                len,
                size,
            } => {
                put_multiplexer(&mut d, index, sub);
                if len > 0 {
                    let n = 4 - len.min(4);
                    d[0] = 0x20 | (n << 2) | 0x03;
                    put_tail4(&mut d, &data);
                } else if let Some(s) = size {
                    d[0] = 0x21;
                    put_tail4(&mut d, &s.to_le_bytes());
                } else {
                    d[0] = 0x20;
                }
            }
            Request::DownloadSegment {
                toggle,
                data,
                len,
                last,
            } => {
                d[0] = (u8::from(toggle) << 4) | ((7 - len.min(7)) << 1) | u8::from(last);
                put_tail7(&mut d, &data);
            }
            Request::InitiateUpload { index, sub } => {
                d[0] = 0x40;
                put_multiplexer(&mut d, index, sub);
            }
            Request::UploadSegment { toggle } => d[0] = 0x60 | (u8::from(toggle) << 4),
            Request::Abort { index, sub, code } => {
                d[0] = 0x80;
                put_multiplexer(&mut d, index, sub);
                put_tail4(&mut d, &code.0.to_le_bytes());
            }
        }
        d
    }

    /// An expedited download of `value` (1…4 bytes; longer values are cut to 4).
    pub fn expedited_download(index: u16, sub: u8, value: &[u8]) -> Request {
        let mut data = [0u8; 4];
        let len = value.len().min(4);
        for (dst, src) in data.iter_mut().zip(value) {
            *dst = *src;
        }
        Request::InitiateDownload {
            index,
            sub,
            data,
            len: len as u8,
            size: Some(len as u32),
        }
    }
}

impl Response {
    /// Decode a response frame.
    pub fn decode(d: &[u8; 8]) -> Result<Response, UnknownCommand> {
        let cs = d[0];
        let (index, sub) = multiplexer(d);
        Ok(match cs >> 5 {
            0 => Response::UploadSegment {
                toggle: cs & 0x10 != 0,
                data: tail7(d),
                len: 7 - ((cs >> 1) & 0x07),
                last: cs & 0x01 != 0,
            },
            1 => Response::DownloadSegment {
                toggle: cs & 0x10 != 0,
            },
            2 => match (cs & 0x02 != 0, cs & 0x01 != 0) {
                (true, sized) => Response::UploadExpedited {
                    index,
                    sub,
                    data: tail4(d),
                    len: if sized { 4 - ((cs >> 2) & 0x03) } else { 4 },
                },
                (false, _) => Response::UploadSegmented {
                    index,
                    sub,
                    size: u32::from_le_bytes(tail4(d)),
                },
            },
            3 => Response::DownloadInitiated { index, sub },
            4 => Response::Abort {
                index,
                sub,
                code: AbortCode(u32::from_le_bytes(tail4(d))),
            },
            _ => return Err(UnknownCommand(cs)),
        })
    }

    /// Encode into a frame's 8 bytes.
    pub fn encode(&self) -> [u8; 8] {
        let mut d = [0u8; 8];
        match *self {
            Response::UploadExpedited {
                index,
                sub,
                data,
                len,
            } => {
                let n = 4 - len.clamp(1, 4);
                d[0] = 0x40 | (n << 2) | 0x03;
                put_multiplexer(&mut d, index, sub);
                put_tail4(&mut d, &data);
            }
            Response::UploadSegmented { index, sub, size } => {
                d[0] = 0x41;
                put_multiplexer(&mut d, index, sub);
                put_tail4(&mut d, &size.to_le_bytes());
            }
            Response::UploadSegment {
                toggle,
                data,
                len,
                last,
            } => {
                d[0] = (u8::from(toggle) << 4) | ((7 - len.min(7)) << 1) | u8::from(last);
                put_tail7(&mut d, &data);
            }
            Response::DownloadInitiated { index, sub } => {
                d[0] = 0x60;
                put_multiplexer(&mut d, index, sub);
            }
            Response::DownloadSegment { toggle } => d[0] = 0x20 | (u8::from(toggle) << 4),
            Response::Abort { index, sub, code } => {
                d[0] = 0x80;
                put_multiplexer(&mut d, index, sub);
                put_tail4(&mut d, &code.0.to_le_bytes());
            }
        }
        d
    }
}

/// The object dictionary an SDO [`Server`] serves.
pub trait Dictionary {
    /// Read object `index`:`sub` into `buf`; the number of bytes written.
    fn read(&mut self, index: u16, sub: u8, buf: &mut [u8; MAX_VALUE]) -> Result<usize, AbortCode>;
    /// Before a segmented download: may `index`:`sub` be written with a
    /// value of `len` bytes (`None`: not announced)? Exists, is writable,
    /// the length fits.
    fn check_write(&mut self, index: u16, sub: u8, len: Option<usize>) -> Result<(), AbortCode>;
    /// Write `data` to `index`:`sub` (range and state checks included).
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode>;
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Idle,
    Upload {
        index: u16,
        sub: u8,
        buf: [u8; MAX_VALUE],
        len: usize,
        pos: usize,
        toggle: bool,
        since_us: u64,
    },
    Download {
        index: u16,
        sub: u8,
        buf: [u8; MAX_VALUE],
        len: usize,
        size: Option<usize>,
        toggle: bool,
        since_us: u64,
    },
}

/// The default SDO server of one node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Server {
    state: State,
    timeout_us: u64,
}

impl Server {
    /// A server that aborts a segmented transfer the client leaves for
    /// longer than `timeout_us` µs.
    pub const fn new(timeout_us: u64) -> Server {
        Server {
            state: State::Idle,
            timeout_us,
        }
    }

    /// Drop any transfer in progress (NMT reset communication).
    pub fn reset(&mut self) {
        self.state = State::Idle;
    }

    /// A segmented transfer is in progress.
    pub fn busy(&self) -> bool {
        self.state != State::Idle
    }

    /// The abort of a segmented transfer that timed out at `now_us`, if any.
    pub fn poll(&mut self, now_us: u64) -> Option<Response> {
        let (index, sub, since) = match self.state {
            State::Idle => return None,
            State::Upload {
                index,
                sub,
                since_us,
                ..
            }
            | State::Download {
                index,
                sub,
                since_us,
                ..
            } => (index, sub, since_us),
        };
        if now_us.saturating_sub(since) > self.timeout_us {
            self.state = State::Idle;
            return Some(Response::Abort {
                index,
                sub,
                code: AbortCode::TIMEOUT,
            });
        }
        None
    }

    /// Answer one request frame at time `now_us` (µs, any monotonic
    /// origin); `None` when no answer is due (a client abort).
    pub fn handle(
        &mut self,
        frame: &[u8; 8],
        dict: &mut dyn Dictionary,
        now_us: u64,
    ) -> Option<Response> {
        let abort = |index, sub, code| Some(Response::Abort { index, sub, code });
        let request = match Request::decode(frame) {
            Ok(r) => r,
            Err(_) => {
                self.state = State::Idle;
                let (index, sub) = multiplexer(frame);
                return abort(index, sub, AbortCode::COMMAND);
            }
        };
        match request {
            Request::Abort { .. } => {
                self.state = State::Idle;
                None
            }
            Request::InitiateUpload { index, sub } => {
                self.state = State::Idle;
                let mut buf = [0u8; MAX_VALUE];
                match dict.read(index, sub, &mut buf) {
                    Err(code) => abort(index, sub, code),
                    Ok(len) if len <= 4 => {
                        let mut data = [0u8; 4];
                        for (d, s) in data.iter_mut().zip(buf.iter().take(len)) {
                            *d = *s;
                        }
                        Some(Response::UploadExpedited {
                            index,
                            sub,
                            data,
                            len: len.max(1) as u8,
                        })
                    }
                    Ok(len) => {
                        let len = len.min(MAX_VALUE);
                        self.state = State::Upload {
                            index,
                            sub,
                            buf,
                            len,
                            pos: 0,
                            toggle: false,
                            since_us: now_us,
                        };
                        Some(Response::UploadSegmented {
                            index,
                            sub,
                            size: len as u32,
                        })
                    }
                }
            }
            Request::UploadSegment { toggle } => {
                let State::Upload {
                    index,
                    sub,
                    buf,
                    len,
                    pos,
                    toggle: expected,
                    ..
                } = self.state
                else {
                    return abort(0, 0, AbortCode::COMMAND);
                };
                if toggle != expected {
                    self.state = State::Idle;
                    return abort(index, sub, AbortCode::TOGGLE);
                }
                let mut data = [0u8; 7];
                let chunk = buf.get(pos..len).unwrap_or(&[]);
                let n = chunk.len().min(7);
                for (d, s) in data.iter_mut().zip(chunk) {
                    *d = *s;
                }
                let last = pos + n >= len;
                self.state = if last {
                    State::Idle
                } else {
                    State::Upload {
                        index,
                        sub,
                        buf,
                        len,
                        pos: pos + n,
                        toggle: !toggle,
                        since_us: now_us,
                    }
                };
                Some(Response::UploadSegment {
                    toggle,
                    data,
                    len: n as u8,
                    last,
                })
            }
            Request::InitiateDownload {
                index,
                sub,
                data,
                len,
                size,
            } => {
                self.state = State::Idle;
                if len > 0 {
                    let value = data.get(..usize::from(len)).unwrap_or(&[]);
                    return match dict.write(index, sub, value) {
                        Ok(()) => Some(Response::DownloadInitiated { index, sub }),
                        Err(code) => abort(index, sub, code),
                    };
                }
                let size = size.map(|s| s as usize);
                if size.is_some_and(|s| s > MAX_VALUE) {
                    return abort(index, sub, AbortCode::OUT_OF_MEMORY);
                }
                if let Err(code) = dict.check_write(index, sub, size) {
                    return abort(index, sub, code);
                }
                self.state = State::Download {
                    index,
                    sub,
                    buf: [0; MAX_VALUE],
                    len: 0,
                    size,
                    toggle: false,
                    since_us: now_us,
                };
                Some(Response::DownloadInitiated { index, sub })
            }
            Request::DownloadSegment {
                toggle,
                data,
                len: n,
                last,
            } => {
                let State::Download {
                    index,
                    sub,
                    mut buf,
                    len,
                    size,
                    toggle: expected,
                    ..
                } = self.state
                else {
                    return abort(0, 0, AbortCode::COMMAND);
                };
                if toggle != expected {
                    self.state = State::Idle;
                    return abort(index, sub, AbortCode::TOGGLE);
                }
                let n = usize::from(n);
                let end = len + n;
                let Some(dst) = buf.get_mut(len..end) else {
                    self.state = State::Idle;
                    return abort(index, sub, AbortCode::OUT_OF_MEMORY);
                };
                for (d, s) in dst.iter_mut().zip(data.iter()) {
                    *d = *s;
                }
                if size.is_some_and(|s| end > s) {
                    self.state = State::Idle;
                    return abort(index, sub, AbortCode::LENGTH_TOO_HIGH);
                }
                if !last {
                    self.state = State::Download {
                        index,
                        sub,
                        buf,
                        len: end,
                        size,
                        toggle: !toggle,
                        since_us: now_us,
                    };
                    return Some(Response::DownloadSegment { toggle });
                }
                self.state = State::Idle;
                if size.is_some_and(|s| end != s) {
                    return abort(index, sub, AbortCode::LENGTH_MISMATCH);
                }
                match dict.write(index, sub, buf.get(..end).unwrap_or(&[])) {
                    Ok(()) => Some(Response::DownloadSegment { toggle }),
                    Err(code) => abort(index, sub, code),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 0x1000 ro u32, 0x2000 rw u32, 0x2001 wo u16, 0x1008 ro string (11 bytes), 0x2002 rw 20 bytes.
    struct Od {
        value: u32,
        wo: u16,
        long: [u8; 20],
    }

    impl Dictionary for Od {
        fn read(
            &mut self,
            index: u16,
            sub: u8,
            buf: &mut [u8; MAX_VALUE],
        ) -> Result<usize, AbortCode> {
            let src: &[u8] = match (index, sub) {
                (0x1000, 0) => &0x0002_0192u32.to_le_bytes(),
                (0x2000, 0) => &self.value.to_le_bytes(),
                (0x2001, 0) => return Err(AbortCode::WRITE_ONLY),
                (0x1008, 0) => b"tandem axis",
                (0x2002, 0) => &self.long,
                (0x1000 | 0x2000 | 0x2001 | 0x1008 | 0x2002, _) => {
                    return Err(AbortCode::NO_SUBINDEX)
                }
                _ => return Err(AbortCode::NO_OBJECT),
            };
            buf[..src.len()].copy_from_slice(src);
            Ok(src.len())
        }
        fn check_write(
            &mut self,
            index: u16,
            sub: u8,
            len: Option<usize>,
        ) -> Result<(), AbortCode> {
            let want = match (index, sub) {
                (0x1000 | 0x1008, 0) => return Err(AbortCode::READ_ONLY),
                (0x2000, 0) => 4,
                (0x2001, 0) => 2,
                (0x2002, 0) => 20,
                _ => return Err(AbortCode::NO_OBJECT),
            };
            match len {
                Some(l) if l > want => Err(AbortCode::LENGTH_TOO_HIGH),
                Some(l) if l < want => Err(AbortCode::LENGTH_TOO_LOW),
                _ => Ok(()),
            }
        }
        fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
            self.check_write(index, sub, Some(data.len()))?;
            match index {
                0x2000 => {
                    let v = u32::from_le_bytes(data.try_into().unwrap());
                    if v > 1000 {
                        return Err(AbortCode::VALUE_TOO_HIGH);
                    }
                    self.value = v;
                }
                0x2001 => self.wo = u16::from_le_bytes(data.try_into().unwrap()),
                _ => self.long.copy_from_slice(data),
            }
            Ok(())
        }
    }

    fn od() -> Od {
        Od {
            value: 7,
            wo: 0,
            long: [0; 20],
        }
    }

    fn ask(s: &mut Server, od: &mut Od, r: Request) -> Option<Response> {
        // Every request and response round-trips through its 8 bytes.
        assert_eq!(Request::decode(&r.encode()), Ok(r));
        let resp = s.handle(&r.encode(), od, 0);
        if let Some(x) = resp {
            assert_eq!(Response::decode(&x.encode()), Ok(x));
        }
        resp
    }

    fn aborted(r: Option<Response>) -> Option<AbortCode> {
        match r {
            Some(Response::Abort { code, .. }) => Some(code),
            _ => None,
        }
    }

    #[test]
    fn expedited_upload_and_download() {
        let (mut s, mut od) = (Server::new(1000), od());
        let r = ask(
            &mut s,
            &mut od,
            Request::InitiateUpload {
                index: 0x1000,
                sub: 0,
            },
        );
        assert_eq!(
            r,
            Some(Response::UploadExpedited {
                index: 0x1000,
                sub: 0,
                data: [0x92, 0x01, 0x02, 0x00],
                len: 4
            })
        );
        // The wire bytes of CiA 301: 0x43 = expedited, size indicated, 4 bytes.
        assert_eq!(
            r.unwrap().encode(),
            [0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00]
        );
        let w = Request::expedited_download(0x2000, 0, &500u32.to_le_bytes());
        assert_eq!(w.encode()[0], 0x23);
        assert_eq!(
            ask(&mut s, &mut od, w),
            Some(Response::DownloadInitiated {
                index: 0x2000,
                sub: 0
            })
        );
        assert_eq!(od.value, 500);
        let w = Request::expedited_download(0x2001, 0, &0xBEEFu16.to_le_bytes());
        assert_eq!(w.encode()[0], 0x2B);
        assert!(ask(&mut s, &mut od, w).is_some());
        assert_eq!(od.wo, 0xBEEF);
        assert!(!s.busy());
    }

    #[test]
    fn abort_codes() {
        let (mut s, mut od) = (Server::new(1000), od());
        let up = |index, sub| Request::InitiateUpload { index, sub };
        assert_eq!(
            aborted(ask(&mut s, &mut od, up(0x3000, 0))),
            Some(AbortCode::NO_OBJECT)
        );
        assert_eq!(
            aborted(ask(&mut s, &mut od, up(0x1000, 1))),
            Some(AbortCode::NO_SUBINDEX)
        );
        assert_eq!(
            aborted(ask(&mut s, &mut od, up(0x2001, 0))),
            Some(AbortCode::WRITE_ONLY)
        );
        let dl = |i, v: &[u8]| Request::expedited_download(i, 0, v);
        assert_eq!(
            aborted(ask(&mut s, &mut od, dl(0x1000, &[1, 2, 3, 4]))),
            Some(AbortCode::READ_ONLY)
        );
        assert_eq!(
            aborted(ask(&mut s, &mut od, dl(0x2000, &[1, 2]))),
            Some(AbortCode::LENGTH_TOO_LOW)
        );
        assert_eq!(
            aborted(ask(&mut s, &mut od, dl(0x2001, &[1, 2, 3]))),
            Some(AbortCode::LENGTH_TOO_HIGH)
        );
        assert_eq!(
            aborted(ask(&mut s, &mut od, dl(0x2000, &5000u32.to_le_bytes()))),
            Some(AbortCode::VALUE_TOO_HIGH)
        );
        assert_eq!(od.value, 7);
        // Block transfer and the reserved specifier: unknown command, naming the object.
        for cs in [0xA0u8, 0xC0, 0xE0] {
            let r = s.handle(&[cs, 0x00, 0x10, 0x00, 0, 0, 0, 0], &mut od, 0);
            assert_eq!(
                r,
                Some(Response::Abort {
                    index: 0x1000,
                    sub: 0,
                    code: AbortCode::COMMAND
                })
            );
        }
        // Segments with no transfer in progress.
        assert_eq!(
            aborted(ask(
                &mut s,
                &mut od,
                Request::UploadSegment { toggle: false }
            )),
            Some(AbortCode::COMMAND)
        );
        let seg = Request::DownloadSegment {
            toggle: false,
            data: [0; 7],
            len: 7,
            last: true,
        };
        assert_eq!(aborted(ask(&mut s, &mut od, seg)), Some(AbortCode::COMMAND));
        // A client abort gets no answer.
        let a = Request::Abort {
            index: 0x2000,
            sub: 0,
            code: AbortCode::GENERAL,
        };
        assert_eq!(ask(&mut s, &mut od, a), None);
    }

    #[test]
    fn segmented_upload_with_toggle() {
        let (mut s, mut od) = (Server::new(1000), od());
        let r = ask(
            &mut s,
            &mut od,
            Request::InitiateUpload {
                index: 0x1008,
                sub: 0,
            },
        );
        assert_eq!(
            r,
            Some(Response::UploadSegmented {
                index: 0x1008,
                sub: 0,
                size: 11
            })
        );
        assert!(s.busy());
        let r = ask(&mut s, &mut od, Request::UploadSegment { toggle: false });
        assert_eq!(
            r,
            Some(Response::UploadSegment {
                toggle: false,
                data: *b"tandem ",
                len: 7,
                last: false
            })
        );
        let r = ask(&mut s, &mut od, Request::UploadSegment { toggle: true });
        assert_eq!(
            r,
            Some(Response::UploadSegment {
                toggle: true,
                data: *b"axis\0\0\0",
                len: 4,
                last: true
            })
        );
        // 0x17 = toggle 1, 3 bytes unused, last.
        assert_eq!(r.unwrap().encode()[0], 0x17);
        assert!(!s.busy());
        // Wrong toggle: abort, transfer over.
        ask(
            &mut s,
            &mut od,
            Request::InitiateUpload {
                index: 0x1008,
                sub: 0,
            },
        );
        let r = ask(&mut s, &mut od, Request::UploadSegment { toggle: true });
        assert_eq!(aborted(r), Some(AbortCode::TOGGLE));
        assert!(!s.busy());
    }

    #[test]
    fn segmented_download_checks_toggle_and_length() {
        let (mut s, mut od) = (Server::new(1000), od());
        let value: [u8; 20] = core::array::from_fn(|i| i as u8 + 1);
        let init = Request::InitiateDownload {
            index: 0x2002,
            sub: 0,
            data: [0; 4],
            len: 0,
            size: Some(20),
        };
        assert_eq!(init.encode()[0], 0x21);
        assert_eq!(
            ask(&mut s, &mut od, init),
            Some(Response::DownloadInitiated {
                index: 0x2002,
                sub: 0
            })
        );
        let mut toggle = false;
        for (k, chunk) in value.chunks(7).enumerate() {
            let mut data = [0u8; 7];
            data[..chunk.len()].copy_from_slice(chunk);
            let last = k == 2;
            let r = ask(
                &mut s,
                &mut od,
                Request::DownloadSegment {
                    toggle,
                    data,
                    len: chunk.len() as u8,
                    last,
                },
            );
            assert_eq!(r, Some(Response::DownloadSegment { toggle }));
            toggle = !toggle;
        }
        assert_eq!(od.long, value);
        // A segmented download of a u32 (forced segmentation).
        let init = Request::InitiateDownload {
            index: 0x2000,
            sub: 0,
            data: [0; 4],
            len: 0,
            size: Some(4),
        };
        ask(&mut s, &mut od, init);
        let seg = Request::DownloadSegment {
            toggle: false,
            data: [42, 0, 0, 0, 0, 0, 0],
            len: 4,
            last: true,
        };
        assert_eq!(
            ask(&mut s, &mut od, seg),
            Some(Response::DownloadSegment { toggle: false })
        );
        assert_eq!(od.value, 42);
        // Toggle error.
        ask(&mut s, &mut od, init);
        let seg = Request::DownloadSegment {
            toggle: true,
            data: [1; 7],
            len: 4,
            last: true,
        };
        assert_eq!(aborted(ask(&mut s, &mut od, seg)), Some(AbortCode::TOGGLE));
        // Fewer bytes than announced: length mismatch, nothing written.
        ask(&mut s, &mut od, init);
        let seg = Request::DownloadSegment {
            toggle: false,
            data: [9; 7],
            len: 3,
            last: true,
        };
        assert_eq!(
            aborted(ask(&mut s, &mut od, seg)),
            Some(AbortCode::LENGTH_MISMATCH)
        );
        // More bytes than announced.
        ask(&mut s, &mut od, init);
        let seg = Request::DownloadSegment {
            toggle: false,
            data: [9; 7],
            len: 7,
            last: true,
        };
        assert_eq!(
            aborted(ask(&mut s, &mut od, seg)),
            Some(AbortCode::LENGTH_TOO_HIGH)
        );
        assert_eq!(od.value, 42);
        // Announced length wrong for the object / too long for the server.
        let init = Request::InitiateDownload {
            index: 0x2000,
            sub: 0,
            data: [0; 4],
            len: 0,
            size: Some(6),
        };
        assert_eq!(
            aborted(ask(&mut s, &mut od, init)),
            Some(AbortCode::LENGTH_TOO_HIGH)
        );
        let init = Request::InitiateDownload {
            index: 0x2002,
            sub: 0,
            data: [0; 4],
            len: 0,
            size: Some(65),
        };
        assert_eq!(
            aborted(ask(&mut s, &mut od, init)),
            Some(AbortCode::OUT_OF_MEMORY)
        );
        // No size announced, and longer than the buffer: out of memory.
        let init = Request::InitiateDownload {
            index: 0x2002,
            sub: 0,
            data: [0; 4],
            len: 0,
            size: None,
        };
        ask(&mut s, &mut od, init);
        let mut toggle = false;
        let mut last = None;
        for _ in 0..10 {
            last = ask(
                &mut s,
                &mut od,
                Request::DownloadSegment {
                    toggle,
                    data: [1; 7],
                    len: 7,
                    last: false,
                },
            );
            if aborted(last).is_some() {
                break;
            }
            toggle = !toggle;
        }
        assert_eq!(aborted(last), Some(AbortCode::OUT_OF_MEMORY));
    }

    #[test]
    fn a_stalled_transfer_times_out() {
        let (mut s, mut od) = (Server::new(1000), od());
        s.handle(
            &Request::InitiateUpload {
                index: 0x1008,
                sub: 0,
            }
            .encode(),
            &mut od,
            0,
        );
        assert_eq!(s.poll(1000), None);
        s.handle(
            &Request::UploadSegment { toggle: false }.encode(),
            &mut od,
            900,
        );
        assert_eq!(s.poll(1900), None);
        assert_eq!(
            s.poll(1901),
            Some(Response::Abort {
                index: 0x1008,
                sub: 0,
                code: AbortCode::TIMEOUT
            })
        );
        assert!(!s.busy());
        assert_eq!(s.poll(5000), None);
    }

    #[test]
    fn any_frame_gets_at_most_one_answer_and_never_panics() {
        let mut od = od();
        let mut s = Server::new(10);
        for a in 0..=255u8 {
            for b in [0u8, 0x10, 0x20, 0xFF] {
                let f = [a, b, 0x10 ^ b, b, a, b, a, 0xFF];
                let _ = s.handle(&f, &mut od, u64::from(a));
                let _ = s.poll(u64::from(a) + 11);
                if let Ok(r) = Request::decode(&f) {
                    let _ = Request::decode(&r.encode());
                }
                let _ = Response::decode(&f);
            }
        }
    }
}
