//! The MP4 (ISO/IEC 14496-12/-15) container of LeRobot's video files: one H.264 (`avc1`) track,
//! samples appended episode by episode (one chunk each) into `mdat`, the index (`moov`) written
//! last, so memory holds sample sizes, not samples. No creation times and no encoder tags: the
//! same samples give the same bytes. [`read`] reads such a file back (the shard merge and the
//! tests use it).

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::video::EncodedVideo;
use crate::error::{Error, IoContext, Result};

/// Ticks per frame of the track's timescale (`fps × 256`, FFmpeg's choice for its own MP4s):
/// every frame time `k / fps` is an exact tick.
const TICKS_PER_FRAME: u32 = 256;
/// The movie header's timescale (ms).
const MOVIE_TIMESCALE: u32 = 1000;

/// Writes one video file.
pub struct Mp4Writer {
    path: PathBuf,
    file: BufWriter<File>,
    width: u16,
    height: u16,
    fps: u32,
    sps: Vec<u8>,
    pps: Vec<u8>,
    sizes: Vec<u32>,
    /// 1-based numbers of the keyframes.
    sync: Vec<u32>,
    /// (file offset, samples) of each chunk (episode).
    chunks: Vec<(u64, u32)>,
    pos: u64,
}

/// Offset of the 64-bit size field of `mdat` (after `ftyp` and `mdat`'s own header).
const FTYP: &[u8] = b"isom\0\0\x02\0isomiso2avc1mp41";

fn io(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::io(path, e)
}

impl Mp4Writer {
    /// Start `path` for frames of `height × width` at `fps` (a whole number).
    pub fn create(path: &Path, height: usize, width: usize, fps: u32) -> Result<Mp4Writer> {
        let mut file = BufWriter::new(File::create(path).at(path)?);
        let mut head = Vec::new();
        boxed(&mut head, b"ftyp", |b| b.extend_from_slice(FTYP));
        // `mdat` with a 64-bit size, filled in by `finish`.
        head.extend_from_slice(&1u32.to_be_bytes());
        head.extend_from_slice(b"mdat");
        head.extend_from_slice(&0u64.to_be_bytes());
        file.write_all(&head).map_err(io(path))?;
        Ok(Mp4Writer {
            path: path.to_path_buf(),
            file,
            width: width as u16,
            height: height as u16,
            fps,
            sps: Vec::new(),
            pps: Vec::new(),
            sizes: Vec::new(),
            sync: Vec::new(),
            chunks: Vec::new(),
            pos: head.len() as u64,
        })
    }

    /// Bytes written so far (the file's size before its index).
    pub fn bytes(&self) -> u64 {
        self.pos
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.sizes.len()
    }

    /// Whether `more` frames still fit the 32-bit durations of the headers.
    pub fn fits(&self, more: usize) -> bool {
        let frames = (self.sizes.len() + more) as u64;
        frames * TICKS_PER_FRAME as u64 <= u32::MAX as u64
    }

    /// Append one episode's samples as one chunk.
    pub fn append(&mut self, v: &EncodedVideo) -> Result<()> {
        if self.sps.is_empty() {
            self.sps = v.sps.clone();
            self.pps = v.pps.clone();
        } else if self.sps != v.sps || self.pps != v.pps {
            return Err(Error::input(
                &self.path,
                "avcC",
                "an episode's H.264 parameter sets differ from the file's",
            ));
        }
        self.chunks.push((self.pos, v.samples.len() as u32));
        for (s, key) in v.samples.iter().zip(&v.sync) {
            self.file.write_all(s).map_err(io(&self.path))?;
            self.sizes.push(s.len() as u32);
            if *key {
                self.sync.push(self.sizes.len() as u32);
            }
            self.pos += s.len() as u64;
        }
        Ok(())
    }

    /// Fill in `mdat`'s size, write the index and close the file.
    pub fn finish(mut self) -> Result<()> {
        let moov = self.moov();
        self.file.write_all(&moov).map_err(io(&self.path))?;
        let mdat_at = 8 + FTYP.len() as u64;
        let mdat_size = self.pos - mdat_at;
        let mut f = self
            .file
            .into_inner()
            .map_err(|e| Error::io(&self.path, e.into_error()))?;
        f.seek(SeekFrom::Start(mdat_at + 8)).at(&self.path)?;
        f.write_all(&mdat_size.to_be_bytes()).at(&self.path)?;
        Ok(())
    }

    fn moov(&self) -> Vec<u8> {
        let frames = self.sizes.len() as u64;
        let timescale = self.fps * TICKS_PER_FRAME;
        let media_duration = (frames * TICKS_PER_FRAME as u64) as u32;
        let movie_duration = ((frames * MOVIE_TIMESCALE as u64) / self.fps as u64) as u32;
        let mut out = Vec::new();
        boxed(&mut out, b"moov", |b| {
            full(b, b"mvhd", 0, 0, |b| {
                put32(b, &[0, 0, MOVIE_TIMESCALE, movie_duration, 0x0001_0000]);
                b.extend_from_slice(&0x0100u16.to_be_bytes());
                b.extend_from_slice(&[0; 10]);
                put32(b, &MATRIX);
                b.extend_from_slice(&[0; 24]);
                put32(b, &[2]);
            });
            boxed(b, b"trak", |b| {
                full(b, b"tkhd", 0, 3, |b| {
                    put32(b, &[0, 0, 1, 0, movie_duration, 0, 0]);
                    put32(b, &[0, 0]); // layer, alternate group, volume, reserved
                    put32(b, &MATRIX);
                    put32(b, &[(self.width as u32) << 16, (self.height as u32) << 16]);
                });
                boxed(b, b"mdia", |b| {
                    full(b, b"mdhd", 0, 0, |b| {
                        put32(b, &[0, 0, timescale, media_duration]);
                        b.extend_from_slice(&[0x55, 0xC4, 0, 0]); // "und"
                    });
                    full(b, b"hdlr", 0, 0, |b| {
                        put32(b, &[0]);
                        b.extend_from_slice(b"vide");
                        put32(b, &[0, 0, 0]);
                        b.extend_from_slice(b"VideoHandler\0");
                    });
                    boxed(b, b"minf", |b| {
                        full(b, b"vmhd", 0, 1, |b| b.extend_from_slice(&[0; 8]));
                        boxed(b, b"dinf", |b| {
                            full(b, b"dref", 0, 0, |b| {
                                put32(b, &[1]);
                                full(b, b"url ", 0, 1, |_| {});
                            })
                        });
                        self.stbl(b);
                    });
                });
            });
        });
        out
    }

    fn stbl(&self, b: &mut Vec<u8>) {
        boxed(b, b"stbl", |b| {
            full(b, b"stsd", 0, 0, |b| {
                put32(b, &[1]);
                boxed(b, b"avc1", |b| {
                    b.extend_from_slice(&[0; 6]);
                    b.extend_from_slice(&1u16.to_be_bytes()); // data reference index
                    b.extend_from_slice(&[0; 16]);
                    b.extend_from_slice(&self.width.to_be_bytes());
                    b.extend_from_slice(&self.height.to_be_bytes());
                    put32(b, &[0x0048_0000, 0x0048_0000, 0]); // 72 dpi
                    b.extend_from_slice(&1u16.to_be_bytes()); // frames per sample
                    b.extend_from_slice(&[0; 32]); // compressor name
                    b.extend_from_slice(&[0x00, 0x18, 0xFF, 0xFF]); // depth 24, pre-defined -1
                    boxed(b, b"avcC", |b| self.avcc(b));
                });
            });
            full(b, b"stts", 0, 0, |b| {
                put32(b, &[1, self.sizes.len() as u32, TICKS_PER_FRAME])
            });
            full(b, b"stss", 0, 0, |b| {
                put32(b, &[self.sync.len() as u32]);
                put32(b, &self.sync);
            });
            full(b, b"stsc", 0, 0, |b| {
                let mut runs: Vec<[u32; 3]> = Vec::new();
                for (i, (_, n)) in self.chunks.iter().enumerate() {
                    if runs.last().is_none_or(|r| r[1] != *n) {
                        runs.push([i as u32 + 1, *n, 1]);
                    }
                }
                put32(b, &[runs.len() as u32]);
                runs.iter().for_each(|r| put32(b, r));
            });
            full(b, b"stsz", 0, 0, |b| {
                put32(b, &[0, self.sizes.len() as u32]);
                put32(b, &self.sizes);
            });
            if self.pos > u32::MAX as u64 {
                full(b, b"co64", 0, 0, |b| {
                    put32(b, &[self.chunks.len() as u32]);
                    for (at, _) in &self.chunks {
                        b.extend_from_slice(&at.to_be_bytes());
                    }
                });
            } else {
                full(b, b"stco", 0, 0, |b| {
                    put32(b, &[self.chunks.len() as u32]);
                    let at: Vec<u32> = self.chunks.iter().map(|(at, _)| *at as u32).collect();
                    put32(b, &at);
                });
            }
        });
    }

    /// The AVC decoder configuration record (ISO/IEC 14496-15 §5.3.3.1).
    fn avcc(&self, b: &mut Vec<u8>) {
        let (sps, pps) = (&self.sps, &self.pps);
        b.extend_from_slice(&[1, sps[1], sps[2], sps[3], 0xFF, 0xE1]);
        b.extend_from_slice(&(sps.len() as u16).to_be_bytes());
        b.extend_from_slice(sps);
        b.push(1);
        b.extend_from_slice(&(pps.len() as u16).to_be_bytes());
        b.extend_from_slice(pps);
        if matches!(sps[1], 100 | 110 | 122 | 144) {
            // High profiles: 4:2:0, 8-bit, no SPS extensions.
            b.extend_from_slice(&[0xFC | 1, 0xF8, 0xF8, 0]);
        }
    }
}

const MATRIX: [u32; 9] = [0x0001_0000, 0, 0, 0, 0x0001_0000, 0, 0, 0, 0x4000_0000];

fn put32(b: &mut Vec<u8>, v: &[u32]) {
    for x in v {
        b.extend_from_slice(&x.to_be_bytes());
    }
}

/// A box: 32-bit size, type, then what `body` writes.
fn boxed(out: &mut Vec<u8>, kind: &[u8; 4], body: impl FnOnce(&mut Vec<u8>)) {
    let at = out.len();
    out.extend_from_slice(&[0; 4]);
    out.extend_from_slice(kind);
    body(out);
    let size = (out.len() - at) as u32;
    out[at..at + 4].copy_from_slice(&size.to_be_bytes());
}

/// A full box: a box whose body starts with version and flags.
fn full(
    out: &mut Vec<u8>,
    kind: &[u8; 4],
    version: u8,
    flags: u32,
    body: impl FnOnce(&mut Vec<u8>),
) {
    boxed(out, kind, |b| {
        b.extend_from_slice(&((version as u32) << 24 | flags).to_be_bytes());
        body(b);
    })
}

/// A video file read back: its dimensions, timescale and every sample.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mp4Track {
    pub width: u16,
    pub height: u16,
    pub timescale: u32,
    /// Ticks per sample of each `stts` run, flattened (one per sample).
    pub deltas: Vec<u32>,
    pub video: EncodedVideo,
}

/// Read a one-track `avc1` file as [`Mp4Writer`] writes it (and as FFmpeg does: any chunking,
/// `stco` or `co64`, `moov` before or after `mdat`). Sizes are checked against the file's
/// length before anything is allocated.
pub fn read(path: &Path) -> Result<Mp4Track> {
    let data = std::fs::read(path).at(path)?;
    let bad = |what: &str| Error::input(path, "mp4", what.to_string());
    let moov = child(&data, b"moov").ok_or_else(|| bad("no moov box"))?;
    let stbl = [b"trak", b"mdia", b"minf", b"stbl"]
        .iter()
        .try_fold(moov, |b, k| child(b, k))
        .ok_or_else(|| bad("no trak/mdia/minf/stbl"))?;
    let mdhd = [b"trak", b"mdia", b"mdhd"]
        .iter()
        .try_fold(moov, |b, k| child(b, k))
        .ok_or_else(|| bad("no mdhd"))?;
    let u32_at = |b: &[u8], i: usize| -> Result<u32> {
        b.get(i..i + 4)
            .map(|x| u32::from_be_bytes(x.try_into().expect("4 bytes")))
            .ok_or_else(|| bad("truncated box"))
    };
    let timescale = u32_at(mdhd, if mdhd.first() == Some(&1) { 20 } else { 12 })?;
    let stsd = child(stbl, b"stsd").ok_or_else(|| bad("no stsd"))?;
    let avc1 = child(stsd.get(8..).ok_or_else(|| bad("short stsd"))?, b"avc1")
        .ok_or_else(|| bad("no avc1 sample entry (not H.264)"))?;
    let dims = u32_at(avc1, 24)?;
    let (width, height) = ((dims >> 16) as u16, (dims & 0xFFFF) as u16);
    let avcc = child(avc1.get(78..).ok_or_else(|| bad("short avc1"))?, b"avcC")
        .ok_or_else(|| bad("no avcC"))?;
    let (sps, pps) = parameter_sets(avcc).ok_or_else(|| bad("short avcC"))?;

    let table = |kind: &[u8; 4], width: usize| -> Result<Vec<u32>> {
        let b = child(stbl, kind)
            .ok_or_else(|| bad(&format!("no {}", String::from_utf8_lossy(kind))))?;
        let n = u32_at(b, 4)? as usize;
        if n.saturating_mul(width * 4) > b.len() {
            return Err(bad("table longer than its box"));
        }
        (0..n * width).map(|i| u32_at(b, 8 + 4 * i)).collect()
    };
    let stsz = child(stbl, b"stsz").ok_or_else(|| bad("no stsz"))?;
    let (fixed, count) = (u32_at(stsz, 4)?, u32_at(stsz, 8)? as usize);
    if fixed == 0 && count.saturating_mul(4) > stsz.len() {
        return Err(bad("stsz longer than its box"));
    }
    let sizes: Vec<u32> = if fixed != 0 {
        vec![fixed; count.min(data.len())]
    } else {
        (0..count)
            .map(|i| u32_at(stsz, 12 + 4 * i))
            .collect::<Result<_>>()?
    };
    let offsets: Vec<u64> = if let Some(co64) = child(stbl, b"co64") {
        let n = u32_at(co64, 4)? as usize;
        if n.saturating_mul(8) > co64.len() {
            return Err(bad("co64 longer than its box"));
        }
        (0..n)
            .map(|i| {
                Ok(((u32_at(co64, 8 + 8 * i)? as u64) << 32) | u32_at(co64, 12 + 8 * i)? as u64)
            })
            .collect::<Result<_>>()?
    } else {
        table(b"stco", 1)?.into_iter().map(u64::from).collect()
    };
    let stsc = table(b"stsc", 3)?;
    let stts = table(b"stts", 2)?;
    let sync_numbers = child(stbl, b"stss")
        .map(|_| table(b"stss", 1))
        .transpose()?;

    let samples = gather_samples(&data, &sizes, &offsets, &stsc).map_err(&bad)?;
    if samples.len() != sizes.len() {
        return Err(bad("stsz lists samples no chunk holds"));
    }
    let sync = match sync_numbers {
        Some(keys) => {
            let mut s = vec![false; samples.len()];
            for k in keys {
                if let Some(x) = s.get_mut((k as usize).wrapping_sub(1)) {
                    *x = true;
                }
            }
            s
        }
        None => vec![true; samples.len()],
    };
    let mut deltas = Vec::with_capacity(samples.len());
    for r in stts.chunks_exact(2) {
        let n = (r[0] as usize).min(samples.len() - deltas.len().min(samples.len()));
        deltas.extend(std::iter::repeat_n(r[1], n));
    }
    Ok(Mp4Track {
        width,
        height,
        timescale,
        deltas,
        video: EncodedVideo {
            sps,
            pps,
            samples,
            sync,
        },
    })
}

/// The SPS and PPS of an AVC decoder configuration record (one of each, as ours holds).
fn parameter_sets(avcc: &[u8]) -> Option<(Vec<u8>, Vec<u8>)> {
    let len_at = |i: usize| {
        avcc.get(i..i + 2)
            .map(|b| u16::from_be_bytes([b[0], b[1]]) as usize)
    };
    let sps_len = len_at(6)?;
    let sps = avcc.get(8..8 + sps_len)?.to_vec();
    let p = 8 + sps_len + 1;
    let pps_len = len_at(p)?;
    let pps = avcc.get(p + 2..p + 2 + pps_len)?.to_vec();
    Some((sps, pps))
}

/// Every sample's bytes, chunk by chunk (`offsets`), as many per chunk as the `stsc` runs
/// (`[first_chunk, samples_per_chunk, description]`) say, each `sizes[i]` long.
fn gather_samples(
    data: &[u8],
    sizes: &[u32],
    offsets: &[u64],
    stsc: &[u32],
) -> std::result::Result<Vec<Vec<u8>>, &'static str> {
    let mut samples = Vec::with_capacity(sizes.len());
    for (ci, at) in offsets.iter().enumerate() {
        let chunk = ci as u32 + 1;
        let per = stsc
            .chunks_exact(3)
            .take_while(|r| r[0] <= chunk)
            .last()
            .map(|r| r[1])
            .ok_or("stsc does not cover chunk 1")? as usize;
        let mut pos = usize::try_from(*at).map_err(|_| "chunk offset past the end of the file")?;
        for _ in 0..per {
            let size = *sizes
                .get(samples.len())
                .ok_or("more samples in chunks than in stsz")? as usize;
            let end = pos
                .checked_add(size)
                .ok_or("sample past the end of the file")?;
            let s = data
                .get(pos..end)
                .ok_or("sample past the end of the file")?;
            samples.push(s.to_vec());
            pos = end;
        }
    }
    Ok(samples)
}

/// The body of the first child box of type `kind` in `data` (a sequence of boxes).
fn child<'a>(data: &'a [u8], kind: &[u8; 4]) -> Option<&'a [u8]> {
    let mut at = 0usize;
    while at + 8 <= data.len() {
        let size32 = u32::from_be_bytes(data[at..at + 4].try_into().ok()?) as u64;
        let (size, header) = match size32 {
            1 => (
                u64::from_be_bytes(data.get(at + 8..at + 16)?.try_into().ok()?),
                16,
            ),
            0 => ((data.len() - at) as u64, 8),
            n => (n, 8),
        };
        if size < header as u64 || at as u64 + size > data.len() as u64 {
            return None;
        }
        let end = at + size as usize;
        if &data[at + 4..at + 8] == kind {
            let body = &data[at + header..end];
            // Full boxes keep their version/flags word: callers index past it.
            return Some(body);
        }
        at = end;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sinks::video;

    #[test]
    fn written_samples_read_back_with_their_keyframes_and_timing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("file-000.mp4");
        let cam = video::tests::moving(7, 32, 48);
        let a = video::encode(&cam, 4, 50.0).unwrap();
        let b = video::encode(&cam, 7, 50.0).unwrap();
        let mut w = Mp4Writer::create(&path, 32, 48, 50).unwrap();
        w.append(&a).unwrap();
        w.append(&b).unwrap();
        assert_eq!(w.frames(), 11);
        w.finish().unwrap();
        let t = read(&path).unwrap();
        assert_eq!((t.width, t.height, t.timescale), (48, 32, 50 * 256));
        assert_eq!(t.deltas, vec![256; 11]);
        let mut all = a.clone();
        all.samples.extend(b.samples.clone());
        all.sync.extend(b.sync.clone());
        assert_eq!(t.video, all);
    }

    #[test]
    fn decodes_with_openh264_close_to_the_source() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.mp4");
        let (h, w, n) = (48, 64, 6);
        let cam = video::tests::moving(n, h, w);
        let v = video::encode(&cam, n, 50.0).unwrap();
        let mut mp4 = Mp4Writer::create(&path, h, w, 50).unwrap();
        mp4.append(&v).unwrap();
        mp4.finish().unwrap();
        let t = read(&path).unwrap();
        use openh264::formats::YUVSource;
        let mut dec = openh264::decoder::Decoder::new().unwrap();
        let annexb = |nal: &[u8]| [&[0, 0, 0, 1][..], nal].concat();
        for (i, s) in t.video.samples.iter().enumerate() {
            let mut packet = Vec::new();
            if t.video.sync[i] {
                packet.extend(annexb(&t.video.sps));
                packet.extend(annexb(&t.video.pps));
            }
            let mut at = 0;
            while at < s.len() {
                let len = u32::from_be_bytes(s[at..at + 4].try_into().unwrap()) as usize;
                packet.extend(annexb(&s[at + 4..at + 4 + len]));
                at += 4 + len;
            }
            // The codec's loss, on luma (4:2:0 chroma loss is the colour model's, not the file's).
            let img = dec.decode(&packet).unwrap().expect("a picture per sample");
            let (ys, _, _) = img.strides();
            let want = &video::rgb_to_i420(cam.frame(i), h, w)[..h * w];
            let mse: f64 = (0..h * w)
                .map(|k| (want[k] as f64 - img.y()[(k / w) * ys + k % w] as f64).powi(2))
                .sum::<f64>()
                / (h * w) as f64;
            let psnr = 10.0 * (255.0f64 * 255.0 / mse.max(1e-9)).log10();
            assert!(psnr > 38.0, "frame {i}: luma PSNR {psnr:.1} dB");
        }
    }

    #[test]
    fn a_truncated_or_corrupted_file_is_an_error_not_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.mp4");
        let cam = video::tests::moving(3, 32, 32);
        let mut mp4 = Mp4Writer::create(&path, 32, 32, 50).unwrap();
        mp4.append(&video::encode(&cam, 3, 50.0).unwrap()).unwrap();
        mp4.finish().unwrap();
        let full = std::fs::read(&path).unwrap();
        for cut in [10, full.len() / 2, full.len() - 5] {
            std::fs::write(&path, &full[..cut]).unwrap();
            assert!(read(&path).is_err(), "cut at {cut}");
        }
        // Any one corrupted byte of the index gives a result or an error, never a panic.
        let moov = full.len() - full.windows(4).rev().position(|w| w == b"moov").unwrap() - 8;
        for at in moov..full.len() {
            for v in [0x00, 0xFF, 0x7F] {
                let mut bad = full.clone();
                bad[at] = v;
                std::fs::write(&path, &bad).unwrap();
                let _ = read(&path);
            }
        }
    }
}
