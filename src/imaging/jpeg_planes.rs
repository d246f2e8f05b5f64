//! The experimental JPEG shrink (`MOMO_JPEG_DCT=1`, off by default): every coefficient block
//! is area-averaged into the output grid in the DCT domain, per component on its own sampling
//! grid (chroma is never upsampled), and only the output pixels are colour-converted.
//!
//! Why: shrinking a 480×640 frame to 128×128 throws away 18 of every 19 pixels, yet a full
//! decode runs the IDCT, upsamples chroma and colour-converts all of them. Area averaging is
//! linear, and so is the IDCT: output pixel `(r, c)` of a component is
//! `128 + Σ_blocks a_rᵀ · F · a_c`, where `F` is a block's dequantized coefficients and `a_r`
//! (`a_c`) is the IDCT basis weighted by how much of output row `r` (column `c`) each of the
//! block's 8 rows (columns) covers, exactly the coverage `cv2.resize(…, INTER_AREA)` uses, with
//! the decoder's ¾/¼ chroma upsampling folded in. A block's mean goes through one separable
//! pass over the grid of means (most blocks are DC-only); its AC terms are a few products. What
//! is left is the entropy decoding, which no scale can shrink. Colour conversion is linear too,
//! so it commutes with the averaging; the clamps to 0..=255 do not: blocks whose samples may
//! leave the range are rebuilt and clamped, and MCUs whose colours may leave it have
//! `clamp(rgb) − rgb` added back per pixel. Hence an accuracy contract (every channel within ±2
//! of OpenCV's `cv2.resize(cv2.imdecode(…), INTER_AREA)`, `tests/python/test_jpeg_resize.py`)
//! instead of bit-equality with a full decode. It is faster than the full decode on smooth
//! frames (most blocks DC-only, like the synth cameras') and slower on textured ones, where a
//! coefficient block's f32 products cost more than zune-jpeg's integer SIMD IDCT, upsampling
//! and conversion of it (BENCHMARKS.md), which is why it is not the default.

use crate::error::Invalid;
use zune_core::bytestream::ZCursor;
use zune_core::options::DecoderOptions;
use zune_jpeg::JpegDecoder;
use zune_jpeg::blocks::{BlockLayout, BlockSink, Idct};

/// Most outputs one block row (column) may touch on this path.
const MAX_SPAN: usize = 12;

/// A block's 8×8 samples, level shift removed.
type Samples = [[f32; 8]; 8];

/// No coefficients kept for this block (it is DC-only).
const DC_ONLY: u32 = u32::MAX;

/// Reusable per-thread state: the output-size accumulators and block grids of the last frame,
/// and the axis weights (kept while the frame layout stays the same).
pub(super) struct JpegPlanes {
    dst: (usize, usize),
    layout: Option<BlockLayout>,
    components: Vec<Component>,
    /// False when the layout cannot take this path (see [`MAX_SPAN`]).
    usable: bool,
    /// Coefficients of the blocks that are not DC-only (for the gamut correction), 64 each.
    arena: Vec<i32>,
    /// Per RGB channel, `dst`-size sums of `clamp(rgb) − rgb` over pixels the colour
    /// conversion takes out of 0..=255 (see [`JpegPlanes::correct_gamut`]).
    correction: [Vec<f32>; 3],
    corrected: bool,
    /// Scratch: one block row of the DC grid resampled along the columns.
    row_tmp: Vec<f32>,
    /// Scratch of the gamut check, kept from MCU to MCU.
    scratch: GamutScratch,
}

/// Two (index, weight) taps of the decoder's chroma upsampling (see [`fancy`]).
type Taps2 = [(usize, f32); 2];

/// The gamut check's buffers, kept from MCU to MCU and frame to frame (see
/// [`JpegPlanes::correct_gamut`]).
#[derive(Default)]
struct GamutScratch {
    /// Blocks rebuilt this frame, shared by the neighbouring MCUs that need them.
    cache: SampleCache,
    /// Per MCU of a row: the lower and upper bounds on its Y, Cb and Cr.
    bounds: Vec<([f32; 3], [f32; 3])>,
    /// Per chroma component: its samples over the MCU with a margin.
    patches: [Vec<f32>; 2],
    /// Per chroma component: its upsampling taps per luma row and column of the MCU.
    taps: [(Vec<Taps2>, Vec<Taps2>); 2],
    /// Per chroma component: upsampled to the MCU's luma grid.
    up: [Vec<f32>; 2],
    blend: Vec<f32>,
}

/// Rebuilt samples of the blocks one frame's gamut check has needed.
#[derive(Default)]
struct SampleCache {
    /// Per component, per block: its index in `blocks`, or [`DC_ONLY`] while not rebuilt.
    at: [Vec<u32>; 3],
    blocks: Vec<Samples>,
}

impl SampleCache {
    /// Forget the last frame's blocks (sized for this frame's components).
    fn reset(&mut self, components: &[Component]) {
        for (at, c) in self.at.iter_mut().zip(components) {
            at.clear();
            at.resize(c.dc.len(), DC_ONLY);
        }
        self.blocks.clear();
    }

    /// Where the samples of block `b` of component `k` (`c`) are in `blocks`, rebuilding them
    /// on first use.
    fn get(&mut self, k: usize, c: &Component, arena: &[i32], b: usize) -> usize {
        let at = &mut self.at[k][b];
        if *at == DC_ONLY {
            *at = self.blocks.len() as u32;
            match c.at[b] {
                DC_ONLY => self.blocks.push([[c.dc[b]; 8]; 8]),
                a => {
                    let a = a as usize;
                    self.blocks.push([[0.0; 8]; 8]);
                    let p = self.blocks.last_mut().expect("just pushed");
                    samples(arena[a..a + 64].try_into().expect("64 coefficients"), p);
                }
            }
        }
        *at as usize
    }
}

/// One component: its accumulated output, its block grid for this frame and how blocks map
/// onto the output grid.
struct Component {
    rows: AxisBasis,
    cols: AxisBasis,
    /// `dst.0 × dst.1` sums of `a_rᵀ F a_c` (the level shift is added at conversion).
    acc: Vec<f32>,
    /// Per block (row-major, `block_cols` wide): the block's mean, level shift removed; its
    /// share of every output goes in after decoding, one separable pass for all blocks.
    dc: Vec<f32>,
    /// Per block: bounds on its samples (0..=255), for the gamut check.
    range: Vec<(f32, f32)>,
    /// Per block: where its coefficients are in the arena, or [`DC_ONLY`].
    at: Vec<u32>,
    block_cols: usize,
    h_samp: usize,
    v_samp: usize,
    /// Coded samples `(rows, cols)`, as the decoder counts them.
    coded: (usize, usize),
    /// Blocks delivered this frame (a frame is complete when every block of `dc` came).
    got: usize,
}

/// For each block index along one axis, the outputs it overlaps and for each the sample
/// weights `w[x]` of the block's 8 samples and the weighted basis
/// `a[u] = Σ_x w[x] · C(u)/2 · cos((2x + 1)uπ/16)`.
struct AxisBasis {
    /// Per block: `(start, len)` into `entries`.
    spans: Vec<(usize, usize)>,
    entries: Vec<Tap>,
    /// The same, transposed for the block means: per output `(start, len)` into `terms`,
    /// each term a block and its share of the output.
    into: Vec<(u32, u32)>,
    terms: Vec<(u32, f32)>,
}

/// One output a block overlaps: its index, the weighted basis and the sample weights.
struct Tap {
    out: usize,
    basis: [f32; 8],
    weights: [f32; 8],
    /// `Σ weights`: the share of the output the block's samples carry.
    share: f32,
}

impl AxisBasis {
    /// The weights of one axis of a component sampled `factor` times more coarsely than the
    /// frame's `len` pixels (`samples` of them coded, in `blocks` blocks) onto `dst ≤ len`
    /// outputs: each output averages the pixels it covers (as `INTER_AREA`), and the pixels
    /// of a 2× subsampled axis take their chroma from the decoder's "fancy" upsampling
    /// (¾ of the nearer sample, ¼ of the next; the edge pixels their own sample), which is
    /// linear too and so folds into the same weights. Other factors replicate samples.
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
        let basis = |x: usize, u: usize| {
            let cu = if u == 0 {
                std::f64::consts::FRAC_1_SQRT_2
            } else {
                1.0
            };
            cu / 2.0 * ((2 * x + 1) as f64 * u as f64 * std::f64::consts::PI / 16.0).cos()
        };
        // Per block, per output it touches: the 8 sample weights.
        let mut per_block: Vec<Vec<(usize, [f64; 8])>> = vec![Vec::new(); blocks];
        for o in 0..dst {
            let (lo, hi) = (o as f64 * scale, (o + 1) as f64 * scale);
            for x in (lo.floor() as usize)..(hi.ceil() as usize).min(len) {
                let cover = (hi.min((x + 1) as f64) - lo.max(x as f64)).max(0.0) / scale;
                for (i, t) in upsample(x) {
                    if t == 0.0 || cover == 0.0 || i / 8 >= blocks {
                        continue;
                    }
                    let list = &mut per_block[i / 8];
                    let at = match list.iter().position(|e| e.0 == o) {
                        Some(at) => at,
                        None => {
                            list.push((o, [0.0; 8]));
                            list.len() - 1
                        }
                    };
                    list[at].1[i % 8] += cover * t;
                }
            }
        }
        let mut spans = Vec::with_capacity(blocks);
        let mut entries = Vec::new();
        for list in per_block {
            spans.push((entries.len(), list.len()));
            entries.extend(list.into_iter().map(|(out, w)| {
                let mut a = [0.0f64; 8];
                for (u, au) in a.iter_mut().enumerate() {
                    *au = (0..8).map(|x| w[x] * basis(x, u)).sum();
                }
                Tap {
                    out,
                    basis: a.map(|v| v as f32),
                    weights: w.map(|v| v as f32),
                    share: w.iter().sum::<f64>() as f32,
                }
            }));
        }
        let mut into = Vec::with_capacity(dst);
        let mut terms = Vec::new();
        for o in 0..dst {
            let start = terms.len() as u32;
            for (b, &(at, len)) in spans.iter().enumerate() {
                for t in &entries[at..at + len] {
                    if t.out == o {
                        terms.push((b as u32, t.share));
                    }
                }
            }
            into.push((start, terms.len() as u32 - start));
        }
        AxisBasis {
            spans,
            entries,
            into,
            terms,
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
            arena: Vec::new(),
            correction: Default::default(),
            corrected: false,
            row_tmp: Vec::new(),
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
        if !decoded || !self.usable || self.components.iter().any(|c| c.got != c.dc.len()) {
            return Ok(None);
        }
        self.finish(swap_rb, out);
        Ok(Some(src))
    }

    /// Everything after entropy decoding: the block means into the output grid, the gamut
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
            c.add_means(&mut self.row_tmp, dw);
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
        fn block(&mut self, _: usize, _: usize, _: usize, _: &[i32; 64], _: usize) {}
    }
    let mut dec = JpegDecoder::new_with_options(ZCursor::new(buf), DecoderOptions::default());
    dec.decode_blocks(&mut Drop)
        .map_err(|e| format!("JPEG decode failed: {e:?}").into())
}

impl Component {
    /// `acc += R · DC · Cᵀ`: every block's mean weighted by the share of each output its
    /// samples cover, separably (along the columns into one row of `tmp`, then down).
    #[inline(always)]
    fn add_means(&mut self, tmp: &mut Vec<f32>, dw: usize) {
        let bc = self.block_cols;
        for (by, means) in self.dc.chunks_exact(bc).enumerate() {
            let rows = self.rows.of(by);
            if rows.is_empty() {
                continue;
            }
            tmp.clear();
            // Per output column, the sum over the blocks that cover it (in registers, rather
            // than block by block into memory).
            tmp.extend(self.cols.into.iter().map(|&(start, len)| {
                let mut t = 0.0;
                for &(bx, share) in &self.cols.terms[start as usize..(start + len) as usize] {
                    t += means[bx as usize] * share;
                }
                t
            }));
            for tr in rows {
                let row = &mut self.acc[tr.out * dw..(tr.out + 1) * dw];
                for (a, &t) in row.iter_mut().zip(tmp.iter()) {
                    *a += tr.share * t;
                }
            }
        }
    }
}

impl BlockSink for JpegPlanes {
    fn begin(&mut self, layout: &BlockLayout) {
        if self.layout.as_ref() != Some(layout) {
            let dst = self.dst;
            self.components = layout
                .components
                .iter()
                .map(|c| {
                    // Coded samples per axis (as the decoder counts them) and subsampling.
                    let (fx, fy) = (layout.h_max / c.h_samp, layout.v_max / c.v_samp);
                    let sw = (layout.width * c.h_samp).div_ceil(layout.h_max);
                    let sh = (layout.height * c.v_samp).div_ceil(layout.v_max);
                    let n = c.block_cols * c.block_rows;
                    Component {
                        rows: AxisBasis::new(layout.height, fy, sh, c.block_rows, dst.0),
                        cols: AxisBasis::new(layout.width, fx, sw, c.block_cols, dst.1),
                        acc: vec![0.0; dst.0 * dst.1],
                        dc: vec![0.0; n],
                        range: vec![(0.0, 0.0); n],
                        at: vec![DC_ONLY; n],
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
            c.acc.fill(0.0);
            c.got = 0;
        }
        self.arena.clear();
        if self.corrected {
            self.correction.iter_mut().for_each(|c| c.fill(0.0));
            self.corrected = false;
        }
    }

    fn block(&mut self, component: usize, bx: usize, by: usize, coeffs: &[i32; 64], len: usize) {
        let Some(c) = self.components.get_mut(component) else {
            return;
        };
        let i = by * c.block_cols + bx;
        if bx >= c.block_cols || i >= c.dc.len() {
            return; // outside the declared grid: never counted, so the frame is decoded in full
        }
        c.got += 1;
        if len <= 1 {
            // DC only (most blocks): flat at the decoder's own rounding of DC/8 + 128.
            let v = ((coeffs[0] + 4 + 1024) >> 3).clamp(0, 255) as f32;
            c.dc[i] = v - 128.0;
            c.range[i] = (v, v);
            c.at[i] = DC_ONLY;
            return;
        }
        c.at[i] = self.arena.len() as u32;
        self.arena.extend_from_slice(coeffs);
        c.coded_block(
            CodedBlock {
                i,
                bx,
                by,
                coeffs,
                len,
            },
            self.dst.1,
        );
    }
}

/// A block with AC coefficients as the sink gets it: its index in the component's grid, its
/// column and row, its coefficients and its last zig-zag index.
struct CodedBlock<'a> {
    i: usize,
    bx: usize,
    by: usize,
    coeffs: &'a [i32; 64],
    len: usize,
}

impl Component {
    /// A block with AC coefficients (kept out of line so that the DC-only path stays small;
    /// built for AVX2 too, as [`JpegPlanes::finish`] is).
    #[inline(never)]
    fn coded_block(&mut self, b: CodedBlock<'_>, dw: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            if use_avx2() {
                // SAFETY: the CPU supports AVX2, checked just above.
                unsafe { self.coded_block_avx2(b, dw) };
                return;
            }
        }
        self.coded_block_generic(b, dw)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn coded_block_avx2(&mut self, b: CodedBlock<'_>, dw: usize) {
        self.coded_block_generic(b, dw)
    }

    #[inline(always)]
    fn coded_block_generic(&mut self, b: CodedBlock<'_>, dw: usize) {
        let CodedBlock {
            i,
            bx,
            by,
            coeffs,
            len,
        } = b;
        let c = self;
        // The reconstruction stays within 128 + DC/8 ± Σ|AC|/4 (every product of two basis
        // functions is at most ¼): inside 0..=255 the decoder's clamp cannot bite and the
        // linear form is exact, the mean (DC/8) going in with the DC grid; otherwise rebuild
        // the block's samples, clamp them, and weigh those. Only the top-left 4×4 can be
        // non-zero when the last coded zig-zag index is < 10.
        let n = if len <= 10 { 4 } else { 8 };
        // (Outside the top-left n × n every coefficient is zero, so all 64 can be summed.)
        let ac: i32 = coeffs.iter().map(|x| x.abs()).sum::<i32>() - coeffs[0].abs();
        let mean = coeffs[0] as f32 / 8.0;
        let spread = ac as f32 / 4.0;
        let (rows, cols) = (c.rows.of(by), c.cols.of(bx));
        if 128.0 + mean - spread < 0.0 || 128.0 + mean + spread > 255.0 {
            c.dc[i] = 0.0;
            if !rows.is_empty() && !cols.is_empty() {
                let mut p = [[0.0; 8]; 8];
                samples(coeffs, &mut p);
                weigh(&p, rows, cols, &mut c.acc, dw);
            }
        } else {
            c.dc[i] = mean;
            if !rows.is_empty() && !cols.is_empty() {
                if n == 4 {
                    accumulate::<4>(coeffs, rows, cols, &mut c.acc, dw);
                } else {
                    accumulate::<8>(coeffs, rows, cols, &mut c.acc, dw);
                }
            }
        }
        c.range[i] = (
            (128.0 + mean - spread).max(0.0),
            (128.0 + mean + spread).min(255.0),
        );
    }
}

impl JpegPlanes {
    /// Colour conversion commutes with the averaging except where it leaves 0..=255 and a
    /// full decode clamps each pixel (saturated colours, chroma ringing). For each MCU whose
    /// R, G or B may leave 0..=255 by more than a level, bounded from its blocks' sample
    /// ranges, rebuild its pixels as a decoder does (chroma by the same fancy upsampling,
    /// from the neighbouring MCUs too) and add what the clamp changes, `clamp(rgb) − rgb`,
    /// to the correction the conversion adds back.
    #[inline(always)]
    fn correct_gamut(&mut self) {
        let JpegPlanes {
            layout,
            components,
            arena,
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
        let mcu_rows = luma.dc.len() / luma.block_cols / v0;
        let dw = dst.1;
        let (mh, mw) = (8 * v0, 8 * h0);
        let GamutScratch {
            cache,
            bounds,
            patches,
            taps,
            up,
            blend,
        } = sc;
        cache.reset(components);
        for my in 0..mcu_rows {
            // The bounds on Y, Cb and Cr of each MCU of the row, from its blocks' ranges.
            bounds.clear();
            bounds.resize(mcu_cols, ([f32::MAX; 3], [f32::MIN; 3]));
            for (k, c) in components.iter().enumerate() {
                for j in 0..c.v_samp {
                    let start = (my * c.v_samp + j) * c.block_cols;
                    let row = c.range.get(start..).unwrap_or_default();
                    for ((lo, hi), blocks) in bounds.iter_mut().zip(row.chunks(c.h_samp)) {
                        for &(l, h) in blocks {
                            lo[k] = if l < lo[k] { l } else { lo[k] };
                            hi[k] = if h > hi[k] { h } else { hi[k] };
                        }
                    }
                }
            }
            for mx in 0..mcu_cols {
                let (mut lo, mut hi) = bounds[mx];
                if !may_leave_gamut(lo, hi) {
                    continue;
                }
                // The MCU's luma blocks, and each chroma component's samples over the MCU with
                // one sample of margin (the image's edge samples repeated past it, as a
                // decoder does).
                let mut ys = [0usize; 4];
                for (n, y) in ys.iter_mut().enumerate().take(v0 * h0) {
                    let b = (my * v0 + n / h0) * luma.block_cols + mx * h0 + n % h0;
                    *y = cache.get(0, luma, arena, b);
                }
                for (k, c) in components[1..].iter().enumerate() {
                    let (h, v) = (c.h_samp, c.v_samp);
                    let (rows_k, cols_k) = c.coded;
                    let (y0, x0) = (my * v * 8, mx * h * 8);
                    let (ph, pw) = (v * 8 + 2, h * 8 + 2);
                    // The component's sample column of each patch column.
                    let mut xs = [0usize; 18];
                    for (px, x) in xs.iter_mut().enumerate().take(pw) {
                        *x = (x0 + px).saturating_sub(1).min(cols_k.max(1) - 1);
                    }
                    let (first, last) = (xs[0] / 8, xs[pw - 1] / 8);
                    let patch = &mut patches[k];
                    patch.clear();
                    patch.resize(ph * pw, 0.0);
                    // Away from the left and right edges a patch row is the last sample of
                    // one block, `h` whole block rows and the first sample of the next.
                    let inner = x0 >= 1 && x0 + 8 * h < cols_k;
                    for (py, row) in patch.chunks_exact_mut(pw).enumerate() {
                        let cy = (y0 + py).saturating_sub(1).min(rows_k.max(1) - 1);
                        // The (at most four) blocks this patch row crosses.
                        let mut at = [0usize; 4];
                        for (a, bc) in at.iter_mut().zip(first..=last) {
                            *a = cache.get(k + 1, c, arena, cy / 8 * c.block_cols + bc);
                        }
                        let line = |b: usize| &cache.blocks[at[b]][cy % 8];
                        if inner {
                            row[0] = line(0)[7];
                            for (j, seg) in row[1..=8 * h].chunks_exact_mut(8).enumerate() {
                                seg.copy_from_slice(line(j + 1));
                            }
                            row[pw - 1] = line(h + 1)[0];
                        } else {
                            for (o, &x) in row.iter_mut().zip(&xs) {
                                *o = line(x / 8 - first)[x % 8];
                            }
                        }
                    }
                    // Exact ranges: upsampling only blends samples of the patch.
                    (lo[k + 1], hi[k + 1]) = extent(patch);
                }
                (lo[0], hi[0]) = ys[..v0 * h0]
                    .iter()
                    .map(|&y| extent(cache.blocks[y].as_flattened()))
                    .fold((f32::MAX, f32::MIN), |(l, h), (a, b)| {
                        (if a < l { a } else { l }, if b > h { b } else { h })
                    });
                if !may_leave_gamut(lo, hi) {
                    continue;
                }
                // The chroma upsampled to the MCU's luma grid, separably: patch rows blended
                // per luma row, then per luma column, with the decoder's taps.
                for (k, c) in components[1..].iter().enumerate() {
                    let (h, v) = (c.h_samp, c.v_samp);
                    let (y0, x0) = (my * v * 8, mx * h * 8);
                    let pw = h * 8 + 2;
                    let (ty, tx) = &mut taps[k];
                    ty.clear();
                    ty.extend((0..mh).map(|y| {
                        fancy(my * mh + y, v_max / v)
                            .map(|(c, w)| (c.wrapping_add(1).wrapping_sub(y0), w))
                    }));
                    tx.clear();
                    tx.extend((0..mw).map(|x| {
                        fancy(mx * mw + x, h_max / h)
                            .map(|(c, w)| (c.wrapping_add(1).wrapping_sub(x0), w))
                    }));
                    let (patch, u) = (&patches[k], &mut up[k]);
                    u.clear();
                    u.resize(mh * mw, 0.0);
                    blend.clear();
                    blend.resize(pw, 0.0);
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
                            for (j, o) in urow.chunks_exact_mut(2).enumerate() {
                                o[0] = 0.75 * blend[j + 1] + 0.25 * blend[j];
                                o[1] = 0.75 * blend[j + 1] + 0.25 * blend[j + 2];
                            }
                        } else {
                            for (o, &[(ca, va), (cb, vb)]) in urow.iter_mut().zip(tx.iter()) {
                                *o = va * blend[ca] + vb * blend[cb];
                            }
                        }
                    }
                }
                // Per luma block: what the clamp changes, weighed into the outputs.
                for (n, &yb) in ys.iter().enumerate().take(v0 * h0) {
                    let (j, i) = (n / h0, n % h0);
                    let mut corr = [[[0f32; 8]; 8]; 3];
                    // Per lane, how far the clamp moved any channel (lanes keep this SIMD).
                    let mut moved = [0f32; 8];
                    for (y, yrow) in cache.blocks[yb].iter().enumerate() {
                        let at = (j * 8 + y) * mw + i * 8;
                        let eight = |p: &[f32]| -> [f32; 8] {
                            p[at..at + 8].try_into().expect("8 samples")
                        };
                        let (cbs, crs) = (eight(&up[0]), eight(&up[1]));
                        // Channel by channel, lane by lane (SIMD).
                        let mut rgb = [[0f32; 8]; 3];
                        for x in 0..8 {
                            let (yv, cb, cr) = (yrow[x] + 128.0, cbs[x], crs[x]);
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
                        continue;
                    }
                    let (by, bx) = (my * v0 + j, mx * h0 + i);
                    let (rows, cols) = (luma.rows.of(by), luma.cols.of(bx));
                    for (c, p) in corr.iter().enumerate() {
                        if correction[c].len() != dst.0 * dw {
                            correction[c] = vec![0.0; dst.0 * dw];
                        }
                        weigh(p, rows, cols, &mut correction[c], dw);
                    }
                    *corrected = true;
                }
            }
        }
    }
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

/// A block's 8×8 samples as a full decode gives them (rounded and clamped to 0..=255), level
/// shift removed (as the accumulators hold it), into `p`.
fn samples(coeffs: &[i32; 64], p: &mut Samples) {
    // The decoder's own IDCT (SIMD, and the same integers a full decode gives).
    static IDCT: std::sync::OnceLock<Idct> = std::sync::OnceLock::new();
    let idct = IDCT.get_or_init(|| Idct::new(&DecoderOptions::default()));
    let mut scratch = *coeffs;
    let mut out = [0i16; 64];
    idct.run(&mut scratch, &mut out);
    for (row, src) in p.iter_mut().zip(out.chunks_exact(8)) {
        for (o, &v) in row.iter_mut().zip(src) {
            *o = (v - 128) as f32;
        }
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

/// `acc[r][c] += a_rᵀ · F · a_c` for the block's outputs, with `F` zero outside its top-left
/// `N × N` and its DC term left out. Plain f32 multiplies and adds in a fixed order (Rust never fuses them), so every
/// x86-64 CPU gives the same sums.
#[inline(always)]
fn accumulate<const N: usize>(
    coeffs: &[i32; 64],
    rows: &[Tap],
    cols: &[Tap],
    acc: &mut [f32],
    dw: usize,
) {
    // ft[u][v] = F[v][u], so that g_j = Σ_u ft[u] · a_cj[u] runs over v in SIMD lanes.
    let mut ft = [[0f32; N]; N];
    for v in 0..N {
        for u in 0..N {
            ft[u][v] = coeffs[v * 8 + u] as f32;
        }
    }
    ft[0][0] = 0.0; // the mean goes in with the DC grid (`Component::add_means`)
    // g[j][v] = Σ_u F[v][u] · a_cj[u]: the coefficient rows against each output column.
    let mut g = [[0f32; N]; MAX_SPAN];
    for (gj, tc) in g.iter_mut().zip(cols) {
        for (u, fu) in ft.iter().enumerate() {
            let a = tc.basis[u];
            for v in 0..N {
                gj[v] += fu[v] * a;
            }
        }
    }
    for tr in rows {
        let row = &mut acc[tr.out * dw..];
        for (gj, tc) in g.iter().zip(cols) {
            let mut s = 0.0;
            for v in 0..N {
                s += tr.basis[v] * gj[v];
            }
            row[tc.out] += s;
        }
    }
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
            let (r_at, b_at) = if swap_rb { (2, 0) } else { (0, 2) };
            let (ys, cbs, crs) = (&y.acc[..n], &cb.acc[..n], &cr.acc[..n]);
            let dst = &mut out[base..base + n * 3];
            match correction {
                Some([c0, c1, c2]) => {
                    let d = [&c0[..n], &c1[..n], &c2[..n]];
                    ycbcr_to_rgb::<true>([ys, cbs, crs], d, [r_at, b_at], dst);
                }
                None => ycbcr_to_rgb::<false>([ys, cbs, crs], [&[]; 3], [r_at, b_at], dst),
            }
        }
        _ => {}
    }
}

/// Interleaved RGB of the `ycc` planes (level shift removed from Y), plus the clamp's
/// correction `d` per channel when `CORRECT`; R goes to byte `rb.0` of a pixel, B to `rb.1`.
#[inline(always)]
fn ycbcr_to_rgb<const CORRECT: bool>(
    ycc: [&[f32]; 3],
    d: [&[f32]; 3],
    rb: [usize; 2],
    dst: &mut [u8],
) {
    // 16 pixels at a time: planar (SIMD), then interleaved. The last chunk, if short, is
    // padded from the planes' start (its extra lanes are computed and dropped).
    const L: usize = 16;
    let n = ycc[0].len();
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
        for (l, p) in px.chunks_exact_mut(3).enumerate() {
            p[rb[0]] = rgb[0][skip + l];
            p[1] = rgb[1][skip + l];
            p[rb[1]] = rgb[2][skip + l];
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
    }

    /// A frame shrunk on this path equals the full decode shrunk with exact (f64) area
    /// weights to within rounding, on a grayscale frame where the IDCT's clamp never bites.
    #[test]
    fn dct_domain_area_equals_the_area_mean_of_the_full_decode() {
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

    /// The AVX2 builds (coefficient blocks, then everything after entropy decoding) give the
    /// same bytes as the baseline builds, on a saturated colour frame (4:2:0, quality 50) that
    /// exercises the clamped blocks and the gamut correction.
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
        let run = |baseline: bool| {
            BASELINE.set(baseline);
            let mut planes = JpegPlanes::new((37, 51));
            let mut out = Vec::new();
            assert_eq!(planes.decode(&jpg, false, &mut out).unwrap(), Some((h, w)));
            assert!(
                planes.corrected,
                "the frame should need the gamut correction"
            );
            let clamped = planes.components.iter().any(|c| {
                c.at.iter()
                    .zip(&c.dc)
                    .any(|(&at, &m)| at != DC_ONLY && m == 0.0)
            });
            assert!(clamped, "the frame should have blocks the IDCT clamps");
            BASELINE.set(false);
            out
        };
        assert_eq!(run(false), run(true));
    }
}
