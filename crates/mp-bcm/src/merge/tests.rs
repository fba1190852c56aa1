//! Sharded fusion (statistics, merge, finish) against single-machine [`Bcm::fuse`].
//!
//! Tolerances: a left fold over one-expert shards in expert order performs exactly the
//! additions of `fuse`, so its result is compared bit for bit (`Debug` strings, which tell
//! `-0.0` from `0.0`). Any other split or merge order changes only the order of the sums'
//! additions; it is compared with `|a − b| ≤ 1e-12 (1 + max(|a|, |b|))` on inputs whose fused
//! precision does not cancel badly (expert variances below half the prior's), and bit for bit on
//! dyadic inputs whose sums are exact in every order (which lets BCM's fallback be tested under
//! arbitrary merges).

use proptest::prelude::*;

use crate::{Bcm, BcmError, BcmParams, ExpertPredictions, Fused, FusionRule, FusionStats, Prior};

fn bcm(rule: FusionRule) -> Bcm {
    Bcm::new(BcmParams::new(rule)).unwrap()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// Bit-level identity of two results (`Debug` prints every `f64` exactly).
fn bits<T: std::fmt::Debug + ?Sized>(x: &T) -> String {
    format!("{x:?}")
}

const PRIOR_VAR: [f64; 2] = [1.0, 1.3];
/// GRBCM's communication expert, per output: differs from the prior in both moments.
const COMM_MEAN: [f64; 2] = [0.3, -0.2];
const COMM_VAR: [f64; 2] = [0.45, 0.6];

fn prior() -> Prior<'static> {
    Prior::zero_mean(&PRIOR_VAR)
}

fn comm() -> Option<(&'static [f64], &'static [f64])> {
    Some((&COMM_MEAN, &COMM_VAR))
}

type Expert = (Vec<f64>, Vec<f64>);

fn flatten<'a>(e: impl IntoIterator<Item = &'a Expert>) -> (Vec<f64>, Vec<f64>) {
    let (mut m, mut v) = (Vec::new(), Vec::new());
    for x in e {
        m.extend_from_slice(&x.0);
        v.extend_from_slice(&x.1);
    }
    (m, v)
}

/// The non-empty shards of `shard_of` (shard id per expert), in shard-id order: the global
/// indices of their experts and their flat predictions.
fn shards(experts: &[Expert], shard_of: &[usize]) -> Vec<(Vec<usize>, Vec<f64>, Vec<f64>)> {
    let n_shards = shard_of.iter().max().map_or(0, |s| s + 1);
    (0..n_shards)
        .filter_map(|s| {
            let idx: Vec<usize> = (0..experts.len()).filter(|&k| shard_of[k] == s).collect();
            if idx.is_empty() {
                return None;
            }
            let (m, v) = flatten(idx.iter().map(|&k| &experts[k]));
            Some((idx, m, v))
        })
        .collect()
}

/// Reduces `parts` with `merge`: `mode` 0 is a left fold in order, 1 a left fold in the order
/// `picks` shuffles to, 2 a random tree (merge part `j` into part `i`, both from `picks`).
fn reduce(mut parts: Vec<FusionStats>, mode: u8, picks: &[usize]) -> FusionStats {
    let mut pick = picks.iter().cycle().copied();
    match mode {
        0 | 1 => {
            let mut order: Vec<usize> = (0..parts.len()).collect();
            if mode == 1 {
                for i in (1..order.len()).rev() {
                    order.swap(i, pick.next().unwrap() % (i + 1));
                }
            }
            let mut acc = parts[order[0]].clone();
            for &i in &order[1..] {
                acc.merge(&parts[i]).unwrap();
            }
            acc
        }
        _ => {
            while parts.len() > 1 {
                let i = pick.next().unwrap() % parts.len();
                let mut j = pick.next().unwrap() % (parts.len() - 1);
                if j >= i {
                    j += 1;
                }
                let b = parts[j].clone();
                parts[i].merge(&b).unwrap();
                parts.remove(j);
            }
            parts.pop().unwrap()
        }
    }
}

/// Sharded fusion of `experts`: statistics per shard, reduced by `reduce`, finished, and the
/// weights of every shard concatenated in shard order. Returns the result and, per position of
/// the concatenated weights, the global expert index.
fn sharded(
    b: &Bcm,
    experts: &[Expert],
    shard_of: &[usize],
    mode: u8,
    picks: &[usize],
) -> (Fused, Vec<usize>) {
    let sh = shards(experts, shard_of);
    let parts = sh
        .iter()
        .map(|(_, m, v)| b.stats(m, v, &prior(), comm()).unwrap())
        .collect();
    let merged = reduce(parts, mode, picks);
    assert_eq!(merged.n_experts(), experts.len());
    let fused = b.finish(&merged).unwrap();
    let mut w = Vec::new();
    let mut order = Vec::new();
    for (idx, m, v) in &sh {
        w.extend(b.shard_weights(&merged, &fused, m, v).unwrap());
        order.extend_from_slice(idx);
    }
    (fused.with_weights(w).unwrap(), order)
}

fn fuse_all(b: &Bcm, experts: &[Expert]) -> Fused {
    let (m, v) = flatten(experts);
    b.fuse(&m, &v, &prior(), comm()).unwrap()
}

/// Asserts that a sharded result equals `fuse`'s to `close(·, ·, tol)`, its weights permuted by
/// `order` (the global expert of each concatenated weight); fallbacks and counts exactly.
fn assert_close_to(f: &Fused, g: &Fused, order: &[usize], tol: f64) {
    let no = g.n_outputs();
    let rule = g.rule;
    assert_eq!(f.fallback, g.fallback, "{rule:?}");
    assert_eq!(f.n_clamped_beta, g.n_clamped_beta, "{rule:?}");
    assert_eq!((f.rule, f.fallback_rule), (g.rule, g.fallback_rule));
    for o in 0..no {
        assert!(close(f.mean[o], g.mean[o], tol), "{rule:?} mean {o}");
        assert!(close(f.var[o], g.var[o], tol), "{rule:?} var {o}");
        assert!(
            close(f.base_weight[o], g.base_weight[o], tol),
            "{rule:?} base weight {o}"
        );
    }
    for (pos, &k) in order.iter().enumerate() {
        for o in 0..no {
            let (a, b) = (f.weights[pos * no + o], g.weights[k * no + o]);
            assert!(close(a, b, tol), "{rule:?} weight {k}/{o}: {a} vs {b}");
        }
        let (a, b) = (f.expert_weight[pos], g.expert_weight[k]);
        assert!(close(a, b, tol), "{rule:?} expert weight {k}: {a} vs {b}");
    }
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(32)
}

/// 1 to 11 experts for two outputs, expert variances in `var`.
fn experts_strategy(var: std::ops::Range<f64>) -> impl Strategy<Value = Vec<Expert>> {
    prop::collection::vec(
        (
            prop::collection::vec(-5.0..5.0f64, 2),
            prop::collection::vec(var, 2),
        ),
        1..12,
    )
}

/// Experts with a shard id each (0 to 3; empty shards are skipped) and merge-order picks.
fn sharded_strategy(
    var: std::ops::Range<f64>,
) -> impl Strategy<Value = (Vec<Expert>, Vec<usize>, Vec<usize>)> {
    experts_strategy(var).prop_flat_map(|e| {
        let n = e.len();
        (
            Just(e),
            prop::collection::vec(0usize..4, n),
            prop::collection::vec(0usize..1000, 32),
        )
    })
}

/// Dyadic experts (means `k/4`, variances `2^j`, `j ∈ −4..=2`): every sum is exact in any
/// order. Variances up to 4× the prior's make BCM fall back often.
fn dyadic_strategy() -> impl Strategy<Value = (Vec<Expert>, Vec<usize>, Vec<usize>)> {
    let expert = (
        prop::collection::vec((-20i32..=20).prop_map(|k| f64::from(k) / 4.0), 2),
        prop::collection::vec((-4i32..=2).prop_map(|j| 2f64.powi(j)), 2),
    );
    prop::collection::vec(expert, 1..12).prop_flat_map(|e| {
        let n = e.len();
        (
            Just(e),
            prop::collection::vec(0usize..4, n),
            prop::collection::vec(0usize..1000, 32),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    /// Random splits into shards, merged by left folds in random order and by random trees:
    /// every rule agrees with `fuse` to 1e-12 (moments and every weight).
    #[test]
    fn merged_shards_match_fuse(
        (e, shard_of, picks) in sharded_strategy(0.01..0.5),
        mode in 0u8..3,
    ) {
        for rule in FusionRule::ALL {
            let b = bcm(rule);
            let (f, order) = sharded(&b, &e, &shard_of, mode, &picks);
            assert_close_to(&f, &fuse_all(&b, &e), &order, 1e-12);
        }
    }

    /// One expert per shard, folded left in expert order: the same additions as `fuse`, so the
    /// same bits, for every rule and with experts up to 20× less certain than the prior (BCM
    /// falls back; rBCM/GRBCM clamp β).
    #[test]
    fn left_fold_of_single_experts_is_bit_identical(e in experts_strategy(0.01..20.0)) {
        let shard_of: Vec<usize> = (0..e.len()).collect();
        for rule in FusionRule::ALL {
            for fallback in [FusionRule::Gpoe, FusionRule::Poe] {
                let b = Bcm::new(BcmParams::new(rule).fallback(fallback)).unwrap();
                let (f, order) = sharded(&b, &e, &shard_of, 0, &[0]);
                prop_assert_eq!(order, shard_of.clone());
                prop_assert_eq!(bits(&f), bits(&fuse_all(&b, &e)), "{:?}", rule);
            }
        }
    }

    /// Dyadic inputs have exact sums in any order: PoE, gPoE and BCM (with its fallbacks) give
    /// `fuse`'s moments and weights bit for bit under every split and merge order.
    #[test]
    fn exact_sums_merge_bit_identically_in_any_order(
        (e, shard_of, picks) in dyadic_strategy(),
        mode in 0u8..3,
    ) {
        for rule in [FusionRule::Poe, FusionRule::Gpoe, FusionRule::Bcm] {
            let b = bcm(rule);
            let (f, order) = sharded(&b, &e, &shard_of, mode, &picks);
            let g = fuse_all(&b, &e);
            prop_assert_eq!(bits(&f.mean), bits(&g.mean), "{:?}", rule);
            prop_assert_eq!(bits(&f.var), bits(&g.var), "{:?}", rule);
            prop_assert_eq!(&f.fallback, &g.fallback);
            let no = g.n_outputs();
            for (pos, &k) in order.iter().enumerate() {
                prop_assert_eq!(
                    bits(&f.weights[pos * no..(pos + 1) * no]),
                    bits(&g.weights[k * no..(k + 1) * no])
                );
            }
        }
    }
}

#[test]
fn fallback_survives_sharding() {
    // Output 0: two experts at twice the prior variance, 1/2 + 1/2 − 1 = 0 → gPoE (or PoE).
    // Each expert on its own machine; the shards do not know that the total will fall back.
    let e: Vec<Expert> = vec![
        (vec![1.0, 0.0], vec![2.0, 0.5]),
        (vec![3.0, 0.0], vec![2.0, 0.5]),
    ];
    for fallback in [FusionRule::Gpoe, FusionRule::Poe] {
        let b = Bcm::new(BcmParams::new(FusionRule::Bcm).fallback(fallback)).unwrap();
        let g = fuse_all(&b, &e);
        assert_eq!(g.fallback, vec![true, false]);
        for mode in 0..3 {
            let (f, order) = sharded(&b, &e, &[1, 0], mode, &[1, 0]);
            assert_eq!(order, vec![1, 0]);
            assert_close_to(&f, &g, &order, 1e-15);
            assert_eq!(f.base_weight[0], 0.0);
        }
    }
}

/// Batch statistics over shards of experts, all queries at once, equal `fuse_batch`: bit for
/// bit for one-expert shards folded in order, to 1e-12 for a two-shard tree.
#[test]
fn batch_stats_merge_to_fuse_batch() {
    // 2400 cells: more than one parallel chunk (MIN_CHUNK_CELLS).
    let (m, nq, no) = (5, 1200, 2);
    let n = m * nq * no;
    let mean: Vec<f64> = (0..n)
        .map(|i| ((i * 37 % 101) as f64 - 50.0) / 10.0)
        .collect();
    // Some variances above the prior's (rBCM clamps), all of them at every tenth query (BCM
    // falls back there).
    let var: Vec<f64> = (0..n)
        .map(|i| {
            let high = (i / no) % nq % 10 == 0;
            f64::from(u8::from(high)) * 2.5 + 0.05 + (i * 13 % 17) as f64 / 8.0
        })
        .collect();
    let cm: Vec<f64> = (0..nq * no)
        .map(|i| ((i * 29 % 31) as f64 - 15.0) / 10.0)
        .collect();
    let cv: Vec<f64> = (0..nq * no)
        .map(|i| 0.4 + (i * 11 % 23) as f64 / 20.0)
        .collect();
    let block = nq * no;
    let shard = |k0: usize, k1: usize| {
        ExpertPredictions::new(
            &mean[k0 * block..k1 * block],
            &var[k0 * block..k1 * block],
            k1 - k0,
            nq,
            no,
        )
        .unwrap()
    };
    let all = shard(0, m);
    let p = Prior::zero_mean(&PRIOR_VAR);
    let c = Some((&cm[..], &cv[..]));
    let mut any_fallback = false;
    for rule in FusionRule::ALL {
        let b = bcm(rule);
        let g = b.fuse_batch(&all, &p, c, false).unwrap();
        any_fallback |= g.n_fallback > 0;
        // The batch path (chunked, in parallel) against single queries, also in late chunks,
        // where a chunk must still see its own queries' communication expert.
        for q in [0, 700, nq - 1] {
            let (qm, qv): (Vec<f64>, Vec<f64>) = (0..m)
                .flat_map(|k| (0..no).map(move |o| (k * nq + q) * no + o))
                .map(|i| (mean[i], var[i]))
                .unzip();
            let cells = q * no..(q + 1) * no;
            let single = b
                .fuse(&qm, &qv, &p, Some((&cm[cells.clone()], &cv[cells.clone()])))
                .unwrap();
            assert_eq!(bits(&single.mean), bits(&g.mean[cells.clone()]), "{rule:?}");
            assert_eq!(bits(&single.var), bits(&g.var[cells]), "{rule:?}");
        }
        let mut acc = b.stats_batch(&shard(0, 1), &p, c).unwrap();
        for k in 1..m {
            acc.merge(&b.stats_batch(&shard(k, k + 1), &p, c).unwrap())
                .unwrap();
        }
        assert_eq!(bits(&b.finish_batch(&acc).unwrap()), bits(&g), "{rule:?}");
        let mut tail = b.stats_batch(&shard(2, m), &p, c).unwrap();
        tail.merge(&b.stats_batch(&shard(0, 2), &p, c).unwrap())
            .unwrap();
        let f = b.finish_batch(&tail).unwrap();
        assert_eq!(f.fallback, g.fallback, "{rule:?}");
        for j in 0..block {
            assert!(close(f.mean[j], g.mean[j], 1e-12), "{rule:?} mean {j}");
            assert!(close(f.var[j], g.var[j], 1e-12), "{rule:?} var {j}");
        }
    }
    assert!(any_fallback);
}

#[test]
fn merging_mismatched_stats_is_a_typed_error() {
    let (m, v) = ([1.0, 2.0], [0.5, 0.25]);
    let stats = |rule: FusionRule, prior: &Prior<'_>, c: Option<(&[f64], &[f64])>| {
        bcm(rule).stats(&m, &v, prior, c).unwrap()
    };
    let base = stats(FusionRule::Bcm, &prior(), None);
    let check = |other: &FusionStats, expect: &dyn Fn(&BcmError) -> bool| {
        let mut a = base.clone();
        let err = a.merge(other).unwrap_err();
        assert!(expect(&err), "{err:?}");
        // A failed merge leaves the statistics unchanged.
        assert_eq!(bits(&a), bits(&base));
    };
    check(&stats(FusionRule::Rbcm, &prior(), None), &|e| {
        matches!(
            e,
            BcmError::StatsRuleMismatch {
                expected: FusionRule::Bcm,
                got: FusionRule::Rbcm
            }
        )
    });
    let one = bcm(FusionRule::Bcm)
        .stats(&[1.0], &[0.5], &Prior::zero_mean(&[1.0]), None)
        .unwrap();
    check(&one, &|e| {
        matches!(
            e,
            BcmError::StatsShapeMismatch {
                expected_outputs: 2,
                got_outputs: 1,
                ..
            }
        )
    });
    // Priors are compared bit for bit: -0.0 is not 0.0, one ulp matters.
    let neg_zero = [-0.0, 0.0];
    check(
        &stats(FusionRule::Bcm, &Prior::new(&neg_zero, &PRIOR_VAR), None),
        &|e| {
            matches!(
                e,
                BcmError::StatsBaseMismatch {
                    what: "prior",
                    index: 0,
                    ..
                }
            )
        },
    );
    let ulp = [PRIOR_VAR[0], f64::from_bits(PRIOR_VAR[1].to_bits() + 1)];
    check(
        &stats(FusionRule::Bcm, &Prior::zero_mean(&ulp), None),
        &|e| {
            matches!(
                e,
                BcmError::StatsBaseMismatch {
                    what: "prior",
                    index: 1,
                    ..
                }
            )
        },
    );
    // GRBCM: the communication expert is the base; a different one is an error.
    let mut g = stats(FusionRule::Grbcm, &prior(), comm());
    let other_comm = [COMM_MEAN[0], COMM_MEAN[1] + 0.5];
    let err = g
        .merge(&stats(
            FusionRule::Grbcm,
            &prior(),
            Some((&other_comm, &COMM_VAR)),
        ))
        .unwrap_err();
    assert!(
        matches!(
            err,
            BcmError::StatsBaseMismatch {
                what: "communication expert",
                index: 1,
                ..
            }
        ),
        "{err:?}"
    );
    // Matching statistics merge.
    let mut a = base.clone();
    a.merge(&base).unwrap();
    assert_eq!(a.n_experts(), 2 * base.n_experts());
}

#[test]
fn finish_checks_rule_and_shape() {
    let s = bcm(FusionRule::Rbcm)
        .stats(&[1.0, 2.0], &[0.5, 0.25], &prior(), None)
        .unwrap();
    assert!(matches!(
        bcm(FusionRule::Bcm).finish(&s),
        Err(BcmError::StatsRuleMismatch {
            expected: FusionRule::Bcm,
            got: FusionRule::Rbcm
        })
    ));
    let (mean, var) = ([1.0, 2.0, 3.0, 4.0], [0.5; 4]);
    let e = ExpertPredictions::new(&mean, &var, 1, 2, 2).unwrap();
    let b = bcm(FusionRule::Bcm);
    let batch = b.stats_batch(&e, &prior(), None).unwrap();
    assert!(matches!(
        b.finish(&batch),
        Err(BcmError::StatsShapeMismatch { got_queries: 2, .. })
    ));
    // Statistics that do not fit their shape (e.g. badly deserialised) are an error, not a panic.
    let mut bad = b.stats(&[1.0, 2.0], &[0.5, 0.25], &prior(), None).unwrap();
    bad.sums.eta.pop();
    assert!(matches!(
        b.finish(&bad),
        Err(BcmError::ShapeMismatch {
            what: "stats.eta",
            ..
        })
    ));
    let good = b.stats(&[1.0, 2.0], &[0.5, 0.25], &prior(), None).unwrap();
    assert!(matches!(
        bad.clone().merge(&good),
        Err(BcmError::ShapeMismatch { .. })
    ));
    // Overflow is reported by finish, as by fuse.
    let s = b
        .stats(
            &[1e300, 0.0, -1e300, 0.0],
            &[1e-10, 1.0, 1e-10, 1.0],
            &prior(),
            None,
        )
        .unwrap();
    assert!(matches!(
        b.finish(&s),
        Err(BcmError::NonFiniteResult { output: 0, .. })
    ));
}

/// Statistics shipped between processes (JSON here) merge and finish to the same fusion.
#[test]
fn stats_survive_serialisation() {
    let bcm = Bcm::new(BcmParams::new(FusionRule::Rbcm)).unwrap();
    let prior_var = [1.0, 2.0];
    let prior = Prior::zero_mean(&prior_var);
    let mean = [1.0, -0.5, 3.0, 0.25, 2.0, 1.5];
    let var = [0.5, 0.3, 0.5, 0.2, 0.25, 0.4];
    let a = bcm.stats(&mean[..2], &var[..2], &prior, None).unwrap();
    let b = bcm.stats(&mean[2..], &var[2..], &prior, None).unwrap();
    let shipped: FusionStats = serde_json::from_str(&serde_json::to_string(&b).unwrap()).unwrap();
    assert_eq!(shipped, b);
    let mut merged = a.clone();
    merged.merge(&shipped).unwrap();
    let fused = bcm.finish(&merged).unwrap();
    let all = bcm.fuse(&mean, &var, &prior, None).unwrap();
    // Shard {0} + shard {1, 2} adds in another order than fuse's left fold: rounding only.
    for (f, a) in fused
        .mean
        .iter()
        .chain(&fused.var)
        .zip(all.mean.iter().chain(&all.var))
    {
        assert!((f - a).abs() <= 1e-12 * (1.0 + a.abs()), "{f} vs {a}");
    }
}
