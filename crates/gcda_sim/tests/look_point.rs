//! `gcda_sim::look_point` is where each expert's operator looks: at a demonstration's first frame
//! the recorded gaze (the eye tracker's first fixation, with its offset) lies near the point's
//! projection, for every learned subtask. With these seeds the tracker's own offset is 11.4 px;
//! PeelNeck (the neck's middle for its base) and Support* (the bowl's middle for the contact point
//! on its wall) are approximations and come to 15-31 px.

use gcda_sim::collect::{CollectConfig, run_episode, start_world};
use gcda_types::{SubtaskId, TaskId, VisionPreset};

#[test]
fn the_first_recorded_gaze_fixates_the_look_point() {
    let first_frame_error_px = |task: TaskId, subtask: SubtaskId, seed: u64| {
        let mut cfg = CollectConfig::new(VisionPreset::SIM);
        cfg.images = false;
        let demo = run_episode(task, subtask, seed, &cfg).unwrap();
        let world = start_world(task, subtask, seed, &cfg).unwrap();
        let p = gcda_sim::look_point(subtask, &world).unwrap();
        let truth = world.gaze_at(p.to_array()).unwrap();
        demo.episode.frames[0].gaze.error_px(&truth)
    };
    let mut report = vec![];
    let cases = TaskId::ALL.into_iter().flat_map(|task| {
        let learned = task
            .spec()
            .subtasks
            .iter()
            .filter(|s| !s.spec().is_hand_crafted());
        learned.map(move |&s| (task, s))
    });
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
