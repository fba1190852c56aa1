use super::prediction::{DEMO_ALPHA, EXPERT_ALPHA, panels_of, top_experts};
use super::*;

/// `<tag` occurrences whose element text contains every one of `attrs`.
fn count(svg: &str, tag: &str, attrs: &[&str]) -> usize {
    svg.split('<')
        .filter(|e| e.starts_with(tag) && attrs.iter().all(|a| e.contains(a)))
        .count()
}

fn hex(c: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

#[test]
fn band_of_a_straight_line_is_offset_by_k_sigma_along_the_normal() {
    // Along +x the normal is +y: σ_n² = Σ_yy = 0.01, so ±2σ = ±0.2 in y, whatever Σ_xx.
    let mean: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, 1.0)).collect();
    let cov = vec![[4.0, 0.0, 0.01]; 5];
    let poly = band_polygon(&mean, &cov, 2.0);
    assert_eq!(poly.len(), 10);
    for (i, p) in poly.iter().enumerate() {
        let want_y = if i < 5 { 1.2 } else { 0.8 };
        assert!((p.1 - want_y).abs() < 1e-12, "{i}: {p:?}");
    }
    // The `−` side runs back: the outline closes at the start.
    assert!((poly[9].0 - 0.0).abs() < 1e-12 && (poly[4].0 - 4.0).abs() < 1e-12);
    // A diagonal path and an isotropic covariance: the offset is σ along (−1, 1)/√2.
    let diag: Vec<(f64, f64)> = (0..3).map(|i| (i as f64, i as f64)).collect();
    let poly = band_polygon(&diag, &[[0.25, 0.0, 0.25]; 3], 1.0);
    let s = 0.5 / 2f64.sqrt();
    assert!((poly[1].0 - (1.0 - s)).abs() < 1e-12 && (poly[1].1 - (1.0 + s)).abs() < 1e-12);
    // Negative variance or a single point: no band.
    assert!(band_polygon(&mean, &[[0.0, 0.0, -1.0]; 5], 2.0).is_empty());
    assert!(band_polygon(&mean[..1], &cov[..1], 2.0).is_empty());
}

#[test]
fn bounds_keep_the_aspect_ratio_and_pad() {
    let (x0, x1, y0, y1) = bounds([(0.0, 0.0), (2.0, 1.0)].into_iter(), 0.0, 1.0);
    assert!((x1 - x0 - 2.0).abs() < 1e-12 && (y1 - y0 - 2.0).abs() < 1e-12);
    assert!((y0 + y1 - 1.0).abs() < 1e-12, "centred on y = 0.5");
    let (x0, x1, ..) = bounds([(0.0, 0.0), (1.0, 1.0)].into_iter(), 0.1, 0.0);
    assert!((x0 + 0.1).abs() < 1e-12 && (x1 - 1.1).abs() < 1e-12);
    assert_eq!(bounds(std::iter::empty(), 0.1, 1.0), (0.0, 1.0, 0.0, 1.0));
}

#[test]
fn the_datasets_drawn_are_the_two_or_three_largest_coefficients() {
    assert_eq!(top_experts(&[0.05, 0.6, 0.3, 0.05]), [1, 2]);
    assert_eq!(top_experts(&[0.1, 0.5, 0.3, 0.1]), [1, 2, 0]);
    assert_eq!(top_experts(&[0.2, 0.45, 0.35]), [1, 2, 0]);
    assert_eq!(top_experts(&[f64::NAN, 0.2]), [1, 0]);
    assert_eq!(top_experts(&[1.0]), [0]);
}

#[test]
fn panels_follow_the_number_of_outputs() {
    assert_eq!(panels_of(2), [(0, 1)]);
    assert_eq!(panels_of(3), [(1, 2)]);
    assert_eq!(panels_of(4), [(1, 2), (1, 3)]);
    assert_eq!(panels_of(6), [(1, 2), (1, 3)]);
}

#[test]
fn errors_use_a_log_scale_beyond_a_range_of_100() {
    let items: Vec<String> = ["a", "b"].map(String::from).to_vec();
    let wide = [MethodErrors::new("BCM", vec![0.001, 0.5])];
    let narrow = [MethodErrors::new("BCM", vec![0.1, 0.5])];
    assert!(errors_log_scale(&wide));
    assert!(!errors_log_scale(&narrow));
    let svg = errors_string(&items, &wide, "mm").unwrap();
    assert!(svg.contains("(log scale)"));
    assert!(
        !errors_string(&items, &narrow, "mm")
            .unwrap()
            .contains("(log scale)")
    );
    // One dot per item and method, plus one per legend entry.
    let m = [
        MethodErrors::new("BCM", vec![0.1, 0.2]),
        MethodErrors::new("TP-GMM", vec![0.3, 0.4]),
    ];
    let svg = errors_string(&items, &m, "mm").unwrap();
    assert_eq!(count(&svg, "circle", &[&hex(GREEN)]), 3);
    assert_eq!(count(&svg, "circle", &[&hex(GREY)]), 3);
}

#[test]
fn errors_and_coefficients_reject_bad_data() {
    let items: Vec<String> = vec!["a".into(), "b".into()];
    let short = [MethodErrors::new("BCM", vec![0.1])];
    assert!(matches!(
        errors_string(&items, &short, "m"),
        Err(MpfuseError::Invalid { .. })
    ));
    let nan = [MethodErrors::new("BCM", vec![0.1, f64::NAN])];
    assert!(matches!(
        errors_string(&items, &nan, "m"),
        Err(MpfuseError::Invalid { .. })
    ));
    assert!(matches!(
        errors_string(&[], &[], "m"),
        Err(MpfuseError::Invalid { .. })
    ));
    assert!(matches!(
        coefficients_string(&[CoefficientPoint::new("a", f64::INFINITY, 0.5)]),
        Err(MpfuseError::Invalid { .. })
    ));
    assert!(matches!(
        coefficients_string(&[]),
        Err(MpfuseError::Invalid { .. })
    ));
}

#[test]
fn coefficients_draw_one_dot_per_point_in_the_expert_colour() {
    let pts = [
        CoefficientPoint::new("near", 0.2, 0.7),
        CoefficientPoint::new("far", 1.5, 0.1),
        CoefficientPoint::new("near", 0.3, 0.6),
    ];
    let svg = coefficients_string(&pts).unwrap();
    // Points plus one legend dot per expert.
    assert_eq!(count(&svg, "circle", &[&hex(dataset_colour(0))]), 3);
    assert_eq!(count(&svg, "circle", &[&hex(dataset_colour(1))]), 2);
}

fn plot_3d() -> PredictionPlot {
    let line = |dy: f64| -> Vec<Vec<f64>> {
        (0..10)
            .map(|i| {
                let t = i as f64 / 9.0;
                vec![t, t, dy + 0.1 * t, 0.2 * (1.0 - t)]
            })
            .collect()
    };
    let mut cov = vec![0.0; 9];
    cov[0] = 1e-4;
    cov[4] = 1e-4;
    cov[8] = 1e-4;
    PredictionPlot {
        title: "test".into(),
        columns: ["t", "x", "y", "z"].map(String::from).to_vec(),
        unit: Some("m".into()),
        fused: CurvePlot {
            points: line(0.0),
            cov: vec![cov; 10],
        },
        fused_label: "fused".into(),
        band_label: "band".into(),
        experts: (0..3)
            .map(|k| ExpertCurve {
                name: format!("e{k}"),
                index: k,
                weight: 0.3,
                points: line(0.05 * k as f64),
            })
            .collect(),
        task_frame: Some(FramePlot {
            origin: vec![1.0, 0.1, 0.0],
            axes: vec![
                vec![1.0, 0.0, 0.0],
                vec![0.0, 1.0, 0.0],
                vec![0.0, 0.0, 1.0],
            ],
        }),
        tool_frames: Vec::new(),
        demos: vec![DemoGroup {
            dataset: "e1".into(),
            index: 1,
            demos: vec![line(0.2), line(0.3)],
        }],
    }
}

#[test]
fn prediction_draws_every_expert_demo_band_and_frame_per_panel() {
    let p = plot_3d();
    let svg = prediction_string(&p).unwrap();
    let op = |a: f64| format!("opacity=\"{a}\"");
    // Two panels (x–y, x–z); each expert once per panel plus its legend swatch.
    for k in 0..3 {
        assert_eq!(
            count(
                &svg,
                "polyline",
                &[&hex(dataset_colour(k)), &op(EXPERT_ALPHA)]
            ),
            3,
            "expert {k}"
        );
    }
    // Two demonstrations per panel, plus the legend swatch.
    assert_eq!(
        count(
            &svg,
            "polyline",
            &[&hex(dataset_colour(1)), &op(DEMO_ALPHA)]
        ),
        5
    );
    // One band polygon per panel.
    assert_eq!(count(&svg, "polygon", &[&hex(BLACK)]), 2);
    // Task frame: top view shows x′ and y′, side view x′ and z′ (y′ is normal to it); the
    // legend names all three once.
    assert_eq!(svg.matches("x′").count(), 2 + 1);
    assert_eq!(svg.matches("y′").count(), 1 + 1);
    assert_eq!(svg.matches("z′").count(), 1 + 1);
    assert!(svg.contains("x [m]") && svg.contains("z [m]"));
}

#[test]
fn prediction_rejects_inconsistent_rows() {
    let mut p = plot_3d();
    p.experts[1].points[3].pop();
    assert!(matches!(
        prediction_string(&p),
        Err(MpfuseError::Invalid { .. })
    ));
    let mut p = plot_3d();
    p.fused.points[0][1] = f64::NAN;
    assert!(matches!(
        prediction_string(&p),
        Err(MpfuseError::Invalid { .. })
    ));
    let mut p = plot_3d();
    p.fused.cov.pop();
    assert!(matches!(
        prediction_string(&p),
        Err(MpfuseError::Invalid { .. })
    ));
}

#[test]
fn an_unwritable_path_is_an_io_error() {
    let p = plot_3d();
    let e = prediction_svg("/nonexistent-dir-mpfuse/x.svg", &p).unwrap_err();
    assert!(matches!(e, MpfuseError::Io { .. }), "{e}");
}

#[test]
fn tool_frames_are_drawn_along_the_path_axis_by_axis() {
    use super::prediction::TOOL_AXIS_COLOURS;
    let mut p = plot_3d();
    // Two tool frames pointing along the base axes: in the top view (x–y) the tool's z axis is
    // normal to the panel and not drawn, in the side view (x–z) its y axis is not.
    let identity = vec![
        vec![1.0, 0.0, 0.0],
        vec![0.0, 1.0, 0.0],
        vec![0.0, 0.0, 1.0],
    ];
    p.tool_frames = vec![
        FramePlot {
            origin: vec![0.0, 0.0, 0.2],
            axes: identity.clone(),
        },
        FramePlot {
            origin: vec![1.0, 0.1, 0.0],
            axes: identity,
        },
    ];
    let svg = prediction_string(&p).unwrap();
    let n = |c: RGBColor| count(&svg, "polyline", &[&hex(c)]);
    let (x, y, z) = (
        n(TOOL_AXIS_COLOURS[0]),
        n(TOOL_AXIS_COLOURS[1]),
        n(TOOL_AXIS_COLOURS[2]),
    );
    // Legend: one arrow (shaft + head) per axis colour.
    let legend = 2;
    assert_eq!(x - legend, 2 * (y - legend), "x {x}, y {y}, z {z}");
    assert_eq!(y, z, "x {x}, y {y}, z {z}");
    assert!(y > legend, "the tool's y axis is drawn in the top view");
    assert!(svg.contains("tool z axis (learned orientation)"));
    // Without tool frames nothing of theirs is drawn.
    let plain = prediction_string(&plot_3d()).unwrap();
    assert_eq!(count(&plain, "polyline", &[&hex(TOOL_AXIS_COLOURS[2])]), 0);
    // A tool frame on a 2-D trajectory or with a non-finite axis is an input error.
    p.tool_frames[0].axes[1][2] = f64::NAN;
    assert!(matches!(
        prediction_string(&p),
        Err(MpfuseError::Invalid { .. })
    ));
}
