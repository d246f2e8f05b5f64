//! `momo-data pair-swaps`: same-task, opposite-mode swap donors for every chunk, on one
//! machine, as one shard, or merged from shards (the stage is [`crate::pairing::stage`]);
//! this file picks the mode and prints the summary.

use crate::cli::{PairSwapsArgs, StageMode};
use crate::dataset::{Dataset, stamp_path};
use crate::error::Result;
use crate::outcome::Outcome;
use crate::pairing::stage::{run, run_merge, run_shard};
use crate::pipeline::cache::Input;
use crate::pipeline::stage::{StageCommand, StageIo, StageSpec, dataset_inputs};

/// Run `pair-swaps` in the mode the flags ask for.
pub fn execute(a: &PairSwapsArgs) -> Result<Outcome> {
    let p = a.params;
    let s = match a.sharding.mode() {
        StageMode::Shard(target) => {
            let s = run_shard(&a.dataset, p, &target, a.force)?;
            return Ok(Outcome::of(super::part_text(&s), &s));
        }
        StageMode::Merge(parts) => run_merge(&a.dataset, p, parts, a.force)?,
        StageMode::Whole => run(&a.dataset, p, a.force)?,
    };
    let mut text = format!("{} swap pairs ({})\n", s.pairs, p.strategy.as_str());
    for (t, tp) in &s.per_task {
        text.push_str(&format!(
            "  {t:<10} {} pairs, mean cost {:.4}\n",
            tp.pairs, tp.mean_cost
        ));
    }
    for (t, m) in &s.transfer_targets {
        text.push_str(&format!(
            "  {t:<10} single-mode: transfer target Mode {}\n",
            m.as_str()
        ));
    }
    Ok(Outcome::of(text, &s))
}

/// `pair-swaps` as a pipeline stage: it writes the swap-pair files of a dataset.
const STAGE: StageSpec = StageSpec {
    command: "pair-swaps",
    out_key: "dataset",
    writes: |ds| Dataset::at(ds).swap_pairs(),
    records_provenance: true,
};

impl StageCommand for PairSwapsArgs {
    fn spec() -> StageSpec {
        STAGE
    }

    fn io(&self) -> StageIo {
        let ds = Dataset::at(&self.dataset);
        let mut inputs: Vec<Input> = dataset_inputs(&self.dataset).into();
        inputs.push(Input::File(ds.chunks()));
        StageIo {
            inputs,
            outputs: vec![ds.swap_pairs(), ds.swap_pair_arrays()],
            owned: ds.swap_pairs(),
            stamp: stamp_path(&self.dataset, "pair-swaps"),
        }
    }
}
