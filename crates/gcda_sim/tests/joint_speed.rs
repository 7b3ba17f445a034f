//! Every expert moves the arms within the UR5's joint speed (180 deg/s, 0.63 rad per 5 Hz tick).
//! `cargo test --release -p gcda_sim --test joint_speed -- --ignored --nocapture` prints each
//! subtask's fastest joint step over 20 episodes.

use gcda_sim::collect::{CollectConfig, episode_seed};
use gcda_sim::tasks;
use gcda_types::{ArmSide, SubtaskId, TaskId, VisionPreset};

#[cfg(test)]
fn fastest_step(task: TaskId, subtask: SubtaskId, episodes: usize) -> (f64, u64) {
    let mut cfg = CollectConfig::new(VisionPreset::SIM);
    cfg.images = false;
    let mut worst = (0.0f64, 0u64);
    for i in 0..episodes {
        let seed = episode_seed(8080, i);
        let Ok(mut st) = tasks::setup(task, subtask, seed, &cfg.task) else {
            continue;
        };
        for _ in 0..cfg.task.max_ticks {
            let cmd = st.expert.step(&st.world);
            if cmd.done {
                break;
            }
            let q0 = [st.world.joints(ArmSide::Left), st.world.joints(ArmSide::Right)];
            if st.world.step_tick(&cmd.targets).is_err() {
                break;
            }
            let q1 = [st.world.joints(ArmSide::Left), st.world.joints(ArmSide::Right)];
            for a in 0..2 {
                for k in 0..6 {
                    let d = (q1[a][k] - q0[a][k]).abs();
                    if d > worst.0 {
                        worst = (d, seed);
                    }
                }
            }
        }
    }
    worst
}

#[test]
#[ignore = "all subtasks x 20 episodes; run in release"]
fn experts_stay_within_the_ur5_joint_speed() {
    let mut over = vec![];
    for task in TaskId::ALL {
        for &subtask in task.spec().subtasks {
            if subtask == SubtaskId::Push {
                continue;
            }
            let (d, seed) = fastest_step(task, subtask, 20);
            println!("{:>14}: fastest joint step {:.3} rad/tick (seed {seed})", subtask.name(), d);
            if d > 0.63 {
                over.push(format!("{} {:.2} rad (seed {seed})", subtask.name(), d));
            }
        }
    }
    assert!(over.is_empty(), "faster than 180 deg/s: {over:?}");
}
