//! `momo-data train`: run a trainer plugin on a dataset (the protocol and runners live in
//! [`crate::trainer`]); this file renders its summary.

use crate::cli::TrainArgs;
use crate::dataset::{Dataset, stamp_path};
use crate::error::Result;
use crate::outcome::Outcome;
use crate::pipeline::cache::Input;
use crate::pipeline::stage::{StageCommand, StageIo, StageSpec, dataset_inputs, writes_output};
use crate::trainer::{RunState, RunStatus, TrainOptions, TrainSummary, TrainerChoice, run};

/// Run the trainer and print its events and artifacts.
pub fn execute(o: &TrainOptions) -> Result<Outcome> {
    let s = run(o)?;
    Ok(Outcome::of(to_text(&s), &s))
}

/// The human-readable summary.
fn to_text(s: &TrainSummary) -> String {
    let mut t = format!(
        "trainer {} finished: {} events → {}\n",
        s.trainer,
        s.events,
        s.run.display()
    );
    for a in &s.artifacts {
        match a.rows {
            Some(r) => t.push_str(&format!(
                "  {:<10} {} ({r} rows)\n",
                a.kind.as_str(),
                a.path
            )),
            None => t.push_str(&format!("  {:<10} {}\n", a.kind.as_str(), a.path)),
        }
    }
    if let Some(m) = &s.rvq {
        for (name, st) in [("spatial", &m.spatial), ("temporal", &m.temporal)] {
            let last = st
                .levels
                .last()
                .map(|l| l.relative_error)
                .unwrap_or(f64::NAN);
            let nmi = |x: &Option<crate::analysis::clusters::Separation>| {
                x.map(|v| format!("{:.3}", v.nmi))
                    .unwrap_or_else(|| "-".into())
            };
            t.push_str(&format!(
                "  {name:<9} {} levels, residual {:.4}; level-1 NMI task {} mode {}\n",
                st.levels.len(),
                last,
                nmi(&st.task),
                nmi(&st.mode)
            ));
        }
    }
    t
}

/// `train` as a pipeline stage: it writes a run directory.
const STAGE: StageSpec = StageSpec {
    command: "train",
    out_key: "out",
    writes: writes_output,
    records_provenance: false,
};

impl StageCommand for TrainArgs {
    fn spec() -> StageSpec {
        STAGE
    }

    fn io(&self) -> StageIo {
        let o = &self.options;
        let ds = Dataset::at(&o.dataset);
        let mut inputs: Vec<Input> = dataset_inputs(&o.dataset).into();
        inputs.push(Input::File(ds.chunks()));
        inputs.push(Input::Optional(ds.swap_pairs()));
        if let Some(e) = &o.encode {
            inputs.extend(dataset_inputs(e));
        }
        if let TrainerChoice::External(spec) = &o.trainer {
            inputs.extend(crate::trainer::spec::spec_inputs(spec));
        }
        StageIo {
            inputs,
            outputs: vec![RunStatus::path(&o.out)],
            owned: o.out.clone(),
            stamp: stamp_path(&o.out, "train"),
        }
    }

    /// A run counts as done only when it succeeded.
    fn done(&self, io: &StageIo) -> bool {
        io.outputs.iter().all(|o| o.exists())
            && RunStatus::read(&io.owned).is_ok_and(|s| s.state == RunState::Succeeded)
    }

    /// A failed or interrupted training run is not a result: the next attempt replaces it.
    fn failed_attempt(&self, io: &StageIo) -> bool {
        RunStatus::read(&io.owned).is_ok_and(|s| s.state != RunState::Succeeded)
    }
}
