//! ReachRight and ReachLeft: the right hand reaches the border of the right (left) peel's flap,
//! finger 0 between flap and pulp, on the banana after PeelNeck (start state: [`super::peeling`]).
//!
//! # Start state
//! - ReachRight: the banana after PeelNeck; the right hand starts 0.3-0.4 m away, tool down
//!   (normal case), or already at the flap but 2-4 cm to its left or right in the left camera
//!   image, 2.5 mm clear of the flap's plane (the hard-to-reach cases, [`HardToReachCase`]: the
//!   paper's "missed the target peel").
//! - ReachLeft: the state after Reposition (the right strip gone, the banana rolled, the left strip
//!   facing up). The right hand starts as in ReachRight, with the same hard-to-reach cases.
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
//! # The expert
//! A minimum-jerk approach (global) to 4-7 cm out along the flap, then closed-loop last-inch
//! reaching (local) of finger 0 down the flap onto its inner face at the border (a hand beside the
//! flap backs out along it first). The operator looks at the border.
//!
//! # Score (appendix "Scoring criteria", the tolerance is ours)
//! 1 if the effective (upper / lower) finger's pad tip is within [`BORDER_TOLERANCE_M`] of the
//! border point and touches the flap, the flap is still on the strip and the pulp is intact;
//! else 0.

use super::motion::{Approach, Phase, clamp_norm, hold, pose_of, random_approach};
use super::peeling::{Stage, banana_start, border, build_world, flap_rot, parked_right_hand, strip_of};
use super::{Expert, ExpertCommand, NoExpert, Subtask, TaskConfig, TaskSetup, touching};
use crate::error::SimError;
use crate::peel_state::StripId;
use crate::seeds::Salt;
use crate::world::{ArmTarget, World};
use gcda_types::{ArmSide, ArmState, Bimanual, HardToReachCase};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// ReachRight (`Reach(StripId::Right)`) or ReachLeft in the table of subtasks.
pub(crate) struct Reach(pub StripId);

impl Subtask for Reach {
    fn setup(&self, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
        setup_reach(self.0, seed, cfg)
    }

    /// The border of the strip being reached.
    fn look_point(&self, world: &World) -> Option<Vector> {
        border(world, self.0)
    }

    /// See the module doc.
    fn score(&self, world: &World) -> f32 {
        let id = self.0;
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

    /// The normal case from wherever the right hand is (see [`reach_expert_from`]).
    fn consecutive_expert(&self, world: &World, rng: &mut ChaCha8Rng) -> Result<Box<dyn Expert>, NoExpert> {
        reach_expert_from(world, self.0, rng).ok_or(NoExpert::Lacks(if self.0 == StripId::Left {
            "a banana with its left strip"
        } else {
            "a banana with its right strip"
        }))
    }
}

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
/// it; with the stiff grip contacts, [`super::GRIP_CONTACT_HZ`], even 0.2 mm pushes about 1 N, near
/// the peel force).
const PRESS_M: f32 = 0.0;

/// The TCP that puts finger 0's pad at `depth_m` below the border, `clear_m` off the flap's inner
/// face (negative: pressed in), with the gripper at `gripper`.
fn reach_tcp(world: &World, border: Vector, flap: &Pose, depth_m: f32, clear_m: f32, gripper: f32) -> Vector {
    let (z, y) = (flap.rotation * Vector::Z, flap.rotation * Vector::Y);
    let pad = border - z * depth_m - y * clear_m;
    pad + y * world.half_opening_m(ArmSide::Right, gripper)
}

/// The TCP of the reach's slide down the flap: finger 0's pad `depth_m` below the border,
/// [`CLEAR_M`] off the flap's inner face, the gripper at [`REACH_GRIPPER`].
pub(crate) fn clear_tcp(world: &World, border: Vector, flap: &Pose, depth_m: f32) -> Vector {
    reach_tcp(world, border, flap, depth_m, CLEAR_M, REACH_GRIPPER)
}

/// ReachRight's and ReachLeft's expert: min-jerk approach to a few centimetres out along the
/// flap, then closed-loop last-inch reaching of finger 0 onto the flap's inner face at the border.
pub(crate) struct ReachExpert {
    strip: StripId,
    phase: Phase,
    approach: Approach,
    /// How far below the border finger 0's pad goes, metres.
    pub depth_m: f32,
    gain: f32,
    /// The left hand's target (holding the banana).
    pub left: ArmTarget,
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
        let clear = clear_tcp(world, border, &flap, self.depth_m);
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

impl Expert for ReachExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let look = border(world, self.strip).unwrap_or(Vector::ZERO);
        let mut done = false;
        let right = match self.phase {
            Phase::Approach(k) => self.approach.advance(k, &mut self.phase),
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
        ExpertCommand::new(self.left, right, look, done)
    }
}

/// The right hand's start for a reach of strip `id`: away and tool down (normal), or at the flap
/// but beside it.
pub(crate) fn reach_setup(
    id: StripId,
    seed: u64,
    cfg: &TaskConfig,
) -> Result<(World, ReachExpert, HardToReachCase), SimError> {
    let case = cfg.case.unwrap_or(HardToReachCase::Normal);
    let bstart = banana_start(cfg.banana_seed.unwrap_or(seed), cfg);
    let stage = Stage::of_strip(id);
    let salt = if id == StripId::Left {
        Salt::ReachLeftExpert
    } else {
        Salt::ReachRightExpert
    };
    let mut rng = salt.rng(seed);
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
        let goal = clear_tcp(&world, border, &flap, depth_m);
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
    let aim = clear_tcp(world, border, flap, depth_m)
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
fn setup_reach(id: StripId, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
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

/// ReachRight's (`id = Right`) or ReachLeft's (`id = Left`) expert for the consecutive run
/// ([`super::consecutive`]), the normal case from wherever the right hand is: the gripper opens
/// at once (it lets go of the strip the last peel pulled off), a min-jerk approach to 4-7 cm out
/// along the flap, then the closed-loop last inch. `None` without the strip.
fn reach_expert_from(world: &World, id: StripId, rng: &mut ChaCha8Rng) -> Option<Box<dyn Expert>> {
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
