//! Criterion benches: batch-1 inference of every network at the `paper` and `sim` presets, one
//! RAdam training step at batch 16, and the paper-preset control step (gaze + ATC + local action).
//!
//! Run: `cargo bench -p gcda_policy --bench networks` (filter with e.g. `-- infer/paper`).
#![allow(missing_docs)]
#![allow(clippy::unwrap_used, clippy::expect_used)] // bench harness: a failure should abort loudly

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};
use criterion::{Criterion, criterion_group, criterion_main};
use gcda_nn::init::ParamRng;
use gcda_policy::classifier::{AnnotationClassifierConfig, ConvClassifierConfig};
use gcda_policy::gaze::GazePredictorConfig;
use gcda_policy::global::GlobalActionConfig;
use gcda_policy::local::LocalActionConfig;
use gcda_policy::loss::{GlobalTargets, cross_entropy, global_loss, local_loss};
use std::time::Duration;

fn img(b: usize, wh: [usize; 2], device: &Device) -> Tensor<4> {
    ParamRng::new(1).normal_tensor([b, 6, wh[1], wh[0]], 1.0, device)
}

fn rows(b: usize, d: usize, device: &Device) -> Tensor<2> {
    ParamRng::new(2).normal_tensor([b, d], 1.0, device)
}

fn sync<const D: usize>(t: Tensor<D>) {
    let _ = t.into_data();
}

struct Presets {
    name: &'static str,
    gaze: GazePredictorConfig,
    local: LocalActionConfig,
    global: GlobalActionConfig,
    atc: ConvClassifierConfig,
    annot: AnnotationClassifierConfig,
}

fn presets() -> Vec<Presets> {
    vec![
        Presets {
            name: "paper",
            gaze: GazePredictorConfig::paper(),
            local: LocalActionConfig::paper(),
            global: GlobalActionConfig::paper(),
            atc: ConvClassifierConfig::atc_paper(),
            annot: AnnotationClassifierConfig::paper(),
        },
        Presets {
            name: "sim",
            gaze: GazePredictorConfig::sim(),
            local: LocalActionConfig::sim(),
            global: GlobalActionConfig::sim(),
            atc: ConvClassifierConfig::atc_sim(),
            annot: AnnotationClassifierConfig::sim(),
        },
    ]
}

/// Remaining trajectory length used for the global benches: half of `max_len`.
fn bench_len(cfg: &GlobalActionConfig) -> usize {
    cfg.max_len / 2
}

fn infer(c: &mut Criterion) {
    let device = gcda_nn::cpu_device();
    for p in presets() {
        let mut g = c.benchmark_group(format!("infer/{}", p.name));
        g.sample_size(10)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(2));
        let gaze = p.gaze.init(&device).unwrap();
        let gi = img(1, p.gaze.image_wh, &device);
        g.bench_function("gaze_forward", |b| {
            b.iter(|| sync(gaze.forward(gi.clone()).unwrap().means))
        });
        g.bench_function("gaze_predict_mode", |b| {
            b.iter(|| gaze.predict_px(gi.clone()).unwrap())
        });
        let local = p.local.init(&device).unwrap();
        let fi = img(1, p.local.fovea_wh, &device);
        g.bench_function("local_action", |b| {
            b.iter(|| sync(local.forward(fi.clone(), None).unwrap().action))
        });
        let global = p.global.init(&device).unwrap();
        let (s, gz) = (rows(1, 20, &device), rows(1, 4, &device));
        let len = [bench_len(&p.global)];
        g.bench_function("global_action", |b| {
            b.iter(|| {
                sync(
                    global
                        .forward(fi.clone(), Some(s.clone()), Some(gz.clone()), Some(&len))
                        .unwrap()
                        .trajectory
                        .unwrap(),
                )
            })
        });
        let atc = p.atc.init(&device).unwrap();
        g.bench_function("atc", |b| b.iter(|| sync(atc.forward(fi.clone()).unwrap())));
        let annot = p.annot.init(&device).unwrap();
        g.bench_function("annotation_classifier", |b| {
            b.iter(|| sync(annot.forward(fi.clone()).unwrap()))
        });
        if p.name == "paper" {
            // Algorithm 1, one local step: gaze (mode) -> ATC -> local action.
            g.bench_function("control_step_gaze_atc_local", |b| {
                b.iter(|| {
                    let _gaze = gaze.predict_px(gi.clone()).unwrap();
                    sync(atc.forward(fi.clone()).unwrap());
                    sync(local.forward(fi.clone(), None).unwrap().action)
                })
            });
            g.bench_function("control_step_gaze_atc_global", |b| {
                b.iter(|| {
                    let _gaze = gaze.predict_px(gi.clone()).unwrap();
                    sync(atc.forward(fi.clone()).unwrap());
                    sync(
                        global
                            .forward(fi.clone(), Some(s.clone()), Some(gz.clone()), None)
                            .unwrap()
                            .trajectory
                            .unwrap(),
                    )
                })
            });
        }
        g.finish();
    }
}

fn step<M: Module>(
    model: M,
    lr: f64,
    loss: impl Fn(&M) -> Tensor<1>,
    opt: &mut burn::optim::ModuleOptimizer,
) -> M {
    let l = loss(&model);
    let grads = GradientsParams::from_grads(l.backward(), &model);
    opt.step(lr, model, grads)
}

fn train(c: &mut Criterion) {
    let device = gcda_nn::cpu_device().autodiff();
    let b_sz = 16;
    for p in presets() {
        let mut g = c.benchmark_group(format!("train_b16/{}", p.name));
        g.sample_size(10)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(3));
        let fi = img(b_sz, p.local.fovea_wh, &device);

        let mut opt = p.gaze.optim.radam.init();
        let mut gaze = Some(p.gaze.init(&device).unwrap());
        let gi = img(b_sz, p.gaze.image_wh, &device);
        let target = rows(b_sz, 4, &device).abs() * 30.0;
        g.bench_function("gaze", |b| {
            b.iter(|| {
                let m = gaze.take().unwrap();
                gaze = Some(step(
                    m,
                    1e-4,
                    |n| {
                        n.loss_px(&n.forward(gi.clone()).unwrap(), target.clone())
                            .unwrap()
                    },
                    &mut opt,
                ));
            })
        });

        let mut opt = p.local.optim.radam.init();
        let mut local = Some(p.local.init(&device).unwrap());
        let (action, goal) = (rows(b_sz, 14, &device), rows(b_sz, 20, &device));
        g.bench_function("local_action", |b| {
            b.iter(|| {
                let m = local.take().unwrap();
                local = Some(step(
                    m,
                    1e-5,
                    |n| {
                        local_loss(
                            &n.forward(fi.clone(), None).unwrap(),
                            action.clone(),
                            Some(goal.clone()),
                        )
                        .unwrap()
                        .total
                    },
                    &mut opt,
                ));
            })
        });

        let mut opt = p.global.optim.radam.init();
        let mut global = Some(p.global.init(&device).unwrap());
        let lens: Vec<usize> = (0..b_sz).map(|i| 1 + (i * 7) % p.global.max_len).collect();
        let targets = GlobalTargets {
            goal: Some(goal.clone()),
            lengths: lens.clone(),
            trajectory: Some(ParamRng::new(3).normal_tensor([b_sz, p.global.max_len, 20], 1.0, &device)),
            action: None,
        };
        let (s, gz) = (rows(b_sz, 20, &device), rows(b_sz, 4, &device));
        let max_len = p.global.max_len;
        g.bench_function("global_action", |b| {
            b.iter(|| {
                let m = global.take().unwrap();
                global = Some(step(
                    m,
                    1e-5,
                    |n| {
                        global_loss(
                            &n.forward(fi.clone(), Some(s.clone()), Some(gz.clone()), Some(&lens))
                                .unwrap(),
                            &targets,
                            max_len,
                        )
                        .unwrap()
                        .total
                    },
                    &mut opt,
                ));
            })
        });

        let mut opt = p.atc.optim.radam.init();
        let mut atc = Some(p.atc.init(&device).unwrap());
        let labels: Vec<usize> = (0..b_sz).map(|i| i % 2).collect();
        g.bench_function("atc", |b| {
            b.iter(|| {
                let m = atc.take().unwrap();
                atc = Some(step(
                    m,
                    1e-5,
                    |n| cross_entropy(n.forward(fi.clone()).unwrap(), &labels).unwrap(),
                    &mut opt,
                ));
            })
        });
        g.finish();
    }
}

criterion_group!(benches, infer, train);
criterion_main!(benches);
