//! The file names inside `lerobot/` (LeRobot v3.0, `reference/formats.md` §3): the one place
//! the writer (`sinks::lerobot`), `validate` and the shard merge take them from.

/// `meta/info.json`.
pub const INFO: &str = "meta/info.json";
/// `meta/tasks.parquet`.
pub const TASKS: &str = "meta/tasks.parquet";
/// `meta/stats.json`.
pub const STATS: &str = "meta/stats.json";
/// `meta/episodes/chunk-000/file-000.parquet`: momo-data writes one episodes file.
pub const EPISODES: &str = "meta/episodes/chunk-000/file-000.parquet";
/// `meta/` of the episodes' own chunk / file columns (`meta/episodes/chunk_index`, …).
pub const EPISODES_PREFIX: &str = "meta/episodes";
/// `info.json`'s `data_path` template.
pub const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
/// The directory of the data files.
pub const DATA_DIR: &str = "data";

/// `data/chunk-CCC/file-FFF.parquet`, relative to `lerobot/`.
pub fn data_path(chunk: usize, file: usize) -> String {
    format!("{DATA_DIR}/chunk-{chunk:03}/file-{file:03}.parquet")
}

/// `info.json`'s `video_path` template.
pub const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
/// The directory of the video files.
pub const VIDEO_DIR: &str = "videos";

/// `videos/<key>/chunk-CCC/file-FFF.mp4`, relative to `lerobot/`.
pub fn video_path(key: &str, chunk: usize, file: usize) -> String {
    format!("{VIDEO_DIR}/{key}/chunk-{chunk:03}/file-{file:03}.mp4")
}
