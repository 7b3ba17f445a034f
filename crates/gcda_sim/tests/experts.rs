//! End-to-end behaviour of the PickCoin and GraspNeck pipelines: expert success, determinism,
//! labels, reachable failures and the drift of open-loop relative replay.

use gcda_sim::collect::{CollectConfig, collect_episodes_with, episode_seed, run_episode};
use gcda_sim::objects::ThinKind;
use gcda_sim::tasks::{self, score};
use gcda_sim::world::ArmTarget;
use gcda_types::{ActionTypeLabel, ArmSide, Bimanual, SubtaskId, TaskId, VisionPreset};
mod common;
use common::episode_hash;

fn no_images() -> CollectConfig {
    let mut cfg = CollectConfig::new(VisionPreset::SIM);
    cfg.images = false;
    cfg
}

fn success_rate(task: TaskId, sub: SubtaskId, cfg: &CollectConfig, n: usize, seed: u64) -> f32 {
    let ok = (0..n)
        .filter(|&i| {
            run_episode(task, sub, episode_seed(seed, i), cfg)
                .map(|o| o.score > 0.5)
                .unwrap_or(false)
        })
        .count();
    ok as f32 / n as f32
}

#[test]
fn pick_coin_expert_succeeds() {
    let rate = success_rate(TaskId::PickCoin, SubtaskId::PickCoin, &no_images(), 24, 1001);
    assert!(rate >= 0.95, "PickCoin expert success {rate}");
}

#[test]
fn pick_memory_card_expert_succeeds() {
    let mut cfg = no_images();
    cfg.task.thin = ThinKind::MemoryCard;
    let rate = success_rate(TaskId::PickCoin, SubtaskId::PickCoin, &cfg, 12, 2002);
    assert!(rate >= 0.9, "memory-card expert success {rate}");
}

#[test]
fn grasp_neck_expert_succeeds() {
    let rate = success_rate(TaskId::Banana, SubtaskId::GraspNeck, &no_images(), 24, 3003);
    assert!(rate >= 0.95, "GraspNeck expert success {rate}");
}

#[test]
fn support_experts_touch_the_bowl() {
    for sub in [SubtaskId::SupportRight, SubtaskId::SupportLeft] {
        let rate = success_rate(TaskId::MoveBowl, sub, &no_images(), 12, 4004);
        assert!(rate >= 0.9, "{sub} expert success {rate}");
    }
}

#[test]
fn same_seed_gives_identical_episodes() {
    let cfg = CollectConfig::new(VisionPreset::SIM);
    let mut hashes = vec![];
    for _ in 0..2 {
        let mut eps = vec![];
        collect_episodes_with(&cfg, TaskId::PickCoin, SubtaskId::PickCoin, 2, 77, |e| {
            eps.push(e);
            Ok::<(), std::io::Error>(())
        })
        .unwrap();
        hashes.push(eps.iter().map(episode_hash).collect::<Vec<_>>());
    }
    assert_eq!(hashes[0], hashes[1]);
    assert_ne!(hashes[0][0], hashes[0][1], "different episodes must differ");
}

#[test]
fn episodes_carry_images_gaze_and_geometric_labels() {
    let cfg = CollectConfig::new(VisionPreset::SIM);
    let out = run_episode(TaskId::Banana, SubtaskId::GraspNeck, 5, &cfg).unwrap();
    let ep = &out.episode;
    assert_eq!(out.score, 1.0);
    assert_eq!(ep.meta.goal_frame, ep.frames.len() - 1);
    let p = VisionPreset::SIM;
    for f in &ep.frames {
        assert_eq!(
            (f.images.left.width, f.images.left.height),
            (p.global.width, p.global.height)
        );
        let fv = f.fovea.as_ref().unwrap();
        assert_eq!((fv.right.width, fv.right.height), (p.fovea.width, p.fovea.height));
        assert!(!f.images.left.is_all_zero());
        assert!(f.gaze.left_px[0] >= 0.0 && f.gaze.left_px[0] < p.raw.width as f32);
    }
    // a_t = s_{t+1} - s_t, zero at the end.
    let n = ep.frames.len();
    let s1 = ep.frames[0].state.apply(&ep.frames[0].action);
    assert!((s1.right.pose.position_m[2] - ep.frames[1].state.right.pose.position_m[2]).abs() < 1e-5);
    assert_eq!(ep.frames[n - 1].action.encode(), [0.0; 14]);
    // Global first, then local once the hand is in the fovea, and local at the end.
    let labels: Vec<_> = ep.frames.iter().map(|f| f.action_type).collect();
    assert_eq!(labels[0], ActionTypeLabel::Global);
    assert_eq!(labels[n - 1], ActionTypeLabel::Local);
    let switches = labels.windows(2).filter(|w| w[0] != w[1]).count();
    assert_eq!(switches, 1, "{labels:?}");
}

#[test]
fn squeezing_the_neck_too_hard_breaks_it() {
    let cfg = no_images();
    let mut setup = tasks::setup(TaskId::Banana, SubtaskId::GraspNeck, 11, &cfg.task).unwrap();
    setup.world.set_gripper_max_force(ArmSide::Right, 40.0);
    for _ in 0..cfg.task.max_ticks {
        let cmd = setup.expert.step(&setup.world);
        if cmd.done {
            break;
        }
        setup.world.step_tick(&cmd.targets).unwrap();
    }
    let banana = setup.world.scene.banana.as_ref().unwrap();
    assert!(banana.neck_broken, "max squeeze {} N", banana.max_squeeze_n);
    assert_eq!(score(SubtaskId::GraspNeck, &setup.world), 0.0);
    // The same start with the normal 10 N gripper succeeds.
    let ok = run_episode(TaskId::Banana, SubtaskId::GraspNeck, 11, &cfg).unwrap();
    assert_eq!(ok.score, 1.0);
}

#[test]
fn closing_beside_the_neck_misses() {
    let cfg = no_images();
    let demo = run_episode(TaskId::Banana, SubtaskId::GraspNeck, 12, &cfg)
        .unwrap()
        .episode;
    let mut setup = tasks::setup(TaskId::Banana, SubtaskId::GraspNeck, 12, &cfg.task).unwrap();
    // Replay the demonstrated states, 2.5 cm to the side of the neck (across the finger width).
    for f in &demo.frames[1..] {
        let mut t = Bimanual::new(ArmTarget::from(f.state.left), ArmTarget::from(f.state.right));
        let r = t.right.pose.rotation_matrix();
        for (p, row) in t.right.pose.position_m.iter_mut().zip(r.iter()) {
            *p += 0.025 * row[1];
        }
        setup.world.step_tick(&t).unwrap();
    }
    assert_eq!(score(SubtaskId::GraspNeck, &setup.world), 0.0);
}

/// The drift problem: replaying a demonstration's actions as relative moves ends farther from
/// its goal than replaying its absolute states, with the same imperfect actuation.
#[test]
fn relative_replay_drifts_more_than_absolute_replay() {
    let cfg = no_images();
    let (mut abs_err, mut rel_err) = (0.0f32, 0.0f32);
    let n = 5;
    for i in 0..n {
        let seed = episode_seed(4242, i);
        let demo = run_episode(TaskId::PickCoin, SubtaskId::PickCoin, seed, &cfg)
            .unwrap()
            .episode;
        let goal = demo.frames.last().unwrap().state.right.pose.position_m;
        for relative in [false, true] {
            let mut setup = tasks::setup(TaskId::PickCoin, SubtaskId::PickCoin, seed, &cfg.task).unwrap();
            setup.world.reseed_actuation(seed ^ 0xabcdef);
            for t in 0..demo.frames.len() - 1 {
                let target = if relative {
                    setup.world.state().apply(&demo.frames[t].action)
                } else {
                    demo.frames[t + 1].state
                };
                setup
                    .world
                    .step_tick(&target.map(|_, s| ArmTarget::from(s)))
                    .unwrap();
            }
            let p = setup.world.tool_pose(ArmSide::Right).position_m;
            let e = (0..3).map(|k| (p[k] - goal[k]).powi(2)).sum::<f32>().sqrt();
            if relative {
                rel_err += e / n as f32
            } else {
                abs_err += e / n as f32
            }
        }
    }
    assert!(
        rel_err > 2.0 * abs_err,
        "relative replay {rel_err} m vs absolute {abs_err} m"
    );
    assert!(
        abs_err < 0.003,
        "absolute replay lands near the goal: {abs_err} m"
    );
}

#[test]
fn sink_errors_stop_the_collection() {
    let mut seen = 0;
    let err = collect_episodes_with(&no_images(), TaskId::PickCoin, SubtaskId::PickCoin, 3, 9, |_| {
        seen += 1;
        Err(std::io::Error::other("disk full"))
    })
    .unwrap_err();
    assert_eq!(seen, 1);
    assert!(
        matches!(err, gcda_sim::SimError::Sink { episode: 0, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("disk full"), "{err}");
    let unsupported = run_episode(TaskId::PickCoin, SubtaskId::GraspNeck, 1, &no_images()).unwrap_err();
    assert!(
        matches!(unsupported, gcda_sim::SimError::UnsupportedSubtask { .. }),
        "{unsupported}"
    );
}

/// Twelve PickCoin episodes (seed 77, no images) whose operator aims up to `aim_m` beside the
/// coin, with `uncorrected_ticks`, each with the hand's position at its goal frame.
fn coin_episodes(
    aim_m: f32,
    uncorrected_ticks: usize,
) -> Result<Vec<(gcda_sim::collect::EpisodeOutcome, [f32; 3])>, gcda_sim::SimError> {
    let mut cfg = no_images();
    cfg.task.aim_error_m = aim_m;
    cfg.uncorrected_ticks = uncorrected_ticks;
    (0..12)
        .map(|i| {
            let o = run_episode(TaskId::PickCoin, SubtaskId::PickCoin, episode_seed(77, i), &cfg)?;
            let grasp = o.episode.frames[o.episode.meta.goal_frame]
                .state
                .right
                .pose
                .position_m;
            Ok((o, grasp))
        })
        .collect()
}

/// Corrective demonstrations (`uncorrected_ticks`): the hand descends beside the coin for a few
/// reactive ticks, those frames are labelled with the operator's correction towards the coin
/// (not with the step taken), and the operator still picks the coin.
#[test]
fn uncorrected_ticks_reach_states_beside_the_coin_labelled_with_the_correction() {
    // Over 12 episodes: the mean sideways distance from the grasp (the goal frame's position: the
    // hand lifted straight up from it) over the frames less than 25 mm above that goal, which are
    // the local approach's lower part, the grasp and the lift; the frames labelled with the
    // command; and the successes.
    let run = |ticks: usize| {
        let (mut beside, mut near, mut labelled, mut ok) = (0f32, 0, 0, 0);
        let (mut towards, mut away) = (0, 0);
        for (o, grasp) in coin_episodes(0.03, ticks).unwrap() {
            ok += usize::from(o.score > 0.5);
            let frames = &o.episode.frames;
            for (t, f) in frames.iter().enumerate().take(frames.len() - 1) {
                let p = f.state.right.pose.position_m;
                let side = [grasp[0] - p[0], grasp[1] - p[1]];
                let dist = side[0].hypot(side[1]);
                if p[2] - grasp[2] < 0.025 {
                    beside += dist;
                    near += 1;
                }
                let step = gcda_types::Action::between(&f.state, &frames[t + 1].state);
                if f.action != step {
                    labelled += 1;
                    // The label moves the hand towards the grasp where it stands beside it (the
                    // operator corrects towards where the coin is now; a descent beside the
                    // coin can push it, so not every label points at the final grasp).
                    let a = f.action.right.delta_position_m;
                    if dist > 0.005 {
                        if a[0] * side[0] + a[1] * side[1] > 0.0 {
                            towards += 1;
                        } else {
                            away += 1;
                        }
                    }
                }
            }
        }
        assert!(
            towards >= 9 * away,
            "labels towards the grasp: {towards}, away: {away}"
        );
        (beside / near as f32, labelled, ok)
    };
    let (plain_beside, plain_labelled, plain_ok) = run(0);
    let (beside, labelled, ok) = run(8);
    assert_eq!(plain_labelled, 0);
    assert!(labelled >= 12, "{labelled} labelled frames");
    assert!(
        beside > plain_beside + 0.005,
        "beside the coin near the table: {beside} m against {plain_beside} m"
    );
    assert!(plain_ok >= 11 && ok >= 10, "{plain_ok}/12, {ok}/12");
}

/// The PickCoin operator's aim error: by default its global motion ends within millimetres of the
/// coin; `aim_error_m` makes it arrive centimetres beside it, and the reactive phase still
/// corrects the hand onto the coin.
#[test]
fn a_wider_aim_leaves_the_hand_beside_the_coin_and_the_expert_still_picks_it() {
    // Mean lateral distance from the grasp of the hand's first position within 5 cm of the table
    // (the aim lies 3.5-7 cm above it), and the successes, over 12 episodes.
    let spread = |aim_m: f32| {
        let (mut sum, mut ok) = (0f32, 0);
        for (o, grasp) in coin_episodes(aim_m, 0).unwrap() {
            ok += usize::from(o.score > 0.5);
            let frames = &o.episode.frames;
            let at = frames
                .iter()
                .map(|f| f.state.right.pose.position_m)
                .find(|p| p[2] <= 0.05)
                .unwrap();
            sum += (at[0] - grasp[0]).hypot(at[1] - grasp[1]);
        }
        (sum / 12.0, ok)
    };
    let (narrow, ok_narrow) = spread(0.006);
    let (wide, ok_wide) = spread(0.03);
    assert!(narrow < 0.006, "default aim: {narrow} m");
    assert!(wide > 0.010, "30 mm aim: {wide} m");
    assert!(ok_narrow >= 11 && ok_wide >= 11, "{ok_narrow}/12, {ok_wide}/12");
    // GraspNeck's operator aims the same way; its expert still grasps the neck.
    let mut cfg = no_images();
    cfg.task.aim_error_m = 0.03;
    let rate = success_rate(TaskId::Banana, SubtaskId::GraspNeck, &cfg, 12, 78);
    assert!(
        rate >= 0.8,
        "GraspNeck expert success with a 30 mm aim error: {rate}"
    );
    // An operator who aims exactly (0) is a setting, not a panic on an empty range.
    let mut cfg = no_images();
    cfg.task.aim_error_m = 0.0;
    for subtask in [SubtaskId::PickCoin, SubtaskId::GraspNeck] {
        let task = if subtask == SubtaskId::PickCoin {
            TaskId::PickCoin
        } else {
            TaskId::Banana
        };
        gcda_sim::start_world(task, subtask, 5, &cfg).unwrap();
    }
}

#[test]
fn the_operators_global_motion_ends_above_the_target_where_its_demonstration_turns_reactive() {
    let cfg = no_images();
    for i in 0..6 {
        let seed = episode_seed(31, i);
        let (world, ticks) =
            gcda_sim::world_after_expert_global(TaskId::PickCoin, SubtaskId::PickCoin, seed, &cfg).unwrap();
        let coin = gcda_sim::look_point(SubtaskId::PickCoin, &world).unwrap();
        let hand = world.state().right.pose.position_m;
        let (dx, dy, dz) = (hand[0] - coin.x, hand[1] - coin.y, hand[2] - coin.z);
        // The default aim: within 6 mm per axis, 3.5-7 cm above the object.
        assert!(dx.abs() < 0.0065 && dy.abs() < 0.0065, "seed {seed}: {dx} {dy}");
        assert!((0.03..0.075).contains(&dz), "seed {seed}: {dz} m above");
        // The same state as the demonstration of that scene at that tick.
        let demo = run_episode(TaskId::PickCoin, SubtaskId::PickCoin, seed, &cfg).unwrap();
        assert!(ticks > 0 && ticks < demo.episode.frames.len());
        assert_eq!(demo.episode.frames[ticks].state, world.state(), "seed {seed}");
    }
    // GraspBanana's operator never turns reactive: refused, naming the option.
    let e = gcda_sim::world_after_expert_global(TaskId::Banana, SubtaskId::GraspBanana, 5, &cfg)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("expert_global") && e.contains("grasp-banana"), "{e}");
}
