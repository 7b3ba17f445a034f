//! One module per subcommand; [`dispatch`] routes a parsed [`Command`] to it.

pub mod tasks;

use crate::cli::Command;
use std::process::ExitCode;

/// Runs one parsed subcommand.
pub fn dispatch(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Tasks(args) => tasks::run(&args),
    }
}
