//! Which topic is which: the roles of the ALOHA ROS 2 layout (followers, leaders, cameras),
//! `--topic` overrides, and joints mapped by name onto the ALOHA vectors (gripper normalized
//! as ALOHA 2 does).

use super::*;
use crate::error::Invalid;

/// The joint names an Interbotix arm driver publishes in `JointState.name`: six arm joints
/// (in ALOHA vector order), the gripper joint (rad) and the two finger positions (m).
pub const INTERBOTIX_JOINT_NAMES: [&str; 9] = {
    // ALOHA's vector order (the one list), then the two finger positions.
    let arm = crate::episode::ARM_JOINTS;
    let mut out = [""; 9];
    let mut i = 0;
    while i < arm.len() {
        out[i] = arm[i];
        i += 1;
    }
    out[7] = "left_finger";
    out[8] = "right_finger";
    out
};

/// ALOHA 2 (Interbotix `aloha/constants.py`) gripper constants.
pub mod gripper {
    pub const LEADER_JOINT_OPEN: f64 = 0.8298;
    pub const LEADER_JOINT_CLOSE: f64 = -0.0552;
    pub const FOLLOWER_POSITION_OPEN: f64 = 0.0579;
    pub const FOLLOWER_POSITION_CLOSE: f64 = 0.0440;
    pub const FOLLOWER_JOINT_OPEN: f64 = 1.6214;
    pub const FOLLOWER_JOINT_CLOSE: f64 = 0.6197;

    /// Leader gripper joint (rad) → [0, 1] (`LEADER_GRIPPER_JOINT_NORMALIZE_FN`).
    pub fn leader_joint_normalize(x: f64) -> f64 {
        (x - LEADER_JOINT_CLOSE) / (LEADER_JOINT_OPEN - LEADER_JOINT_CLOSE)
    }
    /// Follower finger position (m) → [0, 1] (`FOLLOWER_GRIPPER_POSITION_NORMALIZE_FN`).
    pub fn follower_position_normalize(x: f64) -> f64 {
        (x - FOLLOWER_POSITION_CLOSE) / (FOLLOWER_POSITION_OPEN - FOLLOWER_POSITION_CLOSE)
    }
    /// Follower finger velocity (m/s) → normalized (`FOLLOWER_GRIPPER_VELOCITY_NORMALIZE_FN`).
    pub fn follower_velocity_normalize(x: f64) -> f64 {
        x / (FOLLOWER_POSITION_OPEN - FOLLOWER_POSITION_CLOSE)
    }
}

/// What a topic is for.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum Role {
    Follower(String),
    Leader(String),
    Camera(String),
}

impl Role {
    /// `follower_left`, `leader_right`, `camera.cam_high`.
    pub fn name(&self) -> String {
        match self {
            Role::Follower(s) => format!("follower_{s}"),
            Role::Leader(s) => format!("leader_{s}"),
            Role::Camera(c) => format!("camera.{c}"),
        }
    }
    /// Parse a `--topic ROLE=TOPIC` role.
    pub fn parse(s: &str) -> Option<Role> {
        if let Some(c) = s.strip_prefix("camera.") {
            return (!c.is_empty()).then(|| Role::Camera(c.to_string()));
        }
        match s {
            "follower_left" => Some(Role::Follower("left".into())),
            "follower_right" => Some(Role::Follower("right".into())),
            "leader_left" => Some(Role::Leader("left".into())),
            "leader_right" => Some(Role::Leader("right".into())),
            _ => None,
        }
    }
}

/// The ALOHA ROS 2 default role of a topic, if it has one.
pub fn default_role(topic: &str) -> Option<Role> {
    for side in ["left", "right"] {
        if topic == format!("/follower_{side}/joint_states") {
            return Some(Role::Follower(side.into()));
        }
        if topic == format!("/leader_{side}/joint_states") {
            return Some(Role::Leader(side.into()));
        }
    }
    let t = topic.strip_suffix("/compressed").unwrap_or(topic);
    for suffix in [
        "/camera/color/image_rect_raw",
        "/color/image_rect_raw",
        "/image_raw",
    ] {
        if let Some(cam) = t.strip_suffix(suffix) {
            let cam = cam.trim_start_matches('/');
            let cam = cam.strip_prefix("usb_").unwrap_or(cam);
            if !cam.is_empty() && !cam.contains('/') {
                return Some(Role::Camera(cam.to_string()));
            }
        }
    }
    None
}

pub(super) fn role_of(topic: &str, opts: &McapOptions) -> Option<Role> {
    for (role, t) in &opts.topics {
        if t == topic {
            return Role::parse(role);
        }
    }
    let r = default_role(topic)?;
    // an overridden role no longer takes its default topic
    (!opts.topics.contains_key(&r.name())).then_some(r)
}

pub(super) fn stamp(v: &Value, log_time: u64) -> i64 {
    let sec = v
        .path("header.stamp.sec")
        .and_then(Value::as_i64)
        .unwrap_or(0);
    let ns = v
        .path("header.stamp.nanosec")
        .and_then(Value::as_i64)
        .unwrap_or(0);
    if sec == 0 && ns == 0 {
        log_time as i64
    } else {
        sec * 1_000_000_000 + ns
    }
}

pub(super) fn numbers<'a>(v: &'a Value, name: &str) -> &'a [f64] {
    match v.get(name) {
        Some(Value::Numbers(x)) => x,
        _ => &[],
    }
}

/// Position, velocity and effort of one arm's 7 ALOHA values.
pub(super) type Mapped = ([f64; 7], [f64; 7], [f64; 7]);

/// Map one JointState onto the 7 ALOHA values of an arm, by joint name.
pub(super) fn map_joints(v: &Value, leader: bool) -> std::result::Result<Mapped, Invalid> {
    let names: &[String] = match v.get("name") {
        Some(Value::Strings(n)) => n,
        _ => return Err("no name[] field: not a sensor_msgs/JointState".into()),
    };
    let (pos, vel, eff) = (
        numbers(v, "position"),
        numbers(v, "velocity"),
        numbers(v, "effort"),
    );
    if pos.len() != names.len() {
        return Err(format!("{} names but {} positions", names.len(), pos.len()).into());
    }
    let idx = |j: &str| {
        names.iter().position(|n| n == j).ok_or_else(|| {
            format!(
                "joint {j:?} absent from JointState.name (it has: {})",
                names.join(", ")
            )
        })
    };
    let get = |a: &[f64], i: usize| a.get(i).copied().unwrap_or(0.0);
    let (mut p, mut q, mut e) = ([0.0; 7], [0.0; 7], [0.0; 7]);
    for (k, j) in INTERBOTIX_JOINT_NAMES[..6].iter().enumerate() {
        let i = idx(j)?;
        p[k] = pos[i];
        q[k] = get(vel, i);
        e[k] = get(eff, i);
    }
    if leader {
        let g = idx("gripper")?;
        p[6] = gripper::leader_joint_normalize(pos[g]);
        q[6] = get(vel, g);
        e[6] = get(eff, g);
    } else {
        let f = idx("left_finger")?;
        p[6] = gripper::follower_position_normalize(pos[f]);
        q[6] = gripper::follower_velocity_normalize(get(vel, f));
        e[6] = names
            .iter()
            .position(|n| n == "gripper")
            .map(|g| get(eff, g))
            .unwrap_or(get(eff, f));
    }
    Ok((p, q, e))
}

/// Parse `--topic ROLE=TOPIC`.
pub(crate) fn parse_topic(s: &str) -> Result<(String, String), Invalid> {
    let (role, topic) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?} is not ROLE=TOPIC"))?;
    if Role::parse(role).is_none() {
        return Err(format!(
            "unknown role {role:?} (follower_left, follower_right, leader_left, leader_right, camera.<name>)"
        ).into());
    }
    Ok((role.to_string(), topic.to_string()))
}
