//! Datasets see what the runtime makes of a camera frame: the recorded global image and fovea are
//! bit-identical to what `gcda_runtime::views` computes in closed loop from the raw stereo render.
#![allow(clippy::unwrap_used)]

use gcda_runtime::views::prepare_views;
use gcda_sim::render::{RenderOptions, render_fovea, render_global_as_runtime, render_raw};
use gcda_sim::{CollectConfig, tasks};
use gcda_types::{SubtaskId, TaskId, VisionPreset};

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
