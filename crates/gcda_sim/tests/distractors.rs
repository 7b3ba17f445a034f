//! The paper's robustness experiments use up to 7 distractors: every simulated subtask places all
//! of them, apart from each other.
#![allow(clippy::unwrap_used)]

use gcda_sim::{CollectConfig, tasks};
use gcda_types::{SubtaskId, TaskId, VisionPreset};

const SUBTASKS: [(TaskId, SubtaskId); 9] = [
    (TaskId::PickCoin, SubtaskId::PickCoin),
    (TaskId::Banana, SubtaskId::GraspNeck),
    (TaskId::MoveBowl, SubtaskId::SupportRight),
    (TaskId::MoveBowl, SubtaskId::SupportLeft),
    (TaskId::Banana, SubtaskId::ReachRight),
    (TaskId::Banana, SubtaskId::PeelRight),
    (TaskId::Banana, SubtaskId::Reposition),
    (TaskId::Banana, SubtaskId::ReachLeft),
    (TaskId::Banana, SubtaskId::PeelLeft),
];

#[test]
fn seven_distractors_place_in_every_subtask() {
    let mut cfg = CollectConfig::new(VisionPreset::SIM);
    cfg.task.distractors = [7, 7];
    for (task, subtask) in SUBTASKS {
        for seed in 0..4 {
            let setup = tasks::setup(task, subtask, seed, &cfg.task).unwrap();
            let w = &setup.world;
            let xy: Vec<[f32; 2]> = w
                .scene
                .distractors
                .iter()
                .map(|h| {
                    let t = w.physics.bodies.get(*h).unwrap().translation();
                    [t.x, t.y]
                })
                .collect();
            assert_eq!(xy.len(), 7, "{subtask} seed {seed}: {} placed", xy.len());
            for (i, a) in xy.iter().enumerate() {
                for b in &xy[i + 1..] {
                    let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
                    assert!(d > 0.08, "{subtask} seed {seed}: two distractors {d} m apart");
                }
            }
        }
    }
}
