//! PeelRight and PeelLeft: the right hand pinches the flap of the right (left) strip it reached and
//! pulls the strip off the banana (start state: [`super::peeling`]).
//!
//! # Start state
//! The end state of the ReachRight (ReachLeft) expert on the same seed, run unrecorded through the
//! teleoperation interface ([`super::reach`]).
//!
//! # The expert
//! Close on the flap keeping the pinch centred on it (local), then a minimum-jerk pull 3-4 cm out
//! along the flap followed by 8-11 cm down the banana and away from it (global). The operator
//! looks at the border.
//!
//! # Score (appendix "Scoring criteria")
//! 1 if every segment of the strip has come off the pulp; 0.5 if the strip peeled or tore but its
//! bottom is still attached; 0 if nothing tore or the pulp broke.

use super::motion::{ClosedPull, Phase, hold, pose_of};
use super::peeling::{border, flap_rot, strip_of};
use super::reach::reach_setup;
use super::teleop::{limit_command, step_or_hold};
use super::{Expert, ExpertCommand, NoExpert, Subtask, TaskConfig, TaskSetup};
use crate::error::SimError;
use crate::peel_state::StripId;
use crate::seeds::Salt;
use crate::world::{ArmTarget, World};
use gcda_types::ArmSide;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

/// PeelRight (`PeelSide(StripId::Right)`) or PeelLeft in the table of subtasks.
pub(crate) struct PeelSide(pub StripId);

impl Subtask for PeelSide {
    fn setup(&self, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
        setup_peel(self.0, seed, cfg)
    }

    /// The border of the strip being peeled.
    fn look_point(&self, world: &World) -> Option<Vector> {
        border(world, self.0)
    }

    /// See the module doc.
    fn score(&self, world: &World) -> f32 {
        let id = self.0;
        let (Some(strip), Some(banana)) = (world.scene.strip(id), world.scene.banana.as_ref()) else {
            return 0.0;
        };
        if banana.pulp_broken {
            0.0
        } else if strip.entirely_torn() {
            1.0
        } else if strip.changed() {
            0.5
        } else {
            0.0
        }
    }

    /// From the world as the reach left it (the pinch depth drawn as the reach expert draws its
    /// own).
    fn consecutive_expert(&self, world: &World, rng: &mut ChaCha8Rng) -> Result<Box<dyn Expert>, NoExpert> {
        let depth_m = rng.random_range(0.005..0.007);
        Ok(Box::new(peel_expert(
            world,
            rng,
            self.0,
            depth_m,
            hold(world, ArmSide::Left),
        )))
    }
}

/// PeelRight's and PeelLeft's expert: close on the flap keeping the pinch centred on it (local),
/// then a min-jerk pull 3-4 cm out along the flap (the direction the pinch's friction holds; a
/// pull across the pads would only push the fingers open) followed by 8-11 cm down the banana
/// (towards its bottom) and away from it (global).
struct PeelExpert {
    strip: StripId,
    phase: Phase,
    depth_m: f32,
    out_len_m: f32,
    out_ticks: usize,
    pull_len_m: f32,
    pull_out: f32,
    pull_ticks: usize,
    pull: Option<ClosedPull>,
    /// Hold the closed pinch one more tick before the pull (PeelRight). PeelLeft starts pulling
    /// at the tick the gripper is closed: paper-silent; every held tick adds actuation noise and
    /// creep to a rigid 6 N pinch on a flap hinged at a joint that tears at 1-1.7 N of shear; over
    /// 8 episodes of seed 6006 the held tick tore the first link in 2 episodes (score 0.5) that
    /// peel fully without it. PeelRight keeps the held tick.
    hold_closed: bool,
    left: ArmTarget,
    last: ArmTarget,
}

impl Expert for PeelExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let strip = strip_of(world, self.strip);
        let border = strip.and_then(|s| s.border_in_world(&world.physics));
        let look = border.map(|(b, _)| b).unwrap_or(Vector::ZERO);
        let mut done = false;
        let right = match self.phase {
            Phase::Approach(_) | Phase::Local(_) | Phase::Close(_) => {
                let k = match self.phase {
                    Phase::Close(k) => k,
                    _ => 0,
                };
                // Close in steps, keeping the inner pad on the flap's inner face while the outer
                // one comes in, then centre the pinch on the flap (closed loop on the flap pose).
                const CLOSE: [f32; 3] = [0.92, 0.97, 1.0];
                let g = CLOSE[k.min(CLOSE.len() - 1)];
                let t = match border {
                    Some((b, flap)) => {
                        let ht = strip.map(|s| s.half_extents_m[1]).unwrap_or(0.0015);
                        let z = flap.rotation * Vector::Z;
                        let y = flap.rotation * Vector::Y;
                        let pad = b - z * self.depth_m;
                        let tcp = if g < 1.0 {
                            pad + y * world.half_opening_m(ArmSide::Right, g)
                        } else {
                            pad + y * ht
                        };
                        ArmTarget {
                            pose: pose_of(tcp, flap_rot(self.strip, &flap)),
                            gripper: g,
                        }
                    }
                    None => self.last,
                };
                // PeelRight holds the closed pinch one more tick; PeelLeft pulls right away (see
                // `PeelExpert::hold_closed`).
                let end = if self.hold_closed {
                    CLOSE.len()
                } else {
                    CLOSE.len() - 1
                };
                self.phase = if k >= end {
                    Phase::Lift(0)
                } else {
                    Phase::Close(k + 1)
                };
                t
            }
            Phase::Lift(k) => {
                let pull = match self.pull {
                    Some(p) => p,
                    None => {
                        // First out along the flap (the pinch's friction carries that pull, and it
                        // lifts the strip off the pulp), then down the banana and away from it.
                        let start = world.tool_iso(ArmSide::Right);
                        let (flap_z, rest) = match (
                            border,
                            strip.and_then(|s| s.rest_pose_in_world(&world.physics, 1)),
                        ) {
                            (Some((_, f)), Some(r)) => (f.rotation * Vector::Z, r),
                            _ => (Vector::Z, Pose::IDENTITY),
                        };
                        let mid =
                            Pose::from_parts(start.translation + flap_z * self.out_len_m, start.rotation);
                        let dir = (-(rest.rotation * Vector::Z)
                            + (rest.rotation * Vector::Y) * self.pull_out)
                            .normalize_or(-Vector::Z);
                        let goal = Pose::from_parts(mid.translation + dir * self.pull_len_m, start.rotation);
                        let p = ClosedPull::new(start, mid, goal, self.out_ticks, self.pull_ticks);
                        self.pull = Some(p);
                        p
                    }
                };
                let (target, last) = pull.step(k);
                self.phase = if last { Phase::Done } else { Phase::Lift(k + 1) };
                target
            }
            Phase::Done => {
                done = true;
                self.last
            }
        };
        self.last = right;
        ExpertCommand::new(self.left, right, look, done)
    }
}

/// PeelRight (`id = Right`) or PeelLeft (`id = Left`): the end state of a ReachRight (ReachLeft)
/// demonstration of the same seed (run unrecorded), then the peel expert.
fn setup_peel(id: StripId, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let reach_cfg = TaskConfig { case: None, ..*cfg };
    let (mut world, mut reach, _) = reach_setup(id, seed, &reach_cfg)?;
    for _ in 0..cfg.max_ticks {
        let mut cmd = reach.step(&world);
        if cmd.done {
            break;
        }
        limit_command(&world, &mut cmd.targets);
        // As the recorded reach of this seed does (`collect::run_episode`): a refused tick holds.
        step_or_hold(&mut world, &cmd.targets)?;
    }
    let salt = if id == StripId::Left {
        Salt::PeelLeftExpert
    } else {
        Salt::PeelRightExpert
    };
    let mut rng = salt.rng(seed);
    let expert = peel_expert(&world, &mut rng, id, reach.depth_m, reach.left);
    let look_start_m = world.tool_iso(ArmSide::Right).translation;
    Ok(TaskSetup::new(world, expert, ArmSide::Right, look_start_m))
}

/// The peel expert of strip `id` from the world as it is: the pinch `depth_m` below the border,
/// the pull's lengths and durations drawn from `rng`, the left hand holding at `left`.
fn peel_expert(
    world: &World,
    rng: &mut ChaCha8Rng,
    id: StripId,
    depth_m: f32,
    left: ArmTarget,
) -> PeelExpert {
    PeelExpert {
        strip: id,
        phase: Phase::Close(0),
        depth_m,
        out_len_m: rng.random_range(0.03..0.04),
        out_ticks: rng.random_range(3..5),
        pull_len_m: rng.random_range(0.08..0.11),
        pull_out: rng.random_range(0.6..0.9),
        pull_ticks: rng.random_range(6..9),
        pull: None,
        hold_closed: id != StripId::Left,
        left,
        last: hold(world, ArmSide::Right),
    }
}
