//! Vectorised elementary functions shared by the numerical crates (issue 23): `exp(x)` for
//! `x ≤ 0` to 2 ulp, branch- and table-free, as a scalar function ([`exp_nonpos`]), as 4-lane
//! AVX2 + FMA vectors ([`exp_nonpos_v3`], for kernels already running under pulp's `V3`), as
//! 8-lane AVX-512 vectors ([`exp_nonpos_v4`], under `V4`), and over a slice with run-time CPU
//! detection ([`exp_nonpos_in_place`], AVX2). Every path performs the same IEEE operations in
//! the same order per value, so all of them give the same bits on any CPU (the fused
//! multiply-adds are exactly rounded in hardware and in software alike).
//!
//! Users: mp-gmm's E-step (the log-sum-exp weights) and mp-gp's kernel fill on its large path.
//!
//! Not here: positive arguments and other functions; the slice function stays on AVX2 (its
//! user, mp-gp's kernel fill, is a small share of a GP evaluation).

/// [`exp_nonpos`]'s `1/ln 2`.
pub const EXP_INV_LN2: f64 = std::f64::consts::LOG2_E;
/// [`exp_nonpos`]'s `ln 2`, high part (fdlibm ln2HI: `n·LN2_HI` is exact for `|n| < 2^11`).
pub const EXP_LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
/// [`exp_nonpos`]'s `ln 2`, low part (fdlibm ln2LO).
pub const EXP_LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// [`exp_nonpos`]'s shifter `1.5 · 2^52`: adding it rounds to an integer.
pub const EXP_SHIFTER: f64 = 6_755_399_441_055_744.0;
/// [`exp_nonpos`]'s polynomial coefficients `1/k!`, `k = 0..=13`, correctly rounded.
pub const EXP_C: [f64; 14] = [
    1.0,
    1.0,
    0.5,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5040.0,
    1.0 / 40320.0,
    1.0 / 362_880.0,
    1.0 / 3_628_800.0,
    1.0 / 39_916_800.0,
    1.0 / 479_001_600.0,
    1.0 / 6_227_020_800.0,
];

/// `exp(x)` for `x ≤ 0`, to 2 ulp, branch- and table-free so that loops over it vectorise
/// (AVX2 has no fast gather, so a table lookup would keep the loop scalar).
///
/// Range reduction `x = n ln2 + r`, `|r| ≤ ln2/2`, with `ln2` split in two (Cody–Waite, the
/// fdlibm constants: `n·LN2_HI` is exact for `|n| < 2^11`), then `exp(x) = 2^n · p(r)` with
/// the degree-13 Taylor polynomial `p` in Horner form with fused multiply-adds (truncation
/// below 6e-18 relative).
/// Arguments below −708 return 0 (true value < 3.3e-308), so `2^n` is always normal;
/// `x = 0` returns exactly 1. Positive arguments are outside its contract (the result is
/// then wrong, not a panic). Tested against `f64::exp` over `[−708, 0]` (≤ 2 ulp).
///
/// ```
/// let e = mp_simd::exp_nonpos(-1.0);
/// assert!((e - (-1.0_f64).exp()).abs() <= 2.0 * f64::EPSILON * e);
/// assert_eq!(mp_simd::exp_nonpos(0.0), 1.0);
/// ```
#[inline(always)]
pub fn exp_nonpos(x: f64) -> f64 {
    let xc = x.max(-708.0);
    let t = xc * EXP_INV_LN2 + EXP_SHIFTER;
    let n = t - EXP_SHIFTER;
    let r = (xc - n * EXP_LN2_HI) - n * EXP_LN2_LO;
    let mut p = EXP_C[13];
    for c in EXP_C[..13].iter().rev() {
        // Fused multiply-add: one instruction on AVX2 + FMA, and an exactly rounded result
        // (the same bits) on any CPU.
        p = p.mul_add(r, *c);
    }
    // n ∈ [−1021, 0]: the low bits of t hold n in two's complement, and n + 1023 ≥ 2 is the
    // biased exponent of 2^n.
    let ni = (t.to_bits() as i64).wrapping_sub(EXP_SHIFTER.to_bits() as i64);
    let scale = f64::from_bits(((ni + 1023) as u64) << 52);
    let y = p * scale;
    if x < -708.0 { 0.0 } else { y }
}

/// Defines the constants struct and the `N`-vector exponential of one vector width: the same
/// code for AVX2 (`f64x4`) and AVX-512 (`f64x8`), so that both perform [`exp_nonpos`]'s IEEE
/// operations in its order, lane by lane.
macro_rules! exp_vectors {
    (
        $(#[$sdoc:meta])* struct $k:ident;
        $(#[$fdoc:meta])* fn $name:ident;
        simd $simd:ty, $f:ty, $u:ty,
        $splat_f:ident, $splat_u:ident, $fma:ident, $shl:ident, $select:ident, $lt:ident
    ) => {
        $(#[$sdoc])*
        #[cfg(target_arch = "x86_64")]
        pub struct $k {
            c: [$f; 14],
            inv_ln2: $f,
            ln2_hi: $f,
            ln2_lo: $f,
            shifter: $f,
            lo: $f,
            zero: $f,
            /// `(1023 − bits(SHIFTER)) << 52` (wrapping): `2^n` has the bits
            /// `(bits(t) << 52) + bias`.
            bias: $u,
        }

        #[cfg(target_arch = "x86_64")]
        impl $k {
            /// The constants, splatted on `simd`'s instruction set (inlined, so that it is
            /// compiled with the caller's vector code).
            #[inline(always)]
            pub fn new(simd: $simd) -> Self {
                let sp = |x: f64| simd.$splat_f(x);
                $k {
                    c: std::array::from_fn(|i| sp(EXP_C[i])),
                    inv_ln2: sp(EXP_INV_LN2),
                    ln2_hi: sp(EXP_LN2_HI),
                    ln2_lo: sp(EXP_LN2_LO),
                    shifter: sp(EXP_SHIFTER),
                    lo: sp(-708.0),
                    zero: sp(0.0),
                    bias: simd.$splat_u(
                        1023_u64
                            .wrapping_sub(EXP_SHIFTER.to_bits())
                            .wrapping_shl(52),
                    ),
                }
            }
        }

        $(#[$fdoc])*
        #[cfg(target_arch = "x86_64")]
        #[inline(always)]
        pub fn $name<const N: usize>(simd: $simd, x: [$f; N], k: &$k) -> [$f; N] {
            use pulp::Simd;
            // max(x, −708) with maxpd's rule (the second operand if either is NaN): −708 for
            // NaN, as f64::max.
            let xc: [$f; N] = std::array::from_fn(|i| simd.max_f64s(x[i], k.lo));
            let t: [$f; N] =
                std::array::from_fn(|i| simd.add_f64s(simd.mul_f64s(xc[i], k.inv_ln2), k.shifter));
            let r: [$f; N] = std::array::from_fn(|i| {
                let n = simd.sub_f64s(t[i], k.shifter);
                simd.sub_f64s(
                    simd.sub_f64s(xc[i], simd.mul_f64s(n, k.ln2_hi)),
                    simd.mul_f64s(n, k.ln2_lo),
                )
            });
            let mut p = [k.c[13]; N];
            for c in (0..13).rev() {
                for i in 0..N {
                    p[i] = simd.$fma(p[i], r[i], k.c[c]);
                }
            }
            std::array::from_fn(|i| {
                let tb: $u = bytemuck::cast(t[i]);
                let scale = simd.add_u64s(simd.$shl::<52>(tb), k.bias);
                let y = simd.mul_f64s(p[i], bytemuck::cast(scale));
                simd.$select(simd.$lt(x[i], k.lo), k.zero, y)
            })
        }
    };
}

exp_vectors! {
    /// [`exp_nonpos`]'s constants as AVX2 vectors, read from memory by the vector loop (full
    /// 4-lane operands folded into the arithmetic, instead of a broadcast per use).
    struct ExpV3;
    /// [`exp_nonpos`] on `N` vectors of four lanes, the same IEEE operations in the same order
    /// per lane; the `N` evaluations are interleaved step by step, so that the out-of-order
    /// window holds `N` independent Horner chains (one chain is ~85 cycles of latency). Call it
    /// from code already running under `v3` (inside `V3::vectorize`), where it inlines.
    fn exp_nonpos_v3;
    simd pulp::x86::V3, pulp::f64x4, pulp::u64x4,
    splat_f64x4, splat_u64x4, mul_add_f64s, shl_const_u64x4, select_f64x4, cmp_lt_f64x4
}

exp_vectors! {
    /// [`exp_nonpos`]'s constants as AVX-512 vectors (see [`ExpV3`]).
    struct ExpV4;
    /// [`exp_nonpos_v3`] on `N` vectors of eight lanes (AVX-512), the same IEEE operations in
    /// the same order per lane, so the same bits as [`exp_nonpos`]. Call it from code already
    /// running under `v4` (inside `V4::vectorize`), where it inlines.
    fn exp_nonpos_v4;
    simd pulp::x86::V4, pulp::f64x8, pulp::u64x8,
    splat_f64x8, splat_u64x8, mul_add_f64x8, shl_const_u64x8, select_f64x8, cmp_lt_f64x8
}

/// Vectors per step of [`exp_nonpos_in_place`]'s AVX2 loop (16 values: four Horner chains).
const IN_PLACE_VECTORS: usize = 4;

/// `x ← exp_nonpos(x)` for every element: 16 at a time on AVX2 + FMA when the CPU has them
/// (detected at run time), the rest and other CPUs through [`exp_nonpos`]; the same bits
/// either way.
///
/// ```
/// let mut v = [0.0, -0.5, -1.0, -800.0];
/// mp_simd::exp_nonpos_in_place(&mut v);
/// assert_eq!(v, [1.0, mp_simd::exp_nonpos(-0.5), mp_simd::exp_nonpos(-1.0), 0.0]);
/// ```
pub fn exp_nonpos_in_place(xs: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if let Some(v3) = pulp::x86::V3::try_new() {
        v3.vectorize(
            #[inline(always)]
            || exp_in_place_v3(v3, xs),
        );
        return;
    }
    exp_in_place_scalar(xs);
}

/// [`exp_nonpos_in_place`] without the vector path (the reference its tests compare with).
pub fn exp_in_place_scalar(xs: &mut [f64]) {
    for x in xs {
        *x = exp_nonpos(*x);
    }
}

#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn exp_in_place_v3(v3: pulp::x86::V3, xs: &mut [f64]) {
    const N: usize = IN_PLACE_VECTORS;
    let k = ExpV3::new(v3);
    let (blocks, tail) = xs.as_chunks_mut::<{ 4 * N }>();
    for b in blocks {
        let x: [pulp::f64x4; N] = std::array::from_fn(|i| {
            bytemuck::cast([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]])
        });
        let e = exp_nonpos_v3::<N>(v3, x, &k);
        for (i, ei) in e.into_iter().enumerate() {
            let ei: [f64; 4] = bytemuck::cast(ei);
            b[4 * i..4 * i + 4].copy_from_slice(&ei);
        }
    }
    exp_in_place_scalar(tail);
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
        // Densely over two periods of the reduction, where the polynomial's error shows.
        for i in 0..400_000 {
            let x = -(i as f64) * 3.5e-6;
            let want = x.exp();
            worst = worst.max(((exp_nonpos(x) - want) / want).abs());
        }
        assert!(worst < 2.0 * f64::EPSILON, "worst relative error {worst:e}");
        assert_eq!(exp_nonpos(0.0), 1.0);
        assert_eq!(exp_nonpos(-800.0), 0.0);
        assert_eq!(exp_nonpos(f64::NEG_INFINITY), 0.0);
    }

    /// The slice function gives the scalar function's bits at every length (the vector
    /// blocks, the tail, both), on edge values included.
    #[test]
    fn in_place_equals_the_scalar_function_to_the_bit() {
        let edges = [
            0.0,
            -0.0,
            -1e-300,
            -708.0,
            -708.000_000_1,
            -745.2,
            -1e6,
            f64::NEG_INFINITY,
        ];
        for len in 0..70 {
            let v: Vec<f64> = (0..len)
                .map(|i| {
                    if i % 7 == 3 {
                        edges[i % edges.len()]
                    } else {
                        -(i as f64) * 0.731 - 1e-3 * (i * i) as f64
                    }
                })
                .collect();
            let mut fast = v.clone();
            exp_nonpos_in_place(&mut fast);
            let want: Vec<u64> = v.iter().map(|&x| exp_nonpos(x).to_bits()).collect();
            assert_eq!(
                fast.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                want,
                "len {len}"
            );
        }
    }
}
