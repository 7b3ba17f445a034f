//! `gcda eval`: the paper's tables as commands, on the built-in simulator.
//!
//! `gcda eval ablation` is Table IV: every (method, subtask) cell is a trained run
//! `RUNS/<method>/<subtask>` (trained first from `DATA/<subtask>` when `--data` is given and the run
//! is missing or unfinished), evaluated by closed-loop trials on scenes that no demonstration used,
//! into a resumable result file `OUT/cells/<method>/<subtask>.jsonl`. The report (`OUT/report.md`,
//! `OUT/ablation.png`) is rewritten after every cell, with the paper's figures beside ours. Kill it
//! and run it again: finished trials and finished trainings are kept.

use super::run::ControllerArgs;
use super::sim_args::PresetArg;
use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use gcda_eval::ablation::{Cell, plot_png, report_markdown};
use gcda_eval::paper::TABLE_IV_SUBTASKS;
use gcda_eval::store::Settings;
use gcda_eval::{TrialOptions, TrialStore};
use gcda_policy::Method;
use gcda_policy::deploy::{TrainedPolicy, TrainedProvider};
use gcda_runtime::ControllerConfig;
use gcda_sim::CollectConfig;
use gcda_types::{SubtaskId, TaskId, VisionPreset};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `gcda eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// What to reproduce.
    #[command(subcommand)]
    pub command: EvalCommand,
}

/// `gcda eval` subcommands.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// Table IV, the ablation study: methods x subtasks, each cell's mean score over closed-loop
    /// trials beside the paper's, with success rates and 95 % intervals (report.md,
    /// ablation.png). Resumable.
    Ablation(AblationArgs),
    /// The gaze predictor's error against visual distractors (0-7) and on unseen table cloths:
    /// the paper's gaze robustness figure, on fresh scenes of the built-in simulator (report.md,
    /// gaze.png, gaze.json).
    Gaze(GazeArgs),
}

/// Arguments of `gcda eval gaze`.
#[derive(Debug, Args)]
pub struct GazeArgs {
    /// A trained run (`gcda train --out`, `--only gaze` is enough); its subtask's gaze predictor is
    /// evaluated.
    #[arg(long)]
    pub models: PathBuf,
    /// Report folder: `report.md`, `gaze.png`, `gaze.json`.
    #[arg(long)]
    pub out: PathBuf,
    /// Distractor counts (each a condition on the demonstrations' cloths), comma-separated; at
    /// most 7 (MoveBowl: 2).
    #[arg(long, value_delimiter = ',', default_values_t = [0, 1, 3, 5, 7])]
    pub distractors: Vec<usize>,
    /// Also compare the demonstrations' cloths with unseen ones at this many distractors (the
    /// paper: 7).
    #[arg(long, default_value_t = 7)]
    pub backdrop_distractors: usize,
    /// Skip the comparison of table cloths.
    #[arg(long)]
    pub no_backdrops: bool,
    /// Scenes per condition (each a whole expert episode, every frame evaluated).
    #[arg(long, default_value_t = 20, value_parser = super::parse_count)]
    pub scenes: usize,
    /// Seed of the scenes: choose one that no training set used (the training sets of the
    /// docs use 0-21).
    #[arg(long, default_value_t = 9000)]
    pub seed: u64,
    /// Camera preset (the run's own).
    #[arg(long, value_enum, default_value_t = PresetArg::Sim)]
    pub preset: PresetArg,
}

/// Arguments of `gcda eval ablation`.
#[derive(Debug, Args)]
pub struct AblationArgs {
    /// Trained runs, one per cell: `RUNS/<method>/<subtask>`, as `gcda train --method M --subtask
    /// S --out RUNS/M/S` writes them.
    #[arg(long)]
    pub runs: PathBuf,
    /// Demonstrations, one dataset per subtask: `DATA/<subtask>` (as `gcda sim collect --out
    /// DATA/<subtask>` writes them). With it, a cell whose run is missing or unfinished is trained
    /// (or resumed) first at `gcda train`'s defaults; without it, such a cell is reported as not
    /// trained.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Report folder: `cells/<method>/<subtask>.jsonl` (the trials, resumable), `report.md`,
    /// `ablation.png`.
    #[arg(long)]
    pub out: PathBuf,
    /// Methods (rows), comma-separated. Default: the paper's (a)-(h); (i) Diffusion Policy is not
    /// built yet.
    #[arg(long, value_delimiter = ',', default_values_t = Method::ALL)]
    pub methods: Vec<Method>,
    /// Subtasks (columns), comma-separated. Default: Table IV's seven.
    #[arg(long, value_delimiter = ',', default_values_t = TABLE_IV_SUBTASKS)]
    pub subtasks: Vec<SubtaskId>,
    /// Trials per cell (the paper used 15 bananas; 30 halves the interval's width by ~30 %).
    /// Raising it later runs only the missing trials.
    #[arg(long, default_value_t = 30, value_parser = super::parse_count)]
    pub trials: usize,
    /// Seed of every cell's first scene (trial i uses a seed derived from it); keep it apart from
    /// the seeds the demonstrations were collected with, so no trial replays a training scene.
    #[arg(long, default_value_t = 5000)]
    pub seed: u64,
    /// Camera preset of the simulator (and of the networks trained for missing cells).
    #[arg(long, value_enum, default_value_t = PresetArg::Sim)]
    pub preset: PresetArg,
    /// Give up on a subtask after this many ticks (5 Hz; 1 to 100,000).
    #[arg(long, default_value_t = ControllerConfig::for_preset(VisionPreset::SIM).max_steps, value_parser = super::count_at_most(super::MAX_STEPS_LIMIT))]
    pub max_steps: usize,
    /// End a subtask as soon as the simulator's scorer counts it a success, as the paper's
    /// operator ended each trial once it had succeeded: the same detector for every method, so
    /// a method with no end of its own (a reactive global action) is scored as the paper scored
    /// it. `--success-detector false`: each subtask ends as Algorithm 1 ends it.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub success_detector: bool,
    /// How the controller treats the networks' output (the same for every method).
    #[command(flatten)]
    pub controller: ControllerArgs,
}

/// Runs `gcda eval`.
pub fn run(args: &EvalArgs) -> anyhow::Result<ExitCode> {
    match &args.command {
        EvalCommand::Ablation(a) => ablation(a),
        EvalCommand::Gaze(g) => gaze(g),
    }
}

fn gaze(args: &GazeArgs) -> anyhow::Result<ExitCode> {
    use gcda_eval::gaze::{GazeEvalOptions, evaluate_gaze, gaze_plot_png, gaze_table};
    super::check_output_outside("--out", &args.out, "--models", std::slice::from_ref(&args.models))?;
    super::check_output_not_in_dataset("--out", &args.out)?;
    super::check_output_path("--out", &args.out, super::OutputKind::Dir)?;
    let preset = args.preset.preset();
    let device = gcda_nn::cpu_device();
    // A gaze predictor trained alone (`gcda train --only gaze`) is enough.
    let policy =
        TrainedPolicy::load_gaze_for(&args.models, &preset, &device).context("loading the trained run")?;
    let mut provider = TrainedProvider::from_policies(vec![policy]);
    let Some(&subtask) = provider.subtasks().first() else {
        bail!("--models {}: the run has no subtask", args.models.display());
    };
    let task = task_of(subtask);
    let most = super::sim_args::max_distractors(task);
    if let Some(d) = args
        .distractors
        .iter()
        .chain((!args.no_backdrops).then_some(&args.backdrop_distractors))
        .find(|d| **d > most)
    {
        bail!("--distractors {d}: `{}` scenes hold at most {most}", task.name());
    }
    if let Some(d) = super::first_repeated(&args.distractors) {
        bail!("--distractors: {d} is named twice");
    }
    let opts = GazeEvalOptions {
        task,
        subtask,
        seed: args.seed,
        scenes: args.scenes,
        distractors: args.distractors.clone(),
        backdrop_distractors: (!args.no_backdrops).then_some(args.backdrop_distractors),
        preset,
        progress: true,
    };
    let conds = evaluate_gaze(&mut provider, &opts)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let table = gaze_table(&conds, &preset);
    let md = format!(
        "# Gaze predictor of `{}` against visual distractors and table cloths\n\nRun `{}`; {} fresh scenes per condition from `--seed {}` (each a whole expert episode of the built-in simulator, every frame); error of the predicted gaze against the recorded (eye-tracker) gaze, raw px, mean of both eyes; \"constant\": the condition's own mean recorded gaze as the answer. `gcda eval gaze --models {} --scenes {} --seed {}`.\n\n{table}\n![gaze error against distractors](gaze.png)\n",
        subtask.name(),
        args.models.display(),
        args.scenes,
        args.seed,
        args.models.display(),
        args.scenes,
        args.seed
    );
    gcda_train::rundir::write_atomic(&args.out.join("report.md"), md.as_bytes())?;
    gcda_train::rundir::write_atomic(&args.out.join("gaze.json"), &serde_json::to_vec_pretty(&conds)?)?;
    gaze_plot_png(&args.out.join("gaze.png"), &conds)?;
    print!("{table}");
    println!("report: {}", args.out.join("report.md").display());
    Ok(ExitCode::SUCCESS)
}

/// The task whose subtask `s` is.
fn task_of(s: SubtaskId) -> TaskId {
    TaskId::ALL
        .into_iter()
        .find(|t| t.spec().subtasks.contains(&s))
        .unwrap_or(TaskId::Banana)
}

fn ablation(args: &AblationArgs) -> anyhow::Result<ExitCode> {
    let preset = args.preset.preset();
    let methods: Vec<String> = args.methods.iter().map(|m| m.name().to_string()).collect();
    if let Some(s) = super::first_repeated(&args.subtasks) {
        bail!("--subtasks: {} is named twice", s.name());
    }
    if let Some(m) = super::first_repeated(&args.methods) {
        bail!("--methods: {} is named twice", m.name());
    }
    for &s in &args.subtasks {
        if s.spec().is_hand_crafted() {
            bail!(
                "--subtasks: {} is hand-crafted (Push*): no method learns it",
                s.name()
            );
        }
    }
    super::check_output_outside("--out", &args.out, "--runs", std::slice::from_ref(&args.runs))?;
    if let Some(data) = &args.data {
        super::check_output_outside("--out", &args.out, "--data", std::slice::from_ref(data))?;
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let scene = CollectConfig::new(preset);
    let heading = format!(
        "# Ablation study (the paper's Table IV)\n\n`gcda eval ablation`, {} trials per cell on scenes from seed {}, \
         camera preset `{}`, at most {} ticks per subtask, success detector {}, controller: idle arm {}, close-at {}, ATC frames {}. \
         gcda {} (commit {}).",
        args.trials,
        args.seed,
        preset.name,
        args.max_steps,
        if args.success_detector {
            "on (the simulator's scorer)"
        } else {
            "off"
        },
        args.controller.idle_arm,
        args.controller
            .close_at
            .map_or_else(|| "unset".into(), |v| v.to_string()),
        args.controller.atc_frames,
        env!("CARGO_PKG_VERSION"),
        env!("GCDA_COMMIT"),
    );
    let mut cells: Vec<Cell> = Vec::new();
    let write_report = |cells: &[Cell]| -> anyhow::Result<()> {
        let md = report_markdown(&heading, &methods, &args.subtasks, cells, args.trials);
        let path = args.out.join("report.md");
        gcda_data::fsutil::write_atomic(&path, md.as_bytes())?;
        let png = args.out.join("ablation.png");
        let tmp = args.out.join(".ablation.png.partial.png");
        plot_png(&tmp, &methods, &args.subtasks, cells)?;
        std::fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .and_then(|()| std::fs::rename(&tmp, &png))
            .with_context(|| format!("writing {}", png.display()))?;
        Ok(())
    };
    for (&method, name) in args.methods.iter().zip(&methods) {
        for &subtask in &args.subtasks {
            let run = args.runs.join(name).join(subtask.name());
            let cell = match prepare_run(args, method, subtask, &run)? {
                Err(why) => Cell::missing(name, subtask, why),
                Ok(()) => evaluate_cell(args, method, subtask, &run, &scene)?,
            };
            cells.push(cell);
            write_report(&cells)?;
        }
    }
    println!("{}", std::fs::read_to_string(args.out.join("report.md"))?);
    println!("report: {}", args.out.join("report.md").display());
    Ok(ExitCode::SUCCESS)
}

/// Makes sure `run` holds a finished run of `method` on `subtask`, training it from `--data` when
/// it is missing or unfinished. `Ok(Err(why))`: the cell cannot be evaluated, and why.
fn prepare_run(
    args: &AblationArgs,
    method: Method,
    subtask: SubtaskId,
    run: &Path,
) -> anyhow::Result<Result<(), String>> {
    let manifest = run.join(gcda_policy::bundle::POLICY_FILE);
    if manifest.is_file() {
        return Ok(Ok(()));
    }
    let Some(data_root) = &args.data else {
        return Ok(Err(format!(
            "no trained run at {} (train it with `gcda train --data DATA --task {} --subtask {} --method {} --out {}`, or pass --data)",
            run.display(),
            task_of(subtask).name(),
            subtask.name(),
            method.name(),
            run.display()
        )));
    };
    let data = data_root.join(subtask.name());
    if !data.join("meta").is_dir() {
        return Ok(Err(format!(
            "no trained run at {} and no dataset at {} to train it from",
            run.display(),
            data.display()
        )));
    }
    let task = task_of(subtask);
    let net_preset = match args.preset {
        PresetArg::Sim => gcda_policy::method::Preset::Sim,
        PresetArg::Paper => gcda_policy::method::Preset::Paper,
    };
    let mut opts =
        gcda_train::TrainOptions::defaults(data, task, subtask, net_preset, method, run.to_path_buf());
    opts.progress = true;
    opts.resume = run.exists();
    if subtask.spec().needs_nsc {
        let all = task.spec().subtasks;
        let next = all
            .iter()
            .position(|s| *s == subtask)
            .and_then(|k| all.get(k + 1))
            .map(|s| data_root.join(s.name()));
        match next {
            Some(n) if n.join("meta").is_dir() => opts.next_data = Some(n),
            _ => {
                return Ok(Err(format!(
                    "{}'s next-step classifier needs the next subtask's demonstrations under {}",
                    subtask.name(),
                    data_root.display()
                )));
            }
        }
    }
    gcda_train::check_options(&opts)?;
    println!(
        "training {} / {} into {}{}",
        method.name(),
        subtask.name(),
        run.display(),
        if opts.resume { " (resuming)" } else { "" }
    );
    let summary = gcda_train::train(&opts).with_context(|| format!("training into {}", run.display()))?;
    if !summary.complete {
        return Ok(Err(format!("training into {} stopped early", run.display())));
    }
    Ok(Ok(()))
}

/// Runs the missing trials of one cell into its result file and summarises it.
fn evaluate_cell(
    args: &AblationArgs,
    method: Method,
    subtask: SubtaskId,
    run: &Path,
    scene: &CollectConfig,
) -> anyhow::Result<Cell> {
    let preset = args.preset.preset();
    let policy = TrainedPolicy::load_for(run, &preset, &gcda_nn::cpu_device())
        .with_context(|| format!("loading {}", run.display()))?;
    let m = policy.manifest();
    if m.method != method || m.subtask != subtask {
        bail!(
            "{}: policy.json is a run of method `{}` on `{}`, but this cell is `{}` on `{}`",
            run.display(),
            m.method.name(),
            m.subtask.name(),
            method.name(),
            subtask.name()
        );
    }
    args.controller.check(&[subtask])?;
    let task = task_of(subtask);
    let settings: Settings = [
        ("task", task.name().to_string()),
        ("subtask", subtask.name().to_string()),
        ("method", method.name().to_string()),
        ("models", run.display().to_string()),
        // Every file of the run: its trials are never mixed with those of a run retrained in place.
        ("models_sha256", gcda_train::dataset_fingerprint(run)?),
        ("seed", args.seed.to_string()),
        ("preset", preset.name.to_string()),
        ("max_steps", args.max_steps.to_string()),
        ("idle_arm", args.controller.idle_arm.to_string()),
        ("close_at", format!("{:?}", args.controller.close_at)),
        ("atc_frames", args.controller.atc_frames.to_string()),
        ("success_detector", args.success_detector.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let path = args
        .out
        .join("cells")
        .join(method.name())
        .join(format!("{}.jsonl", subtask.name()));
    let mut store = TrialStore::open(&path, &settings)?;
    for (i, t) in store.trials().iter().enumerate() {
        let expected = gcda_sim::collect::episode_seed(args.seed, i);
        if t.seed != expected {
            bail!(
                "{}: trial {} has scene seed {}, expected {expected} (from --seed {})",
                path.display(),
                i + 1,
                t.seed,
                args.seed
            );
        }
    }
    let start = store.trials().len();
    if start < args.trials {
        println!(
            "{} / {}: trials {}..{} of {}",
            method.name(),
            subtask.name(),
            start + 1,
            args.trials,
            path.display()
        );
        let mut provider = TrainedProvider::from_policies(vec![policy]);
        gcda_eval::closed_loop_trials(
            task,
            &[subtask],
            &mut provider,
            &TrialOptions {
                seed: args.seed,
                start,
                trials: args.trials,
                progress: true,
                trace: None,
                record: None,
                oracle_gaze: false,
                expert_global: false,
                success_detector: args.success_detector,
                controller: ControllerConfig {
                    max_steps: args.max_steps,
                    ..args.controller.config(preset)
                },
                scene,
            },
            &mut store,
        )?;
    }
    let trials = &store.trials()[..args.trials.min(store.trials().len())];
    Ok(Cell::evaluated(method.name(), subtask, trials))
}
