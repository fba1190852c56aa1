//! SVG figures with plotters (SVG backend only; text is written as `<text>`, no system fonts).
//!
//! One function per figure of the paper's section 5; each takes the scenario and the run's
//! [`Outcome`] and writes one SVG file. The colours and drawing primitives are the facade's
//! shared [`mpfuse::plot`] (feature `plot`): origin frames pink, task frames green (as the
//! paper), datasets by a fixed palette, the fused prediction green, TP-GMM grey, ground truth black.

use std::error::Error;
use std::path::Path;

use mpfuse::plot::{
    self, BLUE_BAR, Chart2d, GREEN, GREY, PINK, RED_BAR, YELLOW, bar_chart as bar_panel, bounds,
};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::BenchError;
use crate::geom::Frame;
use crate::outcome::{FUSION_RULES, Outcome, TPGMM};
use crate::scenario::{Scenario, Trajectory};

type DynResult = Result<(), Box<dyn Error>>;
type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

pub use mpfuse::plot::{dataset_colour, method_colour};

fn wrap(figure: &str, r: DynResult) -> Result<(), BenchError> {
    r.map_err(|e| BenchError::Plot {
        figure: figure.to_string(),
        message: e.to_string(),
    })
}

fn xy(traj: &Trajectory, ax: (usize, usize)) -> Vec<(f64, f64)> {
    traj.points.iter().map(|p| (p[ax.0], p[ax.1])).collect()
}

/// Draws a frame as an arrow along its x axis of length `len` and a dot at its origin.
fn draw_frame(
    chart: &mut Chart2d<'_, SVGBackend<'_>>,
    f: &Frame,
    len: f64,
    colour: RGBColor,
) -> DynResult {
    plot::draw_frame(
        chart,
        (f.position[0], f.position[1]),
        f.yaw_rad,
        len,
        colour,
    )
}

/// Fig. 3: every dataset's demonstrations with their origin (pink) and task frames (green).
pub fn fig3_datasets(s: &Scenario, path: &Path) -> Result<(), BenchError> {
    wrap("fig3", fig3_inner(s, path))
}

fn fig3_inner(s: &Scenario, path: &Path) -> DynResult {
    let root = SVGBackend::new(path, (900, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let pts = s
        .datasets
        .iter()
        .flat_map(|d| d.demos.iter())
        .flat_map(|d| xy(&d.traj, (0, 1)));
    let (x0, x1, y0, y1) = bounds(pts, 0.06, 820.0 / 600.0);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "Fig. 3: {} datasets × {} demonstrations (origin frame pink, task frames green)",
                s.datasets.len(),
                s.datasets.first().map_or(0, |d| d.demos.len())
            ),
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(format!("x [{}]", s.unit))
        .y_desc(format!("y [{}]", s.unit))
        .draw()?;
    for (k, d) in s.datasets.iter().enumerate() {
        let col = dataset_colour(k);
        for demo in &d.demos {
            chart.draw_series(std::iter::once(PathElement::new(
                xy(&demo.traj, (0, 1)),
                col.stroke_width(1),
            )))?;
        }
        for demo in &d.demos {
            draw_frame(&mut chart, &demo.target, 0.5, GREEN)?;
        }
        if let Some(last) = d.demos.first() {
            let p = &last.target.position;
            chart.draw_series(std::iter::once(Text::new(
                d.name.clone(),
                (p[0] + 0.3, p[1] + 0.9),
                ("sans-serif", 14).into_font().color(&col),
            )))?;
        }
    }
    if let Some(d) = s.datasets.first().and_then(|d| d.demos.first()) {
        draw_frame(&mut chart, &d.start, 0.8, PINK)?;
    }
    root.present()?;
    Ok(())
}

/// Splits the root into a 2 × ⌈n/2⌉ grid of panels.
fn panels<'a>(root: &Area<'a>, n: usize) -> Vec<Area<'a>> {
    let rows = n.div_ceil(2).max(1);
    root.split_evenly((rows, 2))
}

/// Fig. 4: for each test frame, every dataset's own retrieved trajectory.
pub fn fig4_retrieved(s: &Scenario, out: &Outcome, path: &Path) -> Result<(), BenchError> {
    wrap("fig4", fig45_inner(s, out, path, false))
}

/// Fig. 5: for each test frame, the fused trajectories (every rule), TP-GMM and the ground truth.
pub fn fig5_fused(s: &Scenario, out: &Outcome, path: &Path) -> Result<(), BenchError> {
    wrap("fig5", fig45_inner(s, out, path, true))
}

fn fig45_inner(s: &Scenario, out: &Outcome, path: &Path, fused: bool) -> DynResult {
    let n = out.queries.len();
    let h = 420 * n.div_ceil(2) as u32 + 40;
    let root = SVGBackend::new(path, (1100, h)).into_drawing_area();
    root.fill(&WHITE)?;
    let title = if fused {
        "Fig. 5: fused trajectories (BCM green, other rules dashed colours), TP-GMM grey, truth black"
    } else {
        "Fig. 4: each dataset's retrieved trajectory for the test frame (green); origin frame pink"
    };
    let (top, body) = root.split_vertically(40);
    top.draw(&Text::new(title, (10, 12), ("sans-serif", 18)))?;
    for (q, area) in out.queries.iter().zip(panels(&body, n)) {
        let test = &s.tests[q.test_idx];
        let mut pts: Vec<(f64, f64)> = xy(&test.truth, (0, 1));
        if fused {
            for m in &q.methods {
                pts.extend(xy(&m.traj, (0, 1)));
            }
        } else {
            for e in &q.experts {
                pts.extend(xy(&e.traj, (0, 1)));
            }
        }
        let (x0, x1, y0, y1) = bounds(pts.into_iter(), 0.05, 480.0 / 330.0);
        let mut chart = ChartBuilder::on(&area)
            .caption(
                format!("{} (test frame {})", test.label, q.test_idx + 1),
                ("sans-serif", 15),
            )
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(40)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart.configure_mesh().max_light_lines(2).draw()?;
        if fused {
            for rule in FUSION_RULES.iter().filter(|r| **r != "BCM") {
                if let Some(m) = q.method(rule) {
                    let col = method_colour(rule);
                    chart
                        .draw_series(DashedLineSeries::new(
                            xy(&m.traj, (0, 1)),
                            6,
                            4,
                            col.stroke_width(2),
                        ))?
                        .label(*rule)
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2))
                        });
                }
            }
            if let Some(m) = q.method(TPGMM) {
                chart
                    .draw_series(LineSeries::new(xy(&m.traj, (0, 1)), GREY.stroke_width(2)))?
                    .label(TPGMM)
                    .legend(|(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], GREY.stroke_width(2))
                    });
            }
            chart
                .draw_series(LineSeries::new(
                    xy(&test.truth, (0, 1)),
                    BLACK.stroke_width(2),
                ))?
                .label("truth")
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(2))
                });
            if let Some(m) = q.method("BCM") {
                chart
                    .draw_series(LineSeries::new(xy(&m.traj, (0, 1)), GREEN.stroke_width(3)))?
                    .label("BCM (paper)")
                    .legend(|(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], GREEN.stroke_width(3))
                    });
            }
        } else {
            for (k, e) in q.experts.iter().enumerate() {
                let col = dataset_colour(k);
                chart
                    .draw_series(LineSeries::new(xy(&e.traj, (0, 1)), col.stroke_width(1)))?
                    .label(e.dataset.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2))
                    });
            }
        }
        draw_frame(&mut chart, &test.target, 0.6, GREEN)?;
        draw_frame(&mut chart, &test.start, 0.6, PINK)?;
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 11))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// Fig. 6: per test frame, each expert's confidence interval (red), the coefficient BCM applies
/// to its mean (blue) and its share of the information over the prior (blue).
pub fn fig6_weights(out: &Outcome, path: &Path) -> Result<(), BenchError> {
    wrap("fig6", fig6_inner(out, path))
}

fn fig6_inner(out: &Outcome, path: &Path) -> DynResult {
    let n = out.queries.len();
    let root = SVGBackend::new(path, (1100, 260 * n as u32 + 40)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, body) = root.split_vertically(40);
    top.draw(&Text::new(
        "Fig. 6: confidence interval (red, mean 1.96σ_k over Θ), BCM coefficient σ_k⁻² σ_*² and information share (blue) per dataset",
        (10, 12),
        ("sans-serif", 17),
    ))?;
    for (q, row) in out
        .queries
        .iter()
        .zip(body.split_evenly((n.max(1), 3)).chunks(3))
    {
        let names: Vec<String> = q.experts.iter().map(|e| e.dataset.clone()).collect();
        let iv: Vec<f64> = q.experts.iter().map(|e| e.interval).collect();
        let w: Vec<f64> = q.experts.iter().map(|e| e.coefficient).collect();
        let share: Vec<f64> = q.experts.iter().map(|e| e.information_share).collect();
        bar_panel(
            &row[0],
            &format!("{}: confidence interval", q.label),
            &names,
            &iv,
            RED_BAR,
            &[],
            "interval",
        )?;
        bar_panel(
            &row[1],
            &format!("{}: BCM coefficient", q.label),
            &names,
            &w,
            BLUE_BAR,
            &[],
            "coefficient",
        )?;
        bar_panel(
            &row[2],
            &format!("{}: information share", q.label),
            &names,
            &share,
            BLUE_BAR,
            &[],
            "share",
        )?;
    }
    root.present()?;
    Ok(())
}

/// Fig. 7: per test frame, each dataset's error (yellow), TP-GMM (grey) and the fused BCM (green).
pub fn fig7_errors(out: &Outcome, path: &Path) -> Result<(), BenchError> {
    wrap("fig7", fig7_inner(out, path))
}

fn fig7_inner(out: &Outcome, path: &Path) -> DynResult {
    let n = out.queries.len();
    let root = SVGBackend::new(path, (1100, 330 * n.div_ceil(2) as u32 + 40)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, body) = root.split_vertically(40);
    top.draw(&Text::new(
        format!("Fig. 7: RMS trajectory error [{}] per dataset (yellow), TP-GMM (grey), fused BCM (green)", out.unit),
        (10, 12),
        ("sans-serif", 17),
    ))?;
    for (q, area) in out.queries.iter().zip(panels(&body, n)) {
        let mut names: Vec<String> = q
            .experts
            .iter()
            .map(|e| e.dataset.trim_start_matches('D').to_string())
            .collect();
        let mut vals: Vec<f64> = q.experts.iter().map(|e| e.error).collect();
        let mut hl = Vec::new();
        for (name, col) in [(TPGMM, GREY), ("BCM", GREEN)] {
            if let Some(m) = q.method(name) {
                hl.push((vals.len(), col));
                names.push(if name == TPGMM {
                    "TP".into()
                } else {
                    "BCM".into()
                });
                vals.push(m.error);
            }
        }
        bar_panel(
            &area,
            &q.label,
            &names,
            &vals,
            YELLOW,
            &hl,
            &format!("RMS error [{}]", out.unit),
        )?;
    }
    root.present()?;
    Ok(())
}

/// Figs. 13 and 16: error at the target (mm) per target, mean ± std over the trials of a target,
/// for every method; reference lines at 0.2 mm (aerospace assembly precision) and 0.35 mm.
pub fn fig_target_errors(
    out: &Outcome,
    n_targets: usize,
    target_of: &[usize],
    title: &str,
    path: &Path,
) -> Result<(), BenchError> {
    wrap(title, target_inner(out, n_targets, target_of, title, path))
}

/// Mean and standard deviation (population) of `v`.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    (
        m,
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt(),
    )
}

/// Per method (outer, in the order of the outcome), per target: the end errors (mm) of its trials,
/// horizontal only (`lateral`) or in 3-D.
pub fn end_errors_mm(
    out: &Outcome,
    n_targets: usize,
    target_of: &[usize],
    lateral: bool,
) -> Vec<(String, Vec<Vec<f64>>)> {
    let Some(first) = out.queries.first() else {
        return Vec::new();
    };
    first
        .methods
        .iter()
        .map(|m| {
            let mut per = vec![Vec::new(); n_targets];
            for q in &out.queries {
                if let Some(r) = q.method(&m.method) {
                    per[target_of[q.test_idx]].push(
                        1000.0
                            * if lateral {
                                r.lateral_error
                            } else {
                                r.end_error
                            },
                    );
                }
            }
            (m.method.clone(), per)
        })
        .collect()
}

fn target_inner(
    out: &Outcome,
    n_targets: usize,
    target_of: &[usize],
    title: &str,
    path: &Path,
) -> DynResult {
    let root = SVGBackend::new(path, (1100, 820)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, body) = root.split_vertically(36);
    top.draw(&Text::new(title, (10, 10), ("sans-serif", 17)))?;
    let halves = body.split_evenly((2, 1));
    target_chart(
        &halves[0],
        &end_errors_mm(out, n_targets, target_of, true),
        n_targets,
        "horizontal (x–y) error at the target [mm]",
    )?;
    target_chart(
        &halves[1],
        &end_errors_mm(out, n_targets, target_of, false),
        n_targets,
        "3-D error at the target [mm]",
    )?;
    root.present()?;
    Ok(())
}

fn target_chart(
    area: &Area<'_>,
    series: &[(String, Vec<Vec<f64>>)],
    n_targets: usize,
    y_desc: &str,
) -> DynResult {
    let top = series
        .iter()
        .flat_map(|(_, per)| {
            per.iter().map(|v| {
                let (m, s) = mean_std(v);
                m + s
            })
        })
        .fold(0.4f64, f64::max)
        * 1.35;
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(0.5..(n_targets as f64 + 0.5), 0.0..top)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n_targets)
        .x_label_formatter(&|x| format!("{}", x.round() as i64))
        .x_desc("target")
        .y_desc(y_desc)
        .draw()?;
    for lim in [0.2, 0.35] {
        chart.draw_series(DashedLineSeries::new(
            vec![(0.5, lim), (n_targets as f64 + 0.5, lim)],
            8,
            5,
            RED.stroke_width(1),
        ))?;
    }
    let n_series = series.len().max(1) as f64;
    let width = 0.8 / n_series;
    for (si, (name, per)) in series.iter().enumerate() {
        let col = method_colour(name);
        let off = -0.4 + width * (si as f64 + 0.5);
        chart
            .draw_series(per.iter().enumerate().map(|(t, v)| {
                let x = t as f64 + 1.0 + off;
                let (m, _) = mean_std(v);
                Rectangle::new(
                    [(x - width * 0.42, 0.0), (x + width * 0.42, m)],
                    col.filled(),
                )
            }))?
            .label(name.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], col.filled()));
        chart.draw_series(
            per.iter()
                .enumerate()
                .filter(|(_, v)| v.len() > 1)
                .map(|(t, v)| {
                    let x = t as f64 + 1.0 + off;
                    let (m, s) = mean_std(v);
                    PathElement::new(
                        vec![(x, (m - s).max(0.0)), (x, m + s)],
                        BLACK.stroke_width(1),
                    )
                }),
        )?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

/// Figs. 11 / 14–15: top (x–y) and side (x–z) views of the demonstrations (grey) and the fused
/// BCM trajectories (colours), targets as green squares (true) and crosses (queried).
pub fn fig_assembly_views(
    s: &Scenario,
    out: &Outcome,
    title: &str,
    path: &Path,
) -> Result<(), BenchError> {
    wrap(title, views_inner(s, out, title, path))
}

fn views_inner(s: &Scenario, out: &Outcome, title: &str, path: &Path) -> DynResult {
    let root = SVGBackend::new(path, (1200, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, body) = root.split_vertically(36);
    top.draw(&Text::new(title, (10, 10), ("sans-serif", 17)))?;
    let halves = body.split_evenly((1, 2));
    for (area, ax, name) in [
        (&halves[0], (0usize, 1usize), "top view (x–y)"),
        (&halves[1], (0, 2), "side view (x–z)"),
    ] {
        let demo_pts = s
            .datasets
            .iter()
            .flat_map(|d| d.demos.iter())
            .flat_map(|d| xy(&d.traj, ax));
        let (x0, x1, y0, y1) = bounds(demo_pts, 0.05, 560.0 / 470.0);
        let mut chart = ChartBuilder::on(area)
            .caption(name, ("sans-serif", 14))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(55)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(format!("x [{}]", s.unit))
            .y_desc(if ax.1 == 1 { "y [m]" } else { "z [m]" })
            .max_light_lines(2)
            .draw()?;
        for d in s.datasets.iter().flat_map(|d| d.demos.iter()) {
            chart.draw_series(std::iter::once(PathElement::new(
                xy(&d.traj, ax),
                GREY.mix(0.6).stroke_width(1),
            )))?;
        }
        for (i, q) in out.queries.iter().enumerate() {
            if let Some(m) = q.method("BCM") {
                let col = dataset_colour(s.tests[q.test_idx].target_idx);
                if i == 0
                    || s.tests[q.test_idx].target_idx
                        != s.tests[out.queries[i - 1].test_idx].target_idx
                {
                    chart.draw_series(std::iter::once(PathElement::new(
                        xy(&m.traj, ax),
                        col.stroke_width(2),
                    )))?;
                }
            }
            let t = &s.tests[q.test_idx];
            let (tx, ty) = (t.true_target.position[ax.0], t.true_target.position[ax.1]);
            chart.draw_series(std::iter::once(Rectangle::new(
                [(tx - 0.0015, ty - 0.0015), (tx + 0.0015, ty + 0.0015)],
                GREEN.filled(),
            )))?;
        }
        if let Some(t) = s.tests.first() {
            let (hx, hy) = (t.start.position[ax.0], t.start.position[ax.1]);
            chart.draw_series(std::iter::once(Rectangle::new(
                [(hx - 0.003, hy - 0.003), (hx + 0.003, hy + 0.003)],
                PINK.filled(),
            )))?;
        }
    }
    root.present()?;
    Ok(())
}
