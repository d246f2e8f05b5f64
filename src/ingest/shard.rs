//! `ingest --plan PLAN.json --shard K/N --out PARTS/part-K`: one shard's range of the plan as
//! a part directory in the final numbering (demo names, `episode_index`, `index`,
//! `task_index`, splits), with `partial.json` — entries, per-episode LeRobot statistics, the
//! plan hash — written last. Built in a hidden sibling and committed with a rename that refuses
//! an existing target, so of two attempts at one shard the second loses harmlessly; a finished
//! part of the same plan makes the command a no-op.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::plan::{self, Shape};
use super::plan_file::PlanFile;
use super::writers::{Context, Writers};
use super::{Format, stream_in_order};
use crate::error::{Error, IoContext, Result};
use crate::fsutil::StagedDir;
use crate::manifest::EpisodeEntry;
use crate::sinks::lerobot::PartEpisode;

/// The marker of a finished part, written last.
pub const PARTIAL: &str = "partial.json";

/// Version of the `partial.json` layout.
pub const PARTIAL_SCHEMA_VERSION: u32 = 1;

/// `part-K/partial.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Partial {
    pub schema_version: u32,
    pub tool: String,
    pub tool_version: String,
    pub plan_hash: String,
    pub shard: usize,
    pub shards: usize,
    pub from: usize,
    pub to: usize,
    /// The shape the part was written for.
    pub shape: Shape,
    pub formats: Vec<Format>,
    /// The part's episodes as momo.json will list them.
    pub episodes: Vec<EpisodeEntry>,
    /// The LeRobot rows of its episodes (when LeRobot is written).
    pub lerobot: Vec<PartEpisode>,
}

impl Partial {
    /// Read `dir/partial.json`.
    pub fn read(dir: &Path) -> Result<Partial> {
        let p = dir.join(PARTIAL);
        let text = std::fs::read_to_string(&p).at(&p)?;
        serde_json::from_str(&text)
            .map_err(|e| Error::input(&p, "partial.json", format!("unreadable: {e}")))
    }
}

/// Everything `ingest --shard` needs.
#[derive(Debug, Clone)]
pub struct ShardOptions {
    pub plan: PathBuf,
    pub shard: usize,
    pub shards: usize,
    pub out: PathBuf,
    pub force: bool,
}

/// What `ingest --shard` did.
#[derive(Debug, Clone, Serialize)]
pub struct ShardSummary {
    pub out: PathBuf,
    pub shard: usize,
    pub shards: usize,
    pub episodes: usize,
    pub frames: u64,
    /// The part was already complete for this plan (or another attempt finished first).
    pub already_done: bool,
}

/// Whether `dir` is a finished part of `plan_hash`'s shard `k`.
fn finished(dir: &Path, plan_hash: &str, k: usize) -> bool {
    Partial::read(dir).is_ok_and(|p| p.plan_hash == plan_hash && p.shard == k)
}

/// Run `ingest --plan --shard`.
pub fn run(opts: &ShardOptions) -> Result<ShardSummary> {
    // A shard is someone's child (a Ray worker, a Slurm step, a shell loop): when that parent
    // dies, SIGTERM ends us through the interrupt path, which removes the staging directory.
    crate::interrupt::stop_with_parent();
    let plan = PlanFile::read(&opts.plan)?;
    let sp = plan.shard(&opts.plan, opts.shard, opts.shards)?.clone();
    let done = |already_done| ShardSummary {
        out: opts.out.clone(),
        shard: sp.shard,
        shards: opts.shards,
        episodes: sp.to - sp.from,
        frames: sp.frames,
        already_done,
    };
    if std::fs::symlink_metadata(&opts.out).is_ok() {
        if finished(&opts.out, &plan.plan_hash, sp.shard) && !opts.force {
            return Ok(done(true));
        }
        if !opts.force {
            return Err(Error::Exists {
                path: opts.out.clone(),
            });
        }
    }
    let s = &plan.settings;
    let staged = StagedDir::begin(&opts.out, opts.force)?;
    let ctx = Context {
        settings: s,
        shape: &plan.shape,
        tasks: &plan.tasks,
        planned: &plan.episodes,
    };
    let sopts = plan::source_options(s);
    let mut w = Writers::create(staged.path(), &ctx, sp.first_frame, sp.to - sp.from)?
        .first_episode(sp.from);
    // A recording split at its gaps is planned as several episodes, each charged its share.
    let mut parts_of: std::collections::HashMap<&Path, u64> = std::collections::HashMap::new();
    for p in &plan.episodes {
        *parts_of.entry(p.path.as_path()).or_default() += 1;
    }
    let workers = rayon::current_num_threads().max(1);
    stream_in_order(
        sp.from,
        sp.to,
        workers,
        workers + 1,
        |idx| {
            let p = &plan.episodes[idx];
            let size = std::fs::metadata(&p.path).at(&p.path)?.len();
            if size / parts_of[p.path.as_path()] != p.bytes {
                return Err(Error::input(
                    &p.path,
                    "file",
                    "changed since it was planned (its size differs): plan again",
                ));
            }
            let ep = plan::read_one(p, &sopts)?;
            plan.shape.layout.check(&ep, &p.path)?;
            if Some(ep.len()) != p.frames {
                return Err(Error::input(
                    &p.path,
                    "frames",
                    format!(
                        "the plan says {} frames, reading gives {}: plan again",
                        p.frames.unwrap_or(0),
                        ep.len()
                    ),
                ));
            }
            ctx.prepare(idx, ep)
        },
        |item| w.write_read(item, &ctx),
    )?;
    let (episodes, lerobot) = w.finish_part()?;
    let partial = Partial {
        schema_version: PARTIAL_SCHEMA_VERSION,
        tool: "momo-data".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        plan_hash: plan.plan_hash.clone(),
        shard: sp.shard,
        shards: opts.shards,
        from: sp.from,
        to: sp.to,
        shape: plan.shape.clone(),
        formats: s.formats(),
        episodes,
        lerobot,
    };
    // The marker last: a part without it is unfinished, whatever else it holds.
    let marker = staged.path().join(PARTIAL);
    std::fs::write(
        &marker,
        serde_json::to_string(&partial).expect("json") + "\n",
    )
    .at(&marker)?;
    match staged.commit() {
        Ok(_) => Ok(done(false)),
        // Another attempt at this shard finished first: ours was the same work.
        Err(Error::Exists { .. }) if finished(&opts.out, &plan.plan_hash, sp.shard) => {
            Ok(done(true))
        }
        Err(e) => Err(e),
    }
}
