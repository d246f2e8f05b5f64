//! Staged pipelines (`momo-data run PIPELINE.toml`): the file is validated as a whole
//! ([`config`]), the stages run in dependency order, and a stage is skipped when the stamp of
//! its inputs' content hashes and its parameters matches the one it left last time and its
//! outputs are still there ([`cache`]).

pub mod cache;
pub mod config;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::cli::Command;
use crate::commands::dispatch::{Outcome, dispatch};
use crate::dataset::Dataset;
use crate::error::{Error, IoContext, Result};
use cache::{HashCache, Input, Stamp};
pub use config::{Pipeline, Stage};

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

fn dataset_inputs(ds: &Path) -> [Input; 2] {
    let ds = Dataset::at(ds);
    [
        Input::File(ds.robomimic()),
        Input::Manifest(ds.manifest_path()),
    ]
}

/// The I/O of a stage command.
pub fn stage_io(cmd: &Command) -> StageIo {
    let stamp = crate::dataset::stamp_path;
    match cmd {
        Command::Synth(a) => StageIo {
            inputs: vec![],
            outputs: vec![a.out.join("annotations.csv")],
            owned: a.out.clone(),
            stamp: stamp(&a.out, "synth"),
        },
        Command::Ingest(a) => {
            let mut inputs: Vec<Input> = a.inputs.iter().map(|p| Input::Tree(p.clone())).collect();
            if let Some(c) = &a.settings.annotations {
                inputs.push(Input::File(c.clone()));
            }
            StageIo {
                inputs,
                outputs: vec![Dataset::at(&a.out).manifest_path()],
                owned: a.out.clone(),
                stamp: stamp(&a.out, "ingest"),
            }
        }
        Command::Features(a) => {
            let ds = Dataset::at(&a.dataset);
            StageIo {
                inputs: dataset_inputs(&a.dataset).into(),
                outputs: vec![ds.chunks(), ds.feature_arrays()],
                owned: ds.features_dir(),
                stamp: stamp(&a.dataset, "features"),
            }
        }
        Command::PairSwaps(a) => {
            let ds = Dataset::at(&a.dataset);
            let mut inputs: Vec<Input> = dataset_inputs(&a.dataset).into();
            inputs.push(Input::File(ds.chunks()));
            StageIo {
                inputs,
                outputs: vec![ds.swap_pairs(), ds.swap_pair_arrays()],
                owned: ds.swap_pairs(),
                stamp: stamp(&a.dataset, "pair-swaps"),
            }
        }
        Command::Train(a) => {
            let ds = Dataset::at(&a.dataset);
            let mut inputs: Vec<Input> = dataset_inputs(&a.dataset).into();
            inputs.push(Input::File(ds.chunks()));
            inputs.push(Input::Optional(ds.swap_pairs()));
            if let Some(e) = &a.encode {
                inputs.extend(dataset_inputs(e));
            }
            if a.trainer != "rvq" {
                let spec = PathBuf::from(&a.trainer);
                inputs.push(Input::File(spec.clone()));
                // The files a spec's command names (its scripts) count as inputs too.
                if let Ok(s) = crate::trainer::spec::Spec::load(&spec) {
                    for part in &s.command {
                        let p = s.dir.join(part);
                        if p.is_file() {
                            inputs.push(Input::File(p));
                        }
                    }
                }
            }
            StageIo {
                inputs,
                outputs: vec![a.out.join("status.json")],
                owned: a.out.clone(),
                stamp: stamp(&a.out, "train"),
            }
        }
        Command::Report(a) => {
            let mut inputs: Vec<Input> = dataset_inputs(&a.eval_dataset).into();
            // a dataset directory or its momo.json (resolved when hashed: it may not exist yet)
            if let Some(t) = &a.train {
                inputs.push(Input::Manifest(t.clone()));
            }
            inputs.extend(a.latents.iter().map(|l| Input::File(l.clone())));
            inputs.extend(a.ratings.iter().map(|l| Input::File(l.clone())));
            inputs.extend(a.segments.iter().map(|l| Input::File(l.clone())));
            StageIo {
                inputs,
                outputs: vec![a.out.clone()],
                owned: a.out.clone(),
                stamp: stamp(&a.out, "report"),
            }
        }
        other => unreachable!("{} is not a stage command", other.name()),
    }
}

/// Whether a finished stage's outputs are all there (a run must have succeeded).
fn outputs_present(io: &StageIo, command: &str) -> bool {
    io.outputs.iter().all(|o| o.exists())
        && (command != "train"
            || crate::trainer::RunStatus::read(&io.owned)
                .is_ok_and(|s| s.state == crate::trainer::RunState::Succeeded))
}

/// What `run` is asked to do.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub pipeline: PathBuf,
    pub workdir: Option<PathBuf>,
    /// Stages to re-run even when up to date.
    pub force: Vec<String>,
    /// Validate only.
    pub check: bool,
    /// Report what would run.
    pub dry_run: bool,
}

/// One stage's fate.
#[derive(Debug, Clone, Serialize)]
pub struct StageReport {
    pub name: String,
    pub command: String,
    /// `ran`, `skipped` (up to date), `would-run`, `up-to-date` (dry run), `checked`.
    pub status: String,
    /// Why it ran: `forced`, `new`, `changed`, `outputs missing`, `upstream ran`.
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

/// Parse and validate a pipeline file.
pub fn load(path: &Path) -> Result<Pipeline> {
    let text = std::fs::read_to_string(path).at(path)?;
    config::parse(&text).map_err(|list| Error::Many {
        summary: format!(
            "{}: invalid pipeline ({} problem(s))",
            path.display(),
            list.len()
        ),
        list,
    })
}

/// `<workdir>/.momo/pending/<stage>.json`: written before a stage runs and removed once its
/// output, provenance and stamp are all in place. Outside every output on purpose, so it
/// survives a `--force` replacement: after a kill at any point, the next run knows the output
/// (if any) is the pipeline's own and runs the stage again.
fn pending_marker(workdir: &Path, stage: &str) -> PathBuf {
    workdir
        .join(crate::dataset::STAMPS)
        .join("pending")
        .join(format!("{stage}.json"))
}

fn decide(
    stage: &Stage,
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
    let stamp = Stamp::compute(&stage.name, &stage.command, &stage.args, inputs);
    let reason = if forced {
        Some("forced".to_string())
    } else if pending {
        Some("interrupted last time".to_string())
    } else {
        match Stamp::read(&io.stamp) {
            None => Some("new".to_string()),
            Some(old) if old.key != stamp.key => Some("changed".to_string()),
            Some(_) if !outputs_present(io, &stage.command) => Some("outputs missing".to_string()),
            Some(_) => None,
        }
    };
    Ok((stamp, reason))
}

/// Run (or check) a pipeline. Running changes the process's working directory to the
/// workdir, so that every relative path of the file resolves there.
pub fn run(o: &RunOptions) -> Result<RunSummary> {
    let started = Instant::now();
    let file = std::path::absolute(&o.pipeline).at(&o.pipeline)?;
    let pipeline = load(&file)?;
    for f in &o.force {
        if !pipeline.stages.iter().any(|s| &s.name == f) {
            let names: Vec<&str> = pipeline.stages.iter().map(|s| s.name.as_str()).collect();
            return Err(Error::Usage(format!(
                "--force {f}: no such stage (stages: {})",
                names.join(", ")
            )));
        }
    }
    if o.check {
        // Validation only: nothing is created, not even the workdir.
        let workdir = match &o.workdir {
            Some(w) => std::path::absolute(w).at(w)?,
            None => std::env::current_dir().map_err(|e| Error::io(".", e))?,
        };
        let stages = pipeline
            .stages
            .iter()
            .map(|s| StageReport {
                name: s.name.clone(),
                command: s.command.clone(),
                status: "checked".into(),
                reason: None,
                seconds: 0.0,
                output: s.output.clone(),
                summary: None,
            })
            .collect();
        return Ok(RunSummary {
            pipeline: pipeline.name,
            file,
            workdir,
            stages,
            seconds: started.elapsed().as_secs_f64(),
            report: None,
        });
    }
    let workdir = match &o.workdir {
        Some(w) => {
            std::fs::create_dir_all(w).at(w)?;
            std::path::absolute(w).at(w)?
        }
        None => std::env::current_dir().map_err(|e| Error::io(".", e))?,
    };
    // Relative paths in the file (and in every stage's options) resolve against the workdir.
    std::env::set_current_dir(&workdir).map_err(|e| Error::io(&workdir, e))?;

    // Outputs that exist but were not written by a pipeline are not overwritten unasked.
    let commands: Vec<Command> = pipeline
        .stages
        .iter()
        .map(|s| s.parse(false).expect("validated"))
        .collect();
    let ios: Vec<StageIo> = commands.iter().map(stage_io).collect();
    refuse_unowned(&pipeline, &ios, &workdir, o, &file)?;
    let report_dir = pipeline
        .stages
        .iter()
        .rev()
        .find(|s| s.command == "report")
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
            // Inputs of a stage after one that would run do not exist (or will change) yet.
            let (status, reason) = if upstream_ran {
                ("would-run", Some("upstream would run".to_string()))
            } else {
                let pending = pending_marker(&workdir, &s.name).exists();
                match decide(s, io, &mut cache, forced, pending) {
                    Ok((_, Some(r))) => ("would-run", Some(r)),
                    Ok((_, None)) => ("up-to-date", None),
                    Err(_) => ("would-run", Some("inputs missing".to_string())),
                }
            };
            ran[i] = status == "would-run";
            reports.push(StageReport {
                name: s.name.clone(),
                command: s.command.clone(),
                status: status.into(),
                reason,
                seconds: 0.0,
                output: s.output.clone(),
                summary: None,
            });
            continue;
        }
        crate::interrupt::check()?;
        let t0 = Instant::now();
        let pending = pending_marker(&workdir, &s.name);
        let (stamp, reason) = decide(s, io, &mut cache, forced, pending.exists())?;
        let Some(reason) = reason else {
            eprintln!("[{}/{total}] {} ({}): up to date", i + 1, s.name, s.command);
            reports.push(StageReport {
                name: s.name.clone(),
                command: s.command.clone(),
                status: "skipped".into(),
                reason: None,
                seconds: t0.elapsed().as_secs_f64(),
                output: s.output.clone(),
                summary: None,
            });
            continue;
        };
        eprintln!(
            "[{}/{total}] {} ({}): running ({reason})",
            i + 1,
            s.name,
            s.command
        );
        let summary = execute(&pipeline, s, io, &stamp, &pending, &file)?;
        ran[i] = true;
        let secs = t0.elapsed().as_secs_f64();
        eprintln!("      done in {secs:.1} s");
        reports.push(StageReport {
            name: s.name.clone(),
            command: s.command.clone(),
            status: "ran".into(),
            reason: Some(reason),
            seconds: secs,
            output: s.output.clone(),
            summary: Some(summary),
        });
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

/// Outputs that exist but were not written by a pipeline are not overwritten unasked: every
/// such stage is listed (a failed training run, an interrupted stage or `--force NAME` is not
/// refused).
fn refuse_unowned(
    pipeline: &Pipeline,
    ios: &[StageIo],
    workdir: &Path,
    o: &RunOptions,
    file: &Path,
) -> Result<()> {
    let mut problems = Vec::new();
    for (s, io) in pipeline.stages.iter().zip(ios) {
        // A failed or interrupted training run is not a result: the next attempt replaces it.
        let failed_run = s.command == "train"
            && crate::trainer::RunStatus::read(&io.owned)
                .is_ok_and(|st| st.state != crate::trainer::RunState::Succeeded);
        let pending = pending_marker(workdir, &s.name).exists();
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
fn execute(
    pipeline: &Pipeline,
    s: &Stage,
    io: &StageIo,
    stamp: &Stamp,
    pending: &Path,
    file: &Path,
) -> Result<serde_json::Value> {
    let force = io.owned.exists();
    let cmd = s
        .parse(force)
        .map_err(|e| Error::Usage(format!("stage {:?}: {e}", s.name)))?;
    // The marker first, then the stamp is removed: an interrupted stage must not look
    // finished, nor its output foreign.
    let marker_dir = pending.parent().expect("marker has a parent");
    std::fs::create_dir_all(marker_dir).at(marker_dir)?;
    crate::fsutil::write_atomic(
        pending,
        (serde_json::json!({"stage": s.name, "stamp": stamp.key}).to_string() + "\n").as_bytes(),
    )?;
    if io.stamp.exists() {
        std::fs::remove_file(&io.stamp).at(&io.stamp)?;
    }
    let outcome = dispatch(cmd).map_err(|e| Error::Input {
        path: file.to_path_buf(),
        field: format!("stage {:?} ({}, line {})", s.name, s.command, s.line),
        cause: e.to_string(),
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
    let ds = match s.command.as_str() {
        "ingest" | "features" | "pair-swaps" => s.output.clone(),
        _ => return Ok(()),
    };
    let ds = Dataset::at(ds);
    let manifest = ds.read_manifest()?;
    ds.record_stage(
        manifest,
        crate::manifest::StageRecord {
            stage: format!("run:{}", s.name),
            tool_version: env!("CARGO_PKG_VERSION").into(),
            parameters: serde_json::json!({
                "pipeline": p.name,
                "file": file.file_name().map(|f| f.to_string_lossy().into_owned()),
                "command": s.command,
                "args": s.args,
                "stamp": stamp.key,
            }),
            inputs: stamp.inputs.keys().cloned().collect(),
        },
    )
}
