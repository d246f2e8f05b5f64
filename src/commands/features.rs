//! `momo-data features`: the chunk index, DCT features and motion metrics of a dataset, on
//! one machine, as one shard, or merged from shards (the stage is [`crate::features::stage`]);
//! this file picks the mode and prints the summary.

use crate::cli::{FeaturesArgs, StageMode};
use crate::dataset::{Dataset, stamp_path};
use crate::error::Result;
use crate::features::stage::{run, run_merge, run_shard};
use crate::outcome::Outcome;
use crate::pipeline::stage::{StageCommand, StageIo, StageSpec, dataset_inputs};

/// Run `features` in the mode the flags ask for.
pub fn execute(a: &FeaturesArgs) -> Result<Outcome> {
    let p = &a.options;
    let s = match a.sharding.mode() {
        StageMode::Shard(target) => {
            let s = run_shard(&a.dataset, p, &target, a.force)?;
            return Ok(Outcome::of(super::part_text(&s), &s));
        }
        StageMode::Merge(parts) => run_merge(&a.dataset, p, parts, a.force)?,
        StageMode::Whole => run(&a.dataset, p, a.force)?,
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
