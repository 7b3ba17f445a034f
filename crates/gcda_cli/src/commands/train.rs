//! `gcda train`: every network Table I gives one subtask, the paper's recipe, one run directory.

use anyhow::Context;
use clap::{Args, ValueEnum};
use gcda_policy::Method;
use gcda_policy::method::Preset;
use gcda_train::{NetworkKind, Schedule, TrainOptions};
use gcda_types::{SubtaskId, TaskId};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// A network-size preset name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum NetPresetArg {
    /// CPU-friendly networks for the `sim` camera preset (fovea 128x72) and a short schedule.
    Sim,
    /// The paper's networks (fovea 320x180) and its 300/500 epochs.
    Paper,
    /// Test-size networks (any image size), 2 epochs: checks a pipeline in seconds.
    Tiny,
}

impl NetPresetArg {
    fn preset(self) -> Preset {
        match self {
            NetPresetArg::Sim => Preset::Sim,
            NetPresetArg::Paper => Preset::Paper,
            NetPresetArg::Tiny => Preset::Tiny,
        }
    }
}

/// Arguments of `gcda train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Dataset of the subtask (LeRobot v3.0 with the gcda columns, e.g. from `gcda sim collect`).
    #[arg(long)]
    pub data: PathBuf,
    /// Task (`banana`, `pick-coin`, `move-bowl`).
    #[arg(long)]
    pub task: TaskId,
    /// Subtask (kebab-case, e.g. `grasp-neck`).
    #[arg(long)]
    pub subtask: SubtaskId,
    /// Network preset.
    #[arg(long, value_enum, default_value_t = NetPresetArg::Sim)]
    pub preset: NetPresetArg,
    /// Method of the paper's ablation table (`gc-da`, `nogc-global`, `nogc-local`, `nogc-both`,
    /// `reactive`, `reactive-nogc`, `traj`, `dual-resolution`).
    #[arg(long, default_value = "gc-da")]
    pub method: Method,
    /// Run directory: a new or empty folder (one that already holds a run needs --resume; a
    /// dataset directory or a folder of other files is refused).
    #[arg(long)]
    pub out: PathBuf,
    /// Train only these networks (comma-separated: gaze,global,local,atc,nsc,case).
    #[arg(long, value_delimiter = ',')]
    pub only: Option<Vec<NetworkKind>>,
    /// Continue an interrupted run in --out (same dataset, config and seed).
    #[arg(long)]
    pub resume: bool,
    /// The next subtask's dataset, for the next-step classifier (ReachRight/ReachLeft; refused
    /// for a subtask without one).
    #[arg(long)]
    pub next_data: Option<PathBuf>,
    /// Run seed (split, batch order, augmentation).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Epochs of every network (at least 1), overriding the preset's schedule.
    #[arg(long, value_parser = super::parse_count)]
    pub epochs: Option<usize>,
    /// Multiplies the preset's learning rates (above 0; paper: 1e-5 action networks and
    /// classifiers, 1e-4 gaze; sim: 1e-3 for all).
    #[arg(long, default_value_t = 1.0, value_parser = super::parse_positive, allow_negative_numbers = true)]
    pub lr_scale: f64,
    /// Statistics the global network's goal target is normalised with: `goal-frames` (the
    /// goals' own spread, so a few millimetres of grasp height weigh in the loss) or `all-frames`
    /// (the state's statistics over all frames).
    #[arg(long, default_value_t = gcda_train::GoalStatistics::default())]
    pub goal_statistics: gcda_train::GoalStatistics,
    /// How a goal-conditioned trajectory's states are normalised: `absolute` (as states) or
    /// `goal-relative` (each state minus the goal, with the statistics of the demonstrations at
    /// the same number of steps before their goal; decoded against the predicted goal).
    #[arg(long, default_value_t = gcda_train::TrajectoryStatistics::default())]
    pub trajectory_statistics: gcda_train::TrajectoryStatistics,
    /// What the networks that predict actions learn for each gripper: `delta` (the change of
    /// the command, the paper's action) or `absolute` (the next command, sent as its difference
    /// from the current one).
    #[arg(long, default_value_t = gcda_train::GripperAction::default())]
    pub gripper_action: gcda_train::GripperAction,
    /// Crop-position shift of the foveated image in training, standard deviation per axis in raw
    /// pixels, within the dataset's margin (`gcda sim collect --fovea-margin`; without one no
    /// crop moves). The gaze input moves with the crop, as the predicted gaze's error moves both
    /// at run time. 0 disables it.
    #[arg(long, default_value_t = gcda_train::AugmentConfig::default().crop_shift_px, value_parser = super::parse_non_negative_f32)]
    pub crop_shift_px: f32,
    /// Probability of erasing one random rectangle (2-33 % of the image) per eye in every
    /// training image (random erasing); the gaze predictor's images only with `--erase-gaze
    /// true`. A few-pixel target (PickCoin's coin) can be erased with it. 0 disables it.
    #[arg(long, default_value_t = gcda_train::AugmentConfig::default().erase_prob, value_parser = super::parse_probability)]
    pub erase_prob: f32,
    /// Whether random erasing also applies to the gaze predictor's global image (`true`: the
    /// paper's augmentation of every network; `false`, the default: photometric jitter only, so no
    /// rectangle hides the few-pixel gaze target from one eye).
    #[arg(long, default_value_t = gcda_train::AugmentConfig::default().erase_gaze, action = clap::ArgAction::Set)]
    pub erase_gaze: bool,
    /// Photometric jitter of every training image (brightness, contrast and saturation within
    /// ±20 %, hue within ±0.05 of a turn, the same for both eyes), as the paper augments; `false`
    /// trains on the recorded colours.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub jitter: bool,
    /// Largest hue shift of the photometric jitter, in turns of the colour circle (0.5: any hue;
    /// the default 0.05 keeps a yellow banana yellow). A larger shift shows the networks cloths
    /// and objects in colours the demonstrations never had.
    #[arg(long, default_value_t = gcda_train::AugmentConfig::default().hue, value_parser = super::parse_hue)]
    pub hue_jitter: f32,
    /// Translate the gaze predictor's global image in training by up to this many global-image
    /// pixels per axis (uniform, both eyes alike), the recorded gaze moved with it, so that the
    /// predictor sees its target move across the image and not only the few pixels it moves
    /// between scenes. 0 (the paper) disables it.
    #[arg(long, default_value_t = gcda_train::AugmentConfig::default().gaze_shift_px)]
    pub gaze_shift_px: u32,
    /// Weight of the gaze predictor's keypoint loss, added to the paper's NLL: a cross-entropy
    /// that pulls the softmax of its first two feature points onto the recorded left and right
    /// gaze. Without it (0, the paper's loss) the predictor learns the cues that late frames give
    /// away and not the target itself, and answers the mean gaze on an episode's first frame.
    #[arg(long, default_value_t = gcda_policy::gaze::KEYPOINT_LOSS_WEIGHT, value_parser = super::parse_non_negative_f32, allow_negative_numbers = true)]
    pub gaze_keypoint_loss: f32,
    /// Share of the gaze predictor's training frames from the global phase (the hand not yet in
    /// the fovea), reached by repeating them; 0 trains on every frame once (the paper). Where the
    /// local phase is most of an episode the predictor otherwise learns to look at the hand, which
    /// at the first frame, where the global network plans, is far from the target.
    #[arg(long, default_value_t = gcda_train::GAZE_GLOBAL_SHARE, value_parser = super::parse_share, allow_negative_numbers = true)]
    pub gaze_global_share: f32,
    /// Share of the reactive local-action network's training frames whose hand is more than 10 mm
    /// beside its goal, reached by repeating them; 0 (the paper) trains on every frame once. Once a
    /// demonstrator's hand is over its target it only descends, closes and lifts, so most local
    /// frames ask for no sideways motion and a network can learn to stand where the hand is.
    #[arg(long, default_value_t = 0.0, value_parser = super::parse_share, allow_negative_numbers = true)]
    pub local_beside_share: f32,
    /// Also feed the right wrist's force/torque to the local-action network (as the paper does
    /// for Peel*, where it is always on). Departs from the paper: for PickCoin, whose grasp
    /// starts when the fingers meet the table, a contact the F/T feels and the fovea hardly shows.
    #[arg(long)]
    pub local_force_torque: bool,
    /// Train without verifying the datasets first. By default every file that `meta/gcda.json`
    /// records is checked against its SHA-256 (--data and --next-data) and a dataset that does not
    /// match is refused: one read of the bytes, the cheapest check that sees a changed value,
    /// where `gcda dataset validate` also decodes every frame. A dataset not written by gcda
    /// records no checksums; it trains with a warning.
    #[arg(long)]
    pub skip_validation: bool,
    /// Stop after this many epochs in this invocation (to test --resume).
    #[arg(long, hide = true)]
    pub stop_after: Option<usize>,
}

/// Verifies the checksums of the dataset of option `flag` at `path` (see `--skip-validation`).
fn verify(flag: &str, path: &Path) -> anyhow::Result<()> {
    // The metadata is checked whenever a dataset opens, with or without --skip-validation, so a
    // failure there gets no advice to skip.
    let ds = gcda_data::Dataset::open(path).with_context(|| format!("{flag} {}", path.display()))?;
    let verified = gcda_data::verify_dataset_checksums(&ds).with_context(|| {
        format!(
            "{flag} {} does not validate (see `gcda dataset validate`); pass --skip-validation to train on it anyway",
            path.display()
        )
    })?;
    if !verified {
        tracing::warn!(
            "{flag} {}: no checksums (not written by gcda): a changed value cannot be detected",
            path.display()
        );
    }
    Ok(())
}

/// Runs `gcda train`.
pub fn run(args: &TrainArgs) -> anyhow::Result<ExitCode> {
    let preset = args.preset.preset();
    let mut schedule = Schedule::for_preset(preset, args.subtask);
    if let Some(e) = args.epochs {
        schedule = schedule.with_epochs(e);
    }
    schedule.gaze_lr *= args.lr_scale;
    schedule.action_lr *= args.lr_scale;
    schedule.classifier_lr *= args.lr_scale;
    let opts = TrainOptions {
        data: args.data.clone(),
        next_data: args.next_data.clone(),
        task: args.task,
        subtask: args.subtask,
        preset,
        method: args.method,
        out: args.out.clone(),
        only: args.only.clone(),
        resume: args.resume,
        seed: args.seed,
        schedule: Some(schedule),
        progress: true,
        stop_after: args.stop_after,
        goal_statistics: args.goal_statistics,
        trajectory_statistics: args.trajectory_statistics,
        gripper_action: args.gripper_action,
        augment: {
            let augment = gcda_train::AugmentConfig {
                crop_shift_px: args.crop_shift_px,
                erase_prob: args.erase_prob,
                erase_gaze: args.erase_gaze,
                gaze_shift_px: args.gaze_shift_px,
                hue: args.hue_jitter,
                ..Default::default()
            };
            if args.jitter {
                augment
            } else {
                augment.without_jitter()
            }
        },
        gaze_keypoint_loss: args.gaze_keypoint_loss,
        gaze_global_share: args.gaze_global_share,
        local_beside_share: args.local_beside_share,
        local_force_torque: args.local_force_torque,
    };
    // Options first (cheap), then the datasets' checksums, then the decode.
    gcda_train::check_options(&opts)?;
    if !args.skip_validation {
        verify("--data", &args.data)?;
        if let Some(next) = &args.next_data {
            verify("--next-data", next)?;
        }
    }
    let started = std::time::Instant::now();
    let summary =
        gcda_train::train(&opts).map_err(|e| {
            // A resume repeats the settings that diverged: say what to do instead.
            let hint = if matches!(e, gcda_train::TrainError::Diverged { .. }) {
                format!(
                    "; the networks finished before it are kept in {}: train again into another --out with other settings (a lower --lr-scale), or delete it",
                    args.out.display()
                )
            } else {
                String::new()
            };
            anyhow::Error::new(e).context(format!("training into {}{hint}", args.out.display()))
        })?;
    println!("{}", summary.to_markdown());
    println!(
        "run directory: {} ({:.0} s){}",
        args.out.display(),
        started.elapsed().as_secs_f64(),
        if summary.complete {
            ""
        } else {
            " — stopped early; continue with --resume"
        }
    );
    Ok(ExitCode::SUCCESS)
}
