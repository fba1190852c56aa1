use super::*;
use nalgebra::{dmatrix, dvector};

/// Three well-separated 2-D components (centres ≥ 8 standard deviations apart).
fn truth() -> Gmm {
    let comps = vec![
        Gaussian::new(dvector![0.0, 0.0], dmatrix![1.0, 0.3; 0.3, 0.5]).unwrap(),
        Gaussian::new(dvector![10.0, 0.0], dmatrix![0.6, -0.2; -0.2, 0.8]).unwrap(),
        Gaussian::new(dvector![5.0, 9.0], dmatrix![0.4, 0.0; 0.0, 1.2]).unwrap(),
    ];
    Gmm::new(vec![0.2, 0.5, 0.3], comps).unwrap()
}

fn sample(g: &Gmm, n: usize, seed: u64) -> DMatrix<f64> {
    g.sample(&mut ChaCha8Rng::seed_from_u64(seed), n)
}

#[test]
fn em_recovers_a_well_separated_mixture() {
    let truth = truth();
    let data = sample(&truth, 6000, 11);
    let fit = GmmParams::new(3).seed(5).fit(&data).unwrap();
    let mut g = fit.gmm().clone();
    // Match components to the truth by their first mean coordinate and then the second.
    let order = [0usize, 2, 1];
    g.sort_components_by(0).unwrap();
    // Tolerances: with N_k ≥ 1200 samples the standard error of a mean is ≤ √(1.2/1200) ≈ 0.032,
    // of a covariance entry ≤ ~0.05, of a weight ≤ √(0.25/6000) ≈ 0.0065; we allow ≈ 4 s.e.
    for (k, &t) in order.iter().enumerate() {
        let (a, b) = (g.component(k), truth.component(t));
        assert!(
            (a.mean() - b.mean()).amax() < 0.13,
            "mean {k}: {} vs {}",
            a.mean(),
            b.mean()
        );
        assert!(
            (a.cov() - b.cov()).amax() < 0.2,
            "cov {k}: {} vs {}",
            a.cov(),
            b.cov()
        );
        assert!(
            (g.weights()[k] - truth.weights()[t]).abs() < 0.03,
            "weight {k}"
        );
    }
    let r = fit.report();
    assert!(r.converged && r.n_iter < 100, "{r:?}");
    assert_eq!(r.log_likelihood_trace.len(), r.n_iter + 1);
    assert!(r.jitter.is_empty() && r.reseeded.is_empty());
    assert_eq!(r.reg_covar, 1e-6);
    // The fitted model explains the data at least as well as the truth (it is the MLE).
    assert!(r.final_log_likelihood >= truth.mean_log_likelihood(&data).unwrap() - 1e-3);
    assert!((r.final_log_likelihood - fit.gmm().mean_log_likelihood(&data).unwrap()).abs() < 1e-12);
}

#[test]
fn tol_zero_runs_exactly_max_iter_and_trace_is_monotone() {
    let data = sample(&truth(), 1000, 2);
    let fit = GmmParams::new(3).tol(0.0).max_iter(25).fit(&data).unwrap();
    let r = fit.report();
    assert_eq!(
        (r.n_iter, r.converged, r.log_likelihood_trace.len()),
        (25, false, 26)
    );
    for w in r.log_likelihood_trace.windows(2) {
        assert!(w[1] >= w[0] - 1e-9, "{:?}", r.log_likelihood_trace);
    }
}

#[test]
fn time_bins_and_given_inits() {
    // A trajectory: x = sin(2πt) with small noise, t uniform.
    let n = 600;
    let data = DMatrix::from_fn(n, 2, |i, j| {
        let t = i as f64 / n as f64;
        if j == 0 {
            t
        } else {
            (std::f64::consts::TAU * t).sin() + 0.01 * ((i * 7919) % 13) as f64
        }
    });
    let fit = GmmParams::new(4)
        .init(Init::TimeBins { dim: 0 })
        .fit(&data)
        .unwrap();
    let g = fit.gmm();
    let t_means: Vec<f64> = g.components().iter().map(|c| c.mean()[0]).collect();
    assert!(
        t_means.windows(2).all(|w| w[0] < w[1]),
        "time bins give ordered components: {t_means:?}"
    );
    // Starting from the fitted model, EM stops after two iterations.
    let again = GmmParams::new(4)
        .init(Init::Given(g.clone()))
        .fit(&data)
        .unwrap();
    assert!(again.report().converged && again.report().n_iter == 2);
    assert!((again.report().final_log_likelihood - fit.report().final_log_likelihood).abs() < 1e-3);
}

#[test]
fn n_init_keeps_the_best_restart() {
    let data = sample(&truth(), 900, 4);
    let fit = GmmParams::new(3).n_init(3).seed(1).fit(&data).unwrap();
    let r = fit.report();
    assert_eq!((r.n_init, r.init_log_likelihoods.len()), (3, 3));
    let best = r
        .init_log_likelihoods
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(r.final_log_likelihood, best);
    assert_eq!(r.init_log_likelihoods[r.best_init], best);
}

#[test]
fn a_component_without_data_is_reseeded_and_reported() {
    let t = truth();
    let data = sample(&t, 900, 8);
    let mut comps = t.components().to_vec();
    comps[2] = Gaussian::new(dvector![1e3, 1e3], dmatrix![1.0, 0.0; 0.0, 1.0]).unwrap();
    let init = Gmm::new(t.weights().to_vec(), comps).unwrap();
    let fit = GmmParams::new(3)
        .init(Init::Given(init))
        .fit(&data)
        .unwrap();
    let r = fit.report();
    assert_eq!(r.reseeded.len(), 1, "{r:?}");
    assert_eq!((r.reseeded[0].iteration, r.reseeded[0].component), (1, 2));
    assert!(r.reseeded[0].mass < MIN_COMPONENT_MASS);
    // The re-seeded component ends up on a cluster.
    assert!(fit.gmm().component(2).mean().amax() < 20.0);
}

#[test]
fn jitter_is_added_and_recorded_for_a_constant_column_without_reg_covar() {
    let data = DMatrix::from_fn(50, 2, |i, j| if j == 0 { i as f64 } else { 3.0 });
    let fit = GmmParams::new(1).reg_covar(0.0).fit(&data).unwrap();
    let r = fit.report();
    assert!(!r.jitter.is_empty());
    assert_eq!(r.jitter[0].component, 0);
    let cov = fit.gmm().component(0).cov();
    let l = fit.gmm().component(0).cholesky_l();
    assert!(
        (&l * l.transpose() - cov).amax() < 1e-9,
        "Σ stays consistent with its factor"
    );
}

#[test]
fn bad_inputs_give_typed_errors() {
    let data = sample(&truth(), 100, 1);
    let e = GmmParams::new(3)
        .fit(&DMatrix::from_element(2, 2, 1.0))
        .unwrap_err();
    assert!(matches!(
        e,
        GmmError::TooFewSamples {
            n_samples: 2,
            n_components: 3
        }
    ));
    let mut nan = data.clone();
    nan[(7, 1)] = f64::NAN;
    assert!(matches!(
        GmmParams::new(2).fit(&nan),
        Err(GmmError::NonFinite {
            what: "data",
            row: 7,
            col: 1,
            ..
        })
    ));
    assert!(matches!(
        GmmParams::new(0).fit(&data),
        Err(GmmError::BadParam {
            name: "n_components",
            ..
        })
    ));
    assert!(matches!(
        GmmParams::new(2).tol(-1.0).fit(&data),
        Err(GmmError::BadParam { name: "tol", .. })
    ));
    assert!(matches!(
        GmmParams::new(2).reg_covar(f64::NAN).fit(&data),
        Err(GmmError::BadParam {
            name: "reg_covar",
            ..
        })
    ));
    assert!(matches!(
        GmmParams::new(2).max_iter(0).fit(&data),
        Err(GmmError::BadParam {
            name: "max_iter",
            ..
        })
    ));
    assert!(matches!(
        GmmParams::new(2).n_init(0).fit(&data),
        Err(GmmError::BadParam { name: "n_init", .. })
    ));
    assert!(matches!(
        GmmParams::new(2).init(Init::TimeBins { dim: 5 }).fit(&data),
        Err(GmmError::BadDims { .. })
    ));
    assert!(matches!(
        GmmParams::new(2).init(Init::Given(truth())).fit(&data),
        Err(GmmError::DimMismatch {
            expected: 2,
            got: 3,
            ..
        })
    ));
    let flat = DMatrix::from_fn(20, 2, |i, j| if j == 0 { 1.0 } else { i as f64 });
    assert!(matches!(
        GmmParams::new(2).init(Init::TimeBins { dim: 0 }).fit(&flat),
        Err(GmmError::ConstantDimension { dim: 0, value: 1.0 })
    ));
    // Zero-variance data stays singular when no regularisation is allowed.
    let zero = DMatrix::from_element(30, 3, 2.5);
    assert!(matches!(
        GmmParams::new(2).reg_covar(0.0).fit(&zero),
        Err(GmmError::SingularCovariance { .. })
    ));
    // …and is fine with scikit-learn's default reg_covar.
    let ok = GmmParams::new(2).fit(&zero).unwrap();
    assert!((ok.gmm().component(0).cov()[(0, 0)] - 1e-6).abs() < 1e-12);
    assert!(matches!(
        GmmParams::new(2).fit(&DMatrix::zeros(0, 3)),
        Err(GmmError::EmptyData { .. })
    ));
    assert!(matches!(
        GmmParams::new(2).fit_row_major(&[1.0; 7], 2),
        Err(GmmError::DimMismatch { .. })
    ));
}

#[test]
fn row_major_entry_point_gives_the_same_model() {
    let data = sample(&truth(), 700, 6);
    let a = GmmParams::new(3).fit(&data).unwrap();
    let rows: Vec<f64> = (0..700)
        .flat_map(|i| data.row(i).iter().copied().collect::<Vec<_>>())
        .collect();
    let b = GmmParams::new(3).fit_row_major(&rows, 2).unwrap();
    assert_eq!(a, b);
}

#[test]
fn one_and_two_threads_give_bit_identical_models() {
    let data = sample(&truth(), 5000, 9);
    let params = GmmParams::new(3)
        .parallel_threshold(0)
        .tol(0.0)
        .max_iter(20);
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| params.fit(&data).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a, b);
    // The serial path (threshold above N) is the same computation.
    assert_eq!(
        GmmParams {
            parallel_threshold: usize::MAX,
            ..params.clone()
        }
        .fit(&data)
        .unwrap(),
        a
    );
}

#[test]
fn fitted_model_round_trips_through_bincode() {
    let fit = GmmParams::new(3).fit(&sample(&truth(), 300, 3)).unwrap();
    let back = crate::bincode_round_trip(&fit).unwrap();
    assert_eq!(back.report(), fit.report());
    assert_eq!(back.gmm().weights(), fit.gmm().weights());
    let params = GmmParams::new(2).init(Init::Given(fit.gmm().clone()));
    let p2 = crate::bincode_round_trip(&params).unwrap();
    assert_eq!(p2.init, params.init);
}

/// Deterministic quasi-random trajectory data (no RNG, so another implementation can rebuild
/// it exactly): `t = frac(i φ₁)`, `[t, sin 6t + 0.2 (u − ½), cos 4t + 0.2 (v − ½)]`.
fn quasi_random_trajectory(n: usize) -> DMatrix<f64> {
    let frac = |x: f64| x - x.floor();
    DMatrix::from_fn(n, 3, |i, j| {
        let t = frac(i as f64 * 0.618_033_988_749_894_9);
        match j {
            0 => t,
            1 => (6.0 * t).sin() + 0.2 * (frac(i as f64 * 0.754_877_666_246_692_7) - 0.5),
            _ => (4.0 * t).cos() + 0.2 * (frac(i as f64 * 0.569_840_290_998_053_2) - 0.5),
        }
    })
}

#[test]
fn em_matches_scikit_learn_from_the_same_start() {
    // Reference: scikit-learn 1.9.1 (numpy 2.4.6), GaussianMixture(3, covariance_type="full",
    // tol=0, max_iter=50, reg_covar=1e-6, weights_init=1/3, means_init=the means below,
    // precisions_init=inv(diag(0.01, 0.05, 0.05))) fitted on quasi_random_trajectory(2000),
    // run once outside the repository on 2026-12-13; values copied from its output.
    const SCORE: f64 = 2.083_442_641_903_855_6;
    const WEIGHTS: [f64; 3] = [
        0.300_735_572_498_479_76,
        0.418_619_969_732_378_4,
        0.280_644_457_769_141_8,
    ];
    const MEAN0: [f64; 3] = [
        0.150_476_450_325_702_12,
        0.681_995_290_123_859,
        0.776_034_159_311_857,
    ];
    const COV0: [f64; 9] = [
        0.007_603_567_541_676_302,
        0.025_792_537_484_497_76,
        -0.016_532_293_195_668_915,
        0.025_792_537_484_497_76,
        0.099_637_781_842_103_6,
        -0.052_267_640_073_333_06,
        -0.016_532_293_195_668_915,
        -0.052_267_640_073_333_06,
        0.041_083_881_395_990_76,
    ];
    let data = quasi_random_trajectory(2000);
    let comps = (0..3)
        .map(|c| {
            let t = (c as f64 + 0.5) / 3.0;
            Gaussian::new(
                dvector![t, (6.0 * t).sin(), (4.0 * t).cos()],
                DMatrix::from_diagonal(&dvector![0.01, 0.05, 0.05]),
            )
            .unwrap()
        })
        .collect();
    let init = Gmm::new(vec![1.0 / 3.0; 3], comps).unwrap();
    let fit = GmmParams::new(3)
        .init(Init::Given(init))
        .tol(0.0)
        .max_iter(50)
        .fit(&data)
        .unwrap();
    let g = fit.gmm();
    assert!((fit.report().final_log_likelihood - SCORE).abs() < 1e-9);
    for k in 0..3 {
        assert!((g.weights()[k] - WEIGHTS[k]).abs() < 1e-8, "weight {k}");
    }
    for a in 0..3 {
        assert!((g.component(0).mean()[a] - MEAN0[a]).abs() < 1e-8);
        for b in 0..3 {
            assert!((g.component(0).cov()[(a, b)] - COV0[a * 3 + b]).abs() < 1e-8);
        }
    }
}

#[test]
fn high_dimensional_data_uses_the_heap_scratch() {
    // D = 10 > MAX_STACK_D: two clusters 10 apart along every axis.
    let data = DMatrix::from_fn(400, 10, |i, j| {
        let centre = if i % 2 == 0 { 0.0 } else { 10.0 };
        centre + (((i * 31 + j * 17) % 23) as f64 / 23.0 - 0.5)
    });
    let fit = GmmParams::new(2)
        .init(Init::TimeBins { dim: 0 })
        .fit(&data)
        .unwrap();
    let g = fit.gmm();
    assert!((g.weights()[0] - 0.5).abs() < 1e-12);
    assert!(g.component(0).mean().iter().all(|m| m.abs() < 0.1));
    assert!(g.component(1).mean().iter().all(|m| (m - 10.0).abs() < 0.1));
    let ll = g.mean_log_likelihood(&data).unwrap();
    assert!((ll - fit.report().final_log_likelihood).abs() < 1e-12);
}

#[test]
fn the_fits_own_likelihood_equals_a_second_pass_to_the_bit() {
    let truth = truth();
    let mut some = 0;
    for (seed, n, k, n_init) in [
        (1, 5000, 3, 1),
        (2, 6000, 4, 1),
        (3, 4097, 5, 2),
        (4, 300, 3, 3),
        (5, 9000, 2, 1),
        (6, 777, 6, 1),
    ] {
        let data = sample(&truth, n, seed);
        for threshold in [0, usize::MAX] {
            let fit = GmmParams::new(k)
                .seed(seed)
                .n_init(n_init)
                .parallel_threshold(threshold)
                .fit(&data)
                .unwrap();
            let again = fit.gmm().mean_log_likelihood(&data).unwrap();
            if let Some(ll) = fit.mean_log_likelihood_on_fitted() {
                assert_eq!(ll.to_bits(), again.to_bits(), "seed {seed} k {k}");
                some += 1;
            }
        }
    }
    assert!(some > 0, "never reusable");
}

/// Lloyd from the same k-means++ centres, written row by row: the reference for
/// [`kmeans_labels`]' vectorised kernels (the same additions in the same order).
fn kmeans_reference(rows: &[f64], d: usize, k: usize, iters: usize, seed: u64) -> Vec<usize> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = rows.len() / d;
    let dist = |x: &[f64], m: &[f64]| -> f64 {
        let mut v = (x[0] - m[0]) * (x[0] - m[0]);
        for a in 1..d {
            v += (x[a] - m[a]) * (x[a] - m[a]);
        }
        v
    };
    let mut centres = kmeans_pp_centres(rows, d, k, &mut rng);
    let mut labels = vec![usize::MAX; n];
    for it in 0..=iters {
        let mut changed = false;
        // Per chunk of the kernel's size, as the kernel sums: chunk sums, then in chunk order.
        let mut sums = vec![0.0; k * d];
        let mut counts = vec![0usize; k];
        for (ci, chunk) in rows.chunks(kernel::CHUNK_ROWS * d).enumerate() {
            let mut s = vec![0.0; k * d];
            for (j, x) in chunk.chunks_exact(d).enumerate() {
                let mut best = (0, f64::INFINITY);
                for (c, m) in centres.chunks_exact(d).enumerate() {
                    let v = dist(x, m);
                    if v < best.1 {
                        best = (c, v);
                    }
                }
                let i = ci * kernel::CHUNK_ROWS + j;
                changed |= labels[i] != best.0;
                labels[i] = best.0;
                counts[best.0] += 1;
                for a in 0..d {
                    s[best.0 * d + a] += x[a];
                }
            }
            sums.iter_mut().zip(&s).for_each(|(a, b)| *a += b);
        }
        if !changed || it == iters {
            break;
        }
        lloyd_centres(&mut centres, &sums, &counts, d);
    }
    labels
}

#[test]
fn kmeans_labels_equal_a_row_by_row_lloyd() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for d in [1, 2, 3, 4, 5] {
        for (k, n) in [(1, 40), (3, 700), (7, kernel::CHUNK_ROWS * 2 + 13)] {
            // Uniform in a box: no cluster structure, so Lloyd is still moving after 10
            // passes and a 0.1 % error in Lloyd's sums changes labels (seen); the next test
            // pins the sums to the bit.
            let rows: Vec<f64> = (0..n * d).map(|_| rng.random::<f64>()).collect();
            for parallel in [false, true] {
                let mut r = ChaCha8Rng::seed_from_u64(9);
                let got = kmeans_labels(&rows, d, k, 10, &mut r, parallel);
                let want = kmeans_reference(&rows, d, k, 10, 9);
                assert_eq!(got, want, "d={d} k={k} n={n} parallel={parallel}");
            }
        }
    }
}

#[test]
fn lloyd_sums_for_fixed_d_equal_the_general_loop_to_the_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let k = 5;
    for d in 1..=4 {
        let n = 301;
        let chunk: Vec<f64> = (0..n * d)
            .map(|_| rng.random::<f64>() * 1e3 - 5e2)
            .collect();
        let labels: Vec<usize> = (0..n).map(|_| rng.random_range(0..k)).collect();
        let (mut sums, mut counts) = (vec![0.0; k * d], vec![0usize; k]);
        lloyd_sums(&chunk, &labels, &mut sums, &mut counts, d);
        let (mut want, mut want_counts) = (vec![0.0; k * d], vec![0usize; k]);
        lloyd_sums_any(&chunk, &labels, &mut want, &mut want_counts, d);
        assert_eq!(counts, want_counts, "d={d}");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&sums), bits(&want), "d={d}");
    }
}
