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
