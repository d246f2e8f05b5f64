//! `momo-data merge PLAN.json PARTS --out DATASET`: the shards' parts into one dataset,
//! byte-identical to one-machine `ingest` of the same plan. Every part is checked first
//! (present once, same plan and version, same layout, exactly its range of the plan) and every
//! problem is reported with the part it is in, before anything is written. Then the parts'
//! episodes go, in global order, through the same writers one-machine ingest uses: Robomimic
//! demos are copied array by array, LeRobot rows column by column (already PNG-encoded), and
//! the per-episode statistics come from the parts, so nothing is decoded or encoded again.
//! With `--adopt` the parts' files are moved into the dataset instead ([`super::adopt`]).

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::Format;
use super::IngestSummary;
use super::plan_file::{PlanFile, ShardPlan};
use super::shard::{PARTIAL, Partial};
use super::writers::{Context, Writers};
use crate::dataset::{Dataset, Demos};
use crate::error::{Error, Result};
use crate::fsutil::StagedDir;
use crate::shards::part_dir;
use crate::sinks::lerobot::PartReader;

/// Everything `merge` needs: the `momo-data merge` options (the doc comments are the `--help`
/// text).
#[derive(Debug, Clone, clap::Args)]
pub struct MergeOptions {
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
    /// Move the parts' files into the dataset instead of rewriting them: the merge then takes
    /// time per file, not per byte, and PARTS is consumed. Robomimic demos become external
    /// links into robomimic/part-K.hdf5, LeRobot files are renumbered; the content equals the
    /// copying merge's, the file layout does not. PARTS and DATASET must share a filesystem.
    #[arg(long)]
    pub adopt: bool,
}

/// What `merge` wrote.
#[derive(Debug, Clone, Serialize)]
pub struct MergeSummary {
    #[serde(flatten)]
    pub dataset: IngestSummary,
    pub parts: usize,
    /// Whether the parts' files were moved into the dataset (`--adopt`).
    pub adopted: bool,
    /// Stale staging directories of killed shard attempts that were removed.
    pub removed: Vec<String>,
    /// What was done about an interrupted `merge --adopt` of these parts before this merge.
    pub recovered: Vec<String>,
}

/// Check every part against the plan, and every other entry of PARTS; all problems at once,
/// each naming its entry. When the set is good, the stale staging of killed attempts is
/// removed (what was removed comes back with the parts).
fn check_parts(plan: &PlanFile, parts: &Path) -> Result<(Vec<Partial>, Vec<String>)> {
    let n = plan.shards.len();
    let listed = crate::shards::list_parts(parts)?;
    let mut problems = listed.problems(n, "plan");
    let formats = plan.settings.formats();
    let mut found = Vec::new();
    for (k, sp) in plan.shards.iter().enumerate() {
        let dir = part_dir(parts, k);
        let name = dir.display();
        if listed.get(k).is_none() {
            problems.push(format!(
                "{name}: missing (momo-data ingest --plan PLAN --shard {k}/{n} --out {name})"
            ));
            continue;
        }
        match Partial::read(&dir) {
            Err(e) => problems.push(format!(
                "{name}: unfinished or damaged, no readable {PARTIAL} ({e}); run its shard again"
            )),
            Ok(p) => match mismatch(plan, &formats, k, sp, &p) {
                Some(why) => problems.push(format!("{name}: {why}")),
                None => found.push(p),
            },
        }
    }
    crate::shards::all_problems(parts, problems)?;
    // Attempts that were killed (SIGKILL, a lost node) leave unlocked staging siblings.
    let removed = listed.clean_stale(n)?;
    Ok((found, removed))
}

/// Why part `k` of `plan` (shard `sp`) is not the part the plan asks for, if it is not.
fn mismatch(
    plan: &PlanFile,
    formats: &[Format],
    k: usize,
    sp: &ShardPlan,
    p: &Partial,
) -> Option<String> {
    let n = plan.shards.len();
    if p.tool_version != plan.tool_version {
        return Some(format!(
            "written by momo-data {}, the plan by {}",
            p.tool_version, plan.tool_version
        ));
    }
    if p.plan_hash != plan.plan_hash {
        return Some(format!(
            "belongs to another plan (its plan hash {}…, this plan's {}…)",
            &p.plan_hash.get(..12).unwrap_or(&p.plan_hash),
            &plan.plan_hash[..12]
        ));
    }
    if (p.shard, p.shards) != (k, n) {
        return Some(format!(
            "holds shard {}/{} (a copy of part-{}?), not {k}/{n}",
            p.shard, p.shards, p.shard
        ));
    }
    if p.shape != plan.shape {
        return Some("its layout (joints, streams, cameras) differs from the plan's".into());
    }
    if p.formats != formats {
        return Some(format!(
            "holds formats {:?}, the plan asks for {formats:?}",
            p.formats
        ));
    }
    let lr_rows = if formats.contains(&Format::Lerobot) {
        sp.to - sp.from
    } else {
        0
    };
    let covers = (p.from, p.to) == (sp.from, sp.to)
        && p.episodes.len() == sp.to - sp.from
        && p.lerobot.len() == lr_rows
        && p.episodes.iter().enumerate().all(|(i, e)| {
            let idx = sp.from + i;
            e.index == idx
                && e.source == plan.episodes[idx].source
                && e.split == plan.episodes[idx].split
                && Some(e.length) == plan.episodes[idx].frames
        })
        && p.lerobot
            .iter()
            .enumerate()
            .all(|(i, r)| r.episode_index == sp.from + i);
    (!covers).then(|| {
        format!(
            "does not hold exactly episodes {}..{} of the plan (it lists {} episodes from {})",
            sp.from,
            sp.to,
            p.episodes.len(),
            p.from
        )
    })
}

/// Run `merge`.
pub fn run(opts: &MergeOptions) -> Result<MergeSummary> {
    let plan = PlanFile::read(&opts.plan)?;
    // One `--adopt` of PARTS at a time, and none while a copying merge reads it: an adopting
    // merge moves the parts' files (and a recovery moves them back), so another merge must
    // neither plan from those files nor move them under the first one's journal. Copying
    // merges only read PARTS and may run side by side. The lock is the kernel's, so a killed
    // merge never holds it; its journal is recovered below.
    let _parts_lock = lock_parts(opts)?;
    // A killed `--adopt` left PARTS half-moved: finish or undo it before looking at the parts
    // (or at the output, which it may have committed).
    let recovery = super::adopt::recover(&opts.parts)?;
    let recovered = recovery.notes;
    if let Some(target) = recovery.finished
        && std::path::absolute(&opts.out).ok() == Some(target)
    {
        // Rolled forward: the interrupted merge into this very dataset had committed it.
        let m = crate::manifest::Manifest::read(&Dataset::at(&opts.out).manifest_path())?;
        return Ok(MergeSummary {
            dataset: IngestSummary::of_manifest(opts.out.clone(), &m),
            parts: plan.shards.len(),
            adopted: true,
            removed: Vec::new(),
            recovered,
        });
    }
    if opts.out.exists() && !opts.force {
        return Err(Error::Exists {
            path: opts.out.clone(),
        });
    }
    let (partials, removed) = check_parts(&plan, &opts.parts)?;
    if opts.adopt {
        let dataset = super::adopt::run(&opts.parts, &opts.out, opts.force, &plan, partials)?;
        return Ok(MergeSummary {
            dataset,
            parts: plan.shards.len(),
            adopted: true,
            removed,
            recovered,
        });
    }
    let staged = StagedDir::begin(&opts.out, opts.force)?;
    let ctx = Context {
        settings: &plan.settings,
        shape: &plan.shape,
        tasks: &plan.tasks,
        planned: &plan.episodes,
    };
    let mut w = Writers::create(staged.path(), &ctx, 0, plan.episodes.len())?;
    for (k, p) in partials.into_iter().enumerate() {
        copy_part(&mut w, &Dataset::at(part_dir(&opts.parts, k)), p, &plan)?;
    }
    let dataset = w.finish_dataset(&ctx, opts.out.clone(), plan.notes.clone())?;
    staged.commit()?;
    Ok(MergeSummary {
        dataset,
        parts: plan.shards.len(),
        adopted: false,
        removed,
        recovered,
    })
}

/// The parts' lock: shared for a copying merge, exclusive for `--adopt` (see `run`).
fn lock_parts(opts: &MergeOptions) -> Result<crate::fsutil::DirLock> {
    crate::fsutil::DirLock::try_new(&opts.parts, opts.adopt)?.ok_or_else(|| {
        Error::io(
            &opts.parts,
            std::io::Error::new(
                std::io::ErrorKind::ResourceBusy,
                if opts.adopt {
                    "another merge of these parts is running (merge --adopt needs them to itself); wait for it to end"
                } else {
                    "a merge --adopt of these parts is running (it moves their files); wait for it to end"
                },
            ),
        )
    })
}

/// Copy one part's episodes, in order, through the writers: each from its robomimic demo
/// and its LeRobot rows, whichever formats the part holds; rows past its last episode are an
/// error.
fn copy_part(w: &mut Writers, dir: &Dataset, p: Partial, plan: &PlanFile) -> Result<()> {
    let layout = &plan.shape.layout;
    let demos = if p.formats.contains(&Format::Robomimic) {
        Some(Demos::open(&dir.robomimic())?)
    } else {
        None
    };
    let mut rows = if p.formats.contains(&Format::Lerobot) {
        Some(PartReader::open(
            &dir.lerobot(),
            layout,
            plan.settings.lerobot_images,
        )?)
    } else {
        None
    };
    let mut lerobot = p.lerobot.into_iter();
    for entry in p.episodes {
        let ep = demos
            .as_ref()
            .map(|d| d.read_episode(&entry, layout))
            .transpose()?;
        let prepared = match (rows.as_mut(), lerobot.next()) {
            (Some(r), Some(row)) => Some(r.next_episode(row)?),
            _ => None,
        };
        w.write(entry, ep, prepared)?;
    }
    if let Some(r) = rows.as_mut()
        && r.has_more()?
    {
        return Err(Error::input(
            dir.lerobot(),
            "data",
            "holds rows past the part's last episode",
        ));
    }
    Ok(())
}
