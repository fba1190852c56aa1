//! SVG pictures with plotters (feature `plot`; SVG backend only, text written as `<text>`, no
//! system fonts): the drawing primitives shared by `mpfuse predict --plot`, `mpfuse evaluate
//! --plot` and the paper's figures in mp-bench, and three complete figures over plain data.
//!
//! - Primitives: [`dataset_colour`], [`method_colour`], [`bounds`] (with an aspect ratio),
//!   [`draw_frame`] / [`draw_axes`] (a task frame's axes), [`draw_polyline`], [`band_polygon`] +
//!   [`draw_band`] (a trajectory's ±kσ tube), [`bar_chart`], [`errors_chart`],
//!   [`coefficients_chart`]. They draw on any plotters backend.
//! - Figures: [`prediction_svg`] ([`PredictionPlot`]: the fused trajectory with its band, each
//!   expert's own retrieval, the task frame, demonstrations), [`errors_svg`] (per item, the error
//!   of each method) and [`coefficients_svg`] (the paper's Fig. 6 view: fusion coefficient vs
//!   95 % interval per expert). Each renders into memory and writes the file atomically
//!   ([`crate::io::write_atomic`]); the `*_string` variants return the SVG text.
//!
//! Colours follow the paper: task frames green, origin frames pink, the fused (BCM) prediction
//! green, TP-GMM grey, datasets a fixed 12-colour palette in expert order.

use std::error::Error;
use std::path::Path;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::error::{MpfuseError, Result};

/// What the drawing primitives return: plotters' errors, boxed.
pub type DrawResult = std::result::Result<(), Box<dyn Error>>;

/// A chart with `f64` axes, as the primitives draw on.
pub type Chart2d<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Pink of the origin frames.
pub const PINK: RGBColor = RGBColor(230, 60, 160);
/// Green of the task frames and of the fused prediction.
pub const GREEN: RGBColor = RGBColor(20, 160, 60);
/// Yellow of the single-dataset errors (the paper's Fig. 7).
pub const YELLOW: RGBColor = RGBColor(230, 180, 20);
/// Grey of TP-GMM and of demonstrations.
pub const GREY: RGBColor = RGBColor(150, 150, 150);
/// Red of the confidence intervals (the paper's Fig. 6).
pub const RED_BAR: RGBColor = RGBColor(210, 50, 40);
/// Blue of the weights (the paper's Fig. 6).
pub const BLUE_BAR: RGBColor = RGBColor(40, 90, 200);

/// Colour of dataset `k` (a fixed 12-colour palette, repeated beyond 12).
pub fn dataset_colour(k: usize) -> RGBColor {
    const P: [(u8, u8, u8); 12] = [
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
        (57, 59, 121),
        (173, 73, 74),
    ];
    let (r, g, b) = P[k % 12];
    RGBColor(r, g, b)
}

/// Colour of a method in every figure: `TP-GMM` grey, `BCM` green (the paper's fused colour),
/// `PoE`, `gPoE`, `rBCM`, `GRBCM` and `BCM (paper preset)` fixed distinct colours, anything else
/// black.
pub fn method_colour(method: &str) -> RGBColor {
    match method {
        "TP-GMM" => GREY,
        "BCM" => GREEN,
        "PoE" => RGBColor(148, 103, 189),
        "gPoE" => RGBColor(140, 86, 75),
        "rBCM" => RGBColor(31, 119, 180),
        "GRBCM" => RGBColor(214, 39, 40),
        "BCM (paper preset)" => RGBColor(23, 190, 207),
        _ => BLACK,
    }
}

/// Bounds `(x_lo, x_hi, y_lo, y_hi)` of the finite points of `pts`, padded by `pad` of the span
/// and widened to the aspect ratio `w / h` (if `aspect > 0`) so that planar figures are not
/// distorted; `(0, 1, 0, 1)` without finite points.
pub fn bounds(
    pts: impl Iterator<Item = (f64, f64)>,
    pad: f64,
    aspect: f64,
) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in pts {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 > x1 {
        return (0.0, 1.0, 0.0, 1.0);
    }
    let (mut w, mut h) = ((x1 - x0).max(1e-9), (y1 - y0).max(1e-9));
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    w *= 1.0 + 2.0 * pad;
    h *= 1.0 + 2.0 * pad;
    if aspect > 0.0 {
        if w / h < aspect {
            w = h * aspect;
        } else {
            h = w / aspect;
        }
    }
    (cx - w / 2.0, cx + w / 2.0, cy - h / 2.0, cy + h / 2.0)
}

/// Draws an arrow from `from` along the unit direction `dir` of length `len` (an open head of
/// 0.35 `len` at ±0.45 rad), stroke width 3.
pub fn draw_arrow<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    from: (f64, f64),
    dir: (f64, f64),
    len: f64,
    colour: RGBColor,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let angle = dir.1.atan2(dir.0);
    let tip = (from.0 + len * angle.cos(), from.1 + len * angle.sin());
    let head = |a: f64| {
        (
            tip.0 - 0.35 * len * (angle + a).cos(),
            tip.1 - 0.35 * len * (angle + a).sin(),
        )
    };
    let style = colour.stroke_width(3);
    chart.draw_series(std::iter::once(PathElement::new(vec![from, tip], style)))?;
    chart.draw_series(std::iter::once(PathElement::new(
        vec![head(0.45), tip, head(-0.45)],
        style,
    )))?;
    Ok(())
}

/// Draws a planar frame as the paper does: an arrow along its x axis (heading `yaw_rad`) of
/// length `len` and a dot at its origin.
pub fn draw_frame<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    origin: (f64, f64),
    yaw_rad: f64,
    len: f64,
    colour: RGBColor,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    draw_arrow(chart, origin, (yaw_rad.cos(), yaw_rad.sin()), len, colour)?;
    chart.draw_series(std::iter::once(Circle::new(origin, 4, colour.filled())))?;
    Ok(())
}

/// Draws a frame's axes projected on the chart's plane: for each `(direction, label)` an arrow
/// of length `len · |direction|` (so an axis normal to the plane shrinks to a point and is
/// skipped) labelled at its tip, and a dot at the origin.
pub fn draw_axes<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    origin: (f64, f64),
    axes: &[((f64, f64), &str)],
    len: f64,
    colour: RGBColor,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    for &((dx, dy), label) in axes {
        let n = dx.hypot(dy);
        if n.is_nan() || n <= 0.05 {
            continue;
        }
        draw_arrow(chart, origin, (dx, dy), len * n, colour)?;
        let tip = (origin.0 + 1.12 * len * dx, origin.1 + 1.12 * len * dy);
        chart.draw_series(std::iter::once(Text::new(
            label.to_string(),
            tip,
            ("sans-serif", 16).into_font().color(&colour),
        )))?;
    }
    chart.draw_series(std::iter::once(Circle::new(origin, 4, colour.filled())))?;
    Ok(())
}

/// Draws a polyline of `pts` (one `<polyline>` in SVG), solid or dashed, with a legend entry if
/// `label` is given.
pub fn draw_polyline<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    pts: &[(f64, f64)],
    style: ShapeStyle,
    dashed: bool,
    label: Option<&str>,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let width = style.stroke_width;
    let anno = if dashed {
        chart.draw_series(DashedLineSeries::new(pts.to_vec(), 6, 4, style))?
    } else {
        chart.draw_series(std::iter::once(PathElement::new(pts.to_vec(), style)))?
    };
    if let Some(label) = label {
        anno.label(label).legend(move |(x, y)| {
            PathElement::new(
                vec![(x, y), (x + 18, y)],
                ShapeStyle {
                    stroke_width: width.max(2),
                    ..style
                },
            )
        });
    }
    Ok(())
}

/// The outline of a ±`k`σ tube around a planar polyline: every mean point is moved by
/// `± k σ_n n` along the unit normal `n` of the path there, where `σ_n² = nᵀ Σ n` with
/// `cov[i] = [Σ_xx, Σ_xy, Σ_yy]`; the result runs along the `+` side and back along the `−`
/// side. Points with a non-finite or negative variance, and a path of fewer than 2 distinct
/// points, give an empty outline.
pub fn band_polygon(mean: &[(f64, f64)], cov: &[[f64; 3]], k: f64) -> Vec<(f64, f64)> {
    let n = mean.len().min(cov.len());
    if n < 2 {
        return Vec::new();
    }
    let mut plus = Vec::with_capacity(n);
    let mut minus = Vec::with_capacity(n);
    let mut last_dir = None;
    for i in 0..n {
        let (a, b) = (mean[i.saturating_sub(1)], mean[(i + 1).min(n - 1)]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len = dx.hypot(dy);
        let dir = if len > 0.0 && len.is_finite() {
            Some((dx / len, dy / len))
        } else {
            last_dir
        };
        last_dir = dir;
        let Some((tx, ty)) = dir else { continue };
        let (nx, ny) = (-ty, tx);
        let [sxx, sxy, syy] = cov[i];
        let var = nx * nx * sxx + 2.0 * nx * ny * sxy + ny * ny * syy;
        if !(var.is_finite() && var >= 0.0) {
            return Vec::new();
        }
        let s = k * var.sqrt();
        plus.push((mean[i].0 + s * nx, mean[i].1 + s * ny));
        minus.push((mean[i].0 - s * nx, mean[i].1 - s * ny));
    }
    if plus.len() < 2 {
        return Vec::new();
    }
    minus.reverse();
    plus.extend(minus);
    plus
}

/// Fills `outline` (from [`band_polygon`]; one `<polygon>` in SVG) with `colour` at opacity
/// `alpha`, with a legend entry if `label` is given. An empty outline draws nothing.
pub fn draw_band<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    outline: &[(f64, f64)],
    colour: RGBColor,
    alpha: f64,
    label: Option<&str>,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    if outline.len() < 3 {
        return Ok(());
    }
    let fill = colour.mix(alpha).filled();
    let anno = chart.draw_series(std::iter::once(Polygon::new(outline.to_vec(), fill)))?;
    if let Some(label) = label {
        anno.label(label)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 18, y + 5)], fill));
    }
    Ok(())
}

/// Draws `values` as vertical bars over `names` on `area`, with a title: bar `i` in `colour`, or
/// in the colour paired with `i` in `highlight`. Non-finite values draw no bar.
pub fn bar_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    names: &[String],
    values: &[f64],
    colour: RGBColor,
    highlight: &[(usize, RGBColor)],
    y_desc: &str,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let n = values.len().max(1);
    let top = values
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max)
        .max(1e-12)
        * 1.12;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 14))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(55)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), 0.0..top)?;
    let labels = names.to_vec();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_label_formatter(&|x| category_label(&labels, *x))
        .y_desc(y_desc)
        .draw()?;
    chart.draw_series(
        values
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(i, v)| {
                let col = highlight
                    .iter()
                    .find(|(j, _)| *j == i)
                    .map_or(colour, |(_, c)| *c);
                Rectangle::new(
                    [(i as f64 - 0.35, 0.0), (i as f64 + 0.35, v.max(0.0))],
                    col.filled(),
                )
            }),
    )?;
    Ok(())
}

/// The label of category `round(x)` when `x` is (nearly) an integer index into `labels`.
fn category_label(labels: &[String], x: f64) -> String {
    let i = x.round();
    if (x - i).abs() < 1e-6 && i >= 0.0 {
        labels.get(i as usize).cloned().unwrap_or_default()
    } else {
        String::new()
    }
}

/// One method's errors, one per item (same order as the items), for [`errors_chart`].
#[derive(Debug, Clone, PartialEq)]
pub struct MethodErrors {
    /// Method name (coloured by [`method_colour`]; unknown names by the dataset palette).
    pub method: String,
    /// Error per item, finite and `>= 0`.
    pub errors: Vec<f64>,
}

impl MethodErrors {
    /// A method's errors.
    pub fn new(method: impl Into<String>, errors: Vec<f64>) -> Self {
        Self {
            method: method.into(),
            errors,
        }
    }
}

/// Whether [`errors_chart`] uses a log scale: when the positive errors span more than 100×.
pub fn errors_log_scale(methods: &[MethodErrors]) -> bool {
    let pos = methods
        .iter()
        .flat_map(|m| m.errors.iter().copied())
        .filter(|v| *v > 0.0);
    let (lo, hi) = pos.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    hi > 0.0 && lo.is_finite() && hi / lo > 100.0
}

fn check_errors(items: &[String], methods: &[MethodErrors]) -> Result<()> {
    for m in methods {
        if m.errors.len() != items.len() {
            return Err(MpfuseError::Invalid {
                message: format!(
                    "plot: method `{}` has {} errors for {} items",
                    m.method,
                    m.errors.len(),
                    items.len()
                ),
            });
        }
        if let Some((i, v)) = m
            .errors
            .iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
        {
            return Err(MpfuseError::Invalid {
                message: format!(
                    "plot: method `{}`, item `{}`: error {v} is not finite and >= 0",
                    m.method, items[i]
                ),
            });
        }
    }
    Ok(())
}

/// The colour of method `j` of a chart: [`method_colour`] for the known names, else the
/// dataset palette.
fn colour_of_method(name: &str, j: usize) -> RGBColor {
    match method_colour(name) {
        c if c == BLACK => dataset_colour(j),
        c => c,
    }
}

/// Per item (x, categorical), the error of each method as a dot (methods side by side within an
/// item, joined by a thin grey line), with a legend; `y` on a log scale (decades labelled) if
/// [`errors_log_scale`], else linear from 0. Expects checked data (see [`errors_svg`]).
pub fn errors_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    items: &[String],
    methods: &[MethodErrors],
    unit: &str,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let log = errors_log_scale(methods);
    let tr = |v: f64| if log { v.max(1e-300).log10() } else { v };
    let vals = methods.iter().flat_map(|m| m.errors.iter().copied());
    let (y0, y1) = if log {
        let pos: Vec<f64> = vals.filter(|v| *v > 0.0).map(f64::log10).collect();
        let lo = pos.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = pos.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (
            (lo - 0.15 * (hi - lo)).floor(),
            (hi + 0.1 * (hi - lo)).ceil(),
        )
    } else {
        (0.0, vals.fold(0.0f64, f64::max).max(1e-12) * 1.12)
    };
    let n = items.len().max(1);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), y0..y1)?;
    let labels = items.to_vec();
    let stride = n.div_ceil(16).max(1);
    let y_fmt = move |y: &f64| {
        if log {
            let v = 10f64.powf(*y);
            if (y - y.round()).abs() < 1e-9 {
                format!("{v:.0e}")
            } else {
                String::new()
            }
        } else {
            format!("{y:.3}")
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n.min(16))
        .x_label_formatter(&|x| {
            let i = x.round();
            if (i as usize).is_multiple_of(stride) {
                category_label(&labels, *x)
            } else {
                String::new()
            }
        })
        .y_labels(if log {
            ((y1 - y0) as usize + 1).max(2)
        } else {
            8
        })
        .y_label_formatter(&y_fmt)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .x_desc("item")
        .y_desc(format!(
            "error [{unit}]{}",
            if log { " (log scale)" } else { "" }
        ))
        .draw()?;
    let m = methods.len().max(1) as f64;
    let width = 0.7 / m;
    let x_of = |i: usize, j: usize| i as f64 - 0.35 + width * (j as f64 + 0.5);
    for i in 0..items.len() {
        let pts: Vec<(f64, f64)> = methods
            .iter()
            .enumerate()
            .map(|(j, me)| (x_of(i, j), tr(me.errors[i])))
            .collect();
        chart.draw_series(std::iter::once(PathElement::new(
            pts,
            GREY.mix(0.5).stroke_width(1),
        )))?;
    }
    for (j, me) in methods.iter().enumerate() {
        let col = colour_of_method(&me.method, j);
        chart
            .draw_series(
                me.errors
                    .iter()
                    .enumerate()
                    .map(|(i, v)| Circle::new((x_of(i, j), tr(*v)), 5, col.filled())),
            )?
            .label(me.method.clone())
            .legend(move |(x, y)| Circle::new((x + 6, y), 5, col.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

/// One expert's point of the paper's Fig. 6 view, for [`coefficients_chart`].
#[derive(Debug, Clone, PartialEq)]
pub struct CoefficientPoint {
    /// The expert's (dataset's) name; points of one expert share a colour.
    pub expert: String,
    /// Half-width of the 95 % interval (`ExpertPrediction::interval_95`, standardised units).
    pub interval: f64,
    /// The fusion coefficient (`ExpertPrediction::weight`).
    pub coefficient: f64,
}

impl CoefficientPoint {
    /// A point.
    pub fn new(expert: impl Into<String>, interval: f64, coefficient: f64) -> Self {
        Self {
            expert: expert.into(),
            interval,
            coefficient,
        }
    }
}

/// Scatter of the fusion coefficient (y) against the 95 % interval (x), one colour per expert
/// (in order of first appearance), with a legend. Expects finite data (see
/// [`coefficients_svg`]).
pub fn coefficients_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    points: &[CoefficientPoint],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (x0, x1, y0, y1) = bounds(
        points
            .iter()
            .map(|p| (p.interval, p.coefficient))
            .chain([(0.0, 0.0)]),
        0.06,
        0.0,
    );
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .max_light_lines(2)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .x_desc("95 % interval half-width 1.96σ_k (standardised Θ units)")
        .y_desc("fusion coefficient")
        .draw()?;
    let mut names: Vec<&str> = Vec::new();
    for p in points {
        if !names.contains(&p.expert.as_str()) {
            names.push(&p.expert);
        }
    }
    for (k, name) in names.iter().enumerate() {
        let col = dataset_colour(k);
        chart
            .draw_series(
                points
                    .iter()
                    .filter(|p| p.expert == *name)
                    .map(|p| Circle::new((p.interval, p.coefficient), 5, col.filled())),
            )?
            .label(name.to_string())
            .legend(move |(x, y)| Circle::new((x + 6, y), 5, col.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

/// Renders a figure of `size` into an SVG string with `draw`.
fn render(
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> DrawResult,
) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        let r = root
            .fill(&WHITE)
            .map_err(|e| e.into())
            .and_then(|()| draw(&root))
            .and_then(|()| root.present().map_err(|e| e.into()));
        r.map_err(|e| MpfuseError::Plot {
            message: e.to_string(),
        })?;
    }
    Ok(svg)
}

/// Writes `svg` to `path` atomically.
fn write_svg(path: &Path, svg: &str) -> Result<()> {
    crate::io::write_atomic(path, svg.as_bytes())
}

/// Draws a title line at the top of `root` and returns the area below it.
fn titled<'a>(
    root: &DrawingArea<SVGBackend<'a>, Shift>,
    title: &str,
) -> std::result::Result<DrawingArea<SVGBackend<'a>, Shift>, Box<dyn Error>> {
    let (top, body) = root.split_vertically(36);
    top.draw(&Text::new(title.to_string(), (10, 10), ("sans-serif", 20)))?;
    Ok(body)
}

/// [`errors_svg`] as an SVG string.
///
/// # Errors
/// [`MpfuseError::Invalid`] if a method has not one error per item or an error is not finite
/// and `>= 0`, or there are no items or methods; [`MpfuseError::Plot`] if drawing fails.
pub fn errors_string(items: &[String], methods: &[MethodErrors], unit: &str) -> Result<String> {
    if items.is_empty() || methods.is_empty() {
        return Err(MpfuseError::Invalid {
            message: "plot: errors need at least one item and one method".into(),
        });
    }
    check_errors(items, methods)?;
    let title = format!(
        "Error per item of {} method{} [{unit}]",
        methods.len(),
        if methods.len() == 1 { "" } else { "s" }
    );
    let w = (60 * items.len() as u32 + 200).clamp(700, 1600);
    render((w, 520), |root| {
        errors_chart(root, &title, items, methods, unit)
    })
}

/// Writes the errors figure: per item (e.g. held-out demonstration), the error of each method
/// as dots, log scale when the errors span more than 100×.
///
/// # Errors
/// As [`errors_string`]; [`MpfuseError::Io`] if `path` cannot be written.
pub fn errors_svg(
    path: impl AsRef<Path>,
    items: &[String],
    methods: &[MethodErrors],
    unit: &str,
) -> Result<()> {
    write_svg(path.as_ref(), &errors_string(items, methods, unit)?)
}

/// [`coefficients_svg`] as an SVG string.
///
/// # Errors
/// [`MpfuseError::Invalid`] for no points or a non-finite value; [`MpfuseError::Plot`] if
/// drawing fails.
pub fn coefficients_string(points: &[CoefficientPoint]) -> Result<String> {
    if points.is_empty() {
        return Err(MpfuseError::Invalid {
            message: "plot: no coefficient points".into(),
        });
    }
    if let Some(p) = points
        .iter()
        .find(|p| !(p.interval.is_finite() && p.coefficient.is_finite()))
    {
        return Err(MpfuseError::Invalid {
            message: format!(
                "plot: expert `{}`: interval {} / coefficient {} not finite",
                p.expert, p.interval, p.coefficient
            ),
        });
    }
    render((900, 620), |root| {
        coefficients_chart(
            root,
            "Fusion coefficient vs 95 % interval per expert (the paper's Fig. 6 view)",
            points,
        )
    })
}

/// Writes the Fig. 6 view: fusion coefficient against 95 % interval, one point per expert and
/// query.
///
/// # Errors
/// As [`coefficients_string`]; [`MpfuseError::Io`] if `path` cannot be written.
pub fn coefficients_svg(path: impl AsRef<Path>, points: &[CoefficientPoint]) -> Result<()> {
    write_svg(path.as_ref(), &coefficients_string(points)?)
}

mod prediction;

pub use prediction::{
    CurvePlot, DemoGroup, ExpertCurve, FramePlot, PredictionPlot, TOOL_FRAMES, prediction_string,
    prediction_svg,
};

#[cfg(test)]
mod tests;
