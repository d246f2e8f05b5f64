//! The JPEG shrink: a frame decoded to its component planes at their own sampling (chroma is
//! never upsampled), each plane area-averaged to the output grid, and only the output pixels
//! colour-converted.
//!
//! Why: shrinking a 480×640 frame to 128×128 throws away 18 of every 19 pixels, yet a full
//! decode upsamples chroma and colour-converts all of them, and the RGB resampler then reads
//! three bytes of each. Here the entropy decoder hands each dequantized block to a sink that
//! runs the decoder's own integer IDCT (or, for the DC-only blocks most frames are made of,
//! fills the block), so the planes hold exactly the samples a full decode would; area averaging
//! (the coverage `cv2.resize(…, INTER_AREA)` uses) is linear, and so are the decoder's ¾/¼
//! "fancy" chroma upsampling and the colour conversion, so the upsampling folds into the
//! chroma planes' weights and the conversion commutes with the averaging. The one thing that
//! does not commute is the conversion's clamp to 0..=255: MCUs whose colours may leave the
//! range (bounded from their blocks' sample ranges, then from their exact samples) have
//! `clamp(rgb) − rgb` computed per pixel, as a decoder would clamp it, and added back. Hence
//! an accuracy contract (every channel within ±2 of OpenCV's
//! `cv2.resize(cv2.imdecode(…), INTER_AREA)`, `tests/python/test_jpeg_resize.py`) instead of
//! bit-equality with a full decode. The planes are averaged in fixed point down the rows (a
//! pair of rows per `pmaddwd`) and in f32 across, eight output rows at a time; every sum runs
//! in one fixed order, so the AVX2 and portable builds give the same bytes. A plane whose blocks
//! are mostly flat (smooth frames are mostly DC-only blocks) is shrunk instead as a grid of one
//! sample per block plus the detail of the few blocks that have any.
//!
//! This is the camera path's default ([`super::FrameResampler::jpeg`]); frames it does not
//! take (see [`JpegPlanes::decode`]) are decoded in full.

use crate::error::Invalid;
use zune_core::bytestream::ZCursor;
use zune_core::options::DecoderOptions;
use zune_jpeg::JpegDecoder;
use zune_jpeg::blocks::{BlockLayout, BlockSink, Idct};

/// One in the fixed-point weights of the pass down a plane (2¹⁴: a sample times a weight
/// fits `i16` lanes, their sums `i32`).
const FIXED_ONE: i32 = 1 << 14;

/// Most outputs one block row (column) may touch on this path.
const MAX_SPAN: usize = 12;

/// Reusable per-thread state: the planes and output accumulators of the last frame, and the
/// axis weights (kept while the frame layout stays the same).
pub(super) struct JpegPlanes {
    dst: (usize, usize),
    layout: Option<BlockLayout>,
    components: Vec<Component>,
    /// False when the layout cannot take this path (see [`MAX_SPAN`]).
    usable: bool,
    /// The decoder's IDCT.
    idct: Idct,
    /// Per RGB channel, `dst`-size sums of `clamp(rgb) − rgb` over pixels the colour
    /// conversion takes out of 0..=255 (see [`JpegPlanes::correct_gamut`]).
    correction: [Vec<f32>; 3],
    corrected: bool,
    /// Scratch of the resampling: eight output rows of a plane averaged down its rows, as
    /// fixed-point sums per row and then transposed.
    row_tmp: Vec<f32>,
    lines: [Vec<i32>; 8],
    /// Scratch of the gamut check, kept from MCU to MCU.
    scratch: GamutScratch,
}

/// Two (index, weight) taps of the decoder's chroma upsampling (see [`fancy`]).
type Taps2 = [(usize, f32); 2];

/// The gamut check's buffers, kept from MCU to MCU and frame to frame (see
/// [`JpegPlanes::correct_gamut`]).
#[derive(Default)]
struct GamutScratch {
    /// Per chroma component and block: the range of its samples and of its neighbours' that
    /// the upsampling blends in.
    near: [Ranges; 2],
    /// Per MCU of a row, per component (Y, Cb, Cr): the range of its blocks' samples.
    row: RowRanges,
    /// Per MCU of a row: whether those ranges may leave the gamut.
    flags: Vec<bool>,
    /// Per chroma component: its samples over the MCU with a margin, level shift removed.
    patches: [Vec<f32>; 2],
    /// Per chroma component: its upsampling taps per luma row and column of the MCU.
    taps: [(Vec<Taps2>, Vec<Taps2>); 2],
    /// Per chroma component: upsampled to the MCU's luma grid.
    up: [Vec<f32>; 2],
}

/// Smallest and largest samples of each of a grid's blocks, as two rows (for SIMD loops).
#[derive(Default)]
struct Ranges {
    lo: Vec<u8>,
    hi: Vec<u8>,
}

impl Ranges {
    /// How many blocks.
    fn blocks(&self) -> usize {
        self.lo.len()
    }

    #[inline(always)]
    fn set(&mut self, i: usize, [lo, hi]: [u8; 2]) {
        self.lo[i] = lo;
        self.hi[i] = hi;
    }

    /// Each block's range widened by its neighbours along the axes `(x, y)` that are set, into
    /// `out` (see [`dilate`]).
    fn dilate_into(&self, block_cols: usize, axes: (bool, bool), out: &mut Ranges) {
        dilate(&self.lo, block_cols, axes, &mut out.lo, u8::min);
        dilate(&self.hi, block_cols, axes, &mut out.hi, u8::max);
    }
}

/// Per component, per MCU of a row: the lowest and highest sample of its blocks.
#[derive(Default)]
struct RowRanges {
    lo: [Vec<u8>; 3],
    hi: [Vec<u8>; 3],
}

/// One component: its plane for this frame, its output, and how its samples map onto the
/// output grid.
struct Component {
    rows: Axis,
    cols: Axis,
    /// The samples of the coded grid (padding blocks included), block by block (row-major
    /// within a block, blocks row-major): a block's 64 samples are one cache line, written
    /// at once; see [`row_at`].
    plane: Vec<u8>,
    /// `dst.0 × dst.1` averages, level shift removed.
    acc: Vec<f32>,
    /// Per block (row-major, `block_cols` wide): its smallest and largest sample.
    range: Ranges,
    /// The blocks with detail (not all one sample), in decoding order.
    varied: Vec<u32>,
    /// Scratch: one sample per block, its smallest, as a plane (see [`Component::resample`]).
    base: Vec<u8>,
    block_cols: usize,
    h_samp: usize,
    v_samp: usize,
    /// Samples `(rows, cols)` holding image data, as the decoder counts them.
    coded: (usize, usize),
    /// Blocks delivered this frame (a frame is complete when every block came).
    got: usize,
}

/// One axis of a component: per output, the weights of the samples it averages, and of the
/// blocks (each block's samples' weights summed, for the blocks' flat base, see
/// [`Component::resample`]); and per block, the outputs it overlaps with its 8 samples'
/// weights (for the gamut correction and the blocks' detail).
struct Axis {
    samples: Weights,
    blocks: Weights,
    /// Per block: `(start, len)` into `entries`.
    spans: Vec<(usize, usize)>,
    entries: Vec<Tap>,
}

/// Per output of one axis, the weights of the inputs (samples, or whole blocks) it averages,
/// as the two passes of [`shrink`] read them.
struct Weights {
    /// Per output: its first input and how many it weighs.
    taps: Vec<(usize, usize)>,
    /// The weights padded to `pad` per output (zeros past an output's own) and scaled by
    /// 2⁻¹⁴, for the pass across the other axis's fixed-point sums.
    pad: usize,
    padded: Vec<f32>,
    /// The weights in fixed point for the pass down the plane: per output `(start, len)`
    /// into `pairs`, each the weights of two consecutive inputs in units of 2⁻¹⁴ (every
    /// output's add up to exactly 2¹⁴; the second of a last pair is 0 for an odd count).
    fixed: Vec<(usize, usize)>,
    pairs: Vec<[i16; 2]>,
    /// One past the last input any output's padded weights reach.
    reach: usize,
}

impl Weights {
    /// From each output's first input and dense weights (adding up to one).
    fn new(outputs: &[(usize, Vec<f64>)]) -> Self {
        let taps: Vec<(usize, usize)> = outputs.iter().map(|(f, w)| (*f, w.len())).collect();
        let pad = taps.iter().map(|t| t.1).max().unwrap_or(1).max(1);
        let mut padded = vec![0.0; outputs.len() * pad];
        let (mut fixed, mut pairs) = (Vec::with_capacity(outputs.len()), Vec::new());
        for ((_, dense), out) in outputs.iter().zip(padded.chunks_exact_mut(pad)) {
            for (p, &w) in out.iter_mut().zip(dense) {
                *p = w as f32 / FIXED_ONE as f32;
            }
            let q: Vec<i16> = super::fixed_point(dense, FIXED_ONE as u32)
                .map(|v| v as i16)
                .collect();
            fixed.push((pairs.len(), dense.len().div_ceil(2)));
            pairs.extend(q.chunks(2).map(|p| [p[0], p.get(1).copied().unwrap_or(0)]));
        }
        let reach = taps
            .iter()
            .map(|&(first, _)| first + pad)
            .max()
            .unwrap_or(0);
        Weights {
            taps,
            pad,
            padded,
            fixed,
            pairs,
            reach,
        }
    }

    /// One past the last input any output reads.
    fn extent(&self) -> usize {
        self.taps.iter().map(|&(f, n)| f + n).max().unwrap_or(0)
    }
}

/// One output a block overlaps: its index and the weights of the block's 8 samples.
struct Tap {
    out: usize,
    weights: [f32; 8],
}

impl Axis {
    /// The weights of one axis of a component sampled `factor` times more coarsely than the
    /// frame's `len` pixels (`samples` of them holding image data, in `blocks` blocks) onto
    /// `dst ≤ len` outputs: each output averages the pixels it covers (as `INTER_AREA`), and
    /// the pixels of a 2× subsampled axis take their chroma from the decoder's fancy
    /// upsampling (¾ of the nearer sample, ¼ of the next; the edge pixels their own sample),
    /// which is linear too and so folds into the same weights. Other factors replicate.
    fn new(len: usize, factor: usize, samples: usize, blocks: usize, dst: usize) -> Self {
        let scale = len as f64 / dst as f64;
        let last = samples.saturating_sub(1);
        // Pixel x's sample weights.
        let upsample = |x: usize| -> [(usize, f64); 2] {
            if factor != 2 {
                return [((x / factor).min(last), 1.0), (0, 0.0)];
            }
            let i = (x / 2).min(last);
            let near = if x.is_multiple_of(2) {
                i.checked_sub(1)
            } else {
                (i < last).then_some(i + 1)
            };
            match near {
                Some(j) => [(i, 0.75), (j, 0.25)],
                None => [(i, 1.0), (0, 0.0)],
            }
        };
        let (mut samples, mut block_sums) = (Vec::with_capacity(dst), Vec::with_capacity(dst));
        // Per block, per output it touches: the 8 sample weights.
        let mut per_block: Vec<Vec<(usize, [f64; 8])>> = vec![Vec::new(); blocks];
        for o in 0..dst {
            let (lo, hi) = (o as f64 * scale, (o + 1) as f64 * scale);
            let mut w: Vec<(usize, f64)> = Vec::new();
            for x in (lo.floor() as usize)..(hi.ceil() as usize).min(len) {
                let cover = (hi.min((x + 1) as f64) - lo.max(x as f64)).max(0.0) / scale;
                for (i, t) in upsample(x) {
                    if t == 0.0 || cover == 0.0 || i / 8 >= blocks {
                        continue;
                    }
                    match w.iter_mut().find(|e| e.0 == i) {
                        Some(e) => e.1 += cover * t,
                        None => w.push((i, cover * t)),
                    }
                }
            }
            let first = w.iter().map(|e| e.0).min().unwrap_or(0);
            let n = w.iter().map(|e| e.0 + 1 - first).max().unwrap_or(0);
            let mut dense = vec![0.0f64; n];
            let mut sums = vec![
                0.0f64;
                if n == 0 {
                    0
                } else {
                    (first + n - 1) / 8 + 1 - first / 8
                }
            ];
            for &(i, t) in &w {
                dense[i - first] += t;
                sums[i / 8 - first / 8] += t;
                let list = &mut per_block[i / 8];
                let at = match list.iter().position(|e| e.0 == o) {
                    Some(at) => at,
                    None => {
                        list.push((o, [0.0; 8]));
                        list.len() - 1
                    }
                };
                list[at].1[i % 8] += t;
            }
            samples.push((first, dense));
            block_sums.push((first / 8, sums));
        }
        let mut spans = Vec::with_capacity(blocks);
        let mut entries = Vec::new();
        for list in per_block {
            spans.push((entries.len(), list.len()));
            entries.extend(list.into_iter().map(|(out, w)| Tap {
                out,
                weights: w.map(|v| v as f32),
            }));
        }
        Axis {
            samples: Weights::new(&samples),
            blocks: Weights::new(&block_sums),
            spans,
            entries,
        }
    }

    fn of(&self, block: usize) -> &[Tap] {
        let (start, len) = self.spans.get(block).copied().unwrap_or((0, 0));
        &self.entries[start..start + len]
    }

    fn widest(&self) -> usize {
        self.spans.iter().map(|s| s.1).max().unwrap_or(0)
    }
}

impl JpegPlanes {
    pub(super) fn new(dst: (usize, usize)) -> Self {
        JpegPlanes {
            dst,
            layout: None,
            components: Vec::new(),
            usable: false,
            idct: Idct::new(&DecoderOptions::default()),
            correction: Default::default(),
            corrected: false,
            row_tmp: Vec::new(),
            lines: Default::default(),
            scratch: GamutScratch::default(),
        }
    }

    /// Decode `buf` to `dst` and append its HWC pixels (RGB, or BGR with `swap_rb`) to `out`;
    /// returns the source size. `Ok(None)` (with `out` untouched) when this path does not
    /// apply: the output is not at least 1.5× smaller on both axes, the frame is not baseline
    /// YCbCr or grayscale, or its data ends early. The caller then decodes it in full.
    pub(super) fn decode(
        &mut self,
        buf: &[u8],
        swap_rb: bool,
        out: &mut Vec<u8>,
    ) -> Result<Option<(usize, usize)>, Invalid> {
        let mut dec = JpegDecoder::new_with_options(ZCursor::new(buf), DecoderOptions::default());
        dec.decode_headers()
            .map_err(|e| format!("JPEG decode failed: {e:?}"))?;
        let info = dec.info().ok_or("JPEG has no frame header")?;
        let src = (info.height as usize, info.width as usize);
        let dst = self.dst;
        // Below a factor of 1.5 the decoder's own upsampling rounding shows and the full
        // decode costs little more: decode those in full.
        if 2 * src.0 < 3 * dst.0 || 2 * src.1 < 3 * dst.1 {
            return Ok(None);
        }
        let decoded = dec
            .decode_blocks(self)
            .map_err(|e| format!("JPEG decode failed: {e:?}"))?;
        if !decoded || !self.usable || self.components.iter().any(|c| c.got != c.range.blocks()) {
            return Ok(None);
        }
        self.finish(swap_rb, out);
        Ok(Some(src))
    }

    /// Everything after entropy decoding: the planes averaged into the output grid, the gamut
    /// correction, the conversion. Built for AVX2 too, used when the CPU has it: that doubles
    /// the SIMD width of its f32 loops and, without FMA, gives the same IEEE results.
    fn finish(&mut self, swap_rb: bool, out: &mut Vec<u8>) {
        #[cfg(target_arch = "x86_64")]
        {
            if use_avx2() {
                // SAFETY: the CPU supports AVX2, checked just above.
                unsafe { self.finish_avx2(swap_rb, out) };
                return;
            }
        }
        self.finish_generic(swap_rb, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn finish_avx2(&mut self, swap_rb: bool, out: &mut Vec<u8>) {
        self.finish_generic(swap_rb, out)
    }

    #[inline(always)]
    fn finish_generic(&mut self, swap_rb: bool, out: &mut Vec<u8>) {
        let dw = self.dst.1;
        for c in &mut self.components {
            c.resample(&mut self.row_tmp, &mut self.lines, dw);
        }
        if self.components.len() == 3 {
            self.correct_gamut();
        }
        let correction = self.corrected.then_some(&self.correction);
        convert(&self.components, correction, swap_rb, out);
    }
}

/// Whether to run the AVX2 builds of the f32 stages: the CPU has AVX2 (and a test has not
/// asked its thread for the baseline build).
#[cfg(target_arch = "x86_64")]
fn use_avx2() -> bool {
    #[cfg(test)]
    if tests::BASELINE.get() {
        return false;
    }
    std::arch::is_x86_feature_detected!("avx2")
}

/// Entropy-decode `buf` and nothing else (every block handed to a sink that drops it): the
/// part of any JPEG decode no output size can shrink. For benchmarks (`benches/jpeg_decode.rs`).
pub(super) fn entropy_only(buf: &[u8]) -> Result<bool, Invalid> {
    struct Drop;
    impl BlockSink for Drop {
        fn begin(&mut self, _: &BlockLayout) {}
        fn block(&mut self, _: usize, _: usize, _: usize, _: &mut [i32; 64], _: usize) {}
    }
    let mut dec = JpegDecoder::new_with_options(ZCursor::new(buf), DecoderOptions::default());
    dec.decode_blocks(&mut Drop)
        .map_err(|e| format!("JPEG decode failed: {e:?}").into())
}

impl Component {
    /// `acc = R · plane · Cᵀ − 128`. Where few blocks have detail (smooth frames are mostly
    /// flat, DC-only blocks), the plane is split into each block's flat base (its smallest
    /// sample) and the detail above it: the base is a grid of one sample per block, shrunk
    /// with the blocks' summed weights ([`Axis::blocks`], 1/64 of the work), and the detail
    /// of the blocks that have any is weighed into the outputs block by block ([`detail`]).
    /// Otherwise the whole plane is shrunk ([`shrink`]). Both are linear, so they agree to
    /// f32 rounding; which one runs depends on the frame alone.
    fn resample(&mut self, tmp: &mut Vec<f32>, lines: &mut [Vec<i32>; 8], dw: usize) {
        let blocks = self.range.blocks();
        #[cfg(test)]
        let dense = tests::DENSE.get();
        #[cfg(not(test))]
        let dense = false;
        if dense || self.varied.len() * SPARSE_RATIO > blocks {
            shrink(
                &self.plane,
                self.block_cols,
                (&self.rows.samples, &self.cols.samples),
                tmp,
                lines,
                &mut self.acc,
                dw,
            );
            return;
        }
        // The base grid, one sample per block, laid out as a plane is (block by block).
        let base_cols = self.block_cols.div_ceil(8);
        let base_rows = (blocks / self.block_cols.max(1)).div_ceil(8);
        self.base.clear();
        self.base.resize(base_rows * base_cols * 64, 0);
        for (by, lo) in self
            .range
            .lo
            .chunks_exact(self.block_cols.max(1))
            .enumerate()
        {
            let line = row_at(by, base_cols);
            for (b, lo) in lo.chunks(8).enumerate() {
                self.base[line + b * 64..][..lo.len()].copy_from_slice(lo);
            }
        }
        shrink(
            &self.base,
            base_cols,
            (&self.rows.blocks, &self.cols.blocks),
            tmp,
            lines,
            &mut self.acc,
            dw,
        );
        #[cfg(target_arch = "x86_64")]
        if use_avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { detail_avx2(self, dw) };
            return;
        }
        detail(self, dw);
    }
}

/// How much cheaper a block's share of [`shrink`]ing the whole plane is than weighing one
/// block's detail ([`detail`]): a plane takes the base and detail path when at most one block
/// in `SPARSE_RATIO` has detail. Measured: on the saturated test scenes of
/// `tests/python/test_jpeg_resize.py` (a fifth of the luma blocks with detail) both cost the
/// same; the synth camera frames (3–4 %) save a sixth of their time.
const SPARSE_RATIO: usize = 5;

/// Each block with detail (samples above its smallest) weighs that detail into the outputs,
/// in the order the blocks were decoded.
#[inline(always)]
fn detail(c: &mut Component, dw: usize) {
    for &i in &c.varied {
        let i = i as usize;
        let (by, bx) = (i / c.block_cols, i % c.block_cols);
        let block: &[u8; 64] = c.plane[i * 64..i * 64 + 64].try_into().expect("64 samples");
        weigh_detail(
            block,
            c.range.lo[i],
            c.rows.of(by),
            c.cols.of(bx),
            &mut c.acc,
            dw,
        );
    }
}

/// [`detail`] in AVX2: [`weigh_detail`]'s operations in the same order, eight lanes wide (a
/// compiler left to itself converts the samples two at a time).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn detail_avx2(c: &mut Component, dw: usize) {
    use std::arch::x86_64::*;
    let acc = &mut c.acc;
    for &i in &c.varied {
        let i = i as usize;
        let (by, bx) = (i / c.block_cols, i % c.block_cols);
        let block = &c.plane[i * 64..i * 64 + 64];
        let base = _mm256_set1_ps(f32::from(c.range.lo[i]));
        let p: [__m256; 8] = std::array::from_fn(|y| {
            // SAFETY: row y's 8 samples are within the block's 64.
            let v = unsafe { _mm_loadl_epi64(block.as_ptr().add(y * 8) as *const __m128i) };
            _mm256_sub_ps(_mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(v)), base)
        });
        let cols = c.cols.of(bx);
        for tr in c.rows.of(by) {
            let mut u = _mm256_setzero_ps();
            for (py, &w) in p.iter().zip(&tr.weights) {
                u = _mm256_add_ps(u, _mm256_mul_ps(_mm256_set1_ps(w), *py));
            }
            let row = &mut acc[tr.out * dw..];
            for tc in cols {
                // SAFETY: the tap's 8 weights.
                let m = _mm256_mul_ps(u, unsafe { _mm256_loadu_ps(tc.weights.as_ptr()) });
                let h = _mm_add_ps(_mm256_castps256_ps128(m), _mm256_extractf128_ps(m, 1));
                let q = _mm_add_ps(h, _mm_movehl_ps(h, h));
                let s = _mm_add_ss(q, _mm_shuffle_ps(q, q, 0b01));
                row[tc.out] += _mm_cvtss_f32(s);
            }
        }
    }
}

/// `acc[r][c] += Σ_y Σ_x w_r[y] · w_c[x] · (block[y][x] − base)`: down each row tap first
/// (eight lanes across the block), then across each column tap as a sum in a fixed tree (the
/// same in every build).
#[inline(always)]
fn weigh_detail(
    block: &[u8; 64],
    base: u8,
    rows: &[Tap],
    cols: &[Tap],
    acc: &mut [f32],
    dw: usize,
) {
    let base = f32::from(base);
    let p: [[f32; 8]; 8] =
        std::array::from_fn(|y| std::array::from_fn(|x| f32::from(block[y * 8 + x]) - base));
    for tr in rows {
        let mut u = [0f32; 8];
        for (py, &w) in p.iter().zip(&tr.weights) {
            for x in 0..8 {
                u[x] += w * py[x];
            }
        }
        let row = &mut acc[tr.out * dw..];
        for tc in cols {
            let m: [f32; 8] = std::array::from_fn(|x| u[x] * tc.weights[x]);
            let h: [f32; 4] = std::array::from_fn(|x| m[x] + m[x + 4]);
            let q = [h[0] + h[2], h[1] + h[3]];
            row[tc.out] += q[0] + q[1];
        }
    }
}

/// `acc = R · plane · Cᵀ − 128` for the `(R, C)` weights of a plane `block_cols` blocks wide,
/// separably, eight output rows at a time: down the plane for each (SIMD along the rows), the
/// eight results transposed into `tmp` so that each plane column's eight values are adjacent,
/// then each output column's taps across them (SIMD over the eight output rows). Every output
/// is a sum in tap order of separate multiplies and adds, so the AVX2 build and the portable
/// one give the same bits.
fn shrink(
    plane: &[u8],
    block_cols: usize,
    (rows, cols): (&Weights, &Weights),
    tmp: &mut Vec<f32>,
    lines: &mut [Vec<i32>; 8],
    acc: &mut [f32],
    dw: usize,
) {
    let dh = rows.taps.len();
    // Plane columns read, in whole lanes of 8 (the grid is whole blocks).
    let width = cols.extent().div_ceil(8) * 8;
    assert!(width <= block_cols * 8, "plane columns past the grid");
    tmp.clear();
    tmp.resize((width + cols.pad) * 8, 0.0);
    for r0 in (0..dh).step_by(8) {
        let n = (dh - r0).min(8);
        // The eight rows' taps (the last row repeated past the end).
        let taps: [Down<'_>; 8] = std::array::from_fn(|j| {
            let r = r0 + j.min(n - 1);
            let (first, len) = rows.taps[r];
            let (at, np) = rows.fixed[r];
            Down {
                first,
                len,
                pairs: &rows.pairs[at..at + np],
            }
        });
        #[cfg(target_arch = "x86_64")]
        if use_avx2() {
            // SAFETY: the CPU has AVX2; `down_avx2` checks its own bounds.
            unsafe { down_avx2(plane, block_cols, &taps, width, tmp, lines) };
        } else {
            down(plane, block_cols, &taps, width, tmp);
        }
        #[cfg(not(target_arch = "x86_64"))]
        down(plane, block_cols, &taps, width, tmp);
        let out = &mut acc[r0 * dw..(r0 + n) * dw];
        #[cfg(target_arch = "x86_64")]
        if use_avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { across_avx2(tmp, cols, out, dw) };
        } else {
            across(tmp, cols, out, dw);
        }
        #[cfg(not(target_arch = "x86_64"))]
        across(tmp, cols, out, dw);
    }
}

/// `out[j][c] = Σ_k w_ck · tmp[(first_c + k)·8 + j] − 128`: each output column's taps across
/// the eight transposed output rows of [`down`] (SIMD over the rows), for the `out.len() / dw`
/// rows there are.
#[inline(always)]
fn across(tmp: &[f32], cols: &Weights, out: &mut [f32], dw: usize) {
    across_from(tmp, cols, out, dw, 0)
}

/// [`across`] for the output columns from `from` on.
#[inline(always)]
fn across_from(tmp: &[f32], cols: &Weights, out: &mut [f32], dw: usize, from: usize) {
    let pad = cols.pad;
    for (c, (&(first, _), w)) in cols
        .taps
        .iter()
        .zip(cols.padded.chunks_exact(pad))
        .enumerate()
        .skip(from)
    {
        let t = &tmp[first * 8..(first + pad) * 8];
        let mut o = [0f32; 8];
        for (tk, &wk) in t.chunks_exact(8).zip(w) {
            for j in 0..8 {
                o[j] += wk * tk[j];
            }
        }
        for (row, &v) in out.chunks_exact_mut(dw).zip(&o) {
            row[c] = v - 128.0;
        }
    }
}

/// [`across`] in AVX2: the same sums, eight output columns at a time transposed in registers
/// to whole rows (a compiler left to itself stores each output on its own).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn across_avx2(tmp: &[f32], cols: &Weights, out: &mut [f32], dw: usize) {
    use std::arch::x86_64::*;
    let pad = cols.pad;
    let rows = out.len().checked_div(dw).unwrap_or(0);
    assert!(rows <= 8 && cols.taps.len() == dw && cols.padded.len() == dw * pad);
    assert!(cols.reach * 8 <= tmp.len(), "taps past the rows");
    let whole = dw / 8 * 8;
    let level = _mm256_set1_ps(128.0);
    for c0 in (0..whole).step_by(8) {
        let o: [__m256; 8] = std::array::from_fn(|k| {
            let c = c0 + k;
            let first = cols.taps[c].0;
            let w = &cols.padded[c * pad..(c + 1) * pad];
            let mut acc = _mm256_setzero_ps();
            for (kk, &wk) in w.iter().enumerate() {
                // SAFETY: (first + pad)·8 ≤ reach·8 ≤ tmp.len() (asserted above).
                let t = unsafe { _mm256_loadu_ps(tmp.as_ptr().add((first + kk) * 8)) };
                acc = _mm256_add_ps(acc, _mm256_mul_ps(_mm256_set1_ps(wk), t));
            }
            _mm256_sub_ps(acc, level)
        });
        // SAFETY: the CPU has AVX2 (this function's own feature).
        let r = unsafe { transpose8(o) };
        for (j, r) in r.iter().take(rows).enumerate() {
            // SAFETY: row j < rows holds dw ≥ c0 + 8 outputs.
            unsafe { _mm256_storeu_ps(out.as_mut_ptr().add(j * dw + c0), *r) };
        }
    }
    if whole < dw {
        across_from(tmp, cols, out, dw, whole);
    }
}

/// Where sample row `y` of a block-by-block plane `block_cols` blocks wide starts: the
/// row's 8 samples in its first block (those of block column `b` are `64 · b` further on).
#[inline(always)]
fn row_at(y: usize, block_cols: usize) -> usize {
    (y / 8) * block_cols * 64 + (y % 8) * 8
}

/// One output row's taps down a plane: its first sample row, how many rows, and their
/// fixed-point weights in pairs.
struct Down<'a> {
    first: usize,
    len: usize,
    pairs: &'a [[i16; 2]],
}

impl Down<'_> {
    /// The rows of pair `p` (the same row twice for the zero-weight end of an odd count).
    #[inline(always)]
    fn rows(&self, p: usize) -> (usize, usize) {
        let a = self.first + 2 * p;
        (a, if 2 * p + 1 < self.len { a + 1 } else { a })
    }
}

/// `tmp[x·8 + j] = Σ_k w_jk · plane[first_j + k][x]` (fixed point, exact in `i32`, stored
/// as `f32`) for the eight output rows `taps` and the plane columns `x < width` (a multiple
/// of 8).
fn down(plane: &[u8], block_cols: usize, taps: &[Down<'_>; 8], width: usize, tmp: &mut [f32]) {
    for xb in (0..width).step_by(8) {
        for (j, d) in taps.iter().enumerate() {
            let mut v = [0i32; 8];
            for (p, &[wa, wb]) in d.pairs.iter().enumerate() {
                let (ra, rb) = d.rows(p);
                let (a, b) = (
                    &plane[row_at(ra, block_cols) + xb * 8..][..8],
                    &plane[row_at(rb, block_cols) + xb * 8..][..8],
                );
                for i in 0..8 {
                    v[i] += i32::from(wa) * i32::from(a[i]) + i32::from(wb) * i32::from(b[i]);
                }
            }
            for (i, &vi) in v.iter().enumerate() {
                tmp[(xb + i) * 8 + j] = vi as f32;
            }
        }
    }
}

/// [`down`] in AVX2: each output row's sums along the whole row (a pair of plane rows per
/// `pmaddwd`, long loops without branches), then the eight rows transposed 8 × 8.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn down_avx2(
    plane: &[u8],
    block_cols: usize,
    taps: &[Down<'_>; 8],
    width: usize,
    tmp: &mut [f32],
    lines: &mut [Vec<i32>; 8],
) {
    use std::arch::x86_64::*;
    assert!(tmp.len() >= width * 8 && width.is_multiple_of(8) && width <= block_cols * 8);
    let base = plane.as_ptr();
    for (line, d) in lines.iter_mut().zip(taps) {
        assert!(
            (d.first + d.len).div_ceil(8) * block_cols * 64 <= plane.len(),
            "taps past the plane"
        );
        // Every output row has a pair at least, and the first one stores its products (the
        // line's old sums are never read), so the line is not cleared first.
        assert!(!d.pairs.is_empty(), "an output row without taps");
        line.resize(width, 0);
        let out = line.as_mut_ptr();
        for (p, &[wa, wb]) in d.pairs.iter().enumerate() {
            let (ra, rb) = d.rows(p);
            let (ra, rb) = (row_at(ra, block_cols), row_at(rb, block_cols));
            let w = _mm256_set1_epi32((i32::from(wb) << 16) | i32::from(wa as u16));
            for xb in (0..width).step_by(8) {
                // SAFETY: the rows are within the plane's block rows, xb + 8 ≤ width ≤ the
                // grid's columns (each 8 a block, 64 bytes on), and the line holds `width`
                // sums (asserted and sized above).
                unsafe {
                    let a = _mm_loadl_epi64(base.add(ra + xb * 8) as *const __m128i);
                    let b = _mm_loadl_epi64(base.add(rb + xb * 8) as *const __m128i);
                    // [a0, b0, a1, b1, …] as i16 against [wa, wb, wa, wb, …].
                    let ab = _mm256_cvtepu8_epi16(_mm_unpacklo_epi8(a, b));
                    let o = out.add(xb) as *mut __m256i;
                    let products = _mm256_madd_epi16(ab, w);
                    let sum = if p == 0 {
                        products
                    } else {
                        _mm256_add_epi32(_mm256_loadu_si256(o), products)
                    };
                    _mm256_storeu_si256(o, sum);
                }
            }
        }
    }
    for xb in (0..width).step_by(8) {
        // SAFETY: each line holds `width` sums and xb + 8 ≤ width.
        let v: [__m256; 8] = std::array::from_fn(|j| unsafe {
            _mm256_cvtepi32_ps(_mm256_loadu_si256(
                lines[j].as_ptr().add(xb) as *const __m256i
            ))
        });
        // Transpose: row j lane i → tmp[(xb + i)·8 + j].
        // SAFETY: the CPU has AVX2 (this function's own feature).
        let out = unsafe { transpose8(v) };
        for (i, r) in out.into_iter().enumerate() {
            // SAFETY: (xb + i)·8 + 8 ≤ width·8 ≤ tmp.len() (asserted).
            unsafe { _mm256_storeu_ps(tmp.as_mut_ptr().add((xb + i) * 8), r) };
        }
    }
}

/// The 8 × 8 transpose of eight vectors: lane `j` of vector `i` out is lane `i` of vector `j` in.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn transpose8(v: [std::arch::x86_64::__m256; 8]) -> [std::arch::x86_64::__m256; 8] {
    use std::arch::x86_64::*;
    let t0 = _mm256_unpacklo_ps(v[0], v[1]);
    let t1 = _mm256_unpackhi_ps(v[0], v[1]);
    let t2 = _mm256_unpacklo_ps(v[2], v[3]);
    let t3 = _mm256_unpackhi_ps(v[2], v[3]);
    let t4 = _mm256_unpacklo_ps(v[4], v[5]);
    let t5 = _mm256_unpackhi_ps(v[4], v[5]);
    let t6 = _mm256_unpacklo_ps(v[6], v[7]);
    let t7 = _mm256_unpackhi_ps(v[6], v[7]);
    let u0 = _mm256_shuffle_ps(t0, t2, 0b01_00_01_00);
    let u1 = _mm256_shuffle_ps(t0, t2, 0b11_10_11_10);
    let u2 = _mm256_shuffle_ps(t1, t3, 0b01_00_01_00);
    let u3 = _mm256_shuffle_ps(t1, t3, 0b11_10_11_10);
    let u4 = _mm256_shuffle_ps(t4, t6, 0b01_00_01_00);
    let u5 = _mm256_shuffle_ps(t4, t6, 0b11_10_11_10);
    let u6 = _mm256_shuffle_ps(t5, t7, 0b01_00_01_00);
    let u7 = _mm256_shuffle_ps(t5, t7, 0b11_10_11_10);
    [
        _mm256_permute2f128_ps(u0, u4, 0x20),
        _mm256_permute2f128_ps(u1, u5, 0x20),
        _mm256_permute2f128_ps(u2, u6, 0x20),
        _mm256_permute2f128_ps(u3, u7, 0x20),
        _mm256_permute2f128_ps(u0, u4, 0x31),
        _mm256_permute2f128_ps(u1, u5, 0x31),
        _mm256_permute2f128_ps(u2, u6, 0x31),
        _mm256_permute2f128_ps(u3, u7, 0x31),
    ]
}

impl BlockSink for JpegPlanes {
    fn begin(&mut self, layout: &BlockLayout) {
        if self.layout.as_ref() != Some(layout) {
            let dst = self.dst;
            self.components = layout
                .components
                .iter()
                .map(|c| {
                    // Image samples per axis (as the decoder counts them) and subsampling.
                    let (fx, fy) = (layout.h_max / c.h_samp, layout.v_max / c.v_samp);
                    let sw = (layout.width * c.h_samp).div_ceil(layout.h_max);
                    let sh = (layout.height * c.v_samp).div_ceil(layout.v_max);
                    let n = c.block_cols * c.block_rows;
                    Component {
                        rows: Axis::new(layout.height, fy, sh, c.block_rows, dst.0),
                        cols: Axis::new(layout.width, fx, sw, c.block_cols, dst.1),
                        plane: vec![0; n * 64],
                        acc: vec![0.0; dst.0 * dst.1],
                        range: Ranges {
                            lo: vec![0; n],
                            hi: vec![0; n],
                        },
                        varied: Vec::new(),
                        base: Vec::new(),
                        block_cols: c.block_cols,
                        h_samp: c.h_samp,
                        v_samp: c.v_samp,
                        coded: (sh, sw),
                        got: 0,
                    }
                })
                .collect();
            // Sampling factors above 2 (rare) would outgrow the gamut check's 4 × 4 blocks.
            self.usable = self.components.iter().all(|c| {
                c.rows.widest() <= MAX_SPAN
                    && c.cols.widest() <= MAX_SPAN
                    && c.h_samp <= 2
                    && c.v_samp <= 2
            });
            self.layout = Some(layout.clone());
        }
        for c in &mut self.components {
            c.got = 0;
            c.varied.clear();
        }
        if self.corrected {
            self.correction.iter_mut().for_each(|c| c.fill(0.0));
            self.corrected = false;
        }
    }

    fn block(
        &mut self,
        component: usize,
        bx: usize,
        by: usize,
        coeffs: &mut [i32; 64],
        len: usize,
    ) {
        let Some(c) = self.components.get_mut(component) else {
            return;
        };
        let i = by * c.block_cols + bx;
        if bx >= c.block_cols || i >= c.range.blocks() {
            return; // outside the declared grid: never counted, so the frame is decoded in full
        }
        c.got += 1;
        let dst: &mut [u8; 64] = (&mut c.plane[i * 64..i * 64 + 64])
            .try_into()
            .expect("64 samples");
        if len <= 1 {
            // DC only (most blocks): flat at the decoder's own rounding of DC/8 + 128.
            let v = ((coeffs[0] + 4 + 1024) >> 3).clamp(0, 255) as u8;
            dst.fill(v);
            c.range.set(i, [v, v]);
            return;
        }
        // The decoder's own IDCT (SIMD, rounded and clamped: the samples a full decode
        // gives), on the decoder's buffer as its own IDCT would run.
        let mut samples = [0i16; 64];
        self.idct.run(coeffs, len, &mut samples);
        let [lo, hi] = store_block(&samples, dst);
        c.range.set(i, [lo, hi]);
        if lo != hi {
            c.varied.push(i as u32);
        }
    }
}

/// A block's samples (each within 0..=255) packed into its 64 bytes of a plane; returns their
/// smallest and largest.
#[inline(always)]
fn store_block(samples: &[i16; 64], dst: &mut [u8; 64]) -> [u8; 2] {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is part of x86-64; the loads read the 64 samples, the stores write the
        // 64 bytes.
        unsafe {
            let p = samples.as_ptr() as *const __m128i;
            let q = dst.as_mut_ptr() as *mut __m128i;
            let (mut lo, mut hi) = (_mm_set1_epi16(255), _mm_setzero_si128());
            for k in 0..4 {
                // Two rows of samples, 16 bytes.
                let (a, b) = (
                    _mm_loadu_si128(p.add(2 * k)),
                    _mm_loadu_si128(p.add(2 * k + 1)),
                );
                lo = _mm_min_epi16(lo, _mm_min_epi16(a, b));
                hi = _mm_max_epi16(hi, _mm_max_epi16(a, b));
                _mm_storeu_si128(q.add(k), _mm_packus_epi16(a, b));
            }
            // The smallest (largest) of eight lanes into the low one: halves, quarters, pairs.
            let lo = _mm_min_epi16(lo, _mm_shuffle_epi32(lo, 0b01_00_11_10));
            let lo = _mm_min_epi16(lo, _mm_shuffle_epi32(lo, 0b10_11_00_01));
            let lo = _mm_min_epi16(lo, _mm_srli_epi32(lo, 16));
            let hi = _mm_max_epi16(hi, _mm_shuffle_epi32(hi, 0b01_00_11_10));
            let hi = _mm_max_epi16(hi, _mm_shuffle_epi32(hi, 0b10_11_00_01));
            let hi = _mm_max_epi16(hi, _mm_srli_epi32(hi, 16));
            let (lo, hi) = (_mm_cvtsi128_si32(lo) as u8, _mm_cvtsi128_si32(hi) as u8);
            [lo, hi]
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let (mut lo, mut hi) = (255u8, 0u8);
        for (o, &v) in dst.iter_mut().zip(samples) {
            *o = v as u8;
            lo = lo.min(*o);
            hi = hi.max(*o);
        }
        [lo, hi]
    }
}

impl JpegPlanes {
    /// Colour conversion commutes with the averaging except where it leaves 0..=255 and a
    /// full decode clamps each pixel (saturated colours, chroma ringing). For each MCU whose
    /// R, G or B may leave 0..=255 by more than a level, bounded from its blocks' sample
    /// ranges (the chroma neighbours' too, which the upsampling blends in), then from its
    /// exact samples, rebuild its pixels as a decoder does (chroma by the same fancy
    /// upsampling) and add what the clamp changes, `clamp(rgb) − rgb`, to the correction the
    /// conversion adds back.
    #[inline(always)]
    fn correct_gamut(&mut self) {
        let JpegPlanes {
            layout,
            components,
            correction,
            corrected,
            scratch: sc,
            dst,
            ..
        } = self;
        let Some(layout) = layout else { return };
        let (h_max, v_max) = (layout.h_max, layout.v_max);
        let luma = &components[0];
        let (h0, v0) = (luma.h_samp, luma.v_samp);
        let mcu_cols = luma.block_cols / h0;
        let mcu_rows = luma.range.blocks() / luma.block_cols / v0;
        let (mh, mw) = (8 * v0, 8 * h0);
        let GamutScratch {
            near,
            row,
            flags,
            patches,
            taps,
            up,
        } = sc;
        // Each chroma block's range widened by its neighbours along an upsampled axis.
        for (k, c) in components[1..].iter().enumerate() {
            let (dx, dy) = (h_max / c.h_samp == 2, v_max / c.v_samp == 2);
            c.range.dilate_into(c.block_cols, (dx, dy), &mut near[k]);
        }
        // The chroma taps per luma row and column of an MCU, as patch indices: the same for
        // every MCU (the patch starts one sample before the MCU's own).
        for (k, c) in components[1..].iter().enumerate() {
            let (ty, tx) = &mut taps[k];
            ty.clear();
            ty.extend(
                (0..mh).map(|y| fancy(y, v_max / c.v_samp).map(|(i, w)| (i.wrapping_add(1), w))),
            );
            tx.clear();
            tx.extend(
                (0..mw).map(|x| fancy(x, h_max / c.h_samp).map(|(i, w)| (i.wrapping_add(1), w))),
            );
        }
        for my in 0..mcu_rows {
            // The bounds on Y, Cb and Cr of each MCU of the row, from its blocks' ranges: per
            // component a row of lows and one of highs (loops the compiler makes SIMD).
            let mut whole = true;
            for (k, c) in components.iter().take(3).enumerate() {
                let r = if k == 0 { &c.range } else { &near[k - 1] };
                let (at, samp) = (
                    (my * c.v_samp * c.block_cols, c.block_cols),
                    (c.v_samp, c.h_samp),
                );
                whole &= fold_mcus(&r.lo, at, samp, mcu_cols, &mut row.lo[k], u8::min);
                whole &= fold_mcus(&r.hi, at, samp, mcu_cols, &mut row.hi[k], u8::max);
            }
            flags.clear();
            flags.resize(mcu_cols, false);
            if whole {
                let n = mcu_cols;
                let [ylo, blo, rlo] = row.lo.each_ref().map(|v| &v[..n]);
                let [yhi, bhi, rhi] = row.hi.each_ref().map(|v| &v[..n]);
                for (mx, f) in flags[..n].iter_mut().enumerate() {
                    let f32s = |a: &[u8], b: &[u8], c: &[u8]| {
                        [f32::from(a[mx]), f32::from(b[mx]), f32::from(c[mx])]
                    };
                    *f = may_leave_gamut(f32s(ylo, blo, rlo), f32s(yhi, bhi, rhi));
                }
            }
            for mx in 0..mcu_cols {
                if !flags[mx] {
                    continue;
                }
                let get = |v: &[Vec<u8>; 3], k: usize| f32::from(v[k][mx]);
                let mut lo = [0, 1, 2].map(|k| get(&row.lo, k));
                let mut hi = [0, 1, 2].map(|k| get(&row.hi, k));
                // Each chroma component's samples over the MCU with one sample of margin (the
                // image's edge samples repeated past it, as a decoder does).
                for (k, c) in components[1..].iter().enumerate() {
                    chroma_patch(c, my, mx, &mut patches[k]);
                    // Exact ranges: upsampling only blends samples of the patch.
                    (lo[k + 1], hi[k + 1]) = extent(&patches[k]);
                }
                if !may_leave_gamut(lo, hi) {
                    continue;
                }
                // The chroma upsampled to the MCU's luma grid, separably: patch rows blended
                // per luma row, then per luma column, with the decoder's taps.
                for (k, c) in components[1..].iter().enumerate() {
                    let (ty, tx) = &taps[k];
                    upsample_chroma(c.h_samp, h_max, (mh, mw), (ty, tx), &patches[k], &mut up[k]);
                }
                // Per luma block: what the clamp changes, weighed into the outputs.
                for n in 0..v0 * h0 {
                    let (by, bx) = (my * v0 + n / h0, mx * h0 + n % h0);
                    let at = ((n / h0) * 8, (n % h0) * 8);
                    *corrected |= correct_block(luma, (by, bx), up, (at, mw), correction, *dst);
                }
            }
        }
    }
}

/// Chroma component `c`'s samples over MCU (`my`, `mx`) with one sample of margin, the
/// image's edge samples repeated past it as a decoder does, into `patch` (centred, −128..127).
fn chroma_patch(c: &Component, my: usize, mx: usize, patch: &mut Vec<f32>) {
    let (h, v) = (c.h_samp, c.v_samp);
    let (rows_k, cols_k) = c.coded;
    let (y0, x0) = (my * v * 8, mx * h * 8);
    let (ph, pw) = (v * 8 + 2, h * 8 + 2);
    patch.clear();
    patch.resize(ph * pw, 0.0);
    // Away from the image's left and right edges a patch row is a sample of
    // the block to the left, each block's row of 8, one of the block to the
    // right.
    let inner = x0 >= 1 && x0 + pw - 1 <= cols_k;
    for (py, row) in patch.chunks_exact_mut(pw).enumerate() {
        let cy = (y0 + py).saturating_sub(1).min(rows_k.max(1) - 1);
        let line = row_at(cy, c.block_cols);
        let at = |x: usize| f32::from(c.plane[line + (x / 8) * 64 + x % 8]) - 128.0;
        if inner {
            let (first, mid) = row.split_first_mut().expect("a margin");
            let (last, mid) = mid.split_last_mut().expect("a margin");
            *first = at(x0 - 1);
            *last = at(x0 + pw - 2);
            for (b, o) in mid.chunks_exact_mut(8).enumerate() {
                let s = &c.plane[line + (x0 / 8 + b) * 64..][..8];
                for (o, &v) in o.iter_mut().zip(s) {
                    *o = f32::from(v) - 128.0;
                }
            }
        } else {
            for (px, o) in row.iter_mut().enumerate() {
                *o = at((x0 + px).saturating_sub(1).min(cols_k.max(1) - 1));
            }
        }
    }
}

/// One chroma patch (of a component `h` samples wide per MCU, `h_max` the widest) upsampled to
/// the MCU's `mh` × `mw` luma grid into `u`, separably: patch rows blended per luma row, then
/// per luma column, with the decoder's taps `ty`, `tx`.
fn upsample_chroma(
    h: usize,
    h_max: usize,
    (mh, mw): (usize, usize),
    (ty, tx): (&[Taps2], &[Taps2]),
    patch: &[f32],
    u: &mut Vec<f32>,
) {
    let pw = h * 8 + 2;
    u.clear();
    u.resize(mh * mw, 0.0);
    // One blended patch row (at most 2 · 8 + 2 samples), on the stack: the
    // loops below then see no aliasing and no bounds to check.
    #[cfg(target_arch = "x86_64")]
    if h == 1 && h_max == 2 && mw == 16 && use_avx2() {
        // SAFETY: the CPU has AVX2; patch rows of 10 samples, u rows of 16.
        unsafe { upsample_2x_avx2(patch, ty, u) };
        return;
    }
    let mut blend = [0f32; 18];
    let blend = &mut blend[..pw];
    for (&[(ra, wa), (rb, wb)], urow) in ty.iter().zip(u.chunks_exact_mut(mw)) {
        let (a, b) = (
            &patch[ra * pw..(ra + 1) * pw],
            &patch[rb * pw..(rb + 1) * pw],
        );
        for ((o, &a), &b) in blend.iter_mut().zip(a).zip(b) {
            *o = wa * a + wb * b;
        }
        if h_max / h == 2 && mw == 16 * h {
            // The taps of a 2× axis, unrolled: pixel 2j is ¾ of sample j and ¼
            // of sample j − 1, pixel 2j + 1 ¾ of j and ¼ of j + 1 (patch
            // indices one higher).
            for (o, s) in urow.chunks_exact_mut(2).zip(blend.windows(3)) {
                o[0] = 0.75 * s[1] + 0.25 * s[0];
                o[1] = 0.75 * s[1] + 0.25 * s[2];
            }
        } else {
            for (o, &[(ca, va), (cb, vb)]) in urow.iter_mut().zip(tx.iter()) {
                *o = va * blend[ca] + vb * blend[cb];
            }
        }
    }
}

/// Luma block (`by`, `bx`) converted with its upsampled chroma `up` (the MCU's grid, `mw`
/// wide, the block at (`y0`, `x0`) in it): what clamping to [0, 255] changes, weighed into
/// `correction` (allocated for `dst` on first use). Whether the clamp changed anything.
fn correct_block(
    luma: &Component,
    (by, bx): (usize, usize),
    up: &[Vec<f32>; 2],
    ((y0, x0), mw): ((usize, usize), usize),
    correction: &mut [Vec<f32>; 3],
    dst: (usize, usize),
) -> bool {
    let dw = dst.1;
    let mut corr = [[[0f32; 8]; 8]; 3];
    // Per lane, how far the clamp moved any channel (lanes keep this SIMD).
    let mut moved = [0f32; 8];
    for y in 0..8 {
        let p = (by * luma.block_cols + bx) * 64 + y * 8;
        let yrow: [u8; 8] = luma.plane[p..p + 8].try_into().expect("8 samples");
        let at = (y0 + y) * mw + x0;
        let eight = |p: &[f32]| -> [f32; 8] { p[at..at + 8].try_into().expect("8 samples") };
        let (cbs, crs) = (eight(&up[0]), eight(&up[1]));
        // Channel by channel, lane by lane (SIMD).
        let mut rgb = [[0f32; 8]; 3];
        for x in 0..8 {
            let (yv, cb, cr) = (f32::from(yrow[x]), cbs[x], crs[x]);
            rgb[0][x] = yv + 1.402 * cr;
            rgb[1][x] = yv - 0.344_136 * cb - 0.714_136 * cr;
            rgb[2][x] = yv + 1.772 * cb;
        }
        for (v, c) in rgb.iter().zip(corr.iter_mut()) {
            for x in 0..8 {
                let d = clamp_u8(v[x]) - v[x];
                c[y][x] = d;
                moved[x] += d.abs();
            }
        }
    }
    if moved == [0.0; 8] {
        return false;
    }
    let (rows, cols) = (luma.rows.of(by), luma.cols.of(bx));
    for (c, p) in corr.iter().enumerate() {
        if correction[c].len() != dst.0 * dw {
            correction[c] = vec![0.0; dst.0 * dw];
        }
        weigh(p, rows, cols, &mut correction[c], dw);
    }
    true
}

/// The gamut check's chroma upsampling of one MCU for the common case (chroma 2× subsampled
/// across, one block wide: patch rows of 10 samples, 16 luma columns) in AVX2: per luma row,
/// the patch rows blended with the row's taps (three overlapping windows of 8), then pixels
/// 2j and 2j + 1 from windows j + 1 and j, j + 2, interleaved. The same operations on the
/// same values as the portable loop, so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn upsample_2x_avx2(patch: &[f32], ty: &[Taps2], u: &mut [f32]) {
    use std::arch::x86_64::*;
    let (three, quarter) = (_mm256_set1_ps(0.75), _mm256_set1_ps(0.25));
    for (&[(ra, wa), (rb, wb)], urow) in ty.iter().zip(u.chunks_exact_mut(16)) {
        let (a, b) = (&patch[ra * 10..ra * 10 + 10], &patch[rb * 10..rb * 10 + 10]);
        let (wa, wb) = (_mm256_set1_ps(wa), _mm256_set1_ps(wb));
        // SAFETY: windows k..k + 8 for k ≤ 2 are within the 10 samples of each row.
        let blend = |k: usize| unsafe {
            _mm256_add_ps(
                _mm256_mul_ps(wa, _mm256_loadu_ps(a.as_ptr().add(k))),
                _mm256_mul_ps(wb, _mm256_loadu_ps(b.as_ptr().add(k))),
            )
        };
        let (s0, s1, s2) = (blend(0), blend(1), blend(2));
        let near = _mm256_mul_ps(three, s1);
        let even = _mm256_add_ps(near, _mm256_mul_ps(quarter, s0));
        let odd = _mm256_add_ps(near, _mm256_mul_ps(quarter, s2));
        let (lo, hi) = (_mm256_unpacklo_ps(even, odd), _mm256_unpackhi_ps(even, odd));
        // SAFETY: the row's 16 outputs.
        unsafe {
            _mm256_storeu_ps(urow.as_mut_ptr(), _mm256_permute2f128_ps(lo, hi, 0x20));
            _mm256_storeu_ps(
                urow.as_mut_ptr().add(8),
                _mm256_permute2f128_ps(lo, hi, 0x31),
            );
        }
    }
}

/// `out[b] = pick` of `v[b]` and of its neighbours one block away along the axes `(x, y)`
/// that are set (clipped at the grid's edges), for a grid `block_cols` wide.
fn dilate(
    v: &[u8],
    block_cols: usize,
    (x, y): (bool, bool),
    out: &mut Vec<u8>,
    pick: impl Fn(u8, u8) -> u8 + Copy,
) {
    out.clear();
    out.extend_from_slice(v);
    if block_cols == 0 {
        return;
    }
    if y {
        let rows = v.len() / block_cols;
        for by in 0..rows {
            let row = &mut out[by * block_cols..(by + 1) * block_cols];
            for near in [by.wrapping_sub(1), by + 1] {
                if near < rows {
                    let n = &v[near * block_cols..(near + 1) * block_cols];
                    for (o, &r) in row.iter_mut().zip(n) {
                        *o = pick(*o, r);
                    }
                }
            }
        }
    }
    if x {
        let mut copy = Vec::with_capacity(block_cols);
        for row in out.chunks_mut(block_cols) {
            copy.clear();
            copy.extend_from_slice(row);
            let n = row.len();
            if n >= 2 {
                row[0] = pick(copy[0], copy[1]);
                row[n - 1] = pick(copy[n - 2], copy[n - 1]);
            }
            // Interior blocks from three shifted views of the copy (a loop the compiler
            // makes SIMD).
            if n >= 3 {
                for (((o, &l), &c), &r) in row[1..n - 1]
                    .iter_mut()
                    .zip(&copy[..])
                    .zip(&copy[1..])
                    .zip(&copy[2..])
                {
                    *o = pick(pick(l, c), r);
                }
            }
        }
    }
}

/// `out[m] = pick` of the `v × h` blocks of MCU `m` of the `mcus` in the MCU row that starts
/// at block `at.0` of a grid `at.1` blocks wide (`false` when the grid ends before it).
#[inline(always)]
fn fold_mcus(
    src: &[u8],
    (start, block_cols): (usize, usize),
    (v, h): (usize, usize),
    mcus: usize,
    out: &mut Vec<u8>,
    pick: impl Fn(u8, u8) -> u8 + Copy,
) -> bool {
    out.clear();
    out.resize(mcus, 0);
    if block_cols < mcus * h || src.len() < start + v * block_cols {
        return false;
    }
    for j in 0..v {
        let row = &src[start + j * block_cols..][..mcus * h];
        match (h, j) {
            (1, 0) => out.copy_from_slice(row),
            (1, _) => {
                for (o, &b) in out.iter_mut().zip(row) {
                    *o = pick(*o, b);
                }
            }
            (2, 0) => {
                for (o, b) in out.iter_mut().zip(row.chunks_exact(2)) {
                    *o = pick(b[0], b[1]);
                }
            }
            (2, _) => {
                for (o, b) in out.iter_mut().zip(row.chunks_exact(2)) {
                    *o = pick(*o, pick(b[0], b[1]));
                }
            }
            _ => return false,
        }
    }
    true
}

/// The smallest and largest of level-shifted samples, as sample values (level shift undone).
#[inline(always)]
fn extent(samples: &[f32]) -> (f32, f32) {
    // Eight lanes (SIMD) with compare-and-select, then the lanes and the rest.
    let (mut lo, mut hi) = ([f32::MAX; 8], [f32::MIN; 8]);
    let chunks = samples.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for x in 0..8 {
            lo[x] = if c[x] < lo[x] { c[x] } else { lo[x] };
            hi[x] = if c[x] > hi[x] { c[x] } else { hi[x] };
        }
    }
    let (mut l, mut h) = (f32::MAX, f32::MIN);
    for (&a, &b) in lo.iter().chain(rest).zip(hi.iter().chain(rest)) {
        l = if a < l { a } else { l };
        h = if b > h { b } else { h };
    }
    (l + 128.0, h + 128.0)
}

/// Whether R, G or B may leave 0..=255 by more than a level for Y, Cb and Cr within
/// `lo..=hi` (overshoots below one level are left alone: the clamp moves no output by more).
fn may_leave_gamut(lo: [f32; 3], hi: [f32; 3]) -> bool {
    let ([yl, bl, rl], [yh, bh, rh]) = (lo, hi);
    let (bl, bh, rl, rh) = (bl - 128.0, bh - 128.0, rl - 128.0, rh - 128.0);
    let bounds = [
        (yl + 1.402 * rl, yh + 1.402 * rh),
        (
            yl - 0.344_136 * bh - 0.714_136 * rh,
            yh - 0.344_136 * bl - 0.714_136 * rl,
        ),
        (yl + 1.772 * bl, yh + 1.772 * bh),
    ];
    // Without short circuits: one branch per MCU rather than up to six.
    bounds
        .iter()
        .fold(false, |out, &(l, h)| out | (l < -1.0) | (h > 256.0))
}

/// The chroma samples (index, weight) a decoder's fancy upsampling blends for pixel `l` of a
/// `f`× subsampled axis: ¾ of the nearer sample and ¼ of the next (indices may be one past
/// either end; the patch holds the edge's value there). Other factors replicate.
fn fancy(l: usize, f: usize) -> Taps2 {
    let i = l / f;
    if f != 2 {
        return [(i, 1.0), (i, 0.0)];
    }
    if l.is_multiple_of(2) {
        [(i, 0.75), (i.wrapping_sub(1), 0.25)]
    } else {
        [(i, 0.75), (i + 1, 0.25)]
    }
}

/// `acc[r][c] += Σ_y Σ_x w_r[y] · w_c[x] · p[y][x]`: 8×8 values weighted into the outputs,
/// separably (each row against the column weights, then those down the row weights).
#[inline(always)]
fn weigh(p: &[[f32; 8]; 8], rows: &[Tap], cols: &[Tap], acc: &mut [f32], dw: usize) {
    // t[j][y] = Σ_x w_cj[x] · p[y][x]
    let mut t = [[0f32; 8]; MAX_SPAN];
    for (tj, tc) in t.iter_mut().zip(cols) {
        for (ty, py) in tj.iter_mut().zip(p) {
            let mut s = 0.0;
            for x in 0..8 {
                s += py[x] * tc.weights[x];
            }
            *ty = s;
        }
    }
    for tr in rows {
        let row = &mut acc[tr.out * dw..];
        for (tj, tc) in t.iter().zip(cols) {
            let mut s = 0.0;
            for y in 0..8 {
                s += tr.weights[y] * tj[y];
            }
            row[tc.out] += s;
        }
    }
}

/// `v` clamped to 0..=255 (as a compare and select, which vectorizes; `f32::clamp`'s NaN
/// handling does not, and no NaN reaches here).
#[inline(always)]
fn clamp_u8(v: f32) -> f32 {
    let v = if v > 0.0 { v } else { 0.0 };
    if v < 255.0 { v } else { 255.0 }
}

/// JFIF YCbCr → RGB (ITU-R BT.601 full range) at the output size, plus the clamp's
/// `correction`, interleaved into `out` (channels 0 and 2 swapped with `swap_rb`); one
/// component is grayscale.
#[inline(always)]
fn convert(
    components: &[Component],
    correction: Option<&[Vec<f32>; 3]>,
    swap_rb: bool,
    out: &mut Vec<u8>,
) {
    let base = out.len();
    match components {
        [y] => {
            out.resize(base + y.acc.len() * 3, 0);
            for (px, &v) in out[base..].chunks_exact_mut(3).zip(&y.acc) {
                px.fill(quantize(v + 128.0));
            }
        }
        [y, cb, cr, ..] => {
            let n = y.acc.len();
            out.resize(base + n * 3, 0);
            let ycc = [&y.acc[..n], &cb.acc[..n], &cr.acc[..n]];
            let dst = &mut out[base..base + n * 3];
            // Each case its own build, so the byte order is known where pixels are stored.
            match (correction, swap_rb) {
                (Some([c0, c1, c2]), false) => {
                    ycbcr_to_rgb::<true, false>(ycc, [&c0[..n], &c1[..n], &c2[..n]], dst)
                }
                (Some([c0, c1, c2]), true) => {
                    ycbcr_to_rgb::<true, true>(ycc, [&c0[..n], &c1[..n], &c2[..n]], dst)
                }
                (None, false) => ycbcr_to_rgb::<false, false>(ycc, [&[]; 3], dst),
                (None, true) => ycbcr_to_rgb::<false, true>(ycc, [&[]; 3], dst),
            }
        }
        _ => {}
    }
}

/// Interleaved RGB (BGR when `SWAP`) of the `ycc` planes (level shift removed from Y), plus
/// the clamp's correction `d` per channel when `CORRECT`.
#[inline(always)]
fn ycbcr_to_rgb<const CORRECT: bool, const SWAP: bool>(
    ycc: [&[f32]; 3],
    d: [&[f32]; 3],
    dst: &mut [u8],
) {
    let (r_at, b_at) = if SWAP { (2, 0) } else { (0, 2) };
    // 16 pixels at a time: planar (SIMD), then interleaved. The last chunk, if short, is
    // padded from the planes' start (its extra lanes are computed and dropped).
    const L: usize = 16;
    let n = ycc[0].len();
    // Whole chunks are interleaved with byte shuffles where the CPU has them (the same bytes).
    #[cfg(target_arch = "x86_64")]
    let shuffle = use_avx2();
    for (k, px) in dst.chunks_mut(3 * L).enumerate() {
        let i0 = (k * L).min(n.saturating_sub(L));
        let lane = |p: &[f32]| -> [f32; L] {
            match p.get(i0..i0 + L) {
                Some(src) => src.try_into().expect("L samples"),
                None => {
                    // Fewer than L pixels in all.
                    let mut a = [0f32; L];
                    a[..p.len()].copy_from_slice(p);
                    a
                }
            }
        };
        let (ys, cbs, crs) = (lane(ycc[0]), lane(ycc[1]), lane(ycc[2]));
        let ds = if CORRECT {
            [lane(d[0]), lane(d[1]), lane(d[2])]
        } else {
            [[0f32; L]; 3]
        };
        let mut rgb = [[0u8; L]; 3];
        for l in 0..L {
            let (y, cb, cr) = (ys[l] + 128.0, cbs[l], crs[l]);
            let mut v = [
                y + 1.402 * cr,
                y - 0.344_136 * cb - 0.714_136 * cr,
                y + 1.772 * cb,
            ];
            if CORRECT {
                for (v, d) in v.iter_mut().zip(&ds) {
                    *v += d[l];
                }
            }
            for (c, v) in v.into_iter().enumerate() {
                rgb[c][l] = quantize(v);
            }
        }
        // A short last chunk's pixels are the last lanes.
        let skip = k * L - i0;
        #[cfg(target_arch = "x86_64")]
        if let (true, Ok(px)) = (shuffle, <&mut [u8; 3 * L]>::try_from(&mut *px)) {
            let [r, g, b] = rgb;
            let planes = if SWAP { [b, g, r] } else { [r, g, b] };
            // SAFETY: the CPU has AVX2 (so SSSE3), checked above.
            unsafe { interleave_ssse3(&planes, px) };
            continue;
        }
        for (l, p) in px.chunks_exact_mut(3).enumerate() {
            p[r_at] = rgb[0][skip + l];
            p[1] = rgb[1][skip + l];
            p[b_at] = rgb[2][skip + l];
        }
    }
}

/// The byte shuffles that interleave three planes of 16 bytes into 48: for output vector `v`
/// and plane `p`, lane `i` takes plane byte `k / 3` where byte `k = 16·v + i` belongs to plane
/// `p` (`k % 3 == p`), and is zeroed (0x80) where it does not.
#[cfg(target_arch = "x86_64")]
const INTERLEAVE: [[[u8; 16]; 3]; 3] = {
    let mut m = [[[0x80u8; 16]; 3]; 3];
    let mut k = 0;
    while k < 48 {
        m[k / 16][k % 3][k % 16] = (k / 3) as u8;
        k += 1;
    }
    m
};

/// `out[3·l + p] = planes[p][l]` for 16 pixels: three shuffles and two ors per 16 bytes
/// out, where a compiler left to itself inserts many of the 48 bytes one by one.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "ssse3")]
unsafe fn interleave_ssse3(planes: &[[u8; 16]; 3], out: &mut [u8; 48]) {
    use std::arch::x86_64::*;
    // SAFETY: 16-byte unaligned loads of the planes and masks, stores within `out`'s 48.
    unsafe {
        let p = planes.map(|v| _mm_loadu_si128(v.as_ptr() as *const __m128i));
        for (v, masks) in INTERLEAVE.iter().enumerate() {
            let m = masks.map(|m| _mm_loadu_si128(m.as_ptr() as *const __m128i));
            let o = _mm_or_si128(
                _mm_or_si128(_mm_shuffle_epi8(p[0], m[0]), _mm_shuffle_epi8(p[1], m[1])),
                _mm_shuffle_epi8(p[2], m[2]),
            );
            _mm_storeu_si128(out.as_mut_ptr().add(16 * v) as *mut __m128i, o);
        }
    }
}

/// `v` rounded to the nearest level within 0..=255.
#[inline(always)]
fn quantize(v: f32) -> u8 {
    // SAFETY: clamp_u8(v) + 0.5 is within 0.5..=255.5, so it is finite and fits i32; truncating
    // v + 0.5 ≥ 0 rounds.
    unsafe { (clamp_u8(v) + 0.5).to_int_unchecked::<i32>() as u8 }
}

#[cfg(test)]
mod tests {
    use super::*;

    thread_local! {
        /// Set: this thread runs the baseline builds even on an AVX2 CPU.
        pub(super) static BASELINE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
        /// Set: this thread shrinks every plane whole, whatever its blocks' detail.
        pub(super) static DENSE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    }

    /// A mostly flat 4:2:0 colour frame (each 16 × 16 MCU one muted colour) with a noisy
    /// disc: most of its blocks are DC-only, so it takes the base and detail path.
    fn flat_frame_with_detail(h: usize, w: usize, seed: u64) -> Vec<u8> {
        let mut rng = crate::rng::Rng::new(seed);
        let mcu: Vec<[u8; 3]> = (0..h.div_ceil(16) * w.div_ceil(16))
            .map(|_| [0; 3].map(|_| 60 + (rng.next_u64() % 120) as u8))
            .collect();
        let mut img = vec![0u8; h * w * 3];
        for (i, px) in img.chunks_exact_mut(3).enumerate() {
            let (y, x) = (i / w, i % w);
            let flat = mcu[(y / 16) * w.div_ceil(16) + x / 16];
            let (dy, dx) = (y as i64 - h as i64 / 3, x as i64 - w as i64 / 2);
            let disc = dy * dy + dx * dx < (h as i64 / 6).pow(2);
            for (p, v) in px.iter_mut().zip(flat) {
                *p = if disc {
                    (i64::from(v) + (rng.next_u64() % 61) as i64 - 30).clamp(0, 255) as u8
                } else {
                    v
                };
            }
        }
        let mut jpg = Vec::new();
        let mut enc = jpeg_encoder::Encoder::new(&mut jpg, 90);
        enc.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_2_0);
        enc.encode(&img, w as u16, h as u16, jpeg_encoder::ColorType::Rgb)
            .unwrap();
        jpg
    }

    /// The dilation equals the plain definition (each block and its neighbours, clipped at
    /// the grid's edges) on grids one block wide and up.
    #[test]
    fn dilation_takes_each_blocks_neighbours() {
        let mut rng = crate::rng::Rng::new(3);
        for cols in 1..6 {
            for rows in 1..4 {
                let v: Vec<u8> = (0..cols * rows).map(|_| rng.next_u64() as u8).collect();
                for axes in [(true, false), (false, true), (true, true)] {
                    let mut out = Vec::new();
                    dilate(&v, cols, axes, &mut out, u8::min);
                    for (i, &got) in out.iter().enumerate() {
                        let (y, x) = ((i / cols) as i64, (i % cols) as i64);
                        let (dy, dx) = (i64::from(axes.1), i64::from(axes.0));
                        let want = (y - dy..=y + dy)
                            .flat_map(|ny| (x - dx..=x + dx).map(move |nx| (ny, nx)))
                            .filter(|&(ny, nx)| {
                                (0..rows as i64).contains(&ny) && (0..cols as i64).contains(&nx)
                            })
                            .map(|(ny, nx)| v[ny as usize * cols + nx as usize])
                            .min();
                        assert_eq!(Some(got), want, "{rows}x{cols} {axes:?} at {i}");
                    }
                }
            }
        }
    }

    /// The base and detail path agrees with shrinking each plane whole to f32 rounding, at
    /// several output sizes (odd ones too), and the frame does take it.
    #[test]
    fn base_and_detail_agree_with_the_whole_plane() {
        let (h, w) = (120usize, 200usize);
        let jpg = flat_frame_with_detail(h, w, 11);
        for dst in [(40, 64), (23, 37), (60, 81), (9, 13)] {
            let run = |dense: bool| {
                DENSE.set(dense);
                let mut planes = JpegPlanes::new(dst);
                let mut out = Vec::new();
                assert_eq!(planes.decode(&jpg, false, &mut out).unwrap(), Some((h, w)));
                DENSE.set(false);
                (planes, out)
            };
            let (sparse, a) = run(false);
            for c in &sparse.components {
                assert!(
                    !c.varied.is_empty() && c.varied.len() * SPARSE_RATIO <= c.range.blocks(),
                    "{dst:?}: {} of {} blocks with detail",
                    c.varied.len(),
                    c.range.blocks()
                );
            }
            let (dense, b) = run(true);
            for (k, (s, d)) in sparse.components.iter().zip(&dense.components).enumerate() {
                for (i, (x, y)) in s.acc.iter().zip(&d.acc).enumerate() {
                    assert!(
                        (x - y).abs() < 2e-3,
                        "{dst:?} component {k} output {i}: {x} vs {y}"
                    );
                }
            }
            let worst = a.iter().zip(&b).map(|(x, y)| x.abs_diff(*y)).max();
            assert!(worst <= Some(1), "{dst:?}: bytes differ by {worst:?}");
        }
    }

    /// A frame shrunk on this path equals the full decode shrunk with exact (f64) area
    /// weights to within rounding, on a grayscale frame.
    #[test]
    fn planes_area_equals_the_area_mean_of_the_full_decode() {
        let (h, w) = (67usize, 93usize);
        let mut rng = crate::rng::Rng::new(5);
        let img: Vec<u8> = (0..h * w)
            .map(|i| {
                let (y, x) = (i / w, i % w);
                let base = if (y / 3 + x / 2) % 2 == 0 { 80 } else { 170 };
                (base + (rng.next_u64() % 20) as i32 - 10) as u8
            })
            .collect();
        let mut jpg = Vec::new();
        jpeg_encoder::Encoder::new(&mut jpg, 90)
            .encode(&img, w as u16, h as u16, jpeg_encoder::ColorType::Luma)
            .unwrap();
        let (_, _, full) = crate::imaging::decode_jpeg(&jpg).unwrap();
        for dst in [(20, 31), (33, 46), (9, 9), (40, 60)] {
            let mut planes = JpegPlanes::new(dst);
            let mut out = Vec::new();
            assert_eq!(planes.decode(&jpg, false, &mut out).unwrap(), Some((h, w)));
            let (sy, sx) = (h as f64 / dst.0 as f64, w as f64 / dst.1 as f64);
            let cover = |o: usize, i: usize, s: f64| {
                ((o + 1) as f64 * s).min((i + 1) as f64) - (o as f64 * s).max(i as f64)
            };
            for r in 0..dst.0 {
                for c in 0..dst.1 {
                    let mut m = 0.0;
                    for y in 0..h {
                        let wy = cover(r, y, sy).max(0.0);
                        if wy == 0.0 {
                            continue;
                        }
                        for x in 0..w {
                            m += wy * cover(c, x, sx).max(0.0) * full[(y * w + x) * 3] as f64;
                        }
                    }
                    let want = m / (sy * sx);
                    let got = out[(r * dst.1 + c) * 3] as f64;
                    assert!(
                        (got - want).abs() <= 1.0,
                        "{dst:?} ({r},{c}): {got} vs {want}"
                    );
                }
            }
        }
    }

    /// The AVX2 build of everything after entropy decoding gives the same bytes as the
    /// baseline build, on a saturated colour frame (4:2:0, quality 50) that exercises the
    /// gamut correction.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn avx2_build_gives_the_baseline_bytes() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let (h, w) = (96usize, 160usize);
        let mut rng = crate::rng::Rng::new(9);
        let mut img = vec![0u8; h * w * 3];
        for (i, px) in img.chunks_exact_mut(3).enumerate() {
            let (y, x) = ((i / w) as i32, (i % w) as i32);
            let disc = (y - 40).pow(2) + (x - 60).pow(2) < 900;
            let bar = (70..80).contains(&y);
            let rgb = match (disc, bar) {
                (true, _) => [250, 10, 20],
                (_, true) => [255, 230, 0],
                _ => [20, 40, 230],
            };
            for (p, v) in px.iter_mut().zip(rgb) {
                *p = (v + (rng.next_u64() % 9) as i32 - 4).clamp(0, 255) as u8;
            }
        }
        let mut jpg = Vec::new();
        let mut enc = jpeg_encoder::Encoder::new(&mut jpg, 50);
        enc.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_2_0);
        enc.encode(&img, w as u16, h as u16, jpeg_encoder::ColorType::Rgb)
            .unwrap();
        let run = |baseline: bool, swap: bool| {
            BASELINE.set(baseline);
            let mut planes = JpegPlanes::new((37, 51));
            let mut out = Vec::new();
            assert_eq!(planes.decode(&jpg, swap, &mut out).unwrap(), Some((h, w)));
            assert!(
                planes.corrected,
                "the frame should need the gamut correction"
            );
            BASELINE.set(false);
            out
        };
        for swap in [false, true] {
            assert_eq!(run(false, swap), run(true, swap), "swap_rb {swap}");
        }
        // And the base and detail path, on a mostly flat frame.
        let flat = flat_frame_with_detail(120, 200, 4);
        let run = |baseline: bool| {
            BASELINE.set(baseline);
            let mut planes = JpegPlanes::new((37, 51));
            let mut out = Vec::new();
            assert_eq!(
                planes.decode(&flat, false, &mut out).unwrap(),
                Some((120, 200))
            );
            BASELINE.set(false);
            // The averages bit for bit, not only the bytes they round to.
            let bits = |c: &Component| c.acc.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            (out, planes.components.iter().map(bits).collect::<Vec<_>>())
        };
        assert!(run(false) == run(true), "the base and detail path");
    }
}
