//! The error type of `gcda_nn`.

use std::path::PathBuf;

/// Everything that can go wrong in `gcda_nn` (and, wrapped, in `gcda_policy`).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NnError {
    /// A tensor given to a forward had the wrong shape.
    #[error("{what}: expected shape {expected}, got {found:?}")]
    Shape {
        /// Which input (e.g. `GazePredictor::forward image`).
        what: String,
        /// Expected shape, `_` for a free dimension.
        expected: String,
        /// The shape received.
        found: Vec<usize>,
    },
    /// A host-side input (slice, lengths) was inconsistent.
    #[error("{what}: {reason}")]
    Input {
        /// Which input.
        what: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A configuration value is invalid.
    #[error("invalid config field `{field}`: {reason}")]
    Config {
        /// The offending field.
        field: String,
        /// Why it is rejected.
        reason: String,
    },
    /// Filesystem error.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A JSON config could not be read or written.
    #[error("config JSON {path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// A checkpoint tensor has a different shape from the one the model (its config) expects.
    #[error(
        "checkpoint {path}: tensor `{tensor}` has shape {found:?} in the file but the model expects {expected:?} (config mismatch?)"
    )]
    TensorShape {
        /// The checkpoint file.
        path: PathBuf,
        /// Tensor key (module path).
        tensor: String,
        /// Shape the model expects.
        expected: Vec<usize>,
        /// Shape in the file.
        found: Vec<usize>,
    },
    /// A tensor the model needs is not in the checkpoint.
    #[error("checkpoint {path}: tensor `{tensor}` (shape {expected:?}) is missing from the file")]
    MissingTensor {
        /// The checkpoint file.
        path: PathBuf,
        /// Tensor key.
        tensor: String,
        /// Shape the model expects.
        expected: Vec<usize>,
    },
    /// The checkpoint holds a tensor the model does not have.
    #[error("checkpoint {path}: tensor `{tensor}` in the file is not part of the model (config mismatch?)")]
    UnexpectedTensor {
        /// The checkpoint file.
        path: PathBuf,
        /// Tensor key.
        tensor: String,
    },
    /// A checkpoint tensor holds a NaN or an infinity.
    #[error("checkpoint {path}: tensor `{tensor}` holds a NaN or an infinity")]
    NonFinite {
        /// The checkpoint file.
        path: PathBuf,
        /// Tensor key.
        tensor: String,
    },
    /// The safetensors store reported an error.
    #[error("checkpoint {path}: {message}")]
    Store {
        /// The checkpoint file.
        path: PathBuf,
        /// The store's message.
        message: String,
    },
    /// Reading tensor data back to the host failed.
    #[error("reading tensor data of {what}: {message}")]
    Data {
        /// Which tensor.
        what: String,
        /// The cause.
        message: String,
    },
}

impl NnError {
    /// A config error of a sub-config, named by where it sits in its parent: the field
    /// `transformer.d_ff` of the parent's `state_transformer` becomes `state_transformer.d_ff`,
    /// the JSON path in the config file. Other errors are returned as they are.
    pub fn within(self, at: &str) -> Self {
        match self {
            NnError::Config { field, reason } => {
                let rest = field.split_once('.').map_or(field.as_str(), |(_, r)| r);
                NnError::Config {
                    field: format!("{at}.{rest}"),
                    reason,
                }
            }
            other => other,
        }
    }
}
