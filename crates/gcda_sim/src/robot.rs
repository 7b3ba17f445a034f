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
use gcda_types::{ArmSide, Bimanual, Command, Observation, Robot, RobotError};

/// A simulated robot.
pub struct SimRobot {
    /// The world it acts in (scoring and inspection read it).
    pub world: World,
    /// Renderer options of `observe`.
    pub render: RenderOptions,
}

impl SimRobot {
    /// Wraps a world.
    pub fn new(world: World) -> Self {
        Self {
            world,
            render: RenderOptions::default(),
        }
    }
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
        Ok(Observation {
            timestamp_secs: self.world.time_secs(),
            raw_images: render_raw(&self.world.physics, &self.world.rig, &self.render),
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
