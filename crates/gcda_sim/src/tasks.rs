//! Subtasks: randomised start states, scripted experts, geometric labels and scoring.
//!
//! Experts demonstrate like a teleoperator: a smooth minimum-jerk approach (duration, via-point
//! and height vary per episode) aimed at where the target *was* when the approach started — the
//! global action — then closed-loop last-inch corrections that read where the target and the
//! hand are *now* — the local action — then the grasp (and for PickCoin the lift). The hand is
//! read as executed, so the corrections also cancel the actuation drift.
//!
//! Scoring follows the paper's appendix ("Scoring criteria"): GraspNeck scores 1 if the robot
//! grasps the banana's neck (both fingers on an intact neck, gripper closed), else 0; PickCoin
//! (no appendix entry; the paper counts successful picks) scores 1 when the object is lifted
//! at least 2 cm and held between both fingers. SupportRight/SupportLeft (no appendix entry;
//! the paper's failure mode is "not accurately supporting the bowl") score 1 when a pad of the
//! effective hand touches the bowl's wall and the bowl still stands upright.
//!
//! PeelNeck and Push* (the neck bent open and peeled after GraspNeck) are in [`neck_tasks`];
//! ReachRight, PeelRight, Reposition, ReachLeft and PeelLeft (the peels of a banana after
//! PeelNeck, with the hard-to-reach cases of ReachRight and ReachLeft) are in [`peel_tasks`],
//! with their scores.
//!
//! GraspBanana and PickUp (the banana on the table, grasped and picked up by the left hand) are
//! in [`banana_tasks`].
//!
//! Simulated: PickCoin (coin or memory card), GraspBanana, PickUp, GraspNeck, PeelNeck,
//! SupportRight, SupportLeft, ReachRight, PeelRight, Reposition, ReachLeft, PeelLeft (Push* as
//! [`neck_tasks::push_step`]), Move (in [`bowl_tasks`], with the tray). Every subtask of
//! Table I, PickCoin and MoveBowl has a setup; other (task, subtask) pairs return
//! [`SimError::UnsupportedSubtask`].

use crate::error::SimError;
use crate::objects::{self, Banana, BananaShape, ThinKind};
use crate::peel::StripId;
use crate::world::{ArmTarget, World, WorldConfig, pose_to_iso};
use gcda_types::{ArmPose, ArmSide, ArmState, Bimanual, HardToReachCase, SubtaskId, TaskId};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde::Serialize;

pub mod banana_tasks;
pub mod bowl_tasks;
pub mod consecutive;
pub mod neck_tasks;
pub mod peel_tasks;

/// PickCoin squeezes with the pad spring alone (about 0.3 N on a 22 mm coin, ample for 9 g):
/// a firmer squeeze pops a 2 mm coin out from between flat pads in rapier.
const THIN_GRIP_FORCE_N: f32 = 0.0;

/// Natural frequency of dynamic-dynamic contacts in the worlds where a hand grips the banana
/// (its peel, neck or body), Hz. Pinching between two dynamic fingers is a dynamic-dynamic
/// contact: rapier's default softness for those (30 Hz) lets 2.5 N push a 12 g pad millimetres
/// into a peel and through it (and a 10 N grip 13 mm into the banana's body, measured in
/// PickUp); 150 Hz keeps a 6 N pinch about 1 mm deep.
pub(crate) const GRIP_CONTACT_HZ: f32 = 150.0;
/// Damping ratio of those contacts (rapier: 10).
pub(crate) const GRIP_CONTACT_DAMPING: f32 = 5.0;

/// The default of [`TaskConfig::aim_error_m`]: the operator's global motion ends within 6 mm (per
/// horizontal axis) of the coin or the neck.
pub const DEFAULT_AIM_ERROR_M: f32 = 0.006;

/// Options of the task generators.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TaskConfig {
    /// The world (physics step, layout, actuation, grippers, camera preset).
    pub world: WorldConfig,
    /// PickCoin's object.
    pub thin: ThinKind,
    /// The table cloths scenes draw from (known: the demonstrations'; novel: the robustness
    /// experiment's unseen backgrounds).
    pub backdrop: objects::Backdrop,
    /// Finger force cap used for PickCoin, newtons.
    pub thin_grip_force_n: f32,
    /// PickCoin and GraspNeck: how far (metres, per horizontal axis, uniform) the operator's
    /// global motion aims beside the coin or the neck before the reactive phase corrects it. The
    /// default, [`DEFAULT_AIM_ERROR_M`], makes the reactive phase a near-straight descent, so a
    /// local-action network trained on it never sees a hand that arrives beside its target, which
    /// is where a learned global action leaves it (PickCoin: 35-50 mm off in closed loop). A
    /// wider aim puts such corrections into the demonstrations; on its own it did not make
    /// PickCoin's local network correct sideways (30 mm: 0/50, `docs/benchmarks.md`).
    pub aim_error_m: f32,
    /// Finger force cap used for GraspNeck, newtons (the neck breaks at 8-10 N of squeeze).
    pub neck_grip_force_n: f32,
    /// Fewest and most distractors on the table.
    pub distractors: [usize; 2],
    /// Longest demonstration, ticks.
    pub max_ticks: usize,
    /// Finger force cap used for PeelRight (and ReachRight's world), newtons: a firm pinch on
    /// the peel (the pulp breaks at 12-16 N of finger press, the peel does not crush).
    pub peel_grip_force_n: f32,
    /// ReachRight's or ReachLeft's hard-to-reach case (`None`: a normal demonstration). Other
    /// subtasks ignore it.
    pub case: Option<HardToReachCase>,
    /// The peeling subtasks (ReachRight, PeelRight, Reposition, ReachLeft, PeelLeft): draw the
    /// banana (shape, pose, Reposition's roll, strips, tear thresholds, cloth,
    /// distractors) from this seed instead of the episode seed, so that several episodes share
    /// one banana (the paper repeats non-destructive subtasks 10-20 times per banana); the hand
    /// start, the expert and the actuation still follow the episode seed. GraspBanana, PickUp
    /// and GraspNeck: the banana's shape (length, curvature, thickness, colour, spots, neck)
    /// comes from this seed ([`shared_banana_shape`]); where it lies, the cloth and the
    /// distractors still vary per episode, as when a person puts the same banana down again.
    pub banana_seed: Option<u64>,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            world: WorldConfig::default(),
            thin: ThinKind::Coin,
            backdrop: objects::Backdrop::Known,
            thin_grip_force_n: THIN_GRIP_FORCE_N,
            aim_error_m: DEFAULT_AIM_ERROR_M,
            neck_grip_force_n: 4.0,
            distractors: [0, 3],
            max_ticks: 60,
            peel_grip_force_n: 6.0,
            case: None,
            banana_seed: None,
        }
    }
}

/// What the expert does this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExpertCommand {
    /// Targets for both arms.
    pub targets: Bimanual<ArmTarget>,
    /// The point the operator attends (drives the eye tracker), world frame.
    pub look_at_m: Vector,
    /// True when the demonstration is over: this command is not executed, the current state is
    /// the goal state `s_T`.
    pub done: bool,
}

/// A scripted demonstrator.
pub trait Expert: Send {
    /// The command for the current tick.
    fn step(&mut self, world: &World) -> ExpertCommand;
}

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
/// closer) is held. [`setup`] wraps every expert in it.
struct SpeedLimited(Box<dyn Expert>);

impl Expert for SpeedLimited {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let mut cmd = self.0.step(world);
        limit_command(world, &mut cmd.targets);
        cmd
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

/// A subtask ready to run: the world in its start state and the expert.
pub struct TaskSetup {
    /// The world.
    pub world: World,
    /// The demonstrator.
    pub expert: Box<dyn Expert>,
    /// Where the operator looks at the start (their own hand).
    pub look_start_m: Vector,
    /// The arm whose end-effector decides the global/local boundary.
    pub effective_arm: ArmSide,
    /// The finger of `effective_arm` that is the effective end-effector (ReachRight: the upper
    /// finger, ReachLeft: the lower one), by index into [`World::finger_colliders`]; `None`: the
    /// tool-centre point.
    pub effective_finger: Option<usize>,
    /// The hard-to-reach case of this start state (`Normal` for all but Reach*'s cases).
    pub case: HardToReachCase,
}

impl TaskSetup {
    /// The effective end-effector point in the world: the effective finger's pad tip
    /// ([`World::fingertip_m`]) or the effective arm's tool-centre point.
    pub fn effective_point(&self) -> Vector {
        match self.effective_finger {
            Some(k) => self.world.fingertip_m(self.effective_arm, k),
            None => self.world.tool_iso(self.effective_arm).translation,
        }
    }
}

/// The banana's shape: from [`TaskConfig::banana_seed`] when set (one banana for many episodes),
/// else the next draw of the episode's stream `rng`.
pub(crate) fn shared_banana_shape(cfg: &TaskConfig, rng: &mut ChaCha8Rng) -> BananaShape {
    match cfg.banana_seed {
        Some(b) => BananaShape::random(&mut ChaCha8Rng::seed_from_u64(b ^ 0x5a4e_ba7a)),
        None => BananaShape::random(rng),
    }
}

/// Tool pointing straight down (`roll = pi`) with yaw `yaw_rad`.
pub fn tool_down(position_m: [f32; 3], yaw_rad: f32) -> ArmPose {
    ArmPose {
        position_m,
        euler_rad: [std::f32::consts::PI, 0.0, yaw_rad],
    }
}

/// The gcda pose of a rapier position and rotation.
pub fn pose_of(p: Vector, r: Rotation) -> ArmPose {
    let m = Matrix::from_quat(r);
    let rot = [
        [m.x_axis.x, m.y_axis.x, m.z_axis.x],
        [m.x_axis.y, m.y_axis.y, m.z_axis.y],
        [m.x_axis.z, m.y_axis.z, m.z_axis.z],
    ];
    ArmPose::from_rotation_matrix(p.into(), &rot)
}

/// Minimum-jerk time scaling `10 t^3 - 15 t^4 + 6 t^5`.
pub fn min_jerk(t: f32) -> f32 {
    let t = t.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

fn clamp_norm(v: Vector, max: f32) -> Vector {
    let n = v.length();
    if n > max && n > 0.0 { v * (max / n) } else { v }
}

/// A smooth approach: minimum-jerk from `start` to `goal` over `ticks`, bowed through a via
/// offset, with the gripper pre-shaped on the way.
#[derive(Debug, Clone, Copy)]
struct Approach {
    start: Pose,
    goal: Pose,
    via_m: Vector,
    ticks: usize,
    /// Time-warp exponent: < 1 starts fast and lands slowly, > 1 the opposite.
    warp: f32,
    gripper_from: f32,
    gripper_to: f32,
}

impl Approach {
    /// Tick `k` of the approach: its target and the phase of the next tick (the last approach
    /// tick hands over to the closed-loop `Local(0)`).
    fn step(&self, k: usize) -> (ArmTarget, Phase) {
        let (pose, gripper) = self.at(k);
        let next = if k + 1 >= self.ticks {
            Phase::Local(0)
        } else {
            Phase::Approach(k + 1)
        };
        (ArmTarget { pose, gripper }, next)
    }

    fn at(&self, k: usize) -> (ArmPose, f32) {
        let tau = ((k + 1) as f32 / self.ticks as f32)
            .clamp(0.0, 1.0)
            .powf(self.warp);
        let s = min_jerk(tau);
        let p = self.start.translation.lerp(self.goal.translation, s)
            + self.via_m * (std::f32::consts::PI * tau).sin();
        let r = self.start.rotation.slerp(self.goal.rotation, s);
        (
            pose_of(p, r),
            self.gripper_from + (self.gripper_to - self.gripper_from) * s,
        )
    }
}

/// A pull with the gripper closed in two straight minimum-jerk legs, out from the surface and
/// then along the peel: the global phase of the PeelNeck, PeelRight and PeelLeft experts.
#[derive(Debug, Clone, Copy)]
struct ClosedPull {
    out: Approach,
    along: Approach,
}

impl ClosedPull {
    /// From `start` to `mid` over `out_ticks`, then to `goal` over `along_ticks`.
    fn new(start: Pose, mid: Pose, goal: Pose, out_ticks: usize, along_ticks: usize) -> Self {
        let leg = |start, goal, ticks| Approach {
            start,
            goal,
            via_m: Vector::ZERO,
            ticks,
            warp: 1.0,
            gripper_from: 1.0,
            gripper_to: 1.0,
        };
        Self {
            out: leg(start, mid, out_ticks),
            along: leg(mid, goal, along_ticks),
        }
    }

    /// Tick `k` of the pull: its target and whether it is the last tick.
    fn step(&self, k: usize) -> (ArmTarget, bool) {
        let (pose, gripper) = if k < self.out.ticks {
            self.out.at(k)
        } else {
            self.along.at(k - self.out.ticks)
        };
        (
            ArmTarget { pose, gripper },
            k + 1 >= self.out.ticks + self.along.ticks,
        )
    }
}

#[derive(Debug, Clone, Copy)]
enum Phase {
    Approach(usize),
    Local(usize),
    Close(usize),
    Lift(usize),
    Done,
}

/// The mean turn of the hand per tick in an approach, radians (see [`random_approach`]).
const MEAN_TURN_RAD_PER_TICK: f32 = 0.2;

fn random_approach(
    rng: &mut ChaCha8Rng,
    start: Pose,
    goal: Pose,
    gripper_from: f32,
    gripper_to: f32,
) -> Approach {
    let dist = (goal.translation - start.translation).length();
    // A person turns the hand at most ~0.2 rad per tick on average (~60 deg/s; the minimum-jerk
    // peak is ~2x that, well inside the UR5's 0.63 rad per tick): a long turn takes more ticks.
    let turn = start.rotation.angle_between(goal.rotation);
    let turn_ticks = (turn / MEAN_TURN_RAD_PER_TICK).ceil() as usize;
    let ticks = ((dist / rng.random_range(0.04..0.07)).round() as usize)
        .clamp(5, 14)
        .max(turn_ticks);
    let dir = (goal.translation - start.translation).normalize_or(Vector::X);
    let side = dir.cross(Vector::Z).normalize_or(Vector::Y);
    let via = side * rng.random_range(-0.04..0.04) + Vector::Z * rng.random_range(0.0..0.04);
    Approach {
        start,
        goal,
        via_m: via,
        ticks,
        warp: rng.random_range(0.8..1.25),
        gripper_from,
        gripper_to,
    }
}

fn hold(world: &World, side: ArmSide) -> ArmTarget {
    ArmTarget {
        pose: world.tool_pose(side),
        gripper: world.state().get(side).gripper,
    }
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

// ---------------------------------------------------------------------------------------------
// PickCoin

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

impl PickCoinExpert {
    fn coin(&self, world: &World) -> Vector {
        world
            .scene
            .thin
            .and_then(|t| world.physics.bodies.get(t.body))
            .map(|b| b.translation())
            .unwrap_or(Vector::ZERO)
    }
}

impl Expert for PickCoinExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let coin = self.coin(world);
        let mut done = false;
        let right = match self.phase {
            Phase::Approach(k) => {
                let (target, next) = self.approach.step(k);
                self.phase = next;
                target
            }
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
                let mut t = ArmTarget {
                    gripper: 1.0,
                    ..self.last
                };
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
        ExpertCommand {
            targets: Bimanual::new(self.left, right),
            look_at_m: coin,
            done,
        }
    }
}

fn setup_pick_coin(seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let table = objects::random_table_in(cfg.backdrop, &mut rng);
    let left0 = ArmState {
        pose: tool_down([-0.32, -0.05, 0.30], 0.0),
        gripper: 0.0,
    };
    let right0 = ArmState {
        pose: tool_down(
            [
                rng.random_range(0.20..0.30),
                rng.random_range(-0.12..0.0),
                rng.random_range(0.22..0.34),
            ],
            rng.random_range(-0.5..0.5),
        ),
        gripper: 0.0,
    };
    let wcfg = WorldConfig {
        seed: seed ^ 0x5eed_ac70,
        ..cfg.world
    };
    let mut world = World::new(wcfg, &Bimanual::new(left0, right0), table)?;
    // A thin object is pinched gently (a firm squeeze pops a 2 mm coin out of flat pads).
    world.set_gripper_max_force(ArmSide::Right, cfg.thin_grip_force_n);
    let xy = [rng.random_range(-0.10..0.12), rng.random_range(0.0..0.20)];
    let yaw = rng.random_range(-1.5..1.5);
    let thin = objects::add_thin(&mut world.physics, cfg.thin, xy, yaw, &mut rng);
    world.scene.thin = Some(thin);
    let n_d = rng.random_range(cfg.distractors[0]..=cfg.distractors[1].max(cfg.distractors[0]));
    let avoid = [xy, [0.25, -0.05], [-0.32, -0.05]];
    world.scene.distractors = objects::add_distractors(&mut world.physics, n_d, &avoid, 0.09, &mut rng);
    // Let everything settle on the table (not recorded).
    let h = Bimanual::new(ArmTarget::from(left0), ArmTarget::from(right0));
    world.step_tick(&h)?;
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
    Ok(TaskSetup {
        look_start_m: start.translation,
        world,
        expert: Box::new(expert),
        effective_arm: ArmSide::Right,
        effective_finger: None,
        case: HardToReachCase::Normal,
    })
}

// ---------------------------------------------------------------------------------------------
// The banana in the left hand (GraspNeck and the peeling subtasks)

/// The ranges of the left hand's start pose when it holds the banana (the state after PickUp):
/// tool pointing to the right (`+x`, yaw drawn in `[-yaw_rad, yaw_rad]`), fingers closing along
/// `y`, gripper at 0.5, position drawn uniformly in the box. One draw takes four numbers from
/// the stream, in this order: yaw, x, y, z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct HeldBananaHand {
    /// Largest yaw of the hand off `+x`, radians.
    pub yaw_rad: f32,
    /// Position range per axis, metres.
    pub x_m: [f32; 2],
    /// See `x_m`.
    pub y_m: [f32; 2],
    /// See `x_m`.
    pub z_m: [f32; 2],
}

impl HeldBananaHand {
    /// GraspNeck: the banana as PickUp leaves it, spread over the work area. The box lies near
    /// enough to the right arm that it reaches every neck with the elbow bent: from the far corner
    /// of a box 2 cm further left and further from the arms (x -0.10..-0.04, y 0.02..0.10) the
    /// right arm reaches the neck only stretched out straight, at the elbow singularity, which the
    /// teleoperation interface ([`TELEOP_MIN_ELBOW_BEND_RAD`]) stops short of (GraspNeck 0.875
    /// over 24 episodes with that box).
    pub const GRASP_NECK: HeldBananaHand = HeldBananaHand {
        yaw_rad: 0.25,
        x_m: [-0.08, -0.02],
        y_m: [0.0, 0.08],
        z_m: [0.10, 0.14],
    };

    /// The peeling subtasks (after Push* moved the neck 30 mm to the left): a narrower range a
    /// little further left, so that the right hand reaches the peels with room to pull.
    pub const PEELING: HeldBananaHand = HeldBananaHand {
        yaw_rad: 0.2,
        x_m: [-0.12, -0.07],
        y_m: [0.02, 0.08],
        z_m: [0.10, 0.13],
    };

    /// Draws the left hand's start state.
    pub fn draw(&self, rng: &mut ChaCha8Rng) -> ArmState {
        let hold_yaw: f32 = rng.random_range(-self.yaw_rad..self.yaw_rad);
        let left_rot = Rotation::from_rotation_z(hold_yaw)
            * Rotation::from_mat3(&Matrix::from_cols(Vector::Y, Vector::Z, Vector::X));
        let left_pos = Vector::new(
            rng.random_range(self.x_m[0]..self.x_m[1]),
            rng.random_range(self.y_m[0]..self.y_m[1]),
            rng.random_range(self.z_m[0]..self.z_m[1]),
        );
        ArmState {
            pose: pose_of(left_pos, left_rot),
            gripper: 0.5,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// GraspNeck

struct GraspNeckExpert {
    phase: Phase,
    approach: Approach,
    yaw_ref: Vector,
    pre_height_m: f32,
    grip_depth_frac: f32,
    gain: f32,
    left: ArmTarget,
    last: ArmTarget,
}

impl GraspNeckExpert {
    fn neck(world: &World) -> (Vector, Vector, f32) {
        let b: Option<&Banana> = world.scene.banana.as_ref();
        match b.and_then(|b| {
            b.neck_in_world(&world.physics)
                .map(|(p, a)| (p, a, b.neck_length_m))
        }) {
            Some(x) => x,
            None => (Vector::ZERO, Vector::Z, 0.03),
        }
    }

    /// Grasp orientation: approach along the neck axis, closing axis as near `yaw_ref` as possible.
    fn grasp_rot(&self, axis: Vector) -> Rotation {
        let z = -axis;
        let x = (self.yaw_ref - z * self.yaw_ref.dot(z)).normalize_or(Vector::X);
        let y = z.cross(x);
        Rotation::from_mat3(&Matrix::from_cols(x, y, z)).normalize()
    }
}

impl Expert for GraspNeckExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let (tip, axis, neck_len) = Self::neck(world);
        let mut done = false;
        let right = match self.phase {
            Phase::Approach(k) => {
                let (target, next) = self.approach.step(k);
                self.phase = next;
                target
            }
            Phase::Local(k) => {
                let meas = world.tool_iso(ArmSide::Right).translation;
                let goal = tip - axis * (self.grip_depth_frac * neck_len);
                let err = goal - meas;
                let axial = axis * err.dot(axis);
                let lateral = err - axial;
                let converged = lateral.length() < 0.0015 && axial.length() < 0.0015;
                self.phase = if converged || k >= 20 {
                    Phase::Close(0)
                } else {
                    Phase::Local(k + 1)
                };
                let mut step = clamp_norm(lateral * self.gain, 0.008);
                let ax = if lateral.length() < 0.004 {
                    clamp_norm(axial, 0.012)
                } else {
                    clamp_norm(axial * 0.2, 0.004)
                };
                // Never descend below the pre-grasp height while far off the axis.
                step += ax;
                let next = if converged { meas + err } else { meas + step };
                ArmTarget {
                    pose: pose_of(next, self.grasp_rot(axis)),
                    gripper: self.last.gripper,
                }
            }
            Phase::Close(k) => {
                self.phase = if k >= 1 { Phase::Done } else { Phase::Close(k + 1) };
                ArmTarget {
                    gripper: 1.0,
                    ..self.last
                }
            }
            Phase::Lift(_) | Phase::Done => {
                done = true;
                self.last
            }
        };
        self.last = right;
        let _ = self.pre_height_m;
        ExpertCommand {
            targets: Bimanual::new(self.left, right),
            look_at_m: tip - axis * (0.5 * neck_len),
            done,
        }
    }
}

/// A uniform draw from `(-e, e)`, or 0 for `e <= 0` (an operator who aims exactly; the draw of
/// an empty range would panic).
fn symmetric(rng: &mut ChaCha8Rng, e: f32) -> f32 {
    if e > 0.0 { rng.random_range(-e..e) } else { 0.0 }
}

/// GraspNeck's expert from the world as it is (the banana in the left hand, which holds at
/// `left`): approach to 5-8 cm above the neck's tip along its axis, then the closed-loop last
/// inch and the grasp.
fn grasp_neck_expert(
    world: &World,
    rng: &mut ChaCha8Rng,
    left: ArmTarget,
    aim_error_m: f32,
) -> GraspNeckExpert {
    let start = world.tool_iso(ArmSide::Right);
    let (tip, axis, _) = GraspNeckExpert::neck(world);
    let yaw_ref = Rotation::from_rotation_z(rng.random_range(-0.4..0.4)) * (start.rotation * Vector::X);
    let mut expert = GraspNeckExpert {
        phase: Phase::Approach(0),
        approach: random_approach(rng, start, start, 0.0, 0.0),
        yaw_ref,
        pre_height_m: rng.random_range(0.05..0.08),
        grip_depth_frac: rng.random_range(0.6..0.75),
        gain: rng.random_range(0.55..0.85),
        left,
        last: hold(world, ArmSide::Right),
    };
    let aim = tip
        + axis * expert.pre_height_m
        + Vector::new(symmetric(rng, aim_error_m), symmetric(rng, aim_error_m), 0.0);
    let goal = Pose::from_parts(aim, expert.grasp_rot(axis));
    let preshape = rng.random_range(0.3..0.45);
    expert.approach = random_approach(rng, start, goal, 0.0, preshape);
    expert
}

/// GraspNeck's expert for the consecutive run ([`consecutive`]), from the world as PickUp left it.
fn grasp_neck_expert_from(world: &World, rng: &mut ChaCha8Rng) -> Box<dyn Expert> {
    Box::new(grasp_neck_expert(
        world,
        rng,
        hold(world, ArmSide::Left),
        DEFAULT_AIM_ERROR_M,
    ))
}

fn setup_grasp_neck(seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let table = objects::random_table_in(cfg.backdrop, &mut rng);
    let shape = shared_banana_shape(cfg, &mut rng);
    // Left hand holds the banana (the state after PickUp), tool pointing to the right.
    let left0 = HeldBananaHand::GRASP_NECK.draw(&mut rng);
    let left_pos = Vector::from_array(left0.pose.position_m);
    let right0 = ArmState {
        pose: tool_down(
            [
                rng.random_range(0.20..0.30),
                rng.random_range(-0.10..0.02),
                rng.random_range(0.32..0.42),
            ],
            rng.random_range(-0.4..0.4),
        ),
        gripper: 0.0,
    };
    let wcfg = WorldConfig {
        seed: seed ^ 0x5eed_ba7a,
        ..cfg.world
    };
    let mut world = World::new(wcfg, &Bimanual::new(left0, right0), table)?;
    world.set_gripper_max_force(ArmSide::Right, cfg.neck_grip_force_n);
    // Banana frame: starts along +z, bends to +x; lean it so the neck points up, turn its bend.
    let bend = shape.length_m / shape.curvature_radius_m;
    let lean = rng.random_range(0.65..0.85) * bend + rng.random_range(-0.1..0.1);
    let banana_rot =
        Rotation::from_rotation_z(rng.random_range(-0.5..0.5)) * Rotation::from_rotation_y(-lean);
    let left_iso = world.tool_iso(ArmSide::Left);
    let grip_world = left_iso.translation - (left_iso.rotation * Vector::Z) * 0.015;
    let (grip_local, _) = shape.axis_at(0.25 * shape.length_m);
    let banana_pos = grip_world - banana_rot * grip_local;
    let banana_pose = Pose::from_parts(banana_pos, banana_rot);
    let banana = objects::add_banana(&mut world.physics, &shape, banana_pose);
    let hand_from_banana = left_iso.inverse() * banana_pose;
    let joint = FixedJointBuilder::new()
        .local_frame1(hand_from_banana)
        .local_frame2(Pose::IDENTITY)
        .contacts_enabled(false);
    world
        .physics
        .insert_impulse_joint(world.hand_body(ArmSide::Left), banana.body, joint);
    world.scene.banana = Some(banana);
    let n_d = rng.random_range(cfg.distractors[0]..=cfg.distractors[1].max(cfg.distractors[0]));
    let avoid = [[left_pos.x, left_pos.y], [0.25, -0.05], [-0.32, -0.05]];
    world.scene.distractors = objects::add_distractors(&mut world.physics, n_d, &avoid, 0.09, &mut rng);
    let h = Bimanual::new(ArmTarget::from(left0), ArmTarget::from(right0));
    world.step_tick(&h)?;
    let start = world.tool_iso(ArmSide::Right);
    let expert = grasp_neck_expert(&world, &mut rng, ArmTarget::from(left0), cfg.aim_error_m);
    Ok(TaskSetup {
        look_start_m: start.translation,
        world,
        expert: Box::new(expert),
        effective_arm: ArmSide::Right,
        effective_finger: None,
        case: HardToReachCase::Normal,
    })
}

// ---------------------------------------------------------------------------------------------
// MoveBowl: SupportRight / SupportLeft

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
    fn bowl(world: &World) -> (Vector, f32, f32) {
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

    /// The contact point: the pad's inner face on the wall, pad centred on the radial line.
    fn goal(world: &World, side: ArmSide, height_frac: f32) -> Vector {
        let (c, r, h) = Self::bowl(world);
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
            Phase::Approach(k) => {
                let (target, next) = self.approach.step(k);
                self.phase = next;
                target
            }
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
                let out = (goal - Self::bowl(world).0).with_z(0.0).normalize_or(Vector::X);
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
                let (c, _, _) = Self::bowl(world);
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
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ ((side == ArmSide::Left) as u64) << 40);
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
    let wcfg = WorldConfig {
        seed: seed ^ 0x5eed_b0e1,
        ..cfg.world
    };
    let mut world = World::new(wcfg, &init, table)?;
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
    let n_d = rng.random_range(cfg.distractors[0]..=cfg.distractors[1].max(cfg.distractors[0]));
    let avoid = [
        xy,
        park(ArmSide::Left)[..2].try_into().unwrap_or([0.0; 2]),
        park(ArmSide::Right)[..2].try_into().unwrap_or([0.0; 2]),
    ];
    world.scene.distractors = objects::add_distractors(&mut world.physics, n_d, &avoid, 0.12, &mut rng);
    let hold_t = init.map(|_, s| ArmTarget::from(s));
    world.step_tick(&hold_t)?;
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
    Ok(TaskSetup {
        look_start_m: start.translation,
        world,
        expert: Box::new(expert),
        effective_arm: side,
        effective_finger: None,
        case: HardToReachCase::Normal,
    })
}

/// Builds the start state and the expert of a subtask.
pub fn setup(task: TaskId, subtask: SubtaskId, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let mut setup = setup_unlimited(task, subtask, seed, cfg)?;
    setup.expert = Box::new(SpeedLimited(setup.expert));
    Ok(setup)
}

fn setup_unlimited(
    task: TaskId,
    subtask: SubtaskId,
    seed: u64,
    cfg: &TaskConfig,
) -> Result<TaskSetup, SimError> {
    match (task, subtask) {
        (TaskId::PickCoin, SubtaskId::PickCoin) => setup_pick_coin(seed, cfg),
        (TaskId::Banana, SubtaskId::GraspBanana) => banana_tasks::setup_grasp_banana(seed, cfg),
        (TaskId::Banana, SubtaskId::PickUp) => banana_tasks::setup_pick_up(seed, cfg),
        (TaskId::Banana, SubtaskId::GraspNeck) => setup_grasp_neck(seed, cfg),
        (TaskId::Banana, SubtaskId::PeelNeck) => neck_tasks::setup_peel_neck(seed, cfg),
        (TaskId::MoveBowl, SubtaskId::SupportRight) => setup_support(ArmSide::Right, seed, cfg),
        (TaskId::MoveBowl, SubtaskId::SupportLeft) => setup_support(ArmSide::Left, seed, cfg),
        (TaskId::MoveBowl, SubtaskId::Move) => bowl_tasks::setup_move(seed, cfg),
        (TaskId::Banana, SubtaskId::ReachRight) => peel_tasks::setup_reach(StripId::Right, seed, cfg),
        (TaskId::Banana, SubtaskId::PeelRight) => peel_tasks::setup_peel(StripId::Right, seed, cfg),
        (TaskId::Banana, SubtaskId::Reposition) => peel_tasks::setup_reposition(seed, cfg),
        (TaskId::Banana, SubtaskId::ReachLeft) => peel_tasks::setup_reach(StripId::Left, seed, cfg),
        (TaskId::Banana, SubtaskId::PeelLeft) => peel_tasks::setup_peel(StripId::Left, seed, cfg),
        _ => Err(SimError::UnsupportedSubtask {
            subtask: subtask.name(),
            task: task.name(),
        }),
    }
}

fn touching(world: &World, a: ColliderHandle, b: ColliderHandle) -> bool {
    world
        .physics
        .contact_pair(a, b)
        .is_some_and(|p| p.has_any_active_contact())
}

/// Where the demonstrator attends during `subtask`, from the world as it is: the point its eye
/// tracker fixates, which `gcda run` measures the predicted gaze against and `--oracle-gaze`
/// looks at. The coin (PickCoin); the grasp point a quarter along the banana (GraspBanana); the
/// banana's middle (PickUp); the neck's middle (GraspNeck, Push*, and PeelNeck, whose expert
/// looks at the neck's base and then the peel's front); the flap's border of the strip being
/// reached or peeled (ReachRight/PeelRight: the right strip; Reposition, ReachLeft/PeelLeft: the
/// left strip); the middle of the bowl (SupportRight/SupportLeft, whose experts look at their
/// contact point on its wall, and Move, whose expert looks at the bowl and then the tray). `None`
/// when the scene lacks the object.
pub fn look_point(subtask: SubtaskId, world: &World) -> Option<Vector> {
    let banana = || world.scene.banana.as_ref();
    let border = |id: StripId| {
        world
            .scene
            .strip(id)
            .and_then(|s| s.border_in_world(&world.physics))
            .map(|(b, _)| b)
    };
    match subtask {
        SubtaskId::PickCoin => world
            .scene
            .thin
            .and_then(|t| world.physics.bodies.get(t.body))
            .map(|b| b.translation()),
        SubtaskId::GraspBanana => banana_tasks::grasp_look(world),
        SubtaskId::PickUp => banana()?.middle_in_world(&world.physics),
        SubtaskId::GraspNeck | SubtaskId::Push | SubtaskId::PeelNeck => {
            banana()?.neck_centre_in_world(&world.physics)
        }
        SubtaskId::ReachRight | SubtaskId::PeelRight => border(StripId::Right),
        SubtaskId::Reposition | SubtaskId::ReachLeft | SubtaskId::PeelLeft => border(StripId::Left),
        SubtaskId::SupportRight | SubtaskId::SupportLeft | SubtaskId::Move => {
            world.scene.bowl.as_ref().map(|_| {
                let (c, _, h) = SupportExpert::bowl(world);
                c + Vector::Z * (0.5 * h)
            })
        }
    }
}

/// The appendix score (0 / 0.5 / 1) of a subtask from the world state at its end.
pub fn score(subtask: SubtaskId, world: &World) -> f32 {
    let fingers = world.finger_colliders(ArmSide::Right);
    let closed = world.state().right.gripper >= 0.9;
    match subtask {
        SubtaskId::PickCoin => {
            let Some(thin) = world.scene.thin else { return 0.0 };
            let Some(body) = world.physics.bodies.get(thin.body) else {
                return 0.0;
            };
            let lifted = body.translation().z > thin.half_thickness_m + 0.02;
            let held = fingers.iter().all(|&f| touching(world, f, thin.collider));
            if lifted && held && closed { 1.0 } else { 0.0 }
        }
        SubtaskId::GraspNeck => {
            let Some(banana) = world.scene.banana.as_ref() else {
                return 0.0;
            };
            let held = fingers.iter().all(|&f| touching(world, f, banana.neck));
            if held && closed && !banana.neck_broken {
                1.0
            } else {
                0.0
            }
        }
        SubtaskId::SupportRight | SubtaskId::SupportLeft => {
            let side = if subtask == SubtaskId::SupportRight {
                ArmSide::Right
            } else {
                ArmSide::Left
            };
            let Some(bowl) = world.scene.bowl.as_ref() else {
                return 0.0;
            };
            let pads = world.finger_colliders(side);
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
        SubtaskId::GraspBanana => banana_tasks::score_grasp_banana(world),
        SubtaskId::PickUp => banana_tasks::score_pick_up(world),
        SubtaskId::Move => bowl_tasks::score_move(world),
        SubtaskId::PeelNeck => neck_tasks::score_peel_neck(world),
        SubtaskId::ReachRight => peel_tasks::score_reach(world, StripId::Right),
        SubtaskId::PeelRight => peel_tasks::score_peel(world, StripId::Right),
        SubtaskId::Reposition => peel_tasks::score_reposition(world),
        SubtaskId::ReachLeft => peel_tasks::score_reach(world, StripId::Left),
        SubtaskId::PeelLeft => peel_tasks::score_peel(world, StripId::Left),
        _ => 0.0,
    }
}

/// The subtask success detector: score above 0.5 (the paper's success rate criterion).
pub fn subtask_succeeded(subtask: SubtaskId, world: &World) -> bool {
    score(subtask, world) > 0.5
}
