//! `gcda run --sim`: Algorithm 1 with trained networks on the built-in simulator, scored by the
//! simulator's scorer (the paper's appendix criteria), one line per trial and a score table.

use super::rrd::RrdWriter;
use anyhow::{Context, bail};
use clap::Args;
use gcda_eval::{NoObserver, Trial, TrialObserver, gaze_error_line, score_table};
use gcda_policy::deploy::TrainedProvider;
use gcda_runtime::{ControllerConfig, IdleArm};
use gcda_sim::CollectConfig;
use gcda_types::{SubtaskId, TaskId, VisionPreset};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::sim_args::{PresetArg, SceneArgs};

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
    /// Give up on a subtask after this many ticks (5 Hz; 1 to 100,000).
    #[arg(long, default_value_t = ControllerConfig::for_preset(VisionPreset::SIM).max_steps, value_parser = super::count_at_most(super::MAX_STEPS_LIMIT))]
    pub max_steps: usize,
    /// Diagnostic: replace the gaze predictor by the simulator's eye tracker fixating the task's
    /// target (where the subtask's operator looks: the coin, the grasp point, the neck, the
    /// flap), to tell gaze failures from action-network failures. Scores
    /// measured this way are not the method's.
    #[arg(long)]
    pub oracle_gaze: bool,
    /// Diagnostic: start every trial where the simulated operator's own global motion ends (its
    /// approach to 3.5-7 cm above the target and within 6 mm of it per axis), so the learned
    /// networks take over with the hand already in the fovea.
    /// Measures the local action apart from the global network's plan (PickCoin and GraspNeck,
    /// whose operators then correct in closed loop). Use it with `--atc-frames 1`, so the ATC's
    /// first local frame hands over. Scores measured this way are not the method's.
    #[arg(long)]
    pub expert_global: bool,
    /// Diagnostic, with `--oracle-gaze`: the eye tracker without its fixation offset and jitter,
    /// so the gaze is the target's own projection and the fovea is centred on it (what a
    /// predictor of the operator's mean fixation would give). The networks were trained on foveae
    /// centred on the recorded, offset gaze.
    #[arg(long, requires = "oracle_gaze")]
    pub exact_gaze: bool,
    /// End a subtask as soon as the simulator's scorer counts it a success, as the paper's
    /// operator ended each trial once it had succeeded (the same for every method). Default: each
    /// subtask ends as Algorithm 1 ends it (trajectory end, gripper closed, NSC, time-out).
    #[arg(long)]
    pub success_detector: bool,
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
    /// Default 1: the first differing output switches and latches (the paper); at most 100
    /// (20 s of ticks, longer than any subtask's reactive phase).
    #[arg(long, default_value_t = 1, value_parser = super::count_at_most(100))]
    pub atc_frames: usize,
}

fn parse_close_at(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|e| format!("not a number: {e}"))?;
    if v > 0.0 && v <= 1.0 {
        Ok(v)
    } else {
        Err(format!(
            "{}: must lie in (0, 1] (0 open, 1 closed)",
            super::shown(v.into())
        ))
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
    /// Directory for per-trial tick traces (`trial_NNN.json`) and approach plots.
    pub trace: Option<&'a Path>,
    /// Dataset directory to record the rollouts into.
    pub record: Option<&'a Path>,
    /// Rerun recording to write ([`super::rrd`]).
    pub rrd: Option<&'a Path>,
    /// Ticks after which a subtask times out.
    pub max_steps: usize,
    /// Gaze from the simulator's eye tracker on the target instead of the gaze predictor
    /// ([`gcda_eval::oracle`]).
    pub oracle_gaze: bool,
    /// Start each trial where the operator's global motion ends
    /// ([`gcda_eval::TrialOptions::expert_global`]).
    pub expert_global: bool,
    /// The oracle's eye tracker without noise ([`gcda_sim::gaze::EyeTrackerConfig::exact`]).
    pub exact_gaze: bool,
    /// End a subtask once the simulator's scorer counts it a success
    /// ([`gcda_eval::TrialOptions::success_detector`]).
    pub success_detector: bool,
    /// The controller's switches.
    pub controller: ControllerArgs,
    /// Backdrop, object and gripper of the simulated scenes.
    pub scene: SceneArgs,
}

/// Runs `options.trials` closed-loop trials of the subtasks `provider` holds, in `task`'s order
/// ([`gcda_eval::closed_loop_trials`] with the command line's switches), writing the Rerun
/// recording if asked.
pub fn closed_loop_trials(
    task: TaskId,
    provider: &mut TrainedProvider,
    options: &TrialOptions<'_>,
) -> anyhow::Result<Vec<Trial>> {
    let trained = provider.subtasks();
    let subtasks = gcda_eval::consecutive_subtasks(task, &trained)?;
    options.controller.check(&subtasks)?;
    options.scene.check(task)?;
    let mut scene = CollectConfig::new(options.preset);
    options.scene.apply(&mut scene);
    if options.exact_gaze {
        scene.eye = gcda_sim::gaze::EyeTrackerConfig::exact();
    }
    let mut rrd = options
        .rrd
        .map(|path| RrdWriter::create(path, options.preset))
        .transpose()?;
    let mut none = NoObserver;
    let observer: &mut dyn TrialObserver = match rrd.as_mut() {
        Some(r) => r,
        None => &mut none,
    };
    let trials = gcda_eval::closed_loop_trials(
        task,
        &trained,
        provider,
        &gcda_eval::TrialOptions {
            seed: options.seed,
            start: 0,
            trials: options.trials,
            progress: options.progress,
            trace: options.trace,
            record: options.record,
            oracle_gaze: options.oracle_gaze,
            expert_global: options.expert_global,
            success_detector: options.success_detector,
            controller: ControllerConfig {
                max_steps: options.max_steps,
                ..options.controller.config(options.preset)
            },
            scene: &scene,
        },
        observer,
    )?;
    if let Some(r) = rrd {
        r.finish()?;
    }
    Ok(trials)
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
    use super::OutputKind::{Dir, File};
    for (option, out, kind) in [
        ("--json", &args.json, File),
        ("--trace", &args.trace, Dir),
        ("--record", &args.record, Dir),
        ("--rrd", &args.rrd, File),
    ] {
        if let Some(out) = out {
            super::check_output_outside(option, out, "--models", &args.models)?;
            super::check_output_path(option, out, kind)?;
        }
    }
    let device = gcda_nn::cpu_device();
    let mut provider = TrainedProvider::load_for(&args.models, &args.preset.preset(), &device)
        .context("loading the trained models")?;
    if let Some(dir) = args
        .json
        .as_deref()
        .and_then(Path::parent)
        .filter(|d| !d.as_os_str().is_empty())
    {
        std::fs::create_dir_all(dir).with_context(|| format!("--json: creating {}", dir.display()))?;
    }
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
            expert_global: args.expert_global,
            exact_gaze: args.exact_gaze,
            success_detector: args.success_detector,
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
}
