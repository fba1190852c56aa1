//! Property tests of the crate's invariants (well-conditioned generators, so nothing flakes).

use chacha20::ChaCha8Rng;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};

use crate::{Gaussian, Gmm, GmmParams, GmrCovariance, Init};

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(32),
        ..ProptestConfig::default()
    }
}

/// A well-conditioned mixture: `K ≤ 3` components of dimension `D ≤ 3`, means ≈ 8 apart along
/// dim 0, covariances `A Aᵀ + 0.3 I` with `|A_ij| ≤ 0.5`, weights in `[0.2, 1]` normalised.
fn mixture(k: usize, d: usize, seed: u64) -> Gmm {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut weights: Vec<f64> = (0..k).map(|_| rng.random_range(0.2..1.0)).collect();
    let s: f64 = weights.iter().sum();
    weights.iter_mut().for_each(|w| *w /= s);
    let comps = (0..k)
        .map(|c| {
            let mean = DVector::from_fn(d, |a, _| {
                (if a == 0 { 8.0 } else { 3.0 }) * c as f64 + rng.random_range(-1.0..1.0)
            });
            let a = DMatrix::from_fn(d, d, |_, _| rng.random_range(-0.5..0.5));
            let cov = &a * a.transpose() + DMatrix::identity(d, d) * 0.3;
            Gaussian::new(mean, cov).unwrap()
        })
        .collect();
    Gmm::new(weights, comps).unwrap()
}

fn arb_mixture() -> impl Strategy<Value = (Gmm, u64)> {
    (1..=3usize, 1..=3usize, any::<u64>()).prop_map(|(k, d, s)| (mixture(k, d, s), s))
}

fn is_spd(m: &DMatrix<f64>) -> bool {
    let sym = (m - m.transpose()).amax() <= 1e-12 * m.amax();
    sym && nalgebra::linalg::SymmetricEigen::new(m.clone())
        .eigenvalues
        .min()
        > 0.0
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn responsibilities_sum_to_one((g, s) in arb_mixture()) {
        let mut data = g.sample(&mut ChaCha8Rng::seed_from_u64(s ^ 1), 50);
        // Far outliers too: log space keeps them normalised.
        data.row_mut(0).fill(1e4);
        data.row_mut(1).fill(-3e3);
        let r = g.responsibilities(&data).unwrap();
        for i in 0..data.nrows() {
            let sum: f64 = r.row(i).iter().sum();
            prop_assert!((sum - 1.0).abs() <= 8.0 * f64::EPSILON * g.n_components() as f64, "row {} sums to {}", i, sum);
            prop_assert!(r.row(i).iter().all(|v| (0.0..=1.0).contains(v)));
        }
    }

    #[test]
    fn em_likelihood_never_decreases_and_covariances_are_spd((g, s) in arb_mixture()) {
        let data = g.sample(&mut ChaCha8Rng::seed_from_u64(s ^ 2), 200 * g.n_components());
        let fit = GmmParams::new(g.n_components()).seed(s).tol(0.0).max_iter(30).fit(&data).unwrap();
        let r = fit.report();
        let reseeded: Vec<usize> = r.reseeded.iter().map(|e| e.iteration).collect();
        for (i, w) in r.log_likelihood_trace.windows(2).enumerate() {
            // trace[i] is before M-step i + 1; a re-seed at that M-step may lower it.
            if reseeded.contains(&(i + 1)) {
                continue;
            }
            prop_assert!(w[1] >= w[0] - 1e-9 * (1.0 + w[0].abs()), "trace decreases at {}: {:?}", i, r.log_likelihood_trace);
        }
        for c in fit.gmm().components() {
            prop_assert!(is_spd(c.cov()), "{}", c.cov());
        }
    }

    #[test]
    fn gmr_covariance_is_spd((g, s) in arb_mixture(), exact in any::<bool>()) {
        prop_assume!(g.dim() >= 2);
        let mode = if exact { GmrCovariance::Exact } else { GmrCovariance::Paper };
        let gmr = g.gmr(&[0]).unwrap().with_covariance(mode);
        let q = DMatrix::from_fn(200, 1, |i, _| -5.0 + 0.13 * i as f64 + (s % 7) as f64 * 0.01);
        let batch = gmr.predict_batch(&q).unwrap();
        for i in 0..q.nrows() {
            prop_assert!(is_spd(&batch.cov(i)), "query {}: {}", i, batch.cov(i));
        }
        let p = gmr.predict(&[1.0]).unwrap();
        prop_assert!(is_spd(&p.cov));
        prop_assert!((p.h.iter().sum::<f64>() - 1.0).abs() < 1e-14);
    }

    #[test]
    fn fit_does_not_depend_on_sample_order((g, s) in arb_mixture()) {
        let n = 150 * g.n_components();
        let data = g.sample(&mut ChaCha8Rng::seed_from_u64(s ^ 3), n);
        // A seeded permutation (Fisher–Yates).
        let mut perm: Vec<usize> = (0..n).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(s ^ 4);
        for i in (1..n).rev() {
            perm.swap(i, rng.random_range(0..=i));
        }
        let shuffled = DMatrix::from_fn(n, g.dim(), |i, j| data[(perm[i], j)]);
        let params = GmmParams::new(g.n_components()).init(Init::TimeBins { dim: 0 }).tol(0.0).max_iter(20);
        let (a, b) = (params.fit(&data).unwrap(), params.fit(&shuffled).unwrap());
        let tol = 1e-7;
        for (x, y) in a.gmm().weights().iter().zip(b.gmm().weights()) {
            prop_assert!((x - y).abs() < tol);
        }
        for (x, y) in a.gmm().components().iter().zip(b.gmm().components()) {
            prop_assert!((x.mean() - y.mean()).amax() < tol * (1.0 + x.mean().amax()));
            prop_assert!((x.cov() - y.cov()).amax() < tol * (1.0 + x.cov().amax()));
        }
    }

    #[test]
    fn one_and_two_threads_give_the_same_model((g, s) in arb_mixture()) {
        let data = g.sample(&mut ChaCha8Rng::seed_from_u64(s ^ 5), 700);
        let params = GmmParams::new(g.n_components()).seed(s).parallel_threshold(0);
        let run = |t| rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap().install(|| params.fit(&data).unwrap());
        prop_assert_eq!(run(1), run(2));
    }

    #[test]
    fn gmr_refit_never_raises_the_retrieval_error_and_keeps_covariances_spd((g, s) in arb_mixture()) {
        prop_assume!(g.dim() >= 2);
        let data = g.sample(&mut ChaCha8Rng::seed_from_u64(s ^ 5), 40 * g.n_components());
        let gmr = g.gmr(&[0]).unwrap();
        let sse = |m: &Gmm| {
            let r = m.gmr(&[0]).unwrap();
            (0..data.nrows()).map(|i| {
                let p = r.predict(&[data[(i, 0)]]).unwrap();
                (0..p.mean.len()).map(|j| (data[(i, j + 1)] - p.mean[j]).powi(2)).sum::<f64>()
            }).sum::<f64>()
        };
        let before = sse(&g);
        for terms in [crate::RefitTerms::Means, crate::RefitTerms::MeansAndSlopes] {
            let fit = gmr.refit(&data, &[], terms).unwrap();
            prop_assert!(sse(&fit) <= before * (1.0 + 1e-8) + 1e-12, "{:?}: {} > {}", terms, sse(&fit), before);
            for c in fit.components() {
                prop_assert!(is_spd(c.cov()));
            }
        }
        let last = data.nrows() - 1;
        let fit = gmr.refit(&data, &[last], crate::RefitTerms::MeansAndSlopes).unwrap();
        let p = fit.gmr(&[0]).unwrap().predict(&[data[(last, 0)]]).unwrap();
        for j in 0..p.mean.len() {
            prop_assert!((p.mean[j] - data[(last, j + 1)]).abs() <= 1e-7 * (1.0 + data[(last, j + 1)].abs()));
        }
    }

    #[test]
    fn on_partition_solves_the_weighted_normal_equations_and_keeps_the_windows((g, s) in arb_mixture()) {
        prop_assume!(g.dim() >= 2);
        let data = g.sample(&mut ChaCha8Rng::seed_from_u64(s ^ 6), 40 * g.n_components());
        let windows = g.marginal(&[0]).unwrap();
        let fit = Gmm::on_partition(&windows, &data, &[0], 1e-9).unwrap();
        prop_assert_eq!(fit.weights(), windows.weights());
        let t = data.columns(0, 1).into_owned();
        let resp = windows.responsibilities(&t).unwrap();
        for (k, c) in fit.components().iter().enumerate() {
            prop_assert!(is_spd(c.cov()));
            prop_assert_eq!(c.mean()[0], windows.components()[k].mean()[0]);
            prop_assert_eq!(c.cov()[(0, 0)], windows.components()[k].cov()[(0, 0)]);
            // The component's regression line x = μ_o + A (t − μ_t) has weighted residuals
            // orthogonal to 1 and to t (the normal equations of weighted least squares).
            let (mt, stt) = (c.mean()[0], c.cov()[(0, 0)]);
            let mass: f64 = resp.column(k).sum();
            prop_assume!(mass > 1e-3);
            for j in 1..g.dim() {
                let a = c.cov()[(j, 0)] / stt;
                let (mut r0, mut r1, mut scale) = (0.0, 0.0, 0.0);
                for i in 0..data.nrows() {
                    let w = resp[(i, k)];
                    let r = data[(i, j)] - c.mean()[j] - a * (data[(i, 0)] - mt);
                    r0 += w * r;
                    r1 += w * r * data[(i, 0)];
                    scale += w * (data[(i, j)].abs() + 1.0) * (data[(i, 0)].abs() + 1.0);
                }
                prop_assert!(r0.abs() <= 1e-9 * scale && r1.abs() <= 1e-9 * scale, "{} {} {}", r0, r1, scale);
            }
        }
    }
}
