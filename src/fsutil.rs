//! Safe outputs: everything is written under a temporary sibling and renamed into place at the
//! end, so a failure never leaves a half-written dataset, and nothing is overwritten without
//! `--force`.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::error::{Error, IoContext, Result};

/// Staging directories and temporary files of this process that are not committed yet, so an
/// interrupt (Ctrl-C, SIGTERM) can remove them before exiting: see [`remove_uncommitted`].
static IN_FLIGHT: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Remove every uncommitted staging path (called from the binary's signal handler).
pub fn remove_uncommitted() {
    let paths = std::mem::take(&mut *IN_FLIGHT.lock().unwrap_or_else(|e| e.into_inner()));
    for p in paths {
        let _ = if p.is_dir() {
            std::fs::remove_dir_all(p)
        } else {
            std::fs::remove_file(p)
        };
    }
}

/// Register a temporary path to be removed if the process is interrupted before [`forget`].
pub fn track(path: &Path) {
    IN_FLIGHT
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(path.to_path_buf());
}

/// The temporary path was renamed into place (or removed): an interrupt must leave it alone.
pub fn forget(path: &Path) {
    IN_FLIGHT
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .retain(|p| p != path);
}

/// A directory being built: `<parent>/.<name>.tmp-<pid>` until [`StagedDir::commit`].
/// Dropped without commit, the staging directory is removed.
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    staging: PathBuf,
    force: bool,
    committed: bool,
}

impl StagedDir {
    /// Start building `target`. Fails if it exists and `force` is false.
    pub fn begin(target: &Path, force: bool) -> Result<Self> {
        if target.exists() && !force {
            return Err(Error::Exists {
                path: target.to_path_buf(),
            });
        }
        let name = target
            .file_name()
            .ok_or_else(|| Error::Usage(format!("{}: not a directory name", target.display())))?
            .to_string_lossy()
            .into_owned();
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).at(&parent)?;
        let staging = parent.join(format!(".{name}.tmp-{}", std::process::id()));
        if staging.exists() {
            std::fs::remove_dir_all(&staging).at(&staging)?;
        }
        std::fs::create_dir_all(&staging).at(&staging)?;
        IN_FLIGHT
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(staging.clone());
        Ok(StagedDir {
            target: target.to_path_buf(),
            staging,
            force,
            committed: false,
        })
    }

    /// Where to write while building.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Move the finished directory into place (replacing the old one under `--force`).
    pub fn commit(mut self) -> Result<PathBuf> {
        if self.target.exists() {
            if !self.force {
                return Err(Error::Exists {
                    path: self.target.clone(),
                });
            }
            let old = self.staging.with_extension("old");
            std::fs::rename(&self.target, &old).at(&self.target)?;
            std::fs::rename(&self.staging, &self.target).at(&self.target)?;
            let _ = if old.is_dir() {
                std::fs::remove_dir_all(&old)
            } else {
                std::fs::remove_file(&old)
            };
        } else {
            std::fs::rename(&self.staging, &self.target).at(&self.target)?;
        }
        self.committed = true;
        forget(&self.staging);
        Ok(self.target.clone())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
            forget(&self.staging);
        }
    }
}

/// Write `bytes` to `path` atomically (temporary file in the same directory, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = tmp_sibling(path);
    track(&tmp);
    let done = std::fs::write(&tmp, bytes)
        .at(&tmp)
        .and_then(|()| std::fs::rename(&tmp, path).at(path));
    if done.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    forget(&tmp);
    done
}

/// `<dir>/.<name>.tmp-<pid>` next to `path`.
pub fn tmp_sibling(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Hex SHA-256 of bytes already in memory (a recording read whole).
pub fn sha256_bytes(b: &[u8]) -> String {
    use sha2::{Digest, Sha256};
    Sha256::digest(b)
        .iter()
        .map(|x| format!("{x:02x}"))
        .collect()
}

/// Hex SHA-256 of a file, streamed.
pub fn sha256_file(path: &Path) -> Result<String> {
    use sha2::{Digest, Sha256};
    use std::io::Read;
    let mut f = std::fs::File::open(path).at(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).at(path)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// A path as a forward-slash string relative to `base` (or as given, if not under it).
pub fn relative_str(path: &Path, base: &Path) -> String {
    let rel = path.strip_prefix(base).unwrap_or(path);
    rel.components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

/// Open an HDF5 file for bounded-memory reading with a metadata cache: a Robomimic file holds
/// thousands of `demo_N` links, and without the cache every lookup re-reads them from disk.
pub fn open_hdf5_streaming(path: &Path) -> std::result::Result<hdf5_pure::File, hdf5_pure::Error> {
    let access = hdf5_pure::FileAccessProperties::new()
        .with_metadata_cache(hdf5_pure::MetadataCacheConfig::new(64 << 20));
    hdf5_pure::File::open_streaming_with_options(path, access)
}

/// A temporary file next to its destination: removed on drop (and on interrupt) unless
/// [`TempPath::persist`] renamed it into place.
#[derive(Debug)]
pub struct TempPath {
    tmp: PathBuf,
    done: bool,
}

impl TempPath {
    /// A temporary sibling of `dest`.
    pub fn for_dest(dest: &Path) -> Self {
        let tmp = tmp_sibling(dest);
        track(&tmp);
        TempPath { tmp, done: false }
    }

    /// Where to write.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Rename into place.
    pub fn persist(mut self, dest: &Path) -> Result<()> {
        std::fs::rename(&self.tmp, dest).at(dest)?;
        self.done = true;
        forget(&self.tmp);
        Ok(())
    }
}

impl Drop for TempPath {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.tmp);
            forget(&self.tmp);
        }
    }
}
