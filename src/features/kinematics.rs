//! ViperX-300 6DOF (vx300s) forward kinematics by product of exponentials
//! (`reference/algorithms.md` §1): end-effector position and approach pitch.

/// Screw axes of the vx300s in the space frame, one row per joint: (ω; v).
pub const VX300S_SLIST: [[f64; 6]; 6] = [
    [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, -0.12705, 0.0, 0.0],
    [0.0, 1.0, 0.0, -0.42705, 0.0, 0.05955],
    [1.0, 0.0, 0.0, 0.0, 0.42705, 0.0],
    [0.0, 1.0, 0.0, -0.42705, 0.0, 0.35955],
    [1.0, 0.0, 0.0, 0.0, 0.42705, 0.0],
];

/// Home pose of `ee_gripper_link`: identity rotation, at (0.536494, 0, 0.42705).
pub const VX300S_M_POS: [f64; 3] = [0.536494, 0.0, 0.42705];

/// Joint position limits (rad), in joint order, from the vx300s URDF.
pub const VX300S_LIMITS: [(f64, f64); 6] = [
    (-std::f64::consts::PI + 1e-5, std::f64::consts::PI - 1e-5),
    (-1.8500, 1.2566),
    (-1.7628, 1.6057),
    (-std::f64::consts::PI + 1e-5, std::f64::consts::PI - 1e-5),
    (-1.8675, 2.2340),
    (-std::f64::consts::PI + 1e-5, std::f64::consts::PI - 1e-5),
];

/// Joint velocity limit (rad/s), the same for every joint.
pub const VX300S_VEL_LIMIT: f64 = std::f64::consts::PI;

type Mat3 = [[f64; 3]; 3];

/// A rigid transform: rotation and translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub rot: Mat3,
    pub pos: [f64; 3],
}

impl Pose {
    const IDENTITY: Pose = Pose {
        rot: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        pos: [0.0; 3],
    };

    fn mul(&self, o: &Pose) -> Pose {
        let mut rot = [[0.0; 3]; 3];
        let mut pos = self.pos;
        for i in 0..3 {
            for j in 0..3 {
                rot[i][j] = (0..3).map(|k| self.rot[i][k] * o.rot[k][j]).sum();
            }
            pos[i] += (0..3).map(|k| self.rot[i][k] * o.pos[k]).sum::<f64>();
        }
        Pose { rot, pos }
    }

    /// Approach pitch (rad), positive = gripper pointing down:
    /// `atan2(-R20, hypot(R00, R10))`.
    pub fn pitch(&self) -> f64 {
        (-self.rot[2][0]).atan2(self.rot[0][0].hypot(self.rot[1][0]))
    }
}

/// A screw axis S = (ω; v) with its skew matrices [ω] and [ω]², which depend on the axis
/// alone: computed once per axis rather than once per joint per frame (the kinematics run on
/// every frame `features` reads).
struct Screw {
    v: [f64; 3],
    wx: Mat3,
    wx2: Mat3,
}

impl Screw {
    fn new(s: &[f64; 6]) -> Screw {
        let w = [s[0], s[1], s[2]];
        let wx: Mat3 = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]];
        let mut wx2 = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                wx2[i][j] = (0..3).map(|k| wx[i][k] * wx[k][j]).sum();
            }
        }
        Screw {
            v: [s[3], s[4], s[5]],
            wx,
            wx2,
        }
    }

    /// exp([S]θ) for a unit-rotation screw (Modern Robotics eq. 3.88).
    fn exp(&self, theta: f64) -> Pose {
        let (wx, wx2, v) = (&self.wx, &self.wx2, self.v);
        let (st, ct) = theta.sin_cos();
        let mut rot = [[0.0; 3]; 3];
        let mut g = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                let id = if i == j { 1.0 } else { 0.0 };
                rot[i][j] = id + st * wx[i][j] + (1.0 - ct) * wx2[i][j];
                g[i][j] = id * theta + (1.0 - ct) * wx[i][j] + (theta - st) * wx2[i][j];
            }
        }
        let pos = [0, 1, 2].map(|i| (0..3).map(|k| g[i][k] * v[k]).sum());
        Pose { rot, pos }
    }
}

/// The vx300s's screw axes, prepared once.
static VX300S_SCREWS: std::sync::LazyLock<[Screw; 6]> =
    std::sync::LazyLock::new(|| VX300S_SLIST.each_ref().map(Screw::new));

/// Forward kinematics of the vx300s: `T(q) = e^[S1]q1 ··· e^[S6]q6 · M`.
pub fn vx300s_fk(q: &[f64; 6]) -> Pose {
    let mut t = Pose::IDENTITY;
    for (s, &qi) in VX300S_SCREWS.iter().zip(q) {
        t = t.mul(&s.exp(qi));
    }
    t.mul(&Pose {
        rot: Pose::IDENTITY.rot,
        pos: VX300S_M_POS,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_poses_from_algorithms_md() {
        let home = vx300s_fk(&[0.0; 6]);
        assert!((home.pos[0] - 0.536494).abs() < 1e-12 && (home.pos[2] - 0.42705).abs() < 1e-12);
        assert!(home.pitch().abs() < 1e-12);
        let start = vx300s_fk(&[0.0, -0.96, 1.16, 0.0, -0.3, 0.0]);
        assert!((start.pos[0] - 0.2585).abs() < 5e-4, "{:?}", start.pos);
        assert!((start.pos[2] - 0.306).abs() < 5e-4, "{:?}", start.pos);
        assert!((start.pitch() - (-0.10)).abs() < 1e-9);
        let sleep = vx300s_fk(&[0.0, -1.85, 1.55, 0.0, 0.8, 0.0]);
        assert!((sleep.pitch() - 0.5).abs() < 1e-9);
        // With forearm roll the pitch is not the sum of the pitch joints.
        let rolled = vx300s_fk(&[0.0, 0.3, 0.2, 0.7, 0.4, 0.0]);
        assert!((rolled.pitch() - 0.7796).abs() < 1e-4, "{}", rolled.pitch());
    }
}
