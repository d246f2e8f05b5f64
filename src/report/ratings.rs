//! Readers of the report's CSV inputs: human ratings (`rater,rollout,style_adhesion,
//! task_completion`, scores 0–10) and evaluation segments (`episode,segment_start,segment_end`,
//! frames, several rows per episode allowed). Rollouts and episodes are named as in the
//! annotations (the manifest's `source`). Every bad row is reported at once.

use std::collections::{BTreeMap, HashSet};
use std::path::Path;

use crate::annotations::CsvReader;
use crate::error::Result;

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
        let score = |k: usize| -> std::result::Result<f64, String> {
            let s = get(k);
            match s.parse::<f64>() {
                Ok(v) if (0.0..=10.0).contains(&v) => Ok(v),
                _ => Err(format!(
                    "line {line} ({rollout}): {}: {s:?} is not a score in [0, 10]",
                    need[k]
                )),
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
                problems.extend(a.err());
                problems.extend(b.err());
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
