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
    let mut t = String::from(
        "| requested | most similar | shape distance | size ratio |\n|---|---|---|---|\n",
    );
    for r in rows {
        t.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            r.requested,
            r.most_similar,
            r.distance.map_or("-".into(), |d| format!("{d:.3}")),
            r.size_ratio.map_or("-".into(), |s| format!("{s:.2}"))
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

/// What the transferred sets scored on the new part (see [`crate::transferred`]).
pub fn transferred(rows: &[crate::transferred::TransferredRow]) -> String {
    let mut md = String::from(
        "| part | arm | runs | carried set k: mean score | carried mean | LHS mean | carried − LHS [95 % CI] | a carried set was the design's best |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let slots: Vec<String> = r.per_slot.iter().map(|v| format!("{v:.1}")).collect();
        md.push_str(&format!(
            "| {} | {} | {} | {} | {:.1} | {:.1} | {:+.1} [{:+.1}, {:+.1}] | {:.0} % |\n",
            r.part,
            r.arm,
            r.runs,
            slots.join(" / "),
            r.carried_mean,
            r.lhs_mean,
            r.diff,
            r.diff_ci95.0,
            r.diff_ci95.1,
            100.0 * r.carried_best_share
        ));
    }
    md
}
