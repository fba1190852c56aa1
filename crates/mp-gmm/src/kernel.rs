//! The E-step kernel: one pass over row-major samples computing per-sample log-likelihoods,
//! responsibilities (in log space, normalised with log-sum-exp) and the EM sufficient
//! statistics, over fixed-size chunks of samples (internal).
//!
//! Determinism: the samples are cut into chunks of [`CHUNK_ROWS`] rows whatever the thread
//! count; each chunk produces its own partial sums, and the partial sums are added in chunk
//! order. The result is therefore bit-identical for 1, 2 or any number of rayon threads, and
//! identical between the serial and the parallel path.
//!
//! Speed: each chunk is transposed to columns (structure of arrays) and every loop runs over
//! the chunk's samples; `D = 1..4` have fixed-size kernels (const generics), other `D` a
//! generic one with the same operations. The chunk kernel is compiled three times: for the
//! build's baseline and, through `pulp`'s run-time CPU detection, for AVX2 + FMA (4 lanes) and
//! for AVX-512 (8 lanes), where the exponential ([`exp_nonpos`], table-free, ≤ 2 ulp) and the
//! loops vectorise. For fixed `D` the log-densities are computed with the running maximum in
//! one loop, over blocks of components, and the exponential is written out on vectors
//! ([`exp_nonpos_v3`], [`exp_nonpos_v4`]) for up to 8 components at a time, their Horner chains
//! interleaved (the loop was latency-bound: the out-of-order window held ~2 chains of ~30
//! operations); the M-step sums take `e · (1/s)` without storing the responsibilities. On
//! AVX-512 the M-step's products are formed 8 lanes wide but every sum keeps its 4 lanes, the
//! low half of each 8-lane product added before the high half: that is the 4-lane kernel's
//! order, sample by sample. All three builds perform the same IEEE operations in the same
//! order (the only fused multiply-adds are explicit `mul_add`s, exactly rounded everywhere),
//! so they agree to the last bit; the tests check both vector paths against the baseline and
//! the fixed-`D` kernels against the generic one to the bit, and the log-likelihood against a
//! naive `f64::exp` log-sum-exp to 1e-12.
//! Measured per EM iteration at N = 200,000, D = 3, K = 7 (mp-bench `gmm` bench, module
//! `estep`): see the bench's output for ns per sample-component and the roofline beside it.

use rayon::prelude::*;

use crate::gmm::Gmm;
use crate::linalg::{self, exp_nonpos};

/// Samples per chunk (fixed: changing it changes the round-off of the sums).
pub(crate) const CHUNK_ROWS: usize = 256;

/// Default number of samples from which passes run on rayon.
pub(crate) const DEFAULT_PARALLEL_THRESHOLD: usize = 4096;

/// A mixture packed for the kernel: row-major, contiguous per component.
#[derive(Clone, Debug)]
pub(crate) struct Packed {
    pub d: usize,
    pub k: usize,
    /// `K×D` means.
    pub means: Vec<f64>,
    /// `K×D×D` row-major lower Cholesky factors.
    pub chol: Vec<f64>,
    /// `K×D` reciprocals of the factors' diagonals.
    pub inv_diag: Vec<f64>,
    /// `K` constants `ln π_k − ½ D ln 2π − ½ ln|Σ_k|`.
    pub log_c: Vec<f64>,
}

impl Packed {
    pub(crate) fn new(d: usize, k: usize) -> Self {
        Packed {
            d,
            k,
            means: vec![0.0; k * d],
            chol: vec![0.0; k * d * d],
            inv_diag: vec![0.0; k * d],
            log_c: vec![0.0; k],
        }
    }

    /// Whether `self` and `other` hold the same parameters to the bit.
    pub(crate) fn same_bits(&self, other: &Packed) -> bool {
        let eq = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
        };
        self.d == other.d
            && self.k == other.k
            && eq(&self.means, &other.means)
            && eq(&self.chol, &other.chol)
            && eq(&self.inv_diag, &other.inv_diag)
            && eq(&self.log_c, &other.log_c)
    }

    pub(crate) fn from_gmm(g: &Gmm) -> Self {
        let (d, k) = (g.dim(), g.n_components());
        let mut p = Packed::new(d, k);
        for (c, (w, comp)) in g.weights().iter().zip(g.components()).enumerate() {
            p.set_component(c, *w, comp.mean().as_slice(), comp.chol_row_major());
        }
        p
    }

    /// Sets component `c` from its weight, mean and row-major lower factor.
    pub(crate) fn set_component(&mut self, c: usize, weight: f64, mean: &[f64], chol: &[f64]) {
        let d = self.d;
        self.means[c * d..(c + 1) * d].copy_from_slice(mean);
        self.chol[c * d * d..(c + 1) * d * d].copy_from_slice(chol);
        let mut half_log_det = 0.0;
        for i in 0..d {
            let l = chol[i * d + i];
            self.inv_diag[c * d + i] = 1.0 / l;
            half_log_det += l.ln();
        }
        self.log_c[c] = weight.ln() - 0.5 * d as f64 * crate::linalg::LN_2PI - half_log_det;
    }
}

/// Partial sums of one chunk.
#[derive(Clone, Debug)]
pub(crate) struct ChunkStats {
    /// Sum of `ln p(x_i)`.
    pub ll: f64,
    /// Worst-explained sample of the chunk, the lowest `max_k ln π_k N(x_i; μ_k, Σ_k)`, and
    /// its global row (the re-seeding candidate).
    pub worst: (f64, usize),
    /// `K` sums of responsibilities.
    pub nk: Vec<f64>,
    /// `K×D` sums `Σ r_ik (x_i − μ_k)`.
    pub s1: Vec<f64>,
    /// `K×D×D` sums `Σ r_ik (x_i − μ_k)(x_i − μ_k)ᵀ` (upper triangle filled).
    pub s2: Vec<f64>,
}

impl ChunkStats {
    pub(crate) fn zeros(d: usize, k: usize) -> Self {
        ChunkStats {
            ll: 0.0,
            worst: (f64::INFINITY, usize::MAX),
            nk: vec![0.0; k],
            s1: vec![0.0; k * d],
            s2: vec![0.0; k * d * d],
        }
    }

    /// Adds `other` into `self` (callers add chunks in chunk order).
    pub(crate) fn add(&mut self, other: &ChunkStats) {
        self.ll += other.ll;
        if other.worst.0 < self.worst.0 {
            self.worst = other.worst;
        }
        for (a, b) in self.nk.iter_mut().zip(&other.nk) {
            *a += b;
        }
        for (a, b) in self.s1.iter_mut().zip(&other.s1) {
            *a += b;
        }
        for (a, b) in self.s2.iter_mut().zip(&other.s2) {
            *a += b;
        }
    }
}

/// What a pass computes besides the log-likelihood.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Mode {
    /// Only `Σ ln p(x_i)`.
    LogLik,
    /// Also the sufficient statistics of the M-step.
    Stats,
}

/// Samples whose `s_i` are multiplied before one logarithm is taken.
const LN_GROUP: usize = 8;

/// Largest dimension whose whitening scratch lives on the stack (larger `D` use the heap).
const MAX_STACK_D: usize = 8;

#[cfg(target_arch = "x86_64")]
use mp_simd::{ExpV3, ExpV4, exp_nonpos_v3, exp_nonpos_v4};

/// Defines [`exp_block`] on one vector width (`$l` samples per vector, the tail through
/// [`exp_nonpos`]): the same code for AVX2 and AVX-512.
macro_rules! exp_block_vectors {
    ($(#[$doc:meta])* fn $name:ident; $simd:ty, $k:ty, $f:ty, $l:literal, $exp:ident) => {
        $(#[$doc])*
        #[cfg(target_arch = "x86_64")]
        #[inline(always)]
        fn $name<const B: usize>(simd: $simd, k: &$k, lp: &mut [f64], mx: &[f64], s: &mut [f64]) {
            use pulp::Simd;
            let nr = mx.len();
            let s = &mut s[..nr];
            let mut rows = lp.chunks_exact_mut(nr);
            let mut rows: [&mut [f64]; B] =
                std::array::from_fn(|_| &mut rows.next().expect("B rows")[..nr]);
            let (mv, m_tail) = mx.as_chunks::<$l>();
            let full = mv.len() * $l;
            {
                let sv = &mut s.as_chunks_mut::<$l>().0[..mv.len()];
                let mut rv: [&mut [[f64; $l]]; B] = {
                    let mut it = rows.iter_mut();
                    std::array::from_fn(|_| {
                        let r = it.next().expect("B rows");
                        &mut r.as_chunks_mut::<$l>().0[..mv.len()]
                    })
                };
                for (j, (m, sj)) in mv.iter().zip(sv.iter_mut()).enumerate() {
                    let m: $f = bytemuck::cast(*m);
                    let mut si: $f = bytemuck::cast(*sj);
                    let x: [$f; B] =
                        std::array::from_fn(|b| simd.sub_f64s(bytemuck::cast(rv[b][j]), m));
                    let e = $exp::<B>(simd, x, k);
                    for (rb, eb) in rv.iter_mut().zip(e) {
                        rb[j] = bytemuck::cast(eb);
                        si = simd.add_f64s(si, eb);
                    }
                    *sj = bytemuck::cast(si);
                }
            }
            for (jj, m) in m_tail.iter().enumerate() {
                let i = full + jj;
                let mut si = s[i];
                for rb in rows.iter_mut() {
                    let e = exp_nonpos(rb[i] - m);
                    rb[i] = e;
                    si += e;
                }
                s[i] = si;
            }
        }
    };
}

exp_block_vectors! {
    /// [`exp_block`] on AVX2 + FMA: four samples per vector.
    fn exp_block_v3; pulp::x86::V3, ExpV3, pulp::f64x4, 4, exp_nonpos_v3
}

exp_block_vectors! {
    /// [`exp_block`] on AVX-512: eight samples per vector.
    fn exp_block_v4; pulp::x86::V4, ExpV4, pulp::f64x8, 8, exp_nonpos_v4
}

/// Sum of a slice with four interleaved accumulators (fixed order: deterministic, and it
/// vectorises).
#[inline(always)]
fn sum4(v: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let mut it = v.chunks_exact(4);
    for c in &mut it {
        for l in 0..4 {
            acc[l] += c[l];
        }
    }
    let mut t = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for x in it.remainder() {
        t += x;
    }
    t
}

/// Dot product with four interleaved accumulators.
#[inline(always)]
fn dot4(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut ia = a.chunks_exact(4);
    let mut ib = b.chunks_exact(4);
    for (x, y) in (&mut ia).zip(&mut ib) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut t = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ia.remainder().iter().zip(ib.remainder()) {
        t += x * y;
    }
    t
}

/// Per-chunk work buffers, reused from chunk to chunk (one set per rayon job).
#[derive(Default)]
pub(crate) struct Scratch {
    /// `D×n` columns of the chunk.
    xt: Vec<f64>,
    /// `K×n`: `ln π_c N(x_i)`, then `exp(· − max)`, then `r_ci`.
    lp: Vec<f64>,
    /// `n` maxima over the components.
    mx: Vec<f64>,
    /// `n` sums of `exp(· − max)`, then their reciprocals.
    s: Vec<f64>,
    /// `D×n` centred columns `x − μ_c`.
    dc: Vec<f64>,
    /// `D×n` weighted centred columns `r_c (x − μ_c)`.
    w: Vec<f64>,
    /// Whitening scratch for `D >` [`MAX_STACK_D`].
    y: Vec<f64>,
}

/// Sets `v` to `len` zeros, reusing its allocation.
fn zeroed(v: &mut Vec<f64>, len: usize) -> &mut [f64] {
    v.clear();
    v.resize(len, 0.0);
    v
}

/// Sets `v` to length `len`, reusing its allocation, for a buffer the caller overwrites
/// entirely (its old values are left in place, not zeroed).
fn sized(v: &mut Vec<f64>, len: usize) -> &mut [f64] {
    v.resize(len, 0.0);
    v
}

/// Which instruction set the passes may use.
///
/// Both paths run the same operations in the same order (Rust never contracts `a·b + c` into
/// a fused multiply-add, and the wider loops keep every reduction's order), so their results
/// are identical to the last bit; [`Simd::Auto`] is only faster. Tested in `kernel::tests`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Simd {
    /// The widest level the CPU has at run time (AVX-512, else AVX2 + FMA on x86-64 via
    /// `pulp`, else the build's baseline).
    Auto,
    /// The build's baseline instruction set only (SSE2 on x86-64): the reference.
    #[cfg_attr(not(test), allow(dead_code))]
    Scalar,
    /// AVX2 + FMA even where the CPU has AVX-512 (the four-lane kernel; the baseline without
    /// AVX2), so that tests on an AVX-512 machine check both vector paths.
    #[cfg_attr(not(test), allow(dead_code))]
    Avx2,
}

/// Components per block of the fixed-`D` log-density loop: each sample's columns and
/// maximum are loaded and stored once per block instead of once per component (more
/// components per block spill the substitutions' registers).
const DENS_BLOCK: usize = 4;

/// Components per block of the exponential loop (its `B` Horner chains run side by side).
const EXP_BLOCK: usize = 8;

/// Runs `body` with `const B` over consecutive blocks of at most `max` (≤ 8) of the `k`
/// components starting at `c0`, in component order.
macro_rules! for_comp_blocks {
    ($k:expr, $max:expr, |$c0:ident, $b:ident| $body:expr) => {{
        let k = $k;
        let mut $c0 = 0;
        while $c0 < k {
            let rest = (k - $c0).min($max);
            match rest {
                8 => {
                    const $b: usize = 8;
                    $body
                }
                7 => {
                    const $b: usize = 7;
                    $body
                }
                6 => {
                    const $b: usize = 6;
                    $body
                }
                5 => {
                    const $b: usize = 5;
                    $body
                }
                4 => {
                    const $b: usize = 4;
                    $body
                }
                3 => {
                    const $b: usize = 3;
                    $body
                }
                2 => {
                    const $b: usize = 2;
                    $body
                }
                _ => {
                    const $b: usize = 1;
                    $body
                }
            }
            $c0 += rest;
        }
    }};
}

/// `ln π_c N(x_i; μ_c, Σ_c)` for the `n` samples of one chunk stored as columns `cols`
/// (`D×n`), components `c0..c0 + B` into `lp` (`B×n`), and the running maximum over the
/// components `mx_i ← max(mx_i, ·)` in component order: `ln c_c − ½ |L⁻¹(x − μ)|²` by forward
/// substitution, the same operations in the same order as [`linalg::whitened_sq`].
#[inline(always)]
fn log_dens_block<const D: usize, const B: usize>(
    p: &Packed,
    c0: usize,
    cols: &[&[f64]; D],
    lp: &mut [f64],
    mx: &mut [f64],
) {
    let nr = mx.len();
    let cols: [&[f64]; D] = std::array::from_fn(|a| &cols[a][..nr]);
    let mu: [[f64; D]; B] =
        std::array::from_fn(|b| std::array::from_fn(|a| p.means[(c0 + b) * D + a]));
    let inv: [[f64; D]; B] =
        std::array::from_fn(|b| std::array::from_fn(|a| p.inv_diag[(c0 + b) * D + a]));
    let l: [[[f64; D]; D]; B] = std::array::from_fn(|b| {
        std::array::from_fn(|a| std::array::from_fn(|e| p.chol[(c0 + b) * D * D + a * D + e]))
    });
    let lc: [f64; B] = std::array::from_fn(|b| p.log_c[c0 + b]);
    let mut outs = lp.chunks_exact_mut(nr);
    let outs: [&mut [f64]; B] = std::array::from_fn(|_| &mut outs.next().expect("B rows")[..nr]);
    for i in 0..nr {
        let x: [f64; D] = std::array::from_fn(|a| cols[a][i]);
        // The B components' substitutions interleaved step by step (independent chains side
        // by side for the out-of-order window); each component's operations in its order.
        let mut y = [[0.0; D]; B];
        let mut q = [0.0; B];
        for a in 0..D {
            for b in 0..B {
                let mut t = x[a] - mu[b][a];
                for e in 0..a {
                    t -= l[b][a][e] * y[b][e];
                }
                let ya = t * inv[b][a];
                y[b][a] = ya;
                q[b] += ya * ya;
            }
        }
        let mut m = mx[i];
        for b in 0..B {
            let o = lc[b] - 0.5 * q[b];
            outs[b][i] = o;
            m = m.max(o);
        }
        mx[i] = m;
    }
}

/// `e_ci = exp(lp_ci − mx_i)` in place for `B` components (`lp`: `B×n`) and `s_i += e_ci` in
/// component order.
#[inline(always)]
fn exp_block<const B: usize>(lp: &mut [f64], mx: &[f64], s: &mut [f64]) {
    let nr = mx.len();
    let s = &mut s[..nr];
    let mut rows = lp.chunks_exact_mut(nr);
    let rows: [&mut [f64]; B] = std::array::from_fn(|_| &mut rows.next().expect("B rows")[..nr]);
    for i in 0..nr {
        let m = mx[i];
        let mut si = s[i];
        for b in 0..B {
            let e = exp_nonpos(rows[b][i] - m);
            rows[b][i] = e;
            si += e;
        }
        s[i] = si;
    }
}

/// As [`log_dens_block`] for one component of any `D` (no maximum).
#[inline(always)]
fn log_dens_any(p: &Packed, c: usize, xt: &[f64], out: &mut [f64], y_heap: &mut [f64]) {
    let d = p.d;
    let nr = out.len();
    let mu = &p.means[c * d..c * d + d];
    let l = &p.chol[c * d * d..(c + 1) * d * d];
    let inv = &p.inv_diag[c * d..c * d + d];
    let lc = p.log_c[c];
    for (i, o) in out.iter_mut().enumerate() {
        let x = |a: usize| xt[a * nr + i];
        let m = if d <= MAX_STACK_D {
            let mut y = [0.0; MAX_STACK_D];
            linalg::whitened_sq(d, x, mu, l, inv, &mut y)
        } else {
            linalg::whitened_sq(d, x, mu, l, inv, y_heap)
        };
        *o = lc - 0.5 * m;
    }
}

/// One component's M-step sums over a chunk for a fixed `D`, in one pass, from the
/// unnormalised `e_i` and `1/s_i` (`r_i = e_i · (1/s_i)`, the normalisation's product, not
/// stored), into component `c` of `st`: `N_c += Σ r_i`,
/// `s1_a += Σ r_i v_ia` and `s2_ab += Σ (r_i v_ia) v_ib` (`b ≥ a`), `v_i = x_i − μ_c`. Each
/// sum is accumulated exactly as [`sum4`] / [`dot4`] do (four interleaved lanes, combined as
/// `(l0 + l1) + (l2 + l3)`, then the remainder in order), so the result is bit-identical to
/// the generic path, without storing `v` and `r v`.
#[inline(always)]
fn stats_fixed<const D: usize, S: pulp::Simd>(
    simd: S,
    e: &[f64],
    inv_s: &[f64],
    cols: &[&[f64]; D],
    mu: &[f64; D],
    st: &mut ChunkStats,
    c: usize,
) {
    let inv_s = &inv_s[..e.len()];
    let r4 = e.as_chunks::<4>().0;
    let i4 = &inv_s.as_chunks::<4>().0[..r4.len()];
    let full = r4.len() * 4;
    let c4: [&[[f64; 4]]; D] = std::array::from_fn(|a| &cols[a].as_chunks::<4>().0[..r4.len()]);
    let folded = if S::F64_LANES == 4 {
        // One hardware vector per four lanes (AVX2): the same operations as below.
        // Plain 32-byte moves (the sizes match in this branch; pulp's partial loads are
        // masked and slower).
        let load = |x: &[f64; 4]| bytemuck::pod_read_unaligned::<S::f64s>(bytemuck::bytes_of(x));
        let fold = |v: S::f64s| {
            let l: [f64; 4] = bytemuck::pod_read_unaligned(bytemuck::bytes_of(&v));
            (l[0] + l[1]) + (l[2] + l[3])
        };
        let zero = simd.splat_f64s(0.0);
        let mus: [S::f64s; D] = std::array::from_fn(|a| simd.splat_f64s(mu[a]));
        let mut acc_n = zero;
        let mut acc1 = [zero; D];
        let mut acc2 = [[zero; D]; D];
        for (j, ev) in r4.iter().enumerate() {
            let rv = simd.mul_f64s(load(ev), load(&i4[j]));
            acc_n = simd.add_f64s(acc_n, rv);
            let mut v = [zero; D];
            let mut w = [zero; D];
            for a in 0..D {
                v[a] = simd.sub_f64s(load(&c4[a][j]), mus[a]);
                w[a] = simd.mul_f64s(rv, v[a]);
                acc1[a] = simd.add_f64s(acc1[a], w[a]);
            }
            for a in 0..D {
                for b in a..D {
                    acc2[a][b] = simd.add_f64s(acc2[a][b], simd.mul_f64s(w[a], v[b]));
                }
            }
        }
        let t1: [f64; D] = std::array::from_fn(|a| fold(acc1[a]));
        let t2: [[f64; D]; D] = std::array::from_fn(|a| std::array::from_fn(|b| fold(acc2[a][b])));
        (fold(acc_n), t1, t2)
    } else {
        let mut acc_n = L4::ZERO;
        let mut acc1 = [L4::ZERO; D];
        let mut acc2 = [[L4::ZERO; D]; D];
        for (j, ev) in r4.iter().enumerate() {
            let rv = L4::load(ev).mul(L4::load(&i4[j]));
            acc_n = acc_n.add(rv);
            let mut v = [L4::ZERO; D];
            let mut w = [L4::ZERO; D];
            for a in 0..D {
                v[a] = L4::load(&c4[a][j]).sub_scalar(mu[a]);
                w[a] = rv.mul(v[a]);
                acc1[a] = acc1[a].add(w[a]);
            }
            for a in 0..D {
                for b in a..D {
                    acc2[a][b] = acc2[a][b].add(w[a].mul(v[b]));
                }
            }
        }
        let t1: [f64; D] = std::array::from_fn(|a| acc1[a].fold());
        let t2: [[f64; D]; D] = std::array::from_fn(|a| std::array::from_fn(|b| acc2[a][b].fold()));
        (acc_n.fold(), t1, t2)
    };
    finish_stats::<D>(folded, full, e, inv_s, cols, mu, st, c);
}

/// [`stats_fixed`] on AVX-512, to the same bits: the products are formed eight samples at a
/// time, and each accumulator stays four lanes wide, adding the low half (samples `8j..8j+4`)
/// and then the high half (`8j+4..8j+8`), which is the four-lane loop's order exactly. A chunk
/// whose length is 4 mod 8 ends with one four-lane step, then the scalar remainder.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn stats_fixed_v4<const D: usize>(
    v4: pulp::x86::V4,
    e: &[f64],
    inv_s: &[f64],
    cols: &[&[f64]; D],
    mu: &[f64; D],
    st: &mut ChunkStats,
    c: usize,
) {
    use pulp::Simd;
    type F4 = pulp::f64x4;
    type F8 = pulp::f64x8;
    let v3: pulp::x86::V3 = *v4;
    let n = e.len();
    let inv_s = &inv_s[..n];
    let n8 = n / 8;
    let n4 = n / 4;
    let halves = |x: F8| -> [F4; 2] { bytemuck::cast(x) };
    let load8 = |x: &[f64], j: usize| -> F8 {
        bytemuck::pod_read_unaligned(bytemuck::cast_slice(&x[8 * j..8 * j + 8]))
    };
    let load4 = |x: &[f64], j: usize| -> F4 {
        bytemuck::pod_read_unaligned(bytemuck::cast_slice(&x[4 * j..4 * j + 4]))
    };
    let fold = |v: F4| {
        let l: [f64; 4] = bytemuck::cast(v);
        (l[0] + l[1]) + (l[2] + l[3])
    };
    let zero = v3.splat_f64x4(0.0);
    let mus8: [F8; D] = std::array::from_fn(|a| v4.splat_f64x8(mu[a]));
    let mus4: [F4; D] = std::array::from_fn(|a| v3.splat_f64x4(mu[a]));
    let mut acc_n = zero;
    let mut acc1 = [zero; D];
    let mut acc2 = [[zero; D]; D];
    for j in 0..n8 {
        let rv = v4.mul_f64s(load8(e, j), load8(inv_s, j));
        let mut v = [v4.splat_f64x8(0.0); D];
        let mut w = [v4.splat_f64x8(0.0); D];
        for a in 0..D {
            v[a] = v4.sub_f64s(load8(cols[a], j), mus8[a]);
            w[a] = v4.mul_f64s(rv, v[a]);
        }
        let [r0, r1] = halves(rv);
        acc_n = v3.add_f64s(v3.add_f64s(acc_n, r0), r1);
        for a in 0..D {
            let [w0, w1] = halves(w[a]);
            acc1[a] = v3.add_f64s(v3.add_f64s(acc1[a], w0), w1);
        }
        for a in 0..D {
            for b in a..D {
                let [p0, p1] = halves(v4.mul_f64s(w[a], v[b]));
                acc2[a][b] = v3.add_f64s(v3.add_f64s(acc2[a][b], p0), p1);
            }
        }
    }
    if n4 > 2 * n8 {
        // One more block of four (the same operations as the four-lane loop).
        let j = 2 * n8;
        let rv = v3.mul_f64s(load4(e, j), load4(inv_s, j));
        acc_n = v3.add_f64s(acc_n, rv);
        let mut v = [zero; D];
        let mut w = [zero; D];
        for a in 0..D {
            v[a] = v3.sub_f64s(load4(cols[a], j), mus4[a]);
            w[a] = v3.mul_f64s(rv, v[a]);
            acc1[a] = v3.add_f64s(acc1[a], w[a]);
        }
        for a in 0..D {
            for b in a..D {
                acc2[a][b] = v3.add_f64s(acc2[a][b], v3.mul_f64s(w[a], v[b]));
            }
        }
    }
    let folded = (
        fold(acc_n),
        std::array::from_fn(|a| fold(acc1[a])),
        std::array::from_fn(|a| std::array::from_fn(|b| fold(acc2[a][b]))),
    );
    finish_stats::<D>(folded, 4 * n4, e, inv_s, cols, mu, st, c);
}

/// The end of [`stats_fixed`] and [`stats_fixed_v4`]: the folded lane sums `(N, s1, s2)`, then
/// the samples from `from` on one by one in order, added into component `c` of `st`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn finish_stats<const D: usize>(
    (mut tn, mut t1, mut t2): (f64, [f64; D], [[f64; D]; D]),
    from: usize,
    e: &[f64],
    inv_s: &[f64],
    cols: &[&[f64]; D],
    mu: &[f64; D],
    st: &mut ChunkStats,
    c: usize,
) {
    for j in from..e.len() {
        let rj = e[j] * inv_s[j];
        tn += rj;
        let v: [f64; D] = std::array::from_fn(|a| cols[a][j] - mu[a]);
        let w: [f64; D] = std::array::from_fn(|a| rj * v[a]);
        for a in 0..D {
            t1[a] += w[a];
            for b in a..D {
                t2[a][b] += w[a] * v[b];
            }
        }
    }
    st.nk[c] += tn;
    let s1 = &mut st.s1[c * D..(c + 1) * D];
    let s2 = &mut st.s2[c * D * D..(c + 1) * D * D];
    for a in 0..D {
        s1[a] += t1[a];
        for b in a..D {
            s2[a * D + b] += t2[a][b];
        }
    }
}

/// Four lanes as four scalars (not an array, so they stay in registers and the compiler packs
/// each operation into one 4-wide instruction). Lane `l` accumulates samples `4j + l`.
#[derive(Clone, Copy)]
struct L4(f64, f64, f64, f64);

impl L4 {
    const ZERO: L4 = L4(0.0, 0.0, 0.0, 0.0);

    #[inline(always)]
    fn load(x: &[f64; 4]) -> L4 {
        L4(x[0], x[1], x[2], x[3])
    }

    #[inline(always)]
    fn add(self, o: L4) -> L4 {
        L4(self.0 + o.0, self.1 + o.1, self.2 + o.2, self.3 + o.3)
    }

    #[inline(always)]
    fn mul(self, o: L4) -> L4 {
        L4(self.0 * o.0, self.1 * o.1, self.2 * o.2, self.3 * o.3)
    }

    #[inline(always)]
    fn sub_scalar(self, m: f64) -> L4 {
        L4(self.0 - m, self.1 - m, self.2 - m, self.3 - m)
    }

    /// `(l0 + l1) + (l2 + l3)`, the combination of [`sum4`] and [`dot4`].
    #[inline(always)]
    fn fold(self) -> f64 {
        (self.0 + self.1) + (self.2 + self.3)
    }
}

/// The chunk kernel, column-wise: the chunk is transposed so that every loop runs over the
/// samples of the chunk (contiguous, vectorisable), component after component. `DC > 0`
/// fixes the dimension at compile time (`DC = 0`: any `D`).
#[inline(always)]
fn chunk_pass<const DC: usize, S: pulp::Simd>(
    simd: S,
    p: &Packed,
    rows: &[f64],
    first_row: usize,
    mode: Mode,
    resp: Option<&mut [f64]>,
    sc: &mut Scratch,
) -> ChunkStats {
    let d = if DC > 0 { DC } else { p.d };
    let k = p.k;
    let nr = rows.len() / d;
    // The exponentials (and on AVX-512 the M-step sums) are written out on vectors of the
    // dispatched width: 4 lanes under pulp's `V3`, 8 under `V4`.
    #[cfg(target_arch = "x86_64")]
    let (v3, v4) = (
        (S::F64_LANES == 4).then(pulp::x86::V3::try_new).flatten(),
        (S::F64_LANES == 8).then(pulp::x86::V4::try_new).flatten(),
    );
    #[cfg(not(target_arch = "x86_64"))]
    let (v3, v4): (Option<()>, Option<()>) = (None, None);
    let mut st = if mode == Mode::Stats {
        ChunkStats::zeros(d, k)
    } else {
        ChunkStats::zeros(0, 0)
    };
    // xt[a][i]: column a of the chunk (every entry written below).
    let xt = sized(&mut sc.xt, d * nr);
    if DC > 0 {
        for (i, x) in rows.chunks_exact(DC).enumerate() {
            for a in 0..DC {
                xt[a * nr + i] = x[a];
            }
        }
    } else {
        for (i, x) in rows.chunks_exact(d).enumerate() {
            for a in 0..d {
                xt[a * nr + i] = x[a];
            }
        }
    }
    let xt = &*xt;
    // lp[c][i] = ln π_c + ln N(x_i; μ_c, Σ_c), later exp(lp − max) (and then r_ci for any D).
    let lp = sized(&mut sc.lp, k * nr);
    let mx = sized(&mut sc.mx, nr);
    mx.fill(f64::NEG_INFINITY);
    let s = zeroed(&mut sc.s, nr);
    if DC > 0 {
        // Fixed D: the log-densities and the running maximum in one loop, and the
        // exponentials with their sums, each over blocks of components.
        let cols: [&[f64]; DC] = std::array::from_fn(|a| &xt[a * nr..(a + 1) * nr]);
        for_comp_blocks!(k, DENS_BLOCK, |c0, B| log_dens_block::<DC, B>(
            p,
            c0,
            &cols,
            &mut lp[c0 * nr..(c0 + B) * nr],
            mx
        ));
        match (v3, v4) {
            #[cfg(target_arch = "x86_64")]
            (_, Some(v4)) => {
                let ek = ExpV4::new(v4);
                let ek = std::hint::black_box(&ek);
                for_comp_blocks!(k, EXP_BLOCK, |c0, B| exp_block_v4::<B>(
                    v4,
                    ek,
                    &mut lp[c0 * nr..(c0 + B) * nr],
                    mx,
                    s
                ));
            }
            #[cfg(target_arch = "x86_64")]
            (Some(v3), _) => {
                // The constants in memory, read as full-vector operands.
                let ek = ExpV3::new(v3);
                let ek = std::hint::black_box(&ek);
                for_comp_blocks!(k, EXP_BLOCK, |c0, B| exp_block_v3::<B>(
                    v3,
                    ek,
                    &mut lp[c0 * nr..(c0 + B) * nr],
                    mx,
                    s
                ));
            }
            #[allow(unreachable_patterns)]
            _ => for_comp_blocks!(k, EXP_BLOCK, |c0, B| exp_block::<B>(
                &mut lp[c0 * nr..(c0 + B) * nr],
                mx,
                s
            )),
        }
    } else {
        let y_heap = zeroed(&mut sc.y, if d > MAX_STACK_D { d } else { 0 });
        for (c, out) in lp.chunks_exact_mut(nr).enumerate() {
            log_dens_any(p, c, xt, out, y_heap);
        }
        for lpc in lp.chunks_exact(nr) {
            for (m, v) in mx.iter_mut().zip(lpc) {
                *m = m.max(*v);
            }
        }
        for lpc in lp.chunks_exact_mut(nr) {
            for ((e, m), si) in lpc.iter_mut().zip(&*mx).zip(s.iter_mut()) {
                *e = exp_nonpos(*e - m);
                *si += *e;
            }
        }
    }
    // Σ_i ln p(x_i) = Σ_i max_i + Σ_i ln s_i, with s_i ∈ [1, K]: one logarithm per group of
    // LN_GROUP samples, of the product of their s_i (≤ K^8, no overflow for K < 10^38).
    st.ll += sum4(mx)
        + s.chunks(LN_GROUP)
            .map(|g| g.iter().product::<f64>().ln())
            .sum::<f64>();
    for (i, m) in mx.iter().enumerate() {
        if *m < st.worst.0 {
            st.worst = (*m, first_row + i);
        }
    }
    for v in s.iter_mut() {
        *v = 1.0 / *v;
    }
    let s = &*s;
    if DC > 0 {
        // r_ci = e_ci · (1/s_i), formed where it is used (not stored back).
        if let Some(out) = resp {
            for (c, lpc) in lp.chunks_exact(nr).enumerate() {
                for (i, (e, inv_s)) in lpc.iter().zip(s).enumerate() {
                    out[i * k + c] = e * inv_s;
                }
            }
        }
        if mode == Mode::Stats {
            let cols: [&[f64]; DC] = std::array::from_fn(|a| &xt[a * nr..(a + 1) * nr]);
            for (c, e) in lp.chunks_exact(nr).enumerate() {
                let mu: [f64; DC] = std::array::from_fn(|a| p.means[c * DC + a]);
                match v4 {
                    #[cfg(target_arch = "x86_64")]
                    Some(v4) => stats_fixed_v4::<DC>(v4, e, s, &cols, &mu, &mut st, c),
                    _ => stats_fixed::<DC, S>(simd, e, s, &cols, &mu, &mut st, c),
                }
            }
        }
        return st;
    }
    for lpc in lp.chunks_exact_mut(nr) {
        for (r, inv_s) in lpc.iter_mut().zip(s) {
            *r *= inv_s;
        }
    }
    if let Some(out) = resp {
        for (c, lpc) in lp.chunks_exact(nr).enumerate() {
            for (i, r) in lpc.iter().enumerate() {
                out[i * k + c] = *r;
            }
        }
    }
    if mode == Mode::Stats {
        let dc = zeroed(&mut sc.dc, d * nr);
        let w = zeroed(&mut sc.w, d * nr);
        for (c, r) in lp.chunks_exact(nr).enumerate() {
            st.nk[c] += sum4(r);
            let mu = &p.means[c * d..c * d + d];
            for a in 0..d {
                let xa = &xt[a * nr..(a + 1) * nr];
                let da = &mut dc[a * nr..(a + 1) * nr];
                let wa = &mut w[a * nr..(a + 1) * nr];
                let mua = mu[a];
                for (((dv, wv), xv), rv) in da.iter_mut().zip(wa.iter_mut()).zip(xa).zip(r) {
                    let v = xv - mua;
                    *dv = v;
                    *wv = rv * v;
                }
                st.s1[c * d + a] += sum4(wa);
            }
            for a in 0..d {
                for b in a..d {
                    st.s2[c * d * d + a * d + b] +=
                        dot4(&w[a * nr..(a + 1) * nr], &dc[b * nr..(b + 1) * nr]);
                }
            }
        }
    }
    st
}

/// One chunk's arguments, run by `pulp` inside a function compiled for the detected
/// instruction set (everything below is `#[inline(always)]`, so it is compiled there too).
struct ChunkOp<'a> {
    p: &'a Packed,
    rows: &'a [f64],
    first_row: usize,
    mode: Mode,
    resp: Option<&'a mut [f64]>,
    sc: &'a mut Scratch,
}

impl pulp::WithSimd for ChunkOp<'_> {
    type Output = ChunkStats;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) -> ChunkStats {
        self.run(simd)
    }
}

impl ChunkOp<'_> {
    /// Dispatches on the dimension: small `D` get fully unrolled loops.
    #[inline(always)]
    fn run<S: pulp::Simd>(self, simd: S) -> ChunkStats {
        let ChunkOp {
            p,
            rows,
            first_row,
            mode,
            resp,
            sc,
        } = self;
        match p.d {
            1 => chunk_pass::<1, S>(simd, p, rows, first_row, mode, resp, sc),
            2 => chunk_pass::<2, S>(simd, p, rows, first_row, mode, resp, sc),
            3 => chunk_pass::<3, S>(simd, p, rows, first_row, mode, resp, sc),
            4 => chunk_pass::<4, S>(simd, p, rows, first_row, mode, resp, sc),
            _ => chunk_pass::<0, S>(simd, p, rows, first_row, mode, resp, sc),
        }
    }
}

/// Runs one chunk on the instruction set `simd`.
fn chunk_pass_dispatch(
    simd: Simd,
    p: &Packed,
    rows: &[f64],
    first_row: usize,
    mode: Mode,
    resp: Option<&mut [f64]>,
    sc: &mut Scratch,
) -> ChunkStats {
    let op = ChunkOp {
        p,
        rows,
        first_row,
        mode,
        resp,
        sc,
    };
    match simd {
        Simd::Auto => pulp::Arch::new().dispatch(op),
        Simd::Scalar => op.run(pulp::Scalar),
        #[cfg(target_arch = "x86_64")]
        Simd::Avx2 => match pulp::x86::V3::try_new() {
            Some(v3) => pulp::Simd::vectorize(v3, op),
            None => op.run(pulp::Scalar),
        },
        #[cfg(not(target_arch = "x86_64"))]
        Simd::Avx2 => op.run(pulp::Scalar),
    }
}

/// The nearest centre of every sample of one chunk, for k-means (internal to [`nearest_centres`]).
struct NearestOp<'a> {
    centres: &'a [f64],
    d: usize,
    rows: &'a [f64],
    labels: &'a mut [usize],
    sc: &'a mut Scratch,
}

impl pulp::WithSimd for NearestOp<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.run();
    }
}

impl NearestOp<'_> {
    #[inline(always)]
    fn run(self) {
        match self.d {
            1 => self.run_d::<1>(),
            2 => self.run_d::<2>(),
            3 => self.run_d::<3>(),
            4 => self.run_d::<4>(),
            _ => self.run_d::<0>(),
        }
    }

    /// `v = Σ_a (x_a − m_a)²` summed in coordinate order, kept if strictly smaller (so the
    /// first centre wins ties), exactly as a row-by-row scan. For `D ≤ 4` the rows go in
    /// blocks of [`NEAREST_LANES`], every centre visited with the block's best distances and
    /// labels in registers (one pass over the rows, not one per centre); otherwise column-wise,
    /// centre after centre.
    #[inline(always)]
    fn run_d<const DC: usize>(self) {
        let NearestOp {
            centres,
            d,
            rows,
            labels,
            sc,
        } = self;
        let d = if DC > 0 { DC } else { d };
        let nr = rows.len() / d;
        let labels = &mut labels[..nr];
        if DC > 0 {
            const L: usize = NEAREST_LANES;
            let mut blocks = rows.chunks_exact(L * DC);
            let mut out = labels.chunks_exact_mut(L);
            for (block, lab_out) in blocks.by_ref().zip(out.by_ref()) {
                lab_out.copy_from_slice(&nearest_block::<DC>(centres, block));
            }
            // The last rows through a zero-padded block (each lane is computed on its own).
            let rest = blocks.remainder();
            if !rest.is_empty() {
                let mut padded = [0.0; NEAREST_LANES * 4];
                padded[..rest.len()].copy_from_slice(rest);
                let lab = nearest_block::<DC>(centres, &padded[..L * DC]);
                let tail = out.into_remainder();
                tail.copy_from_slice(&lab[..tail.len()]);
            }
            return;
        }
        let xt = zeroed(&mut sc.xt, d * nr);
        for (i, x) in rows.chunks_exact(d).enumerate() {
            for a in 0..d {
                xt[a * nr + i] = x[a];
            }
        }
        let xt = &*xt;
        let best = zeroed(&mut sc.mx, nr);
        best.fill(f64::INFINITY);
        labels.fill(0);
        for (c, m) in centres.chunks_exact(d).enumerate() {
            let dist = zeroed(&mut sc.s, nr);
            for (a, ma) in m.iter().enumerate() {
                for (v, x) in dist.iter_mut().zip(&xt[a * nr..(a + 1) * nr]) {
                    let t = x - ma;
                    *v += t * t;
                }
            }
            for ((b, l), v) in best.iter_mut().zip(labels.iter_mut()).zip(&*dist) {
                if *v < *b {
                    *b = *v;
                    *l = c;
                }
            }
        }
    }
}

/// Rows per block of the nearest-centre kernel for `D ≤ 4` (two AVX2 vectors).
const NEAREST_LANES: usize = 8;

/// The index of the nearest of `centres` for each of the [`NEAREST_LANES`] rows of `block`
/// (`D` values per row), the first on ties: every centre visited with the rows' best
/// distances and labels in registers.
#[inline(always)]
fn nearest_block<const D: usize>(centres: &[f64], block: &[f64]) -> [usize; NEAREST_LANES] {
    const L: usize = NEAREST_LANES;
    let x: [[f64; L]; D] = std::array::from_fn(|a| std::array::from_fn(|l| block[l * D + a]));
    let mut best = [f64::INFINITY; L];
    let mut lab = [0usize; L];
    for (c, m) in centres.chunks_exact(D).enumerate() {
        let mut v = [0.0; L];
        for l in 0..L {
            let t = x[0][l] - m[0];
            v[l] = t * t;
        }
        for a in 1..D {
            for l in 0..L {
                let t = x[a][l] - m[a];
                v[l] += t * t;
            }
        }
        for l in 0..L {
            if v[l] < best[l] {
                best[l] = v[l];
                lab[l] = c;
            }
        }
    }
    lab
}

/// For every sample (row) of `rows`, the index of the nearest of the `centres` (`K×D`
/// row-major) in squared Euclidean distance, the first on ties, into `labels`
/// (`labels.len() ≥ rows.len() / d`). Vectorised like the E-step (run-time AVX2 dispatch);
/// the distances are summed in coordinate order, so the labels do not depend on the path.
pub(crate) fn nearest_centres(
    simd: Simd,
    centres: &[f64],
    d: usize,
    rows: &[f64],
    labels: &mut [usize],
    sc: &mut Scratch,
) {
    let op = NearestOp {
        centres,
        d,
        rows,
        labels,
        sc,
    };
    match simd {
        Simd::Auto => pulp::Arch::new().dispatch(op),
        Simd::Scalar | Simd::Avx2 => op.run(),
    }
}

/// Runs `f(scratch, first_row, chunk)` on fixed chunks of [`CHUNK_ROWS`] samples, on rayon
/// if `parallel` (one [`Scratch`] per rayon job), and returns the results in chunk order.
pub(crate) fn map_chunks<T, F>(rows: &[f64], d: usize, parallel: bool, f: F) -> Vec<T>
where
    T: Send,
    F: Fn(&mut Scratch, usize, &[f64]) -> T + Sync + Send,
{
    let len = CHUNK_ROWS * d;
    if parallel {
        rows.par_chunks(len)
            .enumerate()
            .map_init(Scratch::default, |sc, (i, c)| f(sc, i * CHUNK_ROWS, c))
            .collect()
    } else {
        let mut sc = Scratch::default();
        rows.chunks(len)
            .enumerate()
            .map(|(i, c)| f(&mut sc, i * CHUNK_ROWS, c))
            .collect()
    }
}

/// A full pass over the samples; partial sums combined in chunk order.
pub(crate) fn pass(p: &Packed, rows: &[f64], mode: Mode, parallel: bool) -> ChunkStats {
    pass_with(Simd::Auto, p, rows, mode, parallel)
}

/// [`pass`] on the given instruction set.
pub(crate) fn pass_with(
    simd: Simd,
    p: &Packed,
    rows: &[f64],
    mode: Mode,
    parallel: bool,
) -> ChunkStats {
    let parts = map_chunks(rows, p.d, parallel, |sc, first, c| {
        chunk_pass_dispatch(simd, p, c, first, mode, None, sc)
    });
    let mut total = if mode == Mode::Stats {
        ChunkStats::zeros(p.d, p.k)
    } else {
        ChunkStats::zeros(0, 0)
    };
    for part in &parts {
        total.add(part);
    }
    total
}

/// Responsibilities `N×K` row-major, and the total log-likelihood.
pub(crate) fn responsibilities(p: &Packed, rows: &[f64], parallel: bool) -> (Vec<f64>, f64) {
    responsibilities_with(Simd::Auto, p, rows, parallel)
}

/// [`responsibilities`] on the given instruction set.
pub(crate) fn responsibilities_with(
    simd: Simd,
    p: &Packed,
    rows: &[f64],
    parallel: bool,
) -> (Vec<f64>, f64) {
    let n = rows.len() / p.d;
    let mut resp = vec![0.0; n * p.k];
    let chunk_len = CHUNK_ROWS * p.d;
    let resp_len = CHUNK_ROWS * p.k;
    let run = |sc: &mut Scratch, (i, (c, r)): (usize, (&[f64], &mut [f64]))| {
        chunk_pass_dispatch(simd, p, c, i * CHUNK_ROWS, Mode::LogLik, Some(r), sc).ll
    };
    let lls: Vec<f64> = if parallel {
        rows.par_chunks(chunk_len)
            .zip(resp.par_chunks_mut(resp_len))
            .enumerate()
            .map_init(Scratch::default, run)
            .collect()
    } else {
        let mut sc = Scratch::default();
        rows.chunks(chunk_len)
            .zip(resp.chunks_mut(resp_len))
            .enumerate()
            .map(|x| run(&mut sc, x))
            .collect()
    };
    let ll = lls.iter().sum();
    (resp, ll)
}

#[cfg(test)]
mod tests;
