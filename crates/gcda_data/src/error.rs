//! The error type of `gcda_data`. Every variant names the file (and, where there is one, the
//! field/column) that is wrong, so a bad dataset is diagnosed from the message alone.

use std::path::{Path, PathBuf};

/// Result alias of this crate.
pub type Result<T, E = DataError> = std::result::Result<T, E>;

/// Errors from reading, writing or validating a dataset.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DataError {
    /// An I/O operation on `path` failed.
    #[error("{}: {op}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What was being done ("read", "create", "rename to ...").
        op: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A file that a LeRobot v3.0 dataset must have is missing.
    #[error("{}: missing ({what})", path.display())]
    Missing {
        /// The path that should exist.
        path: PathBuf,
        /// What the file is for.
        what: String,
    },
    /// A JSON file could not be parsed or has the wrong structure.
    #[error("{}: invalid JSON: {detail}", path.display())]
    Json {
        /// The JSON file.
        path: PathBuf,
        /// The parser's message.
        detail: String,
    },
    /// A parquet file could not be read or written (truncated, corrupt footer, bad page, ...).
    #[error("{}: parquet: {detail}", path.display())]
    Parquet {
        /// The parquet file.
        path: PathBuf,
        /// The parquet/arrow message.
        detail: String,
    },
    /// A file's SHA-256 differs from the one recorded in `meta/gcda.json` (corrupted or edited).
    #[error("{}: checksum mismatch (file corrupted or modified): meta/gcda.json records sha256 {expected}, file has {found}", path.display())]
    Checksum {
        /// The file.
        path: PathBuf,
        /// Recorded SHA-256.
        expected: String,
        /// Actual SHA-256.
        found: String,
    },
    /// A column or metadata field has the wrong type, shape or structure.
    #[error("{}: field '{field}': {detail}", path.display())]
    Schema {
        /// The file holding the field.
        path: PathBuf,
        /// The field/column name.
        field: String,
        /// What is wrong.
        detail: String,
    },
    /// A value in a frame is invalid (NaN, out of range, undecodable image, ...).
    #[error("{}: field '{field}' at frame index {index}: {detail}", path.display())]
    Value {
        /// The data file holding the frame.
        path: PathBuf,
        /// The field/column name.
        field: String,
        /// The global frame index (`index` column).
        index: u64,
        /// What is wrong.
        detail: String,
    },
    /// Episodes, frames or files are out of order, overlapping or inconsistent with each other.
    #[error("{}: ordering: {detail}", path.display())]
    Order {
        /// The file where the inconsistency was found.
        path: PathBuf,
        /// What is inconsistent.
        detail: String,
    },
    /// An argument was out of range (frame index past the end, unknown episode, ...).
    #[error("{what}: {detail}")]
    OutOfRange {
        /// What was asked for.
        what: String,
        /// Why it is out of range.
        detail: String,
    },
    /// The dataset lacks something GC-DA needs to build a typed [`crate::Frame`] (a foreign
    /// LeRobot dataset still opens; this is raised only by the typed accessors).
    #[error("{}: not a GC-DA frame: field '{field}': {detail}", path.display())]
    NotGcda {
        /// The dataset root.
        path: PathBuf,
        /// The missing/mismatching field.
        field: String,
        /// What is wrong.
        detail: String,
    },
    /// A record given to the writer is invalid (wrong image size, NaN, empty episode, ...).
    #[error("episode {episode}: field '{field}': {detail}")]
    InvalidEpisode {
        /// Episode index the record would get.
        episode: u64,
        /// The field/column name.
        field: String,
        /// What is wrong.
        detail: String,
    },
    /// The dataset is locked by another live writer, or an argument conflicts with what is on disk.
    #[error("{}: {detail}", path.display())]
    Conflict {
        /// The dataset root.
        path: PathBuf,
        /// What conflicts.
        detail: String,
    },
    /// A failure injected by a test ([`crate::writer::FailPoint`]).
    #[error("injected failure at {0}")]
    Injected(String),
}

impl DataError {
    pub(crate) fn io(path: impl AsRef<Path>, op: impl Into<String>, source: std::io::Error) -> Self {
        DataError::Io {
            path: path.as_ref().to_path_buf(),
            op: op.into(),
            source,
        }
    }

    pub(crate) fn parquet(path: impl AsRef<Path>, detail: impl ToString) -> Self {
        DataError::Parquet {
            path: path.as_ref().to_path_buf(),
            detail: detail.to_string(),
        }
    }

    pub(crate) fn schema(
        path: impl AsRef<Path>,
        field: impl Into<String>,
        detail: impl Into<String>,
    ) -> Self {
        DataError::Schema {
            path: path.as_ref().to_path_buf(),
            field: field.into(),
            detail: detail.into(),
        }
    }

    pub(crate) fn value(
        path: impl AsRef<Path>,
        field: impl Into<String>,
        index: u64,
        detail: impl Into<String>,
    ) -> Self {
        DataError::Value {
            path: path.as_ref().to_path_buf(),
            field: field.into(),
            index,
            detail: detail.into(),
        }
    }

    pub(crate) fn order(path: impl AsRef<Path>, detail: impl Into<String>) -> Self {
        DataError::Order {
            path: path.as_ref().to_path_buf(),
            detail: detail.into(),
        }
    }

    pub(crate) fn missing(path: impl AsRef<Path>, what: impl Into<String>) -> Self {
        DataError::Missing {
            path: path.as_ref().to_path_buf(),
            what: what.into(),
        }
    }

    pub(crate) fn json(path: impl AsRef<Path>, detail: impl ToString) -> Self {
        DataError::Json {
            path: path.as_ref().to_path_buf(),
            detail: detail.to_string(),
        }
    }

    /// The file this error is about, if any.
    pub fn path(&self) -> Option<&Path> {
        match self {
            DataError::Io { path, .. }
            | DataError::Missing { path, .. }
            | DataError::Json { path, .. }
            | DataError::Checksum { path, .. }
            | DataError::Parquet { path, .. }
            | DataError::Schema { path, .. }
            | DataError::Value { path, .. }
            | DataError::Order { path, .. }
            | DataError::NotGcda { path, .. }
            | DataError::Conflict { path, .. } => Some(path),
            DataError::OutOfRange { .. } | DataError::InvalidEpisode { .. } | DataError::Injected(_) => None,
        }
    }
}

/// Runs `f`, turning a panic inside a dependency's decoder (parquet/arrow/png on corrupt bytes)
/// into a [`DataError::Parquet`] naming `path`. Our own code does not panic on bad input; this is a
/// second line of defence so that a corrupt file can never take a training run down.
pub(crate) fn guard<T>(path: &Path, what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(DataError::parquet(
                path,
                format!("{what}: decoder panicked on corrupt input: {msg}"),
            ))
        }
    }
}
