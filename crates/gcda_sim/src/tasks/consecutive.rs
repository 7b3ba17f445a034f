//! The consecutive banana run (paper, "Consecutive banana peeling"): every subtask of the banana
//! task, GraspBanana to PeelLeft with Push* between GraspNeck and PeelNeck, one after another in
//! one world, each starting from the state the previous one left, without human intervention.
//!
//! # Hand-overs
//! The independent start states model each subtask with what it needs; in one world the model
//! changes at a few subtask boundaries ([`hand_over`]). A hand-over never moves the robot or the
//! banana and never repairs a failure: it changes how the simulator models what is already there.
//! - **After PickUp, the grip is locked.** PickUp holds the banana by friction alone; from
//!   GraspNeck on, every start state holds it on a fixed joint to the left hand (the held banana's
//!   collision groups: it ignores the left arm). If the left fingers hold the banana then, the
//!   joint is made at the banana's current pose in the hand; if they do not (it was dropped), the
//!   banana stays free where it is and the later subtasks meet it there. The right gripper's force
//!   cap becomes GraspNeck's.
//! - **Push* turns the banana in the grip.** A rigid grip would fight the push (see
//!   [`super::push`]); a real parallel gripper lets the banana turn under the push. For
//!   Push* the fixed joint becomes a spherical joint at the grip point (15 mm inside the pads)
//!   whose angular motors brake it like the pads' friction ([`PUSH_GRIP_TORQUE_NM`]); after the
//!   push it is a fixed joint again at the banana's new pose in the hand.
//! - **The peel model is attached after Push*** (`peel_neck::attach_peel_model`): the
//!   neck hinged, the neck, right and left strips on the banana, as in PeelNeck's start state. It
//!   is not modelled earlier because the strips are jointed bodies that tear above ~2 N: a strip
//!   under the banana lying on the table (GraspBanana, PickUp) would carry the banana's weight
//!   (~1.2 N) on its joints and the grasp would press on it; nothing before PeelNeck touches
//!   the peel apart from the grasps, which the body colliders model.
//! - **Peeling the neck opens the side strips' tops.** If the neck was opened in PeelNeck, the
//!   top segments of the right and left strips come loose into flaps ([`crate::peel::open_flap`],
//!   55-62 degrees), which the Peel*/Reach* start states start from ("after PeelNeck the neck
//!   strip is gone and the top segments of the right and left strips have come loose"); if it was
//!   not opened, they stay closed and ReachRight finds no flap. The right gripper's force cap
//!   becomes the peeling subtasks'.
//!
//! # Known differences from the independent start states
//! - The banana hangs in the left hand as PickUp left it, not drawn from GraspNeck's or the
//!   peeling subtasks' boxes; which side strip is the right one is decided by which faces the
//!   camera when the peel model is attached.
//! - ReachLeft starts with the right arm in whatever inverse-kinematics branch the earlier
//!   subtasks left it, not in ReachLeft's elbow-high start.
//! - The right hand starts each reach where the previous subtask left it, holding the strip it
//!   pulled off, which it lets go of as the reach begins.
//!
//! [`run_experts`] runs the scripted experts through the chain (the bench's upper bound, and the
//! test that the chain is physically consistent); the runtime runs learned policies through the
//! same hand-overs (`gcda run --task banana`).

use super::teleop::{SpeedLimited, step_or_hold};
use super::{Expert, NoExpert, TaskConfig, peel_neck, push, table_banana};
use crate::error::SimError;
use crate::groups;
use crate::peel;
use crate::peel_state::StripId;
use crate::seeds::Salt;
use crate::world::World;
use gcda_types::{ArmSide, SubtaskId, TaskId};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde::Serialize;

/// Largest torque the left grip's friction resists while Push* turns the banana in it, newton
/// metres (paper-silent). About 2 N at the neck 12 cm from the grip: the right hand's 4 N pinch
/// on the neck carries that, and the banana's own weight (~0.06 N m about the grip) does not turn
/// it.
pub const PUSH_GRIP_TORQUE_NM: f32 = 0.25;

/// What a hand-over changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum HandOver {
    /// Nothing to change at this boundary.
    Nothing,
    /// The left grip became a fixed joint (after PickUp).
    GripLocked,
    /// The banana was not in the left hand: it stays free (after PickUp).
    BananaNotHeld,
    /// The grip became a braked spherical joint for Push* (after GraspNeck).
    GripLoosened,
    /// The grip was locked again and the peel model attached (after Push*).
    PeelModelAttached,
    /// The side strips' tops opened into flaps (after PeelNeck, the neck opened).
    FlapsOpened,
    /// The neck was not opened: the side strips stay closed (after PeelNeck).
    FlapsClosed,
}

/// The banana task's subtasks in order (Push* included).
pub fn subtasks() -> &'static [SubtaskId] {
    TaskId::Banana.spec().subtasks
}

/// The joints between the left hand and the banana.
fn grip_joints(world: &World, banana_body: RigidBodyHandle) -> Vec<ImpulseJointHandle> {
    world
        .physics
        .impulse_joints
        .joints_between(world.hand_body(ArmSide::Left), banana_body)
        .map(|(h, _)| h)
        .collect()
}

/// The left hand's and the banana's poses.
fn hand_and_banana(world: &World, banana_body: RigidBodyHandle) -> Option<(Pose, Pose)> {
    let hand = world.physics.bodies.get(world.hand_body(ArmSide::Left))?;
    let banana = world.physics.bodies.get(banana_body)?;
    Some((*hand.position(), *banana.position()))
}

/// Replaces the grip joints by a fixed joint at the banana's current pose in the hand.
fn lock_grip(world: &mut World, banana_body: RigidBodyHandle) {
    for h in grip_joints(world, banana_body) {
        world.physics.remove_impulse_joint(h);
    }
    let Some((hand, banana)) = hand_and_banana(world, banana_body) else {
        return;
    };
    super::banana::fix_to_left_hand(world, &hand, banana_body, banana);
}

/// Replaces the grip joints by a spherical joint at the grip point, braked by angular motors.
fn loosen_grip(world: &mut World, banana_body: RigidBodyHandle) {
    for h in grip_joints(world, banana_body) {
        world.physics.remove_impulse_joint(h);
    }
    let Some((hand, banana)) = hand_and_banana(world, banana_body) else {
        return;
    };
    let grip = Vector::from_array(gcda_types::push::grip_point(
        &world.tool_pose(ArmSide::Left),
        push::PUSH_GRIP_DEPTH_M,
    ));
    let mut joint = SphericalJointBuilder::new()
        .local_anchor1(hand.inverse_transform_point(grip))
        .local_anchor2(banana.inverse_transform_point(grip))
        .contacts_enabled(false);
    for axis in [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ] {
        joint = joint
            .motor_model(axis, MotorModel::ForceBased)
            .motor_velocity(axis, 0.0, 5.0)
            .motor_max_force(axis, PUSH_GRIP_TORQUE_NM);
    }
    let hand_body = world.hand_body(ArmSide::Left);
    world.physics.insert_impulse_joint(hand_body, banana_body, joint);
}

/// Puts the banana's colliders in the held banana's collision groups (it ignores the left arm and
/// fingers: the grip joint holds it).
fn hold_groups(world: &mut World) {
    let Some(banana) = world.scene.banana.as_ref() else {
        return;
    };
    let held = groups::HELD_BANANA;
    let colliders: Vec<ColliderHandle> = banana
        .body_colliders
        .iter()
        .copied()
        .chain([banana.neck])
        .collect();
    for c in colliders {
        if let Some(col) = world.physics.colliders.get_mut(c) {
            col.set_collision_groups(held);
        }
    }
}

/// The per-boundary random stream of a trial: `salt`'s stream of the trial's seed with the
/// subtask's index in bits 40 and up.
fn stream(seed: u64, subtask: SubtaskId, salt: Salt) -> ChaCha8Rng {
    let k = subtasks().iter().position(|s| *s == subtask).unwrap_or(0) as u64;
    salt.rng(seed ^ (k << 40))
}

/// Applies the model change at the boundary after `ended` (see the module doc). `seed` is the
/// trial's seed (the peel model's thresholds are drawn from it).
pub fn hand_over(world: &mut World, ended: SubtaskId, seed: u64, cfg: &TaskConfig) -> HandOver {
    let Some(body) = world.scene.banana.as_ref().map(|b| b.body) else {
        return HandOver::Nothing;
    };
    match ended {
        SubtaskId::PickUp => {
            let held = world
                .scene
                .banana
                .as_ref()
                .is_some_and(|b| table_banana::held_by(world, ArmSide::Left, b));
            world.set_gripper_max_force(ArmSide::Right, cfg.neck_grip_force_n);
            if !held {
                return HandOver::BananaNotHeld;
            }
            lock_grip(world, body);
            hold_groups(world);
            HandOver::GripLocked
        }
        SubtaskId::GraspNeck if !grip_joints(world, body).is_empty() => {
            loosen_grip(world, body);
            HandOver::GripLoosened
        }
        SubtaskId::Push => {
            if !grip_joints(world, body).is_empty() {
                lock_grip(world, body);
            }
            peel_neck::attach_peel_model(world, &mut stream(seed, ended, Salt::ConsecutivePeelModel));
            HandOver::PeelModelAttached
        }
        SubtaskId::PeelNeck => {
            world.set_gripper_max_force(ArmSide::Right, cfg.peel_grip_force_n);
            if !peel_neck::neck_opened(world) {
                return HandOver::FlapsClosed;
            }
            let mut rng = stream(seed, ended, Salt::ConsecutiveFlaps);
            let mut strips = std::mem::take(&mut world.scene.strips);
            for s in strips.iter_mut().filter(|s| s.id != StripId::Neck) {
                let angle = rng.random_range(0.96..1.08);
                peel::open_flap(&mut world.physics, s, angle);
            }
            world.scene.strips = strips;
            HandOver::FlapsOpened
        }
        _ => HandOver::Nothing,
    }
}

/// The scripted expert of `subtask` from the world as the previous subtask left it (behind the
/// teleoperation interface, as every expert). GraspBanana's expert comes with the start state
/// ([`start`]).
pub fn expert_for(world: &World, subtask: SubtaskId, seed: u64) -> Result<Box<dyn Expert>, SimError> {
    let mut rng = stream(seed, subtask, Salt::ConsecutiveExpert);
    let expert = super::family(subtask)
        .consecutive_expert(world, &mut rng)
        .map_err(|e| match e {
            NoExpert::NotInRun => super::unsupported(TaskId::Banana, subtask),
            NoExpert::Lacks(what) => SimError::InvalidConfig {
                field: "consecutive run",
                value: subtask.name().to_string(),
                expected: what,
            },
        })?;
    Ok(Box::new(SpeedLimited(expert)))
}

/// The consecutive run's start: GraspBanana's start state and expert.
pub fn start(seed: u64, cfg: &TaskConfig) -> Result<super::TaskSetup, SimError> {
    super::setup(TaskId::Banana, SubtaskId::GraspBanana, seed, cfg)
}

/// How one subtask of a consecutive expert run went.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubtaskOutcome {
    /// The subtask.
    pub subtask: SubtaskId,
    /// Its appendix score at its end (`None` for Push*, which is not scored).
    pub score: Option<f32>,
    /// Ticks it took.
    pub ticks: usize,
    /// Ticks the world refused (unreachable or too fast: the robot held instead).
    pub refused_ticks: usize,
    /// The model change after it.
    pub hand_over: HandOver,
}

/// Runs the scripted experts of every banana subtask in order in one world (see the module doc);
/// each gets at most `cfg.max_ticks` ticks. `on_end` sees the world as each subtask ended, before
/// the hand-over (for pictures and diagnostics).
pub fn run_experts(
    seed: u64,
    cfg: &TaskConfig,
    mut on_end: impl FnMut(SubtaskId, &World),
) -> Result<Vec<SubtaskOutcome>, SimError> {
    let setup = start(seed, cfg)?;
    let mut world = setup.world;
    let mut expert = setup.expert;
    let mut out = Vec::new();
    for (i, &sub) in subtasks().iter().enumerate() {
        if i > 0 {
            expert = expert_for(&world, sub, seed)?;
        }
        let (mut ticks, mut refused) = (0, 0);
        for _ in 0..cfg.max_ticks {
            let cmd = expert.step(&world);
            if cmd.done {
                break;
            }
            if step_or_hold(&mut world, &cmd.targets)? {
                refused += 1;
            }
            ticks += 1;
        }
        on_end(sub, &world);
        let score = (!sub.spec().is_hand_crafted()).then(|| super::score(sub, &world));
        let hand_over = hand_over(&mut world, sub, seed, cfg);
        out.push(SubtaskOutcome {
            subtask: sub,
            score,
            ticks,
            refused_ticks: refused,
            hand_over,
        });
    }
    Ok(out)
}
