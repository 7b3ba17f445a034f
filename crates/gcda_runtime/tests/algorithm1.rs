//! Algorithm 1 end to end against a kinematic point robot and scripted networks: the latch, the
//! end conditions, and the fault paths (NaN output, dead camera, robot that stops answering,
//! unreachable target) all end in a held, reported state.

use gcda_runtime::{
    ControllerConfig, EndReason, PolicyError, PolicyInput, PolicyOutput, SafetyEvent, Status,
    SubtaskController, SubtaskPolicy, run_subtask,
};
use gcda_types::{
    Action, ActionType, ArmPose, ArmState, Bimanual, BimanualState, Command, ForceTorque, Gaze,
    HardToReachCase, ManualClock, Observation, RgbImage, Robot, RobotError, StereoImage, SubtaskId,
    VisionPreset,
};

/// A robot that executes commands exactly and can be told to misbehave.
struct PointRobot {
    state: BimanualState,
    commands: Vec<Command>,
    blank_camera: bool,
    stop_answering_after: Option<usize>,
    unreachable_x_above: Option<f32>,
    observations: usize,
}

impl PointRobot {
    fn new(start_x: f32) -> Self {
        let arm = ArmState {
            pose: ArmPose {
                position_m: [start_x, 0.1, 0.2],
                euler_rad: [3.0, 0.0, 0.5],
            },
            gripper: 0.0,
        };
        Self {
            state: Bimanual::new(arm, arm),
            commands: Vec::new(),
            blank_camera: false,
            stop_answering_after: None,
            unreachable_x_above: None,
            observations: 0,
        }
    }
}

impl Robot for PointRobot {
    fn observe(&mut self) -> Result<Observation, RobotError> {
        self.observations += 1;
        if self.stop_answering_after.is_some_and(|n| self.observations > n) {
            return Err(RobotError::Timeout { waited_ms: 400 });
        }
        let p = VisionPreset::SIM;
        let mut img = RgbImage::black(p.raw.width, p.raw.height);
        if !self.blank_camera {
            img.data.iter_mut().for_each(|b| *b = 90);
        }
        Ok(Observation {
            timestamp_secs: 0.0,
            raw_images: StereoImage::new(img.clone(), img),
            state: self.state,
            force_torque: ForceTorque::default(),
        })
    }

    fn command(&mut self, command: &Command) -> Result<(), RobotError> {
        let next = match command {
            Command::Hold => self.state,
            Command::PoseTarget(s) => *s,
            Command::Delta(a) => self.state.apply(a),
        };
        if self
            .unreachable_x_above
            .is_some_and(|limit| next.right.pose.position_m[0] > limit)
        {
            self.commands.push(command.clone());
            return Err(RobotError::Unreachable {
                arm: "right",
                reason: "outside reach".into(),
            });
        }
        self.commands.push(command.clone());
        self.state = next;
        Ok(())
    }
}

/// Networks that move the right arm to `target_x` along x: global plans stop 4 cm short, local
/// steps close in by at most 1 cm and close the gripper at the target.
struct Scripted {
    target_x: f32,
    /// ATC says local within this distance of the target (the gripper "enters the fovea").
    local_within_m: f32,
    atc_calls: usize,
    global_calls: usize,
    local_nan: bool,
    /// L->G: global once the gripper is closed.
    local_first: bool,
}

impl Scripted {
    fn new(target_x: f32) -> Self {
        Self {
            target_x,
            local_within_m: 0.05,
            atc_calls: 0,
            global_calls: 0,
            local_nan: false,
            local_first: false,
        }
    }
    fn dist(&self, s: &BimanualState) -> f32 {
        self.target_x - s.right.pose.position_m[0]
    }
    fn goal(&self, s: &BimanualState) -> BimanualState {
        let mut g = *s;
        g.right.pose.position_m[0] = self.target_x;
        g
    }
}

thread_local! { static LAST_STATE: std::cell::Cell<Option<BimanualState>> = const { std::cell::Cell::new(None) }; }

impl SubtaskPolicy for Scripted {
    fn gaze(&mut self, global: &StereoImage) -> Result<Gaze, PolicyError> {
        assert_eq!(global.left.width, VisionPreset::SIM.global.width);
        Ok(Gaze {
            left_px: [256.0, 144.0],
            right_px: [250.0, 144.0],
        })
    }
    fn action_type(&mut self, fovea: &StereoImage) -> Result<ActionType, PolicyError> {
        assert_eq!(fovea.left.width, VisionPreset::SIM.fovea.width);
        self.atc_calls += 1;
        let s = LAST_STATE
            .with(|c| c.get())
            .ok_or_else(|| PolicyError::new("atc", "no state"))?;
        Ok(if self.local_first {
            if s.right.gripper >= 0.99 {
                ActionType::Global
            } else {
                ActionType::Local
            }
        } else if self.dist(&s).abs() <= self.local_within_m {
            ActionType::Local
        } else {
            ActionType::Global
        })
    }
    fn global(&mut self, input: &PolicyInput<'_>) -> Result<PolicyOutput, PolicyError> {
        self.global_calls += 1;
        let s = *input.state;
        let mut stop = self.goal(&s);
        if !self.local_first {
            stop.right.pose.position_m[0] -= 0.04; // an open-loop plan that misses the last inch
        } else {
            stop.right.pose.position_m[2] += 0.1; // pull the peel up
        }
        let n = 6;
        let states = (1..=n)
            .map(|k| {
                let f = k as f32 / n as f32;
                let mut x = s;
                for a in 0..3 {
                    x.right.pose.position_m[a] +=
                        f * (stop.right.pose.position_m[a] - s.right.pose.position_m[a]);
                }
                x
            })
            .collect();
        Ok(PolicyOutput::Trajectory { goal: stop, states })
    }
    fn local(&mut self, case: HardToReachCase, input: &PolicyInput<'_>) -> Result<PolicyOutput, PolicyError> {
        assert_eq!(case, HardToReachCase::Normal);
        let mut a = Action::default();
        if self.local_nan {
            a.right.delta_position_m[0] = f32::NAN;
            return Ok(PolicyOutput::Step {
                goal: None,
                action: a,
            });
        }
        let d = self.dist(input.state);
        a.right.delta_position_m[0] = d.clamp(-0.01, 0.01);
        if d.abs() < 0.003 || self.local_first {
            a.right.delta_gripper = 1.0 - input.state.right.gripper;
        }
        Ok(PolicyOutput::Step {
            goal: Some(self.goal(input.state)),
            action: a,
        })
    }
    fn next_step(&mut self, _fovea: &StereoImage) -> Result<bool, PolicyError> {
        let s = LAST_STATE
            .with(|c| c.get())
            .ok_or_else(|| PolicyError::new("nsc", "no state"))?;
        Ok(self.dist(&s).abs() < 0.002)
    }
}

/// Wraps the robot so the scripted ATC/NSC can see the measured state (as a real classifier sees
/// the gripper in the fovea).
struct Recording<'a>(&'a mut PointRobot);
impl Robot for Recording<'_> {
    fn observe(&mut self) -> Result<Observation, RobotError> {
        let o = self.0.observe()?;
        LAST_STATE.with(|c| c.set(Some(o.state)));
        Ok(o)
    }
    fn command(&mut self, c: &Command) -> Result<(), RobotError> {
        self.0.command(c)
    }
}

fn run(id: SubtaskId, robot: &mut PointRobot, policy: &mut Scripted) -> gcda_runtime::SubtaskRun {
    let mut ctl = SubtaskController::new(id.spec(), ControllerConfig::for_preset(VisionPreset::SIM));
    run_subtask(
        &mut Recording(robot),
        &mut ManualClock::default(),
        &mut ctl,
        policy,
    )
}

#[test]
fn grasp_neck_goes_global_then_local_and_ends_when_the_gripper_closes() {
    let mut robot = PointRobot::new(-0.2);
    let mut policy = Scripted::new(0.1);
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
fn reach_right_ends_on_the_next_step_classifier() {
    let mut robot = PointRobot::new(-0.1);
    let mut policy = Scripted::new(0.05);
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
    let mut policy = Scripted::new(0.0);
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
    let mut policy = Scripted::new(0.0);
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
    let mut policy = Scripted::new(0.1);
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
    let mut policy = Scripted::new(0.1);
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
    let mut policy = Scripted::new(0.1);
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

#[test]
fn grasp_neck_push_peel_neck_run_in_sequence() {
    let mut robot = PointRobot::new(-0.2);
    let mut peel = Scripted::new(0.0);
    peel.local_first = true;
    let mut provider = Provider {
        grasp: Scripted::new(0.1),
        peel,
    };
    let cfg = ControllerConfig::for_preset(VisionPreset::SIM);
    let mut task = gcda_runtime::TaskController::with_subtasks(
        vec![SubtaskId::GraspNeck, SubtaskId::Push, SubtaskId::PeelNeck],
        cfg,
        gcda_runtime::PushConfig::default(),
    );
    let mut ended = Vec::new();
    let run = gcda_runtime::run_task(
        &mut Recording(&mut robot),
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
