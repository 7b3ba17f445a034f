//! One module per subcommand; [`dispatch`] routes a parsed [`Command`] to it.

pub mod bench;
pub mod consecutive;
pub mod dataset;
pub mod oracle;
pub mod quickstart;
pub mod rollout;
pub mod rrd;
pub mod run;
pub mod serve;
pub mod sim;
pub mod tasks;
pub mod tolerance;
pub mod trace_plot;
pub mod train;

use crate::cli::Command;
use std::process::ExitCode;

/// Runs one parsed subcommand.
pub fn dispatch(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Tasks(args) => tasks::run(&args),
        Command::Dataset(args) => dataset::run(&args),
        Command::Quickstart(args) => quickstart::run(&args),
        Command::Sim(args) => sim::run(&args),
        Command::Train(args) => train::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::Run(args) => run::run(&args),
        Command::Serve(args) => serve::run(&args),
    }
}
