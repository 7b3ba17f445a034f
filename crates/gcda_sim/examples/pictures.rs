//! Writes the README pictures: for a PickCoin, a GraspNeck, a PeelNeck, a SupportLeft, a
//! ReachRight, a PeelRight, a Reposition, a ReachLeft and a PeelLeft demonstration, the raw stereo
//! image with the gaze (green cross) and the foveated window (yellow box) at the first local step
//! (ReachRight: the upper fingertip in the fovea; ReachLeft: the lower one), and the model's inputs
//! there (left global image and left foveated window, `sim` preset). PeelNeck, PeelRight,
//! Reposition and PeelLeft are pictured at their end (the strip pulled off, the pale pulp exposed;
//! the banana rolled).
//!
//! `cargo run --release -p gcda_sim --example pictures -- crates/gcda_sim/docs [name-filter]`

use gcda_sim::collect::{CollectConfig, point_in_fovea};
use gcda_sim::gaze::EyeTracker;
use gcda_sim::render::{RenderOptions, render_fovea, render_global, render_picture, side_by_side, write_png};
use gcda_sim::tasks;
use gcda_types::{Bimanual, SubtaskId, TaskId, VisionPreset};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "docs".into()));
    let filter = std::env::args().nth(2).unwrap_or_default();
    std::fs::create_dir_all(&out)?;
    for (task, sub, name, seed) in [
        (TaskId::PickCoin, SubtaskId::PickCoin, "pick_coin", 3u64),
        (TaskId::Banana, SubtaskId::GraspBanana, "grasp_banana", 8),
        (TaskId::Banana, SubtaskId::PickUp, "pick_up", 8),
        (TaskId::Banana, SubtaskId::GraspNeck, "grasp_neck", 4),
        (TaskId::Banana, SubtaskId::PeelNeck, "peel_neck", 4),
        (TaskId::MoveBowl, SubtaskId::SupportLeft, "support_left", 5),
        (TaskId::MoveBowl, SubtaskId::Move, "move_bowl", 5),
        (TaskId::Banana, SubtaskId::ReachRight, "reach_right", 6),
        (TaskId::Banana, SubtaskId::PeelRight, "peel_right", 6),
        (TaskId::Banana, SubtaskId::Reposition, "reposition", 7),
        (TaskId::Banana, SubtaskId::ReachLeft, "reach_left", 7),
        (TaskId::Banana, SubtaskId::PeelLeft, "peel_left", 7),
    ] {
        if !name.contains(filter.as_str()) {
            continue;
        }
        for preset in [VisionPreset::PAPER, VisionPreset::SIM] {
            let cfg = CollectConfig::new(preset);
            let mut setup = tasks::setup(task, sub, seed, &cfg.task)?;
            let mut eye = EyeTracker::new(cfg.eye, seed);
            let opts = RenderOptions::default();
            let at_end = matches!(
                sub,
                SubtaskId::GraspBanana
                    | SubtaskId::PickUp
                    | SubtaskId::Move
                    | SubtaskId::PeelNeck
                    | SubtaskId::PeelRight
                    | SubtaskId::Reposition
                    | SubtaskId::PeelLeft
            );
            for _ in 0..cfg.task.max_ticks {
                let cmd = setup.expert.step(&setup.world);
                let gaze = eye.sample(&setup.world.rig, cmd.look_at_m);
                let local = point_in_fovea(&setup.world, setup.effective_point(), &gaze, &preset);
                if (local && !at_end) || cmd.done {
                    let w = &setup.world;
                    if preset.name == "paper" {
                        let pic = render_picture(&w.physics, &w.rig, &preset, &gaze, &opts);
                        write_png(&out.join(format!("{name}_raw_paper.png")), &side_by_side(&pic))?;
                    } else {
                        let g = render_global(&w.physics, &w.rig, &preset, &opts);
                        let f = render_fovea(&w.physics, &w.rig, &preset, &gaze, &opts);
                        let strip = side_by_side(&Bimanual::new(g.left, f.left));
                        write_png(&out.join(format!("{name}_global_fovea_sim.png")), &strip)?;
                    }
                    break;
                }
                setup.world.step_tick(&cmd.targets)?;
            }
        }
    }
    Ok(())
}
