//! Command-line definitions (clap). The doc comments here are the `--help` text.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::ingest::Settings;
use crate::ingest::plan_file::Emit;
use crate::synth::Compress;

/// Turn robot teleoperation recordings into training-ready datasets for
/// motion-mode-conditioned imitation learning.
#[derive(Debug, Parser)]
#[command(name = "momo-data", version, about, long_about = None, after_help = "\
Examples:
  momo-data run pipelines/demo.toml                    # synth → ingest → features → pairs → train → report
  momo-data synth --out recordings --episodes 4
  momo-data ingest recordings --annotations recordings/annotations.csv --out dataset --image-size 128x128
  momo-data inspect dataset
  momo-data validate dataset")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// Options every subcommand takes.
#[derive(Debug, Args, Clone)]
pub struct Common {
    /// Print a machine-readable JSON summary on stdout.
    #[arg(long, global = true)]
    pub json: bool,
    /// Worker threads (default: all cores). Outputs are identical for any value.
    #[arg(long, short = 'j', global = true, value_name = "N")]
    pub jobs: Option<usize>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Write synthetic ALOHA-format teleoperation recordings and annotations.csv.
    #[command(after_help = "\
Examples:
  momo-data synth --out recordings                        # 6 tasks, paper coverage, 5 episodes per cell
  momo-data synth --out small --episodes 2 --image-size 48x64 --compress none
  momo-data synth --out rollouts --mode-scaler 0.1,0.5,0.9 --no-images --seed 7
  momo-data synth --out bags --format mcap --episodes 2 --image-size 120x160")]
    Synth(SynthArgs),
    /// Convert recordings into a dataset directory (Robomimic HDF5 + LeRobot v3 + momo.json).
    #[command(after_help = "\
Examples:
  momo-data ingest recordings --out dataset                     # annotations from <task>/<mode_a|mode_b>/ dirs
  momo-data ingest recordings --annotations recordings/annotations.csv --out dataset --image-size 128x128
  momo-data ingest ep0.hdf5 ep1.hdf5 --annotations labels.csv --out dataset --formats robomimic --force
  momo-data ingest bags/ --out dataset --fps 50 --max-gap 0.2          # ROS 2 MCAP, annotations from the momo metadata
  momo-data ingest run.mcap --annotations a.csv --out ds --topic camera.cam_high=/front/image_raw/compressed
  momo-data ingest bags/ --out dataset --max-gap 0.2 --split-at-gaps     # a dropout starts a new episode
  momo-data ingest recordings --out dataset --lerobot-images video        # LeRobot cameras as H.264 MP4")]
    Ingest(IngestArgs),
    /// Plan a sharded ingest: episodes, names, splits, tasks, lengths and N shard ranges → PLAN.json.
    #[command(after_help = "\
Examples:
  momo-data plan recordings --annotations recordings/annotations.csv --shards 8 --out plan.json
  for k in $(seq 0 7); do momo-data ingest --plan plan.json --shard $k/8 --out parts/part-$k; done
  momo-data merge plan.json parts --out dataset                  # byte-identical to one `ingest`
  momo-data plan bags/ --shards 100 --out plan.json --emit slurm  # + plan.slurm.sh (array + merge)")]
    Plan(PlanArgs),
    /// Merge the parts of a sharded ingest into one dataset (identical to a one-machine ingest).
    #[command(after_help = "\
Examples:
  momo-data merge plan.json parts --out dataset
  momo-data merge plan.json parts --out dataset --force --json")]
    Merge(MergeArgs),
    /// Chunk index, DCT features of joint deltas and motion metrics → DATASET/features/.
    #[command(after_help = "\
Examples:
  momo-data features dataset                         # T=100, stride 10, 16 DCT coefficients (paper)
  momo-data features dataset --dct-norm ortho --no-pad --force
  momo-data features dataset --chunk 50 --stride 5 --dct-coeffs 8 --json
  momo-data features dataset --shard 0/4 --out fparts/part-0     # one of 4 shards (any host) …
  momo-data features dataset --merge fparts                      # … merged: the same bytes")]
    Features(FeaturesArgs),
    /// Same-task, opposite-mode swap donors for every chunk → DATASET/features/swap_pairs.parquet.
    #[command(after_help = "\
Examples:
  momo-data pair-swaps dataset                       # DTW matching, one donor per chunk
  momo-data pair-swaps dataset --strategy phase --donors 3 --force
  momo-data pair-swaps dataset --band 0.2 --seed 7 --json
  momo-data pair-swaps dataset --shard 1/3 --out pparts/part-1   # tasks balanced on DTW cost
  momo-data pair-swaps dataset --merge pparts")]
    PairSwaps(PairSwapsArgs),
    /// Train a tokenizer on a dataset: the built-in `rvq` or an external trainer (SPEC.toml)
    /// speaking the JSON-lines protocol → RUN/ (manifest.json, events.jsonl, status.json,
    /// latents.parquet, …).
    #[command(after_help = "\
Examples:
  momo-data train dataset --out run                           # built-in rvq (residual k-means)
  momo-data train dataset --encode rollouts_ds --out run      # + rollout latents for report
  momo-data train dataset --set spatial_levels=64,256 --set iterations=5 --out run --force
  momo-data train dataset --trainer pipelines/trainers/example.toml --set codebook=32 --out r2

Protocol: RUN/manifest.json lists the dataset, features and pairs paths, parameters, seed and
output directory; the trainer finds it through $MOMO_MANIFEST and prints JSON lines on stdout:
  {\"type\":\"progress\",\"step\":3,\"total\":10,\"metrics\":{\"loss\":0.1}}
  {\"type\":\"log\",\"message\":\"...\"}
  {\"type\":\"artifact\",\"kind\":\"latents\",\"path\":\"latents.parquet\"}
Artifacts are checked (latents: schemas/latents.table.json). A trainer that fails, times out or
writes a malformed artifact leaves RUN/status.json marked failed; exit 1.")]
    Train(TrainArgs),
    /// Run a staged pipeline (synth → ingest → features → pair-swaps → train → report),
    /// skipping every stage whose inputs and parameters did not change.
    #[command(after_help = "\
Examples:
  momo-data run pipelines/demo.toml                      # outputs under the current directory
  momo-data run pipelines/demo.toml --workdir /tmp/demo  # relative paths resolve there
  momo-data run pipelines/demo.toml --force tokenizer    # re-run one stage
  momo-data run pipelines/demo.toml --check              # validate the file only
  momo-data run pipelines/demo.toml --dry-run            # which stages would run

Each [stage.NAME] table has `run = \"COMMAND\"` and that command's options (keys are the long
flags, `_` or `-`; positionals by name: inputs, dataset, eval_dataset). \"@NAME\" or
\"@NAME/sub/path\" refers to another stage's output and orders the stages.")]
    Run(RunArgs),
    /// Evaluation report of rollouts: per-(task, s) metrics, Spearman table, transfer cells,
    /// latent PCA maps, ratings and trajectories → DIR/index.html, report.md, report.json.
    #[command(after_help = "\
Examples:
  momo-data report rollouts_ds --out report                       # metrics, Spearman, trajectories
  momo-data report rollouts_ds --train dataset --out report        # + transfer cells from the training coverage
  momo-data report rollouts_ds --train dataset --latents run/latents.parquet \\
      --ratings ratings.csv --out report --force
  momo-data report rollouts_ds --out report --formats json --json

Rollouts are an ingested dataset (annotations: episode,task,mode_scaler[,segment_start,segment_end]).
Ratings CSV: rater,rollout,style_adhesion,task_completion (0-10; rollout as in the annotations).
Segments CSV: episode,segment_start,segment_end (frames, [start, end); several rows per episode).
Latents Parquet: id, source (train|rollout), task, mode_scaler, z_sp and/or z_te (float lists);
layout in schemas/latents.table.json.")]
    Report(ReportArgs),
    /// Summarize an ALOHA episode, an MCAP recording, a Robomimic file, a dataset directory or
    /// a training run.
    #[command(after_help = "\
Examples:
  momo-data inspect recordings/pick/mode_a/episode_0.hdf5
  momo-data inspect dataset/robomimic.hdf5
  momo-data inspect dataset --json
  momo-data inspect run                         # a training run: state, artifacts, last progress")]
    Inspect(InspectArgs),
    /// Check a dataset directory against its contracts; lists every violation, exit 1 if any.
    #[command(after_help = "\
Examples:
  momo-data validate dataset
  momo-data validate dataset --json")]
    Validate(ValidateArgs),
    /// Write the JSON Schemas generated from the Rust types (maintainers: refresh schemas/).
    #[command(hide = true)]
    Schemas(SchemasArgs),
    /// Run the report's statistics or the trainer's k-means on JSON input (tests:
    /// `stats spearman|kmeans CASES.json`).
    #[command(hide = true)]
    Stats(StatsArgs),
}

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output directory (must not exist unless --force).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Comma-separated tasks (default: pick,pour,look,avoid,highfive,push).
    #[arg(long, value_delimiter = ',')]
    pub tasks: Option<Vec<String>>,
    /// Episodes per task–mode cell.
    #[arg(long, default_value_t = 5)]
    pub episodes: usize,
    /// Joint vector width: 7 (one arm) or 14 (two arms, ALOHA layout).
    #[arg(long, default_value_t = 7)]
    pub dof: usize,
    /// Comma-separated camera names.
    #[arg(long, value_delimiter = ',', default_value = "cam_high,cam_left_wrist")]
    pub cameras: Vec<String>,
    /// Image size HxW.
    #[arg(long, value_name = "HxW", default_value = "480x640", value_parser = parse_size)]
    pub image_size: (usize, usize),
    /// Write no images at all.
    #[arg(long, conflicts_with = "image_size")]
    pub no_images: bool,
    /// Image storage: JPEG-compressed (Interbotix default) or raw frames.
    #[arg(long, value_enum, default_value_t = Compress::Jpeg)]
    pub compress: Compress,
    /// Recording format: ALOHA episode HDF5, or ROS 2 MCAP (JointState at 100 Hz with jittered
    /// stamps, cameras at 30 Hz as Image or CompressedImage, a `momo` metadata record).
    #[arg(long, value_enum, default_value_t = crate::synth::RecordingFormat::Aloha)]
    pub format: crate::synth::RecordingFormat,
    /// Write every task at each of these motion-mode scalers s in [0, 1] (rollout-style sets,
    /// e.g. 0.1,0.5,0.9) instead of the paper's task × mode coverage.
    #[arg(long, value_name = "S", value_delimiter = ',')]
    pub mode_scaler: Vec<f64>,
    /// Fixed episode duration in seconds (default: 20 s in Mode A down to 16 s in Mode B).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Random seed; the same seed gives byte-identical files.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Replace an existing output directory.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub common: Common,
}

#[derive(Debug, Args)]
pub struct IngestArgs {
    /// Recording files or directories (searched recursively for .hdf5/.h5 and .mcap).
    #[arg(value_name = "INPUT", required_unless_present = "plan")]
    pub inputs: Vec<PathBuf>,
    /// Output dataset directory (must not exist unless --force); with --shard, the part
    /// directory PARTS/part-K.
    #[arg(long, value_name = "DATASET")]
    pub out: PathBuf,
    #[command(flatten)]
    pub settings: Settings,
    /// Ingest one shard of a plan written by `momo-data plan` (inputs and options come from
    /// the plan); needs --shard.
    #[arg(long, value_name = "PLAN.json", requires = "shard")]
    pub plan: Option<PathBuf>,
    /// Which shard of --plan: K/N with K in 0..N (Slurm's $SLURM_ARRAY_TASK_ID/N).
    #[arg(long, value_name = "K/N", requires = "plan", value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// Replace an existing output directory.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub common: Common,
}

/// `--shard K/N --out PARTS/part-K` and `--merge PARTS` of `features` and `pair-swaps`.
#[derive(Debug, Args)]
pub struct StageShardArgs {
    /// Compute one shard: K/N with K in 0..N (features: 256-episode batches balanced on
    /// frames; pair-swaps: tasks balanced on estimated DTW cost); then `--merge` the parts.
    #[arg(long, value_name = "K/N", value_parser = parse_shard, requires = "out", conflicts_with = "merge")]
    pub shard: Option<(usize, usize)>,
    /// With --shard: the part directory to write (PARTS/part-K).
    #[arg(long, value_name = "DIR", requires = "shard")]
    pub out: Option<PathBuf>,
    /// Merge the parts under PARTS (part-0 … part-(N-1)) into the dataset; give the same
    /// options as the shards.
    #[arg(long, value_name = "PARTS")]
    pub merge: Option<PathBuf>,
}

/// Parse `--shard K/N`.
fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| format!("{s:?} is not K/N (e.g. 0/4)"))?;
    let k: usize = k
        .trim()
        .parse()
        .map_err(|_| format!("{s:?}: K is not a number"))?;
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("{s:?}: N is not a number"))?;
    if n == 0 || k >= n {
        return Err(format!("{s:?}: K must be in 0..N (0-based)"));
    }
    Ok((k, n))
}

#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Recording files or directories, as for `ingest`.
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    /// The plan file to write.
    #[arg(long, value_name = "PLAN.json")]
    pub out: PathBuf,
    /// Number of shards (contiguous episode ranges balanced on input bytes).
    #[arg(long, value_name = "N")]
    pub shards: usize,
    #[command(flatten)]
    pub settings: Settings,
    /// Also write the recipe of a job engine beside the plan (slurm: PLAN.slurm.sh, the shard
    /// job array and the merge after it).
    #[arg(long, value_enum)]
    pub emit: Option<Emit>,
    /// With --emit: where the shards write their parts (default: parts/ beside the plan).
    #[arg(long, value_name = "DIR")]
    pub parts: Option<PathBuf>,
    /// With --emit: where the merge writes the dataset (default: dataset/ beside the plan).
    #[arg(long, value_name = "DIR")]
    pub dataset: Option<PathBuf>,
    /// Replace an existing plan file.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub common: Common,
}

#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The plan the parts were ingested from.
    #[arg(value_name = "PLAN.json")]
    pub plan: PathBuf,
    /// The directory holding part-0 … part-(N-1).
    #[arg(value_name = "PARTS")]
    pub parts: PathBuf,
    /// Output dataset directory (must not exist unless --force).
    #[arg(long, value_name = "DATASET")]
    pub out: PathBuf,
    /// Replace an existing dataset.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub common: Common,
}

#[derive(Debug, Args)]
pub struct FeaturesArgs {
    /// A dataset directory written by `ingest`.
    pub dataset: PathBuf,
    #[command(flatten)]
    pub options: crate::features::ChunkOptions,
    #[command(flatten)]
    pub sharding: StageShardArgs,
    /// Replace existing features (and the swap pairs built on them).
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub common: Common,
}

#[derive(Debug, Args)]
pub struct PairSwapsArgs {
    /// A dataset directory with `features/` (run `momo-data features` first).
    pub dataset: PathBuf,
    #[command(flatten)]
    pub params: crate::pairing::donors::PairParams,
    #[command(flatten)]
    pub sharding: StageShardArgs,
    /// Replace existing swap pairs.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub common: Common,
}

/// Parse `--topic ROLE=TOPIC`.
pub(crate) fn parse_topic(s: &str) -> Result<(String, String), String> {
    let (role, topic) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?} is not ROLE=TOPIC"))?;
    if crate::sources::mcap::Role::parse(role).is_none() {
        return Err(format!(
            "unknown role {role:?} (follower_left, follower_right, leader_left, leader_right, camera.<name>)"
        ));
    }
    Ok((role.to_string(), topic.to_string()))
}

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The ingested rollouts to evaluate (a dataset directory).
    pub eval_dataset: PathBuf,
    /// Output directory (must not exist unless --force).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The training dataset (directory or its momo.json): its coverage marks transfer cells.
    #[arg(long, value_name = "DATASET")]
    pub train: Option<PathBuf>,
    /// Latents Parquet file(s) from the trainer; PCA per stream, fitted on the train rows.
    #[arg(long, value_name = "FILE", num_args = 1..)]
    pub latents: Vec<PathBuf>,
    /// Human ratings CSV: rater,rollout,style_adhesion,task_completion.
    #[arg(long, value_name = "CSV")]
    pub ratings: Option<PathBuf>,
    /// Evaluation segments CSV: episode,segment_start,segment_end (overrides the annotations').
    #[arg(long, value_name = "CSV")]
    pub segments: Option<PathBuf>,
    /// Renderings to write.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "html,md,json"
    )]
    pub formats: Vec<crate::commands::report::Format>,
    /// PCA solver: exact up to 1000 features (or rows), randomized above, unless forced.
    #[arg(long, value_enum, default_value_t = crate::analysis::pca::Solver::Auto)]
    pub pca_solver: crate::analysis::pca::Solver,
    /// Seed of the randomized PCA's starting subspace.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Joint speed (rad/s) below which a step counts as a pause.
    #[arg(long, default_value_t = 0.05)]
    pub pause_threshold: f64,
    /// Replace an existing output directory.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub common: Common,
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The training dataset (after `features`; `pair-swaps` optional).
    pub dataset: PathBuf,
    /// `rvq` (built in) or a trainer spec file (*.toml).
    #[arg(long, value_name = "rvq|SPEC.toml", default_value = "rvq")]
    pub trainer: String,
    /// The run directory (must not exist unless --force).
    #[arg(long, value_name = "RUN")]
    pub out: PathBuf,
    /// Also encode this dataset's chunks (rollouts, `source = rollout`) for `report --latents`.
    #[arg(long, value_name = "EVAL_DATASET")]
    pub encode: Option<PathBuf>,
    /// Override a trainer parameter, KEY=VALUE (TOML value; lists also as a,b,c).
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_set)]
    pub set: Vec<(String, String)>,
    /// Seed passed to the trainer.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Stop the trainer after this many seconds (overrides the spec's timeout_s).
    #[arg(long, value_name = "SECONDS")]
    pub timeout: Option<f64>,
    /// Replace an existing run directory.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub common: Common,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The pipeline file.
    pub pipeline: PathBuf,
    /// Directory relative paths in the file resolve against (default: the current directory).
    #[arg(long, value_name = "DIR")]
    pub workdir: Option<PathBuf>,
    /// Re-run these stages even if they are up to date (comma-separated stage names).
    #[arg(long, value_name = "STAGE", value_delimiter = ',')]
    pub force: Vec<String>,
    /// Only validate the pipeline file.
    #[arg(long)]
    pub check: bool,
    /// Show which stages would run, without running them.
    #[arg(long, conflicts_with = "check")]
    pub dry_run: bool,
    #[command(flatten)]
    pub common: Common,
}

fn parse_set(s: &str) -> Result<(String, String), String> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?} is not KEY=VALUE"))?;
    if k.trim().is_empty() {
        return Err(format!("{s:?}: empty key"));
    }
    Ok((k.trim().to_string(), v.to_string()))
}

#[derive(Debug, Args)]
pub struct StatsArgs {
    /// `spearman` or `kmeans`.
    pub what: String,
    /// A JSON array of cases: {"x": [...], "y": [...]} (spearman) or {"x": [[...]], "init":
    /// [[...]], "iterations": N} (kmeans).
    pub input: PathBuf,
    #[command(flatten)]
    pub common: Common,
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// An ALOHA episode or MCAP file, a Robomimic HDF5 file, a dataset or training-run directory.
    pub path: PathBuf,
    #[command(flatten)]
    pub common: Common,
}

#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// A dataset directory written by `ingest`.
    pub dataset: PathBuf,
    #[command(flatten)]
    pub common: Common,
}

#[derive(Debug, Args)]
pub struct SchemasArgs {
    /// Directory to write the schemas into.
    #[arg(long, default_value = "schemas")]
    pub out: PathBuf,
    /// Only check that the files there are up to date; exit 1 if not.
    #[arg(long)]
    pub check: bool,
    #[command(flatten)]
    pub common: Common,
}

fn parse_size(s: &str) -> Result<(usize, usize), String> {
    crate::imaging::parse_size(s)
}

impl Command {
    /// The options every command takes.
    pub fn common(&self) -> &Common {
        match self {
            Command::Synth(a) => &a.common,
            Command::Ingest(a) => &a.common,
            Command::Plan(a) => &a.common,
            Command::Merge(a) => &a.common,
            Command::Features(a) => &a.common,
            Command::PairSwaps(a) => &a.common,
            Command::Train(a) => &a.common,
            Command::Run(a) => &a.common,
            Command::Inspect(a) => &a.common,
            Command::Report(a) => &a.common,
            Command::Stats(a) => &a.common,
            Command::Validate(a) => &a.common,
            Command::Schemas(a) => &a.common,
        }
    }

    /// The subcommand's name, as typed.
    pub fn name(&self) -> &'static str {
        match self {
            Command::Synth(_) => "synth",
            Command::Ingest(_) => "ingest",
            Command::Plan(_) => "plan",
            Command::Merge(_) => "merge",
            Command::Features(_) => "features",
            Command::PairSwaps(_) => "pair-swaps",
            Command::Train(_) => "train",
            Command::Run(_) => "run",
            Command::Inspect(_) => "inspect",
            Command::Report(_) => "report",
            Command::Stats(_) => "stats",
            Command::Validate(_) => "validate",
            Command::Schemas(_) => "schemas",
        }
    }
}
