//! `gcda run --sim`: Algorithm 1 with trained networks on the built-in simulator, scored by the
//! simulator's scorer (the paper's appendix criteria), one line per trial and a score table.

use super::oracle::{GazeSlot, OracleGazeProvider};
use super::rollout::rollout_episodes;
use super::rrd::{RrdWriter, TrialLog};
use super::trace_plot::{TracePoint, write_trace_svg};
use anyhow::{Context, bail};
use clap::Args;
use gcda_data::{DatasetConfig, DatasetWriter, ImageKind, WriterOptions};
use gcda_policy::deploy::TrainedProvider;
use gcda_runtime::{ControllerConfig, IdleArm, PolicyProvider, PushConfig, Status, TaskController, run_task};
use gcda_sim::{CollectConfig, SimRobot};
use gcda_types::{
    Clock, Command, ManualClock, Observation, Robot, RobotError, SubtaskId, TaskId, VisionPreset,
};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::rc::Rc;

use super::sim::{PresetArg, SceneArgs};

/// Arguments of `gcda run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Task (`banana`, `pick-coin`, `move-bowl`).
    #[arg(long)]
    pub task: TaskId,
    /// Run directories of `gcda train`, one per subtask (repeat the flag for several subtasks).
    #[arg(long, required = true)]
    pub models: Vec<PathBuf>,
    /// Run on the built-in simulator (the only robot this build drives from the CLI; a real robot
    /// connects through `gcda serve`).
    #[arg(long)]
    pub sim: bool,
    /// Seed of the first trial's scene (trial i uses a seed derived from it).
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    /// Number of trials (at least 1).
    #[arg(long, default_value_t = 1, value_parser = super::parse_count)]
    pub trials: usize,
    /// Camera preset of the simulator.
    #[arg(long, value_enum, default_value_t = PresetArg::Sim)]
    pub preset: PresetArg,
    /// Write the trial results as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write every tick of every trial (gaze, action type, latch, plans, predicted goal, command,
    /// safety events, status, the hand and its target) as `trial_NNN.json` and a plot of the
    /// hand's approach as `trial_NNN.svg` into this directory, for failure analysis.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Record the rollouts as a LeRobot v3.0 dataset here (one episode per subtask per trial:
    /// global image, fovea at the predicted gaze, state, action, ATC action type), to view with
    /// `gcda dataset view` or compare with the demonstrations. Appends to an existing recording.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Write the trials as a Rerun recording here (`rerun FILE` opens it): both camera images with
    /// the predicted gaze, the target and the foveated window, the fovea, the hands, the predicted
    /// goal and plans in 3D, the ATC's action type and latch, safety events. Needs a build with
    /// the `rerun` feature (`cargo build --release -p gcda_cli --features rerun`).
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Give up on a subtask after this many ticks (5 Hz; at least 1).
    #[arg(long, default_value_t = ControllerConfig::for_preset(VisionPreset::SIM).max_steps, value_parser = super::parse_count)]
    pub max_steps: usize,
    /// Diagnostic: replace the gaze predictor by the simulator's eye tracker fixating the task's
    /// target (where the subtask's operator looks: the coin, the grasp point, the neck, the
    /// flap), to tell gaze failures from action-network failures. Scores
    /// measured this way are not the method's.
    #[arg(long)]
    pub oracle_gaze: bool,
    /// How the controller treats the networks' output.
    #[command(flatten)]
    pub controller: ControllerArgs,
    /// The simulator's backdrop, object and gripper (as `gcda sim collect`'s; evaluate with the
    /// gripper the demonstrations were recorded with).
    #[command(flatten)]
    pub scene: SceneArgs,
}

/// Switches of the controller that departs from the networks' raw output (`gcda run`, `gcda
/// serve`); the defaults are the paper's.
#[derive(Debug, Clone, Copy, Args)]
pub struct ControllerArgs {
    /// What the arm that the subtask's Table I row does not name as effective does: `follow`
    /// executes the networks' output for both arms (the paper), `hold` keeps it where the subtask
    /// found it (`gcda_runtime::IdleArm`).
    #[arg(long, default_value_t = IdleArm::default())]
    pub idle_arm: IdleArm,
    /// Send the effective arm's gripper fully closed once its command reaches this value (above
    /// 0, at most 1; `gcda_runtime::ControllerConfig::close_at`). Unset: the command as the
    /// networks give it (the paper).
    #[arg(long, value_parser = parse_close_at, allow_negative_numbers = true)]
    pub close_at: Option<f32>,
    /// Consecutive ATC outputs that switch global <-> local (`gcda_runtime::ActionTypeLatch`).
    /// Default 1: the first differing output switches and latches (the paper).
    #[arg(long, default_value_t = 1, value_parser = super::parse_count)]
    pub atc_frames: usize,
}

fn parse_close_at(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|e| format!("not a number: {e}"))?;
    if v > 0.0 && v <= 1.0 {
        Ok(v)
    } else {
        Err(format!("{v}: must lie in (0, 1] (0 open, 1 closed)"))
    }
}

impl Default for ControllerArgs {
    /// The paper's controller.
    fn default() -> Self {
        Self {
            idle_arm: IdleArm::default(),
            close_at: None,
            atc_frames: 1,
        }
    }
}

impl ControllerArgs {
    /// Refuses a switch that would act on none of `subtasks`: `--close-at` and `--idle-arm hold`
    /// act on the effective arm of Table I (and the other one), so where no learned subtask names
    /// one (Move: both arms act) they would change nothing while the command line says they did.
    pub fn check(&self, subtasks: &[SubtaskId]) -> anyhow::Result<()> {
        let armed = subtasks
            .iter()
            .any(|s| !s.spec().is_hand_crafted() && s.spec().effective_arm.is_some());
        if armed {
            return Ok(());
        }
        let names: Vec<&str> = subtasks.iter().map(|s| s.name()).collect();
        if self.close_at.is_some() {
            bail!(
                "--close-at: none of the subtasks run here ({}) names an effective arm (Table I), so \
                 there is no gripper it could close",
                names.join(", ")
            );
        }
        if self.idle_arm != IdleArm::default() {
            bail!(
                "--idle-arm {}: none of the subtasks run here ({}) names an effective arm (Table I), \
                 so no arm is idle",
                self.idle_arm,
                names.join(", ")
            );
        }
        Ok(())
    }

    /// The controller configuration at `preset` with these switches.
    pub fn config(&self, preset: VisionPreset) -> ControllerConfig {
        ControllerConfig {
            idle_arm: self.idle_arm,
            close_at: self.close_at,
            atc_frames: self.atc_frames,
            ..ControllerConfig::for_preset(preset)
        }
    }
}

/// What [`closed_loop_trials`] runs and writes besides its result.
#[derive(Debug, Clone, Copy)]
pub struct TrialOptions<'a> {
    /// Camera preset of the simulator.
    pub preset: VisionPreset,
    /// Seed of the first trial's scene.
    pub seed: u64,
    /// Number of trials.
    pub trials: usize,
    /// Show a progress bar.
    pub progress: bool,
    /// Directory for per-trial tick traces (`trial_NNN.json`).
    pub trace: Option<&'a std::path::Path>,
    /// Dataset directory to record the rollouts into.
    pub record: Option<&'a std::path::Path>,
    /// Rerun recording to write ([`super::rrd`]).
    pub rrd: Option<&'a std::path::Path>,
    /// Ticks after which a subtask times out.
    pub max_steps: usize,
    /// Gaze from the simulator's eye tracker on the target instead of the gaze predictor
    /// ([`super::oracle`]).
    pub oracle_gaze: bool,
    /// The controller's switches.
    pub controller: ControllerArgs,
    /// Backdrop, object and gripper of the simulated scenes.
    pub scene: SceneArgs,
}

/// One subtask of one trial.
#[derive(Debug, Clone, Serialize)]
pub struct SubtaskScore {
    /// The subtask.
    pub subtask: SubtaskId,
    /// The simulator's score (0 / 0.5 / 1).
    pub score: f32,
    /// How the controller ended it.
    pub status: Status,
    /// Ticks at 5 Hz.
    pub ticks: usize,
    /// The robot's state when the subtask ended.
    pub final_state: gcda_types::BimanualState,
}

/// One closed-loop trial.
#[derive(Debug, Clone, Serialize)]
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

/// The simulator shared between the control loop and the scorer; keeps the observations when
/// the rollout is recorded.
struct Shared {
    sim: Rc<RefCell<SimRobot>>,
    log: Option<Vec<Observation>>,
    /// Per observation: the state, the task's target point and its projection into both eyes
    /// (for the trace plot).
    seen: Vec<Seen>,
    /// `--oracle-gaze`: the synthetic operator and where its gaze goes for the controller.
    oracle: Option<(gcda_sim::gaze::EyeTracker, GazeSlot)>,
    /// The subtask running now (advanced by the loop's `on_subtask_end`), whose operator's look
    /// point is the target.
    current: Rc<std::cell::Cell<Option<SubtaskId>>>,
}

/// What the trace keeps of one observation.
pub type Seen = (
    gcda_types::BimanualState,
    Option<[f32; 3]>,
    Option<gcda_types::Gaze>,
);

/// Where the operator of `subtask` looks, from the simulator's scene (for failure analysis and
/// `--oracle-gaze` only; the policy never sees it): [`gcda_sim::look_point`].
fn target_point(subtask: Option<SubtaskId>, world: &gcda_sim::World) -> Option<[f32; 3]> {
    gcda_sim::look_point(subtask?, world).map(|p| p.to_array())
}

impl Robot for Shared {
    fn observe(&mut self) -> Result<Observation, RobotError> {
        let obs = self.sim.borrow_mut().observe()?;
        let world = &self.sim.borrow().world;
        let target = target_point(self.current.get(), world);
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
    fn command(&mut self, command: &Command) -> Result<(), RobotError> {
        self.sim.borrow_mut().command(command)
    }
}

/// Runs `trials` closed-loop trials of the subtasks `provider` holds, in `task`'s order.
pub fn closed_loop_trials(
    task: TaskId,
    provider: &mut TrainedProvider,
    options: &TrialOptions<'_>,
) -> anyhow::Result<Vec<Trial>> {
    let TrialOptions {
        preset,
        seed,
        trials,
        progress,
        trace,
        record,
        rrd,
        max_steps,
        oracle_gaze,
        controller,
        scene,
    } = *options;
    let subtasks = consecutive_subtasks(task, &provider.subtasks())?;
    controller.check(&subtasks)?;
    scene.check(task)?;
    let mut cfg = CollectConfig::new(preset);
    scene.apply(&mut cfg);
    let mut rrd = rrd.map(|path| RrdWriter::create(path, preset)).transpose()?;
    let mut writer = match record {
        Some(dir) => Some(
            DatasetWriter::create_or_append(
                dir,
                DatasetConfig {
                    collection: super::sim::collection_settings(&cfg, "gcda run --record"),
                    ..DatasetConfig::from_preset(preset, ImageKind::Global, true)
                },
                WriterOptions::default(),
            )
            .with_context(|| format!("opening {} to record the rollouts", dir.display()))?,
        ),
        None => None,
    };
    if let Some(dir) = trace {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let Some(&first) = subtasks.first() else {
        bail!("none of the runs is a subtask of task `{}`", task.name());
    };
    let learned = subtasks.iter().filter(|s| !s.spec().is_hand_crafted()).count();
    // Several banana subtasks run in one world: the simulator's model changes between them as in
    // its consecutive expert run (`gcda_sim::tasks::consecutive`).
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
    let mut out = Vec::with_capacity(trials);
    let mut successes = 0;
    for i in 0..trials {
        let s = gcda_sim::collect::episode_seed(seed, i);
        let world = gcda_sim::start_world(task, first, s, &cfg)
            .with_context(|| format!("setting up trial {i} (seed {s})"))?;
        let sim = Rc::new(RefCell::new(SimRobot::new(world)));
        let slot = GazeSlot::default();
        // The tracker's first sample fixates the target and draws its first offset.
        let oracle = oracle_gaze.then(|| {
            (
                gcda_sim::gaze::EyeTracker::new(cfg.eye, s ^ 0x0_7ac1e),
                Rc::clone(&slot),
            )
        });
        let current = Rc::new(std::cell::Cell::new(Some(first)));
        let mut robot = Shared {
            sim: Rc::clone(&sim),
            log: (writer.is_some() || rrd.is_some()).then(Vec::new),
            seen: Vec::new(),
            oracle,
            current: Rc::clone(&current),
        };
        let config = ControllerConfig {
            max_steps,
            ..controller.config(preset)
        };
        let mut controller = TaskController::with_subtasks(subtasks.clone(), config, PushConfig::default());
        let mut clock = ManualClock::default();
        let _ = clock.now();
        let mut scores = vec![];
        let mut oracle_provider;
        let policies: &mut dyn PolicyProvider = if oracle_gaze {
            oracle_provider = OracleGazeProvider::new(provider, slot);
            &mut oracle_provider
        } else {
            provider
        };
        let run = run_task(&mut robot, &mut clock, &mut controller, policies, &mut |r| {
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
        });
        let safety_events = run
            .ticks
            .iter()
            .map(|t| t.loop_events.len() + t.report.as_ref().map_or(0, |r| r.safety_events.len()))
            .sum();
        if scores.last().is_some_and(|s| s.score > 0.5) && scores.len() == learned {
            successes += 1;
        }
        let log = robot.log.take().unwrap_or_default();
        if let Some(writer) = writer.as_mut() {
            // The state after the last command: the goal frame of the last subtask.
            let after = sim.borrow_mut().observe().ok();
            for ep in rollout_episodes(task, &preset, s, &log, &run.ticks, after.as_ref()) {
                writer
                    .append_episode(&ep)
                    .with_context(|| format!("recording trial {i} (seed {s})"))?;
            }
        }
        if let Some(rrd) = rrd.as_mut() {
            rrd.trial(&TrialLog {
                trial: i,
                seed: s,
                observations: &log,
                seen: &robot.seen,
                ticks: &run.ticks,
            })
            .with_context(|| format!("logging trial {i} (seed {s}) to the Rerun recording"))?;
        }
        let points = trace_points(&robot.seen, &run.ticks);
        let errors: Vec<f32> = points.iter().filter_map(|p| p.gaze_error_px).collect();
        let gaze_error_px = (!errors.is_empty()).then(|| errors.iter().sum::<f32>() / errors.len() as f32);
        if let Some(dir) = trace {
            let file = dir.join(format!("trial_{i:03}.json"));
            let json = serde_json::json!({
                "seed": s, "subtasks": &scores, "points": &points, "ticks": &run.ticks,
            });
            std::fs::write(&file, serde_json::to_vec_pretty(&json)?)
                .with_context(|| format!("writing {}", file.display()))?;
            let svg = dir.join(format!("trial_{i:03}.svg"));
            let result: Vec<String> = scores
                .iter()
                .map(|x| format!("{} {:.1}", x.subtask.name(), x.score))
                .collect();
            let title = format!("trial {i} (seed {s}): {}", result.join(", "));
            write_trace_svg(
                &svg,
                &title,
                &points,
                ControllerConfig::for_preset(preset).gripper_closed_threshold,
            )
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", svg.display()))?;
        }
        bar.inc(1);
        bar.set_message(format!("{successes}/{} succeeded", i + 1));
        out.push(Trial {
            seed: s,
            subtasks: scores,
            fault: run.robot_fault,
            safety_events,
            gaze_error_px,
        });
    }
    bar.finish_and_clear();
    if let Some(w) = writer {
        w.finish().context("finishing the rollout recording")?;
    }
    if let Some(r) = rrd {
        r.finish()?;
    }
    Ok(out)
}

/// The subtasks a run executes for the trained `have`, in `task`'s order: from the first trained
/// one to the last, the hand-crafted ones between them included (Push*). A learned subtask
/// between them without a model is an error: the subtasks run one after another in one world.
fn consecutive_subtasks(task: TaskId, have: &[SubtaskId]) -> anyhow::Result<Vec<SubtaskId>> {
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
        bail!(
            "the runs cover {} to {} of task `{}` but not {}: subtasks run one after another in one \
             world, so every learned subtask between the first and the last needs a `--models` run \
             (or evaluate them one at a time)",
            all[a].name(),
            all[b].name(),
            task.name(),
            missing.join(", ")
        );
    }
    Ok(run)
}

/// The plotted facts of each tick: the effective arm's hand, gripper, target, predicted goal and
/// the predicted gaze's distance from the target's projection.
fn trace_points(seen: &[Seen], ticks: &[gcda_runtime::TaskTick]) -> Vec<TracePoint> {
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

/// A markdown table of the trials: per subtask the mean score and the success rate with its 95 %
/// Wilson score interval.
pub fn score_table(task: TaskId, trials: &[Trial]) -> String {
    let mut md = String::from(
        "| subtask | trials | mean score | success (score > 0.5) | 95 % interval |\n|---|---|---|---|---|\n",
    );
    for sub in task.spec().subtasks {
        let s: Vec<f32> = trials
            .iter()
            .filter_map(|t| t.subtasks.iter().find(|x| x.subtask == *sub).map(|x| x.score))
            .collect();
        if s.is_empty() {
            continue;
        }
        let mean = s.iter().sum::<f32>() / s.len() as f32;
        let ok = s.iter().filter(|&&v| v > 0.5).count();
        let [lo, hi] = wilson_interval(ok, s.len());
        md.push_str(&format!(
            "| {} | {} | {mean:.3} | {ok}/{} ({:.0}%) | {:.0}-{:.0}% |\n",
            sub.name(),
            s.len(),
            s.len(),
            100.0 * ok as f32 / s.len() as f32,
            100.0 * lo,
            100.0 * hi
        ));
    }
    md
}

/// The 95 % Wilson score interval of a success rate `k / n` (fractions; `[0, 1]` for `n = 0`):
/// unlike the normal approximation it stays inside [0, 1] and is not empty at 0/n or n/n, which
/// closed-loop trials often score.
pub fn wilson_interval(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (z, n, p) = (1.959_964, n as f64, k as f64 / n as f64);
    let d = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / d;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / d;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// One line on the gaze the trials used: the mean over trials of each trial's mean distance from
/// the target's projection, in raw pixels and as a share of the raw width (`None` without targets).
pub fn gaze_error_line(trials: &[Trial], preset: &VisionPreset) -> Option<String> {
    let e: Vec<f32> = trials.iter().filter_map(|t| t.gaze_error_px).collect();
    if e.is_empty() {
        return None;
    }
    let mean = e.iter().sum::<f32>() / e.len() as f32;
    let worst = e.iter().copied().fold(0.0, f32::max);
    Some(format!(
        "gaze used in the trials vs the target's projection: mean {mean:.1} px ({:.2}% of the width), worst trial {worst:.1} px, {} trials",
        100.0 * mean / preset.raw.width as f32,
        e.len()
    ))
}

/// Runs `gcda run`.
pub fn run(args: &RunArgs) -> anyhow::Result<ExitCode> {
    if !args.sim {
        bail!("`gcda run` drives the built-in simulator (--sim); a real robot connects to `gcda serve`");
    }
    args.scene.check(args.task)?;
    if let Some(path) = &args.rrd {
        super::rrd::check_available(path)?;
    }
    // Where the results go is checked before the trials run, not after.
    if let Some(dir) = args
        .json
        .as_deref()
        .and_then(Path::parent)
        .filter(|d| !d.as_os_str().is_empty())
    {
        std::fs::create_dir_all(dir).with_context(|| format!("--json: creating {}", dir.display()))?;
    }
    let device = gcda_nn::cpu_device();
    let mut provider = TrainedProvider::load_for(&args.models, &args.preset.preset(), &device)
        .context("loading the trained models")?;
    let trials = closed_loop_trials(
        args.task,
        &mut provider,
        &TrialOptions {
            preset: args.preset.preset(),
            seed: args.seed,
            trials: args.trials,
            progress: true,
            trace: args.trace.as_deref(),
            record: args.record.as_deref(),
            rrd: args.rrd.as_deref(),
            max_steps: args.max_steps,
            oracle_gaze: args.oracle_gaze,
            controller: args.controller,
            scene: args.scene,
        },
    )?;
    for t in &trials {
        let parts: Vec<String> = t
            .subtasks
            .iter()
            .map(|s| {
                format!(
                    "{} {:.1} ({} ticks, {:?})",
                    s.subtask.name(),
                    s.score,
                    s.ticks,
                    s.status
                )
            })
            .collect();
        println!(
            "seed {}: {}{}",
            t.seed,
            parts.join(", "),
            t.fault
                .as_ref()
                .map(|f| format!(" — fault: {f}"))
                .unwrap_or_default()
        );
    }
    println!("\n{}", score_table(args.task, &trials));
    if trials.iter().any(|t| t.subtasks.len() > 1) {
        let scores: Vec<Vec<(SubtaskId, f32)>> = trials
            .iter()
            .map(|t| t.subtasks.iter().map(|s| (s.subtask, s.score)).collect())
            .collect();
        println!(
            "consecutive (paper, Fig. 13: Independent over the trials a subtask was executed in, Dependent over all):\n{}",
            gcda_types::consecutive::markdown_table(args.task, &scores)
        );
    }
    if let Some(line) = gaze_error_line(&trials, &args.preset.preset()) {
        println!("{line}{}", if args.oracle_gaze { " (oracle gaze)" } else { "" });
    }
    if let Some(dir) = &args.record {
        println!(
            "rollouts recorded in {} (`gcda dataset view {}`)",
            dir.display(),
            dir.display()
        );
    }
    if let Some(path) = &args.rrd {
        println!(
            "Rerun recording written to {} (`rerun {}`)",
            path.display(),
            path.display()
        );
    }
    if let Some(path) = &args.json {
        let json = serde_json::to_vec_pretty(&trials)?;
        gcda_nn::checkpoint::write_atomic(path, &json)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use SubtaskId::*;

    #[test]
    fn gripper_and_idle_arm_switches_are_refused_where_no_subtask_names_an_effective_arm() {
        let close = ControllerArgs {
            close_at: Some(0.7),
            ..ControllerArgs::default()
        };
        let hold = ControllerArgs {
            idle_arm: IdleArm::Hold,
            ..ControllerArgs::default()
        };
        for args in [close, hold] {
            let err = args.check(&[Move]).unwrap_err().to_string();
            assert!(err.contains("move") && err.contains("effective arm"), "{err}");
            args.check(&[GraspNeck]).unwrap();
            args.check(&[PeelNeck, Move]).unwrap();
        }
        ControllerArgs::default().check(&[Move]).unwrap();
    }

    #[test]
    fn wilson_intervals_match_the_textbook_values() {
        let r = |k, n| wilson_interval(k, n).map(|v| (v * 1000.0).round() / 1000.0);
        assert_eq!(r(15, 20), [0.531, 0.888]);
        assert_eq!(r(0, 20), [0.0, 0.161]);
        assert_eq!(r(20, 20), [0.839, 1.0]);
        assert_eq!(wilson_interval(0, 0), [0.0, 1.0]);
    }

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
        assert!(
            consecutive_subtasks(TaskId::PickCoin, &[GraspNeck])
                .unwrap()
                .is_empty()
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
