//! Quality at the paper's budget (18/50/12) on three noisy test functions, against
//! random search with the same budget. One JSON line per (function, method, seed).
//!
//! `cargo run --release -p engram-bo --example quality -- [SEEDS] [INFILL]`
//! (`bench/bo_quality.py` runs it next to an established Python library.)
//! The functions are defined identically in `bench/bo_quality.py`.

use engram_bo::rng::Rng;
use engram_bo::{BoConfig, Evaluation, Optimizer};
use engram_events::{Budget, Direction, InfillKind};

/// A noisy test problem in the unit cube, maximised.
struct Problem {
    name: &'static str,
    dim: usize,
    /// True (noise-free) value.
    truth: fn(&[f64]) -> f64,
    /// Best true value.
    best: f64,
    /// One noisy observation.
    observe: fn(&[f64], &mut Rng) -> f64,
}

fn branin(u: &[f64]) -> f64 {
    let (x, y) = (-5.0 + 15.0 * u[0], 15.0 * u[1]);
    let pi = std::f64::consts::PI;
    let b = 5.1 / (4.0 * pi * pi);
    let c = 5.0 / pi;
    -((y - b * x * x + c * x - 6.0).powi(2) + 10.0 * (1.0 - 1.0 / (8.0 * pi)) * x.cos() + 10.0)
}

fn hartmann6(x: &[f64]) -> f64 {
    const A: [[f64; 6]; 4] = [
        [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
        [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
        [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
        [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
    ];
    const P: [[f64; 6]; 4] = [
        [0.1312, 0.1696, 0.5569, 0.0124, 0.8283, 0.5886],
        [0.2329, 0.4135, 0.8307, 0.3736, 0.1004, 0.9991],
        [0.2348, 0.1451, 0.3522, 0.2883, 0.3047, 0.6650],
        [0.4047, 0.8828, 0.8732, 0.5743, 0.1091, 0.0381],
    ];
    const ALPHA: [f64; 4] = [1.0, 1.2, 3.0, 3.2];
    (0..4)
        .map(|i| {
            ALPHA[i]
                * (-(0..6)
                    .map(|j| A[i][j] * (x[j] - P[i][j]).powi(2))
                    .sum::<f64>())
                .exp()
        })
        .sum()
}

/// A 9-D grasp-like success probability in [0, 1]: a tilted, anisotropic bump whose
/// dimensions matter unequally, peaking at 0.95.
fn success9(x: &[f64]) -> f64 {
    const C: [f64; 9] = [0.30, 0.72, 0.55, 0.20, 0.81, 0.45, 0.62, 0.50, 0.35];
    const W: [f64; 9] = [8.0, 6.0, 4.0, 3.0, 2.0, 1.0, 0.5, 0.25, 0.1];
    let d: f64 = (0..9).map(|k| W[k] * (x[k] - C[k]).powi(2)).sum();
    let tilt = 0.3 * (x[0] - C[0]) * (x[1] - C[1]);
    0.95 * (-(d + tilt)).exp()
}

fn problems() -> Vec<Problem> {
    vec![
        Problem {
            name: "branin",
            dim: 2,
            truth: branin,
            best: -0.397_887_357_729_738,
            observe: |x, r| branin(x) + 1.0 * r.normal(),
        },
        Problem {
            name: "hartmann6",
            dim: 6,
            truth: hartmann6,
            best: 3.322_368_011_415_51,
            observe: |x, r| hartmann6(x) + 0.1 * r.normal(),
        },
        Problem {
            name: "success9",
            dim: 9,
            truth: success9,
            best: 0.95,
            observe: |x, r| {
                let p = success9(x);
                (0..15).filter(|_| r.uniform() < p).count() as f64 / 15.0
            },
        },
    ]
}

const BUDGET: Budget = Budget {
    init: 18,
    infill: 50,
    final_evals: 12,
};

fn engram_run(p: &Problem, seed: u64, infill: InfillKind) -> f64 {
    let config = BoConfig::builder(p.dim)
        .budget(BUDGET)
        .seed(seed)
        .infill(infill)
        .direction(Direction::Maximize)
        .build()
        .expect("valid configuration");
    let mut opt = Optimizer::new(config);
    let mut noise = Rng::derive(seed, 0xBEEF);
    while let Some(q) = opt.ask().expect("proposal") {
        let y = (p.observe)(&q.unit, &mut noise);
        opt.tell(q.iteration, &Evaluation::score(y)).expect("tell");
    }
    let rec = opt.recommendation().expect("recommendation");
    p.best - (p.truth)(&rec.unit)
}

fn random_run(p: &Problem, seed: u64) -> f64 {
    let mut rng = Rng::derive(seed, 0xA11CE);
    let mut noise = Rng::derive(seed, 0xBEEF);
    let n = (BUDGET.init + BUDGET.infill) as usize;
    let (mut best_y, mut best_x) = (f64::NEG_INFINITY, vec![]);
    for _ in 0..n {
        let x: Vec<f64> = (0..p.dim).map(|_| rng.uniform()).collect();
        let y = (p.observe)(&x, &mut noise);
        if y > best_y {
            (best_y, best_x) = (y, x);
        }
    }
    p.best - (p.truth)(&best_x)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let infill = match args.get(2).map(String::as_str) {
        Some("ei") => InfillKind::Ei,
        Some("compat") => InfillKind::EqiPaperCompat,
        Some("cb") => InfillKind::ConfidenceBound,
        _ => InfillKind::Eqi,
    };
    let method = format!("engram-{infill:?}").to_lowercase();
    for p in problems() {
        for seed in 0..seeds {
            let t = std::time::Instant::now();
            let regret = engram_run(&p, seed, infill);
            let secs = t.elapsed().as_secs_f64();
            println!(
                r#"{{"function":"{}","method":"{method}","seed":{seed},"regret":{regret},"seconds":{secs}}}"#,
                p.name
            );
            let regret = random_run(&p, seed);
            println!(
                r#"{{"function":"{}","method":"random","seed":{seed},"regret":{regret},"seconds":0}}"#,
                p.name
            );
        }
    }
}
