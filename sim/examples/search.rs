//! Random search over the 9 parameters on one part: how good can the pipeline get?
//!
//! `cargo run --release -p engram-sim --example search -- PART [N]`

use engram_rng::Rng;
use engram_sim::eval::{evaluate, SimConfig};
use engram_sim::parts;
use engram_sim::pipeline::GraspParams;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let part = parts::part(args.first().map_or("box", String::as_str)).unwrap();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(30);
    let mut rng = Rng::new(9);
    let mut results = Vec::new();
    let t = std::time::Instant::now();
    for _ in 0..n {
        let u: Vec<f64> = (0..9).map(|_| rng.uniform()).collect();
        let params = GraspParams::from_unit(&u).unwrap();
        let e = evaluate(part, &params, &SimConfig::default(), 15, 3);
        results.push((e.score, params.values));
    }
    results.sort_by(|a, b| b.0.total_cmp(&a.0));
    let scores: Vec<f64> = results.iter().map(|r| r.0).collect();
    println!(
        "{}: {:.1} s, scores {:?}",
        part.name,
        t.elapsed().as_secs_f64(),
        scores
    );
    for r in results.iter().take(3) {
        println!(
            "  {:.1}: {:?}",
            r.0,
            r.1.map(|v| (v * 1000.0).round() / 1000.0)
        );
    }
}
