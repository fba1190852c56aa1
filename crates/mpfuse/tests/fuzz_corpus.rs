//! Replays the curated fuzz seed corpus (`tests/fuzz/seeds/<target>/*`, including minimised
//! crash inputs) through the same target bodies the fuzzer runs (`tests/fuzz/targets.rs`), so
//! every input the fuzzer ever found interesting stays a regression test in CI. Fuzzing itself
//! is `cargo xtask fuzz --seconds N` (not part of CI).

#[path = "../../../tests/fuzz/targets.rs"]
mod targets;

use std::path::{Path, PathBuf};

fn seeds(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fuzz/seeds")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("seed folder {}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no seeds in {}", dir.display());
    files
}

thread_local! {
    static WATCHING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    static PANICKED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` and reports whether anything panicked on this thread meanwhile, even a panic
/// caught inside `f` (the decoder's last-line `catch_unwind` must not hide one: libFuzzer
/// aborts on every panic, caught or not).
fn watch_panics(f: impl FnOnce() + std::panic::UnwindSafe) -> bool {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if WATCHING.get() {
                PANICKED.set(true);
            }
            default(info);
        }));
    });
    WATCHING.set(true);
    PANICKED.set(false);
    let r = std::panic::catch_unwind(f);
    WATCHING.set(false);
    r.is_err() || PANICKED.get()
}

/// Runs `body` on every seed of `target`, naming the file of the first one that panics
/// (caught or not).
fn replay(target: &str, body: fn(&[u8])) {
    for path in seeds(target) {
        let data = std::fs::read(&path).expect("read seed");
        assert!(
            !watch_panics(|| body(&data)),
            "fuzz target `{target}` panicked on seed {}",
            path.display()
        );
    }
}

#[test]
fn seeds_model_decode() {
    replay("model_decode", targets::model_decode);
}

#[test]
fn seeds_model_use() {
    replay("model_use", targets::model_use);
}

#[test]
fn seeds_manifest_parse() {
    replay("manifest_parse", targets::manifest_parse);
}

#[test]
fn seeds_csv_load() {
    replay("csv_load", targets::csv_load);
}

#[test]
fn seeds_npy_load() {
    replay("npy_load", targets::npy_load);
}

#[test]
fn seeds_urdf_load() {
    replay("urdf_load", targets::urdf_load);
}

#[test]
fn seeds_bcm_fuse() {
    replay("bcm_fuse", targets::bcm_fuse);
}

/// The replay really exercises decoding: the GMM seed is a valid model file, and the resealing
/// helper the fuzzer relies on reproduces the container's checksum.
#[test]
fn seed_model_is_valid_and_reseal_is_identity_on_it() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fuzz/seeds/model_decode");
    let bytes = std::fs::read(dir.join("gmm.mpf")).expect("gmm seed");
    assert!(mpfuse::io::decode::<mpfuse::models::GmmModel>(&bytes).is_ok());
    assert_eq!(targets::reseal(&bytes).as_deref(), Some(&bytes[..]));
}
