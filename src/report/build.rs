//! The report's figures, chosen and built from the report model (`Report` and its segments):
//! per-metric bar panels, Spearman scatter, transfer cells, PCA maps and trajectories, each
//! with the file stem it is saved under. Drawing is `figures`; this module says what to draw.

use super::figures::{self, *};
use super::{self as model, Report, Segment};
use crate::error::Invalid;

/// A file-name stem for a task: the name itself when it is made of `[A-Za-z0-9_-]`, otherwise
/// the name with other characters as `_` plus 8 hex digits of its SHA-256, so that two names
/// (`a.b`, `a_b`) never write the same figure.
pub fn file_stem(s: &str) -> String {
    let plain: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if plain == s {
        plain
    } else {
        format!(
            "{plain}-{}",
            &crate::fsutil::sha256_bytes(s.as_bytes())[..8]
        )
    }
}

/// Every figure of the report with the section it belongs to, in the order the report shows
/// them: cells, PCA maps, ratings, trajectories.
pub fn all(
    r: &Report,
    segments: &[Segment],
) -> std::result::Result<Vec<(String, Figure)>, Invalid> {
    let mut figs = cells(r)?;
    figs.extend(projections(r)?);
    figs.extend(ratings(r)?);
    figs.extend(completion(r)?);
    figs.extend(trajectories(r, segments)?);
    Ok(figs)
}

/// The per-metric bar panels of the cells, commanded and executed.
fn cells(r: &Report) -> std::result::Result<Vec<(String, Figure)>, Invalid> {
    let mut figs = Vec::new();
    let task_idx = |t: &str| r.tasks.iter().position(|x| x == t).unwrap_or(0);
    let bar_panel = |metric: &str, title: &str, unit: &str| BarPanel {
        title: title.into(),
        y_label: unit.into(),
        bars: r
            .cells
            .iter()
            .map(|c| {
                let m = c.metrics[metric];
                Bar {
                    group: task_idx(&c.task),
                    scaler: c.mode_scaler,
                    mean: m.mean,
                    sem: m.sem,
                    hatched: c.transfer,
                }
            })
            .collect(),
        y_range: None,
    };
    let hatch_legend = r.cells.iter().any(|c| c.transfer);
    for (name, title, metrics) in [
        (
            "metrics_commanded",
            "Commanded-action dynamics per task and scaler",
            ["speed_mean", "accel_mean", "pitch_mean"],
        ),
        (
            "metrics_executed",
            "Executed-joint dynamics per task and scaler",
            ["qpos_speed_mean", "qpos_accel_mean", "qpos_pitch_mean"],
        ),
    ] {
        let bars = Bars {
            groups: r.tasks.clone(),
            scalers: r.scalers.clone(),
            panels: vec![
                bar_panel(metrics[0], "joint speed", "rad/s"),
                bar_panel(metrics[1], "joint acceleration", "rad/s²"),
                bar_panel(metrics[2], "approach pitch", "degrees"),
            ],
            hatch_legend,
        };
        figs.push((
            "cells".to_string(),
            figures::render(
                name,
                title,
                "Mean ± SEM over segments; hatched bars are transfer cells.".into(),
                &bars,
            )?,
        ));
    }
    Ok(figs)
}

/// Each PCA stream's maps: by task, by scaler, and each task's rollouts over the training points.
fn projections(r: &Report) -> std::result::Result<Vec<(String, Figure)>, Invalid> {
    let mut figs = Vec::new();
    let task_idx = |t: &str| r.tasks.iter().position(|x| x == t).unwrap_or(0);
    for p in &r.pca {
        let pt = |q: &model::PcaPoint, color| Point {
            x: q.pc1,
            y: q.pc2,
            color,
            emphasis: q.source == "rollout",
        };
        let by_task = ScatterPanel {
            title: format!("{} coloured by task", p.stream),
            points: p
                .points
                .iter()
                .map(|q| pt(q, task_color(task_idx(&q.task))))
                .collect(),
            legend: r
                .tasks
                .iter()
                .enumerate()
                .map(|(i, t)| (t.clone(), task_color(i)))
                .collect(),
        };
        let mut scalers: Vec<f64> = p.points.iter().map(|q| q.mode_scaler).collect();
        scalers.sort_by(f64::total_cmp);
        scalers.dedup();
        let s_legend: Vec<(String, plotters::style::RGBColor)> = if scalers.len() <= 8 {
            scalers
                .iter()
                .map(|s| (format!("s={}", trim_float(*s)), scaler_color(*s)))
                .collect()
        } else {
            vec![
                ("s=0".into(), scaler_color(0.0)),
                ("s=1".into(), scaler_color(1.0)),
            ]
        };
        let by_s = ScatterPanel {
            title: format!("{} coloured by s", p.stream),
            points: p
                .points
                .iter()
                .map(|q| pt(q, scaler_color(q.mode_scaler)))
                .collect(),
            legend: s_legend.clone(),
        };
        let ev = &p.explained_variance_ratio;
        let (xl, yl) = (
            format!("PC1 ({:.1}%)", 100.0 * ev[0]),
            format!(
                "PC2 ({:.1}%)",
                100.0 * ev.get(1).copied().unwrap_or(f64::NAN)
            ),
        );
        let scatter = Scatter {
            panels: vec![by_task, by_s],
            columns: 2,
            x_label: xl.clone(),
            y_label: yl.clone(),
            panel_size: (520, 440),
        };
        let sub = if p.points.len() > figures::MAX_SCATTER_POINTS {
            format!(
                " The plot shows an evenly strided subset of the {} points; report.json has all.",
                p.points.len()
            )
        } else {
            String::new()
        };
        figs.push((
            "pca".into(),
            figures::render(
                &format!("pca_{}", p.stream),
                &format!(
                    "PCA of {} ({} train, {} rollout rows)",
                    p.stream, p.n_train, p.n_rollout
                ),
                format!("Small dots: training latents; outlined dots: rollouts.{sub}"),
                &scatter,
            )?,
        ));
        if p.n_rollout > 0
            && let Some(f) = rollout_overlay(r, p, &s_legend, xl, yl)?
        {
            figs.push(("pca".into(), f));
        }
    }
    Ok(figs)
}

/// Per task, its rollouts over the training distribution of stream `p` (none when no task has
/// rollouts in it).
fn rollout_overlay(
    r: &Report,
    p: &model::PcaStream,
    s_legend: &[(String, plotters::style::RGBColor)],
    xl: String,
    yl: String,
) -> std::result::Result<Option<Figure>, Invalid> {
    let pt = |q: &model::PcaPoint, color| Point {
        x: q.pc1,
        y: q.pc2,
        color,
        emphasis: q.source == "rollout",
    };
    // the background is a density: an evenly strided subset is enough, per panel
    let n_train = p.points.iter().filter(|q| q.source == "train").count();
    let step = n_train.div_ceil(OVERLAY_BACKGROUND_POINTS).max(1);
    let background: Vec<Point> = p
        .points
        .iter()
        .filter(|q| q.source == "train")
        .step_by(step)
        .map(|q| Point {
            x: q.pc1,
            y: q.pc2,
            color: RGBA_GREY,
            emphasis: false,
        })
        .collect();
    let panels: Vec<ScatterPanel> = r
        .tasks
        .iter()
        .filter(|t| {
            p.points
                .iter()
                .any(|q| q.source == "rollout" && &q.task == *t)
        })
        .map(|t| {
            let mut pts = background.clone();
            pts.extend(
                p.points
                    .iter()
                    .filter(|q| q.source == "rollout" && &q.task == t)
                    .map(|q| pt(q, scaler_color(q.mode_scaler))),
            );
            ScatterPanel {
                title: format!("{t} rollouts"),
                points: pts,
                legend: s_legend.to_vec(),
            }
        })
        .collect();
    if panels.is_empty() {
        return Ok(None);
    }
    let overlay = Scatter {
        columns: 3,
        panels,
        x_label: xl,
        y_label: yl,
        panel_size: (380, 340),
    };
    figures::render(
                &format!("pca_{}_rollouts", p.stream),
                &format!(
                    "{} rollouts per task on the training distribution",
                    p.stream
                ),
                format!(
                    "Grey: the training latents (at most {OVERLAY_BACKGROUND_POINTS}, evenly strided); coloured by s: the task's rollouts."
                ),
                &overlay,
            )
            .map(Some)
}

/// The human ratings' bar panels (none without ratings).
fn ratings(r: &Report) -> std::result::Result<Vec<(String, Figure)>, Invalid> {
    let mut figs = Vec::new();
    let task_idx = |t: &str| r.tasks.iter().position(|x| x == t).unwrap_or(0);
    let hatch_legend = r.cells.iter().any(|c| c.transfer);
    if !r.ratings.is_empty() {
        let panel = |title: &str, f: &dyn Fn(&model::RatingCell) -> (f64, f64)| BarPanel {
            title: title.into(),
            y_label: "score (0–10)".into(),
            bars: r
                .ratings
                .iter()
                .map(|c| {
                    let (mean, sem) = f(c);
                    let transfer = r
                        .cells
                        .iter()
                        .any(|x| x.task == c.task && x.mode_scaler == c.mode_scaler && x.transfer);
                    Bar {
                        group: task_idx(&c.task),
                        scaler: c.mode_scaler,
                        mean,
                        sem,
                        hatched: transfer,
                    }
                })
                .collect(),
            y_range: Some((0.0, 10.0)),
        };
        let bars = Bars {
            groups: r.tasks.clone(),
            scalers: r.scalers.clone(),
            panels: vec![
                panel("style adhesion", &|c| {
                    (c.style_adhesion.mean, c.style_adhesion.sem)
                }),
                panel("task completion", &|c| {
                    (c.task_completion.mean, c.task_completion.sem)
                }),
            ],
            hatch_legend,
        };
        figs.push((
            "ratings".into(),
            figures::render(
                "ratings",
                "Human ratings per task and scaler",
                "Mean ± SEM over raters and rollouts.".into(),
                &bars,
            )?,
        ));
    }
    Ok(figs)
}

/// Task completion of the simulated rollouts per task and scaler (none without `--rollouts`).
fn completion(r: &Report) -> std::result::Result<Vec<(String, Figure)>, Invalid> {
    if r.completion.is_empty() {
        return Ok(Vec::new());
    }
    let task_idx = |t: &str| r.tasks.iter().position(|x| x == t).unwrap_or(0);
    let panel = |title: &str, f: &dyn Fn(&model::CompletionCell) -> (f64, f64)| BarPanel {
        title: title.into(),
        y_label: "fraction".into(),
        bars: r
            .completion
            .iter()
            .map(|c| {
                let (mean, sem) = f(c);
                Bar {
                    group: task_idx(&c.task),
                    scaler: c.mode_scaler,
                    mean,
                    sem,
                    hatched: c.transfer,
                }
            })
            .collect(),
        y_range: Some((0.0, 1.0)),
    };
    let bars = Bars {
        groups: r.tasks.clone(),
        scalers: r.scalers.clone(),
        panels: vec![
            panel("key poses reached", &|c| {
                (c.completion.mean, c.completion.sem)
            }),
            panel("success rate", &|c| (c.success_rate, 0.0)),
        ],
        hatch_legend: r.completion.iter().any(|c| c.transfer),
    };
    Ok(vec![(
        "completion".into(),
        figures::render(
            "completion",
            "Task completion in simulation per task and scaler",
            "Fraction of the task's key poses reached in order (mean ± SEM over rollouts) and the fraction of rollouts that reached all of them.".into(),
            &bars,
        )?,
    )])
}

/// Each task's end-effector paths per scaler, coloured by speed.
fn trajectories(
    r: &Report,
    segments: &[Segment],
) -> std::result::Result<Vec<(String, Figure)>, Invalid> {
    let mut figs = Vec::new();
    for task in &r.tasks {
        let panels: Vec<(String, Vec<figures::Path2>)> = r
            .scalers
            .iter()
            .filter_map(|s| {
                let paths: Vec<figures::Path2> = segments
                    .iter()
                    .filter(|g| &g.task == task && g.mode_scaler == *s)
                    .map(|g| {
                        let p = &g.ee_path;
                        // speeds at the full rate, drawn at most TRAJECTORY_POINTS per path
                        let step = p.len().div_ceil(TRAJECTORY_POINTS).max(1);
                        (0..p.len())
                            .step_by(step)
                            .map(|t| {
                                let (a, b) = if t == 0 {
                                    (0, 1.min(p.len() - 1))
                                } else {
                                    (t - 1, t)
                                };
                                let d = ((p[b][0] - p[a][0]).powi(2)
                                    + (p[b][1] - p[a][1]).powi(2)
                                    + (p[b][2] - p[a][2]).powi(2))
                                .sqrt();
                                (p[t][0], p[t][1], d * r.fps)
                            })
                            .collect()
                    })
                    .collect();
                (!paths.is_empty()).then(|| (format!("{task}, s={}", trim_float(*s)), paths))
            })
            .collect();
        if panels.is_empty() {
            continue;
        }
        figs.push((
            "trajectories".into(),
            figures::render(
                &format!("trajectories_{}", file_stem(task)),
                &format!("{task}: end-effector paths per scaler"),
                "Top view (x–y, metres, robot base frame), coloured by end-effector speed.".into(),
                &Trajectories { panels },
            )?,
        ));
    }
    Ok(figs)
}

/// Training points drawn behind each task's rollouts in the overlay panels.
const OVERLAY_BACKGROUND_POINTS: usize = 3000;
/// Points drawn per end-effector path.
const TRAJECTORY_POINTS: usize = 300;

const RGBA_GREY: plotters::style::RGBColor = plotters::style::RGBColor(190, 190, 190);
