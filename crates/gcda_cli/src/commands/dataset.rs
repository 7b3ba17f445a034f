//! `gcda dataset info|validate|stats|view`: look at a LeRobot v3.0 dataset (gcda's or LeRobot's own).

use anyhow::Context;
use clap::{Args, Subcommand};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `gcda dataset`.
#[derive(Debug, Args)]
pub struct DatasetArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: DatasetCommand,
}

/// `gcda dataset` subcommands.
#[derive(Debug, Subcommand)]
pub enum DatasetCommand {
    /// Summary: fps, totals, features, tasks, subtasks, episodes, and what GC-DA training would lack.
    Info {
        /// Dataset root (the directory holding `meta/` and `data/`).
        path: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Check every file and every frame; exits non-zero with the file and field of the first problem.
    Validate {
        /// Dataset root.
        path: PathBuf,
    },
    /// The dataset's statistics (`meta/stats.json`, or computed when it is missing), as JSON.
    Stats {
        /// Dataset root.
        path: PathBuf,
        /// Recompute from the frames instead of reading `meta/stats.json`.
        #[arg(long)]
        recompute: bool,
    },
    /// Write a PNG contact sheet of one episode with the gaze drawn and the action type as a border
    /// (blue global, orange local).
    View {
        /// Dataset root.
        path: PathBuf,
        /// Episode index.
        #[arg(long, default_value_t = 0)]
        episode: usize,
        /// Output directory (the sheet is `episode_NNNNNN.png` inside it).
        #[arg(long)]
        out: PathBuf,
        /// Image column to show.
        #[arg(long, default_value = gcda_data::columns::IMAGE_LEFT)]
        column: String,
        /// At most this many frames (subsampled evenly; at least 1).
        #[arg(long, default_value_t = 30, value_parser = super::parse_count)]
        max_frames: usize,
    },
}

/// Runs `gcda dataset ...`.
pub fn run(args: &DatasetArgs) -> anyhow::Result<ExitCode> {
    // Written, not printed: a closed pipe (`| head`) is an error `main` ends quietly on.
    let mut stdout = std::io::stdout().lock();
    match &args.command {
        DatasetCommand::Info { path, json } => {
            let s = gcda_data::info(path)?;
            if *json {
                writeln!(stdout, "{}", serde_json::to_string_pretty(&s)?)?;
                return Ok(ExitCode::SUCCESS);
            }
            writeln!(stdout, "{}", s.root.display())?;
            writeln!(
                stdout,
                "  LeRobot {} | robot {} | {} fps | {} episodes | {} frames | {} data files | {:.1} MB",
                s.codebase_version,
                s.robot_type.as_deref().unwrap_or("-"),
                s.fps,
                s.total_episodes,
                s.total_frames,
                s.data_files,
                s.size_bytes as f64 / 1e6
            )?;
            if let Some(p) = &s.preset {
                writeln!(stdout, "  gcda preset {p}, images {:?}", s.image_kind)?;
            }
            writeln!(stdout, "  tasks: {}", s.tasks.join(" | "))?;
            if !s.subtasks.is_empty() {
                writeln!(stdout, "  subtasks: {}", s.subtasks.join(", "))?;
            }
            writeln!(stdout, "  features:")?;
            for f in &s.features {
                writeln!(stdout, "    {:<34} {:<8} {:?}", f.name, f.dtype, f.shape)?;
            }
            for e in s.episodes.iter().take(20) {
                writeln!(
                    stdout,
                    "  episode {:>4}: {:>4} frames  {}  goal {:?}  labels {}  case {}",
                    e.index,
                    e.length,
                    e.subtask.as_deref().unwrap_or("-"),
                    e.goal_frame,
                    e.annotation.as_deref().unwrap_or("-"),
                    e.case.as_deref().unwrap_or("-"),
                )?;
            }
            if s.episodes.len() > 20 {
                writeln!(stdout, "  ... {} more episodes", s.episodes.len() - 20)?;
            }
            for issue in &s.gcda_issues {
                writeln!(stdout, "  gcda: {issue}")?;
            }
            Ok(ExitCode::SUCCESS)
        }
        DatasetCommand::Validate { path } => {
            let report = gcda_data::validate(path)
                .with_context(|| format!("{} is not a valid dataset", path.display()))?;
            write!(stdout, "{report}")?;
            Ok(ExitCode::SUCCESS)
        }
        DatasetCommand::Stats { path, recompute } => {
            let stats = if *recompute {
                gcda_data::compute_stats(path)?
            } else {
                gcda_data::stats(path)?
            };
            writeln!(
                stdout,
                "{}",
                serde_json::to_string_pretty(&gcda_data::stats::stats_to_json(&stats))?
            )?;
            Ok(ExitCode::SUCCESS)
        }
        DatasetCommand::View {
            path,
            episode,
            out,
            column,
            max_frames,
        } => {
            let opts = gcda_data::ViewOptions {
                column: column.clone(),
                max_frames: *max_frames,
                ..Default::default()
            };
            super::check_output_not_in_dataset("--out", out)?;
            let sheet = gcda_data::view(path, *episode, &opts)?;
            std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
            let file = out.join(format!("episode_{episode:06}.png"));
            gcda_data::write_png(&file, &sheet)?;
            writeln!(stdout, "{}", file.display())?;
            Ok(ExitCode::SUCCESS)
        }
    }
}
