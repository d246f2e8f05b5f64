//! Donor matching for one task: each base episode's donors (a seeded sample of the opposite
//! mode's episodes, distinct), and for each of its chunks the donor chunk at the same task
//! progress. Pure: episodes and their actions in, pairs out; `pair-swaps` does the I/O.

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde::Serialize;

use super::{Strategy, chunk_cost, dtw_map, nearest_phase, nearest_start};
use crate::episode::Mode;
use crate::rng::Rng;

/// Parameters of donor matching: `pair-swaps`' command line, a pipeline stage's keys, its
/// provenance.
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

/// One chunk as `chunks.parquet` lists it: its id and first frame.
#[derive(Debug, Clone)]
pub struct ChunkRef {
    pub id: i64,
    pub start: usize,
}

/// Chunks of one episode, sorted by start.
#[derive(Debug, Clone)]
pub struct EpisodeChunks {
    pub episode: usize,
    pub len: usize,
    pub mode: Mode,
    chunks: Vec<ChunkRef>,
    starts: Vec<usize>,
}

impl EpisodeChunks {
    /// Episode `episode` of `len` frames in `mode`, with its chunks in any order.
    pub fn new(episode: usize, len: usize, mode: Mode, mut chunks: Vec<ChunkRef>) -> Self {
        chunks.sort_by_key(|c| c.start);
        EpisodeChunks {
            episode,
            len,
            mode,
            starts: chunks.iter().map(|c| c.start).collect(),
            chunks,
        }
    }
}

// A pair is a row of the pair table, so the file layer defines it.
pub use crate::dataset::swap_pairs::Pair;

/// The pairs of one task's episodes (`actions[episode]` row-major, `joints` wide; chunks of
/// `chunk_len` frames), sorted by base chunk then donor rank, and how many DTW alignments
/// they took.
pub fn match_task(
    eps: &[EpisodeChunks],
    actions: &BTreeMap<usize, Vec<f32>>,
    p: &PairParams,
    chunk_len: usize,
    joints: usize,
) -> (Vec<Pair>, usize) {
    let by_mode = |m: Mode| -> Vec<&EpisodeChunks> { eps.iter().filter(|e| e.mode == m).collect() };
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
    (pairs, dtw_alignments)
}

/// A task's estimated matching cost from its episodes' `(mode, length)`: every base episode
/// aligned with its donors (DTW is O(len_base × band × len_donor)).
pub fn estimated_cost(eps: &[(Mode, usize)], p: &PairParams) -> u64 {
    let mean = |m: Mode| {
        let l: Vec<f64> = eps
            .iter()
            .filter(|(mode, _)| *mode == m)
            .map(|(_, len)| *len as f64)
            .collect();
        (l.len(), l.iter().sum::<f64>() / l.len().max(1) as f64)
    };
    let (a, b) = (mean(Mode::A), mean(Mode::B));
    eps.iter()
        .map(|(mode, length)| {
            let (n, len) = if *mode == Mode::A { b } else { a };
            (n.min(p.donors) as f64 * *length as f64 * len * p.band) as u64 + 1
        })
        .sum()
}
