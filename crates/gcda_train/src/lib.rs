//! Training of every network a GC-DA subtask needs (paper, Appendix "Model training details").
//!
//! This landing holds the parts of the training pipeline that do not touch tensors:
//! - [`split`]: the 90/10 train/validation split by episode, seeded.
//! - [`augment`]: the appendix's augmentation — random brightness, contrast, saturation and hue,
//!   and random erasing (Zhong et al.) — on 8-bit stereo images, seeded per sample.
//! - [`metrics`]: per-epoch metrics, written as CSV and drawn as PNG/SVG loss curves.
//! - [`rundir`]: the run directory (config, dataset fingerprint, git commit, metrics, curves),
//!   every file written atomically.

pub mod augment;
pub mod error;
pub mod metrics;
pub mod rundir;
pub mod split;

pub use augment::{AugmentConfig, augment_stereo};
pub use error::TrainError;
pub use metrics::{MetricRow, MetricsLog};
pub use rundir::{RunDir, RunManifest, dataset_fingerprint};
pub use split::EpisodeSplit;
