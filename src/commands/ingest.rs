//! `momo-data ingest`: recordings → a dataset directory on one machine, or one shard of a plan
//! (`--plan P --shard K/N`). The work lives in [`crate::ingest`]; this file picks the mode and
//! prints the summary.

use std::time::Instant;

use crate::cli::IngestArgs;
use crate::dataset::{Dataset, stamp_path};
use crate::error::{Error, Result};
use crate::ingest::{self, IngestSummary, Settings, shard};
use crate::outcome::Outcome;
use crate::pipeline::cache::Input;
use crate::pipeline::stage::{StageCommand, StageIo, StageSpec, writes_output};

/// Run `ingest` (or one shard of a plan) and print what it wrote.
pub fn execute(a: IngestArgs) -> Result<Outcome> {
    let started = Instant::now();
    let o = a.options;
    if let Some(plan) = a.plan {
        let (k, n) = a.shard.expect("clap: --plan requires --shard");
        if !o.inputs.is_empty() || o.settings != Settings::defaults() {
            return Err(Error::Usage(
                "--plan takes the inputs and every ingest option from the plan: pass only --plan, --shard, --out (and --force)".into(),
            ));
        }
        let s = shard::run(&shard::ShardOptions {
            plan,
            shard: k,
            shards: n,
            out: o.out,
            force: o.force,
        })?;
        let text = if s.already_done {
            format!(
                "shard {}/{}: {} already holds it (finished for this plan); nothing to do\n",
                s.shard,
                s.shards,
                s.out.display()
            )
        } else {
            format!(
                "shard {}/{}: ingested {} episodes ({} frames) into {} in {:.1} s\n",
                s.shard,
                s.shards,
                s.episodes,
                s.frames,
                s.out.display(),
                started.elapsed().as_secs_f64()
            )
        };
        return Ok(Outcome::of(text, &s));
    }
    let s = ingest::run(&o)?;
    let text = format!(
        "ingested {} episodes ({} frames, {} tasks) into {} in {:.1} s\n",
        s.episodes,
        s.frames,
        s.tasks.len(),
        s.out.display(),
        started.elapsed().as_secs_f64()
    ) + &coverage_text(&s);
    Ok(Outcome::of(text, &s))
}

/// The coverage lines and notes under an ingest or merge summary.
pub(crate) fn coverage_text(s: &IngestSummary) -> String {
    let mut text = String::new();
    for (task, cells) in &s.coverage.matrix {
        let cells: Vec<String> = cells.iter().map(|(m, n)| format!("{m}: {n}")).collect();
        text.push_str(&format!("  {task:<10} {}\n", cells.join(", ")));
    }
    for n in &s.notes {
        text.push_str(&format!("note: {n}\n"));
    }
    text
}

/// `ingest` as a pipeline stage: it writes a dataset directory.
const STAGE: StageSpec = StageSpec {
    command: "ingest",
    out_key: "out",
    writes: writes_output,
    records_provenance: true,
};

impl StageCommand for IngestArgs {
    fn spec() -> StageSpec {
        STAGE
    }

    fn io(&self) -> StageIo {
        let o = &self.options;
        let mut inputs: Vec<Input> = o.inputs.iter().map(|p| Input::Tree(p.clone())).collect();
        if let Some(c) = &o.settings.annotations {
            inputs.push(Input::File(c.clone()));
        }
        StageIo {
            inputs,
            outputs: vec![Dataset::at(&o.out).manifest_path()],
            owned: o.out.clone(),
            stamp: stamp_path(&o.out, "ingest"),
        }
    }
}
