//! The video files of a LeRobot dataset, one series per camera
//! (`videos/observation.images.<cam>/chunk-XXX/file-YYY.mp4`): each episode's samples are
//! appended to the camera's current file unless they would take it to
//! `video_files_size_in_mb`, in which case the episode starts the next file — LeRobot's own
//! rule (`LeRobotDataset._save_episode_video`), so an episode never straddles two files.

use std::path::{Path, PathBuf};

use super::{CHUNKS_SIZE, image_key};
use crate::dataset::lerobot::video_path;
use crate::error::{IoContext, Result};
use crate::manifest::Layout;
use crate::sinks::mp4::Mp4Writer;
use crate::sinks::video::EncodedVideo;

/// A video file is not grown past this size (`DEFAULT_VIDEO_FILE_SIZE_IN_MB`).
pub const VIDEO_FILE_SIZE_MB: f64 = 200.0;

/// Where one camera's episode went: its file and its time span inside it (s).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Placed {
    pub chunk: usize,
    pub file: usize,
    pub from: f64,
    pub to: f64,
}

struct Series {
    key: String,
    height: usize,
    width: usize,
    open: Option<(Mp4Writer, usize, usize)>,
    next: (usize, usize),
}

/// The open video files of every camera.
pub struct VideoFiles {
    root: PathBuf,
    fps: u32,
    limit: u64,
    series: Vec<Series>,
}

impl VideoFiles {
    /// The cameras of `layout`, under `root` (`lerobot/`), at a whole-number `fps`, files cut
    /// at `file_mb` MiB.
    pub fn new(root: &Path, layout: &Layout, fps: u32, file_mb: f64) -> VideoFiles {
        VideoFiles {
            root: root.to_path_buf(),
            fps,
            limit: (file_mb * 1024.0 * 1024.0) as u64,
            series: layout
                .cameras
                .iter()
                .map(|c| Series {
                    key: image_key(&c.name),
                    height: c.height,
                    width: c.width,
                    open: None,
                    next: (0, 0),
                })
                .collect(),
        }
    }

    /// Append one episode's videos (one per camera, in layout order).
    pub fn write(&mut self, videos: &[EncodedVideo]) -> Result<Vec<Placed>> {
        let mut placed = Vec::with_capacity(videos.len());
        for (s, v) in self.series.iter_mut().zip(videos) {
            let full = s.open.as_ref().is_some_and(|(w, _, _)| {
                w.bytes() + v.bytes() >= self.limit || !w.fits(v.samples.len())
            });
            if full {
                let (w, _, _) = s.open.take().expect("open");
                w.finish()?;
            }
            if s.open.is_none() {
                let (chunk, file) = s.next;
                let path = self.root.join(video_path(&s.key, chunk, file));
                let dir = path.parent().expect("has parent");
                std::fs::create_dir_all(dir).at(dir)?;
                s.open = Some((
                    Mp4Writer::create(&path, s.height, s.width, self.fps)?,
                    chunk,
                    file,
                ));
                s.next = if file + 1 >= CHUNKS_SIZE {
                    (chunk + 1, 0)
                } else {
                    (chunk, file + 1)
                };
            }
            let (w, chunk, file) = s.open.as_mut().expect("just opened");
            let before = w.frames();
            w.append(v)?;
            let fps = self.fps as f64;
            placed.push(Placed {
                chunk: *chunk,
                file: *file,
                from: before as f64 / fps,
                to: w.frames() as f64 / fps,
            });
        }
        Ok(placed)
    }

    /// Close every open file.
    pub fn finish(self) -> Result<()> {
        for s in self.series {
            if let Some((w, _, _)) = s.open {
                w.finish()?;
            }
        }
        Ok(())
    }
}

/// (episode, first frame in the file, frames).
type Span = (i64, i64, i64);

/// Check the video files of every `video` feature of `info` against the episodes table
/// (`eps`): each episode's span is `length` frames of one file, episodes follow each other
/// without gaps, each starts on a keyframe, and each file holds exactly its episodes' frames.
/// Problems are pushed to `v`, one line each.
pub fn check(
    root: &Path,
    info: &serde_json::Value,
    eps: &[arrow_array::RecordBatch],
    v: &mut Vec<String>,
) {
    use arrow_array::{Array, Float64Array, Int64Array};
    let fps = info.get("fps").and_then(|f| f.as_f64()).unwrap_or(0.0);
    let keys: Vec<String> = info
        .get("features")
        .and_then(|f| f.as_object())
        .map(|o| {
            o.iter()
                .filter(|(_, f)| f.get("dtype").and_then(|d| d.as_str()) == Some("video"))
                .map(|(k, _)| k.clone())
                .collect()
        })
        .unwrap_or_default();
    let ep_path = root.join(crate::dataset::lerobot::EPISODES);
    let ep = ep_path.display();
    for key in keys {
        // (file) → [(episode, first frame, frames)] in table order.
        let mut files: std::collections::BTreeMap<(i64, i64), Vec<Span>> = Default::default();
        for b in eps {
            let int = |n: &str| {
                b.column_by_name(n)
                    .and_then(|c| c.as_any().downcast_ref::<Int64Array>().cloned())
            };
            let float = |n: &str| {
                b.column_by_name(n)
                    .and_then(|c| c.as_any().downcast_ref::<Float64Array>().cloned())
            };
            let col = |s: &str| format!("videos/{key}/{s}");
            let (Some(ei), Some(len), Some(chunk), Some(file), Some(from), Some(to)) = (
                int("episode_index"),
                int("length"),
                int(&col("chunk_index")),
                int(&col("file_index")),
                float(&col("from_timestamp")),
                float(&col("to_timestamp")),
            ) else {
                v.push(format!(
                    "{ep}: videos/{key}/…: columns missing or of the wrong type"
                ));
                return;
            };
            for r in 0..b.num_rows() {
                let (first, last) = (from.value(r) * fps, to.value(r) * fps);
                if (last - first - len.value(r) as f64).abs() > 1e-3
                    || (first - first.round()).abs() > 1e-3
                {
                    v.push(format!(
                        "{ep}: episode {}: videos/{key} spans {:.4}–{:.4} s, not its {} frames at {fps} fps",
                        ei.value(r),
                        from.value(r),
                        to.value(r),
                        len.value(r)
                    ));
                    continue;
                }
                files
                    .entry((chunk.value(r), file.value(r)))
                    .or_default()
                    .push((ei.value(r), first.round() as i64, len.value(r)));
            }
        }
        for ((chunk, file), episodes) in files {
            let path = root.join(video_path(&key, chunk as usize, file as usize));
            check_file(&path, fps, &episodes, v);
        }
    }
}

/// One video file against the episodes the table puts in it (in table order): every frame
/// lasts 1/fps, the episodes follow each other from frame 0 without gaps, each starts on a
/// keyframe, and the file holds exactly their frames.
fn check_file(path: &Path, fps: f64, episodes: &[Span], v: &mut Vec<String>) {
    let track = match crate::sinks::mp4::read(path) {
        Ok(t) => t,
        Err(e) => {
            v.push(e.to_string());
            return;
        }
    };
    let p = path.display();
    // Every frame must last 1/fps, or LeRobot's timestamps miss the frames.
    let ts = track.timescale as f64;
    if let Some(d) = track
        .deltas
        .iter()
        .find(|d| (**d as f64 * fps - ts).abs() > 1e-6)
    {
        v.push(format!(
            "{p}: a frame lasts {d}/{} s, not 1/{fps} s",
            track.timescale
        ));
    }
    let mut at = 0i64;
    for &(ei, first, n) in episodes {
        if first != at {
            v.push(format!(
                "{p}: episode {ei} starts at frame {first}, expected {at}"
            ));
        }
        if !track
            .video
            .sync
            .get(first as usize)
            .copied()
            .unwrap_or(false)
        {
            v.push(format!("{p}: episode {ei} does not start on a keyframe"));
        }
        at = first + n;
    }
    if at != track.video.samples.len() as i64 {
        v.push(format!(
            "{p}: holds {} frames, its episodes {at}",
            track.video.samples.len()
        ));
    }
}
