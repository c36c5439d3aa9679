//! The state machine of one whole run: which trial to evaluate next, which results are
//! ready to be recorded, when the run is finished or must stop.
//!
//! Every driver steps through it the same way, whatever carries the trials (the
//! optimizer actor over the bus, for `engram life`, `engram optimize` and `engram demo`):
//!
//! 1. [`Run::next`] hands out an [`Order`] (a proposal, its physical parameters and the
//!    seed of the robot's side of the trial), says [`Next::Wait`] while results are
//!    outstanding, [`Next::Finish`] with the run's last event, or [`Next::Stop`].
//! 2. [`Run::result`] takes an evaluation for an order that is out, and returns the trial
//!    events that are now ready to be appended, always in iteration order (with
//!    `parallel` > 1, a later trial's result may arrive first and waits for the earlier).
//! 3. Once an event is durable, [`Run::commit`] tells the engine. So the log is always at
//!    least as far as the engine, and resuming is replaying the log
//!    ([`Run::resume`]) — no other code path.
//!
//! Proposals are asked in batches of up to `parallel`; the next batch is asked only when
//! the whole previous batch is committed, so a proposal is a pure function of the
//! configuration, its iteration and the trials committed before its batch, and a
//! resumed run makes the very proposals the uninterrupted one would have. A batch never
//! reaches from the infill phase into the final one: the recommendation is fixed with
//! every infill result known.
//!
//! ```
//! use engram_bo::run::{Limits, Next, Run};
//! use engram_events::{Budget, Direction, Evaluation, InfillKind, KernelKind, ParamSpace, ParamSpec, RunStarted};
//!
//! let space = ParamSpace { params: vec![ParamSpec { name: "x".into(), low: 0.0, high: 2.0, unit: String::new() }] };
//! let started = RunStarted {
//!     run: 0, object: "demo".into(), space, seed: 7, heap_seed: 8, arm: String::new(),
//!     budget: Budget { init: 4, infill: 3, final_evals: 2 }, beta: 0.7,
//!     infill: InfillKind::Eqi, kernel: KernelKind::Matern32, direction: Direction::Maximize,
//!     parallel: 1, transferred: vec![], prior: None, transferred_first: false, engine: None,
//! };
//! let mut run = Run::resume(started, &[], Limits::default())?;
//! let finished = loop {
//!     match run.next()? {
//!         Next::Evaluate(order) => {
//!             let score = -(order.params[0] - 1.2).powi(2);
//!             for event in run.result(order.proposal.iteration, Evaluation::score(score), Default::default())? {
//!                 // ... append `event` to the log, then:
//!                 run.commit(&event)?;
//!             }
//!         }
//!         Next::Finish(finished) => break finished,
//!         Next::Wait | Next::Stop(_) => unreachable!("sequential and never failing"),
//!     }
//! };
//! assert_eq!(finished.final_scores.len(), 2);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::{BTreeMap, VecDeque};
use std::fmt;
use std::time::Duration;

use engram_events::{
    Evaluation, Phase, RunFinished, RunId, RunStarted, TrialEvaluated, SCORE_ABS_MAX,
};

use crate::record::{run_finished, trial_event};
use crate::rng::{Purpose, Rng};
use crate::{BoConfig, BoError, ConfigError, Optimizer, Proposal};

/// Why a run cannot go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    /// The engine refused (a model failure it could not recover from, a bad replay).
    #[error("optimizer: {0}")]
    Bo(#[from] BoError),
    /// The run's `RunStarted` does not make a valid configuration.
    #[error("run configuration: {0}")]
    Config(#[from] ConfigError),
    /// A recorded trial belongs to another run.
    #[error("trial {iteration} of run {got} replayed into run {expected}")]
    ForeignTrial {
        /// This run.
        expected: RunId,
        /// The trial's run.
        got: RunId,
        /// The trial's iteration.
        iteration: u32,
    },
    /// A result for an iteration that has no order out (answered twice, or too late).
    #[error("trial {0} has no order out")]
    NotOut(u32),
    /// A recorded trial is not the proposal its batch makes again.
    #[error("recorded trial {0} is not the proposal its batch makes")]
    ReplayMismatch(u32),
    /// `commit` of an event that is not the next one released.
    #[error("commit of trial {got}, expected trial {expected}")]
    CommitOrder {
        /// The next trial to commit.
        expected: u32,
        /// The trial committed.
        got: u32,
    },
}

/// Limits of one drive of a run (not part of the run's record: a resumed run may use
/// others).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Consecutive failed trials that stop the run (it can be resumed).
    pub failures_in_a_row_max: u32,
}

impl Default for Limits {
    fn default() -> Limits {
        Limits {
            failures_in_a_row_max: 5,
        }
    }
}

/// One trial to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct Order {
    /// The proposal: iteration, phase, point in the unit cube.
    pub proposal: Proposal,
    /// The same point in the space's physical units (what a black box is sent).
    pub params: Vec<f64>,
    /// Seed of the robot's side of this trial (heap, camera noise): stream
    /// `iteration` of the run's heap seed, independent of every stream the engine uses.
    pub heap_seed: u64,
}

/// What the driver is to do next.
#[derive(Debug, Clone, PartialEq)]
pub enum Next {
    /// Have this trial evaluated, then report it with [`Run::result`].
    Evaluate(Order),
    /// Orders are out or events await their commit: report those first.
    Wait,
    /// The budget is spent: append this event and the run is finished.
    Finish(RunFinished),
    /// Stop driving (the run stays open and can be resumed).
    Stop(Stop),
}

/// Why a drive stopped before the run finished.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    /// [`Run::interrupt`] was called (Ctrl-C): stopped after the trials that were out.
    Interrupted,
    /// This many trials in a row failed.
    TooManyFailures(u32),
}

impl fmt::Display for Stop {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Stop::Interrupted => write!(f, "interrupted"),
            Stop::TooManyFailures(n) => write!(f, "{n} consecutive trials failed"),
        }
    }
}

/// How a drive of a run ended: the one ending type of every driver.
#[derive(Debug, Clone, PartialEq)]
pub enum Ending {
    /// The budget is spent; the `RunFinished` event is in the log.
    Finished(RunFinished),
    /// Stopped early; the log is consistent and the run can be resumed.
    Stopped(Stop),
}

/// Where a run stands, for progress displays.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// Trials committed.
    pub told: u32,
    /// Trials in the budget.
    pub total: u32,
    /// The phase of the next trial (the last one's once all are told).
    pub phase: Phase,
    /// The best predicted score of the latest model, if one was fitted this drive.
    pub best_predicted: Option<f64>,
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} · best predicted ", self.phase.name())?;
        match self.best_predicted {
            Some(v) => write!(f, "{v:.2}"),
            None => write!(f, "-"),
        }
    }
}

/// Where the batch holding iteration `it` starts: batches of `parallel` from 0, the final
/// phase starting one of its own.
fn batch_start(started: &RunStarted, it: u32) -> u32 {
    let q = started.parallel.max(1);
    let final_starts = started.budget.init + started.budget.infill;
    if it < final_starts {
        it / q * q
    } else {
        final_starts + (it - final_starts) / q * q
    }
}

/// One run as a state machine over orders, results and commits.
#[derive(Debug, Clone)]
pub struct Run {
    started: RunStarted,
    opt: Optimizer,
    limits: Limits,
    /// Asked from the engine, not yet handed out.
    batch: VecDeque<Proposal>,
    /// Handed out, no result yet.
    out: BTreeMap<u32, Proposal>,
    /// Results in, waiting for an earlier iteration's result.
    arrived: BTreeMap<u32, TrialEvaluated>,
    /// The next iteration to release for appending.
    next_release: u32,
    /// The next iteration to commit.
    next_commit: u32,
    failures_in_a_row: u32,
    interrupted: bool,
}

impl Run {
    /// The run of `started`, with `trials` (its trial events in log order) replayed: a
    /// new run when `trials` is empty, a resumed one otherwise.
    pub fn resume(
        started: RunStarted,
        trials: &[TrialEvaluated],
        limits: Limits,
    ) -> Result<Run, RunError> {
        if let Some(t) = trials.iter().find(|t| t.run != started.run) {
            return Err(RunError::ForeignTrial {
                expected: started.run,
                got: t.run,
                iteration: t.iteration,
            });
        }
        let config = BoConfig::from_run_started(&started)?;
        // A run stopped inside a batch resumes at the batch's start: the batch is asked
        // again (proposals are pure) and its recorded members are told, so every later
        // batch starts where it would have.
        let b = batch_start(&started, trials.len() as u32) as usize;
        let at_batch = Run::at(
            started.clone(),
            Optimizer::resume(config.clone(), &trials[..b.min(trials.len())])?,
            limits,
        );
        match at_batch.and_then(|mut run| run.retell(&trials[b.min(trials.len())..]).map(|()| run))
        {
            Ok(run) => Ok(run),
            // A log written with other batch boundaries (an older Engram): replay it all.
            Err(RunError::ReplayMismatch(_)) => {
                Run::at(started, Optimizer::resume(config, trials)?, limits)
            }
            Err(e) => Err(e),
        }
    }

    fn at(started: RunStarted, opt: Optimizer, limits: Limits) -> Result<Run, RunError> {
        let told = opt.next_iteration();
        Ok(Run {
            started,
            opt,
            limits,
            batch: VecDeque::new(),
            out: BTreeMap::new(),
            arrived: BTreeMap::new(),
            next_release: told,
            next_commit: told,
            // Each drive gets the whole allowance: resuming is how a user retries.
            failures_in_a_row: 0,
            interrupted: false,
        })
    }

    /// Asks the current batch again and tells it `trials`, its recorded members.
    fn retell(&mut self, trials: &[TrialEvaluated]) -> Result<(), RunError> {
        if trials.is_empty() {
            return Ok(());
        }
        self.ask_batch()?;
        for t in trials {
            match self.batch.pop_front() {
                Some(p) if p.iteration == t.iteration && p.unit == t.unit_params => {}
                _ => return Err(RunError::ReplayMismatch(t.iteration)),
            }
            self.opt.tell(t.iteration, &t.evaluation())?;
            self.next_release += 1;
            self.next_commit += 1;
        }
        Ok(())
    }

    /// The run's first event.
    pub fn started(&self) -> &RunStarted {
        &self.started
    }

    /// The engine (read-only: every change goes through the state machine).
    pub fn optimizer(&self) -> &Optimizer {
        &self.opt
    }

    /// Stop after the trials that are out (Ctrl-C).
    pub fn interrupt(&mut self) {
        self.interrupted = true;
        self.batch.clear();
    }

    /// Iterations handed out with no result yet, in order.
    pub fn out(&self) -> impl Iterator<Item = u32> + '_ {
        self.out.keys().copied()
    }

    /// Where the run stands.
    pub fn status(&self) -> Status {
        let total = self.started.budget.total();
        let told = self.next_commit;
        Status {
            told,
            total,
            phase: self.opt.phase_of(told.min(total.saturating_sub(1))),
            best_predicted: self.opt.best_predicted(),
        }
    }

    fn settled(&self) -> bool {
        self.out.is_empty() && self.arrived.is_empty() && self.next_release == self.next_commit
    }

    /// The driver's next step.
    #[allow(clippy::should_implement_trait)] // fallible, and not an iterator: a step
    pub fn next(&mut self) -> Result<Next, RunError> {
        if let Some(p) = self.batch.pop_front() {
            return Ok(Next::Evaluate(self.order(p)));
        }
        if !self.settled() {
            return Ok(Next::Wait);
        }
        if self.opt.is_finished() {
            return Ok(Next::Finish(run_finished(&self.started, &mut self.opt)?));
        }
        if self.interrupted {
            return Ok(Next::Stop(Stop::Interrupted));
        }
        if self.failures_in_a_row >= self.limits.failures_in_a_row_max {
            return Ok(Next::Stop(Stop::TooManyFailures(self.failures_in_a_row)));
        }
        self.ask_batch()?;
        match self.batch.pop_front() {
            Some(p) => Ok(Next::Evaluate(self.order(p))),
            // Unreachable while the engine keeps its contract (not finished ⇒ can ask);
            // say so rather than spin.
            None => Ok(Next::Finish(run_finished(&self.started, &mut self.opt)?)),
        }
    }

    fn ask_batch(&mut self) -> Result<(), RunError> {
        let q = self.started.parallel.max(1) as usize;
        let final_starts = self.started.budget.init + self.started.budget.infill;
        while self.batch.len() < q {
            let it = self.opt.next_iteration();
            // Never ask a final point while infill results are unknown.
            if it == final_starts && !self.batch.is_empty() {
                break;
            }
            match self.opt.ask()? {
                Some(p) => self.batch.push_back(p),
                None => break,
            }
        }
        Ok(())
    }

    fn order(&mut self, proposal: Proposal) -> Order {
        let heap_seed = Rng::stream(
            self.started.heap_seed,
            Purpose::Heap,
            u64::from(proposal.iteration),
        )
        .next_u64();
        let params = self.started.space.to_physical(&proposal.unit);
        self.out.insert(proposal.iteration, proposal.clone());
        Order {
            proposal,
            params,
            heap_seed,
        }
    }

    /// The evaluation of order `iteration`, which took `wall`. Returns the trial events
    /// now ready to append, in iteration order (empty while an earlier order is out).
    pub fn result(
        &mut self,
        iteration: u32,
        evaluation: Evaluation,
        wall: Duration,
    ) -> Result<Vec<TrialEvaluated>, RunError> {
        let proposal = self
            .out
            .remove(&iteration)
            .ok_or(RunError::NotOut(iteration))?;
        let evaluation = match evaluation {
            Evaluation::Score { score, .. } if !score.is_finite() => {
                Evaluation::Failed(format!("the black box reported a non-finite score {score}"))
            }
            Evaluation::Score { score, .. } if score.abs() > SCORE_ABS_MAX => Evaluation::Failed(
                format!("the black box reported the score {score:e}, beyond ±{SCORE_ABS_MAX:e}"),
            ),
            Evaluation::Score {
                attempts,
                successes,
                ..
            } if successes > attempts => Evaluation::Failed(format!(
                "the black box reported {successes} successes of {attempts} attempts"
            )),
            e => e,
        };
        let event = trial_event(&self.started, &proposal, &evaluation, wall);
        self.arrived.insert(iteration, event);
        let mut ready = Vec::new();
        while let Some(event) = self.arrived.remove(&self.next_release) {
            ready.push(event);
            self.next_release += 1;
        }
        Ok(ready)
    }

    /// Tells the engine a trial event that is now durable in the log.
    pub fn commit(&mut self, event: &TrialEvaluated) -> Result<(), RunError> {
        if event.iteration != self.next_commit || self.next_commit >= self.next_release {
            return Err(RunError::CommitOrder {
                expected: self.next_commit,
                got: event.iteration,
            });
        }
        let evaluation = event.evaluation();
        self.opt.tell(event.iteration, &evaluation)?;
        self.next_commit += 1;
        // Commits never overtake releases, releases never overtake what was asked.
        assert!(self.next_commit <= self.next_release);
        assert!(self.next_release <= self.opt.next_iteration());
        match evaluation {
            Evaluation::Score { .. } => self.failures_in_a_row = 0,
            Evaluation::Failed(_) => self.failures_in_a_row += 1,
        }
        Ok(())
    }
}
