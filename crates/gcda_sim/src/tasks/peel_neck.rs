//! PeelNeck: the right hand, closed on the banana's neck after GraspNeck and Push*, bends the
//! neck open and pulls it down along the banana so that the neck strip peels off.
//!
//! # PeelNeck start state
//! As GraspNeck's banana (shape, left-hand pose, lean, yaw drawn as there; cloth, 0-3
//! distractors), then the push ([`super::push`]); the neck hinged (see [`crate::peel`]: bends on
//! a spring, snaps open at 0.30-0.40 rad, 0.08-0.12 N m/rad); the neck strip (concave side, facing the right
//! arm, azimuth 0-0.2 rad, 10-12 mm wide, four segments, tear thresholds per episode) and the
//! right and left strips on the banana, none opened yet; the pulp breaks when a right finger
//! presses it above 12-16 N. The right hand is closed on the neck (4 N cap), its TCP 60-75 % of
//! the neck's length below the tip, tool along the neck, its closing axis across the bend
//! direction (within 0.3 rad). The closing ticks are not recorded. [`TaskConfig::banana_seed`]
//! shares the banana between episodes as in the other peeling subtasks.
//!
//! # The expert (human-like)
//! - Local (closed loop, force feedback): bend the neck over towards the neck strip, rotating
//!   the grasp about the neck's base (re-read from the banana every tick) by 0.05-0.08 rad per
//!   tick, slowing down as the wrist force rises (as a person does when the stem resists), until
//!   the neck gives (the joint state: opened). At most [`MAX_BEND_TICKS`] ticks.
//! - Global: from the pose where the neck opened, a min-jerk pull 2.5-3.5 cm out from the banana
//!   (lifting the strip's top off the pulp) and then 1.0-1.2 strip lengths down along the
//!   strip and away from the banana (factor 0.5-0.8), like a person pulling the neck down.
//! - The operator looks at the neck's base while bending and at the peel's front (the top edge of
//!   the highest segment still on the pulp) while pulling.
//!
//! # Labels and score
//! Geometric label (`NeckOpened`): local until the neck has opened, global from the first
//! recorded state with the neck open. Score (appendix): 1 if the neck was opened and every
//! segment of the neck strip came off the pulp, 0.5 if the neck was opened (the strip not
//! entirely peeled), 0 if the neck was crushed, the pulp broke, or nothing opened.

use super::banana::{HeldBananaHand, fix_to_left_hand, grip_in_hand, gripped_banana_pose, neck_centre};
use super::motion::{ClosedPull, hold, pose_of, rotate_about};
use super::push::push_turn;
use super::{
    Expert, ExpertCommand, NoExpert, Subtask, TaskConfig, TaskSetup, distractor_count, start_world,
    stiff_grip_contacts,
};
use crate::error::SimError;
use crate::objects::{self, BananaShape};
use crate::peel::{self, StripSpec};
use crate::peel_state::{NeckSpec, PeelStrip, StripId, TearStrength};
use crate::seeds::Salt;
use crate::world::{ArmTarget, World};
use gcda_types::{ArmSide, ArmState, Bimanual};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// PeelNeck in the table of subtasks.
pub(crate) struct PeelNeck;

impl Subtask for PeelNeck {
    fn setup(&self, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
        setup_peel_neck(seed, cfg)
    }

    /// The neck's middle (the expert looks at the neck's base and then the peel's front).
    fn look_point(&self, world: &World) -> Option<Vector> {
        neck_centre(world)
    }

    /// See the module doc.
    fn score(&self, world: &World) -> f32 {
        let Some(banana) = world.scene.banana.as_ref() else {
            return 0.0;
        };
        if banana.neck_broken || banana.pulp_broken || !banana.neck_opened() {
            0.0
        } else if neck_strip(world).is_some_and(|s| s.entirely_torn()) {
            1.0
        } else {
            0.5
        }
    }

    /// From the world after Push* with the peel model attached ([`attach_peel_model`]).
    fn consecutive_expert(&self, world: &World, rng: &mut ChaCha8Rng) -> Result<Box<dyn Expert>, NoExpert> {
        peel_neck_expert_from(world, rng).ok_or(NoExpert::Lacks(
            "a banana with its neck strip (attached after Push*)",
        ))
    }
}

/// Most ticks of PeelNeck's bending (local) phase before the expert pulls anyway.
pub const MAX_BEND_TICKS: usize = 20;
/// Wrist force at which the bending expert has slowed to half its step, newtons.
const FEEL_FORCE_N: f32 = 3.0;
/// Gripper command while reaching into the neck before the (unrecorded) closing ticks.
const PRESHAPE: f32 = 0.35;
/// Whether the banana's neck has been opened (PeelNeck's global/local boundary).
pub fn neck_opened(world: &World) -> bool {
    world.scene.banana.as_ref().is_some_and(|b| b.neck_opened())
}

/// The neck strip of the world.
fn neck_strip(world: &World) -> Option<&PeelStrip> {
    world.scene.strip(StripId::Neck)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum NeckPhase {
    Bend(usize),
    Pull(usize),
    Done,
}

/// PeelNeck's expert (see the module doc).
struct PeelNeckExpert {
    phase: NeckPhase,
    /// The closed grasp at the start, in the banana frame.
    grasp_b: Pose,
    /// The neck's base (the bend's pivot), banana frame.
    pivot_b: Vector,
    /// The bend axis, banana frame (bending by a positive angle tilts the neck's tip towards the
    /// neck strip).
    axis_b: Vector,
    /// Outward normal of the neck strip at its top, banana frame.
    normal_b: Vector,
    bend_step_rad: f32,
    bend_rad: f32,
    out_len_m: f32,
    out_ticks: usize,
    pull_len_frac: f32,
    pull_out: f32,
    pull_ticks: usize,
    pull: Option<ClosedPull>,
    left: ArmTarget,
    last: ArmTarget,
}

impl PeelNeckExpert {
    fn banana_pose(world: &World) -> Pose {
        world
            .scene
            .banana
            .as_ref()
            .and_then(|b| world.physics.bodies.get(b.body))
            .map(|b| *b.position())
            .unwrap_or(Pose::IDENTITY)
    }

    /// Where the operator looks: the neck's base while bending, the peel's front while pulling.
    fn look(&self, world: &World) -> Vector {
        let banana = Self::banana_pose(world);
        let base = banana.transform_point(self.pivot_b);
        if matches!(self.phase, NeckPhase::Bend(_)) {
            return base;
        }
        neck_strip(world)
            .and_then(|s| {
                let k = s.segments.iter().position(|g| g.base.is_some())?;
                let rest = s.rest_pose_in_world(&world.physics, k)?;
                Some(rest.transform_point(Vector::new(0.0, 0.0, s.half_extents_m[2])))
            })
            .unwrap_or(base)
    }

    /// The two pull segments from the hand's current pose: out from the banana, then down along
    /// the strip and away from it.
    fn plan_pull(&self, world: &World) -> ClosedPull {
        let banana = Self::banana_pose(world);
        let start = world.tool_iso(ArmSide::Right);
        let n = banana.rotation * self.normal_b;
        // The neck axis is normal x bend axis; down the banana is against it.
        let down_axis = -(banana.rotation * self.normal_b.cross(self.axis_b));
        let (chord, len, mid_normal) = match neck_strip(world).and_then(|s| {
            let last = s.segments.len().checked_sub(1)?;
            let top = s.rest_pose_in_world(&world.physics, 0)?;
            let bot = s.rest_pose_in_world(&world.physics, last)?;
            let hl = s.half_extents_m[2];
            let a = top.transform_point(Vector::new(0.0, 0.0, hl));
            let b = bot.transform_point(Vector::new(0.0, 0.0, -hl));
            let mid = s.rest_pose_in_world(&world.physics, last / 2)?;
            Some((
                (b - a).normalize_or(down_axis),
                (b - a).length(),
                mid.rotation * Vector::Y,
            ))
        }) {
            Some(x) => x,
            None => (down_axis, 0.1, n),
        };
        let mid = Pose::from_parts(start.translation + n * self.out_len_m, start.rotation);
        let dir = (chord + mid_normal * self.pull_out).normalize_or(chord);
        let goal = Pose::from_parts(mid.translation + dir * (len * self.pull_len_frac), start.rotation);
        ClosedPull::new(start, mid, goal, self.out_ticks, self.pull_ticks)
    }

    fn pull_step(&mut self, world: &World, k: usize) -> ArmTarget {
        let pull = match self.pull {
            Some(p) => p,
            None => {
                let p = self.plan_pull(world);
                self.pull = Some(p);
                p
            }
        };
        let (target, last) = pull.step(k);
        self.phase = if last {
            NeckPhase::Done
        } else {
            NeckPhase::Pull(k + 1)
        };
        target
    }
}

impl Expert for PeelNeckExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        if matches!(self.phase, NeckPhase::Bend(_)) && neck_opened(world) {
            // The neck gave: from here on the peeling pull (global).
            self.phase = NeckPhase::Pull(0);
        }
        let look = self.look(world);
        let mut done = false;
        let right = match self.phase {
            NeckPhase::Bend(k) => {
                // Bend a little further, more slowly the harder the stem resists.
                let f = Vector::from_array(world.force_torque().force_n).length();
                let slow = 1.0 - 0.5 * (f / FEEL_FORCE_N).clamp(0.0, 1.0);
                self.bend_rad += self.bend_step_rad * slow;
                self.phase = if k + 1 >= MAX_BEND_TICKS {
                    NeckPhase::Pull(0)
                } else {
                    NeckPhase::Bend(k + 1)
                };
                let banana = Self::banana_pose(world);
                let g = banana * rotate_about(self.grasp_b, self.pivot_b, self.axis_b, self.bend_rad);
                ArmTarget {
                    pose: pose_of(g.translation, g.rotation),
                    gripper: 1.0,
                }
            }
            NeckPhase::Pull(k) => self.pull_step(world, k),
            NeckPhase::Done => {
                done = true;
                self.last
            }
        };
        self.last = right;
        ExpertCommand::new(self.left, right, look, done)
    }
}

/// PeelNeck's expert from the world as it is (the right hand closed on the neck): `pivot_b` is
/// the neck's base and `(axis_b, normal_b)` the bend axis and the neck strip's outward normal,
/// banana frame; the left hand holds at `left`.
fn peel_neck_expert(
    world: &World,
    rng: &mut ChaCha8Rng,
    pivot_b: Vector,
    (axis_b, normal_b): (Vector, Vector),
    left: ArmTarget,
) -> PeelNeckExpert {
    let grasp_b = PeelNeckExpert::banana_pose(world).inverse() * world.tool_iso(ArmSide::Right);
    PeelNeckExpert {
        phase: NeckPhase::Bend(0),
        grasp_b,
        pivot_b,
        axis_b,
        normal_b,
        bend_step_rad: rng.random_range(0.05..0.08),
        bend_rad: 0.0,
        out_len_m: rng.random_range(0.025..0.035),
        out_ticks: rng.random_range(3..5),
        pull_len_frac: rng.random_range(1.0..1.2),
        pull_out: rng.random_range(0.5..0.8),
        pull_ticks: rng.random_range(7..10),
        pull: None,
        left,
        last: hold(world, ArmSide::Right),
    }
}

/// The bend axis and the neck strip's outward normal (both banana frame, unit) of a banana of
/// `shape` whose neck strip lies at `neck_azimuth` (as PeelNeck's start state computes them).
fn bend_frame(shape: &BananaShape, neck_azimuth: f32) -> (Vector, Vector) {
    let (_, tangent) = shape.axis_at(shape.length_m);
    let normal_local = peel::surface_normal(shape, shape.length_m * 0.985, neck_azimuth);
    let n_local = (normal_local - tangent * normal_local.dot(tangent)).normalize_or(Vector::X);
    (tangent.cross(n_local).normalize_or(Vector::Y), n_local)
}

/// PeelNeck's expert for the consecutive run ([`super::consecutive`]), from the world after
/// Push* with the peel model attached ([`attach_peel_model`]). `None` without a neck strip.
fn peel_neck_expert_from(world: &World, rng: &mut ChaCha8Rng) -> Option<Box<dyn Expert>> {
    let banana = world.scene.banana.as_ref()?;
    let azimuth = neck_strip(world)?.azimuth_rad;
    let frame = bend_frame(&banana.shape, azimuth);
    let pivot_b = banana.neck_base_local();
    Some(Box::new(peel_neck_expert(
        world,
        rng,
        pivot_b,
        frame,
        hold(world, ArmSide::Left),
    )))
}

/// The peel model of PeelNeck's start state, attached in place to the banana of the consecutive
/// run after Push* (see [`super::consecutive`]): the neck hinged (bends on a spring, snaps open),
/// the neck, right and left strips on the banana, none opened; the pulp breaks above 12-16 N.
/// Where the strips lie is decided by where the banana faces now, so that they face where they
/// face in PeelNeck's start state: the neck strip towards the right arm (`+x`, plus 0-0.2 rad),
/// the right strip 60-120 degrees round from it where the surface faces the camera most, the
/// left strip opposite the right one (away from the camera). Does nothing without a banana.
pub(crate) fn attach_peel_model(world: &mut World, rng: &mut ChaCha8Rng) {
    let Some(mut banana) = world.scene.banana.take() else {
        return;
    };
    let shape = banana.shape;
    let width = rng.random_range(0.010..0.012);
    let neck_azimuth = rng.random_range(0.0..0.2);
    let jitter = rng.random_range(-0.2..0.2);
    let strengths = [
        TearStrength::random(rng),
        TearStrength::random(rng),
        TearStrength::random(rng),
    ];
    let neck_spec = NeckSpec::random(rng);
    banana.pulp_crush_force_n = rng.random_range(12.0..16.0);
    let pose = world
        .physics
        .bodies
        .get(banana.body)
        .map(|b| *b.position())
        .unwrap_or(Pose::IDENTITY);
    let camera = Vector::from_array(world.config.layout.camera.center_m);
    // How much the surface at arc length `s` and `azimuth` faces `towards(point)`.
    let facing = |s: f32, azimuth: f32, towards: &dyn Fn(Vector) -> Vector| {
        let n = pose.rotation * peel::surface_normal(&shape, s, azimuth);
        let p = pose.transform_point(shape.axis_at(s).0);
        n.dot(towards(p))
    };
    let (s_top, s_mid) = (0.985 * shape.length_m, 0.7 * shape.length_m);
    let degrees = |lo: i32, hi: i32| (lo..=hi).map(|d| (d as f32).to_radians());
    // The neck strip: where the neck's side faces the right arm (+x) most, as in PeelNeck's
    // start state (its concave side towards the right arm), plus the drawn 0-0.2 rad.
    let neck = degrees(-180, 179)
        .max_by(|a, b| {
            let f = |x: f32| facing(s_top, x, &|_| Vector::X);
            f(*a).total_cmp(&f(*b))
        })
        .unwrap_or(0.0)
        + neck_azimuth;
    // The right strip: 60-120 degrees round from it, where the surface faces the camera most
    // (the drawn jitter kept inside that range); the left strip opposite it.
    let to_camera = |p: Vector| (camera - p).normalize_or(Vector::Z);
    let side = degrees(60, 120)
        .chain(degrees(-120, -60))
        .max_by(|a, b| {
            let f = |x: f32| facing(s_mid, neck + x, &to_camera);
            f(*a).total_cmp(&f(*b))
        })
        .unwrap_or(-std::f32::consts::FRAC_PI_2);
    let (lo, hi) = (std::f32::consts::FRAC_PI_3, 2.0 * std::f32::consts::FRAC_PI_3);
    let side = side.signum() * (side.abs() + 0.25 * jitter).clamp(lo, hi);
    let right = neck + side;
    let left = right - side.signum() * std::f32::consts::PI;
    let specs = [
        StripSpec::closed(StripId::Neck, neck, width, strengths[0]),
        StripSpec::closed(StripId::Right, right, width, strengths[1]),
        StripSpec::closed(StripId::Left, left, width, strengths[2]),
    ];
    peel::hinge_neck(&mut world.physics, &mut banana, neck_spec);
    for s in &specs {
        let strip = peel::add_strip(&mut world.physics, banana.body, &shape, s);
        world.scene.strips.push(strip);
    }
    world.scene.banana = Some(banana);
}

/// PeelNeck (see the module doc).
fn setup_peel_neck(seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    // The banana: its own stream (shared between episodes with `banana_seed`).
    let mut brng = Salt::PeelNeckBanana.rng(cfg.banana_seed.unwrap_or(seed));
    let table = objects::random_table_in(cfg.backdrop, &mut brng);
    let shape = BananaShape::random(&mut brng);
    let left0 = HeldBananaHand::GRASP_NECK.draw(&mut brng);
    let bend = shape.length_m / shape.curvature_radius_m;
    let lean = brng.random_range(0.65..0.85) * bend + brng.random_range(-0.1..0.1);
    let yaw = brng.random_range(-0.5..0.5);
    let width = brng.random_range(0.010..0.012);
    let spec = |id, azimuth_rad: f32, rng: &mut ChaCha8Rng| {
        StripSpec::closed(id, azimuth_rad, width, TearStrength::random(rng))
    };
    let neck_azimuth = brng.random_range(0.0..0.2);
    let strips = [
        spec(StripId::Neck, neck_azimuth, &mut brng),
        spec(
            StripId::Right,
            -std::f32::consts::FRAC_PI_2 + brng.random_range(-0.2..0.2),
            &mut brng,
        ),
        spec(StripId::Left, std::f32::consts::FRAC_PI_2, &mut brng),
    ];
    let neck_spec = NeckSpec::random(&mut brng);
    let pulp_crush_n = brng.random_range(12.0..16.0);
    let n_d = distractor_count(cfg, &mut brng);
    let mut drng = ChaCha8Rng::seed_from_u64(brng.random());
    // The hand and the expert: the episode's stream.
    let mut rng = Salt::PeelNeckExpert.rng(seed);
    let grip_depth_frac = rng.random_range(0.6..0.75);
    let yaw_jitter = rng.random_range(-0.3..0.3);

    // Where the banana is before and after the push (the left hand as commanded; World::new puts
    // it there exactly).
    let left_iso = crate::world::pose_to_iso(&left0.pose);
    let banana_rot = Rotation::from_rotation_z(yaw) * Rotation::from_rotation_y(-lean);
    let grip_world = grip_in_hand(&left_iso);
    let before = gripped_banana_pose(&shape, banana_rot, grip_world, 0.25);
    let (top, tangent) = shape.axis_at(shape.length_m);
    let tip_local = top + tangent * (shape.neck_length_m + shape.thickness_m * 0.3);
    let grasp_local = tip_local - tangent * (grip_depth_frac * shape.neck_length_m);
    // Push*: the banana turns in the left grip so that the grasp point moves 30 mm to the left.
    let (push_axis, angle) = push_turn(grip_world, before.transform_point(grasp_local));
    let banana_pose = rotate_about(before, grip_world, push_axis, angle);
    // The grasp on the pushed neck: tool z down the neck, closing axis across the bend direction.
    let axis_w = banana_pose.rotation * tangent;
    let (bend_axis_local, n_local) = bend_frame(&shape, neck_azimuth);
    let z = -axis_w;
    let x = Rotation::from_axis_angle(axis_w, yaw_jitter) * (banana_pose.rotation * bend_axis_local);
    let y = z.cross(x);
    let grasp_rot = Rotation::from_mat3(&Matrix::from_cols(x, y, z)).normalize();
    let grasp = Pose::from_parts(banana_pose.transform_point(grasp_local), grasp_rot);
    let right0 = ArmState {
        pose: pose_of(grasp.translation, grasp.rotation),
        gripper: PRESHAPE,
    };

    let init = Bimanual::new(left0, right0);
    let mut world = start_world(cfg, seed, Salt::PeelNeckWorld, &init, table)?;
    stiff_grip_contacts(&mut world);
    world.set_gripper_max_force(ArmSide::Right, cfg.neck_grip_force_n);
    let left_iso = world.tool_iso(ArmSide::Left);
    let mut banana = objects::add_banana(&mut world.physics, &shape, banana_pose);
    peel::hinge_neck(&mut world.physics, &mut banana, neck_spec);
    banana.pulp_crush_force_n = pulp_crush_n;
    fix_to_left_hand(&mut world, &left_iso, banana.body, banana_pose);
    for spec in &strips {
        let strip = peel::add_strip(&mut world.physics, banana.body, &shape, spec);
        world.scene.strips.push(strip);
    }
    let pivot_b = banana.neck_base_local();
    world.scene.banana = Some(banana);
    let lp = left0.pose.position_m;
    let rp = right0.pose.position_m;
    let avoid = [[lp[0], lp[1]], [rp[0], rp[1]], [0.25, -0.05], [-0.32, -0.05]];
    world.scene.distractors = objects::add_distractors(&mut world.physics, n_d, &avoid, 0.09, &mut drng);
    // Close on the neck (GraspNeck's last ticks; not recorded).
    let left = ArmTarget::from(left0);
    let closed = ArmTarget {
        pose: right0.pose,
        gripper: 1.0,
    };
    for _ in 0..2 {
        world.step_tick(&Bimanual::new(left, closed))?;
    }
    let expert = peel_neck_expert(&world, &mut rng, pivot_b, (bend_axis_local, n_local), left);
    let look_start_m = world.tool_iso(ArmSide::Right).translation;
    Ok(TaskSetup::new(world, expert, ArmSide::Right, look_start_m))
}
