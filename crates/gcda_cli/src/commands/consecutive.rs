//! `gcda sim consecutive`: the scripted experts peel whole bananas, every subtask in one world
//! from the state the previous one left (`gcda_sim::tasks::consecutive`, the paper's
//! "Consecutive banana peeling"), scored as the paper's Fig. 13 (Independent / Dependent) and
//! Table VI (success rates). The bench's upper bound for `gcda run --task banana`, and the check
//! that its consecutive start states are physically consistent.

use super::sim_args::{PresetArg, SceneArgs};
use anyhow::Context;
use clap::Args;
use gcda_sim::CollectConfig;
use gcda_sim::tasks::consecutive::{SubtaskOutcome, run_experts};
use gcda_types::{RgbImage, SubtaskId, TaskId};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `gcda sim consecutive`.
#[derive(Debug, Args)]
pub struct ConsecutiveArgs {
    /// Number of bananas (trials; at least 1).
    #[arg(long, default_value_t = 20, value_parser = super::parse_count)]
    pub episodes: usize,
    /// Seed of the first trial (trial i uses a seed derived from it).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Camera preset (for the pictures).
    #[arg(long, value_enum, default_value_t = PresetArg::Sim)]
    pub preset: PresetArg,
    /// Write `report.md`, `trials.json` and, for the first `--pictures` trials, a picture of the
    /// left camera (half size) at the end of every subtask (`trial_NNN.png`, five per row) here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Trials to draw pictures of (needs `--out`; 0: none).
    #[arg(long, default_value_t = 1, requires = "out")]
    pub pictures: usize,
    /// Backdrop, object and gripper.
    #[command(flatten)]
    pub scene: SceneArgs,
}

/// One consecutive trial.
#[derive(Debug, Clone, Serialize)]
pub struct ConsecutiveTrial {
    /// Its seed.
    pub seed: u64,
    /// Each subtask, in order.
    pub subtasks: Vec<SubtaskOutcome>,
}

impl ConsecutiveTrial {
    /// (subtask, score) of the scored subtasks, in order.
    pub fn scores(&self) -> Vec<(SubtaskId, f32)> {
        self.subtasks
            .iter()
            .filter_map(|o| Some((o.subtask, o.score?)))
            .collect()
    }
}

/// Runs `gcda sim consecutive`.
pub fn run(args: &ConsecutiveArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = CollectConfig::new(args.preset.preset());
    args.scene.check(gcda_types::TaskId::Banana)?;
    args.scene.apply(&mut cfg);
    if let Some(dir) = &args.out {
        super::check_output_not_in_dataset("--out", dir)?;
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let bar = ProgressBar::new(args.episodes as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} bananas, {elapsed} elapsed, eta {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_prefix("consecutive banana");
    let mut trials = Vec::with_capacity(args.episodes);
    let mut pictures = Vec::new();
    for i in 0..args.episodes {
        let seed = gcda_sim::collect::episode_seed(args.seed, i);
        let draw = args.out.is_some() && i < args.pictures;
        let mut frames: Vec<RgbImage> = Vec::new();
        let subtasks = run_experts(seed, &cfg.task, |_, world| {
            if draw {
                // Half size: ten tiles of the raw left image per trial.
                let left = gcda_sim::render::render_raw(&world.physics, &world.rig, &cfg.render).left;
                frames.push(left.resize_area(left.width / 2, left.height / 2));
            }
        })
        .with_context(|| format!("consecutive trial {i} (seed {seed})"))?;
        if let (true, Some(dir)) = (draw, &args.out) {
            let file = dir.join(format!("trial_{i:03}.png"));
            let png = gcda_data::encode_png(&gcda_sim::render::grid(&frames, 5), Default::default())?;
            gcda_train::rundir::write_atomic(&file, &png)?;
            pictures.push(file);
        }
        let trial = ConsecutiveTrial { seed, subtasks };
        let full = trial.scores().iter().all(|(_, s)| *s > 0.5);
        bar.println(trial_line(i, &trial));
        trials.push(trial);
        bar.inc(1);
        let done = trials
            .iter()
            .filter(|t| t.scores().iter().all(|(_, s)| *s > 0.5))
            .count();
        bar.set_message(format!(
            "{done}/{} peeled whole{}",
            i + 1,
            if full { " (last: yes)" } else { "" }
        ));
    }
    bar.finish_and_clear();
    let scores: Vec<Vec<(SubtaskId, f32)>> = trials.iter().map(ConsecutiveTrial::scores).collect();
    let table = gcda_types::consecutive::markdown_table(TaskId::Banana, &scores);
    println!("\n{table}");
    if let Some(dir) = &args.out {
        let mut md = String::from("# Consecutive banana peeling, scripted experts\n\n");
        let _ = writeln!(
            md,
            "`gcda sim consecutive --episodes {} --seed {} --preset {:?}`: every subtask in one world, \
             each from the state the previous one left (see `gcda_sim::tasks::consecutive`). \
             Independent averages over the trials a subtask was executed in, Dependent over all \
             (paper, Fig. 13).\n",
            args.episodes, args.seed, args.preset
        );
        md.push_str(&table);
        md.push_str("\n## Trials\n\n");
        for (i, t) in trials.iter().enumerate() {
            let _ = writeln!(md, "- {}", trial_line(i, t));
        }
        if !pictures.is_empty() {
            md.push_str("\n## Pictures (left camera at the end of each subtask, in order)\n\n");
            for p in &pictures {
                let name = p.file_name().and_then(|n| n.to_str()).unwrap_or_default();
                let _ = writeln!(md, "![{name}]({name})\n");
            }
        }
        let report = dir.join("report.md");
        gcda_train::rundir::write_atomic(&report, md.as_bytes())?;
        gcda_train::rundir::write_atomic(&dir.join("trials.json"), &serde_json::to_vec_pretty(&trials)?)?;
        println!("report: {}", report.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// One line per trial: each subtask's score and ticks.
fn trial_line(i: usize, t: &ConsecutiveTrial) -> String {
    let parts: Vec<String> = t
        .subtasks
        .iter()
        .map(|o| match o.score {
            Some(s) => format!("{} {s:.1} ({}t)", o.subtask.name(), o.ticks),
            None => format!("{} ({}t)", o.subtask.name(), o.ticks),
        })
        .collect();
    format!("trial {i} (seed {}): {}", t.seed, parts.join(", "))
}
