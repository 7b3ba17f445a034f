//! [`SubtaskController`]: Algorithm 1 for one subtask, one 5 Hz tick at a time.
//!
//! Each tick (Algorithm 1): raw stereo image -> global image -> gaze predictor -> foveated crop at
//! the predicted gaze -> ATC (through the [`ActionTypeLatch`]). Global: the global-action network
//! predicts the goal and the whole trajectory once, which is then executed one state per tick while
//! the latch says global. Local: one reactive action per tick from the local-action network (chosen
//! by the hard-to-reach case classifier where the subtask has one). Every command passes the
//! [`SafetyFilter`].
//!
//! How a subtask ends ([`EndCondition`], paper "Transition between subtasks"): trajectory end for
//! Global and Peel* subtasks, gripper closed for GraspNeck, gripper closed and lifted for PickCoin,
//! the NSC for Reach*.
//!
//! Choices where the paper is silent, and why:
//! - A trajectory that runs out while a G->L subtask is still global is re-planned from the current
//!   state (the robot must not stop short of the fovea boundary because one plan was short).
//! - A reactive (`Step`) global network in a subtask that ends on trajectory end has no trajectory;
//!   its subtask ends when the measured state is within `goal_reached_m` of its predicted goal.
//! - A policy error or too many consecutive safety holds abort the subtask with the robot holding.
//! - [`IdleArm`]: what the arm that Table I does not name does. The paper executes the networks'
//!   output for both arms; [`IdleArm::Hold`] keeps that arm where the subtask found it instead.
//! - [`ControllerConfig::close_at`]: off by default (the paper); set, a gripper command past it is
//!   sent fully closed, so a grasp the network has begun is finished in one tick.
//!
//! The controller is pure: no clock, no I/O. The in-process loop ([`crate::run`]) and a policy
//! server both call [`SubtaskController::decide`], so they produce identical commands.

use crate::error::PolicyError;
use crate::latch::ActionTypeLatch;
use crate::policy::{PolicyInput, PolicyOutput, SubtaskPolicy};
use crate::safety::{SafetyConfig, SafetyEvent, SafetyFilter};
use crate::views::{fovea_view, global_view};
use gcda_types::{
    ActionType, ArmAction, ArmSide, ArmState, BimanualState, Command, EndCondition, Gaze, HardToReachCase,
    NetworkType, Observation, SubtaskSpec, VisionPreset,
};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Runtime settings of one subtask's controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerConfig {
    /// Camera resolutions (raw -> global -> fovea).
    #[serde(skip, default = "default_preset")]
    pub preset: VisionPreset,
    /// Safety limits.
    pub safety: SafetyConfig,
    /// Give up on the subtask after this many ticks (default 150 = 30 s at 5 Hz; the longest
    /// simulated demonstrations are about half that).
    pub max_steps: usize,
    /// The effective arm's gripper state at or above which it counts as closed (0 open, 1 closed).
    /// Default 0.9: demonstrators pre-shape the gripper half-closed (~0.4 in the simulator's
    /// GraspNeck) during the approach, so a lower threshold ends the subtask on the pre-shape; 0.9 is
    /// also where the simulator's scorer calls a gripper closed.
    pub gripper_closed_threshold: f32,
    /// Distance to a reactive global network's predicted goal at which a trajectory-end subtask
    /// counts as finished, metres (both arms).
    pub goal_reached_m: f32,
    /// Rise of the effective hand since its gripper closed that ends a
    /// [`EndCondition::GripperClosedAndLifted`] subtask, metres. Default 0.03: the simulator's
    /// PickCoin demonstrations lift 4.5-7.5 cm after the grip settles, and its scorer wants the
    /// object more than 2 cm above the table.
    #[serde(default = "default_lifted_m")]
    pub lifted_m: f32,
    /// What the arm that the subtask's Table I row does not name as effective does (subtasks that
    /// name one; where both arms act, as in Move, both always follow the networks).
    #[serde(default)]
    pub idle_arm: IdleArm,
    /// Commit to a grasp: a command of the effective arm's gripper at or above this value (a
    /// local step's current command plus its delta, or a planned state) is sent as fully closed
    /// (1.0). `None` (the paper): the networks' command as it is. Our addition, paper-silent: the
    /// demonstrators close in one tick, and a network that has learned the close only partly
    /// commands a gripper that stalls short of closed while the hand drifts on (GraspNeck at 600
    /// demonstrations: ~0.8 for 15-20 ticks, docs/benchmarks.md). No simulated demonstrator
    /// commands more than 0.5 before it closes.
    #[serde(default)]
    pub close_at: Option<f32>,
    /// Consecutive ATC outputs that switch the action type (default 1, the paper: the first
    /// differing output switches and latches; see [`ActionTypeLatch::with_frames`]). With this
    /// camera the in-fovea label can read "local" from the first frames, and GraspNeck's ATC
    /// switches at tick 1-4, so the local network flies almost the whole approach.
    #[serde(default = "one_frame")]
    pub atc_frames: usize,
}

fn one_frame() -> usize {
    1
}

/// What the arm that a subtask does not name as effective does while the subtask runs.
///
/// In every simulated banana subtask the expert moves one arm only (the other stays within
/// 1.1 mm, the actuation noise, over 6-350 episodes per subtask), so the demonstrations teach the
/// networks to predict "stay" for the idle arm, and whatever they predict instead is error: in
/// GraspNeck, PeelNeck, Reach* and Peel* the idle arm holds the banana, so its error moves the
/// target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IdleArm {
    /// Both arms execute the networks' output (the paper).
    #[default]
    Follow,
    /// The idle arm holds the pose and gripper it had at the subtask's first tick; its part of
    /// every planned state, predicted goal and local action is replaced by "stay".
    Hold,
}

impl std::fmt::Display for IdleArm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            IdleArm::Follow => "follow",
            IdleArm::Hold => "hold",
        })
    }
}

impl std::str::FromStr for IdleArm {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "follow" => Ok(IdleArm::Follow),
            "hold" => Ok(IdleArm::Hold),
            other => Err(format!("idle arm `{other}`: expected `follow` or `hold`")),
        }
    }
}

fn default_lifted_m() -> f32 {
    0.03
}

fn default_preset() -> VisionPreset {
    VisionPreset::SIM
}

impl ControllerConfig {
    /// Defaults for a vision preset.
    pub fn for_preset(preset: VisionPreset) -> Self {
        Self {
            preset,
            safety: SafetyConfig::default(),
            max_steps: 150,
            gripper_closed_threshold: 0.9,
            goal_reached_m: 0.01,
            lifted_m: default_lifted_m(),
            idle_arm: IdleArm::default(),
            close_at: None,
            atc_frames: 1,
        }
    }
}

/// Why a subtask ended normally.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// The (global) trajectory has been executed.
    TrajectoryEnd,
    /// The effective gripper closed.
    GripperClosed,
    /// The effective gripper closed and the hand rose with it.
    Lifted,
    /// The next-step classifier fired.
    NextStep,
    /// A reactive global network reached its predicted goal.
    GoalReached,
    /// A hand-crafted behaviour (Push*) finished.
    HandCrafted,
    /// A success detector outside the policy (the paper's operator, who ended a trial once it
    /// succeeded; in simulation the subtask's scorer) judged the subtask done.
    SuccessDetected,
}

/// Where the subtask stands after a tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Status {
    /// Keep going.
    Running,
    /// Finished; the next subtask may start.
    Done {
        /// How it ended.
        reason: EndReason,
    },
    /// Ran out of ticks.
    TimedOut,
    /// Stopped with the robot holding.
    Aborted {
        /// Why.
        reason: String,
    },
}

impl Status {
    /// True unless the subtask is still running.
    pub fn is_final(&self) -> bool {
        !matches!(self, Status::Running)
    }
}

/// What happened in one tick, for logs, recordings and the policy server.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TickReport {
    /// Tick index within the subtask (0-based).
    pub step: usize,
    /// Predicted gaze, raw pixels (`None` if the tick stopped before the gaze predictor).
    pub gaze: Option<Gaze>,
    /// Action type used this tick.
    pub action_type: ActionType,
    /// Whether the latch has switched.
    pub latched: bool,
    /// Hard-to-reach case used by the local network.
    pub case: HardToReachCase,
    /// A plan made this tick (`s_{t+1}..s_T`), if any.
    pub new_plan: Option<Vec<BimanualState>>,
    /// States of the current plan not yet executed after this tick.
    pub plan_remaining: usize,
    /// The current predicted goal `s_T`, if any.
    pub predicted_goal: Option<BimanualState>,
    /// The command sent (after the safety filter).
    pub command: Command,
    /// Safety interventions.
    pub safety_events: Vec<SafetyEvent>,
    /// Status after the tick.
    pub status: Status,
}

/// The output of [`SubtaskController::decide`].
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The safe command for the robot.
    pub command: Command,
    /// The tick's report (contains the command and status too).
    pub report: TickReport,
}

/// Algorithm 1 for one subtask.
#[derive(Debug, Clone)]
pub struct SubtaskController {
    spec: SubtaskSpec,
    config: ControllerConfig,
    filter: SafetyFilter,
    latch: ActionTypeLatch,
    plan: VecDeque<BimanualState>,
    plan_type: Option<ActionType>,
    goal: Option<BimanualState>,
    step: usize,
    consecutive_holds: usize,
    /// Height of the effective hand when its gripper closed (for `GripperClosedAndLifted`).
    closed_at_z: Option<f32>,
    /// The idle arm and the state it holds ([`IdleArm::Hold`]), taken at the first tick.
    held: Option<(ArmSide, ArmState)>,
    status: Status,
}

impl SubtaskController {
    /// A controller at the start of `spec`.
    pub fn new(spec: SubtaskSpec, config: ControllerConfig) -> Self {
        Self {
            spec,
            config,
            filter: SafetyFilter::new(config.safety),
            latch: ActionTypeLatch::with_frames(&spec, config.atc_frames),
            plan: VecDeque::new(),
            plan_type: None,
            goal: None,
            step: 0,
            consecutive_holds: 0,
            closed_at_z: None,
            held: None,
            status: Status::Running,
        }
    }

    /// The subtask being run.
    pub fn spec(&self) -> &SubtaskSpec {
        &self.spec
    }

    /// Status after the last tick.
    pub fn status(&self) -> &Status {
        &self.status
    }

    /// One tick: observation in, safe command out. After a final status every call holds.
    pub fn decide(&mut self, obs: &Observation, policy: &mut dyn SubtaskPolicy) -> Decision {
        let mut report = TickReport {
            step: self.step,
            gaze: None,
            action_type: self.latch.current(),
            latched: self.latch.is_latched(),
            case: HardToReachCase::Normal,
            new_plan: None,
            plan_remaining: self.plan.len(),
            predicted_goal: self.goal,
            command: Command::Hold,
            safety_events: Vec::new(),
            status: self.status.clone(),
        };
        if self.status.is_final() {
            return Decision {
                command: Command::Hold,
                report,
            };
        }
        let raw_command = match self.think(obs, policy, &mut report) {
            Ok(Some(cmd)) => cmd,
            Ok(None) => Command::Hold,
            Err(e) => {
                self.status = Status::Aborted {
                    reason: e.to_string(),
                };
                Command::Hold
            }
        };
        let (command, events) = self.filter.filter(&obs.state, &raw_command);
        report.safety_events.extend(events);
        if report.safety_events.iter().any(SafetyEvent::is_hold) {
            // A held tick drops the plan: it was made from inputs we no longer trust.
            self.plan.clear();
            self.consecutive_holds += 1;
            if self.consecutive_holds >= self.config.safety.max_consecutive_holds && !self.status.is_final() {
                self.status = Status::Aborted {
                    reason: format!("{} consecutive safety holds", self.consecutive_holds),
                };
            }
        } else {
            self.consecutive_holds = 0;
        }
        self.step += 1;
        if !self.status.is_final() && self.step >= self.config.max_steps {
            self.status = Status::TimedOut;
        }
        report.action_type = self.latch.current();
        report.latched = self.latch.is_latched();
        report.plan_remaining = self.plan.len();
        report.predicted_goal = self.goal;
        report.command = command.clone();
        report.status = self.status.clone();
        Decision { command, report }
    }

    /// The policy part of a tick; `Ok(None)` = hold (reason already in the report or status).
    fn think(
        &mut self,
        obs: &Observation,
        policy: &mut dyn SubtaskPolicy,
        report: &mut TickReport,
    ) -> Result<Option<Command>, PolicyError> {
        if obs.raw_images.left.is_all_zero() || obs.raw_images.right.is_all_zero() {
            report.safety_events.push(SafetyEvent::SensorFault {
                what: "camera frame is all zeros".into(),
            });
            return Ok(None);
        }
        if self.spec.end == EndCondition::GripperClosed && self.gripper_closed(&obs.state) {
            self.status = Status::Done {
                reason: EndReason::GripperClosed,
            };
            return Ok(None);
        }
        if self.spec.end == EndCondition::GripperClosedAndLifted {
            if self.gripper_closed(&obs.state) {
                let arm = self.spec.effective_arm.unwrap_or(ArmSide::Right);
                let z = obs.state.get(arm).pose.position_m[2];
                let z0 = *self.closed_at_z.get_or_insert(z);
                if z - z0 >= self.config.lifted_m {
                    self.status = Status::Done {
                        reason: EndReason::Lifted,
                    };
                    return Ok(None);
                }
            } else {
                self.closed_at_z = None;
            }
        }
        if self.held.is_none()
            && self.config.idle_arm == IdleArm::Hold
            && let Some(arm) = self.spec.effective_arm
        {
            self.held = Some((arm.other(), *obs.state.get(arm.other())));
        }
        let preset = self.config.preset;
        let global = global_view(&obs.raw_images, &preset);
        let gaze = policy.gaze(&global)?;
        report.gaze = Some(gaze);
        if !gaze.encode().iter().all(|v| v.is_finite()) {
            report
                .safety_events
                .push(SafetyEvent::NonFinite { source: "gaze" });
            return Ok(None);
        }
        let fovea = fovea_view(&obs.raw_images, &gaze, &preset);
        if self.latch.wants_atc() {
            let before = self.latch.current();
            if self.latch.update(policy.action_type(&fovea)?) != before {
                self.plan.clear();
            }
        }
        let kind = self.latch.current();
        if kind == ActionType::Local && self.spec.needs_nsc && policy.next_step(&fovea)? {
            self.status = Status::Done {
                reason: EndReason::NextStep,
            };
            return Ok(None);
        }
        let input = PolicyInput {
            global: &global,
            fovea: &fovea,
            state: &obs.state,
            gaze: &gaze,
            force_torque: &obs.force_torque,
        };
        if self.plan_type != Some(kind) {
            self.plan.clear();
        }
        if self.plan.is_empty() {
            let out = match kind {
                ActionType::Global => policy.global(&input)?,
                ActionType::Local => {
                    let case = if self.spec.has_hard_to_reach_cases {
                        policy.hard_to_reach_case(&fovea)?
                    } else {
                        HardToReachCase::Normal
                    };
                    report.case = case;
                    policy.local(case, &input)?
                }
            };
            match out {
                PolicyOutput::Trajectory { goal, mut states } => {
                    if states.is_empty() {
                        return Err(PolicyError::new("plan", "trajectory has no states"));
                    }
                    self.goal = Some(self.hold_state(goal));
                    for s in &mut states {
                        *s = self.hold_state(*s);
                    }
                    report.new_plan = Some(states.clone());
                    self.plan = states.into();
                    self.plan_type = Some(kind);
                }
                PolicyOutput::Step { goal, mut action } => {
                    self.goal = goal.map(|g| self.hold_state(g));
                    if let Some((arm, _)) = self.held {
                        *action.get_mut(arm) = ArmAction::default();
                    }
                    if let (Some(at), Some(arm)) = (self.config.close_at, self.spec.effective_arm) {
                        let g = obs.state.get(arm).gripper;
                        let a = action.get_mut(arm);
                        if g + a.delta_gripper >= at {
                            a.delta_gripper = 1.0 - g;
                        }
                    }
                    let goal = self.goal;
                    self.plan_type = None;
                    let reached = goal.is_some_and(|g| within(&obs.state, &g, self.config.goal_reached_m));
                    if kind == ActionType::Global && self.ends_on_trajectory() && reached {
                        self.status = Status::Done {
                            reason: EndReason::GoalReached,
                        };
                        return Ok(None);
                    }
                    return Ok(Some(Command::Delta(action)));
                }
            }
        }
        let Some(mut next) = self.plan.pop_front() else {
            return Ok(None);
        };
        if let (Some(at), Some(arm)) = (self.config.close_at, self.spec.effective_arm) {
            let g = &mut next.get_mut(arm).gripper;
            if *g >= at {
                *g = 1.0;
            }
        }
        if self.plan.is_empty() && kind == ActionType::Global && self.ends_on_trajectory() {
            self.status = Status::Done {
                reason: EndReason::TrajectoryEnd,
            };
        }
        Ok(Some(Command::PoseTarget(next)))
    }

    /// `state` with the idle arm's part replaced by the state it holds ([`IdleArm::Hold`]).
    fn hold_state(&self, mut state: BimanualState) -> BimanualState {
        if let Some((arm, held)) = self.held {
            *state.get_mut(arm) = held;
        }
        state
    }

    /// Whether the global phase is the subtask's last phase and its end is the trajectory's end.
    fn ends_on_trajectory(&self) -> bool {
        self.spec.end == EndCondition::TrajectoryEnd
            && matches!(
                self.spec.network_type,
                NetworkType::Global | NetworkType::LocalToGlobal
            )
    }

    fn gripper_closed(&self, state: &BimanualState) -> bool {
        let arm = self.spec.effective_arm.unwrap_or(ArmSide::Right);
        state.get(arm).gripper >= self.config.gripper_closed_threshold
    }
}

fn within(a: &BimanualState, b: &BimanualState, tol_m: f32) -> bool {
    a.iter().zip(b.iter()).all(|((_, x), (_, y))| {
        let d: f32 = (0..3)
            .map(|k| (x.pose.position_m[k] - y.pose.position_m[k]).powi(2))
            .sum();
        d.sqrt() <= tol_m
    })
}
