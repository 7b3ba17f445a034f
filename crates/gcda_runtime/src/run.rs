//! The control loop: observe, decide, command, wait for the next 5 Hz tick.
//!
//! A subtask's end is reported after the command of its last tick has been sent, so whoever
//! scores the world there (the simulator) sees the last planned state executed — the predicted
//! goal of a trajectory, e.g. GraspBanana's closed gripper — as a demonstrator is scored after its
//! last command.
//!
//! Robot faults end the run with the robot told to hold (best effort: a robot that stopped
//! answering may not hear it) and the fault in the outcome; an unreachable target is a safety hold
//! for that tick, not the end of the run.

use crate::controller::{EndReason, Status, SubtaskController, TickReport};
use crate::policy::SubtaskPolicy;
use crate::safety::SafetyEvent;
use crate::sequencer::{PolicyProvider, SubtaskResult, TaskController, TaskDecision};
use gcda_types::{CONTROL_HZ, Clock, Command, Observation, Robot, RobotError, SubtaskId};
use serde::Serialize;
use std::cell::RefCell;
use std::time::Duration;

/// The record of one subtask run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubtaskRun {
    /// Every tick, in order.
    pub ticks: Vec<TickReport>,
    /// How it ended.
    pub status: Status,
}

/// One tick of a task run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskTick {
    /// The subtask that ran.
    pub subtask: Option<SubtaskId>,
    /// The command sent.
    pub command: Command,
    /// The learned controller's report, if any.
    pub report: Option<TickReport>,
    /// Safety events added by the loop (robot rejections).
    pub loop_events: Vec<SafetyEvent>,
}

/// The record of a task run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskRun {
    /// Every tick.
    pub ticks: Vec<TaskTick>,
    /// Each subtask's end, in order.
    pub results: Vec<SubtaskResult>,
    /// Set when a robot fault stopped the run.
    pub robot_fault: Option<String>,
}

/// Runs `controller` on `robot` until its status is final.
pub fn run_subtask(
    robot: &mut dyn Robot,
    clock: &mut dyn Clock,
    controller: &mut SubtaskController,
    policy: &mut dyn SubtaskPolicy,
) -> SubtaskRun {
    let (ticks, fault) = control_loop(
        robot,
        clock,
        |obs| {
            let d = controller.decide(obs, policy);
            let last = d.report.status.is_final();
            (d.command, last, d.report)
        },
        |report, event| {
            report.safety_events.push(event);
            report.command = Command::Hold;
        },
        |_| false,
    );
    let status = match fault {
        Some(reason) => Status::Aborted { reason },
        None => controller.status().clone(),
    };
    SubtaskRun { ticks, status }
}

/// Runs every subtask of `controller` in order; `on_subtask_end` sees each result once the command
/// of the subtask's last tick has been sent (the simulator scores the world state there, and the
/// next subtask's first observation comes after it).
pub fn run_task(
    robot: &mut dyn Robot,
    clock: &mut dyn Clock,
    controller: &mut TaskController,
    provider: &mut dyn PolicyProvider,
    on_subtask_end: &mut dyn FnMut(&SubtaskResult),
) -> TaskRun {
    run_task_detected(robot, clock, controller, provider, &mut |_| false, on_subtask_end)
}

/// [`run_task`] with a success detector outside the policy: after each tick's command has been
/// sent, `detect(subtask)` is asked whether the learned subtask running now has succeeded; if it
/// has, the subtask ends there as [`EndReason::SuccessDetected`] (the paper's operator ended a
/// trial once it succeeded, whatever the method; in simulation the scorer can play that part,
/// the same for every method) and the next subtask starts. Push* is never asked about.
pub fn run_task_detected(
    robot: &mut dyn Robot,
    clock: &mut dyn Clock,
    controller: &mut TaskController,
    provider: &mut dyn PolicyProvider,
    detect: &mut dyn FnMut(SubtaskId) -> bool,
    on_subtask_end: &mut dyn FnMut(&SubtaskResult),
) -> TaskRun {
    let controller = RefCell::new(controller);
    let (ticks, robot_fault) = control_loop(
        robot,
        clock,
        |obs| {
            let TaskDecision {
                subtask,
                command,
                report,
                ended,
                task_finished,
            } = controller.borrow_mut().decide(obs, provider);
            let tick = TaskTick {
                subtask,
                command: command.clone(),
                report,
                loop_events: Vec::new(),
            };
            (command, task_finished, (tick, ended))
        },
        |(tick, _), event| {
            tick.loop_events.push(event);
            tick.command = Command::Hold;
        },
        |(_, ended)| {
            if let Some(r) = ended {
                on_subtask_end(r);
                return false;
            }
            let mut c = controller.borrow_mut();
            let learned = c.current().filter(|s| !s.spec().is_hand_crafted());
            match learned {
                Some(s) if detect(s) => {
                    if let Some(r) = c.end_current(EndReason::SuccessDetected) {
                        on_subtask_end(&r);
                    }
                    c.is_finished()
                }
                _ => false,
            }
        },
    );
    TaskRun {
        ticks: ticks.into_iter().map(|(tick, _)| tick).collect(),
        results: controller.borrow().results().to_vec(),
        robot_fault,
    }
}

/// The shared loop: `tick` turns an observation into (command, last tick?, record);
/// `rejected` notes on the record that the robot refused the command and held instead; `sent` sees
/// the record once the robot has been commanded (or has failed), before the next observation, and
/// may end the run there (`true`).
fn control_loop<R>(
    robot: &mut dyn Robot,
    clock: &mut dyn Clock,
    mut tick: impl FnMut(&Observation) -> (Command, bool, R),
    mut rejected: impl FnMut(&mut R, SafetyEvent),
    mut sent: impl FnMut(&R) -> bool,
) -> (Vec<R>, Option<String>) {
    let period = Duration::from_secs_f32(1.0 / CONTROL_HZ);
    let mut deadline = clock.now();
    let mut records = Vec::new();
    loop {
        let obs = match robot.observe() {
            Ok(o) => o,
            Err(e) => return (records, Some(abort(robot, "observe", e))),
        };
        let (command, last, mut record) = tick(&obs);
        let fault = match robot.command(&command) {
            Ok(()) => None,
            Err(RobotError::Unreachable { arm, reason }) => {
                // No IK solution: the robot did not move; hold and report.
                rejected(
                    &mut record,
                    SafetyEvent::RobotRejected {
                        reason: format!("{arm}: {reason}"),
                    },
                );
                robot
                    .command(&Command::Hold)
                    .err()
                    .map(|e| abort(robot, "hold", e))
            }
            Err(e) => Some(abort(robot, "command", e)),
        };
        let stop = sent(&record);
        records.push(record);
        if fault.is_some() {
            return (records, fault);
        }
        if last || stop {
            return (records, None);
        }
        deadline += period;
        clock.sleep_until(deadline);
    }
}

fn abort(robot: &mut dyn Robot, stage: &str, err: RobotError) -> String {
    tracing::warn!(%err, stage, "robot fault: holding and stopping");
    match robot.command(&Command::Hold).err() {
        None => format!("robot {stage} failed: {err}; robot told to hold"),
        Some(h) => format!("robot {stage} failed: {err}; hold command also failed: {h}"),
    }
}
