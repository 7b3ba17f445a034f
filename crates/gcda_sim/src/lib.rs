//! Simulated dual-UR5 bench: rapier3d world, stereo ray-cast camera, coin/banana/bowl tasks,
//! experts, scoring and episode collection.
//!
//! The simulator stands in for the paper's real robot (two UR5 arms, a ZED-mini stereo camera on
//! a pan-tilt mount at pan 0 / tilt -0.9 rad, an eye-tracked operator):
//!
//! - [`ur5`]: DH forward kinematics and the closed-form inverse, joint limits, `Unreachable`.
//! - [`world`]: the bench (table, arms driven along IK joint paths, force-capped grippers,
//!   actuation noise and drift, right-wrist F/T) stepped one 5 Hz tick at a time; [`groups`]:
//!   the collision groups of the bench, set by the world, the objects and the tasks.
//! - [`camera`], [`render`]: the stereo pinhole rig and the ray-cast Lambert renderer (global
//!   image, foveated window, pictures with gaze boxes); [`picture`]: drawing on finished
//!   images (eyes side by side, tiling, PNG export).
//! - [`objects`]: coin / memory card, banana with a breakable neck, bowl, distractors, table cloths.
//! - [`peel`]: the banana's peel strips (chains of segments on breakable joints) and tearing;
//!   [`peel_state`]: the strips' and PeelNeck's neck state and tear checks the objects hold.
//! - [`gaze`]: the synthetic eye tracker.
//! - [`tasks`]: per-subtask start states, scripted experts, geometric global/local labels and
//!   the appendix scoring.
//! - [`collect`]: episodes as [`gcda_data::Episode`] handed to a caller's sink.
//! - [`robot`]: [`robot::SimRobot`], the simulator behind the [`gcda_types::Robot`] trait.
//!
//! The salts that turn an episode's seed into its separate random streams are named in one
//! crate-internal table (`seeds::Salt`).

pub mod camera;
pub mod collect;
pub mod error;
pub mod gaze;
pub mod groups;
pub mod objects;
pub mod peel;
pub mod peel_state;
pub mod picture;
pub mod render;
pub mod robot;
mod seeds;
pub mod tasks;
pub mod ur5;
pub mod world;

pub use collect::{
    CollectConfig, CollectReport, EpisodeOutcome, SceneViews, collect_episodes, collect_episodes_range,
    collect_episodes_with, run_episode, scene_views, start_world, world_after_expert_global,
};
pub use error::SimError;
pub use robot::{SharedSim, SimRobot};
pub use tasks::{look_point, score, subtask_succeeded};
pub use world::{ArmTarget, World, WorldConfig};
