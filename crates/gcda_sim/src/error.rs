//! The error type of `gcda_sim`: one enum for kinematics, scene building, stepping and collection.

use gcda_types::ArmSide;

/// Errors raised by the simulator.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// An end-effector target has no inverse-kinematics solution within the joint limits.
    #[error("{arm:?} arm: target unreachable: {reason}")]
    Unreachable {
        /// Which arm.
        arm: ArmSide,
        /// Why (out of reach, inside the shoulder cylinder, joint limit, ...).
        reason: String,
    },
    /// Reaching a target within one tick would turn a joint faster than its speed limit (the
    /// nearest inverse-kinematics branch jumped, or the target is too far): nothing moves.
    #[error(
        "{arm:?} arm: joint {joint} would turn {step_rad:.3} rad in one tick, over its {limit_rad:.3} rad \
         (the joint speed limit)"
    )]
    TooFast {
        /// Which arm.
        arm: ArmSide,
        /// Joint index (0 = base ... 5 = wrist 3).
        joint: usize,
        /// The step the target asks for, radians.
        step_rad: f64,
        /// The most the joint turns in one tick, radians.
        limit_rad: f64,
    },
    /// A joint angle is outside its limits.
    #[error("joint {joint} at {position_rad} rad is outside [{min_rad}, {max_rad}]")]
    JointOutOfLimit {
        /// Joint index, 0 = base .. 5 = wrist 3.
        joint: usize,
        /// The angle given.
        position_rad: f64,
        /// Lower limit.
        min_rad: f64,
        /// Upper limit.
        max_rad: f64,
    },
    /// A configuration value is invalid.
    #[error("invalid config {field}: {value} (expected {expected})")]
    InvalidConfig {
        /// The field name.
        field: &'static str,
        /// The value found.
        value: String,
        /// What was expected.
        expected: &'static str,
    },
    /// The simulator does not implement this subtask (yet).
    #[error("subtask {subtask} is not simulated yet (task {task})")]
    UnsupportedSubtask {
        /// The subtask name.
        subtask: &'static str,
        /// The task name.
        task: &'static str,
    },
    /// A value became NaN or infinite in the physics (a body exploded).
    #[error("non-finite {what} in the simulation")]
    NonFinite {
        /// What was non-finite.
        what: &'static str,
    },
    /// A point that must be seen by the camera projects outside the image.
    #[error("{what} is outside the camera's view")]
    OutOfView {
        /// What was projected.
        what: &'static str,
    },
    /// The expert did not finish within its tick budget.
    #[error("expert for {subtask} did not finish within {max_ticks} ticks")]
    ExpertTimeout {
        /// The subtask name.
        subtask: &'static str,
        /// The budget.
        max_ticks: usize,
    },
    /// Writing a PNG failed.
    #[error("png export to {path}: {reason}")]
    Png {
        /// Where.
        path: String,
        /// Why.
        reason: String,
    },
    /// The episode sink (e.g. the dataset writer) failed.
    #[error("episode sink failed on episode {episode}: {source}")]
    Sink {
        /// Index of the episode being handed over.
        episode: usize,
        /// The sink's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}
