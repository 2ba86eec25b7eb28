//! Output files that appear whole or not at all: written to a temporary
//! file beside the destination and renamed over it when complete.

use anyhow::{Context, Result};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// The temporary name beside `path`: `.<name>.partial-<pid>`.
fn temporary(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    path.with_file_name(format!(".{name}.partial-{}", std::process::id()))
}

/// Write `path` through `body`: on success the file is flushed and renamed
/// into place; on any error (of `body` or of the file system) the
/// temporary file is removed and `path` is left as it was. Errors name the
/// path and the operation.
pub fn write_atomic<T>(
    path: &Path,
    body: impl FnOnce(&mut BufWriter<File>) -> Result<T>,
) -> Result<T> {
    let tmp = temporary(path);
    let file = File::create(&tmp).with_context(|| format!("creating {}", path.display()))?;
    let mut out = BufWriter::new(file);
    let result = body(&mut out)
        .and_then(|v| {
            out.flush()?;
            Ok(v)
        })
        .with_context(|| format!("writing {}", path.display()))
        .and_then(|v| {
            drop(out);
            std::fs::rename(&tmp, path)
                .with_context(|| format!("renaming the finished output to {}", path.display()))?;
            Ok(v)
        });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
