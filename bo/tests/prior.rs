//! Transfer by a prior mean: what a similar source lends, what a dissimilar one does
//! not, and that a run with a prior stays a pure, resumable function of its trials.

use engram_bo::prior::SourcePrior;
use engram_bo::rng::Rng;
use engram_bo::{BoConfig, Evaluation, Optimizer, Proposal};
use engram_events::{Budget, Direction, Phase, TrialEvaluated};

/// Branin on [−5, 10] × [0, 15]; global minimum 0.397887.
fn branin(u: &[f64]) -> f64 {
    let (x, y) = (-5.0 + 15.0 * u[0], 15.0 * u[1]);
    let pi = std::f64::consts::PI;
    let b = 5.1 / (4.0 * pi * pi);
    let c = 5.0 / pi;
    (y - b * x * x + c * x - 6.0).powi(2) + 10.0 * (1.0 - 1.0 / (8.0 * pi)) * x.cos() + 10.0
}

/// `f` observed at 60 seeded uniform points with noise sd 1: a source's trials.
fn source(f: impl Fn(&[f64]) -> f64, similarity_weight: f64) -> SourcePrior {
    let mut rng = Rng::new(77);
    let points: Vec<Vec<f64>> = (0..60)
        .map(|_| vec![rng.uniform(), rng.uniform()])
        .collect();
    let values = points.iter().map(|p| f(p) + rng.normal()).collect();
    SourcePrior {
        points,
        values,
        similarity_weight,
    }
}

fn config(seed: u64, prior: Option<SourcePrior>) -> BoConfig {
    BoConfig::builder(2)
        .budget(Budget {
            init: 6,
            infill: 8,
            final_evals: 2,
        })
        .direction(Direction::Minimize)
        .seed(seed)
        .prior(prior)
        .build()
        .unwrap()
}

fn run(config: BoConfig, f: impl Fn(&[f64]) -> f64) -> (Vec<Proposal>, f64) {
    let mut opt = Optimizer::new(config);
    let mut noise = Rng::new(5);
    let mut log = Vec::new();
    while let Some(p) = opt.ask().unwrap() {
        let y = f(&p.unit) + noise.normal();
        opt.tell(p.iteration, &Evaluation::score(y)).unwrap();
        log.push(p);
    }
    let regret = f(&opt.recommendation().unwrap().unit) - 0.397_887;
    (log, regret)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn a_similar_source_lowers_the_regret_of_a_short_run() {
    // The target is the source shifted by a constant: its shape is the source's.
    let target = |u: &[f64]| branin(u) + 5.0;
    let seeds = 0..7;
    let cold: Vec<f64> = seeds
        .clone()
        .map(|s| run(config(s, None), target).1 - 5.0)
        .collect();
    let warm: Vec<f64> = seeds
        .map(|s| run(config(s, Some(source(branin, 1.0))), target).1 - 5.0)
        .collect();
    assert!(
        median(warm.clone()) < 0.5 * median(cold.clone()),
        "with the prior {warm:?}, cold {cold:?}"
    );
}

#[test]
fn a_source_that_does_not_predict_the_target_or_is_unlike_it_lends_nothing() {
    // Anti-correlated source: the data weight clamps to 0. Similarity weight 0: the
    // prior is off before any trial. Either way the run is the cold run, bit for bit.
    let cold = run(config(3, None), branin).0;
    let opposite = run(config(3, Some(source(|u| -branin(u), 1.0))), branin).0;
    let unlike = run(config(3, Some(source(branin, 0.0))), branin).0;
    assert_eq!(opposite, cold);
    assert_eq!(unlike, cold);
    // A useful source does change the proposals.
    assert_ne!(run(config(3, Some(source(branin, 1.0))), branin).0, cold);
}

#[test]
fn a_run_with_a_prior_resumes_to_the_uninterrupted_sequence() {
    let cfg = || config(11, Some(source(branin, 0.8)));
    let reference = run(cfg(), branin).0;
    for kill_at in [4usize, 6, 7, 9, 12, 14] {
        let mut noise = Rng::new(5);
        let mut opt = Optimizer::new(cfg());
        let mut recorded = Vec::new();
        for _ in 0..kill_at {
            let p = opt.ask().unwrap().unwrap();
            let y = branin(&p.unit) + noise.normal();
            opt.tell(p.iteration, &Evaluation::score(y)).unwrap();
            recorded.push(TrialEvaluated {
                run: 0,
                iteration: p.iteration,
                phase: p.phase,
                unit_params: p.unit.clone(),
                params: p.unit.clone(),
                score: Some(y),
                attempts: 0,
                successes: 0,
                wall_time_us: 0,
                failure: None,
            });
        }
        let mut resumed = Optimizer::resume(cfg(), &recorded).unwrap();
        let mut rest = Vec::new();
        while let Some(p) = resumed.ask().unwrap() {
            let y = branin(&p.unit) + noise.normal();
            resumed.tell(p.iteration, &Evaluation::score(y)).unwrap();
            rest.push(p);
        }
        assert_eq!(&reference[kill_at..], &rest[..], "killed at {kill_at}");
    }
}

#[test]
fn transferred_points_first_open_the_design() {
    let transferred = vec![vec![0.11, 0.22], vec![0.33, 0.44]];
    let config = BoConfig::builder(2)
        .budget(Budget {
            init: 6,
            infill: 2,
            final_evals: 1,
        })
        .transferred(transferred.clone())
        .transferred_first(true)
        .build()
        .unwrap();
    let mut opt = Optimizer::new(config);
    let asked: Vec<(Phase, Vec<f64>)> = (0..6)
        .map(|_| {
            let p = opt.ask().unwrap().unwrap();
            (p.phase, p.unit)
        })
        .collect();
    assert_eq!(asked[0], (Phase::Transfer, transferred[0].clone()));
    assert_eq!(asked[1], (Phase::Transfer, transferred[1].clone()));
    assert!(asked[2..].iter().all(|(ph, _)| *ph == Phase::Init));
}

#[test]
fn a_malformed_prior_is_refused_with_what_is_wrong() {
    let mut bad = source(branin, 0.5);
    bad.points[4] = vec![0.5, 1.5];
    let err = BoConfig::builder(2).prior(Some(bad)).build().unwrap_err();
    assert!(err.to_string().contains("source trial 4"), "{err}");
    let mut nan = source(branin, 0.5);
    nan.values[2] = f64::NAN;
    let err = BoConfig::builder(2).prior(Some(nan)).build().unwrap_err();
    assert!(err.to_string().contains("source trial 2"), "{err}");
    let err = BoConfig::builder(2)
        .prior(Some(source(branin, 1.5)))
        .build()
        .unwrap_err();
    assert!(err.to_string().contains("similarity weight"), "{err}");
}
