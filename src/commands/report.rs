//! `momo-data report`: an ingested set of rollouts (+ the training dataset's coverage,
//! latents, ratings) → `DIR/index.html`, `report.md`, `report.json` and `figures/`.
//! Reading and orchestration only; the numbers are `crate::report` and `crate::analysis`.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;

use crate::analysis::pca;
use crate::dataset::{Dataset, Demos};
use crate::error::{Error, IoContext, Result};
use crate::features::metrics::{MetricParams, ee_poses, metrics_with_poses};
use crate::fsutil::StagedDir;
use crate::manifest::{Coverage, EpisodeEntry, Manifest};
use crate::report::figures::trim_float;
use crate::report::latents::{self, Rows};
use crate::report::ratings::{self, normalize};
use crate::report::{self as model, Rating, Report, Segment};

/// Which renderings to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Html,
    Md,
    Json,
}

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct ReportOptions {
    pub eval: PathBuf,
    pub out: PathBuf,
    pub train: Option<PathBuf>,
    pub latents: Vec<PathBuf>,
    pub ratings: Option<PathBuf>,
    pub segments: Option<PathBuf>,
    pub formats: Vec<Format>,
    pub pca_solver: pca::Solver,
    pub seed: u64,
    pub pause_threshold: f64,
    pub force: bool,
}

/// What `report` wrote.
#[derive(Debug, Clone, Serialize)]
pub struct ReportSummary {
    pub out: PathBuf,
    pub segments: usize,
    pub cells: usize,
    pub transfer_cells: Vec<String>,
    pub spearman: Vec<model::SpearmanRow>,
    pub pca_streams: Vec<String>,
    pub ratings: usize,
    pub files: Vec<String>,
    pub notes: Vec<String>,
}

/// Episodes read (and kept in memory) at a time; their segments are evaluated in parallel.
const BATCH: usize = 64;

fn training_coverage(train: &Path) -> Result<Coverage> {
    let m = if train.is_dir() {
        Dataset::at(train).manifest_path()
    } else {
        train.to_path_buf()
    };
    Ok(Manifest::read(&m)?.coverage)
}

/// The `[start, end)` ranges to evaluate per episode, checked against the episode lengths.
fn plan_segments(
    manifest: &Manifest,
    segments_csv: Option<&Path>,
    dataset: &Path,
) -> Result<Vec<(usize, usize, usize)>> {
    let from_csv = match segments_csv {
        Some(p) => Some((p, ratings::read_segments(p)?)),
        None => None,
    };
    let by_source: HashMap<String, &EpisodeEntry> = manifest
        .episodes
        .iter()
        .map(|e| (normalize(&e.source), e))
        .collect();
    let mut problems = Vec::new();
    if let Some((p, map)) = &from_csv {
        for (ep, rows) in map {
            if !by_source.contains_key(ep) {
                problems.push(format!(
                    "{}: line {}: episode {ep:?} is not in {}",
                    p.display(),
                    rows[0].0,
                    dataset.display()
                ));
            }
        }
    }
    let mut plan = Vec::new();
    for e in &manifest.episodes {
        let ranges: Vec<(Option<usize>, usize, usize)> = match from_csv
            .as_ref()
            .and_then(|(_, m)| m.get(&normalize(&e.source)))
        {
            Some(rows) => rows.iter().map(|(l, a, b)| (Some(*l), *a, *b)).collect(),
            None => match e.segment {
                Some([a, b]) => vec![(None, a, b)],
                None => vec![(None, 0, e.length)],
            },
        };
        for (line, a, b) in ranges {
            if b > e.length {
                let at = match (line, &from_csv) {
                    (Some(l), Some((p, _))) => format!("{}: line {l}", p.display()),
                    _ => format!(
                        "{}: episode {}",
                        Dataset::at(dataset).manifest_path().display(),
                        e.index
                    ),
                };
                problems.push(format!(
                    "{at}: segment [{a}, {b}) of {} ends past its {} frames",
                    e.source, e.length
                ));
                continue;
            }
            plan.push((e.index, a, b));
        }
    }
    if !problems.is_empty() {
        return Err(Error::Many {
            summary: format!("{} bad segment(s)", problems.len()),
            list: problems,
        });
    }
    Ok(plan)
}

fn to_f64(x: &[f32]) -> Vec<f64> {
    x.iter().map(|v| *v as f64).collect()
}

/// Read every planned segment's commanded and executed joints and compute its metrics.
fn evaluate_segments(
    manifest: &Manifest,
    demos: &Demos,
    plan: &[(usize, usize, usize)],
    params: MetricParams,
    notes: &mut Vec<String>,
) -> Result<Vec<Segment>> {
    let mut by_episode: BTreeMap<usize, Vec<(usize, usize)>> = BTreeMap::new();
    for &(e, a, b) in plan {
        by_episode.entry(e).or_default().push((a, b));
    }
    let entries: Vec<&EpisodeEntry> = manifest
        .episodes
        .iter()
        .filter(|e| by_episode.contains_key(&e.index))
        .collect();
    let progress = crate::progress::bar(entries.len() as u64, "report");
    let mut out = Vec::new();
    for batch in entries.chunks(BATCH) {
        let mut loaded = Vec::with_capacity(batch.len());
        for e in batch {
            let (act, ja) = demos.read_actions(e)?;
            let (qpos, jq) = demos.read_matrix(e, "obs/qpos")?;
            loaded.push((*e, to_f64(&act), ja, to_f64(&qpos), jq));
        }
        let segs: Vec<Vec<Option<Segment>>> = loaded
            .par_iter()
            .map(|(e, act, ja, qpos, jq)| {
                by_episode[&e.index]
                    .iter()
                    .map(|&(a, b)| {
                        if b - a < 4 {
                            return None;
                        }
                        let act = &act[a * ja..b * ja];
                        let q = &qpos[a * jq..b * jq];
                        let pa = ee_poses(act, *ja);
                        let pq = ee_poses(q, *jq);
                        Some(Segment {
                            episode_index: e.index,
                            source: e.source.clone(),
                            task: e.task.clone(),
                            mode: e.mode,
                            mode_scaler: e.mode_scaler,
                            start: a,
                            end: b,
                            commanded: metrics_with_poses(act, *ja, params, &pa),
                            executed: metrics_with_poses(q, *jq, params, &pq),
                            ee_path: pq.iter().map(|(_, p)| *p).collect(),
                        })
                    })
                    .collect()
            })
            .collect();
        for ((e, ..), list) in loaded.iter().zip(segs) {
            for (seg, range) in list.into_iter().zip(&by_episode[&e.index]) {
                match seg {
                    Some(s) => out.push(s),
                    None => notes.push(format!(
                        "{} segment [{}, {}) has fewer than 4 frames and is left out",
                        e.source, range.0, range.1
                    )),
                }
            }
        }
        progress.inc(batch.len() as u64);
        crate::interrupt::check()?;
    }
    progress.finish_and_clear();
    Ok(out)
}

fn pca_streams(
    o: &ReportOptions,
    known_tasks: &BTreeSet<String>,
    notes: &mut Vec<String>,
) -> Result<Vec<model::PcaStream>> {
    if o.latents.is_empty() {
        return Ok(Vec::new());
    }
    for f in &o.latents {
        crate::trainer::check_finished(f)?;
    }
    let lat = latents::read(&o.latents)?;
    let files = o
        .latents
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    if lat.train.len() < 2 {
        return Err(Error::input(
            &o.latents[0],
            "column source",
            format!(
                "{} row(s) with source = \"train\" in {files}; the PCA is fitted on the train rows and needs at least 2",
                lat.train.len()
            ),
        ));
    }
    let mut unknown: BTreeSet<&str> = BTreeSet::new();
    for l in lat.train.iter().chain(&lat.rollout) {
        if !known_tasks.contains(&l.task) {
            unknown.insert(&l.task);
        }
    }
    if !unknown.is_empty() {
        notes.push(format!(
            "latents name task(s) {:?} that are in neither the rollouts nor the training data; their points are plotted but have no overlay panel",
            unknown
        ));
    }
    if lat.rollout.is_empty() {
        notes.push("latents have no rollout rows: only the training distribution is shown".into());
    }
    let mut out = Vec::new();
    for st in &lat.streams {
        let opt = pca::Options {
            solver: o.pca_solver,
            seed: o.seed,
            ..pca::Options::default()
        };
        let labels = (&lat.train[..], &lat.rollout[..]);
        let r = match (&st.train, &st.rollout) {
            (Rows::F32(t), Rows::F32(r)) => {
                model::pca_stream(&st.name, st.dim, (t, labels.0), (r, labels.1), opt)
            }
            (Rows::F64(t), Rows::F64(r)) => {
                model::pca_stream(&st.name, st.dim, (t, labels.0), (r, labels.1), opt)
            }
            _ => unreachable!("a stream has one precision"),
        };
        let (stream, _) = r.map_err(|why| {
            Error::input(
                &o.latents[0],
                format!("column {}", st.name),
                format!("PCA: {why}"),
            )
        })?;
        out.push(stream);
    }
    Ok(out)
}

fn rating_inputs(
    path: &Path,
    manifest: &Manifest,
    cells: &[model::Cell],
    notes: &mut Vec<String>,
) -> Result<Vec<Rating>> {
    let rows = ratings::read_ratings(path)?;
    let by_source: HashMap<String, &EpisodeEntry> = manifest
        .episodes
        .iter()
        .map(|e| (normalize(&e.source), e))
        .collect();
    let mut unknown = Vec::new();
    let mut out = Vec::new();
    for r in rows {
        match by_source.get(&r.rollout) {
            Some(e) => out.push(Rating {
                task: e.task.clone(),
                mode_scaler: e.mode_scaler,
                style_adhesion: r.style_adhesion,
                task_completion: r.task_completion,
            }),
            None => unknown.push(format!("{} (line {})", r.rollout, r.line)),
        }
    }
    if !unknown.is_empty() {
        notes.push(format!(
            "{}: {} rating(s) name rollouts that are not in the evaluation dataset and are left out: {}",
            path.display(),
            unknown.len(),
            unknown.join(", ")
        ));
    }
    let rated: BTreeSet<(String, u64)> = out
        .iter()
        .map(|r| (r.task.clone(), r.mode_scaler.to_bits()))
        .collect();
    for c in cells {
        if !rated.contains(&(c.task.clone(), c.mode_scaler.to_bits())) {
            notes.push(format!(
                "cell {} s={} has no ratings",
                c.task,
                trim_float(c.mode_scaler)
            ));
        }
    }
    Ok(out)
}

/// Build the report and write it under `o.out`.
pub fn run(o: &ReportOptions) -> Result<ReportSummary> {
    if o.formats.is_empty() {
        return Err(Error::Usage(
            "--formats needs at least one of html, md, json".into(),
        ));
    }
    let mut notes = Vec::new();
    let coverage = o.train.as_deref().map(training_coverage).transpose()?;
    let (manifest, demos) = Dataset::at(&o.eval).open_demos()?;
    let plan = plan_segments(&manifest, o.segments.as_deref(), &o.eval)?;
    let params = MetricParams {
        fps: manifest.fps,
        pause_threshold: o.pause_threshold,
    };
    let segments = evaluate_segments(&manifest, &demos, &plan, params, &mut notes)?;
    if segments.is_empty() {
        return Err(Error::input(
            &o.eval,
            "episodes",
            "no segment to evaluate (every segment is shorter than 4 frames, or the dataset is empty)",
        ));
    }
    let tasks: Vec<String> = segments
        .iter()
        .map(|s| s.task.clone())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let mut scalers: Vec<f64> = segments.iter().map(|s| s.mode_scaler).collect();
    scalers.sort_by(f64::total_cmp);
    scalers.dedup();
    if let Some(c) = &coverage {
        for t in &tasks {
            if !c.matrix.contains_key(t) {
                notes.push(format!(
                    "task {t} has no training demonstrations at all: every cell of it is a transfer cell"
                ));
            }
        }
    }
    let cells = model::cells(&segments, coverage.as_ref(), &mut notes);
    let spearman = model::spearman_table(&segments, &tasks, &mut notes);
    let mut known: BTreeSet<String> = tasks.iter().cloned().collect();
    if let Some(c) = &coverage {
        known.extend(c.matrix.keys().cloned());
    }
    let pca = pca_streams(o, &known, &mut notes)?;
    let (ratings, style_monotonic) = match &o.ratings {
        Some(p) => {
            let rs = rating_inputs(p, &manifest, &cells, &mut notes)?;
            model::rating_cells(&rs)
        }
        None => (Vec::new(), Vec::new()),
    };
    let report = Report {
        schema_version: model::REPORT_SCHEMA_VERSION,
        tool_version: env!("CARGO_PKG_VERSION").into(),
        eval_dataset: o.eval.display().to_string(),
        train_dataset: o.train.as_ref().map(|p| p.display().to_string()),
        fps: manifest.fps,
        tasks,
        scalers,
        segments: segments.len(),
        training_coverage: coverage,
        cells,
        spearman,
        pca,
        ratings,
        style_monotonic,
        notes,
    };
    let want = |f: Format| o.formats.contains(&f);
    let figs = if want(Format::Html) || want(Format::Md) {
        crate::report::build::all(&report, &segments)
            .map_err(|why| Error::input(&o.out, "figures", why))?
    } else {
        Vec::new()
    };
    let staged = StagedDir::begin(&o.out, o.force)?;
    let dir = staged.path().to_path_buf();
    let mut files = Vec::new();
    let mut write = |rel: String, bytes: &[u8]| -> Result<()> {
        let p = dir.join(&rel);
        std::fs::write(&p, bytes).at(&p)?;
        files.push(rel);
        Ok(())
    };
    if !figs.is_empty() {
        let fdir = dir.join("figures");
        std::fs::create_dir_all(&fdir).at(&fdir)?;
        for (_, f) in &figs {
            write(format!("figures/{}.svg", f.name), f.svg.as_bytes())?;
            write(format!("figures/{}.png", f.name), &f.png)?;
        }
    }
    if want(Format::Html) {
        let html = crate::report::render::html(&report, &figs)
            .map_err(|why| Error::input(&o.out, "index.html", why))?;
        write("index.html".into(), html.as_bytes())?;
    }
    if want(Format::Md) {
        let md = crate::report::render::markdown(&report, &figs)
            .map_err(|why| Error::input(&o.out, "report.md", why))?;
        write("report.md".into(), md.as_bytes())?;
    }
    if want(Format::Json) {
        let json = serde_json::to_string_pretty(&report).expect("json") + "\n";
        write("report.json".into(), json.as_bytes())?;
    }
    staged.commit()?;
    Ok(ReportSummary {
        out: o.out.clone(),
        segments: report.segments,
        cells: report.cells.len(),
        transfer_cells: report
            .cells
            .iter()
            .filter(|c| c.transfer)
            .map(|c| format!("{} s={}", c.task, trim_float(c.mode_scaler)))
            .collect(),
        spearman: report.spearman,
        pca_streams: report.pca.iter().map(|p| p.stream.clone()).collect(),
        ratings: report.ratings.iter().map(|c| c.n).sum(),
        files,
        notes: report.notes,
    })
}
