//! The report's tables as markdown.

use crate::analysis::{CostRow, SimilarityRow, Summary, TableRow};

fn ms(s: &Summary) -> String {
    format!("{:.2} ± {:.2}, {:.2}", s.mean, s.sd, s.median)
}

/// The paper's Table III.
pub fn table_iii(rows: &[TableRow]) -> String {
    let mut t = String::from(
        "| Ref. | runs | % success, all runs (mean ± sd, median) | % success, best run (mean ± sd, median) |\n|---|---|---|---|\n",
    );
    for r in rows {
        t.push_str(&format!(
            "| {} | {} | {} | {} (run {}) |\n",
            r.reference,
            r.runs,
            ms(&r.all),
            ms(&r.best),
            r.best_run
        ));
    }
    t
}

/// Requested part, most similar known part, distance.
pub fn similarity(rows: &[SimilarityRow]) -> String {
    let mut t = String::from("| requested | most similar | distance |\n|---|---|---|\n");
    for r in rows {
        t.push_str(&format!(
            "| {} | {} | {} |\n",
            r.requested,
            r.most_similar,
            r.distance.map_or("-".into(), |d| format!("{d:.3}"))
        ));
    }
    t
}

/// Trials, time per trial, total, and trials to 90 % of the final performance.
pub fn costs(rows: &[CostRow]) -> String {
    let mut t = String::from(
        "| Ref. | trials | s per trial | total s | trials to 90 % (median) |\n|---|---|---|---|---|\n",
    );
    for r in rows {
        t.push_str(&format!(
            "| {} | {} | {:.3} | {:.1} | {} |\n",
            r.reference,
            r.trials,
            r.seconds_per_trial,
            r.total_seconds,
            r.trials_to_90.map_or("-".into(), |v| format!("{v:.1}"))
        ));
    }
    t
}
