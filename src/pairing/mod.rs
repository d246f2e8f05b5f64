//! Swap-donor matching: for a base chunk, the chunk of a same-task, opposite-mode episode at the
//! same task progress — by phase (start / (length − 1)) or by dynamic time warping of the two
//! episodes' arm-joint paths (Sakoe–Chiba band). Pure numerics: no I/O here; [`donors`]
//! matches a whole task; `stage` runs it over a dataset and writes through `crate::dataset`.

pub mod donors;
pub mod stage;

// The strategy is a column of the pair table, so the file layer defines it.
pub use crate::dataset::swap_pairs::Strategy;

/// Index of the start in `starts` (sorted) whose phase is nearest `phase`; ties → earlier.
pub fn nearest_phase(starts: &[usize], len: usize, phase: f64) -> usize {
    let ph = |s: usize| {
        if len > 1 {
            s as f64 / (len - 1) as f64
        } else {
            0.0
        }
    };
    let i = starts.partition_point(|&s| ph(s) < phase);
    match (i.checked_sub(1), (i < starts.len()).then_some(i)) {
        (Some(a), Some(b)) => {
            if phase - ph(starts[a]) <= ph(starts[b]) - phase {
                a
            } else {
                b
            }
        }
        (Some(a), None) => a,
        (None, Some(b)) => b,
        (None, None) => 0,
    }
}

/// Index of the start in `starts` (sorted) nearest to `start`; ties → earlier.
pub fn nearest_start(starts: &[usize], start: f64) -> usize {
    let i = starts.partition_point(|&s| (s as f64) < start);
    match (i.checked_sub(1), (i < starts.len()).then_some(i)) {
        (Some(a), Some(b)) => {
            if start - starts[a] as f64 <= starts[b] as f64 - start {
                a
            } else {
                b
            }
        }
        (Some(a), None) => a,
        (None, Some(b)) => b,
        (None, None) => 0,
    }
}

fn dist6(a: &[f64], b: &[f64]) -> f64 {
    (0..6).map(|j| (a[j] - b[j]).powi(2)).sum::<f64>().sqrt()
}

/// DTW of two paths (`n × stride` and `m × stride` row-major; the first six columns are used)
/// within a Sakoe–Chiba band of `band` × max(n, m) frames around the (scaled) diagonal.
/// Returns, for each frame of `a`, the first frame of `b` the optimal warping path pairs it
/// with, and the total path cost.
pub fn dtw_map(a: &[f64], b: &[f64], stride: usize, band: f64) -> (Vec<usize>, f64) {
    let (n, m) = (a.len() / stride, b.len() / stride);
    assert!(n > 0 && m > 0, "dtw_map needs non-empty paths");
    let slope = if n > 1 {
        (m - 1) as f64 / (n - 1) as f64
    } else {
        0.0
    };
    let mut r = ((band * n.max(m) as f64).ceil() as usize).max(slope.ceil() as usize + 1);
    if n == 1 {
        // One frame of `a` pairs with all of `b`: the band must reach (0, m − 1).
        r = r.max(m - 1);
    }
    let lo = |i: usize| ((i as f64 * slope).round() as usize).saturating_sub(r);
    let hi = |i: usize| ((i as f64 * slope).round() as usize + r).min(m - 1);
    let width = 2 * r + 1;
    let inf = f64::INFINITY;
    let mut acc = vec![inf; n * width];
    let at = |i: usize, j: usize| -> Option<usize> {
        let l = lo(i);
        (j >= l && j <= hi(i)).then(|| i * width + (j - l))
    };
    for i in 0..n {
        let ra = &a[i * stride..i * stride + 6];
        for j in lo(i)..=hi(i) {
            let c = dist6(ra, &b[j * stride..j * stride + 6]);
            let prev = |i: Option<usize>, j: Option<usize>| match (i, j) {
                (Some(i), Some(j)) => at(i, j).map_or(inf, |k| acc[k]),
                _ => inf,
            };
            let best = if i == 0 && j == 0 {
                0.0
            } else {
                let (pi, pj) = (i.checked_sub(1), j.checked_sub(1));
                prev(pi, Some(j)).min(prev(pi, pj)).min(prev(Some(i), pj))
            };
            acc[at(i, j).expect("in band")] = best + c;
        }
    }
    let total = at(n - 1, m - 1).map(|k| acc[k]).unwrap_or(inf);
    // Backtrack from (n−1, m−1); prefer the diagonal on ties (deterministic).
    let mut map = vec![0usize; n];
    let (mut i, mut j) = (n - 1, m - 1);
    loop {
        map[i] = j;
        if i == 0 && j == 0 {
            break;
        }
        let get = |i: usize, j: usize| at(i, j).map(|k| acc[k]).unwrap_or(inf);
        let diag = if i > 0 && j > 0 {
            get(i - 1, j - 1)
        } else {
            inf
        };
        let up = if i > 0 { get(i - 1, j) } else { inf };
        let left = if j > 0 { get(i, j - 1) } else { inf };
        // On a border only one move stays inside the matrix, whatever the costs say.
        if i == 0 {
            j -= 1;
        } else if j == 0 {
            i -= 1;
        } else if diag <= up && diag <= left {
            i -= 1;
            j -= 1;
        } else if up <= left {
            i -= 1;
        } else {
            j -= 1;
        }
    }
    (map, total)
}

/// Spatial distance of two chunks: the mean over the chunk's frames of the Euclidean distance
/// between the two arm-joint vectors (frames past an episode's end repeat its last frame).
pub fn chunk_cost(
    a: &[f32],
    a_start: usize,
    b: &[f32],
    b_start: usize,
    chunk: usize,
    stride: usize,
) -> f64 {
    let (na, nb) = (a.len() / stride, b.len() / stride);
    let mut sum = 0.0;
    for t in 0..chunk {
        let ia = (a_start + t).min(na - 1) * stride;
        let ib = (b_start + t).min(nb - 1) * stride;
        sum += (0..6)
            .map(|j| (a[ia + j] as f64 - b[ib + j] as f64).powi(2))
            .sum::<f64>()
            .sqrt();
    }
    sum / chunk as f64
}

#[cfg(test)]
mod tests {

    #[test]
    fn dtw_of_one_frame_paths() {
        let path = |n: usize| -> Vec<f64> { (0..n * 6).map(|k| (k / 6) as f64 * 0.01).collect() };
        for (n, m) in [(1, 150), (150, 1), (1, 1), (2, 150), (150, 2)] {
            let (map, cost) = dtw_map(&path(n), &path(m), 6, 0.1);
            assert_eq!(map.len(), n, "{n} × {m}");
            assert!(cost.is_finite(), "{n} × {m}: cost {cost}");
            assert!(map.iter().all(|&j| j < m));
            assert_eq!(map[0], 0);
        }
    }

    use super::*;

    #[test]
    fn nearest_phase_and_start() {
        let starts = [0, 10, 20, 30];
        assert_eq!(nearest_phase(&starts, 31, 0.0), 0);
        assert_eq!(nearest_phase(&starts, 31, 0.45), 1);
        assert_eq!(nearest_phase(&starts, 31, 0.9), 3);
        assert_eq!(nearest_start(&starts, 14.0), 1);
        assert_eq!(nearest_start(&starts, 99.0), 3);
    }

    #[test]
    fn dtw_recovers_a_time_warp() {
        // b is a twice-as-slow copy of a: frame i of a pairs with frame ~2i of b.
        let f = |x: f64| [x.sin(), x.cos(), 0.0, 0.0, 0.0, 0.0];
        let a: Vec<f64> = (0..50).flat_map(|i| f(i as f64 * 0.1)).collect();
        let b: Vec<f64> = (0..99).flat_map(|i| f(i as f64 * 0.05)).collect();
        let (map, cost) = dtw_map(&a, &b, 6, 0.1);
        // Odd frames of b lie between samples of a: about 49 half-steps of 0.05 rad.
        assert!(cost.is_finite() && cost < 3.0, "{cost}");
        for (i, j) in map.iter().enumerate() {
            assert!((*j as i64 - 2 * i as i64).abs() <= 1, "frame {i} → {j}");
        }
    }
}
