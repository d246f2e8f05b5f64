//! Staged pipelines (`momo-data run PIPELINE.toml`): the file is validated as a whole
//! ([`config`]), the stages run in dependency order, and a stage is skipped when the stamp of
//! its inputs' content hashes and its parameters matches the one it left last time and its
//! outputs are still there ([`cache`]).

pub mod cache;
pub mod config;
pub mod stage;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::dataset::Dataset;
use crate::error::{Error, IoContext, Result};
use crate::outcome::Outcome;
use cache::{HashCache, Input, Stamp};
pub use config::{Pipeline, Stage};
use stage::{CommandLine, StageCommand, StageIo};

/// What `run` is asked to do: the `momo-data run` options (the doc comments are the `--help`
/// text).
#[derive(Debug, Clone, clap::Args)]
pub struct RunOptions {
    /// The pipeline file.
    pub pipeline: PathBuf,
    /// Directory relative paths in the file resolve against (default: the current directory).
    #[arg(long, value_name = "DIR")]
    pub workdir: Option<PathBuf>,
    /// Re-run these stages even if they are up to date (comma-separated stage names).
    #[arg(long, value_name = "STAGE", value_delimiter = ',')]
    pub force: Vec<String>,
    /// Only validate the pipeline file.
    #[arg(long)]
    pub check: bool,
    /// Show which stages would run, without running them.
    #[arg(long, conflicts_with = "check")]
    pub dry_run: bool,
}

/// One stage's fate.
#[derive(Debug, Clone, Serialize)]
pub struct StageReport {
    pub name: String,
    pub command: String,
    /// `ran`, `skipped` (up to date), `would-run`, `up-to-date` (dry run), `checked`.
    pub status: String,
    /// Why it ran: `forced`, `new`, `changed`, `outputs missing`, `interrupted last time`,
    /// `upstream ran`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    pub seconds: f64,
    pub output: PathBuf,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub summary: Option<serde_json::Value>,
}

/// What `run` did.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub pipeline: String,
    pub file: PathBuf,
    pub workdir: PathBuf,
    pub stages: Vec<StageReport>,
    pub seconds: f64,
    /// The report's index.html (or its directory) when a report stage exists.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub report: Option<PathBuf>,
}

/// Parse and validate a pipeline file, its stages as `C` parses them.
pub fn load<C: CommandLine>(path: &Path) -> Result<Pipeline> {
    let text = std::fs::read_to_string(path).at(path)?;
    config::parse::<C>(&text).map_err(|list| Error::Many {
        summary: format!(
            "{}: invalid pipeline ({} problem(s))",
            path.display(),
            list.len()
        ),
        list,
    })
}

/// Load and validate the pipeline `o` names, and the stages its `--force` names: every check
/// that needs nothing on disk besides the file (a caller runs it before creating the workdir).
pub fn load_for<C: CommandLine>(o: &RunOptions) -> Result<Pipeline> {
    let file = std::path::absolute(&o.pipeline).at(&o.pipeline)?;
    let pipeline = load::<C>(&file)?;
    for f in &o.force {
        if !pipeline.stages.iter().any(|s| &s.name == f) {
            let names: Vec<&str> = pipeline.stages.iter().map(|s| s.name.as_str()).collect();
            return Err(Error::Usage(format!(
                "--force {f}: no such stage (stages: {})",
                names.join(", ")
            )));
        }
    }
    Ok(pipeline)
}

/// `<workdir>/.momo/pending/<stage>-<hash of its output>.json`: written before a stage runs and
/// removed once its output, provenance and stamp are all in place. Outside every output on
/// purpose, so it survives a `--force` replacement: after a kill at any point, the next run
/// knows the output (if any) is the pipeline's own and runs the stage again. Keyed by the
/// output the marker speaks for, not by the stage's name alone: two pipelines in one workdir
/// (`momo.toml` and `expert.toml` both have a `rollouts` stage) must not take or clear each
/// other's markers.
fn pending_marker(workdir: &Path, s: &Stage) -> PathBuf {
    let output = crate::fsutil::sha256_bytes(s.output.to_string_lossy().as_bytes());
    workdir
        .join(crate::dataset::STAMPS)
        .join("pending")
        .join(format!("{}-{}.json", s.name, &output[..12]))
}

fn decide(
    stage: &Stage,
    cmd: &dyn StageCommand,
    io: &StageIo,
    cache: &mut HashCache,
    forced: bool,
    pending: bool,
) -> Result<(Stamp, Option<String>)> {
    let mut inputs = BTreeMap::new();
    for i in &io.inputs {
        let (p, h) = match i {
            Input::File(p) | Input::Optional(p) | Input::Tree(p) | Input::Manifest(p) => {
                (p, cache.input(i))
            }
        };
        let h = h.map_err(|e| {
            Error::input(
                p,
                format!("input of stage {:?}", stage.name),
                format!("{e} (is the stage that writes it listed and referenced with @?)"),
            )
        })?;
        inputs.insert(p.to_string_lossy().into_owned(), h);
    }
    let stamp = Stamp::compute(&stage.name, stage.spec.command, &stage.args, inputs);
    let reason = if forced {
        Some("forced".to_string())
    } else if pending {
        Some("interrupted last time".to_string())
    } else {
        match Stamp::read(&io.stamp) {
            None => Some("new".to_string()),
            Some(old) if old.key != stamp.key => Some("changed".to_string()),
            Some(_) if !cmd.done(io) => Some("outputs missing".to_string()),
            Some(_) => None,
        }
    };
    Ok((stamp, reason))
}

impl StageReport {
    fn of(
        s: &Stage,
        status: &str,
        reason: Option<String>,
        seconds: f64,
        summary: Option<serde_json::Value>,
    ) -> StageReport {
        StageReport {
            name: s.name.clone(),
            command: s.spec.command.to_string(),
            status: status.into(),
            reason,
            seconds,
            output: s.output.clone(),
            summary,
        }
    }
}

/// How a stage's command runs: the binary passes its dispatcher (`commands::dispatch`), so
/// the pipeline needs no knowledge of the commands beyond their parsed command lines.
pub type Runner<'a, C> = &'a dyn Fn(<C as CommandLine>::Command) -> Result<Outcome>;

/// Run (or check) a pipeline, each stage's command through `runner`, in the current
/// directory: the relative paths of the file mean "under the workdir" and are recorded as
/// written (in stamps, `momo.json` provenance, the report), so a workdir's outputs do not
/// depend on where it lives. This function never changes the process's directory; a caller
/// running a pipeline elsewhere changes into it first, as `momo-data run --workdir` does
/// (`commands::run`). A `workdir` other than the current directory is refused.
pub fn run<C: CommandLine>(o: &RunOptions, runner: Runner<C>) -> Result<RunSummary> {
    let started = Instant::now();
    let file = std::path::absolute(&o.pipeline).at(&o.pipeline)?;
    let pipeline = load_for::<C>(o)?;
    if o.check {
        return checked(o, pipeline, file, started);
    }
    let workdir = std::env::current_dir().map_err(|e| Error::io(".", e))?;
    if let Some(w) = &o.workdir
        && w.canonicalize().ok().as_ref() != workdir.canonicalize().ok().as_ref()
    {
        return Err(Error::Usage(format!(
            "workdir {}: a pipeline runs in the current directory ({}); change into the workdir first",
            w.display(),
            workdir.display()
        )));
    }

    // Outputs that exist but were not written by a pipeline are not overwritten unasked.
    let commands: Vec<C::Command> = pipeline
        .stages
        .iter()
        .map(|s| s.parse::<C>(false).expect("validated"))
        .collect();
    let stage_cmds: Vec<&dyn StageCommand> = commands
        .iter()
        .map(|c| C::as_stage(c).expect("validated: a stage command"))
        .collect();
    let ios: Vec<StageIo> = stage_cmds.iter().map(|c| c.io()).collect();
    refuse_unowned(&pipeline, &stage_cmds, &ios, &workdir, o, &file)?;
    let report_dir = pipeline
        .stages
        .iter()
        .rev()
        .find(|s| s.spec.command == "report")
        .map(|s| workdir.join(&s.output));
    let report = report_dir.map(|d| d.join("index.html"));
    let mut reports = Vec::new();
    let mut cache = HashCache::load(&workdir);
    let mut ran = vec![false; pipeline.stages.len()];
    let total = pipeline.stages.len();
    for (i, s) in pipeline.stages.iter().enumerate() {
        let io = &ios[i];
        let forced = o.force.contains(&s.name);
        let upstream_ran = s.deps.iter().any(|d| ran[*d]);
        if o.dry_run {
            let (status, reason) = would_run(
                s,
                stage_cmds[i],
                io,
                &mut cache,
                forced,
                upstream_ran,
                &workdir,
            );
            ran[i] = status == "would-run";
            reports.push(StageReport::of(s, status, reason, 0.0, None));
            continue;
        }
        crate::interrupt::check()?;
        let t0 = Instant::now();
        let pending = pending_marker(&workdir, s);
        let (stamp, reason) = decide(s, stage_cmds[i], io, &mut cache, forced, pending.exists())?;
        let Some(reason) = reason else {
            eprintln!(
                "[{}/{total}] {} ({}): up to date",
                i + 1,
                s.name,
                s.spec.command
            );
            let secs = t0.elapsed().as_secs_f64();
            reports.push(StageReport::of(s, "skipped", None, secs, None));
            continue;
        };
        eprintln!(
            "[{}/{total}] {} ({}): running ({reason})",
            i + 1,
            s.name,
            s.spec.command
        );
        let summary = execute::<C>(runner, &pipeline, s, io, &stamp, &pending, &file)?;
        ran[i] = true;
        let secs = t0.elapsed().as_secs_f64();
        eprintln!("      done in {secs:.1} s");
        reports.push(StageReport::of(s, "ran", Some(reason), secs, Some(summary)));
    }
    cache.save()?;
    Ok(RunSummary {
        pipeline: pipeline.name,
        file,
        workdir,
        stages: reports,
        seconds: started.elapsed().as_secs_f64(),
        report,
    })
}

/// `run --check`: the file validated, every stage listed; nothing is created, not even the
/// workdir.
fn checked(
    o: &RunOptions,
    pipeline: Pipeline,
    file: PathBuf,
    started: Instant,
) -> Result<RunSummary> {
    let workdir = match &o.workdir {
        Some(w) => std::path::absolute(w).at(w)?,
        None => std::env::current_dir().map_err(|e| Error::io(".", e))?,
    };
    let stages = pipeline
        .stages
        .iter()
        .map(|s| StageReport::of(s, "checked", None, 0.0, None))
        .collect();
    Ok(RunSummary {
        pipeline: pipeline.name,
        file,
        workdir,
        stages,
        seconds: started.elapsed().as_secs_f64(),
        report: None,
    })
}

/// `run --dry-run`'s verdict on one stage: would it run, and why. The inputs of a stage after
/// one that would run do not exist (or will change) yet, so it would run too.
fn would_run(
    s: &Stage,
    cmd: &dyn StageCommand,
    io: &StageIo,
    cache: &mut HashCache,
    forced: bool,
    upstream_ran: bool,
    workdir: &Path,
) -> (&'static str, Option<String>) {
    if upstream_ran {
        return ("would-run", Some("upstream would run".to_string()));
    }
    let pending = pending_marker(workdir, s).exists();
    match decide(s, cmd, io, cache, forced, pending) {
        Ok((_, Some(r))) => ("would-run", Some(r)),
        Ok((_, None)) => ("up-to-date", None),
        Err(_) => ("would-run", Some("inputs missing".to_string())),
    }
}

/// Outputs that exist but were not written by a pipeline are not overwritten unasked: every
/// such stage is listed (a failed training run, an interrupted stage or `--force NAME` is not
/// refused).
fn refuse_unowned(
    pipeline: &Pipeline,
    cmds: &[&dyn StageCommand],
    ios: &[StageIo],
    workdir: &Path,
    o: &RunOptions,
    file: &Path,
) -> Result<()> {
    let mut problems = Vec::new();
    for ((s, io), cmd) in pipeline.stages.iter().zip(ios).zip(cmds) {
        let failed_run = cmd.failed_attempt(io);
        let pending = pending_marker(workdir, s).exists();
        if io.owned.exists()
            && !io.stamp.exists()
            && !failed_run
            && !pending
            && !o.force.contains(&s.name)
        {
            problems.push(format!(
                "line {}: stage {:?}: {} exists but was not written by a pipeline; remove it or pass --force {}",
                s.line,
                s.name,
                io.owned.display(),
                s.name
            ));
        }
    }
    if !problems.is_empty() {
        return Err(Error::Many {
            summary: format!("{}: refusing to overwrite", file.display()),
            list: problems,
        });
    }
    Ok(())
}

/// Run one stage that is not up to date: mark it pending, drop its stamp, run the command,
/// then record provenance, write the stamp and clear the marker (a kill between any two
/// re-runs it). Returns the command's JSON summary.
fn execute<C: CommandLine>(
    runner: Runner<C>,
    pipeline: &Pipeline,
    s: &Stage,
    io: &StageIo,
    stamp: &Stamp,
    pending: &Path,
    file: &Path,
) -> Result<serde_json::Value> {
    let force = io.owned.exists();
    let cmd = s
        .parse::<C>(force)
        .map_err(|e| Error::Usage(format!("stage {:?}: {e}", s.name)))?;
    // The marker first, then the stamp is removed: an interrupted stage must not look
    // finished, nor its output foreign.
    let marker_dir = pending.parent().expect("marker has a parent");
    std::fs::create_dir_all(marker_dir).at(marker_dir)?;
    let mark = serde_json::json!({
        "stage": s.name, "output": s.output, "pipeline": pipeline.name, "stamp": stamp.key,
    });
    crate::fsutil::write_atomic(pending, (mark.to_string() + "\n").as_bytes())?;
    if io.stamp.exists() {
        std::fs::remove_file(&io.stamp).at(&io.stamp)?;
    }
    let outcome = runner(cmd).map_err(|e| Error::Input {
        path: file.to_path_buf(),
        field: format!("stage {:?} ({}, line {})", s.name, s.spec.command, s.line),
        cause: crate::error::Invalid::from_error(e),
    })?;
    let summary = match outcome {
        Outcome::Ok(text, json) => {
            for l in text.lines() {
                eprintln!("      {l}");
            }
            json
        }
        Outcome::Failed(text, _) => {
            return Err(Error::input(
                file,
                format!("stage {:?}", s.name),
                text.trim_end().to_string(),
            ));
        }
    };
    // Provenance, then the stamp, then the marker goes: a kill between any two re-runs it.
    record_provenance(pipeline, s, stamp, file)?;
    stamp.write(&io.stamp)?;
    std::fs::remove_file(pending).at(pending)?;
    let _ = std::fs::remove_dir(marker_dir); // only when empty
    Ok(summary)
}

/// Note the pipeline stage in the dataset's `momo.json` (`provenance`, stage `run:<name>`).
fn record_provenance(p: &Pipeline, s: &Stage, stamp: &Stamp, file: &Path) -> Result<()> {
    if !s.spec.records_provenance {
        return Ok(());
    }
    let ds = Dataset::at(&s.output);
    let manifest = ds.read_manifest()?;
    ds.record_stage(
        manifest,
        crate::manifest::StageRecord {
            stage: format!("run:{}", s.name),
            tool_version: env!("CARGO_PKG_VERSION").into(),
            parameters: serde_json::json!({
                "pipeline": p.name,
                "file": file.file_name().map(|f| f.to_string_lossy().into_owned()),
                "command": s.spec.command,
                "args": s.args,
                "stamp": stamp.key,
            }),
            inputs: stamp.inputs.keys().cloned().collect(),
        },
    )
}
