//! Reader of ROS 2 MCAP recordings (`ros2 bag record -s mcap`, `reference/formats.md` §4):
//! raw extraction (messages decoded by the dynamic CDR decoder from the `ros2msg` schemas the
//! file carries) kept apart from the semantic mapping (which topic is which arm or camera,
//! joints taken by name, ALOHA gripper normalization) and from the resampling onto the
//! dataset's uniform time grid. Declines files that are not MCAP, quickly.
//!
//! `container` reads the file and extracts messages, `roles` says which topic is which and maps
//! joints by name, `images` decodes camera frames, `resample` puts streams on the grid,
//! `inspect` summarizes a recording; this module puts an episode together from them (the topics
//! an episode needs, the grid over them, the parts between gaps) and is the [`super::Source`].

pub mod cdr;
mod container;
mod images;
mod inspect;
pub mod msg;
pub mod resample;
mod roles;

pub use container::*;
pub use images::*;
pub use inspect::*;
pub use roles::*;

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
    let [qpos, qvel, effort, action] = joints_on_grid(x, arms, &grid);
    let cameras = cams
        .iter()
        .map(|c| camera_on_grid(path, ropts, opts, c, x, &grid))
        .collect::<Result<Vec<Camera>>>()?;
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

/// The arms' joints interpolated on `grid`: qpos, qvel, effort (the followers) and the action
/// (the leaders), each frames × 7·arms, row-major.
fn joints_on_grid(x: &Extracted, arms: &[String], grid: &resample::Grid) -> [Vec<f32>; 4] {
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
        for (k, (i0, i1, w)) in resample::linear_weights(&ft, grid).into_iter().enumerate() {
            for c in 0..7 {
                let lerp = |a: f64, b: f64| (a + (b - a) * w) as f32;
                qpos[k * j + a * 7 + c] = lerp(f[i0].pos[c], f[i1].pos[c]);
                qvel[k * j + a * 7 + c] = lerp(f[i0].vel[c], f[i1].vel[c]);
                effort[k * j + a * 7 + c] = lerp(f[i0].eff[c], f[i1].eff[c]);
            }
        }
        for (k, (i0, i1, w)) in resample::linear_weights(&lt, grid).into_iter().enumerate() {
            for c in 0..7 {
                action[k * j + a * 7 + c] =
                    (l[i0].pos[c] + (l[i1].pos[c] - l[i0].pos[c]) * w) as f32;
            }
        }
    }
    [qpos, qvel, effort, action]
}

/// Camera `c`'s frames on `grid`: the latest message at or before each frame, decoded (or
/// already resized while reading) once per message used.
fn camera_on_grid(
    path: &Path,
    ropts: &super::aloha_hdf5::ReadOptions,
    opts: &McapOptions,
    c: &str,
    x: &Extracted,
    grid: &resample::Grid,
) -> Result<Camera> {
    let n = grid.frames;
    let (topic, samples) = &x.images[&Role::Camera(c.to_string())];
    let t: Vec<i64> = samples.iter().map(|s| s.t).collect();
    let pick = resample::previous_indices(&t, grid);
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
        return Ok(Camera {
            name: c.to_string(),
            height: dh,
            width: dw,
            frames,
        });
    }
    let (h0, w0, _) = decode_image(&samples[pick[0]]).map_err(|e| Error::input(path, &field, e))?;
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
    Ok(Camera {
        name: c.to_string(),
        height: dst.0,
        width: dst.1,
        frames,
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
