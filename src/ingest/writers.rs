//! The writers of one ingest output, fed episodes in global index order: a dataset
//! (Robomimic file, LeRobot dataset, masks, `momo.json`), or a shard's part (the same files
//! for its range, without the dataset-wide metadata). One-machine ingest, shard ingest and
//! merge all write through here, which is why their bytes agree.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::plan::{Planned, Shape};
use super::{Format, IngestSummary, Settings};
use crate::dataset::Dataset;
use crate::episode::Episode;
use crate::error::{IoContext, Result};
use crate::manifest::{Coverage, Embodiment, EpisodeEntry, Manifest, SCHEMA_VERSION, StageRecord};
use crate::sinks::lerobot::{self, LeRobotWriter, PartEpisode, PreparedEpisode};
use crate::sinks::robomimic::{RobomimicOptions, RobomimicWriter};

/// An episode read and (for LeRobot) encoded: `(global index, episode, LeRobot columns)`.
pub(crate) type Item = (usize, Episode, Option<PreparedEpisode>);

/// What every writer of one ingest needs to know about the whole dataset.
pub(crate) struct Context<'a> {
    pub settings: &'a Settings,
    pub shape: &'a Shape,
    pub tasks: &'a [String],
    /// Every planned episode of the dataset, in global order.
    pub planned: &'a [Planned],
}

impl Context<'_> {
    fn wants(&self, f: Format) -> bool {
        self.settings.formats.contains(&f)
    }

    /// Start the LeRobot dataset of `ds` for this ingest's layout, tasks and camera storage.
    pub fn lerobot_writer(&self, ds: &Dataset) -> Result<LeRobotWriter> {
        LeRobotWriter::create(
            &ds.lerobot(),
            self.shape.layout.clone(),
            self.shape.robot_type(),
            self.tasks.to_vec(),
            lerobot::CameraStorage {
                images: self.settings.lerobot_images,
                video_file_mb: self.settings.lerobot_video_file_mb,
            },
        )
    }

    /// Encode `ep` (global index `idx`) for the sinks: the CPU-heavy part, done in parallel.
    pub fn prepare(&self, idx: usize, ep: Episode) -> Result<Item> {
        let prepared = self
            .wants(Format::Lerobot)
            .then(|| {
                let ti = self
                    .tasks
                    .iter()
                    .position(|t| *t == ep.annotation.task)
                    .expect("task listed");
                let images = self.settings.lerobot_images;
                lerobot::prepare(&self.shape.layout, images, &ep, idx, ti)
            })
            .transpose()?;
        Ok((idx, ep, prepared))
    }
}

/// The open writers of one output.
pub(crate) struct Writers {
    root: PathBuf,
    rm: Option<RobomimicWriter>,
    lr: Option<LeRobotWriter>,
    entries: Vec<EpisodeEntry>,
    /// Global index of the first episode written here.
    first: usize,
    progress: indicatif::ProgressBar,
}

impl Writers {
    /// Open the writers under `root` for `count` episodes, the first of which starts at
    /// global frame `first_frame` (0 for a dataset).
    pub fn create(root: &Path, ctx: &Context, first_frame: u64, count: usize) -> Result<Writers> {
        let ds = Dataset::at(root);
        let rm = if ctx.wants(Format::Robomimic) {
            Some(RobomimicWriter::create(
                &ds.robomimic(),
                RobomimicOptions {
                    // A part's file holds what the dataset's will (next_obs too), so that
                    // `merge --adopt` can make it a file of the dataset as it is; the copying
                    // merge reads obs only and writes next_obs as ingest does.
                    next_obs: ctx.settings.next_obs,
                    env_name: ENV_NAME.into(),
                },
            )?)
        } else {
            None
        };
        let lr = if ctx.wants(Format::Lerobot) {
            let mut w = ctx.lerobot_writer(&ds)?;
            w.start_at(first_frame);
            Some(w)
        } else {
            None
        };
        Ok(Writers {
            root: root.to_path_buf(),
            rm,
            lr,
            entries: Vec::with_capacity(count),
            first: 0,
            progress: crate::progress::bar(count as u64, "ingest"),
        })
    }

    /// Number the first episode written here `first` (a part's range start).
    pub fn first_episode(mut self, first: usize) -> Self {
        self.first = first;
        self
    }

    /// Write one episode read from its recording (the next in global order) to every sink,
    /// and list it.
    pub fn write_read(&mut self, (idx, ep, prepared): Item, ctx: &Context) -> Result<()> {
        let a = &ep.annotation;
        let entry = EpisodeEntry {
            index: idx,
            demo_key: format!("demo_{idx}"),
            source: ep.source.clone(),
            source_sha256: ep.source_sha256.clone(),
            task: a.task.clone(),
            mode: a.mode,
            mode_scaler: a.mode_scaler,
            length: ep.len(),
            split: ctx.planned[idx].split,
            segment: a.segment.map(|(s, e)| [s, e]),
            recording: ep.recording.clone(),
        };
        self.write(entry, Some(ep), prepared)
    }

    /// Write one episode given as its momo.json entry, its Robomimic episode (when that
    /// format is written; its frames are handed to the file, not copied) and its LeRobot
    /// columns (when that one is).
    pub fn write(
        &mut self,
        entry: EpisodeEntry,
        ep: Option<Episode>,
        prepared: Option<PreparedEpisode>,
    ) -> Result<()> {
        debug_assert_eq!(entry.index, self.first + self.entries.len());
        crate::interrupt::check()?;
        let rm = self.rm.as_mut().zip(ep);
        let lr = self.lr.as_mut().zip(prepared);
        match (rm, lr) {
            // Two files with nothing in common: written at once, so the writer's turn per
            // episode is the longer of the two, not their sum (the Robomimic append mostly
            // waits for the disk, the LeRobot one assembles a row group). The Robomimic
            // error is reported first, as when they were written one after the other.
            (Some((rw, ep)), Some((lw, p))) => {
                let index = entry.index;
                let (r, l) = std::thread::scope(|s| {
                    let r = s.spawn(move || rw.write_demo(index, ep));
                    let l = lw.write_episode(p);
                    (r.join(), l)
                });
                r.unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
                l?;
            }
            (Some((rw, ep)), None) => rw.write_demo(entry.index, ep)?,
            (None, Some((lw, p))) => lw.write_episode(p)?,
            (None, None) => {}
        }
        self.entries.push(entry);
        self.progress.inc(1);
        Ok(())
    }

    /// Close a part: the Robomimic file without masks, the LeRobot data files; returns the
    /// entries and the LeRobot per-episode rows (with their statistics).
    pub fn finish_part(self) -> Result<(Vec<EpisodeEntry>, Vec<PartEpisode>)> {
        self.progress.finish_and_clear();
        if let Some(w) = self.rm {
            w.finish(&BTreeMap::new())?;
        }
        let rows = match self.lr {
            Some(w) => w.finish_part()?,
            None => Vec::new(),
        };
        Ok((self.entries, rows))
    }

    /// Close a dataset: filter keys, the formats' metadata, `momo.json`.
    pub fn finish_dataset(
        self,
        ctx: &Context,
        out: PathBuf,
        notes: Vec<String>,
    ) -> Result<IngestSummary> {
        let Writers {
            root,
            rm,
            lr,
            entries,
            progress,
            ..
        } = self;
        progress.finish_and_clear();
        if let Some(w) = rm {
            w.finish(&masks(&entries))?;
        }
        if let Some(w) = lr {
            w.finish()?;
        }
        write_manifest(&root, ctx, entries, out, notes)
    }
}

/// `data.attrs["env_args"]["env_name"]` of the Robomimic file.
pub(crate) const ENV_NAME: &str = "momo_aloha";

/// Write the dataset's `momo.json` under `root` (listing `entries`, in global order) and return
/// the summary of what the dataset holds.
pub(crate) fn write_manifest(
    root: &Path,
    ctx: &Context,
    entries: Vec<EpisodeEntry>,
    out: PathBuf,
    notes: Vec<String>,
) -> Result<IngestSummary> {
    {
        let s = ctx.settings;
        let coverage = Coverage::compute(entries.iter().map(|e| (e.task.as_str(), e.mode)));
        let frames = entries.iter().map(|e| e.length).sum();
        let formats = s.formats();
        let layout = &ctx.shape.layout;
        let manifest = Manifest {
            schema_version: SCHEMA_VERSION,
            tool: "momo-data".into(),
            tool_version: env!("CARGO_PKG_VERSION").into(),
            fps: s.fps,
            embodiment: Embodiment {
                robot: "vx300s".into(),
                arms: ctx.shape.arms.clone(),
                dof: layout.joint_names.len(),
            },
            keys: layout.keys(),
            cameras: layout.cameras.clone(),
            joint_names: layout.joint_names.clone(),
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
                parameters: s.provenance(),
                inputs: ctx.planned.iter().map(|p| p.source.clone()).collect(),
            }],
        };
        let mpath = Dataset::at(root).manifest_path();
        std::fs::write(
            &mpath,
            serde_json::to_string_pretty(&manifest).expect("json") + "\n",
        )
        .at(&mpath)?;
        Ok(IngestSummary {
            out,
            episodes: manifest.episodes.len(),
            frames,
            tasks: ctx.tasks.to_vec(),
            coverage,
            formats,
            notes,
        })
    }
}

/// Robomimic filter keys: the splits, each task, each mode, each task × mode.
pub(crate) fn masks(entries: &[EpisodeEntry]) -> BTreeMap<String, Vec<String>> {
    let mut masks: BTreeMap<String, Vec<String>> = BTreeMap::new();
    masks.insert("train".into(), vec![]);
    masks.insert("valid".into(), vec![]);
    for e in entries {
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
    masks
}
