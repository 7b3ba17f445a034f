//! The run directory of `gcda train`: everything needed to know what was trained, on what, from
//! which code, and how it went.
//!
//! ```text
//! RUN/
//!   manifest.json        config, dataset path + fingerprint, git commit, seed, gcda version
//!   metrics.csv          network,epoch,step,split,metric,value
//!   curves/<net>_<metric>.png
//!   <net>/{best,last}/   checkpoints (safetensors + config JSON)
//!   summary.json         final validation metrics
//! ```
//! Every file is written atomically (temporary sibling, fsync, rename, fsync of the directory).

use crate::error::{Result, TrainError, io};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The git commit this binary was built from (`-dirty` when the tree had changes).
pub const GIT_COMMIT: &str = env!("GCDA_GIT_COMMIT");

/// What `manifest.json` records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunManifest {
    /// gcda version.
    pub gcda_version: String,
    /// Git commit of the build.
    pub git_commit: String,
    /// Dataset directory as given.
    pub dataset: PathBuf,
    /// [`dataset_fingerprint`] of it.
    pub dataset_fingerprint: String,
    /// Run seed.
    pub seed: u64,
    /// The full training configuration.
    pub config: serde_json::Value,
}

/// A run directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// Checks that a new run may be created at `root`: it does not exist or is an empty
    /// directory. Refuses a directory that already holds a run (use [`RunDir::resume`]), so a
    /// finished run is never overwritten by accident, a dataset directory, and any other
    /// non-empty folder, whose files a run would mix with its own.
    pub fn check_new(root: &Path) -> Result<()> {
        let refuse = |field: &str, message: &str| {
            Err(TrainError::Invalid {
                path: root.to_path_buf(),
                field: field.into(),
                message: message.into(),
            })
        };
        if root.join("manifest.json").exists() {
            return refuse(
                "manifest.json",
                "a run already exists here; pass --resume to continue it or choose another --out",
            );
        }
        if root.join("meta").join("info.json").exists() {
            return refuse(
                "meta/info.json",
                "this is a dataset directory, not a run directory; choose another --out",
            );
        }
        // Inside a dataset (`--out DATA/meta/run`), a run would be copied, validated and
        // checksummed as part of the data.
        let absolute = std::path::absolute(root).unwrap_or_else(|_| root.to_path_buf());
        if let Some(ds) = absolute
            .ancestors()
            .skip(1)
            .find(|a| a.join("meta").join("info.json").is_file())
        {
            return refuse(
                "--out",
                &format!(
                    "lies inside the dataset {}; choose a folder outside it",
                    ds.display()
                ),
            );
        }
        if root.is_file() {
            return refuse("--out", "is a file; choose a new or empty folder");
        }
        if root.exists() {
            let mut entries = std::fs::read_dir(root).map_err(io(root))?;
            if entries.next().is_some() {
                return refuse(
                    "--out",
                    "the folder is not empty and holds no run; choose a new or empty folder",
                );
            }
        }
        Ok(())
    }

    /// Creates `root` for a new run after [`RunDir::check_new`].
    pub fn create(root: impl AsRef<Path>, manifest: &RunManifest) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        Self::check_new(&root)?;
        let path = root.join("manifest.json");
        std::fs::create_dir_all(root.join("curves")).map_err(io(&root))?;
        let run = Self { root };
        let json = serde_json::to_vec_pretty(manifest).map_err(|e| TrainError::Invalid {
            path: path.clone(),
            field: "manifest".into(),
            message: e.to_string(),
        })?;
        write_atomic(&path, &json)?;
        Ok(run)
    }

    /// Opens an existing run to continue it, checking that it trains on the same dataset with the
    /// same configuration.
    pub fn resume(root: impl AsRef<Path>, expected: &RunManifest) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        let path = root.join("manifest.json");
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let found: RunManifest = serde_json::from_str(&text).map_err(|e| TrainError::Invalid {
            path: path.clone(),
            field: "manifest".into(),
            message: e.to_string(),
        })?;
        let mismatch = |field: &str, a: String, b: String| TrainError::Invalid {
            path: path.clone(),
            field: field.into(),
            message: format!("the run has {a}, this invocation has {b}; resume needs the same"),
        };
        if found.dataset_fingerprint != expected.dataset_fingerprint {
            return Err(mismatch(
                "dataset_fingerprint",
                found.dataset_fingerprint,
                expected.dataset_fingerprint.clone(),
            ));
        }
        if let Some((field, a, b)) = first_difference("config".into(), &found.config, &expected.config) {
            return Err(mismatch(&field, a, b));
        }
        if found.seed != expected.seed {
            return Err(mismatch(
                "seed",
                found.seed.to_string(),
                expected.seed.to_string(),
            ));
        }
        Ok(Self { root })
    }

    /// The directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// A path inside the run.
    pub fn path(&self, rel: impl AsRef<Path>) -> PathBuf {
        self.root.join(rel)
    }
}

/// The first place where two JSON values differ: its path (`config.augment.crop_shift_px`,
/// `config.networks[2]`) and the two values there, so that a refused resume names the setting.
fn first_difference(
    path: String,
    a: &serde_json::Value,
    b: &serde_json::Value,
) -> Option<(String, String, String)> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let null = Value::Null;
                first_difference(
                    format!("{path}.{k}"),
                    x.get(k).unwrap_or(&null),
                    y.get(k).unwrap_or(&null),
                )
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (u, v))| first_difference(format!("{path}[{i}]"), u, v)),
        _ if a == b => None,
        _ => Some((path, a.to_string(), b.to_string())),
    }
}

/// Writes `bytes` to `path` atomically (creating its directory): temporary sibling, fsync, rename,
/// directory fsync — readers see the old file or the new one, never a torn one. The one
/// implementation is `gcda_nn::checkpoint::write_atomic`, shared with the checkpoints.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    gcda_nn::checkpoint::write_atomic(path, bytes).map_err(|e| match e {
        gcda_nn::NnError::Io { path, source } => TrainError::Io { path, source },
        other => TrainError::Invalid {
            path: path.to_path_buf(),
            field: "write".into(),
            message: other.to_string(),
        },
    })
}

/// SHA-256 over every file of a directory (a dataset, a run; sorted relative paths, sizes and contents),
/// as `sha256:<hex>`. Two directories with the same fingerprint hold the same bytes.
pub fn dataset_fingerprint(root: &Path) -> Result<String> {
    let mut files = Vec::new();
    collect_files(root, root, &mut files)?;
    files.sort();
    let mut h = Sha256::new();
    for rel in &files {
        let p = root.join(rel);
        let bytes = std::fs::read(&p).map_err(io(&p))?;
        h.update(rel.to_string_lossy().as_bytes());
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(&bytes);
    }
    let hex: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    Ok(format!("sha256:{hex}"))
}

fn collect_files(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    for entry in std::fs::read_dir(dir).map_err(io(dir))? {
        let entry = entry.map_err(io(dir))?;
        let p = entry.path();
        let name = entry.file_name();
        if name.to_string_lossy().starts_with('.') {
            continue; // temporaries and lock files
        }
        let ty = entry.file_type().map_err(io(&p))?;
        if ty.is_dir() {
            collect_files(root, &p, out)?;
        } else if ty.is_file() {
            out.push(p.strip_prefix(root).unwrap_or(&p).to_path_buf());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(fp: &str) -> RunManifest {
        RunManifest {
            gcda_version: "0".into(),
            git_commit: GIT_COMMIT.into(),
            dataset: "d".into(),
            dataset_fingerprint: fp.into(),
            seed: 1,
            config: serde_json::json!({"epochs": 3}),
        }
    }

    #[test]
    fn create_refuses_an_existing_run_and_resume_checks_it() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::create(dir.path(), &manifest("a")).unwrap();
        assert!(run.path("curves").is_dir());
        let err = RunDir::create(dir.path(), &manifest("a"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("--resume"), "{err}");
        RunDir::resume(dir.path(), &manifest("a")).unwrap();
        // A dataset directory and a folder of other files are refused; a new folder is not.
        let data = dir.path().join("data");
        write_atomic(&data.join("meta/info.json"), b"{}").unwrap();
        let err = RunDir::create(&data, &manifest("a")).unwrap_err().to_string();
        assert!(err.contains("dataset directory"), "{err}");
        let other = dir.path().join("other");
        write_atomic(&other.join("notes.txt"), b"mine").unwrap();
        let err = RunDir::create(&other, &manifest("a")).unwrap_err().to_string();
        assert!(err.contains("not empty") && err.contains("other"), "{err}");
        assert_eq!(std::fs::read(other.join("notes.txt")).unwrap(), b"mine");
        RunDir::create(dir.path().join("new"), &manifest("a")).unwrap();
        let err = RunDir::resume(dir.path(), &manifest("b"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("dataset_fingerprint"), "{err}");
    }

    #[test]
    fn fingerprint_changes_with_content() {
        let dir = tempfile::tempdir().unwrap();
        write_atomic(&dir.path().join("meta/info.json"), b"{}").unwrap();
        write_atomic(&dir.path().join("data/x.parquet"), b"abc").unwrap();
        let a = dataset_fingerprint(dir.path()).unwrap();
        assert_eq!(a, dataset_fingerprint(dir.path()).unwrap());
        write_atomic(&dir.path().join("data/x.parquet"), b"abd").unwrap();
        assert_ne!(a, dataset_fingerprint(dir.path()).unwrap());
        assert!(a.starts_with("sha256:"));
    }
}
