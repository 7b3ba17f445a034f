//! The gaze predictor must localize: on synthetic one-blob images (`gcda bench gaze-synthetic` at
//! the test size), trained by the trainer's own gaze job, the mixture's mode ends far below the
//! constant predictor's error (~0.2x of it after 4,000 steps in a release run; the plateau before
//! the predictor finds the blob lasts ~2,000 steps at this size).

use gcda_train::synthetic_gaze::{SyntheticGazeConfig, run};

#[test]
fn gaze_predictor_localizes_a_blob() {
    let cfg = SyntheticGazeConfig::tiny(5000);
    let report = run(&cfg, &indicatif::ProgressBar::hidden()).unwrap();
    let last = report.last().unwrap();
    assert!(
        last.mode_px < 0.35 * report.constant_px,
        "mode {:.2} px, constant {:.2} px, floor {:.2} px",
        last.mode_px,
        report.constant_px,
        report.floor_px
    );
}
