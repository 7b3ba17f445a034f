//! MoveBowl's SupportRight and SupportLeft: one hand, its gripper closed into a paddle, comes to
//! rest against the bowl's outer wall on its side (Table "PickCoin and MoveBowl": G->L).
//!
//! # Start state
//! A bowl (outer radius 6-8 cm, walls 5-7 cm high, random colour) on a random cloth, 0-3
//! distractors; both hands near their parked poses, tool down, open. SupportLeft starts where
//! SupportRight ends: the right paddle already on the bowl's right wall.
//!
//! # The expert
//! A minimum-jerk approach (global) to 2-4 cm out from the wall and 5-8 cm above the contact
//! point, closing the gripper into a paddle (closing axis tangent to the wall); then closed-loop
//! (local) down beside the wall and in against it at 35-55 % of its height, the paddle's face on
//! the wall (pressed 1 mm); the other hand holds still. The operator looks at the contact point.
//!
//! # Score (no appendix entry; the paper's failure mode is "not accurately supporting the bowl")
//! 1 when a pad of the effective hand touches the bowl's wall and the bowl still stands upright,
//! else 0.

use super::motion::{Approach, Phase, clamp_norm, hold, pose_of, random_approach, tool_down};
use super::{
    Expert, ExpertCommand, Subtask, TaskConfig, TaskSetup, distractor_count, settle, start_world, touching,
};
use crate::error::SimError;
use crate::objects;
use crate::seeds::Salt;
use crate::world::{ArmTarget, World, pose_to_iso};
use gcda_types::{ArmSide, ArmState, Bimanual};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// SupportRight (`Support(ArmSide::Right)`) or SupportLeft in the table of subtasks.
pub(crate) struct Support(pub ArmSide);

impl Subtask for Support {
    fn setup(&self, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
        setup_support(self.0, seed, cfg)
    }

    /// The bowl's middle (the expert looks at its contact point on the wall).
    fn look_point(&self, world: &World) -> Option<Vector> {
        bowl_middle(world)
    }

    fn score(&self, world: &World) -> f32 {
        let Some(bowl) = world.scene.bowl.as_ref() else {
            return 0.0;
        };
        let pads = world.finger_colliders(self.0);
        let touch = pads
            .iter()
            .any(|&f| bowl.colliders.iter().any(|&c| touching(world, f, c)));
        let upright = world
            .physics
            .bodies
            .get(bowl.body)
            .is_some_and(|b| (b.rotation() * Vector::Z).z > 0.97);
        if touch && upright { 1.0 } else { 0.0 }
    }
}

/// The middle of the bowl (half its wall height above its bottom centre), where the operator
/// looks in Support* and Move; `None` without a bowl.
pub(crate) fn bowl_middle(world: &World) -> Option<Vector> {
    world.scene.bowl.as_ref().map(|_| {
        let (c, _, h) = bowl(world);
        c + Vector::Z * (0.5 * h)
    })
}

/// The bowl's body translation (bottom centre), radius and wall height.
pub(crate) fn bowl(world: &World) -> (Vector, f32, f32) {
    let b = world.scene.bowl.as_ref();
    match b.and_then(|b| {
        world
            .physics
            .bodies
            .get(b.body)
            .map(|body| (body.translation(), b.radius_m, b.height_m))
    }) {
        Some(x) => x,
        None => (Vector::ZERO, 0.07, 0.06),
    }
}

/// Moves one hand (gripper closed into a paddle, tool down) against the bowl's outer wall on
/// its side, at 40 % of the wall height; the other hand holds still.
struct SupportExpert {
    side: ArmSide,
    phase: Phase,
    approach: Approach,
    rot: Rotation,
    height_frac: f32,
    gain: f32,
    other: ArmTarget,
    last: ArmTarget,
}

impl SupportExpert {
    /// The contact point: the pad's inner face on the wall, pad centred on the radial line.
    fn goal(world: &World, side: ArmSide, height_frac: f32) -> Vector {
        let (c, r, h) = bowl(world);
        let out = match side {
            ArmSide::Right => Vector::X,
            ArmSide::Left => -Vector::X,
        };
        // Closed pads form a paddle centred on the TCP whose face towards the wall is the
        // fingers' width (half extent y) from the TCP, as in MoveBowl's Move.
        let face = world.config.gripper.get(side).finger_half_extents_m[1];
        Vector::new(c.x, c.y, 0.0) + out * (r + face) + Vector::Z * (height_frac * h)
    }
}

impl Expert for SupportExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let goal = Self::goal(world, self.side, self.height_frac);
        let mut done = false;
        let hand = match self.phase {
            Phase::Approach(k) => self.approach.advance(k, &mut self.phase),
            Phase::Local(k) => {
                let meas = world.tool_iso(self.side).translation;
                let err = goal - meas;
                let converged = err.length() < 0.0015;
                self.phase = if converged || k >= 20 {
                    Phase::Close(0)
                } else {
                    Phase::Local(k + 1)
                };
                // Come down beside the wall (1.5 cm out) first, then move in horizontally.
                let out = (goal - bowl(world).0).with_z(0.0).normalize_or(Vector::X);
                let standoff = if err.z.abs() > 0.003 { 0.015 } else { 0.0 };
                let step = clamp_norm((goal + out * standoff - meas) * self.gain, 0.015);
                let next = if converged { meas + err } else { meas + step };
                ArmTarget {
                    pose: pose_of(next, self.rot),
                    gripper: 1.0,
                }
            }
            Phase::Close(k) => {
                // Press 1 mm into the wall so the pad rests on it.
                let meas = world.tool_iso(self.side).translation;
                let inward = (Vector::new(goal.x, goal.y, 0.0) - Vector::new(meas.x, meas.y, 0.0))
                    .normalize_or(Vector::ZERO);
                self.phase = if k >= 1 { Phase::Done } else { Phase::Close(k + 1) };
                let (c, _, _) = bowl(world);
                let to_centre = Vector::new(c.x - meas.x, c.y - meas.y, 0.0).normalize_or(inward);
                ArmTarget {
                    pose: pose_of(goal + to_centre * 0.001, self.rot),
                    gripper: 1.0,
                }
            }
            Phase::Lift(_) | Phase::Done => {
                done = true;
                self.last
            }
        };
        self.last = hand;
        let targets = match self.side {
            ArmSide::Right => Bimanual::new(self.other, hand),
            ArmSide::Left => Bimanual::new(hand, self.other),
        };
        ExpertCommand {
            targets,
            look_at_m: goal,
            done,
        }
    }
}

fn setup_support(side: ArmSide, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let scene = match side {
        ArmSide::Right => Salt::SupportRightScene,
        ArmSide::Left => Salt::SupportLeftScene,
    };
    let mut rng = scene.rng(seed);
    let table = objects::random_table_in(cfg.backdrop, &mut rng);
    let xy = [rng.random_range(-0.05..0.06), rng.random_range(0.04..0.16)];
    let radius = rng.random_range(0.06..0.08);
    let height = rng.random_range(0.05..0.07);
    let height_frac = rng.random_range(0.35..0.55);
    let park = |s: ArmSide| match s {
        ArmSide::Left => [-0.32, -0.05, 0.30],
        ArmSide::Right => [0.32, -0.05, 0.30],
    };
    let start_of = |s: ArmSide, rng: &mut ChaCha8Rng| {
        let p = park(s);
        ArmState {
            pose: tool_down(
                [
                    p[0] + rng.random_range(-0.04..0.04),
                    p[1] + rng.random_range(-0.06..0.04),
                    p[2] + rng.random_range(-0.06..0.04),
                ],
                rng.random_range(-0.4..0.4),
            ),
            gripper: 0.0,
        }
    };
    // The hand's closing axis runs tangent to the bowl (pads side by side along the wall).
    let paddle_yaw = std::f32::consts::FRAC_PI_2;
    let mut init = Bimanual::new(
        start_of(ArmSide::Left, &mut rng),
        start_of(ArmSide::Right, &mut rng),
    );
    if side == ArmSide::Left {
        // SupportLeft starts with the right hand already supporting.
        let face = cfg.world.gripper.right.finger_half_extents_m[1];
        let right_goal = [xy[0] + radius + face, xy[1], height_frac * height];
        init.right = ArmState {
            pose: tool_down(right_goal, paddle_yaw),
            gripper: 1.0,
        };
    }
    let mut world = start_world(cfg, seed, Salt::SupportWorld, &init, table)?;
    let bowl_rgb = [
        rng.random_range(40..220),
        rng.random_range(40..220),
        rng.random_range(40..220),
    ];
    world.scene.bowl = Some(objects::add_bowl(
        &mut world.physics,
        xy,
        radius,
        height,
        bowl_rgb,
    ));
    let n_d = distractor_count(cfg, &mut rng);
    let avoid = [
        xy,
        park(ArmSide::Left)[..2].try_into().unwrap_or([0.0; 2]),
        park(ArmSide::Right)[..2].try_into().unwrap_or([0.0; 2]),
    ];
    world.scene.distractors = objects::add_distractors(&mut world.physics, n_d, &avoid, 0.12, &mut rng);
    settle(&mut world, &init)?;
    let start = world.tool_iso(side);
    let rot = pose_to_iso(&tool_down([0.0; 3], paddle_yaw)).rotation;
    let goal = SupportExpert::goal(&world, side, height_frac);
    let out = match side {
        ArmSide::Right => Vector::X,
        ArmSide::Left => -Vector::X,
    };
    let aim = goal + out * rng.random_range(0.02..0.04) + Vector::Z * rng.random_range(0.05..0.08);
    let approach = random_approach(&mut rng, start, Pose::from_parts(aim, rot), 0.0, 1.0);
    let expert = SupportExpert {
        side,
        phase: Phase::Approach(0),
        approach,
        rot,
        height_frac,
        gain: rng.random_range(0.6..0.85),
        other: hold(&world, side.other()),
        last: hold(&world, side),
    };
    Ok(TaskSetup::new(world, expert, side, start.translation))
}
