//! Proposal latency as the model grows: d = 9, n evaluated points, one proposal and a
//! batch of q = 4, each timed inside a run (so the model schedule's anchor fits are
//! amortised as in a real run: the window holds the proposals of n … n + W).
//!
//! `cargo bench -p engram-bo --bench bo` (sizes: `ENGRAM_BENCH_N=18,80,500`; seeds:
//! `ENGRAM_BENCH_SEEDS=3`). Prints, per n, the median and the mean over the window of
//! every seed, for Engram's default engine and for the paper's (`--paper-compat`: a full
//! maximum-likelihood fit on every point at every proposal, CMA-ES with 2 000
//! evaluations from the best point). A window's first proposal fits its anchor afresh
//! (the replayed run has no cached fit), so its mean counts more anchor fits than a run
//! meets; the second table times whole runs from their first proposal to n =
//! `ENGRAM_BENCH_RUN_MAX` (default 160), each anchor fit where the run meets it.

use std::time::{Duration, Instant};

use engram_bo::rng::Rng;
use engram_bo::{engine_kernel, BoConfig, Evaluation, Optimizer};
use engram_events::{Budget, InfillKind, Phase, RunId, TrialEvaluated};

/// A 9-D success rate: a smooth bump, observed as % of 15 Bernoulli trials.
fn success_rate(x: &[f64], rng: &mut Rng) -> f64 {
    let centre = [0.3, 0.7, 0.5, 0.2, 0.8, 0.4, 0.6, 0.5, 0.35];
    let d2: f64 = x.iter().zip(centre).map(|(a, c)| (a - c).powi(2)).sum();
    let p = 0.9 * (-d2 / 0.5).exp();
    (0..15).filter(|_| rng.uniform() < p).count() as f64 * 100.0 / 15.0
}

/// Proposals timed per seed and size.
const WINDOW: u32 = 8;
const INIT: u32 = 18;

/// A run with `n` trials already told (replayed from synthetic events, so that large n
/// costs no proposals), ready to propose.
fn run_at(n: u32, seed: u64, paper: bool) -> Optimizer {
    let mut opt = Optimizer::new(config(n + 4 * WINDOW, seed, paper));
    let mut rng = Rng::new(seed + 100);
    for iteration in 0..n {
        let unit: Vec<f64> = (0..9).map(|_| rng.uniform()).collect();
        let score = success_rate(&unit, &mut rng);
        let trial = TrialEvaluated {
            run: seed as RunId,
            iteration,
            phase: if iteration < INIT {
                Phase::Init
            } else {
                Phase::Infill
            },
            params: unit.clone(),
            unit_params: unit,
            score: Some(score),
            attempts: 0,
            successes: 0,
            wall_time_us: 0,
            failure: None,
        };
        opt.replay(&trial).expect("a synthetic trial replays");
    }
    opt
}

/// A 9-D run of `infill` proposals after the initial design, no final phase: Engram's
/// engine as `engram optimize` runs it by default, or the paper's.
fn config(infill: u32, seed: u64, paper: bool) -> BoConfig {
    let builder = BoConfig::builder(9)
        .budget(Budget {
            init: INIT,
            infill,
            final_evals: 0,
        })
        .seed(seed);
    let builder = if paper {
        builder.infill(InfillKind::EqiPaperCompat)
    } else {
        builder
            .infill(InfillKind::ConfidenceBound)
            .kernel(engine_kernel(InfillKind::ConfidenceBound))
    };
    builder.build().expect("a valid bench configuration")
}

/// Times `WINDOW` proposals (or batches of `q`) told as they come; per-proposal times.
fn window(mut opt: Optimizer, q: usize, seed: u64) -> Vec<Duration> {
    let mut rng = Rng::new(seed + 200);
    let mut times = Vec::new();
    for _ in 0..WINDOW {
        let t = Instant::now();
        let batch = opt.ask_batch(q).expect("proposals");
        times.push(t.elapsed() / q as u32);
        for p in batch {
            let score = success_rate(&p.unit, &mut rng);
            opt.tell(p.iteration, &Evaluation::score(score))
                .expect("tell");
        }
    }
    times
}

/// A whole run of the default engine from its initial design to `n_max` points, every
/// proposal timed: (points told before it, time).
fn whole_run(n_max: u32, seed: u64) -> Vec<(u32, Duration)> {
    let mut opt = Optimizer::new(config(n_max - INIT, seed, false));
    let mut rng = Rng::new(seed + 300);
    let mut times = Vec::new();
    for n in 0..n_max {
        let t = Instant::now();
        let Some(p) = opt.ask().expect("a proposal") else {
            break;
        };
        if n >= INIT {
            times.push((n, t.elapsed()));
        }
        let score = success_rate(&p.unit, &mut rng);
        opt.tell(p.iteration, &Evaluation::score(score))
            .expect("tell");
    }
    times
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn summary(mut v: Vec<Duration>) -> String {
    v.sort();
    let mean = v.iter().sum::<Duration>() / v.len() as u32;
    format!("{:8.2} {:8.2}", ms(v[v.len() / 2]), ms(mean))
}

fn main() {
    let sizes: Vec<u32> = std::env::var("ENGRAM_BENCH_N")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![18, 50, 80, 160, 320, 500, 1000]);
    let seeds: u64 = std::env::var("ENGRAM_BENCH_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    println!(
        "ms per proposal, d = 9, window of {WINDOW} proposals after n told points, {seeds} seeds"
    );
    println!(
        "{:>6} | {:>17} | {:>17} | {:>17}",
        "n", "default q=1", "default q=4", "paper engine q=1"
    );
    let cols = format!("{:>8} {:>8}", "median", "mean");
    println!("{:>6} | {cols} | {cols} | {cols}", "");
    for n in sizes {
        let mut one = Vec::new();
        let mut four = Vec::new();
        let mut paper = Vec::new();
        for seed in 0..seeds {
            one.extend(window(run_at(n, seed, false), 1, seed));
            four.extend(window(run_at(n, seed, false), 4, seed));
            if n <= 500 {
                paper.extend(window(run_at(n, seed, true), 1, seed));
            }
        }
        let paper = if paper.is_empty() {
            format!("{:>17}", "(skipped)")
        } else {
            summary(paper)
        };
        println!("{n:>6} | {} | {} | {paper}", summary(one), summary(four));
    }
    let run_max: u32 = std::env::var("ENGRAM_BENCH_RUN_MAX")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(160)
        .max(INIT + 1);
    let runs: Vec<Vec<(u32, Duration)>> = (0..seeds).map(|s| whole_run(run_max, s)).collect();
    println!();
    println!("ms per proposal over whole runs of the default engine (q = 1), d = 9, {seeds} seeds");
    println!("{:>11} | {:>8} {:>8}", "n", "median", "mean");
    let mut edges: Vec<u32> = [INIT, 50, 80, 160, 320, 500, 1000]
        .into_iter()
        .filter(|&e| e < run_max)
        .collect();
    edges.push(run_max);
    for pair in edges.windows(2) {
        let (from, to) = (pair[0], pair[1]);
        let bucket: Vec<Duration> = runs
            .iter()
            .flatten()
            .filter(|(n, _)| (from..to).contains(n))
            .map(|(_, t)| *t)
            .collect();
        if !bucket.is_empty() {
            println!("{:>11} | {}", format!("{from}–{}", to - 1), summary(bucket));
        }
    }
}
