//! `validate`'s checks of the Robomimic file against `momo.json`: every demo present with the
//! manifest's length, the arrays' shapes and types, attributes, filter keys, and the range of
//! the actions (a warning: robomimic's tanh heads cannot produce |a| > 1).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use crate::manifest::{EpisodeEntry, Manifest};

/// How many action entries leave [-1, 1], of how many, and the largest magnitude.
#[derive(Debug, Default)]
pub struct ActionRange {
    outside: usize,
    total: usize,
    max_abs: f32,
}

impl ActionRange {
    /// Count the entries of `x`.
    pub fn add(&mut self, x: &[f32]) {
        self.total += x.len();
        for a in x.iter().map(|v| v.abs()) {
            if a > 1.0 {
                self.outside += 1;
            }
            self.max_abs = self.max_abs.max(a);
        }
    }

    /// The warning a trainer needs, when any entry leaves [-1, 1].
    pub fn warning(&self, path: &Path) -> Option<String> {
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

/// Check the Robomimic file at `path` against `m`; problems are pushed to `v`, one line each.
pub fn check(m: &Manifest, path: &Path, v: &mut Vec<String>) -> ActionRange {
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
    let groups = match crate::dataset::robomimic::demo_groups(path, &data) {
        Ok(g) => g,
        Err((field, why)) => {
            v.push(format!("{p}: {field}: unreadable: {why}"));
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
        total += check_demo(&p, key, &groups[key], e, m, v, &mut range);
    }
    let extra: Vec<&String> = demos
        .iter()
        .filter(|d| !m.episodes.iter().any(|e| &e.demo_key == *d))
        .collect();
    if !extra.is_empty() {
        v.push(format!("{p}: /data: groups not in momo.json: {extra:?}"));
    }
    check_data_attrs(&p, &data, total, v);
    check_masks(&p, &f, m, &demos, v);
    range
}

/// Check one demo group against its momo.json entry (attributes, every key's shape, joint
/// streams finite); returns its `num_samples` when that matches (0 otherwise).
fn check_demo(
    p: &str,
    key: &str,
    g: &hdf5_pure::Group,
    e: &EpisodeEntry,
    m: &Manifest,
    v: &mut Vec<String>,
    range: &mut ActionRange,
) -> i64 {
    let attrs = g.attrs().unwrap_or_default();
    let mut samples = 0;
    match attrs.get("num_samples").and_then(|a| a.as_i64()) {
        Some(n) if n as usize == e.length => samples = n,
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
    samples
}

/// `/data`'s `total` (the sum of the demos' `num_samples`) and `env_args`.
fn check_data_attrs(p: &str, data: &hdf5_pure::Group, total: i64, v: &mut Vec<String>) {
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
}

/// Filter keys: the expected names exist and every entry names a demo (train / valid as
/// momo.json splits them).
fn check_masks(
    p: &str,
    f: &hdf5_pure::File,
    m: &Manifest,
    demos: &BTreeSet<String>,
    v: &mut Vec<String>,
) {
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
}
