//! The events a run leaves in the log: one per trial, one at its end.
//!
//! Shared by the optimizer actor and `engram optimize`, so both record runs the same way.

use std::time::Duration;

use engram_events::{RunFinished, RunStarted, Termination, TrialEvaluated};

use crate::bo::{BoError, Optimizer, Outcome, Proposal};

/// What an evaluation gave, as the log records it.
#[derive(Debug, Clone, PartialEq)]
pub enum Evaluated {
    /// A finite score.
    Score {
        /// The score.
        score: f64,
        /// Attempts made (0 if the black box does not say).
        attempts: u32,
        /// Successes among them.
        successes: u32,
    },
    /// No score, for this reason.
    Failed(String),
}

impl Evaluated {
    /// What the optimizer is told.
    pub fn outcome(&self) -> Outcome {
        match self {
            Evaluated::Score { score, .. } => Outcome::Score(*score),
            Evaluated::Failed(why) => Outcome::Failure(why.clone()),
        }
    }
}

/// The trial event of one evaluated proposal (failure reasons cut to 1000 characters).
pub fn trial_event(
    started: &RunStarted,
    p: &Proposal,
    evaluated: &Evaluated,
    wall: Duration,
) -> TrialEvaluated {
    let (score, attempts, successes, failure) = match evaluated {
        Evaluated::Score {
            score,
            attempts,
            successes,
        } => (Some(*score), *attempts, *successes, None),
        Evaluated::Failed(why) => (None, 0, 0, Some(why.chars().take(1000).collect())),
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
