//! The error type of `gcda_train`.

use std::path::PathBuf;

/// Errors of the training pipeline.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file had unexpected content.
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// What was expected.
        message: String,
    },
    /// A plot could not be drawn.
    #[error("plot {path}: {message}")]
    Plot {
        /// The image file.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
    /// A loss became NaN or infinite.
    #[error("network `{network}` diverged at epoch {epoch}, step {step}: loss {value}")]
    Diverged {
        /// The network.
        network: String,
        /// The epoch.
        epoch: usize,
        /// Optimiser steps taken.
        step: u64,
        /// The loss value.
        value: f64,
    },
    /// Training was stopped before its end (`stop_after`).
    #[error("training stopped after epoch {epoch} of network `{network}`; run again with --resume")]
    Stopped {
        /// The network.
        network: String,
        /// Last committed epoch.
        epoch: usize,
    },
    /// The configuration is inconsistent.
    #[error("config field `{field}`: {message}")]
    Config {
        /// The field.
        field: &'static str,
        /// What was expected.
        message: String,
    },
}

/// `Result` with [`TrainError`].
pub type Result<T> = std::result::Result<T, TrainError>;

pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> TrainError {
    let path = path.into();
    move |source| TrainError::Io { path, source }
}
