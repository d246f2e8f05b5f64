//! Image codecs and resampling: JPEG decode/encode (ALOHA's compressed variant), PNG encode
//! (LeRobot image features) and area resampling to `--image-size`.

use crate::error::Invalid;
use jpeg_encoder::{ColorType, Encoder, SamplingFactor};
use zune_core::bytestream::ZCursor;
use zune_core::colorspace::ColorSpace;
use zune_core::options::DecoderOptions;
use zune_jpeg::JpegDecoder;

mod jpeg_planes;

/// JPEG quality ALOHA's recorders use (`cv2.IMWRITE_JPEG_QUALITY, 50`).
pub const ALOHA_JPEG_QUALITY: u8 = 50;

/// Decode one JPEG frame into an HWC buffer in standard **RGB** order (the decoder's SIMD path).
/// ALOHA recorders hand arrays to `cv2.imencode`, which takes them as BGR, so the array *as
/// recorded* is this buffer with channels 0 and 2 swapped: `cv2.imdecode` returns that, and so
/// does the ALOHA reader (it swaps while resampling, see [`Resizer::with_swap`]).
/// Trailing zero padding after the EOI marker is ignored.
pub fn decode_jpeg(buf: &[u8]) -> Result<(usize, usize, Vec<u8>), Invalid> {
    let mut out = Vec::new();
    let (h, w) = decode_jpeg_into(buf, &mut out)?;
    Ok((h, w, out))
}

/// `(height, width)` from a JPEG's frame header, without decoding it.
pub fn jpeg_size(buf: &[u8]) -> Result<(usize, usize), Invalid> {
    let mut dec = JpegDecoder::new(ZCursor::new(buf));
    dec.decode_headers()
        .map_err(|e| format!("JPEG header unreadable: {e:?}"))?;
    let info = dec.info().ok_or("JPEG has no frame header")?;
    Ok((info.height as usize, info.width as usize))
}

/// [`decode_jpeg`] into a reusable buffer (resized to fit); returns `(height, width)`.
pub fn decode_jpeg_into(buf: &[u8], out: &mut Vec<u8>) -> Result<(usize, usize), Invalid> {
    let options = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::RGB);
    let mut dec = JpegDecoder::new_with_options(ZCursor::new(buf), options);
    dec.decode_headers()
        .map_err(|e| format!("JPEG decode failed: {e:?}"))?;
    let info = dec.info().ok_or("JPEG has no frame header")?;
    let (w, h) = (info.width as usize, info.height as usize);
    let size = dec.output_buffer_size().ok_or("JPEG has no frame header")?;
    if size != w * h * 3 {
        return Err(format!("JPEG decodes to {size} bytes, expected {h}x{w}x3").into());
    }
    out.resize(size, 0);
    dec.decode_into(out)
        .map_err(|e| format!("JPEG decode failed: {e:?}"))?;
    Ok((h, w))
}

/// Per-thread state that turns source frames into `dst`-size HWC frames, reusing the full-size
/// decode buffer and the resampler of the last source size frame after frame. (A full-size
/// frame is larger than the allocator's mmap threshold, so a fresh buffer per frame costs a
/// map, page faults and zeroing each time; the resampler's weights cost as much to build as a
/// small frame to resample.)
pub struct FrameResampler {
    dst: (usize, usize),
    swap_rb: bool,
    full: Vec<u8>,
    resizer: Option<Resizer>,
    planes: jpeg_planes::JpegPlanes,
}

impl FrameResampler {
    /// Frames out at `dst`; `swap_rb` swaps channels 0 and 2 on the way (RGB ↔ BGR).
    pub fn new(dst: (usize, usize), swap_rb: bool) -> Self {
        FrameResampler {
            dst,
            swap_rb,
            full: Vec::new(),
            resizer: None,
            planes: jpeg_planes::JpegPlanes::new(dst),
        }
    }

    /// Resample an HWC RGB `frame` of size `src` and append it to `out`.
    pub fn resize(&mut self, frame: &[u8], src: (usize, usize), out: &mut Vec<u8>) {
        let (dst, swap) = (self.dst, self.swap_rb);
        cached(&mut self.resizer, src, dst, swap).resize_into(frame, out);
    }

    /// Run `decode` (which fills a buffer with an HWC RGB frame and returns its size), then
    /// resample the frame and append it to `out`; returns the source size.
    pub fn decode_with(
        &mut self,
        decode: impl FnOnce(&mut Vec<u8>) -> Result<(usize, usize), Invalid>,
        out: &mut Vec<u8>,
    ) -> Result<(usize, usize), Invalid> {
        let src = decode(&mut self.full)?;
        if self.full.len() != src.0 * src.1 * 3 {
            return Err(format!(
                "decoded {} bytes for a {}x{} RGB frame",
                self.full.len(),
                src.0,
                src.1
            )
            .into());
        }
        let (dst, swap) = (self.dst, self.swap_rb);
        cached(&mut self.resizer, src, dst, swap).resize_into(&self.full, out);
        Ok(src)
    }

    /// Decode a JPEG (see [`decode_jpeg`]), resample it and append it to `out`; returns the
    /// source size.
    ///
    /// Frames at least 1.5× larger than the output on both axes (baseline, grayscale or
    /// YCbCr with sampling factors ≤ 2) are decoded to their component planes and shrunk
    /// before colour conversion (see `jpeg_planes`): within ±2 of OpenCV's
    /// `cv2.resize(cv2.imdecode(…), INTER_AREA)`. Others, or every frame with
    /// `MOMO_JPEG_FULL=1` in the environment, are decoded in full and resampled as RGB.
    pub fn jpeg(&mut self, buf: &[u8], out: &mut Vec<u8>) -> Result<(usize, usize), Invalid> {
        if !full_decode_forced()
            && let Some(src) = self.planes.decode(buf, self.swap_rb, out)?
        {
            return Ok(src);
        }
        self.decode_with(|b| decode_jpeg_into(buf, b), out)
    }

    /// The planes path alone, for benchmarks: `Ok(None)` where it does not apply (see
    /// [`FrameResampler::jpeg`]).
    pub fn jpeg_planes(
        &mut self,
        buf: &[u8],
        out: &mut Vec<u8>,
    ) -> Result<Option<(usize, usize)>, Invalid> {
        self.planes.decode(buf, self.swap_rb, out)
    }

    /// The full decode and RGB resampler alone (what `MOMO_JPEG_FULL=1` forces), for
    /// benchmarks.
    pub fn jpeg_full(&mut self, buf: &[u8], out: &mut Vec<u8>) -> Result<(usize, usize), Invalid> {
        self.decode_with(|b| decode_jpeg_into(buf, b), out)
    }
}

/// Entropy-decode a JPEG and nothing more (`Ok(false)` for frames other than one-scan
/// baseline grayscale / YCbCr): the floor under any decode, for benchmarks.
pub fn jpeg_entropy_only(buf: &[u8]) -> Result<bool, Invalid> {
    jpeg_planes::entropy_only(buf)
}

/// Whether `MOMO_JPEG_FULL=1` asks for every JPEG frame to be decoded in full (read once).
fn full_decode_forced() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| std::env::var_os("MOMO_JPEG_FULL").is_some_and(|v| v == "1"))
}

thread_local! {
    /// Each thread's resampler, kept from frame to frame and episode to episode.
    static RESAMPLER: std::cell::RefCell<Option<FrameResampler>> =
        const { std::cell::RefCell::new(None) };
}

/// Run `f` with this thread's [`FrameResampler`] for `dst` / `swap_rb` (made anew only when
/// those change), so every decoding thread reuses one set of buffers whatever splits the
/// parallel iterators make. `f` must not call back into this function.
pub fn with_resampler<R>(
    dst: (usize, usize),
    swap_rb: bool,
    f: impl FnOnce(&mut FrameResampler) -> R,
) -> R {
    RESAMPLER.with_borrow_mut(|slot| {
        if slot
            .as_ref()
            .is_none_or(|r| r.dst != dst || r.swap_rb != swap_rb)
        {
            *slot = Some(FrameResampler::new(dst, swap_rb));
        }
        f(slot.as_mut().expect("just set"))
    })
}

/// The resampler in `slot` if it is for `src → dst`, else a new one put there.
fn cached(
    slot: &mut Option<Resizer>,
    src: (usize, usize),
    dst: (usize, usize),
    swap: bool,
) -> &mut Resizer {
    if slot
        .as_ref()
        .is_none_or(|r| r.src != src || r.dst != dst || r.swap_rb != swap)
    {
        *slot = Some(Resizer::with_swap(src, dst, swap));
    }
    slot.as_mut().expect("just set")
}

/// Encode an HWC 3-channel frame the way `cv2.imencode('.jpg', img, [QUALITY, q])` does:
/// the array is taken as BGR, 4:2:0 chroma subsampling. Deterministic bytes.
pub fn encode_jpeg(frame: &[u8], height: usize, width: usize, quality: u8) -> Vec<u8> {
    encode_jpeg_as(frame, height, width, quality, ColorType::Bgr)
}

/// Encode an HWC RGB frame as a standard JPEG (what a ROS `CompressedImage` carries: decoders
/// return the RGB pixels), 4:2:0. Deterministic bytes.
pub fn encode_jpeg_rgb(frame: &[u8], height: usize, width: usize, quality: u8) -> Vec<u8> {
    encode_jpeg_as(frame, height, width, quality, ColorType::Rgb)
}

fn encode_jpeg_as(frame: &[u8], height: usize, width: usize, quality: u8, c: ColorType) -> Vec<u8> {
    let mut out = Vec::with_capacity(height * width / 4);
    let mut enc = Encoder::new(&mut out, quality);
    enc.set_sampling_factor(SamplingFactor::F_2_2);
    enc.encode(frame, width as u16, height as u16, c)
        .expect("in-memory JPEG encoding of a well-formed frame cannot fail");
    out
}

/// Encode an HWC RGB frame as PNG (fast deflate; lossless, deterministic). One Paeth filter
/// for every row: as small as adaptive filtering on camera frames (+1 %) and 17 % faster.
pub fn encode_png(frame: &[u8], height: usize, width: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(frame.len() / 2);
    {
        let mut enc = png::Encoder::new(&mut out, width as u32, height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        enc.set_filter(png::Filter::Paeth);
        let mut w = enc
            .write_header()
            .expect("PNG header into a Vec cannot fail");
        w.write_image_data(frame)
            .expect("PNG data of the declared size into a Vec cannot fail");
    }
    out
}

/// Fixed-point scale of the per-axis weights: each output's weights sum to exactly this.
const WEIGHT_ONE: u32 = 256;

/// Precomputed source spans and fixed-point weights for one axis of a resample, flattened.
struct AxisWeights {
    /// Per output index: first source index, number of taps, offset into `weights`.
    taps: Vec<(usize, usize, usize)>,
    weights: Vec<u16>,
}

impl AxisWeights {
    /// Area (box) weights when shrinking, like OpenCV's INTER_AREA; linear when enlarging.
    /// Weights are quantized to 1/256 and each output's weights sum to exactly 256, so a
    /// constant image stays constant and the two passes fit 16- and 32-bit integers.
    fn new(src: usize, dst: usize) -> Self {
        let scale = src as f64 / dst as f64;
        let mut taps = Vec::with_capacity(dst);
        let mut weights = Vec::new();
        for o in 0..dst {
            let mut w: Vec<f64> = Vec::new();
            let first;
            if scale >= 1.0 {
                let lo = o as f64 * scale;
                let hi = lo + scale;
                first = lo.floor() as usize;
                let last = (hi.ceil() as usize).min(src);
                for i in first..last {
                    let a = (i as f64).max(lo);
                    let b = ((i + 1) as f64).min(hi);
                    w.push((b - a).max(0.0) / scale);
                }
            } else {
                let x = ((o as f64 + 0.5) * scale - 0.5).clamp(0.0, (src - 1) as f64);
                first = x.floor() as usize;
                let f = x - first as f64;
                w.push(1.0 - f);
                if first + 1 < src {
                    w.push(f);
                }
            }
            let q: Vec<u16> = fixed_point(&w, WEIGHT_ONE).map(|v| v as u16).collect();
            taps.push((first, q.len(), weights.len()));
            weights.extend(q);
        }
        AxisWeights { taps, weights }
    }
}

/// `weights` in fixed point, `one` standing for their sum: the running sum is rounded, not
/// each weight, so every weight stays ≥ 0 and they add up to exactly `one` whatever the tap
/// count (rounding each one and putting the remainder on one tap goes negative past ~36 taps,
/// where 1/scale rounds up). Shared by the RGB resampler and `jpeg_planes`.
fn fixed_point(weights: &[f64], one: u32) -> impl Iterator<Item = u32> + '_ {
    let total: f64 = weights.iter().sum();
    let (mut run, mut prev) = (0.0, 0u32);
    weights.iter().enumerate().map(move |(i, v)| {
        run += v;
        let at = if i + 1 == weights.len() {
            one
        } else {
            ((run / total * f64::from(one)).round() as u32).min(one)
        };
        let w = at - prev;
        prev = at;
        w
    })
}

/// Horizontal weights padded to one tap count per output, so the inner loop has a fixed trip
/// count the compiler unrolls (the padding taps weigh zero and read zeroed slack).
struct PaddedAxis {
    taps: usize,
    first: Vec<usize>,
    weights: Vec<u16>,
    /// Per output, per pair of taps `(k, k + 1)`: `[w_k, w_k1]` three times, then two zeros,
    /// the multiplier of one `pmaddwd` over `[r_k, r_k1, g_k, g_k1, b_k, b_k1, _, _]`.
    pairs: Vec<[i16; 8]>,
    npairs: usize,
}

impl PaddedAxis {
    fn of(a: &AxisWeights) -> Self {
        let taps = a.taps.iter().map(|t| t.1).max().unwrap_or(1).max(1);
        let mut weights = vec![0u16; a.taps.len() * taps];
        for (o, &(_, n, at)) in a.taps.iter().enumerate() {
            weights[o * taps..o * taps + n].copy_from_slice(&a.weights[at..at + n]);
        }
        let npairs = taps.div_ceil(2);
        let mut pairs = Vec::with_capacity(a.taps.len() * npairs);
        for o in 0..a.taps.len() {
            for p in 0..npairs {
                let w = |k: usize| {
                    if k < taps {
                        weights[o * taps + k] as i16
                    } else {
                        0
                    }
                };
                let (x, y) = (w(2 * p), w(2 * p + 1));
                pairs.push([x, y, x, y, x, y, 0, 0]);
            }
        }
        PaddedAxis {
            taps,
            first: a.taps.iter().map(|t| t.0).collect(),
            weights,
            pairs,
            npairs,
        }
    }

    /// Zeroed elements a filtered row needs past its end: the padding taps of the last
    /// outputs, and the SIMD path's 8-lane loads.
    fn slack(&self) -> usize {
        2 * self.npairs * 3 + 8
    }
}

/// A reusable resampler from one `h × w` size to another (3 channels, HWC, uint8) that can
/// also swap the first and third channel on the way (RGB ↔ BGR) at no extra cost.
pub struct Resizer {
    src: (usize, usize),
    dst: (usize, usize),
    rows: AxisWeights,
    cols: PaddedAxis,
    swap_rb: bool,
    scratch: Vec<u16>,
    simd: bool,
}

impl Resizer {
    pub fn new(src: (usize, usize), dst: (usize, usize)) -> Self {
        Self::with_swap(src, dst, false)
    }

    /// A resampler that also swaps channels 0 and 2.
    pub fn with_swap(src: (usize, usize), dst: (usize, usize), swap_rb: bool) -> Self {
        Resizer {
            src,
            dst,
            rows: AxisWeights::new(src.0, dst.0),
            cols: PaddedAxis::of(&AxisWeights::new(src.1, dst.1)),
            swap_rb,
            scratch: Vec::new(),
            #[cfg(target_arch = "x86_64")]
            simd: std::arch::is_x86_feature_detected!("ssse3"),
            #[cfg(not(target_arch = "x86_64"))]
            simd: false,
        }
    }

    /// Resample `frame` (src size) and append the result (dst size) to `out`.
    pub fn resize_into(&mut self, frame: &[u8], out: &mut Vec<u8>) {
        let (sh, sw) = self.src;
        let (dh, dw) = self.dst;
        debug_assert_eq!(frame.len(), sh * sw * 3);
        let (c0, c2) = if self.swap_rb { (2, 0) } else { (0, 2) };
        if self.src == self.dst {
            out.reserve(frame.len());
            for px in frame.chunks_exact(3) {
                out.extend_from_slice(&[px[c0], px[1], px[c2]]);
            }
            return;
        }
        // Vertical pass first over whole rows (16-bit lanes: 255 × 256 fits), then the
        // horizontal pass per output row in 32 bits; rounding once at the end.
        let row_len = sw * 3;
        let slack = self.cols.slack();
        self.scratch.clear();
        self.scratch.resize(row_len + slack, 0);
        out.reserve(dh * dw * 3);
        for &(first, n, at) in &self.rows.taps {
            let acc = &mut self.scratch[..row_len];
            let weights = &self.rows.weights[at..at + n];
            let rows = &frame[first * row_len..(first + n) * row_len];
            vertical_pass(acc, weights, rows, row_len);
            let base = out.len();
            out.resize(base + dw * 3, 0);
            let dst_row = &mut out[base..];
            let acc = &self.scratch[..];
            #[cfg(target_arch = "x86_64")]
            if self.simd {
                // SAFETY: the CPU has SSSE3 (checked at construction); `acc` carries the slack.
                unsafe { horizontal_pass_ssse3(acc, &self.cols, dst_row, self.swap_rb) };
                continue;
            }
            let order = [c0, 1, c2];
            match self.cols.taps {
                1 => horizontal_pass::<1>(acc, &self.cols, dst_row, order),
                2 => horizontal_pass::<2>(acc, &self.cols, dst_row, order),
                3 => horizontal_pass::<3>(acc, &self.cols, dst_row, order),
                4 => horizontal_pass::<4>(acc, &self.cols, dst_row, order),
                5 => horizontal_pass::<5>(acc, &self.cols, dst_row, order),
                6 => horizontal_pass::<6>(acc, &self.cols, dst_row, order),
                7 => horizontal_pass::<7>(acc, &self.cols, dst_row, order),
                8 => horizontal_pass::<8>(acc, &self.cols, dst_row, order),
                _ => horizontal_pass_any(acc, &self.cols, dst_row, order),
            }
        }
    }
}

/// One output row from a vertically filtered row `acc` (with `T * 3` zeroed slack at its end).
fn horizontal_pass<const T: usize>(
    acc: &[u16],
    cols: &PaddedAxis,
    dst: &mut [u8],
    order: [usize; 3],
) {
    let ws = cols.weights.chunks_exact(T);
    for ((o, &first), w) in dst.chunks_exact_mut(3).zip(&cols.first).zip(ws) {
        let src = &acc[first * 3..first * 3 + 3 * T];
        let mut px = [0u32; 3];
        for k in 0..T {
            let wk = w[k] as u32;
            px[0] += wk * src[k * 3] as u32;
            px[1] += wk * src[k * 3 + 1] as u32;
            px[2] += wk * src[k * 3 + 2] as u32;
        }
        store(o, px, order);
    }
}

/// [`horizontal_pass`] with one `pmaddwd` per pair of taps and output pixel. The lanes are
/// signed, so the filtered values (≤ 255 · 256) go in offset by −32768; as every output's
/// weights sum to exactly 256 the offset comes out as −32768 · 256 and is added back: the
/// same integers as the scalar passes, bit for bit.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "ssse3")]
unsafe fn horizontal_pass_ssse3(acc: &[u16], cols: &PaddedAxis, dst: &mut [u8], swap: bool) {
    use std::arch::x86_64::*;
    let np = cols.npairs;
    let last_first = cols.first.last().copied().unwrap_or(0);
    assert!(
        acc.len() >= last_first * 3 + 2 * np * 3 + 8,
        "filtered row without its slack"
    );
    // [r_k, r_k1, g_k, g_k1, b_k, b_k1, 0, 0] from [r_k, g_k, b_k, r_k1, g_k1, b_k1, …]
    let gather = _mm_setr_epi8(0, 1, 6, 7, 2, 3, 8, 9, 4, 5, 10, 11, -1, -1, -1, -1);
    let offset = _mm_set1_epi16(i16::MIN);
    let round = _mm_set1_epi32((32768 * WEIGHT_ONE as i32) + (1 << 15));
    // bytes 0, 4, 8 of the three 32-bit results, in output order
    let pack = if swap {
        _mm_setr_epi8(8, 4, 0, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1)
    } else {
        _mm_setr_epi8(0, 4, 8, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1)
    };
    let base = acc.as_ptr();
    for (o, (px, &first)) in dst.chunks_exact_mut(3).zip(&cols.first).enumerate() {
        let mut sum = round;
        for p in 0..np {
            // SAFETY: lanes up to (first + 2·np)·3 + 8 ≤ acc.len(), asserted above.
            let v = unsafe { _mm_loadu_si128(base.add((first + 2 * p) * 3) as *const __m128i) };
            let v = _mm_shuffle_epi8(_mm_xor_si128(v, offset), gather);
            let w = unsafe { _mm_loadu_si128(cols.pairs[o * np + p].as_ptr() as *const __m128i) };
            sum = _mm_add_epi32(sum, _mm_madd_epi16(v, w));
        }
        let bytes = _mm_shuffle_epi8(_mm_srli_epi32(sum, 16), pack);
        let b = _mm_cvtsi128_si32(bytes).to_le_bytes();
        px.copy_from_slice(&b[..3]);
    }
}

/// [`horizontal_pass`] for any tap count (large shrink factors).
fn horizontal_pass_any(acc: &[u16], cols: &PaddedAxis, dst: &mut [u8], order: [usize; 3]) {
    let ws = cols.weights.chunks_exact(cols.taps);
    for ((o, &first), w) in dst.chunks_exact_mut(3).zip(&cols.first).zip(ws) {
        let src = &acc[first * 3..(first + cols.taps) * 3];
        let mut px = [0u32; 3];
        for (s, &wk) in src.chunks_exact(3).zip(w) {
            px[0] += wk as u32 * s[0] as u32;
            px[1] += wk as u32 * s[1] as u32;
            px[2] += wk as u32 * s[2] as u32;
        }
        store(o, px, order);
    }
}

#[inline(always)]
fn store(o: &mut [u8], px: [u32; 3], order: [usize; 3]) {
    let q = |v: u32| ((v + (1 << 15)) >> 16).min(255) as u8;
    o[0] = q(px[order[0]]);
    o[1] = q(px[order[1]]);
    o[2] = q(px[order[2]]);
}

/// `acc[i] = Σ_k weights[k] · rows[k][i]` in 16-bit lanes. Integer math, so the AVX2 build of
/// the same loop gives bit-identical results to the baseline one.
fn vertical_pass(acc: &mut [u16], weights: &[u16], rows: &[u8], row_len: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            unsafe { vertical_pass_avx2(acc, weights, rows, row_len) };
            return;
        }
    }
    vertical_pass_generic(acc, weights, rows, row_len)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn vertical_pass_avx2(acc: &mut [u16], weights: &[u16], rows: &[u8], row_len: usize) {
    vertical_pass_generic(acc, weights, rows, row_len)
}

#[inline(always)]
fn vertical_pass_generic(acc: &mut [u16], weights: &[u16], rows: &[u8], row_len: usize) {
    acc.fill(0);
    for (k, &w) in weights.iter().enumerate() {
        let row = &rows[k * row_len..(k + 1) * row_len];
        for (a, v) in acc.iter_mut().zip(row) {
            *a = a.wrapping_add(w.wrapping_mul(*v as u16));
        }
    }
}

/// Parse `HxW` (e.g. `128x128`).
pub fn parse_size(s: &str) -> Result<(usize, usize), Invalid> {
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
        return Err(format!("image size {s:?}: each side must be 1..=8192").into());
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
        let (dh, dw, rgb) = decode_jpeg(&padded).unwrap();
        assert_eq!((dh, dw), (h, w));
        let mut back = Vec::new();
        Resizer::with_swap((h, w), (h, w), true).resize_into(&rgb, &mut back);
        for (a, b) in img.iter().zip(&back) {
            assert!((*a as i32 - *b as i32).abs() <= 4, "{a} vs {b}");
        }
    }

    /// The two-pass resampler without padding or unrolling: what the fast paths must equal.
    fn reference_resize(
        src: (usize, usize),
        dst: (usize, usize),
        swap: bool,
        img: &[u8],
    ) -> Vec<u8> {
        let (rows, cols) = (
            AxisWeights::new(src.0, dst.0),
            AxisWeights::new(src.1, dst.1),
        );
        let (c0, c2) = if swap { (2, 0) } else { (0, 2) };
        let mut out = Vec::new();
        for &(first, n, at) in &rows.taps {
            let mut acc = vec![0u16; src.1 * 3];
            for k in 0..n {
                for (i, a) in acc.iter_mut().enumerate() {
                    *a += rows.weights[at + k] * img[(first + k) * src.1 * 3 + i] as u16;
                }
            }
            for &(cf, cn, cat) in &cols.taps {
                let mut px = [0u32; 3];
                for k in 0..cn {
                    for (c, p) in px.iter_mut().enumerate() {
                        *p += cols.weights[cat + k] as u32 * acc[(cf + k) * 3 + c] as u32;
                    }
                }
                let q = |v: u32| ((v + (1 << 15)) >> 16).min(255) as u8;
                out.extend([q(px[c0]), q(px[1]), q(px[c2])]);
            }
        }
        out
    }

    #[test]
    fn fast_resize_paths_equal_the_reference() {
        let mut rng = crate::rng::Rng::new(7);
        let cases = [
            ((480, 640), (128, 128)),
            ((37, 53), (11, 7)),
            ((10, 10), (23, 17)),
            ((9, 300), (4, 11)),
            ((240, 320), (240, 160)),
            ((5, 7), (5, 7)),
            ((64, 640), (3, 17)),
        ];
        for (src, dst) in cases {
            let img: Vec<u8> = (0..src.0 * src.1 * 3)
                .map(|_| (rng.next_u64() >> 56) as u8)
                .collect();
            for (swap, simd) in [(false, true), (true, true), (false, false), (true, false)] {
                let mut out = Vec::new();
                let mut r = Resizer::with_swap(src, dst, swap);
                r.simd &= simd;
                r.resize_into(&img, &mut out);
                let want = if src == dst {
                    img.chunks_exact(3)
                        .flat_map(|p| {
                            if swap {
                                [p[2], p[1], p[0]]
                            } else {
                                [p[0], p[1], p[2]]
                            }
                        })
                        .collect()
                } else {
                    reference_resize(src, dst, swap, &img)
                };
                assert_eq!(out, want, "{src:?} -> {dst:?} swap {swap} simd {simd}");
            }
        }
    }

    #[test]
    fn axis_weights_are_whole_for_every_factor() {
        for (src, dst) in [
            (640, 128),
            (480, 128),
            (640, 17),
            (4096, 3),
            (1000, 1),
            (7, 3),
            (3, 7),
            (1, 5),
        ] {
            let a = AxisWeights::new(src, dst);
            assert_eq!(a.taps.len(), dst);
            for &(first, n, at) in &a.taps {
                let sum: u32 = a.weights[at..at + n].iter().map(|w| *w as u32).sum();
                assert_eq!(sum, WEIGHT_ONE, "{src} -> {dst}");
                assert!(first + n <= src);
            }
        }
    }

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("128x96").unwrap(), (128, 96));
        assert!(parse_size("128").is_err());
        assert!(parse_size("0x5").is_err());
    }
}
