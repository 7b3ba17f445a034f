//! The consecutive banana run (`gcda_sim::tasks::consecutive`): every subtask in one world, each
//! from the state the previous one left, the world's model changed only at the hand-overs.

use gcda_sim::World;
use gcda_sim::peel::StripId;
use gcda_sim::tasks::TaskConfig;
use gcda_sim::tasks::consecutive::{self, HandOver, run_experts};
use gcda_types::{ArmSide, SubtaskId, TaskId};
use rapier3d::prelude::*;
use std::collections::HashMap;

/// Seeds of the consecutive runs below (the run's trial `i` uses `episode_seed(4242, i)`).
fn seed(i: usize) -> u64 {
    gcda_sim::collect::episode_seed(4242, i)
}

fn banana_pose(world: &World) -> Pose {
    match world
        .scene
        .banana
        .as_ref()
        .and_then(|b| world.physics.bodies.get(b.body))
    {
        Some(body) => *body.position(),
        None => panic!("no banana"),
    }
}

/// The banana's pose in the left hand.
fn in_hand(world: &World) -> Pose {
    match world.physics.bodies.get(world.hand_body(ArmSide::Left)) {
        Some(hand) => hand.position().inverse() * banana_pose(world),
        None => panic!("no left hand"),
    }
}

#[test]
fn the_experts_peel_a_whole_banana_in_one_world() {
    let cfg = TaskConfig::default();
    let out = run_experts(seed(0), &cfg, |_, _| {}).unwrap();
    let ran: Vec<SubtaskId> = out.iter().map(|o| o.subtask).collect();
    assert_eq!(ran, TaskId::Banana.spec().subtasks.to_vec());
    let by = |s: SubtaskId| out.iter().find(|o| o.subtask == s).unwrap();
    assert_eq!(by(SubtaskId::PickUp).hand_over, HandOver::GripLocked);
    assert_eq!(by(SubtaskId::GraspNeck).hand_over, HandOver::GripLoosened);
    assert_eq!(by(SubtaskId::Push).hand_over, HandOver::PeelModelAttached);
    assert_eq!(by(SubtaskId::PeelNeck).hand_over, HandOver::FlapsOpened);
    assert_eq!(by(SubtaskId::Push).score, None);
    for o in out.iter().filter(|o| o.subtask != SubtaskId::Push) {
        assert_eq!(o.score, Some(1.0), "{:?}", o);
        assert!(o.ticks > 0 && o.ticks < cfg.max_ticks, "{:?}", o);
    }
    // Scored as the paper does: everything executed, everything succeeded.
    let trial: Vec<(SubtaskId, f32)> = out.iter().filter_map(|o| Some((o.subtask, o.score?))).collect();
    assert_eq!(
        gcda_types::consecutive::total_successes(TaskId::Banana, &[trial]),
        1
    );
}

#[test]
fn hand_overs_change_the_model_but_never_move_the_robot_or_the_banana() {
    let cfg = TaskConfig::default();
    let s = seed(0);
    let setup = consecutive::start(s, &cfg).unwrap();
    let (mut world, mut expert) = (setup.world, setup.expert);
    let mut loosened: Option<Pose> = None;
    for (i, &sub) in consecutive::subtasks().iter().enumerate() {
        if sub == SubtaskId::ReachRight {
            break;
        }
        if i > 0 {
            expert = consecutive::expert_for(&world, sub, s).unwrap();
        }
        for _ in 0..cfg.max_ticks {
            let cmd = expert.step(&world);
            if cmd.done {
                break;
            }
            world.step_tick(&cmd.targets).unwrap();
        }
        let (state, banana, hand) = (world.state(), banana_pose(&world), in_hand(&world));
        if sub == SubtaskId::Push {
            // Push* turned the banana in the loosened grip, the neck still in the right hand.
            let turned = hand.rotation.angle_between(loosened.unwrap().rotation);
            assert!(
                turned > 0.03,
                "the push turned the banana {turned} rad in the grip"
            );
            assert_eq!(
                gcda_sim::score(SubtaskId::GraspNeck, &world),
                1.0,
                "the neck slipped"
            );
        }
        let strips = world.scene.strips.len();
        let change = consecutive::hand_over(&mut world, sub, s, &cfg);
        assert_eq!(world.state(), state, "{sub:?}: {change:?} moved the robot");
        assert_eq!(
            banana_pose(&world),
            banana,
            "{sub:?}: {change:?} moved the banana"
        );
        match change {
            HandOver::PeelModelAttached => {
                assert_eq!((strips, world.scene.strips.len()), (0, 3));
                let neck = world.scene.banana.as_ref().unwrap().neck_hinge.as_ref();
                assert!(neck.is_some_and(|h| !h.opened));
                // The right strip faces the camera, the left one away.
                let camera = Vector::from_array(world.config.layout.camera.center_m);
                let facing = |id| {
                    let st = world.scene.strip(id).unwrap();
                    let rest = st.rest_pose_in_world(&world.physics, 2).unwrap();
                    (rest.rotation * Vector::Y).dot((camera - rest.translation).normalize())
                };
                assert!(facing(StripId::Right) > 0.3, "{}", facing(StripId::Right));
                assert!(facing(StripId::Left) < 0.0, "{}", facing(StripId::Left));
            }
            HandOver::FlapsOpened => {
                for id in [StripId::Right, StripId::Left] {
                    let st = world.scene.strip(id).unwrap();
                    assert!(st.segments[0].base.is_none() && st.segments[0].link.is_some());
                    assert!(!st.changed(), "opening the flap is not a tear");
                }
            }
            HandOver::GripLoosened => loosened = Some(hand),
            _ => {}
        }
    }
}

#[test]
fn a_banana_the_left_hand_does_not_hold_is_not_locked_into_it() {
    let cfg = TaskConfig::default();
    // GraspBanana's start: the banana lies on the table, the left hand open above it.
    let mut world = consecutive::start(seed(1), &cfg).unwrap().world;
    let before = banana_pose(&world);
    assert_eq!(
        consecutive::hand_over(&mut world, SubtaskId::PickUp, seed(1), &cfg),
        HandOver::BananaNotHeld
    );
    let b = world.scene.banana.as_ref().unwrap().body;
    let hand = world.hand_body(ArmSide::Left);
    assert_eq!(world.physics.impulse_joints.joints_between(hand, b).count(), 0);
    // Nothing holds it: it stays on the table.
    let hold = gcda_types::Bimanual::new(
        gcda_sim::ArmTarget::from(world.state().left),
        gcda_sim::ArmTarget::from(world.state().right),
    );
    world.step_tick(&hold).unwrap();
    assert!((banana_pose(&world).translation - before.translation).length() < 0.005);
}

/// The figure in the crate README: the experts' consecutive runs over `GCDA_CONSECUTIVE_N` (50)
/// seeds, scored as the paper's Fig. 13 (Independent / Dependent) with the banana's state where
/// each subtask ended. `cargo test --release --workspace --test consecutive -- --ignored --nocapture`
#[test]
#[ignore]
fn consecutive_expert_figure() {
    let cfg = TaskConfig::default();
    let n: usize = std::env::var("GCDA_CONSECUTIVE_N")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(50);
    let t0 = std::time::Instant::now();
    let mut trials = Vec::new();
    let mut refused = 0;
    for i in 0..n {
        let mut last = HashMap::new();
        let out = run_experts(seed(i), &cfg, |sub, w| {
            if let Some(b) = w.scene.banana.as_ref() {
                last.insert(sub, (b.neck_broken, b.pulp_broken, b.max_pulp_force_n));
            }
        })
        .unwrap();
        let line: Vec<String> = out
            .iter()
            .map(|o| {
                let (neck, pulp, _) = last.get(&o.subtask).copied().unwrap_or_default();
                let flags = format!(
                    "{}{}",
                    if neck { " neck-broken" } else { "" },
                    if pulp { " pulp-broken" } else { "" }
                );
                format!(
                    "{} {:?} {}t{flags}",
                    o.subtask.name(),
                    o.score.unwrap_or(f32::NAN),
                    o.ticks
                )
            })
            .collect();
        println!("trial {i} (seed {}): {}", seed(i), line.join(", "));
        refused += out.iter().map(|o| o.refused_ticks).sum::<usize>();
        trials.push(
            out.iter()
                .filter_map(|o| Some((o.subtask, o.score?)))
                .collect::<Vec<_>>(),
        );
    }
    println!(
        "\n{}",
        gcda_types::consecutive::markdown_table(TaskId::Banana, &trials)
    );
    println!(
        "{n} consecutive runs in {:.1} s, {refused} refused ticks",
        t0.elapsed().as_secs_f32()
    );
}
