//! Gaussian mixture regression (Sect. 3.1, Eqs. (1)–(3)).

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{GmmError, Result};
use crate::gaussian::Conditional;
use crate::gmm::Gmm;
use crate::linalg::{self, LN_2PI, exp_nonpos};

/// Queries per rayon task in [`Gmr::predict_batch`] (outputs are written to disjoint slices,
/// so results do not depend on the thread count).
const BATCH_CHUNK: usize = 1024;

/// Default number of queries from which a batch runs on rayon.
const BATCH_PARALLEL_THRESHOLD: usize = 4096;

/// How GMR moment-matches the conditional mixture into one Gaussian.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum GmrCovariance {
    /// The law of total covariance, `Σ̂ = Σ_k h_k (Σ̂_k + (ξ̂_k − ξ̂)(ξ̂_k − ξ̂)ᵀ)`: the exact
    /// covariance of the mixture (1). Default.
    #[default]
    Exact,
    /// The paper's Eq. (3), `Σ̂ = Σ_k h_k² Σ̂_k`: ignores the spread of the component means and
    /// is smaller than the exact covariance.
    Paper,
}

/// A GMM conditioned on input dims `I`: `p(ξ_O | ξ_I) = Σ_k h_k(ξ_I) N(ξ̂_k(ξ_I), Σ̂_k)`
/// (Eqs. (1)–(2)), with everything that does not depend on the query precomputed per
/// component: the input marginal's Cholesky factor and log-normaliser, the regression matrix
/// `Σ_OI Σ_I⁻¹`, the offset and the conditional covariance.
///
/// Cost per query `O(K (|I|² + |O|²))`, no allocation in the batch path.
///
/// ```
/// use mp_gmm::{Gaussian, Gmm};
/// use nalgebra::{dmatrix, dvector};
/// // One component: GMR is the exact Gaussian conditional.
/// let g = Gaussian::new(dvector![0.0, 1.0], dmatrix![1.0, 0.5; 0.5, 2.0])?;
/// let gmr = Gmm::new(vec![1.0], vec![g])?.gmr(&[0])?;
/// let p = gmr.predict(&[2.0])?;
/// assert!((p.mean[0] - 2.0).abs() < 1e-14); // 1 + 0.5 · 2
/// assert!((p.cov[(0, 0)] - 1.75).abs() < 1e-14); // 2 − 0.5²
/// # Ok::<(), mp_gmm::GmmError>(())
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GmrParts", into = "GmrParts")]
pub struct Gmr {
    gmm: Gmm,
    covariance: GmrCovariance,
    parallel_threshold: usize,
    conditionals: Vec<Conditional>,
    input_dims: Vec<usize>,
    output_dims: Vec<usize>,
    k: usize,
    di: usize,
    dout: usize,
    /// `K×|I|` input means.
    mu_in: Vec<f64>,
    /// `K×|I|×|I|` row-major lower factors of `Σ_I`.
    chol_in: Vec<f64>,
    /// `K×|I|` reciprocals of their diagonals.
    inv_diag_in: Vec<f64>,
    /// `K` constants `ln π_k − ½ |I| ln 2π − ½ ln|Σ_I,k|`.
    log_c: Vec<f64>,
    /// `K×|O|×|I|` row-major regression matrices.
    reg: Vec<f64>,
    /// `K×|O|` offsets `μ_O − A μ_I`.
    offset: Vec<f64>,
    /// `K×|O|×|O|` row-major conditional covariances.
    ccov: Vec<f64>,
}

/// Serialised form of a [`Gmr`]: the mixture and the conditioning; the rest is recomputed.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct GmrParts {
    gmm: Gmm,
    input_dims: Vec<usize>,
    covariance: GmrCovariance,
    parallel_threshold: usize,
}

impl TryFrom<GmrParts> for Gmr {
    type Error = GmmError;
    fn try_from(p: GmrParts) -> Result<Self> {
        Ok(Gmr::new(p.gmm, &p.input_dims)?
            .with_covariance(p.covariance)
            .with_parallel_threshold(p.parallel_threshold))
    }
}

impl From<Gmr> for GmrParts {
    fn from(g: Gmr) -> Self {
        GmrParts {
            gmm: g.gmm,
            input_dims: g.input_dims,
            covariance: g.covariance,
            parallel_threshold: g.parallel_threshold,
        }
    }
}

/// One GMR prediction: the conditional mixture and its moment-matched Gaussian.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct GmrPrediction {
    /// `ξ̂ = Σ_k h_k ξ̂_k` (Eq. (3)).
    pub mean: DVector<f64>,
    /// The moment-matched covariance ([`GmrCovariance`] says which).
    pub cov: DMatrix<f64>,
    /// Responsibilities `h_k` of Eq. (2) (computed in log space, sum to one; a component with
    /// `h_k < e^-60 ≈ 8.8e-27 · max_j h_j` is reported as exactly 0).
    pub h: Vec<f64>,
    /// Per-component conditional means `ξ̂_k`.
    pub means: Vec<DVector<f64>>,
    /// Per-component conditional covariances `Σ̂_k` (independent of the query).
    pub covs: Vec<DMatrix<f64>>,
}

/// Predictions for a batch of queries, stored row-major: query `i`'s mean is
/// `means[i·|O| .. (i+1)·|O|]`, its covariance `covs[i·|O|² .. (i+1)·|O|²]` (row-major).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GmrBatch {
    n_queries: usize,
    output_dim: usize,
    means: Vec<f64>,
    covs: Vec<f64>,
}

impl GmrBatch {
    /// Number of queries.
    pub fn len(&self) -> usize {
        self.n_queries
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.n_queries == 0
    }

    /// Output dimension `|O|`.
    pub fn output_dim(&self) -> usize {
        self.output_dim
    }

    /// Mean of query `i`.
    ///
    /// # Panics
    /// If `i >= len()`.
    pub fn mean(&self, i: usize) -> DVector<f64> {
        let o = self.output_dim;
        DVector::from_column_slice(&self.means[i * o..(i + 1) * o])
    }

    /// Covariance of query `i`.
    ///
    /// # Panics
    /// If `i >= len()`.
    pub fn cov(&self, i: usize) -> DMatrix<f64> {
        let o = self.output_dim;
        DMatrix::from_row_slice(o, o, &self.covs[i * o * o..(i + 1) * o * o])
    }

    /// All means, `N×|O|` (rows are queries).
    pub fn means_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.n_queries, self.output_dim, &self.means)
    }

    /// All means, row-major.
    pub fn means_row_major(&self) -> &[f64] {
        &self.means
    }

    /// All covariances, query after query, each row-major.
    pub fn covs_row_major(&self) -> &[f64] {
        &self.covs
    }

    fn resize(&mut self, n: usize, o: usize) {
        self.n_queries = n;
        self.output_dim = o;
        self.means.resize(n * o, 0.0);
        self.covs.resize(n * o * o, 0.0);
    }
}

impl Gmr {
    /// Conditions `gmm` on `input_dims` (outputs: the other dims, increasing), with the
    /// default [`GmrCovariance::Exact`]. Same as [`Gmm::gmr`].
    ///
    /// # Errors
    /// [`GmmError::BadDims`] for an invalid input list, [`GmmError::NotSpd`] (with the
    /// component) if a conditional covariance is not SPD through round-off.
    pub fn new(gmm: Gmm, input_dims: &[usize]) -> Result<Self> {
        let (k, d) = (gmm.n_components(), gmm.dim());
        crate::gaussian::check_dims(input_dims, d, true)?;
        let conditionals = gmm
            .components()
            .iter()
            .enumerate()
            .map(|(c, g)| Conditional::new(g, input_dims, Some(c)))
            .collect::<Result<Vec<_>>>()?;
        let di = input_dims.len();
        let dout = d - di;
        let (mut mu_in, mut chol_in, mut inv_diag_in) = (Vec::new(), Vec::new(), Vec::new());
        let (mut log_c, mut reg, mut offset, mut ccov) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (w, c) in gmm.weights().iter().zip(&conditionals) {
            let inp = c.input_marginal();
            mu_in.extend_from_slice(inp.mean().as_slice());
            let l = inp.chol_row_major();
            chol_in.extend_from_slice(l);
            inv_diag_in.extend((0..di).map(|i| 1.0 / l[i * di + i]));
            log_c.push(w.ln() - 0.5 * di as f64 * LN_2PI - linalg::half_log_det(l, di));
            reg.extend(linalg::to_row_major(c.regression_matrix()));
            offset.extend_from_slice(c.offset().as_slice());
            ccov.extend(linalg::to_row_major(c.cov()));
        }
        let s = Gmr {
            gmm,
            covariance: GmrCovariance::Exact,
            parallel_threshold: BATCH_PARALLEL_THRESHOLD,
            input_dims: input_dims.to_vec(),
            output_dims: conditionals[0].output_dims().to_vec(),
            conditionals,
            k,
            di,
            dout,
            mu_in,
            chol_in,
            inv_diag_in,
            log_c,
            reg,
            offset,
            ccov,
        };
        Ok(s)
    }

    /// Chooses how the covariance is moment-matched.
    pub fn with_covariance(mut self, covariance: GmrCovariance) -> Self {
        self.covariance = covariance;
        self
    }

    /// Batches of at least `n` queries run on rayon (default 4096); results do not depend on
    /// it (every query is computed alone and written to its own slot).
    pub fn with_parallel_threshold(mut self, n: usize) -> Self {
        self.parallel_threshold = n;
        self
    }

    /// The covariance mode.
    pub fn covariance_mode(&self) -> GmrCovariance {
        self.covariance
    }

    /// The conditioned mixture.
    pub fn gmm(&self) -> &Gmm {
        &self.gmm
    }

    /// Per-component conditionals (regression matrices, conditional covariances).
    pub fn conditionals(&self) -> &[Conditional] {
        &self.conditionals
    }

    /// The input dims `I`.
    pub fn input_dims(&self) -> &[usize] {
        &self.input_dims
    }

    /// The output dims `O`.
    pub fn output_dims(&self) -> &[usize] {
        &self.output_dims
    }

    fn check_query(&self, x: &[f64], row: usize) -> Result<()> {
        if let Some((i, v)) = linalg::first_non_finite_slice(x) {
            return Err(GmmError::NonFinite {
                what: "query",
                row,
                col: i,
                value: v,
            });
        }
        Ok(())
    }

    /// The conditional mixture and its moment-matched Gaussian at one input `x_in`
    /// (Eqs. (1)–(3)).
    ///
    /// # Errors
    /// [`GmmError::DimMismatch`] if `x_in.len() != |I|`, [`GmmError::NonFinite`] for NaN/inf.
    pub fn predict(&self, x_in: &[f64]) -> Result<GmrPrediction> {
        if x_in.len() != self.di {
            return Err(GmmError::DimMismatch {
                what: "GMR query length vs input dims",
                expected: self.di,
                got: x_in.len(),
            });
        }
        self.check_query(x_in, 0)?;
        let (k, o) = (self.k, self.dout);
        let mut b = BlockScratch::new(k, o, self.di, 1);
        let mut mean = vec![0.0; o];
        let mut cov = vec![0.0; o * o];
        self.block_soa::<0, 0>(x_in, &mut mean, &mut cov, &mut b);
        check_result(&mean, &cov)?;
        // Components skipped as negligible (see `LN_H_NEGLIGIBLE`) have h = 0; their ξ̂_k is
        // still reported.
        let mut h = vec![0.0; k];
        for &c in &b.active {
            h[c] = b.h[c];
        }
        let means = (0..k).map(|c| self.conditionals[c].mean_at(x_in)).collect();
        let covs = self.conditionals.iter().map(|c| c.cov().clone()).collect();
        Ok(GmrPrediction {
            mean: DVector::from_vec(mean),
            cov: DMatrix::from_row_slice(o, o, &cov),
            h,
            means,
            covs,
        })
    }

    /// Mean and covariance for every row of `inputs` (`N×|I|`, rows are queries).
    ///
    /// # Errors
    /// [`GmmError::DimMismatch`] if `inputs.ncols() != |I|`, [`GmmError::NonFinite`].
    pub fn predict_batch(&self, inputs: &DMatrix<f64>) -> Result<GmrBatch> {
        if inputs.ncols() != self.di {
            return Err(GmmError::DimMismatch {
                what: "GMR query columns vs input dims",
                expected: self.di,
                got: inputs.ncols(),
            });
        }
        let rows = if self.di == 1 {
            inputs.as_slice().to_vec()
        } else {
            linalg::to_row_major(inputs)
        };
        let mut out = GmrBatch::default();
        self.predict_batch_into(&rows, &mut out)?;
        Ok(out)
    }

    /// Lower-level batch prediction: `inputs` row-major (`N·|I|` values; for a time input
    /// simply the times), results written into `out`, whose buffers are reused.
    ///
    /// # Errors
    /// [`GmmError::DimMismatch`] if `inputs.len()` is not a multiple of `|I|`,
    /// [`GmmError::NonFinite`].
    pub fn predict_batch_into(&self, inputs: &[f64], out: &mut GmrBatch) -> Result<()> {
        let (di, o) = (self.di, self.dout);
        if !inputs.len().is_multiple_of(di) {
            return Err(GmmError::DimMismatch {
                what: "row-major GMR queries length vs input dims",
                expected: inputs.len().div_ceil(di) * di,
                got: inputs.len(),
            });
        }
        if let Some((p, value)) = linalg::first_non_finite_slice(inputs) {
            return Err(GmmError::NonFinite {
                what: "query",
                row: p / di,
                col: p % di,
                value,
            });
        }
        let n = inputs.len() / di;
        out.resize(n, o);
        let scratch = || BlockScratch::new(self.k, o, di, BLOCK);
        let run = |b: &mut BlockScratch, (q, (m, c)): (&[f64], (&mut [f64], &mut [f64]))| {
            self.run_block(q, m, c, b)
        };
        if n >= self.parallel_threshold {
            inputs
                .par_chunks(BATCH_CHUNK * di)
                .zip(
                    out.means
                        .par_chunks_mut(BATCH_CHUNK * o)
                        .zip(out.covs.par_chunks_mut(BATCH_CHUNK * o * o)),
                )
                .for_each_init(scratch, run);
        } else {
            run(&mut scratch(), (inputs, (&mut out.means, &mut out.covs)));
        }
        check_result(&out.means, &out.covs)
    }

    /// Runs a block of queries with the kernel specialised on the dimensions.
    fn run_block(&self, q: &[f64], means: &mut [f64], covs: &mut [f64], b: &mut BlockScratch) {
        match (self.di, self.dout) {
            (1, 1) => self.block::<1, 1>(q, means, covs, b),
            (1, 2) => self.block::<1, 2>(q, means, covs, b),
            (1, 3) => self.block::<1, 3>(q, means, covs, b),
            (1, _) => self.block::<1, 0>(q, means, covs, b),
            (2, _) => self.block::<2, 0>(q, means, covs, b),
            _ => self.block::<0, 0>(q, means, covs, b),
        }
    }

    /// A block of queries, column-wise: every loop runs over the queries of the block
    /// (contiguous, vectorisable), component after component.
    fn block<const DI: usize, const DO: usize>(
        &self,
        q: &[f64],
        means: &mut [f64],
        covs: &mut [f64],
        b: &mut BlockScratch,
    ) {
        let di = if DI > 0 { DI } else { self.di };
        let o = if DO > 0 { DO } else { self.dout };
        for ((qb, mb), cb) in q
            .chunks(BLOCK * di)
            .zip(means.chunks_mut(BLOCK * o))
            .zip(covs.chunks_mut(BLOCK * o * o))
        {
            self.block_soa::<DI, DO>(qb, mb, cb, b);
        }
    }

    /// At most `b.nb` queries: `ln h_k` (Eq. (2)), the negligible-component screen, `h_k`,
    /// `ξ̂_k`, `ξ̂` and the covariance, each as a loop over the queries.
    #[inline(always)]
    fn block_soa<const DI: usize, const DO: usize>(
        &self,
        q: &[f64],
        means: &mut [f64],
        covs: &mut [f64],
        b: &mut BlockScratch,
    ) {
        let di = if DI > 0 { DI } else { self.di };
        let o = if DO > 0 { DO } else { self.dout };
        let k = self.k;
        let n = q.len() / di;
        let nb = b.nb;
        for (i, x) in q.chunks_exact(di).enumerate() {
            for a in 0..di {
                b.xt[a * nb + i] = x[a];
            }
        }
        // ln h_k up to a constant (Eq. (2)).
        for c in 0..k {
            let mu = &self.mu_in[c * di..c * di + di];
            let l = &self.chol_in[c * di * di..(c + 1) * di * di];
            let inv = &self.inv_diag_in[c * di..c * di + di];
            let lc = self.log_c[c];
            let xt = &b.xt;
            let hc = &mut b.h[c * nb..c * nb + n];
            if di == 1 {
                // The time-input case: a tight loop the compiler vectorises.
                let (m0, i0) = (mu[0], inv[0]);
                for (h, t) in hc.iter_mut().zip(&xt[..n]) {
                    let y = (t - m0) * i0;
                    *h = lc - 0.5 * y * y;
                }
                continue;
            }
            for (i, h) in hc.iter_mut().enumerate() {
                let x = |a: usize| xt[a * nb + i];
                let m = if di <= MAX_STACK_DI {
                    let mut y = [0.0; MAX_STACK_DI];
                    linalg::whitened_sq(di, x, mu, l, inv, &mut y)
                } else {
                    linalg::whitened_sq(di, x, mu, l, inv, &mut b.y_heap)
                };
                *h = lc - 0.5 * m;
            }
        }
        let mx = &mut b.mx[..n];
        mx.fill(f64::NEG_INFINITY);
        for c in 0..k {
            for (m, v) in mx.iter_mut().zip(&b.h[c * nb..c * nb + n]) {
                *m = m.max(*v);
            }
        }
        // A component whose h is below e^-60 ≈ 8.8e-27 times the largest h for every query of
        // the block (typical for a time input swept in order) is skipped: its contribution is
        // far below the resolution of f64, and its h is reported as 0.
        b.active.clear();
        for c in 0..k {
            let gap = b.h[c * nb..c * nb + n]
                .iter()
                .zip(mx.iter())
                .fold(f64::NEG_INFINITY, |g, (v, m)| g.max(v - m));
            if gap >= LN_H_NEGLIGIBLE {
                b.active.push(c);
            }
        }
        let sum = &mut b.sum[..n];
        sum.fill(0.0);
        for &c in &b.active {
            for ((h, m), s) in b.h[c * nb..c * nb + n]
                .iter_mut()
                .zip(mx.iter())
                .zip(sum.iter_mut())
            {
                *h = exp_nonpos(*h - m);
                *s += *h;
            }
        }
        for s in sum.iter_mut() {
            *s = 1.0 / *s;
        }
        for &c in &b.active {
            for (h, s) in b.h[c * nb..c * nb + n].iter_mut().zip(sum.iter()) {
                *h *= s;
            }
        }
        // ξ̂_k = b_k + A_k x and ξ̂ = Σ h_k ξ̂_k.
        b.mean.fill(0.0);
        for &c in &b.active {
            let h = &b.h[c * nb..c * nb + n];
            for r in 0..o {
                let a = &self.reg[(c * o + r) * di..(c * o + r + 1) * di];
                let off = self.offset[c * o + r];
                let xk = &mut b.xk[(c * o + r) * nb..(c * o + r) * nb + n];
                let mean = &mut b.mean[r * nb..r * nb + n];
                for i in 0..n {
                    let mut v = off;
                    for j in 0..di {
                        v += a[j] * b.xt[j * nb + i];
                    }
                    xk[i] = v;
                    mean[i] += h[i] * v;
                }
            }
        }
        b.cov.fill(0.0);
        for &c in &b.active {
            let h = &b.h[c * nb..c * nb + n];
            for r in 0..o {
                for j in r..o {
                    let cc = self.ccov[c * o * o + r * o + j];
                    let cov = &mut b.cov[(r * o + j) * nb..(r * o + j) * nb + n];
                    match self.covariance {
                        GmrCovariance::Exact => {
                            let xr = &b.xk[(c * o + r) * nb..(c * o + r) * nb + n];
                            let xj = &b.xk[(c * o + j) * nb..(c * o + j) * nb + n];
                            let mr = &b.mean[r * nb..r * nb + n];
                            let mj = &b.mean[j * nb..j * nb + n];
                            for i in 0..n {
                                cov[i] += h[i] * (cc + (xr[i] - mr[i]) * (xj[i] - mj[i]));
                            }
                        }
                        GmrCovariance::Paper => {
                            for i in 0..n {
                                cov[i] += h[i] * h[i] * cc;
                            }
                        }
                    }
                }
            }
        }
        for i in 0..n {
            for r in 0..o {
                means[i * o + r] = b.mean[r * nb + i];
                for j in r..o {
                    let v = b.cov[(r * o + j) * nb + i];
                    covs[i * o * o + r * o + j] = v;
                    covs[i * o * o + j * o + r] = v;
                }
            }
        }
    }
}

/// Components with `ln h_k − max_j ln h_j` below this for a whole block are skipped
/// (`e^-60 ≈ 8.8e-27`).
const LN_H_NEGLIGIBLE: f64 = -60.0;

/// Queries per column-wise block.
const BLOCK: usize = 256;

/// Largest input dimension whose whitening scratch lives on the stack.
const MAX_STACK_DI: usize = 4;

/// Column-wise buffers of one batch block (`[component][row][query]` layouts).
struct BlockScratch {
    /// Queries per block.
    nb: usize,
    xt: Vec<f64>,
    h: Vec<f64>,
    mx: Vec<f64>,
    sum: Vec<f64>,
    xk: Vec<f64>,
    mean: Vec<f64>,
    cov: Vec<f64>,
    /// Components with a non-zero `h` somewhere in the block.
    active: Vec<usize>,
    /// Whitening scratch for `|I| > MAX_STACK_DI`.
    y_heap: Vec<f64>,
}

impl BlockScratch {
    fn new(k: usize, o: usize, di: usize, nb: usize) -> Self {
        BlockScratch {
            nb,
            xt: vec![0.0; di * nb],
            h: vec![0.0; k * nb],
            mx: vec![0.0; nb],
            sum: vec![0.0; nb],
            xk: vec![0.0; k * o * nb],
            mean: vec![0.0; o * nb],
            cov: vec![0.0; o * o * nb],
            active: Vec::with_capacity(k),
            y_heap: vec![0.0; di],
        }
    }
}

/// A GMR result that overflowed (finite but huge parameters, e.g. from a crafted model file:
/// the spread term `(μ_k − m)(μ_k − m)ᵀ` squares the means) is an error, never an `Ok` with inf.
fn check_result(means: &[f64], covs: &[f64]) -> Result<()> {
    let bad = linalg::first_non_finite_slice(means)
        .map(|p| ("GMR mean (overflow)", p))
        .or_else(|| linalg::first_non_finite_slice(covs).map(|p| ("GMR covariance (overflow)", p)));
    match bad {
        Some((what, (col, value))) => Err(GmmError::NonFinite {
            what,
            row: 0,
            col,
            value,
        }),
        None => Ok(()),
    }
}

mod refit;
pub use refit::RefitTerms;
#[cfg(test)]
mod tests;
