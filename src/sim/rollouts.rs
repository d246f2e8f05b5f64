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
}

/// `ROLLOUTS/latents.parquet`: the latents of the codes the policy predicted, one row per
/// query, in the latents table `report --latents` reads (id `rollout/<episode>/<frame>`).
pub const LATENTS: &str = "latents.parquet";

/// One episode's predicted latents, a (z_sp, z_te) pair per query, as `latents.parquet` stores
/// them (f32).
pub type Latents = Vec<(Vec<f32>, Vec<f32>)>;

/// Where `rollout` spools each finished episode's latents until it writes `latents.parquet`
/// (inside its staging directory). At the paper's query rate, every frame, a 21 s episode has
/// ~1 000 queries of ~10 KB latents each: held for a whole run they took gigabytes.
const SPOOL: &str = ".latents";

fn spool_part(root: &Path, index: usize) -> std::path::PathBuf {
    root.join(SPOOL).join(format!("{index:06}.parquet"))
}

/// Spool episode `index`'s latents (rows `rollout/<episode>/<frame>` of the latents table), so
/// a run holds one episode's latents at a time; [`write_latents`] gathers them.
pub fn spool_latents(root: &Path, index: usize, row: &RolloutRow, lat: &Latents) -> Result<()> {
    let path = spool_part(root, index);
    let dir = root.join(SPOOL);
    std::fs::create_dir_all(&dir).at(&dir)?;
    let n = lat.len();
    let f32_list = || ListBuilder::new(arrow_array::builder::Float32Builder::new());
    let (mut zs, mut zt) = (f32_list(), f32_list());
    let (mut cs, mut ct) = (
        ListBuilder::new(Int64Builder::new()),
        ListBuilder::new(Int64Builder::new()),
    );
    for (q, (a, b)) in lat.iter().enumerate() {
        zs.values().append_slice(a);
        zs.append(true);
        zt.values().append_slice(b);
        zt.append(true);
        for (builder, codes) in [(&mut cs, &row.codes_sp), (&mut ct, &row.codes_te)] {
            match codes.as_ref().and_then(|c| c.get(q)) {
                Some(c) => {
                    builder.values().append_slice(c);
                    builder.append(true);
                }
                None => builder.append(false),
            }
        }
    }
    let cols: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from_iter_values(
            row.query_frames[..n]
                .iter()
                .map(|f| format!("rollout/{}/{f}", row.episode)),
        )),
        Arc::new(StringArray::from_iter_values(std::iter::repeat_n(
            "rollout", n,
        ))),
        Arc::new(StringArray::from_iter_values(std::iter::repeat_n(
            row.task.as_str(),
            n,
        ))),
        Arc::new(Float64Array::from(vec![row.mode_scaler; n])),
        Arc::new(zs.finish()),
        Arc::new(zt.finish()),
        Arc::new(Int64Array::from(vec![index as i64; n])),
        Arc::new(Int64Array::from(vec![None::<i64>; n])),
        Arc::new(cs.finish()),
        Arc::new(ct.finish()),
    ];
    let schema = crate::report::latents::schema();
    let batch = RecordBatch::try_new(schema.clone(), cols)
        .map_err(|e| Error::input(&path, "arrow", Invalid::from_error(e)))?;
    let f = File::create(&path).at(&path)?;
    let mut w = ArrowWriter::try_new(
        f,
        schema,
        Some(crate::dataset::parquet::parquet_properties(None)),
    )
    .map_err(|e| Error::input(&path, "parquet", Invalid::from_error(e)))?;
    w.write(&batch)
        .map_err(|e| Error::input(&path, "parquet", Invalid::from_error(e)))?;
    w.close()
        .map_err(|e| Error::input(&path, "parquet", Invalid::from_error(e)))?;
    Ok(())
}

/// Gather the spooled latents of episodes `0..episodes`, in episode order, into `path` (a row
/// group an episode, so memory holds one episode's at a time, whatever the run's length), and
/// remove the spool; false when no episode had latents.
pub fn write_latents(root: &Path, path: &Path, episodes: usize) -> Result<bool> {
    let dir = root.join(SPOOL);
    if !dir.exists() {
        return Ok(false);
    }
    let schema = crate::report::latents::schema();
    let mut w: Option<ArrowWriter<File>> = None;
    let parquet_err =
        |e: parquet::errors::ParquetError| Error::input(path, "parquet", Invalid::from_error(e));
    for i in 0..episodes {
        let part = spool_part(root, i);
        if !part.exists() {
            continue;
        }
        let read = |e: parquet::errors::ParquetError| {
            Error::input(&part, "parquet", Invalid::from_error(e))
        };
        let reader = ParquetRecordBatchReaderBuilder::try_new(File::open(&part).at(&part)?)
            .map_err(read)?
            .build()
            .map_err(read)?;
        if w.is_none() {
            let f = File::create(path).at(path)?;
            w = Some(
                ArrowWriter::try_new(
                    f,
                    schema.clone(),
                    Some(crate::dataset::parquet::parquet_properties(None)),
                )
                .map_err(parquet_err)?,
            );
        }
        let wr = w.as_mut().expect("opened above");
        for b in reader {
            let b = b.map_err(|e| Error::input(&part, "arrow", Invalid::from_error(e)))?;
            wr.write(&b).map_err(parquet_err)?;
        }
        wr.flush().map_err(parquet_err)?;
    }
    std::fs::remove_dir_all(&dir).at(&dir)?;
    match w {
        Some(w) => {
            w.close().map_err(parquet_err)?;
            Ok(true)
        }
        None => Ok(false),
    }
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
        Some(crate::dataset::parquet::parquet_properties(Some(&["task"]))),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn row(episode: &str, queries: usize) -> RolloutRow {
        RolloutRow {
            episode: episode.into(),
            task: "pick".into(),
            mode_scaler: 0.1,
            frames: 10,
            completion: 0.0,
            success: false,
            success_frame: None,
            key_poses: 1,
            clamps: 0,
            queries,
            policy_latency_ms: 0.0,
            query_frames: (0..queries as i64).map(|q| q * 5).collect(),
            codes_sp: Some(vec![vec![1, 2]; queries]),
            codes_te: None,
        }
    }

    #[test]
    fn spooled_latents_gather_in_episode_order_and_the_spool_goes() {
        let dir = std::env::temp_dir().join(format!("momo-latents-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join(LATENTS);
        assert!(!write_latents(&dir, &out, 3).unwrap(), "no spool: no file");
        assert!(!out.exists());
        // episodes finish out of order (two children); episode 1 had no latents
        let lat = |x: f32, n: usize| vec![(vec![x; 4], vec![-x; 4]); n];
        spool_latents(&dir, 2, &row("b.hdf5", 1), &lat(2.0, 1)).unwrap();
        spool_latents(&dir, 0, &row("a.hdf5", 2), &lat(1.0, 2)).unwrap();
        assert!(write_latents(&dir, &out, 3).unwrap());
        assert!(!dir.join(SPOOL).exists());
        let r = ParquetRecordBatchReaderBuilder::try_new(File::open(&out).unwrap()).unwrap();
        assert_eq!(r.metadata().num_row_groups(), 2, "a row group an episode");
        let batches: Vec<RecordBatch> = r.build().unwrap().map(|b| b.unwrap()).collect();
        let ids: Vec<String> = batches
            .iter()
            .flat_map(|b| {
                let c = b.column(0).as_any().downcast_ref::<StringArray>().unwrap();
                (0..c.len())
                    .map(|i| c.value(i).to_string())
                    .collect::<Vec<_>>()
            })
            .collect();
        assert_eq!(
            ids,
            ["rollout/a.hdf5/0", "rollout/a.hdf5/5", "rollout/b.hdf5/0"]
        );
        let ep: Vec<i64> = batches
            .iter()
            .flat_map(|b| {
                let c = b.column(6).as_any().downcast_ref::<Int64Array>().unwrap();
                c.values().to_vec()
            })
            .collect();
        assert_eq!(ep, [0, 0, 2]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
