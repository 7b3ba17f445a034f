//! Helpers the CLI tests share: run the real `gcda` binary and read what it printed.

// Helpers outside #[test] functions unwrap too: this file is test code throughout.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Output};

/// Runs `gcda args` in `cwd` and waits for it.
pub fn gcda(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gcda"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap()
}

/// Its stdout then stderr, as text.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}
