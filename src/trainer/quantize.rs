//! Residual k-means quantization (the built-in trainer's codebooks): each level clusters what
//! the previous levels left unexplained. Lloyd's algorithm with the assignment done as matrix
//! products (faer, fixed row blocks) and k-means++ seeding that is incremental (O(n·k·d)) and
//! drawn from the crate's version-stable PRNG, so codebooks are identical for a seed whatever
//! the thread count or dependency version. Pure numerics.
//!
//! linfa-clustering was measured and not kept: its Lloyd step compares every row with every
//! centroid in a scalar loop (3.5× slower than this on the demo's 1 800 chunks × 512 codes) and
//! its k-means++ recomputes all seed distances per seed (O(n·k²·d)).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::Invalid;
use crate::rng::Rng;

/// How the codebooks are fitted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitParams {
    /// Lloyd iterations per level at most.
    pub iterations: u64,
    /// Stop a level when its centroids move less than this (Euclidean, normalized units).
    pub tolerance: f64,
}

/// One level's codebook: `k × dim` centroids, row-major, in normalized units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Codebook {
    pub k: usize,
    pub centroids: Vec<f32>,
}

/// A fitted residual quantizer for `dim`-wide vectors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Quantizer {
    pub dim: usize,
    /// Per-dimension mean subtracted before quantizing.
    pub mean: Vec<f64>,
    /// One scale for the whole vector (root mean square of the centred training data), so the
    /// relative size of the dimensions is kept.
    pub scale: f64,
    pub levels: Vec<Codebook>,
}

/// What fitting reported, level by level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LevelReport {
    /// Codebook size requested.
    pub requested: usize,
    /// Codebook size used (capped by the number of samples).
    pub k: usize,
    /// ‖residual‖² / ‖centred input‖² after this level, on the training vectors.
    pub relative_error: f64,
}

/// The normalized form of `x` (`n × dim`, row-major).
fn normalize(x: &[f64], dim: usize, mean: &[f64], scale: f64) -> Vec<f64> {
    x.chunks(dim)
        .flat_map(|r| r.iter().zip(mean).map(move |(v, m)| (v - m) / scale))
        .collect()
}

/// k-means++ seeding with the incremental nearest-seed distance (each row is compared with the
/// newest seed only).
fn seed_plus_plus(x: &[f64], dim: usize, k: usize, rng: &mut Rng) -> Vec<f64> {
    let n = x.len() / dim;
    let mut seeds = Vec::with_capacity(k * dim);
    let first = (rng.next_u64() % n as u64) as usize;
    seeds.extend_from_slice(&x[first * dim..(first + 1) * dim]);
    let mut d2: Vec<f64> = x
        .par_chunks(dim)
        .map(|r| {
            r.iter()
                .zip(&seeds[..dim])
                .map(|(a, b)| (a - b) * (a - b))
                .sum()
        })
        .collect();
    for _ in 1..k {
        let total: f64 = d2.iter().sum();
        let pick = if total > 0.0 && total.is_finite() {
            let target = rng.uniform() * total;
            let mut acc = 0.0;
            let mut pick = n - 1;
            for (i, d) in d2.iter().enumerate() {
                acc += d;
                if acc > target {
                    pick = i;
                    break;
                }
            }
            pick
        } else {
            // every row coincides with a seed: any further seed is a duplicate
            0
        };
        let new = x[pick * dim..(pick + 1) * dim].to_vec();
        d2.par_iter_mut().zip(x.par_chunks(dim)).for_each(|(d, r)| {
            let e: f64 = r.iter().zip(&new).map(|(a, b)| (a - b) * (a - b)).sum();
            if e < *d {
                *d = e;
            }
        });
        seeds.extend_from_slice(&new);
    }
    seeds
}

/// Rows per block of the assignment products: fixed, so results never depend on threads.
const BLOCK: usize = 256;

/// The nearest centroid of every row of `x`, by one matrix product per block of rows
/// (argmin over c of ‖c‖² − 2 x·c; the first of equals).
pub fn assign(x: &[f64], dim: usize, cents: &[f64], k: usize, out: &mut [usize]) {
    let mut d2 = vec![0.0; out.len()];
    assign_dist(x, dim, cents, k, out, &mut d2);
}

/// [`assign`], also giving each row's squared distance to its centroid.
fn assign_dist(x: &[f64], dim: usize, cents: &[f64], k: usize, out: &mut [usize], d2: &mut [f64]) {
    use faer::linalg::matmul::matmul;
    use faer::{Accum, Mat, MatRef, Par};
    let cn: Vec<f64> = cents
        .chunks(dim)
        .map(|c| c.iter().map(|v| v * v).sum())
        .collect();
    let cm = MatRef::from_row_major_slice(cents, k, dim);
    x.par_chunks(BLOCK * dim)
        .zip(out.par_chunks_mut(BLOCK))
        .zip(d2.par_chunks_mut(BLOCK))
        .for_each(|((xb, ob), db)| {
            let rows = xb.len() / dim;
            let xm = MatRef::from_row_major_slice(xb, rows, dim);
            let mut g = Mat::<f64>::zeros(rows, k);
            matmul(
                g.as_mut(),
                Accum::Replace,
                xm,
                cm.transpose(),
                1.0,
                Par::Seq,
            );
            for (r, o) in ob.iter_mut().enumerate() {
                let mut best = (0usize, f64::INFINITY);
                for c in 0..k {
                    let d = cn[c] - 2.0 * g[(r, c)];
                    if d < best.1 {
                        best = (c, d);
                    }
                }
                *o = best.0;
                let xn: f64 = xb[r * dim..(r + 1) * dim].iter().map(|v| v * v).sum();
                db[r] = (best.1 + xn).max(0.0);
            }
        });
}

/// Lloyd iterations from `init`: assignment by matrix products ([`assign`]), centroids as
/// the means of their rows summed in row order; a cluster left empty takes the row farthest
/// from its centroid (sklearn's relocation). Stops when the centroids move less than the
/// tolerance (Frobenius norm).
pub fn lloyd(x: &[f64], dim: usize, init: Vec<f64>, k: usize, p: FitParams) -> Vec<f64> {
    let n = x.len() / dim;
    let mut cents = init;
    let mut labels = vec![0usize; n];
    let mut d2 = vec![0.0; n];
    for _ in 0..p.iterations.max(1) {
        assign_dist(x, dim, &cents, k, &mut labels, &mut d2);
        let mut sums = vec![0.0; k * dim];
        let mut counts = vec![0usize; k];
        for (r, &l) in x.chunks(dim).zip(&labels) {
            counts[l] += 1;
            for (s, v) in sums[l * dim..(l + 1) * dim].iter_mut().zip(r) {
                *s += v;
            }
        }
        let empty: Vec<usize> = (0..k).filter(|c| counts[*c] == 0).collect();
        if !empty.is_empty() {
            let mut far: Vec<usize> = (0..n).collect();
            far.sort_by(|a, b| d2[*b].total_cmp(&d2[*a]).then(a.cmp(b)));
            for (&c, &i) in empty.iter().zip(&far) {
                let old = labels[i];
                let row = &x[i * dim..(i + 1) * dim];
                for j in 0..dim {
                    sums[old * dim + j] -= row[j];
                    sums[c * dim + j] = row[j];
                }
                counts[old] -= 1;
                counts[c] = 1;
            }
        }
        let mut moved = 0.0;
        for c in 0..k {
            if counts[c] == 0 {
                continue;
            }
            for j in 0..dim {
                let v = sums[c * dim + j] / counts[c] as f64;
                let d = v - cents[c * dim + j];
                moved += d * d;
                cents[c * dim + j] = v;
            }
        }
        if moved.sqrt() < p.tolerance {
            break;
        }
    }
    cents
}

impl Quantizer {
    /// Fit levels of sizes `ks` on `x` (`n × dim`, row-major); `seed` fixes the seeding.
    pub fn fit(
        x: &[f64],
        dim: usize,
        ks: &[usize],
        p: FitParams,
        seed: u64,
    ) -> std::result::Result<(Quantizer, Vec<LevelReport>), Invalid> {
        let n = x.len() / dim.max(1);
        if dim == 0 || n == 0 {
            return Err("no vectors to quantize".into());
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err("non-finite value in the vectors to quantize".into());
        }
        let mut mean = vec![0.0; dim];
        for r in x.chunks(dim) {
            for (m, v) in mean.iter_mut().zip(r) {
                *m += v;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n as f64);
        let ss: f64 = x
            .chunks(dim)
            .map(|r| {
                r.iter()
                    .zip(&mean)
                    .map(|(v, m)| (v - m) * (v - m))
                    .sum::<f64>()
            })
            .sum();
        let scale = (ss / (n * dim) as f64).sqrt();
        let scale = if scale > 0.0 { scale } else { 1.0 };
        let mut resid = normalize(x, dim, &mean, scale);
        let energy0: f64 = resid.iter().map(|v| v * v).sum();
        let mut levels = Vec::new();
        let mut reports = Vec::new();
        for (li, &requested) in ks.iter().enumerate() {
            let k = requested.min(n).max(1);
            let mut rng = Rng::derive(seed, &format!("rvq-level-{li}"));
            let init = seed_plus_plus(&resid, dim, k, &mut rng);
            let cents = lloyd(&resid, dim, init, k, p);
            let cb = Codebook {
                k,
                centroids: cents.iter().map(|v| *v as f32).collect(),
            };
            // Residuals with the stored (f32) centroids, exactly as encoding sees them.
            let mut labels = vec![0usize; n];
            step(&mut resid, dim, &cb, &mut labels, None);
            let energy: f64 = resid.iter().map(|v| v * v).sum();
            reports.push(LevelReport {
                requested,
                k,
                relative_error: if energy0 > 0.0 { energy / energy0 } else { 0.0 },
            });
            levels.push(cb);
        }
        Ok((
            Quantizer {
                dim,
                mean,
                scale,
                levels,
            },
            reports,
        ))
    }

    /// Codes (one per level) and the quantized vector (the sum of the chosen centroids, in
    /// normalized units) of every row of `x` (`n × dim`).
    pub fn encode_batch(&self, x: &[f64]) -> Vec<(Vec<i64>, Vec<f32>)> {
        let dim = self.dim;
        let n = x.len() / dim;
        let mut r = normalize(x, dim, &self.mean, self.scale);
        let mut z = vec![0.0f64; n * dim];
        let mut codes = vec![Vec::with_capacity(self.levels.len()); n];
        let mut labels = vec![0usize; n];
        for cb in &self.levels {
            step(&mut r, dim, cb, &mut labels, Some(&mut z));
            for (c, l) in codes.iter_mut().zip(&labels) {
                c.push(*l as i64);
            }
        }
        codes
            .into_iter()
            .zip(z.chunks(dim))
            .map(|(c, zr)| (c, zr.iter().map(|v| *v as f32).collect()))
            .collect()
    }

    /// [`Quantizer::encode_batch`] of one row.
    pub fn encode(&self, row: &[f64]) -> (Vec<i64>, Vec<f32>) {
        self.encode_batch(row).pop().expect("one row")
    }
}

/// One quantization level: label every residual row with its nearest centroid, subtract it
/// (and add it to `z`).
fn step(r: &mut [f64], dim: usize, cb: &Codebook, labels: &mut [usize], z: Option<&mut [f64]>) {
    let cents: Vec<f64> = cb.centroids.iter().map(|v| *v as f64).collect();
    assign(r, dim, &cents, cb.k, labels);
    r.par_chunks_mut(dim)
        .zip(labels.par_iter())
        .for_each(|(row, &l)| {
            for (v, m) in row.iter_mut().zip(&cents[l * dim..(l + 1) * dim]) {
                *v -= m;
            }
        });
    if let Some(z) = z {
        z.par_chunks_mut(dim)
            .zip(labels.par_iter())
            .for_each(|(row, &l)| {
                for (v, m) in row.iter_mut().zip(&cents[l * dim..(l + 1) * dim]) {
                    *v += m;
                }
            });
    }
}

/// The `r` directions (unit rows, `r × dim`) along which the paired differences `diffs`
/// (`n × dim`, e.g. same-task opposite-mode swap partners) are largest: the top eigenvectors
/// of Σ d dᵀ.
pub fn principal_directions(
    diffs: &[f64],
    dim: usize,
    r: usize,
) -> std::result::Result<Vec<f64>, Invalid> {
    let r = r.min(dim);
    if r == 0 || diffs.is_empty() {
        return Ok(Vec::new());
    }
    let mut g = faer::Mat::<f64>::zeros(dim, dim);
    for d in diffs.chunks(dim) {
        for i in 0..dim {
            if d[i] == 0.0 {
                continue;
            }
            for j in 0..=i {
                g[(i, j)] += d[i] * d[j];
            }
        }
    }
    for i in 0..dim {
        for j in 0..i {
            g[(j, i)] = g[(i, j)];
        }
    }
    let (vecs, _) = crate::analysis::pca::top_eigen(g.as_ref(), r)?;
    let mut out = Vec::with_capacity(r * dim);
    for c in 0..r {
        out.extend((0..dim).map(|i| vecs[(i, c)]));
    }
    Ok(out)
}

/// Remove the components of `v` along the unit `dirs` (rows of `dim`).
pub fn project_out(v: &mut [f64], dirs: &[f64]) {
    let dim = v.len();
    for u in dirs.chunks(dim) {
        let dot: f64 = v.iter().zip(u).map(|(a, b)| a * b).sum();
        for (a, b) in v.iter_mut().zip(u) {
            *a -= dot * b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blobs(n_per: usize, seed: u64) -> Vec<f64> {
        let mut rng = Rng::new(seed);
        let centres = [[0.0, 0.0], [5.0, 5.0], [-5.0, 5.0]];
        let mut x = Vec::new();
        for c in centres {
            for _ in 0..n_per {
                x.push(c[0] + 0.1 * rng.normal());
                x.push(c[1] + 0.1 * rng.normal());
            }
        }
        x
    }

    const P: FitParams = FitParams {
        iterations: 50,
        tolerance: 1e-6,
    };

    #[test]
    fn first_level_finds_separated_blobs() {
        let x = blobs(50, 1);
        let (q, rep) = Quantizer::fit(&x, 2, &[3, 4], P, 0).unwrap();
        let codes: Vec<i64> = x.chunks(2).map(|r| q.encode(r).0[0]).collect();
        for b in 0..3 {
            let c = &codes[b * 50..(b + 1) * 50];
            assert!(c.iter().all(|v| *v == c[0]), "blob {b} split: {c:?}");
        }
        assert_ne!(codes[0], codes[50]);
        assert_ne!(codes[50], codes[100]);
        assert!(rep[0].relative_error < 0.01, "{rep:?}");
        assert!(rep[1].relative_error <= rep[0].relative_error);
    }

    #[test]
    fn deterministic_and_capped_by_samples() {
        let x = blobs(2, 3); // 6 rows
        let (a, ra) = Quantizer::fit(&x, 2, &[64, 512], P, 9).unwrap();
        let (b, _) = Quantizer::fit(&x, 2, &[64, 512], P, 9).unwrap();
        assert_eq!(a, b);
        assert_eq!(ra[0].k, 6);
        assert_eq!(ra[0].requested, 64);
        // six centroids for six rows: nothing left to explain
        assert!(ra[0].relative_error < 1e-9, "{ra:?}");
    }

    #[test]
    fn encoding_reconstructs_within_the_reported_error() {
        let x = blobs(40, 5);
        let (q, rep) = Quantizer::fit(&x, 2, &[3, 8, 8], P, 2).unwrap();
        let mut err = 0.0;
        let mut tot = 0.0;
        for r in x.chunks(2) {
            let (_, z) = q.encode(r);
            for d in 0..2 {
                let v = (r[d] - q.mean[d]) / q.scale;
                err += (v - z[d] as f64).powi(2);
                tot += v * v;
            }
        }
        let rel = err / tot;
        assert!(
            (rel - rep[2].relative_error).abs() < 1e-6,
            "{rel} vs {rep:?}"
        );
    }

    #[test]
    fn paired_directions_are_found_and_removed() {
        // differences along (1, 1, 0)/√2 with a little noise along z
        let mut rng = Rng::new(4);
        let mut d = Vec::new();
        for _ in 0..200 {
            let a = rng.normal();
            d.extend([a, a, 0.01 * rng.normal()]);
        }
        let u = principal_directions(&d, 3, 1).unwrap();
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!(
            (u[0].abs() - h).abs() < 1e-3 && (u[1].abs() - h).abs() < 1e-3,
            "{u:?}"
        );
        let mut v = vec![2.0, 0.0, 5.0];
        project_out(&mut v, &u);
        assert!(
            (v[0] + v[1]).abs() < 1e-2 && (v[2] - 5.0).abs() < 1e-2,
            "{v:?}"
        );
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(Quantizer::fit(&[], 2, &[4], P, 0).is_err());
        assert!(Quantizer::fit(&[1.0, f64::NAN], 2, &[4], P, 0).is_err());
    }
}
