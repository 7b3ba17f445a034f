//! The gcda policy server (gRPC, tonic + prost, typed `.proto` in `proto/gcda/v1/policy.proto`).
//!
//! A robot client opens a `Control` stream, sends one [`proto::Observation`] per 5 Hz tick and gets
//! one [`proto::Decision`] back: the safe command, action type, gaze, subtask, plan and timing. Each
//! stream is one task run with its own [`gcda_runtime::TaskController`], so the server computes
//! exactly what the in-process executor computes. No pickles: any language with gRPC is a client
//! (see `examples/python_client.py`).
//!
//! Security model (see the crate README for more):
//! - Without a token the server only listens on loopback, for a robot on the same host.
//! - With a token (any address) every RPC must carry `authorization: Bearer <token>`, compared in
//!   constant time; anything else gets `UNAUTHENTICATED`. A token must be at least
//!   [`MIN_TOKEN_LEN`] printable ASCII characters with no whitespace ([`validate_token`]);
//!   [`serve`] and [`serve_with_listener`] refuse a weaker one with [`ServeError::WeakToken`].
//! - At most [`ServerConfig::max_streams`] `Control` streams run at once (default
//!   [`DEFAULT_MAX_STREAMS`]; each holds its own copy of the networks); more get
//!   `RESOURCE_EXHAUSTED`. A stream that sends no observation for
//!   [`ServerConfig::stream_idle_timeout`] (default [`DEFAULT_STREAM_IDLE_TIMEOUT`], a minute) is
//!   ended with `DEADLINE_EXCEEDED`, so a silent client cannot hold a slot.
//! - Messages over [`ServerConfig::max_message_bytes`] (8 MiB default) get `OUT_OF_RANGE` (tonic's
//!   decode limit); malformed observations get `INVALID_ARGUMENT` naming the field, with any client
//!   text repeated in it cut to 64 characters; a measured state with NaN gets a hold with the event
//!   reported; nothing panics.
//! - There is no TLS: on an untrusted network, reach the server through an SSH tunnel or a
//!   TLS-terminating proxy.

pub mod client;
pub mod convert;
pub mod service;

/// Generated protobuf and gRPC code.
#[allow(missing_docs, clippy::all)]
pub mod proto {
    tonic::include_proto!("gcda.v1");
}

pub use client::{RemoteRun, run_remote};
pub use service::{
    DEFAULT_MAX_STREAMS, DEFAULT_STREAM_IDLE_TIMEOUT, MIN_TOKEN_LEN, ProviderFactory, ServeError,
    ServerConfig, serve, serve_with_listener, validate_token,
};
