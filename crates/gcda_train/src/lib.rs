//! Training of every network a GC-DA subtask needs (paper, Appendix "Model training details").
//!
//! - [`run`]: `gcda train` — plans the networks Table I gives a subtask and trains them into one
//!   run directory with a summary of the paper's validation metrics.
//! - [`fit`]: the loop shared by every network (RAdam steps, validation, best/last checkpoints,
//!   resume that reproduces an uninterrupted run).
//! - [`jobs`]: per-network loss and validation metrics (goal mm, accuracy, gaze px).
//! - [`data`]: the subtask's frames decoded once into memory by worker threads.
//! - [`batch`]: normalisation statistics, augmented batch assembly on a background thread.
//! - [`bench`]: training-step timings for `gcda bench train` (compared with the PyTorch twin).
//! - [`synthetic_gaze`]: `gcda bench gaze-synthetic` — the gaze predictor on one-blob images with
//!   the eye tracker's noise: does it localize, and how close to the noise floor.
//! - [`split`]: the 90/10 train/validation split by episode, seeded.
//! - [`augment`]: the appendix's augmentation — random brightness, contrast, saturation and hue,
//!   and random erasing (Zhong et al.) — on 8-bit stereo images, seeded per sample.
//! - [`metrics`]: per-epoch metrics, written as CSV and drawn as PNG/SVG loss curves.
//! - [`rundir`]: the run directory (config, dataset fingerprint, git commit, metrics, curves),
//!   every file written atomically.

pub mod augment;
pub mod batch;
pub mod bench;
pub mod data;
pub mod error;
pub mod fit;
pub mod jobs;
pub mod metrics;
pub mod run;
pub mod rundir;
pub mod split;
pub mod synthetic_gaze;

pub use augment::{AugmentConfig, augment_stereo};
pub use batch::{GoalStatistics, GripperAction, TrajectoryStatistics};
pub use error::TrainError;
pub use fit::LrDecay;
pub use metrics::{MetricRow, MetricsLog};
pub use run::{
    GAZE_GLOBAL_SHARE, MAX_REPEAT_SHARE, NetworkKind, Schedule, TrainOptions, TrainSummary, check_options,
    train,
};
pub use rundir::{RunDir, RunManifest, dataset_fingerprint};
pub use split::EpisodeSplit;
