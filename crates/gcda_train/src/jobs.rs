//! One training job per network kind: how to build it, its loss on a batch, and its validation
//! metrics (the ones the paper reports: goal error in mm, classifier accuracy, gaze error in px).

use crate::batch::{HostBatch, ImageSource, Normalizers};
use crate::error::{Result, TrainError};
use burn::module::Module;
use burn::tensor::{Device, Tensor};
use gcda_nn::check::to_vec;
use gcda_policy::classifier::{ConvClassifier, ConvClassifierConfig};
use gcda_policy::common::OptimConfig;
use gcda_policy::gaze::{GazeEstimate, GazePredictor, GazePredictorConfig, GazeWhitening};
use gcda_policy::global::{GlobalActionConfig, GlobalActionNet, GlobalOutputKind};
use gcda_policy::local::{LocalActionConfig, LocalActionNet};
use gcda_policy::loss::{GlobalTargets, cross_entropy, global_loss, local_loss};
use gcda_types::{ArmSide, Gaze};
use serde::Serialize;
use std::path::Path;

/// Metric names and values of one evaluation.
pub type Metrics = Vec<(&'static str, f64)>;

/// A loss and its named parts.
pub struct Loss {
    /// What is minimised.
    pub total: Tensor<1>,
    /// Named parts.
    pub parts: Vec<(&'static str, Tensor<1>)>,
}

fn policy(e: gcda_policy::PolicyError) -> TrainError {
    TrainError::Config {
        field: "network",
        message: e.to_string(),
    }
}

fn nn(e: gcda_nn::NnError) -> TrainError {
    TrainError::Config {
        field: "network",
        message: e.to_string(),
    }
}

/// Everything the generic loop needs to know about one network.
pub trait Job: Send + Sync {
    /// The burn module.
    type Model: Module + Clone;
    /// Its config (saved beside the weights).
    type Config: Serialize;

    /// The config.
    fn config(&self) -> &Self::Config;
    /// Optimiser settings.
    fn optim(&self) -> OptimConfig;
    /// Builds the initial network.
    fn init(&self, device: &Device) -> Result<Self::Model>;
    /// Loss of a (training) batch.
    fn loss(&self, model: &Self::Model, batch: &HostBatch, device: &Device) -> Result<Loss>;
    /// Validation metrics over `batches` with a validation-mode model; must include `loss`.
    fn evaluate(&self, model: &Self::Model, batches: &[HostBatch], device: &Device) -> Result<Metrics>;

    /// The validation metric (lower is better) whose best epoch becomes the `best` checkpoint;
    /// `loss` unless a job knows a figure that predicts closed-loop success better.
    fn selection_metric(&self) -> &'static str {
        "loss"
    }

    /// Saves the weights and config.
    fn save(&self, model: &Self::Model, path: &Path) -> Result<()> {
        gcda_nn::checkpoint::save(model, self.config(), path).map_err(nn)
    }

    /// Loads weights saved by [`Self::save`] into a freshly initialised network.
    fn load(&self, path: &Path, device: &Device) -> Result<Self::Model> {
        gcda_nn::checkpoint::load_weights(self.init(device)?, path).map_err(nn)
    }
}

fn scalar(t: Tensor<1>) -> Result<f64> {
    Ok(f64::from(
        to_vec("loss", t)
            .map_err(nn)?
            .first()
            .copied()
            .unwrap_or(f32::NAN),
    ))
}

/// Mean over batches of per-batch values weighted by batch size.
struct Mean {
    sums: Vec<(&'static str, f64, f64)>,
}

impl Mean {
    fn new() -> Self {
        Self { sums: vec![] }
    }
    fn add(&mut self, name: &'static str, value: f64, weight: f64) {
        match self.sums.iter_mut().find(|(n, _, _)| *n == name) {
            Some(e) => {
                e.1 += value * weight;
                e.2 += weight;
            }
            None => self.sums.push((name, value * weight, weight)),
        }
    }
    fn finish(self) -> Metrics {
        self.sums
            .into_iter()
            .map(|(n, s, w)| (n, if w > 0.0 { s / w } else { f64::NAN }))
            .collect()
    }
}

/// Euclidean error in mm of `arm`'s xyz between normalised rows of `d` columns: a 20-d state
/// (left arm 0..10, right 10..20) or a 14-d action (left 0..7, right 7..14); xyz come first.
fn arm_xyz_mm(
    pred: &[f32],
    target: &[f32],
    norm: &gcda_nn::norm::Normalizer,
    d: usize,
    arm: ArmSide,
) -> Result<Vec<f64>> {
    Ok(arm_offsets_mm(pred, target, norm, d, arm)?
        .iter()
        .map(length_mm)
        .collect())
}

/// The length of an offset from [`arm_offsets_mm`].
fn length_mm(o: &[f64; 3]) -> f64 {
    o.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// The column of `arm`'s first value (its x) in a row of `d` columns: a 20-d state (left arm
/// 0..10, right 10..20) or a 14-d action (left 0..7, right 7..14).
pub(crate) fn arm_column(arm: ArmSide, d: usize) -> usize {
    match arm {
        ArmSide::Left => 0,
        ArmSide::Right => d / 2,
    }
}

/// Per row, `arm`'s position (world x, y, z) of normalised rows of `d` columns, millimetres.
fn arm_positions_mm(
    rows: &[f32],
    norm: &gcda_nn::norm::Normalizer,
    d: usize,
    arm: ArmSide,
) -> Result<Vec<[f64; 3]>> {
    let at = arm_column(arm, d);
    rows.chunks(d)
        .map(|r| {
            let r = norm.denormalize_row(r).map_err(nn)?;
            Ok(std::array::from_fn(|k| f64::from(r[at + k]) * 1000.0))
        })
        .collect()
}

/// Per row, prediction minus target of `arm`'s position (world x, y, z), millimetres.
fn arm_offsets_mm(
    pred: &[f32],
    target: &[f32],
    norm: &gcda_nn::norm::Normalizer,
    d: usize,
    arm: ArmSide,
) -> Result<Vec<[f64; 3]>> {
    let at = arm_column(arm, d);
    pred.chunks(d)
        .zip(target.chunks(d))
        .map(|(p, t)| {
            let p = norm.denormalize_row(p).map_err(nn)?;
            let t = norm.denormalize_row(t).map_err(nn)?;
            Ok(std::array::from_fn(|k| f64::from(p[at + k] - t[at + k]) * 1000.0))
        })
        .collect()
}

// ---------- gaze ----------

/// The gaze predictor on the global image.
pub struct GazeJob {
    /// Network config.
    pub cfg: GazePredictorConfig,
    /// Mean recorded gaze of the training split, raw pixels: the constant predictor whose
    /// validation error (`baseline_error_pct_width`) tells whether the network learned to find the
    /// target at all (on PickCoin a predictor collapsed to this constant still scored 4.7%).
    pub mean_gaze_px: [f32; 4],
}

impl GazeJob {
    /// The job for `cfg` trained on `train_gazes` (raw pixels): their mean is the constant
    /// predictor, and with `whiten` the mixture is fitted in their whitened coordinates
    /// ([`GazeWhitening::fit`]; `cfg.whitening` stays `None` when it cannot be fitted).
    pub fn new(mut cfg: GazePredictorConfig, train_gazes: &[[f32; 4]], whiten: bool) -> Self {
        let mut mean_gaze_px = [0f32; 4];
        for g in train_gazes {
            for (m, v) in mean_gaze_px.iter_mut().zip(g) {
                *m += v / train_gazes.len().max(1) as f32;
            }
        }
        cfg.whitening = if whiten {
            GazeWhitening::fit(train_gazes)
        } else {
            None
        };
        Self { cfg, mean_gaze_px }
    }

    /// Refits the whitening on `gazes`: the labels as training presents them, where that differs
    /// from the recorded ones (a translated global image moves its label, and a whitening fitted
    /// on the untranslated labels would put the translated ones many standard deviations out).
    /// The constant predictor stays the recorded labels' mean.
    pub fn whiten_on(mut self, gazes: &[[f32; 4]]) -> Self {
        if self.cfg.whitening.is_some() {
            self.cfg.whitening = GazeWhitening::fit(gazes).or(self.cfg.whitening);
        }
        self
    }
}

/// Mean of both eyes' radial errors, raw pixels, of `pred` against the row `target`
/// (`[x_l, y_l, x_r, y_r]`).
pub(crate) fn gaze_error_px(pred: &Gaze, target: &[f32]) -> Result<f64> {
    let target = Gaze::decode(target).map_err(|e| TrainError::Config {
        field: "gaze",
        message: e.to_string(),
    })?;
    Ok(f64::from(pred.error_px(&target)))
}

impl Job for GazeJob {
    type Model = GazePredictor;
    type Config = GazePredictorConfig;

    fn config(&self) -> &Self::Config {
        &self.cfg
    }
    fn optim(&self) -> OptimConfig {
        self.cfg.optim
    }
    fn init(&self, device: &Device) -> Result<Self::Model> {
        self.cfg.init(device).map_err(policy)
    }
    fn loss(&self, model: &GazePredictor, batch: &HostBatch, device: &Device) -> Result<Loss> {
        let (params, maps) = model
            .forward_with_maps(batch.image_tensor(device))
            .map_err(policy)?;
        let nll = model
            .loss_px(&params, batch.rows(&batch.gaze_px, 4, device))
            .map_err(policy)?;
        let weight = self.cfg.keypoint_loss_weight;
        if weight == 0.0 {
            return Ok(Loss {
                total: nll.clone(),
                parts: vec![("nll", nll)],
            });
        }
        let keypoint = model.keypoint_loss_px(maps, &batch.gaze_px).map_err(policy)?;
        Ok(Loss {
            total: nll.clone() + keypoint.clone() * weight,
            parts: vec![("nll", nll), ("keypoint", keypoint)],
        })
    }
    fn evaluate(&self, model: &GazePredictor, batches: &[HostBatch], device: &Device) -> Result<Metrics> {
        let mut m = Mean::new();
        let width = model.raw_wh[0] as f64;
        let c = self.mean_gaze_px;
        let constant = Gaze {
            left_px: [c[0], c[1]],
            right_px: [c[2], c[3]],
        };
        for b in batches {
            let w = b.len() as f64;
            let loss = self.loss(model, b, device)?;
            m.add("loss", scalar(loss.total)?, w);
            let [mode, mean, top] = model
                .point_estimates_px(
                    b.image_tensor(device),
                    [GazeEstimate::Mode, GazeEstimate::Mean, GazeEstimate::HeaviestMean],
                )
                .map_err(policy)?;
            for (row, t) in b.gaze_px.chunks(4).enumerate() {
                let first = b.frames.get(row) == Some(&0);
                let e_mode = gaze_error_px(&mode[row], t)?;
                let e_base = gaze_error_px(&constant, t)?;
                m.add("gaze_error_px", e_mode, 1.0);
                m.add("gaze_error_pct_width", 100.0 * e_mode / width, 1.0);
                m.add("baseline_error_pct_width", 100.0 * e_base / width, 1.0);
                m.add("baseline_error_px", e_base, 1.0);
                let (e_mean, e_top) = (gaze_error_px(&mean[row], t)?, gaze_error_px(&top[row], t)?);
                m.add("gaze_mean_error_px", e_mean, 1.0);
                m.add("gaze_top_error_px", e_top, 1.0);
                if first {
                    m.add("gaze_error_t0_px", e_mode, 1.0);
                    m.add("gaze_mean_error_t0_px", e_mean, 1.0);
                    m.add("gaze_top_error_t0_px", e_top, 1.0);
                    m.add("baseline_error_t0_px", e_base, 1.0);
                }
            }
        }
        Ok(m.finish())
    }
}

// ---------- global (and the Traj local network, which is the global architecture) ----------

/// A [`GlobalActionNet`]: the global action, the Dual-resolution global action (global image), or
/// the Traj ablation's local action (fovea only).
pub struct GlobalJob {
    /// Network config.
    pub cfg: GlobalActionConfig,
    /// The image it sees.
    pub image: ImageSource,
    /// Normalisation (for mm metrics).
    pub norms: std::sync::Arc<Normalizers>,
    /// The arm whose errors the mm metrics report: the subtask's acting arm (Table I's effective
    /// arm; the right arm where it names none).
    pub arm: ArmSide,
}

impl GlobalJob {
    /// Whether this network's trajectory targets are relative to the goal
    /// ([`Normalizers::trajectory`] applies to goal-conditioned trajectory networks only).
    pub fn goal_relative_trajectory(&self) -> bool {
        self.norms.trajectory.is_some()
            && self.cfg.goal_conditioned
            && self.cfg.output == GlobalOutputKind::Trajectory
    }

    /// Per row and per `r` in `1..=APPROACH_STEPS`, the acting arm's position error (mm) of the
    /// free-running trajectory's state `r` steps before its goal against the demonstration's state
    /// `r` steps before its goal, both decoded as at run time (predicted rows against the
    /// predicted goal). The last steps of an approach decide a grasp.
    fn approach_offsets_mm(
        &self,
        out: &gcda_policy::global::GlobalOutput,
        b: &HostBatch,
    ) -> Result<Vec<[f64; 3]>> {
        const APPROACH_STEPS: usize = 3;
        let (Some(traj), Some(goal)) = (&out.trajectory, &out.goal) else {
            return Ok(vec![]);
        };
        let [rows, l, d] = traj.dims();
        let pred = to_vec("trajectory", traj.clone().reshape([rows * l, d])).map_err(nn)?;
        let pred_goal = to_vec("goal", goal.clone()).map_err(nn)?;
        let relative = self.goal_relative_trajectory();
        let at = match self.arm {
            ArmSide::Left => 0,
            ArmSide::Right => d / 2,
        };
        let config = |message: String| TrainError::Config {
            field: "normalizers",
            message,
        };
        let mut out_mm = vec![];
        for i in 0..rows {
            let (n_p, n_t) = (out.layout_lengths[i], b.lengths[i]);
            let g_p = self
                .norms
                .goal()
                .denormalize_row(&pred_goal[i * d..(i + 1) * d])
                .map_err(nn)?;
            let g_t = self
                .norms
                .goal()
                .denormalize_row(&b.goal[i * d..(i + 1) * d])
                .map_err(nn)?;
            for r in 1..=APPROACH_STEPS
                .min(n_p.saturating_sub(1))
                .min(n_t.saturating_sub(1))
            {
                let (jp, jt) = (n_p - 1 - r, n_t - 1 - r);
                let p = &pred[(i * l + jp) * d..(i * l + jp + 1) * d];
                let t = &b.trajectory[(i * b.traj_len + jt) * d..(i * b.traj_len + jt + 1) * d];
                let p = self
                    .norms
                    .denormalize_trajectory_state(p, relative.then_some(&g_p[..]), r)
                    .map_err(config)?;
                let t = self
                    .norms
                    .denormalize_trajectory_state(t, relative.then_some(&g_t[..]), r)
                    .map_err(config)?;
                out_mm.push(std::array::from_fn(|k| f64::from(p[at + k] - t[at + k]) * 1000.0));
            }
        }
        Ok(out_mm)
    }

    fn forward(
        &self,
        model: &GlobalActionNet,
        b: &HostBatch,
        device: &Device,
        teacher: bool,
    ) -> Result<gcda_policy::global::GlobalOutput> {
        let state = self.cfg.use_state.then(|| b.rows(&b.state, 20, device));
        let gaze = self.cfg.use_gaze.then(|| b.rows(&b.gaze, 4, device));
        let lengths = teacher.then_some(b.lengths.as_slice());
        model
            .forward(b.image_tensor(device), state, gaze, lengths)
            .map_err(policy)
    }
}

impl Job for GlobalJob {
    type Model = GlobalActionNet;
    type Config = GlobalActionConfig;

    fn config(&self) -> &Self::Config {
        &self.cfg
    }
    fn optim(&self) -> OptimConfig {
        self.cfg.optim
    }
    fn init(&self, device: &Device) -> Result<Self::Model> {
        self.cfg.init(device).map_err(policy)
    }
    fn loss(&self, model: &GlobalActionNet, b: &HostBatch, device: &Device) -> Result<Loss> {
        let out = self.forward(model, b, device, true)?;
        let targets = GlobalTargets {
            goal: self.cfg.goal_conditioned.then(|| b.rows(&b.goal, 20, device)),
            lengths: b.lengths.clone(),
            trajectory: Some(b.trajectory_tensor(device)),
            action: Some(b.rows(&b.action, 14, device)),
        };
        let parts = global_loss(&out, &targets, self.cfg.max_len).map_err(policy)?;
        Ok(Loss {
            total: parts.total,
            parts: parts.parts,
        })
    }
    /// The acting arm's goal error, where the network predicts a goal (paper-silent: it does not
    /// say how checkpoints were chosen). Measured on GraspBanana (2,000 demonstrations, `sim`, 50
    /// unseen scenes): the validation loss was lowest at epoch 3 of 8 (goal error 8.0 mm) while the
    /// goal error kept falling to 6.1 mm at epoch 8; closed loop, epoch 3 succeeded in 32/50 and
    /// epoch 8 in 42/50. The loss is dominated by normalised dimensions that do not decide success
    /// (the idle arm, orientation encodings at their noise floor).
    fn selection_metric(&self) -> &'static str {
        if self.cfg.goal_conditioned && self.cfg.output == GlobalOutputKind::Trajectory {
            "goal_error_mm"
        } else {
            "loss"
        }
    }
    fn evaluate(&self, model: &GlobalActionNet, batches: &[HostBatch], device: &Device) -> Result<Metrics> {
        let mut m = Mean::new();
        for b in batches {
            let w = b.len() as f64;
            let loss = self.loss(model, b, device)?;
            m.add("loss", scalar(loss.total)?, w);
            for (name, p) in loss.parts {
                m.add(name, scalar(p)?, w);
            }
            // Free-running (predicted length) outputs, as at test time.
            let out = self.forward(model, b, device, false)?;
            for o in self.approach_offsets_mm(&out, b)? {
                m.add("approach_error_mm", length_mm(&o), 1.0);
                m.add("approach_error_z_mm", o[2].abs(), 1.0);
            }
            if let Some(goal) = out.goal {
                // Over all frames and at t = 0, where the runtime plans; height apart, the axis
                // with the least room (GraspBanana: 8 mm too low, the fingers meet the table).
                let g = to_vec("goal", goal).map_err(nn)?;
                let offsets = arm_offsets_mm(&g, &b.goal, self.norms.goal(), 20, self.arm)?;
                for (row, o) in offsets.iter().enumerate() {
                    let e = length_mm(o);
                    m.add("goal_error_mm", e, 1.0);
                    m.add("goal_error_z_mm", o[2].abs(), 1.0);
                    if b.frames.get(row) == Some(&0) {
                        m.add("goal_error_t0_mm", e, 1.0);
                        m.add("goal_error_z_t0_mm", o[2].abs(), 1.0);
                    }
                }
            }
            if let Some(len) = out.length {
                let l = to_vec("length", len).map_err(nn)?;
                for (p, t) in l.iter().zip(&b.lengths) {
                    m.add(
                        "length_error_steps",
                        (f64::from(*p) * self.cfg.max_len as f64 - *t as f64).abs(),
                        1.0,
                    );
                }
            }
            if let Some(action) = out
                .action
                .filter(|_| self.cfg.output == GlobalOutputKind::Reactive)
            {
                let a = to_vec("action", action).map_err(nn)?;
                for e in arm_xyz_mm(&a, &b.action, &self.norms.action, 14, self.arm)? {
                    m.add("action_error_mm", e, 1.0);
                }
            }
        }
        Ok(m.finish())
    }
}

// ---------- local ----------

/// The reactive local-action network on the fovea.
pub struct LocalJob {
    /// Network config.
    pub cfg: LocalActionConfig,
    /// Normalisation (for mm metrics).
    pub norms: std::sync::Arc<Normalizers>,
    /// The arm whose errors the mm metrics report: the subtask's acting arm (Table I's effective
    /// arm; the right arm where it names none).
    pub arm: ArmSide,
}

impl LocalJob {
    fn run(
        &self,
        model: &LocalActionNet,
        b: &HostBatch,
        device: &Device,
    ) -> Result<(gcda_policy::local::LocalOutput, Loss)> {
        let ft = self.cfg.force_torque.then(|| b.rows(&b.force_torque, 6, device));
        let out = model.forward(b.image_tensor(device), ft).map_err(policy)?;
        let goal = self
            .cfg
            .goal_conditioned
            .then(|| b.rows(&b.relative_goal, 20, device));
        let parts = local_loss(&out, b.rows(&b.action, 14, device), goal).map_err(policy)?;
        Ok((
            out,
            Loss {
                total: parts.total,
                parts: parts.parts,
            },
        ))
    }
}

/// A local-phase frame whose hand is farther than this beside its goal (sideways, mm) asks for a
/// sideways correction: it counts in the local network's `goal_error_xy_beside_mm` (whether it
/// reads an offset it must correct) and is what [`crate::TrainOptions::local_beside_share`]
/// repeats.
pub(crate) const BESIDE_MM: f64 = 10.0;

impl Job for LocalJob {
    type Model = LocalActionNet;
    type Config = LocalActionConfig;

    fn config(&self) -> &Self::Config {
        &self.cfg
    }
    fn optim(&self) -> OptimConfig {
        self.cfg.optim
    }
    fn init(&self, device: &Device) -> Result<Self::Model> {
        self.cfg.init(device).map_err(policy)
    }
    fn loss(&self, model: &LocalActionNet, b: &HostBatch, device: &Device) -> Result<Loss> {
        Ok(self.run(model, b, device)?.1)
    }
    fn evaluate(&self, model: &LocalActionNet, batches: &[HostBatch], device: &Device) -> Result<Metrics> {
        let mut m = Mean::new();
        for b in batches {
            let w = b.len() as f64;
            let (out, loss) = self.run(model, b, device)?;
            m.add("loss", scalar(loss.total)?, w);
            for (name, p) in loss.parts {
                m.add(name, scalar(p)?, w);
            }
            let a = to_vec("action", out.action).map_err(nn)?;
            for e in arm_xyz_mm(&a, &b.action, &self.norms.action, 14, self.arm)? {
                m.add("action_error_mm", e, 1.0);
            }
            if let Some(g) = out.relative_goal {
                let g = to_vec("relative goal", g).map_err(nn)?;
                let norm = &self.norms.relative_goal;
                // The constant predictor answers the training mean: 0 in normalised units.
                let constant = vec![0.0; g.len()];
                let ours = arm_offsets_mm(&g, &b.relative_goal, norm, 20, self.arm)?;
                let base = arm_offsets_mm(&constant, &b.relative_goal, norm, 20, self.arm)?;
                // The recorded relative goal itself: how far the hand is from its goal.
                let truth = arm_positions_mm(&b.relative_goal, norm, 20, self.arm)?;
                for ((o, c), r) in ours.iter().zip(&base).zip(&truth) {
                    m.add("goal_error_mm", length_mm(o), 1.0);
                    m.add("goal_error_xy_mm", o[0].hypot(o[1]), 1.0);
                    m.add("baseline_goal_error_mm", length_mm(c), 1.0);
                    m.add("baseline_goal_error_xy_mm", c[0].hypot(c[1]), 1.0);
                    // The frames that ask for a sideways correction (the hand more than
                    // BESIDE_MM beside its goal): a quarter of PickCoin's, most of a failing trial.
                    if r[0].hypot(r[1]) > BESIDE_MM {
                        m.add("goal_error_xy_beside_mm", o[0].hypot(o[1]), 1.0);
                        m.add("baseline_goal_error_xy_beside_mm", c[0].hypot(c[1]), 1.0);
                    }
                }
            }
        }
        Ok(m.finish())
    }
}

// ---------- classifiers ----------

/// ATC, NSC or hard-to-reach case classifier on the fovea.
pub struct ClassifierJob {
    /// Network config.
    pub cfg: ConvClassifierConfig,
    /// Also report where the runtime's latch would switch (the ATC): per validation episode, the
    /// first frame whose prediction differs from the episode's first label, against the first
    /// frame whose label does (`switch_tick_error`: mean absolute difference in ticks;
    /// `switch_tick_bias`: mean signed difference, negative when the classifier switches early).
    /// Accuracy averages over frames; a single early frame switches the paper's latch for good.
    pub latch_metrics: bool,
}

/// One validation frame of [`latch_switch_ticks`]: `(episode, frame, predicted, label)`, where an
/// episode is `(source, index of its first sample)`.
type LatchRow = ((usize, usize), usize, usize, usize);

/// `switch_tick_error` and `switch_tick_bias` of [`ClassifierJob::latch_metrics`] from rows in
/// any order.
fn latch_switch_ticks(rows: &mut [LatchRow], m: &mut Mean) {
    rows.sort_unstable();
    for ep in rows.chunk_by(|a, b| a.0 == b.0) {
        let initial = ep[0].3;
        let end = ep[ep.len() - 1].1 + 1;
        let first =
            |pick: fn(&LatchRow) -> usize| ep.iter().find(|r| pick(r) != initial).map_or(end, |r| r.1);
        let (pred, label) = (first(|r| r.2), first(|r| r.3));
        let d = pred as f64 - label as f64;
        m.add("switch_tick_error", d.abs(), 1.0);
        m.add("switch_tick_bias", d, 1.0);
    }
}

impl ClassifierJob {
    fn run(&self, model: &ConvClassifier, b: &HostBatch, device: &Device) -> Result<(Tensor<2>, Tensor<1>)> {
        let logits = model.forward(b.image_tensor(device)).map_err(policy)?;
        let loss = cross_entropy(logits.clone(), &b.labels).map_err(policy)?;
        Ok((logits, loss))
    }
}

impl Job for ClassifierJob {
    type Model = ConvClassifier;
    type Config = ConvClassifierConfig;

    fn config(&self) -> &Self::Config {
        &self.cfg
    }
    fn optim(&self) -> OptimConfig {
        self.cfg.optim
    }
    fn init(&self, device: &Device) -> Result<Self::Model> {
        self.cfg.init(device).map_err(policy)
    }
    fn loss(&self, model: &ConvClassifier, b: &HostBatch, device: &Device) -> Result<Loss> {
        let (_, loss) = self.run(model, b, device)?;
        Ok(Loss {
            total: loss.clone(),
            parts: vec![("cross_entropy", loss)],
        })
    }
    fn evaluate(&self, model: &ConvClassifier, batches: &[HostBatch], device: &Device) -> Result<Metrics> {
        let mut m = Mean::new();
        let k = self.cfg.n_classes;
        let mut latch = Vec::new();
        for b in batches {
            let (logits, loss) = self.run(model, b, device)?;
            m.add("loss", scalar(loss)?, b.len() as f64);
            let l = to_vec("logits", logits).map_err(nn)?;
            for (i, (row, &label)) in l.chunks(k).zip(&b.labels).enumerate() {
                let arg = row
                    .iter()
                    .enumerate()
                    .fold(
                        (0, f32::NEG_INFINITY),
                        |acc, (i, &v)| if v > acc.1 { (i, v) } else { acc },
                    )
                    .0;
                m.add("accuracy", if arg == label { 1.0 } else { 0.0 }, 1.0);
                if self.latch_metrics {
                    // An episode's samples are contiguous, so `index - t` names its episode.
                    let (item, t) = (&b.items[i], b.frames[i]);
                    let episode = (item.source, item.index.saturating_sub(t));
                    latch.push((episode, t, arg, label));
                }
            }
        }
        if self.latch_metrics {
            latch_switch_ticks(&mut latch, &mut m);
        }
        Ok(m.finish())
    }
}

#[cfg(test)]
mod tests {
    use super::{Mean, latch_switch_ticks};

    #[test]
    fn the_latch_switch_is_the_first_prediction_that_differs_from_the_start_label() {
        // (episode, frame, predicted, label). Episode 0 (G->L): labels switch at 3, the
        // classifier at 1 (early, though 4 of 5 frames are right). Episode 1 (L->G): labels
        // switch at 2, the classifier never does: it counts as the episode's end (frame 4).
        let mut rows = vec![
            ((0, 0), 4, 1, 1),
            ((0, 0), 0, 0, 0),
            ((0, 0), 1, 1, 0),
            ((0, 0), 2, 0, 0),
            ((0, 0), 3, 1, 1),
            ((0, 7), 0, 1, 1),
            ((0, 7), 1, 1, 1),
            ((0, 7), 2, 1, 0),
            ((0, 7), 3, 1, 0),
        ];
        let mut m = Mean::new();
        latch_switch_ticks(&mut rows, &mut m);
        let m = m.finish();
        let get = |k| m.iter().find(|(n, _)| *n == k).unwrap().1;
        assert_eq!(get("switch_tick_error"), (2.0 + 2.0) / 2.0);
        assert_eq!(get("switch_tick_bias"), (-2.0 + 2.0) / 2.0);
    }
}
