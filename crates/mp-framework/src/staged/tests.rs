//! Staged training: any split is the one-machine library, bit for bit; out-of-step parts and
//! bad shards are typed errors naming the shard.

use chacha20::ChaCha8Rng;
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use serde::Serialize;
use serde::de::DeserializeOwned;

use super::*;
use crate::{
    CommunicationParams, Demonstration, HyperMode, Orientation, ShardedLibrary, TaskFrameMap,
};

/// `n_sets` datasets of `n_demos` demonstrations reaching from the task's start (a, b) over a
/// bump to a goal; durations vary (the phase axis has work to do).
fn datasets(n_sets: usize, n_demos: usize, seed: u64) -> Vec<Dataset> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n_sets)
        .map(|m| {
            let demos = (0..n_demos)
                .map(|_| {
                    let q = [
                        m as f64 * 0.4 + rng.random_range(-0.2..0.2),
                        rng.random_range(-0.5..0.5),
                    ];
                    let dur = rng.random_range(0.8..1.3);
                    let wiggle = rng.random_range(-0.05..0.05);
                    let samples = DMatrix::from_fn(30, 3, |i, c| {
                        let s = i as f64 / 29.0;
                        match c {
                            0 => dur * s,
                            1 => q[0] * (1.0 - s) + 0.1 * (6.0 * s).sin() + wiggle * s,
                            _ => q[1] * (1.0 - s) * (1.0 - s) + 0.2 * s,
                        }
                    });
                    Demonstration::new(samples, q.to_vec())
                })
                .collect();
            Dataset::new(demos)
        })
        .collect()
}

/// The settings the equality is checked under: the default (phase, blend, shared windows,
/// residual, trend, shared hyperparameters), with GRBCM, with K by BIC, the paper's
/// per-expert evidence, and more experts than the shared fit takes.
fn settings() -> Vec<(&'static str, LibraryParams)> {
    let frame = || Some(TaskFrameMap::new(vec![0, 1], Orientation::None));
    let mut default = LibraryParams::new(3);
    default.task_frame = frame();
    let mut grbcm = default.clone();
    grbcm.communication = Some(CommunicationParams::new(5, 3));
    let mut bic = default.clone();
    bic.select_k = Some((2, 4));
    let mut paper = LibraryParams::paper(2);
    paper.gp.n_restarts = 0;
    paper.gp.max_iters = 30;
    let mut per_expert = default.clone();
    per_expert.hyper_mode = HyperMode::PerExpert;
    per_expert.gp.max_iters = 30;
    let mut subset = default.clone();
    subset.max_shared_fit_experts = 3;
    vec![
        ("default", default),
        ("grbcm", grbcm),
        ("select_k", bic),
        ("paper", paper),
        ("per_expert", per_expert),
        ("shared subset", subset),
    ]
}

/// `v` through bincode (as a distributed engine ships it).
fn wire<T: Serialize + DeserializeOwned>(v: &T) -> T {
    let cfg = bincode::config::standard().with_limit::<{ 1 << 28 }>();
    let bytes = bincode::serde::encode_to_vec(v, cfg).unwrap();
    let (back, n) = bincode::serde::decode_from_slice(&bytes, cfg).unwrap();
    assert_eq!(n, bytes.len());
    back
}

/// Trains in shards of `sizes` datasets, every message through the wire; the shard libraries.
fn train_staged(params: &LibraryParams, all: &[Dataset], sizes: &[usize]) -> Result<Vec<Library>> {
    let mut shards = Vec::new();
    let mut first = 0;
    for (i, &n) in sizes.iter().enumerate() {
        shards.push(ShardTraining::new(
            params,
            all[first..first + n].to_vec(),
            first,
            i,
        )?);
        first += n;
    }
    let mut plan = TrainPlan::new(params);
    loop {
        let summaries: Vec<ShardSummary> = shards
            .iter()
            .map(|s| s.summary().map(|x| wire(&x)))
            .collect::<Result<_>>()?;
        match wire(&plan.step(&summaries)?) {
            PlanStep::Apply(d) => {
                shards = shards
                    .iter()
                    .map(|s| wire(s).apply(&d).map(|x| wire(&x)))
                    .collect::<Result<_>>()?;
            }
            PlanStep::Finish(t) => {
                assert!(plan.is_done());
                return shards.iter().map(|s| s.finish(&t)).collect();
            }
        }
    }
}

#[test]
fn any_split_trains_the_one_machine_library_bit_for_bit() {
    let all = datasets(7, 4, 5);
    for (name, params) in settings() {
        let one = Library::train(&params, &all).unwrap();
        for sizes in [vec![7], vec![3, 4], vec![1, 1, 5], vec![2, 2, 2, 1]] {
            let shards = train_staged(&params, &all, &sizes).unwrap();
            assert_eq!(
                shards.iter().map(Library::n_experts).collect::<Vec<_>>(),
                sizes,
                "{name}"
            );
            // Each shard is what `into_shards` cuts from the one-machine library...
            if sizes.iter().all(|&s| s == sizes[0]) || sizes.len() == 1 {
                let cut = one.clone().into_shards(sizes.len()).unwrap();
                assert_eq!(cut, shards, "{name} {sizes:?}: shards");
            }
            // ...and together they are that library, to the bit.
            let joined = ShardedLibrary::new(shards).unwrap().into_library();
            assert_eq!(joined, one, "{name} {sizes:?}");
        }
    }
}

#[test]
fn a_stage_run_again_gives_the_same_state() {
    let all = datasets(3, 3, 2);
    let params = settings().remove(0).1;
    let shard = ShardTraining::new(&params, all, 0, 0).unwrap();
    let mut plan = TrainPlan::new(&params);
    let PlanStep::Apply(d) = plan.step(&[shard.summary().unwrap()]).unwrap() else {
        panic!("the first step is a directive")
    };
    let (a, b) = (shard.apply(&d).unwrap(), shard.apply(&d).unwrap());
    assert_eq!(a, b);
    assert_ne!(a, shard, "the stage advanced");
}

#[test]
fn out_of_step_parts_are_typed_errors() {
    let all = datasets(4, 3, 3);
    let params = settings().remove(0).1;
    let s0 = ShardTraining::new(&params, all[..2].to_vec(), 0, 0).unwrap();
    let s1 = ShardTraining::new(&params, all[2..].to_vec(), 2, 1).unwrap();
    let staging = |r: Result<PlanStep>| matches!(r, Err(FrameworkError::Staging { .. }));
    // Shards out of order, or one missing at the start.
    let (a, b) = (s0.summary().unwrap(), s1.summary().unwrap());
    assert!(staging(
        TrainPlan::new(&params).step(&[b.clone(), a.clone()])
    ));
    assert!(staging(
        TrainPlan::new(&params).step(std::slice::from_ref(&b))
    ));
    assert!(staging(TrainPlan::new(&params).step(&[])));
    let mut plan = TrainPlan::new(&params);
    let PlanStep::Apply(d) = plan.step(&[a.clone(), b.clone()]).unwrap() else {
        panic!("a directive")
    };
    // The same stage's summaries again, a shard dropped, a directive applied twice.
    assert!(staging(plan.clone().step(&[a.clone(), b.clone()])));
    let (n0, n1) = (s0.apply(&d).unwrap(), s1.apply(&d).unwrap());
    assert!(staging(plan.clone().step(&[n0.summary().unwrap()])));
    let e = n0.apply(&d).unwrap_err();
    assert!(
        matches!(&e, FrameworkError::InShard { shard: 0, source } if matches!(**source, FrameworkError::Staging { .. })),
        "{e}"
    );
    // Experts before Θ.
    let mut p2 = plan.clone();
    let PlanStep::Apply(_) = p2
        .step(&[n0.summary().unwrap(), n1.summary().unwrap()])
        .unwrap()
    else {
        panic!("a directive")
    };
    let one = Library::train(&params, &all).unwrap();
    let done = train_staged(&params, &all, &[2, 2]).unwrap();
    assert_eq!(ShardedLibrary::new(done).unwrap().into_library(), one);
    let mut full = TrainPlan::new(&params);
    let mut shards = vec![s0.clone(), s1.clone()];
    let template = loop {
        let sums: Vec<_> = shards.iter().map(|s| s.summary().unwrap()).collect();
        match full.step(&sums).unwrap() {
            PlanStep::Apply(d) => shards = shards.iter().map(|s| s.apply(&d).unwrap()).collect(),
            PlanStep::Finish(t) => break t,
        }
    };
    let e = s0.finish(&template).unwrap_err();
    assert!(e.to_string().contains("out of step"), "{e}");
    assert!(staging(full.step(&[
        shards[0].summary().unwrap(),
        shards[1].summary().unwrap()
    ])));
}

#[test]
fn a_bad_dataset_or_a_shard_that_does_not_fit_names_the_shard_and_the_dataset() {
    let mut all = datasets(4, 3, 4);
    let params = settings().remove(0).1;
    // Too few demonstrations in the library's dataset 3 (shard 1's second).
    let mut bad = all.clone();
    bad[3].demos.truncate(1);
    let e = train_staged(&params, &bad, &[2, 2]).unwrap_err();
    match &e {
        FrameworkError::InShard { shard: 1, source } => assert!(
            matches!(
                **source,
                FrameworkError::TooFewDemos {
                    dataset: 3,
                    n_demos: 1
                }
            ),
            "{e}"
        ),
        _ => panic!("{e}"),
    }
    assert!(e.to_string().starts_with("shard 1: "), "{e}");
    // A NaN in dataset 2.
    let mut nan = all.clone();
    nan[2].demos[1].samples[(4, 1)] = f64::NAN;
    let e = train_staged(&params, &nan, &[2, 2]).unwrap_err();
    assert!(e.to_string().contains("dataset 2"), "{e}");
    // Shard 1 with another task length than shard 0.
    for d in &mut all[2..] {
        for demo in &mut d.demos {
            demo.task.push(0.0);
        }
    }
    let e = train_staged(&params, &all, &[2, 2]).unwrap_err();
    match &e {
        FrameworkError::InShard { shard: 1, source } => assert!(
            matches!(**source, FrameworkError::DimMismatch { dataset: 2, .. }),
            "{e}"
        ),
        _ => panic!("{e}"),
    }
}
