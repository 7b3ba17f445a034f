//! `gcda eval gaze`: the gaze predictor's error on fresh scenes as clutter and backgrounds change,
//! the paper's gaze robustness figure (mean Euclidean error in pixels against 0-7 visual
//! distractors, and across backgrounds with seven).
//!
//! Each condition (a number of distractors on the known or the novel table cloths) is a set of
//! scenes collected by the simulator's expert with its eye tracker, in memory, from one seed (scene
//! `i` of every condition uses the same episode seed, so conditions differ in the clutter and the
//! cloth, not in which seeds they drew). The predictor sees each frame's global image, as at run
//! time, and its answer is compared with the recorded gaze (the paper's "human gaze"), over every
//! frame and at each episode's first frame, where the hand gives no cue. The constant predictor
//! (the condition's own mean recorded gaze, a lower bound of what a predictor that ignores the
//! image can reach on it) is reported beside it.

use crate::error::{EvalError, Result};
use gcda_runtime::PolicyProvider;
use gcda_sim::objects::Backdrop;
use gcda_types::{Gaze, SubtaskId, TaskId, VisionPreset};
use indicatif::{ProgressBar, ProgressStyle};
use plotters::prelude::*;
use serde::Serialize;
use std::path::Path;

/// What to evaluate.
#[derive(Debug, Clone)]
pub struct GazeEvalOptions {
    /// The task and its subtask whose gaze predictor is evaluated.
    pub task: TaskId,
    /// The subtask.
    pub subtask: SubtaskId,
    /// Seed of the scenes (choose one no training set used).
    pub seed: u64,
    /// Scenes per condition.
    pub scenes: usize,
    /// Distractor counts, each a condition on the known cloths.
    pub distractors: Vec<usize>,
    /// Distractor count of the backdrop comparison (known against novel cloths; the paper: 7).
    /// `None`: no comparison.
    pub backdrop_distractors: Option<usize>,
    /// Camera preset.
    pub preset: VisionPreset,
    /// Show a progress bar.
    pub progress: bool,
}

/// One condition's errors, raw pixels, mean of both eyes' radial errors.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GazeCondition {
    /// Distractors on the table.
    pub distractors: usize,
    /// Table cloths: `known` or `novel`.
    pub backdrop: String,
    /// Scenes and frames evaluated.
    pub scenes: usize,
    /// Frames evaluated.
    pub frames: usize,
    /// The predictor against the recorded gaze, over all frames.
    pub error_px: f64,
    /// The same at each episode's first frame.
    pub error_t0_px: f64,
    /// The constant predictor (the condition's mean recorded gaze), over all frames.
    pub constant_px: f64,
    /// The constant predictor at the first frames (their own mean).
    pub constant_t0_px: f64,
}

/// Mean of the two eyes' radial distances between `a` and `b`.
fn error_px(a: &Gaze, b: &Gaze) -> f64 {
    let d = |p: [f32; 2], q: [f32; 2]| f64::from((p[0] - q[0]).hypot(p[1] - q[1]));
    0.5 * (d(a.left_px, b.left_px) + d(a.right_px, b.right_px))
}

/// The mean gaze of `gazes` (each coordinate averaged).
fn mean_gaze(gazes: &[Gaze]) -> Gaze {
    let n = gazes.len().max(1) as f32;
    let sum = gazes.iter().fold([0.0f32; 4], |acc, g| {
        let e = g.encode();
        [acc[0] + e[0], acc[1] + e[1], acc[2] + e[2], acc[3] + e[3]]
    });
    Gaze {
        left_px: [sum[0] / n, sum[1] / n],
        right_px: [sum[2] / n, sum[3] / n],
    }
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    s / n.max(1) as f64
}

/// The conditions `opts` asks for, in order: each distractor count on the known cloths, then the
/// backdrop comparison's novel cloths (its known counterpart is reused when the count is among
/// the distractor conditions).
fn conditions(opts: &GazeEvalOptions) -> Vec<(usize, Backdrop)> {
    let mut out: Vec<(usize, Backdrop)> = opts.distractors.iter().map(|&d| (d, Backdrop::Known)).collect();
    if let Some(d) = opts.backdrop_distractors {
        for c in [(d, Backdrop::Known), (d, Backdrop::Novel)] {
            if !out.contains(&c) {
                out.push(c);
            }
        }
    }
    out
}

fn backdrop_name(b: Backdrop) -> &'static str {
    match b {
        Backdrop::Known => "known",
        Backdrop::Novel => "novel",
    }
}

/// Evaluates the gaze predictor of `opts.subtask` (from `provider`) on every condition.
pub fn evaluate_gaze(
    provider: &mut dyn PolicyProvider,
    opts: &GazeEvalOptions,
) -> Result<Vec<GazeCondition>> {
    if opts.scenes == 0 {
        return Err(EvalError::Subtasks(
            "gaze evaluation: at least one scene per condition".into(),
        ));
    }
    if !opts.task.spec().subtasks.contains(&opts.subtask) {
        return Err(EvalError::Subtasks(format!(
            "`{}` is not a subtask of task `{}`",
            opts.subtask.name(),
            opts.task.name()
        )));
    }
    let conds = conditions(opts);
    let bar = if opts.progress {
        ProgressBar::new((conds.len() * opts.scenes) as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} scenes, {elapsed} elapsed, eta {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_prefix(format!("gaze {}", opts.subtask.name()));
    let mut out = Vec::with_capacity(conds.len());
    for (distractors, backdrop) in conds {
        bar.set_message(format!(
            "{distractors} distractors, {} cloths",
            backdrop_name(backdrop)
        ));
        let mut cfg = gcda_sim::CollectConfig::new(opts.preset);
        cfg.task.distractors = [distractors, distractors];
        cfg.task.backdrop = backdrop;
        let policy = provider
            .policy(opts.subtask)
            .map_err(|source| EvalError::Policy {
                what: format!("the gaze predictor of `{}`", opts.subtask.name()),
                source,
            })?;
        // (predicted, recorded) per frame, and whether it is an episode's first frame.
        let mut pairs: Vec<(Gaze, Gaze, bool)> = Vec::new();
        let mut failure: Option<gcda_runtime::PolicyError> = None;
        gcda_sim::collect::collect_episodes_range(
            &cfg,
            opts.task,
            opts.subtask,
            0..opts.scenes,
            opts.seed,
            |ep| -> std::result::Result<(), gcda_runtime::PolicyError> {
                for (t, f) in ep.frames.iter().enumerate() {
                    match policy.gaze(&f.images) {
                        Ok(g) => pairs.push((g, f.gaze, t == 0)),
                        Err(e) => {
                            failure.get_or_insert(e.clone());
                            return Err(e);
                        }
                    }
                }
                bar.inc(1);
                Ok(())
            },
        )
        .map_err(|source| match failure.take() {
            Some(source) => EvalError::Policy {
                what: format!("predicting the gaze of `{}`", opts.subtask.name()),
                source,
            },
            None => EvalError::Collect {
                what: format!(
                    "collecting {} scenes of `{}` with {distractors} distractors",
                    opts.scenes,
                    opts.subtask.name()
                ),
                source,
            },
        })?;
        let recorded: Vec<Gaze> = pairs.iter().map(|p| p.1).collect();
        let first: Vec<Gaze> = pairs.iter().filter(|p| p.2).map(|p| p.1).collect();
        let (c_all, c_t0) = (mean_gaze(&recorded), mean_gaze(&first));
        out.push(GazeCondition {
            distractors,
            backdrop: backdrop_name(backdrop).into(),
            scenes: opts.scenes,
            frames: pairs.len(),
            error_px: mean(pairs.iter().map(|(p, r, _)| error_px(p, r))),
            error_t0_px: mean(pairs.iter().filter(|p| p.2).map(|(p, r, _)| error_px(p, r))),
            constant_px: mean(recorded.iter().map(|r| error_px(&c_all, r))),
            constant_t0_px: mean(first.iter().map(|r| error_px(&c_t0, r))),
        });
    }
    bar.finish_and_clear();
    Ok(out)
}

/// The conditions as a markdown table (with the raw image width, so errors read as a fraction
/// of it too).
pub fn gaze_table(conds: &[GazeCondition], preset: &VisionPreset) -> String {
    let w = f64::from(preset.raw.width);
    let mut md = String::from(
        "| distractors | cloths | scenes | frames | error, all frames (px) | % of width | constant | error, first frames (px) | constant |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in conds {
        md.push_str(&format!(
            "| {} | {} | {} | {} | **{:.1}** | {:.2} % | {:.1} | {:.1} | {:.1} |\n",
            c.distractors,
            c.backdrop,
            c.scenes,
            c.frames,
            c.error_px,
            100.0 * c.error_px / w,
            c.constant_px,
            c.error_t0_px,
            c.constant_t0_px
        ));
    }
    md
}

/// The error against the distractor count on the known cloths (line, the constant predictor
/// dashed) and the novel cloths' error as a point, written as PNG.
pub fn gaze_plot_png(path: &Path, conds: &[GazeCondition]) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| EvalError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut known: Vec<&GazeCondition> = conds.iter().filter(|c| c.backdrop == "known").collect();
    known.sort_by_key(|c| c.distractors);
    let max_d = conds.iter().map(|c| c.distractors).max().unwrap_or(0).max(1) as f64;
    let max_e = conds
        .iter()
        .flat_map(|c| [c.error_px, c.constant_px, c.error_t0_px])
        .fold(1.0, f64::max)
        * 1.15;
    let root = BitMapBackend::new(path, (640, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption("Gaze error against visual distractors", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(-0.5..max_d + 0.5, 0.0..max_e)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("distractors")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc("mean error (raw px)")
        .draw()
        .map_err(|e| err(&e))?;
    let line = |f: fn(&GazeCondition) -> f64| -> Vec<(f64, f64)> {
        known.iter().map(|c| (c.distractors as f64, f(c))).collect()
    };
    for (name, points, style) in [
        (
            "predictor, all frames",
            line(|c| c.error_px),
            BLUE.stroke_width(2),
        ),
        (
            "predictor, first frames",
            line(|c| c.error_t0_px),
            GREEN.stroke_width(2),
        ),
        (
            "constant, all frames",
            line(|c| c.constant_px),
            BLACK.stroke_width(1),
        ),
    ] {
        let color = style.color;
        chart
            .draw_series(LineSeries::new(points.clone(), style))
            .map_err(|e| err(&e))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled())))
            .map_err(|e| err(&e))?;
    }
    let novel: Vec<(f64, f64)> = conds
        .iter()
        .filter(|c| c.backdrop == "novel")
        .map(|c| (c.distractors as f64, c.error_px))
        .collect();
    if !novel.is_empty() {
        chart
            .draw_series(novel.iter().map(|&p| TriangleMarker::new(p, 7, RED.filled())))
            .map_err(|e| err(&e))?
            .label("predictor, novel cloths, all frames")
            .legend(|(x, y)| TriangleMarker::new((x + 8, y), 5, RED.filled()));
    }
    crate::plot::legend_and_present(path, &root, &mut chart, SeriesLabelPosition::UpperLeft)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_backdrop_comparison_reuses_a_known_condition() {
        let opts = GazeEvalOptions {
            task: TaskId::PickCoin,
            subtask: SubtaskId::PickCoin,
            seed: 0,
            scenes: 1,
            distractors: vec![0, 7],
            backdrop_distractors: Some(7),
            preset: VisionPreset::SIM,
            progress: false,
        };
        assert_eq!(
            conditions(&opts),
            vec![(0, Backdrop::Known), (7, Backdrop::Known), (7, Backdrop::Novel)]
        );
    }

    #[test]
    fn errors_are_the_mean_of_both_eyes() {
        let a = Gaze {
            left_px: [0.0, 0.0],
            right_px: [10.0, 0.0],
        };
        let b = Gaze {
            left_px: [3.0, 4.0],
            right_px: [10.0, 1.0],
        };
        assert!((error_px(&a, &b) - 3.0).abs() < 1e-9);
        let m = mean_gaze(&[a, b]);
        assert_eq!(m.left_px, [1.5, 2.0]);
    }
}
