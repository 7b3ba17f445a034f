//! The bench: table, two UR5 arms with force-capped parallel grippers, actuation noise and drift,
//! and the 5 Hz control tick.
//!
//! Layout (world frame of [`crate::camera`]): the table top is `z = 0`; the arm bases stand on
//! its back edge 0.70 m apart at `(-0.35, -0.30, 0)` (left) and `(0.35, -0.30, 0)` (right); the
//! stereo camera sits between and behind them, 0.78 m up at `y = -0.50`, tilted down by 0.9 rad, so the
//! work area `x in [-0.2, 0.2], y in [-0.05, 0.25]` is in front of both arms and in view.
//!
//! Each arm is driven kinematically along its IK joint path: a commanded end-effector pose is
//! perturbed by the actuation model (slow drift plus white noise), solved by the analytic IK
//! nearest to the current joints, and the joints are interpolated across the physics substeps
//! of the tick, every link following the forward kinematics. The hand (palm) is a kinematic body
//! at the tool-centre point; the two fingers are dynamic bodies on prismatic joints driven by a
//! force-capped position motor, so closing on an object stops at contact and squeezes with at
//! most the motor force. The state `s_t` reports the executed (measured) pose, never the command.

use crate::camera::{CameraMount, StereoRig};
use crate::error::SimError;
use crate::groups;
use crate::objects::Scene;
use crate::render::{Material, Pattern};
use crate::ur5::{Joints, Ur5};
use gcda_types::{
    ArmPose, ArmSide, ArmState, Bimanual, BimanualState, CONTROL_HZ, ForceTorque, VisionPreset,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rapier3d::glamx::glam::{DMat3, DMat4, DVec3};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// Where the arms and the camera are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BenchLayout {
    /// Arm base positions in the world, metres (bases are upright, yaw 0).
    pub base_m: Bimanual<[f32; 3]>,
    /// The stereo camera mount.
    pub camera: CameraMount,
}

impl Default for BenchLayout {
    fn default() -> Self {
        Self {
            base_m: Bimanual::new([-0.35, -0.30, 0.0], [0.35, -0.30, 0.0]),
            camera: CameraMount::PAPER,
        }
    }
}

/// How executed motion differs from the command.
///
/// Per tick, the executed position is `x_t + (1 + gain) * (cmd - x_t) + creep_t + noise`: a
/// per-episode gain error on every commanded displacement (calibration), a slowly wandering
/// creep (a bounded random walk: drift), and white noise; orientation gets white noise. An
/// absolute target therefore lands within a small, non-accumulating error of itself, whereas a
/// chain of relative moves accumulates the gain error, the creep and the noise of every step:
/// the drift of reactive control that the paper's trajectory-based global action avoids.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ActuationConfig {
    /// White position noise per tick, metres (standard deviation per axis).
    pub noise_m: f32,
    /// White orientation noise per tick, radians (standard deviation per axis).
    pub noise_rad: f32,
    /// Standard deviation of the per-episode displacement gain error (fraction, per axis).
    pub gain_error: f32,
    /// Random-walk step of the creep per tick, metres (standard deviation per axis).
    pub creep_step_m: f32,
    /// The creep is kept within this bound, metres per axis per tick.
    pub creep_max_m: f32,
}

impl Default for ActuationConfig {
    fn default() -> Self {
        Self {
            noise_m: 0.00015,
            noise_rad: 0.001,
            gain_error: 0.04,
            creep_step_m: 0.0001,
            creep_max_m: 0.0003,
        }
    }
}

impl ActuationConfig {
    /// Perfect actuation (tests of kinematics).
    pub const NONE: ActuationConfig = ActuationConfig {
        noise_m: 0.0,
        noise_rad: 0.0,
        gain_error: 0.0,
        creep_step_m: 0.0,
        creep_max_m: 0.0,
    };
}

/// Gripper geometry and motor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GripperConfig {
    /// Half the distance between the finger pads when fully open, metres.
    pub max_half_opening_m: f32,
    /// Cap of the finger motor force, newtons.
    pub max_force_n: f32,
    /// Finger half extents (thickness along the closing axis, width, half length), metres.
    pub finger_half_extents_m: [f32; 3],
    /// Distance from the flange to the tool-centre point (the fingertips), metres.
    pub tool_length_m: f32,
    /// Fastest finger speed, metres per second (a parallel gripper closes at 0.02-0.15 m/s).
    pub finger_speed_m_per_s: f32,
    /// Depth of a groove across each pad's inner face, metres; 0: flat pads. The paper re-designed
    /// the left gripper to be concave "so that the robot can grasp the banana more stably"; a
    /// concave pad here is the flat pad with two lips standing `concave_m` proud of its inner
    /// face, 2 mm and 26 mm from the fingertip, so a body lying across the pad (the banana, its
    /// axis along the pad's width) sits in the groove between them and is held at four contact
    /// lines instead of two. See [`GripperConfig::concave_left`].
    #[serde(default)]
    pub concave_m: f32,
}

impl GripperConfig {
    /// Grooved pads of [`CONCAVE_DEPTH_M`], for the left hand (the paper's concave gripper).
    pub fn concave_left() -> Self {
        Self {
            concave_m: CONCAVE_DEPTH_M,
            ..Self::default()
        }
    }
}

/// Groove depth of the concave pads, metres.
pub const CONCAVE_DEPTH_M: f32 = 0.004;

impl Default for GripperConfig {
    fn default() -> Self {
        Self {
            max_half_opening_m: 0.035,
            max_force_n: 10.0,
            finger_half_extents_m: [0.005, 0.011, 0.028],
            tool_length_m: 0.16,
            finger_speed_m_per_s: 0.12,
            concave_m: 0.0,
        }
    }
}

/// Everything that configures a [`World`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WorldConfig {
    /// Physics time step, seconds (the tick is `1 / CONTROL_HZ`).
    pub physics_dt_secs: f32,
    /// Arm and camera placement.
    pub layout: BenchLayout,
    /// Actuation noise and drift.
    pub actuation: ActuationConfig,
    /// Gripper per arm.
    pub gripper: Bimanual<GripperConfig>,
    /// Camera preset.
    pub preset: VisionPreset,
    /// Seed of the actuation noise.
    pub seed: u64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            physics_dt_secs: 0.002,
            layout: BenchLayout::default(),
            actuation: ActuationConfig::default(),
            gripper: Bimanual::new(GripperConfig::default(), GripperConfig::default()),
            preset: VisionPreset::SIM,
            seed: 0,
        }
    }
}

/// A finger's collision shape in the finger body's frame (its centre; the pad's inner face at
/// `x = inward * fx`, the fingertip at `z = +fz`): a cuboid, or with
/// [`GripperConfig::concave_m`] the cuboid plus two lips on the inner face (a compound).
fn pad_shape(cfg: &GripperConfig, inward: f32) -> SharedShape {
    let [fx, fy, fz] = cfg.finger_half_extents_m;
    if cfg.concave_m <= 0.0 {
        return SharedShape::cuboid(fx, fy, fz);
    }
    let d = cfg.concave_m;
    let lip_half_z = 0.002;
    let lip = |from_tip: f32| {
        (
            Pose::from_translation(Vector::new(inward * (fx + 0.5 * d), 0.0, fz - from_tip)),
            SharedShape::cuboid(0.5 * d, fy, lip_half_z),
        )
    };
    SharedShape::compound(vec![
        (Pose::IDENTITY, SharedShape::cuboid(fx, fy, fz)),
        lip(lip_half_z),
        lip(0.026),
    ])
}

/// What one arm is asked to do this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmTarget {
    /// Target tool-centre-point pose in the world.
    pub pose: ArmPose,
    /// Gripper command in `[0, 1]` (0 open, 1 closed).
    pub gripper: f32,
}

impl From<ArmState> for ArmTarget {
    fn from(s: ArmState) -> Self {
        Self {
            pose: s.pose,
            gripper: s.gripper,
        }
    }
}

// Radii differ at every joint so that coincident end caps never z-fight in the renderer.
const LINK_RADII_M: [f32; 6] = [0.055, 0.048, 0.04, 0.036, 0.033, 0.030];
const LINK_RGB: [[u8; 3]; 6] = [
    [60, 90, 150],
    [190, 195, 205],
    [190, 195, 205],
    [60, 90, 150],
    [190, 195, 205],
    [60, 90, 150],
];
const HAND_RGB: [u8; 3] = [55, 55, 62];
const FINGER_RGB: [u8; 3] = [170, 45, 40];
const MOTOR_STIFFNESS: f32 = 2000.0;
const MOTOR_DAMPING: f32 = 50.0;
/// Finger mass, kilograms (a light pad: heavier pads pop thin objects out under rapier).
const FINGER_MASS_KG: f32 = 0.012;
/// Substeps at the end of a tick over which the wrist F/T is averaged.
const FT_WINDOW: usize = 10;

#[derive(Debug, Clone)]
struct ArmRig {
    world_from_base: DMat4,
    joints: Joints,
    links: [RigidBodyHandle; 6],
    hand: RigidBodyHandle,
    hand_collider: ColliderHandle,
    fingers: [RigidBodyHandle; 2],
    finger_colliders: [ColliderHandle; 2],
    finger_joints: [ImpulseJointHandle; 2],
    gripper: f32,
    drift_m: [f32; 3],
    gain: [f32; 3],
    /// Current motor target of the finger pads' half opening, metres (rate-limited follower).
    finger_half_m: f32,
    cfg: GripperConfig,
}

/// Converts between the gcda pose and an `f64` homogeneous matrix.
pub fn pose_to_mat(p: &ArmPose) -> DMat4 {
    let r = p.rotation_matrix();
    let m3 = DMat3::from_cols(
        DVec3::new(r[0][0] as f64, r[1][0] as f64, r[2][0] as f64),
        DVec3::new(r[0][1] as f64, r[1][1] as f64, r[2][1] as f64),
        DVec3::new(r[0][2] as f64, r[1][2] as f64, r[2][2] as f64),
    );
    let mut m = DMat4::from_mat3(m3);
    m.w_axis = DVec3::new(
        p.position_m[0] as f64,
        p.position_m[1] as f64,
        p.position_m[2] as f64,
    )
    .extend(1.0);
    m
}

/// The gcda pose of an `f64` homogeneous matrix.
pub fn mat_to_pose(m: &DMat4) -> ArmPose {
    let r = DMat3::from_mat4(*m);
    let rot = [
        [r.x_axis.x as f32, r.y_axis.x as f32, r.z_axis.x as f32],
        [r.x_axis.y as f32, r.y_axis.y as f32, r.z_axis.y as f32],
        [r.x_axis.z as f32, r.y_axis.z as f32, r.z_axis.z as f32],
    ];
    ArmPose::from_rotation_matrix([m.w_axis.x as f32, m.w_axis.y as f32, m.w_axis.z as f32], &rot)
}

/// A rapier pose of an `f64` homogeneous matrix.
pub fn mat_to_iso(m: &DMat4) -> Pose {
    let r = DMat3::from_mat4(*m).as_mat3();
    let q = Rotation::from_mat3(&r).normalize();
    Pose::from_parts(
        Vector::new(m.w_axis.x as f32, m.w_axis.y as f32, m.w_axis.z as f32),
        q,
    )
}

/// A rapier pose of a gcda pose.
pub fn pose_to_iso(p: &ArmPose) -> Pose {
    mat_to_iso(&pose_to_mat(p))
}

fn tz(len: f64) -> DMat4 {
    DMat4::from_translation(DVec3::new(0.0, 0.0, len))
}

/// An empty physics world with the bench's gravity, time step and solver tolerances.
fn bench_physics(dt_secs: f32) -> PhysicsWorld {
    let mut physics = PhysicsWorld::new();
    physics.gravity = Vector::new(0.0, 0.0, -9.81);
    physics.integration_parameters.dt = dt_secs;
    // Objects are centimetre-sized and the coin is 2 mm thick: rapier's defaults (length unit
    // 1 m, 5 mm allowed penetration) would let a coin sink half-way into the table.
    physics.integration_parameters.length_unit = 0.1;
    physics.integration_parameters.normalized_allowed_linear_error = 0.002;
    physics
}

/// Adds the fixed ground body with the table (its top at `z = 0`, covered by the cloth `table`)
/// and the grey checkered floor below it; returns the table's collider.
fn add_table_and_floor(physics: &mut PhysicsWorld, table: Material) -> ColliderHandle {
    let ground = physics.insert_body(RigidBodyBuilder::fixed());
    let table_groups = InteractionGroups::new(
        groups::TABLE,
        groups::OBJECT | groups::FINGERS_LEFT | groups::FINGERS_RIGHT | groups::HELD_LEFT,
        InteractionTestMode::And,
    );
    let table_collider = physics.insert_collider(
        ColliderBuilder::cuboid(0.9, 0.65, 0.02)
            .translation(Vector::new(0.0, 0.15, -0.02))
            .friction(0.4)
            .collision_groups(table_groups)
            .user_data(table.to_user_data()),
        Some(ground),
    );
    physics.insert_collider(
        ColliderBuilder::cuboid(3.0, 3.0, 0.01)
            .translation(Vector::new(0.0, 0.0, -0.76))
            .collision_groups(table_groups)
            .user_data(
                Material {
                    rgb: [95, 95, 100],
                    pattern: Pattern::Checker { cell_mm: 200 },
                }
                .to_user_data(),
            ),
        Some(ground),
    );
    table_collider
}

impl ArmRig {
    /// Adds arm `side` to `physics` (links, hand, fingers, in that order) and returns its rig,
    /// not yet placed (joints zero, gripper open).
    fn build(physics: &mut PhysicsWorld, config: &WorldConfig, side: ArmSide) -> ArmRig {
        let b = config.layout.base_m.get(side);
        let world_from_base = DMat4::from_translation(DVec3::new(b[0] as f64, b[1] as f64, b[2] as f64));
        let cfg = *config.gripper.get(side);
        let (links_g, fingers_g, extra) = match side {
            ArmSide::Left => (groups::LINKS_LEFT, groups::FINGERS_LEFT, Group::NONE),
            ArmSide::Right => (groups::LINKS_RIGHT, groups::FINGERS_RIGHT, groups::HELD_LEFT),
        };
        let link_groups = InteractionGroups::new(links_g, groups::OBJECT | extra, InteractionTestMode::And);
        let finger_groups = InteractionGroups::new(
            fingers_g,
            groups::TABLE | groups::OBJECT | extra,
            InteractionTestMode::And,
        );
        let links = add_links(physics, link_groups);
        let (hand, hand_collider) = add_hand(physics, &cfg, link_groups);
        let mut fingers = [RigidBodyHandle::invalid(); 2];
        let mut finger_colliders = [ColliderHandle::invalid(); 2];
        let mut finger_joints = [ImpulseJointHandle::invalid(); 2];
        for (k, s) in [(0usize, -1.0f32), (1, 1.0)] {
            (fingers[k], finger_colliders[k], finger_joints[k]) =
                add_finger(physics, &cfg, hand, finger_groups, s);
        }
        ArmRig {
            world_from_base,
            joints: [0.0; 6],
            links,
            hand,
            hand_collider,
            fingers,
            finger_colliders,
            finger_joints,
            gripper: 0.0,
            drift_m: [0.0; 3],
            gain: [0.0; 3],
            finger_half_m: cfg.max_half_opening_m,
            cfg,
        }
    }
}

/// Adds an arm's six kinematic links, each a capsule along its DH segment.
fn add_links(physics: &mut PhysicsWorld, link_groups: InteractionGroups) -> [RigidBodyHandle; 6] {
    let mut links = [RigidBodyHandle::invalid(); 6];
    for (i, link) in links.iter_mut().enumerate() {
        let h = physics.insert_body(RigidBodyBuilder::kinematic_position_based());
        // Capsule along local y, resized at every pose update is not possible: use the
        // DH segment length, which is fixed.
        let len = segment_length_m(i);
        physics.insert_collider(
            ColliderBuilder::capsule_y(0.5 * len, LINK_RADII_M[i])
                .collision_groups(link_groups)
                .user_data(Material::plain(LINK_RGB[i]).to_user_data()),
            Some(h),
        );
        *link = h;
    }
    links
}

/// Adds an arm's hand: a kinematic body at the tool-centre point carrying the palm (returned with
/// the body) and the coupler up to the flange.
fn add_hand(
    physics: &mut PhysicsWorld,
    cfg: &GripperConfig,
    link_groups: InteractionGroups,
) -> (RigidBodyHandle, ColliderHandle) {
    let hand = physics.insert_body(RigidBodyBuilder::kinematic_position_based());
    let [fx, fy, fz] = cfg.finger_half_extents_m;
    let palm_half_z = 0.012;
    let palm_z = -2.0 * fz - palm_half_z;
    let hand_collider = physics.insert_collider(
        ColliderBuilder::cuboid(cfg.max_half_opening_m + 2.0 * fx + 0.004, fy + 0.008, palm_half_z)
            .translation(Vector::new(0.0, 0.0, palm_z))
            .collision_groups(link_groups)
            .user_data(Material::plain(HAND_RGB).to_user_data()),
        Some(hand),
    );
    let coupler_len = cfg.tool_length_m - 2.0 * fz - 2.0 * palm_half_z;
    physics.insert_collider(
        ColliderBuilder::cylinder(0.5 * coupler_len, 0.033)
            .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
            .translation(Vector::new(0.0, 0.0, palm_z - palm_half_z - 0.5 * coupler_len))
            .collision_groups(link_groups)
            .user_data(Material::plain(HAND_RGB).to_user_data()),
        Some(hand),
    );
    (hand, hand_collider)
}

/// Adds one finger on side `s` of the hand (-1: finger 0 on tool `-x`, +1: finger 1): a dynamic
/// pad on a prismatic joint to the hand with a force-capped position motor, open. Returns the
/// finger's body, collider and joint.
fn add_finger(
    physics: &mut PhysicsWorld,
    cfg: &GripperConfig,
    hand: RigidBodyHandle,
    finger_groups: InteractionGroups,
    s: f32,
) -> (RigidBodyHandle, ColliderHandle, ImpulseJointHandle) {
    let [fx, _, fz] = cfg.finger_half_extents_m;
    let fb = physics.insert_body(
        RigidBodyBuilder::dynamic()
            .gravity_scale(0.0)
            .ccd_enabled(false)
            .angular_damping(5.0),
    );
    let collider = physics.insert_collider(
        ColliderBuilder::new(pad_shape(cfg, -s))
            .mass(FINGER_MASS_KG)
            .friction(1.5)
            // Min: the pads grip objects (>= 1.0) but slide on the table (0.4).
            .friction_combine_rule(CoefficientCombineRule::Min)
            .collision_groups(finger_groups)
            .user_data(Material::plain(FINGER_RGB).to_user_data()),
        Some(fb),
    );
    let open = s * (cfg.max_half_opening_m + fx);
    let j = PrismaticJointBuilder::new(Vector::X)
        .local_anchor1(Vector::new(0.0, 0.0, -fz))
        .local_anchor2(Vector::ZERO)
        .limits([-(cfg.max_half_opening_m + fx), cfg.max_half_opening_m + fx])
        .motor_position(open, MOTOR_STIFFNESS, MOTOR_DAMPING)
        .motor_max_force(cfg.max_force_n * 1.5 + 1.0);
    let joint = physics.insert_impulse_joint(hand, fb, j);
    (fb, collider, joint)
}

/// The simulated bench.
pub struct World {
    /// The rapier world (bodies, colliders, joints). Read it freely; mutate only through tasks.
    pub physics: PhysicsWorld,
    /// The configuration it was built with.
    pub config: WorldConfig,
    /// The task objects.
    pub scene: Scene,
    /// The stereo rig at the configured preset.
    pub rig: StereoRig,
    ur5: Ur5,
    arms: Bimanual<ArmRig>,
    rng: ChaCha8Rng,
    tick: u64,
    force_torque: ForceTorque,
}

impl World {
    /// Builds the bench with both arms at the given tool poses and grippers. The initial joints are
    /// the elbow-up IK solution.
    pub fn new(config: WorldConfig, initial: &BimanualState, table: Material) -> Result<World, SimError> {
        if !(1e-4..=0.02).contains(&config.physics_dt_secs) {
            return Err(SimError::InvalidConfig {
                field: "physics_dt_secs",
                value: config.physics_dt_secs.to_string(),
                expected: "in [1e-4, 0.02] s",
            });
        }
        let mut physics = bench_physics(config.physics_dt_secs);
        let table_collider = add_table_and_floor(&mut physics, table);
        let left = ArmRig::build(&mut physics, &config, ArmSide::Left);
        let right = ArmRig::build(&mut physics, &config, ArmSide::Right);
        let rig = StereoRig::new(&config.layout.camera, &config.preset);
        let mut world = World {
            physics,
            config,
            scene: Scene {
                table: Some(table_collider),
                ..Scene::default()
            },
            rig,
            ur5: Ur5::default(),
            arms: Bimanual::new(left, right),
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            tick: 0,
            force_torque: ForceTorque::default(),
        };
        world.draw_gain_errors();
        world.place_initial(initial)?;
        Ok(world)
    }

    /// Draws each arm's per-episode gain errors from the actuation stream and zeroes its creep.
    fn draw_gain_errors(&mut self) {
        for side in ArmSide::BOTH {
            let g: [f32; 3] = std::array::from_fn(|_| gauss(&mut self.rng, self.config.actuation.gain_error));
            let arm = self.arms.get_mut(side);
            arm.gain = g;
            arm.drift_m = [0.0; 3];
        }
    }

    /// Puts both arms at their initial tool poses (elbow-up IK) and grippers, teleported.
    fn place_initial(&mut self, initial: &BimanualState) -> Result<(), SimError> {
        for side in ArmSide::BOTH {
            let st = initial.get(side);
            let q = self.elbow_up_ik(side, &st.pose)?;
            let arm = self.arms.get_mut(side);
            arm.joints = q;
            arm.gripper = st.gripper.clamp(0.0, 1.0);
            self.place_arm(side, &q, true);
            self.set_finger_targets(side, st.gripper, true);
        }
        Ok(())
    }

    /// The elbow-up IK solution of a world tool pose (used for the initial configuration).
    fn elbow_up_ik(&self, side: ArmSide, pose: &ArmPose) -> Result<Joints, SimError> {
        let arm = self.arms.get(side);
        let target = self.flange_target(arm, pose);
        let sols = self
            .ur5
            .inverse_all(&target, 0.0)
            .map_err(|reason| SimError::Unreachable { arm: side, reason })?;
        let mut best: Option<(f64, Joints)> = None;
        for q in sols {
            if self.ur5.limits.check(&q).is_err() {
                continue;
            }
            let f = self.ur5.frames(&q);
            // Elbow high, wrist 1 above wrist 2 (the natural "hand down" posture).
            let score = f[3].w_axis.z + 0.5 * (f[4].w_axis.z - f[5].w_axis.z);
            if best.as_ref().is_none_or(|(s, _)| score > *s) {
                best = Some((score, q));
            }
        }
        best.map(|(_, q)| q).ok_or_else(|| SimError::Unreachable {
            arm: side,
            reason: "no solution inside the joint limits".into(),
        })
    }

    /// Re-places arm `side`, before the first tick, at the inverse-kinematics branch of its
    /// current tool pose with the elbow highest: the upper arm raised towards the target and
    /// the forearm reaching down to the wrist (the base joint's branch is kept; among those the
    /// wrist is chosen as in [`World::new`]). Draws nothing from the noise
    /// stream, so the rest of the episode stays reproducible.
    ///
    /// [`World::new`] keeps the branch with wrist 1 highest, which for a tool pointing down
    /// raises the forearm and hangs the wrist links below the flange; for targets far across
    /// the table (ReachLeft's left flap) those links sweep through the work and the nearest-
    /// branch path can cross a wrist singularity. Errors after the first tick.
    pub fn start_elbow_high(&mut self, side: ArmSide) -> Result<(), SimError> {
        if self.tick != 0 {
            return Err(SimError::InvalidConfig {
                field: "start_elbow_high",
                value: format!("tick {}", self.tick),
                expected: "before the first tick",
            });
        }
        let pose = self.tool_pose(side);
        let arm = self.arms.get(side);
        let target = self.flange_target(arm, &pose);
        let current = arm.joints;
        let sols = self
            .ur5
            .inverse_all(&target, current[5])
            .map_err(|reason| SimError::Unreachable { arm: side, reason })?;
        let mut best: Option<(f64, Joints)> = None;
        for q in sols {
            if self.ur5.limits.check(&q).is_err() {
                continue;
            }
            // The same shoulder branch (base joint) as now.
            let dq1 = (q[0] - current[0]).rem_euclid(std::f64::consts::TAU);
            if dq1.min(std::f64::consts::TAU - dq1) > 0.5 {
                continue;
            }
            let f = self.ur5.frames(&q);
            let score = f[2].w_axis.z + 0.5 * (f[4].w_axis.z - f[5].w_axis.z);
            if best.as_ref().is_none_or(|(s, _)| score > *s) {
                best = Some((score, q));
            }
        }
        let (_, q) = best.ok_or_else(|| SimError::Unreachable {
            arm: side,
            reason: "no solution inside the joint limits".into(),
        })?;
        self.arms.get_mut(side).joints = q;
        let gripper = self.arms.get(side).gripper;
        self.place_arm(side, &q, true);
        self.set_finger_targets(side, gripper, true);
        Ok(())
    }

    fn flange_target(&self, arm: &ArmRig, tool: &ArmPose) -> DMat4 {
        arm.world_from_base.inverse() * pose_to_mat(tool) * tz(-(arm.cfg.tool_length_m as f64))
    }

    /// World tool pose of joints `q`.
    fn tool_of(&self, arm: &ArmRig, q: &Joints) -> DMat4 {
        arm.world_from_base * self.ur5.forward(q) * tz(arm.cfg.tool_length_m as f64)
    }

    fn place_arm(&mut self, side: ArmSide, q: &Joints, teleport: bool) {
        let arm = self.arms.get(side).clone();
        let frames = self.ur5.frames(q);
        for i in 0..6 {
            let a = (arm.world_from_base * frames[i]).w_axis.truncate();
            let b = (arm.world_from_base * frames[i + 1]).w_axis.truncate();
            let mid = 0.5 * (a + b);
            let dir = (b - a).normalize_or(DVec3::Z).as_vec3();
            let rot = Rotation::from_rotation_arc(Vector::Y, dir);
            let pose = Pose::from_parts(mid.as_vec3(), rot);
            set_kinematic(&mut self.physics, arm.links[i], pose, teleport);
        }
        let tool = mat_to_iso(&self.tool_of(&arm, q));
        set_kinematic(&mut self.physics, arm.hand, tool, teleport);
        if teleport {
            // Fingers follow their joint; teleport them too so the joint starts satisfied.
            for (k, s) in [(0usize, -1.0f32), (1, 1.0)] {
                let open =
                    s * (arm.cfg.max_half_opening_m * (1.0 - arm.gripper) + arm.cfg.finger_half_extents_m[0]);
                let local = Vector::new(open, 0.0, -arm.cfg.finger_half_extents_m[2]);
                if let Some(b) = self.physics.bodies.get_mut(arm.fingers[k]) {
                    b.set_position(Pose::from_parts(tool.transform_point(local), tool.rotation), true);
                }
            }
        }
    }

    /// Drives the finger motors towards the opening of gripper command `gripper`.
    ///
    /// The motor is rapier's acceleration-based position motor on fingers of [`FINGER_MASS_KG`],
    /// with a stiffness chosen from the force cap (see [`motor_gains`]). Up to `gripper = 0.9`
    /// the command is a pad opening; from there to closed the target moves past the centre line
    /// by up to [`SQUEEZE_TRAVEL_M`], so a finger stopped by an object presses with about
    /// `max_force` (plus the spring term of the object's half-width). The target moves at most
    /// at the finger speed.
    fn set_finger_targets(&mut self, side: ArmSide, gripper: f32, teleport: bool) {
        let dt = self.config.physics_dt_secs;
        let arm = self.arms.get_mut(side);
        let cfg = arm.cfg;
        let g = gripper.clamp(0.0, 1.0);
        let (stiffness, damping) = motor_gains(cfg.max_force_n);
        let overshoot = cfg.max_force_n / (FINGER_MASS_KG * stiffness);
        let want = cfg.max_half_opening_m * (1.0 - g) - overshoot * ((g - 0.9) / 0.1).max(0.0);
        let max_step = cfg.finger_speed_m_per_s * dt;
        arm.finger_half_m = if teleport {
            want
        } else {
            arm.finger_half_m + (want - arm.finger_half_m).clamp(-max_step, max_step)
        };
        let (joints, half) = (arm.finger_joints, arm.finger_half_m);
        for (k, s) in [(0usize, -1.0f32), (1, 1.0)] {
            if let Some(j) = self.physics.impulse_joints.get_mut(joints[k], true) {
                j.data.set_motor_position(
                    JointAxis::LinX,
                    s * (half + cfg.finger_half_extents_m[0]),
                    stiffness,
                    damping,
                );
            }
        }
    }

    /// Restarts the actuation noise from `seed` (a new execution of the same start state: new
    /// gain errors, creep and noise).
    pub fn reseed_actuation(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.draw_gain_errors();
    }

    /// Changes the squeezing force of an arm's gripper (newtons).
    pub fn set_gripper_max_force(&mut self, side: ArmSide, max_force_n: f32) {
        let arm = self.arms.get_mut(side);
        arm.cfg.max_force_n = max_force_n;
        let joints = arm.finger_joints;
        for jh in joints {
            if let Some(j) = self.physics.impulse_joints.get_mut(jh, true) {
                j.data
                    .set_motor_max_force(JointAxis::LinX, max_force_n * 1.5 + 1.0);
            }
        }
    }

    /// Current joints of an arm.
    pub fn joints(&self, side: ArmSide) -> Joints {
        self.arms.get(side).joints
    }

    /// The executed (measured) tool-centre-point pose of an arm.
    pub fn tool_pose(&self, side: ArmSide) -> ArmPose {
        let arm = self.arms.get(side);
        mat_to_pose(&self.tool_of(arm, &arm.joints))
    }

    /// The tool pose as a rapier pose.
    pub fn tool_iso(&self, side: ArmSide) -> Pose {
        let arm = self.arms.get(side);
        mat_to_iso(&self.tool_of(arm, &arm.joints))
    }

    /// The robot state `s_t`: executed poses and gripper commands.
    pub fn state(&self) -> BimanualState {
        Bimanual::from_fn(|side| ArmState {
            pose: self.tool_pose(side),
            gripper: self.arms.get(side).gripper,
        })
    }

    /// Right-wrist force/torque at the end of the last tick (sensor = tool frame).
    pub fn force_torque(&self) -> ForceTorque {
        self.force_torque
    }

    /// The two finger colliders of an arm.
    pub fn finger_colliders(&self, side: ArmSide) -> [ColliderHandle; 2] {
        self.arms.get(side).finger_colliders
    }

    /// The stereo gaze that fixates `point_m` (world frame, metres): its projection into both
    /// eyes' raw images; `None` when it is behind the camera.
    pub fn gaze_at(&self, point_m: [f32; 3]) -> Option<gcda_types::Gaze> {
        self.rig.project_gaze(Vector::from_array(point_m))
    }

    /// The centre of finger `k`'s pad face at its tip (the point of the finger that touches:
    /// ReachRight/ReachLeft's effective end-effector), world frame. Finger 0 sits on the tool's
    /// `-x` side, finger 1 on `+x`.
    pub fn fingertip_m(&self, side: ArmSide, k: usize) -> Vector {
        let arm = self.arms.get(side);
        let [fx, _, fz] = arm.cfg.finger_half_extents_m;
        let k = k.min(1);
        let sign = if k == 0 { 1.0 } else { -1.0 };
        self.physics
            .bodies
            .get(arm.fingers[k])
            .map(|b| b.position().transform_point(Vector::new(sign * fx, 0.0, fz)))
            .unwrap_or(Vector::ZERO)
    }

    /// The half opening between the pads that gripper command `gripper` drives free fingers to,
    /// metres (commands above 0.9 squeeze past contact; they report the opening at 0.9).
    pub fn half_opening_m(&self, side: ArmSide, gripper: f32) -> f32 {
        self.arms.get(side).cfg.max_half_opening_m * (1.0 - gripper.clamp(0.0, 0.9))
    }

    /// The hand (palm) body of an arm.
    pub fn hand_body(&self, side: ArmSide) -> RigidBodyHandle {
        self.arms.get(side).hand
    }

    /// The current distance between the finger pads of an arm, metres.
    pub fn finger_gap_m(&self, side: ArmSide) -> f32 {
        let arm = self.arms.get(side);
        let tool = self.tool_iso(side);
        let x = |h: RigidBodyHandle| {
            self.physics
                .bodies
                .get(h)
                .map(|b| tool.inverse_transform_point(b.translation()).x)
                .unwrap_or(0.0)
        };
        (x(arm.fingers[1]) - x(arm.fingers[0])) - 2.0 * arm.cfg.finger_half_extents_m[0]
    }

    /// Ticks stepped so far.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Seconds simulated so far.
    pub fn time_secs(&self) -> f64 {
        self.tick as f64 / CONTROL_HZ as f64
    }

    /// Physics substeps per control tick.
    pub fn substeps_per_tick(&self) -> usize {
        ((1.0 / CONTROL_HZ) / self.config.physics_dt_secs)
            .round()
            .max(1.0) as usize
    }

    /// Solves the IK of both targets as they will be executed (with the actuation error), without
    /// moving anything. Used by [`World::step_tick`] and to check reachability.
    pub fn solve(&self, side: ArmSide, pose: &ArmPose) -> Result<Joints, SimError> {
        let arm = self.arms.get(side);
        self.ur5
            .inverse(side, &self.flange_target(arm, pose), &arm.joints)
    }

    /// Executes one control tick: both arms move to their targets (perturbed by the actuation
    /// model) along their IK joint paths while the physics runs to the next 5 Hz tick. An
    /// unreachable target, or one whose joint path turns a joint faster than the UR5's 180 deg/s
    /// ([`SimError::TooFast`]), is an error and nothing moves.
    pub fn step_tick(&mut self, targets: &Bimanual<ArmTarget>) -> Result<(), SimError> {
        let act = self.config.actuation;
        let mut goals = Bimanual::new([0.0; 6], [0.0; 6]);
        let mut drifts = Bimanual::new([0.0f32; 3], [0.0f32; 3]);
        for side in ArmSide::BOTH {
            let t = targets.get(side);
            let arm = self.arms.get(side);
            let (drift, gain) = (arm.drift_m, arm.gain);
            let now = self.tool_pose(side).position_m;
            let mut nd = drift;
            let mut pose = t.pose;
            for k in 0..3 {
                nd[k] = (drift[k] + gauss(&mut self.rng, act.creep_step_m))
                    .clamp(-act.creep_max_m, act.creep_max_m);
                let cmd = t.pose.position_m[k];
                pose.position_m[k] =
                    now[k] + (1.0 + gain[k]) * (cmd - now[k]) + nd[k] + gauss(&mut self.rng, act.noise_m);
                pose.euler_rad[k] += gauss(&mut self.rng, act.noise_rad);
            }
            if !pose
                .position_m
                .iter()
                .chain(pose.euler_rad.iter())
                .all(|v| v.is_finite())
            {
                return Err(SimError::NonFinite { what: "arm target" });
            }
            let goal = self
                .solve(side, &pose)
                .and_then(|q| self.check_joint_speed(side, &q).map(|()| q));
            *goals.get_mut(side) = match goal {
                Ok(q) => q,
                // Holding still (the target is where the arm is) is always possible: when only the
                // actuation error pushed a held pose out of reach, or across the elbow's branch
                // (an arm stretched to the edge of its workspace), the arm keeps its joints
                // instead of faulting.
                Err(SimError::Unreachable { .. } | SimError::TooFast { .. })
                    if is_hold(&t.pose, &self.tool_pose(side)) =>
                {
                    nd = drift;
                    self.arms.get(side).joints
                }
                Err(e) => return Err(e),
            };
            *drifts.get_mut(side) = nd;
        }
        let n = self.substeps_per_tick();
        let dt = self.config.physics_dt_secs;
        let starts = Bimanual::from_fn(|s| (self.arms.get(s).joints, self.arms.get(s).gripper));
        let mut ft_acc = [0.0f32; 6];
        for k in 1..=n {
            let a = k as f64 / n as f64;
            for side in ArmSide::BOTH {
                let (q0, g0) = *starts.get(side);
                let q1 = goals.get(side);
                let q: Joints = std::array::from_fn(|i| q0[i] + (q1[i] - q0[i]) * a);
                self.place_arm(side, &q, false);
                let g = g0 + (targets.get(side).gripper.clamp(0.0, 1.0) - g0) * a as f32;
                self.set_finger_targets(side, g, false);
            }
            self.physics.step();
            let fingers = Bimanual::from_fn(|s| self.arms.get(s).finger_colliders);
            self.scene.after_substep(&mut self.physics, &fingers, dt);
            if k + FT_WINDOW > n {
                let w = self.measure_wrist(dt);
                for i in 0..6 {
                    ft_acc[i] += w[i] / FT_WINDOW.min(n) as f32;
                }
            }
        }
        for side in ArmSide::BOTH {
            let arm = self.arms.get_mut(side);
            arm.joints = *goals.get(side);
            arm.gripper = targets.get(side).gripper.clamp(0.0, 1.0);
            arm.drift_m = *drifts.get(side);
        }
        let noise = 0.05;
        let mut f = [0.0f32; 6];
        for (i, v) in f.iter_mut().enumerate() {
            *v = ft_acc[i] + gauss(&mut self.rng, if i < 3 { noise } else { noise * 0.05 });
        }
        if !f.iter().all(|v| v.is_finite()) {
            return Err(SimError::NonFinite {
                what: "wrist force/torque",
            });
        }
        self.force_torque = ForceTorque {
            force_n: [f[0], f[1], f[2]],
            torque_nm: [f[3], f[4], f[5]],
        };
        self.tick += 1;
        Ok(())
    }

    /// Refuses a joint step faster than the UR5 turns in one tick: an inverse-kinematics branch
    /// flip (a wrist or shoulder swinging by ~pi between two ticks) is not a motion the robot can
    /// make, and a real controller rejects it too.
    fn check_joint_speed(&self, side: ArmSide, goal: &Joints) -> Result<(), SimError> {
        let now = self.arms.get(side).joints;
        let limits = &self.ur5.limits;
        for joint in 0..goal.len() {
            let step_rad = (goal[joint] - now[joint]).abs();
            let limit_rad = limits.max_speed_rad_s[joint] / CONTROL_HZ as f64;
            if step_rad > limit_rad {
                return Err(SimError::TooFast {
                    arm: side,
                    joint,
                    step_rad,
                    limit_rad,
                });
            }
        }
        Ok(())
    }

    /// Force and torque on the right hand in the tool frame: the finger joints' reactions plus
    /// the palm's contacts.
    fn measure_wrist(&self, dt: f32) -> [f32; 6] {
        let arm = self.arms.get(ArmSide::Right);
        let tool = self.tool_iso(ArmSide::Right);
        let mut force = Vector::ZERO;
        let mut torque = Vector::ZERO;
        let fz = arm.cfg.finger_half_extents_m[2];
        for jh in arm.finger_joints {
            if let Some(j) = self.physics.impulse_joints.get(jh) {
                let imp = j.impulses;
                let f_local = Vector::new(imp[0], imp[1], imp[2]) / dt;
                let t_local = Vector::new(imp[3], imp[4], imp[5]) / dt;
                let anchor = Vector::new(0.0, 0.0, -fz);
                force += f_local;
                torque += t_local + anchor.cross(f_local);
            }
        }
        for pair in self.physics.contact_pairs_with(arm.hand_collider) {
            let sign = if pair.collider1 == arm.hand_collider {
                -1.0
            } else {
                1.0
            };
            let f_world = pair.total_impulse() * (sign / dt);
            let f_local = tool.rotation.inverse() * f_world;
            force += f_local;
        }
        [force.x, force.y, force.z, torque.x, torque.y, torque.z]
    }

    /// Draws a standard normal sample scaled by `sigma` from the world's noise stream (tasks use
    /// their own streams; this one is for the eye tracker and sensors of the robot interface).
    pub fn noise(&mut self, sigma: f32) -> f32 {
        gauss(&mut self.rng, sigma)
    }

    /// A uniform sample in `[0, 1)` from the world's noise stream.
    pub fn uniform(&mut self) -> f32 {
        self.rng.random::<f32>()
    }
}

/// Finger travel past contact at which the motor reaches its force cap, metres.
pub const SQUEEZE_TRAVEL_M: f32 = 0.01;

/// Whether `target` is the arm's current pose (a hold: `Command::Hold`, or a zero delta).
fn is_hold(target: &ArmPose, now: &ArmPose) -> bool {
    target
        .position_m
        .iter()
        .zip(&now.position_m)
        .chain(target.euler_rad.iter().zip(&now.euler_rad))
        .all(|(a, b)| (a - b).abs() < 1e-6)
}

/// Acceleration-based motor stiffness (1/s^2) and damping (1/s) for a squeeze of
/// `max_force_n`: the spring reaches the cap [`SQUEEZE_TRAVEL_M`] past contact, never softer than
/// the base stiffness; damping is 0.7 of critical.
pub fn motor_gains(max_force_n: f32) -> (f32, f32) {
    let k = (max_force_n / (FINGER_MASS_KG * SQUEEZE_TRAVEL_M)).max(MOTOR_STIFFNESS);
    (k, (1.4 * k.sqrt()).max(MOTOR_DAMPING))
}

fn gauss(rng: &mut ChaCha8Rng, sigma: f32) -> f32 {
    if sigma <= 0.0 {
        return 0.0;
    }
    match Normal::new(0.0f32, sigma) {
        Ok(n) => n.sample(rng),
        Err(_) => 0.0,
    }
}

fn set_kinematic(physics: &mut PhysicsWorld, h: RigidBodyHandle, pose: Pose, teleport: bool) {
    if let Some(b) = physics.bodies.get_mut(h) {
        if teleport {
            b.set_position(pose, true);
        }
        b.set_next_kinematic_position(pose);
    }
}

fn segment_length_m(i: usize) -> f32 {
    use crate::ur5::{UR5_A_M, UR5_D_M};
    (UR5_A_M[i].abs() + UR5_D_M[i].abs()) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn down(x: f32, y: f32, z: f32) -> ArmState {
        ArmState {
            pose: ArmPose {
                position_m: [x, y, z],
                euler_rad: [std::f32::consts::PI, 0.0, 0.0],
            },
            gripper: 0.0,
        }
    }

    fn world(act: ActuationConfig) -> World {
        let cfg = WorldConfig {
            actuation: act,
            ..WorldConfig::default()
        };
        let init = Bimanual::new(down(-0.25, 0.0, 0.25), down(0.2, 0.05, 0.2));
        World::new(cfg, &init, Material::plain([150, 120, 90])).unwrap()
    }

    #[test]
    fn arm_reaches_a_target_exactly_without_noise() {
        let mut w = world(ActuationConfig::NONE);
        let s0 = w.state();
        assert!(
            (s0.right.pose.position_m[0] - 0.2).abs() < 1e-4,
            "{:?}",
            s0.right.pose
        );
        let mut t = Bimanual::new(ArmTarget::from(s0.left), ArmTarget::from(s0.right));
        t.right.pose.position_m = [0.1, 0.1, 0.1];
        w.step_tick(&t).unwrap();
        let p = w.tool_pose(ArmSide::Right).position_m;
        for k in 0..3 {
            assert!((p[k] - t.right.pose.position_m[k]).abs() < 1e-4, "{p:?}");
        }
        // The hand body followed the arm.
        let hand = w.physics.bodies[w.hand_body(ArmSide::Right)].translation();
        assert!((hand - Vector::from(p)).length() < 1e-3, "{hand:?} vs {p:?}");
    }

    #[test]
    fn unreachable_target_is_reported_and_nothing_moves() {
        let mut w = world(ActuationConfig::NONE);
        let s0 = w.state();
        let mut t = Bimanual::new(ArmTarget::from(s0.left), ArmTarget::from(s0.right));
        t.right.pose.position_m = [1.4, 0.6, 0.1];
        let err = w.step_tick(&t).unwrap_err();
        assert!(
            matches!(
                err,
                SimError::Unreachable {
                    arm: ArmSide::Right,
                    ..
                }
            ),
            "{err}"
        );
        assert_eq!(w.state(), s0);
    }

    #[test]
    fn drift_makes_execution_differ_from_command() {
        let mut w = world(ActuationConfig {
            creep_step_m: 0.001,
            creep_max_m: 0.003,
            ..ActuationConfig::default()
        });
        let s0 = w.state();
        let t = Bimanual::new(ArmTarget::from(s0.left), ArmTarget::from(s0.right));
        for _ in 0..10 {
            w.step_tick(&t).unwrap();
        }
        let p = w.tool_pose(ArmSide::Right).position_m;
        let d: f32 = (0..3)
            .map(|k| (p[k] - s0.right.pose.position_m[k]).powi(2))
            .sum::<f32>()
            .sqrt();
        assert!(d > 1e-3, "holding still should drift, moved {d}");
        assert!(d < 0.05, "drift is bounded, moved {d}");
    }

    #[test]
    fn an_arm_at_the_edge_of_its_reach_can_always_hold() {
        let mut w = world(ActuationConfig::default());
        // Stretch the right arm away from its base, in ever finer steps, until it is within a
        // fraction of a millimetre of the edge of its reach (where the actuation noise of a hold
        // can push the pose out).
        let mut stretched = false;
        for step in [0.01, 0.002, 0.0005, 0.0001] {
            for _ in 0..200 {
                let now = w.state();
                let mut t = Bimanual::new(ArmTarget::from(now.left), ArmTarget::from(now.right));
                t.right.pose.position_m[0] -= step;
                if w.step_tick(&t).is_err() {
                    stretched = true;
                    break;
                }
            }
        }
        assert!(stretched, "the arm never reached the edge of its workspace");
        for k in 0..30 {
            let now = w.state();
            let hold = Bimanual::new(ArmTarget::from(now.left), ArmTarget::from(now.right));
            w.step_tick(&hold)
                .unwrap_or_else(|e| panic!("hold {k} at the edge of reach: {e}"));
        }
    }

    #[test]
    fn fingers_close_to_the_commanded_gap() {
        let mut w = world(ActuationConfig::NONE);
        let s0 = w.state();
        let gap0 = w.finger_gap_m(ArmSide::Right);
        assert!((gap0 - 0.07).abs() < 2e-3, "open gap {gap0}");
        let mut t = Bimanual::new(ArmTarget::from(s0.left), ArmTarget::from(s0.right));
        t.right.gripper = 0.5;
        w.step_tick(&t).unwrap();
        w.step_tick(&t).unwrap();
        let gap = w.finger_gap_m(ArmSide::Right);
        assert!((gap - 0.035).abs() < 2e-3, "half-closed gap {gap}");
    }
}
