//! [`Dataset`]: open and validate a LeRobot v3.0 dataset's metadata; [`FrameReader`]: random
//! access to frames (one row group decoded per miss, cached per reader).
//!
//! `Dataset::open` checks the structure without decoding frames: `info.json` (version, features),
//! `tasks.parquet`, every episodes file (episode order, contiguous index ranges), and the footer
//! of every data file (schema = features exactly, row counts, byte ranges inside the file). Frame
//! values (NaN, image bytes, per-row indices) are checked when a frame is read, and for all frames
//! by [`crate::validate()`].

use crate::columns as col;
use crate::digest;
use crate::error::{DataError, Result, guard};
use crate::frame::{Episode, EpisodeMeta};
use crate::meta::{Dtype, FeatureSpec, GcdaMeta, Info, read_json};
use crate::pq;
use crate::record::{Record, Value};
use crate::stats::{self, Stats};
use arrow_array::{Array, RecordBatch};
use gcda_types::{AnnotationProvenance, HardToReachCase, SubtaskId};
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder,
};
use parquet::file::metadata::PageIndexPolicy;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// GC-DA facts of one episode (from the `gcda/*` episodes columns).
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeGcda {
    /// Subtask name (`reach-right`).
    pub subtask: String,
    /// Goal frame.
    pub goal_frame: u64,
    /// Annotation provenance.
    pub annotation: AnnotationProvenance,
    /// Hard-to-reach case.
    pub case: HardToReachCase,
    /// Simulator seed.
    pub seed: Option<u64>,
}

/// One row of the episodes table.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeInfo {
    /// `episode_index`.
    pub episode_index: u64,
    /// Task strings.
    pub tasks: Vec<String>,
    /// Number of frames.
    pub length: u64,
    /// Data file holding the episode, relative to the root.
    pub data_file: String,
    /// First global frame index.
    pub from_index: u64,
    /// One past the last global frame index.
    pub to_index: u64,
    /// Episodes file this row came from, relative to the root.
    pub episodes_file: String,
    /// GC-DA columns, when present.
    pub gcda: Option<EpisodeGcda>,
}

#[derive(Debug)]
pub(crate) struct DataFile {
    pub(crate) rel: String,
    pub(crate) path: PathBuf,
    pub(crate) start: u64,
    pub(crate) rows: u64,
    /// Row offsets of row groups inside the file, plus the row count at the end.
    pub(crate) rg_starts: Vec<u64>,
    pub(crate) meta: ArrowReaderMetadata,
    /// Arrow root column index by name.
    pub(crate) col_idx: HashMap<String, usize>,
}

#[derive(Debug)]
struct Inner {
    root: PathBuf,
    info: Info,
    gcda: Option<GcdaMeta>,
    tasks: Vec<String>,
    subtasks: Vec<String>,
    episodes: Vec<EpisodeInfo>,
    episodes_files: Vec<String>,
    files: Vec<DataFile>,
    stats: Option<Stats>,
}

/// An opened dataset: validated metadata and the index of its data files. Cheap to clone and
/// shareable across threads; frames are read through [`Dataset::reader`].
#[derive(Debug, Clone)]
pub struct Dataset {
    inner: Arc<Inner>,
}

fn list_parquet(root: &Path, dir: &str) -> Result<Vec<String>> {
    let base = root.join(dir);
    let mut out = Vec::new();
    let rd = match std::fs::read_dir(&base) {
        Ok(r) => r,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(DataError::io(&base, "read dir", e)),
    };
    for sub in rd.flatten() {
        if !sub.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            continue;
        }
        let sub_name = sub.file_name().to_string_lossy().to_string();
        let rd2 = std::fs::read_dir(sub.path()).map_err(|e| DataError::io(sub.path(), "read dir", e))?;
        for f in rd2.flatten() {
            let n = f.file_name().to_string_lossy().to_string();
            if n.ends_with(".parquet") && f.file_type().map(|t| t.is_file()).unwrap_or(false) {
                out.push(format!("{dir}/{sub_name}/{n}"));
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Formats LeRobot's `data_path` template (`{chunk_index:03d}`, `{file_index:03d}`).
pub(crate) fn format_template(t: &str, chunk: u64, file: u64) -> String {
    let mut out = String::new();
    let mut rest = t;
    while let Some(s) = rest.find('{') {
        out.push_str(&rest[..s]);
        let Some(e) = rest[s..].find('}') else {
            out.push_str(&rest[s..]);
            return out;
        };
        let inner = &rest[s + 1..s + e];
        let (name, spec) = inner.split_once(':').unwrap_or((inner, ""));
        let v = match name {
            "chunk_index" => chunk,
            "file_index" => file,
            _ => {
                out.push_str(&rest[s..s + e + 1]);
                rest = &rest[s + e + 1..];
                continue;
            }
        };
        let width: usize = spec
            .trim_end_matches('d')
            .trim_start_matches('0')
            .parse()
            .unwrap_or(0);
        out.push_str(&format!("{v:0width$}"));
        rest = &rest[s + e + 1..];
    }
    out.push_str(rest);
    out
}

fn parse_chunk_file(rel: &str) -> Option<(u64, u64)> {
    let mut parts = rel.rsplit('/');
    let f = parts
        .next()?
        .strip_prefix("file-")?
        .strip_suffix(".parquet")?
        .parse()
        .ok()?;
    let c = parts.next()?.strip_prefix("chunk-")?.parse().ok()?;
    Some((c, f))
}

fn read_index_table(path: &Path, index_col: &str, what: &str) -> Result<Vec<String>> {
    let batches = pq::read_table(path, what)?;
    let mut pairs = Vec::new();
    for b in &batches {
        let idx = pq::i64_column(b, index_col, path)?;
        let text_col = ["__index_level_0__", "task", "subtask"]
            .into_iter()
            .find(|c| b.column_by_name(c).is_some())
            .ok_or_else(|| {
                DataError::schema(
                    path,
                    "__index_level_0__",
                    "no text column (__index_level_0__ or task)",
                )
            })?;
        let text = pq::str_column(b, text_col, path)?;
        pairs.extend(idx.into_iter().zip(text));
    }
    pairs.sort_by_key(|(i, _)| *i);
    for (k, (i, _)) in pairs.iter().enumerate() {
        if *i != k as i64 {
            return Err(DataError::order(
                path,
                format!(
                    "{index_col} values are not 0..{}: found {i} at position {k}",
                    pairs.len()
                ),
            ));
        }
    }
    Ok(pairs.into_iter().map(|(_, t)| t).collect())
}

fn parse_enum<T: for<'de> serde::Deserialize<'de>>(s: &str, path: &Path, field: &str) -> Result<T> {
    serde_json::from_value(serde_json::Value::String(s.to_string()))
        .map_err(|_| DataError::schema(path, field, format!("unknown value '{s}'")))
}

fn read_episodes_file(path: &Path, rel: &str, data_path: &str) -> Result<Vec<EpisodeInfo>> {
    let batches = pq::read_table(path, "LeRobot episodes table")?;
    let mut out = Vec::new();
    for b in &batches {
        let ep = pq::i64_column(b, col::EPISODE_INDEX, path)?;
        let tasks = pq::list_str_column(b, "tasks", path)?;
        let len = pq::i64_column(b, "length", path)?;
        let chunk = pq::i64_column(b, "data/chunk_index", path)?;
        let file = pq::i64_column(b, "data/file_index", path)?;
        let from = pq::i64_column(b, "dataset_from_index", path)?;
        let to = pq::i64_column(b, "dataset_to_index", path)?;
        let g_sub = pq::opt_str_column(b, col::EP_SUBTASK, path)?;
        let g_goal = pq::opt_i64_column(b, col::EP_GOAL_FRAME, path)?;
        let g_ann = pq::opt_str_column(b, col::EP_ANNOTATION, path)?;
        let g_case = pq::opt_str_column(b, col::EP_CASE, path)?;
        let g_seed = pq::opt_i64_column(b, col::EP_SEED, path)?;
        for i in 0..b.num_rows() {
            let nonneg = |v: i64, field: &str| -> Result<u64> {
                u64::try_from(v)
                    .map_err(|_| DataError::schema(path, field, format!("negative value {v} in row {i}")))
            };
            let gcda = match (&g_sub, &g_goal, &g_ann, &g_case) {
                (Some(s), Some(g), Some(a), Some(c)) => Some(EpisodeGcda {
                    subtask: s[i].clone(),
                    goal_frame: nonneg(g[i].unwrap_or(0), col::EP_GOAL_FRAME)?,
                    annotation: parse_enum(&a[i], path, col::EP_ANNOTATION)?,
                    case: parse_enum(&c[i], path, col::EP_CASE)?,
                    seed: g_seed.as_ref().and_then(|s| s[i]).map(|s| s as u64),
                }),
                _ => None,
            };
            out.push(EpisodeInfo {
                episode_index: nonneg(ep[i], col::EPISODE_INDEX)?,
                tasks: tasks[i].clone(),
                length: nonneg(len[i], "length")?,
                data_file: format_template(
                    data_path,
                    nonneg(chunk[i], "data/chunk_index")?,
                    nonneg(file[i], "data/file_index")?,
                ),
                from_index: nonneg(from[i], "dataset_from_index")?,
                to_index: nonneg(to[i], "dataset_to_index")?,
                episodes_file: rel.to_string(),
                gcda,
            });
        }
    }
    Ok(out)
}

/// Checks the files recorded in `gcda.json`: metadata files only, or (`all`) data files too.
pub(crate) fn verify_checksums(root: &Path, g: &GcdaMeta, all: bool) -> Result<()> {
    for (rel, want) in &g.checksums {
        let p = root.join(rel);
        if !p.exists() {
            return Err(DataError::missing(
                &p,
                format!("file recorded in {}", col::GCDA_META_PATH),
            ));
        }
        if !all && rel.starts_with("data/") {
            continue;
        }
        let found = digest::sha256_file(&p)?;
        if found != *want {
            return Err(DataError::Checksum {
                path: p,
                expected: want.clone(),
                found,
            });
        }
    }
    Ok(())
}

fn open_data_file(root: &Path, rel: &str, info: &Info, start: u64) -> Result<DataFile> {
    let path = root.join(rel);
    let file = std::fs::File::open(&path).map_err(|e| DataError::io(&path, "open", e))?;
    let file_len = file
        .metadata()
        .map_err(|e| DataError::io(&path, "stat", e))?
        .len();
    let meta = guard(&path, "footer", || {
        let opts = ArrowReaderOptions::new().with_page_index_policy(PageIndexPolicy::Optional);
        ArrowReaderMetadata::load(&file, opts).map_err(|e| DataError::parquet(&path, e))
    })?;
    let schema = meta.schema().clone();
    let mut col_idx = HashMap::new();
    for (i, f) in schema.fields().iter().enumerate() {
        col_idx.insert(f.name().clone(), i);
    }
    for (name, spec) in info.features.data_columns() {
        let Some(&i) = col_idx.get(name) else {
            return Err(DataError::schema(
                &path,
                name,
                "feature of info.json is missing from the data file",
            ));
        };
        pq::check_type(spec, schema.field(i).data_type()).map_err(|d| DataError::schema(&path, name, d))?;
    }
    if let Some(extra) = schema.fields().iter().find(|f| {
        info.features
            .get(f.name())
            .is_none_or(|s| s.dtype == Dtype::Video)
    }) {
        return Err(DataError::schema(
            &path,
            extra.name(),
            "column is not a (non-video) feature of info.json (LeRobot fails on extra columns)",
        ));
    }
    let md = meta.metadata();
    let mut rg_starts = vec![0u64];
    for rg in md.row_groups() {
        if rg.num_rows() < 0 {
            return Err(DataError::parquet(&path, "negative row count in row group"));
        }
        for c in rg.columns() {
            // `byte_range` panics on negative offsets (corrupt footers carry any value).
            let start = c.dictionary_page_offset().unwrap_or(c.data_page_offset());
            if start < 0 || c.compressed_size() < 0 {
                return Err(DataError::parquet(
                    &path,
                    format!(
                        "column chunk {} has a negative offset or size (corrupt footer)",
                        c.column_path()
                    ),
                ));
            }
            let (s, l) = c.byte_range();
            if s.checked_add(l).is_none_or(|e| e > file_len) {
                return Err(DataError::parquet(
                    &path,
                    format!(
                        "column chunk {} extends past the end of the file (truncated?)",
                        c.column_path()
                    ),
                ));
            }
        }
        let last = *rg_starts.last().unwrap_or(&0);
        rg_starts.push(last + rg.num_rows() as u64);
    }
    let rows = *rg_starts.last().unwrap_or(&0);
    if md.file_metadata().num_rows() != rows as i64 {
        return Err(DataError::parquet(
            &path,
            format!(
                "footer says {} rows, row groups hold {rows}",
                md.file_metadata().num_rows()
            ),
        ));
    }
    Ok(DataFile {
        rel: rel.to_string(),
        path,
        start,
        rows,
        rg_starts,
        meta,
        col_idx,
    })
}

impl Dataset {
    /// Opens and structurally validates the dataset at `root`.
    pub fn open(root: impl AsRef<Path>) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        if root.exists() && !root.is_dir() {
            return Err(DataError::Conflict {
                path: root,
                detail: "a file, not a dataset directory".into(),
            });
        }
        if !root.is_dir() {
            let (_, old) = crate::fsutil::leftovers(&root).unwrap_or_default();
            if let Some(prev) = old.first() {
                return Err(DataError::Missing {
                    path: root,
                    what: format!(
                        "dataset directory (an interrupted commit left the previous version at {}; reopening it with a writer, or gcda_data::recover, restores it)",
                        prev.display()
                    ),
                });
            }
            return Err(DataError::missing(&root, "dataset directory"));
        }
        let info_path = root.join(col::INFO_PATH);
        let info = Info::load(&root)?;
        if info.codebase_version != col::CODEBASE_VERSION {
            return Err(DataError::schema(
                &info_path,
                "codebase_version",
                format!(
                    "is '{}', only '{}' is supported",
                    info.codebase_version,
                    col::CODEBASE_VERSION
                ),
            ));
        }
        for a in col::AUTOMATIC {
            let Some(f) = info.features.get(a) else {
                return Err(DataError::schema(
                    &info_path,
                    format!("features.{a}"),
                    "automatic LeRobot column is missing",
                ));
            };
            let ok = if a == col::TIMESTAMP {
                matches!(f.dtype, Dtype::Float32 | Dtype::Float64)
            } else {
                matches!(f.dtype, Dtype::Int64 | Dtype::Int32)
            };
            if !ok || f.numel() != 1 {
                return Err(DataError::schema(
                    &info_path,
                    format!("features.{a}"),
                    format!("is {} {:?}", f.dtype.as_str(), f.shape),
                ));
            }
        }
        for (n, f) in info.features.iter() {
            if f.shape.is_empty() || f.numel() == 0 {
                return Err(DataError::schema(
                    &info_path,
                    format!("features.{n}.shape"),
                    format!("{:?} is empty", f.shape),
                ));
            }
            if f.dtype == Dtype::Image && (f.shape.len() != 3 || f.shape[2] != 3) {
                return Err(DataError::schema(
                    &info_path,
                    format!("features.{n}.shape"),
                    format!("image shape {:?} is not [H, W, 3]", f.shape),
                ));
            }
        }
        if info.chunks_size == 0 {
            return Err(DataError::schema(&info_path, "chunks_size", "is 0"));
        }
        if info.fps == 0 {
            return Err(DataError::schema(
                &info_path,
                "fps",
                "is 0 (timestamps are frame_index / fps; LeRobot refuses it too)",
            ));
        }
        let gcda = GcdaMeta::load(&root)?;
        if let Some(g) = &gcda {
            verify_checksums(&root, g, false)?;
        }
        let tasks = read_index_table(
            &root.join(col::TASKS_PATH),
            col::TASK_INDEX,
            "LeRobot tasks table",
        )?;
        let sub_path = root.join(col::SUBTASKS_PATH);
        let subtasks = if sub_path.exists() {
            read_index_table(&sub_path, "subtask_index", "subtasks table")?
        } else {
            Vec::new()
        };

        let episodes_files = list_parquet(&root, col::EPISODES_DIR)?;
        if episodes_files.is_empty() {
            return Err(DataError::missing(
                root.join(col::EPISODES_DIR).join("chunk-000/file-000.parquet"),
                "LeRobot episodes table",
            ));
        }
        let mut episodes = Vec::new();
        for rel in &episodes_files {
            episodes.extend(read_episodes_file(&root.join(rel), rel, &info.data_path)?);
        }
        let mut expect_from = 0u64;
        for (k, e) in episodes.iter().enumerate() {
            let p = root.join(&e.episodes_file);
            let later = episodes[k..].iter().any(|x| x.episode_index == k as u64);
            if e.episode_index > k as u64 && !later {
                return Err(DataError::order(
                    &p,
                    format!(
                        "episode_index {} at position {k}: episodes {k}..{} are missing (a deleted episodes file?)",
                        e.episode_index, e.episode_index
                    ),
                ));
            }
            if e.episode_index != k as u64 {
                return Err(DataError::order(
                    &p,
                    format!(
                        "episode_index {} at position {k}: episodes out of order",
                        e.episode_index
                    ),
                ));
            }
            if e.from_index != expect_from {
                let after = if k == 0 {
                    "the first episode starts at frame 0".to_string()
                } else {
                    format!("episode {} ends at frame {expect_from}", k - 1)
                };
                return Err(DataError::order(
                    &p,
                    format!(
                        "episode {k}: dataset_from_index is {}, expected {expect_from} ({after}: episodes follow each other without gaps)",
                        e.from_index
                    ),
                ));
            }
            if e.to_index < e.from_index || e.to_index - e.from_index != e.length {
                return Err(DataError::order(
                    &p,
                    format!(
                        "episode {k}: dataset_to_index {} - dataset_from_index {} is not its length {}",
                        e.to_index, e.from_index, e.length
                    ),
                ));
            }
            if e.length == 0 {
                return Err(DataError::order(&p, format!("episode {k} has length 0")));
            }
            if let Some(ti) = e.tasks.iter().find(|t| !tasks.contains(t)) {
                return Err(DataError::schema(
                    &p,
                    "tasks",
                    format!("episode {k}: task '{ti}' is not in tasks.parquet"),
                ));
            }
            expect_from = e.to_index;
        }
        if episodes.len() as u64 != info.total_episodes || expect_from != info.total_frames {
            return Err(DataError::order(
                &info_path,
                format!(
                    "total_episodes {} / total_frames {} but the episodes tables hold {} episodes / {} frames",
                    info.total_episodes,
                    info.total_frames,
                    episodes.len(),
                    expect_from
                ),
            ));
        }
        // LeRobot's splits are episode ranges `start:end` (end exclusive) within the dataset.
        for (name, range) in &info.splits {
            let bounds = range.as_str().and_then(|r| {
                let (a, b) = r.split_once(':')?;
                Some((a.trim().parse::<u64>().ok()?, b.trim().parse::<u64>().ok()?))
            });
            match bounds {
                Some((a, b)) if a <= b && b <= info.total_episodes => {}
                _ => {
                    return Err(DataError::schema(
                        &info_path,
                        "splits",
                        format!(
                            "split '{name}' is {range}: expected \"start:end\", episode indices with start <= end <= total_episodes ({})",
                            info.total_episodes
                        ),
                    ));
                }
            }
        }

        let data_files = list_parquet(&root, col::DATA_DIR)?;
        if data_files.is_empty() {
            return Err(DataError::missing(
                root.join("data/chunk-000/file-000.parquet"),
                "LeRobot data file",
            ));
        }
        let mut files = Vec::new();
        let mut start = 0;
        for rel in &data_files {
            let f = open_data_file(&root, rel, &info, start)?;
            start += f.rows;
            files.push(f);
        }
        for e in &episodes {
            if !files.iter().any(|f| f.rel == e.data_file) {
                return Err(DataError::missing(
                    root.join(&e.data_file),
                    format!("data file of episode {}", e.episode_index),
                ));
            }
        }
        if start != info.total_frames {
            return Err(DataError::order(
                &info_path,
                format!(
                    "total_frames is {} but the data files hold {start} rows",
                    info.total_frames
                ),
            ));
        }
        for e in &episodes {
            let p = root.join(&e.episodes_file);
            let Some(f) = files.iter().find(|f| f.rel == e.data_file) else {
                return Err(DataError::missing(
                    root.join(&e.data_file),
                    format!("data file of episode {}", e.episode_index),
                ));
            };
            if e.from_index < f.start || e.to_index > f.start + f.rows {
                return Err(DataError::order(
                    &p,
                    format!(
                        "episode {} spans index {}..{} but {} holds {}..{}",
                        e.episode_index,
                        e.from_index,
                        e.to_index,
                        e.data_file,
                        f.start,
                        f.start + f.rows
                    ),
                ));
            }
        }
        let stats_path = root.join(col::STATS_PATH);
        let stats = if stats_path.exists() {
            let v: serde_json::Value = read_json(&stats_path, "stats")?;
            Some(stats::stats_from_json(&stats_path, &v, &info.features)?)
        } else {
            None
        };
        Ok(Self {
            inner: Arc::new(Inner {
                root,
                info,
                gcda,
                tasks,
                subtasks,
                episodes,
                episodes_files,
                files,
                stats,
            }),
        })
    }

    /// The dataset root.
    pub fn root(&self) -> &Path {
        &self.inner.root
    }
    /// `meta/info.json`.
    pub fn info(&self) -> &Info {
        &self.inner.info
    }
    /// `meta/gcda.json`, when the dataset has one.
    pub fn gcda_meta(&self) -> Option<&GcdaMeta> {
        self.inner.gcda.as_ref()
    }
    /// Task strings by `task_index`.
    pub fn tasks(&self) -> &[String] {
        &self.inner.tasks
    }
    /// Subtask names by `subtask_index` (empty without `meta/subtasks.parquet`).
    pub fn subtasks(&self) -> &[String] {
        &self.inner.subtasks
    }
    /// The episodes table.
    pub fn episodes(&self) -> &[EpisodeInfo] {
        &self.inner.episodes
    }
    /// Number of episodes.
    pub fn num_episodes(&self) -> usize {
        self.inner.episodes.len()
    }
    /// Number of frames (`total_frames`).
    pub fn len(&self) -> u64 {
        self.inner.info.total_frames
    }
    /// Whether the dataset has no frames.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// `meta/stats.json`, when present.
    pub fn stored_stats(&self) -> Option<&Stats> {
        self.inner.stats.as_ref()
    }
    /// Data file paths relative to the root, in index order.
    pub fn data_files(&self) -> Vec<String> {
        self.inner.files.iter().map(|f| f.rel.clone()).collect()
    }
    /// Row groups per data file (for diagnostics and benchmarks).
    pub fn row_groups(&self) -> Vec<usize> {
        self.inner.files.iter().map(|f| f.rg_starts.len() - 1).collect()
    }
    /// Features the reader decodes (every non-video feature).
    pub fn readable_features(&self) -> Vec<(String, FeatureSpec)> {
        self.inner
            .info
            .features
            .data_columns()
            .map(|(n, f)| (n.to_string(), f.clone()))
            .collect()
    }

    pub(crate) fn files(&self) -> &[DataFile] {
        &self.inner.files
    }

    /// Files never rewritten by a commit (data and episodes files), relative to the root.
    pub(crate) fn immutable_files(&self) -> Vec<String> {
        self.data_files()
            .into_iter()
            .chain(self.inner.episodes_files.iter().cloned())
            .collect()
    }

    /// Largest `chunk * chunks_size + file` number among data/episodes files.
    pub(crate) fn max_file_number(&self) -> Option<u64> {
        let cs = self.inner.info.chunks_size;
        self.immutable_files()
            .iter()
            .filter_map(|r| parse_chunk_file(r))
            .map(|(c, f)| c * cs + f)
            .max()
    }

    /// The episode holding global frame `index`.
    pub fn episode_of(&self, index: u64) -> Option<&EpisodeInfo> {
        let eps = &self.inner.episodes;
        let k = eps.partition_point(|e| e.to_index <= index);
        eps.get(k).filter(|e| e.from_index <= index)
    }

    /// A frame reader decoding every readable column.
    pub fn reader(&self) -> FrameReader {
        FrameReader::new(self.clone(), None)
    }

    /// A frame reader decoding only `columns` (plus the automatic ones), e.g. to skip the fovea.
    pub fn reader_with_columns(&self, columns: &[&str]) -> Result<FrameReader> {
        let mut keep = Vec::new();
        for c in columns {
            match self.inner.info.features.get(c) {
                Some(f) if f.dtype != Dtype::Video => keep.push(c.to_string()),
                Some(_) => {
                    return Err(DataError::schema(
                        self.root().join(col::INFO_PATH),
                        *c,
                        "video features are not readable",
                    ));
                }
                None => {
                    return Err(DataError::schema(
                        self.root().join(col::INFO_PATH),
                        *c,
                        "no such feature",
                    ));
                }
            }
        }
        Ok(FrameReader::new(self.clone(), Some(keep)))
    }

    /// Reads one frame (convenience; use a [`FrameReader`] for many).
    pub fn record(&self, index: u64) -> Result<Record> {
        self.reader().record(index)
    }

    /// The per-episode metadata of episode `e` as the writer's [`EpisodeMeta`] (foreign datasets:
    /// goal = last frame, no annotation, normal case; the subtask must still be a GC-DA subtask).
    pub fn episode_meta(&self, e: usize) -> Result<EpisodeMeta> {
        let info = self.episodes().get(e).ok_or_else(|| DataError::OutOfRange {
            what: format!("episode {e}"),
            detail: format!("dataset has {} episodes", self.num_episodes()),
        })?;
        let task = info.tasks.first().cloned().unwrap_or_default();
        let not = |detail: String| DataError::NotGcda {
            path: self.root().into(),
            field: col::EP_SUBTASK.into(),
            detail,
        };
        let (subtask_name, goal_frame, annotation, case, seed) = match &info.gcda {
            Some(g) => (
                g.subtask.clone(),
                g.goal_frame as usize,
                g.annotation,
                g.case,
                g.seed,
            ),
            None => {
                let r = self
                    .reader_with_columns(&[])?
                    .record_with(info.from_index, &[col::SUBTASK_INDEX])?;
                let idx = r
                    .i64(col::SUBTASK_INDEX)
                    .ok_or_else(|| not(format!("episode {e} has no subtask")))?;
                let name = self
                    .subtasks()
                    .get(idx as usize)
                    .cloned()
                    .ok_or_else(|| not(format!("subtask_index {idx} not in subtasks.parquet")))?;
                (
                    name,
                    info.length as usize - 1,
                    AnnotationProvenance::None,
                    HardToReachCase::Normal,
                    None,
                )
            }
        };
        let subtask: SubtaskId = subtask_name
            .parse()
            .map_err(|err: gcda_types::TypesError| not(format!("episode {e}: {err}")))?;
        Ok(EpisodeMeta {
            task,
            subtask,
            goal_frame,
            annotation,
            case,
            seed,
        })
    }

    /// Reads episode `e` as typed GC-DA frames.
    pub fn read_episode(&self, e: usize) -> Result<Episode> {
        let meta = self.episode_meta(e)?;
        let mut r = self.reader();
        let info = &self.episodes()[e];
        // Every frame carries its episode's subtask (what `gcda dataset validate` checks too): a
        // frame of another subtask would be trained as this one's.
        let want = self.subtasks().iter().position(|s| s == meta.subtask.name());
        let (file, raw_size) = (
            self.root().join(&info.data_file),
            self.gcda_meta().and_then(|g| g.raw_size),
        );
        let frames = (info.from_index..info.to_index)
            .map(|i| {
                r.record(i).and_then(|rec| {
                    if let (Some(want), Some(idx)) = (want, rec.i64(col::SUBTASK_INDEX))
                        && idx != want as i64
                    {
                        return Err(DataError::Value {
                            path: self.root().into(),
                            field: col::SUBTASK_INDEX.into(),
                            index: i,
                            detail: format!(
                                "{idx}, but episode {e} is subtask `{}` (subtask_index {want})",
                                meta.subtask.name()
                            ),
                        });
                    }
                    rec.check_values(&file, raw_size)?;
                    rec.to_frame(self.root())
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Episode { meta, frames })
    }

    /// Iterates the episodes as typed GC-DA episodes, in order.
    pub fn iter_episodes(&self) -> impl Iterator<Item = Result<Episode>> + '_ {
        (0..self.num_episodes()).map(|e| self.read_episode(e))
    }
}

struct Cached {
    file: usize,
    rg: usize,
    /// First row (inside the row group) the batch holds, and how many.
    first: usize,
    len: usize,
    batch: RecordBatch,
}

/// Reads frames of one dataset. Not shared between threads: give each thread its own (they are
/// cheap). Keeps open file handles and the last decoded batch.
///
/// Access pattern: a miss right after reading the previous frame (sequential reading) decodes
/// the whole row group, so the next frames are hits; any other miss decodes only the one row
/// asked for (a row selection: the image bytes of the other rows are skipped, not copied).
pub struct FrameReader {
    ds: Dataset,
    /// Columns decoded (automatic ones first).
    names: Vec<String>,
    handles: HashMap<usize, std::fs::File>,
    cache: Option<Cached>,
    last: Option<u64>,
}

impl FrameReader {
    fn new(ds: Dataset, columns: Option<Vec<String>>) -> Self {
        let mut names: Vec<String> = col::AUTOMATIC.iter().map(|s| s.to_string()).collect();
        let rest: Vec<String> = match columns {
            Some(c) => c,
            None => ds
                .info()
                .features
                .data_columns()
                .map(|(n, _)| n.to_string())
                .collect(),
        };
        names.extend(rest.into_iter().filter(|c| !col::AUTOMATIC.contains(&c.as_str())));
        Self {
            ds,
            names,
            handles: HashMap::new(),
            cache: None,
            last: None,
        }
    }

    /// The dataset.
    pub fn dataset(&self) -> &Dataset {
        &self.ds
    }

    /// Reads global frame `index`: one binary search for the file, one for the row group, and a
    /// decode (of the row, or of its row group when reading sequentially) unless it is cached.
    pub fn record(&mut self, index: u64) -> Result<Record> {
        let names = std::mem::take(&mut self.names);
        let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
        let r = self.read(index, &refs);
        drop(refs);
        self.names = names;
        r
    }

    /// Reads frame `index`, decoding only `columns` (and the automatic columns).
    pub fn record_with(&mut self, index: u64, columns: &[&str]) -> Result<Record> {
        let mut all: Vec<&str> = col::AUTOMATIC.to_vec();
        all.extend(columns.iter().copied().filter(|c| !col::AUTOMATIC.contains(c)));
        self.read(index, &all)
    }

    fn read(&mut self, index: u64, all: &[&str]) -> Result<Record> {
        let n = self.ds.len();
        if index >= n {
            return Err(DataError::OutOfRange {
                what: format!("frame index {index}"),
                detail: format!("dataset has {n} frames"),
            });
        }
        let ds = self.ds.clone();
        let files = ds.files();
        let fi = files.partition_point(|f| f.start + f.rows <= index);
        let f = files.get(fi).ok_or_else(|| DataError::OutOfRange {
            what: format!("frame index {index}"),
            detail: "no data file holds it".into(),
        })?;
        let row = index - f.start;
        let rg = f.rg_starts.partition_point(|&s| s <= row).saturating_sub(1);
        let in_rg = (row - f.rg_starts[rg]) as usize;
        let hit = matches!(&self.cache, Some(c) if c.file == fi && c.rg == rg && in_rg >= c.first && in_rg < c.first + c.len
            && all.iter().all(|n| c.batch.column_by_name(n).is_some()));
        if !hit {
            let rg_len = (f.rg_starts[rg + 1] - f.rg_starts[rg]) as usize;
            let sequential = index > 0 && self.last == Some(index - 1);
            let (first, len) = if sequential || rg_len == 1 {
                (0, rg_len)
            } else {
                (in_rg, 1)
            };
            let batch = self.read_rows(fi, rg, first, len, all)?;
            self.cache = Some(Cached {
                file: fi,
                rg,
                first,
                len,
                batch,
            });
        }
        self.last = Some(index);
        let Some(cached) = &self.cache else {
            return Err(DataError::parquet(&f.path, "row group cache empty"));
        };
        decode_row(&self.ds, f, &cached.batch, in_rg - cached.first, index, all)
    }

    /// Decodes rows `first..first + len` of row group `rg` of data file `fi`, columns `projection`.
    fn read_rows(
        &mut self,
        fi: usize,
        rg: usize,
        first: usize,
        len: usize,
        projection: &[&str],
    ) -> Result<RecordBatch> {
        let f = &self.ds.files()[fi];
        let file = match self.handles.get(&fi) {
            Some(h) => h
                .try_clone()
                .map_err(|e| DataError::io(&f.path, "dup handle", e))?,
            None => {
                let h = std::fs::File::open(&f.path).map_err(|e| DataError::io(&f.path, "open", e))?;
                let c = h
                    .try_clone()
                    .map_err(|e| DataError::io(&f.path, "dup handle", e))?;
                self.handles.insert(fi, h);
                c
            }
        };
        let rg_len = (f.rg_starts[rg + 1] - f.rg_starts[rg]) as usize;
        let path = f.path.clone();
        let meta = f.meta.clone();
        let roots: Vec<usize> = projection
            .iter()
            .filter_map(|n| f.col_idx.get(*n).copied())
            .collect();
        guard(&path, "row group", || {
            // Rows 0..first + len of the row group as one batch, then the slice: no row
            // selection, because parquet 60's `skip_records` loops forever on some corrupt page
            // headers (one flipped byte, found by the corruption proptest). A random-access read
            // decodes at most one row group (16 rows by default) instead of one row.
            let want = first + len;
            if want > rg_len {
                return Err(DataError::parquet(
                    &path,
                    format!("rows {first}..{want} of row group {rg}, which has {rg_len}"),
                ));
            }
            let mut b = ParquetRecordBatchReaderBuilder::new_with_metadata(file, meta)
                .with_row_groups(vec![rg])
                .with_batch_size(want.max(1));
            let mask = ProjectionMask::roots(b.parquet_schema(), roots);
            b = b.with_projection(mask);
            let mut reader = b.build().map_err(|e| DataError::parquet(&path, e))?;
            let Some(batch) = reader.next() else {
                return Err(DataError::parquet(&path, format!("row group {rg} is empty")));
            };
            let batch = batch.map_err(|e| DataError::parquet(&path, format!("row group {rg}: {e}")))?;
            if batch.num_rows() != want {
                return Err(DataError::parquet(
                    &path,
                    format!(
                        "row group {rg} decoded {} rows, expected {want}",
                        batch.num_rows()
                    ),
                ));
            }
            // `want` rows were decoded, so the slice has exactly `len`.
            Ok(batch.slice(first, len))
        })
    }
}

fn decode_row(
    ds: &Dataset,
    f: &DataFile,
    batch: &RecordBatch,
    row: usize,
    index: u64,
    names: &[&str],
) -> Result<Record> {
    let path = &f.path;
    let get = |name: &str| -> Result<&dyn Array> {
        batch
            .column_by_name(name)
            .map(|a| a.as_ref())
            .ok_or_else(|| DataError::schema(path, name, "column is missing"))
    };
    let int = |name: &str| -> Result<u64> {
        let v = pq::row_ints(get(name)?, row).map_err(|d| DataError::value(path, name, index, d))?;
        match v.as_slice() {
            [x] if *x >= 0 => Ok(*x as u64),
            _ => Err(DataError::value(
                path,
                name,
                index,
                format!("expected one non-negative integer, got {v:?}"),
            )),
        }
    };
    let stored_index = int(col::INDEX)?;
    if stored_index != index {
        return Err(DataError::value(
            path,
            col::INDEX,
            index,
            format!("row holds index {stored_index}: data files out of order or rows missing"),
        ));
    }
    let episode_index = int(col::EPISODE_INDEX)?;
    let frame_index = int(col::FRAME_INDEX)?;
    let task_index = int(col::TASK_INDEX)?;
    if let Some(e) = ds.episode_of(index)
        && (e.episode_index != episode_index || e.from_index + frame_index != index)
    {
        return Err(DataError::value(
            path,
            col::EPISODE_INDEX,
            index,
            format!(
                "row says episode {episode_index} frame {frame_index}, the episodes table says episode {} frame {}",
                e.episode_index,
                index - e.from_index
            ),
        ));
    }
    if task_index as usize >= ds.tasks().len() {
        return Err(DataError::value(
            path,
            col::TASK_INDEX,
            index,
            format!(
                "{task_index} is not in tasks.parquet ({} tasks)",
                ds.tasks().len()
            ),
        ));
    }
    let ts = pq::row_floats(get(col::TIMESTAMP)?, row)
        .map_err(|d| DataError::value(path, col::TIMESTAMP, index, d))?;
    let timestamp = match ts.as_slice() {
        [t] if t.is_finite() => *t,
        _ => {
            return Err(DataError::value(
                path,
                col::TIMESTAMP,
                index,
                format!("{ts:?} is not one finite number"),
            ));
        }
    };
    let mut values = BTreeMap::new();
    for &name in names {
        if col::AUTOMATIC.contains(&name) {
            continue;
        }
        let Some(spec) = ds.info().features.get(name) else {
            continue;
        };
        let a = get(name)?;
        let verr = |d: String| DataError::value(path, name, index, d);
        let v = match spec.dtype {
            Dtype::Float32 | Dtype::Float64 => {
                let xs = pq::row_floats(a, row).map_err(verr)?;
                if xs.len() != spec.numel() {
                    return Err(verr(format!(
                        "has {} values, shape {:?} says {}",
                        xs.len(),
                        spec.shape,
                        spec.numel()
                    )));
                }
                if let Some(i) = xs.iter().position(|x| !x.is_finite()) {
                    return Err(verr(format!("entry {i} is {} (NaN/inf not allowed)", xs[i])));
                }
                if spec.dtype == Dtype::Float32 {
                    Value::F32(xs.into_iter().map(|x| x as f32).collect())
                } else {
                    Value::F64(xs)
                }
            }
            Dtype::Int64 | Dtype::Int32 => {
                let xs = pq::row_ints(a, row).map_err(verr)?;
                if xs.len() != spec.numel() {
                    return Err(verr(format!(
                        "has {} values, shape {:?} says {}",
                        xs.len(),
                        spec.shape,
                        spec.numel()
                    )));
                }
                Value::I64(xs)
            }
            Dtype::Bool => Value::Bool(
                pq::row_ints(a, row)
                    .map_err(verr)?
                    .into_iter()
                    .map(|x| x != 0)
                    .collect(),
            ),
            Dtype::String => {
                let s = match a.data_type() {
                    arrow_schema::DataType::Utf8 => a
                        .as_any()
                        .downcast_ref::<arrow_array::StringArray>()
                        .map(|s| s.value(row).to_string()),
                    arrow_schema::DataType::LargeUtf8 => a
                        .as_any()
                        .downcast_ref::<arrow_array::LargeStringArray>()
                        .map(|s| s.value(row).to_string()),
                    _ => None,
                };
                Value::Str(s.ok_or_else(|| verr("not a string column".into()))?)
            }
            Dtype::Image => {
                let bytes = pq::row_image_bytes(a, row).map_err(verr)?;
                let img = crate::image::decode_png(bytes, spec.image_size()).map_err(|e| verr(e.0))?;
                Value::Image(img)
            }
            Dtype::Video | Dtype::Other(_) => continue,
        };
        values.insert(name.to_string(), v);
    }
    Ok(Record {
        index,
        episode_index,
        frame_index,
        timestamp,
        task_index,
        values,
    })
}
