//! `momo-data rollout`: closed-loop rollouts in a kinematic simulation of synth's world. Each
//! episode draws synth's scene for its task, s and index; a policy — the built-in expert
//! (synth's demonstrator) or an external program speaking the policy protocol — is queried
//! every `--query-every` frames (a v2 policy once for a whole batch of episodes stepped in
//! lockstep; `--jobs` policy children take the batches); ACT's temporal ensembling turns the
//! overlapping chunks into one command per frame; the follower tracks it (`world.rs`). The output is what rollouts of
//! a real robot would give: ALOHA episode files and `annotations.csv` in synth's layout (so
//! `ingest` and `report` need nothing new), plus `rollouts.parquet` (completion, clamps,
//! predicted codes). Committed with the one commit protocol.

pub mod ensemble;
pub mod external;
pub mod policy;
pub mod rollouts;
pub mod wire;
pub mod world;

use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use crate::episode::{Mode, ModeScaler};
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
        crate::trainer::spec::choose("policy", "expert", s, &BUNDLED).map(PolicyChoice::External)
    }
}

/// Everything `rollout` needs: the `momo-data rollout` options (the doc comments are the
/// `--help` text).
#[derive(Debug, Clone, clap::Args)]
pub struct RolloutOptions {
    /// `expert` (built in: synth's demonstrator), `momo` (the MoMo model; needs --model RUN),
    /// `lerobot` (any policy lerobot-train saved; needs --model PRETRAINED_DIR) or a policy
    /// spec file (*.toml) speaking the policy protocol (v1, or batched v2).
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
        default_value = "0.1,0.5,0.9",
        value_parser = ModeScaler::parse
    )]
    pub mode_scaler: Vec<ModeScaler>,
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
    // the cameras rendered for the policy and the recording
    #[command(flatten)]
    pub camera: crate::synth::CameraArgs,
    /// Query the policy every N frames (1 = every frame, as the paper).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub query_every: usize,
    /// Episodes stepped in lockstep and queried together, for a policy that speaks protocol
    /// v2 (default: one (task, s) cell, --episodes). v1 policies take one episode at a time.
    #[arg(long, value_name = "B")]
    pub batch: Option<usize>,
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
    if o.episodes == 0 || o.query_every == 0 || o.batch == Some(0) {
        return Err(Error::Usage(
            "--episodes, --query-every and --batch must be at least 1".into(),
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
        for s in o.mode_scaler.iter().map(|s| s.get()) {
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
    let model = model_dir(o)?;
    let staged = StagedDir::begin(&o.out, o.force)?;
    let root = staged.path().to_path_buf();
    let progress = crate::progress::bar(plans.len() as u64, "rollout");
    let ctx = Ctx {
        o,
        model,
        params: params.into_iter().collect(),
    };
    let rows: Vec<RolloutRow> = match &spec {
        None => expert_rows(&ctx, &plans, &root, &progress)?,
        Some(sp) => policy_rows(&ctx, sp, &plans, &root, &progress)?,
    };
    progress.finish_and_clear();
    write_tables(&root, &plans, &rows, o.record_latency)?;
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

/// `--model` as the absolute path sent in `reset`, after checking it is a directory.
fn model_dir(o: &RolloutOptions) -> Result<Option<String>> {
    Ok(match &o.model {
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
    })
}

/// The expert's episodes, one at a time on every thread.
fn expert_rows(
    ctx: &Ctx,
    plans: &[Planned],
    root: &std::path::Path,
    progress: &indicatif::ProgressBar,
) -> Result<Vec<RolloutRow>> {
    plans
        .par_iter()
        .map(|p| {
            crate::interrupt::check()?;
            let mut row = ctx
                .group(std::slice::from_ref(p), &mut Expert::default(), root)
                .map_err(|e| name_source(e, &ctx.o.out))?;
            progress.inc(1);
            Ok(row.remove(0))
        })
        .collect()
}

/// An external policy's episodes: `--batch` episodes a group, one policy child per thread,
/// each taking the next group until none is left. Rows land by group index, so the output
/// does not depend on which child ran what.
fn policy_rows(
    ctx: &Ctx,
    sp: &crate::trainer::spec::Spec,
    plans: &[Planned],
    root: &std::path::Path,
    progress: &indicatif::ProgressBar,
) -> Result<Vec<RolloutRow>> {
    let o = ctx.o;
    let batch = o.batch.unwrap_or(o.episodes).max(1);
    let groups: Vec<&[Planned]> = plans.chunks(batch).collect();
    let children = rayon::current_num_threads().clamp(1, groups.len().max(1));
    let log = crate::child::StderrLog::create(&root.join("policy_stderr.log"));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done: std::sync::Mutex<Vec<Option<Vec<RolloutRow>>>> =
        std::sync::Mutex::new(vec![None; groups.len()]);
    let worker = |k: usize| -> Result<()> {
        let prefix = if children > 1 {
            format!("[policy {k}] ")
        } else {
            String::new()
        };
        let mut child = external::External::start(sp, log.clone(), prefix)
            .map_err(|e| Error::input(&sp.path, "command", e))?;
        loop {
            let g = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            if g >= groups.len() {
                break;
            }
            crate::interrupt::check()?;
            let rows = ctx
                .group(groups[g], &mut child, root)
                .map_err(|e| name_source(e, &sp.path))?;
            progress.inc(rows.len() as u64);
            done.lock().unwrap_or_else(|e| e.into_inner())[g] = Some(rows);
        }
        child.close();
        Ok(())
    };
    let results: Vec<Result<()>> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..children)
            .map(|k| {
                let worker = &worker;
                let next = &next;
                sc.spawn(move || {
                    let r = worker(k);
                    if r.is_err() {
                        // the others stop at their next group
                        next.store(usize::MAX / 2, std::sync::atomic::Ordering::SeqCst);
                    }
                    r
                })
            })
            .collect();
        handles
            .into_iter()
            // a panic is a bug: it goes on as the panic it was, not as a usage error
            .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    // An interrupt wins (exit 130); otherwise the first worker's error.
    if let Some(e) = pick_error(results) {
        return Err(e);
    }
    Ok(done
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .flat_map(|g| g.expect("every group ran"))
        .collect())
}

/// `annotations.csv`, `rollouts.parquet` and `latents.parquet` of the rolled-out episodes.
fn write_tables(
    root: &std::path::Path,
    plans: &[Planned],
    rows: &[RolloutRow],
    record_latency: bool,
) -> Result<()> {
    let mut csv = String::from("episode,task,mode,mode_scaler\n");
    for (p, r) in plans.iter().zip(rows) {
        let mode = Mode::from_scaler(p.s).map(|m| m.as_str()).unwrap_or("");
        csv.push_str(&format!(
            "{},{},{},{}\n",
            r.episode, r.task, mode, r.mode_scaler
        ));
    }
    let ann = root.join(synth::ANNOTATIONS_FILE);
    std::fs::write(&ann, csv).at(&ann)?;
    rollouts::write(&root.join(rollouts::ROLLOUTS), rows, record_latency)?;
    rollouts::write_latents(root, &root.join(rollouts::LATENTS), plans.len())?;
    Ok(())
}

/// Roll out every planned episode of `o` with one policy into `root`, batch after batch (no
/// commit, no summary): the protocol fuzzer's driver, the same path `run` takes per child.
pub(crate) fn roll_into(
    o: &RolloutOptions,
    policy: &mut dyn Policy,
    root: &std::path::Path,
) -> Result<Vec<RolloutRow>> {
    let plans = plan(o)?;
    let ctx = Ctx {
        o,
        model: None,
        params: Default::default(),
    };
    let mut rows = Vec::with_capacity(plans.len());
    for g in plans.chunks(o.batch.unwrap_or(o.episodes).max(1)) {
        rows.extend(ctx.group(g, policy, root)?);
    }
    Ok(rows)
}

/// Of the workers' results, an error: an interrupt first (exit 130 wins), else the first.
fn pick_error(results: Vec<Result<()>>) -> Option<Error> {
    let mut errs: Vec<Error> = results.into_iter().filter_map(|r| r.err()).collect();
    if let Some(i) = errs.iter().position(|e| matches!(e, Error::Interrupted)) {
        return Some(errs.swap_remove(i));
    }
    errs.into_iter().next()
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
        self.o.camera.images()
    }

    /// Roll out one group of episodes with one policy and write their recordings; their rows
    /// of `rollouts.parquet`, in order. A policy that batches steps the whole group in
    /// lockstep (one query for every episode still running); any other runs it one episode
    /// at a time. Either way each episode sees the same observations.
    fn group(
        &self,
        plans: &[Planned],
        policy: &mut dyn Policy,
        root: &std::path::Path,
    ) -> Result<Vec<RolloutRow>> {
        let mut rows = Vec::with_capacity(plans.len());
        let mut i = 0;
        while i < plans.len() {
            let first = EpisodeRun::reset(self, &plans[i], policy)?;
            let mut runs = vec![first];
            if policy.batched() {
                for p in &plans[i + 1..] {
                    runs.push(EpisodeRun::reset(self, p, policy)?);
                }
            }
            i += runs.len();
            rows.extend(self.lockstep(runs, policy, root)?);
        }
        Ok(rows)
    }

    /// Step `runs` together to their ends: at each frame, observe every running episode, query
    /// the policy once for those whose query is due, then step each world.
    fn lockstep(
        &self,
        mut runs: Vec<EpisodeRun>,
        policy: &mut dyn Policy,
        root: &std::path::Path,
    ) -> Result<Vec<RolloutRow>> {
        let mut rows: Vec<Option<RolloutRow>> = (0..runs.len()).map(|_| None).collect();
        let mut live: Vec<usize> = (0..runs.len()).collect();
        let mut frame = 0usize;
        while !live.is_empty() {
            if frame.is_multiple_of(64) {
                crate::interrupt::check()?;
            }
            let mut due = Vec::new();
            for &i in &live {
                if runs[i].observe(self, policy.looks())? {
                    due.push(i);
                }
            }
            if !due.is_empty() {
                let obs: Vec<Observation> = due.iter().map(|&i| runs[i].observation()).collect();
                let t0 = Instant::now();
                let chunks = if obs.len() == 1 && !policy.batched() {
                    policy.act(&obs[0]).map(|c| vec![c])
                } else {
                    policy.act_batch(&obs)
                };
                let ms = t0.elapsed().as_secs_f64() * 1e3 / obs.len() as f64;
                drop(obs);
                let chunks = chunks.map_err(|e| {
                    if due.len() == 1 {
                        runs[due[0]].at(frame, e)
                    } else {
                        let eps: Vec<&str> = due.iter().map(|&i| runs[i].p.rel.as_str()).collect();
                        Error::input(
                            "",
                            format!("episodes {} (frame {frame})", eps.join(", ")),
                            e,
                        )
                    }
                })?;
                for (&i, c) in due.iter().zip(chunks) {
                    runs[i].take(c, ms, self.o.query_every)?;
                }
            }
            let mut still = Vec::with_capacity(live.len());
            for i in live {
                if runs[i].step()? {
                    still.push(i);
                }
            }
            live = still;
            for (i, run) in runs.iter_mut().enumerate() {
                if rows[i].is_none() && run.done {
                    rows[i] = Some(run.finish(self, root)?);
                }
            }
            frame += 1;
        }
        Ok(rows
            .into_iter()
            .map(|r| r.expect("every run finished"))
            .collect())
    }
}

/// A frame's measurement: qpos with sensor noise, qvel, the true pose, the scene.
type Measured = ([f64; 7], [f64; 7], [f64; 7], FrameState);

/// One episode being rolled out: its world, cameras, ensembler, and what it has recorded.
struct EpisodeRun<'p> {
    p: &'p Planned,
    /// Frames in the horizon.
    n: usize,
    f: usize,
    noise: Rng,
    world: World,
    shape: Option<[usize; 3]>,
    renderers: Vec<(String, Renderer)>,
    /// Under JPEG storage, each camera's frames so far as the recording stores them (each
    /// frame is rendered and encoded once, as it happens).
    recorded: Vec<Vec<Vec<u8>>>,
    /// A render's pixels, kept between frames.
    scratch: Vec<u8>,
    ens: Ensembler,
    leader: Vec<[f64; 7]>,
    follower: Vec<[f64; 7]>,
    pose: Vec<[f64; 7]>,
    held: Vec<bool>,
    states: Vec<FrameState>,
    query_frames: Vec<i64>,
    codes_sp: Vec<Vec<i64>>,
    codes_te: Vec<Vec<i64>>,
    has_codes: bool,
    latents: Option<rollouts::Latents>,
    latency: f64,
    prev: Option<[f64; 7]>,
    success_frame: Option<usize>,
    /// This frame's measurement (between observe and step).
    now: Option<Measured>,
    images: Vec<(String, Vec<u8>)>,
    done: bool,
}

impl<'p> EpisodeRun<'p> {
    /// Set the episode up and send the policy its `reset`.
    fn reset(ctx: &Ctx, p: &'p Planned, policy: &mut dyn Policy) -> Result<EpisodeRun<'p>> {
        let o = ctx.o;
        let (scene, demo, _) =
            synth::demonstration(o.seed, &p.label, &p.task, p.in_cell, p.s, o.duration);
        let n = (o.duration.unwrap_or(HORIZON_S) * FPS).round().max(2.0) as usize;
        let shape = ctx.images().map(|(h, w)| [h, w, 3]);
        let info = ResetInfo {
            kind: "reset",
            protocol_version: policy::POLICY_PROTOCOL_VERSION,
            protocol_versions: policy::POLICY_PROTOCOL_VERSIONS.to_vec(),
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
                o.camera.cameras.clone()
            } else {
                vec![]
            },
            image_shape: shape,
            frames: n,
            query_every: o.query_every,
            model: ctx.model.clone(),
            params: ctx.params.clone(),
        };
        let renderers: Vec<(String, Renderer)> = match ctx.images() {
            Some((h, w)) => o
                .camera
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
        let run = EpisodeRun {
            p,
            n,
            f: 0,
            noise: Rng::derive(o.seed, &format!("rollout/{}", p.label)),
            world: World::new(&p.task, scene),
            shape,
            recorded: renderers.iter().map(|_| Vec::with_capacity(n)).collect(),
            scratch: Vec::new(),
            renderers,
            ens: Ensembler::new(ACT_M, o.ensemble),
            leader: Vec::with_capacity(n),
            follower: Vec::with_capacity(n),
            pose: Vec::with_capacity(n),
            held: Vec::with_capacity(n),
            states: Vec::with_capacity(n),
            query_frames: Vec::new(),
            codes_sp: Vec::new(),
            codes_te: Vec::new(),
            has_codes: true,
            latents: Some(Vec::new()),
            latency: 0.0,
            prev: None,
            success_frame: None,
            now: None,
            images: Vec::new(),
            done: false,
        };
        policy
            .reset(&info, &demo.leader)
            .map_err(|e| run.at(0, e))?;
        Ok(run)
    }

    /// A policy's error (raised without a path) at a frame of this episode; the caller names
    /// the spec.
    fn at(&self, frame: usize, e: Invalid) -> Error {
        Error::input("", format!("episode {} (frame {frame})", self.p.rel), e)
    }

    /// Measure this frame (the follower with sensor noise, before the command) and render its
    /// cameras; whether a query is due (a policy that `looks` is then shown the images).
    fn observe(&mut self, ctx: &Ctx, looks: bool) -> Result<bool> {
        let truth = self.world.follower();
        let mut q = truth;
        for v in q.iter_mut() {
            *v += 0.0008 * self.noise.normal();
        }
        let qvel = match self.prev {
            Some(pq) => std::array::from_fn(|j| (q[j] - pq[j]) * FPS),
            None => [0.0; 7],
        };
        self.prev = Some(q);
        let state = self.world.frame_state();
        let due = self.f.is_multiple_of(ctx.o.query_every);
        self.capture(&state, ctx.o.camera.compress, looks, due && looks)?;
        self.now = Some((q, qvel, truth, state));
        Ok(due)
    }

    /// Render this frame's cameras, each once: under JPEG storage the frame the recording
    /// stores is kept, and `show` decodes it for the policy as `ingest` would (so the policy
    /// sees exactly the recorded frame, at any query rate); raw frames are rendered again
    /// when the episode is written (kept, a 480 × 640 episode would be a gigabyte), and here
    /// for a policy that `looks` at every frame, so that each renderer's sensor noise stays
    /// in step with the recording's.
    fn capture(
        &mut self,
        state: &FrameState,
        compress: Compress,
        looks: bool,
        show: bool,
    ) -> Result<()> {
        if show {
            self.images.clear();
        }
        if compress == Compress::None && !looks {
            return Ok(());
        }
        for (ci, (cam, r)) in self.renderers.iter_mut().enumerate() {
            let (h, w) = (r.height, r.width);
            self.scratch.clear();
            r.render(state, &mut self.scratch);
            match compress {
                Compress::None => {
                    if show {
                        self.images.push((cam.clone(), self.scratch.clone()));
                    }
                }
                Compress::Jpeg => {
                    let jpeg =
                        imaging::encode_jpeg(&self.scratch, h, w, imaging::ALOHA_JPEG_QUALITY);
                    if show {
                        let mut out = Vec::with_capacity(h * w * 3);
                        imaging::with_resampler((h, w), true, |rs| {
                            rs.jpeg(&jpeg, &mut out).map(|_| ())
                        })
                        .map_err(|e| Error::input("", "camera frame", e))?;
                        self.images.push((cam.clone(), out));
                    }
                    self.recorded[ci].push(jpeg);
                }
            }
        }
        Ok(())
    }

    /// What the policy sees at this frame (after [`EpisodeRun::observe`]).
    fn observation(&self) -> Observation<'_> {
        let (q, qvel, _, _) = self.now.as_ref().expect("observed");
        Observation {
            episode_index: self.p.index,
            frame: self.f,
            qpos: *q,
            qvel: *qvel,
            images: &self.images,
            image_shape: self.shape,
        }
    }

    /// Take the policy's chunk for this frame (`ms`: its share of the query's time).
    fn take(&mut self, chunk: Chunk, ms: f64, query_every: usize) -> Result<()> {
        let f = self.f;
        policy::check_chunk(&chunk, 7, query_every).map_err(|e| self.at(f, e))?;
        // every query of an episode has codes and latents of one length (rollouts.parquet's
        // and latents.parquet's rows, the report's PCA)
        let firsts = [
            (
                "codes_sp",
                chunk.codes_sp.as_ref().map(Vec::len),
                self.codes_sp.first().map(Vec::len),
            ),
            (
                "codes_te",
                chunk.codes_te.as_ref().map(Vec::len),
                self.codes_te.first().map(Vec::len),
            ),
        ];
        let lat = self.latents.as_ref().and_then(|l| l.first());
        let lats = [
            (
                "z_sp",
                chunk.z_sp.as_ref().map(Vec::len),
                lat.map(|l| l.0.len()),
            ),
            (
                "z_te",
                chunk.z_te.as_ref().map(Vec::len),
                lat.map(|l| l.1.len()),
            ),
        ];
        for (name, now, first) in firsts.into_iter().chain(lats) {
            if let (Some(a), Some(b)) = (now, first)
                && a != b
            {
                return Err(self.at(
                    f,
                    format!("{name} has {a} values, the episode's first chunk had {b}").into(),
                ));
            }
        }
        self.latency += ms;
        self.query_frames.push(f as i64);
        match (&chunk.codes_sp, &chunk.codes_te) {
            (Some(a), Some(b)) if self.has_codes => {
                self.codes_sp.push(a.clone());
                self.codes_te.push(b.clone());
            }
            _ => self.has_codes = false,
        }
        match (&chunk.z_sp, &chunk.z_te, self.latents.as_mut()) {
            (Some(a), Some(b), Some(l)) => l.push((
                a.iter().map(|&x| x as f32).collect(),
                b.iter().map(|&x| x as f32).collect(),
            )),
            _ => self.latents = None,
        }
        self.ens.push(f, chunk.actions);
        Ok(())
    }

    /// Command this frame's ensembled action and record the frame; whether the episode goes
    /// on (false at success or at the horizon).
    fn step(&mut self) -> Result<bool> {
        let f = self.f;
        let (q, _, truth, state) = self.now.take().expect("observed");
        let cmd = self
            .ens
            .action(f)
            .ok_or_else(|| self.at(f, "no chunk covers this frame".into()))?;
        let is_held = self.world.held();
        let applied = self.world.step(&cmd);
        self.leader.push(applied);
        self.follower.push(q);
        self.pose.push(truth);
        self.held.push(is_held);
        self.states.push(state);
        self.f += 1;
        if self.world.success() {
            self.success_frame = Some(f);
        }
        self.done = self.success_frame.is_some() || self.f >= self.n;
        Ok(!self.done)
    }

    /// Write the episode's recording; its row of `rollouts.parquet`.
    fn finish(&mut self, ctx: &Ctx, root: &std::path::Path) -> Result<RolloutRow> {
        debug_assert!(self.done);
        let o = ctx.o;
        let p = self.p;
        let n = self.leader.len();
        let (mut velocity, mut effort) = motion::dynamics(&self.follower, &self.held);
        for f in 0..n {
            for j in 0..7 {
                velocity[f][j] += 0.01 * self.noise.normal();
                effort[f][j] += 0.03 * self.noise.normal();
            }
        }
        let queries = self.query_frames.len();
        let arm = ArmMotion {
            leader: std::mem::take(&mut self.leader),
            follower: std::mem::take(&mut self.follower),
            pose: std::mem::take(&mut self.pose),
            velocity,
            effort,
            held: std::mem::take(&mut self.held),
        };
        let states = std::mem::take(&mut self.states);
        self.renderers.clear();
        self.images.clear();
        let recorded = std::mem::take(&mut self.recorded);
        write_recording(o, p, &arm, &states, &recorded, root)?;
        let (reached, keys, clamps) = self.world.outcome();
        let has_codes = self.has_codes && queries > 0;
        let row = RolloutRow {
            episode: p.rel.clone(),
            task: p.task.clone(),
            mode_scaler: p.s,
            frames: n,
            completion: if keys == 0 {
                1.0
            } else {
                reached as f64 / keys as f64
            },
            success: self.success_frame.is_some(),
            success_frame: self.success_frame,
            key_poses: keys,
            clamps,
            queries,
            policy_latency_ms: self.latency / queries.max(1) as f64,
            query_frames: std::mem::take(&mut self.query_frames),
            codes_sp: has_codes.then(|| std::mem::take(&mut self.codes_sp)),
            codes_te: has_codes.then(|| std::mem::take(&mut self.codes_te)),
        };
        if let Some(lat) = self.latents.take().filter(|l| !l.is_empty()) {
            rollouts::spool_latents(root, p.index, &row, &lat)?;
        }
        Ok(row)
    }
}

/// The episode as an ALOHA file in synth's layout; `recorded`: its JPEG frames, one list per
/// camera (empty under raw storage, whose frames are rendered here).
fn write_recording(
    o: &RolloutOptions,
    p: &Planned,
    arm: &ArmMotion,
    states: &[FrameState],
    recorded: &[Vec<Vec<u8>>],
    root: &std::path::Path,
) -> Result<()> {
    let layout = synth::AlohaLayout {
        dof: 7,
        cameras: &o.camera.cameras,
        images: o.camera.images(),
        compress: o.camera.compress,
        seed: o.seed,
        encoded: (o.camera.compress == Compress::Jpeg).then_some(recorded),
    };
    synth::write_aloha(
        &layout,
        &p.task,
        std::slice::from_ref(arm),
        states,
        &root.join(&p.rel),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Args {
        #[command(flatten)]
        o: RolloutOptions,
    }

    /// `rollout`'s options from these flags (the output is never written: tests call `group`).
    fn options(flags: &[&str]) -> RolloutOptions {
        let args = ["x"].iter().chain(flags).chain(&["--out", "unused"]);
        Args::parse_from(args).o
    }

    /// What `run` shares between episodes, for a policy with no model or parameters.
    fn ctx(o: &RolloutOptions) -> Ctx<'_> {
        Ctx {
            o,
            model: None,
            params: Default::default(),
        }
    }

    /// The expert as a batched policy: one plan per episode, served for a whole batch at once.
    #[derive(Default)]
    struct BatchedExpert {
        plans: std::collections::HashMap<usize, Expert>,
        batch_sizes: Vec<usize>,
    }

    impl Policy for BatchedExpert {
        fn reset(&mut self, info: &ResetInfo, demo: &[[f64; 7]]) -> Result<(), Invalid> {
            let mut e = Expert::default();
            e.reset(info, demo)?;
            self.plans.insert(info.episode_index, e);
            Ok(())
        }
        fn act(&mut self, _obs: &Observation) -> Result<Chunk, Invalid> {
            Err("a batched policy is asked with act_batch".into())
        }
        fn batched(&self) -> bool {
            true
        }
        fn act_batch(&mut self, obs: &[Observation]) -> Result<Vec<Chunk>, Invalid> {
            self.batch_sizes.push(obs.len());
            obs.iter()
                .map(|o| self.plans.get_mut(&o.episode_index).unwrap().act(o))
                .collect()
        }
    }

    fn files(d: &std::path::Path) -> Vec<(String, Vec<u8>)> {
        let mut out = Vec::new();
        for t in ["pick", "push"] {
            for e in std::fs::read_dir(d.join(t).join("s_0.50")).unwrap() {
                let p = e.unwrap().path();
                out.push((p.display().to_string(), std::fs::read(&p).unwrap()));
            }
        }
        out.sort();
        out.into_iter()
            .map(|(p, b)| (p.rsplit('/').take(3).collect(), b))
            .collect()
    }

    #[test]
    fn lockstep_batches_give_every_episode_what_it_gets_alone_and_drop_episodes_that_end() {
        let dir = tempfile::tempdir().unwrap();
        let o = options(&[
            "--tasks",
            "pick,push",
            "--mode-scaler",
            "0.5",
            "--episodes",
            "3",
            "--no-images",
            "--query-every",
            "5",
        ]);
        let ctx = ctx(&o);
        let plans = plan(&o).unwrap();
        let (alone, batched) = (dir.path().join("alone"), dir.path().join("batched"));
        let mut rows_alone = Vec::new();
        for p in &plans {
            std::fs::create_dir_all(alone.join(&p.rel).parent().unwrap()).unwrap();
            std::fs::create_dir_all(batched.join(&p.rel).parent().unwrap()).unwrap();
            rows_alone.extend(
                ctx.group(std::slice::from_ref(p), &mut Expert::default(), &alone)
                    .unwrap(),
            );
        }
        let mut policy = BatchedExpert::default();
        // one batch of 4 straddling the two cells, then one of 2
        let mut rows_batched = ctx.group(&plans[..4], &mut policy, &batched).unwrap();
        rows_batched.extend(ctx.group(&plans[4..], &mut policy, &batched).unwrap());
        let key = |r: &RolloutRow| {
            (
                r.episode.clone(),
                r.frames,
                r.success_frame,
                r.queries,
                r.query_frames.clone(),
                r.clamps,
            )
        };
        assert_eq!(
            rows_alone.iter().map(key).collect::<Vec<_>>(),
            rows_batched.iter().map(key).collect::<Vec<_>>()
        );
        assert!(rows_alone.iter().all(|r| r.success));
        assert_eq!(files(&alone), files(&batched));
        // episodes end at their own success frames, so the batches shrink as they drop out
        let ends: std::collections::BTreeSet<usize> =
            rows_batched[..4].iter().map(|r| r.frames).collect();
        assert!(ends.len() > 1, "{ends:?}");
        assert_eq!(policy.batch_sizes[0], 4);
        assert!(policy.batch_sizes.contains(&1) || policy.batch_sizes.contains(&2));
        let queries: usize = rows_batched.iter().map(|r| r.queries).sum();
        assert_eq!(policy.batch_sizes.iter().sum::<usize>(), queries);
    }

    /// Each camera's image, as a policy is shown it.
    type Shown = Vec<(String, Vec<u8>)>;

    /// The expert, keeping every image it is shown (by frame).
    #[derive(Default)]
    struct Watcher {
        expert: Expert,
        seen: Vec<(usize, Shown)>,
    }

    impl Policy for Watcher {
        fn reset(&mut self, info: &ResetInfo, demo: &[[f64; 7]]) -> Result<(), Invalid> {
            self.expert.reset(info, demo)
        }
        fn act(&mut self, obs: &Observation) -> Result<Chunk, Invalid> {
            self.seen.push((obs.frame, obs.images.to_vec()));
            self.expert.act(obs)
        }
    }

    #[test]
    fn the_policy_sees_the_frames_the_recording_stores_when_queried_every_7th_frame() {
        use crate::sources::aloha_hdf5::{self, ReadOptions};
        for compress in ["jpeg", "none"] {
            let dir = tempfile::tempdir().unwrap();
            let o = options(&[
                "--tasks",
                "pick",
                "--mode-scaler",
                "0.5",
                "--episodes",
                "1",
                "--cameras",
                "cam_high,cam_left_wrist",
                "--image-size",
                "24x32",
                "--compress",
                compress,
                "--query-every",
                "7",
                "--duration",
                "3",
            ]);
            let ctx = ctx(&o);
            let plans = plan(&o).unwrap();
            std::fs::create_dir_all(dir.path().join(&plans[0].rel).parent().unwrap()).unwrap();
            let mut policy = Watcher::default();
            ctx.group(&plans, &mut policy, dir.path()).unwrap();
            let opts = ReadOptions {
                arm: crate::sources::aloha_hdf5::ArmSelect::Both,
                cameras: None,
                image_size: None,
                frames_per_read: 16,
            };
            let annotation = crate::episode::Annotation {
                task: "pick".into(),
                mode: None,
                mode_scaler: 0.5,
                split: None,
                segment: None,
            };
            let path = dir.path().join(&plans[0].rel);
            let ep =
                aloha_hdf5::read(&path, &opts, String::new(), String::new(), annotation).unwrap();
            assert!(
                policy.seen.len() > 5,
                "{compress}: {} queries",
                policy.seen.len()
            );
            for (frame, images) in &policy.seen {
                assert_eq!(frame % 7, 0);
                for (cam, img) in images {
                    let stored = ep.cameras.iter().find(|c| &c.name == cam).unwrap();
                    assert!(
                        stored.frame(*frame) == img.as_slice(),
                        "{compress}: {cam} at frame {frame} is not the recorded frame"
                    );
                }
            }
        }
    }
}
