//! Numerical stress and bad data through the public API (`mpfuse::…`): extreme scales, `K`
//! close to `N`, almost-duplicate task parameters, `M = 1` and `M = 10,000` experts, NaN/inf,
//! empty data, one sample, mismatched dimensions, unreachable poses. Each case either works (and
//! then every number in the result is finite) or gives a typed error; nothing panics and nothing
//! is NaN. The catalogue in `docs/robustness.md` cites these tests by name.

use mpfuse::bcm::{Bcm, BcmError, BcmParams, ExpertPredictions, FusionRule, Prior};
use mpfuse::framework::{
    CommunicationParams, Dataset, Demonstration, FrameworkError, Library, LibraryParams,
    PredictOptions, TimeGrid,
};
use mpfuse::gmm::{GmmError, GmmParams, Init};
use mpfuse::gp::{GpError, GpParams, Hyperparameters, Kernel, Tuning};
use mpfuse::nalgebra::{DMatrix, Isometry3, Vector3};
use mpfuse::tpgmm::{Frame, TpDemonstration, TpGmmError, TpGmmParams};
use mpfuse::yumi::{Arm, IkParams, IkTarget, Yumi, YumiError};

fn all_finite<'a>(v: impl IntoIterator<Item = &'a f64>) -> bool {
    v.into_iter().all(|x| x.is_finite())
}

/// `n` samples `[t, x, y]` of a smooth curve, positions multiplied by `scale`.
fn curve(n: usize, q: f64, scale: f64) -> DMatrix<f64> {
    DMatrix::from_fn(n, 3, |i, j| {
        let t = i as f64 / (n - 1).max(1) as f64;
        match j {
            0 => t,
            1 => scale * (t + 0.01 * (7.0 * t).sin()),
            _ => scale * (q * t * t + 0.01 * (5.0 * t).cos()),
        }
    })
}

fn dataset(qs: &[f64], scale: f64) -> Dataset {
    Dataset::new(
        qs.iter()
            .map(|&q| Demonstration::new(curve(20, q, scale), vec![q * scale]))
            .collect(),
    )
}

/// Trains and predicts; an `Ok` prediction must be finite everywhere.
fn train_predict(
    params: &LibraryParams,
    data: &[Dataset],
    q: &[f64],
    rule: FusionRule,
) -> Result<(), FrameworkError> {
    let lib = Library::train(params, data)?;
    let mut opts = PredictOptions::new(rule);
    opts.times = TimeGrid::Uniform { n_steps: 10 };
    let p = lib.predict(q, &opts)?;
    assert!(all_finite(&p.theta), "theta {:?}", p.theta);
    assert!(all_finite(p.trajectory.mean.iter()), "trajectory mean");
    assert!(
        p.trajectory.cov.iter().all(|c| all_finite(c.iter())),
        "trajectory covariance"
    );
    assert!(all_finite(&p.fusion.var) && p.fusion.var.iter().all(|&v| v > 0.0));
    Ok(())
}

// ------------------------------------------------------------------------------------------
// extreme scales

/// Largest GMR error relative to `scale` at t = 0.25, 0.5, 0.75 against the curve the data
/// sample, `scale · sin((j + 1) t)` for output j = 1, 2.
fn gmr_rel_error(gmm: &mpfuse::gmm::Gmm, scale: f64) -> f64 {
    let gmr = gmm.gmr(&[0]).expect("gmr on time");
    let mut worst = 0.0f64;
    for t in [0.25, 0.5, 0.75] {
        let p = gmr.predict(&[t]).expect("gmr prediction");
        assert!(all_finite(p.mean.iter()) && all_finite(p.cov.iter()));
        for j in 0..2 {
            let truth = scale * ((j as f64 + 2.0) * t).sin();
            worst = worst.max((p.mean[j] - truth).abs() / scale);
        }
    }
    worst
}

/// Every named scale from 1e-9 to 1e9 must fit (both initialisations) and GMR must follow the
/// sampled curve to within 8 % of the scale at every one (measured: up to 6 % with k-means++
/// and 3 components; a flat or wrongly scaled mean is off by ~50 %). Before issue 14 this
/// accepted any error at any scale but 1 and checked only finiteness.
#[test]
fn gmm_fit_and_gmr_at_scales_1e_minus_9_to_1e9() {
    for scale in [1e-9, 1e-6, 1.0, 1e6, 1e9] {
        let data = DMatrix::from_fn(200, 3, |i, j| {
            let t = i as f64 / 199.0;
            if j == 0 {
                t
            } else {
                scale * ((j as f64 + 1.0) * t).sin()
            }
        });
        for init in [Init::KMeansPlusPlus, Init::TimeBins { dim: 0 }] {
            let fit = GmmParams::new(3)
                .init(init.clone())
                .fit(&data)
                .unwrap_or_else(|e| panic!("scale {scale}, {init:?}: {e}"));
            let gmm = fit.gmm();
            assert!(all_finite(gmm.weights()), "scale {scale}: weights");
            let err = gmr_rel_error(gmm, scale);
            assert!(
                err < 0.08,
                "scale {scale}, {init:?}: GMR error {err:.2e} of the scale"
            );
        }
    }
}

/// Every named scale pair must fit. The hyperparameters (in standardised output units) must not
/// depend on the output scale at all; at input scales 1 and 1e6 the prediction follows the data
/// to within 5 % of the output scale (measured 1.1 % at 1e6, where the length scale sits at
/// the default upper bound 1e5). At input scale 1e-6 the default length-scale bounds
/// (scikit-learn's absolute 1e-5 … 1e5) exclude every useful length scale: the fit is `Ok` but
/// flat (measured error 33 %), reported as a finding, not asserted. Before issue 14 any error
/// but `InvalidSetting` passed.
#[test]
fn gp_fit_at_scales_1e_minus_6_and_1e6() {
    let mut reference: Vec<(f64, Vec<f64>, f64)> = Vec::new();
    for (sx, sy) in [
        (1e-6, 1.0),
        (1e6, 1.0),
        (1.0, 1e-6),
        (1.0, 1e6),
        (1e-6, 1e-6),
        (1e6, 1e6),
    ] {
        let x = DMatrix::from_fn(8, 1, |i, _| sx * i as f64 / 7.0);
        let y = DMatrix::from_fn(8, 2, |i, j| {
            sy * ((i as f64 / 7.0) * (j as f64 + 1.0)).sin()
        });
        let gp = GpParams::new(Kernel::SquaredExponential)
            .seed(1)
            .fit(&x, &y)
            .unwrap_or_else(|e| panic!("({sx}, {sy}): {e}"));
        let h = gp.hyperparameters();
        assert!(gp.log_marginal_likelihood().is_finite());
        match reference.iter().find(|r| r.0 == sx) {
            Some((_, ell, sf2)) => {
                assert!(
                    ell.iter()
                        .zip(&h.length_scales)
                        .all(|(a, b)| (a - b).abs() <= 1e-4 * a.abs()),
                    "({sx}, {sy}): length scales {:?} depend on the output scale ({ell:?})",
                    h.length_scales
                );
                assert!(
                    (sf2 - h.signal_variance).abs() <= 1e-4 * sf2,
                    "({sx}, {sy}): signal variance {} depends on the output scale ({sf2})",
                    h.signal_variance
                );
            }
            None => reference.push((sx, h.length_scales.clone(), h.signal_variance)),
        }
        for u in [0.3, 0.5, 0.8] {
            let p = gp.predict(&[sx * u]).expect("predict");
            assert!(p.latent_variance >= 0.0 && all_finite(&p.variance));
            for j in 0..2 {
                let truth = sy * (u * (j as f64 + 1.0)).sin();
                let err = (p.mean[j] - truth).abs() / sy;
                assert!(
                    sx < 1e-3 || err < 0.05,
                    "({sx}, {sy}) at {u}, output {j}: error {err:.2e} × sy"
                );
            }
        }
    }
}

/// The library at scales 1e-6 and 1e6 must train and predict with every rule, finite. At 1e-6 the
/// predicted end point must follow the task parameter to within 5 % of the scale (measured:
/// 2.5 % for gPoE, 1.5 % for BCM). At 1e6 it is 22 % off in x for every rule (and 27 % in y at
/// 1e3) — a framework accuracy finding reported to the lead (issue 12), so only `Ok` and
/// finiteness are asserted there. Before issue 14 the result was discarded (`let _ =`), so this
/// test could not fail.
#[test]
fn library_at_scales_1e_minus_6_and_1e6_works() {
    for scale in [1e-6, 1e6] {
        let data = [
            dataset(&[0.0, 0.3, 0.6], scale),
            dataset(&[0.9, 1.2, 1.5], scale),
        ];
        let lib = Library::train(&LibraryParams::new(2), &data)
            .unwrap_or_else(|e| panic!("scale {scale}: {e}"));
        let q = 0.45;
        for rule in [FusionRule::Bcm, FusionRule::Rbcm, FusionRule::Gpoe] {
            let mut opts = PredictOptions::new(rule);
            opts.times = TimeGrid::Uniform { n_steps: 10 };
            let p = lib
                .predict(&[q * scale], &opts)
                .unwrap_or_else(|e| panic!("scale {scale}, {rule:?}: {e}"));
            assert!(all_finite(&p.theta) && all_finite(p.trajectory.mean.iter()));
            let m = &p.trajectory.mean;
            let end = m.row(m.nrows() - 1);
            // The curve at t = 1: x = 1 + 0.01 sin 7, y = q + 0.01 cos 5 (times the scale).
            let (x, y) = (1.0 + 0.01 * 7f64.sin(), q + 0.01 * 5f64.cos());
            let err = ((end[0] / scale - x).abs()).max((end[1] / scale - y).abs());
            assert!(
                scale > 1.0 || err < 0.05,
                "scale {scale}, {rule:?}: end point error {err:.2e} × scale"
            );
        }
    }
}

// ------------------------------------------------------------------------------------------
// K close to N, one sample, empty

#[test]
fn gmm_with_k_close_to_n() {
    let data = curve(6, 0.5, 1.0);
    for k in 1..=6 {
        match GmmParams::new(k).fit(&data) {
            Ok(fit) => {
                assert_eq!(fit.gmm().n_components(), k);
                assert!(
                    fit.gmm()
                        .components()
                        .iter()
                        .all(|c| all_finite(c.cov().iter()))
                );
            }
            Err(e) => panic!("K = {k} of N = 6 should fit (regularised): {e}"),
        }
    }
    assert!(matches!(
        GmmParams::new(7).fit(&data),
        Err(GmmError::TooFewSamples { .. })
    ));
}

#[test]
fn gmm_one_sample_and_empty() {
    let one = DMatrix::from_row_slice(1, 3, &[0.0, 1.0, 2.0]);
    match GmmParams::new(1).fit(&one) {
        Ok(fit) => assert!(all_finite(fit.gmm().component(0).cov().iter())),
        Err(e) => assert!(matches!(
            e,
            GmmError::TooFewSamples { .. } | GmmError::NotSpd { .. }
        )),
    }
    assert!(matches!(
        GmmParams::new(2).fit(&one),
        Err(GmmError::TooFewSamples { .. })
    ));
    let empty = DMatrix::<f64>::zeros(0, 3);
    assert!(matches!(
        GmmParams::new(1).fit(&empty),
        Err(GmmError::EmptyData { .. })
    ));
}

#[test]
fn gp_one_sample_and_empty() {
    let x = DMatrix::from_row_slice(1, 1, &[0.5]);
    let y = DMatrix::from_row_slice(1, 1, &[2.0]);
    let gp = GpParams::new(Kernel::Matern52)
        .fit(&x, &y)
        .expect("one sample");
    let p = gp.predict(&[0.5]).unwrap();
    assert!(all_finite(&p.mean) && all_finite(&p.variance));
    let x0 = DMatrix::<f64>::zeros(0, 1);
    let y0 = DMatrix::<f64>::zeros(0, 1);
    assert!(matches!(
        GpParams::new(Kernel::Matern52).fit(&x0, &y0),
        Err(GpError::EmptyData { .. })
    ));
}

#[test]
fn library_demo_with_fewer_rows_than_components_is_typed() {
    let tiny = Dataset::new(vec![
        Demonstration::new(curve(2, 0.0, 1.0), vec![0.0]),
        Demonstration::new(curve(2, 0.5, 1.0), vec![0.5]),
    ]);
    let r = Library::train(&LibraryParams::new(3), &[tiny]);
    assert!(
        matches!(
            r,
            Err(FrameworkError::DemoTooSmall { .. } | FrameworkError::Gmm { .. })
        ),
        "{r:?}"
    );
}

// ------------------------------------------------------------------------------------------
// almost-duplicate task parameters

#[test]
fn gp_with_almost_duplicate_inputs_and_no_noise() {
    let x = DMatrix::from_row_slice(3, 1, &[0.3, 0.3 + 1e-13, 0.9]);
    let y = DMatrix::from_row_slice(3, 1, &[1.0, 1.0 + 1e-9, -1.0]);
    let hyp = Hyperparameters {
        signal_variance: 1.0,
        length_scales: vec![0.5],
        noise_variance: 0.0,
        bias_variance: 0.0,
        slope_variance: 0.0,
    };
    match GpParams::fixed(Kernel::SquaredExponential, &hyp).fit(&x, &y) {
        Ok(gp) => {
            let p = gp.predict(&[0.6]).unwrap();
            assert!(all_finite(&p.mean) && all_finite(&p.variance));
        }
        Err(e) => assert!(
            matches!(e, GpError::DuplicateInputs { .. } | GpError::NotSpd { .. }),
            "{e}"
        ),
    }
    // Fitted noise repairs it.
    let gp = GpParams::new(Kernel::SquaredExponential)
        .noise_variance(Tuning::Optimised {
            lower: 1e-8,
            upper: 1.0,
        })
        .fit(&x, &y);
    if let Ok(gp) = gp {
        assert!(all_finite(&gp.predict(&[0.6]).unwrap().mean));
    }
}

#[test]
fn library_with_almost_duplicate_and_duplicate_task_parameters() {
    for delta in [1e-12, 0.0] {
        let data = [
            dataset(&[0.3, 0.3 + delta, 0.31], 1.0),
            dataset(&[0.9, 0.9 + delta], 1.0),
        ];
        for rule in FusionRule::ALL {
            if rule == FusionRule::Grbcm {
                continue;
            }
            let r = train_predict(&LibraryParams::new(2), &data, &[0.5], rule);
            assert!(
                r.is_ok() || matches!(r, Err(FrameworkError::Gp { .. })),
                "delta {delta}, {rule:?}: {r:?}"
            );
        }
    }
}

#[test]
fn tpgmm_with_almost_identical_frames() {
    let demos: Vec<TpDemonstration> = (0..3)
        .map(|i| {
            let eps = 1e-12 * i as f64;
            let frames = vec![
                Frame::identity(3),
                Frame::planar([1.0 + eps, 0.5], 0.1 + eps),
            ];
            TpDemonstration::new(curve(30, 0.5, 1.0), frames)
        })
        .collect();
    match tp_params().fit(&demos) {
        Ok(model) => {
            let frames = [Frame::identity(3), Frame::planar([1.0, 0.5], 0.1)];
            let r = model
                .reproduce(&frames, &[0.0, 0.5, 1.0])
                .expect("reproduce");
            for s in 0..r.n_steps() {
                assert!(all_finite(r.mean(s).iter()) && all_finite(r.cov(s).iter()));
            }
        }
        Err(e) => assert!(!matches!(e, TpGmmError::InvalidParam { .. }), "{e}"),
    }
}

// ------------------------------------------------------------------------------------------
// M = 1 and M = 10,000 experts

#[test]
fn one_expert_library_predicts_with_every_rule() {
    let data = [dataset(&[0.0, 0.4, 0.8], 1.0)];
    let mut params = LibraryParams::new(2);
    params.communication = Some(CommunicationParams::new(2, 3));
    for rule in FusionRule::ALL {
        train_predict(&params, &data, &[0.5], rule).unwrap_or_else(|e| panic!("{rule:?}: {e}"));
    }
}

/// Deterministic pseudo-random numbers in [0, 1) (no RNG crate needed in this test).
fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6_364_136_223_846_793_005)
        .wrapping_add(1_442_695_040_888_963_407);
    (*state >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn fusion_of_one_and_ten_thousand_experts() {
    let n_out = 8;
    let prior_var = vec![1.0; n_out];
    let prior = Prior::zero_mean(&prior_var);
    let comm_m = vec![0.1; n_out];
    let comm_v = vec![0.9; n_out];
    for m in [1usize, 10_000] {
        let mut s = 42u64;
        let mean: Vec<f64> = (0..m * n_out).map(|_| 2.0 * lcg(&mut s) - 1.0).collect();
        // Variances from far below to above the prior: BCM must fall back where its precision
        // Σσ⁻² − (M−1)σ**⁻² is not positive, never return it.
        let var: Vec<f64> = (0..m * n_out)
            .map(|_| 10f64.powf(-3.0 + 3.5 * lcg(&mut s)))
            .collect();
        for rule in FusionRule::ALL {
            let bcm = Bcm::new(BcmParams::new(rule)).unwrap();
            let f = bcm
                .fuse(&mean, &var, &prior, Some((&comm_m, &comm_v)))
                .unwrap();
            assert!(
                all_finite(&f.mean) && all_finite(&f.var),
                "M = {m}, {rule:?}"
            );
            assert!(
                f.var.iter().all(|&v| v > 0.0),
                "M = {m}, {rule:?}: {:?}",
                f.var
            );
            assert!(all_finite(&f.weights) && all_finite(&f.expert_weight));
            if m == 1 {
                for ((fm, &fb), &m0) in f.mean.iter().zip(&f.fallback).zip(&mean) {
                    // PoE, gPoE and BCM return a single expert unchanged (rBCM/GRBCM weight it
                    // by β against the base).
                    if matches!(rule, FusionRule::Poe | FusionRule::Gpoe | FusionRule::Bcm) && !fb {
                        assert!((fm - m0).abs() < 1e-9 * (1.0 + m0.abs()), "{rule:?}");
                    }
                }
            }
            // Batch path, 3 queries.
            let q = 3;
            let mb: Vec<f64> = mean
                .chunks(n_out)
                .flat_map(|c| c.iter().cycle().take(q * n_out))
                .copied()
                .collect();
            let vb: Vec<f64> = var
                .chunks(n_out)
                .flat_map(|c| c.iter().cycle().take(q * n_out))
                .copied()
                .collect();
            let cm: Vec<f64> = comm_m.iter().cycle().take(q * n_out).copied().collect();
            let cv: Vec<f64> = comm_v.iter().cycle().take(q * n_out).copied().collect();
            let ex = ExpertPredictions::new(&mb, &vb, m, q, n_out).unwrap();
            let b = bcm
                .fuse_batch(&ex, &prior, Some((&cm, &cv)), false)
                .unwrap();
            assert!(all_finite(&b.mean) && b.var.iter().all(|&v| v.is_finite() && v > 0.0));
        }
    }
}

#[test]
fn fusion_at_the_edges_of_the_f64_range_is_finite_or_typed() {
    let prior_var = [1.0];
    let prior = Prior::zero_mean(&prior_var);
    let cases: [(&[f64], &[f64]); 5] = [
        (&[1.0, 2.0], &[f64::MIN_POSITIVE, f64::MIN_POSITIVE]),
        (&[1e300, -1e300], &[1e-10, 1e-10]),
        (&[1e308, 1e308], &[1.0, 1.0]),
        (&[0.0, 1.0], &[1e300, 1e300]),
        (&[0.5, 0.5], &[1e-300, 1e300]),
    ];
    let mut bad = Vec::new();
    for (mean, var) in cases {
        for rule in FusionRule::ALL {
            let bcm = Bcm::new(BcmParams::new(rule)).unwrap();
            let comm = ([0.0][..].as_ref(), [1.0][..].as_ref());
            // An overflow is `NonFiniteResult`, never an `Ok` holding NaN / inf.
            let r = bcm.fuse(mean, var, &prior, Some(comm));
            if let Err(e) = &r {
                assert!(
                    matches!(
                        e,
                        BcmError::NonFiniteResult { .. } | BcmError::InvalidPrediction { .. }
                    ),
                    "{e}"
                );
            }
            if let Ok(f) = r {
                let ok = all_finite(&f.mean)
                    && f.var.iter().all(|&v| v.is_finite() && v > 0.0)
                    && all_finite(&f.weights)
                    && all_finite(&f.expert_weight);
                if !ok {
                    bad.push(format!(
                        "{rule:?} on means {mean:?}, variances {var:?}: Ok with mean {:?}, var {:?}, weights {:?}",
                        f.mean, f.var, f.weights
                    ));
                }
            }
        }
    }
    assert!(bad.is_empty(), "non-finite Ok results:\n{}", bad.join("\n"));
}

// ------------------------------------------------------------------------------------------
// NaN / inf, mismatched dimensions

#[test]
fn nan_and_inf_are_typed_errors_in_every_crate() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut data = curve(20, 0.5, 1.0);
        data[(7, 2)] = bad;
        assert!(matches!(
            GmmParams::new(2).fit(&data),
            Err(GmmError::NonFinite { .. })
        ));
        let x = DMatrix::from_row_slice(3, 1, &[0.0, bad, 1.0]);
        let y = DMatrix::from_row_slice(3, 1, &[0.0, 1.0, 2.0]);
        assert!(matches!(
            GpParams::new(Kernel::SquaredExponential).fit(&x, &y),
            Err(GpError::NonFinite { .. })
        ));
        let bcm = Bcm::new(BcmParams::default()).unwrap();
        let prior = [1.0];
        assert!(matches!(
            bcm.fuse(&[bad, 0.0], &[0.5, 0.5], &Prior::zero_mean(&prior), None),
            Err(BcmError::InvalidPrediction { expert: 0, .. })
        ));
        assert!(matches!(
            bcm.fuse(&[0.0, 0.0], &[0.5, bad], &Prior::zero_mean(&prior), None),
            Err(BcmError::InvalidPrediction { expert: 1, .. })
        ));
        let mut ds = dataset(&[0.0, 0.5], 1.0);
        ds.demos[1].samples[(3, 1)] = bad;
        assert!(matches!(
            Library::train(&LibraryParams::new(2), &[ds]),
            Err(FrameworkError::NonFinite { .. })
        ));
        let mut ds = dataset(&[0.0, 0.5], 1.0);
        ds.demos[0].task[0] = bad;
        assert!(matches!(
            Library::train(&LibraryParams::new(2), &[ds]),
            Err(FrameworkError::NonFinite { .. })
        ));
        let frames = vec![Frame::identity(3), Frame::planar([bad, 0.0], 0.0)];
        let demos = vec![TpDemonstration::new(curve(20, 0.5, 1.0), frames.clone()); 2];
        assert!(tp_params().fit(&demos).is_err());
    }
}

#[test]
fn nan_task_and_wrong_task_length_at_prediction() {
    let lib = Library::train(&LibraryParams::new(2), &[dataset(&[0.0, 0.5, 1.0], 1.0)]).unwrap();
    let opts = PredictOptions::new(FusionRule::Bcm);
    assert!(matches!(
        lib.predict(&[f64::NAN], &opts),
        Err(FrameworkError::NonFinite { .. })
    ));
    assert!(matches!(
        lib.predict(&[0.1, 0.2], &opts),
        Err(FrameworkError::TaskLength { .. })
    ));
    assert!(matches!(
        lib.predict(&[], &opts),
        Err(FrameworkError::TaskLength { .. })
    ));
}

#[test]
fn mismatched_dimensions_are_typed() {
    // Demonstrations of different dimension in one library.
    let a = dataset(&[0.0, 0.5], 1.0);
    let b = Dataset::new(vec![
        Demonstration::new(
            DMatrix::from_fn(20, 4, |i, j| (i + j) as f64 / 20.0),
            vec![0.1],
        ),
        Demonstration::new(
            DMatrix::from_fn(20, 4, |i, j| (i * j) as f64 / 20.0),
            vec![0.2],
        ),
    ]);
    assert!(matches!(
        Library::train(&LibraryParams::new(2), &[a.clone(), b]),
        Err(FrameworkError::DimMismatch { .. })
    ));
    // Task vectors of different lengths.
    let mut c = dataset(&[0.0, 0.5], 1.0);
    c.demos[1].task.push(1.0);
    assert!(matches!(
        Library::train(&LibraryParams::new(2), &[c]),
        Err(FrameworkError::DimMismatch { .. } | FrameworkError::TaskLength { .. })
    ));
    // Fewer than two demonstrations, empty library.
    let one = Dataset::new(vec![Demonstration::new(curve(20, 0.0, 1.0), vec![0.0])]);
    assert!(matches!(
        Library::train(&LibraryParams::new(2), &[one]),
        Err(FrameworkError::TooFewDemos { .. })
    ));
    assert!(matches!(
        Library::train(&LibraryParams::new(2), &[]),
        Err(FrameworkError::EmptyLibrary)
    ));
    // GP: rows of x and y differ; query of the wrong length.
    let x = DMatrix::from_row_slice(3, 1, &[0.0, 0.5, 1.0]);
    let y = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    assert!(matches!(
        GpParams::new(Kernel::SquaredExponential).fit(&x, &y),
        Err(GpError::RowMismatch { .. })
    ));
    let gp = GpParams::new(Kernel::SquaredExponential)
        .fit(&x, &DMatrix::from_row_slice(3, 1, &[0.0, 1.0, 0.5]))
        .unwrap();
    assert!(matches!(
        gp.predict(&[0.1, 0.2]),
        Err(GpError::DimensionMismatch { .. })
    ));
    // BCM: buffers that do not match the shape; no experts.
    let bcm = Bcm::new(BcmParams::default()).unwrap();
    let prior = [1.0, 1.0];
    assert!(matches!(
        bcm.fuse(&[0.0; 3], &[1.0; 3], &Prior::zero_mean(&prior), None),
        Err(BcmError::ShapeMismatch { .. })
    ));
    assert!(matches!(
        bcm.fuse(&[], &[], &Prior::zero_mean(&prior), None),
        Err(BcmError::NoExperts)
    ));
    // GMR on a dimension the mixture does not have.
    let gmm = GmmParams::new(2)
        .fit(&curve(20, 0.5, 1.0))
        .unwrap()
        .into_gmm();
    assert!(gmm.gmr(&[5]).is_err());
    // TP-GMM: a demonstration without all its frames.
    let demos = vec![
        TpDemonstration::new(
            curve(20, 0.5, 1.0),
            vec![Frame::identity(3), Frame::identity(3)],
        ),
        TpDemonstration::new(curve(20, 0.5, 1.0), vec![Frame::identity(3)]),
    ];
    assert!(matches!(
        tp_params().fit(&demos),
        Err(TpGmmError::FrameCountMismatch { .. })
    ));
}

// ------------------------------------------------------------------------------------------
// unreachable and non-finite poses

#[test]
fn unreachable_and_non_finite_poses_are_typed() {
    let yumi = Yumi::new().expect("bundled YuMi model");
    let params = IkParams::default();
    let far = IkTarget::Position(Vector3::new(3.0, -2.0, 1.5));
    match yumi.ik_cold(Arm::Right, &far, &params) {
        Err(YumiError::IkNotConverged { position_err, .. }) => {
            assert!(position_err.is_finite() && position_err > 1.0)
        }
        other => panic!("a target 3 m away must not converge: {other:?}"),
    }
    let nan = IkTarget::Pose(Isometry3::translation(f64::NAN, 0.0, 0.3));
    assert!(matches!(
        yumi.ik_cold(Arm::Left, &nan, &params),
        Err(YumiError::NonFinite { .. })
    ));
}

fn tp_params() -> TpGmmParams {
    {
        let mut p = TpGmmParams::default();
        p.n_components = 2;
        p
    }
}
