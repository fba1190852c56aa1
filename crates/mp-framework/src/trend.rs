//! The library-wide linear trend of Θ in the task (issue 20): a ridge regression of the
//! standardised Θ on `[1, Q]` over *every* demonstration of the library, its ridge chosen by
//! leave-one-demonstration-out (closed form, the hat matrix) on the mixture's entries
//! ([`LibraryTrend::fit_selecting`]; an orientation's entries get their own, chosen on their
//! means: [`LibraryTrend::refit_group`]), subtracted before the experts are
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

/// Leave-one-out errors within this relative margin of the smallest count as equal when the
/// trend's ridge is chosen, and the least regularised of them is taken ([`pick_ridge`]).
///
/// On a library whose Θ the task explains well the leave-one-out curve is flat over decades
/// of the grid (the clustered library of docs/results.md: 0.583 at 1e-4, 0.579 at 1 and at 3,
/// with a standard error of 0.043), and the exact minimum is decided in the fourth digit.
/// Every ridge shrinks the slopes, and a prediction for a task frame outside the demonstrated
/// ones pays for the shrinkage in proportion to its distance, which leave-one-out (always
/// inside) does not see; so a near-tie goes to the smaller ridge. Measured on every scenario
/// of the harness at 0.1 %, 0.2 %, 0.3 %, 0.5 % and 1 % (issue 20, sixth round): the smallest
/// margin moves three libraries' choices and no figure the wrong way; from 0.5 % on, the
/// nutplates and the clustered library get worse.
pub const RIDGE_TIE: f64 = 1e-3;

/// The index of the chosen ridge among a grid ordered from the least to the most regularised,
/// given each ridge's leave-one-out error `mse` and its standard error `se`: with `one_se`,
/// the most regularised ridge at or after the minimum whose error is within one standard
/// error of the minimum (Hastie, Tibshirani & Friedman §7.10); without, the least regularised
/// whose error is within [`RIDGE_TIE`] of the minimum. `None` for an empty grid.
pub fn pick_ridge(mse: &[f64], se: &[f64], one_se: bool) -> Option<usize> {
    let (i_min, &min) = mse.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    Some(if one_se {
        let bound = min + se.get(i_min).copied().unwrap_or(0.0);
        (i_min..mse.len())
            .rev()
            .find(|&i| mse[i] <= bound)
            .unwrap_or(i_min)
    } else {
        let bound = min * (1.0 + RIDGE_TIE);
        (0..mse.len()).find(|&i| mse[i] <= bound).unwrap_or(i_min)
    })
}

/// A linear map `z(Q) = [1, Q] · coef` from the scaled task to the standardised Θ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LibraryTrend {
    /// `(d + 1) × p`: the intercept row, then one row per task dimension.
    #[serde(with = "mp_gmm::serde_matrix::one")]
    pub coef: DMatrix<f64>,
    /// The ridge that leave-one-out chose; `None`: no trend (the intercept alone, an infinite
    /// ridge), also when there were too few demonstrations to choose. An orientation's entries
    /// may have their own, folded into `coef` ([`LibraryTrend::refit_group`]).
    pub ridge: Option<f64>,
    /// Leave-one-out mean squared error (standardised units, per entry of those the ridge was
    /// chosen on) at that ridge (0 when nothing was chosen).
    pub loo_mse: f64,
    /// The same without a trend (intercept only), for comparison (0 when nothing was chosen).
    pub loo_mse_flat: f64,
}

impl LibraryTrend {
    /// Fits the trend on the stacked `xs` (scaled tasks, one matrix per dataset) and `ys`
    /// (standardised Θ); `None` with fewer than `d + 3` demonstrations. The ridge with the
    /// smallest leave-one-out error (averaged over the outputs, which steadies the choice; a
    /// near-tie within 0.1 %, `RIDGE_TIE`, goes to the smaller ridge).
    pub fn fit(xs: &[DMatrix<f64>], ys: &[DMatrix<f64>]) -> Option<Self> {
        let p = ys.first()?.ncols();
        Self::fit_with(xs, ys, false, p)
    }

    /// As [`LibraryTrend::fit`], with the ridge chosen by the leave-one-out error of the first
    /// `select` outputs only (all of them with `select ≥ p`) and applied to every output.
    ///
    /// The framework selects on the mixture's entries and leaves out the path residual's
    /// weights ([`LibraryParams::path_residual`](crate::LibraryParams::path_residual)): they
    /// are many (30 per output dimension), mostly small detail that the task does not predict,
    /// and averaged in they outvote the mixture and choose a ridge too large for it. With them
    /// the choice depended on the number of RBFs: at 30 the nutplates with orientation chose
    /// 10 instead of 1–3 and doubled their error (docs/results.md, issue 20, fourth round).
    pub fn fit_selecting(xs: &[DMatrix<f64>], ys: &[DMatrix<f64>], select: usize) -> Option<Self> {
        Self::fit_with(xs, ys, false, select)
    }

    /// As [`LibraryTrend::fit_selecting`]; with `one_se`, the most regularised ridge whose
    /// leave-one-out error is within one standard error of the smallest (the
    /// one-standard-error rule, Hastie, Tibshirani & Friedman §7.10): for a single output,
    /// where the minimum over the grid is itself noisy and "no trend" is the simpler model.
    pub fn fit_with(
        xs: &[DMatrix<f64>],
        ys: &[DMatrix<f64>],
        one_se: bool,
        select: usize,
    ) -> Option<Self> {
        let p = ys.first()?.ncols();
        let cols: Vec<usize> = (0..select.min(p)).collect();
        Self::fit_on(xs, ys, one_se, &cols)
    }

    /// As [`LibraryTrend::fit_with`], with the ridge chosen on the outputs `cols` (indices below
    /// the number of outputs) and applied to every output.
    pub fn fit_on(
        xs: &[DMatrix<f64>],
        ys: &[DMatrix<f64>],
        one_se: bool,
        cols: &[usize],
    ) -> Option<Self> {
        let n: usize = xs.iter().map(DMatrix::nrows).sum();
        let d = xs.first()?.ncols();
        let p = ys.first()?.ncols();
        if n < d + 3 || cols.is_empty() || cols.iter().any(|&c| c >= p) {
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
        // Per ridge: the coefficients, the LOO mean squared error and its standard error over
        // the demonstrations.
        let mut fits: Vec<(f64, f64, f64, DMatrix<f64>)> = Vec::with_capacity(RIDGE_GRID.len());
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
            let per_demo: Vec<f64> = (0..n)
                .map(|i| {
                    let den = (1.0 - hat_diag[i]).max(1e-9);
                    cols.iter()
                        .map(|&e| (resid[(i, e)] / den).powi(2))
                        .sum::<f64>()
                        / cols.len() as f64
                })
                .collect();
            let mse = per_demo.iter().sum::<f64>() / n as f64;
            let var = per_demo.iter().map(|v| (v - mse).powi(2)).sum::<f64>() / (n - 1) as f64;
            let se = (var / n as f64).sqrt();
            if lambda.is_infinite() {
                flat = mse;
            }
            fits.push((lambda, mse, se, coef));
        }
        let mse: Vec<f64> = fits.iter().map(|f| f.1).collect();
        let se: Vec<f64> = fits.iter().map(|f| f.2).collect();
        let pick = pick_ridge(&mse, &se, one_se)?;
        let (ridge, loo_mse, _, coef) = fits.swap_remove(pick);
        Some(Self {
            coef,
            ridge: ridge.is_finite().then_some(ridge),
            loo_mse,
            loo_mse_flat: flat,
        })
    }

    /// Refits the outputs `apply` with their own ridge, chosen by leave-one-out on the outputs
    /// `select` alone (as [`LibraryTrend::fit_on`]); the other outputs, `ridge` and the
    /// leave-one-out figures stay as they are. Returns the group's ridge (`Some(None)`: the
    /// intercept alone), or `None` when there were too few demonstrations to choose or an index
    /// is out of range, and then nothing changes.
    ///
    /// The framework gives the orientation's entries their own ridge, chosen on their means:
    /// their covariance entries are mostly noise in the task and pull a shared choice up, and
    /// the positions' choice is not the orientation's (docs/results.md, issue 21, fifth round).
    pub fn refit_group(
        &mut self,
        xs: &[DMatrix<f64>],
        ys: &[DMatrix<f64>],
        select: &[usize],
        apply: &[usize],
    ) -> Option<Option<f64>> {
        if apply.iter().any(|&c| c >= self.coef.ncols()) {
            return None;
        }
        let group = Self::fit_on(xs, ys, false, select)?;
        for &c in apply {
            self.coef.set_column(c, &group.coef.column(c));
        }
        Some(group.ridge)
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

/// The duration model of [`TimeAxis::Phase`](crate::TimeAxis::Phase): the demonstrations' mean
/// start time and their log duration as a trend in the scaled task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Mean start time `t₀` of the demonstrations.
    pub t0: f64,
    /// `ln(t_end − t₀)` as a trend in the scaled task (one output).
    pub log_duration: LibraryTrend,
    /// The shortest and the longest demonstrated duration: a predicted duration is clamped
    /// into them. A trend fitted on a handful of demonstrations extrapolates its noise; on LASA
    /// (six demonstrations per fold) one fold's trend predicted a duration outside every
    /// demonstration's and cost that shape 1.2 mm RMS (docs/results.md, issue 20, third round).
    pub duration_range: (f64, f64),
}

impl Timing {
    /// Fits the duration model: `xs` the scaled tasks per dataset, `durations` and `starts` per
    /// dataset and demonstration (durations > 0); the ridge by the one-standard-error rule (one
    /// output: [`LibraryTrend::fit_with`]). With too few demonstrations for a trend, the mean log
    /// duration.
    ///
    /// A chosen trend is then shrunk towards the mean log duration by its leave-one-out gain
    /// `1 − LOO / LOO without a trend` (in [0, 1]; shrinkage by the cross-validated share of
    /// explained variance, after Copas 1983 and van Houwelingen & le Cessie 1990): a slope that
    /// leave-one-out finds in a handful of demonstrations is partly their noise. On LASA (six
    /// demonstrations per fold, one often much faster than the rest) the unshrunk trend cost five
    /// shapes up to 1 mm RMS on their own time stamps; shrunk, the mean over 12 shapes is 4.295
    /// instead of 4.399 mm, and the one shape whose duration follows its start keeps most of
    /// its gain (docs/results.md, issue 20, fourth round).
    pub fn fit(xs: &[DMatrix<f64>], durations: &[Vec<f64>], starts: &[f64]) -> Self {
        let ys: Vec<DMatrix<f64>> = durations
            .iter()
            .map(|d| DMatrix::from_fn(d.len(), 1, |i, _| d[i].ln()))
            .collect();
        let mut all = durations.iter().flatten();
        let first = all.next().copied();
        let all_equal = all.all(|&d| Some(d) == first);
        // Equal durations (every demonstration on [0, 1], say): exactly that duration, so that
        // phase changes nothing, not even in the last bit.
        let fitted = if all_equal {
            None
        } else {
            LibraryTrend::fit_with(xs, &ys, true, 1)
        };
        let n_all: usize = ys.iter().map(DMatrix::len).sum();
        // One running sum in demonstration order, the same as the flat fallback's before the
        // shrink (its durations unchanged to the bit).
        let mean_log = ys.iter().flat_map(|y| y.iter().copied()).sum::<f64>() / n_all.max(1) as f64;
        let log_duration = fitted.map(|t| shrunk(t, mean_log)).unwrap_or_else(|| {
            let d = xs.first().map_or(0, DMatrix::ncols);
            let mut coef = DMatrix::zeros(d + 1, 1);
            coef[(0, 0)] = mean_log;
            LibraryTrend {
                coef,
                ridge: None,
                loo_mse: 0.0,
                loo_mse_flat: 0.0,
            }
        });
        let t0 = starts.iter().sum::<f64>() / starts.len().max(1) as f64;
        let (lo, hi) = durations
            .iter()
            .flatten()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &d| {
                (lo.min(d), hi.max(d))
            });
        Self {
            t0,
            log_duration,
            duration_range: (lo, hi),
        }
    }

    /// The predicted duration at the scaled task `q`, within [`Timing::duration_range`].
    /// `q` is the task as the library scales it; the trend's slopes are already shrunk
    /// ([`Timing::fit`]).
    pub fn duration(&self, q: &[f64]) -> f64 {
        let (lo, hi) = self.duration_range;
        let d = self.log_duration.at(q)[0].exp();
        if lo <= hi { d.clamp(lo, hi) } else { d }
    }
}

/// `t` shrunk towards `mean` by its leave-one-out gain (see [`Timing::fit`]): the slopes scaled
/// by the gain, the intercept moved so that the trend at the tasks' mean moves towards `mean`
/// by the same factor. A flat fit is returned as it is.
fn shrunk(mut t: LibraryTrend, mean: f64) -> LibraryTrend {
    if t.ridge.is_none() || t.loo_mse_flat.is_nan() || t.loo_mse_flat <= 0.0 {
        return t;
    }
    let gain = (1.0 - t.loo_mse / t.loo_mse_flat).clamp(0.0, 1.0);
    for e in 0..t.coef.ncols() {
        t.coef[(0, e)] = gain * t.coef[(0, e)] + (1.0 - gain) * mean;
        for j in 1..t.coef.nrows() {
            t.coef[(j, e)] *= gain;
        }
    }
    t
}
