use proptest::prelude::*;

use crate::{Bcm, BcmError, BcmParams, ExpertPredictions, Fused, FusionRule, Prior};

fn bcm(rule: FusionRule) -> Bcm {
    Bcm::new(BcmParams::new(rule)).unwrap()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// The communication expert the tests give GRBCM, per output `o` of `prior_var`: mean
/// `0.3 + 0.1 o`, variance `0.45 σ_**²`. It differs from the prior in both moments, so a GRBCM
/// that used the prior as its base (i.e. ran rBCM) fails every GRBCM check below.
fn comm_for(prior_var: &[f64]) -> (Vec<f64>, Vec<f64>) {
    (
        (0..prior_var.len()).map(|o| 0.3 + 0.1 * o as f64).collect(),
        prior_var.iter().map(|v| 0.45 * v).collect(),
    )
}

/// Fuses with a zero-mean prior and, for GRBCM, the communication expert of [`comm_for`].
fn fuse(rule: FusionRule, mean: &[f64], var: &[f64], prior_var: &[f64]) -> Fused {
    let (cm, cv) = comm_for(prior_var);
    bcm(rule)
        .fuse(mean, var, &Prior::zero_mean(prior_var), Some((&cm, &cv)))
        .unwrap()
}

/// The paper's formulas written out independently of the implementation, for the inputs of
/// [`fuse`] (zero-mean prior, [`comm_for`]): per output, the fused mean and variance, each
/// expert's weight `β_k σ_k⁻² σ_*²` (at `k · n_outputs + o`) and the base's weight. For inputs
/// whose fused precision is positive (no fallback).
struct Reference {
    mean: Vec<f64>,
    var: Vec<f64>,
    weights: Vec<f64>,
    base_weight: Vec<f64>,
}

fn reference(rule: FusionRule, mean: &[f64], var: &[f64], prior_var: &[f64]) -> Reference {
    let no = prior_var.len();
    let m = mean.len() / no;
    let (cm, cv) = comm_for(prior_var);
    let mut r = Reference {
        mean: vec![0.0; no],
        var: vec![0.0; no],
        weights: vec![0.0; m * no],
        base_weight: vec![0.0; no],
    };
    for o in 0..no {
        // Base: the prior N(0, σ_**²), or the communication expert for GRBCM.
        let (bm, bv) = if rule == FusionRule::Grbcm {
            (cm[o], cv[o])
        } else {
            (0.0, prior_var[o])
        };
        let beta: Vec<f64> = (0..m)
            .map(|k| {
                let v = var[k * no + o];
                match rule {
                    FusionRule::Poe | FusionRule::Bcm => 1.0,
                    FusionRule::Gpoe => 1.0 / m as f64,
                    // Eq. (22) of the paper / Deisenroth & Ng 2015, clamped at 0.
                    FusionRule::Rbcm | FusionRule::Grbcm => (0.5 * (bv / v).ln()).max(0.0),
                }
            })
            .collect();
        // Weight of the base in the precision: −(M − 1) for BCM, 1 − Σβ for (G)rBCM.
        let base_beta = match rule {
            FusionRule::Poe | FusionRule::Gpoe => 0.0,
            FusionRule::Bcm => 1.0 - m as f64,
            FusionRule::Rbcm | FusionRule::Grbcm => 1.0 - beta.iter().sum::<f64>(),
        };
        let mut prec = base_beta / bv;
        let mut eta = base_beta / bv * bm;
        for k in 0..m {
            prec += beta[k] / var[k * no + o];
            eta += beta[k] / var[k * no + o] * mean[k * no + o];
        }
        r.var[o] = 1.0 / prec;
        r.mean[o] = eta / prec;
        for k in 0..m {
            r.weights[k * no + o] = beta[k] / var[k * no + o] / prec;
        }
        r.base_weight[o] = base_beta / bv / prec;
    }
    r
}

/// Asserts that a fusion matches [`reference`] in every moment and weight.
fn assert_matches_reference(rule: FusionRule, mean: &[f64], var: &[f64], prior_var: &[f64]) {
    let f = fuse(rule, mean, var, prior_var);
    let r = reference(rule, mean, var, prior_var);
    let no = prior_var.len();
    for o in 0..no {
        assert!(!f.fallback[o], "{rule:?}: output {o} fell back");
        assert!(
            close(f.mean[o], r.mean[o], 1e-10),
            "{rule:?} mean {o}: {} vs {}",
            f.mean[o],
            r.mean[o]
        );
        assert!(
            close(f.var[o], r.var[o], 1e-10),
            "{rule:?} var {o}: {} vs {}",
            f.var[o],
            r.var[o]
        );
        assert!(
            close(f.base_weight[o], r.base_weight[o], 1e-10),
            "{rule:?} base weight {o}: {} vs {}",
            f.base_weight[o],
            r.base_weight[o]
        );
    }
    for (i, (a, b)) in f.weights.iter().zip(&r.weights).enumerate() {
        assert!(close(*a, *b, 1e-10), "{rule:?} weight {i}: {a} vs {b}");
    }
    // The aggregated weight of expert k: its share w_k / Σ_j w_j, averaged over the outputs.
    // Outputs to which no expert contributes (every β clamped to 0) are skipped.
    let m = mean.len() / no;
    let totals: Vec<f64> = (0..no)
        .map(|o| (0..m).map(|j| r.weights[j * no + o]).sum())
        .collect();
    let counted = totals.iter().filter(|t| **t > 0.0).count().max(1) as f64;
    for k in 0..m {
        let share: f64 = (0..no)
            .filter(|&o| totals[o] > 0.0)
            .map(|o| r.weights[k * no + o] / totals[o])
            .sum::<f64>()
            / counted;
        assert!(
            close(f.expert_weight[k], share, 1e-10),
            "{rule:?} expert weight {k}"
        );
    }
}

#[test]
fn every_rule_matches_the_formulas_written_out() {
    let mean = [1.0, -0.5, 2.0, 0.25, -1.5, 0.75];
    let var = [0.1, 0.3, 0.2, 0.05, 0.35, 0.15];
    for rule in FusionRule::ALL {
        assert_matches_reference(rule, &mean, &var, &[1.0, 0.8]);
    }
}

#[test]
fn single_expert_is_returned_by_every_rule() {
    let (mean, var, prior) = ([0.3, -2.0, 5.0], [0.2, 0.9, 1e-3], [1.0, 1.0, 2.0]);
    for rule in FusionRule::ALL {
        let f = fuse(rule, &mean, &var, &prior);
        for o in 0..3 {
            // rBCM/GRBCM: β = ½ log(σ_**²/σ²) and the prior gets 1 − β, so one expert is only
            // returned exactly when β = 1; check the other rules exactly and rBCM by formula.
            if matches!(rule, FusionRule::Rbcm | FusionRule::Grbcm) {
                // The base is the prior N(0, σ_**²) for rBCM, the communication expert for
                // GRBCM; β is clamped at 0 when the expert is less certain than the base.
                let (cm, cv) = comm_for(&prior);
                let (bm, bv) = if rule == FusionRule::Grbcm {
                    (cm[o], cv[o])
                } else {
                    (0.0, prior[o])
                };
                let b = (0.5 * (bv / var[o]).ln()).max(0.0);
                let prec = b / var[o] + (1.0 - b) / bv;
                assert!(close(f.var[o], 1.0 / prec, 1e-12), "{rule:?}");
                assert!(
                    close(
                        f.mean[o],
                        (b / var[o] * mean[o] + (1.0 - b) / bv * bm) / prec,
                        1e-12
                    ),
                    "{rule:?}"
                );
            } else {
                assert!(close(f.mean[o], mean[o], 1e-12), "{rule:?} mean");
                assert!(close(f.var[o], var[o], 1e-12), "{rule:?} var");
                assert!(close(f.weights[o], 1.0, 1e-12));
                assert!(f.base_weight[o].abs() < 1e-12);
            }
            assert!(!f.fallback[o]);
        }
        assert!(close(f.expert_weight[0], 1.0, 1e-12));
    }
}

#[test]
fn single_expert_with_beta_one_is_returned_by_rbcm() {
    // β = 1 exactly when σ² = σ_**² e⁻²: then rBCM returns the expert unchanged.
    let var = (-2.0f64).exp();
    let f = fuse(FusionRule::Rbcm, &[1.7], &[var], &[1.0]);
    assert!(close(f.mean[0], 1.7, 1e-12));
    assert!(close(f.var[0], var, 1e-12));
}

#[test]
fn identical_experts_closed_forms() {
    let (mu, s2, p2, m) = (0.7, 0.25, 2.0, 9usize);
    let mean = vec![mu; m];
    let var = vec![s2; m];
    let mf = m as f64;
    let poe = fuse(FusionRule::Poe, &mean, &var, &[p2]);
    assert!(close(poe.var[0], s2 / mf, 1e-12) && close(poe.mean[0], mu, 1e-12));
    let gpoe = fuse(FusionRule::Gpoe, &mean, &var, &[p2]);
    assert!(close(gpoe.var[0], s2, 1e-12) && close(gpoe.mean[0], mu, 1e-12));
    let bcm = fuse(FusionRule::Bcm, &mean, &var, &[p2]);
    let prec = mf / s2 - (mf - 1.0) / p2;
    assert!(close(bcm.var[0], 1.0 / prec, 1e-12));
    assert!(close(bcm.mean[0], mf / s2 * mu / prec, 1e-12));
    // rBCM against the prior N(0, p2); GRBCM against the communication expert N(cm, cv).
    let (cm, cv) = comm_for(&[p2]);
    for (rule, bm, bv) in [
        (FusionRule::Rbcm, 0.0, p2),
        (FusionRule::Grbcm, cm[0], cv[0]),
    ] {
        let b = 0.5 * (bv / s2).ln();
        let prec = mf * b / s2 + (1.0 - mf * b) / bv;
        let r = fuse(rule, &mean, &var, &[p2]);
        assert!(close(r.var[0], 1.0 / prec, 1e-12), "{rule:?}");
        assert!(
            close(
                r.mean[0],
                (mf * b / s2 * mu + (1.0 - mf * b) / bv * bm) / prec,
                1e-12
            ),
            "{rule:?}"
        );
        for k in 0..m {
            assert!(close(r.expert_weight[k], 1.0 / mf, 1e-12));
        }
    }
}

#[test]
fn bcm_precision_identity() {
    let mean = [1.0, 2.0, -1.0, 0.5];
    let var = [0.1, 0.3, 0.2, 0.05];
    let p2 = 1.5;
    let f = fuse(FusionRule::Bcm, &mean, &var, &[p2]);
    let expected: f64 = var.iter().map(|v| 1.0 / v).sum::<f64>() - 3.0 / p2;
    assert!(close(1.0 / f.var[0], expected, 1e-12));
    // BCM weights sum to more than 1; the (negative) prior weight restores 1.
    let s: f64 = f.weights.iter().sum();
    assert!(s > 1.0);
    assert!(close(s + f.base_weight[0], 1.0, 1e-12));
    assert!(close(f.base_weight[0], -3.0 / p2 * f.var[0], 1e-12));
}

#[test]
fn rbcm_expert_at_prior_variance_gets_zero_weight() {
    // Expert 1 predicts with the prior variance (its data are far from the query).
    let f = fuse(FusionRule::Rbcm, &[1.0, 40.0], &[0.01, 2.0], &[2.0]);
    assert_eq!(f.weights[1], 0.0);
    assert_eq!(f.expert_weight[1], 0.0);
    assert!(close(f.expert_weight[0], 1.0, 1e-12));
    // Its mean has no influence.
    let g = fuse(FusionRule::Rbcm, &[1.0, -40.0], &[0.01, 2.0], &[2.0]);
    assert_eq!(f.mean, g.mean);
    // Under BCM the same expert is not silenced but its precision is cancelled by the prior.
    let b = fuse(FusionRule::Bcm, &[1.0, 40.0], &[0.01, 2.0], &[2.0]);
    assert!(close(b.var[0], 0.01, 1e-12));
}

#[test]
fn fallback_triggers_when_bcm_precision_is_not_positive() {
    // Two experts with twice the prior variance: 1/2 + 1/2 − 1 = 0.
    let mean = [1.0, 0.0, 3.0, 0.0];
    let var = [2.0, 0.5, 2.0, 0.5];
    let f = fuse(FusionRule::Bcm, &mean, &var, &[1.0, 1.0]);
    assert_eq!(f.fallback, vec![true, false]);
    assert_eq!(f.rule_for(0), FusionRule::Gpoe);
    assert_eq!(f.rule_for(1), FusionRule::Bcm);
    assert_eq!(f.n_fallback(), 1);
    // gPoE: harmonic-mean variance, mean of the means.
    assert!(close(f.var[0], 2.0, 1e-12));
    assert!(close(f.mean[0], 2.0, 1e-12));
    assert!(close(f.weights[0] + f.weights[2], 1.0, 1e-12));
    assert_eq!(f.base_weight[0], 0.0);
    assert!(f.var.iter().all(|v| *v > 0.0));
    // Output 1 is an ordinary BCM: 2 + 2 − 1 = 3.
    assert!(close(f.var[1], 1.0 / 3.0, 1e-12));
    // The PoE fallback can be chosen instead.
    let poe = Bcm::new(BcmParams {
        fallback: FusionRule::Poe,
        ..BcmParams::default()
    })
    .unwrap()
    .fuse(&mean, &var, &Prior::zero_mean(&[1.0, 1.0]), None)
    .unwrap();
    assert!(poe.fallback[0] && close(poe.var[0], 1.0, 1e-12));
}

#[test]
fn rbcm_clamps_negative_beta() {
    let f = fuse(FusionRule::Rbcm, &[1.0, 5.0], &[0.1, 3.0], &[1.0]);
    assert_eq!(f.n_clamped_beta, 1);
    assert_eq!(f.weights[1], 0.0);
}

#[test]
fn grbcm_uses_the_communication_expert_as_base() {
    let (cm, cv) = ([0.5], [0.4]);
    let mean = [1.0, 2.0];
    let var = [0.1, 0.2];
    let f = bcm(FusionRule::Grbcm)
        .fuse(&mean, &var, &Prior::zero_mean(&[1.0]), Some((&cm, &cv)))
        .unwrap();
    let b: Vec<f64> = var.iter().map(|v| 0.5 * (cv[0] / v).ln()).collect();
    let sb: f64 = b.iter().sum();
    let prec = b[0] / var[0] + b[1] / var[1] + (1.0 - sb) / cv[0];
    let eta = b[0] / var[0] * mean[0] + b[1] / var[1] * mean[1] + (1.0 - sb) / cv[0] * cm[0];
    assert!(close(f.var[0], 1.0 / prec, 1e-12));
    assert!(close(f.mean[0], eta / prec, 1e-12));
    let missing = bcm(FusionRule::Grbcm).fuse(&mean, &var, &Prior::zero_mean(&[1.0]), None);
    assert!(matches!(missing, Err(BcmError::MissingCommunication)));
}

#[test]
fn nonzero_prior_mean_enters_bcm() {
    let f = bcm(FusionRule::Bcm)
        .fuse(
            &[1.0, 1.0],
            &[0.5, 0.5],
            &Prior {
                mean: Some(&[1.0]),
                var: &[1.0],
            },
            None,
        )
        .unwrap();
    // All agree with the prior mean: the fused mean is that mean.
    assert!(close(f.mean[0], 1.0, 1e-12));
}

#[test]
fn typed_errors() {
    let b = bcm(FusionRule::Bcm);
    let p = [1.0];
    assert!(matches!(
        b.fuse(&[], &[], &Prior::zero_mean(&p), None),
        Err(BcmError::NoExperts)
    ));
    assert!(matches!(
        b.fuse(&[1.0], &[1.0, 2.0], &Prior::zero_mean(&p), None),
        Err(BcmError::ShapeMismatch { what: "var", .. })
    ));
    assert!(matches!(
        b.fuse(&[1.0, f64::NAN], &[1.0, 1.0], &Prior::zero_mean(&p), None),
        Err(BcmError::InvalidPrediction { expert: 1, .. })
    ));
    assert!(matches!(
        b.fuse(&[1.0], &[0.0], &Prior::zero_mean(&p), None),
        Err(BcmError::InvalidPrediction { expert: 0, .. })
    ));
    assert!(matches!(
        b.fuse(&[1.0], &[1.0], &Prior::zero_mean(&[-1.0]), None),
        Err(BcmError::InvalidBase { what: "prior", .. })
    ));
    assert!(matches!(
        Bcm::new(BcmParams {
            fallback: FusionRule::Bcm,
            ..BcmParams::default()
        }),
        Err(BcmError::InvalidFallback { .. })
    ));
    assert!(matches!(
        Bcm::new(BcmParams {
            min_precision_ratio: 1.0,
            ..BcmParams::default()
        }),
        Err(BcmError::InvalidParam { .. })
    ));
}

#[test]
fn overflowing_sums_are_a_typed_error_not_nan() {
    for rule in FusionRule::ALL {
        let b = bcm(rule);
        let prior = [1.0];
        let comm = Some((&[0.0][..], &[1.0][..]));
        let r = b.fuse(
            &[1e300, -1e300],
            &[1e-10, 1e-10],
            &Prior::zero_mean(&prior),
            comm,
        );
        assert!(
            matches!(
                r,
                Err(BcmError::NonFiniteResult {
                    query: 0,
                    output: 0,
                    ..
                })
            ),
            "{rule:?}: {r:?}"
        );
        let r = b.fuse(
            &[1e308, 1e308],
            &[1.0, 1.0],
            &Prior::zero_mean(&prior),
            comm,
        );
        match r {
            Ok(f) => assert!(f.mean[0].is_finite() && f.var[0] > 0.0, "{rule:?}"),
            Err(e) => assert!(matches!(e, BcmError::NonFiniteResult { .. }), "{rule:?}"),
        }
    }
}

/// Deterministic well-conditioned batch input.
fn batch_input(m: usize, nq: usize, no: usize) -> (Vec<f64>, Vec<f64>) {
    let n = m * nq * no;
    let mean = (0..n)
        .map(|i| ((i * 37 % 101) as f64 - 50.0) / 10.0)
        .collect();
    let var = (0..n).map(|i| 0.05 + (i * 13 % 17) as f64 / 20.0).collect();
    (mean, var)
}

#[test]
fn batch_matches_single_and_is_independent_of_parallelism() {
    let (m, nq, no) = (7, 100, 3);
    let (mean, var) = batch_input(m, nq, no);
    let prior = [1.0, 0.8, 1.2];
    // A communication expert that differs per query and output, so that a batch indexing the
    // base by output only (or by the wrong query) differs from the single-query fusion.
    let comm_m: Vec<f64> = (0..nq * no)
        .map(|i| ((i * 29 % 31) as f64 - 15.0) / 10.0)
        .collect();
    let comm_v: Vec<f64> = (0..nq * no)
        .map(|i| 0.4 + (i * 11 % 23) as f64 / 20.0)
        .collect();
    let experts = ExpertPredictions::new(&mean, &var, m, nq, no).unwrap();
    for rule in FusionRule::ALL {
        let par = Bcm::new(BcmParams::new(rule)).unwrap();
        let seq = Bcm::new(BcmParams {
            parallel: false,
            ..BcmParams::new(rule)
        })
        .unwrap();
        let comm = Some((&comm_m[..], &comm_v[..]));
        let a = par
            .fuse_batch(&experts, &Prior::zero_mean(&prior), comm, true)
            .unwrap();
        let b = seq
            .fuse_batch(&experts, &Prior::zero_mean(&prior), comm, true)
            .unwrap();
        assert_eq!(a, b, "{rule:?}");
        // Every query on its own.
        for q in 0..nq {
            let (mut qm, mut qv) = (Vec::new(), Vec::new());
            for k in 0..m {
                let off = (k * nq + q) * no;
                qm.extend_from_slice(&mean[off..off + no]);
                qv.extend_from_slice(&var[off..off + no]);
            }
            let single = par
                .fuse(
                    &qm,
                    &qv,
                    &Prior::zero_mean(&prior),
                    Some((&comm_m[q * no..(q + 1) * no], &comm_v[q * no..(q + 1) * no])),
                )
                .unwrap();
            assert_eq!(&a.mean[q * no..(q + 1) * no], &single.mean[..]);
            assert_eq!(&a.var[q * no..(q + 1) * no], &single.var[..]);
            assert_eq!(&a.fallback[q * no..(q + 1) * no], &single.fallback[..]);
            // The per-expert weights of the batch are the single query's.
            let w = a.weights.as_ref().unwrap();
            for k in 0..m {
                assert_eq!(
                    &w[(k * nq + q) * no..(k * nq + q + 1) * no],
                    &single.weights[k * no..(k + 1) * no],
                    "{rule:?} query {q} expert {k}"
                );
            }
        }
    }
}

/// Several invalid predictions in different parallel chunks: the error names the first in
/// expert-major order, the same with and without rayon, whatever the thread count.
#[test]
fn the_reported_invalid_prediction_is_the_lowest_index() {
    let (m, nq, no) = (4, 5000, 2);
    let (mut mean, mut var) = batch_input(m, nq, no);
    // Expert 2 / query 4000 and expert 1 / query 4500 (both late chunks), expert 3 / query 3.
    var[(2 * nq + 4000) * no + 1] = 0.0;
    mean[(nq + 4500) * no] = f64::NAN;
    mean[(3 * nq + 3) * no] = f64::INFINITY;
    let experts = ExpertPredictions::new(&mean, &var, m, nq, no).unwrap();
    for parallel in [true, false] {
        let mut p = BcmParams::new(FusionRule::Bcm);
        p.parallel = parallel;
        let err = Bcm::new(p)
            .unwrap()
            .fuse_batch(&experts, &Prior::zero_mean(&[1.0, 1.0]), None, false)
            .unwrap_err();
        assert!(
            matches!(
                err,
                BcmError::InvalidPrediction {
                    expert: 1,
                    query: 4500,
                    output: 0,
                    ..
                }
            ),
            "parallel {parallel}: {err:?}"
        );
    }
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(32)
}

/// Experts (mean, var) for `no` outputs with variances below the prior variance 1.
fn experts_strategy(no: usize) -> impl Strategy<Value = Vec<(Vec<f64>, Vec<f64>)>> {
    prop::collection::vec(
        (
            prop::collection::vec(-5.0..5.0f64, no),
            prop::collection::vec(0.01..0.99f64, no),
        ),
        1..12,
    )
}

fn flatten(e: &[(Vec<f64>, Vec<f64>)]) -> (Vec<f64>, Vec<f64>) {
    (
        e.iter().flat_map(|x| x.0.clone()).collect(),
        e.iter().flat_map(|x| x.1.clone()).collect(),
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn order_invariance(e in experts_strategy(3), shift in 0usize..12) {
        let (m1, v1) = flatten(&e);
        let mut r = e.clone();
        r.reverse();
        let s = shift % r.len();
        r.rotate_left(s);
        let (m2, v2) = flatten(&r);
        for rule in FusionRule::ALL {
            let a = fuse(rule, &m1, &v1, &[1.0; 3]);
            let b = fuse(rule, &m2, &v2, &[1.0; 3]);
            for o in 0..3 {
                prop_assert!(close(a.mean[o], b.mean[o], 1e-10), "{rule:?}");
                prop_assert!(close(a.var[o], b.var[o], 1e-10), "{rule:?}");
            }
        }
    }

    /// Every rule against the formulas written out (means, variances, every weight), on random
    /// experts less certain than neither the prior nor the communication expert allows a
    /// fallback. Replaces a check that the weights sum to 1, which held by construction.
    #[test]
    fn every_rule_matches_its_formulas(e in experts_strategy(2)) {
        let (m, v) = flatten(&e);
        for rule in FusionRule::ALL {
            assert_matches_reference(rule, &m, &v, &[1.0, 1.3]);
        }
    }

    #[test]
    fn bcm_precision_identity_holds(e in experts_strategy(1)) {
        let (m, v) = flatten(&e);
        let f = fuse(FusionRule::Bcm, &m, &v, &[1.0]);
        let expected: f64 = v.iter().map(|x| 1.0 / x).sum::<f64>() - (v.len() as f64 - 1.0);
        // Variances below the prior: the precision is at least the prior's, no fallback.
        prop_assert!(!f.fallback[0]);
        prop_assert!(close(1.0 / f.var[0], expected, 1e-10));
    }

    #[test]
    fn fused_variance_is_always_positive(
        e in prop::collection::vec((-5.0..5.0f64, 0.01..20.0f64), 1..12),
    ) {
        // Variances up to 20× the prior: BCM may fail and fall back, but never returns junk.
        let m: Vec<f64> = e.iter().map(|x| x.0).collect();
        let v: Vec<f64> = e.iter().map(|x| x.1).collect();
        for rule in FusionRule::ALL {
            let f = fuse(rule, &m, &v, &[1.0]);
            prop_assert!(f.var[0] > 0.0 && f.var[0].is_finite(), "{rule:?}");
            prop_assert!(f.mean[0].is_finite());
        }
    }
}
