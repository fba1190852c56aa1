//! The picture of one prediction: `mpfuse predict --plot`.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    Chart2d, DrawResult, GREEN, band_polygon, bounds, dataset_colour, draw_axes, draw_band,
    draw_polyline, render, write_svg,
};
use crate::error::{MpfuseError, Result};
use crate::io::ManifestDataset;
use crate::models::LibraryModel;

/// Opacity of an expert's own retrieval.
pub(crate) const EXPERT_ALPHA: f64 = 0.75;
/// Opacity of a demonstration.
pub(crate) const DEMO_ALPHA: f64 = 0.3;
/// Opacity of the band's fill.
pub(crate) const BAND_ALPHA: f64 = 0.18;
/// Colour of the fused trajectory and its band: black, so that it stands out from the dataset
/// palette (whose third colour is close to the paper's green, used here for the task frame).
pub(crate) const FUSED: RGBColor = BLACK;
/// Half-width of the band in standard deviations.
const BAND_SIGMAS: f64 = 2.0;
/// Tool frames drawn along a fused trajectory with a learned orientation (evenly spaced, the
/// first and the last waypoint included).
pub const TOOL_FRAMES: usize = 8;
/// Colours of a tool frame's x, y and z axes (the usual red, green, blue; saturated, so that
/// none is a colour of the dataset palette).
pub(crate) const TOOL_AXIS_COLOURS: [RGBColor; 3] = [
    RGBColor(235, 0, 0),
    RGBColor(0, 175, 0),
    RGBColor(0, 0, 235),
];

/// A trajectory with covariances: rows `[t, x, y…]` and per row the `d × d` covariance of the
/// outputs, row-major (empty: no band).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CurvePlot {
    /// Rows `[t, x, y…]`.
    pub points: Vec<Vec<f64>>,
    /// Per row, the outputs' covariance, row-major `d × d` (may be empty).
    pub cov: Vec<Vec<f64>>,
}

/// One expert's own retrieval (its predicted Θ decoded alone; the paper's Fig. 4).
#[derive(Debug, Clone, PartialEq)]
pub struct ExpertCurve {
    /// The dataset's name.
    pub name: String,
    /// Index of the expert (its colour, [`super::dataset_colour`]).
    pub index: usize,
    /// Its fusion coefficient in the fused prediction (NaN if unknown).
    pub weight: f64,
    /// Rows `[t, x, y…]`.
    pub points: Vec<Vec<f64>>,
}

/// A frame to draw: origin and axis directions (columns of its rotation), in output coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct FramePlot {
    /// Origin, one value per output.
    pub origin: Vec<f64>,
    /// Unit axis directions, one per output, each with one value per output.
    pub axes: Vec<Vec<f64>>,
}

/// The demonstrations of one dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoGroup {
    /// The dataset's name.
    pub dataset: String,
    /// Index of its expert (its colour).
    pub index: usize,
    /// Each demonstration's rows `[t, x, y…]`.
    pub demos: Vec<Vec<Vec<f64>>>,
}

/// Everything [`prediction_svg`] draws, as plain data.
///
/// Panels: one output → `t`–`x`; two → `x`–`y`; three or more → `x`–`y` (top view) and
/// `x`–`z` (side view) of the first three outputs. Spatial panels have equal axis scales.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PredictionPlot {
    /// The figure's title.
    pub title: String,
    /// Column names `t, x, y…` (time first).
    pub columns: Vec<String>,
    /// Unit of the positions for the axis labels (e.g. `m`), if known.
    pub unit: Option<String>,
    /// The fused trajectory with the covariance its band shows.
    pub fused: CurvePlot,
    /// Legend of the fused trajectory (e.g. `BCM fusion`).
    pub fused_label: String,
    /// Legend of the band (e.g. `±2σ, GMR covariance`).
    pub band_label: String,
    /// Each expert's own retrieval, faint.
    pub experts: Vec<ExpertCurve>,
    /// The task frame at `Q*`, if the library declares one.
    pub task_frame: Option<FramePlot>,
    /// The tool's frame at waypoints of the fused trajectory (its learned orientation: axes x,
    /// y, z in red, green, blue), empty without an orientation.
    pub tool_frames: Vec<FramePlot>,
    /// Demonstrations of the datasets that contribute most.
    pub demos: Vec<DemoGroup>,
}

/// Rows `[t, x…]` of a framework trajectory's mean.
fn rows_of(times: &[f64], mean: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    times
        .iter()
        .enumerate()
        .map(|(i, t)| {
            std::iter::once(*t)
                .chain(mean.row(i).iter().copied())
                .collect()
        })
        .collect()
}

impl PredictionPlot {
    /// The plot of `prediction` (from [`LibraryModel::predict_trajectory`] or
    /// `model.library.predict`) for task parameters `task`: the fused trajectory with the band's
    /// covariance if it was computed, else the GMR covariance; every expert's own retrieval on
    /// the same times ([`mp_framework::Library::predict_expert`]); the task frame of `task` if
    /// the library declares a task-frame map; and, if `demos` (the manifest's loaded datasets)
    /// is given, the demonstrations of the two datasets with the largest fusion coefficient,
    /// plus the third if its coefficient is at least 10 % of the sum. The model file keeps no
    /// demonstrations, so without `demos` none are drawn.
    ///
    /// # Errors
    /// The framework's errors of `predict_expert` / the task frame; [`MpfuseError::Invalid`] if a
    /// chosen dataset is missing from `demos` or a demonstration lacks one of the model's columns.
    pub fn from_prediction(
        model: &LibraryModel,
        prediction: &mp_framework::Prediction,
        task: &[f64],
        demos: Option<&[ManifestDataset]>,
    ) -> Result<Self> {
        let lib = &model.library;
        let traj = &prediction.trajectory;
        let (cov, band_label) = match &prediction.band {
            Some(b) => (&b.cov, "±2σ band (committee uncertainty + GMR)"),
            None => (&traj.cov, "±2σ band (GMR covariance)"),
        };
        let fused = CurvePlot {
            points: rows_of(&traj.times, &traj.mean),
            cov: cov
                .iter()
                .map(|c| {
                    (0..c.nrows())
                        .flat_map(|i| (0..c.ncols()).map(move |j| c[(i, j)]))
                        .collect()
                })
                .collect(),
        };
        let grid = mp_framework::TimeGrid::Given(traj.times.clone());
        let weight = |k: usize| prediction.experts.get(k).map_or(f64::NAN, |e| e.weight);
        let experts = (0..lib.n_experts())
            .map(|k| {
                let (_, t) = lib.predict_expert(k, task, &grid)?;
                Ok(ExpertCurve {
                    name: model.meta.datasets[k].clone(),
                    index: k,
                    weight: weight(k),
                    points: rows_of(&t.times, &t.mean),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let n_out = lib.dims().n_outputs();
        let task_frame = match &lib.params().task_frame {
            Some(map) => {
                let f = map.frame(task, n_out).map_err(MpfuseError::from)?;
                Some(FramePlot {
                    origin: f.origin.clone(),
                    axes: (0..n_out)
                        .map(|j| f.rotation.column(j).iter().copied().collect())
                        .collect(),
                })
            }
            None => None,
        };
        let demos = match demos {
            None => Vec::new(),
            Some(loaded) => demo_groups(model, &experts, loaded)?,
        };
        let tool_frames = match &traj.orientation {
            Some(o) if n_out == 3 => tool_frames(&traj.mean, &o.quats),
            _ => Vec::new(),
        };
        Ok(PredictionPlot {
            title: format!(
                "{} fusion of {} experts for Q* = [{}]",
                format!("{:?}", prediction.fusion.rule).to_uppercase(),
                lib.n_experts(),
                task.iter()
                    .map(|v| format!("{v}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            columns: model.meta.columns.clone(),
            unit: None,
            fused,
            fused_label: format!(
                "fused ({})",
                format!("{:?}", prediction.fusion.rule).to_uppercase()
            ),
            band_label: band_label.to_string(),
            experts,
            task_frame,
            tool_frames,
            demos,
        })
    }
}

/// [`TOOL_FRAMES`] tool frames along `mean` (rows of 3-D positions) from the per-row unit
/// quaternions `quats` (`[w, x, y, z]`): origin the position, axes the rotation's columns.
fn tool_frames(mean: &nalgebra::DMatrix<f64>, quats: &[[f64; 4]]) -> Vec<FramePlot> {
    let n = mean.nrows().min(quats.len());
    if n == 0 {
        return Vec::new();
    }
    let m = TOOL_FRAMES.min(n);
    let mut idx: Vec<usize> = (0..m)
        .map(|i| if m == 1 { 0 } else { i * (n - 1) / (m - 1) })
        .collect();
    idx.dedup();
    idx.into_iter()
        .map(|i| {
            let [w, x, y, z] = quats[i];
            let r =
                nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
                    .to_rotation_matrix();
            FramePlot {
                origin: mean.row(i).iter().copied().collect(),
                axes: (0..3)
                    .map(|j| r.matrix().column(j).iter().copied().collect())
                    .collect(),
            }
        })
        .collect()
}

/// The experts whose demonstrations are drawn: the two largest coefficients, plus the third if
/// it is at least 10 % of the sum of all coefficients (NaN coefficients last).
pub(crate) fn top_experts(weights: &[f64]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..weights.len()).collect();
    let key = |k: usize| {
        if weights[k].is_nan() {
            f64::NEG_INFINITY
        } else {
            weights[k]
        }
    };
    idx.sort_by(|a, b| key(*b).total_cmp(&key(*a)).then(a.cmp(b)));
    let total: f64 = weights.iter().filter(|w| w.is_finite()).sum();
    idx.into_iter()
        .enumerate()
        .take_while(|(i, k)| *i < 2 || (*i == 2 && weights[*k] >= 0.1 * total))
        .map(|(_, k)| k)
        .collect()
}

fn demo_groups(
    model: &LibraryModel,
    experts: &[ExpertCurve],
    loaded: &[ManifestDataset],
) -> Result<Vec<DemoGroup>> {
    let weights: Vec<f64> = experts.iter().map(|e| e.weight).collect();
    top_experts(&weights)
        .into_iter()
        .map(|k| {
            let name = &model.meta.datasets[k];
            let ds =
                loaded
                    .iter()
                    .find(|d| &d.name == name)
                    .ok_or_else(|| MpfuseError::Invalid {
                        message: format!(
                            "plot: the manifest has no dataset `{name}` (the model's expert {k})"
                        ),
                    })?;
            let demos = ds
                .demos
                .iter()
                .map(|d| {
                    let cols = model
                        .meta
                        .columns
                        .iter()
                        .map(|c| {
                            d.table.column_index(c).ok_or_else(|| MpfuseError::Invalid {
                                message: format!(
                                    "plot: {} has no column `{c}` (the model's columns are {})",
                                    d.table.path.display(),
                                    model.meta.columns.join(", ")
                                ),
                            })
                        })
                        .collect::<Result<Vec<usize>>>()?;
                    Ok((0..d.table.n_rows())
                        .map(|i| cols.iter().map(|&c| d.table.row(i)[c]).collect())
                        .collect())
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(DemoGroup {
                dataset: name.clone(),
                index: k,
                demos,
            })
        })
        .collect()
}

/// The panels of a sample of `dim` columns (time first): pairs of column indices.
pub(crate) fn panels_of(dim: usize) -> Vec<(usize, usize)> {
    match dim {
        0..=2 => vec![(0, 1)],
        3 => vec![(1, 2)],
        _ => vec![(1, 2), (1, 3)],
    }
}

fn pairs(rows: &[Vec<f64>], (a, b): (usize, usize)) -> Vec<(f64, f64)> {
    rows.iter()
        .filter(|r| r.len() > a.max(b))
        .map(|r| (r[a], r[b]))
        .collect()
}

/// `[Σ_aa, Σ_ab, Σ_bb]` of sample columns `a`, `b` (column 0 is time: no variance).
fn cov2(c: &[f64], d: usize, (a, b): (usize, usize)) -> [f64; 3] {
    let at = |i: usize, j: usize| {
        if i == 0 || j == 0 {
            0.0
        } else {
            c.get((i - 1) * d + (j - 1)).copied().unwrap_or(f64::NAN)
        }
    };
    [at(a, a), at(a, b), at(b, b)]
}

impl PredictionPlot {
    fn check(&self) -> Result<usize> {
        let bad = |message: String| Err(MpfuseError::Invalid { message });
        let dim = self.columns.len();
        if dim < 2 {
            return bad(format!(
                "plot: {dim} columns; a trajectory needs time and at least one position"
            ));
        }
        if self.fused.points.is_empty() {
            return bad("plot: the fused trajectory is empty".into());
        }
        let rows = self
            .fused
            .points
            .iter()
            .chain(self.experts.iter().flat_map(|e| &e.points))
            .chain(self.demos.iter().flat_map(|g| g.demos.iter().flatten()));
        for r in rows {
            if r.len() != dim {
                return bad(format!(
                    "plot: a row of {} values for {dim} columns ({})",
                    r.len(),
                    self.columns.join(", ")
                ));
            }
            if r.iter().any(|v| !v.is_finite()) {
                return bad(format!("plot: non-finite value in a trajectory row {r:?}"));
            }
        }
        let d = dim - 1;
        if !self.fused.cov.is_empty()
            && (self.fused.cov.len() != self.fused.points.len()
                || self.fused.cov.iter().any(|c| c.len() != d * d))
        {
            return bad(format!(
                "plot: the band needs one {d}×{d} covariance per fused row"
            ));
        }
        if let Some(f) = &self.task_frame
            && (f.origin.len() != d || f.axes.iter().any(|a| a.len() != d))
        {
            return bad(format!("plot: the task frame needs {d} coordinates"));
        }
        for f in &self.tool_frames {
            let finite = f
                .origin
                .iter()
                .chain(f.axes.iter().flatten())
                .all(|v| v.is_finite());
            if d != 3
                || f.origin.len() != 3
                || f.axes.len() != 3
                || f.axes.iter().any(|a| a.len() != 3)
                || !finite
            {
                return bad(
                    "plot: a tool frame needs a finite 3-D origin and three 3-D axes (3-D positions only)"
                        .into(),
                );
            }
        }
        Ok(dim)
    }
}

/// A legend entry of the side strip.
enum Swatch {
    Line(ShapeStyle),
    Fill(ShapeStyle),
    Arrow(RGBColor),
    Dot(RGBColor),
}

fn legend(area: &DrawingArea<SVGBackend<'_>, Shift>, entries: &[(Swatch, String)]) -> DrawResult {
    let font = ("sans-serif", 15).into_font();
    for (i, (sw, text)) in entries.iter().enumerate() {
        let y = 60 + 28 * i as i32;
        match sw {
            Swatch::Line(s) => {
                area.draw(&PathElement::new(vec![(8, y), (36, y)], *s))?;
            }
            Swatch::Fill(s) => {
                area.draw(&Rectangle::new([(8, y - 6), (36, y + 6)], *s))?;
            }
            Swatch::Arrow(c) => {
                area.draw(&PathElement::new(vec![(8, y), (36, y)], c.stroke_width(3)))?;
                area.draw(&PathElement::new(
                    vec![(28, y - 5), (36, y), (28, y + 5)],
                    c.stroke_width(3),
                ))?;
            }
            Swatch::Dot(c) => {
                area.draw(&Circle::new((22, y), 4, c.filled()))?;
            }
        }
        area.draw(&Text::new(text.clone(), (44, y - 7), font.clone()))?;
    }
    Ok(())
}

fn axis_desc(p: &PredictionPlot, col: usize) -> String {
    let name = &p.columns[col];
    match (&p.unit, col) {
        (_, 0) => name.clone(),
        (Some(u), _) => format!("{name} [{u}]"),
        (None, _) => name.clone(),
    }
}

fn panel(
    p: &PredictionPlot,
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    ax: (usize, usize),
    aspect: f64,
) -> DrawResult {
    let d = p.columns.len() - 1;
    let spatial = ax.0 > 0;
    let band: Vec<(f64, f64)> = if p.fused.cov.is_empty() {
        Vec::new()
    } else {
        let cov: Vec<[f64; 3]> = p.fused.cov.iter().map(|c| cov2(c, d, ax)).collect();
        band_polygon(&pairs(&p.fused.points, ax), &cov, BAND_SIGMAS)
    };
    let mut pts = pairs(&p.fused.points, ax);
    pts.extend(band.iter().copied());
    for e in &p.experts {
        pts.extend(pairs(&e.points, ax));
    }
    for g in &p.demos {
        for demo in &g.demos {
            pts.extend(pairs(demo, ax));
        }
    }
    let frame = p.task_frame.as_ref().filter(|_| spatial);
    if let Some(f) = frame {
        pts.push((f.origin[ax.0 - 1], f.origin[ax.1 - 1]));
    }
    let tools: &[FramePlot] = if spatial { &p.tool_frames } else { &[] };
    for f in tools {
        pts.push((f.origin[ax.0 - 1], f.origin[ax.1 - 1]));
    }
    let (x0, x1, y0, y1) = bounds(pts.into_iter(), 0.08, if spatial { aspect } else { 0.0 });
    let caption = if spatial {
        let view = if ax.1 == 2 { "top view" } else { "side view" };
        format!("{view} ({}–{})", p.columns[ax.0], p.columns[ax.1])
    } else {
        format!("{} over {}", p.columns[ax.1], p.columns[ax.0])
    };
    let mut chart: Chart2d<'_, SVGBackend<'_>> = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 17))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(62)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .max_light_lines(2)
        .x_desc(axis_desc(p, ax.0))
        .y_desc(axis_desc(p, ax.1))
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    for g in &p.demos {
        let col = dataset_colour(g.index).mix(DEMO_ALPHA);
        for demo in &g.demos {
            draw_polyline(
                &mut chart,
                &pairs(demo, ax),
                col.stroke_width(1),
                false,
                None,
            )?;
        }
    }
    for e in &p.experts {
        let col = dataset_colour(e.index).mix(EXPERT_ALPHA);
        draw_polyline(
            &mut chart,
            &pairs(&e.points, ax),
            col.stroke_width(2),
            false,
            None,
        )?;
    }
    draw_band(&mut chart, &band, FUSED, BAND_ALPHA, None)?;
    draw_polyline(
        &mut chart,
        &pairs(&p.fused.points, ax),
        FUSED.stroke_width(3),
        false,
        None,
    )?;
    // The tool frames: each axis projected on the panel, an arrow in its own colour.
    let tool_len = 0.05 * (x1 - x0).max(y1 - y0);
    for f in tools {
        let o = (f.origin[ax.0 - 1], f.origin[ax.1 - 1]);
        for (a, colour) in f.axes.iter().zip(TOOL_AXIS_COLOURS) {
            draw_axes(
                &mut chart,
                o,
                &[((a[ax.0 - 1], a[ax.1 - 1]), "")],
                tool_len,
                colour,
            )?;
        }
    }
    if let Some(&(sx, sy)) = pairs(&p.fused.points, ax).first() {
        chart.draw_series(std::iter::once(Circle::new((sx, sy), 4, BLACK.filled())))?;
    }
    if let Some(f) = frame {
        let names = ["x′", "y′", "z′"];
        let axes: Vec<((f64, f64), &str)> = f
            .axes
            .iter()
            .take(3)
            .enumerate()
            .map(|(i, a)| ((a[ax.0 - 1], a[ax.1 - 1]), names[i]))
            .collect();
        let len = 0.09 * (x1 - x0).max(y1 - y0);
        draw_axes(
            &mut chart,
            (f.origin[ax.0 - 1], f.origin[ax.1 - 1]),
            &axes,
            len,
            GREEN,
        )?;
    }
    Ok(())
}

/// The prediction figure as an SVG string (see [`prediction_svg`]).
///
/// # Errors
/// [`MpfuseError::Invalid`] for inconsistent data (rows of the wrong length, non-finite values,
/// covariances of the wrong size, an empty fused trajectory); [`MpfuseError::Plot`] if drawing
/// fails.
pub fn prediction_string(p: &PredictionPlot) -> Result<String> {
    let dim = p.check()?;
    let axes = panels_of(dim);
    let (pw, ph, lw) = (560u32, 520u32, 330u32);
    let size = (pw * axes.len() as u32 + lw, ph + 40);
    render(size, |root| {
        let body = super::titled(root, &p.title)?;
        let (plots, side) = body.split_horizontally(pw * axes.len() as u32);
        let areas = plots.split_evenly((1, axes.len()));
        let aspect = (pw as f64 - 82.0) / (ph as f64 - 80.0);
        for (area, ax) in areas.iter().zip(&axes) {
            panel(p, area, *ax, aspect)?;
        }
        let mut entries = vec![(Swatch::Line(FUSED.stroke_width(3)), p.fused_label.clone())];
        if !p.fused.cov.is_empty() {
            entries.push((
                Swatch::Fill(FUSED.mix(BAND_ALPHA).filled()),
                p.band_label.clone(),
            ));
        }
        for e in &p.experts {
            let w = if e.weight.is_finite() {
                format!(" (coefficient {:.2})", e.weight)
            } else {
                String::new()
            };
            entries.push((
                Swatch::Line(dataset_colour(e.index).mix(EXPERT_ALPHA).stroke_width(2)),
                format!("expert `{}`{w}", e.name),
            ));
        }
        for g in &p.demos {
            entries.push((
                Swatch::Line(dataset_colour(g.index).mix(DEMO_ALPHA).stroke_width(2)),
                format!("{} demos of `{}`", g.demos.len(), g.dataset),
            ));
        }
        if p.task_frame.is_some() && dim >= 3 {
            entries.push((Swatch::Arrow(GREEN), "task frame at Q* (x′ y′ z′)".into()));
        }
        if !p.tool_frames.is_empty() {
            for (c, name) in TOOL_AXIS_COLOURS.iter().zip(["x", "y", "z"]) {
                entries.push((
                    Swatch::Arrow(*c),
                    format!("tool {name} axis (learned orientation)"),
                ));
            }
        }
        entries.push((Swatch::Dot(BLACK), "start of the fused trajectory".into()));
        legend(&side, &entries)
    })
}

/// Writes the picture of a prediction: the fused trajectory (black) with its ±2σ band (grey),
/// each expert's own retrieval faint in its dataset's colour, the task frame's axes at `Q*`
/// (green arrows, as the paper draws task frames), the tool's frame at [`TOOL_FRAMES`] waypoints
/// when the library learned the orientation (red, green, blue arrows for the tool's x, y, z) and the demonstrations of the datasets that contribute most (fainter), with a
/// legend beside the panels (see [`PredictionPlot`] for the panels).
///
/// # Errors
/// As [`prediction_string`]; [`MpfuseError::Io`] if `path` cannot be written.
pub fn prediction_svg(path: impl AsRef<Path>, p: &PredictionPlot) -> Result<()> {
    write_svg(path.as_ref(), &prediction_string(p)?)
}
