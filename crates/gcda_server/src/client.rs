//! The robot side of the server: stream observations, execute the decisions.
//!
//! [`run_remote`] is what a robot driver (or the simulator) runs against a `gcda serve` process. If
//! the server goes away mid-stream, the robot is told to hold and the loss is reported.

use crate::convert::{decode_command, encode_observation};
use crate::proto::{self, policy_client::PolicyClient};
use gcda_types::{CONTROL_HZ, Clock, Command, Robot};
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;

/// What a remote run did.
#[derive(Debug, Clone, PartialEq)]
pub struct RemoteRun {
    /// Every decision received, in order.
    pub decisions: Vec<proto::Decision>,
    /// Every command executed on the robot, in order.
    pub commands: Vec<Command>,
    /// Why the run stopped early (server lost, robot fault, bad decision), if it did.
    pub error: Option<String>,
}

/// Streams `robot`'s observations to the server at `endpoint` (e.g. `http://127.0.0.1:50051`) and
/// executes its decisions until the task is finished, `max_ticks` ticks have passed, or something
/// fails (then the robot is told to hold).
pub fn run_remote(
    endpoint: &str,
    token: Option<&str>,
    robot: &mut dyn Robot,
    clock: &mut dyn Clock,
    max_ticks: usize,
) -> RemoteRun {
    let mut out = RemoteRun {
        decisions: Vec::new(),
        commands: Vec::new(),
        error: None,
    };
    let rt = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            out.error = Some(format!("tokio runtime: {e}"));
            return out;
        }
    };
    let result = rt.block_on(async {
        let mut client = PolicyClient::connect(endpoint.to_string())
            .await
            .map_err(|e| format!("connect {endpoint}: {e}"))?
            .max_decoding_message_size(8 << 20)
            .max_encoding_message_size(8 << 20);
        let (tx, rx) = mpsc::channel::<proto::Observation>(2);
        let mut req = tonic::Request::new(ReceiverStream::new(rx));
        if let Some(t) = token {
            let v = format!("Bearer {t}")
                .parse()
                .map_err(|_| "token is not valid header text".to_string())?;
            req.metadata_mut().insert("authorization", v);
        }
        let period = Duration::from_secs_f32(1.0 / CONTROL_HZ);
        let mut deadline = clock.now();
        // The first observation must be queued before the call resolves.
        let first = robot.observe().map_err(|e| format!("robot observe: {e}"))?;
        tx.send(encode_observation(&first))
            .await
            .map_err(|_| "stream closed".to_string())?;
        let mut inbound = client
            .control(req)
            .await
            .map_err(|s| format!("server: {s}"))?
            .into_inner();
        for tick in 0..max_ticks {
            let decision = match inbound.message().await {
                Ok(Some(d)) => d,
                Ok(None) => return Err("server closed the stream".to_string()),
                Err(s) => return Err(format!("server lost: {s}")),
            };
            let command = decode_command(&decision)?;
            robot
                .command(&command)
                .map_err(|e| format!("robot command: {e}"))?;
            out.commands.push(command);
            let finished = decision.status == "task_finished";
            out.decisions.push(decision);
            if finished || tick + 1 == max_ticks {
                return Ok(());
            }
            deadline += period;
            clock.sleep_until(deadline);
            let obs = robot.observe().map_err(|e| format!("robot observe: {e}"))?;
            tx.send(encode_observation(&obs))
                .await
                .map_err(|_| "server closed the stream".to_string())?;
        }
        Ok(())
    });
    if let Err(e) = result {
        tracing::warn!(error = %e, "remote run stopped: robot told to hold");
        let hold = robot.command(&Command::Hold);
        out.commands.push(Command::Hold);
        out.error = Some(match hold {
            Ok(()) => format!("{e}; robot told to hold"),
            Err(h) => format!("{e}; hold also failed: {h}"),
        });
    }
    out
}
