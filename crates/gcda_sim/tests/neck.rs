//! PeelNeck on the hinged neck (and Push*'s step): expert success, the `NeckOpened` labels,
//! determinism, and reachable failures (a sideways pull tears the neck off the strip: 0.5; a
//! 40 N squeeze crushes the neck: 0; no bend: 0).
//!
//! The 50-episode expert figure is `#[ignore]`d (slow in the dev profile):
//! `cargo test --release -p gcda_sim --test neck -- --ignored --nocapture`.

use gcda_sim::collect::{CollectConfig, episode_seed, run_episode};
use gcda_sim::peel::StripId;
use gcda_sim::tasks::peel_neck::neck_opened;
use gcda_sim::tasks::push::{PUSH_GRIP_DEPTH_M, PUSH_OFFSET_M, PUSH_TICKS, push_step};
use gcda_sim::tasks::{self, TaskSetup, score};
use gcda_sim::world::ArmTarget;
use gcda_types::{ActionTypeLabel, ArmSide, Bimanual, SubtaskId, TaskId, VisionPreset};
use rapier3d::prelude::*;
mod common;
use common::episode_hash;

fn no_images() -> CollectConfig {
    let mut cfg = CollectConfig::new(VisionPreset::SIM);
    cfg.images = false;
    cfg
}

#[cfg(test)]
fn setup(seed: u64, cfg: &CollectConfig) -> TaskSetup {
    tasks::setup(TaskId::Banana, SubtaskId::PeelNeck, seed, &cfg.task).unwrap()
}

/// One line per episode: what happened to the neck and its strip.
#[cfg(test)]
fn describe(setup: &TaskSetup) -> String {
    let w = &setup.world;
    let b = w.scene.banana.as_ref().unwrap();
    let h = b.neck_hinge.as_ref().unwrap();
    let s = w.scene.strip(StripId::Neck).unwrap();
    format!(
        "score {} opened {} bend max {:.3}/{:.3} link torn {} shear max {:.2} attached {}/{} links torn {} \
         crushed {} squeeze max {:.1} pulp {} ({:.1} N) right/left peel changed {}/{}",
        score(SubtaskId::PeelNeck, w),
        h.opened,
        h.max_bend_rad,
        h.spec.open_angle_rad,
        h.link_torn,
        h.max_link_shear_n,
        s.attached_count(),
        s.segments.len(),
        s.links_torn(),
        b.neck_broken,
        b.max_squeeze_n,
        b.pulp_broken,
        b.max_pulp_force_n,
        w.scene.strip(StripId::Right).unwrap().changed(),
        w.scene.strip(StripId::Left).unwrap().changed(),
    )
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

#[cfg(test)]
fn mean_score(cfg: &CollectConfig, n: usize, seed: u64, verbose: bool) -> f32 {
    let total: f32 = (0..n)
        .map(|i| {
            let s = episode_seed(seed, i);
            if verbose {
                let mut st = setup(s, cfg);
                let ticks = run_expert(&mut st, cfg.task.max_ticks);
                println!("episode {i} (seed {s}, {ticks} ticks): {}", describe(&st));
            }
            run_episode(TaskId::Banana, SubtaskId::PeelNeck, s, cfg)
                .map(|o| {
                    if verbose {
                        let local = o
                            .episode
                            .frames
                            .iter()
                            .filter(|f| f.action_type == ActionTypeLabel::Local);
                        println!("  {} frames, {} local", o.episode.frames.len(), local.count());
                    }
                    o.score
                })
                .unwrap_or_else(|e| {
                    println!("episode {i}: {e}");
                    0.0
                })
        })
        .sum();
    total / n as f32
}

#[test]
fn peel_neck_expert_opens_and_peels_the_neck() {
    let s = mean_score(&no_images(), 6, 4004, false);
    assert!(s >= 0.95, "PeelNeck expert mean score {s}");
}

#[test]
#[ignore = "50 episodes; run in release"]
fn fifty_episode_peel_neck_score() {
    let s = mean_score(&no_images(), 50, 7007, true);
    println!("peel-neck: mean score over 50 episodes {s}");
    assert!(s >= 0.95, "PeelNeck expert mean score {s}");
}

#[test]
fn the_start_is_a_closed_grasp_on_an_intact_neck() {
    let cfg = no_images();
    for seed in [1, 2] {
        let st = setup(seed, &cfg);
        let w = &st.world;
        // GraspNeck's success criterion holds at PeelNeck's start.
        assert_eq!(score(SubtaskId::GraspNeck, w), 1.0, "seed {seed}");
        assert_eq!(score(SubtaskId::PeelNeck, w), 0.0, "seed {seed}");
        assert!(!neck_opened(w));
        let s = w.scene.strip(StripId::Neck).unwrap();
        assert_eq!(s.attached_count(), s.segments.len());
    }
}

#[test]
fn labels_are_local_until_the_neck_opens() {
    let cfg = no_images();
    let seed = 11;
    let ep = run_episode(TaskId::Banana, SubtaskId::PeelNeck, seed, &cfg).unwrap();
    assert_eq!(ep.score, 1.0);
    assert_eq!(ep.episode.meta.subtask, SubtaskId::PeelNeck);
    let l: Vec<_> = ep.episode.frames.iter().map(|f| f.action_type).collect();
    use ActionTypeLabel::*;
    assert_eq!((l[0], *l.last().unwrap()), (Local, Global), "{l:?}");
    assert_eq!(l.windows(2).filter(|w| w[0] != w[1]).count(), 1, "{l:?}");
    // Local exactly while the neck is not open yet: replay the expert and compare.
    let mut st = setup(seed, &cfg);
    for (t, f) in ep.episode.frames.iter().enumerate() {
        assert_eq!(f.action_type == Global, neck_opened(&st.world), "frame {t}");
        let cmd = st.expert.step(&st.world);
        if cmd.done {
            break;
        }
        st.world.step_tick(&cmd.targets).unwrap();
    }
    // Peeling the neck leaves the right and left peels alone.
    for id in [StripId::Right, StripId::Left] {
        assert!(!st.world.scene.strip(id).unwrap().changed(), "{id:?}");
    }
}

#[test]
fn same_seed_gives_identical_peel_neck_episodes() {
    let mut cfg = CollectConfig::new(VisionPreset::SIM);
    let hash = |seed, cfg: &CollectConfig| {
        episode_hash(
            &run_episode(TaskId::Banana, SubtaskId::PeelNeck, seed, cfg)
                .unwrap()
                .episode,
        )
    };
    assert_eq!(hash(21, &cfg), hash(21, &cfg), "with images");
    cfg.images = false;
    assert_eq!(hash(22, &cfg), hash(22, &cfg));
    assert_ne!(hash(22, &cfg), hash(23, &cfg));
}

/// Bends the neck with the expert until it opens; returns whether it did.
#[cfg(test)]
fn bend_open(st: &mut TaskSetup) -> bool {
    for _ in 0..20 {
        if neck_opened(&st.world) {
            return true;
        }
        let cmd = st.expert.step(&st.world);
        st.world.step_tick(&cmd.targets).unwrap();
    }
    neck_opened(&st.world)
}

#[test]
fn pulling_the_opened_neck_sideways_tears_it_half_way() {
    let cfg = no_images();
    let seed = 31;
    let mut st = setup(seed, &cfg);
    assert!(bend_open(&mut st), "the expert's bend opens the neck");
    // Pull across the neck strip (its segment 0's x axis) instead of down along it.
    let across = {
        let s = st.world.scene.strip(StripId::Neck).unwrap();
        s.segment_pose(&st.world.physics, 0).unwrap().rotation * Vector::X
    };
    common::pull_right_closed(&mut st.world, across.to_array(), 6).unwrap();
    let hinge = st
        .world
        .scene
        .banana
        .as_ref()
        .unwrap()
        .neck_hinge
        .clone()
        .unwrap();
    assert!(hinge.opened);
    let strip = st.world.scene.strip(StripId::Neck).unwrap();
    // The peel tore across (a strip link, or the neck's link to it) with its bottom still on.
    assert!(strip.links_torn() > 0 || hinge.link_torn, "{}", describe(&st));
    assert!(strip.bottom_attached(), "{}", describe(&st));
    assert_eq!(score(SubtaskId::PeelNeck, &st.world), 0.5, "{}", describe(&st));
    // The expert's pull from the same start peels it entirely.
    let ok = run_episode(TaskId::Banana, SubtaskId::PeelNeck, seed, &cfg).unwrap();
    assert_eq!(ok.score, 1.0);
}

#[test]
fn squeezing_the_neck_too_hard_crushes_it() {
    let cfg = no_images();
    let mut st = setup(41, &cfg);
    st.world.set_gripper_max_force(ArmSide::Right, 40.0);
    run_expert(&mut st, cfg.task.max_ticks);
    let banana = st.world.scene.banana.as_ref().unwrap();
    assert!(banana.neck_broken, "{}", describe(&st));
    assert_eq!(score(SubtaskId::PeelNeck, &st.world), 0.0);
}

#[test]
fn holding_still_opens_nothing() {
    let cfg = no_images();
    let mut st = setup(51, &cfg);
    let hold = Bimanual::new(
        ArmTarget::from(st.world.state().left),
        ArmTarget::from(st.world.state().right),
    );
    for _ in 0..4 {
        st.world.step_tick(&hold).unwrap();
    }
    assert!(!neck_opened(&st.world), "{}", describe(&st));
    assert_eq!(score(SubtaskId::PeelNeck, &st.world), 0.0);
}

#[test]
fn push_moves_the_right_hand_thirty_millimetres_left_on_the_arc_about_the_left_grip() {
    let cfg = no_images();
    // A free right hand (GraspNeck's start), so the push meets nothing.
    let mut st = tasks::setup(TaskId::Banana, SubtaskId::GraspNeck, 61, &cfg.task).unwrap();
    let left = ArmTarget::from(st.world.state().left);
    let pivot = Vector::from_array(gcda_types::push::grip_point(
        &st.world.tool_pose(ArmSide::Left),
        PUSH_GRIP_DEPTH_M,
    ));
    let (p0, r0) = {
        let t = st.world.tool_iso(ArmSide::Right);
        (t.translation, t.rotation)
    };
    for _ in 0..PUSH_TICKS {
        let t = push_step(&st.world, left);
        st.world.step_tick(&t).unwrap();
    }
    let (p1, r1) = {
        let t = st.world.tool_iso(ArmSide::Right);
        (t.translation, t.rotation)
    };
    // 30 mm along -x, on the arc about the left grip point: the distance from it kept and the hand
    // turned by the arc's angle (a free hand far from the grip moves across -x too).
    let d = p1 - p0;
    assert!((d.x - PUSH_OFFSET_M[0]).abs() < 0.002, "moved {d:?}");
    assert!(
        ((p1 - pivot).length() - (p0 - pivot).length()).abs() < 0.002,
        "moved {d:?}"
    );
    let arc = (p1 - pivot).angle_between(p0 - pivot);
    assert!(
        (r1.angle_between(r0) - arc).abs() < 0.01,
        "turned {} vs arc {arc}",
        r1.angle_between(r0)
    );
    // The runtime's hand-crafted Push* does the same.
    let rt = gcda_runtime::PushConfig::default();
    assert_eq!(
        (rt.arm, rt.offset_m, rt.ticks, rt.pivot_depth_m),
        (ArmSide::Right, PUSH_OFFSET_M, PUSH_TICKS, Some(PUSH_GRIP_DEPTH_M))
    );
}
