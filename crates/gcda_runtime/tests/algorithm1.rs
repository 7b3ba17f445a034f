//! Algorithm 1 end to end against a kinematic point robot and scripted networks: the latch, the
//! end conditions, and the fault paths (NaN output, dead camera, robot that stops answering,
//! unreachable target) all end in a held, reported state.

use gcda_runtime::testing::{PointRobot, Scripted};
use gcda_runtime::{
    ControllerConfig, EndReason, IdleArm, PolicyError, SafetyEvent, Status, SubtaskController, SubtaskPolicy,
    run_subtask,
};
use gcda_types::{ActionType, Command, ManualClock, SubtaskId, VisionPreset};

fn run(id: SubtaskId, robot: &mut PointRobot, policy: &mut Scripted) -> gcda_runtime::SubtaskRun {
    let mut ctl = SubtaskController::new(id.spec(), ControllerConfig::for_preset(VisionPreset::SIM));
    run_subtask(robot, &mut ManualClock::default(), &mut ctl, policy)
}

#[test]
fn grasp_neck_goes_global_then_local_and_ends_when_the_gripper_closes() {
    let mut robot = PointRobot::new(-0.2);
    let mut policy = Scripted::new(0.1, &robot.seen);
    let out = run(SubtaskId::GraspNeck, &mut robot, &mut policy);
    assert_eq!(
        out.status,
        Status::Done {
            reason: EndReason::GripperClosed
        },
        "{:#?}",
        out.ticks.last()
    );
    // One trajectory was enough to reach the fovea boundary: predicted once, executed step by step.
    assert_eq!(policy.global_calls, 1);
    let first_local = out
        .ticks
        .iter()
        .position(|t| t.action_type == ActionType::Local)
        .unwrap();
    assert!(
        out.ticks[..first_local]
            .iter()
            .all(|t| matches!(t.command, Command::PoseTarget(_)))
    );
    assert!(
        out.ticks[first_local..]
            .iter()
            .all(|t| t.action_type == ActionType::Local)
    );
    // Latched: the ATC is not consulted after the switch.
    assert_eq!(policy.atc_calls, first_local + 1);
    assert!((robot.state.right.pose.position_m[0] - 0.1).abs() < 0.003);
    assert!(robot.state.right.gripper >= 0.99);
}

#[test]
fn pick_coin_ends_only_after_the_closed_gripper_has_lifted() {
    // Closing alone is not the end of a pick: a policy that never lifts times out.
    let mut robot = PointRobot::new(-0.2);
    let mut policy = Scripted::new(0.1, &robot.seen);
    let out = run(SubtaskId::PickCoin, &mut robot, &mut policy);
    assert_eq!(out.status, Status::TimedOut);
    assert!(robot.state.right.gripper >= 0.99);

    let mut robot = PointRobot::new(-0.2);
    let z0 = robot.state.right.pose.position_m[2];
    let mut policy = Scripted::new(0.1, &robot.seen);
    policy.lift_per_tick_m = 0.01;
    let out = run(SubtaskId::PickCoin, &mut robot, &mut policy);
    assert_eq!(
        out.status,
        Status::Done {
            reason: EndReason::Lifted
        }
    );
    let rise = robot.state.right.pose.position_m[2] - z0;
    assert!((0.03..0.045).contains(&rise), "rose {rise} m");
}

#[test]
fn reach_right_ends_on_the_next_step_classifier() {
    let mut robot = PointRobot::new(-0.1);
    let mut policy = Scripted::new(0.05, &robot.seen);
    let out = run(SubtaskId::ReachRight, &mut robot, &mut policy);
    assert_eq!(
        out.status,
        Status::Done {
            reason: EndReason::NextStep
        }
    );
    assert!((robot.state.right.pose.position_m[0] - 0.05).abs() < 0.002);
}

#[test]
fn peel_right_goes_local_then_global_and_ends_with_the_trajectory() {
    let mut robot = PointRobot::new(0.0);
    let mut policy = Scripted::new(0.0, &robot.seen);
    policy.local_first = true;
    let out = run(SubtaskId::PeelRight, &mut robot, &mut policy);
    assert_eq!(
        out.status,
        Status::Done {
            reason: EndReason::TrajectoryEnd
        }
    );
    assert_eq!(out.ticks[0].action_type, ActionType::Local);
    assert_eq!(policy.global_calls, 1);
    assert!(
        (robot.state.right.pose.position_m[2] - 0.3).abs() < 1e-4,
        "{:?}",
        robot.state.right
    );
}

#[test]
fn nan_output_never_reaches_the_robot() {
    let mut robot = PointRobot::new(0.0);
    let start = robot.state;
    let mut policy = Scripted::new(0.0, &robot.seen);
    policy.local_nan = true;
    policy.local_within_m = 1.0; // local at once
    let out = run(SubtaskId::GraspNeck, &mut robot, &mut policy);
    assert!(matches!(out.status, Status::Aborted { .. }), "{:?}", out.status);
    assert!(robot.commands.iter().all(|c| *c == Command::Hold));
    assert_eq!(robot.state, start);
    assert!(out.ticks.iter().all(|t| {
        t.safety_events
            .contains(&SafetyEvent::NonFinite { source: "command" })
    }));
}

#[test]
fn blank_camera_holds_and_reports() {
    let mut robot = PointRobot::new(0.0);
    robot.blank_camera = true;
    let mut policy = Scripted::new(0.1, &robot.seen);
    let out = run(SubtaskId::GraspNeck, &mut robot, &mut policy);
    assert!(matches!(out.status, Status::Aborted { .. }));
    assert!(robot.commands.iter().all(|c| *c == Command::Hold));
    assert!(matches!(
        out.ticks[0].safety_events[0],
        SafetyEvent::SensorFault { .. }
    ));
}

#[test]
fn robot_that_stops_answering_ends_held_and_reported() {
    let mut robot = PointRobot::new(-0.2);
    robot.stop_answering_after = Some(3);
    let mut policy = Scripted::new(0.1, &robot.seen);
    let out = run(SubtaskId::GraspNeck, &mut robot, &mut policy);
    let Status::Aborted { reason } = &out.status else {
        panic!("{:?}", out.status)
    };
    assert!(reason.contains("timed out"), "{reason}");
    assert_eq!(out.ticks.len(), 3);
    assert_eq!(robot.commands.last(), Some(&Command::Hold));
}

#[test]
fn unreachable_target_is_a_reported_hold() {
    let mut robot = PointRobot::new(-0.2);
    robot.unreachable_x_above = Some(-0.15);
    let mut policy = Scripted::new(0.1, &robot.seen);
    let out = run(SubtaskId::GraspNeck, &mut robot, &mut policy);
    assert!(out.ticks.iter().any(|t| {
        t.safety_events
            .iter()
            .any(|e| matches!(e, SafetyEvent::RobotRejected { .. }))
    }));
    assert!(robot.state.right.pose.position_m[0] <= -0.15);
    assert!(out.status.is_final());
}

struct Provider {
    grasp: Scripted,
    peel: Scripted,
}

impl gcda_runtime::PolicyProvider for Provider {
    fn policy(&mut self, subtask: SubtaskId) -> Result<&mut dyn SubtaskPolicy, PolicyError> {
        match subtask {
            SubtaskId::GraspNeck => Ok(&mut self.grasp),
            SubtaskId::PeelNeck => Ok(&mut self.peel),
            other => Err(PolicyError::new("provider", format!("no model for {other}"))),
        }
    }
}

/// GraspNeck, Push* and PeelNeck on the point robot with scripted networks (PeelNeck local first).
fn grasp_push_peel() -> (PointRobot, Provider, gcda_runtime::TaskController) {
    let robot = PointRobot::new(-0.2);
    let mut peel = Scripted::new(0.0, &robot.seen);
    peel.local_first = true;
    let provider = Provider {
        grasp: Scripted::new(0.1, &robot.seen),
        peel,
    };
    let task = gcda_runtime::TaskController::with_subtasks(
        vec![SubtaskId::GraspNeck, SubtaskId::Push, SubtaskId::PeelNeck],
        ControllerConfig::for_preset(VisionPreset::SIM),
        gcda_runtime::PushConfig::default(),
    );
    (robot, provider, task)
}

/// A success detector outside the policy ends the learned subtask it judges done after that
/// tick's command, as the scorer of a trial would; Push* is never asked about, and the run stops
/// on the tick the last subtask is detected, with no extra tick.
#[test]
fn a_success_detector_ends_learned_subtasks_where_it_says_so() {
    let (mut robot, mut provider, mut task) = grasp_push_peel();
    let mut asked = Vec::new();
    let mut detect = |s: SubtaskId| {
        asked.push(s);
        asked.iter().filter(|x| **x == s).count() == 2
    };
    let mut ended = Vec::new();
    let run = gcda_runtime::run_task_detected(
        &mut robot,
        &mut ManualClock::default(),
        &mut task,
        &mut provider,
        &mut detect,
        &mut |r| ended.push((r.subtask, r.ticks, r.status.clone())),
    );
    assert!(run.robot_fault.is_none());
    let detected = Status::Done {
        reason: EndReason::SuccessDetected,
    };
    let pushed = Status::Done {
        reason: EndReason::HandCrafted,
    };
    assert_eq!(
        ended,
        vec![
            (SubtaskId::GraspNeck, 2, detected.clone()),
            (SubtaskId::Push, 3, pushed),
            (SubtaskId::PeelNeck, 2, detected),
        ]
    );
    assert_eq!(
        asked,
        [
            SubtaskId::GraspNeck,
            SubtaskId::GraspNeck,
            SubtaskId::PeelNeck,
            SubtaskId::PeelNeck
        ]
    );
    assert_eq!(run.ticks.len(), 2 + 3 + 2, "no tick after the last detection");
    assert!(task.current().is_none());
}

#[test]
fn grasp_neck_push_peel_neck_run_in_sequence() {
    let (mut robot, mut provider, mut task) = grasp_push_peel();
    let mut ended = Vec::new();
    let run = gcda_runtime::run_task(
        &mut robot,
        &mut ManualClock::default(),
        &mut task,
        &mut provider,
        &mut |r| ended.push(r.subtask),
    );
    assert!(run.robot_fault.is_none());
    let statuses: Vec<_> = run
        .results
        .iter()
        .map(|r| (r.subtask, r.status.clone()))
        .collect();
    assert_eq!(
        statuses,
        vec![
            (
                SubtaskId::GraspNeck,
                Status::Done {
                    reason: EndReason::GripperClosed
                }
            ),
            (
                SubtaskId::Push,
                Status::Done {
                    reason: EndReason::HandCrafted
                }
            ),
            (
                SubtaskId::PeelNeck,
                Status::Done {
                    reason: EndReason::TrajectoryEnd
                }
            ),
        ]
    );
    assert_eq!(
        ended,
        vec![SubtaskId::GraspNeck, SubtaskId::Push, SubtaskId::PeelNeck]
    );
    // Push moved the right hand 30 mm to the left (-x) over three ticks.
    let push_ticks: Vec<_> = run
        .ticks
        .iter()
        .filter(|t| t.subtask == Some(SubtaskId::Push))
        .collect();
    assert_eq!(push_ticks.len(), 3);
    let moved: f32 = push_ticks
        .iter()
        .map(|t| match &t.command {
            Command::Delta(a) => a.right.delta_position_m[0],
            other => panic!("push sent {other:?}"),
        })
        .sum();
    assert!((moved + 0.03).abs() < 1e-6, "{moved}");
    assert!(task.current().is_none());
}

/// A robot that counts the commands it was sent.
struct Counting {
    inner: PointRobot,
    sent: std::rc::Rc<std::cell::Cell<usize>>,
}

impl gcda_types::Robot for Counting {
    fn observe(&mut self) -> Result<gcda_types::Observation, gcda_types::RobotError> {
        self.inner.observe()
    }
    fn command(&mut self, command: &Command) -> Result<(), gcda_types::RobotError> {
        self.sent.set(self.sent.get() + 1);
        self.inner.command(command)
    }
}

/// The scorer in `on_subtask_end` must see the world after the subtask's last command (for a
/// trajectory-end subtask that command is the predicted goal): each subtask is reported once the
/// robot has received every command of its ticks, and before the next subtask's first.
#[test]
fn a_subtask_is_reported_after_its_last_command_was_sent() {
    let inner = PointRobot::new(-0.2);
    let mut peel = Scripted::new(0.0, &inner.seen);
    peel.local_first = true;
    let mut provider = Provider {
        grasp: Scripted::new(0.1, &inner.seen),
        peel,
    };
    let sent = std::rc::Rc::new(std::cell::Cell::new(0));
    let mut robot = Counting {
        inner,
        sent: std::rc::Rc::clone(&sent),
    };
    let mut task = gcda_runtime::TaskController::with_subtasks(
        vec![SubtaskId::GraspNeck, SubtaskId::Push, SubtaskId::PeelNeck],
        ControllerConfig::for_preset(VisionPreset::SIM),
        gcda_runtime::PushConfig::default(),
    );
    let mut seen_at_end = Vec::new();
    let run = gcda_runtime::run_task(
        &mut robot,
        &mut ManualClock::default(),
        &mut task,
        &mut provider,
        &mut |_| seen_at_end.push(sent.get()),
    );
    let mut cumulative = 0;
    let expected: Vec<usize> = run
        .results
        .iter()
        .map(|r| {
            cumulative += r.ticks;
            cumulative
        })
        .collect();
    assert_eq!(seen_at_end, expected);
    assert_eq!(sent.get(), run.ticks.len());
}

#[test]
fn a_held_idle_arm_stays_where_the_subtask_found_it() {
    // GraspNeck names the right arm; the scripted networks also move the left arm 5 mm per
    // planned state and local step. Followed, the left hand wanders; held, it stays, and the
    // right arm's work is unchanged.
    let run_with = |idle_arm| {
        let mut robot = PointRobot::new(-0.2);
        let start = robot.state.left;
        let mut policy = Scripted::new(0.1, &robot.seen);
        policy.left_drift_m = 0.005;
        let config = ControllerConfig {
            idle_arm,
            ..ControllerConfig::for_preset(VisionPreset::SIM)
        };
        let mut ctl = SubtaskController::new(SubtaskId::GraspNeck.spec(), config);
        let out = run_subtask(&mut robot, &mut ManualClock::default(), &mut ctl, &mut policy);
        assert_eq!(
            out.status,
            Status::Done {
                reason: EndReason::GripperClosed
            }
        );
        assert!((robot.state.right.pose.position_m[0] - 0.1).abs() < 0.003);
        let moved = robot.state.left.pose.position_m[1] - start.pose.position_m[1];
        let goal_moved = out
            .ticks
            .iter()
            .filter_map(|t| t.predicted_goal)
            .map(|g| (g.left.pose.position_m[1] - start.pose.position_m[1]).abs())
            .fold(0.0f32, f32::max);
        (moved, goal_moved)
    };
    let (followed, followed_goal) = run_with(IdleArm::Follow);
    assert!(followed > 0.02, "the left hand moved {followed} m");
    assert!(followed_goal > 0.004, "{followed_goal}");
    let (held, held_goal) = run_with(IdleArm::Hold);
    assert!(held.abs() < 1e-6, "the held left hand moved {held} m");
    assert!(held_goal < 1e-6, "{held_goal}");
}

#[test]
fn a_stalled_close_times_out_unless_the_controller_commits_to_the_grasp() {
    // The scripted local network closes the right gripper only to 0.8, short of GraspNeck's
    // closed threshold (0.9): followed as it is, the subtask never ends; with `close_at` 0.7 the
    // command is sent fully closed and the subtask ends on the closed gripper.
    let run_with = |close_at| {
        let mut robot = PointRobot::new(-0.2);
        let mut policy = Scripted::new(0.1, &robot.seen);
        policy.close_to = 0.8;
        let config = ControllerConfig {
            close_at,
            max_steps: 60,
            ..ControllerConfig::for_preset(VisionPreset::SIM)
        };
        let mut ctl = SubtaskController::new(SubtaskId::GraspNeck.spec(), config);
        let out = run_subtask(&mut robot, &mut ManualClock::default(), &mut ctl, &mut policy);
        (out.status, robot.state.right.gripper)
    };
    let (status, gripper) = run_with(None);
    assert_eq!(status, Status::TimedOut);
    assert!((gripper - 0.8).abs() < 1e-4, "{gripper}");
    let (status, gripper) = run_with(Some(0.7));
    assert_eq!(
        status,
        Status::Done {
            reason: EndReason::GripperClosed
        }
    );
    assert_eq!(gripper, 1.0);
    // A threshold above the stalled command changes nothing.
    assert_eq!(run_with(Some(0.85)).0, Status::TimedOut);
}
