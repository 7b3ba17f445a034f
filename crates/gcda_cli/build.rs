//! Records the commit the binary is built from (`GCDA_COMMIT`: a short hash, `+dirty` when the
//! tree has uncommitted changes, or `unknown` outside a git checkout), so that every report and
//! figure names the code that made it.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let commit = git(&["rev-parse", "--short=7", "HEAD"]).map_or_else(
        || "unknown".to_string(),
        |hash| {
            let dirty =
                git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
            if dirty { format!("{hash}+dirty") } else { hash }
        },
    );
    println!("cargo:rustc-env=GCDA_COMMIT={commit}");
    // A new commit moves HEAD or the branch it points to; staging changes the index; an edit
    // anywhere in the workspace's crates may make the tree dirty.
    println!("cargo:rerun-if-changed=..");
    if let Some(dir) = git(&["rev-parse", "--git-dir"]) {
        for f in ["HEAD", "index"] {
            println!("cargo:rerun-if-changed={dir}/{f}");
        }
        if let Some(head) = git(&["symbolic-ref", "-q", "HEAD"]) {
            println!("cargo:rerun-if-changed={dir}/{head}");
        }
    }
}
