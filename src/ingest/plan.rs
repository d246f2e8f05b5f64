//! Ingest's planning, shared by one-machine `ingest` and `momo-data plan`: discover the
//! recordings, resolve every annotation (all problems at once), order and name the episodes,
//! draw the validation split, list the tasks, and fix the dataset's shape from the first
//! episode. `momo-data plan` adds episode lengths and contiguous shard ranges and writes it all
//! to `PLAN.json` (schema `schemas/plan.schema.json`), so that every shard numbers its
//! episodes, frames and tasks exactly as the one-machine run does.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::{MIN_PART_S, Settings};
use crate::annotations::{self, CsvAnnotations};
use crate::episode::{ARM_JOINTS, Annotation, Episode, Mode, Split};
use crate::error::{Error, IoContext, Result};
use crate::manifest::Layout;
use crate::rng::Rng;
use crate::sinks::lerobot::Images;
use crate::sinks::video;
use crate::sources::aloha_hdf5::{self, ArmSelect};
use crate::sources::{self, SourceOptions};

/// One episode to be, before reading: where it comes from and what it will be called.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Planned {
    /// The recording (absolute in a plan file).
    pub path: PathBuf,
    /// The name the dataset records (`source` in momo.json).
    pub source: String,
    /// What the annotations say (`split` is the CSV's explicit split, if any).
    pub annotation: Annotation,
    /// The split drawn for it.
    pub split: Split,
    /// The stamp range `[start, end]` (ns) of an MCAP recording split at its gaps.
    pub window: Option<(i64, i64)>,
    /// Size of the recording file (bytes); shards balance on it, and a shard refuses a
    /// recording whose size changed since planning.
    pub bytes: u64,
    /// Frames the episode will have (a plan file always knows; one-machine ingest does not ask).
    pub frames: Option<usize>,
}

/// What the first episode fixes for the whole dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Shape {
    /// Joints, streams and cameras every episode must share.
    pub layout: Layout,
    /// Joint count of the recordings before arm selection (14 bimanual, 7 one arm).
    pub dof_in: usize,
    /// The arms kept (`left`, `right` or `single`).
    pub arms: Vec<String>,
}

impl Shape {
    /// LeRobot's `robot_type`.
    pub fn robot_type(&self) -> &'static str {
        if self.dof_in == 14 {
            "aloha"
        } else {
            "aloha_solo"
        }
    }
}

/// How sources read, from the settings.
pub fn source_options(s: &Settings) -> SourceOptions {
    SourceOptions {
        read: aloha_hdf5::ReadOptions {
            arm: s.arm,
            cameras: s.cameras.clone(),
            image_size: s.image_size,
            frames_per_read: 32,
        },
        mcap: sources::mcap::McapOptions {
            fps: s.fps,
            max_gap: s.max_gap,
            topics: s.topics.iter().cloned().collect(),
            cameras: s.cameras.clone(),
            resize_to: s.image_size,
            window: None,
            stamps_only: false,
        },
    }
}

/// Discover, annotate, order, name and split the episodes of `inputs`. Every recording that
/// cannot be read and every missing annotation is reported at once.
pub fn plan_episodes(
    inputs: &[PathBuf],
    s: &Settings,
    notes: &mut Vec<String>,
) -> Result<Vec<Planned>> {
    let files = sources::discover(inputs)?;
    let csv = s
        .annotations
        .as_deref()
        .map(CsvAnnotations::read)
        .transpose()?;
    let sopts = source_options(s);
    let mut planned = Vec::new();
    // Files that cannot be read, apart from those that read but have no usable annotation:
    // each kind is named as what it is.
    let mut problems = Vec::new();
    let mut unreadable = Vec::new();
    for file in files {
        let canon = file.path.canonicalize().at(&file.path)?;
        let row = csv.as_ref().and_then(|c| c.rows.get(&canon));
        let dir = annotations::from_directory(&canon);
        let source_fmt = sources::source_for(&file.path)?;
        let meta = match source_fmt.self_annotation(&file.path) {
            Ok(m) => m,
            Err(e) => {
                unreadable.push(e.to_string());
                continue;
            }
        };
        let annotation = match annotations::resolve_with_metadata(row, dir, meta.as_ref()) {
            Ok(a) => a,
            Err(why) => {
                problems.push(match (row, &csv) {
                    // Name the CSV row the annotation came from, so both sides are named.
                    (Some(r), Some(c)) => format!(
                        "{}: {why} (annotations: {} line {})",
                        file.path.display(),
                        c.path.display(),
                        r.line
                    ),
                    _ => format!("{}: {why}", file.path.display()),
                });
                continue;
            }
        };
        let source = match row {
            Some(r) => r.episode.trim_start_matches("./").replace('\\', "/"),
            None => file.name.clone(),
        };
        let windows = match windows(
            &file.path,
            source_fmt,
            &sopts,
            s,
            &annotation,
            &source,
            notes,
        ) {
            Ok(w) => w,
            Err(Skip::Unreadable(e)) => {
                unreadable.push(e);
                continue;
            }
            Err(Skip::Problem(e)) => {
                problems.push(e);
                continue;
            }
        };
        let bytes = std::fs::metadata(&file.path).at(&file.path)?.len();
        let parts = windows.len();
        for (k, window) in windows.into_iter().enumerate() {
            planned.push(Planned {
                path: file.path.clone(),
                source: if parts > 1 {
                    format!("{source}#{k}")
                } else {
                    source.clone()
                },
                split: annotation.split.unwrap_or(Split::Train),
                annotation: annotation.clone(),
                window,
                // a recording split into parts: each part is charged its share
                bytes: bytes / parts as u64,
                frames: None,
            });
        }
    }
    refuse(unreadable, problems)?;
    planned.sort_by(|a, b| a.source.cmp(&b.source));
    for w in planned.windows(2) {
        if w[0].source == w[1].source {
            return Err(Error::Usage(format!(
                "two inputs are both named {:?} in the dataset",
                w[0].source
            )));
        }
    }
    assign_splits(&mut planned, s.valid_fraction, s.seed);
    if !planned.is_empty() && planned.iter().all(|p| p.split != Split::Valid) {
        notes.push(no_valid_note(s.valid_fraction));
    }
    Ok(planned)
}

/// Every recording that could not be read and every episode without a usable annotation, as
/// one error naming each (the unreadable first), or nothing.
fn refuse(mut unreadable: Vec<String>, problems: Vec<String>) -> Result<()> {
    if problems.is_empty() && unreadable.is_empty() {
        return Ok(());
    }
    let summary = match (unreadable.len(), problems.len()) {
        (0, n) => format!("{n} episode(s) without a usable annotation"),
        (u, 0) => format!("{u} recording(s) could not be read"),
        (u, n) => format!(
            "{u} recording(s) could not be read and {n} episode(s) have no usable annotation"
        ),
    };
    unreadable.extend(problems);
    Err(Error::Many {
        summary,
        list: unreadable,
    })
}

/// The note of a plan without a validation episode.
fn no_valid_note(valid_fraction: f64) -> String {
    format!(
        "no validation episode: robomimic's filter_by_attribute=\"valid\" and validate=True need \
         one (give --valid-fraction > 0 with at least 2 episodes in some task × mode cell, \
         or a split column in the annotations CSV); --valid-fraction is {valid_fraction}"
    )
}

/// Why a recording is left out of the plan: it cannot be read, or it reads but cannot be an
/// episode as asked.
enum Skip {
    Unreadable(String),
    Problem(String),
}

/// The windows a recording is ingested as: the whole (`[None]`), or with `--split-at-gaps`
/// each part between its gaps that is long enough (the parts left out are noted).
fn windows(
    path: &Path,
    source_fmt: &dyn sources::Source,
    sopts: &SourceOptions,
    s: &Settings,
    annotation: &Annotation,
    source: &str,
    notes: &mut Vec<String>,
) -> std::result::Result<Vec<Option<(i64, i64)>>, Skip> {
    let mut windows = vec![None];
    let split = if s.split_at_gaps {
        source_fmt.split_parts(path, sopts, MIN_PART_S)
    } else {
        Ok(None)
    };
    if let Some(split) = split.transpose() {
        let (keep, short) = match split {
            Ok(p) => p,
            Err(e) => return Err(Skip::Unreadable(e.to_string())),
        };
        for (a, b) in &short {
            notes.push(format!(
                "{source}: left out {:.2} s between gaps (parts shorter than {MIN_PART_S} s are dropped)",
                (b - a) as f64 * 1e-9
            ));
        }
        if keep.is_empty() {
            return Err(Skip::Problem(format!(
                "{}: no part of at least {MIN_PART_S} s between its gaps",
                path.display()
            )));
        }
        if keep.len() > 1 {
            if annotation.segment.is_some() {
                return Err(Skip::Problem(format!(
                    "{}: segment_start/segment_end cannot apply to a recording that --split-at-gaps splits into {} episodes",
                    path.display(),
                    keep.len()
                )));
            }
            windows = keep.into_iter().map(Some).collect();
        }
    }
    Ok(windows)
}

/// Deterministic validation split, stratified by task × mode; explicit CSV splits are kept.
fn assign_splits(planned: &mut [Planned], fraction: f64, seed: u64) {
    let mut strata: BTreeMap<(String, Option<Mode>), Vec<usize>> = BTreeMap::new();
    for (i, p) in planned.iter().enumerate() {
        if p.annotation.split.is_none() {
            strata
                .entry((p.annotation.task.clone(), p.annotation.mode))
                .or_default()
                .push(i);
        }
    }
    for ((task, mode), mut idx) in strata {
        let label = format!(
            "split/{task}/{}",
            mode.map(|m| m.as_str()).unwrap_or("none")
        );
        Rng::derive(seed, &label).shuffle(&mut idx);
        // Never the whole cell: a task–mode pair with one demo must stay in training coverage.
        // But with any fraction asked for, a cell of two or more gets at least one: rounding
        // n × 0.1 to zero for every cell of < 5 episodes left robomimic without a validation
        // set (`filter_by_attribute="valid"` → KeyError, `validate=True` → 0 samples).
        let wanted = (idx.len() as f64 * fraction).round() as usize;
        let wanted = if fraction > 0.0 {
            wanted.max(1)
        } else {
            wanted
        };
        let n_valid = wanted.min(idx.len().saturating_sub(1));
        for (k, i) in idx.into_iter().enumerate() {
            planned[i].split = if k < n_valid {
                Split::Valid
            } else {
                Split::Train
            };
        }
    }
}

/// The sorted task list: a task's LeRobot `task_index` is its position.
pub fn tasks_of(planned: &[Planned]) -> Vec<String> {
    let mut tasks: Vec<String> = planned.iter().map(|p| p.annotation.task.clone()).collect();
    tasks.sort();
    tasks.dedup();
    tasks
}

fn joint_names(dof: usize, arm: ArmSelect) -> (Vec<String>, Vec<String>) {
    let side = |s: &str| {
        ARM_JOINTS
            .iter()
            .map(|j| format!("{s}_{j}"))
            .collect::<Vec<_>>()
    };
    match (dof, arm) {
        (14, ArmSelect::Both) => {
            let mut v = side("left");
            v.extend(side("right"));
            (v, vec!["left".into(), "right".into()])
        }
        (14, ArmSelect::Left) => (side("left"), vec!["left".into()]),
        (14, ArmSelect::Right) => (side("right"), vec!["right".into()]),
        _ => (
            ARM_JOINTS.iter().map(|s| s.to_string()).collect(),
            vec!["single".into()],
        ),
    }
}

/// The shape the first episode `first_ep` (read from `first`) fixes.
pub fn shape_of(first: &Planned, first_ep: &Episode, s: &Settings) -> Result<Shape> {
    let dof_in = match &first_ep.recording {
        // MCAP: arms come from topics; an explicit --arm names the side even for one arm
        Some(_) if first_ep.qpos.cols == 14 || s.arm != ArmSelect::Both => 14,
        Some(_) => 7,
        None => aloha_hdf5::info(&first.path)?.dof,
    };
    let (joint_names, arms) = joint_names(dof_in, s.arm);
    if s.lerobot_images == Images::Video && s.formats.contains(&super::Format::Lerobot) {
        for c in &first_ep.cameras {
            if let Some(why) = video::unsupported_size(c.height, c.width) {
                return Err(Error::input(&first.path, format!("camera {}", c.name), why));
            }
        }
    }
    Ok(Shape {
        layout: Layout::of(first_ep, s.fps, joint_names),
        dof_in,
        arms,
    })
}

/// Read planned episode `p` as the dataset will hold it.
pub fn read_one(p: &Planned, sopts: &SourceOptions) -> Result<Episode> {
    let mut a = p.annotation.clone();
    a.split = Some(p.split);
    let ep = sources::source_for(&p.path)?.read(&p.path, p.window, sopts, p.source.clone(), a)?;
    if let Some((_, end)) = ep.annotation.segment
        && end > ep.len()
    {
        return Err(Error::input(
            &p.path,
            "segment_end",
            format!(
                "segment ends at frame {end}, past the episode's {} frames",
                ep.len()
            ),
        ));
    }
    Ok(ep)
}

/// The error of `ingest` when the inputs hold no episode.
pub fn no_episodes(inputs: &[PathBuf]) -> Error {
    // What the inputs hold, not how the command was typed: exit 1.
    Error::input(
        inputs
            .first()
            .map(PathBuf::as_path)
            .unwrap_or(Path::new(".")),
        "inputs",
        "no episodes to ingest (no ALOHA .hdf5 or ROS 2 .mcap recording found)",
    )
}

/// Contiguous ranges `[from, to)` of `bytes.len()` episodes, `n` of them, balanced on bytes:
/// shard k ends at the first episode where the running total reaches k/n of all bytes. With
/// more shards than episodes some ranges are empty.
pub fn balance(bytes: &[u64], n: usize) -> Vec<(usize, usize)> {
    // every episode weighs at least one byte, so empty files still spread over the shards
    let mut prefix = Vec::with_capacity(bytes.len() + 1);
    prefix.push(0u128);
    for &b in bytes {
        prefix.push(prefix.last().expect("non-empty") + b.max(1) as u128);
    }
    let total = (*prefix.last().expect("non-empty")).max(1);
    let mut bounds = vec![0usize];
    for k in 1..n {
        // the first boundary i with prefix[i] * n >= k * total, never before the last one
        let want = k as u128 * total;
        let i = prefix.partition_point(|&p| p * (n as u128) < want);
        let last = *bounds.last().expect("non-empty");
        bounds.push(i.clamp(last, bytes.len()));
    }
    bounds.push(bytes.len());
    bounds.windows(2).map(|w| (w[0], w[1])).collect()
}

/// Fill in `frames` of every planned episode (in parallel): ALOHA from its shapes, MCAP from
/// a stamps-only pass over the recording.
pub fn count_frames(planned: &mut [Planned], s: &Settings) -> Result<()> {
    let sopts = source_options(s);
    let counts: Vec<Result<usize>> = planned
        .par_iter()
        .map(|p| sources::source_for(&p.path)?.frames(&p.path, p.window, &sopts))
        .collect();
    for (p, c) in planned.iter_mut().zip(counts) {
        p.frames = Some(c?);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_are_contiguous_balanced_and_cover_everything() {
        let bytes = [10, 10, 10, 10, 10, 10];
        assert_eq!(balance(&bytes, 3), vec![(0, 2), (2, 4), (4, 6)]);
        assert_eq!(balance(&bytes, 1), vec![(0, 6)]);
        // one big episode takes a shard of its own
        assert_eq!(balance(&[100, 1, 1, 1], 2), vec![(0, 1), (1, 4)]);
        // more shards than episodes: empty ranges, still covering all, in order
        let r = balance(&[5, 5], 5);
        assert_eq!(r.len(), 5);
        assert_eq!(r.first().unwrap().0, 0);
        assert_eq!(r.last().unwrap().1, 2);
        for w in r.windows(2) {
            assert_eq!(w[0].1, w[1].0);
        }
        assert_eq!(r.iter().filter(|(a, b)| b > a).count(), 2);
        assert_eq!(balance(&[], 3), vec![(0, 0), (0, 0), (0, 0)]);
    }
}
