//! A dataset written by LeRobot 0.4.4 itself (tests/data/lerobot-v3-dual-ur5, copied from
//! shared/fixtures) opens in gcda and reads back the values of its expected.json.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use gcda_data::columns as col;
use gcda_data::{DataError, Dataset, Order, Sampler, SamplerConfig};
use serde_json::Value as Json;
use std::path::{Path, PathBuf};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/lerobot-v3-dual-ur5")
}

fn expected() -> Json {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/lerobot-v3-dual-ur5.expected.json");
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

#[test]
fn lerobot_fixture_opens_with_expected_metadata() {
    let ds = Dataset::open(fixture()).unwrap();
    let ex = expected();
    assert_eq!(ds.info().codebase_version, "v3.0");
    assert_eq!(ds.info().fps as u64, ex["fps"].as_u64().unwrap());
    assert_eq!(ds.info().robot_type.as_deref(), ex["robot_type"].as_str());
    assert_eq!(ds.len(), ex["total_frames"].as_u64().unwrap());
    assert_eq!(ds.num_episodes() as u64, ex["total_episodes"].as_u64().unwrap());
    let strs = |v: &Json| {
        v.as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_str().unwrap().to_string())
            .collect::<Vec<_>>()
    };
    assert_eq!(ds.tasks(), strs(&ex["tasks"]));
    assert_eq!(ds.subtasks(), strs(&ex["subtasks"]));
    for (e, want) in ds.episodes().iter().zip(ex["episodes"].as_array().unwrap()) {
        assert_eq!(e.episode_index, want["episode_index"].as_u64().unwrap());
        assert_eq!(e.length, want["length"].as_u64().unwrap());
        assert_eq!(e.from_index, want["dataset_from_index"].as_u64().unwrap());
        assert_eq!(e.to_index, want["dataset_to_index"].as_u64().unwrap());
        assert_eq!(e.tasks, strs(&want["tasks"]));
        assert!(e.gcda.is_none());
    }
    // Features with their (foreign) names, in LeRobot's order.
    let names: Vec<&str> = ds.info().features.names().collect();
    let ex_names: Vec<&str> = ex["features"]
        .as_object()
        .unwrap()
        .keys()
        .map(|s| s.as_str())
        .collect();
    let mut sorted = names.clone();
    sorted.sort();
    let mut ex_sorted = ex_names.clone();
    ex_sorted.sort();
    assert_eq!(sorted, ex_sorted);
    assert_eq!(
        ds.info().features.get(col::STATE).unwrap().names_list().unwrap()[0],
        "left_j0"
    );
    assert_eq!(ds.row_groups(), vec![3]);
    let st = ds.stored_stats().unwrap();
    assert_eq!(st[col::STATE].count, 27);
    assert_eq!(st[col::IMAGE_LEFT].mean.len(), 3);
}

#[test]
fn lerobot_fixture_frames_match_expected_values() {
    let ds = Dataset::open(fixture()).unwrap();
    let ex = expected();
    let mut r = ds.reader();
    for s in ex["samples"].as_array().unwrap() {
        let i = s["index"].as_u64().unwrap();
        let rec = r.record(i).unwrap();
        assert_eq!(rec.episode_index, s["episode_index"].as_u64().unwrap());
        assert_eq!(rec.frame_index, s["frame_index"].as_u64().unwrap());
        assert_eq!(rec.task_index, s["task_index"].as_u64().unwrap());
        assert_eq!(rec.timestamp, s["timestamp"].as_f64().unwrap());
        assert_eq!(ds.tasks()[rec.task_index as usize], s["task"].as_str().unwrap());
        let sub = rec.i64(col::SUBTASK_INDEX).unwrap();
        assert_eq!(sub, s["subtask_index"].as_i64().unwrap());
        assert_eq!(ds.subtasks()[sub as usize], s["subtask"].as_str().unwrap());
        for name in [col::STATE, col::ACTION, col::GAZE, col::FORCE_TORQUE] {
            let want: Vec<f32> = s[name]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap() as f32)
                .collect();
            assert_eq!(rec.f32s(name).unwrap(), want.as_slice(), "{name} at {i}");
        }
        for (name, pixels) in s["pixels_hwc_uint8"].as_object().unwrap() {
            let img = rec.image(name).unwrap();
            assert_eq!((img.width, img.height), (128, 72));
            for p in pixels.as_array().unwrap() {
                let (x, y) = (p["x"].as_u64().unwrap() as u32, p["y"].as_u64().unwrap() as u32);
                let rgb: Vec<u8> = p["rgb"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_u64().unwrap() as u8)
                    .collect();
                assert_eq!(img.pixel(x, y).unwrap().to_vec(), rgb, "{name} ({x},{y}) at {i}");
            }
        }
    }
}

#[test]
fn lerobot_fixture_every_frame_follows_the_formulas() {
    // expected.json's formulas, checked on all 27 frames (not just the samples).
    let ds = Dataset::open(fixture()).unwrap();
    let mut n = 0;
    for rec in Sampler::new(
        &ds,
        SamplerConfig {
            order: Order::Sequential,
            ..Default::default()
        },
    )
    .unwrap()
    {
        let rec = rec.unwrap();
        let (e, f) = (rec.episode_index as f64, rec.frame_index as f64);
        let state = rec.f32s(col::STATE).unwrap();
        for (j, v) in state.iter().enumerate() {
            assert_eq!(*v, (e * 100.0 + f + j as f64 / 100.0) as f32);
        }
        let ft = rec.f32s(col::FORCE_TORQUE).unwrap();
        for (k, v) in ft.iter().enumerate() {
            assert_eq!(*v, ((k as f64 - 3.0) * (f + 1.0) + e) as f32);
        }
        assert_eq!(rec.i64(col::SUBTASK_INDEX).unwrap(), rec.frame_index as i64 / 3);
        let left = rec.image(col::IMAGE_LEFT).unwrap();
        let right = rec.image(col::IMAGE_RIGHT).unwrap();
        for (x, y) in [(0u32, 0u32), (17, 33), (127, 71)] {
            let (xf, yf) = (x as u64, y as u64);
            let (eu, fu) = (rec.episode_index, rec.frame_index);
            assert_eq!(
                left.pixel(x, y).unwrap(),
                [
                    ((2 * xf + 10 * fu) % 256) as u8,
                    ((3 * yf + 40 * eu) % 256) as u8,
                    0
                ]
            );
            assert_eq!(
                right.pixel(x, y).unwrap(),
                [
                    (255 - xf % 256) as u8,
                    ((yf + fu) % 256) as u8,
                    ((50 * eu + 5 * fu) % 256) as u8
                ]
            );
        }
        n += 1;
    }
    assert_eq!(n, 27);
}

#[test]
fn foreign_dataset_is_readable_and_mismatches_are_reported_separately() {
    let root = fixture();
    let report = gcda_data::validate(&root).unwrap();
    assert_eq!(report.frames, 27);
    assert_eq!(report.images, 54);
    let issues = report.gcda_issues.join("\n");
    for needle in [
        "observation.state' names differ",
        "no 'action_type' column",
        "subtasks not known to GC-DA: reach",
        "no meta/gcda.json",
    ] {
        assert!(issues.contains(needle), "missing '{needle}' in:\n{issues}");
    }
    assert!(report.warnings.iter().any(|w| w.contains("no checksums")));
    let ds = Dataset::open(&root).unwrap();
    // Typed frames work where shapes fit (state names differ, values are not a GC-DA encoding):
    let rec = ds.record(3).unwrap();
    let frame = rec.to_frame(ds.root()).unwrap();
    assert_eq!(frame.action_type, gcda_types::ActionTypeLabel::Unlabelled);
    assert!(frame.fovea.is_none());
    // ...but the episode's subtask "reach" is not a GC-DA subtask: a clear NotGcda error.
    let e = ds.read_episode(0).unwrap_err();
    assert!(matches!(e, DataError::NotGcda { .. }), "{e}");
    assert!(e.to_string().contains("reach"), "{e}");
    // Appending to a foreign dataset is refused (no gcda.json), naming the file.
    let tmp = tempfile::tempdir().unwrap();
    let copy = tmp.path().join("fx");
    common::copy_dir(&root, &copy);
    let e = gcda_data::DatasetWriter::open_append(&copy, Default::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("gcda.json"), "{e}");
    // info + stats + view work on it too.
    let info = gcda_data::info(&root).unwrap();
    assert_eq!(info.total_frames, 27);
    assert!(info.to_string().contains("fold the towel"));
    let sheet = gcda_data::view(&root, 2, &Default::default()).unwrap();
    assert!(sheet.width > 0);
    let computed = gcda_data::compute_stats(&root).unwrap();
    let stored = gcda_data::stats(&root).unwrap();
    for name in [col::STATE, col::ACTION, col::GAZE, col::FORCE_TORQUE, col::INDEX] {
        for k in 0..stored[name].mean.len() {
            assert!(
                (stored[name].mean[k] - computed[name].mean[k]).abs() < 1e-4,
                "{name}"
            );
            assert!(
                (stored[name].std[k] - computed[name].std[k]).abs() < 1e-3,
                "{name}"
            );
            assert_eq!(stored[name].min[k] as f32, computed[name].min[k] as f32, "{name}");
        }
    }
}
