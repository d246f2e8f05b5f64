//! `momo-data validate`: checks a dataset directory against its contracts (the `momo.json`
//! schema, Robomimic and LeRobot cross-checks) and lists every violation, not just the first.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::{Array, Float32Array, Int64Array, RecordBatch};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde::Serialize;

use crate::error::Result;
use crate::manifest::{Coverage, Manifest, SCHEMA_VERSION};

/// The outcome of `validate`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub dataset: PathBuf,
    pub checked: Vec<String>,
    pub violations: Vec<String>,
    /// What is valid but will bite a trainer (e.g. actions outside robomimic's [-1, 1]).
    pub warnings: Vec<String>,
}

impl Report {
    pub fn ok(&self) -> bool {
        self.violations.is_empty()
    }
}

/// Validate `dataset`.
pub fn run(dataset: &Path) -> Result<Report> {
    let mut r = Report {
        dataset: dataset.to_path_buf(),
        checked: vec![],
        violations: vec![],
        warnings: vec![],
    };
    let ds = crate::dataset::Dataset::at(dataset);
    let mpath = ds.manifest_path();
    let manifest = match Manifest::read(&mpath) {
        Ok(m) => m,
        Err(e) => {
            r.violations.push(e.to_string());
            return Ok(r);
        }
    };
    r.checked.push(crate::dataset::MANIFEST.into());
    check_manifest(&manifest, &mpath, &mut r.violations);
    if manifest.formats.iter().any(|f| f == "robomimic") {
        r.checked.push(crate::dataset::ROBOMIMIC.into());
        let range = check_robomimic(&manifest, &ds.robomimic(), &mut r.violations);
        if let Some(w) = range.warning(&ds.robomimic()) {
            r.warnings.push(w);
        }
    }
    if manifest.formats.iter().any(|f| f == "lerobot") {
        r.checked.push(format!("{}/", crate::dataset::LEROBOT));
        check_lerobot(&manifest, &ds.lerobot(), &mut r.violations);
    }
    if ds.chunks().is_file() {
        r.checked.push(format!("{}/", crate::dataset::FEATURES));
        check_features(&manifest, &ds, &mut r.violations);
    }
    Ok(r)
}

fn check_manifest(m: &Manifest, path: &Path, v: &mut Vec<String>) {
    let p = path.display();
    if m.schema_version != SCHEMA_VERSION {
        v.push(format!(
            "{p}: schema_version: {} is not the supported {SCHEMA_VERSION}",
            m.schema_version
        ));
    }
    if m.embodiment.dof != m.joint_names.len() {
        v.push(format!(
            "{p}: embodiment.dof: {} but {} joint_names",
            m.embodiment.dof,
            m.joint_names.len()
        ));
    }
    for (i, e) in m.episodes.iter().enumerate() {
        if e.index != i {
            v.push(format!(
                "{p}: episodes[{i}].index: {} (episodes must be numbered 0..n in order)",
                e.index
            ));
        }
        if e.demo_key != format!("demo_{}", e.index) {
            v.push(format!(
                "{p}: episodes[{i}].demo_key: {:?} is not demo_{}",
                e.demo_key, e.index
            ));
        }
        if !(0.0..=1.0).contains(&e.mode_scaler) {
            v.push(format!(
                "{p}: episodes[{i}].mode_scaler: {} is outside [0, 1]",
                e.mode_scaler
            ));
        }
    }
    let cov = Coverage::compute(m.episodes.iter().map(|e| (e.task.as_str(), e.mode)));
    if cov != m.coverage {
        v.push(format!(
            "{p}: coverage: does not match the episodes' tasks and modes"
        ));
    }
}

/// How many action entries leave [-1, 1], of how many, and the largest magnitude.
#[derive(Debug, Default)]
struct ActionRange {
    outside: usize,
    total: usize,
    max_abs: f32,
}

impl ActionRange {
    fn add(&mut self, x: &[f32]) {
        self.total += x.len();
        for a in x.iter().map(|v| v.abs()) {
            if a > 1.0 {
                self.outside += 1;
            }
            self.max_abs = self.max_abs.max(a);
        }
    }

    fn warning(&self, path: &Path) -> Option<String> {
        (self.outside > 0).then(|| {
            format!(
                "{}: /data/*/actions: {} of {} entries ({:.1} %) are outside [-1, 1] (largest |a| {:.2}); \
                 robomimic's BC and BC-RNN squash their output with tanh and cannot produce them — \
                 rescale the actions for those policies",
                path.display(),
                self.outside,
                self.total,
                100.0 * self.outside as f64 / self.total.max(1) as f64,
                self.max_abs
            )
        })
    }
}

fn check_robomimic(m: &Manifest, path: &Path, v: &mut Vec<String>) -> ActionRange {
    let mut range = ActionRange::default();
    let p = path.display().to_string();
    let f = match crate::fsutil::open_hdf5_streaming(path) {
        Ok(f) => f,
        Err(e) => {
            v.push(format!("{p}: cannot be opened: {e}"));
            return range;
        }
    };
    let data = match f.group("data") {
        Ok(g) => g,
        Err(e) if e.to_string().contains("not found") => {
            v.push(format!("{p}: /data: missing group"));
            return range;
        }
        // A damaged or truncated file is not one without demos.
        Err(e) => {
            v.push(format!(
                "{p}: /data: unreadable (damaged or truncated file?): {e}"
            ));
            return range;
        }
    };
    // Resolve every demo group in one pass (name lookups scan the whole link list).
    let groups: BTreeMap<String, hdf5_pure::Group> = match data.iter_groups() {
        Ok(it) => it.collect(),
        Err(e) => {
            v.push(format!("{p}: /data: unreadable: {e}"));
            return range;
        }
    };
    let demos: BTreeSet<String> = groups.keys().cloned().collect();
    for d in &demos {
        if d.strip_prefix("demo_")
            .and_then(|n| n.parse::<u64>().ok())
            .is_none()
        {
            v.push(format!(
                "{p}: /data/{d}: group name is not demo_<int> (robomimic sorts by int(name[5:]))"
            ));
        }
    }
    let mut total = 0i64;
    for e in &m.episodes {
        let key = &e.demo_key;
        if !demos.contains(key) {
            v.push(format!("{p}: /data/{key}: missing (listed in momo.json)"));
            continue;
        }
        let g = &groups[key];
        let attrs = g.attrs().unwrap_or_default();
        match attrs.get("num_samples").and_then(|a| a.as_i64()) {
            Some(n) if n as usize == e.length => total += n,
            Some(n) => v.push(format!(
                "{p}: /data/{key}.attrs[num_samples]: {n} but momo.json length is {}",
                e.length
            )),
            None => v.push(format!("{p}: /data/{key}.attrs[num_samples]: missing")),
        }
        for (attr, want) in [
            ("task", Some(e.task.clone())),
            (
                "mode",
                Some(e.mode.map(|m| m.as_str().to_string()).unwrap_or_default()),
            ),
        ] {
            let got = attrs.get(attr).and_then(|a| a.as_str().map(str::to_string));
            if got != want {
                v.push(format!(
                    "{p}: /data/{key}.attrs[{attr}]: {got:?}, momo.json says {want:?}"
                ));
            }
        }
        if attrs.get("mode_scaler").and_then(|a| a.as_f64()) != Some(e.mode_scaler) {
            v.push(format!(
                "{p}: /data/{key}.attrs[mode_scaler]: does not match momo.json {}",
                e.mode_scaler
            ));
        }
        let mut keys: Vec<(String, Vec<usize>)> = m
            .keys
            .iter()
            .map(|k| (k.name.clone(), k.shape.clone()))
            .collect();
        keys.push(("rewards".into(), vec![]));
        keys.push(("dones".into(), vec![]));
        for (k, shape) in keys {
            let field = format!("/data/{key}/{k}");
            match g.dataset(&k).and_then(|d| d.shape().map(|s| (d, s))) {
                Ok((d, s)) => {
                    let s: Vec<usize> = s.iter().map(|x| *x as usize).collect();
                    if s.first() != Some(&e.length) || s[1..] != shape[..] {
                        v.push(format!(
                            "{p}: {field}: shape {s:?}, expected [{}{}]",
                            e.length,
                            shape.iter().map(|x| format!(", {x}")).collect::<String>()
                        ));
                    } else if s.len() == 2
                        && matches!(d.dtype(), Ok(hdf5_pure::DType::F32 | hdf5_pure::DType::F64))
                    {
                        // Joint streams: a NaN or ±inf would pass silently into training.
                        match d.read_f32() {
                            Ok(x) => {
                                if let Some(why) = crate::episode::non_finite(&x, s[1]) {
                                    v.push(format!("{p}: {field}: {why}"));
                                } else if k == "actions" {
                                    range.add(&x);
                                }
                            }
                            Err(err) => v.push(format!("{p}: {field}: unreadable: {err}")),
                        }
                    }
                }
                Err(_) => v.push(format!("{p}: {field}: missing dataset")),
            }
        }
    }
    let extra: Vec<&String> = demos
        .iter()
        .filter(|d| !m.episodes.iter().any(|e| &e.demo_key == *d))
        .collect();
    if !extra.is_empty() {
        v.push(format!("{p}: /data: groups not in momo.json: {extra:?}"));
    }
    let dattrs = data.attrs().unwrap_or_default();
    match dattrs.get("total").and_then(|a| a.as_i64()) {
        Some(t) if t == total => {}
        Some(t) => v.push(format!(
            "{p}: /data.attrs[total]: {t} but the demos' num_samples sum to {total}"
        )),
        None => v.push(format!("{p}: /data.attrs[total]: missing")),
    }
    match dattrs
        .get("env_args")
        .and_then(|a| a.as_str().map(str::to_string))
    {
        Some(s) => {
            if serde_json::from_str::<serde_json::Value>(&s)
                .map(|j| j.get("env_name").is_some() && j.get("type").is_some())
                .unwrap_or(false)
            {
            } else {
                v.push(format!(
                    "{p}: /data.attrs[env_args]: not JSON with env_name and type"
                ));
            }
        }
        None => v.push(format!("{p}: /data.attrs[env_args]: missing")),
    }
    // Filter keys: the expected names exist and every entry names a demo.
    let masks: BTreeSet<String> = f
        .group("mask")
        .and_then(|g| g.datasets())
        .unwrap_or_default()
        .into_iter()
        .collect();
    let mut expected: BTreeSet<String> = ["train", "valid"].iter().map(|s| s.to_string()).collect();
    for e in &m.episodes {
        expected.insert(format!("task_{}", e.task));
        if let Some(md) = e.mode {
            expected.insert(md.dir_name().into());
            expected.insert(format!("{}_{}", e.task, md.dir_name()));
        }
    }
    for name in expected.difference(&masks) {
        v.push(format!("{p}: /mask/{name}: missing filter key"));
    }
    let mut split_of: BTreeMap<&str, &str> = BTreeMap::new();
    for e in &m.episodes {
        split_of.insert(&e.demo_key, e.split.as_str());
    }
    for name in &masks {
        let field = format!("/mask/{name}");
        match f.dataset(&field[1..]).and_then(|d| d.read_string()) {
            Ok(entries) => {
                for ent in entries {
                    if !demos.contains(&ent) {
                        v.push(format!("{p}: {field}: entry {ent:?} is not a demo"));
                    } else if (name == "train" || name == "valid")
                        && split_of.get(ent.as_str()) != Some(&name.as_str())
                    {
                        v.push(format!(
                            "{p}: {field}: {ent} is in split {:?} in momo.json",
                            split_of.get(ent.as_str())
                        ));
                    }
                }
            }
            Err(e) => v.push(format!("{p}: {field}: unreadable: {e}")),
        }
    }
    range
}

fn read_batches(path: &Path, v: &mut Vec<String>) -> Option<Vec<RecordBatch>> {
    let open = || -> std::result::Result<Vec<RecordBatch>, String> {
        let f = File::open(path).map_err(|e| e.to_string())?;
        let reader = ParquetRecordBatchReaderBuilder::try_new(f)
            .map_err(|e| e.to_string())?
            .build()
            .map_err(|e| e.to_string())?;
        reader
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(|e| e.to_string())
    };
    match open() {
        Ok(b) => Some(b),
        Err(e) => {
            v.push(format!(
                "{}: cannot be read as Parquet: {e}",
                path.display()
            ));
            None
        }
    }
}

fn int_col<'a>(b: &'a RecordBatch, name: &str) -> Option<&'a Int64Array> {
    b.column_by_name(name)?
        .as_any()
        .downcast_ref::<Int64Array>()
}

fn check_lerobot(m: &Manifest, root: &Path, v: &mut Vec<String>) {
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
    let mut files: BTreeSet<(i64, i64)> = BTreeSet::new();
    let mut ranges: BTreeMap<i64, (i64, i64)> = BTreeMap::new();
    for b in &eps {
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
            return;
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
    if ranges.len() != m.episodes.len() {
        v.push(format!(
            "{}: {} episodes, momo.json has {}",
            ep_path.display(),
            ranges.len(),
            m.episodes.len()
        ));
    }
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
                    return;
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
                            return;
                        }
                        if let Some(ts) = ts {
                            let want = fr.value(r) as f64 / fps;
                            if (ts.value(r) as f64 - want).abs() > 1e-4 {
                                v.push(format!("{dp}: index {expect_index}: timestamp {} is not frame_index/fps = {want}", ts.value(r)));
                                return;
                            }
                        }
                    }
                    _ => {
                        v.push(format!("{dp}: index {expect_index}: episode_index {e} outside that episode's range"));
                        return;
                    }
                }
                expect_index += 1;
            }
            if ep.null_count() > 0 {
                v.push(format!("{dp}: episode_index has nulls"));
            }
        }
    }
    if expect_index as usize != total_frames {
        v.push(format!(
            "{}: data files hold {expect_index} frames, info.json total_frames is {total_frames}",
            root.display()
        ));
    }
    crate::sinks::lerobot::videos::check(root, &info, &eps, v);
    let tp = root.join(crate::dataset::lerobot::TASKS);
    if let Some(tb) = read_batches(&tp, v) {
        let n: usize = tb.iter().map(|b| b.num_rows()).sum();
        if n != tasks.len() {
            v.push(format!(
                "{}: {n} tasks, momo.json has {}",
                tp.display(),
                tasks.len()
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

fn str_col(b: &RecordBatch, name: &str) -> Option<arrow_array::StringArray> {
    b.column_by_name(name)?
        .as_any()
        .downcast_ref::<arrow_array::StringArray>()
        .cloned()
}

fn check_features(m: &Manifest, ds: &crate::dataset::Dataset, v: &mut Vec<String>) {
    let cp = ds.chunks();
    let Some(chunks) = read_batches(&cp, v) else {
        return;
    };
    if let Some(b) = chunks.first() {
        for problem in super::schemas::check_table("chunks.table.json", &b.schema()) {
            v.push(format!("{}: {problem}", cp.display()));
        }
    }
    // chunk_id → (episode, task, mode)
    let mut info: BTreeMap<i64, (i64, String, Option<String>)> = BTreeMap::new();
    let mut expect = 0i64;
    for b in &chunks {
        let (Some(ids), Some(eps), Some(tasks), Some(modes)) = (
            int_col(b, "chunk_id"),
            int_col(b, "episode_index"),
            str_col(b, "task"),
            str_col(b, "mode"),
        ) else {
            return;
        };
        for r in 0..b.num_rows() {
            if ids.value(r) != expect {
                v.push(format!(
                    "{}: chunk_id {} breaks the sequence (expected {expect})",
                    cp.display(),
                    ids.value(r)
                ));
                return;
            }
            expect += 1;
            let e = eps.value(r);
            match m.episodes.get(e as usize) {
                Some(me) if me.task == tasks.value(r) => {}
                _ => v.push(format!(
                    "{}: chunk {}: episode {e} / task {:?} not as in momo.json",
                    cp.display(),
                    ids.value(r),
                    tasks.value(r)
                )),
            }
            let mode = (!modes.is_null(r)).then(|| modes.value(r).to_string());
            info.insert(ids.value(r), (e, tasks.value(r).to_string(), mode));
        }
    }
    let pp = ds.swap_pairs();
    if !pp.is_file() {
        return;
    }
    let Some(pairs) = read_batches(&pp, v) else {
        return;
    };
    if let Some(b) = pairs.first() {
        for problem in super::schemas::check_table("swap_pairs.table.json", &b.schema()) {
            v.push(format!("{}: {problem}", pp.display()));
        }
    }
    let mut bad = 0usize;
    for b in &pairs {
        let (Some(base), Some(donor)) = (int_col(b, "base_chunk"), int_col(b, "donor_chunk"))
        else {
            return;
        };
        for r in 0..b.num_rows() {
            let ok = match (info.get(&base.value(r)), info.get(&donor.value(r))) {
                (Some((_, tb, Some(mb))), Some((_, td, Some(md)))) => tb == td && mb != md,
                _ => false,
            };
            if !ok {
                bad += 1;
                if bad <= 5 {
                    v.push(format!(
                        "{}: pair {} → {}: not two known chunks of the same task in opposite modes",
                        pp.display(),
                        base.value(r),
                        donor.value(r)
                    ));
                }
            }
        }
    }
    if bad > 5 {
        v.push(format!("{}: {} more bad pairs", pp.display(), bad - 5));
    }
}
