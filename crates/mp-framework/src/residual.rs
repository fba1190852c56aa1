//! The path detail that a `K`-component mixture cannot draw, as basis weights in Θ
//! ([`LibraryParams::path_residual`](crate::LibraryParams::path_residual)).
//!
//! GMR of `K` components draws a smooth blend of `K` local lines; a demonstration with more
//! bends than that leaves a residual that no GP over Θ can predict (the harness calls it the
//! representation floor). Here each demonstration's residual — its samples minus its own
//! mixture's GMR mean — is written as the weights of `n` normalised RBFs per output dimension
//! over normalised time (mp-promp's basis, the one contextual ProMP uses), appended to Θ, and
//! goes through the same standardisation, trend, experts and committee as every other entry.
//! Decoding adds `Φ(t) w` to the retrieved mean; the band's Θ points perturb the weights too,
//! so the committee's uncertainty about them reaches the band. The weights are fitted with the
//! residual at the library's last time constrained to zero, so the end point stays the one Θ
//! stores ([`ThetaEnd::EndPoint`](crate::ThetaEnd::EndPoint)). With a rotating task frame
//! the residual is written in that frame's axes.
//!
//! Not here: a covariance for the residual (the retrieved covariance is the mixture's).

use mp_gmm::Gmm;
use mp_promp::ProMpParams;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{FrameworkError, Result};
use crate::frames::Frame;
use crate::predict::Trajectory;

/// Ridge of the weight fit, relative to the mean diagonal of `ΦᵀΦ`.
const RELATIVE_RIDGE: f64 = 1e-8;

/// The residual basis of a library: `n_basis` normalised RBFs per output dimension over the
/// library's time range, frozen at the first training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidualBasis {
    /// RBFs per output dimension.
    pub n_basis: usize,
    /// Output dimensions (the sample's columns after time).
    pub n_outputs: usize,
    /// The time range mapped to `[0, 1]` (the library's).
    pub time_range: (f64, f64),
}

impl ResidualBasis {
    /// A basis of `n_basis` RBFs per output over `time_range`.
    pub fn new(n_basis: usize, n_outputs: usize, time_range: (f64, f64)) -> Self {
        Self {
            n_basis,
            n_outputs,
            time_range,
        }
    }

    /// Θ entries it adds: `n_basis · n_outputs` (output-major).
    pub fn len(&self) -> usize {
        self.n_basis * self.n_outputs
    }

    /// Whether it adds nothing.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Checks the sizes and the time range.
    ///
    /// # Errors
    /// [`FrameworkError::Inconsistent`].
    pub fn check(&self, n_outputs: usize) -> Result<()> {
        let (t0, t1) = self.time_range;
        if self.n_basis == 0
            || self.n_outputs != n_outputs
            || !(t0.is_finite() && t1.is_finite() && t1 > t0)
        {
            return Err(FrameworkError::Inconsistent {
                reason: format!(
                    "residual basis: {} RBFs for {} outputs (library {n_outputs}) over [{t0}, {t1}]",
                    self.n_basis, self.n_outputs
                ),
            });
        }
        Ok(())
    }

    /// The `n_basis` activations at time `t`.
    fn phi(&self, t: f64) -> DVector<f64> {
        let (t0, t1) = self.time_range;
        ProMpParams::new(self.n_basis).basis((t - t0) / (t1 - t0))
    }

    /// The weights of one demonstration: the least-squares fit of `samples` (`[t, x…]` rows,
    /// the library's time axis) minus the GMR mean of `gmm` (base frame), with the residual
    /// at the library's last time fixed at zero; in `frame`'s axes if given.
    ///
    /// # Errors
    /// [`FrameworkError::Decode`] if GMR fails.
    pub fn encode(
        &self,
        samples: &DMatrix<f64>,
        gmm: &Gmm,
        frame: Option<&Frame>,
    ) -> Result<Vec<f64>> {
        let (n, d) = (self.n_basis, self.n_outputs);
        let times: Vec<f64> = samples.column(0).iter().copied().collect();
        let gmr = gmm.gmr(&[0]).map_err(FrameworkError::Decode)?;
        let input = DMatrix::from_column_slice(times.len(), 1, &times);
        let fit = gmr.predict_batch(&input).map_err(FrameworkError::Decode)?;
        let fitted = fit.means_matrix();
        let mut a = DMatrix::zeros(n, n);
        let mut b = DMatrix::zeros(n, d);
        for (i, &t) in times.iter().enumerate() {
            let phi = self.phi(t);
            let mut r = DVector::from_fn(d, |j, _| samples[(i, j + 1)] - fitted[(i, j)]);
            if let Some(f) = frame {
                r = f.rotation.transpose() * r;
            }
            a += &phi * phi.transpose();
            b += &phi * r.transpose();
        }
        let ridge = RELATIVE_RIDGE * a.trace() / n as f64 + f64::MIN_POSITIVE;
        for i in 0..n {
            a[(i, i)] += ridge;
        }
        let chol = a.cholesky().ok_or_else(|| FrameworkError::Inconsistent {
            reason: "residual basis: the weight system is not positive definite".into(),
        })?;
        let w = chol.solve(&b);
        // Zero residual at the end: w − A⁻¹φ_e (φ_eᵀ w) / (φ_eᵀ A⁻¹ φ_e).
        let phi_e = self.phi(self.time_range.1);
        let u = chol.solve(&phi_e);
        let denom = phi_e.dot(&u);
        let mut out = Vec::with_capacity(self.len());
        for j in 0..d {
            let wj = w.column(j);
            let c = phi_e.dot(&wj) / denom;
            out.extend((0..n).map(|i| wj[i] - c * u[i]));
        }
        Ok(out)
    }

    /// Adds `Φ(t) w` to `traj`'s mean (times on the library's axis), in `frame`'s axes if
    /// given. The weights are first projected (least change) onto a zero residual at the
    /// library's last time: every demonstration's weights satisfy it, but a committee fuses
    /// each entry with its own coefficients, and the fused weights need not.
    pub fn add(&self, weights: &[f64], traj: &mut Trajectory, frame: Option<&Frame>) {
        let (n, d) = (self.n_basis, self.n_outputs);
        let phi_e = self.phi(self.time_range.1);
        let norm = phi_e.norm_squared();
        let w: Vec<DVector<f64>> = (0..d)
            .map(|j| {
                let wj = DVector::from_column_slice(&weights[j * n..(j + 1) * n]);
                let c = phi_e.dot(&wj) / norm;
                wj - &phi_e * c
            })
            .collect();
        for (i, &t) in traj.times.iter().enumerate() {
            let phi = self.phi(t);
            let mut r = DVector::from_fn(d, |j, _| phi.dot(&w[j]));
            if let Some(f) = frame {
                r = &f.rotation * r;
            }
            for j in 0..d {
                traj.mean[(i, j)] += r[j];
            }
        }
    }
}
