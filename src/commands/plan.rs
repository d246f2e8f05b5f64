//! `momo-data plan`: a sharded ingest planned into `PLAN.json` (and a Slurm recipe with
//! `--emit slurm`). The planning lives in [`crate::ingest::plan_file`]; this file prints it.

use crate::error::Result;
use crate::ingest::plan_file::{PlanOptions, run};
use crate::outcome::Outcome;

/// Write the plan and print its shards.
pub fn execute(o: &PlanOptions) -> Result<Outcome> {
    let s = run(o)?;
    let mut text = format!(
        "planned {} episodes ({} frames) in {} shards into {} (plan {})\n",
        s.episodes,
        s.frames,
        s.shards.len(),
        s.out.display(),
        &s.plan_hash[..12]
    );
    for sh in &s.shards {
        text.push_str(&format!(
            "  shard {:<4} episodes {}..{} ({} frames, {:.1} MB in, ~{:.0} MB memory)\n",
            sh.shard,
            sh.from,
            sh.to,
            sh.frames,
            sh.bytes as f64 / 1e6,
            sh.memory_bytes as f64 / 1e6
        ));
    }
    if let Some(p) = &s.slurm {
        text.push_str(&format!("slurm: bash {}\n", p.display()));
    }
    for n in &s.notes {
        text.push_str(&format!("note: {n}\n"));
    }
    Ok(Outcome::of(text, &s))
}
