//! A tour of the event log: append a run, replay it, read the memories.
//!
//! `cargo run --example store_tour` prints:
//! ```text
//! seq 0 run_started
//! seq 1 trial_evaluated
//! seq 2 trial_evaluated
//! seq 3 run_finished
//! procedural memory of peg: run 0, final mean 70.0
//! ```

use engram_events::*;
use engram_store::Store;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::temp_dir().join(format!("engram-tour-{}", std::process::id()));
    let store = Store::open(&dir)?;
    let space = ParamSpace {
        params: vec![ParamSpec {
            name: "grasp_depth".into(),
            low: 0.0,
            high: 0.03,
            unit: "m".into(),
        }],
    };
    let trial = |iteration, u: f64, score| {
        Event::TrialEvaluated(TrialEvaluated {
            run: 0,
            iteration,
            phase: Phase::Init,
            unit_params: vec![u],
            params: space.to_physical(&[u]),
            score: Some(score),
            attempts: 15,
            successes: (score * 0.15) as u32,
            wall_time_us: 0,
            failure: None,
        })
    };
    store.append_batch(&[
        Event::RunStarted(RunStarted {
            run: 0,
            object: "peg".into(),
            space: space.clone(),
            budget: Budget {
                init: 2,
                infill: 0,
                final_evals: 2,
            },
            seed: 1,
            beta: 0.7,
            infill: InfillKind::Eqi,
            kernel: KernelKind::Matern32,
            direction: Direction::Maximize,
            parallel: 1,
            transferred: vec![],
            arm: String::new(),
            heap_seed: 0,
            prior: None,
            transferred_first: false,
            engine: None,
        }),
        trial(0, 0.2, 40.0),
        trial(1, 0.6, 66.7),
        Event::RunFinished(RunFinished {
            run: 0,
            object: "peg".into(),
            best_unit_params: vec![0.6],
            best_params: space.to_physical(&[0.6]),
            predicted: None,
            final_scores: vec![66.7, 73.3],
            termination: Termination::Completed,
        }),
    ])?;
    for record in store.read_from(0) {
        let record = record?;
        println!("seq {} {}", record.seq, record.event.event_type().name());
    }
    let best = store.with_memories(|m| m.procedural().ranked("peg").first().cloned())?;
    if let Some(best) = best {
        println!(
            "procedural memory of peg: run {}, final mean {:.1}",
            best.run, best.final_mean
        );
    }
    drop(store);
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}
