//! `momo-data validate`: checks a dataset directory against its contracts and lists every
//! violation, not just the first: `momo.json` and the features tables here (held against the
//! schemas `crate::dataset` writes them with), each format by the check beside its writer
//! (`sinks::robomimic::check`, `sinks::lerobot::check`). It stands above the file layer and the
//! sinks, so neither imports the other for it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use arrow_array::Array;
use serde::Serialize;

use crate::dataset::tables::{check_columns, int_col, read_batches, str_col};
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
        let range =
            crate::sinks::robomimic::check::check(&manifest, &ds.robomimic(), &mut r.violations);
        if let Some(w) = range.warning(&ds.robomimic()) {
            r.warnings.push(w);
        }
    }
    if manifest.formats.iter().any(|f| f == "lerobot") {
        r.checked.push(format!("{}/", crate::dataset::LEROBOT));
        crate::sinks::lerobot::check::check(&manifest, &ds.lerobot(), &mut r.violations);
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
        if let Err(why) = crate::episode::ModeScaler::new(e.mode_scaler) {
            v.push(format!("{p}: episodes[{i}].mode_scaler: {why}"));
        }
    }
    let cov = Coverage::compute(m.episodes.iter().map(|e| (e.task.as_str(), e.mode)));
    if cov != m.coverage {
        v.push(format!(
            "{p}: coverage: does not match the episodes' tasks and modes"
        ));
    }
}

fn check_features(m: &Manifest, ds: &crate::dataset::Dataset, v: &mut Vec<String>) {
    let cp = ds.chunks();
    let Some(chunks) = read_batches(&cp, v) else {
        return;
    };
    if let Some(b) = chunks.first() {
        for problem in check_columns(
            "chunks.table.json",
            &crate::dataset::features::chunks_schema(1),
            &b.schema(),
        ) {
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
        for problem in check_columns(
            "swap_pairs.table.json",
            &crate::dataset::swap_pairs::schema(),
            &b.schema(),
        ) {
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
