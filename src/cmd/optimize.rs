//! `engram optimize`: one BO run against an external black box, every trial in the log.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use engram_events::{
    Budget, Direction, Event, InfillKind, KernelKind, ParamSpace, Phase, RunFinished, RunId,
    RunStarted, Termination, TrialEvaluated,
};
use engram_optimizer::bo::{BoConfig, Optimizer, Outcome, Proposal};
use engram_store::{Record, Store};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::json;

use crate::blackbox::{split_command, BlackBox, Reply};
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

/// How the loop ended.
enum Ending {
    Finished,
    Interrupted,
    TooManyFailures(u32),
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
        Some(run) => load_run(store, run)?,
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

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // A second handler cannot be installed in the same process; tests run once.
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst));
    }
    let timeout = Duration::from_secs_f64(args.trial_timeout_s);
    let mut boxes: Vec<BlackBox> = (0..args.parallel)
        .map(|_| BlackBox::new(argv.clone(), timeout))
        .collect();
    let bar = progress(&started, opt.next_iteration());
    let mut consecutive_failures = 0u32;
    let ending = loop {
        if opt.is_finished() {
            break Ending::Finished;
        }
        if stop.load(Ordering::SeqCst) {
            break Ending::Interrupted;
        }
        let batch = opt.ask_batch(args.parallel as usize)?;
        if batch.is_empty() {
            break Ending::Finished;
        }
        let results = evaluate_batch(&mut boxes, &started.space, &batch);
        for (proposal, (reply, wall)) in batch.iter().zip(results) {
            let trial = trial_event(&started, proposal, &reply, wall);
            store.append(&Event::TrialEvaluated(trial))?;
            let outcome = match reply {
                Reply::Score { score, .. } => {
                    consecutive_failures = 0;
                    Outcome::Score(score)
                }
                Reply::Failed(why) => {
                    consecutive_failures += 1;
                    bar.println(format!("trial {} failed: {why}", proposal.iteration));
                    Outcome::Failure(why)
                }
            };
            opt.tell(proposal.iteration, &outcome)?;
            bar.inc(1);
        }
        bar.set_message(status(&opt, &started));
        if consecutive_failures >= args.max_failures {
            break Ending::TooManyFailures(consecutive_failures);
        }
    };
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

fn load_run(store: &Store, run: RunId) -> anyhow::Result<(RunStarted, Vec<TrialEvaluated>)> {
    let entry = store
        .with_memories(|m| m.episodic().run(run).cloned())?
        .with_context(|| format!("there is no run {run} in this log"))?;
    if entry.finished_seq.is_some() {
        bail!("run {run} has already finished; nothing to resume");
    }
    let seq = entry
        .started_seq
        .with_context(|| format!("run {run} has trials but no run_started event"))?;
    let Some(Record {
        event: Event::RunStarted(started),
        ..
    }) = store.get(seq)?
    else {
        bail!("record {seq} should be run {run}'s run_started event");
    };
    let trials = store.trials(run)?.into_iter().map(|(_, t)| t).collect();
    Ok((started, trials))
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

fn trial_event(
    started: &RunStarted,
    p: &Proposal,
    reply: &Reply,
    wall: Duration,
) -> TrialEvaluated {
    let (score, attempts, successes, failure) = match reply {
        Reply::Score {
            score,
            attempts,
            successes,
        } => (Some(*score), *attempts, *successes, None),
        Reply::Failed(why) => (None, 0, 0, Some(why.chars().take(1000).collect())),
    };
    TrialEvaluated {
        run: started.run,
        iteration: p.iteration,
        phase: p.phase,
        params: started.space.to_physical(&p.unit),
        unit_params: p.unit.clone(),
        score,
        attempts,
        successes,
        wall_time_us: wall.as_micros() as u64,
        failure,
    }
}

fn progress(started: &RunStarted, done: u32) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(
        Some(u64::from(started.budget.total())),
        ProgressDrawTarget::stderr(),
    );
    let style = ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(format!("run {} {}", started.run, started.object));
    bar.set_position(u64::from(done));
    bar
}

fn status(opt: &Optimizer, started: &RunStarted) -> String {
    let it = opt.next_iteration();
    let phase = if it >= started.budget.total() {
        Phase::Final
    } else {
        opt.phase_of(it)
    };
    format!(
        "{} · best predicted {}",
        phase.name(),
        num(opt.best_predicted(), 2)
    )
}

fn finish(
    store: &Store,
    started: &RunStarted,
    opt: &mut Optimizer,
    as_json: bool,
) -> anyhow::Result<ExitCode> {
    let rec = opt.recommendation()?;
    let finished = RunFinished {
        run: started.run,
        object: started.object.clone(),
        best_params: started.space.to_physical(&rec.unit),
        best_unit_params: rec.unit.clone(),
        predicted: rec.predicted,
        final_scores: opt.final_scores(),
        termination: Termination::Completed,
    };
    store.append(&Event::RunFinished(finished.clone()))?;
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
