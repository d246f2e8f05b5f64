//! The kinematic world of one rollout: synth's scene, the follower tracking the commanded
//! action through synth's leader → follower model, joint and velocity limits on the command
//! (each clamp counted), the object grasped, carried and released by a geometric rule, task
//! completion from the follower's passage through the task's key poses, and success: every
//! key pose in order and, for a task that grasps, the object taken and (where the task sets
//! it down) released within [`PLACE_TOLERANCE`] of the task's place.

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
/// A released object counts as set down in its place within this distance on the table (m).
pub const PLACE_TOLERANCE: f64 = 0.10;

/// The state of one simulated episode.
pub struct World {
    follower: [f64; 7],
    prev_cmd: Option<[f64; 7]>,
    object: [f64; 3],
    held: bool,
    keys: Vec<[f64; 3]>,
    reached: usize,
    clamps: u64,
    /// What the task does with the object (see [`motion::object_goal`]).
    goal: motion::ObjectGoal,
    /// The object has been taken at least once.
    taken: bool,
}

impl World {
    /// A world for `task` in `scene`: the follower at synth's start pose (the same at every
    /// s), the object where synth's demonstrations of the scene have it.
    pub fn new(task: &str, scene: Scene) -> World {
        World {
            follower: motion::start_pose(),
            prev_cmd: None,
            object: crate::synth::object_start(task, scene),
            held: false,
            keys: motion::key_poses(task, scene),
            reached: 0,
            clamps: 0,
            goal: motion::object_goal(task, scene),
            taken: false,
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
            self.taken = true;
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

    /// The task is done: every key pose reached in order, and the object taken and then held
    /// or set down in its place, as the task asks.
    pub fn success(&self) -> bool {
        if self.reached < self.keys.len() {
            return false;
        }
        match self.goal {
            motion::ObjectGoal::None => true,
            motion::ObjectGoal::Carry => self.taken && self.held,
            motion::ObjectGoal::Place(xy) => {
                self.taken
                    && !self.held
                    && ((self.object[0] - xy[0]).powi(2) + (self.object[1] - xy[1]).powi(2)).sqrt()
                        < PLACE_TOLERANCE
            }
        }
    }

    /// Where the object is now.
    pub fn object(&self) -> [f64; 3] {
        self.object
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    const TASKS: [&str; 6] = ["pick", "pour", "look", "avoid", "highfive", "push"];

    fn scene() -> Scene {
        Scene {
            object_yaw: 0.1,
            reach: 0.03,
        }
    }

    /// Drive a world with `cmds`; the frame of success, if any.
    fn drive(task: &str, cmds: &[[f64; 7]]) -> (Option<usize>, World) {
        let mut w = World::new(task, scene());
        for (f, c) in cmds.iter().enumerate() {
            w.step(c);
            if w.success() {
                return (Some(f), w);
            }
        }
        (None, w)
    }

    #[test]
    fn the_demonstration_succeeds_in_both_modes_and_holding_still_never_does() {
        for task in TASKS {
            for alpha in [0.0, 1.0] {
                let m = motion::generate(task, alpha, scene(), &mut Rng::new(1));
                let (done, w) = drive(task, &m.leader);
                assert!(done.is_some(), "{task} alpha {alpha}: {:?}", w.outcome());
                let still = vec![motion::start_pose(); m.leader.len()];
                assert_eq!(drive(task, &still).0, None, "{task}");
            }
        }
    }

    #[test]
    fn a_task_that_grasps_needs_the_object_taken_and_set_down_in_its_place() {
        // pick with the gripper never reopened: every key pose, but the object stays held
        let mut m = motion::generate("pick", 1.0, scene(), &mut Rng::new(2));
        let grasped = m.held.iter().position(|h| *h).expect("pick grasps");
        for c in &mut m.leader[grasped..] {
            c[6] = c[6].min(0.12);
        }
        let (done, w) = drive("pick", &m.leader);
        assert_eq!(done, None);
        assert_eq!(w.outcome().0, w.outcome().1, "every key pose was reached");
        // the same path with the gripper never closed: the object is never taken
        let mut m = motion::generate("pick", 1.0, scene(), &mut Rng::new(2));
        for c in &mut m.leader {
            c[6] = 1.0;
        }
        assert_eq!(drive("pick", &m.leader).0, None);
        // avoid carries the object to the end: taken and held
        let m = motion::generate("avoid", 0.0, scene(), &mut Rng::new(3));
        let (done, w) = drive("avoid", &m.leader);
        assert!(done.is_some() && w.held());
    }
}
