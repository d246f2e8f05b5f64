//! The built-in reference trainer `rvq`: the paper's two code streams without the neural
//! networks. Spatial stream: each chunk's joint waveform average-pooled to K positions;
//! temporal stream: the chunk's DCT features (as `features` computes them). Each stream is
//! quantized by residual k-means (spatial levels 64, 512, 512, 512; temporal 4 × 256, capped by
//! the number of samples). Writes `latents.parquet` (train chunks, and rollout chunks with
//! `--encode`), `codebooks.json`, and `metrics.json` (per-level reconstruction error and how well
//! each stream's first-level codes separate tasks and modes).
//!
//! Episodes are read in batches twice (fit sample, then encoding), so memory holds one batch
//! plus the fit sample (`fit_samples` chunks at most).

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{Float32Builder, Int64Builder, ListBuilder};
use arrow_array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use parquet::arrow::ArrowWriter;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::quantize::{FitParams, LevelReport, Quantizer};
use super::{ArtifactKind, Event, EventLog, RunManifest};
use crate::analysis::clusters::{Separation, separation};
use crate::dataset::{Dataset, Demos};
use crate::error::{Error, IoContext, Result};
use crate::features::{ChunkParams, DeltaDct, window};
use crate::manifest::{EpisodeEntry, Manifest};

/// Episodes read per batch.
const BATCH_EPISODES: usize = 64;

/// The built-in trainer's parameters and their defaults (`--set key=value`).
pub fn default_params() -> BTreeMap<String, serde_json::Value> {
    [
        ("spatial_levels", json!([64, 512, 512, 512])),
        ("temporal_levels", json!([256, 256, 256, 256])),
        ("pool", json!(20)),
        ("iterations", json!(10)),
        ("tolerance", json!(1e-4)),
        ("fit_samples", json!(50000)),
        ("spatial_mode_directions", json!(4)),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// Typed parameters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RvqParams {
    pub spatial_levels: Vec<usize>,
    pub temporal_levels: Vec<usize>,
    /// K: positions the chunk's waveform is pooled to.
    pub pool: usize,
    pub iterations: u64,
    pub tolerance: f64,
    /// Training chunks the codebooks are fitted on at most (an even stride through them).
    pub fit_samples: usize,
    /// Directions removed from the spatial stream: the largest differences between swap
    /// partners (same task, opposite mode, matched progress), so the spatial codes carry the
    /// task and not the mode — the closed-form stand-in for the paper's adversarial MI penalty.
    /// 0 keeps the raw pooled waveform; needs `features/swap_pairs.parquet` otherwise.
    pub spatial_mode_directions: usize,
}

impl RvqParams {
    /// Check and convert the parameter map.
    pub fn from_map(m: &BTreeMap<String, serde_json::Value>) -> Result<RvqParams> {
        let bad = |k: &str, why: &str| Error::Usage(format!("--set {k}: {why}"));
        let levels = |k: &str| -> Result<Vec<usize>> {
            let v = m[k]
                .as_array()
                .ok_or_else(|| bad(k, "expected a list of codebook sizes"))?;
            let out: Vec<usize> = v
                .iter()
                .map(|x| x.as_u64().filter(|n| *n >= 1).map(|n| n as usize))
                .collect::<Option<_>>()
                .ok_or_else(|| bad(k, "codebook sizes must be positive integers"))?;
            if out.is_empty() || out.len() > 16 {
                return Err(bad(k, "expected 1 to 16 levels"));
            }
            Ok(out)
        };
        let pos = |k: &str| -> Result<u64> {
            m[k].as_u64()
                .filter(|n| *n >= 1)
                .ok_or_else(|| bad(k, "expected a positive integer"))
        };
        let tolerance = m["tolerance"]
            .as_f64()
            .filter(|t| *t >= 0.0 && t.is_finite())
            .ok_or_else(|| bad("tolerance", "expected a non-negative number"))?;
        Ok(RvqParams {
            spatial_levels: levels("spatial_levels")?,
            temporal_levels: levels("temporal_levels")?,
            pool: pos("pool")? as usize,
            iterations: pos("iterations")?,
            tolerance,
            fit_samples: pos("fit_samples")? as usize,
            spatial_mode_directions: m["spatial_mode_directions"]
                .as_u64()
                .ok_or_else(|| bad("spatial_mode_directions", "expected a non-negative integer"))?
                as usize,
        })
    }
}

/// One stream's fit and separation summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StreamMetrics {
    /// Width of the stream's vectors.
    pub dim: usize,
    pub levels: Vec<LevelReport>,
    /// First-level codes vs task labels (all training chunks).
    pub task: Option<Separation>,
    /// First-level codes vs mode labels (chunks with a mode).
    pub mode: Option<Separation>,
}

/// `metrics.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RvqMetrics {
    pub spatial: StreamMetrics,
    pub temporal: StreamMetrics,
    /// Chunks the codebooks were fitted on.
    pub fit_chunks: usize,
    pub train_chunks: usize,
    pub rollout_chunks: usize,
    /// Whether the temporal codes separate modes better (NMI) than the spatial codes do.
    pub temporal_separates_modes_better: Option<bool>,
    /// Whether the spatial codes separate tasks better (NMI) than the temporal codes do.
    pub spatial_separates_tasks_better: Option<bool>,
}

/// A chunk encoded: (codes, quantized vector) of the spatial and of the temporal stream.
type Encoded = ((Vec<i64>, Vec<f32>), (Vec<i64>, Vec<f32>));

/// One chunk's start frame, pooled waveform and DCT features.
type ChunkVectors = (usize, Vec<f64>, Vec<f64>);

/// One chunk's labels and stream vectors.
struct ChunkRow {
    chunk_id: i64,
    episode: usize,
    start: usize,
    task: String,
    mode: Option<&'static str>,
    s: f64,
    sp: Vec<f64>,
    te: Vec<f64>,
}

/// Average-pool a `chunk × joints` window to `k × joints` (bin i covers frames
/// ⌊i·T/k⌋ .. ⌊(i+1)·T/k⌋).
pub fn pool(win: &[f64], joints: usize, k: usize) -> Vec<f64> {
    let t = win.len() / joints;
    let mut out = vec![0.0; k * joints];
    for i in 0..k {
        let (a, b) = (i * t / k, ((i + 1) * t / k).max(i * t / k + 1));
        for f in a..b {
            for j in 0..joints {
                out[i * joints + j] += win[f * joints + j];
            }
        }
        for j in 0..joints {
            out[i * joints + j] /= (b - a) as f64;
        }
    }
    out
}

/// The chunk parameters `features` used on the training dataset, as the run manifest gives
/// them.
fn chunk_params(rm: &RunManifest, m: &Manifest) -> Result<ChunkParams> {
    let momo = Path::new(&rm.dataset.momo_json);
    let params = rm
        .features
        .as_ref()
        .map(|f| f.params.clone())
        .filter(|v| !v.is_null())
        .ok_or_else(|| {
            Error::input(
                momo,
                "provenance",
                "no `features` record: run `momo-data features` first",
            )
        })?;
    let mut p: ChunkParams = serde_json::from_value(params).map_err(|e| {
        Error::input(
            momo,
            "provenance features parameters",
            crate::error::Invalid::from_error(e),
        )
    })?;
    p.fps = m.fps;
    Ok(p)
}

/// The chunks of a batch of episodes, in features' order, numbered from `first_chunk` (the
/// index of the batch's first chunk among all chunks of the dataset).
fn batch_rows(
    demos: &Demos,
    group: &[EpisodeEntry],
    joints: usize,
    p: &ChunkParams,
    k: usize,
    first_chunk: i64,
) -> Result<Vec<ChunkRow>> {
    let j = joints;
    let actions = demos.read_group(group, j)?;
    let per_episode: Vec<Vec<ChunkVectors>> = actions
        .par_iter()
        .map_init(
            || (DeltaDct::new(p.chunk, p.dct_coeffs, p.dct_norm), Vec::new()),
            |(dct, buf), a| {
                let len = a.len() / j;
                p.starts(len)
                    .into_iter()
                    .map(|start| {
                        window(a, j, start, p.chunk, buf);
                        let mut te = Vec::with_capacity(p.dct_coeffs * j);
                        dct.features(buf, j, &mut te);
                        (start, pool(buf, j, k), te)
                    })
                    .collect()
            },
        )
        .collect();
    let mut rows = Vec::new();
    let mut id = first_chunk;
    for (e, chunks) in group.iter().zip(per_episode) {
        for (start, sp, te) in chunks {
            rows.push(ChunkRow {
                chunk_id: id,
                episode: e.index,
                start,
                task: e.task.clone(),
                mode: e.mode.map(|m| m.as_str()),
                s: e.mode_scaler,
                sp,
                te,
            });
            id += 1;
        }
    }
    Ok(rows)
}

/// `(base_chunk, donor_chunk)` of `swap_pairs.parquet`, checked against the chunk count.
fn read_pairs(path: &Path, n_chunks: usize) -> Result<Vec<(i64, i64)>> {
    use arrow_array::cast::AsArray;
    use arrow_array::types::Int64Type;
    use parquet::arrow::ProjectionMask;
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    let pq_err = |e: parquet::errors::ParquetError| {
        Error::input(path, "parquet", crate::error::Invalid::from_error(e))
    };
    let file = File::open(path).at(path)?;
    let b = ParquetRecordBatchReaderBuilder::try_new(file).map_err(pq_err)?;
    let mask = ProjectionMask::columns(b.parquet_schema(), ["base_chunk", "donor_chunk"]);
    let reader = b.with_projection(mask).build().map_err(pq_err)?;
    let mut out = Vec::new();
    for batch in reader {
        let batch = batch
            .map_err(|e| Error::input(path, "parquet", crate::error::Invalid::from_error(e)))?;
        let col = |n: &str| {
            batch
                .column_by_name(n)
                .and_then(|c| c.as_primitive_opt::<Int64Type>())
                .cloned()
                .ok_or_else(|| Error::input(path, format!("column {n}"), "missing or not int64"))
        };
        let (a, b) = (col("base_chunk")?, col("donor_chunk")?);
        for (x, y) in a.values().iter().zip(b.values()) {
            if *x < 0 || *y < 0 || *x as usize >= n_chunks || *y as usize >= n_chunks {
                return Err(Error::input(
                    path,
                    "base_chunk/donor_chunk",
                    format!(
                        "chunk {x} or {y} is not one of the {n_chunks} chunks: re-run pair-swaps after features"
                    ),
                ));
            }
            out.push((*x, *y));
        }
    }
    Ok(out)
}

/// The episodes in batches, each with the id of its first chunk (the dataset's one chunk
/// numbering, [`ChunkParams::chunk_ids`], known before any episode is read).
fn batches<'a>(m: &'a Manifest, p: &ChunkParams) -> Vec<(&'a [EpisodeEntry], i64)> {
    let (first, _) = p.chunk_ids(m.episodes.iter().map(|e| e.length));
    m.episodes
        .chunks(BATCH_EPISODES)
        .enumerate()
        .map(|(b, g)| (g, first[b * BATCH_EPISODES]))
        .collect()
}

/// Appends latent rows to `latents.parquet`.
struct LatentsWriter {
    writer: ArrowWriter<File>,
    path: PathBuf,
}

impl LatentsWriter {
    fn create(path: &Path) -> Result<LatentsWriter> {
        let file = File::create(path).at(path)?;
        let props = crate::dataset::parquet::parquet_properties_with(
            Some(&["source", "task"]),
            &["z_sp.list.item", "z_te.list.item"],
        );
        let writer = ArrowWriter::try_new(file, crate::report::latents::schema(), Some(props))
            .map_err(|e| Error::input(path, "parquet", crate::error::Invalid::from_error(e)))?;
        Ok(LatentsWriter {
            writer,
            path: path.to_path_buf(),
        })
    }

    fn write(&mut self, source: &str, rows: &[ChunkRow], enc: &[Encoded]) -> Result<()> {
        if rows.is_empty() {
            return Ok(());
        }
        let ids: Vec<String> = rows
            .iter()
            .map(|r| format!("{source}/{}/{}", r.episode, r.start))
            .collect();
        let mut z_sp = ListBuilder::new(Float32Builder::new());
        let mut z_te = ListBuilder::new(Float32Builder::new());
        let mut c_sp = ListBuilder::new(Int64Builder::new());
        let mut c_te = ListBuilder::new(Int64Builder::new());
        for ((cs, zs), (ct, zt)) in enc {
            z_sp.values().append_slice(zs);
            z_sp.append(true);
            z_te.values().append_slice(zt);
            z_te.append(true);
            c_sp.values().append_slice(cs);
            c_sp.append(true);
            c_te.values().append_slice(ct);
            c_te.append(true);
        }
        let cols: Vec<ArrayRef> = vec![
            Arc::new(StringArray::from(ids)),
            Arc::new(StringArray::from(vec![source; rows.len()])),
            Arc::new(StringArray::from_iter_values(
                rows.iter().map(|r| r.task.as_str()),
            )),
            Arc::new(Float64Array::from_iter_values(rows.iter().map(|r| r.s))),
            Arc::new(z_sp.finish()),
            Arc::new(z_te.finish()),
            Arc::new(Int64Array::from_iter_values(
                rows.iter().map(|r| r.episode as i64),
            )),
            Arc::new(Int64Array::from_iter_values(
                rows.iter().map(|r| r.chunk_id),
            )),
            Arc::new(c_sp.finish()),
            Arc::new(c_te.finish()),
        ];
        // The builders' item fields must match the documented schema (nullable items).
        let batch = RecordBatch::try_new(crate::report::latents::schema(), cols)
            .map_err(|e| Error::input(&self.path, "arrow", crate::error::Invalid::from_error(e)))?;
        self.writer
            .write(&batch)
            .and_then(|_| self.writer.flush())
            .map_err(|e| Error::input(&self.path, "parquet", crate::error::Invalid::from_error(e)))
    }

    fn close(self) -> Result<()> {
        self.writer
            .close()
            .map(|_| ())
            .map_err(|e| Error::input(&self.path, "parquet", crate::error::Invalid::from_error(e)))
    }
}

/// Which chunks (in features' order) the codebooks are fitted on: an even stride of at most
/// `fit_samples` training-split chunks (of all chunks when no episode is in the training split),
/// and how many.
fn fit_selection(
    manifest: &crate::manifest::Manifest,
    cp: &ChunkParams,
    fit_samples: usize,
    dir: &Path,
) -> Result<(Vec<bool>, usize)> {
    let train_split: Vec<bool> = manifest
        .episodes
        .iter()
        .flat_map(|e| {
            std::iter::repeat_n(
                e.split == crate::episode::Split::Train,
                cp.starts(e.length).len(),
            )
        })
        .collect();
    let n_chunks = train_split.len();
    if n_chunks == 0 {
        return Err(Error::input(
            Dataset::at(dir).manifest_path(),
            "episodes",
            "no chunks to train on",
        ));
    }
    let n_train = train_split.iter().filter(|t| **t).count();
    let use_split = n_train > 0;
    let pool_n = if use_split { n_train } else { n_chunks };
    let m = pool_n.min(fit_samples);
    let mut picked = vec![false; n_chunks];
    let mut j = 0usize;
    for (i, t) in train_split.iter().enumerate() {
        if *t || !use_split {
            picked[i] = (j * m) % pool_n < m;
            j += 1;
        }
    }
    Ok((picked, m))
}

/// Train on the manifest's dataset (and encode its `encode` dataset): write the artifacts
/// into the run directory and report them as events.
pub fn train(rm: &RunManifest, log: &mut EventLog) -> Result<RvqMetrics> {
    let p = RvqParams::from_map(&rm.params)?;
    let run = PathBuf::from(&rm.output_dir);
    let dir = PathBuf::from(&rm.dataset.dir);
    let (manifest, demos) = Dataset::at(&dir).open_demos()?;
    let cp = chunk_params(rm, &manifest)?;
    if p.pool > cp.chunk {
        return Err(Error::Usage(format!(
            "--set pool={}: more positions than the {} frames of a chunk",
            p.pool, cp.chunk
        )));
    }
    let joints = manifest.joint_names.len();
    let fit_params = FitParams {
        iterations: p.iterations,
        tolerance: p.tolerance,
    };

    let (picked, m) = fit_selection(&manifest, &cp, p.fit_samples, &dir)?;
    let n_chunks = picked.len();

    let pairs = mode_pairs(rm, &p, n_chunks, log)?;
    let total_steps = (p.spatial_levels.len() + p.temporal_levels.len() + 2) as u64;
    let mut step = 0u64;
    log.record(Event::Log {
        message: format!(
            "rvq: {n_chunks} chunks ({} joints, T = {}, K = {}); fitting on {m}",
            joints, cp.chunk, p.pool
        ),
        stream: None,
    })?;
    let (fit_sp, fit_te, mode_dirs) = fit_vectors(
        (&manifest, &demos),
        &cp,
        &p,
        &picked,
        &pairs,
        (log, &mut step, total_steps),
    )?;
    let dim_sp = p.pool * joints;
    let dim_te = cp.dct_coeffs * joints;
    let mut fit_stream = |name: &str, x: &[f64], dim: usize, ks: &[usize], label: &str| {
        let (q, reps) = Quantizer::fit(
            x,
            dim,
            ks,
            fit_params,
            crate::rng::Rng::derive(rm.seed, label).next_u64(),
        )
        .map_err(|e| Error::input(demos.path(), format!("actions ({name} stream)"), e))?;
        for (li, r) in reps.iter().enumerate() {
            let mut metrics = BTreeMap::new();
            metrics.insert(
                format!("{name}_level{}_relative_error", li + 1),
                r.relative_error,
            );
            progress(log, &mut step, total_steps, metrics)?;
        }
        Ok::<_, Error>((q, reps))
    };
    let (q_sp, rep_sp) = fit_stream("spatial", &fit_sp, dim_sp, &p.spatial_levels, "spatial")?;
    let (q_te, rep_te) = fit_stream("temporal", &fit_te, dim_te, &p.temporal_levels, "temporal")?;
    drop((fit_sp, fit_te));

    // Encode the training chunks (and the rollouts), streaming batches into the table.
    let enc = Encoder {
        q_sp: &q_sp,
        q_te: &q_te,
        mode_dirs: &mode_dirs,
        dim_sp,
    };
    let codes = encode_latents(rm, &run, &enc, (&manifest, &demos), &cp, p.pool)?;
    progress(log, &mut step, total_steps, BTreeMap::new())?;
    let (spatial, temporal) = separations(&codes, (dim_sp, rep_sp), (dim_te, rep_te));
    let better = |a: &Option<Separation>, b: &Option<Separation>| match (a, b) {
        (Some(a), Some(b)) => Some(a.nmi > b.nmi),
        _ => None,
    };
    let metrics = RvqMetrics {
        temporal_separates_modes_better: better(&temporal.mode, &spatial.mode),
        spatial_separates_tasks_better: better(&spatial.task, &temporal.task),
        spatial,
        temporal,
        fit_chunks: m,
        train_chunks: n_chunks,
        rollout_chunks: codes.rollout_chunks,
    };
    write_outputs(&run, &p, &cp, &enc, &metrics, log)?;
    Ok(metrics)
}

/// The vectors the quantizers fit on — the picked chunks' spatial and temporal features — and
/// the spatial stream's mode directions (the principal directions of the swap pairs' spatial
/// differences, row-major), already projected out of the spatial vectors. One pass over the
/// dataset, then one progress step.
fn fit_vectors(
    (manifest, demos): (&Manifest, &Demos),
    cp: &ChunkParams,
    p: &RvqParams,
    picked: &[bool],
    pairs: &[(i64, i64)],
    (log, step, total_steps): (&mut EventLog, &mut u64, u64),
) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let joints = manifest.joint_names.len();
    let mut needed: std::collections::HashMap<i64, Vec<f64>> = pairs
        .iter()
        .flat_map(|(a, b)| [(*a, Vec::new()), (*b, Vec::new())])
        .collect();
    let mut fit_sp = Vec::new();
    let mut fit_te = Vec::new();
    for (g, first) in batches(manifest, cp) {
        for r in batch_rows(demos, g, joints, cp, p.pool, first)? {
            if let Some(slot) = needed.get_mut(&r.chunk_id) {
                *slot = r.sp.clone();
            }
            if picked[r.chunk_id as usize] {
                fit_sp.extend_from_slice(&r.sp);
                fit_te.extend_from_slice(&r.te);
            }
        }
    }
    progress(log, step, total_steps, BTreeMap::new())?;
    let dim_sp = p.pool * joints;
    let mut diffs = Vec::with_capacity(pairs.len() * dim_sp);
    for (a, b) in pairs {
        let (va, vb) = (&needed[a], &needed[b]);
        diffs.extend(vb.iter().zip(va).map(|(y, x)| y - x));
    }
    drop(needed);
    let mode_dirs =
        super::quantize::principal_directions(&diffs, dim_sp, p.spatial_mode_directions)
            .map_err(|e| Error::input(demos.path(), "swap-pair spatial differences", e))?;
    drop(diffs);
    if !mode_dirs.is_empty() {
        fit_sp
            .par_chunks_mut(dim_sp)
            .for_each(|v| super::quantize::project_out(v, &mode_dirs));
    }
    Ok((fit_sp, fit_te, mode_dirs))
}

/// Each stream's metrics: its levels' errors, and how well its first-level codes separate the
/// training chunks' tasks and modes (NMI).
fn separations(
    codes: &Codes,
    (dim_sp, rep_sp): (usize, Vec<LevelReport>),
    (dim_te, rep_te): (usize, Vec<LevelReport>),
) -> (StreamMetrics, StreamMetrics) {
    let Codes {
        first_sp,
        first_te,
        tasks,
        modes,
        ..
    } = codes;
    let with_mode: Vec<usize> = (0..modes.len()).filter(|i| modes[*i].is_some()).collect();
    let mode_sep = |codes: &[i64]| {
        let c: Vec<i64> = with_mode.iter().map(|i| codes[*i]).collect();
        let l: Vec<&str> = with_mode
            .iter()
            .map(|i| modes[*i].expect("filtered"))
            .collect();
        separation(&c, &l)
    };
    let spatial = StreamMetrics {
        dim: dim_sp,
        levels: rep_sp,
        task: separation(first_sp, tasks),
        mode: mode_sep(first_sp),
    };
    let temporal = StreamMetrics {
        dim: dim_te,
        levels: rep_te,
        task: separation(first_te, tasks),
        mode: mode_sep(first_te),
    };
    (spatial, temporal)
}

/// Swap partners whose spatial difference defines the mode directions (a strided sample of
/// the dataset's swap pairs; none when it has none, which the log says).
fn mode_pairs(
    rm: &RunManifest,
    p: &RvqParams,
    n_chunks: usize,
    log: &mut EventLog,
) -> Result<Vec<(i64, i64)>> {
    if p.spatial_mode_directions == 0 {
        return Ok(Vec::new());
    }
    match rm.features.as_ref().and_then(|f| f.swap_pairs.as_ref()) {
        Some(sp) => {
            let all = read_pairs(Path::new(sp), n_chunks)?;
            let m = all.len().min(p.fit_samples);
            Ok((0..m).map(|i| all[i * all.len() / m.max(1)]).collect())
        }
        None => {
            log.record(Event::Log {
                message: "rvq: no features/swap_pairs.parquet (run pair-swaps): the spatial stream keeps its mode directions".into(),
                stream: None,
            })?;
            Ok(Vec::new())
        }
    }
}

/// The fitted streams, ready to encode chunk rows.
struct Encoder<'a> {
    q_sp: &'a Quantizer,
    q_te: &'a Quantizer,
    /// Directions projected out of the spatial vectors before quantizing (row-major).
    mode_dirs: &'a [f64],
    dim_sp: usize,
}

impl Encoder<'_> {
    fn encode(&self, rows: &[ChunkRow]) -> Vec<Encoded> {
        let mut sp: Vec<f64> = rows.iter().flat_map(|r| r.sp.iter().copied()).collect();
        sp.par_chunks_mut(self.dim_sp)
            .for_each(|v| super::quantize::project_out(v, self.mode_dirs));
        let te: Vec<f64> = rows.iter().flat_map(|r| r.te.iter().copied()).collect();
        self.q_sp
            .encode_batch(&sp)
            .into_iter()
            .zip(self.q_te.encode_batch(&te))
            .collect()
    }
}

/// The first-level codes of the training chunks with their labels (for the separation
/// metrics), and how many rollout chunks were encoded.
struct Codes {
    first_sp: Vec<i64>,
    first_te: Vec<i64>,
    tasks: Vec<String>,
    modes: Vec<Option<&'static str>>,
    rollout_chunks: usize,
}

/// Encode the training chunks and the rollouts (`rm.encode`) into `RUN/latents.parquet`,
/// batch by batch.
fn encode_latents(
    rm: &RunManifest,
    run: &Path,
    enc: &Encoder,
    (manifest, demos): (&Manifest, &Demos),
    cp: &ChunkParams,
    pool: usize,
) -> Result<Codes> {
    let joints = manifest.joint_names.len();
    let mut writer = LatentsWriter::create(&run.join("latents.parquet"))?;
    let mut c = Codes {
        first_sp: Vec::new(),
        first_te: Vec::new(),
        tasks: Vec::new(),
        modes: Vec::new(),
        rollout_chunks: 0,
    };
    for (g, first) in batches(manifest, cp) {
        let rows = batch_rows(demos, g, joints, cp, pool, first)?;
        let codes = enc.encode(&rows);
        for (r, ((cs, _), (ct, _))) in rows.iter().zip(&codes) {
            c.first_sp.push(cs[0]);
            c.first_te.push(ct[0]);
            c.tasks.push(r.task.clone());
            c.modes.push(r.mode);
        }
        writer.write("train", &rows, &codes)?;
    }
    if let Some(ev) = &rm.encode {
        let edir = PathBuf::from(&ev.dir);
        let (em, edemos) = Dataset::at(&edir).open_demos()?;
        if em.joint_names.len() != joints {
            return Err(Error::input(
                Dataset::at(&edir).manifest_path(),
                "joint_names",
                format!(
                    "{} joints, but the training dataset has {joints}",
                    em.joint_names.len()
                ),
            ));
        }
        for (g, first) in batches(&em, cp) {
            let rows = batch_rows(&edemos, g, joints, cp, pool, first)?;
            let codes = enc.encode(&rows);
            c.rollout_chunks += rows.len();
            writer.write("rollout", &rows, &codes)?;
        }
    }
    writer.close()?;
    Ok(c)
}

/// `RUN/codebooks.json` and `RUN/metrics.json`, and the artifact events of all three files.
fn write_outputs(
    run: &Path,
    p: &RvqParams,
    cp: &ChunkParams,
    enc: &Encoder,
    metrics: &RvqMetrics,
    log: &mut EventLog,
) -> Result<()> {
    let (q_sp, q_te, mode_dirs, dim_sp) = (enc.q_sp, enc.q_te, enc.mode_dirs, enc.dim_sp);
    let codebooks = json!({
        "format": "momo-data rvq codebooks",
        "version": 1,
        "params": p,
        "chunk_params": cp,
        "spatial": q_sp,
        "spatial_removed_directions": mode_dirs.chunks(dim_sp.max(1)).collect::<Vec<_>>(),
        "temporal": q_te,
    });
    crate::fsutil::write_atomic(
        &run.join("codebooks.json"),
        (serde_json::to_string(&codebooks).expect("json") + "\n").as_bytes(),
    )?;
    crate::fsutil::write_atomic(
        &run.join("metrics.json"),
        (serde_json::to_string_pretty(metrics).expect("json") + "\n").as_bytes(),
    )?;
    for (kind, path) in [
        (ArtifactKind::Latents, "latents.parquet"),
        (ArtifactKind::Checkpoint, "codebooks.json"),
        (ArtifactKind::Metrics, "metrics.json"),
    ] {
        log.record(Event::Artifact {
            kind,
            path: path.into(),
        })?;
    }
    Ok(())
}

/// Record the next of `total` progress steps.
fn progress(
    log: &mut EventLog,
    step: &mut u64,
    total: u64,
    metrics: BTreeMap<String, f64>,
) -> Result<()> {
    crate::interrupt::check()?;
    *step += 1;
    log.record(Event::Progress {
        step: *step,
        total: Some(total),
        metrics,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pooling_averages_bins() {
        // 4 frames × 1 joint → 2 positions
        assert_eq!(pool(&[1.0, 3.0, 5.0, 7.0], 1, 2), vec![2.0, 6.0]);
        // 5 frames → 2 positions: frames 0..2 and 2..5
        assert_eq!(pool(&[0.0, 2.0, 4.0, 6.0, 8.0], 1, 2), vec![1.0, 6.0]);
        // 2 joints keep apart
        assert_eq!(pool(&[1.0, 10.0, 3.0, 30.0], 2, 1), vec![2.0, 20.0]);
    }

    #[test]
    fn parameters_are_checked() {
        let mut m = default_params();
        assert_eq!(
            RvqParams::from_map(&m).unwrap().spatial_levels,
            vec![64, 512, 512, 512]
        );
        m.insert("pool".into(), json!(0));
        assert!(RvqParams::from_map(&m).is_err());
        let mut m = default_params();
        m.insert("temporal_levels".into(), json!([]));
        assert!(RvqParams::from_map(&m).is_err());
    }
}
