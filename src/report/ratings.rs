//! Readers of the report's CSV inputs: human ratings (`rater,rollout,style_adhesion,
//! task_completion`, scores 0–10) and evaluation segments (`episode,segment_start,segment_end`,
//! frames, several rows per episode allowed). Rollouts and episodes are named as in the
//! annotations (the manifest's `source`). Every bad row is reported at once.

use std::collections::{BTreeMap, HashSet};
use std::path::Path;

use crate::annotations::open_csv;
use crate::error::{Error, Result};

/// One rating row, as written.
#[derive(Debug, Clone, PartialEq)]
pub struct RatingRow {
    pub line: usize,
    pub rater: String,
    pub rollout: String,
    pub style_adhesion: f64,
    pub task_completion: f64,
}

fn columns(path: &Path, headers: &csv::StringRecord, need: &[&str]) -> Result<Vec<usize>> {
    need.iter()
        .map(|n| {
            headers.iter().position(|h| h == *n).ok_or_else(|| {
                Error::input(
                    path,
                    "header",
                    format!("missing column {n:?} (expected {})", need.join(",")),
                )
            })
        })
        .collect()
}

fn many(path: &Path, what: &str, problems: Vec<String>) -> Error {
    Error::Many {
        summary: format!("{}: {} bad {what} row(s)", path.display(), problems.len()),
        list: problems,
    }
}

/// Normalize a rollout name for matching (`./a/b.hdf5` and `a/b.hdf5` are the same).
pub fn normalize(name: &str) -> String {
    name.trim().trim_start_matches("./").replace('\\', "/")
}

/// Read a ratings CSV.
pub fn read_ratings(path: &Path) -> Result<Vec<RatingRow>> {
    let (mut rdr, headers) = open_csv(path)?;
    let need = ["rater", "rollout", "style_adhesion", "task_completion"];
    let c = columns(path, &headers, &need)?;
    let mut rows = Vec::new();
    let mut problems = Vec::new();
    let mut seen: HashSet<(String, String)> = HashSet::new();
    for (i, rec) in rdr.records().enumerate() {
        let line = i + 2;
        let rec = match rec {
            Ok(r) => r,
            Err(e) => {
                problems.push(format!("line {line}: {e}"));
                continue;
            }
        };
        let get = |k: usize| rec.get(c[k]).unwrap_or("");
        let (rater, rollout) = (get(0).to_string(), normalize(get(1)));
        if rater.is_empty() || rollout.is_empty() {
            problems.push(format!("line {line}: empty rater or rollout"));
            continue;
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
                    continue;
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
    }
    if !problems.is_empty() {
        return Err(many(path, "rating", problems));
    }
    Ok(rows)
}

/// Segments per episode: `(CSV line, start, end)`, in file order.
pub type SegmentsByEpisode = BTreeMap<String, Vec<(usize, usize, usize)>>;

/// Read a segments CSV: episode → its `[start, end)` ranges, in file order.
pub fn read_segments(path: &Path) -> Result<SegmentsByEpisode> {
    let (mut rdr, headers) = open_csv(path)?;
    let c = columns(path, &headers, &["episode", "segment_start", "segment_end"])?;
    let mut out = SegmentsByEpisode::new();
    let mut problems = Vec::new();
    for (i, rec) in rdr.records().enumerate() {
        let line = i + 2;
        let rec = match rec {
            Ok(r) => r,
            Err(e) => {
                problems.push(format!("line {line}: {e}"));
                continue;
            }
        };
        let get = |k: usize| rec.get(c[k]).filter(|s| !s.is_empty());
        let Some(ep) = get(0) else {
            problems.push(format!("line {line}: empty episode"));
            continue;
        };
        match crate::annotations::parse_segment(get(1), get(2)) {
            Ok(Some((a, b))) => out.entry(normalize(ep)).or_default().push((line, a, b)),
            Ok(None) => problems.push(format!("line {line} ({ep}): no segment_start/segment_end")),
            Err(why) => problems.push(format!("line {line} ({ep}): {why}")),
        }
    }
    if !problems.is_empty() {
        return Err(many(path, "segment", problems));
    }
    Ok(out)
}
