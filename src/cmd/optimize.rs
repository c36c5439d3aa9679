//! `engram optimize`: one BO run against an external black box, every trial in the log.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use engram_events::{
    Budget, Direction, Event, InfillKind, KernelKind, ParamSpace, RunId, RunStarted,
};
use engram_optimizer::bo::{BoConfig, Optimizer, Proposal};
use engram_store::Store;
use serde_json::json;

use crate::runner::{self, Ending};
use crate::table::{num, Table};
use engram_robot::{split_command, BlackBox, Reply};

/// Everything `engram optimize` was asked to do.
#[derive(Debug, Clone)]
pub struct OptimizeArgs {
    /// Space file (new runs).
    pub space: Option<PathBuf>,
    /// Evaluator command line.
    pub evaluator: String,
    /// Budget split.
    pub budget: Budget,
    /// EQI β.
    pub beta: f64,
    /// Acquisition function.
    pub infill: InfillKind,
    /// Kernel.
    pub kernel: KernelKind,
    /// Seed (new runs); `None` draws one from the clock and records it.
    pub seed: Option<u64>,
    /// Object name recorded with the run.
    pub object: String,
    /// Minimise instead of maximise.
    pub minimize: bool,
    /// Final line as JSON.
    pub json: bool,
    /// Continue this run instead of starting one.
    pub resume: Option<RunId>,
    /// Proposals evaluated at once (that many evaluator processes).
    pub parallel: u32,
    /// Consecutive failed trials that stop the run.
    pub max_failures: u32,
    /// Seconds to wait for one answer.
    pub trial_timeout_s: f64,
}

fn clock_seed() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Starts (or resumes) the run and drives it to its end or to a clean stop.
pub fn run(store: &Store, args: &OptimizeArgs) -> anyhow::Result<ExitCode> {
    let argv = split_command(&args.evaluator)?;
    anyhow::ensure!(args.parallel >= 1, "--parallel must be at least 1");
    anyhow::ensure!(
        args.trial_timeout_s.is_finite() && args.trial_timeout_s > 0.0,
        "--trial-timeout must be a positive number of seconds"
    );
    let (started, trials) = match args.resume {
        Some(run) => runner::load_run(store, run)?,
        None => (start_run(store, args)?, Vec::new()),
    };
    let config = BoConfig::from_run_started(&started)?;
    let mut opt = Optimizer::resume(config, &trials)
        .with_context(|| format!("replaying run {}", started.run))?;
    if args.resume.is_some() {
        eprintln!(
            "resuming run {} on {} at iteration {} of {}",
            started.run,
            started.object,
            opt.next_iteration(),
            started.budget.total()
        );
    }

    let stop = runner::stop_flag();
    let timeout = Duration::from_secs_f64(args.trial_timeout_s);
    let mut boxes: Vec<BlackBox> = (0..args.parallel)
        .map(|_| BlackBox::new(argv.clone(), timeout))
        .collect();
    let bar = runner::progress(&started, opt.next_iteration());
    let space = started.space.clone();
    let ending = runner::drive(
        store,
        &started,
        &mut opt,
        args.parallel as usize,
        args.max_failures,
        &stop,
        &bar,
        &mut |batch| evaluate_batch(&mut boxes, &space, batch),
    )?;
    bar.finish_and_clear();
    match ending {
        Ending::Finished => finish(store, &started, &mut opt, args.json),
        Ending::Interrupted | Ending::TooManyFailures(_) => {
            let why = match ending {
                Ending::TooManyFailures(n) => format!("{n} consecutive trials failed"),
                _ => "interrupted".to_string(),
            };
            if args.json {
                println!(
                    "{}",
                    json!({"run": started.run, "status": "stopped", "reason": why, "next_iteration": opt.next_iteration()})
                );
            }
            eprintln!(
                "run {} stopped ({why}) after iteration {}; the log is consistent. Continue with:\n  engram optimize --resume {} --evaluator {:?}",
                started.run,
                opt.next_iteration(),
                started.run,
                args.evaluator
            );
            Ok(ExitCode::from(if matches!(ending, Ending::Interrupted) {
                130
            } else {
                1
            }))
        }
    }
}

fn start_run(store: &Store, args: &OptimizeArgs) -> anyhow::Result<RunStarted> {
    let Some(path) = &args.space else {
        bail!("--space SPACE.toml is required to start a run (or give --resume RUN)");
    };
    let space = crate::space_file::read(path)?;
    let infill = args.infill;
    let seed = args.seed.unwrap_or_else(clock_seed);
    let direction = if args.minimize {
        Direction::Minimize
    } else {
        Direction::Maximize
    };
    // Validate the whole configuration before anything is recorded.
    BoConfig::builder(space.dim())
        .budget(args.budget)
        .beta(args.beta)
        .infill(infill)
        .kernel(args.kernel)
        .direction(direction)
        .parallel(args.parallel)
        .seed(seed)
        .build()?;
    let run = store.with_memories(|m| m.episodic().next_run_id())?;
    let started = RunStarted {
        run,
        object: args.object.clone(),
        space,
        budget: args.budget,
        seed,
        beta: args.beta,
        infill,
        kernel: args.kernel,
        direction,
        parallel: args.parallel,
        transferred: Vec::new(),
    };
    store.append(&Event::RunStarted(started.clone()))?;
    eprintln!("run {run} on {} started (seed {seed})", started.object);
    Ok(started)
}

fn evaluate_batch(
    boxes: &mut [BlackBox],
    space: &ParamSpace,
    batch: &[Proposal],
) -> Vec<(Reply, Duration)> {
    std::thread::scope(|scope| {
        let handles: Vec<_> = batch
            .iter()
            .zip(boxes.iter_mut())
            .map(|(p, bb)| {
                let params = space.to_physical(&p.unit);
                scope.spawn(move || {
                    let t = Instant::now();
                    let reply = bb.evaluate(p.iteration, &params);
                    (reply, t.elapsed())
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or((
                    Reply::Failed("evaluation thread panicked".into()),
                    Duration::ZERO,
                ))
            })
            .collect()
    })
}

fn finish(
    store: &Store,
    started: &RunStarted,
    opt: &mut Optimizer,
    as_json: bool,
) -> anyhow::Result<ExitCode> {
    let finished = runner::finish(store, started, opt)?;
    if as_json {
        println!(
            "{}",
            json!({
                "run": started.run,
                "object": started.object,
                "best_params": finished.best_params,
                "best_unit_params": finished.best_unit_params,
                "predicted": finished.predicted,
                "final_scores": finished.final_scores,
                "final_mean": finished.final_mean(),
                "final_sd": finished.final_sd(),
            })
        );
    } else {
        println!(
            "run {} on {} finished: final mean {} ± {} over {} evaluations (predicted {})",
            started.run,
            started.object,
            num(finished.final_mean(), 3),
            num(finished.final_sd(), 3),
            finished.final_scores.len(),
            num(finished.predicted, 3)
        );
        let mut table = Table::new(&["parameter", "value", "unit", "low", "high"]);
        for (p, v) in started.space.params.iter().zip(&finished.best_params) {
            table.row(vec![
                p.name.clone(),
                format!("{v:.6}"),
                p.unit.clone(),
                p.low.to_string(),
                p.high.to_string(),
            ]);
        }
        print!("{}", table.render());
    }
    Ok(ExitCode::SUCCESS)
}
