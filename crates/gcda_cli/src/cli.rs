//! The command-line grammar (clap derive). Help text here is the user documentation.

use clap::{Parser, Subcommand};

/// gcda: goal-conditioned dual-action imitation learning for dual-arm robots.
///
/// Record demonstrations (in the built-in simulator or imported from LeRobot), annotate global/local
/// actions, train every network a subtask needs, run Algorithm 1 on a robot, evaluate.
#[derive(Debug, Parser)]
#[command(name = "gcda", version = concat!(env!("CARGO_PKG_VERSION"), " (commit ", env!("GCDA_COMMIT"), ")"), about, long_about = None, propagate_version = true)]
pub struct Cli {
    /// More log output (-v info, -vv debug). `GCDA_LOG` overrides (tracing filter syntax).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Top-level subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// List tasks and their subtasks with the paper's Table I columns.
    Tasks(crate::commands::tasks::TasksArgs),
    /// The main job on the built-in simulator: collect demonstrations, train, run closed-loop trials
    /// on unseen scenes, write report.md.
    Quickstart(crate::commands::quickstart::QuickstartArgs),
    /// The built-in simulated dual-UR5 bench: collect demonstrations, render scenes, replay episodes.
    Sim(crate::commands::sim::SimArgs),
    /// Inspect, validate and view LeRobot v3.0 datasets.
    Dataset(crate::commands::dataset::DatasetArgs),
    /// Train every network a subtask needs (gaze, global, local, ATC, NSC, case classifier).
    Train(crate::commands::train::TrainArgs),
    /// Run Algorithm 1 with trained networks on the simulator and score every trial.
    Run(crate::commands::run::RunArgs),
    /// Serve trained networks over gRPC to a robot client (Algorithm 1 runs in the server).
    Serve(crate::commands::serve::ServeArgs),
    /// Reproduce the paper's tables on the simulator: `ablation` (Table IV), resumable, with
    /// markdown reports and plots beside the paper's figures.
    Eval(crate::commands::eval::EvalArgs),
    /// Benchmarks (release builds): training throughput against the PyTorch twin, the control
    /// step's latency, the gaze predictor on synthetic images, and each subtask's tolerances.
    Bench(crate::commands::bench::BenchArgs),
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_is_well_formed() {
        Cli::command().debug_assert();
    }
}
