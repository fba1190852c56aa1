use super::*;

struct Dir(PathBuf);

impl Dir {
    fn new(tag: &str) -> Dir {
        let p = std::env::temp_dir().join(format!("mpfuse-table-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&p).unwrap();
        Dir(p)
    }
    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}

impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn csv_with_header_and_extra_columns() {
    let d = Dir::new("ok");
    let p = d.write(
        "a.csv",
        "t, x, y, force\n0, 1, 2, 9\n# a comment\n0.5, 1.5, 2.5, 8\n",
    );
    let t = read_csv(&p).unwrap();
    assert_eq!(t.columns, ["t", "x", "y", "force"]);
    assert_eq!(t.n_rows(), 2);
    assert_eq!(t.row(1), [0.5, 1.5, 2.5, 8.0]);
    let demo = t.demonstration().unwrap();
    assert_eq!(demo.columns, ["t", "x", "y"]);
    assert_eq!(demo.row(1), [0.5, 1.5, 2.5]);
    demo.check_time_increasing().unwrap();
}

#[test]
fn csv_errors_name_file_line_and_column() {
    let d = Dir::new("bad");
    let nan = d.write("nan.csv", "t,x,y\n0,1,2\n1,NaN,2\n");
    let err = read_csv(&nan).unwrap_err();
    assert!(
        matches!(&err, MpfuseError::NonFinite { line: 3, column, .. } if column == "x"),
        "{err}"
    );
    assert!(err.to_string().contains("nan.csv"));

    let word = d.write("word.csv", "t,x,y\n0,1,two\n");
    let err = read_csv(&word).unwrap_err();
    assert!(matches!(&err, MpfuseError::Csv { line: 2, .. }), "{err}");
    assert!(err.to_string().contains("`two` is not a number"), "{err}");

    let ragged = d.write("ragged.csv", "t,x,y\n0,1,2\n1,2\n");
    let err = read_csv(&ragged).unwrap_err();
    assert!(matches!(&err, MpfuseError::Csv { line: 3, .. }), "{err}");

    let headless = d.write("headless.csv", "0,1,2\n1,2,3\n");
    assert!(matches!(
        read_csv(&headless),
        Err(MpfuseError::Columns { .. })
    ));

    let dup = d.write("dup.csv", "t,x,x\n0,1,2\n");
    assert!(
        read_csv(&dup)
            .unwrap_err()
            .to_string()
            .contains("duplicate column name `x`")
    );

    let empty = d.write("empty.csv", "t,x,y\n");
    assert!(matches!(read_csv(&empty), Err(MpfuseError::Empty { .. })));

    let no_t = d.write("no_t.csv", "time,x,y\n0,1,2\n");
    let err = read_csv(&no_t).unwrap().demonstration().unwrap_err();
    assert!(err.to_string().contains("no column `t`"), "{err}");

    let back = d.write("back.csv", "t,x,y\n0,1,2\n0,1,2\n");
    assert!(read_csv(&back).unwrap().check_time_increasing().is_err());

    let missing = d.0.join("missing.csv");
    let err = read_csv(&missing).unwrap_err();
    assert!(matches!(err, MpfuseError::Io { .. }));
    assert!(err.to_string().contains("missing.csv"));
}

fn write_npy(path: &Path, shape: &[u64], data: &[f64]) {
    use npyz::WriterBuilder;
    let mut buf = Vec::new();
    {
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(&mut buf)
            .begin_nd()
            .unwrap();
        w.extend(data.iter().copied()).unwrap();
        w.finish().unwrap();
    }
    std::fs::write(path, buf).unwrap();
}

#[test]
fn npy_round_trip_and_errors() {
    let d = Dir::new("npy");
    let p = d.0.join("a.npy");
    write_npy(&p, &[2, 3], &[0.0, 1.0, 2.0, 1.0, 3.0, 4.0]);
    let t = read_table(&p, None).unwrap();
    assert_eq!(t.columns, ["t", "x", "y"]);
    assert_eq!(t.row(1), [1.0, 3.0, 4.0]);

    write_npy(&p, &[2, 3], &[0.0, 1.0, 2.0, 1.0, f64::INFINITY, 4.0]);
    assert!(matches!(
        read_npy(&p, None),
        Err(MpfuseError::NonFinite { line: 2, .. })
    ));

    write_npy(&p, &[2, 2, 2], &[0.0; 8]);
    assert!(read_npy(&p, None).unwrap_err().to_string().contains("2-D"));

    // Truncated data section: the declared shape needs more bytes than the file has.
    write_npy(&p, &[100, 3], &[1.0; 300]);
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() - 800]).unwrap();
    assert!(matches!(read_npy(&p, None), Err(MpfuseError::Npy { .. })));

    std::fs::write(&p, b"not numpy at all").unwrap();
    assert!(matches!(read_npy(&p, None), Err(MpfuseError::Npy { .. })));
}

#[test]
fn npy_shape_overflow_is_rejected_before_npyz() {
    let d = Dir::new("npy-overflow");
    let header = "{'descr': '<f8', 'fortran_order': False, 'shape': (18446744073709551615, 18446744073709551615), }";
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    let mut text = header.to_string();
    while !(10 + text.len() + 1).is_multiple_of(64) {
        text.push(' ');
    }
    text.push('\n');
    bytes.extend_from_slice(&(text.len() as u16).to_le_bytes());
    bytes.extend_from_slice(text.as_bytes());
    bytes.extend_from_slice(&[0; 8]);
    let p = d.0.join("overflow.npy");
    std::fs::write(&p, &bytes).unwrap();
    let err = read_npy(&p, None).unwrap_err();
    assert!(err.to_string().contains("too large"), "{err}");
}

#[test]
fn orientation_columns_are_checked_and_made_continuous() {
    let d = Dir::new("quat");
    // Row 2 is the same rotation as row 1 with the opposite sign; row 3 is written with 4
    // decimals (norm 1 - 2e-5); the sequence must come out continuous, with the file's values
    // (the framework normalises them once, whichever door they come through).
    let h = 0.5_f64.sqrt();
    let p = d.write(
        "q.csv",
        &format!(
            "t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,0,0,0,-{h},-{h},0,0\n2,0,0,0,0.7071,0.7071,0,0\n"
        ),
    );
    let t = read_csv(&p).unwrap();
    let o = t.orientation(None).unwrap().unwrap();
    assert_eq!(o.quats.len(), 3);
    assert_eq!(o.n_flipped, 1);
    assert!(o.quats[1][0] > 0.0 && o.quats[2][0] > 0.0, "{:?}", o.quats);
    assert_eq!(o.quats[1], [h, h, 0.0, 0.0], "row 2 negated exactly");
    let written: f64 = "0.7071".parse().unwrap();
    assert_eq!(o.quats[2], [written, written, 0.0, 0.0], "row 3 as written");
    // No orientation columns: none.
    let p = d.write("plain.csv", "t,x,y\n0,0,0\n1,1,1\n");
    assert_eq!(read_csv(&p).unwrap().orientation(None).unwrap(), None);
    // A scaled row names the file and its data row.
    let p = d.write(
        "bad.csv",
        "t,x,y,qw,qx,qy,qz\n0,0,0,1,0,0,0\n1,0,0,2,0,0,0\n",
    );
    let e = read_csv(&p)
        .unwrap()
        .orientation(None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.csv") && e.contains("data row 2"), "{e}");
    // Three of the four columns.
    let p = d.write("part.csv", "t,x,y,qw,qx,qy\n0,0,0,1,0,0\n");
    let e = read_csv(&p)
        .unwrap()
        .orientation(None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("incomplete") && e.contains("qz"), "{e}");
    // Named columns (a manifest's `orientation_columns`).
    let p = d.write("named.csv", "t,x,y,w,i,j,k\n0,0,0,0,0,0,1\n");
    let names = ["w", "i", "j", "k"].map(String::from);
    let o = read_csv(&p)
        .unwrap()
        .orientation(Some(&names))
        .unwrap()
        .unwrap();
    assert_eq!(o.quats, vec![[0.0, 0.0, 0.0, 1.0]]);
}

/// The byte-level reader must give exactly what the csv reader gives: the same table, or the
/// same error (variant, line and message), for plain files and for every kind of oddity.
#[test]
fn fast_csv_path_equals_the_csv_crate_reader() {
    let cases: &[&str] = &[
        "t,x,y\n0,1,2\n0.5,1.5,2.5\n",
        "t,x,y\r\n0,1,2\r\n0.5,1.5,2.5\r\n",
        "t,x,y\n0,1,2\n0.5,1.5,2.5",
        "# comment\nt , x ,y\n 0 , 1,2 \n\n# mid comment\n\n1e-3,-2E+5,+7\n",
        "t,x\n1,2\n\n\n3,4\n\n",
        "t,x\n1,2\r\r\n3,4\n",
        "t,x\n1,\r5\n",
        "t,x\n1,2\r3,4\n",
        "#c\r1,2\nt,x\n1,2\n",
        "t,x\n#c\r1,2\n3,4\n",
        "t,x\n\"1\",2\n",
        "\"t\",\"x\"\n1,2\n",
        "t,x\n1,2,\n",
        "t,x,y\n1,2,\n",
        "t,x\n1\n",
        "t,x\n1,2,3\n",
        "t,x\n1,nan\n",
        "t,x\n1,inf\n",
        "t,x\n1,1e400\n",
        "t,x\n1,abc\n",
        "t,x\n1,0x10\n",
        "t,x\n 1 ,\t2\t\n",
        "t,x\n1,\u{b}2\n",
        "t,x\n1,\u{a0}2\n",
        "t,x\n  \n1,2\n",
        "t\n  \n1\n",
        "t,x\n",
        "t,x",
        "",
        "\u{feff}t,x\n1,2\n",
        "1,2\n3,4\n",
        "t,t\n1,2\n",
        "t,,x\n1,2,3\n",
        "t;x\n1;2\n",
        // Number syntax at the edges of the two grammars (fast_float2 against f64::from_str).
        "t,x\n1,.5\n2,5.\n3,+.5\n4,-0\n5,1.e5\n6,1E5\n7,1e+05\n8,-.0e-0\n",
        "t,x\n1,1e\n",
        "t,x\n1,1e+\n",
        "t,x\n1,e5\n",
        "t,x\n1,.\n",
        "t,x\n1,+\n",
        "t,x\n1,-\n",
        "t,x\n1,.e5\n",
        "t,x\n1,++1\n",
        "t,x\n1,1_0\n",
        "t,x\n1,1.5.2\n",
        "t,x\n1,1 2\n",
        "t,x\n1,1,5\n",
        "t,x\n1,infinity\n",
        "t,x\n1,-Infinity\n",
        "t,x\n1,+inf\n",
        "t,x\n1,NaN\n",
        "t,x\n1,1e-400\n",
        "t,x\n1,4.9e-324\n2,2.4703282292062327e-324\n3,2.4703282292062328e-324\n",
        "t,x\n1,2.2250738585072011e-308\n2,1.7976931348623157e308\n3,1.7976931348623158e308\n",
        "t,x\n1,0.30000000000000000000000000000000000000000000000001\n2,000000000000000000012\n",
        "t,x\n1,9007199254740993\n2,9007199254740992.99999999999999999999999\n",
        "t,x\n1,1\r\n2,2\r",
        "t,x\n1,2\n\r\n3,4\n",
        "t,x\n# a \"quoted\" comment\n1,2\n",
        "t,x\n1,2 #3\n",
        "t,x\n1,\u{c}2\u{c}\n",
    ];
    let dir = Dir::new("fast");
    for (i, text) in cases.iter().enumerate() {
        let p = dir.write(&format!("c{i}.csv"), text);
        let bytes = text.as_bytes();
        let slow = read_csv_from(&p, bytes);
        // Every chunk size up to the file's length, so that each line end, `\r\n` pair and
        // comment of the case falls on a chunk boundary once, then the default.
        for chunk in (1..=bytes.len() + 1).chain([CSV_CHUNK]) {
            let fast = read_csv_chunked(&p, chunk);
            match (&fast, &slow) {
                (Ok(a), Ok(b)) => assert_eq!(a, b, "case {i}, chunk {chunk}: {text:?}"),
                (Err(a), Err(b)) => assert_eq!(
                    format!("{a:?}"),
                    format!("{b:?}"),
                    "case {i}, chunk {chunk}: {text:?}"
                ),
                _ => panic!("case {i} {text:?}, chunk {chunk}: fast {fast:?} vs csv {slow:?}"),
            }
            // Whether the fast path takes a file does not depend on the chunk size, and the
            // first five cases (plain, CRLF, no final newline, comments and blanks, empty
            // lines) do take it.
            let took = read_plain_csv(&p, chunk).is_some();
            assert_eq!(
                took,
                read_plain_csv(&p, CSV_CHUNK).is_some(),
                "case {i}, chunk {chunk}"
            );
            assert!(
                took || i >= 5,
                "case {i}, chunk {chunk}: not on the fast path"
            );
        }
        // And the public entry point agrees with both.
        let public = read_csv(&p);
        assert_eq!(
            format!("{public:?}"),
            format!("{slow:?}"),
            "case {i}: {text:?}"
        );
    }
    // Non-UTF-8 bytes in a field.
    let p = dir.0.join("bin.csv");
    let bytes = b"t,x\n1,\xff\n";
    std::fs::write(&p, bytes).unwrap();
    let slow = format!("{:?}", read_csv_from(&p, &bytes[..]));
    assert_eq!(format!("{:?}", read_csv(&p)), slow);
}

proptest::proptest! {
    /// Every finite double, written in any of Rust's float formats, is read by the fast path
    /// as the bit-identical value `f64::from_str` gives (both round correctly).
    #[test]
    fn fast_path_values_equal_std_parse(bits in proptest::num::u64::ANY, style in 0..4u8, digits in 0..25usize) {
        let v = f64::from_bits(bits);
        proptest::prop_assume!(v.is_finite());
        let text = match style {
            0 => format!("{v}"),
            1 => format!("{v:e}"),
            2 => format!("{v:.digits$e}"),
            _ => format!("{v:.digits$}"),
        };
        let want: f64 = text.parse().unwrap();
        let body = format!("{text},{text}\n");
        let got = parse_plain_rows(body.as_bytes(), 2);
        proptest::prop_assert_eq!(
            got.map(|d| d.iter().map(|x| x.to_bits()).collect::<Vec<_>>()),
            Some(vec![want.to_bits(); 2]),
            "{}", text
        );
    }
}

#[test]
fn fast_csv_path_reads_a_large_plain_file_exactly() {
    // Values printed with 17 significant digits round-trip exactly.
    let dir = Dir::new("large");
    let mut text = String::from("a,b,c\n");
    let mut want = Vec::new();
    for i in 0..5000 {
        let v = [
            (i as f64 * 0.37).sin() * 1e3,
            -(i as f64).sqrt() / 7.0,
            1e-300 * i as f64,
        ];
        text.push_str(&format!("{:.17e},{:.17e},{:.17e}\n", v[0], v[1], v[2]));
        want.extend_from_slice(&v);
    }
    let p = dir.write("big.csv", &text);
    let t = read_csv(&p).unwrap();
    assert_eq!(t.data, want);
    let slow = read_csv_from(&p, text.as_bytes()).unwrap();
    assert_eq!(t, slow);
}

#[test]
fn plain_rows_take_the_fast_path() {
    let body = b"0,1,2\n 0.5 ,1.5,\t2.5\r\n\n# note\n-1e-3,4,5";
    assert_eq!(
        parse_plain_rows(body, 3),
        Some(vec![0.0, 1.0, 2.0, 0.5, 1.5, 2.5, -1e-3, 4.0, 5.0])
    );
    // Anything unusual goes to the csv reader.
    for odd in [
        &b"1,\"2\",3\n"[..],
        b"1,2\n",
        b"1,2,3\r4,5,6\n",
        b"1,2,nan\n",
        b"\n# c\n",
    ] {
        assert_eq!(
            parse_plain_rows(odd, 3),
            None,
            "{:?}",
            String::from_utf8_lossy(odd)
        );
    }
}

/// The fast path's buffer stops growing at `MAX_LINE` (a file without line ends then goes to
/// the csv reader instead of into memory whole), and a line longer than the chunk grows it.
#[test]
fn fast_path_buffer_is_bounded() {
    let mut buf = vec![0u8; 4];
    assert_eq!(grow(&mut buf, 4), Some(()));
    assert_eq!(buf.len(), 8);
    let mut big = vec![0u8; MAX_LINE];
    assert_eq!(grow(&mut big, 4), None);
    assert_eq!(big.len(), MAX_LINE);
    // A chunk larger than MAX_LINE is itself the bound.
    let mut chunk = vec![0u8; MAX_LINE];
    assert_eq!(grow(&mut chunk, 2 * MAX_LINE), Some(()));
    // A 40-byte line through 4-byte chunks reads the same as in one chunk.
    let dir = Dir::new("long");
    let p = dir.write(
        "l.csv",
        "t,x\n1.000000000000000001,2.0000000000000000000002\n",
    );
    assert_eq!(read_plain_csv(&p, 4).map(|t| t.data), Some(vec![1.0, 2.0]));
}
