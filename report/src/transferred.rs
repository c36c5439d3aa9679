//! What the transferred parameter sets scored on the new part, trial by trial: the
//! direct evidence for (or against) a transfer, before any optimisation builds on it.
//!
//! For every labelled arm that carries points into its runs, per part: the mean score of
//! each transferred slot (the k-th carried set), of the run's own LHS points, the paired
//! difference (carried − LHS, per run) with a bootstrap 95 % interval, and how often a
//! carried set was the best point of the initial design (scores are maximised, as grasp
//! success rates are; a tie counts for the carried set).

use std::collections::BTreeMap;

use engram_events::Phase;
use engram_rng::Rng;

use crate::analysis::RunRecord;
use crate::paired::bootstrap_ci;

/// One (part, arm) of the view.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferredRow {
    /// The new part.
    pub part: String,
    /// The arm.
    pub arm: String,
    /// Runs with at least one scored carried set and one scored LHS point.
    pub runs: usize,
    /// Mean score of the k-th carried set over the runs (slot order = design order).
    pub per_slot: Vec<f64>,
    /// Mean score of the carried sets, over runs.
    pub carried_mean: f64,
    /// Mean score of the runs' own LHS points, over runs.
    pub lhs_mean: f64,
    /// Mean over runs of (carried mean − LHS mean), with its bootstrap 95 % interval.
    pub diff: f64,
    /// See `diff`.
    pub diff_ci95: (f64, f64),
    /// Share of runs whose best initial-design score came from a carried set.
    pub carried_best_share: f64,
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// The view over every labelled run that carried points; seeded, so reproducible.
pub fn rows(runs: &[RunRecord], seed: u64) -> Vec<TransferredRow> {
    let mut groups: BTreeMap<(String, String), Vec<&RunRecord>> = BTreeMap::new();
    for r in runs
        .iter()
        .filter(|r| r.transferred > 0 && !r.arm.is_empty())
    {
        groups
            .entry((r.object.clone(), r.arm.clone()))
            .or_default()
            .push(r);
    }
    let mut rng = Rng::new(seed);
    groups
        .into_iter()
        .filter_map(|((part, arm), rs)| {
            let mut slots: Vec<Vec<f64>> = Vec::new();
            let (mut carried, mut lhs, mut diffs, mut best) = (vec![], vec![], vec![], 0usize);
            for r in rs {
                let of = |phase| -> Vec<Option<f64>> {
                    r.trials
                        .iter()
                        .filter(|t| t.phase == phase)
                        .map(|t| t.score)
                        .collect()
                };
                let c = of(Phase::Transfer);
                let l: Vec<f64> = of(Phase::Init).into_iter().flatten().collect();
                let scored: Vec<f64> = c.iter().flatten().copied().collect();
                if scored.is_empty() || l.is_empty() {
                    continue;
                }
                for (k, s) in c.iter().enumerate() {
                    if slots.len() <= k {
                        slots.push(Vec::new());
                    }
                    slots[k].extend(s);
                }
                let (cm, lm) = (mean(&scored), mean(&l));
                carried.push(cm);
                lhs.push(lm);
                diffs.push(cm - lm);
                let top_c = scored.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let top_l = l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                best += usize::from(top_c >= top_l);
            }
            if diffs.is_empty() {
                return None;
            }
            Some(TransferredRow {
                part,
                arm,
                runs: diffs.len(),
                per_slot: slots.iter().map(|s| mean(s)).collect(),
                carried_mean: mean(&carried),
                lhs_mean: mean(&lhs),
                diff: mean(&diffs),
                diff_ci95: bootstrap_ci(&diffs, &mut rng),
                carried_best_share: best as f64 / diffs.len() as f64,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::TrialPoint;
    use engram_events::InfillKind;

    fn run(arm: &str, init: &[f64], carried: &[Option<f64>]) -> RunRecord {
        let mut trials = Vec::new();
        for (i, s) in init.iter().enumerate() {
            trials.push(TrialPoint {
                iteration: i as u32,
                phase: Phase::Init,
                score: Some(*s),
                wall_us: 0,
            });
        }
        for (k, s) in carried.iter().enumerate() {
            trials.push(TrialPoint {
                iteration: (init.len() + k) as u32,
                phase: Phase::Transfer,
                score: *s,
                wall_us: 0,
            });
        }
        RunRecord {
            run: 0,
            object: "peg".into(),
            infill: InfillKind::Eqi,
            transferred_from: Some("peg-xl".into()),
            transferred: carried.len(),
            trials,
            final_scores: None,
            budget: 10,
            arm: arm.into(),
            seed: 0,
        }
    }

    #[test]
    fn carried_sets_are_scored_slot_by_slot_against_the_runs_own_design() {
        let runs = [
            run("transfer-3", &[10.0, 20.0], &[Some(60.0), Some(40.0), None]),
            run(
                "transfer-3",
                &[30.0, 10.0],
                &[Some(0.0), Some(20.0), Some(50.0)],
            ),
            // Cold runs and unlabelled runs are not part of the view.
            run("", &[10.0], &[Some(90.0)]),
        ];
        let rows = rows(&runs, 1);
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        assert_eq!(
            (r.part.as_str(), r.arm.as_str(), r.runs),
            ("peg", "transfer-3", 2)
        );
        assert_eq!(r.per_slot, vec![30.0, 30.0, 50.0]);
        // Run 1: carried 50 vs LHS 15 → +35; run 2: carried 23.33 vs LHS 20 → +3.33.
        assert!((r.diff - (35.0 + 10.0 / 3.0) / 2.0).abs() < 1e-9);
        assert!(r.diff_ci95.0 <= r.diff && r.diff <= r.diff_ci95.1);
        assert_eq!(r.carried_best_share, 1.0);
    }
}
