//! H.264 encoding of one camera's frames for LeRobot's `video` features: RGB → BT.601
//! limited-range 4:2:0 (what FFmpeg, and so LeRobot's decoders, assume of an untagged stream)
//! → OpenH264 at a constant QP, a keyframe every [`GOP`] frames, one fresh encoder per episode.
//!
//! A fresh encoder per episode makes every episode's samples a function of its frames alone:
//! the same bytes whichever thread, shard or file they end up in, so the MP4 files can be
//! assembled from them in any grouping (`sinks::mp4`).

use openh264::OpenH264API;
use openh264::encoder::{
    Complexity, Encoder, EncoderConfig, FrameType, IntraFramePeriod, RateControlMode,
};
use openh264::formats::YUVBuffer;

use crate::episode::Camera;
use crate::error::Invalid;

/// `info.json`'s `video.codec` (`av.codec.canonical_name` of the stream, as LeRobot reads it).
pub const CODEC: &str = "h264";
/// `info.json`'s `video.pix_fmt`.
pub const PIX_FMT: &str = "yuv420p";
/// Frames per group of pictures: LeRobot's own default (`g=2`), chosen by its decoding
/// benchmark: a frame at any timestamp is at most one frame away from a keyframe, so a training
/// sample decodes one or two frames, not half a second of them.
pub const GOP: u32 = 2;
/// OpenH264's constant quantiser with rate control off (`SVC_QUALITY_BASE_QP`): ≈ 44 dB PSNR
/// on the synthetic scenes (BENCHMARKS.md), visually lossless at these sizes.
pub const QP: u8 = 26;

/// One camera's episode, encoded: the parameter sets and one sample (an access unit, its NAL
/// units each prefixed by a 4-byte big-endian length, as MP4's `avc1` stores them) per frame.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct EncodedVideo {
    pub sps: Vec<u8>,
    pub pps: Vec<u8>,
    pub samples: Vec<Vec<u8>>,
    /// Whether each sample is a keyframe (IDR).
    pub sync: Vec<bool>,
}

impl EncodedVideo {
    /// Bytes of all samples.
    pub fn bytes(&self) -> u64 {
        self.samples.iter().map(|s| s.len() as u64).sum()
    }
}

/// Why a camera cannot be stored as H.264 4:2:0 (odd sizes have no 2×2 chroma grid), or `None`.
pub fn unsupported_size(height: usize, width: usize) -> Option<String> {
    (!height.is_multiple_of(2) || !width.is_multiple_of(2) || height < 16 || width < 16).then(|| {
        format!(
            "{height}x{width} cannot be stored as 4:2:0 video (needs even sizes of at least 16; \
             pass an even --image-size, or --lerobot-images png)"
        )
    })
}

/// RGB (HWC uint8) → planar I420, BT.601 limited range, chroma the mean of each 2×2 block —
/// the integer formulas of ITU-R BT.601 as FFmpeg's swscale applies them.
pub fn rgb_to_i420(rgb: &[u8], height: usize, width: usize) -> Vec<u8> {
    let (cw, ch) = (width / 2, height / 2);
    let mut out = vec![0u8; width * height + 2 * cw * ch];
    let (y, uv) = out.split_at_mut(width * height);
    let (u, v) = uv.split_at_mut(cw * ch);
    for (yrow, src) in y.chunks_exact_mut(width).zip(rgb.chunks_exact(width * 3)) {
        for (yy, p) in yrow.iter_mut().zip(src.chunks_exact(3)) {
            let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
            *yy = (((66 * r + 129 * g + 25 * b + 128) >> 8) + 16) as u8;
        }
    }
    for i in 0..ch {
        let top = &rgb[2 * i * width * 3..(2 * i + 1) * width * 3];
        let bottom = &rgb[(2 * i + 1) * width * 3..(2 * i + 2) * width * 3];
        for j in 0..cw {
            let mut s = [0i32; 3];
            for row in [top, bottom] {
                for px in row[6 * j..6 * j + 6].chunks_exact(3) {
                    for c in 0..3 {
                        s[c] += px[c] as i32;
                    }
                }
            }
            let [r, g, b] = s.map(|x| (x + 2) / 4);
            u[i * cw + j] = (((-38 * r - 74 * g + 112 * b + 128) >> 8) + 128) as u8;
            v[i * cw + j] = (((112 * r - 94 * g - 18 * b + 128) >> 8) + 128) as u8;
        }
    }
    out
}

fn config(fps: f64) -> EncoderConfig {
    EncoderConfig::new()
        // One thread: OpenH264's threads cut a frame into slices, which changes the bytes.
        .num_threads(1)
        .skip_frames(false)
        .rate_control_mode(RateControlMode::Off)
        .intra_frame_period(IntraFramePeriod::from_num_frames(GOP))
        .scene_change_detect(false)
        .complexity(Complexity::Low)
        .max_frame_rate(openh264::encoder::FrameRate::from_hz(fps as f32))
}

/// Encode the first `len` frames of `cam`. The error is OpenH264's, as text.
pub fn encode(cam: &Camera, len: usize, fps: f64) -> Result<EncodedVideo, Invalid> {
    if let Some(why) = unsupported_size(cam.height, cam.width) {
        return Err(why.into());
    }
    let mut enc = Encoder::with_api_config(OpenH264API::from_source(), config(fps))
        .map_err(|e| format!("OpenH264 refused the settings: {e}"))?;
    let mut out = EncodedVideo::default();
    for t in 0..len {
        let yuv = YUVBuffer::from_vec(
            rgb_to_i420(cam.frame(t), cam.height, cam.width),
            cam.width,
            cam.height,
        );
        let bs = enc
            .encode(&yuv)
            .map_err(|e| format!("frame {t}: OpenH264: {e}"))?;
        let kind = bs.frame_type();
        if !matches!(kind, FrameType::IDR | FrameType::I | FrameType::P) {
            return Err(format!("frame {t}: OpenH264 returned a {kind:?} frame").into());
        }
        let mut sample = Vec::new();
        for l in 0..bs.num_layers() {
            let layer = bs.layer(l).expect("layer in range");
            for n in 0..layer.nal_count() {
                let nal = strip_start_code(layer.nal_unit(n).expect("nal in range"));
                match nal.first().map(|b| b & 0x1f) {
                    None => {}
                    Some(7) => keep_parameter_set(&mut out.sps, nal, "SPS", t)?,
                    Some(8) => keep_parameter_set(&mut out.pps, nal, "PPS", t)?,
                    Some(_) => {
                        sample.extend_from_slice(&(nal.len() as u32).to_be_bytes());
                        sample.extend_from_slice(nal);
                    }
                }
            }
        }
        if sample.is_empty() {
            return Err(format!("frame {t}: OpenH264 returned no picture").into());
        }
        out.samples.push(sample);
        out.sync.push(kind == FrameType::IDR);
    }
    if out.sps.is_empty() || out.pps.is_empty() {
        return Err("OpenH264 wrote no SPS/PPS".into());
    }
    Ok(out)
}

/// An Annex B NAL unit without its `00 00 01` / `00 00 00 01` start code.
fn strip_start_code(nal: &[u8]) -> &[u8] {
    if nal.starts_with(&[0, 0, 0, 1]) {
        &nal[4..]
    } else if nal.starts_with(&[0, 0, 1]) {
        &nal[3..]
    } else {
        nal
    }
}

/// The MP4 sample entry holds one SPS and one PPS for the whole file: every repetition the
/// encoder writes before a keyframe must be that one.
fn keep_parameter_set(kept: &mut Vec<u8>, nal: &[u8], what: &str, t: usize) -> Result<(), Invalid> {
    if kept.is_empty() {
        kept.extend_from_slice(nal);
        Ok(())
    } else if kept == nal {
        Ok(())
    } else {
        Err(format!("frame {t}: OpenH264 changed its {what} mid-episode").into())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A smooth moving pattern with a bright square, like a camera panning over a scene:
    /// enough texture and motion to make P frames.
    pub(crate) fn moving(len: usize, height: usize, width: usize) -> Camera {
        let mut frames = Vec::with_capacity(len * height * width * 3);
        for t in 0..len {
            for i in 0..height {
                for j in 0..width {
                    let (y, x, t) = (i as f64, j as f64, t as f64);
                    let square =
                        (i + 2 * t as usize) % height < 8 && (j + 3 * t as usize) % width < 8;
                    let v =
                        128.0 + 60.0 * ((y + t) / 5.0).sin() + 40.0 * ((x + 2.0 * t) / 7.0).cos();
                    let v = if square { 250.0 } else { v };
                    frames.extend_from_slice(&[v as u8, (255.0 - v) as u8, (64.0 + y) as u8]);
                }
            }
        }
        Camera {
            name: "cam_high".into(),
            height,
            width,
            frames,
        }
    }

    #[test]
    fn grey_stays_grey_and_primaries_land_where_bt601_puts_them() {
        let px = |r: u8, g: u8, b: u8| {
            let rgb: Vec<u8> = [r, g, b].repeat(4);
            rgb_to_i420(&rgb, 2, 2)
        };
        assert_eq!(px(0, 0, 0), vec![16, 16, 16, 16, 128, 128]);
        assert_eq!(px(255, 255, 255), vec![235, 235, 235, 235, 128, 128]);
        // BT.601 red: Y 81, Cb 90, Cr 240.
        assert_eq!(px(255, 0, 0), vec![82, 82, 82, 82, 90, 240]);
    }

    #[test]
    fn encodes_every_frame_keyframes_every_gop_and_is_deterministic() {
        let cam = moving(9, 48, 64);
        let a = encode(&cam, 9, 50.0).unwrap();
        assert_eq!(a.samples.len(), 9);
        let keys: Vec<usize> = (0..9).filter(|&t| a.sync[t]).collect();
        assert_eq!(keys, vec![0, 2, 4, 6, 8]);
        assert_eq!(a.sps[0] & 0x1f, 7);
        assert_eq!(a.pps[0] & 0x1f, 8);
        // Each sample is a sequence of length-prefixed NAL units covering it exactly.
        for s in &a.samples {
            let mut at = 0;
            while at < s.len() {
                let n = u32::from_be_bytes(s[at..at + 4].try_into().unwrap()) as usize;
                at += 4 + n;
            }
            assert_eq!(at, s.len());
        }
        assert_eq!(encode(&cam, 9, 50.0).unwrap(), a);
    }

    #[test]
    fn odd_or_tiny_sizes_are_refused_with_the_way_out() {
        let why = encode(&moving(2, 15, 64), 2, 50.0).unwrap_err();
        assert!(
            why.contains("15x64") && why.contains("--image-size"),
            "{why}"
        );
        assert!(unsupported_size(24, 32).is_none());
    }
}
