//! Numeric tables with named columns: demonstrations and GP training data from CSV or `.npy`.

use std::path::{Path, PathBuf};

use crate::error::{MpfuseError, Result};

/// A numeric table read from a file: named columns, rows of finite `f64`.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Table {
    /// The file it was read from (for error messages).
    pub path: PathBuf,
    /// Column names, in file order.
    pub columns: Vec<String>,
    /// Values, row-major: `data[row * columns.len() + col]`.
    pub data: Vec<f64>,
}

impl Table {
    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        self.data.len().checked_div(self.columns.len()).unwrap_or(0)
    }

    /// Number of columns.
    pub fn n_cols(&self) -> usize {
        self.columns.len()
    }

    /// Row `i` as a slice.
    ///
    /// # Panics
    /// If `i >= n_rows()`.
    pub fn row(&self, i: usize) -> &[f64] {
        let d = self.n_cols();
        &self.data[i * d..(i + 1) * d]
    }

    /// Index of the column named `name`.
    pub fn column_index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// The table without its orientation columns ([`ORIENTATION_COLUMNS`]), or `None` if it
    /// has none of them: what the Euclidean tools (`gmm fit`, `gp fit`) read by default, since
    /// quaternion components are not points of a vector space (`q` and `−q` are one rotation).
    ///
    /// # Errors
    /// [`MpfuseError::Columns`] if only some of the four are present, or if nothing but them is.
    pub fn without_orientation(&self) -> Result<Option<Table>> {
        let present = ORIENTATION_COLUMNS
            .iter()
            .filter(|n| self.column_index(n).is_some())
            .count();
        match present {
            0 => Ok(None),
            4 => {
                let keep: Vec<&str> = self
                    .columns
                    .iter()
                    .map(String::as_str)
                    .filter(|c| !ORIENTATION_COLUMNS.contains(c))
                    .collect();
                if keep.is_empty() {
                    return Err(MpfuseError::Columns {
                        path: self.path.clone(),
                        message: "the table has only orientation columns (qw, qx, qy, qz)".into(),
                    });
                }
                self.select(&keep).map(Some)
            }
            _ => Err(MpfuseError::Columns {
                path: self.path.clone(),
                message: format!(
                    "orientation columns {} are incomplete ({present} of 4 present)",
                    ORIENTATION_COLUMNS.join(", ")
                ),
            }),
        }
    }

    /// A new table with only the named columns, in the order given.
    ///
    /// # Errors
    /// [`MpfuseError::Columns`] naming the first missing column.
    pub fn select(&self, names: &[&str]) -> Result<Table> {
        let idx = names
            .iter()
            .map(|n| {
                self.column_index(n).ok_or_else(|| MpfuseError::Columns {
                    path: self.path.clone(),
                    message: format!("no column `{n}` (columns are: {})", self.columns.join(", ")),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let data = (0..self.n_rows())
            .flat_map(|r| idx.iter().map(move |&c| (r, c)))
            .map(|(r, c)| self.data[r * self.n_cols() + c])
            .collect();
        Ok(Table {
            path: self.path.clone(),
            columns: names.iter().map(|s| s.to_string()).collect(),
            data,
        })
    }

    /// The demonstration columns: `t` then `x`, `y` and, if present, `z` (other columns ignored).
    ///
    /// # Errors
    /// [`MpfuseError::Columns`] if `t`, `x` or `y` is missing.
    pub fn demonstration(&self) -> Result<Table> {
        if self.column_index("z").is_some() {
            self.select(&["t", "x", "y", "z"])
        } else {
            self.select(&["t", "x", "y"])
        }
    }

    /// Checks that column 0 (time) strictly increases.
    ///
    /// # Errors
    /// [`MpfuseError::Columns`] at the first row where it does not.
    pub fn check_time_increasing(&self) -> Result<()> {
        for r in 1..self.n_rows() {
            if self.row(r)[0] <= self.row(r - 1)[0] {
                return Err(MpfuseError::Columns {
                    path: self.path.clone(),
                    message: format!(
                        "column `{}` must increase strictly (data row {} has {} after {})",
                        self.columns[0],
                        r + 1,
                        self.row(r)[0],
                        self.row(r - 1)[0]
                    ),
                });
            }
        }
        Ok(())
    }
}

/// Default names of a demonstration's orientation columns: the tool's unit quaternion, scalar
/// first (`w, x, y, z`), as a lead-through recording of the TCP pose writes it.
pub const ORIENTATION_COLUMNS: [&str; 4] = ["qw", "qx", "qy", "qz"];

/// A demonstration's tool orientation, one quaternion `[w, x, y, z]` per row: checked
/// (`|‖q‖ − 1| ≤` [`mp_gmm::manifold::UNIT_NORM_TOL`]) and made sign-continuous along the
/// demonstration (`q` and `−q` are one rotation: a flip is not a spike). The values are the
/// file's, sign flips aside: the framework normalises them when it learns them, once, so that a
/// manifest and the same numbers given as arrays train bit-identical models.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Orientations {
    /// The quaternions, one per row of the table.
    pub quats: Vec<[f64; 4]>,
    /// Rows whose sign was flipped to keep the sequence continuous.
    pub n_flipped: usize,
}

impl Table {
    /// The orientation columns (`names`, default [`ORIENTATION_COLUMNS`]), if the table has
    /// them ([`Orientations`]); `None` if it has none of them.
    ///
    /// # Errors
    /// [`MpfuseError::Columns`] (with the file) if only some of the four are present, or for the
    /// first data row whose quaternion is not unit within [`mp_gmm::manifold::UNIT_NORM_TOL`]
    /// (its norm given).
    pub fn orientation(&self, names: Option<&[String; 4]>) -> Result<Option<Orientations>> {
        let names: Vec<&str> = match names {
            Some(n) => n.iter().map(String::as_str).collect(),
            None => ORIENTATION_COLUMNS.to_vec(),
        };
        let found: Vec<Option<usize>> = names.iter().map(|n| self.column_index(n)).collect();
        if found.iter().all(Option::is_none) {
            return Ok(None);
        }
        let idx: Vec<usize> = match found.iter().copied().collect::<Option<Vec<_>>>() {
            Some(i) => i,
            None => {
                let missing: Vec<&str> = names
                    .iter()
                    .zip(&found)
                    .filter(|(_, f)| f.is_none())
                    .map(|(n, _)| *n)
                    .collect();
                return Err(MpfuseError::Columns {
                    path: self.path.clone(),
                    message: format!(
                        "orientation columns {} are incomplete: no column {}",
                        names.join(", "),
                        missing.join(", ")
                    ),
                });
            }
        };
        let rows: Vec<[f64; 4]> = (0..self.n_rows())
            .map(|r| {
                let row = self.row(r);
                [row[idx[0]], row[idx[1]], row[idx[2]], row[idx[3]]]
            })
            .collect();
        let tol = mp_gmm::manifold::UNIT_NORM_TOL;
        let quats = mp_gmm::manifold::normalize_quats(&rows, tol).map_err(|e| {
            let row = match &e {
                mp_gmm::GmmError::NotUnitQuaternion { index, .. } => *index,
                _ => 0,
            };
            MpfuseError::Columns {
                path: self.path.clone(),
                message: format!(
                    "data row {}: the orientation ({}) is not a unit quaternion: {e}",
                    row + 1,
                    names.join(", ")
                ),
            }
        })?;
        // The sign flips that make the normalised sequence continuous, applied to the rows
        // (a negation is exact, so normalising afterwards gives the same quaternions).
        let mut continuous = quats.clone();
        let n_flipped = mp_gmm::manifold::make_continuous(&mut continuous);
        let quats = rows
            .iter()
            .zip(quats.iter().zip(&continuous))
            .map(|(r, (q, c))| if q == c { *r } else { r.map(|v| -v) })
            .collect();
        Ok(Some(Orientations { quats, n_flipped }))
    }
}

/// Reads a CSV or `.npy` file by extension (`.npy` → [`read_npy`], anything else → [`read_csv`]).
///
/// # Errors
/// As [`read_csv`] / [`read_npy`].
pub fn read_table(path: impl AsRef<Path>, npy_columns: Option<&[String]>) -> Result<Table> {
    let path = path.as_ref();
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"))
    {
        read_npy(path, npy_columns)
    } else {
        read_csv(path)
    }
}

/// Reads a CSV file with a header row of column names (e.g. `t,x,y` or `t,x,y,z,force`).
/// Fields are trimmed; every field must parse as a finite number.
///
/// # Errors
/// [`MpfuseError::Io`], [`MpfuseError::Columns`] (no header, empty or duplicate names),
/// [`MpfuseError::Csv`] (unequal row lengths, non-numeric field), [`MpfuseError::NonFinite`],
/// [`MpfuseError::Empty`].
///
/// Speed: the file is read in chunks of 256 KiB into one reused buffer (no
/// file-sized allocation, whose first touch cost more than the parse), the header parsed by
/// the `csv` crate, and the data rows, line by line as whole lines arrive, by a one-pass
/// byte-level reader (lines on `\n`, fields on `,`, ASCII whitespace skipped, numbers by
/// `fast_float2`, correctly rounded like `f64::from_str`), several times faster than a `csv`
/// record loop. Any row it does not accept as plain (a quote, a lone `\r`, a wrong field
/// count, a field that is not a finite number, …) or a read error makes the whole file go
/// through the `csv` crate instead, from its start, so the errors, their lines and the
/// accepted syntax are exactly those of the `csv` reader.
pub fn read_csv(path: impl AsRef<Path>) -> Result<Table> {
    read_csv_chunked(path.as_ref(), CSV_CHUNK)
}

/// Bytes per read of [`read_csv`]'s fast path (a buffer that stays in the core's L2 cache).
const CSV_CHUNK: usize = 256 * 1024;

/// [`read_csv`] with reads of `chunk` bytes (tests use tiny chunks, so that every line
/// boundary case crosses a chunk boundary somewhere).
fn read_csv_chunked(path: &Path, chunk: usize) -> Result<Table> {
    if let Some(table) = read_plain_csv(path, chunk.max(1)) {
        return Ok(table);
    }
    let file = std::fs::File::open(path).map_err(|e| MpfuseError::io(path, e))?;
    read_csv_from(path, file)
}

/// Fills `buf[*filled..]` from `file`; `Ok(true)` at the end of the file.
fn fill_from(
    file: &mut impl std::io::Read,
    buf: &mut [u8],
    filled: &mut usize,
) -> std::io::Result<bool> {
    while *filled < buf.len() {
        match file.read(&mut buf[*filled..]) {
            Ok(0) => return Ok(true),
            Ok(n) => *filled += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(false)
}

/// The fast path of [`read_csv`]: the table if the header is valid and every data row is
/// plain ([`parse_plain_into`]); `None` for anything else (an error included: the `csv`
/// reader then reads the file again and reports it).
fn read_plain_csv(path: &Path, chunk: usize) -> Option<Table> {
    let mut file = std::fs::File::open(path).ok()?;
    let file_len = file.metadata().ok().map_or(0, |m| m.len());
    let mut buf = vec![0u8; chunk];
    let mut filled = 0;
    let mut at_end = fill_from(&mut file, &mut buf, &mut filled).ok()?;
    // The header, by the csv reader over what has been read; it counts only if a byte follows
    // it there (its record then ended at a terminator, not at the end of the chunk), else
    // more is read (a header cut by the chunk's end may look empty, unnamed or not UTF-8).
    let (columns, start) = loop {
        let mut reader = csv_reader(&buf[..filled]);
        let read = reader.headers().is_ok();
        let start = usize::try_from(reader.position().byte()).ok()?;
        if at_end || (read && start < filled) {
            let columns = header_columns(path, &mut reader).ok()?;
            break (columns, start.min(filled));
        }
        grow(&mut buf, chunk)?;
        at_end = fill_from(&mut file, &mut buf, &mut filled).ok()?;
    };
    let n_cols = columns.len();
    // At least 8 bytes per value; capped, so that a huge (say sparse) file reserves no more
    // than a large plain one would need, and the reservation may fail without aborting.
    let estimate = usize::try_from(file_len).unwrap_or(usize::MAX) / (8 * n_cols) * n_cols;
    let mut data = Vec::new();
    data.try_reserve(estimate.min(MAX_RESERVE) + n_cols).ok()?;
    let mut consumed = start;
    loop {
        let lines_end = if at_end {
            filled
        } else {
            consumed
                + buf[consumed..filled]
                    .iter()
                    .rposition(|&c| c == b'\n')
                    .map_or(0, |i| i + 1)
        };
        parse_plain_into(&buf[consumed..lines_end], n_cols, &mut data)?;
        if at_end {
            break;
        }
        // The unfinished last line moves to the front; a line longer than the buffer grows it.
        buf.copy_within(lines_end..filled, 0);
        filled -= lines_end;
        consumed = 0;
        if filled == buf.len() {
            grow(&mut buf, chunk)?;
        }
        at_end = fill_from(&mut file, &mut buf, &mut filled).ok()?;
    }
    if data.is_empty() {
        return None;
    }
    Some(Table {
        path: path.to_path_buf(),
        columns,
        data,
    })
}

/// The longest line (the header included) [`read_csv`]'s fast path holds: past it the file
/// goes to the `csv` reader, so that a file without line ends is not read whole into memory.
const MAX_LINE: usize = 16 << 20;

/// Values [`read_csv`]'s fast path reserves at most up front (1 GiB); more grow as read.
const MAX_RESERVE: usize = 1 << 27;

/// Doubles the fast path's buffer; `None` past [`MAX_LINE`] (or `chunk`, if larger).
fn grow(buf: &mut Vec<u8>, chunk: usize) -> Option<()> {
    if buf.len() >= MAX_LINE.max(chunk) {
        return None;
    }
    buf.resize(buf.len() * 2, 0);
    Some(())
}

/// The `csv` reader with [`read_csv`]'s settings.
fn csv_reader<R: std::io::Read>(source: R) -> csv::Reader<R> {
    csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(source)
}

/// The `csv` crate's error as ours.
fn csv_error(path: &Path, e: csv::Error) -> MpfuseError {
    match e.kind() {
        csv::ErrorKind::Io(_) => MpfuseError::Csv {
            path: path.to_path_buf(),
            line: e.position().map_or(0, |p| p.line()),
            message: e.to_string(),
        },
        csv::ErrorKind::UnequalLengths {
            pos,
            expected_len,
            len,
        } => MpfuseError::Csv {
            path: path.to_path_buf(),
            line: pos.as_ref().map_or(0, |p| p.line()),
            message: format!("{len} fields, but the header has {expected_len}"),
        },
        _ => MpfuseError::Csv {
            path: path.to_path_buf(),
            line: e.position().map_or(0, |p| p.line()),
            message: e.to_string(),
        },
    }
}

/// Reads and checks the header: column names, not numbers, none empty, none twice.
fn header_columns<R: std::io::Read>(
    path: &Path,
    reader: &mut csv::Reader<R>,
) -> Result<Vec<String>> {
    let header = reader.headers().map_err(|e| csv_error(path, e))?.clone();
    let columns: Vec<String> = header.iter().map(str::to_string).collect();
    if columns.is_empty() || (columns.len() == 1 && columns[0].is_empty()) {
        return Err(MpfuseError::Empty {
            path: path.to_path_buf(),
        });
    }
    if columns.iter().all(|c| c.parse::<f64>().is_ok()) {
        return Err(MpfuseError::Columns {
            path: path.to_path_buf(),
            message:
                "the first line must be a header of column names (e.g. `t,x,y`), found numbers"
                    .into(),
        });
    }
    for (i, c) in columns.iter().enumerate() {
        if c.is_empty() {
            return Err(MpfuseError::Columns {
                path: path.to_path_buf(),
                message: format!("header column {} has no name", i + 1),
            });
        }
        if columns[..i].contains(c) {
            return Err(MpfuseError::Columns {
                path: path.to_path_buf(),
                message: format!("duplicate column name `{c}`"),
            });
        }
    }
    Ok(columns)
}

/// The `csv`-crate reader over `source`: the slow path of [`read_csv`], and the reference its
/// fast path is tested against.
fn read_csv_from(path: &Path, source: impl std::io::Read) -> Result<Table> {
    let mut reader = csv_reader(source);
    let csv_err = |e| csv_error(path, e);
    let columns = header_columns(path, &mut reader)?;
    let mut data = Vec::new();
    for record in reader.records() {
        let record = record.map_err(csv_err)?;
        let line = record.position().map_or(0, |p| p.line());
        for (field, name) in record.iter().zip(&columns) {
            let value: f64 = field.parse().map_err(|_| MpfuseError::Csv {
                path: path.to_path_buf(),
                line,
                message: format!("column `{name}`: `{field}` is not a number"),
            })?;
            if !value.is_finite() {
                return Err(MpfuseError::NonFinite {
                    path: path.to_path_buf(),
                    line,
                    column: name.clone(),
                    value,
                });
            }
            data.push(value);
        }
    }
    if data.is_empty() {
        return Err(MpfuseError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(Table {
        path: path.to_path_buf(),
        columns,
        data,
    })
}

/// The rows of a whole body, `None` also without rows (the tests' entry).
#[cfg(test)]
fn parse_plain_rows(body: &[u8], n_cols: usize) -> Option<Vec<f64>> {
    let mut data = Vec::new();
    parse_plain_into(body, n_cols, &mut data)?;
    if data.is_empty() { None } else { Some(data) }
}

/// Appends the data rows of a CSV body (after the header) to `data` when every line is plain: empty lines and
/// lines starting with `#` skipped (as the `csv` reader does), otherwise exactly `n_cols`
/// comma-separated fields of finite numbers with optional ASCII whitespace, ended by `\n` or
/// `\r\n` (no other `\r`), no quotes. `None` as soon as anything else appears (the caller then lets
/// the `csv` reader parse, or reject, the file). `body` is whole lines (the last one may lack
/// its `\n` only at the end of the file), so a file gives the same rows however it is cut
/// into chunks at line ends.
///
/// One pass over the bytes: each field is read where it starts by `fast_float2` (Lemire's
/// algorithm with 8-digit SWAR parsing; correctly rounded, so every value is the one
/// `f64::from_str` gives, bit for bit), then its end must be a delimiter. Its grammar is
/// std's on everything a CSV field can hold here (signs, `.5`, `5.`, exponents; `inf` and `nan`
/// are read but not finite, so the csv reader reports them): the test
/// `fast_csv_path_equals_the_csv_crate_reader` pins the odd cases, a proptest the values.
fn parse_plain_into(body: &[u8], n_cols: usize, data: &mut Vec<f64>) -> Option<()> {
    if n_cols == 0 {
        return None;
    }
    // The csv reader decodes UTF-8; a body it would reject must not be accepted here.
    std::str::from_utf8(body).ok()?;
    let b = body;
    let len = b.len();
    // ASCII whitespace that can occur inside a line (`trim_ascii` minus the line ends).
    let blank = |c: u8| matches!(c, b' ' | b'\t' | b'\x0C');
    let mut pos = 0;
    while pos < len {
        match b[pos] {
            b'\n' => {
                pos += 1;
                continue;
            }
            b'\r' if pos + 1 == len => break,
            b'\r' if b[pos + 1] == b'\n' => {
                pos += 2;
                continue;
            }
            b'#' => {
                // A comment: to its line end; a lone `\r` or a quote is the csv reader's.
                loop {
                    if pos == len {
                        break;
                    }
                    match b[pos] {
                        b'\n' => break,
                        b'\r' if pos + 1 == len || b[pos + 1] == b'\n' => break,
                        b'\r' | b'"' => return None,
                        _ => pos += 1,
                    }
                }
                continue;
            }
            _ => {}
        }
        for c in 0..n_cols {
            while pos < len && blank(b[pos]) {
                pos += 1;
            }
            let (value, used) = fast_float2::parse_partial::<f64, _>(&b[pos..]).ok()?;
            if !value.is_finite() {
                return None;
            }
            pos += used;
            while pos < len && blank(b[pos]) {
                pos += 1;
            }
            data.push(value);
            if c + 1 < n_cols {
                if pos < len && b[pos] == b',' {
                    pos += 1;
                } else {
                    return None;
                }
            } else if pos < len {
                match b[pos] {
                    b'\n' => pos += 1,
                    b'\r' if pos + 1 == len => pos += 1,
                    b'\r' if b[pos + 1] == b'\n' => pos += 2,
                    _ => return None,
                }
            }
        }
    }
    Some(())
}

/// Default column names for an `.npy` array of `d` columns: `t,x,y[,z]` for 2 ≤ d ≤ 4, then
/// `c4, c5, …`.
fn default_npy_columns(d: usize) -> Vec<String> {
    ["t", "x", "y", "z"]
        .iter()
        .map(|s| s.to_string())
        .chain((4..).map(|i| format!("c{i}")))
        .take(d)
        .collect()
}

/// Reads the `.npy` header ourselves and rejects a declared shape whose element count exceeds
/// the file's length (or overflows), before npyz computes the product (which would overflow).
/// Leaves `file` at its start.
fn precheck_npy_shape(file: &mut std::fs::File, file_len: u64) -> std::result::Result<(), String> {
    use std::io::{Read, Seek};
    let mut head = Vec::new();
    (&mut *file)
        .take(12)
        .read_to_end(&mut head)
        .map_err(|e| e.to_string())?;
    if head.len() < 10 || &head[..6] != b"\x93NUMPY" {
        return Err("not a NumPy .npy file (bad magic)".into());
    }
    let (header_len, text_start) = match head[6] {
        1 => (u64::from(u16::from_le_bytes([head[8], head[9]])), 10u64),
        2 | 3 if head.len() >= 12 => (
            u64::from(u32::from_le_bytes([head[8], head[9], head[10], head[11]])),
            12u64,
        ),
        v => return Err(format!("unsupported .npy version {v}")),
    };
    if header_len > 1 << 16 || text_start + header_len > file_len {
        return Err(format!("header length {header_len} does not fit the file"));
    }
    file.seek(std::io::SeekFrom::Start(text_start))
        .map_err(|e| e.to_string())?;
    let mut text = Vec::new();
    (&mut *file)
        .take(header_len)
        .read_to_end(&mut text)
        .map_err(|e| e.to_string())?;
    file.seek(std::io::SeekFrom::Start(0))
        .map_err(|e| e.to_string())?;
    let text = String::from_utf8_lossy(&text);
    // npyz's header parser backtracks exponentially on nested brackets (a 219-byte file hung
    // it): a plain float header nests two deep, `{ … ( … ) }`, so reject anything deeper. Every
    // bracket counts, also inside quotes (escaped quotes could otherwise hide brackets; a plain
    // float dtype string has none).
    let mut depth = 0usize;
    for c in text.chars() {
        match c {
            '{' | '[' | '(' => {
                depth += 1;
                if depth > 2 {
                    return Err(
                        "header nests too deeply (only plain float64/float32 arrays are supported)"
                            .into(),
                    );
                }
            }
            '}' | ']' | ')' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    let Some(shape_at) = text.find("'shape'").or_else(|| text.find("\"shape\"")) else {
        return Ok(()); // npyz reports the missing key
    };
    let rest = &text[shape_at..];
    let (Some(open), Some(close)) = (rest.find('('), rest.find(')')) else {
        return Ok(());
    };
    if close < open {
        return Ok(());
    }
    let mut count: u64 = 1;
    for dim in rest[open + 1..close]
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
    {
        let n: u64 = dim
            .trim_end_matches('L')
            .parse()
            .map_err(|_| format!("bad shape entry `{dim}`"))?;
        count = count
            .checked_mul(n)
            .filter(|&c| c <= file_len)
            .ok_or_else(|| {
                format!(
                    "declared shape ({}) is too large for a file of {file_len} bytes",
                    &rest[open + 1..close]
                )
            })?;
    }
    Ok(())
}

/// Reads a 2-D NumPy `.npy` array (`float64` or `float32`, C or Fortran order), one row per
/// sample. Columns are named `columns` if given (e.g. from the manifest), else `t, x, y[, z]`.
///
/// # Errors
/// [`MpfuseError::Io`], [`MpfuseError::Npy`] (bad header, dtype, shape, or a data size that does
/// not match the file), [`MpfuseError::NonFinite`], [`MpfuseError::Empty`].
pub fn read_npy(path: impl AsRef<Path>, columns: Option<&[String]>) -> Result<Table> {
    let path = path.as_ref();
    let npy_err = |message: String| MpfuseError::Npy {
        path: path.to_path_buf(),
        message,
    };
    let mut file = std::fs::File::open(path).map_err(|e| MpfuseError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| MpfuseError::io(path, e))?.len();
    precheck_npy_shape(&mut file, file_len).map_err(npy_err)?;
    let npy =
        npyz::NpyFile::new(std::io::BufReader::new(file)).map_err(|e| npy_err(e.to_string()))?;
    let shape = npy.shape().to_vec();
    let (n, d) = match shape[..] {
        [n, d] => (n, d),
        [n] => (n, 1),
        _ => {
            return Err(npy_err(format!(
                "expected a 2-D array, found shape {shape:?}"
            )));
        }
    };
    let elem = match npy.dtype() {
        npyz::DType::Plain(ts) if ts.to_string() == "<f8" => 8u64,
        npyz::DType::Plain(ts) if ts.to_string() == "<f4" => 4u64,
        other => {
            return Err(npy_err(format!(
                "expected little-endian float64 or float32, found dtype {}",
                other.descr()
            )));
        }
    };
    let total = n.checked_mul(d).and_then(|c| c.checked_mul(elem));
    if total.is_none_or(|t| t > file_len) {
        return Err(npy_err(format!(
            "shape {shape:?} needs more data than the file's {file_len} bytes"
        )));
    }
    if n == 0 || d == 0 {
        return Err(MpfuseError::Empty {
            path: path.to_path_buf(),
        });
    }
    let (n, d) = (n as usize, d as usize);
    let order = npy.order();
    let flat: Vec<f64> = if elem == 8 {
        npy.into_vec::<f64>().map_err(|e| npy_err(e.to_string()))?
    } else {
        npy.into_vec::<f32>()
            .map_err(|e| npy_err(e.to_string()))?
            .into_iter()
            .map(f64::from)
            .collect()
    };
    if flat.len() != n * d {
        return Err(npy_err(format!(
            "expected {} values, read {}",
            n * d,
            flat.len()
        )));
    }
    let data: Vec<f64> = match order {
        npyz::Order::C => flat,
        npyz::Order::Fortran => (0..n * d).map(|i| flat[(i % d) * n + i / d]).collect(),
    };
    let columns = match columns {
        Some(c) if c.len() == d => c.to_vec(),
        Some(c) => {
            return Err(npy_err(format!(
                "{d} columns, but {} column names were given",
                c.len()
            )));
        }
        None => default_npy_columns(d),
    };
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(MpfuseError::NonFinite {
            path: path.to_path_buf(),
            line: (i / d + 1) as u64,
            column: columns[i % d].clone(),
            value: data[i],
        });
    }
    Ok(Table {
        path: path.to_path_buf(),
        columns,
        data,
    })
}

#[cfg(test)]
mod tests;
