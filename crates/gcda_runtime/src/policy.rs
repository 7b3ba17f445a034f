//! What the runtime asks of a subtask's trained networks, in domain types only.
//!
//! One [`SubtaskPolicy`] bundles every network Table I gives a subtask: gaze predictor, ATC,
//! global-action network, local-action network(s) (one per hard-to-reach case where the subtask has
//! them), NSC and the case classifier. Ablations differ only in what [`PolicyOutput`] they return:
//! a trajectory-based network returns [`PolicyOutput::Trajectory`], a reactive one
//! [`PolicyOutput::Step`]; the executor treats every method the same way.

use crate::error::PolicyError;
use gcda_types::{Action, ActionType, BimanualState, ForceTorque, Gaze, HardToReachCase, StereoImage};

/// Everything a network may look at in one tick.
#[derive(Debug, Clone, Copy)]
pub struct PolicyInput<'a> {
    /// Global image per eye (raw resized), `o`'s low-resolution twin (dual-resolution ablation).
    pub global: &'a StereoImage,
    /// Foveated crop per eye at the predicted gaze, `o_t`.
    pub fovea: &'a StereoImage,
    /// Robot kinematic state `s_t`.
    pub state: &'a BimanualState,
    /// Predicted gaze `g_t`, raw-image pixels.
    pub gaze: &'a Gaze,
    /// Right-wrist force/torque `n_t`.
    pub force_torque: &'a ForceTorque,
}

/// What an action network returns.
#[derive(Debug, Clone, PartialEq)]
pub enum PolicyOutput {
    /// A trajectory `s_{t+1}, ..., s_T` (the goal last), executed one state per tick.
    Trajectory {
        /// Predicted goal `s_T` (absolute).
        goal: BimanualState,
        /// `s_{t+1} .. s_{T-1}` followed by `s_T`; never empty.
        states: Vec<BimanualState>,
    },
    /// One reactive action `a_t = s_{t+1} - s_t`, re-queried next tick.
    Step {
        /// Predicted goal `s_T` (absolute, `s_t + relative goal` for a local network), if the
        /// network is goal-conditioned.
        goal: Option<BimanualState>,
        /// The action.
        action: Action,
    },
}

/// The networks of one subtask, as the runtime sees them.
pub trait SubtaskPolicy {
    /// Gaze predictor: global stereo image -> stereo gaze (the mixture's mode), raw pixels.
    fn gaze(&mut self, global: &StereoImage) -> Result<Gaze, PolicyError>;

    /// Action-type classifier on the fovea. Only called for subtasks with an ATC.
    fn action_type(&mut self, fovea: &StereoImage) -> Result<ActionType, PolicyError>;

    /// Global-action network.
    fn global(&mut self, input: &PolicyInput<'_>) -> Result<PolicyOutput, PolicyError>;

    /// Local-action network for `case` (always [`HardToReachCase::Normal`] unless the subtask has
    /// hard-to-reach cases).
    fn local(&mut self, case: HardToReachCase, input: &PolicyInput<'_>) -> Result<PolicyOutput, PolicyError>;

    /// Next-step classifier: true when the fovea already shows the next subtask. Only called for
    /// subtasks with an NSC.
    fn next_step(&mut self, fovea: &StereoImage) -> Result<bool, PolicyError>;

    /// Hard-to-reach case classifier. Only called for subtasks that have the cases.
    fn hard_to_reach_case(&mut self, fovea: &StereoImage) -> Result<HardToReachCase, PolicyError> {
        let _ = fovea;
        Ok(HardToReachCase::Normal)
    }
}
