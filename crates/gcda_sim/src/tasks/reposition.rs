//! Reposition: the left hand rolls the banana (its right strip peeled off) so that the right hand
//! can reach the left peel (Table I's subtask 8, global only; start state: [`super::peeling`]).
//!
//! # Start state
//! The right strip has been peeled off (PeelRight; only its pulp shows), the right hand is parked
//! away as in ReachRight; the left hand still holds the banana upright.
//!
//! # The expert (global)
//! A minimum-jerk roll and lift of the left hand to the banana's `Repose` (8-12 ticks, a small
//! bow through a via point), the right hand holding still. The operator looks at the left strip's
//! border.
//!
//! # Score (not scored in the paper, "an evaluation metric would be ambiguous")
//! Ours follows its purpose, "so that the right hand can reach the left peel": 1 if the right arm
//! can reach ReachLeft's goal at the left flap (the IK has a solution), the left strip faces up
//! (its normal within 60 degrees of `+z`) and the camera, the banana touches neither the table nor
//! an object, and the left strip and the pulp are intact; else 0.

use super::motion::{Approach, hold, pose_of, random_approach};
use super::peeling::{
    Repose, Stage, banana_start, border, build_world, flap_rot, parked_right_hand, strip_of,
};
use super::reach::clear_tcp;
use super::{Expert, ExpertCommand, NoExpert, Subtask, TaskConfig, TaskSetup};
use crate::error::SimError;
use crate::peel_state::StripId;
use crate::seeds::Salt;
use crate::world::{ArmTarget, World, pose_to_iso};
use gcda_types::{ArmSide, Bimanual};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// Reposition in the table of subtasks.
pub(crate) struct Reposition;

impl Subtask for Reposition {
    fn setup(&self, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
        setup_reposition(seed, cfg)
    }

    /// The left strip's border.
    fn look_point(&self, world: &World) -> Option<Vector> {
        border(world, StripId::Left)
    }

    /// See the module doc: the right hand can reach the left flap, which faces up and the camera,
    /// the banana touches nothing, the strip and the pulp are intact.
    fn score(&self, world: &World) -> f32 {
        let (Some(strip), Some(banana)) = (strip_of(world, StripId::Left), world.scene.banana.as_ref())
        else {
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
        let goal = clear_tcp(world, border, &flap, 0.006);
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

    /// See [`reposition_expert_from`].
    fn consecutive_expert(&self, world: &World, rng: &mut ChaCha8Rng) -> Result<Box<dyn Expert>, NoExpert> {
        Ok(reposition_expert_from(world, rng))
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

impl Expert for RepositionExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let look = border(world, StripId::Left).unwrap_or(Vector::ZERO);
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
        ExpertCommand::new(self.last, self.right, look, done)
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
fn setup_reposition(seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let bstart = banana_start(cfg.banana_seed.unwrap_or(seed), cfg);
    let mut rng = Salt::RepositionExpert.rng(seed);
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
    Ok(TaskSetup::new(world, expert, ArmSide::Left, start.translation))
}

/// Reposition's expert for the consecutive run: the left hand's roll and lift ([`Repose`]) from
/// where it is, the roll's sense chosen so that the left strip ends up facing up (the banana of a
/// consecutive run may hang either way round in the hand). Before it, the right hand lets go of
/// the peeled strip and moves away (bowing out from the banana) to a pose drawn as in
/// Reposition's start state, where the right hand starts parked.
fn reposition_expert_from(world: &World, rng: &mut ChaCha8Rng) -> Box<dyn Expert> {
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
