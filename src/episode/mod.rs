//! The canonical in-memory episode every source produces and every sink consumes.

use crate::error::Invalid;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Motion mode of a demonstration: steady (A) or dynamic (B).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    schemars::JsonSchema,
)]
pub enum Mode {
    /// Steady: slow, smooth, a pause before grasping, gripper kept level.
    A,
    /// Dynamic: fast peaks, bounce-back or hesitation, changing pitch.
    B,
}

impl Mode {
    /// The default motion-mode scaler of a mode (A ↔ 0.9, B ↔ 0.1).
    pub fn default_scaler(self) -> f64 {
        match self {
            Mode::A => 0.9,
            Mode::B => 0.1,
        }
    }

    /// The mode a scaler implies: s > 0.5 is A, s < 0.5 is B, s = 0.5 neither.
    pub fn from_scaler(s: f64) -> Option<Mode> {
        if s > 0.5 {
            Some(Mode::A)
        } else if s < 0.5 {
            Some(Mode::B)
        } else {
            None
        }
    }

    /// Parse `A`, `B`, `mode_a`, `mode_b` (any case).
    pub fn parse(s: &str) -> Option<Mode> {
        match s.trim().to_ascii_lowercase().as_str() {
            "a" | "mode_a" => Some(Mode::A),
            "b" | "mode_b" => Some(Mode::B),
            _ => None,
        }
    }

    /// `"A"` or `"B"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::A => "A",
            Mode::B => "B",
        }
    }

    /// The directory / filter-key spelling: `mode_a` or `mode_b`.
    pub fn dir_name(self) -> &'static str {
        match self {
            Mode::A => "mode_a",
            Mode::B => "mode_b",
        }
    }
}

/// A motion-mode scaler s, checked once to lie in [0, 1]: every place that takes s from
/// outside (a flag, annotations.csv, MCAP metadata, a latents table) makes one of these, so
/// the check and its message are written here only.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub struct ModeScaler(f64);

impl ModeScaler {
    /// `s`, or why it is not a scaler.
    pub fn new(s: f64) -> Result<ModeScaler, Invalid> {
        if (0.0..=1.0).contains(&s) {
            Ok(ModeScaler(s))
        } else {
            Err(Invalid::new(format!("{s} is not in [0, 1]")))
        }
    }

    /// Parse a decimal scaler (the value parser of the `--mode-scaler` flags).
    pub fn parse(text: &str) -> Result<ModeScaler, Invalid> {
        let s = text.trim().parse::<f64>().ok();
        s.and_then(|s| ModeScaler::new(s).ok())
            .ok_or_else(|| Invalid::new(format!("{text:?} is not a number in [0, 1]")))
    }

    /// The value.
    pub fn get(self) -> f64 {
        self.0
    }
}

/// Which split an episode belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Valid,
}

impl Split {
    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Valid => "valid",
        }
    }
    pub fn parse(s: &str) -> Option<Split> {
        match s.trim().to_ascii_lowercase().as_str() {
            "train" => Some(Split::Train),
            "valid" | "val" | "validation" => Some(Split::Valid),
            _ => None,
        }
    }
}

/// A row-major `rows × cols` float32 matrix (time × joints).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Matrix {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f32>,
}

impl Matrix {
    pub fn new(rows: usize, cols: usize, data: Vec<f32>) -> Self {
        debug_assert_eq!(rows * cols, data.len());
        Matrix { rows, cols, data }
    }
    /// Row `t`.
    pub fn row(&self, t: usize) -> &[f32] {
        &self.data[t * self.cols..(t + 1) * self.cols]
    }
    /// Keep only the columns in `range` (an arm's slice of a bimanual vector).
    pub fn columns(&self, range: std::ops::Range<usize>) -> Matrix {
        let cols = range.len();
        let mut data = Vec::with_capacity(self.rows * cols);
        for t in 0..self.rows {
            data.extend_from_slice(&self.row(t)[range.clone()]);
        }
        Matrix::new(self.rows, cols, data)
    }
}

/// One camera stream of an episode: `frames` holds `len × height × width × 3` uint8, HWC.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub name: String,
    pub height: usize,
    pub width: usize,
    pub frames: Vec<u8>,
}

impl Camera {
    pub fn frame_bytes(&self) -> usize {
        self.height * self.width * 3
    }
    pub fn frame(&self, t: usize) -> &[u8] {
        let n = self.frame_bytes();
        &self.frames[t * n..(t + 1) * n]
    }
}

/// What the annotations say about an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Annotation {
    pub task: String,
    pub mode: Option<Mode>,
    pub mode_scaler: f64,
    pub split: Option<Split>,
    /// The evaluated `[start, end)` frame range of a rollout, if not the whole episode.
    pub segment: Option<(usize, usize)>,
}

/// ALOHA joint names of one arm, in vector order: the one list (sources map onto it, sinks
/// name their columns after it).
pub const ARM_JOINTS: [&str; 7] = [
    "waist",
    "shoulder",
    "elbow",
    "forearm_roll",
    "wrist_angle",
    "wrist_rotate",
    "gripper",
];

/// Check a task or camera name where it enters (CSV, MCAP metadata, directories, `--tasks`):
/// names become HDF5 paths, file and figure names, and filter keys, so no separators, no `.` or
/// `..`, no control characters. `Err(cause)`.
pub fn check_name(name: &str) -> Result<(), Invalid> {
    if name.is_empty() {
        return Err("is empty".into());
    }
    if name == "." || name == ".." {
        return Err(format!("{name:?} is not a name").into());
    }
    if let Some(c) = name
        .chars()
        .find(|c| matches!(c, '/' | '\\') || c.is_control())
    {
        return Err(format!(
            "{name:?} contains {c:?} (names become file and HDF5 paths: no separators or control characters)"
        ).into());
    }
    Ok(())
}

/// The first NaN or ±inf of a row-major `(T, width)` array, said as "non-finite value X at frame
/// F, joint J" (`None` when every value is finite).
pub fn non_finite(data: &[f32], width: usize) -> Option<String> {
    let w = width.max(1);
    data.iter().position(|v| !v.is_finite()).map(|i| {
        format!(
            "non-finite value {} at frame {}, joint {}",
            data[i],
            i / w,
            i % w
        )
    })
}

/// The most frames one episode may have: 10 million is 55 hours at 50 Hz. A file that declares
/// more (a shape, or stamps that span years) is refused before anything is allocated.
pub const MAX_FRAMES: usize = 10_000_000;
/// The largest image side (pixels) a camera frame may declare.
pub const MAX_IMAGE_SIDE: usize = 16_384;
/// The most bytes one stored (e.g. JPEG) frame may declare.
pub const MAX_STORED_FRAME_BYTES: usize = 64 << 20;
/// The most decoded camera bytes (all cameras, RGB) one episode may need in memory: 16 GiB.
/// Larger episodes are refused with the sizes, rather than aborting on allocation.
pub const MAX_EPISODE_IMAGE_BYTES: u64 = 16 << 30;

/// Check a declared episode size against the budgets above; `Err(cause)` names the limit.
pub fn check_budget(frames: usize, images: &[(usize, usize)]) -> Result<(), Invalid> {
    if frames > MAX_FRAMES {
        return Err(format!(
            "declares {frames} frames, more than the {MAX_FRAMES} an episode may have"
        )
        .into());
    }
    let mut bytes: u64 = 0;
    for &(h, w) in images {
        if h > MAX_IMAGE_SIDE || w > MAX_IMAGE_SIDE {
            return Err(format!(
                "declares {h}x{w} images, larger than {MAX_IMAGE_SIDE} pixels a side"
            )
            .into());
        }
        bytes = bytes.saturating_add((frames as u64) * (h as u64) * (w as u64) * 3);
    }
    if bytes > MAX_EPISODE_IMAGE_BYTES {
        return Err(format!(
            "needs {:.1} GiB of decoded camera frames, more than the {} GiB one episode may hold \
             (ingest with --image-size to shrink them)",
            bytes as f64 / (1u64 << 30) as f64,
            MAX_EPISODE_IMAGE_BYTES >> 30
        )
        .into());
    }
    Ok(())
}

/// One demonstration (or rollout) after reading: time-indexed joint streams and images.
#[derive(Debug, Clone)]
pub struct Episode {
    /// Path as given in the annotations (or relative to the input directory).
    pub source: String,
    /// SHA-256 of the source file, hex.
    pub source_sha256: String,
    pub annotation: Annotation,
    /// Follower joint positions (T × J).
    pub qpos: Matrix,
    /// Follower joint velocities (T × J), when recorded.
    pub qvel: Option<Matrix>,
    /// Follower joint efforts (T × J), when recorded.
    pub effort: Option<Matrix>,
    /// Leader joint commands (T × J).
    pub action: Matrix,
    /// Camera streams, in the dataset's camera order.
    pub cameras: Vec<Camera>,
    /// How a timestamped recording was resampled (MCAP); `None` for frame-indexed files.
    pub recording: Option<RecordingInfo>,
}

impl Episode {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.qpos.rows
    }
    pub fn is_empty(&self) -> bool {
        self.qpos.rows == 0
    }
}

/// Provenance of an episode resampled from timestamped topics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RecordingInfo {
    /// `mcap`.
    pub format: String,
    /// Time of frame 0 (ns, the topics' stamp clock).
    pub grid_start_ns: i64,
    pub grid_fps: f64,
    pub frames: usize,
    /// The gap limit the episode was checked against (s).
    pub max_gap_s: f64,
    /// Every topic the episode was built from.
    pub topics: Vec<TopicStats>,
    /// The stamp range `[start, end]` (ns) this episode was cut from, when `--split-at-gaps`
    /// split the recording at a gap.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_ns: Option<[i64; 2]>,
}

/// One topic of a resampled recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TopicStats {
    pub topic: String,
    /// `follower_left`, `leader_right`, `camera.cam_high`, …
    pub role: String,
    pub messages: usize,
    pub rate_hz: f64,
    /// Largest interval between consecutive messages (s).
    pub max_gap_s: f64,
    /// Messages missing by the topic's median period.
    pub dropped_estimate: usize,
    /// First message relative to frame 0 (s; ≤ 0: every required topic covers the grid).
    pub start_offset_s: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mode_scaler_is_a_number_in_the_closed_unit_interval() {
        assert_eq!(ModeScaler::parse(" 0.9 ").unwrap().get(), 0.9);
        assert_eq!(ModeScaler::new(0.0).unwrap().get(), 0.0);
        assert_eq!(ModeScaler::new(1.0).unwrap().get(), 1.0);
        for bad in ["1.5", "-0.1", "NaN", "inf", "x", ""] {
            let e = ModeScaler::parse(bad).unwrap_err().to_string();
            assert!(e.contains("is not a number in [0, 1]"), "{bad}: {e}");
        }
        assert!(ModeScaler::new(f64::NAN).is_err());
        assert_eq!(
            ModeScaler::new(-1.0).unwrap_err().to_string(),
            "-1 is not in [0, 1]"
        );
    }
}
