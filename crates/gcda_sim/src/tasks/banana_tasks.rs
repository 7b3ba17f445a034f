//! GraspBanana and PickUp: the left hand grasps the banana lying on the table and picks it up
//! into the pose the later subtasks hold it in (Table I's subtasks 1 and 2, global actions only).
//!
//! # The banana on the table
//! A random banana ([`crate::objects::BananaShape::random`]) lies on its side (the stable rest of
//! a curved body: on its back it rolls over), its bend to either side, the chord from the bottom
//! to the neck along `+x` turned by up to 0.5 rad, the neck towards the right arm, its middle
//! 6-16 cm left of the table's centre line and -2..10 cm deep. It is a free body here (the object
//! collision group: the table, the objects, the right arm and both hands' fingers touch it; the
//! left arm's links and palm do not, see `free_banana`), it settles for two unrecorded ticks, and
//! it is crushed when a finger of either hand presses it above 25-35 N for 10 ms. 0-3
//! distractors, a random cloth; [`super::TaskConfig::banana_seed`] keeps one banana's shape for
//! many episodes (the paper repeats these subtasks 10-20 times per banana). Dynamic-dynamic
//! contacts are stiffened as in the peeling worlds ([`super::GRIP_CONTACT_HZ`]: at rapier's
//! default a 10 N grip sinks the pads 13 mm into the banana).
//!
//! # GraspBanana (start: left hand 20-30 cm above the table, open, right hand parked)
//! The expert (global): a minimum-jerk approach to 5-8 cm above the grasp point (a quarter of
//! the banana's length from its bottom, where GraspNeck's left hand holds it), tool down, the
//! fingers closing across the banana; then a straight descent over 3-5 ticks to the grasp
//! height (the fingertips 3-6 mm above the cloth), re-aimed at where the banana lies now; then
//! the gripper closes until the fingers stop (force cap [`BANANA_GRIP_FORCE_N`]). The operator
//! looks at the grasp point.
//! Score (appendix): 1 if the robot grasps the banana without any harm — both left fingers on
//! it, the gripper closed, not crushed, and no left finger pressed the table harder than
//! [`TABLE_COLLISION_N`] during the episode ("collides with the table"); else 0.
//!
//! # PickUp (start: the banana grasped as GraspBanana leaves it)
//! The start state is built directly: the left hand at a randomised grasp (20-30 % of the
//! length from the bottom, 2 mm lateral noise, yaw within 0.1 rad of the banana's direction,
//! fingertips 3-6 mm above the cloth), lowered open and closed over five unrecorded ticks. The
//! expert (global): a straight lift of 6-10 cm over 3-5 ticks, then a minimum-jerk move (6-10
//! ticks, bowed up to 4 cm) into GraspNeck's held orientation (tool pointing right, fingers
//! closing along `y`) over [`PICK_UP_END`], the grip kept closed. The banana turns with the hand
//! by friction alone (no rigid joint): it stands up, neck on top. The operator looks at the
//! banana's middle.
//! Score (no appendix entry: the paper does not evaluate PickUp, "an intermediate behavior"):
//! 1 if both left fingers still hold the banana, its lowest point is at least 2 cm above the
//! table, the neck tip is above the grip, and it is not crushed; else 0.

use super::{
    Approach, ExpertCommand, HeldBananaHand, Phase, TaskConfig, TaskSetup, hold, pose_of, random_approach,
};
use crate::error::SimError;
use crate::objects::{self, Banana};
use crate::world::{ArmTarget, World, WorldConfig, groups, pose_to_iso};
use gcda_types::{ArmSide, ArmState, Bimanual, HardToReachCase};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// A left finger pressing the table harder than this is GraspBanana's "collides with the table",
/// newtons (a pad brushing the cloth presses well under 1 N).
pub const TABLE_COLLISION_N: f32 = 3.0;

/// The left gripper's force cap on the banana's body, newtons: firm enough to turn the banana
/// upright by friction (its weight, ~1.2 N, acts 4-6 cm from the grip while it is lifted; at
/// 6 N it pivoted in the grip), gentle enough for the whole banana (crushed at 25-35 N; the
/// expert's hardest press measured 17-26 N in the closing transient).
const BANANA_GRIP_FORCE_N: f32 = 10.0;

/// A finger pressing the whole banana (peel on) harder than this for 10 ms crushes it, newtons
/// (drawn per episode in this range; the exposed pulp of the peeling subtasks breaks at 12-16 N).
const WHOLE_BANANA_CRUSH_N: [f32; 2] = [25.0, 35.0];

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

/// The banana on the table and where to grasp it.
struct TableBanana {
    /// Arc length of the grasp point from the bottom, metres.
    grasp_s_m: f32,
}

/// GraspBanana's grasp point (where its operator looks): on the axis of the banana on the table,
/// [`GRASP_FRACTION`] of its length from its base.
pub(super) fn grasp_look(world: &World) -> Option<Vector> {
    let b = world.scene.banana.as_ref()?;
    world.physics.bodies.get(b.body)?;
    Some(grasp_point(world, GRASP_FRACTION * b.shape.length_m).0)
}

/// Where along the banana GraspBanana's left hand grasps it, as a fraction of its length.
const GRASP_FRACTION: f32 = 0.25;

/// The grasp point, the unit direction along the banana towards the neck (horizontal part) and
/// the banana's radius there, world frame.
fn grasp_point(world: &World, s_m: f32) -> (Vector, Vector, f32) {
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
fn grasp_rot(along: Vector) -> Rotation {
    let z = -Vector::Z;
    let y = Vector::new(along.x, along.y, 0.0).normalize_or(Vector::X);
    let x = y.cross(z);
    Rotation::from_mat3(&Matrix::from_cols(x, y, z)).normalize()
}

/// Builds the table scene of GraspBanana and PickUp: cloth, banana on its side, distractors; the
/// hands at `left0` / the parked right pose. Returns the world (settled for two ticks) and the
/// grasp point's arc length.
fn table_scene(
    rng: &mut ChaCha8Rng,
    seed: u64,
    cfg: &TaskConfig,
    left0: impl FnOnce(&mut ChaCha8Rng) -> ArmState,
) -> Result<(World, TableBanana, ArmState, ArmState), SimError> {
    let table = objects::random_table_in(cfg.backdrop, rng);
    let shape = super::shared_banana_shape(cfg, rng);
    let left0 = left0(rng);
    let right0 = ArmState {
        pose: super::tool_down([0.32, -0.05, 0.30], 0.0),
        gripper: 0.0,
    };
    let wcfg = WorldConfig {
        seed: seed ^ 0x5eed_b0a7,
        ..cfg.world
    };
    let mut world = World::new(wcfg, &Bimanual::new(left0, right0), table)?;
    world.physics.integration_parameters.contact_softness =
        SpringCoefficients::new(super::GRIP_CONTACT_HZ, super::GRIP_CONTACT_DAMPING);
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
    let n_d = rng.random_range(cfg.distractors[0]..=cfg.distractors[1].max(cfg.distractors[0]));
    let avoid = [
        [centre_xy.x, centre_xy.y],
        [centre_xy.x - 0.08, centre_xy.y],
        [centre_xy.x + 0.08, centre_xy.y],
    ];
    world.scene.distractors = objects::add_distractors(&mut world.physics, n_d, &avoid, 0.09, rng);
    let h = Bimanual::new(ArmTarget::from(left0), ArmTarget::from(right0));
    world.step_tick(&h)?;
    world.step_tick(&h)?;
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
pub(super) fn held_by(world: &World, side: ArmSide, banana: &Banana) -> bool {
    world.finger_colliders(side).iter().all(|&f| {
        banana.body_colliders.iter().any(|&c| {
            world
                .physics
                .contact_pair(f, c)
                .is_some_and(|p| p.has_any_active_contact())
        })
    })
}

// ---------------------------------------------------------------------------------------------
// GraspBanana

struct GraspBananaExpert {
    phase: Phase,
    approach: Approach,
    descent: Option<Approach>,
    grasp_s_m: f32,
    clearance_m: f32,
    descent_ticks: usize,
    right: ArmTarget,
    last: ArmTarget,
    prev_gap_m: f32,
}

impl GraspBananaExpert {
    /// The grasp pose now: TCP (fingertips) `clearance_m` above the table, under the banana's axis.
    fn grasp_pose(&self, world: &World) -> Pose {
        let (p, along, _) = grasp_point(world, self.grasp_s_m);
        Pose::from_parts(Vector::new(p.x, p.y, self.clearance_m), grasp_rot(along))
    }
}

impl super::Expert for GraspBananaExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let (p, _, _) = grasp_point(world, self.grasp_s_m);
        let mut done = false;
        let left = match self.phase {
            Phase::Approach(k) => {
                let (target, next) = self.approach.step(k);
                self.phase = next;
                target
            }
            Phase::Local(k) => {
                // The descent: re-aimed once at where the banana lies now (contacts may have
                // nudged it), a straight minimum-jerk leg.
                let fresh = Approach {
                    start: world.tool_iso(ArmSide::Left),
                    goal: self.grasp_pose(world),
                    via_m: Vector::ZERO,
                    ticks: self.descent_ticks,
                    warp: 1.0,
                    gripper_from: self.last.gripper,
                    gripper_to: self.last.gripper,
                };
                let d = *self.descent.get_or_insert(fresh);
                let (pose, gripper) = d.at(k);
                self.phase = if k + 1 >= d.ticks {
                    Phase::Close(0)
                } else {
                    Phase::Local(k + 1)
                };
                ArmTarget { pose, gripper }
            }
            Phase::Close(k) => {
                let gap = world.finger_gap_m(ArmSide::Left);
                let settled = k >= 1 && (gap - self.prev_gap_m).abs() < 0.0003;
                self.prev_gap_m = gap;
                self.phase = if settled || k >= 6 {
                    Phase::Done
                } else {
                    Phase::Close(k + 1)
                };
                ArmTarget {
                    gripper: 1.0,
                    ..self.last
                }
            }
            Phase::Lift(_) | Phase::Done => {
                done = true;
                self.last
            }
        };
        self.last = left;
        ExpertCommand {
            targets: Bimanual::new(left, self.right),
            look_at_m: p,
            done,
        }
    }
}

pub(super) fn setup_grasp_banana(seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (world, tb, _, right0) = table_scene(&mut rng, seed, cfg, |rng| ArmState {
        pose: super::tool_down(
            [
                rng.random_range(-0.30..-0.18),
                rng.random_range(-0.12..0.0),
                rng.random_range(0.20..0.30),
            ],
            rng.random_range(-0.4..0.4),
        ),
        gripper: 0.0,
    })?;
    let mut world = world;
    world.scene.table_press_n = Bimanual::default();
    let start = world.tool_iso(ArmSide::Left);
    let (p, along, _) = grasp_point(&world, tb.grasp_s_m);
    let rot = grasp_rot(along);
    let aim = Vector::new(
        p.x + rng.random_range(-0.004..0.004),
        p.y + rng.random_range(-0.004..0.004),
        rng.random_range(0.05..0.08),
    );
    let preshape = rng.random_range(0.0..0.1);
    let approach = random_approach(&mut rng, start, Pose::from_parts(aim, rot), 0.0, preshape);
    let expert = GraspBananaExpert {
        phase: Phase::Approach(0),
        approach,
        descent: None,
        grasp_s_m: tb.grasp_s_m,
        // The TCP is the pads' lower edge: 3-6 mm above the cloth, the pads span the banana.
        clearance_m: rng.random_range(0.003..0.006),
        descent_ticks: rng.random_range(3..=5),
        right: ArmTarget::from(right0),
        last: hold(&world, ArmSide::Left),
        prev_gap_m: 0.0,
    };
    Ok(TaskSetup {
        look_start_m: start.translation,
        world,
        expert: Box::new(expert),
        effective_arm: ArmSide::Left,
        effective_finger: None,
        case: HardToReachCase::Normal,
    })
}

/// GraspBanana's appendix score.
pub(super) fn score_grasp_banana(world: &World) -> f32 {
    let Some(banana) = world.scene.banana.as_ref() else {
        return 0.0;
    };
    let closed = world.state().left.gripper >= 0.9;
    let harmless = !banana.pulp_broken && world.scene.table_press_n.left <= TABLE_COLLISION_N;
    if closed && harmless && held_by(world, ArmSide::Left, banana) {
        1.0
    } else {
        0.0
    }
}

// ---------------------------------------------------------------------------------------------
// PickUp

struct PickUpExpert {
    lift: Approach,
    carry: Approach,
    k: usize,
    right: ArmTarget,
    last: ArmTarget,
}

impl super::Expert for PickUpExpert {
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
            return ExpertCommand {
                targets: Bimanual::new(self.last, self.right),
                look_at_m: look,
                done: true,
            };
        }
        let (pose, gripper) = if k < self.lift.ticks {
            self.lift.at(k)
        } else {
            self.carry.at(k - self.lift.ticks)
        };
        self.last = ArmTarget { pose, gripper };
        ExpertCommand {
            targets: Bimanual::new(self.last, self.right),
            look_at_m: look,
            done: false,
        }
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
        super::neck_tasks::PUSH_GRIP_DEPTH_M,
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
    let leg = |start: Pose, goal: Pose, ticks: usize, via: Vector, warp: f32| Approach {
        start,
        goal,
        via_m: via,
        ticks,
        warp,
        gripper_from: 1.0,
        gripper_to: 1.0,
    };
    let lift = leg(start, lift_to, rng.random_range(3..=5), Vector::ZERO, 1.0);
    let carry_ticks = rng.random_range(6..=10);
    let via = Vector::Z * rng.random_range(0.0..0.04);
    let carry = leg(lift_to, goal, carry_ticks, via, rng.random_range(0.8..1.25));
    PickUpExpert {
        lift,
        carry,
        k: 0,
        right,
        last: hold(world, ArmSide::Left),
    }
}

/// PickUp's expert for the consecutive run ([`super::consecutive`]), from the world as
/// GraspBanana left it; the right hand holds where it is.
pub(super) fn pick_up_expert_from(world: &World, rng: &mut ChaCha8Rng) -> Box<dyn super::Expert> {
    Box::new(pick_up_expert(world, rng, hold(world, ArmSide::Right)))
}

pub(super) fn setup_pick_up(seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // The hand starts high; the grasp is placed below after the banana settled.
    let (mut world, tb, _, right0) = table_scene(&mut rng, seed, cfg, |_| ArmState {
        pose: super::tool_down([-0.20, -0.05, 0.25], 0.0),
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
        super::step_limited(&mut world, &Bimanual::new(t, right), 10)?;
    }
    world.scene.table_press_n = Bimanual::default();
    let start = world.tool_iso(ArmSide::Left);
    let expert = pick_up_expert(&world, &mut rng, right);
    Ok(TaskSetup {
        look_start_m: start.translation,
        world,
        expert: Box::new(expert),
        effective_arm: ArmSide::Left,
        effective_finger: None,
        case: HardToReachCase::Normal,
    })
}

/// PickUp's score (see the module header).
pub(super) fn score_pick_up(world: &World) -> f32 {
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
    let ok = held_by(world, ArmSide::Left, banana) && lowest >= 0.02 && tip.z > grip.z && !banana.pulp_broken;
    if ok { 1.0 } else { 0.0 }
}
