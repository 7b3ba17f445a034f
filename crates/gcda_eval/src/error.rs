//! The error type of `gcda_eval`.

use std::path::PathBuf;

/// An error of a per-trial observer (a recording, a trace writer, a result store).
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// Errors raised by the evaluation.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// A trial's scene could not be built.
    #[error("setting up trial {trial} (seed {seed}): {source}")]
    Setup {
        /// Trial index.
        trial: usize,
        /// The trial's scene seed.
        seed: u64,
        /// The simulator's error.
        source: gcda_sim::SimError,
    },
    /// The subtasks to evaluate do not form one run of the task.
    #[error("{0}")]
    Subtasks(String),
    /// Reading or writing a file.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The cause.
        source: std::io::Error,
    },
    /// The dataset the rollouts are recorded into.
    #[error("{what}: {source}")]
    Data {
        /// What was being done.
        what: String,
        /// The cause.
        source: gcda_data::DataError,
    },
    /// A result file that does not hold what it should (a line that is not a trial, a header of
    /// other settings).
    #[error("{path}: {message}")]
    Store {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the line or field.
        message: String,
    },
    /// A per-trial observer failed.
    #[error("trial {trial} (seed {seed}): {source}")]
    Observer {
        /// Trial index.
        trial: usize,
        /// The trial's scene seed.
        seed: u64,
        /// The observer's error.
        source: BoxError,
    },
    /// The simulator could not collect the scenes of an evaluation.
    #[error("{what}: {source}")]
    Collect {
        /// What was being done.
        what: String,
        /// The simulator's error.
        source: gcda_sim::SimError,
    },
    /// A policy (network) failed outside a trial.
    #[error("{what}: {source}")]
    Policy {
        /// What was being done.
        what: String,
        /// The policy's error.
        source: gcda_runtime::PolicyError,
    },
    /// Drawing a plot.
    #[error("{path}: drawing the plot: {message}")]
    Plot {
        /// The file.
        path: PathBuf,
        /// The plotting library's message.
        message: String,
    },
}

/// `Result` with [`EvalError`].
pub type Result<T, E = EvalError> = std::result::Result<T, E>;

impl EvalError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, action: &'static str, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            action,
            source,
        }
    }
}
