//! The one function that drives a run, and reading an open run back from the log.

use actix::Addr;
use engram_events::{RunId, RunStarted, SpaceDigest, TrialEvaluated};
use engram_optimizer_actor::{Drive, OptimizerActor, Progress, RunReport};
use engram_store::Store;

use crate::error::LifeError;

/// Drives the run of `started` (resumed after `trials`, its trials already in the log)
/// to its end or to a clean stop, through the optimizer actor `optimizer` (one of
/// [`crate::Actors::optimizers`]): every command that runs BO goes through here, so a trial
/// takes the same path whoever starts it.
pub async fn drive(
    optimizer: &Addr<OptimizerActor>,
    started: RunStarted,
    trials: Vec<TrialEvaluated>,
    attempts: u32,
    span: tracing::Span,
    progress: Progress,
) -> Result<RunReport, LifeError> {
    Ok(optimizer
        .send(Drive {
            started,
            trials,
            attempts,
            progress,
            span,
        })
        .await
        .map_err(|_| LifeError::ActorGone("optimizer"))??)
}

/// The `RunStarted` and trials of the unfinished run `run`, which must be on the
/// parameter space `space` when one is given.
pub fn load_run(
    store: &Store,
    run: RunId,
    space: Option<SpaceDigest>,
) -> Result<(RunStarted, Vec<TrialEvaluated>), LifeError> {
    let entry = store
        .with_memories(|m| m.episodic().run(run).cloned())?
        .ok_or(LifeError::NoSuchRun(run))?;
    if entry.finished_seq.is_some() {
        return Err(LifeError::AlreadyFinished(run));
    }
    let started = store.run_started(run)?.ok_or(LifeError::NoStart(run))?;
    if let Some(expected) = space {
        let got = started.space.digest();
        if got != expected {
            return Err(LifeError::ForeignSpace {
                run,
                object: started.object,
                got,
                expected,
            });
        }
    }
    let trials = store.trials(run)?.into_iter().map(|(_, t)| t).collect();
    Ok((started, trials))
}
