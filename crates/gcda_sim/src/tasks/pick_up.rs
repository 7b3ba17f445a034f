//! PickUp: the left hand picks the banana it grasped on the table up into the pose the later
//! subtasks hold it in (Table I's subtask 2, global only). The scene: [`super::table_banana`].
//!
//! # Start state (the banana grasped as GraspBanana leaves it)
//! Built directly: the left hand at a randomised grasp (20-30 % of the length from the bottom,
//! 2 mm lateral noise, yaw within 0.1 rad of the banana's direction, fingertips 3-6 mm above the
//! cloth), lowered open and closed over five unrecorded ticks.
//!
//! # The expert (global)
//! A straight lift of 6-10 cm over 3-5 ticks, then a minimum-jerk move (6-10 ticks, bowed up to
//! 4 cm) into GraspNeck's held orientation (tool pointing right, fingers closing along `y`) over
//! `PICK_UP_END`, the grip kept closed. The banana turns with the hand by friction alone (no
//! rigid joint): it stands up, neck on top. The operator looks at the banana's middle.
//!
//! # Score (no appendix entry: the paper does not evaluate PickUp, "an intermediate behavior")
//! 1 if both left fingers still hold the banana, its lowest point is at least 2 cm above the
//! table, the neck tip is above the grip, and it is not crushed; else 0.

use super::banana::HeldBananaHand;
use super::motion::{Approach, hold, pose_of, tool_down};
use super::table_banana::{grasp_point, grasp_rot, held_by, table_scene};
use super::teleop::step_limited;
use super::{Expert, ExpertCommand, NoExpert, Subtask, TaskConfig, TaskSetup};
use crate::error::SimError;
use crate::world::{ArmTarget, World, pose_to_iso};
use gcda_types::{ArmSide, ArmState, Bimanual};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// PickUp in the table of subtasks.
pub(crate) struct PickUp;

impl Subtask for PickUp {
    fn setup(&self, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
        setup_pick_up(seed, cfg)
    }

    /// The banana's middle.
    fn look_point(&self, world: &World) -> Option<Vector> {
        world.scene.banana.as_ref()?.middle_in_world(&world.physics)
    }

    /// See the module doc.
    fn score(&self, world: &World) -> f32 {
        let Some(banana) = world.scene.banana.as_ref() else {
            return 0.0;
        };
        let Some(body) = world.physics.bodies.get(banana.body) else {
            return 0.0;
        };
        let lowest = banana
            .body_colliders
            .iter()
            .filter_map(|&c| world.physics.colliders.get(c))
            .map(|c| c.compute_aabb().mins.z)
            .fold(f32::INFINITY, f32::min);
        let tip = body.position().transform_point(banana.neck_tip_local);
        let grip = world.tool_iso(ArmSide::Left).translation;
        let ok =
            held_by(world, ArmSide::Left, banana) && lowest >= 0.02 && tip.z > grip.z && !banana.pulp_broken;
        if ok { 1.0 } else { 0.0 }
    }

    /// From the world as GraspBanana left it; the right hand holds where it is.
    fn consecutive_expert(&self, world: &World, rng: &mut ChaCha8Rng) -> Result<Box<dyn Expert>, NoExpert> {
        Ok(Box::new(pick_up_expert(world, rng, hold(world, ArmSide::Right))))
    }
}

/// Where PickUp brings the left hand: GraspNeck's held pose (tool pointing right, fingers
/// closing along `y`) over a box a little further left and higher than GraspNeck's start range
/// ([`HeldBananaHand::GRASP_NECK`]: x -0.08..-0.02, z 0.10..0.14). Nearer the right, the arm's
/// path from the table grasp ends close to the UR5's wrist singularity and the nearest IK branch
/// flips the shoulder and wrist within one tick, flinging the banana (measured: 2 of 6 episodes).
const PICK_UP_END: HeldBananaHand = HeldBananaHand {
    yaw_rad: 0.25,
    x_m: [-0.14, -0.08],
    y_m: [0.0, 0.08],
    z_m: [0.12, 0.16],
};

struct PickUpExpert {
    lift: Approach,
    carry: Approach,
    k: usize,
    right: ArmTarget,
    last: ArmTarget,
}

impl Expert for PickUpExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let look = world
            .scene
            .banana
            .as_ref()
            .and_then(|b| b.middle_in_world(&world.physics))
            .unwrap_or(Vector::ZERO);
        let k = self.k;
        self.k += 1;
        let total = self.lift.ticks + self.carry.ticks;
        if k >= total {
            return ExpertCommand::new(self.last, self.right, look, true);
        }
        let (pose, gripper) = if k < self.lift.ticks {
            self.lift.at(k)
        } else {
            self.carry.at(k - self.lift.ticks)
        };
        self.last = ArmTarget { pose, gripper };
        ExpertCommand::new(self.last, self.right, look, false)
    }
}

/// The roll about the left tool's axis that stands the grasped banana up in PickUp's held pose:
/// the chord from the grip point (15 mm inside the pads) to the neck's base along the tool's
/// `y` (world up), so the neck points up whichever way the banana bends (clamped to 0.8 rad).
/// The held pose's tool `y` is world up, so the banana stands as GraspNeck's start state holds
/// it (its chord from the grip to the neck within ~0.1 rad of vertical).
fn upright_roll(world: &World) -> f32 {
    let Some((banana, body)) = world
        .scene
        .banana
        .as_ref()
        .and_then(|b| Some((b, world.physics.bodies.get(b.body)?)))
    else {
        return 0.0;
    };
    let tool = world.tool_iso(ArmSide::Left);
    let grip = Vector::from_array(gcda_types::push::grip_point(
        &world.tool_pose(ArmSide::Left),
        super::push::PUSH_GRIP_DEPTH_M,
    ));
    let chord = body.position().transform_point(banana.neck_base_local()) - grip;
    let c = tool.rotation.inverse() * chord;
    if c.x.abs() + c.y.abs() < 1e-4 {
        return 0.0;
    }
    c.x.atan2(c.y).clamp(-0.8, 0.8)
}

/// PickUp's expert from the world as it is (the left hand closed on the banana): lift 6-10 cm,
/// then carry to a pose drawn in [`PICK_UP_END`]; the right hand at `right`.
fn pick_up_expert(world: &World, rng: &mut ChaCha8Rng, right: ArmTarget) -> PickUpExpert {
    let start = world.tool_iso(ArmSide::Left);
    let lift_to = Pose::from_parts(
        start.translation + Vector::Z * rng.random_range(0.06..0.10),
        start.rotation,
    );
    let held = PICK_UP_END.draw(rng);
    let goal = Pose::from_parts(
        Vector::from_array(held.pose.position_m),
        pose_to_iso(&held.pose).rotation * Rotation::from_rotation_z(upright_roll(world)),
    );
    let lift = Approach::straight(start, lift_to, rng.random_range(3..=5), 1.0);
    let carry_ticks = rng.random_range(6..=10);
    let via = Vector::Z * rng.random_range(0.0..0.04);
    let carry = Approach {
        via_m: via,
        warp: rng.random_range(0.8..1.25),
        ..Approach::straight(lift_to, goal, carry_ticks, 1.0)
    };
    PickUpExpert {
        lift,
        carry,
        k: 0,
        right,
        last: hold(world, ArmSide::Left),
    }
}

fn setup_pick_up(seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // The hand starts high; the grasp is placed below after the banana settled.
    let (mut world, tb, _, right0) = table_scene(&mut rng, seed, cfg, |_| ArmState {
        pose: tool_down([-0.20, -0.05, 0.25], 0.0),
        gripper: 0.0,
    })?;
    let s = tb.grasp_s_m * rng.random_range(0.8..1.2);
    let (p, along, _) = grasp_point(&world, s);
    let rot = Rotation::from_rotation_z(rng.random_range(-0.1..0.1)) * grasp_rot(along);
    let lateral = rot * Vector::X * rng.random_range(-0.002..0.002);
    let grasp = Pose::from_parts(
        Vector::new(p.x, p.y, rng.random_range(0.003..0.006)) + lateral,
        rot,
    );
    let right = ArmTarget::from(right0);
    // Come down open (unrecorded), then close for three ticks.
    let above = Pose::from_parts(grasp.translation + Vector::Z * 0.06, rot);
    for (pose, gripper) in [
        (above, 0.0),
        (grasp, 0.0),
        (grasp, 1.0),
        (grasp, 1.0),
        (grasp, 1.0),
    ] {
        let t = ArmTarget {
            pose: pose_of(pose.translation, pose.rotation),
            gripper,
        };
        step_limited(&mut world, &Bimanual::new(t, right), 10)?;
    }
    world.scene.table_press_n = Bimanual::default();
    let start = world.tool_iso(ArmSide::Left);
    let expert = pick_up_expert(&world, &mut rng, right);
    Ok(TaskSetup::new(world, expert, ArmSide::Left, start.translation))
}
