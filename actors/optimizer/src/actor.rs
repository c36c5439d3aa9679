//! The optimizer actor: drives one BO run at a time over the bus.
//!
//! It asks the engine for a point, publishes it on `engram/trial/request`, and waits
//! for the evaluator's answer on `engram/trial/result`. Each answer becomes a
//! `TrialEvaluated` event that the memory actor appends and flushes; only then is the
//! engine told, so the log is always at least as far as the engine. A run that no
//! evaluator answers within the trial timeout records a failed trial and goes on.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use actix::prelude::*;
use engram_bus::{Bus, BusError, Publisher, Subscription, Text, Topic, TrialRequest, TrialResult};
use engram_events::{Event, RunFinished, RunStarted, TrialEvaluated};
use engram_memory::{Append, MemoryActor};
use tokio::sync::oneshot;

use crate::bo::{BoConfig, BoError, ConfigError, Optimizer, Proposal};
use crate::record::{run_finished, trial_event, Evaluated};

/// Why a run could not be driven.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The engine refused (a model failure it could not recover from).
    #[error("optimizer: {0}")]
    Bo(#[from] BoError),
    /// The run's settings do not make a valid configuration.
    #[error("run configuration: {0}")]
    Config(#[from] ConfigError),
    /// The log refused an append.
    #[error("memory: {0}")]
    Memory(String),
    /// The bus failed.
    #[error("bus: {0}")]
    Bus(#[from] BusError),
    /// Another run is being driven.
    #[error("run {0} is still being driven")]
    Busy(u64),
    /// The actor stopped before the run ended.
    #[error("the optimizer actor stopped")]
    Gone,
}

/// How a run's drive ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunEnding {
    /// The budget is spent; the `RunFinished` event is in the log.
    Finished(RunFinished),
    /// The stop flag was raised: stopped after the current trial.
    Interrupted,
    /// This many trials in a row failed.
    TooManyFailures(u32),
}

/// Where the time of a run's trials went.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Timing {
    /// Per trial: the robot's own work, µs.
    pub robot_us: Vec<u64>,
    /// Per trial: the engine's work (ask + tell), µs.
    pub model_us: Vec<u64>,
    /// Per trial: everything else — bus hops, the evaluator, the append and flush, µs.
    pub overhead_us: Vec<u64>,
    /// Per trial: of the overhead, the store's write and flush that make the trial
    /// durable, µs.
    pub durable_us: Vec<u64>,
}

/// The end of a run's drive.
#[derive(Debug, Clone, PartialEq)]
pub struct RunReport {
    /// How it ended.
    pub ending: RunEnding,
    /// Where the time went.
    pub timing: Timing,
}

/// Called after every told trial with (trials told, status line).
pub type Progress = Box<dyn Fn(u32, &str) + Send>;

/// Drive a run to its end. `trials` are the run's trials already in the log (a
/// resumed run); `attempts` is what each evaluation asks the robot for.
#[derive(Message)]
#[rtype(result = "Result<RunReport, RunError>")]
pub struct Drive {
    /// The run.
    pub started: RunStarted,
    /// Its trials so far.
    pub trials: Vec<TrialEvaluated>,
    /// Grasp attempts per evaluation.
    pub attempts: u32,
    /// Progress callback.
    pub progress: Progress,
    /// The span the run's trials are traced under (the caller's `run` span).
    pub span: tracing::Span,
}

/// The evaluator's answer, as taken from the bus.
#[derive(Debug, Clone, Copy, Message)]
#[rtype(result = "()")]
pub struct Answer(pub TrialResult);

struct Pending {
    proposal: Proposal,
    sent: Instant,
    model_us: u64,
}

struct Driving {
    started: RunStarted,
    opt: Optimizer,
    attempts: u32,
    progress: Progress,
    span: tracing::Span,
    pending: Option<Pending>,
    failures_in_a_row: u32,
    timing: Timing,
    reply: oneshot::Sender<Result<RunReport, RunError>>,
}

/// Settings of the optimizer actor.
#[derive(Debug, Clone)]
pub struct OptimizerSettings {
    /// How long to wait for an evaluator's answer before the trial counts as failed.
    pub trial_timeout: Duration,
    /// Consecutive failed trials that stop a run.
    pub max_failures: u32,
    /// Raised to stop after the current trial (Ctrl-C).
    pub stop: Arc<AtomicBool>,
}

/// The optimizer actor.
pub struct OptimizerActor {
    /// This actor's identity in its requests (random per process).
    me: u64,
    memory: Addr<MemoryActor>,
    settings: OptimizerSettings,
    run: Option<Driving>,
    // Dropped in this order: the answers' thread, the publisher, its node.
    _answers: Option<Subscription>,
    requests: Option<(Publisher<TrialRequest>, Bus)>,
}

impl Actor for OptimizerActor {
    type Context = Context<Self>;
}

fn phase_number(p: &Proposal) -> u32 {
    TrialRequest::PHASE_NAMES
        .iter()
        .position(|n| *n == p.phase.name())
        .unwrap_or(0) as u32
}

impl OptimizerActor {
    fn end(&mut self, result: Result<RunEnding, RunError>) {
        if let Some(d) = self.run.take() {
            let report = result.map(|ending| RunReport {
                ending,
                timing: d.timing,
            });
            let _ = d.reply.send(report);
        }
    }

    /// Asks for the next point and publishes it, or ends the run.
    fn next(&mut self, ctx: &mut Context<Self>) {
        let Some(d) = self.run.as_mut() else { return };
        if d.opt.is_finished() {
            return self.finish(ctx);
        }
        if self.settings.stop.load(Ordering::SeqCst) {
            return self.end(Ok(RunEnding::Interrupted));
        }
        if d.failures_in_a_row >= self.settings.max_failures {
            let n = d.failures_in_a_row;
            return self.end(Ok(RunEnding::TooManyFailures(n)));
        }
        let t = Instant::now();
        let proposal = match d.opt.ask() {
            Ok(Some(p)) => p,
            Ok(None) => return self.finish(ctx),
            Err(e) => return self.end(Err(e.into())),
        };
        let model_us = t.elapsed().as_micros() as u64;
        let mut request = TrialRequest {
            request: self.me,
            run: d.started.run,
            seed: engram_rng::Rng::derive(d.started.seed, u64::from(proposal.iteration)).next_u64(),
            iteration: proposal.iteration,
            phase: phase_number(&proposal),
            attempts: d.attempts,
            dim: proposal.unit.len() as u32,
            object: Text::new(&d.started.object),
            ..TrialRequest::default()
        };
        for (slot, u) in request.unit_params.iter_mut().zip(&proposal.unit) {
            *slot = *u;
        }
        let iteration = proposal.iteration;
        d.pending = Some(Pending {
            proposal,
            sent: Instant::now(),
            model_us,
        });
        let sent = match &self.requests {
            Some((p, _)) => p.send(request),
            None => return self.end(Err(RunError::Gone)),
        };
        match sent {
            Ok(0) => tracing::debug!(iteration, "no evaluator is listening yet"),
            Ok(_) => {}
            Err(e) => return self.end(Err(e.into())),
        }
        let run = request.run;
        ctx.run_later(self.settings.trial_timeout, move |act, ctx| {
            let timed_out = act.run.as_ref().is_some_and(|d| {
                d.started.run == run
                    && d.pending
                        .as_ref()
                        .is_some_and(|p| p.proposal.iteration == iteration)
            });
            if timed_out {
                let why = format!(
                    "no evaluator answered within {:?} (is one running? `engram actor evaluator`)",
                    act.settings.trial_timeout
                );
                tracing::warn!(run, iteration, "{why}");
                act.record(ctx, Evaluated::Failed(why), 0);
            }
        });
    }

    /// Appends the pending trial's event, then tells the engine and goes on.
    fn record(&mut self, ctx: &mut Context<Self>, evaluated: Evaluated, robot_us: u64) {
        let Some(d) = self.run.as_mut() else { return };
        let Some(pending) = d.pending.take() else {
            return;
        };
        let wall = pending.sent.elapsed();
        let event = trial_event(&d.started, &pending.proposal, &evaluated, wall);
        let t_append = Instant::now();
        let fut = self
            .memory
            .send(Append(vec![Event::TrialEvaluated(event)]))
            .into_actor(self)
            .map(move |res, act, ctx| {
                let append_us = t_append.elapsed().as_micros() as u64;
                let Some(d) = act.run.as_mut() else { return };
                match &res {
                    Ok(Ok(done)) => d.timing.durable_us.push(done.durable.as_micros() as u64),
                    Ok(Err(e)) => return act.end(Err(RunError::Memory(e.to_string()))),
                    Err(_) => {
                        return act.end(Err(RunError::Memory("the memory actor is gone".into())))
                    }
                }
                let trial_span = tracing::info_span!(
                    parent: &d.span,
                    "trial",
                    iteration = pending.proposal.iteration,
                    phase = pending.proposal.phase.name()
                );
                let _trial = trial_span.enter();
                let t_tell = Instant::now();
                if let Err(e) = d.opt.tell(pending.proposal.iteration, &evaluated.outcome()) {
                    return act.end(Err(e.into()));
                }
                let model_us = pending.model_us + t_tell.elapsed().as_micros() as u64;
                let wall_us = wall.as_micros() as u64;
                d.timing.robot_us.push(robot_us);
                d.timing.model_us.push(model_us);
                tracing::debug!(
                    iteration = pending.proposal.iteration,
                    wall_us,
                    robot_us,
                    append_us,
                    model_us,
                    "trial told"
                );
                d.timing
                    .overhead_us
                    .push(wall_us.saturating_sub(robot_us) + append_us);
                match &evaluated {
                    Evaluated::Score { .. } => d.failures_in_a_row = 0,
                    Evaluated::Failed(_) => d.failures_in_a_row += 1,
                }
                let status = format!(
                    "{} · best predicted {}",
                    d.opt
                        .phase_of(
                            d.opt
                                .next_iteration()
                                .min(d.started.budget.total().saturating_sub(1))
                        )
                        .name(),
                    d.opt
                        .best_predicted()
                        .map_or("-".to_string(), |v| format!("{v:.2}"))
                );
                (d.progress)(d.opt.observations().len() as u32, &status);
                drop(_trial);
                act.next(ctx);
            });
        ctx.wait(fut);
    }

    fn finish(&mut self, ctx: &mut Context<Self>) {
        let Some(d) = self.run.as_mut() else { return };
        let finished = match run_finished(&d.started, &mut d.opt) {
            Ok(f) => f,
            Err(e) => return self.end(Err(e.into())),
        };
        let fut = self
            .memory
            .send(Append(vec![Event::RunFinished(finished.clone())]))
            .into_actor(self)
            .map(move |res, act, _| match res {
                Ok(Ok(_)) => act.end(Ok(RunEnding::Finished(finished))),
                Ok(Err(e)) => act.end(Err(RunError::Memory(e.to_string()))),
                Err(_) => act.end(Err(RunError::Memory("the memory actor is gone".into()))),
            });
        ctx.wait(fut);
    }
}

impl Handler<Drive> for OptimizerActor {
    type Result = ResponseFuture<Result<RunReport, RunError>>;

    fn handle(&mut self, msg: Drive, ctx: &mut Self::Context) -> Self::Result {
        if let Some(d) = &self.run {
            let busy = d.started.run;
            return Box::pin(async move { Err(RunError::Busy(busy)) });
        }
        let opt = match BoConfig::from_run_started(&msg.started)
            .map_err(RunError::from)
            .and_then(|c| Optimizer::resume(c, &msg.trials).map_err(RunError::from))
        {
            Ok(o) => o,
            Err(e) => return Box::pin(async move { Err(e) }),
        };
        let (tx, rx) = oneshot::channel();
        tracing::info!(
            run = msg.started.run,
            object = msg.started.object.as_str(),
            resumed_at = opt.next_iteration(),
            "driving run"
        );
        self.run = Some(Driving {
            started: msg.started,
            opt,
            attempts: msg.attempts,
            progress: msg.progress,
            span: msg.span,
            pending: None,
            failures_in_a_row: 0,
            timing: Timing::default(),
            reply: tx,
        });
        self.next(ctx);
        Box::pin(async move { rx.await.unwrap_or(Err(RunError::Gone)) })
    }
}

impl Handler<Answer> for OptimizerActor {
    type Result = ();

    fn handle(&mut self, Answer(r): Answer, ctx: &mut Self::Context) {
        let expected = self.run.as_ref().and_then(|d| {
            d.pending
                .as_ref()
                .map(|p| (d.started.run, p.proposal.iteration))
        });
        if r.request != self.me || expected != Some((r.run, r.iteration)) {
            tracing::debug!(
                run = r.run,
                iteration = r.iteration,
                "ignoring an answer nobody waits for"
            );
            return;
        }
        let evaluated = if r.status == TrialResult::OK && r.score.is_finite() {
            Evaluated::Score {
                score: r.score,
                attempts: r.attempts,
                successes: r.successes,
            }
        } else if r.status == TrialResult::OK {
            Evaluated::Failed(format!(
                "the evaluator returned a non-finite score {}",
                r.score
            ))
        } else {
            Evaluated::Failed(
                r.failure
                    .get()
                    .unwrap_or("the evaluator's failure reason is not valid text")
                    .to_string(),
            )
        };
        self.record(ctx, evaluated, r.robot_us);
    }
}

/// A number unlikely to be shared with another requester on the bus: the process id,
/// the time, and a counter.
fn requester_id() -> u64 {
    static COUNT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let n = COUNT.fetch_add(1, Ordering::Relaxed);
    engram_rng::Rng::derive(nanos ^ (u64::from(std::process::id()) << 32), n).next_u64()
}

/// Starts the optimizer actor on `arbiter` (one of its own: proposals take tens of ms), with its publisher of trial
/// requests and its subscription to trial results. Returns once both are up.
pub fn start(
    memory: Addr<MemoryActor>,
    settings: OptimizerSettings,
    arbiter: &ArbiterHandle,
) -> Result<Addr<OptimizerActor>, BusError> {
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let addr = OptimizerActor::start_in_arbiter(arbiter, move |ctx| {
        let ports = Bus::join("engram-optimizer").and_then(|bus| {
            let p = bus.publisher::<TrialRequest>(Topic::TrialRequest)?;
            let sub = engram_bus::subscribe(
                "engram-optimizer-answers",
                Topic::TrialResult,
                ctx.address().recipient(),
                |r: &TrialResult| Some(Answer(*r)),
            )?;
            Ok((p, bus, sub))
        });
        let (answers, requests) = match ports {
            Ok((p, bus, sub)) => {
                let _ = ready_tx.send(Ok(()));
                (Some(sub), Some((p, bus)))
            }
            Err(e) => {
                let _ = ready_tx.send(Err(e));
                ctx.stop();
                (None, None)
            }
        };
        OptimizerActor {
            me: requester_id(),
            memory,
            settings,
            run: None,
            _answers: answers,
            requests,
        }
    });
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(addr),
        Ok(Err(e)) => Err(e),
        Err(_) => Err(BusError::Thread(Topic::TrialResult.service().into())),
    }
}
