//! `momo-data rollout`: closed-loop rollouts in the simulation ([`crate::sim`]); this file
//! runs it, prints the completion per cell, and declares the command as a pipeline stage.

use crate::cli::RolloutArgs;
use crate::dataset::stamp_path;
use crate::error::Result;
use crate::outcome::Outcome;
use crate::pipeline::cache::Input;
use crate::pipeline::stage::{StageCommand, StageIo, StageSpec, writes_output};
use crate::sim::{PolicyChoice, RolloutOptions, run};

/// Run `rollout` and print what it wrote.
pub fn execute(o: &RolloutOptions) -> Result<Outcome> {
    let s = run(o)?;
    let mut text = format!(
        "rolled out {} episodes with {} → {}\n",
        s.episodes.len(),
        s.policy,
        s.out.display()
    );
    text.push_str("  task        s     completion  success  clamps\n");
    for c in &s.cells {
        text.push_str(&format!(
            "  {:<10} {:>4.2}  {:>10.3}  {:>7.2}  {:>6}\n",
            c.task, c.mode_scaler, c.completion, c.success_rate, c.clamps
        ));
    }
    text.push_str(&format!(
        "policy latency {:.2} ms a query; annotations: {}\n",
        s.policy_latency_ms,
        s.annotations.display()
    ));
    Ok(Outcome::of(text, &s))
}

/// `rollout` as a pipeline stage: it writes the rollouts directory.
const STAGE: StageSpec = StageSpec {
    command: "rollout",
    out_key: "out",
    writes: writes_output,
    records_provenance: false,
};

impl StageCommand for RolloutArgs {
    fn spec() -> StageSpec {
        STAGE
    }

    fn io(&self) -> StageIo {
        let o = &self.options;
        let mut inputs = Vec::new();
        if let Some(r) = &o.model {
            inputs.push(Input::Tree(r.join("checkpoint")));
        }
        if let PolicyChoice::External(spec) = &o.policy {
            inputs.extend(crate::trainer::spec::spec_inputs(spec));
        }
        StageIo {
            inputs,
            outputs: vec![
                o.out.join(crate::synth::ANNOTATIONS_FILE),
                o.out.join(crate::sim::rollouts::ROLLOUTS),
            ],
            owned: o.out.clone(),
            stamp: stamp_path(&o.out, "rollout"),
        }
    }
}
