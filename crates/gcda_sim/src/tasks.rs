//! Subtasks: randomised start states, scripted experts, geometric labels and scoring.
//!
//! Experts demonstrate like a teleoperator: a smooth minimum-jerk approach (duration, via-point
//! and height vary per episode) aimed at where the target *was* when the approach started — the
//! global action — then closed-loop last-inch corrections that read where the target and the
//! hand are *now* — the local action — then the grasp (and for PickCoin the lift). The hand is
//! read as executed, so the corrections also cancel the actuation drift.
//!
//! Scoring follows the paper's appendix ("Scoring criteria"); each subtask's module says how it
//! scores, and where the appendix has no entry, what we score instead.
//!
//! # Where a subtask lives
//! Each simulated subtask has one module with its start state, its expert, where its operator
//! looks and its score, behind the crate's `Subtask` trait; `family` below is the one table from
//! a [`SubtaskId`] to it, which [`setup`], [`look_point`], [`score`] and the consecutive run's
//! [`consecutive::expert_for`] dispatch through. Adding a subtask is a module and a line of
//! that table.
//! - [`pick_coin`]: PickCoin (coin or memory card).
//! - [`grasp_banana`], [`pick_up`]: the banana on the table grasped and picked up by the left hand
//!   (their shared table scene: [`table_banana`]).
//! - [`grasp_neck`]: GraspNeck. [`push`]: Push* (hand-crafted: a step of the consecutive run, no
//!   setup, [`push::push_step`]). [`peel_neck`]: PeelNeck.
//! - [`reach`]: ReachRight and ReachLeft (with their hard-to-reach cases); [`peel_side`]:
//!   PeelRight and PeelLeft; [`reposition`]: Reposition; their shared start state (the banana after
//!   PeelNeck): [`peeling`].
//! - [`support`]: SupportRight and SupportLeft; [`move_bowl`]: Move (with the tray).
//!
//! Shared pieces: [`motion`] (poses, the minimum-jerk approach, the closed pull, holding still),
//! [`teleop`] (the teleoperation interface every expert goes through,
//! [`TELEOP_MAX_JOINT_STEP_RAD`]), [`banana`] (the banana in the left hand), and here the
//! configuration, the start-scene world (`start_world`) and the table. [`consecutive`] runs the
//! banana subtasks one after another in one world. The random streams' salts are
//! `crate::seeds::Salt`.
//!
//! Every subtask of Table I, PickCoin and MoveBowl has a setup except Push*; other (task, subtask)
//! pairs return [`SimError::UnsupportedSubtask`].

use crate::error::SimError;
use crate::objects::{self, ThinKind};
use crate::peel_state::StripId;
use crate::render::Material;
use crate::seeds::Salt;
use crate::world::{ArmTarget, World, WorldConfig};
use gcda_types::{ArmSide, Bimanual, BimanualState, HardToReachCase, SubtaskId, TaskId};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde::Serialize;

pub mod banana;
pub mod consecutive;
pub mod grasp_banana;
pub mod grasp_neck;
pub mod motion;
pub mod move_bowl;
pub mod peel_neck;
pub mod peel_side;
pub mod peeling;
pub mod pick_coin;
pub mod pick_up;
pub mod push;
pub mod reach;
pub mod reposition;
pub mod support;
pub mod table_banana;
pub mod teleop;

pub use motion::{min_jerk, pose_of, tool_down};
pub use teleop::{TELEOP_MAX_JOINT_STEP_RAD, TELEOP_MIN_ELBOW_BEND_RAD};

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

/// Stiffens the world's dynamic-dynamic contacts to [`GRIP_CONTACT_HZ`] and
/// [`GRIP_CONTACT_DAMPING`] (the worlds where a hand grips the banana).
pub(crate) fn stiff_grip_contacts(world: &mut World) {
    world.physics.integration_parameters.contact_softness =
        SpringCoefficients::new(GRIP_CONTACT_HZ, GRIP_CONTACT_DAMPING);
}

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
    /// comes from this seed (`banana::shared_banana_shape`); where it lies, the cloth and the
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

impl ExpertCommand {
    /// The command with the left hand at `left` and the right hand at `right`.
    pub(crate) fn new(left: ArmTarget, right: ArmTarget, look_at_m: Vector, done: bool) -> ExpertCommand {
        ExpertCommand {
            targets: Bimanual::new(left, right),
            look_at_m,
            done,
        }
    }
}

/// A scripted demonstrator.
pub trait Expert: Send {
    /// The command for the current tick.
    fn step(&mut self, world: &World) -> ExpertCommand;

    /// Whether the next [`Expert::step`] is a closed-loop correction from the state the world is
    /// in (the reactive, local phase), so that its command is the right label for any state
    /// reached there, also one the expert did not lead to (`CollectConfig::uncorrected_ticks`).
    fn reactive(&self) -> bool {
        false
    }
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

    /// A start state whose effective end-effector is `effective_arm`'s tool-centre point, in the
    /// normal case.
    pub(crate) fn new(
        world: World,
        expert: impl Expert + 'static,
        effective_arm: ArmSide,
        look_start_m: Vector,
    ) -> TaskSetup {
        TaskSetup {
            world,
            expert: Box::new(expert),
            look_start_m,
            effective_arm,
            effective_finger: None,
            case: HardToReachCase::Normal,
        }
    }
}

/// The world of a start scene: `cfg.world` with its actuation stream seeded by `seed` salted
/// with `salt`, the arms at `init`, the table covered by `table`.
pub(crate) fn start_world(
    cfg: &TaskConfig,
    seed: u64,
    salt: Salt,
    init: &BimanualState,
    table: Material,
) -> Result<World, SimError> {
    let wcfg = WorldConfig {
        seed: salt.of(seed),
        ..cfg.world
    };
    World::new(wcfg, init, table)
}

/// Draws how many distractors a scene gets, within [`TaskConfig::distractors`].
pub(crate) fn distractor_count(cfg: &TaskConfig, rng: &mut ChaCha8Rng) -> usize {
    rng.random_range(cfg.distractors[0]..=cfg.distractors[1].max(cfg.distractors[0]))
}

/// One hold tick at the start state `init` (not recorded): everything settles on the table.
pub(crate) fn settle(world: &mut World, init: &BimanualState) -> Result<(), SimError> {
    world.step_tick(&init.map(|_, s| ArmTarget::from(s)))
}

/// Whether colliders `a` and `b` touch (an active contact between them).
pub(crate) fn touching(world: &World, a: ColliderHandle, b: ColliderHandle) -> bool {
    world
        .physics
        .contact_pair(a, b)
        .is_some_and(|p| p.has_any_active_contact())
}

/// Why the consecutive run has no expert for a subtask ([`Subtask::consecutive_expert`]).
pub(crate) enum NoExpert {
    /// The subtask is not a later step of the banana run (GraspBanana's expert comes with the
    /// run's start state; the other tasks' subtasks are not in it).
    NotInRun,
    /// The world lacks what the expert needs (what it needs, in words).
    Lacks(&'static str),
}

/// One simulated subtask, or a mirrored pair with one module (the two Support*, Reach*, Peel*):
/// how its start state and expert are made, where its operator looks and how it scores. [`family`]
/// is the table of them.
pub(crate) trait Subtask: Sync {
    /// The start state and the expert of one episode (the expert not yet behind the
    /// teleoperation interface, which [`setup`] adds).
    fn setup(&self, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError>;

    /// Where the operator looks in the world as it is (see [`look_point`]).
    fn look_point(&self, world: &World) -> Option<Vector>;

    /// The score of the world at the subtask's end (see [`score`]).
    fn score(&self, world: &World) -> f32;

    /// The expert of the consecutive run ([`consecutive`]) from the world as the previous subtask
    /// left it, drawing from `rng`.
    fn consecutive_expert(&self, _world: &World, _rng: &mut ChaCha8Rng) -> Result<Box<dyn Expert>, NoExpert> {
        Err(NoExpert::NotInRun)
    }
}

/// The table of subtasks: the module that simulates each.
pub(crate) fn family(subtask: SubtaskId) -> &'static dyn Subtask {
    match subtask {
        SubtaskId::PickCoin => &pick_coin::PickCoin,
        SubtaskId::GraspBanana => &grasp_banana::GraspBanana,
        SubtaskId::PickUp => &pick_up::PickUp,
        SubtaskId::GraspNeck => &grasp_neck::GraspNeck,
        SubtaskId::Push => &push::Push,
        SubtaskId::PeelNeck => &peel_neck::PeelNeck,
        SubtaskId::ReachRight => &reach::Reach(StripId::Right),
        SubtaskId::PeelRight => &peel_side::PeelSide(StripId::Right),
        SubtaskId::Reposition => &reposition::Reposition,
        SubtaskId::ReachLeft => &reach::Reach(StripId::Left),
        SubtaskId::PeelLeft => &peel_side::PeelSide(StripId::Left),
        SubtaskId::SupportRight => &support::Support(ArmSide::Right),
        SubtaskId::SupportLeft => &support::Support(ArmSide::Left),
        SubtaskId::Move => &move_bowl::Move,
    }
}

/// The error for a (task, subtask) pair without a setup.
pub(crate) fn unsupported(task: TaskId, subtask: SubtaskId) -> SimError {
    SimError::UnsupportedSubtask {
        subtask: subtask.name(),
        task: task.name(),
    }
}

/// Builds the start state and the expert of a subtask, the expert behind the teleoperation
/// interface ([`teleop`]).
pub fn setup(task: TaskId, subtask: SubtaskId, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    if !task.spec().subtasks.contains(&subtask) {
        return Err(unsupported(task, subtask));
    }
    let mut setup = family(subtask).setup(seed, cfg)?;
    setup.expert = Box::new(teleop::SpeedLimited(setup.expert));
    Ok(setup)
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
    family(subtask).look_point(world)
}

/// The appendix score (0 / 0.5 / 1) of a subtask from the world state at its end (0 for Push*,
/// which is not scored).
pub fn score(subtask: SubtaskId, world: &World) -> f32 {
    family(subtask).score(world)
}

/// The subtask success detector: score above 0.5 (the paper's success rate criterion).
pub fn subtask_succeeded(subtask: SubtaskId, world: &World) -> bool {
    score(subtask, world) > 0.5
}
