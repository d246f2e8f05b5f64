//! The report's segments: which `[start, end)` ranges of which rollout episodes are evaluated
//! (the whole episode, its annotated segment, or the rows of a segments CSV, each checked
//! against the episode's length), and their motion metrics, read in bounded batches.

use std::collections::BTreeMap;
use std::path::Path;

use rayon::prelude::*;

use super::Segment;
use super::ratings::{self, normalize};
use crate::dataset::{Dataset, Demos};
use crate::error::{Error, Result};
use crate::features::metrics::{MetricParams, ee_poses, metrics_with_poses};
use crate::manifest::{EpisodeEntry, Manifest};

/// Episodes read (and kept in memory) at a time; their segments are evaluated in parallel.
const BATCH: usize = 64;

/// The `[start, end)` ranges to evaluate per episode, checked against the episode lengths.
pub fn plan(
    manifest: &Manifest,
    segments_csv: Option<&Path>,
    dataset: &Path,
) -> Result<Vec<(usize, usize, usize)>> {
    let from_csv = match segments_csv {
        Some(p) => Some((p, ratings::read_segments(p)?)),
        None => None,
    };
    let by_source = ratings::by_source(manifest);
    let mut problems = Vec::new();
    if let Some((p, map)) = &from_csv {
        for (ep, rows) in map {
            if !by_source.contains_key(ep) {
                problems.push(format!(
                    "{}: line {}: episode {ep:?} is not in {}",
                    p.display(),
                    rows[0].0,
                    dataset.display()
                ));
            }
        }
    }
    let mut plan = Vec::new();
    for e in &manifest.episodes {
        let ranges: Vec<(Option<usize>, usize, usize)> = match from_csv
            .as_ref()
            .and_then(|(_, m)| m.get(&normalize(&e.source)))
        {
            Some(rows) => rows.iter().map(|(l, a, b)| (Some(*l), *a, *b)).collect(),
            None => match e.segment {
                Some([a, b]) => vec![(None, a, b)],
                None => vec![(None, 0, e.length)],
            },
        };
        for (line, a, b) in ranges {
            if b > e.length {
                let at = match (line, &from_csv) {
                    (Some(l), Some((p, _))) => format!("{}: line {l}", p.display()),
                    _ => format!(
                        "{}: episode {}",
                        Dataset::at(dataset).manifest_path().display(),
                        e.index
                    ),
                };
                problems.push(format!(
                    "{at}: segment [{a}, {b}) of {} ends past its {} frames",
                    e.source, e.length
                ));
                continue;
            }
            plan.push((e.index, a, b));
        }
    }
    if !problems.is_empty() {
        return Err(Error::Many {
            summary: format!("{} bad segment(s)", problems.len()),
            list: problems,
        });
    }
    Ok(plan)
}

fn to_f64(x: &[f32]) -> Vec<f64> {
    x.iter().map(|v| *v as f64).collect()
}

/// Read every planned segment's commanded and executed joints and compute its metrics.
pub fn evaluate(
    manifest: &Manifest,
    demos: &Demos,
    plan: &[(usize, usize, usize)],
    params: MetricParams,
    notes: &mut Vec<String>,
) -> Result<Vec<Segment>> {
    let mut by_episode: BTreeMap<usize, Vec<(usize, usize)>> = BTreeMap::new();
    for &(e, a, b) in plan {
        by_episode.entry(e).or_default().push((a, b));
    }
    let entries: Vec<&EpisodeEntry> = manifest
        .episodes
        .iter()
        .filter(|e| by_episode.contains_key(&e.index))
        .collect();
    let progress = crate::progress::bar(entries.len() as u64, "report");
    let mut out = Vec::new();
    for batch in entries.chunks(BATCH) {
        let mut loaded = Vec::with_capacity(batch.len());
        for e in batch {
            let (act, ja) = demos.read_actions(e)?;
            let (qpos, jq) = demos.read_matrix(e, "obs/qpos")?;
            loaded.push((*e, to_f64(&act), ja, to_f64(&qpos), jq));
        }
        let segs: Vec<Vec<Option<Segment>>> = loaded
            .par_iter()
            .map(|(e, act, ja, qpos, jq)| {
                by_episode[&e.index]
                    .iter()
                    .map(|&(a, b)| {
                        if b - a < 4 {
                            return None;
                        }
                        let act = &act[a * ja..b * ja];
                        let q = &qpos[a * jq..b * jq];
                        let pa = ee_poses(act, *ja);
                        let pq = ee_poses(q, *jq);
                        Some(Segment {
                            episode_index: e.index,
                            source: e.source.clone(),
                            task: e.task.clone(),
                            mode: e.mode,
                            mode_scaler: e.mode_scaler,
                            start: a,
                            end: b,
                            commanded: metrics_with_poses(act, *ja, params, &pa),
                            executed: metrics_with_poses(q, *jq, params, &pq),
                            ee_path: pq.iter().map(|(_, p)| *p).collect(),
                        })
                    })
                    .collect()
            })
            .collect();
        for ((e, ..), list) in loaded.iter().zip(segs) {
            for (seg, range) in list.into_iter().zip(&by_episode[&e.index]) {
                match seg {
                    Some(s) => out.push(s),
                    None => notes.push(format!(
                        "{} segment [{}, {}) has fewer than 4 frames and is left out",
                        e.source, range.0, range.1
                    )),
                }
            }
        }
        progress.inc(batch.len() as u64);
        crate::interrupt::check()?;
    }
    progress.finish_and_clear();
    Ok(out)
}
