//! `momo.json`, the dataset manifest: what was ingested, from where, with which annotations,
//! and the task × mode coverage. Its JSON Schema (`schemas/momo.schema.json`) is generated from
//! these types, so code and schema cannot drift.

use std::collections::BTreeMap;
use std::path::Path;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::episode::{Episode, Mode, Split};
// Per-episode recording provenance is the episode's; the manifest lists it.
pub use crate::episode::{RecordingInfo, TopicStats};
use crate::error::{Error, IoContext, Result};

/// Version of the `momo.json` layout.
pub const SCHEMA_VERSION: u32 = 1;

/// The dataset manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Layout version of this file ([`SCHEMA_VERSION`]).
    pub schema_version: u32,
    /// Always `"momo-data"`.
    pub tool: String,
    /// Version of momo-data that wrote the dataset.
    pub tool_version: String,
    /// Frames per second of every episode.
    pub fps: f64,
    pub embodiment: Embodiment,
    /// Names of the joint vector's entries (state and action alike).
    pub joint_names: Vec<String>,
    /// Per-frame keys of the Robomimic file and their per-frame shapes.
    pub keys: Vec<KeyInfo>,
    /// Cameras, in order.
    pub cameras: Vec<CameraEntry>,
    /// Which files were written: `robomimic`, `lerobot`.
    pub formats: Vec<String>,
    pub episodes: Vec<EpisodeEntry>,
    pub coverage: Coverage,
    /// One record per stage that wrote into this dataset, in order.
    pub provenance: Vec<StageRecord>,
}

/// The robot the data was recorded on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Embodiment {
    /// Follower arm model, `vx300s`.
    pub robot: String,
    /// Arms in the joint vector, in order: `left`, `right` (or `single` for 7-dof files).
    pub arms: Vec<String>,
    /// Length of the joint vector.
    pub dof: usize,
}

/// A per-frame array key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct KeyInfo {
    /// Path inside `data/demo_N`, e.g. `obs/qpos`.
    pub name: String,
    /// numpy dtype name: `float32`, `uint8`, `int64`.
    pub dtype: String,
    /// Shape of one frame.
    pub shape: Vec<usize>,
}

/// A camera stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraEntry {
    pub name: String,
    pub height: usize,
    pub width: usize,
}

/// One episode of the dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EpisodeEntry {
    /// N of `demo_N`, and LeRobot's `episode_index`.
    pub index: usize,
    /// `demo_N`.
    pub demo_key: String,
    /// The recording, as named in the annotations (or relative to its input directory).
    pub source: String,
    /// SHA-256 of the recording file.
    pub source_sha256: String,
    pub task: String,
    /// `A`, `B`, or null when only a scaler of 0.5 is known.
    pub mode: Option<Mode>,
    /// Motion-mode scaler s in [0, 1] (A ↔ 0.9, B ↔ 0.1 by default).
    pub mode_scaler: f64,
    /// Frames.
    pub length: usize,
    pub split: Split,
    /// `[start, end)` frames the report evaluates (from the annotations); absent = all.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segment: Option<[usize; 2]>,
    /// How a timestamped recording (MCAP) was put on the frame grid; absent for ALOHA HDF5.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<RecordingInfo>,
}

/// Which task × mode cells have demonstrations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Coverage {
    /// Episodes per task and mode (`A`, `B`, `none`).
    pub matrix: BTreeMap<String, BTreeMap<String, usize>>,
    /// Tasks demonstrated in both modes.
    pub both_modes: Vec<String>,
    /// Tasks demonstrated in one mode only, with that mode.
    pub single_mode: BTreeMap<String, Mode>,
}

/// What one stage did: its parameters and inputs (no timestamps, so outputs stay reproducible).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StageRecord {
    pub stage: String,
    pub tool_version: String,
    pub parameters: serde_json::Value,
    pub inputs: Vec<String>,
}

impl Coverage {
    /// Coverage of a set of (task, mode) pairs.
    pub fn compute<'a>(items: impl IntoIterator<Item = (&'a str, Option<Mode>)>) -> Coverage {
        let mut matrix: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
        for (task, mode) in items {
            let key = mode.map(|m| m.as_str()).unwrap_or("none").to_string();
            *matrix
                .entry(task.to_string())
                .or_default()
                .entry(key)
                .or_default() += 1;
        }
        let mut both_modes = Vec::new();
        let mut single_mode = BTreeMap::new();
        for (task, cells) in &matrix {
            let (a, b) = (cells.contains_key("A"), cells.contains_key("B"));
            if a && b {
                both_modes.push(task.clone());
            } else if a {
                single_mode.insert(task.clone(), Mode::A);
            } else if b {
                single_mode.insert(task.clone(), Mode::B);
            }
        }
        Coverage {
            matrix,
            both_modes,
            single_mode,
        }
    }
}

impl Manifest {
    /// Read and parse `DATASET/momo.json`.
    pub fn read(path: &Path) -> Result<Manifest> {
        let text = std::fs::read_to_string(path).at(path)?;
        serde_json::from_str(&text).map_err(|e| {
            Error::input(
                path,
                format!("line {} column {}", e.line(), e.column()),
                e.to_string(),
            )
        })
    }
}

/// The JSON Schema of `momo.json`.
pub fn schema() -> serde_json::Value {
    serde_json::to_value(schemars::schema_for!(Manifest)).expect("schemas serialize")
}

/// What every episode of a dataset must share: fixed by the first episode, checked for the rest.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Layout {
    pub fps: f64,
    pub joint_names: Vec<String>,
    pub has_qvel: bool,
    pub has_effort: bool,
    pub cameras: Vec<CameraEntry>,
}

impl Layout {
    /// The layout of `ep`.
    pub fn of(ep: &Episode, fps: f64, joint_names: Vec<String>) -> Layout {
        Layout {
            fps,
            joint_names,
            has_qvel: ep.qvel.is_some(),
            has_effort: ep.effort.is_some(),
            cameras: ep
                .cameras
                .iter()
                .map(|c| CameraEntry {
                    name: c.name.clone(),
                    height: c.height,
                    width: c.width,
                })
                .collect(),
        }
    }

    /// Check that `ep` (read from `path`) fits this layout.
    pub fn check(&self, ep: &Episode, path: &Path) -> Result<()> {
        let dof = self.joint_names.len();
        if ep.qpos.cols != dof {
            return Err(Error::input(
                path,
                "/observations/qpos",
                format!(
                    "width {} differs from the dataset's {dof} (set by the first episode)",
                    ep.qpos.cols
                ),
            ));
        }
        if ep.qvel.is_some() != self.has_qvel {
            return Err(Error::input(
                path,
                "/observations/qvel",
                "present in some episodes and missing in others",
            ));
        }
        if ep.effort.is_some() != self.has_effort {
            return Err(Error::input(
                path,
                "/observations/effort",
                "present in some episodes and missing in others",
            ));
        }
        let names: Vec<&str> = ep.cameras.iter().map(|c| c.name.as_str()).collect();
        let want: Vec<&str> = self.cameras.iter().map(|c| c.name.as_str()).collect();
        if names != want {
            return Err(Error::input(
                path,
                "/observations/images",
                format!(
                    "cameras {names:?} differ from the dataset's {want:?} (pass --cameras to choose)"
                ),
            ));
        }
        for (c, w) in ep.cameras.iter().zip(&self.cameras) {
            if (c.height, c.width) != (w.height, w.width) {
                return Err(Error::input(
                    path,
                    format!("/observations/images/{}", c.name),
                    format!(
                        "frames are {}x{} but earlier episodes' are {}x{} (pass --image-size to resize all)",
                        c.height, c.width, w.height, w.width
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Per-frame Robomimic keys and shapes.
    pub fn keys(&self) -> Vec<KeyInfo> {
        let dof = self.joint_names.len();
        let f32k = |name: &str| KeyInfo {
            name: name.into(),
            dtype: "float32".into(),
            shape: vec![dof],
        };
        let mut keys = vec![f32k("actions"), f32k("obs/qpos")];
        if self.has_qvel {
            keys.push(f32k("obs/qvel"));
        }
        if self.has_effort {
            keys.push(f32k("obs/effort"));
        }
        for c in &self.cameras {
            keys.push(KeyInfo {
                name: format!("obs/{}_image", c.name),
                dtype: "uint8".into(),
                shape: vec![c.height, c.width, 3],
            });
        }
        keys
    }
}
