//! DCT-II features of joint deltas (eq. (1) of the MoMo paper): Δq_t = q_{t+1} − q_t over the
//! chunk's T − 1 steps, transformed along time per joint, first C coefficients kept.

use std::sync::Arc;

use rustdct::{Dct2, DctPlanner};

/// Scaling of the coefficients.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum DctNorm {
    /// Eq. (1): Σ_t Δq_t cos[π c (t − ½)/(T − 1)], which is `scipy.fft.dct(type=2) / 2`.
    Paper,
    /// Orthonormal, equal to `scipy.fft.dct(type=2, norm="ortho")`.
    Ortho,
}

/// A planned DCT of one length, reusable across chunks (one per thread).
pub struct DeltaDct {
    n: usize,
    coeffs: usize,
    norm: DctNorm,
    plan: Arc<dyn Dct2<f64>>,
    buf: Vec<f64>,
    scratch: Vec<f64>,
}

impl DeltaDct {
    /// A transform for chunks of `chunk` frames keeping `coeffs` coefficients (≤ chunk − 1).
    pub fn new(chunk: usize, coeffs: usize, norm: DctNorm) -> Self {
        let n = chunk - 1;
        let plan = DctPlanner::new().plan_dct2(n);
        let scratch = vec![0.0; plan.get_scratch_len()];
        DeltaDct {
            n,
            coeffs,
            norm,
            plan,
            buf: vec![0.0; n],
            scratch,
        }
    }

    /// Features of a row-major `chunk × joints` block: `coeffs × joints` values, row-major
    /// (coefficient-major, joints interleaved), appended to `out`.
    pub fn features(&mut self, q: &[f64], joints: usize, out: &mut Vec<f64>) {
        self.features_of_deltas(&JointDeltas::of(q, joints), 0, out);
    }

    /// [`features`](Self::features) of the chunk starting at frame `start` of the trajectory
    /// whose deltas are `deltas` (the chunk's T − 1 deltas from `start` must lie within them).
    pub fn features_of_deltas(&mut self, deltas: &JointDeltas, start: usize, out: &mut Vec<f64>) {
        let joints = deltas.joints;
        let base = out.len();
        out.resize(base + self.coeffs * joints, 0.0);
        let (s0, sk) = match self.norm {
            DctNorm::Paper => (1.0, 1.0),
            DctNorm::Ortho => ((1.0 / self.n as f64).sqrt(), (2.0 / self.n as f64).sqrt()),
        };
        for j in 0..joints {
            self.buf
                .copy_from_slice(&deltas.joint(j)[start..start + self.n]);
            // rustdct's DCT-II is unnormalized: X_k = Σ x_n cos(π k (2n + 1) / 2N), eq. (1).
            self.plan
                .process_dct2_with_scratch(&mut self.buf, &mut self.scratch);
            for c in 0..self.coeffs {
                let s = if c == 0 { s0 } else { sk };
                out[base + c * joints + j] = self.buf[c] * s;
            }
        }
    }
}

/// Δq_t = q_{t+1} − q_t of a whole trajectory, joint by joint, computed once so that
/// overlapping chunks each copy their slice instead of differencing it again.
pub struct JointDeltas {
    joints: usize,
    /// Steps per joint (frames − 1).
    steps: usize,
    /// Joint-major: joint j's deltas are `values[j * steps..(j + 1) * steps]`.
    values: Vec<f64>,
}

impl JointDeltas {
    /// The deltas of `q`, row-major `frames × joints`.
    pub fn of(q: &[f64], joints: usize) -> JointDeltas {
        let steps = (q.len() / joints).saturating_sub(1);
        let mut values = Vec::with_capacity(steps * joints);
        for j in 0..joints {
            values.extend((0..steps).map(|t| q[(t + 1) * joints + j] - q[t * joints + j]));
        }
        JointDeltas {
            joints,
            steps,
            values,
        }
    }

    fn joint(&self, j: usize) -> &[f64] {
        &self.values[j * self.steps..(j + 1) * self.steps]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_definition() {
        let (t_len, joints, c) = (12, 2, 5);
        let q: Vec<f64> = (0..t_len * joints)
            .map(|i| ((i * 37 % 11) as f64).sin())
            .collect();
        let mut out = Vec::new();
        DeltaDct::new(t_len, c, DctNorm::Paper).features(&q, joints, &mut out);
        let n = t_len - 1;
        for k in 0..c {
            for j in 0..joints {
                let direct: f64 = (1..=n)
                    .map(|t| {
                        let d = q[t * joints + j] - q[(t - 1) * joints + j];
                        d * (std::f64::consts::PI * k as f64 / n as f64 * (t as f64 - 0.5)).cos()
                    })
                    .sum();
                assert!((out[k * joints + j] - direct).abs() < 1e-12);
            }
        }
    }
}
