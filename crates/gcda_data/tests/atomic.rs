//! Crash safety: a failed or interrupted commit leaves the previous valid dataset; resuming
//! keeps every committed episode.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use gcda_data::{DataError, Dataset, DatasetWriter, FailPoint, WriterOptions, validate};

fn leftovers(parent: &std::path::Path) -> Vec<String> {
    std::fs::read_dir(parent)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.contains(".gcda-"))
        .collect()
}

#[test]
fn failed_commits_leave_the_previous_version() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    let eps = episodes(4, 0);
    write(&root, &eps[..2], WriterOptions::default());
    let before = files(&root);
    let bytes_before: Vec<Vec<u8>> = before
        .iter()
        .map(|f| std::fs::read(root.join(f)).unwrap())
        .collect();

    for fp in [FailPoint::AfterDataFile, FailPoint::BeforeSwap] {
        let mut w = DatasetWriter::open_append(&root, WriterOptions::default()).unwrap();
        w.set_fail_point(Some(fp));
        let e = w.append_episode(&eps[2]).unwrap_err();
        assert!(matches!(e, DataError::Injected(_)), "{e}");
        drop(w);
        assert_eq!(files(&root), before, "{fp:?}");
        let after: Vec<Vec<u8>> = before
            .iter()
            .map(|f| std::fs::read(root.join(f)).unwrap())
            .collect();
        assert_eq!(after, bytes_before, "{fp:?}: files unchanged");
        assert_eq!(Dataset::open(&root).unwrap().num_episodes(), 2);
        assert!(
            leftovers(tmp.path()).is_empty(),
            "{fp:?}: staging removed: {:?}",
            leftovers(tmp.path())
        );
    }

    // The crash window between the two renames: the live path is gone, the previous version
    // is in a hidden sibling; opening says so, and the next writer restores it.
    let mut w = DatasetWriter::open_append(&root, WriterOptions::default()).unwrap();
    w.set_fail_point(Some(FailPoint::BetweenRenames));
    assert!(w.append_episode(&eps[2]).is_err());
    drop(w);
    assert!(!root.exists());
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(
        e.contains("interrupted commit") && e.contains(".gcda-old-"),
        "{e}"
    );
    let mut w = DatasetWriter::open_append(&root, WriterOptions::default()).unwrap();
    assert_eq!(w.committed_episodes(), 2);
    assert_eq!(files(&root), before);
    w.append_episode(&eps[2]).unwrap();
    w.append_episode(&eps[3]).unwrap();
    w.finish().unwrap();
    assert!(leftovers(tmp.path()).is_empty(), "{:?}", leftovers(tmp.path()));
    let report = validate(&root).unwrap();
    assert_eq!(report.episodes, 4);
    let ds = Dataset::open(&root).unwrap();
    for (k, ep) in eps.iter().enumerate() {
        assert_eq!(ds.episode_meta(k).unwrap(), ep.meta);
    }
}

#[test]
fn killed_writer_keeps_committed_episodes_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    let eps = episodes(5, 20);
    // Two episodes per commit: the 3rd episode is buffered when the "process dies".
    let opts = WriterOptions {
        episodes_per_file: 2,
        ..Default::default()
    };
    let mut w = DatasetWriter::create_or_append(&root, small_config(), opts.clone()).unwrap();
    for e in &eps[..3] {
        w.append_episode(e).unwrap();
    }
    assert_eq!(w.committed_episodes(), 2);
    // A second writer is refused while the first one runs...
    assert!(matches!(
        DatasetWriter::open_append(&root, opts.clone()),
        Err(DataError::Conflict { .. })
    ));
    w.abandon(); // no finish: like a SIGKILL (the lock file stays behind, unlocked)
    // A stale staging dir, as a kill during a commit would leave.
    std::fs::create_dir_all(tmp.path().join(".ds.gcda-staging-999-0-0/data")).unwrap();

    let lock = tmp.path().join(".ds.gcda-lock");
    assert!(lock.exists());
    // ...and once it is gone the next one takes over, whatever pid the lock file names: here a
    // running one (pid 1), as after a pid is reused.
    std::fs::write(&lock, "1").unwrap();
    let ds = Dataset::open(&root).unwrap();
    assert_eq!(ds.num_episodes(), 2);
    let mut w = DatasetWriter::create_or_append(&root, small_config(), opts.clone()).unwrap();
    assert!(
        leftovers(tmp.path()).iter().all(|n| n.ends_with("gcda-lock")),
        "{:?}",
        leftovers(tmp.path())
    );
    for e in &eps[2..] {
        w.append_episode(e).unwrap();
    }
    let s = w.finish().unwrap();
    assert_eq!(s.total_episodes, 5);
    assert!(!lock.exists());
    let ds = Dataset::open(&root).unwrap();
    assert_eq!(ds.data_files().len(), 3, "2 + 2 + 1 episodes");
    validate(&root).unwrap();
    for (k, ep) in eps.iter().enumerate() {
        let back = ds.read_episode(k).unwrap();
        assert_eq!(back.meta, ep.meta);
        assert_eq!(back.frames.len(), ep.frames.len());
        assert_eq!(back.frames[1].images, ep.frames[1].images);
    }
    // A different config is refused instead of mixing data.
    let mut other = small_config();
    other.fovea_size = None;
    assert!(matches!(
        DatasetWriter::create_or_append(&root, other, opts),
        Err(DataError::Conflict { .. })
    ));
}
