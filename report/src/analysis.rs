//! Runs folded from the log, and the statistics of the paper.

use std::collections::BTreeMap;

use engram_events::{Event, InfillKind, Phase};

/// One trial as the report needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialPoint {
    /// Iteration in the run.
    pub iteration: u32,
    /// Phase.
    pub phase: Phase,
    /// Score, `None` for a failed trial.
    pub score: Option<f64>,
    /// Wall time of the evaluation, µs.
    pub wall_us: u64,
}

/// One run of the log.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// Run id.
    pub run: u64,
    /// Object.
    pub object: String,
    /// Infill criterion.
    pub infill: InfillKind,
    /// The object its transferred points came from.
    pub transferred_from: Option<String>,
    /// How many points were transferred.
    pub transferred: usize,
    /// Its trials, in iteration order.
    pub trials: Vec<TrialPoint>,
    /// The final scores, when the run finished.
    pub final_scores: Option<Vec<f64>>,
    /// Planned trials.
    pub budget: u32,
    /// The experiment arm (empty: none).
    pub arm: String,
    /// The run's seed: runs of one part with the same seed in different arms are pairs.
    pub seed: u64,
}

impl RunRecord {
    /// The group the run is reported in. A run of a labelled arm: `A · arm` (and
    /// `← C2`, the part its points came from); an unlabelled run (older logs), as in the
    /// paper's Table III: `A` (cold), `A_TL_C2` (3 points transferred from C2),
    /// `A_TL1_C2` (another count). ` [EI]` when the infill was not EQI.
    pub fn group(&self) -> String {
        let mut g = match (&self.transferred_from, self.transferred) {
            _ if !self.arm.is_empty() => match &self.transferred_from {
                Some(from) => format!("{} · {} ← {from}", self.object, self.arm),
                None => format!("{} · {}", self.object, self.arm),
            },
            (Some(from), 3) => format!("{}_TL_{from}", self.object),
            (Some(from), n) => format!("{}_TL{n}_{from}", self.object),
            (None, _) => self.object.clone(),
        };
        match self.infill {
            InfillKind::Eqi => {}
            other => g.push_str(&format!(" [{}]", format!("{other:?}").to_uppercase())),
        }
        g
    }

    /// Scores of the trials in `phases` (failed trials left out), in order.
    pub fn scores_in(&self, phases: &[Phase]) -> Vec<f64> {
        self.trials
            .iter()
            .filter(|t| phases.contains(&t.phase))
            .filter_map(|t| t.score)
            .collect()
    }

    /// Mean of the final scores.
    pub fn final_mean(&self) -> Option<f64> {
        self.final_scores
            .as_ref()
            .and_then(|v| summary(v))
            .map(|s| s.mean)
    }
}

/// What the log holds for the report.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LogFacts {
    /// Finished runs, by run id.
    pub runs: Vec<RunRecord>,
    /// Unfinished runs: (run, object, trials so far). Left out of every statistic.
    pub unfinished: Vec<(u64, String, usize)>,
    /// The latest embedding of each object per model id.
    pub embeddings: BTreeMap<String, BTreeMap<String, Vec<f32>>>,
    /// The latest known size of each object, m (objects of unknown size are absent).
    pub sizes_m: BTreeMap<String, f32>,
}

/// Folds events, in log order, into runs.
pub fn fold<'a>(events: impl IntoIterator<Item = &'a Event>) -> LogFacts {
    let mut runs: BTreeMap<u64, RunRecord> = BTreeMap::new();
    let mut facts = LogFacts::default();
    for e in events {
        match e {
            Event::RunStarted(s) => {
                runs.insert(
                    s.run,
                    RunRecord {
                        run: s.run,
                        object: s.object.clone(),
                        infill: s.infill,
                        transferred_from: s.transferred.first().map(|p| p.from_object.clone()),
                        transferred: s.transferred.len(),
                        trials: Vec::new(),
                        final_scores: None,
                        budget: s.budget.total(),
                        arm: s.arm.clone(),
                        seed: s.seed,
                    },
                );
            }
            Event::TrialEvaluated(t) => {
                if let Some(r) = runs.get_mut(&t.run) {
                    r.trials.push(TrialPoint {
                        iteration: t.iteration,
                        phase: t.phase,
                        score: t.score,
                        wall_us: t.wall_time_us,
                    });
                }
            }
            Event::RunFinished(f) => {
                if let Some(r) = runs.get_mut(&f.run) {
                    r.final_scores = Some(f.final_scores.clone());
                }
            }
            Event::EmbeddingComputed(e) => {
                facts
                    .embeddings
                    .entry(e.object.clone())
                    .or_default()
                    .insert(e.model_id.clone(), e.vector.clone());
            }
            Event::ObjectObserved(o) => match o.size_m {
                Some(size) => {
                    facts.sizes_m.insert(o.object.clone(), size);
                }
                None => {
                    facts.sizes_m.remove(&o.object);
                }
            },
        }
    }
    for (_, mut r) in runs {
        r.trials.sort_by_key(|t| t.iteration);
        if r.final_scores.is_some() {
            facts.runs.push(r);
        } else {
            facts
                .unfinished
                .push((r.run, r.object.clone(), r.trials.len()));
        }
    }
    facts
}

/// The `p`-quantile of `v` by linear interpolation between order statistics (R's
/// default, type 7). `None` for an empty slice.
pub fn quantile(v: &[f64], p: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let h = (s.len() - 1) as f64 * p.clamp(0.0, 1.0);
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    Some(s[lo] + (h - lo as f64) * (s[hi] - s[lo]))
}

/// The paper's per-run curve: at each point of `scores`, the third quartile of the
/// scores so far, then its running maximum (the max of Q3 rather than the max itself,
/// because single evaluations are very noisy).
pub fn max_q3_curve(scores: &[f64]) -> Vec<f64> {
    let mut best = f64::NEG_INFINITY;
    (1..=scores.len())
        .map(|n| {
            let q3 = quantile(&scores[..n], 0.75).unwrap_or(f64::NAN);
            best = best.max(q3);
            best
        })
        .collect()
}

/// The phases the paper plots separately (the curve restarts at each).
pub const STEPS: [(&str, &[Phase]); 3] = [
    ("init", &[Phase::Init, Phase::Transfer]),
    ("infill", &[Phase::Infill]),
    ("final", &[Phase::Final]),
];

/// The mean over runs, at each position, of their curves (a position counts the runs
/// that reached it).
pub fn mean_curve(curves: &[Vec<f64>]) -> Vec<f64> {
    let len = curves.iter().map(Vec::len).max().unwrap_or(0);
    (0..len)
        .map(|i| {
            let at: Vec<f64> = curves.iter().filter_map(|c| c.get(i).copied()).collect();
            at.iter().sum::<f64>() / at.len() as f64
        })
        .collect()
}

/// Local linear regression with tricube weights over the nearest `span` share of the
/// points (loess, degree 1): the smooth the paper draws through its curves.
pub fn loess(ys: &[f64], span: f64) -> Vec<f64> {
    let n = ys.len();
    if n < 3 {
        return ys.to_vec();
    }
    let k = ((span * n as f64).ceil() as usize).clamp(2, n);
    (0..n)
        .map(|i| {
            let x0 = i as f64;
            let mut d: Vec<f64> = (0..n).map(|j| (j as f64 - x0).abs()).collect();
            d.sort_by(f64::total_cmp);
            let h = d[k - 1].max(1e-9) * 1.000001;
            let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for (j, y) in ys.iter().enumerate() {
                let x = j as f64;
                let u = (x - x0).abs() / h;
                if u >= 1.0 {
                    continue;
                }
                let w = (1.0 - u * u * u).powi(3);
                sw += w;
                sx += w * x;
                sy += w * y;
                sxx += w * x * x;
                sxy += w * x * y;
            }
            let det = sw * sxx - sx * sx;
            if det.abs() < 1e-12 {
                sy / sw
            } else {
                let b = (sw * sxy - sx * sy) / det;
                let a = (sy - b * sx) / sw;
                a + b * x0
            }
        })
        .collect()
}

/// Mean, standard deviation (n − 1), median and size of a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Size.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for one value).
    pub sd: f64,
    /// Median.
    pub median: f64,
}

/// The summary of `v`; `None` when empty.
pub fn summary(v: &[f64]) -> Option<Summary> {
    let n = v.len();
    if n == 0 {
        return None;
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    let sd = if n > 1 {
        (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        0.0
    };
    Some(Summary {
        n,
        mean,
        sd,
        median: quantile(v, 0.5).unwrap_or(mean),
    })
}

/// A row of the paper's Table III.
#[derive(Debug, Clone, PartialEq)]
pub struct TableRow {
    /// The group (see [`RunRecord::group`]).
    pub reference: String,
    /// Runs in it.
    pub runs: usize,
    /// Final scores of all its runs together.
    pub all: Summary,
    /// Final scores of its best run (highest final mean; ties: the earlier run).
    pub best: Summary,
    /// That run's id.
    pub best_run: u64,
}

/// Runs grouped as the report shows them, groups in order of first appearance.
pub fn groups(runs: &[RunRecord]) -> Vec<(String, Vec<&RunRecord>)> {
    let mut out: Vec<(String, Vec<&RunRecord>)> = Vec::new();
    for r in runs {
        let g = r.group();
        match out.iter_mut().find(|(name, _)| *name == g) {
            Some((_, v)) => v.push(r),
            None => out.push((g, vec![r])),
        }
    }
    out
}

/// The paper's Table III: per group, final scores over all runs and of the best run.
pub fn table_iii(runs: &[RunRecord]) -> Vec<TableRow> {
    groups(runs)
        .into_iter()
        .filter_map(|(reference, rs)| {
            let all: Vec<f64> = rs
                .iter()
                .flat_map(|r| r.final_scores.iter().flatten().copied())
                .collect();
            let best = rs.iter().filter(|r| r.final_mean().is_some()).fold(
                None::<&&RunRecord>,
                |b, r| match b {
                    Some(b) if b.final_mean() >= r.final_mean() => Some(b),
                    _ => Some(r),
                },
            )?;
            Some(TableRow {
                reference,
                runs: rs.len(),
                all: summary(&all)?,
                best: summary(best.final_scores.as_deref()?)?,
                best_run: best.run,
            })
        })
        .collect()
}

/// Trials a run needed before its max-Q3 curve over the initial design and the infill
/// (not restarted between them) first reached `fraction` of its own last value.
pub fn trials_to_fraction(run: &RunRecord, fraction: f64) -> Option<u32> {
    let scored: Vec<(u32, f64)> = run
        .trials
        .iter()
        .filter(|t| t.phase != Phase::Final)
        .filter_map(|t| t.score.map(|s| (t.iteration, s)))
        .collect();
    let scores: Vec<f64> = scored.iter().map(|(_, s)| *s).collect();
    let curve = max_q3_curve(&scores);
    let last = *curve.last()?;
    let i = curve.iter().position(|v| *v >= fraction * last)?;
    Some(scored[i].0 + 1)
}

/// A row of the similarity table: a part that inherited, from what, how far.
#[derive(Debug, Clone, PartialEq)]
pub struct SimilarityRow {
    /// The part learned with transfer.
    pub requested: String,
    /// The part its points came from.
    pub most_similar: String,
    /// L2 distance between their latest embeddings by a common model (if any): shape.
    pub distance: Option<f32>,
    /// Size of the requested part ÷ size of its source, when both are known.
    pub size_ratio: Option<f32>,
}

/// One row per (requested, most similar) pair among the runs, with the embedding
/// distance the log's `EmbeddingComputed` events give.
pub fn similarity_rows(facts: &LogFacts) -> Vec<SimilarityRow> {
    let mut rows: Vec<SimilarityRow> = Vec::new();
    for r in &facts.runs {
        let Some(from) = &r.transferred_from else {
            continue;
        };
        if rows
            .iter()
            .any(|x| x.requested == r.object && &x.most_similar == from)
        {
            continue;
        }
        let distance = facts.embeddings.get(&r.object).and_then(|a| {
            let b = facts.embeddings.get(from)?;
            a.iter().find_map(|(model, va)| {
                let vb = b.get(model)?;
                Some(
                    va.iter()
                        .zip(vb)
                        .map(|(x, y)| (x - y) * (x - y))
                        .sum::<f32>()
                        .sqrt(),
                )
            })
        });
        let size_ratio = facts
            .sizes_m
            .get(&r.object)
            .zip(facts.sizes_m.get(from))
            .map(|(a, b)| a / b);
        rows.push(SimilarityRow {
            requested: r.object.clone(),
            most_similar: from.clone(),
            distance,
            size_ratio,
        });
    }
    rows
}

/// A row of the cost table.
#[derive(Debug, Clone, PartialEq)]
pub struct CostRow {
    /// The group.
    pub reference: String,
    /// Trials.
    pub trials: usize,
    /// Mean wall time of one evaluation, s.
    pub seconds_per_trial: f64,
    /// Their total, s.
    pub total_seconds: f64,
    /// Median trials to 90 % of the run's own final max-Q3.
    pub trials_to_90: Option<f64>,
}

/// Per group: what its trials cost and how fast its runs got to 90 % of their best.
pub fn cost_rows(runs: &[RunRecord]) -> Vec<CostRow> {
    groups(runs)
        .into_iter()
        .map(|(reference, rs)| {
            let walls: Vec<u64> = rs
                .iter()
                .flat_map(|r| r.trials.iter().map(|t| t.wall_us))
                .collect();
            let total = walls.iter().sum::<u64>() as f64 / 1e6;
            let t90: Vec<f64> = rs
                .iter()
                .filter_map(|r| trials_to_fraction(r, 0.9))
                .map(f64::from)
                .collect();
            CostRow {
                reference,
                trials: walls.len(),
                seconds_per_trial: if walls.is_empty() {
                    0.0
                } else {
                    total / walls.len() as f64
                },
                total_seconds: total,
                trials_to_90: quantile(&t90, 0.5),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labelled_runs_are_grouped_by_arm_not_by_count() {
        let run = |arm: &str, from: Option<&str>, transferred| RunRecord {
            run: 1,
            object: "peg".into(),
            infill: InfillKind::Eqi,
            transferred_from: from.map(String::from),
            transferred,
            trials: Vec::new(),
            final_scores: None,
            budget: 80,
            arm: arm.into(),
            seed: 7,
        };
        // Two arms that both transfer 3 points are two groups.
        assert_eq!(
            run("transfer-3", Some("peg-xl"), 3).group(),
            "peg · transfer-3 ← peg-xl"
        );
        assert_eq!(
            run("farthest-3", Some("plate"), 3).group(),
            "peg · farthest-3 ← plate"
        );
        assert_eq!(run("cold", None, 0).group(), "peg · cold");
        // Unlabelled runs of older logs keep the paper's names.
        assert_eq!(run("", Some("peg-xl"), 3).group(), "peg_TL_peg-xl");
        assert_eq!(run("", None, 0).group(), "peg");
    }

    #[test]
    fn quantiles_are_r_type_7() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.75), Some(3.25));
        assert_eq!(quantile(&v, 0.5), Some(2.5));
        assert_eq!(quantile(&[7.0], 0.75), Some(7.0));
        assert_eq!(quantile(&[], 0.75), None);
    }

    #[test]
    fn the_curve_is_the_running_max_of_q3() {
        // Q3 of [0]=0, [0,40]=30, [0,40,20]=30, [0,40,20,0]=25 → max 30, [.., 100]=40.
        let c = max_q3_curve(&[0.0, 40.0, 20.0, 0.0, 100.0]);
        assert_eq!(c, vec![0.0, 30.0, 30.0, 30.0, 40.0]);
    }

    #[test]
    fn loess_of_a_line_is_the_line() {
        let ys: Vec<f64> = (0..20).map(|i| 2.0 * i as f64 + 1.0).collect();
        for (a, b) in loess(&ys, 0.5).iter().zip(&ys) {
            assert!((a - b).abs() < 1e-9);
        }
    }

    #[test]
    fn summary_uses_the_sample_sd() {
        let s = summary(&[60.0, 80.0, 100.0]).unwrap();
        assert_eq!((s.n, s.mean, s.median), (3, 80.0, 80.0));
        assert!((s.sd - 20.0).abs() < 1e-12);
    }
}
