//! `momo-data rollout`: closed-loop rollouts in a kinematic simulation of synth's world. Each
//! episode draws synth's scene for its task, s and index; a policy — the built-in expert
//! (synth's demonstrator) or an external program speaking policy protocol v1 — is queried
//! every `--query-every` frames; ACT's temporal ensembling turns the overlapping chunks into
//! one command per frame; the follower tracks it (`world.rs`). The output is what rollouts of
//! a real robot would give: ALOHA episode files and `annotations.csv` in synth's layout (so
//! `ingest` and `report` need nothing new), plus `rollouts.parquet` (completion, clamps,
//! predicted codes). Committed with the one commit protocol.

pub mod ensemble;
pub mod external;
pub mod policy;
pub mod rollouts;
pub mod world;

use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use crate::episode::Mode;
use crate::error::{Error, Invalid, IoContext, Result};
use crate::fsutil::StagedDir;
use crate::imaging;
use crate::rng::Rng;
use crate::synth::motion::{self, ArmMotion, FPS};
use crate::synth::render::{FrameState, Renderer, View};
use crate::synth::{self, Compress};
use ensemble::{ACT_M, Ensembler};
use policy::{Chunk, Expert, Observation, Policy, ResetInfo};
use rollouts::RolloutRow;
use world::World;

/// The default horizon (s): longer than synth's slowest demonstration (Mode A, 20.4 s).
pub const HORIZON_S: f64 = 21.0;

/// Which policy drives the rollouts.
#[derive(Debug, Clone)]
pub enum PolicyChoice {
    /// synth's demonstrator for the episode's scene, task and s.
    Expert,
    /// An external program described by a policy spec file.
    External(PathBuf),
}

/// The bundled policies: a name that stands for a spec shipped with momo-data.
pub const BUNDLED: [(&str, &str); 2] = [
    ("momo", "momo/policy.toml"),
    ("lerobot", "lerobot/policy.toml"),
];

impl PolicyChoice {
    /// `expert`, a bundled policy's name (`momo`), or a policy spec file (*.toml).
    pub fn parse(s: &str) -> Result<PolicyChoice> {
        if s == "expert" {
            return Ok(PolicyChoice::Expert);
        }
        if let Some((_, rel)) = BUNDLED.iter().find(|(n, _)| *n == s) {
            return Ok(PolicyChoice::External(crate::trainer::spec::bundled(
                "policy", s, rel,
            )?));
        }
        let p = PathBuf::from(s);
        if p.extension().is_some_and(|e| e == "toml") {
            return Ok(PolicyChoice::External(p));
        }
        Err(Error::Usage(format!(
            "{s:?}: expected the built-in `expert`, a bundled policy (`momo`, `lerobot`) or a policy spec file (*.toml)"
        )))
    }
}

/// Everything `rollout` needs: the `momo-data rollout` options (the doc comments are the
/// `--help` text).
#[derive(Debug, Clone, clap::Args)]
pub struct RolloutOptions {
    /// `expert` (built in: synth's demonstrator), `momo` (the MoMo model; needs --model RUN),
    /// `lerobot` (any policy lerobot-train saved; needs --model PRETRAINED_DIR) or a policy
    /// spec file (*.toml) speaking policy protocol v1.
    #[arg(long, value_name = "expert|momo|lerobot|SPEC.toml", default_value = "expert", value_parser = PolicyChoice::parse)]
    pub policy: PolicyChoice,
    /// The training run a learned policy loads, or for `lerobot` the pretrained directory
    /// (sent to it in `reset` as `model`, absolute).
    #[arg(long, value_name = "RUN")]
    pub model: Option<PathBuf>,
    /// Override a policy parameter, KEY=VALUE (TOML value; sent in `reset` as `params`).
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = crate::trainer::parse_set)]
    pub set: Vec<(String, String)>,
    /// Comma-separated tasks (default: pick,pour,look,avoid,highfive,push).
    #[arg(long, value_delimiter = ',')]
    pub tasks: Option<Vec<String>>,
    /// Comma-separated motion-mode scalers s in [0, 1] to roll out at.
    #[arg(
        long,
        value_name = "S",
        value_delimiter = ',',
        default_value = "0.1,0.5,0.9"
    )]
    pub mode_scaler: Vec<f64>,
    /// Episodes per (task, s) cell.
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
    /// Output directory (must not exist unless --force).
    #[arg(long, value_name = "ROLLOUTS")]
    pub out: PathBuf,
    /// Random seed (scenes, noise); the same seed gives byte-identical files.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Episode horizon in seconds, the same at every s; an episode ends at success or here
    /// (default: 21 s, longer than the slowest demonstration). When given, the expert's
    /// demonstrations are also retimed to it.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Comma-separated camera names, rendered for the policy and the recording.
    #[arg(long, value_delimiter = ',', default_value = "cam_high,cam_left_wrist")]
    pub cameras: Vec<String>,
    /// Image size HxW.
    #[arg(long, value_name = "HxW", default_value = "480x640", value_parser = imaging::parse_size)]
    pub image_size: (usize, usize),
    /// No cameras at all (the policy sees joints only).
    #[arg(long, conflicts_with = "image_size")]
    pub no_images: bool,
    /// Image storage of the recordings: JPEG-compressed or raw frames.
    #[arg(long, value_enum, default_value_t = Compress::Jpeg)]
    pub compress: Compress,
    /// Query the policy every N frames (1 = every frame, as the paper).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub query_every: usize,
    /// Average at most the M newest chunks covering a frame (0 = all, ACT's choice).
    #[arg(long, value_name = "M", default_value_t = 0)]
    pub ensemble: usize,
    /// Keep each episode's mean policy latency in rollouts.parquet (wall time: the file then
    /// differs between runs).
    #[arg(long)]
    pub record_latency: bool,
    /// Replace an existing output directory.
    #[arg(long)]
    pub force: bool,
}

/// What `rollout` wrote.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutSummary {
    pub out: PathBuf,
    pub policy: String,
    pub episodes: Vec<RolloutRow>,
    pub annotations: PathBuf,
    /// Mean completion per (task, s) cell.
    pub cells: Vec<Cell>,
    /// Mean policy latency over all queries (ms).
    pub policy_latency_ms: f64,
}

/// One (task, s) cell of the summary.
#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    pub task: String,
    pub mode_scaler: f64,
    pub episodes: usize,
    pub completion: f64,
    pub success_rate: f64,
    pub clamps: u64,
}

/// One planned rollout episode.
struct Planned {
    rel: String,
    index: usize,
    /// The episode's index in its (task, s) cell: episode i of a task has one scene and one
    /// start pose at every s.
    in_cell: usize,
    task: String,
    task_index: usize,
    s: f64,
    label: String,
}

fn plan(o: &RolloutOptions) -> Result<Vec<Planned>> {
    let tasks: Vec<String> = match &o.tasks {
        Some(t) => t.clone(),
        None => synth::DEFAULT_COVERAGE
            .iter()
            .map(|(t, _)| t.to_string())
            .collect(),
    };
    for t in &tasks {
        crate::episode::check_name(t)
            .map_err(|why| Error::Usage(format!("--tasks: task name {why}")))?;
    }
    if let Some(s) = o.mode_scaler.iter().find(|s| !(0.0..=1.0).contains(*s)) {
        return Err(Error::Usage(format!(
            "--mode-scaler must be in [0, 1], not {s}"
        )));
    }
    if o.episodes == 0 || o.query_every == 0 {
        return Err(Error::Usage(
            "--episodes and --query-every must be at least 1".into(),
        ));
    }
    if let Some(d) = o.duration
        && !(d > 0.0 && d <= synth::MAX_DURATION_S)
    {
        return Err(Error::Usage(format!(
            "--duration must be a number of seconds in (0, {}], not {d}",
            synth::MAX_DURATION_S
        )));
    }
    let mut out = Vec::new();
    for (ti, task) in tasks.iter().enumerate() {
        for &s in &o.mode_scaler {
            let dir = format!("s_{s:.2}");
            for i in 0..o.episodes {
                out.push(Planned {
                    rel: format!("{task}/{dir}/episode_{i}.hdf5"),
                    index: out.len(),
                    in_cell: i,
                    task: task.clone(),
                    task_index: ti,
                    s,
                    label: synth::seed_label(task, &dir, i),
                });
            }
        }
    }
    Ok(out)
}

/// Run `rollout`.
pub fn run(o: &RolloutOptions) -> Result<RolloutSummary> {
    let plans = plan(o)?;
    let spec = match &o.policy {
        PolicyChoice::Expert => None,
        PolicyChoice::External(p) => Some(crate::trainer::spec::Spec::load(p)?),
    };
    let params = match &spec {
        Some(sp) => crate::trainer::spec::apply_sets(sp.params.clone(), &o.set, &sp.name)?,
        None if !o.set.is_empty() => {
            return Err(Error::Usage("--set: the expert has no parameters".into()));
        }
        None => Default::default(),
    };
    let run_dir = match &o.model {
        Some(r) => {
            if !r.is_dir() {
                return Err(Error::input(
                    r,
                    "directory",
                    "missing (--model names a finished training run)",
                ));
            }
            Some(std::path::absolute(r).at(r)?.to_string_lossy().into_owned())
        }
        None => None,
    };
    let staged = StagedDir::begin(&o.out, o.force)?;
    let root = staged.path().to_path_buf();
    let progress = crate::progress::bar(plans.len() as u64, "rollout");
    let ctx = Ctx {
        o,
        model: run_dir,
        params: params.into_iter().collect(),
    };
    let rows: Vec<RolloutRow> = match &spec {
        None => plans
            .par_iter()
            .map(|p| {
                crate::interrupt::check()?;
                let row = ctx
                    .episode(p, &mut Expert::default(), &root)
                    .map_err(|e| name_source(e, &o.out))?;
                progress.inc(1);
                Ok(row)
            })
            .collect::<Result<_>>()?,
        Some(sp) => {
            let log = root.join("policy_stderr.log");
            let mut child = external::External::start(sp, &log)
                .map_err(|e| Error::input(&sp.path, "command", e))?;
            let mut rows = Vec::with_capacity(plans.len());
            for p in &plans {
                crate::interrupt::check()?;
                let row = ctx
                    .episode(p, &mut child, &root)
                    .map_err(|e| name_source(e, &sp.path))?;
                rows.push(row);
                progress.inc(1);
            }
            child.close();
            rows
        }
    };
    progress.finish_and_clear();
    let mut csv = String::from("episode,task,mode,mode_scaler\n");
    for (p, r) in plans.iter().zip(&rows) {
        let mode = Mode::from_scaler(p.s).map(|m| m.as_str()).unwrap_or("");
        csv.push_str(&format!(
            "{},{},{},{}\n",
            r.episode, r.task, mode, r.mode_scaler
        ));
    }
    let ann = root.join(synth::ANNOTATIONS_FILE);
    std::fs::write(&ann, csv).at(&ann)?;
    rollouts::write(&root.join(rollouts::ROLLOUTS), &rows, o.record_latency)?;
    rollouts::write_latents(&root.join(rollouts::LATENTS), &rows)?;
    crate::interrupt::check()?;
    let out = staged.commit()?;
    let queries: usize = rows.iter().map(|r| r.queries).sum();
    let latency = rows
        .iter()
        .map(|r| r.policy_latency_ms * r.queries as f64)
        .sum::<f64>()
        / queries.max(1) as f64;
    Ok(RolloutSummary {
        annotations: out.join(synth::ANNOTATIONS_FILE),
        out,
        policy: match &spec {
            Some(sp) => sp.name.clone(),
            None => "expert".into(),
        },
        cells: cells(&rows),
        episodes: rows,
        policy_latency_ms: latency,
    })
}

/// A policy's error (raised without a path) names the policy's spec, or the output for the
/// expert.
fn name_source(e: Error, source: &std::path::Path) -> Error {
    match e {
        Error::Input { path, field, cause } if path.as_os_str().is_empty() => {
            Error::input(source, field, cause)
        }
        other => other,
    }
}

fn cells(rows: &[RolloutRow]) -> Vec<Cell> {
    let mut out: Vec<Cell> = Vec::new();
    for r in rows {
        match out
            .iter_mut()
            .find(|c| c.task == r.task && c.mode_scaler == r.mode_scaler)
        {
            Some(c) => {
                c.episodes += 1;
                c.completion += r.completion;
                c.success_rate += r.success as u8 as f64;
                c.clamps += r.clamps;
            }
            None => out.push(Cell {
                task: r.task.clone(),
                mode_scaler: r.mode_scaler,
                episodes: 1,
                completion: r.completion,
                success_rate: r.success as u8 as f64,
                clamps: r.clamps,
            }),
        }
    }
    for c in &mut out {
        c.completion /= c.episodes as f64;
        c.success_rate /= c.episodes as f64;
    }
    out
}

/// What every episode of one run shares.
struct Ctx<'a> {
    o: &'a RolloutOptions,
    model: Option<String>,
    params: serde_json::Map<String, serde_json::Value>,
}

impl Ctx<'_> {
    fn images(&self) -> Option<(usize, usize)> {
        (!self.o.no_images).then_some(self.o.image_size)
    }

    /// Roll out one episode and write its recording; its row of `rollouts.parquet`.
    fn episode(
        &self,
        p: &Planned,
        policy: &mut dyn Policy,
        root: &std::path::Path,
    ) -> Result<RolloutRow> {
        let o = self.o;
        let (scene, demo, _) =
            synth::demonstration(o.seed, &p.label, &p.task, p.in_cell, p.s, o.duration);
        let n = (o.duration.unwrap_or(HORIZON_S) * FPS).round().max(2.0) as usize;
        let mut noise = Rng::derive(o.seed, &format!("rollout/{}", p.label));
        let mut world = World::new(&p.task, scene);
        let shape = self.images().map(|(h, w)| [h, w, 3]);
        let info = ResetInfo {
            kind: "reset",
            protocol_version: policy::POLICY_PROTOCOL_VERSION,
            episode: p.rel.clone(),
            episode_index: p.index,
            task: p.task.clone(),
            task_index: p.task_index,
            mode_scaler: p.s,
            fps: FPS,
            // One vx300s arm + gripper, in ALOHA's order.
            joint_names: crate::episode::ARM_JOINTS
                .iter()
                .map(|s| s.to_string())
                .collect(),
            cameras: if shape.is_some() {
                o.cameras.clone()
            } else {
                vec![]
            },
            image_shape: shape,
            frames: n,
            query_every: o.query_every,
            model: self.model.clone(),
            params: self.params.clone(),
        };
        // Errors of the policy name the episode and frame; the caller names the spec.
        let at = |frame: usize, e: Invalid| {
            Error::input("", format!("episode {} (frame {frame})", p.rel), e)
        };
        policy.reset(&info, &demo.leader).map_err(|e| at(0, e))?;
        let mut renderers: Vec<(String, Renderer)> = match self.images() {
            Some((h, w)) => o
                .cameras
                .iter()
                .enumerate()
                .map(|(ci, cam)| {
                    // seeded as synth seeds a recording's cameras, so the policy sees what
                    // the demonstrations of the scene show
                    let view = View::for_camera(cam, false);
                    let seed = o.seed ^ ((ci as u64 + 1) << 32);
                    (cam.clone(), Renderer::new(view, h, w, &p.task, seed))
                })
                .collect(),
            None => vec![],
        };
        let mut ens = Ensembler::new(ACT_M, o.ensemble);
        let (mut leader, mut follower, mut pose, mut held, mut states) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        let (mut query_frames, mut codes_sp, mut codes_te) = (Vec::new(), Vec::new(), Vec::new());
        let mut has_codes = true;
        let mut latents: Option<Vec<(Vec<f64>, Vec<f64>)>> = Some(Vec::new());
        let mut latency = 0.0;
        let mut prev: Option<[f64; 7]> = None;
        let mut success_frame = None;
        for f in 0..n {
            if f % 64 == 0 {
                crate::interrupt::check()?;
            }
            let truth = world.follower();
            let mut q = truth;
            for v in q.iter_mut() {
                *v += 0.0008 * noise.normal();
            }
            let qvel = match prev {
                Some(pq) => std::array::from_fn(|j| (q[j] - pq[j]) * FPS),
                None => [0.0; 7],
            };
            prev = Some(q);
            let state = world.frame_state();
            if f % o.query_every == 0 {
                let images: Vec<(String, Vec<u8>)> = renderers
                    .iter_mut()
                    .map(|(cam, r)| Ok((cam.clone(), camera_frame(r, &state, o.compress)?)))
                    .collect::<Result<_>>()?;
                let obs = Observation {
                    frame: f,
                    qpos: q,
                    qvel,
                    images: &images,
                    image_shape: shape,
                };
                let t0 = Instant::now();
                let chunk: Chunk = policy.act(&obs).map_err(|e| at(f, e))?;
                latency += t0.elapsed().as_secs_f64() * 1e3;
                policy::check_chunk(&chunk, 7, o.query_every).map_err(|e| at(f, e))?;
                query_frames.push(f as i64);
                match (&chunk.codes_sp, &chunk.codes_te) {
                    (Some(a), Some(b)) if has_codes => {
                        codes_sp.push(a.clone());
                        codes_te.push(b.clone());
                    }
                    _ => has_codes = false,
                }
                match (&chunk.z_sp, &chunk.z_te, latents.as_mut()) {
                    (Some(a), Some(b), Some(l)) => l.push((a.clone(), b.clone())),
                    _ => latents = None,
                }
                ens.push(f, chunk.actions);
            }
            let cmd = ens
                .action(f)
                .ok_or_else(|| at(f, "no chunk covers this frame".into()))?;
            let is_held = world.held();
            let applied = world.step(&cmd);
            leader.push(applied);
            follower.push(q);
            pose.push(truth);
            held.push(is_held);
            states.push(state);
            if world.success() {
                success_frame = Some(f);
                break;
            }
        }
        let n = leader.len();
        let (mut velocity, mut effort) = motion::dynamics(&follower, &held);
        for f in 0..n {
            for j in 0..7 {
                velocity[f][j] += 0.01 * noise.normal();
                effort[f][j] += 0.03 * noise.normal();
            }
        }
        let queries = query_frames.len();
        let arm = ArmMotion {
            leader,
            follower,
            pose,
            velocity,
            effort,
            held,
        };
        write_recording(o, p, &arm, &states, root)?;
        let (reached, keys, clamps) = world.outcome();
        Ok(RolloutRow {
            episode: p.rel.clone(),
            task: p.task.clone(),
            mode_scaler: p.s,
            frames: n,
            completion: if keys == 0 {
                1.0
            } else {
                reached as f64 / keys as f64
            },
            success: success_frame.is_some(),
            success_frame,
            key_poses: keys,
            clamps,
            queries,
            policy_latency_ms: latency / queries.max(1) as f64,
            query_frames,
            codes_sp: (has_codes && queries > 0).then_some(codes_sp),
            codes_te: (has_codes && queries > 0).then_some(codes_te),
            latents: latents.filter(|l| !l.is_empty()),
        })
    }
}

/// What a camera shows the policy: the render, through the JPEG round trip the recordings
/// (and so the training frames) go through when they are stored compressed — synth's encoder,
/// then the decode the ALOHA reader of `ingest` makes (channels as the array was recorded).
fn camera_frame(r: &mut Renderer, state: &FrameState, compress: Compress) -> Result<Vec<u8>> {
    let mut buf = Vec::with_capacity(r.height * r.width * 3);
    r.render(state, &mut buf);
    Ok(match compress {
        Compress::None => buf,
        Compress::Jpeg => {
            let (h, w) = (r.height, r.width);
            let jpeg = imaging::encode_jpeg(&buf, h, w, imaging::ALOHA_JPEG_QUALITY);
            let mut out = Vec::with_capacity(h * w * 3);
            imaging::with_resampler((h, w), true, |rs| rs.jpeg(&jpeg, &mut out).map(|_| ()))
                .map_err(|e| Error::input("", "camera frame", e))?;
            out
        }
    })
}

/// The episode as an ALOHA file in synth's layout.
fn write_recording(
    o: &RolloutOptions,
    p: &Planned,
    arm: &ArmMotion,
    states: &[FrameState],
    root: &std::path::Path,
) -> Result<()> {
    let layout = synth::AlohaLayout {
        dof: 7,
        cameras: &o.cameras,
        images: (!o.no_images).then_some(o.image_size),
        compress: o.compress,
        seed: o.seed,
    };
    synth::write_aloha(
        &layout,
        &p.task,
        std::slice::from_ref(arm),
        states,
        &root.join(&p.rel),
    )
}
