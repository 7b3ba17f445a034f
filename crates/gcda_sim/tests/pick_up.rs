//! GraspBanana and PickUp (the banana on the table, grasped and picked up by the left hand):
//! expert success, all-global labels, determinism, and reachable failures (a grasp driven into
//! the table: 0; a grip opened mid-lift drops the banana: 0).
//!
//! The 50-episode expert figures are `#[ignore]`d (slow in the dev profile):
//! `cargo test --release -p gcda_sim --test pick_up -- --ignored --nocapture`.

use gcda_sim::collect::{CollectConfig, episode_seed, run_episode};
use gcda_sim::tasks::{self, TaskSetup, score};
use gcda_sim::world::GripperConfig;
use gcda_types::{ActionTypeLabel, ArmSide, SubtaskId, TaskId, VisionPreset};
mod common;
use common::episode_hash;

fn no_images() -> CollectConfig {
    let mut cfg = CollectConfig::new(VisionPreset::SIM);
    cfg.images = false;
    cfg
}

#[cfg(test)]
fn setup(subtask: SubtaskId, seed: u64, cfg: &CollectConfig) -> TaskSetup {
    tasks::setup(TaskId::Banana, subtask, seed, &cfg.task).unwrap()
}

/// Runs the expert to its end; returns the number of ticks.
#[cfg(test)]
fn run_expert(setup: &mut TaskSetup, max_ticks: usize) -> usize {
    for t in 0..max_ticks {
        let cmd = setup.expert.step(&setup.world);
        if cmd.done {
            return t;
        }
        setup.world.step_tick(&cmd.targets).unwrap();
    }
    max_ticks
}

/// One line: where the banana and the left hand are and what the scorer sees.
#[cfg(test)]
fn describe(subtask: SubtaskId, st: &TaskSetup) -> String {
    let w = &st.world;
    let b = w.scene.banana.as_ref().unwrap();
    let body = w.physics.bodies.get(b.body).unwrap();
    let tip = body.position().transform_point(b.neck_tip_local);
    let hand = w.tool_iso(ArmSide::Left).translation;
    let touching: Vec<bool> = w
        .finger_colliders(ArmSide::Left)
        .iter()
        .map(|&f| {
            b.body_colliders.iter().any(|&c| {
                w.physics
                    .contact_pair(f, c)
                    .is_some_and(|p| p.has_any_active_contact())
            })
        })
        .collect();
    format!(
        "score {} hand [{:.3} {:.3} {:.3}] gripper {:.2} gap {:.1} mm fingers touching {:?} banana com z {:.3} \
         tip z {:.3} table press {:.1} N pulp {:.1} N broken {}",
        score(subtask, w),
        hand.x,
        hand.y,
        hand.z,
        w.state().left.gripper,
        w.finger_gap_m(ArmSide::Left) * 1e3,
        touching,
        body.translation().z,
        tip.z,
        w.scene.table_press_n.left,
        b.max_pulp_force_n,
        b.pulp_broken,
    )
}

#[cfg(test)]
fn mean_score(subtask: SubtaskId, cfg: &CollectConfig, n: usize, seed: u64, verbose: bool) -> f32 {
    let total: f32 = (0..n)
        .map(|i| {
            let s = episode_seed(seed, i);
            if verbose {
                let mut st = setup(subtask, s, cfg);
                let ticks = run_expert(&mut st, cfg.task.max_ticks);
                println!(
                    "episode {i} (seed {s}, {ticks} ticks): {}",
                    describe(subtask, &st)
                );
            }
            run_episode(TaskId::Banana, subtask, s, cfg)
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
fn grasp_banana_expert_grasps_the_banana() {
    let s = mean_score(SubtaskId::GraspBanana, &no_images(), 6, 1101, true);
    assert!(s >= 0.95, "GraspBanana expert mean score {s}");
}

#[test]
fn pick_up_expert_lifts_the_banana_upright() {
    let s = mean_score(SubtaskId::PickUp, &no_images(), 6, 2202, true);
    assert!(s >= 0.95, "PickUp expert mean score {s}");
}

/// The left hand with the paper's concave pads.
fn concave() -> CollectConfig {
    let mut cfg = no_images();
    cfg.task.world.gripper.left = GripperConfig::concave_left();
    cfg
}

/// PickUp run by its expert: how far the banana turned in the grip (relative rotation of banana
/// and hand, start to end), radians, and the score.
#[cfg(test)]
fn pick_up_slip(seed: u64, cfg: &CollectConfig) -> Option<(f32, f32)> {
    let mut st = setup(SubtaskId::PickUp, seed, cfg);
    let rel = |st: &TaskSetup| {
        let b = st.world.scene.banana.as_ref().unwrap();
        let body = st.world.physics.bodies.get(b.body).unwrap();
        st.world.tool_iso(ArmSide::Left).rotation.inverse() * body.rotation()
    };
    let r0 = rel(&st);
    for _ in 0..cfg.task.max_ticks {
        let cmd = st.expert.step(&st.world);
        if cmd.done {
            break;
        }
        st.world.step_tick(&cmd.targets).ok()?;
    }
    let r1 = rel(&st);
    Some((
        (r0.inverse() * r1).to_axis_angle().1,
        score(SubtaskId::PickUp, &st.world),
    ))
}

#[test]
fn concave_left_pads_grasp_and_pick_up_the_banana() {
    let cfg = concave();
    // At least 3 of 4: PickUp stands the banana upright, and in episode 2 of PickUp's seed 2222
    // that presses the pulp to 26.2 N while lifting, over its drawn 25-35 N crush threshold; the
    // 50-episode figure is 0.98 with either pads (`fifty_episode_scores`).
    for (subtask, seed) in [(SubtaskId::GraspBanana, 1111), (SubtaskId::PickUp, 2222)] {
        let s = mean_score(subtask, &cfg, 4, seed, false);
        assert!(s >= 0.75, "{} with concave pads: mean score {s}", subtask.name());
    }
}

#[test]
#[ignore = "50 episodes; run in release"]
fn fifty_episode_scores() {
    for (pads, cfg) in [("flat", no_images()), ("concave", concave())] {
        for (subtask, seed) in [(SubtaskId::GraspBanana, 3303), (SubtaskId::PickUp, 4404)] {
            let s = mean_score(subtask, &cfg, 50, seed, false);
            println!(
                "{} ({pads} left pads): mean score over 50 episodes {s}",
                subtask.name()
            );
            assert!(s >= 0.95, "{} expert mean score {s}", subtask.name());
        }
        let slips: Vec<f32> = (0..50)
            .filter_map(|i| pick_up_slip(episode_seed(4404, i), &cfg).map(|s| s.0.to_degrees()))
            .collect();
        let mut sorted = slips.clone();
        sorted.sort_by(f32::total_cmp);
        println!(
            "pick-up ({pads} left pads): banana turned in the grip by {:.1} deg on average, median {:.1}, max {:.1} ({} of 50 episodes ran to their end)",
            slips.iter().sum::<f32>() / slips.len() as f32,
            sorted[sorted.len() / 2],
            sorted[sorted.len() - 1],
            slips.len()
        );
    }
}

#[test]
fn both_are_global_only_and_deterministic() {
    let mut cfg = CollectConfig::new(VisionPreset::SIM);
    for subtask in [SubtaskId::GraspBanana, SubtaskId::PickUp] {
        let o = run_episode(TaskId::Banana, subtask, 31, &cfg).unwrap();
        assert!(o.episode.frames.len() >= 5, "{}", o.episode.frames.len());
        assert!(
            o.episode
                .frames
                .iter()
                .all(|f| f.action_type == ActionTypeLabel::Global),
            "{subtask:?}"
        );
    }
    let hash = |subtask, seed, cfg: &CollectConfig| {
        episode_hash(&run_episode(TaskId::Banana, subtask, seed, cfg).unwrap().episode)
    };
    assert_eq!(
        hash(SubtaskId::GraspBanana, 21, &cfg),
        hash(SubtaskId::GraspBanana, 21, &cfg),
        "with images"
    );
    cfg.images = false;
    assert_eq!(
        hash(SubtaskId::PickUp, 22, &cfg),
        hash(SubtaskId::PickUp, 22, &cfg)
    );
    assert_ne!(
        hash(SubtaskId::PickUp, 22, &cfg),
        hash(SubtaskId::PickUp, 23, &cfg)
    );
}

/// The UR5's nearest-branch IK can flip the shoulder and wrist within one tick near a wrist
/// singularity; PickUp's path (table grasp -> held pose) must never do that (the flip flings the
/// banana out of the grip; `PICK_UP_END` keeps the path away from the singularity).
#[test]
fn pick_up_path_never_flips_the_arm() {
    let cfg = no_images();
    for i in 0..8 {
        let mut st = setup(SubtaskId::PickUp, episode_seed(5505, i), &cfg);
        for t in 0..cfg.task.max_ticks {
            let cmd = st.expert.step(&st.world);
            if cmd.done {
                break;
            }
            let q0 = st.world.joints(ArmSide::Left);
            st.world.step_tick(&cmd.targets).unwrap();
            let q1 = st.world.joints(ArmSide::Left);
            let jump = (0..6).map(|k| (q1[k] - q0[k]).abs()).fold(0.0f64, f64::max);
            assert!(
                jump < 1.0,
                "episode {i} tick {t}: a joint moved {jump:.2} rad in one tick"
            );
        }
    }
}

/// A grasp driven 2 cm into the table presses the cloth: "collides with the table", score 0.
#[test]
fn grasping_through_the_table_scores_zero() {
    let cfg = no_images();
    let mut st = setup(SubtaskId::GraspBanana, episode_seed(6606, 0), &cfg);
    for _ in 0..cfg.task.max_ticks {
        let mut cmd = st.expert.step(&st.world);
        if cmd.done {
            break;
        }
        cmd.targets.left.pose.position_m[2] = cmd.targets.left.pose.position_m[2].min(0.10) - 0.02;
        if st.world.step_tick(&cmd.targets).is_err() {
            break;
        }
    }
    assert!(
        st.world.scene.table_press_n.left > gcda_sim::tasks::grasp_banana::TABLE_COLLISION_N,
        "{}",
        describe(SubtaskId::GraspBanana, &st)
    );
    assert_eq!(score(SubtaskId::GraspBanana, &st.world), 0.0);
}

/// Opening the gripper half-way through the lift drops the banana: score 0.
#[test]
fn opening_the_grip_mid_lift_drops_the_banana() {
    let cfg = no_images();
    let mut st = setup(SubtaskId::PickUp, episode_seed(7707, 0), &cfg);
    for t in 0..cfg.task.max_ticks {
        let mut cmd = st.expert.step(&st.world);
        if cmd.done {
            break;
        }
        if t >= 4 {
            cmd.targets.left.gripper = 0.0;
        }
        st.world.step_tick(&cmd.targets).unwrap();
    }
    // Let it fall.
    for _ in 0..3 {
        let hold = st.expert.step(&st.world);
        let mut t = hold.targets;
        t.left.gripper = 0.0;
        st.world.step_tick(&t).unwrap();
    }
    assert_eq!(
        score(SubtaskId::PickUp, &st.world),
        0.0,
        "{}",
        describe(SubtaskId::PickUp, &st)
    );
}

/// `banana_seed` repeats the subtask on one banana: the shape is shared, where it lies is not.
#[test]
fn banana_seed_shares_the_banana_between_episodes() {
    let mut cfg = no_images();
    let shape = |subtask, seed, cfg: &CollectConfig| {
        let st = setup(subtask, seed, cfg);
        let b = st.world.scene.banana.as_ref().unwrap();
        let pose = st.world.physics.bodies.get(b.body).unwrap().translation();
        (b.shape, pose)
    };
    for subtask in [SubtaskId::GraspBanana, SubtaskId::PickUp, SubtaskId::GraspNeck] {
        cfg.task.banana_seed = None;
        assert_ne!(
            shape(subtask, 1, &cfg).0,
            shape(subtask, 2, &cfg).0,
            "{subtask:?}"
        );
        cfg.task.banana_seed = Some(77);
        let (a, pa) = shape(subtask, 1, &cfg);
        let (b, pb) = shape(subtask, 2, &cfg);
        assert_eq!(a, b, "{subtask:?}");
        assert!(
            (pa - pb).length() > 1e-3,
            "{subtask:?}: the banana lies in the same place"
        );
    }
}
