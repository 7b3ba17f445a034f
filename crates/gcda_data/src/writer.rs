//! [`DatasetWriter`]: create a GC-DA dataset, append episodes, resume after a crash.
//!
//! Durability model: episodes are buffered in memory and committed every
//! [`WriterOptions::episodes_per_file`] episodes (and on [`DatasetWriter::finish`]). One commit
//! adds one data file `data/chunk-C/file-F.parquet` and one episodes file
//! `meta/episodes/chunk-C/file-F.parquet`, rewrites the small metadata files, and swaps the new
//! version in atomically (see [`crate::fsutil`]). Data and episodes files are never modified after
//! their commit, so a commit costs one new file plus hard links to the old ones: O(new data), not
//! O(dataset). A killed writer loses only the uncommitted episodes; reopening with
//! [`DatasetWriter::open_append`] (or [`DatasetWriter::create_or_append`]) continues after the last
//! committed episode.

use crate::columns as col;
use crate::digest;
use crate::error::{DataError, Result};
use crate::frame::{Episode, EpisodeMeta};
use crate::fsutil::{self, Lock, Staging};
use crate::image::{PngCompression, encode_png};
use crate::meta::{
    Dtype, FeatureSpec, Features, GCDA_FORMAT_VERSION, GcdaMeta, ImageKind, Info, to_json_bytes,
};
use crate::pq::{self, ColumnData};
use crate::reader::Dataset;
use crate::stats::{self, StatsAcc};
use arrow_array::{ArrayRef, Int64Array, RecordBatch};
use arrow_schema::{DataType, Field, Schema};
use gcda_types::{Resolution, RgbImage, VisionPreset};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where a test makes a commit fail, to check that the previous version survives.
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailPoint {
    /// After the new data file is written into staging.
    AfterDataFile,
    /// After all staging files are written, before the live directory is touched.
    BeforeSwap,
    /// After the live directory was moved aside, before staging is moved in (the crash window).
    BetweenRenames,
}

/// How the writer lays data out.
#[derive(Debug, Clone, PartialEq)]
pub struct WriterOptions {
    /// Episodes per commit (= per data file). 1 (default): a killed run loses at most the episode
    /// being recorded.
    pub episodes_per_file: usize,
    /// Frames per parquet row group; a random frame read decodes one row group.
    pub rows_per_group: usize,
    /// PNG compression of images.
    pub png: PngCompression,
    /// Files per chunk directory (LeRobot's `chunks_size`, at most 1000 so names sort).
    pub chunks_size: u64,
    /// Threads encoding PNGs (0 = available parallelism).
    pub encode_threads: usize,
    /// Test hook: make the next commit fail here.
    #[doc(hidden)]
    pub fail_point: Option<FailPoint>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            episodes_per_file: 1,
            rows_per_group: 16,
            png: PngCompression::Fast,
            chunks_size: 1000,
            encode_threads: 0,
            fail_point: None,
        }
    }
}

/// The fixed, dataset-wide settings of a new dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetConfig {
    /// Frames per second (GC-DA: 5).
    pub fps: u32,
    /// LeRobot `robot_type` (e.g. `dual_ur5`).
    pub robot_type: Option<String>,
    /// What `observation.images.{left,right}` hold.
    pub image_kind: ImageKind,
    /// Size of the left/right images.
    pub image_size: Resolution,
    /// Size of the fovea crops the networks see; `None`: no fovea columns.
    pub fovea_size: Option<Resolution>,
    /// Raw pixels recorded around each fovea crop on every side ([`crate::GcdaMeta::fovea_margin`]).
    pub fovea_margin: u32,
    /// Vision preset name, if any.
    pub preset: Option<String>,
    /// Raw camera resolution the gaze is expressed in, if known.
    pub raw_size: Option<Resolution>,
    /// How the episodes are made ([`crate::GcdaMeta::collection`]); an append must give the same.
    pub collection: BTreeMap<String, String>,
}

impl DatasetConfig {
    /// The config for a vision preset: `Global` images at the preset's global resolution (or
    /// `Raw` at raw resolution), with or without the fovea columns.
    pub fn from_preset(preset: VisionPreset, image_kind: ImageKind, with_fovea: bool) -> Self {
        Self {
            fps: gcda_types::CONTROL_HZ as u32,
            robot_type: Some("dual_ur5".into()),
            image_kind,
            image_size: match image_kind {
                ImageKind::Global => preset.global,
                ImageKind::Raw => preset.raw,
            },
            fovea_size: with_fovea.then_some(preset.fovea),
            fovea_margin: 0,
            preset: Some(preset.name.to_string()),
            raw_size: Some(preset.raw),
            collection: BTreeMap::new(),
        }
    }

    /// The size of the stored fovea windows: the crop plus the margin on every side.
    pub fn fovea_stored_size(&self) -> Option<Resolution> {
        self.fovea_size
            .map(|r| Resolution::new(r.width + 2 * self.fovea_margin, r.height + 2 * self.fovea_margin))
    }

    /// The LeRobot features of this config, in column order.
    pub fn features(&self) -> Features {
        let mut f = Features::default();
        f.insert(
            col::IMAGE_LEFT,
            FeatureSpec::image(self.image_size.width, self.image_size.height),
        );
        f.insert(
            col::IMAGE_RIGHT,
            FeatureSpec::image(self.image_size.width, self.image_size.height),
        );
        if let Some(fv) = self.fovea_stored_size() {
            f.insert(col::FOVEA_LEFT, FeatureSpec::image(fv.width, fv.height));
            f.insert(col::FOVEA_RIGHT, FeatureSpec::image(fv.width, fv.height));
        }
        for (name, dim, names) in col::vector_columns() {
            f.insert(name, FeatureSpec::vector(dim, names));
        }
        f.insert(col::SUBTASK_INDEX, FeatureSpec::int64());
        f.insert(col::ACTION_TYPE, FeatureSpec::int64());
        f.insert(col::TIMESTAMP, FeatureSpec::float32());
        for n in [col::FRAME_INDEX, col::EPISODE_INDEX, col::INDEX, col::TASK_INDEX] {
            f.insert(n, FeatureSpec::int64());
        }
        f
    }

    /// Recovers the config of an existing GC-DA dataset.
    pub fn from_dataset(ds: &Dataset) -> Result<Self> {
        let g = ds.gcda_meta().ok_or_else(|| DataError::Conflict {
            path: ds.root().into(),
            detail: format!(
                "no {}: not written by gcda, cannot append to it",
                col::GCDA_META_PATH
            ),
        })?;
        let (w, h) = ds
            .info()
            .features
            .get(col::IMAGE_LEFT)
            .and_then(|f| f.image_size())
            .ok_or_else(|| {
                DataError::schema(
                    ds.root().join(col::INFO_PATH),
                    col::IMAGE_LEFT,
                    "missing or not an image",
                )
            })?;
        Ok(Self {
            fps: ds.info().fps,
            robot_type: ds.info().robot_type.clone(),
            image_kind: g.image_kind,
            image_size: Resolution::new(w, h),
            fovea_size: g.fovea_size.map(|[w, h]| Resolution::new(w, h)),
            fovea_margin: g.fovea_margin,
            preset: g.preset.clone(),
            raw_size: g.raw_size.map(|[w, h]| Resolution::new(w, h)),
            collection: g.collection.clone(),
        })
    }
}

/// What a finished writer committed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WriteSummary {
    /// Dataset root.
    pub root: PathBuf,
    /// Episodes in the dataset.
    pub total_episodes: u64,
    /// Frames in the dataset.
    pub total_frames: u64,
    /// Commits made by this writer.
    pub commits: u64,
}

struct Pending {
    episode_index: u64,
    from_index: u64,
    task: String,
    meta: EpisodeMeta,
    len: usize,
    task_index: i64,
    subtask_index: i64,
    /// Per frame, PNG bytes in image-column order (left, right[, fovea_left, fovea_right]).
    pngs: Vec<Vec<Vec<u8>>>,
    state: Vec<f32>,
    action: Vec<f32>,
    gaze: Vec<f32>,
    ft: Vec<f32>,
    action_type: Vec<i64>,
    stats: StatsAcc,
}

/// Writes a GC-DA LeRobot v3.0 dataset. See the module docs for the durability model.
pub struct DatasetWriter {
    root: PathBuf,
    _lock: Lock,
    config: DatasetConfig,
    options: WriterOptions,
    features: Features,
    tasks: Vec<String>,
    subtasks: Vec<String>,
    stats: StatsAcc,
    /// Immutable files of the committed version (relative paths).
    committed: Vec<String>,
    next_file: u64,
    total_episodes: u64,
    total_frames: u64,
    pending: Vec<Pending>,
    commits: u64,
    /// Extra keys of an existing info.json, kept.
    info_extra: serde_json::Map<String, serde_json::Value>,
    /// SHA-256 of the committed immutable files.
    checksums: BTreeMap<String, String>,
}

impl DatasetWriter {
    /// Starts a new dataset at `root`, which must not exist yet (or be an empty directory).
    /// Nothing appears at `root` until the first commit.
    pub fn create(root: impl AsRef<Path>, config: DatasetConfig, options: WriterOptions) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        let lock = Lock::acquire(&root)?;
        fsutil::recover(&root)?;
        if root.exists() {
            let empty = std::fs::read_dir(&root)
                .map(|mut d| d.next().is_none())
                .unwrap_or(false);
            if !empty {
                let detail = if root.join(col::INFO_PATH).exists() {
                    "already holds a dataset (append with DatasetWriter::open_append)"
                } else {
                    "is a folder that holds files but no dataset (no meta/info.json); choose a new or empty folder"
                };
                return Err(DataError::Conflict {
                    path: root,
                    detail: detail.into(),
                });
            }
            std::fs::remove_dir(&root).map_err(|e| DataError::io(&root, "remove empty dir", e))?;
        }
        check_options(&root, &options)?;
        let features = config.features();
        Ok(Self {
            stats: StatsAcc::new(&features),
            root,
            _lock: lock,
            config,
            options,
            features,
            tasks: Vec::new(),
            subtasks: Vec::new(),
            committed: Vec::new(),
            next_file: 0,
            total_episodes: 0,
            total_frames: 0,
            pending: Vec::new(),
            commits: 0,
            info_extra: Default::default(),
            checksums: BTreeMap::new(),
        })
    }

    /// Reopens an existing GC-DA dataset to append episodes (after repairing an interrupted
    /// commit). `options` replaces the layout options for the new files.
    pub fn open_append(root: impl AsRef<Path>, options: WriterOptions) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        let lock = Lock::acquire(&root)?;
        fsutil::recover(&root)?;
        check_options(&root, &options)?;
        let ds = Dataset::open(&root)?;
        let config = DatasetConfig::from_dataset(&ds)?;
        let features = config.features();
        let info_path = root.join(col::INFO_PATH);
        for (name, want) in features.iter() {
            match ds.info().features.get(name) {
                Some(have) if have.dtype == want.dtype && have.shape == want.shape => {}
                Some(have) => {
                    return Err(DataError::schema(
                        &info_path,
                        name,
                        format!(
                            "is {} {:?}, the writer needs {} {:?}",
                            have.dtype.as_str(),
                            have.shape,
                            want.dtype.as_str(),
                            want.shape
                        ),
                    ));
                }
                None => return Err(DataError::schema(&info_path, name, "missing: cannot append")),
            }
        }
        if let Some(extra) = ds.info().features.names().find(|n| !features.contains(n)) {
            return Err(DataError::schema(
                &info_path,
                extra,
                "unknown to the gcda writer: cannot append",
            ));
        }
        let stats = match ds.stored_stats() {
            Some(s) => StatsAcc::from_stats(&features, s),
            None => crate::api::compute_stats_acc(&ds)?,
        };
        let committed: Vec<String> = ds.immutable_files();
        let known = ds.gcda_meta().map(|g| g.checksums.clone()).unwrap_or_default();
        let mut checksums = BTreeMap::new();
        for rel in &committed {
            let sum = match known.get(rel) {
                Some(s) => s.clone(),
                None => digest::sha256_file(&root.join(rel))?,
            };
            checksums.insert(rel.clone(), sum);
        }
        let next_file = ds.max_file_number().map(|m| m + 1).unwrap_or(0);
        Ok(Self {
            root,
            _lock: lock,
            options,
            tasks: ds.tasks().to_vec(),
            subtasks: ds.subtasks().to_vec(),
            stats,
            committed,
            next_file,
            total_episodes: ds.num_episodes() as u64,
            total_frames: ds.len(),
            pending: Vec::new(),
            commits: 0,
            info_extra: ds.info().extra.clone(),
            checksums,
            features,
            config,
        })
    }

    /// [`open_append`](Self::open_append) when `root` holds a dataset (checking that it has the
    /// same config), [`create`](Self::create) otherwise: what a resumable `collect` calls.
    pub fn create_or_append(
        root: impl AsRef<Path>,
        config: DatasetConfig,
        options: WriterOptions,
    ) -> Result<Self> {
        let root = root.as_ref();
        let has = root.join(col::INFO_PATH).exists() || !fsutil::leftovers(root)?.1.is_empty();
        if !has {
            return Self::create(root, config, options);
        }
        let w = Self::open_append(root, options)?;
        let e = &w.config;
        let size =
            |r: Option<Resolution>| r.map_or("none".to_string(), |r| format!("{}x{}", r.width, r.height));
        let differ = [
            ("fps", e.fps.to_string(), config.fps.to_string()),
            (
                "image kind",
                format!("{:?}", e.image_kind),
                format!("{:?}", config.image_kind),
            ),
            (
                "image size",
                size(Some(e.image_size)),
                size(Some(config.image_size)),
            ),
            ("fovea size", size(e.fovea_size), size(config.fovea_size)),
            (
                "fovea margin",
                e.fovea_margin.to_string(),
                config.fovea_margin.to_string(),
            ),
        ]
        .into_iter()
        .find(|(_, have, want)| have != want);
        if let Some((field, have, want)) = differ {
            return Err(DataError::Conflict {
                path: root.into(),
                detail: format!("cannot append: the dataset's {field} is {have}, this writer's {want}"),
            });
        }
        // A dataset that recorded no collection settings (older gcda) is not checked.
        if !e.collection.is_empty() {
            let mut keys: Vec<&String> = e.collection.keys().chain(config.collection.keys()).collect();
            // The producer first (rollouts appended to demonstrations differ in it before
            // anything), then the rest by name.
            keys.sort_by_key(|k| (k.as_str() != "producer", *k));
            keys.dedup();
            let none = String::from("(unset)");
            for k in keys {
                let (have, want) = (
                    e.collection.get(k).unwrap_or(&none),
                    config.collection.get(k).unwrap_or(&none),
                );
                if have != want {
                    return Err(DataError::Conflict {
                        path: root.into(),
                        detail: format!(
                            "cannot append: its episodes were made with {k} {have}, these with {k} {want} (meta/gcda.json `collection`); one dataset holds one kind of scene"
                        ),
                    });
                }
            }
        }
        Ok(w)
    }

    /// The dataset root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The dataset config.
    pub fn config(&self) -> &DatasetConfig {
        &self.config
    }

    /// Episodes committed so far (not counting buffered ones).
    pub fn committed_episodes(&self) -> u64 {
        self.total_episodes
    }

    /// Episodes committed plus buffered.
    pub fn num_episodes(&self) -> u64 {
        self.total_episodes + self.pending.len() as u64
    }

    /// Stops as a killed process would (tests of what a kill leaves): the buffered episodes are
    /// lost, the lock is released as the system releases it, its file stays behind.
    #[doc(hidden)]
    pub fn abandon(self) {
        let Self { _lock, .. } = self;
        _lock.abandon();
    }

    /// Sets the failure injection of the next commit (tests).
    #[doc(hidden)]
    pub fn set_fail_point(&mut self, p: Option<FailPoint>) {
        self.options.fail_point = p;
    }

    /// Validates, encodes and buffers one episode; commits when
    /// [`WriterOptions::episodes_per_file`] episodes are buffered. Returns the episode's index.
    pub fn append_episode(&mut self, ep: &Episode) -> Result<u64> {
        let episode_index = self.num_episodes();
        let from_index = self.total_frames + self.pending.iter().map(|p| p.len as u64).sum::<u64>();
        self.check_episode(episode_index, ep)?;
        let task_index = index_of(&mut self.tasks, &ep.meta.task);
        let subtask_index = index_of(&mut self.subtasks, ep.meta.subtask.name());
        let pngs = self.encode_images(ep)?;
        let len = ep.frames.len();
        let mut p = Pending {
            episode_index,
            from_index,
            task: ep.meta.task.clone(),
            meta: ep.meta.clone(),
            len,
            task_index: task_index as i64,
            subtask_index: subtask_index as i64,
            pngs,
            state: Vec::with_capacity(len * 20),
            action: Vec::with_capacity(len * 14),
            gaze: Vec::with_capacity(len * 4),
            ft: Vec::with_capacity(len * 6),
            action_type: Vec::with_capacity(len),
            stats: StatsAcc::new(&self.features),
        };
        let fps = self.config.fps as f64;
        for (f, fr) in ep.frames.iter().enumerate() {
            let (s, a, g, t) = (
                fr.state.encode(),
                fr.action.encode(),
                fr.gaze.encode(),
                fr.force_torque.encode(),
            );
            p.state.extend_from_slice(&s);
            p.action.extend_from_slice(&a);
            p.gaze.extend_from_slice(&g);
            p.ft.extend_from_slice(&t);
            p.action_type.push(fr.action_type.to_i64());
            let st = &mut p.stats;
            let f64s = |xs: &[f32]| xs.iter().map(|&x| x as f64).collect::<Vec<_>>();
            st.push_values(col::STATE, &f64s(&s));
            st.push_values(col::ACTION, &f64s(&a));
            st.push_values(col::GAZE, &f64s(&g));
            st.push_values(col::FORCE_TORQUE, &f64s(&t));
            st.push_values(col::SUBTASK_INDEX, &[subtask_index as f64]);
            st.push_values(col::ACTION_TYPE, &[fr.action_type.to_i64() as f64]);
            st.push_values(col::TIMESTAMP, &[timestamp(f, fps) as f64]);
            st.push_values(col::FRAME_INDEX, &[f as f64]);
            st.push_values(col::EPISODE_INDEX, &[episode_index as f64]);
            st.push_values(col::INDEX, &[(from_index + f as u64) as f64]);
            st.push_values(col::TASK_INDEX, &[task_index as f64]);
            st.push_image(col::IMAGE_LEFT, &fr.images.left);
            st.push_image(col::IMAGE_RIGHT, &fr.images.right);
            if let Some(fv) = &fr.fovea {
                st.push_image(col::FOVEA_LEFT, &fv.left);
                st.push_image(col::FOVEA_RIGHT, &fv.right);
            }
        }
        self.pending.push(p);
        if self.pending.len() >= self.options.episodes_per_file {
            self.flush()?;
        }
        Ok(episode_index)
    }

    fn check_episode(&self, e: u64, ep: &Episode) -> Result<()> {
        let bad = |field: &str, detail: String| DataError::InvalidEpisode {
            episode: e,
            field: field.into(),
            detail,
        };
        if ep.frames.is_empty() {
            return Err(bad("frames", "episode has no frames".into()));
        }
        if ep.meta.goal_frame >= ep.frames.len() {
            return Err(bad(
                col::EP_GOAL_FRAME,
                format!(
                    "{} is past the last frame {}",
                    ep.meta.goal_frame,
                    ep.frames.len() - 1
                ),
            ));
        }
        if ep.meta.task.is_empty() {
            return Err(bad("task", "empty task string".into()));
        }
        let size = |img: &RgbImage, want: Resolution, field: &str, f: usize| -> Result<()> {
            if img.width != want.width || img.height != want.height || img.data.len() != want.pixels() * 3 {
                return Err(bad(
                    field,
                    format!(
                        "frame {f}: image is {}x{} ({} bytes), the dataset stores {}x{}",
                        img.width,
                        img.height,
                        img.data.len(),
                        want.width,
                        want.height
                    ),
                ));
            }
            Ok(())
        };
        for (f, fr) in ep.frames.iter().enumerate() {
            size(&fr.images.left, self.config.image_size, col::IMAGE_LEFT, f)?;
            size(&fr.images.right, self.config.image_size, col::IMAGE_RIGHT, f)?;
            match (&fr.fovea, self.config.fovea_stored_size()) {
                (Some(fv), Some(want)) => {
                    size(&fv.left, want, col::FOVEA_LEFT, f)?;
                    size(&fv.right, want, col::FOVEA_RIGHT, f)?;
                }
                (None, None) => {}
                (Some(_), None) => {
                    return Err(bad(
                        col::FOVEA_LEFT,
                        format!("frame {f} has a fovea, the dataset has no fovea columns"),
                    ));
                }
                (None, Some(_)) => {
                    return Err(bad(
                        col::FOVEA_LEFT,
                        format!("frame {f} has no fovea, the dataset needs one on every frame"),
                    ));
                }
            }
            let vectors: [(&str, &[f32]); 4] = [
                (col::STATE, &fr.state.encode()),
                (col::ACTION, &fr.action.encode()),
                (col::GAZE, &fr.gaze.encode()),
                (col::FORCE_TORQUE, &fr.force_torque.encode()),
            ];
            for (name, xs) in vectors {
                if let Some(i) = xs.iter().position(|v| !v.is_finite()) {
                    return Err(bad(name, format!("frame {f}: entry {i} is {}", xs[i])));
                }
            }
        }
        Ok(())
    }

    fn encode_images(&self, ep: &Episode) -> Result<Vec<Vec<Vec<u8>>>> {
        let threads = match self.options.encode_threads {
            0 => std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
            n => n,
        }
        .min(ep.frames.len())
        .max(1);
        let png = self.options.png;
        let encode_frame = |fr: &crate::Frame| -> Result<Vec<Vec<u8>>> {
            let mut out = vec![
                encode_png(&fr.images.left, png)?,
                encode_png(&fr.images.right, png)?,
            ];
            if let Some(fv) = &fr.fovea {
                out.push(encode_png(&fv.left, png)?);
                out.push(encode_png(&fv.right, png)?);
            }
            Ok(out)
        };
        if threads == 1 {
            return ep.frames.iter().map(encode_frame).collect();
        }
        let chunk = ep.frames.len().div_ceil(threads);
        let parts: Vec<Result<Vec<Vec<Vec<u8>>>>> = std::thread::scope(|s| {
            let handles: Vec<_> = ep
                .frames
                .chunks(chunk)
                .map(|c| s.spawn(move || c.iter().map(encode_frame).collect::<Result<Vec<_>>>()))
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or_else(|_| {
                        Err(DataError::OutOfRange {
                            what: "png encode".into(),
                            detail: "encoder thread panicked".into(),
                        })
                    })
                })
                .collect()
        });
        let mut out = Vec::with_capacity(ep.frames.len());
        for p in parts {
            out.extend(p?);
        }
        Ok(out)
    }

    /// Commits the buffered episodes now (no-op when none are buffered).
    pub fn flush(&mut self) -> Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let fail = self.options.fail_point;
        let staging = Staging::new(&self.root)?;
        for rel in &self.committed {
            staging.link_from_live(rel)?;
        }
        let (chunk, file) = (
            self.next_file / self.options.chunks_size,
            self.next_file % self.options.chunks_size,
        );
        let data_rel = col::data_file(chunk, file);
        let eps_rel = col::episodes_file(chunk, file);
        for rel in [&data_rel, &eps_rel] {
            if let Some(p) = staging.dir.join(rel).parent() {
                fsutil::create_dir_all(p)?;
            }
        }
        let mut sums = self.checksums.clone();
        sums.insert(
            data_rel.clone(),
            self.write_data_file(&staging.dir.join(&data_rel))?,
        );
        if fail == Some(FailPoint::AfterDataFile) {
            return Err(DataError::Injected("after data file".into()));
        }
        sums.insert(
            eps_rel.clone(),
            self.write_episodes_file(&staging.dir.join(&eps_rel), chunk, file)?,
        );
        let immutable = sums.clone();

        let mut stats = self.stats.clone();
        for p in &self.pending {
            stats.merge(&p.stats);
        }
        let new_eps = self.pending.len() as u64;
        let new_frames: u64 = self.pending.iter().map(|p| p.len as u64).sum();
        let (te, tf) = (self.total_episodes + new_eps, self.total_frames + new_frames);
        self.write_meta(&staging.dir, te, tf, &stats, &mut sums)?;
        if fail == Some(FailPoint::BeforeSwap) {
            return Err(DataError::Injected("before swap".into()));
        }
        staging.commit(fail == Some(FailPoint::BetweenRenames))?;

        self.committed.push(data_rel);
        self.committed.push(eps_rel);
        self.stats = stats;
        self.checksums = immutable;
        self.total_episodes = te;
        self.total_frames = tf;
        self.next_file += 1;
        self.pending.clear();
        self.commits += 1;
        tracing::debug!(root = %self.root.display(), episodes = te, frames = tf, "committed");
        Ok(())
    }

    /// Commits what is buffered and releases the dataset.
    pub fn finish(mut self) -> Result<WriteSummary> {
        self.flush()?;
        Ok(WriteSummary {
            root: self.root.clone(),
            total_episodes: self.total_episodes,
            total_frames: self.total_frames,
            commits: self.commits,
        })
    }

    fn write_data_file(&self, path: &Path) -> Result<String> {
        let n: usize = self.pending.iter().map(|p| p.len).sum();
        let fps = self.config.fps as f64;
        let image_cols: Vec<&str> = self
            .features
            .iter()
            .filter(|(_, f)| f.dtype == Dtype::Image)
            .map(|(n, _)| n)
            .collect();
        let mut columns: Vec<ArrayRef> = Vec::new();
        for (name, _) in self.features.data_columns() {
            let data = if let Some(k) = image_cols.iter().position(|c| *c == name) {
                let mut bytes = Vec::with_capacity(n);
                let mut paths = Vec::with_capacity(n);
                for p in &self.pending {
                    for (f, imgs) in p.pngs.iter().enumerate() {
                        bytes.push(imgs[k].clone());
                        paths.push(format!("frame-{f:06}.png"));
                    }
                }
                ColumnData::Image { bytes, paths }
            } else {
                let cat = |sel: &dyn Fn(&Pending) -> &[f32]| -> Vec<f32> {
                    self.pending.iter().flat_map(|p| sel(p).iter().copied()).collect()
                };
                let per_frame = |sel: &dyn Fn(&Pending, usize) -> i64| -> Vec<i64> {
                    self.pending
                        .iter()
                        .flat_map(|p| (0..p.len).map(move |f| sel(p, f)))
                        .collect()
                };
                match name {
                    col::STATE => ColumnData::F32Vec {
                        dim: 20,
                        data: cat(&|p| &p.state),
                    },
                    col::ACTION => ColumnData::F32Vec {
                        dim: 14,
                        data: cat(&|p| &p.action),
                    },
                    col::GAZE => ColumnData::F32Vec {
                        dim: 4,
                        data: cat(&|p| &p.gaze),
                    },
                    col::FORCE_TORQUE => ColumnData::F32Vec {
                        dim: 6,
                        data: cat(&|p| &p.ft),
                    },
                    col::SUBTASK_INDEX => ColumnData::I64Scalar(per_frame(&|p, _| p.subtask_index)),
                    col::ACTION_TYPE => ColumnData::I64Scalar(per_frame(&|p, f| p.action_type[f])),
                    col::TIMESTAMP => ColumnData::F32Scalar(
                        self.pending
                            .iter()
                            .flat_map(|p| (0..p.len).map(|f| timestamp(f, fps)))
                            .collect(),
                    ),
                    col::FRAME_INDEX => ColumnData::I64Scalar(per_frame(&|_, f| f as i64)),
                    col::EPISODE_INDEX => ColumnData::I64Scalar(per_frame(&|p, _| p.episode_index as i64)),
                    col::INDEX => ColumnData::I64Scalar(per_frame(&|p, f| (p.from_index + f as u64) as i64)),
                    col::TASK_INDEX => ColumnData::I64Scalar(per_frame(&|p, _| p.task_index)),
                    other => {
                        return Err(DataError::schema(
                            path,
                            other,
                            "writer has no source for this column",
                        ));
                    }
                }
            };
            columns.push(pq::column_array(data)?);
        }
        let schema = pq::data_schema(&self.features);
        let batch = RecordBatch::try_new(schema.clone(), columns).map_err(|e| DataError::parquet(path, e))?;
        pq::write_batches(
            path,
            schema,
            &[batch],
            pq::data_props(&self.features, self.options.rows_per_group),
        )
    }

    fn write_episodes_file(&self, path: &Path, chunk: u64, file: u64) -> Result<String> {
        let ps = &self.pending;
        let i64s = |f: &dyn Fn(&Pending) -> i64| -> ArrayRef {
            Arc::new(Int64Array::from(ps.iter().map(f).collect::<Vec<_>>()))
        };
        let name_of = |v: serde_json::Value| v.as_str().unwrap_or("unknown").to_string();
        let mut fields = Vec::new();
        let mut cols: Vec<ArrayRef> = Vec::new();
        let mut add = |name: &str, dt: DataType, a: ArrayRef| {
            fields.push(Field::new(name, dt, true));
            cols.push(a);
        };
        add(
            col::EPISODE_INDEX,
            DataType::Int64,
            i64s(&|p| p.episode_index as i64),
        );
        let tasks: Vec<Vec<String>> = ps.iter().map(|p| vec![p.task.clone()]).collect();
        add(
            "tasks",
            DataType::List(pq::element_field(DataType::Utf8)),
            pq::list_str_array(&tasks),
        );
        add("length", DataType::Int64, i64s(&|p| p.len as i64));
        add("data/chunk_index", DataType::Int64, i64s(&|_| chunk as i64));
        add("data/file_index", DataType::Int64, i64s(&|_| file as i64));
        add(
            "dataset_from_index",
            DataType::Int64,
            i64s(&|p| p.from_index as i64),
        );
        add(
            "dataset_to_index",
            DataType::Int64,
            i64s(&|p| (p.from_index + p.len as u64) as i64),
        );
        add(
            "meta/episodes/chunk_index",
            DataType::Int64,
            i64s(&|_| chunk as i64),
        );
        add(
            "meta/episodes/file_index",
            DataType::Int64,
            i64s(&|_| file as i64),
        );
        let strs = |f: &dyn Fn(&Pending) -> String| pq::str_array(&ps.iter().map(f).collect::<Vec<_>>());
        add(
            col::EP_SUBTASK,
            DataType::Utf8,
            strs(&|p| p.meta.subtask.name().to_string()),
        );
        add(
            col::EP_GOAL_FRAME,
            DataType::Int64,
            i64s(&|p| p.meta.goal_frame as i64),
        );
        add(
            col::EP_ANNOTATION,
            DataType::Utf8,
            strs(&|p| name_of(serde_json::to_value(p.meta.annotation).unwrap_or_default())),
        );
        add(
            col::EP_CASE,
            DataType::Utf8,
            strs(&|p| name_of(serde_json::to_value(p.meta.case).unwrap_or_default())),
        );
        let seeds: Vec<Option<i64>> = ps.iter().map(|p| p.meta.seed.map(|s| s as i64)).collect();
        add(col::EP_SEED, DataType::Int64, Arc::new(Int64Array::from(seeds)));
        let schema = Arc::new(Schema::new(fields));
        let batch = RecordBatch::try_new(schema.clone(), cols).map_err(|e| DataError::parquet(path, e))?;
        let props = parquet::file::properties::WriterProperties::builder()
            .set_compression(parquet::basic::Compression::SNAPPY)
            .build();
        pq::write_batches(path, schema, &[batch], props)
    }

    fn write_meta(
        &self,
        dir: &Path,
        total_episodes: u64,
        total_frames: u64,
        stats: &StatsAcc,
        sums: &mut BTreeMap<String, String>,
    ) -> Result<()> {
        let info = Info {
            codebase_version: col::CODEBASE_VERSION.into(),
            robot_type: self.config.robot_type.clone(),
            total_episodes,
            total_frames,
            total_tasks: self.tasks.len() as u64,
            chunks_size: self.options.chunks_size,
            data_files_size_in_mb: 100,
            video_files_size_in_mb: 200,
            fps: self.config.fps,
            splits: [(
                "train".to_string(),
                serde_json::Value::String(format!("0:{total_episodes}")),
            )]
            .into_iter()
            .collect(),
            data_path: col::DATA_PATH_TEMPLATE.into(),
            video_path: None,
            features: self.features.clone(),
            extra: self.info_extra.clone(),
        };
        let p = dir.join(col::INFO_PATH);
        sums.insert(
            col::INFO_PATH.into(),
            fsutil::write_file(&p, &to_json_bytes(&p, &info)?)?,
        );
        let p = dir.join(col::STATS_PATH);
        sums.insert(
            col::STATS_PATH.into(),
            fsutil::write_file(&p, &to_json_bytes(&p, &stats::stats_to_json(&stats.finish()))?)?,
        );
        sums.insert(
            col::TASKS_PATH.into(),
            write_index_table(&dir.join(col::TASKS_PATH), col::TASK_INDEX, &self.tasks)?,
        );
        sums.insert(
            col::SUBTASKS_PATH.into(),
            write_index_table(&dir.join(col::SUBTASKS_PATH), "subtask_index", &self.subtasks)?,
        );
        let mut g = GcdaMeta {
            format_version: GCDA_FORMAT_VERSION,
            image_kind: self.config.image_kind,
            preset: self.config.preset.clone(),
            raw_size: self.config.raw_size.map(|r| [r.width, r.height]),
            fovea_size: self.config.fovea_size.map(|r| [r.width, r.height]),
            fovea_margin: self.config.fovea_margin,
            collection: self.config.collection.clone(),
            episodes_per_file: self.options.episodes_per_file,
            rows_per_group: self.options.rows_per_group,
            writer: format!("gcda_data {}", env!("CARGO_PKG_VERSION")),
            checksums: sums.clone(),
            self_sha256: None,
            extra: Default::default(),
        };
        let p = dir.join(col::GCDA_META_PATH);
        g.self_sha256 = Some(g.content_sha256(&p)?);
        fsutil::write_file(&p, &to_json_bytes(&p, &g)?)?;
        Ok(())
    }
}

fn check_options(root: &Path, o: &WriterOptions) -> Result<()> {
    if o.episodes_per_file == 0 || o.rows_per_group == 0 || o.chunks_size == 0 || o.chunks_size > 1000 {
        return Err(DataError::Conflict {
            path: root.into(),
            detail: format!(
                "invalid writer options {o:?} (episodes_per_file, rows_per_group >= 1; chunks_size 1..=1000)"
            ),
        });
    }
    Ok(())
}

fn timestamp(frame: usize, fps: f64) -> f32 {
    (frame as f64 / fps) as f32
}

fn index_of(list: &mut Vec<String>, s: &str) -> usize {
    match list.iter().position(|t| t == s) {
        Some(i) => i,
        None => {
            list.push(s.to_string());
            list.len() - 1
        }
    }
}

/// Writes `tasks.parquet`/`subtasks.parquet` the way pandas does: the index column
/// `__index_level_0__` holds the text, named as the index in the `pandas` schema metadata
/// (without it LeRobot reads the tasks as integers).
pub(crate) fn write_index_table(path: &Path, index_col: &str, names: &[String]) -> Result<String> {
    let pandas = serde_json::json!({
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": index_col, "field_name": index_col, "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": null, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
        ],
        "creator": {"library": "gcda_data", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3"
    });
    let schema = Arc::new(Schema::new_with_metadata(
        vec![
            Field::new(index_col, DataType::Int64, true),
            Field::new("__index_level_0__", DataType::Utf8, true),
        ],
        HashMap::from([("pandas".to_string(), pandas.to_string())]),
    ));
    let idx: ArrayRef = Arc::new(Int64Array::from((0..names.len() as i64).collect::<Vec<_>>()));
    let batch = RecordBatch::try_new(schema.clone(), vec![idx, pq::str_array(names)])
        .map_err(|e| DataError::parquet(path, e))?;
    let props = parquet::file::properties::WriterProperties::builder()
        .set_compression(parquet::basic::Compression::SNAPPY)
        .build();
    pq::write_batches(path, schema, &[batch], props)
}
