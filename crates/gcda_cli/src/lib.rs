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
    init_tracing(cli.verbose)?;
    commands::dispatch(cli.command)
}

/// Logs to stderr at `-v`'s level, or at `GCDA_LOG`'s filter when that is set. A `GCDA_LOG` that
/// does not parse is refused: dropping it silently would hide the very lines it asked for.
fn init_tracing(verbose: u8) -> anyhow::Result<()> {
    let default = match verbose {
        0 => "warn,gcda=info",
        1 => "info",
        _ => "debug",
    };
    let filter = match std::env::var_os("GCDA_LOG") {
        Some(value) if !value.is_empty() => {
            let text = value.to_str().ok_or_else(|| {
                anyhow::anyhow!(
                    "GCDA_LOG: not UTF-8 text (expected a tracing filter such as `info` or `gcda=debug`)"
                )
            })?;
            tracing_subscriber::EnvFilter::try_new(text).map_err(|e| {
                anyhow::anyhow!(
                    "GCDA_LOG={text:.80}: {e} (expected a tracing filter such as `info`, `gcda=debug` or `warn,gcda_train=trace`)"
                )
            })?
        }
        _ => tracing_subscriber::EnvFilter::new(default),
    };
    // A second init (tests calling `run` twice) is harmless: keep the first subscriber.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
    Ok(())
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

/// The message `main` prints for `err`: its context chain joined by ": ", leaving out a cause
/// whose text the level above already quotes (an error type that writes its source into its
/// own message would otherwise print it twice: `x.json: No such file: No such file`).
pub fn error_text(err: &anyhow::Error) -> String {
    let mut text = String::new();
    let mut above = String::new();
    for cause in err.chain() {
        let this = cause.to_string();
        if !above.contains(&this) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&this);
        }
        above = this;
    }
    text
}

#[cfg(test)]
mod tests {
    use super::error_text;

    /// An error that writes its source into its own message, as `#[error("{path}: {source}")]`.
    #[derive(Debug)]
    struct Quoting {
        path: String,
        source: std::io::Error,
    }

    impl std::fmt::Display for Quoting {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "{}: {}", self.path, self.source)
        }
    }

    impl std::error::Error for Quoting {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.source)
        }
    }

    #[test]
    fn a_cause_the_message_already_quotes_is_printed_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let err = anyhow::Error::new(Quoting {
            path: "run/manifest.json".into(),
            source: io,
        })
        .context("training into run");
        assert_eq!(
            error_text(&err),
            "training into run: run/manifest.json: no such file"
        );
        // Causes that the message does not quote are all kept.
        let plain = anyhow::anyhow!("inner").context("middle").context("outer");
        assert_eq!(error_text(&plain), "outer: middle: inner");
    }
}
