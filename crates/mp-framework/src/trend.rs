//! The library-wide linear trend of Θ in the task (issue 20): a ridge regression of the
//! standardised Θ on `[1, Q]` over *every* demonstration of the library, its ridge chosen by
//! leave-one-demonstration-out (closed form, the hat matrix), subtracted before the experts are
//! fitted and added back after fusion. The experts then model what the library-wide trend leaves,
//! locally; BCM's prior becomes "the library's trend" instead of "the library's mean".
//!
//! Why: an expert's own linear basis is fitted to its own few demonstrations (4–6), so its slope
//! is noisy, and far from them it extrapolates that noise; one trend over all demonstrations
//! (what contextual ProMP regresses, for its weights) is far better determined, and the
//! leave-one-out ridge turns it off where the task explains nothing (a single weakly varying
//! dataset).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Ridge values tried by [`LibraryTrend::fit`] (the intercept is never penalised); the last, infinite,
/// is "no trend" (the intercept alone).
pub const RIDGE_GRID: [f64; 12] = [
    1e-4,
    1e-3,
    1e-2,
    0.03,
    0.1,
    0.3,
    1.0,
    3.0,
    10.0,
    30.0,
    100.0,
    f64::INFINITY,
];

/// A linear map `z(Q) = [1, Q] · coef` from the scaled task to the standardised Θ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LibraryTrend {
    /// `(d + 1) × p`: the intercept row, then one row per task dimension.
    #[serde(with = "mp_gmm::serde_matrix::one")]
    pub coef: DMatrix<f64>,
    /// The ridge that leave-one-out chose.
    pub ridge: f64,
    /// Leave-one-out mean squared error (standardised units, per entry) at that ridge.
    pub loo_mse: f64,
    /// The same without a trend (intercept only), for comparison.
    pub loo_mse_flat: f64,
}

impl LibraryTrend {
    /// Fits the trend on the stacked `xs` (scaled tasks, one matrix per dataset) and `ys`
    /// (standardised Θ); `None` with fewer than `d + 3` demonstrations.
    pub fn fit(xs: &[DMatrix<f64>], ys: &[DMatrix<f64>]) -> Option<Self> {
        let n: usize = xs.iter().map(DMatrix::nrows).sum();
        let d = xs.first()?.ncols();
        let p = ys.first()?.ncols();
        if n < d + 3 || p == 0 {
            return None;
        }
        let mut x = DMatrix::zeros(n, d + 1);
        let mut y = DMatrix::zeros(n, p);
        let mut r = 0;
        for (xk, yk) in xs.iter().zip(ys) {
            for i in 0..xk.nrows() {
                x[(r, 0)] = 1.0;
                for j in 0..d {
                    x[(r, j + 1)] = xk[(i, j)];
                }
                for e in 0..p {
                    y[(r, e)] = yk[(i, e)];
                }
                r += 1;
            }
        }
        let xtx = x.transpose() * &x;
        let xty = x.transpose() * &y;
        let mut best: Option<(f64, f64, DMatrix<f64>)> = None;
        let mut flat = f64::NAN;
        for &lambda in &RIDGE_GRID {
            let (coef, hat_diag) = if lambda.is_infinite() {
                // Intercept only: the column means; H_ii = 1/n.
                let mut c = DMatrix::zeros(d + 1, p);
                for e in 0..p {
                    c[(0, e)] = y.column(e).mean();
                }
                (c, DVector::from_element(n, 1.0 / n as f64))
            } else {
                let mut a = xtx.clone();
                for j in 1..=d {
                    a[(j, j)] += lambda;
                }
                let Some(chol) = a.cholesky() else {
                    continue;
                };
                let coef = chol.solve(&xty);
                let ax = chol.solve(&x.transpose()); // (d+1) × n
                let h = DVector::from_fn(n, |i, _| x.row(i).dot(&ax.column(i).transpose()));
                (coef, h)
            };
            let resid = &y - &x * &coef;
            let mut sse = 0.0;
            for i in 0..n {
                let den = (1.0 - hat_diag[i]).max(1e-9);
                for e in 0..p {
                    sse += (resid[(i, e)] / den).powi(2);
                }
            }
            let mse = sse / (n * p) as f64;
            if lambda.is_infinite() {
                flat = mse;
            }
            if best.as_ref().is_none_or(|b| mse < b.0) {
                best = Some((mse, lambda, coef));
            }
        }
        let (loo_mse, ridge, coef) = best?;
        Some(Self {
            coef,
            ridge,
            loo_mse,
            loo_mse_flat: flat,
        })
    }

    /// The trend at the scaled task `q` (length `d`).
    pub fn at(&self, q: &[f64]) -> Vec<f64> {
        let p = self.coef.ncols();
        (0..p)
            .map(|e| {
                self.coef[(0, e)]
                    + q.iter()
                        .enumerate()
                        .map(|(j, v)| v * self.coef[(j + 1, e)])
                        .sum::<f64>()
            })
            .collect()
    }

    /// `y[i] −= trend(x[i])` for every row.
    pub fn subtract(&self, x: &DMatrix<f64>, y: &mut DMatrix<f64>) {
        for i in 0..x.nrows() {
            let q: Vec<f64> = x.row(i).iter().copied().collect();
            for (e, v) in self.at(&q).into_iter().enumerate() {
                y[(i, e)] -= v;
            }
        }
    }
}
