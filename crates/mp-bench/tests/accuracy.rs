//! The accuracy harness at reduced size (issue 12): the default configuration against TP-GMM,
//! unit invariance, and the harness's own bookkeeping (leave-one-out, determinism, checks).

use mp_bench::accuracy::{
    self, CaseName, CaseReport, Configuration, DEFAULT, HarnessOptions, MethodEval, ProbeScore,
    Score, TPGMM_ALL, TaskUnits, YawAs,
};
use mp_bench::reproduce::Options;

fn quick() -> Options {
    Options {
        quick: true,
        ..Options::default()
    }
}

fn default_cfg(k: usize) -> Configuration {
    accuracy::configurations(k, 7)
        .into_iter()
        .find(|c| c.name == DEFAULT)
        .expect("the ablation ends with the default")
}

fn paper_cfg(k: usize) -> Configuration {
    accuracy::configurations(k, 7)
        .into_iter()
        .find(|c| c.name == accuracy::PAPER)
        .expect("the ablation starts with the paper preset")
}

/// The issue's first target ("the default beats TP-GMM trained on every demonstration on mean RMS
/// and mean end error") on reduced scenarios of four characters. Measured at this reduced size
/// with issue 20's second round (path residual, task blend, shared windows; RMS / end, §5.1 in
/// its units, others m): rivets default 0.0024 / 0.0001 vs TP-GMM 0.0045 / 0.0027, nutplates
/// 0.0074 / 0.0001 vs 0.0097 / 0.0033, clustered 0.0054 / 0.0001 vs 0.0113 / 0.0038, §5.1 0.460
/// / 0.000 vs 1.229 / 0.281 — every RMS and end beaten (asserted; before the second round §5.1's
/// RMS was 40 % behind TP-GMM's at this size and the check only asked for 1.5×). Before issue
/// 20, without the length-scale floor at the demonstrations' spacing it failed on the rivets and
/// the clustered library; without either half of the end-point fix on the nutplates. The
/// default also beats the paper preset on both metrics by a wide margin everywhere.
#[test]
fn default_beats_tpgmm_where_measured_and_the_paper_preset_everywhere() {
    for name in [
        CaseName::Rivets,
        CaseName::Nutplates,
        CaseName::Clustered,
        CaseName::Sec51,
    ] {
        let case = accuracy::case(name, &quick());
        let fw = accuracy::eval_framework(&case, &default_cfg(case.n_components), false).unwrap();
        let pp = accuracy::eval_framework(&case, &paper_cfg(case.n_components), false).unwrap();
        let tp = accuracy::eval_tpgmm_all(&case, 7, false).unwrap();
        let (f, p, t) = (fw.mean(), pp.mean(), tp.mean());
        let msg = format!(
            "{}: default RMS {:.4} end {:.4}; paper RMS {:.4} end {:.4}; TP-GMM RMS {:.4} end {:.4}",
            name.id(),
            f.rms,
            f.end,
            p.rms,
            p.end,
            t.rms,
            t.end
        );
        assert!(f.rms < 0.8 * p.rms && f.end < 0.5 * p.end, "{msg}");
        assert!(f.end < 0.2 * t.end, "{msg}");
        assert!(f.rms < t.rms, "{msg}");
    }
}

/// The task vector `(x, y, yaw)` with x, y in mm instead of m (`position_scale` declared) and
/// the yaw in degrees instead of radians (declared as a degree angle) changes no prediction of
/// the default configuration by more than 1e-6 relative; nor does mm alone.
#[test]
fn rescaling_task_units_leaves_predictions_unchanged() {
    let case = accuracy::case(CaseName::Clustered, &quick());
    let cfg = default_cfg(case.n_components);
    let metres_rad = TaskUnits {
        per_unit: 1.0,
        yaw: YawAs::Radians,
    };
    let mm_deg = TaskUnits {
        per_unit: 1000.0,
        yaw: YawAs::Degrees,
    };
    let u = accuracy::unit_change(&case, &cfg, metres_rad, mm_deg).unwrap();
    assert!(u <= 1e-6, "m, rad -> mm, deg: relative change {u:.3e}");
    let u = accuracy::unit_change(&case, &cfg, case.units, case.units.scaled(1000.0)).unwrap();
    assert!(u <= 1e-6, "m -> mm: relative change {u:.3e}");
}

#[test]
fn leave_one_out_drops_exactly_one_demonstration() {
    let case = accuracy::case(CaseName::Clustered, &quick());
    let full = accuracy::framework_datasets(&case, case.units, None);
    let cut = accuracy::framework_datasets(&case, case.units, Some((1, 2)));
    for (k, (a, b)) in full.iter().zip(&cut).enumerate() {
        let expect = a.n_demos() - usize::from(k == 1);
        assert_eq!(b.n_demos(), expect);
    }
    // The demonstration after the dropped one moved up by one place.
    assert_eq!(cut[1].demos[2], full[1].demos[3]);
    let e = accuracy::eval_framework(&case, &default_cfg(case.n_components), true).unwrap();
    assert_eq!(e.loo.len(), case.scenario.n_demos());
    assert!(e.loo.iter().all(|s| s.rms.is_finite() && s.rms > 0.0));
}

fn without_times(r: &[CaseReport]) -> String {
    let mut r = r.to_vec();
    for x in &mut r {
        for m in &mut x.methods {
            m.train_ms = 0.0;
        }
    }
    serde_json::to_string(&r).unwrap()
}

#[test]
fn harness_is_deterministic_and_outside_shares_the_clustered_leave_one_out() {
    let opts = HarnessOptions {
        scenario: quick(),
        ..HarnessOptions::default()
    };
    let names = [CaseName::Clustered, CaseName::Outside];
    let a = accuracy::run_cases(&names, &opts).unwrap();
    let b = accuracy::run_cases(&names, &opts).unwrap();
    assert_eq!(without_times(&a), without_times(&b));
    // The configurations, TP-GMM on all demos, per dataset (mean and best), the floor, and
    // issue 20's contextual ProMP, average and average + start offset.
    let n_methods = accuracy::configurations(5, 7).len() + 4 + 3;
    for r in &a {
        // Plus TP-GMM at the K that BIC chose when it differs from the case's.
        let bic_k = r.method(accuracy::DEFAULT_BIC).unwrap().k;
        let extra = usize::from(bic_k != r.case.n_components);
        assert_eq!(r.methods.len(), n_methods + extra);
        assert_eq!(r.method(accuracy::TPGMM_ALL_BIC_K).is_some(), extra == 1);
        let floor = r.method(accuracy::FLOOR).unwrap();
        for m in r.methods.iter().filter(|m| m.method != accuracy::FLOOR) {
            // The presets, learnt from noisy demonstrations, stay above the truth's own
            // K-component GMM (EM + end-anchored refit) on average over the test frames.
            if [accuracy::PAPER, DEFAULT].contains(&m.method.as_str()) {
                assert!(m.mean().rms > floor.mean().rms, "{}", m.method);
            }
            assert_eq!(m.tests.len(), r.case.scenario.tests.len());
            assert_eq!(m.probes.len(), r.case.probes.len());
            // Leave-one-out for the presets, TP-GMM and issue 20's baselines, not for the
            // single switches.
            let presets = [
                accuracy::PAPER,
                DEFAULT,
                accuracy::DEFAULT_BIC,
                accuracy::PROMP,
                accuracy::AVERAGE,
                accuracy::AVERAGE_OFFSET,
            ];
            let n_loo = if presets.contains(&m.method.as_str()) || m.method.starts_with("TP-GMM") {
                r.case.scenario.n_demos()
            } else {
                0
            };
            assert_eq!(m.loo.len(), n_loo, "{}", m.method);
        }
    }
    for (x, y) in a[0].methods.iter().zip(&a[1].methods) {
        assert_eq!(x.loo, y.loo);
    }
    // Every table is rectangular; one check line per target at least.
    for t in accuracy::tables(&a) {
        assert!(
            t.rows.iter().all(|r| r.len() == t.header.len()),
            "{}",
            t.name
        );
    }
    let md = accuracy::markdown(&a, "accuracy --quick", "abc", 1.0);
    assert!(md.contains("mean RMS better than TP-GMM"));
}

fn eval(method: &str, rms: f64, end: f64, probe_end: f64, ratio: Option<f64>) -> MethodEval {
    let s = Score {
        rms,
        end,
        lateral: end,
    };
    MethodEval {
        method: method.into(),
        tests: vec![s, s],
        probes: vec![ProbeScore {
            score: Score {
                end: probe_end,
                ..s
            },
            variance_ratio: ratio,
            expert_alone: None,
        }],
        loo: Vec::new(),
        train_ms: 1.0,
        k: 3,
        unit_change: Some(2e-6),
    }
}

#[test]
fn checks_compare_the_default_with_tpgmm_and_the_stated_bounds() {
    let mut case = accuracy::case(CaseName::Clustered, &quick());
    case.end_noise = 0.001;
    let r = CaseReport {
        case,
        methods: vec![
            eval(DEFAULT, 0.010, 0.004, 0.0019, Some(0.05)),
            eval(TPGMM_ALL, 0.020, 0.003, 0.0, None),
        ],
    };
    let v: Vec<(String, Option<bool>)> = accuracy::checks(&r)
        .into_iter()
        .map(|c| (c.target, c.pass))
        .collect();
    let get = |p: &str| v.iter().find(|(t, _)| t.starts_with(p)).unwrap().1;
    assert_eq!(get("mean RMS better"), Some(true));
    assert_eq!(get("mean end error better"), Some(false));
    assert_eq!(get("at dataset centres: end error"), Some(true)); // 1.9 ≤ 2 × 1 mm
    assert_eq!(get("at dataset centres: that expert"), Some(true));
    assert_eq!(get("unit invariance"), Some(false)); // 2e-6 > 1e-6
}

#[test]
fn percentile_interpolates_like_numpy() {
    assert!((accuracy::percentile(&[5.0, 1.0, 3.0, 2.0, 4.0], 0.95) - 4.8).abs() < 1e-12);
    assert_eq!(accuracy::percentile(&[7.0], 0.95), 7.0);
    assert!(accuracy::percentile(&[], 0.5).is_nan());
}
