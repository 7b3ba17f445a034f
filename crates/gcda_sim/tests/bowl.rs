//! MoveBowl's Move: both paddles carry the bowl to the tray. Expert success, all-global labels,
//! determinism, and a reachable failure (opening the paddles mid-carry drops the bowl: 0).
//!
//! The 50-episode expert figure is `#[ignore]`d (slow in the dev profile):
//! `cargo test --release -p gcda_sim --test bowl -- --ignored --nocapture`.

use gcda_sim::collect::{CollectConfig, episode_seed, run_episode};
use gcda_sim::tasks::{self, TaskSetup, score};
use gcda_types::{ActionTypeLabel, ArmSide, SubtaskId, TaskId, VisionPreset};
mod common;
use common::episode_hash;

fn no_images() -> CollectConfig {
    let mut cfg = CollectConfig::new(VisionPreset::SIM);
    cfg.images = false;
    cfg
}

#[cfg(test)]
fn setup(seed: u64, cfg: &CollectConfig) -> TaskSetup {
    tasks::setup(TaskId::MoveBowl, SubtaskId::Move, seed, &cfg.task).unwrap()
}

/// One line: where the bowl is relative to the tray and what the scorer sees.
#[cfg(test)]
fn describe(st: &TaskSetup) -> String {
    let w = &st.world;
    let b = w.scene.bowl.as_ref().unwrap();
    let tray = w.scene.tray.unwrap();
    let body = w.physics.bodies.get(b.body).unwrap();
    let p = body.translation();
    let up = (body.rotation() * rapier3d::prelude::Vector::Z).z;
    format!(
        "score {} bowl [{:.3} {:.3} {:.3}] up {:.3} tray [{:.3} {:.3} {:.3}] covers {} hands z {:.3}/{:.3}",
        score(SubtaskId::Move, w),
        p.x,
        p.y,
        p.z,
        up,
        tray.top_centre_m.x,
        tray.top_centre_m.y,
        tray.top_centre_m.z,
        tray.covers(p, 0.01),
        w.tool_iso(ArmSide::Left).translation.z,
        w.tool_iso(ArmSide::Right).translation.z,
    )
}

#[cfg(test)]
fn mean_score(cfg: &CollectConfig, n: usize, seed: u64, verbose: bool) -> f32 {
    let total: f32 = (0..n)
        .map(|i| {
            let s = episode_seed(seed, i);
            if verbose {
                let mut st = setup(s, cfg);
                for _ in 0..cfg.task.max_ticks {
                    let cmd = st.expert.step(&st.world);
                    if cmd.done {
                        break;
                    }
                    st.world.step_tick(&cmd.targets).unwrap();
                }
                println!("episode {i} (seed {s}): {}", describe(&st));
            }
            run_episode(TaskId::MoveBowl, SubtaskId::Move, s, cfg)
                .map(|o| o.score)
                .unwrap_or_else(|e| {
                    println!("episode {i}: {e}");
                    0.0
                })
        })
        .sum();
    total / n as f32
}

#[test]
fn move_expert_puts_the_bowl_on_the_tray() {
    let s = mean_score(&no_images(), 6, 1212, true);
    assert!(s >= 0.95, "Move expert mean score {s}");
}

#[test]
#[ignore = "50 episodes; run in release"]
fn fifty_episode_move_score() {
    let s = mean_score(&no_images(), 50, 7007, false);
    println!("move: mean score over 50 episodes {s}");
    assert!(s >= 0.95, "Move expert mean score {s}");
}

#[test]
fn move_is_global_only_and_deterministic() {
    let cfg = CollectConfig::new(VisionPreset::SIM);
    let o = run_episode(TaskId::MoveBowl, SubtaskId::Move, 31, &cfg).unwrap();
    assert!(o.episode.frames.len() >= 10, "{}", o.episode.frames.len());
    assert!(
        o.episode
            .frames
            .iter()
            .all(|f| f.action_type == ActionTypeLabel::Global)
    );
    let hash = |seed| {
        episode_hash(
            &run_episode(TaskId::MoveBowl, SubtaskId::Move, seed, &no_images())
                .unwrap()
                .episode,
        )
    };
    assert_eq!(hash(5), hash(5));
    assert_ne!(hash(5), hash(6));
}

/// Opening the paddles (moving both hands 3 cm out) half-way through the carry drops the bowl.
#[test]
fn letting_go_mid_carry_drops_the_bowl() {
    let cfg = no_images();
    let mut st = setup(episode_seed(3434, 0), &cfg);
    for t in 0..cfg.task.max_ticks {
        let mut cmd = st.expert.step(&st.world);
        if cmd.done {
            break;
        }
        if t >= 6 {
            cmd.targets.left.pose.position_m[0] -= 0.03;
            cmd.targets.right.pose.position_m[0] += 0.03;
        }
        st.world.step_tick(&cmd.targets).unwrap();
    }
    assert_eq!(score(SubtaskId::Move, &st.world), 0.0, "{}", describe(&st));
}

/// The UR5's nearest-branch IK can flip a joint by pi within one tick; Move's carry must never
/// do that (the flip flings the bowl; the start keeps bowl and tray on either side of the centre
/// line so that neither hand reaches far across).
#[test]
fn move_path_never_flips_the_arms() {
    let cfg = no_images();
    for i in 0..6 {
        let mut st = setup(episode_seed(5656, i), &cfg);
        for t in 0..cfg.task.max_ticks {
            let cmd = st.expert.step(&st.world);
            if cmd.done {
                break;
            }
            let q0 = [st.world.joints(ArmSide::Left), st.world.joints(ArmSide::Right)];
            st.world.step_tick(&cmd.targets).unwrap();
            let q1 = [st.world.joints(ArmSide::Left), st.world.joints(ArmSide::Right)];
            for a in 0..2 {
                let jump = (0..6).map(|k| (q1[a][k] - q0[a][k]).abs()).fold(0.0f64, f64::max);
                assert!(
                    jump < 1.0,
                    "episode {i} tick {t} arm {a}: a joint moved {jump:.2} rad"
                );
            }
        }
    }
}

/// SupportRight/SupportLeft end with the paddle's face on the bowl's outer wall: pressed in by
/// at most a few millimetres (the 1 mm press plus contact softness), not the fingers' width.
#[test]
fn support_paddles_rest_on_the_wall_not_inside_it() {
    let cfg = no_images();
    for (sub, side) in [
        (SubtaskId::SupportRight, ArmSide::Right),
        (SubtaskId::SupportLeft, ArmSide::Left),
    ] {
        let mut failed = 0;
        for i in 0..4 {
            let mut st = tasks::setup(TaskId::MoveBowl, sub, episode_seed(5150, i), &cfg.task).unwrap();
            for _ in 0..cfg.task.max_ticks {
                let cmd = st.expert.step(&st.world);
                if cmd.done {
                    break;
                }
                st.world.step_tick(&cmd.targets).unwrap();
            }
            let w = &st.world;
            let b = w.scene.bowl.as_ref().unwrap();
            let c = w.physics.bodies.get(b.body).unwrap().translation();
            let tcp = w.tool_iso(side).translation;
            let face = w.config.gripper.get(side).finger_half_extents_m[1];
            let gap = (tcp - c).with_z(0.0).length() - face - b.radius_m;
            if score(sub, w) < 1.0 {
                // Not this test's subject (the 50-episode figure is the expert's success).
                failed += 1;
                continue;
            }
            assert!(
                (-0.004..0.002).contains(&gap),
                "{sub} episode {i}: paddle face {:.1} mm from the wall (negative: inside)",
                gap * 1e3
            );
        }
        assert!(failed <= 1, "{sub}: {failed} of 4 episodes failed");
    }
}
