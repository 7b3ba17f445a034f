//! Parameter counts and FLOPs per batch-1 forward of every network at both presets.
//!
//! Prints the README table: `cargo test -p gcda_policy --test counts -- --nocapture`.

// Test helpers outside #[test] fns: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use burn::module::Module;
use gcda_policy::classifier::{AnnotationClassifierConfig, ConvClassifierConfig};
use gcda_policy::gaze::GazePredictorConfig;
use gcda_policy::method::{LocalNetConfig, Method, Preset};

#[test]
fn parameter_counts_and_flops() {
    let device = gcda_nn::cpu_device();
    println!("| network | preset | parameters | GFLOP / forward (batch 1) |");
    println!("|---|---|---|---|");
    for (preset, name) in [(Preset::Paper, "paper"), (Preset::Sim, "sim")] {
        let row = |net: &str, params: usize, flops: u64| {
            assert!(params > 0 && flops > 0, "{net}");
            println!("| {net} | {name} | {params} | {:.4} |", flops as f64 / 1e9);
        };
        let gaze = if preset == Preset::Paper {
            GazePredictorConfig::paper()
        } else {
            GazePredictorConfig::sim()
        };
        row(
            "gaze predictor",
            gaze.init(&device).unwrap().num_params(),
            gaze.flops(1),
        );
        for m in Method::ALL {
            let g = m.global_config(preset);
            let len = g.max_len / 2;
            row(
                &format!("global action ({}), T-t = {len}", m.name()),
                g.init(&device).unwrap().num_params(),
                g.flops(1, len),
            );
        }
        for (m, ft) in [
            (Method::GcDa, false),
            (Method::GcDa, true),
            (Method::NogcLocal, false),
            (Method::Traj, false),
        ] {
            let label = format!("local action ({}{})", m.name(), if ft { ", F/T" } else { "" });
            match m.local_config(preset, ft) {
                LocalNetConfig::Reactive(c) => row(&label, c.init(&device).unwrap().num_params(), c.flops(1)),
                LocalNetConfig::Trajectory(c) => row(
                    &label,
                    c.init(&device).unwrap().num_params(),
                    c.flops(1, c.max_len / 2),
                ),
            }
        }
        let (atc, case, annot) = if preset == Preset::Paper {
            (
                ConvClassifierConfig::atc_paper(),
                ConvClassifierConfig::case_paper(),
                AnnotationClassifierConfig::paper(),
            )
        } else {
            (
                ConvClassifierConfig::atc_sim(),
                ConvClassifierConfig::case_sim(),
                AnnotationClassifierConfig::sim(),
            )
        };
        row("ATC / NSC", atc.init(&device).unwrap().num_params(), atc.flops(1));
        row(
            "case classifier",
            case.init(&device).unwrap().num_params(),
            case.flops(1),
        );
        row(
            "annotation classifier",
            annot.init(&device).unwrap().num_params(),
            annot.flops(1),
        );
    }
}
