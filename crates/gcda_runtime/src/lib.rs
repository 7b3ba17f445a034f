//! Algorithm 1 of the paper on a robot, one subtask at a time, behind a safety filter.
//!
//! - [`policy`]: the [`SubtaskPolicy`] trait — what the runtime asks of the trained networks (gaze,
//!   ATC, global plan, local action, NSC, hard-to-reach case), in domain types only. The burn-backed
//!   implementation lives with the networks; tests use scripted policies.
//! - [`latch`]: the action-type latch ("once the ATC's output transitions ... it is fixed").
//! - [`safety`]: the safety filter that runs after every policy output (workspace box, per-step
//!   limits, gripper range, NaN/Inf guard).
//! - [`views`]: raw stereo image -> global image and foveated crop (Algorithm 1 lines 3-7).
//! - [`controller`]: [`SubtaskController`], the pure per-tick decision (observation in, safe command
//!   out). The in-process loop and a policy server share it, so both give identical actions.
//! - [`sequencer`]: [`TaskController`], the subtasks of a task in order (with the hand-crafted Push*).
//! - [`replay`]: a recorded demonstration as a policy (the perfect imitation; tolerance bench).
//! - `testing` (feature `testing`): a kinematic point robot and scripted networks, for tests.
//! - [`run`]: the control loop against a [`gcda_types::Robot`] and a [`gcda_types::Clock`].

pub mod controller;
pub mod error;
pub mod latch;
pub mod policy;
pub mod replay;
pub mod run;
pub mod safety;
pub mod sequencer;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod views;

pub use controller::{ControllerConfig, Decision, EndReason, IdleArm, Status, SubtaskController, TickReport};
pub use error::{PolicyError, RuntimeError};
pub use latch::ActionTypeLatch;
pub use policy::{PolicyInput, PolicyOutput, SubtaskPolicy};
pub use replay::Replay;
pub use run::{SubtaskRun, TaskRun, TaskTick, run_subtask, run_task, run_task_detected};
pub use safety::{SafetyConfig, SafetyEvent, SafetyFilter, WorkspaceBox};
pub use sequencer::{PolicyProvider, PushConfig, SubtaskResult, TaskController, TaskDecision};
pub use views::{Views, prepare_views};
