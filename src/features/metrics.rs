//! Motion metrics of a joint trajectory — the paper's evaluation axes (joint speed, joint
//! acceleration, approach pitch) plus jerk, pauses, path length and end-effector speed. One
//! implementation serves `features` (per chunk) and the report (per episode or segment).

use serde::Serialize;

use super::kinematics::vx300s_fk;

/// Metrics of one trajectory of the six arm joints.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Metrics {
    /// Mean over steps of ‖Δq‖₂ · fps (rad/s).
    pub speed_mean: f64,
    /// Mean of ‖q_{t+1} − 2q_t + q_{t−1}‖₂ · fps² (rad/s²).
    pub accel_mean: f64,
    /// Mean of ‖third difference‖₂ · fps³ (rad/s³).
    pub jerk_mean: f64,
    /// Fraction of steps with ‖Δq‖₂ · fps below the pause threshold.
    pub pause_fraction: f64,
    /// Σ ‖Δq‖₂ (rad).
    pub path_length: f64,
    /// Mean approach pitch (degrees, positive = gripper pointing down).
    pub pitch_mean: f64,
    /// Approach pitch at the last frame (degrees).
    pub pitch_end: f64,
    /// Mean end-effector speed (m/s).
    pub ee_speed_mean: f64,
}

/// Parameters of [`metrics`].
#[derive(Debug, Clone, Copy)]
pub struct MetricParams {
    pub fps: f64,
    /// Joint-speed threshold (rad/s) under which a step counts as a pause.
    pub pause_threshold: f64,
}

fn norm6(a: &[f64], b: &[f64]) -> f64 {
    (0..6).map(|j| (a[j] - b[j]).powi(2)).sum::<f64>().sqrt()
}

/// End-effector pitch (degrees) and position of every frame of `q` (row-major, `stride` ≥ 6).
pub fn ee_poses(q: &[f64], stride: usize) -> Vec<(f64, [f64; 3])> {
    q.chunks_exact(stride)
        .map(|r| {
            let pose = vx300s_fk(&[r[0], r[1], r[2], r[3], r[4], r[5]]);
            (pose.pitch().to_degrees(), pose.pos)
        })
        .collect()
}

/// Metrics of `q`, a row-major `n × stride` trajectory whose first six columns are the arm
/// joints (`stride` ≥ 6). Needs n ≥ 2; accel needs n ≥ 3, jerk n ≥ 4 (else 0).
pub fn metrics(q: &[f64], stride: usize, p: MetricParams) -> Metrics {
    metrics_with_poses(q, stride, p, &ee_poses(q, stride))
}

/// [`metrics`] with the frames' end-effector poses precomputed (`poses[t]` for row t).
pub fn metrics_with_poses(
    q: &[f64],
    stride: usize,
    p: MetricParams,
    poses: &[(f64, [f64; 3])],
) -> Metrics {
    let n = q.len() / stride;
    StepTerms::of(q, stride, poses).window(0, n, p)
}

/// The per-frame terms every metric sums, computed once for a whole trajectory: overlapping
/// chunks of one episode (T / stride of them cover each frame) then only add them up, in the
/// order [`metrics_with_poses`] always did, so a chunk's metrics are the same bits either way.
#[derive(Debug, Clone)]
pub struct StepTerms {
    /// ‖q_{i+1} − q_i‖₂, for steps i.
    speed: Vec<f64>,
    /// ‖q_{i+2} − 2q_{i+1} + q_i‖₂.
    accel: Vec<f64>,
    /// ‖q_{i+3} − 3q_{i+2} + 3q_{i+1} − q_i‖₂.
    jerk: Vec<f64>,
    /// Approach pitch of frame i (degrees).
    pitch: Vec<f64>,
    /// End-effector displacement from frame i to i + 1 (m).
    ee: Vec<f64>,
}

impl StepTerms {
    /// The terms of `q` (row-major, `stride` ≥ 6, the arm joints first) with `poses[t]` the
    /// end-effector pose of row t.
    pub fn of(q: &[f64], stride: usize, poses: &[(f64, [f64; 3])]) -> StepTerms {
        debug_assert!(stride >= 6);
        let n = q.len() / stride;
        debug_assert_eq!(poses.len(), n);
        let row = |t: usize| &q[t * stride..t * stride + 6];
        let speed = (0..n.saturating_sub(1))
            .map(|t| norm6(row(t + 1), row(t)))
            .collect();
        let accel = (0..n.saturating_sub(2))
            .map(|t| {
                let (a, b, c) = (row(t), row(t + 1), row(t + 2));
                (0..6)
                    .map(|j| (c[j] - 2.0 * b[j] + a[j]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        let jerk = (0..n.saturating_sub(3))
            .map(|t| {
                let (a, b, c, d) = (row(t), row(t + 1), row(t + 2), row(t + 3));
                (0..6)
                    .map(|j| (d[j] - 3.0 * c[j] + 3.0 * b[j] - a[j]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        let ee = poses
            .windows(2)
            .map(|w| {
                let (pp, pos) = (w[0].1, w[1].1);
                (0..3).map(|i| (pos[i] - pp[i]).powi(2)).sum::<f64>().sqrt()
            })
            .collect();
        StepTerms {
            speed,
            accel,
            jerk,
            pitch: poses.iter().map(|p| p.0).collect(),
            ee,
        }
    }

    /// Metrics of the `n` frames from frame `start` (n ≥ 2; accel needs n ≥ 3, jerk n ≥ 4,
    /// else 0), which must lie within the trajectory the terms were computed from.
    pub fn window(&self, start: usize, n: usize, p: MetricParams) -> Metrics {
        let fps = p.fps;
        let steps = n.saturating_sub(1);
        let mut speed_sum = 0.0;
        let mut pauses = 0usize;
        for &s in &self.speed[start..start + steps] {
            speed_sum += s;
            if s * fps < p.pause_threshold {
                pauses += 1;
            }
        }
        // Each sum starts at 0.0 and adds in frame order, as the metrics always have.
        let sum = |v: &[f64]| v.iter().fold(0.0, |acc, x| acc + x);
        let accel_sum = sum(&self.accel[start..start + n.saturating_sub(2)]);
        let jerk_sum = sum(&self.jerk[start..start + n.saturating_sub(3)]);
        let pitch_sum = sum(&self.pitch[start..start + n]);
        let pitch_end = if n == 0 {
            0.0
        } else {
            self.pitch[start + n - 1]
        };
        let ee_sum = sum(&self.ee[start..start + steps]);
        let mean = |sum: f64, k: usize| if k == 0 { 0.0 } else { sum / k as f64 };
        Metrics {
            speed_mean: mean(speed_sum, steps) * fps,
            accel_mean: mean(accel_sum, n.saturating_sub(2)) * fps * fps,
            jerk_mean: mean(jerk_sum, n.saturating_sub(3)) * fps * fps * fps,
            pause_fraction: mean(pauses as f64, steps),
            path_length: speed_sum,
            pitch_mean: mean(pitch_sum, n),
            pitch_end,
            ee_speed_mean: mean(ee_sum, steps) * fps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_velocity_line() {
        // Waist turning at 0.5 rad/s, everything else still: speed 0.5, no accel, no pauses.
        let fps = 50.0;
        let q: Vec<f64> = (0..20)
            .flat_map(|t| [0.5 * t as f64 / fps, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
            .collect();
        let m = metrics(
            &q,
            7,
            MetricParams {
                fps,
                pause_threshold: 0.05,
            },
        );
        assert!((m.speed_mean - 0.5).abs() < 1e-12);
        assert!(m.accel_mean.abs() < 1e-9 && m.jerk_mean.abs() < 1e-6);
        assert_eq!(m.pause_fraction, 0.0);
        assert!((m.path_length - 0.5 * 19.0 / fps).abs() < 1e-12);
        assert!(m.pitch_mean.abs() < 1e-9);
        // The end effector sits 0.536494 m from the waist axis.
        assert!((m.ee_speed_mean - 0.5 * 0.536494).abs() < 1e-4);
    }
}
