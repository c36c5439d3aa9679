//! The run state machine: ordering, parallel results, streams, resumption.

use std::time::Duration;

use engram_bo::run::{Limits, Next, Order, Run, Stop};
use engram_events::engine::Recommend;
use engram_events::{
    Budget, Direction, EngineSettings, Evaluation, InfillKind, KernelKind, ParamSpace, ParamSpec,
    RunStarted, TrialEvaluated,
};

fn started(seed: u64, heap_seed: u64, parallel: u32) -> RunStarted {
    let p = |name: &str| ParamSpec {
        name: name.into(),
        low: 0.0,
        high: 1.0,
        unit: String::new(),
    };
    RunStarted {
        run: 4,
        object: "branin".into(),
        space: ParamSpace {
            params: vec![p("x"), p("y")],
        },
        budget: Budget {
            init: 6,
            infill: 5,
            final_evals: 3,
        },
        seed,
        beta: 0.7,
        infill: InfillKind::Eqi,
        kernel: KernelKind::Matern32,
        direction: Direction::Maximize,
        parallel,
        transferred: vec![],
        arm: "test".into(),
        heap_seed,
        prior: None,
        transferred_first: false,
        engine: None,
    }
}

fn branin(u: &[f64]) -> f64 {
    let (x, y) = (15.0 * u[0] - 5.0, 15.0 * u[1]);
    let pi = std::f64::consts::PI;
    let t = y - 5.1 / (4.0 * pi * pi) * x * x + 5.0 / pi * x - 6.0;
    -(t * t + 10.0 * (1.0 - 1.0 / (8.0 * pi)) * x.cos() + 10.0)
}

/// Drives a run to its end, answering each batch's orders in reverse (a later result
/// first), and returns every order handed out and the log it left.
fn drive(
    run: &mut Run,
    mut score: impl FnMut(&Order) -> Evaluation,
) -> (Vec<Order>, Vec<TrialEvaluated>) {
    let (mut orders, mut log) = (Vec::new(), Vec::new());
    let mut out: Vec<Order> = Vec::new();
    loop {
        match run.next().unwrap() {
            Next::Evaluate(o) => {
                orders.push(o.clone());
                out.push(o);
            }
            Next::Wait => {
                assert!(!out.is_empty(), "Wait with nothing out would hang a driver");
                while let Some(o) = out.pop() {
                    let events = run
                        .result(o.proposal.iteration, score(&o), Duration::ZERO)
                        .unwrap();
                    for e in events {
                        run.commit(&e).unwrap();
                        log.push(e);
                    }
                }
            }
            Next::Finish(f) => {
                assert_eq!(f.final_scores.len(), 3);
                return (orders, log);
            }
            Next::Stop(s) => panic!("stopped: {s}"),
        }
    }
}

#[test]
fn changing_the_heap_seed_leaves_the_proposals_unchanged() {
    let ask = |heap_seed| {
        let mut run = Run::resume(started(11, heap_seed, 1), &[], Limits::default()).unwrap();
        drive(&mut run, |o| Evaluation::score(branin(&o.proposal.unit))).0
    };
    let (a, b) = (ask(1), ask(2));
    let proposals = |v: &[Order]| v.iter().map(|o| o.proposal.clone()).collect::<Vec<_>>();
    assert_eq!(proposals(&a), proposals(&b));
    // ... while every trial meets another heap, and no heap seed is a seed the
    // engine's own streams start from.
    for (x, y) in a.iter().zip(&b) {
        assert_ne!(x.heap_seed, y.heap_seed);
        assert_ne!(
            x.heap_seed,
            engram_rng::Rng::derive(11, u64::from(x.proposal.iteration)).next_u64()
        );
    }
}

#[test]
fn parallel_results_are_released_in_iteration_order_and_resume_exactly() {
    // The paper's criterion, and Engram's engine with its kernel selected at each fit.
    let engine = RunStarted {
        infill: InfillKind::ConfidenceBound,
        kernel: KernelKind::Selected,
        ..started(3, 5, 3)
    };
    for config in [started(3, 5, 3), engine] {
        let mut run = Run::resume(config.clone(), &[], Limits::default()).unwrap();
        let (orders, log) = drive(&mut run, |o| Evaluation::score(branin(&o.proposal.unit)));
        let iterations: Vec<u32> = log.iter().map(|t| t.iteration).collect();
        assert_eq!(iterations, (0..14).collect::<Vec<_>>());
        // Resuming from any prefix of the log hands out exactly the remaining orders.
        for cut in 0..=14 {
            let mut resumed = Run::resume(config.clone(), &log[..cut], Limits::default()).unwrap();
            let (rest, _) = drive(&mut resumed, |o| {
                Evaluation::score(branin(&o.proposal.unit))
            });
            // Inside a batch too: the batch is asked again and its recorded members told.
            assert_eq!(
                rest,
                orders[cut..].to_vec(),
                "{:?} resumed at {cut}",
                config.kernel
            );
        }
    }
}

#[test]
fn a_run_goes_on_with_the_engine_it_recorded_whatever_the_defaults() {
    let branin_score = |o: &Order| Evaluation::score(branin(&o.proposal.unit));
    let orders_of = |config: &RunStarted, log: &[TrialEvaluated]| {
        let mut run = Run::resume(config.clone(), log, Limits::default()).unwrap();
        drive(&mut run, branin_score)
    };
    // A run recorded before the settings were (schema v3) goes on with that era's engine,
    // which is today's default: what it proposed before it still proposes.
    let old = started(3, 5, 1);
    let recorded = RunStarted {
        engine: Some(Box::new(engram_bo::default_engine(old.infill))),
        ..old.clone()
    };
    let (old_orders, _) = orders_of(&old, &[]);
    assert_eq!(orders_of(&recorded, &[]).0, old_orders);
    // A run started with other settings keeps them, from the start and after a resume.
    let mut engine = EngineSettings::schema_v3(old.infill);
    engine.search.evals_max = 150;
    engine.schedule.refine_iters = 0;
    engine.recommend = Recommend::Box { sd_weight: 0.5 };
    let other = RunStarted {
        engine: Some(Box::new(engine)),
        ..old.clone()
    };
    let (orders, log) = orders_of(&other, &[]);
    assert_ne!(
        orders, old_orders,
        "the recorded settings are not the defaults"
    );
    for cut in [7, 11] {
        assert_eq!(orders_of(&other, &log[..cut]).0, orders[cut..].to_vec());
    }
}

#[test]
fn a_narrow_length_scale_range_that_passes_validation_runs_to_the_end() {
    // Regression: the prior's first start clamped into [θ_min, 0.9 θ_max], which
    // panicked where θ_min > 0.9 θ_max.
    let mut engine = EngineSettings::schema_v3(InfillKind::ConfidenceBound);
    engine.fit.theta_min = 1.0;
    engine.fit.theta_max = 1.05;
    let narrow = RunStarted {
        infill: InfillKind::ConfidenceBound,
        kernel: KernelKind::Selected,
        engine: Some(Box::new(engine)),
        ..started(3, 5, 1)
    };
    assert_eq!(
        engram_events::Event::RunStarted(narrow.clone()).validate(),
        Ok(())
    );
    let mut run = Run::resume(narrow, &[], Limits::default()).unwrap();
    let (orders, _) = drive(&mut run, |o| Evaluation::score(branin(&o.proposal.unit)));
    assert_eq!(orders.len(), 14);
}

#[test]
fn a_batch_never_reaches_into_the_final_phase() {
    let mut run = Run::resume(started(9, 9, 4), &[], Limits::default()).unwrap();
    let mut batch = Vec::new();
    let mut batches = Vec::new();
    loop {
        match run.next().unwrap() {
            Next::Evaluate(o) => batch.push(o),
            Next::Wait => {
                batches.push(batch.iter().map(|o| o.proposal.phase).collect::<Vec<_>>());
                for o in batch.drain(..) {
                    for e in run
                        .result(
                            o.proposal.iteration,
                            Evaluation::score(branin(&o.proposal.unit)),
                            Duration::ZERO,
                        )
                        .unwrap()
                    {
                        run.commit(&e).unwrap();
                    }
                }
            }
            Next::Finish(_) => break,
            Next::Stop(s) => panic!("{s}"),
        }
    }
    for b in &batches {
        let finals = b
            .iter()
            .filter(|p| **p == engram_events::Phase::Final)
            .count();
        assert!(finals == 0 || finals == b.len(), "mixed batch {b:?}");
    }
}

#[test]
fn failures_stop_the_drive_and_a_late_or_twice_given_result_is_refused() {
    let limits = Limits {
        failures_in_a_row_max: 2,
    };
    let mut run = Run::resume(started(1, 1, 1), &[], limits).unwrap();
    for _ in 0..2 {
        let Next::Evaluate(o) = run.next().unwrap() else {
            panic!("expected an order")
        };
        let it = o.proposal.iteration;
        let events = run
            .result(it, Evaluation::Failed("jammed".into()), Duration::ZERO)
            .unwrap();
        assert!(run
            .result(it, Evaluation::score(1.0), Duration::ZERO)
            .is_err());
        run.commit(&events[0]).unwrap();
        assert!(run.commit(&events[0]).is_err(), "committed twice");
    }
    assert_eq!(run.next().unwrap(), Next::Stop(Stop::TooManyFailures(2)));
}

#[test]
fn a_non_finite_score_is_recorded_as_a_failed_trial() {
    let mut run = Run::resume(started(1, 1, 1), &[], Limits::default()).unwrap();
    let Next::Evaluate(o) = run.next().unwrap() else {
        panic!("expected an order")
    };
    let events = run
        .result(
            o.proposal.iteration,
            Evaluation::score(f64::INFINITY),
            Duration::ZERO,
        )
        .unwrap();
    assert_eq!(events[0].score, None);
    assert!(events[0].failure.as_deref().unwrap().contains("non-finite"));
}

#[test]
fn more_successes_than_attempts_is_a_failed_trial() {
    let mut run = Run::resume(started(1, 1, 1), &[], Limits::default()).unwrap();
    let Next::Evaluate(o) = run.next().unwrap() else {
        panic!("expected an order")
    };
    let told = Evaluation::Score {
        score: 60.0,
        attempts: 5,
        successes: 9,
    };
    let events = run
        .result(o.proposal.iteration, told, Duration::ZERO)
        .unwrap();
    assert_eq!(events[0].score, None);
    assert!(events[0]
        .failure
        .as_deref()
        .unwrap()
        .contains("9 successes of 5 attempts"));
    // The engine itself refuses such counts.
    let mut opt = engram_bo::Optimizer::new(engram_bo::BoConfig::builder(2).build().unwrap());
    let p = opt.ask().unwrap().unwrap();
    let told = Evaluation::Score {
        score: 60.0,
        attempts: 5,
        successes: 9,
    };
    assert!(matches!(
        opt.tell(p.iteration, &told),
        Err(engram_bo::BoError::BadCounts { successes: 9, .. })
    ));
}

#[test]
fn a_score_beyond_the_bound_is_a_failed_trial_and_the_run_still_finishes() {
    // Regression: scores of ±1e308 made the GP's prediction NaN, the RunFinished event
    // was refused, and resuming failed the same way forever.
    let mut run = Run::resume(started(2, 2, 1), &[], Limits::default()).unwrap();
    let (_, log) = drive(&mut run, |o| {
        let i = o.proposal.iteration;
        if i % 3 == 2 && i < 11 {
            Evaluation::score(if i % 2 == 0 { 1e308 } else { -1e308 })
        } else {
            Evaluation::score(branin(&o.proposal.unit))
        }
    });
    assert!(log
        .iter()
        .any(|t| t.failure.as_deref().is_some_and(|f| f.contains("beyond"))));
}
