//! The policy server end to end on loopback: identical actions in process and through gRPC,
//! malformed input gets a gRPC status, a token is enforced, and a server killed mid-stream leaves
//! the robot held with the loss reported.

// Helpers outside #[test] functions unwrap too: this file is test code throughout.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use gcda_runtime::testing::PointRobot;
use gcda_runtime::{ControllerConfig, PolicyError, PolicyProvider, PushConfig, TaskController, run_task};
use gcda_server::proto::{self, policy_client::PolicyClient};
use gcda_server::{ServeError, ServerConfig, run_remote, serve};
use gcda_types::{Command, ManualClock, SubtaskId, VisionPreset};
use std::net::SocketAddr;
use std::time::Duration;

mod common;

use common::{Provider, first_error, observation, start, start_reporting};

const SUBTASKS: [SubtaskId; 3] = [SubtaskId::GraspNeck, SubtaskId::Push, SubtaskId::PeelNeck];

fn config() -> ServerConfig {
    common::config(&SUBTASKS)
}

#[test]
fn remote_and_in_process_actions_are_identical() {
    // In process.
    let mut robot = PointRobot::new(-0.2);
    let mut provider = Provider::new(&robot.seen);
    let mut ctl = TaskController::with_subtasks(
        SUBTASKS.to_vec(),
        ControllerConfig::for_preset(VisionPreset::SIM),
        PushConfig::default(),
    );
    let local = run_task(
        &mut robot,
        &mut ManualClock::default(),
        &mut ctl,
        &mut provider,
        &mut |_| {},
    );
    assert_eq!(local.results.len(), 3);
    let local_cmds: Vec<Command> = local.ticks.iter().map(|t| t.command.clone()).collect();

    // Through the server.
    let mut robot2 = PointRobot::new(-0.2);
    let (_rt, addr) = start(config(), robot2.seen.clone(), Duration::ZERO);
    let remote = run_remote(
        &format!("http://{addr}"),
        None,
        &mut robot2,
        &mut ManualClock::default(),
        1000,
    );
    assert_eq!(remote.error, None);
    assert_eq!(remote.commands, local_cmds);
    assert_eq!(robot2.state, robot.state);
    assert_eq!(remote.decisions.last().unwrap().status, "task_finished");
    assert!(
        remote
            .decisions
            .iter()
            .any(|d| d.plan_len > 0 && d.plan.len() == 20 * d.plan_len as usize)
    );
    assert!(remote.decisions.iter().all(|d| d.decide_ms >= 0.0));
}

#[test]
fn malformed_observations_get_a_status_not_a_crash() {
    let mut robot = PointRobot::new(0.0);
    let (rt, addr) = start(config(), robot.seen.clone(), Duration::ZERO);
    let good = observation(&mut robot);
    let cases: Vec<(proto::Observation, &str)> = vec![
        (
            proto::Observation {
                state: vec![0.0; 19],
                ..good.clone()
            },
            "observation.state",
        ),
        (
            proto::Observation {
                force_torque: vec![],
                ..good.clone()
            },
            "observation.force_torque",
        ),
        (
            proto::Observation {
                left: None,
                ..good.clone()
            },
            "observation.left",
        ),
        (
            proto::Observation {
                right: Some(proto::Image {
                    width: 10,
                    height: 10,
                    rgb: vec![0; 300],
                }),
                ..good.clone()
            },
            "observation.right",
        ),
        (
            proto::Observation {
                subtask_override: "peel-banana".into(),
                ..good.clone()
            },
            "subtask_override",
        ),
    ];
    rt.block_on(async {
        for (obs, field) in cases {
            let err = first_error(addr, obs).await;
            assert_eq!(err.code(), tonic::Code::InvalidArgument, "{field}: {err}");
            assert!(err.message().contains(field), "{field}: {}", err.message());
        }
        // NaN in the measured state: a hold, with the event reported, and the stream goes on.
        let mut nan = good.clone();
        nan.state[3] = f32::NAN;
        let mut client = PolicyClient::connect(format!("http://{addr}")).await.unwrap();
        let mut stream = client
            .control(tokio_stream::iter(vec![nan, good.clone()]))
            .await
            .unwrap()
            .into_inner();
        let d = stream.message().await.unwrap().unwrap();
        assert_eq!(d.kind, proto::CommandKind::Hold as i32);
        assert!(d.safety_events[0].contains("non_finite"), "{:?}", d.safety_events);
        let d2 = stream.message().await.unwrap().unwrap();
        assert_eq!(d2.subtask, "grasp-neck");
        // Oversized message: tonic's decode limit answers, the server lives on.
        let mut big = good.clone();
        big.left.as_mut().unwrap().rgb = vec![0; 9 << 20];
        let mut client = PolicyClient::connect(format!("http://{addr}")).await.unwrap();
        let res = client.control(tokio_stream::iter(vec![big])).await;
        let code = match res {
            Err(s) => s.code(),
            Ok(r) => r.into_inner().message().await.unwrap_err().code(),
        };
        assert_eq!(
            code,
            tonic::Code::OutOfRange,
            "tonic answers an over-limit message with OUT_OF_RANGE"
        );
        let info = client.info(proto::InfoRequest {}).await.unwrap().into_inner();
        assert_eq!(info.subtasks, vec!["grasp-neck", "push", "peel-neck"]);
    });
}

#[test]
fn token_is_enforced_and_open_addresses_need_one() {
    let robot = PointRobot::new(0.0);
    let mut cfg = config();
    cfg.token = Some("s3cret-s3cret-s3cret".into());
    let (rt, addr) = start(cfg, robot.seen.clone(), Duration::ZERO);
    rt.block_on(async {
        let mut client = PolicyClient::connect(format!("http://{addr}")).await.unwrap();
        let err = client.info(proto::InfoRequest {}).await.unwrap_err();
        assert_eq!(err.code(), tonic::Code::Unauthenticated);
        let mut req = tonic::Request::new(proto::InfoRequest {});
        req.metadata_mut()
            .insert("authorization", "Bearer s3cret-s3cret-s3cret".parse().unwrap());
        assert!(client.info(req).await.is_ok());
        let open: SocketAddr = "0.0.0.0:0".parse().unwrap();
        let factory = || -> Result<Box<dyn PolicyProvider + Send>, PolicyError> {
            Err(PolicyError::new("x", "unused"))
        };
        let err = serve(open, config(), factory, std::future::ready(()))
            .await
            .unwrap_err();
        assert!(matches!(err, ServeError::NotLoopback { .. }), "{err}");
    });
}

#[test]
fn server_killed_mid_stream_leaves_the_robot_holding() {
    let mut robot = PointRobot::new(-0.2);
    let mut cfg = config();
    cfg.controller.max_steps = 1_000_000;
    cfg.subtasks = vec![SubtaskId::GraspNeck];
    let (tx, rx) = std::sync::mpsc::channel();
    let (rt, addr) = start_reporting(cfg, robot.seen.clone(), Duration::from_millis(5), Some(tx));
    // Kill the server after its 5th decision: the subtask needs about 20 ticks, so the run can only
    // end because the server dies (no timing race with a loaded machine).
    let killer = std::thread::spawn(move || {
        while rx.recv().is_ok_and(|n| n < 5) {}
        rt.shutdown_background();
    });
    let remote = run_remote(
        &format!("http://{addr}"),
        None,
        &mut robot,
        &mut ManualClock::default(),
        100_000,
    );
    killer.join().unwrap();
    let err = remote.error.expect("the run must report the lost server");
    assert!(err.contains("robot told to hold"), "{err}");
    assert!(remote.decisions.len() > 3, "{}", remote.decisions.len());
    assert_eq!(robot.commands.last(), Some(&Command::Hold));
}
