use super::*;
use proptest::prelude::*;

#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
struct Toy {
    name: String,
    values: Vec<f64>,
    nested: Vec<Vec<u32>>,
}

impl ModelPayload for Toy {
    const KIND: PayloadKind = PayloadKind::Gmm;
}

#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
struct Other(u8);

impl ModelPayload for Other {
    const KIND: PayloadKind = PayloadKind::Gp;
}

#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
struct LibToy(u8);

impl ModelPayload for LibToy {
    const KIND: PayloadKind = PayloadKind::Library;
}

/// Libraries written before the blend's shape (version 8), the orientation codec (version 7),
/// the pooled prior and duration
/// range (version 6), the path residual
/// and task blend (version 5), the library trend (version 4), the time windows (version 3) or
/// the GMR refit (version 2) are refused with a typed error that says to retrain, in binary and
/// in JSON; version 9 reads.
#[test]
fn libraries_older_than_version_9_are_refused() {
    let mut bytes = encode(&LibToy(7)).unwrap();
    assert_eq!(decode::<LibToy>(&bytes).unwrap(), LibToy(7));
    let text = to_json(&LibToy(7)).unwrap();
    assert_eq!(FORMAT_VERSION, 9);
    for v in [2u16, 3, 4, 5, 6, 7, 8] {
        bytes[8..10].copy_from_slice(&v.to_le_bytes());
        let err = decode::<LibToy>(&bytes).unwrap_err();
        assert_eq!(
            err,
            ModelFileError::OlderVersion {
                found: v,
                oldest: 9,
                supported: 9
            }
        );
        assert!(err.to_string().contains("retrain"), "{err}");
        let old = text.replace("\"mpfuse_format\": 9", &format!("\"mpfuse_format\": {v}"));
        assert_ne!(old, text);
        assert!(matches!(
            import_json::<LibToy>(&old),
            Err(ModelFileError::OlderVersion { found, oldest: 9, .. }) if found == v
        ));
    }
}

fn toy() -> Toy {
    Toy {
        name: "toy".into(),
        values: vec![1.5, -2.0, f64::MIN_POSITIVE, 1e300],
        nested: vec![vec![1, 2, 3], vec![], vec![u32::MAX]],
    }
}

fn image() -> Vec<u8> {
    encode(&toy()).unwrap()
}

/// Rewrites the CRC so that a payload edit reaches the decoder.
fn fix_crc(bytes: &mut [u8]) {
    let crc = crc32fast::hash(&bytes[HEADER_LEN..]);
    bytes[20..24].copy_from_slice(&crc.to_le_bytes());
}

#[test]
fn round_trip() {
    let bytes = image();
    assert_eq!(&bytes[..8], &MAGIC);
    assert_eq!(decode::<Toy>(&bytes).unwrap(), toy());
    let (header, payload) = open(&bytes).unwrap();
    assert_eq!(header.kind, PayloadKind::Gmm);
    assert_eq!(header.version, FORMAT_VERSION);
    assert_eq!(header.payload_len as usize, payload.len());
}

#[test]
fn json_round_trip_and_kind_check() {
    let text = to_json(&toy()).unwrap();
    assert!(text.contains("\"kind\": \"gmm\""));
    assert_eq!(import_json::<Toy>(&text).unwrap(), toy());
    assert!(matches!(
        import_json::<Other>(&text),
        Err(ModelFileError::WrongKind { .. })
    ));
    let newer = text.replace("\"mpfuse_format\": 9", "\"mpfuse_format\": 10");
    assert!(matches!(
        import_json::<Toy>(&newer),
        Err(ModelFileError::NewerVersion { found: 10, .. })
    ));
    assert!(matches!(
        import_json::<Toy>("{"),
        Err(ModelFileError::Json { .. })
    ));
}

#[test]
fn every_truncation_is_truncated() {
    let bytes = image();
    for len in 0..bytes.len() {
        let err = decode::<Toy>(&bytes[..len]).unwrap_err();
        assert!(
            matches!(err, ModelFileError::Truncated { .. }),
            "len {len}: {err}"
        );
    }
}

#[test]
fn trailing_bytes() {
    let mut bytes = image();
    bytes.extend_from_slice(b"xx");
    assert_eq!(
        decode::<Toy>(&bytes).unwrap_err(),
        ModelFileError::TrailingData { extra: 2 }
    );
}

#[test]
fn foreign_file() {
    let err = decode::<Toy>(b"PK\x03\x04 this is a zip file, not a model").unwrap_err();
    assert!(matches!(err, ModelFileError::BadMagic { .. }));
    assert!(err.to_string().contains("not an mpfuse model file"));
    assert!(matches!(
        decode::<Toy>(b"{\"json\": 1}"),
        Err(ModelFileError::BadMagic { .. })
    ));
}

#[test]
fn newer_and_zero_version() {
    let mut bytes = image();
    bytes[8..10].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    let err = decode::<Toy>(&bytes).unwrap_err();
    assert_eq!(
        err,
        ModelFileError::NewerVersion {
            found: 10,
            supported: 9
        }
    );
    assert!(err.to_string().contains("newer"));
    // A version-1 file (before frames and per-entry experts) gets its own typed error; the
    // toy payload (a GMM kind) still reads at version 2.
    bytes[8..10].copy_from_slice(&1u16.to_le_bytes());
    let err = decode::<Toy>(&bytes).unwrap_err();
    assert_eq!(
        err,
        ModelFileError::OlderVersion {
            found: 1,
            oldest: 2,
            supported: 9
        }
    );
    assert!(err.to_string().contains("retrain"), "{err}");
    bytes[8..10].copy_from_slice(&2u16.to_le_bytes());
    assert_eq!(decode::<Toy>(&bytes).unwrap(), toy());
    bytes[8..10].copy_from_slice(&0u16.to_le_bytes());
    assert_eq!(
        decode::<Toy>(&bytes).unwrap_err(),
        ModelFileError::BadVersion { found: 0 }
    );
}

#[test]
fn unknown_and_wrong_kind() {
    let mut bytes = image();
    assert_eq!(
        decode::<Other>(&bytes).unwrap_err(),
        ModelFileError::WrongKind {
            expected: PayloadKind::Gp,
            found: PayloadKind::Gmm
        }
    );
    bytes[10..12].copy_from_slice(&999u16.to_le_bytes());
    assert_eq!(
        decode::<Toy>(&bytes).unwrap_err(),
        ModelFileError::UnknownKind { code: 999 }
    );
}

#[test]
fn huge_declared_length_is_rejected_before_allocation() {
    let mut bytes = image();
    bytes[12..20].copy_from_slice(&u64::MAX.to_le_bytes());
    assert!(matches!(
        decode::<Toy>(&bytes),
        Err(ModelFileError::TooLarge { .. })
    ));
    bytes[12..20].copy_from_slice(&((MAX_PAYLOAD_BYTES as u64) - 1).to_le_bytes());
    assert!(matches!(
        decode::<Toy>(&bytes),
        Err(ModelFileError::Truncated { .. })
    ));
}

#[test]
fn payload_bit_flip_is_a_checksum_error() {
    let bytes = image();
    for i in HEADER_LEN..bytes.len() {
        let mut b = bytes.clone();
        b[i] ^= 0x10;
        assert!(
            matches!(decode::<Toy>(&b), Err(ModelFileError::Checksum { .. })),
            "byte {i}"
        );
    }
    let mut b = bytes.clone();
    b[21] ^= 1;
    assert!(matches!(
        decode::<Toy>(&b),
        Err(ModelFileError::Checksum { .. })
    ));
}

#[test]
fn valid_checksum_but_garbage_payload_is_a_decode_error() {
    // A vector length prefix of ~2^62 elements: bincode's limit must refuse it without allocating.
    let mut bytes = image();
    let garbage = [
        0xfc, 3, b't', b'o', b'y', 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x3f,
    ];
    bytes.truncate(HEADER_LEN);
    bytes.extend_from_slice(&garbage);
    bytes[12..20].copy_from_slice(&(garbage.len() as u64).to_le_bytes());
    fix_crc(&mut bytes);
    assert!(matches!(
        decode::<Toy>(&bytes),
        Err(ModelFileError::Decode { .. })
    ));
}

#[test]
fn unconsumed_payload_is_reported() {
    let mut bytes = encode(&Other(7)).unwrap();
    bytes.push(0);
    let len = (bytes.len() - HEADER_LEN) as u64;
    bytes[12..20].copy_from_slice(&len.to_le_bytes());
    fix_crc(&mut bytes);
    assert_eq!(
        decode::<Other>(&bytes).unwrap_err(),
        ModelFileError::PayloadNotConsumed {
            consumed: 1,
            len: 2
        }
    );
}

#[test]
fn files_save_load_atomically() {
    let dir = std::env::temp_dir().join(format!("mpfuse-container-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("toy.mpf");
    save_model(&path, &toy()).unwrap();
    assert_eq!(load_model::<Toy>(&path).unwrap(), toy());
    assert_eq!(read_header(&path).unwrap().kind, PayloadKind::Gmm);
    // Overwrite: no temporary file is left behind.
    save_model(&path, &toy()).unwrap();
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    let json = dir.join("toy.json");
    export_json(&json, &toy()).unwrap();
    assert_eq!(load_model::<Toy>(&json).unwrap(), toy());
    // Truncated file on disk: typed error with the path.
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
    let err = load_model::<Toy>(&path).unwrap_err();
    assert!(matches!(
        &err,
        MpfuseError::ModelFile {
            source: ModelFileError::Truncated { .. },
            ..
        }
    ));
    assert!(err.to_string().contains("toy.mpf"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

thread_local! {
    static WATCHING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    static PANICKED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`, returning its value (`None` if it panicked) and whether anything panicked on this
/// thread meanwhile, even a panic that `decode`'s own `catch_unwind` turned into an error: the
/// decoder must reject bad bytes by checking them, since the fuzzer aborts on any panic (the
/// approach of `tests/robustness_files.rs`).
fn watch_panics<R>(f: impl FnOnce() -> R + std::panic::UnwindSafe) -> (Option<R>, bool) {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if WATCHING.get() {
                PANICKED.set(true);
            } else {
                default(info);
            }
        }));
    });
    WATCHING.set(true);
    PANICKED.set(false);
    let r = std::panic::catch_unwind(f).ok();
    WATCHING.set(false);
    let panicked = r.is_none() || PANICKED.get();
    (r, panicked)
}

/// A payload type whose decoder panics on one value, as a third-party `Deserialize` might.
#[derive(Debug, Clone, PartialEq, Serialize)]
struct Fragile(u8);

impl<'de> serde::Deserialize<'de> for Fragile {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = u8::deserialize(d)?;
        assert!(v != 0xAB, "Fragile cannot hold 0xAB");
        Ok(Fragile(v))
    }
}

impl ModelPayload for Fragile {
    const KIND: PayloadKind = PayloadKind::Gmm;
}

/// The decoder's last line of defence turns a panic into a typed error, and the panic watch
/// used by the proptests below still sees it (so they can fail on a decoder that panics).
#[test]
fn a_caught_decoder_panic_is_an_error_and_is_seen() {
    let bytes = encode(&Fragile(0xAB)).unwrap();
    let (r, panicked) = watch_panics(|| decode::<Fragile>(&bytes));
    assert!(
        matches!(r, Some(Err(ModelFileError::Decode { .. }))),
        "{r:?}"
    );
    assert!(panicked, "the watch missed a caught panic");
    let bytes = encode(&Fragile(1)).unwrap();
    let (r, panicked) = watch_panics(|| decode::<Fragile>(&bytes));
    assert_eq!(r, Some(Ok(Fragile(1))));
    assert!(!panicked);
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(64)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    /// Random byte flips anywhere never panic, and a changed file never decodes silently to a
    /// different value.
    #[test]
    fn random_flips_never_panic(flips in proptest::collection::vec((0usize..4096, 1u8..=255), 1..8)) {
        let mut bytes = image();
        for (pos, mask) in flips {
            let i = pos % bytes.len();
            bytes[i] ^= mask;
        }
        let (r, panicked) = watch_panics(|| decode::<Toy>(&bytes));
        prop_assert!(!panicked, "the decoder panicked (caught or not)");
        if let Some(Ok(v)) = r {
            prop_assert_eq!(v, toy());
        }
    }

    /// Random truncations and random tails never panic.
    #[test]
    fn random_truncation_and_garbage(cut in 0usize..512, tail in proptest::collection::vec(any::<u8>(), 0..64)) {
        let mut bytes = image();
        bytes.truncate(cut.min(bytes.len()));
        bytes.extend_from_slice(&tail);
        let (_, panicked) = watch_panics(|| (decode::<Toy>(&bytes), decode::<Other>(&bytes)));
        prop_assert!(!panicked, "the decoder panicked (caught or not)");
    }

    /// Arbitrary bytes behind a valid header and checksum never panic the decoder.
    #[test]
    fn arbitrary_payload_with_valid_crc(payload in proptest::collection::vec(any::<u8>(), 0..256)) {
        let mut bytes = image();
        bytes.truncate(HEADER_LEN);
        bytes.extend_from_slice(&payload);
        bytes[12..20].copy_from_slice(&(payload.len() as u64).to_le_bytes());
        fix_crc(&mut bytes);
        let (r, panicked) = watch_panics(|| decode::<Toy>(&bytes));
        prop_assert!(!panicked, "the decoder panicked (caught or not)");
        prop_assert!(r.is_some());
    }

    /// The same for the real model types behind a valid header: arbitrary payloads of every
    /// kind are typed errors (or valid models), never a panic, caught or not.
    #[test]
    fn arbitrary_model_payloads_never_panic(payload in proptest::collection::vec(any::<u8>(), 0..512)) {
        use crate::models::{GmmModel, GpModel, LibraryModel, TpGmmModel};
        for kind in PayloadKind::ALL {
            let mut bytes = Vec::with_capacity(HEADER_LEN + payload.len());
            bytes.extend_from_slice(&MAGIC);
            bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
            bytes.extend_from_slice(&kind.code().to_le_bytes());
            bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
            bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
            bytes.extend_from_slice(&payload);
            let (_, panicked) = watch_panics(|| {
                let _ = decode::<GmmModel>(&bytes);
                let _ = decode::<GpModel>(&bytes);
                let _ = decode::<LibraryModel>(&bytes);
                let _ = decode::<TpGmmModel>(&bytes);
            });
            prop_assert!(!panicked, "a {} payload panicked the decoder", kind);
        }
    }
}
