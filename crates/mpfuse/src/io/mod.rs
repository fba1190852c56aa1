//! Files in and out: demonstrations (CSV, NumPy `.npy`), library manifests (TOML, JSON), trained
//! models (a versioned, checksummed binary container, plus JSON export) and retrieved trajectories
//! (CSV, JSON, ABB RAPID). The algorithm crates do no IO; this module is the only place that does.
//!
//! Formats are specified in `docs/formats.md`. Every error names the file it concerns; nothing here
//! panics on bad input or allocates more than the file's real length justifies.

mod container;
mod manifest;
mod table;
mod trajectory;

use std::io::Write;
use std::path::{Path, PathBuf};

pub use container::{
    FORMAT_VERSION, HEADER_LEN, Header, MAGIC, MAX_PAYLOAD_BYTES, ModelFileError, ModelPayload,
    OLDEST_READABLE_VERSION, PayloadKind, decode, encode, export_json, import_json, load_model,
    open, parse_header, read_header, save_model, to_json,
};
pub use manifest::{
    DatasetSpec, DemoSpec, FrameSpec, MANIFEST_VERSION, Manifest, ManifestDataset, ManifestDemo,
    TaskFrameSpec,
};
pub use table::{ORIENTATION_COLUMNS, Orientations, Table, read_csv, read_npy, read_table};
pub(crate) use trajectory::check_column_names;
pub use trajectory::{RapidOptions, Trajectory, quat_from_yaw, rapid_module, read_trajectory};

use crate::error::{MpfuseError, Result};

/// Reads a whole text file, with the path in the error.
pub(crate) fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| MpfuseError::io(path, e))
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder is written, flushed to
/// disk and renamed over `path`, so a crash leaves either the old file or the new one, never half.
///
/// # Errors
/// [`MpfuseError::Io`] (the temporary file is removed on failure).
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    let path = path.as_ref();
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path.file_name().ok_or_else(|| {
        MpfuseError::io(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"),
        )
    })?;
    let mut attempt = 0u32;
    let (tmp, mut file) = loop {
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".{}.{attempt}.tmp", std::process::id()));
        let tmp = dir.join(tmp_name);
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => break (tmp, f),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempt < 100 => {
                attempt += 1
            }
            Err(e) => return Err(MpfuseError::io(path, e)),
        }
    };
    let result = file
        .write_all(bytes)
        .and_then(|()| file.sync_all())
        .and_then(|()| {
            drop(file);
            std::fs::rename(&tmp, path)
        });
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(MpfuseError::io(path, e));
    }
    Ok(())
}
