//! The evaluation report: its model (every number it shows, as serialized to `report.json`),
//! built from per-segment motion metrics, the training coverage, latents and ratings; and its
//! renderers (`render`: HTML and Markdown through templates, `figures`: SVG and PNG through
//! plotters). Reading the inputs lives in `latents`, `ratings`, `segments` and `projections`; `write` runs them and commits the report directory.

pub mod build;
pub mod figures;
pub mod latents;
pub mod projections;
pub mod ratings;
pub mod render;
pub mod segments;
pub mod write;

use std::collections::BTreeMap;

use serde::Serialize;

use crate::analysis::pca::{self, Pca};
use crate::analysis::spearman::{Spearman, spearman};
use crate::analysis::summary::{MeanSem, mean_sem, monotonicity};
use crate::episode::Mode;
use crate::error::Invalid;
use crate::features::metrics::Metrics;
use crate::manifest::Coverage;

/// Version of the `report.json` layout.
pub const REPORT_SCHEMA_VERSION: u32 = 1;

/// The metrics a cell shows: name → how it is computed from a segment.
pub const CELL_METRICS: [&str; 7] = [
    "speed_mean",
    "accel_mean",
    "pitch_mean",
    "qpos_speed_mean",
    "qpos_accel_mean",
    "qpos_pitch_mean",
    "ee_speed_mean",
];

/// Metrics whose Spearman correlation with the requested s is reported (commanded actions).
pub const SPEARMAN_METRICS: [&str; 2] = ["speed_mean", "accel_mean"];

/// One evaluated segment of a rollout, with its motion metrics.
#[derive(Debug, Clone)]
pub struct Segment {
    pub episode_index: usize,
    /// The rollout as named in the annotations.
    pub source: String,
    pub task: String,
    pub mode: Option<Mode>,
    pub mode_scaler: f64,
    /// `[start, end)` frames.
    pub start: usize,
    pub end: usize,
    /// Metrics of the commanded actions.
    pub commanded: Metrics,
    /// Metrics of the executed joint positions.
    pub executed: Metrics,
    /// End-effector positions of the executed joints (m), one per frame.
    pub ee_path: Vec<[f64; 3]>,
}

impl Segment {
    fn metric(&self, name: &str) -> f64 {
        match name {
            "speed_mean" => self.commanded.speed_mean,
            "accel_mean" => self.commanded.accel_mean,
            "pitch_mean" => self.commanded.pitch_mean,
            "qpos_speed_mean" => self.executed.speed_mean,
            "qpos_accel_mean" => self.executed.accel_mean,
            "qpos_pitch_mean" => self.executed.pitch_mean,
            "ee_speed_mean" => self.executed.ee_speed_mean,
            _ => f64::NAN,
        }
    }
}

/// One (task, s) cell of the evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    pub task: String,
    pub mode_scaler: f64,
    /// The mode the rollouts were asked for: annotated, or implied by s (null at s = 0.5).
    pub mode: Option<Mode>,
    /// Segments in the cell.
    pub n: usize,
    /// The task–mode pair has no demonstration in the training coverage.
    pub transfer: bool,
    pub metrics: BTreeMap<String, MeanSem>,
}

/// One row of the Spearman table.
#[derive(Debug, Clone, Serialize)]
pub struct SpearmanRow {
    pub task: String,
    pub metric: String,
    #[serde(flatten)]
    pub stat: Spearman,
}

/// One projected latent.
#[derive(Debug, Clone, Serialize)]
pub struct PcaPoint {
    pub id: String,
    pub source: String,
    pub task: String,
    pub mode_scaler: f64,
    pub pc1: f64,
    pub pc2: f64,
}

/// The PCA of one latent stream.
#[derive(Debug, Clone, Serialize)]
pub struct PcaStream {
    /// `z_sp` or `z_te`.
    pub stream: String,
    pub dim: usize,
    pub n_train: usize,
    pub n_rollout: usize,
    pub solver: pca::Solver,
    pub iterations: usize,
    pub explained_variance_ratio: Vec<f64>,
    /// Train rows first, then rollouts, each in file order.
    pub points: Vec<PcaPoint>,
}

/// Ratings of one (task, s) cell.
#[derive(Debug, Clone, Serialize)]
pub struct RatingCell {
    pub task: String,
    pub mode_scaler: f64,
    /// Ratings (rater × rollout) in the cell.
    pub n: usize,
    pub style_adhesion: MeanSem,
    pub task_completion: MeanSem,
}

/// Task completion of one (task, s) cell of simulated rollouts.
#[derive(Debug, Clone, Serialize)]
pub struct CompletionCell {
    pub task: String,
    pub mode_scaler: f64,
    pub n: usize,
    pub transfer: bool,
    /// Fraction of the task's key poses reached in order, mean ± SEM over rollouts.
    pub completion: MeanSem,
    /// Fraction of rollouts that reached every key pose.
    pub success_rate: f64,
}

/// Group rollout outcomes into (task, s) cells, in the order of `cells` (transfer flags from
/// there); rollouts of episodes the evaluated dataset does not hold are left out with a note.
pub fn completion_cells(
    outcomes: &[crate::sim::rollouts::Outcome],
    cells: &[Cell],
    notes: &mut Vec<String>,
) -> Vec<CompletionCell> {
    let mut groups: BTreeMap<(String, u64), Vec<&crate::sim::rollouts::Outcome>> = BTreeMap::new();
    for o in outcomes {
        groups
            .entry((o.task.clone(), o.mode_scaler.to_bits()))
            .or_default()
            .push(o);
    }
    let mut out = Vec::new();
    for c in cells {
        if let Some(g) = groups.remove(&(c.task.clone(), c.mode_scaler.to_bits())) {
            let x: Vec<f64> = g.iter().map(|o| o.completion).collect();
            out.push(CompletionCell {
                task: c.task.clone(),
                mode_scaler: c.mode_scaler,
                n: g.len(),
                transfer: c.transfer,
                completion: crate::analysis::summary::mean_sem(&x),
                success_rate: g.iter().filter(|o| o.success).count() as f64 / g.len() as f64,
            });
        }
    }
    for ((task, s), g) in groups {
        notes.push(format!(
            "rollouts: {} rollout(s) of {task} at s = {} have no cell in the evaluated dataset (left out)",
            g.len(),
            f64::from_bits(s)
        ));
    }
    out
}

/// Whether a task's mean style adhesion moves monotonically with s.
#[derive(Debug, Clone, Serialize)]
pub struct Monotonic {
    pub task: String,
    /// `increasing`, `decreasing`, `constant` or `non-monotonic` (in increasing s).
    pub direction: String,
    pub scalers: Vec<f64>,
    pub means: Vec<f64>,
}

/// Everything the report shows.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub schema_version: u32,
    pub tool_version: String,
    pub eval_dataset: String,
    pub train_dataset: Option<String>,
    pub fps: f64,
    pub tasks: Vec<String>,
    pub scalers: Vec<f64>,
    pub segments: usize,
    /// The training task × mode coverage (`--train`), if given.
    pub training_coverage: Option<Coverage>,
    pub cells: Vec<Cell>,
    pub spearman: Vec<SpearmanRow>,
    pub pca: Vec<PcaStream>,
    pub ratings: Vec<RatingCell>,
    pub style_monotonic: Vec<Monotonic>,
    /// Task completion per (task, s) from the simulation's `rollouts.parquet` (`--rollouts`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub completion: Vec<CompletionCell>,
    /// Problems the report worked around, shown at the top of every rendering.
    pub notes: Vec<String>,
}

/// Whether the (task, mode) pair of a cell is missing from the training coverage. A cell
/// without a mode (s = 0.5) is transfer only if the task was never demonstrated.
pub fn is_transfer(coverage: &Coverage, task: &str, mode: Option<Mode>) -> bool {
    let Some(row) = coverage.matrix.get(task) else {
        return true;
    };
    match mode {
        Some(m) => row.get(m.as_str()).copied().unwrap_or(0) == 0,
        None => row.values().all(|n| *n == 0),
    }
}

/// Group segments into (task, s) cells, in task then s order.
pub fn cells(
    segments: &[Segment],
    coverage: Option<&Coverage>,
    notes: &mut Vec<String>,
) -> Vec<Cell> {
    let mut groups: BTreeMap<(String, u64), Vec<&Segment>> = BTreeMap::new();
    for s in segments {
        groups
            .entry((s.task.clone(), scaler_key(s.mode_scaler)))
            .or_default()
            .push(s);
    }
    let mut out = Vec::new();
    for ((task, _), segs) in groups {
        let s = segs[0].mode_scaler;
        let mode = segs[0]
            .mode
            .filter(|m| segs.iter().all(|x| x.mode == Some(*m)));
        let mut metrics = BTreeMap::new();
        for m in CELL_METRICS {
            let v: Vec<f64> = segs.iter().map(|x| x.metric(m)).collect();
            metrics.insert(m.to_string(), mean_sem(&v));
        }
        if segs.len() < 2 {
            notes.push(format!("cell {task} s={s}: a single segment, so no SEM"));
        }
        out.push(Cell {
            transfer: coverage.is_some_and(|c| is_transfer(c, &task, mode)),
            task,
            mode_scaler: s,
            mode,
            n: segs.len(),
            metrics,
        });
    }
    out
}

/// Scalers compare exactly; the key orders them numerically (all s are in [0, 1]).
fn scaler_key(s: f64) -> u64 {
    s.to_bits()
}

/// Per task: Spearman ρ between the requested s and each of [`SPEARMAN_METRICS`].
pub fn spearman_table(
    segments: &[Segment],
    tasks: &[String],
    notes: &mut Vec<String>,
) -> Vec<SpearmanRow> {
    let mut rows = Vec::new();
    for task in tasks {
        let segs: Vec<&Segment> = segments.iter().filter(|s| &s.task == task).collect();
        let x: Vec<f64> = segs.iter().map(|s| s.mode_scaler).collect();
        for m in SPEARMAN_METRICS {
            let y: Vec<f64> = segs.iter().map(|s| s.metric(m)).collect();
            let stat = spearman(&x, &y);
            if let Some(note) = &stat.note {
                notes.push(format!("Spearman {task} / {m}: {note} (n = {})", stat.n));
            }
            rows.push(SpearmanRow {
                task: task.clone(),
                metric: m.to_string(),
                stat,
            });
        }
    }
    rows
}

/// One latent row's label.
#[derive(Debug, Clone)]
pub struct LatentLabel {
    pub id: String,
    pub task: String,
    pub mode_scaler: f64,
}

/// PCA of one stream: fitted on `train` (n × dim), applied to `train` and `rollout`.
pub fn pca_stream<T: pca::Sample>(
    stream: &str,
    dim: usize,
    train: (&[T], &[LatentLabel]),
    rollout: (&[T], &[LatentLabel]),
    opt: pca::Options,
) -> Result<(PcaStream, Pca), Invalid> {
    let fit = pca::fit(train.0, train.1.len(), dim, opt)?;
    let mut points = Vec::with_capacity(train.1.len() + rollout.1.len());
    for (source, (x, labels)) in [("train", train), ("rollout", rollout)] {
        let p = fit.transform(x);
        for (l, xy) in labels.iter().zip(p.chunks_exact(2)) {
            points.push(PcaPoint {
                id: l.id.clone(),
                source: source.into(),
                task: l.task.clone(),
                mode_scaler: l.mode_scaler,
                pc1: xy[0],
                pc2: xy[1],
            });
        }
    }
    Ok((
        PcaStream {
            stream: stream.into(),
            dim,
            n_train: train.1.len(),
            n_rollout: rollout.1.len(),
            solver: fit.solver,
            iterations: fit.iterations,
            explained_variance_ratio: fit.explained_variance_ratio.clone(),
            points,
        },
        fit,
    ))
}

/// One rating, already matched to its rollout's cell.
#[derive(Debug, Clone)]
pub struct Rating {
    pub task: String,
    pub mode_scaler: f64,
    pub style_adhesion: f64,
    pub task_completion: f64,
}

/// Per-cell rating means and each task's style-adhesion monotonicity in s.
pub fn rating_cells(ratings: &[Rating]) -> (Vec<RatingCell>, Vec<Monotonic>) {
    let mut groups: BTreeMap<(String, u64), Vec<&Rating>> = BTreeMap::new();
    for r in ratings {
        groups
            .entry((r.task.clone(), scaler_key(r.mode_scaler)))
            .or_default()
            .push(r);
    }
    let cells: Vec<RatingCell> = groups
        .into_iter()
        .map(|((task, _), rs)| RatingCell {
            mode_scaler: rs[0].mode_scaler,
            n: rs.len(),
            style_adhesion: mean_sem(&rs.iter().map(|r| r.style_adhesion).collect::<Vec<_>>()),
            task_completion: mean_sem(&rs.iter().map(|r| r.task_completion).collect::<Vec<_>>()),
            task,
        })
        .collect();
    let mut mono = Vec::new();
    let mut i = 0;
    while i < cells.len() {
        let task = &cells[i].task;
        let group: Vec<&RatingCell> = cells[i..].iter().take_while(|c| &c.task == task).collect();
        let means: Vec<f64> = group.iter().map(|c| c.style_adhesion.mean).collect();
        mono.push(Monotonic {
            task: task.clone(),
            direction: monotonicity(&means).into(),
            scalers: group.iter().map(|c| c.mode_scaler).collect(),
            means,
        });
        i += group.len();
    }
    (cells, mono)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cov(pairs: &[(&str, Mode)]) -> Coverage {
        Coverage::compute(pairs.iter().map(|(t, m)| (*t, Some(*m))))
    }

    #[test]
    fn transfer_cells_are_missing_pairs() {
        let c = cov(&[("pick", Mode::A), ("pick", Mode::B), ("push", Mode::B)]);
        assert!(!is_transfer(&c, "pick", Some(Mode::A)));
        assert!(is_transfer(&c, "push", Some(Mode::A)));
        assert!(!is_transfer(&c, "push", Some(Mode::B)));
        assert!(!is_transfer(&c, "push", None));
        assert!(is_transfer(&c, "pour", None));
    }

    #[test]
    fn ratings_monotonicity_per_task() {
        let r = |task: &str, s, sa| Rating {
            task: task.into(),
            mode_scaler: s,
            style_adhesion: sa,
            task_completion: 5.0,
        };
        let (cells, mono) = rating_cells(&[
            r("pick", 0.9, 8.0),
            r("pick", 0.1, 2.0),
            r("pick", 0.5, 5.0),
            r("push", 0.1, 3.0),
            r("push", 0.9, 1.0),
        ]);
        assert_eq!(cells.len(), 5);
        assert_eq!(cells[0].mode_scaler, 0.1);
        assert_eq!(mono[0].direction, "increasing");
        assert_eq!(mono[1].direction, "decreasing");
    }
}
