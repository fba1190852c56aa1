//! The facade's error type: every algorithm crate's error, plus IO and file-format errors that
//! name the file they concern.

use std::path::PathBuf;

use crate::io::ModelFileError;

/// Everything that can go wrong in the facade: an algorithm crate's error (wrapped with `#[from]`),
/// or an IO / file-format problem, always with the path of the file in the message.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MpfuseError {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A CSV file could not be parsed (bad quoting, rows of unequal length, a non-numeric field).
    #[error("{}: line {line}: {message}", path.display())]
    Csv {
        /// The CSV file.
        path: PathBuf,
        /// 1-based line number (the header is line 1).
        line: u64,
        /// What is wrong.
        message: String,
    },
    /// A value is NaN or infinite.
    #[error("{}: line {line}, column `{column}`: non-finite value {value} (NaN and inf are not allowed)", path.display())]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// 1-based line number for CSV (the header is line 1); 1-based row for NPY.
        line: u64,
        /// The column's name.
        column: String,
        /// The offending value.
        value: f64,
    },
    /// The columns of a demonstration file are not what is needed (no header, no `t`, no `x`…).
    #[error("{}: {message}", path.display())]
    Columns {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A file holds no data rows.
    #[error("{}: no data rows", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// A NumPy `.npy` file is malformed or of an unsupported type or shape.
    #[error("{}: bad .npy file: {message}", path.display())]
    Npy {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A library manifest is malformed or inconsistent.
    #[error("{}: bad manifest: {message}", path.display())]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A model file is truncated, corrupted, foreign, of a newer version or of another kind.
    #[error("{}: {source}", path.display())]
    ModelFile {
        /// The model file.
        path: PathBuf,
        /// The precise problem.
        source: ModelFileError,
    },
    /// A JSON file could not be parsed.
    #[error("{}: bad JSON: {message}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// serde_json's message (with line and column).
        message: String,
    },
    /// A trajectory file is malformed.
    #[error("{}: bad trajectory: {message}", path.display())]
    Trajectory {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// GMM fitting or regression failed.
    #[error(transparent)]
    Gmm(#[from] mp_gmm::GmmError),
    /// GP fitting or prediction failed.
    #[error(transparent)]
    Gp(#[from] mp_gp::GpError),
    /// Fusion of expert predictions failed.
    #[error(transparent)]
    Bcm(#[from] mp_bcm::BcmError),
    /// The TP-GMM baseline failed.
    #[error(transparent)]
    TpGmm(#[from] mp_tpgmm::TpGmmError),
    /// The framework (library training or prediction) failed.
    #[error(transparent)]
    Framework(#[from] mp_framework::FrameworkError),
    /// YuMi kinematics or collision checking failed.
    #[error(transparent)]
    Yumi(#[from] yumi_kin::YumiError),
    /// A cross-validation plan cannot run ([`crate::evaluate::evaluate`]).
    #[error(transparent)]
    Evaluate(#[from] crate::evaluate::EvaluateError),
    /// A figure could not be drawn (feature `plot`; plotters' message). Writing it is an
    /// [`MpfuseError::Io`].
    #[error("drawing the figure failed: {message}")]
    Plot {
        /// plotters' message.
        message: String,
    },
    /// An argument is inconsistent with the data or the model (e.g. a task vector of the wrong length).
    #[error("{message}")]
    Invalid {
        /// What is wrong.
        message: String,
    },
}

impl From<ModelFileError> for MpfuseError {
    /// A model-file error for in-memory bytes (the path is shown as `<memory>`).
    fn from(source: ModelFileError) -> Self {
        MpfuseError::ModelFile {
            path: PathBuf::from("<memory>"),
            source,
        }
    }
}

impl MpfuseError {
    /// Shorthand for an [`MpfuseError::Io`].
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
}

/// The facade's result type.
pub type Result<T, E = MpfuseError> = std::result::Result<T, E>;
