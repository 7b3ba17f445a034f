//! The `Policy` service: one [`TaskController`] per `Control` stream.

use crate::convert::{Decoded, decode_observation, encode_decision, hold_decision};
use crate::proto::{self, policy_server};
use gcda_runtime::{ControllerConfig, PolicyError, PolicyProvider, PushConfig, TaskController};
use gcda_types::SubtaskId;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Instant;
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::{ReceiverStream, TcpListenerStream};
use tonic::{Request, Response, Status, Streaming};

/// Builds the networks for one stream (each stream is an independent task run).
pub trait ProviderFactory: Send + Sync + 'static {
    /// A fresh provider.
    fn make(&self) -> Result<Box<dyn PolicyProvider + Send>, PolicyError>;
}

impl<F> ProviderFactory for F
where
    F: Fn() -> Result<Box<dyn PolicyProvider + Send>, PolicyError> + Send + Sync + 'static,
{
    fn make(&self) -> Result<Box<dyn PolicyProvider + Send>, PolicyError> {
        self()
    }
}

/// What the server runs and how it guards itself.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Task name reported by `Info`.
    pub task: String,
    /// The subtasks each stream runs, in order.
    pub subtasks: Vec<SubtaskId>,
    /// Controller settings (vision preset, safety limits, ...).
    pub controller: ControllerConfig,
    /// The hand-crafted Push*.
    pub push: PushConfig,
    /// Shared token; required for any non-loopback address.
    pub token: Option<String>,
    /// Largest accepted message, bytes (default: two raw `paper` images plus headroom, 8 MiB).
    pub max_message_bytes: usize,
}

impl ServerConfig {
    /// Defaults for a subtask sequence.
    pub fn new(task: impl Into<String>, subtasks: Vec<SubtaskId>, controller: ControllerConfig) -> Self {
        Self {
            task: task.into(),
            subtasks,
            controller,
            push: PushConfig::default(),
            token: None,
            max_message_bytes: 8 << 20,
        }
    }
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServeError {
    /// Refused to expose an unauthenticated server beyond loopback.
    #[error(
        "refusing to listen on {addr} without a token: only loopback addresses may be open (set --token)"
    )]
    NotLoopback {
        /// The requested address.
        addr: SocketAddr,
    },
    /// Binding or serving failed.
    #[error("{addr}: {source}")]
    Io {
        /// The address.
        addr: SocketAddr,
        /// The error.
        source: std::io::Error,
    },
    /// The gRPC transport failed.
    #[error("grpc transport: {0}")]
    Transport(#[from] tonic::transport::Error),
}

struct Service {
    config: ServerConfig,
    factory: Arc<dyn ProviderFactory>,
}

impl Service {
    fn check_token<T>(&self, req: &Request<T>) -> Result<(), Status> {
        let Some(token) = &self.config.token else {
            return Ok(());
        };
        let given = req.metadata().get("authorization").and_then(|v| v.to_str().ok());
        if given == Some(format!("Bearer {token}").as_str()) {
            Ok(())
        } else {
            Err(Status::unauthenticated(
                "missing or wrong `authorization: Bearer <token>`",
            ))
        }
    }
}

#[tonic::async_trait]
impl policy_server::Policy for Service {
    async fn info(&self, req: Request<proto::InfoRequest>) -> Result<Response<proto::InfoReply>, Status> {
        self.check_token(&req)?;
        let p = self.config.controller.preset;
        Ok(Response::new(proto::InfoReply {
            gcda_version: env!("CARGO_PKG_VERSION").into(),
            task: self.config.task.clone(),
            subtasks: self
                .config
                .subtasks
                .iter()
                .map(|s| s.name().to_string())
                .collect(),
            preset: p.name.into(),
            raw_width: p.raw.width,
            raw_height: p.raw.height,
        }))
    }

    type ControlStream = ReceiverStream<Result<proto::Decision, Status>>;

    async fn control(
        &self,
        req: Request<Streaming<proto::Observation>>,
    ) -> Result<Response<Self::ControlStream>, Status> {
        self.check_token(&req)?;
        let mut inbound = req.into_inner();
        let mut provider = self
            .factory
            .make()
            .map_err(|e| Status::internal(format!("loading models: {e}")))?;
        let cfg = self.config.clone();
        let (tx, rx) = mpsc::channel(4);
        let handle = tokio::runtime::Handle::current();
        // Inference is CPU-bound: run the whole session on a blocking thread.
        tokio::task::spawn_blocking(move || {
            let mut ctl = TaskController::with_subtasks(cfg.subtasks.clone(), cfg.controller, cfg.push);
            loop {
                let msg = match handle.block_on(inbound.message()) {
                    Ok(Some(m)) => m,
                    Ok(None) => break, // the client closed the stream
                    Err(status) => {
                        // Undecodable or oversized input: tell the client why, then stop.
                        tracing::warn!(%status, "control stream broken");
                        let _ = handle.block_on(tx.send(Err(status)));
                        break;
                    }
                };
                let reply = step(&mut ctl, provider.as_mut(), &msg, &cfg);
                let fatal = reply.is_err();
                if handle.block_on(tx.send(reply)).is_err() || fatal {
                    break; // client gone, or we told it why we stop
                }
            }
        });
        Ok(Response::new(ReceiverStream::new(rx)))
    }
}

fn step(
    ctl: &mut TaskController,
    provider: &mut (dyn PolicyProvider + Send),
    msg: &proto::Observation,
    cfg: &ServerConfig,
) -> Result<proto::Decision, Status> {
    if !msg.subtask_override.is_empty() {
        let id: SubtaskId = msg
            .subtask_override
            .parse()
            .map_err(|e| Status::invalid_argument(format!("observation.subtask_override: {e}")))?;
        if ctl.current() != Some(id) && !ctl.jump_to(id) {
            return Err(Status::invalid_argument(format!(
                "observation.subtask_override: {id} is not one of this server's subtasks"
            )));
        }
    }
    match decode_observation(msg, &cfg.controller.preset)? {
        Decoded::Hold(event) => Ok(hold_decision(&event, ctl.current().map(|s| s.name()))),
        Decoded::Observation(obs) => {
            let t0 = Instant::now();
            let d = ctl.decide(&obs, provider);
            Ok(encode_decision(&d, t0.elapsed().as_secs_f64() * 1e3))
        }
    }
}

/// Binds `addr` and serves until `shutdown` resolves.
pub async fn serve(
    addr: SocketAddr,
    config: ServerConfig,
    factory: impl ProviderFactory,
    shutdown: impl std::future::Future<Output = ()> + Send,
) -> Result<(), ServeError> {
    if !addr.ip().is_loopback() && config.token.is_none() {
        return Err(ServeError::NotLoopback { addr });
    }
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|source| ServeError::Io { addr, source })?;
    serve_with_listener(listener, config, factory, shutdown).await
}

/// Serves on an already bound listener (tests bind port 0 and read the port back).
pub async fn serve_with_listener(
    listener: tokio::net::TcpListener,
    config: ServerConfig,
    factory: impl ProviderFactory,
    shutdown: impl std::future::Future<Output = ()> + Send,
) -> Result<(), ServeError> {
    let max = config.max_message_bytes;
    let svc = policy_server::PolicyServer::new(Service {
        config,
        factory: Arc::new(factory),
    })
    .max_decoding_message_size(max)
    .max_encoding_message_size(max);
    // One small message per 5 Hz tick each way: without TCP_NODELAY, Nagle + delayed ACK added
    // ~40 ms to every decision on loopback (measured with `gcda bench control`).
    let incoming = TcpListenerStream::new(listener).map(|conn| {
        conn.inspect(|stream| {
            let _ = stream.set_nodelay(true);
        })
    });
    tonic::transport::Server::builder()
        .add_service(svc)
        .serve_with_incoming_shutdown(incoming, shutdown)
        .await?;
    Ok(())
}
