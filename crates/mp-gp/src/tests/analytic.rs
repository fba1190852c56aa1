//! Closed forms and a dense reference formula.

use nalgebra::DMatrix;

use super::{KERNELS, assert_close, hyp, reference_kernel, row, standardized_gp, toy};
use crate::{Gp, Hyperparameters, Kernel, OutputScaling, log_marginal_likelihood_and_gradient};

#[test]
fn one_training_point_matches_closed_form() {
    let x = DMatrix::from_row_slice(1, 2, &[0.2, -0.4]);
    let y = DMatrix::from_row_slice(1, 2, &[1.5, -0.7]);
    for kernel in KERNELS {
        let h = hyp(2);
        let gp = Gp::with_hyperparameters(kernel, h.clone(), &x, &y, &OutputScaling::None).unwrap();
        let q = [0.9, 0.1];
        let k = reference_kernel(kernel, &h, &q, &[0.2, -0.4]);
        let s = h.signal_variance + h.noise_variance;
        let pred = gp.predict(&q).unwrap();
        assert_close(pred.mean[0], k / s * 1.5, 1e-14, "mean 0");
        assert_close(pred.mean[1], k / s * -0.7, 1e-14, "mean 1");
        assert_close(
            pred.latent_variance,
            h.signal_variance - k * k / s,
            1e-14,
            "latent variance",
        );
        assert_close(
            pred.noisy_variance[0],
            h.signal_variance - k * k / s + h.noise_variance,
            1e-14,
            "noisy",
        );
        let ln2pi = (2.0 * std::f64::consts::PI).ln();
        let lml = -(1.5f64.powi(2) + 0.7f64.powi(2)) / (2.0 * s) - s.ln() - ln2pi;
        assert_close(gp.log_marginal_likelihood(), lml, 1e-14, "lml");
    }
}

#[test]
fn noise_free_gp_interpolates_training_points() {
    let (x, y) = toy(7, 2, 3);
    for kernel in KERNELS {
        let h = Hyperparameters {
            noise_variance: 0.0,
            ..hyp(2)
        };
        let gp = standardized_gp(kernel, h, &x, &y);
        assert_eq!(gp.report().jitter, 0.0);
        for i in 0..7 {
            let pred = gp.predict(&row(&x, i)).unwrap();
            for c in 0..3 {
                assert_close(pred.mean[c], y[(i, c)], 1e-9, "interpolated mean");
            }
            assert!(
                pred.latent_variance < 1e-9,
                "variance at a training point {}",
                pred.latent_variance
            );
        }
    }
}

/// The LML of Eq. (12) from an explicit dense inverse and determinant (test-only nalgebra).
fn dense_lml(kernel: Kernel, h: &Hyperparameters, x: &DMatrix<f64>, y: &DMatrix<f64>) -> f64 {
    let n = x.nrows();
    let mut k = DMatrix::from_fn(n, n, |i, j| {
        reference_kernel(kernel, h, &row(x, i), &row(x, j))
    });
    for i in 0..n {
        k[(i, i)] += h.noise_variance;
    }
    let inv = k.clone().try_inverse().unwrap();
    let det = k.determinant();
    let ln2pi = (2.0 * std::f64::consts::PI).ln();
    (0..y.ncols())
        .map(|c| {
            let yc = y.column(c);
            -0.5 * (yc.transpose() * &inv * yc)[(0, 0)] - 0.5 * det.ln() - 0.5 * n as f64 * ln2pi
        })
        .sum()
}

#[test]
fn lml_matches_dense_formula_small_and_blocked_paths() {
    // n = 9 runs the hand-written path, n = 60 the faer path (SMALL_N = 12).
    for n in [9, 60] {
        let (x, y) = toy(n, 3, 2);
        for kernel in KERNELS {
            let h = hyp(3);
            let (lml, _) = log_marginal_likelihood_and_gradient(kernel, &h, &x, &y).unwrap();
            assert_close(lml, dense_lml(kernel, &h, &x, &y), 1e-10, "lml vs dense");
            let gp = Gp::with_hyperparameters(kernel, h, &x, &y, &OutputScaling::None).unwrap();
            assert_close(gp.log_marginal_likelihood(), lml, 1e-12, "model lml");
        }
    }
}

#[test]
fn multi_output_lml_is_sum_over_columns() {
    let (x, y) = toy(11, 2, 3);
    let h = hyp(2);
    let total = log_marginal_likelihood_and_gradient(Kernel::Matern52, &h, &x, &y).unwrap();
    let mut sum = 0.0;
    let mut grad = vec![0.0; 4];
    for c in 0..3 {
        let yc = y.columns(c, 1).into_owned();
        let (l, g) = log_marginal_likelihood_and_gradient(Kernel::Matern52, &h, &x, &yc).unwrap();
        sum += l;
        grad.iter_mut().zip(g).for_each(|(a, b)| *a += b);
    }
    assert_close(total.0, sum, 1e-12, "lml sum");
    for (a, b) in total.1.iter().zip(grad) {
        assert_close(*a, b, 1e-10, "gradient sum");
    }
}

#[test]
fn far_from_data_variance_tends_to_prior() {
    let (x, y) = toy(8, 2, 2);
    for kernel in KERNELS {
        let h = hyp(2);
        let gp = standardized_gp(kernel, h.clone(), &x, &y);
        let pred = gp.predict(&[1e3, -1e3]).unwrap();
        assert_close(pred.latent_variance, h.signal_variance, 1e-12, "far latent");
        let scale = &gp.scaling().scale;
        let prior = gp.prior_variance_per_output();
        for c in 0..2 {
            assert_close(pred.variance[c], prior[c], 1e-12, "far per-output latent");
            assert_close(
                prior[c],
                h.signal_variance * scale[c] * scale[c],
                1e-14,
                "prior units",
            );
            assert_close(
                pred.noisy_variance[c],
                (h.signal_variance + h.noise_variance) * scale[c].powi(2),
                1e-12,
                "far noisy",
            );
            assert_close(
                pred.mean[c],
                gp.scaling().mean[c],
                1e-12,
                "far mean is the scaling mean",
            );
        }
    }
}

#[test]
fn predictions_invariant_to_row_permutation() {
    let (x, y) = toy(10, 3, 2);
    let perm = [3, 7, 0, 9, 1, 5, 2, 8, 6, 4];
    let xp = DMatrix::from_fn(10, 3, |i, k| x[(perm[i], k)]);
    let yp = DMatrix::from_fn(10, 2, |i, c| y[(perm[i], c)]);
    for kernel in KERNELS {
        let a = standardized_gp(kernel, hyp(3), &x, &y);
        let b = Gp::with_hyperparameters(kernel, hyp(3), &xp, &yp, &OutputScaling::Standardize)
            .unwrap();
        assert_close(
            a.log_marginal_likelihood(),
            b.log_marginal_likelihood(),
            1e-12,
            "lml",
        );
        for q in [[0.1, 0.2, 0.3], [-0.8, 0.5, 0.0]] {
            let (pa, pb) = (a.predict(&q).unwrap(), b.predict(&q).unwrap());
            assert_close(pa.latent_variance, pb.latent_variance, 1e-10, "variance");
            for c in 0..2 {
                assert_close(pa.mean[c], pb.mean[c], 1e-10, "mean");
            }
        }
        // Optimised fits agree too (up to the optimiser's tolerance).
        let params = crate::GpParams::new(kernel);
        let (fa, fb) = (params.fit(&x, &y).unwrap(), params.fit(&xp, &yp).unwrap());
        assert_close(
            fa.log_marginal_likelihood(),
            fb.log_marginal_likelihood(),
            1e-6,
            "fitted lml",
        );
        let (pa, pb) = (
            fa.predict(&[0.1, 0.2, 0.3]).unwrap(),
            fb.predict(&[0.1, 0.2, 0.3]).unwrap(),
        );
        assert_close(pa.mean[0], pb.mean[0], 1e-4, "fitted mean");
    }
}

#[test]
fn batch_covariance_matches_pointwise_predictions() {
    let (x, y) = toy(12, 2, 2);
    let q = DMatrix::from_row_slice(4, 2, &[0.0, 0.0, 0.3, -0.2, 5.0, 5.0, 0.31, -0.2]);
    let gp = standardized_gp(Kernel::Matern32, hyp(2), &x, &y);
    let cov = gp.predict_covariance(&q).unwrap();
    let batch = gp.predict_batch(&q).unwrap();
    assert_eq!(cov.n_clipped, 0);
    for (i, p) in batch.iter().enumerate() {
        assert_close(cov.latent[(i, i)], p.latent_variance, 1e-10, "diagonal");
        for c in 0..2 {
            assert_close(cov.mean[(i, c)], p.mean[c], 1e-12, "mean");
            assert_close(
                cov.output_covariance(c, true)[(i, i)],
                p.noisy_variance[c],
                1e-10,
                "noisy",
            );
        }
        for j in 0..4 {
            assert_eq!(cov.latent[(i, j)], cov.latent[(j, i)]);
        }
    }
    // Near-identical queries are strongly correlated, a far one is not.
    let corr =
        |i: usize, j: usize| cov.latent[(i, j)] / (cov.latent[(i, i)] * cov.latent[(j, j)]).sqrt();
    assert!(corr(1, 3) > 0.99);
    assert!(corr(1, 2).abs() < 1e-6);
}

#[test]
fn blocked_batch_prediction_matches_pointwise_on_both_paths() {
    // n = 60 > SMALL_N = 12 uses faer's blocked triangular solve; 300 queries span three blocks.
    for n in [5, 60] {
        let (x, y) = toy(n, 2, 3);
        let gp = standardized_gp(Kernel::Matern52, hyp(2), &x, &y);
        let q = DMatrix::from_fn(300, 2, |i, k| ((i * 3 + k) as f64 * 0.377).sin() * 1.5);
        let batch = gp.predict_batch(&q).unwrap();
        assert_eq!(batch.len(), 300);
        for (i, b) in batch.iter().enumerate() {
            let p = gp.predict(&row(&q, i)).unwrap();
            assert_close(b.latent_variance, p.latent_variance, 1e-10, "variance");
            assert_eq!(b.mean, p.mean);
            assert_eq!(gp.predict_mean(&row(&q, i)).unwrap(), p.mean);
        }
        let (mut mean, mut var) = (vec![0.0; 300 * 3], vec![0.0; 300]);
        assert_eq!(gp.predict_batch_into(&q, &mut mean, &mut var).unwrap(), 0);
        for (i, b) in batch.iter().enumerate() {
            assert_eq!(&mean[i * 3..(i + 1) * 3], b.mean.as_slice());
            assert_eq!(var[i], b.latent_variance);
        }
        let cov = gp.predict_covariance(&q.rows(0, 20).into_owned()).unwrap();
        for (i, b) in batch.iter().take(20).enumerate() {
            assert_close(
                cov.latent[(i, i)],
                b.latent_variance,
                1e-10,
                "covariance diagonal",
            );
        }
    }
}

/// The closed-form leave-one-out residuals equal those of refitting without each sample (same
/// hyperparameters, the same output scaling, i.e. none here).
#[test]
fn loo_residuals_match_refitting_without_each_sample() {
    let (x, y) = toy(6, 2, 2);
    for kernel in KERNELS {
        let h = hyp(2);
        let gp = Gp::with_hyperparameters(kernel, h.clone(), &x, &y, &OutputScaling::None).unwrap();
        let loo = gp.loo_residuals();
        assert_eq!(loo.shape(), (6, 2));
        for i in 0..6 {
            let keep: Vec<usize> = (0..6).filter(|&j| j != i).collect();
            let xs = x.select_rows(&keep);
            let ys = y.select_rows(&keep);
            let without =
                Gp::with_hyperparameters(kernel, h.clone(), &xs, &ys, &OutputScaling::None)
                    .unwrap();
            let pred = without.predict(&row(&x, i)).unwrap();
            for c in 0..2 {
                assert_close(loo[(i, c)], y[(i, c)] - pred.mean[c], 1e-10, "loo residual");
            }
        }
    }
}

#[test]
fn one_output_without_allocation_is_predict_bit_for_bit() {
    let (x, y) = toy(9, 2, 2);
    let gp = standardized_gp(Kernel::SquaredExponential, hyp(2), &x, &y);
    let mut buf = Vec::new();
    for q in [[0.0, 0.0], [0.3, -0.2], [5.0, 5.0]] {
        let p = gp.predict(&q).unwrap();
        let prior = gp.prior_variance_at(&q).unwrap();
        for c in 0..2 {
            let o = gp.predict_output(&q, c, &mut buf).unwrap();
            assert_eq!(o.mean.to_bits(), p.mean[c].to_bits());
            assert_eq!(o.latent_variance.to_bits(), p.latent_variance.to_bits());
            assert_eq!(o.prior_variance.to_bits(), prior.to_bits());
        }
    }
    assert!(gp.predict_output(&[0.0, 0.0], 2, &mut buf).is_err());
    assert!(gp.predict_output(&[0.0], 0, &mut buf).is_err());
    assert!(gp.predict_output(&[f64::NAN, 0.0], 0, &mut buf).is_err());
}
