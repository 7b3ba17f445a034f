//! `gcda bench gaze-synthetic`: a localization benchmark for the gaze predictor that cannot be
//! ambiguous. Global images show one yellow blob at a uniformly random position on a textured
//! table (optionally beside differently coloured distractor blobs); the right eye sees it shifted
//! by a random disparity; the label is the blob's centre in raw pixels plus the eye tracker's
//! noise (a fixation offset shared by both eyes and per-eye jitter, the simulator's
//! `EyeTrackerConfig` magnitudes). A predictor that localizes the blob reaches the label noise's
//! floor; one that answers its mean stays at the constant predictor's error.
//!
//! Training is the trainer's own gaze job ([`GazeJob`]: NLL plus the keypoint loss at the preset's
//! weight unless `keypoint_loss_weight` says otherwise, RAdam with weight decay 0.01, batch
//! 16; lr 1e-3 as `gcda train --preset sim` starts it, `--lr 1e-4` the paper's), so the benchmark measures the network and recipe `gcda train`
//! uses, not a copy of them. The PyTorch twin of the same benchmark is `bench/torch/gaze_twin.py`.

use crate::batch::{HostBatch, Item};
use crate::error::{Result, TrainError};
use crate::jobs::{GazeJob, Job, gaze_error_px};
use burn::module::Module;
use burn::optim::GradientsParams;
use gcda_policy::gaze::{GazeEstimate, GazePredictor, GazePredictorConfig};
use gcda_types::Gaze;
use indicatif::ProgressBar;
use plotters::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use std::path::Path;

/// Settings of one synthetic run.
#[derive(Debug, Clone, Serialize)]
pub struct SyntheticGazeConfig {
    /// The network (its `image_wh` and `raw_wh` set the images' sizes).
    pub net: GazePredictorConfig,
    /// Optimizer steps.
    pub steps: usize,
    /// Evaluate every this many steps (and after the last).
    pub eval_every: usize,
    /// Held-out images of the evaluation set.
    pub eval_images: usize,
    /// Blob radius in global-image pixels (GraspBanana's grasp region is ~3 px, PickCoin's coin ~1).
    pub blob_radius_px: f32,
    /// Distractor blobs (red and blue) per image.
    pub distractors: usize,
    /// Where the blob may lie: `None`, anywhere in the image; `Some(s)`, within `s` global-image
    /// pixels of the centre per axis (uniform). A real subtask's target moves little between
    /// scenes (GraspBanana's grasp point: the constant predictor is ~14 raw px off, ~3.5 px of the
    /// 128x72 global image), so beating the constant there takes sub-pixel precision, which the
    /// whole-image benchmark does not ask for.
    pub spread_px: Option<f32>,
    /// Training images translated by up to this many global-image pixels per axis (uniform,
    /// whole pixels), their labels with them: what `gcda train --gaze-shift-px` does to real
    /// global images (`AugmentConfig::gaze_shift_px`). Evaluation images are not translated.
    pub train_shift_px: u32,
    /// Fixation offset, std per axis as a fraction of the raw width, shared by both eyes
    /// (simulator default 0.01).
    pub fixation_offset_frac: f32,
    /// Per-eye jitter, std per axis as a fraction of the raw width (simulator default 0.003).
    pub jitter_frac: f32,
    /// Fit the mixture in whitened gaze coordinates (what `gcda train` does); `false` is the
    /// plain range normalisation, kept to show what it does.
    pub whiten: bool,
    /// Learning rate (constant; `gcda train`'s `sim` schedule starts the gaze predictor at 1e-3).
    pub learning_rate: f64,
    /// Seed of the data and of the network's initialisation.
    pub seed: u64,
}

impl SyntheticGazeConfig {
    /// The `sim` gaze predictor on 128x72 images with the simulator's tracker noise.
    pub fn sim(steps: usize) -> Self {
        Self {
            net: GazePredictorConfig::sim(),
            steps,
            eval_every: 250,
            eval_images: 256,
            blob_radius_px: 2.5,
            distractors: 0,
            spread_px: None,
            train_shift_px: 0,
            fixation_offset_frac: 0.01,
            jitter_frac: 0.003,
            whiten: true,
            learning_rate: 1e-3,
            seed: 0,
        }
    }

    /// The test-size predictor (32x18 images of a 128x72 raw image).
    pub fn tiny(steps: usize) -> Self {
        Self {
            net: GazePredictorConfig::tiny(),
            eval_every: steps.max(1),
            eval_images: 64,
            blob_radius_px: 1.5,
            ..Self::sim(steps)
        }
    }
}

/// One evaluation of the curve.
#[derive(Debug, Clone, Serialize)]
pub struct CurvePoint {
    /// Optimizer steps taken.
    pub step: usize,
    /// Validation NLL.
    pub nll: f64,
    /// Mean radial error of the mixture's mode against the (noisy) labels, raw px, averaged over
    /// both eyes (what `gcda train` reports as `gaze_error_px`).
    pub mode_px: f64,
    /// The same for the mixture's mean.
    pub mean_px: f64,
    /// The same for the heaviest component's mean.
    pub top_px: f64,
    /// The mode's error against the blob's true centre.
    pub mode_vs_truth_px: f64,
}

/// A finished run.
#[derive(Debug, Clone, Serialize)]
pub struct SyntheticGazeReport {
    /// What ran.
    pub config: SyntheticGazeConfig,
    /// Error of the blob's true centre against the labels: what a perfect localizer gets.
    pub floor_px: f64,
    /// Error of the training labels' mean against the labels: the constant predictor.
    pub constant_px: f64,
    /// The curve.
    pub curve: Vec<CurvePoint>,
    /// Wall-clock seconds of training (evaluations excluded).
    pub train_seconds: f64,
}

impl SyntheticGazeReport {
    /// The last point of the curve.
    pub fn last(&self) -> Option<&CurvePoint> {
        self.curve.last()
    }
}

/// Images and labels of one synthetic batch.
struct Synthetic {
    image: Vec<f32>,
    gaze_px: Vec<f32>,
    truth_px: Vec<f32>,
}

fn normal(rng: &mut ChaCha8Rng, sigma: f32) -> f32 {
    Normal::new(0.0f32, sigma.max(0.0))
        .map(|d| d.sample(rng))
        .unwrap_or(0.0)
}

/// `n` images and labels; `shift` translates each (see [`SyntheticGazeConfig::train_shift_px`]).
fn generate(cfg: &SyntheticGazeConfig, n: usize, shift: u32, rng: &mut ChaCha8Rng) -> Synthetic {
    let [w, h] = cfg.net.image_wh;
    let [rw, rh] = cfg.net.raw_wh.map(|v| v as f32);
    let (sx, sy) = (rw / w as f32, rh / h as f32);
    let table = [0.45f32, 0.42, 0.38];
    let target = [0.92f32, 0.8, 0.12];
    let others = [[0.8f32, 0.15, 0.12], [0.15, 0.25, 0.8]];
    let r = cfg.blob_radius_px;
    let margin = (2.0 * r + 2.0).min(w as f32 / 4.0);
    let mut out = Synthetic {
        image: Vec::with_capacity(n * 6 * w * h),
        gaze_px: Vec::with_capacity(n * 4),
        truth_px: Vec::with_capacity(n * 4),
    };
    for _ in 0..n {
        let disparity = rng.random_range(0.5 * r..2.0 * r + 1.0);
        let (x, y) = match cfg.spread_px {
            Some(s) => (
                (w as f32 + disparity) / 2.0 + rng.random_range(-s..=s),
                h as f32 / 2.0 + rng.random_range(-s..=s),
            ),
            None => (
                rng.random_range(margin + disparity..w as f32 - margin),
                rng.random_range(margin..h as f32 - margin),
            ),
        };
        // A translation of the whole image: on a uniform table, the blob moved by whole pixels.
        let (x, y) = if shift > 0 {
            let m = shift as i32;
            (
                (x + rng.random_range(-m..=m) as f32).clamp(margin + disparity, w as f32 - margin),
                (y + rng.random_range(-m..=m) as f32).clamp(margin, h as f32 - margin),
            )
        } else {
            (x, y)
        };
        let blobs: Vec<([f32; 2], f32, [f32; 3])> = std::iter::once(([x, y], disparity, target))
            .chain((0..cfg.distractors).map(|i| {
                let d = rng.random_range(0.5 * r..2.0 * r + 1.0);
                let p = [
                    rng.random_range(margin + d..w as f32 - margin),
                    rng.random_range(margin..h as f32 - margin),
                ];
                (p, d, others[i % others.len()])
            }))
            .collect();
        for eye in 0..2 {
            let mut img = vec![0f32; 3 * w * h];
            for py in 0..h {
                for px in 0..w {
                    let (cx, cy) = (px as f32 + 0.5, py as f32 + 0.5);
                    let mut colour = table.map(|c| c + normal(rng, 0.03));
                    for (p, d, col) in &blobs {
                        let bx = p[0] - if eye == 1 { *d } else { 0.0 };
                        if (cx - bx).powi(2) + (cy - p[1]).powi(2) < r * r {
                            colour = *col;
                        }
                    }
                    for ch in 0..3 {
                        img[ch * w * h + py * w + px] = colour[ch].clamp(0.0, 1.0);
                    }
                }
            }
            out.image.extend(img);
        }
        let truth = [x * sx, y * sy, (x - disparity) * sx, y * sy];
        let offset = [
            normal(rng, cfg.fixation_offset_frac * rw),
            normal(rng, cfg.fixation_offset_frac * rw),
        ];
        let jitter = cfg.jitter_frac * rw;
        let (jx, jy) = (normal(rng, jitter), normal(rng, jitter));
        let (vx, vy) = (normal(rng, 0.2 * jitter), normal(rng, 0.2 * jitter));
        out.gaze_px.extend([
            truth[0] + offset[0] + jx,
            truth[1] + offset[1] + jy,
            truth[2] + offset[0] + jx + vx,
            truth[3] + offset[1] + jy + vy,
        ]);
        out.truth_px.extend(truth);
    }
    out
}

/// The batch of `s`'s images and labels (the fields the gaze job reads), and its true centres.
fn batch(cfg: &SyntheticGazeConfig, s: Synthetic) -> (HostBatch, Vec<f32>) {
    let b = s.gaze_px.len() / 4;
    let batch = HostBatch {
        items: (0..b)
            .map(|index| Item {
                source: 0,
                index,
                label: 0,
                copy: 0,
            })
            .collect(),
        image: s.image,
        image_wh: cfg.net.image_wh,
        state: vec![],
        gaze_px: s.gaze_px,
        gaze: vec![],
        action: vec![],
        relative_goal: vec![],
        goal: vec![],
        lengths: vec![1; b],
        frames: vec![1; b],
        trajectory: vec![],
        traj_len: 1,
        force_torque: vec![],
        labels: vec![0; b],
    };
    (batch, s.truth_px)
}

/// Mean over rows of [`gaze_error_px`] of `preds` against the rows of `targets`.
fn mean_error(preds: &[Gaze], targets: &[f32]) -> Result<f64> {
    let mut sum = 0.0;
    for (p, t) in preds.iter().zip(targets.chunks(4)) {
        sum += gaze_error_px(p, t)?;
    }
    Ok(sum / preds.len().max(1) as f64)
}

fn gazes(rows: &[f32]) -> Result<Vec<Gaze>> {
    rows.chunks(4)
        .map(|r| {
            Gaze::decode(r).map_err(|e| TrainError::Config {
                field: "synthetic gaze",
                message: e.to_string(),
            })
        })
        .collect()
}

/// Flat `[x_l, y_l, x_r, y_r, ...]` labels as one array per image.
fn rows(gaze_px: &[f32]) -> Vec<[f32; 4]> {
    gaze_px
        .chunks_exact(4)
        .map(|c| [c[0], c[1], c[2], c[3]])
        .collect()
}

/// Most distractor blobs an image may hold: a handful already covers the paper's clutter
/// (at most 7 objects), and drawing each costs a pass over the image.
pub const MAX_DISTRACTORS: usize = 16;

impl SyntheticGazeConfig {
    /// Refuses a configuration that cannot mean anything: a translation of half the image or
    /// more (what `gcda train --gaze-shift-px` refuses too) or more distractors than
    /// [`MAX_DISTRACTORS`].
    pub fn validate(&self) -> Result<()> {
        crate::augment::check_gaze_shift(self.train_shift_px, self.net.image_wh).map_err(|message| {
            TrainError::Config {
                field: "synthetic gaze train_shift_px (--gaze-shift-px)",
                message,
            }
        })?;
        if self.distractors > MAX_DISTRACTORS {
            return Err(TrainError::Config {
                field: "synthetic gaze distractors (--distractors)",
                message: format!(
                    "{} distractor blobs (expected at most {MAX_DISTRACTORS})",
                    self.distractors
                ),
            });
        }
        Ok(())
    }
}

/// Trains the gaze predictor on synthetic blobs and evaluates it every `eval_every` steps.
pub fn run(cfg: &SyntheticGazeConfig, bar: &ProgressBar) -> Result<SyntheticGazeReport> {
    cfg.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let val = generate(
        cfg,
        cfg.eval_images,
        0,
        &mut ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed),
    );
    // Whitening and the constant predictor come from a training-distribution sample, as
    // `gcda train` fits them on the training split.
    let fit = generate(cfg, 2000, 0, &mut ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xf17));
    let fit_gazes = rows(&fit.gaze_px);
    let mut net = cfg.net.clone();
    net.seed = cfg.seed;
    net.optim.learning_rate = cfg.learning_rate;
    // The whitening of the labels as training presents them (translated), as `gcda train` does.
    let mut job = GazeJob::new(net, &fit_gazes, cfg.whiten);
    if cfg.train_shift_px > 0 {
        let shifted = generate(
            cfg,
            2000,
            cfg.train_shift_px,
            &mut ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xf18),
        );
        job = job.whiten_on(&rows(&shifted.gaze_px));
    }
    if cfg.whiten && job.cfg.whitening.is_none() {
        return Err(TrainError::Config {
            field: "synthetic gaze",
            message: "the whitening could not be fitted".into(),
        });
    }
    let device = gcda_nn::cpu_device().autodiff();
    let eval_device = gcda_nn::cpu_device();
    let mut model = job.init(&device)?;
    let optim = job.optim();
    let mut opt = optim.radam.init();
    let (val_batch, truths) = batch(cfg, val);
    let floor_px = mean_error(&gazes(&truths)?, &val_batch.gaze_px)?;
    let constant = gazes(&job.mean_gaze_px)?;
    let constant_px = mean_error(&vec![constant[0]; cfg.eval_images], &val_batch.gaze_px)?;
    let evaluate = |model: &GazePredictor, step: usize| -> Result<CurvePoint> {
        let loss = job.loss(model, &val_batch, &eval_device)?;
        let nll = loss
            .parts
            .iter()
            .find(|(name, _)| *name == "nll")
            .map_or(&loss.total, |(_, t)| t);
        let nll = crate::fit::loss_value(nll)?;
        let [mode, mean, top] = model
            .point_estimates_px(
                val_batch.image_tensor(&eval_device),
                [GazeEstimate::Mode, GazeEstimate::Mean, GazeEstimate::HeaviestMean],
            )
            .map_err(|e| TrainError::Config {
                field: "synthetic gaze",
                message: e.to_string(),
            })?;
        Ok(CurvePoint {
            step,
            nll,
            mode_px: mean_error(&mode, &val_batch.gaze_px)?,
            mean_px: mean_error(&mean, &val_batch.gaze_px)?,
            top_px: mean_error(&top, &val_batch.gaze_px)?,
            mode_vs_truth_px: mean_error(&mode, &truths)?,
        })
    };
    bar.set_length(cfg.steps as u64);
    let mut curve = vec![evaluate(&model.valid(), 0)?];
    let mut train_seconds = 0.0;
    for step in 1..=cfg.steps {
        let started = std::time::Instant::now();
        let data = generate(cfg, optim.batch_size, cfg.train_shift_px, &mut rng);
        let loss = job.loss(&model, &batch(cfg, data).0, &device)?;
        let value = crate::fit::loss_value(&loss.total)?;
        if !value.is_finite() {
            return Err(TrainError::Diverged {
                network: "gaze (synthetic)".into(),
                epoch: 1,
                step: step as u64,
                value,
            });
        }
        let grads = GradientsParams::from_grads(loss.total.backward(), &model);
        model = opt.step(optim.learning_rate, model, grads);
        train_seconds += started.elapsed().as_secs_f64();
        bar.inc(1);
        if step % cfg.eval_every.max(1) == 0 || step == cfg.steps {
            let p = evaluate(&model.valid(), step)?;
            bar.set_message(format!(
                "mode {:.1} px (floor {floor_px:.1}, constant {constant_px:.1})",
                p.mode_px
            ));
            curve.push(p);
        }
    }
    Ok(SyntheticGazeReport {
        config: cfg.clone(),
        floor_px,
        constant_px,
        curve,
        train_seconds,
    })
}

/// Draws the reports' mode error against steps, with the floor and the constant predictor, to a
/// `.png` or `.svg`.
pub fn plot(reports: &[(&str, &SyntheticGazeReport)], path: &Path) -> Result<()> {
    let plot_err = |message: String| TrainError::Plot {
        path: path.into(),
        message,
    };
    let max_step = reports
        .iter()
        .filter_map(|(_, r)| r.last().map(|p| p.step))
        .max()
        .unwrap_or(1)
        .max(1);
    let max_err = reports
        .iter()
        .flat_map(|(_, r)| r.curve.iter().map(|p| p.mode_px).chain([r.constant_px]))
        .filter(|v| v.is_finite())
        .fold(1.0f64, f64::max);
    let size = (760, 440);
    if path.extension().is_some_and(|e| e == "png") {
        draw_curve(
            BitMapBackend::new(path, size).into_drawing_area(),
            reports,
            max_step,
            max_err,
        )
        .map_err(plot_err)
    } else {
        draw_curve(
            SVGBackend::new(path, size).into_drawing_area(),
            reports,
            max_step,
            max_err,
        )
        .map_err(plot_err)
    }
}

fn draw_curve<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    reports: &[(&str, &SyntheticGazeReport)],
    max_step: usize,
    max_err: f64,
) -> std::result::Result<(), String> {
    {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Gaze predictor on synthetic blobs: error of the mixture's mode",
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(0usize..max_step, 0f64..max_err * 1.05)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("optimizer steps (batch 16)")
            .y_desc("radial error, raw px")
            .draw()
            .map_err(|e| e.to_string())?;
        let palette = [BLUE, RED, GREEN, MAGENTA, CYAN];
        for (i, (name, r)) in reports.iter().enumerate() {
            let colour = palette[i % palette.len()];
            chart
                .draw_series(LineSeries::new(
                    r.curve.iter().map(|p| (p.step, p.mode_px)),
                    colour.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?
                .label(name.to_string())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2)));
        }
        if let Some((_, r)) = reports.first() {
            for (value, name, colour) in [
                (r.floor_px, "tracker floor", BLACK),
                (r.constant_px, "constant predictor", RGBColor(128, 128, 128)),
            ] {
                chart
                    .draw_series(LineSeries::new(
                        [(0, value), (max_step, value)],
                        colour.stroke_width(1),
                    ))
                    .map_err(|e| e.to_string())?
                    .label(format!("{name} ({value:.1} px)"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_carry_the_tracker_noise_and_the_floor_is_its_size() {
        let cfg = SyntheticGazeConfig::sim(0);
        let s = generate(&cfg, 400, 0, &mut ChaCha8Rng::seed_from_u64(3));
        let truths = gazes(&s.truth_px).unwrap();
        let floor = mean_error(&truths, &s.gaze_px).unwrap();
        // Offset 5.1 px + jitter 1.5 px per axis: mean radial ~6.7 px.
        assert!((5.5..8.0).contains(&floor), "{floor}");
        // The right eye sees the blob to the left (positive disparity), at the same height.
        for t in &truths {
            assert!(
                t.right_px[0] < t.left_px[0] && (t.left_px[1] - t.right_px[1]).abs() < 1e-4,
                "{t:?}"
            );
        }
    }

    #[test]
    fn a_spread_keeps_the_blob_near_the_centre() {
        let cfg = SyntheticGazeConfig {
            spread_px: Some(4.0),
            ..SyntheticGazeConfig::sim(0)
        };
        let [w, h] = cfg.net.image_wh.map(|v| v as f32);
        let [rw, _] = cfg.net.raw_wh.map(|v| v as f32);
        let scale = rw / w;
        let s = generate(&cfg, 200, 0, &mut ChaCha8Rng::seed_from_u64(5));
        let truths = gazes(&s.truth_px).unwrap();
        for t in &truths {
            // The midpoint of the two eyes' blobs is within the spread of the centre.
            let mx = (t.left_px[0] + t.right_px[0]) / 2.0 / scale;
            let my = t.left_px[1] / scale;
            assert!(
                (mx - w / 2.0).abs() <= 4.0 + 1e-3 && (my - h / 2.0).abs() <= 4.0 + 1e-3,
                "{t:?}"
            );
        }
        // The constant predictor is now a few pixels off, as on a real subtask, not ~130.
        let mean = |k: usize| truths.iter().map(|t| t.left_px[k]).sum::<f32>() / truths.len() as f32;
        let spread = truths
            .iter()
            .map(|t| ((t.left_px[0] - mean(0)).powi(2) + (t.left_px[1] - mean(1)).powi(2)).sqrt())
            .sum::<f32>()
            / truths.len() as f32;
        assert!(spread < 4.0 * 1.5 * scale && spread > scale, "{spread}");
    }
}
