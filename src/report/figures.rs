//! The report's figures, drawn once per backend with plotters: SVG (inlined in `index.html`,
//! saved as `figures/*.svg`) and PNG (`figures/*.png`, text drawn with the bundled DejaVu Sans
//! through ab_glyph, so no system font library is needed). Every figure is a [`Plot`]; the
//! same drawing code serves both backends.

use std::sync::Once;

use crate::error::Invalid;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

/// The bundled font for bitmap text (DejaVu Sans; licence in `assets/fonts/`).
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static FONT_INIT: Once = Once::new();

/// Above this many points a scatter plot draws an evenly strided subset (the JSON keeps all).
pub const MAX_SCATTER_POINTS: usize = 20_000;

/// Speeds are coloured on [0, this] m/s; faster is clipped.
pub const SPEED_CLIP: f64 = 0.5;

/// A rendered figure.
#[derive(Debug, Clone)]
pub struct Figure {
    /// File stem under `figures/`.
    pub name: String,
    pub title: String,
    pub caption: String,
    pub svg: String,
    pub png: Vec<u8>,
}

/// Something drawable on any plotters backend.
pub trait Plot {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), Invalid>;
}

fn fe<E: std::fmt::Debug>(e: E) -> String {
    format!("drawing failed: {e:?}")
}

/// Draw `plot` as SVG and PNG.
pub fn render(
    name: &str,
    title: &str,
    caption: String,
    plot: &impl Plot,
) -> Result<Figure, Invalid> {
    FONT_INIT.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
    let (w, h) = plot.size();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(fe)?;
        plot.draw(&root)?;
        root.present().map_err(fe)?;
    }
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(fe)?;
        plot.draw(&root)?;
        root.present().map_err(fe)?;
    }
    Ok(Figure {
        name: name.into(),
        title: title.into(),
        caption,
        svg,
        png: crate::imaging::encode_png(&buf, h as usize, w as usize),
    })
}

const TAB10: [(u8, u8, u8); 10] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
];

/// Colour of the i-th task.
pub fn task_color(i: usize) -> RGBColor {
    let (r, g, b) = TAB10[i % TAB10.len()];
    RGBColor(r, g, b)
}

fn ramp(anchors: &[(u8, u8, u8)], t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (anchors.len() - 1) as f64;
    let i = (x.floor() as usize).min(anchors.len() - 2);
    let f = x - i as f64;
    let (a, b) = (anchors[i], anchors[i + 1]);
    let mix = |p: u8, q: u8| (p as f64 + (q as f64 - p as f64) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Colour of a scaler s ∈ [0, 1], the paper's: Mode B (low s) yellow, interpolated green,
/// Mode A (high s) blue.
pub fn scaler_color(s: f64) -> RGBColor {
    ramp(&[(236, 184, 24), (64, 168, 84), (40, 92, 196)], s)
}

/// Plasma-like colour of a speed on [0, SPEED_CLIP].
pub fn speed_color(v: f64) -> RGBColor {
    ramp(
        &[
            (13, 8, 135),
            (126, 3, 168),
            (204, 71, 120),
            (248, 149, 64),
            (240, 249, 33),
        ],
        v / SPEED_CLIP,
    )
}

fn font(size: u32) -> TextStyle<'static> {
    ("sans-serif", size).into_font().color(&BLACK)
}

fn range_with_margin(lo: f64, hi: f64) -> (f64, f64) {
    let (lo, hi) = if lo.is_finite() && hi.is_finite() {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    let span = if hi > lo { hi - lo } else { 1.0 };
    (lo - 0.05 * span, hi + 0.05 * span)
}

fn fmt_s(s: f64) -> String {
    format!("s={}", trim_float(s))
}

/// `0.5`, not `0.500000`.
pub fn trim_float(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// Hatch the pixel rectangle `(x0, y0)–(x1, y1)` with 45° lines.
fn hatch<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (x0, y0): (i32, i32),
    (x1, y1): (i32, i32),
) -> Result<(), Invalid> {
    let (x0, x1) = (x0.min(x1), x0.max(x1));
    let (y0, y1) = (y0.min(y1), y0.max(y1));
    let style = ShapeStyle::from(&BLACK.mix(0.75)).stroke_width(1);
    // lines y = c - x, clipped to the rectangle
    let mut c = x0 + y0 + 6;
    while c < x1 + y1 {
        let xa = x0.max(c - y1);
        let xb = x1.min(c - y0);
        if xa < xb {
            root.draw(&PathElement::new(vec![(xa, c - xa), (xb, c - xb)], style))
                .map_err(fe)?;
        }
        c += 7;
    }
    Ok(())
}

/// One bar of a grouped bar chart.
#[derive(Debug, Clone)]
pub struct Bar {
    pub group: usize,
    pub scaler: f64,
    pub mean: f64,
    pub sem: f64,
    pub hatched: bool,
}

/// A panel of bars grouped by task, one bar per scaler, SEM whiskers.
#[derive(Debug, Clone)]
pub struct BarPanel {
    pub title: String,
    pub y_label: String,
    pub bars: Vec<Bar>,
    pub y_range: Option<(f64, f64)>,
}

impl BarPanel {
    /// The bars' extent with their SEM and a margin, always including 0.
    fn fitted_range(&self) -> (f64, f64) {
        let sem = |b: &Bar| if b.sem.is_finite() { b.sem } else { 0.0 };
        let lo = self
            .bars
            .iter()
            .map(|b| b.mean - sem(b))
            .fold(0.0, f64::min);
        let hi = self
            .bars
            .iter()
            .map(|b| b.mean + sem(b))
            .fold(0.0, f64::max);
        let (lo, hi) = range_with_margin(lo, hi);
        (if lo > 0.0 { 0.0 } else { lo }, hi)
    }
}

/// Side-by-side bar panels sharing the task groups and scalers.
pub struct Bars {
    pub groups: Vec<String>,
    pub scalers: Vec<f64>,
    pub panels: Vec<BarPanel>,
    pub hatch_legend: bool,
}

impl Plot for Bars {
    fn size(&self) -> (u32, u32) {
        (420 * self.panels.len().max(1) as u32, 400)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), Invalid> {
        let (body, legend) = root.split_vertically(360);
        let areas = body.split_evenly((1, self.panels.len().max(1)));
        let ng = self.groups.len().max(1);
        let ns = self.scalers.len().max(1);
        for (panel, area) in self.panels.iter().zip(&areas) {
            let (lo, hi) = panel.y_range.unwrap_or_else(|| panel.fitted_range());
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, font(15))
                .margin(8)
                .x_label_area_size(46)
                .y_label_area_size(56)
                .build_cartesian_2d(0f64..ng as f64, lo..hi)
                .map_err(fe)?;
            chart
                .configure_mesh()
                .disable_x_mesh()
                .x_labels(0)
                .y_desc(&panel.y_label)
                .label_style(font(11))
                .axis_desc_style(font(12))
                .draw()
                .map_err(fe)?;
            let width = 0.8 / ns as f64;
            for b in &panel.bars {
                let si = self
                    .scalers
                    .iter()
                    .position(|s| *s == b.scaler)
                    .unwrap_or(0);
                let x0 = b.group as f64 + 0.1 + si as f64 * width;
                let x1 = x0 + width * 0.92;
                let color = scaler_color(b.scaler);
                let (y0, y1) = (0f64.max(lo), b.mean);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0, y0), (x1, y1)],
                        color.mix(if b.hatched { 0.45 } else { 0.9 }).filled(),
                    )))
                    .map_err(fe)?;
                if b.hatched {
                    let p0 = chart.backend_coord(&(x0, y0));
                    let p1 = chart.backend_coord(&(x1, y1));
                    hatch(root, p0, p1)?;
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(x0, y0), (x1, y1)],
                            BLACK.stroke_width(1),
                        )))
                        .map_err(fe)?;
                }
                if b.sem.is_finite() {
                    let xm = 0.5 * (x0 + x1);
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![(xm, b.mean - b.sem), (xm, b.mean + b.sem)],
                            BLACK.stroke_width(1),
                        )))
                        .map_err(fe)?;
                }
            }
            for (g, name) in self.groups.iter().enumerate() {
                let (px, py) = chart.backend_coord(&(g as f64 + 0.5, lo));
                root.draw(&Text::new(
                    name.clone(),
                    (px - 3 * name.chars().count() as i32, py + 8),
                    font(12),
                ))
                .map_err(fe)?;
            }
        }
        self.legend(root, &legend)
    }
}

impl Bars {
    /// The scalers' colours, and what hatching means.
    fn legend<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        legend: &DrawingArea<DB, Shift>,
    ) -> Result<(), Invalid> {
        let mut x = 20;
        for s in &self.scalers {
            legend
                .draw(&Rectangle::new(
                    [(x, 12), (x + 16, 26)],
                    scaler_color(*s).filled(),
                ))
                .map_err(fe)?;
            legend
                .draw(&Text::new(fmt_s(*s), (x + 22, 12), font(12)))
                .map_err(fe)?;
            x += 90;
        }
        if self.hatch_legend {
            let (lx, ly) = legend.get_base_pixel();
            legend
                .draw(&Rectangle::new([(x, 12), (x + 16, 26)], WHITE.filled()))
                .map_err(fe)?;
            hatch(root, (lx + x, ly + 12), (lx + x + 16, ly + 26))?;
            legend
                .draw(&Rectangle::new(
                    [(x, 12), (x + 16, 26)],
                    BLACK.stroke_width(1),
                ))
                .map_err(fe)?;
            legend
                .draw(&Text::new(
                    "hatched: transfer cell (task–mode pair not in the training data)",
                    (x + 22, 12),
                    font(12),
                ))
                .map_err(fe)?;
        }
        Ok(())
    }
}

/// One scatter point.
#[derive(Debug, Clone, Copy)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub color: RGBColor,
    /// Drawn larger and outlined (rollouts over a training background).
    pub emphasis: bool,
}

/// A scatter panel.
pub struct ScatterPanel {
    pub title: String,
    pub points: Vec<Point>,
    pub legend: Vec<(String, RGBColor)>,
}

/// Scatter panels in a grid of `columns`, sharing axis ranges.
pub struct Scatter {
    pub panels: Vec<ScatterPanel>,
    pub columns: usize,
    pub x_label: String,
    pub y_label: String,
    pub panel_size: (u32, u32),
}

impl Scatter {
    fn rows(&self) -> usize {
        self.panels.len().div_ceil(self.columns.max(1)).max(1)
    }
}

fn subsample(points: &[Point]) -> Vec<Point> {
    if points.len() <= MAX_SCATTER_POINTS {
        return points.to_vec();
    }
    let step = points.len().div_ceil(MAX_SCATTER_POINTS);
    points.iter().step_by(step).copied().collect()
}

impl Plot for Scatter {
    fn size(&self) -> (u32, u32) {
        (
            self.panel_size.0 * self.columns.min(self.panels.len()).max(1) as u32,
            self.panel_size.1 * self.rows() as u32,
        )
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), Invalid> {
        let all = self.panels.iter().flat_map(|p| p.points.iter());
        let (mut xlo, mut xhi, mut ylo, mut yhi) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in all {
            xlo = xlo.min(p.x);
            xhi = xhi.max(p.x);
            ylo = ylo.min(p.y);
            yhi = yhi.max(p.y);
        }
        let (xlo, xhi) = range_with_margin(xlo, xhi);
        let (ylo, yhi) = range_with_margin(ylo, yhi);
        let areas = root.split_evenly((self.rows(), self.columns.min(self.panels.len()).max(1)));
        for (panel, area) in self.panels.iter().zip(&areas) {
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, font(14))
                .margin(8)
                .x_label_area_size(36)
                .y_label_area_size(46)
                .build_cartesian_2d(xlo..xhi, ylo..yhi)
                .map_err(fe)?;
            chart
                .configure_mesh()
                .x_desc(&self.x_label)
                .y_desc(&self.y_label)
                .label_style(font(10))
                .axis_desc_style(font(11))
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(fe)?;
            let pts = subsample(&panel.points);
            chart
                .draw_series(
                    pts.iter()
                        .filter(|p| !p.emphasis)
                        .map(|p| Circle::new((p.x, p.y), 2, p.color.mix(0.6).filled())),
                )
                .map_err(fe)?;
            chart
                .draw_series(
                    pts.iter()
                        .filter(|p| p.emphasis)
                        .map(|p| Circle::new((p.x, p.y), 4, p.color.filled())),
                )
                .map_err(fe)?;
            chart
                .draw_series(
                    pts.iter()
                        .filter(|p| p.emphasis)
                        .map(|p| Circle::new((p.x, p.y), 4, BLACK.stroke_width(1))),
                )
                .map_err(fe)?;
            for (i, (label, color)) in panel.legend.iter().enumerate() {
                let (px, py) = chart.backend_coord(&(xlo, yhi));
                let y = py + 6 + 15 * i as i32;
                root.draw(&Circle::new((px + 12, y + 6), 4, color.filled()))
                    .map_err(fe)?;
                root.draw(&Text::new(label.clone(), (px + 20, y), font(11)))
                    .map_err(fe)?;
            }
        }
        Ok(())
    }
}

/// A path: frames of (x, y, speed).
pub type Path2 = Vec<(f64, f64, f64)>;

/// End-effector paths (top view, x–y) of one task, one panel per scaler, coloured by speed.
pub struct Trajectories {
    /// Per panel: title and paths.
    pub panels: Vec<(String, Vec<Path2>)>,
}

/// Speed bins used to draw a path as few polylines as possible.
const SPEED_BINS: usize = 24;

impl Plot for Trajectories {
    fn size(&self) -> (u32, u32) {
        (330 * self.panels.len().max(1) as u32 + 90, 340)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), Invalid> {
        let w = 330 * self.panels.len().max(1) as u32;
        let (body, bar) = root.split_horizontally(w);
        let (mut xlo, mut xhi, mut ylo, mut yhi) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for (_, paths) in &self.panels {
            for p in paths.iter().flatten() {
                xlo = xlo.min(p.0);
                xhi = xhi.max(p.0);
                ylo = ylo.min(p.1);
                yhi = yhi.max(p.1);
            }
        }
        let (xlo, xhi) = range_with_margin(xlo, xhi);
        let (ylo, yhi) = range_with_margin(ylo, yhi);
        let areas = body.split_evenly((1, self.panels.len().max(1)));
        for ((title, paths), area) in self.panels.iter().zip(&areas) {
            let mut chart = ChartBuilder::on(area)
                .caption(title, font(14))
                .margin(8)
                .x_label_area_size(36)
                .y_label_area_size(46)
                .build_cartesian_2d(xlo..xhi, ylo..yhi)
                .map_err(fe)?;
            chart
                .configure_mesh()
                .x_desc("x (m)")
                .y_desc("y (m)")
                .label_style(font(10))
                .axis_desc_style(font(11))
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(fe)?;
            for path in paths {
                let bin = |v: f64| {
                    ((v.clamp(0.0, SPEED_CLIP) / SPEED_CLIP) * (SPEED_BINS - 1) as f64).round()
                        as usize
                };
                let mut i = 0;
                while i + 1 < path.len() {
                    let b = bin(path[i + 1].2);
                    let mut j = i + 1;
                    while j + 1 < path.len() && bin(path[j + 1].2) == b {
                        j += 1;
                    }
                    let color = speed_color(b as f64 / (SPEED_BINS - 1) as f64 * SPEED_CLIP);
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            path[i..=j].iter().map(|p| (p.0, p.1)).collect::<Vec<_>>(),
                            color.stroke_width(2),
                        )))
                        .map_err(fe)?;
                    i = j;
                }
            }
        }
        // colour bar
        let (top, bottom) = (40, 280);
        for k in 0..(bottom - top) {
            let v = SPEED_CLIP * (1.0 - k as f64 / (bottom - top) as f64);
            bar.draw(&Rectangle::new(
                [(14, top + k), (32, top + k + 1)],
                speed_color(v).filled(),
            ))
            .map_err(fe)?;
        }
        bar.draw(&Text::new(
            format!("≥{SPEED_CLIP} m/s"),
            (8, top - 18),
            font(11),
        ))
        .map_err(fe)?;
        bar.draw(&Text::new("0", (36, bottom - 8), font(11)))
            .map_err(fe)?;
        bar.draw(&Text::new("EE speed", (8, bottom + 10), font(11)))
            .map_err(fe)?;
        Ok(())
    }
}
