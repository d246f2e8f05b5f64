//! The trainer protocol's documents: `RUN/manifest.json` (what a trainer reads), the JSON-lines
//! events it prints, `RUN/status.json` (how the run ended) and the event log momo-data keeps
//! of them; their JSON Schemas. Shared by the in-process and the external trainers.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::error::{Error, IoContext, Result};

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

    /// `RUN/status.json`.
    pub fn path(run: &Path) -> PathBuf {
        run.join("status.json")
    }

    /// Read `RUN/status.json`.
    pub fn read(run: &Path) -> Result<RunStatus> {
        let path = Self::path(run);
        let text = std::fs::read_to_string(&path).at(&path)?;
        serde_json::from_str(&text)
            .map_err(|e| Error::input(&path, "json", crate::error::Invalid::from_error(e)))
    }

    pub(crate) fn write(&self, run: &Path) -> Result<()> {
        crate::fsutil::write_atomic(
            &Self::path(run),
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
    pub(crate) fn create(run: &Path) -> Result<EventLog> {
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

    pub(crate) fn finish(&mut self) {
        self.bar.finish_and_clear();
        let _ = self.file.flush();
    }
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
            j(schemars::schema_for!(super::spec::SpecFile)),
        ),
    ]
}

/// This machine's host name (empty if it cannot be read).
pub(crate) fn hostname() -> String {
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
