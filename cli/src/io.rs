//! Files the commands read and write, and the exit codes.
//!
//! - [`OutputFile`]: an output that appears complete or not at all. It is
//!   written to a temporary file in the same folder and renamed over the
//!   target by [`OutputFile::commit`]; dropped without a commit (an error,
//!   a panic), the temporary file is removed. No partial output is ever
//!   left.
//! - [`CsvInput`]: a streaming CSV reader (bounded memory for any input
//!   length) whose errors name the file, the 1-based line and the column by
//!   its header name; a file without a header, or with a header and no
//!   data rows, is an error.
//! - [`input_error`]: marks an error as bad input (a path, a file's
//!   content, an argument's value), which `tandem` exits with
//!   [`EXIT_INPUT`]. Every error of this module names the path and the
//!   operation: `creating report folder X: …`, `writing X: …`, `reading X: …`.
//!
//! Exit codes of `tandem` (documented in `docs/bad-input.md`):
//!
//! | code | meaning |
//! |---|---|
//! | [`EXIT_PASS`] 0 | done; for `tandem run`, every criterion passed |
//! | [`EXIT_FAILED`] 1 | a criterion failed, a run failed, or a command failed at run time |
//! | [`EXIT_INPUT`] 2 | usage or input error, found before anything starts |
//! | 130 / 143 | interrupted by SIGINT / SIGTERM |

use anyhow::Result;
use std::fmt;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Exit code: done, every criterion passed.
pub const EXIT_PASS: u8 = 0;
/// Exit code: a criterion failed, a run failed, or a run-time error.
pub const EXIT_FAILED: u8 = 1;
/// Exit code: usage or input error (also clap's code for a usage error).
pub const EXIT_INPUT: u8 = 2;

/// An error in what the user gave: a path, a file's content, a value.
#[derive(Debug)]
pub struct InputError(pub String);

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

/// Mark `e` (with its whole message chain) as bad input.
pub fn input_error(e: impl fmt::Display) -> anyhow::Error {
    // `{:#}` keeps an anyhow chain's causes in the one message.
    anyhow::Error::new(InputError(format!("{e:#}")))
}

/// The exit code of a command that failed with `e`: the code of an
/// interrupted run ([`crate::exit::Exit`], 128 + the signal), else
/// [`EXIT_INPUT`] when any error of its chain is an [`InputError`], else
/// [`EXIT_FAILED`].
pub fn exit_code(e: &anyhow::Error) -> u8 {
    if let Some(x) = e
        .chain()
        .find_map(|c| c.downcast_ref::<crate::exit::Exit>())
    {
        x.code
    } else if e.chain().any(|c| c.is::<InputError>()) {
        EXIT_INPUT
    } else {
        EXIT_FAILED
    }
}

/// Extension: mark a result's error as bad input.
pub trait InputContext<T> {
    /// Mark the error as bad input, with `what` before it.
    fn input(self, what: impl FnOnce() -> String) -> Result<T>;
}

impl<T, E: fmt::Display> InputContext<T> for std::result::Result<T, E> {
    fn input(self, what: impl FnOnce() -> String) -> Result<T> {
        self.map_err(|e| input_error(format!("{}: {e}", what())))
    }
}

/// An output file written atomically: a temporary file in the target's
/// folder, renamed over `path` by [`OutputFile::commit`]. Every write error
/// names the path (`writing X: …`). Dropped without a commit, nothing is
/// left behind.
pub struct OutputFile {
    path: PathBuf,
    out: Option<BufWriter<tempfile::NamedTempFile>>,
}

impl OutputFile {
    /// Start writing `path`. Errors (a missing or read-only folder, a path
    /// that is a folder) name it: `creating X: …`; they are input errors.
    pub fn create(path: &Path) -> Result<Self> {
        if path.is_dir() {
            return Err(input_error(format!(
                "creating {}: it is a folder",
                path.display()
            )));
        }
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        use std::os::unix::fs::PermissionsExt;
        let tmp = tempfile::Builder::new()
            .prefix(&format!(".{name}."))
            .suffix(".partial")
            // Like `File::create`: 0666 less the umask.
            .permissions(std::fs::Permissions::from_mode(0o666))
            .tempfile_in(dir)
            .map_err(|e| input_error(format!("creating {}: {}", path.display(), io_msg(&e))))?;
        Ok(OutputFile {
            path: path.to_path_buf(),
            out: Some(BufWriter::with_capacity(1 << 16, tmp)),
        })
    }

    /// The path this file will have.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flush and rename over the target: the output appears complete.
    pub fn commit(mut self) -> Result<()> {
        let Some(out) = self.out.take() else {
            return Ok(());
        };
        let tmp = out
            .into_inner()
            .map_err(|e| anyhow::anyhow!("writing {}: {}", self.path.display(), e.error()))?;
        tmp.persist(&self.path)
            .map_err(|e| anyhow::anyhow!("writing {}: {}", self.path.display(), e.error))?;
        Ok(())
    }
}

impl Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let path = &self.path;
        match self.out.as_mut() {
            Some(o) => o.write(buf).map_err(|e| named(path, e)),
            None => Err(std::io::Error::other("already committed")),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        let path = &self.path;
        match self.out.as_mut() {
            Some(o) => o.flush().map_err(|e| named(path, e)),
            None => Ok(()),
        }
    }
}

/// An I/O error's message without tempfile's "at path …" (of its own
/// temporary name): the caller names the real path.
fn io_msg(e: &std::io::Error) -> String {
    let s = e.to_string();
    match s.find(" at path \"") {
        Some(i) => s[..i].to_owned(),
        None => s,
    }
}

fn named(path: &Path, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("writing {}: {e}", path.display()))
}

/// Write `bytes` to `path` atomically ([`OutputFile`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = OutputFile::create(path)?;
    f.write_all(bytes)?;
    f.commit()
}

/// Create the folder `dir` (and its parents) and check that a file can be
/// created in it; the error names it (`creating report folder X: …`) and is
/// an input error. `what` is the folder's role, e.g. "report folder".
pub fn ensure_writable_dir(dir: &Path, what: &str) -> Result<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| input_error(format!("creating {what} {}: {e}", dir.display())))?;
    if !dir.is_dir() {
        return Err(input_error(format!(
            "creating {what} {}: not a folder",
            dir.display()
        )));
    }
    tempfile::Builder::new()
        .prefix(".tandem-write-check.")
        .tempfile_in(dir)
        .map(drop)
        .map_err(|e| {
            input_error(format!(
                "{what} {} is not writable: {}",
                dir.display(),
                io_msg(&e)
            ))
        })
}

/// Read a whole text file; the error names it (`reading X: …`) and is an
/// input error.
pub fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path)
        .map_err(|e| input_error(format!("reading {}: {e}", path.display())))
}

/// A CSV input read one row at a time. Fields are trimmed; with
/// `comments`, lines starting with `#` are skipped. The first line is the
/// header. Errors name the file, the 1-based line and the column.
pub struct CsvInput {
    path: PathBuf,
    rdr: csv::Reader<Lines>,
    headers: csv::StringRecord,
    record: csv::StringRecord,
    rows: u64,
    line: u64,
}

impl CsvInput {
    /// Open `path` and read its header; an empty file is an error.
    pub fn open(path: &Path, comments: bool) -> Result<Self> {
        let file = std::fs::File::open(path)
            .map_err(|e| input_error(format!("reading {}: {e}", path.display())))?;
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(Lines::new(file, comments));
        let headers = rdr
            .headers()
            .map_err(|e| input_error(format!("reading {}: {}", path.display(), csv_err(&e))))?
            .clone();
        if headers.iter().all(str::is_empty) {
            return Err(input_error(format!(
                "reading {}: the file is empty (a header line is required)",
                path.display()
            )));
        }
        Ok(CsvInput {
            path: path.to_path_buf(),
            rdr,
            headers,
            record: csv::StringRecord::new(),
            rows: 0,
            line: 1,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The header's column names.
    pub fn headers(&self) -> &csv::StringRecord {
        &self.headers
    }

    /// The index of the column `name`; a missing column is an error naming
    /// it and the header.
    pub fn column(&self, name: &str) -> Result<usize> {
        self.headers.iter().position(|h| h == name).ok_or_else(|| {
            input_error(format!(
                "reading {}: no `{name}` column (the header is `{}`)",
                self.path.display(),
                self.headers.iter().collect::<Vec<_>>().join(",")
            ))
        })
    }

    /// The next data row, or `None` at the end. At the end, a file with no
    /// data row is an error ("only a header").
    pub fn next_row(&mut self) -> Result<Option<&csv::StringRecord>> {
        match self.rdr.read_record(&mut self.record) {
            Ok(true) => {
                self.rows += 1;
                let n = self.record.position().map_or(self.line + 1, |p| p.line());
                self.line = self.rdr.get_ref().real(n);
                Ok(Some(&self.record))
            }
            Ok(false) if self.rows == 0 => Err(input_error(format!(
                "reading {}: no data rows (only a header)",
                self.path.display()
            ))),
            Ok(false) => Ok(None),
            Err(e) => Err(input_error(format!(
                "reading {}{}",
                self.path.display(),
                self.where_(&e)
            ))),
        }
    }

    /// The next data row deserialized into `T` by the header's names.
    pub fn next_as<T: serde::de::DeserializeOwned>(&mut self) -> Result<Option<T>> {
        if self.next_row()?.is_none() {
            return Ok(None);
        }
        match self.record.deserialize::<T>(Some(&self.headers)) {
            Ok(v) => Ok(Some(v)),
            Err(e) => {
                let col = match e.kind() {
                    csv::ErrorKind::Deserialize { err, .. } => err
                        .field()
                        .and_then(|f| self.headers.get(f as usize))
                        .map(|c| format!(", column `{c}`"))
                        .unwrap_or_default(),
                    _ => String::new(),
                };
                let msg = match e.kind() {
                    csv::ErrorKind::Deserialize { err, .. } => {
                        let value = err
                            .field()
                            .and_then(|f| self.record.get(f as usize))
                            .map(|v| format!("`{v}` "))
                            .unwrap_or_default();
                        format!("{value}{}", deserialize_msg(err))
                    }
                    _ => e.to_string(),
                };
                Err(input_error(format!(
                    "reading {} line {}{col}: {msg}",
                    self.path.display(),
                    self.line
                )))
            }
        }
    }

    /// The 1-based line of the latest row.
    pub fn line(&self) -> u64 {
        self.line
    }

    /// Data rows read so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Field `col` of the latest row as a finite `f64`; the error names the
    /// line and the column.
    pub fn finite(&self, col: usize) -> Result<f64> {
        let name = self.headers.get(col).unwrap_or("?");
        let s = self.record.get(col).unwrap_or("");
        let here = || {
            format!(
                "{} line {}, column `{name}`",
                self.path.display(),
                self.line
            )
        };
        let v: f64 = s
            .parse()
            .map_err(|_| input_error(format!("reading {}: `{s}` is not a number", here())))?;
        if !v.is_finite() {
            return Err(input_error(format!(
                "reading {}: `{s}` is not finite",
                here()
            )));
        }
        Ok(v)
    }

    fn where_(&self, e: &csv::Error) -> String {
        match e.position() {
            Some(p) => format!(
                " line {}: {}",
                self.rdr.get_ref().real(p.line()),
                csv_err(e)
            ),
            None => format!(": {}", csv_err(e)),
        }
    }
}

/// A reader that drops `#` comment lines (with `comments`) and blank
/// lines, and remembers where, so that a line number the csv crate counts
/// (which does not count the lines it skips) maps to the file's own line.
pub struct Lines {
    inner: std::io::BufReader<std::fs::File>,
    comments: bool,
    line: Vec<u8>,
    pos: usize,
    /// Lines passed on so far.
    emitted: u64,
    /// `(e, k)`: after `e` lines passed on, `k` lines in all had been dropped.
    skips: Vec<(u64, u64)>,
    dropped: u64,
}

impl Lines {
    fn new(file: std::fs::File, comments: bool) -> Self {
        Lines {
            inner: std::io::BufReader::new(file),
            comments,
            line: Vec::new(),
            pos: 0,
            emitted: 0,
            skips: Vec::new(),
            dropped: 0,
        }
    }

    /// The file's line of the `n`-th line passed on (1-based).
    fn real(&self, n: u64) -> u64 {
        let i = self.skips.partition_point(|&(e, _)| e < n);
        n + i
            .checked_sub(1)
            .and_then(|i| self.skips.get(i))
            .map_or(0, |s| s.1)
    }
}

impl std::io::Read for Lines {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        use std::io::BufRead;
        while self.pos >= self.line.len() {
            self.line.clear();
            self.pos = 0;
            if self.inner.read_until(b'\n', &mut self.line)? == 0 {
                return Ok(0);
            }
            let blank = self.line.iter().all(|b| b.is_ascii_whitespace());
            let comment = self.comments && self.line.first() == Some(&b'#');
            if blank || comment {
                self.dropped += 1;
                match self.skips.last_mut() {
                    Some(last) if last.0 == self.emitted => last.1 = self.dropped,
                    _ => self.skips.push((self.emitted, self.dropped)),
                }
                self.line.clear();
            } else {
                self.emitted += 1;
            }
        }
        let n = buf.len().min(self.line.len() - self.pos);
        buf[..n].copy_from_slice(&self.line[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

/// A csv error's message without its own 0-based positions.
fn csv_err(e: &csv::Error) -> String {
    match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!("{len} fields where the header has {expected_len}"),
        csv::ErrorKind::Utf8 { .. } => "not valid UTF-8".into(),
        csv::ErrorKind::Io(e) => e.to_string(),
        _ => e.to_string(),
    }
}

fn deserialize_msg(e: &csv::DeserializeError) -> String {
    match e.kind() {
        csv::DeserializeErrorKind::ParseInt(_) => "is not a whole number in range".into(),
        csv::DeserializeErrorKind::ParseFloat(_) => "is not a number".into(),
        csv::DeserializeErrorKind::Message(m) => m.clone(),
        k => k.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir() -> tempfile::TempDir {
        tempfile::tempdir().unwrap()
    }

    #[test]
    fn an_output_appears_only_when_committed() {
        let d = dir();
        let p = d.path().join("o.csv");
        {
            let mut f = OutputFile::create(&p).unwrap();
            writeln!(f, "a,b").unwrap();
            assert!(!p.exists());
        }
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
        let mut f = OutputFile::create(&p).unwrap();
        writeln!(f, "a,b").unwrap();
        f.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "a,b\n");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    }

    #[test]
    fn errors_name_the_path_and_are_input_errors() {
        let e = OutputFile::create(Path::new("/nonexistent/x.csv"))
            .err()
            .unwrap();
        assert!(format!("{e:#}").starts_with("creating /nonexistent/x.csv: "));
        assert_eq!(exit_code(&e), EXIT_INPUT);
        let e = ensure_writable_dir(Path::new("/proc/x"), "report folder").unwrap_err();
        assert!(format!("{e:#}").starts_with("creating report folder /proc/x: "));
        assert_eq!(exit_code(&anyhow::anyhow!("other")), EXIT_FAILED);
        assert_eq!(exit_code(&e.context("more")), EXIT_INPUT);
    }

    #[test]
    fn csv_rows_have_lines_and_columns() {
        let d = dir();
        let p = d.path().join("i.csv");
        std::fs::write(&p, "# c\na,b\n1,2\n# mid\n\n3,x\n").unwrap();
        let mut c = CsvInput::open(&p, true).unwrap();
        c.next_row().unwrap().unwrap();
        assert_eq!((c.line(), c.finite(1).unwrap()), (3, 2.0));
        c.next_row().unwrap().unwrap();
        let e = format!("{:#}", c.finite(1).unwrap_err());
        assert!(
            e.ends_with("i.csv line 6, column `b`: `x` is not a number"),
            "{e}"
        );
        assert!(c.next_row().unwrap().is_none());
        std::fs::write(&p, "").unwrap();
        let e = format!("{:#}", CsvInput::open(&p, true).err().unwrap());
        assert!(e.contains("empty"), "{e}");
        std::fs::write(&p, "a,b\n").unwrap();
        let mut c = CsvInput::open(&p, true).unwrap();
        let e = format!("{:#}", c.next_row().unwrap_err());
        assert!(e.contains("no data rows"), "{e}");
        std::fs::write(&p, "a,b\n1,2\n1\n").unwrap();
        let mut c = CsvInput::open(&p, true).unwrap();
        c.next_row().unwrap();
        let e = format!("{:#}", c.next_row().unwrap_err());
        assert!(e.contains("line 3: 1 fields where the header has 2"), "{e}");
    }

    #[test]
    fn deserialize_names_the_column() {
        #[derive(serde::Deserialize)]
        #[allow(dead_code)]
        struct R {
            a: u32,
            b: f64,
        }
        let d = dir();
        let p = d.path().join("i.csv");
        std::fs::write(&p, "a,b\n1,2\n-1,2\n").unwrap();
        let mut c = CsvInput::open(&p, false).unwrap();
        assert!(c.next_as::<R>().unwrap().is_some());
        let e = format!("{:#}", c.next_as::<R>().err().unwrap());
        assert!(
            e.contains("line 3, column `a`: `-1` is not a whole number in range"),
            "{e}"
        );
    }
}
