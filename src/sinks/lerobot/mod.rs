//! Writer of the LeRobot v3.0 dataset layout (`reference/formats.md` §3): `meta/info.json`,
//! `meta/tasks.parquet`, `meta/episodes/…parquet`, `meta/stats.json` and the per-frame
//! `data/chunk-XXX/file-YYY.parquet`, cameras embedded as PNG (`image` features) or encoded as
//! H.264 MP4 under `videos/` (`video` features, [`videos`]).

pub mod check;
mod doc;
mod part;
pub mod videos;

pub use doc::Doc;
pub use part::{PartReader, part_files};

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{
    BinaryBuilder, Float64Builder, Int64Builder, ListBuilder, StringBuilder,
};
use arrow_array::{
    Array, ArrayRef, FixedSizeListArray, Float32Array, Float64Array, Int64Array, RecordBatch,
    StringArray, StructArray,
};
use arrow_buffer::NullBuffer;
use arrow_schema::{DataType, Field, Fields, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::file::properties::WriterProperties;
use rayon::prelude::*;
use serde_json::{Value, json};

use super::stats::{self, FeatureStats};
use crate::episode::{Episode, Matrix};
use crate::error::{Error, IoContext, Result};
use crate::imaging;
use crate::manifest::Layout;
use crate::sinks::video::{self, EncodedVideo};
use videos::{Placed, VideoFiles};

/// How a LeRobot dataset stores camera frames (`ingest --lerobot-images`).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    clap::ValueEnum,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Images {
    /// Lossless PNG in the data files (`image` features): frames bit-equal to the Robomimic
    /// file's, decodable without FFmpeg.
    #[default]
    Png,
    /// H.264 MP4 files under `videos/` (`video` features), as LeRobot records by default.
    Video,
}

/// LeRobot's `CODEBASE_VERSION`.
pub const CODEBASE_VERSION: &str = "v3.0";
/// Files per chunk directory (`DEFAULT_CHUNK_SIZE`).
pub const CHUNKS_SIZE: usize = 1000;
/// A data file is closed once it reaches this size (`DEFAULT_DATA_FILE_SIZE_IN_MB`).
pub const DATA_FILE_SIZE_MB: usize = 100;

/// A `videos/<key>/…_timestamp` column: its name and what it takes from a placement.
type TimeColumn = (&'static str, fn(Placed) -> f64);

/// How the cameras of a LeRobot dataset are stored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraStorage {
    pub images: Images,
    /// Video files are cut at this size (MiB).
    pub video_file_mb: f64,
}

/// The child field of every list column, as Hugging Face `datasets` (LeRobot's writer) names it.
const LIST_ITEM: &str = "element";

use crate::dataset::lerobot as files;
use crate::dataset::lerobot::{DATA_PATH, data_path};

/// The per-frame vector features and the episode stream each comes from.
fn vector_features(layout: &Layout) -> Vec<&'static str> {
    let mut v = vec!["observation.state", "action"];
    if layout.has_qvel {
        v.push("observation.velocity");
    }
    if layout.has_effort {
        v.push("observation.effort");
    }
    v
}

fn stream<'a>(ep: &'a Episode, feature: &str) -> &'a Matrix {
    match feature {
        "observation.state" => &ep.qpos,
        "action" => &ep.action,
        "observation.velocity" => ep.qvel.as_ref().expect("layout checked"),
        "observation.effort" => ep.effort.as_ref().expect("layout checked"),
        _ => unreachable!("unknown vector feature {feature}"),
    }
}

pub(crate) fn image_key(cam: &str) -> String {
    format!("observation.images.{cam}")
}

fn image_struct_fields() -> Fields {
    Fields::from(vec![
        Field::new("bytes", DataType::Binary, true),
        Field::new("path", DataType::Utf8, true),
    ])
}

/// How a feature is stored.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// A float32 joint vector (`observation.state`, `action`, …).
    Vector,
    /// Camera `i` of the layout: a PNG struct column, or a video in `videos/` (no column).
    Camera(usize),
    /// A float32 scalar (`observation.mode_scaler`, `timestamp`).
    Float,
    /// An int64 index column.
    Int,
}

/// Every feature of the dataset, in `info.json` order: the data columns' order, with video
/// cameras in their place although the data files do not hold them. The one list that
/// `info.json`, the data schema and the statistics all follow.
fn features(layout: &Layout) -> Vec<(String, Kind)> {
    let mut f: Vec<(String, Kind)> = vector_features(layout)
        .into_iter()
        .map(|k| (k.to_string(), Kind::Vector))
        .collect();
    f.extend(
        layout
            .cameras
            .iter()
            .enumerate()
            .map(|(i, c)| (image_key(&c.name), Kind::Camera(i))),
    );
    f.push(("observation.mode_scaler".into(), Kind::Float));
    f.push(("timestamp".into(), Kind::Float));
    for k in ["frame_index", "episode_index", "index", "task_index"] {
        f.push((k.into(), Kind::Int));
    }
    f
}

/// The feature names, in [`features`] order.
fn feature_keys(layout: &Layout) -> Vec<String> {
    features(layout).into_iter().map(|(k, _)| k).collect()
}

/// The Arrow schema of the data files (video cameras live in `videos/`, not here).
pub fn data_schema(layout: &Layout, images: Images) -> SchemaRef {
    let dof = layout.joint_names.len() as i32;
    let fields: Vec<Field> = features(layout)
        .into_iter()
        .filter_map(|(name, kind)| {
            let t = match kind {
                Kind::Vector => DataType::FixedSizeList(
                    Arc::new(Field::new(LIST_ITEM, DataType::Float32, true)),
                    dof,
                ),
                Kind::Camera(_) if images == Images::Png => DataType::Struct(image_struct_fields()),
                Kind::Camera(_) => return None,
                Kind::Float => DataType::Float32,
                Kind::Int => DataType::Int64,
            };
            Some(Field::new(name, t, true))
        })
        .collect();
    let hf = hf_features(&fields);
    Arc::new(Schema::new_with_metadata(
        fields,
        std::collections::HashMap::from([("huggingface".to_string(), hf)]),
    ))
}

/// The `huggingface` schema metadata LeRobot's writer (Hugging Face `datasets`) stores in every
/// data file: the features as `datasets` types, so `load_dataset("parquet")` shows images as
/// `Image` features rather than `{bytes, path}` structs.
fn hf_features(fields: &[Field]) -> String {
    let value = |t: &DataType| match t {
        DataType::Float32 => "float32",
        DataType::Int64 => "int64",
        _ => unreachable!("data columns are float32 or int64"),
    };
    let scalar = |t: &DataType| {
        Doc::obj(vec![
            ("dtype", json!(value(t)).into()),
            ("_type", json!("Value").into()),
        ])
    };
    let features = fields
        .iter()
        .map(|f| {
            let v = match f.data_type() {
                DataType::FixedSizeList(item, n) => Doc::obj(vec![
                    ("feature", scalar(item.data_type())),
                    ("length", json!(n).into()),
                    ("_type", json!("List").into()),
                ]),
                DataType::Struct(_) => Doc::obj(vec![("_type", json!("Image").into())]),
                t => scalar(t),
            };
            (f.name().clone(), v)
        })
        .collect();
    Doc::obj(vec![(
        "info",
        Doc::obj(vec![("features", Doc::Obj(features))]),
    )])
    .render(None)
}

/// Whether `feature` is one of LeRobot's int64 columns. Their statistics are doubles, min and
/// max included, as lerobot 0.6 writes them (its stats promote integers to float64 first;
/// 0.4.4 kept the extremes int64, and reads either).
fn is_int(feature: &str) -> bool {
    matches!(
        feature,
        "frame_index" | "episode_index" | "index" | "task_index"
    )
}

/// The `features` object of `info.json`, in data-column order (each `dtype`, `shape`, `names`,
/// as LeRobot's own features are written; a video's `info` as LeRobot reads it off the file).
pub fn info_features(layout: &Layout, images: Images) -> Doc {
    let feature = |dtype: &str, shape: Value, names: Value| {
        Doc::obj(vec![
            ("dtype", json!(dtype).into()),
            ("shape", shape.into()),
            ("names", names.into()),
        ])
    };
    let m = features(layout)
        .into_iter()
        .map(|(name, kind)| {
            let f = match kind {
                Kind::Vector => feature(
                    "float32",
                    json!([layout.joint_names.len()]),
                    json!(layout.joint_names),
                ),
                Kind::Camera(i) => camera_feature(layout, &layout.cameras[i], images),
                Kind::Float => feature("float32", json!([1]), Value::Null),
                Kind::Int => feature("int64", json!([1]), Value::Null),
            };
            (name, f)
        })
        .collect();
    Doc::Obj(m)
}

/// A camera's `info.json` feature: an image, or a video with the `info` LeRobot reads off
/// the file.
fn camera_feature(layout: &Layout, c: &crate::manifest::CameraEntry, images: Images) -> Doc {
    let mut entries = vec![
        (
            "dtype".to_string(),
            json!(match images {
                Images::Png => "image",
                Images::Video => "video",
            })
            .into(),
        ),
        ("shape".into(), json!([c.height, c.width, 3]).into()),
        (
            "names".into(),
            json!(["height", "width", "channels"]).into(),
        ),
    ];
    if images == Images::Video {
        let info = Doc::obj(vec![
            ("video.height", json!(c.height).into()),
            ("video.width", json!(c.width).into()),
            ("video.codec", json!(video::CODEC).into()),
            ("video.pix_fmt", json!(video::PIX_FMT).into()),
            ("video.is_depth_map", json!(false).into()),
            ("video.fps", json!(layout.fps.round() as i64).into()),
            ("video.channels", json!(3).into()),
            ("has_audio", json!(false).into()),
        ]);
        entries.push(("info".into(), info));
    }
    Doc::Obj(entries)
}

/// One episode turned into data-file columns (all but `index`), videos and statistics. This is
/// the CPU-heavy part (PNG or H.264 encoding), done in parallel before the sequential write.
pub struct PreparedEpisode {
    pub episode_index: usize,
    pub task: String,
    pub length: usize,
    columns: Vec<ArrayRef>,
    /// One per camera when cameras are stored as video.
    videos: Vec<EncodedVideo>,
    stats: Vec<(String, FeatureStats)>,
}

fn fixed_list(m: &Matrix) -> ArrayRef {
    let values = Arc::new(Float32Array::from(m.data.clone()));
    Arc::new(FixedSizeListArray::new(
        Arc::new(Field::new(LIST_ITEM, DataType::Float32, true)),
        m.cols as i32,
        values,
        None,
    ))
}

fn column_stats(values: impl Iterator<Item = f64>, n: usize) -> FeatureStats {
    let data: Vec<f32> = values.map(|v| v as f32).collect();
    stats::matrix_stats(&Matrix::new(n, 1, data))
}

impl PreparedEpisode {
    /// An episode as a part wrote it: its data-file columns (all but `index`, as
    /// [`data_schema`] orders them), its videos and the statistics [`prepare`] computed.
    pub fn restore(
        row: PartEpisode,
        columns: Vec<ArrayRef>,
        videos: Vec<EncodedVideo>,
    ) -> PreparedEpisode {
        PreparedEpisode {
            episode_index: row.episode_index,
            task: row.task,
            length: row.length,
            columns,
            videos,
            stats: row.stats,
        }
    }
}

/// One episode of a shard's part, as `partial.json` lists it: where its rows are and its
/// per-episode statistics (all but `index`'s, which the merge recomputes).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartEpisode {
    pub episode_index: usize,
    pub task: String,
    pub length: usize,
    /// Global frame index of its first row.
    pub from: u64,
    pub stats: Vec<(String, FeatureStats)>,
    /// The part's data file holding its rows (`data/chunk-CCC/file-FFF.parquet` of the part).
    pub chunk: usize,
    pub file: usize,
    /// Where each camera's video of it is in the part's video files (video storage only).
    pub videos: Vec<Placed>,
}

/// Prepare `ep` as LeRobot episode `episode_index` with task index `task_index`.
pub fn prepare(
    layout: &Layout,
    images: Images,
    ep: &Episode,
    episode_index: usize,
    task_index: usize,
) -> Result<PreparedEpisode> {
    let n = ep.len();
    let mut columns: Vec<ArrayRef> = Vec::new();
    let mut st = Vec::new();
    for f in vector_features(layout) {
        let m = stream(ep, f);
        columns.push(fixed_list(m));
        st.push((f.to_string(), stats::matrix_stats(m)));
    }
    let videos = match images {
        Images::Png => Vec::new(),
        Images::Video => ep
            .cameras
            .par_iter()
            .map(|cam| {
                video::encode(cam, n, layout.fps)
                    .map_err(|why| Error::input(&ep.source, format!("camera {}", cam.name), why))
            })
            .collect::<Result<Vec<_>>>()?,
    };
    for cam in &ep.cameras {
        st.push((image_key(&cam.name), stats::image_stats(cam, n)));
    }
    for cam in ep.cameras.iter().filter(|_| images == Images::Png) {
        // A frame equal to the one before (a 30 Hz camera on a 50 Hz grid repeats two in five)
        // reuses its encoding: the same bytes, without deflating them again.
        let pngs: Vec<Option<Vec<u8>>> = (0..n)
            .into_par_iter()
            .map(|t| {
                (t == 0 || cam.frame(t) != cam.frame(t - 1))
                    .then(|| imaging::encode_png(cam.frame(t), cam.height, cam.width))
            })
            .collect();
        let mut last: &[u8] = &[];
        let cells: Vec<&[u8]> = pngs
            .iter()
            .map(|p| {
                if let Some(p) = p {
                    last = p;
                }
                last
            })
            .collect();
        let mut bytes = BinaryBuilder::with_capacity(n, cells.iter().map(|c| c.len()).sum());
        for c in cells {
            bytes.append_value(c);
        }
        let paths = StringArray::new_null(n);
        columns.push(Arc::new(StructArray::new(
            image_struct_fields(),
            vec![Arc::new(bytes.finish()) as ArrayRef, Arc::new(paths)],
            None::<NullBuffer>,
        )));
    }
    let s = ep.annotation.mode_scaler as f32;
    columns.push(Arc::new(Float32Array::from(vec![s; n])));
    st.push((
        "observation.mode_scaler".into(),
        column_stats(std::iter::repeat_n(s as f64, n), n),
    ));
    let ts: Vec<f32> = (0..n).map(|t| (t as f64 / layout.fps) as f32).collect();
    st.push((
        "timestamp".into(),
        column_stats(ts.iter().map(|v| *v as f64), n),
    ));
    columns.push(Arc::new(Float32Array::from(ts)));
    columns.push(Arc::new(Int64Array::from_iter_values(0..n as i64)));
    st.push((
        "frame_index".into(),
        column_stats((0..n).map(|v| v as f64), n),
    ));
    columns.push(Arc::new(Int64Array::from(vec![episode_index as i64; n])));
    st.push((
        "episode_index".into(),
        column_stats(std::iter::repeat_n(episode_index as f64, n), n),
    ));
    columns.push(Arc::new(Int64Array::from(vec![task_index as i64; n])));
    st.push((
        "task_index".into(),
        column_stats(std::iter::repeat_n(task_index as f64, n), n),
    ));
    Ok(PreparedEpisode {
        episode_index,
        task: ep.annotation.task.clone(),
        length: n,
        columns,
        videos,
        stats: st,
    })
}

struct OpenData {
    writer: ArrowWriter<File>,
    path: PathBuf,
    chunk: usize,
    file: usize,
}

struct EpisodeRow {
    episode_index: usize,
    task: String,
    length: usize,
    chunk: usize,
    file: usize,
    from: u64,
    to: u64,
    /// One per camera when cameras are stored as video.
    videos: Vec<Placed>,
    stats: Vec<(String, FeatureStats)>,
}

/// Writes a LeRobot dataset episode by episode.
pub struct LeRobotWriter {
    root: PathBuf,
    layout: Layout,
    robot_type: String,
    tasks: Vec<String>,
    images: Images,
    video_file_mb: f64,
    schema: SchemaRef,
    data: Option<OpenData>,
    videos: Option<VideoFiles>,
    next: (usize, usize),
    index: u64,
    rows: Vec<EpisodeRow>,
}

fn props() -> WriterProperties {
    crate::dataset::parquet::parquet_properties(None)
}

fn pq_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::input(path, "parquet", format!("writing failed: {e}"))
}

fn write_table(path: &Path, batch: &RecordBatch) -> Result<()> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).at(parent)?;
    }
    let f = File::create(path).at(path)?;
    let mut w =
        ArrowWriter::try_new(f, batch.schema(), Some(props())).map_err(|e| pq_err(path, e))?;
    w.write(batch).map_err(|e| pq_err(path, e))?;
    w.close().map_err(|e| pq_err(path, e))?;
    Ok(())
}

impl LeRobotWriter {
    /// Start a dataset under `root` (the `lerobot/` directory). `tasks` is the sorted task list;
    /// a task's index is its position.
    pub fn create(
        root: &Path,
        layout: Layout,
        robot_type: &str,
        tasks: Vec<String>,
        storage: CameraStorage,
    ) -> Result<Self> {
        let images = storage.images;
        std::fs::create_dir_all(root.join(files::INFO).parent().expect("meta/")).at(root)?;
        let schema = data_schema(&layout, images);
        let videos = (images == Images::Video).then(|| {
            VideoFiles::new(
                root,
                &layout,
                layout.fps.round() as u32,
                storage.video_file_mb,
            )
        });
        Ok(LeRobotWriter {
            root: root.to_path_buf(),
            layout,
            robot_type: robot_type.into(),
            tasks,
            images,
            video_file_mb: storage.video_file_mb,
            schema,
            data: None,
            videos,
            next: (0, 0),
            index: 0,
            rows: Vec::new(),
        })
    }

    /// Number the first frame written `index` (a part's first global frame).
    pub fn start_at(&mut self, index: u64) {
        self.index = index;
    }

    /// Close the data file of a shard's part and return its episodes (no metadata is
    /// written: the merge writes it for the whole dataset).
    pub fn finish_part(mut self) -> Result<Vec<PartEpisode>> {
        self.close_data()?;
        if let Some(v) = self.videos.take() {
            v.finish()?;
        }
        Ok(self
            .rows
            .into_iter()
            .map(|r| PartEpisode {
                episode_index: r.episode_index,
                task: r.task,
                length: r.length,
                from: r.from,
                stats: r.stats.into_iter().filter(|(k, _)| k != "index").collect(),
                chunk: r.chunk,
                file: r.file,
                videos: r.videos,
            })
            .collect())
    }

    fn open_data(&mut self) -> Result<&mut OpenData> {
        if self.data.is_none() {
            let (chunk, file) = self.next;
            let path = self.root.join(data_path(chunk, file));
            std::fs::create_dir_all(path.parent().expect("has parent")).at(&path)?;
            let f = File::create(&path).at(&path)?;
            let writer = ArrowWriter::try_new(f, self.schema.clone(), Some(props()))
                .map_err(|e| pq_err(&path, e))?;
            self.next = if file + 1 >= CHUNKS_SIZE {
                (chunk + 1, 0)
            } else {
                (chunk, file + 1)
            };
            self.data = Some(OpenData {
                writer,
                path,
                chunk,
                file,
            });
        }
        Ok(self.data.as_mut().expect("just opened"))
    }

    fn close_data(&mut self) -> Result<()> {
        if let Some(d) = self.data.take() {
            d.writer.close().map_err(|e| pq_err(&d.path, e))?;
        }
        Ok(())
    }

    /// List an episode of a shard's part whose files were moved into this dataset
    /// (`merge --adopt`): its rows are in data file `data` (chunk, file) and its videos at
    /// `videos`, both in this dataset's numbering. Only the metadata is written, by
    /// [`finish`](Self::finish), which reads the moved data files for the exact quantiles.
    pub fn adopt_episode(&mut self, row: PartEpisode, data: (usize, usize), videos: Vec<Placed>) {
        let (from, to) = (row.from, row.from + row.length as u64);
        let mut stats = row.stats;
        stats.push((
            "index".into(),
            column_stats((from..to).map(|v| v as f64), row.length),
        ));
        self.rows.push(EpisodeRow {
            episode_index: row.episode_index,
            task: row.task,
            length: row.length,
            chunk: data.0,
            file: data.1,
            from,
            to,
            videos,
            stats,
        });
        self.index = to;
    }

    /// Append a prepared episode (one row group) to the current data file.
    pub fn write_episode(&mut self, ep: PreparedEpisode) -> Result<()> {
        let from = self.index;
        let to = from + ep.length as u64;
        let mut columns = ep.columns;
        let at = self.schema.index_of("index").expect("schema has index");
        columns.insert(
            at,
            Arc::new(Int64Array::from_iter_values(from as i64..to as i64)),
        );
        let mut st = ep.stats;
        st.push((
            "index".into(),
            column_stats((from..to).map(|v| v as f64), ep.length),
        ));
        let schema = self.schema.clone();
        let d = self.open_data()?;
        let batch = RecordBatch::try_new(schema, columns).map_err(|e| pq_err(&d.path, e))?;
        d.writer.write(&batch).map_err(|e| pq_err(&d.path, e))?;
        d.writer.flush().map_err(|e| pq_err(&d.path, e))?;
        let (chunk, file) = (d.chunk, d.file);
        let full = d.writer.bytes_written() >= DATA_FILE_SIZE_MB * 1024 * 1024;
        let videos = match self.videos.as_mut() {
            Some(v) => v.write(&ep.videos)?,
            None => Vec::new(),
        };
        self.rows.push(EpisodeRow {
            episode_index: ep.episode_index,
            task: ep.task,
            length: ep.length,
            chunk,
            file,
            from,
            to,
            videos,
            stats: st,
        });
        self.index = to;
        if full {
            self.close_data()?;
        }
        Ok(())
    }

    /// Close the data file and write the metadata files.
    pub fn finish(mut self) -> Result<()> {
        self.close_data()?;
        if let Some(v) = self.videos.take() {
            v.finish()?;
        }
        self.write_tasks(&self.root.join(files::TASKS))?;
        self.write_episodes(&self.root.join(files::EPISODES))?;

        // Dataset statistics: aggregate the per-episode ones, feature by feature, in
        // info.json order (as LeRobot lists them).
        // Features in parallel (each exact quantile scans its column of every data file), in
        // order all the same.
        let (files, rows) = (self.data_files(), &self.rows);
        let stats_json: Vec<(String, Doc)> = feature_keys(&self.layout)
            .par_iter()
            .map(|k| {
                let parts: Vec<FeatureStats> = rows
                    .iter()
                    .filter_map(|r| r.stats.iter().find(|(n, _)| n == k).map(|(_, s)| s.clone()))
                    .collect();
                let Some(mut agg) = stats::aggregate(&parts) else {
                    return Ok(None);
                };
                if !agg.image && agg.count > 0 {
                    agg.quantiles = exact_quantiles(&files, k, agg.mean.len(), agg.count)?;
                }
                let entries = agg.entries();
                let doc = Doc::obj(entries.into_iter().map(|(n, v)| (n, v.into())).collect());
                Ok(Some((k.clone(), doc)))
            })
            // Results in feature order first, so the error reported is the first feature's.
            .collect::<Vec<Result<_>>>()
            .into_iter()
            .collect::<Result<Vec<_>>>()?
            .into_iter()
            .flatten()
            .collect();
        let p = self.root.join(files::STATS);
        std::fs::write(&p, Doc::Obj(stats_json).render(Some(4))).at(&p)?;

        let total_frames: usize = self.rows.iter().map(|r| r.length).sum();
        let n = self.rows.len();
        // The keys in the order lerobot 0.6 writes them (its `DatasetInfo` fields; 0.4.4 had
        // robot_type second and features last, and reads either).
        let info = Doc::obj(vec![
            ("codebase_version", json!(CODEBASE_VERSION).into()),
            ("fps", json!(self.layout.fps.round() as i64).into()),
            ("features", info_features(&self.layout, self.images)),
            ("total_episodes", json!(n).into()),
            ("total_frames", json!(total_frames).into()),
            ("total_tasks", json!(self.tasks.len()).into()),
            ("chunks_size", json!(CHUNKS_SIZE).into()),
            ("data_files_size_in_mb", json!(DATA_FILE_SIZE_MB).into()),
            (
                "video_files_size_in_mb",
                // LeRobot writes a whole number; a fraction only when asked for one.
                if self.video_file_mb.fract() == 0.0 {
                    json!(self.video_file_mb as i64)
                } else {
                    json!(self.video_file_mb)
                }
                .into(),
            ),
            ("data_path", json!(DATA_PATH).into()),
            (
                "video_path",
                match self.images {
                    Images::Png => Value::Null,
                    Images::Video => json!(files::VIDEO_PATH),
                }
                .into(),
            ),
            ("robot_type", json!(self.robot_type).into()),
            // LeRobot splits are episode ranges; momo's validation episodes are spread over
            // the dataset (stratified), so the split lives in momo.json and robomimic's masks.
            ("splits", json!({"train": format!("0:{n}")}).into()),
        ]);
        let p = self.root.join(files::INFO);
        std::fs::write(&p, info.render(Some(4))).at(&p)?;
        Ok(())
    }

    /// The data files written, in order.
    fn data_files(&self) -> Vec<PathBuf> {
        let mut files: Vec<PathBuf> = Vec::new();
        for r in &self.rows {
            let p = self.root.join(data_path(r.chunk, r.file));
            if files.last() != Some(&p) {
                files.push(p);
            }
        }
        files
    }

    fn write_tasks(&self, path: &Path) -> Result<()> {
        // A pandas DataFrame indexed by `task`, as LeRobot's `write_tasks` saves it: the index is
        // restored from the "pandas" schema metadata.
        let pandas = json!({
            "index_columns": ["task"],
            "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
            "columns": [
                {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
                {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
            ],
            "creator": {"library": "momo-data", "version": env!("CARGO_PKG_VERSION")},
            "pandas_version": "2.2.0"
        });
        let schema = Schema::new_with_metadata(
            vec![
                Field::new("task_index", DataType::Int64, true),
                Field::new("task", DataType::Utf8, true),
            ],
            std::collections::HashMap::from([("pandas".to_string(), pandas.to_string())]),
        );
        let batch = RecordBatch::try_new(
            Arc::new(schema),
            vec![
                Arc::new(Int64Array::from_iter_values(0..self.tasks.len() as i64)),
                Arc::new(StringArray::from(self.tasks.clone())),
            ],
        )
        .map_err(|e| pq_err(path, e))?;
        write_table(path, &batch)
    }

    fn write_episodes(&self, path: &Path) -> Result<()> {
        let item = |t: DataType| Arc::new(Field::new(LIST_ITEM, t, true));
        let int = |f: &dyn Fn(&EpisodeRow) -> i64| -> ArrayRef {
            Arc::new(Int64Array::from_iter_values(self.rows.iter().map(f)))
        };
        let mut fields = vec![Field::new("episode_index", DataType::Int64, true)];
        let mut cols: Vec<ArrayRef> = vec![int(&|r| r.episode_index as i64)];
        let mut tasks = ListBuilder::new(StringBuilder::new()).with_field(item(DataType::Utf8));
        for r in &self.rows {
            tasks.values().append_value(&r.task);
            tasks.append(true);
        }
        let tasks = tasks.finish();
        fields.push(Field::new("tasks", tasks.data_type().clone(), true));
        cols.push(Arc::new(tasks));
        type IntColumn<'a> = (&'a str, &'a dyn Fn(&EpisodeRow) -> i64);
        let ints: [IntColumn; 5] = [
            ("length", &|r| r.length as i64),
            ("data/chunk_index", &|r| r.chunk as i64),
            ("data/file_index", &|r| r.file as i64),
            ("dataset_from_index", &|r| r.from as i64),
            ("dataset_to_index", &|r| r.to as i64),
        ];
        for (name, f) in ints {
            fields.push(Field::new(name, DataType::Int64, true));
            cols.push(int(f));
        }
        // Where each camera's video of the episode is, as LeRobot's writer lists it.
        if self.images == Images::Video {
            self.video_columns(&mut fields, &mut cols);
        }
        self.stats_columns(&mut fields, &mut cols);
        for name in ["chunk_index", "file_index"].map(|c| format!("{}/{c}", files::EPISODES_PREFIX))
        {
            fields.push(Field::new(&name, DataType::Int64, true));
            cols.push(int(&|_| 0));
        }
        let batch = RecordBatch::try_new(Arc::new(Schema::new(fields)), cols)
            .map_err(|e| pq_err(path, e))?;
        write_table(path, &batch)
    }

    /// Each camera's video columns: the file (`chunk_index`, `file_index`) and the span
    /// (`from_timestamp`, `to_timestamp`) of every episode.
    fn video_columns(&self, fields: &mut Vec<Field>, cols: &mut Vec<ArrayRef>) {
        let int = |f: &dyn Fn(&EpisodeRow) -> i64| -> ArrayRef {
            Arc::new(Int64Array::from_iter_values(self.rows.iter().map(f)))
        };
        for (ci, cam) in self.layout.cameras.iter().enumerate() {
            let key = image_key(&cam.name);
            let place = |r: &EpisodeRow| r.videos[ci];
            for (name, col) in [
                ("chunk_index", int(&|r| place(r).chunk as i64)),
                ("file_index", int(&|r| place(r).file as i64)),
            ] {
                fields.push(Field::new(
                    format!("videos/{key}/{name}"),
                    DataType::Int64,
                    true,
                ));
                cols.push(col);
            }
            let times: [TimeColumn; 2] =
                [("from_timestamp", |p| p.from), ("to_timestamp", |p| p.to)];
            for (name, f) in times {
                fields.push(Field::new(
                    format!("videos/{key}/{name}"),
                    DataType::Float64,
                    true,
                ));
                cols.push(Arc::new(Float64Array::from_iter_values(
                    self.rows.iter().map(|r| f(place(r))),
                )));
            }
        }
    }

    /// Flattened per-episode statistics of every feature, in info.json order, as LeRobot's
    /// writer flattens them: `stats/<feature>/<stat>`, images as (C, 1, 1).
    fn stats_columns(&self, fields: &mut Vec<Field>, cols: &mut Vec<ArrayRef>) {
        let item = |t: DataType| Arc::new(Field::new(LIST_ITEM, t, true));
        for feature in &feature_keys(&self.layout) {
            let per_row: Vec<&FeatureStats> = self
                .rows
                .iter()
                .filter_map(|r| r.stats.iter().find(|(n, _)| n == feature).map(|(_, s)| s))
                .collect();
            if per_row.len() != self.rows.len() || per_row.is_empty() {
                continue;
            }
            let image = per_row[0].image;
            type Get = Box<dyn Fn(&FeatureStats) -> Vec<f64>>;
            let mut stat_cols: Vec<(String, Get)> = vec![
                ("min".into(), Box::new(|s| s.min.clone())),
                ("max".into(), Box::new(|s| s.max.clone())),
                ("mean".into(), Box::new(|s| s.mean.clone())),
                ("std".into(), Box::new(|s| s.std.clone())),
            ];
            let mut quantile_cols: Vec<(String, Get)> = Vec::new();
            for (qi, (_, qn)) in stats::QUANTILES.iter().enumerate() {
                quantile_cols.push((qn.to_string(), Box::new(move |s| s.quantiles[qi].clone())));
            }
            let mut push = |name: String, a: ArrayRef| {
                fields.push(Field::new(
                    format!("stats/{feature}/{name}"),
                    a.data_type().clone(),
                    true,
                ));
                cols.push(a);
            };
            for (sname, get) in stat_cols.drain(..) {
                push(sname, self.stat_column(&per_row, &get, image));
            }
            let mut b = ListBuilder::new(Int64Builder::new()).with_field(item(DataType::Int64));
            for s in &per_row {
                b.values().append_value(s.count as i64);
                b.append(true);
            }
            push("count".into(), Arc::new(b.finish()));
            for (sname, get) in quantile_cols {
                push(sname, self.stat_column(&per_row, &get, image));
            }
        }
    }

    /// One per-episode statistic as a list column: `list<double>` (the int64 features' too,
    /// as lerobot 0.6 writes them), `list<list<list<double>>>` (C, 1, 1) for images.
    fn stat_column(
        &self,
        per_row: &[&FeatureStats],
        get: &dyn Fn(&FeatureStats) -> Vec<f64>,
        image: bool,
    ) -> ArrayRef {
        let item = |t: DataType| Arc::new(Field::new(LIST_ITEM, t, true));
        if image {
            let inner =
                || ListBuilder::new(Float64Builder::new()).with_field(item(DataType::Float64));
            let middle_field = item(DataType::List(item(DataType::Float64)));
            let outer_field = item(DataType::List(middle_field.clone()));
            let mut b = ListBuilder::new(ListBuilder::new(inner()).with_field(middle_field))
                .with_field(outer_field);
            for s in per_row {
                for v in get(s) {
                    let c = b.values();
                    c.values().values().append_value(v);
                    c.values().append(true);
                    c.append(true);
                }
                b.append(true);
            }
            return Arc::new(b.finish());
        }
        let mut b = ListBuilder::new(Float64Builder::new()).with_field(item(DataType::Float64));
        for s in per_row {
            b.values().append_slice(&get(s));
            b.append(true);
        }
        Arc::new(b.finish())
    }
}

fn read_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::input(path, "parquet", format!("reading failed: {e}"))
}

/// Feed every value of column `name` of the data `files` to `sink` as `(dim, key)`.
fn scan_column(files: &[PathBuf], name: &str, sink: &mut dyn FnMut(usize, u64)) -> Result<()> {
    use super::quantiles::{key_f32, key_f64};
    use parquet::arrow::ProjectionMask;
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    for path in files.iter().map(PathBuf::as_path) {
        let f = File::open(path).at(path)?;
        let b = ParquetRecordBatchReaderBuilder::try_new(f).map_err(|e| read_err(path, e))?;
        let at = b.schema().index_of(name).map_err(|e| read_err(path, e))?;
        let mask = ProjectionMask::roots(b.parquet_schema(), [at]);
        let reader = b
            .with_projection(mask)
            .with_batch_size(8192)
            .build()
            .map_err(|e| read_err(path, e))?;
        for batch in reader {
            let batch = batch.map_err(|e| read_err(path, e))?;
            let col = batch.column(0);
            if let Some(l) = col.as_any().downcast_ref::<FixedSizeListArray>() {
                let w = l.value_length() as usize;
                let v = l
                    .values()
                    .as_any()
                    .downcast_ref::<Float32Array>()
                    .ok_or_else(|| Error::input(path, name, "not a float32 list"))?;
                let base = l.offset() * w;
                for (i, x) in v.values()[base..base + l.len() * w].iter().enumerate() {
                    sink(i % w, key_f32(*x));
                }
            } else if let Some(v) = col.as_any().downcast_ref::<Float32Array>() {
                v.values().iter().for_each(|x| sink(0, key_f32(*x)));
            } else if let Some(v) = col.as_any().downcast_ref::<Int64Array>() {
                v.values().iter().for_each(|x| sink(0, key_f64(*x as f64)));
            } else {
                return Err(Error::input(path, name, "unexpected column type"));
            }
        }
    }
    Ok(())
}

/// The exact numpy-linear quantiles of `feature` over every frame of the dataset, read back
/// from the data files (a few passes over one column; memory independent of the frames).
fn exact_quantiles(files: &[PathBuf], feature: &str, dims: usize, n: u64) -> Result<Vec<Vec<f64>>> {
    use super::quantiles::{lerp, linear_ranks, select_keys, value_f32, value_f64};
    let float32 = !is_int(feature);
    let ranks: Vec<u64> = stats::QUANTILES
        .iter()
        .flat_map(|(q, _)| {
            let (lo, hi, _) = linear_ranks(*q, n);
            [lo, hi]
        })
        .collect();
    let keys = select_keys(dims, &ranks, if float32 { 32 } else { 64 }, |sink| {
        scan_column(files, feature, sink)
    })?;
    let value = |k: u64| {
        if float32 {
            value_f32(k) as f64
        } else {
            value_f64(k)
        }
    };
    Ok(stats::QUANTILES
        .iter()
        .enumerate()
        .map(|(i, (q, _))| {
            let (_, _, w) = linear_ranks(*q, n);
            (0..dims)
                .map(|d| {
                    let (lo, hi) = (value(keys[d][2 * i]), value(keys[d][2 * i + 1]));
                    lerp(lo, hi, w)
                })
                .collect()
        })
        .collect())
}
