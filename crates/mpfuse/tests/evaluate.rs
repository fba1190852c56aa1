//! Cross-validation (`mpfuse::evaluate`) on libraries where the truth is known: demonstrations
//! that are exact linear functions of the task vector, and the shipped example manifest.

use std::sync::Mutex;

use mpfuse::MpfuseError;
use mpfuse::evaluate::{
    EvalData, EvaluateError, EvaluateOptions, Evaluation, Folds, Outcome, TpGmmMode, evaluate,
};
use mpfuse::framework::{Dataset, Demonstration, FusionRule, LibraryParams};
use mpfuse::io::Manifest;
use mpfuse::nalgebra::DMatrix;

const N_STEPS: usize = 30;

/// Positions `p(t) = t q + (0.3 t², −0.2 sin πt)`: linear in the task vector `q` at every time.
fn demo(q: [f64; 2]) -> Demonstration {
    let s = DMatrix::from_fn(N_STEPS, 3, |i, c| {
        let t = i as f64 / (N_STEPS - 1) as f64;
        match c {
            0 => t,
            1 => q[0] * t + 0.3 * t * t,
            _ => q[1] * t - 0.2 * (std::f64::consts::PI * t).sin(),
        }
    });
    Demonstration::new(s, q.to_vec())
}

/// `n_sets` datasets of `per_set` demonstrations around well-separated centres.
fn library(n_sets: usize, per_set: usize) -> (Vec<String>, Vec<Dataset>) {
    let centres = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]];
    let offsets = [
        [-0.2, -0.2],
        [0.2, -0.2],
        [-0.2, 0.2],
        [0.2, 0.2],
        [0.0, 0.0],
    ];
    let sets = (0..n_sets)
        .map(|k| {
            Dataset::new(
                (0..per_set)
                    .map(|i| {
                        let (c, o) = (centres[k], offsets[i]);
                        demo([c[0] + o[0], c[1] + o[1]])
                    })
                    .collect(),
            )
        })
        .collect();
    let names = ["a", "b", "c", "d"][..n_sets]
        .iter()
        .map(|s| s.to_string())
        .collect();
    (names, sets)
}

fn data(n_sets: usize, per_set: usize) -> EvalData {
    let (names, sets) = library(n_sets, per_set);
    EvalData::from_datasets(names, sets).unwrap()
}

fn opts() -> EvaluateOptions {
    EvaluateOptions::new(LibraryParams::new(3))
}

fn ok(o: &Outcome) -> (f64, f64) {
    match o {
        Outcome::Ok { rms, end, .. } => (*rms, *end),
        other => panic!("not scored: {other:?}"),
    }
}

/// The median of a sample.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[test]
fn leave_one_demo_out_scores_every_demo_and_beats_a_constant_prediction() {
    let (names, sets) = library(3, 4);
    let ev = evaluate(
        &EvalData::from_datasets(names, sets.clone()).unwrap(),
        &opts(),
        None,
    )
    .unwrap();
    assert_eq!(ev.folds.len(), 12, "one fold per demonstration");
    assert_eq!(
        ev.methods,
        [
            "bcm",
            "rbcm",
            "gpoe",
            "poe",
            "expert:a",
            "expert:b",
            "expert:c",
            "promp",
            "average",
            "average+offset"
        ],
        "no GRBCM without a communication expert, no TP-GMM without frames"
    );
    assert!(
        ev.notes.iter().any(|n| n.starts_with("tpgmm")),
        "{:?}",
        ev.notes
    );
    // Fold order: dataset by dataset, demonstration by demonstration.
    let order: Vec<(String, usize)> = ev
        .held_out()
        .map(|(_, h)| (h.dataset.clone(), h.demo))
        .collect();
    assert_eq!(order[0], ("a".into(), 0));
    assert_eq!(order[5], ("b".into(), 1));
    // The constant baseline: the mean of the other eleven demonstrations.
    let all: Vec<&Demonstration> = sets.iter().flat_map(|d| &d.demos).collect();
    let mut baseline = Vec::new();
    let mut bcm = Vec::new();
    for (j, (_, h)) in ev.held_out().enumerate() {
        let truth = &all[j].samples;
        assert_eq!(h.task, all[j].task);
        assert_eq!(h.n_samples, N_STEPS);
        let others: Vec<&&Demonstration> = all
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != j)
            .map(|(_, d)| d)
            .collect();
        let mean = DMatrix::from_fn(N_STEPS, 2, |s, c| {
            others.iter().map(|d| d.samples[(s, c + 1)]).sum::<f64>() / others.len() as f64
        });
        let err = mean - truth.columns(1, 2);
        baseline.push((err.norm_squared() / N_STEPS as f64).sqrt());
        bcm.push(ok(h.outcome("bcm").unwrap()).0);
    }
    let s = ev.method("bcm").unwrap();
    assert_eq!((s.n, s.n_failed, s.n_skipped), (12, 0, 0));
    let rms = s.rms.as_ref().unwrap();
    assert!((rms.median - median(bcm.clone())).abs() < 1e-12);
    assert!(rms.worst >= rms.p95 && rms.p95 >= rms.median);
    let base = median(baseline);
    assert!(
        rms.median < 0.2 * base,
        "BCM median RMS {} vs constant baseline {base}",
        rms.median
    );
    // A single expert is scored on every held-out demonstration, its own dataset's included.
    assert_eq!(ev.method("expert:a").unwrap().n, 12);
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let d = data(3, 4);
    let mut o = opts();
    o.threads = 1;
    let one = evaluate(&d, &o, None).unwrap();
    o.threads = 2;
    let two = evaluate(&d, &o, None).unwrap();
    assert_eq!(one, two);
    o.seed = 5;
    let other = evaluate(&d, &o, None).unwrap();
    assert_eq!(other.seed, 5);
}

#[test]
fn progress_reports_every_fold() {
    let calls = Mutex::new(Vec::new());
    let report = |done: usize, total: usize| calls.lock().unwrap().push((done, total));
    let d = data(2, 3);
    let mut o = opts();
    o.rules = Some(vec![FusionRule::Bcm]);
    o.experts = false;
    evaluate(&d, &o, Some(&report)).unwrap();
    let mut c = calls.into_inner().unwrap();
    c.sort_unstable();
    assert_eq!(c, [(0, 6), (1, 6), (2, 6), (3, 6), (4, 6), (5, 6), (6, 6)]);
}

#[test]
fn leave_one_dataset_out_has_no_expert_for_the_held_out_dataset() {
    let mut o = opts();
    o.folds = Folds::Dataset;
    let ev = evaluate(&data(3, 4), &o, None).unwrap();
    assert_eq!(ev.folds.len(), 3);
    for f in &ev.folds {
        assert_eq!(f.held_out.len(), 4);
        assert!(f.demo.is_none());
        assert!(!f.experts.contains(&f.dataset));
        assert_eq!(f.experts.len(), 2);
        for h in &f.held_out {
            assert_eq!(h.dataset, f.dataset);
            assert!(h.outcome(&format!("expert:{}", f.dataset)).is_none());
            assert!(h.outcome("bcm").is_some());
        }
    }
    let a = ev.method("expert:a").unwrap();
    assert_eq!((a.n, a.n_failed, a.n_skipped), (8, 0, 0));
    assert_eq!(ev.method("bcm").unwrap().n, 12);
}

#[test]
fn a_dataset_left_with_one_demo_drops_its_expert_for_that_fold() {
    // Dataset `b` has 2 demonstrations: holding one out leaves 1, too few for an expert.
    let (names, mut sets) = library(2, 4);
    sets[1].demos.truncate(2);
    let ev = evaluate(
        &EvalData::from_datasets(names, sets).unwrap(),
        &opts(),
        None,
    )
    .unwrap();
    assert_eq!(ev.folds.len(), 6);
    let b = ev.method("expert:b").unwrap();
    assert_eq!((b.n, b.n_skipped), (4, 2), "skipped in b's own two folds");
    for f in ev.folds.iter().filter(|f| f.dataset == "b") {
        assert_eq!(f.experts, ["a"]);
        assert_eq!(f.dropped.len(), 1);
        let h = &f.held_out[0];
        assert!(matches!(
            h.outcome("expert:b"),
            Some(Outcome::Skipped { .. })
        ));
        ok(h.outcome("bcm").unwrap());
    }
    assert!(
        ev.notes
            .iter()
            .any(|n| n.starts_with("expert:b: dropped from 2"))
    );
}

#[test]
fn plans_that_cannot_train_are_typed_errors() {
    let mut o = opts();
    o.folds = Folds::Dataset;
    assert!(matches!(
        evaluate(&data(1, 4), &o, None),
        Err(MpfuseError::Evaluate(EvaluateError::TooFewDatasets {
            n_datasets: 1
        }))
    ));
    // One dataset of two demonstrations: holding one out leaves nothing to train.
    assert!(matches!(
        evaluate(&data(1, 2), &opts(), None),
        Err(MpfuseError::Evaluate(EvaluateError::TooFewToTrain { .. }))
    ));
    let mut o = opts();
    o.rules = Some(Vec::new());
    o.experts = false;
    o.tpgmm = TpGmmMode::Off;
    o.promp = false;
    o.baselines = false;
    assert!(matches!(
        evaluate(&data(2, 3), &o, None),
        Err(MpfuseError::Evaluate(EvaluateError::NoMethods))
    ));
    let mut o = opts();
    o.tpgmm = TpGmmMode::On;
    assert!(matches!(
        evaluate(&data(2, 3), &o, None),
        Err(MpfuseError::Evaluate(EvaluateError::NoFrames))
    ));
    let (_, sets) = library(2, 3);
    let twice = EvalData::from_datasets(vec!["a".into(), "a".into()], sets).unwrap();
    assert!(matches!(
        evaluate(&twice, &opts(), None),
        Err(MpfuseError::Evaluate(EvaluateError::Invalid { .. }))
    ));
    let (_, sets) = library(2, 3);
    assert!(EvalData::from_datasets(vec!["a".into()], sets).is_err());
}

#[test]
fn grbcm_asked_for_trains_a_communication_expert_per_fold() {
    let mut o = opts();
    o.rules = Some(vec![FusionRule::Grbcm, FusionRule::Bcm]);
    o.experts = false;
    let ev = evaluate(&data(3, 4), &o, None).unwrap();
    assert_eq!(
        ev.methods,
        ["grbcm", "bcm", "promp", "average", "average+offset"]
    );
    assert!(
        ev.notes.iter().any(|n| n.starts_with("grbcm")),
        "{:?}",
        ev.notes
    );
    let g = ev.method("grbcm").unwrap();
    assert_eq!((g.n, g.n_failed), (12, 0), "{:?}", g.first_failure);
}

#[test]
fn kept_trajectories_have_the_held_out_demo_shape() {
    let mut o = opts();
    o.keep_trajectories = true;
    o.rules = Some(vec![FusionRule::Bcm]);
    let ev = evaluate(&data(2, 3), &o, None).unwrap();
    for (_, h) in ev.held_out() {
        assert_eq!(h.times.as_ref().unwrap().len(), N_STEPS);
        assert_eq!(h.positions.as_ref().unwrap().len(), N_STEPS);
        for s in &h.scores {
            let t = s.trajectory.as_ref().unwrap();
            assert_eq!((t.len(), t[0].len()), (N_STEPS, 2));
        }
    }
}

fn example() -> Evaluation {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/example/library.toml");
    let m = Manifest::load(path).unwrap();
    let mut o = opts();
    o.rules = Some(vec![FusionRule::Bcm]);
    evaluate(&EvalData::from_manifest(&m).unwrap(), &o, None).unwrap()
}

#[test]
fn the_example_manifest_runs_tpgmm_on_its_frames_and_writes_csv() {
    let ev = example();
    assert_eq!(
        ev.methods,
        [
            "bcm",
            "expert:near",
            "expert:far",
            "expert:inner",
            "tpgmm",
            "promp",
            "average",
            "average+offset"
        ]
    );
    assert_eq!(ev.columns, ["x", "y", "z"]);
    let tp = ev.method("tpgmm").unwrap();
    assert_eq!((tp.n, tp.n_failed, tp.n_skipped), (12, 0, 0));
    assert!(ev.held_out().all(|(_, h)| h.file.is_some()));
    let csv = ev.to_csv().unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "fold,dataset,demo,file,x,y,cos_yaw,sin_yaw,method,status,rms,end,path,n_fallback,message,angle_rms_deg,angle_end_deg"
    );
    assert_eq!(lines.count(), 12 * 8);
    let json = serde_json::to_value(&ev).unwrap();
    assert_eq!(json["folds"][0]["held_out"][0]["scores"][0]["status"], "ok");
    assert!(json["summary"][0]["rms"]["median"].is_f64());
    // The example teaches the tool's orientation: the framework's rows score it (measured: BCM
    // 0.90° RMS, 0.003° at the end, mean over the folds), the position baselines do not.
    for m in ["bcm", "expert:near"] {
        let s = ev.method(m).unwrap();
        let (rms, end) = (
            s.angle_rms_deg.as_ref().unwrap(),
            s.angle_end_deg.as_ref().unwrap(),
        );
        assert!(rms.mean > 0.0 && rms.mean < 2.0, "{m}: {rms:?}");
        assert!(end.mean < 0.1 && end.worst < 0.5, "{m}: {end:?}");
    }
    for m in ["tpgmm", "promp", "average"] {
        assert!(ev.method(m).unwrap().angle_rms_deg.is_none(), "{m}");
    }
    // The summary aggregates the held-out scores.
    let per_demo: Vec<f64> = ev
        .held_out()
        .map(|(_, h)| match &h.scores[0].outcome {
            Outcome::Ok {
                orientation: Some(a),
                ..
            } => a.rms_deg,
            other => panic!("bcm has an orientation score: {other:?}"),
        })
        .collect();
    let mean = per_demo.iter().sum::<f64>() / per_demo.len() as f64;
    let got = ev
        .method("bcm")
        .unwrap()
        .angle_rms_deg
        .as_ref()
        .unwrap()
        .mean;
    assert!((got - mean).abs() < 1e-12, "{got} vs {mean}");
    assert!(json["summary"][0]["angle_rms_deg"]["mean"].is_f64());
    assert!(json["summary"][4].get("angle_rms_deg").is_none(), "tpgmm");
}

#[test]
fn folds_run_apart_and_assembled_in_any_order_are_the_evaluation() {
    let d = data(3, 3);
    let o = opts();
    let whole = evaluate(&d, &o, None).unwrap();
    let plan = mpfuse::evaluate::EvalPlan::new(&d, &o).unwrap();
    assert_eq!(plan.n_folds(), 9);
    // Each fold as a distributed engine ships it (JSON), in reverse order.
    let folds: Vec<mpfuse::evaluate::Fold> = (0..plan.n_folds())
        .rev()
        .map(|i| {
            let text = serde_json::to_string(&plan.fold(&d, &o, i)).unwrap();
            serde_json::from_str(&text).unwrap()
        })
        .collect();
    let joined = plan.clone().assemble(&d, &o, folds.clone()).unwrap();
    assert_eq!(
        serde_json::to_string(&joined).unwrap(),
        serde_json::to_string(&whole).unwrap()
    );
    // A fold missing or given twice is an error, not another evaluation.
    let mut short = folds.clone();
    short.pop();
    assert!(plan.clone().assemble(&d, &o, short).is_err());
    let mut twice = folds;
    twice[0] = twice[1].clone();
    assert!(plan.assemble(&d, &o, twice).is_err());
}
