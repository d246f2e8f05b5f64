//! The MCAP container: the file read whole, its metadata (the `momo` annotation record), and one
//! pass over its chunks (decompressed and decoded in parallel from the summary index) that
//! extracts the joint and image messages of the mapped topics.

use super::*;
use crate::error::Invalid;

/// The 8 magic bytes every MCAP file starts (and ends) with.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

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

pub(super) fn mcap_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::input(
        path,
        "file",
        format!(
            "truncated or corrupt MCAP ({e}); a recording cut short can sometimes be recovered with `mcap recover`"
        ),
    )
}

/// The most a chunk may declare it decompresses to: 4 GiB, and at most 1 000× its compressed
/// bytes beyond 64 MiB. The mcap reader allocates what a chunk declares before decompressing
/// it, so a corrupt size field would otherwise abort the process.
const MAX_CHUNK_BYTES: u64 = 4 << 30;
const MAX_CHUNK_RATIO: u64 = 1000;

/// Refuse a chunk whose declared uncompressed size no honest recording needs.
fn check_chunk_size(path: &Path, offset: u64, declared: u64, compressed: u64) -> Result<()> {
    if declared > MAX_CHUNK_BYTES
        || (declared > 64 << 20 && declared / compressed.max(1) > MAX_CHUNK_RATIO)
    {
        return Err(Error::input(
            path,
            format!("chunk at byte {offset}"),
            format!(
                "declares {declared} uncompressed bytes from {compressed} compressed: corrupt (refused before allocating it)"
            ),
        ));
    }
    Ok(())
}

/// Decompress one indexed chunk into at most the size it declares and compare its CRC.
fn check_chunk_crc(path: &Path, buf: &[u8], c: &mcap::records::ChunkIndex) -> Result<()> {
    use std::io::Read;
    let bad = |why: String| {
        Error::input(
            path,
            format!("chunk at byte {}", c.chunk_start_offset),
            format!("{why}: corrupt"),
        )
    };
    let start = c.chunk_start_offset as usize;
    let end = start.saturating_add(c.chunk_length as usize);
    let Some(rec) = buf.get(start.saturating_add(9)..end) else {
        return Err(bad("past the end of the file".into()));
    };
    let (header, data) = match mcap::read::parse_record(mcap::records::op::CHUNK, rec) {
        Ok(mcap::records::Record::Chunk { header, data }) => (header, data),
        _ => return Err(bad("not a chunk record".into())),
    };
    let n = header.uncompressed_size as usize;
    let out = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(&data, n).map_err(|e| bad(format!("zstd: {e}")))?,
        "lz4" => {
            let mut out = Vec::with_capacity(n);
            lz4::Decoder::new(&data[..])
                .and_then(|d| d.take(n as u64 + 1).read_to_end(&mut out))
                .map_err(|e| bad(format!("lz4: {e}")))?;
            out
        }
        // another compression: the mcap crate refuses it with its own message
        _ => return Ok(()),
    };
    if out.len() != n {
        return Err(bad(format!(
            "{} bytes decompressed, {n} declared",
            out.len()
        )));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(&out) != header.uncompressed_crc {
        return Err(bad("CRC mismatch".into()));
    }
    Ok(())
}

/// Check every chunk record's declared size (the records are walked without decompressing
/// any); records past a break are left to the reading pass, which reports where it breaks.
pub(super) fn check_chunks(path: &Path, buf: &[u8]) -> Result<()> {
    let Ok(reader) = mcap::read::LinearReader::new(buf) else {
        return Ok(());
    };
    for rec in reader {
        let Ok(rec) = rec else { break };
        if let mcap::records::Record::Chunk { header, data } = rec {
            let offset = data.as_ptr() as u64 - buf.as_ptr() as u64;
            check_chunk_size(path, offset, header.uncompressed_size, data.len() as u64)?;
        }
    }
    Ok(())
}

/// Read a whole file and check it is MCAP.
pub fn load(path: &Path) -> Result<Vec<u8>> {
    let buf = std::fs::read(path)
        .map_err(|e| Error::input(path, "file", crate::error::Invalid::from_error(e)))?;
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
pub(super) fn indexed_metadata(path: &Path) -> Option<BTreeMap<String, BTreeMap<String, String>>> {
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
        Some(s) => Some(
            crate::episode::ModeScaler::parse(s)
                .map_err(|e| Error::input(path, "metadata momo.mode_scaler", e))?
                .get(),
        ),
    };
    Ok(Some(MetaAnnotation {
        task: field("task").map(str::to_string),
        mode,
        mode_scaler,
    }))
}

/// One pass over the messages: decode the mapped topics, keep everything else counted only.
pub fn extract(path: &Path, buf: &[u8], opts: &McapOptions) -> Result<Extracted> {
    let mut out = Extracted::default();
    let schemas: Mutex<HashMap<u16, Arc<std::result::Result<msg::Schema, Invalid>>>> =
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
    check_chunks(path, buf)?;
    match summary.filter(|s| !s.chunk_indexes.is_empty()) {
        Some(summary) => {
            let mut chunks = summary.chunk_indexes.clone();
            chunks.sort_by_key(|c| c.chunk_start_offset);
            for c in &chunks {
                check_chunk_size(
                    path,
                    c.chunk_start_offset,
                    c.uncompressed_size,
                    c.compressed_size,
                )?;
                // the record itself is what the reader decompresses by: opcode, record
                // length, two times, then its own uncompressed size
                let at = |i: u64| {
                    let i = usize::try_from(c.chunk_start_offset.checked_add(i)?).ok()?;
                    Some(u64::from_le_bytes(
                        buf.get(i..i.checked_add(8)?)?.try_into().ok()?,
                    ))
                };
                if let (Some(len), Some(declared)) = (at(1), at(25)) {
                    check_chunk_size(path, c.chunk_start_offset, declared, len)?;
                }
            }
            // the mcap crate reads a chunk's records by the lengths they declare, unbounded,
            // and checks its CRC only at the end: a corrupt chunk is found first, with its
            // output bounded by the size it declares
            chunks
                .par_iter()
                .try_for_each(|c| check_chunk_crc(path, buf, c))?;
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
pub(super) enum Decoded {
    Joint(Role, String, JointSample),
    Image(Role, String, ImageSample),
}

/// Decode one message of a mapped topic (`None` for topics without a role).
pub(super) fn decode_message(
    path: &Path,
    m: &mcap::Message,
    opts: &McapOptions,
    schemas: &Mutex<HashMap<u16, Arc<std::result::Result<msg::Schema, Invalid>>>>,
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
    let parsed = parsed.as_ref().as_ref().map_err(|e| {
        Error::input(
            path,
            field(&format!("schema {}", schema.name)),
            e.to_string(),
        )
    })?;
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
            let sample = joint_sample(path, topic, &v, t, matches!(role, Role::Leader(_)))?;
            Decoded::Joint(role, topic.clone(), sample)
        }
        Role::Camera(_) => {
            let sample = image_sample(path, topic, &mut v, t, opts)?;
            Decoded::Image(role, topic.clone(), sample)
        }
    }))
}

/// A decoded JointState as a joint sample in the arm's joint order, all values finite.
fn joint_sample(path: &Path, topic: &str, v: &Value, t: i64, leader: bool) -> Result<JointSample> {
    let field = |what: &str| format!("topic {topic} {what}");
    let (pos, vel, eff) =
        map_joints(v, leader).map_err(|e| Error::input(path, field("name"), e))?;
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
    Ok(JointSample { t, pos, vel, eff })
}

/// A decoded Image or CompressedImage as an image sample: its bytes, decoded and resampled
/// now when `opts.resize_to` asks (so the raw frame is not kept), or dropped when only the
/// stamp is needed.
fn image_sample(
    path: &Path,
    topic: &str,
    v: &mut Value,
    t: i64,
    opts: &McapOptions,
) -> Result<ImageSample> {
    let field = |what: &str| format!("topic {topic} {what}");
    let text = |v: &Value, k: &str| v.get(k).and_then(Value::as_str).unwrap_or("").to_string();
    let kind = if v.get("format").is_some() {
        ImageKind::Compressed {
            format: text(v, "format"),
        }
    } else {
        let n = |k: &str| v.get(k).and_then(Value::as_i64).unwrap_or(0) as usize;
        ImageKind::Raw {
            height: n("height"),
            width: n("width"),
            encoding: text(v, "encoding"),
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
        let (h, w) = decode_resampled(&sample, dst, &mut o)
            .map_err(|e| Error::input(path, field(&format!("message stamped {t} ns")), e))?;
        sample.resized = Some((h, w, o));
        sample.data = Vec::new();
    }
    Ok(sample)
}
