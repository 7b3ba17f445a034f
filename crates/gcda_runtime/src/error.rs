//! Errors of the runtime.

use gcda_types::RobotError;

/// A policy (network) could not produce an output.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{stage}: {message}")]
pub struct PolicyError {
    /// Which network or stage failed (`gaze`, `atc`, `global`, `local`, `nsc`, `case`).
    pub stage: &'static str,
    /// What went wrong.
    pub message: String,
}

impl PolicyError {
    /// Builds a policy error.
    pub fn new(stage: &'static str, message: impl Into<String>) -> Self {
        Self {
            stage,
            message: message.into(),
        }
    }
}

/// Errors of the run loop.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RuntimeError {
    /// The robot failed.
    #[error("robot: {0}")]
    Robot(#[from] RobotError),
    /// A policy failed.
    #[error("policy: {0}")]
    Policy(#[from] PolicyError),
    /// The configuration is inconsistent.
    #[error("config field `{field}`: {message}")]
    Config {
        /// The offending field.
        field: &'static str,
        /// What was expected.
        message: String,
    },
}
