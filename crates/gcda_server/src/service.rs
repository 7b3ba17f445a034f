//! The `Policy` service: one [`TaskController`] per `Control` stream.

use crate::convert::{Decoded, decode_observation, echo_client_text, encode_decision, hold_decision};
use crate::proto::{self, policy_server};
use gcda_runtime::{ControllerConfig, PolicyError, PolicyProvider, PushConfig, TaskController};
use gcda_types::SubtaskId;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{Semaphore, mpsc};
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
    /// Shared token; required for any non-loopback address. When set (on any address), every call
    /// must carry `authorization: Bearer <token>`; see [`validate_token`] for what is accepted.
    pub token: Option<String>,
    /// Largest accepted message, bytes (default: two raw `paper` images plus headroom, 8 MiB).
    pub max_message_bytes: usize,
    /// Most `Control` streams served at once (default [`DEFAULT_MAX_STREAMS`], at least 1). Each
    /// stream holds its own copy of the networks and a thread, so this bounds the server's memory;
    /// a stream over the limit is refused with `RESOURCE_EXHAUSTED`.
    pub max_streams: usize,
    /// A `Control` stream on which no observation arrives for this long is ended with
    /// `DEADLINE_EXCEEDED` and its slot freed (default [`DEFAULT_STREAM_IDLE_TIMEOUT`]): a client
    /// that keeps its connection alive but sends nothing is not controlling a robot, and must not
    /// hold one of the [`ServerConfig::max_streams`] slots for ever.
    pub stream_idle_timeout: Duration,
}

/// Default of [`ServerConfig::max_streams`].
pub const DEFAULT_MAX_STREAMS: usize = 4;

/// Default of [`ServerConfig::stream_idle_timeout`]: a minute, 300 ticks of the 5 Hz loop (a robot
/// pausing between subtasks or bananas keeps its stream only if it keeps sending).
pub const DEFAULT_STREAM_IDLE_TIMEOUT: Duration = Duration::from_secs(60);

/// Shortest accepted token, in characters.
pub const MIN_TOKEN_LEN: usize = 16;

/// Per-connection HTTP/2 stream limit on top of [`ServerConfig::max_streams`]: room for `Info`
/// calls and for refused `Control` attempts to get their answer.
const HTTP2_STREAM_HEADROOM: usize = 16;

/// How often an idle connection is pinged; a peer that does not answer (a robot that lost power or
/// network) is dropped after tonic's keepalive timeout, and its stream slot is freed.
const HTTP2_KEEPALIVE_INTERVAL: Duration = Duration::from_secs(30);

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
            max_streams: DEFAULT_MAX_STREAMS,
            stream_idle_timeout: DEFAULT_STREAM_IDLE_TIMEOUT,
        }
    }

    /// Whether this configuration may be served on `addr`: the token rule ([`validate_token`]),
    /// `max_streams >= 1`, and a token for any non-loopback address. [`serve`] and
    /// [`serve_with_listener`] run this check themselves; call it to fail before expensive set-up
    /// such as loading models.
    pub fn check(&self, addr: SocketAddr) -> Result<(), ServeError> {
        if let Some(token) = &self.token {
            validate_token(token)?;
        }
        if self.max_streams == 0 {
            return Err(ServeError::NoStreams);
        }
        if !addr.ip().is_loopback() && self.token.is_none() {
            return Err(ServeError::NotLoopback { addr });
        }
        Ok(())
    }
}

/// Checks a shared token: at least [`MIN_TOKEN_LEN`] characters, each printable ASCII other than
/// space (`!` to `~`), so it is hard to guess and is a valid HTTP header value as is. Generate one
/// with e.g. `openssl rand -hex 32`. The error says what is wrong and never contains the token.
pub fn validate_token(token: &str) -> Result<(), ServeError> {
    let reason = if token.is_empty() {
        "it is empty"
    } else if !token.bytes().all(|b| b.is_ascii_graphic()) {
        "it contains whitespace or a character outside printable ASCII"
    } else if token.len() < MIN_TOKEN_LEN {
        "it is too short"
    } else {
        return Ok(());
    };
    Err(ServeError::WeakToken { reason })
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
    /// The configured token does not meet the rule of [`validate_token`].
    #[error(
        "refusing a weak token ({reason}): a token must be at least {min} printable ASCII characters with no whitespace (e.g. `openssl rand -hex 32`)",
        min = MIN_TOKEN_LEN
    )]
    WeakToken {
        /// What is wrong with it (never the token itself).
        reason: &'static str,
    },
    /// `max_streams` is 0: no `Control` stream could ever be served.
    #[error("max_streams is 0: at least one Control stream must be allowed")]
    NoStreams,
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
    /// `Bearer <token>` as the header must read, when a token is configured.
    expected_auth: Option<Vec<u8>>,
    /// One permit per `Control` stream that may run.
    streams: Arc<Semaphore>,
}

impl Service {
    fn new(config: ServerConfig, factory: Arc<dyn ProviderFactory>) -> Self {
        Self {
            expected_auth: config.token.as_ref().map(|t| format!("Bearer {t}").into_bytes()),
            // Clamped: `Semaphore::new` panics above its maximum, which is unlimited in practice.
            streams: Arc::new(Semaphore::new(config.max_streams.min(Semaphore::MAX_PERMITS))),
            config,
            factory,
        }
    }

    fn check_token<T>(&self, req: &Request<T>) -> Result<(), Status> {
        let Some(expected) = &self.expected_auth else {
            return Ok(());
        };
        let given = req.metadata().get("authorization").map(|v| v.as_bytes());
        if given.is_some_and(|g| constant_time_eq(g, expected)) {
            Ok(())
        } else {
            Err(Status::unauthenticated(
                "missing or wrong `authorization: Bearer <token>`",
            ))
        }
    }
}

/// Compares the whole of two byte strings in time that depends only on their lengths, so response
/// times do not reveal how many leading characters of a guessed token were right. Written here
/// rather than pulling in the `subtle` crate: it is one loop, and the `black_box` on the
/// accumulator is the same optimisation barrier `subtle` relies on. Only the length can leak, which
/// does not help guess a token of 16 or more characters (`subtle`'s slice comparison leaks it too).
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let mut diff = 0u8;
    for (x, y) in a.iter().zip(b) {
        diff = std::hint::black_box(diff | (x ^ y));
    }
    diff == 0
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
        // Before loading models: a refused stream costs nothing. The permit moves into the session
        // thread and is released when the stream ends.
        let permit = Arc::clone(&self.streams).try_acquire_owned().map_err(|_| {
            Status::resource_exhausted(format!(
                "the server already runs its limit of {} Control streams (max_streams); try again when one ends",
                self.config.max_streams
            ))
        })?;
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
            let _permit = permit;
            let mut ctl = TaskController::with_subtasks(cfg.subtasks.clone(), cfg.controller, cfg.push);
            let idle = cfg.stream_idle_timeout;
            loop {
                let next = handle.block_on(tokio::time::timeout(idle, inbound.message()));
                let Ok(next) = next else {
                    tracing::warn!(?idle, "control stream idle: ended");
                    let _ = handle.block_on(tx.send(Err(Status::deadline_exceeded(format!(
                        "no observation for {:.1} s (stream_idle_timeout): stream ended, its slot freed",
                        idle.as_secs_f64()
                    )))));
                    break;
                };
                let msg = match next {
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
        let id: SubtaskId = msg.subtask_override.parse().map_err(|_| {
            Status::invalid_argument(format!(
                "observation.subtask_override: unknown subtask {}; this server runs: {}",
                echo_client_text(&msg.subtask_override),
                cfg.subtasks
                    .iter()
                    .map(|s| s.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?;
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

/// Binds `addr` and serves until `shutdown` resolves. Refuses, before binding, a configuration
/// that fails [`ServerConfig::check`].
pub async fn serve(
    addr: SocketAddr,
    config: ServerConfig,
    factory: impl ProviderFactory,
    shutdown: impl std::future::Future<Output = ()> + Send,
) -> Result<(), ServeError> {
    config.check(addr)?;
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|source| ServeError::Io { addr, source })?;
    serve_with_listener(listener, config, factory, shutdown).await
}

/// Serves on an already bound listener (tests bind port 0 and read the port back). The same checks
/// as [`serve`] apply, to the listener's address.
pub async fn serve_with_listener(
    listener: tokio::net::TcpListener,
    config: ServerConfig,
    factory: impl ProviderFactory,
    shutdown: impl std::future::Future<Output = ()> + Send,
) -> Result<(), ServeError> {
    let addr = listener.local_addr().map_err(|source| ServeError::Io {
        addr: SocketAddr::from(([0, 0, 0, 0], 0)),
        source,
    })?;
    config.check(addr)?;
    let max = config.max_message_bytes;
    let http2_streams =
        u32::try_from(config.max_streams.saturating_add(HTTP2_STREAM_HEADROOM)).unwrap_or(u32::MAX);
    let svc = policy_server::PolicyServer::new(Service::new(config, Arc::new(factory)))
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
        .max_concurrent_streams(http2_streams)
        .http2_keepalive_interval(Some(HTTP2_KEEPALIVE_INTERVAL))
        .add_service(svc)
        .serve_with_incoming_shutdown(incoming, shutdown)
        .await?;
    Ok(())
}
