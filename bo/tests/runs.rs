//! Whole runs: quality on a noisy benchmark, determinism, resume, batches, failures.

use engram_bo::rng::Rng;
use engram_bo::schedule::ModelSchedule;
use engram_bo::warp::OutputWarp;
use engram_bo::{recommend, Recommend};
use engram_bo::{
    BatchStrategy, BoConfig, BoConfigBuilder, BoError, Evaluation, Optimizer, Proposal,
};
use engram_events::{Budget, Direction, InfillKind, KernelKind, Phase, TrialEvaluated};

/// Branin on [−5, 10] × [0, 15]; global minimum 0.397887.
fn branin(u: &[f64]) -> f64 {
    let (x, y) = (-5.0 + 15.0 * u[0], 15.0 * u[1]);
    let pi = std::f64::consts::PI;
    let b = 5.1 / (4.0 * pi * pi);
    let c = 5.0 / pi;
    (y - b * x * x + c * x - 6.0).powi(2) + 10.0 * (1.0 - 1.0 / (8.0 * pi)) * x.cos() + 10.0
}

fn run_to_end(
    opt: &mut Optimizer,
    noise: &mut Rng,
    f: impl Fn(&[f64]) -> f64,
    log: &mut Vec<Proposal>,
) {
    while let Some(p) = opt.ask().unwrap() {
        let y = f(&p.unit) + noise.normal();
        opt.tell(p.iteration, &Evaluation::score(y)).unwrap();
        log.push(p);
    }
}

fn branin_config(seed: u64) -> BoConfig {
    branin_config_with(seed, ModelSchedule::default())
}

fn branin_builder(seed: u64) -> BoConfigBuilder {
    BoConfig::builder(2)
        .budget(Budget {
            init: 10,
            infill: 25,
            final_evals: 5,
        })
        .direction(Direction::Minimize)
        .seed(seed)
}

fn branin_config_with(seed: u64, schedule: ModelSchedule) -> BoConfig {
    branin_builder(seed).schedule(schedule).build().unwrap()
}

#[test]
fn a_seeded_run_on_noisy_branin_lands_near_an_optimum() {
    let mut regrets = Vec::new();
    for seed in 0..5 {
        let mut opt = Optimizer::new(branin_config(seed));
        run_to_end(&mut opt, &mut Rng::new(seed + 50), branin, &mut Vec::new());
        let rec = opt.recommendation().unwrap();
        regrets.push(branin(&rec.unit) - 0.397_887);
        assert_eq!(opt.final_scores().len(), 5);
        assert!(opt.observations()[35..]
            .iter()
            .all(|o| o.unit == rec.unit && o.phase == Phase::Final));
    }
    regrets.sort_by(f64::total_cmp);
    // Noise sd 1 on a function whose range is ~300: the median recommendation must be
    // within 1.0 of the optimum (random search with 40 points typically is not).
    assert!(regrets[2] < 1.0, "regrets {regrets:?}");
}

fn as_trial(run: u64, p: &Proposal, score: Option<f64>) -> TrialEvaluated {
    TrialEvaluated {
        run,
        iteration: p.iteration,
        phase: p.phase,
        unit_params: p.unit.clone(),
        params: p.unit.clone(),
        score,
        attempts: 0,
        successes: 0,
        wall_time_us: 0,
        failure: score.is_none().then(|| "failed".into()),
    }
}

#[test]
fn resuming_after_a_kill_gives_the_uninterrupted_sequence() {
    // The default schedule (anchor fits cached between anchors) and one whose model
    // keeps only the 12 points nearest the incumbent: a resumed run recomputes the
    // anchor it warm-starts from, so the kills below fall before, on and between anchors
    // (8, 10, 13, 17, 22, 28, 35).
    let capped = |seed| {
        branin_config_with(
            seed,
            ModelSchedule {
                local_max: Some(12),
                ..ModelSchedule::default()
            },
        )
    };
    // Engram's engine: the confidence bound, its kernel selected at each fit, the
    // recommendation searched over the box, with output warping on.
    let engine = |seed| {
        branin_builder(seed)
            .infill(InfillKind::ConfidenceBound)
            .kernel(KernelKind::Selected)
            .warp(OutputWarp::YeoJohnson)
            .build()
            .unwrap()
    };
    let configs: [&dyn Fn(u64) -> BoConfig; 3] = [&branin_config, &capped, &engine];
    for config in configs {
        let f = |u: &[f64]| branin(u);
        let mut reference = Vec::new();
        run_to_end(
            &mut Optimizer::new(config(9)),
            &mut Rng::new(1),
            f,
            &mut reference,
        );

        for kill_at in [3usize, 10, 12, 14, 17, 23, 29, 35, 37] {
            let mut noise = Rng::new(1);
            let mut opt = Optimizer::new(config(9));
            let mut recorded = Vec::new();
            for _ in 0..kill_at {
                let p = opt.ask().unwrap().unwrap();
                let y = f(&p.unit) + noise.normal();
                opt.tell(p.iteration, &Evaluation::score(y)).unwrap();
                recorded.push(as_trial(0, &p, Some(y)));
            }
            // A proposal asked but never evaluated dies with the process.
            let _lost = opt.ask().unwrap();
            drop(opt);
            let mut resumed = Optimizer::resume(config(9), &recorded).unwrap();
            assert_eq!(resumed.next_iteration() as usize, kill_at);
            let mut rest = Vec::new();
            run_to_end(&mut resumed, &mut noise, f, &mut rest);
            let all: Vec<&Proposal> = reference[..kill_at].iter().chain(&rest).collect();
            assert_eq!(all.len(), reference.len());
            for (a, b) in all.iter().zip(&reference) {
                assert_eq!(
                    **a, *b,
                    "kill at {kill_at}: iteration {} differs",
                    b.iteration
                );
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_bits() {
    let mut a = Vec::new();
    let mut b = Vec::new();
    run_to_end(
        &mut Optimizer::new(branin_config(4)),
        &mut Rng::new(2),
        branin,
        &mut a,
    );
    run_to_end(
        &mut Optimizer::new(branin_config(4)),
        &mut Rng::new(2),
        branin,
        &mut b,
    );
    let bits = |v: &Vec<Proposal>| {
        v.iter()
            .flat_map(|p| p.unit.iter().map(|x| x.to_bits()))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&b));
}

#[test]
fn failures_are_not_modelled_and_replay_checks_order() {
    let mut opt = Optimizer::new(branin_config(3));
    let mut trials = Vec::new();
    for i in 0..14 {
        let p = opt.ask().unwrap().unwrap();
        let outcome = if i % 4 == 1 {
            Evaluation::Failed("gripper jammed".into())
        } else {
            Evaluation::score(branin(&p.unit))
        };
        opt.tell(p.iteration, &outcome).unwrap();
        trials.push(as_trial(0, &p, outcome.value()));
    }
    assert_eq!(
        opt.observations()
            .iter()
            .filter(|o| o.score.is_none())
            .count(),
        4
    );
    assert!(matches!(
        opt.tell(2, &Evaluation::score(1.0)),
        Err(BoError::NotPending(2))
    ));
    let p = opt.ask().unwrap().unwrap();
    assert!(matches!(
        opt.tell(p.iteration, &Evaluation::score(f64::NAN)),
        Err(BoError::NotFinite { .. })
    ));
    let mut skipped = trials.clone();
    skipped.remove(5);
    let err = Optimizer::resume(branin_config(3), &skipped).unwrap_err();
    assert_eq!(
        err,
        BoError::OutOfOrder {
            expected: 5,
            got: 6
        }
    );
    let mut wrong = trials.clone();
    wrong[12].phase = Phase::Final;
    assert!(matches!(
        Optimizer::resume(branin_config(3), &wrong),
        Err(BoError::WrongPhase { .. })
    ));
}

#[test]
fn transferred_points_take_the_last_design_places() {
    let transferred = vec![vec![0.11, 0.22], vec![0.33, 0.44]];
    let config = BoConfig::builder(2)
        .budget(Budget {
            init: 6,
            infill: 2,
            final_evals: 1,
        })
        .transferred(transferred.clone())
        .build()
        .unwrap();
    let mut opt = Optimizer::new(config);
    let phases: Vec<(Phase, Vec<f64>)> = (0..6)
        .map(|_| {
            let p = opt.ask().unwrap().unwrap();
            (p.phase, p.unit)
        })
        .collect();
    assert!(phases[..4].iter().all(|(ph, _)| *ph == Phase::Init));
    assert_eq!(phases[4], (Phase::Transfer, transferred[0].clone()));
    assert_eq!(phases[5], (Phase::Transfer, transferred[1].clone()));
    let err = BoConfig::builder(2)
        .budget(Budget {
            init: 1,
            infill: 0,
            final_evals: 1,
        })
        .transferred(transferred)
        .build()
        .unwrap_err();
    assert!(err.to_string().contains("do not fit"), "{err}");
}

#[test]
fn batches_spread_their_points() {
    for strategy in [BatchStrategy::KrigingBeliever, BatchStrategy::ConstantLiar] {
        let config = BoConfig::builder(2)
            .budget(Budget {
                init: 8,
                infill: 8,
                final_evals: 2,
            })
            .direction(Direction::Minimize)
            .batch(strategy)
            .parallel(4)
            .build()
            .unwrap();
        let mut opt = Optimizer::new(config);
        for p in opt.ask_batch(8).unwrap() {
            opt.tell(p.iteration, &Evaluation::score(branin(&p.unit)))
                .unwrap();
        }
        let batch = opt.ask_batch(4).unwrap();
        assert_eq!(batch.len(), 4);
        assert!(batch.iter().all(|p| p.phase == Phase::Infill));
        for i in 0..4 {
            for j in (i + 1)..4 {
                let d: f64 = batch[i]
                    .unit
                    .iter()
                    .zip(&batch[j].unit)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum();
                assert!(d.sqrt() > 1e-3, "{strategy:?}: points {i} and {j} coincide");
            }
        }
    }
}

#[test]
fn every_criterion_runs_to_the_end() {
    for infill in [
        InfillKind::Eqi,
        InfillKind::EqiPaperCompat,
        InfillKind::Ei,
        InfillKind::ConfidenceBound,
        InfillKind::NoisyEi,
    ] {
        let config = BoConfig::builder(3)
            .budget(Budget {
                init: 6,
                infill: 4,
                final_evals: 2,
            })
            .infill(infill)
            .build()
            .unwrap();
        let mut opt = Optimizer::new(config);
        let mut rng = Rng::new(0);
        run_to_end(
            &mut opt,
            &mut rng,
            |u| -(u[0] - 0.5).powi(2) - u[1] * u[2],
            &mut Vec::new(),
        );
        assert!(opt.is_finished(), "{infill:?}");
        assert!(opt.recommendation().unwrap().predicted.is_some());
    }
}

#[test]
fn constant_scores_do_not_crash_the_model() {
    // Regression: a cell that never succeeds gives all-zero scores; the GP used to fail
    // with "singular" and stop the run.
    let config = BoConfig::builder(9)
        .budget(Budget {
            init: 4,
            infill: 3,
            final_evals: 2,
        })
        .build()
        .unwrap();
    let mut opt = Optimizer::new(config);
    while let Some(p) = opt.ask().unwrap() {
        opt.tell(p.iteration, &Evaluation::score(0.0)).unwrap();
    }
    assert!(opt.is_finished());
    assert_eq!(opt.final_scores(), [0.0, 0.0]);
}

#[test]
fn the_supported_box_recommendation_is_the_default_of_the_confidence_bound_only() {
    let cb = BoConfig::builder(2)
        .infill(InfillKind::ConfidenceBound)
        .build()
        .unwrap();
    assert_eq!(
        cb.recommend(),
        Recommend::Supported {
            sd_weight: 1.0,
            ratio: 0.5
        }
    );
    for infill in [InfillKind::Eqi, InfillKind::EqiPaperCompat, InfillKind::Ei] {
        let c = BoConfig::builder(2).infill(infill).build().unwrap();
        assert_eq!(c.recommend(), Recommend::Evaluated, "{infill:?}");
    }
    let set = BoConfig::builder(2)
        .infill(InfillKind::ConfidenceBound)
        .recommend(Recommend::Evaluated)
        .build()
        .unwrap();
    assert_eq!(set.recommend(), Recommend::Evaluated);
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let err = BoConfig::builder(2)
            .recommend(Recommend::Box { sd_weight: bad })
            .build()
            .unwrap_err();
        assert!(err.to_string().contains("sd weight"), "{err}");
        let err = BoConfig::builder(2)
            .recommend(Recommend::Supported {
                sd_weight: bad,
                ratio: 0.5,
            })
            .build()
            .unwrap_err();
        assert!(err.to_string().contains("sd weight"), "{err}");
    }
    for bad in [-0.1, 1.5, f64::NAN] {
        let err = BoConfig::builder(2)
            .recommend(Recommend::Supported {
                sd_weight: 1.0,
                ratio: bad,
            })
            .build()
            .unwrap_err();
        assert!(err.to_string().contains("recommend.ratio"), "{err}");
    }
}

#[test]
fn a_box_recommendation_is_no_worse_by_its_own_measure_than_the_evaluated_one() {
    // The same run recommended both ways: the box search starts at the evaluated
    // recommendation and keeps it unless it finds a lower mean + sd, so its predicted
    // value is at least as good; on noisy Branin it also lands near an optimum.
    for seed in 0..3 {
        let run = |recommend| {
            let config = branin_builder(seed)
                .infill(InfillKind::ConfidenceBound)
                .recommend(recommend)
                .build()
                .unwrap();
            let mut opt = Optimizer::new(config);
            run_to_end(&mut opt, &mut Rng::new(seed), branin, &mut Vec::new());
            opt.recommendation().unwrap()
        };
        let evaluated = run(Recommend::Evaluated);
        let boxed = run(Recommend::Box { sd_weight: 0.0 });
        let (e, b) = (evaluated.predicted.unwrap(), boxed.predicted.unwrap());
        assert!(b <= e + 1e-9, "seed {seed}: box {b} vs evaluated {e}");
        assert!(branin(&boxed.unit) < 5.0, "seed {seed}: {:?}", boxed.unit);
    }
}

/// Successes out of 15 grasps at `u`, from a peaked success probability: what the cell's
/// evaluator reports, as a percentage with its counts (`counted`) or as a bare score.
fn grasps(u: &[f64], rng: &mut Rng, counted: bool) -> Evaluation {
    let d2: f64 = u.iter().map(|v| (v - 0.35).powi(2)).sum();
    let p = 0.9 * (-6.0 * d2).exp();
    let successes = (0..15).filter(|_| rng.uniform() < p).count() as u32;
    let score = 100.0 * f64::from(successes) / 15.0;
    if counted {
        Evaluation::Score {
            score,
            attempts: 15,
            successes,
        }
    } else {
        Evaluation::score(score)
    }
}

#[test]
fn counted_scores_tell_the_engine_their_noise_and_resume_the_same() {
    let engine = |reported: Option<bool>| {
        let builder = BoConfig::builder(3)
            .budget(Budget {
                init: 10,
                infill: 20,
                final_evals: 3,
            })
            .seed(5)
            .infill(InfillKind::ConfidenceBound)
            .kernel(engram_bo::engine_kernel(InfillKind::ConfidenceBound));
        match reported {
            Some(r) => builder.reported_noise(r),
            None => builder,
        }
        .build()
        .unwrap()
    };
    assert!(engine(None).reported_noise(), "the engine's default");
    let run = |config: BoConfig, counted: bool| {
        let mut opt = Optimizer::new(config);
        let (mut rng, mut log, mut trials) = (Rng::new(3), Vec::new(), Vec::new());
        while let Some(p) = opt.ask().unwrap() {
            let e = grasps(&p.unit, &mut rng, counted);
            opt.tell(p.iteration, &e).unwrap();
            let mut trial = as_trial(0, &p, e.value());
            if let Evaluation::Score {
                attempts,
                successes,
                ..
            } = e
            {
                (trial.attempts, trial.successes) = (attempts, successes);
            }
            trials.push(trial);
            log.push(p);
        }
        (log, trials)
    };
    let (told, trials) = run(engine(None), true);
    let (bare, _) = run(engine(None), false);
    let (ignored, _) = run(engine(Some(false)), true);
    // The counts change the fits (and so the proposals after the design); a run that
    // does not use them is the run that was never told them, bit for bit.
    assert_eq!(told[..10], bare[..10]);
    assert_ne!(told, bare, "the counts' noise changed no proposal");
    assert_eq!(ignored, bare);
    // A resumed run replays the counts from the trial events.
    for kill_at in [12usize, 21] {
        let mut resumed = Optimizer::resume(engine(None), &trials[..kill_at]).unwrap();
        let mut rng = Rng::new(3);
        for t in &trials[..kill_at] {
            grasps(&t.unit_params, &mut rng, true);
        }
        let mut rest = Vec::new();
        while let Some(p) = resumed.ask().unwrap() {
            let e = grasps(&p.unit, &mut rng, true);
            resumed.tell(p.iteration, &e).unwrap();
            rest.push(p);
        }
        assert_eq!(told[kill_at..], rest[..], "kill at {kill_at}");
    }
}

/// Levy on [−10, 10]^d (unit cube mapped), global minimum 0 at x = 1: a bowl of ripples
/// whose bottom a rough model's box search overshoots.
fn levy(u: &[f64]) -> f64 {
    let pi = std::f64::consts::PI;
    let w: Vec<f64> = u.iter().map(|v| 1.0 + (20.0 * v - 11.0) / 4.0).collect();
    let last = w[w.len() - 1];
    let inner: f64 = w[..w.len() - 1]
        .iter()
        .map(|wi| (wi - 1.0).powi(2) * (1.0 + 10.0 * (pi * wi + 1.0).sin().powi(2)))
        .sum();
    (pi * w[0]).sin().powi(2)
        + inner
        + (last - 1.0).powi(2) * (1.0 + (2.0 * pi * last).sin().powi(2))
}

#[test]
fn a_supported_recommendation_is_the_box_point_or_one_much_nearer_the_evaluations() {
    // The same trials recommended three ways: `Supported` keeps the box point unless the
    // smooth model's lies nearer an evaluation than half the box point's distance; with
    // ratio 0 it never does. Where it takes the smooth point, a resume from the log
    // recommends the same point with the same prediction (the run's own model's). Some
    // seed must take the smooth point, or the rule is dead.
    let mut taken = 0;
    for seed in 0..8 {
        let run = |recommend| {
            let config = BoConfig::builder(4)
                .budget(Budget {
                    init: 10,
                    infill: 20,
                    final_evals: 1,
                })
                .direction(Direction::Minimize)
                .infill(InfillKind::ConfidenceBound)
                .kernel(KernelKind::Selected)
                .recommend(recommend)
                .seed(seed)
                .build()
                .unwrap();
            let mut opt = Optimizer::new(config.clone());
            let mut noise = Rng::new(seed + 7);
            let mut trials = Vec::new();
            while let Some(p) = opt.ask().unwrap() {
                let y = levy(&p.unit) + noise.normal();
                opt.tell(p.iteration, &Evaluation::score(y)).unwrap();
                trials.push(as_trial(0, &p, Some(y)));
            }
            (opt.recommendation().unwrap(), trials, config)
        };
        let (boxed, trials, _) = run(Recommend::Box { sd_weight: 1.0 });
        let evaluated: Vec<Vec<f64>> = trials
            .iter()
            .filter(|t| t.phase != Phase::Final)
            .map(|t| t.unit_params.clone())
            .collect();
        let supported = |ratio| {
            let (rec, again, config) = run(Recommend::Supported {
                sd_weight: 1.0,
                ratio,
            });
            let points = again.iter().filter(|t| t.phase != Phase::Final).count();
            assert_eq!(
                again[..points],
                trials[..points],
                "seed {seed}: the trials differ"
            );
            (rec, again, config)
        };
        assert_eq!(
            supported(0.0).0,
            boxed,
            "seed {seed}: ratio 0 left the box point"
        );
        let (rec, again, config) = supported(0.5);
        if rec.unit != boxed.unit {
            taken += 1;
            let own = recommend::nearest_distance(&boxed.unit, &evaluated);
            let other = recommend::nearest_distance(&rec.unit, &evaluated);
            assert!(other < 0.5 * own, "seed {seed}: {other} vs {own}");
            let mut resumed = Optimizer::resume(config, &again).unwrap();
            assert_eq!(
                resumed.recommendation().unwrap(),
                rec,
                "seed {seed}: resumed"
            );
        } else {
            assert_eq!(rec, boxed, "seed {seed}");
        }
    }
    assert!(taken > 0, "no seed took the smooth model's point");
}
