//! The training loop shared by every network: epochs of RAdam steps on background-assembled
//! batches, validation every epoch, best and last checkpoints, resume.
//!
//! Layout under the run directory, per network `NAME`:
//! `models/NAME/{best,last}.safetensors` (+ `.json` config), `models/NAME/last.optim.bpk` (RAdam
//! moments, burnpack) and `models/NAME/state.json`, written last: it is the commit point of an
//! epoch. A run killed at any moment resumes from the last committed epoch and, because batch
//! order and augmentation derive from `(seed, network, epoch)` and parameter ids from their paths,
//! ends with exactly the weights and metrics of an uninterrupted run.

use crate::batch::{Item, LoaderSpec};
use crate::error::{Result, TrainError, io};
use crate::jobs::{Job, Metrics};
use crate::metrics::MetricsLog;
use crate::rundir::{RunDir, write_atomic};
use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::Bytes;
use gcda_nn::check::to_vec;
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Instant;

/// Settings of one network's training.
#[derive(Debug, Clone)]
pub struct FitConfig {
    /// Learning-rate decay (the base rate is the network's `OptimConfig`).
    pub decay: LrDecay,
    /// Epochs in total.
    pub epochs: usize,
    /// Run seed (mixed with the network name).
    pub seed: u64,
    /// Batches assembled ahead by the loader thread.
    pub ahead: usize,
    /// Stop (as a kill would) after this many epochs in this invocation; `None` trains to the end.
    pub stop_after: Option<usize>,
}

/// How the learning rate changes over a network's training.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LrDecay {
    /// The same rate throughout (the paper states no schedule).
    Constant,
    /// Cosine from the rate down to `final_fraction` of it at the last step.
    Cosine {
        /// The rate at the last step, as a fraction of the first.
        final_fraction: f64,
    },
}

impl LrDecay {
    /// The multiplier at `step` of `total` steps.
    pub fn factor(self, step: u64, total: u64) -> f64 {
        match self {
            LrDecay::Constant => 1.0,
            LrDecay::Cosine { final_fraction } => {
                let x = (step as f64 / total.max(1) as f64).min(1.0);
                final_fraction + (1.0 - final_fraction) * 0.5 * (1.0 + (std::f64::consts::PI * x).cos())
            }
        }
    }
}

/// What `models/NAME/state.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitState {
    /// Network name.
    pub network: String,
    /// Epochs finished and committed.
    pub epochs_done: usize,
    /// Epochs asked for.
    pub epochs: usize,
    /// Optimiser steps taken.
    pub steps: u64,
    /// Epoch of the best validation value of `best_metric` (the `best` checkpoint).
    pub best_epoch: usize,
    /// That best value (the field keeps its name so older run directories resume).
    pub best_val_loss: f64,
    /// The validation metric the best epoch is chosen on ([`crate::jobs::Job::selection_metric`];
    /// `loss` for runs written before it was recorded).
    #[serde(default = "loss_metric")]
    pub best_metric: String,
    /// Validation metrics of the last epoch.
    pub last_val: Vec<(String, f64)>,
    /// Validation metrics of the best epoch.
    pub best_val: Vec<(String, f64)>,
    /// Training samples per epoch.
    pub train_samples: usize,
    /// Validation samples.
    pub val_samples: usize,
    /// Wall-clock seconds spent training (all invocations).
    pub seconds: f64,
}

fn loss_metric() -> String {
    "loss".into()
}

impl FitState {
    /// Whether every epoch is done.
    pub fn finished(&self) -> bool {
        self.epochs_done >= self.epochs
    }
}

/// How a fit ended.
#[derive(Debug, Clone)]
pub enum FitEnd {
    /// Every epoch done.
    Finished(FitState),
    /// Stopped early by [`FitConfig::stop_after`].
    Stopped(FitState),
}

fn mix(seed: u64, name: &str) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64 ^ seed;
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn read_state(path: &std::path::Path) -> Result<Option<FitState>> {
    match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| TrainError::Invalid {
                path: path.to_path_buf(),
                field: "state".into(),
                message: e.to_string(),
            }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(io(path)(e)),
    }
}

fn metric_map(m: &Metrics) -> Vec<(String, f64)> {
    m.iter().map(|(k, v)| ((*k).to_string(), *v)).collect()
}

/// The value of a `[1]` loss tensor on the host (NaN when it is empty).
pub(crate) fn loss_value(loss: &burn::tensor::Tensor<1>) -> Result<f64> {
    Ok(f64::from(
        to_vec("loss", loss.clone())
            .map_err(|e| TrainError::Config {
                field: "loss",
                message: e.to_string(),
            })?
            .first()
            .copied()
            .unwrap_or(f32::NAN),
    ))
}

/// Trains one network (or resumes it) and returns its final state. `metrics` receives one row per
/// epoch and metric (`train`/`val`) and is written to `metrics.csv` at every epoch's commit.
#[allow(clippy::too_many_arguments)]
pub fn fit<J: Job>(
    job: &J,
    name: &str,
    spec: &Arc<LoaderSpec>,
    train: &[Item],
    val: &[Item],
    run: &RunDir,
    metrics: &mut MetricsLog,
    cfg: &FitConfig,
    bar: &ProgressBar,
) -> Result<FitEnd> {
    if train.is_empty() {
        return Err(TrainError::Config {
            field: "data",
            message: format!("network `{name}` has no training samples"),
        });
    }
    let dir = run.path(format!("models/{name}"));
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let state_path = dir.join("state.json");
    let last = dir.join("last.safetensors");
    let best = dir.join("best.safetensors");
    let optim_path = dir.join("last.optim.bpk");
    let device = gcda_nn::cpu_device().autodiff();
    let eval_device = gcda_nn::cpu_device();
    let seed = mix(cfg.seed, name);
    let optim = job.optim();
    let steps_per_epoch = train.len().div_ceil(optim.batch_size.max(1));

    let prior = read_state(&state_path)?;
    let (model, mut opt, mut state) = match prior {
        Some(s) if s.epochs_done > 0 => {
            if s.epochs != cfg.epochs || s.train_samples != train.len() || s.val_samples != val.len() {
                return Err(TrainError::Invalid {
                    path: state_path,
                    field: "epochs/train_samples/val_samples".into(),
                    message: format!(
                        "the run has {}/{}/{}, this invocation {}/{}/{}",
                        s.epochs,
                        s.train_samples,
                        s.val_samples,
                        cfg.epochs,
                        train.len(),
                        val.len()
                    ),
                });
            }
            if s.epochs_done > s.epochs || s.best_epoch == 0 || s.best_epoch > s.epochs_done {
                return Err(TrainError::Invalid {
                    path: state_path,
                    field: "epochs_done/best_epoch".into(),
                    message: format!(
                        "{} epochs done of {} with the best at epoch {}: expected at most {} done and the best among them",
                        s.epochs_done, s.epochs, s.best_epoch, s.epochs
                    ),
                });
            }
            let model = gcda_nn::checkpoint::with_path_param_ids(job.load(&last, &device)?, seed);
            let bytes = std::fs::read(&optim_path).map_err(io(&optim_path))?;
            let opt = optim
                .radam
                .init()
                .from_bytes(Bytes::from_bytes_vec(bytes))
                .map_err(|e| TrainError::Invalid {
                    path: optim_path.clone(),
                    field: "optimizer".into(),
                    message: e.to_string(),
                })?;
            metrics
                .rows
                .retain(|r| r.network != name || r.epoch <= s.epochs_done);
            (model, opt, s)
        }
        _ => {
            metrics.rows.retain(|r| r.network != name);
            let model = gcda_nn::checkpoint::with_path_param_ids(job.init(&device)?, seed);
            let state = FitState {
                network: name.to_string(),
                epochs_done: 0,
                epochs: cfg.epochs,
                steps: 0,
                best_epoch: 0,
                best_val_loss: f64::INFINITY,
                best_metric: job.selection_metric().to_string(),
                last_val: vec![],
                best_val: vec![],
                train_samples: train.len(),
                val_samples: val.len(),
                seconds: 0.0,
            };
            (model, optim.radam.init(), state)
        }
    };
    let mut model = model;
    bar.set_length((cfg.epochs * steps_per_epoch) as u64);
    bar.set_position((state.epochs_done * steps_per_epoch) as u64);
    bar.set_prefix(name.to_string());
    bar.reset_eta();
    if state.finished() {
        bar.finish_with_message("done earlier");
        return Ok(FitEnd::Finished(state));
    }
    let val_batches = val
        .chunks(optim.batch_size.max(1))
        .map(|c| spec.build(c, None))
        .collect::<Result<Vec<_>>>()?;

    let mut this_invocation = 0;
    while state.epochs_done < cfg.epochs {
        let epoch = state.epochs_done + 1;
        let started = Instant::now();
        let order = LoaderSpec::epoch_order(train, seed ^ (epoch as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let rx = spec.spawn_epoch(order, (seed, epoch as u64), cfg.ahead);
        let mut sums: Vec<(&'static str, f64)> = vec![];
        let mut seen = 0f64;
        for batch in rx {
            let batch = batch?;
            let loss = job.loss(&model, &batch, &device)?;
            let w = batch.len() as f64;
            let total = loss_value(&loss.total)?;
            if !total.is_finite() {
                return Err(TrainError::Diverged {
                    network: name.to_string(),
                    epoch,
                    step: state.steps,
                    value: total,
                });
            }
            let mut parts = vec![("loss", total)];
            for (k, t) in loss.parts {
                let v = to_vec(k, t)
                    .ok()
                    .and_then(|v| v.first().copied())
                    .unwrap_or(f32::NAN);
                parts.push((k, f64::from(v)));
            }
            for (k, v) in parts {
                match sums.iter_mut().find(|(n, _)| *n == k) {
                    Some(e) => e.1 += v * w,
                    None => sums.push((k, v * w)),
                }
            }
            seen += w;
            let grads = GradientsParams::from_grads(loss.total.backward(), &model);
            let total_steps = (cfg.epochs * steps_per_epoch) as u64;
            let lr = optim.learning_rate * cfg.decay.factor(state.steps, total_steps);
            model = opt.step(lr, model, grads);
            state.steps += 1;
            bar.inc(1);
            bar.set_message(format!("epoch {epoch}/{} loss {total:.4}", cfg.epochs));
        }
        let val_metrics = job.evaluate(&model.valid(), &val_batches, &eval_device)?;
        let val_loss = val_metrics
            .iter()
            .find(|(k, _)| *k == "loss")
            .map_or(f64::NAN, |(_, v)| *v);

        for (k, v) in &sums {
            metrics.push(name, epoch, state.steps, "train", k, v / seen.max(1.0));
        }
        for (k, v) in &val_metrics {
            metrics.push(name, epoch, state.steps, "val", k, *v);
        }
        // Commit: weights, optimiser, metrics, then the state file.
        job.save(&model, &last)?;
        let opt_bytes = opt.into_bytes().map_err(|e| TrainError::Invalid {
            path: optim_path.clone(),
            field: "optimizer".into(),
            message: e.to_string(),
        })?;
        write_atomic(&optim_path, &opt_bytes)?;
        state.epochs_done = epoch;
        state.last_val = metric_map(&val_metrics);
        let selected = val_metrics
            .iter()
            .find(|(k, _)| *k == state.best_metric)
            .map_or(val_loss, |(_, v)| *v);
        if selected < state.best_val_loss || state.best_epoch == 0 {
            state.best_val_loss = selected;
            state.best_epoch = epoch;
            state.best_val = state.last_val.clone();
            job.save(&model, &best)?;
        }
        metrics.write_csv(&run.path("metrics.csv"))?;
        state.seconds += started.elapsed().as_secs_f64();
        let json = serde_json::to_vec_pretty(&state).map_err(|e| TrainError::Invalid {
            path: state_path.clone(),
            field: "state".into(),
            message: e.to_string(),
        })?;
        write_atomic(&state_path, &json)?;
        tracing::debug!(network = name, epoch, val_loss, "epoch committed");
        this_invocation += 1;
        if cfg.stop_after.is_some_and(|n| this_invocation >= n) && state.epochs_done < cfg.epochs {
            bar.abandon_with_message(format!("stopped after epoch {epoch}"));
            return Ok(FitEnd::Stopped(state));
        }
    }
    bar.finish_with_message(format!(
        "{} epochs, best val {} {:.4} (epoch {})",
        cfg.epochs, state.best_metric, state.best_val_loss, state.best_epoch
    ));
    Ok(FitEnd::Finished(state))
}

/// A progress bar in the trainer's style (hidden when `visible` is false).
pub fn progress_bar(visible: bool) -> ProgressBar {
    if !visible {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix:>12} [{elapsed_precise}] {bar:30} {pos}/{len} steps {msg} ETA {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}
