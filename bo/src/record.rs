//! The events a run leaves in the log: one per trial, one at its end.
//!
//! Used by [`crate::run::Run`], so every driver records runs the same way.

use std::time::Duration;

use engram_events::{Evaluation, RunFinished, RunStarted, Termination, TrialEvaluated};

use crate::{BoError, Optimizer, Proposal};

/// Longest failure reason kept in a trial event, in characters.
pub const FAILURE_CHARS_MAX: usize = 1000;

/// The trial event of one evaluated proposal (failure reasons cut to
/// [`FAILURE_CHARS_MAX`] characters).
pub fn trial_event(
    started: &RunStarted,
    p: &Proposal,
    evaluation: &Evaluation,
    wall: Duration,
) -> TrialEvaluated {
    let (score, attempts, successes, failure) = match evaluation {
        Evaluation::Score {
            score,
            attempts,
            successes,
        } => (Some(*score), *attempts, *successes, None),
        Evaluation::Failed(why) => (
            None,
            0,
            0,
            Some(why.chars().take(FAILURE_CHARS_MAX).collect()),
        ),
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
        wall_time_us: u64::try_from(wall.as_micros()).unwrap_or(u64::MAX),
        failure,
    }
}

/// The end of a finished run: the recommendation and its final scores.
pub fn run_finished(started: &RunStarted, opt: &mut Optimizer) -> Result<RunFinished, BoError> {
    let rec = opt.recommendation()?;
    Ok(RunFinished {
        run: started.run,
        object: started.object.clone(),
        best_params: started.space.to_physical(&rec.unit),
        best_unit_params: rec.unit.clone(),
        predicted: rec.predicted,
        final_scores: opt.final_scores(),
        termination: Termination::Completed,
    })
}
