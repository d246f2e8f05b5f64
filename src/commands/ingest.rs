//! `momo-data ingest`: recordings + annotations → dataset directory (Robomimic HDF5, LeRobot
//! v3, `momo.json`). Episodes stream through in small batches: read and encoded in parallel,
//! written in order, so memory is bounded and bytes do not depend on the thread count.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::annotations::{self, CsvAnnotations};
use crate::dataset::Dataset;
use crate::episode::{Annotation, Episode, Mode, Split};
use crate::error::{Error, IoContext, Result};
use crate::fsutil::StagedDir;
use crate::manifest::{Coverage, Embodiment, EpisodeEntry, Manifest, SCHEMA_VERSION, StageRecord};
use crate::rng::Rng;
use crate::sinks::Layout;
use crate::sinks::lerobot::{self, LeRobotWriter, PreparedEpisode};
use crate::sinks::robomimic::{RobomimicOptions, RobomimicWriter};
use crate::sources::SourceOptions;
use crate::sources::aloha_hdf5::{self, ARM_JOINTS, ArmSelect, ReadOptions};
use crate::sources::{self, InputFile};

/// Output formats of `ingest`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Robomimic,
    Lerobot,
}

/// Everything `ingest` needs.
#[derive(Debug, Clone)]
pub struct IngestOptions {
    pub inputs: Vec<PathBuf>,
    pub out: PathBuf,
    pub annotations: Option<PathBuf>,
    pub fps: f64,
    pub arm: ArmSelect,
    pub cameras: Option<Vec<String>>,
    pub image_size: Option<(usize, usize)>,
    pub formats: Vec<Format>,
    pub valid_fraction: f64,
    pub seed: u64,
    pub next_obs: bool,
    /// MCAP inputs: a required topic silent for longer than this (s) is an error.
    pub max_gap: f64,
    /// MCAP inputs: role → topic overrides (`follower_left`, `leader_right`, `camera.<name>`).
    pub topics: BTreeMap<String, String>,
    /// MCAP inputs: split a recording at its gaps (longer than `max_gap`) into episodes
    /// `<name>#<k>` instead of failing; parts shorter than [`MIN_PART_S`] are left out.
    pub split_at_gaps: bool,
    pub force: bool,
}

/// What `ingest` wrote (the `--json` summary).
#[derive(Debug, Clone, Serialize)]
pub struct IngestSummary {
    pub out: PathBuf,
    pub episodes: usize,
    pub frames: usize,
    pub tasks: Vec<String>,
    pub coverage: Coverage,
    pub formats: Vec<Format>,
    /// What ingest decided on the way (parts of recordings left out, …).
    pub notes: Vec<String>,
}

/// Parts of a recording split at its gaps that are shorter than this (s) are left out.
pub const MIN_PART_S: f64 = 1.0;

/// An input with its annotation, before reading.
struct Planned {
    file: InputFile,
    source: String,
    annotation: Annotation,
    split: Split,
    /// The stamp range of an MCAP recording split at its gaps.
    window: Option<(i64, i64)>,
}

/// How sources read, from the options.
fn read_options(opts: &IngestOptions) -> SourceOptions {
    SourceOptions {
        read: ReadOptions {
            arm: opts.arm,
            cameras: opts.cameras.clone(),
            image_size: opts.image_size,
            frames_per_read: 32,
        },
        mcap: sources::mcap::McapOptions {
            fps: opts.fps,
            max_gap: opts.max_gap,
            topics: opts.topics.clone(),
            cameras: opts.cameras.clone(),
            resize_to: opts.image_size,
            window: None,
            stamps_only: false,
        },
    }
}

fn plan(opts: &IngestOptions, notes: &mut Vec<String>) -> Result<Vec<Planned>> {
    let files = sources::discover(&opts.inputs)?;
    let csv = opts
        .annotations
        .as_deref()
        .map(CsvAnnotations::read)
        .transpose()?;
    let mut planned = Vec::new();
    // Files that cannot be read, apart from those that read but have no usable annotation:
    // each kind is named as what it is.
    let mut problems = Vec::new();
    let mut unreadable = Vec::new();
    for file in files {
        let canon = file.path.canonicalize().at(&file.path)?;
        let row = csv.as_ref().and_then(|c| c.rows.get(&canon));
        let dir = annotations::from_directory(&canon);
        let source_fmt = sources::source_for(&file.path)?;
        let meta = match source_fmt.self_annotation(&file.path) {
            Ok(m) => m,
            Err(e) => {
                unreadable.push(e.to_string());
                continue;
            }
        };
        match annotations::resolve_with_metadata(row, dir, meta.as_ref()) {
            Ok(annotation) => {
                let source = match row {
                    Some(r) => r.episode.trim_start_matches("./").replace('\\', "/"),
                    None => file.name.clone(),
                };
                let mut windows = vec![None];
                let split = if opts.split_at_gaps {
                    source_fmt.split_parts(&file.path, &read_options(opts), MIN_PART_S)
                } else {
                    Ok(None)
                };
                if let Some(split) = split.transpose() {
                    let (keep, short) = match split {
                        Ok(p) => p,
                        Err(e) => {
                            unreadable.push(e.to_string());
                            continue;
                        }
                    };
                    for (a, b) in &short {
                        notes.push(format!(
                            "{source}: left out {:.2} s between gaps (parts shorter than {MIN_PART_S} s are dropped)",
                            (b - a) as f64 * 1e-9
                        ));
                    }
                    if keep.is_empty() {
                        problems.push(format!(
                            "{}: no part of at least {MIN_PART_S} s between its gaps",
                            file.path.display()
                        ));
                        continue;
                    }
                    if keep.len() > 1 {
                        if annotation.segment.is_some() {
                            problems.push(format!(
                                "{}: segment_start/segment_end cannot apply to a recording that --split-at-gaps splits into {} episodes",
                                file.path.display(),
                                keep.len()
                            ));
                            continue;
                        }
                        windows = keep.into_iter().map(Some).collect();
                    }
                }
                let parts = windows.len();
                for (k, window) in windows.into_iter().enumerate() {
                    planned.push(Planned {
                        file: file.clone(),
                        source: if parts > 1 {
                            format!("{source}#{k}")
                        } else {
                            source.clone()
                        },
                        split: annotation.split.unwrap_or(Split::Train),
                        annotation: annotation.clone(),
                        window,
                    });
                }
            }
            Err(why) => problems.push(match (row, &csv) {
                // Name the CSV row the annotation came from, so both sides are named.
                (Some(r), Some(c)) => format!(
                    "{}: {why} (annotations: {} line {})",
                    file.path.display(),
                    c.path.display(),
                    r.line
                ),
                _ => format!("{}: {why}", file.path.display()),
            }),
        }
    }
    if !problems.is_empty() || !unreadable.is_empty() {
        let summary = match (unreadable.len(), problems.len()) {
            (0, n) => format!("{n} episode(s) without a usable annotation"),
            (u, 0) => format!("{u} recording(s) could not be read"),
            (u, n) => format!(
                "{u} recording(s) could not be read and {n} episode(s) have no usable annotation"
            ),
        };
        unreadable.extend(problems);
        return Err(Error::Many {
            summary,
            list: unreadable,
        });
    }
    planned.sort_by(|a, b| a.source.cmp(&b.source));
    for w in planned.windows(2) {
        if w[0].source == w[1].source {
            return Err(Error::Usage(format!(
                "two inputs are both named {:?} in the dataset",
                w[0].source
            )));
        }
    }
    assign_splits(&mut planned, opts.valid_fraction, opts.seed);
    if !planned.is_empty() && planned.iter().all(|p| p.split != Split::Valid) {
        notes.push(format!(
            "no validation episode: robomimic's filter_by_attribute=\"valid\" and validate=True need \
             one (give --valid-fraction > 0 with at least 2 episodes in some task × mode cell, \
             or a split column in the annotations CSV); --valid-fraction is {}",
            opts.valid_fraction
        ));
    }
    Ok(planned)
}

/// Deterministic validation split, stratified by task × mode; explicit CSV splits are kept.
fn assign_splits(planned: &mut [Planned], fraction: f64, seed: u64) {
    let mut strata: BTreeMap<(String, Option<Mode>), Vec<usize>> = BTreeMap::new();
    for (i, p) in planned.iter().enumerate() {
        if p.annotation.split.is_none() {
            strata
                .entry((p.annotation.task.clone(), p.annotation.mode))
                .or_default()
                .push(i);
        }
    }
    for ((task, mode), mut idx) in strata {
        let label = format!(
            "split/{task}/{}",
            mode.map(|m| m.as_str()).unwrap_or("none")
        );
        Rng::derive(seed, &label).shuffle(&mut idx);
        // Never the whole cell: a task–mode pair with one demo must stay in training coverage.
        // But with any fraction asked for, a cell of two or more gets at least one: rounding
        // n × 0.1 to zero for every cell of < 5 episodes left robomimic without a validation
        // set (`filter_by_attribute="valid"` → KeyError, `validate=True` → 0 samples).
        let wanted = (idx.len() as f64 * fraction).round() as usize;
        let wanted = if fraction > 0.0 {
            wanted.max(1)
        } else {
            wanted
        };
        let n_valid = wanted.min(idx.len().saturating_sub(1));
        for (k, i) in idx.into_iter().enumerate() {
            planned[i].split = if k < n_valid {
                Split::Valid
            } else {
                Split::Train
            };
        }
    }
}

fn joint_names(dof: usize, arm: ArmSelect) -> (Vec<String>, Vec<String>) {
    let side = |s: &str| {
        ARM_JOINTS
            .iter()
            .map(|j| format!("{s}_{j}"))
            .collect::<Vec<_>>()
    };
    match (dof, arm) {
        (14, ArmSelect::Both) => {
            let mut v = side("left");
            v.extend(side("right"));
            (v, vec!["left".into(), "right".into()])
        }
        (14, ArmSelect::Left) => (side("left"), vec!["left".into()]),
        (14, ArmSelect::Right) => (side("right"), vec!["right".into()]),
        _ => (
            ARM_JOINTS.iter().map(|s| s.to_string()).collect(),
            vec!["single".into()],
        ),
    }
}

fn read_one(p: &Planned, sopts: &SourceOptions) -> Result<Episode> {
    let mut a = p.annotation.clone();
    a.split = Some(p.split);
    let ep = sources::source_for(&p.file.path)?.read(
        &p.file.path,
        p.window,
        sopts,
        p.source.clone(),
        a,
    )?;
    if let Some((_, end)) = ep.annotation.segment
        && end > ep.len()
    {
        return Err(crate::error::Error::input(
            &p.file.path,
            "segment_end",
            format!(
                "segment ends at frame {end}, past the episode's {} frames",
                ep.len()
            ),
        ));
    }
    Ok(ep)
}

type Item = (usize, Episode, Option<PreparedEpisode>);

/// The writers, fed episodes in index order.
struct Sink {
    rm: Option<RobomimicWriter>,
    lr: Option<LeRobotWriter>,
    entries: Vec<EpisodeEntry>,
    progress: indicatif::ProgressBar,
}

impl Sink {
    /// Write one episode (the next in index order) to every sink and list it.
    fn write(&mut self, (idx, ep, prepared): Item, planned: &[Planned]) -> Result<()> {
        debug_assert_eq!(idx, self.entries.len());
        crate::interrupt::check()?;
        if let Some(w) = self.rm.as_mut() {
            w.write_demo(idx, &ep)?;
        }
        if let (Some(w), Some(p)) = (self.lr.as_mut(), prepared) {
            w.write_episode(p)?;
        }
        let a = &ep.annotation;
        self.entries.push(EpisodeEntry {
            index: idx,
            demo_key: format!("demo_{idx}"),
            source: ep.source.clone(),
            source_sha256: ep.source_sha256.clone(),
            task: a.task.clone(),
            mode: a.mode,
            mode_scaler: a.mode_scaler,
            length: ep.len(),
            split: planned[idx].split,
            segment: a.segment.map(|(s, e)| [s, e]),
            recording: ep.recording.clone(),
        });
        self.progress.inc(1);
        Ok(())
    }
}

/// Runs `read(i)` for `i` in `from..to` on `readers` threads of their own and hands each
/// result to `write` on the calling thread, in index order, as soon as it and all before it are
/// ready. At most `window` episodes are being read or waiting at once, so memory stays bounded,
/// and reading goes on while an earlier episode is written. The readers are not rayon workers:
/// a worker that waits inside one episode's parallel decoding would pick up the next episode's
/// read and bury the one the writer waits for under it; plain threads only hand their parallel
/// parts to the pool, which works on the oldest first. Results are written strictly in order,
/// so the first failure reported is the lowest-index one and bytes never depend on the thread
/// count. Called from inside the pool (where waiting on it could deadlock), it reads and writes
/// one episode after another instead.
fn stream_in_order<T: Send>(
    from: usize,
    to: usize,
    readers: usize,
    window: usize,
    read: impl Fn(usize) -> Result<T> + Sync,
    mut write: impl FnMut(T) -> Result<()>,
) -> Result<()> {
    use std::sync::{Condvar, Mutex, mpsc};
    if rayon::current_thread_index().is_some() {
        for i in from..to {
            write(read(i)?)?;
        }
        return Ok(());
    }
    struct Gate {
        next: usize,
        written: usize,
        stop: bool,
    }
    let gate = Mutex::new(Gate {
        next: from,
        written: from,
        stop: false,
    });
    let opened = Condvar::new();
    let lock = || gate.lock().unwrap_or_else(|e| e.into_inner());
    let window = window.max(1);
    let (tx, rx) = mpsc::channel::<(usize, Result<T>)>();
    std::thread::scope(|scope| {
        for _ in 0..readers.max(1) {
            let tx = tx.clone();
            let (read, lock, opened) = (&read, &lock, &opened);
            scope.spawn(move || {
                loop {
                    let i = {
                        let mut g = lock();
                        while !g.stop && g.next < to && g.next >= g.written + window {
                            g = opened.wait(g).unwrap_or_else(|e| e.into_inner());
                        }
                        if g.stop || g.next >= to {
                            return;
                        }
                        g.next += 1;
                        g.next - 1
                    };
                    if tx.send((i, read(i))).is_err() {
                        return;
                    }
                }
            });
        }
        drop(tx);
        let mut ready: BTreeMap<usize, Result<T>> = BTreeMap::new();
        let mut result = Ok(());
        for k in from..to {
            let item = loop {
                if let Some(r) = ready.remove(&k) {
                    break r;
                }
                let (i, r) = rx
                    .recv()
                    .expect("every index is read and sent before readers end");
                ready.insert(i, r);
            };
            if let Err(e) = item.and_then(&mut write) {
                result = Err(e);
                break;
            }
            lock().written = k + 1;
            opened.notify_all();
        }
        lock().stop = true;
        opened.notify_all();
        result
    })
}

/// The lowest and highest `--fps` ingest resamples to (control loops run at 10 Hz – 1 kHz).
pub const MIN_FPS: f64 = 0.1;
/// See [`MIN_FPS`].
pub const MAX_FPS: f64 = 1000.0;

/// Run `ingest`.
pub fn run(opts: &IngestOptions) -> Result<IngestSummary> {
    if !(0.0..1.0).contains(&opts.valid_fraction) {
        return Err(Error::Usage(format!(
            "--valid-fraction must be in [0, 1), not {}",
            opts.valid_fraction
        )));
    }
    if !(opts.fps > 0.0 && opts.fps.is_finite()) {
        return Err(Error::Usage(format!(
            "--fps must be positive, not {}",
            opts.fps
        )));
    }
    // The frame grid is allocated from the recording's duration × fps: bound it.
    if !(MIN_FPS..=MAX_FPS).contains(&opts.fps) {
        return Err(Error::Usage(format!(
            "--fps must be in [{MIN_FPS}, {MAX_FPS}] (the frame grid of a resampled recording), not {}",
            opts.fps
        )));
    }
    if !(opts.max_gap > 0.0 && opts.max_gap.is_finite()) {
        return Err(Error::Usage(format!(
            "--max-gap must be a positive number of seconds, not {}",
            opts.max_gap
        )));
    }
    if opts.formats.is_empty() {
        return Err(Error::Usage(
            "--formats needs at least one of robomimic, lerobot".into(),
        ));
    }
    if opts.out.exists() && !opts.force {
        return Err(Error::Exists {
            path: opts.out.clone(),
        });
    }
    let mut notes = Vec::new();
    let planned = plan(opts, &mut notes)?;
    let staged = StagedDir::begin(&opts.out, opts.force)?;
    let root = staged.path().to_path_buf();
    let sopts = read_options(opts);
    let want_rm = opts.formats.contains(&Format::Robomimic);
    let want_lr = opts.formats.contains(&Format::Lerobot);
    let mut tasks: Vec<String> = planned.iter().map(|p| p.annotation.task.clone()).collect();
    tasks.sort();
    tasks.dedup();

    let first = planned.first().ok_or_else(|| {
        // What the inputs hold, not how the command was typed: exit 1.
        Error::input(
            opts.inputs
                .first()
                .map(PathBuf::as_path)
                .unwrap_or(Path::new(".")),
            "inputs",
            "no episodes to ingest (no ALOHA .hdf5 or ROS 2 .mcap recording found)",
        )
    })?;
    // The first episode fixes what every episode must share (joint count, streams, cameras).
    let first_ep = read_one(first, &sopts)?;
    let dof_in = match &first_ep.recording {
        // MCAP: arms come from topics; an explicit --arm names the side even for one arm
        Some(_) if first_ep.qpos.cols == 14 || opts.arm != ArmSelect::Both => 14,
        Some(_) => 7,
        None => aloha_hdf5::info(&first.file.path)?.dof,
    };
    let (joint_names, arms) = joint_names(dof_in, opts.arm);
    let layout = Layout::of(&first_ep, opts.fps, joint_names.clone());
    let mut sink = Sink {
        rm: if want_rm {
            Some(RobomimicWriter::create(
                &Dataset::at(&root).robomimic(),
                RobomimicOptions {
                    next_obs: opts.next_obs,
                    env_name: "momo_aloha".into(),
                },
            )?)
        } else {
            None
        },
        lr: if want_lr {
            let robot = if dof_in == 14 { "aloha" } else { "aloha_solo" };
            Some(LeRobotWriter::create(
                &Dataset::at(&root).lerobot(),
                layout.clone(),
                robot,
                tasks.clone(),
            )?)
        } else {
            None
        },
        entries: Vec::with_capacity(planned.len()),
        progress: crate::progress::bar(planned.len() as u64, "ingest"),
    };

    // Episodes are read + encoded in parallel and written in order while later ones are read;
    // one more in flight than there are workers keeps them all busy while one is written.
    let prepare = |idx: usize, ep: Episode| -> Item {
        let prepared = want_lr.then(|| {
            let ti = tasks
                .iter()
                .position(|t| *t == ep.annotation.task)
                .expect("task listed");
            lerobot::prepare(&layout, &ep, idx, ti)
        });
        (idx, ep, prepared)
    };
    let workers = rayon::current_num_threads().max(1);
    let first_item = std::sync::Mutex::new(Some(prepare(0, first_ep)));
    stream_in_order(
        0,
        planned.len(),
        workers,
        workers + 1,
        |idx| {
            if idx == 0 {
                let mut first = first_item.lock().unwrap_or_else(|e| e.into_inner());
                return Ok(first.take().expect("episode 0 is read once"));
            }
            let p = &planned[idx];
            let ep = read_one(p, &sopts)?;
            layout.check(&ep, &p.file.path)?;
            Ok(prepare(idx, ep))
        },
        |item| sink.write(item, &planned),
    )?;
    let Sink {
        rm,
        lr,
        entries,
        progress,
    } = sink;
    progress.finish_and_clear();

    // Filter keys.
    let mut masks: BTreeMap<String, Vec<String>> = BTreeMap::new();
    masks.insert("train".into(), vec![]);
    masks.insert("valid".into(), vec![]);
    for e in &entries {
        let key = e.demo_key.clone();
        masks
            .entry(e.split.as_str().into())
            .or_default()
            .push(key.clone());
        masks
            .entry(format!("task_{}", e.task))
            .or_default()
            .push(key.clone());
        if let Some(m) = e.mode {
            masks
                .entry(m.dir_name().into())
                .or_default()
                .push(key.clone());
            masks
                .entry(format!("{}_{}", e.task, m.dir_name()))
                .or_default()
                .push(key);
        }
    }
    if let Some(w) = rm {
        w.finish(&masks)?;
    }
    if let Some(w) = lr {
        w.finish()?;
    }
    let coverage = Coverage::compute(entries.iter().map(|e| (e.task.as_str(), e.mode)));
    let frames = entries.iter().map(|e| e.length).sum();
    let mut formats = opts.formats.clone();
    formats.sort();
    formats.dedup();
    let manifest = Manifest {
        schema_version: SCHEMA_VERSION,
        tool: "momo-data".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        fps: opts.fps,
        embodiment: Embodiment {
            robot: "vx300s".into(),
            arms,
            dof: joint_names.len(),
        },
        keys: layout.keys(),
        cameras: layout.cameras.clone(),
        joint_names,
        formats: formats
            .iter()
            .map(|f| {
                serde_json::to_value(f)
                    .expect("enum")
                    .as_str()
                    .expect("str")
                    .to_string()
            })
            .collect(),
        episodes: entries,
        coverage: coverage.clone(),
        provenance: vec![StageRecord {
            stage: "ingest".into(),
            tool_version: env!("CARGO_PKG_VERSION").into(),
            parameters: serde_json::json!({
                "fps": opts.fps,
                "arm": opts.arm,
                "cameras": opts.cameras,
                "image_size": opts.image_size.map(|(h, w)| format!("{h}x{w}")),
                "formats": formats,
                "valid_fraction": opts.valid_fraction,
                "seed": opts.seed,
                "next_obs": opts.next_obs,
            }),
            inputs: planned.iter().map(|p| p.source.clone()).collect(),
        }],
    };
    let mpath = Dataset::at(&root).manifest_path();
    std::fs::write(
        &mpath,
        serde_json::to_string_pretty(&manifest).expect("json") + "\n",
    )
    .at(&mpath)?;
    let out = staged.commit()?;
    Ok(IngestSummary {
        out,
        episodes: manifest.episodes.len(),
        frames,
        tasks,
        coverage,
        formats,
        notes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn streamed_episodes_are_written_in_order_within_the_window() {
        let (in_flight, most) = (AtomicUsize::new(0), AtomicUsize::new(0));
        let mut written = Vec::new();
        stream_in_order(
            3,
            40,
            3,
            4,
            |i| {
                let now = in_flight.fetch_add(1, Ordering::SeqCst) + 1;
                most.fetch_max(now, Ordering::SeqCst);
                // later indices finish first now and then
                std::thread::sleep(std::time::Duration::from_micros(
                    ((i * 7919) % 13) as u64 * 100,
                ));
                Ok(i)
            },
            |i| {
                written.push(i);
                in_flight.fetch_sub(1, Ordering::SeqCst);
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(written, (3..40).collect::<Vec<_>>());
        assert!(most.load(Ordering::SeqCst) <= 4, "{:?}", most);
    }

    #[test]
    fn the_lowest_failing_episode_is_reported_and_reading_stops() {
        let read = AtomicUsize::new(0);
        let mut written = Vec::new();
        let err = stream_in_order(
            0,
            200,
            2,
            3,
            |i| {
                read.fetch_add(1, Ordering::SeqCst);
                if i == 9 || i == 10 {
                    Err(Error::Usage(format!("bad {i}")))
                } else {
                    Ok(i)
                }
            },
            |i| {
                written.push(i);
                Ok(())
            },
        )
        .unwrap_err();
        assert!(err.to_string().contains("bad 9"), "{err}");
        assert_eq!(written, (0..9).collect::<Vec<_>>());
        assert!(read.load(Ordering::SeqCst) <= 12);
        // a failing write stops it the same way
        let err = stream_in_order(0, 50, 2, 3, Ok, |i| {
            if i == 4 {
                Err(Error::Usage("disk full".into()))
            } else {
                Ok(())
            }
        })
        .unwrap_err();
        assert!(err.to_string().contains("disk full"));
    }

    #[test]
    fn inside_the_pool_episodes_stream_one_by_one() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let written = pool.install(|| {
            let mut w = Vec::new();
            stream_in_order(0, 5, 1, 2, Ok, |i| {
                w.push(i);
                Ok(())
            })
            .map(|_| w)
        });
        assert_eq!(written.unwrap(), vec![0, 1, 2, 3, 4]);
    }
}
