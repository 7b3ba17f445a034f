//! `gcda tasks`: the task and subtask table (the paper's Table I plus PickCoin and MoveBowl).

use clap::Args;
use gcda_types::{NetworkType, TaskId};
use std::io::Write;
use std::process::ExitCode;

/// Arguments of `gcda tasks`.
#[derive(Debug, Args)]
pub struct TasksArgs {
    /// Only this task (`banana`, `pick-coin`, `move-bowl`).
    #[arg(long)]
    pub task: Option<TaskId>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Prints the table.
pub fn run(args: &TasksArgs) -> anyhow::Result<ExitCode> {
    // Written, not printed: a closed pipe (`gcda tasks | head -1`) is an error `main` ends
    // quietly on.
    let mut out = std::io::stdout().lock();
    let tasks: Vec<TaskId> = match args.task {
        Some(t) => vec![t],
        None => TaskId::ALL.to_vec(),
    };
    if args.json {
        let specs: Vec<_> = tasks
            .iter()
            .map(|t| {
                let spec = t.spec();
                serde_json::json!({
                    "task": t.name(),
                    "description": spec.description,
                    "subtasks": spec.subtasks.iter().map(|s| s.spec()).collect::<Vec<_>>(),
                })
            })
            .collect();
        writeln!(out, "{}", serde_json::to_string_pretty(&specs)?)?;
        return Ok(ExitCode::SUCCESS);
    }
    for t in tasks {
        let spec = t.spec();
        writeln!(out, "{} — {}", t.name(), spec.description)?;
        writeln!(
            out,
            "  {:>2}  {:<14} {:<8} {:<4} {:<4} {:<22} {:<20}",
            "#", "subtask", "type", "ATC", "NSC", "boundary", "ends by"
        )?;
        for s in spec.subtasks {
            let sp = s.spec();
            let kind = match sp.network_type {
                NetworkType::Global => "G",
                NetworkType::GlobalToLocal => "G->L",
                NetworkType::LocalToGlobal => "L->G",
                NetworkType::HandCrafted => "hand",
            };
            let mark = |b: bool| if b { "yes" } else { "-" };
            writeln!(
                out,
                "  {:>2}  {:<14} {:<8} {:<4} {:<4} {:<22} {:<20}",
                sp.table_index,
                s.name(),
                kind,
                mark(sp.needs_atc),
                mark(sp.needs_nsc),
                format!("{:?}", sp.boundary),
                format!("{:?}", sp.end),
            )?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
