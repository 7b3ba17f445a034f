//! Closed-loop trials: Algorithm 1 with a policy on the built-in simulator, scored by the
//! simulator's scorer (the paper's appendix criteria).
//!
//! Trial `i` runs on the scene of [`gcda_sim::collect::episode_seed`]`(seed, i)`, so a trial is
//! the same whichever trials run before it: a resumed evaluation ([`crate::store`]) runs trials
//! `start..trials` and gets what an uninterrupted one would have. Several banana subtasks run in
//! one world, with the simulator's hand-over between them as in its consecutive expert run.

use crate::error::{BoxError, EvalError, Result};
use crate::oracle::{GazeSlot, OracleGazeProvider};
use crate::rollout::rollout_episodes;
use crate::trace_plot::{TracePoint, write_trace_svg};
use gcda_data::{DatasetConfig, DatasetWriter, ImageKind, WriterOptions};
use gcda_runtime::{
    ControllerConfig, PolicyProvider, PushConfig, Status, TaskController, TaskTick, run_task_detected,
};
use gcda_sim::{CollectConfig, SimRobot};
use gcda_types::{
    Clock, Command, ManualClock, Observation, Robot, RobotError, SubtaskId, TaskId, VisionPreset,
};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::cell::{Cell, RefCell};
use std::path::Path;
use std::rc::Rc;

/// What [`closed_loop_trials`] runs and writes besides its result.
#[derive(Debug, Clone, Copy)]
pub struct TrialOptions<'a> {
    /// Seed of the first trial's scene.
    pub seed: u64,
    /// The first trial to run (earlier ones are done, e.g. in a resumed evaluation).
    pub start: usize,
    /// Trials `start..trials` run.
    pub trials: usize,
    /// Show a progress bar.
    pub progress: bool,
    /// Directory for per-trial tick traces (`trial_NNN.json`) and approach plots (`trial_NNN.svg`).
    pub trace: Option<&'a Path>,
    /// Dataset directory to record the rollouts into (appended to).
    pub record: Option<&'a Path>,
    /// Gaze from the simulator's eye tracker on the target instead of the gaze predictor
    /// ([`crate::oracle`]).
    pub oracle_gaze: bool,
    /// Start each trial where the simulated operator's own global motion ends
    /// ([`gcda_sim::world_after_expert_global`]; the first subtask only): a diagnostic that
    /// measures the local action apart from the global network's plan. Scores measured this way
    /// are never the method's.
    pub expert_global: bool,
    /// The controller (its `max_steps` is the time limit of a subtask).
    pub controller: ControllerConfig,
    /// End a learned subtask as soon as the simulator's scorer counts it a success
    /// ([`gcda_runtime::run_task_detected`]): the paper's operator ended each trial once it had
    /// succeeded, whatever the method, so a method that would go on past success (a reactive
    /// global action with no end of its own) is scored as the paper scored it. Off: each
    /// subtask ends as Algorithm 1 ends it.
    pub success_detector: bool,
    /// The simulated scenes: camera preset (`task.world.preset`), backdrop, object, gripper.
    pub scene: &'a CollectConfig,
}

impl TrialOptions<'_> {
    /// The camera preset of the scenes.
    pub fn preset(&self) -> VisionPreset {
        self.scene.task.world.preset
    }
}

/// One subtask of one trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubtaskScore {
    /// The subtask.
    pub subtask: SubtaskId,
    /// The simulator's score (0 / 0.5 / 1).
    pub score: f32,
    /// How the controller ended it.
    pub status: Status,
    /// Ticks at 5 Hz.
    pub ticks: usize,
    /// The robot's state after the subtask's last command.
    pub final_state: gcda_types::BimanualState,
}

/// One closed-loop trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// Scene seed.
    pub seed: u64,
    /// Each subtask that ran.
    pub subtasks: Vec<SubtaskScore>,
    /// A robot fault that stopped the trial.
    pub fault: Option<String>,
    /// Safety events over the trial.
    pub safety_events: usize,
    /// Mean distance (both eyes, raw pixels) of the gaze the controller used from the target's
    /// projection, over the ticks that had both (`None` when the scene has no target point).
    pub gaze_error_px: Option<f32>,
}

impl Trial {
    /// Whether every learned subtask ran and the last one scored above 0.5.
    pub fn succeeded(&self, learned: usize) -> bool {
        self.subtasks.len() == learned && self.subtasks.last().is_some_and(|s| s.score > 0.5)
    }
}

/// What the trace keeps of one observation: the state, the task's target point and its
/// projection into both eyes.
pub type Seen = (
    gcda_types::BimanualState,
    Option<[f32; 3]>,
    Option<gcda_types::Gaze>,
);

/// One finished trial with everything it saw, for a [`TrialObserver`].
pub struct TrialLog<'a> {
    /// Trial index.
    pub index: usize,
    /// The trial's scene seed.
    pub seed: u64,
    /// `observations[i]` is what `ticks[i]` decided on (empty unless the observer
    /// [keeps observations](TrialObserver::keeps_observations) or the rollout is recorded).
    pub observations: &'a [Observation],
    /// Per observation: the state, the target point and its projection.
    pub seen: &'a [Seen],
    /// The trial's ticks.
    pub ticks: &'a [TaskTick],
    /// The result.
    pub trial: &'a Trial,
}

/// Something told of every finished trial: a result store, a recording.
pub trait TrialObserver {
    /// Whether [`TrialLog::observations`] must hold the images (costly: keep off unless needed).
    fn keeps_observations(&self) -> bool {
        false
    }
    /// Called once per trial, in order, after it ended.
    fn trial(&mut self, log: &TrialLog<'_>) -> std::result::Result<(), BoxError>;
}

/// An observer that does nothing.
pub struct NoObserver;

impl TrialObserver for NoObserver {
    fn trial(&mut self, _log: &TrialLog<'_>) -> std::result::Result<(), BoxError> {
        Ok(())
    }
}

/// The simulator shared between the control loop and the scorer; keeps the observations when
/// the rollout is recorded.
struct Shared {
    sim: Rc<RefCell<SimRobot>>,
    log: Option<Vec<Observation>>,
    seen: Vec<Seen>,
    /// `oracle_gaze`: the synthetic operator and where its gaze goes for the controller.
    oracle: Option<(gcda_sim::gaze::EyeTracker, GazeSlot)>,
    /// The subtask running now (advanced by the loop's `on_subtask_end`), whose operator's look
    /// point is the target.
    current: Rc<Cell<Option<SubtaskId>>>,
}

impl Robot for Shared {
    fn observe(&mut self) -> std::result::Result<Observation, RobotError> {
        let obs = self.sim.borrow_mut().observe()?;
        let world = &self.sim.borrow().world;
        // Where the running subtask's operator looks (failure analysis and the oracle only; the
        // policy never sees it).
        let target = self
            .current
            .get()
            .and_then(|s| gcda_sim::look_point(s, world))
            .map(|p| p.to_array());
        let target_gaze = target.and_then(|t| world.gaze_at(t));
        if let Some((eye, slot)) = &mut self.oracle {
            slot.set(target.map(|t| eye.sample_at(&world.rig, t)));
        }
        self.seen.push((obs.state, target, target_gaze));
        if let Some(log) = &mut self.log {
            log.push(obs.clone());
        }
        Ok(obs)
    }
    fn command(&mut self, command: &Command) -> std::result::Result<(), RobotError> {
        self.sim.borrow_mut().command(command)
    }
}

/// Runs trials `options.start..options.trials` of `task`'s subtasks that `provider` holds
/// (`trained`), in the task's order, telling `observer` of each as it ends.
pub fn closed_loop_trials(
    task: TaskId,
    trained: &[SubtaskId],
    provider: &mut dyn PolicyProvider,
    options: &TrialOptions<'_>,
    observer: &mut dyn TrialObserver,
) -> Result<Vec<Trial>> {
    let TrialOptions {
        seed,
        start,
        trials,
        progress,
        trace,
        record,
        oracle_gaze,
        expert_global,
        controller,
        success_detector,
        scene: cfg,
    } = *options;
    let preset = options.preset();
    let subtasks = consecutive_subtasks(task, trained)?;
    let Some(&first) = subtasks.first() else {
        return Err(EvalError::Subtasks(format!(
            "none of the runs is a subtask of task `{}`",
            task.name()
        )));
    };
    let mut writer = match record {
        Some(dir) => Some(
            DatasetWriter::create_or_append(
                dir,
                DatasetConfig {
                    collection: cfg.collection_settings("gcda run --record"),
                    ..DatasetConfig::from_preset(preset, ImageKind::Global, true)
                },
                WriterOptions::default(),
            )
            .map_err(|source| EvalError::Data {
                what: format!("opening {} to record the rollouts", dir.display()),
                source,
            })?,
        ),
        None => None,
    };
    // Scenes the recording already holds (a rerun after a kill, or the same command twice): a
    // trial of one of them is run and scored but not recorded a second time.
    let recorded_seeds: std::collections::BTreeSet<u64> = match (record, &writer) {
        (Some(dir), Some(w)) if w.committed_episodes() > 0 => gcda_data::Dataset::open(dir)
            .map_err(|source| EvalError::Data {
                what: format!("reading the episodes already recorded in {}", dir.display()),
                source,
            })?
            .episodes()
            .iter()
            .filter_map(|e| e.gcda.as_ref()?.seed)
            .collect(),
        _ => Default::default(),
    };
    if let Some(dir) = trace {
        std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, "creating the trace directory", e))?;
    }
    let learned = subtasks.iter().filter(|s| !s.spec().is_hand_crafted()).count();
    let hand_overs = task == TaskId::Banana && subtasks.len() > 1;
    let bar = if progress {
        ProgressBar::new(trials as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} trials, {elapsed} elapsed, eta {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_prefix(format!("run {}", task.name()));
    bar.set_position(start.min(trials) as u64);
    let mut out = Vec::with_capacity(trials.saturating_sub(start));
    let mut successes = 0;
    for i in start..trials {
        let s = gcda_sim::collect::episode_seed(seed, i);
        let world = if expert_global {
            gcda_sim::world_after_expert_global(task, first, s, cfg).map(|(w, _)| w)
        } else {
            gcda_sim::start_world(task, first, s, cfg)
        }
        .map_err(|source| EvalError::Setup {
            trial: i,
            seed: s,
            source,
        })?;
        let sim = Rc::new(RefCell::new(SimRobot::new(world)));
        let slot = GazeSlot::default();
        // The tracker's first sample fixates the target and draws its first offset.
        let oracle = oracle_gaze.then(|| {
            (
                gcda_sim::gaze::EyeTracker::new(cfg.eye, s ^ 0x0_7ac1e),
                Rc::clone(&slot),
            )
        });
        let current = Rc::new(Cell::new(Some(first)));
        let mut robot = Shared {
            sim: Rc::clone(&sim),
            log: (writer.is_some() || observer.keeps_observations()).then(Vec::new),
            seen: Vec::new(),
            oracle,
            current: Rc::clone(&current),
        };
        let mut task_controller =
            TaskController::with_subtasks(subtasks.clone(), controller, PushConfig::default());
        let mut clock = ManualClock::default();
        let _ = clock.now();
        let mut scores = vec![];
        let mut oracle_provider;
        let policies: &mut dyn PolicyProvider = if oracle_gaze {
            oracle_provider = OracleGazeProvider::new(&mut *provider, slot);
            &mut oracle_provider
        } else {
            &mut *provider
        };
        let mut detect = |s: SubtaskId| success_detector && gcda_sim::score(s, &sim.borrow().world) > 0.5;
        let run = run_task_detected(
            &mut robot,
            &mut clock,
            &mut task_controller,
            policies,
            &mut detect,
            &mut |r| {
                if !r.subtask.spec().is_hand_crafted() {
                    scores.push(SubtaskScore {
                        subtask: r.subtask,
                        score: gcda_sim::score(r.subtask, &sim.borrow().world),
                        status: r.status.clone(),
                        ticks: r.ticks,
                        final_state: sim.borrow().world.state(),
                    });
                }
                if hand_overs {
                    let world = &mut sim.borrow_mut().world;
                    gcda_sim::tasks::consecutive::hand_over(world, r.subtask, s, &cfg.task);
                }
                let next = subtasks.iter().position(|x| *x == r.subtask).map(|k| k + 1);
                current.set(next.and_then(|k| subtasks.get(k)).copied());
            },
        );
        let safety_events = run
            .ticks
            .iter()
            .map(|t| t.loop_events.len() + t.report.as_ref().map_or(0, |r| r.safety_events.len()))
            .sum();
        let log = robot.log.take().unwrap_or_default();
        if recorded_seeds.contains(&s) {
            tracing::warn!(
                "trial {i} (scene seed {s}) is already in the recording: run and scored, not recorded again"
            );
        } else if let Some(writer) = writer.as_mut() {
            // The state after the last command: the goal frame of the last subtask.
            let after = sim.borrow_mut().observe().ok();
            for ep in rollout_episodes(task, &preset, s, &log, &run.ticks, after.as_ref()) {
                writer.append_episode(&ep).map_err(|source| EvalError::Data {
                    what: format!("recording trial {i} (seed {s})"),
                    source,
                })?;
            }
        }
        let points = trace_points(&robot.seen, &run.ticks);
        let errors: Vec<f32> = points.iter().filter_map(|p| p.gaze_error_px).collect();
        let gaze_error_px = (!errors.is_empty()).then(|| errors.iter().sum::<f32>() / errors.len() as f32);
        if let Some(dir) = trace {
            write_trace(dir, i, s, &scores, &points, &run.ticks, &preset)?;
        }
        let trial = Trial {
            seed: s,
            subtasks: scores,
            fault: run.robot_fault,
            safety_events,
            gaze_error_px,
        };
        observer
            .trial(&TrialLog {
                index: i,
                seed: s,
                observations: &log,
                seen: &robot.seen,
                ticks: &run.ticks,
                trial: &trial,
            })
            .map_err(|source| EvalError::Observer {
                trial: i,
                seed: s,
                source,
            })?;
        successes += usize::from(trial.succeeded(learned));
        bar.inc(1);
        bar.set_message(format!("{successes}/{} succeeded", i + 1 - start));
        out.push(trial);
    }
    bar.finish_and_clear();
    if let Some(w) = writer {
        w.finish().map_err(|source| EvalError::Data {
            what: "finishing the rollout recording".into(),
            source,
        })?;
    }
    Ok(out)
}

/// Writes trial `i`'s ticks as `trial_NNN.json` and its approach plot as `trial_NNN.svg`.
fn write_trace(
    dir: &Path,
    i: usize,
    seed: u64,
    scores: &[SubtaskScore],
    points: &[TracePoint],
    ticks: &[TaskTick],
    preset: &VisionPreset,
) -> Result<()> {
    let file = dir.join(format!("trial_{i:03}.json"));
    let json = serde_json::json!({
        "seed": seed, "subtasks": scores, "points": points, "ticks": ticks,
    });
    let bytes = serde_json::to_vec_pretty(&json).map_err(|e| EvalError::Store {
        path: file.clone(),
        message: format!("encoding the trace: {e}"),
    })?;
    std::fs::write(&file, bytes).map_err(|e| EvalError::io(&file, "writing the trace", e))?;
    let svg = dir.join(format!("trial_{i:03}.svg"));
    let result: Vec<String> = scores
        .iter()
        .map(|x| format!("{} {:.1}", x.subtask.name(), x.score))
        .collect();
    let title = format!("trial {i} (seed {seed}): {}", result.join(", "));
    write_trace_svg(
        &svg,
        &title,
        points,
        ControllerConfig::for_preset(*preset).gripper_closed_threshold,
    )
    .map_err(|message| EvalError::Plot { path: svg, message })
}

/// The subtasks a run executes for the trained `have`, in `task`'s order: from the first trained
/// one to the last, the hand-crafted ones between them included (Push*). A learned subtask
/// between them without a model is an error: the subtasks run one after another in one world.
pub fn consecutive_subtasks(task: TaskId, have: &[SubtaskId]) -> Result<Vec<SubtaskId>> {
    check_subtasks_of(task, have)?;
    let all = task.spec().subtasks;
    let at: Vec<usize> = (0..all.len()).filter(|&i| have.contains(&all[i])).collect();
    let (Some(&a), Some(&b)) = (at.first(), at.last()) else {
        return Ok(Vec::new());
    };
    let run = all[a..=b].to_vec();
    let missing: Vec<&str> = run
        .iter()
        .filter(|s| !s.spec().is_hand_crafted() && !have.contains(s))
        .map(|s| s.name())
        .collect();
    if !missing.is_empty() {
        return Err(EvalError::Subtasks(format!(
            "the runs cover {} to {} of task `{}` but not {}: subtasks run one after another in one \
             world, so every learned subtask between the first and the last needs a `--models` run \
             (or evaluate them one at a time)",
            all[a].name(),
            all[b].name(),
            task.name(),
            missing.join(", ")
        )));
    }
    Ok(run)
}

/// Refuses runs of subtasks that `task` does not have (a GraspNeck run given to PickCoin), which
/// would otherwise be dropped without a word.
pub fn check_subtasks_of(task: TaskId, have: &[SubtaskId]) -> Result<()> {
    match have.iter().find(|s| !task.spec().subtasks.contains(s)) {
        Some(other) => Err(EvalError::Subtasks(format!(
            "a run trains `{}`, which is not a subtask of task `{}`: pass the runs of this task only",
            other.name(),
            task.name()
        ))),
        None => Ok(()),
    }
}

/// The plotted facts of each tick: the effective arm's hand, gripper, target, predicted goal and
/// the predicted gaze's distance from the target's projection.
fn trace_points(seen: &[Seen], ticks: &[TaskTick]) -> Vec<TracePoint> {
    seen.iter()
        .zip(ticks)
        .map(|((state, target, target_gaze), tick)| {
            let arm = tick
                .subtask
                .and_then(|s| s.spec().effective_arm)
                .unwrap_or(gcda_types::ArmSide::Right);
            let report = tick.report.as_ref();
            TracePoint {
                hand_m: state.get(arm).pose.position_m,
                gripper: state.get(arm).gripper,
                target_m: *target,
                goal_m: report
                    .and_then(|r| r.predicted_goal)
                    .map(|g| g.get(arm).pose.position_m),
                action_type: report.map(|r| r.action_type),
                gaze_error_px: report
                    .and_then(|r| r.gaze)
                    .zip(*target_gaze)
                    .map(|(g, t)| g.error_px(&t)),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use SubtaskId::*;

    #[test]
    fn a_run_spans_the_first_to_the_last_trained_subtask_with_push_between() {
        assert_eq!(
            consecutive_subtasks(TaskId::Banana, &[PeelNeck, GraspNeck]).unwrap(),
            vec![GraspNeck, Push, PeelNeck]
        );
        assert_eq!(
            consecutive_subtasks(TaskId::Banana, &[ReachRight]).unwrap(),
            vec![ReachRight]
        );
        assert_eq!(
            consecutive_subtasks(TaskId::PickCoin, &[PickCoin]).unwrap(),
            vec![PickCoin]
        );
        let e = consecutive_subtasks(TaskId::PickCoin, &[PickCoin, GraspNeck])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`grasp-neck`, which is not a subtask of task `pick-coin`"),
            "{e}"
        );
        let whole: Vec<SubtaskId> = TaskId::Banana
            .spec()
            .subtasks
            .iter()
            .copied()
            .filter(|s| *s != Push)
            .collect();
        assert_eq!(
            consecutive_subtasks(TaskId::Banana, &whole).unwrap(),
            TaskId::Banana.spec().subtasks.to_vec()
        );
    }

    #[test]
    fn a_gap_in_the_trained_subtasks_is_an_error_naming_the_missing_ones() {
        let e = consecutive_subtasks(TaskId::Banana, &[GraspNeck, ReachRight, PeelLeft]).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("peel-neck") && msg.contains("reposition") && msg.contains("reach-left"),
            "{msg}"
        );
        assert!(!msg.contains("push,") && !msg.contains("grasp-neck,"), "{msg}");
    }
}
