//! GraspNeck: the right hand grasps the neck of the banana the left hand holds upright (Table
//! I's subtask 3).
//!
//! # Start state
//! The banana hangs in the left hand as PickUp leaves it (`HeldBananaHand::GRASP_NECK`; its
//! shape from [`super::TaskConfig::banana_seed`] when set), leaning so that the neck points up,
//! its bend turned at random, on a fixed joint to the hand; the right hand 32-42 cm up, tool down;
//! a random cloth, 0-3 distractors. The right gripper's force cap is
//! [`super::TaskConfig::neck_grip_force_n`] (the neck breaks at 8-10 N of squeeze).
//!
//! # The expert
//! A minimum-jerk approach (global) to 5-8 cm above the neck's tip along its axis, up to
//! [`super::TaskConfig::aim_error_m`] off per horizontal axis, then a closed-loop descent (local)
//! along the neck's current axis to 60-75 % of the neck's length below the tip, and the grasp.
//! The operator looks at the neck's middle.
//!
//! # Score (appendix)
//! 1 if the robot grasps the banana's neck: both fingers on an intact neck, gripper closed; else 0.

use super::banana::{
    HeldBananaHand, fix_to_left_hand, grip_in_hand, gripped_banana_pose, neck_centre, shared_banana_shape,
};
use super::motion::{
    Approach, Phase, clamp_norm, closing, hand_down_in, hold, pose_of, random_approach, symmetric,
};
use super::{
    DEFAULT_AIM_ERROR_M, Expert, ExpertCommand, NoExpert, Subtask, TaskConfig, TaskSetup, distractor_count,
    settle, start_world, touching,
};
use crate::error::SimError;
use crate::objects::{self, Banana};
use crate::seeds::Salt;
use crate::world::{ArmTarget, World};
use gcda_types::{ArmSide, Bimanual};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// GraspNeck in the table of subtasks.
pub(crate) struct GraspNeck;

impl Subtask for GraspNeck {
    fn setup(&self, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
        setup_grasp_neck(seed, cfg)
    }

    /// The neck's middle.
    fn look_point(&self, world: &World) -> Option<Vector> {
        neck_centre(world)
    }

    fn score(&self, world: &World) -> f32 {
        let fingers = world.finger_colliders(ArmSide::Right);
        let closed = world.state().right.gripper >= 0.9;
        let Some(banana) = world.scene.banana.as_ref() else {
            return 0.0;
        };
        let held = fingers.iter().all(|&f| touching(world, f, banana.neck));
        if held && closed && !banana.neck_broken {
            1.0
        } else {
            0.0
        }
    }

    /// From the world as PickUp left it, the left hand holding where it is.
    fn consecutive_expert(&self, world: &World, rng: &mut ChaCha8Rng) -> Result<Box<dyn Expert>, NoExpert> {
        Ok(Box::new(grasp_neck_expert(
            world,
            rng,
            hold(world, ArmSide::Left),
            DEFAULT_AIM_ERROR_M,
        )))
    }
}

struct GraspNeckExpert {
    phase: Phase,
    approach: Approach,
    yaw_ref: Vector,
    grip_depth_frac: f32,
    gain: f32,
    left: ArmTarget,
    last: ArmTarget,
}

impl GraspNeckExpert {
    fn neck(world: &World) -> (Vector, Vector, f32) {
        let b: Option<&Banana> = world.scene.banana.as_ref();
        match b.and_then(|b| {
            b.neck_in_world(&world.physics)
                .map(|(p, a)| (p, a, b.neck_length_m))
        }) {
            Some(x) => x,
            None => (Vector::ZERO, Vector::Z, 0.03),
        }
    }

    /// Grasp orientation: approach along the neck axis, closing axis as near `yaw_ref` as possible.
    fn grasp_rot(&self, axis: Vector) -> Rotation {
        let z = -axis;
        let x = (self.yaw_ref - z * self.yaw_ref.dot(z)).normalize_or(Vector::X);
        let y = z.cross(x);
        Rotation::from_mat3(&Matrix::from_cols(x, y, z)).normalize()
    }
}

impl Expert for GraspNeckExpert {
    /// The local phase is a feedback law on the measured hand.
    fn reactive(&self) -> bool {
        matches!(self.phase, Phase::Local(_))
    }

    fn step(&mut self, world: &World) -> ExpertCommand {
        let (tip, axis, neck_len) = Self::neck(world);
        let mut done = false;
        let right = match self.phase {
            Phase::Approach(k) => self.approach.advance(k, &mut self.phase),
            Phase::Local(k) => {
                let meas = world.tool_iso(ArmSide::Right).translation;
                let goal = tip - axis * (self.grip_depth_frac * neck_len);
                let err = goal - meas;
                let axial = axis * err.dot(axis);
                let lateral = err - axial;
                let converged = lateral.length() < 0.0015 && axial.length() < 0.0015;
                self.phase = if converged || k >= 20 {
                    Phase::Close(0)
                } else {
                    Phase::Local(k + 1)
                };
                let mut step = clamp_norm(lateral * self.gain, 0.008);
                let ax = if lateral.length() < 0.004 {
                    clamp_norm(axial, 0.012)
                } else {
                    clamp_norm(axial * 0.2, 0.004)
                };
                // Never descend below the pre-grasp height while far off the axis.
                step += ax;
                let next = if converged { meas + err } else { meas + step };
                ArmTarget {
                    pose: pose_of(next, self.grasp_rot(axis)),
                    gripper: self.last.gripper,
                }
            }
            Phase::Close(k) => {
                self.phase = if k >= 1 { Phase::Done } else { Phase::Close(k + 1) };
                closing(self.last)
            }
            Phase::Lift(_) | Phase::Done => {
                done = true;
                self.last
            }
        };
        self.last = right;
        ExpertCommand::new(self.left, right, tip - axis * (0.5 * neck_len), done)
    }
}

/// GraspNeck's expert from the world as it is (the banana in the left hand, which holds at
/// `left`): approach to 5-8 cm above the neck's tip along its axis, then the closed-loop last
/// inch and the grasp.
fn grasp_neck_expert(
    world: &World,
    rng: &mut ChaCha8Rng,
    left: ArmTarget,
    aim_error_m: f32,
) -> GraspNeckExpert {
    let start = world.tool_iso(ArmSide::Right);
    let (tip, axis, _) = GraspNeckExpert::neck(world);
    let yaw_ref = Rotation::from_rotation_z(rng.random_range(-0.4..0.4)) * (start.rotation * Vector::X);
    // The draws keep their order (the approach placeholder, then the height above the tip).
    let approach = random_approach(rng, start, start, 0.0, 0.0);
    let pre_height_m: f32 = rng.random_range(0.05..0.08);
    let mut expert = GraspNeckExpert {
        phase: Phase::Approach(0),
        approach,
        yaw_ref,
        grip_depth_frac: rng.random_range(0.6..0.75),
        gain: rng.random_range(0.55..0.85),
        left,
        last: hold(world, ArmSide::Right),
    };
    let aim = tip
        + axis * pre_height_m
        + Vector::new(symmetric(rng, aim_error_m), symmetric(rng, aim_error_m), 0.0);
    let goal = Pose::from_parts(aim, expert.grasp_rot(axis));
    let preshape = rng.random_range(0.3..0.45);
    expert.approach = random_approach(rng, start, goal, 0.0, preshape);
    expert
}

fn setup_grasp_neck(seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let table = objects::random_table_in(cfg.backdrop, &mut rng);
    let shape = shared_banana_shape(cfg, &mut rng);
    // Left hand holds the banana (the state after PickUp), tool pointing to the right.
    let left0 = HeldBananaHand::GRASP_NECK.draw(&mut rng);
    let left_pos = Vector::from_array(left0.pose.position_m);
    let right0 = hand_down_in(&mut rng, 0.20..0.30, -0.10..0.02, 0.32..0.42, -0.4..0.4);
    let init = Bimanual::new(left0, right0);
    let mut world = start_world(cfg, seed, Salt::GraspNeckWorld, &init, table)?;
    world.set_gripper_max_force(ArmSide::Right, cfg.neck_grip_force_n);
    // Banana frame: starts along +z, bends to +x; lean it so the neck points up, turn its bend.
    let bend = shape.length_m / shape.curvature_radius_m;
    let lean = rng.random_range(0.65..0.85) * bend + rng.random_range(-0.1..0.1);
    let banana_rot =
        Rotation::from_rotation_z(rng.random_range(-0.5..0.5)) * Rotation::from_rotation_y(-lean);
    let left_iso = world.tool_iso(ArmSide::Left);
    let banana_pose = gripped_banana_pose(&shape, banana_rot, grip_in_hand(&left_iso), 0.25);
    let banana = objects::add_banana(&mut world.physics, &shape, banana_pose);
    fix_to_left_hand(&mut world, &left_iso, banana.body, banana_pose);
    world.scene.banana = Some(banana);
    let n_d = distractor_count(cfg, &mut rng);
    let avoid = [[left_pos.x, left_pos.y], [0.25, -0.05], [-0.32, -0.05]];
    world.scene.distractors = objects::add_distractors(&mut world.physics, n_d, &avoid, 0.09, &mut rng);
    settle(&mut world, &init)?;
    let start = world.tool_iso(ArmSide::Right);
    let expert = grasp_neck_expert(&world, &mut rng, ArmTarget::from(left0), cfg.aim_error_m);
    Ok(TaskSetup::new(world, expert, ArmSide::Right, start.translation))
}
