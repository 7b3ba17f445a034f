//! Scores of a set of trials: per subtask the mean score and the success rate with its 95 % Wilson
//! interval, as a struct and as markdown; the gaze the trials used.

use crate::trials::Trial;
use gcda_types::{SubtaskId, TaskId, VisionPreset};
use serde::Serialize;

/// One subtask's scores over a set of trials.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SubtaskSummary {
    /// Trials the subtask ran in.
    pub trials: usize,
    /// Mean of the simulator's scores (0 / 0.5 / 1): the figure of the paper's Table IV.
    pub mean_score: f64,
    /// Trials that scored above 0.5.
    pub successes: usize,
    /// 95 % Wilson interval of the success rate (fractions).
    pub interval: [f64; 2],
}

impl SubtaskSummary {
    /// The summary of `subtask` over `trials`, `None` where it ran in none.
    pub fn of(subtask: SubtaskId, trials: &[Trial]) -> Option<Self> {
        let s: Vec<f32> = trials
            .iter()
            .filter_map(|t| t.subtasks.iter().find(|x| x.subtask == subtask).map(|x| x.score))
            .collect();
        if s.is_empty() {
            return None;
        }
        let successes = s.iter().filter(|&&v| v > 0.5).count();
        Some(Self {
            trials: s.len(),
            mean_score: s.iter().map(|&v| f64::from(v)).sum::<f64>() / s.len() as f64,
            successes,
            interval: wilson_interval(successes, s.len()),
        })
    }

    /// The success rate (fraction).
    pub fn rate(&self) -> f64 {
        self.successes as f64 / self.trials.max(1) as f64
    }

    /// `k/n (r %)` and the interval, as the tables print them.
    pub fn success_text(&self) -> String {
        format!(
            "{}/{} ({:.0}%) | {:.0}-{:.0}%",
            self.successes,
            self.trials,
            100.0 * self.rate(),
            100.0 * self.interval[0],
            100.0 * self.interval[1]
        )
    }
}

/// A markdown table of the trials: per subtask the mean score and the success rate with its 95 %
/// Wilson score interval.
pub fn score_table(task: TaskId, trials: &[Trial]) -> String {
    let mut md = String::from(
        "| subtask | trials | mean score | success (score > 0.5) | 95 % interval |\n|---|---|---|---|---|\n",
    );
    for &sub in task.spec().subtasks {
        if let Some(s) = SubtaskSummary::of(sub, trials) {
            md.push_str(&format!(
                "| {} | {} | {:.3} | {} |\n",
                sub.name(),
                s.trials,
                s.mean_score,
                s.success_text()
            ));
        }
    }
    md
}

/// The 95 % Wilson score interval of a success rate `k / n` (fractions; `[0, 1]` for `n = 0`):
/// unlike the normal approximation it stays inside [0, 1] and is not empty at 0/n or n/n, which
/// closed-loop trials often score.
pub fn wilson_interval(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (z, n, p) = (1.959_964, n as f64, k as f64 / n as f64);
    let d = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / d;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / d;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// One line on the gaze the trials used: the mean over trials of each trial's mean distance from
/// the target's projection, in raw pixels and as a share of the raw width (`None` without targets).
pub fn gaze_error_line(trials: &[Trial], preset: &VisionPreset) -> Option<String> {
    let e: Vec<f32> = trials.iter().filter_map(|t| t.gaze_error_px).collect();
    if e.is_empty() {
        return None;
    }
    let mean = e.iter().sum::<f32>() / e.len() as f32;
    let worst = e.iter().copied().fold(0.0, f32::max);
    Some(format!(
        "gaze used in the trials vs the target's projection: mean {mean:.1} px ({:.2}% of the width), worst trial {worst:.1} px, {} trials",
        100.0 * mean / preset.raw.width as f32,
        e.len()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_intervals_match_the_textbook_values() {
        let r = |k, n| wilson_interval(k, n).map(|v| (v * 1000.0).round() / 1000.0);
        assert_eq!(r(15, 20), [0.531, 0.888]);
        assert_eq!(r(0, 20), [0.0, 0.161]);
        assert_eq!(r(20, 20), [0.839, 1.0]);
        assert_eq!(wilson_interval(0, 0), [0.0, 1.0]);
    }
}
