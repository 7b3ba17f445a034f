//! LeRobot v3.0 dataset reader/writer with the GC-DA columns, stats and a prefetching sampler.
//!
//! - [`columns`]: every column, file and metadata key of a GC-DA dataset (start here).
//! - [`DatasetWriter`]: create / append / resume, atomic commits ([`fsutil`] has the protocol).
//! - [`Dataset`]: open + validate metadata, [`FrameReader`] for random access, typed episodes.
//! - [`Sampler`]: seeded, multi-threaded, prefetching frame iterator for training.
//! - [`validate()`], [`info`], [`stats()`], [`compute_stats`], [`view()`], [`write_png`]: what the
//!   `gcda dataset ...` commands call.
//! - [`gcda_compat`]: what a (foreign) dataset lacks for GC-DA training.

pub mod api;
pub mod columns;
mod digest;
pub mod error;
pub mod frame;
pub mod fsutil;
pub mod image;
pub mod meta;
mod pq;
pub mod reader;
pub mod record;
pub mod sampler;
pub mod stats;
pub mod synth;
pub mod validate;
pub mod view;
pub mod writer;

pub use api::{DatasetSummary, EpisodeSummary, FeatureSummary, compute_stats, info, stats, view};
pub use error::{DataError, Result};
pub use frame::{Episode, EpisodeMeta, Frame};
pub use fsutil::{Recovery, recover};
pub use image::{PngCompression, decode_png, encode_png, read_png, write_png};
pub use meta::{Dtype, FeatureSpec, Features, GcdaMeta, ImageKind, Info};
pub use reader::{Dataset, EpisodeGcda, EpisodeInfo, FrameReader};
pub use record::{Record, Value};
pub use sampler::{Order, Sampler, SamplerConfig, visiting_order};
pub use stats::{FeatureStats, Stats};
pub use validate::{
    CompatReport, ValidationReport, gcda_compat, validate, verify_checksums, verify_dataset_checksums,
};
pub use view::{ViewOptions, contact_sheet};
pub use writer::{DatasetConfig, DatasetWriter, FailPoint, WriteSummary, WriterOptions};
