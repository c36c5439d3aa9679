//! `engram optimize`: one BO run against an external black box, every trial in the log.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::bail;
use engram_bo::run::{Ending, Limits, Stop};
use engram_bo::BoConfig;
use engram_events::{
    Budget, Direction, Event, InfillKind, KernelKind, RunFinished, RunId, RunStarted,
};
use engram_life::system::LocalEvaluator;
use engram_life::{Actors, SystemConfig};
use engram_optimizer_actor::OptimizerSettings;
use engram_robot_actor::{split_command, Backend};
use engram_store::Store;
use serde_json::json;

use crate::progress;
use crate::table::{num, Table};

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

/// Starts (or resumes) the run and drives it to its end or to a clean stop, through
/// the actors: the optimizer actor publishes each trial on the bus, an in-process
/// evaluator hands it to one of `--parallel` robots, each with its own child process.
pub fn run(store: Store, args: &OptimizeArgs) -> anyhow::Result<ExitCode> {
    let argv = split_command(&args.evaluator)?;
    anyhow::ensure!(args.parallel >= 1, "--parallel must be at least 1");
    anyhow::ensure!(
        args.trial_timeout_s.is_finite()
            && args.trial_timeout_s > 0.0
            && args.trial_timeout_s <= 1e7,
        "--trial-timeout must be a positive number of seconds, at most 10 000 000"
    );
    let (started, trials) = match args.resume {
        Some(run) => engram_life::load_run(&store, run, None)?,
        None => (start_run(&store, args)?, Vec::new()),
    };
    if args.resume.is_some() {
        eprintln!(
            "resuming run {} on {} at iteration {} of {}",
            started.run,
            started.object,
            trials.len(),
            started.budget.total()
        );
    }
    let timeout = Duration::from_secs_f64(args.trial_timeout_s);
    let system = actix_rt::System::new();
    let config = SystemConfig {
        store,
        similarity: None,
        evaluator: Some(LocalEvaluator {
            backend: Backend::External { argv, timeout },
            robots: started.parallel as usize,
            space: started.space.clone(),
        }),
        optimizer: OptimizerSettings {
            // The robot's own timeout answers first; this one catches a lost answer.
            trial_timeout: timeout + Duration::from_secs(5),
            limits: Limits {
                failures_in_a_row_max: args.max_failures,
            },
            stop: progress::stop_flag(),
        },
    };
    let actors = system.block_on(async { Actors::start(config) })?;
    let bar = progress::run_bar(&started, trials.len() as u32);
    let shown = bar.clone();
    let span = tracing::info_span!("run", run = started.run, object = started.object.as_str());
    let report = system.block_on(engram_life::drive(
        &actors,
        started.clone(),
        trials,
        1, // the external protocol has no attempts to ask for
        span,
        Box::new(move |status| progress::show(&shown, status)),
    ));
    bar.finish_and_clear();
    actors.stop();
    match report?.ending {
        Ending::Finished(finished) => {
            print_finished(&started, &finished, args.json);
            Ok(ExitCode::SUCCESS)
        }
        Ending::Stopped(stop) => {
            if args.json {
                println!(
                    "{}",
                    json!({"run": started.run, "status": "stopped", "reason": stop.to_string()})
                );
            }
            eprintln!(
                "run {} stopped ({stop}); the log is consistent. Continue with:\n  engram optimize --resume {} --evaluator {:?}",
                started.run, started.run, args.evaluator
            );
            Ok(ExitCode::from(match stop {
                Stop::Interrupted => 130,
                Stop::TooManyFailures(_) => 1,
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
        arm: String::new(),
        heap_seed: RunStarted::default_heap_seed(seed),
    };
    store.append(&Event::RunStarted(started.clone()))?;
    eprintln!("run {run} on {} started (seed {seed})", started.object);
    Ok(started)
}

fn print_finished(started: &RunStarted, finished: &RunFinished, as_json: bool) {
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
}
