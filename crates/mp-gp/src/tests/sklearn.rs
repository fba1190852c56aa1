//! Cross-check against scikit-learn's `GaussianProcessRegressor`.
//!
//! Provenance: scikit-learn 1.9.1 (numpy 2.4.6, scipy 1.17.1), installed outside the repository
//! with `pip install --target /tmp/skl scikit-learn`, kernel
//! `C(1.0, (1e-5, 1e5)) * K([1, 1], (1e-5, 1e5)) + WhiteKernel(0.1, (1e-5, 1e5))` with
//! K = `RBF`, `Matern(nu=1.5)`, `Matern(nu=2.5)`; `GaussianProcessRegressor(kernel, alpha=0.0,
//! normalize_y=True)`. LML and gradient from `log_marginal_likelihood(theta, eval_gradient=True)` at
//! `theta = ln [1.3, 0.6, 0.85, 0.04]`; fits with the default `fmin_l_bfgs_b`, `n_restarts_optimizer=0`
//! from `theta0 = ln [1, 1, 1, 0.1]`; `predict([[0.2, 0.1]], return_std=True)` (std includes the
//! white noise). The data below are the script's `X` and `Y`.

use nalgebra::DMatrix;

use super::assert_close;
use crate::{
    GpParams, Hyperparameters, Kernel, OutputScaling, log_marginal_likelihood_and_gradient,
};

fn data() -> (DMatrix<f64>, DMatrix<f64>) {
    let x = DMatrix::from_row_slice(
        8,
        2,
        &[
            0.1, -0.3, 0.7, 0.2, -0.5, 0.9, 0.3, 0.4, -0.8, -0.6, 0.95, -0.85, -0.2, 0.05, 0.55,
            0.75,
        ],
    );
    let y = DMatrix::from_fn(8, 2, |i, c| {
        let (a, b): (f64, f64) = (x[(i, 0)], x[(i, 1)]);
        let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
        if c == 0 {
            (2.0 * a).sin() + b * b
        } else {
            (a - b).cos() + 0.1 * sign
        }
    });
    (x, y)
}

#[test]
fn lml_and_gradient_match_scikit_learn() {
    let (x, y) = data();
    let ys = OutputScaling::Standardize.resolve(&y).unwrap().apply(&y);
    let h = Hyperparameters {
        signal_variance: 1.3,
        length_scales: vec![0.6, 0.85],
        noise_variance: 0.04,
        bias_variance: 0.0,
        slope_variance: 0.0,
    };
    let reference: [(Kernel, f64, [f64; 4]); 3] = [
        (
            Kernel::SquaredExponential,
            -18.587548651996794,
            [
                -0.746557290850451,
                3.5220872349857295,
                0.2549392899358339,
                -0.409053470733435,
            ],
        ),
        (
            Kernel::Matern32,
            -20.307263219238678,
            [
                -1.5837787942680268,
                1.378320766168469,
                1.3645871405677175,
                -0.22924703486207743,
            ],
        ),
        (
            Kernel::Matern52,
            -19.763169495401716,
            [
                -1.4116904658394505,
                2.025761545112862,
                1.3445005968120716,
                -0.27972162692893043,
            ],
        ),
    ];
    for (kernel, lml_ref, grad_ref) in reference {
        let (lml, grad) = log_marginal_likelihood_and_gradient(kernel, &h, &x, &ys).unwrap();
        assert_close(lml, lml_ref, 1e-12, "lml vs scikit-learn");
        for (g, r) in grad.iter().zip(grad_ref) {
            assert_close(*g, r, 1e-10, "gradient vs scikit-learn");
        }
    }
}

#[test]
fn fitted_model_matches_scikit_learn() {
    let (x, y) = data();
    // (kernel, fitted [σ_f², l_1, l_2, σ_ω²], LML, predicted mean, predicted noisy std)
    let reference = [
        (
            Kernel::SquaredExponential,
            [
                2.0817825916263897,
                1.02731463060624,
                0.9961524255448229,
                1e-5,
            ],
            -16.683106981874868,
            [0.3516600864629166, 0.9812554771026025],
            [0.03021542967776103, 0.01759327159165618],
        ),
        (
            Kernel::Matern52,
            [
                2.324533706531676,
                1.3535031823329993,
                1.3352005086138687,
                1e-5,
            ],
            -18.162161237724252,
            [0.3390584119760427, 0.986697535317147],
            [0.08945344948273135, 0.052085270616505946],
        ),
    ];
    for (kernel, hyp_ref, lml_ref, mean_ref, std_ref) in reference {
        let start = Hyperparameters {
            signal_variance: 1.0,
            length_scales: vec![1.0, 1.0],
            noise_variance: 0.1,
            bias_variance: 0.0,
            slope_variance: 0.0,
        };
        let gp = GpParams::new(kernel)
            .initial(start)
            .n_restarts(0)
            .fit(&x, &y)
            .unwrap();
        let h = gp.hyperparameters();
        // The noise ends at its lower bound in both; our tanh bound handling stops just inside it.
        assert!(
            h.noise_variance >= 1e-5 && h.noise_variance < 1.01e-5,
            "noise {}",
            h.noise_variance
        );
        assert_close(h.signal_variance, hyp_ref[0], 1e-3, "signal variance");
        assert_close(h.length_scales[0], hyp_ref[1], 1e-3, "length scale 0");
        assert_close(h.length_scales[1], hyp_ref[2], 1e-3, "length scale 1");
        assert_close(gp.log_marginal_likelihood(), lml_ref, 1e-6, "fitted lml");
        assert!(gp.log_marginal_likelihood() >= lml_ref - 1e-6);
        let p = gp.predict(&[0.2, 0.1]).unwrap();
        for c in 0..2 {
            assert_close(p.mean[c], mean_ref[c], 1e-4, "mean");
            assert_close(p.noisy_variance[c].sqrt(), std_ref[c], 1e-3, "noisy std");
        }
    }
}
