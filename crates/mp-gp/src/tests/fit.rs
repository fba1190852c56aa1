//! Evidence maximisation: policies, restarts, shared fits, rejected evaluations, serialisation.

use nalgebra::DMatrix;

use super::{assert_close, hyp, standardized_gp, toy};
use crate::{
    Gp, GpError, GpParams, Hyperparameters, Kernel, OutputScaling, Tuning,
    log_marginal_likelihood_and_gradient,
};

#[test]
fn fit_reaches_a_stationary_point_and_reports() {
    let (x, y) = toy(12, 2, 2);
    for kernel in super::KERNELS {
        let gp = GpParams::new(kernel).fit(&x, &y).unwrap();
        let r = gp.report();
        assert!(r.optimised && r.n_restarts == 2 && r.start_objectives.len() == 3);
        assert!(r.n_iter > 0 && r.n_evaluations >= r.n_iter as usize);
        assert_eq!(r.objective, r.log_marginal_likelihood);
        assert!(
            r.gradient_norm < 1e-3,
            "{kernel:?}: gradient norm {}",
            r.gradient_norm
        );
        // The reported LML is the LML of the stored hyperparameters and scaling.
        let ys = gp.scaling().apply(&y);
        let (lml, _) =
            log_marginal_likelihood_and_gradient(kernel, gp.hyperparameters(), &x, &ys).unwrap();
        assert_close(lml, gp.log_marginal_likelihood(), 1e-12, "lml");
        // The best start is the maximum of the per-start objectives.
        let best = r
            .start_objectives
            .iter()
            .flatten()
            .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
        assert_close(best, r.objective, 1e-12, "best start");
    }
}

#[test]
fn fit_is_deterministic_for_a_seed() {
    let (x, y) = toy(9, 3, 1);
    let a = GpParams::default().seed(5).fit(&x, &y).unwrap();
    let b = GpParams::default().seed(5).fit(&x, &y).unwrap();
    assert_eq!(a, b);
}

#[test]
fn fixed_hyperparameters_are_kept_and_free_ones_move() {
    let (x, y) = toy(10, 2, 1);
    let params = GpParams::default()
        .signal_variance(Tuning::Fixed(2.0))
        .length_scales(vec![
            Tuning::Fixed(0.7),
            Tuning::Optimised {
                lower: 0.05,
                upper: 20.0,
            },
        ]);
    let gp = params.fit(&x, &y).unwrap();
    let h = gp.hyperparameters();
    assert_eq!(h.signal_variance, 2.0);
    assert_eq!(h.length_scales[0], 0.7);
    assert!(h.length_scales[1] > 0.05 && h.length_scales[1] < 20.0);
    // All fixed: `fixed` equals `with_hyperparameters`.
    let all = GpParams::fixed(Kernel::Matern52, &hyp(2))
        .fit(&x, &y)
        .unwrap();
    let direct = standardized_gp(Kernel::Matern52, hyp(2), &x, &y);
    assert_eq!(all, direct);
    assert!(!all.report().optimised && all.report().n_evaluations == 0);
}

#[test]
fn noise_free_data_drives_noise_to_its_lower_bound() {
    let x = DMatrix::from_fn(15, 1, |i, _| i as f64 / 14.0 * 6.0);
    let y = x.map(f64::sin);
    let params = GpParams::default().noise_variance(Tuning::Optimised {
        lower: 1e-8,
        upper: 1.0,
    });
    let gp = params.fit(&x, &y).unwrap();
    let noise = gp.hyperparameters().noise_variance;
    assert!((1e-8..1e-5).contains(&noise), "noise {noise}");
    let pred = gp.predict(&[2.5]).unwrap();
    assert!((pred.mean[0] - 2.5f64.sin()).abs() < 1e-3);
}

#[test]
fn shared_fit_maximises_the_sum_of_lmls() {
    let (x1, y1) = toy(6, 2, 2);
    let (x2, y2) = toy(9, 2, 2);
    let y2 = y2.map(|v| 0.5 * v);
    let scaling = crate::pooled_standardization(&[&y1, &y2]);
    let params = GpParams::new(Kernel::Matern52).output_scaling(scaling.clone());
    let gps = params.fit_shared(&[(&x1, &y1), (&x2, &y2)]).unwrap();
    assert_eq!(gps.len(), 2);
    assert_eq!(gps[0].hyperparameters(), gps[1].hyperparameters());
    assert_eq!(gps[0].scaling(), gps[1].scaling());
    let sum = gps[0].log_marginal_likelihood() + gps[1].log_marginal_likelihood();
    assert_close(
        sum,
        gps[0].report().objective,
        1e-12,
        "objective = sum of LMLs",
    );
    // Stationary for the sum: the summed analytic gradient nearly vanishes (the noise may sit at
    // its lower bound 1e-5, where only an inward gradient would contradict optimality).
    let h = gps[0].hyperparameters();
    let noise_at_bound = h.noise_variance < 1.001e-5;
    let mut g = vec![0.0; 4];
    for (gp, (x, y)) in gps.iter().zip([(&x1, &y1), (&x2, &y2)]) {
        let ys = gp.scaling().apply(y);
        let (_, gi) = log_marginal_likelihood_and_gradient(Kernel::Matern52, h, x, &ys).unwrap();
        g.iter_mut().zip(gi).for_each(|(a, b)| *a += b);
    }
    if noise_at_bound {
        assert!(g[3] < 0.0);
        g[3] = 0.0;
    }
    assert!(
        g.iter().map(|v| v * v).sum::<f64>().sqrt() < 1e-3,
        "gradient {g:?}"
    );
    assert!(gps[0].report().gradient_norm < 1e-3);
    // Each shared fit is no better on its own data than an individual fit.
    let own = params.fit(&x1, &y1).unwrap();
    assert!(own.log_marginal_likelihood() >= gps[0].log_marginal_likelihood() - 1e-9);
}

#[test]
fn failing_objective_is_rejected_and_counted() {
    // Zero noise and two nearly coincident inputs: long length scales make K singular.
    let x = DMatrix::from_row_slice(4, 1, &[0.0, 1e-9, 1.0, 2.0]);
    let y = DMatrix::from_row_slice(4, 1, &[0.0, 0.1, 1.0, 0.0]);
    let start = Hyperparameters {
        signal_variance: 1.0,
        length_scales: vec![1e4],
        noise_variance: 0.0,
        bias_variance: 0.0,
        slope_variance: 0.0,
    };
    let params = GpParams::default()
        .noise_variance(Tuning::Fixed(0.0))
        .initial(start)
        .n_restarts(4);
    match params.fit(&x, &y) {
        Ok(gp) => {
            assert!(gp.report().n_rejected >= 1);
            assert!(gp.log_marginal_likelihood().is_finite());
            let p = gp.predict(&[0.5]).unwrap();
            assert!(p.mean[0].is_finite() && p.latent_variance.is_finite());
        }
        Err(e) => {
            assert!(matches!(e, GpError::OptimisationFailed { n_rejected } if n_rejected >= 1))
        }
    }
}

#[test]
fn model_round_trips_through_json_and_bincode() {
    let (x, y) = toy(7, 2, 3);
    let gp = GpParams::new(Kernel::Matern32).fit(&x, &y).unwrap();
    let json = serde_json::to_string(&gp).unwrap();
    let back: Gp = serde_json::from_str(&json).unwrap();
    assert_eq!(back, gp);
    let cfg = bincode::config::standard().with_limit::<{ 1 << 20 }>();
    let bytes = bincode::serde::encode_to_vec(&gp, cfg).unwrap();
    let (back, used): (Gp, usize) = bincode::serde::decode_from_slice(&bytes, cfg).unwrap();
    assert_eq!(used, bytes.len());
    assert_eq!(
        back.predict(&[0.1, 0.2]).unwrap(),
        gp.predict(&[0.1, 0.2]).unwrap()
    );
    let params = GpParams::new(Kernel::Matern52).n_restarts(5);
    let back: GpParams = serde_json::from_str(&serde_json::to_string(&params).unwrap()).unwrap();
    assert_eq!(back, params);
}

#[test]
fn jitter_repairs_a_nearly_singular_noise_free_matrix() {
    // Two inputs 1e-7 apart with zero noise: K is SPD in exact arithmetic but not numerically.
    let x = DMatrix::from_row_slice(3, 1, &[0.0, 1e-7, 1.0]);
    let y = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
    let h = Hyperparameters {
        signal_variance: 1.0,
        length_scales: vec![10.0],
        noise_variance: 0.0,
        bias_variance: 0.0,
        slope_variance: 0.0,
    };
    let gp = Gp::with_hyperparameters(Kernel::SquaredExponential, h, &x, &y, &OutputScaling::None)
        .unwrap();
    let jitter = gp.report().jitter;
    assert!(jitter > 0.0 && jitter <= 1e-6, "jitter {jitter}");
    assert!(gp.log_marginal_likelihood().is_finite());
}

#[test]
fn degenerate_data_fits_without_panic_or_nan() {
    let one_x = DMatrix::from_row_slice(1, 2, &[0.3, 0.4]);
    let one_y = DMatrix::from_row_slice(1, 2, &[1.0, -2.0]);
    let same_x = DMatrix::from_row_slice(3, 2, &[0.5, 0.5, 0.5, 0.5, 0.5, 0.5]);
    let const_y = DMatrix::from_row_slice(3, 2, &[1.0, 2.0, 1.0, 2.0, 1.0, 2.0]);
    let (x, _) = toy(3, 2, 1);
    for (x, y) in [(&one_x, &one_y), (&same_x, &const_y), (&x, &const_y)] {
        for kernel in super::KERNELS {
            let gp = GpParams::new(kernel).fit(x, y).unwrap();
            assert!(gp.log_marginal_likelihood().is_finite());
            let p = gp.predict(&[0.1, 0.9]).unwrap();
            assert!(
                p.mean
                    .iter()
                    .chain(&p.noisy_variance)
                    .all(|v| v.is_finite())
            );
        }
    }
}

#[test]
fn stored_models_with_inconsistent_parts_are_rejected() {
    let (x, y) = toy(5, 2, 3);
    let gp = GpParams::new(Kernel::SquaredExponential)
        .fit(&x, &y)
        .unwrap();
    let json: serde_json::Value = serde_json::to_value(&gp).unwrap();
    // nalgebra's wire format for a DMatrix is [data, nrows, ncols].
    let tamper = |field: &str, f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = json.clone();
        f(&mut v[field]);
        serde_json::from_value::<Gp>(v)
    };
    // A shape whose element count overflows usize (nalgebra would panic or wrap).
    let huge = tamper("x", &|m| {
        m[1] = serde_json::json!(u64::MAX / 2 + 1);
        m[2] = serde_json::json!(2);
    });
    assert!(huge.unwrap_err().to_string().contains("matrix of"));
    // A factor of the wrong size for the inputs.
    let small = tamper("chol", &|m| {
        m[0] = serde_json::json!([1.0]);
        m[1] = serde_json::json!(1);
        m[2] = serde_json::json!(1);
    });
    assert!(small.unwrap_err().to_string().contains("Cholesky"));
    // A non-positive pivot.
    let singular = tamper("chol", &|m| m[0][0] = serde_json::json!(0.0));
    assert!(singular.is_err());
    // The untouched model still loads and predicts the same.
    let back: Gp = serde_json::from_value(json.clone()).unwrap();
    assert_eq!(
        back.predict(&[0.2, 0.1]).unwrap(),
        gp.predict(&[0.2, 0.1]).unwrap()
    );
}

#[test]
fn a_stored_model_that_overflows_predicts_an_error_not_inf() {
    let (x, y) = toy(5, 2, 1);
    let gp = GpParams::new(Kernel::SquaredExponential)
        .fit(&x, &y)
        .unwrap();
    let mut v: serde_json::Value = serde_json::to_value(&gp).unwrap();
    for a in v["alpha"][0].as_array_mut().unwrap() {
        *a = serde_json::json!(1e308);
    }
    let bad: Gp = serde_json::from_value(v).unwrap();
    let q = [x[(0, 0)], x[(0, 1)]];
    assert!(matches!(
        bad.predict(&q),
        Err(GpError::NonFiniteResult { what: "mean" })
    ));
    assert!(matches!(
        bad.predict_mean(&q),
        Err(GpError::NonFiniteResult { .. })
    ));
    let batch = DMatrix::from_row_slice(1, 2, &q);
    assert!(matches!(
        bad.predict_batch(&batch),
        Err(GpError::NonFiniteResult { .. })
    ));
}
