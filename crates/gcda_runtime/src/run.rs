//! The control loop: observe, decide, command, wait for the next 5 Hz tick.
//!
//! Robot faults end the subtask with the robot told to hold (best effort: a robot that stopped
//! answering may not hear it) and the fault in the outcome; an unreachable target is a safety hold
//! for that tick, not the end of the run.

use crate::controller::{Status, SubtaskController, TickReport};
use crate::policy::SubtaskPolicy;
use crate::safety::SafetyEvent;
use gcda_types::{CONTROL_HZ, Clock, Command, Robot, RobotError};
use serde::Serialize;
use std::time::Duration;

/// The record of one subtask run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubtaskRun {
    /// Every tick, in order.
    pub ticks: Vec<TickReport>,
    /// How it ended.
    pub status: Status,
}

/// Runs `controller` on `robot` until its status is final.
pub fn run_subtask(
    robot: &mut dyn Robot,
    clock: &mut dyn Clock,
    controller: &mut SubtaskController,
    policy: &mut dyn SubtaskPolicy,
) -> SubtaskRun {
    let period = Duration::from_secs_f32(1.0 / CONTROL_HZ);
    let mut deadline = clock.now();
    let mut ticks = Vec::new();
    loop {
        let obs = match robot.observe() {
            Ok(o) => o,
            Err(e) => return abort(robot, ticks, "observe", e),
        };
        let mut decision = controller.decide(&obs, policy);
        match robot.command(&decision.command) {
            Ok(()) => {}
            Err(RobotError::Unreachable { arm, reason }) => {
                // No IK solution: the robot did not move; hold and report.
                decision.report.safety_events.push(SafetyEvent::RobotRejected {
                    reason: format!("{arm}: {reason}"),
                });
                if let Err(e) = robot.command(&Command::Hold) {
                    ticks.push(decision.report);
                    return abort(robot, ticks, "hold", e);
                }
                decision.report.command = Command::Hold;
            }
            Err(e) => {
                ticks.push(decision.report);
                return abort(robot, ticks, "command", e);
            }
        }
        let status = decision.report.status.clone();
        ticks.push(decision.report);
        if status.is_final() {
            return SubtaskRun { ticks, status };
        }
        deadline += period;
        clock.sleep_until(deadline);
    }
}

fn abort(robot: &mut dyn Robot, ticks: Vec<TickReport>, stage: &str, err: RobotError) -> SubtaskRun {
    tracing::warn!(%err, stage, "robot fault: holding and stopping the subtask");
    let hold = robot.command(&Command::Hold).err();
    let reason = match hold {
        None => format!("robot {stage} failed: {err}; robot told to hold"),
        Some(h) => format!("robot {stage} failed: {err}; hold command also failed: {h}"),
    };
    SubtaskRun {
        ticks,
        status: Status::Aborted { reason },
    }
}
