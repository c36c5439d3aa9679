//! `engram demo`: a small synthetic session written to the log and read back.
//!
//! Three made-up objects, each observed as a point cloud, then tuned by the real BO
//! engine (EQI, Matérn 3/2) against a synthetic noisy black box (a success probability
//! peaked at an object-specific point, observed as successes out of 15 Bernoulli
//! attempts), driven through the actors like every other run: the black box is the
//! robot actor's function backend.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use engram_bo::run::Ending;
use engram_events::*;
use engram_life::system::LocalEvaluator;
use engram_life::{Actors, Arm, RunPlan, SystemConfig};
use engram_optimizer_actor::OptimizerSettings;
use engram_robot_actor::{Backend, Grasp};

/// Arguments of `engram demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Runs per object.
    #[arg(long, default_value_t = 2)]
    runs: u32,
    /// Seed of the whole session.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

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

/// The synthetic black box: successes out of `ATTEMPTS` at a point of the unit cube,
/// drawn from the trial's heap seed.
fn evaluate(optimum: &[f64], x: &[f64], seed: u64) -> Evaluation {
    let mut rng = Rng(seed);
    let d2: f64 = optimum.iter().zip(x).map(|(o, v)| (o - v).powi(2)).sum();
    let p = 0.9 * (-d2 / 0.08).exp();
    let successes = (0..ATTEMPTS).filter(|_| rng.unit() < p).count() as u32;
    Evaluation::Score {
        score: f64::from(successes) * 100.0 / f64::from(ATTEMPTS),
        attempts: ATTEMPTS,
        successes,
    }
}

/// Writes the session through the actors (the synthetic black box as the robot), then
/// prints the procedural memory and the verify result.
pub fn run(data: &Path, args: Args) -> anyhow::Result<ExitCode> {
    let Args { runs, seed } = args;
    let store = super::open(data)?;
    let first_seq = store.next_seq();
    let mut rng = Rng(seed);
    let objects = ["demo-ring", "demo-peg", "demo-plate"];
    let mut optima = BTreeMap::new();
    let mut clouds = Vec::new();
    for (kind, object) in objects.iter().enumerate() {
        clouds.push(cloud(kind, &mut rng));
        optima.insert(
            object.to_string(),
            (0..3).map(|_| 0.2 + 0.6 * rng.unit()).collect::<Vec<f64>>(),
        );
    }
    let backend = Backend::Function(Arc::new(move |g: &Grasp| match optima.get(&g.object) {
        Some(optimum) => evaluate(optimum, &g.unit_params, g.seed),
        None => Evaluation::failed(format!("the demo has no object {:?}", g.object)),
    }));
    let system = actix_rt::System::new();
    let actors = system.block_on(async {
        Actors::start(SystemConfig {
            store,
            similarity: None,
            evaluator: Some(LocalEvaluator {
                backend,
                robots: 1,
                space: space(),
            }),
            optimizer: OptimizerSettings {
                trial_timeout: Duration::from_secs(60),
                limits: Default::default(),
                stop: crate::progress::stop_flag(),
            },
            optimizers: 1,
        })
    })?;
    let plan = RunPlan::paper(space(), BUDGET, seed);
    let result = system.block_on(async {
        for (object, points) in objects.iter().zip(clouds) {
            actors
                .append(vec![Event::ObjectObserved(ObjectObserved {
                    object: object.to_string(),
                    source: ObjectSource::Catalogue,
                    cloud_digest: cloud_digest(&points),
                    size_m: None,
                    cloud: points,
                })])
                .await?;
            for k in 0..runs {
                let run = actors
                    .read(|s| s.with_memories(|m| m.episodic().next_run_id()))
                    .await?;
                // The paper's settings (β 0.7, Matérn 3/2), seeds per object and run.
                let started = plan.started(run, object, k, &Arm::plain(0), Vec::new(), None);
                actors
                    .append(vec![Event::RunStarted(started.clone())])
                    .await?;
                let span = tracing::info_span!("run", run, object = *object);
                let report = engram_life::drive(
                    actors.optimizer(),
                    started,
                    Vec::new(),
                    ATTEMPTS,
                    span,
                    Box::new(|_| {}),
                )
                .await?;
                if let Ending::Stopped(stop) = report.ending {
                    anyhow::bail!("the demo's run {run} stopped: {stop}");
                }
            }
        }
        Ok(())
    });
    system.block_on(actors.stop());
    result?;
    let store = super::open(data)?;
    println!(
        "demo: wrote events {first_seq}..{} to {} (Bayesian optimisation of a synthetic black box, through the actors)\n",
        store.next_seq(),
        store.path().display()
    );
    println!("procedural memory (best parameters per run, ranked per object):");
    super::memory::procedural(&store, None, false)?;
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
    Ok(ExitCode::SUCCESS)
}
