//! The safety filter that runs after every policy output, before anything reaches the robot.
//!
//! In order: a NaN/Inf anywhere (policy output or measured state) -> hold still and report; the
//! target is clamped into the arm's workspace box; the step from the current state is limited in
//! translation (norm) and rotation (per Euler axis); the gripper command is clamped to its range.
//! Every change is reported as a [`SafetyEvent`]. Limits are SI units in [`SafetyConfig`].

use gcda_types::{Action, ArmAction, ArmSide, ArmState, Bimanual, BimanualState, Command};
use serde::{Deserialize, Serialize};

/// An axis-aligned box in the world frame that an arm's tool-centre point must stay in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WorkspaceBox {
    /// Lower corner, metres.
    pub min_m: [f32; 3],
    /// Upper corner, metres.
    pub max_m: [f32; 3],
}

/// Limits of the safety filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SafetyConfig {
    /// Per-arm workspace. Default: the simulator bench's reachable work volume above the table
    /// (table top z = 0; 1 cm below it is allowed so fingertips can slide under a thin coin).
    pub workspace: Bimanual<WorkspaceBox>,
    /// Largest end-effector translation per 5 Hz tick, metres. Default 0.16 m (0.8 m/s, under the
    /// UR5's 1 m/s tool speed): the simulator's demonstrations move up to 0.136 m in one tick during
    /// the global approach (GraspNeck and PickCoin, measured over 280 episodes), and a lower limit
    /// clipped every fast step of a planned trajectory, so the arm fell behind its plan.
    pub max_step_translation_m: f32,
    /// Largest change of each Euler angle per tick, radians. Default 0.3 rad (1.5 rad/s).
    pub max_step_rotation_rad: f32,
    /// Allowed gripper command range `[min, max]` (0 open, 1 closed).
    pub gripper_range: [f32; 2],
    /// After this many consecutive held ticks (NaN outputs, dead sensors, unreachable targets),
    /// the controller gives up on the subtask and reports it aborted.
    pub max_consecutive_holds: usize,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        let arm = WorkspaceBox {
            min_m: [-0.75, -0.45, -0.01],
            max_m: [0.75, 0.55, 0.70],
        };
        Self {
            workspace: Bimanual::new(arm, arm),
            max_step_translation_m: 0.16,
            max_step_rotation_rad: 0.3,
            gripper_range: [0.0, 1.0],
            max_consecutive_holds: 5,
        }
    }
}

/// A gripper command outside its range by at most this much (of a 0-1 range) is clamped without a
/// [`SafetyEvent`]: a closed gripper that a network's gripper delta keeps closing, or an open one
/// it regresses to -2e-6, saturates on every tick, and an event per tick would bury the ones that
/// matter (measured: PickCoin's trials reported 124-273 events each, every one a clamp of under
/// 0.07). A larger overshoot (a command of 1.7) is still reported.
pub const GRIPPER_REPORT_TOLERANCE: f32 = 0.1;

/// One intervention of the safety filter.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum SafetyEvent {
    /// A non-finite value: the robot holds still.
    NonFinite {
        /// Where it was (`command`, `state`, `gaze`).
        source: &'static str,
    },
    /// The target was outside the workspace box and was clamped onto it.
    WorkspaceClamped {
        /// Which arm.
        arm: ArmSide,
        /// Axis 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// The requested coordinate, metres.
        requested_m: f32,
        /// The bound it was clamped to, metres.
        bound_m: f32,
    },
    /// The translation of one tick was longer than the limit and was shortened.
    TranslationLimited {
        /// Which arm.
        arm: ArmSide,
        /// Requested step length, metres.
        requested_m: f32,
        /// The limit, metres.
        limit_m: f32,
    },
    /// An Euler-angle step was larger than the limit and was clamped.
    RotationLimited {
        /// Which arm.
        arm: ArmSide,
        /// Axis 0 = roll, 1 = pitch, 2 = yaw.
        axis: usize,
        /// Requested change, radians.
        requested_rad: f32,
        /// The limit, radians.
        limit_rad: f32,
    },
    /// The gripper command was outside its range by more than [`GRIPPER_REPORT_TOLERANCE`] and
    /// was clamped (a smaller overshoot is clamped without an event).
    GripperClamped {
        /// Which arm.
        arm: ArmSide,
        /// The requested command.
        requested: f32,
        /// The bound it was clamped to.
        bound: f32,
    },
    /// The robot refused the command (e.g. no IK solution): it holds.
    RobotRejected {
        /// The robot's reason.
        reason: String,
    },
    /// A sensor gave unusable data (e.g. an all-zero camera frame): the robot holds.
    SensorFault {
        /// What was wrong.
        what: String,
    },
}

impl SafetyEvent {
    /// Whether the event turned the command into a hold.
    pub fn is_hold(&self) -> bool {
        matches!(
            self,
            SafetyEvent::NonFinite { .. }
                | SafetyEvent::RobotRejected { .. }
                | SafetyEvent::SensorFault { .. }
        )
    }
}

/// Applies a [`SafetyConfig`] to commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyFilter {
    /// The limits.
    pub config: SafetyConfig,
}

impl SafetyFilter {
    /// A filter with these limits.
    pub fn new(config: SafetyConfig) -> Self {
        Self { config }
    }

    /// The safe version of `command` given the measured `current` state, and what was changed.
    pub fn filter(&self, current: &BimanualState, command: &Command) -> (Command, Vec<SafetyEvent>) {
        let mut events = Vec::new();
        if !current.encode().iter().all(|v| v.is_finite()) {
            events.push(SafetyEvent::NonFinite { source: "state" });
            return (Command::Hold, events);
        }
        let target = match command {
            Command::Hold => return (Command::Hold, events),
            Command::PoseTarget(s) => {
                if !all_finite_state(s) {
                    events.push(SafetyEvent::NonFinite { source: "command" });
                    return (Command::Hold, events);
                }
                *s
            }
            Command::Delta(a) => {
                if !a.encode().iter().all(|v| v.is_finite()) {
                    events.push(SafetyEvent::NonFinite { source: "command" });
                    return (Command::Hold, events);
                }
                current.apply(a)
            }
        };
        let safe =
            Bimanual::from_fn(|side| self.filter_arm(side, current.get(side), target.get(side), &mut events));
        let out = match command {
            Command::Delta(_) => Command::Delta(Action::between(current, &safe)),
            _ => Command::PoseTarget(safe),
        };
        (out, events)
    }

    fn filter_arm(
        &self,
        arm: ArmSide,
        current: &ArmState,
        target: &ArmState,
        events: &mut Vec<SafetyEvent>,
    ) -> ArmState {
        let c = &self.config;
        let bx = c.workspace.get(arm);
        let mut t = *target;
        for axis in 0..3 {
            let v = t.pose.position_m[axis];
            let clamped = v.clamp(bx.min_m[axis], bx.max_m[axis]);
            if clamped != v {
                events.push(SafetyEvent::WorkspaceClamped {
                    arm,
                    axis,
                    requested_m: v,
                    bound_m: clamped,
                });
                t.pose.position_m[axis] = clamped;
            }
        }
        let mut step = ArmAction::between(current, &t);
        let norm = step.translation_norm_m();
        if norm > c.max_step_translation_m {
            let k = c.max_step_translation_m / norm;
            step.delta_position_m = step.delta_position_m.map(|d| d * k);
            events.push(SafetyEvent::TranslationLimited {
                arm,
                requested_m: norm,
                limit_m: c.max_step_translation_m,
            });
        }
        for axis in 0..3 {
            let d = step.delta_euler_rad[axis];
            let lim = c.max_step_rotation_rad;
            if d.abs() > lim {
                step.delta_euler_rad[axis] = d.clamp(-lim, lim);
                events.push(SafetyEvent::RotationLimited {
                    arm,
                    axis,
                    requested_rad: d,
                    limit_rad: lim,
                });
            }
        }
        let mut out = current.apply(&step);
        let g = out.gripper;
        let gc = g.clamp(c.gripper_range[0], c.gripper_range[1]);
        // Clamped always; reported only past the tolerance (saturation is not an event).
        if (gc - g).abs() > GRIPPER_REPORT_TOLERANCE {
            events.push(SafetyEvent::GripperClamped {
                arm,
                requested: g,
                bound: gc,
            });
        }
        out.gripper = gc;
        out
    }
}

fn all_finite_state(s: &BimanualState) -> bool {
    s.iter().all(|(_, a)| {
        a.pose
            .position_m
            .iter()
            .chain(&a.pose.euler_rad)
            .chain(std::iter::once(&a.gripper))
            .all(|v| v.is_finite())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use gcda_types::ArmPose;

    fn state_at(x: f32) -> BimanualState {
        let arm = ArmState {
            pose: ArmPose {
                position_m: [x, 0.1, 0.2],
                euler_rad: [3.1, 0.0, 0.0],
            },
            gripper: 0.2,
        };
        Bimanual::new(arm, arm)
    }

    #[test]
    fn nan_holds_and_reports() {
        let f = SafetyFilter::new(SafetyConfig::default());
        let mut a = Action::default();
        a.right.delta_position_m[1] = f32::NAN;
        let (cmd, ev) = f.filter(&state_at(0.0), &Command::Delta(a));
        assert_eq!(cmd, Command::Hold);
        assert!(matches!(ev[..], [SafetyEvent::NonFinite { source: "command" }]));
        let mut s = state_at(0.0);
        s.left.gripper = f32::INFINITY;
        let (cmd, ev) = f.filter(&s, &Command::PoseTarget(state_at(0.0)));
        assert_eq!(cmd, Command::Hold);
        assert!(ev[0].is_hold());
    }

    #[test]
    fn small_safe_commands_pass_unchanged() {
        let f = SafetyFilter::new(SafetyConfig::default());
        let mut a = Action::default();
        a.left.delta_position_m = [0.01, -0.01, 0.0];
        a.left.delta_euler_rad = [0.1, 0.0, 0.0]; // crosses the +-pi seam from 3.1
        let (cmd, ev) = f.filter(&state_at(0.0), &Command::Delta(a));
        assert!(ev.is_empty(), "{ev:?}");
        let Command::Delta(out) = cmd else {
            panic!("kind changed")
        };
        for (x, y) in out.encode().iter().zip(a.encode()) {
            assert!((x - y).abs() < 1e-5);
        }
    }

    #[test]
    fn big_steps_are_limited_and_boxes_clamped() {
        let config = SafetyConfig::default();
        let limit = config.max_step_translation_m;
        let f = SafetyFilter::new(config);
        let mut target = state_at(0.0);
        target.right.pose.position_m = [0.3, 0.1, 0.2]; // 0.3 m away
        target.right.pose.euler_rad[2] = 1.0;
        target.left.pose.position_m[2] = -0.5; // below the table
        target.left.gripper = 1.7;
        let (cmd, ev) = f.filter(&state_at(0.0), &Command::PoseTarget(target));
        let Command::PoseTarget(out) = cmd else {
            panic!("kind changed")
        };
        assert!((out.right.pose.position_m[0] - limit).abs() < 1e-5);
        assert!((out.right.pose.euler_rad[2] - 0.3).abs() < 1e-5);
        assert!(out.left.pose.position_m[2] >= 0.2 - limit - 1e-5);
        assert_eq!(out.left.gripper, 1.0);
        let kinds: Vec<_> = ev
            .iter()
            .map(|e| serde_json::to_value(e).unwrap()["kind"].clone())
            .collect();
        for k in [
            "workspace_clamped",
            "translation_limited",
            "rotation_limited",
            "gripper_clamped",
        ] {
            assert!(kinds.iter().any(|v| v == k), "{k} missing in {kinds:?}");
        }
    }

    #[test]
    fn a_saturated_gripper_is_clamped_without_an_event() {
        let f = SafetyFilter::new(SafetyConfig::default());
        for (g, want) in [(1.05_f32, 1.0_f32), (-2e-6, 0.0)] {
            let mut target = state_at(0.0);
            target.right.gripper = g;
            let (cmd, ev) = f.filter(&state_at(0.0), &Command::PoseTarget(target));
            let Command::PoseTarget(out) = cmd else {
                panic!("kind changed")
            };
            assert_eq!(out.right.gripper, want);
            assert!(ev.is_empty(), "{g}: {ev:?}");
        }
    }
}
