//! `engram demo`: a small synthetic session written to the log and read back.
//!
//! Three made-up objects, each observed as a point cloud, then tuned by the real BO
//! engine (EQI, Matérn 3/2) against a synthetic noisy black box (a success probability
//! peaked at an object-specific point, observed as successes out of 15 Bernoulli
//! attempts). It exercises the spine and the optimiser — events, log, memories, verify —
//! before the simulated cell exists; `engram life` replaces it.

use std::time::Instant;

use engram_events::*;
use engram_optimizer::bo::{BoConfig, Optimizer, Outcome};
use engram_store::Store;

/// SplitMix64: small, seedable, good enough for a demo.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

const ATTEMPTS: u32 = 15;
const BUDGET: Budget = Budget {
    init: 8,
    infill: 8,
    final_evals: 3,
};

fn space() -> ParamSpace {
    let p = |name: &str, low, high, unit: &str| ParamSpec {
        name: name.into(),
        low,
        high,
        unit: unit.into(),
    };
    ParamSpace {
        params: vec![
            p("grasp_depth", 0.0, 0.03, "m"),
            p("opening_margin", 0.0, 0.02, "m"),
            p("cone_half_angle", 5.0, 45.0, "deg"),
        ],
    }
}

/// A surface cloud of a simple solid: a ring (torus), a peg (cylinder) or a plate (box).
fn cloud(kind: usize, rng: &mut Rng) -> Vec<[f32; 3]> {
    let tau = std::f64::consts::TAU;
    (0..256)
        .map(|_| {
            let (a, b) = (rng.unit() * tau, rng.unit() * tau);
            let p = match kind {
                0 => [
                    (0.03 + 0.01 * b.cos()) * a.cos(),
                    (0.03 + 0.01 * b.cos()) * a.sin(),
                    0.01 * b.sin(),
                ],
                1 => [0.01 * a.cos(), 0.01 * a.sin(), 0.06 * rng.unit()],
                _ => [
                    0.08 * rng.unit(),
                    0.05 * rng.unit(),
                    0.004 * (rng.unit() > 0.5) as u8 as f64,
                ],
            };
            p.map(|c| c as f32)
        })
        .collect()
}

/// The synthetic black box: successes out of `ATTEMPTS` at a point of the unit cube.
fn evaluate(optimum: &[f64], x: &[f64], rng: &mut Rng) -> u32 {
    let d2: f64 = optimum.iter().zip(x).map(|(o, v)| (o - v).powi(2)).sum();
    let p = 0.9 * (-d2 / 0.08).exp();
    (0..ATTEMPTS).filter(|_| rng.unit() < p).count() as u32
}

fn trial(run: RunId, iteration: u32, phase: Phase, x: &[f64], successes: u32, t: Instant) -> Event {
    Event::TrialEvaluated(TrialEvaluated {
        run,
        iteration,
        phase,
        unit_params: x.to_vec(),
        params: space().to_physical(x),
        score: Some(f64::from(successes) * 100.0 / f64::from(ATTEMPTS)),
        attempts: ATTEMPTS,
        successes,
        wall_time_us: t.elapsed().as_micros() as u64,
        failure: None,
    })
}

/// Writes the session, then prints the procedural memory and the verify result.
pub fn run(store: &Store, runs: u32, seed: u64) -> anyhow::Result<()> {
    let mut rng = Rng(seed);
    let objects = ["demo-ring", "demo-peg", "demo-plate"];
    let first_seq = store.next_seq();
    for (kind, object) in objects.iter().enumerate() {
        let points = cloud(kind, &mut rng);
        store.append(&Event::ObjectObserved(ObjectObserved {
            object: object.to_string(),
            source: ObjectSource::Catalogue,
            cloud_digest: cloud_digest(&points),
            cloud: points,
        }))?;
        let optimum: Vec<f64> = (0..3).map(|_| 0.2 + 0.6 * rng.unit()).collect();
        for _ in 0..runs {
            let run = store.with_memories(|m| m.episodic().next_run_id())?;
            let started = RunStarted {
                run,
                object: object.to_string(),
                space: space(),
                budget: BUDGET,
                seed: rng.next_u64(),
                beta: 0.7,
                infill: InfillKind::Eqi,
                kernel: KernelKind::Matern32,
                direction: Direction::Maximize,
                parallel: 1,
                transferred: vec![],
            };
            store.append(&Event::RunStarted(started.clone()))?;
            let mut opt = Optimizer::new(BoConfig::from_run_started(&started)?);
            while let Some(p) = opt.ask()? {
                let t = Instant::now();
                let s = evaluate(&optimum, &p.unit, &mut rng);
                store.append(&trial(run, p.iteration, p.phase, &p.unit, s, t))?;
                opt.tell(
                    p.iteration,
                    &Outcome::Score(f64::from(s) * 100.0 / f64::from(ATTEMPTS)),
                )?;
            }
            let rec = opt.recommendation()?;
            store.append(&Event::RunFinished(RunFinished {
                run,
                object: object.to_string(),
                best_params: space().to_physical(&rec.unit),
                best_unit_params: rec.unit,
                predicted: rec.predicted,
                final_scores: opt.final_scores(),
                termination: Termination::Completed,
            }))?;
        }
    }
    println!(
        "demo: wrote events {first_seq}..{} to {} (Bayesian optimisation of a synthetic black box)\n",
        store.next_seq(),
        store.path().display()
    );
    println!("procedural memory (best parameters per run, ranked per object):");
    super::memory::procedural(store, None, false)?;
    let report = store.verify()?;
    anyhow::ensure!(
        report.is_ok(),
        "the log failed verification: {:?}",
        report.first_problem
    );
    println!(
        "\nverify: {} records, no gaps, every checksum holds",
        report.good_records
    );
    Ok(())
}
