//! JPEG frames decoded straight to a smaller size: every coefficient block is area-averaged
//! into the output grid in the DCT domain, per component on its own sampling grid (chroma is
//! never upsampled), and only the output pixels are colour-converted.
//!
//! Why: shrinking a 480×640 frame to 128×128 throws away 18 of every 19 pixels, yet a full
//! decode runs the IDCT, upsamples chroma and colour-converts all of them. Area averaging is
//! linear, and so is the IDCT: output pixel `(r, c)` of a component is
//! `128 + Σ_blocks a_rᵀ · F · a_c`, where `F` is a block's dequantized coefficients and `a_r`
//! (`a_c`) is the IDCT basis weighted by how much of output row `r` (column `c`) each of the
//! block's 8 rows (columns) covers, exactly the coverage `cv2.resize(…, INTER_AREA)` uses.
//! A block overlaps ~3 × 3 outputs at 480×640 → 128×128, and most blocks have few non-zero
//! coefficients, so this costs less than the IDCT alone. What is left is the entropy decoding,
//! which no scale can shrink. Colour conversion is linear too, so it commutes with the
//! averaging; the clamp to 0..=255 and the rounding do not, hence an accuracy contract (every
//! channel within ±2 of OpenCV's `cv2.resize(cv2.imdecode(…), INTER_AREA)`, tested in
//! `tests/python/test_jpeg_resize.py`) instead of bit-equality with a full decode.

use crate::error::Invalid;
use zune_core::bytestream::ZCursor;
use zune_core::options::DecoderOptions;
use zune_jpeg::JpegDecoder;
use zune_jpeg::blocks::{BlockLayout, BlockSink};

/// Most outputs one block row (column) may touch on this path; frames enlarged further along
/// an axis are decoded in full.
const MAX_SPAN: usize = 12;

/// Reusable per-thread state: the output-size accumulators of the last frame and the axis
/// weights (kept while the frame layout stays the same).
pub(super) struct JpegPlanes {
    dst: (usize, usize),
    layout: Option<BlockLayout>,
    components: Vec<Component>,
    /// False when the layout cannot take this path (see [`MAX_SPAN`]).
    usable: bool,
    /// The last three MCU rows' blocks (three-component frames), for the gamut check: a row
    /// is checked once the row below it is decoded, as upsampling reads chroma across rows.
    rows: Vec<McuRow>,
    /// Blocks per MCU, MCUs per row, MCUs decoded this frame.
    mcu_size: usize,
    mcus_per_row: usize,
    mcus_done: usize,
    /// Per component: first block's offset within an MCU, sampling factors, coded samples
    /// `(rows, cols)`.
    offsets: Vec<usize>,
    sampling: Vec<(usize, usize)>,
    coded: Vec<(usize, usize)>,
    /// False once a block arrived out of the expected order (the frame is decoded in full).
    in_order: bool,
    /// Per RGB channel, `dst`-size sums of `clamp(rgb) − rgb` over pixels the colour
    /// conversion takes out of 0..=255 (see [`JpegPlanes::finish_mcu`]).
    correction: [Vec<f32>; 3],
    corrected: bool,
}

/// A block kept until its gamut check: its place, the coefficients a decoder could have
/// made non-zero (the rest are zero) and its sample range bound.
struct McuBlock {
    component: usize,
    bx: usize,
    by: usize,
    /// `coeffs[at..at + kept]` of the row's arena are the first `kept` coefficients.
    at: usize,
    kept: usize,
    range: (f32, f32),
}

/// A block's 8×8 samples, level shift removed.
type Samples = [[f32; 8]; 8];

/// One MCU row's blocks in decoding order, their samples once rebuilt, and the MCUs whose
/// colours may leave 0..=255.
#[derive(Default)]
struct McuRow {
    index: usize,
    blocks: Vec<McuBlock>,
    coeffs: Vec<i32>,
    rebuilt: Vec<Option<Box<[[f32; 8]; 8]>>>,
    out_of_gamut: Vec<usize>,
}

/// One component's accumulated output, and how its blocks map onto the output grid.
struct Component {
    rows: AxisBasis,
    cols: AxisBasis,
    /// `dst.0 × dst.1` sums of `a_rᵀ F a_c` (the level shift is added at conversion).
    acc: Vec<f32>,
    got: usize,
    want: usize,
}

/// For each block index along one axis, the outputs it overlaps and for each the sample
/// weights `w[x]` of the block's 8 samples and the weighted basis
/// `a[u] = Σ_x w[x] · C(u)/2 · cos((2x + 1)uπ/16)`.
struct AxisBasis {
    /// Per block: `(start, len)` into `entries`.
    spans: Vec<(usize, usize)>,
    entries: Vec<Tap>,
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
        AxisBasis { spans, entries }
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
            rows: Vec::new(),
            mcu_size: 0,
            mcus_per_row: 0,
            mcus_done: 0,
            offsets: Vec::new(),
            sampling: Vec::new(),
            coded: Vec::new(),
            in_order: true,
            correction: Default::default(),
            corrected: false,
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
        if !decoded || !self.usable || self.components.iter().any(|c| c.got != c.want) {
            return Ok(None);
        }
        if self.mcu_size > 0 && self.mcus_per_row > 0 {
            let rows = self.mcus_done / self.mcus_per_row;
            if rows > 0 {
                self.check_row(rows - 1);
            }
        }
        if !self.in_order {
            return Ok(None);
        }
        let correction = self.corrected.then_some(&self.correction);
        convert(&self.components, correction, swap_rb, out);
        Ok(Some(src))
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
                    Component {
                        rows: AxisBasis::new(layout.height, fy, sh, c.block_rows, dst.0),
                        cols: AxisBasis::new(layout.width, fx, sw, c.block_cols, dst.1),
                        acc: vec![0.0; dst.0 * dst.1],
                        got: 0,
                        want: c.block_cols * c.block_rows,
                    }
                })
                .collect();
            self.usable = self
                .components
                .iter()
                .all(|c| c.rows.widest() <= MAX_SPAN && c.cols.widest() <= MAX_SPAN);
            self.layout = Some(layout.clone());
        }
        for c in &mut self.components {
            c.acc.fill(0.0);
            c.got = 0;
        }
        self.mcu_size = 0;
        self.mcus_done = 0;
        self.in_order = true;
        if layout.components.len() == 3 {
            self.sampling = layout
                .components
                .iter()
                .map(|c| (c.h_samp, c.v_samp))
                .collect();
            self.offsets = self
                .sampling
                .iter()
                .scan(0, |at, &(h, v)| {
                    let o = *at;
                    *at += h * v;
                    Some(o)
                })
                .collect();
            self.mcu_size = self.sampling.iter().map(|(h, v)| h * v).sum();
            self.mcus_per_row = layout.components[0].block_cols / layout.components[0].h_samp;
            self.coded = layout
                .components
                .iter()
                .map(|c| {
                    (
                        (layout.height * c.v_samp).div_ceil(layout.v_max),
                        (layout.width * c.h_samp).div_ceil(layout.h_max),
                    )
                })
                .collect();
            self.rows.resize_with(3, McuRow::default);
            for r in &mut self.rows {
                r.index = usize::MAX;
                r.blocks.clear();
                r.coeffs.clear();
                r.rebuilt.clear();
                r.out_of_gamut.clear();
            }
        }
        if self.corrected {
            self.correction.iter_mut().for_each(|c| c.fill(0.0));
            self.corrected = false;
        }
    }

    fn block(&mut self, component: usize, bx: usize, by: usize, coeffs: &[i32; 64], len: usize) {
        let dw = self.dst.1;
        let Some(c) = self.components.get_mut(component) else {
            return;
        };
        c.got += 1;
        let (rows, cols) = (c.rows.of(by), c.cols.of(bx));
        let range = if len <= 1 {
            // DC only: the block is flat at the decoder's own rounding of DC/8 + 128.
            let v = (((coeffs[0] + 4 + 1024) >> 3).clamp(0, 255) - 128) as f32;
            for tr in rows {
                let row = &mut c.acc[tr.out * dw..];
                let vr = v * tr.share;
                for tc in cols {
                    row[tc.out] += vr * tc.share;
                }
            }
            (v + 128.0, v + 128.0)
        } else {
            // The reconstruction stays within 128 + DC/8 ± Σ|AC|/4 (every product of two basis
            // functions is at most ¼): inside 0..=255 the decoder's clamp cannot bite and the
            // linear form is exact; otherwise rebuild the block's samples, clamp them, and
            // weight those. Only the top-left 4×4 can be non-zero when the last coded zig-zag
            // index is < 10.
            let n = if len <= 10 { 4 } else { 8 };
            let ac: i32 = coeffs
                .chunks_exact(8)
                .take(n)
                .flat_map(|r| &r[..n])
                .map(|x| x.abs())
                .sum::<i32>()
                - coeffs[0].abs();
            let mean = 128.0 + coeffs[0] as f32 / 8.0;
            let spread = ac as f32 / 4.0;
            if !(rows.is_empty() || cols.is_empty()) {
                if mean - spread < 0.0 || mean + spread > 255.0 {
                    weigh(&samples(coeffs), rows, cols, &mut c.acc, dw);
                } else if n == 4 {
                    accumulate::<4>(coeffs, rows, cols, &mut c.acc, dw);
                } else {
                    accumulate::<8>(coeffs, rows, cols, &mut c.acc, dw);
                }
            }
            ((mean - spread).max(0.0), (mean + spread).min(255.0))
        };
        if self.mcu_size == 0 {
            return;
        }
        let row = self.mcus_done / self.mcus_per_row.max(1);
        let slot = &mut self.rows[row % 3];
        if slot.index != row {
            slot.index = row;
            slot.blocks.clear();
            slot.coeffs.clear();
            slot.rebuilt.clear();
            slot.out_of_gamut.clear();
        }
        let kept = if len <= 1 {
            1
        } else if len <= 10 {
            32
        } else {
            64
        };
        slot.blocks.push(McuBlock {
            component,
            bx,
            by,
            at: slot.coeffs.len(),
            kept,
            range,
        });
        slot.coeffs.extend_from_slice(&coeffs[..kept]);
        slot.rebuilt.push(None);
        if slot.blocks.len().is_multiple_of(self.mcu_size) {
            let m = slot.blocks.len() / self.mcu_size - 1;
            if may_leave_gamut(&slot.blocks[m * self.mcu_size..]) {
                slot.out_of_gamut.push(m);
            }
            self.mcus_done += 1;
            if self.mcus_done.is_multiple_of(self.mcus_per_row) && row > 0 {
                self.check_row(row - 1);
            }
        }
    }
}

/// Whether an MCU's R, G or B may leave 0..=255, bounded from its blocks' sample ranges.
fn may_leave_gamut(mcu: &[McuBlock]) -> bool {
    let mut lo = [f32::MAX; 3];
    let mut hi = [f32::MIN; 3];
    for b in mcu {
        let k = b.component.min(2);
        lo[k] = lo[k].min(b.range.0);
        hi[k] = hi[k].max(b.range.1);
    }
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
    // Overshoots below one level are left alone: the clamp moves no output by more.
    !bounds.iter().all(|&(l, h)| l >= -1.0 && h <= 256.0)
}

impl JpegPlanes {
    /// The samples of block `(k, bx, by)` if its MCU row is still kept (rebuilt once).
    fn rebuilt(&mut self, k: usize, bx: usize, by: usize) -> Option<[[f32; 8]; 8]> {
        let (h, v) = self.sampling[k];
        let row = by / v;
        let slot = &mut self.rows[row % 3];
        if slot.index != row {
            return None;
        }
        let at = (bx / h) * self.mcu_size + self.offsets[k] + (by % v) * h + bx % h;
        let b = slot.blocks.get(at)?;
        if (b.component, b.bx, b.by) != (k, bx, by) {
            self.in_order = false;
            return None;
        }
        let coeffs = &slot.coeffs[b.at..b.at + b.kept];
        Some(**slot.rebuilt[at].get_or_insert_with(|| {
            let mut full = [0; 64];
            full[..coeffs.len()].copy_from_slice(coeffs);
            Box::new(samples(&full))
        }))
    }

    /// Colour conversion commutes with the averaging except where it leaves 0..=255 and a
    /// full decode clamps each pixel (saturated colours, chroma ringing). For each MCU of
    /// row `row` that may (see [`may_leave_gamut`]), rebuild its pixels as a decoder does
    /// (chroma by the same fancy upsampling, from the rows above and below too) and add what
    /// the clamp changes, `clamp(rgb) − rgb`, to the correction the conversion adds back.
    fn check_row(&mut self, row: usize) {
        let slot = &self.rows[row % 3];
        if slot.index != row || slot.out_of_gamut.is_empty() {
            return;
        }
        let mcus = slot.out_of_gamut.clone();
        let Some(layout) = self.layout.clone() else {
            return;
        };
        let (h_max, v_max) = (layout.h_max, layout.v_max);
        let (h0, v0) = self.sampling[0];
        let dw = self.dst.1;
        for m in mcus {
            // Each chroma component's samples over the MCU, one sample of margin around.
            let mut patches = Vec::with_capacity(2);
            for k in 1..3 {
                let (h, v) = self.sampling[k];
                let (rows_k, cols_k) = self.coded[k];
                let (y0, x0) = (row * v * 8, m * h * 8);
                let (ph, pw) = (v * 8 + 2, h * 8 + 2);
                let mut patch = vec![0f32; ph * pw];
                let mut cache: Vec<((usize, usize), Option<Samples>)> = Vec::new();
                for py in 0..ph {
                    for px in 0..pw {
                        let cy = (y0 + py).saturating_sub(1).min(rows_k.max(1) - 1);
                        let cx = (x0 + px).saturating_sub(1).min(cols_k.max(1) - 1);
                        let key = (cx / 8, cy / 8);
                        let blk = match cache.iter().find(|e| e.0 == key) {
                            Some(e) => e.1,
                            None => {
                                let b = self.rebuilt(k, key.0, key.1);
                                cache.push((key, b));
                                b
                            }
                        };
                        patch[py * pw + px] = match blk {
                            Some(b) => b[cy % 8][cx % 8],
                            // the row below is not decoded yet only past the image's end
                            None => f32::NAN,
                        };
                    }
                }
                // Samples no kept row holds (never inside the MCU): the nearest one's value.
                for py in 0..ph {
                    for px in 0..pw {
                        if patch[py * pw + px].is_nan() {
                            let (qy, qx) = (py.clamp(1, ph - 2), px.clamp(1, pw - 2));
                            patch[py * pw + px] = patch[qy * pw + qx];
                        }
                    }
                }
                patches.push((patch, pw, y0, x0, h, v));
            }
            for j in 0..v0 {
                for i in 0..h0 {
                    let (by, bx) = (row * v0 + j, m * h0 + i);
                    let Some(ys) = self.rebuilt(0, bx, by) else {
                        continue;
                    };
                    let mut corr = [[[0f32; 8]; 8]; 3];
                    let mut any = false;
                    for (y, yrow) in ys.iter().enumerate() {
                        for (x, &yv) in yrow.iter().enumerate() {
                            let (ly, lx) = (by * 8 + y, bx * 8 + x);
                            let mut chroma = [0f32; 2];
                            for (ch, (patch, pw, y0, x0, h, v)) in chroma.iter_mut().zip(&patches) {
                                let ty = fancy(ly, v_max / v);
                                let tx = fancy(lx, h_max / h);
                                let mut acc = 0.0;
                                for (cy, wy) in ty {
                                    for (cx, wx) in tx {
                                        let (py, px) = (cy + 1 - y0, cx + 1 - x0);
                                        acc += wy * wx * patch[py * pw + px];
                                    }
                                }
                                *ch = acc;
                            }
                            let yv = yv + 128.0;
                            let [cb, cr] = chroma;
                            let rgb = [
                                yv + 1.402 * cr,
                                yv - 0.344_136 * cb - 0.714_136 * cr,
                                yv + 1.772 * cb,
                            ];
                            for (c, v) in rgb.into_iter().enumerate() {
                                let d = v.clamp(0.0, 255.0) - v;
                                if d != 0.0 {
                                    corr[c][y][x] = d;
                                    any = true;
                                }
                            }
                        }
                    }
                    if !any {
                        continue;
                    }
                    let luma = &self.components[0];
                    let (rows, cols) = (luma.rows.of(by), luma.cols.of(bx));
                    for (c, p) in corr.iter().enumerate() {
                        if self.correction[c].len() != self.dst.0 * dw {
                            self.correction[c] = vec![0.0; self.dst.0 * dw];
                        }
                        weigh(p, rows, cols, &mut self.correction[c], dw);
                    }
                    self.corrected = true;
                }
            }
        }
    }
}

/// The chroma samples (index, weight) a decoder's fancy upsampling blends for pixel `l` of a
/// `f`× subsampled axis: ¾ of the nearer sample and ¼ of the next (indices may be one past
/// either end; the patch holds the edge's value there). Other factors replicate.
fn fancy(l: usize, f: usize) -> [(usize, f32); 2] {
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

/// A block's 8×8 samples by the orthonormal IDCT, rounded and clamped to 0..=255 as a
/// decoder does, level shift removed (as the accumulators hold it).
fn samples(coeffs: &[i32; 64]) -> [[f32; 8]; 8] {
    let m = idct_matrix();
    // t[v][x] = Σ_u F[v][u] · M[x][u], then p[y][x] = Σ_v M[y][v] · t[v][x].
    let mut t = [[0f32; 8]; 8];
    for (v, tv) in t.iter_mut().enumerate() {
        for (x, o) in tv.iter_mut().enumerate() {
            *o = (0..8).map(|u| coeffs[v * 8 + u] as f32 * m[x][u]).sum();
        }
    }
    let mut p = [[0f32; 8]; 8];
    for (y, py) in p.iter_mut().enumerate() {
        for (x, o) in py.iter_mut().enumerate() {
            let s: f32 = (0..8).map(|v| m[y][v] * t[v][x]).sum();
            // Non-negative after the clamp, so truncation rounds (no libm floor call).
            *o = (((s + 128.0).clamp(0.0, 255.0) + 0.5) as i32 - 128) as f32;
        }
    }
    p
}

/// `acc[r][c] += Σ_y Σ_x w_r[y] · w_c[x] · p[y][x]`: 8×8 values weighted into the outputs.
fn weigh(p: &[[f32; 8]; 8], rows: &[Tap], cols: &[Tap], acc: &mut [f32], dw: usize) {
    for tr in rows {
        let row = &mut acc[tr.out * dw..];
        for tc in cols {
            let mut s = 0.0;
            for (y, py) in p.iter().enumerate() {
                let mut sx = 0.0;
                for x in 0..8 {
                    sx += py[x] * tc.weights[x];
                }
                s += tr.weights[y] * sx;
            }
            row[tc.out] += s;
        }
    }
}

/// `M[x][u] = C(u)/2 · cos((2x + 1)uπ/16)`, the orthonormal 8-point IDCT.
fn idct_matrix() -> &'static [[f32; 8]; 8] {
    static M: std::sync::OnceLock<[[f32; 8]; 8]> = std::sync::OnceLock::new();
    M.get_or_init(|| {
        let mut m = [[0f32; 8]; 8];
        for (x, row) in m.iter_mut().enumerate() {
            for (u, v) in row.iter_mut().enumerate() {
                let cu = if u == 0 {
                    std::f64::consts::FRAC_1_SQRT_2
                } else {
                    1.0
                };
                *v = (cu / 2.0
                    * ((2 * x + 1) as f64 * u as f64 * std::f64::consts::PI / 16.0).cos())
                    as f32;
            }
        }
        m
    })
}

/// `acc[r][c] += a_rᵀ · F · a_c` for the block's outputs, with `F` zero outside its top-left
/// `N × N`. Plain f32 multiplies and adds in a fixed order (Rust never fuses them), so every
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
fn convert(
    components: &[Component],
    correction: Option<&[Vec<f32>; 3]>,
    swap_rb: bool,
    out: &mut Vec<u8>,
) {
    let q = |v: f32| (v.clamp(0.0, 255.0) + 0.5) as u8;
    match components {
        [y] => {
            out.reserve(y.acc.len() * 3);
            for &v in &y.acc {
                let g = q(v + 128.0);
                out.extend_from_slice(&[g, g, g]);
            }
        }
        [y, cb, cr, ..] => {
            out.reserve(y.acc.len() * 3);
            for (i, ((&y, &cb), &cr)) in y.acc.iter().zip(&cb.acc).zip(&cr.acc).enumerate() {
                let y = y + 128.0;
                let mut rgb = [
                    y + 1.402 * cr,
                    y - 0.344_136 * cb - 0.714_136 * cr,
                    y + 1.772 * cb,
                ];
                if let Some(c) = correction {
                    for (v, c) in rgb.iter_mut().zip(c) {
                        *v += c[i];
                    }
                }
                let [r, g, b] = rgb.map(q);
                out.extend_from_slice(&if swap_rb { [b, g, r] } else { [r, g, b] });
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
