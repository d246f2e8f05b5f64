//! Resampling of topics onto the dataset's uniform time grid: the grid spans the time every
//! required topic covers; joints are interpolated linearly, images take the latest message at
//! or before each grid time. Stamps must strictly increase per topic, and a required topic
//! silent for longer than the gap limit inside the grid is an error, never bridged silently.

use crate::error::Invalid;

/// A uniform grid: frame k is at `start + round(k · 1e9 / fps)` ns.
#[derive(Debug, Clone, Copy)]
pub struct Grid {
    pub start: i64,
    pub end: i64,
    pub fps: f64,
    pub frames: usize,
}

impl Grid {
    /// The grid over the time every `(topic, first, last)` span covers.
    pub fn spanning(spans: &[(&str, i64, i64)], fps: f64) -> Result<Grid, Invalid> {
        let (s_topic, start) = spans
            .iter()
            .map(|(t, a, _)| (*t, *a))
            .max_by_key(|(_, a)| *a)
            .ok_or("no required topics")?;
        let (e_topic, end) = spans
            .iter()
            .map(|(t, _, b)| (*t, *b))
            .min_by_key(|(_, b)| *b)
            .expect("non-empty");
        if end < start {
            return Err(format!(
                "the required topics do not overlap in time: {e_topic} ends {:.3} s before {s_topic} starts",
                (start - end) as f64 * 1e-9
            ).into());
        }
        let span = (end - start) as f64 * 1e-9 * fps + 1e-9;
        if span >= crate::episode::MAX_FRAMES as f64 {
            return Err(format!(
                "{s_topic} .. {e_topic} span {:.1} s, {span:.0} frames at {fps} fps: more than the {} an episode may have",
                (end - start) as f64 * 1e-9,
                crate::episode::MAX_FRAMES
            ).into());
        }
        let frames = span.floor() as usize + 1;
        Ok(Grid {
            start,
            end,
            fps,
            frames,
        })
    }
    /// Time of frame k (ns).
    pub fn time(&self, k: usize) -> i64 {
        self.start + (k as f64 * 1e9 / self.fps).round() as i64
    }
}

/// Stamps of one topic must be present and strictly increasing.
pub fn check_stamps(t: &[i64]) -> Result<(), Invalid> {
    if t.is_empty() {
        return Err("no messages".into());
    }
    for (i, w) in t.windows(2).enumerate() {
        if w[1] == w[0] {
            return Err(
                format!("duplicate stamp {} ns at messages {i} and {}", w[0], i + 1).into(),
            );
        }
        if w[1] < w[0] {
            return Err(format!(
                "stamps out of order: message {} is {:.6} s before message {i}",
                i + 1,
                (w[0] - w[1]) as f64 * 1e-9
            )
            .into());
        }
    }
    Ok(())
}

/// No interval between consecutive messages that overlaps the grid may exceed `max_gap` s.
pub fn check_gaps(t: &[i64], grid: &Grid, max_gap: f64) -> Result<(), Invalid> {
    for w in t.windows(2) {
        if w[1] <= grid.start || w[0] >= grid.end {
            continue;
        }
        let dt = (w[1] - w[0]) as f64 * 1e-9;
        if dt > max_gap {
            return Err(format!(
                "gap of {dt:.3} s from {:.3} s to {:.3} s into the episode (limit --max-gap {max_gap} s)",
                (w[0] - grid.start).max(0) as f64 * 1e-9,
                (w[1] - grid.start) as f64 * 1e-9
            ).into());
        }
    }
    Ok(())
}

/// For each grid frame: the bracketing messages `(i0, i1)` and the weight of `i1`.
pub fn linear_weights(t: &[i64], grid: &Grid) -> Vec<(usize, usize, f64)> {
    let mut out = Vec::with_capacity(grid.frames);
    let mut k = 0;
    for f in 0..grid.frames {
        let g = grid.time(f);
        while k + 1 < t.len() && t[k + 1] <= g {
            k += 1;
        }
        if k + 1 >= t.len() || t[k] >= g {
            out.push((k, k, 0.0));
        } else {
            let w = (g - t[k]) as f64 / (t[k + 1] - t[k]) as f64;
            out.push((k, k + 1, w));
        }
    }
    out
}

/// For each grid frame: the latest message at or before it.
pub fn previous_indices(t: &[i64], grid: &Grid) -> Vec<usize> {
    linear_weights(t, grid)
        .into_iter()
        .map(|(i, _, _)| i)
        .collect()
}

/// Rate, largest gap and an estimate of dropped messages of one topic.
#[derive(Debug, Clone, Copy)]
pub struct StampStats {
    pub rate_hz: f64,
    pub max_gap_s: f64,
    /// Σ over intervals longer than 1.5 median periods of (interval / period − 1), rounded.
    pub dropped_estimate: usize,
}

pub fn stamp_stats(t: &[i64]) -> StampStats {
    if t.len() < 2 {
        return StampStats {
            rate_hz: 0.0,
            max_gap_s: 0.0,
            dropped_estimate: 0,
        };
    }
    let mut d: Vec<i64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let max_gap = *d.iter().max().expect("non-empty");
    let span = (t[t.len() - 1] - t[0]) as f64 * 1e-9;
    d.sort_unstable();
    let median = d[d.len() / 2] as f64;
    let dropped = t
        .windows(2)
        .map(|w| (w[1] - w[0]) as f64)
        .filter(|dt| *dt > 1.5 * median)
        .map(|dt| ((dt / median).round() as usize).saturating_sub(1))
        .sum();
    StampStats {
        rate_hz: if span > 0.0 {
            (t.len() - 1) as f64 / span
        } else {
            0.0
        },
        max_gap_s: max_gap as f64 * 1e-9,
        dropped_estimate: dropped,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_interpolation_and_gaps() {
        let ms = 1_000_000i64;
        let joints: Vec<i64> = (0..=100).map(|i| 3 * ms + i * 10 * ms).collect(); // 100 Hz from 3 ms
        let cam: Vec<i64> = (0..=30).map(|i| i * 33 * ms).collect(); // ~30 Hz from 0
        let g = Grid::spanning(
            &[("j", joints[0], joints[100]), ("c", cam[0], cam[30])],
            50.0,
        )
        .unwrap();
        assert_eq!(g.start, 3 * ms);
        assert_eq!(g.end, 990 * ms);
        assert_eq!(g.frames, 50); // 3 ms … 983 ms every 20 ms
        let w = linear_weights(&joints, &g);
        assert_eq!(w[0], (0, 0, 0.0));
        assert_eq!(w[1], (2, 2, 0.0)); // 23 ms is exactly message 2
        let p = previous_indices(&cam, &g);
        assert_eq!(p[0], 0);
        assert_eq!(p[2], 1); // 43 ms → the 33 ms frame
        assert!(check_gaps(&cam, &g, 0.05).is_ok());
        let mut gappy = cam.clone();
        gappy.remove(10);
        assert!(
            check_gaps(&gappy, &g, 0.05)
                .unwrap_err()
                .contains("gap of 0.066")
        );
        assert_eq!(stamp_stats(&gappy).dropped_estimate, 1);
        assert!(check_stamps(&[1, 2, 2]).unwrap_err().contains("duplicate"));
        assert!(
            check_stamps(&[1, 3, 2])
                .unwrap_err()
                .contains("out of order")
        );
        assert!(Grid::spanning(&[("a", 0, 10), ("b", 20, 30)], 50.0).is_err());
    }
}
