//! `tandem replay forest`: run a forest table file over a wrench CSV.
//!
//! Input: a CSV with a header naming (at least) `fx, fy, fz, tx, ty, tz`;
//! lines starting with `#` are comments. Output: `vx, vy, vz` per input row
//! (shortest round-trip decimal of the `f64` the kernel computed). With
//! `--leaves`, also the tree-local leaf index of every tree of every forest
//! (`f<forest>_t<tree>` columns), for comparison with scikit-learn's `apply`.
//!
//! Rows are read, run and written one at a time (memory does not grow with
//! the input). Every output appears complete or not at all (written to a
//! temporary file, renamed at the end). An empty input, a header without
//! data rows, a missing column, a value that is not a finite number and a
//! malformed table file are errors naming the file, the 1-based line and
//! the column (exit code 2).

use crate::io::{input_error, CsvInput, OutputFile};
use anyhow::Result;
use clap::{Args, ValueEnum};
use std::io::Write;
use std::path::PathBuf;
use tandem_kernel::forest::{Combine, LittleEndian, Model, FEATURES};

/// How to combine the trees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CombineArg {
    /// Plain RF mean (eq. 6).
    Mean,
    /// WRF: weights and C_0 from the table (eq. 7).
    Weighted,
}

impl From<CombineArg> for Combine {
    fn from(c: CombineArg) -> Self {
        match c {
            CombineArg::Mean => Combine::Mean,
            CombineArg::Weighted => Combine::Weighted,
        }
    }
}

/// Arguments of `tandem replay forest`.
#[derive(Debug, Args)]
pub struct ForestArgs {
    /// Forest table file (`tools/forest` export, format v1).
    #[arg(long)]
    pub tables: PathBuf,
    /// Input CSV: a header naming fx,fy,fz,tx,ty,tz (other columns ignored,
    /// `#` lines are comments), at least one data row, finite numbers.
    #[arg(long)]
    pub input: PathBuf,
    /// Output CSV (vx,vy,vz), one row per input row; written only when
    /// every row succeeded.
    #[arg(long)]
    pub output: PathBuf,
    /// RF mean or WRF weighted sum.
    #[arg(long, value_enum, default_value = "mean")]
    pub combine: CombineArg,
    /// Also write every tree's leaf index here.
    #[arg(long)]
    pub leaves: Option<PathBuf>,
}

/// Load a table file into memory (the caller keeps the bytes alive).
pub fn read_tables(path: &std::path::Path) -> Result<Vec<u8>> {
    std::fs::read(path)
        .map_err(|e| input_error(format!("reading forest tables {}: {e}", path.display())))
}

/// Check the bytes as a model.
pub fn model<'a>(
    bytes: &'a [u8],
    path: &std::path::Path,
    combine: Combine,
) -> Result<Model<'a, LittleEndian>> {
    Model::from_bytes(bytes, combine)
        .map_err(|e| input_error(format!("reading forest tables {}: {e}", path.display())))
}

/// The wrench columns of a CSV, read one row at a time.
pub struct Wrenches {
    csv: CsvInput,
    cols: [usize; FEATURES],
}

impl Wrenches {
    /// Open `path` and find the `fx … tz` columns (named in the error when missing).
    pub fn open(path: &std::path::Path) -> Result<Self> {
        let csv = CsvInput::open(path, true)?;
        let mut cols = [0usize; FEATURES];
        for (c, name) in cols.iter_mut().zip(["fx", "fy", "fz", "tx", "ty", "tz"]) {
            *c = csv.column(name)?;
        }
        Ok(Wrenches { csv, cols })
    }

    /// The next row's wrench; a value that is not a finite number is an
    /// error naming the line and the column.
    pub fn next_wrench(&mut self) -> Result<Option<[f64; FEATURES]>> {
        if self.csv.next_row()?.is_none() {
            return Ok(None);
        }
        let mut w = [0.0; FEATURES];
        for (v, &c) in w.iter_mut().zip(self.cols.iter()) {
            *v = self.csv.finite(c)?;
        }
        Ok(Some(w))
    }

    /// The 1-based line of the latest row.
    pub fn line(&self) -> u64 {
        self.csv.line()
    }
}

/// Run the command.
pub fn run(args: ForestArgs) -> Result<()> {
    let bytes = read_tables(&args.tables)?;
    let model = model(&bytes, &args.tables, args.combine.into())?;
    let mut inputs = Wrenches::open(&args.input)?;
    let mut out = OutputFile::create(&args.output)?;
    writeln!(out, "vx,vy,vz")?;
    let mut leaves = match &args.leaves {
        Some(p) => Some(OutputFile::create(p)?),
        None => None,
    };
    let forests: Vec<_> = (0..3).filter_map(|i| model.forest(i)).collect();
    if let Some(l) = leaves.as_mut() {
        let names: Vec<String> = forests
            .iter()
            .enumerate()
            .flat_map(|(f, fo)| (0..fo.n_trees()).map(move |t| format!("f{f}_t{t}")))
            .collect();
        writeln!(l, "{}", names.join(","))?;
    }
    let mut buf = vec![0u32; forests.iter().map(|f| f.n_trees()).max().unwrap_or(0)];
    let mut line = String::new();
    while let Some(w) = inputs.next_wrench()? {
        let v = match model.predict(&w) {
            Ok(v) => v,
            Err(e) => {
                return Err(input_error(format!(
                    "{} line {}: {e}",
                    args.input.display(),
                    inputs.line()
                )))
            }
        };
        writeln!(out, "{},{},{}", v[0], v[1], v[2])?;
        if let Some(l) = leaves.as_mut() {
            let x = w.map(|c| c as f32);
            line.clear();
            for f in &forests {
                let n = f.n_trees();
                f.apply(&x, &mut buf[..n]);
                for leaf in &buf[..n] {
                    if !line.is_empty() {
                        line.push(',');
                    }
                    line.push_str(&leaf.to_string());
                }
            }
            writeln!(l, "{line}")?;
        }
    }
    out.commit()?;
    if let Some(l) = leaves {
        l.commit()?;
    }
    Ok(())
}
