//! `gcda sim collect|render|replay|consecutive`: the built-in simulated dual-UR5 bench.

use super::sim_args::{PresetArg, SceneArgs};
use anyhow::{Context, bail};
use clap::{Args, Subcommand, ValueEnum};
use gcda_data::{DatasetConfig, DatasetWriter, ImageKind, WriterOptions};
use gcda_sim::{CollectConfig, SimRobot};
use gcda_types::{ArmSide, Command, HardToReachCase, Robot, SubtaskId, TaskId, VisionPreset};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The largest `--aim-error-mm`.
const MAX_AIM_ERROR_MM: f32 = 100.0;

/// The most uncorrected reactive ticks a collection may ask for (`--uncorrected-ticks`).
const MAX_UNCORRECTED_TICKS: usize = 10;

/// Arguments of `gcda sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: SimCommand,
}

/// A hard-to-reach case of ReachRight (paper "Modifications for consecutive banana peeling").
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CaseArg {
    /// Normal demonstrations.
    Normal,
    /// The hand starts beside the peel on its left and comes back.
    FromLeft,
    /// The hand starts beside the peel on its right and comes back.
    FromRight,
}

impl CaseArg {
    fn case(self) -> Option<HardToReachCase> {
        match self {
            CaseArg::Normal => None,
            CaseArg::FromLeft => Some(HardToReachCase::FromLeft),
            CaseArg::FromRight => Some(HardToReachCase::FromRight),
        }
    }
}

/// `gcda sim` subcommands.
#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Record expert demonstrations of one subtask as a LeRobot v3.0 dataset. Resumable: run the
    /// same command again after a kill and it continues after the last finished episode.
    Collect {
        /// Task (`banana`, `pick-coin`, `move-bowl`).
        #[arg(long)]
        task: TaskId,
        /// Subtask (kebab-case, e.g. `grasp-neck`).
        #[arg(long)]
        subtask: SubtaskId,
        /// Total number of episodes the dataset should hold (at least 1).
        #[arg(long, value_parser = super::parse_count)]
        episodes: usize,
        /// Seed of the collection (episode i uses a seed derived from it). Appending to a dataset
        /// needs the seed it was collected with.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Camera preset.
        #[arg(long, value_enum, default_value_t = PresetArg::Sim)]
        preset: PresetArg,
        /// Output dataset directory. An existing dataset is appended to; it must hold episodes of
        /// the same task and subtask, collected with the same --seed.
        #[arg(long)]
        out: PathBuf,
        /// ReachRight: record this hard-to-reach case. To mix cases in one dataset, collect the
        /// normal episodes, then run again with a larger `--episodes` and the case: the new
        /// episodes are appended.
        #[arg(long, value_enum, default_value_t = CaseArg::Normal)]
        case: CaseArg,
        /// Banana subtasks: draw the banana from this seed for every episode, so the episodes
        /// repeat the subtask on one banana (the paper repeats non-destructive subtasks 10-20 times
        /// per banana); the hand start and the actuation still vary per episode (GraspBanana,
        /// PickUp, GraspNeck: only the banana's shape is shared, it lies differently each time).
        #[arg(long)]
        banana_seed: Option<u64>,
        /// Distractor objects per scene: `N` or `MIN-MAX` (at most 7, the paper's robustness
        /// experiments), drawn per episode.
        /// [default: 0-3; move-bowl at most 2]
        #[arg(long, value_parser = parse_distractors)]
        distractors: Option<[usize; 2]>,
        /// PickCoin and GraspNeck: how far the operator's global motion aims beside the coin or
        /// the neck, per horizontal axis, millimetres (uniform), before its reactive phase
        /// corrects it, so the demonstrations show a hand arriving beside its target, as a
        /// learned global action leaves it (on its own this did not make PickCoin's local network
        /// correct sideways: docs/benchmarks.md). [default: 6; at most 100]
        #[arg(long, value_parser = super::parse_positive_f32)]
        aim_error_mm: Option<f32>,
        /// PickCoin and GraspNeck: corrective demonstrations (DART-like; not in the paper). In
        /// each episode up to this many ticks (uniform from 0) of the operator's reactive phase
        /// move the hand without its sideways correction, as a local network that does not
        /// correct does, and are labelled with the operator's command from where the hand is;
        /// then the operator corrects and finishes. 0: the paper's demonstrations. [at most 10]
        #[arg(long, default_value_t = 0)]
        uncorrected_ticks: usize,
        /// Raw pixels recorded around the foveated crop on every side, so that training can move
        /// the crop the way the predicted gaze's error moves it at run time (`gcda train
        /// --crop-shift-px`). 0: the crop alone. Appending to a dataset needs its margin.
        #[arg(long, default_value_t = 0)]
        fovea_margin: u32,
        /// Backdrop, object and gripper (evaluate with the same `gcda run` options).
        #[command(flatten)]
        scene: SceneArgs,
    },
    /// Render a start scene as PNGs: raw stereo with gaze and fovea drawn, global and foveated views.
    Render {
        /// Task.
        #[arg(long)]
        task: TaskId,
        /// Subtask.
        #[arg(long)]
        subtask: SubtaskId,
        /// Scene seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Camera preset.
        #[arg(long, value_enum, default_value_t = PresetArg::Sim)]
        preset: PresetArg,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Backdrop, object and gripper.
        #[command(flatten)]
        scene: SceneArgs,
    },
    /// The scripted experts peel whole bananas, every subtask in one world from the state the
    /// previous one left (the paper's consecutive run); prints the Independent / Dependent scores
    /// and success rates.
    Consecutive(super::consecutive::ConsecutiveArgs),
    /// Re-execute a recorded episode in the simulator and report where it ends.
    Replay {
        /// Dataset written by `gcda sim collect`.
        dataset: PathBuf,
        /// Episode index.
        #[arg(long, default_value_t = 0)]
        episode: usize,
        /// `states`: command the recorded absolute states; `deltas`: apply the recorded actions
        /// open-loop to whatever state the robot is in (shows the drift of reactive control).
        #[arg(long, value_enum, default_value_t = ReplayMode::States)]
        mode: ReplayMode,
    },
}

/// How `replay` re-executes an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ReplayMode {
    /// Absolute recorded states.
    States,
    /// Recorded actions, open loop.
    Deltas,
}

/// `N` or `MIN-MAX` distractors, at most 7.
fn parse_distractors(text: &str) -> Result<[usize; 2], String> {
    let num = |t: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|_| format!("`{text}`: expected N or MIN-MAX (whole numbers, at most 7)"))
    };
    let range = match text.split_once('-') {
        Some((a, b)) => [num(a)?, num(b)?],
        None => [num(text)?; 2],
    };
    if range[0] > range[1] || range[1] > 7 {
        return Err(format!("`{text}`: expected MIN <= MAX <= 7"));
    }
    Ok(range)
}

/// Runs `gcda sim ...`.
pub fn run(args: &SimArgs) -> anyhow::Result<ExitCode> {
    match &args.command {
        SimCommand::Collect {
            task,
            subtask,
            episodes,
            seed,
            preset,
            out,
            case,
            banana_seed,
            distractors,
            aim_error_mm,
            uncorrected_ticks,
            fovea_margin,
            scene,
        } => {
            scene.check(*task)?;
            if *case != CaseArg::Normal && !subtask.spec().has_hard_to_reach_cases {
                bail!("--case: `{subtask}` has no hard-to-reach cases (only reach-right and reach-left)");
            }
            if banana_seed.is_some() && *task != TaskId::Banana {
                bail!("--banana-seed: `{task}` has no banana");
            }
            if aim_error_mm.is_some() && !matches!(subtask, SubtaskId::PickCoin | SubtaskId::GraspNeck) {
                bail!(
                    "--aim-error-mm: only the operators of pick-coin and grasp-neck aim beside their target, not `{subtask}`'s"
                );
            }
            if *uncorrected_ticks > 0 && !matches!(subtask, SubtaskId::PickCoin | SubtaskId::GraspNeck) {
                bail!(
                    "--uncorrected-ticks: only the operators of pick-coin and grasp-neck correct by feedback in their reactive phase, not `{subtask}`'s"
                );
            }
            if *uncorrected_ticks > MAX_UNCORRECTED_TICKS {
                bail!(
                    "--uncorrected-ticks {uncorrected_ticks}: at most {MAX_UNCORRECTED_TICKS} (the operator's reactive phase lasts at most 20 ticks and must keep time to correct)"
                );
            }
            let vision = preset.preset();
            // The crop with its margin is cut from the raw image and never padded.
            let max_margin = ((vision.raw.width - vision.fovea.width) / 2)
                .min((vision.raw.height - vision.fovea.height) / 2);
            if *fovea_margin > max_margin {
                bail!(
                    "--fovea-margin {fovea_margin}: the {}x{} crop with its margin must fit the {}x{} raw image of preset `{}` (at most {max_margin})",
                    vision.fovea.width,
                    vision.fovea.height,
                    vision.raw.width,
                    vision.raw.height,
                    vision.name
                );
            }
            if let Some(mm) = aim_error_mm
                && *mm > MAX_AIM_ERROR_MM
            {
                bail!(
                    "--aim-error-mm {mm}: at most {MAX_AIM_ERROR_MM} (the operator's reactive phase corrects 8 mm a tick for at most 20 ticks, and the target must stay in the fovea)"
                );
            }
            let mut cfg = CollectConfig::new(vision);
            cfg.fovea_margin = *fovea_margin;
            cfg.uncorrected_ticks = *uncorrected_ticks;
            scene.apply(&mut cfg);
            cfg.task.case = case.case();
            cfg.task.banana_seed = *banana_seed;
            if let Some(mm) = aim_error_mm {
                cfg.task.aim_error_m = mm / 1000.0;
            }
            if let Some(d) = distractors {
                let most = super::sim_args::max_distractors(*task);
                if d[1] > most {
                    bail!(
                        "--distractors: `{task}` places at most {most} (they must stay off the carry path), asked for up to {}",
                        d[1]
                    );
                }
                cfg.task.distractors = *d;
            }
            let report = collect(*task, *subtask, *episodes, *seed, &cfg, out, true)?;
            if report.new == 0 {
                println!(
                    "{}: already holds {} episodes (asked for {episodes}); nothing collected",
                    out.display(),
                    report.total
                );
                return Ok(ExitCode::SUCCESS);
            }
            println!(
                "{}: {} episodes ({} new), expert success {:.0}% (score > 0.5), mean score {:.3}{}",
                out.display(),
                report.total,
                report.new,
                100.0 * report.success_rate(),
                report.mean_score(),
                report.refused_text()
            );
            Ok(ExitCode::SUCCESS)
        }
        SimCommand::Render {
            task,
            subtask,
            seed,
            preset,
            out,
            scene,
        } => {
            super::check_output_not_in_dataset("--out", out)?;
            for f in render_scene(*task, *subtask, *seed, preset.preset(), scene, out)? {
                println!("{}", f.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        SimCommand::Consecutive(a) => super::consecutive::run(a),
        SimCommand::Replay {
            dataset,
            episode,
            mode,
        } => {
            let r = replay(dataset, *episode, *mode)?;
            println!(
                "episode {episode} ({}), {:?} replay: {} ticks, effective end-effector ends {:.1} mm from the recorded goal, score {:.2}",
                r.subtask,
                mode,
                r.ticks,
                r.goal_error_m * 1e3,
                r.score
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// What a (possibly resumed) collection did.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectSummary {
    /// Episodes in the dataset now.
    pub total: usize,
    /// Episodes recorded by this call.
    pub new: usize,
    /// Expert scores of the new episodes.
    pub scores: Vec<f32>,
    /// Ticks of the new episodes the robot refused (over the joint speed limit or out of reach;
    /// it held instead).
    pub refused_ticks: usize,
}

impl CollectSummary {
    /// Fraction of new episodes with score > 0.5.
    pub fn success_rate(&self) -> f32 {
        if self.scores.is_empty() {
            return 1.0;
        }
        self.scores.iter().filter(|s| **s > 0.5).count() as f32 / self.scores.len() as f32
    }
    /// Mean score of the new episodes.
    pub fn mean_score(&self) -> f32 {
        if self.scores.is_empty() {
            return 0.0;
        }
        self.scores.iter().sum::<f32>() / self.scores.len() as f32
    }
    /// `", N ticks refused (the robot held)"`, or nothing when none was.
    pub fn refused_text(&self) -> String {
        if self.refused_ticks == 0 {
            return String::new();
        }
        let n = self.refused_ticks;
        let s = if n == 1 { "" } else { "s" };
        format!(", {n} tick{s} refused by the joint speed limit or reach (the robot held)")
    }
}

/// Collects up to `episodes` demonstrations into `out`, continuing after the episodes already there.
pub fn collect(
    task: TaskId,
    subtask: SubtaskId,
    episodes: usize,
    seed: u64,
    cfg: &CollectConfig,
    out: &Path,
    progress: bool,
) -> anyhow::Result<CollectSummary> {
    let preset = cfg.task.world.preset;
    if !task.contains(subtask) {
        bail!("subtask {subtask} is not part of task {task} (see `gcda tasks --task {task}`)");
    }
    let mut config = DatasetConfig::from_preset(preset, ImageKind::Global, true);
    config.fovea_margin = cfg.fovea_margin;
    config.collection = cfg.collection_settings("gcda sim collect");
    // Another subtask's or seed's demonstrations are the telling difference: say so before the
    // writer compares image sizes and margins (a dataset that needs the writer's repair of an
    // interrupted commit is checked after it).
    let existing = out
        .join("meta")
        .join("info.json")
        .is_file()
        .then(|| gcda_data::Dataset::open(out).ok())
        .flatten();
    let checked = existing.is_some();
    if let Some(ds) = existing {
        check_append(&ds, out, task, subtask, seed)?;
    }
    let mut writer = DatasetWriter::create_or_append(out, config, WriterOptions::default())
        .with_context(|| format!("opening {} for writing", out.display()))?;
    let done = writer.committed_episodes() as usize;
    if done > 0 && !checked {
        let ds = gcda_data::Dataset::open(out).with_context(|| format!("reading {}", out.display()))?;
        check_append(&ds, out, task, subtask, seed)?;
    }
    if done >= episodes {
        return Ok(CollectSummary {
            total: done,
            new: 0,
            scores: vec![],
            refused_ticks: 0,
        });
    }
    let bar = if progress {
        ProgressBar::new((episodes - done) as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} episodes, {elapsed} elapsed, eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_prefix(format!("collect {subtask}"));
    let report = gcda_sim::collect_episodes_range(cfg, task, subtask, done..episodes, seed, |ep| {
        writer.append_episode(&ep)?;
        bar.inc(1);
        Ok::<(), gcda_data::DataError>(())
    })?;
    bar.finish_and_clear();
    let summary = writer.finish()?;
    Ok(CollectSummary {
        total: summary.total_episodes as usize,
        new: report.episodes,
        scores: report.scores,
        refused_ticks: report.refused_ticks,
    })
}

/// Refuses to append to `out` unless every episode in it is a demonstration of `subtask` of
/// `task` that this collector made from `seed` (episode `i` from
/// [`gcda_sim::collect::episode_seed`]`(seed, i)`), so a dataset never mixes tasks and a resumed
/// collection continues the same sequence of scenes.
fn check_append(
    ds: &gcda_data::Dataset,
    out: &Path,
    task: TaskId,
    subtask: SubtaskId,
    seed: u64,
) -> anyhow::Result<()> {
    let task_text = task.spec().description;
    for e in 0..ds.num_episodes() {
        let meta = ds
            .episode_meta(e)
            .with_context(|| format!("reading episode {e} of {}", out.display()))?;
        let refuse = |what: String| {
            anyhow::anyhow!(
                "{}: cannot append: episode {e} {what}; collect into another --out",
                out.display()
            )
        };
        if meta.subtask != subtask || meta.task != task_text {
            return Err(refuse(format!(
                "is subtask `{}` of task \"{}\", not `{subtask}` of `{task}`",
                meta.subtask, meta.task
            )));
        }
        let want = gcda_sim::collect::episode_seed(seed, e);
        if meta.seed != Some(want) {
            return Err(refuse(format!(
                "was not collected with --seed {seed} (its scene seed is {}, --seed {seed} gives {want})",
                meta.seed.map_or_else(|| "absent".to_string(), |s| s.to_string())
            )));
        }
    }
    Ok(())
}

/// Renders the start scene of a subtask; returns the files written.
pub fn render_scene(
    task: TaskId,
    subtask: SubtaskId,
    seed: u64,
    preset: VisionPreset,
    scene: &SceneArgs,
    out: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    if !task.contains(subtask) {
        bail!("subtask {subtask} is not part of task {task} (see `gcda tasks --task {task}`)");
    }
    scene.check(task)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut cfg = CollectConfig::new(preset);
    scene.apply(&mut cfg);
    let views = gcda_sim::collect::scene_views(task, subtask, seed, &cfg)?;
    let mut files = Vec::new();
    for (name, img) in [
        ("scene", &views.picture),
        ("global", &views.global),
        ("fovea", &views.fovea),
    ] {
        let f = out.join(format!("{}_{}_{name}.png", subtask.name(), seed));
        gcda_data::write_png(&f, &gcda_sim::render::side_by_side(img))?;
        files.push(f);
    }
    Ok(files)
}

/// Where a replay ended.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// The subtask replayed.
    pub subtask: SubtaskId,
    /// Ticks executed.
    pub ticks: usize,
    /// Distance of the effective end-effector to the recorded goal state, metres.
    pub goal_error_m: f32,
    /// The simulator's score of the final state.
    pub score: f32,
}

/// Re-executes episode `episode` of `dataset` from its recorded seed.
pub fn replay(dataset: &Path, episode: usize, mode: ReplayMode) -> anyhow::Result<ReplayReport> {
    let ds = gcda_data::Dataset::open(dataset)?;
    let ep = ds.read_episode(episode)?;
    let seed = ep.meta.seed.with_context(|| {
        format!("episode {episode} has no simulator seed: it was not recorded by `gcda sim collect`")
    })?;
    let subtask = ep.meta.subtask;
    let task = TaskId::ALL
        .into_iter()
        .find(|t| t.contains(subtask))
        .with_context(|| format!("no task contains {subtask}"))?;
    let preset = ds
        .gcda_meta()
        .and_then(|m| m.preset.as_deref().and_then(VisionPreset::by_name))
        .unwrap_or(VisionPreset::SIM);
    let cfg = CollectConfig::new(preset);
    let world = gcda_sim::collect::start_world(task, subtask, seed, &cfg)?;
    let mut robot = SimRobot::new(world);
    let frames = &ep.frames;
    for t in 0..frames.len().saturating_sub(1) {
        let cmd = match mode {
            ReplayMode::States => Command::PoseTarget(frames[t + 1].state),
            ReplayMode::Deltas => Command::Delta(frames[t].action),
        };
        robot
            .command(&cmd)
            .with_context(|| format!("replaying tick {t}"))?;
    }
    let arm = subtask.spec().effective_arm.unwrap_or(ArmSide::Right);
    let goal = frames[ep.meta.goal_frame.min(frames.len() - 1)].state;
    let now = robot.world.state();
    let (g, n) = (goal.get(arm).pose.position_m, now.get(arm).pose.position_m);
    let goal_error_m = ((g[0] - n[0]).powi(2) + (g[1] - n[1]).powi(2) + (g[2] - n[2]).powi(2)).sqrt();
    Ok(ReplayReport {
        subtask,
        ticks: frames.len().saturating_sub(1),
        goal_error_m,
        score: gcda_sim::score(subtask, &robot.world),
    })
}

#[cfg(test)]
mod tests {
    use super::parse_distractors;

    #[test]
    fn distractor_ranges_parse_and_bad_ones_are_named() {
        assert_eq!(parse_distractors("7"), Ok([7, 7]));
        assert_eq!(parse_distractors("4-7"), Ok([4, 7]));
        assert!(parse_distractors("8").unwrap_err().contains("<= 7"));
        assert!(parse_distractors("5-2").unwrap_err().contains("MIN <= MAX"));
        assert!(parse_distractors("a-b").unwrap_err().contains("`a-b`"));
    }
}
