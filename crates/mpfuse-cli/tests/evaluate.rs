//! `mpfuse evaluate` end to end on the example library (`assets/example/`): the table, `--json`,
//! `--csv`, leave-one-dataset-out and the error classes.

mod common;

use serde_json::Value;

use common::{assets, manifest, ok, run};

/// The table row of `method`, split on whitespace (`|` separators dropped).
fn row<'a>(stdout: &'a str, method: &str) -> Vec<&'a str> {
    stdout
        .lines()
        .find(|l| l.split_whitespace().next() == Some(method))
        .unwrap_or_else(|| panic!("no row `{method}` in:\n{stdout}"))
        .split_whitespace()
        .filter(|c| *c != "|")
        .collect()
}

#[test]
fn the_table_has_one_row_per_method_with_every_demo_scored() {
    let m = manifest();
    let o = ok(&["evaluate", &m]);
    assert!(
        o.stdout
            .starts_with("leave-one-demonstration-out on `example-picking`: 12 folds, 3 datasets, 12 demonstrations, K = 3, preset default, seed 0"),
        "{}",
        o.stdout
    );
    assert!(
        o.stdout.contains("columns x, y, z"),
        "units named: {}",
        o.stdout
    );
    for method in [
        "bcm",
        "rbcm",
        "gpoe",
        "poe",
        "grbcm",
        "expert:near",
        "expert:far",
        "expert:inner",
        "tpgmm",
        "promp",
        "average",
        "average+offset",
    ] {
        let r = row(&o.stdout, method);
        assert_eq!(r.len(), 16, "{method}: {r:?}");
        assert_eq!(&r[1..4], ["12", "0", "0"], "{method}: n, fail, skip");
        let v: Vec<f64> = r[4..].iter().map(|c| c.parse().unwrap()).collect();
        // median <= p95 <= worst, for RMS, the end and the path error; all below 10 cm but
        // for the sanity baselines (the average ignores the task: up to 13 cm off at the end).
        for s in [&v[..4], &v[4..8], &v[8..]] {
            assert!(s[0] <= s[2] && s[2] <= s[3], "{method}: {s:?}");
            let bound = if method.starts_with("average") {
                0.2
            } else {
                0.1
            };
            assert!(s[3] < bound, "{method}: {s:?}");
        }
    }
    assert!(
        o.stderr.is_empty(),
        "no progress bar off a terminal: {}",
        o.stderr
    );
}

#[test]
fn json_holds_every_fold_and_the_summary() {
    let m = manifest();
    let o = ok(&[
        "evaluate",
        &m,
        "--fusion",
        "bcm,rbcm",
        "--no-experts",
        "--json",
    ]);
    let v: Value = serde_json::from_str(&o.stdout).expect("JSON");
    assert_eq!(v["folds_kind"], "demo");
    assert_eq!(v["preset"], "default");
    assert_eq!(
        v["methods"],
        serde_json::json!(["bcm", "rbcm", "tpgmm", "promp", "average", "average+offset"])
    );
    assert_eq!(v["folds"].as_array().unwrap().len(), 12);
    let h = &v["folds"][4]["held_out"][0];
    assert_eq!(h["dataset"], "far");
    assert_eq!(h["demo"], 0);
    assert_eq!(
        h["task"],
        serde_json::json!([0.42, -0.3, 0.995004, 0.099833])
    );
    assert_eq!(h["scores"][0]["method"], "bcm");
    assert_eq!(h["scores"][0]["status"], "ok");
    assert!(h["scores"][0]["rms"].as_f64().unwrap() > 0.0);
    let s = &v["summary"][0];
    assert_eq!(s["method"], "bcm");
    assert_eq!(s["n"], 12);
    for key in ["median", "mean", "p95", "worst"] {
        assert!(
            s["rms"][key].is_f64() && s["end"][key].is_f64() && s["path"][key].is_f64(),
            "{key}"
        );
    }
}

#[test]
fn csv_has_one_row_per_demo_and_method_and_seeds_are_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("folds.csv");
    let m = manifest();
    let args = [
        "evaluate",
        &m,
        "--folds",
        "dataset",
        "--fusion",
        "bcm",
        "--no-tpgmm",
        "--seed",
        "3",
        "--csv",
        csv.to_str().unwrap(),
    ];
    let o = ok(&args);
    assert!(
        o.stdout.starts_with("leave-one-dataset-out"),
        "{}",
        o.stdout
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "fold,dataset,demo,file,x,y,cos_yaw,sin_yaw,method,status,rms,end,path,n_fallback,message,angle_rms_deg,angle_end_deg"
    );
    // 12 demonstrations × (bcm + the 2 experts other than the held-out dataset's + ProMP + the
    // 2 sanity baselines).
    assert_eq!(lines.clone().count(), 72);
    assert!(lines.all(|l| l.contains(",ok,")));
    assert!(!row(&o.stdout, "expert:near").is_empty());
    assert_eq!(row(&o.stdout, "expert:near")[1], "8");
    let again = ok(&args);
    assert_eq!(again.stdout, o.stdout);
    assert_eq!(std::fs::read_to_string(&csv).unwrap(), text);
}

#[test]
fn bad_plans_and_flags_are_errors() {
    // One dataset cannot be held out as a whole.
    let dir = tempfile::tempdir().unwrap();
    let one = dir.path().join("one.toml");
    let a = assets();
    let demo = |i: usize| a.join(format!("near/demo-{i}.csv")).display().to_string();
    std::fs::write(
        &one,
        format!(
            "format = 1\n[[datasets]]\nname = \"near\"\n[[datasets.demos]]\nfile = '{}'\ntask = [0.3, -0.3]\n[[datasets.demos]]\nfile = '{}'\ntask = [0.34, -0.3]\n[[datasets.demos]]\nfile = '{}'\ntask = [0.3, -0.26]\n",
            demo(1),
            demo(2),
            demo(3)
        ),
    )
    .unwrap();
    let o = run(&["evaluate", one.to_str().unwrap(), "--folds", "dataset"]);
    assert_eq!(o.code, 3, "{}", o.stderr);
    assert!(
        o.stderr
            .contains("leave-one-dataset-out needs at least 2 datasets"),
        "{}",
        o.stderr
    );
    // ... but leave-one-demonstration-out runs on it.
    let o = ok(&["evaluate", one.to_str().unwrap(), "--fusion", "bcm"]);
    assert_eq!(row(&o.stdout, "bcm")[1], "3");
    let m = manifest();
    let o = run(&["evaluate", &m, "--fusion", "bcm,nope"]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    let o = run(&["evaluate", &m, "--fusion", "bcm,bcm"]);
    assert_eq!(o.code, 3, "{}", o.stderr);
    assert!(o.stderr.contains("given twice"), "{}", o.stderr);
    let o = run(&["evaluate", "no-such.toml"]);
    assert_eq!(o.code, 3, "{}", o.stderr);
}

/// `--plot`: three well-formed SVGs; one dot per held-out demonstration and method (+ one legend
/// dot per method) in the two error charts, and one per expert and fold (+ legend) in Fig. 6.
#[test]
fn plot_writes_the_error_charts_and_the_fig6_view() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("ev.svg");
    let o = ok(&[
        "evaluate",
        &manifest(),
        "--plot",
        &svg.display().to_string(),
    ]);
    assert!(o.stderr.contains("wrote"), "{}", o.stderr);
    let circles = |name: &str| {
        let text = std::fs::read_to_string(dir.path().join(name)).unwrap();
        let mut reader = quick_xml::Reader::from_str(&text);
        loop {
            match reader.read_event() {
                Ok(quick_xml::events::Event::Eof) => break,
                Ok(_) => {}
                Err(e) => panic!("{name}: not well-formed XML: {e}"),
            }
        }
        text.matches("<circle").count()
    };
    // The example: 12 demonstrations, 3 datasets, 12 methods (5 rules, 3 experts, TP-GMM,
    // ProMP and the two sanity baselines).
    assert_eq!(circles("ev.svg"), 12 * 12 + 12);
    assert_eq!(circles("ev-end.svg"), 12 * 12 + 12);
    assert_eq!(circles("ev-fig6.svg"), 12 * 3 + 3);
    // An unwritable picture is an output error (exit 5).
    let bad = dir.path().join("no/such/dir/ev.svg");
    let o = run(&[
        "evaluate",
        &manifest(),
        "--plot",
        &bad.display().to_string(),
    ]);
    assert_eq!(o.code, 5, "{}", o.stderr);
}

/// On a real shape (LASA, `assets/lasa/`): the baselines' rows, time normalised to [0, 1], and a
/// verdict that names the method with the lowest mean of each measure.
#[test]
fn lasa_shape_shows_the_baselines_and_a_verdict_that_agrees_with_the_table() {
    let m = assets()
        .join("../lasa/Line/library.toml")
        .display()
        .to_string();
    let o = ok(&[
        "evaluate",
        &m,
        "-k",
        "8",
        "--normalise-time",
        "--fusion",
        "bcm",
        "--no-experts",
    ]);
    assert!(o.stdout.contains("(normalised to [0, 1])"), "{}", o.stdout);
    let methods = ["bcm", "tpgmm", "promp", "average", "average+offset"];
    let mean = |method: &str, group: usize| -> f64 {
        row(&o.stdout, method)[5 + 4 * group].parse().unwrap()
    };
    let verdict = o
        .stdout
        .lines()
        .find(|l| l.starts_with("verdict (lowest mean):"))
        .unwrap_or_else(|| panic!("no verdict in:\n{}", o.stdout));
    for (group, label) in [(0, "RMS"), (2, "path")] {
        let best = methods
            .iter()
            .min_by(|a, b| mean(a, group).total_cmp(&mean(b, group)))
            .unwrap();
        assert!(
            verdict.contains(&format!("{label} {best} (")),
            "{label}: best {best}, verdict `{verdict}`"
        );
    }
    // Without --normalise-time the time stamps are the demonstrations' own (seconds).
    let own = ok(&["evaluate", &m, "-k", "8", "--fusion", "bcm", "--no-experts"]);
    assert!(!own.stdout.contains("normalised"), "{}", own.stdout);
    assert_ne!(row(&own.stdout, "bcm"), row(&o.stdout, "bcm"));
}
