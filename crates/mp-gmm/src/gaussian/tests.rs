use super::*;
use chacha20::ChaCha8Rng;
use nalgebra::{dmatrix, dvector};
use rand::SeedableRng;

fn g2() -> Gaussian {
    Gaussian::new(dvector![1.0, 2.0], dmatrix![2.0, 0.6; 0.6, 1.0]).unwrap()
}

#[test]
fn log_density_matches_hand_computed_value() {
    // |Σ| = 2·1 − 0.6² = 1.64, d = x − μ = (−1, 1),
    // dᵀ Σ⁻¹ d = (1·1 + 2·0.6·1 + 2·1) / 1.64 = 4.2 / 1.64,
    // ln N = −ln 2π − ½ ln 1.64 − ½ · 4.2 / 1.64 = −3.365712992205448 (Python, math module).
    let got = g2().log_density(&[0.0, 3.0]);
    assert!((got - -3.365_712_992_205_448).abs() < 1e-14, "{got}");
    assert!((g2().log_det() - 1.64_f64.ln()).abs() < 1e-15);
}

#[test]
fn conditional_of_bivariate_gaussian_is_the_closed_form() {
    let g = g2();
    // x₂ | x₁: mean μ₂ + σ₁₂/σ₁₁ (x₁ − μ₁), variance σ₂₂ − σ₁₂²/σ₁₁.
    let c = g.condition(&[0], &[3.0]).unwrap();
    assert!((c.mean()[0] - (2.0 + 0.3 * 2.0)).abs() < 1e-15);
    assert!((c.cov()[(0, 0)] - (1.0 - 0.36 / 2.0)).abs() < 1e-15);
    let cond = g.conditional(&[0]).unwrap();
    assert_eq!(cond.output_dims(), &[1]);
    assert!((cond.regression_matrix()[(0, 0)] - 0.3).abs() < 1e-15);
    // x₁ | x₂ = 1: mean 1 + 0.6 (1 − 2), variance 2 − 0.36.
    let c = g.condition(&[1], &[1.0]).unwrap();
    assert!((c.mean()[0] - 0.4).abs() < 1e-15);
    assert!((c.cov()[(0, 0)] - 1.64).abs() < 1e-15);
}

#[test]
fn conditional_in_three_dims_matches_schur_complement() {
    let g = Gaussian::new(
        dvector![0.5, -1.0, 2.0],
        dmatrix![2.0, 0.3, 0.5; 0.3, 1.5, -0.2; 0.5, -0.2, 1.0],
    )
    .unwrap();
    let c = g.condition(&[2, 0], &[1.0, 0.0]).unwrap();
    let s_ii = dmatrix![1.0, 0.5; 0.5, 2.0];
    let s_oi = dmatrix![-0.2, 0.3];
    let inv = s_ii.try_inverse().unwrap();
    let want_mean = -1.0 + (&s_oi * &inv * dvector![1.0 - 2.0, 0.0 - 0.5])[0];
    let want_var = 1.5 - (&s_oi * &inv * s_oi.transpose())[(0, 0)];
    assert!((c.mean()[0] - want_mean).abs() < 1e-14);
    assert!((c.cov()[(0, 0)] - want_var).abs() < 1e-14);
}

#[test]
fn product_of_gaussians_is_the_closed_form() {
    let a = Gaussian::new(dvector![1.0], dmatrix![4.0]).unwrap();
    let b = Gaussian::new(dvector![3.0], dmatrix![1.0]).unwrap();
    let (p, log_z) = a.product_with_log_scale(&b).unwrap();
    // μ = (μ₁σ₂² + μ₂σ₁²)/(σ₁² + σ₂²) = (1 + 12)/5, σ² = σ₁²σ₂²/(σ₁² + σ₂²) = 4/5.
    assert!((p.mean()[0] - 2.6).abs() < 1e-15);
    assert!((p.cov()[(0, 0)] - 0.8).abs() < 1e-15);
    // Z = N(1; 3, 5).
    let want = -0.5 * (LN_2PI + 5f64.ln()) - 0.5 * 4.0 / 5.0;
    assert!((log_z - want).abs() < 1e-15);
    // 2-D: the precisions add up.
    let c = Gaussian::new(dvector![0.0, 1.0], dmatrix![1.0, 0.2; 0.2, 0.5]).unwrap();
    let p = g2().product(&c).unwrap();
    let prec = g2().cov().clone().try_inverse().unwrap() + c.cov().clone().try_inverse().unwrap();
    let eye = p.cov() * &prec;
    assert!((eye - DMatrix::identity(2, 2)).amax() < 1e-13);
    let want_mean = prec.clone().try_inverse().unwrap()
        * (g2().cov().clone().try_inverse().unwrap() * g2().mean()
            + c.cov().clone().try_inverse().unwrap() * c.mean());
    assert!((p.mean() - want_mean).amax() < 1e-13);
}

#[test]
fn samples_have_the_right_moments() {
    let g = g2();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = 20_000;
    let xs: Vec<DVector<f64>> = (0..n).map(|_| g.sample(&mut rng)).collect();
    let mean = xs.iter().fold(DVector::zeros(2), |a, x| a + x) / n as f64;
    let cov = xs.iter().fold(DMatrix::zeros(2, 2), |a, x| {
        a + (x - &mean) * (x - &mean).transpose()
    }) / n as f64;
    // Standard errors ≈ √(σ²/n) ≈ 0.01: 5 standard errors.
    assert!((&mean - g.mean()).amax() < 0.05, "{mean}");
    assert!((&cov - g.cov()).amax() < 0.08, "{cov}");
}

#[test]
fn marginal_selects_mean_and_covariance() {
    let m = g2().marginal(&[1]).unwrap();
    assert_eq!(m.mean()[0], 2.0);
    assert_eq!(m.cov()[(0, 0)], 1.0);
}

#[test]
fn invalid_inputs_give_typed_errors() {
    let e = Gaussian::new(dvector![0.0, 0.0], dmatrix![1.0, 2.0; 2.0, 1.0]).unwrap_err();
    assert!(
        matches!(e, GmmError::NotSpd { component: None, pivot: 1, min_pivot } if min_pivot == -3.0)
    );
    let e = Gaussian::new(dvector![0.0, 0.0], dmatrix![1.0, 0.5; 0.0, 1.0]).unwrap_err();
    assert!(matches!(e, GmmError::NotSymmetric { row: 0, col: 1, .. }));
    let e = Gaussian::new(dvector![0.0, f64::NAN], dmatrix![1.0, 0.0; 0.0, 1.0]).unwrap_err();
    assert!(matches!(
        e,
        GmmError::NonFinite {
            what: "mean",
            row: 1,
            ..
        }
    ));
    let e = Gaussian::new(dvector![0.0], dmatrix![1.0, 0.0; 0.0, 1.0]).unwrap_err();
    assert!(matches!(
        e,
        GmmError::DimMismatch {
            expected: 1,
            got: 2,
            ..
        }
    ));
    assert!(matches!(
        g2().condition(&[0, 1], &[0.0, 0.0]),
        Err(GmmError::BadDims { .. })
    ));
    assert!(matches!(
        g2().condition(&[2], &[0.0]),
        Err(GmmError::BadDims { .. })
    ));
    assert!(matches!(
        g2().marginal(&[0, 0]),
        Err(GmmError::BadDims { .. })
    ));
    assert!(matches!(
        g2().condition(&[0], &[0.0, 1.0]),
        Err(GmmError::DimMismatch { .. })
    ));
    assert!(matches!(
        g2().condition(&[0], &[f64::INFINITY]),
        Err(GmmError::NonFinite { .. })
    ));
    let b = Gaussian::new(dvector![0.0], dmatrix![1.0]).unwrap();
    assert!(matches!(
        g2().product(&b),
        Err(GmmError::DimMismatch { .. })
    ));
}

#[test]
fn serde_round_trip_through_bincode_revalidates() {
    let g = g2();
    assert_eq!(crate::bincode_round_trip(&g).unwrap(), g);
    // A non-SPD covariance is rejected on decode.
    let bad = GaussianParts {
        mean: dvector![0.0, 0.0],
        cov: dmatrix![1.0, 2.0; 2.0, 1.0],
    };
    let cfg = bincode::config::standard();
    let bytes = bincode::serde::encode_to_vec(&bad, cfg).unwrap();
    assert!(bincode::serde::decode_from_slice::<Gaussian, _>(&bytes, cfg).is_err());
}
