//! Command-line definitions (clap). The doc comments here are the `--help` text.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::error::Invalid;
use crate::pipeline::stage::{CommandLine, StageCommand, StageSpec};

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
    /// `--json` and `--jobs`: global, so every subcommand takes them after its name.
    #[command(flatten)]
    pub common: Common,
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
    /// Train a tokenizer on a dataset: the built-in `rvq`, the bundled MoMo model (`momo`,
    /// PyTorch) or an external trainer (SPEC.toml) speaking the JSON-lines protocol → RUN/
    /// (manifest.json, events.jsonl, status.json, latents.parquet, …).
    #[command(after_help = "\
Examples:
  momo-data train dataset --out run                           # built-in rvq (residual k-means)
  momo-data train dataset --encode rollouts_ds --out run      # + rollout latents for report
  momo-data train dataset --set spatial_levels=64,256 --set iterations=5 --out run --force
  momo-data train dataset --trainer pipelines/trainers/example.toml --set codebook=32 --out r2
  momo-data train dataset --trainer momo --encode rollouts_ds --out run   # the MoMo model (PyTorch)
  momo-data train dataset --trainer momo --set nproc=2 --set steps=2000 --out run   # torchrun, 2 processes
  momo-data train dataset --trainer trainers/momo/momo-paper.toml --out run         # the paper's sizes
  momo-data train dataset --trainer lerobot-act --set steps=2000 --out act_run      # lerobot-train's ACT
  momo-data train dataset --trainer lerobot-momo --out momo_lr   # MoMo through lerobot-train (its plugin)

Protocol: RUN/manifest.json lists the dataset, features and pairs paths, parameters, seed and
output directory; the trainer finds it through $MOMO_MANIFEST and prints JSON lines on stdout:
  {\"type\":\"progress\",\"step\":3,\"total\":10,\"metrics\":{\"loss\":0.1}}
  {\"type\":\"log\",\"message\":\"...\"}
  {\"type\":\"artifact\",\"kind\":\"latents\",\"path\":\"latents.parquet\"}
Artifacts are checked (latents: schemas/latents.table.json). A trainer that fails, times out or
writes a malformed artifact leaves RUN/status.json marked failed; exit 1.")]
    Train(TrainArgs),
    /// Closed-loop rollouts in the kinematic simulation of synth's world: the expert or a
    /// policy (the policy protocol, v1 or batched v2) at each s → ALOHA recordings + annotations.csv + rollouts.parquet.
    #[command(after_help = "\
Examples:
  momo-data rollout --policy expert --episodes 20 --no-images --out rollouts     # the upper bound
  momo-data rollout --policy momo --model run --image-size 32x32 --cameras cam_high --out rollouts
  momo-data rollout --policy lerobot --model outputs/train/act/checkpoints/last/pretrained_model \\
      --cameras cam_high --image-size 64x64 --query-every 10 --out act_rollouts   # lerobot-train's ACT
  momo-data rollout --policy my_policy.toml --tasks pick,push --mode-scaler 0.1,0.9 --query-every 10 --out r
  momo-data rollout --policy momo --model run --batch 60 --jobs 2 --out r   # 2 children, 60 episodes a query
  momo-data ingest rollouts --annotations rollouts/annotations.csv --out rollouts_ds
  momo-data report rollouts_ds --train dataset --rollouts rollouts/rollouts.parquet --out report

Policy protocol v1 (stdin / stdout of a long-lived child started from the spec's directory):
  → {\"type\":\"reset\",\"task\":\"pick\",\"mode_scaler\":0.9,\"cameras\":[...],\"image_shape\":[H,W,3],...}
  ← {\"type\":\"ready\"}
  → {\"type\":\"observe\",\"frame\":0,\"qpos\":[...],\"qvel\":[...],\"images\":[...],\"payload_bytes\":N} + N raw bytes
  ← {\"type\":\"chunk\",\"actions\":[[...], ...],\"codes_sp\":[...],\"codes_te\":[...]}
  → {\"type\":\"close\"}
Protocol v2 (a ready with \"protocol_version\":2): the batch's episodes are reset one by one,
then stepped in lockstep, one query for all of them:
  → {\"type\":\"observe_batch\",\"observations\":[{\"episode_index\":0,\"qpos\":[...],...},...],\"payload_bytes\":N}
  ← {\"type\":\"chunk_batch\",\"chunks\":[{\"episode_index\":0,\"actions\":[[...],...]},...]}
The chunks are temporally ensembled (ACT: w_i = exp(-0.01 i), i = 0 the oldest).")]
    Rollout(RolloutArgs),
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
    #[command(flatten)]
    pub options: crate::synth::SynthOptions,
}

#[derive(Debug, Args)]
pub struct RolloutArgs {
    #[command(flatten)]
    pub options: crate::sim::RolloutOptions,
}

#[derive(Debug, Args)]
pub struct IngestArgs {
    #[command(flatten)]
    pub options: crate::ingest::IngestOptions,
    /// Ingest one shard of a plan written by `momo-data plan` (inputs and options come from
    /// the plan); needs --shard.
    #[arg(long, value_name = "PLAN.json", requires = "shard")]
    pub plan: Option<PathBuf>,
    /// Which shard of --plan: K/N with K in 0..N (Slurm's $SLURM_ARRAY_TASK_ID/N).
    #[arg(long, value_name = "K/N", requires = "plan", value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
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

/// Which way `features` / `pair-swaps` run, as their `--shard` / `--merge` flags ask.
pub enum StageMode<'a> {
    /// The whole dataset on this machine.
    Whole,
    /// One shard, written as a part directory.
    Shard(crate::shards::ShardTarget),
    /// The parts under this directory merged into the dataset.
    Merge(&'a std::path::Path),
}

impl StageShardArgs {
    /// The mode the flags ask for (clap has checked that `--shard` comes with `--out`).
    pub fn mode(&self) -> StageMode<'_> {
        match (self.shard, &self.out, &self.merge) {
            (Some((shard, shards)), Some(out), _) => StageMode::Shard(crate::shards::ShardTarget {
                shard,
                shards,
                out: out.clone(),
            }),
            (_, _, Some(parts)) => StageMode::Merge(parts),
            _ => StageMode::Whole,
        }
    }
}

/// Parse `--shard K/N`.
fn parse_shard(s: &str) -> Result<(usize, usize), Invalid> {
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
        return Err(format!("{s:?}: K must be in 0..N (0-based)").into());
    }
    Ok((k, n))
}

#[derive(Debug, Args)]
pub struct PlanArgs {
    #[command(flatten)]
    pub options: crate::ingest::plan_file::PlanOptions,
}

#[derive(Debug, Args)]
pub struct MergeArgs {
    #[command(flatten)]
    pub options: crate::ingest::merge::MergeOptions,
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
}

#[derive(Debug, Args)]
pub struct ReportArgs {
    #[command(flatten)]
    pub options: crate::report::write::ReportOptions,
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    #[command(flatten)]
    pub options: crate::trainer::TrainOptions,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub options: crate::pipeline::RunOptions,
}

#[derive(Debug, Args)]
pub struct StatsArgs {
    /// `spearman` or `kmeans`.
    pub what: String,
    /// A JSON array of cases: {"x": [...], "y": [...]} (spearman) or {"x": [[...]], "init":
    /// [[...]], "iterations": N} (kmeans).
    pub input: PathBuf,
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// An ALOHA episode or MCAP file, a Robomimic HDF5 file, a dataset or training-run directory.
    pub path: PathBuf,
}

#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// A dataset directory written by `ingest`.
    pub dataset: PathBuf,
}

#[derive(Debug, Args)]
pub struct SchemasArgs {
    /// Directory to write the schemas into.
    #[arg(long, default_value = "schemas")]
    pub out: PathBuf,
    /// Only check that the files there are up to date; exit 1 if not.
    #[arg(long)]
    pub check: bool,
}

/// The command line the pipeline parses its stages with.
impl CommandLine for Cli {
    type Command = Command;

    fn stage_specs() -> Vec<StageSpec> {
        Command::stage_specs().to_vec()
    }

    fn definition() -> clap::Command {
        <Cli as clap::CommandFactory>::command()
    }

    fn parse(argv: &[String]) -> Result<Command, clap::Error> {
        Cli::try_parse_from(argv).map(|c| c.command)
    }

    fn as_stage(command: &Command) -> Option<&dyn StageCommand> {
        command.as_stage()
    }
}

impl Command {
    /// The commands a pipeline stage may run, in the order the pipeline documents them.
    pub fn stage_specs() -> [StageSpec; 7] {
        [
            SynthArgs::spec(),
            IngestArgs::spec(),
            FeaturesArgs::spec(),
            PairSwapsArgs::spec(),
            TrainArgs::spec(),
            RolloutArgs::spec(),
            ReportArgs::spec(),
        ]
    }

    /// The parsed command as a pipeline stage, if it can be one.
    pub fn as_stage(&self) -> Option<&dyn StageCommand> {
        Some(match self {
            Command::Synth(a) => a,
            Command::Ingest(a) => a,
            Command::Features(a) => a,
            Command::PairSwaps(a) => a,
            Command::Train(a) => a,
            Command::Rollout(a) => a,
            Command::Report(a) => a,
            _ => return None,
        })
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    use super::*;

    #[test]
    fn every_stage_command_is_a_subcommand_naming_its_output_option() {
        let cli = Cli::command();
        for spec in Command::stage_specs() {
            let sub = cli
                .find_subcommand(spec.command)
                .unwrap_or_else(|| panic!("{} is not a subcommand", spec.command));
            assert!(
                sub.get_arguments().any(|a| a.get_id() == spec.out_key),
                "{} has no option {}",
                spec.command,
                spec.out_key
            );
        }
        assert!(Cli::stage_spec("validate").is_none());
    }

    #[test]
    fn stage_commands_parse_as_stages_and_others_do_not() {
        let lines: [&[&str]; 8] = [
            &["synth", "--out", "r"],
            &["rollout", "--out", "r"],
            &["ingest", "r", "--out", "d"],
            &["features", "d"],
            &["pair-swaps", "d"],
            &["train", "d", "--out", "run"],
            &["report", "d", "--out", "rep"],
            &["validate", "d"],
        ];
        for l in lines {
            let argv = std::iter::once("momo-data").chain(l.iter().copied());
            let c = Cli::try_parse_from(argv).unwrap().command;
            let stage = c.as_stage();
            assert_eq!(stage.is_some(), l[0] != "validate", "{l:?}");
            if let Some(s) = stage {
                let io = s.io();
                let out = std::path::Path::new(l.last().unwrap());
                assert!(io.owned.starts_with(out), "{l:?}: owns {:?}", io.owned);
                assert!(io.stamp.starts_with(out), "{l:?}: stamp {:?}", io.stamp);
            }
        }
    }
}
