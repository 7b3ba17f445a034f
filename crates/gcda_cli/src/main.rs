//! The `gcda` binary: parse the command line, run it, map the error to a message and an exit code.

use std::process::ExitCode;

fn main() -> ExitCode {
    match gcda_cli::run(std::env::args_os()) {
        Ok(code) => code,
        Err(err) if gcda_cli::is_broken_pipe(&err) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", gcda_cli::error_text(&err));
            ExitCode::FAILURE
        }
    }
}
