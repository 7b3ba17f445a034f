//! `gcda quickstart`: the main job on the built-in simulator, end to end.
//!
//! Collect a dataset of one subtask with the scripted expert (GraspBanana by default, PickCoin for
//! the G->L pipeline), validate it, draw a contact sheet and a scene picture, replay a
//! demonstration open-loop both ways (the drift the paper's trajectory-based global action avoids),
//! train every network the subtask needs at the `sim` preset, run closed-loop trials of
//! Algorithm 1 with them on unseen scenes, and write `report.md` with the score table. Every stage
//! resumes: run it again after a kill.

use crate::commands::run::{TrialOptions, closed_loop_trials};
use crate::commands::sim::{ReplayMode, collect, render_scene, replay};
use anyhow::Context;
use clap::{Args, ValueEnum};
use gcda_eval::{gaze_error_line, score_table};
use gcda_policy::Method;
use gcda_policy::deploy::TrainedProvider;
use gcda_policy::method::Preset;
use gcda_runtime::ControllerConfig;
use gcda_train::{Schedule, TrainOptions};
use gcda_types::{SubtaskId, TaskId, VisionPreset};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// The subtask the quickstart learns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum QuickstartSubtask {
    /// GraspBanana (Global): the left hand grasps the banana on the table; gaze predictor and
    /// global-action network. At the defaults its policy succeeds in most unseen scenes.
    GraspBanana,
    /// PickCoin (G->L): the right hand picks a coin; gaze, ATC, global and local networks. Its
    /// policy does not succeed at this budget (from 1,500 demonstrations 5/50: docs/benchmarks.md).
    PickCoin,
}

impl QuickstartSubtask {
    fn ids(self) -> (TaskId, SubtaskId) {
        match self {
            QuickstartSubtask::GraspBanana => (TaskId::Banana, SubtaskId::GraspBanana),
            QuickstartSubtask::PickCoin => (TaskId::PickCoin, SubtaskId::PickCoin),
        }
    }

    /// Demonstrations collected where `--episodes` is not given.
    fn default_episodes(self) -> usize {
        match self {
            QuickstartSubtask::GraspBanana => GRASP_BANANA_EPISODES,
            QuickstartSubtask::PickCoin => 80,
        }
    }

    /// Action-network epochs where `--epochs` is not given.
    fn default_epochs(self) -> usize {
        match self {
            QuickstartSubtask::GraspBanana => GRASP_BANANA_GLOBAL_EPOCHS,
            QuickstartSubtask::PickCoin => 4,
        }
    }

    /// The fovea margin recorded around every crop: GraspBanana trains with the crop-position
    /// shift (`gcda train --crop-shift-px`), which needs it; PickCoin keeps the plain crop its
    /// local network was measured with.
    fn fovea_margin(self) -> u32 {
        match self {
            QuickstartSubtask::GraspBanana => 16,
            QuickstartSubtask::PickCoin => 0,
        }
    }

    /// The training schedule for `epochs` action-network epochs.
    fn schedule(self, epochs: usize) -> Schedule {
        let (_, subtask) = self.ids();
        let mut schedule = Schedule::for_preset(Preset::Sim, subtask);
        let epochs = epochs.max(1);
        match self {
            QuickstartSubtask::GraspBanana => {
                schedule.action = epochs;
                schedule.global = Some(epochs);
                schedule.gaze = epochs;
            }
            QuickstartSubtask::PickCoin => {
                schedule.action = epochs;
                schedule.gaze = epochs;
                schedule.classifier = (epochs / 6).max(1);
                schedule.global = Some((epochs * 5 / 12).max(1));
            }
        }
        schedule
    }
}

/// GraspBanana demonstrations of the default quickstart.
const GRASP_BANANA_EPISODES: usize = 350;
/// GraspBanana global-action epochs of the default quickstart (the gaze predictor gets as many:
/// at half, 3, it is 11 px from the grasp point in closed loop, at 6 within 10, docs/benchmarks.md).
const GRASP_BANANA_GLOBAL_EPOCHS: usize = 6;

/// Arguments of `gcda quickstart`.
#[derive(Debug, Args)]
pub struct QuickstartArgs {
    /// Run directory (dataset, pictures, report).
    #[arg(long, default_value = "runs/quickstart")]
    pub out: PathBuf,
    /// The subtask to learn. The defaults of `--episodes`, `--epochs` and `--trials` keep the
    /// quickstart within 15 minutes on a 2-core CPU (docs/benchmarks.md).
    #[arg(long, value_enum, default_value_t = QuickstartSubtask::GraspBanana)]
    pub subtask: QuickstartSubtask,
    /// The fuller run behind the results table instead of the 15-minute one: 400 demonstrations,
    /// every network at `gcda train`'s schedule for the `sim` preset, 50 trials (GraspBanana's
    /// training alone takes about 14 minutes on a 2-core CPU). `--episodes`, `--epochs` and
    /// `--trials` still override.
    #[arg(long)]
    pub full: bool,
    /// Demonstrations to collect [default: 350 for grasp-banana, 80 for pick-coin; 400 with
    /// --full].
    #[arg(long, value_parser = super::parse_count)]
    pub episodes: Option<usize>,
    /// Closed-loop trials on scenes unseen in training [default: 20; 50 with --full].
    #[arg(long, value_parser = super::parse_count)]
    pub trials: Option<usize>,
    /// Epochs of the action networks [default: 6 for grasp-banana, whose gaze predictor gets
    /// as many; 4 for pick-coin, whose local network and gaze predictor get them, the ATC 1/6 and
    /// the global network 5/12, at least 1 each; with --full, `gcda train`'s schedule].
    #[arg(long, value_parser = super::parse_count)]
    pub epochs: Option<usize>,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Demonstrations of `--full`.
const FULL_EPISODES: usize = 400;
/// Closed-loop trials of `--full`.
const FULL_TRIALS: usize = 50;
/// Closed-loop trials of the default quickstart.
const TRIALS: usize = 20;

impl QuickstartArgs {
    /// Demonstrations to collect.
    fn episodes(&self) -> usize {
        match (self.episodes, self.full) {
            (Some(n), _) => n,
            (None, true) => FULL_EPISODES,
            (None, false) => self.subtask.default_episodes(),
        }
    }

    /// Closed-loop trials.
    fn trials(&self) -> usize {
        self.trials
            .unwrap_or(if self.full { FULL_TRIALS } else { TRIALS })
    }

    /// The training schedule.
    fn schedule(&self) -> Schedule {
        match (self.epochs, self.full) {
            (None, true) => Schedule::for_preset(Preset::Sim, self.subtask.ids().1),
            (epochs, _) => self
                .subtask
                .schedule(epochs.unwrap_or(self.subtask.default_epochs())),
        }
    }
}

/// Runs the quickstart.
pub fn run(args: &QuickstartArgs) -> anyhow::Result<ExitCode> {
    let t0 = Instant::now();
    let (task, subtask) = args.subtask.ids();
    let preset = VisionPreset::SIM;
    let episodes = args.episodes();
    let n_trials = args.trials();
    let data = args.out.join("data");
    let pictures = args.out.join("pictures");
    // Before anything is written: a dataset given as --out would gain a pictures/ folder.
    super::check_output_not_in_dataset("--out", &args.out)?;
    std::fs::create_dir_all(&pictures).with_context(|| format!("creating {}", pictures.display()))?;

    println!(
        "[1/6] collecting {episodes} {subtask} demonstrations (sim preset) into {}",
        data.display()
    );
    let mut collect_config = gcda_sim::CollectConfig::new(preset);
    collect_config.fovea_margin = args.subtask.fovea_margin();
    let c = collect(task, subtask, episodes, args.seed, &collect_config, &data, true)?;
    println!(
        "      {} episodes, expert success {:.0}%, mean score {:.3}{}",
        c.total,
        100.0 * c.success_rate(),
        c.mean_score(),
        c.refused_text()
    );

    println!("[2/6] validating the dataset");
    let report = gcda_data::validate(&data)?;
    print!("      {report}");

    println!("[3/6] pictures");
    let mut files = render_scene(task, subtask, args.seed, preset, &Default::default(), &pictures)?;
    let sheet = gcda_data::view(&data, 0, &gcda_data::ViewOptions::default())?;
    let sheet_file = pictures.join("episode_000000.png");
    gcda_data::write_png(&sheet_file, &sheet)?;
    files.push(sheet_file);
    for f in &files {
        println!("      {}", f.display());
    }

    println!("[4/6] replaying episode 0 open loop: recorded states vs recorded actions");
    let states = replay(&data, 0, ReplayMode::States)?;
    let deltas = replay(&data, 0, ReplayMode::Deltas)?;
    println!(
        "      states: {:.1} mm from the goal (score {:.1}); deltas: {:.1} mm (score {:.1})",
        states.goal_error_m * 1e3,
        states.score,
        deltas.goal_error_m * 1e3,
        deltas.score
    );

    let models = args.out.join("train");
    let schedule = args.schedule();
    println!(
        "[5/6] training every network {subtask} needs (sim preset) into {}",
        models.display()
    );
    let t_train = Instant::now();
    let summary = gcda_train::train(&TrainOptions {
        resume: models.join("manifest.json").is_file(),
        seed: args.seed,
        schedule: Some(schedule),
        progress: true,
        // Without a margin there is no crop to shift (and `gcda train` would warn so).
        augment: gcda_train::AugmentConfig {
            crop_shift_px: if args.subtask.fovea_margin() > 0 {
                gcda_train::AugmentConfig::default().crop_shift_px
            } else {
                0.0
            },
            ..Default::default()
        },
        ..TrainOptions::defaults(
            data.clone(),
            task,
            subtask,
            Preset::Sim,
            Method::GcDa,
            models.clone(),
        )
    })
    .context("training")?;
    let train_s = t_train.elapsed().as_secs_f64();
    for n in &summary.networks {
        println!(
            "      {:<7} {} epochs, {}",
            n.name,
            n.state.epochs_done,
            n.best_val_text(3)
        );
    }
    let trained: Vec<&str> = summary.networks.iter().map(|n| n.name.as_str()).collect();

    println!("[6/6] {n_trials} closed-loop trials of Algorithm 1 on unseen scenes");
    let mut provider = TrainedProvider::load(std::slice::from_ref(&models), &gcda_nn::cpu_device())
        .context("loading the trained models")?;
    let t_trials = Instant::now();
    let trial_seed = args.seed.wrapping_add(1_000_003);
    let traces = args.out.join("traces");
    let trials = closed_loop_trials(
        task,
        &mut provider,
        &TrialOptions {
            preset,
            seed: trial_seed,
            trials: n_trials,
            progress: true,
            trace: Some(&traces),
            record: None,
            rrd: None,
            max_steps: ControllerConfig::for_preset(preset).max_steps,
            oracle_gaze: false,
            expert_global: false,
            exact_gaze: false,
            success_detector: false,
            controller: Default::default(),
            scene: Default::default(),
        },
    )?;
    let trials_s = t_trials.elapsed().as_secs_f64();
    let mut table = score_table(task, &trials);
    if let Some(line) = gaze_error_line(&trials, &preset) {
        table.push_str(&format!("\n{line}.\n"));
    }
    print!("{table}");
    let json = serde_json::to_vec_pretty(&trials)?;
    std::fs::write(args.out.join("trials.json"), json).context("writing trials.json")?;

    let mut md = String::new();
    let _ = writeln!(md, "# gcda quickstart\n");
    let _ = writeln!(
        md,
        "Task {task}, subtask {subtask}, preset `{}`, seed {}; gcda {} (commit {}).\n",
        preset.name,
        args.seed,
        env!("CARGO_PKG_VERSION"),
        env!("GCDA_COMMIT")
    );
    let _ = writeln!(md, "| stage | result |\n|---|---|");
    let _ = writeln!(
        md,
        "| demonstrations | {} episodes, {} frames |",
        report.episodes, report.frames
    );
    let _ = writeln!(
        md,
        "| expert success (score > 0.5) | {:.0}% of the {} new episodes |",
        100.0 * c.success_rate(),
        c.new
    );
    let _ = writeln!(
        md,
        "| replay of episode 0, recorded states | {:.1} mm from goal, score {:.1} |",
        states.goal_error_m * 1e3,
        states.score
    );
    let _ = writeln!(
        md,
        "| replay of episode 0, recorded actions | {:.1} mm from goal, score {:.1} |",
        deltas.goal_error_m * 1e3,
        deltas.score
    );
    let _ = writeln!(
        md,
        "| training ({}) | {train_s:.0} s, see below |",
        trained.join(", ")
    );
    let _ = writeln!(
        md,
        "| closed-loop trials | {} trials in {trials_s:.0} s, seeds from {trial_seed} (not in the training data) |\n",
        trials.len()
    );
    let _ = writeln!(
        md,
        "## Closed-loop score (the simulator's scorer, appendix criteria)\n\n{table}"
    );
    let _ = writeln!(md, "## Training (validation split, best epoch)\n");
    let _ = writeln!(md, "| network | epochs | validation metrics |\n|---|---|---|");
    for n in &summary.networks {
        let _ = writeln!(
            md,
            "| {} | {} | {} |",
            n.name,
            n.state.epochs_done,
            n.best_val_text(3)
        );
    }
    let _ = writeln!(
        md,
        "\nCurves: `train/curves/`. Training summary: `train/summary.md`. Trials: `trials.json`; every tick of each trial in `traces/trial_NNN.json`.\n"
    );
    if !trials.is_empty() {
        let _ = writeln!(
            md,
            "The first trial: the hand's offset from the target per axis (shaded: local actions; dots: the predicted goal), the gripper, and the predicted gaze's distance from the target's projection.\n\n![trial 0](traces/trial_000.svg)\n"
        );
    }
    for f in &files {
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let _ = writeln!(md, "![{name}](pictures/{name})\n");
    }
    let report_file = args.out.join("report.md");
    std::fs::write(&report_file, md).with_context(|| format!("writing {}", report_file.display()))?;
    println!(
        "\nrun directory: {}\nreport:        {}\ntook {:.0} s",
        args.out.display(),
        report_file.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::{Cli, Command};
    use clap::Parser;

    fn parse(args: &[&str]) -> Result<QuickstartArgs, clap::Error> {
        let cli = Cli::try_parse_from([&["gcda", "quickstart"], args].concat())?;
        match cli.command {
            Command::Quickstart(a) => Ok(a),
            other => panic!("parsed as {other:?}"),
        }
    }

    #[test]
    fn defaults_are_the_fifteen_minute_grasp_banana_run() {
        let a = parse(&[]).unwrap();
        assert_eq!(a.subtask, QuickstartSubtask::GraspBanana);
        assert_eq!((a.episodes(), a.trials()), (350, 20));
        let s = a.schedule();
        assert_eq!((s.global, s.gaze), (Some(6), 6));
        assert_eq!(a.subtask.fovea_margin(), 16);
    }

    #[test]
    fn full_takes_the_training_schedule_and_fifty_trials() {
        let a = parse(&["--full"]).unwrap();
        assert_eq!((a.episodes(), a.trials()), (FULL_EPISODES, FULL_TRIALS));
        assert_eq!(
            a.schedule(),
            Schedule::for_preset(Preset::Sim, SubtaskId::GraspBanana)
        );
        let a = parse(&["--full", "--episodes", "7", "--epochs", "2", "--trials", "3"]).unwrap();
        assert_eq!((a.episodes(), a.trials()), (7, 3));
        assert_eq!(a.schedule().global, Some(2));
    }

    #[test]
    fn pick_coin_keeps_its_own_defaults() {
        let a = parse(&["--subtask", "pick-coin"]).unwrap();
        assert_eq!(a.episodes(), 80);
        let s = a.schedule();
        assert_eq!((s.action, s.gaze, s.classifier, s.global), (4, 4, 1, Some(1)));
        assert_eq!(a.subtask.fovea_margin(), 0);
    }

    #[test]
    fn counts_of_zero_are_refused() {
        for flag in ["--episodes", "--epochs", "--trials"] {
            let e = parse(&[flag, "0"]).unwrap_err().to_string();
            assert!(e.contains("at least 1"), "{flag}: {e}");
        }
    }
}
