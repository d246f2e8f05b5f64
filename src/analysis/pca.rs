//! Principal component analysis as `sklearn.decomposition.PCA`: mean-centred, never scaled,
//! explained variance with ddof = 1, and sklearn's sign convention (each component's
//! largest-|loading| entry positive). Two solvers: an exact one (eigendecomposition of the
//! covariance or of the Gram matrix, whichever is smaller) and a randomized subspace
//! iteration for large matrices, which stops once its Ritz vectors stop moving.
//!
//! Rows may be stored as `f32` or `f64`; all arithmetic is in `f64` (rows are centred into an
//! `f64` scratch block, so the centred matrix is never materialized). Work is split into a
//! fixed number of row groups whose partial sums are added in group order, so the result is
//! bit-identical for any thread count. faer does the dense products, sequentially per group.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par, Side};
use rayon::prelude::*;

use crate::error::Invalid;
use crate::rng::Rng;

/// A matrix element type that can be read as `f64`.
pub trait Sample: Copy + Send + Sync + 'static {
    fn to_f64(self) -> f64;
}
impl Sample for f32 {
    fn to_f64(self) -> f64 {
        self as f64
    }
}
impl Sample for f64 {
    fn to_f64(self) -> f64 {
        self
    }
}

/// Which solver to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Solver {
    /// Exact when the smaller dimension is at most [`EXACT_MAX_DIM`], randomized otherwise.
    Auto,
    Exact,
    Randomized,
}

/// `Auto` uses the exact solver up to this many features (or rows, if fewer).
pub const EXACT_MAX_DIM: usize = 1000;

/// Options of [`fit`].
#[derive(Debug, Clone, Copy)]
pub struct Options {
    pub n_components: usize,
    pub solver: Solver,
    /// Seed of the randomized solver's starting subspace.
    pub seed: u64,
    /// Randomized solver: stop when no top component moves by more than this (L2 norm of the
    /// change of a unit vector) from one iteration to the next.
    pub tol: f64,
    /// Randomized solver: at most this many power iterations.
    pub max_iter: usize,
    /// Randomized solver: extra dimensions of the iterated subspace (sklearn's n_oversamples).
    pub oversamples: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            n_components: 2,
            solver: Solver::Auto,
            seed: 0,
            tol: 1e-10,
            max_iter: 60,
            oversamples: 10,
        }
    }
}

/// A fitted PCA.
#[derive(Debug, Clone)]
pub struct Pca {
    pub n_features: usize,
    pub mean: Vec<f64>,
    /// `n_components × n_features`, row-major; unit rows.
    pub components: Vec<f64>,
    pub explained_variance: Vec<f64>,
    pub explained_variance_ratio: Vec<f64>,
    /// The solver that ran (never `Auto`).
    pub solver: Solver,
    /// Power iterations of the randomized solver (0 for the exact one).
    pub iterations: usize,
}

/// Rows per row group: fixed, so partial sums never depend on the thread count.
const GROUPS: usize = 64;

fn groups(n: usize) -> Vec<(usize, usize)> {
    let g = GROUPS.min(n).max(1);
    (0..g).map(|i| (i * n / g, (i + 1) * n / g)).collect()
}

/// Rows per centred scratch block, so that a block stays in cache across the two products.
fn block_rows(d: usize) -> usize {
    (131_072 / d.max(1)).clamp(8, 512)
}

/// Call `f` with each block of rows `a..b` of `x`, centred into an `f64` scratch matrix.
fn for_each_centred_block<T: Sample>(
    x: &[T],
    d: usize,
    mean: &[f64],
    (a, b): (usize, usize),
    mut f: impl FnMut(MatRef<'_, f64>),
) {
    let br = block_rows(d);
    let mut buf = Vec::new();
    let mut r = a;
    while r < b {
        let e = (r + br).min(b);
        center_into(&x[r * d..e * d], d, mean, &mut buf);
        f(MatRef::from_row_major_slice(&buf, e - r, d));
        r = e;
    }
}

fn center_into<T: Sample>(x: &[T], d: usize, mean: &[f64], out: &mut Vec<f64>) {
    out.clear();
    out.extend(
        x.chunks_exact(d)
            .flat_map(|r| r.iter().zip(mean).map(|(v, m)| v.to_f64() - m)),
    );
}

/// Column means and the total variance Σ_j var(x_j) (ddof = 1).
fn mean_and_total_var<T: Sample>(x: &[T], n: usize, d: usize) -> (Vec<f64>, f64) {
    let gs = groups(n);
    let sums: Vec<Vec<f64>> = gs
        .par_iter()
        .map(|&(a, b)| {
            let mut s = vec![0.0; d];
            for r in x[a * d..b * d].chunks_exact(d) {
                for (acc, v) in s.iter_mut().zip(r) {
                    *acc += v.to_f64();
                }
            }
            s
        })
        .collect();
    let mut mean = vec![0.0; d];
    for s in &sums {
        for (m, v) in mean.iter_mut().zip(s) {
            *m += v;
        }
    }
    for m in &mut mean {
        *m /= n as f64;
    }
    let sq: Vec<f64> = gs
        .par_iter()
        .map(|&(a, b)| {
            let mut s = 0.0;
            for r in x[a * d..b * d].chunks_exact(d) {
                for (v, m) in r.iter().zip(&mean) {
                    let c = v.to_f64() - m;
                    s += c * c;
                }
            }
            s
        })
        .collect();
    (mean, sq.iter().sum::<f64>() / (n as f64 - 1.0))
}

/// Fit a PCA to the `n × d` row-major matrix `x`.
pub fn fit<T: Sample>(x: &[T], n: usize, d: usize, opt: Options) -> Result<Pca, Invalid> {
    let k = opt.n_components;
    if x.len() != n * d {
        return Err(format!("matrix of {} values is not {n} × {d}", x.len()).into());
    }
    if n < 2 {
        return Err(format!("PCA needs at least 2 rows to fit, got {n}").into());
    }
    if k == 0 || k > n.min(d) {
        return Err(format!(
            "{k} components asked of a {n} × {d} matrix (at most {})",
            n.min(d)
        )
        .into());
    }
    faer::set_global_parallelism(Par::Seq);
    let (mean, total_var) = mean_and_total_var(x, n, d);
    let solver = match opt.solver {
        Solver::Auto if n.min(d) <= EXACT_MAX_DIM => Solver::Exact,
        Solver::Auto => Solver::Randomized,
        s => s,
    };
    let (mut comps, eig, iterations) = match solver {
        Solver::Exact if d <= n => {
            let (c, e) = exact_covariance(x, n, d, &mean, k)?;
            (c, e, 0)
        }
        Solver::Exact => {
            let (c, e) = exact_gram(x, n, d, &mean, k)?;
            (c, e, 0)
        }
        _ => randomized(x, n, d, &mean, opt)?,
    };
    flip_signs(&mut comps, d);
    let explained_variance: Vec<f64> = eig.iter().map(|l| l.max(0.0) / (n as f64 - 1.0)).collect();
    let explained_variance_ratio = explained_variance
        .iter()
        .map(|v| {
            if total_var > 0.0 {
                v / total_var
            } else {
                f64::NAN
            }
        })
        .collect();
    Ok(Pca {
        n_features: d,
        mean,
        components: comps,
        explained_variance,
        explained_variance_ratio,
        solver,
        iterations,
    })
}

/// sklearn's `svd_flip(u_based_decision=False)`: the largest-|value| entry of each component
/// (the first such, as `argmax`) is made positive.
fn flip_signs(comps: &mut [f64], d: usize) {
    for row in comps.chunks_exact_mut(d) {
        let mut best = 0;
        for (j, v) in row.iter().enumerate() {
            if v.abs() > row[best].abs() {
                best = j;
            }
        }
        if row[best] < 0.0 {
            for v in row.iter_mut() {
                *v = -*v;
            }
        }
    }
}

/// Top-k eigenpairs of a symmetric matrix, largest first: (vectors as columns, values).
pub(crate) fn top_eigen(a: MatRef<'_, f64>, k: usize) -> Result<(Mat<f64>, Vec<f64>), Invalid> {
    let m = a.nrows();
    let evd = a
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| format!("eigendecomposition failed: {e:?}"))?;
    let (u, s) = (evd.U(), evd.S());
    let mut vecs = Mat::<f64>::zeros(m, k);
    let mut vals = Vec::with_capacity(k);
    for i in 0..k {
        let src = m - 1 - i;
        vals.push(s[src]);
        for r in 0..m {
            vecs[(r, i)] = u[(r, src)];
        }
    }
    Ok((vecs, vals))
}

/// Exact, d ≤ n: eigenvectors of the covariance XcᵀXc.
fn exact_covariance<T: Sample>(
    x: &[T],
    n: usize,
    d: usize,
    mean: &[f64],
    k: usize,
) -> Result<(Vec<f64>, Vec<f64>), Invalid> {
    // few enough groups that their d × d partials stay within ~256 MB
    let max_groups = (256 * 1024 * 1024 / (8 * d * d)).clamp(1, GROUPS);
    let g = max_groups.min(n);
    let gs: Vec<(usize, usize)> = (0..g).map(|i| (i * n / g, (i + 1) * n / g)).collect();
    let partials: Vec<Mat<f64>> = gs
        .par_iter()
        .map(|&g| {
            let mut c = Mat::<f64>::zeros(d, d);
            for_each_centred_block(x, d, mean, g, |bc| {
                matmul(c.as_mut(), Accum::Add, bc.transpose(), bc, 1.0, Par::Seq);
            });
            c
        })
        .collect();
    let mut c = Mat::<f64>::zeros(d, d);
    for p in &partials {
        c += p;
    }
    let (v, vals) = top_eigen(c.as_ref(), k)?;
    Ok((columns_as_rows(v.as_ref()), vals))
}

/// The columns of a `d × k` matrix as a row-major `k × d` vector (components as rows).
fn columns_as_rows(m: MatRef<'_, f64>) -> Vec<f64> {
    let (d, k) = (m.nrows(), m.ncols());
    let mut out = vec![0.0; k * d];
    for c in 0..k {
        for j in 0..d {
            out[c * d + j] = m[(j, c)];
        }
    }
    out
}

/// Exact, n < d: eigenvectors u of the Gram matrix XcXcᵀ, components Xcᵀu / √λ.
fn exact_gram<T: Sample>(
    x: &[T],
    n: usize,
    d: usize,
    mean: &[f64],
    k: usize,
) -> Result<(Vec<f64>, Vec<f64>), Invalid> {
    let mut xc = Vec::new();
    center_into(x, d, mean, &mut xc);
    let xm = MatRef::from_row_major_slice(&xc, n, d);
    let mut gram = Mat::<f64>::zeros(n, n);
    // output row blocks are independent: parallel and still deterministic
    let bs = 64;
    let blocks: Vec<Mat<f64>> = (0..n.div_ceil(bs))
        .into_par_iter()
        .map(|b| {
            let (a, e) = (b * bs, ((b + 1) * bs).min(n));
            let mut out = Mat::<f64>::zeros(e - a, n);
            matmul(
                out.as_mut(),
                Accum::Replace,
                xm.subrows(a, e - a),
                xm.transpose(),
                1.0,
                Par::Seq,
            );
            out
        })
        .collect();
    for (b, blk) in blocks.iter().enumerate() {
        for r in 0..blk.nrows() {
            for c in 0..n {
                gram[(b * bs + r, c)] = blk[(r, c)];
            }
        }
    }
    let (u, vals) = top_eigen(gram.as_ref(), k)?;
    let mut v = Mat::<f64>::zeros(d, k);
    matmul(
        v.as_mut(),
        Accum::Replace,
        xm.transpose(),
        u.as_ref(),
        1.0,
        Par::Seq,
    );
    for i in 0..k {
        let norm: f64 = (0..d).map(|j| v[(j, i)] * v[(j, i)]).sum::<f64>().sqrt();
        // a zero column (rank below k) stays zero: its projections are 0
        let scale = if norm > 0.0 { 1.0 / norm } else { 0.0 };
        for j in 0..d {
            v[(j, i)] *= scale;
        }
    }
    Ok((columns_as_rows(v.as_ref()), vals))
}

/// Z = XcᵀXc V in one pass over X (each centred block is used for both products).
fn gram_apply<T: Sample>(
    x: &[T],
    n: usize,
    d: usize,
    mean: &[f64],
    v: MatRef<'_, f64>,
) -> Mat<f64> {
    let l = v.ncols();
    let br = block_rows(d);
    let partials: Vec<Mat<f64>> = groups(n)
        .par_iter()
        .map(|&g| {
            let mut z = Mat::<f64>::zeros(d, l);
            let mut y = Mat::<f64>::zeros(br, l);
            for_each_centred_block(x, d, mean, g, |bc| {
                let rows = bc.nrows();
                let mut yb = y.as_mut().subrows_mut(0, rows);
                matmul(yb.as_mut(), Accum::Replace, bc, v, 1.0, Par::Seq);
                matmul(
                    z.as_mut(),
                    Accum::Add,
                    bc.transpose(),
                    yb.as_ref(),
                    1.0,
                    Par::Seq,
                );
            });
            z
        })
        .collect();
    let mut z = Mat::<f64>::zeros(d, l);
    for p in &partials {
        z += p;
    }
    z
}

/// Randomized subspace iteration on XcᵀXc with Rayleigh–Ritz extraction.
fn randomized<T: Sample>(
    x: &[T],
    n: usize,
    d: usize,
    mean: &[f64],
    opt: Options,
) -> Result<(Vec<f64>, Vec<f64>, usize), Invalid> {
    let k = opt.n_components;
    let l = (k + opt.oversamples).min(n.min(d));
    let mut rng = Rng::derive(opt.seed, "pca-randomized");
    let mut omega = Mat::<f64>::zeros(d, l);
    for j in 0..l {
        for i in 0..d {
            omega[(i, j)] = rng.normal();
        }
    }
    let mut v = omega.qr().compute_thin_Q();
    let mut prev: Option<Mat<f64>> = None;
    let mut iterations = 0;
    loop {
        let z = gram_apply(x, n, d, mean, v.as_ref());
        iterations += 1;
        // Rayleigh–Ritz: H = VᵀZ = Vᵀ(XcᵀXc)V, symmetric l × l
        let mut h = Mat::<f64>::zeros(l, l);
        matmul(
            h.as_mut(),
            Accum::Replace,
            v.transpose(),
            z.as_ref(),
            1.0,
            Par::Seq,
        );
        let hs = Mat::<f64>::from_fn(l, l, |i, j| 0.5 * (h[(i, j)] + h[(j, i)]));
        let (w, vals) = top_eigen(hs.as_ref(), k)?;
        let mut ritz = Mat::<f64>::zeros(d, k);
        matmul(
            ritz.as_mut(),
            Accum::Replace,
            v.as_ref(),
            w.as_ref(),
            1.0,
            Par::Seq,
        );
        let moved = prev.as_ref().map(|p| {
            (0..k)
                .map(|c| {
                    let dot: f64 = (0..d).map(|i| p[(i, c)] * ritz[(i, c)]).sum();
                    let s = if dot < 0.0 { -1.0 } else { 1.0 };
                    (0..d)
                        .map(|i| (ritz[(i, c)] - s * p[(i, c)]).powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .fold(0.0, f64::max)
        });
        if moved.is_some_and(|m| m < opt.tol) || iterations >= opt.max_iter {
            return Ok((columns_as_rows(ritz.as_ref()), vals, iterations));
        }
        prev = Some(ritz);
        v = z.qr().compute_thin_Q();
    }
}

impl Pca {
    /// Project the `n × d` rows of `x`: `n × k`, row-major.
    pub fn transform<T: Sample>(&self, x: &[T]) -> Vec<f64> {
        let d = self.n_features;
        let k = self.components.len() / d.max(1);
        let mut out = vec![0.0; x.len() / d.max(1) * k];
        out.par_chunks_mut(k)
            .zip(x.par_chunks_exact(d))
            .for_each(|(o, r)| {
                for (c, oc) in o.iter_mut().enumerate() {
                    let comp = &self.components[c * d..(c + 1) * d];
                    *oc = r
                        .iter()
                        .zip(&self.mean)
                        .zip(comp)
                        .map(|((v, m), w)| (v.to_f64() - m) * w)
                        .sum();
                }
            });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows with a planted 3-D structure plus noise.
    fn planted(n: usize, d: usize, seed: u64) -> Vec<f64> {
        let mut rng = Rng::new(seed);
        let dirs: Vec<Vec<f64>> = (0..3)
            .map(|_| (0..d).map(|_| rng.normal()).collect())
            .collect();
        let scales = [10.0, 4.0, 2.0];
        let mut x = Vec::with_capacity(n * d);
        for _ in 0..n {
            let c: Vec<f64> = scales.iter().map(|s| s * rng.normal()).collect();
            for j in 0..d {
                let v: f64 =
                    (0..3).map(|a| c[a] * dirs[a][j]).sum::<f64>() + 0.1 * rng.normal() + 3.0;
                x.push(v);
            }
        }
        x
    }

    fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn solvers_agree_and_signs_follow_sklearn() {
        for (n, d) in [(300, 40), (40, 300)] {
            let x = planted(n, d, 7);
            let fit_with = |solver| {
                fit(
                    &x,
                    n,
                    d,
                    Options {
                        solver,
                        ..Options::default()
                    },
                )
                .unwrap()
            };
            let exact = fit_with(Solver::Exact);
            let rand = fit_with(Solver::Randomized);
            assert!(max_abs_diff(&exact.components, &rand.components) < 1e-8);
            assert!(max_abs_diff(&exact.transform(&x), &rand.transform(&x)) < 1e-6);
            for row in exact.components.chunks(d) {
                let big = row
                    .iter()
                    .cloned()
                    .fold(0.0f64, |m, v| if v.abs() > m.abs() { v } else { m });
                assert!(big > 0.0);
            }
            assert!(exact.explained_variance_ratio[0] > exact.explained_variance_ratio[1]);
        }
    }

    #[test]
    fn f32_rows_and_thread_independence() {
        let (n, d) = (500, 30);
        let x = planted(n, d, 3);
        let x32: Vec<f32> = x.iter().map(|v| *v as f32).collect();
        let a = fit(&x32, n, d, Options::default()).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = pool.install(|| fit(&x32, n, d, Options::default()).unwrap());
        assert_eq!(a.components, b.components);
        assert!(fit(&x, 1, d * n, Options::default()).is_err());
    }
}
