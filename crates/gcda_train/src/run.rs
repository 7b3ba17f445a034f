//! `gcda train`: every network Table I gives one subtask, trained the paper's way into one run
//! directory, with a summary of the validation metrics the paper reports.
//!
//! Which networks (Table I, [`gcda_types::SubtaskSpec`]): the gaze predictor always; the
//! global-action network unless the subtask is hand-crafted; the local-action network for
//! Global->Local / Local->Global subtasks (one per hard-to-reach case when the data has the
//! FromLeft/FromRight cases, plus the case classifier); the ATC where Table I says "ATC"; the NSC
//! where it says "NSC" (it needs `next_data`, the next subtask's demonstrations: the paper trains
//! it on foveated images of ReachRight vs PeelRight).
//!
//! Which frames (appendix "Model training"): the global network on every step `t < T`, the local
//! network only on steps labelled local, the ATC on every labelled frame (class 0 = global,
//! 1 = local), the gaze predictor on every frame, the case classifier on every frame labelled with
//! its episode's case, the NSC on every frame of both subtasks (0 = this subtask, 1 = next).

use crate::augment::{AugmentConfig, translated_gazes};
use crate::batch::{
    GoalStatistics, GripperAction, ImageSource, Item, LoaderSpec, Normalizers, TrajectoryStatistics,
    fit_normalizers,
};
use crate::data::SubtaskData;
use crate::error::{Result, TrainError, io};
use crate::fit::{FitConfig, FitEnd, FitState, LrDecay, fit, progress_bar};
use crate::jobs::{ClassifierJob, GazeJob, GlobalJob, Job, LocalJob};
use crate::metrics::MetricsLog;
use crate::rundir::{RunDir, RunManifest, dataset_fingerprint, write_atomic};
use crate::split::EpisodeSplit;
use gcda_policy::Method;
use gcda_policy::bundle::{Architecture, NetworkEntry, POLICY_FILE, PolicyManifest, Role};
use gcda_policy::classifier::ConvClassifierConfig;
use gcda_policy::method::{ActionKind, LocalNetConfig, NetworkPlan, Preset};
use gcda_types::{ActionTypeLabel, HardToReachCase, SubtaskId, TaskId};
use indicatif::MultiProgress;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A network a subtask may need.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NetworkKind {
    /// Gaze predictor.
    Gaze,
    /// Global-action network.
    Global,
    /// Local-action network(s).
    Local,
    /// Action-type classifier.
    Atc,
    /// Next-step classifier.
    Nsc,
    /// Hard-to-reach case classifier.
    Case,
}

impl NetworkKind {
    /// All kinds, in training order.
    pub const ALL: [NetworkKind; 6] = [
        NetworkKind::Gaze,
        NetworkKind::Atc,
        NetworkKind::Nsc,
        NetworkKind::Case,
        NetworkKind::Global,
        NetworkKind::Local,
    ];

    /// The `--only` name.
    pub fn name(self) -> &'static str {
        match self {
            NetworkKind::Gaze => "gaze",
            NetworkKind::Global => "global",
            NetworkKind::Local => "local",
            NetworkKind::Atc => "atc",
            NetworkKind::Nsc => "nsc",
            NetworkKind::Case => "case",
        }
    }
}

impl std::str::FromStr for NetworkKind {
    type Err = TrainError;
    fn from_str(s: &str) -> Result<Self> {
        NetworkKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| TrainError::Config {
                field: "only",
                message: format!(
                    "unknown network `{s}`; expected one of gaze, global, local, atc, nsc, case"
                ),
            })
    }
}

/// [`TrainOptions::gaze_global_share`]'s default: half of the gaze predictor's training frames
/// from the global phase. Measured on PickCoin (1,500 demonstrations, docs/benchmarks.md): on
/// every frame once the predictor's first-frame error stays above the constant predictor's while
/// its all-frames error falls (gcda: 27.7 against 20.6 px, 11.3 over all frames); with half from
/// the global phase and the images unerased ([`crate::AugmentConfig::erase_gaze`]) it is 10.7 px
/// at the first frame and 9.0 over all frames. The PyTorch twin agrees (19.0 against 12.2 px).
pub const GAZE_GLOBAL_SHARE: f32 = 0.5;

/// The largest [`TrainOptions::gaze_global_share`] and [`TrainOptions::local_beside_share`] (at a
/// share near 1 the repeated frames would be repeated without bound).
pub const MAX_REPEAT_SHARE: f32 = 0.9;

/// `items` with the items that `is_global` picks repeated until they are `share` of the whole
/// (rounded; each repeated the same number of times, the first ones once more for the rest).
/// Unchanged where they already are, where `share` is 0, or where either kind is absent.
fn with_share(items: Vec<Item>, is_global: impl Fn(&Item) -> bool, share: f32) -> Vec<Item> {
    let global: Vec<Item> = items.iter().filter(|it| is_global(it)).copied().collect();
    let others = items.len() - global.len();
    if share <= 0.0 || global.is_empty() || others == 0 {
        return items;
    }
    let share = f64::from(share.min(MAX_REPEAT_SHARE));
    let want = (share / (1.0 - share) * others as f64).round() as usize;
    if want <= global.len() {
        return items;
    }
    let n = global.len();
    let mut out = items;
    out.extend((n..want).map(|k| Item {
        copy: (k / n) as u32,
        ..global[k % n]
    }));
    out
}

/// Epochs and learning rates per network.
///
/// `paper`: the paper's recipe — 500 epochs for GraspNeck/Reach* and 300 for the other subtasks,
/// lr 1e-5 for the action networks and 1e-4 for the gaze predictor (appendix "Model training").
/// Paper-silent: the classifiers (ATC, NSC, case) get the action networks' lr and epochs.
///
/// `sim`: a short CPU schedule that fits a 200-demonstration GraspNeck run into 20 minutes on a
/// 2-core machine. It takes ~1/100 of the paper's optimiser steps, so every network starts at lr
/// 1e-3 and decays by cosine to 1% of it (paper-silent): at 1e-5 and 1e-4 the ATC had not left its
/// class prior after 4 epochs (78% = the share of local frames) and the goal error was still 110 mm
/// / 31 mm; at a constant 1e-3 the validation goal error jumped between 17 and 21 mm from epoch 6 on
/// (measured on a 110-demo set). The gaze predictor at the paper's 1e-4 collapsed to a constant on
/// PickCoin (120 demos: 4.70% of the width after 7 epochs, flat from epoch 1; 1e-3: 4.06% after 7,
/// 2.55% after 20) and was no better on GraspNeck (220 demos, 6 epochs: 1.66% at 1e-4, 1.53% at
/// 1e-3); docs/benchmarks.md has the training figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    /// Gaze predictor epochs.
    pub gaze: usize,
    /// Global / local action network epochs.
    pub action: usize,
    /// Global action network epochs where they differ from `action` (`None`: `action`). The
    /// quickstart sets it lower than `action`: the global network's best validation loss comes
    /// early, and its later epochs are a large share of the training time.
    #[serde(default)]
    pub global: Option<usize>,
    /// ATC / NSC / case classifier epochs.
    pub classifier: usize,
    /// Gaze predictor learning rate.
    pub gaze_lr: f64,
    /// Action network learning rate.
    pub action_lr: f64,
    /// Classifier learning rate.
    pub classifier_lr: f64,
    /// Learning-rate decay over each network's run.
    pub decay: LrDecay,
}

impl Schedule {
    /// The schedule of `preset` for `subtask`.
    pub fn for_preset(preset: Preset, subtask: SubtaskId) -> Self {
        match preset {
            Preset::Paper => {
                let long = matches!(
                    subtask,
                    SubtaskId::GraspNeck | SubtaskId::ReachRight | SubtaskId::ReachLeft
                );
                let e = if long { 500 } else { 300 };
                Self {
                    gaze: e,
                    action: e,
                    global: None,
                    classifier: e,
                    gaze_lr: 1e-4,
                    action_lr: 1e-5,
                    classifier_lr: 1e-5,
                    decay: LrDecay::Constant,
                }
            }
            Preset::Sim => Self {
                gaze: 6,
                action: 8,
                global: None,
                classifier: 3,
                gaze_lr: 1e-3,
                action_lr: 1e-3,
                classifier_lr: 1e-3,
                decay: LrDecay::Cosine { final_fraction: 0.01 },
            },
            Preset::Tiny => Self {
                gaze: 2,
                action: 2,
                global: None,
                classifier: 2,
                gaze_lr: 1e-3,
                action_lr: 1e-3,
                classifier_lr: 1e-3,
                decay: LrDecay::Constant,
            },
        }
    }

    /// The same schedule with every network trained for `epochs`.
    pub fn with_epochs(self, epochs: usize) -> Self {
        Self {
            gaze: epochs,
            action: epochs,
            global: None,
            classifier: epochs,
            ..self
        }
    }

    fn epochs(&self, kind: NetworkKind) -> usize {
        match kind {
            NetworkKind::Gaze => self.gaze,
            NetworkKind::Global => self.global.unwrap_or(self.action),
            NetworkKind::Local => self.action,
            NetworkKind::Atc | NetworkKind::Nsc | NetworkKind::Case => self.classifier,
        }
    }

    fn lr(&self, kind: NetworkKind) -> f64 {
        match kind {
            NetworkKind::Gaze => self.gaze_lr,
            NetworkKind::Global | NetworkKind::Local => self.action_lr,
            NetworkKind::Atc | NetworkKind::Nsc | NetworkKind::Case => self.classifier_lr,
        }
    }
}

/// What `gcda train` was asked to do.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// The subtask's dataset.
    pub data: PathBuf,
    /// The next subtask's dataset (NSC only).
    pub next_data: Option<PathBuf>,
    /// Task.
    pub task: TaskId,
    /// Subtask.
    pub subtask: SubtaskId,
    /// Network size preset.
    pub preset: Preset,
    /// Method of the ablation table.
    pub method: Method,
    /// Run directory.
    pub out: PathBuf,
    /// Train only these networks (`None`: every network the subtask needs).
    pub only: Option<Vec<NetworkKind>>,
    /// Continue an interrupted run.
    pub resume: bool,
    /// Run seed.
    pub seed: u64,
    /// Epochs and learning rates (`None`: [`Schedule::for_preset`]).
    pub schedule: Option<Schedule>,
    /// Show progress bars.
    pub progress: bool,
    /// Stop after this many epochs in total in this invocation (tests of resume).
    pub stop_after: Option<usize>,
    /// Statistics of the global network's goal target.
    pub goal_statistics: GoalStatistics,
    /// Statistics of a goal-conditioned trajectory's states.
    pub trajectory_statistics: TrajectoryStatistics,
    /// The form of the action's gripper values (paper: delta).
    pub gripper_action: GripperAction,
    /// Augmentation of training images (photometric jitter, erasing, crop shift).
    pub augment: AugmentConfig,
    /// Weight of the gaze predictor's keypoint loss
    /// ([`GazePredictorConfig::keypoint_loss_weight`]; 0 is the paper's NLL alone; the presets use
    /// [`gcda_policy::gaze::KEYPOINT_LOSS_WEIGHT`]).
    pub gaze_keypoint_loss: f32,
    /// Share of the gaze predictor's training frames drawn from the global phase (frames labelled
    /// global: the hand is not yet in the fovea), reached by repeating those frames; 0 trains on
    /// every frame once (the paper). Why: where the local phase is most of an episode (PickCoin:
    /// 87 % of the frames) the hand sits at the gaze in nearly every frame, and the predictor
    /// learns to look at the hand, which at the first frame, where the global network plans, is
    /// far from the target ([`GAZE_GLOBAL_SHARE`]).
    pub gaze_global_share: f32,
    /// Share of the reactive local-action network's training frames whose acting hand is more
    /// than 10 mm beside (horizontally) its goal, reached by repeating them; 0 (the default, the
    /// paper) trains on every frame once. Why: once a demonstrator's hand is over its target it
    /// only descends, closes and lifts, so most local frames ask for no sideways motion
    /// (PickCoin, 360 demonstrations aiming up to 30 mm beside the coin: median 0.5 mm, 26 % of
    /// the frames beyond 10 mm), and in closed loop a PickCoin network stands where the hand is.
    pub local_beside_share: f32,
    /// Feed the right wrist's force/torque to the local-action network of a subtask whose Table I
    /// row does not (the paper feeds it to Peel* only, where it is always on). Departs from the
    /// paper; for PickCoin, whose expert closes when the fingers meet the table: the F/T feels
    /// that contact (about -0.9 N against 0.05 N of noise), the fovea shows it within a pixel.
    pub local_force_torque: bool,
}

impl TrainOptions {
    /// `gcda train`'s defaults for `method` on `subtask`: every network the subtask needs, the
    /// preset's schedule, seed 0, no progress bars, no departures from the paper beyond those the
    /// defaults document (goal statistics, goal-relative trajectory states, crop shift, the gaze
    /// keypoint loss).
    pub fn defaults(
        data: PathBuf,
        task: TaskId,
        subtask: SubtaskId,
        preset: Preset,
        method: Method,
        out: PathBuf,
    ) -> Self {
        Self {
            data,
            next_data: None,
            task,
            subtask,
            preset,
            method,
            out,
            only: None,
            resume: false,
            seed: 0,
            schedule: Some(Schedule::for_preset(preset, subtask)),
            progress: false,
            stop_after: None,
            goal_statistics: GoalStatistics::default(),
            trajectory_statistics: TrajectoryStatistics::default(),
            gripper_action: GripperAction::default(),
            augment: AugmentConfig::default(),
            gaze_keypoint_loss: gcda_policy::gaze::KEYPOINT_LOSS_WEIGHT,
            gaze_global_share: GAZE_GLOBAL_SHARE,
            local_beside_share: 0.0,
            local_force_torque: false,
        }
    }

    /// Whether the local-action network gets the right wrist's force/torque (Table I's Peel*, or
    /// [`TrainOptions::local_force_torque`]).
    pub fn local_uses_force_torque(&self) -> bool {
        self.subtask.spec().uses_force_torque || self.local_force_torque
    }

    /// Whether network `kind` is among those [`TrainOptions::only`] asks for (all when unset).
    pub fn trains(&self, kind: NetworkKind) -> bool {
        self.only.as_ref().is_none_or(|o| o.contains(&kind))
    }
}

/// The training configuration recorded in the run manifest (a resume must match it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Task name.
    pub task: String,
    /// Subtask name.
    pub subtask: String,
    /// Preset.
    pub preset: Preset,
    /// Method.
    pub method: Method,
    /// Networks trained, by checkpoint name.
    pub networks: Vec<String>,
    /// Epochs and learning rates.
    pub schedule: Schedule,
    /// Validation fraction of episodes (paper-silent: 10%).
    pub val_fraction: f64,
    /// Augmentation of training images.
    pub augment: AugmentConfig,
    /// The next subtask's dataset (NSC).
    pub next_data: Option<PathBuf>,
    /// Statistics of the global network's goal target (manifests without it: all frames).
    #[serde(default = "GoalStatistics::legacy")]
    pub goal_statistics: GoalStatistics,
    /// Statistics of a goal-conditioned trajectory's states (manifests without it: absolute).
    #[serde(default = "TrajectoryStatistics::legacy")]
    pub trajectory_statistics: TrajectoryStatistics,
    /// The form of the action's gripper values (manifests without it: delta).
    #[serde(default)]
    pub gripper_action: GripperAction,
    /// [`TrainOptions::gaze_global_share`] (manifests without it: 0, every frame once).
    #[serde(default)]
    pub gaze_global_share: f32,
    /// [`TrainOptions::local_beside_share`] (manifests without it: 0, every frame once).
    #[serde(default)]
    pub local_beside_share: f32,
}

/// One network's line in the summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NetworkSummary {
    /// Checkpoint name (`gaze`, `global`, `local`, `local-from-left`, `atc`, ...).
    pub name: String,
    /// Its final state (epochs, best epoch, metrics, time).
    pub state: FitState,
}

impl NetworkSummary {
    /// The best-epoch validation metrics as `name value, ...` with `decimals` digits.
    pub fn best_val_text(&self, decimals: usize) -> String {
        let m: Vec<String> = self
            .state
            .best_val
            .iter()
            .map(|(k, v)| format!("{k} {v:.decimals$}"))
            .collect();
        m.join(", ")
    }
}

/// `summary.json` of a run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainSummary {
    /// The run directory.
    pub run: PathBuf,
    /// The configuration.
    pub config: TrainConfig,
    /// Episodes in the training split.
    pub train_episodes: usize,
    /// Episodes in the validation split.
    pub val_episodes: usize,
    /// Every network trained.
    pub networks: Vec<NetworkSummary>,
    /// Whether every network finished (false when stopped early).
    pub complete: bool,
}

impl TrainSummary {
    /// A best-epoch validation metric of a network.
    pub fn best(&self, network: &str, metric: &str) -> Option<f64> {
        self.networks
            .iter()
            .find(|n| n.name == network)?
            .state
            .best_val
            .iter()
            .find(|(k, _)| k == metric)
            .map(|(_, v)| *v)
    }

    /// The summary as a markdown table.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "# Training run: {} / {} ({}, {})\n\n{} training / {} validation episodes. Metrics on the validation split at the best epoch (lowest validation loss).\n\n| network | epochs | best epoch | steps | time (s) | validation metrics |\n|---|---|---|---|---|---|\n",
            self.config.task,
            self.config.subtask,
            self.config.method.paper_label(),
            match self.config.preset {
                Preset::Paper => "paper",
                Preset::Sim => "sim",
                Preset::Tiny => "tiny",
            },
            self.train_episodes,
            self.val_episodes
        );
        for n in &self.networks {
            s.push_str(&format!(
                "| {} | {}/{} | {} | {} | {:.0} | {} |\n",
                n.name,
                n.state.epochs_done,
                n.state.epochs,
                n.state.best_epoch,
                n.state.steps,
                n.state.seconds,
                n.best_val_text(4)
            ));
        }
        s.push_str("\nCurves: `curves/<network>_<metric>.png`. Raw values: `metrics.csv`.\n");
        s
    }
}

fn config_error(field: &'static str, message: String) -> TrainError {
    TrainError::Config { field, message }
}

/// A network to train: its checkpoint name and how to build it.
enum Plan {
    Gaze(GazeJob),
    Global(GlobalJob),
    Local(LocalJob),
    Classifier(ClassifierJob),
}

struct Planned {
    name: String,
    kind: NetworkKind,
    role: Role,
    plan: Plan,
    image: ImageSource,
    train: Vec<Item>,
    val: Vec<Item>,
    max_len: usize,
}

fn check_wh(what: &str, config: [usize; 2], data: [usize; 2], adopt: bool) -> Result<[usize; 2]> {
    if adopt || config == data {
        return Ok(data);
    }
    Err(config_error(
        "preset",
        format!(
            "{what}: the preset expects {}x{}, the dataset has {}x{}; collect with the matching --preset",
            config[0], config[1], data[0], data[1]
        ),
    ))
}

/// The networks of `subtask` that `--only` may name (Table I).
fn has_network(subtask: SubtaskId, kind: NetworkKind) -> bool {
    let spec = subtask.spec();
    match kind {
        NetworkKind::Gaze => true,
        NetworkKind::Global => spec.has_global(),
        NetworkKind::Local => spec.has_local(),
        NetworkKind::Atc => spec.needs_atc,
        NetworkKind::Nsc => spec.needs_nsc,
        NetworkKind::Case => spec.has_hard_to_reach_cases,
    }
}

/// Refuses options that cannot mean anything, before any data is read ([`train`] calls it
/// first): a subtask of another task or without networks, `--only` naming a network the subtask
/// does not have, `next_data` for a subtask without a next-step classifier or at a path that is
/// not a directory, an absolute gripper target where no trained network predicts actions, the gaze
/// predictor's erasing switched off or its translation switched on where it is not trained, and an
/// `out` that [`RunDir::check_new`] refuses (unless resuming).
pub fn check_options(opts: &TrainOptions) -> Result<()> {
    let spec = opts.subtask.spec();
    if !opts.task.spec().subtasks.contains(&opts.subtask) {
        return Err(config_error(
            "subtask",
            format!(
                "`{}` is not a subtask of task `{}`",
                opts.subtask.name(),
                opts.task.name()
            ),
        ));
    }
    if !spec.has_global() {
        return Err(config_error(
            "subtask",
            format!(
                "`{}` is hand-crafted: it has no networks to train",
                opts.subtask.name()
            ),
        ));
    }
    for (field, share) in [
        ("gaze_global_share", opts.gaze_global_share),
        ("local_beside_share", opts.local_beside_share),
    ] {
        if !(0.0..=MAX_REPEAT_SHARE).contains(&share) {
            return Err(config_error(
                field,
                format!("{share} is not a share in [0, {MAX_REPEAT_SHARE}]"),
            ));
        }
    }
    if let Some(only) = &opts.only
        && let Some((_, twice)) = only.iter().enumerate().find(|(i, k)| only[..*i].contains(k))
    {
        return Err(config_error("only", format!("`{}` is named twice", twice.name())));
    }
    if let Some(bad) = opts
        .only
        .iter()
        .flatten()
        .find(|k| !has_network(opts.subtask, **k))
    {
        return Err(config_error(
            "only",
            format!(
                "`{}` has no {} network (Table I)",
                opts.subtask.name(),
                bad.name()
            ),
        ));
    }
    if let Some(next) = &opts.next_data {
        if !spec.needs_nsc {
            return Err(config_error(
                "next_data",
                format!(
                    "`{}` has no next-step classifier, so it has no use for the next subtask's dataset",
                    opts.subtask.name()
                ),
            ));
        }
        if !next.is_dir() {
            return Err(config_error(
                "next_data",
                format!("{}: no such dataset directory", next.display()),
            ));
        }
    }
    if !(opts.augment.crop_shift_px.is_finite() && opts.augment.crop_shift_px >= 0.0) {
        return Err(config_error(
            "augment.crop_shift_px",
            format!(
                "{} px: expected a finite standard deviation of at least 0",
                opts.augment.crop_shift_px
            ),
        ));
    }
    if opts.augment.erase_gaze && !opts.trains(NetworkKind::Gaze) {
        return Err(config_error(
            "augment.erase_gaze",
            "the gaze predictor is not trained here (--only), so its erasing cannot be switched on".into(),
        ));
    }
    if opts.augment.gaze_shift_px > 0 && !opts.trains(NetworkKind::Gaze) {
        return Err(config_error(
            "augment.gaze_shift_px",
            "the gaze predictor is not trained here (--only), so its image cannot be translated".into(),
        ));
    }
    if opts.gripper_action != GripperAction::Delta {
        let sw = opts.method.switches();
        let acts =
            (spec.has_local() && sw.local_kind == ActionKind::Reactive && opts.trains(NetworkKind::Local))
                || (sw.global_kind == ActionKind::Reactive && opts.trains(NetworkKind::Global));
        if !acts {
            return Err(config_error(
                "gripper_action",
                format!(
                    "no network trained here predicts actions (`{}` with method `{}`): only reactive networks have a gripper action",
                    opts.subtask.name(),
                    opts.method.name()
                ),
            ));
        }
    }
    if opts.goal_statistics != GoalStatistics::default() {
        let gc = opts.method.switches().global_goal_conditioned;
        if !(gc && opts.trains(NetworkKind::Global)) {
            return Err(config_error(
                "goal_statistics",
                format!(
                    "no goal-conditioned global-action network is trained here (`{}` with method `{}`): only it predicts the goal these statistics normalise",
                    opts.subtask.name(),
                    opts.method.name()
                ),
            ));
        }
    }
    if opts.local_force_torque {
        let reactive = opts.method.switches().local_kind == ActionKind::Reactive;
        if !(spec.has_local() && reactive && opts.trains(NetworkKind::Local)) {
            return Err(config_error(
                "local_force_torque",
                format!(
                    "no reactive local-action network is trained here (`{}` with method `{}`): only it takes force/torque",
                    opts.subtask.name(),
                    opts.method.name()
                ),
            ));
        }
    }
    if !opts.resume {
        RunDir::check_new(&opts.out)?;
    } else if !opts.out.join("manifest.json").is_file() {
        return Err(config_error(
            "resume",
            format!(
                "{} holds no run to resume (no manifest.json): train without --resume to start one there",
                opts.out.display()
            ),
        ));
    }
    Ok(())
}

/// Trains every network `opts` asks for and writes the run directory; returns the summary (also
/// written as `summary.json` and `summary.md`). In order: options checked ([`check_options`]),
/// data decoded and split, normalizers fitted on the training split, the networks planned
/// ([`NetworkPlan`] adapted to the data), the run directory opened, and each network fitted.
pub fn train(opts: &TrainOptions) -> Result<TrainSummary> {
    check_options(opts)?;
    let multi = MultiProgress::new();
    if !opts.progress {
        multi.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let decoder = Decoder {
        bar: multi.add(progress_bar(opts.progress)),
    };
    decoder.bar.set_prefix("decode");
    let data = decoder.load(&opts.data, opts.subtask)?;
    let split = EpisodeSplit::new(data.episodes.len(), 0.1, opts.seed);
    let norms = Arc::new(fit_normalizers(
        &data,
        &split.train,
        opts.goal_statistics,
        opts.trajectory_statistics,
        opts.gripper_action,
    )?);
    let planner = Planner {
        opts,
        data: &data,
        split: &split,
        norms: &norms,
        schedule: opts
            .schedule
            .unwrap_or_else(|| Schedule::for_preset(opts.preset, opts.subtask)),
        plan: NetworkPlan::new(
            opts.subtask,
            opts.method,
            opts.preset,
            opts.local_uses_force_torque(),
        ),
        arm: opts
            .subtask
            .spec()
            .effective_arm
            .unwrap_or(gcda_types::ArmSide::Right),
    };
    let (planned, nsc_next) = planner.plan_all(&decoder)?;
    let config = TrainConfig {
        task: opts.task.name().into(),
        subtask: opts.subtask.name().into(),
        preset: opts.preset,
        method: opts.method,
        networks: planned.iter().map(|p| p.name.clone()).collect(),
        schedule: planner.schedule,
        val_fraction: 0.1,
        augment: opts.augment,
        next_data: opts.next_data.clone(),
        goal_statistics: opts.goal_statistics,
        trajectory_statistics: opts.trajectory_statistics,
        gripper_action: opts.gripper_action,
        gaze_global_share: opts.gaze_global_share,
        local_beside_share: opts.local_beside_share,
    };
    let run = open_run(opts, &config, &planned, &norms)?;
    decoder.bar.finish_with_message(format!(
        "{} episodes, {} frames ({} train / {} val episodes)",
        data.episodes.len(),
        data.samples.len(),
        split.train.len(),
        split.val.len()
    ));
    let mut metrics = match std::fs::read_to_string(run.path("metrics.csv")) {
        Ok(text) if opts.resume => MetricsLog::from_csv(&run.path("metrics.csv"), &text)?,
        _ => MetricsLog::default(),
    };

    let mut summaries = vec![];
    let mut budget = opts.stop_after;
    let mut complete = true;
    for p in &planned {
        let mut sources = vec![Arc::clone(&data)];
        if p.kind == NetworkKind::Nsc
            && let Some(next) = &nsc_next
        {
            sources.push(Arc::clone(next));
        }
        let fit_cfg = FitConfig {
            decay: planner.schedule.decay,
            epochs: planner.schedule.epochs(p.kind),
            seed: opts.seed,
            ahead: 4,
            stop_after: budget,
        };
        let bar = multi.add(progress_bar(opts.progress));
        let (state, stopped) =
            match p.fit(sources, &norms, opts.augment, &run, &mut metrics, &fit_cfg, &bar)? {
                FitEnd::Finished(s) => (s, false),
                FitEnd::Stopped(s) => (s, true),
            };
        plot_network(&metrics, &run, &p.name)?;
        if let Some(b) = budget.as_mut() {
            *b = b.saturating_sub(state.epochs_done);
        }
        summaries.push(NetworkSummary {
            name: p.name.clone(),
            state,
        });
        if stopped {
            complete = false;
            break;
        }
    }
    let summary = TrainSummary {
        run: opts.out.clone(),
        config,
        train_episodes: split.train.len(),
        val_episodes: split.val.len(),
        networks: summaries,
        complete,
    };
    write_json(&run.path("summary.json"), &summary)?;
    write_atomic(&run.path("summary.md"), summary.to_markdown().as_bytes())?;
    Ok(summary)
}

/// Decodes datasets, showing its progress on one bar.
struct Decoder {
    bar: indicatif::ProgressBar,
}

impl Decoder {
    fn load(&self, root: &Path, subtask: SubtaskId) -> Result<Arc<SubtaskData>> {
        let n = gcda_data::Dataset::open(root)
            .map(|d| d.num_episodes())
            .unwrap_or(0);
        self.bar.set_length(n as u64);
        self.bar.set_position(0);
        self.bar.set_message(format!("{}", root.display()));
        let workers = std::thread::available_parallelism().map_or(2, |n| n.get());
        Ok(Arc::new(SubtaskData::load(root, subtask, workers, &|| {
            self.bar.inc(1)
        })?))
    }
}

/// Runs `$body` with `$job` bound to the job inside a [`Plan`], whichever kind it is (the jobs
/// are of different types behind one [`Job`] trait that is not object safe).
macro_rules! with_job {
    ($plan:expr, $job:ident => $body:expr) => {
        match $plan {
            Plan::Gaze($job) => $body,
            Plan::Global($job) => $body,
            Plan::Local($job) => $body,
            Plan::Classifier($job) => $body,
        }
    };
}

impl Planned {
    /// Fits this network on `sources` (the subtask's data, and the next subtask's for the NSC).
    #[allow(clippy::too_many_arguments)]
    fn fit(
        &self,
        sources: Vec<Arc<SubtaskData>>,
        norms: &Arc<Normalizers>,
        augment: AugmentConfig,
        run: &RunDir,
        metrics: &mut MetricsLog,
        fit_cfg: &FitConfig,
        bar: &indicatif::ProgressBar,
    ) -> Result<FitEnd> {
        let loader = Arc::new(LoaderSpec {
            sources,
            norms: Arc::clone(norms),
            image: self.image,
            batch_size: with_job!(&self.plan, j => j.optim()).batch_size,
            augment: augment.for_network(self.kind == NetworkKind::Gaze),
            max_len: self.max_len,
            goal_relative_trajectory: match &self.plan {
                Plan::Global(j) => j.goal_relative_trajectory(),
                _ => false,
            },
        });
        with_job!(&self.plan, j => fit(
            j, &self.name, &loader, &self.train, &self.val, run, metrics, fit_cfg, bar
        ))
    }
}

/// Opens (or, resuming, reopens) the run directory and writes what a policy loads besides the
/// weights: the normalizers and the policy manifest.
fn open_run(
    opts: &TrainOptions,
    config: &TrainConfig,
    planned: &[Planned],
    norms: &Normalizers,
) -> Result<RunDir> {
    let config_json = serde_json::to_value(config).map_err(|e| config_error("config", e.to_string()))?;
    let manifest = RunManifest {
        gcda_version: env!("CARGO_PKG_VERSION").into(),
        git_commit: crate::rundir::GIT_COMMIT.into(),
        dataset: opts.data.clone(),
        dataset_fingerprint: dataset_fingerprint(&opts.data)?,
        seed: opts.seed,
        config: config_json,
    };
    let run = if opts.resume {
        RunDir::resume(&opts.out, &manifest)?
    } else {
        RunDir::create(&opts.out, &manifest)?
    };
    write_json(&run.path(gcda_policy::bundle::NORMALIZERS_FILE), norms)?;
    let policy = PolicyManifest {
        task: opts.task.name().into(),
        subtask: opts.subtask,
        method: opts.method,
        networks: planned
            .iter()
            .map(|p| NetworkEntry {
                name: p.name.clone(),
                role: p.role,
                architecture: match p.plan {
                    Plan::Gaze(_) => Architecture::Gaze,
                    Plan::Global(_) => Architecture::Global,
                    Plan::Local(_) => Architecture::Local,
                    Plan::Classifier(_) => Architecture::Classifier,
                },
                image: p.image,
            })
            .collect(),
    };
    write_json(&run.path(POLICY_FILE), &policy)?;
    Ok(run)
}

/// Turns the subtask's [`NetworkPlan`] into the networks to fit: each configuration adapted to the
/// data (image sizes, learning rate) with its training and validation frames.
struct Planner<'a> {
    opts: &'a TrainOptions,
    data: &'a Arc<SubtaskData>,
    split: &'a EpisodeSplit,
    norms: &'a Arc<Normalizers>,
    schedule: Schedule,
    plan: NetworkPlan,
    /// The arm whose errors the action networks report.
    arm: gcda_types::ArmSide,
}

impl Planner<'_> {
    /// Every network `opts` asks for, in [`NetworkKind::ALL`] order, and the next subtask's data
    /// when the NSC is among them.
    fn plan_all(&self, decoder: &Decoder) -> Result<(Vec<Planned>, Option<Arc<SubtaskData>>)> {
        let opts = self.opts;
        let cases = self.cases();
        // One case classifier and one local network per case, where the data has several.
        let per_case = self.plan.case.is_some() && cases.len() > 1;
        let mut planned = vec![];
        let mut nsc_next = None;
        if opts.trains(NetworkKind::Gaze) {
            planned.push(self.gaze()?);
        }
        if let Some(cfg) = self.plan.atc.clone()
            && opts.trains(NetworkKind::Atc)
        {
            let labels = self.both(&|i| match self.data.samples[i].label {
                ActionTypeLabel::Global => Some(0),
                ActionTypeLabel::Local => Some(1),
                ActionTypeLabel::Unlabelled => None,
            });
            planned.push(self.classifier(NetworkKind::Atc, Role::Atc, "ATC fovea", cfg, labels, true)?);
        }
        if let Some(cfg) = self.plan.nsc.clone()
            && opts.trains(NetworkKind::Nsc)
        {
            let (p, next) = self.nsc(cfg, decoder)?;
            planned.push(p);
            nsc_next = Some(next);
        }
        if let Some(cfg) = self.plan.case.clone()
            && per_case
            && opts.trains(NetworkKind::Case)
        {
            let data = self.data;
            let labels = self.both(&|i| Some(data.episodes[data.samples[i].episode].case.index()));
            planned.push(self.classifier(
                NetworkKind::Case,
                Role::Case,
                "case classifier fovea",
                cfg,
                labels,
                false,
            )?);
        }
        if let Some(cfg) = self.plan.global.clone()
            && opts.trains(NetworkKind::Global)
        {
            planned.push(self.global(cfg)?);
        }
        if let Some(cfg) = &self.plan.local
            && opts.trains(NetworkKind::Local)
        {
            let groups: Vec<(String, Option<HardToReachCase>)> = if per_case {
                cases.iter().map(|c| (local_name(*c), Some(*c))).collect()
            } else {
                vec![("local".into(), None)]
            };
            for (name, case) in groups {
                planned.push(self.local(name, case, cfg.clone())?);
            }
        }
        if planned.is_empty() {
            return Err(config_error(
                "only",
                format!(
                    "none of the requested networks belongs to `{}`",
                    opts.subtask.name()
                ),
            ));
        }
        planned.sort_by_key(|p| NetworkKind::ALL.iter().position(|k| *k == p.kind));
        if opts.augment.crop_shift_px > 0.0
            && self.data.fovea_margin == 0
            && planned.iter().any(|p| p.image == ImageSource::Fovea)
        {
            tracing::warn!(
                data = %opts.data.display(),
                crop_shift_px = opts.augment.crop_shift_px,
                "the crop-position shift has no effect: the dataset records no fovea margin around its crops \
                 (collect with `gcda sim collect --fovea-margin M`), so every crop stays at the recorded gaze"
            );
        }
        Ok((planned, nsc_next))
    }

    /// The hard-to-reach cases present in the data, in case order.
    fn cases(&self) -> Vec<HardToReachCase> {
        let mut c: Vec<_> = self.data.episodes.iter().map(|e| e.case).collect();
        c.sort_by_key(|c| c.index());
        c.dedup();
        c
    }

    /// The frames of `episodes` that `keep` labels, with their labels.
    fn items(&self, episodes: &[usize], keep: &dyn Fn(usize) -> Option<usize>) -> Vec<Item> {
        self.data
            .indices(episodes, |i| keep(i).is_some())
            .into_iter()
            .filter_map(|i| {
                keep(i).map(|label| Item {
                    source: 0,
                    index: i,
                    label,
                    copy: 0,
                })
            })
            .collect()
    }

    /// The training and the validation frames that `keep` labels.
    fn both(&self, keep: &dyn Fn(usize) -> Option<usize>) -> (Vec<Item>, Vec<Item>) {
        (
            self.items(&self.split.train, keep),
            self.items(&self.split.val, keep),
        )
    }

    /// An image size of the configuration checked against the data's (the `tiny` preset adopts the
    /// data's).
    fn image_wh(&self, what: &str, config: [usize; 2], data: [usize; 2]) -> Result<[usize; 2]> {
        check_wh(what, config, data, self.opts.preset == Preset::Tiny)
    }

    fn optim(
        &self,
        mut optim: gcda_policy::common::OptimConfig,
        kind: NetworkKind,
    ) -> gcda_policy::common::OptimConfig {
        optim.learning_rate = self.schedule.lr(kind);
        optim
    }

    fn gaze(&self) -> Result<Planned> {
        let (opts, data) = (self.opts, self.data);
        let augment = opts.augment;
        let mut cfg = self.plan.gaze.clone();
        cfg.image_wh = self.image_wh("gaze predictor global image", cfg.image_wh, data.global_wh)?;
        cfg.raw_wh = self.image_wh("gaze predictor raw image", cfg.raw_wh, data.raw_wh)?;
        cfg.optim = self.optim(cfg.optim, NetworkKind::Gaze);
        cfg.keypoint_loss_weight = opts.gaze_keypoint_loss;
        crate::augment::check_gaze_shift(augment.gaze_shift_px, data.global_wh)
            .map_err(|m| config_error("augment.gaze_shift_px", m))?;
        let (train, val) = self.both(&|_| Some(0));
        let train = with_share(
            train,
            |it| data.samples[it.index].label == ActionTypeLabel::Global,
            opts.gaze_global_share,
        );
        let gazes: Vec<[f32; 4]> = train.iter().map(|it| data.samples[it.index].gaze).collect();
        let mut job = GazeJob::new(cfg, &gazes, true);
        if augment.gaze_shift_px > 0 {
            let raw_per_global = [0, 1].map(|k| data.raw_wh[k] as f32 / data.global_wh[k] as f32);
            job = job.whiten_on(&translated_gazes(
                &gazes,
                augment.gaze_shift_px,
                raw_per_global,
                opts.seed,
            ));
        }
        Ok(Planned {
            name: "gaze".into(),
            kind: NetworkKind::Gaze,
            role: Role::Gaze,
            plan: Plan::Gaze(job),
            image: ImageSource::Global,
            train,
            val,
            max_len: 1,
        })
    }

    /// A foveated-image classifier (ATC, NSC or case classifier) on `items`.
    fn classifier(
        &self,
        kind: NetworkKind,
        role: Role,
        what: &str,
        mut cfg: ConvClassifierConfig,
        (train, val): (Vec<Item>, Vec<Item>),
        latch_metrics: bool,
    ) -> Result<Planned> {
        cfg.fovea_wh = self.image_wh(what, cfg.fovea_wh, self.data.fovea_wh)?;
        cfg.optim = self.optim(cfg.optim, kind);
        Ok(Planned {
            name: kind.name().into(),
            kind,
            role,
            plan: Plan::Classifier(ClassifierJob { cfg, latch_metrics }),
            image: ImageSource::Fovea,
            train,
            val,
            max_len: 1,
        })
    }

    /// The next-step classifier: this subtask's frames (class 0) against the next learned
    /// subtask's (class 1), from `opts.next_data`.
    fn nsc(&self, cfg: ConvClassifierConfig, decoder: &Decoder) -> Result<(Planned, Arc<SubtaskData>)> {
        let (opts, data) = (self.opts, self.data);
        let next_root = opts.next_data.as_ref().ok_or_else(|| {
            config_error(
                "next_data",
                format!(
                    "`{}` needs a next-step classifier, trained on this subtask's and the next subtask's foveae: pass --next-data DIR (or --only without nsc)",
                    opts.subtask.name()
                ),
            )
        })?;
        let task = opts.task.spec();
        let pos = task.subtasks.iter().position(|s| *s == opts.subtask).unwrap_or(0);
        let next_id = task
            .subtasks
            .iter()
            .skip(pos + 1)
            .find(|s| s.spec().has_global())
            .copied()
            .ok_or_else(|| config_error("subtask", "no next subtask to classify against".into()))?;
        let next = decoder.load(next_root, next_id)?;
        let next_split = EpisodeSplit::new(next.episodes.len(), 0.1, opts.seed);
        if next.fovea_wh != data.fovea_wh {
            return Err(config_error(
                "next_data",
                format!(
                    "fovea {:?} differs from the subtask's {:?}",
                    next.fovea_wh, data.fovea_wh
                ),
            ));
        }
        let (mut train, mut val) = self.both(&|_| Some(0));
        let theirs = |eps: &[usize]| -> Vec<Item> {
            next.indices(eps, |_| true)
                .into_iter()
                .map(|i| Item {
                    source: 1,
                    index: i,
                    label: 1,
                    copy: 0,
                })
                .collect()
        };
        train.extend(theirs(&next_split.train));
        val.extend(theirs(&next_split.val));
        let p = self.classifier(NetworkKind::Nsc, Role::Nsc, "NSC fovea", cfg, (train, val), false)?;
        Ok((p, next))
    }

    /// The global-action network, on every frame before the last.
    fn global(&self, mut cfg: gcda_policy::global::GlobalActionConfig) -> Result<Planned> {
        let data = self.data;
        let image = cfg.image_input();
        let wh = match image {
            ImageSource::Global => data.global_wh,
            ImageSource::Fovea => data.fovea_wh,
        };
        cfg.image_wh = self.image_wh("global-action network image", cfg.image_wh, wh)?;
        cfg.optim = self.optim(cfg.optim, NetworkKind::Global);
        let (train, val) = self.both(&|i| (data.remaining(i) > 0).then_some(0));
        let max_len = cfg.max_len;
        Ok(Planned {
            name: "global".into(),
            kind: NetworkKind::Global,
            role: Role::Global,
            plan: Plan::Global(GlobalJob {
                cfg,
                image,
                norms: Arc::clone(self.norms),
                arm: self.arm,
            }),
            image,
            train,
            val,
            max_len,
        })
    }

    /// A local-action network named `name`, on the frames labelled local (of `case` only, when
    /// one network is trained per hard-to-reach case).
    fn local(&self, name: String, case: Option<HardToReachCase>, cfg: LocalNetConfig) -> Result<Planned> {
        let data = self.data;
        let keep = |i: usize| {
            let s = &data.samples[i];
            (data.remaining(i) > 0
                && s.label == ActionTypeLabel::Local
                && case.is_none_or(|c| data.episodes[s.episode].case == c))
            .then_some(0)
        };
        let (train, val) = self.both(&keep);
        // The acting arm's horizontal distance from its goal, from the raw states (metres).
        let k = crate::jobs::arm_column(self.arm, 20);
        let beside = |it: &Item| {
            let (s, g) = (&data.samples[it.index].state, data.goal(it.index));
            1000.0 * f64::from((g[k] - s[k]).hypot(g[k + 1] - s[k + 1])) > crate::jobs::BESIDE_MM
        };
        let train = match cfg {
            LocalNetConfig::Reactive(_) => with_share(train, beside, self.opts.local_beside_share),
            LocalNetConfig::Trajectory(_) => train,
        };
        let role = Role::Local(case.unwrap_or(HardToReachCase::Normal));
        let what = "local-action network fovea";
        Ok(match cfg {
            LocalNetConfig::Reactive(mut cfg) => {
                cfg.fovea_wh = self.image_wh(what, cfg.fovea_wh, data.fovea_wh)?;
                cfg.optim = self.optim(cfg.optim, NetworkKind::Local);
                Planned {
                    name,
                    kind: NetworkKind::Local,
                    role,
                    plan: Plan::Local(LocalJob {
                        cfg,
                        norms: Arc::clone(self.norms),
                        arm: self.arm,
                    }),
                    image: ImageSource::Fovea,
                    train,
                    val,
                    max_len: 1,
                }
            }
            LocalNetConfig::Trajectory(mut cfg) => {
                cfg.image_wh = self.image_wh(what, cfg.image_wh, data.fovea_wh)?;
                cfg.optim = self.optim(cfg.optim, NetworkKind::Local);
                let max_len = cfg.max_len;
                Planned {
                    name,
                    kind: NetworkKind::Local,
                    role,
                    plan: Plan::Global(GlobalJob {
                        cfg,
                        image: ImageSource::Fovea,
                        norms: Arc::clone(self.norms),
                        arm: self.arm,
                    }),
                    image: ImageSource::Fovea,
                    train,
                    val,
                    max_len,
                }
            }
        })
    }
}

/// Checkpoint name of a case's local network.
pub fn local_name(case: HardToReachCase) -> String {
    match case {
        HardToReachCase::Normal => "local".into(),
        HardToReachCase::FromLeft => "local-from-left".into(),
        HardToReachCase::FromRight => "local-from-right".into(),
    }
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<()> {
    let json = serde_json::to_vec_pretty(v).map_err(|e| TrainError::Invalid {
        path: path.to_path_buf(),
        field: "json".into(),
        message: e.to_string(),
    })?;
    write_atomic(path, &json)
}

fn plot_network(metrics: &MetricsLog, run: &RunDir, name: &str) -> Result<()> {
    let dir = run.path("curves");
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let mut names: Vec<&str> = metrics
        .rows
        .iter()
        .filter(|r| r.network == name)
        .map(|r| r.metric.as_str())
        .collect();
    names.sort_unstable();
    names.dedup();
    for m in names {
        metrics.plot(name, m, &dir.join(format!("{name}_{m}.png")))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn global_epochs_override_only_the_global_network() {
        let base = Schedule::for_preset(Preset::Sim, SubtaskId::PickCoin);
        assert_eq!(base.epochs(NetworkKind::Global), base.action);
        let s = Schedule {
            global: Some(5),
            action: 12,
            ..base
        };
        assert_eq!(s.epochs(NetworkKind::Global), 5);
        assert_eq!(s.epochs(NetworkKind::Local), 12);
        // Manifests written before the field existed still load.
        let mut v = serde_json::to_value(base).unwrap();
        assert!(v.as_object_mut().unwrap().remove("global").is_some());
        let old: Schedule = serde_json::from_value(v).unwrap();
        assert_eq!(old, base);
    }

    fn item(index: usize, label: usize) -> Item {
        Item {
            source: 0,
            index,
            label,
            copy: 0,
        }
    }

    #[test]
    fn global_phase_frames_are_repeated_to_their_share_each_copy_its_own() {
        // 2 global frames among 10: half of the items needs 8 global ones.
        let items: Vec<Item> = (0..10).map(|i| item(i, usize::from(i >= 2))).collect();
        let out = with_share(items.clone(), |it| it.label == 0, 0.5);
        assert_eq!(out[..10], items[..]);
        let global: Vec<&Item> = out.iter().filter(|it| it.label == 0).collect();
        assert_eq!(global.len(), 8);
        assert_eq!(out.len(), 16);
        // Each frame four times, as four distinct copies (their own augmentation draws).
        for frame in [0, 1] {
            let mut copies: Vec<u32> = global
                .iter()
                .filter(|it| it.index == frame)
                .map(|it| it.copy)
                .collect();
            copies.sort_unstable();
            assert_eq!(copies, [0, 1, 2, 3]);
        }
        // Unchanged at share 0, where the share already holds, and without one of the kinds.
        assert_eq!(with_share(items.clone(), |it| it.label == 0, 0.0), items);
        assert_eq!(with_share(items.clone(), |it| it.label == 0, 0.2), items);
        assert_eq!(with_share(items.clone(), |_| true, 0.5), items);
        assert_eq!(with_share(items.clone(), |_| false, 0.5), items);
    }
}
