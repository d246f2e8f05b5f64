//! Reader of latents Parquet files (`report --latents`), the table a trainer writes for every
//! chunk or rollout it encodes: `id`, `source` (`train` | `rollout`), `task`, `mode_scaler`,
//! and one float list column per latent stream (`z_sp`, `z_te`); optional `episode_index`,
//! `chunk_id`, `codes_sp`, `codes_te`. Layout: `schemas/latents.table.json`.
//!
//! Lists may be `list`, `large_list` or `fixed_size_list` of float32 or float64 (what pyarrow,
//! polars and pandas write); strings `string`, `large_string` or `string_view`. Every row of a
//! stream must have the same width, across all files.

use std::collections::HashSet;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type};
use arrow_array::{Array, ArrayRef};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use super::LatentLabel;
use crate::error::{Error, Result};

/// The latent streams a file may carry.
pub const STREAMS: [&str; 2] = ["z_sp", "z_te"];

/// The documented layout (for `schemas/latents.table.json`); float32 lists, as trainers write.
pub fn schema() -> SchemaRef {
    let list = |t: DataType| DataType::List(Arc::new(Field::new("item", t, true)));
    Arc::new(Schema::new(vec![
        Field::new("id", DataType::Utf8, false),
        Field::new("source", DataType::Utf8, false),
        Field::new("task", DataType::Utf8, false),
        Field::new("mode_scaler", DataType::Float64, false),
        Field::new("z_sp", list(DataType::Float32), false),
        Field::new("z_te", list(DataType::Float32), false),
        Field::new("episode_index", DataType::Int64, true),
        Field::new("chunk_id", DataType::Int64, true),
        Field::new("codes_sp", list(DataType::Int64), true),
        Field::new("codes_te", list(DataType::Int64), true),
    ]))
}

/// Latent rows of one stream, in the precision they were stored in.
#[derive(Debug, Clone)]
pub enum Rows {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

impl Rows {
    fn push_f64(&mut self, v: f64) {
        match self {
            Rows::F32(x) => x.push(v as f32),
            Rows::F64(x) => x.push(v),
        }
    }
}

/// One stream: its width and the train and rollout rows (row-major).
#[derive(Debug, Clone)]
pub struct Stream {
    pub name: String,
    pub dim: usize,
    pub train: Rows,
    pub rollout: Rows,
}

/// All latents of the given files.
#[derive(Debug, Clone)]
pub struct Latents {
    pub files: Vec<PathBuf>,
    pub train: Vec<LatentLabel>,
    pub rollout: Vec<LatentLabel>,
    pub streams: Vec<Stream>,
}

fn elem_type(dt: &DataType) -> Option<&DataType> {
    match dt {
        DataType::List(f) | DataType::LargeList(f) | DataType::FixedSizeList(f, _) => {
            Some(f.data_type())
        }
        _ => None,
    }
}

fn strings(path: &Path, name: &str, col: &ArrayRef) -> Result<Vec<Option<String>>> {
    let get = |i: usize| -> Option<String> {
        if col.is_null(i) {
            return None;
        }
        if let Some(a) = col.as_string_opt::<i32>() {
            Some(a.value(i).to_string())
        } else if let Some(a) = col.as_string_opt::<i64>() {
            Some(a.value(i).to_string())
        } else {
            col.as_string_view_opt().map(|a| a.value(i).to_string())
        }
    };
    if !matches!(
        col.data_type(),
        DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View
    ) {
        return Err(Error::input(
            path,
            format!("column {name}"),
            format!("expected strings, found {}", col.data_type()),
        ));
    }
    Ok((0..col.len()).map(get).collect())
}

/// `(offsets, values)` of a list column (list, large_list or fixed_size_list).
pub(crate) fn list_parts(col: &ArrayRef) -> Option<(Vec<usize>, ArrayRef)> {
    match col.data_type() {
        DataType::List(_) => {
            let l = col.as_list::<i32>();
            Some((
                l.value_offsets().iter().map(|o| *o as usize).collect(),
                l.values().clone(),
            ))
        }
        DataType::LargeList(_) => {
            let l = col.as_list::<i64>();
            Some((
                l.value_offsets().iter().map(|o| *o as usize).collect(),
                l.values().clone(),
            ))
        }
        DataType::FixedSizeList(_, w) => {
            let l = col.as_fixed_size_list();
            let w = *w as usize;
            // a sliced fixed-size list starts at its offset in the values
            let off = l.offset() * w;
            Some((
                (0..=l.len()).map(|i| off + i * w).collect(),
                l.values().clone(),
            ))
        }
        _ => None,
    }
}

/// The latent streams every file carries, each with its precision, decided from the files'
/// schemas before any row is read (empty rows, dimension still unknown).
fn plan_streams(files: &[PathBuf]) -> Result<Vec<Stream>> {
    let mut present: Option<Vec<String>> = None;
    let mut f64_streams: HashSet<String> = HashSet::new();
    for path in files {
        let file = File::open(path)
            .map_err(|e| Error::input(path, "file", crate::error::Invalid::from_error(e)))?;
        let b = ParquetRecordBatchReaderBuilder::try_new(file)
            .map_err(|e| Error::input(path, "parquet", crate::error::Invalid::from_error(e)))?;
        let schema = b.schema().clone();
        for need in ["id", "source", "task", "mode_scaler"] {
            if schema.field_with_name(need).is_err() {
                return Err(Error::input(
                    path,
                    format!("column {need}"),
                    "missing (latents need id, source, task, mode_scaler and z_sp and/or z_te)",
                ));
            }
        }
        let mut here = Vec::new();
        for s in STREAMS {
            if let Ok(f) = schema.field_with_name(s) {
                match elem_type(f.data_type()) {
                    Some(DataType::Float32) => {}
                    Some(DataType::Float64) => {
                        f64_streams.insert(s.to_string());
                    }
                    _ => {
                        return Err(Error::input(
                            path,
                            format!("column {s}"),
                            format!(
                                "expected a list of float32 or float64, found {}",
                                f.data_type()
                            ),
                        ));
                    }
                }
                here.push(s.to_string());
            }
        }
        if here.is_empty() {
            return Err(Error::input(
                path,
                "columns",
                "no latent column: expected z_sp and/or z_te",
            ));
        }
        match &present {
            None => present = Some(here),
            Some(p) if *p != here => {
                return Err(Error::input(
                    path,
                    "columns",
                    format!(
                        "carries latent streams {here:?}, but {} carries {p:?}; every latents file must carry the same streams",
                        files[0].display()
                    ),
                ));
            }
            _ => {}
        }
    }
    let names = present.unwrap_or_default();
    let streams: Vec<Stream> = names
        .iter()
        .map(|n| {
            let rows = || {
                if f64_streams.contains(n) {
                    Rows::F64(Vec::new())
                } else {
                    Rows::F32(Vec::new())
                }
            };
            Stream {
                name: n.clone(),
                dim: 0,
                train: rows(),
                rollout: rows(),
            }
        })
        .collect();
    Ok(streams)
}

/// Read and check every latents file; all files must carry the same streams.
pub fn read(files: &[PathBuf]) -> Result<Latents> {
    let mut streams = plan_streams(files)?;
    let mut train = Vec::new();
    let mut rollout = Vec::new();
    let mut ids: HashSet<String> = HashSet::new();
    let mut first_width: Vec<Option<(PathBuf, String)>> = vec![None; streams.len()];
    for path in files {
        let file = File::open(path)
            .map_err(|e| Error::input(path, "file", crate::error::Invalid::from_error(e)))?;
        let reader = ParquetRecordBatchReaderBuilder::try_new(file)
            .and_then(|b| b.with_batch_size(4096).build())
            .map_err(|e| Error::input(path, "parquet", crate::error::Invalid::from_error(e)))?;
        let mut row0 = 0usize;
        for batch in reader {
            let batch = batch
                .map_err(|e| Error::input(path, "parquet", crate::error::Invalid::from_error(e)))?;
            let is_train = labels(path, &batch, row0, &mut ids, &mut train, &mut rollout)?;
            for (si, st) in streams.iter_mut().enumerate() {
                add_vectors(path, &batch, row0, &is_train, st, &mut first_width[si])?;
            }
            row0 += batch.num_rows();
        }
    }
    Ok(Latents {
        files: files.to_vec(),
        train,
        rollout,
        streams,
    })
}

/// One batch's labels, appended to `train` / `rollout` (ids unique across every file);
/// returns which rows are training rows.
fn labels(
    path: &Path,
    batch: &arrow_array::RecordBatch,
    row0: usize,
    ids: &mut HashSet<String>,
    train: &mut Vec<LatentLabel>,
    rollout: &mut Vec<LatentLabel>,
) -> Result<Vec<bool>> {
    let col = |n: &str| batch.column_by_name(n).expect("checked").clone();
    let id = strings(path, "id", &col("id"))?;
    let source = strings(path, "source", &col("source"))?;
    let task = strings(path, "task", &col("task"))?;
    let s_col = col("mode_scaler");
    let s: Vec<Option<f64>> = match s_col.data_type() {
        DataType::Float64 => s_col.as_primitive::<Float64Type>().iter().collect(),
        DataType::Float32 => s_col
            .as_primitive::<Float32Type>()
            .iter()
            .map(|v| v.map(f64::from))
            .collect(),
        other => {
            return Err(Error::input(
                path,
                "column mode_scaler",
                format!("expected float64, found {other}"),
            ));
        }
    };
    let mut is_train = Vec::with_capacity(batch.num_rows());
    for i in 0..batch.num_rows() {
        let row = row0 + i;
        let (Some(id), Some(src), Some(task), Some(s)) =
            (id[i].clone(), source[i].as_deref(), task[i].clone(), s[i])
        else {
            return Err(Error::input(
                path,
                format!("row {row}"),
                "null in id, source, task or mode_scaler",
            ));
        };
        crate::episode::ModeScaler::new(s)
            .map_err(|e| Error::input(path, format!("row {row} ({id}) mode_scaler"), e))?;
        let t = match src {
            "train" => true,
            "rollout" => false,
            other => {
                return Err(Error::input(
                    path,
                    format!("row {row} ({id}) source"),
                    format!("{other:?} is neither \"train\" nor \"rollout\""),
                ));
            }
        };
        if !ids.insert(id.clone()) {
            return Err(Error::input(
                path,
                format!("row {row} id"),
                format!("{id:?} appears more than once in the latents"),
            ));
        }
        let label = LatentLabel {
            id,
            task,
            mode_scaler: s,
        };
        if t {
            train.push(label)
        } else {
            rollout.push(label)
        }
        is_train.push(t);
    }
    Ok(is_train)
}

/// One batch's vectors of stream `st`, appended to its train or rollout rows; every vector of
/// a stream has the width of the first one (`first`: where that was).
fn add_vectors(
    path: &Path,
    batch: &arrow_array::RecordBatch,
    row0: usize,
    is_train: &[bool],
    st: &mut Stream,
    first: &mut Option<(PathBuf, String)>,
) -> Result<()> {
    let first_width = first;
    let col = |n: &str| batch.column_by_name(n).expect("checked").clone();
    let c = col(&st.name);
    let (offsets, values) = list_parts(&c).expect("checked list type");
    if values.null_count() > 0 {
        return Err(Error::input(
            path,
            format!("column {}", st.name),
            "null values inside a latent vector",
        ));
    }
    for i in 0..batch.num_rows() {
        let row = row0 + i;
        let w = offsets[i + 1] - offsets[i];
        if c.is_null(i) || w == 0 {
            return Err(Error::input(
                path,
                format!("row {row} column {}", st.name),
                "empty or null latent vector",
            ));
        }
        match &*first_width {
            None => {
                st.dim = w;
                *first_width = Some((path.to_path_buf(), format!("row {row}")));
            }
            Some((p0, r0)) if w != st.dim => {
                return Err(Error::input(
                    path,
                    format!("row {row} column {}", st.name),
                    format!(
                        "latent width {w}, but {} {r0} has width {}: every {} vector must have the same width",
                        p0.display(),
                        st.dim,
                        st.name
                    ),
                ));
            }
            _ => {}
        }
        let dst = if is_train[i] {
            &mut st.train
        } else {
            &mut st.rollout
        };
        let range = offsets[i]..offsets[i + 1];
        match (values.data_type(), &mut *dst) {
            (DataType::Float32, Rows::F32(out)) => {
                out.extend_from_slice(&values.as_primitive::<Float32Type>().values()[range])
            }
            (DataType::Float32, d) => {
                for v in &values.as_primitive::<Float32Type>().values()[range] {
                    d.push_f64(*v as f64);
                }
            }
            (_, Rows::F64(out)) => {
                out.extend_from_slice(&values.as_primitive::<Float64Type>().values()[range])
            }
            (_, d) => {
                for v in &values.as_primitive::<Float64Type>().values()[range] {
                    d.push_f64(*v);
                }
            }
        }
    }
    Ok(())
}
