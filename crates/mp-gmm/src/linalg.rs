//! Small dense kernels on flat row-major buffers (internal).
//!
//! The matrices here are D×D with D small (a handful of dimensions), so plain loops beat calls
//! into a general library; the hot EM/GMR loops call these with no allocation.

use nalgebra::{DMatrix, DVector};

/// ln(2π).
pub(crate) const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// In-place Cholesky factorisation `A = L Lᵀ` of a symmetric `d×d` row-major matrix.
///
/// Only the lower triangle is read; on success it holds `L` and the strict upper triangle is
/// zeroed. On failure returns `(pivot index, pivot value)` of the first pivot that is not
/// strictly positive and finite; `a` is then left partly overwritten.
pub(crate) fn cholesky_in_place(a: &mut [f64], d: usize) -> Result<(), (usize, f64)> {
    debug_assert_eq!(a.len(), d * d);
    for j in 0..d {
        let mut s = a[j * d + j];
        for p in 0..j {
            s -= a[j * d + p] * a[j * d + p];
        }
        if !(s > 0.0 && s.is_finite()) {
            return Err((j, s));
        }
        let ljj = s.sqrt();
        a[j * d + j] = ljj;
        let inv = 1.0 / ljj;
        for i in (j + 1)..d {
            let mut s = a[i * d + j];
            for p in 0..j {
                s -= a[i * d + p] * a[j * d + p];
            }
            a[i * d + j] = s * inv;
        }
        for i in (j + 1)..d {
            a[j * d + i] = 0.0;
        }
    }
    Ok(())
}

/// Solves `L y = b` in place for a row-major lower-triangular `L` (forward substitution).
#[inline(always)]
pub(crate) fn forward_solve(l: &[f64], d: usize, b: &mut [f64]) {
    for i in 0..d {
        let mut s = b[i];
        for p in 0..i {
            s -= l[i * d + p] * b[p];
        }
        b[i] = s / l[i * d + i];
    }
}

/// `|L⁻¹ (x − μ)|²` by forward substitution with precomputed reciprocal diagonals, reading
/// `x_a` through `x(a)` (so callers may store samples row- or column-wise); `y` is scratch of
/// length ≥ `d`. This is the hot inner computation of the E-step and of GMR.
#[inline(always)]
pub(crate) fn whitened_sq(
    d: usize,
    x: impl Fn(usize) -> f64,
    mu: &[f64],
    l: &[f64],
    inv_diag: &[f64],
    y: &mut [f64],
) -> f64 {
    let mut m = 0.0;
    for a in 0..d {
        let mut t = x(a) - mu[a];
        for b in 0..a {
            t -= l[a * d + b] * y[b];
        }
        let ya = t * inv_diag[a];
        y[a] = ya;
        m += ya * ya;
    }
    m
}

/// Solves `Lᵀ x = b` in place for a row-major lower-triangular `L` (back substitution).
pub(crate) fn backward_solve_t(l: &[f64], d: usize, b: &mut [f64]) {
    for i in (0..d).rev() {
        let mut s = b[i];
        for p in (i + 1)..d {
            s -= l[p * d + i] * b[p];
        }
        b[i] = s / l[i * d + i];
    }
}

/// Sum of the logs of the diagonal of a row-major `d×d` factor: `ln|Σ| / 2`.
pub(crate) fn half_log_det(l: &[f64], d: usize) -> f64 {
    (0..d).map(|i| l[i * d + i].ln()).sum()
}

/// `exp(x)` for `x ≤ 0` to 2 ulp and its constants: [`mp_simd`]'s, shared with mp-gp.
pub(crate) use mp_simd::exp_nonpos;

/// Numerically stable `ln Σ exp(v_i)`; `-inf` for an empty slice or all `-inf`.
pub(crate) fn log_sum_exp(v: &[f64]) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + v.iter().map(|&x| (x - m).exp()).sum::<f64>().ln()
}

/// Copies a nalgebra matrix to a row-major flat buffer.
pub(crate) fn to_row_major(m: &DMatrix<f64>) -> Vec<f64> {
    let (r, c) = m.shape();
    let mut out = Vec::with_capacity(r * c);
    for i in 0..r {
        for j in 0..c {
            out.push(m[(i, j)]);
        }
    }
    out
}

/// Builds a nalgebra matrix from a row-major flat buffer.
pub(crate) fn from_row_major(r: usize, c: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(r, c, v)
}

/// First non-finite entry of a matrix as `(row, col, value)`.
pub(crate) fn first_non_finite(m: &DMatrix<f64>) -> Option<(usize, usize, f64)> {
    let (r, _) = m.shape();
    m.iter()
        .position(|x| !x.is_finite())
        .map(|p| (p % r, p / r, m[(p % r, p / r)]))
}

/// [`GmmError::EmptyData`](crate::GmmError::EmptyData) for no rows,
/// [`GmmError::NonFinite`](crate::GmmError::NonFinite) (naming `what`) for a NaN/inf entry.
pub(crate) fn check_samples(data: &DMatrix<f64>, what: &'static str) -> crate::Result<()> {
    if data.nrows() == 0 {
        return Err(crate::GmmError::EmptyData {
            n_samples: 0,
            dim: data.ncols(),
        });
    }
    match first_non_finite(data) {
        Some((row, col, value)) => Err(crate::GmmError::NonFinite {
            what,
            row,
            col,
            value,
        }),
        None => Ok(()),
    }
}

/// First non-finite entry of a slice as `(index, value)`.
pub(crate) fn first_non_finite_slice(v: &[f64]) -> Option<(usize, f64)> {
    v.iter().position(|x| !x.is_finite()).map(|p| (p, v[p]))
}

/// `(A + Aᵀ) / 2` in place for a square matrix.
pub(crate) fn symmetrise(m: &mut DMatrix<f64>) {
    let n = m.nrows();
    for i in 0..n {
        for j in (i + 1)..n {
            let s = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = s;
            m[(j, i)] = s;
        }
    }
}

/// Sub-vector of `v` at `idx`.
pub(crate) fn select_vec(v: &DVector<f64>, idx: &[usize]) -> DVector<f64> {
    DVector::from_iterator(idx.len(), idx.iter().map(|&i| v[i]))
}

/// Sub-matrix of `m` at rows `rows` and columns `cols`.
pub(crate) fn select_mat(m: &DMatrix<f64>, rows: &[usize], cols: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), cols.len(), |i, j| m[(rows[i], cols[j])])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_reconstructs_and_reports_failing_pivot() {
        let a = [4.0, 2.0, 0.4, 2.0, 5.0, 1.0, 0.4, 1.0, 3.0];
        let mut l = a;
        cholesky_in_place(&mut l, 3).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                let s: f64 = (0..3).map(|p| l[i * 3 + p] * l[j * 3 + p]).sum();
                assert!((s - a[i * 3 + j]).abs() < 1e-14);
            }
        }
        let mut b = [1.0, 2.0, 2.0, 1.0];
        assert_eq!(cholesky_in_place(&mut b, 2), Err((1, -3.0)));
    }

    #[test]
    fn triangular_solves_invert_l_and_lt() {
        let l = [2.0, 0.0, 1.0, 3.0];
        let mut b = [4.0, 11.0];
        forward_solve(&l, 2, &mut b);
        assert_eq!(b, [2.0, 3.0]);
        let mut c = [7.0, 9.0];
        backward_solve_t(&l, 2, &mut c);
        // Lᵀ = [[2, 1], [0, 3]]: x1 = 3, x0 = (7 - 3) / 2 = 2.
        assert_eq!(c, [2.0, 3.0]);
    }
}
