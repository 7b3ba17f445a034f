//! The gcda policy server (gRPC, tonic + prost, typed `.proto` in `proto/gcda/v1/policy.proto`).
//!
//! A robot client opens a `Control` stream, sends one [`proto::Observation`] per 5 Hz tick and gets
//! one [`proto::Decision`] back: the safe command, action type, gaze, subtask, plan and timing. Each
//! stream is one task run with its own [`gcda_runtime::TaskController`], so the server computes
//! exactly what the in-process executor computes. No pickles: any language with gRPC is a client
//! (see `examples/python_client.py`).
//!
//! Safety of the service itself: it binds to loopback unless a shared token is configured; with a
//! token every call must carry `authorization: Bearer <token>`; malformed observations get
//! `INVALID_ARGUMENT` naming the field, oversized messages `OUT_OF_RANGE` (tonic's decode
//! limit), a measured state with NaN gets a hold with the event reported; nothing panics.

pub mod client;
pub mod convert;
pub mod service;

/// Generated protobuf and gRPC code.
#[allow(missing_docs, clippy::all)]
pub mod proto {
    tonic::include_proto!("gcda.v1");
}

pub use client::{RemoteRun, run_remote};
pub use service::{ProviderFactory, ServeError, ServerConfig, serve, serve_with_listener};
