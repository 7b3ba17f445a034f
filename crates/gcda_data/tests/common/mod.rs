//! Shared helpers of the integration tests.
#![allow(dead_code, missing_docs, clippy::unwrap_used, clippy::expect_used)]

use gcda_data::synth::{self, SynthConfig};
use gcda_data::{DatasetConfig, DatasetWriter, Episode, ImageKind, WriterOptions};
use gcda_types::Resolution;
use std::path::Path;

/// Small images so tests stay fast.
pub fn small_synth() -> SynthConfig {
    SynthConfig {
        image: Resolution::new(32, 18),
        fovea: Some(Resolution::new(16, 12)),
        raw: Resolution::new(128, 72),
    }
}

pub fn small_config() -> DatasetConfig {
    let s = small_synth();
    DatasetConfig {
        fps: 5,
        robot_type: Some("dual_ur5".into()),
        image_kind: ImageKind::Global,
        image_size: s.image,
        fovea_size: s.fovea,
        fovea_margin: 0,
        preset: None,
        raw_size: Some(s.raw),
        collection: Default::default(),
    }
}

pub fn episodes(n: usize, first_seed: u64) -> Vec<Episode> {
    (0..n)
        .map(|k| synth::episode(first_seed + k as u64, 5 + 2 * k, &small_synth()))
        .collect()
}

/// Writes `eps` into a new dataset at `root`.
pub fn write(root: &Path, eps: &[Episode], options: WriterOptions) {
    let mut w = DatasetWriter::create(root, small_config(), options).unwrap();
    for e in eps {
        w.append_episode(e).unwrap();
    }
    w.finish().unwrap();
}

pub fn copy_dir(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).unwrap();
    for e in std::fs::read_dir(src).unwrap() {
        let e = e.unwrap();
        let to = dst.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &to);
        } else {
            std::fs::copy(e.path(), &to).unwrap();
            let mut p = std::fs::metadata(&to).unwrap().permissions();
            #[allow(clippy::permissions_set_readonly_false)]
            p.set_readonly(false);
            std::fs::set_permissions(&to, p).unwrap();
        }
    }
}

/// Every file under `root`, relative, sorted.
pub fn files(root: &Path) -> Vec<String> {
    fn walk(base: &Path, dir: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let e = e.unwrap();
            if e.file_type().unwrap().is_dir() {
                walk(base, &e.path(), out);
            } else {
                out.push(e.path().strip_prefix(base).unwrap().to_string_lossy().to_string());
            }
        }
    }
    let mut out = Vec::new();
    walk(root, root, &mut out);
    out.sort();
    out
}
