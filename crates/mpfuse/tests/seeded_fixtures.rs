//! Seeded models are byte-identical to committed fixtures: a GMM fitted from k-means++ with
//! three seeded restarts and a GP whose evidence maximisation starts from four seeded random
//! restarts, each saved with the facade's container (`mpfuse::io::encode`). A dependency update
//! that changes an RNG stream (ChaCha8 in `chacha20`, the distributions of `rand_distr`), the
//! float arithmetic of an algorithm crate, or the encoding (bincode, the container header)
//! changes these bytes and fails the test.
//!
//! Fixtures: `tests/data/seeded_gmm.mpf` and `tests/data/seeded_gp.mpf` (provenance: this file).
//! After an intended change, re-record with `MPFUSE_BLESS=1 cargo test -p mpfuse --test
//! seeded_fixtures` and explain the change in the commit.

use std::path::PathBuf;

use mpfuse::gmm::{GmmParams, Init};
use mpfuse::gp::{GpParams, Kernel};
use mpfuse::io;
use mpfuse::models::{GmmModel, GpModel};
use mpfuse::nalgebra::DMatrix;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// Compares `bytes` with the fixture `name` (or writes it when `MPFUSE_BLESS` is set).
fn check(name: &str, bytes: &[u8]) {
    let path = fixture(name);
    if std::env::var_os("MPFUSE_BLESS").is_some() {
        std::fs::write(&path, bytes).unwrap();
        return;
    }
    let want = std::fs::read(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (record it with MPFUSE_BLESS=1)", path.display()));
    if want != bytes {
        let first = want
            .iter()
            .zip(bytes)
            .position(|(a, b)| a != b)
            .unwrap_or(want.len().min(bytes.len()));
        panic!(
            "{name}: {} bytes now, {} in the fixture, first difference at byte {first}: a \
             seeded result or the encoding changed (if intended, re-record with MPFUSE_BLESS=1 \
             and explain it in the commit)",
            bytes.len(),
            want.len()
        );
    }
}

/// Three noisy sinusoids over time: 150 samples `[t, x, y]`, deterministic.
fn curve() -> DMatrix<f64> {
    DMatrix::from_fn(150, 3, |i, j| {
        let t = i as f64 / 149.0;
        match j {
            0 => t,
            1 => (2.0 * t).sin() + 0.05 * (37.0 * t).sin(),
            _ => (3.0 * t).cos() + 0.05 * (23.0 * t).cos(),
        }
    })
}

#[test]
fn seeded_gmm_model_is_byte_identical_to_the_fixture() {
    let fit = GmmParams::new(4)
        .init(Init::KMeansPlusPlus)
        .n_init(3)
        .seed(2024)
        .fit(&curve())
        .unwrap();
    let model = GmmModel {
        columns: vec!["t".into(), "x".into(), "y".into()],
        input_range: [0.0, 1.0],
        gmm: fit.into_gmm(),
    };
    let bytes = io::encode(&model).unwrap();
    check("seeded_gmm.mpf", &bytes);
    // The fixture decodes to the model (so a failure above is a change, not a broken file).
    let back: GmmModel = io::decode(&std::fs::read(fixture("seeded_gmm.mpf")).unwrap()).unwrap();
    assert_eq!(back, model);
    // The bytes depend on the RNG stream: another seed (another stream) gives other bytes.
    let other = GmmParams::new(4)
        .init(Init::KMeansPlusPlus)
        .n_init(3)
        .seed(2025)
        .fit(&curve())
        .unwrap();
    let other = GmmModel {
        gmm: other.into_gmm(),
        ..model
    };
    assert_ne!(
        io::encode(&other).unwrap(),
        bytes,
        "the fit does not depend on the seed"
    );
}

#[test]
fn seeded_gp_model_is_byte_identical_to_the_fixture() {
    let data = curve();
    let x = DMatrix::from_fn(12, 1, |i, _| data[(i * 12, 0)]);
    let y = DMatrix::from_fn(12, 2, |i, j| data[(i * 12, j + 1)]);
    let gp = GpParams::new(Kernel::SquaredExponential)
        .n_restarts(4)
        .seed(99)
        .fit(&x, &y)
        .unwrap();
    let model = GpModel {
        input_columns: vec!["t".into()],
        output_columns: vec!["x".into(), "y".into()],
        gp,
    };
    let bytes = io::encode(&model).unwrap();
    check("seeded_gp.mpf", &bytes);
    let back: GpModel = io::decode(&std::fs::read(fixture("seeded_gp.mpf")).unwrap()).unwrap();
    assert_eq!(back, model);
    let other = GpParams::new(Kernel::SquaredExponential)
        .n_restarts(4)
        .seed(100)
        .fit(&x, &y)
        .unwrap();
    let other = GpModel { gp: other, ..model };
    assert_ne!(
        io::encode(&other).unwrap(),
        bytes,
        "the fit does not depend on the seed"
    );
}
