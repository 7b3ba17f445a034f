//! [`validate`]: full check of a dataset (every file, every frame); [`gcda_compat`]: what a
//! (possibly foreign) dataset lacks for GC-DA training, reported separately from reading.

use crate::columns as col;
use crate::error::{DataError, Result};
use crate::meta::{Dtype, FeatureSpec};
use crate::reader::Dataset;
use crate::sampler::{Order, Sampler, SamplerConfig};
use crate::stats::FeatureStats;
use gcda_types::{ActionTypeLabel, SubtaskId};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// How far a timestamp may lie from `frame_index / fps` (LeRobot's `tolerance_s` default).
const TIMESTAMP_TOLERANCE_S: f64 = 1e-4;

/// Checks every file `meta/gcda.json` records (data files included) against its SHA-256: the
/// first step of [`validate`], without decoding a frame. Returns whether there was anything to
/// check (`false`: a dataset not written by gcda records no checksums).
pub fn verify_checksums(root: impl AsRef<Path>) -> Result<bool> {
    verify_dataset_checksums(&Dataset::open(root.as_ref())?)
}

/// [`verify_checksums`] of a dataset already open.
pub fn verify_dataset_checksums(ds: &Dataset) -> Result<bool> {
    match ds.gcda_meta() {
        Some(g) if !g.checksums.is_empty() => {
            crate::reader::verify_checksums(ds.root(), g, true)?;
            Ok(true)
        }
        _ => Ok(false),
    }
}

/// What [`validate`] checked, and what it found worth a warning.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ValidationReport {
    /// Dataset root.
    pub root: PathBuf,
    /// Episodes checked.
    pub episodes: usize,
    /// Frames decoded and checked.
    pub frames: u64,
    /// Data files checked.
    pub data_files: usize,
    /// Images decoded.
    pub images: u64,
    /// Non-fatal findings (no checksums, no stats, ...).
    pub warnings: Vec<String>,
    /// What the dataset lacks for GC-DA training ([`gcda_compat`]); empty for a GC-DA dataset.
    pub gcda_issues: Vec<String>,
}

impl std::fmt::Display for ValidationReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{}: OK: {} episodes, {} frames, {} data files, {} images decoded",
            self.root.display(),
            self.episodes,
            self.frames,
            self.data_files,
            self.images
        )?;
        for w in &self.warnings {
            writeln!(f, "warning: {w}")?;
        }
        for w in &self.gcda_issues {
            writeln!(f, "gcda: {w}")?;
        }
        Ok(())
    }
}

/// Checks everything: the structure ([`Dataset::open`]), then every frame of every data file
/// (decodable, shapes, no NaN/inf, `index`/`episode_index`/`frame_index` consistent with the
/// episodes table, timestamps increasing and equal to `frame_index / fps` within 1e-4 s as LeRobot
/// requires, `action_type` in {-1, 0, 1}, `subtask_index` in the subtasks table). The first hard
/// problem is the error, naming its file and field.
pub fn validate(root: impl AsRef<Path>) -> Result<ValidationReport> {
    let ds = Dataset::open(root.as_ref())?;
    let mut warnings = Vec::new();
    if !verify_dataset_checksums(&ds)? {
        warnings
            .push("no checksums (not written by gcda): byte corruption of values cannot be detected".into());
    }
    let fps = ds.info().fps as f64;
    let images_per_frame = ds
        .info()
        .features
        .data_columns()
        .filter(|(_, f)| f.dtype == Dtype::Image)
        .count() as u64;
    let videos = ds
        .info()
        .features
        .iter()
        .filter(|(_, f)| f.dtype == Dtype::Video)
        .count();
    if videos > 0 {
        warnings.push(format!(
            "{videos} video feature(s) are not checked (gcda reads PNG images only)"
        ));
    }
    let sampler = Sampler::new(
        &ds,
        SamplerConfig {
            order: Order::Sequential,
            ..Default::default()
        },
    )?;
    let (gcda, raw_size) = (ds.gcda_meta().is_some(), ds.gcda_meta().and_then(|g| g.raw_size));
    let mut last_ts: Option<(u64, f64)> = None;
    let has_subtasks = !ds.subtasks().is_empty();
    for r in sampler {
        let r = r?;
        let file = || {
            ds.episode_of(r.index)
                .map(|e| ds.root().join(&e.data_file))
                .unwrap_or_else(|| ds.root().into())
        };
        if let Some((e, t)) = last_ts
            && e == r.episode_index
            && r.timestamp <= t
        {
            return Err(DataError::value(
                file(),
                col::TIMESTAMP,
                r.index,
                format!("{} does not increase (previous frame {t})", r.timestamp),
            ));
        }
        last_ts = Some((r.episode_index, r.timestamp));
        if (r.timestamp - r.frame_index as f64 / fps).abs() > TIMESTAMP_TOLERANCE_S {
            return Err(DataError::value(
                file(),
                col::TIMESTAMP,
                r.index,
                format!(
                    "{} s is not frame_index {} / fps {fps} (tolerance {TIMESTAMP_TOLERANCE_S} s): meta/info.json's fps contradicts the timestamps",
                    r.timestamp, r.frame_index
                ),
            ));
        }
        if r.get(col::ACTION_TYPE).is_some() {
            let v = r.i64(col::ACTION_TYPE).unwrap_or(i64::MIN);
            if ActionTypeLabel::from_i64(v).is_none() {
                return Err(DataError::value(
                    file(),
                    col::ACTION_TYPE,
                    r.index,
                    format!("{v} is not -1, 0 or 1"),
                ));
            }
        }
        // GC-DA's value ranges hold for GC-DA datasets; a foreign dataset's 20-d state may be
        // anything (`gcda_compat` lists what it lacks).
        if gcda {
            r.check_values(&file(), raw_size)?;
        }
        if has_subtasks
            && let Some(s) = r.i64(col::SUBTASK_INDEX)
            && (s < 0 || s as usize >= ds.subtasks().len())
        {
            return Err(DataError::value(
                file(),
                col::SUBTASK_INDEX,
                r.index,
                format!("{s} is not in subtasks.parquet ({} rows)", ds.subtasks().len()),
            ));
        }
    }
    for e in ds.episodes() {
        if let Some(g) = &e.gcda
            && g.goal_frame >= e.length
        {
            return Err(DataError::schema(
                ds.root().join(&e.episodes_file),
                col::EP_GOAL_FRAME,
                format!(
                    "episode {}: goal frame {} >= length {}",
                    e.episode_index, g.goal_frame, e.length
                ),
            ));
        }
    }
    match ds.stored_stats() {
        None => warnings.push(format!(
            "no {} (LeRobot policies need it for normalisation)",
            col::STATS_PATH
        )),
        Some(s) => {
            for (name, f) in ds.info().features.data_columns() {
                if f.dtype == Dtype::String {
                    continue;
                }
                if let Some(st) = s.get(name) {
                    check_feature_stats(&ds.root().join(col::STATS_PATH), name, f, st)?;
                }
                match s.get(name) {
                    None => warnings.push(format!("{}: no stats for '{name}'", col::STATS_PATH)),
                    Some(st) if st.count != ds.len() => warnings.push(format!(
                        "{}: '{name}' count {} != total_frames {}",
                        col::STATS_PATH,
                        st.count,
                        ds.len()
                    )),
                    _ => {}
                }
            }
        }
    }
    Ok(ValidationReport {
        root: ds.root().into(),
        episodes: ds.num_episodes(),
        frames: ds.len(),
        data_files: ds.data_files().len(),
        images: ds.len() * images_per_frame,
        warnings,
        gcda_issues: gcda_compat(&ds).issues,
    })
}

/// Refuses stats that LeRobot would normalise `name` with wrongly: entries of another length
/// than the feature's (3 per image channel), a negative or non-finite spread, a mean outside
/// [min, max].
fn check_feature_stats(path: &Path, name: &str, f: &FeatureSpec, st: &FeatureStats) -> Result<()> {
    let want = if matches!(f.dtype, Dtype::Image | Dtype::Video) {
        3
    } else {
        f.shape.iter().product::<usize>().max(1)
    };
    let bad = |detail: String| Err(DataError::schema(path, name, detail));
    for (key, v) in [
        ("min", &st.min),
        ("max", &st.max),
        ("mean", &st.mean),
        ("std", &st.std),
    ] {
        if v.len() != want {
            return bad(format!("'{key}' has {} entries, the feature {want}", v.len()));
        }
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return bad(format!("'{key}' holds {x} (expected finite numbers)"));
        }
    }
    if let Some(x) = st.std.iter().find(|x| **x < 0.0) {
        return bad(format!("'std' holds {x} (a standard deviation is at least 0)"));
    }
    for k in 0..want {
        let tol = 1e-6 * (1.0 + st.min[k].abs().max(st.max[k].abs()));
        if !(st.min[k] - tol <= st.mean[k] && st.mean[k] <= st.max[k] + tol) {
            return bad(format!(
                "entry {k}: mean {} outside [min {}, max {}]",
                st.mean[k], st.min[k], st.max[k]
            ));
        }
    }
    Ok(())
}

/// What a dataset lacks, or has differently, for GC-DA training.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct CompatReport {
    /// One line per problem.
    pub issues: Vec<String>,
}

impl CompatReport {
    /// True when nothing is missing.
    pub fn is_compatible(&self) -> bool {
        self.issues.is_empty()
    }
}

/// Compares a dataset with what GC-DA training needs (columns, shapes, names from `gcda_types`,
/// labels, subtask names, `meta/gcda.json`). Never fails: a foreign dataset is readable, this only
/// lists the mismatches.
pub fn gcda_compat(ds: &Dataset) -> CompatReport {
    let mut issues = Vec::new();
    let feats = &ds.info().features;
    for name in [col::IMAGE_LEFT, col::IMAGE_RIGHT] {
        match feats.get(name) {
            Some(f) if f.dtype == Dtype::Image => {}
            Some(f) => issues.push(format!(
                "'{name}' is {} (GC-DA needs PNG images, not videos)",
                f.dtype.as_str()
            )),
            None => issues.push(format!("no '{name}' column")),
        }
    }
    match (
        feats.get(col::FOVEA_LEFT).is_some(),
        feats.get(col::FOVEA_RIGHT).is_some(),
    ) {
        (true, false) | (false, true) => issues.push("only one of the two fovea columns exists".into()),
        _ => {}
    }
    for (name, dim, names) in col::vector_columns() {
        match feats.get(name) {
            None => issues.push(format!("no '{name}' column")),
            Some(f) => {
                if f.dtype != Dtype::Float32 || f.shape != [dim] {
                    issues.push(format!(
                        "'{name}' is {} {:?}, GC-DA needs float32 [{dim}]",
                        f.dtype.as_str(),
                        f.shape
                    ));
                } else if f.names_list().as_deref() != Some(names.as_slice()) {
                    let have = f
                        .names_list()
                        .map(|n| n.join(","))
                        .unwrap_or_else(|| "null".into());
                    issues.push(format!(
                        "'{name}' names differ: [{have}] vs GC-DA [{}]",
                        names.join(",")
                    ));
                }
            }
        }
    }
    if !feats.contains(col::ACTION_TYPE) {
        issues.push(format!(
            "no '{}' column: no global/local labels",
            col::ACTION_TYPE
        ));
    }
    if !feats.contains(col::SUBTASK_INDEX) {
        issues.push(format!("no '{}' column", col::SUBTASK_INDEX));
    } else if ds.subtasks().is_empty() {
        issues.push(format!("no {}: subtask names unknown", col::SUBTASKS_PATH));
    } else {
        let bad: Vec<&str> = ds
            .subtasks()
            .iter()
            .filter(|s| s.parse::<SubtaskId>().is_err())
            .map(|s| s.as_str())
            .collect();
        if !bad.is_empty() {
            issues.push(format!("subtasks not known to GC-DA: {}", bad.join(", ")));
        }
    }
    if ds.gcda_meta().is_none() {
        issues.push(format!(
            "no {} (image kind and vision preset unknown)",
            col::GCDA_META_PATH
        ));
    }
    if ds.episodes().iter().any(|e| e.gcda.is_none()) {
        issues.push(
            "episodes table has no gcda/* columns (goal frame, annotation provenance, hard-to-reach case)"
                .into(),
        );
    }
    CompatReport { issues }
}
