//! Refitting a mixture's regression terms so that GMR reproduces the data it was fitted to.
//!
//! EM maximises the joint likelihood of `[t, x]`; GMR then reads the mixture as a regression
//! `x̂(t) = Σ_k h_k(t) (μ_k^O + A_k (t − μ_k^I))`, which EM never looked at: with few
//! components the retrieved path misses the data, most visibly at the ends of a movement (a
//! 3-component GMM of an approach-and-insert demonstration ends millimetres from the hole). The
//! retrieved mean is *linear* in the components' output means `μ_k^O` and regression matrices
//! `A_k = Σ_k^OI (Σ_k^I)⁻¹` once the responsibilities `h_k` are fixed (they depend only on the
//! weights and the input marginals), so the terms that minimise the retrieval error are one
//! small least-squares problem; anchors (e.g. the last sample) are met exactly as equality
//! constraints. Weights and input marginals stay as EM left them, so `h_k` does not change; a
//! new `A_k` is written back with the *same* conditional covariance `Σ̂_k`
//! (`Σ^OI = A Σ^I`, `Σ^O = Σ̂_k + A Σ^I Aᵀ`), which keeps every covariance SPD by construction.

use nalgebra::{DMatrix, DVector};

use super::Gmr;
use crate::error::{GmmError, Result};
use crate::gaussian::Gaussian;
use crate::gmm::Gmm;
use crate::linalg;

/// Ridge on the changes, relative to each unknown's diagonal of `HᵀH`: a term that no sample
/// informs keeps EM's value instead of an undetermined one.
const RIDGE: f64 = 1e-8;

/// Which regression terms [`Gmr::refit`] re-estimates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RefitTerms {
    /// The output means `μ_k^O` only (slopes and covariances stay EM's).
    Means,
    /// The output means and the regression matrices `A_k` (the conditional covariances stay
    /// EM's).
    MeansAndSlopes,
}

impl Gmr {
    /// The mixture whose GMR retrieval has the least squared error over the rows of `data`
    /// (`N × D`, the mixture's own columns), subject to retrieving the rows listed in `anchors`
    /// exactly, changing only the terms `terms` names. Weights and input marginals (hence the
    /// responsibilities) and the conditional covariances are this GMR's.
    ///
    /// Solves the KKT system of the constrained least-squares problem by SVD (a tiny ridge keeps
    /// terms no sample informs at EM's values; anchors that cannot all be met, e.g. two anchors
    /// selecting the same single component's mean alone, are met in the least-squares sense).
    ///
    /// ```
    /// use mp_gmm::{GmmParams, Init, RefitTerms};
    /// use nalgebra::DMatrix;
    /// // A decelerating 1-D approach x = 1 − (1 − t)², t in [0, 1].
    /// let data = DMatrix::from_fn(101, 2, |i, j| {
    ///     let t = i as f64 / 100.0;
    ///     if j == 0 { t } else { 1.0 - (1.0 - t).powi(2) }
    /// });
    /// let gmm = GmmParams::new(2).init(Init::TimeBins { dim: 0 }).fit(&data)?.into_parts().0;
    /// let refit = gmm.gmr(&[0])?.refit(&data, &[100], RefitTerms::MeansAndSlopes)?;
    /// let end = refit.gmr(&[0])?.predict(&[1.0])?.mean[0];
    /// assert!((end - 1.0).abs() < 1e-9); // the anchor is met exactly
    /// # Ok::<(), mp_gmm::GmmError>(())
    /// ```
    ///
    /// # Errors
    /// [`GmmError::DimMismatch`] if `data` has the wrong width, [`GmmError::EmptyData`],
    /// [`GmmError::NonFinite`], [`GmmError::BadParam`] for an anchor out of range,
    /// [`GmmError::NotSpd`] if a rebuilt covariance fails its check through round-off.
    pub fn refit(&self, data: &DMatrix<f64>, anchors: &[usize], terms: RefitTerms) -> Result<Gmm> {
        let (n, d) = data.shape();
        if d != self.gmm.dim() {
            return Err(GmmError::DimMismatch {
                what: "refit data columns vs mixture dimension",
                expected: self.gmm.dim(),
                got: d,
            });
        }
        linalg::check_samples(data, "refit data")?;
        if let Some(&a) = anchors.iter().find(|&&a| a >= n) {
            return Err(GmmError::BadParam {
                name: "anchor",
                value: a as f64,
                reason: "row index beyond the data",
            });
        }
        let (k, o, di) = (self.k, self.dout, self.di);
        let per = match terms {
            RefitTerms::Means => 1,
            RefitTerms::MeansAndSlopes => 1 + di,
        };
        let p = k * per;
        // H (N×P): h_k and h_k (t − μ_k^I) per component; R (N×O): residuals of the retrieval.
        // Both from batched calls: the responsibilities of the input marginal (Eq. (2)) and the
        // retrieval of every row.
        let inputs = DMatrix::from_fn(n, di, |i, j| data[(i, self.input_dims[j])]);
        let resp = self
            .gmm
            .marginal(&self.input_dims)?
            .responsibilities(&inputs)?;
        // Row-major queries: the column-major storage of the transpose.
        let flat = inputs.transpose();
        let mut retrieved = super::GmrBatch::default();
        self.predict_batch_into(flat.as_slice(), &mut retrieved)?;
        let means = retrieved.means_row_major();
        let mut h = DMatrix::zeros(n, p);
        let mut r = DMatrix::zeros(n, o);
        for i in 0..n {
            for c in 0..k {
                let hc = resp[(i, c)];
                h[(i, c * per)] = hc;
                for j in 1..per {
                    h[(i, c * per + j)] = hc * (inputs[(i, j - 1)] - self.mu_in[c * di + j - 1]);
                }
            }
            for (j, &c) in self.output_dims.iter().enumerate() {
                r[(i, j)] = data[(i, c)] - means[i * o + j];
            }
        }
        let m = anchors.len();
        let hth = h.transpose() * &h;
        let floor = RIDGE * (hth.trace() / p as f64).max(f64::MIN_POSITIVE);
        let mut kkt = DMatrix::zeros(p + m, p + m);
        kkt.view_mut((0, 0), (p, p)).copy_from(&hth);
        for c in 0..p {
            kkt[(c, c)] += RIDGE * hth[(c, c)] + floor;
        }
        let mut rhs = DMatrix::zeros(p + m, o);
        rhs.view_mut((0, 0), (p, o))
            .copy_from(&(h.transpose() * &r));
        for (a, &row) in anchors.iter().enumerate() {
            for c in 0..p {
                kkt[(p + a, c)] = h[(row, c)];
                kkt[(c, p + a)] = h[(row, c)];
            }
            for j in 0..o {
                rhs[(p + a, j)] = r[(row, j)];
            }
        }
        let scale = kkt.amax().max(f64::MIN_POSITIVE);
        let delta = kkt
            .svd(true, true)
            .solve(&rhs, 1e-13 * scale)
            .map_err(|reason| GmmError::BadParam {
                name: "refit system",
                value: f64::NAN,
                reason,
            })?;
        let comps = self
            .gmm
            .components()
            .iter()
            .zip(&self.conditionals)
            .enumerate()
            .map(|(c, (g, cond))| {
                let mut mean: DVector<f64> = g.mean().clone();
                for (j, &dim) in self.output_dims.iter().enumerate() {
                    mean[dim] += delta[(c * per, j)];
                }
                if per == 1 {
                    return Gaussian::new(mean, g.cov().clone());
                }
                // A' = A + ΔA (O×I); Σ^OI = A' Σ^I, Σ^O = Σ̂ + A' Σ^I A'ᵀ.
                let mut a = cond.regression_matrix().clone();
                for j in 0..o {
                    for l in 0..di {
                        a[(j, l)] += delta[(c * per + 1 + l, j)];
                    }
                }
                let s_in = cond.input_marginal().cov();
                let s_oi = &a * s_in;
                let mut s_oo = cond.cov() + &s_oi * a.transpose();
                s_oo = (&s_oo + s_oo.transpose()) * 0.5;
                let mut cov = g.cov().clone();
                for (x, &ox) in self.output_dims.iter().enumerate() {
                    for (y, &oy) in self.output_dims.iter().enumerate() {
                        cov[(ox, oy)] = s_oo[(x, y)];
                    }
                    for (l, &il) in self.input_dims.iter().enumerate() {
                        cov[(ox, il)] = s_oi[(x, l)];
                        cov[(il, ox)] = s_oi[(x, l)];
                    }
                }
                Gaussian::new(mean, cov)
            })
            .collect::<Result<Vec<_>>>()?;
        Gmm::new(self.gmm.weights().to_vec(), comps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{GmmParams, Init};

    /// `x = (1 − (1 − t)², sin 3t)` on `t ∈ [0, 1]`: a decelerating approach and a wave.
    fn path(n: usize) -> DMatrix<f64> {
        DMatrix::from_fn(n, 3, |i, j| {
            let t = i as f64 / (n - 1) as f64;
            match j {
                0 => t,
                1 => 1.0 - (1.0 - t).powi(2),
                _ => (3.0 * t).sin(),
            }
        })
    }

    fn em(data: &DMatrix<f64>, k: usize) -> Gmm {
        let mut g = GmmParams::new(k)
            .init(Init::TimeBins { dim: 0 })
            .fit(data)
            .unwrap()
            .into_parts()
            .0;
        g.sort_components_by(0).unwrap();
        g
    }

    /// Squared retrieval error of `gmm` over `data`, and the retrieval at each row.
    fn sse(gmm: &Gmm, data: &DMatrix<f64>) -> (f64, Vec<DVector<f64>>) {
        let gmr = gmm.gmr(&[0]).unwrap();
        let mut s = 0.0;
        let mut out = Vec::new();
        for i in 0..data.nrows() {
            let p = gmr.predict(&[data[(i, 0)]]).unwrap();
            for j in 0..p.mean.len() {
                s += (data[(i, j + 1)] - p.mean[j]).powi(2);
            }
            out.push(p.mean);
        }
        (s, out)
    }

    #[test]
    fn anchors_are_met_exactly_and_least_squares_beats_em() {
        let data = path(121);
        for k in 1..=5 {
            let g = em(&data, k);
            let gmr = g.gmr(&[0]).unwrap();
            let (e0, _) = sse(&g, &data);
            for terms in [RefitTerms::Means, RefitTerms::MeansAndSlopes] {
                let free = gmr.refit(&data, &[], terms).unwrap();
                let (e1, _) = sse(&free, &data);
                assert!(e1 <= e0 * (1.0 + 1e-9), "K={k} {terms:?}: {e1} > EM {e0}");
                let end = gmr.refit(&data, &[120], terms).unwrap();
                let (e2, at) = sse(&end, &data);
                let miss = (&at[120] - data.fixed_view::<1, 2>(120, 1).transpose()).amax();
                assert!(miss < 1e-9, "K={k} {terms:?}: end missed by {miss}");
                assert!(
                    e2 >= e1 * (1.0 - 1e-9),
                    "a constraint cannot lower the optimum"
                );
                if k >= 2 {
                    let both = gmr.refit(&data, &[0, 120], terms).unwrap();
                    let (_, at) = sse(&both, &data);
                    let miss0 = (&at[0] - data.fixed_view::<1, 2>(0, 1).transpose()).amax();
                    assert!(miss0 < 1e-9, "K={k} {terms:?}: start missed by {miss0}");
                }
            }
            // Slopes add freedom: never worse than means alone.
            let (em_means, _) = sse(&gmr.refit(&data, &[], RefitTerms::Means).unwrap(), &data);
            let (em_slopes, _) = sse(
                &gmr.refit(&data, &[], RefitTerms::MeansAndSlopes).unwrap(),
                &data,
            );
            assert!(em_slopes <= em_means * (1.0 + 1e-9), "K={k}");
        }
    }

    #[test]
    fn the_error_is_the_closed_form_one_for_one_component() {
        // One component: GMR is a straight line; least squares of means and slopes is the
        // ordinary regression line of x on t, whatever EM found.
        let data = path(51);
        let g = em(&data, 1);
        let fit = g
            .gmr(&[0])
            .unwrap()
            .refit(&data, &[], RefitTerms::MeansAndSlopes)
            .unwrap();
        let t = data.column(0);
        let (tm, n) = (t.mean(), t.len() as f64);
        let stt: f64 = t.iter().map(|v| (v - tm).powi(2)).sum();
        for j in 1..3 {
            let x = data.column(j);
            let xm = x.mean();
            let stx: f64 = t
                .iter()
                .zip(x.iter())
                .map(|(a, b)| (a - tm) * (b - xm))
                .sum();
            let slope = stx / stt;
            let gmr = fit.gmr(&[0]).unwrap();
            for q in [0.0, 0.3, 1.0] {
                let want = xm + slope * (q - tm);
                let got = gmr.predict(&[q]).unwrap().mean[j - 1];
                assert!((got - want).abs() < 1e-9, "dim {j} at {q}: {got} vs {want}");
            }
        }
        assert!(n > 0.0);
    }

    #[test]
    fn responsibilities_and_conditional_covariances_are_kept() {
        let data = path(90);
        let g = em(&data, 4);
        let gmr = g.gmr(&[0]).unwrap();
        let fit = gmr.refit(&data, &[89], RefitTerms::MeansAndSlopes).unwrap();
        let new = fit.gmr(&[0]).unwrap();
        for q in [0.0, 0.21, 0.5, 0.77, 1.0] {
            let (a, b) = (gmr.predict(&[q]).unwrap(), new.predict(&[q]).unwrap());
            for (x, y) in a.h.iter().zip(&b.h) {
                assert!((x - y).abs() < 1e-12);
            }
            for (x, y) in a.covs.iter().zip(&b.covs) {
                assert!((x - y).amax() < 1e-10 * (1.0 + x.amax()));
            }
        }
        assert_eq!(fit.weights(), g.weights());
        // Means only: covariances untouched bit for bit.
        let means = gmr.refit(&data, &[89], RefitTerms::Means).unwrap();
        for (a, b) in means.components().iter().zip(g.components()) {
            assert_eq!(a.cov(), b.cov());
            assert_eq!(a.mean()[0], b.mean()[0]);
        }
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        let data = path(30);
        let gmr = em(&data, 2).gmr(&[0]).unwrap();
        let narrow = data.columns(0, 2).into_owned();
        assert!(matches!(
            gmr.refit(&narrow, &[], RefitTerms::Means),
            Err(GmmError::DimMismatch { .. })
        ));
        assert!(matches!(
            gmr.refit(&data, &[30], RefitTerms::Means),
            Err(GmmError::BadParam { name: "anchor", .. })
        ));
        let mut nan = data.clone();
        nan[(3, 2)] = f64::NAN;
        assert!(matches!(
            gmr.refit(&nan, &[], RefitTerms::MeansAndSlopes),
            Err(GmmError::NonFinite { row: 3, col: 2, .. })
        ));
        assert!(matches!(
            gmr.refit(&DMatrix::zeros(0, 3), &[], RefitTerms::Means),
            Err(GmmError::EmptyData { .. })
        ));
    }
}
