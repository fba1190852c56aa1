//! Kernel matrix, Cholesky factor, log marginal likelihood (Eq. (12)) and its gradient (Eq. (13)).
//!
//! All buffers live in a [`Workspace`] that is reused across evaluations, so an evaluation at
//! n = 4 allocates nothing. Up to [`SMALL_N`] rows a plain unblocked Cholesky and inverse are used
//! (faer's blocked kernels carry a fixed overhead that dominates at n ≈ 4; measured crossover
//! between 8 and 16 rows); above it the blocked Cholesky and inverse of `dense` (on faer's
//! sequential kernels) and faer's `solve_in_place` do the O(n³) work.
//!
//! Flops of one large evaluation: Cholesky n³/3, the lower triangle of `K⁻¹` from the factor
//! 2n³/3 (as LAPACK's potri, by a backward recurrence of general matrix products; `dense`), the
//! solve 2n²p, and one sweep over the lower triangle that gives every gradient entry at once,
//! O(n² (d + p)): n³ + O(n² (d + p)) in all, against 4n³/3 for a Cholesky plus a general solve
//! `K⁻¹ = L⁻ᵀ(L⁻¹ I)` as scikit-learn does.
//!
//! Vector code (issue 23): on the large path the squared exponential's fill and gradient sweep
//! run on AVX2 + FMA when the CPU has them (pulp's run-time detection): the fill sixteen rows
//! at a time with [`mp_simd::exp_nonpos`]'s vector form (≤ 2 ulp from glibc's `exp`), the sweep
//! with four partial sums per quantity. Both are the same operations as their scalar fallbacks,
//! so the bits do not depend on the CPU (tested). The small path keeps `f64::exp` and its
//! order of additions, so no library expert's figure moves.
//!
//! Parallelism ([`parallel_eval`]): from [`PAR_MIN_N`] rows, when the caller is not itself
//! running on a rayon worker thread (experts trained in parallel by mp-framework are, so each of
//! their GPs stays sequential: one pool, no nesting), the kernel fill, the blocked Cholesky and
//! inverse ([`crate::dense`]) and the gradient sweep use rayon's global pool. All of them work on
//! a fixed grid of columns or column blocks with faer's sequential kernels, and every reduction
//! is done per column and then summed in column order, so the result does not depend on the
//! number of threads (tested: sequential, 1 and 2 threads bit-identical). faer's own `rayon`
//! feature stays off (its kernels re-block with the thread count and would nest).

// Index loops mirror the textbook column-oriented formulas of the dense kernels below.
#![allow(clippy::needless_range_loop)]

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt;
use faer::{MatMut, MatRef, Par};
use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::dense;
use crate::error::{DataKind, GpError};
use crate::kernel::{Hyperparameters, Kernel};

#[cfg(test)]
thread_local! {
    /// Tests: keep the large path's fill and sweep off the AVX2 code on this thread, to compare
    /// the two paths' bits.
    pub(crate) static SCALAR_ONLY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// The AVX2 + FMA level when the CPU has it (and a test has not turned it off).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn v3() -> Option<pulp::x86::V3> {
    #[cfg(test)]
    if SCALAR_ONLY.with(std::cell::Cell::get) {
        return None;
    }
    pulp::x86::V3::try_new()
}

/// Rows at and below which the hand-written small-matrix path is used.
pub(crate) const SMALL_N: usize = 12;

/// Rows from which one evaluation may run on rayon's pool ([`parallel_eval`]).
pub(crate) const PAR_MIN_N: usize = 256;

/// Whether one evaluation with `n` rows runs on rayon's global pool: from [`PAR_MIN_N`] rows,
/// when the calling thread is not a rayon worker and the pool has more than one thread.
/// Callers that parallelise over experts (rayon's `par_iter`) therefore get sequential GPs, and
/// a single large GP fitted from the main thread gets the whole pool (`RAYON_NUM_THREADS` sets
/// its size). The choice changes the speed only, never the result.
pub(crate) fn parallel_eval(n: usize) -> bool {
    n >= PAR_MIN_N && rayon::current_thread_index().is_none() && rayon::current_num_threads() > 1
}

/// Per-column partial sums of the gradient sweep: `[Σ w k, w_jj, Σ w, Σ w xᵀx', w_jj x_jᵀx_j]`
/// followed by the d length-scale sums.
const SWEEP_HEAD: usize = 5;

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// One training set in the layouts the numerics want.
#[derive(Clone, Debug)]
pub(crate) struct Data {
    pub n: usize,
    pub d: usize,
    pub p: usize,
    /// Inputs, row-major n × d.
    pub x_rows: Vec<f64>,
    /// Scaled outputs, column-major n × p.
    pub y: Vec<f64>,
}

impl Data {
    pub(crate) fn new(x: &DMatrix<f64>, y_scaled: &DMatrix<f64>) -> Self {
        let (n, d) = x.shape();
        let mut x_rows = Vec::with_capacity(n * d);
        for i in 0..n {
            x_rows.extend(x.row(i).iter().copied());
        }
        Self {
            n,
            d,
            p: y_scaled.ncols(),
            x_rows,
            y: y_scaled.as_slice().to_vec(),
        }
    }
}

/// Checks shapes and finiteness of a training set.
pub(crate) fn check_data(x: &DMatrix<f64>, y: &DMatrix<f64>) -> Result<(), GpError> {
    if x.nrows() == 0 || x.ncols() == 0 || y.ncols() == 0 {
        return Err(GpError::EmptyData {
            n_rows: x.nrows(),
            n_inputs: x.ncols(),
            n_outputs: y.ncols(),
        });
    }
    if x.nrows() != y.nrows() {
        return Err(GpError::RowMismatch {
            x_rows: x.nrows(),
            y_rows: y.nrows(),
        });
    }
    for (kind, m) in [(DataKind::Inputs, x), (DataKind::Outputs, y)] {
        if let Some(idx) = m.iter().position(|v| !v.is_finite()) {
            let (row, col) = (idx % m.nrows(), idx / m.nrows());
            return Err(GpError::NonFinite {
                kind,
                row,
                col,
                value: m[(row, col)],
            });
        }
    }
    Ok(())
}

/// First pair of identical input rows, if any (O(n² d); only called when the noise is zero).
pub(crate) fn find_duplicate(data: &Data) -> Option<(usize, usize)> {
    let d = data.d;
    for i in 0..data.n {
        for j in 0..i {
            if data.x_rows[i * d..(i + 1) * d] == data.x_rows[j * d..(j + 1) * d] {
                return Some((j, i));
            }
        }
    }
    None
}

/// Reusable buffers for one training-set size.
pub(crate) struct Workspace {
    n: usize,
    d: usize,
    p: usize,
    /// Inputs divided by the length scales, row-major n × d.
    xs: Vec<f64>,
    /// K + σ_ω² I (+ jitter), overwritten by its lower Cholesky factor; column-major n × n.
    pub(crate) l: Vec<f64>,
    /// α = K⁻¹ y, column-major n × p.
    pub(crate) alpha: Vec<f64>,
    /// α row-major (for the O(n² p) data-fit term of the gradient).
    alpha_rows: Vec<f64>,
    /// Strict lower triangle of the unit kernel values `k/σ_f²`, kept from the fill for the gradient.
    kf: Vec<f64>,
    /// Lower triangle of K⁻¹ (column-major).
    kinv: Vec<f64>,
    /// Scratch for L⁻¹: all of it up to [`SMALL_N`] rows; above, that of one diagonal block
    /// ([`dense::inverse_lower`]).
    linv: Vec<f64>,
    /// The scaled inputs column by column (d × n), for the large path's vector sweep.
    xs_t: Vec<f64>,
    /// Per-column partial sums of the large path's gradient sweep, n × ([`SWEEP_HEAD`] + d).
    partial: Vec<f64>,
    /// Whether the large path runs on rayon's pool ([`parallel_eval`]), fixed when the
    /// workspace is made.
    parallel: bool,
    mem: Option<MemBuffer>,
    /// Large path only: what `l` is the factor of, after a successful [`Workspace::factor`]
    /// (`None` before, or after a failed one), so that the model at the optimum can reuse the
    /// optimiser's last factor ([`Workspace::is_factor_of`]).
    factored: Option<FactorKey>,
}

/// The kernel, hyperparameters and jitter of a large workspace's current factor.
#[derive(Debug)]
struct FactorKey {
    kernel: Kernel,
    hyp: Hyperparameters,
    jitter: f64,
}

impl Workspace {
    pub(crate) fn new(n: usize, d: usize, p: usize) -> Self {
        Self::with_parallel(n, d, p, parallel_eval(n))
    }

    /// A workspace whose large path runs on rayon's pool if `parallel` (tests compare both).
    pub(crate) fn with_parallel(n: usize, d: usize, p: usize, parallel: bool) -> Self {
        let parallel = parallel && n > SMALL_N;
        let mem = (n > SMALL_N).then(|| {
            let req = StackReq::or(
                dense::cholesky_scratch(),
                llt::solve::solve_in_place_scratch::<f64>(n, p, Par::Seq),
            );
            MemBuffer::new(req)
        });
        Self {
            n,
            d,
            p,
            xs: vec![0.0; n * d],
            l: vec![0.0; n * n],
            alpha: vec![0.0; n * p],
            alpha_rows: vec![0.0; n * p],
            kf: vec![0.0; n * n],
            kinv: vec![0.0; n * n],
            linv: if n > SMALL_N {
                vec![0.0; dense::BLOCK * dense::BLOCK]
            } else {
                vec![0.0; n * n]
            },
            xs_t: if n > SMALL_N {
                vec![0.0; n * d]
            } else {
                Vec::new()
            },
            partial: if n > SMALL_N {
                vec![0.0; n * (SWEEP_HEAD + d)]
            } else {
                Vec::new()
            },
            parallel,
            mem,
            factored: None,
        }
    }

    /// Whether `l` holds the factor of exactly these inputs (every value to the bit): then
    /// [`Workspace::factor`] would compute the same bits again. Always `false` on the small path,
    /// where factoring again costs less than keeping the key.
    pub(crate) fn is_factor_of(&self, kernel: Kernel, hyp: &Hyperparameters, jitter: f64) -> bool {
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits();
        self.factored.as_ref().is_some_and(|k| {
            k.kernel == kernel
                && same(k.jitter, jitter)
                && same(k.hyp.signal_variance, hyp.signal_variance)
                && same(k.hyp.noise_variance, hyp.noise_variance)
                && same(k.hyp.bias_variance, hyp.bias_variance)
                && same(k.hyp.slope_variance, hyp.slope_variance)
                && k.hyp.length_scales.len() == hyp.length_scales.len()
                && k.hyp
                    .length_scales
                    .iter()
                    .zip(&hyp.length_scales)
                    .all(|(&a, &b)| same(a, b))
        })
    }

    pub(crate) fn for_data(data: &Data) -> Self {
        Self::new(data.n, data.d, data.p)
    }

    fn scale_inputs(&mut self, hyp: &Hyperparameters, x_rows: &[f64]) {
        let (n, d) = (self.n, self.d);
        for (xs_row, x_row) in self.xs.chunks_exact_mut(d).zip(x_rows.chunks_exact(d)) {
            for ((s, &x), &l) in xs_row.iter_mut().zip(x_row).zip(&hyp.length_scales) {
                *s = x / l;
            }
        }
        // The large path also keeps them column by column (its vector fill and sweep).
        if !self.xs_t.is_empty() {
            for (i, row) in self.xs.chunks_exact(d).enumerate() {
                for (a, &v) in row.iter().enumerate() {
                    self.xs_t[a * n + i] = v;
                }
            }
        }
    }

    /// Fills the lower triangle of `K + (σ_ω² + jitter) I` and factors it in place.
    /// With a basis ([`Hyperparameters::has_basis`]) `K` includes `σ_b² + σ_l² x_iᵀx_j` on the
    /// raw inputs `x_rows`. Returns the failing pivot on error.
    pub(crate) fn factor(
        &mut self,
        kernel: Kernel,
        hyp: &Hyperparameters,
        x_rows: &[f64],
        jitter: f64,
    ) -> Result<(), usize> {
        self.factor_n(self.n, kernel, hyp, x_rows, jitter)
    }

    /// [`Workspace::factor`] with `n` passed in, so that [`Workspace::evaluate`] can inline it
    /// with a constant `n` (fully unrolled loops, the same operations in the same order).
    #[inline(always)]
    fn factor_n(
        &mut self,
        n: usize,
        kernel: Kernel,
        hyp: &Hyperparameters,
        x_rows: &[f64],
        jitter: f64,
    ) -> Result<(), usize> {
        let d = self.d;
        self.scale_inputs(hyp, x_rows);
        let sf2 = hyp.signal_variance;
        let diag = sf2 + hyp.noise_variance + jitter;
        if n > SMALL_N {
            // The key's allocation is reused from one evaluation to the next.
            let mut key = self.factored.take();
            let result = self.factor_large(kernel, hyp, x_rows, diag);
            if result.is_ok() {
                match &mut key {
                    Some(k) => {
                        k.kernel = kernel;
                        k.hyp.clone_from(hyp);
                        k.jitter = jitter;
                    }
                    None => {
                        key = Some(FactorKey {
                            kernel,
                            hyp: hyp.clone(),
                            jitter,
                        })
                    }
                }
                self.factored = key;
            }
            return result;
        }
        if hyp.has_basis() {
            let (sb2, sl2) = (hyp.bias_variance, hyp.slope_variance);
            for j in 0..n {
                let xj = &self.xs[j * d..(j + 1) * d];
                let rj = &x_rows[j * d..(j + 1) * d];
                let col = &mut self.l[j * n..(j + 1) * n];
                col[j] = diag + (sb2 + sl2 * dot(rj, rj));
                let kf_col = &mut self.kf[j * n..(j + 1) * n];
                for i in j + 1..n {
                    let xi = &self.xs[i * d..(i + 1) * d];
                    let ri = &x_rows[i * d..(i + 1) * d];
                    let k = kernel.unit(sq_dist(xi, xj));
                    kf_col[i] = k;
                    col[i] = sf2 * k + (sb2 + sl2 * dot(ri, rj));
                }
            }
        } else {
            for j in 0..n {
                let xj = &self.xs[j * d..(j + 1) * d];
                let col = &mut self.l[j * n..(j + 1) * n];
                col[j] = diag;
                let kf_col = &mut self.kf[j * n..(j + 1) * n];
                for i in j + 1..n {
                    let xi = &self.xs[i * d..(i + 1) * d];
                    let k = kernel.unit(sq_dist(xi, xj));
                    kf_col[i] = k;
                    col[i] = sf2 * k;
                }
            }
        }
        small_cholesky(&mut self.l, n)
    }

    /// The large path of [`Workspace::factor`]: the lower triangle filled column by column
    /// (on rayon's pool with [`parallel_eval`]; every entry is computed independently, so the
    /// fill does not depend on the thread count), then the blocked Cholesky of [`dense`].
    fn factor_large(
        &mut self,
        kernel: Kernel,
        hyp: &Hyperparameters,
        x_rows: &[f64],
        diag: f64,
    ) -> Result<(), usize> {
        let (n, d) = (self.n, self.d);
        let (xs, xs_t) = (&self.xs, &self.xs_t);
        let fill = |(j, (col, kf_col)): (usize, (&mut [f64], &mut [f64]))| {
            // Per column (≈ 0.1 µs against ≈ 4 µs of work), since any rayon task may start here.
            dense::clean_upper_state();
            fill_column(kernel, hyp, xs, xs_t, x_rows, d, diag, j, col, kf_col);
        };
        if self.parallel {
            self.l
                .par_chunks_exact_mut(n)
                .zip(self.kf.par_chunks_exact_mut(n))
                .enumerate()
                .with_min_len(16)
                .for_each(fill);
        } else {
            self.l
                .chunks_exact_mut(n)
                .zip(self.kf.chunks_exact_mut(n))
                .enumerate()
                .for_each(fill);
        }
        let stack = faer_stack(&mut self.mem);
        dense::cholesky(&mut self.l, n, self.parallel, stack)
    }

    /// After [`Workspace::factor`]: α = K⁻¹ y and the LML of Eq. (12), summed over the p outputs.
    pub(crate) fn solve_and_lml(&mut self, y: &[f64]) -> f64 {
        self.solve_and_lml_n(self.n, y)
    }

    #[inline(always)]
    fn solve_and_lml_n(&mut self, n: usize, y: &[f64]) -> f64 {
        let p = self.p;
        self.alpha.copy_from_slice(y);
        if n <= SMALL_N {
            for c in 0..p {
                small_solve(&self.l, n, &mut self.alpha[c * n..(c + 1) * n]);
            }
        } else {
            let stack = faer_stack(&mut self.mem);
            let l = MatRef::from_column_major_slice(&self.l, n, n);
            let rhs = MatMut::from_column_major_slice_mut(&mut self.alpha, n, p);
            llt::solve::solve_in_place(l, rhs, Par::Seq, stack);
        }
        let data_fit: f64 = y.iter().zip(&self.alpha).map(|(a, b)| a * b).sum();
        let half_log_det: f64 = (0..n).map(|i| self.l[i * n + i].ln()).sum();
        -0.5 * data_fit - p as f64 * (half_log_det + 0.5 * n as f64 * LN_2PI)
    }

    /// After [`Workspace::solve_and_lml`]: gradient of the LML w.r.t. the log-hyperparameters
    /// `[ln σ_f², ln l_1..l_d, ln σ_ω²]` (and `[ln σ_b², ln σ_l²]` if `grad` has `d + 4` entries;
    /// `x_rows` are the raw inputs the factor was built from), Eq. (13) as `½ tr(W ∂K/∂θ)` with
    /// `W = α αᵀ − p K⁻¹`, in O(n² (d + p)) after the O(n³) inverse. With `∂K/∂ln σ_b² = σ_b² 11ᵀ`
    /// and `∂K/∂ln σ_l² = σ_l² X Xᵀ` the basis entries are `½ σ_b² Σ_ij W_ij` and
    /// `½ σ_l² Σ_ij W_ij x_iᵀx_j`.
    #[inline(always)]
    fn gradient_n(
        &mut self,
        n: usize,
        kernel: Kernel,
        hyp: &Hyperparameters,
        x_rows: &[f64],
        grad: &mut [f64],
    ) {
        let (d, p) = (self.d, self.p);
        let basis = grad.len() == d + 4;
        debug_assert!(basis || grad.len() == d + 2);
        self.inverse_n(n);
        for i in 0..n {
            for c in 0..p {
                self.alpha_rows[i * p + c] = self.alpha[c * n + i];
            }
        }
        let pf = p as f64;
        grad.iter_mut().for_each(|g| *g = 0.0);
        let (mut g_sf, mut trace_w) = (0.0, 0.0);
        // Basis sums: strict lower triangle of W and of W ∘ X Xᵀ, and the diagonal of W ∘ X Xᵀ.
        let (mut w_lower, mut wxx_lower, mut wxx_diag) = (0.0, 0.0, 0.0);
        for j in 0..n {
            let aj = &self.alpha_rows[j * p..(j + 1) * p];
            let xj = &self.xs[j * d..(j + 1) * d];
            let kinv_col = &self.kinv[j * n..(j + 1) * n];
            let kf_col = &self.kf[j * n..(j + 1) * n];
            let w_jj = dot(aj, aj) - pf * kinv_col[j];
            trace_w += w_jj;
            let rj = if basis {
                let rj = &x_rows[j * d..(j + 1) * d];
                wxx_diag += w_jj * dot(rj, rj);
                rj
            } else {
                &[]
            };
            for i in j + 1..n {
                let ai = &self.alpha_rows[i * p..(i + 1) * p];
                let xi = &self.xs[i * d..(i + 1) * d];
                let w = dot(ai, aj) - pf * kinv_col[i];
                let k = kf_col[i];
                let g = kernel.slope_from_unit(k, sq_dist(xi, xj));
                g_sf += w * k;
                let wg = w * g;
                for ((gl, &a), &b) in grad[1..=d].iter_mut().zip(xi).zip(xj) {
                    let diff = a - b;
                    *gl += wg * diff * diff;
                }
                if basis {
                    w_lower += w;
                    wxx_lower += w * dot(&x_rows[i * d..(i + 1) * d], rj);
                }
            }
        }
        finish_gradient(
            grad,
            hyp,
            basis,
            [g_sf, trace_w, w_lower, wxx_lower, wxx_diag],
        );
    }

    /// The large path of the gradient (the same quantities as [`Workspace::gradient_n`]): after
    /// the lower triangle of K⁻¹, one sweep over the lower triangle of `W = α αᵀ − p K⁻¹` that
    /// accumulates every entry at once, since all `∂K/∂θ` are elementwise products of the stored
    /// unit kernel values with the pairwise distances (ARD SE: `∂K/∂ln l_k = K ∘ Δ_k²/l_k²`).
    /// Each column's sums go to `partial`, on rayon's pool with [`parallel_eval`], and are then
    /// added in column order: the result does not depend on the number of threads.
    fn gradient_large(
        &mut self,
        kernel: Kernel,
        hyp: &Hyperparameters,
        x_rows: &[f64],
        grad: &mut [f64],
    ) {
        let (n, d, p) = (self.n, self.d, self.p);
        let basis = grad.len() == d + 4;
        debug_assert!(basis || grad.len() == d + 2);
        self.inverse_n(n);
        for i in 0..n {
            for c in 0..p {
                self.alpha_rows[i * p + c] = self.alpha[c * n + i];
            }
        }
        let m = SWEEP_HEAD + d;
        let pf = p as f64;
        let (alpha_rows, xs, kinv, kf) = (&self.alpha_rows, &self.xs, &self.kinv, &self.kf);
        let sweep = Sweep {
            n,
            d,
            p,
            pf,
            kernel,
            basis,
            alpha_rows,
            alpha: &self.alpha,
            xs,
            xs_t: &self.xs_t,
            x_rows,
            kinv,
            kf,
        };
        // Input dimensions up to 6 get their own copy with the length-scale sums in registers.
        let column = |(j, out): (usize, &mut [f64])| match d {
            1 => sweep.column::<1>(j, out),
            2 => sweep.column::<2>(j, out),
            3 => sweep.column::<3>(j, out),
            4 => sweep.column::<4>(j, out),
            5 => sweep.column::<5>(j, out),
            6 => sweep.column::<6>(j, out),
            _ => sweep.column::<0>(j, out),
        };
        if self.parallel {
            self.partial
                .par_chunks_exact_mut(m)
                .enumerate()
                .with_min_len(16)
                .for_each(column);
        } else {
            self.partial
                .chunks_exact_mut(m)
                .enumerate()
                .for_each(column);
        }
        let mut sums = [0.0; SWEEP_HEAD];
        grad.iter_mut().for_each(|g| *g = 0.0);
        for col in self.partial.chunks_exact(m) {
            for (s, v) in sums.iter_mut().zip(&col[..SWEEP_HEAD]) {
                *s += v;
            }
            for (g, v) in grad[1..=d].iter_mut().zip(&col[SWEEP_HEAD..]) {
                *g += v;
            }
        }
        finish_gradient(grad, hyp, basis, sums);
    }

    /// Lower triangle of K⁻¹ from the Cholesky factor in `self.l`.
    #[inline(always)]
    fn inverse_n(&mut self, n: usize) {
        if n <= SMALL_N {
            small_inverse(&self.l, n, &mut self.linv, &mut self.kinv);
        } else {
            dense::inverse_lower(&self.l, n, &mut self.kinv, &mut self.linv, self.parallel);
        }
    }

    /// Full evaluation: LML and (optionally) its log-space gradient. Err(pivot) if not SPD.
    ///
    /// Up to 8 rows the work is inlined with `n` a compile-time constant (loops unrolled; the
    /// floating-point operations and their order are those of the general code).
    pub(crate) fn evaluate(
        &mut self,
        kernel: Kernel,
        hyp: &Hyperparameters,
        data: &Data,
        grad: Option<&mut [f64]>,
    ) -> Result<f64, usize> {
        macro_rules! with_constant_n {
            ($($k:literal)*) => {
                match self.n {
                    $($k => self.evaluate_n($k, kernel, hyp, data, grad),)*
                    n => self.evaluate_n(n, kernel, hyp, data, grad),
                }
            };
        }
        with_constant_n!(1 2 3 4 5 6 7 8)
    }

    /// [`Workspace::evaluate`] without the gradient: the factor, α and the LML. The gradient at
    /// the same point can follow from [`Workspace::evaluate_gradient`] (the same bits as
    /// computing both at once).
    pub(crate) fn evaluate_lml(
        &mut self,
        kernel: Kernel,
        hyp: &Hyperparameters,
        data: &Data,
    ) -> Result<f64, usize> {
        self.factor(kernel, hyp, &data.x_rows, 0.0)?;
        Ok(self.solve_and_lml(&data.y))
    }

    /// After a successful [`Workspace::evaluate_lml`] at `hyp`: the gradient there.
    pub(crate) fn evaluate_gradient(
        &mut self,
        kernel: Kernel,
        hyp: &Hyperparameters,
        data: &Data,
        grad: &mut [f64],
    ) {
        if self.n > SMALL_N {
            self.gradient_large(kernel, hyp, &data.x_rows, grad);
        } else {
            self.gradient_n(self.n, kernel, hyp, &data.x_rows, grad);
        }
    }

    #[inline(always)]
    fn evaluate_n(
        &mut self,
        n: usize,
        kernel: Kernel,
        hyp: &Hyperparameters,
        data: &Data,
        grad: Option<&mut [f64]>,
    ) -> Result<f64, usize> {
        self.factor_n(n, kernel, hyp, &data.x_rows, 0.0)?;
        let lml = self.solve_and_lml_n(n, &data.y);
        if let Some(g) = grad {
            if n > SMALL_N {
                self.gradient_large(kernel, hyp, &data.x_rows, g);
            } else {
                self.gradient_n(n, kernel, hyp, &data.x_rows, g);
            }
        }
        Ok(lml)
    }

    /// [`Workspace::evaluate`] with the previous gradient code at every size (one running sum
    /// over the lower triangle, as the small path still does): the reference the large path's
    /// column sweep is tested against.
    #[cfg(test)]
    pub(crate) fn evaluate_reference(
        &mut self,
        kernel: Kernel,
        hyp: &Hyperparameters,
        data: &Data,
        grad: &mut [f64],
    ) -> Result<f64, usize> {
        let n = self.n;
        self.factor_n(n, kernel, hyp, &data.x_rows, 0.0)?;
        let lml = self.solve_and_lml_n(n, &data.y);
        self.gradient_n(n, kernel, hyp, &data.x_rows, grad);
        Ok(lml)
    }

    /// The unit kernel values `k/σ_f²` below the diagonal after an evaluation (column-major).
    #[cfg(test)]
    pub(crate) fn unit_kernel_lower(&self) -> &[f64] {
        &self.kf
    }

    /// The lower triangle of K⁻¹ after an evaluation with a gradient (column-major n × n).
    #[cfg(test)]
    pub(crate) fn kinv_lower(&self) -> &[f64] {
        &self.kinv
    }
}

/// The inputs of the large path's gradient sweep ([`Workspace::gradient_large`]).
struct Sweep<'a> {
    n: usize,
    d: usize,
    p: usize,
    pf: f64,
    kernel: Kernel,
    basis: bool,
    alpha_rows: &'a [f64],
    /// α column-major (n × p).
    alpha: &'a [f64],
    xs: &'a [f64],
    /// `xs` column by column (d × n).
    xs_t: &'a [f64],
    x_rows: &'a [f64],
    kinv: &'a [f64],
    kf: &'a [f64],
}

impl Sweep<'_> {
    /// Column `j` of the sweep into `out` (`[Σ w k, w_jj, Σ w, Σ w xᵀx', w_jj x_jᵀx_j]`, then the
    /// d length-scale sums): `D` is the input dimension known at compile time, or 0 for any.
    #[inline(always)]
    fn column<const D: usize>(&self, j: usize, out: &mut [f64]) {
        // Per column (≈ 0.1 µs against ≈ 4 µs of work), since any rayon task may start here.
        dense::clean_upper_state();
        if D > 0 && !self.basis && self.kernel == Kernel::SquaredExponential {
            #[cfg(target_arch = "x86_64")]
            if let Some(v3) = v3() {
                v3.vectorize(
                    #[inline(always)]
                    || self.se_column::<D>(j, out),
                );
                return;
            }
            self.se_column::<D>(j, out);
            return;
        }
        let (n, p, pf) = (self.n, self.p, self.pf);
        let d = if D > 0 { D } else { self.d };
        let (alpha_rows, xs, x_rows) = (self.alpha_rows, self.xs, self.x_rows);
        let aj = &alpha_rows[j * p..(j + 1) * p];
        let xj = &xs[j * d..(j + 1) * d];
        let kinv_col = &self.kinv[j * n..(j + 1) * n];
        let kf_col = &self.kf[j * n..(j + 1) * n];
        let (head, gl_out) = out.split_at_mut(SWEEP_HEAD);
        let mut acc = [0.0; D];
        let gl: &mut [f64] = if D > 0 { &mut acc } else { &mut *gl_out };
        gl.iter_mut().for_each(|g| *g = 0.0);
        let w_jj = dot(aj, aj) - pf * kinv_col[j];
        let (mut g_sf, mut w_lower, mut wxx_lower, mut wxx_diag) = (0.0, 0.0, 0.0, 0.0);
        let rj = if self.basis {
            let rj = &x_rows[j * d..(j + 1) * d];
            wxx_diag = w_jj * dot(rj, rj);
            rj
        } else {
            &[]
        };
        for i in j + 1..n {
            let ai = &alpha_rows[i * p..(i + 1) * p];
            let xi = &xs[i * d..(i + 1) * d];
            let w = dot(ai, aj) - pf * kinv_col[i];
            let k = kf_col[i];
            let g = self.kernel.slope_from_unit(k, sq_dist(xi, xj));
            g_sf += w * k;
            let wg = w * g;
            for ((gl, &a), &b) in gl.iter_mut().zip(xi).zip(xj) {
                let diff = a - b;
                *gl += wg * diff * diff;
            }
            if self.basis {
                w_lower += w;
                wxx_lower += w * dot(&x_rows[i * d..(i + 1) * d], rj);
            }
        }
        if D > 0 {
            gl_out.copy_from_slice(&acc);
        }
        head.copy_from_slice(&[g_sf, w_jj, w_lower, wxx_lower, wxx_diag]);
    }

    /// [`Sweep::column`] for the squared exponential without a basis (`g = k`), written on
    /// four lanes: `w` for the whole column first, then four partial sums per quantity over
    /// rows `j+1+4b+l`, added pairwise at the end, the last `< 4` rows in a scalar sum of their
    /// own. Plain arithmetic (no fused multiply-add), so the bits are the same whether this
    /// runs under AVX2 (`V3::vectorize`) or not; a different order of additions than
    /// [`Workspace::gradient_n`]'s, compared with it to ~1e-15 by the tests.
    #[inline(always)]
    fn se_column<const D: usize>(&self, j: usize, out: &mut [f64]) {
        let (n, p, pf) = (self.n, self.p, self.pf);
        let i0 = j + 1;
        let kinv_col = &self.kinv[j * n..(j + 1) * n];
        let kf = &self.kf[j * n + i0..(j + 1) * n];
        let mut w = vec![0.0; n - i0];
        for c in 0..p {
            let ac = &self.alpha[c * n..(c + 1) * n];
            let acj = ac[j];
            for (wi, &a) in w.iter_mut().zip(&ac[i0..]) {
                *wi += a * acj;
            }
        }
        let aj = &self.alpha_rows[j * p..(j + 1) * p];
        let w_jj = dot(aj, aj) - pf * kinv_col[j];
        for (wi, &v) in w.iter_mut().zip(&kinv_col[i0..]) {
            *wi -= pf * v;
        }
        let xj: [f64; D] = std::array::from_fn(|a| self.xs_t[a * n + j]);
        let xcols: [&[f64]; D] = std::array::from_fn(|a| &self.xs_t[a * n + i0..(a + 1) * n]);
        let (w4, w_tail) = w.as_chunks::<4>();
        let (k4, k_tail) = kf.as_chunks::<4>();
        let x4: [&[[f64; 4]]; D] = std::array::from_fn(|a| xcols[a].as_chunks::<4>().0);
        let mut sf = [0.0; 4];
        let mut gl = [[0.0; 4]; D];
        for (b, (wb, kb)) in w4.iter().zip(k4).enumerate() {
            let wk: [f64; 4] = std::array::from_fn(|l| wb[l] * kb[l]);
            for l in 0..4 {
                sf[l] += wk[l];
            }
            for a in 0..D {
                let xb = &x4[a][b];
                for l in 0..4 {
                    let diff = xb[l] - xj[a];
                    gl[a][l] += wk[l] * diff * diff;
                }
            }
        }
        let full = w4.len() * 4;
        let (mut sf_t, mut gl_t) = (0.0, [0.0; D]);
        for (t, (&wi, &ki)) in w_tail.iter().zip(k_tail).enumerate() {
            let wk = wi * ki;
            sf_t += wk;
            for a in 0..D {
                let diff = xcols[a][full + t] - xj[a];
                gl_t[a] += wk * diff * diff;
            }
        }
        let fold = |v: [f64; 4], t: f64| ((v[0] + v[1]) + (v[2] + v[3])) + t;
        let (head, gl_out) = out.split_at_mut(SWEEP_HEAD);
        for a in 0..D {
            gl_out[a] = fold(gl[a], gl_t[a]);
        }
        head.copy_from_slice(&[fold(sf, sf_t), w_jj, 0.0, 0.0, 0.0]);
    }
}

/// Column `j` of the lower triangle of `K + diag·I` into `col` (rows `j..n`) and the unit kernel
/// values below the diagonal into `kf_col`: the large path's fill, the same operations in the
/// same order as the small path's loop in [`Workspace::factor`], except the squared
/// exponential's `exp` without a basis: [`mp_simd::exp_nonpos`] (≤ 2 ulp from glibc's; the
/// small path, which every library expert takes, keeps `f64::exp`, so no harness figure moves).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn fill_column(
    kernel: Kernel,
    hyp: &Hyperparameters,
    xs: &[f64],
    xs_t: &[f64],
    x_rows: &[f64],
    d: usize,
    diag: f64,
    j: usize,
    col: &mut [f64],
    kf_col: &mut [f64],
) {
    let n = col.len();
    let sf2 = hyp.signal_variance;
    let xj = &xs[j * d..(j + 1) * d];
    if hyp.has_basis() {
        let (sb2, sl2) = (hyp.bias_variance, hyp.slope_variance);
        let rj = &x_rows[j * d..(j + 1) * d];
        col[j] = diag + (sb2 + sl2 * dot(rj, rj));
        for i in j + 1..n {
            let xi = &xs[i * d..(i + 1) * d];
            let ri = &x_rows[i * d..(i + 1) * d];
            let k = kernel.unit(sq_dist(xi, xj));
            kf_col[i] = k;
            col[i] = sf2 * k + (sb2 + sl2 * dot(ri, rj));
        }
    } else if kernel == Kernel::SquaredExponential {
        col[j] = diag;
        #[cfg(target_arch = "x86_64")]
        if let Some(v3) = v3() {
            v3.vectorize(
                #[inline(always)]
                || se_fill_v3(v3, xs, xs_t, d, sf2, j, col, kf_col),
            );
            return;
        }
        se_fill_rows(xs, d, sf2, j, j + 1, col, kf_col);
    } else {
        col[j] = diag;
        for i in j + 1..n {
            let xi = &xs[i * d..(i + 1) * d];
            let k = kernel.unit(sq_dist(xi, xj));
            kf_col[i] = k;
            col[i] = sf2 * k;
        }
    }
}

/// [`fill_column`]'s squared exponential on AVX2 + FMA: sixteen rows at a time, the
/// squared distance from the inputs column by column (`xs_t`, d × n) summed over the
/// dimensions in their order as [`sq_dist`] does, then `−½ r²`, [`mp_simd::exp_nonpos_v3`]
/// and `σ_f² k`: the scalar path's operations, so its bits.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn se_fill_v3(
    v3: pulp::x86::V3,
    xs: &[f64],
    xs_t: &[f64],
    d: usize,
    sf2: f64,
    j: usize,
    col: &mut [f64],
    kf_col: &mut [f64],
) {
    const N: usize = 4;
    let n = col.len();
    let i0 = j + 1;
    let ek = mp_simd::ExpV3::new(v3);
    let kf = &mut kf_col[i0..];
    let (kf16, _) = kf.as_chunks_mut::<{ 4 * N }>();
    let blocks = kf16.len();
    for (b, kb) in kf16.iter_mut().enumerate() {
        let r0 = i0 + b * 4 * N;
        let mut r2 = [0.0_f64; 4 * N];
        for a in 0..d {
            let xa = &xs_t[a * n..(a + 1) * n];
            let xj = xa[j];
            let xr = &xa[r0..r0 + 4 * N];
            for l in 0..4 * N {
                let diff = xr[l] - xj;
                r2[l] += diff * diff;
            }
        }
        let x: [pulp::f64x4; N] = std::array::from_fn(|v| {
            bytemuck::cast(std::array::from_fn::<f64, 4, _>(|l| -0.5 * r2[4 * v + l]))
        });
        let e = mp_simd::exp_nonpos_v3::<N>(v3, x, &ek);
        for (v, ev) in e.into_iter().enumerate() {
            let ev: [f64; 4] = bytemuck::cast(ev);
            kb[4 * v..4 * v + 4].copy_from_slice(&ev);
        }
    }
    let done = i0 + blocks * 4 * N;
    for i in i0..done {
        col[i] = sf2 * kf_col[i];
    }
    // The last rows (fewer than sixteen) by the scalar path itself.
    se_fill_rows(xs, d, sf2, j, done, col, kf_col);
}

/// Rows `from..n` of [`fill_column`]'s squared exponential, scalar: the exponent first, then
/// the rows' exponentials at once (`mp_simd`, ≤ 2 ulp from glibc's `exp`, which was 9 % of a
/// fit at n = 1,024), the same operations as [`se_fill_v3`]'s blocks, so the same bits on any
/// CPU and thread count.
fn se_fill_rows(
    xs: &[f64],
    d: usize,
    sf2: f64,
    j: usize,
    from: usize,
    col: &mut [f64],
    kf_col: &mut [f64],
) {
    let n = col.len();
    let xj = &xs[j * d..(j + 1) * d];
    for i in from..n {
        kf_col[i] = -0.5 * sq_dist(&xs[i * d..(i + 1) * d], xj);
    }
    mp_simd::exp_nonpos_in_place(&mut kf_col[from..n]);
    for i in from..n {
        col[i] = sf2 * kf_col[i];
    }
}

/// The faer scratch stack of a large-n workspace.
fn faer_stack(mem: &mut Option<MemBuffer>) -> &mut MemStack {
    MemStack::new(mem.as_mut().expect("workspace for large n has a buffer"))
}

#[inline]
pub(crate) fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Unblocked Cholesky of the lower triangle of column-major `a` (n × n), in place.
#[inline(always)]
fn small_cholesky(a: &mut [f64], n: usize) -> Result<(), usize> {
    for j in 0..n {
        let mut s = a[j * n + j];
        for k in 0..j {
            s -= a[k * n + j] * a[k * n + j];
        }
        if !(s > 0.0 && s.is_finite()) {
            return Err(j);
        }
        let ljj = s.sqrt();
        a[j * n + j] = ljj;
        for i in j + 1..n {
            let mut s = a[j * n + i];
            for k in 0..j {
                s -= a[k * n + i] * a[k * n + j];
            }
            a[j * n + i] = s / ljj;
        }
    }
    Ok(())
}

/// Solves `L Lᵀ x = b` in place for one column `b`.
#[inline(always)]
pub(crate) fn small_solve(l: &[f64], n: usize, b: &mut [f64]) {
    forward_substitute(l, n, b);
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

/// Solves `L z = b` in place (column-major lower-triangular `l`), O(n²).
#[inline(always)]
pub(crate) fn forward_substitute(l: &[f64], n: usize, b: &mut [f64]) {
    for k in 0..n {
        let zk = b[k] / l[k * n + k];
        b[k] = zk;
        let col = &l[k * n..(k + 1) * n];
        for i in k + 1..n {
            b[i] -= col[i] * zk;
        }
    }
}

/// Lower triangle of `(L Lᵀ)⁻¹ = L⁻ᵀ L⁻¹` into `kinv`, using `linv` as scratch for `L⁻¹`.
#[inline(always)]
fn small_inverse(l: &[f64], n: usize, linv: &mut [f64], kinv: &mut [f64]) {
    for j in 0..n {
        for i in 0..j {
            linv[j * n + i] = 0.0;
        }
        linv[j * n + j] = 1.0 / l[j * n + j];
        for i in j + 1..n {
            let mut s = 0.0;
            for k in j..i {
                s += l[k * n + i] * linv[j * n + k];
            }
            linv[j * n + i] = -s / l[i * n + i];
        }
    }
    for j in 0..n {
        for i in j..n {
            let mut s = 0.0;
            for k in i..n {
                s += linv[i * n + k] * linv[j * n + k];
            }
            kinv[j * n + i] = s;
        }
    }
}

/// The log marginal likelihood of Eq. (12) — summed over the p output columns, with the constant
/// `−n/2 ln 2π` per column — and its gradient with respect to the log-hyperparameters
/// `[ln σ_f², ln l_1, …, ln l_d, ln σ_ω²]` (Eq. (13)), followed by `[ln σ_b², ln σ_l²]` when `hyp`
/// has a basis term ([`Hyperparameters::has_basis`]; the gradient then has `d + 4` entries).
///
/// `y_scaled` is the (already centred/scaled) n × p output matrix the zero-mean GP sees. To fit
/// shared hyperparameters over several datasets (Eq. (14)), sum these values and gradients, or use
/// [`crate::GpParams::fit_shared`]. No jitter is added: a non-SPD kernel matrix is an error.
///
/// # Errors
/// Data errors of [`crate::GpParams::fit`], [`GpError::InvalidHyperparameter`],
/// [`GpError::DuplicateInputs`] (zero noise) and [`GpError::NotSpd`].
///
/// # Example
/// ```
/// use mp_gp::{log_marginal_likelihood_and_gradient, Hyperparameters, Kernel};
/// use nalgebra::DMatrix;
/// // One point: LML = −y²/(2(σ_f²+σ_ω²)) − ½ ln(σ_f²+σ_ω²) − ½ ln 2π.
/// let x = DMatrix::from_row_slice(1, 1, &[0.3]);
/// let y = DMatrix::from_row_slice(1, 1, &[2.0]);
/// let hyp = Hyperparameters::new(1.5, vec![0.7], 0.5); // σ_f², l, σ_ω²; no basis
/// let (lml, grad) = log_marginal_likelihood_and_gradient(Kernel::SquaredExponential, &hyp, &x, &y)?;
/// let s = 2.0_f64;
/// let expected = -4.0 / (2.0 * s) - 0.5 * s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
/// assert!((lml - expected).abs() < 1e-12);
/// assert_eq!(grad.len(), 3);
/// assert_eq!(grad[1], 0.0); // a single point carries no length-scale information
/// # Ok::<(), mp_gp::GpError>(())
/// ```
pub fn log_marginal_likelihood_and_gradient(
    kernel: Kernel,
    hyp: &Hyperparameters,
    x: &DMatrix<f64>,
    y_scaled: &DMatrix<f64>,
) -> Result<(f64, Vec<f64>), GpError> {
    check_data(x, y_scaled)?;
    hyp.validate(x.ncols())?;
    let data = Data::new(x, y_scaled);
    if hyp.noise_variance == 0.0
        && let Some((first, second)) = find_duplicate(&data)
    {
        return Err(GpError::DuplicateInputs { first, second });
    }
    let mut work = Workspace::for_data(&data);
    let mut grad = vec![0.0; hyp.n_packed()];
    let lml = work
        .evaluate(kernel, hyp, &data, Some(&mut grad))
        .map_err(|pivot| GpError::NotSpd {
            pivot,
            max_jitter: 0.0,
        })?;
    Ok((lml, grad))
}

/// Turns a gradient sweep's sums into the gradient (the small and the large path alike):
/// `grad[1..=d]` holds the length-scale sums, `sums` = `[Σ W ∘ K, tr W, Σ_lower W,
/// Σ_lower W ∘ X Xᵀ, Σ_diag W ∘ X Xᵀ]` (the last three for the linear basis only).
fn finish_gradient(grad: &mut [f64], hyp: &Hyperparameters, basis: bool, sums: [f64; 5]) {
    let [g_sf, trace_w, w_lower, wxx_lower, wxx_diag] = sums;
    let d = if basis {
        grad.len() - 4
    } else {
        grad.len() - 2
    };
    let sf2 = hyp.signal_variance;
    grad[0] = sf2 * (g_sf + 0.5 * trace_w);
    grad[1..=d].iter_mut().for_each(|g| *g *= sf2);
    grad[d + 1] = 0.5 * hyp.noise_variance * trace_w;
    if basis {
        grad[d + 2] = hyp.bias_variance * (w_lower + 0.5 * trace_w);
        grad[d + 3] = hyp.slope_variance * (wxx_lower + 0.5 * wxx_diag);
    }
}
