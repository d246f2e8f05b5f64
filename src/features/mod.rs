//! Per-chunk features for tokenizer training: the chunk index (T frames every `stride`, padded
//! like robomimic's `pad_seq_length`), DCT-II of joint deltas, and motion metrics; plus the
//! vx300s kinematics they rest on. Pure numerics: no I/O here, except in `stage`, which runs them
//! over a dataset (one machine or a shard) and writes the tables through `crate::dataset`.

pub mod dct;
pub mod kinematics;
pub mod metrics;
pub mod stage;

use crate::error::{Error, Result};
pub use dct::{DctNorm, DeltaDct, JointDeltas};
pub use metrics::{MetricParams, Metrics, StepTerms, ee_poses, metrics, metrics_with_poses};

/// How chunks are cut and described.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChunkParams {
    /// Frames per chunk (T).
    pub chunk: usize,
    /// Frames between chunk starts.
    pub stride: usize,
    /// DCT coefficients kept per joint (C ≤ T − 1).
    pub dct_coeffs: usize,
    pub dct_norm: DctNorm,
    /// Chunks running past the end repeat the last frame (else only full chunks).
    pub pad: bool,
    pub fps: f64,
    /// Joint speed (rad/s) below which a step is a pause.
    pub pause_threshold: f64,
}

/// How `features` cuts and describes chunks, as its command line (and a pipeline's features
/// stage) says it; the frame rate comes from the dataset ([`ChunkOptions::params`]).
#[derive(Debug, Clone, clap::Args)]
pub struct ChunkOptions {
    /// Frames per chunk (T).
    #[arg(long, default_value_t = 100)]
    pub chunk: usize,
    /// Frames between chunk starts.
    #[arg(long, default_value_t = 10)]
    pub stride: usize,
    /// DCT coefficients kept per joint (C ≤ T − 1).
    #[arg(long, default_value_t = 16)]
    pub dct_coeffs: usize,
    /// Coefficient scaling: `paper` (eq. 1, scipy dct / 2) or `ortho` (scipy norm="ortho").
    #[arg(long, value_enum, default_value_t = DctNorm::Paper)]
    pub dct_norm: DctNorm,
    /// Chunks running past the end repeat the last frame, like robomimic's pad_seq_length (default).
    #[arg(long, overrides_with = "no_pad")]
    pub pad: bool,
    /// Only full chunks.
    #[arg(long)]
    pub no_pad: bool,
    /// Joint speed (rad/s) below which a step counts as a pause.
    #[arg(long, default_value_t = 0.05)]
    pub pause_threshold: f64,
}

impl ChunkOptions {
    /// The parameters for a dataset recorded at `fps`.
    pub fn params(&self, fps: f64) -> ChunkParams {
        ChunkParams {
            chunk: self.chunk,
            stride: self.stride,
            dct_coeffs: self.dct_coeffs,
            dct_norm: self.dct_norm,
            pad: !self.no_pad,
            fps,
            pause_threshold: self.pause_threshold,
        }
    }
}

/// The longest chunk `features` builds (a DCT and its buffers are allocated per chunk):
/// 20 000 frames is 400 s at 50 Hz.
pub const MAX_CHUNK: usize = 20_000;

impl ChunkParams {
    /// Check the parameters; every problem is a usage error naming the flag.
    pub fn check(&self) -> Result<()> {
        if self.stride == 0 {
            return Err(Error::Usage("--stride must be at least 1".into()));
        }
        if self.chunk < 4 || self.chunk > MAX_CHUNK {
            return Err(Error::Usage(format!(
                "--chunk must be in 4..={MAX_CHUNK} frames, not {}",
                self.chunk
            )));
        }
        if self.dct_coeffs == 0 || self.dct_coeffs > self.chunk - 1 {
            return Err(Error::Usage(format!(
                "--dct-coeffs must be in 1..={} (T − 1 deltas of a {}-frame chunk), not {}",
                self.chunk - 1,
                self.chunk,
                self.dct_coeffs
            )));
        }
        Ok(())
    }

    /// The one chunk numbering every stage shares (`features` writes it as `chunk_id`, `rvq`
    /// and the pairs refer to it): episodes in the given (manifest) order, each episode's
    /// chunks by start frame, numbered from 0 across the dataset. Returns the id of each
    /// episode's first chunk and the total; episode `i`'s chunks are
    /// `first[i] .. first[i] + starts(len_i).len()`.
    pub fn chunk_ids(&self, lengths: impl IntoIterator<Item = usize>) -> (Vec<i64>, i64) {
        let mut next = 0i64;
        let first = lengths
            .into_iter()
            .map(|len| {
                let at = next;
                next += self.starts(len).len() as i64;
                at
            })
            .collect();
        (first, next)
    }

    /// Start frames of the chunks of an episode of `len` frames.
    pub fn starts(&self, len: usize) -> Vec<usize> {
        if self.pad {
            (0..len).step_by(self.stride).collect()
        } else if len >= self.chunk {
            (0..=len - self.chunk).step_by(self.stride).collect()
        } else {
            vec![]
        }
    }
}

/// The `chunk × joints` window of `actions` (row-major, `len × joints`) starting at `start`,
/// as f64, with frames past the end repeating the last one. Returns the number padded.
pub fn window(
    actions: &[f32],
    joints: usize,
    start: usize,
    chunk: usize,
    out: &mut Vec<f64>,
) -> usize {
    let len = actions.len() / joints;
    out.clear();
    let mut padded = 0;
    for t in start..start + chunk {
        let src = t.min(len - 1);
        if t >= len {
            padded += 1;
        }
        out.extend(
            actions[src * joints..(src + 1) * joints]
                .iter()
                .map(|v| *v as f64),
        );
    }
    padded
}

/// Everything computed for one chunk.
#[derive(Debug, Clone)]
pub struct ChunkFeatures {
    pub start: usize,
    pub padded: usize,
    /// `dct_coeffs × joints`, row-major.
    pub dct: Vec<f64>,
    pub metrics: Metrics,
}

/// Features of every chunk of one episode (`actions` row-major `len × joints`, joints ≥ 6).
pub fn episode_chunks(
    actions: &[f32],
    joints: usize,
    p: &ChunkParams,
    dct: &mut DeltaDct,
) -> Vec<ChunkFeatures> {
    let mp = MetricParams {
        fps: p.fps,
        pause_threshold: p.pause_threshold,
    };
    let len = actions.len() / joints;
    let starts = p.starts(len);
    let Some(&last) = starts.last() else {
        return Vec::new();
    };
    // Chunks overlap T / stride times, so everything per frame is computed once, on the
    // episode padded as far as its last chunk reaches (the padding repeats the last frame,
    // as `window` does): the kinematics, the metrics' per-step terms, and the joint deltas the
    // DCT transforms. Each chunk then reads its slice of them.
    let frames = last + p.chunk;
    let mut q: Vec<f64> = Vec::with_capacity(frames.max(len) * joints);
    q.extend(actions.iter().map(|v| *v as f64));
    let mut poses = ee_poses(&q, joints);
    for _ in len..frames {
        q.extend_from_within((len - 1) * joints..len * joints);
        poses.push(poses[len - 1]);
    }
    q.truncate(frames * joints);
    poses.truncate(frames);
    let terms = StepTerms::of(&q, joints, &poses);
    let deltas = JointDeltas::of(&q, joints);
    starts
        .into_iter()
        .map(|start| {
            let mut d = Vec::with_capacity(p.dct_coeffs * joints);
            dct.features_of_deltas(&deltas, start, &mut d);
            ChunkFeatures {
                start,
                padded: (start + p.chunk).saturating_sub(len),
                dct: d,
                metrics: terms.window(start, p.chunk, mp),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {

    #[test]
    fn one_chunk_numbering_across_episodes() {
        let p = ChunkParams {
            chunk: 10,
            stride: 5,
            dct_coeffs: 4,
            dct_norm: DctNorm::Ortho,
            pad: false,
            fps: 50.0,
            pause_threshold: 0.05,
        };
        // 30 frames: starts 0, 5, 10, 15, 20; 9 frames: none; 10 frames: one
        let (first, total) = p.chunk_ids([30, 9, 10, 12]);
        assert_eq!(first, vec![0, 5, 5, 6]);
        assert_eq!(total, 6 + p.starts(12).len() as i64);
    }

    use super::*;

    fn params(pad: bool) -> ChunkParams {
        ChunkParams {
            chunk: 100,
            stride: 10,
            dct_coeffs: 16,
            dct_norm: DctNorm::Paper,
            pad,
            fps: 50.0,
            pause_threshold: 0.05,
        }
    }

    #[test]
    fn starts_pad_and_no_pad() {
        assert_eq!(params(true).starts(25), vec![0, 10, 20]);
        assert_eq!(params(false).starts(25), Vec::<usize>::new());
        assert_eq!(params(false).starts(120), vec![0, 10, 20]);
        assert_eq!(params(true).starts(120).len(), 12);
    }

    #[test]
    fn bad_parameters_are_usage_errors() {
        let mut p = params(true);
        p.stride = 0;
        assert!(p.check().unwrap_err().is_usage());
        let mut p = params(true);
        p.dct_coeffs = 100;
        assert!(p.check().unwrap_err().is_usage());
    }

    #[test]
    fn each_chunk_is_the_same_bits_as_computed_from_its_own_window() {
        // The per-frame terms are computed once per episode; every chunk, padded or not, must
        // still equal what its window alone gives (DCT and every metric, exactly).
        let joints = 7;
        for (len, pad) in [
            (137, true),
            (137, false),
            (100, true),
            (3, true),
            (250, false),
        ] {
            let mut p = params(pad);
            p.pause_threshold = 0.4;
            let actions: Vec<f32> = (0..len * joints)
                .map(|i| ((i * 37 % 101) as f32 * 0.013).sin() + (i / joints) as f32 * 0.002)
                .collect();
            let mut dct = DeltaDct::new(p.chunk, p.dct_coeffs, p.dct_norm);
            let chunks = episode_chunks(&actions, joints, &p, &mut dct);
            assert_eq!(chunks.len(), p.starts(len).len());
            let mp = MetricParams {
                fps: p.fps,
                pause_threshold: p.pause_threshold,
            };
            let mut w = Vec::new();
            for c in &chunks {
                let padded = window(&actions, joints, c.start, p.chunk, &mut w);
                assert_eq!(c.padded, padded, "len {len} start {}", c.start);
                let mut d = Vec::new();
                dct.features(&w, joints, &mut d);
                assert_eq!(c.dct, d, "len {len} start {}", c.start);
                assert_eq!(
                    c.metrics,
                    metrics(&w, joints, mp),
                    "len {len} start {}",
                    c.start
                );
            }
        }
    }

    #[test]
    fn window_repeats_the_last_frame() {
        let a: Vec<f32> = (0..6).map(|v| v as f32).collect(); // 3 frames × 2 joints
        let mut w = Vec::new();
        assert_eq!(window(&a, 2, 1, 4, &mut w), 2);
        assert_eq!(w, vec![2.0, 3.0, 4.0, 5.0, 4.0, 5.0, 4.0, 5.0]);
    }
}
