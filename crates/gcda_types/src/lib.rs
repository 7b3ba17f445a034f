//! GC-DA domain types: the vocabulary every other gcda crate speaks.
//!
//! No tensors, no physics, no I/O: just the paper's encodings (Section "Robot framework"),
//! the subtask table (Table I), and the traits where a simulator and a real robot meet.
//!
//! - [`arm`]: [`ArmSide`] and [`Bimanual`], so code never indexes arms with bare `[0]`/`[1]`.
//! - [`state`]: [`ArmState`]/[`BimanualState`] (20-d), [`ArmAction`]/[`Action`] (14-d) and the
//!   conversions pose <-> state <-> action.
//! - [`sensors`]: [`Gaze`] (stereo px), [`ForceTorque`], [`RgbImage`], [`Observation`].
//! - [`vision`]: the `paper` and `sim` camera presets (raw, global and foveated resolutions).
//! - [`subtask`]: subtask and task specifications exactly as Table I and the paper's text define them.
//! - [`robot`]: the [`Robot`] and [`Clock`] traits.
//! - [`push`]: the geometry of the hand-crafted Push* (the arc about the left grip point), shared
//!   by the runtime and the simulator.
//! - [`consecutive`]: the paper's Independent / Dependent scores of consecutive runs.

pub mod arm;
pub mod consecutive;
pub mod error;
pub mod push;
pub mod robot;
pub mod sensors;
pub mod state;
pub mod subtask;
pub mod vision;

pub use arm::{ArmSide, Bimanual};
pub use error::TypesError;
pub use robot::{Clock, Command, ManualClock, Robot, RobotError, SystemClock};
pub use sensors::{ForceTorque, Gaze, Observation, RgbImage, StereoImage, linear_taps};
pub use state::{Action, ArmAction, ArmPose, ArmState, BimanualState, wrap_angle_rad};
pub use subtask::{
    ActionType, ActionTypeLabel, AnnotationProvenance, BoundaryCriterion, EndCondition, HardToReachCase,
    NetworkType, SubtaskId, SubtaskSpec, TaskId, TaskSpec,
};
pub use vision::{Resolution, VisionPreset};

/// Control rate of every demonstration and rollout (paper: "All demonstrations were recorded at 5 Hz").
pub const CONTROL_HZ: f32 = 5.0;
