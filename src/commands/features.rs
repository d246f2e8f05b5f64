//! `momo-data features`: the chunk index, DCT features and motion metrics of a dataset, on
//! one machine, as one shard, or merged from shards (the stage is [`crate::features::stage`]);
//! this file picks the mode and prints the summary.

use crate::cli::{FeaturesArgs, Outcome};
use crate::dataset::{Dataset, stamp_path};
use crate::error::Result;
use crate::features::stage::{run, run_merge, run_shard};
use crate::pipeline::stage::{StageCommand, StageIo, StageSpec, dataset_inputs};
use crate::shards::ShardTarget;

/// Run `features` in the mode the flags ask for.
pub fn execute(a: &FeaturesArgs) -> Result<Outcome> {
    let p = &a.options;
    if let (Some((shard, shards)), Some(out)) = (a.sharding.shard, a.sharding.out.clone()) {
        let target = ShardTarget { shard, shards, out };
        let s = run_shard(&a.dataset, p, &target, a.force)?;
        return Ok(Outcome::of(super::part_text(&s), &s));
    }
    let s = match &a.sharding.merge {
        Some(parts) => run_merge(&a.dataset, p, parts, a.force)?,
        None => run(&a.dataset, p, a.force)?,
    };
    let text = format!(
        "{} chunks from {} episodes → {}\n",
        s.chunks,
        s.episodes,
        Dataset::at(&a.dataset).features_dir().display()
    );
    Ok(Outcome::of(text, &s))
}

/// `features` as a pipeline stage: it writes the `features/` directory of a dataset.
const STAGE: StageSpec = StageSpec {
    command: "features",
    out_key: "dataset",
    writes: |ds| Dataset::at(ds).features_dir(),
    records_provenance: true,
};

impl StageCommand for FeaturesArgs {
    fn spec() -> StageSpec {
        STAGE
    }

    fn io(&self) -> StageIo {
        let ds = Dataset::at(&self.dataset);
        StageIo {
            inputs: dataset_inputs(&self.dataset).into(),
            outputs: vec![ds.chunks(), ds.feature_arrays()],
            owned: ds.features_dir(),
            stamp: stamp_path(&self.dataset, "features"),
        }
    }
}
