//! The peeling subtasks after PeelNeck: ReachRight, PeelRight, Reposition, ReachLeft, PeelLeft.
//!
//! # Start states
//! The banana hangs in the left hand as after PickUp (shape and grip vary as in GraspNeck), about
//! upright. The neck and its strip were peeled before the episode (the neck collider is gone and
//! the pale pulp under the neck strip shows); the right and left strips are on the banana, each
//! four segments from just below the neck to 40 % of its length, their top segments opened into
//! flaps (see [`crate::peel`]). The right strip faces the robot and the camera, the left one faces
//! away.
//! - ReachRight: the right hand starts 0.3-0.4 m away, tool down (normal case), or already at the
//!   flap but 2-4 cm to its left or right in the left camera image, 2.5 mm clear of the flap's
//!   plane (the hard-to-reach cases, [`HardToReachCase`]: the paper's "missed the target peel").
//! - PeelRight: the end state of the ReachRight expert on the same seed (run unrecorded).
//! - Reposition: the right strip has been peeled off (PeelRight; only its pulp shows), the right
//!   hand is parked away as in ReachRight; the left hand still holds the banana upright.
//! - ReachLeft: the state after Reposition: the right strip is gone and the left hand has rolled
//!   the banana about its tool axis by 80-100 degrees and raised it 5-8 cm (see `Repose`), so
//!   the banana lies about horizontally, its neck towards the robot, and the left strip faces up
//!   (and the camera). The right hand starts as in ReachRight, with the same hard-to-reach cases.
//! - PeelLeft: the end state of the ReachLeft expert on the same seed (run unrecorded).
//!
//! # Geometry of the reach (paper-silent, chosen so that the paper's naming holds)
//! The hand reaches along the flap, the tool axis pointing down the flap into the gap between
//! flap and pulp, its closing axis along the flap's normal: finger 0 slides between flap and
//! pulp, finger 1 stays outside. In ReachRight the flap opens upwards and towards the robot, away
//! from the pulp, so the tool points down and away from the robot and finger 0 (on the pulp side)
//! is the *upper* finger, the paper's effective end-effector of ReachRight. In ReachLeft the strip
//! faces up, the flap opens upwards away from the pulp below it, and finger 0 is the *lower*
//! finger, the paper's effective end-effector of ReachLeft ("the lower end-effector"). The goal
//! puts finger 0's pad on the flap's inner face, 5-7 mm below its top edge (the peel/pulp border),
//! resting on it.
//!
//! # Scores (appendix "Scoring criteria", tolerances are ours)
//! - ReachRight / ReachLeft: 1 if the effective (upper / lower) finger's pad tip is within
//!   [`BORDER_TOLERANCE_M`] of the border point and touches the flap, the flap is still on the
//!   strip and the pulp is intact; else 0.
//! - PeelRight / PeelLeft: 1 if every segment of the strip has come off the pulp; 0.5 if the strip
//!   peeled or tore but its bottom is still attached; 0 if nothing tore or the pulp broke.
//! - Reposition (not scored in the paper, "an evaluation metric would be ambiguous"; ours follows
//!   its purpose, "so that the right hand can reach the left peel"): 1 if the right arm can reach
//!   ReachLeft's goal at the left flap (the IK has a solution), the left strip faces up (its
//!   normal within 60 degrees of `+z`) and the camera, the banana touches neither the table nor
//!   an object, and the left strip and the pulp are intact; else 0.

use super::{
    Approach, ClosedPull, ExpertCommand, HeldBananaHand, Phase, TaskConfig, TaskSetup, clamp_norm, hold,
    pose_of, random_approach, tool_down, touching,
};
use crate::error::SimError;
use crate::objects::{self, BananaShape};
use crate::peel::{self, PeelStrip, StripId, StripSpec, TearStrength};
use crate::world::{ArmTarget, World, WorldConfig, pose_to_iso};
use gcda_types::{ArmSide, ArmState, Bimanual, HardToReachCase};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// How close the effective fingertip must be to the peel/pulp border for ReachRight, metres.
/// The fingertip must also touch the flap; 8 mm is a bit more than the expert's aim point
/// (5-7 mm below the edge, where the finger fits between flap and pulp) and under a 1 cm miss
/// beside the peel (which puts the tip at least 10 mm from the border).
pub const BORDER_TOLERANCE_M: f32 = 0.008;
/// The effective finger of ReachRight: finger 0 (tool `-x`), the upper one at the goal.
pub const REACH_RIGHT_FINGER: usize = 0;
/// The effective finger of ReachLeft: finger 1 (tool `+x`), the one between flap and pulp, which
/// with the left strip facing up is the lower one at the goal.
pub const REACH_LEFT_FINGER: usize = 1;
/// Gripper command while reaching: pads 10.5 mm apart, the flap (5 mm) fits between them.
const REACH_GRIPPER: f32 = 0.85;

/// How far the reaching pad stays off the flap's inner face while it slides down, metres.
const CLEAR_M: f32 = 0.0025;
/// How far the reaching pad presses into the flap's inner face, metres: none (the pad rests on
/// it; with the contact stiffness below even 0.2 mm pushes about 1 N, near the peel force).
const PRESS_M: f32 = 0.0;

/// Everything random about the banana start of ReachRight/PeelRight, drawn from the banana
/// stream so that several episodes can share one banana ([`TaskConfig::banana_seed`]).
#[derive(Debug, Clone)]
struct BananaStart {
    table: crate::render::Material,
    shape: BananaShape,
    left0: ArmState,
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
    fn left_at(&self, stage: Stage) -> ArmState {
        match stage {
            Stage::LeftPeel => self.repose.apply(&self.left0),
            Stage::RightPeel | Stage::BeforeReposition => self.left0,
        }
    }
}

fn banana_start(seed: u64, cfg: &TaskConfig) -> BananaStart {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xba7a_7ee1);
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
    let n_distractors = rng.random_range(cfg.distractors[0]..=cfg.distractors[1].max(cfg.distractors[0]));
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
enum Stage {
    /// After PeelNeck: ReachRight and PeelRight.
    RightPeel,
    /// After PeelRight (the right strip is gone), the banana still upright: Reposition.
    BeforeReposition,
    /// After Reposition (the right strip is gone, the banana rolled): ReachLeft and PeelLeft.
    LeftPeel,
}

impl Stage {
    /// The stage a reach or peel of strip `id` starts from.
    fn of_strip(id: StripId) -> Stage {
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
        Repose::draw(&mut ChaCha8Rng::seed_from_u64(banana_seed ^ 0x4e90_5e00))
    }

    fn draw(rng: &mut ChaCha8Rng) -> Repose {
        Repose {
            roll_rad: rng.random_range(1.40..1.75),
            raise_m: rng.random_range(0.05..0.08),
            shift_m: [rng.random_range(-0.02..0.02), rng.random_range(-0.03..0.0)],
        }
    }

    /// The left hand's state after the Reposition of a hand that held the banana at `left0`.
    fn apply(&self, left0: &ArmState) -> ArmState {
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
fn build_world(
    b: &BananaStart,
    stage: Stage,
    right0: ArmState,
    seed: u64,
    cfg: &TaskConfig,
) -> Result<World, SimError> {
    let wcfg = WorldConfig {
        seed: seed ^ 0x5eed_9ee1,
        ..cfg.world
    };
    let mut world = World::new(wcfg, &Bimanual::new(b.left_at(stage), right0), b.table)?;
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
    world.physics.integration_parameters.contact_softness =
        SpringCoefficients::new(super::GRIP_CONTACT_HZ, super::GRIP_CONTACT_DAMPING);
    world.set_gripper_max_force(ArmSide::Right, cfg.peel_grip_force_n);
    let banana_rot = Rotation::from_rotation_z(b.yaw) * Rotation::from_rotation_y(-b.lean);
    let left_iso = world.tool_iso(ArmSide::Left);
    let banana_pose = match stage {
        Stage::RightPeel => {
            let grip_world = left_iso.translation - (left_iso.rotation * Vector::Z) * 0.015;
            let (grip_local, _) = b.shape.axis_at(b.grip_frac * b.shape.length_m);
            Pose::from_parts(grip_world - banana_rot * grip_local, banana_rot)
        }
        Stage::BeforeReposition | Stage::LeftPeel => {
            // The same grip as in the upright hold, carried along by the (repositioned) hand.
            let hold = pose_to_iso(&b.left0.pose);
            let grip_world = hold.translation - (hold.rotation * Vector::Z) * 0.015;
            let (grip_local, _) = b.shape.axis_at(b.grip_frac * b.shape.length_m);
            let upright = Pose::from_parts(grip_world - banana_rot * grip_local, banana_rot);
            left_iso * (hold.inverse() * upright)
        }
    };
    let mut banana = objects::add_banana(&mut world.physics, &b.shape, banana_pose);
    // The neck was peeled with its strip (PeelNeck): remove it.
    world.physics.remove_collider(banana.neck);
    banana.neck_peeled = true;
    banana.pulp_crush_force_n = b.pulp_crush_n;
    let hand_from_banana = left_iso.inverse() * banana_pose;
    world.physics.insert_impulse_joint(
        world.hand_body(ArmSide::Left),
        banana.body,
        FixedJointBuilder::new()
            .local_frame1(hand_from_banana)
            .local_frame2(Pose::IDENTITY)
            .contacts_enabled(false),
    );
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
fn strip_of(world: &World, id: StripId) -> Option<&PeelStrip> {
    world.scene.strip(id)
}

/// Grasp frame at the flap of strip `id`: tool `z` down the flap, tool `x` along the flap's
/// outward normal (ReachRight: finger 0, on tool `-x`, goes between flap and pulp) or against it
/// (ReachLeft: finger 1 goes between flap and pulp).
///
/// Paper-silent: the two fingers are alike, so the choice only decides which finger index is the
/// effective one and how the wrist turns on the way (with finger 0 between flap and pulp the
/// ReachLeft expert measured 0.925 over 40 episodes, with finger 1 0.94 over 50).
fn flap_rot(id: StripId, flap: &Pose) -> Rotation {
    let z = -(flap.rotation * Vector::Z);
    let sign = if id == StripId::Left { -1.0 } else { 1.0 };
    let x = flap.rotation * Vector::Y * sign;
    let y = z.cross(x);
    Rotation::from_mat3(&Matrix::from_cols(x, y, z)).normalize()
}

/// The TCP that puts finger 0's pad at `depth_m` below the border, `clear_m` off the flap's inner
/// face (negative: pressed in), with the gripper at `gripper`.
fn reach_tcp(world: &World, border: Vector, flap: &Pose, depth_m: f32, clear_m: f32, gripper: f32) -> Vector {
    let (z, y) = (flap.rotation * Vector::Z, flap.rotation * Vector::Y);
    let pad = border - z * depth_m - y * clear_m;
    pad + y * world.half_opening_m(ArmSide::Right, gripper)
}

/// ReachRight's and ReachLeft's expert: min-jerk approach to a few centimetres out along the
/// flap, then closed-loop last-inch reaching of finger 0 onto the flap's inner face at the border.
struct ReachExpert {
    strip: StripId,
    phase: Phase,
    approach: Approach,
    depth_m: f32,
    gain: f32,
    left: ArmTarget,
    last: ArmTarget,
}

impl ReachExpert {
    /// One closed-loop step towards the reach goal; returns the target and whether it converged.
    fn local_step(&self, world: &World) -> (ArmTarget, bool) {
        let Some((border, flap)) =
            strip_of(world, self.strip).and_then(|s| s.border_in_world(&world.physics))
        else {
            return (self.last, true);
        };
        let rot = flap_rot(self.strip, &flap);
        let z = flap.rotation * Vector::Z;
        let meas = world.tool_iso(ArmSide::Right).translation;
        let press = reach_tcp(world, border, &flap, self.depth_m, -PRESS_M, REACH_GRIPPER);
        let converged = (press - meas).length() < 0.0012;
        // Misalignment from the line the pad slides down, CLEAR_M off the flap's inner face.
        let clear = reach_tcp(world, border, &flap, self.depth_m, CLEAR_M, REACH_GRIPPER);
        let e = clear - meas;
        let axial = z * e.dot(z);
        let lateral = e - axial;
        // Height of the fingertips above the flap's top edge, along the flap.
        let above = (meas - border).dot(z);
        let next = if converged {
            press
        } else if lateral.length() > 0.003 {
            if above < 0.008 {
                // Beside the flap (a missed reach): back out along the flap first.
                meas + z * (0.012 - above).clamp(0.0, 0.012)
            } else {
                // Line up with the flap above its edge.
                meas + clamp_norm(lateral * self.gain, 0.010) + z * (0.015 - above).clamp(-0.01, 0.01)
            }
        } else {
            // In line: slide down along the flap, clear of it until the last 3 mm, then rest on it.
            let goal = if axial.length() > 0.003 { clear } else { press };
            let e = goal - meas;
            let ax = z * e.dot(z);
            meas + (e - ax) * self.gain.max(0.8) + clamp_norm(ax, 0.008)
        };
        (
            ArmTarget {
                pose: pose_of(next, rot),
                gripper: REACH_GRIPPER,
            },
            converged,
        )
    }
}

impl super::Expert for ReachExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let look = strip_of(world, self.strip)
            .and_then(|s| s.border_in_world(&world.physics))
            .map(|(b, _)| b)
            .unwrap_or(Vector::ZERO);
        let mut done = false;
        let right = match self.phase {
            Phase::Approach(k) => {
                let (target, next) = self.approach.step(k);
                self.phase = next;
                target
            }
            Phase::Local(k) => {
                let (t, converged) = self.local_step(world);
                self.phase = if converged || k >= 25 {
                    Phase::Close(0)
                } else {
                    Phase::Local(k + 1)
                };
                t
            }
            // Hold one tick on the goal so the pad rests on the flap.
            Phase::Close(_) => {
                self.phase = Phase::Done;
                self.local_step(world).0
            }
            Phase::Lift(_) | Phase::Done => {
                done = true;
                self.last
            }
        };
        self.last = right;
        ExpertCommand {
            targets: Bimanual::new(self.left, right),
            look_at_m: look,
            done,
        }
    }
}

/// The right hand's start for a reach of strip `id`: away and tool down (normal), or at the flap
/// but beside it.
fn reach_setup(
    id: StripId,
    seed: u64,
    cfg: &TaskConfig,
) -> Result<(World, ReachExpert, HardToReachCase), SimError> {
    let case = cfg.case.unwrap_or(HardToReachCase::Normal);
    let bstart = banana_start(cfg.banana_seed.unwrap_or(seed), cfg);
    let stage = Stage::of_strip(id);
    let stream = if id == StripId::Left {
        0x7eac_1ef7
    } else {
        0x7eac_4419
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ stream);
    let far = parked_right_hand(&mut rng);
    let depth_m = rng.random_range(0.005..0.007);
    let mut world = build_world(&bstart, stage, far, seed, cfg)?;
    if case != HardToReachCase::Normal {
        // Where the reach would end, then the same pose 2-4 cm beside the flap, on the side the
        // case names as seen in the left image, 2 mm clear of its plane.
        let (border, flap) = strip_of(&world, id)
            .and_then(|s| s.border_in_world(&world.physics))
            .ok_or(SimError::InvalidConfig {
                field: "case",
                value: format!("{case:?}"),
                expected: "a banana with the target strip",
            })?;
        let goal = reach_tcp(&world, border, &flap, depth_m, CLEAR_M, REACH_GRIPPER);
        let across = flap.rotation * Vector::X;
        let u = |p: Vector| world.rig.eyes.left.project(p).map(|uv| uv[0]).unwrap_or(0.0);
        let left_sign = if u(border + across * 0.02) < u(border) {
            1.0
        } else {
            -1.0
        };
        let sign = if case == HardToReachCase::FromLeft {
            left_sign
        } else {
            -left_sign
        };
        let off = across * (sign * rng.random_range(0.02..0.04))
            + (flap.rotation * Vector::Z) * rng.random_range(-0.002..0.004);
        let rot = Rotation::from_rotation_z(rng.random_range(-0.05..0.05)) * flap_rot(id, &flap);
        let start = ArmState {
            pose: pose_of(goal + off, rot),
            gripper: REACH_GRIPPER,
        };
        world = build_world(&bstart, stage, start, seed, cfg)?;
    }
    let left = ArmTarget::from(bstart.left_at(stage));
    let h = Bimanual::new(left, hold(&world, ArmSide::Right));
    world.step_tick(&h)?;
    let start = world.tool_iso(ArmSide::Right);
    let (border, flap) = strip_of(&world, id)
        .and_then(|s| s.border_in_world(&world.physics))
        .unwrap_or((Vector::ZERO, Pose::IDENTITY));
    let mut expert = ReachExpert {
        strip: id,
        phase: Phase::Local(0),
        approach: random_approach(&mut rng, start, start, 0.0, 0.0),
        depth_m,
        gain: rng.random_range(0.6..0.85),
        left,
        last: hold(&world, ArmSide::Right),
    };
    if case == HardToReachCase::Normal {
        expert.approach = reach_approach(&world, &mut rng, id, (border, &flap), depth_m);
        expert.phase = Phase::Approach(0);
    }
    Ok((world, expert, case))
}

/// The normal reach's approach from the right hand's pose: to 4-7 cm out along the flap of strip
/// `id` (border and flap pose given), a few millimetres off, the gripper opening at once and
/// pre-shaped on the way.
fn reach_approach(
    world: &World,
    rng: &mut ChaCha8Rng,
    id: StripId,
    (border, flap): (Vector, &Pose),
    depth_m: f32,
) -> Approach {
    let z = flap.rotation * Vector::Z;
    let aim = reach_tcp(world, border, flap, depth_m, CLEAR_M, REACH_GRIPPER)
        + z * rng.random_range(0.04..0.07)
        + Vector::new(
            rng.random_range(-0.005..0.005),
            rng.random_range(-0.005..0.005),
            rng.random_range(-0.005..0.005),
        );
    let goal = Pose::from_parts(aim, flap_rot(id, flap));
    random_approach(rng, world.tool_iso(ArmSide::Right), goal, 0.0, REACH_GRIPPER)
}

/// ReachRight (`id = Right`) or ReachLeft (`id = Left`): see the module doc.
pub(super) fn setup_reach(id: StripId, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let (world, expert, case) = reach_setup(id, seed, cfg)?;
    Ok(TaskSetup {
        look_start_m: world.tool_iso(ArmSide::Right).translation,
        world,
        expert: Box::new(expert),
        effective_arm: ArmSide::Right,
        effective_finger: Some(reach_finger(id)),
        case,
    })
}

/// The effective finger of the reach of strip `id`.
fn reach_finger(id: StripId) -> usize {
    if id == StripId::Left {
        REACH_LEFT_FINGER
    } else {
        REACH_RIGHT_FINGER
    }
}

/// PeelRight's and PeelLeft's expert: close on the flap keeping the pinch centred on it (local),
/// then a min-jerk pull 3-4 cm out along the flap (the direction the pinch's friction holds; a
/// pull across the pads would only push the fingers open) followed by 8-11 cm down the banana
/// (towards its bottom) and away from it (global).
struct PeelExpert {
    strip: StripId,
    phase: Phase,
    depth_m: f32,
    out_len_m: f32,
    out_ticks: usize,
    pull_len_m: f32,
    pull_out: f32,
    pull_ticks: usize,
    pull: Option<ClosedPull>,
    /// Hold the closed pinch one more tick before the pull (PeelRight). PeelLeft starts pulling
    /// at the tick the gripper is closed: paper-silent; every held tick adds actuation noise and
    /// creep to a rigid 6 N pinch on a flap hinged at a joint that tears at 1-1.7 N of shear; over
    /// 8 episodes of seed 6006 the held tick tore the first link in 2 episodes (score 0.5) that
    /// peel fully without it. PeelRight keeps the held tick.
    hold_closed: bool,
    left: ArmTarget,
    last: ArmTarget,
}

impl super::Expert for PeelExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let strip = strip_of(world, self.strip);
        let border = strip.and_then(|s| s.border_in_world(&world.physics));
        let look = border.map(|(b, _)| b).unwrap_or(Vector::ZERO);
        let mut done = false;
        let right = match self.phase {
            Phase::Approach(_) | Phase::Local(_) | Phase::Close(_) => {
                let k = match self.phase {
                    Phase::Close(k) => k,
                    _ => 0,
                };
                // Close in steps, keeping the inner pad on the flap's inner face while the outer
                // one comes in, then centre the pinch on the flap (closed loop on the flap pose).
                const CLOSE: [f32; 3] = [0.92, 0.97, 1.0];
                let g = CLOSE[k.min(CLOSE.len() - 1)];
                let t = match border {
                    Some((b, flap)) => {
                        let ht = strip.map(|s| s.half_extents_m[1]).unwrap_or(0.0015);
                        let z = flap.rotation * Vector::Z;
                        let y = flap.rotation * Vector::Y;
                        let pad = b - z * self.depth_m;
                        let tcp = if g < 1.0 {
                            pad + y * world.half_opening_m(ArmSide::Right, g)
                        } else {
                            pad + y * ht
                        };
                        ArmTarget {
                            pose: pose_of(tcp, flap_rot(self.strip, &flap)),
                            gripper: g,
                        }
                    }
                    None => self.last,
                };
                // PeelRight holds the closed pinch one more tick; PeelLeft pulls right away (see
                // `PeelExpert::hold_closed`).
                let end = if self.hold_closed {
                    CLOSE.len()
                } else {
                    CLOSE.len() - 1
                };
                self.phase = if k >= end {
                    Phase::Lift(0)
                } else {
                    Phase::Close(k + 1)
                };
                t
            }
            Phase::Lift(k) => {
                let pull = match self.pull {
                    Some(p) => p,
                    None => {
                        // First out along the flap (the pinch's friction carries that pull, and it
                        // lifts the strip off the pulp), then down the banana and away from it.
                        let start = world.tool_iso(ArmSide::Right);
                        let (flap_z, rest) = match (
                            border,
                            strip.and_then(|s| s.rest_pose_in_world(&world.physics, 1)),
                        ) {
                            (Some((_, f)), Some(r)) => (f.rotation * Vector::Z, r),
                            _ => (Vector::Z, Pose::IDENTITY),
                        };
                        let mid =
                            Pose::from_parts(start.translation + flap_z * self.out_len_m, start.rotation);
                        let dir = (-(rest.rotation * Vector::Z)
                            + (rest.rotation * Vector::Y) * self.pull_out)
                            .normalize_or(-Vector::Z);
                        let goal = Pose::from_parts(mid.translation + dir * self.pull_len_m, start.rotation);
                        let p = ClosedPull::new(start, mid, goal, self.out_ticks, self.pull_ticks);
                        self.pull = Some(p);
                        p
                    }
                };
                let (target, last) = pull.step(k);
                self.phase = if last { Phase::Done } else { Phase::Lift(k + 1) };
                target
            }
            Phase::Done => {
                done = true;
                self.last
            }
        };
        self.last = right;
        ExpertCommand {
            targets: Bimanual::new(self.left, right),
            look_at_m: look,
            done,
        }
    }
}

/// PeelRight (`id = Right`) or PeelLeft (`id = Left`): the end state of a ReachRight (ReachLeft)
/// demonstration of the same seed (run unrecorded), then the peel expert.
pub(super) fn setup_peel(id: StripId, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let reach_cfg = TaskConfig { case: None, ..*cfg };
    let (mut world, mut reach, _) = reach_setup(id, seed, &reach_cfg)?;
    for _ in 0..cfg.max_ticks {
        let mut cmd = super::Expert::step(&mut reach, &world);
        if cmd.done {
            break;
        }
        super::limit_command(&world, &mut cmd.targets);
        // As the recorded reach of this seed does (`collect::run_episode`): a refused tick holds.
        super::step_or_hold(&mut world, &cmd.targets)?;
    }
    let stream = if id == StripId::Left {
        0x9ee1_1ef7
    } else {
        0x9ee1_0417
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ stream);
    let expert = peel_expert(&world, &mut rng, id, reach.depth_m, reach.left);
    Ok(TaskSetup {
        look_start_m: world.tool_iso(ArmSide::Right).translation,
        world,
        expert: Box::new(expert),
        effective_arm: ArmSide::Right,
        effective_finger: None,
        case: HardToReachCase::Normal,
    })
}

/// ReachRight's (`id = Right`) or ReachLeft's (`id = Left`) score (see the module doc).
pub(super) fn score_reach(world: &World, id: StripId) -> f32 {
    let (Some(strip), Some(banana)) = (strip_of(world, id), world.scene.banana.as_ref()) else {
        return 0.0;
    };
    let Some((border, _)) = strip.border_in_world(&world.physics) else {
        return 0.0;
    };
    let k = reach_finger(id);
    let tip = world.fingertip_m(ArmSide::Right, k);
    let finger = world.finger_colliders(ArmSide::Right)[k];
    let near = (tip - border).length() < BORDER_TOLERANCE_M;
    let touch = touching(world, finger, strip.segments[0].collider);
    let intact = !strip.changed() && !banana.pulp_broken;
    if near && touch && intact { 1.0 } else { 0.0 }
}

/// PeelRight's or PeelLeft's score (see the module doc).
pub(super) fn score_peel(world: &World, id: StripId) -> f32 {
    let (Some(strip), Some(banana)) = (world.scene.strip(id), world.scene.banana.as_ref()) else {
        return 0.0;
    };
    if banana.pulp_broken {
        0.0
    } else if strip.entirely_torn() {
        1.0
    } else if strip.changed() {
        0.5
    } else {
        0.0
    }
}

/// Reposition's expert (global only): a min-jerk roll and lift of the left hand to the banana's
/// `Repose` (8-12 ticks, a small bow through a via point), the right hand holding still.
struct RepositionExpert {
    k: usize,
    approach: Approach,
    /// The consecutive run's right hand: let go of the peeled strip and move away to a parked
    /// pose before the roll (`None`: it starts parked, as in Reposition's start state).
    retreat: Option<Approach>,
    right: ArmTarget,
    last: ArmTarget,
}

impl super::Expert for RepositionExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let look = strip_of(world, StripId::Left)
            .and_then(|s| s.border_in_world(&world.physics))
            .map(|(b, _)| b)
            .unwrap_or(Vector::ZERO);
        let back = self.retreat.map_or(0, |r| r.ticks);
        let done = self.k >= back + self.approach.ticks;
        if !done {
            match self.retreat {
                Some(r) if self.k < back => {
                    let (pose, gripper) = r.at(self.k);
                    self.right = ArmTarget { pose, gripper };
                }
                _ => {
                    let (pose, gripper) = self.approach.at(self.k - back);
                    self.last = ArmTarget { pose, gripper };
                }
            }
            self.k += 1;
        }
        ExpertCommand {
            targets: Bimanual::new(self.last, self.right),
            look_at_m: look,
            done,
        }
    }
}

/// The right hand parked away from the banana, tool down, open: the start of the Reach* subtasks
/// and the right hand during Reposition.
fn parked_right_hand(rng: &mut ChaCha8Rng) -> ArmState {
    ArmState {
        pose: tool_down(
            [
                rng.random_range(0.18..0.28),
                rng.random_range(-0.10..0.02),
                rng.random_range(0.30..0.40),
            ],
            rng.random_range(-0.4..0.4),
        ),
        gripper: 0.0,
    }
}

/// Reposition's roll of the left hand from `start` to `goal`: min-jerk over 8-12 ticks with a
/// small via bow, the gripper held at `gripper`.
fn roll_approach(rng: &mut ChaCha8Rng, start: Pose, goal: Pose, gripper: f32) -> Approach {
    Approach {
        start,
        goal,
        via_m: Vector::new(
            rng.random_range(-0.01..0.01),
            rng.random_range(-0.01..0.01),
            rng.random_range(0.0..0.02),
        ),
        ticks: rng.random_range(8..13),
        warp: rng.random_range(0.8..1.25),
        gripper_from: gripper,
        gripper_to: gripper,
    }
}

/// Reposition: the banana upright in the left hand after PeelRight (right strip gone, right hand
/// parked away as in ReachRight), then the left hand's roll (see the module doc and `Repose`).
pub(super) fn setup_reposition(seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let bstart = banana_start(cfg.banana_seed.unwrap_or(seed), cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x4e90_0417);
    let right0 = parked_right_hand(&mut rng);
    let mut world = build_world(&bstart, Stage::BeforeReposition, right0, seed, cfg)?;
    let left0 = ArmTarget::from(bstart.left0);
    let right = hold(&world, ArmSide::Right);
    world.step_tick(&Bimanual::new(left0, right))?;
    let start = world.tool_iso(ArmSide::Left);
    let goal = pose_to_iso(&bstart.left_at(Stage::LeftPeel).pose);
    let approach = roll_approach(&mut rng, start, goal, left0.gripper);
    let expert = RepositionExpert {
        k: 0,
        approach,
        retreat: None,
        right,
        last: hold(&world, ArmSide::Left),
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

/// ReachRight's (`id = Right`) or ReachLeft's (`id = Left`) expert for the consecutive run
/// ([`super::consecutive`]), the normal case from wherever the right hand is: the gripper opens
/// at once (it lets go of the strip the last peel pulled off), a min-jerk approach to 4-7 cm out
/// along the flap, then the closed-loop last inch. `None` without the strip.
pub(super) fn reach_expert_from(
    world: &World,
    id: StripId,
    rng: &mut ChaCha8Rng,
) -> Option<Box<dyn super::Expert>> {
    let (border, flap) = strip_of(world, id)?.border_in_world(&world.physics)?;
    let depth_m = rng.random_range(0.005..0.007);
    let approach = reach_approach(world, rng, id, (border, &flap), depth_m);
    Some(Box::new(ReachExpert {
        strip: id,
        phase: Phase::Approach(0),
        approach,
        depth_m,
        gain: rng.random_range(0.6..0.85),
        left: hold(world, ArmSide::Left),
        last: hold(world, ArmSide::Right),
    }))
}

/// The peel expert of strip `id` from the world as it is: the pinch `depth_m` below the border,
/// the pull's lengths and durations drawn from `rng`, the left hand holding at `left`.
fn peel_expert(
    world: &World,
    rng: &mut ChaCha8Rng,
    id: StripId,
    depth_m: f32,
    left: ArmTarget,
) -> PeelExpert {
    PeelExpert {
        strip: id,
        phase: Phase::Close(0),
        depth_m,
        out_len_m: rng.random_range(0.03..0.04),
        out_ticks: rng.random_range(3..5),
        pull_len_m: rng.random_range(0.08..0.11),
        pull_out: rng.random_range(0.6..0.9),
        pull_ticks: rng.random_range(6..9),
        pull: None,
        hold_closed: id != StripId::Left,
        left,
        last: hold(world, ArmSide::Right),
    }
}

/// PeelRight's or PeelLeft's expert for the consecutive run, from the world as the reach left it
/// (the pinch depth drawn as the reach expert draws its own).
pub(super) fn peel_expert_from(world: &World, id: StripId, rng: &mut ChaCha8Rng) -> Box<dyn super::Expert> {
    let depth_m = rng.random_range(0.005..0.007);
    Box::new(peel_expert(world, rng, id, depth_m, hold(world, ArmSide::Left)))
}

/// Reposition's expert for the consecutive run: the left hand's roll and lift ([`Repose`]) from
/// where it is, the roll's sense chosen so that the left strip ends up facing up (the banana of a
/// consecutive run may hang either way round in the hand). Before it, the right hand lets go of
/// the peeled strip and moves away (bowing out from the banana) to a pose drawn as in
/// Reposition's start state, where the right hand starts parked.
pub(super) fn reposition_expert_from(world: &World, rng: &mut ChaCha8Rng) -> Box<dyn super::Expert> {
    let mut repose = Repose::draw(rng);
    let start = world.tool_iso(ArmSide::Left);
    if let Some(rest) = strip_of(world, StripId::Left).and_then(|s| s.rest_pose_in_world(&world.physics, 1)) {
        let n = rest.rotation * Vector::Y;
        let axis = (start.rotation * Vector::Z).normalize_or(Vector::X);
        let up = |roll: f32| (Rotation::from_axis_angle(axis, roll) * n).z;
        if up(-repose.roll_rad) > up(repose.roll_rad) {
            repose.roll_rad = -repose.roll_rad;
        }
    }
    let left_now = world.state().left;
    let goal = pose_to_iso(&repose.apply(&left_now).pose);
    let approach = roll_approach(rng, start, goal, left_now.gripper);
    // The right hand opens and moves away first, bowing out from the banana.
    let tcp = world.tool_iso(ArmSide::Right);
    let centre = world
        .scene
        .banana
        .as_ref()
        .and_then(|b| b.middle_in_world(&world.physics))
        .unwrap_or(tcp.translation);
    let park = parked_right_hand(rng);
    let mut retreat = random_approach(rng, tcp, pose_to_iso(&park.pose), 0.0, 0.0);
    retreat.via_m = (tcp.translation - centre).normalize_or(Vector::Z) * 0.05 + Vector::Z * 0.03;
    Box::new(RepositionExpert {
        k: 0,
        approach,
        retreat: Some(retreat),
        right: hold(world, ArmSide::Right),
        last: hold(world, ArmSide::Left),
    })
}

/// Reposition's score (see the module doc): the right hand can reach the left flap, which faces up
/// and the camera, the banana touches nothing, the strip and the pulp are intact.
pub(super) fn score_reposition(world: &World) -> f32 {
    let (Some(strip), Some(banana)) = (strip_of(world, StripId::Left), world.scene.banana.as_ref()) else {
        return 0.0;
    };
    let (Some((border, flap)), Some(rest)) = (
        strip.border_in_world(&world.physics),
        strip.rest_pose_in_world(&world.physics, 1),
    ) else {
        return 0.0;
    };
    let normal = rest.rotation * Vector::Y;
    let camera = Vector::from_array(world.config.layout.camera.center_m);
    let faces = normal.z > 0.5 && normal.dot((camera - border).normalize_or(Vector::Z)) > 0.0;
    let goal = reach_tcp(world, border, &flap, 0.006, CLEAR_M, REACH_GRIPPER);
    let reachable = world
        .solve(ArmSide::Right, &pose_of(goal, flap_rot(StripId::Left, &flap)))
        .is_ok();
    let touches_nothing = banana
        .body_colliders
        .iter()
        .copied()
        .chain(strip.segments.iter().map(|s| s.collider))
        .all(|c| {
            world
                .physics
                .contact_pairs_with(c)
                .all(|p| !p.has_any_active_contact())
        });
    let intact = !strip.changed() && !banana.pulp_broken;
    if faces && reachable && touches_nothing && intact {
        1.0
    } else {
        0.0
    }
}
