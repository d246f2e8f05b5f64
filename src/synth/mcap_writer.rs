//! `synth --format mcap`: the same synthetic episodes as ROS 2 MCAP recordings, the way an
//! Interbotix ALOHA rig records them with `ros2 bag record -s mcap`: follower and leader
//! `sensor_msgs/msg/JointState` at 100 Hz with jittered stamps and the Interbotix joint names
//! (raw gripper units), cameras at 30 Hz as `sensor_msgs/msg/Image` (rgb8) or
//! `CompressedImage` (jpeg), and a `momo` metadata record with task, mode and s.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

use super::motion::FPS;
use super::render::{Renderer, View};
use super::{Compress, Generated, Plan, SynthOptions, generate};
use crate::error::{Error, IoContext, Result};
use crate::imaging;
use crate::rng::Rng;
use crate::sources::mcap::cdr::Encoder;
use crate::sources::mcap::{INTERBOTIX_JOINT_NAMES, gripper, msg};

/// Joint-state rate (Hz) and camera rate (Hz) of the written recordings.
pub const JOINT_HZ: f64 = 100.0;
pub const CAMERA_HZ: f64 = 30.0;

/// Linear interpolation of per-frame vectors at fractional frame `x`.
fn at(v: &[[f64; 7]], x: f64) -> [f64; 7] {
    let x = x.clamp(0.0, (v.len() - 1) as f64);
    let i = (x.floor() as usize).min(v.len().saturating_sub(2));
    let w = x - i as f64;
    let j = (i + 1).min(v.len() - 1);
    std::array::from_fn(|c| v[i][c] + (v[j][c] - v[i][c]) * w)
}

fn joint_state(e: &mut Encoder, stamp: u64, pos: [f64; 9], vel: [f64; 9], eff: [f64; 9]) {
    e.header(stamp, "");
    e.strings(&INTERBOTIX_JOINT_NAMES);
    e.f64s(&pos);
    e.f64s(&vel);
    e.f64s(&eff);
}

/// Raw Interbotix values of a follower sample from the normalized ALOHA vector.
fn follower_raw(q: [f64; 7], v: [f64; 7], f: [f64; 7]) -> ([f64; 9], [f64; 9], [f64; 9]) {
    use gripper::*;
    let finger =
        q[6] * (FOLLOWER_POSITION_OPEN - FOLLOWER_POSITION_CLOSE) + FOLLOWER_POSITION_CLOSE;
    let joint = q[6] * (FOLLOWER_JOINT_OPEN - FOLLOWER_JOINT_CLOSE) + FOLLOWER_JOINT_CLOSE;
    let finger_v = v[6] * (FOLLOWER_POSITION_OPEN - FOLLOWER_POSITION_CLOSE);
    (
        [q[0], q[1], q[2], q[3], q[4], q[5], joint, finger, -finger],
        [v[0], v[1], v[2], v[3], v[4], v[5], 0.0, finger_v, -finger_v],
        [f[0], f[1], f[2], f[3], f[4], f[5], f[6], 0.0, 0.0],
    )
}

fn leader_raw(q: [f64; 7]) -> [f64; 9] {
    use gripper::*;
    let joint = q[6] * (LEADER_JOINT_OPEN - LEADER_JOINT_CLOSE) + LEADER_JOINT_CLOSE;
    [q[0], q[1], q[2], q[3], q[4], q[5], joint, 0.0, 0.0]
}

/// One camera frame as a CDR `CompressedImage` (JPEG) or raw `Image` (rgb8) message.
fn image_message(
    compress: Compress,
    stamp: u64,
    cam: &str,
    frame: &[u8],
    (h, wd): (usize, usize),
) -> Vec<u8> {
    let mut e = Encoder::new();
    e.header(stamp, cam);
    match compress {
        Compress::Jpeg => {
            e.string("jpeg");
            e.bytes(&imaging::encode_jpeg_rgb(
                frame,
                h,
                wd,
                imaging::ALOHA_JPEG_QUALITY,
            ));
        }
        Compress::None => {
            e.u32(h as u32);
            e.u32(wd as u32);
            e.string("rgb8");
            e.u8(0);
            e.u32((wd * 3) as u32);
            e.bytes(frame);
        }
    }
    e.buf
}

/// Write one episode as MCAP; returns its frame count at 50 Hz.
pub(super) fn write_episode(opts: &SynthOptions, p: &Plan, path: &Path) -> Result<usize> {
    let Generated { arms, n, states } = generate(opts, p);
    let mut rng = Rng::derive(opts.seed, &format!("mcap/{}", p.seed_label));
    let parent = path.parent().expect("episode paths have a parent");
    std::fs::create_dir_all(parent).at(parent)?;
    let file = std::fs::File::create(path).at(path)?;
    let err =
        |e: mcap::McapError| Error::input(path, "write", crate::error::Invalid::from_error(e));
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!("momo-data synth ", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        .create(BufWriter::new(file))
        .map_err(err)?;
    let js = w
        .add_schema(
            "sensor_msgs/msg/JointState",
            "ros2msg",
            msg::defs::joint_state().as_bytes(),
        )
        .map_err(err)?;
    let none = BTreeMap::new();
    let sides: Vec<&str> = if arms.len() == 2 {
        vec!["left", "right"]
    } else {
        vec!["left"]
    };
    let mut joint_channels = Vec::new();
    for side in &sides {
        let f = w
            .add_channel(js, &format!("/follower_{side}/joint_states"), "cdr", &none)
            .map_err(err)?;
        let l = w
            .add_channel(js, &format!("/leader_{side}/joint_states"), "cdr", &none)
            .map_err(err)?;
        joint_channels.push((f, l));
    }
    let base: u64 = 1_700_000_000_000_000_000 + (rng.uniform() * 1e9) as u64;
    let duration_ns = ((n - 1) as f64 / FPS * 1e9) as u64;
    let mut seq = 0u32;
    let mut write = |w: &mut mcap::Writer<_>, ch: u16, stamp: u64, data: &[u8]| {
        seq += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq,
                log_time: stamp + 300_000,
                publish_time: stamp,
            },
            data,
        )
    };
    // joint states at 100 Hz, each stamp jittered by up to ±1 ms (kept increasing)
    let steps = (duration_ns as f64 * 1e-9 * JOINT_HZ).floor() as u64;
    let mut enc;
    for k in 0..=steps {
        let nominal = (k as f64 * 1e9 / JOINT_HZ) as u64;
        let jitter = if k == 0 || k == steps {
            0
        } else {
            (rng.range(-1.0, 1.0) * 1e6) as i64
        };
        let t = (nominal as i64 + jitter) as u64;
        let x = t as f64 * 1e-9 * FPS;
        for (a, (fch, lch)) in arms.iter().zip(&joint_channels) {
            let (pos, vel, eff) =
                follower_raw(at(&a.follower, x), at(&a.velocity, x), at(&a.effort, x));
            enc = Encoder::new();
            joint_state(&mut enc, base + t, pos, vel, eff);
            write(&mut w, *fch, base + t, &enc.buf).map_err(err)?;
            enc = Encoder::new();
            joint_state(
                &mut enc,
                base + t,
                leader_raw(at(&a.leader, x)),
                [0.0; 9],
                [0.0; 9],
            );
            write(&mut w, *lch, base + t, &enc.buf).map_err(err)?;
        }
    }
    if let Some((h, wd)) = opts.images() {
        let (name, def, suffix) = match opts.camera.compress {
            Compress::Jpeg => (
                "sensor_msgs/msg/CompressedImage",
                msg::defs::compressed_image(),
                "/compressed",
            ),
            Compress::None => ("sensor_msgs/msg/Image", msg::defs::image(), ""),
        };
        let schema = w.add_schema(name, "ros2msg", def.as_bytes()).map_err(err)?;
        let cams = (duration_ns as f64 * 1e-9 * CAMERA_HZ).floor() as u64;
        for (ci, cam) in opts.camera.cameras.iter().enumerate() {
            let ch = w
                .add_channel(
                    schema,
                    &format!("/{cam}/camera/color/image_rect_raw{suffix}"),
                    "cdr",
                    &none,
                )
                .map_err(err)?;
            let view = View::for_camera(cam, opts.dof == 14);
            let mut renderer =
                Renderer::new(view, h, wd, &p.task, opts.seed ^ ((ci as u64 + 1) << 32));
            let mut frame = Vec::with_capacity(h * wd * 3);
            for m in 0..=cams {
                let nominal = (m as f64 * 1e9 / CAMERA_HZ) as u64;
                let jitter = if m == 0 {
                    0
                } else {
                    (rng.range(-2.0, 2.0) * 1e6) as i64
                };
                let t = ((nominal as i64 + jitter) as u64).min(duration_ns);
                let f = ((t as f64 * 1e-9 * FPS).round() as usize).min(n - 1);
                frame.clear();
                renderer.render(&states[f], &mut frame);
                let msg = image_message(opts.camera.compress, base + t, cam, &frame, (h, wd));
                write(&mut w, ch, base + t, &msg).map_err(err)?;
            }
        }
    }
    let mut md = BTreeMap::new();
    md.insert("task".to_string(), p.task.clone());
    if let Some(m) = p.mode {
        md.insert("mode".to_string(), m.as_str().to_string());
    }
    md.insert("mode_scaler".to_string(), p.s.to_string());
    w.write_metadata(&mcap::records::Metadata {
        name: "momo".into(),
        metadata: md,
    })
    .map_err(err)?;
    w.finish().map_err(err)?;
    Ok(n)
}
