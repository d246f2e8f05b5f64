//! `momo-data inspect`: a summary of an ALOHA episode, a Robomimic file or a dataset directory
//! (counts, lengths, keys and shapes, filter keys, coverage), as text or `--json`.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;
use serde_json::{Value, json};

use crate::error::{Error, Result};
use crate::manifest::Coverage;
use crate::sources::aloha_hdf5;

/// Length statistics over episodes.
#[derive(Debug, Clone, Serialize)]
pub struct Lengths {
    pub mean: f64,
    pub std: f64,
    pub min: usize,
    pub max: usize,
}

impl Lengths {
    pub fn of(v: &[usize]) -> Option<Lengths> {
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<usize>() as f64 / n;
        let var = v.iter().map(|x| (*x as f64 - mean).powi(2)).sum::<f64>() / n;
        Some(Lengths {
            mean,
            std: var.sqrt(),
            min: *v.iter().min().expect("non-empty"),
            max: *v.iter().max().expect("non-empty"),
        })
    }
}

/// Inspect `path`; returns a JSON summary (printed as text unless `--json`).
pub fn run(path: &Path) -> Result<Value> {
    if path.is_dir() {
        if crate::dataset::Dataset::is_dataset(path) {
            return dataset(path);
        }
        if path.join("status.json").is_file() && path.join("manifest.json").is_file() {
            return training_run(path);
        }
        return Err(Error::input(
            path,
            "directory",
            "neither a dataset directory (momo.json) nor a training run (status.json, manifest.json)",
        ));
    }
    use crate::sources::Source;
    if !hdf5_pure::is_hdf5(path).map_err(|e| Error::io(path, e))? {
        // Not HDF5: a recording of another format, by the registry.
        return match crate::sources::source_for(path) {
            Ok(src) => src.inspect(path),
            Err(_) => Err(Error::input(
                path,
                "file",
                "not an HDF5 file or dataset directory",
            )),
        };
    }
    // HDF5 is both a recording format (ALOHA) and an output (Robomimic): told apart by content.
    let f = crate::fsutil::open_hdf5_streaming(path)
        .map_err(|e| Error::input(path, "file", format!("cannot be read as HDF5: {e}")))?;
    if f.group("data").is_ok() {
        return robomimic(path, &f);
    }
    if f.dataset("observations/qpos").is_ok() {
        return aloha_hdf5::AlohaHdf5.inspect(path);
    }
    Err(Error::input(
        path,
        "file",
        "neither an ALOHA episode (/observations/qpos) nor a Robomimic file (/data)",
    ))
}

/// A `train` run directory: trainer, dataset, state, artifacts, event counts, last metrics.
fn training_run(path: &Path) -> Result<Value> {
    use crate::trainer::{Event, RunManifest, RunStatus};
    let st = RunStatus::read(path)?;
    let mpath = path.join("manifest.json");
    let text = std::fs::read_to_string(&mpath).map_err(|e| Error::io(&mpath, e))?;
    let m: RunManifest = serde_json::from_str(&text)
        .map_err(|e| Error::input(&mpath, "json", crate::error::Invalid::from_error(e)))?;
    let mut counts = std::collections::BTreeMap::<&str, usize>::new();
    let mut last_progress = Value::Null;
    let epath = path.join("events.jsonl");
    if let Ok(events) = std::fs::read_to_string(&epath) {
        for (i, line) in events.lines().enumerate() {
            let ev: Event = serde_json::from_str(line).map_err(|e| {
                Error::input(
                    &epath,
                    format!("line {}", i + 1),
                    crate::error::Invalid::from_error(e),
                )
            })?;
            let kind = match &ev {
                Event::Progress { .. } => "progress",
                Event::Log { .. } => "log",
                Event::Artifact { .. } => "artifact",
            };
            *counts.entry(kind).or_default() += 1;
            if matches!(ev, Event::Progress { .. }) {
                last_progress = serde_json::to_value(&ev).expect("json");
            }
        }
    }
    Ok(json!({
        "kind": "training_run",
        "path": path,
        "trainer": m.trainer.name,
        "state": if st.died().is_some() { json!("died") } else { json!(st.state) },
        "cause": st.died().or(st.cause),
        "exit_code": st.exit_code,
        "dataset": m.dataset.dir,
        "encode": m.encode.map(|e| e.dir),
        "seed": m.seed,
        "params": m.params,
        "artifacts": st.artifacts,
        "events": counts,
        "last_progress": last_progress,
    }))
}

fn dataset(path: &Path) -> Result<Value> {
    let ds = crate::dataset::Dataset::at(path);
    let m = ds.read_manifest()?;
    // What will bite a robomimic trainer, as `validate` words it.
    let mut warnings = Vec::new();
    if m.formats.iter().any(|f| f == "robomimic") {
        let demos = crate::dataset::Demos::open(&ds.robomimic())?;
        let mut range = crate::sinks::robomimic::check::ActionRange::default();
        for e in &m.episodes {
            range.add(&demos.read_actions(e)?.0);
        }
        warnings.extend(range.warning(&ds.robomimic()));
    }
    let lengths: Vec<usize> = m.episodes.iter().map(|e| e.length).collect();
    let mut splits: BTreeMap<&str, usize> = BTreeMap::new();
    for e in &m.episodes {
        *splits.entry(e.split.as_str()).or_default() += 1;
    }
    Ok(json!({
        "kind": "dataset",
        "path": path,
        "episodes": m.episodes.len(),
        "frames": lengths.iter().sum::<usize>(),
        "length": Lengths::of(&lengths),
        "fps": m.fps,
        "embodiment": m.embodiment,
        "joint_names": m.joint_names,
        "keys": m.keys,
        "cameras": m.cameras,
        "formats": m.formats,
        "splits": splits,
        "coverage": m.coverage,
        "warnings": warnings,
    }))
}

fn robomimic(path: &Path, f: &hdf5_pure::File) -> Result<Value> {
    let data = f
        .group("data")
        .map_err(|e| Error::input(path, "/data", crate::error::Invalid::from_error(e)))?;
    // Resolve every demo group in one pass (name lookups scan the whole link list).
    let groups = crate::dataset::robomimic::demo_groups(path, &data)
        .map_err(|(field, why)| Error::input(path, field, why))?;
    let mut demos: Vec<String> = groups.keys().cloned().collect();
    demos.sort_by_key(|d| {
        d.strip_prefix("demo_")
            .and_then(|n| n.parse::<u64>().ok())
            .unwrap_or(u64::MAX)
    });
    let mut lengths = Vec::new();
    let mut cells = Vec::new();
    for d in &demos {
        let attrs = groups[d].attrs().map_err(|e| {
            Error::input(
                path,
                format!("/data/{d}"),
                crate::error::Invalid::from_error(e),
            )
        })?;
        lengths.push(
            attrs
                .get("num_samples")
                .and_then(|a| a.as_i64())
                .unwrap_or(0) as usize,
        );
        if let Some(task) = attrs.get("task").and_then(|a| a.as_str()) {
            let mode = attrs
                .get("mode")
                .and_then(|a| a.as_str())
                .and_then(crate::episode::Mode::parse);
            cells.push((task.to_string(), mode));
        }
    }
    let mut keys = BTreeMap::new();
    if let Some(d) = demos.first() {
        let g = format!("data/{d}");
        let mut names = f.group(&g).and_then(|g| g.datasets()).unwrap_or_default();
        for sub in ["obs", "next_obs"] {
            for k in f
                .group(&format!("{g}/{sub}"))
                .and_then(|g| g.datasets())
                .unwrap_or_default()
            {
                names.push(format!("{sub}/{k}"));
            }
        }
        for k in names {
            if let Ok(ds) = f.dataset(&format!("{g}/{k}")) {
                keys.insert(k, json!({"shape": ds.shape().unwrap_or_default(), "dtype": format!("{:?}", ds.dtype().ok())}));
            }
        }
    }
    let mut filter_keys = BTreeMap::new();
    for k in f
        .group("mask")
        .and_then(|g| g.datasets())
        .unwrap_or_default()
    {
        let n = f
            .dataset(&format!("mask/{k}"))
            .and_then(|d| d.read_string())
            .map(|v| v.len())
            .unwrap_or(0);
        filter_keys.insert(k, n);
    }
    let dattrs = data.attrs().unwrap_or_default();
    let env_args = dattrs
        .get("env_args")
        .and_then(|a| a.as_str())
        .and_then(|s| serde_json::from_str::<Value>(s).ok());
    Ok(json!({
        "kind": "robomimic",
        "path": path,
        "demos": demos.len(),
        "total": dattrs.get("total").and_then(|a| a.as_i64()),
        "length": Lengths::of(&lengths),
        "keys": keys,
        "filter_keys": filter_keys,
        "env_args": env_args,
        "coverage": (!cells.is_empty()).then(|| Coverage::compute(cells.iter().map(|(t, m)| (t.as_str(), *m)))),
    }))
}
