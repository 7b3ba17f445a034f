//! A recorded demonstration as a [`SubtaskPolicy`]: the perfect imitation of one episode.
//!
//! [`Replay`] answers every network's question with the demonstration's own data at the current
//! tick: the recorded gaze, the action-type label as the ATC's output, the recorded states
//! `s_{t+1} .. s_T` as the global network's trajectory (goal `s_T`), the step from the measured
//! state to the recorded `s_{t+1}` as the local network's action, the next-step classifier firing
//! at the demonstration's last frame, and its hard-to-reach case. Run through the same executor
//! ([`crate::run_task`]) and scorer as a trained policy, it tells whether the harness can succeed
//! at all, and, with its states offset ([`Replay::offset_arm`]), how precise a network must be
//! (`gcda bench tolerance`). On a real robot it replays a demonstration through the safety filter.
//!
//! The tick is counted by the gaze predictor's calls: Algorithm 1 queries it once on every tick
//! that reaches the networks. A replay executes the recorded, reached states rather than the
//! demonstrator's commanded targets, because those are what the networks are trained on.

use crate::error::PolicyError;
use crate::policy::{PolicyInput, PolicyOutput, SubtaskPolicy};
use crate::sequencer::PolicyProvider;
use gcda_types::{
    Action, ActionType, ActionTypeLabel, ArmSide, BimanualState, Gaze, HardToReachCase, StereoImage,
    SubtaskId,
};

/// One demonstration of one subtask, replayed tick by tick.
#[derive(Debug, Clone)]
pub struct Replay {
    subtask: SubtaskId,
    states: Vec<BimanualState>,
    gazes: Vec<Gaze>,
    labels: Vec<ActionTypeLabel>,
    case: HardToReachCase,
    calls: usize,
}

impl Replay {
    /// A replay of `states` (frame by frame, the goal last) with their gazes and action-type
    /// labels. `None` when the frames are fewer than two or the lengths differ.
    pub fn new(
        subtask: SubtaskId,
        states: Vec<BimanualState>,
        gazes: Vec<Gaze>,
        labels: Vec<ActionTypeLabel>,
        case: HardToReachCase,
    ) -> Option<Self> {
        (states.len() >= 2 && gazes.len() == states.len() && labels.len() == states.len()).then_some(Self {
            subtask,
            states,
            gazes,
            labels,
            case,
            calls: 0,
        })
    }

    /// Shifts `arm`'s recorded poses by `fraction(t) * (offset_m, yaw_rad)` with the fraction
    /// rising linearly from 0 at the first frame to 1 at the goal: a trajectory that starts where
    /// the robot is and ends `offset_m` (world frame) and `yaw_rad` (about the world's vertical)
    /// away from the demonstrated goal, as a network's goal error does.
    pub fn offset_arm(&mut self, arm: ArmSide, offset_m: [f32; 3], yaw_rad: f32) {
        let last = (self.states.len() - 1) as f32;
        for (t, s) in self.states.iter_mut().enumerate() {
            let f = t as f32 / last;
            let pose = &mut s.get_mut(arm).pose;
            for (p, d) in pose.position_m.iter_mut().zip(offset_m) {
                *p += f * d;
            }
            pose.euler_rad[2] = gcda_types::wrap_angle_rad(pose.euler_rad[2] + f * yaw_rad);
        }
    }

    fn tick(&self) -> usize {
        self.calls.saturating_sub(1).min(self.last())
    }

    fn last(&self) -> usize {
        self.states.len() - 1
    }

    fn state(&self, t: usize) -> BimanualState {
        self.states[t.min(self.last())]
    }
}

impl SubtaskPolicy for Replay {
    fn gaze(&mut self, _: &StereoImage) -> Result<Gaze, PolicyError> {
        self.calls += 1;
        Ok(self.gazes[self.tick()])
    }

    fn action_type(&mut self, _: &StereoImage) -> Result<ActionType, PolicyError> {
        Ok(match self.labels[self.tick()] {
            ActionTypeLabel::Local => ActionType::Local,
            ActionTypeLabel::Global | ActionTypeLabel::Unlabelled => ActionType::Global,
        })
    }

    fn global(&mut self, _: &PolicyInput<'_>) -> Result<PolicyOutput, PolicyError> {
        let last = self.last();
        let first = (self.tick() + 1).min(last);
        Ok(PolicyOutput::Trajectory {
            goal: self.state(last),
            states: (first..=last).map(|t| self.state(t)).collect(),
        })
    }

    fn local(&mut self, _: HardToReachCase, input: &PolicyInput<'_>) -> Result<PolicyOutput, PolicyError> {
        let next = self.state(self.tick() + 1);
        Ok(PolicyOutput::Step {
            goal: Some(self.state(self.last())),
            action: Action::between(input.state, &next),
        })
    }

    fn next_step(&mut self, _: &StereoImage) -> Result<bool, PolicyError> {
        Ok(self.tick() >= self.last())
    }

    fn hard_to_reach_case(&mut self, _: &StereoImage) -> Result<HardToReachCase, PolicyError> {
        Ok(self.case)
    }
}

impl PolicyProvider for Replay {
    fn policy(&mut self, subtask: SubtaskId) -> Result<&mut dyn SubtaskPolicy, PolicyError> {
        if subtask == self.subtask {
            Ok(self)
        } else {
            Err(PolicyError::new(
                "replay",
                format!("holds a demonstration of {}, not {subtask}", self.subtask),
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_ramp_from_the_start_to_the_goal_and_lengths_are_checked() {
        let s = BimanualState::default();
        let n = 5;
        let mut r = Replay::new(
            SubtaskId::GraspBanana,
            vec![s; n],
            vec![Gaze::default(); n],
            vec![ActionTypeLabel::Global; n],
            HardToReachCase::Normal,
        )
        .unwrap();
        r.offset_arm(ArmSide::Left, [0.0, 0.0, 0.004], 0.1);
        assert_eq!(r.states[0], s);
        assert!((r.states[4].left.pose.position_m[2] - 0.004).abs() < 1e-7);
        assert!((r.states[2].left.pose.position_m[2] - 0.002).abs() < 1e-7);
        assert!((r.states[4].left.pose.euler_rad[2] - 0.1).abs() < 1e-6);
        assert_eq!(r.states[4].right, s.right);
        assert!(
            Replay::new(
                SubtaskId::PickUp,
                vec![s; 3],
                vec![Gaze::default(); 2],
                vec![ActionTypeLabel::Global; 3],
                HardToReachCase::Normal
            )
            .is_none()
        );
        assert!(r.policy(SubtaskId::PickUp).is_err());
    }
}
