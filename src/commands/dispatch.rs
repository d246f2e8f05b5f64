//! The one place that turns a parsed command line into the call of its command file, shared by
//! the binary and `run`'s pipeline stages.

use crate::cli::Command;
use crate::commands::{
    features, ingest, inspect, merge, pair_swaps, plan, report, rollout, run, schemas, stats,
    synth, train, validate,
};
use crate::error::Result;
use crate::outcome::Outcome;

/// Run one command; the options go straight through to it.
pub fn dispatch(command: Command) -> Result<Outcome> {
    match command {
        Command::Synth(a) => synth::execute(&a.options),
        Command::Ingest(a) => ingest::execute(a),
        Command::Plan(a) => plan::execute(&a.options),
        Command::Merge(a) => merge::execute(&a.options),
        Command::Features(a) => features::execute(&a),
        Command::PairSwaps(a) => pair_swaps::execute(&a),
        Command::Report(a) => report::execute(&a.options),
        Command::Stats(a) => stats::execute(&a),
        Command::Inspect(a) => inspect::execute(&a.path),
        Command::Validate(a) => validate::execute(&a.dataset),
        Command::Train(a) => train::execute(&a.options),
        Command::Rollout(a) => rollout::execute(&a.options),
        Command::Run(a) => run::execute(&a.options, &dispatch),
        Command::Schemas(a) => schemas::execute(&a),
    }
}
