//! The frames of one subtask, decoded once into memory by background threads.
//!
//! A `sim`-preset GraspNeck dataset of 100 demonstrations is ~1,900 frames of four 128x72 images
//! (~210 MB decoded), so the trainer decodes every PNG once, up front, on worker threads, and the
//! epochs then only copy bytes (see [`crate::batch`]). Targets follow the paper:
//! - goal `s_T` = the state at the episode's goal frame (normally the last);
//! - remaining length `T - t`, trajectory `s_{t+1} .. s_T`, relative goal `s_T - s_t`;
//! - only frames `t < T` train the action networks (frame `T` has no action left to take).

use crate::error::{Result, TrainError};
use gcda_data::{Dataset, ImageKind};
use gcda_types::{ActionTypeLabel, HardToReachCase, StereoImage, SubtaskId};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// One frame with everything any network of the subtask trains on.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Position of the episode in [`SubtaskData::episodes`].
    pub episode: usize,
    /// Frame index `t` in its episode.
    pub t: usize,
    /// Global stereo image.
    pub global: StereoImage,
    /// Foveated stereo window at the recorded gaze, with the dataset's margin around the crop.
    pub fovea: StereoImage,
    /// `s_t` (20).
    pub state: [f32; 20],
    /// `a_t` (14).
    pub action: [f32; 14],
    /// Recorded gaze, raw pixels.
    pub gaze: [f32; 4],
    /// Right-wrist force/torque.
    pub force_torque: [f32; 6],
    /// Global / local label.
    pub label: ActionTypeLabel,
}

/// One episode of the subtask.
#[derive(Debug, Clone)]
pub struct EpisodeData {
    /// Episode index in the dataset.
    pub dataset_index: usize,
    /// Goal frame `T`.
    pub goal_frame: usize,
    /// Hard-to-reach case.
    pub case: HardToReachCase,
    /// Every state of the episode, `s_0 ..`.
    pub states: Vec<[f32; 20]>,
    /// Indices of its frames in [`SubtaskData::samples`].
    pub samples: std::ops::Range<usize>,
}

/// Every frame of one subtask in a dataset.
#[derive(Debug)]
pub struct SubtaskData {
    /// Dataset root.
    pub root: PathBuf,
    /// The subtask.
    pub subtask: SubtaskId,
    /// Raw camera resolution the gaze is in.
    pub raw_wh: [usize; 2],
    /// Global image resolution.
    pub global_wh: [usize; 2],
    /// Fovea resolution (the crop the networks see).
    pub fovea_wh: [usize; 2],
    /// Raw pixels stored around the crop on every side (`gcda_data::GcdaMeta::fovea_margin`):
    /// each sample's `fovea` is `fovea_wh + 2 margin` wide and high.
    pub fovea_margin: usize,
    /// The episodes, in dataset order.
    pub episodes: Vec<EpisodeData>,
    /// The frames, episode by episode.
    pub samples: Vec<Sample>,
}

impl SubtaskData {
    /// Decodes every episode of `subtask` in the dataset at `root` on `workers` threads;
    /// `on_episode` is called after each (for a progress bar).
    ///
    /// Errors name the dataset and what is missing: no global images (`image_kind` raw), no fovea
    /// columns, no raw size, no episode of the subtask, or an episode whose goal frame is past its end.
    pub fn load(
        root: &Path,
        subtask: SubtaskId,
        workers: usize,
        on_episode: &(dyn Fn() + Sync),
    ) -> Result<Self> {
        let invalid = |field: &str, message: String| TrainError::Invalid {
            path: root.to_path_buf(),
            field: field.into(),
            message,
        };
        let ds = Dataset::open(root).map_err(|e| invalid("dataset", e.to_string()))?;
        let meta = ds
            .gcda_meta()
            .ok_or_else(|| invalid("meta/gcda.json", "missing: not a gcda dataset".into()))?;
        if meta.image_kind != ImageKind::Global {
            return Err(invalid(
                "meta/gcda.json image_kind",
                "expected `global` (the trainer reads the global and foveated images)".into(),
            ));
        }
        let raw = meta.raw_size.ok_or_else(|| {
            invalid(
                "meta/gcda.json raw_size",
                "missing: the gaze needs the raw size".into(),
            )
        })?;
        let fovea = meta.fovea_size.ok_or_else(|| {
            invalid(
                "meta/gcda.json fovea_size",
                "missing: the dataset has no fovea columns".into(),
            )
        })?;
        let global = ds
            .info()
            .features
            .get(gcda_data::columns::IMAGE_LEFT)
            .and_then(|f| f.image_size())
            .ok_or_else(|| invalid("meta/info.json features", "no global image column".into()))?;

        let wanted: Vec<usize> = (0..ds.num_episodes())
            .filter(|&e| ds.episode_meta(e).is_ok_and(|m| m.subtask == subtask))
            .collect();
        if wanted.is_empty() {
            return Err(invalid(
                "subtask_index",
                format!(
                    "no episode of subtask `{}` (has: {:?})",
                    subtask.name(),
                    ds.subtasks()
                ),
            ));
        }
        let next = AtomicUsize::new(0);
        let results = Mutex::new(Vec::with_capacity(wanted.len()));
        std::thread::scope(|s| {
            for _ in 0..workers.max(1) {
                s.spawn(|| {
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&e) = wanted.get(i) else { break };
                        let r = ds.read_episode(e);
                        on_episode();
                        if let Ok(mut guard) = results.lock() {
                            guard.push((i, e, r));
                        }
                    }
                });
            }
        });
        let mut results = results
            .into_inner()
            .map_err(|_| invalid("dataset", "a loader thread panicked".into()))?;
        results.sort_by_key(|(i, _, _)| *i);

        let mut episodes = Vec::with_capacity(results.len());
        let mut samples = Vec::new();
        for (_, e, r) in results {
            let ep = r.map_err(|err| invalid(&format!("episode {e}"), err.to_string()))?;
            let n = ep.frames.len();
            if ep.meta.goal_frame >= n || n < 2 {
                return Err(invalid(
                    &format!("episode {e} goal_frame"),
                    format!(
                        "{} with {n} frames: need 2+ frames and a goal inside them",
                        ep.meta.goal_frame
                    ),
                ));
            }
            let start = samples.len();
            let mut states = Vec::with_capacity(n);
            for (t, f) in ep.frames.into_iter().enumerate() {
                let fovea_img = f
                    .fovea
                    .ok_or_else(|| invalid(&format!("episode {e} frame {t}"), "no foveated image".into()))?;
                let state = f.state.encode();
                states.push(state);
                samples.push(Sample {
                    episode: episodes.len(),
                    t,
                    global: f.images,
                    fovea: fovea_img,
                    state,
                    action: f.action.encode(),
                    gaze: f.gaze.encode(),
                    force_torque: f.force_torque.encode(),
                    label: f.action_type,
                });
            }
            episodes.push(EpisodeData {
                dataset_index: e,
                goal_frame: ep.meta.goal_frame,
                case: ep.meta.case,
                states,
                samples: start..samples.len(),
            });
        }
        let wh = |v: (u32, u32)| [v.0 as usize, v.1 as usize];
        Ok(Self {
            root: root.to_path_buf(),
            subtask,
            raw_wh: [raw[0] as usize, raw[1] as usize],
            global_wh: wh(global),
            fovea_wh: [fovea[0] as usize, fovea[1] as usize],
            fovea_margin: meta.fovea_margin as usize,
            episodes,
            samples,
        })
    }

    /// The goal state `s_T` of sample `i`.
    pub fn goal(&self, i: usize) -> &[f32; 20] {
        let s = &self.samples[i];
        let ep = &self.episodes[s.episode];
        &ep.states[ep.goal_frame]
    }

    /// Remaining length `T - t` of sample `i` (0 at and after the goal frame).
    pub fn remaining(&self, i: usize) -> usize {
        let s = &self.samples[i];
        self.episodes[s.episode].goal_frame.saturating_sub(s.t)
    }

    /// `s_{t+1} .. s_T` of sample `i`.
    pub fn future(&self, i: usize) -> &[[f32; 20]] {
        let s = &self.samples[i];
        let ep = &self.episodes[s.episode];
        if s.t >= ep.goal_frame {
            return &[];
        }
        &ep.states[s.t + 1..=ep.goal_frame]
    }

    /// Sample indices of the given episodes (positions in [`Self::episodes`]) that pass `keep`.
    pub fn indices(&self, episodes: &[usize], keep: impl Fn(usize) -> bool) -> Vec<usize> {
        episodes
            .iter()
            .flat_map(|&e| self.episodes[e].samples.clone())
            .filter(|&i| keep(i))
            .collect()
    }
}
