//! The explicit linear basis `h(x) = [1, x]`, `b ~ N(0, B)` (Rasmussen & Williams §2.7, `b̄ = 0`):
//! gradients, a dense explicit-basis reference, extrapolation, shared fits, serde compatibility.

use chacha20::ChaCha8Rng;
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};

use super::{KERNELS, assert_close, hyp, reference_kernel, row, toy};
use crate::{
    Basis, Gp, GpError, GpParams, Hyperparameter, Hyperparameters, Kernel, OutputScaling, Tuning,
    log_marginal_likelihood_and_gradient,
};

/// `hyp(d)` with a basis term of the given variances.
fn with_basis(d: usize, bias: f64, slope: f64) -> Hyperparameters {
    Hyperparameters {
        bias_variance: bias,
        slope_variance: slope,
        ..hyp(d)
    }
}

fn linear(bias: Tuning, slope: Tuning) -> Basis {
    Basis::Linear { bias, slope }
}

/// Largest relative error (vs max(|g|, 1)) of the analytic log-space gradient against central
/// differences (step 1e-5) over all finite packed coordinates; zero-variance coordinates must
/// have an exactly zero gradient.
fn max_rel_error(h: &Hyperparameters, n: usize, d: usize, p: usize) -> f64 {
    let (x, y) = toy(n, d, p);
    let mut worst: f64 = 0.0;
    for kernel in KERNELS {
        let (_, g) = log_marginal_likelihood_and_gradient(kernel, h, &x, &y).unwrap();
        let v = h.to_log();
        assert_eq!(g.len(), d + 4);
        assert_eq!(v.len(), d + 4);
        for i in 0..v.len() {
            if !v[i].is_finite() {
                assert_eq!(g[i], 0.0, "{kernel:?}: zero variance {i} has a gradient");
                continue;
            }
            let step = 1e-5;
            let at = |delta: f64| {
                let mut w = v.clone();
                w[i] += delta;
                let hw = Hyperparameters::from_log_with_basis(&w);
                log_marginal_likelihood_and_gradient(kernel, &hw, &x, &y)
                    .unwrap()
                    .0
            };
            let fd = (at(step) - at(-step)) / (2.0 * step);
            let err = (g[i] - fd).abs() / g[i].abs().max(1.0);
            assert!(
                err < 1e-6,
                "{kernel:?} {}: analytic {} vs fd {fd} (rel {err:e})",
                h.name_of(i),
                g[i]
            );
            worst = worst.max(err);
        }
    }
    worst
}

#[test]
fn basis_gradient_matches_central_differences() {
    // n = 9 runs the hand-written path, n = 50 faer's (SMALL_N = 12).
    for (n, d, p) in [(9, 3, 2), (50, 2, 3)] {
        // The basis together with the stationary kernel, each part alone, and the basis
        // dominating a nearly vanished stationary part.
        for h in [
            with_basis(d, 0.7, 0.3),
            with_basis(d, 0.7, 0.0),
            with_basis(d, 0.0, 0.3),
            Hyperparameters {
                signal_variance: 1e-4,
                ..with_basis(d, 2.0, 1.5)
            },
        ] {
            assert!(max_rel_error(&h, n, d, p) < 1e-6);
        }
    }
}

/// Mean (m × p), latent covariance (m × m) and LML by R&W eqs. (2.41)-(2.42) with finite B and
/// `b̄ = 0`, written densely: the stationary kernel and the basis are kept apart, and
/// the LML is that of `y ~ N(0, K_y + Hᵀ B H)`.
fn explicit_basis_reference(
    kernel: Kernel,
    h: &Hyperparameters,
    x: &DMatrix<f64>,
    y: &DMatrix<f64>,
    q: &DMatrix<f64>,
) -> (DMatrix<f64>, DMatrix<f64>, f64) {
    let (n, d, m) = (x.nrows(), x.ncols(), q.nrows());
    let k = |a: &DMatrix<f64>, i: usize, b: &DMatrix<f64>, j: usize| {
        reference_kernel(kernel, h, &row(a, i), &row(b, j))
    };
    let mut ky = DMatrix::from_fn(n, n, |i, j| k(x, i, x, j));
    for i in 0..n {
        ky[(i, i)] += h.noise_variance;
    }
    let k_star = DMatrix::from_fn(n, m, |i, j| k(x, i, q, j));
    let k_ss = DMatrix::from_fn(m, m, |i, j| k(q, i, q, j));
    // h(x) = [1, x_1..x_d] as columns.
    let basis = |a: &DMatrix<f64>| {
        DMatrix::from_fn(
            d + 1,
            a.nrows(),
            |r, i| if r == 0 { 1.0 } else { a[(i, r - 1)] },
        )
    };
    let (hx, hq) = (basis(x), basis(q));
    let b_diag: Vec<f64> = (0..=d)
        .map(|r| {
            if r == 0 {
                h.bias_variance
            } else {
                h.slope_variance
            }
        })
        .collect();
    let b = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(b_diag.clone()));
    let b_inv = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        d + 1,
        b_diag.iter().map(|v| 1.0 / v),
    ));
    let ky_chol = ky.clone().cholesky().unwrap();
    let ky_inv_y = ky_chol.solve(y);
    let ky_inv_ks = ky_chol.solve(&k_star);
    let ky_inv_ht = ky_chol.solve(&hx.transpose());
    let a = &b_inv + &hx * &ky_inv_ht;
    let a_chol = a.cholesky().unwrap();
    let beta = a_chol.solve(&(&hx * &ky_inv_y));
    let r = &hq - &hx * &ky_inv_ks;
    let mean = k_star.transpose() * &ky_inv_y + r.transpose() * &beta;
    let cov = &k_ss - k_star.transpose() * &ky_inv_ks + r.transpose() * a_chol.solve(&r);
    // LML of y ~ N(0, K_y + Hᵀ B H), summed over columns.
    let total = &ky + hx.transpose() * &b * &hx;
    let chol = total.cholesky().unwrap();
    let half_log_det: f64 = (0..n).map(|i| chol.l()[(i, i)].ln()).sum();
    let ln2pi = (2.0 * std::f64::consts::PI).ln();
    let alpha = chol.solve(y);
    let lml = (0..y.ncols())
        .map(|c| -0.5 * y.column(c).dot(&alpha.column(c)) - half_log_det - 0.5 * n as f64 * ln2pi)
        .sum();
    (mean, cov, lml)
}

#[test]
fn predictions_equal_the_explicit_basis_formulas() {
    for (n, d, p) in [(9, 2, 2), (40, 3, 2)] {
        let (x, y) = toy(n, d, p);
        // Queries inside the data, outside it, and far away (where only the basis remains).
        let mut q = DMatrix::from_fn(6, d, |i, k| ((i * 5 + k) as f64 * 0.41).sin() * 1.2);
        q.row_mut(4).fill(4.0);
        q.row_mut(5).fill(-300.0);
        let scaling = OutputScaling::Given {
            mean: (0..p).map(|c| 0.2 * c as f64 - 0.1).collect(),
            scale: (0..p).map(|c| 0.5 + c as f64).collect(),
        };
        let resolved = scaling.resolve(&y).unwrap();
        let ys = resolved.apply(&y);
        for kernel in KERNELS {
            let h = with_basis(d, 0.7, 0.3);
            let (mean, cov, lml) = explicit_basis_reference(kernel, &h, &x, &ys, &q);
            let gp = Gp::with_hyperparameters(kernel, h.clone(), &x, &y, &scaling).unwrap();
            let tol = 1e-10;
            assert_close(gp.log_marginal_likelihood(), lml, tol, "lml");
            let (lml_fn, _) = log_marginal_likelihood_and_gradient(kernel, &h, &x, &ys).unwrap();
            assert_close(lml_fn, lml, tol, "lml (function)");
            let original = |i: usize, c: usize| resolved.mean[c] + resolved.scale[c] * mean[(i, c)];
            let batch = gp.predict_batch(&q).unwrap();
            let (mut bmean, mut bvar) = (vec![0.0; 6 * p], vec![0.0; 6]);
            assert_eq!(gp.predict_batch_into(&q, &mut bmean, &mut bvar).unwrap(), 0);
            let joint = gp.predict_covariance(&q).unwrap();
            assert_eq!(joint.n_clipped, 0);
            for i in 0..6 {
                let one = gp.predict(&row(&q, i)).unwrap();
                let what = format!("{kernel:?} n={n} query {i}");
                assert_close(one.latent_variance, cov[(i, i)], tol, &what);
                assert_close(batch[i].latent_variance, cov[(i, i)], tol, &what);
                assert_close(bvar[i], cov[(i, i)], tol, &what);
                let means = gp.predict_mean(&row(&q, i)).unwrap();
                for c in 0..p {
                    let want = original(i, c);
                    assert_close(one.mean[c], want, tol, &what);
                    assert_close(means[c], want, tol, &what);
                    assert_close(batch[i].mean[c], want, tol, &what);
                    assert_close(bmean[i * p + c], want, tol, &what);
                    assert_close(joint.mean[(i, c)], want, tol, &what);
                    let s2 = resolved.scale[c].powi(2);
                    assert_close(one.variance[c], cov[(i, i)] * s2, tol, &what);
                }
                for j in 0..6 {
                    assert_close(joint.latent[(i, j)], cov[(i, j)], tol, &what);
                }
            }
        }
    }
}

#[test]
fn prior_variance_at_includes_the_basis() {
    let (x, y) = toy(7, 2, 1);
    let h = with_basis(2, 0.7, 0.3);
    let gp = Gp::with_hyperparameters(Kernel::Matern32, h.clone(), &x, &y, &OutputScaling::None)
        .unwrap();
    let q = [1.5, -2.0];
    let want = h.signal_variance + 0.7 + 0.3 * (1.5f64 * 1.5 + 4.0);
    assert_close(gp.prior_variance_at(&q).unwrap(), want, 1e-15, "prior at q");
    assert_eq!(gp.prior_variance(), h.signal_variance);
    // The latent variance never exceeds the prior at the query.
    for t in [0.0, 0.5, 3.0, 30.0, 3e3] {
        let q = [t, -0.5 * t];
        let pred = gp.predict(&q).unwrap();
        assert!(pred.latent_variance <= gp.prior_variance_at(&q).unwrap());
    }
    // Without a basis, the prior at any query is σ_f², and far away the latent variance is it.
    let plain =
        Gp::with_hyperparameters(Kernel::Matern32, hyp(2), &x, &y, &OutputScaling::None).unwrap();
    let far = [1e3, -1e3];
    assert_eq!(
        plain.prior_variance_at(&far).unwrap(),
        plain.prior_variance()
    );
    assert_close(
        plain.predict(&far).unwrap().latent_variance,
        plain.prior_variance_at(&far).unwrap(),
        1e-12,
        "far latent without a basis",
    );
    assert!(matches!(
        gp.prior_variance_at(&[1.0]),
        Err(GpError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        gp.prior_variance_at(&[1.0, f64::NAN]),
        Err(GpError::NonFinite { col: 1, .. })
    ));
}

#[test]
fn far_from_the_data_only_the_basis_posterior_remains() {
    // Bias only: far away the stationary part is the prior σ_f² again, while the constant's
    // posterior variance is (1/σ_b² + 1ᵀ K_y⁻¹ 1)⁻¹ < σ_b²: the data have informed the constant.
    let (x, y) = toy(8, 2, 1);
    for kernel in KERNELS {
        let h = with_basis(2, 0.9, 0.0);
        let gp = Gp::with_hyperparameters(kernel, h.clone(), &x, &y, &OutputScaling::None).unwrap();
        let n = 8;
        let mut ky = DMatrix::from_fn(n, n, |i, j| {
            reference_kernel(kernel, &h, &row(&x, i), &row(&x, j))
        });
        for i in 0..n {
            ky[(i, i)] += h.noise_variance;
        }
        let ones = nalgebra::DVector::from_element(n, 1.0);
        let info = ones.dot(&ky.cholesky().unwrap().solve(&ones));
        let posterior = 1.0 / (1.0 / h.bias_variance + info);
        let far = [1e4, 1e4];
        let pred = gp.predict(&far).unwrap();
        assert_close(
            pred.latent_variance,
            h.signal_variance + posterior,
            1e-12,
            "far latent",
        );
        assert!(pred.latent_variance < gp.prior_variance_at(&far).unwrap() - 0.1);
    }
}

/// Ten noisy samples of `y = 0.5 + 2 x` on [0, 1].
fn noisy_line() -> (DMatrix<f64>, DMatrix<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let x = DMatrix::from_fn(10, 1, |i, _| i as f64 / 9.0);
    let y = DMatrix::from_fn(10, 1, |i, _| {
        0.5 + 2.0 * x[(i, 0)] + 0.02 * rng.random_range(-1.0..1.0)
    });
    (x, y)
}

#[test]
fn a_line_is_extrapolated_with_the_basis_and_forgotten_without() {
    let (x, y) = noisy_line();
    let line = |t: f64| 0.5 + 2.0 * t;
    for kernel in KERNELS {
        // Length scales up to 10: the zero-mean GP forgets the data within a few hundred units.
        let base = GpParams::new(kernel)
            .output_scaling(OutputScaling::None)
            .length_scale(Tuning::Optimised {
                lower: 1e-2,
                upper: 10.0,
            });
        let with = base
            .clone()
            .basis(linear(Tuning::default(), Tuning::default()))
            .fit(&x, &y)
            .unwrap();
        let without = base.fit(&x, &y).unwrap();
        let h = with.hyperparameters();
        assert!(h.bias_variance > 0.0 && h.slope_variance > 0.0);
        assert!(with.log_marginal_likelihood() > without.log_marginal_likelihood());
        for t in [1.5, 3.0, 10.0] {
            let m = with.predict(&[t]).unwrap().mean[0];
            assert!(
                (m - line(t)).abs() < 0.02 * line(t),
                "{kernel:?} with basis at {t}: {m} vs {}",
                line(t)
            );
        }
        // Without the basis the zero-mean GP returns to 0 far from the data.
        let far = without.predict(&[1e3]).unwrap().mean[0];
        assert!(far.abs() < 1e-6, "{kernel:?} without basis at 1e3: {far}");
        let far = with.predict(&[1e3]).unwrap().mean[0];
        assert!((far - line(1e3)).abs() < 0.02 * line(1e3), "{far}");
    }
}

#[test]
fn shared_fit_with_the_basis_is_deterministic_and_stationary() {
    let sets: Vec<_> = (0..4)
        .map(|k| {
            let (x, y) = toy(4 + k, 3, 2);
            (x, y.map(|v| v + 0.3 * k as f64))
        })
        .collect();
    let refs: Vec<_> = sets.iter().map(|(x, y)| (x, y)).collect();
    let ys: Vec<_> = sets.iter().map(|(_, y)| y).collect();
    let scaling = crate::pooled_standardization(&ys);
    let bounds = Tuning::Optimised {
        lower: 1e-3,
        upper: 1e2,
    };
    let params = GpParams::new(Kernel::SquaredExponential)
        .output_scaling(scaling)
        .basis(linear(bounds, bounds))
        .seed(9);
    let a = params.fit_shared(&refs).unwrap();
    let b = params.fit_shared(&refs).unwrap();
    assert_eq!(a, b);
    let other = params.clone().seed(10).fit_shared(&refs).unwrap();
    assert_ne!(
        a[0].report().start_objectives,
        other[0].report().start_objectives
    );
    let h = a[0].hyperparameters();
    assert!(a.iter().all(|gp| gp.hyperparameters() == h));
    assert!(h.has_basis());
    // The summed analytic gradient vanishes at the result, except where a variance sits at a
    // bound with the gradient pointing outwards.
    let mut g = vec![0.0; h.n_packed()];
    for (gp, (x, y)) in a.iter().zip(&refs) {
        let ys = gp.scaling().apply(y);
        let (_, gi) = log_marginal_likelihood_and_gradient(gp.kernel(), h, x, &ys).unwrap();
        g.iter_mut().zip(gi).for_each(|(s, v)| *s += v);
    }
    let v = h.to_log();
    for (i, gi) in g.iter_mut().enumerate() {
        let (lo, hi) = if i < 5 {
            crate::DEFAULT_BOUNDS
        } else {
            (1e-3, 1e2)
        };
        let at_lower = v[i] < lo.ln() + 1e-3;
        let at_upper = v[i] > hi.ln() - 1e-3;
        if (at_lower && *gi < 0.0) || (at_upper && *gi > 0.0) {
            *gi = 0.0;
        }
    }
    let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(norm < 1e-3, "gradient {g:?}");
    let sum: f64 = a.iter().map(Gp::log_marginal_likelihood).sum();
    assert_close(sum, a[0].report().objective, 1e-12, "objective");
}

#[test]
fn fixed_basis_values_are_kept_and_zero_basis_equals_none() {
    let (x, y) = toy(8, 2, 2);
    let params = GpParams::new(Kernel::Matern52)
        .basis(linear(Tuning::Fixed(0.0), Tuning::Fixed(0.25)))
        .seed(3);
    let gp = params.fit(&x, &y).unwrap();
    assert_eq!(gp.hyperparameters().bias_variance, 0.0);
    assert_eq!(gp.hyperparameters().slope_variance, 0.25);
    assert_eq!(
        params.get_basis(),
        linear(Tuning::Fixed(0.0), Tuning::Fixed(0.25))
    );
    // `fixed` reproduces a model with a basis.
    let again = GpParams::fixed(Kernel::Matern52, gp.hyperparameters())
        .fit(&x, &y)
        .unwrap();
    assert_eq!(again.hyperparameters(), gp.hyperparameters());
    assert_eq!(
        again.predict(&[0.3, 0.1]).unwrap().mean,
        gp.predict(&[0.3, 0.1]).unwrap().mean
    );
    // Both variances fixed at zero: the same fit as no basis, bit for bit.
    let zero = GpParams::new(Kernel::Matern52)
        .basis(linear(Tuning::Fixed(0.0), Tuning::Fixed(0.0)))
        .fit(&x, &y)
        .unwrap();
    let none = GpParams::new(Kernel::Matern52).fit(&x, &y).unwrap();
    assert_eq!(zero, none);
}

#[test]
fn bad_basis_values_and_bounds_are_typed_errors() {
    let (x, y) = toy(5, 1, 1);
    for (h, name) in [
        (with_basis(1, -0.1, 0.0), Hyperparameter::BiasVariance),
        (with_basis(1, 0.0, f64::NAN), Hyperparameter::SlopeVariance),
        (
            with_basis(1, f64::INFINITY, 1.0),
            Hyperparameter::BiasVariance,
        ),
    ] {
        let err = log_marginal_likelihood_and_gradient(Kernel::Matern32, &h, &x, &y).unwrap_err();
        assert!(
            matches!(err, GpError::InvalidHyperparameter { hyperparameter, .. } if hyperparameter == name),
            "{err:?}"
        );
        let err = Gp::with_hyperparameters(Kernel::Matern32, h, &x, &y, &OutputScaling::None)
            .unwrap_err();
        assert!(matches!(err, GpError::InvalidHyperparameter { .. }));
    }
    let bad_bounds = Tuning::Optimised {
        lower: 1.0,
        upper: 0.5,
    };
    let err = GpParams::default()
        .basis(linear(Tuning::default(), bad_bounds))
        .fit(&x, &y)
        .unwrap_err();
    assert!(matches!(
        err,
        GpError::InvalidBounds {
            hyperparameter: Hyperparameter::SlopeVariance,
            ..
        }
    ));
    let err = GpParams::default()
        .basis(linear(Tuning::Fixed(-1.0), Tuning::default()))
        .fit(&x, &y)
        .unwrap_err();
    assert!(matches!(
        err,
        GpError::InvalidHyperparameter {
            hyperparameter: Hyperparameter::BiasVariance,
            ..
        }
    ));
}

#[test]
fn hyperparameters_and_params_written_before_the_basis_still_read() {
    let old = r#"{"signal_variance":1.3,"length_scales":[0.6,0.85],"noise_variance":0.04}"#;
    let h: Hyperparameters = serde_json::from_str(old).unwrap();
    assert_eq!(h, Hyperparameters::new(1.3, vec![0.6, 0.85], 0.04));
    assert!(!h.has_basis());
    // A whole model written before: the same JSON without the two fields.
    let (x, y) = toy(6, 2, 2);
    let gp =
        Gp::with_hyperparameters(Kernel::Matern52, hyp(2), &x, &y, &OutputScaling::Center).unwrap();
    let json = serde_json::to_string(&gp).unwrap();
    let old_json = json.replace(r#","bias_variance":0.0,"slope_variance":0.0"#, "");
    assert!(old_json.len() < json.len());
    assert_eq!(serde_json::from_str::<Gp>(&old_json).unwrap(), gp);
    // Parameters written before have no basis.
    let params_json = serde_json::to_string(&GpParams::default()).unwrap();
    let old_params = params_json.replace(r#","basis":"None""#, "");
    assert!(old_params.len() < params_json.len());
    let read: GpParams = serde_json::from_str(&old_params).unwrap();
    assert_eq!(read, GpParams::default());
    // Round trips with a basis, JSON and bincode.
    let gp = Gp::with_hyperparameters(
        Kernel::Matern52,
        with_basis(2, 0.4, 0.2),
        &x,
        &y,
        &OutputScaling::Center,
    )
    .unwrap();
    let back: Gp = serde_json::from_str(&serde_json::to_string(&gp).unwrap()).unwrap();
    assert_eq!(back, gp);
    let cfg = bincode::config::standard();
    let bytes = bincode::serde::encode_to_vec(&gp, cfg).unwrap();
    let (back, used): (Gp, usize) = bincode::serde::decode_from_slice(&bytes, cfg).unwrap();
    assert_eq!((back, used), (gp, bytes.len()));
    let params = GpParams::default().basis(linear(Tuning::Fixed(0.5), Tuning::default()));
    let back: GpParams = serde_json::from_str(&serde_json::to_string(&params).unwrap()).unwrap();
    assert_eq!(back, params);
}

#[test]
fn packing_with_a_basis_round_trips_and_names_its_entries() {
    let h = with_basis(3, 0.4, 0.2);
    let v = h.to_log();
    assert_eq!((v.len(), h.n_packed()), (7, 7));
    let back = Hyperparameters::from_log_with_basis(&v);
    for (a, b) in back.to_log().iter().zip(&v) {
        assert_close(*a, *b, 1e-15, "packed");
    }
    assert_eq!(h.name_of(4), Hyperparameter::NoiseVariance);
    assert_eq!(h.name_of(5), Hyperparameter::BiasVariance);
    assert_eq!(h.name_of(6), Hyperparameter::SlopeVariance);
    assert_eq!(hyp(3).n_packed(), 5);
}

#[test]
fn coverage_variance_drops_the_basis_and_returns_to_the_prior_far_away() {
    let (x, y) = toy(6, 2, 1);
    for kernel in KERNELS {
        // Without a basis it is the latent variance.
        let plain = GpParams::fixed(kernel, &hyp(2))
            .output_scaling(OutputScaling::None)
            .fit(&x, &y)
            .unwrap();
        for q in [row(&x, 0), vec![0.3, -0.2], vec![5.0, 5.0]] {
            let lat = plain.predict(&q).unwrap().latent_variance;
            assert_close(
                plain.coverage_variance_at(&q).unwrap(),
                lat,
                1e-9,
                "no basis",
            );
        }
        // With a basis: far away the latent variance stays below the prior (trend known) ...
        let b = GpParams::fixed(kernel, &with_basis(2, 1.0, 1.0))
            .output_scaling(OutputScaling::None)
            .fit(&x, &y)
            .unwrap();
        let sf = b.hyperparameters().signal_variance;
        let far = [40.0, 40.0];
        let prior = b.prior_variance_at(&far).unwrap();
        assert!(b.predict(&far).unwrap().latent_variance < 0.5 * prior);
        // ... while the coverage variance returns to σ_f², and is the zero-mean GP's everywhere.
        assert_close(b.coverage_variance_at(&far).unwrap(), sf, 1e-9, "far");
        for q in [row(&x, 0), vec![0.3, -0.2]] {
            let want = plain.coverage_variance_at(&q).unwrap();
            assert_close(
                b.coverage_variance_at(&q).unwrap(),
                want,
                1e-6,
                "zero-mean GP",
            );
        }
        let at = b.coverage_variance_at(&row(&x, 0)).unwrap();
        let noise = b.hyperparameters().noise_variance;
        assert!(at <= sf * noise / (sf + noise) + 1e-12, "{at}");
    }
}
