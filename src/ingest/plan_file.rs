//! `momo-data plan`: ingest's plan on disk (`PLAN.json`, schema `schemas/plan.schema.json`).
//! It holds everything a shard needs to number its episodes as the one-machine run does: the
//! settings, the dataset's shape, the task list, every episode (recording, name, annotation,
//! split, frames) and contiguous shard ranges balanced on input bytes, with a hash over all of
//! it that parts carry and the merge checks. `--emit slurm` adds the job-array script.

use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::Settings;
use super::plan::{self, Planned, Shape};
use crate::error::{Error, IoContext, Result};

/// Version of the plan file layout.
pub const PLAN_SCHEMA_VERSION: u32 = 1;

/// `PLAN.json`.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanFile {
    pub schema_version: u32,
    /// `momo-data`.
    pub tool: String,
    /// The version that planned; shards and merge refuse a plan of another version.
    pub tool_version: String,
    /// SHA-256 (hex) of this file's compact JSON with `plan_hash` empty: what every part
    /// carries, so the merge refuses parts of another plan.
    pub plan_hash: String,
    /// The inputs, absolute.
    pub inputs: Vec<PathBuf>,
    pub settings: Settings,
    /// What every episode shares (from the first episode).
    pub shape: Shape,
    /// Sorted tasks; LeRobot's `task_index` is the position.
    pub tasks: Vec<String>,
    /// Every episode in dataset order (the index is the position).
    pub episodes: Vec<Planned>,
    /// Shard k ingests episodes `from..to`.
    pub shards: Vec<ShardPlan>,
    /// What planning decided on the way.
    pub notes: Vec<String>,
}

/// The JSON Schema of `PLAN.json`.
pub fn schema() -> serde_json::Value {
    serde_json::to_value(schemars::schema_for!(PlanFile)).expect("schemas serialize")
}

/// One shard of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ShardPlan {
    /// K of `--shard K/N` (0-based, as Slurm's `--array=0-(N-1)`).
    pub shard: usize,
    /// First episode (global index).
    pub from: usize,
    /// One past the last episode.
    pub to: usize,
    /// Global frame index of its first frame (LeRobot `index`).
    pub first_frame: u64,
    pub frames: u64,
    /// Input bytes (what shards are balanced on).
    pub bytes: u64,
    /// Estimated peak memory of `ingest --shard` with `--jobs 1` (bytes): three of its largest
    /// decoded episodes in flight plus fixed buffers. Each extra thread adds about two more.
    pub memory_bytes: u64,
}

impl PlanFile {
    fn hash(&self) -> String {
        let mut c = self.clone();
        c.plan_hash = String::new();
        crate::fsutil::sha256_bytes(&serde_json::to_vec(&c).expect("json"))
    }

    /// Read and check a plan file: its version, its hash (an edited plan is refused) and its
    /// shard ranges.
    pub fn read(path: &Path) -> Result<PlanFile> {
        let text = std::fs::read_to_string(path).at(path)?;
        let p: PlanFile = serde_json::from_str(&text).map_err(|e| {
            Error::input(
                path,
                "plan",
                format!("not a momo-data plan: {e} (write one with `momo-data plan`)"),
            )
        })?;
        if p.schema_version != PLAN_SCHEMA_VERSION {
            return Err(Error::input(
                path,
                "schema_version",
                format!(
                    "plan layout {} is not {PLAN_SCHEMA_VERSION}, the one this momo-data reads",
                    p.schema_version
                ),
            ));
        }
        if p.tool_version != env!("CARGO_PKG_VERSION") {
            return Err(Error::input(
                path,
                "tool_version",
                format!(
                    "planned by momo-data {}, this is {}: plan again with this version (shards of two versions may not agree byte for byte)",
                    p.tool_version,
                    env!("CARGO_PKG_VERSION")
                ),
            ));
        }
        if p.hash() != p.plan_hash {
            return Err(Error::input(
                path,
                "plan_hash",
                "does not match the plan's contents: the file was edited (plan again)",
            ));
        }
        let mut at = 0;
        for (k, s) in p.shards.iter().enumerate() {
            if s.shard != k || s.from != at || s.to < s.from || s.to > p.episodes.len() {
                return Err(Error::input(
                    path,
                    "shards",
                    format!("shard {k} is malformed"),
                ));
            }
            at = s.to;
        }
        if at != p.episodes.len() || p.episodes.iter().any(|e| e.frames.is_none()) {
            return Err(Error::input(
                path,
                "shards",
                "do not cover the episodes exactly",
            ));
        }
        Ok(p)
    }

    /// Shard `k` of `n`, checking `n` against the plan.
    pub fn shard(&self, path: &Path, k: usize, n: usize) -> Result<&ShardPlan> {
        if n != self.shards.len() {
            return Err(Error::Usage(format!(
                "--shard {k}/{n}: {} has {} shards",
                path.display(),
                self.shards.len()
            )));
        }
        self.shards.get(k).ok_or_else(|| {
            Error::Usage(format!(
                "--shard {k}/{n}: K must be in 0..{n} (0-based, as Slurm's array task ids)"
            ))
        })
    }
}

/// Job engines `plan --emit` writes a recipe for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Emit {
    /// `PLAN.slurm.sh`: submits the shard job array and the merge that depends on it.
    Slurm,
}

/// Everything `plan` needs: the `momo-data plan` options (the doc comments are the `--help`
/// text).
#[derive(Debug, Clone, clap::Args)]
pub struct PlanOptions {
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
    /// With --emit: the merge job moves the parts' files into the dataset (`merge --adopt`)
    /// instead of copying them (the script's MERGE_ARGS, which can also be set when it runs).
    #[arg(long)]
    pub adopt: bool,
    /// Replace an existing plan file.
    #[arg(long)]
    pub force: bool,
}

/// What `plan` wrote.
#[derive(Debug, Clone, Serialize)]
pub struct PlanSummary {
    pub out: PathBuf,
    pub plan_hash: String,
    pub episodes: usize,
    pub frames: u64,
    pub shards: Vec<ShardPlan>,
    pub notes: Vec<String>,
    /// The Slurm script, with `--emit slurm`.
    pub slurm: Option<PathBuf>,
}

/// The most shards a plan may have (Slurm's default `MaxArraySize` is 1001).
pub const MAX_SHARDS: usize = 100_000;

fn absolute(p: &Path) -> Result<PathBuf> {
    p.canonicalize().at(p)
}

/// Run `plan`.
pub fn run(opts: &PlanOptions) -> Result<PlanSummary> {
    let s = &opts.settings;
    s.check()?;
    if opts.shards == 0 || opts.shards > MAX_SHARDS {
        return Err(Error::Usage(format!(
            "--shards must be in 1..={MAX_SHARDS}, not {}",
            opts.shards
        )));
    }
    if opts.out.exists() && !opts.force {
        return Err(Error::Exists {
            path: opts.out.clone(),
        });
    }
    let mut notes = Vec::new();
    let mut planned = plan::plan_episodes(&opts.inputs, s, &mut notes)?;
    let first = planned
        .first()
        .ok_or_else(|| plan::no_episodes(&opts.inputs))?;
    // The first episode fixes the shape, as one-machine ingest does.
    let first_ep = plan::read_one(first, &plan::source_options(s))?;
    let shape = plan::shape_of(first, &first_ep, s)?;
    drop(first_ep);
    crate::interrupt::check()?;
    plan::count_frames(&mut planned, s)?;
    for p in &mut planned {
        p.path = absolute(&p.path)?;
    }
    let mut settings = s.clone();
    settings.annotations = settings.annotations.as_deref().map(absolute).transpose()?;
    let inputs = opts
        .inputs
        .iter()
        .map(|p| absolute(p))
        .collect::<Result<Vec<_>>>()?;
    let bytes: Vec<u64> = planned.iter().map(|p| p.bytes).collect();
    let frame_bytes: u64 = shape
        .layout
        .cameras
        .iter()
        .map(|c| (c.height * c.width * 3) as u64)
        .sum::<u64>()
        + (shape.layout.joint_names.len() * 4 * 4) as u64;
    let mut next_frame = 0u64;
    let shards = plan::balance(&bytes, opts.shards)
        .into_iter()
        .enumerate()
        .map(|(k, (from, to))| {
            let eps = &planned[from..to];
            let frames: u64 = eps.iter().map(|p| p.frames.unwrap_or(0) as u64).sum();
            let largest = eps
                .iter()
                .map(|p| p.frames.unwrap_or(0) as u64 * frame_bytes)
                .max()
                .unwrap_or(0);
            let sp = ShardPlan {
                shard: k,
                from,
                to,
                first_frame: next_frame,
                frames,
                bytes: eps.iter().map(|p| p.bytes).sum(),
                memory_bytes: 3 * largest + (192 << 20),
            };
            next_frame += frames;
            sp
        })
        .collect();
    let mut file = PlanFile {
        schema_version: PLAN_SCHEMA_VERSION,
        tool: "momo-data".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        plan_hash: String::new(),
        inputs,
        settings,
        shape,
        tasks: plan::tasks_of(&planned),
        episodes: planned,
        shards,
        notes: notes.clone(),
    };
    file.plan_hash = file.hash();
    let text = serde_json::to_string_pretty(&file).expect("json") + "\n";
    crate::fsutil::write_atomic(&opts.out, text.as_bytes())?;
    let slurm = match opts.emit {
        Some(Emit::Slurm) => Some(write_slurm(opts, &file)?),
        None => None,
    };
    Ok(PlanSummary {
        out: opts.out.clone(),
        plan_hash: file.plan_hash,
        episodes: file.episodes.len(),
        frames: next_frame,
        shards: file.shards,
        notes,
        slurm,
    })
}

/// Quote `s` for a POSIX shell.
fn sh(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Write `PLAN.slurm.sh` beside the plan: the shard array and the merge after it.
fn write_slurm(opts: &PlanOptions, file: &PlanFile) -> Result<PathBuf> {
    let plan = absolute(&opts.out)?;
    let dir = plan.parent().unwrap_or(Path::new("/")).to_path_buf();
    let parts = match &opts.parts {
        Some(p) if p.is_absolute() => p.clone(),
        Some(p) => std::env::current_dir().at(Path::new("."))?.join(p),
        None => dir.join("parts"),
    };
    let dataset = match &opts.dataset {
        Some(p) if p.is_absolute() => p.clone(),
        Some(p) => std::env::current_dir().at(Path::new("."))?.join(p),
        None => dir.join("dataset"),
    };
    let exe = std::env::current_exe().at(Path::new("momo-data"))?;
    let n = file.shards.len();
    let mem_mb = file
        .shards
        .iter()
        .map(|s| s.memory_bytes)
        .max()
        .unwrap_or(0)
        .div_ceil(1 << 20);
    let d = |p: &Path| sh(&p.display().to_string());
    let script = format!(
        r#"#!/usr/bin/env bash
# Written by momo-data {ver} `plan --emit slurm` for {plan_name} ({n} shards, plan {hash}).
# Submits one Slurm job array of shard ingests (task K runs `ingest --shard K/{n}`) and the merge,
# which runs only when every shard succeeded (afterok). The binary, the recordings, the plan and
# PARTS must be on a filesystem every node sees. Re-running skips finished parts. The jobs' logs
# go to LOGS (default PARTS.logs, beside PARTS: a part set holds only parts).
# Pass extra sbatch options (partition, account, time) in SBATCH_EXTRA.
set -euo pipefail
MOMO=${{MOMO:-{exe}}}
PLAN={plan}
PARTS=${{PARTS:-{parts}}}
DATASET=${{DATASET:-{dataset}}}
LOGS=${{LOGS:-$PARTS.logs}}
MERGE_ARGS=${{MERGE_ARGS-{merge_args}}}  # --adopt: move the parts' files instead of copying them
mkdir -p "$PARTS" "$LOGS"
array=$(sbatch --parsable ${{SBATCH_EXTRA:-}} --job-name=momo-ingest --array=0-{last} \
  --cpus-per-task=1 --mem={mem_mb}M --requeue --output="$LOGS/slurm-%A_%a.out" \
  --wrap "exec $(printf '%q' "$MOMO") ingest --plan $(printf '%q' "$PLAN") --shard \${{SLURM_ARRAY_TASK_ID}}/{n} --out $(printf '%q' "$PARTS")/part-\${{SLURM_ARRAY_TASK_ID}} --jobs 1")
merge=$(sbatch --parsable ${{SBATCH_EXTRA:-}} --job-name=momo-merge --dependency=afterok:"${{array%%;*}}" \
  --cpus-per-task=1 --mem=2G --output="$LOGS/slurm-merge-%j.out" \
  --wrap "exec $(printf '%q' "$MOMO") merge $(printf '%q' "$PLAN") $(printf '%q' "$PARTS") --out $(printf '%q' "$DATASET") $MERGE_ARGS")
echo "shards: job array $array (0-{last}); merge: job $merge -> $DATASET"
"#,
        ver = env!("CARGO_PKG_VERSION"),
        plan_name = plan.display(),
        hash = &file.plan_hash[..12],
        exe = d(&exe),
        plan = d(&plan),
        parts = d(&parts),
        dataset = d(&dataset),
        last = n - 1,
        merge_args = if opts.adopt { "--adopt" } else { "" },
    );
    let out = PathBuf::from(format!("{}.slurm.sh", opts.out.display()));
    let out = match opts.out.extension().and_then(|e| e.to_str()) {
        Some("json") => opts.out.with_extension("slurm.sh"),
        _ => out,
    };
    crate::fsutil::write_atomic(&out, script.as_bytes())?;
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o755)).at(&out)?;
    Ok(out)
}
