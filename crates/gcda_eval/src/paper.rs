//! The paper's published figures, printed beside ours in the reports.

use gcda_types::SubtaskId;

/// The subtasks (columns) of the paper's Table IV, in its order.
pub const TABLE_IV_SUBTASKS: [SubtaskId; 7] = [
    SubtaskId::GraspBanana,
    SubtaskId::GraspNeck,
    SubtaskId::PeelNeck,
    SubtaskId::ReachRight,
    SubtaskId::PeelRight,
    SubtaskId::ReachLeft,
    SubtaskId::PeelLeft,
];

/// One row of Table IV: the method's `gcda train --method` name, its label in the paper, and its
/// mean score per subtask of [`TABLE_IV_SUBTASKS`] (`None`: N/A in the paper), over 15 bananas.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableIvRow {
    /// `gcda train --method` name (`diffusion-policy` is not built yet).
    pub method: &'static str,
    /// The row's label in the paper.
    pub label: &'static str,
    /// Mean score per subtask.
    pub scores: [Option<f64>; 7],
    /// The paper's Mean column.
    pub mean: Option<f64>,
}

const fn row(method: &'static str, label: &'static str, s: [f64; 7], mean: f64) -> TableIvRow {
    TableIvRow {
        method,
        label,
        scores: [
            Some(s[0]),
            Some(s[1]),
            Some(s[2]),
            Some(s[3]),
            Some(s[4]),
            Some(s[5]),
            Some(s[6]),
        ],
        mean: Some(mean),
    }
}

/// Table IV, "Results of the ablation studies" (mean scores, 15 bananas per cell), as published
/// (row (h)'s Mean column, 0.696, is not its row's average, 0.699).
pub const TABLE_IV: [TableIvRow; 9] = [
    row(
        "gc-da",
        "(a) GC-DA",
        [1.000, 0.933, 0.833, 0.933, 0.750, 0.846, 0.792],
        0.870,
    ),
    row(
        "nogc-global",
        "(b) NoGC (Global)",
        [0.867, 0.667, 0.633, 0.692, 0.679, 0.533, 0.833],
        0.701,
    ),
    row(
        "nogc-local",
        "(c) NoGC (Local)",
        [1.000, 0.867, 0.600, 0.667, 0.893, 0.462, 0.667],
        0.736,
    ),
    row(
        "nogc-both",
        "(d) NoGC (Both)",
        [1.000, 0.800, 0.200, 0.467, 0.643, 0.800, 0.731],
        0.663,
    ),
    row(
        "reactive",
        "(e) Reactive",
        [0.867, 0.400, 0.800, 0.583, 0.708, 0.700, 0.778],
        0.691,
    ),
    row(
        "reactive-nogc",
        "(f) Reactive-NoGC",
        [1.000, 0.600, 0.929, 0.600, 0.667, 0.692, 0.792],
        0.754,
    ),
    TableIvRow {
        method: "traj",
        label: "(g) Traj",
        scores: [
            Some(1.000),
            Some(0.000),
            Some(0.833),
            Some(0.000),
            Some(0.571),
            Some(0.231),
            None,
        ],
        mean: Some(0.439),
    },
    row(
        "dual-resolution",
        "(h) Dual-resolution",
        [1.000, 0.600, 0.700, 0.500, 0.775, 0.714, 0.607],
        0.696,
    ),
    TableIvRow {
        method: "diffusion-policy",
        label: "(i) Diffusion policy",
        scores: [Some(0.889), Some(0.111), None, None, None, None, None],
        mean: None,
    },
];

/// The paper's Table IV row of a method (`gcda train --method` name).
pub fn table_iv(method: &str) -> Option<&'static TableIvRow> {
    TABLE_IV.iter().find(|r| r.method == method)
}

/// The paper's mean score of `method` on `subtask` (Table IV), if it reports one.
pub fn table_iv_score(method: &str, subtask: SubtaskId) -> Option<f64> {
    let col = TABLE_IV_SUBTASKS.iter().position(|s| *s == subtask)?;
    table_iv(method)?.scores[col]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_iv_means_are_the_means_of_its_rows_but_one() {
        // As published, except (h): its Mean column says 0.696, its row averages 0.699.
        for r in TABLE_IV.iter().filter(|r| r.scores.iter().all(Option::is_some)) {
            let mean = r.scores.iter().flatten().sum::<f64>() / 7.0;
            let off = (mean - r.mean.unwrap()).abs();
            if r.method == "dual-resolution" {
                assert!((off - 0.0034).abs() < 0.0005, "{}: {mean}", r.label);
            } else {
                assert!(off < 0.0015, "{}: {mean}", r.label);
            }
        }
        assert_eq!(table_iv_score("gc-da", SubtaskId::GraspNeck), Some(0.933));
        assert_eq!(table_iv_score("traj", SubtaskId::PeelLeft), None);
        assert_eq!(table_iv_score("gc-da", SubtaskId::PickCoin), None);
    }
}
