//! `--oracle-gaze`: the trained networks with the gaze predictor replaced by the
//! simulator's eye tracker fixating the task's target, for failure analysis.
//!
//! A diagnostic, not a method: it answers "would the action networks succeed if the fovea were
//! where a person would look?", which separates gaze-prediction failures from action-network
//! failures. The gaze is the synthetic operator's (`gcda_sim::gaze::EyeTracker`, with its
//! fixation offsets and jitter, i.e. the distribution the networks were trained on), looking at
//! the point `gcda run`'s traces call the target, where the running subtask's operator looks
//! (`gcda_sim::look_point`: the coin, GraspBanana's grasp point, the neck, the flap, ...).
//! Where the scene has no such point the trained gaze predictor is used. Scores measured this way
//! are never GC-DA's scores.

use gcda_runtime::{PolicyError, PolicyInput, PolicyOutput, PolicyProvider, SubtaskPolicy};
use gcda_types::{ActionType, Gaze, HardToReachCase, StereoImage, SubtaskId};
use std::cell::Cell;
use std::rc::Rc;

/// The oracle's gaze for the current observation, written by the simulator side of the loop
/// before the controller asks for it.
pub type GazeSlot = Rc<Cell<Option<Gaze>>>;

/// A [`PolicyProvider`] that is its own [`SubtaskPolicy`]: every network call goes to the trained
/// policy of the current subtask except the gaze, which comes from the slot.
pub struct OracleGazeProvider<'a> {
    inner: &'a mut dyn PolicyProvider,
    slot: GazeSlot,
    subtask: Option<SubtaskId>,
}

impl<'a> OracleGazeProvider<'a> {
    /// Wraps `inner`; the gaze is read from `slot`.
    pub fn new(inner: &'a mut dyn PolicyProvider, slot: GazeSlot) -> Self {
        Self {
            inner,
            slot,
            subtask: None,
        }
    }

    fn current(&mut self) -> Result<&mut dyn SubtaskPolicy, PolicyError> {
        let subtask = self
            .subtask
            .ok_or_else(|| PolicyError::new("gaze", "oracle gaze: no subtask selected yet"))?;
        self.inner.policy(subtask)
    }
}

impl PolicyProvider for OracleGazeProvider<'_> {
    fn policy(&mut self, subtask: SubtaskId) -> Result<&mut dyn SubtaskPolicy, PolicyError> {
        // Fail here, not on the first call, when the subtask has no trained policy.
        self.inner.policy(subtask)?;
        self.subtask = Some(subtask);
        Ok(self)
    }
}

impl SubtaskPolicy for OracleGazeProvider<'_> {
    fn gaze(&mut self, global: &StereoImage) -> Result<Gaze, PolicyError> {
        match self.slot.get() {
            Some(g) => Ok(g),
            None => self.current()?.gaze(global),
        }
    }

    fn action_type(&mut self, fovea: &StereoImage) -> Result<ActionType, PolicyError> {
        self.current()?.action_type(fovea)
    }

    fn global(&mut self, input: &PolicyInput<'_>) -> Result<PolicyOutput, PolicyError> {
        self.current()?.global(input)
    }

    fn local(&mut self, case: HardToReachCase, input: &PolicyInput<'_>) -> Result<PolicyOutput, PolicyError> {
        self.current()?.local(case, input)
    }

    fn next_step(&mut self, fovea: &StereoImage) -> Result<bool, PolicyError> {
        self.current()?.next_step(fovea)
    }

    fn hard_to_reach_case(&mut self, fovea: &StereoImage) -> Result<HardToReachCase, PolicyError> {
        self.current()?.hard_to_reach_case(fovea)
    }
}
