//! A synthetic but well-formed lifelong log, shared by the store tests and bench.
#![allow(dead_code)]

pub mod fault;

use engram_events::*;

/// A tiny deterministic generator (SplitMix64) so the tests need no RNG crate.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

pub fn space(dim: usize) -> ParamSpace {
    ParamSpace {
        params: (0..dim)
            .map(|i| ParamSpec {
                name: format!("p{i}"),
                low: -1.0,
                high: 2.0,
                unit: "m".into(),
            })
            .collect(),
    }
}

pub fn trial(rng: &mut Rng, run: RunId, iteration: u32, phase: Phase, dim: usize) -> Event {
    let unit: Vec<f64> = (0..dim).map(|_| rng.unit()).collect();
    let successes = (rng.next_u64() % 16) as u32;
    Event::TrialEvaluated(TrialEvaluated {
        run,
        iteration,
        phase,
        params: space(dim).to_physical(&unit),
        unit_params: unit,
        score: Some(f64::from(successes) * 100.0 / 15.0),
        attempts: 15,
        successes,
        wall_time_us: rng.next_u64() % 10_000_000,
        failure: None,
    })
}

/// `runs` complete runs over a few objects, with observations and embeddings.
pub fn lifelong_log(seed: u64, runs: u64, trials_per_run: u32) -> Vec<Event> {
    let mut rng = Rng(seed);
    let objects = ["peg", "hex-nut", "washer", "l-bracket"];
    let mut events = Vec::new();
    for object in objects {
        let cloud: Vec<[f32; 3]> = (0..64)
            .map(|_| [rng.unit() as f32, rng.unit() as f32, rng.unit() as f32])
            .collect();
        events.push(Event::ObjectObserved(ObjectObserved {
            object: object.into(),
            source: ObjectSource::Catalogue,
            cloud_digest: cloud_digest(&cloud),
            cloud,
            size_m: Some(0.02),
        }));
        events.push(Event::EmbeddingComputed(EmbeddingComputed {
            object: object.into(),
            model_id: "pointnet-test".into(),
            vector: (0..16).map(|_| rng.unit() as f32).collect(),
        }));
    }
    for run in 0..runs {
        let object = objects[(rng.next_u64() % objects.len() as u64) as usize];
        events.push(Event::RunStarted(RunStarted {
            run,
            object: object.into(),
            space: space(9),
            budget: Budget::PAPER,
            seed: run,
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
        }));
        for i in 0..trials_per_run {
            events.push(trial(&mut rng, run, i, Phase::Infill, 9));
        }
        let best: Vec<f64> = (0..9).map(|_| rng.unit()).collect();
        events.push(Event::RunFinished(RunFinished {
            run,
            object: object.into(),
            best_params: space(9).to_physical(&best),
            best_unit_params: best,
            predicted: Some(50.0),
            final_scores: (0..4)
                .map(|_| (rng.next_u64() % 16) as f64 * 100.0 / 15.0)
                .collect(),
            termination: Termination::Completed,
        }));
    }
    events
}
