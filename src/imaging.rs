//! Image codecs and resampling: JPEG decode/encode (ALOHA's compressed variant), PNG encode
//! (LeRobot image features) and area resampling to `--image-size`.

use jpeg_encoder::{ColorType, Encoder, SamplingFactor};
use zune_core::bytestream::ZCursor;
use zune_core::colorspace::ColorSpace;
use zune_core::options::DecoderOptions;
use zune_jpeg::JpegDecoder;

/// JPEG quality ALOHA's recorders use (`cv2.IMWRITE_JPEG_QUALITY, 50`).
pub const ALOHA_JPEG_QUALITY: u8 = 50;

/// Decode one JPEG frame into an HWC 3-channel buffer in the *same channel order the recorder
/// handed to `cv2.imencode`* (OpenCV treats arrays as BGR, so `cv2.imdecode` returns the array
/// as recorded; we do the same). Trailing zero padding after the EOI marker is ignored.
pub fn decode_jpeg(buf: &[u8]) -> Result<(usize, usize, Vec<u8>), String> {
    let options = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::BGR);
    let mut dec = JpegDecoder::new_with_options(ZCursor::new(buf), options);
    let out = dec
        .decode()
        .map_err(|e| format!("JPEG decode failed: {e:?}"))?;
    let info = dec.info().ok_or("JPEG has no frame header")?;
    let (w, h) = (info.width as usize, info.height as usize);
    if out.len() != w * h * 3 {
        return Err(format!(
            "JPEG decoded to {} bytes, expected {h}x{w}x3",
            out.len()
        ));
    }
    Ok((h, w, out))
}

/// Encode an HWC 3-channel frame the way `cv2.imencode('.jpg', img, [QUALITY, q])` does:
/// the array is taken as BGR, 4:2:0 chroma subsampling. Deterministic bytes.
pub fn encode_jpeg(frame: &[u8], height: usize, width: usize, quality: u8) -> Vec<u8> {
    let mut out = Vec::with_capacity(height * width / 4);
    let mut enc = Encoder::new(&mut out, quality);
    enc.set_sampling_factor(SamplingFactor::F_2_2);
    enc.encode(frame, width as u16, height as u16, ColorType::Bgr)
        .expect("in-memory JPEG encoding of a well-formed frame cannot fail");
    out
}

/// Encode an HWC RGB frame as PNG (fast deflate; lossless, deterministic).
pub fn encode_png(frame: &[u8], height: usize, width: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(frame.len() / 2);
    {
        let mut enc = png::Encoder::new(&mut out, width as u32, height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        let mut w = enc
            .write_header()
            .expect("PNG header into a Vec cannot fail");
        w.write_image_data(frame)
            .expect("PNG data of the declared size into a Vec cannot fail");
    }
    out
}

/// Precomputed source spans and weights for one axis of an area resample.
struct AxisWeights {
    /// For each output index: (first source index, weights for consecutive sources).
    taps: Vec<(usize, Vec<f32>)>,
}

impl AxisWeights {
    /// Area (box) weights when shrinking, like OpenCV's INTER_AREA; linear when enlarging.
    fn new(src: usize, dst: usize) -> Self {
        let scale = src as f64 / dst as f64;
        let mut taps = Vec::with_capacity(dst);
        for o in 0..dst {
            if scale >= 1.0 {
                let lo = o as f64 * scale;
                let hi = lo + scale;
                let first = lo.floor() as usize;
                let last = (hi.ceil() as usize).min(src);
                let w: Vec<f32> = (first..last)
                    .map(|i| {
                        let a = (i as f64).max(lo);
                        let b = ((i + 1) as f64).min(hi);
                        ((b - a).max(0.0) / scale) as f32
                    })
                    .collect();
                taps.push((first, w));
            } else {
                let x = ((o as f64 + 0.5) * scale - 0.5).clamp(0.0, (src - 1) as f64);
                let i = x.floor() as usize;
                let f = (x - i as f64) as f32;
                if i + 1 < src {
                    taps.push((i, vec![1.0 - f, f]));
                } else {
                    taps.push((i, vec![1.0]));
                }
            }
        }
        AxisWeights { taps }
    }
}

/// A reusable resampler from one `h × w` size to another (3 channels, HWC, uint8).
pub struct Resizer {
    src: (usize, usize),
    dst: (usize, usize),
    rows: AxisWeights,
    cols: AxisWeights,
}

impl Resizer {
    pub fn new(src: (usize, usize), dst: (usize, usize)) -> Self {
        Resizer {
            src,
            dst,
            rows: AxisWeights::new(src.0, dst.0),
            cols: AxisWeights::new(src.1, dst.1),
        }
    }

    /// Whether this resampler changes anything.
    pub fn is_identity(&self) -> bool {
        self.src == self.dst
    }

    /// Resample `frame` (src size) and append the result (dst size) to `out`.
    pub fn resize_into(&self, frame: &[u8], out: &mut Vec<u8>) {
        if self.is_identity() {
            out.extend_from_slice(frame);
            return;
        }
        let (sh, sw) = self.src;
        let (_, dw) = self.dst;
        debug_assert_eq!(frame.len(), sh * sw * 3);
        // Horizontal pass into f32 rows, then vertical pass; separable and exact per axis.
        let mut tmp = vec![0f32; sh * dw * 3];
        for y in 0..sh {
            let src_row = &frame[y * sw * 3..(y + 1) * sw * 3];
            let dst_row = &mut tmp[y * dw * 3..(y + 1) * dw * 3];
            for (o, (first, w)) in self.cols.taps.iter().enumerate() {
                let mut acc = [0f32; 3];
                for (k, wk) in w.iter().enumerate() {
                    let p = &src_row[(first + k) * 3..(first + k) * 3 + 3];
                    acc[0] += wk * p[0] as f32;
                    acc[1] += wk * p[1] as f32;
                    acc[2] += wk * p[2] as f32;
                }
                dst_row[o * 3..o * 3 + 3].copy_from_slice(&acc);
            }
        }
        for (first, w) in &self.rows.taps {
            let mut acc = vec![0f32; dw * 3];
            for (k, wk) in w.iter().enumerate() {
                let row = &tmp[(first + k) * dw * 3..(first + k + 1) * dw * 3];
                for (a, v) in acc.iter_mut().zip(row) {
                    *a += wk * v;
                }
            }
            out.extend(acc.iter().map(|v| v.round().clamp(0.0, 255.0) as u8));
        }
    }
}

/// Parse `HxW` (e.g. `128x128`).
pub fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let (h, w) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("image size {s:?} is not HxW (e.g. 128x128)"))?;
    let h: usize = h
        .trim()
        .parse()
        .map_err(|_| format!("image size {s:?}: height is not a number"))?;
    let w: usize = w
        .trim()
        .parse()
        .map_err(|_| format!("image size {s:?}: width is not a number"))?;
    if h == 0 || w == 0 || h > 8192 || w > 8192 {
        return Err(format!("image size {s:?}: each side must be 1..=8192"));
    }
    Ok((h, w))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn area_downscale_averages_blocks() {
        // 2x2 blocks of constant colour shrink to their colour exactly.
        let (h, w) = (4, 4);
        let mut img = vec![0u8; h * w * 3];
        for y in 0..h {
            for x in 0..w {
                let v = if (y / 2 + x / 2) % 2 == 0 { 200 } else { 10 };
                img[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&[v, v / 2, 3]);
            }
        }
        let mut out = Vec::new();
        Resizer::new((h, w), (2, 2)).resize_into(&img, &mut out);
        assert_eq!(out, vec![200, 100, 3, 10, 5, 3, 10, 5, 3, 200, 100, 3]);
    }

    #[test]
    fn jpeg_roundtrip_is_close_and_keeps_channel_order() {
        let (h, w) = (16, 24);
        let mut img = vec![0u8; h * w * 3];
        for px in img.chunks_mut(3) {
            px.copy_from_slice(&[220, 40, 90]);
        }
        let jpg = encode_jpeg(&img, h, w, 90);
        let mut padded = jpg.clone();
        padded.extend(std::iter::repeat_n(0u8, 37)); // ALOHA zero-pads every frame
        let (dh, dw, back) = decode_jpeg(&padded).unwrap();
        assert_eq!((dh, dw), (h, w));
        for (a, b) in img.iter().zip(&back) {
            assert!((*a as i32 - *b as i32).abs() <= 4, "{a} vs {b}");
        }
    }

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("128x96").unwrap(), (128, 96));
        assert!(parse_size("128").is_err());
        assert!(parse_size("0x5").is_err());
    }
}
