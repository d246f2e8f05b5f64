//! `features/chunks.parquet` and `features/features.hdf5`, the two files `features` owns: the
//! chunk table's schema, its batch builder, and the writer of both (one row group and one
//! append per batch). Read by `pair-swaps` (chunk ids) and trainers.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{
    ArrayRef, FixedSizeListArray, Float64Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use hdf5_pure::{AttrValue, MaxExtent};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::{ArrowWriter, ProjectionMask};
use parquet::file::properties::WriterProperties;

use crate::error::{Error, IoContext, Result};
use crate::features::{ChunkFeatures, ChunkParams};
use crate::manifest::EpisodeEntry;

/// The motion-metric columns of `chunks.parquet`, in order.
pub const METRIC_COLUMNS: [&str; 8] = [
    "speed_mean",
    "accel_mean",
    "jerk_mean",
    "pause_fraction",
    "path_length",
    "pitch_mean",
    "pitch_end",
    "ee_speed_mean",
];

/// Arrow schema of `features/chunks.parquet`.
pub fn chunks_schema(dct_len: i32) -> SchemaRef {
    let mut fields = vec![
        Field::new("chunk_id", DataType::Int64, false),
        Field::new("episode_index", DataType::Int64, false),
        Field::new("start_frame", DataType::Int64, false),
        Field::new("padded_frames", DataType::Int64, false),
        Field::new("phase", DataType::Float64, false),
        Field::new("task", DataType::Utf8, false),
        Field::new("mode", DataType::Utf8, true),
        Field::new("mode_scaler", DataType::Float64, false),
        Field::new("split", DataType::Utf8, false),
        Field::new(
            "dct",
            DataType::FixedSizeList(
                Arc::new(Field::new("item", DataType::Float64, false)),
                dct_len,
            ),
            false,
        ),
    ];
    for m in METRIC_COLUMNS {
        fields.push(Field::new(m, DataType::Float64, false));
    }
    Arc::new(Schema::new(fields))
}

/// Parquet properties of the chunk table (dictionaries on the string columns, `dct` plain).
pub fn props() -> WriterProperties {
    super::parquet::parquet_properties_with(Some(&["task", "mode", "split"]), &["dct.list.item"])
}

/// `features/chunks.parquet` and `features/features.hdf5`, written batch by batch.
pub struct FeatureWriter {
    writer: ArrowWriter<File>,
    arrays: ChunkArrays,
    pq_path: PathBuf,
    chunks: usize,
}

impl FeatureWriter {
    /// Create both files in `dir` (a staged `features/`), for chunks of `p` with `joints`
    /// joints of the dataset's sorted `tasks`.
    pub fn create(
        dir: &Path,
        schema: SchemaRef,
        p: &ChunkParams,
        tasks: &[String],
        joint_names: &[String],
    ) -> Result<FeatureWriter> {
        let pq_path = dir.join(crate::dataset::CHUNKS);
        let file = File::create(&pq_path).at(&pq_path)?;
        let writer = ArrowWriter::try_new(file, schema, Some(props()))
            .map_err(|e| Error::input(&pq_path, "parquet", crate::error::Invalid::from_error(e)))?;
        // features.hdf5 grows batch by batch (appendable datasets), so memory holds one batch.
        let arrays = ChunkArrays::create(
            &dir.join(crate::dataset::FEATURE_ARRAYS),
            p,
            joint_names.len(),
            tasks,
            joint_names,
        )?;
        Ok(FeatureWriter {
            writer,
            arrays,
            pq_path,
            chunks: 0,
        })
    }

    /// Write one batch: one row group, one append.
    pub fn write(&mut self, batch: &RecordBatch, arr: &ArraysBatch) -> Result<()> {
        let pq_err = |e: parquet::errors::ParquetError| {
            Error::input(
                &self.pq_path,
                "parquet",
                crate::error::Invalid::from_error(e),
            )
        };
        // Two files with nothing in common, written at once: the writer's turn per batch is
        // the longer of the two, not their sum, and the computing of the next batch gets the
        // time back. The Parquet error is reported first, as when they were written in turn.
        let writer = &mut self.writer;
        let (pq, h5) = rayon::join(
            || {
                // One row group per batch: the writer holds no more than a batch.
                writer.write(batch)?;
                writer.flush()
            },
            || self.arrays.append(arr),
        );
        pq.map_err(pq_err)?;
        h5?;
        self.chunks += batch.num_rows();
        Ok(())
    }

    /// Close both files (`Err`, naming `manifest`, when there is no chunk at all).
    pub fn close(self, manifest: &Path, chunk: usize) -> Result<usize> {
        if self.chunks == 0 {
            // The data's condition, not the command line's: exit 1.
            return Err(Error::input(
                manifest,
                "episodes",
                format!(
                    "no chunks: every episode is shorter than --chunk {} and --no-pad was given",
                    chunk
                ),
            ));
        }
        let pq_path = self.pq_path.clone();
        self.writer
            .close()
            .map_err(|e| Error::input(&pq_path, "parquet", crate::error::Invalid::from_error(e)))?;
        self.arrays.close()?;
        Ok(self.chunks)
    }
}

/// The columns of one batch of `chunks.parquet` rows, filled chunk by chunk.
#[derive(Default)]
pub struct ColumnBuffers {
    pub ids: Vec<i64>,
    eps: Vec<i64>,
    starts: Vec<i64>,
    padded: Vec<i64>,
    phase: Vec<f64>,
    task: Vec<String>,
    mode: Vec<Option<&'static str>>,
    s: Vec<f64>,
    split: Vec<&'static str>,
    dct: Vec<f64>,
    metrics: [Vec<f64>; 8],
}

impl ColumnBuffers {
    /// Add chunk `c` (id `id`) of episode `e`, which has `len` frames.
    pub fn push(&mut self, id: i64, e: &EpisodeEntry, c: &ChunkFeatures, len: usize) {
        self.ids.push(id);
        self.eps.push(e.index as i64);
        self.starts.push(c.start as i64);
        self.padded.push(c.padded as i64);
        self.phase.push(if len > 1 {
            c.start as f64 / (len - 1) as f64
        } else {
            0.0
        });
        self.task.push(e.task.clone());
        self.mode.push(e.mode.map(|m| m.as_str()));
        self.s.push(e.mode_scaler);
        self.split.push(e.split.as_str());
        self.dct.extend_from_slice(&c.dct);
        let m = &c.metrics;
        let vals = [
            m.speed_mean,
            m.accel_mean,
            m.jerk_mean,
            m.pause_fraction,
            m.path_length,
            m.pitch_mean,
            m.pitch_end,
            m.ee_speed_mean,
        ];
        for (col, v) in self.metrics.iter_mut().zip(vals) {
            col.push(v);
        }
    }

    /// The batch, in [`chunks_schema`]'s columns.
    pub fn finish(
        self,
        schema: SchemaRef,
        dct_len: i32,
    ) -> std::result::Result<RecordBatch, arrow_schema::ArrowError> {
        let dct = FixedSizeListArray::try_new(
            Arc::new(Field::new("item", DataType::Float64, false)),
            dct_len,
            Arc::new(Float64Array::from(self.dct)),
            None,
        )?;
        let mut cols: Vec<ArrayRef> = vec![
            Arc::new(Int64Array::from(self.ids)),
            Arc::new(Int64Array::from(self.eps)),
            Arc::new(Int64Array::from(self.starts)),
            Arc::new(Int64Array::from(self.padded)),
            Arc::new(Float64Array::from(self.phase)),
            Arc::new(StringArray::from(self.task)),
            Arc::new(StringArray::from(self.mode)),
            Arc::new(Float64Array::from(self.s)),
            Arc::new(StringArray::from(self.split)),
            Arc::new(dct),
        ];
        for m in self.metrics {
            cols.push(Arc::new(Float64Array::from(m)));
        }
        RecordBatch::try_new(schema, cols)
    }
}

/// One batch of chunk arrays for `features.hdf5`, little-endian bytes for the array-typed ones.
#[derive(Default)]
pub struct ArraysBatch {
    pub actions: Vec<u8>,
    pub dct: Vec<u8>,
    pub ids: Vec<i64>,
    pub episodes: Vec<i64>,
    pub starts: Vec<i64>,
    pub tasks: Vec<i64>,
    pub scalers: Vec<f64>,
}

impl ArraysBatch {
    /// Fill these arrays (their old contents dropped, their memory kept: a batch is tens of
    /// MB, and memory the process has not touched yet costs a page fault a page) from a batch
    /// of `chunks.parquet` rows (read from `path`): each row's action window, cut from its
    /// episode's actions (`actions_of(episode)`, asked once per run of rows of one episode),
    /// its DCT as float32, its id, episode, start, task index (its position in `tasks`) and
    /// scaler. `shape` is (chunk length, joints, DCT width).
    pub fn fill(
        &mut self,
        batch: &RecordBatch,
        path: &Path,
        tasks: &[String],
        shape: (usize, usize, usize),
        actions_of: &mut dyn FnMut(usize) -> Result<Vec<f32>>,
    ) -> Result<()> {
        let int = |name: &str| -> Result<Int64Array> {
            batch
                .column_by_name(name)
                .and_then(|c| c.as_any().downcast_ref::<Int64Array>().cloned())
                .ok_or_else(|| Error::input(path, name, "missing or not int64"))
        };
        let (ids, eps, starts) = (int("chunk_id")?, int("episode_index")?, int("start_frame")?);
        let task = batch
            .column_by_name("task")
            .and_then(|c| c.as_any().downcast_ref::<StringArray>().cloned())
            .ok_or_else(|| Error::input(path, "task", "missing or not a string"))?;
        let scaler = batch
            .column_by_name("mode_scaler")
            .and_then(|c| c.as_any().downcast_ref::<Float64Array>().cloned())
            .ok_or_else(|| Error::input(path, "mode_scaler", "missing or not float64"))?;
        let dct = batch
            .column_by_name("dct")
            .and_then(|c| c.as_any().downcast_ref::<FixedSizeListArray>().cloned())
            .ok_or_else(|| Error::input(path, "dct", "missing or not a fixed-size list"))?;
        let dct_values = dct
            .values()
            .as_any()
            .downcast_ref::<Float64Array>()
            .ok_or_else(|| Error::input(path, "dct", "not float64"))?
            .clone();
        let arr = self;
        arr.clear();
        let (chunk, joints, width) = shape;
        let rows = batch.num_rows();
        arr.actions.reserve(rows * chunk * joints * 4);
        arr.dct.reserve(rows * width * 4);
        let mut current: Option<(usize, Vec<f32>)> = None;
        for r in 0..rows {
            let ep = eps.value(r) as usize;
            if current.as_ref().is_none_or(|(i, _)| *i != ep) {
                current = Some((ep, actions_of(ep)?));
            }
            let a: &[f32] = &current.as_ref().expect("read").1;
            // The window straight from the recorded float32s (what `features::window` gives,
            // as f64, converts back to the same bits), the frames past the end repeating the
            // last one.
            let len = a.len() / joints;
            let start = starts.value(r) as usize;
            let end = (start + chunk).min(len);
            push_le(&mut arr.actions, &a[start.min(end) * joints..end * joints]);
            for _ in end.max(start)..start + chunk {
                push_le(&mut arr.actions, &a[(len - 1) * joints..]);
            }
            let at = arr.dct.len();
            arr.dct.resize(at + width * 4, 0);
            let dct = &dct_values.values()[r * width..(r + 1) * width];
            for (out, v) in arr.dct[at..].chunks_exact_mut(4).zip(dct) {
                out.copy_from_slice(&(*v as f32).to_le_bytes());
            }
            arr.ids.push(ids.value(r));
            arr.episodes.push(ep as i64);
            arr.starts.push(starts.value(r));
            let t = task.value(r);
            arr.tasks
                .push(tasks.iter().position(|x| x == t).ok_or_else(|| {
                    Error::input(path, "task", format!("{t:?} is not a task of the dataset"))
                })? as i64);
            arr.scalers.push(scaler.value(r));
        }
        Ok(())
    }

    fn clear(&mut self) {
        self.actions.clear();
        self.dct.clear();
        self.ids.clear();
        self.episodes.clear();
        self.starts.clear();
        self.tasks.clear();
        self.scalers.clear();
    }
}

/// Append `values` to `out` as little-endian bytes.
fn push_le(out: &mut Vec<u8>, values: &[f32]) {
    let at = out.len();
    out.resize(at + values.len() * 4, 0);
    for (o, v) in out[at..].chunks_exact_mut(4).zip(values) {
        o.copy_from_slice(&v.to_le_bytes());
    }
}

/// `features.hdf5`, written as it goes. `actions` and `dct` are one-dimensional datasets of
/// HDF5 array elements (float32[T][J], float32[C][J]): appendable batch by batch, and read by
/// h5py as N × T × J and N × C × J arrays (`ds[:]`, `ds[i:j]`), with `ds.shape == (N,)` and
/// `ds.dtype.shape == (T, J)`.
struct ChunkArrays {
    path: PathBuf,
    file: hdf5_pure::File,
    sets: Vec<hdf5_pure::Dataset>,
}

impl ChunkArrays {
    fn create(
        path: &Path,
        p: &ChunkParams,
        joints: usize,
        tasks: &[String],
        joint_names: &[String],
    ) -> Result<Self> {
        let err = |field: &str, e: hdf5_pure::Error| {
            Error::input(path, field, format!("writing failed: {e}"))
        };
        let access =
            hdf5_pure::FileAccessProperties::new().with_sync_policy(hdf5_pure::SyncPolicy::OnClose);
        let file = hdf5_pure::File::create_with_options(
            path,
            hdf5_pure::FileCreateProperties::new(),
            access,
        )
        .map_err(|e| err("file", e))?;
        let root = file.root();
        let attrs = [
            ("chunk", AttrValue::I64(p.chunk as i64)),
            ("stride", AttrValue::I64(p.stride as i64)),
            ("dct_coeffs", AttrValue::I64(p.dct_coeffs as i64)),
            (
                "dct_norm",
                AttrValue::VarLenString(format!("{:?}", p.dct_norm).to_lowercase()),
            ),
            ("fps", AttrValue::F64(p.fps)),
            ("pad", AttrValue::I64(p.pad as i64)),
            ("tasks", AttrValue::VarLenStringArray(tasks.to_vec())),
            (
                "joint_names",
                AttrValue::VarLenStringArray(joint_names.to_vec()),
            ),
        ];
        for (name, v) in attrs {
            root.set_attr(name, v)
                .map_err(|e| err(&format!("/.attrs[{name}]"), e))?;
        }
        let f32t = hdf5_pure::make_f32_type;
        let unlimited = [MaxExtent::Unlimited];
        let mut sets = Vec::new();
        let arrays: [(&str, [u32; 2], u64); 2] = [
            ("actions", [p.chunk as u32, joints as u32], 64),
            ("dct", [p.dct_coeffs as u32, joints as u32], 512),
        ];
        for (name, dims, chunk) in arrays {
            sets.push(
                root.create_dataset(name, |b| {
                    b.with_array_data(f32t(), &dims, vec![], 0)
                        .with_shape(&[0])
                        .with_maxshape(&unlimited)
                        .with_chunks(&[chunk]);
                })
                .map_err(|e| err(name, e))?,
            );
        }
        for name in ["chunk_id", "episode_index", "start_frame", "task_index"] {
            sets.push(
                root.create_dataset(name, |b| {
                    b.with_i64_data(&[])
                        .with_shape(&[0])
                        .with_maxshape(&unlimited)
                        .with_chunks(&[4096]);
                })
                .map_err(|e| err(name, e))?,
            );
        }
        sets.push(
            root.create_dataset("mode_scaler", |b| {
                b.with_f64_data(&[])
                    .with_shape(&[0])
                    .with_maxshape(&unlimited)
                    .with_chunks(&[4096]);
            })
            .map_err(|e| err("mode_scaler", e))?,
        );
        file.commit().map_err(|e| err("file", e))?;
        Ok(ChunkArrays {
            path: path.to_path_buf(),
            file,
            sets,
        })
    }

    fn append(&mut self, b: &ArraysBatch) -> Result<()> {
        if b.ids.is_empty() {
            return Ok(());
        }
        let path = self.path.clone();
        let err =
            |e: hdf5_pure::Error| Error::input(&path, "append", format!("writing failed: {e}"));
        let [actions, dct, ids, eps, starts, tasks, scalers] = &mut self.sets[..] else {
            unreachable!("seven datasets are created")
        };
        actions.append_raw(&b.actions).map_err(err)?;
        dct.append_raw(&b.dct).map_err(err)?;
        ids.append(&b.ids).map_err(err)?;
        eps.append(&b.episodes).map_err(err)?;
        starts.append(&b.starts).map_err(err)?;
        tasks.append(&b.tasks).map_err(err)?;
        scalers.append(&b.scalers).map_err(err)?;
        Ok(())
    }

    fn close(self) -> Result<()> {
        drop(self.sets);
        self.file
            .close()
            .map_err(|e| Error::input(&self.path, "file", format!("closing failed: {e}")))
    }
}

/// `(chunk_id, episode_index, start_frame)` of every row of `chunks.parquet` at `path`.
pub fn read_chunk_index(path: &Path) -> Result<Vec<(i64, usize, usize)>> {
    let err = |e: String| Error::input(path, "parquet", e);
    let f = File::open(path).at(path)?;
    let b = ParquetRecordBatchReaderBuilder::try_new(f).map_err(|e| err(e.to_string()))?;
    let names = ["chunk_id", "episode_index", "start_frame"];
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            b.schema().index_of(n).map_err(|_| {
                Error::input(
                    path,
                    format!("column {n}"),
                    "missing (re-run `momo-data features`)",
                )
            })
        })
        .collect::<Result<_>>()?;
    let mask = ProjectionMask::roots(b.parquet_schema(), idx);
    let reader = b
        .with_projection(mask)
        .build()
        .map_err(|e| err(e.to_string()))?;
    let mut out = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| err(e.to_string()))?;
        let col = |n: &str| -> Result<Int64Array> {
            batch
                .column_by_name(n)
                .and_then(|c| c.as_any().downcast_ref::<Int64Array>().cloned())
                .ok_or_else(|| Error::input(path, format!("column {n}"), "not int64"))
        };
        let (ids, eps, starts) = (col("chunk_id")?, col("episode_index")?, col("start_frame")?);
        for r in 0..batch.num_rows() {
            out.push((
                ids.value(r),
                eps.value(r) as usize,
                starts.value(r) as usize,
            ));
        }
    }
    Ok(out)
}
