//! End to end: tiny networks trained in the test on a tiny simulator PickCoin dataset run a full
//! PickCoin episode through the executor in process and through the gRPC server, with identical
//! commands both ways.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use gcda_cli::commands::run::{TrialOptions, closed_loop_trials};
use gcda_data::{DatasetConfig, DatasetWriter, ImageKind, WriterOptions};
use gcda_policy::Method;
use gcda_policy::deploy::TrainedProvider;
use gcda_policy::method::Preset;
use gcda_runtime::{ControllerConfig, PolicyError, PolicyProvider, PushConfig, TaskController, run_task};
use gcda_server::{ServerConfig, run_remote, serve_with_listener};
use gcda_sim::{CollectConfig, SimRobot};
use gcda_train::{Schedule, TrainOptions};
use gcda_types::{Command, ManualClock, SubtaskId, TaskId, VisionPreset};
use std::path::{Path, PathBuf};

fn collect(dir: &Path) -> PathBuf {
    let path = dir.join("pick-coin");
    let preset = VisionPreset::SIM;
    let mut writer = DatasetWriter::create_or_append(
        &path,
        DatasetConfig::from_preset(preset, ImageKind::Global, true),
        WriterOptions::default(),
    )
    .unwrap();
    let cfg = CollectConfig::new(preset);
    gcda_sim::collect_episodes_range(&cfg, TaskId::PickCoin, SubtaskId::PickCoin, 0..6, 11, |ep| {
        writer.append_episode(&ep).map(|_| ())
    })
    .unwrap();
    writer.finish().unwrap();
    path
}

fn robot(seed: u64) -> SimRobot {
    let cfg = CollectConfig::new(VisionPreset::SIM);
    SimRobot::new(gcda_sim::start_world(TaskId::PickCoin, SubtaskId::PickCoin, seed, &cfg).unwrap())
}

#[test]
fn trained_models_run_the_same_in_process_and_through_grpc() {
    let tmp = tempfile::tempdir().unwrap();
    let data = collect(tmp.path());
    let run = tmp.path().join("run");
    let summary = gcda_train::train(&TrainOptions {
        seed: 1,
        schedule: Some(Schedule::for_preset(Preset::Tiny, SubtaskId::PickCoin).with_epochs(1)),
        ..TrainOptions::defaults(
            data,
            TaskId::PickCoin,
            SubtaskId::PickCoin,
            Preset::Tiny,
            Method::GcDa,
            run.clone(),
        )
    })
    .unwrap();
    let names: Vec<&str> = summary.networks.iter().map(|n| n.name.as_str()).collect();
    assert_eq!(names, ["gaze", "atc", "global", "local"]);
    refused_at_the_paper_preset(&run);
    ablation_cells_resume_and_report(tmp.path(), &run);
    gaze_evaluation_reports(tmp.path(), &run);

    // Tiny networks see 128x72 images; the controller crops the sim preset's views for them.
    let device = gcda_nn::cpu_device();
    let mut provider = TrainedProvider::load(std::slice::from_ref(&run), &device).unwrap();
    let subtasks = vec![SubtaskId::PickCoin];
    // Networks trained for one epoch wander; 40 ticks show the equality without wandering into
    // poses the arm cannot hold.
    let config = ControllerConfig {
        max_steps: 40,
        ..ControllerConfig::for_preset(VisionPreset::SIM)
    };
    let mut ctl = TaskController::with_subtasks(subtasks.clone(), config, PushConfig::default());
    let mut sim = robot(42);
    let local = run_task(
        &mut sim,
        &mut ManualClock::default(),
        &mut ctl,
        &mut provider,
        &mut |_| {},
    );
    assert_eq!(local.robot_fault, None);
    assert_eq!(
        local.results.len(),
        1,
        "the episode must end: {:?}",
        local.results
    );
    let local_cmds: Vec<Command> = local.ticks.iter().map(|t| t.command.clone()).collect();
    assert!(local_cmds.len() > 1);
    assert!(
        local_cmds.iter().any(|c| !matches!(c, Command::Hold)),
        "the trained networks moved the robot at least once"
    );

    let rt = tokio::runtime::Runtime::new().unwrap();
    let listener = rt.block_on(tokio::net::TcpListener::bind("127.0.0.1:0")).unwrap();
    let addr = listener.local_addr().unwrap();
    let runs = vec![run.clone()];
    let factory = move || -> Result<Box<dyn PolicyProvider + Send>, PolicyError> {
        TrainedProvider::load(&runs, &gcda_nn::cpu_device())
            .map(|p| Box::new(p) as Box<dyn PolicyProvider + Send>)
            .map_err(|e| PolicyError::new("provider", e.to_string()))
    };
    rt.spawn(serve_with_listener(
        listener,
        ServerConfig::new("pick-coin", subtasks, config),
        factory,
        std::future::pending(),
    ));
    let mut sim2 = robot(42);
    let remote = run_remote(
        &format!("http://{addr}"),
        None,
        &mut sim2,
        &mut ManualClock::default(),
        1000,
    );
    assert_eq!(remote.error, None);
    // burn's CPU kernels are not bitwise reproducible from call to call (the same input can differ
    // in the last bits, see the crate README), so "identical" is: the same command kinds, and every
    // number within 1e-6 (m, rad) — far below the 0.1 mm the arms can resolve.
    assert_eq!(remote.commands.len(), local_cmds.len());
    let mut worst = 0f32;
    for (a, b) in remote.commands.iter().zip(&local_cmds) {
        let (va, vb) = (command_values(a), command_values(b));
        assert_eq!(va.len(), vb.len(), "{a:?} vs {b:?}");
        for (x, y) in va.iter().zip(&vb) {
            worst = worst.max((x - y).abs());
        }
    }
    assert!(worst < 1e-6, "largest difference {worst}");
    let (sa, sb) = (sim2.world.state().encode(), sim.world.state().encode());
    for (x, y) in sa.iter().zip(&sb) {
        assert!((x - y).abs() < 1e-5, "{sa:?} vs {sb:?}");
    }

    // `gcda run --record`: the same kind of trial, written as a dataset that reads back.
    let rec = tmp.path().join("rollouts");
    let trials = closed_loop_trials(
        TaskId::PickCoin,
        &mut provider,
        &TrialOptions {
            trials: 2,
            record: Some(&rec),
            max_steps: 40,
            ..coin_trials()
        },
    )
    .unwrap();
    gcda_data::validate(&rec).unwrap();
    let ds = gcda_data::Dataset::open(&rec).unwrap();
    assert_eq!(ds.num_episodes(), 2, "one episode per subtask per trial");
    for (e, trial) in trials.iter().enumerate() {
        let ep = ds.read_episode(e).unwrap();
        assert_eq!(ep.meta.subtask, SubtaskId::PickCoin);
        assert_eq!(ep.meta.seed, Some(trial.seed));
        // Every tick's observation plus the final state as the goal frame.
        assert_eq!(ep.frames.len(), trial.subtasks[0].ticks + 1);
        let start = robot(trial.seed).world.state();
        assert_eq!(ep.frames[0].state, start, "starts in the trial's start state");
        assert_eq!(ep.meta.goal_frame, ep.frames.len() - 1);
        let a = ep.frames[0].action.encode();
        let d = gcda_types::Action::between(&ep.frames[0].state, &ep.frames[1].state).encode();
        assert_eq!(a, d, "actions are the executed s_(t+1) - s_t");
        assert!(ep.frames.iter().all(|f| f.fovea.is_some()));
    }

    // Rollouts are never appended to demonstrations: a dataset of `gcda sim collect` refuses them,
    // naming both producers, and keeps its one episode.
    let demos = tmp.path().join("demos");
    let mut cfg = CollectConfig::new(VisionPreset::SIM);
    cfg.task.distractors = [0, 0];
    gcda_cli::commands::sim::collect(TaskId::PickCoin, SubtaskId::PickCoin, 1, 3, &cfg, &demos, false)
        .unwrap();
    let e = closed_loop_trials(
        TaskId::PickCoin,
        &mut provider,
        &TrialOptions {
            record: Some(&demos),
            ..coin_trials()
        },
    )
    .unwrap_err();
    let e = format!("{e:#}");
    assert!(
        e.contains("producer gcda sim collect") && e.contains("gcda run --record"),
        "{e}"
    );
    assert_eq!(gcda_data::Dataset::open(&demos).unwrap().num_episodes(), 1);

    // A network that policy.json lists but whose folder is gone is named as missing.
    let (local, aside) = (run.join("models/local"), tmp.path().join("local-aside"));
    std::fs::rename(&local, &aside).unwrap();
    let e = TrainedProvider::load(std::slice::from_ref(&run), &device)
        .unwrap_err()
        .to_string();
    std::fs::rename(&aside, &local).unwrap();
    assert!(e.contains("network `local`") && e.contains("is missing"), "{e}");

    // `gcda run --oracle-gaze --trace`: the fovea follows the synthetic operator's gaze on the
    // coin (its fixation offsets are 1% of the width, ~5 px here), while the tiny gaze predictor
    // trained for one epoch is far off; the trace records both distances per tick.
    let trace_of = |oracle_gaze: bool, provider: &mut TrainedProvider| {
        let dir = tmp.path().join(format!("trace_{oracle_gaze}"));
        closed_loop_trials(
            TaskId::PickCoin,
            provider,
            &TrialOptions {
                trace: Some(&dir),
                max_steps: 12,
                oracle_gaze,
                ..coin_trials()
            },
        )
        .unwrap();
        assert!(dir.join("trial_000.svg").is_file());
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("trial_000.json")).unwrap()).unwrap();
        json["points"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|p| p["gaze_error_px"].as_f64())
            .collect::<Vec<f64>>()
    };
    let oracle = trace_of(true, &mut provider);
    let learned = trace_of(false, &mut provider);
    assert!(oracle.len() >= 10, "{oracle:?}");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(mean(&oracle) < 12.0, "oracle gaze error {oracle:?}");
    assert!(
        mean(&learned) > mean(&oracle),
        "learned {learned:?} vs oracle {oracle:?}"
    );

    // `gcda run --rrd` (built with the `rerun` feature): one trial as a Rerun recording, under its
    // final name only once it is complete, with every tick's two PNG camera images in it.
    #[cfg(feature = "rerun")]
    {
        let rrd = tmp.path().join("rrd").join("coin.rrd");
        let run = |ticks: usize, provider: &mut TrainedProvider| {
            closed_loop_trials(
                TaskId::PickCoin,
                provider,
                &TrialOptions {
                    rrd: Some(&rrd),
                    max_steps: ticks,
                    ..coin_trials()
                },
            )
            .unwrap();
            std::fs::read(&rrd).unwrap()
        };
        let short = run(2, &mut provider);
        let long = run(8, &mut provider);
        assert!(!tmp.path().join("rrd").join("coin.rrd.partial").exists());
        assert_eq!(&long[..4], b"RRF2", "Rerun's file header");
        // Six more ticks of two 512x288 PNG images (tens of kB each).
        assert!(
            long.len() > short.len() + 6 * 2 * 10_000,
            "{} vs {} bytes",
            long.len(),
            short.len()
        );
    }
}

/// `gcda run` and `gcda serve` refuse a run trained for the sim preset's image sizes at
/// `--preset paper` when they load it, naming the run and both presets; neither starts.
fn refused_at_the_paper_preset(run: &Path) {
    let models = run.to_str().unwrap();
    let run_args = ["run", "--task", "pick-coin", "--sim", "--trials", "1"];
    let serve_args = ["serve", "--task", "pick-coin", "--listen", "127.0.0.1:0"];
    for args in [&run_args[..], &serve_args[..]] {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_gcda"))
            .args(args)
            .args(["--models", models, "--preset", "paper"])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let started = std::time::Instant::now();
        while child.try_wait().unwrap().is_none() {
            if started.elapsed() > std::time::Duration::from_secs(120) {
                child.kill().unwrap();
                panic!("`gcda {}` accepted a sim run at --preset paper", args[0]);
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{err}");
        assert!(
            err.contains(models)
                && err.contains("trained at preset `tiny`")
                && err.contains("preset `paper`"),
            "{err}"
        );
    }
}

/// Whether a command succeeded, and its stdout then stderr as text.
fn outcome(o: &std::process::Output) -> (bool, String) {
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.success(), text)
}

/// `gcda eval gaze` at a small size: three conditions (0 and 2 distractors, and the unseen cloths
/// at 2) on one fresh scene each, written as a table, JSON and a plot; a count the scenes cannot
/// hold is refused before anything runs.
fn gaze_evaluation_reports(dir: &Path, run: &Path) {
    let out = dir.join("gaze-eval");
    let eval_gaze = |models: &Path, out: &Path, extra: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_gcda"))
            .args(["eval", "gaze", "--scenes", "1"])
            .arg("--models")
            .arg(models)
            .arg("--out")
            .arg(out)
            .args(extra)
            .output()
            .unwrap();
        outcome(&o)
    };
    let (ok, text) = eval_gaze(run, &out, &["--distractors", "9"]);
    assert!(!ok && text.contains("at most 7"), "{text}");
    assert!(!out.exists());
    let (ok, text) = eval_gaze(
        run,
        &out,
        &["--distractors", "0,2", "--backdrop-distractors", "2"],
    );
    assert!(ok, "{text}");
    let conds: Vec<serde_json::Value> =
        serde_json::from_slice(&std::fs::read(out.join("gaze.json")).unwrap()).unwrap();
    let shown: Vec<(u64, &str)> = conds
        .iter()
        .map(|c| {
            (
                c["distractors"].as_u64().unwrap(),
                c["backdrop"].as_str().unwrap(),
            )
        })
        .collect();
    assert_eq!(shown, [(0, "known"), (2, "known"), (2, "novel")]);
    for c in &conds {
        assert!(c["frames"].as_u64().unwrap() > 0, "{c}");
        for k in ["error_px", "error_t0_px", "constant_px"] {
            let v = c[k].as_f64().unwrap();
            assert!(v.is_finite() && v >= 0.0, "{k}: {c}");
        }
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("| 2 | novel | 1 |"), "{report}");
    let png = std::fs::read(out.join("gaze.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"), "gaze.png is a PNG");

    // A run that holds the gaze predictor alone (`gcda train --only gaze`) is evaluated too, and
    // still refused where a whole policy is needed.
    let alone = dir.join("gaze-alone");
    copy_dir(run, &alone);
    let policy = alone.join("policy.json");
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&policy).unwrap()).unwrap();
    v["networks"]
        .as_array_mut()
        .unwrap()
        .retain(|n| n["role"] == "gaze");
    std::fs::write(&policy, v.to_string()).unwrap();
    let out_alone = dir.join("gaze-eval-alone");
    let (ok, text) = eval_gaze(&alone, &out_alone, &["--distractors", "0", "--no-backdrops"]);
    assert!(ok, "{text}");
    assert!(out_alone.join("gaze.json").is_file());
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_gcda"))
        .args([
            "run",
            "--task",
            "pick-coin",
            "--sim",
            "--trials",
            "1",
            "--max-steps",
            "2",
        ])
        .arg("--models")
        .arg(&alone)
        .output()
        .unwrap();
    let (ok, text) = outcome(&o);
    assert!(!ok && text.contains("needs a"), "{text}");
}

/// `gcda eval ablation` at a small size: one evaluated cell, one cell without a run. A second
/// invocation with more trials keeps the trials on disk and adds the missing one; other settings
/// are refused naming the setting; a run of another method in a cell's folder is refused.
fn ablation_cells_resume_and_report(dir: &Path, run: &Path) {
    let runs = dir.join("ablation-runs");
    let out = dir.join("ablation");
    std::fs::create_dir_all(runs.join("gc-da")).unwrap();
    copy_dir(run, &runs.join("gc-da").join("pick-coin"));
    let gcda = |extra: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_gcda"))
            .args(["eval", "ablation", "--subtasks", "pick-coin", "--max-steps", "6"])
            .arg("--runs")
            .arg(&runs)
            .arg("--out")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        outcome(&o)
    };
    let (ok, text) = gcda(&["--methods", "gc-da,reactive-nogc", "--trials", "1"]);
    assert!(ok, "{text}");
    let cell = out.join("cells/gc-da/pick-coin.jsonl");
    let first = std::fs::read_to_string(&cell).unwrap();
    assert_eq!(first.lines().count(), 2, "header and one trial: {first}");
    let (ok, text) = gcda(&["--methods", "gc-da,reactive-nogc", "--trials", "2"]);
    assert!(ok, "{text}");
    let second = std::fs::read_to_string(&cell).unwrap();
    assert!(
        second.starts_with(&first),
        "the first trial is kept, not run again"
    );
    assert_eq!(second.lines().count(), 3);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("| (a) GC-DA | pick-coin | 2 |"), "{report}");
    assert!(
        report.contains("(f) Reactive-NoGC / pick-coin: no trained run at"),
        "{report}"
    );
    assert!(out.join("ablation.png").is_file());
    let (ok, text) = gcda(&["--methods", "gc-da", "--trials", "2", "--seed", "9"]);
    assert!(
        !ok && text.contains("setting `seed`") && text.contains("pick-coin.jsonl"),
        "{text}"
    );
    std::fs::create_dir_all(runs.join("traj")).unwrap();
    copy_dir(run, &runs.join("traj").join("pick-coin"));
    let (ok, text) = gcda(&["--methods", "traj", "--trials", "1"]);
    assert!(!ok && text.contains("a run of method `gc-da`"), "{text}");
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dest = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dest);
        } else {
            std::fs::copy(e.path(), dest).unwrap();
        }
    }
}

/// One PickCoin trial of seed 5 on the sim preset, writing nothing; each use sets what it checks.
fn coin_trials<'a>() -> TrialOptions<'a> {
    TrialOptions {
        preset: VisionPreset::SIM,
        seed: 5,
        trials: 1,
        progress: false,
        trace: None,
        record: None,
        rrd: None,
        max_steps: 12,
        oracle_gaze: false,
        expert_global: false,
        exact_gaze: false,
        success_detector: false,
        controller: Default::default(),
        scene: Default::default(),
    }
}

fn command_values(c: &Command) -> Vec<f32> {
    match c {
        Command::Hold => vec![],
        Command::PoseTarget(s) => s.encode().to_vec(),
        Command::Delta(a) => a.encode().to_vec(),
    }
}

#[test]
fn a_run_without_policy_json_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let e = TrainedProvider::load(&[tmp.path().to_path_buf()], &gcda_nn::cpu_device()).unwrap_err();
    assert!(e.to_string().contains("policy.json"), "{e}");
}
