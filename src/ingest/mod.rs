//! Ingest: recordings + annotations → dataset directory (Robomimic HDF5, LeRobot v3,
//! `momo.json`), on one machine or in shards.
//!
//! - [`plan`] decides what the dataset will hold (episodes, names, splits, tasks, shape).
//! - [`run`] is one-machine `ingest`: plan, then stream every episode through the writers.
//! - [`plan_file`] is `momo-data plan`: the same plan plus lengths and shard ranges, on disk.
//! - [`shard`] is `ingest --plan P --shard K/N`: one range of the plan as a part directory.
//! - [`merge`] is `momo-data merge`: the parts, checked, through the same writers in global
//!   order, so the dataset is byte-identical to the one-machine run's; [`adopt`] is its
//!   `--adopt` mode, which moves the parts' files into the dataset instead.
//!
//! Episodes stream through (`stream`): read and encoded in parallel, written in order, so
//! memory is bounded and bytes do not depend on the thread count.

pub mod adopt;
pub mod merge;
pub mod plan;
pub mod plan_file;
pub mod shard;
mod stream;
mod writers;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::fsutil::StagedDir;
use crate::manifest::Coverage;
use crate::sinks::lerobot::Images;
use crate::sinks::lerobot::videos::VIDEO_FILE_SIZE_MB;
use crate::sources::aloha_hdf5::ArmSelect;
pub use plan::{Planned, Shape};
pub(crate) use stream::stream_in_order;
use writers::Writers;

/// Output formats of `ingest`.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    clap::ValueEnum,
    Serialize,
    Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Robomimic,
    Lerobot,
}

/// How recordings become a dataset: every ingest option but the inputs and the output (what a
/// plan file records, and what `plan` and `ingest` share on the command line).
#[derive(Debug, Clone, PartialEq, clap::Args, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Annotations CSV: episode,task[,mode][,mode_scaler][,split] (episode relative to the CSV).
    #[arg(long, value_name = "CSV")]
    pub annotations: Option<PathBuf>,
    /// Frame rate of the recordings.
    #[arg(long, default_value_t = 50.0)]
    pub fps: f64,
    /// Which arm(s) of 14-dof recordings to keep.
    #[arg(long, value_enum, default_value_t = ArmSelect::Both)]
    pub arm: ArmSelect,
    /// Comma-separated cameras to keep (default: all).
    #[arg(long, value_delimiter = ',')]
    pub cameras: Option<Vec<String>>,
    /// Resize images to HxW (area averaging when shrinking).
    #[arg(long, value_name = "HxW", value_parser = crate::imaging::parse_size)]
    pub image_size: Option<(usize, usize)>,
    /// Comma-separated output formats.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "robomimic,lerobot"
    )]
    pub formats: Vec<Format>,
    /// Fraction of each task × mode cell put in the `valid` split.
    #[arg(long, default_value_t = 0.1)]
    pub valid_fraction: f64,
    /// Seed of the validation split.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also write robomimic `next_obs/` (needed by robomimic's default hdf5_load_next_obs=True).
    #[arg(long)]
    pub next_obs: bool,
    /// MCAP: a required topic silent for longer than this many seconds inside the episode is
    /// an error (never bridged by interpolation).
    #[arg(long, value_name = "SECONDS", default_value_t = 0.25)]
    pub max_gap: f64,
    /// MCAP: map a topic to a role, ROLE=TOPIC; roles follower_left, follower_right,
    /// leader_left, leader_right, camera.<name> (default: the ALOHA ROS 2 topic names).
    #[arg(long = "topic", value_name = "ROLE=TOPIC", value_parser = crate::sources::mcap::parse_topic)]
    pub topics: Vec<(String, String)>,
    /// MCAP: split a recording at every gap longer than --max-gap into episodes NAME#0,
    /// NAME#1, … (parts shorter than 1 s are left out, and said so) instead of failing.
    #[arg(long)]
    pub split_at_gaps: bool,
    /// LeRobot: store cameras as lossless PNG in the data files, or as H.264 MP4 video files
    /// (LeRobot's recording default; lossy, a dataset ~12x smaller in BENCHMARKS.md; needs a
    /// whole-number --fps and even image sizes of at least 16).
    #[arg(long, value_enum, value_name = "HOW", default_value_t = Images::Png)]
    #[serde(default)]
    pub lerobot_images: Images,
    /// LeRobot video: start a camera's next video file when the episode would take the
    /// current one to this size (LeRobot's `video_files_size_in_mb`).
    #[arg(long, value_name = "MB", default_value_t = VIDEO_FILE_SIZE_MB)]
    #[serde(default = "default_video_file_mb")]
    pub lerobot_video_file_mb: f64,
}

fn default_video_file_mb() -> f64 {
    VIDEO_FILE_SIZE_MB
}

impl Settings {
    /// The settings the command line gives when no option is passed.
    pub fn defaults() -> Settings {
        use clap::{Args, FromArgMatches};
        let cmd = Settings::augment_args(clap::Command::new("defaults"));
        let m = cmd
            .try_get_matches_from(["defaults"])
            .expect("defaults parse");
        Settings::from_arg_matches(&m).expect("defaults parse")
    }

    /// The formats asked for, sorted, once each.
    pub fn formats(&self) -> Vec<Format> {
        let mut f = self.formats.clone();
        f.sort();
        f.dedup();
        f
    }

    /// Refuse settings no dataset can be made with (before any input is read).
    pub fn check(&self) -> Result<()> {
        if !(0.0..1.0).contains(&self.valid_fraction) {
            return Err(Error::Usage(format!(
                "--valid-fraction must be in [0, 1), not {}",
                self.valid_fraction
            )));
        }
        if !(self.fps > 0.0 && self.fps.is_finite()) {
            return Err(Error::Usage(format!(
                "--fps must be positive, not {}",
                self.fps
            )));
        }
        // The frame grid is allocated from the recording's duration × fps: bound it.
        if !(MIN_FPS..=MAX_FPS).contains(&self.fps) {
            return Err(Error::Usage(format!(
                "--fps must be in [{MIN_FPS}, {MAX_FPS}] (the frame grid of a resampled recording), not {}",
                self.fps
            )));
        }
        if !(self.max_gap > 0.0 && self.max_gap.is_finite()) {
            return Err(Error::Usage(format!(
                "--max-gap must be a positive number of seconds, not {}",
                self.max_gap
            )));
        }
        if self.lerobot_images == Images::Video && self.fps.fract() != 0.0 {
            return Err(Error::Usage(format!(
                "--lerobot-images video needs a whole-number --fps (LeRobot's video timing), not {}",
                self.fps
            )));
        }
        if !(self.lerobot_video_file_mb > 0.0 && self.lerobot_video_file_mb.is_finite()) {
            return Err(Error::Usage(format!(
                "--lerobot-video-file-mb must be a positive size, not {}",
                self.lerobot_video_file_mb
            )));
        }
        if self.formats.is_empty() {
            return Err(Error::Usage(
                "--formats needs at least one of robomimic, lerobot".into(),
            ));
        }
        Ok(())
    }

    /// The `parameters` of ingest's provenance record in momo.json: every setting that shapes
    /// the data (the annotations file is listed among the inputs).
    fn provenance(&self) -> serde_json::Value {
        let topics: std::collections::BTreeMap<&str, &str> = self
            .topics
            .iter()
            .map(|(r, t)| (r.as_str(), t.as_str()))
            .collect();
        serde_json::json!({
            "fps": self.fps,
            "arm": self.arm,
            "cameras": self.cameras,
            "image_size": self.image_size.map(|(h, w)| format!("{h}x{w}")),
            "formats": self.formats(),
            "valid_fraction": self.valid_fraction,
            "seed": self.seed,
            "next_obs": self.next_obs,
            "max_gap": self.max_gap,
            "topics": topics,
            "split_at_gaps": self.split_at_gaps,
            "lerobot_images": self.lerobot_images,
            "lerobot_video_file_mb": self.lerobot_video_file_mb,
        })
    }
}

/// Everything one-machine `ingest` needs: the `momo-data ingest` options (the doc comments are
/// the `--help` text). [`IngestOptions::new`] gives the command line's defaults.
#[derive(Debug, Clone, clap::Args)]
pub struct IngestOptions {
    /// Recording files or directories (searched recursively for .hdf5/.h5 and .mcap).
    #[arg(value_name = "INPUT", required_unless_present = "plan")]
    pub inputs: Vec<PathBuf>,
    /// Output dataset directory (must not exist unless --force); with --shard, the part
    /// directory PARTS/part-K.
    #[arg(long, value_name = "DATASET")]
    pub out: PathBuf,
    #[command(flatten)]
    pub settings: Settings,
    /// Replace an existing output directory.
    #[arg(long)]
    pub force: bool,
}

impl IngestOptions {
    /// Ingest `inputs` into `out` with the command line's defaults.
    pub fn new(inputs: Vec<PathBuf>, out: impl Into<PathBuf>) -> IngestOptions {
        IngestOptions {
            inputs,
            out: out.into(),
            settings: Settings::defaults(),
            force: false,
        }
    }
}

/// What `ingest` (or `merge`) wrote (the `--json` summary).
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

impl IngestSummary {
    /// The summary of the dataset at `out` whose manifest is `m` (what was written earlier).
    pub fn of_manifest(out: PathBuf, m: &crate::manifest::Manifest) -> IngestSummary {
        let mut tasks: Vec<String> = m.episodes.iter().map(|e| e.task.clone()).collect();
        tasks.sort();
        tasks.dedup();
        IngestSummary {
            out,
            episodes: m.episodes.len(),
            frames: m.episodes.iter().map(|e| e.length).sum(),
            tasks,
            coverage: m.coverage.clone(),
            formats: m
                .formats
                .iter()
                .filter_map(|f| serde_json::from_value(serde_json::json!(f)).ok())
                .collect(),
            notes: Vec::new(),
        }
    }
}

/// Parts of a recording split at its gaps that are shorter than this (s) are left out.
pub const MIN_PART_S: f64 = 1.0;

/// The lowest and highest `--fps` ingest resamples to (control loops run at 10 Hz – 1 kHz).
pub const MIN_FPS: f64 = 0.1;
/// See [`MIN_FPS`].
pub const MAX_FPS: f64 = 1000.0;

/// Run one-machine `ingest`.
pub fn run(opts: &IngestOptions) -> Result<IngestSummary> {
    let s = &opts.settings;
    s.check()?;
    if opts.out.exists() && !opts.force {
        return Err(Error::Exists {
            path: opts.out.clone(),
        });
    }
    let mut notes = Vec::new();
    let planned = plan::plan_episodes(&opts.inputs, s, &mut notes)?;
    let first = planned
        .first()
        .ok_or_else(|| plan::no_episodes(&opts.inputs))?;
    let staged = StagedDir::begin(&opts.out, opts.force)?;
    let sopts = plan::source_options(s);
    let tasks = plan::tasks_of(&planned);
    // The first episode fixes what every episode must share (joint count, streams, cameras).
    let first_ep = plan::read_one(first, &sopts)?;
    let shape = plan::shape_of(first, &first_ep, s)?;
    let ctx = writers::Context {
        settings: s,
        shape: &shape,
        tasks: &tasks,
        planned: &planned,
    };
    let mut w = Writers::create(staged.path(), &ctx, 0, planned.len())?;

    // Episodes are read + encoded in parallel and written in order while later ones are read;
    // one more in flight than there are workers keeps them all busy while one is written.
    let workers = rayon::current_num_threads().max(1);
    // Episode 0 was read to learn the shape; its encoding (the costly part for LeRobot) runs
    // in the stream, beside the reading of the episodes after it, not before them.
    let first_ep = std::sync::Mutex::new(Some(first_ep));
    stream_in_order(
        0,
        planned.len(),
        workers,
        workers + 1,
        |idx| {
            if idx == 0 {
                let first = first_ep.lock().unwrap_or_else(|e| e.into_inner()).take();
                return ctx.prepare(0, first.expect("episode 0 is read once"));
            }
            let p = &planned[idx];
            let ep = plan::read_one(p, &sopts)?;
            shape.layout.check(&ep, &p.path)?;
            ctx.prepare(idx, ep)
        },
        |item| w.write_read(item, &ctx),
    )?;
    let summary = w.finish_dataset(&ctx, opts.out.clone(), notes)?;
    staged.commit()?;
    Ok(summary)
}
