//! `gcda bench train`: training throughput of the local- and global-action networks (one RAdam step
//! at batch 16, split into forward + loss, backward and optimiser update), the figure compared
//! with the PyTorch twin (`bench/torch/twin.py`) in the same invocation.
//!
//! Inputs are synthetic but shaped like a real batch (fovea in `[0, 1]`, normalised vectors,
//! trajectory lengths `1 + 7i mod max_len`, the twin's), so the figure is the network's cost, not
//! the data pipeline's (the trainer assembles batches on another thread).

use crate::batch::{HostBatch, Item};
use crate::error::Result;
use crate::jobs::{GlobalJob, Job, LocalJob};
use burn::optim::GradientsParams;
use gcda_nn::init::ParamRng;
use gcda_nn::norm::Normalizer;
use gcda_policy::Method;
use gcda_policy::bundle::Normalizers;
use gcda_policy::method::{LocalNetConfig, Preset};
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// One network's measured training step.
#[derive(Debug, Clone, Serialize)]
pub struct StepTiming {
    /// Network (`local_action`, `global_action`).
    pub network: String,
    /// Median milliseconds of a whole step.
    pub step_ms: f64,
    /// Median milliseconds of forward + loss.
    pub forward_ms: f64,
    /// Median milliseconds of backward.
    pub backward_ms: f64,
    /// Median milliseconds of the RAdam update.
    pub optim_ms: f64,
    /// Samples per second (`16 / step`).
    pub samples_per_s: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn synthetic_batch(b: usize, wh: [usize; 2], max_len: usize) -> HostBatch {
    let mut rng = ParamRng::new(7);
    let rows = |rng: &mut ParamRng, d: usize| rng.normal(b * d, 1.0);
    let lengths: Vec<usize> = (0..b).map(|i| 1 + (i * 7) % max_len).collect();
    let traj_len = lengths.iter().copied().max().unwrap_or(1);
    HostBatch {
        items: (0..b)
            .map(|i| Item {
                source: 0,
                index: i,
                label: i % 2,
                copy: 0,
            })
            .collect(),
        image: rng
            .uniform(b * 6 * wh[0] * wh[1], 0.5)
            .into_iter()
            .map(|v| v + 0.5)
            .collect(),
        image_wh: wh,
        state: rows(&mut rng, 20),
        gaze_px: vec![100.0; b * 4],
        gaze: rows(&mut rng, 4),
        action: rows(&mut rng, 14),
        relative_goal: rows(&mut rng, 20),
        goal: rows(&mut rng, 20),
        lengths,
        frames: vec![0; b],
        trajectory: rows(&mut rng, traj_len * 20),
        traj_len,
        force_torque: rows(&mut rng, 6),
        labels: (0..b).map(|i| i % 2).collect(),
    }
}

fn time_job<J: Job>(job: &J, batch: &HostBatch, steps: usize, name: &str) -> Result<StepTiming> {
    let device = gcda_nn::cpu_device().autodiff();
    let mut model = job.init(&device)?;
    let mut opt = job.optim().radam.init();
    let (mut fw, mut bw, mut op, mut all) = (vec![], vec![], vec![], vec![]);
    for i in 0..steps + 2 {
        let t0 = Instant::now();
        let loss = job.loss(&model, batch, &device)?;
        // Force the forward to finish before timing backward (flex executes eagerly; this read
        // is what the trainer does anyway to log the loss).
        let _ = gcda_nn::check::to_vec("loss", loss.total.clone());
        let t1 = Instant::now();
        let grads = GradientsParams::from_grads(loss.total.backward(), &model);
        let t2 = Instant::now();
        model = opt.step(1e-5, model, grads);
        let t3 = Instant::now();
        if i >= 2 {
            fw.push((t1 - t0).as_secs_f64() * 1e3);
            bw.push((t2 - t1).as_secs_f64() * 1e3);
            op.push((t3 - t2).as_secs_f64() * 1e3);
            all.push((t3 - t0).as_secs_f64() * 1e3);
        }
    }
    let step_ms = median(all);
    Ok(StepTiming {
        network: name.into(),
        step_ms,
        forward_ms: median(fw),
        backward_ms: median(bw),
        optim_ms: median(op),
        samples_per_s: batch.len() as f64 * 1e3 / step_ms,
    })
}

/// Times `steps` RAdam steps at batch 16 of the GC-DA local- and global-action networks at `preset`.
pub fn train_step_timings(preset: Preset, steps: usize) -> Result<Vec<StepTiming>> {
    let id = |n| Normalizer::identity(n);
    let norms = Arc::new(Normalizers {
        state: id(20),
        goal: None,
        action: id(14),
        relative_goal: id(20),
        force_torque: id(6),
        gaze: id(4),
        trajectory: None,
        gripper_action: Default::default(),
    });
    let mut out = vec![];
    if let LocalNetConfig::Reactive(cfg) = Method::GcDa.local_config(preset, false) {
        let batch = synthetic_batch(16, cfg.fovea_wh, 1);
        let job = LocalJob {
            cfg,
            norms: Arc::clone(&norms),
            arm: gcda_types::ArmSide::Right,
        };
        out.push(time_job(&job, &batch, steps, "local_action")?);
    }
    let cfg = Method::GcDa.global_config(preset);
    let batch = synthetic_batch(16, cfg.image_wh, cfg.max_len);
    let job = GlobalJob {
        cfg,
        image: crate::batch::ImageSource::Fovea,
        norms,
        arm: gcda_types::ArmSide::Right,
    };
    out.push(time_job(&job, &batch, steps, "global_action")?);
    Ok(out)
}
