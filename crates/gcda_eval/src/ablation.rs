//! The paper's ablation study (Table IV) as evaluation cells: one cell per method and subtask,
//! each a [`crate::store::TrialStore`] of closed-loop trials, and the report that puts our mean
//! scores beside the paper's, as markdown and as a PNG bar chart.
//!
//! A cell's score is the paper's: the mean of the simulator's per-trial scores (0 / 0.5 / 1, the
//! appendix criteria). The success rate (score above 0.5) is given with its 95 % Wilson interval,
//! since a mean over 15-50 trials is far from exact.

use crate::error::{EvalError, Result};
use crate::paper;
use crate::stats::SubtaskSummary;
use crate::trials::Trial;
use gcda_types::SubtaskId;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Where one cell stands.
#[derive(Debug, Clone, PartialEq)]
pub enum CellState {
    /// Trials ran (all asked for when `summary.trials` equals the cell's target).
    Evaluated(SubtaskSummary),
    /// Nothing to evaluate, and why (no trained run, a run of another method, ...).
    Missing(String),
}

/// One (method, subtask) cell of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// `gcda train --method` name.
    pub method: String,
    /// The subtask.
    pub subtask: SubtaskId,
    /// The cell's state.
    pub state: CellState,
    /// Mean gaze error of the trials (raw pixels), where the scenes have a target.
    pub gaze_error_px: Option<f32>,
}

impl Cell {
    /// A cell evaluated on `trials`.
    pub fn evaluated(method: &str, subtask: SubtaskId, trials: &[Trial]) -> Self {
        let e: Vec<f32> = trials.iter().filter_map(|t| t.gaze_error_px).collect();
        Self {
            method: method.to_string(),
            subtask,
            state: SubtaskSummary::of(subtask, trials).map_or_else(
                || CellState::Missing("no trial ran the subtask".into()),
                CellState::Evaluated,
            ),
            gaze_error_px: (!e.is_empty()).then(|| e.iter().sum::<f32>() / e.len() as f32),
        }
    }

    /// A cell that could not be evaluated.
    pub fn missing(method: &str, subtask: SubtaskId, why: impl Into<String>) -> Self {
        Self {
            method: method.to_string(),
            subtask,
            state: CellState::Missing(why.into()),
            gaze_error_px: None,
        }
    }

    fn summary(&self) -> Option<&SubtaskSummary> {
        match &self.state {
            CellState::Evaluated(s) => Some(s),
            CellState::Missing(_) => None,
        }
    }
}

/// The label of a method in the paper's table, or its name.
fn label(method: &str) -> String {
    paper::table_iv(method).map_or_else(|| method.to_string(), |r| r.label.to_string())
}

/// The markdown report: the Table IV layout (methods x subtasks, ours with the paper's value in
/// brackets, the Mean column over the subtasks evaluated), then every cell's trials, success rate
/// and interval, then what is missing and why. `heading` opens it (settings, commit, command).
pub fn report_markdown(
    heading: &str,
    methods: &[String],
    subtasks: &[SubtaskId],
    cells: &[Cell],
    target: usize,
) -> String {
    let find = |m: &str, s: SubtaskId| cells.iter().find(|c| c.method == m && c.subtask == s);
    let mut md = format!("{heading}\n\n## Mean score (paper's Table IV in brackets)\n\n| method |");
    for s in subtasks {
        md.push_str(&format!(" {} |", s.name()));
    }
    md.push_str(" Mean |\n|---|");
    md.push_str(&"---|".repeat(subtasks.len() + 1));
    md.push('\n');
    for m in methods {
        md.push_str(&format!("| {} |", label(m)));
        let (mut ours, mut theirs) = (vec![], vec![]);
        for &s in subtasks {
            let p = paper::table_iv_score(m, s);
            let paper_text = p.map_or_else(|| "N/A".to_string(), |v| format!("{v:.3}"));
            match find(m, s).and_then(Cell::summary) {
                Some(sum) => {
                    ours.push(sum.mean_score);
                    if let Some(p) = p {
                        theirs.push(p);
                    }
                    let partial = if sum.trials < target {
                        format!(", {}/{target} trials", sum.trials)
                    } else {
                        String::new()
                    };
                    md.push_str(&format!(" {:.3} ({paper_text}{partial}) |", sum.mean_score));
                }
                None => md.push_str(&format!(" - ({paper_text}) |")),
            }
        }
        // The Mean over the subtasks we evaluated, beside the paper's mean over the same ones.
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        if ours.is_empty() {
            md.push_str(" - |\n");
        } else if theirs.len() == ours.len() {
            md.push_str(&format!(" {:.3} ({:.3}) |\n", mean(&ours), mean(&theirs)));
        } else {
            md.push_str(&format!(" {:.3} |\n", mean(&ours)));
        }
    }
    md.push_str(
        "\nThe Mean is over the subtasks evaluated here, beside the paper's mean over the same subtasks.\n\n\
         ## Cells\n\n| method | subtask | trials | mean score | success (score > 0.5) | 95 % interval | gaze error |\n\
         |---|---|---|---|---|---|---|\n",
    );
    let mut missing = vec![];
    for m in methods {
        for &s in subtasks {
            let Some(c) = find(m, s) else { continue };
            match &c.state {
                CellState::Evaluated(sum) => md.push_str(&format!(
                    "| {} | {} | {} | {:.3} | {} | {} |\n",
                    label(m),
                    s.name(),
                    sum.trials,
                    sum.mean_score,
                    sum.success_text(),
                    c.gaze_error_px
                        .map_or_else(|| "-".into(), |e| format!("{e:.1} px"))
                )),
                CellState::Missing(why) => missing.push(format!("- {} / {}: {why}", label(m), s.name())),
            }
        }
    }
    if !missing.is_empty() {
        md.push_str("\n## Not evaluated\n\n");
        md.push_str(&missing.join("\n"));
        md.push('\n');
    }
    md
}

/// A grouped bar chart of the mean scores (one group per subtask, one bar per method) with the
/// paper's value of each cell as a black tick, written as PNG (the legend above 1.0).
pub fn plot_png(path: &Path, methods: &[String], subtasks: &[SubtaskId], cells: &[Cell]) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| EvalError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let width = (160 * subtasks.len().max(1) + 200) as u32;
    let root = BitMapBackend::new(path, (width, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let groups = subtasks.len().max(1) as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Mean score per subtask (bars: ours; ticks: the paper's Table IV)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..groups, 0.0..1.3)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_labels(14)
        .light_line_style(WHITE)
        .y_desc("mean score")
        .draw()
        .map_err(|e| err(&e))?;
    // Each group's subtask under its centre.
    let label_style = TextStyle::from(("sans-serif", 14).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
    for (g, s) in subtasks.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(g as f64 + 0.5, 0.0));
        root.draw(&Text::new(
            s.name().to_string(),
            (px, py + 6),
            label_style.clone(),
        ))
        .map_err(|e| err(&e))?;
    }
    let n = methods.len().max(1) as f64;
    let bar = 0.8 / n;
    for (k, m) in methods.iter().enumerate() {
        let color = Palette99::pick(k).mix(0.85);
        let mut bars = vec![];
        let mut ticks = vec![];
        for (g, &s) in subtasks.iter().enumerate() {
            let x0 = g as f64 + 0.1 + k as f64 * bar;
            if let Some(sum) = cells
                .iter()
                .find(|c| c.method == *m && c.subtask == s)
                .and_then(Cell::summary)
            {
                bars.push(Rectangle::new(
                    [(x0, 0.0), (x0 + bar * 0.9, sum.mean_score)],
                    color.filled(),
                ));
            }
            if let Some(p) = paper::table_iv_score(m, s) {
                ticks.push(PathElement::new(
                    vec![(x0, p), (x0 + bar * 0.9, p)],
                    BLACK.stroke_width(3),
                ));
            }
        }
        chart
            .draw_series(bars)
            .map_err(|e| err(&e))?
            .label(label(m))
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()));
        chart.draw_series(ticks).map_err(|e| err(&e))?;
    }
    crate::plot::legend_and_present(path, &root, &mut chart, SeriesLabelPosition::UpperRight)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trials::SubtaskScore;
    use gcda_runtime::{EndReason, Status};

    fn trials(scores: &[f32]) -> Vec<Trial> {
        scores
            .iter()
            .enumerate()
            .map(|(i, &score)| Trial {
                seed: i as u64,
                subtasks: vec![SubtaskScore {
                    subtask: SubtaskId::GraspNeck,
                    score,
                    status: Status::Done {
                        reason: EndReason::GripperClosed,
                    },
                    ticks: 10,
                    final_state: Default::default(),
                }],
                fault: None,
                safety_events: 0,
                gaze_error_px: Some(5.0),
            })
            .collect()
    }

    #[test]
    fn the_report_puts_our_scores_beside_the_papers_and_lists_what_is_missing() {
        let methods = vec!["gc-da".to_string(), "traj".to_string()];
        let subtasks = [SubtaskId::GraspNeck, SubtaskId::PeelLeft];
        let cells = vec![
            Cell::evaluated("gc-da", SubtaskId::GraspNeck, &trials(&[1.0, 1.0, 0.0, 1.0])),
            Cell::missing("gc-da", SubtaskId::PeelLeft, "no run at runs/gc-da/peel-left"),
            Cell::evaluated("traj", SubtaskId::GraspNeck, &trials(&[0.0, 0.5])),
        ];
        let md = report_markdown("# Ablation", &methods, &subtasks, &cells, 4);
        assert!(
            md.contains("| (a) GC-DA | 0.750 (0.933) | - (0.792) | 0.750 (0.933) |"),
            "{md}"
        );
        assert!(
            md.contains("| (g) Traj | 0.250 (0.000, 2/4 trials) | - (N/A) |"),
            "{md}"
        );
        assert!(
            md.contains("| (a) GC-DA | grasp-neck | 4 | 0.750 | 3/4 (75%) |"),
            "{md}"
        );
        assert!(
            md.contains("- (a) GC-DA / peel-left: no run at runs/gc-da/peel-left"),
            "{md}"
        );
        let dir = tempfile::tempdir().unwrap();
        let png = dir.path().join("a.png");
        plot_png(&png, &methods, &subtasks, &cells).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    }
}
