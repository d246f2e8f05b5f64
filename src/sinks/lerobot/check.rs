//! `validate`'s checks of a LeRobot v3 dataset against `momo.json`: `info.json` totals, the
//! episodes table, index continuity and timestamps of the data files, tasks, statistics of
//! every feature, and the video files (`videos::check`).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use arrow_array::{Array, Float32Array, Int64Array};

use crate::dataset::tables::{int_col, read_batches};
use crate::manifest::Manifest;

/// Check the LeRobot dataset under `root` (`lerobot/`) against `m`; problems are pushed to
/// `v`, one line each.
pub fn check(m: &Manifest, root: &Path, v: &mut Vec<String>) {
    let info_path = root.join(crate::dataset::lerobot::INFO);
    let ip = info_path.display().to_string();
    let info: serde_json::Value = match std::fs::read_to_string(&info_path)
        .map_err(|e| e.to_string())
        .and_then(|s| serde_json::from_str(&s).map_err(|e| e.to_string()))
    {
        Ok(i) => i,
        Err(e) => {
            v.push(format!("{ip}: {e}"));
            return;
        }
    };
    let total_frames: usize = m.episodes.iter().map(|e| e.length).sum();
    let tasks: BTreeSet<&str> = m.episodes.iter().map(|e| e.task.as_str()).collect();
    let expect = [
        ("codebase_version", serde_json::json!("v3.0")),
        ("total_episodes", serde_json::json!(m.episodes.len())),
        ("total_frames", serde_json::json!(total_frames)),
        ("total_tasks", serde_json::json!(tasks.len())),
    ];
    for (k, want) in expect {
        if info.get(k) != Some(&want) {
            v.push(format!("{ip}: {k}: {:?}, expected {want}", info.get(k)));
        }
    }
    let fps = info.get("fps").and_then(|f| f.as_f64()).unwrap_or(0.0);
    let Some(template) = info.get("data_path").and_then(|d| d.as_str()) else {
        v.push(format!("{ip}: data_path: missing"));
        return;
    };
    // Episodes metadata → which data files to read, and each episode's global range.
    let ep_path = root.join(crate::dataset::lerobot::EPISODES);
    let Some(eps) = read_batches(&ep_path, v) else {
        return;
    };
    let Some((files, ranges)) = episode_ranges(m, &ep_path, &eps, v) else {
        return;
    };
    if ranges.len() != m.episodes.len() {
        v.push(format!(
            "{}: {} episodes, momo.json has {}",
            ep_path.display(),
            ranges.len(),
            m.episodes.len()
        ));
    }
    let Some(expect_index) = check_data(root, template, files, &ranges, fps, v) else {
        return;
    };
    if expect_index as usize != total_frames {
        v.push(format!(
            "{}: data files hold {expect_index} frames, info.json total_frames is {total_frames}",
            root.display()
        ));
    }
    super::videos::check(root, &info, &eps, v);
    check_tasks_and_stats(root, &info, tasks.len(), v);
}

/// `(chunk_index, file_index)` of the data files.
type DataFiles = BTreeSet<(i64, i64)>;
/// Episode index → its global row range `[from, to)`.
type Ranges = BTreeMap<i64, (i64, i64)>;

/// Each episode's global row range from `meta/episodes` (checked against momo.json), and the
/// data files the episodes name; `None` when a column is missing.
fn episode_ranges(
    m: &Manifest,
    ep_path: &Path,
    eps: &[arrow_array::RecordBatch],
    v: &mut Vec<String>,
) -> Option<(DataFiles, Ranges)> {
    let mut files: BTreeSet<(i64, i64)> = BTreeSet::new();
    let mut ranges: BTreeMap<i64, (i64, i64)> = BTreeMap::new();
    for b in eps {
        let cols = [
            "episode_index",
            "length",
            "data/chunk_index",
            "data/file_index",
            "dataset_from_index",
            "dataset_to_index",
        ];
        let got: Vec<Option<&Int64Array>> = cols.iter().map(|c| int_col(b, c)).collect();
        if let Some(i) = got.iter().position(Option::is_none) {
            v.push(format!(
                "{}: column {}: missing or not int64",
                ep_path.display(),
                cols[i]
            ));
            return None;
        }
        let g: Vec<&Int64Array> = got.into_iter().map(Option::unwrap).collect();
        for r in 0..b.num_rows() {
            let (ei, len, from, to) = (g[0].value(r), g[1].value(r), g[4].value(r), g[5].value(r));
            files.insert((g[2].value(r), g[3].value(r)));
            if to - from != len {
                v.push(format!("{}: episode {ei}: dataset_to_index - dataset_from_index = {} but length = {len}", ep_path.display(), to - from));
            }
            match m.episodes.get(ei as usize) {
                Some(e) if e.length as i64 == len => {}
                _ => v.push(format!(
                    "{}: episode {ei}: length {len} does not match momo.json",
                    ep_path.display()
                )),
            }
            ranges.insert(ei, (from, to));
        }
    }
    Some((files, ranges))
}

/// Read every data file in order: `index` continuous, `frame_index` and `timestamp` right
/// for the episode each row claims. Returns the number of rows, `None` at the first break.
fn check_data(
    root: &Path,
    template: &str,
    files: DataFiles,
    ranges: &Ranges,
    fps: f64,
    v: &mut Vec<String>,
) -> Option<i64> {
    let mut expect_index = 0i64;
    for (chunk, file) in files {
        let rel = template
            .replace("{chunk_index:03d}", &format!("{chunk:03}"))
            .replace("{file_index:03d}", &format!("{file:03}"));
        let path = root.join(&rel);
        let Some(batches) = read_batches(&path, v) else {
            continue;
        };
        let dp = path.display().to_string();
        for b in &batches {
            let (Some(idx), Some(ep), Some(fr)) = (
                int_col(b, "index"),
                int_col(b, "episode_index"),
                int_col(b, "frame_index"),
            ) else {
                v.push(format!(
                    "{dp}: index / episode_index / frame_index: missing or not int64"
                ));
                break;
            };
            let ts = b
                .column_by_name("timestamp")
                .and_then(|c| c.as_any().downcast_ref::<Float32Array>());
            for r in 0..b.num_rows() {
                if idx.value(r) != expect_index {
                    v.push(format!(
                        "{dp}: row {r}: index {} breaks continuity (expected {expect_index})",
                        idx.value(r)
                    ));
                    return None;
                }
                let e = ep.value(r);
                match ranges.get(&e) {
                    Some((from, to)) if expect_index >= *from && expect_index < *to => {
                        if fr.value(r) != expect_index - from {
                            v.push(format!(
                                "{dp}: index {expect_index}: frame_index {} should be {}",
                                fr.value(r),
                                expect_index - from
                            ));
                            return None;
                        }
                        if let Some(ts) = ts {
                            let want = fr.value(r) as f64 / fps;
                            if (ts.value(r) as f64 - want).abs() > 1e-4 {
                                v.push(format!("{dp}: index {expect_index}: timestamp {} is not frame_index/fps = {want}", ts.value(r)));
                                return None;
                            }
                        }
                    }
                    _ => {
                        v.push(format!("{dp}: index {expect_index}: episode_index {e} outside that episode's range"));
                        return None;
                    }
                }
                expect_index += 1;
            }
            if ep.null_count() > 0 {
                v.push(format!("{dp}: episode_index has nulls"));
            }
        }
    }
    Some(expect_index)
}

/// `meta/tasks.parquet` has momo.json's task count, and `meta/stats.json` covers every feature.
fn check_tasks_and_stats(
    root: &Path,
    info: &serde_json::Value,
    n_tasks: usize,
    v: &mut Vec<String>,
) {
    let tp = root.join(crate::dataset::lerobot::TASKS);
    if let Some(tb) = read_batches(&tp, v) {
        let n: usize = tb.iter().map(|b| b.num_rows()).sum();
        if n != n_tasks {
            v.push(format!(
                "{}: {n} tasks, momo.json has {}",
                tp.display(),
                n_tasks
            ));
        }
    }
    let sp = root.join(crate::dataset::lerobot::STATS);
    match std::fs::read_to_string(&sp)
        .ok()
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
    {
        Some(s) => {
            for feat in info
                .get("features")
                .and_then(|f| f.as_object())
                .map(|o| o.keys().cloned().collect::<Vec<_>>())
                .unwrap_or_default()
            {
                if s.get(&feat).is_none() {
                    v.push(format!("{}: {feat}: no statistics", sp.display()));
                }
            }
        }
        None => v.push(format!("{}: missing or not JSON", sp.display())),
    }
}
