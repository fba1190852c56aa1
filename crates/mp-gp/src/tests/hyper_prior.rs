//! The MAP fit under a Gaussian prior on the log-hyperparameters ([`HyperPrior`]).

use nalgebra::DMatrix;

use super::toy;
use crate::{
    DEFAULT_BOUNDS, GpError, GpParams, HyperPrior, Hyperparameters, Kernel, Tuning,
    log_marginal_likelihood_and_gradient,
};

fn noisy(n: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let (x, y) = toy(n, 2, 1);
    let y = DMatrix::from_fn(n, 1, |i, _| {
        y[(i, 0)] + 0.3 * ((i as f64 * 2.399_963).sin())
    });
    (x, y)
}

fn prior(log_mean: Vec<f64>, log_sd: f64) -> Option<HyperPrior> {
    Some(HyperPrior { log_mean, log_sd })
}

#[test]
fn the_map_point_is_stationary_for_the_log_posterior() {
    // At an interior result, ∂LML/∂v_i = (v_i − μ_i) / τ² for every free entry.
    let (x, y) = noisy(12);
    let mu = vec![0.3, 0.5, -0.2, -2.0];
    let tau = 0.7;
    let gp = GpParams::new(Kernel::SquaredExponential)
        .hyper_prior(prior(mu.clone(), tau))
        .fit(&x, &y)
        .unwrap();
    let h = gp.hyperparameters();
    let ys = gp.scaling().apply(&y);
    let (_, g) = log_marginal_likelihood_and_gradient(gp.kernel(), h, &x, &ys).unwrap();
    let v = h.to_log();
    let (lo, hi) = (DEFAULT_BOUNDS.0.ln(), DEFAULT_BOUNDS.1.ln());
    for i in 0..v.len() {
        assert!(
            v[i] > lo + 1e-2 && v[i] < hi - 1e-2,
            "entry {i} at a bound: {v:?}"
        );
        let want = (v[i] - mu[i]) / (tau * tau);
        assert!(
            (g[i] - want).abs() < 1e-4 * (1.0 + want.abs()),
            "entry {i}: dLML {} vs (v − μ)/τ² {want}",
            g[i]
        );
    }
    // Not the evidence's own optimum: there the LML's gradient vanishes instead.
    let free = GpParams::new(Kernel::SquaredExponential)
        .fit(&x, &y)
        .unwrap();
    assert!(free.log_marginal_likelihood() > gp.log_marginal_likelihood());
}

#[test]
fn a_narrow_prior_holds_the_mean_and_a_wide_one_is_the_evidence() {
    let (x, y) = noisy(10);
    let free = GpParams::new(Kernel::SquaredExponential)
        .seed(3)
        .fit(&x, &y)
        .unwrap();
    let mu = vec![0.2, 0.1, 0.4, -1.5];
    let narrow = GpParams::new(Kernel::SquaredExponential)
        .seed(3)
        .hyper_prior(prior(mu.clone(), 1e-4))
        .fit(&x, &y)
        .unwrap();
    for (a, b) in narrow.hyperparameters().to_log().iter().zip(&mu) {
        assert!((a - b).abs() < 1e-3, "{a} vs prior mean {b}");
    }
    let wide = GpParams::new(Kernel::SquaredExponential)
        .seed(3)
        .hyper_prior(prior(mu, 1e6))
        .fit(&x, &y)
        .unwrap();
    let rel = (wide.log_marginal_likelihood() - free.log_marginal_likelihood()).abs()
        / free.log_marginal_likelihood().abs();
    assert!(rel < 1e-6, "{rel}");
}

#[test]
fn fixed_entries_ignore_the_prior_and_the_report_is_the_posterior() {
    let (x, y) = noisy(10);
    let mu = vec![2.0, 2.0, 2.0, -1.0];
    let gp = GpParams::new(Kernel::SquaredExponential)
        .signal_variance(Tuning::Fixed(1.5))
        .hyper_prior(prior(mu.clone(), 0.5))
        .fit(&x, &y)
        .unwrap();
    let h: &Hyperparameters = gp.hyperparameters();
    assert_eq!(h.signal_variance, 1.5);
    let v = h.to_log();
    let penalty: f64 = (1..v.len())
        .map(|i| 0.5 * ((v[i] - mu[i]) / 0.5).powi(2))
        .sum();
    let want = gp.log_marginal_likelihood() - penalty;
    assert!((gp.report().objective - want).abs() < 1e-9 * want.abs().max(1.0));
}

#[test]
fn bad_priors_are_typed_errors() {
    let (x, y) = noisy(6);
    for (mean, sd, name) in [
        (vec![0.0; 4], 0.0, "hyper_prior.log_sd"),
        (vec![0.0; 4], f64::NAN, "hyper_prior.log_sd"),
        (
            vec![0.0, f64::INFINITY, 0.0, 0.0],
            1.0,
            "hyper_prior.log_mean",
        ),
    ] {
        let e = GpParams::default()
            .hyper_prior(prior(mean, sd))
            .fit(&x, &y)
            .unwrap_err();
        assert!(
            matches!(e, GpError::InvalidSetting { name: n, .. } if n == name),
            "{e:?}"
        );
    }
    let e = GpParams::default()
        .hyper_prior(prior(vec![0.0; 3], 1.0))
        .fit(&x, &y)
        .unwrap_err();
    assert!(
        matches!(
            e,
            GpError::DimensionMismatch {
                expected: 4,
                found: 3,
                ..
            }
        ),
        "{e:?}"
    );
}
