//! Scores of consecutive runs (paper, "Consecutive banana peeling", Fig. 13 and Table VI): every
//! subtask of a task run in order in one world, without human intervention.
//!
//! *Independent* averages a subtask's score over the trials in which it was executed;
//! *Dependent* averages over all trials, an unexecuted subtask counting 0. The paper: "if 21/22
//! trials succeeded to perform GraspNeck, the N for PeelNeck is 21", and "the robot can attempt
//! ReachLeft even though it has failed at PeelRight". Our rule (the paper gives the examples, not
//! the rule): the first scored subtask is always executed; a later one is executed when the
//! scored subtask before it was executed and succeeded (score > 0.5), or was executed and is
//! PeelRight (a failed peel leaves the banana in the hand, so Reposition and the left peel go
//! on). Hand-crafted subtasks (Push*) are not scored and are skipped here. A trial's *total*
//! success is every scored subtask succeeding.

use crate::subtask::{SubtaskId, TaskId};
use serde::Serialize;

/// One subtask's scores over a set of consecutive trials.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConsecutiveScore {
    /// The subtask.
    pub subtask: SubtaskId,
    /// Trials in all.
    pub trials: usize,
    /// Trials in which it was executed (its prerequisite held).
    pub executed: usize,
    /// Mean score over the executed trials (`None` when none was).
    pub independent: Option<f32>,
    /// Sum of the executed trials' scores over all trials.
    pub dependent: f32,
    /// Executed trials with score > 0.5.
    pub successes: usize,
}

/// Whether the subtask after `prev` is executed, given `prev` was executed with `score`.
fn next_executed(prev: SubtaskId, score: f32) -> bool {
    score > 0.5 || prev == SubtaskId::PeelRight
}

/// The scored subtasks of `task` that `trials` cover, in the task's order: from the first one any
/// trial ran to the last one any trial ran (a run of part of the task starts where it starts).
fn covered(task: TaskId, trials: &[Vec<(SubtaskId, f32)>]) -> Vec<SubtaskId> {
    let scored: Vec<SubtaskId> = task
        .spec()
        .subtasks
        .iter()
        .copied()
        .filter(|s| !s.spec().is_hand_crafted())
        .collect();
    let seen = |s: &SubtaskId| trials.iter().any(|t| t.iter().any(|(x, _)| x == s));
    match (scored.iter().position(seen), scored.iter().rposition(seen)) {
        (Some(a), Some(b)) => scored[a..=b].to_vec(),
        _ => scored,
    }
}

/// Per scored subtask of `task` that the trials cover ([`covered`]: all of them for whole runs),
/// its Independent and Dependent scores over `trials`, each trial a list of (subtask, score) in
/// the order they ran. A subtask missing from a trial (the run stopped before it) is not executed
/// there.
pub fn consecutive_scores(task: TaskId, trials: &[Vec<(SubtaskId, f32)>]) -> Vec<ConsecutiveScore> {
    let scored = covered(task, trials);
    let mut out: Vec<ConsecutiveScore> = scored
        .iter()
        .map(|&subtask| ConsecutiveScore {
            subtask,
            trials: trials.len(),
            executed: 0,
            independent: None,
            dependent: 0.0,
            successes: 0,
        })
        .collect();
    let mut sums = vec![0.0f32; scored.len()];
    for trial in trials {
        let mut executed = true;
        for (k, &sub) in scored.iter().enumerate() {
            let Some(&(_, score)) = trial.iter().find(|(s, _)| *s == sub) else {
                executed = false;
                continue;
            };
            if executed {
                out[k].executed += 1;
                sums[k] += score;
                if score > 0.5 {
                    out[k].successes += 1;
                }
            }
            executed = executed && next_executed(sub, score);
        }
    }
    for (o, sum) in out.iter_mut().zip(sums) {
        o.independent = (o.executed > 0).then(|| sum / o.executed as f32);
        o.dependent = if o.trials > 0 { sum / o.trials as f32 } else { 0.0 };
    }
    out
}

/// Trials in which every scored subtask of `task` that the trials cover ran and succeeded
/// (score > 0.5).
pub fn total_successes(task: TaskId, trials: &[Vec<(SubtaskId, f32)>]) -> usize {
    let scored = covered(task, trials);
    trials
        .iter()
        .filter(|t| {
            scored
                .iter()
                .all(|s| t.iter().any(|(x, score)| x == s && *score > 0.5))
        })
        .count()
}

/// A markdown table of [`consecutive_scores`] and the total success rate.
pub fn markdown_table(task: TaskId, trials: &[Vec<(SubtaskId, f32)>]) -> String {
    let mut md = String::from(
        "| subtask | executed | independent | dependent | success (score > 0.5, of all trials) |\n|---|---|---|---|---|\n",
    );
    for s in consecutive_scores(task, trials) {
        md.push_str(&format!(
            "| {} | {}/{} | {} | {:.3} | {}/{} ({:.1}%) |\n",
            s.subtask.name(),
            s.executed,
            s.trials,
            s.independent.map_or("-".to_string(), |v| format!("{v:.3}")),
            s.dependent,
            s.successes,
            s.trials,
            100.0 * s.successes as f32 / s.trials.max(1) as f32,
        ));
    }
    let total = total_successes(task, trials);
    md.push_str(&format!(
        "| total (every subtask) | | | | {total}/{} ({:.1}%) |\n",
        trials.len(),
        100.0 * total as f32 / trials.len().max(1) as f32
    ));
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use SubtaskId::*;

    /// The banana's scored subtasks (Table I without Push*) with these scores, in order.
    fn trial(scores: [f32; 9]) -> Vec<(SubtaskId, f32)> {
        let subs = TaskId::Banana
            .spec()
            .subtasks
            .iter()
            .copied()
            .filter(|s| *s != Push);
        subs.zip(scores).collect()
    }

    #[test]
    fn a_failed_subtask_leaves_the_next_unexecuted_but_a_failed_peel_right_does_not() {
        let trials = vec![
            trial([1.0; 9]),
            // GraspNeck fails: nothing after it counts, even a lucky PeelNeck.
            trial([1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]),
            // PeelRight tears half-way: Reposition and the left peel still count.
            trial([1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0, 1.0, 0.5]),
        ];
        let s = consecutive_scores(TaskId::Banana, &trials);
        let by = |id| s.iter().find(|x| x.subtask == id).cloned();
        let grasp_neck = by(GraspNeck).unwrap();
        assert_eq!((grasp_neck.executed, grasp_neck.successes), (3, 2));
        let peel_neck = by(PeelNeck).unwrap();
        assert_eq!(peel_neck.executed, 2);
        assert_eq!(peel_neck.independent, Some(1.0));
        assert!((peel_neck.dependent - 2.0 / 3.0).abs() < 1e-6);
        let reach_left = by(ReachLeft).unwrap();
        assert_eq!(reach_left.executed, 2);
        let peel_left = by(PeelLeft).unwrap();
        assert_eq!(peel_left.independent, Some(0.75));
        assert!((peel_left.dependent - 0.5).abs() < 1e-6);
        assert_eq!(total_successes(TaskId::Banana, &trials), 1);
        assert!(s.iter().all(|x| x.subtask != Push));
    }

    #[test]
    fn a_run_that_stopped_early_executes_nothing_after_it() {
        let mut t = trial([1.0; 9]);
        t.truncate(4);
        let s = consecutive_scores(TaskId::Banana, &[t]);
        assert_eq!(s.iter().filter(|x| x.executed == 1).count(), 4);
        assert!(
            s.iter()
                .skip(4)
                .all(|x| x.independent.is_none() && x.dependent == 0.0)
        );
        assert!(markdown_table(TaskId::Banana, &[]).contains("0/0"));
    }

    #[test]
    fn a_run_of_part_of_the_task_is_scored_from_its_first_subtask() {
        let t = vec![(GraspNeck, 1.0), (PeelNeck, 0.5)];
        let s = consecutive_scores(
            TaskId::Banana,
            &[t.clone(), vec![(GraspNeck, 0.0), (PeelNeck, 1.0)]],
        );
        assert_eq!(
            s.iter().map(|x| x.subtask).collect::<Vec<_>>(),
            vec![GraspNeck, PeelNeck]
        );
        assert_eq!((s[0].executed, s[1].executed), (2, 1));
        assert_eq!(s[1].independent, Some(0.5));
        assert_eq!(total_successes(TaskId::Banana, &[t]), 0);
        assert_eq!(
            total_successes(TaskId::Banana, &[vec![(GraspNeck, 1.0), (PeelNeck, 1.0)]]),
            1
        );
    }
}
