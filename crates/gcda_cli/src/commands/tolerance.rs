//! `gcda bench tolerance`: how precise each subtask's networks must be. Every expert
//! demonstration is replayed as a policy ([`gcda_runtime::Replay`]) through Algorithm 1's executor
//! on its own start scene, with the effective arm's recorded poses offset by a ramp that is 0 at
//! the first frame and `d` at the goal (a trajectory ending `d` from the demonstrated goal, as a
//! network's goal error does), one axis at a time: world x, y, z (height) and yaw about the
//! vertical. The simulator's scorer says whether the subtask still succeeds. The table tells which
//! goal errors a trained network must stay under, and whether a subtask is solvable from a plan of
//! that precision at all. Move, which names no effective arm, offsets both arms.

use anyhow::Context;
use clap::Args;
use gcda_runtime::{ControllerConfig, PushConfig, Replay, TaskController, run_task};
use gcda_sim::collect::{CollectConfig, episode_seed, run_episode, start_world};
use gcda_sim::{SharedSim, SimRobot};
use gcda_types::{ArmSide, ManualClock, SubtaskId, TaskId, VisionPreset};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `gcda bench tolerance`.
#[derive(Debug, Args)]
pub struct ToleranceArgs {
    /// Task (`banana`, `pick-coin`, `move-bowl`).
    #[arg(long, default_value = "banana")]
    pub task: TaskId,
    /// Subtasks to measure (repeat the flag; default: every learned subtask of the task).
    #[arg(long)]
    pub subtask: Vec<SubtaskId>,
    /// Scenes (demonstrations) per subtask, at least 1; every offset is replayed on each.
    #[arg(long, default_value_t = 20, value_parser = super::parse_count)]
    pub scenes: usize,
    /// Seed of the scenes (scene i uses a seed derived from it, as `gcda sim collect` does).
    #[arg(long, default_value_t = 7000)]
    pub seed: u64,
    /// Position offsets at the goal, millimetres (each applied along x, y and z in turn).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_value = "-32,-16,-8,-4,-2,2,4,8,16,32"
    )]
    pub offsets_mm: Vec<f32>,
    /// Yaw offsets at the goal, degrees.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_value = "-40,-20,-10,-5,5,10,20,40"
    )]
    pub yaw_deg: Vec<f32>,
    /// Directory for `tolerance.md` and `tolerance.json`.
    #[arg(long, default_value = "runs/tolerance")]
    pub out: PathBuf,
}

/// One perturbation's outcome on every scene of a subtask.
#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    /// `x`, `y`, `z` (millimetres) or `yaw` (degrees); `none` for the unperturbed replay.
    pub axis: &'static str,
    /// The offset at the goal, in the axis' unit.
    pub offset: f32,
    /// Scenes whose replay scored above 0.5.
    pub successes: usize,
    /// Scenes replayed (those whose demonstration succeeded).
    pub scenes: usize,
}

/// Every perturbation of one subtask.
#[derive(Debug, Clone, Serialize)]
pub struct SubtaskTolerance {
    /// The subtask.
    pub subtask: SubtaskId,
    /// Demonstrations recorded; those that failed are not replayed.
    pub demonstrations: usize,
    /// Demonstrations that succeeded.
    pub expert_successes: usize,
    /// The unperturbed replay first, then each axis and offset.
    pub cells: Vec<Cell>,
}

/// Runs `gcda bench tolerance`.
pub fn run(args: &ToleranceArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.scenes > 0, "--scenes must be at least 1");
    let subtasks: Vec<SubtaskId> = if args.subtask.is_empty() {
        args.task
            .spec()
            .subtasks
            .iter()
            .copied()
            .filter(|s| !s.spec().is_hand_crafted())
            .collect()
    } else {
        for s in &args.subtask {
            anyhow::ensure!(
                args.task.spec().subtasks.contains(s) && !s.spec().is_hand_crafted(),
                "--subtask {}: not a learned subtask of task `{}`",
                s.name(),
                args.task.name()
            );
        }
        args.subtask.clone()
    };
    let mut perturbations: Vec<(&'static str, f32)> = vec![("none", 0.0)];
    for axis in ["x", "y", "z"] {
        perturbations.extend(args.offsets_mm.iter().map(|&d| (axis, d)));
    }
    perturbations.extend(args.yaw_deg.iter().map(|&d| ("yaw", d)));
    anyhow::ensure!(
        perturbations.iter().all(|(_, d)| d.is_finite()),
        "offsets must be finite numbers"
    );
    // Beyond these a pose is off the table or turned past itself: not a tolerance question.
    if let Some(d) = args.offsets_mm.iter().find(|d| d.abs() > 500.0) {
        anyhow::bail!("--offsets-mm {d}: at most 500 mm either way");
    }
    if let Some(d) = args.yaw_deg.iter().find(|d| d.abs() > 180.0) {
        anyhow::bail!("--yaw-deg {d}: at most 180 degrees either way");
    }
    super::check_output_not_in_dataset("--out", &args.out)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let bar = ProgressBar::new((subtasks.len() * args.scenes) as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "tolerance [{bar:30}] {pos}/{len} scenes, {elapsed} elapsed, eta {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut results = vec![];
    for &subtask in &subtasks {
        bar.set_message(subtask.name());
        results.push(measure(args, subtask, &perturbations, &bar)?);
        write_reports(args, &results)?;
    }
    bar.finish_and_clear();
    println!("{}", markdown(args, &results));
    println!("written: {}", args.out.join("tolerance.md").display());
    Ok(ExitCode::SUCCESS)
}

fn measure(
    args: &ToleranceArgs,
    subtask: SubtaskId,
    perturbations: &[(&'static str, f32)],
    bar: &ProgressBar,
) -> anyhow::Result<SubtaskTolerance> {
    let preset = VisionPreset::SIM;
    let mut cfg = CollectConfig::new(preset);
    cfg.images = false;
    let arms: &[ArmSide] = match subtask.spec().effective_arm {
        Some(ArmSide::Left) => &[ArmSide::Left],
        Some(ArmSide::Right) => &[ArmSide::Right],
        None => &[ArmSide::Left, ArmSide::Right],
    };
    let mut cells: Vec<Cell> = perturbations
        .iter()
        .map(|&(axis, offset)| Cell {
            axis,
            offset,
            successes: 0,
            scenes: 0,
        })
        .collect();
    let mut expert_successes = 0;
    for i in 0..args.scenes {
        let seed = episode_seed(args.seed, i);
        let demo = run_episode(args.task, subtask, seed, &cfg)
            .with_context(|| format!("{subtask} demonstration, scene seed {seed}"))?;
        bar.inc(1);
        if demo.score <= 0.5 {
            continue;
        }
        expert_successes += 1;
        let f = &demo.episode.frames;
        let base = Replay::new(
            subtask,
            f.iter().map(|f| f.state).collect(),
            f.iter().map(|f| f.gaze).collect(),
            f.iter().map(|f| f.action_type).collect(),
            demo.episode.meta.case,
        )
        .with_context(|| {
            format!(
                "{subtask} scene seed {seed}: a demonstration of {} frames",
                f.len()
            )
        })?;
        for cell in &mut cells {
            let mut replay = base.clone();
            let (offset_m, yaw_rad) = match cell.axis {
                "x" => ([cell.offset * 1e-3, 0.0, 0.0], 0.0),
                "y" => ([0.0, cell.offset * 1e-3, 0.0], 0.0),
                "z" => ([0.0, 0.0, cell.offset * 1e-3], 0.0),
                "yaw" => ([0.0; 3], cell.offset.to_radians()),
                _ => ([0.0; 3], 0.0),
            };
            for &arm in arms {
                replay.offset_arm(arm, offset_m, yaw_rad);
            }
            let score = replay_score(args.task, subtask, seed, &cfg, preset, &mut replay)?;
            cell.scenes += 1;
            cell.successes += usize::from(score > 0.5);
        }
    }
    Ok(SubtaskTolerance {
        subtask,
        demonstrations: args.scenes,
        expert_successes,
        cells,
    })
}

/// The score of one replay, taken where `gcda run` takes it: when the subtask ends, after its last
/// command. A subtask that never ends (out of ticks) or aborts scores what the world shows then.
fn replay_score(
    task: TaskId,
    subtask: SubtaskId,
    seed: u64,
    cfg: &CollectConfig,
    preset: VisionPreset,
    replay: &mut Replay,
) -> anyhow::Result<f32> {
    let world =
        start_world(task, subtask, seed, cfg).with_context(|| format!("{subtask} scene seed {seed}"))?;
    let sim = SharedSim::new(SimRobot::blind(world));
    let mut robot = sim.clone();
    let mut controller = TaskController::with_subtasks(
        vec![subtask],
        ControllerConfig::for_preset(preset),
        PushConfig::default(),
    );
    let mut score = 0.0;
    run_task(
        &mut robot,
        &mut ManualClock::default(),
        &mut controller,
        replay,
        &mut |r| score = gcda_sim::score(r.subtask, &sim.0.borrow().world),
    );
    Ok(score)
}

/// The tolerated range of `axis`: the most negative and the most positive measured offsets such
/// that every measured offset between 0 and them keeps at least 90 % of the unperturbed replay's
/// success rate (`None` on a side where not even the smallest offset does).
fn tolerance(t: &SubtaskTolerance, axis: &str) -> [Option<f32>; 2] {
    let rate = |c: &Cell| c.successes as f32 / c.scenes.max(1) as f32;
    let base = t.cells.first().map(rate).unwrap_or(0.0);
    let side = |sign: f32| {
        let mut cells: Vec<&Cell> = t
            .cells
            .iter()
            .filter(|c| c.axis == axis && c.offset * sign > 0.0)
            .collect();
        cells.sort_by(|a, b| a.offset.abs().total_cmp(&b.offset.abs()));
        cells
            .iter()
            .take_while(|c| rate(c) >= 0.9 * base)
            .last()
            .map(|c| c.offset)
    };
    [side(-1.0), side(1.0)]
}

fn tolerance_text(t: &SubtaskTolerance, axis: &str) -> String {
    // Without a successful unperturbed replay there is no success to keep: every offset would
    // pass `>= 90 % of 0`.
    if t.cells.first().is_none_or(|c| c.successes == 0) {
        return "n/a (no replay succeeds)".into();
    }
    let [lo, hi] = tolerance(t, axis);
    let show = |v: Option<f32>, sign: &str| v.map_or(format!("{sign}0"), |v| format!("{v:+}"));
    format!("{} .. {}", show(lo, "-"), show(hi, "+"))
}

fn markdown(args: &ToleranceArgs, results: &[SubtaskTolerance]) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Goal-offset tolerance, task `{}` (sim preset)\n\n`gcda bench tolerance --task {} --scenes {} --seed {}`: \
         each successful expert demonstration replayed through Algorithm 1's executor with the \
         effective arm's poses offset by a ramp from 0 at the first frame to the offset at the goal. \
         Cells: scenes that still succeed / scenes replayed. Tolerance: on each side, the largest \
         offset up to which every measured offset keeps >= 90 % of the unperturbed replay's \
         success (`-0` / `+0`: not even the smallest).\n",
        args.task.name(),
        args.task.name(),
        args.scenes,
        args.seed
    );
    let _ = writeln!(
        md,
        "| subtask | experts | replay | tolerance x (mm) | y (mm) | z (mm) | yaw (deg) |\n|---|---|---|---|---|---|---|"
    );
    for t in results {
        let base = &t.cells[0];
        let _ = writeln!(
            md,
            "| {} | {}/{} | {}/{} | {} | {} | {} | {} |",
            t.subtask.name(),
            t.expert_successes,
            t.demonstrations,
            base.successes,
            base.scenes,
            tolerance_text(t, "x"),
            tolerance_text(t, "y"),
            tolerance_text(t, "z"),
            tolerance_text(t, "yaw")
        );
    }
    for axis in ["x", "y", "z", "yaw"] {
        let offsets: Vec<f32> = results
            .first()
            .map(|t| {
                t.cells
                    .iter()
                    .filter(|c| c.axis == axis)
                    .map(|c| c.offset)
                    .collect()
            })
            .unwrap_or_default();
        if offsets.is_empty() {
            continue;
        }
        let unit = if axis == "yaw" { "deg" } else { "mm" };
        let _ = writeln!(md, "\n## Offset along {axis} ({unit})\n");
        let head: Vec<String> = offsets.iter().map(|o| format!("{o:+}")).collect();
        let _ = writeln!(
            md,
            "| subtask | {} |\n|---|{}",
            head.join(" | "),
            "---|".repeat(offsets.len())
        );
        for t in results {
            let row: Vec<String> = t
                .cells
                .iter()
                .filter(|c| c.axis == axis)
                .map(|c| format!("{}/{}", c.successes, c.scenes))
                .collect();
            let _ = writeln!(md, "| {} | {} |", t.subtask.name(), row.join(" | "));
        }
    }
    md
}

fn write_reports(args: &ToleranceArgs, results: &[SubtaskTolerance]) -> anyhow::Result<()> {
    use gcda_train::rundir::write_atomic;
    write_atomic(&args.out.join("tolerance.md"), markdown(args, results).as_bytes())?;
    write_atomic(
        &args.out.join("tolerance.json"),
        &serde_json::to_vec_pretty(results).context("serializing the tolerance table")?,
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(axis: &'static str, offset: f32, successes: usize) -> Cell {
        Cell {
            axis,
            offset,
            successes,
            scenes: 4,
        }
    }

    #[test]
    fn the_tolerance_keeps_ninety_percent_of_the_replay_and_needs_a_replay_that_succeeds() {
        let t = |base: usize| SubtaskTolerance {
            subtask: SubtaskId::GraspNeck,
            demonstrations: 4,
            expert_successes: 4,
            cells: vec![
                cell("none", 0.0, base),
                cell("x", -4.0, 4),
                cell("x", -8.0, 2),
                cell("x", 4.0, 4),
                cell("x", 8.0, 4),
            ],
        };
        assert_eq!(tolerance_text(&t(4), "x"), "-4 .. +8");
        assert_eq!(tolerance_text(&t(4), "y"), "-0 .. +0");
        // 0 >= 90 % of 0: every offset would count as tolerated.
        assert_eq!(tolerance_text(&t(0), "x"), "n/a (no replay succeeds)");
    }
}
