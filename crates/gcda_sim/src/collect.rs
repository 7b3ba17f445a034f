//! Episode collection: run an expert, record every 5 Hz tick as a [`Frame`], label it, score it,
//! and hand the [`Episode`] to a caller-supplied sink (`gcda sim collect` passes the dataset writer).
//!
//! Each frame holds the global stereo image, the foveated stereo window at the recorded gaze,
//! the executed state `s_t`, `a_t = s_{t+1} - s_t` (zero on the last frame; the expert's command
//! minus `s_t` on the uncorrected ticks of [`CollectConfig::uncorrected_ticks`]), the gaze, the
//! right-wrist F/T and the geometric global/local label. Labels follow the paper's criteria
//! (Appendix "Boundaries between global/local actions"): for GraspNeck, Reach* and PickCoin a
//! step is local once the effective end-effector's tool-centre point, projected into the left
//! eye, lies inside the left foveated window (ReachRight: the upper fingertip, ReachLeft: the lower
//! one, the paper's
//! effective end-effector); the switch happens once (as the paper enforces by
//! re-annotation), so every step after the first local one is local. Episode `i` of a
//! collection uses the seed `splitmix64(seed + i)`, so the same seed gives identical episodes.

use crate::error::SimError;
use crate::gaze::{EyeTracker, EyeTrackerConfig};
use crate::render::{RenderOptions, render_fovea, render_fovea_with_margin, render_global_as_runtime};
use crate::tasks::{self, TaskConfig};
use crate::world::World;
use gcda_data::{Episode, EpisodeMeta, Frame};
use gcda_types::{
    Action, ActionTypeLabel, AnnotationProvenance, ArmSide, ArmState, BoundaryCriterion, Gaze, RgbImage,
    StereoImage, SubtaskId, TaskId, VisionPreset,
};
use rand::Rng;
use rayon::prelude::*;
use serde::Serialize;

/// Everything that configures a collection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CollectConfig {
    /// Task generators and the world (the camera preset lives in `task.world.preset`).
    pub task: TaskConfig,
    /// Renderer options.
    pub render: RenderOptions,
    /// Eye-tracker behaviour.
    pub eye: EyeTrackerConfig,
    /// Render images (off: frames carry 0x0 images and no fovea; for fast expert statistics).
    pub images: bool,
    /// Raw pixels recorded around the fovea crop on every side (`gcda_data::GcdaMeta::fovea_margin`).
    pub fovea_margin: u32,
    /// Corrective demonstrations (DART-like, not in the paper; 0: the paper's demonstrations).
    /// In each episode the first `m` ticks of the expert's reactive phase, `m` drawn uniformly
    /// from `0..=uncorrected_ticks`, are executed without the horizontal part of the effective
    /// arm's command: the hand descends as a learned local network does that does not correct
    /// sideways (the closed-loop failure of PickCoin and GraspNeck), and reaches states beside its
    /// target near it that the expert alone never visits. Those frames are labelled with the
    /// expert's command from the state reached (`action` = commanded minus measured, not the
    /// step taken), so they teach the correction; then the expert takes over and finishes, so the
    /// goal state and every relative goal are the expert's. Only experts whose reactive phase is
    /// a feedback law ([`crate::tasks::Expert::reactive`]: PickCoin, GraspNeck) are perturbed.
    pub uncorrected_ticks: usize,
}

impl CollectConfig {
    /// Defaults at a camera preset.
    pub fn new(preset: VisionPreset) -> Self {
        let mut task = TaskConfig::default();
        task.world.preset = preset;
        Self {
            task,
            render: RenderOptions::default(),
            eye: EyeTrackerConfig::default(),
            images: true,
            fovea_margin: 0,
            uncorrected_ticks: 0,
        }
    }

    /// The settings that shape the scenes (all but the hard-to-reach case, which one dataset may
    /// mix) and who made the episodes (`gcda sim collect`, `gcda run --record`), as recorded in
    /// `meta/gcda.json`'s `collection`: an append made otherwise is refused, so rollouts never
    /// join demonstrations, nor episodes of other scenes.
    pub fn collection_settings(&self, producer: &str) -> std::collections::BTreeMap<String, String> {
        let t = &self.task;
        let concave = t.world.gripper.left == crate::world::GripperConfig::concave_left();
        [
            ("producer", producer.to_string()),
            ("backdrop", format!("{:?}", t.backdrop).to_lowercase()),
            ("object", format!("{:?}", t.thin).to_lowercase()),
            ("concave-left", concave.to_string()),
            (
                "distractors",
                format!("{}-{}", t.distractors[0], t.distractors[1]),
            ),
            (
                "banana-seed",
                t.banana_seed
                    .map_or_else(|| "per episode".to_string(), |s| s.to_string()),
            ),
        ]
        .into_iter()
        // Recorded only where it differs from the default, so datasets of the default compare
        // equal to those collected before the setting existed.
        .chain(
            (t.aim_error_m != tasks::DEFAULT_AIM_ERROR_M)
                .then(|| ("aim-error-mm", format!("{}", t.aim_error_m * 1000.0))),
        )
        .chain(
            (self.uncorrected_ticks != 0).then(|| ("uncorrected-ticks", self.uncorrected_ticks.to_string())),
        )
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }
}

/// One finished demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeOutcome {
    /// The recorded episode.
    pub episode: Episode,
    /// The appendix score of the final world state.
    pub score: f32,
    /// Ticks the robot refused (over the joint speed limit or out of reach): it held instead.
    pub refused_ticks: usize,
}

/// Summary of a collection.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CollectReport {
    /// Episodes handed to the sink.
    pub episodes: usize,
    /// Frames in them.
    pub frames: usize,
    /// Score per episode, in order.
    pub scores: Vec<f32>,
    /// Ticks the robot refused over all episodes (it held instead; [`EpisodeOutcome::refused_ticks`]).
    pub refused_ticks: usize,
}

impl CollectReport {
    /// Fraction of episodes with score > 0.5.
    pub fn success_rate(&self) -> f32 {
        if self.scores.is_empty() {
            return 0.0;
        }
        self.scores.iter().filter(|&&s| s > 0.5).count() as f32 / self.scores.len() as f32
    }
}

/// The seed of episode `index` of a collection seeded `seed` (splitmix64).
pub fn episode_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed.wrapping_add((index as u64).wrapping_add(1).wrapping_mul(0x9e37_79b9_7f4a_7c15));
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Whether the tool-centre point of `side` projects inside the left eye's foveated window.
pub fn end_effector_in_fovea(world: &World, side: ArmSide, gaze: &Gaze, preset: &VisionPreset) -> bool {
    point_in_fovea(world, world.tool_iso(side).translation, gaze, preset)
}

/// Whether the world point `p` (e.g. an effective fingertip) projects inside the left eye's
/// foveated window.
pub fn point_in_fovea(
    world: &World,
    p: rapier3d::prelude::Vector,
    gaze: &Gaze,
    preset: &VisionPreset,
) -> bool {
    let Some(uv) = world.rig.eyes.left.project(p) else {
        return false;
    };
    let o = preset.fovea_origin_px(gaze.left_px);
    let (x0, y0) = (o[0] as f32, o[1] as f32);
    uv[0] >= x0
        && uv[1] >= y0
        && uv[0] < x0 + preset.fovea.width as f32
        && uv[1] < y0 + preset.fovea.height as f32
}

/// Labels from per-step boundary flags: Global->Local subtasks are local from the first flagged
/// step on; Local->Global subtasks are local until the first flagged step; global-only subtasks
/// are all global.
pub fn label_steps(boundary: BoundaryCriterion, flags: &[bool]) -> Vec<ActionTypeLabel> {
    let first = flags.iter().position(|&f| f).unwrap_or(flags.len());
    (0..flags.len())
        .map(|t| match boundary {
            BoundaryCriterion::None => ActionTypeLabel::Global,
            BoundaryCriterion::EndEffectorInFovea => {
                if t >= first {
                    ActionTypeLabel::Local
                } else {
                    ActionTypeLabel::Global
                }
            }
            BoundaryCriterion::NeckOpened | BoundaryCriterion::GripperClosed => {
                if t < first {
                    ActionTypeLabel::Local
                } else {
                    ActionTypeLabel::Global
                }
            }
        })
        .collect()
}

fn empty_stereo() -> StereoImage {
    StereoImage::new(RgbImage::black(0, 0), RgbImage::black(0, 0))
}

/// Runs one demonstration of `subtask` from the start state of `seed`.
pub fn run_episode(
    task: TaskId,
    subtask: SubtaskId,
    seed: u64,
    cfg: &CollectConfig,
) -> Result<EpisodeOutcome, SimError> {
    let mut setup = tasks::setup(task, subtask, seed, &cfg.task)?;
    let preset = cfg.task.world.preset;
    let spec = subtask.spec();
    let mut eye = EyeTracker::new(cfg.eye, crate::seeds::Salt::EyeTracker.of(seed));
    let mut frames: Vec<Frame> = Vec::new();
    let mut flags = Vec::new();
    // Frames whose action is the expert's command, not the step taken (uncorrected ticks).
    let mut commanded = Vec::new();
    let mut uncorrected = match cfg.uncorrected_ticks {
        0 => 0,
        n => crate::seeds::Salt::Uncorrected.rng(seed).random_range(0..=n),
    };
    let mut refused_ticks = 0;
    let world = &mut setup.world;
    for t in 0..=cfg.task.max_ticks {
        // The effective end-effector: a fingertip (Reach*'s upper / lower finger) or the TCP.
        let effective_point = match setup.effective_finger {
            Some(k) => world.fingertip_m(setup.effective_arm, k),
            None => world.tool_iso(setup.effective_arm).translation,
        };
        let cmd = setup.expert.step(world);
        let gaze = eye.sample(&world.rig, cmd.look_at_m);
        let (images, fovea) = if cfg.images {
            (
                render_global_as_runtime(&world.physics, &world.rig, &preset, &cfg.render),
                Some(render_fovea_with_margin(
                    &world.physics,
                    &world.rig,
                    &preset,
                    &gaze,
                    cfg.fovea_margin,
                    &cfg.render,
                )),
            )
        } else {
            (empty_stereo(), None)
        };
        flags.push(match spec.boundary {
            BoundaryCriterion::EndEffectorInFovea => point_in_fovea(world, effective_point, &gaze, &preset),
            BoundaryCriterion::GripperClosed => world.state().get(setup.effective_arm).gripper >= 0.9,
            BoundaryCriterion::NeckOpened => tasks::peel_neck::neck_opened(world),
            BoundaryCriterion::None => false,
        });
        let state = world.state();
        let mut targets = cmd.targets;
        let label = (uncorrected > 0 && setup.expert.reactive()).then(|| {
            uncorrected -= 1;
            let intended = targets.map(|_, t| ArmState {
                pose: t.pose,
                gripper: t.gripper,
            });
            let hand = state.get(setup.effective_arm).pose.position_m;
            let arm = targets.get_mut(setup.effective_arm);
            arm.pose.position_m[0] = hand[0];
            arm.pose.position_m[1] = hand[1];
            Action::between(&state, &intended)
        });
        commanded.push(label.is_some());
        frames.push(Frame {
            images,
            fovea,
            state,
            action: label.unwrap_or_else(|| Action::between(&state, &state)),
            gaze,
            force_torque: world.force_torque(),
            action_type: ActionTypeLabel::Unlabelled,
        });
        if cmd.done {
            break;
        }
        if t == cfg.task.max_ticks {
            return Err(SimError::ExpertTimeout {
                subtask: subtask.name(),
                max_ticks: cfg.task.max_ticks,
            });
        }
        // A refused tick is recorded as it happened: the robot held, the action is ~0.
        if tasks::teleop::step_or_hold(world, &targets)? {
            refused_ticks += 1;
        }
    }
    for t in 0..frames.len().saturating_sub(1) {
        if !commanded[t] {
            frames[t].action = Action::between(&frames[t].state, &frames[t + 1].state);
        }
    }
    let labels = label_steps(spec.boundary, &flags);
    for (f, l) in frames.iter_mut().zip(labels) {
        f.action_type = l;
    }
    let score = tasks::score(subtask, world);
    let goal_frame = frames.len().saturating_sub(1);
    let meta = EpisodeMeta {
        task: task.spec().description.to_string(),
        subtask,
        goal_frame,
        annotation: AnnotationProvenance::Geometric,
        case: setup.case,
        seed: Some(seed),
    };
    Ok(EpisodeOutcome {
        episode: Episode { meta, frames },
        score,
        refused_ticks,
    })
}

/// The world of `subtask` in its start state for `seed` (what [`run_episode`] starts from).
pub fn start_world(
    task: TaskId,
    subtask: SubtaskId,
    seed: u64,
    cfg: &CollectConfig,
) -> Result<World, SimError> {
    Ok(tasks::setup(task, subtask, seed, &cfg.task)?.world)
}

/// The world of `subtask` for `seed` after the simulated operator's own global motion: its
/// expert runs from the start state until its next step would be a closed-loop correction (the
/// reactive phase, [`tasks::Expert::reactive`]), and the world is returned as it stands then with
/// the number of ticks taken. The `gcda run --expert-global` diagnostic starts the learned networks
/// there, to measure the local action apart from the global network's plan. Refused
/// ([`SimError::InvalidConfig`]) for a subtask whose expert has no reactive phase, and for one
/// that ends before reaching it.
pub fn world_after_expert_global(
    task: TaskId,
    subtask: SubtaskId,
    seed: u64,
    cfg: &CollectConfig,
) -> Result<(World, usize), SimError> {
    let mut setup = tasks::setup(task, subtask, seed, &cfg.task)?;
    for t in 0..=cfg.task.max_ticks {
        if setup.expert.reactive() {
            return Ok((setup.world, t));
        }
        let cmd = setup.expert.step(&setup.world);
        if cmd.done {
            break;
        }
        tasks::teleop::step_or_hold(&mut setup.world, &cmd.targets)?;
    }
    Err(SimError::InvalidConfig {
        field: "expert_global",
        value: format!(
            "{}: the operator finished without a reactive phase",
            subtask.name()
        ),
        expected: "a subtask whose operator ends its global motion with closed-loop corrections (pick-coin, grasp-neck)",
    })
}

/// Pictures of a start scene: the raw stereo image with the operator's gaze and fovea drawn, and the
/// global and foveated views the networks see.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneViews {
    /// Raw stereo render with gaze cross and fovea box.
    pub picture: StereoImage,
    /// Global image per eye.
    pub global: StereoImage,
    /// Foveated window per eye at the gaze.
    pub fovea: StereoImage,
    /// Where the operator looks (their own hand at the start).
    pub gaze: Gaze,
}

/// Renders the start scene of `subtask` for `seed`.
pub fn scene_views(
    task: TaskId,
    subtask: SubtaskId,
    seed: u64,
    cfg: &CollectConfig,
) -> Result<SceneViews, SimError> {
    let setup = tasks::setup(task, subtask, seed, &cfg.task)?;
    let w = &setup.world;
    let preset = cfg.task.world.preset;
    let gaze = w
        .rig
        .project_gaze(setup.look_start_m)
        .ok_or(SimError::OutOfView {
            what: "start gaze point",
        })?;
    Ok(SceneViews {
        picture: crate::render::render_picture(&w.physics, &w.rig, &preset, &gaze, &cfg.render),
        global: render_global_as_runtime(&w.physics, &w.rig, &preset, &cfg.render),
        fovea: render_fovea(&w.physics, &w.rig, &preset, &gaze, &cfg.render),
        gaze,
    })
}

/// Collects `n` demonstrations at `preset` with default options and hands each to `sink` in order.
pub fn collect_episodes<E>(
    task: TaskId,
    subtask: SubtaskId,
    n: usize,
    seed: u64,
    preset: VisionPreset,
    sink: impl FnMut(Episode) -> Result<(), E>,
) -> Result<CollectReport, SimError>
where
    E: std::error::Error + Send + Sync + 'static,
{
    collect_episodes_with(&CollectConfig::new(preset), task, subtask, n, seed, sink)
}

/// Collects `n` demonstrations, running as many episodes at once as rayon has threads; the sink
/// still sees them in index order.
pub fn collect_episodes_with<E>(
    cfg: &CollectConfig,
    task: TaskId,
    subtask: SubtaskId,
    n: usize,
    seed: u64,
    sink: impl FnMut(Episode) -> Result<(), E>,
) -> Result<CollectReport, SimError>
where
    E: std::error::Error + Send + Sync + 'static,
{
    collect_episodes_range(cfg, task, subtask, 0..n, seed, sink)
}

/// Collects episodes `range` of the collection `seed` (episode `i` always has the seed
/// [`episode_seed`]`(seed, i)`), so a resumed collection continues exactly where a killed one
/// stopped and ends with the same dataset as an uninterrupted one.
pub fn collect_episodes_range<E>(
    cfg: &CollectConfig,
    task: TaskId,
    subtask: SubtaskId,
    range: std::ops::Range<usize>,
    seed: u64,
    mut sink: impl FnMut(Episode) -> Result<(), E>,
) -> Result<CollectReport, SimError>
where
    E: std::error::Error + Send + Sync + 'static,
{
    let n = range.end;
    let batch = rayon::current_num_threads().max(1);
    let mut report = CollectReport {
        episodes: 0,
        frames: 0,
        scores: Vec::with_capacity(range.len()),
        refused_ticks: 0,
    };
    let mut start = range.start;
    while start < n {
        let end = (start + batch).min(n);
        let outs: Vec<Result<EpisodeOutcome, SimError>> = (start..end)
            .into_par_iter()
            .map(|i| run_episode(task, subtask, episode_seed(seed, i), cfg))
            .collect();
        for (k, out) in outs.into_iter().enumerate() {
            let out = out?;
            report.episodes += 1;
            report.frames += out.episode.frames.len();
            report.scores.push(out.score);
            report.refused_ticks += out.refused_ticks;
            sink(out.episode).map_err(|e| SimError::Sink {
                episode: start + k,
                source: Box::new(e),
            })?;
        }
        start = end;
    }
    tracing::info!(
        task = task.name(),
        subtask = subtask.name(),
        episodes = report.episodes,
        success = report.success_rate(),
        "collected"
    );
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_switch_once() {
        let f = [false, false, true, false, true];
        let l = label_steps(BoundaryCriterion::EndEffectorInFovea, &f);
        use ActionTypeLabel::*;
        assert_eq!(l, vec![Global, Global, Local, Local, Local]);
        let l = label_steps(BoundaryCriterion::GripperClosed, &f);
        assert_eq!(l, vec![Local, Local, Global, Global, Global]);
        assert!(
            label_steps(BoundaryCriterion::None, &f)
                .iter()
                .all(|&x| x == Global)
        );
    }

    #[test]
    fn episode_seeds_differ() {
        let s: std::collections::BTreeSet<u64> = (0..100).map(|i| episode_seed(42, i)).collect();
        assert_eq!(s.len(), 100);
    }
}
