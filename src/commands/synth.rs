//! `momo-data synth`: synthetic teleoperation recordings (the generator is [`crate::synth`]);
//! this file runs it and prints what it wrote.

use crate::cli::SynthArgs;
use crate::dataset::stamp_path;
use crate::error::Result;
use crate::outcome::Outcome;
use crate::pipeline::stage::{StageCommand, StageIo, StageSpec, writes_output};
use crate::synth::{SynthOptions, run};

/// Run `synth` and print the episodes it wrote.
pub fn execute(o: &SynthOptions) -> Result<Outcome> {
    let s = run(o)?;
    let text = format!(
        "wrote {} episodes ({} frames) to {}\nannotations: {}\n",
        s.episodes.len(),
        s.episodes.iter().map(|e| e.frames).sum::<usize>(),
        s.out.display(),
        s.annotations.display()
    );
    Ok(Outcome::of(text, &s))
}

/// `synth` as a pipeline stage: it writes the recordings directory.
const STAGE: StageSpec = StageSpec {
    command: "synth",
    out_key: "out",
    writes: writes_output,
    records_provenance: false,
};

impl StageCommand for SynthArgs {
    fn spec() -> StageSpec {
        STAGE
    }

    fn io(&self) -> StageIo {
        let out = &self.options.out;
        StageIo {
            inputs: vec![],
            outputs: vec![out.join(crate::synth::ANNOTATIONS_FILE)],
            owned: out.clone(),
            stamp: stamp_path(out, "synth"),
        }
    }
}
