//! Golden, gradient and overfit tests of every GC-DA network and ablation, at the `tiny()` size.
//!
//! Golden files live in `tests/golden/*.json`; regenerate them with
//! `GCDA_BLESS=1 cargo test -p gcda_policy --test networks golden`.

// Test helpers outside #[test] fns: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};
use gcda_nn::init::ParamRng;
use gcda_nn::radam::RAdamConfig;
use gcda_nn::testing::{Golden, check_golden, fingerprint, params_without_gradient};
use gcda_policy::classifier::{AnnotationClassifierConfig, ConvClassifierConfig};
use gcda_policy::gaze::GazePredictorConfig;
use gcda_policy::global::{GlobalActionConfig, GlobalOutput};
use gcda_policy::local::{LocalActionConfig, LocalOutput};
use gcda_policy::loss::{GlobalTargets, cross_entropy, global_loss, local_loss};
use gcda_policy::method::{LocalNetConfig, Method, Preset};
use std::path::PathBuf;

const B: usize = 3;

fn golden_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(format!("{name}.json"))
}

fn image(seed: u64, wh: [usize; 2], device: &Device) -> Tensor<4> {
    ParamRng::new(seed).normal_tensor([B, 6, wh[1], wh[0]], 1.0, device)
}

fn rows(seed: u64, d: usize, device: &Device) -> Tensor<2> {
    ParamRng::new(seed).normal_tensor([B, d], 1.0, device)
}

/// Runs `steps` RAdam steps (lr 3e-3, no weight decay) and returns the first and last loss.
fn overfit<M: Module>(mut model: M, steps: usize, loss_fn: impl Fn(&M) -> Tensor<1>) -> (f32, f32) {
    let mut opt = RAdamConfig {
        weight_decay: 0.0,
        ..RAdamConfig::default()
    }
    .init();
    let mut first = f32::NAN;
    let mut last = f32::NAN;
    for i in 0..steps {
        let loss = loss_fn(&model);
        let v = loss.clone().into_scalar::<f32>();
        if i == 0 {
            first = v;
        }
        last = v;
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = opt.step(3e-3, model, grads);
    }
    (first, last)
}

fn assert_all_params_get_gradient<M: Module>(name: &str, model: &M, loss: Tensor<1>) {
    let grads = GradientsParams::from_grads(loss.backward(), model);
    let missing = params_without_gradient(model, &grads);
    assert!(
        missing.is_empty(),
        "{name}: parameters without gradient: {missing:?}"
    );
}

// ---------- gaze ----------

fn gaze_targets_px(device: &Device) -> Tensor<2> {
    // Inside the 128x72 raw image of the tiny config.
    let v = [
        30.0f32, 20.0, 26.0, 20.5, 90.0, 50.0, 85.0, 50.0, 64.0, 36.0, 60.0, 36.0,
    ];
    Tensor::from_data(burn::tensor::TensorData::new(v.to_vec(), [B, 4]), device)
}

#[test]
fn gaze_gradient_golden_overfit() {
    let cfg = GazePredictorConfig::tiny();
    let ad = gcda_nn::cpu_device().autodiff();
    let net = cfg.init(&ad).unwrap();
    let img = image(1, cfg.image_wh, &ad);
    let loss = net
        .loss_px(&net.forward(img.clone()).unwrap(), gaze_targets_px(&ad))
        .unwrap();
    assert_all_params_get_gradient("gaze", &net, loss);

    let (first, last) = overfit(net, 300, |n| {
        n.loss_px(&n.forward(img.clone()).unwrap(), gaze_targets_px(&ad))
            .unwrap()
    });
    // NLL is unbounded below, so "falls 10x" is read as: the density of the targets rises e^5-fold.
    assert!(last < first - 5.0, "gaze NLL {first} -> {last}");

    let device = gcda_nn::cpu_device();
    let net = cfg.init(&device).unwrap();
    let img = image(1, cfg.image_wh, &device);
    let params = net.forward(img.clone()).unwrap();
    let nll = net.loss_px(&params, gaze_targets_px(&device)).unwrap();
    let gazes = net.predict_px(img).unwrap();
    let mut g = Golden::new();
    g.insert("log_weights".into(), fingerprint(params.log_weights, 6).unwrap());
    g.insert("means".into(), fingerprint(params.means, 8).unwrap());
    g.insert(
        "precision_cholesky".into(),
        fingerprint(params.precision_cholesky, 8).unwrap(),
    );
    g.insert("nll".into(), fingerprint(nll, 1).unwrap());
    g.insert("mode_px".into(), gazes.iter().flat_map(|g| g.encode()).collect());
    check_golden(&golden_path("gaze"), &g, 1e-4, 1e-3).unwrap();
}

// ---------- local ----------

fn local_case(name: &str, cfg: LocalActionConfig) {
    let ad = gcda_nn::cpu_device().autodiff();
    let img = image(2, cfg.fovea_wh, &ad);
    let ft = cfg.force_torque.then(|| rows(3, 6, &ad));
    let action = rows(4, 14, &ad);
    let goal = cfg.goal_conditioned.then(|| rows(5, 20, &ad));
    let loss_of = |n: &gcda_policy::local::LocalActionNet| {
        let out = n.forward(img.clone(), ft.clone()).unwrap();
        local_loss(&out, action.clone(), goal.clone()).unwrap().total
    };
    let net = cfg.init(&ad).unwrap();
    assert_all_params_get_gradient(name, &net, loss_of(&net));
    let (first, last) = overfit(net, 500, loss_of);
    assert!(last < first / 10.0, "{name}: loss {first} -> {last}");

    let device = gcda_nn::cpu_device();
    let net = cfg.init(&device).unwrap();
    let out: LocalOutput = net
        .forward(
            image(2, cfg.fovea_wh, &device),
            cfg.force_torque.then(|| rows(3, 6, &device)),
        )
        .unwrap();
    assert_eq!(out.action.dims(), [B, 14]);
    let mut g = Golden::new();
    g.insert("action".into(), fingerprint(out.action, 14).unwrap());
    if let Some(goal) = out.relative_goal {
        assert_eq!(goal.dims(), [B, 20]);
        g.insert("relative_goal".into(), fingerprint(goal, 8).unwrap());
    }
    check_golden(&golden_path(name), &g, 1e-4, 1e-3).unwrap();
}

#[test]
fn local_gc_da() {
    local_case("local_gc_da", LocalActionConfig::tiny());
}

#[test]
fn local_gc_da_force_torque() {
    local_case(
        "local_gc_da_ft",
        LocalActionConfig::tiny().with_force_torque(true),
    );
}

#[test]
fn local_nogc() {
    local_case(
        "local_nogc",
        LocalActionConfig::tiny().with_goal_conditioning(false),
    );
}

#[test]
fn local_nogc_force_torque() {
    local_case(
        "local_nogc_ft",
        LocalActionConfig::tiny()
            .with_goal_conditioning(false)
            .with_force_torque(true),
    );
}

// ---------- global ----------

const LENGTHS: [usize; B] = [4, 1, 6];

fn global_case(name: &str, cfg: GlobalActionConfig) {
    let ad = gcda_nn::cpu_device().autodiff();
    let img = image(6, cfg.image_wh, &ad);
    let state = cfg.use_state.then(|| rows(7, 20, &ad));
    let gaze = cfg.use_gaze.then(|| rows(8, 4, &ad));
    let targets = GlobalTargets {
        goal: cfg.goal_conditioned.then(|| rows(9, 20, &ad)),
        lengths: LENGTHS.to_vec(),
        trajectory: Some(ParamRng::new(10).normal_tensor([B, cfg.max_len, 20], 1.0, &ad)),
        action: Some(rows(11, 14, &ad)),
    };
    let max_len = cfg.max_len;
    let loss_of = |n: &gcda_policy::global::GlobalActionNet| {
        let out = n
            .forward(img.clone(), state.clone(), gaze.clone(), Some(&LENGTHS))
            .unwrap();
        global_loss(&out, &targets, max_len).unwrap().total
    };
    let net = cfg.init(&ad).unwrap();
    assert_all_params_get_gradient(name, &net, loss_of(&net));
    let (first, last) = overfit(net, 600, loss_of);
    assert!(last < first / 10.0, "{name}: loss {first} -> {last}");

    let device = gcda_nn::cpu_device();
    let net = cfg.init(&device).unwrap();
    let img = image(6, cfg.image_wh, &device);
    let state = cfg.use_state.then(|| rows(7, 20, &device));
    let gaze = cfg.use_gaze.then(|| rows(8, 4, &device));
    let out: GlobalOutput = net
        .forward(img.clone(), state.clone(), gaze.clone(), Some(&LENGTHS))
        .unwrap();
    let mut g = Golden::new();
    if let Some(t) = out.trajectory.clone() {
        assert_eq!(t.dims(), [B, 6, 20]);
        // Padding of a row does not change its valid predictions: row 1 alone (length 1).
        g.insert("trajectory".into(), fingerprint(t, 10).unwrap());
        g.insert(
            "valid".into(),
            gcda_nn::check::to_vec("valid", out.valid.clone().unwrap()).unwrap(),
        );
        let inf = net.forward(img, state, gaze, None).unwrap();
        assert!(inf.layout_lengths.iter().all(|&n| (1..=max_len).contains(&n)));
        g.insert(
            "length".into(),
            fingerprint(out.length.clone().unwrap(), 3).unwrap(),
        );
    }
    if let Some(a) = out.action {
        assert_eq!(a.dims(), [B, 14]);
        g.insert("action".into(), fingerprint(a, 14).unwrap());
    }
    if let Some(goal) = out.goal {
        g.insert("goal".into(), fingerprint(goal, 8).unwrap());
    }
    check_golden(&golden_path(name), &g, 1e-4, 1e-3).unwrap();
}

#[test]
fn global_every_method() {
    for m in Method::ALL {
        let cfg = m.global_config(Preset::Tiny);
        global_case(&format!("global_{}", m.name().replace('-', "_")), cfg);
    }
}

#[test]
fn local_traj_ablation() {
    match Method::Traj.local_config(Preset::Tiny, false) {
        LocalNetConfig::Trajectory(cfg) => global_case("local_traj", cfg),
        other => panic!("expected a trajectory local net, got {other:?}"),
    }
}

#[test]
fn padded_rows_do_not_change_valid_outputs() {
    let device = gcda_nn::cpu_device();
    let cfg = GlobalActionConfig::tiny();
    let net = cfg.init(&device).unwrap();
    let img = image(6, cfg.image_wh, &device);
    let state = rows(7, 20, &device);
    let gaze = rows(8, 4, &device);
    let all = net
        .forward(
            img.clone(),
            Some(state.clone()),
            Some(gaze.clone()),
            Some(&LENGTHS),
        )
        .unwrap();
    let one = net
        .forward(
            img.narrow(0, 0, 1),
            Some(state.narrow(0, 0, 1)),
            Some(gaze.narrow(0, 0, 1)),
            Some(&LENGTHS[..1]),
        )
        .unwrap();
    let a = gcda_nn::check::to_vec("a", all.trajectory.unwrap().slice([0..1, 0..3])).unwrap();
    let b = gcda_nn::check::to_vec("b", one.trajectory.unwrap().slice([0..1, 0..3])).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-4, "{x} vs {y}");
    }
}

// ---------- classifiers ----------

#[test]
fn conv_classifiers() {
    for (name, cfg, labels) in [
        ("atc", ConvClassifierConfig::tiny(2), vec![0usize, 1, 1]),
        ("case", ConvClassifierConfig::tiny(3), vec![0usize, 2, 1]),
    ] {
        let ad = gcda_nn::cpu_device().autodiff();
        let img = image(12, cfg.fovea_wh, &ad);
        let loss_of = |n: &gcda_policy::classifier::ConvClassifier| {
            cross_entropy(n.forward(img.clone()).unwrap(), &labels).unwrap()
        };
        let net = cfg.init(&ad).unwrap();
        assert_all_params_get_gradient(name, &net, loss_of(&net));
        let (first, last) = overfit(net, 300, loss_of);
        assert!(last < first / 10.0, "{name}: loss {first} -> {last}");
        let device = gcda_nn::cpu_device();
        let logits = cfg
            .init(&device)
            .unwrap()
            .forward(image(12, cfg.fovea_wh, &device))
            .unwrap();
        assert_eq!(logits.dims(), [B, cfg.n_classes]);
        let mut g = Golden::new();
        g.insert("logits".into(), fingerprint(logits, 9).unwrap());
        check_golden(&golden_path(name), &g, 1e-4, 1e-3).unwrap();
    }
}

#[test]
fn annotation_classifier() {
    let cfg = AnnotationClassifierConfig::tiny();
    let labels = vec![1usize, 0, 1];
    let ad = gcda_nn::cpu_device().autodiff();
    let img = image(13, cfg.fovea_wh, &ad);
    let loss_of = |n: &gcda_policy::classifier::AnnotationClassifier| {
        cross_entropy(n.forward(img.clone()).unwrap(), &labels).unwrap()
    };
    let net = cfg.init(&ad).unwrap();
    assert_all_params_get_gradient("annotation", &net, loss_of(&net));
    let (first, last) = overfit(net, 800, loss_of);
    assert!(last < first / 10.0, "annotation: loss {first} -> {last}");
}

fn to_f32s<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

/// Plain-Rust forward of the annotation classifier from its own weights (3x3 "same" convs, ReLU,
/// 2x2 max-pools, global average, 2-layer MLP), independent of every burn kernel.
fn annotation_reference(
    net: &gcda_policy::classifier::AnnotationClassifier,
    x: Vec<f32>,
    dims: [usize; 4],
) -> Vec<f32> {
    let [b, mut c, mut h, mut w] = dims;
    let mut x = x;
    for (conv, &pool) in net.convs.iter().zip(&net.pool_after) {
        let wt = to_f32s(conv.weight.val());
        let bias = to_f32s(conv.bias.as_ref().unwrap().val());
        let co = bias.len();
        let mut y = vec![0f32; b * co * h * w];
        for (bo, out) in y.chunks_mut(h * w).enumerate() {
            let (bi, o) = (bo / co, bo % co);
            for yy in 0..h {
                for xx in 0..w {
                    let mut s = bias[o];
                    for ci in 0..c {
                        for ky in 0..3 {
                            for kx in 0..3 {
                                let (iy, ix) = ((yy + ky).wrapping_sub(1), (xx + kx).wrapping_sub(1));
                                if iy < h && ix < w {
                                    s += x[((bi * c + ci) * h + iy) * w + ix]
                                        * wt[((o * c + ci) * 3 + ky) * 3 + kx];
                                }
                            }
                        }
                    }
                    out[yy * w + xx] = s.max(0.0);
                }
            }
        }
        (x, c) = (y, co);
        if pool {
            let (oh, ow) = (h / 2, w / 2);
            let mut p = vec![0f32; b * c * oh * ow];
            for (bc, out) in p.chunks_mut(oh * ow).enumerate() {
                for oy in 0..oh {
                    for ox in 0..ow {
                        let at = |dy: usize, dx: usize| x[(bc * h + 2 * oy + dy) * w + 2 * ox + dx];
                        out[oy * ow + ox] = at(0, 0).max(at(0, 1)).max(at(1, 0)).max(at(1, 1));
                    }
                }
            }
            (x, h, w) = (p, oh, ow);
        }
    }
    let mut feats: Vec<f32> = x
        .chunks(h * w)
        .map(|m| m.iter().sum::<f32>() / (h * w) as f32)
        .collect();
    let n_layers = net.mlp.layers.len();
    for (i, layer) in net.mlp.layers.iter().enumerate() {
        let wt = to_f32s(layer.weight.val());
        let bias = to_f32s(layer.bias.as_ref().unwrap().val());
        let (d_in, d_out) = (wt.len() / bias.len(), bias.len());
        feats = feats
            .chunks(d_in)
            .flat_map(|row| {
                (0..d_out).map(|o| {
                    let s = bias[o] + (0..d_in).map(|k| row[k] * wt[k * d_out + o]).sum::<f32>();
                    if i + 1 < n_layers { s.max(0.0) } else { s }
                })
            })
            .collect();
    }
    feats
}

/// Golden outputs of the annotation classifier (blessed for its He-initialised convolutions), and
/// the same logits recomputed in plain Rust from the network's weights: a kernel-level
/// disagreement shows as a failure of its own.
#[test]
fn annotation_classifier_golden() {
    let cfg = AnnotationClassifierConfig::tiny();
    let device = gcda_nn::cpu_device();
    let net = cfg.init(&device).unwrap();
    let input = image(13, cfg.fovea_wh, &device);
    let dims = input.dims();
    let logits = net.forward(input.clone()).unwrap();
    let reference = annotation_reference(&net, to_f32s(input), dims);
    for (i, (got, want)) in to_f32s(logits.clone()).iter().zip(&reference).enumerate() {
        assert!(
            (got - want).abs() <= 1e-5 + 1e-4 * want.abs(),
            "logit {i}: burn {got}, plain-Rust reference {want}"
        );
    }
    let mut g = Golden::new();
    g.insert("logits".into(), fingerprint(logits, 6).unwrap());
    check_golden(&golden_path("annotation"), &g, 1e-4, 1e-3).unwrap();
}

// ---------- shapes, configs, checkpoints ----------

#[test]
fn wrong_shapes_are_errors_not_panics() {
    let device = gcda_nn::cpu_device();
    let local = LocalActionConfig::tiny().init(&device).unwrap();
    let err = local
        .forward(Tensor::zeros([1, 6, 10, 10], &device), None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("fovea") && err.contains("[_, 6, 18, 32]"), "{err}");
    assert!(
        local
            .forward(
                Tensor::zeros([1, 6, 18, 32], &device),
                Some(Tensor::zeros([1, 6], &device))
            )
            .is_err()
    );
    let global = GlobalActionConfig::tiny().init(&device).unwrap();
    let img = Tensor::zeros([1, 6, 18, 32], &device);
    assert!(
        global
            .forward(img.clone(), None, Some(Tensor::zeros([1, 4], &device)), None)
            .is_err()
    );
    assert!(
        global
            .forward(
                img.clone(),
                Some(Tensor::zeros([1, 19], &device)),
                Some(Tensor::zeros([1, 4], &device)),
                None
            )
            .is_err()
    );
    assert!(
        global
            .forward(
                img.clone(),
                Some(Tensor::zeros([1, 20], &device)),
                Some(Tensor::zeros([1, 4], &device)),
                Some(&[7])
            )
            .is_err()
    );
    // A non-finite state (what corrupt normalizers make of any input) gives a NaN length: an
    // error naming it, not a plan of zero steps (which panicked on `n - 1`).
    let nan = global
        .forward(
            img,
            Some(Tensor::full([1, 20], f32::NAN, &device)),
            Some(Tensor::zeros([1, 4], &device)),
            None,
        )
        .unwrap_err()
        .to_string();
    assert!(nan.contains("remaining length is NaN"), "{nan}");
    let mut bad = GlobalActionConfig::tiny();
    bad.trajectory_transformer.d_model = 16;
    assert!(bad.init(&device).is_err());
}

#[test]
fn checkpoint_round_trip_and_mismatch() {
    let device = gcda_nn::cpu_device();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("local.safetensors");
    let cfg = LocalActionConfig::tiny();
    let net = cfg.init(&device).unwrap();
    gcda_nn::checkpoint::save(&net, &cfg, &path).unwrap();
    let cfg2: LocalActionConfig = gcda_nn::checkpoint::load_config(&path).unwrap();
    assert_eq!(cfg2, cfg);
    let fresh = LocalActionConfig { seed: 5, ..cfg2 }.init(&device).unwrap();
    let loaded = gcda_nn::checkpoint::load_weights(fresh, &path).unwrap();
    let img = image(2, cfg.fovea_wh, &device);
    let a = gcda_nn::check::to_vec("a", net.forward(img.clone(), None).unwrap().action).unwrap();
    let b = gcda_nn::check::to_vec("b", loaded.forward(img, None).unwrap().action).unwrap();
    assert_eq!(a, b);
    // The F/T variant has more Goal Transformer tokens: the position embedding shape differs.
    let ft = cfg.clone().with_force_torque(true).init(&device).unwrap();
    let err = gcda_nn::checkpoint::load_weights(ft, &path)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("tokenizer.position") && err.contains("[20, 8]") && err.contains("[26, 8]"),
        "{err}"
    );
}

#[test]
fn presets_build_and_validate() {
    let device = gcda_nn::cpu_device();
    GazePredictorConfig::paper().validate().unwrap();
    GazePredictorConfig::sim().validate().unwrap();
    for m in Method::ALL {
        for p in [Preset::Paper, Preset::Sim] {
            m.global_config(p).validate().unwrap();
            match m.local_config(p, true) {
                LocalNetConfig::Reactive(c) => c.validate().unwrap(),
                LocalNetConfig::Trajectory(c) => c.validate().unwrap(),
            }
        }
    }
    // Building a sim network is cheap enough to do here.
    assert!(LocalActionConfig::sim().init(&device).unwrap().num_params() > 10_000);
}

/// A bad value in a sub-config is named by its path in the network's config file (the
/// `vision.foveated` encoder, the `state_transformer`), not by the sub-config's own name.
#[test]
fn config_errors_name_the_json_path() {
    let mut g = Method::GcDa.global_config(Preset::Sim);
    g.state_transformer.d_ff = 1_000_000_000;
    let e = g.validate().unwrap_err().to_string();
    assert!(e.contains("state_transformer.d_ff"), "{e}");
    let mut g = Method::GcDa.global_config(Preset::Sim);
    match &mut g.vision {
        gcda_policy::common::VisionConfig::Foveated(c) => c.blocks[1].channels = 1_000_000_000,
        gcda_policy::common::VisionConfig::Global(_) => panic!("GC-DA's global network is foveated"),
    }
    let e = g.validate().unwrap_err().to_string();
    assert!(e.contains("vision.foveated.blocks[1].channels"), "{e}");
    let mut l = LocalActionConfig::sim();
    l.resnet.blocks[0].stride = 1000;
    let e = l.validate().unwrap_err().to_string();
    assert!(e.contains("resnet.blocks[0].stride"), "{e}");
}
