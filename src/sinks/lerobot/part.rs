//! Reading a shard's part back for the merge: its data files episode by episode, in order, as
//! the columns `LeRobotWriter::write_episode` takes.

use std::collections::VecDeque;
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::{Array, Int64Array, RecordBatch};
use arrow_schema::SchemaRef;

use super::{Images, PartEpisode, PreparedEpisode, data_schema, image_key, read_err};
use crate::dataset::lerobot as files;
use crate::error::{Error, IoContext, Result};
use crate::manifest::Layout;
use crate::sinks::mp4;
use crate::sinks::video::EncodedVideo;

/// Reads a part's data files back episode by episode, in order, as the columns
/// [`super::LeRobotWriter::write_episode`] takes: the merge re-writes them through the one writer, so
/// rows, row groups and file cuts are those of one-machine ingest.
pub struct PartReader {
    files: std::vec::IntoIter<PathBuf>,
    reader: Option<(
        PathBuf,
        parquet::arrow::arrow_reader::ParquetRecordBatchReader,
    )>,
    pending: Option<(PathBuf, RecordBatch)>,
    schema: SchemaRef,
    /// One per camera when the part stores video.
    videos: Vec<VideoQueue>,
}

/// One camera's video files of a part, read a file at a time, and the samples left in it.
struct VideoQueue {
    files: VecDeque<PathBuf>,
    current: Option<(PathBuf, EncodedVideo, usize)>,
}

impl VideoQueue {
    /// The next `n` samples, which must all be in one file (episodes never straddle two).
    fn take(&mut self, n: usize, episode: usize) -> Result<EncodedVideo> {
        if self
            .current
            .as_ref()
            .is_none_or(|(_, v, at)| *at >= v.samples.len())
        {
            let Some(path) = self.files.pop_front() else {
                return Err(Error::input(
                    Path::new(files::VIDEO_DIR),
                    "samples",
                    format!("no video left for episode {episode}"),
                ));
            };
            let track = mp4::read(&path)?;
            self.current = Some((path, track.video, 0));
        }
        let (path, v, at) = self.current.as_mut().expect("loaded");
        if *at + n > v.samples.len() {
            return Err(Error::input(
                path,
                "samples",
                format!(
                    "episode {episode} needs {n} frames, the file has {} left",
                    v.samples.len() - *at
                ),
            ));
        }
        let out = EncodedVideo {
            sps: v.sps.clone(),
            pps: v.pps.clone(),
            samples: v.samples[*at..*at + n].to_vec(),
            sync: v.sync[*at..*at + n].to_vec(),
        };
        *at += n;
        Ok(out)
    }

    fn has_more(&self) -> bool {
        !self.files.is_empty()
            || self
                .current
                .as_ref()
                .is_some_and(|(_, v, at)| *at < v.samples.len())
    }
}

/// The files with extension `ext` under `dir/chunk-*/`, in chunk then file order.
fn chunked_files(dir: &Path, ext: &str) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    if !dir.is_dir() {
        return Ok(out);
    }
    let mut chunks: Vec<PathBuf> = std::fs::read_dir(dir)
        .at(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    chunks.sort();
    for c in chunks {
        let mut f: Vec<PathBuf> = std::fs::read_dir(&c)
            .at(&c)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == ext))
            .collect();
        f.sort();
        out.extend(f);
    }
    Ok(out)
}

/// A part's data files, and each video camera's `(feature key, files)`.
pub type PartFiles = (Vec<PathBuf>, Vec<(String, Vec<PathBuf>)>);

/// Every data file of a part's `lerobot/` directory and, when it stores video, every video
/// file of each camera (by feature key, in layout order), in chunk then file order: what
/// `merge --adopt` moves.
pub fn part_files(root: &Path, layout: &Layout, images: Images) -> Result<PartFiles> {
    let data = chunked_files(&root.join(files::DATA_DIR), "parquet")?;
    let mut videos = Vec::new();
    if images == Images::Video {
        for c in &layout.cameras {
            let key = image_key(&c.name);
            let dir = root.join(files::VIDEO_DIR).join(&key);
            videos.push((key, chunked_files(&dir, "mp4")?));
        }
    }
    Ok((data, videos))
}

/// Rows per batch read back: a few PNG frames each, so a part never sits in memory whole.
const READ_BATCH: usize = 64;

impl PartReader {
    /// Open the data (and video) files under a part's `lerobot/` directory, for `layout`.
    pub fn open(root: &Path, layout: &Layout, images: Images) -> Result<PartReader> {
        let files = chunked_files(&root.join(files::DATA_DIR), "parquet")?;
        let mut videos = Vec::new();
        if images == Images::Video {
            for c in &layout.cameras {
                let dir = root.join(files::VIDEO_DIR).join(image_key(&c.name));
                videos.push(VideoQueue {
                    files: chunked_files(&dir, "mp4")?.into(),
                    current: None,
                });
            }
        }
        Ok(PartReader {
            files: files.into_iter(),
            reader: None,
            pending: None,
            schema: data_schema(layout, images),
            videos,
        })
    }

    fn next_batch(&mut self) -> Result<Option<(PathBuf, RecordBatch)>> {
        use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
        if let Some(p) = self.pending.take() {
            return Ok(Some(p));
        }
        loop {
            if let Some((path, r)) = self.reader.as_mut() {
                match r.next() {
                    Some(b) => {
                        let b = b.map_err(|e| read_err(path, e))?;
                        return Ok(Some((path.clone(), b)));
                    }
                    None => self.reader = None,
                }
            }
            let Some(path) = self.files.next() else {
                return Ok(None);
            };
            let f = File::open(&path).at(&path)?;
            let b = ParquetRecordBatchReaderBuilder::try_new(f).map_err(|e| read_err(&path, e))?;
            if b.schema().fields() != self.schema.fields() {
                return Err(Error::input(
                    &path,
                    "schema",
                    "columns differ from the dataset's layout (written for another plan?)",
                ));
            }
            let r = b
                .with_batch_size(READ_BATCH)
                .build()
                .map_err(|e| read_err(&path, e))?;
            self.reader = Some((path, r));
        }
    }

    /// The next episode, which must be `row`: its columns (all but `index`) with the rows'
    /// `episode_index` and `index` checked against it.
    pub fn next_episode(&mut self, row: PartEpisode) -> Result<PreparedEpisode> {
        let mut parts: Vec<RecordBatch> = Vec::new();
        let mut got = 0;
        let mut path = PathBuf::new();
        while got < row.length {
            let Some((p, b)) = self.next_batch()? else {
                return Err(Error::input(
                    if path.as_os_str().is_empty() {
                        Path::new("data")
                    } else {
                        &path
                    },
                    "rows",
                    format!(
                        "ends inside episode {} ({got} of its {} rows)",
                        row.episode_index, row.length
                    ),
                ));
            };
            let take = (row.length - got).min(b.num_rows());
            if take < b.num_rows() {
                self.pending = Some((p.clone(), b.slice(take, b.num_rows() - take)));
            }
            parts.push(b.slice(0, take));
            got += take;
            path = p;
        }
        let batch = arrow_select::concat::concat_batches(&self.schema, &parts)
            .map_err(|e| read_err(&path, e))?;
        let col = |name: &str| -> Result<Vec<i64>> {
            let c = batch.column(self.schema.index_of(name).expect("schema column"));
            let a = c
                .as_any()
                .downcast_ref::<Int64Array>()
                .ok_or_else(|| Error::input(&path, name, "not int64"))?;
            if a.null_count() > 0 {
                return Err(Error::input(&path, name, "has nulls"));
            }
            Ok(a.values().to_vec())
        };
        let want = |v: &[i64], expect: &dyn Fn(usize) -> i64| {
            v.iter().enumerate().all(|(i, x)| *x == expect(i))
        };
        if !want(&col("episode_index")?, &|_| row.episode_index as i64) {
            return Err(Error::input(
                &path,
                "episode_index",
                format!("rows are not those of episode {}", row.episode_index),
            ));
        }
        let from = row.from as i64;
        if !want(&col("index")?, &|i| from + i as i64) {
            return Err(Error::input(
                &path,
                "index",
                format!(
                    "episode {} is not numbered from global frame {from}",
                    row.episode_index
                ),
            ));
        }
        let at = self.schema.index_of("index").expect("schema has index");
        let mut columns = batch.columns().to_vec();
        columns.remove(at);
        let videos = self
            .videos
            .iter_mut()
            .map(|q| q.take(row.length, row.episode_index))
            .collect::<Result<Vec<_>>>()?;
        Ok(PreparedEpisode::restore(row, columns, videos))
    }

    /// Whether rows are left after the last episode (a part must hold exactly its own).
    pub fn has_more(&mut self) -> Result<bool> {
        let next = self.next_batch()?;
        let more = next.as_ref().is_some_and(|(_, b)| b.num_rows() > 0)
            || self.videos.iter().any(VideoQueue::has_more);
        self.pending = next;
        Ok(more)
    }
}
