//! The start state the peeling subtasks share: the banana after PeelNeck in the left hand, with
//! its right and left strips, at the stage the peeling has reached (ReachRight and PeelRight,
//! Reposition, ReachLeft and PeelLeft), and the frame in which the right hand takes a flap.
//!
//! # Start states
//! The banana hangs in the left hand as after PickUp (shape and grip vary as in GraspNeck), about
//! upright. The neck and its strip were peeled before the episode (the neck collider is gone and
//! the pale pulp under the neck strip shows); the right and left strips are on the banana, each
//! four segments from just below the neck to 40 % of its length, their top segments opened into
//! flaps (see [`crate::peel`]). The right strip faces the robot and the camera, the left one faces
//! away. From Reposition on, the right strip is gone (PeelRight tore it off; only its pulp
//! shows); after Reposition the left hand has rolled the banana about its tool axis by
//! 80-100 degrees and raised it 5-8 cm (`Repose`), so the banana lies about horizontally, its
//! neck towards the robot, and the left strip faces up (and the camera). Everything about the
//! banana (and its `Repose`) comes from the banana stream, so that several episodes can share
//! one banana ([`super::TaskConfig::banana_seed`]). The right hand's start is the subtask's.

use super::banana::{HeldBananaHand, fix_to_left_hand, grip_in_hand, gripped_banana_pose};
use super::motion::{hand_down_in, pose_of};
use super::{TaskConfig, distractor_count, start_world, stiff_grip_contacts};
use crate::error::SimError;
use crate::objects::{self, BananaShape};
use crate::peel::{self, StripSpec};
use crate::peel_state::{PeelStrip, StripId, TearStrength};
use crate::seeds::Salt;
use crate::world::{World, pose_to_iso};
use gcda_types::{ArmSide, ArmState, Bimanual};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// Everything random about the banana start of the peeling subtasks, drawn from the banana
/// stream so that several episodes can share one banana ([`TaskConfig::banana_seed`]).
#[derive(Debug, Clone)]
pub(crate) struct BananaStart {
    table: crate::render::Material,
    shape: BananaShape,
    /// The left hand's start, holding the banana upright (before Reposition).
    pub left0: ArmState,
    lean: f32,
    yaw: f32,
    grip_frac: f32,
    strips: [StripSpec; 3],
    pulp_crush_n: f32,
    distractor_rng: ChaCha8Rng,
    n_distractors: usize,
    /// The Reposition of this banana (its own stream: drawing it changes nothing above).
    repose: Repose,
}

impl BananaStart {
    /// The left hand's state at `stage` (rolled after Reposition).
    pub fn left_at(&self, stage: Stage) -> ArmState {
        match stage {
            Stage::LeftPeel => self.repose.apply(&self.left0),
            Stage::RightPeel | Stage::BeforeReposition => self.left0,
        }
    }
}

/// Draws the banana start of banana seed `seed`.
pub(crate) fn banana_start(seed: u64, cfg: &TaskConfig) -> BananaStart {
    let mut rng = Salt::PeelingBanana.rng(seed);
    let table = objects::random_table_in(cfg.backdrop, &mut rng);
    let shape = BananaShape::random(&mut rng);
    let left0 = HeldBananaHand::PEELING.draw(&mut rng);
    let bend = shape.length_m / shape.curvature_radius_m;
    // Top tilt = bend - lean, towards +x (the banana about upright, as in GraspNeck).
    let tilt = rng.random_range(-0.15..0.15);
    let lean = bend - tilt;
    let yaw = rng.random_range(-0.25..0.25);
    let width = rng.random_range(0.010..0.012);
    let flap = rng.random_range(0.96..1.08);
    let spec = |id, azimuth_rad: f32, present: bool, rng: &mut ChaCha8Rng| StripSpec {
        id,
        azimuth_rad,
        width_m: width,
        segments: 4,
        opened: true,
        flap_angle_rad: flap,
        present,
        strength: TearStrength::random(rng),
    };
    // Azimuth -pi/2 is the banana frame's -y: it faces the robot and the camera. The right peel
    // faces them, the left peel faces away (Reposition would turn it round), and the neck strip
    // ran along the concave side between them.
    let strips = [
        spec(StripId::Neck, 0.1, false, &mut rng),
        spec(
            StripId::Right,
            -std::f32::consts::FRAC_PI_2 + rng.random_range(-0.2..0.2),
            true,
            &mut rng,
        ),
        spec(StripId::Left, std::f32::consts::FRAC_PI_2, true, &mut rng),
    ];
    let pulp_crush_n = rng.random_range(12.0..16.0);
    let n_distractors = distractor_count(cfg, &mut rng);
    BananaStart {
        table,
        shape,
        left0,
        lean,
        yaw,
        grip_frac: 0.25,
        strips,
        pulp_crush_n,
        distractor_rng: ChaCha8Rng::seed_from_u64(rng.random()),
        n_distractors,
        repose: Repose::random(seed),
    }
}

/// How far the peeling has got at the start of a subtask.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Stage {
    /// After PeelNeck: ReachRight and PeelRight.
    RightPeel,
    /// After PeelRight (the right strip is gone), the banana still upright: Reposition.
    BeforeReposition,
    /// After Reposition (the right strip is gone, the banana rolled): ReachLeft and PeelLeft.
    LeftPeel,
}

impl Stage {
    /// The stage a reach or peel of strip `id` starts from.
    pub fn of_strip(id: StripId) -> Stage {
        if id == StripId::Left {
            Stage::LeftPeel
        } else {
            Stage::RightPeel
        }
    }
}

/// The left hand's Reposition: a roll about its own tool axis (which points to the right, so the
/// roll turns the upright banana over towards the robot) and a lift, drawn from the banana's own
/// stream (so [`TaskConfig::banana_seed`] shares it between ReachLeft episodes).
///
/// Paper-silent; chosen so that the left strip, which faces away at the start, faces up and
/// towards the camera with its flap opening towards the right hand: a roll of 80-100 degrees is
/// the UR5's last wrist joint alone, the banana is rotated, never re-grasped (the paper: "the
/// banana is rotated rather than re-grasped"), and with the strip on top the finger between flap
/// and pulp is the lower one, as the paper names ReachLeft's effective end-effector. The 5-8 cm
/// lift keeps the now horizontal banana above objects on the table (at most 8 cm high).
///
/// Known limit: the roll does not also yaw the hand (neck towards the right arm): with that yaw
/// the left arm's path crosses its wrist singularity and the strip tears (see the README).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Repose {
    /// Roll about the left tool's `z` axis after the turn, radians.
    pub roll_rad: f32,
    /// Lift of the left hand, metres.
    pub raise_m: f32,
    /// Horizontal shift of the left hand, metres.
    pub shift_m: [f32; 2],
}

impl Repose {
    fn random(banana_seed: u64) -> Repose {
        Repose::draw(&mut Salt::Repose.rng(banana_seed))
    }

    /// Draws a Reposition from `rng`.
    pub fn draw(rng: &mut ChaCha8Rng) -> Repose {
        Repose {
            roll_rad: rng.random_range(1.40..1.75),
            raise_m: rng.random_range(0.05..0.08),
            shift_m: [rng.random_range(-0.02..0.02), rng.random_range(-0.03..0.0)],
        }
    }

    /// The left hand's state after the Reposition of a hand that held the banana at `left0`.
    pub fn apply(&self, left0: &ArmState) -> ArmState {
        let iso = pose_to_iso(&left0.pose);
        let axis = (iso.rotation * Vector::Z).normalize_or(Vector::X);
        let rot = Rotation::from_axis_angle(axis, self.roll_rad) * iso.rotation;
        let pos = iso.translation + Vector::new(self.shift_m[0], self.shift_m[1], self.raise_m);
        ArmState {
            pose: pose_of(pos, rot),
            gripper: left0.gripper,
        }
    }
}

/// Builds the world of a banana start at `stage` with the right hand at `right0`.
pub(crate) fn build_world(
    b: &BananaStart,
    stage: Stage,
    right0: ArmState,
    seed: u64,
    cfg: &TaskConfig,
) -> Result<World, SimError> {
    let init = Bimanual::new(b.left_at(stage), right0);
    let mut world = start_world(cfg, seed, Salt::PeelingWorld, &init, b.table)?;
    if stage == Stage::LeftPeel {
        // The left flap lies across the table from the right arm: start it elbow high (upper arm
        // raised, forearm reaching down to the wrist) instead of `World::new`'s wrist-high branch,
        // whose wrist links hang below the flange and sweep through the banana and its strip on
        // the way, and whose nearest-branch path to the flap can cross a wrist singularity
        // (measured, 50 episodes of seed 7007: all 3 ReachLeft failures were links or the palm
        // hitting the banana or the strip; none with this start).
        world.start_elbow_high(ArmSide::Right)?;
    }
    // Pinching a peel between two dynamic fingers is a dynamic-dynamic contact: rapier's default
    // softness for those (30 Hz) lets 2.5 N push a pad millimetres into the peel and through it;
    // 150 Hz keeps the 6 N pinch about 1 mm deep in the 5 mm peel.
    stiff_grip_contacts(&mut world);
    world.set_gripper_max_force(ArmSide::Right, cfg.peel_grip_force_n);
    let banana_rot = Rotation::from_rotation_z(b.yaw) * Rotation::from_rotation_y(-b.lean);
    let left_iso = world.tool_iso(ArmSide::Left);
    let banana_pose = match stage {
        Stage::RightPeel => gripped_banana_pose(&b.shape, banana_rot, grip_in_hand(&left_iso), b.grip_frac),
        Stage::BeforeReposition | Stage::LeftPeel => {
            // The same grip as in the upright hold, carried along by the (repositioned) hand.
            let hold = pose_to_iso(&b.left0.pose);
            let upright = gripped_banana_pose(&b.shape, banana_rot, grip_in_hand(&hold), b.grip_frac);
            left_iso * (hold.inverse() * upright)
        }
    };
    let mut banana = objects::add_banana(&mut world.physics, &b.shape, banana_pose);
    // The neck was peeled with its strip (PeelNeck): remove it.
    world.physics.remove_collider(banana.neck);
    banana.neck_peeled = true;
    banana.pulp_crush_force_n = b.pulp_crush_n;
    fix_to_left_hand(&mut world, &left_iso, banana.body, banana_pose);
    for spec in &b.strips {
        let mut spec = *spec;
        if stage != Stage::RightPeel && spec.id == StripId::Right {
            // PeelRight has torn the right strip off: only its pulp shows.
            spec.present = false;
        }
        let strip = peel::add_strip(&mut world.physics, banana.body, &b.shape, &spec);
        world.scene.strips.push(strip);
    }
    let lp = b.left0.pose.position_m;
    let mut avoid = vec![[lp[0], lp[1]], [0.25, -0.05], [-0.32, -0.05]];
    if stage != Stage::RightPeel {
        // The rolled banana lies about horizontally (before Reposition: will lie): keep objects
        // from under its length too.
        let rolled = pose_to_iso(&b.left_at(Stage::LeftPeel).pose) * (left_iso.inverse() * banana_pose);
        for frac in [0.25, 0.6, 1.0] {
            let p = rolled.transform_point(b.shape.axis_at(frac * b.shape.length_m).0);
            avoid.push([p.x, p.y]);
        }
    }
    world.scene.banana = Some(banana);
    let mut drng = b.distractor_rng.clone();
    world.scene.distractors =
        objects::add_distractors(&mut world.physics, b.n_distractors, &avoid, 0.09, &mut drng);
    Ok(world)
}

/// The strip `id` of the world.
pub(crate) fn strip_of(world: &World, id: StripId) -> Option<&PeelStrip> {
    world.scene.strip(id)
}

/// The peel/pulp border of strip `id` (the middle of its flap's inner face at the top edge), where
/// the operator looks in the peeling subtasks.
pub(crate) fn border(world: &World, id: StripId) -> Option<Vector> {
    strip_of(world, id)
        .and_then(|s| s.border_in_world(&world.physics))
        .map(|(b, _)| b)
}

/// Grasp frame at the flap of strip `id`: tool `z` down the flap, tool `x` along the flap's
/// outward normal (ReachRight: finger 0, on tool `-x`, goes between flap and pulp) or against it
/// (ReachLeft: finger 1 goes between flap and pulp).
///
/// Paper-silent: the two fingers are alike, so the choice only decides which finger index is the
/// effective one and how the wrist turns on the way (with finger 0 between flap and pulp the
/// ReachLeft expert measured 0.925 over 40 episodes, with finger 1 0.94 over 50).
pub(crate) fn flap_rot(id: StripId, flap: &Pose) -> Rotation {
    let z = -(flap.rotation * Vector::Z);
    let sign = if id == StripId::Left { -1.0 } else { 1.0 };
    let x = flap.rotation * Vector::Y * sign;
    let y = z.cross(x);
    Rotation::from_mat3(&Matrix::from_cols(x, y, z)).normalize()
}

/// The right hand parked away from the banana, tool down, open: the start of the Reach* subtasks
/// and the right hand during Reposition.
pub(crate) fn parked_right_hand(rng: &mut ChaCha8Rng) -> ArmState {
    hand_down_in(rng, 0.18..0.28, -0.10..0.02, 0.30..0.40, -0.4..0.4)
}
