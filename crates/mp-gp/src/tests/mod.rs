//! Unit tests of mp-gp: closed forms, a dense reference, finite differences, invariants, errors.

mod analytic;
mod basis;
mod errors;
mod fit;
mod gradient;
mod hyper_prior;
mod large;
mod properties;
mod sklearn;

use nalgebra::DMatrix;

use crate::{Hyperparameters, Kernel};

pub(crate) const KERNELS: [Kernel; 3] = [
    Kernel::SquaredExponential,
    Kernel::Matern32,
    Kernel::Matern52,
];

/// Deterministic, well-spread inputs (n × d) and smooth outputs (n × p) without an RNG.
pub(crate) fn toy(n: usize, d: usize, p: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let x = DMatrix::from_fn(n, d, |i, k| {
        ((i * (2 * k + 3) + k) as f64 * 0.618_033_988_75).fract() * 2.0 - 1.0
    });
    let y = DMatrix::from_fn(n, p, |i, c| {
        let s: f64 = x
            .row(i)
            .iter()
            .enumerate()
            .map(|(k, v)| ((k + c + 1) as f64 * v).sin())
            .sum();
        s + 0.3 * c as f64 + 0.01 * ((i * 7 + c) as f64).cos()
    });
    (x, y)
}

pub(crate) fn hyp(d: usize) -> Hyperparameters {
    Hyperparameters {
        signal_variance: 1.3,
        length_scales: (0..d).map(|k| 0.6 + 0.25 * k as f64).collect(),
        noise_variance: 0.04,
        bias_variance: 0.0,
        slope_variance: 0.0,
    }
}

/// Kernel value written out independently of the crate's implementation.
pub(crate) fn reference_kernel(kernel: Kernel, h: &Hyperparameters, a: &[f64], b: &[f64]) -> f64 {
    let r2: f64 = a
        .iter()
        .zip(b)
        .zip(&h.length_scales)
        .map(|((x, y), l)| ((x - y) / l).powi(2))
        .sum();
    let r = r2.sqrt();
    h.signal_variance
        * match kernel {
            Kernel::SquaredExponential => (-0.5 * r2).exp(),
            Kernel::Matern32 => (1.0 + 3f64.sqrt() * r) * (-(3f64.sqrt()) * r).exp(),
            Kernel::Matern52 => {
                (1.0 + 5f64.sqrt() * r + 5.0 * r2 / 3.0) * (-(5f64.sqrt()) * r).exp()
            }
        }
}

/// A GP at given hyperparameters with standardised outputs.
pub(crate) fn standardized_gp(
    kernel: Kernel,
    h: Hyperparameters,
    x: &DMatrix<f64>,
    y: &DMatrix<f64>,
) -> crate::Gp {
    crate::Gp::with_hyperparameters(kernel, h, x, y, &crate::OutputScaling::Standardize).unwrap()
}

pub(crate) fn row(m: &DMatrix<f64>, i: usize) -> Vec<f64> {
    m.row(i).iter().copied().collect()
}

pub(crate) fn assert_close(a: f64, b: f64, rel: f64, what: &str) {
    let tol = rel * a.abs().max(b.abs()).max(1.0);
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tol {tol})");
}
