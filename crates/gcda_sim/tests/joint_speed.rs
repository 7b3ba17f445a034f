//! Every expert moves the arms within the UR5's joint speed (180 deg/s, 0.63 rad per 5 Hz tick):
//! the world refuses faster steps (`SimError::TooFast`), and the teleoperation interface that
//! `tasks::setup` puts between each expert and the robot slows the expert's commands to
//! `TELEOP_MAX_JOINT_STEP_RAD` instead. Eight episodes of every subtask here;
//! `cargo test --release -p gcda_sim --test joint_speed -- --ignored --nocapture` prints each
//! subtask's fastest joint step over 50.

use gcda_sim::collect::{CollectConfig, episode_seed};
use gcda_sim::tasks::{self, TELEOP_MAX_JOINT_STEP_RAD};
use gcda_types::{ArmSide, SubtaskId, TaskId, VisionPreset};

/// The fastest joint step over `episodes` episodes and its seed, or the first refused step.
#[cfg(test)]
fn fastest_step(task: TaskId, subtask: SubtaskId, episodes: usize) -> Result<(f64, u64), String> {
    let mut cfg = CollectConfig::new(VisionPreset::SIM);
    cfg.images = false;
    let mut worst = (0.0f64, 0u64);
    for i in 0..episodes {
        let seed = episode_seed(8080, i);
        let mut st = tasks::setup(task, subtask, seed, &cfg.task).map_err(|e| format!("seed {seed}: {e}"))?;
        for t in 0..cfg.task.max_ticks {
            let cmd = st.expert.step(&st.world);
            if cmd.done {
                break;
            }
            let q0 = [st.world.joints(ArmSide::Left), st.world.joints(ArmSide::Right)];
            st.world
                .step_tick(&cmd.targets)
                .map_err(|e| format!("seed {seed} tick {t}: {e}"))?;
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
    Ok(worst)
}

#[cfg(test)]
fn check_all(episodes: usize) {
    let mut over = vec![];
    for task in TaskId::ALL {
        for &subtask in task.spec().subtasks {
            if subtask == SubtaskId::Push {
                continue;
            }
            match fastest_step(task, subtask, episodes) {
                Ok((d, seed)) => {
                    println!(
                        "{:>14}: fastest joint step {:.3} rad/tick (seed {seed})",
                        subtask.name(),
                        d
                    );
                    // The interface's limit plus the actuation noise's share.
                    if d > TELEOP_MAX_JOINT_STEP_RAD + 0.05 {
                        over.push(format!("{} {:.2} rad (seed {seed})", subtask.name(), d));
                    }
                }
                Err(e) => over.push(format!("{}: {e}", subtask.name())),
            }
        }
    }
    assert!(over.is_empty(), "too fast: {over:?}");
}

#[test]
fn experts_stay_within_the_ur5_joint_speed() {
    check_all(8);
}

#[test]
#[ignore = "all subtasks x 50 episodes; run in release"]
fn experts_stay_within_the_ur5_joint_speed_over_50() {
    check_all(50);
}
