//! Reader of ROS 2 MCAP recordings (`ros2 bag record -s mcap`, `reference/formats.md` §4):
//! raw extraction (messages decoded by the dynamic CDR decoder from the `ros2msg` schemas the
//! file carries) kept apart from the semantic mapping (which topic is which arm or camera,
//! joints taken by name, ALOHA gripper normalization) and from the resampling onto the
//! dataset's uniform time grid. Declines files that are not MCAP, quickly.

pub mod cdr;
pub mod msg;
pub mod resample;

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::{Arc, Mutex};

use rayon::prelude::*;
use serde::Serialize;

use self::cdr::Value;
use crate::episode::{Annotation, Camera, Episode, Matrix, Mode};
use crate::error::{Error, Result};
use crate::imaging;
use crate::manifest::{RecordingInfo, TopicStats};
use crate::sources::aloha_hdf5::ArmSelect;

/// The 8 magic bytes every MCAP file starts (and ends) with.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// The joint names an Interbotix arm driver publishes in `JointState.name`: six arm joints
/// (in ALOHA vector order), the gripper joint (rad) and the two finger positions (m).
pub const INTERBOTIX_JOINT_NAMES: [&str; 9] = {
    // ALOHA's vector order (the one list), then the two finger positions.
    let arm = crate::episode::ARM_JOINTS;
    let mut out = [""; 9];
    let mut i = 0;
    while i < arm.len() {
        out[i] = arm[i];
        i += 1;
    }
    out[7] = "left_finger";
    out[8] = "right_finger";
    out
};

/// ALOHA 2 (Interbotix `aloha/constants.py`) gripper constants.
pub mod gripper {
    pub const LEADER_JOINT_OPEN: f64 = 0.8298;
    pub const LEADER_JOINT_CLOSE: f64 = -0.0552;
    pub const FOLLOWER_POSITION_OPEN: f64 = 0.0579;
    pub const FOLLOWER_POSITION_CLOSE: f64 = 0.0440;
    pub const FOLLOWER_JOINT_OPEN: f64 = 1.6214;
    pub const FOLLOWER_JOINT_CLOSE: f64 = 0.6197;

    /// Leader gripper joint (rad) → [0, 1] (`LEADER_GRIPPER_JOINT_NORMALIZE_FN`).
    pub fn leader_joint_normalize(x: f64) -> f64 {
        (x - LEADER_JOINT_CLOSE) / (LEADER_JOINT_OPEN - LEADER_JOINT_CLOSE)
    }
    /// Follower finger position (m) → [0, 1] (`FOLLOWER_GRIPPER_POSITION_NORMALIZE_FN`).
    pub fn follower_position_normalize(x: f64) -> f64 {
        (x - FOLLOWER_POSITION_CLOSE) / (FOLLOWER_POSITION_OPEN - FOLLOWER_POSITION_CLOSE)
    }
    /// Follower finger velocity (m/s) → normalized (`FOLLOWER_GRIPPER_VELOCITY_NORMALIZE_FN`).
    pub fn follower_velocity_normalize(x: f64) -> f64 {
        x / (FOLLOWER_POSITION_OPEN - FOLLOWER_POSITION_CLOSE)
    }
}

/// What a topic is for.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum Role {
    Follower(String),
    Leader(String),
    Camera(String),
}

impl Role {
    /// `follower_left`, `leader_right`, `camera.cam_high`.
    pub fn name(&self) -> String {
        match self {
            Role::Follower(s) => format!("follower_{s}"),
            Role::Leader(s) => format!("leader_{s}"),
            Role::Camera(c) => format!("camera.{c}"),
        }
    }
    /// Parse a `--topic ROLE=TOPIC` role.
    pub fn parse(s: &str) -> Option<Role> {
        if let Some(c) = s.strip_prefix("camera.") {
            return (!c.is_empty()).then(|| Role::Camera(c.to_string()));
        }
        match s {
            "follower_left" => Some(Role::Follower("left".into())),
            "follower_right" => Some(Role::Follower("right".into())),
            "leader_left" => Some(Role::Leader("left".into())),
            "leader_right" => Some(Role::Leader("right".into())),
            _ => None,
        }
    }
}

/// The ALOHA ROS 2 default role of a topic, if it has one.
pub fn default_role(topic: &str) -> Option<Role> {
    for side in ["left", "right"] {
        if topic == format!("/follower_{side}/joint_states") {
            return Some(Role::Follower(side.into()));
        }
        if topic == format!("/leader_{side}/joint_states") {
            return Some(Role::Leader(side.into()));
        }
    }
    let t = topic.strip_suffix("/compressed").unwrap_or(topic);
    for suffix in [
        "/camera/color/image_rect_raw",
        "/color/image_rect_raw",
        "/image_raw",
    ] {
        if let Some(cam) = t.strip_suffix(suffix) {
            let cam = cam.trim_start_matches('/');
            let cam = cam.strip_prefix("usb_").unwrap_or(cam);
            if !cam.is_empty() && !cam.contains('/') {
                return Some(Role::Camera(cam.to_string()));
            }
        }
    }
    None
}

/// How to read MCAP recordings.
#[derive(Debug, Clone)]
pub struct McapOptions {
    /// Dataset rate (Hz) of the uniform grid.
    pub fps: f64,
    /// A required topic silent for longer than this (s) inside the grid is an error.
    pub max_gap: f64,
    /// Role → topic overrides (`--topic follower_left=/my/joint_states`).
    pub topics: BTreeMap<String, String>,
    /// Cameras to keep (`None`: all); other camera topics are not decoded.
    pub cameras: Option<Vec<String>>,
    /// Output image size: images are decoded and resized as their chunk is decoded (in
    /// parallel), so the episode never holds its full-size frames.
    pub resize_to: Option<(usize, usize)>,
    /// Only this stamp range `[start, end]` (ns) of the recording (one part of a recording
    /// split at its gaps, see [`parts`]).
    pub window: Option<(i64, i64)>,
    /// Keep only stamps (no image data): for planning the parts of a recording.
    pub stamps_only: bool,
}

/// One joint sample of an arm: time (ns) and the 7 mapped values of position, velocity, effort.
#[derive(Debug, Clone, Copy)]
pub struct JointSample {
    pub t: i64,
    pub pos: [f64; 7],
    pub vel: [f64; 7],
    pub eff: [f64; 7],
}

/// One image message, kept encoded until the grid says it is needed.
#[derive(Debug, Clone)]
pub struct ImageSample {
    pub t: i64,
    pub kind: ImageKind,
    /// The message's image bytes (emptied once `resized` is filled).
    pub data: Vec<u8>,
    /// `(source height, source width, pixels at McapOptions::resize_to)`, when resizing early.
    pub resized: Option<(usize, usize, Vec<u8>)>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ImageKind {
    Raw {
        height: usize,
        width: usize,
        encoding: String,
        step: usize,
    },
    Compressed {
        format: String,
    },
}

/// What one pass over a file extracted, before mapping onto the grid.
#[derive(Debug, Default)]
pub struct Extracted {
    pub joints: BTreeMap<Role, (String, Vec<JointSample>)>,
    pub images: BTreeMap<Role, (String, Vec<ImageSample>)>,
}

/// Summary of one topic for `inspect`.
#[derive(Debug, Clone, Serialize)]
pub struct TopicSummary {
    pub topic: String,
    pub schema: String,
    pub encoding: String,
    pub messages: u64,
    pub rate_hz: f64,
    /// Largest interval between consecutive messages (s, log time).
    pub max_gap_s: f64,
    /// Messages missing by the topic's median period (log time).
    pub dropped_estimate: usize,
    pub role: Option<String>,
}

/// What `inspect` shows of an MCAP file.
#[derive(Debug, Clone, Serialize)]
pub struct McapInfo {
    pub profile: String,
    pub library: String,
    pub messages: u64,
    pub duration_s: f64,
    pub topics: Vec<TopicSummary>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Joint vector width the default mapping gives (7 per follower arm).
    pub dof: usize,
}

fn mcap_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::input(
        path,
        "file",
        format!(
            "truncated or corrupt MCAP ({e}); a recording cut short can sometimes be recovered with `mcap recover`"
        ),
    )
}

/// Read a whole file and check it is MCAP.
pub fn load(path: &Path) -> Result<Vec<u8>> {
    let buf = std::fs::read(path).map_err(|e| Error::input(path, "file", e.to_string()))?;
    if buf.len() < 8 || &buf[..8] != MAGIC {
        return Err(Error::input(path, "file", "not an MCAP file (bad magic)"));
    }
    Ok(buf)
}

/// The metadata records (name → key/value map), read without decompressing any chunk.
pub fn metadata(path: &Path, buf: &[u8]) -> Result<BTreeMap<String, BTreeMap<String, String>>> {
    let mut out = BTreeMap::new();
    let reader = mcap::read::LinearReader::new(buf).map_err(|e| mcap_err(path, e))?;
    for rec in reader {
        if let mcap::records::Record::Metadata(m) = rec.map_err(|e| mcap_err(path, e))? {
            out.insert(m.name, m.metadata);
        }
    }
    Ok(out)
}

/// The metadata records found through the summary section's metadata index: reads the footer,
/// the summary and the indexed records only, not the file. `None` when the file has no summary
/// or no metadata index (the caller then scans the whole file).
fn indexed_metadata(path: &Path) -> Option<BTreeMap<String, BTreeMap<String, String>>> {
    use std::io::{Read, Seek, SeekFrom};
    const FOOTER: usize = 1 + 8 + 20 + 8; // opcode, length, footer fields, magic
    let mut f = std::fs::File::open(path).ok()?;
    let len = f.metadata().ok()?.len() as usize;
    let mut read_at = |pos: usize, n: usize| -> Option<Vec<u8>> {
        f.seek(SeekFrom::Start(pos as u64)).ok()?;
        let mut b = vec![0; n];
        f.read_exact(&mut b).ok()?;
        Some(b)
    };
    let tail = read_at(len.checked_sub(FOOTER)?, FOOTER)?;
    let u64_at = |b: &[u8], i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
    if &tail[FOOTER - 8..] != MAGIC
        || tail[0] != mcap::records::op::FOOTER
        || u64_at(&tail, 1) != 20
    {
        return None;
    }
    let start = u64_at(&tail, 9) as usize;
    if start == 0 || start < 8 || start > len - FOOTER {
        return None;
    }
    let summary = read_at(start, len - FOOTER - start)?;
    let mut indexes = Vec::new();
    for rec in mcap::read::LinearReader::sans_magic(&summary) {
        if let mcap::records::Record::MetadataIndex(i) = rec.ok()? {
            indexes.push(i);
        }
    }
    if indexes.is_empty() {
        return None;
    }
    let mut out = BTreeMap::new();
    for i in indexes {
        let rec = read_at(i.offset as usize, i.length as usize)?;
        if rec.len() < 9 || rec[0] != mcap::records::op::METADATA {
            return None;
        }
        match mcap::read::parse_record(mcap::records::op::METADATA, &rec[9..]).ok()? {
            mcap::records::Record::Metadata(m) => {
                out.insert(m.name, m.metadata);
            }
            _ => return None,
        }
    }
    Some(out)
}

pub use crate::annotations::MetaAnnotation;

/// The `momo` metadata record of a file (`task`, `mode`, `mode_scaler`), if it has one.
/// Ingest calls this for every file while planning, so it reads only the summary when it can.
pub fn meta_annotation(path: &Path) -> Result<Option<MetaAnnotation>> {
    let md = match indexed_metadata(path) {
        Some(md) => md,
        None => {
            let buf = load(path)?;
            metadata(path, &buf)?
        }
    };
    let Some(m) = md.get("momo") else {
        return Ok(None);
    };
    let field = |k: &str| m.get(k).map(|s| s.trim()).filter(|s| !s.is_empty());
    let mode = match field("mode") {
        None => None,
        Some(s) => Some(Mode::parse(s).ok_or_else(|| {
            Error::input(path, "metadata momo.mode", format!("{s:?} is not A or B"))
        })?),
    };
    let mode_scaler = match field("mode_scaler") {
        None => None,
        Some(s) => match s.parse::<f64>() {
            Ok(v) if (0.0..=1.0).contains(&v) => Some(v),
            _ => {
                return Err(Error::input(
                    path,
                    "metadata momo.mode_scaler",
                    format!("{s:?} is not a number in [0, 1]"),
                ));
            }
        },
    };
    Ok(Some(MetaAnnotation {
        task: field("task").map(str::to_string),
        mode,
        mode_scaler,
    }))
}

fn role_of(topic: &str, opts: &McapOptions) -> Option<Role> {
    for (role, t) in &opts.topics {
        if t == topic {
            return Role::parse(role);
        }
    }
    let r = default_role(topic)?;
    // an overridden role no longer takes its default topic
    (!opts.topics.contains_key(&r.name())).then_some(r)
}

fn stamp(v: &Value, log_time: u64) -> i64 {
    let sec = v
        .path("header.stamp.sec")
        .and_then(Value::as_i64)
        .unwrap_or(0);
    let ns = v
        .path("header.stamp.nanosec")
        .and_then(Value::as_i64)
        .unwrap_or(0);
    if sec == 0 && ns == 0 {
        log_time as i64
    } else {
        sec * 1_000_000_000 + ns
    }
}

fn numbers<'a>(v: &'a Value, name: &str) -> &'a [f64] {
    match v.get(name) {
        Some(Value::Numbers(x)) => x,
        _ => &[],
    }
}

/// Position, velocity and effort of one arm's 7 ALOHA values.
type Mapped = ([f64; 7], [f64; 7], [f64; 7]);

/// Map one JointState onto the 7 ALOHA values of an arm, by joint name.
fn map_joints(v: &Value, leader: bool) -> std::result::Result<Mapped, String> {
    let names: &[String] = match v.get("name") {
        Some(Value::Strings(n)) => n,
        _ => return Err("no name[] field: not a sensor_msgs/JointState".into()),
    };
    let (pos, vel, eff) = (
        numbers(v, "position"),
        numbers(v, "velocity"),
        numbers(v, "effort"),
    );
    if pos.len() != names.len() {
        return Err(format!("{} names but {} positions", names.len(), pos.len()));
    }
    let idx = |j: &str| {
        names.iter().position(|n| n == j).ok_or_else(|| {
            format!(
                "joint {j:?} absent from JointState.name (it has: {})",
                names.join(", ")
            )
        })
    };
    let get = |a: &[f64], i: usize| a.get(i).copied().unwrap_or(0.0);
    let (mut p, mut q, mut e) = ([0.0; 7], [0.0; 7], [0.0; 7]);
    for (k, j) in INTERBOTIX_JOINT_NAMES[..6].iter().enumerate() {
        let i = idx(j)?;
        p[k] = pos[i];
        q[k] = get(vel, i);
        e[k] = get(eff, i);
    }
    if leader {
        let g = idx("gripper")?;
        p[6] = gripper::leader_joint_normalize(pos[g]);
        q[6] = get(vel, g);
        e[6] = get(eff, g);
    } else {
        let f = idx("left_finger")?;
        p[6] = gripper::follower_position_normalize(pos[f]);
        q[6] = gripper::follower_velocity_normalize(get(vel, f));
        e[6] = names
            .iter()
            .position(|n| n == "gripper")
            .map(|g| get(eff, g))
            .unwrap_or(get(eff, f));
    }
    Ok((p, q, e))
}

/// One pass over the messages: decode the mapped topics, keep everything else counted only.
pub fn extract(path: &Path, buf: &[u8], opts: &McapOptions) -> Result<Extracted> {
    let mut out = Extracted::default();
    let schemas: Mutex<HashMap<u16, Arc<std::result::Result<msg::Schema, String>>>> =
        Mutex::new(HashMap::new());
    let mut push = |d: Decoded| match d {
        Decoded::Joint(role, topic, s) => out
            .joints
            .entry(role)
            .or_insert_with(|| (topic, Vec::new()))
            .1
            .push(s),
        Decoded::Image(role, topic, s) => out
            .images
            .entry(role)
            .or_insert_with(|| (topic, Vec::new()))
            .1
            .push(s),
    };
    // With a summary, chunks decompress and decode in parallel (results kept in file order);
    // without one (a file cut short), one sequential pass that reports where it breaks.
    let summary = mcap::Summary::read(buf).ok().flatten();
    match summary.filter(|s| !s.chunk_indexes.is_empty()) {
        Some(summary) => {
            let mut chunks = summary.chunk_indexes.clone();
            chunks.sort_by_key(|c| c.chunk_start_offset);
            let decoded: Vec<Result<Vec<Decoded>>> = chunks
                .par_iter()
                .map(|c| {
                    let mut v = Vec::new();
                    let stream = summary
                        .stream_chunk(buf, c)
                        .map_err(|e| mcap_err(path, e))?;
                    for m in stream {
                        let m = m.map_err(|e| mcap_err(path, e))?;
                        if let Some(d) = decode_message(path, &m, opts, &schemas)? {
                            v.push(d);
                        }
                    }
                    Ok(v)
                })
                .collect();
            for chunk in decoded {
                chunk?.into_iter().for_each(&mut push);
            }
        }
        None => {
            for m in mcap::MessageStream::new(buf).map_err(|e| mcap_err(path, e))? {
                let m = m.map_err(|e| mcap_err(path, e))?;
                if let Some(d) = decode_message(path, &m, opts, &schemas)? {
                    push(d);
                }
            }
        }
    }
    Ok(out)
}

/// One decoded sample of a mapped topic.
enum Decoded {
    Joint(Role, String, JointSample),
    Image(Role, String, ImageSample),
}

/// Decode one message of a mapped topic (`None` for topics without a role).
fn decode_message(
    path: &Path,
    m: &mcap::Message,
    opts: &McapOptions,
    schemas: &Mutex<HashMap<u16, Arc<std::result::Result<msg::Schema, String>>>>,
) -> Result<Option<Decoded>> {
    let topic = &m.channel.topic;
    let Some(role) = role_of(topic, opts) else {
        return Ok(None);
    };
    if let (Role::Camera(c), Some(keep)) = (&role, &opts.cameras)
        && !keep.contains(c)
    {
        return Ok(None);
    }
    let field = |what: &str| format!("topic {topic} {what}");
    let Some(schema) = m.channel.schema.as_ref() else {
        return Err(Error::input(path, field("schema"), "channel has no schema"));
    };
    if m.channel.message_encoding != "cdr" || schema.encoding != "ros2msg" {
        return Err(Error::input(
            path,
            field("encoding"),
            format!(
                "message encoding {:?} with schema encoding {:?}: only cdr + ros2msg (ROS 2) is read",
                m.channel.message_encoding, schema.encoding
            ),
        ));
    }
    let parsed = schemas
        .lock()
        .expect("schema cache")
        .entry(schema.id)
        .or_insert_with(|| {
            let text = String::from_utf8_lossy(&schema.data);
            Arc::new(msg::parse(&schema.name, &text))
        })
        .clone();
    let parsed = parsed
        .as_ref()
        .as_ref()
        .map_err(|e| Error::input(path, field(&format!("schema {}", schema.name)), e.clone()))?;
    let mut v = cdr::decode(parsed, &m.data).map_err(|e| {
        Error::input(
            path,
            // the log time, not the sequence number: writers may leave that 0
            field(&format!(
                "message logged at {} ns ({})",
                m.log_time, schema.name
            )),
            format!("does not match its schema: {e}"),
        )
    })?;
    let t = stamp(&v, m.log_time);
    Ok(Some(match &role {
        Role::Follower(_) | Role::Leader(_) => {
            let (pos, vel, eff) = map_joints(&v, matches!(role, Role::Leader(_)))
                .map_err(|e| Error::input(path, field("name"), e))?;
            // NaN or ±inf would pass into every array and statistic downstream.
            for (what, vals) in [("position", &pos), ("velocity", &vel), ("effort", &eff)] {
                if let Some(k) = vals.iter().position(|x| !x.is_finite()) {
                    return Err(Error::input(
                        path,
                        field(&format!("message stamped {t} ns")),
                        format!(
                            "non-finite {what} {} of joint {}",
                            vals[k],
                            crate::episode::ARM_JOINTS[k]
                        ),
                    ));
                }
            }
            Decoded::Joint(role, topic.clone(), JointSample { t, pos, vel, eff })
        }
        Role::Camera(_) => {
            let text =
                |v: &Value, k: &str| v.get(k).and_then(Value::as_str).unwrap_or("").to_string();
            let kind = if v.get("format").is_some() {
                ImageKind::Compressed {
                    format: text(&v, "format"),
                }
            } else {
                let n = |k: &str| v.get(k).and_then(Value::as_i64).unwrap_or(0) as usize;
                ImageKind::Raw {
                    height: n("height"),
                    width: n("width"),
                    encoding: text(&v, "encoding"),
                    step: n("step"),
                }
            };
            let data = match v.take("data") {
                Some(Value::Bytes(b)) => b,
                _ => {
                    return Err(Error::input(
                        path,
                        field("data"),
                        "no uint8[] data: not a sensor_msgs/Image or CompressedImage",
                    ));
                }
            };
            let mut sample = ImageSample {
                t,
                kind,
                data,
                resized: None,
            };
            let outside = opts.window.is_some_and(|(a, b)| t < a || t > b);
            if opts.stamps_only || outside {
                // not needed: keep the stamp only (outside the window it is dropped later)
                sample.data = Vec::new();
            } else if let Some(dst) = opts.resize_to {
                let mut o = Vec::with_capacity(dst.0 * dst.1 * 3);
                let (h, w) = decode_resampled(&sample, dst, &mut o).map_err(|e| {
                    Error::input(path, field(&format!("message stamped {t} ns")), e)
                })?;
                sample.resized = Some((h, w, o));
                sample.data = Vec::new();
            }
            Decoded::Image(role, topic.clone(), sample)
        }
    }))
}

/// Which follower sides a file (or the overrides) provide, in left, right order.
fn sides(x: &Extracted, arm: ArmSelect) -> Vec<String> {
    ["left", "right"]
        .iter()
        .filter(|s| x.joints.contains_key(&Role::Follower(s.to_string())))
        .filter(|s| match arm {
            ArmSelect::Both => true,
            ArmSelect::Left => **s == "left",
            ArmSelect::Right => **s == "right",
        })
        .map(|s| s.to_string())
        .collect()
}

/// The codecs a `CompressedImage.format` may name.
enum Codec {
    Jpeg,
    Png,
}

/// `CompressedImage.format` ("jpeg", "png", "rgb8; jpeg compressed bgr8", …) to its codec.
fn codec(format: &str) -> std::result::Result<Codec, String> {
    let f = format.to_ascii_lowercase();
    if f.contains("png") {
        Ok(Codec::Png)
    } else if f.is_empty() || f.contains("jpeg") || f.contains("jpg") {
        Ok(Codec::Jpeg)
    } else {
        Err(format!(
            "compressed format {format:?} is neither jpeg nor png"
        ))
    }
}

/// Decode one image message and append it resampled to `dst` by this thread's resampler;
/// returns the source size.
fn decode_resampled(
    s: &ImageSample,
    dst: (usize, usize),
    out: &mut Vec<u8>,
) -> std::result::Result<(usize, usize), String> {
    imaging::with_resampler(dst, false, |rs| {
        rs.decode_with(|b| decode_image_into(s, b), out)
    })
}

/// Decode one image message to RGB, `(height, width, pixels)`.
pub fn decode_image(s: &ImageSample) -> std::result::Result<(usize, usize, Vec<u8>), String> {
    let mut out = Vec::new();
    let (h, w) = decode_image_into(s, &mut out)?;
    Ok((h, w, out))
}

/// [`decode_image`] into a reusable buffer (replacing its contents); returns `(height, width)`
/// (see [`imaging::FrameResampler`] for why hot paths keep one).
pub fn decode_image_into(
    s: &ImageSample,
    out: &mut Vec<u8>,
) -> std::result::Result<(usize, usize), String> {
    match &s.kind {
        ImageKind::Compressed { format } => match codec(format)? {
            Codec::Png => {
                let (h, w, px) = decode_png(&s.data)?;
                *out = px;
                Ok((h, w))
            }
            Codec::Jpeg => imaging::decode_jpeg_into(&s.data, out),
        },
        ImageKind::Raw {
            height,
            width,
            encoding,
            step,
        } => {
            let (h, w) = (*height, *width);
            let ch = match encoding.as_str() {
                "rgb8" | "bgr8" => 3,
                "rgba8" | "bgra8" => 4,
                "mono8" | "8UC1" => 1,
                e => {
                    return Err(format!(
                        "image encoding {e:?} is not rgb8, bgr8, rgba8, bgra8 or mono8"
                    ));
                }
            };
            if *step < w * ch || s.data.len() < step * h.saturating_sub(1) + w * ch {
                return Err(format!(
                    "{h}x{w} {encoding} needs step ≥ {} and {} bytes; message has step {step}, {} bytes",
                    w * ch,
                    step * h,
                    s.data.len()
                ));
            }
            out.clear();
            out.reserve(h * w * 3);
            for r in 0..h {
                let row = &s.data[r * step..r * step + w * ch];
                match encoding.as_str() {
                    "rgb8" => out.extend_from_slice(row),
                    "bgr8" => row
                        .chunks_exact(3)
                        .for_each(|p| out.extend_from_slice(&[p[2], p[1], p[0]])),
                    "rgba8" => row
                        .chunks_exact(4)
                        .for_each(|p| out.extend_from_slice(&p[..3])),
                    "bgra8" => row
                        .chunks_exact(4)
                        .for_each(|p| out.extend_from_slice(&[p[2], p[1], p[0]])),
                    _ => row
                        .iter()
                        .for_each(|v| out.extend_from_slice(&[*v, *v, *v])),
                }
            }
            Ok((h, w))
        }
    }
}

fn decode_png(data: &[u8]) -> std::result::Result<(usize, usize, Vec<u8>), String> {
    let mut dec = png::Decoder::new(std::io::Cursor::new(data));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().map_err(|e| format!("PNG: {e}"))?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or("PNG: image too large")?];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| format!("PNG: {e}"))?;
    let (w, h) = (info.width as usize, info.height as usize);
    let px = &buf[..info.buffer_size()];
    let out = match info.color_type {
        png::ColorType::Rgb => px.to_vec(),
        png::ColorType::Rgba => px
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        png::ColorType::Grayscale => px.iter().flat_map(|v| [*v, *v, *v]).collect(),
        png::ColorType::GrayscaleAlpha => px
            .chunks_exact(2)
            .flat_map(|p| [p[0], p[0], p[0]])
            .collect(),
        png::ColorType::Indexed => return Err("PNG: indexed colour after expansion".into()),
    };
    Ok((h, w, out))
}

fn topic_stats(role: &Role, topic: &str, t: &[i64], grid: &resample::Grid) -> TopicStats {
    let s = resample::stamp_stats(t);
    TopicStats {
        topic: topic.to_string(),
        role: role.name(),
        messages: t.len(),
        rate_hz: s.rate_hz,
        max_gap_s: s.max_gap_s,
        dropped_estimate: s.dropped_estimate,
        start_offset_s: (t[0] - grid.start) as f64 * 1e-9,
    }
}

/// The follower sides and camera names an extracted file provides.
fn layout(x: &Extracted, arm: ArmSelect) -> (Vec<String>, Vec<String>) {
    let cams = x
        .images
        .keys()
        .filter_map(|r| match r {
            Role::Camera(c) => Some(c.clone()),
            _ => None,
        })
        .collect();
    (sides(x, arm), cams)
}

/// Read an MCAP recording as an episode on the uniform `opts.fps` grid (its SHA-256 computed
/// from the same read).
pub fn read(
    path: &Path,
    ropts: &super::aloha_hdf5::ReadOptions,
    opts: &McapOptions,
    source: String,
    annotation: Annotation,
) -> Result<Episode> {
    let buf = load(path)?;
    // the file is read once: hashed while it is decoded
    let (sha256, x) = rayon::join(
        || crate::fsutil::sha256_bytes(&buf),
        || extract(path, &buf, opts),
    );
    let mut x = x?;
    drop(buf);
    cut_to_window(&mut x, opts.window);
    let (required, arms, cams) = required_topics(path, &x, ropts)?;
    let required: Vec<(Role, &str, Vec<i64>)> = required;
    let grid = grid_over(path, &required, opts.fps)?;
    for (role, topic, t) in &required {
        resample::check_gaps(t, &grid, opts.max_gap)
            .map_err(|e| Error::input(path, format!("topic {topic} ({})", role.name()), e))?;
    }
    decode_on_grid(
        path, ropts, opts, source, annotation, sha256, &x, &required, &arms, &cams, grid,
    )
}

/// Drop the samples outside `window` (one part of a recording split at its gaps).
fn cut_to_window(x: &mut Extracted, window: Option<(i64, i64)>) {
    if let Some((a, b)) = window {
        for (_, v) in x.joints.values_mut() {
            v.retain(|m| m.t >= a && m.t <= b);
        }
        for (_, v) in x.images.values_mut() {
            v.retain(|m| m.t >= a && m.t <= b);
        }
    }
}

/// The frames [`read`] gives the recording (its `opts.window`): the same grid, from a
/// stamps-only pass that decodes no image.
pub fn frames(
    path: &Path,
    ropts: &super::aloha_hdf5::ReadOptions,
    opts: &McapOptions,
) -> Result<usize> {
    let buf = load(path)?;
    let o = McapOptions {
        stamps_only: true,
        ..opts.clone()
    };
    let mut x = extract(path, &buf, &o)?;
    drop(buf);
    cut_to_window(&mut x, opts.window);
    let (required, _, _) = required_topics(path, &x, ropts)?;
    Ok(grid_over(path, &required, opts.fps)?.frames)
}

/// The grid over the time every required topic covers.
fn grid_over(path: &Path, required: &[Required<'_>], fps: f64) -> Result<resample::Grid> {
    let spans: Vec<(&str, i64, i64)> = required
        .iter()
        .map(|(_, topic, t)| (*topic, t[0], *t.last().expect("checked non-empty")))
        .collect();
    resample::Grid::spanning(&spans, fps).map_err(|e| Error::input(path, "topics", e))
}

/// A topic the episode needs, with its stamps.
type Required<'a> = (Role, &'a str, Vec<i64>);

/// The topics an episode needs (followers and leaders of the arms kept, the cameras kept),
/// with their stamps checked; and the arms and cameras.
#[allow(clippy::type_complexity)]
fn required_topics<'a>(
    path: &Path,
    x: &'a Extracted,
    ropts: &super::aloha_hdf5::ReadOptions,
) -> Result<(Vec<Required<'a>>, Vec<String>, Vec<String>)> {
    let (arms, all_cams) = layout(x, ropts.arm);
    if arms.is_empty() {
        return Err(Error::input(
            path,
            "topic /follower_<left|right>/joint_states",
            "missing required topic: no follower joint states (map one with --topic follower_left=TOPIC)",
        ));
    }
    let mut required: Vec<(Role, &str, Vec<i64>)> = Vec::new();
    for side in &arms {
        for role in [Role::Follower(side.clone()), Role::Leader(side.clone())] {
            let Some((topic, samples)) = x.joints.get(&role) else {
                return Err(Error::input(
                    path,
                    format!("topic for {}", role.name()),
                    format!(
                        "missing required topic (default /{}/joint_states; map with --topic {}=TOPIC)",
                        role.name(),
                        role.name()
                    ),
                ));
            };
            required.push((role.clone(), topic, samples.iter().map(|s| s.t).collect()));
        }
    }
    let cams: Vec<String> = match &ropts.cameras {
        None => all_cams,
        Some(wanted) => {
            for c in wanted {
                if !all_cams.contains(c) {
                    return Err(Error::input(
                        path,
                        format!("camera {c}"),
                        format!(
                            "missing required topic (cameras found: {}; map with --topic camera.{c}=TOPIC)",
                            if all_cams.is_empty() {
                                "none".into()
                            } else {
                                all_cams.join(", ")
                            }
                        ),
                    ));
                }
            }
            wanted.clone()
        }
    };
    for c in &cams {
        let role = Role::Camera(c.clone());
        let (topic, samples) = &x.images[&role];
        required.push((role, topic, samples.iter().map(|s| s.t).collect()));
    }
    for (role, topic, t) in &required {
        resample::check_stamps(t).map_err(|e| {
            Error::input(
                path,
                format!("topic {topic} ({}) header.stamp", role.name()),
                e,
            )
        })?;
    }
    Ok((required, arms, cams))
}

pub use super::StampRange;

/// The stamp ranges `[start, end]` of a recording between its gaps: where every required topic
/// has messages no more than `opts.max_gap` apart. Ranges shorter than `min_s` are left out
/// (returned second). One range = no gap.
pub fn parts(
    path: &Path,
    ropts: &super::aloha_hdf5::ReadOptions,
    opts: &McapOptions,
    min_s: f64,
) -> Result<(Vec<StampRange>, Vec<StampRange>)> {
    let buf = load(path)?;
    let o = McapOptions {
        stamps_only: true,
        window: None,
        ..opts.clone()
    };
    let x = extract(path, &buf, &o)?;
    drop(buf);
    let (required, _, _) = required_topics(path, &x, ropts)?;
    let grid = grid_over(path, &required, opts.fps)?;
    let (start, end) = (grid.start, grid.end);
    // every gap of every topic, merged
    let limit = (opts.max_gap * 1e9) as i64;
    let mut gaps: Vec<(i64, i64)> = required
        .iter()
        .flat_map(|r| {
            r.2.windows(2)
                .filter(|w| w[1] - w[0] > limit)
                .map(|w| (w[0], w[1]))
        })
        .collect();
    gaps.sort();
    let mut merged: Vec<(i64, i64)> = Vec::new();
    for g in gaps {
        match merged.last_mut() {
            Some(m) if g.0 <= m.1 => m.1 = m.1.max(g.1),
            _ => merged.push(g),
        }
    }
    let mut ranges = Vec::new();
    let mut from = start;
    for (a, b) in merged {
        if a >= from {
            ranges.push((from, a.min(end)));
        }
        from = from.max(b);
    }
    if from <= end {
        ranges.push((from, end));
    }
    let min_ns = (min_s * 1e9) as i64;
    let (keep, short): (Vec<_>, Vec<_>) = ranges
        .into_iter()
        .filter(|(a, b)| b >= a)
        .partition(|(a, b)| b - a >= min_ns);
    Ok((keep, short))
}

/// Interpolate the joints and pick the images of an episode on `grid`.
#[allow(clippy::too_many_arguments)]
fn decode_on_grid(
    path: &Path,
    ropts: &super::aloha_hdf5::ReadOptions,
    opts: &McapOptions,
    source: String,
    annotation: Annotation,
    sha256: String,
    x: &Extracted,
    required: &[Required<'_>],
    arms: &[String],
    cams: &[String],
    grid: resample::Grid,
) -> Result<Episode> {
    let n = grid.frames;
    let j = 7 * arms.len();
    let (mut qpos, mut qvel, mut effort, mut action) = (
        vec![0f32; n * j],
        vec![0f32; n * j],
        vec![0f32; n * j],
        vec![0f32; n * j],
    );
    for (a, side) in arms.iter().enumerate() {
        let f = &x.joints[&Role::Follower(side.clone())].1;
        let l = &x.joints[&Role::Leader(side.clone())].1;
        let ft: Vec<i64> = f.iter().map(|s| s.t).collect();
        let lt: Vec<i64> = l.iter().map(|s| s.t).collect();
        for (k, (i0, i1, w)) in resample::linear_weights(&ft, &grid).into_iter().enumerate() {
            for c in 0..7 {
                let lerp = |a: f64, b: f64| (a + (b - a) * w) as f32;
                qpos[k * j + a * 7 + c] = lerp(f[i0].pos[c], f[i1].pos[c]);
                qvel[k * j + a * 7 + c] = lerp(f[i0].vel[c], f[i1].vel[c]);
                effort[k * j + a * 7 + c] = lerp(f[i0].eff[c], f[i1].eff[c]);
            }
        }
        for (k, (i0, i1, w)) in resample::linear_weights(&lt, &grid).into_iter().enumerate() {
            for c in 0..7 {
                action[k * j + a * 7 + c] =
                    (l[i0].pos[c] + (l[i1].pos[c] - l[i0].pos[c]) * w) as f32;
            }
        }
    }
    let mut cameras = Vec::new();
    for c in cams {
        let (topic, samples) = &x.images[&Role::Camera(c.clone())];
        let t: Vec<i64> = samples.iter().map(|s| s.t).collect();
        let pick = resample::previous_indices(&t, &grid);
        let field = format!("topic {topic} (camera.{c})");
        if let Some((h0, w0, first)) = &samples[pick[0]].resized {
            crate::episode::check_budget(n, &[(*h0, *w0)])
                .map_err(|e| Error::input(path, &field, e))?;
            let mut frames = Vec::with_capacity(n * first.len());
            for &i in &pick {
                let (h, w, px) = samples[i].resized.as_ref().expect("all resized");
                if (*h, *w) != (*h0, *w0) {
                    return Err(Error::input(
                        path,
                        &field,
                        format!("message {i} is {h}x{w}, the first used one {h0}x{w0}"),
                    ));
                }
                frames.extend_from_slice(px);
            }
            let (dh, dw) = opts.resize_to.expect("resized");
            cameras.push(Camera {
                name: c.clone(),
                height: dh,
                width: dw,
                frames,
            });
            continue;
        }
        let (h0, w0, _) =
            decode_image(&samples[pick[0]]).map_err(|e| Error::input(path, &field, e))?;
        let dst = ropts.image_size.unwrap_or((h0, w0));
        // decode each used message once, in parallel, in order
        let mut used: Vec<usize> = pick.clone();
        used.dedup();
        let decoded: Vec<Result<Vec<u8>>> = used
            .par_iter()
            .map(|&i| {
                let mut o = Vec::with_capacity(dst.0 * dst.1 * 3);
                let (h, w) = decode_resampled(&samples[i], dst, &mut o).map_err(|e| {
                    let t = samples[i].t;
                    Error::input(path, &field, format!("message {i} (stamped {t} ns): {e}"))
                })?;
                if (h, w) != (h0, w0) {
                    return Err(Error::input(
                        path,
                        &field,
                        format!("message {i} is {h}x{w}, the first used one {h0}x{w0}"),
                    ));
                }
                Ok(o)
            })
            .collect();
        let decoded: Vec<Vec<u8>> = decoded.into_iter().collect::<Result<_>>()?;
        crate::episode::check_budget(n, &[dst]).map_err(|e| Error::input(path, &field, e))?;
        let mut frames = Vec::with_capacity(n * dst.0 * dst.1 * 3);
        let mut u = 0;
        for (k, i) in pick.iter().enumerate() {
            if k > 0 && *i != pick[k - 1] {
                u += 1;
            }
            frames.extend_from_slice(&decoded[u]);
        }
        cameras.push(Camera {
            name: c.clone(),
            height: dst.0,
            width: dst.1,
            frames,
        });
    }
    let topics = required
        .iter()
        .map(|(role, topic, t)| topic_stats(role, topic, t, &grid))
        .collect();
    let info = RecordingInfo {
        format: "mcap".into(),
        grid_start_ns: grid.start,
        grid_fps: opts.fps,
        frames: n,
        max_gap_s: opts.max_gap,
        topics,
        window_ns: opts.window.map(|(a, b)| [a, b]),
    };
    Ok(Episode {
        source,
        source_sha256: sha256,
        annotation,
        qpos: Matrix::new(n, j, qpos),
        qvel: Some(Matrix::new(n, j, qvel)),
        effort: Some(Matrix::new(n, j, effort)),
        action: Matrix::new(n, j, action),
        cameras,
        recording: Some(info),
    })
}

/// Topics, schemas, counts, rates, duration and metadata of an MCAP file.
pub fn info(path: &Path) -> Result<McapInfo> {
    let buf = load(path)?;
    let md = metadata(path, &buf)?;
    let (mut profile, mut library) = (String::new(), String::new());
    if let Ok(mut r) = mcap::read::LinearReader::new(&buf)
        && let Some(Ok(mcap::records::Record::Header(h))) = r.next()
    {
        profile = h.profile;
        library = h.library;
    }
    // per topic: schema name, message encoding, log times
    let mut per: BTreeMap<String, (String, String, Vec<i64>)> = BTreeMap::new();
    let (mut first, mut last, mut total) = (u64::MAX, 0u64, 0u64);
    for m in mcap::MessageStream::new(&buf).map_err(|e| mcap_err(path, e))? {
        let m = m.map_err(|e| mcap_err(path, e))?;
        let e = per.entry(m.channel.topic.clone()).or_insert_with(|| {
            let s = m.channel.schema.as_ref();
            (
                s.map(|s| s.name.clone()).unwrap_or_default(),
                m.channel.message_encoding.clone(),
                Vec::new(),
            )
        });
        e.2.push(m.log_time as i64);
        first = first.min(m.log_time);
        last = last.max(m.log_time);
        total += 1;
    }
    let opts = McapOptions {
        fps: 50.0,
        max_gap: 0.0,
        topics: BTreeMap::new(),
        cameras: None,
        resize_to: None,
        window: None,
        stamps_only: true,
    };
    let topics: Vec<TopicSummary> = per
        .into_iter()
        .map(|(topic, (schema, encoding, mut t))| {
            t.sort_unstable();
            let st = resample::stamp_stats(&t);
            TopicSummary {
                rate_hz: st.rate_hz,
                max_gap_s: st.max_gap_s,
                dropped_estimate: st.dropped_estimate,
                role: role_of(&topic, &opts).map(|r| r.name()),
                topic,
                schema,
                encoding,
                messages: t.len() as u64,
            }
        })
        .collect();
    let followers = topics
        .iter()
        .filter(|t| {
            t.role
                .as_deref()
                .is_some_and(|r| r.starts_with("follower_"))
        })
        .count();
    Ok(McapInfo {
        profile,
        library,
        messages: total,
        duration_s: if total > 0 {
            (last - first) as f64 * 1e-9
        } else {
            0.0
        },
        topics,
        metadata: md,
        dof: 7 * followers,
    })
}

/// ROS 2 MCAP recordings as a [`super::Source`].
pub struct Mcap;

impl super::Source for Mcap {
    fn name(&self) -> &'static str {
        "mcap"
    }

    fn extensions(&self) -> &'static [&'static str] {
        &["mcap"]
    }

    fn sniff(&self, head: &[u8]) -> bool {
        head.starts_with(MAGIC)
    }

    fn self_annotation(&self, path: &Path) -> Result<Option<MetaAnnotation>> {
        meta_annotation(path)
    }

    fn split_parts(
        &self,
        path: &Path,
        opts: &super::SourceOptions,
        min_s: f64,
    ) -> Result<Option<(Vec<StampRange>, Vec<StampRange>)>> {
        parts(path, &opts.read, &opts.mcap, min_s).map(Some)
    }

    fn read(
        &self,
        path: &Path,
        window: Option<StampRange>,
        opts: &super::SourceOptions,
        source: String,
        annotation: Annotation,
    ) -> Result<Episode> {
        let mo = McapOptions {
            window,
            ..opts.mcap.clone()
        };
        read(path, &opts.read, &mo, source, annotation)
    }

    fn frames(
        &self,
        path: &Path,
        window: Option<StampRange>,
        opts: &super::SourceOptions,
    ) -> Result<usize> {
        let mo = McapOptions {
            window,
            ..opts.mcap.clone()
        };
        frames(path, &opts.read, &mo)
    }

    fn inspect(&self, path: &Path) -> Result<serde_json::Value> {
        Ok(serde_json::json!({"kind": self.name(), "path": path, "recording": info(path)?}))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_through_the_summary_index_equals_a_full_scan() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.mcap");
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&path).unwrap(),
        ))
        .unwrap();
        let mut md = BTreeMap::new();
        md.insert("task".to_string(), "pick".to_string());
        w.write_metadata(&mcap::records::Metadata {
            name: "momo".into(),
            metadata: md,
        })
        .unwrap();
        w.finish().unwrap();
        drop(w);
        let indexed = indexed_metadata(&path).expect("the writer emits a metadata index");
        let buf = load(&path).unwrap();
        assert_eq!(indexed, metadata(&path, &buf).unwrap());
        assert_eq!(indexed["momo"]["task"], "pick");
        // a file cut short has no footer: no shortcut, the full scan reports it
        std::fs::write(&path, &buf[..buf.len() - 10]).unwrap();
        assert!(indexed_metadata(&path).is_none());
    }
}
