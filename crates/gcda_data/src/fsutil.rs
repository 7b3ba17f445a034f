//! Crash-safe commits of a dataset directory.
//!
//! A commit builds the complete new version of the dataset in a hidden staging sibling
//! (`.<name>.gcda-staging-*`): unchanged data/episodes files are hard-linked (they are immutable
//! once written), new files written and fsynced. Then the live directory is renamed to
//! `.<name>.gcda-old-*`, the staging directory renamed to the live name, the parent fsynced and
//! the old version deleted. A crash leaves either the previous version or the new one at the live
//! path; in the one window between the two renames the live path is missing and the previous
//! version sits in `.gcda-old-*`: [`recover`] (run by every writer) renames it back.

use crate::digest::sha256_hex;
use crate::error::{DataError, Result};
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static NONCE: AtomicU64 = AtomicU64::new(0);

fn parent_and_name(root: &Path) -> Result<(PathBuf, String)> {
    let conflict = |detail: &str| DataError::Conflict {
        path: root.into(),
        detail: detail.into(),
    };
    let name = root
        .file_name()
        .ok_or_else(|| conflict("the dataset path ends without a folder name (`..` or `/`)"))?
        .to_str()
        .ok_or_else(|| conflict("the dataset's folder name is not UTF-8 text"))?
        .to_string();
    let parent = match root.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Ok((parent, name))
}

fn sibling(root: &Path, kind: &str) -> Result<PathBuf> {
    let (parent, name) = parent_and_name(root)?;
    let n = NONCE.fetch_add(1, Ordering::Relaxed);
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    Ok(parent.join(format!(".{name}.gcda-{kind}-{}-{t}-{n}", std::process::id())))
}

/// Hidden siblings of `root` left by earlier commits: `(staging dirs, old dirs)`.
pub(crate) fn leftovers(root: &Path) -> Result<(Vec<PathBuf>, Vec<PathBuf>)> {
    let (parent, name) = parent_and_name(root)?;
    let (mut staging, mut old) = (Vec::new(), Vec::new());
    let Ok(rd) = fs::read_dir(&parent) else {
        return Ok((staging, old));
    };
    let sp = format!(".{name}.gcda-staging-");
    let op = format!(".{name}.gcda-old-");
    for e in rd.flatten() {
        let n = e.file_name().to_string_lossy().to_string();
        if n.starts_with(&sp) {
            staging.push(e.path());
        } else if n.starts_with(&op) {
            old.push(e.path());
        }
    }
    staging.sort();
    old.sort();
    Ok((staging, old))
}

/// What [`recover`] did.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Recovery {
    /// The previous version that was renamed back to the live path (interrupted swap).
    pub restored: Option<PathBuf>,
    /// Staging/old leftovers deleted.
    pub removed: Vec<PathBuf>,
}

/// Repairs what an interrupted commit left: restores the previous version when the live path is
/// missing, and deletes staging/old leftovers. Call only while no other writer is committing
/// (the writer holds the dataset lock when it calls this).
pub fn recover(root: &Path) -> Result<Recovery> {
    let mut rec = Recovery::default();
    let (staging, mut old) = leftovers(root)?;
    if !root.exists()
        && let Some(prev) = old
            .iter()
            .rev()
            .find(|p| p.join(crate::columns::INFO_PATH).exists())
            .cloned()
    {
        fs::rename(&prev, root)
            .map_err(|e| DataError::io(&prev, format!("rename to {}", root.display()), e))?;
        sync_parent(root)?;
        old.retain(|p| *p != prev);
        rec.restored = Some(prev);
    }
    for p in staging.into_iter().chain(old) {
        fs::remove_dir_all(&p).map_err(|e| DataError::io(&p, "remove leftover", e))?;
        rec.removed.push(p);
    }
    Ok(rec)
}

/// fsyncs a directory (its entries).
pub(crate) fn sync_dir(dir: &Path) -> Result<()> {
    let f = fs::File::open(dir).map_err(|e| DataError::io(dir, "open dir for fsync", e))?;
    f.sync_all().map_err(|e| DataError::io(dir, "fsync dir", e))
}

fn sync_parent(root: &Path) -> Result<()> {
    let (parent, _) = parent_and_name(root)?;
    sync_dir(&parent)
}

/// Writes `bytes` to `path` atomically: into a temporary file beside it, fsynced, renamed over
/// `path`, then the directory fsynced, so a reader (or a run interrupted at any point) sees either
/// the old file or the whole new one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    write_file(&tmp, bytes)?;
    fs::rename(&tmp, path).map_err(|e| DataError::io(path, "rename into place", e))?;
    sync_dir(dir)
}

/// Writes `bytes` to a new file, fsyncs it, and returns its SHA-256 (hex).
pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<String> {
    use std::io::Write;
    let mut f = fs::File::create(path).map_err(|e| DataError::io(path, "create", e))?;
    f.write_all(bytes).map_err(|e| DataError::io(path, "write", e))?;
    f.sync_all().map_err(|e| DataError::io(path, "fsync", e))?;
    Ok(sha256_hex(bytes))
}

pub(crate) fn create_dir_all(p: &Path) -> Result<()> {
    fs::create_dir_all(p).map_err(|e| DataError::io(p, "create dir", e))
}

/// A staging directory for the next version of `root`.
pub(crate) struct Staging {
    pub(crate) dir: PathBuf,
    root: PathBuf,
    done: bool,
}

impl Staging {
    pub(crate) fn new(root: &Path) -> Result<Self> {
        let dir = sibling(root, "staging")?;
        create_dir_all(&dir)?;
        Ok(Self {
            dir,
            root: root.to_path_buf(),
            done: false,
        })
    }

    /// Links (or copies, where hard links fail) `rel` from the live dataset into staging.
    pub(crate) fn link_from_live(&self, rel: &str) -> Result<()> {
        let src = self.root.join(rel);
        let dst = self.dir.join(rel);
        if let Some(p) = dst.parent() {
            create_dir_all(p)?;
        }
        if fs::hard_link(&src, &dst).is_err() {
            fs::copy(&src, &dst).map_err(|e| DataError::io(&src, format!("copy to {}", dst.display()), e))?;
        }
        Ok(())
    }

    /// fsyncs every directory of the staging tree, then swaps it in for the live dataset.
    /// `fail` injects a failure between the two renames (tests).
    pub(crate) fn commit(mut self, fail_between_renames: bool) -> Result<()> {
        sync_tree(&self.dir)?;
        let old = if self.root.exists() {
            let old = sibling(&self.root, "old")?;
            fs::rename(&self.root, &old)
                .map_err(|e| DataError::io(&self.root, format!("rename to {}", old.display()), e))?;
            Some(old)
        } else {
            None
        };
        if fail_between_renames {
            self.done = true; // leave both directories as a crash would
            return Err(DataError::Injected("between renames".into()));
        }
        fs::rename(&self.dir, &self.root)
            .map_err(|e| DataError::io(&self.dir, format!("rename to {}", self.root.display()), e))?;
        self.done = true;
        sync_parent(&self.root)?;
        if let Some(old) = old {
            // Best effort: a leftover old copy is removed by the next writer's `recover`.
            let _ = fs::remove_dir_all(&old);
        }
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.done {
            let _ = fs::remove_dir_all(&self.dir);
        }
    }
}

fn sync_tree(dir: &Path) -> Result<()> {
    for e in fs::read_dir(dir)
        .map_err(|e| DataError::io(dir, "read dir", e))?
        .flatten()
    {
        if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            sync_tree(&e.path())?;
        }
    }
    sync_dir(dir)
}

/// An advisory lock on a dataset path held by one writer: `.<name>.gcda-lock` beside the
/// dataset (the dataset folder itself appears only at the first commit), locked with the
/// operating system's file lock (`flock`) and holding the writer's pid for the message a second
/// writer gets. The system releases the lock when its process ends however it ends, so a killed
/// `collect` never blocks the folder, whatever pid the file names (the file itself stays behind
/// until the next writer takes it over and removes it).
#[derive(Debug)]
pub(crate) struct Lock {
    path: PathBuf,
    /// The locked file; `None` once [`Lock::abandon`]ed.
    file: Option<fs::File>,
}

impl Lock {
    pub(crate) fn acquire(root: &Path) -> Result<Self> {
        use std::io::Write;
        let (parent, name) = parent_and_name(root)?;
        create_dir_all(&parent)?;
        let path = parent.join(format!(".{name}.gcda-lock"));
        // A holder that ends between our open and our lock removes the file: the lock we then
        // get is on a file nobody else can find, so check that the path still names it.
        for _ in 0..8 {
            let mut file = fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(|e| DataError::io(&path, "open lock", e))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(fs::TryLockError::WouldBlock) => {
                    let holder = fs::read_to_string(&path).unwrap_or_default();
                    return Err(DataError::Conflict {
                        path: root.into(),
                        detail: format!(
                            "locked by a running writer (pid {}; lock file {})",
                            holder.trim(),
                            path.display()
                        ),
                    });
                }
                Err(fs::TryLockError::Error(e)) => return Err(DataError::io(&path, "lock", e)),
            }
            if !same_file(&file, &path) {
                continue;
            }
            file.set_len(0)
                .and_then(|()| write!(file, "{}", std::process::id()))
                .map_err(|e| DataError::io(&path, "write lock", e))?;
            return Ok(Self {
                path,
                file: Some(file),
            });
        }
        Err(DataError::Conflict {
            path: root.into(),
            detail: format!("could not take lock {}", path.display()),
        })
    }

    /// Releases the lock as a killed process does, leaving the lock file behind (tests of what
    /// a kill leaves).
    pub(crate) fn abandon(mut self) {
        self.file = None;
        std::mem::forget(self);
    }
}

/// Whether the open `file` is the file `path` names now.
fn same_file(file: &fs::File, path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (file.metadata(), fs::metadata(path)) {
            (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = (file, path);
        true
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        // Remove while still holding the lock, so no writer can lock the file being removed
        // unnoticed (the next one checks that the path still names what it locked).
        let _ = fs::remove_file(&self.path);
    }
}
