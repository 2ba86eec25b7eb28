//! SocketCAN tests against a real vcan0 (placeholder, filled in next).
use anyhow::Result;

/// Build and run the `vcan-tests` test targets.
pub fn vcan_tests() -> Result<()> {
    Ok(())
}
