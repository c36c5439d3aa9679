//! Paired comparisons of experiment arms: the statistics that say whether transfer pays.
//!
//! Runs of one part that share their seed in two arms (the experiments give run `k` of a
//! part the same design and heap seeds in every arm) are a pair; each metric is compared
//! within pairs, per part and pooled over parts, with a bootstrap 95 % interval of the
//! mean difference and a paired sign-flip permutation p-value (exact up to 16 pairs).
//! Pure: computed from the runs folded from the log; seeded, so a report is reproducible.

use std::collections::BTreeMap;

use engram_events::Phase;
use engram_rng::Rng;

use crate::analysis::{max_q3_curve, RunRecord};

/// Bootstrap resamples.
pub const BOOTSTRAP_SAMPLES: usize = 4000;
/// Random sign flips when the exact enumeration (2^n) is too large.
pub const PERMUTATIONS: usize = 20_000;
/// Up to this many pairs the sign-flip test enumerates every flip.
pub const EXACT_PAIRS_MAX: usize = 16;

/// What is compared within a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Mean of the final evaluations (the paper's Table III).
    FinalMean,
    /// Mean of the max(Q3) curve over the initial design and the infill: the area under
    /// it, per trial — higher when a run gets good sooner.
    Auc,
    /// Trials the run needed for its max(Q3) curve to reach the paired cold run's final
    /// max(Q3), censored at the run's pre-final budget (+1 when never reached).
    TrialsToColdFinal,
}

impl Metric {
    /// Every metric, in report order.
    pub const ALL: [Metric; 3] = [Metric::FinalMean, Metric::Auc, Metric::TrialsToColdFinal];

    /// Its name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Metric::FinalMean => "final mean (%)",
            Metric::Auc => "area under max(Q3) (% per trial)",
            Metric::TrialsToColdFinal => "trials to cold's final max(Q3)",
        }
    }
}

/// The pre-final max(Q3) curve of a run (initial design and infill, not restarted).
fn curve(r: &RunRecord) -> Vec<f64> {
    let scores: Vec<f64> = r
        .trials
        .iter()
        .filter(|t| t.phase != Phase::Final)
        .filter_map(|t| t.score)
        .collect();
    max_q3_curve(&scores)
}

/// The value of `metric` for `run`, paired with `cold`.
fn value(metric: Metric, run: &RunRecord, cold: &RunRecord) -> Option<f64> {
    match metric {
        Metric::FinalMean => run.final_mean(),
        Metric::Auc => {
            let c = curve(run);
            (!c.is_empty()).then(|| c.iter().sum::<f64>() / c.len() as f64)
        }
        Metric::TrialsToColdFinal => {
            let target = *curve(cold).last()?;
            let c = curve(run);
            let censored = c.len() as f64 + 1.0;
            Some(
                c.iter()
                    .position(|v| *v >= target)
                    .map_or(censored, |i| i as f64 + 1.0),
            )
        }
    }
}

/// One comparison: an arm against the baseline on one metric, for one part or pooled.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// The arm compared.
    pub arm: String,
    /// The part, or `None` pooled over parts.
    pub part: Option<String>,
    /// The metric.
    pub metric: Metric,
    /// Pairs.
    pub pairs: usize,
    /// Mean over pairs of the arm's value.
    pub arm_mean: f64,
    /// Mean over pairs of the baseline's value.
    pub baseline_mean: f64,
    /// Mean over pairs of (arm − baseline).
    pub mean_diff: f64,
    /// Bootstrap 95 % interval of the mean difference (percentile).
    pub ci95: (f64, f64),
    /// Bootstrap 95 % interval of `arm_mean / baseline_mean`, pairs resampled together
    /// (the "at most half of cold's trials" is read on it).
    pub ratio_ci95: (f64, f64),
    /// Two-sided paired sign-flip permutation p-value.
    pub p_value: f64,
}

/// Pairs and what was left out.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Pairing {
    /// (part, arm) → pairs (arm run, baseline run), by seed.
    pub pairs: BTreeMap<(String, String), Vec<(u64, u64)>>,
    /// Runs with no partner in the baseline arm: (run, part, arm).
    pub unpaired: Vec<(u64, String, String)>,
}

/// Pairs every finished run of an arm other than `baseline` with the baseline run of
/// the same part and seed.
pub fn pair(runs: &[RunRecord], baseline: &str) -> Pairing {
    let base: BTreeMap<(&str, u64), u64> = runs
        .iter()
        .filter(|r| r.arm == baseline)
        .map(|r| ((r.object.as_str(), r.seed), r.run))
        .collect();
    let mut out = Pairing::default();
    for r in runs
        .iter()
        .filter(|r| !r.arm.is_empty() && r.arm != baseline)
    {
        match base.get(&(r.object.as_str(), r.seed)) {
            Some(&b) => out
                .pairs
                .entry((r.object.clone(), r.arm.clone()))
                .or_default()
                .push((r.run, b)),
            None => out.unpaired.push((r.run, r.object.clone(), r.arm.clone())),
        }
    }
    out
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Bootstrap percentile 95 % interval of the mean of `d`.
pub fn bootstrap_ci(d: &[f64], rng: &mut Rng) -> (f64, f64) {
    if d.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mut means: Vec<f64> = (0..BOOTSTRAP_SAMPLES)
        .map(|_| (0..d.len()).map(|_| d[rng.below(d.len())]).sum::<f64>() / d.len() as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((q * (means.len() - 1) as f64).round() as usize).min(means.len() - 1)];
    (at(0.025), at(0.975))
}

/// Bootstrap percentile 95 % interval of mean(arm) / mean(baseline) over `pairs`
/// (arm value, baseline value), resampling pairs together.
pub fn bootstrap_ratio_ci(pairs: &[(f64, f64)], rng: &mut Rng) -> (f64, f64) {
    if pairs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = pairs.len();
    let mut ratios: Vec<f64> = (0..BOOTSTRAP_SAMPLES)
        .map(|_| {
            let (a, b) = (0..n).fold((0.0, 0.0), |(a, b), _| {
                let (x, y) = pairs[rng.below(n)];
                (a + x, b + y)
            });
            a / b
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    let last = ratios.len() - 1;
    let at = |q: f64| ratios[((q * last as f64).round() as usize).min(last)];
    (at(0.025), at(0.975))
}

/// Two-sided paired sign-flip p-value of the mean of `d`: exact for up to
/// [`EXACT_PAIRS_MAX`] pairs, else from [`PERMUTATIONS`] random flips (+1 smoothing).
pub fn sign_flip_p(d: &[f64], rng: &mut Rng) -> f64 {
    if d.is_empty() {
        return f64::NAN;
    }
    let observed = mean(d).abs() - 1e-12;
    let flipped_mean = |signs: &dyn Fn(usize) -> bool| {
        (d.iter()
            .enumerate()
            .map(|(i, v)| if signs(i) { -v } else { *v })
            .sum::<f64>()
            / d.len() as f64)
            .abs()
    };
    if d.len() <= EXACT_PAIRS_MAX {
        let total = 1u32 << d.len();
        let extreme = (0..total)
            .filter(|m| flipped_mean(&|i| m >> i & 1 == 1) >= observed)
            .count();
        return extreme as f64 / f64::from(total);
    }
    let extreme = (0..PERMUTATIONS)
        .filter(|_| {
            let bits: Vec<bool> = (0..d.len()).map(|_| rng.next_u64() & 1 == 1).collect();
            flipped_mean(&|i| bits[i]) >= observed
        })
        .count();
    (extreme as f64 + 1.0) / (PERMUTATIONS as f64 + 1.0)
}

/// The comparison of `arm` on `metric` from its (arm, baseline) value pairs.
fn comparison(
    arm: &str,
    part: Option<&String>,
    metric: Metric,
    values: &[(f64, f64)],
    rng: &mut Rng,
) -> Comparison {
    let d: Vec<f64> = values.iter().map(|(a, b)| a - b).collect();
    let arms: Vec<f64> = values.iter().map(|v| v.0).collect();
    let bases: Vec<f64> = values.iter().map(|v| v.1).collect();
    Comparison {
        arm: arm.to_string(),
        part: part.cloned(),
        metric,
        pairs: d.len(),
        arm_mean: mean(&arms),
        baseline_mean: mean(&bases),
        mean_diff: mean(&d),
        ci95: bootstrap_ci(&d, rng),
        ratio_ci95: bootstrap_ratio_ci(values, rng),
        p_value: sign_flip_p(&d, rng),
    }
}

/// Every arm against `baseline` on every metric, per part and pooled over parts.
pub fn compare(runs: &[RunRecord], baseline: &str, seed: u64) -> (Vec<Comparison>, Pairing) {
    let pairing = pair(runs, baseline);
    let by_id: BTreeMap<u64, &RunRecord> = runs.iter().map(|r| (r.run, r)).collect();
    let arms: std::collections::BTreeSet<String> =
        pairing.pairs.keys().map(|(_, arm)| arm.clone()).collect();
    let mut out = Vec::new();
    let mut rng = Rng::new(seed);
    for arm in &arms {
        for metric in Metric::ALL {
            let mut pooled = Vec::new();
            for ((part, a), pairs) in &pairing.pairs {
                if a != arm {
                    continue;
                }
                let values: Vec<(f64, f64)> = pairs
                    .iter()
                    .filter_map(|(x, b)| {
                        let (x, b) = (by_id.get(x)?, by_id.get(b)?);
                        Some((value(metric, x, b)?, value(metric, b, b)?))
                    })
                    .collect();
                pooled.extend_from_slice(&values);
                out.push(comparison(arm, Some(part), metric, &values, &mut rng));
            }
            out.push(comparison(arm, None, metric, &pooled, &mut rng));
        }
    }
    (out, pairing)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sign_flip_test_is_exact_for_few_pairs() {
        let mut rng = Rng::new(1);
        // Four positive differences: only the all-same-sign flips are as extreme.
        assert!((sign_flip_p(&[1.0, 2.0, 3.0, 4.0], &mut rng) - 2.0 / 16.0).abs() < 1e-12);
        // Symmetric differences: every flip is as extreme as the data.
        assert!((sign_flip_p(&[1.0, -1.0], &mut rng) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_ratio_interval_brackets_a_halving() {
        let mut rng = Rng::new(3);
        let pairs: Vec<(f64, f64)> = (0..24)
            .map(|i| (10.0 + f64::from(i % 3), 20.0 + 2.0 * f64::from(i % 3)))
            .collect();
        let (lo, hi) = bootstrap_ratio_ci(&pairs, &mut rng);
        assert!(lo <= 0.5 && hi >= 0.5 && hi - lo < 0.02, "{lo} {hi}");
        assert!(bootstrap_ratio_ci(&[], &mut rng).0.is_nan());
    }

    #[test]
    fn the_bootstrap_interval_brackets_a_clear_effect() {
        let mut rng = Rng::new(2);
        let d: Vec<f64> = (0..30).map(|i| 5.0 + f64::from(i % 5) - 2.0).collect();
        let (lo, hi) = bootstrap_ci(&d, &mut rng);
        assert!(lo > 3.5 && hi < 6.5 && lo < 5.0 && hi > 5.0, "{lo} {hi}");
    }
}
