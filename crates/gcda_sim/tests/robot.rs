//! The simulator behind the `Robot` trait, the wrist F/T sensor and the renderer's presets.

use gcda_sim::SimRobot;
use gcda_sim::collect::CollectConfig;
use gcda_sim::render::{RenderOptions, render_fovea, render_global};
use gcda_sim::tasks;
use gcda_sim::world::ArmTarget;
use gcda_types::{
    Action, ArmAction, ArmSide, Bimanual, Command, Robot, RobotError, SubtaskId, TaskId, VisionPreset,
};

#[test]
fn sim_robot_observes_and_moves() {
    let cfg = CollectConfig::new(VisionPreset::SIM);
    let setup = tasks::setup(TaskId::PickCoin, SubtaskId::PickCoin, 1, &cfg.task).unwrap();
    let mut robot = SimRobot::new(setup.world);
    let obs = robot.observe().unwrap();
    assert_eq!(
        (obs.raw_images.left.width, obs.raw_images.left.height),
        (512, 288)
    );
    assert!(!obs.raw_images.right.is_all_zero());
    let mut a = Action::between(&obs.state, &obs.state);
    a.right = ArmAction {
        delta_position_m: [0.0, 0.0, 0.03],
        ..a.right
    };
    robot.command(&Command::Delta(a)).unwrap();
    let after = robot.observe().unwrap();
    let dz = after.state.right.pose.position_m[2] - obs.state.right.pose.position_m[2];
    assert!((dz - 0.03).abs() < 0.004, "moved {dz}");
    assert!(after.timestamp_secs > obs.timestamp_secs);
    // An absolute target out of reach is reported as Unreachable for that arm.
    let mut far = after.state;
    far.left.pose.position_m = [-1.5, 0.8, 0.2];
    let err = robot.command(&Command::PoseTarget(far)).unwrap_err();
    assert!(
        matches!(err, RobotError::Unreachable { arm: "left", .. }),
        "{err}"
    );
    robot.command(&Command::Hold).unwrap();
}

/// A target that turns the wrist by 1.5 rad in one tick (the UR5 turns 0.63 rad per 5 Hz tick)
/// is refused: nothing moves, the robot reports it like an unreachable pose, and the same turn
/// over four ticks is carried out.
#[test]
fn a_joint_step_faster_than_the_ur5_is_refused() {
    let cfg = CollectConfig::new(VisionPreset::SIM);
    let setup = tasks::setup(TaskId::PickCoin, SubtaskId::PickCoin, 3, &cfg.task).unwrap();
    let mut robot = SimRobot::new(setup.world);
    let s0 = robot.observe().unwrap().state;
    let q0 = robot.world.joints(ArmSide::Right);
    let turned = |turn: f32| {
        let mut s = s0;
        s.right.pose.euler_rad[2] += turn;
        s
    };
    let err = robot.command(&Command::PoseTarget(turned(1.5))).unwrap_err();
    assert!(
        matches!(&err, RobotError::Unreachable { arm: "right", reason } if reason.contains("joint speed")),
        "{err}"
    );
    assert_eq!(
        robot.world.joints(ArmSide::Right),
        q0,
        "the refused tick moved the arm"
    );
    for k in 1..=4 {
        robot
            .command(&Command::PoseTarget(turned(1.5 * k as f32 / 4.0)))
            .unwrap();
    }
    let yaw = robot.observe().unwrap().state.right.pose.euler_rad[2];
    let d = (yaw - s0.right.pose.euler_rad[2] - 1.5).rem_euclid(std::f32::consts::TAU);
    assert!(d.min(std::f32::consts::TAU - d) < 0.02, "turned to {yaw}");
}

#[test]
fn wrist_senses_pressing_on_the_table() {
    let cfg = CollectConfig::new(VisionPreset::SIM);
    let mut setup = tasks::setup(TaskId::PickCoin, SubtaskId::PickCoin, 2, &cfg.task).unwrap();
    let w = &mut setup.world;
    let s = w.state();
    let mut t = Bimanual::new(ArmTarget::from(s.left), ArmTarget::from(s.right));
    t.right.pose.position_m = [0.2, 0.05, 0.05];
    w.step_tick(&t).unwrap();
    w.step_tick(&t).unwrap();
    let free = w.force_torque().force_n;
    let free_n = free.iter().map(|f| f * f).sum::<f32>().sqrt();
    assert!(free_n < 1.0, "free hand reads {free:?}");
    t.right.pose.position_m[2] = -0.004;
    w.step_tick(&t).unwrap();
    w.step_tick(&t).unwrap();
    let press = w.force_torque().force_n;
    let press_n = press.iter().map(|f| f * f).sum::<f32>().sqrt();
    assert!(
        press_n > 1.0 + free_n,
        "pressing 4 mm into the table reads {press:?} (free {free:?})"
    );
    assert_eq!(w.state().get(ArmSide::Right).gripper, 0.0);
}

#[test]
fn presets_render_their_resolutions() {
    for preset in [VisionPreset::SIM, VisionPreset::PAPER] {
        let cfg = CollectConfig::new(preset);
        let setup = tasks::setup(TaskId::Banana, SubtaskId::GraspNeck, 3, &cfg.task).unwrap();
        let w = &setup.world;
        let opts = RenderOptions::default();
        let g = render_global(&w.physics, &w.rig, &preset, &opts);
        assert_eq!(
            (g.left.width, g.left.height),
            (preset.global.width, preset.global.height)
        );
        let banana = w.scene.banana.as_ref().unwrap();
        let (tip, _) = banana.neck_in_world(&w.physics).unwrap();
        let gaze = w.rig.project_gaze(tip).unwrap();
        let f = render_fovea(&w.physics, &w.rig, &preset, &gaze, &opts);
        assert_eq!(
            (f.right.width, f.right.height),
            (preset.fovea.width, preset.fovea.height)
        );
        // The neck is in the middle of the fovea: a yellow-ish banana pixel or the neck's brown,
        // not the table cloth, sits near the centre of the left window.
        let (cx, cy) = (preset.fovea.width / 2, preset.fovea.height / 2);
        let centre = f.left.pixel(cx, cy).unwrap();
        let table = g.left.pixel(2, g.left.height - 2).unwrap();
        assert_ne!(centre, table, "{}: fovea centre shows the table", preset.name);
    }
}
