//! The pair-swaps stage: for every chunk (the base), K donor chunks from episodes of the same
//! task in the opposite mode, matched in task progress → `features/swap_pairs.parquet` and the
//! same pairs as arrays in `features/swap_pairs.hdf5` (`swap_pairs/*`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use arrow_array::RecordBatch;
use serde::Serialize;

use crate::dataset::Dataset;
use crate::dataset::swap_pairs::{self, SwapPairsWriter, TaskPairs};
use crate::episode::Mode;
use crate::error::{Error, Result};
use crate::manifest::{Coverage, StageRecord};
pub use crate::pairing::donors::PairParams;
use crate::pairing::donors::{ChunkRef, EpisodeChunks, match_task};

/// Cost distribution.
#[derive(Debug, Clone, Serialize)]
pub struct CostStats {
    pub min: f64,
    pub median: f64,
    pub mean: f64,
    pub max: f64,
}

impl CostStats {
    fn of(v: &mut [f64]) -> Option<CostStats> {
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            (v[n / 2 - 1] + v[n / 2]) / 2.0
        };
        Some(CostStats {
            min: v[0],
            median,
            mean: v.iter().sum::<f64>() / n as f64,
            max: v[n - 1],
        })
    }
}

/// What `pair-swaps` wrote.
#[derive(Debug, Clone, Serialize)]
pub struct PairSummary {
    pub dataset: PathBuf,
    pub params: PairParams,
    pub pairs: usize,
    pub per_task: BTreeMap<String, TaskPairs>,
    pub cost: Option<CostStats>,
    /// Tasks demonstrated in one mode only: no swap pairs; the other mode is a transfer target.
    pub transfer_targets: BTreeMap<String, Mode>,
    /// DTW alignments computed (episode pairs), for the cost statement in BENCHMARKS.md.
    pub dtw_alignments: usize,
}

/// What every form of `pair-swaps` (whole, shard, merge) works from.
struct Job {
    ds: Dataset,
    manifest: crate::manifest::Manifest,
    demos: crate::dataset::Demos,
    p: PairParams,
    chunk_len: usize,
    per_episode: BTreeMap<usize, Vec<ChunkRef>>,
    coverage: Coverage,
    mode_of: BTreeMap<usize, Mode>,
}

impl Job {
    fn open(dataset: &Path, p: PairParams) -> Result<Job> {
        if p.donors == 0 {
            return Err(Error::Usage("--donors must be at least 1".into()));
        }
        if !(p.band > 0.0 && p.band <= 1.0) {
            return Err(Error::Usage(format!(
                "--band must be in (0, 1], not {}",
                p.band
            )));
        }
        let ds = Dataset::at(dataset);
        let (manifest, demos) = ds.open_demos()?;
        let chunks_path = ds.chunks();
        if !chunks_path.is_file() {
            return Err(Error::input(
                &chunks_path,
                "file",
                "missing: run `momo-data features` first",
            ));
        }
        let chunk_len = manifest
            .provenance
            .iter()
            .find(|r| r.stage == "features")
            .and_then(|r| r.parameters.get("chunk"))
            .and_then(|c| c.as_u64())
            .ok_or_else(|| {
                Error::input(
                    ds.manifest_path(),
                    "provenance[features].parameters.chunk",
                    "missing: run `momo-data features` first",
                )
            })? as usize;
        let mut per_episode: BTreeMap<usize, Vec<ChunkRef>> = BTreeMap::new();
        for (id, ep, start) in crate::dataset::features::read_chunk_index(&chunks_path)? {
            per_episode
                .entry(ep)
                .or_default()
                .push(ChunkRef { id, start });
        }
        let coverage =
            Coverage::compute(manifest.episodes.iter().map(|e| (e.task.as_str(), e.mode)));
        let mode_of = manifest
            .episodes
            .iter()
            .filter_map(|e| e.mode.map(|m| (e.index, m)))
            .collect();
        Ok(Job {
            ds,
            manifest,
            demos,
            p,
            chunk_len,
            per_episode,
            coverage,
            mode_of,
        })
    }

    /// The tasks with both modes, in order: the units of the output (and of shards).
    fn tasks(&self) -> &[String] {
        &self.coverage.both_modes
    }

    /// What a shard's part was computed from (hashing the chunk table, so only the sharded
    /// runs pay for it).
    fn input_id(&self) -> Result<String> {
        let chunks_sha256 = crate::fsutil::sha256_file(&self.ds.chunks())?;
        Ok(crate::shards::input_id(&(
            self.manifest.fps,
            &self.manifest.joint_names,
            &self.manifest.episodes,
            &chunks_sha256,
            self.chunk_len,
        )))
    }

    fn params_json(&self) -> serde_json::Value {
        serde_json::to_value(self.p).expect("json")
    }

    /// A task's estimated matching cost, for balancing shards.
    fn cost(&self, task: &str) -> u64 {
        let eps: Vec<(Mode, usize)> = self
            .manifest
            .episodes
            .iter()
            .filter(|e| e.task == task)
            .filter_map(|e| e.mode.map(|m| (m, e.length)))
            .collect();
        crate::pairing::donors::estimated_cost(&eps, &self.p)
    }

    /// The pairs of one task (and how many DTW alignments they took).
    fn compute(&self, task: &str) -> Result<(Option<RecordBatch>, usize)> {
        let mut eps: Vec<EpisodeChunks> = Vec::new();
        let mut actions: BTreeMap<usize, Vec<f32>> = BTreeMap::new();
        for e in self.manifest.episodes.iter().filter(|e| e.task == task) {
            let (Some(mode), Some(chunks)) = (e.mode, self.per_episode.get(&e.index)) else {
                continue;
            };
            let (a, _) = self.demos.read_actions(e)?;
            actions.insert(e.index, a);
            eps.push(EpisodeChunks::new(e.index, e.length, mode, chunks.clone()));
        }
        let joints = self.manifest.joint_names.len();
        let (pairs, aligned) = match_task(&eps, &actions, &self.p, self.chunk_len, joints);
        crate::interrupt::check()?;
        let path = self.ds.swap_pairs();
        let b = swap_pairs::batch(task, self.p.strategy, &pairs, &self.mode_of, &path)?;
        Ok((b, aligned))
    }
}
/// Builds the summary and records the stage once the pair files are committed.
fn finish(job: Job, out: SwapPairsWriter, dtw_alignments: usize) -> Result<PairSummary> {
    let mut written = out.finish()?;
    let p = job.p;
    let summary = PairSummary {
        dataset: job.ds.root().to_path_buf(),
        params: p,
        pairs: written.costs.len(),
        per_task: written.per_task,
        cost: CostStats::of(&mut written.costs),
        transfer_targets: job
            .coverage
            .single_mode
            .iter()
            .map(|(t, m)| (t.clone(), if *m == Mode::A { Mode::B } else { Mode::A }))
            .collect(),
        dtw_alignments,
    };
    job.ds.record_stage(
        job.manifest,
        StageRecord {
            stage: "pair-swaps".into(),
            tool_version: env!("CARGO_PKG_VERSION").into(),
            parameters: serde_json::to_value(p).expect("json"),
            inputs: vec![
                crate::dataset::rel::CHUNKS.into(),
                crate::dataset::rel::ROBOMIMIC.into(),
            ],
        },
    )?;
    Ok(summary)
}

/// Run `pair-swaps` on `dataset`.
pub fn run(dataset: &Path, p: PairParams, force: bool) -> Result<PairSummary> {
    let job = Job::open(dataset, p)?;
    let mut out = SwapPairsWriter::create(&job.ds, force)?;
    let mut dtw_alignments = 0;
    let progress = crate::progress::bar(job.tasks().len() as u64, "pairing");
    for task in job.tasks() {
        let (batch, aligned) = job.compute(task)?;
        dtw_alignments += aligned;
        if let Some(b) = batch {
            out.write(&b)?;
        }
        progress.inc(1);
    }
    progress.finish_and_clear();
    finish(job, out, dtw_alignments)
}

/// Run `pair-swaps --shard K/N --out PARTS/part-K`: a contiguous range of tasks, balanced on
/// their estimated DTW cost.
pub fn run_shard(
    dataset: &Path,
    p: PairParams,
    target: &crate::shards::ShardTarget,
    force: bool,
) -> Result<crate::shards::PartSummary> {
    let job = Job::open(dataset, p)?;
    let costs: Vec<u64> = job.tasks().iter().map(|t| job.cost(t)).collect();
    let (from, to) = crate::ingest::plan::balance(&costs, target.shards)[target.shard];
    let Some(mut part) = crate::shards::PartWriter::begin(
        target,
        "pair-swaps",
        job.input_id()?,
        job.params_json(),
        (from, to),
        swap_pairs::schema(),
        swap_pairs::props(),
        force,
    )?
    else {
        return crate::shards::already_done(target, "pair-swaps");
    };
    let mut dtw_alignments = 0;
    for task in &job.tasks()[from..to] {
        let (batch, aligned) = job.compute(task)?;
        dtw_alignments += aligned;
        if let Some(b) = batch {
            part.write(&b)?;
        }
    }
    part.finish(serde_json::json!({ "dtw_alignments": dtw_alignments }))
}

/// Run `pair-swaps --merge PARTS`: the parts' tasks, in order, through the one writer.
pub fn run_merge(dataset: &Path, p: PairParams, parts: &Path, force: bool) -> Result<PairSummary> {
    let job = Job::open(dataset, p)?;
    let found = crate::shards::check_parts(
        parts,
        "pair-swaps",
        &job.input_id()?,
        &job.params_json(),
        job.tasks().len(),
    )?;
    let mut out = SwapPairsWriter::create(&job.ds, force)?;
    let mut dtw_alignments = 0;
    for (dir, part) in &found {
        crate::interrupt::check()?;
        for b in crate::shards::read_units(dir, part)? {
            out.write(&b)?;
        }
        dtw_alignments += part.extra["dtw_alignments"].as_u64().ok_or_else(|| {
            Error::input(
                dir.join(crate::shards::PART),
                "extra.dtw_alignments",
                "missing",
            )
        })? as usize;
    }
    finish(job, out, dtw_alignments)
}
