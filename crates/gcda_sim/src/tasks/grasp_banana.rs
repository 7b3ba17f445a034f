//! GraspBanana: the left hand grasps the banana lying on the table (Table I's subtask 1, global
//! only). The scene: [`super::table_banana`].
//!
//! # Start state
//! The banana on the table; the left hand 20-30 cm above the table, open; the right hand parked.
//!
//! # The expert (global)
//! A minimum-jerk approach to 5-8 cm above the grasp point (a quarter of the banana's length from
//! its bottom, where GraspNeck's left hand holds it), tool down, the fingers closing across the
//! banana; then a straight descent over 3-5 ticks to the grasp height (the fingertips 3-6 mm above
//! the cloth), re-aimed at where the banana lies now; then the gripper closes until the fingers
//! stop (force cap `table_banana::BANANA_GRIP_FORCE_N`). The operator looks at the grasp point.
//!
//! # Score (appendix)
//! 1 if the robot grasps the banana without any harm — both left fingers on it, the gripper
//! closed, not crushed, and no left finger pressed the table harder than [`TABLE_COLLISION_N`]
//! during the episode ("collides with the table"); else 0.

use super::motion::{Approach, Phase, closing, hand_down_in, hold, random_approach};
use super::table_banana::{GRASP_FRACTION, grasp_point, grasp_rot, held_by, table_scene};
use super::{Expert, ExpertCommand, Subtask, TaskConfig, TaskSetup};
use crate::error::SimError;
use crate::world::{ArmTarget, World};
use gcda_types::{ArmSide, Bimanual};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// A left finger pressing the table harder than this is GraspBanana's "collides with the table",
/// newtons (a pad brushing the cloth presses well under 1 N).
pub const TABLE_COLLISION_N: f32 = 3.0;

/// GraspBanana in the table of subtasks.
pub(crate) struct GraspBanana;

impl Subtask for GraspBanana {
    fn setup(&self, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
        setup_grasp_banana(seed, cfg)
    }

    /// The grasp point: on the axis of the banana on the table, [`GRASP_FRACTION`] of its length
    /// from its base.
    fn look_point(&self, world: &World) -> Option<Vector> {
        let b = world.scene.banana.as_ref()?;
        world.physics.bodies.get(b.body)?;
        Some(grasp_point(world, GRASP_FRACTION * b.shape.length_m).0)
    }

    /// The appendix score (see the module doc).
    fn score(&self, world: &World) -> f32 {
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
}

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

impl Expert for GraspBananaExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let (p, _, _) = grasp_point(world, self.grasp_s_m);
        let mut done = false;
        let left = match self.phase {
            Phase::Approach(k) => self.approach.advance(k, &mut self.phase),
            Phase::Local(k) => {
                // The descent: re-aimed once at where the banana lies now (contacts may have
                // nudged it), a straight minimum-jerk leg.
                let fresh = Approach::straight(
                    world.tool_iso(ArmSide::Left),
                    self.grasp_pose(world),
                    self.descent_ticks,
                    self.last.gripper,
                );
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
                closing(self.last)
            }
            Phase::Lift(_) | Phase::Done => {
                done = true;
                self.last
            }
        };
        self.last = left;
        ExpertCommand::new(left, self.right, p, done)
    }
}

fn setup_grasp_banana(seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (world, tb, _, right0) = table_scene(&mut rng, seed, cfg, |rng| {
        hand_down_in(rng, -0.30..-0.18, -0.12..0.0, 0.20..0.30, -0.4..0.4)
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
    Ok(TaskSetup::new(world, expert, ArmSide::Left, start.translation))
}
