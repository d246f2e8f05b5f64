//! Readers of the report's CSV inputs: human ratings (`rater,rollout,style_adhesion,
//! task_completion`, scores 0–10) and evaluation segments (`episode,segment_start,segment_end`,
//! frames, several rows per episode allowed). Rollouts and episodes are named as in the
//! annotations (the manifest's `source`). Every bad row is reported at once.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::path::Path;

use crate::annotations::CsvReader;
use crate::error::Invalid;
use crate::error::Result;
use crate::manifest::{EpisodeEntry, Manifest};
use crate::report::Rating;
use crate::report::figures::trim_float;

/// One rating row, as written.
#[derive(Debug, Clone, PartialEq)]
pub struct RatingRow {
    pub line: usize,
    pub rater: String,
    pub rollout: String,
    pub style_adhesion: f64,
    pub task_completion: f64,
}

/// Normalize a rollout name for matching (`./a/b.hdf5` and `a/b.hdf5` are the same).
pub fn normalize(name: &str) -> String {
    name.trim().trim_start_matches("./").replace('\\', "/")
}

/// The episodes of `manifest` by their normalized source path (how CSVs name rollouts).
pub fn by_source(manifest: &Manifest) -> HashMap<String, &EpisodeEntry> {
    manifest
        .episodes
        .iter()
        .map(|e| (normalize(&e.source), e))
        .collect()
}

/// Read a ratings CSV.
pub fn read_ratings(path: &Path) -> Result<Vec<RatingRow>> {
    let csv = CsvReader::open(path)?;
    let need = ["rater", "rollout", "style_adhesion", "task_completion"];
    let c = csv.columns(&need)?;
    let mut rows = Vec::new();
    let mut seen: HashSet<(String, String)> = HashSet::new();
    csv.rows("rating", |line, rec, problems| {
        let get = |k: usize| rec.get(c[k]).unwrap_or("");
        let (rater, rollout) = (get(0).to_string(), normalize(get(1)));
        if rater.is_empty() || rollout.is_empty() {
            problems.push(format!("line {line}: empty rater or rollout"));
            return;
        }
        let score = |k: usize| -> std::result::Result<f64, Invalid> {
            let s = get(k);
            match s.parse::<f64>() {
                Ok(v) if (0.0..=10.0).contains(&v) => Ok(v),
                _ => Err(format!(
                    "line {line} ({rollout}): {}: {s:?} is not a score in [0, 10]",
                    need[k]
                )
                .into()),
            }
        };
        match (score(2), score(3)) {
            (Ok(sa), Ok(tc)) => {
                if !seen.insert((rater.clone(), rollout.clone())) {
                    problems.push(format!(
                        "line {line}: rater {rater:?} rates {rollout} a second time"
                    ));
                    return;
                }
                rows.push(RatingRow {
                    line,
                    rater,
                    rollout,
                    style_adhesion: sa,
                    task_completion: tc,
                });
            }
            (a, b) => {
                problems.extend(a.err().map(|e| e.to_string()));
                problems.extend(b.err().map(|e| e.to_string()));
            }
        }
    })?;
    Ok(rows)
}

/// Segments per episode: `(CSV line, start, end)`, in file order.
pub type SegmentsByEpisode = BTreeMap<String, Vec<(usize, usize, usize)>>;

/// Read a segments CSV: episode → its `[start, end)` ranges, in file order.
pub fn read_segments(path: &Path) -> Result<SegmentsByEpisode> {
    let csv = CsvReader::open(path)?;
    let c = csv.columns(&["episode", "segment_start", "segment_end"])?;
    let mut out = SegmentsByEpisode::new();
    csv.rows("segment", |line, rec, problems| {
        let get = |k: usize| rec.get(c[k]).filter(|s| !s.is_empty());
        let Some(ep) = get(0) else {
            problems.push(format!("line {line}: empty episode"));
            return;
        };
        match crate::annotations::parse_segment(get(1), get(2)) {
            Ok(Some((a, b))) => out.entry(normalize(ep)).or_default().push((line, a, b)),
            Ok(None) => problems.push(format!("line {line} ({ep}): no segment_start/segment_end")),
            Err(why) => problems.push(format!("line {line} ({ep}): {why}")),
        }
    })?;
    Ok(out)
}

/// The ratings CSV at `path` joined to the evaluation episodes (by rollout path), with a
/// note for ratings of unknown rollouts and for cells no rating covers.
pub fn rating_inputs(
    path: &Path,
    manifest: &Manifest,
    cells: &[super::Cell],
    notes: &mut Vec<String>,
) -> Result<Vec<Rating>> {
    let rows = read_ratings(path)?;
    let by_source = by_source(manifest);
    let mut unknown = Vec::new();
    let mut out = Vec::new();
    for r in rows {
        match by_source.get(&r.rollout) {
            Some(e) => out.push(Rating {
                task: e.task.clone(),
                mode_scaler: e.mode_scaler,
                style_adhesion: r.style_adhesion,
                task_completion: r.task_completion,
            }),
            None => unknown.push(format!("{} (line {})", r.rollout, r.line)),
        }
    }
    if !unknown.is_empty() {
        notes.push(format!(
            "{}: {} rating(s) name rollouts that are not in the evaluation dataset and are left out: {}",
            path.display(),
            unknown.len(),
            unknown.join(", ")
        ));
    }
    let rated: BTreeSet<(String, u64)> = out
        .iter()
        .map(|r| (r.task.clone(), r.mode_scaler.to_bits()))
        .collect();
    for c in cells {
        if !rated.contains(&(c.task.clone(), c.mode_scaler.to_bits())) {
            notes.push(format!(
                "cell {} s={} has no ratings",
                c.task,
                trim_float(c.mode_scaler)
            ));
        }
    }
    Ok(out)
}
