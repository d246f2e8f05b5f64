//! `momo-data report`: the evaluation report of a set of rollouts. Building and writing it
//! lives in [`crate::report::write`]; this file prints the summary.

use crate::cli::ReportArgs;
use crate::dataset::stamp_path;
use crate::error::Result;
use crate::outcome::Outcome;
use crate::pipeline::cache::Input;
use crate::pipeline::stage::{StageCommand, StageIo, StageSpec, dataset_inputs, writes_output};
use crate::report::write::{ReportOptions, run};

/// Build and write the report, and print its cells and statistics.
pub fn execute(o: &ReportOptions) -> Result<Outcome> {
    let s = run(o)?;
    let mut text = format!(
        "{} segments in {} cells ({} transfer) → {}\n",
        s.segments,
        s.cells,
        s.transfer_cells.len(),
        s.out.display()
    );
    for r in &s.spearman {
        text.push_str(&format!(
            "  {:<10} {:<11} rho {:>7.3}  p {:.2e}  n {}\n",
            r.task, r.metric, r.stat.rho, r.stat.p, r.stat.n
        ));
    }
    for n in &s.notes {
        text.push_str(&format!("note: {n}\n"));
    }
    Ok(Outcome::of(text, &s))
}

/// `report` as a pipeline stage: it writes the report directory.
const STAGE: StageSpec = StageSpec {
    command: "report",
    out_key: "out",
    writes: writes_output,
    records_provenance: false,
};

impl StageCommand for ReportArgs {
    fn spec() -> StageSpec {
        STAGE
    }

    fn io(&self) -> StageIo {
        let o = &self.options;
        let mut inputs: Vec<Input> = dataset_inputs(&o.eval_dataset).into();
        // a dataset directory or its momo.json (resolved when hashed: it may not exist yet)
        if let Some(t) = &o.train {
            inputs.push(Input::Manifest(t.clone()));
        }
        inputs.extend(o.latents.iter().map(|l| Input::File(l.clone())));
        inputs.extend(o.ratings.iter().map(|l| Input::File(l.clone())));
        inputs.extend(o.segments.iter().map(|l| Input::File(l.clone())));
        StageIo {
            inputs,
            outputs: vec![o.out.clone()],
            owned: o.out.clone(),
            stamp: stamp_path(&o.out, "report"),
        }
    }
}
