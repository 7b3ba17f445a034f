//! The server's guards against hostile or careless clients: weak tokens are refused at start-up, a
//! good token is required on every call, the number of concurrent `Control` streams is bounded, and
//! client text repeated in an error is cut short.

// Helpers outside #[test] functions unwrap too: this file is test code throughout.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use gcda_runtime::testing::{PointRobot, Seen};
use gcda_runtime::{PolicyError, PolicyProvider};
use gcda_server::proto::{self, policy_client::PolicyClient};
use gcda_server::{ServeError, ServerConfig, serve, serve_with_listener};
use gcda_types::SubtaskId;
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;

const GOOD_TOKEN: &str = "0123456789abcdef"; // exactly the minimum, 16 characters

mod common;

use common::{first_error, observation};

fn config() -> ServerConfig {
    common::config(&[SubtaskId::GraspNeck])
}

/// A server on a free loopback port in its own runtime; dropping the runtime kills it.
fn start(config: ServerConfig, seen: Seen) -> (tokio::runtime::Runtime, SocketAddr) {
    common::start(config, seen, Duration::ZERO)
}

fn unused_factory() -> Result<Box<dyn PolicyProvider + Send>, PolicyError> {
    Err(PolicyError::new("x", "unused"))
}

/// Opens a `Control` stream sending `obs`, retrying while the server still counts a slot that is
/// being freed (it notices a closed or ended stream shortly after); panics with `why` after 20 s.
async fn control_once_a_slot_frees(
    client: &mut PolicyClient<tonic::transport::Channel>,
    obs: &proto::Observation,
    why: &str,
) -> tonic::Streaming<proto::Decision> {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        match client.control(tokio_stream::iter(vec![obs.clone()])).await {
            Ok(r) => return r.into_inner(),
            Err(e) if e.code() == tonic::Code::ResourceExhausted && Instant::now() < deadline => {
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
            Err(e) => panic!("{why}: {e}"),
        }
    }
}

fn with_auth<T>(msg: T, value: &str) -> tonic::Request<T> {
    let mut req = tonic::Request::new(msg);
    req.metadata_mut().insert("authorization", value.parse().unwrap());
    req
}

#[test]
fn weak_tokens_are_refused_at_start_up_without_being_echoed() {
    let weak = [
        "",
        "   ",
        "0123456789abcde",         // 15 characters
        "0123456789 abcdef-ghijk", // long enough, but with a space
        "0123456789abcdef\t",      // a tab
        "0123456789abcdéfgh",      // not ASCII
    ];
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        for token in weak {
            let mut cfg = config();
            cfg.token = Some(token.into());
            // On loopback too: a configured token is always checked. A server that wrongly starts
            // would serve forever; the timeout turns that into a failure.
            for addr in ["127.0.0.1:0", "0.0.0.0:0"] {
                let addr: SocketAddr = addr.parse().unwrap();
                let res = tokio::time::timeout(
                    Duration::from_secs(10),
                    serve(addr, cfg.clone(), unused_factory, std::future::pending()),
                )
                .await
                .unwrap_or_else(|_| panic!("serve started with the weak token {token:?} on {addr}"));
                let err = res.unwrap_err();
                assert!(matches!(err, ServeError::WeakToken { .. }), "{token:?}: {err}");
                let msg = err.to_string();
                assert!(msg.contains("at least 16"), "{msg}");
                if token.trim().len() > 3 {
                    assert!(!msg.contains(token), "the token is echoed: {msg}");
                }
            }
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
            let res = tokio::time::timeout(
                Duration::from_secs(10),
                serve_with_listener(listener, cfg.clone(), unused_factory, std::future::pending()),
            )
            .await
            .unwrap_or_else(|_| panic!("serve_with_listener started with the weak token {token:?}"));
            assert!(
                matches!(res, Err(ServeError::WeakToken { .. })),
                "{token:?}: {res:?}"
            );
        }
        // max_streams = 0 could never serve a stream.
        let mut cfg = config();
        cfg.max_streams = 0;
        let addr: SocketAddr = "127.0.0.1:0".parse().unwrap();
        let err = serve(addr, cfg, unused_factory, std::future::pending())
            .await
            .unwrap_err();
        assert!(matches!(err, ServeError::NoStreams), "{err}");
        // serve_with_listener on an open address needs a token, like serve.
        let listener = tokio::net::TcpListener::bind("0.0.0.0:0").await.unwrap();
        let err = serve_with_listener(listener, config(), unused_factory, std::future::pending())
            .await
            .unwrap_err();
        assert!(matches!(err, ServeError::NotLoopback { .. }), "{err}");
    });
}

#[test]
fn a_good_token_is_required_on_every_call() {
    let mut robot = PointRobot::new(0.0);
    let mut cfg = config();
    cfg.token = Some(GOOD_TOKEN.into());
    let (rt, addr) = start(cfg, robot.seen.clone());
    let obs = observation(&mut robot);
    rt.block_on(async {
        let mut client = PolicyClient::connect(format!("http://{addr}")).await.unwrap();
        let wrong = [
            None,
            Some("Bearer ".to_string()),
            Some("Bearer".to_string()),
            Some("Bearer 0123456789abcdeF".to_string()),
            Some(format!("Bearer {GOOD_TOKEN}x")),
            Some(format!("Bearer {}", &GOOD_TOKEN[..15])),
            Some(GOOD_TOKEN.to_string()),
        ];
        for auth in &wrong {
            let req = match auth {
                Some(a) => with_auth(proto::InfoRequest {}, a),
                None => tonic::Request::new(proto::InfoRequest {}),
            };
            let err = client.info(req).await.unwrap_err();
            assert_eq!(err.code(), tonic::Code::Unauthenticated, "info with {auth:?}");
            let stream = tokio_stream::iter(vec![obs.clone()]);
            let req = match auth {
                Some(a) => with_auth(stream, a),
                None => tonic::Request::new(stream),
            };
            let err = client.control(req).await.unwrap_err();
            assert_eq!(err.code(), tonic::Code::Unauthenticated, "control with {auth:?}");
        }
        let bearer = format!("Bearer {GOOD_TOKEN}");
        let info = client
            .info(with_auth(proto::InfoRequest {}, &bearer))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(info.subtasks, vec!["grasp-neck"]);
        let mut stream = client
            .control(with_auth(tokio_stream::iter(vec![obs]), &bearer))
            .await
            .unwrap()
            .into_inner();
        let d = stream.message().await.unwrap().unwrap();
        assert_eq!(d.subtask, "grasp-neck");
    });
}

#[test]
fn streams_over_the_limit_are_refused_until_one_ends() {
    let mut robot = PointRobot::new(0.0);
    let mut cfg = config();
    cfg.max_streams = 1;
    let (rt, addr) = start(cfg, robot.seen.clone());
    let obs = observation(&mut robot);
    rt.block_on(async {
        let url = format!("http://{addr}");
        // The first stream: open, and answered once, so the server is certainly running it.
        let mut first = PolicyClient::connect(url.clone()).await.unwrap();
        let (tx, rx) = mpsc::channel(4);
        tx.send(obs.clone()).await.unwrap();
        let mut replies = first.control(ReceiverStream::new(rx)).await.unwrap().into_inner();
        assert_eq!(replies.message().await.unwrap().unwrap().subtask, "grasp-neck");

        // A second one, from another connection and from the same one: refused, and cheaply.
        let mut second = PolicyClient::connect(url.clone()).await.unwrap();
        for client in [&mut second, &mut first] {
            let err = client
                .control(tokio_stream::iter(vec![obs.clone()]))
                .await
                .unwrap_err();
            assert_eq!(err.code(), tonic::Code::ResourceExhausted, "{err}");
            assert!(err.message().contains("limit of 1 "), "{}", err.message());
        }
        // Info still answers.
        assert!(second.info(proto::InfoRequest {}).await.is_ok());

        // The first stream still works; then the client closes it.
        tx.send(obs.clone()).await.unwrap();
        assert!(replies.message().await.unwrap().is_some());
        drop(tx);
        assert!(replies.message().await.unwrap().is_none());
        drop(replies);

        // Its slot comes free: a new stream is accepted (the server notices the close shortly).
        let mut replies = control_once_a_slot_frees(&mut second, &obs, "the freed slot was not reused").await;
        assert_eq!(replies.message().await.unwrap().unwrap().subtask, "grasp-neck");
    });
}

#[test]
fn long_client_text_is_not_echoed_in_full() {
    let mut robot = PointRobot::new(0.0);
    let (rt, addr) = start(config(), robot.seen.clone());
    let obs = proto::Observation {
        subtask_override: "a".repeat(10_000),
        ..observation(&mut robot)
    };
    rt.block_on(async {
        let err = first_error(addr, obs).await;
        assert_eq!(err.code(), tonic::Code::InvalidArgument, "{err}");
        let msg = err.message();
        assert!(msg.len() < 200, "{} bytes: {msg}", msg.len());
        assert!(msg.contains("subtask_override"), "{msg}");
        assert!(msg.contains("…\" (10000 bytes)"), "{msg}");
    });
}

/// A stream that stops sending is ended with `DEADLINE_EXCEEDED` after the idle timeout, and its
/// slot serves the next client.
#[test]
fn a_silent_stream_is_ended_and_its_slot_freed() {
    let mut robot = PointRobot::new(0.0);
    let mut cfg = config();
    cfg.max_streams = 1;
    cfg.stream_idle_timeout = Duration::from_millis(300);
    let (rt, addr) = start(cfg, robot.seen.clone());
    let obs = observation(&mut robot);
    rt.block_on(async {
        let url = format!("http://{addr}");
        let mut client = PolicyClient::connect(url.clone()).await.unwrap();
        // One observation, then silence with the stream (and the connection) kept open.
        let (tx, rx) = mpsc::channel(4);
        tx.send(obs.clone()).await.unwrap();
        let mut replies = client
            .control(ReceiverStream::new(rx))
            .await
            .unwrap()
            .into_inner();
        assert!(replies.message().await.unwrap().is_some());
        let started = Instant::now();
        let err = replies.message().await.unwrap_err();
        assert_eq!(err.code(), tonic::Code::DeadlineExceeded, "{err}");
        assert!(err.message().contains("stream_idle_timeout"), "{}", err.message());
        assert!(
            started.elapsed() >= Duration::from_millis(250),
            "{:?}",
            started.elapsed()
        );
        // The slot is free again (the sender is still held open).
        let mut other = PolicyClient::connect(url).await.unwrap();
        let mut replies =
            control_once_a_slot_frees(&mut other, &obs, "the idle stream's slot was not freed").await;
        assert!(replies.message().await.unwrap().is_some());
        drop(tx);
    });
}
