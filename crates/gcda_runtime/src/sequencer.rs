//! Subtask sequencing for a whole task (paper, "Consecutive banana peeling"): each learned subtask
//! runs its own [`SubtaskController`] with its own networks; the hand-crafted Push* moves the right
//! hand 30 mm to the left; the next subtask starts when the current one ends by its end condition.
//!
//! A subtask that ends normally or runs out of ticks hands over to the next one, as in the paper's
//! consecutive runs, where a later subtask is attempted even after an earlier one scored low. A
//! subtask aborted by a fault (NaN outputs, dead sensors, robot errors) stops the task with the
//! robot holding.

use crate::controller::{ControllerConfig, EndReason, Status, SubtaskController, TickReport};
use crate::error::PolicyError;
use crate::policy::SubtaskPolicy;
use crate::safety::{SafetyEvent, SafetyFilter};
use gcda_types::{
    Action, ArmAction, ArmSide, ArmState, Command, NetworkType, Observation, SubtaskId, TaskId,
};
use serde::{Deserialize, Serialize};

/// Gives the runtime the networks of each learned subtask (every subtask has its own; the paper
/// shares no parameters between subtasks).
pub trait PolicyProvider {
    /// The policy of `subtask`.
    fn policy(&mut self, subtask: SubtaskId) -> Result<&mut dyn SubtaskPolicy, PolicyError>;
}

/// The hand-crafted Push* between GraspNeck and PeelNeck: `ticks` steps of `offset_m / ticks`,
/// each from the executed state, on the arc about the other hand's grip ([`gcda_types::push`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PushConfig {
    /// Which hand pushes (the right hand, which holds the neck).
    pub arm: ArmSide,
    /// Total displacement, world frame, metres. Default 30 mm to the robot's left, which is `-x` in
    /// the simulator bench's frame (arms at x = -0.35 m (left) and +0.35 m (right)).
    pub offset_m: [f32; 3],
    /// Ticks over which the push is spread (default 3: 10 mm per tick at 5 Hz).
    pub ticks: usize,
    /// `Some(d)`: the hand moves on the arc about the left hand's grip point, `d` metres inside the
    /// pads along the left tool axis, turning with the banana as it turns in the left grip
    /// ([`gcda_types::push`]); `None`: a straight shift, the hand's orientation kept. Default
    /// `Some(0.015)` (paper-silent: the paper's push is "30 mm to the left"; a straight shift
    /// levers the fingers against the neck as the banana turns, which crushed the pulp in 11 of
    /// 42 simulated pushes).
    pub pivot_depth_m: Option<f32>,
}

impl Default for PushConfig {
    fn default() -> Self {
        Self {
            arm: ArmSide::Right,
            offset_m: [-0.03, 0.0, 0.0],
            ticks: 3,
            pivot_depth_m: Some(0.015),
        }
    }
}

/// How one subtask of a task run ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubtaskResult {
    /// Which subtask.
    pub subtask: SubtaskId,
    /// Its final status.
    pub status: Status,
    /// Ticks it took.
    pub ticks: usize,
}

/// The output of one tick of a task.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskDecision {
    /// The subtask that produced this tick's command (`None` once the task is over).
    pub subtask: Option<SubtaskId>,
    /// The safe command.
    pub command: Command,
    /// The learned controller's report, if a learned subtask ran this tick.
    pub report: Option<TickReport>,
    /// Set on the tick a subtask ended.
    pub ended: Option<SubtaskResult>,
    /// True once every subtask has run or the task was stopped.
    pub task_finished: bool,
}

enum Phase {
    Learned(Box<SubtaskController>),
    Push { done: usize },
    Finished,
}

/// Runs a task's subtasks in order.
pub struct TaskController {
    subtasks: Vec<SubtaskId>,
    index: usize,
    phase: Phase,
    ticks_in_subtask: usize,
    config: ControllerConfig,
    push: PushConfig,
    results: Vec<SubtaskResult>,
}

impl TaskController {
    /// All subtasks of `task`, from the first.
    pub fn new(task: TaskId, config: ControllerConfig, push: PushConfig) -> Self {
        Self::with_subtasks(task.spec().subtasks.to_vec(), config, push)
    }

    /// An explicit subtask sequence (e.g. one subtask, for independent evaluation).
    pub fn with_subtasks(subtasks: Vec<SubtaskId>, config: ControllerConfig, push: PushConfig) -> Self {
        let mut me = Self {
            subtasks,
            index: 0,
            phase: Phase::Finished,
            ticks_in_subtask: 0,
            config,
            push,
            results: Vec::new(),
        };
        me.enter(0);
        me
    }

    /// The subtask running now.
    pub fn current(&self) -> Option<SubtaskId> {
        match self.phase {
            Phase::Finished => None,
            _ => self.subtasks.get(self.index).copied(),
        }
    }

    /// Results of the subtasks that have ended, in order.
    pub fn results(&self) -> &[SubtaskResult] {
        &self.results
    }

    /// Jumps to `subtask` (operator or client override). Unknown subtasks are ignored with `false`.
    pub fn jump_to(&mut self, subtask: SubtaskId) -> bool {
        match self.subtasks.iter().position(|s| *s == subtask) {
            Some(i) => {
                self.enter(i);
                true
            }
            None => false,
        }
    }

    /// Ends the learned subtask running now as done for `reason` (a success detector outside the
    /// policy, [`EndReason::SuccessDetected`]) and moves on to the next subtask; `None` (nothing
    /// changes) when none runs or Push* does.
    pub fn end_current(&mut self, reason: EndReason) -> Option<SubtaskResult> {
        let subtask = self.current()?;
        if !matches!(self.phase, Phase::Learned(_)) {
            return None;
        }
        Some(self.finish(subtask, Status::Done { reason }))
    }

    /// Records how the subtask running now ended and moves on: to the next subtask, or, after an
    /// abort, to the end of the task.
    fn finish(&mut self, subtask: SubtaskId, status: Status) -> SubtaskResult {
        let aborted = matches!(status, Status::Aborted { .. });
        let result = SubtaskResult {
            subtask,
            status,
            ticks: self.ticks_in_subtask,
        };
        self.results.push(result.clone());
        if aborted {
            self.phase = Phase::Finished;
        } else {
            self.enter(self.index + 1);
        }
        result
    }

    /// Whether every subtask has run or the task was stopped.
    pub fn is_finished(&self) -> bool {
        matches!(self.phase, Phase::Finished)
    }

    fn enter(&mut self, index: usize) {
        self.index = index;
        self.ticks_in_subtask = 0;
        self.phase = match self.subtasks.get(index) {
            None => Phase::Finished,
            Some(id) if id.spec().network_type == NetworkType::HandCrafted => Phase::Push { done: 0 },
            Some(id) => Phase::Learned(Box::new(SubtaskController::new(id.spec(), self.config))),
        };
    }

    /// One tick.
    pub fn decide(&mut self, obs: &Observation, provider: &mut dyn PolicyProvider) -> TaskDecision {
        let Some(subtask) = self.current() else {
            return TaskDecision {
                subtask: None,
                command: Command::Hold,
                report: None,
                ended: None,
                task_finished: true,
            };
        };
        self.ticks_in_subtask += 1;
        let (command, report, status) = match &mut self.phase {
            Phase::Learned(ctl) => match provider.policy(subtask) {
                Ok(policy) => {
                    let d = ctl.decide(obs, policy);
                    let status = d.report.status.clone();
                    (d.command, Some(d.report), status)
                }
                Err(e) => (
                    Command::Hold,
                    None,
                    Status::Aborted {
                        reason: format!("no policy for {subtask}: {e}"),
                    },
                ),
            },
            Phase::Push { done } => {
                let n = self.push.ticks.max(1);
                let step = self.push.offset_m.map(|v| v / n as f32);
                let mut a = Action::default();
                match self.push.pivot_depth_m {
                    Some(depth) => {
                        let holder = obs.state.get(self.push.arm.other());
                        let pivot = gcda_types::push::grip_point(&holder.pose, depth);
                        let hand = obs.state.get(self.push.arm);
                        let to = ArmState {
                            pose: gcda_types::push::push_pose(&hand.pose, pivot, step),
                            ..*hand
                        };
                        *a.get_mut(self.push.arm) = ArmAction::between(hand, &to);
                    }
                    None => a.get_mut(self.push.arm).delta_position_m = step,
                }
                let (cmd, events) =
                    SafetyFilter::new(self.config.safety).filter(&obs.state, &Command::Delta(a));
                *done += 1;
                let status = if events.iter().any(SafetyEvent::is_hold) {
                    Status::Aborted {
                        reason: format!("push held by the safety filter: {events:?}"),
                    }
                } else if *done >= n {
                    Status::Done {
                        reason: EndReason::HandCrafted,
                    }
                } else {
                    Status::Running
                };
                (cmd, None, status)
            }
            Phase::Finished => (Command::Hold, None, Status::Running),
        };
        let ended = status.is_final().then(|| self.finish(subtask, status));
        let task_finished = self.is_finished();
        TaskDecision {
            subtask: Some(subtask),
            command,
            report,
            ended,
            task_finished,
        }
    }
}
