//! Mean and standard error of the mean, as `numpy.mean` and `scipy.stats.sem` (ddof = 1).

use serde::Serialize;

/// Mean ± SEM of a sample. `sem` is NaN for fewer than two values, `mean` NaN for none.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanSem {
    pub mean: f64,
    pub sem: f64,
}

/// Mean and SEM (sample standard deviation with ddof = 1, over √n).
pub fn mean_sem(x: &[f64]) -> MeanSem {
    let n = x.len();
    if n == 0 {
        return MeanSem {
            mean: f64::NAN,
            sem: f64::NAN,
        };
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return MeanSem {
            mean,
            sem: f64::NAN,
        };
    }
    let ss: f64 = x.iter().map(|v| (v - mean) * (v - mean)).sum();
    let sd = (ss / (n - 1) as f64).sqrt();
    MeanSem {
        mean,
        sem: sd / (n as f64).sqrt(),
    }
}

/// Direction of a sequence ordered by its key: `increasing`, `decreasing` (strictly, each
/// step), `constant`, or `non-monotonic`. Fewer than two values is `constant`.
pub fn monotonicity(values: &[f64]) -> &'static str {
    let steps: Vec<f64> = values.windows(2).map(|w| w[1] - w[0]).collect();
    if steps.iter().all(|d| *d == 0.0) {
        "constant"
    } else if steps.iter().all(|d| *d > 0.0) {
        "increasing"
    } else if steps.iter().all(|d| *d < 0.0) {
        "decreasing"
    } else {
        "non-monotonic"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_sem_matches_hand_values() {
        let m = mean_sem(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m.mean, 2.5);
        // sd = sqrt(5/3), sem = sd / 2
        assert!((m.sem - (5.0f64 / 3.0).sqrt() / 2.0).abs() < 1e-15);
        assert!(mean_sem(&[3.0]).sem.is_nan());
        assert!(mean_sem(&[]).mean.is_nan());
    }

    #[test]
    fn monotonic_directions() {
        assert_eq!(monotonicity(&[1.0, 2.0, 5.0]), "increasing");
        assert_eq!(monotonicity(&[3.0, 2.0, 1.0]), "decreasing");
        assert_eq!(monotonicity(&[1.0, 3.0, 2.0]), "non-monotonic");
        assert_eq!(monotonicity(&[1.0, 1.0]), "constant");
    }
}
