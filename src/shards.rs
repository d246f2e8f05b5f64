//! The part protocol of the sharded stages after ingest (`features`, `pair-swaps`):
//! `STAGE DATASET --shard K/N --out PARTS/part-K` computes a contiguous range of the stage's
//! units (episode batches, tasks) into a part directory — one Parquet row group per unit, and
//! `part.json` written last — and `STAGE DATASET --merge PARTS` checks the parts and feeds the
//! units, in order, to the one writer the one-machine run uses, so the outputs are equal byte
//! for byte. A part records what it was computed from (`input_id`) and with which parameters;
//! a finished part of the same input and parameters makes the shard a no-op, and the commit
//! refuses an existing target, so a duplicate attempt loses harmlessly.

use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::RecordBatch;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde::{Deserialize, Serialize};

use crate::error::{Error, IoContext, Result};
use crate::fsutil::StagedDir;

/// The marker of a finished part, written last.
pub const PART: &str = "part.json";
/// The units of a part, one row group each.
pub const ROWS: &str = "rows.parquet";
/// Version of the `part.json` layout.
pub const PART_SCHEMA_VERSION: u32 = 1;

/// `part-K/part.json` of a sharded stage.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StagePart {
    pub schema_version: u32,
    pub tool: String,
    pub tool_version: String,
    /// `features` or `pair-swaps`.
    pub stage: String,
    /// What the stage read, hashed (the dataset's episodes, the chunk table).
    pub input_id: String,
    /// The stage's parameters.
    pub params: serde_json::Value,
    pub shard: usize,
    pub shards: usize,
    /// Units `[from, to)` of the stage's ordering.
    pub from: usize,
    pub to: usize,
    /// Rows of each non-empty unit, in order (one row group each in `rows.parquet`).
    pub rows: Vec<usize>,
    /// What else the stage needs to merge (skipped episodes, alignment counts, …).
    pub extra: serde_json::Value,
}

/// Which shard, and where its part goes.
#[derive(Debug, Clone)]
pub struct ShardTarget {
    pub shard: usize,
    pub shards: usize,
    pub out: PathBuf,
}

/// What a sharded stage did for one shard.
#[derive(Debug, Clone, Serialize)]
pub struct PartSummary {
    pub out: PathBuf,
    pub stage: String,
    pub shard: usize,
    pub shards: usize,
    pub from: usize,
    pub to: usize,
    pub rows: usize,
    /// The part was already complete for this input and these parameters.
    pub already_done: bool,
}

/// The directory of part `k`.
pub fn part_dir(parts: &Path, k: usize) -> PathBuf {
    parts.join(format!("part-{k}"))
}

fn read_part(dir: &Path) -> Result<StagePart> {
    let p = dir.join(PART);
    let text = std::fs::read_to_string(&p).at(&p)?;
    serde_json::from_str(&text)
        .map_err(|e| Error::input(&p, "part.json", format!("unreadable: {e}")))
}

/// The identity of what a stage reads: SHA-256 of its JSON.
pub fn input_id<T: Serialize>(what: &T) -> String {
    crate::fsutil::sha256_bytes(&serde_json::to_vec(what).expect("json"))
}

/// A part being computed: units are written as they come, then [`PartWriter::finish`] writes
/// `part.json` and commits.
pub struct PartWriter {
    staged: StagedDir,
    writer: Option<ArrowWriter<File>>,
    path: PathBuf,
    schema: arrow_schema::SchemaRef,
    props: parquet::file::properties::WriterProperties,
    rows: Vec<usize>,
    marker: StagePart,
}

impl PartWriter {
    /// Start `target`'s part of units `from..to`, or `Ok(None)` when a finished part of the
    /// same stage, input and parameters is already there.
    #[allow(clippy::too_many_arguments)]
    pub fn begin(
        target: &ShardTarget,
        stage: &str,
        input_id: String,
        params: serde_json::Value,
        (from, to): (usize, usize),
        schema: arrow_schema::SchemaRef,
        props: parquet::file::properties::WriterProperties,
        force: bool,
    ) -> Result<Option<PartWriter>> {
        crate::interrupt::stop_with_parent();
        let marker = StagePart {
            schema_version: PART_SCHEMA_VERSION,
            tool: "momo-data".into(),
            tool_version: env!("CARGO_PKG_VERSION").into(),
            stage: stage.into(),
            input_id,
            params,
            shard: target.shard,
            shards: target.shards,
            from,
            to,
            rows: Vec::new(),
            extra: serde_json::Value::Null,
        };
        if std::fs::symlink_metadata(&target.out).is_ok() && !force {
            if same_part(&target.out, &marker) {
                return Ok(None);
            }
            return Err(Error::Exists {
                path: target.out.clone(),
            });
        }
        let staged = StagedDir::begin(&target.out, force)?;
        let path = staged.path().join(ROWS);
        Ok(Some(PartWriter {
            staged,
            writer: None,
            path,
            schema,
            props,
            rows: Vec::new(),
            marker,
        }))
    }

    /// Add the next non-empty unit (its own row group).
    pub fn write(&mut self, batch: &RecordBatch) -> Result<()> {
        let path = self.path.clone();
        let err = |e: parquet::errors::ParquetError| {
            Error::input(&path, "parquet", crate::error::Invalid::from_error(e))
        };
        if self.writer.is_none() {
            let f = File::create(&self.path).at(&self.path)?;
            self.writer = Some(
                ArrowWriter::try_new(f, self.schema.clone(), Some(self.props.clone()))
                    .map_err(err)?,
            );
        }
        let w = self.writer.as_mut().expect("opened");
        w.write(batch).map_err(err)?;
        w.flush().map_err(err)?;
        self.rows.push(batch.num_rows());
        Ok(())
    }

    /// Close the rows, write `part.json` (with `extra`) last and commit the part.
    pub fn finish(mut self, extra: serde_json::Value) -> Result<PartSummary> {
        if let Some(w) = self.writer.take() {
            w.close().map_err(|e| {
                Error::input(&self.path, "parquet", crate::error::Invalid::from_error(e))
            })?;
        }
        self.marker.rows = self.rows;
        self.marker.extra = extra;
        let m = self.staged.path().join(PART);
        std::fs::write(
            &m,
            serde_json::to_string(&self.marker).expect("json") + "\n",
        )
        .at(&m)?;
        let summary = |already_done| PartSummary {
            out: self.staged.target().to_path_buf(),
            stage: self.marker.stage.clone(),
            shard: self.marker.shard,
            shards: self.marker.shards,
            from: self.marker.from,
            to: self.marker.to,
            rows: self.marker.rows.iter().sum(),
            already_done,
        };
        let done = summary(false);
        let again = summary(true);
        let target = self.staged.target().to_path_buf();
        match self.staged.commit() {
            Ok(_) => Ok(done),
            Err(Error::Exists { .. }) if same_part(&target, &self.marker) => Ok(again),
            Err(e) => Err(e),
        }
    }
}

/// The summary of a shard whose part was already there.
pub fn already_done(target: &ShardTarget, stage: &str) -> Result<PartSummary> {
    let p = read_part(&target.out)?;
    Ok(PartSummary {
        out: target.out.clone(),
        stage: stage.into(),
        shard: p.shard,
        shards: p.shards,
        from: p.from,
        to: p.to,
        rows: p.rows.iter().sum(),
        already_done: true,
    })
}

/// Whether `dir` holds a finished part equal in stage, input, parameters and shard to `want`.
fn same_part(dir: &Path, want: &StagePart) -> bool {
    read_part(dir).is_ok_and(|p| {
        (
            &p.stage,
            &p.input_id,
            &p.params,
            p.shard,
            p.shards,
            p.from,
            p.to,
        ) == (
            &want.stage,
            &want.input_id,
            &want.params,
            want.shard,
            want.shards,
            want.from,
            want.to,
        )
    })
}

/// Check the parts under `parts` for a merge of `stage` over `units` units: part-0 …
/// part-(N-1) exactly, finished, of this version, input and parameters, covering the units in
/// order. Every problem is reported at once, naming its part; stale staging of killed
/// attempts is removed once the set is good.
pub fn check_parts(
    parts: &Path,
    stage: &str,
    input_id: &str,
    params: &serde_json::Value,
    units: usize,
) -> Result<Vec<(PathBuf, StagePart)>> {
    let PartEntries {
        numbered: found,
        unnamed,
    } = list_parts(parts)?;
    let mut problems: Vec<String> = unnamed
        .iter()
        .map(|p| format!("{}: not named part-K", p.display()))
        .collect();
    if found.is_empty() {
        return Err(Error::input(
            parts,
            "directory",
            "holds no part-K directory",
        ));
    }
    let mut read = Vec::new();
    for (k, dir) in &found {
        match read_part(dir) {
            Ok(p) => read.push((*k, dir.clone(), p)),
            Err(e) => problems.push(format!(
                "{}: unfinished or damaged, no readable {PART} ({e}); run its shard again",
                dir.display()
            )),
        }
    }
    // N is what the parts say; they must agree.
    let n = read
        .first()
        .map(|(_, _, p)| p.shards)
        .unwrap_or(found.len());
    for k in 0..n {
        if !found.iter().any(|(j, _)| *j == k) {
            problems.push(format!(
                "{}: missing (momo-data {stage} DATASET --shard {k}/{n} --out {})",
                part_dir(parts, k).display(),
                part_dir(parts, k).display()
            ));
        }
    }
    let want = Expected {
        stage,
        input_id,
        params,
        units,
        shards: n,
    };
    let mut at = 0;
    let mut good = Vec::new();
    for (k, dir, p) in read {
        match want.mismatch(k, at, &p) {
            Some(w) => problems.push(format!("{}: {w}", dir.display())),
            None => {
                at = p.to;
                good.push((dir, p));
            }
        }
    }
    if problems.is_empty() && at != units {
        problems.push(format!(
            "{}: the parts cover units 0..{at} of {units}",
            parts.display()
        ));
    }
    problems.sort();
    all_problems(parts, problems)?;
    for k in 0..n {
        crate::fsutil::clean_stale(&part_dir(parts, k))?;
    }
    Ok(good)
}

/// What every part of one merge must agree on.
struct Expected<'a> {
    stage: &'a str,
    input_id: &'a str,
    params: &'a serde_json::Value,
    units: usize,
    shards: usize,
}

impl Expected<'_> {
    /// Why part `k` (which should start at unit `at`) does not belong, if it does not.
    fn mismatch(&self, k: usize, at: usize, p: &StagePart) -> Option<String> {
        let (n, stage, units) = (self.shards, self.stage, self.units);
        if k >= n {
            Some(format!(
                "not a part of this set ({n} shards: part-0 … part-{})",
                n - 1
            ))
        } else if p.stage != stage {
            Some(format!("a part of `{}`, not of `{stage}`", p.stage))
        } else if p.tool_version != env!("CARGO_PKG_VERSION") {
            Some(format!(
                "written by momo-data {}, this is {}",
                p.tool_version,
                env!("CARGO_PKG_VERSION")
            ))
        } else if p.input_id != self.input_id {
            Some("computed from another dataset (or one that changed since)".into())
        } else if (p.shard, p.shards) != (k, n) {
            Some(format!(
                "holds shard {}/{} (a copy of part-{}?), not {k}/{n}",
                p.shard, p.shards, p.shard
            ))
        } else if &p.params != self.params {
            Some(format!(
                "computed with other parameters ({}; this merge: {})",
                p.params, self.params
            ))
        } else if p.from != at || p.to < p.from || p.to > units {
            Some(format!(
                "covers units {}..{}, expected from {at} (of {units})",
                p.from, p.to
            ))
        } else {
            None
        }
    }
}

/// The `part-…` entries of a parts directory.
pub(crate) struct PartEntries {
    /// `(K, path)` of each `part-K`, sorted by K.
    pub numbered: Vec<(usize, PathBuf)>,
    /// The paths named `part-…` without a number K, sorted.
    pub unnamed: Vec<PathBuf>,
}

/// The `part-…` entries of a parts directory (of ingest shards or of a later stage's).
pub(crate) fn list_parts(parts: &Path) -> Result<PartEntries> {
    let entries = std::fs::read_dir(parts).map_err(|_| {
        Error::input(
            parts,
            "directory",
            "missing or unreadable (the shards write PARTS/part-K)",
        )
    })?;
    let (mut found, mut unnamed) = (Vec::new(), Vec::new());
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(k) = name.strip_prefix("part-") {
            match k.parse::<usize>() {
                Ok(k) => found.push((k, e.path())),
                Err(_) => unnamed.push(e.path()),
            }
        }
    }
    found.sort();
    unnamed.sort();
    Ok(PartEntries {
        numbered: found,
        unnamed,
    })
}

/// Every problem found with a part set, as one error (none: `Ok`).
pub(crate) fn all_problems(parts: &Path, problems: Vec<String>) -> Result<()> {
    if problems.is_empty() {
        return Ok(());
    }
    Err(Error::Many {
        summary: format!(
            "{} problem(s) with the parts in {}",
            problems.len(),
            parts.display()
        ),
        list: problems,
    })
}

/// The row groups of a part's `rows.parquet`, one batch each, in order (checked against the
/// row counts `part.json` lists).
pub fn read_units(dir: &Path, part: &StagePart) -> Result<Vec<RecordBatch>> {
    let path = dir.join(ROWS);
    if part.rows.is_empty() {
        return Ok(Vec::new());
    }
    let err = |e: parquet::errors::ParquetError| {
        Error::input(&path, "parquet", crate::error::Invalid::from_error(e))
    };
    let f = File::open(&path).at(&path)?;
    let b = ParquetRecordBatchReaderBuilder::try_new(f).map_err(err)?;
    let groups = b.metadata().num_row_groups();
    if groups != part.rows.len() {
        return Err(Error::input(
            &path,
            "row groups",
            format!("{groups}, but part.json lists {}", part.rows.len()),
        ));
    }
    let mut out = Vec::with_capacity(groups);
    for (g, &rows) in part.rows.iter().enumerate() {
        let f = File::open(&path).at(&path)?;
        let r = ParquetRecordBatchReaderBuilder::try_new(f)
            .map_err(err)?
            .with_row_groups(vec![g])
            .with_batch_size(rows.max(1))
            .build()
            .map_err(err)?;
        let batches: Vec<RecordBatch> = r
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| Error::input(&path, "parquet", crate::error::Invalid::from_error(e)))?;
        let batch = match batches.len() {
            1 => batches.into_iter().next().expect("one"),
            _ => arrow_select::concat::concat_batches(
                &batches
                    .first()
                    .map(|b| b.schema())
                    .unwrap_or_else(|| std::sync::Arc::new(arrow_schema::Schema::empty())),
                &batches,
            )
            .map_err(|e| Error::input(&path, "arrow", crate::error::Invalid::from_error(e)))?,
        };
        if batch.num_rows() != rows {
            return Err(Error::input(
                &path,
                format!("row group {g}"),
                format!("{} rows, part.json lists {rows}", batch.num_rows()),
            ));
        }
        out.push(batch);
    }
    Ok(out)
}
