//! Cholesky with reported jitter.

use nalgebra::{Cholesky, DMatrix, Dyn};

use crate::ProMpError;

/// The largest jitter tried, relative to the mean absolute diagonal of the matrix (absolute when
/// the diagonal is zero): jitter 0, then 1e-12, 1e-11, … up to this value, times that scale.
pub const MAX_RELATIVE_JITTER: f64 = 1e-6;

/// Cholesky of the symmetric `a` (lower triangle read), adding the smallest jitter of the
/// schedule above to its diagonal that makes it positive definite. Returns the factor and the
/// jitter added (0 when none).
pub(crate) fn cholesky_jittered(
    a: &DMatrix<f64>,
    what: &'static str,
) -> Result<(Cholesky<f64, Dyn>, f64), ProMpError> {
    let n = a.nrows();
    if let Some(c) = Cholesky::new(a.clone()) {
        return Ok((c, 0.0));
    }
    let mean_diag = if n == 0 {
        0.0
    } else {
        a.diagonal().abs().sum() / n as f64
    };
    let scale = if mean_diag > 0.0 && mean_diag.is_finite() {
        mean_diag
    } else {
        1.0
    };
    let mut rel = 1e-12;
    while rel <= MAX_RELATIVE_JITTER * (1.0 + 1e-9) {
        let jitter = rel * scale;
        let mut b = a.clone();
        for i in 0..n {
            b[(i, i)] += jitter;
        }
        if let Some(c) = Cholesky::new(b) {
            return Ok((c, jitter));
        }
        rel *= 10.0;
    }
    Err(ProMpError::SingularCovariance {
        what,
        size: n,
        max_jitter: MAX_RELATIVE_JITTER * scale,
    })
}

/// `(a + aᵀ) / 2` in place.
pub(crate) fn symmetrize(a: &mut DMatrix<f64>) {
    let n = a.nrows();
    for i in 0..n {
        for j in 0..i {
            let v = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = v;
            a[(j, i)] = v;
        }
    }
}
