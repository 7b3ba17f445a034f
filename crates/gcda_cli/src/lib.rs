//! The `gcda` command-line tool: one file per subcommand under [`commands`].
//!
//! `main.rs` only calls [`run`]; every subcommand returns `anyhow::Result<ExitCode>` so errors are
//! handled once, at the top, with the full context chain (file, field, what was expected). Log
//! lines carry colour codes only when stderr is a terminal.

pub mod cli;
pub mod commands;

use clap::Parser;
use std::ffi::OsString;
use std::process::ExitCode;

/// Parses `args` (including the program name) and runs the subcommand.
pub fn run<I, T>(args: I) -> anyhow::Result<ExitCode>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = cli::Cli::parse_from(args);
    init_tracing(cli.verbose);
    commands::dispatch(cli.command)
}

fn init_tracing(verbose: u8) {
    let default = match verbose {
        0 => "warn,gcda=info",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_env("GCDA_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    // A second init (tests calling `run` twice) is harmless: keep the first subscriber.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

/// Whether `err` comes from writing to a closed pipe (`gcda tasks | head -1`): the reader has
/// what it wanted, so `main` ends quietly with success.
pub fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
