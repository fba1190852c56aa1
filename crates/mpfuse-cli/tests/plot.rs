//! `predict --plot` and `check`'s joint-limit margins, end to end on the example library.

mod common;

use serde_json::Value;

use common::{manifest, ok, p, run};

/// A task between the datasets `near` and `far` of the example.
const TASK: &str = "0.38,-0.26,0.995,0.0998";

/// Parses the whole document; panics on any XML error (unbalanced or misnamed end tags,
/// bad attributes, junk after the root).
fn assert_well_formed(svg: &str) {
    let mut reader = quick_xml::Reader::from_str(svg);
    let mut depth = 0i64;
    let mut roots = 0;
    loop {
        match reader.read_event() {
            Ok(quick_xml::events::Event::Start(_)) => {
                if depth == 0 {
                    roots += 1;
                }
                depth += 1;
            }
            Ok(quick_xml::events::Event::End(_)) => depth -= 1,
            Ok(quick_xml::events::Event::Empty(e)) => {
                for a in e.attributes() {
                    a.expect("well-formed attribute");
                }
            }
            Ok(quick_xml::events::Event::Eof) => break,
            Ok(_) => {}
            Err(e) => panic!("not well-formed XML at {}: {e}", reader.buffer_position()),
        }
    }
    assert_eq!((depth, roots), (0, 1), "one balanced root element");
}

/// `<tag …>` elements whose attributes contain every one of `attrs`.
fn count(svg: &str, tag: &str, attrs: &[&str]) -> usize {
    svg.split('<')
        .filter(|e| e.starts_with(tag) && attrs.iter().all(|a| e.contains(a)))
        .count()
}

/// `#RRGGBB` of dataset `k`'s colour.
fn colour(k: usize) -> String {
    let c = mpfuse::plot::dataset_colour(k);
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

#[test]
fn predict_plot_draws_experts_demos_band_and_frame() {
    let dir = tempfile::tempdir().unwrap();
    let model = p(&dir, "ex.mpf");
    ok(&["train", &manifest(), "-o", &model, "--seed", "7"]);
    let svg_path = p(&dir, "pred.svg");
    let o = ok(&[
        "predict",
        &model,
        "--task",
        TASK,
        "--steps",
        "40",
        "--json",
        "--plot",
        &svg_path,
        "--plot-manifest",
        &manifest(),
    ]);
    let doc: Value = serde_json::from_str(&o.stdout).unwrap();
    assert!(o.stderr.contains("wrote"), "{}", o.stderr);
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    assert_well_formed(&svg);
    // 3-D library: two panels (x–y, x–z). Each expert's retrieval once per panel, plus its
    // legend swatch, faint (opacity 0.75) in its dataset's colour.
    let experts = doc["experts"].as_array().unwrap();
    assert_eq!(experts.len(), 3);
    for k in 0..3 {
        assert_eq!(
            count(&svg, "polyline", &[&colour(k), "opacity=\"0.75\""]),
            3,
            "expert {k}"
        );
    }
    // Demonstrations: the two datasets with the largest coefficients (4 demos each in the
    // example), plus the third only if it has >= 10 % of the sum.
    let w: Vec<f64> = experts
        .iter()
        .map(|e| e["weight"].as_f64().unwrap())
        .collect();
    let mut order: Vec<usize> = (0..3).collect();
    order.sort_by(|a, b| w[*b].total_cmp(&w[*a]));
    let sum: f64 = w.iter().sum();
    for (rank, &k) in order.iter().enumerate() {
        let drawn = rank < 2 || w[k] >= 0.1 * sum;
        let n = count(&svg, "polyline", &[&colour(k), "opacity=\"0.3\""]);
        assert_eq!(
            n,
            if drawn { 4 * 2 + 1 } else { 0 },
            "dataset {k}, weights {w:?}"
        );
    }
    // The band (one polygon per panel), the task frame's axes, labels with units.
    assert_eq!(count(&svg, "polygon", &["#000000"]), 2);
    assert!(svg.contains("x′") && svg.contains("z′"));
    assert!(svg.contains("x [m]") && svg.contains("y [m]") && svg.contains("z [m]"));
    assert!(svg.contains("task frame at Q*"));
    // The example teaches the tool's orientation: its frame is drawn at 8 waypoints, each
    // axis an arrow (shaft + head) in its colour, plus a legend arrow per axis; the tool's x
    // axis (horizontal, along ±x mostly) shows in both panels.
    for name in ["x", "y", "z"] {
        assert!(
            svg.contains(&format!("tool {name} axis (learned orientation)")),
            "{name}"
        );
    }
    let red = count(&svg, "polyline", &["#EB0000"]);
    assert!(red >= 2 * 8 + 2, "tool x arrows: {red} polylines");

    // Without the manifest no demonstrations are drawn (the model file keeps none).
    let bare = p(&dir, "bare.svg");
    ok(&[
        "predict",
        &model,
        "--task",
        TASK,
        "-o",
        &p(&dir, "t.csv"),
        "--plot",
        &bare,
    ]);
    let svg = std::fs::read_to_string(&bare).unwrap();
    assert_well_formed(&svg);
    assert_eq!(count(&svg, "polyline", &["opacity=\"0.3\""]), 0);
    assert_eq!(
        count(&svg, "polyline", &[&colour(0), "opacity=\"0.75\""]),
        3
    );
}

#[test]
fn predict_plot_errors_are_typed() {
    let dir = tempfile::tempdir().unwrap();
    let model = p(&dir, "ex.mpf");
    ok(&["train", &manifest(), "-o", &model, "--seed", "7"]);
    // An unwritable picture is an output error (exit 5), naming the path.
    let bad = "/nonexistent-mpfuse-dir/pred.svg";
    let o = run(&["predict", &model, "--task", TASK, "--plot", bad]);
    assert_eq!(o.code, 5, "{}", o.stderr);
    assert!(
        o.stderr.contains("cannot write output") && o.stderr.contains(bad),
        "{}",
        o.stderr
    );
    // --plot-manifest needs --plot (usage, exit 2); a missing manifest is an input error (3).
    let o = run(&[
        "predict",
        &model,
        "--task",
        TASK,
        "--plot-manifest",
        &manifest(),
    ]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    let o = run(&[
        "predict",
        &model,
        "--task",
        TASK,
        "--plot",
        &p(&dir, "x.svg"),
        "--plot-manifest",
        "no/such.toml",
    ]);
    assert_eq!(o.code, 3, "{}", o.stderr);
    assert!(!dir.path().join("x.svg").exists());
}

#[test]
fn check_reports_joint_limit_margins_and_enforces_a_minimum() {
    let dir = tempfile::tempdir().unwrap();
    let model = p(&dir, "ex.mpf");
    ok(&["train", &manifest(), "-o", &model, "--seed", "7"]);
    let traj = p(&dir, "t.csv");
    ok(&[
        "predict", &model, "--task", TASK, "--steps", "30", "-o", &traj,
    ]);
    let o = run(&["check", &traj, "--json"]);
    let r: Value = serde_json::from_str(&o.stdout).unwrap();
    let margins = r["joint_margins"].as_array().unwrap();
    assert_eq!(margins.len(), 7);
    let min = margins
        .iter()
        .map(|m| m["min_margin_rad"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    assert!((min - r["min_joint_limit_margin_rad"].as_f64().unwrap()).abs() < 1e-12);
    for (a, m) in margins.iter().enumerate() {
        assert_eq!(m["axis"], a + 1);
        let f = m["min_margin_fraction"].as_f64().unwrap();
        assert!((0.0..=0.5 + 1e-9).contains(&f) || f < 0.0, "{m}");
        // Every warning is printed on stderr.
        if m["warning"] == true {
            assert!(
                o.stderr.contains(&format!("warning: axis {}", a + 1)),
                "{}",
                o.stderr
            );
        }
    }
    // Requiring more margin than the trajectory has: not feasible, exit 1.
    let need = (min.to_degrees() + 1.0).max(1.0).to_string();
    let o = run(&["check", &traj, "--json", "--min-limit-margin", &need]);
    assert_eq!(o.code, 1, "{}", o.stderr);
    let r: Value = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(
        (r["feasible"].clone(), r["limit_margin_violated"].clone()),
        (false.into(), true.into())
    );
    // Text output names the margins per joint and the violated minimum.
    let o = run(&["check", &traj, "--min-limit-margin", &need]);
    assert!(
        o.stdout
            .contains("joint-limit margins (deg, % of range, waypoint): a1 "),
        "{}",
        o.stdout
    );
    assert!(
        o.stdout.contains("is below --min-limit-margin"),
        "{}",
        o.stdout
    );
    // A negative margin is a usage error.
    assert_eq!(run(&["check", &traj, "--min-limit-margin", "-1"]).code, 2);
}
