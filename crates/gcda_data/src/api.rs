//! Library entry points of the `gcda dataset ...` commands: [`info`], [`stats`],
//! [`compute_stats`], [`view`] (and [`crate::validate()`]).

use crate::error::Result;
use crate::meta::{GcdaMeta, ImageKind};
use crate::reader::Dataset;
use crate::sampler::{Order, Sampler, SamplerConfig};
use crate::stats::{Stats, StatsAcc};
use crate::view::{ViewOptions, contact_sheet};
use gcda_types::RgbImage;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One feature, for display.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FeatureSummary {
    /// Column name.
    pub name: String,
    /// dtype.
    pub dtype: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Entry names, when a flat list.
    pub names: Option<Vec<String>>,
}

/// One episode, for display.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeSummary {
    /// Episode index.
    pub index: u64,
    /// Frames.
    pub length: u64,
    /// Task string.
    pub task: String,
    /// GC-DA subtask name, if recorded.
    pub subtask: Option<String>,
    /// Goal frame, if recorded.
    pub goal_frame: Option<u64>,
    /// Annotation provenance, if recorded.
    pub annotation: Option<String>,
    /// Hard-to-reach case, if recorded.
    pub case: Option<String>,
    /// Simulator seed, if recorded.
    pub seed: Option<u64>,
}

/// What `gcda dataset info` shows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DatasetSummary {
    /// Dataset root.
    pub root: PathBuf,
    /// LeRobot codebase version.
    pub codebase_version: String,
    /// Robot type.
    pub robot_type: Option<String>,
    /// Frames per second.
    pub fps: u32,
    /// Episodes.
    pub total_episodes: u64,
    /// Frames.
    pub total_frames: u64,
    /// Tasks by index.
    pub tasks: Vec<String>,
    /// Subtasks by index.
    pub subtasks: Vec<String>,
    /// Features in column order.
    pub features: Vec<FeatureSummary>,
    /// Data files.
    pub data_files: usize,
    /// Bytes on disk (all files).
    pub size_bytes: u64,
    /// `meta/gcda.json`, if any.
    #[serde(skip)]
    pub gcda: Option<GcdaMeta>,
    /// Image kind from `meta/gcda.json`.
    pub image_kind: Option<ImageKind>,
    /// Vision preset from `meta/gcda.json`.
    pub preset: Option<String>,
    /// Episodes.
    pub episodes: Vec<EpisodeSummary>,
    /// What the dataset lacks for GC-DA training.
    pub gcda_issues: Vec<String>,
}

fn dir_size(p: &Path) -> u64 {
    let Ok(rd) = std::fs::read_dir(p) else { return 0 };
    rd.flatten()
        .map(|e| match e.file_type() {
            Ok(t) if t.is_dir() => dir_size(&e.path()),
            Ok(_) => e.metadata().map(|m| m.len()).unwrap_or(0),
            Err(_) => 0,
        })
        .sum()
}

/// Summary of a dataset (opens and structurally validates it; decodes no frame).
pub fn info(root: impl AsRef<Path>) -> Result<DatasetSummary> {
    let ds = Dataset::open(root)?;
    let name_of = |v: serde_json::Value| v.as_str().map(str::to_string);
    Ok(DatasetSummary {
        root: ds.root().into(),
        codebase_version: ds.info().codebase_version.clone(),
        robot_type: ds.info().robot_type.clone(),
        fps: ds.info().fps,
        total_episodes: ds.num_episodes() as u64,
        total_frames: ds.len(),
        tasks: ds.tasks().to_vec(),
        subtasks: ds.subtasks().to_vec(),
        features: ds
            .info()
            .features
            .iter()
            .map(|(n, f)| FeatureSummary {
                name: n.to_string(),
                dtype: f.dtype.as_str().to_string(),
                shape: f.shape.clone(),
                names: f.names_list(),
            })
            .collect(),
        data_files: ds.data_files().len(),
        size_bytes: dir_size(ds.root()),
        gcda: ds.gcda_meta().cloned(),
        image_kind: ds.gcda_meta().map(|g| g.image_kind),
        preset: ds.gcda_meta().and_then(|g| g.preset.clone()),
        episodes: ds
            .episodes()
            .iter()
            .map(|e| EpisodeSummary {
                index: e.episode_index,
                length: e.length,
                task: e.tasks.join("; "),
                subtask: e.gcda.as_ref().map(|g| g.subtask.clone()),
                goal_frame: e.gcda.as_ref().map(|g| g.goal_frame),
                annotation: e
                    .gcda
                    .as_ref()
                    .and_then(|g| name_of(serde_json::to_value(g.annotation).unwrap_or_default())),
                case: e
                    .gcda
                    .as_ref()
                    .and_then(|g| name_of(serde_json::to_value(g.case).unwrap_or_default())),
                seed: e.gcda.as_ref().and_then(|g| g.seed),
            })
            .collect(),
        gcda_issues: crate::validate::gcda_compat(&ds).issues,
    })
}

impl std::fmt::Display for DatasetSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "dataset   {}", self.root.display())?;
        writeln!(
            f,
            "format    LeRobot {} robot_type={} fps={}",
            self.codebase_version,
            self.robot_type.as_deref().unwrap_or("null"),
            self.fps
        )?;
        writeln!(
            f,
            "size      {} episodes, {} frames, {} data files, {:.1} MiB",
            self.total_episodes,
            self.total_frames,
            self.data_files,
            self.size_bytes as f64 / (1 << 20) as f64
        )?;
        if let Some(k) = self.image_kind {
            writeln!(
                f,
                "gcda      image_kind={k:?} preset={}",
                self.preset.as_deref().unwrap_or("-")
            )?;
        }
        writeln!(f, "tasks     {}", self.tasks.join(" | "))?;
        if !self.subtasks.is_empty() {
            writeln!(f, "subtasks  {}", self.subtasks.join(", "))?;
        }
        writeln!(f, "features")?;
        for ft in &self.features {
            writeln!(f, "  {:<34} {:<8} {:?}", ft.name, ft.dtype, ft.shape)?;
        }
        writeln!(f, "episodes")?;
        for e in &self.episodes {
            writeln!(
                f,
                "  {:>5} len={:<5} {} {} goal={} {} {} seed={}",
                e.index,
                e.length,
                e.task,
                e.subtask.as_deref().unwrap_or("-"),
                e.goal_frame.map(|g| g.to_string()).unwrap_or("-".into()),
                e.annotation.as_deref().unwrap_or("-"),
                e.case.as_deref().unwrap_or("-"),
                e.seed.map(|s| s.to_string()).unwrap_or("-".into()),
            )?;
        }
        for i in &self.gcda_issues {
            writeln!(f, "gcda: {i}")?;
        }
        Ok(())
    }
}

/// The dataset's stats: `meta/stats.json` when present, computed from the frames otherwise.
pub fn stats(root: impl AsRef<Path>) -> Result<Stats> {
    let ds = Dataset::open(root)?;
    match ds.stored_stats() {
        Some(s) => Ok(s.clone()),
        None => Ok(compute_stats_acc(&ds)?.finish()),
    }
}

/// Recomputes the stats from every frame (what the writer would store).
pub fn compute_stats(root: impl AsRef<Path>) -> Result<Stats> {
    let ds = Dataset::open(root)?;
    Ok(compute_stats_acc(&ds)?.finish())
}

pub(crate) fn compute_stats_acc(ds: &Dataset) -> Result<StatsAcc> {
    let mut acc = StatsAcc::new(&ds.info().features);
    for r in Sampler::new(
        ds,
        SamplerConfig {
            order: Order::Sequential,
            ..Default::default()
        },
    )? {
        let r = r?;
        acc.push_record(&r);
    }
    Ok(acc)
}

/// Contact sheet of one episode (see [`crate::view::contact_sheet`]).
pub fn view(root: impl AsRef<Path>, episode: usize, opts: &ViewOptions) -> Result<RgbImage> {
    let ds = Dataset::open(root)?;
    contact_sheet(&ds, episode, opts)
}
