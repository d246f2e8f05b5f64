//! `train`: the trainer plugin protocol. momo-data writes `RUN/manifest.json` (what to read,
//! parameters, seed, where to write), runs the trainer — the built-in `rvq` in-process, or an
//! external program from a `SPEC.toml` with `MOMO_MANIFEST` set — and collects the JSON-lines
//! events it prints (progress, log, artifact) into `RUN/events.jsonl`. Artifacts are checked
//! against their schemas; `RUN/status.json` says whether the run succeeded. A failed,
//! interrupted or timed-out run stays on disk marked `failed`, and nothing downstream
//! (`report --latents`, `run`'s cache) takes it for a finished one.

pub mod artifacts;
pub mod external;
pub mod protocol;
pub mod quantize;
pub mod rvq;
pub mod spec;

use std::collections::BTreeMap;

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::dataset::Dataset;
use crate::error::Invalid;
use crate::error::{Error, IoContext, Result};
use crate::manifest::Manifest;

pub use protocol::*;

/// Where a trainer comes from.
#[derive(Debug, Clone)]
pub enum TrainerChoice {
    /// The built-in residual k-means tokenizer.
    Rvq,
    /// An external program described by a spec file.
    External(PathBuf),
}

/// The bundled trainers: a name that stands for a spec file shipped with momo-data.
pub const BUNDLED: [(&str, &str); 3] = [
    ("momo", "momo/momo.toml"),
    ("lerobot-act", "lerobot/act.toml"),
    ("lerobot-momo", "lerobot/momo.toml"),
];

/// Where the bundled trainers live: `$MOMO_TRAINERS` when set, else the `trainers/` directory
/// of the source tree the binary was built from.
pub fn trainers_dir() -> PathBuf {
    match std::env::var_os("MOMO_TRAINERS") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => Path::new(env!("CARGO_MANIFEST_DIR")).join("trainers"),
    }
}

impl TrainerChoice {
    /// `rvq`, a bundled trainer's name (`momo`), or a path to a `.toml` spec.
    pub fn parse(s: &str) -> Result<TrainerChoice> {
        if s == "rvq" {
            return Ok(TrainerChoice::Rvq);
        }
        spec::choose("trainer", "rvq", s, &BUNDLED).map(TrainerChoice::External)
    }
}

/// What `train` is asked to do: the `momo-data train` options (the doc comments are the
/// `--help` text).
#[derive(Debug, Clone, clap::Args)]
pub struct TrainOptions {
    /// The training dataset (after `features`; `pair-swaps` optional).
    pub dataset: PathBuf,
    /// `rvq` (built in, no Python), `momo` (the MoMo model in PyTorch, trainers/momo),
    /// `lerobot-act` (LeRobot's ACT through lerobot-train, trainers/lerobot), `lerobot-momo`
    /// (MoMo through lerobot-train, as the lerobot_policy_momo plugin) or a trainer spec file
    /// (*.toml).
    #[arg(long, value_name = "rvq|momo|lerobot-act|lerobot-momo|SPEC.toml", default_value = "rvq", value_parser = TrainerChoice::parse)]
    pub trainer: TrainerChoice,
    /// The run directory (must not exist unless --force).
    #[arg(long, value_name = "RUN")]
    pub out: PathBuf,
    /// Also encode this dataset's chunks (rollouts, `source = rollout`) for `report --latents`.
    #[arg(long, value_name = "EVAL_DATASET")]
    pub encode: Option<PathBuf>,
    /// Override a trainer parameter, KEY=VALUE (TOML value; lists also as a,b,c).
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_set)]
    pub set: Vec<(String, String)>,
    /// Seed passed to the trainer.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Stop the trainer after this many seconds (overrides the spec's timeout_s).
    #[arg(long, value_name = "SECONDS")]
    pub timeout: Option<f64>,
    /// Replace an existing run directory.
    #[arg(long)]
    pub force: bool,
}

/// Parse `--set KEY=VALUE` (clap's value parser: the message is shown under the flag).
pub(crate) fn parse_set(s: &str) -> Result<(String, String), Invalid> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?} is not KEY=VALUE"))?;
    if k.trim().is_empty() {
        return Err(format!("{s:?}: empty key").into());
    }
    Ok((k.trim().to_string(), v.to_string()))
}

/// What `train` did.
#[derive(Debug, Clone, Serialize)]
pub struct TrainSummary {
    pub run: PathBuf,
    pub trainer: String,
    pub events: usize,
    pub artifacts: Vec<ArtifactRecord>,
    /// The last metrics a progress event carried.
    pub metrics: BTreeMap<String, f64>,
    /// The built-in trainer's summary (`metrics.json`), when it ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rvq: Option<rvq::RvqMetrics>,
}

/// `status.json` while the trainer runs: this process's pid and host, so another
/// `momo-data` can tell a live run from one whose process died.
fn running_status(trainer: &str) -> RunStatus {
    RunStatus {
        protocol_version: PROTOCOL_VERSION,
        state: RunState::Running,
        trainer: trainer.to_string(),
        exit_code: None,
        cause: None,
        stderr_tail: None,
        events: 0,
        artifacts: vec![],
        pid: Some(std::process::id()),
        host: Some(hostname()),
    }
}

/// `status.json` of a run whose trainer finished and whose artifacts passed their checks.
fn succeeded_status(
    trainer: &str,
    exit_code: Option<i32>,
    events: usize,
    artifacts: Vec<ArtifactRecord>,
) -> RunStatus {
    RunStatus {
        protocol_version: PROTOCOL_VERSION,
        state: RunState::Succeeded,
        trainer: trainer.to_string(),
        exit_code,
        cause: None,
        stderr_tail: None,
        events,
        artifacts,
        pid: None,
        host: None,
    }
}

fn fail_status(
    trainer: &str,
    cause: &str,
    exit_code: Option<i32>,
    stderr_tail: Option<String>,
    events: usize,
) -> RunStatus {
    RunStatus {
        protocol_version: PROTOCOL_VERSION,
        state: RunState::Failed,
        trainer: trainer.to_string(),
        exit_code,
        cause: Some(cause.to_string()),
        stderr_tail,
        events,
        artifacts: Vec::new(),
        pid: None,
        host: None,
    }
}

fn abs(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).at(p)
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

/// The dataset paths a manifest names.
pub fn dataset_paths(dir: &Path) -> Result<(DatasetPaths, Manifest)> {
    let dir = abs(dir)?;
    let ds = Dataset::at(&dir);
    let m = ds.read_manifest()?;
    let rm = ds.robomimic();
    let le = ds.lerobot();
    Ok((
        DatasetPaths {
            dir: s(&dir),
            momo_json: s(&ds.manifest_path()),
            robomimic: rm.is_file().then(|| s(&rm)),
            lerobot: le.is_dir().then(|| s(&le)),
            fps: m.fps,
            joint_names: m.joint_names.clone(),
            episodes: m.episodes.len(),
        },
        m,
    ))
}

/// A failure of the trainer itself (as opposed to bad options).
pub struct Failure {
    pub cause: String,
    pub exit_code: Option<i32>,
    pub stderr_tail: Option<String>,
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        Failure {
            cause: e.to_string(),
            exit_code: None,
            stderr_tail: None,
        }
    }
}

/// The dataset's feature files as a trainer sees them (`None` before `features` ran).
fn feature_paths(ds: &Dataset, manifest: &Manifest) -> Option<FeaturePaths> {
    if ds.chunks().is_file() {
        let params = manifest
            .provenance
            .iter()
            .find(|r| r.stage == "features")
            .map(|r| r.parameters.clone())
            .unwrap_or(serde_json::Value::Null);
        let sp = ds.swap_pairs();
        Some(FeaturePaths {
            chunks: s(&ds.chunks()),
            arrays: s(&ds.feature_arrays()),
            swap_pairs: sp.is_file().then(|| s(&sp)),
            params,
        })
    } else {
        None
    }
}

/// The trainer, its parameters (defaults and `--set`), timeout and spec.
type Choice = (
    TrainerInfo,
    BTreeMap<String, serde_json::Value>,
    Option<f64>,
    Option<spec::Spec>,
);

/// Resolve `--trainer` and `--set` before anything is written.
fn choose_trainer(o: &TrainOptions, has_features: bool, fdir: &Path) -> Result<Choice> {
    Ok(match &o.trainer {
        TrainerChoice::Rvq => {
            let params = spec::apply_sets(rvq::default_params(), &o.set, "the built-in rvq")?;
            rvq::RvqParams::from_map(&params)?;
            if !has_features {
                return Err(Error::input(
                    fdir,
                    crate::dataset::CHUNKS,
                    "missing: the rvq trainer encodes the feature chunks (run `momo-data features` first)",
                ));
            }
            (
                TrainerInfo {
                    name: "rvq".into(),
                    spec: None,
                    command: vec![],
                },
                params,
                o.timeout,
                None,
            )
        }
        TrainerChoice::External(path) => {
            let sp = spec::Spec::load(path)?;
            let params = spec::apply_sets(sp.params.clone(), &o.set, &sp.name)?;
            (
                TrainerInfo {
                    name: sp.name.clone(),
                    spec: Some(s(&abs(path)?)),
                    command: sp.command.clone(),
                },
                params,
                o.timeout.or(sp.timeout_s),
                Some(sp),
            )
        }
    })
}

/// The run directory. A first run is written in place, as a live record (`running` with our
/// pid, so a killed run reads as died). A replacement under --force is built in a staged
/// sibling and swapped in at the end: the old run stays whole until the new one is complete.
/// Returns the final path and the staging, if any.
fn open_run_dir(o: &TrainOptions) -> Result<(PathBuf, Option<crate::fsutil::StagedDir>)> {
    let final_run = abs(&o.out)?;
    let staged = if std::fs::symlink_metadata(&o.out).is_ok() {
        if !o.force {
            return Err(Error::Exists {
                path: o.out.clone(),
            });
        }
        Some(crate::fsutil::StagedDir::begin(&final_run, true)?)
    } else {
        if let Some(parent) = final_run.parent() {
            std::fs::create_dir_all(parent).at(parent)?;
        }
        std::fs::create_dir(&final_run).map_err(|e| match e.kind() {
            std::io::ErrorKind::AlreadyExists => Error::Exists {
                path: o.out.clone(),
            },
            _ => Error::io(&final_run, e),
        })?;
        None
    };
    Ok((final_run, staged))
}

/// Run `train`.
pub fn run(o: &TrainOptions) -> Result<TrainSummary> {
    // Everything that can be checked before the run directory exists is checked first.
    let (dataset, manifest) = dataset_paths(&o.dataset)?;
    let ds = Dataset::at(&dataset.dir);
    let fdir = ds.features_dir();
    let features = feature_paths(&ds, &manifest);
    let encode = match &o.encode {
        Some(e) => Some(dataset_paths(e)?.0),
        None => None,
    };
    let (info, params, timeout, spec) = choose_trainer(o, features.is_some(), &fdir)?;
    if let Some(t) = timeout
        && !(t > 0.0 && t.is_finite())
    {
        return Err(Error::Usage(format!(
            "timeout must be a positive number of seconds, not {t}"
        )));
    }

    let (final_run, staged) = open_run_dir(o)?;
    let run = match &staged {
        Some(st) => abs(st.path())?,
        None => final_run.clone(),
    };
    let mut rm = RunManifest {
        protocol_version: PROTOCOL_VERSION,
        tool_version: env!("CARGO_PKG_VERSION").into(),
        trainer: info.clone(),
        dataset,
        features,
        encode,
        params,
        seed: o.seed,
        output_dir: s(&run),
        schemas: SchemaVersions {
            momo: crate::manifest::SCHEMA_VERSION,
            protocol: PROTOCOL_VERSION,
            latents_table: "latents.table.json".into(),
        },
    };
    let manifest_path = run.join("manifest.json");
    write_manifest(&manifest_path, &rm)?;
    running_status(&info.name).write(&run)?;

    let mut log = EventLog::create(&run)?;
    let (outcome, rvq_metrics) = match &spec {
        None => match rvq::train(&rm, &mut log) {
            Ok(m) => (Ok(None), Some(m)),
            Err(e) => (Err(Failure::from(e)), None),
        },
        Some(sp) => (
            external::run(sp, &manifest_path, &run, timeout, &mut log),
            None,
        ),
    };
    log.finish();
    let outcome = outcome.and_then(|code| {
        let artifacts = artifacts::check_artifacts(&run, &log.artifacts)?;
        Ok((code, artifacts))
    });
    if crate::interrupt::requested() {
        // Whatever the trainer reached, a signal makes the run a failed one; a replacement
        // is dropped (the old run stays).
        if staged.is_none() {
            fail_status(&info.name, "interrupted (Ctrl-C)", None, None, log.count).write(&run)?;
        }
        return Err(Error::Interrupted);
    }
    // Put a staged replacement in place, its manifest naming where it now lives.
    let commit = |rm: &mut RunManifest, staged: Option<crate::fsutil::StagedDir>| -> Result<()> {
        if let Some(st) = staged {
            rm.output_dir = s(&final_run);
            write_manifest(&manifest_path, rm)?;
            st.commit()?;
        }
        Ok(())
    };
    match outcome {
        Ok((code, artifacts)) => {
            succeeded_status(&info.name, code, log.count, artifacts.clone()).write(&run)?;
            commit(&mut rm, staged)?;
            Ok(TrainSummary {
                run: final_run,
                trainer: info.name,
                events: log.count,
                artifacts,
                metrics: log.last_metrics.clone(),
                rvq: rvq_metrics,
            })
        }
        Err(f) => {
            fail_status(
                &info.name,
                &f.cause,
                f.exit_code,
                f.stderr_tail.clone(),
                log.count,
            )
            .write(&run)?;
            commit(&mut rm, staged)?;
            Err(failed(&final_run, &info.name, &f))
        }
    }
}

/// `RUN/manifest.json`.
fn write_manifest(path: &Path, rm: &RunManifest) -> Result<()> {
    crate::fsutil::write_atomic(
        path,
        (serde_json::to_string_pretty(rm).expect("json") + "\n").as_bytes(),
    )
}

/// The error of a failed run: the cause and the trainer's last stderr lines.
fn failed(run: &Path, trainer: &str, f: &Failure) -> Error {
    let mut cause = format!("trainer {trainer:?} failed: {}", f.cause);
    if let Some(t) = &f.stderr_tail
        && !t.trim().is_empty()
    {
        cause.push_str("\n--- stderr (last lines) ---\n");
        cause.push_str(t.trim_end());
    }
    cause.push_str("\n(the run is marked failed in status.json)");
    Error::input(run, "trainer", cause)
}
