//! One module per subcommand; [`dispatch`] routes a parsed [`Command`] to it.

pub mod dataset;
pub mod quickstart;
pub mod sim;
pub mod tasks;

use crate::cli::Command;
use std::process::ExitCode;

/// Runs one parsed subcommand.
pub fn dispatch(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Tasks(args) => tasks::run(&args),
        Command::Dataset(args) => dataset::run(&args),
        Command::Quickstart(args) => quickstart::run(&args),
        Command::Sim(args) => sim::run(&args),
    }
}
