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
    let listed = list_parts(parts)?;
    if listed.is_empty() {
        return Err(Error::input(
            parts,
            "directory",
            "holds no part-K directory",
        ));
    }
    let mut problems = Vec::new();
    let mut read = Vec::new();
    for (k, dir) in listed.numbered() {
        match read_part(dir) {
            Ok(p) => read.push((*k, dir.clone(), p)),
            Err(e) => problems.push(format!(
                "{}: unfinished or damaged, no readable {PART} ({e}); run its shard again",
                dir.display()
            )),
        }
    }
    // N is what the parts say (the first readable one): they must agree.
    let n = read
        .first()
        .map(|(_, _, p)| p.shards)
        .unwrap_or(listed.numbered().len());
    problems.extend(listed.problems(n, "set"));
    read.retain(|(k, _, _)| *k < n);
    for k in 0..n {
        if listed.get(k).is_none() {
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
    listed.clean_stale(n)?;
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
        if p.stage != stage {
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

/// What a parts directory holds: its `part-K` directories, and every other entry with what is
/// wrong with it. The hidden staging siblings of killed shard attempts (`.part-K.tmp-…`) are
/// neither: the merge removes them once the set is good.
pub(crate) struct PartEntries {
    parts: PathBuf,
    /// `(K, path)` of each `part-K` directory (K written without leading zeros), sorted by K.
    numbered: Vec<(usize, PathBuf)>,
    /// Every other entry and why it is not a part, sorted by name.
    strays: Vec<(PathBuf, String)>,
}

/// List every entry of a parts directory (of ingest shards or of a later stage's): a part set
/// holds only parts, so a zero-padded `part-01`, a leftover copy, a file or an unrelated
/// directory is a problem to report, never an entry to skip without a word.
pub(crate) fn list_parts(parts: &Path) -> Result<PartEntries> {
    let entries = std::fs::read_dir(parts).map_err(|_| {
        Error::input(
            parts,
            "directory",
            "missing or unreadable (the shards write PARTS/part-K)",
        )
    })?;
    let mut names: Vec<(String, PathBuf, bool)> = Vec::new();
    for e in entries {
        let e = e.at(parts)?;
        let is_dir = e.file_type().at(&e.path())?.is_dir();
        names.push((
            e.file_name().to_string_lossy().into_owned(),
            e.path(),
            is_dir,
        ));
    }
    names.sort();
    let canonical = |name: &str| -> Option<usize> {
        let k: usize = name.strip_prefix("part-")?.parse().ok()?;
        (format!("part-{k}") == name).then_some(k)
    };
    let (mut numbered, mut strays) = (Vec::new(), Vec::new());
    for (name, path, is_dir) in &names {
        if is_staging(name) {
            continue;
        }
        let why = match (canonical(name), is_dir) {
            (Some(k), true) => {
                numbered.push((k, path.clone()));
                continue;
            }
            (Some(_), false) => "a file, not a part directory; move it out of PARTS".to_string(),
            (None, _) => match name
                .strip_prefix("part-")
                .and_then(|k| k.parse::<usize>().ok())
            {
                Some(k) if names.iter().any(|(n, ..)| *n == format!("part-{k}")) => {
                    format!("not a part name (a copy of part-{k}?); move it out of PARTS")
                }
                Some(k) => {
                    format!("not a part name; rename it to part-{k}, or move it out of PARTS")
                }
                None => "not a part (PARTS holds only part-K directories); move it out of PARTS"
                    .to_string(),
            },
        };
        strays.push((path.clone(), why));
    }
    numbered.sort();
    Ok(PartEntries {
        parts: parts.to_path_buf(),
        numbered,
        strays,
    })
}

/// Whether `name` is a hidden sibling of a part's commit (`.part-K.tmp-…`, `.part-K.old-…`),
/// which [`crate::fsutil::clean_stale`] owns.
fn is_staging(name: &str) -> bool {
    let Some(rest) = name.strip_prefix(".part-") else {
        return false;
    };
    let k = rest.split('.').next().unwrap_or_default();
    !k.is_empty()
        && k.bytes().all(|b| b.is_ascii_digit())
        && (rest[k.len()..].starts_with(".tmp-") || rest[k.len()..].starts_with(".old-"))
}

impl PartEntries {
    /// Whether the directory holds no `part-K` at all.
    pub fn is_empty(&self) -> bool {
        self.numbered.is_empty()
    }

    /// The path of `part-K` when the directory holds it.
    pub fn get(&self, k: usize) -> Option<&Path> {
        self.numbered
            .iter()
            .find(|(j, _)| *j == k)
            .map(|(_, p)| p.as_path())
    }

    /// `(K, path)` of every `part-K`, sorted by K.
    pub fn numbered(&self) -> &[(usize, PathBuf)] {
        &self.numbered
    }

    /// What is wrong with the directory as a set of `n` parts, apart from the parts' own
    /// contents: every stray entry and every `part-K` with K ≥ n, each naming its path.
    pub fn problems(&self, n: usize, set: &str) -> Vec<String> {
        let mut out: Vec<(PathBuf, String)> = self.strays.clone();
        for (k, p) in &self.numbered {
            if *k >= n {
                out.push((
                    p.clone(),
                    format!(
                        "not a part of this {set} (it has {n} shard(s): part-0 … part-{}); move it out of PARTS",
                        n.saturating_sub(1)
                    ),
                ));
            }
        }
        out.sort();
        out.into_iter()
            .map(|(p, why)| format!("{}: {why}", p.display()))
            .collect()
    }

    /// Remove the stale staging of killed attempts at part-0 … part-(n-1); what was removed.
    pub fn clean_stale(&self, n: usize) -> Result<Vec<String>> {
        let mut removed = Vec::new();
        for k in 0..n {
            removed.extend(crate::fsutil::clean_stale(&part_dir(&self.parts, k))?);
        }
        Ok(removed)
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_canonical_part_directories_are_parts() {
        let d = tempfile::tempdir().unwrap();
        for name in [
            "part-0",
            "part-1",
            "part-01",
            "part-x",
            "junk",
            ".part-1.tmp-9-0",
        ] {
            std::fs::create_dir(d.path().join(name)).unwrap();
        }
        std::fs::write(d.path().join("part-2"), "x").unwrap();
        std::fs::write(d.path().join(".DS_Store"), "x").unwrap();
        let l = list_parts(d.path()).unwrap();
        let ks: Vec<usize> = l.numbered().iter().map(|(k, _)| *k).collect();
        assert_eq!(ks, [0, 1]);
        let p = l.problems(1, "set");
        let names: Vec<&str> = p
            .iter()
            .map(|s| s.rsplit('/').next().unwrap().split(':').next().unwrap())
            .collect();
        assert_eq!(
            names,
            [".DS_Store", "junk", "part-01", "part-1", "part-2", "part-x"]
        );
        assert!(p[2].contains("a copy of part-1?"), "{}", p[2]);
        assert!(p[3].contains("not a part of this set"), "{}", p[3]);
        assert!(p[4].contains("a file, not a part directory"), "{}", p[4]);
        assert!(is_staging(".part-12.tmp-4-1") && is_staging(".part-3.old-77"));
        assert!(
            !is_staging(".part-.tmp-1") && !is_staging(".part-1x.tmp-1") && !is_staging("part-1")
        );
    }
}
