//! Blocked Cholesky factor and inverse of the large path, on faer's sequential kernels,
//! optionally parallel over a fixed grid of blocks.
//!
//! Every output block is produced by the same sequence of `Par::Seq` faer calls whichever thread
//! runs it, so the result is bit-identical with one thread, two threads or none (faer's own
//! `Par::Rayon` kernels change their blocking with the thread count, and with it the rounding).
//! Flops: the Cholesky n³/3 (its trailing updates as matrix products with k = [`BLOCK`]), the
//! inverse from the factor 2n³/3 (as LAPACK's potri, but by the backward recurrence of
//! [`inverse_lower`], almost all of it in general matrix products).

use faer::linalg::cholesky::llt;
use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{BlockStructure, matmul as tri_matmul};
use faer::linalg::triangular_inverse::invert_lower_triangular;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::prelude::{Reborrow, ReborrowMut};
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

use faer::dyn_stack::MemStack;

/// Width of the blocks of the Cholesky and the inverse (the k of the Cholesky's products and the
/// unit of parallel work; for the inverse, 64 and 96 measured the same within noise at n = 1,024).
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

/// Rows of one task of [`inverse_lower`]: half a block, so that the tasks of a block column
/// come in pairs of equal work for two threads.
const TASK_ROWS: usize = BLOCK / 2;

/// The lower triangle of `K⁻¹ = (L Lᵀ)⁻¹` into `kinv` (column-major n × n) from the lower
/// triangle of `l`, by the blocked backward recurrence of `K⁻¹ L = L⁻ᵀ` (Takahashi's, as in
/// selected inversion): for the column blocks `J` from the last,
///
/// - `Z[>J, J] = −(Z[>J, >J] L[>J, J]) L_JJ⁻¹`,
/// - `Z_JJ = (L_JJ⁻ᵀ − Z[>J, J]ᵀ L[>J, J]) L_JJ⁻¹`, stored in full (both triangles), so that
///   `Z[>J, >J] L[>J, J]` is, per block of rows `R`, two plain products: `Z[R, J<·<R] L[J<·<R, J]`
///   from the stored lower triangle and `Z[≥R, R]ᵀ L[≥R, J]` down block column `R`.
///
/// 2n³/3 flops as LAPACK's potri (triangular inverse, then `L⁻ᵀL⁻¹`), but almost all of them in
/// general matrix products instead of triangular ones, and no `L⁻¹` buffer. Each [`TASK_ROWS`]
/// rows of a block column are one task (on rayon's pool if `parallel`), made of the same faer
/// calls in either case, so the bits do not depend on the thread count. `diag` is scratch of at
/// least `BLOCK²` values for `L_JJ⁻¹`. Above the diagonal only the diagonal blocks are written.
pub(crate) fn inverse_lower(
    l: &[f64],
    n: usize,
    kinv: &mut [f64],
    diag: &mut [f64],
    parallel: bool,
) {
    let bs = BLOCK;
    let l = MatRef::from_column_major_slice(l, n, n);
    for bj in (0..n.div_ceil(bs)).rev() {
        let j0 = bj * bs;
        let jb = bs.min(n - j0);
        let j1 = j0 + jb;
        let ljj = l.submatrix(j0, j0, jb, jb);
        let (left, right) = kinv.split_at_mut(j1 * n);
        // Z[·, >J]: finished, read only.
        let done = MatRef::from_column_major_slice(right, n, n - j1);
        let mut col = MatMut::from_column_major_slice_mut(&mut left[j0 * n..], n, jb);
        {
            let (_, below) = col.rb_mut().split_at_row_mut(j1);
            let mut parts = Vec::with_capacity((n - j1).div_ceil(TASK_ROWS));
            let (mut rest, mut r0) = (below, j1);
            while rest.nrows() > 0 {
                let rows = TASK_ROWS.min(rest.nrows());
                let (part, tail) = rest.split_at_row_mut(rows);
                parts.push((r0, part));
                rest = tail;
                r0 += rows;
            }
            let block = |(r0, mut out): (usize, MatMut<'_, f64>)| {
                let rb = out.nrows();
                let lower_part = (r0 > j1).then(|| {
                    (
                        done.submatrix(r0, 0, rb, r0 - j1),
                        l.submatrix(j1, j0, r0 - j1, jb),
                    )
                });
                let accum = match lower_part {
                    Some((z, lk)) => {
                        matmul(out.rb_mut(), Accum::Replace, z, lk, -1.0, Par::Seq);
                        Accum::Add
                    }
                    None => Accum::Replace,
                };
                matmul(
                    out.rb_mut(),
                    accum,
                    done.submatrix(r0, r0 - j1, n - r0, rb).transpose(),
                    l.submatrix(r0, j0, n - r0, jb),
                    -1.0,
                    Par::Seq,
                );
                // out L_JJ⁻¹, as L_JJᵀ outᵀ = outᵀ solved.
                solve_upper_triangular_in_place(ljj.transpose(), out.transpose_mut(), Par::Seq);
            };
            if parallel {
                parts.into_par_iter().for_each(block);
            } else {
                parts.into_iter().for_each(block);
            }
        }
        let mut inv = MatMut::from_column_major_slice_mut(&mut diag[..jb * jb], jb, jb);
        invert_lower_triangular(inv.rb_mut(), ljj, Par::Seq);
        let (top, below) = col.split_at_row_mut(j1);
        let mut zjj = top.submatrix_mut(j0, 0, jb, jb);
        // L_JJ⁻ᵀ (upper triangular), then − Z[>J, J]ᵀ L[>J, J], then · L_JJ⁻¹.
        for j in 0..jb {
            for i in 0..jb {
                zjj[(i, j)] = if i <= j { inv[(j, i)] } else { 0.0 };
            }
        }
        if j1 < n {
            // In two halves of columns (two tasks), the same split with or without threads.
            let half = jb.div_ceil(2);
            let zt = below.rb().transpose();
            let (left, right) = zjj.rb_mut().split_at_col_mut(half);
            let update = |(c0, part): (usize, MatMut<'_, f64>)| {
                let w = part.ncols();
                matmul(
                    part,
                    Accum::Add,
                    zt,
                    l.submatrix(j1, j0 + c0, n - j1, w),
                    -1.0,
                    Par::Seq,
                );
            };
            if parallel {
                rayon::join(|| update((0, left)), || update((half, right)));
            } else {
                update((0, left));
                update((half, right));
            }
        }
        solve_upper_triangular_in_place(ljj.transpose(), zjj.rb_mut().transpose_mut(), Par::Seq);
        // Symmetric in exact arithmetic: the lower triangle is the result, mirrored.
        for j in 0..jb {
            for i in j + 1..jb {
                zjj[(j, i)] = zjj[(i, j)];
            }
        }
    }
}
