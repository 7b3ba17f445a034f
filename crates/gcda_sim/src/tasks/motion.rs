//! How the scripted experts move a hand: poses, the minimum-jerk approach that is every expert's
//! global motion, the closed-gripper pull of the peeling experts, the phases of a reach-and-grasp
//! expert, and holding still.
//!
//! The experts move like a teleoperator: a smooth minimum-jerk approach whose duration, via point
//! and time warp vary per episode (`random_approach`), then closed-loop corrections in small
//! clamped steps (`clamp_norm`).

use crate::world::{ArmTarget, World};
use gcda_types::{ArmPose, ArmSide, ArmState};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use std::ops::Range;

/// Tool pointing straight down (`roll = pi`) with yaw `yaw_rad`.
pub fn tool_down(position_m: [f32; 3], yaw_rad: f32) -> ArmPose {
    ArmPose {
        position_m,
        euler_rad: [std::f32::consts::PI, 0.0, yaw_rad],
    }
}

/// An open hand, tool down, at a position drawn uniformly in the box `x` x `y` x `z` with a yaw
/// drawn from `yaw_rad` (four draws, in that order).
pub(crate) fn hand_down_in(
    rng: &mut ChaCha8Rng,
    x: Range<f32>,
    y: Range<f32>,
    z: Range<f32>,
    yaw_rad: Range<f32>,
) -> ArmState {
    ArmState {
        pose: tool_down(
            [rng.random_range(x), rng.random_range(y), rng.random_range(z)],
            rng.random_range(yaw_rad),
        ),
        gripper: 0.0,
    }
}

/// The gcda pose of a rapier position and rotation.
pub fn pose_of(p: Vector, r: Rotation) -> ArmPose {
    let m = Matrix::from_quat(r);
    let rot = [
        [m.x_axis.x, m.y_axis.x, m.z_axis.x],
        [m.x_axis.y, m.y_axis.y, m.z_axis.y],
        [m.x_axis.z, m.y_axis.z, m.z_axis.z],
    ];
    ArmPose::from_rotation_matrix(p.into(), &rot)
}

/// Minimum-jerk time scaling `10 t^3 - 15 t^4 + 6 t^5`.
pub fn min_jerk(t: f32) -> f32 {
    let t = t.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// Rotation by `angle` about `axis` through `pivot`, applied to `pose`.
pub(crate) fn rotate_about(pose: Pose, pivot: Vector, axis: Vector, angle: f32) -> Pose {
    let r = Rotation::from_axis_angle(axis, angle);
    Pose::from_parts(pivot + r * (pose.translation - pivot), r * pose.rotation)
}

/// `v` shortened to length `max` if it is longer.
pub(crate) fn clamp_norm(v: Vector, max: f32) -> Vector {
    let n = v.length();
    if n > max && n > 0.0 { v * (max / n) } else { v }
}

/// A uniform draw from `(-e, e)`, or 0 for `e <= 0` (an operator who aims exactly; the draw of
/// an empty range would panic).
pub(crate) fn symmetric(rng: &mut ChaCha8Rng, e: f32) -> f32 {
    if e > 0.0 { rng.random_range(-e..e) } else { 0.0 }
}

/// A smooth approach: minimum-jerk from `start` to `goal` over `ticks`, bowed through a via
/// offset, with the gripper pre-shaped on the way.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Approach {
    pub start: Pose,
    pub goal: Pose,
    pub via_m: Vector,
    pub ticks: usize,
    /// Time-warp exponent: < 1 starts fast and lands slowly, > 1 the opposite.
    pub warp: f32,
    pub gripper_from: f32,
    pub gripper_to: f32,
}

impl Approach {
    /// A straight leg: no via bow, no time warp, the gripper held at `gripper`.
    pub fn straight(start: Pose, goal: Pose, ticks: usize, gripper: f32) -> Approach {
        Approach {
            start,
            goal,
            via_m: Vector::ZERO,
            ticks,
            warp: 1.0,
            gripper_from: gripper,
            gripper_to: gripper,
        }
    }

    /// Tick `k` of the approach: its target, with `phase` moved on to the next tick's (the last
    /// approach tick hands over to the closed-loop `Local(0)`).
    pub fn advance(&self, k: usize, phase: &mut Phase) -> ArmTarget {
        let (pose, gripper) = self.at(k);
        *phase = if k + 1 >= self.ticks {
            Phase::Local(0)
        } else {
            Phase::Approach(k + 1)
        };
        ArmTarget { pose, gripper }
    }

    /// The pose and gripper command of tick `k`.
    pub fn at(&self, k: usize) -> (ArmPose, f32) {
        let tau = ((k + 1) as f32 / self.ticks as f32)
            .clamp(0.0, 1.0)
            .powf(self.warp);
        let s = min_jerk(tau);
        let p = self.start.translation.lerp(self.goal.translation, s)
            + self.via_m * (std::f32::consts::PI * tau).sin();
        let r = self.start.rotation.slerp(self.goal.rotation, s);
        (
            pose_of(p, r),
            self.gripper_from + (self.gripper_to - self.gripper_from) * s,
        )
    }
}

/// A pull with the gripper closed in two straight minimum-jerk legs, out from the surface and
/// then along the peel: the global phase of the PeelNeck, PeelRight and PeelLeft experts.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ClosedPull {
    out: Approach,
    along: Approach,
}

impl ClosedPull {
    /// From `start` to `mid` over `out_ticks`, then to `goal` over `along_ticks`.
    pub fn new(start: Pose, mid: Pose, goal: Pose, out_ticks: usize, along_ticks: usize) -> Self {
        Self {
            out: Approach::straight(start, mid, out_ticks, 1.0),
            along: Approach::straight(mid, goal, along_ticks, 1.0),
        }
    }

    /// Tick `k` of the pull: its target and whether it is the last tick.
    pub fn step(&self, k: usize) -> (ArmTarget, bool) {
        let (pose, gripper) = if k < self.out.ticks {
            self.out.at(k)
        } else {
            self.along.at(k - self.out.ticks)
        };
        (
            ArmTarget { pose, gripper },
            k + 1 >= self.out.ticks + self.along.ticks,
        )
    }
}

/// The phases of a reach-and-grasp expert, with the tick within the phase.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Phase {
    /// The global approach ([`Approach`]).
    Approach(usize),
    /// The closed-loop last inch.
    Local(usize),
    /// Closing the gripper.
    Close(usize),
    /// Lifting (PickCoin) or pulling (Peel*).
    Lift(usize),
    /// The demonstration is over.
    Done,
}

/// The mean turn of the hand per tick in an approach, radians (see [`random_approach`]).
const MEAN_TURN_RAD_PER_TICK: f32 = 0.2;

/// An approach from `start` to `goal` as a person makes it: 5-14 ticks at 4-7 cm per tick (more
/// for a long turn of the hand), bowed sideways up to 4 cm and up to 4 cm up, time-warped, the
/// gripper going from `gripper_from` to `gripper_to`.
pub(crate) fn random_approach(
    rng: &mut ChaCha8Rng,
    start: Pose,
    goal: Pose,
    gripper_from: f32,
    gripper_to: f32,
) -> Approach {
    let dist = (goal.translation - start.translation).length();
    // A person turns the hand at most ~0.2 rad per tick on average (~60 deg/s; the minimum-jerk
    // peak is ~2x that, well inside the UR5's 0.63 rad per tick): a long turn takes more ticks.
    let turn = start.rotation.angle_between(goal.rotation);
    let turn_ticks = (turn / MEAN_TURN_RAD_PER_TICK).ceil() as usize;
    let ticks = ((dist / rng.random_range(0.04..0.07)).round() as usize)
        .clamp(5, 14)
        .max(turn_ticks);
    let dir = (goal.translation - start.translation).normalize_or(Vector::X);
    let side = dir.cross(Vector::Z).normalize_or(Vector::Y);
    let via = side * rng.random_range(-0.04..0.04) + Vector::Z * rng.random_range(0.0..0.04);
    Approach {
        start,
        goal,
        via_m: via,
        ticks,
        warp: rng.random_range(0.8..1.25),
        gripper_from,
        gripper_to,
    }
}

/// `target` with the gripper commanded closed: the hand closing where it is.
pub(crate) fn closing(target: ArmTarget) -> ArmTarget {
    ArmTarget {
        gripper: 1.0,
        ..target
    }
}

/// Arm `side` holding still: its executed pose and its gripper as they are.
pub(crate) fn hold(world: &World, side: ArmSide) -> ArmTarget {
    ArmTarget {
        pose: world.tool_pose(side),
        gripper: world.state().get(side).gripper,
    }
}
