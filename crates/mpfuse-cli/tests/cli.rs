//! End-to-end tests: run the built `mpfuse` binary on the example library in `assets/example/`
//! (train → predict → check → export) and on every bad-input class, asserting messages and exit
//! codes (0 ok, 1 infeasible, 2 usage, 3 input/data, 4 model file; see docs/cli.md).

mod common;

use std::process::Command;

use serde_json::Value;

use common::{BIN, demo, fails, manifest, ok, p, run, tmp};

fn trained(dir: &tempfile::TempDir) -> String {
    let model = p(dir, "example.mpf");
    ok(&["train", &manifest(), "-o", &model, "--seed", "7", "--grbcm"]);
    model
}

#[test]
fn train_predict_check_export() {
    let dir = tmp();
    let model = trained(&dir);

    let info = ok(&["inspect", &model, "--json"]).json();
    assert_eq!(info["kind"], "library");
    assert_eq!(info["format_version"], mpfuse::io::FORMAT_VERSION);
    assert_eq!(info["summary"]["n_experts"], 3);
    assert_eq!(info["summary"]["task_dim"], 4);
    assert_eq!(info["summary"]["gmr_refit"], "AnchorEnd");
    assert_eq!(info["summary"]["theta_end"], "EndPoint");
    assert_eq!(info["summary"]["end_time"], 1.0);

    // JSON on stdout: trajectory plus each expert's weight and interval.
    let pred = ok(&[
        "predict",
        &model,
        "--task",
        "0.38,-0.24,1,0",
        "--steps",
        "25",
        "--json",
    ])
    .json();
    assert_eq!(pred["fusion"], "bcm");
    let experts = pred["experts"].as_array().unwrap();
    assert_eq!(experts.len(), 3);
    // The command line reports exactly what the facade computes for the same model and options
    // (the expert weights sum to 1 by construction, so checking that sum would prove nothing).
    let lib: mpfuse::models::LibraryModel = mpfuse::io::load_model(&model).unwrap();
    let mut opts = mpfuse::framework::PredictOptions::new(mpfuse::bcm::FusionRule::Bcm);
    opts.times = mpfuse::framework::TimeGrid::Uniform { n_steps: 25 };
    let (want, want_traj) = lib
        .predict_trajectory(&[0.38, -0.24, 1.0, 0.0], &opts)
        .unwrap();
    for (k, e) in experts.iter().enumerate() {
        assert_eq!(
            e["weight"].as_f64().unwrap(),
            want.experts[k].weight,
            "expert {k}"
        );
    }
    assert_eq!(
        pred["trajectory"]["mean"],
        serde_json::to_value(&want_traj.mean).unwrap()
    );
    assert!(
        experts
            .iter()
            .all(|e| e["interval_95"].as_f64().unwrap() > 0.0)
    );
    let traj = &pred["trajectory"];
    assert_eq!(traj["t"].as_array().unwrap().len(), 25);
    assert_eq!(traj["covariance"].as_array().unwrap().len(), 25);
    // The path ends near the pick point of the task frame (8 cm above the table).
    let last = traj["mean"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .as_array()
        .unwrap()
        .clone();
    let end: Vec<f64> = last.iter().map(|v| v.as_f64().unwrap()).collect();
    // Measured: 11.5 mm (10.8, −2.9, −2.5 mm) with seed 7; 15 mm catches a 2× regression (the
    // former 3 cm per coordinate let x drift 2.8×).
    let dist = ((end[0] - 0.38).powi(2) + (end[1] + 0.24).powi(2) + (end[2] + 0.02).powi(2)).sqrt();
    assert!(
        dist < 0.015,
        "end {end:?}: {:.1} mm from the pick point",
        dist * 1e3
    );

    // Every rule runs (grbcm thanks to the communication expert trained with `--grbcm`).
    for rule in ["bcm", "rbcm", "gpoe", "poe", "grbcm"] {
        let v = ok(&[
            "predict",
            &model,
            "--task",
            "0.38,-0.24,1,0",
            "--steps",
            "5",
            "--fusion",
            rule,
            "--json",
        ])
        .json();
        assert_eq!(v["fusion"], rule);
    }

    // Exports: CSV, JSON, RAPID.
    let csv = p(&dir, "traj.csv");
    let json = p(&dir, "traj.json");
    let rapid = p(&dir, "traj.mod");
    ok(&[
        "predict",
        &model,
        "--task",
        "0.38,-0.24,1,0",
        "--steps",
        "20",
        "-o",
        &csv,
    ]);
    ok(&[
        "predict",
        &model,
        "--task",
        "0.38,-0.24,1,0",
        "--steps",
        "20",
        "-o",
        &json,
    ]);
    ok(&[
        "predict",
        &model,
        "--task",
        "0.38,-0.24,0.98,0.2",
        "--steps",
        "20",
        "-o",
        &rapid,
    ]);
    let text = std::fs::read_to_string(&csv).unwrap();
    // The example's demonstrations carry the tool orientation: learned, written per waypoint.
    assert!(text.starts_with(
        "t,x,y,z,cov_x_x,cov_x_y,cov_x_z,cov_y_y,cov_y_z,cov_z_z,qw,qx,qy,qz,angle_std\n"
    ));
    assert_eq!(text.lines().count(), 21);
    let j: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(j["columns"], serde_json::json!(["x", "y", "z"]));
    assert_eq!(j["orientations"].as_array().unwrap().len(), 20);
    let m = std::fs::read_to_string(&rapid).unwrap();
    assert!(m.starts_with("MODULE MpfuseTrajectory"));
    assert!(m.contains("PERS tooldata tMpfuseFingers := [TRUE,[[0,0,114.2],[1,0,0,0]]"));
    assert_eq!(m.matches("CONST robtarget").count(), 20);
    assert_eq!(m.matches("MoveL ").count(), 19);
    assert!(m.trim_end().ends_with("ENDMODULE"));
    // Quaternions are unit, and the learned orientation arrives turned to the task frame's yaw
    // (atan2(0.2, 0.98) about z, tool pointing down, as the demonstrations do; measured within
    // 0.2° of it).
    let line = m
        .lines()
        .find(|l| l.contains("CONST robtarget p20:="))
        .unwrap();
    let quat: Vec<f64> = line
        .split("],[")
        .nth(1)
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let norm = quat.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!((norm - 1.0).abs() < 1e-5, "{quat:?}");
    assert!(
        (quat[2].atan2(quat[1]) - 0.2f64.atan2(0.98) / 2.0).abs() < 1f64.to_radians(),
        "{quat:?}"
    );

    // Check reads both trajectory formats; the exit status follows the report's verdict.
    for file in [&csv, &json] {
        let o = run(&["check", file, "--arm", "right", "--json"]);
        let r = o.json();
        assert_eq!(r["n_waypoints"], 20);
        assert_eq!(r["arm"], "right");
        // The example's pick path is feasible for the right arm: exit 0.
        assert_eq!(r["feasible"], true, "{}", o.stderr);
        assert_eq!(o.code, 0, "{}", o.stderr);
        assert_eq!(r["waypoints"][0]["joints_deg"].as_array().unwrap().len(), 7);
        assert_eq!(
            r["n_reached"], 20,
            "every waypoint of the example is reachable"
        );
    }
}

/// Issue 21: `mpfuse check` with the orientations the example's demonstrations teach (the tool
/// tilting on the way and turning to the part): feasible for the right arm at demonstrated and
/// new pick frames, every waypoint reached with its full pose, joint steps within the limit.
#[test]
fn check_with_learned_orientations_is_feasible_on_the_example() {
    let dir = tmp();
    let model = p(&dir, "m.mpf");
    ok(&["train", &manifest(), "-o", &model]);
    let tasks = [
        "0.34,-0.3,0.980067,0.198669",   // near, demonstrated
        "0.46,-0.26,1,0",                // far, demonstrated
        "0.4,-0.12,0.955336,-0.295520",  // inner, demonstrated
        "0.38,-0.22,1,0",                // between the datasets
        "0.44,-0.28,0.980067,-0.198669", // new, in far
        "0.38,-0.14,0.955336,0.295520",  // new, in inner
    ];
    for task in tasks {
        let csv = p(&dir, "t.csv");
        // `predict`'s default 100 steps. At 30 the far picks pass the near-singular posture
        // with axes 1 and 7 aligned (tool down) in one step of 42°, which `check` rightly
        // calls a branch switch (limit 28.6°): resample finer.
        ok(&["predict", &model, "--task", task, "-o", &csv]);
        let o = run(&["check", &csv, "--json"]);
        let r = o.json();
        assert_eq!(r["feasible"], true, "{task}: {}", o.stderr);
        assert_eq!(r["n_reached"], 100, "{task}");
        // The learned orientation, not the default one: mid-way the tool's axis leans away from
        // the vertical as the demonstrations' do (1 rad per metre of move: ≥ 5.7° here).
        let text = std::fs::read_to_string(&csv).unwrap();
        let row: Vec<f64> = text
            .lines()
            .nth(51)
            .unwrap()
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        let (x, y) = (row[11], row[12]);
        // The tool's z axis in the base frame has z component 1 − 2(x² + y²).
        let tool_z_down = -(1.0 - 2.0 * (x * x + y * y));
        let lean = tool_z_down.clamp(-1.0, 1.0).acos().to_degrees();
        assert!(lean > 3.0, "{task}: mid-way the tool leans {lean:.2}°");
        let step = r["max_joint_step_rad"].as_f64().unwrap();
        let limit = r["joint_step_threshold_rad"].as_f64().unwrap();
        // Measured ≤ 16.8° per step; the limit is 28.6°.
        assert!(step <= limit, "{task}: joint step {step} > {limit}");
        assert!(
            r["max_rotation_error_rad"].as_f64().unwrap() < 1e-3,
            "{task}: the full pose is solved: {r}"
        );
    }
}

#[test]
fn gmm_fit_and_regress() {
    let dir = tmp();
    let model = p(&dir, "demo.gmm");
    let v = ok(&[
        "gmm",
        "fit",
        &demo(),
        "--components",
        "3",
        "--init",
        "time",
        "--seed",
        "1",
        "-o",
        &model,
        "--json",
    ])
    .json();
    for key in [
        "weights",
        "means",
        "covariances",
        "mean_log_likelihood",
        "n_iter",
        "converged",
    ] {
        assert!(v.get(key).is_some(), "missing key {key}");
    }
    assert_eq!(v["weights"].as_array().unwrap().len(), 3);
    // t, x, y, z: the example's orientation columns are left out, and the user is told.
    assert_eq!(v["covariances"][0].as_array().unwrap().len(), 4);
    assert_eq!(v["columns"], serde_json::json!(["t", "x", "y", "z"]));
    let o = ok(&["gmm", "fit", &demo(), "-k", "2", "--json"]);
    assert!(o.stderr.contains("orientation columns"), "{}", o.stderr);
    // … unless they are named.
    let all = ok(&[
        "gmm",
        "fit",
        &demo(),
        "-k",
        "2",
        "--columns",
        "t,x,qw,qx,qy,qz",
        "--json",
    ])
    .json();
    assert_eq!(all["covariances"][0].as_array().unwrap().len(), 6);
    // Components are ordered by time with time-bin initialisation.
    let t: Vec<f64> = v["means"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m[0].as_f64().unwrap())
        .collect();
    assert!(t.windows(2).all(|w| w[0] < w[1]), "{t:?}");
    let out = p(&dir, "gmr.csv");
    ok(&["gmm", "regress", &model, "--steps", "11", "-o", &out]);
    assert_eq!(std::fs::read_to_string(&out).unwrap().lines().count(), 12);
    // The JSON export is accepted in place of the model file.
    let exported = p(&dir, "demo.json");
    ok(&["gmm", "fit", &demo(), "-k", "2", "-o", &exported]);
    let r = ok(&["gmm", "regress", &exported, "--steps", "3", "--json"]).json();
    assert_eq!(r["mean"].as_array().unwrap().len(), 3);
}

#[test]
fn gp_fit_optimises_or_evaluates() {
    let v = ok(&[
        "gp",
        "fit",
        &demo(),
        "--inputs",
        "1",
        "--kernel",
        "matern52",
        "--json",
    ])
    .json();
    assert!(v["log_marginal_likelihood"].as_f64().unwrap().is_finite());
    let h = &v["hyperparameters"];
    assert!(h["signal_variance"].as_f64().unwrap() > 0.0);
    assert_eq!(h["length_scales"].as_array().unwrap().len(), 1);
    assert!(h["noise_variance"].as_f64().is_some());
    assert_eq!(v["optimised"], true);
    let fixed = ok(&[
        "gp",
        "fit",
        &demo(),
        "--inputs",
        "1",
        "--signal-variance",
        "1",
        "--length-scales",
        "0.3",
        "--noise-variance",
        "0.01",
        "--json",
    ])
    .json();
    assert_eq!(fixed["optimised"], false);
    assert_eq!(fixed["hyperparameters"]["length_scales"][0], 0.3);
    fails(
        &[
            "gp",
            "fit",
            &demo(),
            "--inputs",
            "1",
            "--length-scales",
            "0.3,0.2",
        ],
        2,
        "one per input",
    );
}

#[test]
fn tpgmm_fit_and_reproduce() {
    let dir = tmp();
    let model = p(&dir, "ex.tpgmm");
    let v = ok(&["tpgmm", "fit", &manifest(), "-o", &model, "--json"]).json();
    assert_eq!(v["n_frames"], 2);
    assert_eq!(v["n_demos"], 12);
    let r = ok(&[
        "tpgmm",
        "reproduce",
        &model,
        "--frame",
        "0.25,-0.2,0.12,1,0,0,0",
        "--frame",
        "0.38,-0.24,-0.02,1,0,0,0",
        "--steps",
        "10",
        "--json",
    ])
    .json();
    let end: Vec<f64> = r["mean"][9]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    // Measured: 3.4 mm from the task frame's origin (1.2, −2.2, −2.2 mm); the former check was
    // 2 cm on x alone.
    let dist = ((end[0] - 0.38).powi(2) + (end[1] + 0.24).powi(2) + (end[2] + 0.02).powi(2)).sqrt();
    assert!(
        dist < 0.005,
        "end {end:?}: {:.1} mm from the frame",
        dist * 1e3
    );
    fails(
        &["tpgmm", "reproduce", &model, "--frame", "0,0,0,1,0,0,0"],
        2,
        "2 frames, 1 --frame given",
    );
}

#[test]
fn tpgmm_fit_presets_and_em_flags() {
    let dir = tmp();
    let model = p(&dir, "ex.tpgmm");
    let m = manifest();
    let fit = |extra: &[&str]| {
        let mut args = vec!["tpgmm", "fit", m.as_str(), "-o", model.as_str(), "--json"];
        args.extend_from_slice(extra);
        ok(&args).json()
    };
    let settings = |v: &serde_json::Value| {
        let s = &v["settings"];
        (
            s["preset"].as_str().unwrap().to_string(),
            s["init"].as_str().unwrap().to_string(),
            [&s["reg_covar"], &s["init_reg"], &s["tol"]].map(|x| x.as_f64().unwrap()),
            [&s["min_iter"], &s["max_iter"]].map(|x| x.as_u64().unwrap()),
        )
    };
    let d = fit(&[]);
    assert_eq!(
        settings(&d),
        (
            "default".into(),
            "time".into(),
            [1e-8, 1e-4, 1e-5],
            [5, 100]
        )
    );
    let pb = fit(&["--preset", "pbdlib"]);
    assert_eq!(
        settings(&pb),
        ("pbdlib".into(), "bins".into(), [1e-5, 1e-5, 1e-5], [6, 500])
    );
    assert_eq!(pb["converged"], true);
    // explicit flags override the preset; min-iter = max-iter runs exactly that many iterations
    let capped = fit(&[
        "--preset",
        "pbdlib",
        "--max-iter",
        "3",
        "--init",
        "time",
        "--reg-covar",
        "1e-3",
        "--init-reg",
        "0",
        "--tol",
        "0",
        "--min-iter",
        "3",
    ]);
    assert_eq!(
        settings(&capped),
        ("pbdlib".into(), "time".into(), [1e-3, 0.0, 0.0], [3, 3])
    );
    assert_eq!(capped["n_iter"], 3);
    assert_eq!(capped["converged"], false);
    // a larger regularisation lowers the likelihood of the data
    let ll = |v: &serde_json::Value| v["mean_log_likelihood"].as_f64().unwrap();
    let loose = fit(&["--reg-covar", "1e-2"]);
    assert!(ll(&loose) < ll(&d) - 1.0, "{} vs {}", ll(&loose), ll(&d));

    let base = ["tpgmm", "fit", m.as_str(), "-o", model.as_str()];
    for (flag, value, needle) in [
        (
            "--reg-covar",
            "-1",
            "`-1` is negative; must be a finite number >= 0",
        ),
        ("--init-reg", "-1e-9", "`-1e-9` is negative"),
        ("--tol", "nan", "`nan` is not finite"),
        ("--tol", "abc", "`abc` is not a number"),
        (
            "--max-iter",
            "0",
            "invalid value '0' for '--max-iter <MAX_ITER>': must be at least 1",
        ),
        ("--components", "0", "must be at least 1"),
        ("--min-iter", "-2", "`-2` is not a whole number >= 0"),
        ("--max-iter", "-5", "`-5` is not a whole number >= 1"),
        ("--preset", "matlab", "[possible values: default, pbdlib]"),
        ("--init", "random", "[possible values: kmeans, time, bins]"),
    ] {
        let mut args = base.to_vec();
        args.extend([flag, value]);
        fails(&args, 2, needle);
    }
}

#[test]
fn yumi_fk_ik_round_trip() {
    let fk = ok(&[
        "yumi",
        "fk",
        "--arm",
        "right",
        "--joints",
        "60,-115,50,25,-85,35,-80",
        "--json",
    ])
    .json();
    assert_eq!(fk["link"], "tcp");
    let t = fk["transform"].as_array().unwrap();
    assert_eq!(t.len(), 4);
    assert_eq!(t[3], serde_json::json!([0.0, 0.0, 0.0, 1.0]));
    let pos: Vec<f64> = (0..3).map(|i| t[i][3].as_f64().unwrap()).collect();
    let flange = ok(&[
        "yumi",
        "fk",
        "--arm",
        "right",
        "--joints",
        "60,-115,50,25,-85,35,-80",
        "--link",
        "flange",
        "--json",
    ])
    .json();
    let fpos: Vec<f64> = (0..3)
        .map(|i| flange["transform"][i][3].as_f64().unwrap())
        .collect();
    let d = pos
        .iter()
        .zip(&fpos)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        (d - 0.1142).abs() < 1e-9,
        "TCP is 114.2 mm from the flange, got {d}"
    );
    ok(&[
        "yumi",
        "fk",
        "--arm",
        "left",
        "--joints",
        "0,0,0,0,0,0,0",
        "--link",
        "yumi_link_3_l",
    ]);

    let pose = format!("{},{},{}", pos[0], pos[1], pos[2]);
    let ik = ok(&["yumi", "ik", "--arm", "right", "--pose", &pose, "--json"]).json();
    assert_eq!(ik["converged"], true);
    assert!(ik["position_error"].as_f64().unwrap() < 1e-4);
    assert_eq!(ik["joints"].as_array().unwrap().len(), 7);
}

#[test]
fn every_subcommand_help_has_an_example() {
    let subs: [&[&str]; 12] = [
        &["gmm", "fit"],
        &["gmm", "regress"],
        &["gp", "fit"],
        &["train"],
        &["predict"],
        &["tpgmm", "fit"],
        &["tpgmm", "reproduce"],
        &["check"],
        &["yumi", "fk"],
        &["yumi", "ik"],
        &["inspect"],
        &[],
    ];
    for sub in subs {
        let mut args = sub.to_vec();
        args.push("--help");
        let o = ok(&args);
        assert!(
            o.stdout.contains("Example"),
            "{sub:?} --help has no example:\n{}",
            o.stdout
        );
    }
}

// ---------------------------------------------------------------- bad input

#[test]
fn missing_files_are_input_errors() {
    fails(
        &["gmm", "fit", "no/such/file.csv", "-k", "2"],
        3,
        "no/such/file.csv",
    );
    fails(
        &["train", "no/such/library.toml", "-o", "x.mpf"],
        3,
        "no/such/library.toml",
    );
    fails(&["inspect", "no/such/model.mpf"], 3, "no/such/model.mpf");
    fails(&["check", "no/such/traj.csv"], 3, "no/such/traj.csv");
}

#[test]
fn malformed_csv_and_nan_are_input_errors() {
    let dir = tmp();
    let ragged = p(&dir, "ragged.csv");
    std::fs::write(&ragged, "t,x,y\n0,1,2\n1,2\n").unwrap();
    fails(
        &["gmm", "fit", &ragged, "-k", "1"],
        3,
        "line 3: 2 fields, but the header has 3",
    );
    let nan = p(&dir, "nan.csv");
    std::fs::write(&nan, "t,x,y\n0,1,2\n0.5,NaN,2\n1,2,3\n").unwrap();
    fails(
        &["gmm", "fit", &nan, "-k", "1"],
        3,
        "line 3, column `x`: non-finite value NaN",
    );
    let headless = p(&dir, "headless.csv");
    std::fs::write(&headless, "0,1,2\n1,2,3\n").unwrap();
    fails(&["gmm", "fit", &headless, "-k", "1"], 3, "header");
    let word = p(&dir, "word.csv");
    std::fs::write(&word, "t,x,y\n0,1,oops\n").unwrap();
    fails(
        &["gp", "fit", &word, "--inputs", "1"],
        3,
        "`oops` is not a number",
    );
}

fn write_manifest(dir: &tempfile::TempDir, text: &str) -> String {
    let path = p(dir, "library.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn malformed_manifests_are_input_errors() {
    let dir = tmp();
    let m = write_manifest(&dir, "format = 1\n[[datasets]\nname = 'a'\n");
    fails(&["train", &m, "-o", &p(&dir, "x.mpf")], 3, "bad manifest");
    let m = write_manifest(&dir, "format = 1\ncolour = 'red'\ndatasets = []\n");
    fails(
        &["train", &m, "-o", &p(&dir, "x.mpf")],
        3,
        "unknown field `colour`",
    );
    let m = write_manifest(&dir, "format = 2\ndatasets = []\n");
    fails(
        &["train", &m, "-o", &p(&dir, "x.mpf")],
        3,
        "format 2 is not supported",
    );
    let demo_path = demo();
    let m = write_manifest(
        &dir,
        &format!(
            "format = 1\n[[datasets]]\nname = 'a'\n[[datasets.demos]]\nfile = '{demo_path}'\ntask = [1.0, 2.0]\n\
             [[datasets.demos]]\nfile = '{demo_path}'\ntask = [1.0]\n"
        ),
    );
    fails(
        &["train", &m, "-o", &p(&dir, "x.mpf")],
        3,
        "`task` has 1 values, the first demonstration has 2",
    );
    let m = write_manifest(
        &dir,
        "format = 1\n[[datasets]]\nname = 'a'\n[[datasets.demos]]\nfile = 'missing.csv'\ntask = [1.0]\n",
    );
    fails(&["train", &m, "-o", &p(&dir, "x.mpf")], 3, "missing.csv");
    // One demonstration is too few for an expert: the framework's typed error, exit 3.
    let m = write_manifest(
        &dir,
        &format!(
            "format = 1\n[[datasets]]\nname = 'a'\n[[datasets.demos]]\nfile = '{demo_path}'\ntask = [1.0]\n"
        ),
    );
    let o = run(&["train", &m, "-o", &p(&dir, "x.mpf")]);
    assert_eq!(o.code, 3, "{}", o.stderr);
    assert!(
        !std::path::Path::new(&p(&dir, "x.mpf")).exists(),
        "no model is written on failure"
    );
}

#[test]
fn bad_model_files_are_model_errors() {
    let dir = tmp();
    let model = trained(&dir);
    let bytes = std::fs::read(&model).unwrap();
    let task = ["--task", "0.38,-0.24,1,0"];

    let truncated = p(&dir, "truncated.mpf");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    fails(
        &["predict", &truncated, task[0], task[1]],
        4,
        "truncated model file",
    );

    let corrupted = p(&dir, "corrupted.mpf");
    let mut c = bytes.clone();
    let mid = c.len() / 2;
    c[mid] ^= 0x40;
    std::fs::write(&corrupted, &c).unwrap();
    fails(
        &["predict", &corrupted, task[0], task[1]],
        4,
        "corrupted model file: checksum",
    );
    fails(&["inspect", &corrupted], 4, "checksum");

    fails(
        &["predict", &demo(), task[0], task[1]],
        4,
        "not an mpfuse model file",
    );

    let newer = p(&dir, "newer.mpf");
    let mut n = bytes.clone();
    n[8] = 10;
    std::fs::write(&newer, &n).unwrap();
    fails(
        &["predict", &newer, task[0], task[1]],
        4,
        "format version 10 is newer",
    );
    // Libraries of the previous formats (version 1, before task frames and per-entry experts;
    // version 2, before the GMR refit; version 3, before the time windows; version 4, before
    // the library trend; version 5, before the path residual and the task blend; version 6,
    // before the pooled prior and the duration range; version 7, before the orientation;
    // version 8, before the blend's shape).
    for v in [1u8, 2, 3, 4, 5, 6, 7, 8] {
        let older = p(&dir, "older.mpf");
        let mut o = bytes.clone();
        o[8] = v;
        std::fs::write(&older, &o).unwrap();
        fails(
            &["predict", &older, task[0], task[1]],
            4,
            "written by an older mpfuse",
        );
    }

    let huge = p(&dir, "huge.mpf");
    let mut h = bytes.clone();
    h[12..20].copy_from_slice(&u64::MAX.to_le_bytes());
    std::fs::write(&huge, &h).unwrap();
    fails(&["inspect", &huge], 4, "exceeds the limit");

    let gmm = p(&dir, "demo.gmm");
    ok(&["gmm", "fit", &demo(), "-k", "2", "-o", &gmm]);
    fails(
        &["predict", &gmm, task[0], task[1]],
        4,
        "holds a gmm, expected a library",
    );
    std::fs::write(&gmm, b"").unwrap();
    fails(&["gmm", "regress", &gmm], 4, "truncated");
}

#[test]
fn wrong_task_length_is_an_input_error() {
    let dir = tmp();
    let model = trained(&dir);
    fails(
        &["predict", &model, "--task", "0.38,-0.24,1"],
        3,
        "--task has 3 values, but",
    );
    fails(
        &["predict", &model, "--task", "0.38,nan,1,0"],
        2,
        "not finite",
    );
}

#[test]
fn unreachable_pose_and_trajectory_exit_1() {
    let v = {
        let o = run(&[
            "yumi",
            "ik",
            "--arm",
            "right",
            "--pose",
            "2.0,0,0.3",
            "--json",
        ]);
        assert_eq!(o.code, 1, "{}", o.stderr);
        assert!(o.stderr.contains("not reachable"));
        o.json()
    };
    assert_eq!(v["converged"], false);
    assert!(v["position_error"].as_f64().unwrap() > 0.5);

    let dir = tmp();
    let far = p(&dir, "far.csv");
    std::fs::write(&far, "t,x,y,z\n0,0.3,-0.2,0.1\n1,1.5,-0.2,0.1\n").unwrap();
    let o = run(&["check", &far, "--json"]);
    assert_eq!(o.code, 1);
    let r = o.json();
    assert_eq!(r["feasible"], false);
    assert!(r["n_reached"].as_u64().unwrap() < 2);
}

#[test]
fn usage_errors_exit_2() {
    fails(&["gmm", "fit"], 2, "required");
    fails(
        &["predict", "x.mpf", "--task", "1,b"],
        2,
        "`b` is not a number",
    );
    fails(
        &["yumi", "fk", "--arm", "right", "--joints", "1,2,3"],
        2,
        "needs 7 joint angles",
    );
    fails(
        &["yumi", "ik", "--arm", "up", "--pose", "0,0,0"],
        2,
        "invalid value",
    );
}

#[test]
fn json_errors_are_machine_readable() {
    let o = run(&["inspect", "no/such/model.mpf", "--json"]);
    assert_eq!(o.code, 3);
    let v = o.json();
    assert_eq!(v["error"]["exit_code"], 3);
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("no/such/model.mpf")
    );
}

#[test]
fn closed_stdout_is_not_a_crash() {
    // `mpfuse … | head`: the reader goes away; mpfuse must end normally, not panic (exit 101).
    let dir = tmp();
    let model = trained(&dir);
    let mut child = Command::new(BIN)
        .args([
            "predict",
            &model,
            "--task",
            "0.38,-0.24,1,0",
            "--steps",
            "3000",
            "--json",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(0));
}

#[test]
fn training_is_deterministic_for_any_thread_count() {
    let dir = tmp();
    let (a, b) = (p(&dir, "t1.mpf"), p(&dir, "t2.mpf"));
    ok(&[
        "train",
        &manifest(),
        "-o",
        &a,
        "--threads",
        "1",
        "--seed",
        "3",
        "--grbcm",
    ]);
    ok(&[
        "train",
        &manifest(),
        "-o",
        &b,
        "--threads",
        "2",
        "--seed",
        "3",
        "--grbcm",
    ]);
    // The files differ only in the recorded thread count; every prediction is bit-identical.
    let q = ["--task", "0.38,-0.24,1,0", "--steps", "15", "--json"];
    for rule in ["bcm", "grbcm"] {
        let pa = ok(&[&["predict", a.as_str(), "--fusion", rule][..], &q[..]].concat()).stdout;
        let pb = ok(&[&["predict", b.as_str(), "--fusion", rule][..], &q[..]].concat()).stdout;
        assert_eq!(pa, pb, "{rule}");
    }
}

#[test]
fn json_export_predicts_exactly_like_the_model_file() {
    let dir = tmp();
    let (bin, json) = (p(&dir, "lib.mpf"), p(&dir, "lib.json"));
    ok(&["train", &manifest(), "-o", &bin]);
    ok(&["train", &manifest(), "-o", &json]);
    assert_eq!(
        ok(&["inspect", &json, "--json"]).json()["json_export"],
        true
    );
    let q = ["--task", "0.42,-0.2,1,0", "--steps", "7", "--json"];
    let a = ok(&[&["predict", bin.as_str()][..], &q[..]].concat()).stdout;
    let b = ok(&[&["predict", json.as_str()][..], &q[..]].concat()).stdout;
    assert_eq!(a, b, "floats round-trip exactly through the JSON export");
}

/// The band is the default output covariance (`--band` only restates it, `--no-band` gives the
/// GMR covariance alone); it is at least the GMR covariance everywhere, and the committee's share
/// of it grows away from the demonstrations.
#[test]
fn band_adds_the_committees_uncertainty() {
    let dir = tmp();
    let model = trained(&dir);
    let predict = |task: &str, extra: &[&str]| {
        let q = ["--task", task, "--steps", "9", "--json"];
        ok(&[&["predict", model.as_str()][..], &q[..], extra].concat()).json()
    };
    let near = "0.38,-0.24,1,0";
    let plain = predict(near, &["--no-band"]);
    let band = predict(near, &[]);
    assert_eq!(band, predict(near, &["--band"]), "--band is the default");
    assert!(plain["band"].is_null());
    assert!(plain["covariance"].as_str().unwrap().starts_with("gmr"));
    assert!(band["covariance"].as_str().unwrap().starts_with("band"));
    assert!(
        band["band"].as_u64().unwrap() > 0,
        "number of Θ points decoded"
    );
    let trace = |doc: &Value| -> f64 {
        (0..9)
            .map(|s| {
                (0..3)
                    .map(|d| doc["trajectory"]["covariance"][s][d][d].as_f64().unwrap())
                    .sum::<f64>()
            })
            .sum()
    };
    for s in 0..9 {
        for d in 0..3 {
            let v0 = plain["trajectory"]["covariance"][s][d][d].as_f64().unwrap();
            let v1 = band["trajectory"]["covariance"][s][d][d].as_f64().unwrap();
            assert!(
                v1 >= v0 * (1.0 - 1e-9),
                "step {s}, dim {d}: band {v1} < plain {v0}"
            );
        }
    }
    // The committee's share (band − GMR) grows away from the data: from a demonstrated task,
    // to the README's (0.11 m from the nearest dataset), to 0.2 m away. Measured with the
    // example's orientation columns: 3.0e-5, 3.2e-5, 6.0e-5 (the GMR covariance itself grows
    // 10× to the far task); on the position-only example it was 7.9e-5, 1.6e-4, 4.4e-4: the Θ
    // now holds 468 entries instead of 105, and the pooled prior is fitted over all of them
    // (not analysed further; docs/results.md, issue 21).
    let share = |task: &str| trace(&predict(task, &[])) - trace(&predict(task, &["--no-band"]));
    let (at_demo, extra_near, extra_far) = (
        share("0.3,-0.3,1,0"),
        trace(&band) - trace(&plain),
        share("0.6,0,1,0"),
    );
    assert!(
        at_demo < extra_near && extra_near < extra_far && extra_far > 1.5 * at_demo,
        "committee's share {at_demo:.3e} at a demonstration, {extra_near:.3e} near, {extra_far:.3e} far"
    );
}

/// Rewrites one field of a JSON model export (`path` of object keys under `"model"`).
fn edit_export(src: &str, dst: &str, path: &[&str], value: Value) {
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(src).unwrap()).unwrap();
    let mut at = &mut v["model"];
    for key in path {
        at = &mut at[*key];
    }
    assert!(!at.is_null(), "no field {path:?} in {src}");
    *at = value;
    std::fs::write(dst, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

/// Issue 14: edited JSON exports whose metadata contradicts the model used to panic (exit
/// 101) in `gmm regress` (`columns[1..]` of an empty list; a zero-width trajectory), `predict`
/// (`meta.columns[1..]`; an extra column name indexed past the covariance in the CSV writer)
/// and `tpgmm reproduce` (zero-width trajectory), or to write a CSV whose header is shorter
/// than its rows (one column name missing). Now every one is a model-file error, exit 4,
/// raised where the file is decoded.
#[test]
fn inconsistent_model_metadata_is_a_model_error_not_a_panic() {
    let dir = tmp();
    let bad = p(&dir, "bad.json");

    let gmm = p(&dir, "g.json");
    ok(&["gmm", "fit", &demo(), "-k", "2", "-o", &gmm]);
    for cols in [serde_json::json!([]), serde_json::json!(["t"])] {
        edit_export(&gmm, &bad, &["columns"], cols);
        fails(
            &["gmm", "regress", &bad, "--steps", "3"],
            4,
            "inconsistent GMM model",
        );
        fails(&["inspect", &bad], 4, "inconsistent GMM model");
    }

    let lib = p(&dir, "lib.json");
    ok(&["train", &manifest(), "-o", &lib, "--seed", "7"]);
    let task = ["--task", "0.38,-0.24,1,0", "--steps", "3"];
    let cases = [
        (vec!["meta", "columns"], serde_json::json!([])),
        (
            vec!["meta", "columns"],
            serde_json::json!(["t", "x", "y", "z", "w"]),
        ),
        (vec!["meta", "columns"], serde_json::json!(["t", "x", "y"])),
        (
            vec!["meta", "columns"],
            serde_json::json!(["t", "x", "x", "z"]),
        ),
        (
            vec!["meta", "columns"],
            serde_json::json!(["t", "x,y", "y", "z"]),
        ),
        (vec!["meta", "datasets"], serde_json::json!(["only-one"])),
        (vec!["meta", "n_demos"], serde_json::json!([4, 4])),
        (vec!["meta", "task_dim"], serde_json::json!(3)),
        (vec!["meta", "task_names"], serde_json::json!(["a", "b"])),
        (vec!["meta", "task_yaw"], serde_json::json!([2, 7])),
    ];
    for (field, value) in cases {
        edit_export(&lib, &bad, &field, value.clone());
        let o = fails(
            &[&["predict", bad.as_str()][..], &task[..]].concat(),
            4,
            "inconsistent library model",
        );
        assert!(
            o.stdout.is_empty(),
            "{field:?} = {value}: wrote {}",
            o.stdout
        );
        fails(&["inspect", &bad], 4, "inconsistent library model");
    }

    let tp = p(&dir, "tp.json");
    ok(&["tpgmm", "fit", &manifest(), "-o", &tp]);
    edit_export(&tp, &bad, &["columns"], serde_json::json!(["t"]));
    fails(
        &[
            "tpgmm",
            "reproduce",
            &bad,
            "--frame",
            "0.25,-0.2,0.12,1,0,0,0",
            "--frame",
            "0.38,-0.24,-0.02,1,0,0,0",
        ],
        4,
        "inconsistent TP-GMM model",
    );
    edit_export(&tp, &bad, &["input_range"], serde_json::json!([1.0, 0.0]));
    fails(&["inspect", &bad], 4, "inconsistent TP-GMM model");
}

#[test]
fn predict_reports_coefficients_information_and_counts() {
    let dir = tmp();
    let model = trained(&dir);
    let lib: mpfuse::models::LibraryModel = mpfuse::io::load_model(&model).unwrap();
    let q = [0.32, -0.28, 1.0, 0.0];
    for rule in ["bcm", "gpoe", "grbcm"] {
        let v = ok(&[
            "predict",
            &model,
            "--task",
            "0.32,-0.28,1,0",
            "--steps",
            "5",
            "--fusion",
            rule,
            "--json",
        ])
        .json();
        let r = match rule {
            "bcm" => mpfuse::bcm::FusionRule::Bcm,
            "gpoe" => mpfuse::bcm::FusionRule::Gpoe,
            _ => mpfuse::bcm::FusionRule::Grbcm,
        };
        let mut opts = mpfuse::framework::PredictOptions::new(r);
        opts.times = mpfuse::framework::TimeGrid::Uniform { n_steps: 5 };
        let (want, _) = lib.predict_trajectory(&q, &opts).unwrap();
        let experts = v["experts"].as_array().unwrap();
        for (k, e) in experts.iter().enumerate() {
            let w = &want.experts[k];
            assert_eq!(
                e["coefficient"].as_f64().unwrap(),
                w.coefficient,
                "{rule} {k}"
            );
            assert_eq!(
                e["information_share"].as_f64().unwrap(),
                w.information_share
            );
            assert_eq!(
                e["variance_reduction"].as_f64().unwrap(),
                w.variance_reduction
            );
        }
        let sum: f64 = experts
            .iter()
            .map(|e| e["coefficient"].as_f64().unwrap())
            .sum();
        let base = v["base_coefficient"].as_f64().unwrap();
        assert!((sum + base - 1.0).abs() < 1e-9, "{rule}: {sum} + {base}");
        let kinds: Vec<&str> = experts
            .iter()
            .map(|e| e["kind"].as_str().unwrap())
            .collect();
        match rule {
            "bcm" => {
                // BCM counts the prior 1 − M times: a negative base, coefficients above 1.
                assert!(base < 0.0 && sum > 1.0, "{sum} {base}");
                assert_eq!(v["base"], "prior");
                assert!(kinds.iter().all(|k| *k == "dataset"));
                assert!(v["communication"].is_null());
            }
            "gpoe" => assert_eq!(base, 0.0),
            _ => {
                assert!(kinds.iter().all(|k| *k == "dataset+communication"));
                assert_eq!(v["communication"]["kind"], "communication");
                assert_eq!(v["communication"]["coefficient"].as_f64().unwrap(), base);
            }
        }
        let d = &v["diagnostics"];
        for key in [
            "n_decode_clamped",
            "n_variance_floored",
            "n_fallback",
            "n_clamped_beta",
        ] {
            assert!(d[key].is_u64(), "{key}: {d}");
        }
        assert_eq!(
            d["n_fallback"].as_u64().unwrap() as usize,
            want.diagnostics.n_fallback
        );
        assert_eq!(
            v["competence"]["informed"], true,
            "{rule}: {}",
            v["competence"]
        );
    }
    // Text to a file: the per-expert table goes to stderr.
    let out = p(&dir, "t.csv");
    let o = ok(&["predict", &model, "--task", "0.32,-0.28,1,0", "-o", &out]);
    assert!(o.stderr.contains("coefficient") && o.stderr.contains("info share"));
    assert!(o.stderr.contains("near (dataset)") && o.stderr.contains("prior"));
    assert!(!o.stderr.contains("not informed") && !o.stderr.contains("no expert is informed"));
}

#[test]
fn predict_far_from_the_data_warns_and_strict_exits_3() {
    let dir = tmp();
    let model = trained(&dir);
    let args = [
        "predict", &model, "--task", "5,5,1,0", "--steps", "5", "--json",
    ];
    let o = ok(&args);
    assert!(
        o.stderr.contains("no expert is informed") && o.stderr.contains("`inner` at"),
        "{}",
        o.stderr
    );
    let v = o.json();
    let c = &v["competence"];
    assert_eq!(c["informed"], false);
    assert!(c["best_local_reduction"].as_f64().unwrap() < 0.2);
    assert_eq!(
        c["threshold"].as_f64().unwrap(),
        mpfuse::framework::COMPETENCE_THRESHOLD
    );
    let nearest = c["nearest"].as_array().unwrap();
    assert_eq!(nearest.len(), 3);
    // ≈ 6.9 m from the nearest demonstration (inner, around (0.4, -0.15)).
    let d = nearest[0]["distance_task_units"].as_f64().unwrap();
    assert!(d > 6.5 && d < 7.5, "{d}");
    let o = run(&[&args[..], &["--strict"]].concat());
    assert_eq!(o.code, 3, "{}", o.stderr);
    assert!(
        o.json()["trajectory"].is_object(),
        "the output is still written"
    );
    // At a demonstration's own task vector the committee is informed, also with --strict.
    let v = ok(&[
        "predict",
        &model,
        "--task",
        "0.3,-0.3,1,0",
        "--strict",
        "--json",
    ])
    .json();
    assert_eq!(v["competence"]["informed"], true);
    assert_eq!(v["competence"]["nearest"][0]["dataset"], "near");
    assert!(v["competence"]["nearest"][0]["distance"].as_f64().unwrap() < 1e-9);
}

#[test]
fn predict_expert_alone_and_grbcm_needs_retraining() {
    let dir = tmp();
    let model = trained(&dir);
    let v = ok(&[
        "predict",
        &model,
        "--task",
        "0.32,-0.28,1,0",
        "--steps",
        "9",
        "--expert",
        "far",
        "--json",
    ])
    .json();
    assert_eq!(v["expert"], "far");
    let lib: mpfuse::models::LibraryModel = mpfuse::io::load_model(&model).unwrap();
    let (_, t) = lib
        .library
        .predict_expert(
            1,
            &[0.32, -0.28, 1.0, 0.0],
            &mpfuse::framework::TimeGrid::Uniform { n_steps: 9 },
        )
        .unwrap();
    let want = mpfuse::models::io_trajectory(&t, &lib.meta.columns[1..]).unwrap();
    assert_eq!(
        v["trajectory"]["mean"],
        serde_json::to_value(&want.mean).unwrap()
    );
    fails(
        &[
            "predict",
            &model,
            "--task",
            "0.32,-0.28,1,0",
            "--expert",
            "nope",
        ],
        2,
        "near, far, inner",
    );
    // Without --grbcm no communication expert: a clear error.
    let plain = p(&dir, "plain.mpf");
    let t = ok(&["train", &manifest(), "-o", &plain, "--json"]).json();
    assert_eq!(t["grbcm_available"], false);
    fails(
        &[
            "predict",
            &plain,
            "--task",
            "0.32,-0.28,1,0",
            "--fusion",
            "grbcm",
        ],
        3,
        "retrain with `mpfuse train --grbcm`",
    );
}

#[test]
fn train_reports_hyperparameters_at_a_bound() {
    let dir = tmp();
    let model = p(&dir, "m.mpf");
    let o = ok(&["train", &manifest(), "-o", &model, "--json"]);
    let v = o.json();
    let h = &v["hyperparameters_at_bound"];
    let lib: mpfuse::models::LibraryModel = mpfuse::io::load_model(&model).unwrap();
    let b = lib.library.bound_counts();
    assert_eq!(
        h["length_scales"].as_u64().unwrap() as usize,
        b.n_length_scales_at_bound
    );
    assert_eq!(
        h["n_length_scales"].as_u64().unwrap() as usize,
        b.n_length_scales
    );
    assert_eq!(
        h["noise_at_floor"].as_u64().unwrap() as usize,
        b.n_noise_at_floor
    );
    // The example library (positions and two 3-D orientation views: 9 outputs): 3 × 66
    // mixture entries + 9 × 30 path-residual weights = 468 Θ entries × 4 task dimensions, most
    // length scales on a bound, and the warning says so.
    assert_eq!(b.n_length_scales, 1872);
    assert_eq!(h["mostly_at_bound"], b.mostly_at_bound());
    assert!(b.mostly_at_bound());
    assert!(o.stderr.contains("sit on a bound"), "{}", o.stderr);
    let text = ok(&["train", &manifest(), "-o", &model]);
    assert!(
        text.stdout.contains("hyperparameters at a bound:"),
        "{}",
        text.stdout
    );
    // --grbcm with too few demonstrations is a usage error.
    let small = write_manifest(
        &dir,
        &format!(
            "format = 1\ntask_names = [\"q\"]\n[[datasets]]\nname = \"a\"\n[[datasets.demos]]\nfile = \"{d}\"\ntask = [0.0]\n[[datasets.demos]]\nfile = \"{d}\"\ntask = [1.0]\n",
            d = demo().replace('\\', "/")
        ),
    );
    fails(
        &["train", &small, "-o", &p(&dir, "s.mpf"), "--grbcm"],
        2,
        "at least 4",
    );
}

#[test]
fn suggest_scores_are_shares_of_the_prior_variance_on_the_example() {
    // The model of docs/cli.md (`mpfuse train assets/example/library.toml`): every candidate's
    // score is fused over prior variance, the prior's linear-basis term included, so in [0, 1].
    let dir = tmp();
    let model = p(&dir, "plain.mpf");
    ok(&["train", &manifest(), "-o", &model]);
    let v = ok(&["suggest", &model, "--n", "3", "--json"]).json();
    for s in v["suggestions"].as_array().unwrap() {
        let score = s["score"].as_f64().unwrap();
        assert!(score > 0.0 && score <= 1.0, "score {score} outside (0, 1]");
    }
    assert!(
        v["score"]
            .as_str()
            .unwrap()
            .contains("1 = knows no more than the prior")
    );
    let lib: mpfuse::models::LibraryModel = mpfuse::io::load_model(&model).unwrap();
    // At a demonstration what is left is the experts' noise around the library trend (0.20
    // with the orientation columns, 0.13 without; 0.07 before the pooled prior, which gives the
    // experts the library's noise level instead of each entry's own, often at its floor).
    let at_demo = lib.library.suggest_score(&[0.3, -0.3, 1.0, 0.0]).unwrap();
    assert!(
        (0.0..0.3).contains(&at_demo),
        "at a demonstration: {at_demo}"
    );
}

#[test]
fn train_cli_and_the_library_door_write_the_same_model() {
    // `mpfuse train` and `mpfuse::train::TrainOptions` (what Python's `Library.train` /
    // `Library.from_manifest` call) with the defaults: the same bytes.
    let dir = tmp();
    let model = p(&dir, "cli.mpf");
    ok(&["train", &manifest(), "-o", &model]);
    let m = mpfuse::io::Manifest::load(manifest()).unwrap();
    let lib = mpfuse::train::TrainOptions::new(3)
        .train_manifest(&m, &|_| {})
        .unwrap();
    assert!(!lib.library.has_communication());
    let file = std::fs::read(&model).unwrap();
    assert_eq!(file, mpfuse::io::encode(&lib).unwrap());
    // and `--grbcm` is `Communication::Auto`
    let grbcm = p(&dir, "grbcm.mpf");
    ok(&["train", &manifest(), "-o", &grbcm, "--grbcm", "--seed", "3"]);
    let mut opts = mpfuse::train::TrainOptions::new(3);
    opts.communication = mpfuse::train::Communication::Auto;
    opts.seed = 3;
    let lib = opts.train_manifest(&m, &|_| {}).unwrap();
    assert_eq!(
        std::fs::read(&grbcm).unwrap(),
        mpfuse::io::encode(&lib).unwrap()
    );
}

#[test]
fn suggest_ranks_uncertain_task_vectors_inside_the_box() {
    let dir = tmp();
    let model = trained(&dir);
    let v = ok(&["suggest", &model, "--n", "3", "--json"]).json();
    let list = v["suggestions"].as_array().unwrap();
    assert!(!list.is_empty() && list.len() <= 3);
    let lo: Vec<f64> = v["within"]["lo"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let hi: Vec<f64> = v["within"]["hi"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let mut prev = f64::INFINITY;
    for s in list {
        let t: Vec<f64> = s["task"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        for j in 0..2 {
            assert!(t[j] >= lo[j] - 1e-12 && t[j] <= hi[j] + 1e-12, "{t:?}");
        }
        assert!((t[2].hypot(t[3]) - 1.0).abs() < 1e-12, "unit yaw {t:?}");
        let score = s["score"].as_f64().unwrap();
        // What the legend says: a share of the prior variance at that task vector.
        assert!(score > 0.0 && score <= 1.0, "score {score} outside (0, 1]");
        assert!(score <= prev);
        prev = score;
        assert!(s["nearest_dataset"].is_string());
    }
    // The top suggestion is far less certain than a demonstration's own task vector (0.71
    // against 0.13 on the example).
    let lib: mpfuse::models::LibraryModel = mpfuse::io::load_model(&model).unwrap();
    let at_demo = lib.library.suggest_score(&[0.3, -0.3, 1.0, 0.0]).unwrap();
    let top = list[0]["score"].as_f64().unwrap();
    assert!(
        top > 4.0 * at_demo,
        "top {top}, at a demonstration {at_demo}"
    );
    // Deterministic; a given box is respected.
    assert_eq!(
        ok(&["suggest", &model, "--n", "3", "--json"]).stdout,
        ok(&["suggest", &model, "--n", "3", "--json"]).stdout
    );
    let w = ok(&[
        "suggest",
        &model,
        "--within",
        "0.3:0.32,-0.3:-0.28,0.9:1,-0.4:0.4",
        "--n",
        "2",
        "--json",
    ])
    .json();
    for s in w["suggestions"].as_array().unwrap() {
        let x = s["task"][0].as_f64().unwrap();
        assert!((0.3..=0.32).contains(&x), "{x}");
    }
    let text = ok(&["suggest", &model, "--n", "2"]).stdout;
    assert!(
        text.contains("1. task") && text.contains("nearest"),
        "{text}"
    );
    fails(&["suggest", &model, "--within", "0:1"], 2, "intervals");
    fails(
        &["suggest", &model, "--within", "1:0,0:1,0:1,0:1"],
        2,
        "lo > hi",
    );
    fails(
        &["suggest", &model, "--within", "0:1,0:1,0:0.1,0:0.1"],
        3,
        "unit",
    );
}

/// The default trains on the library's mean windows, `--time-windows per-demo` on each
/// demonstration's own (reported by `train` and `inspect`, and stored: the model predicts),
/// and the choice changes the prediction.
#[test]
fn shared_time_windows_are_a_train_choice() {
    let dir = tmp();
    let model = p(&dir, "shared.mpf");
    let out = ok(&["train", &manifest(), "-o", &model, "--seed", "7"]);
    assert!(
        out.stdout.contains("time windows: Shared"),
        "{}",
        out.stdout
    );
    let info = ok(&["inspect", &model, "--json"]).json();
    assert_eq!(info["summary"]["time_partition"], "Shared");
    let own = p(&dir, "own.mpf");
    let out = ok(&[
        "train",
        &manifest(),
        "-o",
        &own,
        "--seed",
        "7",
        "--time-windows",
        "per-demo",
    ]);
    assert!(
        out.stdout.contains("time windows: PerDemo"),
        "{}",
        out.stdout
    );
    let info = ok(&["inspect", &own, "--json"]).json();
    assert_eq!(info["summary"]["time_partition"], "PerDemo");
    let end = |m: &str| {
        let v = ok(&["predict", m, "--task", "0.38,-0.24,1,0", "--json"]).json();
        v["trajectory"]["mean"].clone()
    };
    assert_ne!(end(&model), end(&own));
    fails(
        &["train", &manifest(), "-o", &model, "--time-windows", "some"],
        2,
        "invalid value 'some'",
    );
}

/// `train --shards 2` writes two shard files beside the model; `predict` over them (the first
/// as MODEL, the other with `--shard`) gives the whole library's prediction, and a corrupt
/// shard is a model-file error (exit 4) naming it.
#[test]
fn shard_files_predict_as_the_whole_library() {
    let dir = tmp();
    let model = p(&dir, "lib.mpf");
    ok(&["train", &manifest(), "-o", &model, "--shards", "2"]);
    let (s0, s1) = (p(&dir, "lib-0.mpf"), p(&dir, "lib-1.mpf"));
    let info = ok(&["inspect", &s1, "--json"]).json();
    assert_eq!(info["summary"]["n_experts"], 1, "{info}");
    let task = "0.38,-0.24,1,0";
    let whole = ok(&["predict", &model, "--task", task, "--json"]).json();
    let parts = ok(&["predict", &s0, "--shard", &s1, "--task", task, "--json"]).json();
    let means = |v: &serde_json::Value| -> Vec<f64> {
        v["trajectory"]["mean"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
            .collect()
    };
    let (a, b) = (means(&whole), means(&parts));
    assert_eq!(a.len(), b.len());
    assert!(!a.is_empty());
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-9 * (1.0 + x.abs()), "{x} vs {y}");
    }
    let names = |v: &serde_json::Value| -> Vec<String> {
        v["experts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["dataset"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(names(&whole), ["near", "far", "inner"]);
    assert_eq!(names(&parts), names(&whole));
    let mut bytes = std::fs::read(&s1).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0xff;
    std::fs::write(&s1, &bytes).unwrap();
    fails(
        &["predict", &s0, "--shard", &s1, "--task", task],
        4,
        "lib-1.mpf",
    );
}

#[test]
fn orientation_columns_are_checked_learned_and_predicted() {
    let dir = tmp();
    let demo = |name: &str, q: f64, flip: bool, bad: bool| {
        let mut text = String::from("t,x,y,qw,qx,qy,qz\n");
        for i in 0..20 {
            let t = i as f64 / 19.0;
            let a = 0.3 * t;
            let s = if flip && i % 2 == 1 { -1.0 } else { 1.0 };
            let w = if bad && i == 7 { 0.5 } else { a.cos() };
            text.push_str(&format!(
                "{t},{},{},{},0,0,{}\n",
                t,
                q * t * t,
                s * w,
                s * a.sin()
            ));
        }
        std::fs::write(p(&dir, name), text).unwrap();
    };
    demo("a.csv", 0.2, false, false);
    demo("b.csv", 0.5, true, false);
    demo("c.csv", 0.8, false, true);
    let manifest = |second: &str| {
        write_manifest(
            &dir,
            &format!(
                "format = 1\n[[datasets]]\nname = 'a'\n[[datasets.demos]]\nfile = 'a.csv'\ntask = [0.2]\n[[datasets.demos]]\nfile = '{second}'\ntask = [0.5]\n"
            ),
        )
    };
    // Sign flips every other row are fine (made continuous); the note says what is learned.
    let o = ok(&[
        "train",
        &manifest("b.csv"),
        "-k",
        "2",
        "-o",
        &p(&dir, "m.mpf"),
    ]);
    assert!(
        o.stderr
            .contains("2 of 2 demonstrations carry the tool orientation")
            && o.stderr.contains("learned with the positions"),
        "{}",
        o.stderr
    );
    // The prediction carries the learned orientation per waypoint: both demonstrations turn
    // by 0.6 t rad about z (the quaternion's half angle is 0.3 t), whatever their signs.
    let model = p(&dir, "m.mpf");
    let csv = ok(&["predict", &model, "--task", "0.35"]).stdout;
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (qw, qz) = (col("qw"), col("qz"));
    assert!(header.contains(&"angle_std"), "{header:?}");
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    for r in &rows {
        let norm =
            (r[qw].powi(2) + r[col("qx")].powi(2) + r[col("qy")].powi(2) + r[qz].powi(2)).sqrt();
        assert!((norm - 1.0).abs() < 1e-12, "norm {norm}");
        let half = r[qz].atan2(r[qw]);
        assert!(
            (half - 0.3 * r[0]).abs() < 0.01,
            "t {}: half angle {half}",
            r[0]
        );
    }
    // An explicit --orientation replaces the learned one, in CSV as in RAPID.
    let fixed = ok(&[
        "predict",
        &model,
        "--task",
        "0.35",
        "--orientation",
        "1,0,0,0",
    ])
    .stdout;
    assert!(!fixed.lines().next().unwrap().contains("qw"), "{fixed}");
    // The expert alone carries it too.
    let alone = ok(&["predict", &model, "--task", "0.35", "--expert", "a"]).stdout;
    assert!(
        alone.lines().next().unwrap().contains(",qw,qx,qy,qz"),
        "{alone}"
    );
    // A quaternion of norm 0.5 in data row 8 is an input error naming the file and row.
    let o = fails(
        &["train", &manifest("c.csv"), "-k", "2", "-o", &model],
        3,
        "c.csv",
    );
    assert!(o.stderr.contains("data row 8"), "{}", o.stderr);
}

/// `predict -o traj.npy`: the CSV's numbers and columns (orientation included) as float64, bit
/// for bit; NPY to stdout is a usage error.
#[test]
fn predict_writes_npy_with_the_csv_columns() {
    let dir = tmp();
    let model = p(&dir, "m.mpf");
    ok(&["train", &manifest(), "-o", &model]);
    let (csv, npy) = (p(&dir, "t.csv"), p(&dir, "t.npy"));
    let q = ["--task", "0.38,-0.24,1,0", "--steps", "12"];
    ok(&[
        &["predict", model.as_str()][..],
        &q[..],
        &["-o", csv.as_str()],
    ]
    .concat());
    let o = ok(&[
        &["predict", model.as_str()][..],
        &q[..],
        &["-o", npy.as_str()],
    ]
    .concat());
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<String> = text
        .lines()
        .next()
        .unwrap()
        .split(',')
        .map(String::from)
        .collect();
    assert!(header.contains(&"qw".to_string()), "{header:?}");
    assert!(o.stderr.contains(&header.join(", ")), "{}", o.stderr);
    let table = mpfuse::io::read_npy(&npy, Some(&header)).unwrap();
    assert_eq!(table.columns, header);
    assert_eq!(table.n_rows(), 12);
    for (i, line) in text.lines().skip(1).enumerate() {
        let want: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(table.row(i), &want[..], "row {i}");
    }
    fails(
        &[
            &["predict", model.as_str()][..],
            &q[..],
            &["--format", "npy"],
        ]
        .concat(),
        2,
        "-o FILE.npy",
    );
}

/// A little-endian float64 `.npy` (version 1.0) of `rows`.
fn npy_bytes(rows: &[Vec<f64>]) -> Vec<u8> {
    let (n, d) = (rows.len(), rows[0].len());
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({n}, {d}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    for r in rows {
        for v in r {
            out.extend(v.to_le_bytes());
        }
    }
    out
}

/// Issue 21 item 1: orientation columns from `.npy` demonstrations, named by the manifest's
/// `npy_columns`, train the same model as the CSV files with the same numbers.
#[test]
fn npy_demonstrations_carry_the_orientation_like_csv() {
    let dir = tmp();
    let src = std::fs::read_to_string(manifest()).unwrap();
    let mut text = String::from(
        "npy_columns = [\"t\", \"x\", \"y\", \"z\", \"qw\", \"qx\", \"qy\", \"qz\"]\n",
    );
    for line in src.lines() {
        if let Some(file) = line
            .strip_prefix("file = \"")
            .and_then(|l| l.strip_suffix(".csv\""))
        {
            let csv =
                std::fs::read_to_string(common::assets().join(format!("{file}.csv"))).unwrap();
            let rows: Vec<Vec<f64>> = csv
                .lines()
                .skip(1)
                .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
                .collect();
            let name = file.replace('/', "-") + ".npy";
            std::fs::write(p(&dir, &name), npy_bytes(&rows)).unwrap();
            text.push_str(&format!("file = \"{name}\"\n"));
        } else {
            text.push_str(line);
            text.push('\n');
        }
    }
    let npy_manifest = p(&dir, "library.toml");
    std::fs::write(&npy_manifest, text).unwrap();
    let (a, b) = (p(&dir, "csv.mpf"), p(&dir, "npy.mpf"));
    ok(&["train", &manifest(), "-o", &a]);
    let o = ok(&["train", &npy_manifest, "-o", &b]);
    assert!(
        o.stderr.contains("carry the tool orientation"),
        "{}",
        o.stderr
    );
    let q = ["--task", "0.4,-0.2,0.98,0.2", "--steps", "9", "--json"];
    let pa = ok(&[&["predict", a.as_str()][..], &q[..]].concat()).json();
    let pb = ok(&[&["predict", b.as_str()][..], &q[..]].concat()).json();
    assert_eq!(pa["trajectory"], pb["trajectory"]);
    assert_eq!(
        pa["trajectory"]["orientations"].as_array().unwrap().len(),
        9
    );
}
