//! Scores parameter sets on parts and prints each attempt's outcome.
//!
//! `cargo run --release -p engram-sim --example try_eval -- PART v1,…,v9 (physical)`

use std::time::Instant;

use engram_sim::eval::{evaluate, SimConfig};
use engram_sim::gripper::Outcome;
use engram_sim::parts;
use engram_sim::pipeline::GraspParams;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().cloned().unwrap_or_else(|| "box".into());
    let values: Vec<f64> = args
        .get(1)
        .map(|s| s.split(',').map(|v| v.parse().unwrap()).collect())
        .unwrap_or_else(|| vec![0.006, 1.0, 0.02, 30.0, 25.0, 0.012, 0.01, 0.02, 0.2]);
    let params = GraspParams::from_physical(&values).unwrap();
    let seeds: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let part = parts::part(&name).unwrap();
    for seed in 1..=seeds {
        let t = Instant::now();
        let e = evaluate(part, &params, &SimConfig::default(), 15, seed);
        let outcomes: Vec<String> = e
            .attempts
            .iter()
            .map(|a| match &a.outcome {
                Outcome::NoGrasp(w) => format!("NG({})", w.replace("no grasp: ", "")),
                o => o.name().to_string(),
            })
            .collect();
        println!(
            "{name} seed {seed}: score {:5.1} in {:.2} s ({} steps) {:?}",
            e.score,
            t.elapsed().as_secs_f64(),
            e.steps,
            outcomes
        );
    }
}
