//! What drives the simulation: the [`Policy`] trait (reset per episode, a chunk per query, or
//! one batch of chunks for the episodes stepped in lockstep), the built-in [`Expert`] (synth's
//! demonstrator for the episode's scene, task and s), and the messages of the policy protocol
//! (v1: one observation a message; v2: a batch) that external policies speak (`external.rs`).

use serde::Serialize;

use crate::error::Invalid;

/// Version of the policy protocol a `reset` names: 1, which every policy speaks.
pub const POLICY_PROTOCOL_VERSION: u32 = 1;
/// The versions momo-data speaks, sent in every `reset`; a policy's `ready` chooses one
/// (no `protocol_version` in it means 1).
pub const POLICY_PROTOCOL_VERSIONS: [u32; 2] = [1, 2];

/// The `reset` message: what the policy is asked to do in the next episode.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct ResetInfo {
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// Always 1 (the version every policy speaks).
    pub protocol_version: u32,
    /// The versions momo-data speaks ([1, 2]); `ready` may choose 2.
    pub protocol_versions: Vec<u32>,
    /// The episode's path in the output (as in annotations.csv).
    pub episode: String,
    pub episode_index: usize,
    pub task: String,
    /// Index of the task in the rollout's task list.
    pub task_index: usize,
    pub mode_scaler: f64,
    pub fps: f64,
    pub joint_names: Vec<String>,
    pub cameras: Vec<String>,
    /// [H, W, 3] of every camera image, or null without cameras.
    pub image_shape: Option<[usize; 3]>,
    /// Frames of the episode.
    pub frames: usize,
    /// The policy's frames between queries.
    pub query_every: usize,
    /// `rollout --model`: the training run a learned policy loads (absolute), or null.
    pub model: Option<String>,
    /// The spec's parameters with `--set` applied.
    pub params: serde_json::Map<String, serde_json::Value>,
}

/// The `observe` message's header line; `payload_bytes` of raw images follow it, each camera
/// at its `offset`, H × W × 3 uint8 row-major (RGB as the recording stores it).
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct ObserveMessage {
    #[serde(rename = "type")]
    pub kind: &'static str,
    pub frame: usize,
    /// The follower's joints (radians; gripper normalized 0 closed … 1 open), with sensor noise.
    pub qpos: [f64; 7],
    /// Their backward difference × fps.
    pub qvel: [f64; 7],
    pub images: Vec<ImageRef>,
    pub payload_bytes: usize,
}

/// The answer to `reset` (one JSON line).
#[derive(Debug, Clone, serde::Deserialize, schemars::JsonSchema)]
#[allow(dead_code)]
pub struct ReadyMessage {
    #[serde(rename = "type")]
    pub kind: String,
    /// The version the policy chose of the reset's `protocol_versions` (default 1). With 2,
    /// the episodes reset before an `observe_batch` are stepped in lockstep: each query is one
    /// `observe_batch` answered by one `chunk_batch`, and the next `reset` after an
    /// `observe_batch` starts a new batch (the last one's episodes are over).
    pub protocol_version: Option<u32>,
    /// The chunk length the policy serves (informative).
    pub chunk: Option<usize>,
}

/// Protocol v2's query: one header line with the observations of every episode of the batch
/// still running (in the order they were reset), then `payload_bytes` of all their images
/// (each observation's `images[].offset` counts from the payload's start).
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct ObserveBatchMessage {
    #[serde(rename = "type")]
    pub kind: &'static str,
    pub frame: usize,
    pub observations: Vec<BatchObservation>,
    pub payload_bytes: usize,
}

/// One episode's observation in an `observe_batch`.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct BatchObservation {
    /// The episode's `episode_index` in its `reset`.
    pub episode_index: usize,
    pub frame: usize,
    pub qpos: [f64; 7],
    pub qvel: [f64; 7],
    pub images: Vec<ImageRef>,
}

/// Protocol v2's answer: one chunk per observation, in the same order, each naming its
/// episode.
#[derive(Debug, Clone, serde::Deserialize, schemars::JsonSchema)]
#[allow(dead_code)]
pub struct ChunkBatchMessage {
    #[serde(rename = "type")]
    pub kind: String,
    pub chunks: Vec<BatchChunk>,
}

/// One chunk of a `chunk_batch`: a v1 chunk's fields and the episode it answers.
#[derive(Debug, Clone, serde::Deserialize, schemars::JsonSchema)]
#[allow(dead_code)]
pub struct BatchChunk {
    pub episode_index: usize,
    pub actions: Vec<Vec<f64>>,
    pub codes_sp: Option<Vec<u64>>,
    pub codes_te: Option<Vec<u64>>,
    pub z_sp: Option<Vec<f64>>,
    pub z_te: Option<Vec<f64>>,
}

/// Where one camera's image sits in an `observe` payload.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct ImageRef {
    pub camera: String,
    pub shape: [usize; 3],
    pub offset: usize,
    pub bytes: usize,
}

/// The answer to `observe` (one JSON line): T rows of J actions for frames frame … frame+T−1,
/// optionally the codes the policy predicted (flattened, e.g. position-major K × L) and their
/// latents (flattened; written to `ROLLOUTS/latents.parquet` for `report --latents`).
#[derive(Debug, Clone, serde::Deserialize, schemars::JsonSchema)]
#[allow(dead_code)]
pub struct ChunkMessage {
    #[serde(rename = "type")]
    pub kind: String,
    pub actions: Vec<Vec<f64>>,
    pub codes_sp: Option<Vec<u64>>,
    pub codes_te: Option<Vec<u64>>,
    pub z_sp: Option<Vec<f64>>,
    pub z_te: Option<Vec<f64>>,
}

/// The JSON Schemas of the protocol's messages.
pub fn schemas() -> Vec<(&'static str, serde_json::Value)> {
    let j = |v: schemars::Schema| serde_json::to_value(v).expect("schemas serialize");
    vec![
        (
            "policy_reset.schema.json",
            j(schemars::schema_for!(ResetInfo)),
        ),
        (
            "policy_observe.schema.json",
            j(schemars::schema_for!(ObserveMessage)),
        ),
        (
            "policy_chunk.schema.json",
            j(schemars::schema_for!(ChunkMessage)),
        ),
        (
            "policy_ready.schema.json",
            j(schemars::schema_for!(ReadyMessage)),
        ),
        (
            "policy_observe_batch.schema.json",
            j(schemars::schema_for!(ObserveBatchMessage)),
        ),
        (
            "policy_chunk_batch.schema.json",
            j(schemars::schema_for!(ChunkBatchMessage)),
        ),
    ]
}

/// One observation: the follower's joints and every camera's image (HWC uint8).
pub struct Observation<'a> {
    /// The episode's `episode_index` (its `reset`'s).
    pub episode_index: usize,
    pub frame: usize,
    pub qpos: [f64; 7],
    pub qvel: [f64; 7],
    pub images: &'a [(String, Vec<u8>)],
    pub image_shape: Option<[usize; 3]>,
}

/// A policy's answer: T × J actions (row r for frame `frame + r`) and optionally the codes
/// it predicted.
#[derive(Debug, Clone, PartialEq)]
pub struct Chunk {
    pub actions: Vec<Vec<f64>>,
    pub codes_sp: Option<Vec<i64>>,
    pub codes_te: Option<Vec<i64>>,
    /// The latents of the predicted codes (flattened), for the report's PCA.
    pub z_sp: Option<Vec<f64>>,
    pub z_te: Option<Vec<f64>>,
}

/// Something that turns observations into action chunks.
pub trait Policy {
    /// Start an episode; `demo` is the demonstrator's commanded path for it (the expert's
    /// plan; never sent to an external policy).
    fn reset(&mut self, info: &ResetInfo, demo: &[[f64; 7]]) -> Result<(), Invalid>;
    /// The chunk for an observation.
    fn act(&mut self, obs: &Observation) -> Result<Chunk, Invalid>;
    /// Whether the episodes reset since the last query may be stepped in lockstep and queried
    /// together with [`Policy::act_batch`] (known after the first `reset`).
    fn batched(&self) -> bool {
        false
    }
    /// One chunk per observation, in order, for episodes stepped in lockstep.
    fn act_batch(&mut self, obs: &[Observation]) -> Result<Vec<Chunk>, Invalid> {
        obs.iter().map(|o| self.act(o)).collect()
    }
    /// Whether it reads the camera images (when not, they are rendered for the recording
    /// only, and never decoded for it).
    fn looks(&self) -> bool {
        true
    }
}

/// Chunk length the expert serves (2 s at 50 Hz, the paper's T).
pub const EXPERT_CHUNK: usize = 100;

/// The built-in expert: synth's demonstration of the episode, served as chunks through the
/// same driver — the upper bound, and the simulator's self-test.
#[derive(Default)]
pub struct Expert {
    plan: Vec<[f64; 7]>,
}

impl Policy for Expert {
    fn reset(&mut self, _info: &ResetInfo, demo: &[[f64; 7]]) -> Result<(), Invalid> {
        self.plan = demo.to_vec();
        Ok(())
    }

    fn act(&mut self, obs: &Observation) -> Result<Chunk, Invalid> {
        let last = self.plan.len().saturating_sub(1);
        let actions = (0..EXPERT_CHUNK)
            .map(|r| self.plan[(obs.frame + r).min(last)].to_vec())
            .collect();
        Ok(Chunk {
            actions,
            codes_sp: None,
            codes_te: None,
            z_sp: None,
            z_te: None,
        })
    }
    fn looks(&self) -> bool {
        false
    }
}

/// Check a chunk: at least `min_rows` rows of `joints` finite values, codes non-negative.
pub fn check_chunk(c: &Chunk, joints: usize, min_rows: usize) -> Result<(), Invalid> {
    if c.actions.len() < min_rows {
        return Err(format!(
            "a chunk of {} rows, fewer than --query-every {min_rows} (frames would have no action)",
            c.actions.len()
        )
        .into());
    }
    for (r, row) in c.actions.iter().enumerate() {
        if row.len() != joints {
            return Err(format!(
                "chunk row {r} has {} values, expected {joints} (one per joint)",
                row.len()
            )
            .into());
        }
        if let Some((j, v)) = row.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(format!("chunk row {r}, joint {j} is {v} (not finite)").into());
        }
    }
    for (name, z) in [("z_sp", &c.z_sp), ("z_te", &c.z_te)] {
        if let Some(z) = z
            && let Some((i, v)) = z.iter().enumerate().find(|(_, v)| !v.is_finite())
        {
            return Err(format!("{name}[{i}] is {v} (not finite)").into());
        }
    }
    for (name, codes) in [("codes_sp", &c.codes_sp), ("codes_te", &c.codes_te)] {
        if let Some(cs) = codes
            && let Some(x) = cs.iter().find(|x| **x < 0)
        {
            return Err(format!("{name} holds {x}: codes are non-negative").into());
        }
    }
    Ok(())
}
