//! Blocked Cholesky factor and potri-style inverse of the large path, on faer's sequential
//! kernels, optionally parallel over a fixed grid of column blocks.
//!
//! Every output block is produced by the same sequence of `Par::Seq` faer calls whichever thread
//! runs it, so the result is bit-identical with one thread, two threads or none (faer's own
//! `Par::Rayon` kernels change their blocking with the thread count, and with it the rounding).
//! Flops: the Cholesky n³/3, the triangular inverse `X = L⁻¹` n³/3, the lower triangle of
//! `K⁻¹ = Xᵀ X` n³/3; each as a few large matrix products (gemm with k = [`BLOCK`]).

use faer::linalg::cholesky::llt;
use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{BlockStructure, matmul as tri_matmul};
use faer::linalg::triangular_inverse::invert_lower_triangular;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::prelude::{Reborrow, ReborrowMut};
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

use faer::dyn_stack::MemStack;

/// Width of the column blocks (the k of the large products and the unit of parallel work).
pub(crate) const BLOCK: usize = 128;

/// Runs `f(block_index, columns)` over the column blocks of `cols` (each `n · BLOCK` values, the
/// last one shorter), in order or on rayon's pool.
fn for_blocks<F>(cols: &mut [f64], n: usize, parallel: bool, f: F)
where
    F: Fn(usize, &mut [f64]) + Sync + Send,
{
    if parallel {
        cols.par_chunks_mut(n * BLOCK)
            .enumerate()
            .for_each(|(b, c)| f(b, c));
    } else {
        cols.chunks_mut(n * BLOCK)
            .enumerate()
            .for_each(|(b, c)| f(b, c));
    }
}

/// Scratch of [`cholesky`]: faer's for one diagonal block.
pub(crate) fn cholesky_scratch() -> faer::dyn_stack::StackReq {
    llt::factor::cholesky_in_place_scratch::<f64>(BLOCK, Par::Seq, Default::default())
}

/// Right-looking blocked Cholesky of the lower triangle of column-major `a` (n × n) in place.
/// Only the lower triangle is read; the strict upper triangle of each diagonal block is
/// left as scratch. Returns the failing pivot.
pub(crate) fn cholesky(
    a: &mut [f64],
    n: usize,
    parallel: bool,
    stack: &mut MemStack,
) -> Result<(), usize> {
    let mut k0 = 0;
    while k0 < n {
        let kb = BLOCK.min(n - k0);
        let k1 = k0 + kb;
        let (left, right) = a.split_at_mut(k1 * n);
        {
            let block = MatMut::from_column_major_slice_mut(&mut left[k0 * n..], n, kb);
            let (top, mut below) = block.split_at_row_mut(k1);
            let mut diag = top.submatrix_mut(k0, 0, kb, kb);
            llt::factor::cholesky_in_place(
                diag.rb_mut(),
                Default::default(),
                Par::Seq,
                stack,
                Default::default(),
            )
            .map_err(|e| match e {
                llt::factor::LltError::NonPositivePivot { index } => k0 + index,
            })?;
            // L_rk = A_rk L_kk⁻ᵀ, i.e. L_kk L_rkᵀ = A_rkᵀ, by blocks of rows (the same split
            // with or without threads).
            let diag = diag.rb();
            let mut parts = Vec::with_capacity((n - k1).div_ceil(BLOCK));
            let mut rest = below.rb_mut();
            while rest.nrows() > 0 {
                let rows = BLOCK.min(rest.nrows());
                let (part, tail) = rest.split_at_row_mut(rows);
                parts.push(part);
                rest = tail;
            }
            let solve = |part: MatMut<'_, f64>| {
                solve_lower_triangular_in_place(diag, part.transpose_mut(), Par::Seq);
            };
            if parallel {
                parts.into_par_iter().for_each(solve);
            } else {
                parts.into_iter().for_each(solve);
            }
        }
        if k1 < n {
            let lk = MatRef::from_column_major_slice(&left[k0 * n..], n, kb);
            // Trailing update A[j0.., J] −= L[j0.., k] L[J, k]ᵀ, panel by panel.
            for_blocks(right, n, parallel, |b, cols| {
                let j0 = k1 + b * BLOCK;
                let jb = cols.len() / n;
                let lj = lk.submatrix(j0, 0, jb, kb);
                let panel = MatMut::from_column_major_slice_mut(cols, n, jb);
                let (_, rest) = panel.split_at_row_mut(j0);
                let (diag, below) = rest.split_at_row_mut(jb);
                tri_matmul(
                    diag,
                    BlockStructure::TriangularLower,
                    Accum::Add,
                    lj,
                    BlockStructure::Rectangular,
                    lj.transpose(),
                    BlockStructure::Rectangular,
                    -1.0,
                    Par::Seq,
                );
                let lrest = lk.submatrix(j0 + jb, 0, n - j0 - jb, kb);
                matmul(below, Accum::Add, lrest, lj.transpose(), -1.0, Par::Seq);
            });
        }
        k0 = k1;
    }
    Ok(())
}

/// Clears the upper halves of the vector registers of the calling thread, by way of a 4 × 4
/// faer product (LLVM-compiled AVX code, which ends with `vzeroupper`).
///
/// faer's hand-written AVX-512 microkernels (private-gemm-x86) return with the upper register
/// state dirty; from then on every legacy-SSE instruction of the scalar code that follows (our
/// kernel fill and gradient sweep, glibc's `exp`) pays a penalty on this CPU: measured, the fill
/// at n = 1024 took 80-110 ms after a factorisation instead of 4.3 ms. `vzeroupper` itself
/// would need `unsafe` (forbidden in this workspace). Costs well under a microsecond.
#[inline(never)]
pub(crate) fn clean_upper_state() {
    let a = [1.0_f64; 16];
    let mut c = [0.0_f64; 16];
    let a = MatRef::from_column_major_slice(&a, 4, 4);
    let dst = MatMut::from_column_major_slice_mut(&mut c, 4, 4);
    matmul(dst, Accum::Replace, a, a, 1.0, Par::Seq);
    std::hint::black_box(&c);
}

/// The lower triangle of `(L Lᵀ)⁻¹ = L⁻ᵀ L⁻¹` into `kinv` (column-major n × n), with `x` as
/// scratch for `X = L⁻¹` (LAPACK's potri: triangular inverse, then the triangular product).
/// Reads only the lower triangle of `l`; entries above the diagonal of `kinv` are not written.
pub(crate) fn inverse_lower(l: &[f64], n: usize, x: &mut [f64], kinv: &mut [f64], parallel: bool) {
    let l = MatRef::from_column_major_slice(l, n, n);
    // Block column J of X: X_JJ = L_JJ⁻¹, then L[>J, >J] X[>J, J] = −L[>J, J] X_JJ.
    for_blocks(x, n, parallel, |b, cols| {
        let j0 = b * BLOCK;
        let jb = cols.len() / n;
        let j1 = j0 + jb;
        let block = MatMut::from_column_major_slice_mut(cols, n, jb);
        let (top, mut below) = block.split_at_row_mut(j1);
        let mut xjj = top.submatrix_mut(j0, 0, jb, jb);
        invert_lower_triangular(xjj.rb_mut(), l.submatrix(j0, j0, jb, jb), Par::Seq);
        for j in 1..jb {
            for i in 0..j {
                xjj[(i, j)] = 0.0;
            }
        }
        if j1 < n {
            matmul(
                below.rb_mut(),
                Accum::Replace,
                l.submatrix(j1, j0, n - j1, jb),
                xjj.rb(),
                -1.0,
                Par::Seq,
            );
            solve_lower_triangular_in_place(l.submatrix(j1, j1, n - j1, n - j1), below, Par::Seq);
        }
    });
    let xr = MatRef::from_column_major_slice(x, n, n);
    // Block column J of K⁻¹: Z_JJ = X[≥J, J]ᵀ X[≥J, J] (lower), Z[>J, J] = X[>J, >J]ᵀ X[>J, J].
    for_blocks(kinv, n, parallel, |b, cols| {
        let j0 = b * BLOCK;
        let jb = cols.len() / n;
        let j1 = j0 + jb;
        let block = MatMut::from_column_major_slice_mut(cols, n, jb);
        let (top, below) = block.split_at_row_mut(j1);
        let xj = xr.submatrix(j0, j0, n - j0, jb);
        tri_matmul(
            top.submatrix_mut(j0, 0, jb, jb),
            BlockStructure::TriangularLower,
            Accum::Replace,
            xj.transpose(),
            BlockStructure::Rectangular,
            xj,
            BlockStructure::Rectangular,
            1.0,
            Par::Seq,
        );
        if j1 < n {
            tri_matmul(
                below,
                BlockStructure::Rectangular,
                Accum::Replace,
                xr.submatrix(j1, j1, n - j1, n - j1).transpose(),
                BlockStructure::TriangularUpper,
                xr.submatrix(j1, j0, n - j1, jb),
                BlockStructure::Rectangular,
                1.0,
                Par::Seq,
            );
        }
    });
}
