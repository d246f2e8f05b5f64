//! HTML and Markdown renderings of a [`Report`], through minijinja templates
//! (`src/report/templates/`): the numbers are formatted here once, into a view both templates
//! share; the HTML template auto-escapes everything but the inline SVG figures.

use minijinja::Environment;
use serde::Serialize;

use super::figures::{Figure, trim_float};
use super::{CELL_METRICS, Report};
use crate::error::Invalid;

const HTML: &str = include_str!("templates/report.html.j2");
const MD: &str = include_str!("templates/report.md.j2");

/// A number for display: NaN as `n/a`, otherwise 4 significant digits.
pub fn num(v: f64) -> String {
    if v.is_nan() {
        return "n/a".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e4).contains(&a) {
        format!("{v:.3e}")
    } else {
        let digits = (3 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.digits$}")
    }
}

/// A mean and its SEM as papers print them: the SEM to one significant digit and the mean to
/// the same decimal place (`0.686 ± 0.002`, `12 ± 3`); without a usable SEM, the mean alone or
/// both at 4 significant digits.
fn pm(mean: f64, sem: f64) -> String {
    if sem.is_nan() {
        return num(mean);
    }
    if !(mean.is_finite() && sem.is_finite()) || sem < 1e-9 || mean.abs() >= 1e6 {
        return format!("{} ± {}", num(mean), num(sem));
    }
    let d = (-sem.log10().floor()).clamp(0.0, 9.0) as usize;
    let (m, s) = (format!("{mean:.d$}"), format!("{sem:.d$}"));
    // -0.000 reads as a sign the data do not have
    let m = if m
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        m.trim_start_matches('-').to_string()
    } else {
        m
    };
    format!("{m} ± {s}")
}

fn p_value(p: f64) -> String {
    if p.is_nan() {
        "n/a".into()
    } else if p == 0.0 {
        "0".into()
    } else if p < 1e-3 {
        format!("{p:.2e}")
    } else {
        format!("{p:.4}")
    }
}

#[derive(Serialize)]
struct CellRow {
    task: String,
    s: String,
    mode: String,
    n: usize,
    transfer: bool,
    values: Vec<String>,
}

#[derive(Serialize)]
struct SpRow {
    task: String,
    metric: String,
    rho: String,
    p: String,
    n: usize,
    negative: bool,
    note: String,
}

#[derive(Serialize)]
struct PcaView {
    stream: String,
    dim: usize,
    n_train: usize,
    n_rollout: usize,
    solver: String,
    evr: String,
}

#[derive(Serialize)]
struct RatingRow {
    task: String,
    s: String,
    n: usize,
    style: String,
    completion: String,
}

#[derive(Serialize)]
struct MonoRow {
    task: String,
    direction: String,
    means: String,
}

#[derive(Serialize)]
struct CompletionRow {
    task: String,
    s: String,
    n: usize,
    transfer: bool,
    completion: String,
    success: String,
}

#[derive(Serialize)]
struct FigView<'a> {
    section: &'a str,
    name: &'a str,
    title: &'a str,
    caption: &'a str,
    svg: &'a str,
}

#[derive(Serialize)]
struct View<'a> {
    r: &'a Report,
    metric_names: &'static [&'static str],
    cells: Vec<CellRow>,
    spearman: Vec<SpRow>,
    pca: Vec<PcaView>,
    ratings: Vec<RatingRow>,
    mono: Vec<MonoRow>,
    completion: Vec<CompletionRow>,
    figures: Vec<FigView<'a>>,
    training: Option<Vec<String>>,
    scalers: Vec<String>,
}

fn view<'a>(r: &'a Report, figures: &'a [(String, Figure)]) -> View<'a> {
    let figs: Vec<FigView> = figures
        .iter()
        .map(|(section, f)| FigView {
            section,
            name: &f.name,
            title: &f.title,
            caption: &f.caption,
            svg: &f.svg,
        })
        .collect();
    let training = r.training_coverage.as_ref().map(|c| {
        c.matrix
            .iter()
            .map(|(t, m)| {
                let cells: Vec<String> = m.iter().map(|(k, n)| format!("{k}: {n}")).collect();
                format!("{t} ({})", cells.join(", "))
            })
            .collect::<Vec<_>>()
    });
    View {
        r,
        metric_names: &CELL_METRICS,
        cells: r.cells.iter().map(cell_row).collect(),
        spearman: r.spearman.iter().map(spearman_row).collect(),
        pca: r.pca.iter().map(pca_view).collect(),
        ratings: r.ratings.iter().map(rating_row).collect(),
        mono: r.style_monotonic.iter().map(mono_row).collect(),
        completion: r.completion.iter().map(completion_row).collect(),
        figures: figs,
        training,
        scalers: r.scalers.iter().map(|s| trim_float(*s)).collect(),
    }
}

fn cell_row(c: &super::Cell) -> CellRow {
    CellRow {
        task: c.task.clone(),
        s: trim_float(c.mode_scaler),
        mode: c
            .mode
            .map(|m| m.as_str().to_string())
            .unwrap_or_else(|| "–".into()),
        n: c.n,
        transfer: c.transfer,
        values: CELL_METRICS
            .iter()
            .map(|m| {
                c.metrics
                    .get(*m)
                    .map(|v| pm(v.mean, v.sem))
                    .unwrap_or_default()
            })
            .collect(),
    }
}

fn spearman_row(s: &super::SpearmanRow) -> SpRow {
    SpRow {
        task: s.task.clone(),
        metric: s.metric.clone(),
        rho: num(s.stat.rho),
        p: p_value(s.stat.p),
        n: s.stat.n,
        negative: s.stat.rho < 0.0,
        note: s.stat.note.clone().unwrap_or_default(),
    }
}

fn pca_view(p: &super::PcaStream) -> PcaView {
    PcaView {
        stream: p.stream.clone(),
        dim: p.dim,
        n_train: p.n_train,
        n_rollout: p.n_rollout,
        solver: format!("{:?}", p.solver).to_lowercase(),
        evr: p
            .explained_variance_ratio
            .iter()
            .map(|v| format!("{:.2}%", 100.0 * v))
            .collect::<Vec<_>>()
            .join(", "),
    }
}

fn rating_row(c: &super::RatingCell) -> RatingRow {
    RatingRow {
        task: c.task.clone(),
        s: trim_float(c.mode_scaler),
        n: c.n,
        style: pm(c.style_adhesion.mean, c.style_adhesion.sem),
        completion: pm(c.task_completion.mean, c.task_completion.sem),
    }
}

fn completion_row(c: &super::CompletionCell) -> CompletionRow {
    CompletionRow {
        task: c.task.clone(),
        s: trim_float(c.mode_scaler),
        n: c.n,
        transfer: c.transfer,
        completion: pm(c.completion.mean, c.completion.sem),
        success: format!("{:.2}", c.success_rate),
    }
}

fn mono_row(m: &super::Monotonic) -> MonoRow {
    MonoRow {
        task: m.task.clone(),
        direction: m.direction.clone(),
        means: m
            .scalers
            .iter()
            .zip(&m.means)
            .map(|(s, v)| format!("s={}: {}", trim_float(*s), num(*v)))
            .collect::<Vec<_>>()
            .join(", "),
    }
}

fn env() -> Environment<'static> {
    let mut env = Environment::new();
    env.add_template("report.html", HTML)
        .expect("HTML template parses");
    env.add_template("report.md", MD)
        .expect("Markdown template parses");
    env
}

/// `index.html`: one self-contained page, figures inline.
pub fn html(r: &Report, figures: &[(String, Figure)]) -> Result<String, Invalid> {
    let env = env();
    let t = env.get_template("report.html").map_err(|e| e.to_string())?;
    t.render(minijinja::value::Serde(view(r, figures)))
        .map_err(|e| format!("rendering index.html: {e}").into())
}

/// `report.md`: tables, and links to `figures/*.svg`.
pub fn markdown(r: &Report, figures: &[(String, Figure)]) -> Result<String, Invalid> {
    let env = env();
    let t = env.get_template("report.md").map_err(|e| e.to_string())?;
    t.render(minijinja::value::Serde(view(r, figures)))
        .map_err(|e| format!("rendering report.md: {e}").into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn number_formatting() {
        assert_eq!(num(f64::NAN), "n/a");
        assert_eq!(num(0.123456), "0.1235");
        assert_eq!(num(12.3456), "12.35");
        assert_eq!(num(-1.5e-5), "-1.500e-5");
        assert_eq!(p_value(3e-7), "3.00e-7");
        assert_eq!(pm(0.68552, 0.002247), "0.686 ± 0.002");
        assert_eq!(pm(12.3, 2.7), "12 ± 3");
        assert_eq!(pm(0.5, 0.05), "0.50 ± 0.05");
        assert_eq!(pm(-0.0001, 0.02), "0.00 ± 0.02");
        assert_eq!(pm(0.3, 0.0), "0.3000 ± 0");
        assert_eq!(pm(0.3, f64::NAN), "0.3000");
    }
}
