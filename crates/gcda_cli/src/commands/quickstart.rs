//! `gcda quickstart`: the main job on the built-in simulator, end to end.
//!
//! Collect a PickCoin (G->L) dataset with the scripted expert, validate it, draw a contact sheet and
//! a scene picture, replay a demonstration open-loop both ways (the drift the paper's
//! trajectory-based global action avoids), train every network PickCoin needs at the `sim` preset
//! (gaze, global, local, ATC), run closed-loop trials of Algorithm 1 with them, and write
//! `report.md` with the score table. Every stage resumes: run it again after a kill.

use crate::commands::run::{TrialOptions, closed_loop_trials, gaze_error_line, score_table};
use crate::commands::sim::{ReplayMode, collect, render_scene, replay};
use anyhow::Context;
use clap::Args;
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

/// Arguments of `gcda quickstart`.
#[derive(Debug, Args)]
pub struct QuickstartArgs {
    /// Run directory (dataset, pictures, report).
    #[arg(long, default_value = "runs/quickstart")]
    pub out: PathBuf,
    /// PickCoin demonstrations to collect. The defaults (80 demonstrations, 4 epochs) keep the
    /// quickstart within 15 minutes on a 2-core CPU (docs/benchmarks.md); `--episodes 120
    /// --epochs 12` is the fuller run.
    #[arg(long, default_value_t = 80)]
    pub episodes: usize,
    /// Closed-loop trials (scenes unseen in training).
    #[arg(long, default_value_t = 20)]
    pub trials: usize,
    /// Epochs of the local-action network and the gaze predictor (the ATC gets 1/6, at least 1,
    /// and the global-action network 5/12, at least 1: both reach their best validation figures
    /// early).
    #[arg(long, default_value_t = 4)]
    pub epochs: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Runs the quickstart.
pub fn run(args: &QuickstartArgs) -> anyhow::Result<ExitCode> {
    let t0 = Instant::now();
    let (task, subtask, preset) = (TaskId::PickCoin, SubtaskId::PickCoin, VisionPreset::SIM);
    let data = args.out.join("data");
    let pictures = args.out.join("pictures");
    std::fs::create_dir_all(&pictures).with_context(|| format!("creating {}", pictures.display()))?;

    println!(
        "[1/6] collecting {} {subtask} demonstrations (sim preset) into {}",
        args.episodes,
        data.display()
    );
    let c = collect(
        task,
        subtask,
        args.episodes,
        args.seed,
        &gcda_sim::CollectConfig::new(preset),
        &data,
        true,
    )?;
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
    let mut schedule = Schedule::for_preset(Preset::Sim, subtask);
    schedule.action = args.epochs.max(1);
    schedule.gaze = args.epochs.max(1);
    schedule.classifier = (args.epochs / 6).max(1);
    let global_epochs = (args.epochs * 5 / 12).max(1);
    schedule.global = Some(global_epochs);
    println!(
        "[5/6] training gaze, ATC, global and local networks (sim preset; epochs {}/{}/{}/{}) into {}",
        schedule.gaze,
        schedule.classifier,
        global_epochs,
        schedule.action,
        models.display()
    );
    let t_train = Instant::now();
    let summary = gcda_train::train(&TrainOptions {
        data: data.clone(),
        next_data: None,
        task,
        subtask,
        preset: Preset::Sim,
        method: Method::GcDa,
        out: models.clone(),
        only: None,
        resume: models.join("manifest.json").is_file(),
        seed: args.seed,
        schedule: Some(schedule),
        progress: true,
        stop_after: None,
        goal_statistics: Default::default(),
        trajectory_statistics: Default::default(),
        augment: Default::default(),
    })
    .context("training")?;
    let train_s = t_train.elapsed().as_secs_f64();
    for n in &summary.networks {
        println!("      {:<7} {}", n.name, n.best_val_text(3));
    }

    println!(
        "[6/6] {} closed-loop trials of Algorithm 1 on unseen scenes",
        args.trials
    );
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
            trials: args.trials,
            progress: true,
            trace: Some(&traces),
            record: None,
            rrd: None,
            max_steps: ControllerConfig::for_preset(preset).max_steps,
            oracle_gaze: false,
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
        "Task {task}, subtask {subtask}, preset `{}`, seed {}.\n",
        preset.name, args.seed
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
        "| training (gaze, ATC, global, local) | {train_s:.0} s, see below |"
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
            "The first trial: the hand's offset from the coin per axis (shaded: local actions; dots: the predicted goal), the gripper, and the predicted gaze's distance from the coin's projection.\n\n![trial 0](traces/trial_000.svg)\n"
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
