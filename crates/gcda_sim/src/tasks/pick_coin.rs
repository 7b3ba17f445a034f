//! PickCoin: the right hand picks a thin object (a coin, or the novel memory card) up from the
//! table.
//!
//! # Start state
//! The object (pose, size, colour) on a random cloth, 0-3 distractors, the right hand 22-34 cm up
//! with a random yaw, the left hand parked. The right gripper squeezes with the pad spring alone
//! ([`super::TaskConfig::thin_grip_force_n`]).
//!
//! # The expert
//! A minimum-jerk approach (global) to up to [`super::TaskConfig::aim_error_m`] beside the object
//! per horizontal axis and 3.5-7 cm above it, then closed-loop corrections (local) onto where the
//! object is now, with the fingertips pressed 0.1-0.4 mm into the table; the gripper closes until
//! the grip settles, then the hand lifts 4.5-7.5 cm. The operator looks at the object.
//!
//! # Score (no appendix entry; the paper counts successful picks)
//! 1 when the object is lifted at least 2 cm and held between both fingers with the gripper
//! closed, else 0.

use super::motion::{
    Approach, Phase, clamp_norm, closing, hand_down_in, hold, pose_of, random_approach, symmetric, tool_down,
};
use super::{
    Expert, ExpertCommand, Subtask, TaskConfig, TaskSetup, distractor_count, settle, start_world, touching,
};
use crate::error::SimError;
use crate::objects::{self, ThinKind};
use crate::seeds::Salt;
use crate::world::{ArmTarget, World, pose_to_iso};
use gcda_types::{ArmSide, ArmState, Bimanual};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// PickCoin in the table of subtasks.
pub(crate) struct PickCoin;

impl Subtask for PickCoin {
    fn setup(&self, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
        setup_pick_coin(seed, cfg)
    }

    /// The object.
    fn look_point(&self, world: &World) -> Option<Vector> {
        world
            .scene
            .thin
            .and_then(|t| world.physics.bodies.get(t.body))
            .map(|b| b.translation())
    }

    fn score(&self, world: &World) -> f32 {
        let fingers = world.finger_colliders(ArmSide::Right);
        let closed = world.state().right.gripper >= 0.9;
        let Some(thin) = world.scene.thin else { return 0.0 };
        let Some(body) = world.physics.bodies.get(thin.body) else {
            return 0.0;
        };
        let lifted = body.translation().z > thin.half_thickness_m + 0.02;
        let held = fingers.iter().all(|&f| touching(world, f, thin.collider));
        if lifted && held && closed { 1.0 } else { 0.0 }
    }
}

struct PickCoinExpert {
    phase: Phase,
    approach: Approach,
    goal_rot: Rotation,
    grasp_clearance_m: f32,
    gain: f32,
    left: ArmTarget,
    last: ArmTarget,
    lift_step_m: f32,
    prev_gap_m: f32,
}

impl Expert for PickCoinExpert {
    /// The local phase is a feedback law on the measured hand.
    fn reactive(&self) -> bool {
        matches!(self.phase, Phase::Local(_))
    }

    fn step(&mut self, world: &World) -> ExpertCommand {
        let coin = PickCoin.look_point(world).unwrap_or(Vector::ZERO);
        let mut done = false;
        let right = match self.phase {
            Phase::Approach(k) => self.approach.advance(k, &mut self.phase),
            Phase::Local(k) => {
                let meas = world.tool_iso(ArmSide::Right).translation;
                let goal = Vector::new(coin.x, coin.y, self.grasp_clearance_m);
                let err = goal - meas;
                let lateral = Vector::new(err.x, err.y, 0.0);
                let converged = lateral.length() < 0.0012 && err.z.abs() < 0.0003;
                self.phase = if converged || k >= 20 {
                    Phase::Close(0)
                } else {
                    Phase::Local(k + 1)
                };
                let mut step = clamp_norm(lateral * self.gain, 0.008);
                step.z = if lateral.length() < 0.006 {
                    err.z.clamp(-0.012, 0.012)
                } else {
                    (err.z * 0.3).clamp(-0.006, 0.006)
                };
                let next = if converged { meas + err } else { meas + step };
                ArmTarget {
                    pose: pose_of(next, self.goal_rot),
                    gripper: self.last.gripper,
                }
            }
            Phase::Close(k) => {
                // Wait until the fingers have stopped moving (the grip has settled).
                let gap = world.finger_gap_m(ArmSide::Right);
                let settled = k >= 1 && (gap - self.prev_gap_m).abs() < 0.0003;
                self.prev_gap_m = gap;
                self.phase = if settled || k >= 6 {
                    Phase::Lift(0)
                } else {
                    Phase::Close(k + 1)
                };
                // Close and keep the fingertips at the table (the hand creeps otherwise).
                let mut t = closing(self.last);
                let z_now = world.tool_pose(ArmSide::Right).position_m[2];
                t.pose.position_m[2] = z_now + (self.grasp_clearance_m - z_now);
                t
            }
            Phase::Lift(k) => {
                self.phase = if k >= 2 { Phase::Done } else { Phase::Lift(k + 1) };
                let mut t = self.last;
                t.pose.position_m[2] += self.lift_step_m;
                t
            }
            Phase::Done => {
                done = true;
                self.last
            }
        };
        self.last = right;
        ExpertCommand::new(self.left, right, coin, done)
    }
}

fn setup_pick_coin(seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let table = objects::random_table_in(cfg.backdrop, &mut rng);
    let left0 = ArmState {
        pose: tool_down([-0.32, -0.05, 0.30], 0.0),
        gripper: 0.0,
    };
    let right0 = hand_down_in(&mut rng, 0.20..0.30, -0.12..0.0, 0.22..0.34, -0.5..0.5);
    let init = Bimanual::new(left0, right0);
    let mut world = start_world(cfg, seed, Salt::PickCoinWorld, &init, table)?;
    // A thin object is pinched gently (a firm squeeze pops a 2 mm coin out of flat pads).
    world.set_gripper_max_force(ArmSide::Right, cfg.thin_grip_force_n);
    let xy = [rng.random_range(-0.10..0.12), rng.random_range(0.0..0.20)];
    let yaw = rng.random_range(-1.5..1.5);
    let thin = objects::add_thin(&mut world.physics, cfg.thin, xy, yaw, &mut rng);
    world.scene.thin = Some(thin);
    let n_d = distractor_count(cfg, &mut rng);
    let avoid = [xy, [0.25, -0.05], [-0.32, -0.05]];
    world.scene.distractors = objects::add_distractors(&mut world.physics, n_d, &avoid, 0.09, &mut rng);
    settle(&mut world, &init)?;
    let start = world.tool_iso(ArmSide::Right);
    // Fingers close across the card's short side; a coin is grasped at any yaw.
    let yaw_goal = match cfg.thin {
        ThinKind::MemoryCard => thin.yaw_rad + std::f32::consts::FRAC_PI_2,
        ThinKind::Coin => right0.pose.euler_rad[2] + rng.random_range(-0.3..0.3),
    };
    let goal_rot = pose_to_iso(&tool_down([0.0; 3], yaw_goal)).rotation;
    // The operator aims beside the object (`aim_error_m`) and some height above it.
    let e = cfg.aim_error_m;
    let aim = Vector::new(
        xy[0] + symmetric(&mut rng, e),
        xy[1] + symmetric(&mut rng, e),
        rng.random_range(0.035..0.07),
    );
    let preshape = rng.random_range(0.0..0.2);
    let approach = random_approach(&mut rng, start, Pose::from_parts(aim, goal_rot), 0.0, preshape);
    let expert = PickCoinExpert {
        phase: Phase::Approach(0),
        approach,
        goal_rot,
        grasp_clearance_m: rng.random_range(-0.0004..-0.0001),
        gain: rng.random_range(0.55..0.85),
        left: ArmTarget::from(left0),
        last: hold(&world, ArmSide::Right),
        lift_step_m: rng.random_range(0.015..0.025),
        prev_gap_m: 0.0,
    };
    Ok(TaskSetup::new(world, expert, ArmSide::Right, start.translation))
}
