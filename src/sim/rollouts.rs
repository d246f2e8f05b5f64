//! `ROLLOUTS/rollouts.parquet`, the file `rollout` owns beside the recordings: one row per
//! episode — task, s, completion, success, clamps, the policy's latency, and the codes it
//! predicted at each query when it returned them. The report reads it (`--rollouts`).

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{Int64Builder, ListBuilder};
use arrow_array::{
    Array, ArrayRef, BooleanArray, Float64Array, Int64Array, ListArray, RecordBatch, StringArray,
};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde::Serialize;

use crate::error::{Error, Invalid, IoContext, Result};

/// The file's name inside the rollouts directory.
pub const ROLLOUTS: &str = "rollouts.parquet";

/// One rollout episode's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutRow {
    /// The episode file, relative to the rollouts directory (as in annotations.csv).
    pub episode: String,
    pub task: String,
    pub mode_scaler: f64,
    pub frames: usize,
    /// Key poses reached in order / key poses of the task.
    pub completion: f64,
    /// The task done: every key pose in order and the object taken / set down as the task
    /// asks (the episode ends there).
    pub success: bool,
    /// The frame at which it succeeded.
    pub success_frame: Option<usize>,
    pub key_poses: usize,
    /// Joint commands clamped to the position or velocity limits.
    pub clamps: u64,
    pub queries: usize,
    /// Mean wall time of a policy query (ms).
    pub policy_latency_ms: f64,
    /// The frame of each query, and the codes the policy returned there (when it did).
    #[serde(skip)]
    pub query_frames: Vec<i64>,
    #[serde(skip)]
    pub codes_sp: Option<Vec<Vec<i64>>>,
    #[serde(skip)]
    pub codes_te: Option<Vec<Vec<i64>>>,
    /// The latents of the predicted codes per query (when the policy returned them).
    #[serde(skip)]
    pub latents: Option<Vec<(Vec<f64>, Vec<f64>)>>,
}

/// `ROLLOUTS/latents.parquet`: the latents of the codes the policy predicted, one row per
/// query, in the latents table `report --latents` reads (id `rollout/<episode>/<frame>`).
pub const LATENTS: &str = "latents.parquet";

/// Write the predicted latents of every row that has them; false when none has.
pub fn write_latents(path: &Path, rows: &[RolloutRow]) -> Result<bool> {
    let mut ids = Vec::new();
    let (mut task, mut s, mut ep) = (Vec::new(), Vec::new(), Vec::new());
    let f32_list = || ListBuilder::new(arrow_array::builder::Float32Builder::new());
    let (mut zs, mut zt) = (f32_list(), f32_list());
    let (mut cs, mut ct) = (
        ListBuilder::new(Int64Builder::new()),
        ListBuilder::new(Int64Builder::new()),
    );
    for (i, r) in rows.iter().enumerate() {
        let Some(lat) = &r.latents else { continue };
        for (q, (a, b)) in lat.iter().enumerate() {
            ids.push(format!("rollout/{}/{}", r.episode, r.query_frames[q]));
            task.push(r.task.clone());
            s.push(r.mode_scaler);
            ep.push(i as i64);
            zs.values().extend(a.iter().map(|x| Some(*x as f32)));
            zs.append(true);
            zt.values().extend(b.iter().map(|x| Some(*x as f32)));
            zt.append(true);
            for (builder, codes) in [(&mut cs, &r.codes_sp), (&mut ct, &r.codes_te)] {
                match codes.as_ref().and_then(|c| c.get(q)) {
                    Some(c) => {
                        builder.values().append_slice(c);
                        builder.append(true);
                    }
                    None => builder.append(false),
                }
            }
        }
    }
    if ids.is_empty() {
        return Ok(false);
    }
    let n = ids.len();
    let cols: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from(ids)),
        Arc::new(StringArray::from_iter_values(std::iter::repeat_n(
            "rollout", n,
        ))),
        Arc::new(StringArray::from(task)),
        Arc::new(Float64Array::from(s)),
        Arc::new(zs.finish()),
        Arc::new(zt.finish()),
        Arc::new(Int64Array::from(ep)),
        Arc::new(Int64Array::from(vec![None::<i64>; n])),
        Arc::new(cs.finish()),
        Arc::new(ct.finish()),
    ];
    let schema = crate::report::latents::schema();
    let batch = RecordBatch::try_new(schema.clone(), cols)
        .map_err(|e| Error::input(path, "arrow", Invalid::from_error(e)))?;
    let f = File::create(path).at(path)?;
    let mut w = ArrowWriter::try_new(f, schema, Some(crate::sinks::parquet_properties(None)))
        .map_err(|e| Error::input(path, "parquet", Invalid::from_error(e)))?;
    w.write(&batch)
        .map_err(|e| Error::input(path, "parquet", Invalid::from_error(e)))?;
    w.close()
        .map_err(|e| Error::input(path, "parquet", Invalid::from_error(e)))?;
    Ok(true)
}

fn list_of_lists() -> DataType {
    let inner = DataType::List(Arc::new(Field::new("item", DataType::Int64, true)));
    DataType::List(Arc::new(Field::new("item", inner, true)))
}

/// Arrow schema of `rollouts.parquet`.
pub fn schema() -> SchemaRef {
    Arc::new(Schema::new(vec![
        Field::new("episode", DataType::Utf8, false),
        Field::new("task", DataType::Utf8, false),
        Field::new("mode_scaler", DataType::Float64, false),
        Field::new("frames", DataType::Int64, false),
        Field::new("completion", DataType::Float64, false),
        Field::new("success", DataType::Boolean, false),
        Field::new("success_frame", DataType::Int64, true),
        Field::new("key_poses", DataType::Int64, false),
        Field::new("clamps", DataType::Int64, false),
        Field::new("queries", DataType::Int64, false),
        Field::new("policy_latency_ms", DataType::Float64, true),
        Field::new(
            "query_frames",
            DataType::List(Arc::new(Field::new("item", DataType::Int64, true))),
            false,
        ),
        Field::new("codes_sp", list_of_lists(), true),
        Field::new("codes_te", list_of_lists(), true),
    ]))
}

fn nested(rows: &[RolloutRow], get: impl Fn(&RolloutRow) -> Option<&Vec<Vec<i64>>>) -> ArrayRef {
    let mut b = ListBuilder::new(ListBuilder::new(Int64Builder::new()));
    for r in rows {
        match get(r) {
            Some(qs) => {
                for q in qs {
                    b.values().values().append_slice(q);
                    b.values().append(true);
                }
                b.append(true);
            }
            None => b.append(false),
        }
    }
    Arc::new(b.finish())
}

/// Write the table (rows in episode order).
pub fn write(path: &Path, rows: &[RolloutRow], latency: bool) -> Result<()> {
    let mut frames = ListBuilder::new(Int64Builder::new());
    for r in rows {
        frames.values().append_slice(&r.query_frames);
        frames.append(true);
    }
    // Latency is wall time: null unless asked for (`--record-latency`), so the file is the
    // same bytes for the same inputs.
    let lat: Vec<Option<f64>> = rows
        .iter()
        .map(|r| latency.then_some(r.policy_latency_ms))
        .collect();
    let cols: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.episode.as_str()),
        )),
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.task.as_str()),
        )),
        Arc::new(Float64Array::from_iter_values(
            rows.iter().map(|r| r.mode_scaler),
        )),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.frames as i64),
        )),
        Arc::new(Float64Array::from_iter_values(
            rows.iter().map(|r| r.completion),
        )),
        Arc::new(BooleanArray::from(
            rows.iter().map(|r| r.success).collect::<Vec<_>>(),
        )),
        Arc::new(Int64Array::from(
            rows.iter()
                .map(|r| r.success_frame.map(|f| f as i64))
                .collect::<Vec<_>>(),
        )),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.key_poses as i64),
        )),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.clamps as i64),
        )),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|r| r.queries as i64),
        )),
        Arc::new(Float64Array::from(lat)),
        Arc::new(frames.finish()),
        nested(rows, |r| r.codes_sp.as_ref()),
        nested(rows, |r| r.codes_te.as_ref()),
    ];
    let batch = RecordBatch::try_new(schema(), cols)
        .map_err(|e| Error::input(path, "arrow", Invalid::from_error(e)))?;
    let f = File::create(path).at(path)?;
    let mut w = ArrowWriter::try_new(
        f,
        schema(),
        Some(crate::sinks::parquet_properties(Some(&["task"]))),
    )
    .map_err(|e| Error::input(path, "parquet", Invalid::from_error(e)))?;
    w.write(&batch)
        .map_err(|e| Error::input(path, "parquet", Invalid::from_error(e)))?;
    w.close()
        .map_err(|e| Error::input(path, "parquet", Invalid::from_error(e)))?;
    Ok(())
}

/// What the report needs of a rollouts table: (episode, task, s, completion, success) per row.
pub struct Outcome {
    pub episode: String,
    pub task: String,
    pub mode_scaler: f64,
    pub completion: f64,
    pub success: bool,
    /// Predicted codes per query (flattened position-major), when the policy returned them.
    pub codes_sp: Option<Vec<Vec<i64>>>,
    pub codes_te: Option<Vec<Vec<i64>>>,
}

/// Read `rollouts.parquet` (this layout; another file is an error naming the column).
pub fn read(path: &Path) -> Result<Vec<Outcome>> {
    let err =
        |e: parquet::errors::ParquetError| Error::input(path, "parquet", Invalid::from_error(e));
    let f = File::open(path).at(path)?;
    let r = ParquetRecordBatchReaderBuilder::try_new(f)
        .map_err(err)?
        .build()
        .map_err(err)?;
    let mut out = Vec::new();
    for b in r {
        let b = b.map_err(|e| Error::input(path, "arrow", Invalid::from_error(e)))?;
        let col = |name: &str| {
            b.column_by_name(name)
                .cloned()
                .ok_or_else(|| Error::input(path, name, "missing column (not a rollouts.parquet?)"))
        };
        let strings = |name: &str| -> Result<StringArray> {
            col(name)?
                .as_any()
                .downcast_ref::<StringArray>()
                .cloned()
                .ok_or_else(|| Error::input(path, name, "not a string column"))
        };
        let floats = |name: &str| -> Result<Float64Array> {
            col(name)?
                .as_any()
                .downcast_ref::<Float64Array>()
                .cloned()
                .ok_or_else(|| Error::input(path, name, "not a float64 column"))
        };
        let (ep, task) = (strings("episode")?, strings("task")?);
        let (s, comp) = (floats("mode_scaler")?, floats("completion")?);
        let succ = col("success")?
            .as_any()
            .downcast_ref::<BooleanArray>()
            .cloned()
            .ok_or_else(|| Error::input(path, "success", "not a boolean column"))?;
        let codes = |name: &str| -> Result<Vec<Option<Vec<Vec<i64>>>>> {
            let c = col(name)?;
            let l = c
                .as_any()
                .downcast_ref::<ListArray>()
                .ok_or_else(|| Error::input(path, name, "not a list of lists of int64"))?;
            (0..l.len())
                .map(|i| {
                    if l.is_null(i) {
                        return Ok(None);
                    }
                    let inner = l.value(i);
                    let inner = inner
                        .as_any()
                        .downcast_ref::<ListArray>()
                        .ok_or_else(|| Error::input(path, name, "not a list of lists of int64"))?;
                    (0..inner.len())
                        .map(|q| {
                            let v = inner.value(q);
                            v.as_any()
                                .downcast_ref::<Int64Array>()
                                .map(|a| a.values().to_vec())
                                .ok_or_else(|| Error::input(path, name, "not int64 codes"))
                        })
                        .collect::<Result<Vec<_>>>()
                        .map(Some)
                })
                .collect()
        };
        let (csp, cte) = (codes("codes_sp")?, codes("codes_te")?);
        for i in 0..b.num_rows() {
            out.push(Outcome {
                episode: ep.value(i).to_string(),
                task: task.value(i).to_string(),
                mode_scaler: s.value(i),
                completion: comp.value(i),
                success: succ.value(i),
                codes_sp: csp[i].clone(),
                codes_te: cte[i].clone(),
            });
        }
    }
    Ok(out)
}
