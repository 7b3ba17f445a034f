//! The banana on the table, the scene GraspBanana and PickUp share (Table I's subtasks 1 and 2):
//! its placement, where the left hand grasps it, and whether the hand holds it.
//!
//! A random banana ([`crate::objects::BananaShape::random`]) lies on its side (the stable rest of
//! a curved body: on its back it rolls over), its bend to either side, the chord from the bottom
//! to the neck along `+x` turned by up to 0.5 rad, the neck towards the right arm, its middle
//! 6-16 cm left of the table's centre line and -2..10 cm deep. It is a free body here (the object
//! collision group: the table, the objects, the right arm and both hands' fingers touch it; the
//! left arm's links and palm do not, see `free_banana`), it settles for two unrecorded ticks, and
//! it is crushed when a finger of either hand presses it above 25-35 N for 10 ms. 0-3
//! distractors, a random cloth; [`super::TaskConfig::banana_seed`] keeps one banana's shape for
//! many episodes (the paper repeats these subtasks 10-20 times per banana). Dynamic-dynamic
//! contacts are stiffened as in the peeling worlds (`GRIP_CONTACT_HZ`: at rapier's
//! default a 10 N grip sinks the pads 13 mm into the banana).

use super::banana::shared_banana_shape;
use super::motion::tool_down;
use super::{TaskConfig, distractor_count, settle, start_world, stiff_grip_contacts, touching};
use crate::error::SimError;
use crate::groups;
use crate::objects::{self, Banana};
use crate::seeds::Salt;
use crate::world::World;
use gcda_types::{ArmSide, ArmState, Bimanual};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// The left gripper's force cap on the banana's body, newtons: firm enough to turn the banana
/// upright by friction (its weight, ~1.2 N, acts 4-6 cm from the grip while it is lifted; at
/// 6 N it pivoted in the grip), gentle enough for the whole banana (crushed at 25-35 N; the
/// expert's hardest press measured 17-26 N in the closing transient).
pub(crate) const BANANA_GRIP_FORCE_N: f32 = 10.0;

/// A finger pressing the whole banana (peel on) harder than this for 10 ms crushes it, newtons
/// (drawn per episode in this range; the exposed pulp of the peeling subtasks breaks at 12-16 N).
const WHOLE_BANANA_CRUSH_N: [f32; 2] = [25.0, 35.0];

/// The banana on the table and where to grasp it.
pub(crate) struct TableBanana {
    /// Arc length of the grasp point from the bottom, metres.
    pub grasp_s_m: f32,
}

/// Where along the banana GraspBanana's left hand grasps it, as a fraction of its length.
pub(crate) const GRASP_FRACTION: f32 = 0.25;

/// The grasp point, the unit direction along the banana towards the neck (horizontal part) and
/// the banana's radius there, world frame.
pub(crate) fn grasp_point(world: &World, s_m: f32) -> (Vector, Vector, f32) {
    let Some(b) = world.scene.banana.as_ref() else {
        return (Vector::ZERO, Vector::X, 0.015);
    };
    let Some(body) = world.physics.bodies.get(b.body) else {
        return (Vector::ZERO, Vector::X, 0.015);
    };
    let shape = b.shape;
    let (p, t) = shape.axis_at(s_m);
    let pos = body.position();
    let p = pos.transform_point(p);
    let t = pos.rotation * t;
    let flat = Vector::new(t.x, t.y, 0.0).normalize_or(Vector::X);
    (p, flat, shape.radius_at(s_m))
}

/// Tool down, the tool's `y` along `along` (towards the neck), the fingers closing across it.
pub(crate) fn grasp_rot(along: Vector) -> Rotation {
    let z = -Vector::Z;
    let y = Vector::new(along.x, along.y, 0.0).normalize_or(Vector::X);
    let x = y.cross(z);
    Rotation::from_mat3(&Matrix::from_cols(x, y, z)).normalize()
}

/// Builds the table scene of GraspBanana and PickUp: cloth, banana on its side, distractors; the
/// hands at `left0` / the parked right pose. Returns the world (settled for two ticks) and the
/// grasp point's arc length.
pub(crate) fn table_scene(
    rng: &mut ChaCha8Rng,
    seed: u64,
    cfg: &TaskConfig,
    left0: impl FnOnce(&mut ChaCha8Rng) -> ArmState,
) -> Result<(World, TableBanana, ArmState, ArmState), SimError> {
    let table = objects::random_table_in(cfg.backdrop, rng);
    let shape = shared_banana_shape(cfg, rng);
    let left0 = left0(rng);
    let right0 = ArmState {
        pose: tool_down([0.32, -0.05, 0.30], 0.0),
        gripper: 0.0,
    };
    let init = Bimanual::new(left0, right0);
    let mut world = start_world(cfg, seed, Salt::TableBananaWorld, &init, table)?;
    stiff_grip_contacts(&mut world);
    world.set_gripper_max_force(ArmSide::Left, BANANA_GRIP_FORCE_N);
    // Banana frame: bottom at the origin, growing along +z, bending towards +x. On its side (the
    // stable rest of a curved body; on its back it rolls over): banana z -> the horizontal
    // direction `d`, banana x (the bend) -> horizontal across `d`, to either side; then turned
    // about the banana's y so that the chord from bottom to neck runs along `d`.
    let yaw: f32 = rng.random_range(-0.5..0.5);
    let d = Vector::new(yaw.cos(), yaw.sin(), 0.0);
    let across = Vector::Z.cross(d) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let on_side = Rotation::from_mat3(&Matrix::from_cols(across, d.cross(across), d));
    let mid = 0.5 * shape.length_m / shape.curvature_radius_m;
    let banana_rot = (on_side * Rotation::from_axis_angle(Vector::Y, -mid)).normalize();
    let grasp_s_m = GRASP_FRACTION * shape.length_m;
    let centre_xy = Vector::new(rng.random_range(-0.16..-0.06), rng.random_range(-0.02..0.10), 0.0);
    let (mid_local, _) = shape.axis_at(0.5 * shape.length_m);
    let lift = shape.thickness_m + 0.001;
    let banana_pos = centre_xy + Vector::Z * lift - banana_rot * mid_local;
    let mut banana = objects::add_banana(
        &mut world.physics,
        &shape,
        Pose::from_parts(banana_pos, banana_rot),
    );
    free_banana(&mut world.physics, &banana);
    banana.pulp_crush_force_n = rng.random_range(WHOLE_BANANA_CRUSH_N[0]..WHOLE_BANANA_CRUSH_N[1]);
    world.scene.banana = Some(banana);
    let n_d = distractor_count(cfg, rng);
    let avoid = [
        [centre_xy.x, centre_xy.y],
        [centre_xy.x - 0.08, centre_xy.y],
        [centre_xy.x + 0.08, centre_xy.y],
    ];
    world.scene.distractors = objects::add_distractors(&mut world.physics, n_d, &avoid, 0.09, rng);
    settle(&mut world, &init)?;
    settle(&mut world, &init)?;
    Ok((world, TableBanana { grasp_s_m }, left0, right0))
}

/// Puts the banana's colliders in the free-object group, touched by the table, the objects, the
/// right arm and both hands' fingers. The left arm's links and palm pass through it, as in every
/// subtask where the left hand holds it: in the held pose the banana's bottom end reaches back
/// past the pads to where the palm and the wrist links are, and a kinematic link there would fling
/// it out of the grip (measured: 2 of 6 PickUp episodes, up to 67 N on the pulp).
fn free_banana(physics: &mut PhysicsWorld, banana: &Banana) {
    let g = InteractionGroups::new(
        groups::OBJECT,
        groups::TABLE | groups::OBJECT | groups::LINKS_RIGHT | groups::FINGERS_LEFT | groups::FINGERS_RIGHT,
        InteractionTestMode::And,
    );
    for &c in banana.body_colliders.iter().chain([&banana.neck]) {
        if let Some(col) = physics.colliders.get_mut(c) {
            col.set_collision_groups(g);
        }
    }
}

/// Whether both fingers of `side` touch the banana's body.
pub(crate) fn held_by(world: &World, side: ArmSide, banana: &Banana) -> bool {
    world
        .finger_colliders(side)
        .iter()
        .all(|&f| banana.body_colliders.iter().any(|&c| touching(world, f, c)))
}
