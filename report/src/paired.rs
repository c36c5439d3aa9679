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

/// One comparison: an arm against another (the baseline, or a control) on one metric,
/// for one part or pooled.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// The arm compared.
    pub arm: String,
    /// The arm it is compared with.
    pub against: String,
    /// The part, or `None` pooled over parts.
    pub part: Option<String>,
    /// The metric.
    pub metric: Metric,
    /// Pairs.
    pub pairs: usize,
    /// Mean over pairs of the arm's value.
    pub arm_mean: f64,
    /// Mean over pairs of the other arm's value.
    pub baseline_mean: f64,
    /// Mean over pairs of (arm − other arm).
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

/// The comparison of `arm` with `against` on `metric` from their value pairs.
fn comparison(
    arm: &str,
    against: &str,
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
        against: against.to_string(),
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
    let arms: std::collections::BTreeSet<&str> =
        pairing.pairs.keys().map(|(_, arm)| arm.as_str()).collect();
    let mut rng = Rng::new(seed);
    let out = arms
        .into_iter()
        .flat_map(|arm| contrast(runs, arm, baseline, baseline, &mut rng))
        .collect();
    (out, pairing)
}

/// `arm` against `against` on every metric, per part and pooled over parts, on the runs
/// of a part whose seed both arms and `baseline` have: `baseline`'s run of that seed sets
/// the target of [`Metric::TrialsToColdFinal`] for both. With `against == baseline` this
/// is the comparison with cold; with a control (`farthest-3` against `transfer-3`) it
/// asks whether the source's similarity, not only carrying sets, pays. Empty when no
/// part has such a triple.
pub fn contrast(
    runs: &[RunRecord],
    arm: &str,
    against: &str,
    baseline: &str,
    rng: &mut Rng,
) -> Vec<Comparison> {
    let of = |name: &str| -> BTreeMap<(&str, u64), &RunRecord> {
        runs.iter()
            .filter(|r| r.arm == name)
            .map(|r| ((r.object.as_str(), r.seed), r))
            .collect()
    };
    let (others, bases) = (of(against), of(baseline));
    // (part → runs of `arm` with their partners), parts in order.
    let mut triples: BTreeMap<&str, Vec<(&RunRecord, &RunRecord, &RunRecord)>> = BTreeMap::new();
    for r in runs.iter().filter(|r| r.arm == arm) {
        let key = (r.object.as_str(), r.seed);
        if let (Some(o), Some(b)) = (others.get(&key), bases.get(&key)) {
            triples.entry(key.0).or_default().push((r, o, b));
        }
    }
    let mut out = Vec::new();
    if triples.is_empty() {
        return out;
    }
    for metric in Metric::ALL {
        let mut pooled = Vec::new();
        for (part, t) in &triples {
            let values: Vec<(f64, f64)> = t
                .iter()
                .filter_map(|(x, o, b)| Some((value(metric, x, b)?, value(metric, o, b)?)))
                .collect();
            pooled.extend_from_slice(&values);
            let part = part.to_string();
            out.push(comparison(arm, against, Some(&part), metric, &values, rng));
        }
        out.push(comparison(arm, against, None, metric, &pooled, rng));
    }
    out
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

    fn run(run: u64, arm: &str, seed: u64, scores: &[f64]) -> RunRecord {
        RunRecord {
            run,
            object: "peg".into(),
            infill: engram_events::InfillKind::Eqi,
            transferred_from: None,
            transferred: 0,
            trials: scores
                .iter()
                .enumerate()
                .map(|(i, s)| crate::analysis::TrialPoint {
                    iteration: i as u32,
                    phase: Phase::Init,
                    score: Some(*s),
                    wall_us: 1,
                })
                .collect(),
            final_scores: Some(vec![*scores.last().unwrap_or(&0.0)]),
            budget: scores.len() as u32,
            arm: arm.into(),
            seed,
        }
    }

    #[test]
    fn a_contrast_pairs_two_arms_by_seed_and_measures_both_against_the_cold_target() {
        let runs = [
            run(0, "cold", 1, &[10.0, 20.0, 30.0, 40.0]),
            run(1, "cold", 2, &[10.0, 10.0, 10.0, 50.0]),
            run(2, "near", 1, &[40.0, 40.0, 40.0, 40.0]),
            run(3, "far", 1, &[10.0, 10.0, 40.0, 40.0]),
            run(4, "near", 2, &[50.0, 50.0, 50.0, 50.0]),
            // No "far" run of seed 2, and a "far" run without a cold partner.
            run(5, "far", 7, &[0.0; 4]),
        ];
        let c = contrast(&runs, "near", "far", "cold", &mut Rng::new(1));
        let get = |m: Metric, part: Option<&str>| {
            c.iter()
                .find(|c| c.metric == m && c.part.as_deref() == part)
                .expect("a row")
        };
        let trials = get(Metric::TrialsToColdFinal, None);
        // Seed 1 only: cold's final max(Q3) is 32.5 (Q3 of 10, 20, 30, 40); "near" is
        // there at once, "far" at its 4th trial (Q3 of 10, 10, 40 is 25).
        assert_eq!(
            (trials.pairs, trials.arm_mean, trials.baseline_mean),
            (1, 1.0, 4.0)
        );
        assert_eq!(
            (trials.arm.as_str(), trials.against.as_str()),
            ("near", "far")
        );
        let fin = get(Metric::FinalMean, Some("peg"));
        assert_eq!((fin.pairs, fin.mean_diff), (1, 0.0));
        assert!(contrast(&runs, "near", "none", "cold", &mut Rng::new(1)).is_empty());
        // Against cold itself, it is the comparison with cold: both seeds pair.
        let cold = contrast(&runs, "near", "cold", "cold", &mut Rng::new(1));
        assert!(cold.iter().all(|c| c.pairs == 2), "{cold:?}");
    }

    #[test]
    fn the_bootstrap_interval_brackets_a_clear_effect() {
        let mut rng = Rng::new(2);
        let d: Vec<f64> = (0..30).map(|i| 5.0 + f64::from(i % 5) - 2.0).collect();
        let (lo, hi) = bootstrap_ci(&d, &mut rng);
        assert!(lo > 3.5 && hi < 6.5 && lo < 5.0 && hi > 5.0, "{lo} {hi}");
    }
}
