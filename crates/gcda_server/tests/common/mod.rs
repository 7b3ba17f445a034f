//! The harness the server's integration tests share: a scripted provider, a server on a free
//! loopback port, an observation of a point robot, and the status a one-observation stream ends in.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use gcda_runtime::testing::{PointRobot, Scripted, Seen};
use gcda_runtime::{ControllerConfig, PolicyError, PolicyProvider, SubtaskPolicy};
use gcda_server::proto::{self, policy_client::PolicyClient};
use gcda_server::{ServerConfig, serve_with_listener};
use gcda_types::{SubtaskId, VisionPreset};
use std::net::SocketAddr;
use std::time::Duration;

/// Scripted policies for GraspNeck (global first) and PeelNeck (local first); every other subtask
/// has no model.
pub struct Provider {
    pub grasp: Scripted,
    pub peel: Scripted,
    pub delay: Duration,
    /// Told the running count of policy calls (the kill test waits on it).
    pub calls: Option<std::sync::mpsc::Sender<usize>>,
    pub n_calls: usize,
}

impl Provider {
    pub fn new(seen: &Seen) -> Self {
        let mut peel = Scripted::new(0.0, seen);
        peel.local_first = true;
        Self {
            grasp: Scripted::new(0.1, seen),
            peel,
            delay: Duration::ZERO,
            calls: None,
            n_calls: 0,
        }
    }
}

impl PolicyProvider for Provider {
    fn policy(&mut self, subtask: SubtaskId) -> Result<&mut dyn SubtaskPolicy, PolicyError> {
        std::thread::sleep(self.delay);
        self.n_calls += 1;
        if let Some(tx) = &self.calls {
            let _ = tx.send(self.n_calls);
        }
        match subtask {
            SubtaskId::GraspNeck => Ok(&mut self.grasp),
            SubtaskId::PeelNeck => Ok(&mut self.peel),
            other => Err(PolicyError::new("provider", format!("no model for {other}"))),
        }
    }
}

/// The banana task's server config over `subtasks`.
pub fn config(subtasks: &[SubtaskId]) -> ServerConfig {
    ServerConfig::new(
        "banana",
        subtasks.to_vec(),
        ControllerConfig::for_preset(VisionPreset::SIM),
    )
}

/// A server on a free loopback port in its own runtime; dropping the runtime kills it.
pub fn start(config: ServerConfig, seen: Seen, delay: Duration) -> (tokio::runtime::Runtime, SocketAddr) {
    start_reporting(config, seen, delay, None)
}

/// As [`start`], with every policy call's running count sent to `calls`.
pub fn start_reporting(
    config: ServerConfig,
    seen: Seen,
    delay: Duration,
    calls: Option<std::sync::mpsc::Sender<usize>>,
) -> (tokio::runtime::Runtime, SocketAddr) {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let listener = rt.block_on(tokio::net::TcpListener::bind("127.0.0.1:0")).unwrap();
    let addr = listener.local_addr().unwrap();
    let calls = std::sync::Mutex::new(calls);
    let factory = move || -> Result<Box<dyn PolicyProvider + Send>, PolicyError> {
        let mut p = Provider::new(&seen);
        p.delay = delay;
        p.calls = calls.lock().unwrap().clone();
        Ok(Box::new(p))
    };
    rt.spawn(async move {
        let res = serve_with_listener(listener, config, factory, std::future::pending()).await;
        panic!("the server stopped: {res:?}");
    });
    (rt, addr)
}

/// The robot's current observation as the wire message.
pub fn observation(robot: &mut PointRobot) -> proto::Observation {
    use gcda_types::Robot;
    gcda_server::convert::encode_observation(&robot.observe().unwrap())
}

/// Opens a `Control` stream to `addr` with `obs` as its only message and returns the error status
/// its first reply is (panics if the server answers with a decision instead).
pub async fn first_error(addr: SocketAddr, obs: proto::Observation) -> tonic::Status {
    let mut client = PolicyClient::connect(format!("http://{addr}")).await.unwrap();
    let mut stream = client
        .control(tokio_stream::iter(vec![obs]))
        .await
        .unwrap()
        .into_inner();
    stream.message().await.unwrap_err()
}
