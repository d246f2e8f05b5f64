//! The features stage: the chunk index, DCT features of joint deltas and motion metrics of a
//! dataset → `features/chunks.parquet` (one row per chunk) and `features/features.hdf5` (the
//! same chunks as arrays for trainers).

use std::path::{Path, PathBuf};

use arrow_array::RecordBatch;
use arrow_schema::SchemaRef;
use rayon::prelude::*;
use serde::Serialize;

use crate::dataset::Dataset;
pub use crate::dataset::features::METRIC_COLUMNS;
use crate::dataset::features::{ArraysBatch, ColumnBuffers, FeatureWriter, chunks_schema, props};
use crate::error::{Error, Result};
use crate::features::{ChunkFeatures, ChunkOptions, ChunkParams, DeltaDct, episode_chunks};
use crate::fsutil::StagedDir;
use crate::manifest::{EpisodeEntry, StageRecord};

/// What `features` wrote.
#[derive(Debug, Clone, Serialize)]
pub struct FeaturesSummary {
    pub dataset: PathBuf,
    pub chunks: usize,
    pub episodes: usize,
    pub skipped_episodes: Vec<usize>,
    pub params: ChunkParams,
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

    /// The writer of `features/`'s two files, in the staged directory `dir`.
    fn writer(&self, dir: &Path) -> Result<FeatureWriter> {
        FeatureWriter::create(
            dir,
            self.schema.clone(),
            &self.p,
            &self.tasks,
            &self.manifest.joint_names,
        )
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
                    .map_err(|e| {
                        Error::input(
                            self.ds.chunks(),
                            "arrow",
                            crate::error::Invalid::from_error(e),
                        )
                    })?,
            )
        };
        let actions = group.iter().map(|e| e.index).zip(actions).collect();
        Ok(Computed {
            batch,
            skipped,
            actions,
        })
    }

    /// Fill `arrays` with `features.hdf5`'s arrays of a batch of `chunks.parquet` rows, the
    /// same whether the batch was just computed (its episodes' `actions` at hand) or read back
    /// from a shard's part (the actions are read from the Robomimic file again).
    fn arrays(
        &self,
        batch: &RecordBatch,
        mut actions: Option<std::collections::HashMap<usize, Vec<f32>>>,
        arrays: &mut ArraysBatch,
    ) -> Result<()> {
        let path = self.ds.chunks();
        let mut actions_of = |ep: usize| -> Result<Vec<f32>> {
            // Each episode's rows are consecutive, so its actions are asked for once: taken,
            // not copied.
            if let Some(a) = actions.as_mut().and_then(|m| m.remove(&ep)) {
                return Ok(a);
            }
            let e = (self.manifest.episodes.get(ep).filter(|e| e.index == ep))
                .or_else(|| self.manifest.episodes.iter().find(|e| e.index == ep))
                .ok_or_else(|| {
                    Error::input(&path, "episode_index", format!("{ep} is not in momo.json"))
                })?;
            Ok(self.demos.read_actions(e)?.0)
        };
        let shape = (self.p.chunk, self.joints, self.dct_len as usize);
        arrays.fill(batch, &path, &self.tasks, shape, &mut actions_of)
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
    let mut out = job.writer(staged.path())?;
    let mut skipped = Vec::new();
    let groups = job.groups();
    let progress = crate::progress::bar(groups.len() as u64, "features");
    // Batch k is written while batch k + 1 is computed.
    let mut pending: Option<Computed> = None;
    let mut arrays = ArraysBatch::default();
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
                    job.arrays(&b, Some(actions), &mut arrays)?;
                    out.write(&b, &arrays)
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
    let chunks = out.close(&job.ds.manifest_path(), job.p.chunk)?;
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
    let mut out = job.writer(staged.path())?;
    let mut skipped = Vec::new();
    let mut arrays = ArraysBatch::default();
    for (dir, part) in &found {
        crate::interrupt::check()?;
        for b in crate::shards::read_units(dir, part)? {
            job.arrays(&b, None, &mut arrays)?;
            out.write(&b, &arrays)?;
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
    let chunks = out.close(&job.ds.manifest_path(), job.p.chunk)?;
    commit(job, staged, chunks, skipped)
}
