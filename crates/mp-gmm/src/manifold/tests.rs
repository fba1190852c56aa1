//! Analytic and property tests of the manifold module.

use std::f64::consts::PI;

use chacha20::ChaCha8Rng;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};

use super::*;
use crate::GmmError;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(64),
        ..ProptestConfig::default()
    }
}

/// A unit quaternion from four numbers away from zero norm.
fn arb_quat() -> impl Strategy<Value = Quat> {
    (
        -1.0..1.0f64,
        -1.0..1.0f64,
        -1.0..1.0f64,
        -1.0..1.0f64,
        prop::bool::ANY,
    )
        .prop_filter("norm away from zero", |(w, x, y, z, _)| {
            w * w + x * x + y * y + z * z > 0.05
        })
        .prop_map(|(w, x, y, z, s)| {
            let sign = if s { 1.0 } else { -1.0 };
            Quat::from_raw_normalised([sign * w, x, y, z])
        })
}

/// A tangent vector of norm below `max`.
fn arb_tangent(max: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64, 0.0..max)
        .prop_filter("direction", |(x, y, z, _)| x * x + y * y + z * z > 1e-4)
        .prop_map(|(x, y, z, r)| Vector3::new(x, y, z).normalize() * r)
}

fn q_close(a: &Quat, b: &Quat) -> f64 {
    let (a, b) = (a.as_array(), b.as_array());
    (0..4).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn exp_of_log_is_the_point(base in arb_quat(), q in arb_quat()) {
        // Sphere log: exactly q; rotation log: q or −q (the one in base's hemisphere).
        let s = log_map_sphere(&base, &q).unwrap();
        prop_assert!(q_close(&exp_map(&base, &s), &q) < 1e-12);
        let back = exp_map(&base, &log_map(&base, &q));
        let want = if base.dot(&q) >= 0.0 { q } else { q.neg() };
        prop_assert!(q_close(&back, &want) < 1e-12);
        prop_assert!(log_map(&base, &q).norm() <= PI / 2.0 + 1e-15);
    }

    #[test]
    fn log_of_exp_is_the_vector(base in arb_quat(), u in arb_tangent(PI / 2.0 - 1e-3),
                                 v in arb_tangent(PI - 1e-3)) {
        prop_assert!((log_map(&base, &exp_map(&base, &u)) - u).norm() < 1e-12);
        let back = log_map_sphere(&base, &exp_map(&base, &v)).unwrap();
        prop_assert!((back - v).norm() < 1e-10 * (1.0 + v.norm()));
    }

    #[test]
    fn rotation_log_ignores_both_signs(base in arb_quat(), q in arb_quat()) {
        let l = log_map(&base, &q);
        prop_assert!((log_map(&base, &q.neg()) - l).norm() < 1e-15);
        prop_assert!((log_map(&base.neg(), &q) - l).norm() < 1e-15);
        prop_assert!((q.angle_to(&base) - 2.0 * l.norm()).abs() < 1e-15);
    }

    #[test]
    fn product_is_rotation_composition(a in arb_quat(), b in arb_quat()) {
        let ra = a.to_rotation_matrix();
        let rb = b.to_rotation_matrix();
        prop_assert!(((a * b).to_rotation_matrix() - ra * rb).amax() < 1e-14);
        prop_assert!(((a * a.conj()).as_array()[0] - 1.0).abs() < 1e-15);
        prop_assert!((ra.transpose() * ra - Matrix3::identity()).amax() < 1e-14);
    }

    #[test]
    fn transport_is_an_isometry_and_follows_the_geodesic(g in arb_quat(), h in arb_quat(),
                                                          u in arb_tangent(1.0),
                                                          v in arb_tangent(1.0)) {
        let a = transport(&g, &h);
        // Orthogonal: norms and inner products are kept.
        prop_assert!((a.transpose() * a - Matrix3::identity()).amax() < 1e-12);
        prop_assert!(((a * u).dot(&(a * v)) - u.dot(&v)).abs() < 1e-12);
        prop_assert!(((a * u).norm() - u.norm()).abs() < 1e-12);
        // Back again is the inverse; independent of the signs of the ends.
        prop_assert!((transport(&h, &g) * a - Matrix3::identity()).amax() < 1e-12);
        prop_assert!((transport(&g, &h.neg()) - a).amax() < 1e-12);
        // The geodesic's velocity is transported to minus the one back.
        let l = log_map(&g, &h);
        prop_assert!((a * l + log_map(&h, &g)).norm() < 1e-12);
    }

    #[test]
    fn continuity_removes_every_sign_jump(q in prop::collection::vec(arb_quat(), 2..20)) {
        // A smooth sequence with random signs.
        let mut seq: Vec<Quat> = Vec::new();
        for (i, x) in q.iter().enumerate() {
            let base = seq.last().copied().unwrap_or(*x);
            let step = geodesic(&base, x, 0.1);
            seq.push(if i % 3 == 1 { step.neg() } else { step });
        }
        let mut fixed = seq.clone();
        let flipped = make_continuous(&mut fixed);
        prop_assert!(fixed.windows(2).all(|w| w[0].dot(&w[1]) >= 0.0));
        prop_assert_eq!(
            flipped,
            fixed.iter().zip(&seq).filter(|(a, b)| a != b).count()
        );
        for (a, b) in fixed.iter().zip(&seq) {
            prop_assert!(a.angle_to(b) < 1e-7);
        }
    }
}

#[test]
fn transport_to_itself_is_identity() {
    let g = Quat::try_new([0.5, 0.5, 0.5, 0.5]).unwrap();
    assert!((transport(&g, &g) - Matrix3::identity()).amax() < 1e-15);
}

#[test]
fn normalisation_checks_norm_and_finiteness() {
    let q = Quat::try_new([1.0005, 0.0, 0.0, 0.0]).unwrap();
    assert_eq!(q.as_array(), [1.0, 0.0, 0.0, 0.0]);
    assert!(matches!(
        Quat::try_new([1.01, 0.0, 0.0, 0.0]),
        Err(GmmError::NotUnitQuaternion { index: 0, .. })
    ));
    assert!(matches!(
        Quat::try_new([0.0; 4]),
        Err(GmmError::NotUnitQuaternion { .. })
    ));
    let rows = [[1.0, 0.0, 0.0, 0.0], [0.0, f64::NAN, 0.0, 1.0]];
    assert!(matches!(
        normalize_quats(&rows, UNIT_NORM_TOL),
        Err(GmmError::NonFinite {
            what: "quaternion",
            row: 1,
            col: 1,
            ..
        })
    ));
    let rows = [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 2.0, 0.0]];
    assert!(matches!(
        RdS3Samples::new(&DMatrix::zeros(2, 1), &rows),
        Err(GmmError::NotUnitQuaternion { index: 1, .. })
    ));
    assert!(matches!(
        normalize_quats(&rows, -1.0),
        Err(GmmError::BadParam { .. })
    ));
    // Serde re-validates.
    assert!(serde_json::from_str::<Quat>("[2.0, 0.0, 0.0, 0.0]").is_err());
    let q: Quat = serde_json::from_str("[0.0, 0.0, 1.0, 0.0]").unwrap();
    assert_eq!(q.as_array(), [0.0, 0.0, 1.0, 0.0]);
}

#[test]
fn samples_check_shapes_and_values() {
    let q = [[1.0, 0.0, 0.0, 0.0]; 3];
    assert!(matches!(
        RdS3Samples::new(&DMatrix::zeros(2, 1), &q),
        Err(GmmError::DimMismatch { .. })
    ));
    let mut e = DMatrix::zeros(3, 2);
    e[(2, 1)] = f64::INFINITY;
    assert!(matches!(
        RdS3Samples::new(&e, &q),
        Err(GmmError::NonFinite {
            what: "data",
            row: 2,
            col: 1,
            ..
        })
    ));
    assert!(matches!(
        RdS3Samples::new(&DMatrix::zeros(0, 1), &[]),
        Err(GmmError::EmptyData { .. })
    ));
}

/// Noisy samples around a time-varying pose: `n` points, time in [0, 1], two position
/// coordinates, rotation about a slowly turning axis (random signs).
fn trajectory(n: usize, seed: u64, noise: f64) -> RdS3Samples {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let base = Quat::try_new([0.5, 0.5, -0.5, 0.5]).unwrap();
    let mut e = Vec::new();
    let mut q = Vec::new();
    for i in 0..n {
        let t = i as f64 / (n - 1) as f64;
        let mut r = || rng.random_range(-1.0..1.0) * noise;
        e.extend([t, (3.0 * t).sin() + r(), t * t + r()]);
        let u = Vector3::new(
            0.6 * t - 0.3 + r(),
            0.4 * (2.0 * t).cos() + r(),
            0.2 * t + r(),
        );
        let x = exp_map(&base, &u);
        q.push(if i % 2 == 0 { x } else { x.neg() });
    }
    RdS3Samples::from_quats(&DMatrix::from_row_slice(n, 3, &e), q).unwrap()
}

fn is_spd(m: &DMatrix<f64>) -> bool {
    let sym = (m - m.transpose()).amax() <= 1e-12 * m.amax();
    sym && nalgebra::linalg::SymmetricEigen::new(m.clone())
        .eigenvalues
        .min()
        > 0.0
}

#[test]
fn point_mass_cluster_gives_the_point_and_reg_covariance() {
    let q = Quat::from_raw_normalised([0.1, 0.7, -0.7, 0.1]);
    let e = DMatrix::from_row_slice(5, 2, &[0.3, -1.0].repeat(5));
    // Same rotation, both signs.
    let qs = vec![q, q.neg(), q, q.neg(), q];
    let s = RdS3Samples::from_quats(&e, qs).unwrap();
    let (g, est) = RdS3Gaussian::from_weighted(
        &s,
        &[1.0, 2.0, 1.0, 0.5, 1.0],
        &GaussNewton::default(),
        1e-6,
    )
    .unwrap();
    assert!(g.mean().quat.angle_to(&q) < 1e-15);
    assert_eq!(g.mean().euclid.as_slice(), &[0.3, -1.0]);
    assert!((g.cov() - DMatrix::identity(5, 5) * 1e-6).amax() < 1e-20);
    assert!(est.n_iter <= 2);
    // A point mass without regularisation is singular: a typed error, not a panic.
    assert!(matches!(
        RdS3Gaussian::from_weighted(&s, &[1.0; 5], &GaussNewton::default(), 0.0),
        Err(GmmError::NotSpd { .. })
    ));
}

#[test]
fn mean_of_two_orientations_is_the_geodesic_midpoint() {
    let a = Quat::from_raw_normalised([0.9, 0.1, -0.3, 0.2]);
    let b = exp_map(&a, &Vector3::new(0.3, 0.2, -0.4));
    let s = RdS3Samples::from_quats(&DMatrix::zeros(2, 0), vec![a, b.neg()]).unwrap();
    let est = weighted_mean(&s, &[1.0, 1.0], None, &GaussNewton::default()).unwrap();
    assert!(est.mean.quat.angle_to(&geodesic(&a, &b, 0.5)) < 1e-12);
    // Weights 1 : 3 → a quarter of the way from b.
    let est = weighted_mean(&s, &[1.0, 3.0], None, &GaussNewton::default()).unwrap();
    assert!(est.mean.quat.angle_to(&geodesic(&a, &b, 0.75)) < 1e-12);
    assert!(est.last_step < 1e-12);
}

#[test]
fn gauss_newton_reports_non_convergence_and_bad_weights() {
    let s = trajectory(40, 3, 0.3);
    let w = vec![1.0; 40];
    assert!(matches!(
        weighted_mean(&s, &w, None, &GaussNewton::new(1, 1e-12)),
        Err(GmmError::NotConverged { n_iter: 1, .. })
    ));
    assert!(matches!(
        weighted_mean(&s, &[0.0; 40], None, &GaussNewton::default()),
        Err(GmmError::BadWeights { .. })
    ));
    assert!(matches!(
        weighted_mean(&s, &w[..3], None, &GaussNewton::default()),
        Err(GmmError::DimMismatch { .. })
    ));
    assert!(matches!(
        weighted_mean(&s, &w, None, &GaussNewton::new(10, 0.0)),
        Err(GmmError::BadParam { .. })
    ));
}

/// The Riemannian M-step (Fréchet mean, then the tangent covariance at it) is not the exact
/// maximiser of the tangent-space likelihood (that would be a Mahalanobis-weighted mean), so EM is
/// monotone only up to a small drift once it has converged: measured ≤ 5.3e-7 per iteration
/// (relative 5.5e-8) here, against gains of 1e-4–1e-2. The test bounds the drift at 1e-6
/// relative and checks that the fit improves overall.
#[test]
fn em_likelihood_does_not_decrease_beyond_drift_and_covariances_stay_spd() {
    for seed in 0..6 {
        let s = trajectory(300, seed, 0.05);
        for k in 1..=4 {
            let fit = RdS3GmmParams::new(k).tol(0.0).max_iter(30).fit(&s).unwrap();
            let tr = &fit.report().log_likelihood_trace;
            for w in tr.windows(2) {
                assert!(
                    w[1] >= w[0] - 1e-6 * w[0].abs().max(1.0),
                    "seed {seed} k {k}: {} -> {}",
                    w[0],
                    w[1]
                );
            }
            if k > 1 {
                assert!(tr[tr.len() - 1] > tr[0], "seed {seed} k {k}: no gain");
            }
            for c in fit.gmm().components() {
                assert!(is_spd(c.cov()));
            }
            let r = fit.gmm().responsibilities(&s).unwrap();
            for i in 0..r.nrows() {
                assert!((r.row(i).sum() - 1.0).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn em_is_invariant_to_quaternion_signs_and_deterministic() {
    let s = trajectory(200, 11, 0.05);
    let flipped: Vec<Quat> = s
        .quats()
        .iter()
        .enumerate()
        .map(|(i, q)| if i % 3 == 0 { q.neg() } else { *q })
        .collect();
    let e = DMatrix::from_fn(s.len(), 3, |i, j| s.euclid(i)[j]);
    let s2 = RdS3Samples::from_quats(&e, flipped).unwrap();
    let p = RdS3GmmParams::new(3);
    let a = p.fit(&s).unwrap();
    let b = p.fit(&s2).unwrap();
    assert_eq!(a, p.fit(&s).unwrap());
    assert_eq!(a.report().n_iter, b.report().n_iter);
    for (x, y) in a.gmm().components().iter().zip(b.gmm().components()) {
        assert!(x.mean().quat.angle_to(&y.mean().quat) < 1e-12);
        assert!((x.cov() - y.cov()).amax() < 1e-12);
    }
}

#[test]
fn em_recovers_two_separated_clusters() {
    let qa = Quat::try_new([0.0, 1.0, 0.0, 0.0]).unwrap();
    let qb = exp_map(&qa, &Vector3::new(0.0, 0.6, 0.2));
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut e, mut q) = (Vec::new(), Vec::new());
    for i in 0..200 {
        let (t, base) = if i < 100 { (0.2, qa) } else { (0.8, qb) };
        let mut r = || rng.random_range(-0.05..0.05);
        e.push(t + r());
        q.push(exp_map(&base, &Vector3::new(r(), r(), r())));
    }
    let s = RdS3Samples::from_quats(&DMatrix::from_column_slice(200, 1, &e), q).unwrap();
    let fit = RdS3GmmParams::new(2).fit(&s).unwrap();
    assert!(fit.report().converged);
    let g = fit.gmm();
    assert!((g.weights()[0] - 0.5).abs() < 1e-9);
    assert!((g.component(0).mean().euclid[0] - 0.2).abs() < 0.02);
    assert!(g.component(0).mean().quat.angle_to(&qa) < 0.03);
    assert!(g.component(1).mean().quat.angle_to(&qb) < 0.03);
}

#[test]
fn em_reports_bad_parameters_and_collapses() {
    let s = trajectory(50, 1, 0.05);
    assert!(matches!(
        RdS3GmmParams::new(0).fit(&s),
        Err(GmmError::BadParam { .. })
    ));
    assert!(matches!(
        RdS3GmmParams::new(60).fit(&s),
        Err(GmmError::TooFewSamples { .. })
    ));
    assert!(matches!(
        RdS3GmmParams::new(2)
            .init(RdS3Init::TimeBins { dim: 3 })
            .fit(&s),
        Err(GmmError::BadDims { .. })
    ));
    // Time bins with a gap in time: the middle bin is empty.
    let e = DMatrix::from_column_slice(4, 1, &[0.0, 0.1, 0.9, 1.0]);
    let s = RdS3Samples::from_quats(&e, vec![Quat::IDENTITY; 4]).unwrap();
    assert!(matches!(
        RdS3GmmParams::new(3).fit(&s),
        Err(GmmError::CollapsedComponent {
            component: 1,
            iteration: 0,
            ..
        })
    ));
}

#[test]
fn single_component_gmr_is_the_geodesic_conditional() {
    // One component: x̂_q = exp_μ(A_q (t − μ_t)) and Σ̂ = T Σ_O|I Tᵀ exactly.
    let mu = RdS3Point {
        euclid: DVector::from_column_slice(&[0.5, 1.0]),
        quat: Quat::try_new([0.5, 0.5, 0.5, 0.5]).unwrap(),
    };
    let l = DMatrix::from_row_slice(
        5,
        5,
        &[
            0.3, 0.0, 0.0, 0.0, 0.0, //
            0.1, 0.2, 0.0, 0.0, 0.0, //
            0.2, 0.05, 0.3, 0.0, 0.0, //
            -0.1, 0.02, 0.01, 0.2, 0.0, //
            0.15, -0.03, 0.02, 0.01, 0.25,
        ],
    );
    let g = RdS3Gaussian::new(mu.clone(), &l * l.transpose()).unwrap();
    let gmr = RdS3Gmm::new(vec![1.0], vec![g.clone()])
        .unwrap()
        .gmr(&[0])
        .unwrap();
    let cond = g.tangent().conditional(&[0]).unwrap();
    for t in [0.0, 0.5, 1.3] {
        let p = gmr.predict(&[t]).unwrap();
        let v = cond.regression_matrix() * DVector::from_element(1, t - 0.5);
        assert!((p.euclid[0] - (1.0 + v[0])).abs() < 1e-14);
        let want = exp_map(&mu.quat, &Vector3::new(v[1], v[2], v[3]));
        assert!(p.quat.angle_to(&want) < 1e-12);
        let a = transport(&mu.quat, &p.quat);
        let mut t_o = DMatrix::identity(4, 4);
        t_o.view_mut((1, 1), (3, 3)).copy_from(&a);
        let want_cov = &t_o * cond.cov() * t_o.transpose();
        assert!((&p.cov - want_cov).amax() < 1e-12);
        assert!(is_spd(&p.cov));
        assert_eq!(p.h, vec![1.0]);
    }
    assert!(matches!(
        gmr.predict(&[f64::NAN]),
        Err(GmmError::NonFinite { .. })
    ));
    assert!(matches!(
        gmr.predict(&[0.0, 1.0]),
        Err(GmmError::DimMismatch { .. })
    ));
}

#[test]
fn gmr_on_a_fitted_trajectory_tracks_the_data_and_reports_non_convergence() {
    let s = trajectory(400, 2, 0.02);
    let gmm = RdS3GmmParams::new(6).fit(&s).unwrap().into_gmm();
    let gmr = gmm.gmr(&[0]).unwrap();
    let base = Quat::try_new([0.5, 0.5, -0.5, 0.5]).unwrap();
    let x = DMatrix::from_fn(21, 1, |i, _| i as f64 / 20.0);
    let preds = gmr.predict_trajectory(&x).unwrap();
    for (i, p) in preds.iter().enumerate() {
        let t = i as f64 / 20.0;
        let want = exp_map(
            &base,
            &Vector3::new(0.6 * t - 0.3, 0.4 * (2.0 * t).cos(), 0.2 * t),
        );
        assert!(p.quat.angle_to(&want) < 0.05, "t {t}");
        assert!((p.euclid[0] - (3.0 * t).sin()).abs() < 0.05);
        assert!(is_spd(&p.cov));
        assert!(((p.h.iter().sum::<f64>()) - 1.0).abs() < 1e-12);
    }
    let strict = RdS3Gmr::new(gmm, &[0], GaussNewton::new(1, 1e-15)).unwrap();
    assert!(matches!(
        strict.predict(&[0.37]),
        Err(GmmError::NotConverged { .. })
    ));
}

#[test]
fn mixture_round_trips_through_serde() {
    let s = trajectory(100, 4, 0.05);
    let gmm = RdS3GmmParams::new(2).fit(&s).unwrap().into_gmm();
    let back = crate::bincode_round_trip(&gmm).unwrap();
    assert_eq!(back, gmm);
    let json = serde_json::to_string(&gmm).unwrap();
    assert_eq!(serde_json::from_str::<RdS3Gmm>(&json).unwrap(), gmm);
}
