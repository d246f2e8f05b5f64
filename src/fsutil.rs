//! Safe outputs: the one commit protocol every command writes through.
//!
//! An output (a directory or a file) is built under a hidden sibling `.<name>.tmp-<pid>-<n>`
//! (a directory is held under an exclusive `flock` while it is built) and committed by one
//! rename:
//! `renameat2(RENAME_NOREPLACE)` when the target is new (a concurrent creator wins, we fail
//! with "exists"), `renameat2(RENAME_EXCHANGE)` under `--force` (the new output and the old one
//! swap places atomically, then the old one is removed). At every instant the target is absent,
//! the old output or the new one, complete; a SIGKILL leaves at most a hidden sibling behind.
//! Every later [`StagedDir::begin`] or [`TempPath::for_dest`] for the same target removes
//! siblings left by dead processes, with a note (and restores an old
//! output that the fallback path for filesystems without `renameat2` had set aside).
//! Nothing is overwritten without `--force`.

use std::collections::BTreeSet;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, IoContext, Result};

/// Staging paths this process owns right now (never mistaken for stale leftovers).
static OURS: Mutex<BTreeSet<PathBuf>> = Mutex::new(BTreeSet::new());
static SEQ: AtomicU64 = AtomicU64::new(0);

fn ours() -> std::sync::MutexGuard<'static, BTreeSet<PathBuf>> {
    OURS.lock().unwrap_or_else(|e| e.into_inner())
}

/// The directory an output lives in (`.` for a bare name).
fn parent_of(target: &Path) -> PathBuf {
    match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn name_of(target: &Path) -> Result<String> {
    target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| {
            Error::Usage(format!(
                "{}: not a file or directory name",
                target.display()
            ))
        })
}

/// A fresh staging (`tmp`) or set-aside (`old`) sibling name for `target`.
fn sibling(target: &Path, kind: &str) -> Result<PathBuf> {
    let name = name_of(target)?;
    let n = SEQ.fetch_add(1, Ordering::Relaxed);
    Ok(parent_of(target).join(format!(".{name}.{kind}-{}-{n}", std::process::id())))
}

/// Take an exclusive, non-blocking `flock` on `path` (a file or a directory): `None` when
/// another open file holds it (a live writer), or when it cannot be opened or locked.
fn try_lock(path: &Path) -> Option<File> {
    DirLock::try_new(path, true).ok().flatten().map(|l| l.file)
}

fn lock_new(path: &Path) -> Result<File> {
    try_lock(path).ok_or_else(|| {
        Error::io(
            path,
            std::io::Error::other("could not lock the new staging path"),
        )
    })
}

fn pid_alive(pid: u32) -> bool {
    #[cfg(unix)]
    {
        // SAFETY: kill with signal 0 only checks that the process exists.
        let r = unsafe { libc::kill(pid as libc::pid_t, 0) };
        r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
    }
    #[cfg(not(unix))]
    {
        let _ = pid;
        true
    }
}

fn remove_any(p: &Path) -> std::io::Result<()> {
    match std::fs::symlink_metadata(p) {
        Ok(m) if m.is_dir() => std::fs::remove_dir_all(p),
        Ok(_) => std::fs::remove_file(p),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

/// Remove the hidden siblings of `target` left by dead processes; put back an old output that
/// a replacement had set aside if the target is missing. Returns what was done, one line each
/// (also printed to stderr as notes).
pub fn clean_stale(target: &Path) -> Result<Vec<String>> {
    let name = name_of(target)?;
    let parent = parent_of(target);
    let Ok(entries) = std::fs::read_dir(&parent) else {
        return Ok(Vec::new());
    };
    let mut notes = Vec::new();
    let mut found: Vec<(PathBuf, bool, u32)> = Vec::new();
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let rest = if let Some(r) = file.strip_prefix(&format!(".{name}.tmp-")) {
            // `.NAME.tmp-PID.old` is what the replacement of earlier versions set aside.
            r.strip_suffix(".old")
                .map(|r| (r, true))
                .unwrap_or((r, false))
        } else if let Some(r) = file.strip_prefix(&format!(".{name}.old-")) {
            (r, true)
        } else {
            continue;
        };
        let pid = rest.0.split('-').next().and_then(|p| p.parse::<u32>().ok());
        let Some(pid) = pid else { continue };
        found.push((e.path(), rest.1, pid));
    }
    found.sort();
    for (path, is_old, pid) in found {
        if ours().contains(&path) {
            continue;
        }
        // A staging directory is stale when nobody holds its lock (which also holds across
        // machines sharing a filesystem, where pids mean nothing); a temporary file (whose
        // writer may lock the file itself) when its process is gone.
        let is_dir = std::fs::symlink_metadata(&path).is_ok_and(|m| m.is_dir());
        let _lock = if is_dir {
            match try_lock(&path) {
                Some(l) => Some(l),
                None => continue,
            }
        } else {
            // Our own pid here is a dead predecessor's (ours are skipped above).
            if pid != std::process::id() && pid_alive(pid) {
                continue;
            }
            None
        };
        let shown = path.display().to_string();
        if is_old && std::fs::symlink_metadata(target).is_err() {
            std::fs::rename(&path, target).at(target)?;
            notes.push(format!(
                "restored {} from {shown} (an interrupted replacement had set it aside)",
                target.display()
            ));
        } else {
            remove_any(&path).at(&path)?;
            notes.push(format!(
                "removed {shown} (left behind by an interrupted run)"
            ));
        }
    }
    for n in &notes {
        eprintln!("momo-data: note: {n}");
    }
    Ok(notes)
}

#[cfg(target_os = "linux")]
fn renameat2(from: &Path, to: &Path, flags: libc::c_uint) -> std::io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        std::ffi::CString::new(p.as_os_str().as_bytes())
            .map_err(|_| std::io::Error::other("path contains a NUL byte"))
    };
    let (a, b) = (c(from)?, c(to)?);
    // SAFETY: two valid NUL-terminated paths relative to the working directory.
    let r = unsafe {
        libc::syscall(
            libc::SYS_renameat2,
            libc::AT_FDCWD,
            a.as_ptr(),
            libc::AT_FDCWD,
            b.as_ptr(),
            flags,
        )
    };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Whether `renameat2` is not available for these paths (old kernel, filesystem without it).
#[cfg(target_os = "linux")]
fn unsupported(e: &std::io::Error) -> bool {
    matches!(e.raw_os_error(), Some(libc::EINVAL) | Some(libc::ENOSYS))
}

/// Syncs one file to disk on a thread of its own whenever asked ([`BackgroundSync::request`]),
/// so that the writer's own fsync at the end finds little left to flush: the disk works while
/// the CPU does. A 1.7 GB Robomimic file's closing fsync took 0.4–0.6 s with the writes only
/// started early (`sync_file_range`), on both cores' critical path at the end of an ingest, and
/// 0.1 s with a sync after each commit (a 1.8 GB file left all dirty took 2 s). Requests made
/// while a sync is running or pending fold into the next one. A hint: the writer's own fsync is
/// what reports failures. Dropping it waits for the running sync.
pub struct BackgroundSync {
    tx: Option<std::sync::mpsc::SyncSender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl BackgroundSync {
    /// Start the syncing thread for `file` (any handle of the file, read-only will do).
    pub fn new(file: File) -> BackgroundSync {
        let (tx, rx) = std::sync::mpsc::sync_channel::<()>(1);
        let thread = std::thread::Builder::new()
            .name("sync".into())
            .spawn(move || {
                while rx.recv().is_ok() {
                    let _ = file.sync_data();
                }
            })
            .ok();
        BackgroundSync {
            tx: thread.is_some().then_some(tx),
            thread,
        }
    }

    /// Ask for a sync of everything written so far, without waiting for it.
    pub fn request(&self) {
        if let Some(tx) = &self.tx {
            let _ = tx.try_send(());
        }
    }
}

impl Drop for BackgroundSync {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A `flock` on a directory, held until the value is dropped (the kernel releases it when
/// the process dies, so a dead holder never blocks anyone).
#[derive(Debug)]
pub struct DirLock {
    /// Held for the lock; dropping it releases the lock.
    file: File,
}

impl DirLock {
    /// Lock `dir`, exclusively or shared, without waiting: `Ok(None)` when another process
    /// holds a conflicting lock on it.
    pub fn try_new(dir: &Path, exclusive: bool) -> Result<Option<DirLock>> {
        let f = File::open(dir).at(dir)?;
        #[cfg(unix)]
        {
            use std::os::fd::AsRawFd;
            let kind = if exclusive {
                libc::LOCK_EX
            } else {
                libc::LOCK_SH
            };
            // SAFETY: flock on a file descriptor we own; no memory is passed.
            if unsafe { libc::flock(f.as_raw_fd(), kind | libc::LOCK_NB) } != 0 {
                let e = std::io::Error::last_os_error();
                if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                    return Ok(None);
                }
                return Err(Error::io(dir, e));
            }
        }
        #[cfg(not(unix))]
        let _ = exclusive;
        Ok(Some(DirLock { file: f }))
    }
}

/// Whether another open file holds the lock on the staging directory `path` (its builder is
/// alive).
pub fn is_locked(path: &Path) -> bool {
    path.is_dir() && try_lock(path).is_none()
}

/// The filesystem `path` is on (its device id), for a rename's same-filesystem check.
pub fn device_of(path: &Path) -> Result<u64> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        Ok(std::fs::metadata(path).at(path)?.dev())
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        Ok(0)
    }
}

/// Rename `from` to `to`, failing with [`Error::Exists`] if `to` exists.
pub fn rename_noreplace(from: &Path, to: &Path) -> Result<()> {
    #[cfg(target_os = "linux")]
    match renameat2(from, to, libc::RENAME_NOREPLACE) {
        Ok(()) => return Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            return Err(Error::Exists {
                path: to.to_path_buf(),
            });
        }
        Err(e) if !unsupported(&e) => return Err(Error::io(to, e)),
        Err(_) => {}
    }
    if std::fs::symlink_metadata(to).is_ok() {
        return Err(Error::Exists {
            path: to.to_path_buf(),
        });
    }
    std::fs::rename(from, to).at(to)
}

/// Put `new` in place of the existing `target`, never leaving `target` missing, and remove the
/// old output.
fn replace(new: &Path, target: &Path) -> Result<()> {
    #[cfg(target_os = "linux")]
    match renameat2(new, target, libc::RENAME_EXCHANGE) {
        Ok(()) => {
            // `new` now names the old output (our lock went with the new one into place): remove
            // it; a kill here leaves it as a stale sibling the next run removes.
            return remove_any(new).at(new);
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            // The old output went away meanwhile (a concurrent replacement): plain commit.
            return rename_noreplace(new, target);
        }
        Err(e) if !unsupported(&e) => return Err(Error::io(target, e)),
        Err(_) => {}
    }
    // Fallback: set the old output aside under a name the next run restores if we die here.
    let old = sibling(target, "old")?;
    ours().insert(old.clone());
    let done = (|| {
        std::fs::rename(target, &old).at(target)?;
        std::fs::rename(new, target).at(target)?;
        remove_any(&old).at(&old)
    })();
    ours().remove(&old);
    done
}

/// A directory being built: a locked hidden sibling of the target until
/// [`StagedDir::commit`]. Dropped without commit, the staging directory is removed.
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    staging: PathBuf,
    force: bool,
    committed: bool,
    /// Left in place when dropped uncommitted: its owner cleans it up (`merge --adopt`, whose
    /// staging holds files moved out of the parts until its journal rolls them back).
    keep: bool,
    _lock: Option<File>,
}

impl StagedDir {
    /// Start building `target`. Fails if it exists and `force` is false.
    pub fn begin(target: &Path, force: bool) -> Result<Self> {
        Self::begin_as(target, force, "tmp", false)
    }

    /// Start building `target` in a staging directory `.NAME.adopt-PID-N` that neither a drop
    /// nor [`clean_stale`] removes: what it holds is accounted for by its owner's journal.
    pub fn begin_kept(target: &Path, force: bool) -> Result<Self> {
        Self::begin_as(target, force, "adopt", true)
    }

    fn begin_as(target: &Path, force: bool, kind: &str, keep: bool) -> Result<Self> {
        let parent = parent_of(target);
        std::fs::create_dir_all(&parent).at(&parent)?;
        clean_stale(target)?;
        if std::fs::symlink_metadata(target).is_ok() && !force {
            return Err(Error::Exists {
                path: target.to_path_buf(),
            });
        }
        let staging = sibling(target, kind)?;
        std::fs::create_dir(&staging).at(&staging)?;
        ours().insert(staging.clone());
        let lock = match lock_new(&staging) {
            Ok(l) => l,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&staging);
                ours().remove(&staging);
                return Err(e);
            }
        };
        Ok(StagedDir {
            target: target.to_path_buf(),
            staging,
            force,
            committed: false,
            keep,
            _lock: Some(lock),
        })
    }

    /// Where to write while building.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Where the directory goes on commit.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Move the finished directory into place (replacing the old one under `--force`).
    /// Refused once an interrupt was asked for: the staging directory is then removed.
    pub fn commit(mut self) -> Result<PathBuf> {
        crate::interrupt::check()?;
        if std::fs::symlink_metadata(&self.target).is_ok() {
            if !self.force {
                return Err(Error::Exists {
                    path: self.target.clone(),
                });
            }
            replace(&self.staging, &self.target)?;
        } else {
            match rename_noreplace(&self.staging, &self.target) {
                // Created meanwhile by someone else: under --force ours replaces it.
                Err(Error::Exists { .. }) if self.force => replace(&self.staging, &self.target)?,
                r => r?,
            }
        }
        self.committed = true;
        ours().remove(&self.staging);
        Ok(self.target.clone())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed && !self.keep {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
        if !self.committed {
            ours().remove(&self.staging);
        }
    }
}

/// Write `bytes` to `path` atomically (locked temporary sibling, then rename over it).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = TempPath::for_dest(path)?;
    std::fs::write(tmp.path(), bytes).at(tmp.path())?;
    tmp.persist(path)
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

/// A temporary file next to its destination: removed on drop unless [`TempPath::persist`]
/// renamed it into place (a rename over an existing file is atomic, so the destination is
/// never missing). It is not locked: its writer (HDF5) may lock the file itself.
#[derive(Debug)]
pub struct TempPath {
    tmp: PathBuf,
    done: bool,
}

impl TempPath {
    /// A temporary sibling of `dest` (stale siblings of dead processes are removed first).
    pub fn for_dest(dest: &Path) -> Result<Self> {
        clean_stale(dest)?;
        let tmp = sibling(dest, "tmp")?;
        ours().insert(tmp.clone());
        Ok(TempPath { tmp, done: false })
    }

    /// Where to write.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Rename into place. Not refused on interrupt: a caller whose commit is several steps
    /// checks [`crate::interrupt::check`] once before the first.
    pub fn persist(mut self, dest: &Path) -> Result<()> {
        std::fs::rename(&self.tmp, dest).at(dest)?;
        self.done = true;
        ours().remove(&self.tmp);
        Ok(())
    }
}

impl Drop for TempPath {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.tmp);
            ours().remove(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn background_syncs_fold_and_end_with_their_owner() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("f");
        let mut f = File::create(&path).unwrap();
        let sync = BackgroundSync::new(File::open(&path).unwrap());
        // Requests never wait for a sync: one runs, one is pending, the rest fold into it.
        for i in 0..10_000u32 {
            std::io::Write::write_all(&mut f, &i.to_le_bytes()).unwrap();
            sync.request();
        }
        // Dropping it ends its thread: the sender must go before the join, or this never returns.
        drop(sync);
        drop(f);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 40_000);
    }

    #[test]
    fn commit_new_replace_and_refuse() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        let s = StagedDir::begin(&out, false).unwrap();
        std::fs::write(s.path().join("a"), "1").unwrap();
        s.commit().unwrap();
        assert!(matches!(
            StagedDir::begin(&out, false),
            Err(Error::Exists { .. })
        ));
        let s = StagedDir::begin(&out, true).unwrap();
        std::fs::write(s.path().join("b"), "2").unwrap();
        // the old output stays whole until the commit
        assert_eq!(names(&out), ["a"]);
        s.commit().unwrap();
        assert_eq!(names(&out), ["b"]);
        assert_eq!(names(tmp.path()), ["out"]);
        // dropped without commit: nothing left
        let s = StagedDir::begin(&out, true).unwrap();
        std::fs::write(s.path().join("c"), "3").unwrap();
        drop(s);
        assert_eq!(names(tmp.path()), ["out"]);
        assert_eq!(names(&out), ["b"]);
    }

    #[test]
    fn a_target_created_meanwhile_is_not_overwritten_without_force() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        let s = StagedDir::begin(&out, false).unwrap();
        std::fs::create_dir(&out).unwrap();
        assert!(matches!(s.commit(), Err(Error::Exists { .. })));
        assert_eq!(names(tmp.path()), ["out"]);
    }

    #[test]
    fn stale_siblings_are_removed_and_a_set_aside_output_restored() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("ds");
        // a dead writer's staging directory (nobody holds its lock) and temporary file (its
        // pid is above any pid_max), and an unrelated hidden file
        std::fs::create_dir(tmp.path().join(".ds.tmp-999999999-0")).unwrap();
        std::fs::write(tmp.path().join(".ds.tmp-999999998-3"), "x").unwrap();
        std::fs::write(tmp.path().join(".other.tmp-1-1"), "x").unwrap();
        let live = StagedDir::begin(&out, false).unwrap();
        let live_name = live
            .path()
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        assert_eq!(names(tmp.path()), [live_name, ".other.tmp-1-1".into()]);
        drop(live);
        // an old output set aside by an interrupted fallback replacement comes back
        let old = tmp.path().join(".ds.old-999999999-1");
        std::fs::create_dir(&old).unwrap();
        std::fs::write(old.join("momo.json"), "{}").unwrap();
        let notes = clean_stale(&out).unwrap();
        assert_eq!(notes.len(), 1, "{notes:?}");
        assert!(notes[0].starts_with("restored"));
        assert_eq!(names(&out), ["momo.json"]);
        assert_eq!(names(tmp.path()), [".other.tmp-1-1", "ds"]);
    }

    #[test]
    fn a_locked_staging_directory_is_left_alone() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("ds");
        let other = tmp.path().join(".ds.tmp-999999999-0");
        std::fs::create_dir(&other).unwrap();
        // another writer (here: another open file description) holds the lock
        let _held = try_lock(&other).unwrap();
        assert!(clean_stale(&out).unwrap().is_empty());
        assert!(other.exists());
    }
}
