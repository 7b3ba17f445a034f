//! `gcda serve`: the trained networks behind the gRPC policy server (`proto/gcda/v1/policy.proto`).
//! A robot client streams observations and receives Algorithm 1's safe commands.

use anyhow::{Context, bail};
use clap::Args;
use gcda_policy::deploy::TrainedProvider;
use gcda_runtime::{PolicyError, PolicyProvider};
use gcda_server::{DEFAULT_MAX_STREAMS, ServerConfig, serve_with_listener};
use gcda_types::TaskId;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use super::run::ControllerArgs;
use super::sim_args::PresetArg;

/// Arguments of `gcda serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Task the streams run.
    #[arg(long)]
    pub task: TaskId,
    /// Run directories of `gcda train`, one per subtask (repeat the flag).
    #[arg(long, required = true)]
    pub models: Vec<PathBuf>,
    /// Address to listen on. Anything but loopback needs --token.
    #[arg(long, default_value = "127.0.0.1:50051")]
    pub listen: SocketAddr,
    /// Shared token clients must send as `authorization: Bearer <token>`: at least 16 printable
    /// ASCII characters, no whitespace (e.g. `openssl rand -hex 32`). Prefer GCDA_TOKEN over the
    /// flag, which other users of the host can see in the process list.
    #[arg(long, env = "GCDA_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Most Control streams served at once (at least 1); each stream loads its own copy of the
    /// networks, so this bounds the server's memory. Further streams get RESOURCE_EXHAUSTED.
    #[arg(long, default_value_t = DEFAULT_MAX_STREAMS, value_parser = parse_max_streams)]
    pub max_streams: usize,
    /// End a Control stream that sends no observation for this many seconds (0.5 to 86400), freeing
    /// its slot: a client that keeps its connection open but sends nothing is not controlling a
    /// robot (the loop sends 5 per second).
    #[arg(long, default_value_t = gcda_server::DEFAULT_STREAM_IDLE_TIMEOUT.as_secs_f64(), value_parser = parse_idle_s, allow_negative_numbers = true)]
    pub stream_idle_timeout_s: f64,
    /// Camera preset of the robot's images.
    #[arg(long, value_enum, default_value_t = PresetArg::Sim)]
    pub preset: PresetArg,
    /// How the controller treats the networks' output.
    #[command(flatten)]
    pub controller: ControllerArgs,
}

fn parse_max_streams(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1 (0 would refuse every Control stream)".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("not a whole number: {e}")),
    }
}

fn parse_idle_s(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if (0.5..=86_400.0).contains(&v) => Ok(v),
        Ok(v) => Err(format!(
            "{}: must be at least 0.5 (longer than a 5 Hz tick) and at most 86400 (a day)",
            super::shown(v)
        )),
        Err(e) => Err(format!("not a number: {e}")),
    }
}

/// Runs `gcda serve` until killed.
pub fn run(args: &ServeArgs) -> anyhow::Result<ExitCode> {
    let mut config = ServerConfig::new(
        args.task.name(),
        Vec::new(),
        args.controller.config(args.preset.preset()),
    );
    config.token = args.token.clone();
    config.max_streams = args.max_streams;
    config.stream_idle_timeout = std::time::Duration::from_secs_f64(args.stream_idle_timeout_s);
    // A weak token, an open address without one or no streams at all: refuse before the (slow)
    // model loading, with the server's own rules.
    config.check(args.listen)?;
    let device = gcda_nn::cpu_device();
    // Load once up front so a bad run directory fails here, not on the first stream.
    // A run trained for other image sizes than --preset's is refused here, not on the first tick.
    let vision = args.preset.preset();
    let provider =
        TrainedProvider::load_for(&args.models, &vision, &device).context("loading the trained models")?;
    let have = provider.subtasks();
    gcda_eval::check_subtasks_of(args.task, &have)?;
    let subtasks: Vec<_> = args
        .task
        .spec()
        .subtasks
        .iter()
        .copied()
        .filter(|s| have.contains(s))
        .collect();
    if subtasks.is_empty() {
        bail!("none of the runs is a subtask of task `{}`", args.task.name());
    }
    args.controller.check(&subtasks)?;
    config.subtasks = subtasks.clone();
    let models = args.models.clone();
    let factory = move || -> Result<Box<dyn PolicyProvider + Send>, PolicyError> {
        TrainedProvider::load_for(&models, &vision, &gcda_nn::cpu_device())
            .map(|p| Box::new(p) as Box<dyn PolicyProvider + Send>)
            .map_err(|e| PolicyError::new("provider", e.to_string()))
    };
    // Refused before binding (a non-loopback address without a token); then bound here, so that
    // the address printed is the one bound (`--listen 127.0.0.1:0` picks a free port).
    config.check(args.listen)?;
    let rt = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    rt.block_on(async {
        let listener = tokio::net::TcpListener::bind(args.listen)
            .await
            .with_context(|| format!("--listen {}: binding", args.listen))?;
        let bound = listener.local_addr().context("reading the bound address")?;
        eprintln!(
            "serving {} ({}) on {bound}{}, at most {} streams",
            args.task.name(),
            subtasks.iter().map(|s| s.name()).collect::<Vec<_>>().join(" -> "),
            if args.token.is_some() {
                " (token required)"
            } else {
                ""
            },
            args.max_streams
        );
        serve_with_listener(listener, config, factory, std::future::pending()).await?;
        anyhow::Ok(())
    })?;
    Ok(ExitCode::SUCCESS)
}
