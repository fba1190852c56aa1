//! Shard model files (issue 22): a library split into shard files predicts, loaded back
//! together, what the whole library predicts; shards that do not belong together and corrupt
//! shard files are typed errors that name them.

use std::path::{Path, PathBuf};

use mpfuse::MpfuseError;
use mpfuse::framework::{FrameworkError, FusionRule, PredictOptions};
use mpfuse::io::{Manifest, load_model, save_model};
use mpfuse::models::LibraryModel;
use mpfuse::shards::ShardedModel;
use mpfuse::train::{Communication, TrainOptions};

struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let p = std::env::temp_dir().join(format!("mpfuse-shards-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
    fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn example(seed: u64) -> LibraryModel {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/example/library.toml");
    let manifest = Manifest::load(path).unwrap();
    let mut opts = TrainOptions::new(3);
    opts.seed = seed;
    opts.communication = Communication::Auto;
    opts.train_manifest(&manifest, &|_| {}).unwrap()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

#[test]
fn shard_files_predict_as_the_whole_library() {
    let dir = TempDir::new("predict");
    let model = example(0);
    let shards = model.clone().into_shards(2).unwrap();
    assert_eq!(shards[0].meta.datasets, vec!["near", "far"]);
    assert_eq!(shards[1].meta.datasets, vec!["inner"]);
    let paths: Vec<PathBuf> = (0..2).map(|i| dir.file(&format!("lib-{i}.mpf"))).collect();
    for (s, p) in shards.iter().zip(&paths) {
        save_model(p, s).unwrap();
    }
    let sharded = ShardedModel::load(&paths).unwrap();
    assert_eq!(sharded.meta().datasets, model.meta.datasets);
    let task = [0.38, -0.24, 1.0, 0.0];
    for rule in [FusionRule::Bcm, FusionRule::Rbcm, FusionRule::Grbcm] {
        let opts = PredictOptions::new(rule);
        let (a, ta) = model.predict_trajectory(&task, &opts).unwrap();
        let (b, tb) = sharded.predict_trajectory(&task, &opts).unwrap();
        assert_eq!(a.experts.len(), b.experts.len());
        assert_eq!(ta.t, tb.t);
        let flat = |t: &mpfuse::io::Trajectory| -> Vec<f64> {
            let mut v: Vec<f64> = t.mean.iter().flatten().copied().collect();
            v.extend(t.covariance.iter().flatten().flatten());
            v
        };
        let (fa, fb) = (flat(&ta), flat(&tb));
        assert_eq!(fa.len(), fb.len());
        for (x, y) in fa.iter().zip(&fb) {
            assert!(close(*x, *y), "{rule:?}: {x} vs {y}");
        }
    }
    assert_eq!(sharded.into_model().unwrap(), model);
}

#[test]
fn shards_that_do_not_belong_together_are_named() {
    let dir = TempDir::new("mismatch");
    let mut shards = example(0).into_shards(2).unwrap();
    let other = example(5).into_shards(2).unwrap().remove(1);
    // Another training's shard: refused, naming the shard (and its file when loaded).
    let e = ShardedModel::new(vec![shards[0].clone(), other.clone()]).unwrap_err();
    assert!(
        matches!(
            e,
            MpfuseError::Framework(FrameworkError::ShardMismatch { shard: 1, .. })
        ),
        "{e}"
    );
    let (a, b) = (dir.file("a.mpf"), dir.file("b.mpf"));
    save_model(&a, &shards[0]).unwrap();
    save_model(&b, &other).unwrap();
    let e = ShardedModel::load(&[&a, &b]).unwrap_err().to_string();
    assert!(e.contains("shard 1") && e.contains("b.mpf"), "{e}");
    // Other metadata (a renamed column).
    shards[1].meta.columns[1] = "u".into();
    let e = ShardedModel::new(shards.clone()).unwrap_err().to_string();
    assert!(e.contains("shard 1") && e.contains("columns"), "{e}");
    // A corrupt shard file is a model-file error naming it.
    let mut bytes = std::fs::read(&b).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0xff;
    std::fs::write(&b, &bytes).unwrap();
    let e = ShardedModel::load(&[&a, &b]).unwrap_err();
    assert!(
        matches!(&e, MpfuseError::ModelFile { path, .. } if path == &b),
        "{e}"
    );
    assert!(ShardedModel::new(Vec::new()).is_err());
    // Every shard is a complete library file.
    let back: LibraryModel = load_model(&a).unwrap();
    assert_eq!(back, shards[0]);
}
