//! Closed-loop evaluation of trained policies on the simulated bench: the one home of trials,
//! scores and reports.
//!
//! - [`trials`]: closed-loop trials of Algorithm 1 on scenes derived from one seed, scored by the
//!   simulator's scorer (the paper's appendix criteria), with traces, recordings and per-trial
//!   observers.
//! - [`stats`]: success rates with 95 % Wilson intervals, the score table, the gaze line.
//! - [`store`]: a resumable result file per evaluation cell: every finished trial is on disk, a
//!   killed evaluation continues where it stopped, and changed settings are refused.
//! - [`ablation`]: the paper's Table IV as evaluation cells (method x subtask), its report and plot.
//! - [`gaze`]: the gaze predictor's error against visual distractors and backgrounds (the
//!   paper's gaze robustness figure), on fresh scenes.
//! - [`paper`]: the paper's published figures, printed beside ours.
//! - [`oracle`], [`rollout`], [`trace_plot`]: the `--oracle-gaze` diagnostic, rollouts as dataset
//!   episodes, and per-trial approach plots.
//!
//! The crate meets the networks only through `gcda_runtime`'s `PolicyProvider` trait, so it
//! evaluates any policy (trained GC-DA runs, ablations, a future baseline) the same way, and it
//! does not build burn.

pub mod ablation;
pub mod error;
pub mod gaze;
pub mod oracle;
pub mod paper;
mod plot;
pub mod rollout;
pub mod stats;
pub mod store;
pub mod trace_plot;
pub mod trials;

pub use error::{EvalError, Result};
pub use stats::{gaze_error_line, score_table, wilson_interval};
pub use store::TrialStore;
pub use trials::{
    NoObserver, Seen, SubtaskScore, Trial, TrialLog, TrialObserver, TrialOptions, check_subtasks_of,
    closed_loop_trials, consecutive_subtasks,
};
