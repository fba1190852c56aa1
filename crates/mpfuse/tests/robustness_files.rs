//! Bad files through the public API (`mpfuse::io`, `mpfuse::yumi`): model files truncated,
//! bit-flipped, with an oversized declared length or an unknown version, read from disk;
//! malformed CSV, `.npy`, manifests and URDF. Every case is a typed error naming the file (or a
//! valid result), never a panic or a huge allocation. Complements the unit tests of
//! `mpfuse::io` (container, table, manifest) and `yumi-kin` (tree), which the catalogue in
//! `docs/robustness.md` also cites.

use std::path::{Path, PathBuf};

use mpfuse::io::{self, FORMAT_VERSION, HEADER_LEN, MAX_PAYLOAD_BYTES, Manifest, ModelFileError};
use mpfuse::models::{GmmModel, LibraryModel};
use mpfuse::nalgebra::DMatrix;
use mpfuse::yumi::{KinTree, YumiError};
use mpfuse::{MpfuseError, gmm::GmmParams};

/// A temporary folder removed on drop.
struct Dir(PathBuf);

impl Dir {
    fn new(tag: &str) -> Dir {
        let p = std::env::temp_dir().join(format!("mpfuse-robust-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&p).unwrap();
        Dir(p)
    }
    fn write(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }
}

impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn gmm_model() -> GmmModel {
    let data = DMatrix::from_fn(40, 3, |i, j| {
        let t = i as f64 / 39.0;
        if j == 0 {
            t
        } else {
            ((j + 1) as f64 * t).sin()
        }
    });
    let gmm = GmmParams::new(2).fit(&data).unwrap().into_gmm();
    GmmModel {
        columns: vec!["t".into(), "x".into(), "y".into()],
        input_range: [0.0, 1.0],
        gmm,
    }
}

fn model_err(r: mpfuse::Result<GmmModel>) -> ModelFileError {
    match r {
        Err(MpfuseError::ModelFile { source, .. }) => source,
        other => panic!("expected a model-file error, got {other:?}"),
    }
}

/// The fuzz targets' helpers (CRC32), shared rather than copied.
#[path = "../../../tests/fuzz/targets.rs"]
mod targets;

/// Patches the header's CRC32 to match the payload, so the payload itself is what is tested.
fn reseal(bytes: &mut [u8]) {
    let crc = targets::crc32(&bytes[HEADER_LEN..]);
    bytes[20..24].copy_from_slice(&crc.to_le_bytes());
}

// ------------------------------------------------------------------------------------------
// model files on disk

#[test]
fn model_file_truncated_on_disk_at_every_length() {
    let d = Dir::new("trunc");
    let bytes = io::encode(&gmm_model()).unwrap();
    for len in 0..bytes.len() {
        let p = d.write("m.mpf", &bytes[..len]);
        let e = model_err(io::load_model::<GmmModel>(&p));
        assert!(
            matches!(
                e,
                ModelFileError::Truncated { .. } | ModelFileError::BadMagic { .. }
            ),
            "len {len}: {e}"
        );
    }
    let p = d.write("m.mpf", &bytes);
    assert_eq!(io::load_model::<GmmModel>(&p).unwrap(), gmm_model());
}

/// Every flip is an error, except one that turns the format version into an older version that
/// still reads this kind (a GMM file of version 3 flipped to 2: the GMM payload did not change
/// between them), which decodes to the same model.
#[test]
fn every_single_bit_flip_of_a_model_file_is_an_error() {
    let bytes = io::encode(&gmm_model()).unwrap();
    for bit in 0..bytes.len() * 8 {
        let mut b = bytes.clone();
        b[bit / 8] ^= 1 << (bit % 8);
        let r = io::decode::<GmmModel>(&b);
        let version = u16::from_le_bytes([b[8], b[9]]);
        if (8..10).contains(&(bit / 8))
            && (io::PayloadKind::Gmm.oldest_readable_version()..io::FORMAT_VERSION)
                .contains(&version)
        {
            assert_eq!(r.unwrap(), gmm_model(), "version {version}");
            continue;
        }
        assert!(
            r.is_err(),
            "flip of bit {bit} (byte {}) went unnoticed",
            bit / 8
        );
    }
}

#[test]
fn oversized_declared_length_is_rejected_before_reading() {
    let d = Dir::new("huge");
    let mut bytes = io::encode(&gmm_model()).unwrap();
    for declared in [u64::MAX, 1 << 40, MAX_PAYLOAD_BYTES as u64 + 1] {
        bytes[12..20].copy_from_slice(&declared.to_le_bytes());
        let p = d.write("huge.mpf", &bytes);
        let e = model_err(io::load_model::<GmmModel>(&p));
        assert!(
            matches!(e, ModelFileError::TooLarge { declared: x, .. } if x == declared),
            "{e}"
        );
        assert!(matches!(
            io::read_header(&p),
            Err(MpfuseError::ModelFile { .. })
        ));
    }
    // Within the limit but longer than the file: truncated, nothing allocated for it.
    bytes[12..20].copy_from_slice(&(MAX_PAYLOAD_BYTES as u64).to_le_bytes());
    let p = d.write("long.mpf", &bytes);
    assert!(matches!(
        model_err(io::load_model::<GmmModel>(&p)),
        ModelFileError::Truncated { .. }
    ));
}

#[test]
fn unknown_versions_and_kinds_on_disk() {
    let d = Dir::new("version");
    let good = io::encode(&gmm_model()).unwrap();
    for v in [0u16, FORMAT_VERSION + 1, u16::MAX] {
        let mut b = good.clone();
        b[8..10].copy_from_slice(&v.to_le_bytes());
        let e = model_err(io::load_model::<GmmModel>(d.write("v.mpf", &b)));
        assert!(
            matches!(
                e,
                ModelFileError::NewerVersion { .. } | ModelFileError::BadVersion { .. }
            ),
            "{v}: {e}"
        );
    }
    let mut b = good.clone();
    b[10..12].copy_from_slice(&999u16.to_le_bytes());
    assert!(matches!(
        model_err(io::load_model::<GmmModel>(d.write("k.mpf", &b))),
        ModelFileError::UnknownKind { code: 999 }
    ));
    // A GMM file read as a library.
    match io::load_model::<LibraryModel>(d.write("g.mpf", &good)) {
        Err(MpfuseError::ModelFile {
            source: ModelFileError::WrongKind { .. },
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    // Foreign files: empty, PNG, text.
    for (name, bytes) in [
        ("empty.mpf", &b""[..]),
        ("png.mpf", b"\x89PNG\r\n\x1a\n0000000000000000"),
        ("t.mpf", b"hello"),
    ] {
        let e = model_err(io::load_model::<GmmModel>(d.write(name, bytes)));
        assert!(
            matches!(
                e,
                ModelFileError::BadMagic { .. } | ModelFileError::Truncated { .. }
            ),
            "{name}: {e}"
        );
    }
}

#[test]
fn valid_checksum_over_a_corrupted_payload_is_a_decode_error_or_a_valid_model() {
    let good = io::encode(&gmm_model()).unwrap();
    for i in HEADER_LEN..good.len() {
        for v in [0x00, 0xFF, 0x80] {
            let mut b = good.clone();
            b[i] = v;
            reseal(&mut b);
            match io::decode::<GmmModel>(&b) {
                Ok(m) => {
                    // Decoding validates the mixture: whatever got through is usable.
                    assert!(m.gmm.weights().iter().all(|w| w.is_finite()));
                    assert!(
                        m.gmm
                            .components()
                            .iter()
                            .all(|c| c.cov().iter().all(|x| x.is_finite()))
                    );
                }
                Err(e) => assert!(
                    matches!(
                        e,
                        ModelFileError::Decode { .. } | ModelFileError::PayloadNotConsumed { .. }
                    ),
                    "{e}"
                ),
            }
        }
    }
}

#[test]
fn json_exports_that_are_truncated_newer_or_of_another_kind() {
    let d = Dir::new("json");
    let text = io::to_json(&gmm_model()).unwrap();
    for cut in [1, text.len() / 2, text.len() - 1] {
        let p = d.write("m.json", &text.as_bytes()[..cut]);
        assert!(
            matches!(
                model_err(io::load_model::<GmmModel>(&p)),
                ModelFileError::Json { .. }
            ),
            "cut {cut}"
        );
    }
    let newer = text.replacen(
        &format!("\"mpfuse_format\": {FORMAT_VERSION}"),
        "\"mpfuse_format\": 99",
        1,
    );
    assert!(matches!(
        io::import_json::<GmmModel>(&newer),
        Err(ModelFileError::NewerVersion { found: 99, .. })
    ));
    assert!(matches!(
        io::import_json::<LibraryModel>(&text),
        Err(ModelFileError::WrongKind { .. })
    ));
    let nan = text.replacen(
        "\"input_range\": [\n      0.0",
        "\"input_range\": [\n      NaN",
        1,
    );
    assert!(io::import_json::<GmmModel>(&nan).is_err());
}

#[test]
fn saving_into_a_missing_folder_is_an_io_error_and_leaves_nothing() {
    let d = Dir::new("save");
    let p = d.0.join("no/such/folder/m.mpf");
    assert!(matches!(
        io::save_model(&p, &gmm_model()),
        Err(MpfuseError::Io { .. })
    ));
    let p = d.0.join("m.mpf");
    io::save_model(&p, &gmm_model()).unwrap();
    let names: Vec<_> = std::fs::read_dir(&d.0)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "temporary files left behind: {names:?}");
}

// ------------------------------------------------------------------------------------------
// CSV

#[test]
fn malformed_csv_files_are_typed_errors() {
    let d = Dir::new("csv");
    let cases: [(&str, &[u8]); 9] = [
        ("inf.csv", b"t,x,y\n0,1,2\n1,inf,2\n"),
        ("neg-inf.csv", b"t,x,y\n0,1,-inf\n"),
        ("header-only.csv", b"t,x,y\n"),
        ("zero-bytes.csv", b""),
        ("binary.csv", b"\x00\xff\xfe\x01garbage\n\x02"),
        ("unterminated-quote.csv", b"t,x,y\n0,\"1,2\n"),
        ("empty-name.csv", b"t,,y\n0,1,2\n"),
        ("long-row.csv", b"t,x,y\n0,1,2,3\n"),
        ("hex.csv", b"t,x,y\n0,0x10,2\n"),
    ];
    for (name, bytes) in cases {
        let p = d.write(name, bytes);
        let e = io::read_csv(&p).expect_err(name);
        assert!(
            matches!(
                e,
                MpfuseError::Csv { .. }
                    | MpfuseError::NonFinite { .. }
                    | MpfuseError::Empty { .. }
                    | MpfuseError::Columns { .. }
            ),
            "{name}: {e}"
        );
        assert!(
            e.to_string().contains(name),
            "{name}: message without the file name: {e}"
        );
    }
    // One sample is a valid table; a demonstration with one row is the framework's to reject.
    let one = io::read_csv(d.write("one.csv", b"t,x,y\n0,1,2\n")).unwrap();
    assert_eq!((one.n_rows(), one.n_cols()), (1, 3));
}

// ------------------------------------------------------------------------------------------
// NPY

/// A `.npy` v1.0 image with the given header dictionary and raw data bytes.
fn npy(dict: &str, data: &[u8]) -> Vec<u8> {
    let mut h = dict.as_bytes().to_vec();
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(b' ');
    }
    h.push(b'\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(h.len() as u16).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(data);
    out
}

fn f8(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

#[test]
fn malformed_npy_files_are_typed_errors() {
    let d = Dir::new("npy");
    let ok =
        |shape: &str| format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
    let cases: Vec<(&str, Vec<u8>)> = vec![
        (
            "lying-shape.npy",
            npy(&ok("(1000000000, 3)"), &f8(&[0.0, 1.0, 2.0])),
        ),
        (
            "overflow-shape.npy",
            npy(
                &ok("(18446744073709551615, 18446744073709551615)"),
                &f8(&[0.0]),
            ),
        ),
        ("three-d.npy", npy(&ok("(2, 2, 2)"), &f8(&[0.0; 8]))),
        ("truncated-data.npy", npy(&ok("(4, 3)"), &f8(&[0.0; 5]))),
        (
            "nan.npy",
            npy(&ok("(2, 3)"), &f8(&[0.0, 1.0, 2.0, 1.0, f64::NAN, 3.0])),
        ),
        (
            "inf.npy",
            npy(&ok("(1, 3)"), &f8(&[0.0, f64::INFINITY, 3.0])),
        ),
        (
            "big-endian.npy",
            npy(
                "{'descr': '>f8', 'fortran_order': False, 'shape': (1, 3), }",
                &[0u8; 24],
            ),
        ),
        (
            "int.npy",
            npy(
                "{'descr': '<i8', 'fortran_order': False, 'shape': (1, 3), }",
                &[0u8; 24],
            ),
        ),
        (
            "object.npy",
            npy(
                "{'descr': '|O', 'fortran_order': False, 'shape': (1, 3), }",
                &[0u8; 24],
            ),
        ),
        ("empty-shape.npy", npy(&ok("(0, 3)"), &[])),
        (
            "bad-dict.npy",
            npy("{'descr': '<f8', 'shape': ", &f8(&[0.0; 3])),
        ),
        ("not-npy.npy", b"t,x,y\n0,1,2\n".to_vec()),
        ("magic-only.npy", b"\x93NUMPY".to_vec()),
        (
            "huge-header-len.npy",
            b"\x93NUMPY\x01\x00\xff\xff{".to_vec(),
        ),
    ];
    for (name, bytes) in &cases {
        let p = d.write(name, bytes);
        let e = io::read_npy(&p, None).expect_err(name);
        assert!(
            matches!(
                e,
                MpfuseError::Npy { .. } | MpfuseError::NonFinite { .. } | MpfuseError::Empty { .. }
            ),
            "{name}: {e}"
        );
        assert!(
            e.to_string().contains(name.trim_end_matches(".npy")),
            "{name}: {e}"
        );
    }
    // Column names that do not match the width.
    let p = d.write(
        "ok.npy",
        &npy(&ok("(2, 3)"), &f8(&[0.0, 1.0, 2.0, 1.0, 2.0, 3.0])),
    );
    let names = vec!["t".to_string(), "x".to_string()];
    assert!(matches!(
        io::read_npy(&p, Some(&names)),
        Err(MpfuseError::Npy { .. })
    ));
    assert_eq!(io::read_npy(&p, None).unwrap().n_rows(), 2);
}

// ------------------------------------------------------------------------------------------
// manifests

#[test]
fn malformed_manifests_are_typed_errors() {
    let path = Path::new("lib.toml");
    let demo = |task: &str| format!("[[datasets.demos]]\nfile = 'a.csv'\ntask = {task}\n");
    let cases: Vec<(&str, String, bool)> = vec![
        (
            "missing format",
            "[[datasets]]\nname = 'a'\n".to_string() + &demo("[1.0]"),
            false,
        ),
        (
            "newer format",
            "format = 99\n[[datasets]]\nname = 'a'\n".to_string() + &demo("[1.0]"),
            false,
        ),
        (
            "format zero",
            "format = 0\n[[datasets]]\nname = 'a'\n".to_string() + &demo("[1.0]"),
            false,
        ),
        ("negative format", "format = -1\n".to_string(), false),
        (
            "empty task",
            "format = 1\n[[datasets]]\nname = 'a'\n".to_string() + &demo("[]"),
            false,
        ),
        (
            "inf task",
            "format = 1\n[[datasets]]\nname = 'a'\n".to_string() + &demo("[inf]"),
            false,
        ),
        (
            "string task",
            "format = 1\n[[datasets]]\nname = 'a'\n".to_string() + &demo("['x']"),
            false,
        ),
        (
            "empty name",
            "format = 1\n[[datasets]]\nname = ''\n".to_string() + &demo("[1.0]"),
            false,
        ),
        (
            "task_yaw out of range",
            "format = 1\ntask_yaw = [0, 5]\n[[datasets]]\nname = 'a'\n".to_string()
                + &demo("[1.0, 0.0]"),
            false,
        ),
        (
            "task_names mismatch",
            "format = 1\ntask_names = ['a', 'b']\n[[datasets]]\nname = 'a'\n".to_string()
                + &demo("[1.0]"),
            false,
        ),
        (
            "zero quaternion",
            "format = 1\n[[datasets]]\nname = 'a'\n".to_string()
                + &demo("[1.0]")
                + "frames = [{ position = [0.0, 0.0, 0.0], quaternion = [0.0, 0.0, 0.0, 0.0] }]\n",
            false,
        ),
        (
            "4-D frame",
            "format = 1\n[[datasets]]\nname = 'a'\n".to_string()
                + &demo("[1.0]")
                + "frames = [{ position = [0.0, 0.0, 0.0, 0.0] }]\n",
            false,
        ),
        (
            "ragged matrix",
            "format = 1\n[[datasets]]\nname = 'a'\n".to_string()
                + &demo("[1.0]")
                + "frames = [{ position = [0.0, 0.0], matrix = [[1.0], [0.0, 1.0]] }]\n",
            false,
        ),
        ("not TOML", "\u{0}\u{1}binary".to_string(), false),
        ("JSON as TOML", "{\"format\": 1}".to_string(), false),
        ("JSON without datasets", "{\"format\": 1}".to_string(), true),
        (
            "JSON trailing garbage",
            "{\"format\": 1, \"datasets\": []} x".to_string(),
            true,
        ),
        (
            "JSON huge number",
            "{\"format\": 1e400, \"datasets\": []}".to_string(),
            true,
        ),
    ];
    for (what, text, json) in &cases {
        match Manifest::parse(text, *json, path, Path::new(".")) {
            Err(MpfuseError::Manifest { path: p, message }) => {
                assert_eq!(p, path, "{what}");
                assert!(!message.is_empty(), "{what}");
            }
            other => panic!("{what}: expected a manifest error, got {other:?}"),
        }
    }
}

#[test]
fn manifest_with_missing_or_bad_demonstration_files() {
    let d = Dir::new("manifest");
    d.write("ok.csv", b"t,x,y\n0,0,0\n0.5,1,1\n1,2,2\n");
    d.write("back.csv", b"t,x,y\n0,0,0\n0,1,1\n");
    d.write("four.csv", b"t,x,y,z\n0,0,0,0\n1,1,1,1\n");
    let text = |a: &str, b: &str| {
        format!(
            "format = 1\n[[datasets]]\nname = 'a'\n[[datasets.demos]]\nfile = '{a}'\ntask = [0.0]\n[[datasets.demos]]\nfile = '{b}'\ntask = [1.0]\n"
        )
    };
    let load = |a: &str, b: &str| {
        let p = d.write("lib.toml", text(a, b).as_bytes());
        Manifest::load(&p).unwrap().load_demos()
    };
    assert!(load("ok.csv", "ok.csv").is_ok());
    assert!(matches!(
        load("ok.csv", "missing.csv"),
        Err(MpfuseError::Io { .. })
    ));
    assert!(matches!(
        load("ok.csv", "back.csv"),
        Err(MpfuseError::Columns { .. })
    ));
    assert!(matches!(
        load("ok.csv", "four.csv"),
        Err(MpfuseError::Columns { .. })
    ));
    // Orientation columns: loaded and checked; a garbled one is an error naming the file.
    d.write(
        "pose.csv",
        b"t,x,y,qw,qx,qy,qz\n0,0,0,1,0,0,0\n1,1,1,-0.8,0,0,-0.6\n",
    );
    d.write(
        "garbled.csv",
        b"t,x,y,qw,qx,qy,qz\n0,0,0,1,0,0,0\n1,1,1,0.5,0,0,0\n",
    );
    let loaded = load("pose.csv", "ok.csv").unwrap();
    let o = loaded[0].demos[0].orientation.as_ref().unwrap();
    assert_eq!(
        o.quats[1],
        [0.8, 0.0, 0.0, 0.6],
        "made continuous with row 1"
    );
    assert!(loaded[0].demos[1].orientation.is_none());
    match load("pose.csv", "garbled.csv") {
        Err(MpfuseError::Columns { path, message }) => {
            assert!(
                path.ends_with("garbled.csv") && message.contains("data row 2"),
                "{message}"
            )
        }
        other => panic!("expected a column error, got {other:?}"),
    }
}

// ------------------------------------------------------------------------------------------
// URDF

fn urdf(body: &str) -> String {
    format!(
        "<?xml version=\"1.0\"?>\n<robot name=\"r\">\n<link name=\"base\"/>\n<link name=\"a\"/>\n{body}\n</robot>"
    )
}

fn joint(kind: &str, parent: &str, child: &str, extra: &str) -> String {
    format!(
        "<joint name=\"j_{child}\" type=\"{kind}\"><parent link=\"{parent}\"/><child link=\"{child}\"/>{extra}</joint>"
    )
}

#[test]
fn malformed_urdf_gives_its_variant() {
    let root = Path::new("/pkg");
    let limit =
        "<axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/>";
    let cases: Vec<(&str, String)> = vec![
        ("not xml", "<robot name=".to_string()),
        ("empty", String::new()),
        ("no links", "<robot name=\"r\"></robot>".to_string()),
        ("unknown parent", urdf(&joint("revolute", "nowhere", "a", limit))),
        ("two roots", urdf("")),
        ("cycle", urdf(&(joint("fixed", "base", "a", "") + &joint("fixed", "a", "base", "")))),
        ("inverted limits", urdf(&joint("revolute", "base", "a", "<axis xyz=\"0 0 1\"/><limit lower=\"1\" upper=\"-1\" effort=\"1\" velocity=\"1\"/>"))),
        ("zero axis", urdf(&joint("revolute", "base", "a", "<axis xyz=\"0 0 0\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/>"))),
        ("nan origin", urdf(&joint("fixed", "base", "a", "<origin xyz=\"NaN 0 0\"/>"))),
        ("inf rpy", urdf(&joint("fixed", "base", "a", "<origin rpy=\"0 inf 0\"/>"))),
        ("floating", urdf(&joint("floating", "base", "a", ""))),
        ("duplicate link", "<robot name=\"r\"><link name=\"a\"/><link name=\"a\"/></robot>".to_string()),
        (
            "mesh outside root",
            "<robot name=\"r\"><link name=\"a\"><collision><geometry><mesh filename=\"package://p/../../etc/passwd\"/></geometry></collision></link></robot>".to_string(),
        ),
        (
            "negative box",
            "<robot name=\"r\"><link name=\"a\"><collision><geometry><box size=\"1 -1 1\"/></geometry></collision></link></robot>".to_string(),
        ),
    ];
    for (what, xml) in &cases {
        let e = KinTree::from_urdf_str(xml, root)
            .err()
            .unwrap_or_else(|| panic!("{what}: accepted"));
        let expected = match *what {
            "not xml" | "empty" | "no links" => matches!(e, YumiError::MalformedUrdf { .. }),
            "unknown parent" => matches!(e, YumiError::UnknownLink { .. }),
            "two roots" => matches!(e, YumiError::MultipleRoots { .. }),
            "cycle" => matches!(
                e,
                YumiError::Cycle { .. } | YumiError::MultipleParents { .. }
            ),
            "inverted limits" | "zero axis" => matches!(e, YumiError::InvalidJoint { .. }),
            "nan origin" | "inf rpy" | "negative box" => matches!(
                e,
                YumiError::NonFinite { .. } | YumiError::MalformedUrdf { .. }
            ),
            "floating" => matches!(
                e,
                YumiError::UnsupportedJoint { .. } | YumiError::MalformedUrdf { .. }
            ),
            "duplicate link" => matches!(e, YumiError::DuplicateLink { .. }),
            "mesh outside root" => matches!(e, YumiError::MeshOutsidePackage { .. }),
            _ => unreachable!(),
        };
        assert!(expected, "{what}: got {e:?}");
    }
}

#[test]
fn urdf_with_huge_offsets_gives_finite_kinematics_or_an_error() {
    let xml = urdf(&joint(
        "prismatic",
        "base",
        "a",
        "<origin xyz=\"1e308 1e308 0\"/><axis xyz=\"1 0 0\"/><limit lower=\"0\" upper=\"1e308\" effort=\"1\" velocity=\"1\"/>",
    ));
    if let Ok(tree) = KinTree::from_urdf_str(&xml, Path::new("/pkg")) {
        match tree.fk(&[1e308], "a") {
            Ok(p) => assert!(
                p.translation.vector.iter().all(|v| v.is_finite()),
                "FK overflowed: {p:?}"
            ),
            Err(e) => assert!(matches!(e, YumiError::NonFinite { .. }), "{e}"),
        }
    }
}

#[test]
fn urdf_file_that_does_not_exist_is_an_io_error() {
    let e = KinTree::from_urdf_file(Path::new("/no/such/robot.urdf"), None).unwrap_err();
    assert!(matches!(e, YumiError::Io { .. }), "{e}");
}

// ------------------------------------------------------------------------------------------
// matrix dimensions that overflow (found by the fuzzer: nalgebra 0.35 multiplies
// `nrows * ncols` unchecked when it deserialises a `DMatrix`)

/// `payload` with the `DMatrix` stored as `values` followed by its dimensions `(nrows, ncols)`
/// (bincode varints) rewritten to `(2⁶³, 2)`, whose product overflows; the header re-sealed.
fn overflow_matrix_dims(file: &[u8], values: &[f64], nrows: u8, ncols: u8) -> Vec<u8> {
    let payload = &file[HEADER_LEN..];
    let mut needle: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    needle.extend_from_slice(&[nrows, ncols]);
    let at = payload
        .windows(needle.len())
        .position(|w| w == needle.as_slice())
        .expect("the matrix in the payload")
        + needle.len()
        - 2;
    let mut p = payload[..at].to_vec();
    p.push(253); // bincode varint: u64 follows
    p.extend_from_slice(&(1u64 << 63).to_le_bytes());
    p.push(2);
    p.extend_from_slice(&payload[at + 2..]);
    let mut out = file[..HEADER_LEN].to_vec();
    out[12..20].copy_from_slice(&(p.len() as u64).to_le_bytes());
    out.extend_from_slice(&p);
    reseal(&mut out);
    out
}

thread_local! {
    static WATCHING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    static PANICKED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`, reporting whether anything panicked on this thread while it ran, even a panic that
/// was caught inside `f` (a decoder must reject bad input, not rely on unwinding: the fuzzer
/// aborts on any panic, and in release builds nalgebra's overflow does not panic but wraps).
fn watch_panics<R>(
    f: impl FnOnce() -> R + std::panic::UnwindSafe,
) -> (std::thread::Result<R>, bool) {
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
    let r = std::panic::catch_unwind(f);
    WATCHING.set(false);
    (r, PANICKED.get())
}

#[test]
fn gp_model_with_overflowing_matrix_dimensions_is_a_decode_error() {
    use mpfuse::gp::{GpParams, Kernel};
    use mpfuse::models::GpModel;
    let xs = [0.125, 0.375, 0.625, 0.875];
    let x = DMatrix::from_column_slice(4, 1, &xs);
    let y = DMatrix::from_column_slice(4, 1, &[0.0, 1.0, 0.5, 0.25]);
    let gp = GpParams::new(Kernel::SquaredExponential)
        .fit(&x, &y)
        .unwrap();
    let model = GpModel {
        input_columns: vec!["q".into()],
        output_columns: vec!["y".into()],
        gp,
    };
    let bytes = overflow_matrix_dims(&io::encode(&model).unwrap(), &xs, 4, 1);
    let (r, panicked) = watch_panics(|| io::decode::<GpModel>(&bytes).map(|_| ()));
    assert!(matches!(r, Ok(Err(ModelFileError::Decode { .. }))), "{r:?}");
    assert!(
        !panicked,
        "the decoder panicked (caught) instead of rejecting the dimensions"
    );
}

#[test]
fn gmm_model_with_overflowing_covariance_dimensions_is_a_decode_error() {
    let model = gmm_model();
    let cov: Vec<f64> = model.gmm.component(0).cov().iter().copied().collect();
    let bytes = overflow_matrix_dims(&io::encode(&model).unwrap(), &cov, 3, 3);
    let (r, panicked) = watch_panics(|| io::decode::<GmmModel>(&bytes).map(|_| ()));
    assert!(matches!(r, Ok(Err(ModelFileError::Decode { .. }))), "{r:?}");
    assert!(
        !panicked,
        "the decoder panicked (caught) instead of rejecting the dimensions"
    );
}

/// Found by the fuzzer: npyz's header parser backtracks exponentially on nested brackets (a
/// 219-byte file kept `read_npy` busy forever). The read runs on a helper thread with a
/// generous watchdog so that a regression fails this test instead of hanging CI; a fixed reader
/// answers in microseconds.
#[test]
fn deeply_nested_npy_header_does_not_hang() {
    let d = Dir::new("npy-nested");
    let dict = format!(
        "{{'descr': {}'<f8', 'fortran_order': False, 'shape': (4, ), }}",
        "[".repeat(60)
    );
    let p = d.write("nested.npy", &npy(&dict, &f8(&[0.0; 4])));
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(io::read_npy(&p, None).map(|_| ()));
    });
    match rx.recv_timeout(std::time::Duration::from_secs(60)) {
        Ok(r) => assert!(matches!(r, Err(MpfuseError::Npy { .. })), "{r:?}"),
        Err(_) => {
            panic!("read_npy did not return within 60 s on a nested header (exponential parse)")
        }
    }
}

/// Issue 14: a model whose names contradict its dimensions cannot be decoded, from a model file
/// (valid checksum) or a JSON export alike; it used to decode and panic in the command line.
#[test]
fn inconsistent_model_metadata_is_a_decode_error_for_mpf_and_json() {
    let good = gmm_model();
    let bad_columns: [&[&str]; 5] = [
        &[],
        &["t"],
        &["t", "x"],
        &["t", "x", "y", "z"],
        &["t", "x", "x"],
    ];
    for cols in bad_columns {
        let mut m = good.clone();
        m.columns = cols.iter().map(|s| s.to_string()).collect();
        let bytes = io::encode(&m).unwrap();
        let (r, panicked) = watch_panics(|| io::decode::<GmmModel>(&bytes));
        assert!(!panicked, "{cols:?}: the decoder panicked");
        match r {
            Ok(Err(ModelFileError::Decode { message, .. })) => {
                assert!(
                    message.contains("inconsistent GMM model"),
                    "{cols:?}: {message}"
                )
            }
            other => panic!("{cols:?}: expected a decode error, got {other:?}"),
        }
        let text = io::to_json(&m).unwrap();
        match io::import_json::<GmmModel>(&text) {
            Err(ModelFileError::Json { message }) => {
                assert!(
                    message.contains("inconsistent GMM model"),
                    "{cols:?}: {message}"
                )
            }
            other => panic!("{cols:?}: expected a JSON error, got {other:?}"),
        }
    }
    let mut m = good.clone();
    m.input_range = [f64::NAN, 1.0];
    assert!(io::decode::<GmmModel>(&io::encode(&m).unwrap()).is_err());
    // The consistent model still round-trips exactly, through both formats.
    assert_eq!(
        io::decode::<GmmModel>(&io::encode(&good).unwrap()).unwrap(),
        good
    );
    assert_eq!(
        io::import_json::<GmmModel>(&io::to_json(&good).unwrap()).unwrap(),
        good
    );
}

/// The same for a library: metadata against the library's dimensions and expert count.
#[test]
fn inconsistent_library_metadata_is_a_decode_error() {
    use mpfuse::framework::{Dataset, Demonstration, Library, LibraryParams};
    let demo = |q: f64| {
        let rows: Vec<f64> = (0..12)
            .flat_map(|i| {
                let t = i as f64 / 11.0;
                [t, t, q * t * t]
            })
            .collect();
        Demonstration::new(DMatrix::from_row_slice(12, 3, &rows), vec![q])
    };
    let data = [Dataset::new(vec![
        demo(-0.2),
        demo(0.0),
        demo(0.2),
        demo(0.4),
    ])];
    let library = Library::train(&LibraryParams::new(2), &data).unwrap();
    let good = LibraryModel::new(library);
    assert_eq!(good.meta.columns, ["t", "x", "y"]);
    assert_eq!(good.meta.n_demos, [4]);
    let back: LibraryModel = io::decode(&io::encode(&good).unwrap()).unwrap();
    assert_eq!(back, good);
    type Edit = fn(&mut mpfuse::models::LibraryMeta);
    let edits: [(&str, Edit); 6] = [
        ("no columns", |m| m.columns.clear()),
        ("an extra column", |m| m.columns.push("z".into())),
        ("two experts named", |m| m.datasets.push("b".into())),
        ("no demo counts", |m| m.n_demos.clear()),
        ("task length", |m| m.task_dim = 2),
        ("yaw index", |m| m.task_yaw = Some([0, 1])),
    ];
    for (what, edit) in edits {
        let mut m = good.clone();
        edit(&mut m.meta);
        let (r, panicked) = watch_panics(|| io::decode::<LibraryModel>(&io::encode(&m).unwrap()));
        assert!(!panicked, "{what}: the decoder panicked");
        assert!(
            matches!(&r, Ok(Err(ModelFileError::Decode { message, .. })) if message.contains("inconsistent library model")),
            "{what}: {r:?}"
        );
        assert!(
            io::import_json::<LibraryModel>(&io::to_json(&m).unwrap()).is_err(),
            "{what}: JSON accepted"
        );
        assert!(
            LibraryModel::with_meta(m.meta.clone(), m.library.clone()).is_err(),
            "{what}: with_meta accepted"
        );
    }
}
