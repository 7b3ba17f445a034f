//! Deterministic stand-ins for tests and examples: a kinematic point robot that executes commands
//! exactly (and can be told to fail in the ways a real robot fails), and scripted "networks" that
//! move the right hand to a target along x — global plans that stop 4 cm short (an open-loop plan
//! that misses the last inch), local steps that close in and close the gripper.

use crate::error::PolicyError;
use crate::policy::{PolicyInput, PolicyOutput, SubtaskPolicy};
use gcda_types::{
    Action, ActionType, ArmPose, ArmState, Bimanual, BimanualState, Command, ForceTorque, Gaze,
    HardToReachCase, Observation, RgbImage, Robot, RobotError, StereoImage, VisionPreset,
};
use std::sync::{Arc, Mutex};

/// The last state a [`PointRobot`] served, shared with [`Scripted`] policies.
#[derive(Debug, Clone, Default)]
pub struct Seen(Arc<Mutex<Option<BimanualState>>>);

impl Seen {
    /// The last observed state.
    pub fn get(&self) -> Option<BimanualState> {
        self.0.lock().ok().and_then(|s| *s)
    }
}

/// A robot that executes commands exactly and can be told to misbehave.
pub struct PointRobot {
    /// The executed state.
    pub state: BimanualState,
    /// Every command received, in order.
    pub commands: Vec<Command>,
    /// Send all-zero camera frames.
    pub blank_camera: bool,
    /// Time out on every observation after this many.
    pub stop_answering_after: Option<usize>,
    /// Refuse (as unreachable) targets with the right hand beyond this x.
    pub unreachable_x_above: Option<f32>,
    /// Observations served so far.
    pub observations: usize,
    /// The last observed state, shared with [`Scripted`] policies (they stand in for classifiers
    /// that see the gripper in the fovea).
    pub seen: Seen,
}

impl PointRobot {
    /// Both hands at x = `start_x`, y = 0.1, z = 0.2 m, gripper open.
    pub fn new(start_x: f32) -> Self {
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
            seen: Seen::default(),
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
        if let Ok(mut s) = self.seen.0.lock() {
            *s = Some(self.state);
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
pub struct Scripted {
    /// Where the right hand must go (x, metres).
    pub target_x: f32,
    /// ATC says local within this distance of the target (the gripper "enters the fovea").
    pub local_within_m: f32,
    /// ATC calls so far.
    pub atc_calls: usize,
    /// Global-network calls so far.
    pub global_calls: usize,
    /// The local network outputs NaN.
    pub local_nan: bool,
    /// L->G: global once the gripper is closed.
    pub local_first: bool,
    /// Local steps raise the hand by this much per tick once the gripper is closed (a pick).
    pub lift_per_tick_m: f32,
    /// Every planned state, goal and local step also moves the left (idle) arm by this much
    /// along y: the prediction error of an arm the subtask does not use.
    pub left_drift_m: f32,
    /// The gripper command local steps close to (1.0: fully; less: a close that stalls short).
    pub close_to: f32,
    /// The robot's last observed state.
    pub seen: Seen,
}

impl Scripted {
    /// A policy for `target_x` that sees `robot`'s state.
    pub fn new(target_x: f32, seen: &Seen) -> Self {
        Self {
            seen: seen.clone(),
            target_x,
            local_within_m: 0.05,
            atc_calls: 0,
            global_calls: 0,
            local_nan: false,
            local_first: false,
            lift_per_tick_m: 0.0,
            left_drift_m: 0.0,
            close_to: 1.0,
        }
    }
    fn dist(&self, s: &BimanualState) -> f32 {
        self.target_x - s.right.pose.position_m[0]
    }
    fn goal(&self, s: &BimanualState) -> BimanualState {
        let mut g = *s;
        g.right.pose.position_m[0] = self.target_x;
        g.left.pose.position_m[1] += self.left_drift_m;
        g
    }
}

impl SubtaskPolicy for Scripted {
    fn gaze(&mut self, global: &StereoImage) -> Result<Gaze, PolicyError> {
        if global.left.width != VisionPreset::SIM.global.width {
            return Err(PolicyError::new(
                "gaze",
                "global image is not at the sim preset's resolution",
            ));
        }
        Ok(Gaze {
            left_px: [256.0, 144.0],
            right_px: [250.0, 144.0],
        })
    }
    fn action_type(&mut self, fovea: &StereoImage) -> Result<ActionType, PolicyError> {
        if fovea.left.width != VisionPreset::SIM.fovea.width {
            return Err(PolicyError::new(
                "atc",
                "fovea is not at the sim preset's resolution",
            ));
        }
        self.atc_calls += 1;
        let s = self
            .seen
            .get()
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
                x.left.pose.position_m[1] += f * self.left_drift_m;
                x
            })
            .collect();
        Ok(PolicyOutput::Trajectory { goal: stop, states })
    }
    fn local(&mut self, case: HardToReachCase, input: &PolicyInput<'_>) -> Result<PolicyOutput, PolicyError> {
        if case != HardToReachCase::Normal {
            return Err(PolicyError::new(
                "local",
                "scripted policy has only the normal case",
            ));
        }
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
        a.left.delta_position_m[1] = self.left_drift_m;
        if d.abs() < 0.003 || self.local_first {
            a.right.delta_gripper = self.close_to - input.state.right.gripper;
        }
        if input.state.right.gripper >= 0.99 {
            a.right.delta_position_m[2] = self.lift_per_tick_m;
        }
        Ok(PolicyOutput::Step {
            goal: Some(self.goal(input.state)),
            action: a,
        })
    }
    fn next_step(&mut self, _fovea: &StereoImage) -> Result<bool, PolicyError> {
        let s = self
            .seen
            .get()
            .ok_or_else(|| PolicyError::new("nsc", "no state"))?;
        Ok(self.dist(&s).abs() < 0.002)
    }
}
