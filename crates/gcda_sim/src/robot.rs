//! The simulator behind [`gcda_types::Robot`], so the runtime drives it without importing sim
//! internals.
//!
//! `observe` renders the raw stereo image at the preset's raw resolution (the runtime resizes
//! and crops, as on the real robot); `command` executes one 5 Hz tick. `PoseTarget` moves to an
//! absolute state, `Delta` applies an action to the current executed state, `Hold` re-commands
//! the current executed state.

use crate::error::SimError;
use crate::render::{RenderOptions, render_raw};
use crate::world::{ArmTarget, World};
use gcda_types::{ArmSide, Bimanual, Command, Observation, RgbImage, Robot, RobotError, StereoImage};
use std::cell::RefCell;
use std::rc::Rc;

/// A simulated robot.
pub struct SimRobot {
    /// The world it acts in (scoring and inspection read it).
    pub world: World,
    /// Renderer options of `observe`.
    pub render: RenderOptions,
    /// `false`: `observe` serves a flat grey image of the raw size instead of a render, for
    /// policies that never look at pixels (demonstration replays, `gcda bench tolerance`), at a
    /// fraction of the cost.
    pub images: bool,
}

impl SimRobot {
    /// Wraps a world.
    pub fn new(world: World) -> Self {
        Self {
            world,
            render: RenderOptions::default(),
            images: true,
        }
    }

    /// Wraps a world; `observe` renders nothing (see [`SimRobot::images`]).
    pub fn blind(world: World) -> Self {
        Self {
            images: false,
            ..Self::new(world)
        }
    }
}

/// A [`SimRobot`] shared between the control loop, which holds it as its [`Robot`], and a scorer
/// that reads the world while the loop runs (the runtime's `run_task` calls `on_subtask_end` there).
#[derive(Clone)]
pub struct SharedSim(pub Rc<RefCell<SimRobot>>);

impl SharedSim {
    /// Shares `robot`.
    pub fn new(robot: SimRobot) -> Self {
        Self(Rc::new(RefCell::new(robot)))
    }
}

impl Robot for SharedSim {
    fn observe(&mut self) -> Result<Observation, RobotError> {
        self.0.borrow_mut().observe()
    }
    fn command(&mut self, command: &Command) -> Result<(), RobotError> {
        self.0.borrow_mut().command(command)
    }
}

fn grey(w: u32, h: u32) -> RgbImage {
    let mut image = RgbImage::black(w, h);
    image.data.fill(128);
    image
}

fn to_robot_error(e: SimError) -> RobotError {
    match e {
        SimError::Unreachable { arm, reason } => RobotError::Unreachable {
            arm: arm.name(),
            reason,
        },
        // Refused like an unreachable pose: nothing moved, the runtime holds and reports.
        SimError::TooFast { arm, .. } => RobotError::Unreachable {
            arm: arm.name(),
            reason: e.to_string(),
        },
        other => RobotError::Fault(other.to_string()),
    }
}

impl Robot for SimRobot {
    fn observe(&mut self) -> Result<Observation, RobotError> {
        let raw_images = if self.images {
            render_raw(&self.world.physics, &self.world.rig, &self.render)
        } else {
            let raw = self.world.rig.eyes.left.resolution;
            StereoImage::new(grey(raw.width, raw.height), grey(raw.width, raw.height))
        };
        Ok(Observation {
            timestamp_secs: self.world.time_secs(),
            raw_images,
            state: self.world.state(),
            force_torque: self.world.force_torque(),
        })
    }

    fn command(&mut self, command: &Command) -> Result<(), RobotError> {
        let now = self.world.state();
        let target = match command {
            Command::PoseTarget(s) => *s,
            Command::Delta(a) => now.apply(a),
            Command::Hold => now,
        };
        let targets = Bimanual::from_fn(|side: ArmSide| ArmTarget::from(*target.get(side)));
        self.world.step_tick(&targets).map_err(to_robot_error)
    }
}
