//! The teleoperation interface between every scripted expert and the robot, and stepping the
//! world through it.
//!
//! The world refuses a tick whose joint path turns a joint faster than the UR5's 180 deg/s
//! ([`SimError::TooFast`]). As on a real bench, the interface shortens such a command to the
//! furthest pose the robot can take in one tick (`SpeedLimited`, `limit_command`); when the
//! robot still refuses a tick, the arms hold (`step_or_hold`).

use super::motion::{hold, pose_of};
use super::{Expert, ExpertCommand};
use crate::error::SimError;
use crate::world::{ArmTarget, World, pose_to_iso};
use gcda_types::{ArmPose, ArmSide, Bimanual};

/// Largest joint step the teleoperation interface passes to the robot in one tick, radians:
/// 80 % of the UR5's 0.63 rad (180 deg/s at 5 Hz), leaving room for the actuation noise the
/// world adds to the pose before its inverse kinematics.
pub const TELEOP_MAX_JOINT_STEP_RAD: f64 = 0.5;

/// The interface keeps the elbow bent at least this much, radians (8.6 deg): a stretched arm is
/// the elbow singularity, where the actuation error flips the inverse kinematics between elbow
/// up and down (here the wrist centre is 2.3 mm inside the arm's reach, against at most ~1 mm of
/// actuation error on a last-inch step; 0.3 rad kept GraspNeck's right hand 1-2 cm short of some
/// necks, 0.79 over 24 episodes).
pub const TELEOP_MIN_ELBOW_BEND_RAD: f64 = 0.15;

/// The teleoperation interface between a demonstrator and the robot, as on a real bench: each
/// commanded pose whose joint path would turn a joint more than [`TELEOP_MAX_JOINT_STEP_RAD`] in
/// one tick is shortened along the straight line from the hand's pose (position lerp, rotation
/// slerp) to the furthest point within it, so the robot lags the operator's hand instead of
/// refusing the command ([`crate::error::SimError::TooFast`]). Fast wrist turns are slowed, the
/// arm stops short of stretching out straight ([`TELEOP_MIN_ELBOW_BEND_RAD`]) and at the edge
/// of its reach, and a target whose nearest inverse-kinematics branch jumps (no short step gets
/// closer) is held. [`super::setup`] wraps every expert in it.
pub(crate) struct SpeedLimited(pub Box<dyn Expert>);

impl Expert for SpeedLimited {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let mut cmd = self.0.step(world);
        limit_command(world, &mut cmd.targets);
        cmd
    }

    fn reactive(&self) -> bool {
        self.0.reactive()
    }
}

/// Whether the interface passes `pose` to arm `side` as it is: reachable, no joint turning more
/// than [`TELEOP_MAX_JOINT_STEP_RAD`], and the elbow bent at least [`TELEOP_MIN_ELBOW_BEND_RAD`]
/// (or no straighter than now), at the pose and 1.5 mm from it along each axis.
fn passes(world: &World, side: ArmSide, pose: &ArmPose) -> bool {
    let now = world.joints(side);
    let ok = |p: &ArmPose| {
        world.solve(side, p).is_ok_and(|q| {
            let step = (0..q.len()).map(|i| (q[i] - now[i]).abs()).fold(0.0, f64::max);
            step <= TELEOP_MAX_JOINT_STEP_RAD && q[2].abs() >= TELEOP_MIN_ELBOW_BEND_RAD.min(now[2].abs())
        })
    };
    // The pose and its neighbours within the actuation error: near a singularity the nominal
    // pose can pass while a millimetre off it the nearest branch jumps.
    ok(pose)
        && (0..6).all(|k| {
            let mut p = *pose;
            p.position_m[k / 2] += if k % 2 == 0 {
                TELEOP_ROBUST_M
            } else {
                -TELEOP_ROBUST_M
            };
            ok(&p)
        })
}

/// How far around a commanded position [`passes`] checks, metres: about three standard
/// deviations of the world's per-tick actuation error on a last-inch step.
const TELEOP_ROBUST_M: f32 = 0.0015;

/// `target`, or the furthest pose towards it that [`passes`] (see [`SpeedLimited`]); an
/// unreachable target is shortened too (the interface stops the hand at the workspace's edge;
/// the world itself reports unreachable targets from any other caller).
fn within_joint_speed(world: &World, side: ArmSide, target: ArmPose) -> ArmPose {
    if passes(world, side, &target) {
        return target;
    }
    let (from, to) = (pose_to_iso(&world.tool_pose(side)), pose_to_iso(&target));
    let at = |f: f32| {
        pose_of(
            from.translation.lerp(to.translation, f),
            from.rotation.slerp(to.rotation, f),
        )
    };
    let (mut lo, mut hi) = (0.0f32, 1.0f32);
    for _ in 0..10 {
        let mid = 0.5 * (lo + hi);
        if passes(world, side, &at(mid)) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    // No step passes: the hand's own pose, exactly, so the world treats the tick as a hold.
    if lo == 0.0 { world.tool_pose(side) } else { at(lo) }
}

/// Applies the teleoperation interface ([`SpeedLimited`]) to a command; true when it shortened
/// either arm's target.
pub(crate) fn limit_command(world: &World, targets: &mut Bimanual<ArmTarget>) -> bool {
    let mut shortened = false;
    for side in ArmSide::BOTH {
        let t = targets.get_mut(side);
        let p = within_joint_speed(world, side, t.pose);
        shortened |= p != t.pose;
        t.pose = p;
    }
    shortened
}

/// Moves the world to `targets` through the teleoperation interface, one tick at a time until
/// a tick's targets pass unshortened (at most `max_ticks`): the unrecorded moves that build a
/// subtask's start state.
pub(crate) fn step_limited(
    world: &mut World,
    targets: &Bimanual<ArmTarget>,
    max_ticks: usize,
) -> Result<(), SimError> {
    for _ in 0..max_ticks.max(1) {
        let mut t = *targets;
        let shortened = limit_command(world, &mut t);
        let refused = step_or_hold(world, &t)?;
        if !shortened && !refused {
            break;
        }
    }
    Ok(())
}

/// Steps the world one tick towards `targets`; when the robot refuses them (a joint would turn
/// faster than its speed limit, or the pose is out of reach) both arms hold instead, as a real
/// arm's controller stays put, and the expert's next command starts from there. Returns whether
/// the tick was refused; other errors pass through.
pub(crate) fn step_or_hold(world: &mut World, targets: &Bimanual<ArmTarget>) -> Result<bool, SimError> {
    match world.step_tick(targets) {
        Ok(()) => Ok(false),
        Err(SimError::Unreachable { .. } | SimError::TooFast { .. }) => {
            let hold = Bimanual::new(hold(world, ArmSide::Left), hold(world, ArmSide::Right));
            world.step_tick(&hold)?;
            Ok(true)
        }
        Err(e) => Err(e),
    }
}
