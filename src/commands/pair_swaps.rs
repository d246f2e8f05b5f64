//! `momo-data pair-swaps`: for every chunk (the base), K donor chunks from episodes of the same
//! task in the opposite mode, matched in task progress → `features/swap_pairs.parquet` and the
//! same pairs as arrays in `features/swap_pairs.hdf5` (`swap_pairs/*`).

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::{ArrowWriter, ProjectionMask};
use rayon::prelude::*;
use serde::Serialize;

use crate::dataset::Dataset;
use crate::episode::Mode;
use crate::error::{Error, IoContext, Result};
use crate::manifest::{Coverage, StageRecord};
use crate::pairing::{Strategy, chunk_cost, dtw_map, nearest_phase, nearest_start};
use crate::rng::Rng;

/// Parameters of `pair-swaps` (its command line, a pipeline stage's keys, its provenance).
#[derive(Debug, Clone, Copy, Serialize, clap::Args)]
pub struct PairParams {
    /// How donors are matched in task progress.
    #[arg(long, value_enum, default_value_t = Strategy::Dtw)]
    pub strategy: Strategy,
    /// Donors per base chunk, from distinct donor episodes.
    #[arg(long, default_value_t = 1)]
    pub donors: usize,
    /// Sakoe–Chiba band of the DTW, as a fraction of the longer episode.
    #[arg(long, default_value_t = 0.1)]
    pub band: f64,
    /// Seed of the donor-episode sample.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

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

/// Pairs of one task.
#[derive(Debug, Clone, Serialize)]
pub struct TaskPairs {
    pub pairs: usize,
    pub mean_cost: f64,
}

/// One chunk as listed in `chunks.parquet`.
#[derive(Debug, Clone)]
struct ChunkRef {
    id: i64,
    start: usize,
}

/// Chunks of one episode, sorted by start.
#[derive(Debug, Clone)]
struct EpisodeChunks {
    episode: usize,
    len: usize,
    mode: Mode,
    chunks: Vec<ChunkRef>,
    starts: Vec<usize>,
}

/// One output row.
#[derive(Debug, Clone)]
struct Pair {
    base: i64,
    donor: i64,
    base_episode: usize,
    donor_episode: usize,
    base_phase: f64,
    donor_phase: f64,
    cost: f64,
    rank: usize,
}

/// Arrow schema of `features/swap_pairs.parquet`.
pub fn pairs_schema() -> SchemaRef {
    Arc::new(Schema::new(vec![
        Field::new("base_chunk", DataType::Int64, false),
        Field::new("donor_chunk", DataType::Int64, false),
        Field::new("task", DataType::Utf8, false),
        Field::new("base_mode", DataType::Utf8, false),
        Field::new("donor_mode", DataType::Utf8, false),
        Field::new("base_episode", DataType::Int64, false),
        Field::new("donor_episode", DataType::Int64, false),
        Field::new("base_phase", DataType::Float64, false),
        Field::new("donor_phase", DataType::Float64, false),
        Field::new("cost", DataType::Float64, false),
        Field::new("rank", DataType::Int64, false),
        Field::new("strategy", DataType::Utf8, false),
    ]))
}

fn read_chunks(path: &Path) -> Result<Vec<(i64, usize, usize)>> {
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
    /// SHA-256 of `chunks.parquet`, for the parts' input identity.
    chunks_sha256: String,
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
        for (id, ep, start) in read_chunks(&chunks_path)? {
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
            chunks_sha256: crate::fsutil::sha256_file(&chunks_path)?,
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

    fn input_id(&self) -> String {
        crate::shards::input_id(&(
            self.manifest.fps,
            &self.manifest.joint_names,
            &self.manifest.episodes,
            &self.chunks_sha256,
            self.chunk_len,
        ))
    }

    fn params_json(&self) -> serde_json::Value {
        serde_json::to_value(self.p).expect("json")
    }

    /// A task's estimated matching cost: every base episode aligned with its donors (DTW is
    /// O(len_base × band × len_donor)), for balancing shards.
    fn cost(&self, task: &str) -> u64 {
        let eps: Vec<_> = self
            .manifest
            .episodes
            .iter()
            .filter(|e| e.task == task && e.mode.is_some())
            .collect();
        let mean = |m: Mode| {
            let l: Vec<f64> = eps
                .iter()
                .filter(|e| e.mode == Some(m))
                .map(|e| e.length as f64)
                .collect();
            (l.len(), l.iter().sum::<f64>() / l.len().max(1) as f64)
        };
        let (a, b) = (mean(Mode::A), mean(Mode::B));
        eps.iter()
            .map(|e| {
                let (n, len) = if e.mode == Some(Mode::A) { b } else { a };
                (n.min(self.p.donors) as f64 * e.length as f64 * len * self.p.band) as u64 + 1
            })
            .sum()
    }

    /// The pairs of one task (and how many DTW alignments they took).
    fn compute(&self, task: &str) -> Result<(Option<RecordBatch>, usize)> {
        let (p, chunk_len) = (&self.p, self.chunk_len);
        let joints = self.manifest.joint_names.len();
        let mut eps: Vec<EpisodeChunks> = Vec::new();
        let mut actions: BTreeMap<usize, Vec<f32>> = BTreeMap::new();
        for e in self.manifest.episodes.iter().filter(|e| e.task == task) {
            let (Some(mode), Some(chunks)) = (e.mode, self.per_episode.get(&e.index)) else {
                continue;
            };
            let mut chunks = chunks.clone();
            chunks.sort_by_key(|c| c.start);
            let (a, _) = self.demos.read_actions(e)?;
            actions.insert(e.index, a);
            eps.push(EpisodeChunks {
                episode: e.index,
                len: e.length,
                mode,
                starts: chunks.iter().map(|c| c.start).collect(),
                chunks,
            });
        }
        let by_mode =
            |m: Mode| -> Vec<&EpisodeChunks> { eps.iter().filter(|e| e.mode == m).collect() };
        let (mode_a, mode_b) = (by_mode(Mode::A), by_mode(Mode::B));
        let results: Vec<(Vec<Pair>, usize)> = eps
            .par_iter()
            .map(|base| {
                let donors_pool = if base.mode == Mode::A {
                    &mode_b
                } else {
                    &mode_a
                };
                let mut pool: Vec<&EpisodeChunks> = donors_pool.clone();
                Rng::derive(p.seed, &format!("donors/{}", base.episode)).shuffle(&mut pool);
                pool.truncate(p.donors);
                let ba = &actions[&base.episode];
                let mut pairs = Vec::new();
                let mut aligned = 0;
                for (rank, donor) in pool.iter().enumerate() {
                    let da = &actions[&donor.episode];
                    let map = match p.strategy {
                        Strategy::Phase => None,
                        Strategy::Dtw => {
                            let a64: Vec<f64> = ba.iter().map(|v| *v as f64).collect();
                            let d64: Vec<f64> = da.iter().map(|v| *v as f64).collect();
                            aligned += 1;
                            Some(dtw_map(&a64, &d64, joints, p.band).0)
                        }
                    };
                    for c in &base.chunks {
                        let phase = c.start as f64 / (base.len.max(2) - 1) as f64;
                        let k = match &map {
                            None => nearest_phase(&donor.starts, donor.len, phase),
                            Some(map) => {
                                let centre = (c.start + chunk_len / 2).min(base.len - 1);
                                let j = map[centre] as f64 - (chunk_len / 2) as f64;
                                nearest_start(&donor.starts, j)
                            }
                        };
                        let d = &donor.chunks[k];
                        pairs.push(Pair {
                            base: c.id,
                            donor: d.id,
                            base_episode: base.episode,
                            donor_episode: donor.episode,
                            base_phase: phase,
                            donor_phase: d.start as f64 / (donor.len.max(2) - 1) as f64,
                            cost: chunk_cost(ba, c.start, da, d.start, chunk_len, joints),
                            rank,
                        });
                    }
                }
                (pairs, aligned)
            })
            .collect();
        let mut pairs = Vec::new();
        let mut dtw_alignments = 0;
        for (p, a) in results {
            pairs.extend(p);
            dtw_alignments += a;
        }
        pairs.sort_by_key(|x| (x.base, x.rank));
        crate::interrupt::check()?;
        Ok((self.batch(task, &pairs)?, dtw_alignments))
    }

    /// One task's pairs as rows of `swap_pairs.parquet` (`None` when it has none).
    fn batch(&self, task: &str, pairs: &[Pair]) -> Result<Option<RecordBatch>> {
        if pairs.is_empty() {
            return Ok(None);
        }
        let n = pairs.len();
        let modes = |ep: &dyn Fn(&Pair) -> usize| -> ArrayRef {
            Arc::new(StringArray::from_iter_values(
                pairs.iter().map(|x| self.mode_of[&ep(x)].as_str()),
            ))
        };
        let cols: Vec<ArrayRef> = vec![
            Arc::new(Int64Array::from_iter_values(pairs.iter().map(|x| x.base))),
            Arc::new(Int64Array::from_iter_values(pairs.iter().map(|x| x.donor))),
            Arc::new(StringArray::from(vec![task; n])),
            modes(&|x| x.base_episode),
            modes(&|x| x.donor_episode),
            Arc::new(Int64Array::from_iter_values(
                pairs.iter().map(|x| x.base_episode as i64),
            )),
            Arc::new(Int64Array::from_iter_values(
                pairs.iter().map(|x| x.donor_episode as i64),
            )),
            Arc::new(Float64Array::from_iter_values(
                pairs.iter().map(|x| x.base_phase),
            )),
            Arc::new(Float64Array::from_iter_values(
                pairs.iter().map(|x| x.donor_phase),
            )),
            Arc::new(Float64Array::from_iter_values(pairs.iter().map(|x| x.cost))),
            Arc::new(Int64Array::from_iter_values(
                pairs.iter().map(|x| x.rank as i64),
            )),
            Arc::new(StringArray::from(vec![self.p.strategy.as_str(); n])),
        ];
        RecordBatch::try_new(pairs_schema(), cols)
            .map(Some)
            .map_err(|e| Error::input(self.ds.swap_pairs(), "arrow", e.to_string()))
    }
}

fn pairs_props() -> parquet::file::properties::WriterProperties {
    crate::sinks::parquet_properties(Some(&["task", "base_mode", "donor_mode", "strategy"]))
}

/// `swap_pairs.parquet` and the arrays of `swap_pairs.hdf5`, written task by task.
struct Output {
    out_path: PathBuf,
    tmp: crate::fsutil::TempPath,
    w: ArrowWriter<File>,
    per_task: BTreeMap<String, TaskPairs>,
    costs: Vec<f64>,
    h_base: Vec<i64>,
    h_donor: Vec<i64>,
    dtw_alignments: usize,
}

impl Output {
    fn create(job: &Job, force: bool) -> Result<Output> {
        let out_path = job.ds.swap_pairs();
        if out_path.exists() && !force {
            return Err(Error::Exists { path: out_path });
        }
        let tmp = crate::fsutil::TempPath::for_dest(&out_path)?;
        let file = File::create(tmp.path()).at(tmp.path())?;
        let w = ArrowWriter::try_new(file, pairs_schema(), Some(pairs_props()))
            .map_err(|e| Error::input(&out_path, "parquet", e.to_string()))?;
        Ok(Output {
            out_path,
            tmp,
            w,
            per_task: BTreeMap::new(),
            costs: Vec::new(),
            h_base: Vec::new(),
            h_donor: Vec::new(),
            dtw_alignments: 0,
        })
    }

    /// Write one task's rows (computed now or read back from a part).
    fn write(&mut self, batch: &RecordBatch) -> Result<()> {
        let path = self.out_path.clone();
        let col = |name: &str| {
            batch
                .column_by_name(name)
                .ok_or_else(|| Error::input(&path, name, "missing column"))
        };
        let int = |name: &str| -> Result<Int64Array> {
            col(name)?
                .as_any()
                .downcast_ref::<Int64Array>()
                .cloned()
                .ok_or_else(|| Error::input(&path, name, "not int64"))
        };
        let cost = col("cost")?
            .as_any()
            .downcast_ref::<Float64Array>()
            .cloned()
            .ok_or_else(|| Error::input(&path, "cost", "not float64"))?;
        let task = col("task")?
            .as_any()
            .downcast_ref::<StringArray>()
            .map(|t| t.value(0).to_string())
            .ok_or_else(|| Error::input(&path, "task", "not a string"))?;
        self.w
            .write(batch)
            .map_err(|e| Error::input(&path, "parquet", e.to_string()))?;
        let tc: Vec<f64> = cost.values().to_vec();
        let n = tc.len();
        self.per_task.insert(
            task,
            TaskPairs {
                pairs: n,
                mean_cost: tc.iter().sum::<f64>() / n as f64,
            },
        );
        self.costs.extend(tc);
        self.h_base.extend(int("base_chunk")?.values().iter());
        self.h_donor.extend(int("donor_chunk")?.values().iter());
        Ok(())
    }

    /// Close both files, commit them and record the stage.
    fn finish(mut self, job: Job) -> Result<PairSummary> {
        let out_path = self.out_path.clone();
        self.w
            .close()
            .map_err(|e| Error::input(&out_path, "parquet", e.to_string()))?;
        // The arrays go to a file of their own: features.hdf5 belongs to `features`.
        let h5_path = job.ds.swap_pair_arrays();
        let h5_tmp = crate::fsutil::TempPath::for_dest(&h5_path)?;
        write_hdf5_pairs(
            h5_tmp.path(),
            &h5_path,
            &self.h_base,
            &self.h_donor,
            &self.costs,
        )?;
        // Commit: both files, then the provenance; a signal from here on is seen by the binary.
        crate::interrupt::check()?;
        h5_tmp.persist(&h5_path)?;
        self.tmp.persist(&out_path)?;
        let p = job.p;
        let summary = PairSummary {
            dataset: job.ds.root().to_path_buf(),
            params: p,
            pairs: self.costs.len(),
            per_task: self.per_task,
            cost: CostStats::of(&mut self.costs),
            transfer_targets: job
                .coverage
                .single_mode
                .iter()
                .map(|(t, m)| (t.clone(), if *m == Mode::A { Mode::B } else { Mode::A }))
                .collect(),
            dtw_alignments: self.dtw_alignments,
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
}

/// Run `pair-swaps` on `dataset`.
pub fn run(dataset: &Path, p: PairParams, force: bool) -> Result<PairSummary> {
    let job = Job::open(dataset, p)?;
    let mut out = Output::create(&job, force)?;
    let progress = crate::progress::bar(job.tasks().len() as u64, "pairing");
    for task in job.tasks() {
        let (batch, aligned) = job.compute(task)?;
        out.dtw_alignments += aligned;
        if let Some(b) = batch {
            out.write(&b)?;
        }
        progress.inc(1);
    }
    progress.finish_and_clear();
    out.finish(job)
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
        job.input_id(),
        job.params_json(),
        (from, to),
        pairs_schema(),
        pairs_props(),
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
        &job.input_id(),
        &job.params_json(),
        job.tasks().len(),
    )?;
    let mut out = Output::create(&job, force)?;
    for (dir, part) in &found {
        crate::interrupt::check()?;
        for b in crate::shards::read_units(dir, part)? {
            out.write(&b)?;
        }
        out.dtw_alignments += part.extra["dtw_alignments"].as_u64().ok_or_else(|| {
            Error::input(
                dir.join(crate::shards::PART),
                "extra.dtw_alignments",
                "missing",
            )
        })? as usize;
    }
    out.finish(job)
}

/// Write `swap_pairs/{base_chunk,donor_chunk,cost}` to a new HDF5 file at `path` (errors name
/// `shown`, its final place).
fn write_hdf5_pairs(
    path: &Path,
    shown: &Path,
    base: &[i64],
    donor: &[i64],
    cost: &[f64],
) -> Result<()> {
    let err = |field: &str, e: hdf5_pure::Error| {
        Error::input(shown, field, format!("writing failed: {e}"))
    };
    let f = hdf5_pure::File::create(path).map_err(|e| err("file", e))?;
    f.root()
        .create_group_with("swap_pairs", |g| {
            g.create_dataset("base_chunk", |b| {
                b.with_i64_data(base);
            });
            g.create_dataset("donor_chunk", |b| {
                b.with_i64_data(donor);
            });
            g.create_dataset("cost", |b| {
                b.with_f64_data(cost);
            });
        })
        .map_err(|e| err("/swap_pairs", e))?;
    f.commit().map_err(|e| err("/swap_pairs", e))?;
    f.close().map_err(|e| err("file", e))?;
    Ok(())
}
