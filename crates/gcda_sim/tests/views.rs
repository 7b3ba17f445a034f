//! Datasets see what the runtime makes of a camera frame: the recorded global image and fovea are
//! bit-identical to what `gcda_runtime::views` computes in closed loop from the raw stereo render.
#![allow(clippy::unwrap_used)]

use gcda_runtime::views::prepare_views;
use gcda_sim::render::{
    RenderOptions, render_fovea, render_fovea_with_margin, render_global_as_runtime, render_raw,
};
use gcda_sim::{CollectConfig, tasks};
use gcda_types::{Gaze, StereoImage, SubtaskId, TaskId, VisionPreset};

#[test]
fn recorded_views_equal_the_runtime_views_of_the_raw_frame() {
    for preset in [VisionPreset::SIM, VisionPreset::PAPER] {
        let cfg = CollectConfig::new(preset);
        let setup = tasks::setup(TaskId::PickCoin, SubtaskId::PickCoin, 4, &cfg.task).unwrap();
        let w = &setup.world;
        let opts = RenderOptions::default();
        let raw = render_raw(&w.physics, &w.rig, &opts);
        let coin = w
            .physics
            .bodies
            .get(w.scene.thin.unwrap().body)
            .unwrap()
            .translation();
        let gaze = w.gaze_at(coin.to_array()).unwrap();
        let (views, _) = prepare_views::<()>(&raw, &preset, |_| Ok(gaze)).unwrap();
        let global = render_global_as_runtime(&w.physics, &w.rig, &preset, &opts);
        assert!(global == views.global, "{}: global image differs", preset.name);
        let fovea = render_fovea(&w.physics, &w.rig, &preset, &gaze, &opts);
        assert!(fovea == views.fovea, "{}: fovea differs", preset.name);
    }
}

/// A dataset recorded with a fovea margin holds what the runtime would crop for a gaze moved by up
/// to the margin: the window's centre is the fovea at the recorded gaze, and the crop moved by
/// `(dx, dy)` is the runtime's fovea at the gaze moved by `(dx, dy)` in both eyes.
#[test]
fn a_shifted_crop_of_the_margin_window_is_the_runtime_fovea_of_a_shifted_gaze() {
    let preset = VisionPreset::SIM;
    let cfg = CollectConfig::new(preset);
    let setup = tasks::setup(TaskId::Banana, SubtaskId::GraspBanana, 5, &cfg.task).unwrap();
    let w = &setup.world;
    let opts = RenderOptions::default();
    let raw = render_raw(&w.physics, &w.rig, &opts);
    let target = gcda_sim::look_point(SubtaskId::GraspBanana, w).unwrap();
    let gaze = w.gaze_at(target.to_array()).unwrap();
    let margin = 12u32;
    let window = render_fovea_with_margin(&w.physics, &w.rig, &preset, &gaze, margin, &opts);
    assert_eq!(
        (window.left.width, window.left.height),
        (preset.fovea.width + 2 * margin, preset.fovea.height + 2 * margin)
    );
    let (fw, fh) = (preset.fovea.width, preset.fovea.height);
    let crop = |dx: i64, dy: i64| StereoImage {
        left: window
            .left
            .crop((margin as i64 + dx) as u32, (margin as i64 + dy) as u32, fw, fh),
        right: window
            .right
            .crop((margin as i64 + dx) as u32, (margin as i64 + dy) as u32, fw, fh),
    };
    assert!(crop(0, 0) == render_fovea(&w.physics, &w.rig, &preset, &gaze, &opts));
    for (dx, dy) in [(5, -7), (-12, 12), (12, 3)] {
        let moved = Gaze {
            left_px: [gaze.left_px[0] + dx as f32, gaze.left_px[1] + dy as f32],
            right_px: [gaze.right_px[0] + dx as f32, gaze.right_px[1] + dy as f32],
        };
        let (views, _) = prepare_views::<()>(&raw, &preset, |_| Ok(moved)).unwrap();
        assert!(crop(dx, dy) == views.fovea, "shift ({dx}, {dy})");
        assert!(crop(dx, dy) != crop(0, 0), "shift ({dx}, {dy}) moved nothing");
    }
}
