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

/// `2^(j/64)`, `j = 0..64`, as f64 bit patterns (each correctly rounded: computed with Python's
/// `decimal` module at 60 digits).
const EXP2_TABLE_BITS: [u64; 64] = [
    0x3ff0_0000_0000_0000,
    0x3ff0_2c9a_3e77_8061,
    0x3ff0_59b0_d315_8574,
    0x3ff0_8745_1875_9bc8,
    0x3ff0_b558_6cf9_890f,
    0x3ff0_e3ec_32d3_d1a2,
    0x3ff1_1301_d012_5b51,
    0x3ff1_429a_aea9_2de0,
    0x3ff1_72b8_3c7d_517b,
    0x3ff1_a35b_eb6f_cb75,
    0x3ff1_d487_3168_b9aa,
    0x3ff2_063b_8862_8cd6,
    0x3ff2_387a_6e75_6238,
    0x3ff2_6b45_65e2_7cdd,
    0x3ff2_9e9d_f51f_dee1,
    0x3ff2_d285_a6e4_030b,
    0x3ff3_06fe_0a31_b715,
    0x3ff3_3c08_b264_16ff,
    0x3ff3_71a7_373a_a9cb,
    0x3ff3_a7db_34e5_9ff7,
    0x3ff3_dea6_4c12_3422,
    0x3ff4_160a_21f7_2e2a,
    0x3ff4_4e08_6061_892d,
    0x3ff4_86a2_b5c1_3cd0,
    0x3ff4_bfda_d536_2a27,
    0x3ff4_f9b2_769d_2ca7,
    0x3ff5_342b_569d_4f82,
    0x3ff5_6f47_36b5_27da,
    0x3ff5_ab07_dd48_5429,
    0x3ff5_e76f_15ad_2148,
    0x3ff6_247e_b03a_5585,
    0x3ff6_6238_8255_2225,
    0x3ff6_a09e_667f_3bcd,
    0x3ff6_dfb2_3c65_1a2f,
    0x3ff7_1f75_e8ec_5f74,
    0x3ff7_5feb_5642_67c9,
    0x3ff7_a114_73eb_0187,
    0x3ff7_e2f3_36cf_4e62,
    0x3ff8_2589_994c_ce13,
    0x3ff8_68d9_9b44_92ed,
    0x3ff8_ace5_422a_a0db,
    0x3ff8_f1ae_9915_7736,
    0x3ff9_3737_b0cd_c5e5,
    0x3ff9_7d82_9fde_4e50,
    0x3ff9_c491_82a3_f090,
    0x3ffa_0c66_7b5d_e565,
    0x3ffa_5503_b23e_255d,
    0x3ffa_9e6b_5579_fdbf,
    0x3ffa_e89f_995a_d3ad,
    0x3ffb_33a2_b84f_15fb,
    0x3ffb_7f76_f2fb_5e47,
    0x3ffb_cc1e_904b_c1d2,
    0x3ffc_199b_dd85_529c,
    0x3ffc_67f1_2e57_d14b,
    0x3ffc_b720_dcef_9069,
    0x3ffd_072d_4a07_897c,
    0x3ffd_5818_dcfb_a487,
    0x3ffd_a9e6_03db_3285,
    0x3ffd_fc97_337b_9b5f,
    0x3ffe_502e_e78b_3ff6,
    0x3ffe_a4af_a2a4_90da,
    0x3ffe_fa1b_ee61_5a27,
    0x3fff_5076_5b6e_4540,
    0x3fff_a7c1_819e_90d8,
];

/// `exp(x)` for `x ≤ 0`, to a few ulp, with no branch so that loops over it vectorise.
///
/// Range reduction `x = (64m + j) ln2/64 + r`, `|r| ≤ ln2/128`, then
/// `exp(x) = 2^m · 2^(j/64) · p(r)` with a degree-5 Taylor polynomial `p` (truncation error
/// below 4e-17 relative) and a 64-entry table. Arguments below −708 return 0 (true value
/// < 3.3e-308); `x = 0` returns exactly 1. Tested against `f64::exp` (≤ 4 ulp).
#[inline(always)]
pub(crate) fn exp_nonpos(x: f64) -> f64 {
    const INV_LN2_64: f64 = 92.332_482_616_893_66; // 64 / ln 2
    const LN2_64_HI: f64 = f64::from_bits(0x3f86_2e42_0000_0000); // ln2/64, 21 bits
    const LN2_64_LO: f64 = f64::from_bits(0x3e3f_df47_3de6_af28); // ln2/64 − LN2_64_HI
    const SHIFTER: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52: rounds to integer
    let xc = x.max(-708.0);
    let t = xc * INV_LN2_64 + SHIFTER;
    let n = t - SHIFTER;
    let r = (xc - n * LN2_64_HI) - n * LN2_64_LO;
    let p = 1.0 + r * (1.0 + r * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0)))));
    // n ∈ [-65366, 0]: the low bits of t hold n in two's complement.
    let ni = (t.to_bits() as i64).wrapping_sub(SHIFTER.to_bits() as i64);
    let table = f64::from_bits(EXP2_TABLE_BITS[(ni & 63) as usize]);
    let scale = f64::from_bits((((ni >> 6) + 1023) as u64) << 52);
    let y = p * table * scale;
    if x < -708.0 { 0.0 } else { y }
}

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
    fn exp_nonpos_matches_std_to_a_few_ulp() {
        let mut worst = 0.0_f64;
        let mut x = 0.0_f64;
        while x > -708.0 {
            let want = x.exp();
            let got = exp_nonpos(x);
            worst = worst.max(((got - want) / want).abs());
            x -= 0.013_7;
        }
        assert!(worst < 4.0 * f64::EPSILON, "worst relative error {worst:e}");
        assert_eq!(exp_nonpos(0.0), 1.0);
        assert_eq!(exp_nonpos(-800.0), 0.0);
        assert_eq!(exp_nonpos(f64::NEG_INFINITY), 0.0);
    }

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
