//! The kinematic world of one rollout: synth's scene, the follower tracking the commanded
//! action through synth's leader → follower model, joint and velocity limits on the command
//! (each clamp counted), the object grasped, carried and released by a geometric rule, and
//! task completion from the follower's passage through the task's key poses.

use crate::features::kinematics::{VX300S_LIMITS, VX300S_VEL_LIMIT};
use crate::synth::motion::{self, FPS, Scene};
use crate::synth::render::{self, FrameState};

/// A closed gripper (normalized follower position below this) near the object holds it.
pub const GRASP_CLOSED: f64 = 0.45;
/// An open gripper (above this) lets a held object go.
pub const RELEASE_OPEN: f64 = 0.6;
/// How near (m) the gripper's tip must be to the object to take it.
pub const GRASP_RADIUS: f64 = 0.10;
/// A key pose is reached when waist, shoulder and elbow are all within this (rad).
pub const KEY_TOLERANCE: f64 = 0.1;

/// The state of one simulated episode.
pub struct World {
    follower: [f64; 7],
    prev_cmd: Option<[f64; 7]>,
    object: [f64; 3],
    held: bool,
    keys: Vec<[f64; 3]>,
    reached: usize,
    clamps: u64,
}

impl World {
    /// A world for `task` in `scene`, the follower at `start`. The object rests where the
    /// task's grasp waypoint (at mid pitch) puts the gripper, or at synth's resting place for
    /// tasks that do not grasp.
    pub fn new(task: &str, scene: Scene, start: [f64; 7]) -> World {
        let object = match motion::grasp_pose(task, scene, 0.5) {
            Some(p) => {
                let tip = render::ee_pose(&p).pos;
                [tip[0], tip[1], tip[2].max(0.02)]
            }
            None => crate::synth::object_start(scene),
        };
        World {
            follower: start,
            prev_cmd: None,
            object,
            held: false,
            keys: motion::key_poses(task, scene),
            reached: 0,
            clamps: 0,
        }
    }

    /// The follower's joints now (before sensor noise).
    pub fn follower(&self) -> [f64; 7] {
        self.follower
    }

    /// What the cameras see now.
    pub fn frame_state(&self) -> FrameState {
        FrameState {
            ee: render::ee_pose(&self.follower),
            object: self.object,
            held: self.held,
        }
    }

    pub fn held(&self) -> bool {
        self.held
    }

    /// Clamp a command to the joint limits and the velocity limit (counting each clamped
    /// joint), track it for one frame, and update the object; returns the applied command.
    pub fn step(&mut self, cmd: &[f64]) -> [f64; 7] {
        let mut c = [0.0; 7];
        let vmax = VX300S_VEL_LIMIT / FPS;
        for j in 0..6 {
            let (lo, hi) = VX300S_LIMITS[j];
            let mut v = cmd[j];
            if v < lo || v > hi {
                v = v.clamp(lo, hi);
                self.clamps += 1;
            }
            if let Some(p) = self.prev_cmd
                && (v - p[j]).abs() > vmax
            {
                v = v.clamp(p[j] - vmax, p[j] + vmax);
                self.clamps += 1;
            }
            c[j] = v;
        }
        c[6] = cmd[6];
        if !(0.0..=1.0).contains(&c[6]) {
            c[6] = c[6].clamp(0.0, 1.0);
            self.clamps += 1;
        }
        self.prev_cmd = Some(c);
        motion::track(&mut self.follower, &c, self.held);
        let tip = render::ee_pose(&self.follower).pos;
        let g = self.follower[6];
        if !self.held && g < GRASP_CLOSED && dist(tip, self.object) < GRASP_RADIUS {
            self.held = true;
        } else if self.held && g > RELEASE_OPEN {
            self.held = false;
            self.object[2] = 0.02;
        }
        if self.held {
            self.object = crate::synth::carried(tip);
        }
        if let Some(k) = self.keys.get(self.reached)
            && (0..3).all(|j| (self.follower[j] - k[j]).abs() < KEY_TOLERANCE)
        {
            self.reached += 1;
        }
        c
    }

    /// (key poses reached in order, key poses of the task, clamped joint commands).
    pub fn outcome(&self) -> (usize, usize, u64) {
        (self.reached, self.keys.len(), self.clamps)
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}
