//! Unit tests: analytic cases, invariants (proptest), typed errors, serde.

use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

use crate::{ContextualProMp, ProMp, ProMpError, ProMpParams};

/// A demonstration `[t, x1, x2]` with `n` samples from `t0` over `duration`.
fn demo(n: usize, t0: f64, duration: f64, f: impl Fn(f64) -> [f64; 2]) -> DMatrix<f64> {
    DMatrix::from_fn(n, 3, |r, c| {
        let s = r as f64 / (n - 1) as f64;
        if c == 0 {
            t0 + duration * s
        } else {
            f(s)[c - 1]
        }
    })
}

fn wave(a: f64, b: f64) -> impl Fn(f64) -> [f64; 2] {
    move |s| [a * (3.0 * s).sin() + b, (1.0 + b) * (5.0 * s).cos() - a * s]
}

fn demos(params: &[(f64, f64)]) -> Vec<DMatrix<f64>> {
    params
        .iter()
        .map(|&(a, b)| demo(25, 0.2 * a, 1.0 + b, wave(a, b)))
        .collect()
}

fn min_eig(m: &DMatrix<f64>) -> f64 {
    m.clone().symmetric_eigen().eigenvalues.min()
}

fn max_asym(m: &DMatrix<f64>) -> f64 {
    (m - m.transpose()).abs().max()
}

#[test]
fn basis_sums_to_one_and_stays_finite_far_outside() {
    let p = ProMpParams::new(7);
    for s in [-50.0, -1.0, 0.0, 0.3, 1.0, 2.0, 1e3] {
        let phi = p.basis(s);
        assert!(phi.iter().all(|v| v.is_finite() && *v >= 0.0), "phase {s}");
        assert!((phi.sum() - 1.0).abs() < 1e-14, "phase {s}");
    }
    // h = −1 / (8 n² ln 0.7), movement_primitives' width.
    assert!((p.rbf_width() + 1.0 / (8.0 * 49.0 * 0.7f64.ln())).abs() < 1e-18);
    assert_eq!(ProMpParams::default(), ProMpParams::new(10));
    assert_eq!(ProMpParams::default().ridge, 1e-12);
    assert_eq!(ProMpParams::default().overlap, 0.7);
}

#[test]
fn a_linear_combination_of_the_basis_is_recovered_exactly() {
    let mut params = ProMpParams::new(6);
    params.ridge = 1e-14;
    let w_true = DVector::from_fn(12, |i, _| (i as f64 * 0.7).sin() + 0.1 * i as f64);
    let promp = ProMp::from_weight_distribution(&params, 2, w_true.clone(), DMatrix::zeros(12, 12))
        .unwrap();
    let n = 40;
    let phases: Vec<f64> = (0..n).map(|r| r as f64 / (n - 1) as f64).collect();
    let means = promp.mean_trajectory(&phases).unwrap();
    // Time from 3.0 over 2.5 s: the phase normalisation must undo it.
    let demo = DMatrix::from_fn(n, 3, |r, c| {
        if c == 0 {
            3.0 + 2.5 * phases[r]
        } else {
            means[r][c - 1]
        }
    });
    let w = promp.weights_of(&demo).unwrap();
    assert!((&w - &w_true).amax() < 1e-8, "{}", (&w - &w_true).amax());
    // One demonstration: the weight mean is its weights and the covariance is zero.
    let fitted = ProMp::fit(&params, [&demo]).unwrap();
    assert!((fitted.weight_mean() - &w_true).amax() < 1e-8);
    assert_eq!(fitted.weight_cov().amax(), 0.0);
}

#[test]
fn via_point_with_zero_variance_on_a_point_mass_is_jittered_and_reported() {
    let params = ProMpParams::new(5);
    let d = demos(&[(1.0, 0.0)]);
    let promp = ProMp::fit(&params, &d).unwrap();
    assert_eq!(promp.report().n_jittered, 0);
    let y = DVector::from_vec(vec![0.0, 0.0]);
    let cond = promp
        .condition_via_point(0.5, &y, &DMatrix::zeros(2, 2))
        .unwrap();
    assert_eq!(cond.report().n_jittered, 1);
    assert!(cond.report().max_jitter > 0.0 && cond.report().max_jitter <= 1e-6);
    // Σ_w = 0: nothing moves.
    assert!((cond.weight_mean() - promp.weight_mean()).amax() < 1e-12);
}

#[test]
fn context_linear_in_the_weights_reproduces_a_training_demo() {
    // Every demonstration is a + b·c in weight space: the conditional at a training context
    // is that demo's weights, with zero covariance.
    let params = ProMpParams::new(6);
    let cs = [0.0, 0.5, 1.5, 2.0];
    let d: Vec<_> = cs
        .iter()
        .map(|&c| demo(30, 0.0, 1.0, wave(1.0 + c, 0.3 * c)))
        .collect();
    let contexts: Vec<Vec<f64>> = cs.iter().map(|&c| vec![c]).collect();
    let model = ContextualProMp::fit(&params, &d, &contexts).unwrap();
    let cond = model.condition_on_context(&[1.5]).unwrap();
    let w = model.marginal().weights_of(&d[2]).unwrap();
    assert!((cond.weight_mean() - &w).amax() < 1e-9);
    assert!(cond.weight_cov().amax() < 1e-9 * model.joint_cov().amax());
    let traj = model.predict(&[1.5], &[0.0, 0.5, 1.0]).unwrap();
    let demo_promp =
        ProMp::from_weight_distribution(&params, 2, w, DMatrix::zeros(12, 12)).unwrap();
    let own = demo_promp.mean_trajectory(&[0.0, 0.5, 1.0]).unwrap();
    for (m, o) in traj.means.iter().zip(&own) {
        assert!((m - o).amax() < 1e-9);
    }
}

#[test]
fn learn_duration_regresses_the_duration() {
    let mut params = ProMpParams::new(5);
    let d: Vec<_> = [1.0, 2.0, 3.0]
        .iter()
        .map(|&c| demo(20, 1.0, 0.5 + c, wave(c, 0.0)))
        .collect();
    let contexts = vec![vec![1.0], vec![2.0], vec![3.0]];
    let plain = ContextualProMp::fit(&params, &d, &contexts).unwrap();
    assert_eq!(
        plain.predict_duration(&[2.0]),
        Err(ProMpError::DurationNotLearned)
    );
    params.learn_duration = true;
    let model = ContextualProMp::fit(&params, &d, &contexts).unwrap();
    let (mean, var) = model.predict_duration(&[2.5]).unwrap();
    assert!(
        (mean - 3.0).abs() < 1e-12 && var.abs() < 1e-12,
        "{mean} {var}"
    );
}

#[test]
fn typed_errors_for_bad_input() {
    let p = ProMpParams::new(4);
    let good = demos(&[(1.0, 0.0), (1.2, 0.1)]);
    assert_eq!(
        ProMp::fit(&p, &Vec::new()).unwrap_err(),
        ProMpError::NoDemonstrations
    );
    let short = DMatrix::from_row_slice(1, 3, &[0.0, 1.0, 2.0]);
    assert_eq!(
        ProMp::fit(&p, [&short]).unwrap_err(),
        ProMpError::EmptyDemonstration {
            demo_idx: 0,
            n_rows: 1,
            n_cols: 3
        }
    );
    let time_only = DMatrix::from_column_slice(3, 1, &[0.0, 1.0, 2.0]);
    assert!(matches!(
        ProMp::fit(&p, [&time_only]),
        Err(ProMpError::EmptyDemonstration { .. })
    ));
    let mut nan = good[1].clone();
    nan[(4, 2)] = f64::NAN;
    assert_eq!(
        ProMp::fit(&p, [&good[0], &nan]).unwrap_err(),
        ProMpError::NonFinite {
            demo_idx: 1,
            row: 4,
            col: 2
        }
    );
    let mut inf = good[0].clone();
    inf[(0, 0)] = f64::INFINITY;
    assert!(matches!(
        ProMp::fit(&p, [&inf]),
        Err(ProMpError::NonFinite { .. })
    ));
    let mut back = good[0].clone();
    back[(7, 0)] = back[(6, 0)];
    assert_eq!(
        ProMp::fit(&p, [&back]).unwrap_err(),
        ProMpError::NonIncreasingTime {
            demo_idx: 0,
            row: 7
        }
    );
    let one_dim = good[0].columns(0, 2).into_owned();
    assert_eq!(
        ProMp::fit(&p, [&good[0], &one_dim]).unwrap_err(),
        ProMpError::DimensionMismatch {
            what: "demonstration dimensions",
            expected: 2,
            found: 1
        }
    );
    let mut bad = p.clone();
    bad.overlap = 1.0;
    assert!(matches!(
        ProMp::fit(&bad, &good),
        Err(ProMpError::InvalidParameter {
            name: "overlap",
            ..
        })
    ));
    bad = ProMpParams::new(0);
    assert!(matches!(
        ProMp::fit(&bad, &good),
        Err(ProMpError::InvalidParameter { .. })
    ));
    bad = p.clone();
    bad.ridge = -1.0;
    assert!(matches!(
        ProMp::fit(&bad, &good),
        Err(ProMpError::InvalidParameter { name: "ridge", .. })
    ));

    let promp = ProMp::fit(&p, &good).unwrap();
    assert!(matches!(
        promp.weights_of(&one_dim),
        Err(ProMpError::DimensionMismatch { .. })
    ));
    assert_eq!(
        promp.trajectory(&[0.0, f64::NAN]).unwrap_err(),
        ProMpError::NonFiniteInput { what: "phases" }
    );
    let y = DVector::from_vec(vec![0.0, 0.0]);
    let c2 = DMatrix::identity(2, 2);
    assert!(matches!(
        promp.condition_via_point(0.5, &DVector::zeros(3), &c2),
        Err(ProMpError::DimensionMismatch {
            expected: 2,
            found: 3,
            ..
        })
    ));
    assert!(matches!(
        promp.condition_via_point(0.5, &y, &DMatrix::identity(3, 3)),
        Err(ProMpError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        promp.condition_via_point(f64::NAN, &y, &c2),
        Err(ProMpError::NonFiniteInput { .. })
    ));
    // A negative via-point variance: S is indefinite, no jitter rescues it.
    assert_eq!(
        promp
            .condition_via_point(0.5, &y, &(-c2.clone()))
            .unwrap_err(),
        ProMpError::SingularCovariance {
            what: "via-point innovation covariance",
            size: 2,
            max_jitter: match promp.condition_via_point(0.5, &y, &(-c2.clone())) {
                Err(ProMpError::SingularCovariance { max_jitter, .. }) => max_jitter,
                _ => unreachable!(),
            },
        }
    );

    let ctx = vec![vec![0.0], vec![1.0]];
    assert_eq!(
        ContextualProMp::fit(&p, &good[..1], &ctx[..1]).unwrap_err(),
        ProMpError::TooFewDemonstrations { n_demos: 1, min: 2 }
    );
    assert_eq!(
        ContextualProMp::fit(&p, &good, &ctx[..1]).unwrap_err(),
        ProMpError::ContextCountMismatch {
            n_demos: 2,
            n_contexts: 1
        }
    );
    assert_eq!(
        ContextualProMp::fit(&p, &good, &[vec![0.0], vec![1.0, 2.0]]).unwrap_err(),
        ProMpError::ContextLengthMismatch {
            expected: 1,
            found: 2
        }
    );
    assert_eq!(
        ContextualProMp::fit(&p, &good, &[vec![], vec![]]).unwrap_err(),
        ProMpError::ContextLengthMismatch {
            expected: 1,
            found: 0
        }
    );
    assert_eq!(
        ContextualProMp::fit(&p, &good, &[vec![0.0], vec![f64::NAN]]).unwrap_err(),
        ProMpError::NonFiniteInput { what: "contexts" }
    );
    assert!(matches!(
        ContextualProMp::fit(&p, [&good[0], &nan], &ctx),
        Err(ProMpError::NonFinite { demo_idx: 1, .. })
    ));
    let model = ContextualProMp::fit(&p, &good, &ctx).unwrap();
    assert_eq!(
        model.predict(&[0.0, 1.0], &[0.5]).unwrap_err(),
        ProMpError::ContextLengthMismatch {
            expected: 1,
            found: 2
        }
    );
    assert_eq!(
        model.predict(&[f64::INFINITY], &[0.5]).unwrap_err(),
        ProMpError::NonFiniteInput { what: "context" }
    );
}

#[test]
fn serde_round_trip() {
    let d = demos(&[(1.0, 0.0), (1.3, 0.2), (0.8, -0.1)]);
    let mut params = ProMpParams::new(5);
    params.learn_duration = true;
    let model = ContextualProMp::fit(&params, &d, &[vec![0.0], vec![1.0], vec![2.0]]).unwrap();
    let json = serde_json::to_string(&model).unwrap();
    // serde_json's default float parsing may differ in the last bit: compare within rounding.
    let back: ContextualProMp = serde_json::from_str(&json).unwrap();
    assert_eq!(back.n_context(), 1);
    let (a, b) = (
        model.predict(&[0.5], &[0.3]).unwrap(),
        back.predict(&[0.5], &[0.3]).unwrap(),
    );
    assert!((&a.means[0] - &b.means[0]).amax() < 1e-14);
    let promp = model.marginal().clone();
    let json = serde_json::to_string(&promp).unwrap();
    let back: ProMp = serde_json::from_str(&json).unwrap();
    assert_eq!(back.params(), promp.params());
    assert!((back.weight_cov() - promp.weight_cov()).amax() < 1e-15);
}

fn arb_demos() -> impl Strategy<Value = Vec<(f64, f64)>> {
    prop::collection::vec((0.2f64..2.0, -0.5f64..0.5), 2..6)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn covariances_are_symmetric_psd(ab in arb_demos(), n_w in 2usize..9, s in 0.0f64..1.0) {
        let d = demos(&ab);
        let promp = ProMp::fit(&ProMpParams::new(n_w), &d).unwrap();
        let cov = promp.weight_cov();
        let scale = cov.amax().max(1e-300);
        prop_assert!(max_asym(cov) == 0.0);
        prop_assert!(min_eig(cov) >= -1e-12 * scale);
        let traj = promp.trajectory(&[0.0, s, 1.0]).unwrap();
        for c in &traj.covs {
            prop_assert!(max_asym(c) == 0.0);
            prop_assert!(min_eig(c) >= -1e-12 * scale);
        }
        let contexts: Vec<Vec<f64>> = ab.iter().map(|&(a, b)| vec![a, b]).collect();
        let model = ContextualProMp::fit(&ProMpParams::new(n_w), &d, &contexts).unwrap();
        let cond = model.condition_on_context(&[1.0, 0.0]).unwrap();
        prop_assert!(max_asym(cond.weight_cov()) == 0.0);
        prop_assert!(min_eig(cond.weight_cov()) >= -1e-9 * scale);
    }

    #[test]
    fn a_tight_via_point_is_passed_through(
        ab in arb_demos(), s in 0.0f64..1.0, dy in -0.2f64..0.2,
    ) {
        let d = demos(&ab);
        let mut params = ProMpParams::new(6);
        params.covariance_regularizer = 1e-6;
        let promp = ProMp::fit(&params, &d).unwrap();
        let mean = &promp.mean_trajectory(&[s]).unwrap()[0];
        let y = mean.add_scalar(dy);
        let cond = promp.condition_via_point(s, &y, &(DMatrix::identity(2, 2) * 1e-12)).unwrap();
        let traj = cond.trajectory(&[s]).unwrap();
        prop_assert!((&traj.means[0] - &y).amax() < 1e-5, "{}", (&traj.means[0] - &y).amax());
        prop_assert!(traj.covs[0].amax() < 1e-9);
    }
}
