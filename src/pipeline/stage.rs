//! What the pipeline asks of a command that can be a stage: its facts before the command line
//! is parsed ([`StageSpec`]: the option naming its output, what it writes there, whether the
//! dataset records it), and after ([`StageCommand`]: what it reads and leaves behind). Each
//! command declares both in its own file under `commands/`. The command line they are parsed
//! with is handed in ([`CommandLine`]: the binary's `cli::Cli`), as the dispatcher that runs
//! them is, so the pipeline imports neither.

use std::path::{Path, PathBuf};

use super::cache::Input;
use crate::dataset::Dataset;

/// A stage command's facts, known from its name alone (the pipeline file is checked with
/// them before any command line is parsed).
#[derive(Debug, Clone, Copy)]
pub struct StageSpec {
    /// The subcommand, as typed.
    pub command: &'static str,
    /// The option that names the stage's output (`out`, or `dataset` for the stages that write
    /// into a dataset).
    pub out_key: &'static str,
    /// What the stage writes, given its output: two stages must not write the same place.
    pub writes: fn(&Path) -> PathBuf,
    /// The stage is noted in the output dataset's `momo.json` provenance.
    pub records_provenance: bool,
}

/// The command line a pipeline's stages are parsed with (the binary's `cli::Cli`): a type
/// parameter of the pipeline's calls, so the pipeline never imports the command line that
/// runs it.
pub trait CommandLine {
    /// One parsed command line.
    type Command;

    /// The facts of every command a stage may run, in the order the pipeline documents them.
    fn stage_specs() -> Vec<StageSpec>;

    /// The clap definition: a stage's keys are checked against its subcommand's flags.
    fn definition() -> clap::Command;

    /// Parse `argv`: the program's name, the subcommand, its arguments.
    fn parse(argv: &[String]) -> Result<Self::Command, clap::Error>;

    /// The parsed command as a stage (`None`: a command that cannot be one).
    fn as_stage(command: &Self::Command) -> Option<&dyn StageCommand>;

    /// The facts of the stage command `name`, if it can be one.
    fn stage_spec(name: &str) -> Option<StageSpec> {
        Self::stage_specs().into_iter().find(|s| s.command == name)
    }
}

/// The whole output directory (the `writes` of most stages).
pub fn writes_output(out: &Path) -> PathBuf {
    out.to_path_buf()
}

/// What a stage reads, what it must leave behind, where its stamp goes.
#[derive(Debug, Clone)]
pub struct StageIo {
    pub inputs: Vec<Input>,
    /// Files that must exist for the stage to count as done.
    pub outputs: Vec<PathBuf>,
    /// What the stage replaces (needs `--force` when it exists).
    pub owned: PathBuf,
    pub stamp: PathBuf,
}

/// A parsed stage command line.
pub trait StageCommand {
    /// The command's facts (the same for every command line of it).
    fn spec() -> StageSpec
    where
        Self: Sized;

    /// Its inputs (hashed into the stamp), outputs and stamp.
    fn io(&self) -> StageIo;

    /// Whether a finished stage's outputs are all there (default: every output exists).
    fn done(&self, io: &StageIo) -> bool {
        io.outputs.iter().all(|o| o.exists())
    }

    /// Whether an existing output that no pipeline stamped is a failed attempt that the next
    /// run may replace without `--force` (default: no).
    fn failed_attempt(&self, _io: &StageIo) -> bool {
        false
    }
}

/// The inputs every stage reading a dataset depends on: its Robomimic file (with the part
/// files its demos link to, in a dataset `merge --adopt` made) and `momo.json`.
pub fn dataset_inputs(ds: &Path) -> [Input; 3] {
    let ds = Dataset::at(ds);
    [
        Input::File(ds.robomimic()),
        Input::Optional(ds.robomimic_parts()),
        Input::Manifest(ds.manifest_path()),
    ]
}
