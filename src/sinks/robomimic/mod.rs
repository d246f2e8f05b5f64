//! Writer of the Robomimic HDF5 layout (`reference/formats.md` §1): `data/demo_N` groups with
//! actions, obs, rewards, dones and MoMo attributes; `mask/` filter keys; `data` attrs `total`
//! and `env_args`. Demos are committed in batches of bounded size, so memory holds a few
//! episodes, not the dataset.

pub mod check;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hdf5_pure::{AttrValue, File, FileAccessProperties, FileCreateProperties, SyncPolicy};

use crate::episode::{Episode, Matrix};
use crate::error::{Error, Result};

/// Options of the Robomimic file.
#[derive(Debug, Clone)]
pub struct RobomimicOptions {
    /// Also write `next_obs/<key>` (obs shifted by one frame, last repeated), which robomimic's
    /// default config (`hdf5_load_next_obs=True`) reads.
    pub next_obs: bool,
    /// `env_name` recorded in `data.attrs["env_args"]`.
    pub env_name: String,
}

/// An open Robomimic file being written demo by demo (committed in batches of bounded size).
pub struct RobomimicWriter {
    path: PathBuf,
    file: File,
    opts: RobomimicOptions,
    total: u64,
    demos: usize,
    /// Bytes and demos staged since the last commit.
    staged_bytes: usize,
    staged_demos: usize,
    /// The file opened once more and synced in the background after each commit (the file is
    /// synced when it closes, and that sync should not wait for all of it).
    background_sync: Option<crate::fsutil::BackgroundSync>,
}

/// Commit once this much array data is staged. Every commit re-reads and rewrites `/data`'s
/// link list, so committing each demo of a large dataset costs O(demos²); batching keeps that
/// small while bounding what is held in memory.
const COMMIT_BYTES: usize = 64 << 20;
/// ... or once this many demos are staged.
const COMMIT_DEMOS: usize = 256;

fn err(path: &Path, field: &str, e: hdf5_pure::Error) -> Error {
    Error::input(path, field, format!("writing failed: {e}"))
}

fn matrix_ds(b: &mut hdf5_pure::DatasetBuilder, m: &Matrix) {
    b.with_f32_data(&m.data)
        .with_shape(&[m.rows as u64, m.cols as u64]);
}

/// Each camera's frames one frame later, the last frame repeated (next_obs of images).
fn shifted_frames(
    images: &[(String, [u64; 4], Vec<u8>)],
    n: usize,
) -> Vec<(String, [u64; 4], Vec<u8>)> {
    images
        .iter()
        .map(|(name, shape, f)| {
            let fb = (shape[1] * shape[2] * 3) as usize;
            let mut v = Vec::with_capacity(f.len());
            v.extend_from_slice(&f[fb.min(f.len())..]);
            if n > 0 {
                v.extend_from_slice(&f[(n - 1) * fb..n * fb]);
            }
            (name.clone(), *shape, v)
        })
        .collect()
}

fn shifted(m: &Matrix) -> Matrix {
    let mut data = m.data[m.cols.min(m.data.len())..].to_vec();
    if m.rows > 0 {
        data.extend_from_slice(m.row(m.rows - 1));
    }
    Matrix::new(m.rows, m.cols, data)
}

impl RobomimicWriter {
    /// Create the file at `path` (which must not exist: callers write into a staging dir).
    pub fn create(path: &Path, opts: RobomimicOptions) -> Result<Self> {
        let access = FileAccessProperties::new().with_sync_policy(SyncPolicy::OnClose);
        let file = File::create_with_options(path, FileCreateProperties::new(), access)
            .map_err(|e| err(path, "file", e))?;
        file.root()
            .create_group("data")
            .map_err(|e| err(path, "/data", e))?;
        file.commit().map_err(|e| err(path, "/data", e))?;
        let background_sync = std::fs::File::open(path)
            .ok()
            .map(crate::fsutil::BackgroundSync::new);
        Ok(RobomimicWriter {
            path: path.to_path_buf(),
            file,
            opts,
            total: 0,
            demos: 0,
            staged_bytes: 0,
            staged_demos: 0,
            background_sync,
        })
    }

    /// Append `ep` as `data/demo_<index>`. Its camera frames move into the file's staged
    /// datasets rather than being copied (an episode's are ~90 MB at 128×128).
    pub fn write_demo(&mut self, index: usize, mut ep: Episode) -> Result<()> {
        let key = format!("data/demo_{index}");
        let n = ep.len();
        // The frames first, out of the episode: (dataset name, shape, bytes).
        let images: Vec<(String, [u64; 4], Vec<u8>)> = ep
            .cameras
            .iter_mut()
            .map(|c| {
                let shape = [n as u64, c.height as u64, c.width as u64, 3];
                (
                    format!("{}_image", c.name),
                    shape,
                    std::mem::take(&mut c.frames),
                )
            })
            .collect();
        let image_bytes: usize = images.iter().map(|(_, _, f)| f.len()).sum();
        let ep = &ep;
        let a = &ep.annotation;
        let next_obs = self.opts.next_obs;
        let p = &self.path;
        let mut obs: Vec<(String, &Matrix)> = vec![("qpos".into(), &ep.qpos)];
        if let Some(v) = &ep.qvel {
            obs.push(("qvel".into(), v));
        }
        if let Some(e) = &ep.effort {
            obs.push(("effort".into(), e));
        }
        let rewards = vec![0f32; n];
        let mut dones = vec![0i64; n];
        if let Some(last) = dones.last_mut() {
            *last = 1;
        }
        // next_obs is obs one frame later, the last frame repeated.
        let next_images = if next_obs {
            shifted_frames(&images, n)
        } else {
            vec![]
        };
        let next_mats: Vec<Matrix> = if next_obs {
            obs.iter().map(|(_, m)| shifted(m)).collect()
        } else {
            vec![]
        };
        // Contiguous: written whole, read back in any hyperslab by h5py.
        let image = |o: &mut hdf5_pure::StagedGroup<'_>,
                     (name, shape, frames): (String, [u64; 4], Vec<u8>)| {
            o.create_dataset(&name, |b| {
                let len = frames.len() as u64;
                b.with_raw_data(hdf5_pure::make_u8_type(), frames, len)
                    .with_shape(&shape);
            });
        };
        self.file
            .root()
            .create_group_with(&key, |g| {
                g.set_attr("num_samples", AttrValue::I64(n as i64));
                g.set_attr("task", AttrValue::VarLenString(a.task.clone()));
                g.set_attr(
                    "mode",
                    AttrValue::VarLenString(a.mode.map(|m| m.as_str()).unwrap_or("").to_string()),
                );
                g.set_attr("mode_scaler", AttrValue::F64(a.mode_scaler));
                g.set_attr("source", AttrValue::VarLenString(ep.source.clone()));
                g.create_dataset("actions", |b| matrix_ds(b, &ep.action));
                g.create_dataset("rewards", |b| {
                    b.with_f32_data(&rewards);
                });
                g.create_dataset("dones", |b| {
                    b.with_i64_data(&dones);
                });
                g.create_group_with("obs", |o| {
                    for (name, m) in &obs {
                        o.create_dataset(name, |b| matrix_ds(b, m));
                    }
                    images.into_iter().for_each(|i| image(o, i));
                });
                if next_obs {
                    g.create_group_with("next_obs", |o| {
                        for ((name, _), m) in obs.iter().zip(&next_mats) {
                            o.create_dataset(name, |b| matrix_ds(b, m));
                        }
                        next_images.into_iter().for_each(|i| image(o, i));
                    });
                }
            })
            .map_err(|e| err(p, &key, e))?;
        let low_dim = (2 + obs.len()) * n * ep.qpos.cols * 4;
        self.staged((image_bytes + low_dim) * if next_obs { 2 } else { 1 }, &key)?;
        self.total += n as u64;
        self.demos += 1;
        Ok(())
    }

    /// Count a demo of `bytes` as staged, and commit the staged demos to the file once they
    /// reach [`COMMIT_BYTES`] or [`COMMIT_DEMOS`] (then ask the background sync to flush).
    fn staged(&mut self, bytes: usize, key: &str) -> Result<()> {
        self.staged_bytes += bytes;
        self.staged_demos += 1;
        if self.staged_bytes >= COMMIT_BYTES || self.staged_demos >= COMMIT_DEMOS {
            self.file.commit().map_err(|e| err(&self.path, key, e))?;
            if let Some(f) = &self.background_sync {
                f.request();
            }
            self.staged_bytes = 0;
            self.staged_demos = 0;
        }
        Ok(())
    }

    /// Write `mask/` filter keys and `data` attrs, then close the file.
    pub fn finish(self, masks: &BTreeMap<String, Vec<String>>) -> Result<()> {
        let p = &self.path;
        let data = self.file.group("data").map_err(|e| err(p, "/data", e))?;
        data.set_attr("total", AttrValue::I64(self.total as i64))
            .map_err(|e| err(p, "/data.attrs[total]", e))?;
        data.set_attr("env_args", env_args(&self.opts.env_name))
            .map_err(|e| err(p, "/data.attrs[env_args]", e))?;
        if !masks.is_empty() {
            let mask = self
                .file
                .root()
                .create_group("mask")
                .map_err(|e| err(p, "/mask", e))?;
            for (name, demos) in masks {
                let field = format!("/mask/{name}");
                let mut failure = None;
                mask.create_dataset(name, |b| failure = mask_dataset(b, demos))
                    .map_err(|e| err(p, &field, e))?;
                if let Some(f) = failure {
                    return Err(Error::input(p, &field, f));
                }
            }
        }
        self.file.commit().map_err(|e| err(p, "/mask", e))?;
        self.file.close().map_err(|e| err(p, "file", e))?;
        Ok(())
    }
}

/// `data.attrs["env_args"]`, as robomimic records the environment.
fn env_args(env_name: &str) -> AttrValue {
    let env_args = serde_json::json!({
        "env_name": env_name,
        "type": 2,
        "env_kwargs": {},
    });
    AttrValue::VarLenString(serde_json::to_string_pretty(&env_args).expect("json"))
}

/// Fill one filter key's dataset: fixed-length byte strings (`S<maxlen>`), as robomimic's
/// mask writer makes them. The failure to encode, if any.
fn mask_dataset(b: &mut hdf5_pure::DatasetBuilder, demos: &[String]) -> Option<String> {
    let refs: Vec<&str> = demos.iter().map(String::as_str).collect();
    if refs.is_empty() {
        // An empty filter key still needs a string type; S1 of shape (0,).
        let failure = b.with_ascii_strings_sized(&[], 1).err();
        b.with_shape(&[0]);
        failure.map(|e| e.to_string())
    } else {
        b.with_ascii_strings(&refs).err().map(|e| e.to_string())
    }
}

/// One demo of a linked Robomimic file: `data/<demo_key>` is an HDF5 external link to the
/// group of the same name in `file` (relative to the linking file's directory).
#[derive(Debug, Clone)]
pub struct DemoLink {
    pub demo_key: String,
    pub file: String,
    pub length: usize,
}

/// Write the Robomimic file of an adopted dataset (`merge --adopt`) at `path`: `data/demo_N`
/// as external links into the parts' files, with `data` attrs `total` and `env_args` and the
/// `mask/` filter keys, as [`RobomimicWriter::finish`] writes them. h5py, robomimic and
/// [`crate::dataset::Demos`] follow the links; the relative file names keep the dataset
/// directory movable.
pub fn write_links(
    path: &Path,
    links: &[DemoLink],
    env_name: &str,
    masks: &BTreeMap<String, Vec<String>>,
) -> Result<()> {
    let mut b = hdf5_pure::FileBuilder::new();
    let mut data = b.create_group("data");
    let total: usize = links.iter().map(|l| l.length).sum();
    data.set_attr("total", AttrValue::I64(total as i64));
    data.set_attr("env_args", env_args(env_name));
    for l in links {
        data.add_external_link(&l.demo_key, &l.file, &format!("/data/{}", l.demo_key));
    }
    b.add_group(data.finish());
    if !masks.is_empty() {
        let mut mask = b.create_group("mask");
        for (name, demos) in masks {
            if let Some(f) = mask_dataset(mask.create_dataset(name), demos) {
                return Err(Error::input(path, format!("/mask/{name}"), f));
            }
        }
        b.add_group(mask.finish());
    }
    b.write(path).map_err(|e| err(path, "file", e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames past a megabyte leave the writer through the fork's direct appends
    /// (`vendor/hdf5-pure/src/direct.rs`): whole pages past the page cache, the partial pages
    /// at either end through it. Datasets at unaligned offsets, one short of a megabyte (all
    /// buffered), some spanning several of its 8 MiB pieces, each ending mid-page, must read
    /// back byte for byte, after the writer closes and while it is open.
    #[test]
    fn large_frames_read_back_byte_for_byte() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frames.hdf5");
        let access = FileAccessProperties::new().with_sync_policy(SyncPolicy::OnClose);
        let file = File::create_with_options(&path, FileCreateProperties::new(), access).unwrap();
        let sizes = [
            (1 << 20) - 1,
            20 * (1 << 20) + 12_345,
            3 * (1 << 20) + 1,
            9_000_017,
        ];
        // A different byte at every offset, so a piece written one page off shows.
        let bytes = |k: usize, n: usize| -> Vec<u8> {
            (0..n)
                .map(|i| (i.wrapping_mul(2_654_435_761).wrapping_add(k) >> 7) as u8)
                .collect()
        };
        for (k, &n) in sizes.iter().enumerate() {
            file.root()
                .create_dataset(&format!("d{k}"), |b| {
                    b.with_raw_data(hdf5_pure::make_u8_type(), bytes(k, n), n as u64)
                        .with_shape(&[n as u64]);
                })
                .unwrap();
            file.commit().unwrap();
            let read = file.dataset(&format!("/d{k}")).unwrap().read_u8().unwrap();
            assert!(read == bytes(k, n), "d{k} read back while open");
        }
        file.close().unwrap();
        let file = File::open(&path).unwrap();
        for (k, &n) in sizes.iter().enumerate() {
            let read = file.dataset(&format!("/d{k}")).unwrap().read_u8().unwrap();
            assert!(read == bytes(k, n), "d{k} read back after close");
        }
    }
}
