//! A mixture on a given partition of the input: the M-step with fixed input responsibilities.
//!
//! Demonstrations encoded one by one get one EM each, and EM places the components' time
//! windows differently in every demonstration, so the entries of Θ move with the partition as
//! well as with the task. [`Gmm::on_partition`] takes the input marginal (weights, input means
//! and covariances) as given and estimates only the rest: per component, the
//! responsibility-weighted mean of the outputs and their weighted linear regression on the
//! inputs, i.e. the maximum-likelihood M-step when the responsibilities are the partition's
//! `h_k(t)`. Every demonstration encoded on one partition has the same `h_k(t)`, so its
//! retrieved path is linear in its Θ and averaging Θ averages paths.

use nalgebra::{DMatrix, DVector};

use crate::error::{GmmError, Result};
use crate::gaussian::Gaussian;
use crate::gmm::Gmm;
use crate::linalg;

/// A component whose responsibilities sum to less than this over the data has no samples to
/// estimate its outputs from.
const MIN_MASS: f64 = 1e-8;

impl Gmm {
    /// The mixture over all columns of `data` (`N × D`) with `partition`'s weights and input
    /// marginals (`partition` is a mixture over the columns `input_dims`, in that order) and, per
    /// component, the output mean, regression matrix and conditional covariance that maximise
    /// the likelihood under the partition's responsibilities `h_k(t_i)` (weighted least squares
    /// of the outputs on the inputs; `reg_covar` is added to the conditional covariance's
    /// diagonal).
    ///
    /// The joint component is rebuilt from its conditional form, `Σ^OI = A Σ^I`,
    /// `Σ^O = Σ̂ + A Σ^I Aᵀ`, so it is SPD by construction, and GMR of the result retrieves, per
    /// component, that weighted regression line.
    ///
    /// ```
    /// use mp_gmm::{Gaussian, Gmm};
    /// use nalgebra::{DMatrix, DVector};
    /// // Two time windows, shared by every demonstration encoded on them.
    /// let window = |m: f64| Gaussian::new(DVector::from_vec(vec![m]), DMatrix::from_element(1, 1, 0.04));
    /// let partition = Gmm::new(vec![0.5, 0.5], vec![window(0.25)?, window(0.75)?])?;
    /// let data = DMatrix::from_fn(51, 2, |i, j| {
    ///     let t = i as f64 / 50.0;
    ///     if j == 0 { t } else { 3.0 * t - 1.0 }
    /// });
    /// let gmm = Gmm::on_partition(&partition, &data, &[0], 1e-9)?;
    /// // A straight line is every component's regression line: retrieved exactly.
    /// let x = gmm.gmr(&[0])?.predict(&[0.4])?.mean[0];
    /// assert!((x - 0.2).abs() < 1e-9);
    /// # Ok::<(), mp_gmm::GmmError>(())
    /// ```
    ///
    /// # Errors
    /// [`GmmError::DimMismatch`] if `partition`'s dimension is not `input_dims.len()`,
    /// [`GmmError::BadDims`] for an input column out of range or repeated, or no output column,
    /// [`GmmError::EmptyData`], [`GmmError::NonFinite`], [`GmmError::BadParam`] for a negative
    /// or non-finite `reg_covar` or a component no sample falls in, [`GmmError::NotSpd`] if a
    /// covariance fails its check.
    pub fn on_partition(
        partition: &Gmm,
        data: &DMatrix<f64>,
        input_dims: &[usize],
        reg_covar: f64,
    ) -> Result<Gmm> {
        let (n, d) = data.shape();
        let di = input_dims.len();
        if partition.dim() != di {
            return Err(GmmError::DimMismatch {
                what: "partition dimension vs input columns",
                expected: di,
                got: partition.dim(),
            });
        }
        let mut seen = vec![false; d];
        for &c in input_dims {
            if c >= d || seen[c] {
                return Err(GmmError::BadDims {
                    dims: input_dims.to_vec(),
                    dim: d,
                    reason: "input column out of range or repeated",
                });
            }
            seen[c] = true;
        }
        let output_dims: Vec<usize> = (0..d).filter(|&c| !seen[c]).collect();
        let o = output_dims.len();
        if o == 0 {
            return Err(GmmError::BadDims {
                dims: input_dims.to_vec(),
                dim: d,
                reason: "no output column left",
            });
        }
        linalg::check_samples(data, "partition data")?;
        if !(reg_covar.is_finite() && reg_covar >= 0.0) {
            return Err(GmmError::BadParam {
                name: "reg_covar",
                value: reg_covar,
                reason: "must be finite and non-negative",
            });
        }
        let inputs = linalg::select_mat(data, &(0..n).collect::<Vec<_>>(), input_dims);
        let outputs = linalg::select_mat(data, &(0..n).collect::<Vec<_>>(), &output_dims);
        let resp = partition.responsibilities(&inputs)?;
        let mut components = Vec::with_capacity(partition.n_components());
        for (k, window) in partition.components().iter().enumerate() {
            let w = resp.column(k);
            let mass: f64 = w.sum();
            if mass < MIN_MASS {
                return Err(GmmError::BadParam {
                    name: "partition",
                    value: k as f64,
                    reason: "a component's responsibilities vanish on the data",
                });
            }
            let t_bar = inputs.tr_mul(&w) / mass;
            let x_bar = outputs.tr_mul(&w) / mass;
            // Centred inputs and outputs, and the inputs weighted row by row: whole-matrix
            // products, no per-sample allocation.
            let tc = DMatrix::from_fn(n, di, |i, j| inputs[(i, j)] - t_bar[j]);
            let xc = DMatrix::from_fn(n, o, |i, j| outputs[(i, j)] - x_bar[j]);
            let tw = DMatrix::from_fn(n, di, |i, j| w[i] * tc[(i, j)]);
            let stt = tw.tr_mul(&tc) / mass;
            let sxt = xc.tr_mul(&tw) / mass;
            // A = S_xt S_tt⁻¹ by a solve: S_tt A ᵀ = S_xtᵀ; a tiny ridge keeps a window that
            // sees a single input value (S_tt = 0) at slope zero instead of undetermined.
            let ridge = 1e-12 * (stt.trace() / di as f64).max(f64::MIN_POSITIVE);
            let mut reg = stt.clone();
            for c in 0..di {
                reg[(c, c)] += ridge;
            }
            let pivot = reg[(0, 0)];
            let a = reg
                .cholesky()
                .ok_or(GmmError::NotSpd {
                    component: Some(k),
                    pivot: 0,
                    min_pivot: pivot,
                })?
                .solve(&sxt.transpose())
                .transpose();
            let r = xc - &tc * a.transpose();
            let rw = DMatrix::from_fn(n, o, |i, j| w[i] * r[(i, j)]);
            let mut cond = rw.tr_mul(&r) / mass;
            linalg::symmetrise(&mut cond);
            for c in 0..o {
                cond[(c, c)] += reg_covar;
            }
            let mu_i = window.mean();
            let sigma_i = window.cov();
            let mu_o = &x_bar + &a * (mu_i - &t_bar);
            let s_oi = &a * sigma_i;
            let mut s_oo = cond + &s_oi * a.transpose();
            linalg::symmetrise(&mut s_oo);
            let mut mean = DVector::zeros(d);
            let mut cov = DMatrix::zeros(d, d);
            for (p, &c) in input_dims.iter().enumerate() {
                mean[c] = mu_i[p];
                for (q, &c2) in input_dims.iter().enumerate() {
                    cov[(c, c2)] = sigma_i[(p, q)];
                }
            }
            for (p, &c) in output_dims.iter().enumerate() {
                mean[c] = mu_o[p];
                for (q, &c2) in output_dims.iter().enumerate() {
                    cov[(c, c2)] = s_oo[(p, q)];
                }
                for (q, &c2) in input_dims.iter().enumerate() {
                    cov[(c, c2)] = s_oi[(p, q)];
                    cov[(c2, c)] = s_oi[(p, q)];
                }
            }
            components.push(Gaussian::new(mean, cov).map_err(|e| match e {
                GmmError::NotSpd {
                    pivot, min_pivot, ..
                } => GmmError::NotSpd {
                    component: Some(k),
                    pivot,
                    min_pivot,
                },
                other => other,
            })?);
        }
        Ok(Gmm::from_parts(partition.weights().to_vec(), components))
    }

    /// The average of `mixtures`' marginals over `dims`, component by component (weights, means
    /// and covariances averaged at equal index; the mixtures must have the same number of
    /// components in a consistent order, e.g. sorted by time): a partition shared by all of them
    /// for [`Gmm::on_partition`].
    ///
    /// # Errors
    /// [`GmmError::EmptyData`] for no mixtures, [`GmmError::DimMismatch`] if the component
    /// counts differ, [`GmmError::BadDims`] for `dims` out of range.
    pub fn mean_marginal(mixtures: &[&Gmm], dims: &[usize]) -> Result<Gmm> {
        let first = mixtures.first().ok_or(GmmError::EmptyData {
            n_samples: 0,
            dim: dims.len(),
        })?;
        let k = first.n_components();
        let m = mixtures.len() as f64;
        let mut weights = vec![0.0; k];
        let mut means = vec![DVector::zeros(dims.len()); k];
        let mut covs = vec![DMatrix::zeros(dims.len(), dims.len()); k];
        for g in mixtures {
            if g.n_components() != k {
                return Err(GmmError::DimMismatch {
                    what: "components of the mixtures sharing a partition",
                    expected: k,
                    got: g.n_components(),
                });
            }
            let marg = g.marginal(dims)?;
            for (c, comp) in marg.components().iter().enumerate() {
                weights[c] += marg.weights()[c] / m;
                means[c] += comp.mean() / m;
                covs[c] += comp.cov() / m;
            }
        }
        let sum: f64 = weights.iter().sum();
        let components = means
            .into_iter()
            .zip(covs)
            .map(|(mu, mut s)| {
                linalg::symmetrise(&mut s);
                Gaussian::new(mu, s)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Gmm::from_parts(
            weights.into_iter().map(|w| w / sum).collect(),
            components,
        ))
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{DMatrix, DVector};

    use crate::{Gaussian, Gmm, GmmError, GmmParams, Init};

    fn window(m: f64, v: f64) -> Gaussian {
        Gaussian::new(DVector::from_vec(vec![m]), DMatrix::from_element(1, 1, v)).unwrap()
    }

    fn curve(n: usize) -> DMatrix<f64> {
        DMatrix::from_fn(n, 3, |i, j| {
            let t = i as f64 / (n - 1) as f64;
            match j {
                0 => t,
                1 => (3.0 * t).sin(),
                _ => t * t - 0.5 * t,
            }
        })
    }

    /// With EM's own input marginals as the partition, the result is EM's fixed point: one
    /// M-step with responsibilities from the time marginal differs from EM's (those use the
    /// joint), so compare against the closed-form weighted regression instead.
    #[test]
    fn each_component_is_the_weighted_regression_line() {
        let data = curve(80);
        let partition =
            Gmm::new(vec![0.3, 0.7], vec![window(0.2, 0.02), window(0.7, 0.05)]).unwrap();
        let g = Gmm::on_partition(&partition, &data, &[0], 0.0).unwrap();
        let resp = partition
            .responsibilities(&data.columns(0, 1).into_owned())
            .unwrap();
        for k in 0..2 {
            // Weighted normal equations of x = b + a t, solved independently.
            let (mut s0, mut s1, mut s2) = (0.0, 0.0, 0.0);
            let (mut y0, mut y1) = (0.0, 0.0);
            for i in 0..80 {
                let (w, t, x) = (resp[(i, k)], data[(i, 0)], data[(i, 1)]);
                s0 += w;
                s1 += w * t;
                s2 += w * t * t;
                y0 += w * x;
                y1 += w * t * x;
            }
            let a = (s0 * y1 - s1 * y0) / (s0 * s2 - s1 * s1);
            let b = (y0 - a * s1) / s0;
            let c = &g.components()[k];
            let slope = c.cov()[(1, 0)] / c.cov()[(0, 0)];
            assert!((slope - a).abs() < 1e-10, "slope {slope} vs {a}");
            let mu_t = c.mean()[0];
            assert!((c.mean()[1] - (b + a * mu_t)).abs() < 1e-10);
            assert_eq!(mu_t, partition.components()[k].mean()[0]);
            assert_eq!(c.cov()[(0, 0)], partition.components()[k].cov()[(0, 0)]);
        }
        assert_eq!(g.weights(), partition.weights());
    }

    #[test]
    fn a_straight_line_is_retrieved_exactly_and_covariances_are_spd() {
        let data = DMatrix::from_fn(40, 3, |i, j| {
            let t = i as f64 / 39.0;
            [t, 2.0 - t, 0.5 * t][j]
        });
        let partition = Gmm::new(
            vec![0.2, 0.5, 0.3],
            vec![window(0.1, 0.01), window(0.5, 0.03), window(0.9, 0.01)],
        )
        .unwrap();
        let g = Gmm::on_partition(&partition, &data, &[0], 1e-9).unwrap();
        let gmr = g.gmr(&[0]).unwrap();
        for i in 0..40 {
            let p = gmr.predict(&[data[(i, 0)]]).unwrap();
            assert!((p.mean[0] - data[(i, 1)]).abs() < 1e-8);
            assert!((p.mean[1] - data[(i, 2)]).abs() < 1e-8);
        }
        for c in g.components() {
            assert!(c.cov().clone().cholesky().is_some());
        }
    }

    #[test]
    fn mixtures_on_one_partition_share_their_responsibilities() {
        let a = curve(60);
        let mut b = curve(60);
        b.column_mut(1).add_scalar_mut(0.3);
        let fit = |d: &DMatrix<f64>| {
            let mut g = GmmParams::new(3)
                .init(Init::TimeBins { dim: 0 })
                .fit(d)
                .unwrap()
                .into_gmm();
            g.sort_components_by(0).unwrap();
            g
        };
        let (ga, gb) = (fit(&a), fit(&b));
        let shared = Gmm::mean_marginal(&[&ga, &gb], &[0]).unwrap();
        let (pa, pb) = (
            Gmm::on_partition(&shared, &a, &[0], 1e-9).unwrap(),
            Gmm::on_partition(&shared, &b, &[0], 1e-9).unwrap(),
        );
        let t = a.columns(0, 1).into_owned();
        let ra = pa.marginal(&[0]).unwrap().responsibilities(&t).unwrap();
        let rb = pb.marginal(&[0]).unwrap().responsibilities(&t).unwrap();
        assert!((ra - rb).amax() < 1e-15);
        // b is a shifted by 0.3 in one output: so are its output means, nothing else.
        for (ca, cb) in pa.components().iter().zip(pb.components()) {
            assert!((cb.mean()[1] - ca.mean()[1] - 0.3).abs() < 1e-10);
            assert!((cb.mean()[2] - ca.mean()[2]).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let data = curve(20);
        let p = Gmm::new(vec![1.0], vec![window(0.5, 0.1)]).unwrap();
        assert!(matches!(
            Gmm::on_partition(&p, &data, &[0, 1], 0.0),
            Err(GmmError::DimMismatch { .. })
        ));
        assert!(matches!(
            Gmm::on_partition(&p, &data, &[5], 0.0),
            Err(GmmError::BadDims { .. })
        ));
        assert!(matches!(
            Gmm::on_partition(&p, &data, &[0], -1.0),
            Err(GmmError::BadParam { .. })
        ));
        let mut nan = data.clone();
        nan[(3, 2)] = f64::NAN;
        assert!(matches!(
            Gmm::on_partition(&p, &nan, &[0], 0.0),
            Err(GmmError::NonFinite { .. })
        ));
        // A window a hundred standard deviations beyond the data has no samples.
        let far = Gmm::new(vec![0.5, 0.5], vec![window(0.5, 0.1), window(50.0, 1e-4)]).unwrap();
        assert!(matches!(
            Gmm::on_partition(&far, &data, &[0], 0.0),
            Err(GmmError::BadParam { .. })
        ));
        assert!(matches!(
            Gmm::mean_marginal(&[], &[0]),
            Err(GmmError::EmptyData { .. })
        ));
    }
}
