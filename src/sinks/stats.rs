//! Normalization statistics in LeRobot's form (`meta/stats.json`): min, max, mean, std, count
//! and the q01 q10 q50 q90 q99 quantiles, per episode, and aggregated over episodes: min, max,
//! mean, std and count exactly; quantiles as LeRobot 0.4's `aggregate_feature_stats` does (the
//! count-weighted mean of the episodes' quantiles), which the LeRobot writer then replaces by
//! the exact quantiles over all frames for every non-image feature (`sinks::quantiles`).

use serde_json::{Value, json};

use crate::episode::{Camera, Matrix};

/// Quantile levels and their JSON keys.
pub const QUANTILES: [(f64, &str); 5] = [
    (0.01, "q01"),
    (0.10, "q10"),
    (0.50, "q50"),
    (0.90, "q90"),
    (0.99, "q99"),
];

/// Statistics of one feature, per dimension (per channel for images). Serialized (exactly:
/// serde_json's `float_roundtrip`) in a shard's `partial.json`, so the merge aggregates the
/// very numbers one-machine ingest would.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FeatureStats {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    pub mean: Vec<f64>,
    /// Population standard deviation (ddof 0), as LeRobot stores it.
    pub std: Vec<f64>,
    pub count: u64,
    /// One vector per entry of [`QUANTILES`].
    pub quantiles: Vec<Vec<f64>>,
    /// Images are stored with shape (C, 1, 1) in JSON.
    pub image: bool,
}

/// Linear-interpolated quantile of sorted data (numpy's default method).
fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// Exact statistics of a `T × J` matrix, per column.
pub fn matrix_stats(m: &Matrix) -> FeatureStats {
    let n = m.rows;
    let mut st = FeatureStats {
        min: vec![f64::INFINITY; m.cols],
        max: vec![f64::NEG_INFINITY; m.cols],
        mean: vec![0.0; m.cols],
        std: vec![0.0; m.cols],
        count: n as u64,
        quantiles: vec![vec![0.0; m.cols]; QUANTILES.len()],
        image: false,
    };
    let mut col = Vec::with_capacity(n);
    for j in 0..m.cols {
        col.clear();
        col.extend((0..n).map(|t| m.data[t * m.cols + j] as f64));
        let mean = col.iter().sum::<f64>() / n as f64;
        let var = col.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64;
        col.sort_by(f64::total_cmp);
        st.min[j] = col[0];
        st.max[j] = col[n - 1];
        st.mean[j] = mean;
        st.std[j] = var.sqrt();
        for (k, (q, _)) in QUANTILES.iter().enumerate() {
            st.quantiles[k][j] = quantile_sorted(&col, *q);
        }
    }
    st
}

/// Frames LeRobot samples for image statistics: `clip(len^0.75, 100, 10000)` evenly spaced.
pub fn sampled_frames(len: usize) -> Vec<usize> {
    let num = ((len as f64).powf(0.75) as usize)
        .clamp(100, 10000)
        .min(len);
    if num <= 1 {
        return vec![0];
    }
    (0..num)
        .map(|i| ((i as f64 * (len - 1) as f64 / (num - 1) as f64).round()) as usize)
        .collect()
}

/// Per-channel statistics of an episode's camera over sampled frames, pixel values in [0, 1].
/// Pixels are integers, so exact quantiles come from 256-bin counts.
pub fn image_stats(cam: &Camera, len: usize) -> FeatureStats {
    let mut hist = [[0u64; 256]; 3];
    for t in sampled_frames(len) {
        for px in cam.frame(t).chunks_exact(3) {
            hist[0][px[0] as usize] += 1;
            hist[1][px[1] as usize] += 1;
            hist[2][px[2] as usize] += 1;
        }
    }
    let mut st = FeatureStats {
        min: vec![0.0; 3],
        max: vec![0.0; 3],
        mean: vec![0.0; 3],
        std: vec![0.0; 3],
        count: 0,
        quantiles: vec![vec![0.0; 3]; QUANTILES.len()],
        image: true,
    };
    for c in 0..3 {
        let h = &hist[c];
        let n: u64 = h.iter().sum();
        st.count = n;
        let v = |i: usize| i as f64 / 255.0;
        let mean = h
            .iter()
            .enumerate()
            .map(|(i, &k)| k as f64 * v(i))
            .sum::<f64>()
            / n as f64;
        let var = h
            .iter()
            .enumerate()
            .map(|(i, &k)| k as f64 * (v(i) - mean).powi(2))
            .sum::<f64>()
            / n as f64;
        st.min[c] = v(h.iter().position(|&k| k > 0).unwrap_or(0));
        st.max[c] = v(h.iter().rposition(|&k| k > 0).unwrap_or(0));
        st.mean[c] = mean;
        st.std[c] = var.sqrt();
        // The k-th smallest value from cumulative counts.
        let kth = |k: u64| -> f64 {
            let mut acc = 0;
            for (i, &c) in h.iter().enumerate() {
                acc += c;
                if acc > k {
                    return v(i);
                }
            }
            v(255)
        };
        for (qi, (q, _)) in QUANTILES.iter().enumerate() {
            let pos = q * (n - 1) as f64;
            let lo = pos.floor() as u64;
            let (a, b) = (kth(lo), kth((lo + 1).min(n - 1)));
            st.quantiles[qi][c] = a + (b - a) * (pos - lo as f64);
        }
    }
    // LeRobot's image count is the number of sampled frames, per channel.
    st.count = sampled_frames(len).len() as u64;
    st
}

/// Aggregate per-episode statistics: min of mins, max of maxes, count-weighted mean, pooled
/// (parallel-variance) std, summed count; quantiles as LeRobot 0.4 does it, the count-weighted
/// mean of the per-episode quantiles (not the quantile of the union: see the LeRobot writer
/// for the exact ones).
pub fn aggregate(parts: &[FeatureStats]) -> Option<FeatureStats> {
    let first = parts.first()?;
    let dims = first.mean.len();
    let total: f64 = parts.iter().map(|p| p.count as f64).sum();
    let mut out = first.clone();
    out.count = parts.iter().map(|p| p.count).sum();
    for j in 0..dims {
        out.min[j] = parts.iter().map(|p| p.min[j]).fold(f64::INFINITY, f64::min);
        out.max[j] = parts
            .iter()
            .map(|p| p.max[j])
            .fold(f64::NEG_INFINITY, f64::max);
        let mean = parts
            .iter()
            .map(|p| p.mean[j] * p.count as f64)
            .sum::<f64>()
            / total;
        let var = parts
            .iter()
            .map(|p| (p.std[j] * p.std[j] + (p.mean[j] - mean).powi(2)) * p.count as f64)
            .sum::<f64>()
            / total;
        out.mean[j] = mean;
        out.std[j] = var.sqrt();
        for k in 0..QUANTILES.len() {
            out.quantiles[k][j] = parts
                .iter()
                .map(|p| p.quantiles[k][j] * p.count as f64)
                .sum::<f64>()
                / total;
        }
    }
    Some(out)
}

impl FeatureStats {
    /// The statistics' names and values in LeRobot's order (`min`, `max`, `mean`, `std`,
    /// `count`, `q01` … `q99`): per channel as (C, 1, 1) for images, doubles throughout (the
    /// int64 columns' `min` and `max` too, as lerobot 0.6 writes them).
    pub fn entries(&self) -> Vec<(&'static str, Value)> {
        let shaped = |v: &[f64]| -> Value {
            if self.image {
                Value::Array(v.iter().map(|x| json!([[x]])).collect())
            } else {
                json!(v)
            }
        };
        let mut out = vec![
            ("min", shaped(&self.min)),
            ("max", shaped(&self.max)),
            ("mean", shaped(&self.mean)),
            ("std", shaped(&self.std)),
            ("count", json!([self.count])),
        ];
        for (k, (_, name)) in QUANTILES.iter().enumerate() {
            out.push((name, shaped(&self.quantiles[k])));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_numpy_linear() {
        // numpy.quantile([3, 1, 4, 1, 5], [0.1, 0.5, 0.9]) = [1.0, 3.0, 4.6]
        let m = Matrix::new(5, 1, vec![3.0, 1.0, 4.0, 1.0, 5.0]);
        let s = matrix_stats(&m);
        assert!((s.quantiles[1][0] - 1.0).abs() < 1e-12);
        assert!((s.quantiles[2][0] - 3.0).abs() < 1e-12);
        assert!((s.quantiles[3][0] - 4.6).abs() < 1e-12);
        assert!((s.mean[0] - 2.8).abs() < 1e-12);
        assert!((s.std[0] - 1.6).abs() < 1e-12);
    }

    #[test]
    fn aggregate_pools_variance() {
        let a = matrix_stats(&Matrix::new(2, 1, vec![0.0, 2.0]));
        let b = matrix_stats(&Matrix::new(2, 1, vec![4.0, 6.0]));
        let all = matrix_stats(&Matrix::new(4, 1, vec![0.0, 2.0, 4.0, 6.0]));
        let agg = aggregate(&[a, b]).unwrap();
        assert!((agg.mean[0] - all.mean[0]).abs() < 1e-12);
        assert!((agg.std[0] - all.std[0]).abs() < 1e-12);
        assert_eq!(agg.count, 4);
        assert_eq!((agg.min[0], agg.max[0]), (0.0, 6.0));
    }
}
