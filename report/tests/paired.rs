//! Paired comparisons of arms on runs built by hand.

use engram_events::{InfillKind, Phase};
use engram_report::analysis::{RunRecord, TrialPoint};
use engram_report::paired::{compare, Metric};

/// A run whose pre-final scores climb from `start` by `step` a trial, and whose final
/// evaluations score `finals`.
fn run(
    run: u64,
    part: &str,
    arm: &str,
    seed: u64,
    start: f64,
    step: f64,
    finals: f64,
) -> RunRecord {
    let mut trials: Vec<TrialPoint> = (0..10)
        .map(|i| TrialPoint {
            iteration: i,
            phase: if i < 4 { Phase::Init } else { Phase::Infill },
            score: Some(start + step * f64::from(i)),
            wall_us: 1,
        })
        .collect();
    trials.extend((10..12).map(|i| TrialPoint {
        iteration: i,
        phase: Phase::Final,
        score: Some(finals),
        wall_us: 1,
    }));
    RunRecord {
        run,
        object: part.into(),
        infill: InfillKind::Eqi,
        transferred_from: (arm != "cold").then(|| "other".to_string()),
        transferred: if arm == "cold" { 0 } else { 3 },
        trials,
        final_scores: Some(vec![finals, finals]),
        budget: 12,
        arm: arm.into(),
        seed,
    }
}

#[test]
fn transfer_that_pays_shows_in_every_metric_and_an_unpaired_run_is_named() {
    let mut runs = Vec::new();
    let mut id = 0;
    for part in ["peg", "nut"] {
        for seed in 0..6u64 {
            let wobble = seed as f64;
            runs.push(run(id, part, "cold", seed, 10.0, 2.0, 30.0 + wobble));
            // Transfer: starts higher, climbs as fast, ends 10 points higher.
            runs.push(run(
                id + 1,
                part,
                "transfer-3",
                seed,
                30.0,
                2.0,
                40.0 + wobble,
            ));
            id += 2;
        }
    }
    runs.push(run(99, "peg", "transfer-3", 77, 30.0, 2.0, 40.0)); // no cold partner
    let (comparisons, pairing) = compare(&runs, "cold", 1);
    assert_eq!(
        pairing.unpaired,
        vec![(99, "peg".to_string(), "transfer-3".to_string())]
    );
    let pooled = |m: Metric| {
        comparisons
            .iter()
            .find(|c| c.part.is_none() && c.metric == m)
            .unwrap()
    };
    let f = pooled(Metric::FinalMean);
    assert_eq!(f.pairs, 12);
    assert!((f.mean_diff - 10.0).abs() < 1e-9);
    assert!(f.ci95.0 > 9.9 && f.ci95.1 < 10.1, "{:?}", f.ci95);
    assert!(f.p_value < 0.001, "{}", f.p_value);
    let auc = pooled(Metric::Auc);
    assert!(auc.mean_diff > 15.0 && auc.ci95.0 > 0.0);
    // Cold's final max(Q3) is reached at once by a run that starts 20 points higher.
    let t = pooled(Metric::TrialsToColdFinal);
    assert!(t.mean_diff < -5.0, "{}", t.mean_diff);
    // Per part: 6 pairs, exact test: 2 of 64 flips are as extreme.
    let per_part = comparisons
        .iter()
        .find(|c| c.part.as_deref() == Some("peg") && c.metric == Metric::FinalMean)
        .unwrap();
    assert_eq!(per_part.pairs, 6);
    assert!((per_part.p_value - 2.0 / 64.0).abs() < 1e-12);
}

#[test]
fn no_effect_is_no_significant_difference() {
    let mut runs = Vec::new();
    for seed in 0..8u64 {
        let noise = if seed % 2 == 0 { 3.0 } else { -3.0 };
        runs.push(run(2 * seed, "peg", "cold", seed, 10.0, 2.0, 30.0));
        runs.push(run(
            2 * seed + 1,
            "peg",
            "random-3",
            seed,
            10.0,
            2.0,
            30.0 + noise,
        ));
    }
    let (comparisons, _) = compare(&runs, "cold", 2);
    let f = comparisons
        .iter()
        .find(|c| c.part.is_none() && c.metric == Metric::FinalMean)
        .unwrap();
    assert!(f.mean_diff.abs() < 1e-9);
    assert!(f.ci95.0 < 0.0 && f.ci95.1 > 0.0);
    assert!(f.p_value > 0.5, "{}", f.p_value);
}
