//! proptest invariants on well-conditioned generators.

use nalgebra::DMatrix;
use proptest::prelude::*;

use crate::{
    Gp, GpParams, Hyperparameters, Kernel, OutputScaling, Tuning,
    log_marginal_likelihood_and_gradient,
};

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(32),
        ..ProptestConfig::default()
    }
}

fn kernel() -> impl Strategy<Value = Kernel> {
    prop_oneof![
        Just(Kernel::SquaredExponential),
        Just(Kernel::Matern32),
        Just(Kernel::Matern52)
    ]
}

/// n × d inputs in [-2, 2] and n × p outputs in [-3, 3].
fn dataset(n: usize, d: usize, p: usize) -> impl Strategy<Value = (DMatrix<f64>, DMatrix<f64>)> {
    (
        prop::collection::vec(-2.0..2.0f64, n * d),
        prop::collection::vec(-3.0..3.0f64, n * p),
    )
        .prop_map(move |(x, y)| (DMatrix::from_vec(n, d, x), DMatrix::from_vec(n, p, y)))
}

/// Hyperparameters log-uniform within the default bounds [1e-5, 1e5].
fn in_bounds(d: usize) -> impl Strategy<Value = Hyperparameters> {
    prop::collection::vec(-11.5..11.5f64, d + 2).prop_map(|v| Hyperparameters::from_log(&v))
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn latent_variance_within_zero_and_prior(
        kernel in kernel(),
        (x, y) in dataset(6, 2, 2),
        log_h in prop::collection::vec(-3.0..3.0f64, 4),
        q in prop::collection::vec(-4.0..4.0f64, 2),
    ) {
        let mut h = Hyperparameters::from_log(&log_h);
        h.noise_variance = h.noise_variance.max(1e-6);
        let gp = Gp::with_hyperparameters(kernel, h.clone(), &x, &y, &OutputScaling::Standardize).unwrap();
        let p = gp.predict(&q).unwrap();
        prop_assert!(p.latent_variance >= 0.0 && p.latent_variance <= h.signal_variance);
        prop_assert!(p.mean.iter().all(|m| m.is_finite()));
    }

    #[test]
    fn latent_variance_within_zero_and_prior_at_the_query_with_a_basis(
        kernel in kernel(),
        (x, y) in dataset(6, 2, 2),
        log_h in prop::collection::vec(-3.0..3.0f64, 6),
        q in prop::collection::vec(-40.0..40.0f64, 2),
    ) {
        let mut h = Hyperparameters::from_log_with_basis(&log_h);
        h.noise_variance = h.noise_variance.max(1e-6);
        let gp = Gp::with_hyperparameters(kernel, h.clone(), &x, &y, &OutputScaling::Standardize).unwrap();
        let prior = gp.prior_variance_at(&q).unwrap();
        let p = gp.predict(&q).unwrap();
        prop_assert!(p.latent_variance >= 0.0);
        prop_assert!(p.latent_variance <= prior * (1.0 + 1e-12), "{} > {}", p.latent_variance, prior);
        prop_assert!(p.mean.iter().all(|m| m.is_finite()));
    }

    #[test]
    fn lml_finite_for_any_in_bounds_hyperparameters(
        kernel in kernel(),
        (x, y) in dataset(5, 3, 2),
        h in in_bounds(3),
    ) {
        let (lml, g) = log_marginal_likelihood_and_gradient(kernel, &h, &x, &y).unwrap();
        prop_assert!(lml.is_finite());
        prop_assert!(g.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn fitted_hyperparameters_inside_bounds(
        kernel in kernel(),
        (x, y) in dataset(4, 2, 3),
        seed in 0u64..1000,
    ) {
        let (lo, hi) = (0.05, 20.0);
        let t = Tuning::Optimised { lower: lo, upper: hi };
        let noise = Tuning::Optimised { lower: 1e-4, upper: 1.0 };
        let params = GpParams::new(kernel).signal_variance(t).length_scale(t).noise_variance(noise).seed(seed);
        let gp = params.fit(&x, &y).unwrap();
        let h = gp.hyperparameters();
        prop_assert!(h.signal_variance >= lo && h.signal_variance <= hi);
        prop_assert!(h.length_scales.iter().all(|&l| l >= lo && l <= hi));
        prop_assert!(h.noise_variance >= 1e-4 && h.noise_variance <= 1.0);
        prop_assert!(gp.log_marginal_likelihood().is_finite());
    }
}
