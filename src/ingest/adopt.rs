//! `momo-data merge PLAN PARTS --out DATASET --adopt`: the parts' files become the dataset's
//! by rename instead of being rewritten, so the merge's time grows with the number of files,
//! not with the bytes. After the checks `merge` makes, every part file is moved into the
//! dataset's staging directory — Robomimic `part-K/robomimic.hdf5` to `robomimic/part-K.hdf5`,
//! LeRobot data and video files renumbered in global order — and the metadata is written from
//! the parts' `partial.json`: `robomimic.hdf5` with `data/demo_N` as HDF5 external links into
//! the moved files (relative, so the directory can move) plus the filter keys; LeRobot's
//! `meta/` (episodes, tasks, info, and `stats.json` exactly as one-machine ingest computes it);
//! `momo.json`. The dataset is then committed like every output.
//!
//! Crash safety: before the first move a journal (`PARTS/.adopt.json`) lists every move and
//! the identity (device, inode) of the first moved file. A later `merge` of the same PARTS
//! reads it first ([`recover`]): if that file is in the committed dataset the merge had
//! finished and only the parts' leftovers are removed; otherwise every move is undone and
//! PARTS is whole again. A failed or interrupted run rolls back the same way before it returns.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::plan_file::PlanFile;
use super::shard::Partial;
use super::writers::{self, Context};
use super::{Format, IngestSummary};
use crate::dataset::lerobot::{data_path, video_path};
use crate::dataset::{Dataset, ROBOMIMIC_PARTS};
use crate::error::{Error, IoContext, Result};
use crate::fsutil::{StagedDir, device_of, is_locked, rename_noreplace};
use crate::shards::part_dir;
use crate::sinks::lerobot::videos::Placed;
use crate::sinks::lerobot::{self, CHUNKS_SIZE};
use crate::sinks::robomimic::{self, DemoLink};

/// The journal of a `merge --adopt` in progress, in PARTS.
pub const JOURNAL: &str = ".adopt.json";

/// Version of the journal's layout.
const JOURNAL_VERSION: u32 = 1;

/// What a `merge --adopt` is doing, written before its first move.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Journal {
    schema_version: u32,
    /// The dataset being made.
    target: PathBuf,
    /// Its staging directory, where the moved files are until the commit.
    staging: PathBuf,
    /// How many parts (`part-0` … `part-(N-1)`) the merge consumes.
    parts: usize,
    /// Every move, in order: (path relative to PARTS, path relative to the dataset).
    moves: Vec<(String, String)>,
    /// (device, inode) of the first move's file: found in the committed dataset iff the merge
    /// committed.
    probe: Option<(u64, u64)>,
}

fn file_id(path: &Path) -> Option<(u64, u64)> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        std::fs::symlink_metadata(path)
            .ok()
            .map(|m| (m.dev(), m.ino()))
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        None
    }
}

fn exists(p: &Path) -> bool {
    std::fs::symlink_metadata(p).is_ok()
}

/// What [`recover`] did.
#[derive(Debug, Default)]
pub struct Recovery {
    /// One line per thing done (also printed as notes).
    pub notes: Vec<String>,
    /// The dataset an interrupted merge had committed, whose leftovers were removed.
    pub finished: Option<PathBuf>,
}

/// Finish or undo a `merge --adopt` of `parts` that was killed or failed, as its journal says
/// (nothing to do when there is no journal).
pub fn recover(parts: &Path) -> Result<Recovery> {
    let jp = parts.join(JOURNAL);
    remove_journal_temps(parts)?;
    if !exists(&jp) {
        return Ok(Recovery::default());
    }
    let text = std::fs::read_to_string(&jp).at(&jp)?;
    let j: Journal = serde_json::from_str(&text).map_err(|e| {
        Error::input(
            &jp,
            "journal",
            format!("unreadable ({e}); it records an interrupted merge --adopt, whose moved files are in the dataset's staging directory"),
        )
    })?;
    if is_locked(&j.staging) {
        return Err(Error::io(
            parts,
            std::io::Error::new(
                std::io::ErrorKind::ResourceBusy,
                format!(
                    "a merge --adopt into {} is running (its staging directory {} is locked); wait for it to end",
                    j.target.display(),
                    j.staging.display()
                ),
            ),
        ));
    }
    let committed = match (j.probe, j.moves.first()) {
        (Some(id), Some((_, dst))) => file_id(&j.target.join(dst)) == Some(id),
        _ => false,
    };
    let note = if committed {
        finish(parts, &j)?;
        format!(
            "finished an interrupted merge --adopt into {} (removed the parts' leftovers)",
            j.target.display()
        )
    } else {
        let mut lost = Vec::new();
        for (src, dst) in j.moves.iter().rev() {
            let (s, d) = (parts.join(src), j.staging.join(dst));
            if !exists(&s) && exists(&d) {
                if let Some(parent) = s.parent() {
                    std::fs::create_dir_all(parent).at(parent)?;
                }
                rename_noreplace(&d, &s)?;
            }
            if !exists(&s) {
                lost.push(format!("{src} (moved to {})", d.display()));
            }
        }
        if !lost.is_empty() {
            return Err(Error::Many {
                summary: format!(
                    "{}: an interrupted merge --adopt cannot be undone; these files are neither in PARTS nor in its staging directory (the journal {} is kept)",
                    parts.display(),
                    jp.display()
                ),
                list: lost,
            });
        }
        if exists(&j.staging) {
            std::fs::remove_dir_all(&j.staging).at(&j.staging)?;
        }
        std::fs::remove_file(&jp).at(&jp)?;
        sync_dir(parts);
        format!(
            "rolled back an unfinished merge --adopt into {}: {} is whole again",
            j.target.display(),
            parts.display()
        )
    };
    eprintln!("momo-data: note: {note}");
    Ok(Recovery {
        notes: vec![note],
        finished: committed.then_some(j.target),
    })
}

/// After the commit: remove what is left of the parts (`partial.json`, empty directories),
/// the staging path (which holds the replaced dataset after a `--force` exchange, if a kill
/// came before its removal) and, last, the journal.
fn finish(parts: &Path, j: &Journal) -> Result<()> {
    for k in 0..j.parts {
        let d = part_dir(parts, k);
        if exists(&d) {
            std::fs::remove_dir_all(&d).at(&d)?;
        }
    }
    if exists(&j.staging) {
        std::fs::remove_dir_all(&j.staging).at(&j.staging)?;
    }
    let jp = parts.join(JOURNAL);
    std::fs::remove_file(&jp).at(&jp)?;
    sync_dir(parts);
    Ok(())
}

/// Journals being written when a run was killed (`.adopt.json.tmp-…`): never renamed into
/// place, so nothing was moved under them.
fn remove_journal_temps(parts: &Path) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(parts) else {
        return Ok(());
    };
    for e in entries.flatten() {
        if e.file_name()
            .to_string_lossy()
            .starts_with(&format!("{JOURNAL}.tmp-"))
        {
            std::fs::remove_file(e.path()).at(&e.path())?;
        }
    }
    Ok(())
}

/// Remove the staging directories of `out` that a run killed before its journal was in place
/// left behind: unlocked, holding no file (nothing had been moved into them). One holding files
/// belongs to a journal, whose [`recover`] removes it.
fn remove_orphans(out: &Path) -> Result<()> {
    let (Some(parent), Some(name)) = (out.parent(), out.file_name()) else {
        return Ok(());
    };
    let parent = if parent.as_os_str().is_empty() {
        Path::new(".")
    } else {
        parent
    };
    let prefix = format!(".{}.adopt-", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(parent) else {
        return Ok(());
    };
    for e in entries.flatten() {
        let p = e.path();
        if !e.file_name().to_string_lossy().starts_with(&prefix) || is_locked(&p) {
            continue;
        }
        let holds_files = walk_files(&p);
        if !holds_files {
            std::fs::remove_dir_all(&p).at(&p)?;
            eprintln!(
                "momo-data: note: removed {} (left behind by an interrupted run)",
                p.display()
            );
        }
    }
    Ok(())
}

/// Whether `dir` holds a file anywhere below it.
fn walk_files(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|it| {
        it.flatten().any(|e| {
            let p = e.path();
            if p.is_dir() { walk_files(&p) } else { true }
        })
    })
}

/// Make a directory's entries (renames, removals) durable; best effort.
fn sync_dir(dir: &Path) {
    if let Ok(f) = std::fs::File::open(dir) {
        let _ = f.sync_all();
    }
}

/// The moves of one part and what its metadata becomes in the dataset's numbering.
struct PartPlan {
    moves: Vec<(String, String)>,
    /// Per LeRobot episode: its data file and its videos, renumbered.
    lerobot: Vec<((usize, usize), Vec<Placed>)>,
}

/// A file's `(chunk, file)` number.
type FileNo = (usize, usize);
/// A part's file numbers and the dataset's numbers they get, in the order they were met.
type Renumbering = Vec<(FileNo, FileNo)>;

/// The next `(chunk, file)` after `at`, as the writers number files.
fn next_file((chunk, file): (usize, usize)) -> (usize, usize) {
    if file + 1 >= CHUNKS_SIZE {
        (chunk + 1, 0)
    } else {
        (chunk, file + 1)
    }
}

/// Plan the moves of part `k` (read from `dir`): every file it holds goes, in order, to the
/// dataset's next free file number. `next_data` and `next_video` (per camera) are the
/// dataset's next numbers, advanced here.
fn plan_part(
    plan: &PlanFile,
    k: usize,
    dir: &Path,
    p: &Partial,
    next_data: &mut (usize, usize),
    next_video: &mut [(usize, usize)],
) -> Result<PartPlan> {
    let part = format!("part-{k}");
    let mut moves = Vec::new();
    if p.formats.contains(&Format::Robomimic) {
        moves.push((
            format!("{part}/{}", crate::dataset::ROBOMIMIC),
            format!("{ROBOMIMIC_PARTS}/{part}.hdf5"),
        ));
    }
    let mut lerobot_rows = Vec::new();
    if p.formats.contains(&Format::Lerobot) {
        let ds = Dataset::at(dir);
        let root = ds.lerobot();
        let layout = &plan.shape.layout;
        let (data_files, video_files) =
            lerobot::part_files(&root, layout, plan.settings.lerobot_images)?;
        // The part's files, each mapped to its new number the first time an episode names it.
        let mut data_map: Renumbering = Vec::new();
        let mut video_maps: Vec<Renumbering> = vec![Vec::new(); video_files.len()];
        let lookup = |map: &mut Renumbering, next: &mut (usize, usize), at: (usize, usize)| {
            if let Some((_, to)) = map.iter().find(|(from, _)| *from == at) {
                return *to;
            }
            let to = *next;
            *next = next_file(to);
            map.push((at, to));
            to
        };
        for row in &p.lerobot {
            let data = lookup(&mut data_map, next_data, (row.chunk, row.file));
            if row.videos.len() != video_files.len() {
                return Err(Error::input(
                    dir.join(super::shard::PARTIAL),
                    "lerobot",
                    format!(
                        "episode {} lists {} videos, the part stores {} cameras as video",
                        row.episode_index,
                        row.videos.len(),
                        video_files.len()
                    ),
                ));
            }
            let videos = row
                .videos
                .iter()
                .enumerate()
                .map(|(ci, v)| {
                    let (chunk, file) =
                        lookup(&mut video_maps[ci], &mut next_video[ci], (v.chunk, v.file));
                    Placed { chunk, file, ..*v }
                })
                .collect();
            lerobot_rows.push((data, videos));
        }
        // Every file of the part is some episode's, and every episode's file is there.
        let rel = |p: &Path| crate::fsutil::relative_str(p, &root);
        let mut want: Vec<(String, String)> = data_map
            .iter()
            .map(|(from, to)| (data_path(from.0, from.1), data_path(to.0, to.1)))
            .collect();
        let mut have: Vec<String> = data_files.iter().map(|f| rel(f)).collect();
        for ((key, files), map) in video_files.iter().zip(&video_maps) {
            want.extend(
                map.iter()
                    .map(|(f, t)| (video_path(key, f.0, f.1), video_path(key, t.0, t.1))),
            );
            have.extend(files.iter().map(|f| rel(f)));
        }
        let listed: Vec<&String> = want.iter().map(|(from, _)| from).collect();
        let mut problems: Vec<String> = have
            .iter()
            .filter(|h| !listed.contains(h))
            .map(|h| format!("{part}/lerobot/{h}: holds no episode of partial.json"))
            .collect();
        problems.extend(
            listed
                .iter()
                .filter(|l| !have.contains(l))
                .map(|l| format!("{part}/lerobot/{l}: missing (partial.json lists it)")),
        );
        if !problems.is_empty() {
            return Err(Error::Many {
                summary: format!("{}: part {k} cannot be adopted", dir.display()),
                list: problems,
            });
        }
        let lr = crate::dataset::LEROBOT;
        moves.extend(
            want.into_iter()
                .map(|(from, to)| (format!("{part}/{lr}/{from}"), format!("{lr}/{to}"))),
        );
    }
    Ok(PartPlan {
        moves,
        lerobot: lerobot_rows,
    })
}

/// Move every file of `moves` from PARTS into `staging`, in order.
fn move_all(parts: &Path, staging: &Path, moves: &[(String, String)]) -> Result<()> {
    let mut made: std::collections::BTreeSet<PathBuf> = Default::default();
    for (src, dst) in moves {
        crate::interrupt::check()?;
        let (s, d) = (parts.join(src), staging.join(dst));
        if let Some(parent) = d.parent()
            && made.insert(parent.to_path_buf())
        {
            std::fs::create_dir_all(parent).at(parent)?;
        }
        rename_noreplace(&s, &d).map_err(|e| match e {
            Error::Io { path, source } if source.raw_os_error() == Some(libc::EXDEV) => {
                Error::Io {
                    path,
                    source: std::io::Error::other(format!(
                        "{} cannot be moved here by rename (another filesystem, or another mount of it); run merge without --adopt, which copies",
                        s.display()
                    )),
                }
            }
            e => e,
        })?;
    }
    Ok(())
}

/// Write the journal into PARTS (a temporary file, synced, renamed into place).
fn write_journal(parts: &Path, j: &Journal) -> Result<()> {
    use std::io::Write;
    let tmp = parts.join(format!("{JOURNAL}.tmp-{}", std::process::id()));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp).at(&tmp)?;
        f.write_all(serde_json::to_string_pretty(j).expect("json").as_bytes())
            .at(&tmp)?;
        f.sync_all().at(&tmp)?;
        rename_noreplace(&tmp, &parts.join(JOURNAL))
    })();
    if written.is_err() {
        // A full disk fails the write: leave PARTS as it was, with no temp file in it.
        let _ = std::fs::remove_file(&tmp);
    }
    written?;
    sync_dir(parts);
    Ok(())
}

/// Refuse before anything moves when PARTS and the dataset's directory are on different
/// filesystems (a rename cannot cross them).
fn same_filesystem(parts: &Path, out: &Path) -> Result<()> {
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).at(&parent)?;
    if device_of(parts)? != device_of(&parent)? {
        return Err(Error::Io {
            path: parent.clone(),
            source: std::io::Error::other(format!(
                "merge --adopt moves the parts' files by rename, but this directory and {} are on different filesystems; run merge without --adopt (it copies), or write the dataset on PARTS's filesystem",
                parts.display()
            )),
        });
    }
    Ok(())
}

/// Refuse before anything moves when a directory a file is moved out of (or PARTS, where the
/// journal goes) cannot be written: a rename out of it would fail midway (a read-only mount,
/// an immutable directory, missing permissions).
fn writable_sources(parts: &Path, moves: &[(String, String)]) -> Result<()> {
    let mut dirs: std::collections::BTreeSet<PathBuf> = moves
        .iter()
        .filter_map(|(src, _)| parts.join(src).parent().map(Path::to_path_buf))
        .collect();
    dirs.insert(parts.to_path_buf());
    for dir in dirs {
        #[cfg(unix)]
        {
            use std::os::unix::ffi::OsStrExt;
            let c = std::ffi::CString::new(dir.as_os_str().as_bytes())
                .map_err(|_| Error::io(&dir, std::io::Error::other("a NUL in the path")))?;
            // SAFETY: access() reads the NUL-terminated path we own; no memory is kept.
            if unsafe { libc::access(c.as_ptr(), libc::W_OK) } != 0 {
                let e = std::io::Error::last_os_error();
                return Err(Error::io(
                    &dir,
                    std::io::Error::new(
                        e.kind(),
                        format!(
                            "merge --adopt moves the parts' files out of this directory, but it cannot be written ({e}); nothing was moved. Run merge without --adopt (it copies), or make it writable"
                        ),
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Run `merge --adopt` of the checked parts (`partials`, in order) under `parts` into `out`
/// (replacing an existing dataset under `force`).
pub fn run(
    parts: &Path,
    out: &Path,
    force: bool,
    plan: &PlanFile,
    partials: Vec<Partial>,
) -> Result<IngestSummary> {
    same_filesystem(parts, out)?;
    let mut next_data = (0, 0);
    let mut next_video = vec![(0, 0); plan.shape.layout.cameras.len()];
    let mut plans = Vec::with_capacity(partials.len());
    for (k, p) in partials.iter().enumerate() {
        let dir = part_dir(parts, k);
        plans.push(plan_part(
            plan,
            k,
            &dir,
            p,
            &mut next_data,
            &mut next_video,
        )?);
    }
    let moves: Vec<(String, String)> = plans.iter().flat_map(|p| p.moves.clone()).collect();
    writable_sources(parts, &moves)?;
    remove_orphans(out)?;
    let staged = StagedDir::begin_kept(out, force)?;
    let abs = |p: &Path| std::path::absolute(p).at(p);
    let journal = Journal {
        schema_version: JOURNAL_VERSION,
        target: abs(out)?,
        staging: abs(staged.path())?,
        parts: partials.len(),
        probe: moves.first().and_then(|(src, _)| file_id(&parts.join(src))),
        moves,
    };
    if let Err(e) = write_journal(parts, &journal) {
        let _ = std::fs::remove_dir_all(staged.path());
        return Err(e);
    }
    let done = (|| {
        move_all(parts, staged.path(), &journal.moves)?;
        let summary = write_metadata(staged.path(), plan, partials, plans, out.to_path_buf())?;
        staged.commit()?;
        Ok(summary)
    })();
    match done {
        Ok(summary) => {
            finish(parts, &journal)?;
            Ok(summary)
        }
        Err(e) => {
            // Undo every move before reporting (the staging directory is no longer locked).
            if let Err(undo) = recover(parts) {
                eprintln!("momo-data: error: {undo}");
            }
            Err(e)
        }
    }
}

/// Write the adopted dataset's metadata into `root`, whose part files are in place.
fn write_metadata(
    root: &Path,
    plan: &PlanFile,
    partials: Vec<Partial>,
    plans: Vec<PartPlan>,
    out: PathBuf,
) -> Result<IngestSummary> {
    let ctx = Context {
        settings: &plan.settings,
        shape: &plan.shape,
        tasks: &plan.tasks,
        planned: &plan.episodes,
    };
    let ds = Dataset::at(root);
    let formats = plan.settings.formats();
    let mut entries = Vec::with_capacity(plan.episodes.len());
    let mut links = Vec::new();
    let mut lr = if formats.contains(&Format::Lerobot) {
        Some(ctx.lerobot_writer(&ds)?)
    } else {
        None
    };
    for (k, (p, pp)) in partials.into_iter().zip(plans).enumerate() {
        for e in &p.episodes {
            links.push(DemoLink {
                demo_key: e.demo_key.clone(),
                file: format!("{ROBOMIMIC_PARTS}/part-{k}.hdf5"),
                length: e.length,
            });
        }
        entries.extend(p.episodes);
        if let Some(w) = lr.as_mut() {
            for (row, (data, videos)) in p.lerobot.into_iter().zip(pp.lerobot) {
                w.adopt_episode(row, data, videos);
            }
        }
    }
    if formats.contains(&Format::Robomimic) {
        robomimic::write_links(
            &ds.robomimic(),
            &links,
            writers::ENV_NAME,
            &writers::masks(&entries),
        )?;
    }
    if let Some(w) = lr {
        w.finish()?;
    }
    writers::write_manifest(root, &ctx, entries, out, plan.notes.clone())
}
