//! `train`: the trainer plugin protocol. momo-data writes `RUN/manifest.json` (what to read,
//! parameters, seed, where to write), runs the trainer — the built-in `rvq` in-process, or an
//! external program from a `SPEC.toml` with `MOMO_MANIFEST` set — and collects the JSON-lines
//! events it prints (progress, log, artifact) into `RUN/events.jsonl`. Artifacts are checked
//! against their schemas; `RUN/status.json` says whether the run succeeded. A failed,
//! interrupted or timed-out run stays on disk marked `failed`, and nothing downstream
//! (`report --latents`, `run`'s cache) takes it for a finished one.

pub mod external;
pub mod quantize;
pub mod rvq;
pub mod spec;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::dataset::Dataset;
use crate::error::{Error, IoContext, Result};
use crate::manifest::Manifest;

/// Version of the protocol: `manifest.json`, the events and `status.json`.
pub const PROTOCOL_VERSION: u32 = 1;

/// Files of a run directory that belong to momo-data, not to the trainer.
pub const RESERVED: [&str; 4] = ["manifest.json", "events.jsonl", "status.json", "stderr.log"];

/// `RUN/manifest.json`: everything a trainer needs to know, as absolute paths.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RunManifest {
    /// [`PROTOCOL_VERSION`].
    pub protocol_version: u32,
    /// Version of momo-data that started the run.
    pub tool_version: String,
    pub trainer: TrainerInfo,
    /// The training dataset.
    pub dataset: DatasetPaths,
    /// `features/` of the training dataset (absent when `features` has not run).
    pub features: Option<FeaturePaths>,
    /// A second dataset (rollouts) whose chunks the trainer should encode with
    /// `source = "rollout"` (`train --encode`), or null.
    pub encode: Option<DatasetPaths>,
    /// Trainer parameters: the spec's (or the built-in's) defaults with `--set` applied.
    pub params: BTreeMap<String, serde_json::Value>,
    /// Seed every random choice of the trainer should derive from.
    pub seed: u64,
    /// Where the trainer writes its artifacts (the run directory; momo-data's own files there
    /// are `manifest.json`, `events.jsonl`, `status.json`, `stderr.log`).
    pub output_dir: String,
    /// Versions of the layouts the trainer reads and writes.
    pub schemas: SchemaVersions,
}

/// Which trainer runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TrainerInfo {
    pub name: String,
    /// The spec file (external trainers).
    pub spec: Option<String>,
    /// The command run (external trainers).
    pub command: Vec<String>,
}

/// A dataset directory and its files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DatasetPaths {
    pub dir: String,
    pub momo_json: String,
    /// `robomimic.hdf5`, when written.
    pub robomimic: Option<String>,
    /// `lerobot/`, when written.
    pub lerobot: Option<String>,
    pub fps: f64,
    pub joint_names: Vec<String>,
    pub episodes: usize,
}

/// The feature files of a dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FeaturePaths {
    /// `features/chunks.parquet`.
    pub chunks: String,
    /// `features/features.hdf5`.
    pub arrays: String,
    /// `features/swap_pairs.parquet`, when `pair-swaps` has run.
    pub swap_pairs: Option<String>,
    /// The `features` stage's parameters (chunk, stride, dct_coeffs, …).
    pub params: serde_json::Value,
}

/// Layout versions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SchemaVersions {
    /// `momo.json` ([`crate::manifest::SCHEMA_VERSION`]).
    pub momo: u32,
    /// Protocol (this file, events, status).
    pub protocol: u32,
    /// The latents table a trainer writes: `schemas/latents.table.json`.
    pub latents_table: String,
}

/// What an artifact is; `latents` and `codes` are checked against their tables.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ArtifactKind {
    /// Latents Parquet (`schemas/latents.table.json`), for `report --latents`.
    Latents,
    /// Codes Parquet: `id` and `codes_sp` and/or `codes_te` (lists of non-negative integers).
    Codes,
    /// A JSON document of metrics.
    Metrics,
    /// Model weights or codebooks (any file or directory).
    Checkpoint,
    /// Anything else (any file or directory).
    Other,
}

impl ArtifactKind {
    pub fn as_str(self) -> &'static str {
        match self {
            ArtifactKind::Latents => "latents",
            ArtifactKind::Codes => "codes",
            ArtifactKind::Metrics => "metrics",
            ArtifactKind::Checkpoint => "checkpoint",
            ArtifactKind::Other => "other",
        }
    }
}

/// One line a trainer prints on stdout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Event {
    /// `{"type":"progress","step":3,"total":10,"metrics":{"loss":0.12}}`
    Progress {
        step: u64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        total: Option<u64>,
        #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
        metrics: BTreeMap<String, f64>,
    },
    /// `{"type":"log","message":"…"}`; lines that are not JSON are kept as logs with
    /// `stream = "stdout"`.
    Log {
        message: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        stream: Option<String>,
    },
    /// `{"type":"artifact","kind":"latents","path":"latents.parquet"}`; `path` relative to
    /// `output_dir` (or absolute inside it).
    Artifact { kind: ArtifactKind, path: String },
}

/// State of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RunState {
    Running,
    Succeeded,
    Failed,
}

/// A checked artifact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ArtifactRecord {
    pub kind: ArtifactKind,
    /// Relative to the run directory.
    pub path: String,
    /// Rows of a table artifact.
    pub rows: Option<usize>,
}

/// `RUN/status.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RunStatus {
    pub protocol_version: u32,
    pub state: RunState,
    pub trainer: String,
    /// The trainer's exit code (external trainers; null when killed or built in).
    pub exit_code: Option<i32>,
    /// Why the run failed.
    pub cause: Option<String>,
    /// The last lines of the trainer's stderr (failures of external trainers).
    pub stderr_tail: Option<String>,
    /// Events recorded in `events.jsonl`.
    pub events: usize,
    pub artifacts: Vec<ArtifactRecord>,
    /// While running: the `momo-data` process and its host, so a run whose process was killed
    /// can be told from one still going ([`RunStatus::died`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pid: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
}

impl RunStatus {
    /// For a run still marked running: why it is not (its process is gone from this host).
    pub fn died(&self) -> Option<String> {
        let pid = self.pid?;
        if self.state != RunState::Running || self.host.as_deref() != Some(&hostname()) {
            return None;
        }
        #[cfg(unix)]
        {
            // SAFETY: kill with signal 0 only checks that the process exists.
            let alive = unsafe { libc::kill(pid as libc::pid_t, 0) } == 0
                || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM);
            (!alive).then(|| {
                format!("died: momo-data (pid {pid}) ended without finishing the run (killed?)")
            })
        }
        #[cfg(not(unix))]
        None
    }

    /// Read `RUN/status.json`.
    pub fn read(run: &Path) -> Result<RunStatus> {
        let path = run.join("status.json");
        let text = std::fs::read_to_string(&path).at(&path)?;
        serde_json::from_str(&text).map_err(|e| Error::input(&path, "json", e.to_string()))
    }

    fn write(&self, run: &Path) -> Result<()> {
        crate::fsutil::write_atomic(
            &run.join("status.json"),
            (serde_json::to_string_pretty(self).expect("json") + "\n").as_bytes(),
        )
    }
}

/// If `file` sits in a run directory (a `status.json` beside it), that run must have
/// succeeded: latents of a failed run are not results.
pub fn check_finished(file: &Path) -> Result<()> {
    let Some(dir) = file.parent() else {
        return Ok(());
    };
    if !dir.join("status.json").is_file() || !dir.join("manifest.json").is_file() {
        return Ok(());
    }
    let st = RunStatus::read(dir)?;
    if st.state != RunState::Succeeded {
        return Err(Error::input(
            file,
            "run",
            format!(
                "belongs to a run that did not finish ({}: {}): not a result",
                match st.state {
                    RunState::Running => "still running or killed",
                    _ => "failed",
                },
                st.cause.unwrap_or_default()
            ),
        ));
    }
    Ok(())
}

/// The run directory's event log: `events.jsonl`, the progress bar, and the artifacts named.
pub struct EventLog {
    file: File,
    path: PathBuf,
    bar: ProgressBar,
    pub count: usize,
    pub artifacts: Vec<(ArtifactKind, String)>,
    pub last_metrics: BTreeMap<String, f64>,
}

impl EventLog {
    fn create(run: &Path) -> Result<EventLog> {
        let path = run.join("events.jsonl");
        let file = File::create(&path).at(&path)?;
        Ok(EventLog {
            file,
            path,
            bar: crate::progress::bar(0, "train"),
            count: 0,
            artifacts: Vec::new(),
            last_metrics: BTreeMap::new(),
        })
    }

    /// Record one event: append it to `events.jsonl` and show it.
    pub fn record(&mut self, ev: Event) -> Result<()> {
        let line = serde_json::to_string(&ev).expect("json") + "\n";
        self.file.write_all(line.as_bytes()).at(&self.path)?;
        self.count += 1;
        match ev {
            Event::Progress {
                step,
                total,
                metrics,
            } => {
                if let Some(t) = total {
                    self.bar.set_length(t);
                }
                self.bar.set_position(step);
                if !metrics.is_empty() {
                    self.last_metrics = metrics;
                }
            }
            Event::Log { message, .. } => self.bar.println(format!("train: {message}")),
            Event::Artifact { kind, path } => self.artifacts.push((kind, path)),
        }
        Ok(())
    }

    fn finish(&mut self) {
        self.bar.finish_and_clear();
        let _ = self.file.flush();
    }
}

/// Where a trainer comes from.
#[derive(Debug, Clone)]
pub enum TrainerChoice {
    /// The built-in residual k-means tokenizer.
    Rvq,
    /// An external program described by a spec file.
    External(PathBuf),
}

impl TrainerChoice {
    /// `rvq`, or a path to a `.toml` spec.
    pub fn parse(s: &str) -> Result<TrainerChoice> {
        if s == "rvq" {
            return Ok(TrainerChoice::Rvq);
        }
        let p = PathBuf::from(s);
        if p.extension().is_some_and(|e| e == "toml") {
            return Ok(TrainerChoice::External(p));
        }
        Err(Error::Usage(format!(
            "--trainer {s:?}: expected the built-in `rvq` or a trainer spec file (*.toml)"
        )))
    }
}

/// What `train` is asked to do.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub dataset: PathBuf,
    pub trainer: TrainerChoice,
    pub out: PathBuf,
    pub encode: Option<PathBuf>,
    /// `--set key=value`, in order.
    pub set: Vec<(String, String)>,
    pub seed: u64,
    /// Overrides the spec's `timeout_s`.
    pub timeout_s: Option<f64>,
    pub force: bool,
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

/// This machine's host name (empty if it cannot be read).
fn hostname() -> String {
    #[cfg(unix)]
    {
        let mut buf = [0u8; 256];
        // SAFETY: gethostname writes at most buf.len() bytes into buf.
        if unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0 {
            let n = buf.iter().position(|b| *b == 0).unwrap_or(buf.len());
            return String::from_utf8_lossy(&buf[..n]).into_owned();
        }
    }
    String::new()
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

/// Run `train`.
pub fn run(o: &TrainOptions) -> Result<TrainSummary> {
    // Everything that can be checked before the run directory exists is checked first.
    let (dataset, manifest) = dataset_paths(&o.dataset)?;
    let ds = Dataset::at(&dataset.dir);
    let fdir = ds.features_dir();
    let features = if ds.chunks().is_file() {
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
    };
    let encode = match &o.encode {
        Some(e) => Some(dataset_paths(e)?.0),
        None => None,
    };
    let (info, params, timeout, spec) = match &o.trainer {
        TrainerChoice::Rvq => {
            let params = spec::apply_sets(rvq::default_params(), &o.set, "the built-in rvq")?;
            rvq::RvqParams::from_map(&params)?;
            if features.is_none() {
                return Err(Error::input(
                    &fdir,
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
                o.timeout_s,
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
                o.timeout_s.or(sp.timeout_s),
                Some(sp),
            )
        }
    };
    if let Some(t) = timeout
        && !(t > 0.0 && t.is_finite())
    {
        return Err(Error::Usage(format!(
            "timeout must be a positive number of seconds, not {t}"
        )));
    }

    // A first run is written in place, as a live record (`running` with our pid, so a killed run
    // reads as died). A replacement under --force is built in a staged sibling and swapped in
    // at the end: the old run stays whole until the new one is complete.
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
    crate::fsutil::write_atomic(
        &manifest_path,
        (serde_json::to_string_pretty(&rm).expect("json") + "\n").as_bytes(),
    )?;
    let running = RunStatus {
        protocol_version: PROTOCOL_VERSION,
        state: RunState::Running,
        trainer: info.name.clone(),
        exit_code: None,
        cause: None,
        stderr_tail: None,
        events: 0,
        artifacts: vec![],
        pid: Some(std::process::id()),
        host: Some(hostname()),
    };
    running.write(&run)?;

    let mut log = EventLog::create(&run)?;
    let mut rvq_metrics = None;
    let outcome: std::result::Result<Option<i32>, Failure> = match &spec {
        None => rvq::train(&rm, &mut log)
            .map(|m| {
                rvq_metrics = Some(m);
                None
            })
            .map_err(Failure::from),
        Some(sp) => external::run(sp, &manifest_path, &run, timeout, &mut log),
    };
    log.finish();
    let outcome = outcome.and_then(|code| {
        let artifacts = check_artifacts(&run, &log.artifacts)?;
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
            crate::fsutil::write_atomic(
                &manifest_path,
                (serde_json::to_string_pretty(&rm).expect("json") + "\n").as_bytes(),
            )?;
            st.commit()?;
        }
        Ok(())
    };
    match outcome {
        Ok((code, artifacts)) => {
            RunStatus {
                protocol_version: PROTOCOL_VERSION,
                state: RunState::Succeeded,
                trainer: info.name.clone(),
                exit_code: code,
                cause: None,
                stderr_tail: None,
                events: log.count,
                artifacts: artifacts.clone(),
                pid: None,
                host: None,
            }
            .write(&run)?;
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
            let mut cause = format!("trainer {:?} failed: {}", info.name, f.cause);
            if let Some(t) = &f.stderr_tail
                && !t.trim().is_empty()
            {
                cause.push_str("\n--- stderr (last lines) ---\n");
                cause.push_str(t.trim_end());
            }
            cause.push_str("\n(the run is marked failed in status.json)");
            Err(Error::input(&final_run, "trainer", cause))
        }
    }
}

/// Resolve an artifact path inside the run directory.
fn artifact_path(run: &Path, p: &str) -> std::result::Result<(PathBuf, String), String> {
    let raw = Path::new(p);
    let full = if raw.is_absolute() {
        raw.to_path_buf()
    } else {
        run.join(raw)
    };
    let full = std::path::absolute(&full).map_err(|e| e.to_string())?;
    let norm: PathBuf = full.components().fold(PathBuf::new(), |mut acc, c| {
        match c {
            std::path::Component::ParentDir => {
                acc.pop();
            }
            std::path::Component::CurDir => {}
            other => acc.push(other),
        }
        acc
    });
    let rel = norm
        .strip_prefix(run)
        .map_err(|_| format!("{p:?} is outside the run directory {}", run.display()))?;
    let rel_s = rel.to_string_lossy().into_owned();
    if rel_s.is_empty()
        || RESERVED.contains(&rel_s.as_str())
        || rel_s.starts_with(crate::dataset::STAMPS)
    {
        return Err(format!(
            "{p:?} names a file momo-data owns, not an artifact"
        ));
    }
    // With symlinks followed, it must still be inside the run (a link to /etc is not one).
    if let Ok(real) = norm.canonicalize() {
        let run_real = run.canonicalize().map_err(|e| e.to_string())?;
        if !real.starts_with(&run_real) {
            return Err(format!(
                "{p:?} is a link to {}, outside the run directory {}",
                real.display(),
                run.display()
            ));
        }
    }
    Ok((norm, rel_s))
}

/// Check every artifact the trainer named.
fn check_artifacts(
    run: &Path,
    named: &[(ArtifactKind, String)],
) -> std::result::Result<Vec<ArtifactRecord>, Failure> {
    let mut out: Vec<ArtifactRecord> = Vec::new();
    for (kind, p) in named {
        let (full, rel) = artifact_path(run, p).map_err(|c| Failure {
            cause: format!("artifact {p:?}: {c}"),
            exit_code: None,
            stderr_tail: None,
        })?;
        let bad = |c: String| Failure {
            cause: format!("{} artifact {rel}: {c}", kind.as_str()),
            exit_code: None,
            stderr_tail: None,
        };
        if !full.exists() {
            return Err(bad("named in an artifact event but not written".into()));
        }
        let rows = match kind {
            ArtifactKind::Latents => {
                let l = crate::report::latents::read(std::slice::from_ref(&full))
                    .map_err(|e| bad(e.to_string()))?;
                check_codes(&full, false).map_err(|e| bad(e.to_string()))?;
                Some(l.train.len() + l.rollout.len())
            }
            ArtifactKind::Codes => Some(check_codes(&full, true).map_err(|e| bad(e.to_string()))?),
            ArtifactKind::Metrics => {
                let text = std::fs::read_to_string(&full).map_err(|e| bad(e.to_string()))?;
                let v: serde_json::Value =
                    serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
                if !v.is_object() {
                    return Err(bad("not a JSON object".into()));
                }
                None
            }
            ArtifactKind::Checkpoint | ArtifactKind::Other => None,
        };
        out.retain(|a| a.path != rel);
        out.push(ArtifactRecord {
            kind: *kind,
            path: rel,
            rows,
        });
    }
    Ok(out)
}

/// Check the `codes_sp` / `codes_te` columns of a Parquet file (lists of non-negative
/// integers, one width per column); with `required`, the file must have `id` and at least one
/// of them. Returns the number of rows.
fn check_codes(path: &Path, required: bool) -> Result<usize> {
    use arrow_array::Array;
    use arrow_array::cast::AsArray;
    use arrow_schema::DataType;
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    let file = File::open(path).at(path)?;
    let b = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| Error::input(path, "parquet", e.to_string()))?;
    let schema = b.schema().clone();
    let cols: Vec<&str> = ["codes_sp", "codes_te"]
        .into_iter()
        .filter(|c| schema.field_with_name(c).is_ok())
        .collect();
    if required {
        if schema.field_with_name("id").is_err() {
            return Err(Error::input(path, "column id", "missing"));
        }
        if cols.is_empty() {
            return Err(Error::input(
                path,
                "columns",
                "no codes column: expected codes_sp and/or codes_te",
            ));
        }
    }
    let reader = b
        .build()
        .map_err(|e| Error::input(path, "parquet", e.to_string()))?;
    let mut widths: Vec<Option<usize>> = vec![None; cols.len()];
    let mut rows = 0;
    for batch in reader {
        let batch = batch.map_err(|e| Error::input(path, "parquet", e.to_string()))?;
        for (ci, name) in cols.iter().enumerate() {
            let col = batch.column_by_name(name).expect("in schema");
            let Some((offsets, values)) = crate::report::latents::list_parts(col) else {
                return Err(Error::input(
                    path,
                    format!("column {name}"),
                    format!("expected a list of integers, found {}", col.data_type()),
                ));
            };
            let ints: Vec<Option<i64>> = match values.data_type() {
                DataType::Int64 => values
                    .as_primitive::<arrow_array::types::Int64Type>()
                    .iter()
                    .collect(),
                DataType::Int32 => values
                    .as_primitive::<arrow_array::types::Int32Type>()
                    .iter()
                    .map(|v| v.map(i64::from))
                    .collect(),
                DataType::UInt16 => values
                    .as_primitive::<arrow_array::types::UInt16Type>()
                    .iter()
                    .map(|v| v.map(i64::from))
                    .collect(),
                other => {
                    return Err(Error::input(
                        path,
                        format!("column {name}"),
                        format!("expected int64 or int32 codes, found {other}"),
                    ));
                }
            };
            for i in 0..batch.num_rows() {
                let row = rows + i;
                if col.is_null(i) {
                    return Err(Error::input(
                        path,
                        format!("row {row} column {name}"),
                        "null codes",
                    ));
                }
                let w = offsets[i + 1] - offsets[i];
                match widths[ci] {
                    None => widths[ci] = Some(w),
                    Some(w0) if w0 != w => {
                        return Err(Error::input(
                            path,
                            format!("row {row} column {name}"),
                            format!("{w} codes, but earlier rows have {w0}"),
                        ));
                    }
                    _ => {}
                }
                for v in &ints[offsets[i]..offsets[i + 1]] {
                    match v {
                        Some(c) if *c >= 0 => {}
                        _ => {
                            return Err(Error::input(
                                path,
                                format!("row {row} column {name}"),
                                format!("code {v:?} is not a non-negative integer"),
                            ));
                        }
                    }
                }
            }
        }
        rows += batch.num_rows();
    }
    Ok(rows)
}

/// JSON Schemas of the protocol's documents.
pub fn schemas() -> Vec<(&'static str, serde_json::Value)> {
    let j = |v: schemars::Schema| serde_json::to_value(v).expect("schemas serialize");
    vec![
        (
            "run_manifest.schema.json",
            j(schemars::schema_for!(RunManifest)),
        ),
        ("trainer_event.schema.json", j(schemars::schema_for!(Event))),
        (
            "run_status.schema.json",
            j(schemars::schema_for!(RunStatus)),
        ),
        (
            "trainer_spec.schema.json",
            j(schemars::schema_for!(spec::SpecFile)),
        ),
    ]
}
