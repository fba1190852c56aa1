use super::*;
use chacha20::ChaCha8Rng;
use nalgebra::{dmatrix, dvector};
use rand::SeedableRng;

fn two() -> Gmm {
    let a = Gaussian::new(dvector![0.0, 0.0], dmatrix![1.0, 0.3; 0.3, 0.5]).unwrap();
    let b = Gaussian::new(dvector![3.0, -1.0], dmatrix![0.4, 0.0; 0.0, 2.0]).unwrap();
    Gmm::new(vec![0.3, 0.7], vec![a, b]).unwrap()
}

#[test]
fn log_likelihood_is_the_sum_of_point_densities() {
    let g = two();
    let data = g.sample(&mut ChaCha8Rng::seed_from_u64(3), 500);
    let direct: f64 = (0..500)
        .map(|i| {
            let x: Vec<f64> = data.row(i).iter().copied().collect();
            let p = 0.3 * g.component(0).log_density(&x).exp()
                + 0.7 * g.component(1).log_density(&x).exp();
            p.ln()
        })
        .sum();
    let ll = g.log_likelihood(&data).unwrap();
    assert!(
        (ll - direct).abs() < 1e-10 * direct.abs(),
        "{ll} vs {direct}"
    );
    assert!((g.mean_log_likelihood(&data).unwrap() - ll / 500.0).abs() < 1e-15);
    let p = g.n_parameters() as f64;
    assert_eq!(g.n_parameters(), 1 + 4 + 6);
    assert!((g.bic(&data).unwrap() - (-2.0 * ll + p * 500f64.ln())).abs() < 1e-9);
    assert!((g.aic(&data).unwrap() - (-2.0 * ll + 2.0 * p)).abs() < 1e-9);
}

#[test]
fn responsibilities_match_bayes_rule() {
    let g = two();
    let data = dmatrix![0.5, 0.1; 2.5, -0.5; 10.0, 10.0];
    let r = g.responsibilities(&data).unwrap();
    for i in 0..3 {
        let x: Vec<f64> = data.row(i).iter().copied().collect();
        let la = 0.3f64.ln() + g.component(0).log_density(&x);
        let lb = 0.7f64.ln() + g.component(1).log_density(&x);
        let want = 1.0 / (1.0 + (lb - la).exp());
        assert!((r[(i, 0)] - want).abs() < 1e-13, "row {i}");
        assert!((r[(i, 0)] + r[(i, 1)] - 1.0).abs() < 1e-15);
    }
    // Far out in the tails the log-space computation still gives finite, normalised values.
    let far = g.responsibilities(&dmatrix![1e3, -1e3]).unwrap();
    assert!((far[(0, 0)] + far[(0, 1)] - 1.0).abs() < 1e-15);
}

#[test]
fn sort_components_orders_by_the_chosen_mean() {
    let mut g = two();
    let perm = g.sort_components_by(1).unwrap();
    assert_eq!(perm, vec![1, 0]);
    assert_eq!(g.weights(), &[0.7, 0.3]);
    assert_eq!(g.component(0).mean()[1], -1.0);
    assert!(matches!(
        g.sort_components_by(2),
        Err(GmmError::BadDims { .. })
    ));
}

#[test]
fn constructor_and_data_errors_are_typed() {
    let a = two().component(0).clone();
    let c1 = Gaussian::new(dvector![0.0], dmatrix![1.0]).unwrap();
    assert!(matches!(
        Gmm::new(vec![0.5, 0.6], vec![a.clone(), a.clone()]),
        Err(GmmError::BadWeights { .. })
    ));
    assert!(matches!(
        Gmm::new(vec![-0.5, 1.5], vec![a.clone(), a.clone()]),
        Err(GmmError::BadWeights { .. })
    ));
    assert!(matches!(
        Gmm::new(vec![1.0], vec![a.clone(), a.clone()]),
        Err(GmmError::DimMismatch { .. })
    ));
    assert!(matches!(
        Gmm::new(vec![0.5, 0.5], vec![a.clone(), c1]),
        Err(GmmError::DimMismatch {
            expected: 2,
            got: 1,
            ..
        })
    ));
    assert!(matches!(
        Gmm::new(vec![], vec![]),
        Err(GmmError::EmptyData { .. })
    ));
    let g = two();
    assert!(matches!(
        g.log_likelihood(&dmatrix![1.0, f64::NAN]),
        Err(GmmError::NonFinite { row: 0, col: 1, .. })
    ));
    assert!(matches!(
        g.log_likelihood(&dmatrix![1.0, 2.0, 3.0]),
        Err(GmmError::DimMismatch {
            expected: 2,
            got: 3,
            ..
        })
    ));
    assert!(matches!(
        g.responsibilities(&DMatrix::zeros(0, 2)),
        Err(GmmError::EmptyData { .. })
    ));
}

#[test]
fn serde_round_trip_through_bincode() {
    let g = two();
    assert_eq!(crate::bincode_round_trip(&g).unwrap(), g);
}
