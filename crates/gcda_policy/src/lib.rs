//! The GC-DA networks of the paper (Kim, Ohmura, Kuniyoshi, "Goal-conditioned dual-action imitation
//! learning for dexterous dual-arm robot manipulation"), section "Model architecture", and the
//! ablations of its Table "Ablation study details" as switches of the same code:
//!
//! - [`gaze::GazePredictor`]: global image -> 5 conv + SpatialSoftmax -> MDN over stereo gaze.
//! - [`local::LocalActionNet`]: fovea -> ResNet -> relative goal -> Goal Transformer -> reactive action.
//! - [`global::GlobalActionNet`]: fovea + state + gaze -> goal and length -> Trajectory Transformer
//!   (or, for the Reactive ablations, a token Transformer -> action).
//! - [`classifier::ConvClassifier`]: ATC, NSC, hard-to-reach case classifier;
//!   [`classifier::AnnotationClassifier`]: the appendix's automatic annotator.
//! - [`method::Method`]: the paper's method names mapped to the switches.
//! - [`loss`]: the losses the trainer calls.
//! - [`deploy`]: a training run's networks as the runtime's `SubtaskPolicy` / `PolicyProvider`.
//! - [`bundle`]: the run-directory layout and the normalisation statistics shared with the runtime.
//!
//! Every network has a `Config` (serde, JSON beside the safetensors weights) with presets `paper()`
//! and `sim()` and a test-size `tiny()`; `init(&device)` builds it deterministically from the
//! config's seed. Networks take normalised tensors; the dataset statistics live in
//! [`gcda_nn::norm::Normalizer`]s owned by the policy wrapper ([`deploy::TrainedPolicy`], statistics in [`bundle::Normalizers`]).

pub mod bundle;
pub mod classifier;
pub mod common;
pub mod deploy;
pub mod error;
pub mod gaze;
pub mod global;
pub mod local;
pub mod loss;
pub mod method;

pub use error::{PolicyError, Result};
pub use method::Method;

/// Width of the bimanual state `s_t` (per arm: xyz, cos/sin of three Euler angles, gripper).
pub const STATE_DIM: usize = gcda_types::BimanualState::DIM;
/// Width of the bimanual action `a_t`.
pub const ACTION_DIM: usize = gcda_types::Action::DIM;
/// Width of the stereo gaze `g_t`.
pub const GAZE_DIM: usize = gcda_types::Gaze::DIM;
/// Width of the right-wrist force/torque reading.
pub const FT_DIM: usize = gcda_types::ForceTorque::DIM;
/// Channels of a stereo image (left RGB, right RGB).
pub const STEREO_CHANNELS: usize = 6;
