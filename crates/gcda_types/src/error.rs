//! The error type of `gcda_types`: conversions from untyped slices and names.

/// Errors raised when building domain types from untyped data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TypesError {
    /// A slice had the wrong number of elements.
    #[error("{what}: expected {expected} values, got {got}")]
    WrongLength {
        /// What was being decoded (e.g. "observation.state").
        what: &'static str,
        /// The required length.
        expected: usize,
        /// The length that was given.
        got: usize,
    },
    /// A value was NaN or infinite.
    #[error("{what}[{index}] is not finite ({value})")]
    NotFinite {
        /// What was being decoded.
        what: &'static str,
        /// Position of the bad value.
        index: usize,
        /// The bad value.
        value: f32,
    },
    /// A (cos, sin) pair was too far from the unit circle to be an angle.
    #[error("{what}: (cos, sin) pair {pair} has norm {norm}, expected ~1")]
    NotOnUnitCircle {
        /// What was being decoded.
        what: &'static str,
        /// Which Euler angle (0 = roll, 1 = pitch, 2 = yaw) of which arm.
        pair: usize,
        /// The norm found.
        norm: f32,
    },
    /// An unknown name for an enum (subtask, task, ...).
    #[error("unknown {what} '{name}'; expected one of: {expected}")]
    UnknownName {
        /// What kind of name.
        what: &'static str,
        /// The name that was given.
        name: String,
        /// The accepted names, comma separated.
        expected: String,
    },
}
