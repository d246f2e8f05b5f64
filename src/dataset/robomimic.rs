//! `robomimic.hdf5` as the later stages read it: the demos of the file, each group resolved
//! once, and their joint arrays checked (shape, the six arm joints, finiteness). Written by
//! `sinks::robomimic`; checked by `validate`.

use std::path::{Path, PathBuf};

use crate::episode::{Annotation, Camera, Episode, Matrix};
use crate::error::{Error, Result};
use crate::manifest::EpisodeEntry;
use crate::manifest::Layout;

/// The demos of a Robomimic file, each group resolved once: looking `data/demo_N` up by name
/// scans `/data`'s whole link list, which for thousands of demos makes per-demo lookups
/// quadratic.
pub struct Demos {
    path: PathBuf,
    groups: std::collections::HashMap<String, hdf5_pure::Group>,
}

/// The groups under `/data` of the Robomimic file at `path`, by name, resolved in one pass:
/// its own groups and, in an adopted dataset (`merge --adopt`), the groups its external links
/// name, each target file opened once (a relative file name is relative to `path`'s
/// directory, as the HDF5 library resolves it). On failure, the field and why.
pub fn demo_groups(
    path: &Path,
    data: &hdf5_pure::Group,
) -> std::result::Result<std::collections::BTreeMap<String, hdf5_pure::Group>, (String, String)> {
    let invalid = |e: hdf5_pure::Error| crate::error::Invalid::from_error(e).to_string();
    let mut groups: std::collections::BTreeMap<String, hdf5_pure::Group> = data
        .iter_groups()
        .map_err(|e| ("/data".to_string(), invalid(e)))?
        .collect();
    let links = data
        .external_links()
        .map_err(|e| ("/data".to_string(), invalid(e)))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut files: std::collections::HashMap<String, hdf5_pure::File> = Default::default();
    for (name, file, object) in links {
        let field = format!("/data/{name}");
        let target = || format!("external link to {file}:{object}");
        if !files.contains_key(&file) {
            let f = crate::fsutil::open_hdf5_streaming(&dir.join(&file))
                .map_err(|e| (field.clone(), format!("{}: {}", target(), invalid(e))))?;
            files.insert(file.clone(), f);
        }
        let g = files[&file]
            .group(&object)
            .map_err(|e| (field.clone(), format!("{}: {}", target(), invalid(e))))?;
        if groups.insert(name.clone(), g).is_some() {
            return Err((field, "named twice (a group and a link)".into()));
        }
    }
    Ok(groups)
}

impl Demos {
    /// Index the `data/demo_*` groups of the Robomimic file at `path`.
    pub fn open(path: &Path) -> Result<Demos> {
        let f = crate::fsutil::open_hdf5_streaming(path)
            .map_err(|e| Error::input(path, "file", crate::error::Invalid::from_error(e)))?;
        let data = f
            .group("data")
            .map_err(|e| Error::input(path, "/data", format!("missing or unreadable: {e}")))?;
        let groups = demo_groups(path, &data)
            .map_err(|(field, why)| Error::input(path, field, why))?
            .into_iter()
            .collect();
        Ok(Demos {
            path: path.to_path_buf(),
            groups,
        })
    }

    /// Read one demo's `actions` (row-major, `len × joints`).
    pub fn read_actions(&self, e: &EpisodeEntry) -> Result<(Vec<f32>, usize)> {
        self.read_matrix(e, "actions")
    }

    /// Read the `actions` of a group of demos, each of which must have `joints` columns (as
    /// its momo.json lists).
    pub fn read_group(&self, group: &[EpisodeEntry], joints: usize) -> Result<Vec<Vec<f32>>> {
        group
            .iter()
            .map(|e| {
                let (a, j) = self.read_actions(e)?;
                if j != joints {
                    return Err(Error::input(
                        &self.path,
                        format!("/data/{}/actions", e.demo_key),
                        format!("{j} joints but momo.json lists {joints}"),
                    ));
                }
                Ok(a)
            })
            .collect()
    }

    /// Read one demo's `(T, J)` array at `rel` (`actions`, `obs/qpos`, …), row-major, with
    /// at least the six arm joints per row.
    pub fn read_matrix(&self, e: &EpisodeEntry, rel: &str) -> Result<(Vec<f32>, usize)> {
        let path = &self.path;
        let field = format!("/data/{}/{rel}", e.demo_key);
        let ds = self
            .groups
            .get(&e.demo_key)
            .ok_or_else(|| Error::input(path, format!("/data/{}", e.demo_key), "missing group"))?
            .dataset(rel)
            .map_err(|err| Error::input(path, &field, format!("missing or unreadable: {err}")))?;
        let shape = ds
            .shape()
            .map_err(|err| Error::input(path, &field, err.to_string()))?;
        if shape.len() != 2 || shape[0] == 0 {
            return Err(Error::input(
                path,
                &field,
                format!("expected a non-empty (T, J) array, found shape {shape:?}"),
            ));
        }
        if shape[1] < 6 {
            return Err(Error::input(
                path,
                &field,
                format!(
                    "{} joints; the motion metrics need the six arm joints",
                    shape[1]
                ),
            ));
        }
        let data = ds
            .read_f32()
            .map_err(|err| Error::input(path, &field, err.to_string()))?;
        let j = shape[1] as usize;
        if let Some(why) = crate::episode::non_finite(&data, j) {
            return Err(Error::input(path, &field, why));
        }
        Ok((data, j))
    }

    /// Read a whole demo back as the episode it was written from (obs, actions, cameras of
    /// `layout`; annotation and provenance from its momo.json entry): how `merge` copies a
    /// shard's demos into the dataset through the one writer.
    pub fn read_episode(&self, e: &EpisodeEntry, layout: &Layout) -> Result<Episode> {
        let path = &self.path;
        let group = self
            .groups
            .get(&e.demo_key)
            .ok_or_else(|| Error::input(path, format!("/data/{}", e.demo_key), "missing group"))?;
        let n = e.length;
        let dof = layout.joint_names.len();
        let field = |rel: &str| format!("/data/{}/{rel}", e.demo_key);
        let dataset = |rel: &str, want: &[u64]| -> Result<hdf5_pure::Dataset> {
            let ds = group.dataset(rel).map_err(|err| {
                Error::input(path, field(rel), format!("missing or unreadable: {err}"))
            })?;
            let shape = ds
                .shape()
                .map_err(|err| Error::input(path, field(rel), err.to_string()))?;
            if shape != want {
                return Err(Error::input(
                    path,
                    field(rel),
                    format!("shape {shape:?}, expected {want:?}"),
                ));
            }
            Ok(ds)
        };
        let matrix = |rel: &str| -> Result<Matrix> {
            let data = dataset(rel, &[n as u64, dof as u64])?
                .read_f32()
                .map_err(|err| Error::input(path, field(rel), err.to_string()))?;
            Ok(Matrix::new(n, dof, data))
        };
        let mut cameras = Vec::new();
        for c in &layout.cameras {
            let rel = format!("obs/{}_image", c.name);
            let frames = dataset(&rel, &[n as u64, c.height as u64, c.width as u64, 3])?
                .read_u8()
                .map_err(|err| Error::input(path, field(&rel), err.to_string()))?;
            cameras.push(Camera {
                name: c.name.clone(),
                height: c.height,
                width: c.width,
                frames,
            });
        }
        Ok(Episode {
            source: e.source.clone(),
            source_sha256: e.source_sha256.clone(),
            annotation: Annotation {
                task: e.task.clone(),
                mode: e.mode,
                mode_scaler: e.mode_scaler,
                split: Some(e.split),
                segment: e.segment.map(|[a, b]| (a, b)),
            },
            qpos: matrix("obs/qpos")?,
            qvel: layout.has_qvel.then(|| matrix("obs/qvel")).transpose()?,
            effort: layout
                .has_effort
                .then(|| matrix("obs/effort"))
                .transpose()?,
            action: matrix("actions")?,
            cameras,
            recording: e.recording.clone(),
        })
    }

    /// The Robomimic file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}
