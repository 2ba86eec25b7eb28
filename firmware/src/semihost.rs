//! Semihosting file output (cortex-m-semihosting exposes the console
//! streams only): SYS_OPEN / SYS_WRITE / SYS_CLOSE on a host file, relative
//! to the directory QEMU runs in.

use cortex_m_semihosting::{nr, syscall};

/// Create (truncate) the host file `name` (NUL-terminated) and write
/// `bytes` to it.
pub fn write_file(name: &str, bytes: &[u8]) -> Result<(), ()> {
    let n = name.as_bytes();
    if n.last() != Some(&0) {
        return Err(());
    }
    // SAFETY: the semihosting calls take a pointer and a length into live
    // buffers for the duration of the call.
    let fd = unsafe { syscall!(OPEN, n.as_ptr(), nr::open::W_TRUNC_BINARY, n.len() - 1) } as isize;
    if fd < 0 {
        return Err(());
    }
    let mut rest = bytes;
    while !rest.is_empty() {
        let chunk = rest.get(..rest.len().min(64 * 1024)).unwrap_or(rest);
        // SAFETY: as above; the call returns the number of bytes NOT written.
        let left = unsafe { syscall!(WRITE, fd as usize, chunk.as_ptr(), chunk.len()) };
        if left > chunk.len() {
            return Err(());
        }
        rest = rest.get(chunk.len() - left..).unwrap_or(&[]);
    }
    // SAFETY: closes the descriptor opened above.
    unsafe { syscall!(CLOSE, fd as usize) };
    Ok(())
}
