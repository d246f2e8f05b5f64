//! Checking what a trainer says it wrote: each artifact path stays inside the run directory,
//! and each file matches its kind's schema (latents, codes).

use std::fs::File;
use std::path::{Path, PathBuf};

use super::Failure;
use super::protocol::{ArtifactKind, ArtifactRecord, RESERVED};
use crate::error::Invalid;
use crate::error::{Error, IoContext, Result};

/// Resolve an artifact path inside the run directory.
fn artifact_path(run: &Path, p: &str) -> std::result::Result<(PathBuf, String), Invalid> {
    let raw = Path::new(p);
    let full = if raw.is_absolute() {
        raw.to_path_buf()
    } else {
        run.join(raw)
    };
    let full = std::path::absolute(&full).map_err(|e| e.to_string())?;
    let norm: PathBuf = full.components().fold(PathBuf::new(), |mut acc, c| {
        match c {
            std::path::Component::ParentDir => {
                acc.pop();
            }
            std::path::Component::CurDir => {}
            other => acc.push(other),
        }
        acc
    });
    let rel = norm
        .strip_prefix(run)
        .map_err(|_| format!("{p:?} is outside the run directory {}", run.display()))?;
    let rel_s = rel.to_string_lossy().into_owned();
    if rel_s.is_empty()
        || RESERVED.contains(&rel_s.as_str())
        || rel_s.starts_with(crate::dataset::STAMPS)
    {
        return Err(format!("{p:?} names a file momo-data owns, not an artifact").into());
    }
    // With symlinks followed, it must still be inside the run (a link to /etc is not one).
    if let Ok(real) = norm.canonicalize() {
        let run_real = run.canonicalize().map_err(|e| e.to_string())?;
        if !real.starts_with(&run_real) {
            return Err(format!(
                "{p:?} is a link to {}, outside the run directory {}",
                real.display(),
                run.display()
            )
            .into());
        }
    }
    Ok((norm, rel_s))
}

/// Check every artifact the trainer named.
pub(crate) fn check_artifacts(
    run: &Path,
    named: &[(ArtifactKind, String)],
) -> std::result::Result<Vec<ArtifactRecord>, Failure> {
    let mut out: Vec<ArtifactRecord> = Vec::new();
    for (kind, p) in named {
        let (full, rel) = artifact_path(run, p).map_err(|c| Failure {
            cause: format!("artifact {p:?}: {c}"),
            exit_code: None,
            stderr_tail: None,
        })?;
        let bad = |c: String| Failure {
            cause: format!("{} artifact {rel}: {c}", kind.as_str()),
            exit_code: None,
            stderr_tail: None,
        };
        if !full.exists() {
            return Err(bad("named in an artifact event but not written".into()));
        }
        let rows = match kind {
            ArtifactKind::Latents => {
                let l = crate::report::latents::read(std::slice::from_ref(&full))
                    .map_err(|e| bad(e.to_string()))?;
                check_codes(&full, false).map_err(|e| bad(e.to_string()))?;
                Some(l.train.len() + l.rollout.len())
            }
            ArtifactKind::Codes => Some(check_codes(&full, true).map_err(|e| bad(e.to_string()))?),
            ArtifactKind::Metrics => {
                let text = std::fs::read_to_string(&full).map_err(|e| bad(e.to_string()))?;
                let v: serde_json::Value =
                    serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
                if !v.is_object() {
                    return Err(bad("not a JSON object".into()));
                }
                None
            }
            ArtifactKind::Checkpoint | ArtifactKind::Other => None,
        };
        out.retain(|a| a.path != rel);
        out.push(ArtifactRecord {
            kind: *kind,
            path: rel,
            rows,
        });
    }
    Ok(out)
}

/// Check the `codes_sp` / `codes_te` columns of a Parquet file (lists of non-negative
/// integers, one width per column); with `required`, the file must have `id` and at least one
/// of them. Returns the number of rows.
fn check_codes(path: &Path, required: bool) -> Result<usize> {
    use arrow_array::Array;
    use arrow_array::cast::AsArray;
    use arrow_schema::DataType;
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    let file = File::open(path).at(path)?;
    let b = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| Error::input(path, "parquet", crate::error::Invalid::from_error(e)))?;
    let schema = b.schema().clone();
    let cols: Vec<&str> = ["codes_sp", "codes_te"]
        .into_iter()
        .filter(|c| schema.field_with_name(c).is_ok())
        .collect();
    if required {
        if schema.field_with_name("id").is_err() {
            return Err(Error::input(path, "column id", "missing"));
        }
        if cols.is_empty() {
            return Err(Error::input(
                path,
                "columns",
                "no codes column: expected codes_sp and/or codes_te",
            ));
        }
    }
    let reader = b
        .build()
        .map_err(|e| Error::input(path, "parquet", crate::error::Invalid::from_error(e)))?;
    let mut widths: Vec<Option<usize>> = vec![None; cols.len()];
    let mut rows = 0;
    for batch in reader {
        let batch = batch
            .map_err(|e| Error::input(path, "parquet", crate::error::Invalid::from_error(e)))?;
        for (ci, name) in cols.iter().enumerate() {
            let col = batch.column_by_name(name).expect("in schema");
            let Some((offsets, values)) = crate::report::latents::list_parts(col) else {
                return Err(Error::input(
                    path,
                    format!("column {name}"),
                    format!("expected a list of integers, found {}", col.data_type()),
                ));
            };
            let ints: Vec<Option<i64>> = match values.data_type() {
                DataType::Int64 => values
                    .as_primitive::<arrow_array::types::Int64Type>()
                    .iter()
                    .collect(),
                DataType::Int32 => values
                    .as_primitive::<arrow_array::types::Int32Type>()
                    .iter()
                    .map(|v| v.map(i64::from))
                    .collect(),
                DataType::UInt16 => values
                    .as_primitive::<arrow_array::types::UInt16Type>()
                    .iter()
                    .map(|v| v.map(i64::from))
                    .collect(),
                other => {
                    return Err(Error::input(
                        path,
                        format!("column {name}"),
                        format!("expected int64 or int32 codes, found {other}"),
                    ));
                }
            };
            for i in 0..batch.num_rows() {
                let row = rows + i;
                if col.is_null(i) {
                    return Err(Error::input(
                        path,
                        format!("row {row} column {name}"),
                        "null codes",
                    ));
                }
                let w = offsets[i + 1] - offsets[i];
                match widths[ci] {
                    None => widths[ci] = Some(w),
                    Some(w0) if w0 != w => {
                        return Err(Error::input(
                            path,
                            format!("row {row} column {name}"),
                            format!("{w} codes, but earlier rows have {w0}"),
                        ));
                    }
                    _ => {}
                }
                for v in &ints[offsets[i]..offsets[i + 1]] {
                    match v {
                        Some(c) if *c >= 0 => {}
                        _ => {
                            return Err(Error::input(
                                path,
                                format!("row {row} column {name}"),
                                format!("code {v:?} is not a non-negative integer"),
                            ));
                        }
                    }
                }
            }
        }
        rows += batch.num_rows();
    }
    Ok(rows)
}
