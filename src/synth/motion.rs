//! Joint-space motion of one synthetic demonstration: task waypoints, mode-dependent timing
//! (steady A ↔ dynamic B, interpolated by the motion-mode scaler), leader/follower tracking.

use crate::features::kinematics::{VX300S_LIMITS, VX300S_VEL_LIMIT};
use crate::rng::Rng;

/// Frames per second of the synthetic recorder (ALOHA's `DT = 0.02`).
pub const FPS: f64 = 50.0;

/// ALOHA `START_ARM_POSE` arm joints.
pub const START_ARM: [f64; 6] = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];

/// The hand drift's low-pass coefficient per frame (two stages) and gain: a stationary
/// standard deviation of ~2 mrad, ~0.3 rad/s² of second-difference noise per joint.
const HAND_LOWPASS: f64 = 0.9;
const HAND_DRIFT_GAIN: f64 = 0.0123;

/// Approach pitch (rad, positive down) that Mode A holds throughout: "gripper kept level".
const PITCH_A: f64 = 0.12;

/// One task waypoint: where the arm goes and what happens there.
#[derive(Debug, Clone, Copy)]
struct Wp {
    waist: f64,
    shoulder: f64,
    elbow: f64,
    roll: f64,
    rotate: f64,
    /// Leader gripper command, normalized (0 closed, 1 open).
    grip: f64,
    /// Approach pitch in Mode A (`PITCH_A`, the level gripper, except at the start pose) and
    /// in Mode B at this waypoint.
    pitch_a: f64,
    pitch_b: f64,
    /// Pause after reaching the waypoint, seconds, in Mode A and in Mode B.
    dwell_a: f64,
    dwell_b: f64,
    /// After reaching: the object is now held (Some(true)) or released (Some(false)).
    grasp: Option<bool>,
    /// Mode B hesitates (goes part way, backs off, resumes) on the way here.
    hesitate: bool,
}

fn wp(waist: f64, shoulder: f64, elbow: f64, grip: f64, pitch_b: f64) -> Wp {
    Wp {
        waist,
        shoulder,
        elbow,
        roll: 0.0,
        rotate: 0.0,
        grip,
        pitch_a: PITCH_A,
        pitch_b,
        dwell_a: 0.3,
        dwell_b: 0.05,
        grasp: None,
        hesitate: false,
    }
}

impl Wp {
    fn dwell(mut self, a: f64, b: f64) -> Self {
        self.dwell_a = a;
        self.dwell_b = b;
        self
    }
    fn grasp(mut self, held: bool) -> Self {
        self.grasp = Some(held);
        self
    }
    fn hesitate(mut self) -> Self {
        self.hesitate = true;
        self
    }
    fn rotate(mut self, r: f64) -> Self {
        self.rotate = r;
        self
    }
}

/// Per-episode scene randomization: where the object is.
#[derive(Debug, Clone, Copy)]
pub struct Scene {
    /// Waist angle that points at the object (rad).
    pub object_yaw: f64,
    /// Shoulder offset that reaches the object (rad); the object's distance jitter.
    pub reach: f64,
}

/// The waypoint list of a task (the start pose is implied at both ends).
fn task_waypoints(task: &str, sc: Scene) -> Vec<Wp> {
    let (y, r) = (sc.object_yaw, sc.reach);
    match task {
        "pick" => vec![
            wp(y, -0.35 + r, 0.75, 1.0, 0.55).dwell(1.0, 0.0).hesitate(),
            wp(y, 0.05 + r, 0.55, 1.0, 0.95).dwell(0.4, 0.0),
            wp(y, 0.05 + r, 0.55, 0.12, 0.95)
                .grasp(true)
                .dwell(0.3, 0.05),
            wp(y, -0.45, 0.80, 0.12, 0.2),
            wp(y + 0.6, 0.0 + r, 0.60, 0.12, 0.8).dwell(0.6, 0.0),
            wp(y + 0.6, 0.0 + r, 0.60, 1.0, 0.8).grasp(false),
            wp(y + 0.6, -0.45, 0.80, 1.0, 0.3),
        ],
        "pour" => vec![
            wp(y, -0.30 + r, 0.70, 1.0, 0.5).dwell(1.0, 0.0).hesitate(),
            wp(y, 0.0 + r, 0.55, 1.0, 0.7),
            wp(y, 0.0 + r, 0.55, 0.3, 0.7).grasp(true),
            wp(y, -0.50, 0.75, 0.3, 0.1),
            wp(y - 0.5, -0.30, 0.60, 0.3, 0.3).dwell(0.5, 0.0),
            wp(y - 0.5, -0.30, 0.60, 0.3, 0.6)
                .rotate(1.9)
                .dwell(0.8, 0.2),
            wp(y - 0.5, -0.30, 0.60, 0.3, 0.3),
            wp(y, 0.0 + r, 0.55, 0.3, 0.8).dwell(0.4, 0.0),
            wp(y, 0.0 + r, 0.55, 1.0, 0.8).grasp(false),
            wp(y, -0.45, 0.80, 1.0, 0.2),
        ],
        "look" => vec![
            wp(y, -0.70 + r, 0.60, 0.1, 0.6).dwell(0.8, 0.0),
            wp(y + 0.45, -0.70 + r, 0.60, 0.1, 0.9)
                .dwell(0.8, 0.1)
                .hesitate(),
            wp(y - 0.45, -0.70 + r, 0.60, 0.1, 0.3).dwell(0.8, 0.1),
            wp(y, -0.60 + r, 0.55, 0.1, 0.8).dwell(1.0, 0.2),
        ],
        "avoid" => vec![
            wp(y + 0.35, -0.80, 0.50, 1.0, 0.1),
            wp(y, -0.60, 0.30, 1.0, 0.4).hesitate(),
            wp(y - 0.7, 0.0 + r, 0.55, 1.0, 0.9).dwell(1.0, 0.0),
            wp(y - 0.7, 0.0 + r, 0.55, 0.2, 0.9).grasp(true),
            wp(y - 0.7, -0.50, 0.70, 0.2, 0.3),
            wp(y, -0.60, 0.30, 0.2, 0.5),
        ],
        "highfive" => vec![
            wp(y, -0.90, 0.20, 1.0, -0.3).dwell(0.6, 0.0),
            wp(y, -0.45 + r, -0.10, 1.0, -0.5)
                .dwell(0.5, 0.0)
                .hesitate(),
            wp(y, -0.90, 0.20, 1.0, -0.2).dwell(0.4, 0.0),
        ],
        "push" => vec![
            wp(y + 0.4, -0.10 + r, 0.70, 0.1, 0.8).dwell(0.8, 0.0),
            wp(y + 0.4, 0.15 + r, 0.50, 0.1, 1.0).hesitate(),
            wp(y - 0.3, 0.20 + r, 0.45, 0.1, 1.0).dwell(0.3, 0.0),
            wp(y - 0.3, -0.40, 0.80, 0.1, 0.4),
        ],
        _ => vec![wp(y, -0.3 + r, 0.6, 0.5, 0.5).dwell(1.0, 0.0)],
    }
}

/// Minimum-jerk profile on [0, 1].
fn min_jerk(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// The generated streams of one episode, at [`FPS`], for one arm.
#[derive(Debug, Clone)]
pub struct ArmMotion {
    /// Leader (commanded) arm joints + normalized gripper, per frame.
    pub leader: Vec<[f64; 7]>,
    /// Follower (measured) arm joints + normalized gripper position, per frame.
    pub follower: Vec<[f64; 7]>,
    /// The follower's true joints, before the sensor noise: what the cameras see.
    pub pose: Vec<[f64; 7]>,
    /// Follower velocities (rad/s; gripper normalized per s).
    pub velocity: Vec<[f64; 7]>,
    /// Follower efforts (N·m-like units; gripper load).
    pub effort: Vec<[f64; 7]>,
    /// Whether the object is held at each frame.
    pub held: Vec<bool>,
}

/// The pitch of ALOHA's start pose (wrist_angle = pitch − shoulder − elbow = −0.3).
const PITCH_START: f64 = START_ARM[4] + START_ARM[1] + START_ARM[2];

/// The start (and end) pose of every demonstration, the same in every mode: ALOHA's
/// `START_ARM_POSE` with the gripper at 0.1. A mode-dependent start would tell the mode
/// before anything moves.
pub fn start_pose() -> [f64; 7] {
    let mut q = [0.1; 7];
    q[..6].copy_from_slice(&START_ARM);
    q
}

/// Generate the arm motion for `task` with A-ness `alpha` (1 = Mode A, 0 = Mode B).
pub fn generate(task: &str, alpha: f64, scene: Scene, rng: &mut Rng) -> ArmMotion {
    let alpha = alpha.clamp(0.0, 1.0);
    let start = Wp {
        waist: START_ARM[0],
        shoulder: START_ARM[1],
        elbow: START_ARM[2],
        roll: 0.0,
        rotate: 0.0,
        grip: 0.1,
        pitch_a: PITCH_START,
        pitch_b: PITCH_START,
        dwell_a: 0.6,
        dwell_b: 0.3,
        grasp: None,
        hesitate: false,
    };
    let mut wps = vec![start];
    wps.extend(task_waypoints(task, scene));
    wps.push(Wp {
        dwell_a: 0.8,
        dwell_b: 0.6,
        ..start
    });
    // Time budget: 16 s (Mode B) .. 20 s (Mode A), jittered.
    let total_s = 16.0 + 4.0 * alpha + rng.range(-0.4, 0.4);
    let n = (total_s * FPS).round() as usize;
    let segs = schedule(&wps, alpha, total_s);
    let (mut leader, held) = leader_path(&wps, &segs, alpha, n);
    limit(&mut leader);
    let (mut follower, mut velocity, mut effort) = follow(&leader, &held);
    let pose = follower.clone();

    // Hand noise (a slow drift: white noise through two first-order low-passes, ~2 mrad,
    // so it is not what the acceleration metric measures — white hand noise of 1.5 mrad a
    // frame was ~22 rad/s² of it and drowned the modes' difference) and sensor noise.
    let mut drift = [[0.0f64; 7]; 2];
    for f in 0..n {
        for j in 0..7 {
            drift[0][j] = HAND_LOWPASS * drift[0][j] + (1.0 - HAND_LOWPASS) * rng.normal();
            drift[1][j] = HAND_LOWPASS * drift[1][j] + (1.0 - HAND_LOWPASS) * drift[0][j];
            leader[f][j] += HAND_DRIFT_GAIN * drift[1][j];
            follower[f][j] += 0.0008 * rng.normal();
            velocity[f][j] += 0.01 * rng.normal();
            effort[f][j] += 0.03 * rng.normal();
        }
        leader[f][6] = leader[f][6].clamp(0.0, 1.0);
        follower[f][6] = follower[f][6].clamp(0.0, 1.0);
    }
    ArmMotion {
        leader,
        follower,
        pose,
        velocity,
        effort,
        held,
    }
}

/// Pose of a waypoint as 6 arm joints + gripper; wrist_angle realizes the pitch.
fn pose(w: &Wp, alpha: f64) -> [f64; 7] {
    let pitch = alpha * w.pitch_a + (1.0 - alpha) * w.pitch_b;
    let wrist = pitch - w.shoulder - w.elbow;
    [
        w.waist, w.shoulder, w.elbow, w.roll, wrist, w.rotate, w.grip,
    ]
}

/// One move of the schedule: from one waypoint's pose to the next.
struct Seg {
    t0: f64,
    dur: f64,
    from: [f64; 7],
    to: [f64; 7],
    hesitate: bool,
}

/// The piecewise schedule over `total_s` seconds: a move between consecutive waypoints (its
/// time proportional to the largest joint change), holds (dwells) in between.
fn schedule(wps: &[Wp], alpha: f64, total_s: f64) -> Vec<Seg> {
    let b = 1.0 - alpha;
    let dwells: Vec<f64> = wps
        .iter()
        .map(|w| alpha * w.dwell_a + b * w.dwell_b)
        .collect();
    let moves: Vec<f64> = wps
        .windows(2)
        .map(|p| {
            let (a, c) = (pose(&p[0], alpha), pose(&p[1], alpha));
            let d = (0..6).map(|j| (a[j] - c[j]).abs()).fold(0.0, f64::max);
            0.35 + d + 0.3 * (a[6] - c[6]).abs()
        })
        .collect();
    let dwell_total: f64 = dwells.iter().sum();
    let move_total: f64 = moves.iter().sum();
    let scale = ((total_s - dwell_total).max(total_s * 0.3)) / move_total;
    let mut segs = Vec::new();
    let mut t = dwells[0];
    for i in 0..wps.len() - 1 {
        let dur = moves[i] * scale;
        segs.push(Seg {
            t0: t,
            dur,
            from: pose(&wps[i], alpha),
            to: pose(&wps[i + 1], alpha),
            hesitate: wps[i + 1].hesitate,
        });
        t += dur + dwells[i + 1];
    }
    segs
}

/// The leader's commanded path over `n` frames and whether the object is held at each: Mode A
/// follows minimum-jerk moves; Mode B reaches each goal at half the move time, bounces back and
/// hesitates where a waypoint says so.
fn leader_path(wps: &[Wp], segs: &[Seg], alpha: f64, n: usize) -> (Vec<[f64; 7]>, Vec<bool>) {
    let b = 1.0 - alpha;
    // Mode B reaches each goal at half the segment time, then bounces back.
    let reach_frac = alpha + b * 0.5;
    let bounce_amp = 0.10 * b;
    let hesitate_amp = 0.22 * b;
    let bounce_hz = 2.2;

    let mut leader = Vec::with_capacity(n);
    let mut held_now = false;
    let mut held = Vec::with_capacity(n);
    let mut next_event = 0usize;
    for f in 0..n {
        let time = f as f64 / FPS;
        // Base position: the segment we are in (or the hold after it).
        let mut q = pose(&wps[0], alpha);
        for s in segs {
            if time < s.t0 {
                break;
            }
            let tau = ((time - s.t0) / s.dur).clamp(0.0, 1.0);
            let p = alpha * min_jerk(tau) + b * min_jerk(tau / reach_frac.max(1e-6));
            for j in 0..7 {
                q[j] = s.from[j] + (s.to[j] - s.from[j]) * p;
            }
            if s.hesitate && tau < 1.0 {
                let h = (std::f64::consts::PI * tau).sin().powi(2) * hesitate_amp;
                for j in 0..6 {
                    q[j] -= (s.to[j] - s.from[j])
                        * h
                        * (tau * 2.0 * std::f64::consts::PI).sin().max(0.0);
                }
            }
        }
        // Bounce-back after each Mode B arrival (decaying, summed over past arrivals).
        if bounce_amp > 0.0 {
            for s in segs {
                let t_reach = s.t0 + s.dur * reach_frac;
                if time > t_reach {
                    let dt = time - t_reach;
                    let k = bounce_amp
                        * (-3.5 * dt).exp()
                        * (2.0 * std::f64::consts::PI * bounce_hz * dt).sin();
                    for j in 0..6 {
                        q[j] += (s.to[j] - s.from[j]) * k;
                    }
                }
            }
        }
        // Grasp events fire once the arm has arrived at the waypoint that declares them.
        while next_event < segs.len() && time >= segs[next_event].t0 + segs[next_event].dur {
            if let Some(g) = wps[next_event + 1].grasp {
                held_now = g;
            }
            next_event += 1;
        }
        held.push(held_now);
        leader.push(q);
    }
    (leader, held)
}

/// Physical limits: joint ranges and the π rad/s velocity limit (with margin).
fn limit(leader: &mut [[f64; 7]]) {
    let vmax = 0.92 * VX300S_VEL_LIMIT / FPS;
    for f in 0..leader.len() {
        for j in 0..6 {
            let (lo, hi) = VX300S_LIMITS[j];
            let mut v = leader[f][j].clamp(lo + 0.01, hi - 0.01);
            if f > 0 {
                let prev = leader[f - 1][j];
                v = v.clamp(prev - vmax, prev + vmax);
            }
            leader[f][j] = v;
        }
        leader[f][6] = leader[f][6].clamp(0.0, 1.0);
    }
}

/// Joint samples of one arm: positions, velocities, efforts per frame.
type Samples = Vec<[f64; 7]>;

/// The follower's tracking gain per frame: arm joints, gripper (first-order lag).
const TRACK_ARM: f64 = 0.45;
const TRACK_GRIPPER: f64 = 0.25;
/// How far a held object keeps the follower's gripper open (normalized).
pub const HELD_GRIPPER: f64 = 0.34;

/// One frame of the leader → follower model: first-order lag behind the command, the
/// gripper blocked by a held object.
pub fn track(cur: &mut [f64; 7], cmd: &[f64; 7], held: bool) {
    for j in 0..7 {
        let k = if j == 6 { TRACK_GRIPPER } else { TRACK_ARM };
        cur[j] += (cmd[j] - cur[j]) * k;
    }
    if held {
        cur[6] = cur[6].max(HELD_GRIPPER);
    }
}

/// The follower: [`track`] frame by frame from the leader's first pose; its velocities and
/// efforts ([`dynamics`]). Frame f holds the follower as it was measured *before* command f
/// went out (a robot's observation precedes the action it leads to; the simulation's policy
/// sees the same).
fn follow(leader: &[[f64; 7]], held: &[bool]) -> (Samples, Samples, Samples) {
    let n = leader.len();
    let mut follower = Vec::with_capacity(n);
    let mut cur = leader[0];
    for f in 0..n {
        follower.push(cur);
        track(&mut cur, &leader[f], held[f]);
    }
    let (velocity, effort) = dynamics(&follower, held);
    (follower, velocity, effort)
}

/// Velocities (central differences) and efforts (gravity load, heavier when holding, plus
/// inertia) of a follower trajectory.
pub fn dynamics(follower: &[[f64; 7]], held: &[bool]) -> (Samples, Samples) {
    let n = follower.len();
    let mut velocity = vec![[0.0; 7]; n];
    for f in 0..n {
        let (a, c) = (f.saturating_sub(1), (f + 1).min(n - 1));
        let span = (c - a).max(1) as f64 / FPS;
        for j in 0..7 {
            velocity[f][j] = (follower[c][j] - follower[a][j]) / span;
        }
    }
    let mut effort = vec![[0.0; 7]; n];
    for f in 0..n {
        let q = follower[f];
        let load = if held[f] { 1.25 } else { 1.0 };
        let acc = if f > 0 && f + 1 < n {
            (0..6)
                .map(|j| (follower[f + 1][j] - 2.0 * q[j] + follower[f - 1][j]) * FPS * FPS)
                .collect::<Vec<_>>()
        } else {
            vec![0.0; 6]
        };
        effort[f] = [
            0.05 * acc[0],
            load * 7.5 * (q[1] + 0.45 * q[2]).cos() + 0.08 * acc[1],
            load * 3.8 * (q[1] + q[2]).cos() + 0.05 * acc[2],
            0.01 * acc[3],
            load * 0.9 * (q[1] + q[2] + q[4]).cos(),
            0.005 * acc[5],
            if held[f] { 0.6 } else { 0.05 },
        ];
    }
    (velocity, effort)
}

/// A task's key poses for a scene: the (waist, shoulder, elbow) of each of its waypoints in
/// order (what places the wrist; the wrist angles carry the mode's pitch), for completion.
pub fn key_poses(task: &str, scene: Scene) -> Vec<[f64; 3]> {
    task_waypoints(task, scene)
        .iter()
        .map(|w| [w.waist, w.shoulder, w.elbow])
        .collect()
}

/// The arm pose of a task's grasp waypoint (the first that closes on the object) at A-ness
/// `alpha`, if the task grasps.
pub fn grasp_pose(task: &str, scene: Scene, alpha: f64) -> Option<[f64; 7]> {
    task_waypoints(task, scene)
        .iter()
        .find(|w| w.grasp == Some(true))
        .map(|w| pose(w, alpha))
}

/// What a task does with the object, for the simulation's success.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectGoal {
    /// The task does not grasp.
    None,
    /// Taken and held to the end.
    Carry,
    /// Taken and set down with the gripper's tip over this (x, y) of the table.
    Place([f64; 2]),
}

/// The task's object goal in a scene: where its last release waypoint (at the pitch halfway
/// between the modes, as the object's resting place) puts the gripper's tip.
pub fn object_goal(task: &str, scene: Scene) -> ObjectGoal {
    let wps = task_waypoints(task, scene);
    match wps.iter().rev().find_map(|w| w.grasp) {
        None => ObjectGoal::None,
        Some(true) => ObjectGoal::Carry,
        Some(false) => {
            let w = wps
                .iter()
                .rev()
                .find(|w| w.grasp == Some(false))
                .expect("found above");
            let tip = crate::synth::render::ee_pose(&pose(w, 0.5)).pos;
            ObjectGoal::Place([tip[0], tip[1]])
        }
    }
}

/// A resting second arm (bimanual files): the start pose with a slight sway.
pub fn resting(n: usize, rng: &mut Rng) -> ArmMotion {
    let phase = rng.range(0.0, std::f64::consts::TAU);
    let mut leader = Vec::with_capacity(n);
    for f in 0..n {
        let s = 0.004 * (f as f64 / FPS * 0.7 + phase).sin();
        let mut q = [0.0; 7];
        q[..6].copy_from_slice(&START_ARM);
        q[0] += s;
        q[1] += s;
        q[6] = 0.1;
        leader.push(q);
    }
    let mut follower = leader.clone();
    let pose = follower.clone();
    for f in 0..n {
        for j in 0..7 {
            leader[f][j] += 0.0008 * rng.normal();
            follower[f][j] += 0.0005 * rng.normal();
        }
    }
    let velocity = vec![[0.0; 7]; n];
    let effort: Vec<[f64; 7]> = follower
        .iter()
        .map(|q| {
            [
                0.0,
                7.5 * (q[1] + 0.45 * q[2]).cos(),
                3.8 * (q[1] + q[2]).cos(),
                0.0,
                0.9,
                0.0,
                0.05,
            ]
        })
        .collect();
    ArmMotion {
        leader,
        follower,
        pose,
        velocity,
        effort,
        held: vec![false; n],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn speed_stats(m: &ArmMotion) -> (f64, f64) {
        let mut max_v: f64 = 0.0;
        let mut sum = 0.0;
        for w in m.leader.windows(2) {
            let mut s2 = 0.0;
            for j in 0..6 {
                let v = (w[1][j] - w[0][j]) * FPS;
                max_v = max_v.max(v.abs());
                s2 += v * v;
            }
            sum += s2.sqrt();
        }
        (max_v, sum / (m.leader.len() - 1) as f64)
    }

    #[test]
    fn every_mode_starts_and_ends_at_the_start_pose() {
        let sc = Scene {
            object_yaw: -0.1,
            reach: 0.05,
        };
        for task in ["pick", "pour", "look", "avoid", "highfive", "push"] {
            for alpha in [0.0, 0.5, 1.0] {
                let m = generate(task, alpha, sc, &mut Rng::new(5));
                // the end still carries Mode B's decaying bounce-back
                let end = *m.leader.last().unwrap();
                for (q, tol) in [(m.leader[0], 0.01), (m.follower[0], 0.01), (end, 0.05)] {
                    for j in 0..7 {
                        assert!(
                            (q[j] - start_pose()[j]).abs() < tol,
                            "{task} {alpha} joint {j}: {q:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn plausible_for_a_vx300s_and_mode_b_is_faster() {
        for task in ["pick", "pour", "look", "avoid", "highfive", "push"] {
            let sc = Scene {
                object_yaw: 0.1,
                reach: 0.02,
            };
            let a = generate(task, 1.0, sc, &mut Rng::new(3));
            let b = generate(task, 0.0, sc, &mut Rng::new(3));
            for m in [&a, &b] {
                assert!(
                    (800..=1020).contains(&m.leader.len()),
                    "{task}: {}",
                    m.leader.len()
                );
                let (vmax, _) = speed_stats(m);
                // Noise can add a hair on top of the 0.92π rate limit.
                assert!(vmax < std::f64::consts::PI, "{task}: {vmax}");
                for q in &m.leader {
                    for j in 0..6 {
                        let (lo, hi) = VX300S_LIMITS[j];
                        assert!(q[j] > lo && q[j] < hi, "{task} joint {j}: {}", q[j]);
                    }
                }
            }
            let (_, mean_a) = speed_stats(&a);
            let (_, mean_b) = speed_stats(&b);
            assert!(mean_b > mean_a * 1.15, "{task}: A {mean_a} B {mean_b}");
        }
    }
}
