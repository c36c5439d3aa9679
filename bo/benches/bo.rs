//! Proposal latency: refit (MLE) + infill maximisation, d = 9, n evaluated points.
//!
//! `cargo bench -p engram-bo --bench bo`. Prints medians over seeds.

use std::time::{Duration, Instant};

use engram_bo::gp::{Gp, GpSettings};
use engram_bo::rng::Rng;
use engram_bo::{BoConfig, Evaluation, Optimizer};
use engram_events::Budget;

/// A 9-D success rate: a smooth bump, observed as % of 15 Bernoulli trials.
fn success_rate(x: &[f64], rng: &mut Rng) -> f64 {
    let centre = [0.3, 0.7, 0.5, 0.2, 0.8, 0.4, 0.6, 0.5, 0.35];
    let d2: f64 = x.iter().zip(centre).map(|(a, c)| (a - c).powi(2)).sum();
    let p = 0.9 * (-d2 / 0.5).exp();
    (0..15).filter(|_| rng.uniform() < p).count() as f64 * 100.0 / 15.0
}

fn median(mut v: Vec<Duration>) -> f64 {
    v.sort();
    v[v.len() / 2].as_secs_f64() * 1e3
}

fn main() {
    println!("proposal latency (refit by MLE + EQI maximisation by CMA-ES), d = 9, 9 seeds");
    let sizes: Vec<u32> = std::env::var("ENGRAM_BENCH_N")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![18, 30, 50, 80]);
    for n in sizes {
        let mut proposals = Vec::new();
        let mut fits = Vec::new();
        for seed in 0..9 {
            let config = BoConfig::builder(9)
                .budget(Budget {
                    init: n,
                    infill: 1,
                    final_evals: 0,
                })
                .seed(seed)
                .build()
                .unwrap();
            let mut opt = Optimizer::new(config);
            let mut rng = Rng::new(seed + 100);
            for _ in 0..n {
                let p = opt.ask().unwrap().unwrap();
                let score = success_rate(&p.unit, &mut rng);
                opt.tell(p.iteration, &Evaluation::score(score)).unwrap();
            }
            let (x, y): (Vec<Vec<f64>>, Vec<f64>) = opt
                .observations()
                .iter()
                .map(|o| (o.unit.clone(), -o.score.unwrap_or(0.0)))
                .unzip();
            let t = Instant::now();
            std::hint::black_box(
                Gp::fit(&x, &y, &GpSettings::default(), &mut Rng::new(seed)).unwrap(),
            );
            fits.push(t.elapsed());
            let t = Instant::now();
            std::hint::black_box(opt.ask().unwrap());
            proposals.push(t.elapsed());
        }
        println!(
            "  n = {n:3}: proposal median {:7.2} ms, of which the MLE fit ~{:6.2} ms",
            median(proposals),
            median(fits)
        );
    }
}
