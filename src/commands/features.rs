//! `momo-data features`: the chunk index, DCT features of joint deltas and motion metrics of a
//! dataset → `features/chunks.parquet` (one row per chunk) and `features/features.hdf5` (the
//! same chunks as arrays for trainers).

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{
    ArrayRef, FixedSizeListArray, Float64Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use hdf5_pure::{AttrValue, MaxExtent};
use parquet::arrow::ArrowWriter;
use parquet::file::properties::WriterProperties;
use rayon::prelude::*;
use serde::Serialize;

use crate::dataset::Dataset;
use crate::error::{Error, IoContext, Result};
use crate::features::{ChunkFeatures, ChunkOptions, ChunkParams, DeltaDct, episode_chunks};
use crate::fsutil::StagedDir;
use crate::manifest::{EpisodeEntry, StageRecord};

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

/// What `features` wrote.
#[derive(Debug, Clone, Serialize)]
pub struct FeaturesSummary {
    pub dataset: PathBuf,
    pub chunks: usize,
    pub episodes: usize,
    pub skipped_episodes: Vec<usize>,
    pub params: ChunkParams,
}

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

fn props() -> WriterProperties {
    crate::sinks::parquet_properties_with(Some(&["task", "mode", "split"]), &["dct.list.item"])
}

/// Episodes per batch: one row group of `chunks.parquet` and one append of `features.hdf5`
/// each. Fixed, so bytes never depend on the thread count, and the unit shards are cut in.
const BATCH: usize = 256;

/// What every form of `features` (whole, shard, merge) works from.
struct Job {
    ds: Dataset,
    manifest: crate::manifest::Manifest,
    demos: crate::dataset::Demos,
    p: ChunkParams,
    joints: usize,
    dct_len: i32,
    schema: SchemaRef,
    tasks: Vec<String>,
    first_id: std::collections::HashMap<usize, i64>,
}

/// One batch computed: its rows (if any chunk), the episodes too short for a chunk, and the
/// actions read for it (so the arrays of `features.hdf5` need not read them again).
struct Computed {
    batch: Option<RecordBatch>,
    skipped: Vec<usize>,
    actions: std::collections::HashMap<usize, Vec<f32>>,
}

impl Job {
    fn open(dataset: &Path, o: &ChunkOptions) -> Result<Job> {
        // the rate is checked with the options, before the dataset is opened
        o.params(50.0).check()?;
        let ds = Dataset::at(dataset);
        let (manifest, demos) = ds.open_demos()?;
        let p = o.params(manifest.fps);
        let joints = manifest.joint_names.len();
        let dct_len = (p.dct_coeffs * joints) as i32;
        let mut tasks: Vec<String> = manifest.episodes.iter().map(|e| e.task.clone()).collect();
        tasks.sort();
        tasks.dedup();
        // Chunk ids come from the one numbering (rvq and the pairs use it too).
        let (first_ids, _) = p.chunk_ids(manifest.episodes.iter().map(|e| e.length));
        let first_id = manifest
            .episodes
            .iter()
            .zip(first_ids)
            .map(|(e, id)| (e.index, id))
            .collect();
        Ok(Job {
            schema: chunks_schema(dct_len),
            ds,
            manifest,
            demos,
            p,
            joints,
            dct_len,
            tasks,
            first_id,
        })
    }

    /// The episode batches, in order: the units of the output (and of shards).
    fn groups(&self) -> Vec<&[EpisodeEntry]> {
        self.manifest.episodes.chunks(BATCH).collect()
    }

    /// What a part was computed from: the dataset's episodes, rate and joints.
    fn input_id(&self) -> String {
        crate::shards::input_id(&(
            self.manifest.fps,
            &self.manifest.joint_names,
            &self.manifest.episodes,
        ))
    }

    fn params_json(&self) -> serde_json::Value {
        serde_json::to_value(self.p).expect("json")
    }

    /// Compute one batch of episodes (read in order, chunks in parallel).
    fn compute(&self, group: &[EpisodeEntry]) -> Result<Computed> {
        crate::interrupt::check()?;
        let (p, joints) = (&self.p, self.joints);
        let actions = self.demos.read_group(group, joints)?;
        let feats: Vec<Vec<ChunkFeatures>> = actions
            .par_iter()
            .map_init(
                || DeltaDct::new(p.chunk, p.dct_coeffs, p.dct_norm),
                |dct, a| episode_chunks(a, joints, p, dct),
            )
            .collect();
        let mut cols = ColumnBuffers::default();
        let mut skipped = Vec::new();
        for ((e, a), chunks) in group.iter().zip(&actions).zip(&feats) {
            if chunks.is_empty() {
                skipped.push(e.index);
                continue;
            }
            let len = a.len() / joints;
            if len != e.length {
                return Err(Error::input(
                    self.demos.path(),
                    format!("/data/{}/actions", e.demo_key),
                    format!("{len} frames but momo.json says {}", e.length),
                ));
            }
            let first = self.first_id[&e.index];
            for (k, c) in chunks.iter().enumerate() {
                cols.push(first + k as i64, e, c, len);
            }
        }
        let batch = if cols.ids.is_empty() {
            None
        } else {
            Some(
                cols.finish(self.schema.clone(), self.dct_len)
                    .map_err(|e| Error::input(self.ds.chunks(), "arrow", e.to_string()))?,
            )
        };
        let actions = group.iter().map(|e| e.index).zip(actions).collect();
        Ok(Computed {
            batch,
            skipped,
            actions,
        })
    }

    /// `features.hdf5`'s arrays of a batch of `chunks.parquet` rows, the same whether the batch
    /// was just computed (its episodes' `actions` at hand) or read back from a shard's part
    /// (the actions are read from the Robomimic file again).
    fn arrays(
        &self,
        batch: &RecordBatch,
        actions: Option<&std::collections::HashMap<usize, Vec<f32>>>,
    ) -> Result<ArraysBatch> {
        let path = self.ds.chunks();
        let int = |name: &str| -> Result<Int64Array> {
            batch
                .column_by_name(name)
                .and_then(|c| c.as_any().downcast_ref::<Int64Array>().cloned())
                .ok_or_else(|| Error::input(&path, name, "missing or not int64"))
        };
        let (ids, eps, starts) = (int("chunk_id")?, int("episode_index")?, int("start_frame")?);
        let task = batch
            .column_by_name("task")
            .and_then(|c| c.as_any().downcast_ref::<StringArray>().cloned())
            .ok_or_else(|| Error::input(&path, "task", "missing or not a string"))?;
        let scaler = batch
            .column_by_name("mode_scaler")
            .and_then(|c| c.as_any().downcast_ref::<Float64Array>().cloned())
            .ok_or_else(|| Error::input(&path, "mode_scaler", "missing or not float64"))?;
        let dct = batch
            .column_by_name("dct")
            .and_then(|c| c.as_any().downcast_ref::<FixedSizeListArray>().cloned())
            .ok_or_else(|| Error::input(&path, "dct", "missing or not a fixed-size list"))?;
        let dct_values = dct
            .values()
            .as_any()
            .downcast_ref::<Float64Array>()
            .ok_or_else(|| Error::input(&path, "dct", "not float64"))?
            .clone();
        let mut arr = ArraysBatch::default();
        let mut buf = Vec::new();
        let mut current: Option<(usize, Vec<f32>)> = None;
        let width = self.dct_len as usize;
        for r in 0..batch.num_rows() {
            let ep = eps.value(r) as usize;
            let known = actions.and_then(|m| m.get(&ep));
            if known.is_none() && current.as_ref().is_none_or(|(i, _)| *i != ep) {
                let e = (self.manifest.episodes.get(ep).filter(|e| e.index == ep))
                    .or_else(|| self.manifest.episodes.iter().find(|e| e.index == ep))
                    .ok_or_else(|| {
                        Error::input(&path, "episode_index", format!("{ep} is not in momo.json"))
                    })?;
                current = Some((ep, self.demos.read_actions(e)?.0));
            }
            let a: &[f32] = match known {
                Some(a) => a,
                None => &current.as_ref().expect("read").1,
            };
            crate::features::window(
                a,
                self.joints,
                starts.value(r) as usize,
                self.p.chunk,
                &mut buf,
            );
            arr.actions
                .extend(buf.iter().flat_map(|v| (*v as f32).to_le_bytes()));
            arr.dct.extend(
                dct_values.values()[r * width..(r + 1) * width]
                    .iter()
                    .flat_map(|v| (*v as f32).to_le_bytes()),
            );
            arr.ids.push(ids.value(r));
            arr.episodes.push(ep as i64);
            arr.starts.push(starts.value(r));
            let t = task.value(r);
            arr.tasks
                .push(self.tasks.iter().position(|x| x == t).ok_or_else(|| {
                    Error::input(&path, "task", format!("{t:?} is not a task of the dataset"))
                })? as i64);
            arr.scalers.push(scaler.value(r));
        }
        Ok(arr)
    }
}

/// The outputs of `features` being written batch by batch.
struct Output {
    writer: ArrowWriter<File>,
    arrays: ChunkArrays,
    pq_path: PathBuf,
    chunks: usize,
}

impl Output {
    fn create(dir: &Path, job: &Job) -> Result<Output> {
        let pq_path = dir.join(crate::dataset::CHUNKS);
        let file = File::create(&pq_path).at(&pq_path)?;
        let writer = ArrowWriter::try_new(file, job.schema.clone(), Some(props()))
            .map_err(|e| Error::input(&pq_path, "parquet", e.to_string()))?;
        // features.hdf5 grows batch by batch (appendable datasets), so memory holds one batch.
        let arrays = ChunkArrays::create(
            &dir.join(crate::dataset::FEATURE_ARRAYS),
            &job.p,
            job.joints,
            &job.tasks,
            &job.manifest.joint_names,
        )?;
        Ok(Output {
            writer,
            arrays,
            pq_path,
            chunks: 0,
        })
    }

    /// Write one batch: one row group, one append.
    fn write(&mut self, batch: &RecordBatch, arr: &ArraysBatch) -> Result<()> {
        let pq_err = |e: parquet::errors::ParquetError| {
            Error::input(&self.pq_path, "parquet", e.to_string())
        };
        // One row group per batch: the writer holds no more than a batch.
        self.writer.write(batch).map_err(pq_err)?;
        self.writer.flush().map_err(pq_err)?;
        self.chunks += batch.num_rows();
        self.arrays.append(arr)
    }

    /// Close both files (`Err` when there is no chunk at all).
    fn close(self, job: &Job) -> Result<usize> {
        if self.chunks == 0 {
            // The data's condition, not the command line's: exit 1.
            return Err(Error::input(
                job.ds.manifest_path(),
                "episodes",
                format!(
                    "no chunks: every episode is shorter than --chunk {} and --no-pad was given",
                    job.p.chunk
                ),
            ));
        }
        let pq_path = self.pq_path.clone();
        self.writer
            .close()
            .map_err(|e| Error::input(&pq_path, "parquet", e.to_string()))?;
        self.arrays.close()?;
        Ok(self.chunks)
    }
}

/// Commit the features directory and record the stage (whole run and merge alike).
fn commit(
    job: Job,
    staged: StagedDir,
    chunks: usize,
    skipped: Vec<usize>,
) -> Result<FeaturesSummary> {
    staged.commit()?;
    let summary = FeaturesSummary {
        dataset: job.ds.root().to_path_buf(),
        chunks,
        episodes: job.manifest.episodes.len() - skipped.len(),
        skipped_episodes: skipped,
        params: job.p,
    };
    job.ds.record_stage(
        job.manifest,
        StageRecord {
            stage: "features".into(),
            tool_version: env!("CARGO_PKG_VERSION").into(),
            parameters: serde_json::to_value(job.p).expect("json"),
            inputs: vec![crate::dataset::rel::ROBOMIMIC.into()],
        },
    )?;
    Ok(summary)
}

/// Run `features` on `dataset`.
pub fn run(dataset: &Path, o: &ChunkOptions, force: bool) -> Result<FeaturesSummary> {
    let job = Job::open(dataset, o)?;
    let staged = StagedDir::begin(&job.ds.features_dir(), force)?;
    let mut out = Output::create(staged.path(), &job)?;
    let mut skipped = Vec::new();
    let groups = job.groups();
    let progress = crate::progress::bar(groups.len() as u64, "features");
    // Batch k is written while batch k + 1 is computed.
    let mut pending: Option<Computed> = None;
    for k in 0..=groups.len() {
        let to_write = pending.take();
        let (next, written) = rayon::join(
            || groups.get(k).map(|g| job.compute(g)),
            || match to_write {
                Some(Computed {
                    batch: Some(b),
                    actions,
                    ..
                }) => {
                    let arr = job.arrays(&b, Some(&actions))?;
                    out.write(&b, &arr)
                }
                _ => Ok(()),
            },
        );
        written?;
        if let Some(next) = next {
            let mut c = next?;
            skipped.append(&mut c.skipped);
            pending = Some(c);
            progress.inc(1);
        }
    }
    progress.finish_and_clear();
    let chunks = out.close(&job)?;
    commit(job, staged, chunks, skipped)
}

/// Run `features --shard K/N --out PARTS/part-K`: batches of episodes, balanced on frames.
pub fn run_shard(
    dataset: &Path,
    o: &ChunkOptions,
    target: &crate::shards::ShardTarget,
    force: bool,
) -> Result<crate::shards::PartSummary> {
    let job = Job::open(dataset, o)?;
    let groups = job.groups();
    let frames: Vec<u64> = groups
        .iter()
        .map(|g| g.iter().map(|e| e.length as u64).sum())
        .collect();
    let (from, to) = crate::ingest::plan::balance(&frames, target.shards)[target.shard];
    let Some(mut part) = crate::shards::PartWriter::begin(
        target,
        "features",
        job.input_id(),
        job.params_json(),
        (from, to),
        job.schema.clone(),
        props(),
        force,
    )?
    else {
        return crate::shards::already_done(target, "features");
    };
    let mut skipped = Vec::new();
    for g in &groups[from..to] {
        let c = job.compute(g)?;
        skipped.extend(c.skipped);
        if let Some(b) = c.batch {
            part.write(&b)?;
        }
    }
    part.finish(serde_json::json!({ "skipped_episodes": skipped }))
}

/// Run `features --merge PARTS`: the parts' batches, in order, through the one writer.
pub fn run_merge(
    dataset: &Path,
    o: &ChunkOptions,
    parts: &Path,
    force: bool,
) -> Result<FeaturesSummary> {
    let job = Job::open(dataset, o)?;
    let found = crate::shards::check_parts(
        parts,
        "features",
        &job.input_id(),
        &job.params_json(),
        job.groups().len(),
    )?;
    let staged = StagedDir::begin(&job.ds.features_dir(), force)?;
    let mut out = Output::create(staged.path(), &job)?;
    let mut skipped = Vec::new();
    for (dir, part) in &found {
        crate::interrupt::check()?;
        for b in crate::shards::read_units(dir, part)? {
            let arr = job.arrays(&b, None)?;
            out.write(&b, &arr)?;
        }
        let s: Vec<usize> = serde_json::from_value(part.extra["skipped_episodes"].clone())
            .map_err(|e| {
                Error::input(
                    dir.join(crate::shards::PART),
                    "extra.skipped_episodes",
                    e.to_string(),
                )
            })?;
        skipped.extend(s);
    }
    let chunks = out.close(&job)?;
    commit(job, staged, chunks, skipped)
}

#[derive(Default)]
struct ColumnBuffers {
    ids: Vec<i64>,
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
    fn push(&mut self, id: i64, e: &EpisodeEntry, c: &ChunkFeatures, len: usize) {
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

    fn finish(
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
struct ArraysBatch {
    actions: Vec<u8>,
    dct: Vec<u8>,
    ids: Vec<i64>,
    episodes: Vec<i64>,
    starts: Vec<i64>,
    tasks: Vec<i64>,
    scalers: Vec<f64>,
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
