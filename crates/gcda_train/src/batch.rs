//! Batches: normalisation statistics, host-side batch assembly with augmentation, and the
//! background thread that assembles the next batches while the model trains on the current one.
//!
//! A batch is built from plain `f32` vectors on a loader thread (copy the decoded 8-bit images,
//! augment them with a per-sample seed, scale to `[0, 1]`, normalise the vectors) and only turned
//! into tensors on the training thread, so the network never waits for image work. The batch
//! order and every augmentation draw derive from `(run seed, network, epoch, sample)`, so a run
//! resumed at epoch `k` sees exactly the batches an uninterrupted run sees.

use crate::augment::{
    AugmentConfig, augment_stereo, crop_shift, gaze_shift, sample_seed, shift_gaze, translate,
};
use crate::data::SubtaskData;
use crate::error::{Result, TrainError};
use burn::tensor::{Device, Tensor, TensorData};
use gcda_nn::norm::Normalizer;
pub use gcda_policy::bundle::{GripperAction, Normalizers, TrajectoryNormalizer};
use gcda_types::StereoImage;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

use std::sync::Arc;
use std::sync::mpsc::{Receiver, sync_channel};

fn moments(rows: impl Iterator<Item = Vec<f32>>, d: usize) -> (Vec<f32>, Vec<f32>) {
    let mut n = 0f64;
    let mut sum = vec![0f64; d];
    let mut sq = vec![0f64; d];
    for r in rows {
        n += 1.0;
        for (k, v) in r.iter().enumerate().take(d) {
            sum[k] += f64::from(*v);
            sq[k] += f64::from(*v) * f64::from(*v);
        }
    }
    let n = n.max(1.0);
    let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
    let std = sq
        .iter()
        .zip(&mean)
        .map(|(q, m)| ((q / n - m * m).max(0.0)).sqrt() as f32)
        .collect();
    (mean.into_iter().map(|m| m as f32).collect(), std)
}

/// Which statistics normalise the global network's goal target `s_T` (paper-silent).
///
/// The goal is the state the demonstration ends in, and the precision a subtask needs sits in
/// dimensions the ending states hardly vary in: GraspBanana closes its left hand on the table at
/// nearly the same height in every scene (the goal's height spreads by millimetres), while the
/// hand's height over all frames of an episode spreads by ~10 cm. Normalised with the statistics
/// of all states, a 4 mm height error (a failed grasp, see `gcda bench tolerance`) costs
/// 0.04^2 in the ℓ2 loss, next to unit-variance targets elsewhere: the loss does not see it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GoalStatistics {
    /// The state's statistics over all frames, as every other state input and output (what run
    /// directories without this field used).
    AllFrames,
    /// The goal's own statistics, over the goal of every acting frame (std floor 1 mm / 0.001, as
    /// the state's), so each goal dimension's ℓ2 weight follows how much goals vary.
    #[default]
    GoalFrames,
}

impl std::str::FromStr for GoalStatistics {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "all-frames" => Ok(GoalStatistics::AllFrames),
            "goal-frames" => Ok(GoalStatistics::GoalFrames),
            other => Err(format!("`{other}`: expected `all-frames` or `goal-frames`")),
        }
    }
}

impl std::fmt::Display for GoalStatistics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            GoalStatistics::AllFrames => "all-frames",
            GoalStatistics::GoalFrames => "goal-frames",
        })
    }
}

impl GoalStatistics {
    /// The value of a run manifest without this field.
    pub fn legacy() -> Self {
        GoalStatistics::AllFrames
    }
}

/// How a goal-conditioned trajectory's states are normalised (paper-silent; see
/// [`gcda_policy::bundle::TrajectoryNormalizer`] for why the goal-relative form exists).
///
/// The default is goal-relative: on GraspBanana (400 demonstrations, `sim`, 50 unseen scenes,
/// everything else equal) it succeeds in 50/50 trials where absolute states succeed in 29/50
/// (docs/benchmarks.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrajectoryStatistics {
    /// Every row as an absolute state, with the state's statistics over all frames (what run
    /// directories without this field used, and what NoGC networks always use).
    Absolute,
    /// Row `r` steps before the goal as `s_{T-r} - s_T`, with that difference's statistics over
    /// the training episodes at `r` steps to go (std floor 1 mm / 0.001); decoded against the
    /// predicted goal at run time.
    #[default]
    GoalRelative,
}

impl std::str::FromStr for TrajectoryStatistics {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "absolute" => Ok(TrajectoryStatistics::Absolute),
            "goal-relative" => Ok(TrajectoryStatistics::GoalRelative),
            other => Err(format!("`{other}`: expected `absolute` or `goal-relative`")),
        }
    }
}

impl std::fmt::Display for TrajectoryStatistics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TrajectoryStatistics::Absolute => "absolute",
            TrajectoryStatistics::GoalRelative => "goal-relative",
        })
    }
}

impl TrajectoryStatistics {
    /// The value of a run manifest without this field.
    pub fn legacy() -> Self {
        TrajectoryStatistics::Absolute
    }
}

/// Goal-relative trajectory statistics: `s_{T-r} - s_T` over the episodes `episodes`, for `r` from
/// 1 to the longest episode's goal frame (each episode counted once per `r` it reaches).
fn fit_trajectory(data: &SubtaskData, episodes: &[usize]) -> Result<TrajectoryNormalizer> {
    let longest = episodes
        .iter()
        .filter_map(|&e| data.episodes.get(e))
        .map(|e| e.goal_frame)
        .max()
        .unwrap_or(0);
    let steps_to_go = (1..=longest.max(1))
        .map(|r| {
            let rows = episodes
                .iter()
                .filter_map(|&e| data.episodes.get(e))
                .filter(|e| e.goal_frame >= r)
                .map(|e| {
                    let (s, g) = (&e.states[e.goal_frame - r], &e.states[e.goal_frame]);
                    s.iter().zip(g).map(|(a, b)| a - b).collect::<Vec<f32>>()
                });
            let (m, sd) = moments(rows, 20);
            Normalizer::from_stats(m, sd, 1e-3).map_err(|e| TrainError::Config {
                field: "normalizers",
                message: format!("trajectory, {r} steps to go: {e}"),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(TrajectoryNormalizer { steps_to_go })
}

/// Normalisation statistics over the training episodes `episodes` (positions in `data.episodes`).
pub fn fit_normalizers(
    data: &SubtaskData,
    episodes: &[usize],
    goal_statistics: GoalStatistics,
    trajectory_statistics: TrajectoryStatistics,
    gripper_action: GripperAction,
) -> Result<Normalizers> {
    let all = data.indices(episodes, |_| true);
    let acting = data.indices(episodes, |i| data.remaining(i) > 0);
    let local = data.indices(episodes, |i| {
        data.remaining(i) > 0 && data.samples[i].label == gcda_types::ActionTypeLabel::Local
    });
    let rel = |i: usize| -> Vec<f32> {
        let g = data.goal(i);
        g.iter().zip(&data.samples[i].state).map(|(a, b)| a - b).collect()
    };
    let norm = |(m, s): (Vec<f32>, Vec<f32>), floor: f32, what: &str| {
        Normalizer::from_stats(m, s, floor).map_err(|e| TrainError::Config {
            field: "normalizers",
            message: format!("{what}: {e}"),
        })
    };
    // Without local frames (a Global subtask) the relative goal is never used; keep it
    // well-defined from all acting frames.
    let rel_rows = if local.is_empty() { &acting } else { &local };
    Ok(Normalizers {
        state: norm(
            moments(all.iter().map(|&i| data.samples[i].state.to_vec()), 20),
            1e-3,
            "state",
        )?,
        goal: match goal_statistics {
            GoalStatistics::AllFrames => None,
            GoalStatistics::GoalFrames => Some(norm(
                moments(acting.iter().map(|&i| data.goal(i).to_vec()), 20),
                1e-3,
                "goal",
            )?),
        },
        action: norm(
            moments(
                acting.iter().map(|&i| {
                    let s = &data.samples[i];
                    gripper_action.encode(&s.state, &s.action)
                }),
                14,
            ),
            1e-4,
            "action",
        )?,
        relative_goal: norm(
            moments(rel_rows.iter().map(|&i| rel(i)), 20),
            1e-3,
            "relative goal",
        )?,
        force_torque: norm(
            moments(all.iter().map(|&i| data.samples[i].force_torque.to_vec()), 6),
            1e-2,
            "force/torque",
        )?,
        gaze: Normalizers::gaze_for_raw(data.raw_wh),
        trajectory: match trajectory_statistics {
            TrajectoryStatistics::Absolute => None,
            TrajectoryStatistics::GoalRelative => Some(fit_trajectory(data, episodes)?),
        },
        gripper_action,
    })
}

/// Which image a network looks at (the run's `policy.json` records it).
pub use gcda_policy::bundle::ImageInput as ImageSource;

/// One training item: a frame of one of the loader's datasets and its class label (classifiers).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Item {
    /// Which dataset of the loader (`0` unless the network trains on two subtasks, as the NSC).
    pub source: usize,
    /// Frame index in that dataset's samples.
    pub index: usize,
    /// Class label (0 for regression networks).
    pub label: usize,
    /// Which repetition of its frame this item is (0 for the first; a frame repeated to weigh
    /// more, as the gaze predictor's global-phase frames, gets its own augmentation per copy).
    pub copy: u32,
}

/// A batch as host vectors, ready to become tensors.
#[derive(Debug, Clone)]
pub struct HostBatch {
    /// The items.
    pub items: Vec<Item>,
    /// `[b, 6, h, w]` in `[0, 1]`.
    pub image: Vec<f32>,
    /// `[w, h]` of `image`.
    pub image_wh: [usize; 2],
    /// `[b, 20]` normalised `s_t`.
    pub state: Vec<f32>,
    /// `[b, 4]` recorded gaze, raw pixels.
    pub gaze_px: Vec<f32>,
    /// `[b, 4]` normalised gaze.
    pub gaze: Vec<f32>,
    /// `[b, 14]` normalised `a_t`.
    pub action: Vec<f32>,
    /// `[b, 20]` normalised `s_T - s_t`.
    pub relative_goal: Vec<f32>,
    /// `[b, 20]` normalised `s_T`.
    pub goal: Vec<f32>,
    /// `T - t` per row.
    pub lengths: Vec<usize>,
    /// Frame index `t` of each row in its episode.
    pub frames: Vec<usize>,
    /// `[b, traj_len, 20]` normalised `s_{t+1} .. s_T`, zero-padded.
    pub trajectory: Vec<f32>,
    /// Rows of `trajectory` per batch row.
    pub traj_len: usize,
    /// `[b, 6]` normalised F/T.
    pub force_torque: Vec<f32>,
    /// Class labels.
    pub labels: Vec<usize>,
}

impl HostBatch {
    /// Rows.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether the batch has no rows.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// A `[b, d]` tensor from one of the vectors.
    pub fn rows(&self, data: &[f32], d: usize, device: &Device) -> Tensor<2> {
        Tensor::from_data(TensorData::new(data.to_vec(), [self.len(), d]), device)
    }

    /// The image tensor.
    pub fn image_tensor(&self, device: &Device) -> Tensor<4> {
        let [w, h] = self.image_wh;
        Tensor::from_data(TensorData::new(self.image.clone(), [self.len(), 6, h, w]), device)
    }

    /// The trajectory target tensor `[b, traj_len, 20]`.
    pub fn trajectory_tensor(&self, device: &Device) -> Tensor<3> {
        Tensor::from_data(
            TensorData::new(self.trajectory.clone(), [self.len(), self.traj_len, 20]),
            device,
        )
    }
}

/// What the loader assembles.
#[derive(Debug, Clone)]
pub struct LoaderSpec {
    /// The datasets items refer to.
    pub sources: Vec<Arc<SubtaskData>>,
    /// Statistics (of source 0's training split).
    pub norms: Arc<Normalizers>,
    /// Image the network sees.
    pub image: ImageSource,
    /// Batch size.
    pub batch_size: usize,
    /// Augmentation of training batches.
    pub augment: AugmentConfig,
    /// Longest trajectory kept (`max_len` of the network); longer remainders are truncated.
    pub max_len: usize,
    /// Trajectory targets relative to the goal ([`Normalizers::trajectory`]; goal-conditioned
    /// trajectory networks only): row `j` of `n` is `n - 1 - j` steps before the goal.
    pub goal_relative_trajectory: bool,
}

fn push_image(out: &mut Vec<f32>, img: &StereoImage) {
    for eye in [&img.left, &img.right] {
        let (w, h) = (eye.width as usize, eye.height as usize);
        for ch in 0..3 {
            for p in 0..w * h {
                out.push(f32::from(eye.data[p * 3 + ch]) / 255.0);
            }
        }
    }
}

impl LoaderSpec {
    /// Builds the batch of `items`; `seed` = `Some(run seed mixed with network and epoch)` augments
    /// each row with its own derived seed, `None` leaves images untouched (validation).
    pub fn build(&self, items: &[Item], seed: Option<(u64, u64)>) -> Result<HostBatch> {
        let b = items.len();
        let first = self.sources.first().ok_or(TrainError::Config {
            field: "loader",
            message: "no dataset".into(),
        })?;
        let image_wh = match self.image {
            ImageSource::Fovea => first.fovea_wh,
            ImageSource::Global => first.global_wh,
        };
        let traj_len = items
            .iter()
            .map(|it| self.sources[it.source].remaining(it.index).min(self.max_len))
            .max()
            .unwrap_or(0)
            .max(1);
        let n = &self.norms;
        let norm = |nz: &Normalizer, xs: &[f32]| {
            nz.normalize_row(xs).map_err(|e| TrainError::Config {
                field: "normalizers",
                message: e.to_string(),
            })
        };
        let mut out = HostBatch {
            items: items.to_vec(),
            image: Vec::with_capacity(b * 6 * image_wh[0] * image_wh[1]),
            image_wh,
            state: Vec::with_capacity(b * 20),
            gaze_px: Vec::with_capacity(b * 4),
            gaze: Vec::with_capacity(b * 4),
            action: Vec::with_capacity(b * 14),
            relative_goal: Vec::with_capacity(b * 20),
            goal: Vec::with_capacity(b * 20),
            lengths: Vec::with_capacity(b),
            frames: Vec::with_capacity(b),
            trajectory: vec![0.0; b * traj_len * 20],
            traj_len,
            force_torque: Vec::with_capacity(b * 6),
            labels: Vec::with_capacity(b),
        };
        for (row, it) in items.iter().enumerate() {
            let data = &self.sources[it.source];
            let s = &data.samples[it.index];
            let (img, margin) = match self.image {
                ImageSource::Fovea => (&s.fovea, data.fovea_margin),
                ImageSource::Global => (&s.global, 0),
            };
            let stored = [image_wh[0] + 2 * margin, image_wh[1] + 2 * margin];
            if [img.left.width as usize, img.left.height as usize] != stored {
                return Err(TrainError::Invalid {
                    path: data.root.clone(),
                    field: format!(
                        "episode {} frame {} image",
                        data.episodes[s.episode].dataset_index, s.t
                    ),
                    message: format!(
                        "{}x{}, expected {}x{}{}",
                        img.left.width,
                        img.left.height,
                        stored[0],
                        stored[1],
                        if margin > 0 {
                            format!(" (the crop and its {margin}-pixel margin)")
                        } else {
                            String::new()
                        }
                    ),
                });
            }
            let aug_seed = seed.map(|(run, epoch)| {
                sample_seed(
                    run,
                    epoch,
                    u64::from(it.copy) << 48 | (it.source as u64) << 32 | it.index as u64,
                )
            });
            // The crop inside the stored window: its centre, moved by the crop shift in training.
            let [dx, dy] = aug_seed.map_or([0, 0], |sd| crop_shift(self.augment.crop_shift_px, margin, sd));
            // The global image translated (gaze predictor only): the recorded gaze moves with it.
            let [sx, sy] = match (self.image, aug_seed) {
                (ImageSource::Global, Some(sd)) => gaze_shift(self.augment.gaze_shift_px, sd),
                _ => [0, 0],
            };
            let view = if margin > 0 {
                let (x0, y0) = ((margin as i64 + dx) as u32, (margin as i64 + dy) as u32);
                let (w, h) = (image_wh[0] as u32, image_wh[1] as u32);
                Cow::Owned(StereoImage {
                    left: img.left.crop(x0, y0, w, h),
                    right: img.right.crop(x0, y0, w, h),
                })
            } else if sx != 0 || sy != 0 {
                Cow::Owned(StereoImage {
                    left: translate(&img.left, [sx, sy]),
                    right: translate(&img.right, [sx, sy]),
                })
            } else {
                Cow::Borrowed(img)
            };
            match aug_seed {
                Some(sd) => {
                    let mut copy = view.into_owned();
                    augment_stereo(&mut [&mut copy], &self.augment, sd);
                    push_image(&mut out.image, &copy);
                }
                None => push_image(&mut out.image, &view),
            }
            // The gaze input follows the crop: a crop moved by (dx, dy) is the one a gaze that far
            // from the recorded one would have taken. The gaze label follows a translated global
            // image, in raw pixels.
            let raw_per_global = [0, 1].map(|k| data.raw_wh[k] as f32 / image_wh[k] as f32);
            let gaze = shift_gaze(shift_gaze(s.gaze, [dx, dy], [1.0, 1.0]), [sx, sy], raw_per_global);
            out.state.extend(norm(&n.state, &s.state)?);
            out.gaze_px.extend_from_slice(&gaze);
            out.gaze.extend(norm(&n.gaze, &gaze)?);
            out.action
                .extend(norm(&n.action, &n.gripper_action.encode(&s.state, &s.action))?);
            let goal = data.goal(it.index);
            let rel: Vec<f32> = goal.iter().zip(&s.state).map(|(a, b)| a - b).collect();
            out.relative_goal.extend(norm(&n.relative_goal, &rel)?);
            out.goal.extend(norm(n.goal(), goal)?);
            let future = data.future(it.index);
            let len = future.len().min(self.max_len);
            out.lengths.push(len.max(1));
            out.frames.push(s.t);
            let rel_goal = self.goal_relative_trajectory.then_some(&goal[..]);
            for (j, st) in future.iter().take(len).enumerate() {
                let at = (row * traj_len + j) * 20;
                let y = n
                    .normalize_trajectory_state(st, rel_goal, len - 1 - j)
                    .map_err(|message| TrainError::Config {
                        field: "normalizers",
                        message,
                    })?;
                out.trajectory[at..at + 20].copy_from_slice(&y);
            }
            out.force_torque.extend(norm(&n.force_torque, &s.force_torque)?);
            out.labels.push(it.label);
        }
        Ok(out)
    }

    /// The visiting order of an epoch: `items` shuffled with `seed` (deterministic).
    pub fn epoch_order(items: &[Item], seed: u64) -> Vec<Item> {
        let mut v = items.to_vec();
        v.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        v
    }

    /// Starts a thread that assembles the batches of one epoch, in order, at most `ahead` batches
    /// in advance. The last partial batch is kept.
    pub fn spawn_epoch(
        self: &Arc<Self>,
        order: Vec<Item>,
        seed: (u64, u64),
        ahead: usize,
    ) -> Receiver<Result<HostBatch>> {
        let (tx, rx) = sync_channel(ahead.max(1));
        let spec = Arc::clone(self);
        std::thread::spawn(move || {
            for chunk in order.chunks(spec.batch_size.max(1)) {
                if tx.send(spec.build(chunk, Some(seed))).is_err() {
                    break;
                }
            }
        });
        rx
    }
}
