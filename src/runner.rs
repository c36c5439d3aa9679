//! Driving one BO run to its end: ask, evaluate, record, tell — shared by
//! `engram optimize` (an external black box, in this process). `engram life` drives its
//! runs through the actors instead; both record runs with `engram_optimizer::record`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use anyhow::{bail, Context};
use engram_events::{Event, Phase, RunFinished, RunId, RunStarted, TrialEvaluated};
use engram_optimizer::bo::{Optimizer, Proposal};
use engram_store::{Record, Store};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::table::num;
use engram_optimizer::record::{run_finished, trial_event, Evaluated};
use engram_robot::Reply;

/// Evaluates a batch of proposals: one reply and its wall time per proposal, in order.
pub type Evaluate<'a> = dyn FnMut(&[Proposal]) -> Vec<(Reply, Duration)> + 'a;

/// How a run's loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Every trial of the budget was told.
    Finished,
    /// Ctrl-C: stopped after the current trial.
    Interrupted,
    /// This many trials in a row failed.
    TooManyFailures(u32),
}

/// The process-wide Ctrl-C flag (the handler can only be installed once).
pub fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        // Failing to install (another handler exists) leaves Ctrl-C at its default.
        let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
        flag
    })
    .clone()
}

/// What the log records of a black box's reply.
pub fn evaluated(reply: Reply) -> Evaluated {
    match reply {
        Reply::Score {
            score,
            attempts,
            successes,
        } => Evaluated::Score {
            score,
            attempts,
            successes,
        },
        Reply::Failed(why) => Evaluated::Failed(why),
    }
}

/// A progress bar for one run, on stderr (hidden when stderr is not a terminal).
pub fn progress(started: &RunStarted, done: u32) -> ProgressBar {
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

/// Asks batches of `parallel` proposals, evaluates them with `evaluate`, appends each
/// trial (flushed) before telling it, until the budget is spent, Ctrl-C, or
/// `max_failures` consecutive failures.
#[allow(clippy::too_many_arguments)]
pub fn drive(
    store: &Store,
    started: &RunStarted,
    opt: &mut Optimizer,
    parallel: usize,
    max_failures: u32,
    stop: &AtomicBool,
    bar: &ProgressBar,
    evaluate: &mut Evaluate,
) -> anyhow::Result<Ending> {
    let mut consecutive_failures = 0u32;
    loop {
        if opt.is_finished() {
            return Ok(Ending::Finished);
        }
        if stop.load(Ordering::SeqCst) {
            return Ok(Ending::Interrupted);
        }
        let batch = opt.ask_batch(parallel.max(1))?;
        if batch.is_empty() {
            return Ok(Ending::Finished);
        }
        let results = evaluate(&batch);
        for (proposal, (reply, wall)) in batch.iter().zip(results) {
            let e = evaluated(reply);
            store.append(&Event::TrialEvaluated(trial_event(
                started, proposal, &e, wall,
            )))?;
            match &e {
                Evaluated::Score { .. } => consecutive_failures = 0,
                Evaluated::Failed(why) => {
                    consecutive_failures += 1;
                    bar.suspend(|| eprintln!("trial {} failed: {why}", proposal.iteration));
                }
            }
            opt.tell(proposal.iteration, &e.outcome())?;
            bar.inc(1);
        }
        bar.set_message(status(opt, started));
        if consecutive_failures >= max_failures {
            return Ok(Ending::TooManyFailures(consecutive_failures));
        }
    }
}

/// Records the end of a finished run: the recommendation and its final scores.
pub fn finish(
    store: &Store,
    started: &RunStarted,
    opt: &mut Optimizer,
) -> anyhow::Result<RunFinished> {
    let finished = run_finished(started, opt)?;
    store.append(&Event::RunFinished(finished.clone()))?;
    Ok(finished)
}

/// The `RunStarted` and trials of an unfinished run, from the log.
pub fn load_run(store: &Store, run: RunId) -> anyhow::Result<(RunStarted, Vec<TrialEvaluated>)> {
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
