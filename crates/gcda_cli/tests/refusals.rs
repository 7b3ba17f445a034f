//! Nothing silent: the real `gcda` binary refuses input that cannot mean anything,
//! with a message and a non-zero exit, before it does any work.

// Helpers outside #[test] functions unwrap too: this file is test code throughout.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::{Command, Output, Stdio};

mod common;
use common::{gcda, text};

fn refused(o: &Output, needles: &[&str]) {
    let t = text(o);
    assert!(!o.status.success(), "exit 0: {t}");
    for n in needles {
        assert!(t.contains(n), "`{n}` missing: {t}");
    }
    assert!(!t.contains("panicked"), "{t}");
}

#[test]
fn options_that_cannot_mean_anything_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let collect = [
        "sim",
        "collect",
        "--task",
        "pick-coin",
        "--subtask",
        "pick-coin",
        "--out",
        "data",
    ];
    let train = [
        "train",
        "--data",
        "data",
        "--task",
        "pick-coin",
        "--subtask",
        "pick-coin",
        "--out",
        "run",
    ];
    let run = ["run", "--task", "pick-coin", "--models", "run", "--sim"];
    let banana_train = |subtask| {
        [
            "train",
            "--data",
            "data",
            "--task",
            "banana",
            "--subtask",
            subtask,
            "--out",
            "run",
        ]
    };
    let banana_collect = |subtask| {
        [
            "sim",
            "collect",
            "--task",
            "banana",
            "--subtask",
            subtask,
            "--out",
            "data",
            "--episodes",
            "1",
        ]
    };
    let cases: Vec<(Vec<&str>, &[&str])> = vec![
        (
            [&collect[..], &["--episodes", "0"]].concat(),
            &["--episodes", "at least 1"],
        ),
        (
            [&train[..], &["--epochs", "0"]].concat(),
            &["--epochs", "at least 1"],
        ),
        (
            [&train[..], &["--lr-scale", "0"]].concat(),
            &["--lr-scale", "above 0"],
        ),
        (
            [&train[..], &["--lr-scale=-1"]].concat(),
            &["--lr-scale", "above 0"],
        ),
        (
            [&train[..], &["--lr-scale", "inf"]].concat(),
            &["--lr-scale", "above 0"],
        ),
        (
            [&train[..], &["--lr-scale", "-1"]].concat(),
            &["--lr-scale", "above 0"],
        ),
        (
            [&train[..], &["--gaze-keypoint-loss", "-1"]].concat(),
            &["--gaze-keypoint-loss", "at least 0"],
        ),
        (
            [&run[..], &["--close-at", "-0.5"]].concat(),
            &["--close-at", "must lie in (0, 1]"],
        ),
        (
            [&train[..], &["--gaze-keypoint-loss=-1"]].concat(),
            &["--gaze-keypoint-loss", "at least 0"],
        ),
        (
            [&train[..], &["--gaze-keypoint-loss", "NaN"]].concat(),
            &["--gaze-keypoint-loss", "at least 0"],
        ),
        (
            [&run[..], &["--trials", "0"]].concat(),
            &["--trials", "at least 1"],
        ),
        (
            [&run[..], &["--max-steps", "0"]].concat(),
            &["--max-steps", "at least 1"],
        ),
        (
            [&run[..], &["--close-at", "0"]].concat(),
            &["--close-at", "must lie in (0, 1]"],
        ),
        (
            [&run[..], &["--atc-frames", "0"]].concat(),
            &["--atc-frames", "at least 1"],
        ),
        (
            [&run[..], &["--close-at", "NaN"]].concat(),
            &["--close-at", "must lie in (0, 1]"],
        ),
        (
            [&train[..], &["--gripper-action", "open"]].concat(),
            &["--gripper-action", "expected `delta` or `absolute`"],
        ),
        (
            vec!["bench", "tolerance", "--subtask", "grasp-banana", "--scenes", "0"],
            &["--scenes", "at least 1"],
        ),
        (
            vec!["sim", "consecutive", "--episodes", "0"],
            &["--episodes", "at least 1"],
        ),
        (
            [&run[..], &["--max-steps", "10000000000"]].concat(),
            &["--max-steps", "more than 100000"],
        ),
        (
            [&run[..], &["--atc-frames", "4294967296"]].concat(),
            &["--atc-frames", "more than 100"],
        ),
        (
            vec![
                "bench",
                "gaze-synthetic",
                "--steps",
                "1",
                "--gaze-shift-px",
                "100000",
                "--out",
                "gs",
            ],
            &["--gaze-shift-px", "expected under 36"],
        ),
        (
            vec![
                "bench",
                "gaze-synthetic",
                "--steps",
                "1",
                "--distractors",
                "100000",
                "--out",
                "gs",
            ],
            &["--distractors", "at most 16"],
        ),
        (
            vec!["sim", "consecutive", "--episodes", "1", "--pictures", "2"],
            &["--pictures", "--out"],
        ),
        (
            [
                &train[..],
                &["--method", "nogc-both", "--goal-statistics", "all-frames"],
            ]
            .concat(),
            &["goal_statistics", "no goal-conditioned global-action network"],
        ),
        (
            [
                &train[..],
                &["--only", "local", "--goal-statistics", "all-frames"],
            ]
            .concat(),
            &["goal_statistics", "no goal-conditioned global-action network"],
        ),
        // Options the subtask has no use for.
        (
            [&train[..], &["--next-data", "next"]].concat(),
            &["next_data", "no next-step classifier"],
        ),
        (
            [&train[..], &["--only", "nsc"]].concat(),
            &["only", "no nsc network"],
        ),
        (
            [&train[..], &["--only", "gaze", "--gripper-action", "absolute"]].concat(),
            &["gripper_action", "no network trained here predicts actions"],
        ),
        (
            [
                &banana_train("grasp-banana")[..],
                &["--gripper-action", "absolute"],
            ]
            .concat(),
            &["gripper_action", "`grasp-banana` with method `gc-da`"],
        ),
        (
            [&train[..], &["--only", "gaze", "--local-force-torque"]].concat(),
            &[
                "local_force_torque",
                "no reactive local-action network is trained here",
            ],
        ),
        (
            [&banana_train("grasp-banana")[..], &["--local-force-torque"]].concat(),
            &["local_force_torque", "`grasp-banana` with method `gc-da`"],
        ),
        (
            [&train[..], &["--only", "local", "--erase-gaze", "true"]].concat(),
            &["erase_gaze", "not trained here"],
        ),
        (
            [&train[..], &["--only", "local", "--gaze-shift-px", "8"]].concat(),
            &["gaze_shift_px", "not trained here"],
        ),
        (
            [
                "serve",
                "--task",
                "banana",
                "--models",
                "run",
                "--stream-idle-timeout-s",
                "0",
            ]
            .to_vec(),
            &["--stream-idle-timeout-s", "must be at least 0.5"],
        ),
        // Scene options the task's scenes do not read.
        (
            [&banana_collect("grasp-banana")[..], &["--object", "memory-card"]].concat(),
            &["--object memory-card", "`banana` does not read it"],
        ),
        (
            [&run[..], &["--exact-gaze"]].concat(),
            &["--exact-gaze", "--oracle-gaze"],
        ),
        (
            [&banana_collect("grasp-banana")[..], &["--case", "from-left"]].concat(),
            &["--case", "`grasp-banana` has no hard-to-reach cases"],
        ),
        (
            [&collect[..], &["--episodes", "1", "--banana-seed", "5"]].concat(),
            &["--banana-seed", "`pick-coin` has no banana"],
        ),
        (
            [&train[..], &["--erase-prob", "1.5"]].concat(),
            &["--erase-prob", "not a probability"],
        ),
        (
            [&train[..], &["--hue-jitter", "0.6"]].concat(),
            &["--hue-jitter", "not a hue shift in [0, 0.5]"],
        ),
        (
            [&train[..], &["--gaze-global-share", "1"]].concat(),
            &["--gaze-global-share", "not a share in [0, 0.9]"],
        ),
        (
            [&train[..], &["--gaze-global-share", "-0.5"]].concat(),
            &["--gaze-global-share", "not a share"],
        ),
        (
            [&banana_collect("peel-neck")[..], &["--aim-error-mm", "30"]].concat(),
            &["--aim-error-mm", "pick-coin and grasp-neck", "`peel-neck`"],
        ),
        (
            [&collect[..], &["--episodes", "1", "--concave-left"]].concat(),
            &["--concave-left", "right hand alone"],
        ),
        (
            [
                "sim",
                "collect",
                "--task",
                "move-bowl",
                "--subtask",
                "move",
                "--out",
                "data",
                "--episodes",
                "1",
                "--distractors",
                "5",
            ]
            .to_vec(),
            &["--distractors", "at most 2"],
        ),
        (
            [
                "run",
                "--task",
                "banana",
                "--models",
                "run",
                "--sim",
                "--object",
                "memory-card",
            ]
            .to_vec(),
            &["--object memory-card", "`banana` does not read it"],
        ),
        // A --next-data path that does not exist, for a subtask that needs one.
        (
            [&banana_train("reach-right")[..], &["--next-data", "no-such-dir"]].concat(),
            &["no-such-dir", "no such dataset directory"],
        ),
        // Sizes that do not fit, and spreads that are not numbers.
        (
            [&collect[..], &["--episodes", "1", "--fovea-margin", "100000"]].concat(),
            &["--fovea-margin 100000", "at most 108"],
        ),
        (
            [&collect[..], &["--episodes", "1", "--aim-error-mm", "1e9"]].concat(),
            &["--aim-error-mm", "at most 100"],
        ),
        (
            [&banana_collect("peel-neck")[..], &["--uncorrected-ticks", "4"]].concat(),
            &["--uncorrected-ticks", "pick-coin and grasp-neck", "`peel-neck`"],
        ),
        (
            [&collect[..], &["--episodes", "1", "--uncorrected-ticks", "11"]].concat(),
            &["--uncorrected-ticks 11", "at most 10"],
        ),
        (
            [&train[..], &["--crop-shift-px", "nan"]].concat(),
            &["--crop-shift-px", "at least 0"],
        ),
        (
            [&train[..], &["--crop-shift-px", "inf"]].concat(),
            &["--crop-shift-px", "at least 0"],
        ),
        (
            vec![
                "bench",
                "tolerance",
                "--subtask",
                "grasp-banana",
                "--offsets-mm",
                "1e9",
            ],
            &["--offsets-mm 1000000000", "at most 500 mm"],
        ),
        // Lists that name one thing twice.
        (
            vec![
                "eval",
                "ablation",
                "--runs",
                "runs",
                "--out",
                "out",
                "--subtasks",
                "grasp-neck,grasp-neck",
            ],
            &["--subtasks", "grasp-neck is named twice"],
        ),
        (
            vec![
                "eval",
                "ablation",
                "--runs",
                "runs",
                "--out",
                "out",
                "--methods",
                "gc-da,gc-da",
            ],
            &["--methods", "gc-da is named twice"],
        ),
        (
            [&train[..], &["--only", "gaze,gaze"]].concat(),
            &["only", "`gaze` is named twice"],
        ),
        // Outputs inside what the command reads.
        (
            [&run[..], &["--json", "run/policy.json"]].concat(),
            &["--json run/policy.json", "inside --models run"],
        ),
        (
            [&run[..], &["--trace", "run/models"]].concat(),
            &["--trace run/models", "inside --models run"],
        ),
        (
            vec!["eval", "ablation", "--runs", "runs", "--out", "runs/report"],
            &["--out runs/report", "inside --runs runs"],
        ),
        (
            vec!["eval", "ablation", "--runs", "runs", "--out", "runs"],
            &["--out runs", "inside --runs runs"],
        ),
        // Outputs that cannot be written are refused before the work, not after it.
        (
            [&run[..], &["--json", "."]].concat(),
            &["--json .", "a folder, expected a file"],
        ),
        (
            [
                "serve",
                "--task",
                "banana",
                "--models",
                "run",
                "--stream-idle-timeout-s",
                "1e-300",
            ]
            .to_vec(),
            &["--stream-idle-timeout-s", "1e-300", "must be at least 0.5"],
        ),
        (
            [&train[..], &["--resume"]].concat(),
            &["holds no run to resume", "without --resume"],
        ),
    ];
    for (args, needles) in cases {
        refused(&gcda(&args, dir.path()), needles);
    }
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "a refused command wrote {left:?}");
}

#[test]
fn tasks_into_a_closed_pipe_exits_quietly() {
    let dir = tempfile::tempdir().unwrap();
    for args in [&["tasks"][..], &["tasks", "--json"][..]] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_gcda"))
            .args(args)
            .current_dir(dir.path())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Close the reading end at once, as `head -1` does after its line.
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{:?}: {err}", o.status);
        assert!(err.is_empty(), "{err}");
    }
}

/// Appending checks task, subtask and seed; `gcda train` refuses a dataset whose checksums do
/// not match and an `--out` that is a dataset or a folder of other files; log lines written to a
/// pipe carry no colour codes.
#[test]
fn appends_and_training_inputs_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let collect_with = |task: &str, subtask: &str, episodes: &str, seed: &str, extra: &[&str]| {
        let base = [
            "sim",
            "collect",
            "--task",
            task,
            "--subtask",
            subtask,
            "--episodes",
            episodes,
            "--seed",
            seed,
            "--out",
            "data",
        ];
        gcda(&[&base[..], extra].concat(), dir.path())
    };
    let collect = |task: &str, subtask: &str, episodes: &str, seed: &str| {
        collect_with(task, subtask, episodes, seed, &[])
    };
    let o = collect("pick-coin", "pick-coin", "1", "3");
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("collected"), "the collection logs a line: {err}");
    assert!(!err.contains('\u{1b}'), "colour codes in a piped log: {err:?}");

    refused(
        &collect("pick-coin", "pick-coin", "2", "4"),
        &["episode 0", "--seed 4"],
    );
    refused(
        &collect("banana", "grasp-banana", "2", "3"),
        &["episode 0", "`pick-coin`", "`grasp-banana`"],
    );
    // Other scene settings than the dataset's: refused, naming the setting.
    refused(
        &collect_with("pick-coin", "pick-coin", "2", "3", &["--backdrop", "novel"]),
        &["backdrop known", "backdrop novel"],
    );
    // Asking for no more than the dataset holds collects nothing, and says so.
    let o = collect("pick-coin", "pick-coin", "1", "3");
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("nothing collected"), "{}", text(&o));
    let ds = gcda_data::Dataset::open(dir.path().join("data")).unwrap();
    assert_eq!(ds.num_episodes(), 1, "nothing was appended");

    let train_with = |out: &str, extra: &[&str]| {
        let base = [
            "train",
            "--data",
            "data",
            "--task",
            "pick-coin",
            "--subtask",
            "pick-coin",
            "--preset",
            "tiny",
            "--out",
            out,
        ];
        gcda(&[&base[..], extra].concat(), dir.path())
    };
    let train = |out: &str| train_with(out, &[]);
    refused(&train("data"), &["dataset directory"]);
    // Pictures are not written into a dataset; a subtask of another task is named as such.
    refused(
        &gcda(&["dataset", "view", "data", "--out", "data/pictures"], dir.path()),
        &["--out data/pictures", "inside the dataset"],
    );
    refused(
        &gcda(
            &[
                "sim",
                "render",
                "--task",
                "pick-coin",
                "--subtask",
                "grasp-neck",
                "--out",
                "pictures",
            ],
            dir.path(),
        ),
        &["grasp-neck is not part of task pick-coin"],
    );
    assert!(!dir.path().join("pictures").exists());
    std::fs::write(dir.path().join("notes.txt"), "mine").unwrap();
    refused(
        &gcda(&["dataset", "validate", "notes.txt"], dir.path()),
        &["notes.txt", "a file, not a dataset directory"],
    );
    refused(
        &gcda(
            &[
                "run",
                "--task",
                "pick-coin",
                "--models",
                "run",
                "--sim",
                "--record",
                "notes.txt",
            ],
            dir.path(),
        ),
        &["--record notes.txt", "a file, expected a folder"],
    );
    // A log filter that does not parse is refused, not dropped.
    let o = Command::new(env!("CARGO_BIN_EXE_gcda"))
        .args(["tasks"])
        .env("GCDA_LOG", "[[[")
        .current_dir(dir.path())
        .output()
        .unwrap();
    refused(&o, &["GCDA_LOG=[[[", "tracing filter"]);
    std::fs::create_dir(dir.path().join("notes")).unwrap();
    std::fs::write(dir.path().join("notes/todo.txt"), "mine").unwrap();
    refused(&train("notes"), &["notes", "not empty"]);
    refused(&train("data/meta/run"), &["--out", "inside the dataset"]);
    // A training that diverges says what to do next (a resume would repeat its settings).
    let diverging = ["--only", "gaze", "--epochs", "1", "--gaze-keypoint-loss", "1e38"];
    refused(
        &train_with("diverged", &diverging),
        &["diverged at epoch 1", "train again into another --out"],
    );
    std::fs::remove_dir_all(dir.path().join("diverged")).unwrap();

    // One flipped byte in a data file: `validate` and `train` both see it.
    let chunk = dir.path().join("data/data/chunk-000");
    let file = std::fs::read_dir(&chunk)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "parquet"))
        .unwrap();
    let mut bytes = std::fs::read(&file).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0x10;
    std::fs::write(&file, bytes).unwrap();
    let name = file.file_name().unwrap().to_string_lossy().into_owned();
    refused(&train("run"), &[name.as_str(), "checksum", "--skip-validation"]);
    assert!(!dir.path().join("run").exists());
}
