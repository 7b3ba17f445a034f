//! `gcda_train::train` end to end on a small GraspNeck dataset from the simulator: the run
//! directory, determinism, resume after a stop, and the errors a user meets first.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use gcda_data::{DatasetConfig, DatasetWriter, ImageKind, WriterOptions};
use gcda_policy::Method;
use gcda_policy::method::Preset;
use gcda_train::{NetworkKind, Schedule, TrainError, TrainOptions, train};
use gcda_types::{SubtaskId, TaskId, VisionPreset};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// 8 GraspNeck demonstrations from the simulator, collected once per test process.
fn dataset() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("grasp-neck");
        let preset = VisionPreset::SIM;
        let mut writer = DatasetWriter::create_or_append(
            &path,
            DatasetConfig::from_preset(preset, ImageKind::Global, true),
            WriterOptions::default(),
        )
        .unwrap();
        let cfg = gcda_sim::CollectConfig::new(preset);
        gcda_sim::collect_episodes_range(&cfg, TaskId::Banana, SubtaskId::GraspNeck, 0..8, 3, |ep| {
            writer.append_episode(&ep).map(|_| ())
        })
        .unwrap();
        writer.finish().unwrap();
        (dir, path)
    });
    path
}

fn options(out: &Path, only: &[NetworkKind], epochs: usize) -> TrainOptions {
    TrainOptions {
        only: Some(only.to_vec()),
        seed: 7,
        schedule: Some(Schedule::for_preset(Preset::Tiny, SubtaskId::GraspNeck).with_epochs(epochs)),
        ..TrainOptions::defaults(
            dataset().to_path_buf(),
            TaskId::Banana,
            SubtaskId::GraspNeck,
            Preset::Tiny,
            Method::GcDa,
            out.to_path_buf(),
        )
    }
}

/// The tensors of a safetensors file: its header as JSON (burn writes the metadata map in hash
/// order, so the bytes of two equal checkpoints may differ) and its data bytes.
fn tensors(p: PathBuf) -> (serde_json::Value, Vec<u8>) {
    let b = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let n = u64::from_le_bytes(b[..8].try_into().unwrap()) as usize;
    (serde_json::from_slice(&b[8..8 + n]).unwrap(), b[8 + n..].to_vec())
}

#[test]
fn same_seed_same_weights_and_a_stopped_run_resumes_to_the_same_end() {
    let tmp = tempfile::tempdir().unwrap();
    let nets = [NetworkKind::Atc, NetworkKind::Local];
    let a = train(&options(&tmp.path().join("a"), &nets, 3)).unwrap();
    assert!(a.complete);
    let names: Vec<&str> = a.networks.iter().map(|n| n.name.as_str()).collect();
    assert_eq!(names, ["atc", "local"]);
    for f in [
        "manifest.json",
        "metrics.csv",
        "normalizers.json",
        "summary.json",
        "summary.md",
    ] {
        assert!(tmp.path().join("a").join(f).is_file(), "{f}");
    }
    for f in [
        "best.safetensors",
        "best.json",
        "last.safetensors",
        "last.optim.bpk",
        "state.json",
    ] {
        assert!(tmp.path().join("a/models/local").join(f).is_file(), "{f}");
    }
    assert!(tmp.path().join("a/curves/atc_accuracy.png").is_file());
    // The local network learns: its training loss falls over three epochs.
    let csv = std::fs::read_to_string(tmp.path().join("a/metrics.csv")).unwrap();
    let log = gcda_train::MetricsLog::from_csv(&tmp.path().join("a/metrics.csv"), &csv).unwrap();
    let train_loss = log.series("local", "train", "loss");
    assert_eq!(train_loss.len(), 3, "{train_loss:?}");
    assert!(train_loss[2].1 < train_loss[0].1, "{train_loss:?}");
    assert!(
        a.best("atc", "accuracy")
            .is_some_and(|v| (0.0..=1.0).contains(&v))
    );

    // Stop after 2 epochs (as a kill at an epoch boundary would), then resume.
    let mut stopped = options(&tmp.path().join("b"), &nets, 3);
    stopped.stop_after = Some(2);
    let b1 = train(&stopped).unwrap();
    assert!(!b1.complete);
    let mut resumed = options(&tmp.path().join("b"), &nets, 3);
    resumed.resume = true;
    let b = train(&resumed).unwrap();
    assert!(b.complete);

    for net in ["atc", "local"] {
        let wa = tensors(tmp.path().join(format!("a/models/{net}/last.safetensors")));
        let wb = tensors(tmp.path().join(format!("b/models/{net}/last.safetensors")));
        assert!(
            wa == wb,
            "{net}: resumed weights differ from the uninterrupted run"
        );
        assert_eq!(a.best(net, "loss"), b.best(net, "loss"), "{net}");
    }
    let csv_b = std::fs::read_to_string(tmp.path().join("b/metrics.csv")).unwrap();
    assert_eq!(csv, csv_b, "metrics of the resumed run differ");
}

/// The global network's best checkpoint is its epoch of lowest validation goal error (what
/// predicted closed-loop success on GraspBanana), the other networks' their lowest loss; the
/// choice is recorded in `state.json`.
#[test]
fn the_global_best_checkpoint_is_chosen_on_the_goal_error() {
    let tmp = tempfile::tempdir().unwrap();
    train(&options(
        &tmp.path().join("g"),
        &[NetworkKind::Global, NetworkKind::Atc],
        3,
    ))
    .unwrap();
    let state = |net: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(tmp.path().join(format!("g/models/{net}/state.json"))).unwrap())
            .unwrap()
    };
    let csv_path = tmp.path().join("g/metrics.csv");
    let log =
        gcda_train::MetricsLog::from_csv(&csv_path, &std::fs::read_to_string(&csv_path).unwrap()).unwrap();
    let argmin = |net: &str, metric: &str| {
        let s = log.series(net, "val", metric);
        assert_eq!(s.len(), 3, "{net} {metric}: {s:?}");
        s.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0 as u64
    };
    let g = state("global");
    assert_eq!(g["best_metric"], "goal_error_mm");
    assert_eq!(g["best_epoch"].as_u64(), Some(argmin("global", "goal_error_mm")));
    let a = state("atc");
    assert_eq!(a["best_metric"], "loss");
    assert_eq!(a["best_epoch"].as_u64(), Some(argmin("atc", "loss")));

    // The goal is normalised with the goals' own spread: GraspNeck ends with the right gripper
    // closed in every demonstration (its goal std at the 0.001 floor), while over all frames the
    // gripper opens and closes.
    let norms: gcda_policy::bundle::Normalizers =
        serde_json::from_slice(&std::fs::read(tmp.path().join("g/normalizers.json")).unwrap()).unwrap();
    let goal = norms.goal.as_ref().expect("goal statistics written");
    assert!((goal.std[19] - 1e-3).abs() < 1e-6, "{:?}", goal.std);
    assert!(norms.state.std[19] > 0.05, "{:?}", norms.state.std);
    let manifest = std::fs::read_to_string(tmp.path().join("g/manifest.json")).unwrap();
    assert!(
        manifest.contains("\"goal_statistics\": \"goal-frames\""),
        "{manifest}"
    );
    // Trajectory states are goal-relative by default: one table entry per step before the goal,
    // up to the longest training demonstration.
    let table = norms.trajectory.as_ref().expect("trajectory statistics written");
    assert!(!table.steps_to_go.is_empty() && table.steps_to_go.len() < 64);
    assert!(
        manifest.contains("\"trajectory_statistics\": \"goal-relative\""),
        "{manifest}"
    );
}

#[test]
fn clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    // A subtask the data does not hold.
    let mut o = options(&out, &[NetworkKind::Gaze], 1);
    o.task = TaskId::PickCoin;
    o.subtask = SubtaskId::PickCoin;
    let e = train(&o).unwrap_err().to_string();
    assert!(e.contains("subtask_index") && e.contains("pick-coin"), "{e}");
    // A subtask of another task.
    let mut o = options(&out, &[NetworkKind::Gaze], 1);
    o.subtask = SubtaskId::PickCoin;
    let e = train(&o).unwrap_err().to_string();
    assert!(e.contains("not a subtask of task `banana`"), "{e}");
    // The paper preset on sim-preset data names both sizes.
    let mut o = options(&out, &[NetworkKind::Atc], 1);
    o.preset = Preset::Paper;
    let e = train(&o).unwrap_err().to_string();
    assert!(e.contains("320x180") && e.contains("128x72"), "{e}");
    // A finished run is never overwritten; a resume with another config is refused.
    train(&options(&out, &[NetworkKind::Gaze], 1)).unwrap();
    let e = train(&options(&out, &[NetworkKind::Gaze], 1))
        .unwrap_err()
        .to_string();
    assert!(e.contains("--resume"), "{e}");
    // ...naming the setting that differs.
    let mut o = options(&out, &[NetworkKind::Gaze], 2);
    o.resume = true;
    let e = train(&o).unwrap_err();
    assert!(
        matches!(e, TrainError::Invalid { ref field, .. } if field.starts_with("config.schedule.")),
        "{e}"
    );
    // (The goal statistics matter only where the global network is trained.)
    let mut o = options(&out, &[NetworkKind::Gaze, NetworkKind::Global], 1);
    o.resume = true;
    o.goal_statistics = gcda_train::GoalStatistics::AllFrames;
    let e = train(&o).unwrap_err();
    assert!(
        matches!(e, TrainError::Invalid { ref field, .. } if field == "config.goal_statistics"),
        "{e}"
    );
    let mut o = options(&out, &[NetworkKind::Gaze], 1);
    o.resume = true;
    o.trajectory_statistics = match o.trajectory_statistics {
        gcda_train::TrajectoryStatistics::Absolute => gcda_train::TrajectoryStatistics::GoalRelative,
        gcda_train::TrajectoryStatistics::GoalRelative => gcda_train::TrajectoryStatistics::Absolute,
    };
    let e = train(&o).unwrap_err();
    assert!(
        matches!(e, TrainError::Invalid { ref field, .. } if field == "config.trajectory_statistics"),
        "{e}"
    );
    let mut o = options(&out, &[NetworkKind::Gaze], 1);
    o.resume = true;
    o.gaze_global_share = 0.0;
    let e = train(&o).unwrap_err();
    assert!(
        matches!(e, TrainError::Invalid { ref field, .. } if field == "config.gaze_global_share"),
        "{e}"
    );
    // An absolute gripper target for a gaze predictor alone means nothing: refused before the
    // resume is looked at.
    let mut o = options(&out, &[NetworkKind::Gaze], 1);
    o.resume = true;
    o.gripper_action = gcda_train::GripperAction::Absolute;
    let e = train(&o).unwrap_err();
    assert!(
        matches!(
            e,
            TrainError::Config {
                field: "gripper_action",
                ..
            }
        ),
        "{e}"
    );
    // A state file that claims more epochs than the run asks for is refused on resume.
    let state = out.join("models/gaze/state.json");
    let text = std::fs::read_to_string(&state).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["epochs_done"] = 99.into();
    std::fs::write(&state, v.to_string()).unwrap();
    let mut o = options(&out, &[NetworkKind::Gaze], 1);
    o.resume = true;
    let e = train(&o).unwrap_err().to_string();
    assert!(
        e.contains("epochs_done") && e.contains("99 epochs done of 1"),
        "{e}"
    );
    // A missing dataset names the path.
    let mut o = options(&tmp.path().join("other"), &[NetworkKind::Gaze], 1);
    o.data = tmp.path().join("nope");
    let e = train(&o).unwrap_err().to_string();
    assert!(e.contains("nope"), "{e}");
}

/// Optimizer steps of one epoch of network `net` on the fixture, with `set` applied to the options.
fn steps_with(out: &Path, net: NetworkKind, set: impl FnOnce(&mut TrainOptions)) -> u64 {
    let mut o = options(out, &[net], 1);
    set(&mut o);
    train(&o).unwrap().networks[0].state.steps
}

#[test]
fn the_gaze_predictor_sees_the_global_phase_at_its_share() {
    let tmp = tempfile::tempdir().unwrap();
    let steps = |share: f32, name: &str| {
        steps_with(&tmp.path().join(name), NetworkKind::Gaze, |o| {
            o.gaze_global_share = share
        })
    };
    // GraspNeck's fixture: the local phase is most of each episode, so half of the frames from
    // the global phase means more items per epoch; 0 is every frame once.
    let (once, shared) = (steps(0.0, "once"), steps(0.5, "shared"));
    assert!(shared > once, "{shared} steps at share 0.5, {once} at 0");
    let mut o = options(&tmp.path().join("bad"), &[NetworkKind::Gaze], 1);
    o.gaze_global_share = 1.0;
    let e = train(&o).unwrap_err().to_string();
    assert!(
        e.contains("gaze_global_share") && e.contains("not a share"),
        "{e}"
    );
}

#[test]
fn the_local_network_sees_its_corrections_at_their_share() {
    let tmp = tempfile::tempdir().unwrap();
    let steps = |share: f32, name: &str| {
        steps_with(&tmp.path().join(name), NetworkKind::Local, |o| {
            o.local_beside_share = share
        })
    };
    // GraspNeck's fixture: few local frames have the hand more than 10 mm beside its goal.
    let (once, shared) = (steps(0.0, "once"), steps(0.5, "shared"));
    assert!(shared > once, "{shared} steps at share 0.5, {once} at 0");
}

/// Synthetic ReachRight (3 cases) and PeelRight datasets (`gcda_data::synth`, fast to build)
/// exercise the NSC, case-classifier and per-case local paths.
fn synthetic(dir: &Path, subtask: SubtaskId, n: u64) -> PathBuf {
    let path = dir.join(subtask.name());
    let preset = VisionPreset::SIM;
    let mut writer = DatasetWriter::create_or_append(
        &path,
        DatasetConfig::from_preset(preset, ImageKind::Global, true),
        WriterOptions::default(),
    )
    .unwrap();
    for i in 0..n {
        let mut ep = gcda_data::synth::episode(i, 8, &gcda_data::synth::SynthConfig::default());
        ep.meta.subtask = subtask;
        ep.meta.case = gcda_types::HardToReachCase::ALL[(i % 3) as usize];
        writer.append_episode(&ep).unwrap();
    }
    writer.finish().unwrap();
    path
}

#[test]
fn reach_right_trains_nsc_case_classifier_and_a_local_network_per_case() {
    let tmp = tempfile::tempdir().unwrap();
    let reach = synthetic(tmp.path(), SubtaskId::ReachRight, 12);
    let peel = synthetic(tmp.path(), SubtaskId::PeelRight, 6);
    let mut o = options(&tmp.path().join("run"), &NetworkKind::ALL, 1);
    o.data = reach;
    o.subtask = SubtaskId::ReachRight;
    o.only = None;
    let e = train(&o).unwrap_err().to_string();
    assert!(e.contains("next_data") && e.contains("--next-data"), "{e}");
    o.next_data = Some(peel);
    let s = train(&o).unwrap();
    let names: Vec<&str> = s.networks.iter().map(|n| n.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "gaze",
            "atc",
            "nsc",
            "case",
            "global",
            "local",
            "local-from-left",
            "local-from-right"
        ]
    );
    // The NSC saw both subtasks: its training set is larger than the ATC's (ReachRight only).
    let samples = |n: &str| {
        s.networks
            .iter()
            .find(|x| x.name == n)
            .unwrap()
            .state
            .train_samples
    };
    assert!(
        samples("nsc") > samples("atc"),
        "{} vs {}",
        samples("nsc"),
        samples("atc")
    );
    // The runtime loads it, per-case local networks and all.
    let p =
        gcda_policy::deploy::TrainedPolicy::load(&tmp.path().join("run"), &gcda_nn::cpu_device()).unwrap();
    assert_eq!(p.manifest().networks.len(), 8);
}

/// `local_force_torque` gives a subtask's local-action network the wrist's force/torque (the
/// checkpoint's config says so, which is what the runtime reads); without it GraspNeck's has none.
#[test]
fn local_force_torque_reaches_the_local_network_config() {
    let tmp = tempfile::tempdir().unwrap();
    for (name, on) in [("plain", false), ("ft", true)] {
        let mut o = options(&tmp.path().join(name), &[NetworkKind::Local], 1);
        o.local_force_torque = on;
        train(&o).unwrap();
        let cfg: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(tmp.path().join(name).join("models/local/best.json")).unwrap(),
        )
        .unwrap();
        let found = find_key(&cfg, "force_torque");
        assert_eq!(found, Some(&serde_json::Value::Bool(on)), "{name}: {cfg}");
    }
}

fn find_key<'a>(v: &'a serde_json::Value, key: &str) -> Option<&'a serde_json::Value> {
    match v {
        serde_json::Value::Object(m) => m.get(key).or_else(|| m.values().find_map(|x| find_key(x, key))),
        serde_json::Value::Array(a) => a.iter().find_map(|x| find_key(x, key)),
        _ => None,
    }
}
