//! The GP experts: one GP per dataset for all of Θ (the paper) or one GP per Θ entry, with
//! per-expert or library-shared hyperparameters, optionally with a linear basis.

use chacha20::ChaCha8Rng;
use mp_gp::{Basis, Gp, GpError, GpParams, HyperPrior, Hyperparameters, OutputScaling, Tuning};
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{FrameworkError, Result};
use crate::params::{GpStructure, HyperMode, LibraryParams, MeanFunction};

/// One expert's GP model of the standardised Θ as a function of the (scaled) task parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Expert {
    /// One GP for all Θ entries: one kernel and one noise variance ([`GpStructure::Joint`]).
    Joint(Box<Gp>),
    /// One single-output GP per Θ entry ([`GpStructure::PerEntry`]).
    PerEntry(Vec<Gp>),
}

/// One expert's prediction at a query, per Θ entry, standardised units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct ExpertOut {
    pub mean: Vec<f64>,
    /// Latent variance (Eq. (11)).
    pub var: Vec<f64>,
    /// The GP's prior variance at the query (σ_f², plus the basis term).
    pub prior: Vec<f64>,
    /// [`Gp::coverage_variance_at`] / σ_f² per entry, in `[0, 1]` (empty unless asked for).
    pub local: Vec<f64>,
    /// σ_f² per entry.
    pub signal: Vec<f64>,
}

impl Expert {
    /// The GPs: one ([`Expert::Joint`]) or one per Θ entry.
    pub fn gps(&self) -> &[Gp] {
        match self {
            Self::Joint(g) => std::slice::from_ref(g.as_ref()),
            Self::PerEntry(g) => g,
        }
    }

    /// Hyperparameters of each GP ([`Expert::gps`]).
    pub fn hyperparameters(&self) -> Vec<&Hyperparameters> {
        self.gps().iter().map(Gp::hyperparameters).collect()
    }

    /// Number of demonstrations it was trained on.
    pub fn n_samples(&self) -> usize {
        self.gps().first().map_or(0, Gp::n_samples)
    }

    /// Summed log marginal likelihood of its GPs (standardised units).
    pub fn log_marginal_likelihood(&self) -> f64 {
        self.gps().iter().map(Gp::log_marginal_likelihood).sum()
    }

    /// Largest jitter added to any of its kernel matrices.
    pub fn jitter(&self) -> f64 {
        self.gps()
            .iter()
            .map(|g| g.report().jitter)
            .fold(0.0, f64::max)
    }

    /// Checks the shape against `p` Θ entries and `d` task inputs (for decoded model files).
    pub(crate) fn check(&self, p: usize, d: usize) -> Result<()> {
        let bad = |reason: String| Err(FrameworkError::Inconsistent { reason });
        match self {
            Self::Joint(g) if g.n_outputs() != p => {
                return bad(format!("joint GP has {} outputs, Θ has {p}", g.n_outputs()));
            }
            Self::PerEntry(g) if g.len() != p || g.iter().any(|g| g.n_outputs() != 1) => {
                return bad(format!("{} per-entry GPs for {p} Θ entries", g.len()));
            }
            _ => {}
        }
        let n = self.n_samples();
        for g in self.gps() {
            if g.n_inputs() != d || g.n_samples() != n {
                return bad(format!(
                    "GP with {} inputs and {} samples, expected {d} and {n}",
                    g.n_inputs(),
                    g.n_samples()
                ));
            }
        }
        Ok(())
    }

    /// Prediction at the scaled query `q` for `p` entries; with `coverage` also
    /// [`ExpertOut::local`] (one small Cholesky per GP).
    pub(crate) fn predict(
        &self,
        q: &[f64],
        p: usize,
        coverage: bool,
    ) -> std::result::Result<ExpertOut, GpError> {
        let mut o = ExpertOut {
            mean: vec![0.0; p],
            var: vec![0.0; p],
            prior: vec![0.0; p],
            local: vec![0.0; p],
            signal: vec![0.0; p],
        };
        self.predict_into(
            q,
            coverage,
            OutMut {
                mean: &mut o.mean,
                var: &mut o.var,
                prior: &mut o.prior,
                local: &mut o.local,
                signal: &mut o.signal,
            },
        )?;
        if !coverage {
            o.local.clear();
        }
        Ok(o)
    }

    /// [`Expert::predict`] into the slices of `out` (each of length `P`); `local` is left
    /// untouched without `coverage`.
    pub(crate) fn predict_into(
        &self,
        q: &[f64],
        coverage: bool,
        out: OutMut<'_>,
    ) -> std::result::Result<(), GpError> {
        // Without a basis the coverage variance is the latent variance (same factor).
        let cover = |g: &Gp, latent: f64, sf: f64| -> std::result::Result<f64, GpError> {
            if g.hyperparameters().has_basis() {
                Ok((g.coverage_variance_at(q)? / sf).clamp(0.0, 1.0))
            } else {
                Ok((latent / sf).clamp(0.0, 1.0))
            }
        };
        let p = out.mean.len();
        let mismatch = |found: usize| GpError::DimensionMismatch {
            what: "Θ entries of an expert",
            expected: p,
            found,
        };
        match self {
            Self::Joint(g) => {
                let pr = g.predict(q)?;
                if pr.mean.len() != p {
                    return Err(mismatch(pr.mean.len()));
                }
                let prior = g.prior_variance_at(q)?;
                let sf = g.hyperparameters().signal_variance;
                out.mean.copy_from_slice(&pr.mean);
                out.var.fill(pr.latent_variance);
                out.prior.fill(prior);
                if coverage {
                    out.local.fill(cover(g, pr.latent_variance, sf)?);
                }
                out.signal.fill(sf);
                Ok(())
            }
            Self::PerEntry(gs) => {
                if gs.len() != p {
                    return Err(mismatch(gs.len()));
                }
                let mut buf = Vec::new();
                for (e, g) in gs.iter().enumerate() {
                    let pr = g.predict_output(q, 0, &mut buf)?;
                    let sf = g.hyperparameters().signal_variance;
                    out.mean[e] = pr.mean;
                    out.var[e] = pr.latent_variance;
                    out.prior[e] = pr.prior_variance;
                    if coverage {
                        out.local[e] = cover(g, pr.latent_variance, sf)?;
                    }
                    out.signal[e] = sf;
                }
                Ok(())
            }
        }
    }
}

/// Where [`Expert::predict_into`] writes: one slice of `P` entries per output of [`ExpertOut`].
pub(crate) struct OutMut<'a> {
    pub mean: &'a mut [f64],
    pub var: &'a mut [f64],
    pub prior: &'a mut [f64],
    pub local: &'a mut [f64],
    pub signal: &'a mut [f64],
}

/// The hyperparameters shared by the whole library ([`HyperMode::Shared`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) enum SharedHyper {
    Joint(Hyperparameters),
    PerEntry(Vec<Hyperparameters>),
}

/// Fits experts under the library's policy.
pub(crate) struct Fitter<'a> {
    pub params: &'a LibraryParams,
    /// Length-scale bounds per (scaled) task dimension.
    pub bounds: &'a [(f64, f64)],
}

impl Fitter<'_> {
    fn basis(&self) -> Basis {
        match self.params.mean {
            MeanFunction::Zero => Basis::None,
            MeanFunction::Linear => Basis::Linear {
                bias: Tuning::Fixed(self.params.basis_variance),
                slope: Tuning::Fixed(self.params.basis_variance),
            },
        }
    }

    /// The optimising GP policy: σ_f² fixed to the common prior (per-expert mode) or optimised
    /// (shared mode); standardised Θ as outputs (no further scaling).
    fn optimising(&self, seed: u64) -> GpParams {
        let g = &self.params.gp;
        let opt = |(lower, upper): (f64, f64)| Tuning::Optimised { lower, upper };
        let signal = match self.params.hyper_mode {
            HyperMode::PerExpert => Tuning::Fixed(self.params.prior_variance),
            HyperMode::Shared => opt(g.signal_bounds),
        };
        GpParams::new(g.kernel)
            .signal_variance(signal)
            .length_scales(self.bounds.iter().copied().map(opt).collect())
            .noise_variance(opt(g.noise_bounds))
            .basis(self.basis())
            .output_scaling(OutputScaling::None)
            .n_restarts(g.n_restarts)
            .max_iters(g.max_iters)
            .seed(seed)
    }

    fn fixed(&self, hyp: &Hyperparameters) -> GpParams {
        GpParams::fixed(self.params.gp.kernel, hyp).output_scaling(OutputScaling::None)
    }

    /// The library-shared hyperparameters ([`HyperMode::Shared`], fitted on the seeded subset
    /// of [`LibraryParams::max_shared_fit_experts`] datasets), or `None` in per-expert mode.
    ///
    /// The last `residual_len` entries of Θ are the path residual's weights: with the pooled
    /// prior they take the pooled hyperparameters as they are, without a fit of their own
    /// (see [`GpSettings::pooled_prior_sd`](crate::GpSettings::pooled_prior_sd)).
    pub fn fit_shared(
        &self,
        xs: &[DMatrix<f64>],
        ys: &[DMatrix<f64>],
        residual_len: usize,
    ) -> Result<Option<SharedHyper>> {
        let p = ys.first().map_or(0, DMatrix::ncols);
        let seed = self.params.seed;
        if self.params.hyper_mode == HyperMode::PerExpert {
            return Ok(None);
        }
        let subset = self.shared_subset(xs.len());
        Ok(Some(match self.params.gp_structure {
            GpStructure::Joint => {
                let pairs: Vec<_> = subset.iter().map(|&k| (&xs[k], &ys[k])).collect();
                let gps = self
                    .optimising(seed)
                    .fit_shared(&pairs)
                    .map_err(|source| FrameworkError::Gp { expert: 0, source })?;
                SharedHyper::Joint(gps[0].hyperparameters().clone())
            }
            GpStructure::PerEntry => {
                let pairs: Vec<_> = subset.iter().map(|&k| (&xs[k], &ys[k])).collect();
                let pooled = self.pooled_prior(&pairs)?;
                let first_residual = p.saturating_sub(residual_len);
                let hyps = (0..p)
                    .into_par_iter()
                    .map(|e| {
                        if e >= first_residual
                            && let Some((pooled, _)) = &pooled
                        {
                            return Ok(pooled.clone());
                        }
                        let cols: Vec<DMatrix<f64>> =
                            subset.iter().map(|&k| column(&ys[k], e)).collect();
                        let pairs: Vec<_> = subset
                            .iter()
                            .zip(&cols)
                            .map(|(&k, c)| (&xs[k], c))
                            .collect();
                        let mut params = self.optimising(seed.wrapping_add(e as u64));
                        if let Some((start, prior)) = &pooled {
                            params = params
                                .initial(start.clone())
                                .hyper_prior(Some(prior.clone()));
                        }
                        params
                            .fit_shared(&pairs)
                            .map(|g| g[0].hyperparameters().clone())
                            .map_err(|source| FrameworkError::Gp { expert: 0, source })
                    })
                    .collect::<Result<Vec<_>>>()?;
                SharedHyper::PerEntry(hyps)
            }
        }))
    }

    /// The pooled hyperparameters of [`GpSettings::pooled_prior_sd`](crate::GpSettings::pooled_prior_sd):
    /// one kernel fitted to every Θ entry of `pairs` at once, returned as the per-entry fits'
    /// starting point and the centre of their prior; `None` when the setting is 0.
    fn pooled_prior(
        &self,
        pairs: &[(&DMatrix<f64>, &DMatrix<f64>)],
    ) -> Result<Option<(Hyperparameters, HyperPrior)>> {
        let tau = self.params.gp.pooled_prior_sd;
        if tau == 0.0 {
            return Ok(None);
        }
        // One start, from mp-gp's data-driven guess: the pooled evidence sums over every entry
        // and is far better determined than any one entry's. Restarts cost ~5 ms of the 12 × 4
        // library's training and did not help: without them clustered 4.46 → 4.36 mm, outside
        // 9.10 → 8.92, the rest within 1 % (docs/results.md, issue 20, third round).
        let gps = self
            .optimising(self.params.seed)
            .n_restarts(0)
            .fit_shared(pairs)
            .map_err(|source| FrameworkError::Gp { expert: 0, source })?;
        let pooled = gps[0].hyperparameters().clone();
        let prior = HyperPrior {
            log_mean: pooled.to_log(),
            log_sd: tau,
        };
        Ok(Some((pooled, prior)))
    }

    /// Fits one expert: with the shared hyperparameters (no optimisation) or its own.
    pub fn fit_one(
        &self,
        shared: Option<&SharedHyper>,
        k: usize,
        x: &DMatrix<f64>,
        y: &DMatrix<f64>,
    ) -> Result<Expert> {
        let err = |source| FrameworkError::Gp { expert: k, source };
        let seed = self.params.seed.wrapping_add(k as u64);
        Ok(match (shared, self.params.gp_structure) {
            (Some(SharedHyper::Joint(h)), _) => {
                Expert::Joint(Box::new(self.fixed(h).fit(x, y).map_err(err)?))
            }
            (Some(SharedHyper::PerEntry(hs)), _) => Expert::PerEntry(
                hs.iter()
                    .enumerate()
                    .map(|(e, h)| self.fixed(h).fit(x, &column(y, e)))
                    .collect::<std::result::Result<_, _>>()
                    .map_err(err)?,
            ),
            (None, GpStructure::Joint) => {
                Expert::Joint(Box::new(self.optimising(seed).fit(x, y).map_err(err)?))
            }
            (None, GpStructure::PerEntry) => Expert::PerEntry(
                (0..y.ncols())
                    .map(|e| {
                        self.optimising(seed.wrapping_mul(31).wrapping_add(e as u64))
                            .fit(x, &column(y, e))
                    })
                    .collect::<std::result::Result<_, _>>()
                    .map_err(err)?,
            ),
        })
    }

    /// The datasets used for the shared fit: all, or a seeded subset of
    /// [`LibraryParams::max_shared_fit_experts`], in increasing order.
    fn shared_subset(&self, m: usize) -> Vec<usize> {
        let max = self.params.max_shared_fit_experts.max(1);
        let mut idx: Vec<usize> = (0..m).collect();
        if m > max {
            idx.shuffle(&mut ChaCha8Rng::seed_from_u64(self.params.seed ^ 0x5eed));
            idx.truncate(max);
            idx.sort_unstable();
        }
        idx
    }
}

/// Column `e` of `y` as an `n × 1` matrix.
fn column(y: &DMatrix<f64>, e: usize) -> DMatrix<f64> {
    y.columns(e, 1).into_owned()
}
