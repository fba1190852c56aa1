//! The versioned binary container for trained models, and its JSON export.
//!
//! Layout (all integers little-endian), 24-byte header then the payload:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic `b"MPFUSE\x00M"` |
//! | 8 | 2 | format version (currently 2; version 1 files are refused with a typed error) |
//! | 10 | 2 | payload kind ([`PayloadKind`]) |
//! | 12 | 8 | payload length in bytes |
//! | 20 | 4 | CRC32 (IEEE, `crc32fast`) of the payload |
//! | 24 | n | payload: bincode 2 (serde path, `config::standard()`) |
//!
//! Decoding checks, in order: length ≥ header, magic, version, kind, declared length against the
//! real length and against [`MAX_PAYLOAD_BYTES`] (before anything is allocated), checksum, then
//! decodes with bincode's own size limit and requires every payload byte to be consumed. bincode is
//! used only in this module so that the codec can be swapped under a new format version.

use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::{MpfuseError, Result};

/// The 8 magic bytes every mpfuse model file starts with.
pub const MAGIC: [u8; 8] = *b"MPFUSE\x00M";
/// The container format version this build writes and the only one it reads. Version 2
/// (issue 12): libraries store frames, per-entry experts and task scaling, and GP
/// hyperparameters a linear basis. Version 3 (issue 12, GMR refit): library parameters say how
/// each demonstration's mixture was refitted to its path (`GmrRefit`); GMM, GP and TP-GMM
/// payloads are unchanged, so their version-2 files still read. Version 4 (issue 12, shared
/// time windows): library parameters say whose time windows the components use
/// (`TimePartition`) and libraries store the shared windows. Version 5 (issue 20): library
/// parameters hold the library trend (`Trend`) and the time axis (`TimeAxis`), and libraries
/// store the fitted trend and duration model. Version 6 (issue 20, second round): library
/// parameters hold the path residual and the task blend, and libraries store their basis and
/// weights. Version 7 (issue 20, third round): the GP settings hold the pooled prior's
/// width (`GpSettings::pooled_prior_sd`) and the duration model its demonstrated range. Version
/// 8 (issue 21): libraries store the orientation codec (`OrientationCodec`). Version 9
/// (issue 20, fifth round): the task blend has a shape over the movement (`TaskBlend::shape`).
/// Files older than their kind's
/// [`PayloadKind::oldest_readable_version`] are refused with [`ModelFileError::OlderVersion`]
/// (retrain from the manifest).
pub const FORMAT_VERSION: u16 = 9;

/// The oldest container format version this build reads for any payload kind (libraries need
/// a newer one: [`PayloadKind::oldest_readable_version`]).
pub const OLDEST_READABLE_VERSION: u16 = 2;
/// Size of the fixed header in bytes.
pub const HEADER_LEN: usize = 24;
/// Largest payload accepted (256 MiB); also bincode's decode limit.
pub const MAX_PAYLOAD_BYTES: usize = 256 << 20;

/// What a model file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum PayloadKind {
    /// A Gaussian mixture model (`mpfuse::gmm`).
    Gmm,
    /// A Gaussian-process regression model (`mpfuse::gp`).
    Gp,
    /// A trained library of GP experts (`mpfuse::framework`).
    Library,
    /// A task-parametrised GMM (`mpfuse::tpgmm`).
    TpGmm,
}

impl PayloadKind {
    /// Every kind, in code order.
    pub const ALL: [PayloadKind; 4] = [
        PayloadKind::Gmm,
        PayloadKind::Gp,
        PayloadKind::Library,
        PayloadKind::TpGmm,
    ];

    /// The 16-bit code stored in the header.
    pub fn code(self) -> u16 {
        match self {
            PayloadKind::Gmm => 1,
            PayloadKind::Gp => 2,
            PayloadKind::Library => 3,
            PayloadKind::TpGmm => 4,
        }
    }

    /// The kind for a header code, if known.
    pub fn from_code(code: u16) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.code() == code)
    }

    /// The oldest container version whose payload of this kind this build reads: 4 for
    /// libraries (their parameters gained the GMR refit in 3, the time windows in 4), 2 for the
    /// others.
    pub fn oldest_readable_version(self) -> u16 {
        match self {
            PayloadKind::Library => 9,
            PayloadKind::Gmm | PayloadKind::Gp | PayloadKind::TpGmm => OLDEST_READABLE_VERSION,
        }
    }

    /// A short lower-case name (`gmm`, `gp`, `library`, `tp-gmm`), as used in JSON exports.
    pub fn name(self) -> &'static str {
        match self {
            PayloadKind::Gmm => "gmm",
            PayloadKind::Gp => "gp",
            PayloadKind::Library => "library",
            PayloadKind::TpGmm => "tp-gmm",
        }
    }
}

impl std::fmt::Display for PayloadKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A type that can be stored in a model file.
pub trait ModelPayload: Serialize + DeserializeOwned {
    /// The kind recorded in the header.
    const KIND: PayloadKind;
}

/// Why a model file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelFileError {
    /// The file is shorter than its header or than the payload length it declares.
    #[error("truncated model file: {actual} bytes, expected at least {needed}")]
    Truncated {
        /// Bytes needed.
        needed: u64,
        /// Bytes present.
        actual: u64,
    },
    /// The file does not start with the mpfuse magic bytes.
    #[error("not an mpfuse model file (magic bytes {found:02x?}, expected {MAGIC:02x?})")]
    BadMagic {
        /// The first bytes found (up to 8).
        found: Vec<u8>,
    },
    /// The file was written by a newer mpfuse.
    #[error(
        "model file format version {found} is newer than this build supports (up to {supported}); upgrade mpfuse"
    )]
    NewerVersion {
        /// Version in the file.
        found: u16,
        /// Newest version this build reads.
        supported: u16,
    },
    /// The file was written by an older mpfuse whose payloads this build cannot decode.
    #[error(
        "model file format version {found} was written by an older mpfuse (this build reads version {oldest} to {supported}); retrain the model from its manifest with `mpfuse train`"
    )]
    OlderVersion {
        /// Version in the file.
        found: u16,
        /// Oldest version this build reads.
        oldest: u16,
        /// Newest version this build reads.
        supported: u16,
    },
    /// Format version 0 is not a valid version.
    #[error("invalid model file format version {found}")]
    BadVersion {
        /// Version in the file.
        found: u16,
    },
    /// The payload kind code is unknown.
    #[error("unknown payload kind code {code}")]
    UnknownKind {
        /// The code found.
        code: u16,
    },
    /// The file holds another kind of model than the one asked for.
    #[error("model file holds a {found}, expected a {expected}")]
    WrongKind {
        /// Kind asked for.
        expected: PayloadKind,
        /// Kind in the file.
        found: PayloadKind,
    },
    /// The declared payload length exceeds the limit.
    #[error("declared payload length {declared} exceeds the limit of {limit} bytes")]
    TooLarge {
        /// Declared length.
        declared: u64,
        /// The limit ([`MAX_PAYLOAD_BYTES`]).
        limit: u64,
    },
    /// The file has bytes after the declared payload.
    #[error("model file has {extra} trailing bytes after the declared payload")]
    TrailingData {
        /// Number of extra bytes.
        extra: u64,
    },
    /// The payload's CRC32 does not match the header: the file is corrupted.
    #[error("corrupted model file: checksum {computed:08x} does not match stored {stored:08x}")]
    Checksum {
        /// CRC32 stored in the header.
        stored: u32,
        /// CRC32 of the payload read.
        computed: u32,
    },
    /// The payload passed the checksum but could not be decoded (written by an incompatible build).
    #[error("cannot decode {kind} payload: {message}")]
    Decode {
        /// Kind in the header.
        kind: PayloadKind,
        /// The codec's message.
        message: String,
    },
    /// The codec did not consume the whole payload.
    #[error("payload decoded from {consumed} of {len} bytes; the rest is unexplained")]
    PayloadNotConsumed {
        /// Bytes consumed.
        consumed: u64,
        /// Payload length.
        len: u64,
    },
    /// The model could not be encoded.
    #[error("cannot encode {kind}: {message}")]
    Encode {
        /// Kind being encoded.
        kind: PayloadKind,
        /// The codec's message.
        message: String,
    },
    /// A JSON export is malformed or of another kind.
    #[error("bad JSON model export: {message}")]
    Json {
        /// What is wrong.
        message: String,
    },
}

/// What the header of a model file says (see [`read_header`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[non_exhaustive]
pub struct Header {
    /// Format version.
    pub version: u16,
    /// Payload kind.
    pub kind: PayloadKind,
    /// Payload length in bytes.
    pub payload_len: u64,
    /// Stored CRC32 of the payload.
    pub crc32: u32,
}

fn codec() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_PAYLOAD_BYTES>()
}

/// Encodes `model` into a complete model file image (header + payload).
///
/// # Errors
/// [`ModelFileError::Encode`] if the codec rejects the value or the payload exceeds the limit.
pub fn encode<T: ModelPayload>(model: &T) -> Result<Vec<u8>, ModelFileError> {
    let payload =
        bincode::serde::encode_to_vec(model, codec()).map_err(|e| ModelFileError::Encode {
            kind: T::KIND,
            message: e.to_string(),
        })?;
    if payload.len() > MAX_PAYLOAD_BYTES {
        return Err(ModelFileError::Encode {
            kind: T::KIND,
            message: format!("payload of {} bytes exceeds the limit", payload.len()),
        });
    }
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&T::KIND.code().to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// Parses and validates the header of a model file image of `file_len` bytes, given at least its
/// first [`HEADER_LEN`] bytes (fewer bytes give [`ModelFileError::Truncated`]).
///
/// Checks magic, version, kind and the declared length against `file_len` and the limit.
///
/// # Errors
/// The matching [`ModelFileError`] variant.
pub fn parse_header(head: &[u8], file_len: u64) -> Result<Header, ModelFileError> {
    if head.len() < MAGIC.len() || head[..MAGIC.len()] != MAGIC {
        if head.len() < MAGIC.len() && MAGIC.starts_with(head) {
            return Err(ModelFileError::Truncated {
                needed: HEADER_LEN as u64,
                actual: file_len,
            });
        }
        return Err(ModelFileError::BadMagic {
            found: head[..head.len().min(8)].to_vec(),
        });
    }
    if head.len() < HEADER_LEN {
        return Err(ModelFileError::Truncated {
            needed: HEADER_LEN as u64,
            actual: file_len,
        });
    }
    let u16_at = |i: usize| u16::from_le_bytes([head[i], head[i + 1]]);
    let version = u16_at(8);
    if version == 0 {
        return Err(ModelFileError::BadVersion { found: version });
    }
    if version > FORMAT_VERSION {
        return Err(ModelFileError::NewerVersion {
            found: version,
            supported: FORMAT_VERSION,
        });
    }
    if version < OLDEST_READABLE_VERSION {
        return Err(ModelFileError::OlderVersion {
            found: version,
            oldest: OLDEST_READABLE_VERSION,
            supported: FORMAT_VERSION,
        });
    }
    let code = u16_at(10);
    let kind = PayloadKind::from_code(code).ok_or(ModelFileError::UnknownKind { code })?;
    if version < kind.oldest_readable_version() {
        return Err(ModelFileError::OlderVersion {
            found: version,
            oldest: kind.oldest_readable_version(),
            supported: FORMAT_VERSION,
        });
    }
    let mut len8 = [0u8; 8];
    len8.copy_from_slice(&head[12..20]);
    let payload_len = u64::from_le_bytes(len8);
    let mut crc4 = [0u8; 4];
    crc4.copy_from_slice(&head[20..24]);
    let crc32 = u32::from_le_bytes(crc4);
    if payload_len > MAX_PAYLOAD_BYTES as u64 {
        return Err(ModelFileError::TooLarge {
            declared: payload_len,
            limit: MAX_PAYLOAD_BYTES as u64,
        });
    }
    let needed = HEADER_LEN as u64 + payload_len;
    if file_len < needed {
        return Err(ModelFileError::Truncated {
            needed,
            actual: file_len,
        });
    }
    if file_len > needed {
        return Err(ModelFileError::TrailingData {
            extra: file_len - needed,
        });
    }
    Ok(Header {
        version,
        kind,
        payload_len,
        crc32,
    })
}

/// Validates a complete model file image and returns its header and payload bytes
/// (checksum verified), without decoding the payload.
///
/// # Errors
/// The matching [`ModelFileError`] variant.
pub fn open(bytes: &[u8]) -> Result<(Header, &[u8]), ModelFileError> {
    let header = parse_header(bytes, bytes.len() as u64)?;
    let payload = &bytes[HEADER_LEN..];
    let computed = crc32fast::hash(payload);
    if computed != header.crc32 {
        return Err(ModelFileError::Checksum {
            stored: header.crc32,
            computed,
        });
    }
    Ok((header, payload))
}

/// Decodes a complete model file image holding a `T`.
///
/// # Errors
/// The matching [`ModelFileError`] variant; never panics and never allocates beyond
/// [`MAX_PAYLOAD_BYTES`], whatever the bytes.
pub fn decode<T: ModelPayload>(bytes: &[u8]) -> Result<T, ModelFileError> {
    let (header, payload) = open(bytes)?;
    if header.kind != T::KIND {
        return Err(ModelFileError::WrongKind {
            expected: T::KIND,
            found: header.kind,
        });
    }
    // A third-party `Deserialize` may panic on hostile input that passed the checksum (e.g.
    // nalgebra multiplies a matrix's declared dimensions unchecked: an overflow panic in builds
    // with overflow checks); such a panic becomes a typed error here.
    let decoded =
        std::panic::catch_unwind(|| bincode::serde::decode_from_slice::<T, _>(payload, codec()))
            .map_err(|panic| ModelFileError::Decode {
                kind: header.kind,
                message: format!(
                    "the decoder rejected the payload ({})",
                    panic
                        .downcast_ref::<&str>()
                        .map(|s| s.to_string())
                        .or_else(|| panic.downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "panic".into())
                ),
            })?;
    let (value, consumed) = decoded.map_err(|e| ModelFileError::Decode {
        kind: header.kind,
        message: e.to_string(),
    })?;
    if consumed != payload.len() {
        return Err(ModelFileError::PayloadNotConsumed {
            consumed: consumed as u64,
            len: payload.len() as u64,
        });
    }
    Ok(value)
}

/// Reads a whole model file, checking its length against the header before reading the payload.
fn read_checked(path: &Path) -> Result<Vec<u8>> {
    use std::io::Read;
    let model_err = |source| MpfuseError::ModelFile {
        path: path.to_path_buf(),
        source,
    };
    let mut file = std::fs::File::open(path).map_err(|e| MpfuseError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| MpfuseError::io(path, e))?.len();
    let mut head = Vec::with_capacity(HEADER_LEN);
    (&mut file)
        .take(HEADER_LEN as u64)
        .read_to_end(&mut head)
        .map_err(|e| MpfuseError::io(path, e))?;
    parse_header(&head, file_len).map_err(model_err)?;
    // The header has vouched that file_len ≤ HEADER_LEN + MAX_PAYLOAD_BYTES.
    let mut bytes = head;
    bytes.reserve_exact((file_len as usize).saturating_sub(HEADER_LEN));
    (&mut file)
        .take(file_len - HEADER_LEN as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| MpfuseError::io(path, e))?;
    Ok(bytes)
}

/// Reads and validates the header of the model file at `path` (checksum included), without
/// decoding the payload: what `mpfuse inspect` shows first.
///
/// # Errors
/// [`MpfuseError::Io`] or [`MpfuseError::ModelFile`].
pub fn read_header(path: impl AsRef<Path>) -> Result<Header> {
    let path = path.as_ref();
    let bytes = read_checked(path)?;
    open(&bytes)
        .map(|(h, _)| h)
        .map_err(|source| MpfuseError::ModelFile {
            path: path.to_path_buf(),
            source,
        })
}

/// Saves `model` to `path` atomically (temporary file in the same folder, then rename).
///
/// # Errors
/// [`MpfuseError::ModelFile`] if encoding fails, [`MpfuseError::Io`] if writing fails.
pub fn save_model<T: ModelPayload>(path: impl AsRef<Path>, model: &T) -> Result<()> {
    let path = path.as_ref();
    let bytes = encode(model).map_err(|source| MpfuseError::ModelFile {
        path: path.to_path_buf(),
        source,
    })?;
    super::write_atomic(path, &bytes)
}

/// Loads a `T` from a model file, or from a JSON export written by [`export_json`] (recognised by
/// its first non-blank byte `{`).
///
/// # Errors
/// [`MpfuseError::Io`] or [`MpfuseError::ModelFile`].
pub fn load_model<T: ModelPayload>(path: impl AsRef<Path>) -> Result<T> {
    let path = path.as_ref();
    let model_err = |source| MpfuseError::ModelFile {
        path: path.to_path_buf(),
        source,
    };
    if is_json(path)? {
        let text = super::read_text(path)?;
        return import_json::<T>(&text).map_err(model_err);
    }
    let bytes = read_checked(path)?;
    decode::<T>(&bytes).map_err(model_err)
}

fn is_json(path: &Path) -> Result<bool> {
    use std::io::Read;
    let mut file = std::fs::File::open(path).map_err(|e| MpfuseError::io(path, e))?;
    let mut buf = [0u8; 64];
    let n = file.read(&mut buf).map_err(|e| MpfuseError::io(path, e))?;
    Ok(buf[..n].iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{'))
}

#[derive(Serialize)]
struct JsonExportRef<'a, T> {
    mpfuse_format: u16,
    kind: PayloadKind,
    model: &'a T,
}

#[derive(serde::Deserialize)]
struct JsonExport<T> {
    mpfuse_format: u16,
    kind: PayloadKind,
    model: T,
}

/// The JSON export of a model: `{"mpfuse_format": 2, "kind": "gmm", "model": {...}}`.
///
/// # Errors
/// [`ModelFileError::Json`] if serialisation fails.
pub fn to_json<T: ModelPayload>(model: &T) -> Result<String, ModelFileError> {
    serde_json::to_string_pretty(&JsonExportRef {
        mpfuse_format: FORMAT_VERSION,
        kind: T::KIND,
        model,
    })
    .map_err(|e| ModelFileError::Json {
        message: e.to_string(),
    })
}

/// Parses a JSON export written by [`to_json`].
///
/// # Errors
/// [`ModelFileError::Json`], [`ModelFileError::NewerVersion`] or [`ModelFileError::WrongKind`].
pub fn import_json<T: ModelPayload>(text: &str) -> Result<T, ModelFileError> {
    let export: JsonExport<serde_json::Value> =
        serde_json::from_str(text).map_err(|e| ModelFileError::Json {
            message: e.to_string(),
        })?;
    if export.mpfuse_format > FORMAT_VERSION {
        return Err(ModelFileError::NewerVersion {
            found: export.mpfuse_format,
            supported: FORMAT_VERSION,
        });
    }
    if export.mpfuse_format < OLDEST_READABLE_VERSION {
        return Err(ModelFileError::OlderVersion {
            found: export.mpfuse_format,
            oldest: OLDEST_READABLE_VERSION,
            supported: FORMAT_VERSION,
        });
    }
    if export.kind == T::KIND && export.mpfuse_format < T::KIND.oldest_readable_version() {
        return Err(ModelFileError::OlderVersion {
            found: export.mpfuse_format,
            oldest: T::KIND.oldest_readable_version(),
            supported: FORMAT_VERSION,
        });
    }
    if export.kind != T::KIND {
        return Err(ModelFileError::WrongKind {
            expected: T::KIND,
            found: export.kind,
        });
    }
    serde_json::from_value(export.model).map_err(|e| ModelFileError::Json {
        message: e.to_string(),
    })
}

/// Writes the JSON export of `model` to `path` atomically.
///
/// # Errors
/// [`MpfuseError::ModelFile`] or [`MpfuseError::Io`].
pub fn export_json<T: ModelPayload>(path: impl AsRef<Path>, model: &T) -> Result<()> {
    let path = path.as_ref();
    let text = to_json(model).map_err(|source| MpfuseError::ModelFile {
        path: path.to_path_buf(),
        source,
    })?;
    super::write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests;
