//! A library trained and predicted in shards through messages is the one-machine library.

use std::path::PathBuf;

use super::*;
use crate::shards::ShardedModel;
use crate::train::{Communication, TrainOptions};
use mp_framework::FusionRule;

fn example() -> Manifest {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/example/library.toml");
    Manifest::load(path).unwrap()
}

/// Every message through its bytes.
fn through<T: Serialize + DeserializeOwned>(kind: MessageKind, v: &T) -> T {
    decode(kind, &encode(kind, v).unwrap()).unwrap()
}

/// The manifest trained in shards of `sizes` datasets, each shard reading its own files,
/// every message through bytes.
fn train_sharded(opts: &TrainOptions, m: &Manifest, sizes: &[usize]) -> Vec<LibraryModel> {
    let params = through(MessageKind::Params, &opts.manifest_params(m).unwrap());
    let meta = through(MessageKind::Meta, &opts.manifest_meta(m));
    let mut at = 0;
    let mut trainers: Vec<ShardTrainer> = sizes
        .iter()
        .enumerate()
        .map(|(i, &n)| {
            let t = ShardTrainer::from_manifest(&params, m, at..at + n, i).unwrap();
            at += n;
            through(MessageKind::Trainer, &t)
        })
        .collect();
    let mut plan = TrainPlan::new(&params);
    loop {
        let sums: Vec<ShardSummary> = trainers
            .iter()
            .map(|t| through(MessageKind::Summary, &t.summary().unwrap()))
            .collect();
        match plan.step(&sums).unwrap() {
            PlanStep::Apply(d) => {
                let d: Directive = through(MessageKind::Directive, &d);
                trainers = trainers
                    .iter()
                    .map(|t| through(MessageKind::Trainer, &t.apply(&d).unwrap()))
                    .collect();
            }
            PlanStep::Finish(t) => {
                let t: TrainTemplate = through(MessageKind::Template, &*t);
                return trainers
                    .iter()
                    .map(|s| s.finish(&t, &meta).unwrap())
                    .collect();
            }
        }
    }
}

#[test]
fn a_manifest_trained_in_shards_is_the_manifests_model() {
    let m = example();
    for communication in [Communication::None, Communication::Auto] {
        let mut opts = TrainOptions::new(3);
        opts.communication = communication;
        let one = opts.train_manifest(&m, &|_| {}).unwrap();
        for sizes in [vec![3], vec![1, 2], vec![1, 1, 1]] {
            let shards = train_sharded(&opts, &m, &sizes);
            let joined = ShardedModel::new(shards.clone())
                .unwrap()
                .into_model()
                .unwrap();
            assert_eq!(joined, one, "{communication:?} {sizes:?}");
            // In-process staging gives the same shards.
            let params = opts.manifest_params(&m).unwrap();
            let mut at = 0;
            let trainers = sizes
                .iter()
                .enumerate()
                .map(|(i, &n)| {
                    at += n;
                    ShardTrainer::from_manifest(&params, &m, at - n..at, i).unwrap()
                })
                .collect();
            assert_eq!(
                train_in_process(&params, trainers, &opts.manifest_meta(&m)).unwrap(),
                shards
            );
        }
    }
}

#[test]
fn arrays_in_shards_train_the_arrays_model() {
    let m = example();
    let loaded = m.load_demos().unwrap();
    let opts = TrainOptions::new(3);
    let meta = LibraryMeta {
        name: Some("arrays".into()),
        columns: loaded[0].demos[0].table.columns.clone(),
        ..LibraryMeta::default()
    };
    let arrays = crate::models::manifest_arrays(&loaded);
    let names: Vec<String> = loaded.iter().map(|d| d.name.clone()).collect();
    let one = opts
        .train_datasets(
            LibraryMeta {
                datasets: names.clone(),
                ..meta.clone()
            },
            &crate::models::framework_datasets_of(arrays.clone()),
        )
        .unwrap();
    let rigid = rigid_frames(
        arrays
            .iter()
            .map(|ds| ds.iter().map(|d| d.2.as_slice()).collect::<Vec<_>>()),
    );
    let params = opts.library_params(12).unwrap();
    let trainers = vec![
        ShardTrainer::new(
            &params,
            names[..2].to_vec(),
            arrays[..2].to_vec(),
            &rigid,
            0,
            0,
        )
        .unwrap(),
        ShardTrainer::new(
            &params,
            names[2..].to_vec(),
            arrays[2..].to_vec(),
            &rigid,
            2,
            1,
        )
        .unwrap(),
    ];
    let shards = train_in_process(&params, trainers, &meta).unwrap();
    assert_eq!(
        ShardedModel::new(shards).unwrap().into_model().unwrap(),
        one
    );
    // A name count that does not match the datasets is an input error naming the shard.
    let e = ShardTrainer::new(
        &params,
        names[..1].to_vec(),
        arrays[..2].to_vec(),
        &rigid,
        0,
        3,
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("shard 3: 1 dataset names for 2 datasets"),
        "{e}"
    );
}

#[test]
fn predictions_fused_from_shard_outputs_are_the_sharded_models() {
    let m = example();
    let mut opts = TrainOptions::new(3);
    opts.communication = Communication::Auto;
    let shards = train_sharded(&opts, &m, &[1, 2]);
    let sharded = ShardedModel::new(shards.clone()).unwrap();
    // The head holds shard 0's first expert only.
    let first = shards[0].head().unwrap();
    assert_eq!(first.library.n_experts(), 1);
    let head = ShardedHead::new(first, sharded.meta().clone()).unwrap();
    let task = [0.33, -0.28, 0.99, 0.1];
    for rule in FusionRule::ALL {
        let opts = PredictOptions::new(rule);
        let mut offset = 0;
        let parts: Vec<ShardOutputs> = shards
            .iter()
            .map(|s| {
                let o = shard_outputs(s, offset, &task, &opts).unwrap();
                offset += s.library.n_experts();
                through(MessageKind::Outputs, &o)
            })
            .collect();
        let (pred, traj) = head.predict(&parts, &task, &opts).unwrap();
        let (want, want_traj) = sharded.predict_trajectory(&task, &opts).unwrap();
        assert_eq!(format!("{pred:?}"), format!("{want:?}"), "{rule:?}");
        assert_eq!(traj, want_traj);
        // Out of order or missing parts are errors, not another answer.
        let swapped = [parts[1].clone(), parts[0].clone()];
        assert!(head.predict(&swapped, &task, &opts).is_err());
        assert!(head.predict(&parts[..1], &task, &opts).is_err());
        assert!(head.predict(&parts, &task[..3], &opts).is_err());
    }
}

#[test]
fn a_message_of_another_kind_or_corrupted_is_a_typed_error() {
    let m = example();
    let opts = TrainOptions::new(3);
    let bytes = encode(MessageKind::Meta, &opts.manifest_meta(&m)).unwrap();
    let msg = |r: Result<LibraryMeta>| r.unwrap_err().to_string();
    assert!(decode::<LibraryMeta>(MessageKind::Meta, &bytes).is_ok());
    let e = decode::<LibraryParams>(MessageKind::Params, &bytes)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("training parameters") && e.contains("library metadata"),
        "{e}"
    );
    let mut flipped = bytes.clone();
    let last = flipped.len() - 1;
    flipped[last] ^= 0x40;
    assert!(msg(decode(MessageKind::Meta, &flipped)).contains("CRC"));
    assert!(msg(decode(MessageKind::Meta, &bytes[..bytes.len() - 3])).contains("CRC"));
    assert!(msg(decode(MessageKind::Meta, b"not a message")).contains("header"));
    assert!(msg(decode(MessageKind::Meta, &[])).contains("header"));
    let mut unknown = bytes.clone();
    unknown[4] = 99;
    assert!(msg(decode(MessageKind::Meta, &unknown)).contains("unknown message kind"));
    // A shard range outside the manifest.
    let params = opts.manifest_params(&m).unwrap();
    assert!(ShardTrainer::from_manifest(&params, &m, 2..5, 1).is_err());
    assert!(ShardTrainer::from_manifest(&params, &m, 1..1, 1).is_err());
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 64, ..Default::default() })]

    /// Any bytes decode to an error or a value, never a panic; any single-byte change of a
    /// valid message is refused (magic, kind, CRC32 over the payload).
    #[test]
    fn decoding_arbitrary_or_damaged_messages_never_panics(
        junk in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..300),
        at in 0usize..10_000,
        flip in 1u8..=255,
    ) {
        let _ = decode::<TrainTemplate>(MessageKind::Template, &junk);
        let _ = decode::<ShardSummary>(MessageKind::Summary, &junk);
        let m = example();
        let opts = TrainOptions::new(3);
        let bytes = encode(MessageKind::Meta, &opts.manifest_meta(&m)).unwrap();
        let mut bad = bytes.clone();
        let i = at % bad.len();
        bad[i] ^= flip;
        let r = decode::<LibraryMeta>(MessageKind::Meta, &bad);
        // Magic, kind, CRC or payload: every changed byte is refused.
        proptest::prop_assert!(r.is_err(), "byte {i} changed and accepted");
    }
}
