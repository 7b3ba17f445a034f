//! `gcda quickstart`: the main job on the built-in simulator, as far as it is built.
//!
//! Today: collect a small PickCoin (G->L) dataset with the scripted expert, validate it, draw a
//! contact sheet and a scene picture, replay a demonstration open-loop both ways (the drift the
//! paper's trajectory-based global action avoids), and write `report.md`. Training every network
//! (issue 5) and the closed-loop trials through the executor (issue 6) are not built yet; the
//! report says so instead of pretending.

use crate::commands::sim::{ReplayMode, collect, render_scene, replay};
use anyhow::Context;
use clap::Args;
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
    /// PickCoin demonstrations to collect.
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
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
        "[1/4] collecting {} {subtask} demonstrations (sim preset) into {}",
        args.episodes,
        data.display()
    );
    let c = collect(task, subtask, args.episodes, args.seed, preset, &data, true)?;
    println!(
        "      {} episodes, expert success {:.0}%, mean score {:.3}",
        c.total,
        100.0 * c.success_rate(),
        c.mean_score()
    );

    println!("[2/4] validating the dataset");
    let report = gcda_data::validate(&data)?;
    print!("      {report}");

    println!("[3/4] pictures");
    let mut files = render_scene(task, subtask, args.seed, preset, &pictures)?;
    let sheet = gcda_data::view(&data, 0, &gcda_data::ViewOptions::default())?;
    let sheet_file = pictures.join("episode_000000.png");
    gcda_data::write_png(&sheet_file, &sheet)?;
    files.push(sheet_file);
    for f in &files {
        println!("      {}", f.display());
    }

    println!("[4/4] replaying episode 0 open loop: recorded states vs recorded actions");
    let states = replay(&data, 0, ReplayMode::States)?;
    let deltas = replay(&data, 0, ReplayMode::Deltas)?;
    println!(
        "      states: {:.1} mm from the goal (score {:.1}); deltas: {:.1} mm (score {:.1})",
        states.goal_error_m * 1e3,
        states.score,
        deltas.goal_error_m * 1e3,
        deltas.score
    );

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
        "| training (gaze, global, local, ATC) | not built yet (issue 5) |"
    );
    let _ = writeln!(
        md,
        "| closed-loop trials through the executor | not built yet (issue 6) |\n"
    );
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
    println!(
        "not built yet: training every network (issue 5), closed-loop trials through the executor (issue 6)"
    );
    Ok(ExitCode::SUCCESS)
}
