//! Drives the real `gcda` binary in a temporary directory.

// Helpers outside #[test] functions unwrap too: this file is test code throughout.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::{gcda, text};

#[test]
fn tasks_lists_table_one() {
    let dir = tempfile::tempdir().unwrap();
    let o = gcda(&["tasks", "--task", "banana"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let s = text(&o);
    assert!(
        s.contains("reach-right") && s.contains("NextStepClassifier"),
        "{s}"
    );
    let o = gcda(&["tasks", "--task", "peel-an-orange"], dir.path());
    assert!(!o.status.success());
    assert!(text(&o).contains("pick-coin"), "{}", text(&o));
}

#[test]
fn collect_validate_view_replay_and_resume() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("coin");
    let d = data.to_str().unwrap();
    let collect = |n: &str| {
        gcda(
            &[
                "sim",
                "collect",
                "--task",
                "pick-coin",
                "--subtask",
                "pick-coin",
                "--episodes",
                n,
                "--seed",
                "3",
                "--out",
                d,
            ],
            dir.path(),
        )
    };
    let o = collect("2");
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("2 episodes (2 new)"), "{}", text(&o));
    // Asking for 3 continues after the 2 already there.
    let o = collect("3");
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("3 episodes (1 new)"), "{}", text(&o));

    let o = gcda(&["dataset", "validate", d], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("3 episodes"), "{}", text(&o));
    let o = gcda(&["dataset", "info", d, "--json"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(info["total_episodes"], 3);

    let out = dir.path().join("sheet");
    let o = gcda(
        &[
            "dataset",
            "view",
            d,
            "--episode",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(out.join("episode_000001.png").metadata().unwrap().len() > 1000);

    let o = gcda(&["sim", "replay", d, "--episode", "0"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("mm from the recorded goal"), "{}", text(&o));

    // A truncated data file is a named error and a non-zero exit.
    let file = std::fs::read_dir(data.join("data/chunk-000"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "parquet"))
        .unwrap();
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&file, &bytes[..bytes.len() / 2]).unwrap();
    let o = gcda(&["dataset", "validate", d], dir.path());
    assert!(!o.status.success());
    let name = file.file_name().unwrap().to_string_lossy().into_owned();
    assert!(text(&o).contains(&name), "{}", text(&o));
}

/// Without the `rerun` feature `gcda run --rrd` fails before it loads a model (the run directory
/// here does not exist), and says how to build with it.
#[cfg(not(feature = "rerun"))]
#[test]
fn rrd_without_the_rerun_feature_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let o = gcda(
        &[
            "run",
            "--task",
            "pick-coin",
            "--models",
            "no-such-run",
            "--sim",
            "--rrd",
            "out.rrd",
        ],
        dir.path(),
    );
    assert!(!o.status.success());
    let t = text(&o);
    assert!(t.contains("out.rrd") && t.contains("--features rerun"), "{t}");
    assert!(!t.contains("no-such-run"), "the models were loaded first: {t}");
    assert!(!dir.path().join("out.rrd").exists());
}

#[test]
fn missing_dataset_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let o = gcda(&["dataset", "info", "nope"], dir.path());
    assert!(!o.status.success());
    assert!(text(&o).contains("nope"), "{}", text(&o));
}

#[test]
fn reach_right_collects_normal_and_hard_to_reach_episodes_into_one_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("reach");
    let out_s = out.to_str().unwrap();
    let base = [
        "sim",
        "collect",
        "--task",
        "banana",
        "--subtask",
        "reach-right",
        "--seed",
        "3",
        "--out",
        out_s,
    ];
    let o = gcda(&[&base[..], &["--episodes", "1"]].concat(), dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let o = gcda(
        &[&base[..], &["--episodes", "2", "--case", "from-left"]].concat(),
        dir.path(),
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("2 episodes (1 new)"), "{}", text(&o));
    let ds = gcda_data::Dataset::open(&out).unwrap();
    let cases: Vec<_> = (0..2).map(|e| ds.episode_meta(e).unwrap().case).collect();
    assert_eq!(
        cases,
        [
            gcda_types::HardToReachCase::Normal,
            gcda_types::HardToReachCase::FromLeft
        ]
    );
    let o = gcda(
        &[&base[..], &["--episodes", "3", "--case", "sideways"]].concat(),
        dir.path(),
    );
    assert!(!o.status.success());
    assert!(text(&o).contains("from-right"), "{}", text(&o));
}

#[test]
fn sim_consecutive_peels_a_banana_and_writes_its_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cons");
    let o = gcda(
        &[
            "sim",
            "consecutive",
            "--episodes",
            "1",
            "--seed",
            "0",
            "--out",
            out.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", text(&o));
    let s = text(&o);
    // Every scored subtask in one table, with the paper's two scores and the total.
    for name in [
        "grasp-banana",
        "peel-neck",
        "reposition",
        "peel-left",
        "total (every subtask)",
    ] {
        assert!(s.contains(name), "{name} missing: {s}");
    }
    assert!(s.contains("independent") && s.contains("dependent"), "{s}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("trial_000.png"), "{report}");
    let png = gcda_data::read_png(out.join("trial_000.png")).unwrap();
    // Ten subtasks, five half-size (256 x 144) tiles per row.
    assert_eq!((png.width, png.height), (5 * 256, 2 * 144));
    let trials: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("trials.json")).unwrap()).unwrap();
    assert_eq!(trials[0]["subtasks"].as_array().unwrap().len(), 10);
}

/// `gcda bench tolerance` replays GraspBanana's demonstrations through the executor: unperturbed
/// and raised 8 mm they grasp, lowered 8 mm the fingers meet the table (0/20 in the committed
/// table); a subtask of another task is refused.
#[test]
fn bench_tolerance_measures_grasp_banana_against_its_goal_offset() {
    let dir = tempfile::tempdir().unwrap();
    let o = gcda(
        &[
            "bench",
            "tolerance",
            "--task",
            "banana",
            "--subtask",
            "grasp-banana",
            "--scenes",
            "2",
            "--offsets-mm",
            "-8,8",
            "--yaw-deg",
            "10",
            "--out",
            "tol",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", text(&o));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("tol/tolerance.json")).unwrap()).unwrap();
    let cells = json[0]["cells"].as_array().unwrap();
    let cell = |axis: &str, offset: f64| {
        let c = cells
            .iter()
            .find(|c| c["axis"] == axis && c["offset"].as_f64() == Some(offset))
            .unwrap();
        (c["successes"].as_u64().unwrap(), c["scenes"].as_u64().unwrap())
    };
    assert_eq!(cell("none", 0.0), (2, 2), "{json}");
    assert_eq!(cell("z", 8.0), (2, 2), "{json}");
    assert_eq!(cell("z", -8.0), (0, 2), "{json}");
    assert!(
        std::fs::read_to_string(dir.path().join("tol/tolerance.md"))
            .unwrap()
            .contains("| grasp-banana | 2/2 | 2/2 |")
    );
    let o = gcda(
        &[
            "bench",
            "tolerance",
            "--task",
            "pick-coin",
            "--subtask",
            "grasp-banana",
        ],
        dir.path(),
    );
    assert!(!o.status.success());
    assert!(
        text(&o).contains("not a learned subtask of task `pick-coin`"),
        "{}",
        text(&o)
    );
}
