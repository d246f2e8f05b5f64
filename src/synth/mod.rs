//! The synthetic teleoperation generator behind `momo-data synth`: ALOHA-format episode files
//! (raw or JPEG-compressed images, 7 or 14 dof) with the motion-mode signature, plus
//! `annotations.csv`. Deterministic per seed; used by samples, tests, benchmarks and the demo.

mod mcap_writer;
pub mod motion;
pub mod render;

use std::path::{Path, PathBuf};

use hdf5_pure::{AttrValue, FileBuilder};
use rayon::prelude::*;
use serde::Serialize;

use crate::episode::{Mode, ModeScaler};
use crate::error::{Error, IoContext, Result};
use crate::fsutil::StagedDir;
use crate::imaging;
use crate::rng::Rng;
use motion::{ArmMotion, FPS, Scene};
use render::{FrameState, Renderer, View};

/// The paper's task × mode coverage: four tasks in both modes, highfive only in A, push only in B.
pub const DEFAULT_COVERAGE: [(&str, &[Mode]); 6] = [
    ("pick", &[Mode::A, Mode::B]),
    ("pour", &[Mode::A, Mode::B]),
    ("look", &[Mode::A, Mode::B]),
    ("avoid", &[Mode::A, Mode::B]),
    ("highfive", &[Mode::A]),
    ("push", &[Mode::B]),
];

/// The annotations file `synth` writes beside the recordings.
pub const ANNOTATIONS_FILE: &str = "annotations.csv";

/// Image compression of the written episodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Compress {
    /// JPEG frames zero-padded to a common length, with `/compress_len` (Interbotix default).
    Jpeg,
    /// Raw `(T, H, W, 3)` uint8 frames.
    None,
}

/// File format of the written recordings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RecordingFormat {
    /// ALOHA / ACT episode HDF5 (`episode_<i>.hdf5`).
    Aloha,
    /// ROS 2 MCAP (`episode_<i>.mcap`): joint states at 100 Hz, cameras at 30 Hz.
    Mcap,
}

/// Everything `synth` needs: the `momo-data synth` options themselves (the doc comments are
/// the `--help` text). [`SynthOptions::new`] gives the command line's defaults.
#[derive(Debug, Clone, clap::Args)]
pub struct SynthOptions {
    /// Output directory (must not exist unless --force).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Comma-separated tasks (default: pick,pour,look,avoid,highfive,push).
    #[arg(long, value_delimiter = ',')]
    pub tasks: Option<Vec<String>>,
    /// Episodes per task–mode cell.
    #[arg(long, default_value_t = 5)]
    pub episodes: usize,
    /// Joint vector width: 7 (one arm) or 14 (two arms, ALOHA layout).
    #[arg(long, default_value_t = 7)]
    pub dof: usize,
    #[command(flatten)]
    pub camera: CameraArgs,
    /// Recording format: ALOHA episode HDF5, or ROS 2 MCAP (JointState at 100 Hz with jittered
    /// stamps, cameras at 30 Hz as Image or CompressedImage, a `momo` metadata record).
    #[arg(long, value_enum, default_value_t = RecordingFormat::Aloha)]
    pub format: RecordingFormat,
    /// Write every task at each of these motion-mode scalers s in [0, 1] (rollout-style sets,
    /// e.g. 0.1,0.5,0.9) instead of the paper's task × mode coverage.
    #[arg(long, value_name = "S", value_delimiter = ',', value_parser = ModeScaler::parse)]
    pub mode_scaler: Vec<ModeScaler>,
    /// Fixed episode duration in seconds (default: 20 s in Mode A down to 16 s in Mode B).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Random seed; the same seed gives byte-identical files.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Replace an existing output directory.
    #[arg(long)]
    pub force: bool,
}

impl SynthOptions {
    /// The command line's defaults, writing to `out`.
    pub fn new(out: impl Into<PathBuf>) -> SynthOptions {
        SynthOptions {
            out: out.into(),
            tasks: None,
            episodes: 5,
            dof: 7,
            camera: CameraArgs::default(),
            format: RecordingFormat::Aloha,
            mode_scaler: vec![],
            duration: None,
            seed: 0,
            force: false,
        }
    }

    /// The frame size, or `None` for no images.
    pub fn images(&self) -> Option<(usize, usize)> {
        self.camera.images()
    }
}

/// The camera flags of `synth` and `rollout` (which renders synth's world): the cameras, their
/// frame size, and how the frames are stored.
#[derive(Debug, Clone, clap::Args)]
pub struct CameraArgs {
    /// Comma-separated camera names.
    #[arg(long, value_delimiter = ',', default_value = "cam_high,cam_left_wrist")]
    pub cameras: Vec<String>,
    /// Image size HxW.
    #[arg(long, value_name = "HxW", default_value = "480x640", value_parser = imaging::parse_size)]
    pub image_size: (usize, usize),
    /// No cameras at all (no images written; a policy sees joints only).
    #[arg(long, conflicts_with = "image_size")]
    pub no_images: bool,
    /// Image storage: JPEG-compressed (Interbotix default) or raw frames.
    #[arg(long, value_enum, default_value_t = Compress::Jpeg)]
    pub compress: Compress,
}

impl Default for CameraArgs {
    /// The command line's defaults: two cameras at 480x640, JPEG.
    fn default() -> Self {
        CameraArgs {
            cameras: vec!["cam_high".into(), "cam_left_wrist".into()],
            image_size: (480, 640),
            no_images: false,
            compress: Compress::Jpeg,
        }
    }
}

impl CameraArgs {
    /// The frame size, or `None` for no images.
    pub fn images(&self) -> Option<(usize, usize)> {
        (!self.no_images).then_some(self.image_size)
    }
}

/// One written episode, for the summary.
#[derive(Debug, Clone, Serialize)]
pub struct SynthEpisode {
    pub episode: String,
    pub task: String,
    pub mode: Option<Mode>,
    pub mode_scaler: f64,
    pub frames: usize,
}

/// What `synth` wrote.
#[derive(Debug, Clone, Serialize)]
pub struct SynthSummary {
    pub out: PathBuf,
    pub episodes: Vec<SynthEpisode>,
    pub annotations: PathBuf,
    pub dof: usize,
    pub cameras: Vec<String>,
    pub compress: Compress,
}

/// One planned episode.
struct Plan {
    rel: String,
    task: String,
    mode: Option<Mode>,
    s: f64,
    /// The episode's index in its cell: episode i of a task has one scene in every mode.
    index: usize,
    seed_label: String,
}

/// The longest synthetic episode (one hour at 50 Hz is 180 000 frames).
pub const MAX_DURATION_S: f64 = 3600.0;

fn plan(opts: &SynthOptions) -> Result<Vec<Plan>> {
    let known: Vec<&str> = DEFAULT_COVERAGE.iter().map(|(t, _)| *t).collect();
    let tasks: Vec<String> = match &opts.tasks {
        Some(t) => t.clone(),
        None => known.iter().map(|s| s.to_string()).collect(),
    };
    for t in &tasks {
        // A task names a directory of the output.
        if let Err(why) = crate::episode::check_name(t) {
            return Err(Error::Usage(format!("--tasks: task name {why}")));
        }
        if t.contains(',') {
            return Err(Error::Usage(format!("--tasks: {t:?} is not a task name")));
        }
    }
    if let Some(d) = opts.duration
        && !(d > 0.0 && d <= MAX_DURATION_S)
    {
        return Err(Error::Usage(format!(
            "--duration must be a number of seconds in (0, {MAX_DURATION_S}], not {d}"
        )));
    }
    let mut plans = Vec::new();
    for task in &tasks {
        let cells: Vec<(Option<Mode>, f64, String)> = match opts.mode_scaler.is_empty() {
            false => opts
                .mode_scaler
                .iter()
                .map(|s| {
                    let s = s.get();
                    (Mode::from_scaler(s), s, format!("s_{s:.2}"))
                })
                .collect(),
            true => {
                let modes: &[Mode] = DEFAULT_COVERAGE
                    .iter()
                    .find(|(t, _)| t == task)
                    .map(|(_, m)| *m)
                    .unwrap_or(&[Mode::A, Mode::B]);
                modes
                    .iter()
                    .map(|m| (Some(*m), m.default_scaler(), m.dir_name().to_string()))
                    .collect()
            }
        };
        for (mode, s, dir) in cells {
            for i in 0..opts.episodes {
                plans.push(Plan {
                    rel: format!(
                        "{task}/{dir}/episode_{i}.{}",
                        match opts.format {
                            RecordingFormat::Aloha => "hdf5",
                            RecordingFormat::Mcap => "mcap",
                        }
                    ),
                    task: task.clone(),
                    mode,
                    s,
                    index: i,
                    seed_label: seed_label(task, &dir, i),
                });
            }
        }
    }
    Ok(plans)
}

/// Run `synth`.
pub fn run(opts: &SynthOptions) -> Result<SynthSummary> {
    if opts.dof != 7 && opts.dof != 14 {
        return Err(Error::Usage(format!(
            "--dof must be 7 or 14, not {}",
            opts.dof
        )));
    }
    if opts.episodes == 0 {
        return Err(Error::Usage("--episodes must be at least 1".into()));
    }
    let plans = plan(opts)?;
    let staged = StagedDir::begin(&opts.out, opts.force)?;
    let root = staged.path().to_path_buf();
    let progress = crate::progress::bar(plans.len() as u64, "synth");
    let written: Vec<SynthEpisode> = plans
        .par_iter()
        .map(|p| {
            crate::interrupt::check()?;
            let path = root.join(&p.rel);
            let frames = match opts.format {
                RecordingFormat::Aloha => write_episode(opts, p, &path)?,
                RecordingFormat::Mcap => mcap_writer::write_episode(opts, p, &path)?,
            };
            progress.inc(1);
            Ok(SynthEpisode {
                episode: p.rel.clone(),
                task: p.task.clone(),
                mode: p.mode,
                mode_scaler: p.s,
                frames,
            })
        })
        .collect::<Result<_>>()?;
    progress.finish_and_clear();

    let mut csv = String::from("episode,task,mode,mode_scaler\n");
    for e in &written {
        let mode = e.mode.map(|m| m.as_str()).unwrap_or("");
        csv.push_str(&format!(
            "{},{},{},{}\n",
            e.episode, e.task, mode, e.mode_scaler
        ));
    }
    let ann = root.join(ANNOTATIONS_FILE);
    std::fs::write(&ann, csv).at(&ann)?;
    let out = staged.commit()?;
    Ok(SynthSummary {
        annotations: out.join(ANNOTATIONS_FILE),
        out,
        episodes: written,
        dof: opts.dof,
        cameras: if opts.images().is_some() {
            opts.camera.cameras.clone()
        } else {
            vec![]
        },
        compress: opts.camera.compress,
    })
}

/// One generated episode: the arm motions (first arm active, a resting second arm for
/// 14 dof) and the scene state of every frame for the renderer.
struct Generated {
    pub arms: Vec<ArmMotion>,
    pub n: usize,
    pub states: Vec<FrameState>,
}

/// A-ness of a motion-mode scaler: 1 = Mode A at s = 0.9, 0 = Mode B at s = 0.1.
pub fn alpha_of(s: f64) -> f64 {
    ((s - 0.1) / 0.8).clamp(0.0, 1.0)
}

/// The scene of an episode, the first draws of its generator.
pub fn draw_scene(rng: &mut Rng) -> Scene {
    Scene {
        object_yaw: rng.range(-0.15, 0.15),
        reach: rng.range(-0.08, 0.08),
    }
}

/// Where a scene's object rests on the table before anything moves it: for a task that grasps,
/// under the gripper's tip at its grasp waypoint (at the pitch halfway between the modes, so
/// the place does not depend on the mode), else synth's resting place in front of the arm.
pub fn object_start(task: &str, scene: Scene) -> [f64; 3] {
    match motion::grasp_pose(task, scene, 0.5) {
        Some(p) => {
            let tip = render::ee_pose(&p).pos;
            [tip[0], tip[1], tip[2].max(0.02)]
        }
        None => {
            let r = 0.40 + 0.5 * scene.reach;
            [r * scene.object_yaw.cos(), r * scene.object_yaw.sin(), 0.02]
        }
    }
}

/// The seed label of episode `i` of a task–mode cell (`dir` as in the output layout): it
/// seeds the episode's motion (timing jitter, hand drift, sensor noise).
pub fn seed_label(task: &str, dir: &str, i: usize) -> String {
    format!("{task}/{dir}/{i}")
}

/// The scene of episode `i` of a task, drawn from its own generator: the same in every mode
/// and at every s (so neither the scene nor the start pose tells the mode; the rollout's
/// episode i of a task meets it at every s too).
pub fn scene_of(seed: u64, task: &str, i: usize) -> Scene {
    draw_scene(&mut Rng::derive(seed, &format!("scene/{task}/{i}")))
}

/// The demonstrator's motion for one episode — episode `i` of `task` at s, its generator
/// seeded by `label` — and its scene, exactly as `synth` draws them (also the rollout
/// simulation's expert). `duration` retimes it to that many seconds.
pub fn demonstration(
    seed: u64,
    label: &str,
    task: &str,
    i: usize,
    s: f64,
    duration: Option<f64>,
) -> (Scene, ArmMotion, Rng) {
    let scene = scene_of(seed, task, i);
    let mut rng = Rng::derive(seed, label);
    let mut arm = motion::generate(task, alpha_of(s), scene, &mut rng);
    if let Some(d) = duration {
        arm = retime(&arm, (d * FPS).round().max(2.0) as usize);
    }
    (scene, arm, rng)
}

fn generate(opts: &SynthOptions, p: &Plan) -> Generated {
    let (scene, arm, mut rng) = demonstration(
        opts.seed,
        &p.seed_label,
        &p.task,
        p.index,
        p.s,
        opts.duration,
    );
    let n = arm.leader.len();
    let arms: Vec<ArmMotion> = if opts.dof == 14 {
        vec![arm, motion::resting(n, &mut rng)]
    } else {
        vec![arm]
    };
    // Object position: on the table until grasped, then carried, then set down on the table
    // where released (as the simulation's world moves it).
    let mut object = object_start(&p.task, scene);
    let mut was_held = false;
    let states: Vec<FrameState> = (0..n)
        .map(|f| {
            let ee = render::ee_pose(&arms[0].pose[f]);
            let held = arms[0].held[f];
            if held {
                object = carried(ee.pos);
            } else if was_held {
                object[2] = 0.02;
            }
            was_held = held;
            FrameState { ee, object, held }
        })
        .collect();
    Generated { arms, n, states }
}

/// Where a held object is: just below the gripper, never under the table.
pub fn carried(ee: [f64; 3]) -> [f64; 3] {
    [ee[0], ee[1], (ee[2] - 0.04).max(0.02)]
}

/// Generate one episode and write it in the ALOHA layout; returns its frame count.
fn write_episode(opts: &SynthOptions, p: &Plan, path: &Path) -> Result<usize> {
    let Generated { arms, n, states } = generate(opts, p);
    let layout = AlohaLayout {
        dof: opts.dof,
        cameras: &opts.camera.cameras,
        images: opts.images(),
        compress: opts.camera.compress,
        seed: opts.seed,
        encoded: None,
    };
    write_aloha(&layout, &p.task, &arms, &states, path)?;
    Ok(n)
}

/// How an ALOHA episode file is laid out: joint width, cameras and their storage.
pub struct AlohaLayout<'a> {
    pub dof: usize,
    pub cameras: &'a [String],
    /// Frame size, or `None` for no images.
    pub images: Option<(usize, usize)>,
    pub compress: Compress,
    /// Seeds the renderers' sensor noise.
    pub seed: u64,
    /// Each camera's JPEGs (in the order of `cameras`, one per state), when the caller has
    /// rendered and encoded them already with these seeds (a rollout, as each frame happens):
    /// stored as they are. `None` renders them from the states.
    pub encoded: Option<&'a [Vec<Vec<u8>>]>,
}

/// Write one episode in the exact ALOHA layout: `arms` (one, or two for 14 dof) give
/// `/action` (leader), `/observations/{qpos,qvel,effort}` (follower); the cameras are
/// rendered from `states`, one per frame (or taken as `layout.encoded` gives them).
pub fn write_aloha(
    layout: &AlohaLayout,
    task: &str,
    arms: &[ArmMotion],
    states: &[FrameState],
    path: &Path,
) -> Result<()> {
    let n = states.len();
    let j = layout.dof;
    let pack = |get: &dyn Fn(&ArmMotion, usize) -> [f64; 7]| -> Vec<f32> {
        let mut v = Vec::with_capacity(n * j);
        for f in 0..n {
            for a in arms {
                v.extend(get(a, f).iter().map(|x| *x as f32));
            }
        }
        v
    };
    let qpos = pack(&|a, f| a.follower[f]);
    let qvel = pack(&|a, f| a.velocity[f]);
    let effort = pack(&|a, f| a.effort[f]);
    let action = pack(&|a, f| a.leader[f]);

    let mut fb = FileBuilder::new();
    fb.set_attr("sim", AttrValue::I8(0));
    fb.set_attr(
        "compress",
        AttrValue::I8((layout.compress == Compress::Jpeg) as i8),
    );
    let mut obs = fb.create_group("observations");
    let shape = [n as u64, j as u64];
    obs.create_dataset("qpos")
        .with_f32_data(&qpos)
        .with_shape(&shape);
    obs.create_dataset("qvel")
        .with_f32_data(&qvel)
        .with_shape(&shape);
    obs.create_dataset("effort")
        .with_f32_data(&effort)
        .with_shape(&shape);

    let mut compress_len: Vec<f32> = Vec::new();
    if let Some(size) = layout.images {
        let mut images = obs.create_group("images");
        compress_len = write_cameras(&mut images, layout, task, states, size);
        obs.add_group(images.finish());
    }
    fb.add_group(obs.finish());
    fb.create_dataset("action")
        .with_f32_data(&action)
        .with_shape(&shape);
    if !compress_len.is_empty() {
        fb.create_dataset("compress_len")
            .with_f32_data(&compress_len)
            .with_shape(&[layout.cameras.len() as u64, n as u64]);
    }
    let parent = path.parent().expect("episode paths have a parent");
    std::fs::create_dir_all(parent).at(parent)?;
    fb.write(path)
        .map_err(|e| Error::input(path, "write", crate::error::Invalid::from_error(e)))?;
    Ok(())
}

/// Every camera of `layout` rendered from `states` (or its `encoded` JPEGs) into the `images`
/// group: raw frames, or JPEGs zero-padded to the longest as ALOHA stores them; returns
/// `compress_len` (each camera's JPEG lengths, camera-major; empty when raw).
fn write_cameras(
    images: &mut hdf5_pure::GroupBuilder,
    layout: &AlohaLayout,
    task: &str,
    states: &[FrameState],
    (h, w): (usize, usize),
) -> Vec<f32> {
    let n = states.len();
    let mut compress_len = Vec::new();
    let given = layout.encoded.filter(|_| layout.compress == Compress::Jpeg);
    let mut rendered: Vec<Vec<Vec<u8>>> = Vec::new();
    // every camera is rendered here unless the caller encoded them
    let to_render = if given.is_some() {
        &[][..]
    } else {
        layout.cameras
    };
    for (ci, cam) in to_render.iter().enumerate() {
        let view = View::for_camera(cam, layout.dof == 14);
        let mut renderer = Renderer::new(view, h, w, task, layout.seed ^ ((ci as u64 + 1) << 32));
        match layout.compress {
            Compress::None => {
                let mut frames = Vec::with_capacity(n * h * w * 3);
                for s in states {
                    renderer.render(s, &mut frames);
                }
                images
                    .create_dataset(cam)
                    .with_u8_data(&frames)
                    .with_shape(&[n as u64, h as u64, w as u64, 3])
                    .with_chunks(&[1, h as u64, w as u64, 3]);
            }
            Compress::Jpeg => {
                let mut frame = Vec::with_capacity(h * w * 3);
                let mut encoded = Vec::with_capacity(n);
                for s in states {
                    frame.clear();
                    renderer.render(s, &mut frame);
                    encoded.push(imaging::encode_jpeg(
                        &frame,
                        h,
                        w,
                        imaging::ALOHA_JPEG_QUALITY,
                    ));
                }
                rendered.push(encoded);
            }
        }
    }
    if layout.compress == Compress::Jpeg {
        let jpegs = given.unwrap_or(&rendered);
        let padded = jpegs.iter().flatten().map(Vec::len).max().unwrap_or(0);
        for (cam, encoded) in layout.cameras.iter().zip(jpegs) {
            let mut buf = vec![0u8; n * padded];
            for (f, e) in encoded.iter().enumerate() {
                buf[f * padded..f * padded + e.len()].copy_from_slice(e);
                compress_len.push(e.len() as f32);
            }
            images
                .create_dataset(cam)
                .with_u8_data(&buf)
                .with_shape(&[n as u64, padded as u64])
                .with_chunks(&[1, padded as u64]);
        }
    }
    compress_len
}

/// Resample a motion to exactly `n` frames (linear in time), for fixed-length sets.
pub fn retime(m: &ArmMotion, n: usize) -> ArmMotion {
    let src = m.leader.len();
    let at = |v: &Vec<[f64; 7]>, f: usize| -> [f64; 7] {
        let x = f as f64 * (src - 1) as f64 / (n - 1) as f64;
        let i = (x.floor() as usize).min(src - 2);
        let t = x - i as f64;
        let mut o = [0.0; 7];
        for j in 0..7 {
            o[j] = v[i][j] * (1.0 - t) + v[i + 1][j] * t;
        }
        o
    };
    let ratio = (src - 1) as f64 / (n - 1) as f64;
    ArmMotion {
        leader: (0..n).map(|f| at(&m.leader, f)).collect(),
        follower: (0..n).map(|f| at(&m.follower, f)).collect(),
        pose: (0..n).map(|f| at(&m.pose, f)).collect(),
        velocity: (0..n)
            .map(|f| at(&m.velocity, f).map(|v| v * ratio))
            .collect(),
        effort: (0..n).map(|f| at(&m.effort, f)).collect(),
        held: (0..n)
            .map(|f| m.held[((f as f64 * ratio).round() as usize).min(src - 1)])
            .collect(),
    }
}
