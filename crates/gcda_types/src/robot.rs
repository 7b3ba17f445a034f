//! Where the simulator and a real robot meet: the [`Robot`] and [`Clock`] traits.
//!
//! The runtime (Algorithm 1) only ever talks to a `dyn Robot` and reads time from a `dyn Clock`,
//! so a UR5 driver plugs into exactly the place the simulator does. Time never comes from
//! `Instant::now()` inside policy code (determinism, as copper-rs does it).

use crate::sensors::Observation;
use crate::state::{Action, BimanualState};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// One command to the robot for the current control tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "target", rename_all = "snake_case")]
pub enum Command {
    /// Move both end-effectors (and grippers) to an absolute target state (global action).
    PoseTarget(BimanualState),
    /// Move by a relative action from the current state (local action).
    Delta(Action),
    /// Stay where you are (safety hold).
    Hold,
}

/// Errors a robot can report.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RobotError {
    /// The robot did not answer within its deadline.
    #[error("robot timed out after {waited_ms} ms")]
    Timeout {
        /// How long the caller waited, milliseconds.
        waited_ms: u64,
    },
    /// The target pose has no inverse-kinematics solution within joint limits.
    #[error("{arm} arm: target unreachable: {reason}")]
    Unreachable {
        /// Which arm (`left` / `right`).
        arm: &'static str,
        /// Why (distance out of reach, joint limit, ...).
        reason: String,
    },
    /// The connection or the hardware failed.
    #[error("robot fault: {0}")]
    Fault(String),
}

/// A dual-arm robot with a stereo camera and a right-wrist F/T sensor.
pub trait Robot {
    /// Reads the camera, the kinematic state and the F/T sensor for this tick.
    fn observe(&mut self) -> Result<Observation, RobotError>;

    /// Executes one command and advances to the next control tick (1 / [`crate::CONTROL_HZ`] s).
    fn command(&mut self, command: &Command) -> Result<(), RobotError>;
}

/// A source of time for the control loop.
pub trait Clock {
    /// Time elapsed since the clock started.
    fn now(&self) -> Duration;
    /// Waits until `deadline` (measured from the clock's start); returns at once if it has passed.
    fn sleep_until(&mut self, deadline: Duration);
}

/// Wall-clock time, for a real robot.
#[derive(Debug, Clone)]
pub struct SystemClock {
    start: Instant,
}

impl SystemClock {
    /// A clock starting now.
    pub fn new() -> Self {
        Self {
            start: Instant::now(),
        }
    }
}

impl Default for SystemClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for SystemClock {
    fn now(&self) -> Duration {
        self.start.elapsed()
    }
    fn sleep_until(&mut self, deadline: Duration) {
        let now = self.now();
        if deadline > now {
            std::thread::sleep(deadline - now);
        }
    }
}

/// A clock that only moves when told to: simulation and tests, fully deterministic.
#[derive(Debug, Clone, Default)]
pub struct ManualClock {
    now: Duration,
}

impl ManualClock {
    /// Moves the clock forward.
    pub fn advance(&mut self, by: Duration) {
        self.now += by;
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        self.now
    }
    fn sleep_until(&mut self, deadline: Duration) {
        if deadline > self.now {
            self.now = deadline;
        }
    }
}
