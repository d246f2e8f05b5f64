//! `synth --format mcap`: the same synthetic episodes as ROS 2 MCAP recordings, the way an
//! Interbotix ALOHA rig records them with `ros2 bag record -s mcap`: follower and leader
//! `sensor_msgs/msg/JointState` at 100 Hz with jittered stamps and the Interbotix joint names
//! (raw gripper units), cameras at 30 Hz as `sensor_msgs/msg/Image` (rgb8) or
//! `CompressedImage` (jpeg), and a `momo` metadata record with task, mode and s.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

use super::motion::{ArmMotion, FPS};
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

type McapWriter = mcap::Writer<BufWriter<std::fs::File>>;

/// An episode's MCAP file being written: the writer, the file (for errors) and the message
/// sequence number shared by every channel.
struct EpisodeFile<'a> {
    w: McapWriter,
    path: &'a Path,
    seq: u32,
}

impl<'a> EpisodeFile<'a> {
    fn create(path: &'a Path) -> Result<Self> {
        let parent = path.parent().expect("episode paths have a parent");
        std::fs::create_dir_all(parent).at(parent)?;
        let file = std::fs::File::create(path).at(path)?;
        let w = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("momo-data synth ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(BufWriter::new(file))
            .map_err(|e| Self::error(path, e))?;
        Ok(EpisodeFile { w, path, seq: 0 })
    }

    fn error(path: &Path, e: mcap::McapError) -> Error {
        Error::input(path, "write", crate::error::Invalid::from_error(e))
    }

    fn err(&self) -> impl Fn(mcap::McapError) -> Error + '_ {
        |e| Self::error(self.path, e)
    }

    fn schema(&mut self, name: &str, def: &str) -> Result<u16> {
        let r = self.w.add_schema(name, "ros2msg", def.as_bytes());
        r.map_err(self.err())
    }

    fn channel(&mut self, schema: u16, topic: &str) -> Result<u16> {
        let r = self.w.add_channel(schema, topic, "cdr", &BTreeMap::new());
        r.map_err(self.err())
    }

    /// One message stamped `stamp` (published then, logged 0.3 ms later, as a recorder does).
    fn write(&mut self, ch: u16, stamp: u64, data: &[u8]) -> Result<()> {
        self.seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: self.seq,
            log_time: stamp + 300_000,
            publish_time: stamp,
        };
        let r = self.w.write_to_known_channel(&header, data);
        r.map_err(self.err())
    }

    /// The `momo` metadata record (task, mode, s), then the summary: the file is complete.
    fn finish(mut self, p: &Plan) -> Result<()> {
        let mut md = BTreeMap::new();
        md.insert("task".to_string(), p.task.clone());
        if let Some(m) = p.mode {
            md.insert("mode".to_string(), m.as_str().to_string());
        }
        md.insert("mode_scaler".to_string(), p.s.to_string());
        let record = mcap::records::Metadata {
            name: "momo".into(),
            metadata: md,
        };
        let r = self.w.write_metadata(&record);
        r.map_err(self.err())?;
        let r = self.w.finish();
        r.map(|_summary| ()).map_err(self.err())
    }
}

/// Write one episode as MCAP; returns its frame count at 50 Hz.
pub(super) fn write_episode(opts: &SynthOptions, p: &Plan, path: &Path) -> Result<usize> {
    let g = generate(opts, p);
    let mut rng = Rng::derive(opts.seed, &format!("mcap/{}", p.seed_label));
    let mut f = EpisodeFile::create(path)?;
    let base: u64 = 1_700_000_000_000_000_000 + (rng.uniform() * 1e9) as u64;
    let duration_ns = ((g.n - 1) as f64 / FPS * 1e9) as u64;
    write_joint_states(&mut f, &g.arms, base, duration_ns, &mut rng)?;
    if let Some(size) = opts.images() {
        write_cameras(&mut f, opts, p, &g, size, base, duration_ns, &mut rng)?;
    }
    f.finish(p)?;
    Ok(g.n)
}

/// Follower and leader joint states of every arm at 100 Hz, each stamp jittered by up to
/// ±1 ms (kept increasing).
fn write_joint_states(
    f: &mut EpisodeFile,
    arms: &[ArmMotion],
    base: u64,
    duration_ns: u64,
    rng: &mut Rng,
) -> Result<()> {
    let js = f.schema("sensor_msgs/msg/JointState", &msg::defs::joint_state())?;
    let sides: &[&str] = if arms.len() == 2 {
        &["left", "right"]
    } else {
        &["left"]
    };
    let mut channels = Vec::new();
    for side in sides {
        let follower = f.channel(js, &format!("/follower_{side}/joint_states"))?;
        let leader = f.channel(js, &format!("/leader_{side}/joint_states"))?;
        channels.push((follower, leader));
    }
    let steps = (duration_ns as f64 * 1e-9 * JOINT_HZ).floor() as u64;
    for k in 0..=steps {
        let nominal = (k as f64 * 1e9 / JOINT_HZ) as u64;
        let jitter = if k == 0 || k == steps {
            0
        } else {
            (rng.range(-1.0, 1.0) * 1e6) as i64
        };
        let t = (nominal as i64 + jitter) as u64;
        let x = t as f64 * 1e-9 * FPS;
        for (a, (fch, lch)) in arms.iter().zip(&channels) {
            let (pos, vel, eff) =
                follower_raw(at(&a.follower, x), at(&a.velocity, x), at(&a.effort, x));
            let mut enc = Encoder::new();
            joint_state(&mut enc, base + t, pos, vel, eff);
            f.write(*fch, base + t, &enc.buf)?;
            let mut enc = Encoder::new();
            let leader = leader_raw(at(&a.leader, x));
            joint_state(&mut enc, base + t, leader, [0.0; 9], [0.0; 9]);
            f.write(*lch, base + t, &enc.buf)?;
        }
    }
    Ok(())
}

/// Every camera at 30 Hz, each stamp jittered by up to ±2 ms, showing the frame nearest it.
#[allow(clippy::too_many_arguments)]
fn write_cameras(
    f: &mut EpisodeFile,
    opts: &SynthOptions,
    p: &Plan,
    g: &Generated,
    (h, wd): (usize, usize),
    base: u64,
    duration_ns: u64,
    rng: &mut Rng,
) -> Result<()> {
    let (name, def, suffix) = match opts.camera.compress {
        Compress::Jpeg => (
            "sensor_msgs/msg/CompressedImage",
            msg::defs::compressed_image(),
            "/compressed",
        ),
        Compress::None => ("sensor_msgs/msg/Image", msg::defs::image(), ""),
    };
    let schema = f.schema(name, &def)?;
    let cams = (duration_ns as f64 * 1e-9 * CAMERA_HZ).floor() as u64;
    for (ci, cam) in opts.camera.cameras.iter().enumerate() {
        let ch = f.channel(
            schema,
            &format!("/{cam}/camera/color/image_rect_raw{suffix}"),
        )?;
        let view = View::for_camera(cam, opts.dof == 14);
        let mut renderer = Renderer::new(view, h, wd, &p.task, opts.seed ^ ((ci as u64 + 1) << 32));
        let mut frame = Vec::with_capacity(h * wd * 3);
        for m in 0..=cams {
            let nominal = (m as f64 * 1e9 / CAMERA_HZ) as u64;
            let jitter = if m == 0 {
                0
            } else {
                (rng.range(-2.0, 2.0) * 1e6) as i64
            };
            let t = ((nominal as i64 + jitter) as u64).min(duration_ns);
            let fr = ((t as f64 * 1e-9 * FPS).round() as usize).min(g.n - 1);
            frame.clear();
            renderer.render(&g.states[fr], &mut frame);
            let msg = image_message(opts.camera.compress, base + t, cam, &frame, (h, wd));
            f.write(ch, base + t, &msg)?;
        }
    }
    Ok(())
}
