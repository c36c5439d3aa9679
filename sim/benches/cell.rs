//! Cell benchmark: CPU time per grasp attempt and per 15-grasp evaluation, per part;
//! depth-image ray casting; the spread of scores over seeds at a fixed parameter set.
//!
//! `cargo bench -p engram-sim --bench cell`. Medians; CPU time of this process.

use std::time::Instant;

use engram_rng::Rng;
use engram_sim::camera::capture;
use engram_sim::cell::Cell;
use engram_sim::eval::{evaluate, SimConfig};
use engram_sim::parts;
use engram_sim::pipeline::GraspParams;

fn cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let config = SimConfig::default();
    let params = GraspParams::from_physical(&[
        0.005, 0.36, 0.034, 244.16, 55.925, 0.023, 0.006, 0.006, 0.778,
    ])
    .unwrap();

    let part = parts::part("peg").unwrap();
    let cell = Cell::heap(part, &config.cell, &mut Rng::new(1));
    let mut times = Vec::new();
    let mut rng = Rng::new(2);
    for _ in 0..50 {
        let t = Instant::now();
        std::hint::black_box(capture(&cell, &config.camera, &mut rng));
        times.push(t.elapsed().as_secs_f64());
    }
    println!(
        "depth image 160×120 by ray casting: median {:.2} ms (50 frames, {}-part heap)",
        1e3 * median(times),
        config.cell.parts_count
    );

    println!("part            CPU s/attempt  CPU s/evaluation (15)  heap build+settle s  score median [min, max] over 5 seeds");
    for part in parts::catalogue() {
        let (mut per_eval, mut scores, mut heaps) = (Vec::new(), Vec::new(), Vec::new());
        for seed in 0..5 {
            let t = cpu_s();
            std::hint::black_box(Cell::heap(part, &config.cell, &mut Rng::derive(seed, 1)));
            heaps.push(cpu_s() - t);
            let t = cpu_s();
            let e = evaluate(part, &params, &config, 15, seed);
            per_eval.push(cpu_s() - t);
            scores.push(e.score);
        }
        let eval_s = median(per_eval);
        let heap_s = median(heaps);
        let (lo, hi) = (
            scores.iter().copied().fold(f64::INFINITY, f64::min),
            scores.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        println!(
            "{:14}  {:13.3}  {:21.2}  {:19.2}  {:5.1} [{:.1}, {:.1}]",
            part.name,
            (eval_s - heap_s) / 15.0,
            eval_s,
            heap_s,
            median(scores),
            lo,
            hi
        );
    }
}
