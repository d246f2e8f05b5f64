//! The report built and written: an ingested set of rollouts (+ the training dataset's
//! coverage, latents, ratings) → `DIR/index.html`, `report.md`, `report.json` and `figures/`.
//! The sections come from `segments`, `projections` and `ratings`, the numbers from
//! `crate::analysis`; this file runs them in order and commits the directory.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::figures::trim_float;
use super::ratings;
use super::{self as model, Report};
use crate::analysis::pca;
use crate::dataset::Dataset;
use crate::error::{Error, IoContext, Result};
use crate::features::metrics::MetricParams;
use crate::fsutil::StagedDir;
use crate::manifest::{Coverage, Manifest};

/// Which renderings to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Html,
    Md,
    Json,
}

/// Options of [`run`]: the `momo-data report` options (the doc comments are the `--help` text).
#[derive(Debug, Clone, clap::Args)]
pub struct ReportOptions {
    /// The ingested rollouts to evaluate (a dataset directory).
    #[arg(value_name = "EVAL_DATASET")]
    pub eval_dataset: PathBuf,
    /// Output directory (must not exist unless --force).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The training dataset (directory or its momo.json): its coverage marks transfer cells.
    #[arg(long, value_name = "DATASET")]
    pub train: Option<PathBuf>,
    /// Latents Parquet file(s) from the trainer; PCA per stream, fitted on the train rows.
    #[arg(long, value_name = "FILE", num_args = 1..)]
    pub latents: Vec<PathBuf>,
    /// Human ratings CSV: rater,rollout,style_adhesion,task_completion.
    #[arg(long, value_name = "CSV")]
    pub ratings: Option<PathBuf>,
    /// The simulation's rollouts.parquet (`momo-data rollout`): task completion per cell.
    #[arg(long, value_name = "FILE")]
    pub rollouts: Option<PathBuf>,
    /// Evaluation segments CSV: episode,segment_start,segment_end (overrides the annotations').
    #[arg(long, value_name = "CSV")]
    pub segments: Option<PathBuf>,
    /// Renderings to write.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "html,md,json"
    )]
    pub formats: Vec<Format>,
    /// PCA solver: exact up to 1000 features (or rows), randomized above, unless forced.
    #[arg(long, value_enum, default_value_t = pca::Solver::Auto)]
    pub pca_solver: pca::Solver,
    /// Seed of the randomized PCA's starting subspace.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Joint speed (rad/s) below which a step counts as a pause.
    #[arg(long, default_value_t = 0.05)]
    pub pause_threshold: f64,
    /// Replace an existing output directory.
    #[arg(long)]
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

fn training_coverage(train: &Path) -> Result<Coverage> {
    let m = if train.is_dir() {
        Dataset::at(train).manifest_path()
    } else {
        train.to_path_buf()
    };
    Ok(Manifest::read(&m)?.coverage)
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
    let (manifest, demos) = Dataset::at(&o.eval_dataset).open_demos()?;
    let plan = super::segments::plan(&manifest, o.segments.as_deref(), &o.eval_dataset)?;
    let params = MetricParams {
        fps: manifest.fps,
        pause_threshold: o.pause_threshold,
    };
    let segments = super::segments::evaluate(&manifest, &demos, &plan, params, &mut notes)?;
    if segments.is_empty() {
        return Err(Error::input(
            &o.eval_dataset,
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
    let pca = super::projections::streams(&o.latents, o.pca_solver, o.seed, &known, &mut notes)?;
    let (ratings, style_monotonic) = match &o.ratings {
        Some(p) => {
            let rs = ratings::rating_inputs(p, &manifest, &cells, &mut notes)?;
            model::rating_cells(&rs)
        }
        None => (Vec::new(), Vec::new()),
    };
    let completion = match &o.rollouts {
        Some(p) => model::completion_cells(&crate::sim::rollouts::read(p)?, &cells, &mut notes),
        None => Vec::new(),
    };
    let report = Report {
        schema_version: model::REPORT_SCHEMA_VERSION,
        tool_version: env!("CARGO_PKG_VERSION").into(),
        eval_dataset: o.eval_dataset.display().to_string(),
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
        completion,
        notes,
    };
    let want = |f: Format| o.formats.contains(&f);
    let figs = if want(Format::Html) || want(Format::Md) {
        super::build::all(&report, &segments).map_err(|why| Error::input(&o.out, "figures", why))?
    } else {
        Vec::new()
    };
    let files = write_files(o, &report, &figs)?;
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

/// Write the renderings `o.formats` asks for (and their figures) into a staged `o.out`, then
/// commit it; returns the files written, relative to it.
fn write_files(
    o: &ReportOptions,
    report: &Report,
    figs: &[(String, super::figures::Figure)],
) -> Result<Vec<String>> {
    let want = |f: Format| o.formats.contains(&f);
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
        for (_, f) in figs {
            write(format!("figures/{}.svg", f.name), f.svg.as_bytes())?;
            write(format!("figures/{}.png", f.name), &f.png)?;
        }
    }
    if want(Format::Html) {
        let html = super::render::html(report, figs)
            .map_err(|why| Error::input(&o.out, "index.html", why))?;
        write("index.html".into(), html.as_bytes())?;
    }
    if want(Format::Md) {
        let md = super::render::markdown(report, figs)
            .map_err(|why| Error::input(&o.out, "report.md", why))?;
        write("report.md".into(), md.as_bytes())?;
    }
    if want(Format::Json) {
        let json = serde_json::to_string_pretty(report).expect("json") + "\n";
        write("report.json".into(), json.as_bytes())?;
    }
    staged.commit()?;
    Ok(files)
}
