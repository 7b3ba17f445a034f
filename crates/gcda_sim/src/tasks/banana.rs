//! What the banana subtasks share about the banana: its shape when one banana serves many
//! episodes, the left hand's start pose when it holds the banana, where in the hand the banana
//! is gripped, and the fixed joint that holds it there in the start states from GraspNeck on.

use super::TaskConfig;
use super::motion::pose_of;
use crate::objects::BananaShape;
use crate::seeds::Salt;
use crate::world::World;
use gcda_types::{ArmSide, ArmState};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// The banana's shape: from [`TaskConfig::banana_seed`] when set (one banana for many episodes),
/// else the next draw of the episode's stream `rng`.
pub(crate) fn shared_banana_shape(cfg: &TaskConfig, rng: &mut ChaCha8Rng) -> BananaShape {
    match cfg.banana_seed {
        Some(b) => BananaShape::random(&mut Salt::SharedBananaShape.rng(b)),
        None => BananaShape::random(rng),
    }
}

/// How far inside the left pads the banana is gripped, along the left tool axis, metres.
pub(crate) const GRIP_DEPTH_M: f32 = 0.015;

/// Where a left hand at `hand` (its tool-centre pose) grips the banana it holds: [`GRIP_DEPTH_M`]
/// back from the fingertips along the tool axis.
pub(crate) fn grip_in_hand(hand: &Pose) -> Vector {
    hand.translation - (hand.rotation * Vector::Z) * GRIP_DEPTH_M
}

/// The pose of a banana of `shape` turned by `rot` whose axis point `frac` of its length from the
/// bottom lies at `grip`.
pub(crate) fn gripped_banana_pose(shape: &BananaShape, rot: Rotation, grip: Vector, frac: f32) -> Pose {
    let (grip_local, _) = shape.axis_at(frac * shape.length_m);
    Pose::from_parts(grip - rot * grip_local, rot)
}

/// Holds the banana body `banana` in the left hand on a fixed joint (contacts between the two
/// off), at its pose `banana_pose` relative to the hand at `hand`.
pub(crate) fn fix_to_left_hand(world: &mut World, hand: &Pose, banana: RigidBodyHandle, banana_pose: Pose) {
    let joint = FixedJointBuilder::new()
        .local_frame1(hand.inverse() * banana_pose)
        .local_frame2(Pose::IDENTITY)
        .contacts_enabled(false);
    let hand_body = world.hand_body(ArmSide::Left);
    world.physics.insert_impulse_joint(hand_body, banana, joint);
}

/// The middle of the banana's neck, where the operator looks in GraspNeck, Push* and PeelNeck.
pub(crate) fn neck_centre(world: &World) -> Option<Vector> {
    world.scene.banana.as_ref()?.neck_centre_in_world(&world.physics)
}

/// The ranges of the left hand's start pose when it holds the banana (the state after PickUp):
/// tool pointing to the right (`+x`, yaw drawn in `[-yaw_rad, yaw_rad]`), fingers closing along
/// `y`, gripper at 0.5, position drawn uniformly in the box. One draw takes four numbers from
/// the stream, in this order: yaw, x, y, z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct HeldBananaHand {
    /// Largest yaw of the hand off `+x`, radians.
    pub yaw_rad: f32,
    /// Position range per axis, metres.
    pub x_m: [f32; 2],
    /// See `x_m`.
    pub y_m: [f32; 2],
    /// See `x_m`.
    pub z_m: [f32; 2],
}

impl HeldBananaHand {
    /// GraspNeck: the banana as PickUp leaves it, spread over the work area. The box lies near
    /// enough to the right arm that it reaches every neck with the elbow bent: from the far corner
    /// of a box 2 cm further left and further from the arms (x -0.10..-0.04, y 0.02..0.10) the
    /// right arm reaches the neck only stretched out straight, at the elbow singularity, which the
    /// teleoperation interface ([`super::TELEOP_MIN_ELBOW_BEND_RAD`]) stops short of (GraspNeck
    /// 0.875 over 24 episodes with that box).
    pub const GRASP_NECK: HeldBananaHand = HeldBananaHand {
        yaw_rad: 0.25,
        x_m: [-0.08, -0.02],
        y_m: [0.0, 0.08],
        z_m: [0.10, 0.14],
    };

    /// The peeling subtasks (after Push* moved the neck 30 mm to the left): a narrower range a
    /// little further left, so that the right hand reaches the peels with room to pull.
    pub const PEELING: HeldBananaHand = HeldBananaHand {
        yaw_rad: 0.2,
        x_m: [-0.12, -0.07],
        y_m: [0.02, 0.08],
        z_m: [0.10, 0.13],
    };

    /// Draws the left hand's start state.
    pub fn draw(&self, rng: &mut ChaCha8Rng) -> ArmState {
        let hold_yaw: f32 = rng.random_range(-self.yaw_rad..self.yaw_rad);
        let left_rot = Rotation::from_rotation_z(hold_yaw)
            * Rotation::from_mat3(&Matrix::from_cols(Vector::Y, Vector::Z, Vector::X));
        let left_pos = Vector::new(
            rng.random_range(self.x_m[0]..self.x_m[1]),
            rng.random_range(self.y_m[0]..self.y_m[1]),
            rng.random_range(self.z_m[0]..self.z_m[1]),
        );
        ArmState {
            pose: pose_of(left_pos, left_rot),
            gripper: 0.5,
        }
    }
}
