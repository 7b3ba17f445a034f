//! The error type of `gcda_policy`.

use gcda_nn::NnError;

/// Everything that can go wrong building, running or loading a GC-DA network.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PolicyError {
    /// A building block failed (shape check, checkpoint, config of a block).
    #[error(transparent)]
    Nn(#[from] NnError),
    /// A network config is inconsistent.
    #[error("invalid {network} config field `{field}`: {reason}")]
    Config {
        /// The network (`GazePredictorConfig`, ...).
        network: &'static str,
        /// The offending field, as its JSON path in the config.
        field: String,
        /// Why.
        reason: String,
    },
    /// An input the network needs was not given (or one it cannot take was).
    #[error("{network}: {reason}")]
    Input {
        /// The network.
        network: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// An unknown method name.
    #[error("unknown method `{name}`; expected one of: {expected}")]
    UnknownMethod {
        /// The name given.
        name: String,
        /// The accepted names.
        expected: String,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, PolicyError>;
