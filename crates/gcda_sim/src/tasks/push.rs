//! Push* (hand-crafted, between GraspNeck and PeelNeck): the right hand, closed on the banana's
//! neck, pushes it 30 mm to the left.
//!
//! The paper: "a pre-defined behavior that pushes the banana's neck 30 mm to the left between
//! GraspNeck and PeelNeck was adopted to prevent the banana from tilting". [`push_step`] is that
//! behaviour for the simulator's expert chain, tick by tick: from the right hand's *executed* pose,
//! [`PUSH_OFFSET_M`] / [`PUSH_TICKS`] (10 mm in world `-x` per 5 Hz tick, three ticks) along the
//! arc about the left grip point, the hand turning with the banana (`gcda_types::push`), the
//! left hand holding. It is what the runtime's `gcda_runtime::sequencer::PushConfig` default does
//! (`Command::Delta` of the same step per tick, from the executed state); keep the constants
//! equal. No `(Banana, Push)` setup is provided: in the independent start states the left grip is
//! a rigid joint, which a push would fight instead of turning the banana in the hand as the real
//! gripper lets it (from PeelNeck's start, seeds 0-5, the push bends the hinged neck open every
//! time); the consecutive run loosens the grip for the push (`super::consecutive`).
//! PeelNeck's start state places the push's outcome directly ([`super::peel_neck`]): the banana
//! turned in the left grip (about the grip point, `push_turn`) so that the right hand's grip point
//! on the neck sits 30 mm further in `-x`, the right hand closed on it.
//!
//! Push* is not scored (score 0); its operator looks at the neck's middle.

use super::banana::{GRIP_DEPTH_M, neck_centre};
use super::motion::hold;
use super::{Expert, ExpertCommand, NoExpert, Subtask, TaskConfig, TaskSetup, unsupported};
use crate::error::SimError;
use crate::world::{ArmTarget, World};
use gcda_types::{ArmSide, Bimanual, SubtaskId, TaskId};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// Push* in the table of subtasks: no setup (see the module doc), not scored.
pub(crate) struct Push;

impl Subtask for Push {
    fn setup(&self, _seed: u64, _cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
        Err(unsupported(TaskId::Banana, SubtaskId::Push))
    }

    /// The neck's middle.
    fn look_point(&self, world: &World) -> Option<Vector> {
        neck_centre(world)
    }

    fn score(&self, _world: &World) -> f32 {
        0.0
    }

    /// From the world as GraspNeck left it: [`push_step`] for [`PUSH_TICKS`] ticks.
    fn consecutive_expert(&self, world: &World, _rng: &mut ChaCha8Rng) -> Result<Box<dyn Expert>, NoExpert> {
        Ok(Box::new(PushExpert {
            k: 0,
            left: hold(world, ArmSide::Left),
        }))
    }
}

/// Push*'s total displacement of the right hand, world frame, metres: 30 mm to the robot's left.
pub const PUSH_OFFSET_M: [f32; 3] = [-0.03, 0.0, 0.0];
/// Ticks over which Push* spreads its displacement.
pub const PUSH_TICKS: usize = 3;

/// How far inside the left pads Push* turns the banana about, along the left tool axis, metres
/// (the grip point of the start states that put a banana in the left hand).
pub const PUSH_GRIP_DEPTH_M: f32 = GRIP_DEPTH_M;

/// One tick of Push*: the right hand's executed pose moved [`PUSH_OFFSET_M`] / [`PUSH_TICKS`] along
/// the arc about the left grip point ([`gcda_types::push::push_pose`], as the runtime's Push*
/// does), the gripper as it is (closed on the neck); the left hand at `left`.
pub fn push_step(world: &World, left: ArmTarget) -> Bimanual<ArmTarget> {
    let mut right = hold(world, ArmSide::Right);
    let pivot = gcda_types::push::grip_point(&world.tool_pose(ArmSide::Left), PUSH_GRIP_DEPTH_M);
    let step = PUSH_OFFSET_M.map(|d| d / PUSH_TICKS as f32);
    right.pose = gcda_types::push::push_pose(&right.pose, pivot, step);
    Bimanual::new(left, right)
}

/// Push*'s outcome as a turn of the banana in the left grip: the axis and angle of the rotation
/// about `pivot` (the left grip point) that moves `grasp` (the right hand's grip point on the
/// neck) by [`PUSH_OFFSET_M`]'s length along its direction. The axis is `r x d` (`r = grasp -
/// pivot`, `d` the offset), so the point moves in the plane of `r` and `d`; the angle is solved
/// by a few Newton steps from the small-angle guess `|d| / |r x d^|` (being a turn, it also
/// moves the point a few millimetres along `r`'s normal in that plane, up or down).
pub(crate) fn push_turn(pivot: Vector, grasp: Vector) -> (Vector, f32) {
    let r = grasp - pivot;
    let d = Vector::from_array(PUSH_OFFSET_M);
    let dir = d.normalize_or(-Vector::X);
    let axis = r.cross(d).normalize_or(Vector::Y);
    let mut angle = (d.length() / r.cross(dir).length().max(1e-3)).clamp(-1.0, 1.0);
    for _ in 0..6 {
        let rr = Rotation::from_axis_angle(axis, angle) * r;
        let f = (rr - r).dot(dir) - d.length();
        let df = axis.cross(rr).dot(dir);
        if df.abs() < 1e-6 {
            break;
        }
        angle = (angle - f / df).clamp(-1.0, 1.0);
    }
    (axis, angle)
}

/// Push* as an expert of the consecutive run: [`push_step`] for [`PUSH_TICKS`] ticks, the left
/// hand holding; the operator looks at the neck.
struct PushExpert {
    k: usize,
    left: ArmTarget,
}

impl Expert for PushExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let look = neck_centre(world).unwrap_or(Vector::ZERO);
        let done = self.k >= PUSH_TICKS;
        self.k += 1;
        let targets = if done {
            Bimanual::new(self.left, hold(world, ArmSide::Right))
        } else {
            push_step(world, self.left)
        };
        ExpertCommand {
            targets,
            look_at_m: look,
            done,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The turn moves the grasp point 30 mm to the left for grasp points 10-20 cm above the
    /// grip, leaning either way; being a turn, it also moves it up or down (up to 14 mm for a
    /// banana leaning 0.5 rad to the right) and, for a point off the `x`-`z` plane, by up to
    /// 2 mm along `y`.
    #[test]
    fn push_turn_moves_the_grasp_point_thirty_millimetres_left() {
        let pivot = Vector::new(-0.07, 0.05, 0.12);
        for (dx, dy, dz) in [
            (0.0, 0.0, 0.15),
            (0.04, -0.02, 0.12),
            (-0.03, 0.03, 0.18),
            (0.06, 0.0, 0.1),
        ] {
            let grasp = pivot + Vector::new(dx, dy, dz);
            let (axis, angle) = push_turn(pivot, grasp);
            let moved = crate::tasks::motion::rotate_about(
                Pose::from_parts(grasp, Rotation::IDENTITY),
                pivot,
                axis,
                angle,
            );
            let d = moved.translation - grasp;
            let want = Vector::from_array(PUSH_OFFSET_M);
            assert!((d.x - want.x).abs() < 1e-4, "{d:?}");
            assert!(d.y.abs() < 0.002 && d.z.abs() < 0.015, "{d:?}");
        }
    }
}
