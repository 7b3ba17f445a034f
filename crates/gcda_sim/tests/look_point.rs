//! `gcda_sim::look_point` is where each expert's operator looks: at a demonstration's first frame
//! the recorded gaze (the eye tracker's first fixation, with its offset) lies near the point's
//! projection, for every learned subtask. With these seeds the tracker's own offset is 11.4 px;
//! PeelNeck (the neck's middle for its base) and Support* (the middle of the contact heights)
//! are approximations and come to 15-31 px.

use gcda_sim::collect::{CollectConfig, run_episode, start_world};
use gcda_types::{SubtaskId, TaskId, VisionPreset};

#[test]
fn the_first_recorded_gaze_fixates_the_look_point() {
    use SubtaskId::*;
    let first_frame_error_px = |task: TaskId, subtask: SubtaskId, seed: u64| {
        let mut cfg = CollectConfig::new(VisionPreset::SIM);
        cfg.images = false;
        let demo = run_episode(task, subtask, seed, &cfg).unwrap();
        let world = start_world(task, subtask, seed, &cfg).unwrap();
        let p = gcda_sim::look_point(subtask, &world).unwrap();
        let truth = world.gaze_at(p.to_array()).unwrap();
        demo.episode.frames[0].gaze.error_px(&truth)
    };
    let cases = [
        (TaskId::PickCoin, PickCoin),
        (TaskId::Banana, GraspBanana),
        (TaskId::Banana, PickUp),
        (TaskId::Banana, GraspNeck),
        (TaskId::Banana, PeelNeck),
        (TaskId::Banana, ReachRight),
        (TaskId::Banana, PeelRight),
        (TaskId::Banana, Reposition),
        (TaskId::Banana, ReachLeft),
        (TaskId::Banana, PeelLeft),
        (TaskId::MoveBowl, SupportRight),
        (TaskId::MoveBowl, SupportLeft),
        (TaskId::MoveBowl, Move),
    ];
    let mut report = vec![];
    for (task, s) in cases {
        let worst = (31..34)
            .map(|seed| first_frame_error_px(task, s, seed))
            .fold(0.0f32, f32::max);
        eprintln!("{s}: worst first-frame gaze error {worst:.1} px");
        report.push((s, worst));
    }
    let far: Vec<_> = report.iter().filter(|(_, e)| *e > 40.0).collect();
    assert!(far.is_empty(), "{far:?}");
}
