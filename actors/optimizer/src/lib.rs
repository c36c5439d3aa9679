//! The optimizer actor: drives one BO run at a time over the bus.
//!
//! A thin shell around [`engram_bo::run::Run`], the run state machine: each order it
//! hands out is published on `engram/trial/request` (up to the run's `parallel` at
//! once), each answer on `engram/trial/result` becomes a `TrialEvaluated` event that the
//! memory actor appends and flushes, and only then is the engine told — so the log is
//! always at least as far as the engine. An order that no evaluator answers within
//! the trial timeout is a failed trial; the run goes on.
#![deny(missing_docs)]

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use actix::prelude::*;
use engram_actor_kit::{micros, Forward, Ports};
use engram_bo::run::{Ending, Limits, Next, Order, Run, RunError, Status};
use engram_bus::{BusError, Text, Topic, TrialRequest, TrialResult};
use engram_events::{Evaluation, Event, RunStarted, TrialEvaluated};
use engram_memory_actor::{Append, MemoryActor};
use engram_store::StoreError;
use tokio::sync::oneshot;

/// Why a run could not be driven.
#[derive(Debug, thiserror::Error)]
pub enum DriveError {
    /// The run state machine refused (engine, configuration, replay).
    #[error(transparent)]
    Run(#[from] RunError),
    /// The log refused an append.
    #[error("memory: {0}")]
    Memory(#[from] StoreError),
    /// The memory actor stopped.
    #[error("the memory actor stopped")]
    MemoryGone,
    /// The bus failed.
    #[error("bus: {0}")]
    Bus(#[from] BusError),
    /// The run's space has more parameters than a trial request carries.
    #[error("the run has {0} parameters; a trial on the bus carries at most {max}", max = engram_bus::payload::MAX_PARAMS)]
    TooManyParams(usize),
    /// Another run is being driven.
    #[error("run {0} is still being driven")]
    Busy(u64),
    /// The actor stopped before the run ended.
    #[error("the optimizer actor stopped")]
    Gone,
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
    pub ending: Ending,
    /// Where the time went.
    pub timing: Timing,
}

/// Called after every committed trial with where the run stands.
pub type Progress = Box<dyn Fn(&Status) + Send>;

/// Drive a run to its end. `trials` are the run's trials already in the log (a
/// resumed run); `attempts` is what each evaluation asks the robot for.
#[derive(Message)]
#[rtype(result = "Result<RunReport, DriveError>")]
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

/// An order on the bus, waiting for its answer.
struct Out {
    sent: Instant,
    model_us: u64,
}

/// An answer whose event is on its way to the log.
struct Answered {
    wall_us: u64,
    robot_us: u64,
    model_us: u64,
}

struct Driving {
    run: Run,
    attempts: u32,
    progress: Progress,
    span: tracing::Span,
    out: BTreeMap<u32, Out>,
    answered: BTreeMap<u32, Answered>,
    timing: Timing,
    reply: oneshot::Sender<Result<RunReport, DriveError>>,
}

/// Longest trial timeout the actor arms (30 days): a longer one would overflow the
/// timer's clock arithmetic; the command line refuses it before anything is recorded.
pub const TRIAL_TIMEOUT_MAX: Duration = Duration::from_secs(30 * 24 * 3600);

/// Messages the actor's mailbox holds (answers arrive at most `parallel` at a time).
pub const MAILBOX_CAPACITY: usize = 256;

/// Settings of the optimizer actor.
#[derive(Debug, Clone)]
pub struct OptimizerSettings {
    /// How long to wait for an evaluator's answer before the trial counts as failed.
    pub trial_timeout: Duration,
    /// Limits of every drive (consecutive failures).
    pub limits: Limits,
    /// Raised to stop after the trials that are out (Ctrl-C).
    pub stop: Arc<AtomicBool>,
}

/// The optimizer actor: drives one run at a time through [`Run`], the run state
/// machine every driver shares.
pub struct OptimizerActor {
    /// This actor's identity in its requests (random per process).
    me: u64,
    memory: Addr<MemoryActor>,
    settings: OptimizerSettings,
    driving: Option<Driving>,
    ports: Option<Ports<TrialRequest>>,
}

impl Actor for OptimizerActor {
    type Context = Context<Self>;
}

impl OptimizerActor {
    fn end(&mut self, result: Result<Ending, DriveError>) {
        if let Some(d) = self.driving.take() {
            let report = result.map(|ending| RunReport {
                ending,
                timing: d.timing,
            });
            let _ = d.reply.send(report);
        }
    }

    /// Hands out orders until the run must wait, finishes or stops.
    fn pump(&mut self, ctx: &mut Context<Self>) {
        loop {
            let Some(d) = self.driving.as_mut() else {
                return;
            };
            if self.settings.stop.load(Ordering::SeqCst) {
                d.run.interrupt();
            }
            let t = Instant::now();
            let next = d.run.next();
            let model_us = micros(t.elapsed());
            match next {
                Ok(Next::Evaluate(order)) => {
                    if let Err(e) = self.send(ctx, order, model_us) {
                        return self.end(Err(e));
                    }
                }
                Ok(Next::Wait) => return,
                Ok(Next::Finish(finished)) => return self.finish(ctx, finished),
                Ok(Next::Stop(stop)) => return self.end(Ok(Ending::Stopped(stop))),
                Err(e) => return self.end(Err(e.into())),
            }
        }
    }

    /// Publishes one order and arms its timeout.
    fn send(
        &mut self,
        ctx: &mut Context<Self>,
        order: Order,
        model_us: u64,
    ) -> Result<(), DriveError> {
        let d = self.driving.as_mut().ok_or(DriveError::Gone)?;
        let started = d.run.started();
        let mut request = TrialRequest {
            request: self.me,
            run: started.run,
            seed: order.heap_seed,
            iteration: order.proposal.iteration,
            phase: u32::from(order.proposal.phase.code()),
            attempts: d.attempts,
            dim: order.proposal.unit.len() as u32,
            object: Text::new(&started.object),
            ..TrialRequest::default()
        };
        for (slot, u) in request.unit_params.iter_mut().zip(&order.proposal.unit) {
            *slot = *u;
        }
        let (run, iteration) = (started.run, order.proposal.iteration);
        d.out.insert(
            iteration,
            Out {
                sent: Instant::now(),
                model_us,
            },
        );
        let publisher = &self.ports.as_ref().ok_or(DriveError::Gone)?.publisher;
        if publisher.send(request)? == 0 {
            tracing::debug!(iteration, "no evaluator is listening yet");
        }
        ctx.run_later(
            self.settings.trial_timeout.min(TRIAL_TIMEOUT_MAX),
            move |act, ctx| {
                let waiting = act
                    .driving
                    .as_ref()
                    .is_some_and(|d| d.run.started().run == run && d.out.contains_key(&iteration));
                if waiting {
                    let why = format!(
                    "no evaluator answered within {:?} (is one running? `engram actor evaluator`)",
                    act.settings.trial_timeout
                );
                    tracing::warn!(run, iteration, "{why}");
                    act.answered(ctx, iteration, Evaluation::Failed(why), 0);
                }
            },
        );
        Ok(())
    }

    /// Takes the evaluation of an order that is out; appends the trial events that are
    /// now ready (in iteration order), then commits them and goes on.
    fn answered(
        &mut self,
        ctx: &mut Context<Self>,
        iteration: u32,
        evaluation: Evaluation,
        robot_us: u64,
    ) {
        let Some(d) = self.driving.as_mut() else {
            return;
        };
        let Some(out) = d.out.remove(&iteration) else {
            return;
        };
        let wall = out.sent.elapsed();
        d.answered.insert(
            iteration,
            Answered {
                wall_us: micros(wall),
                robot_us,
                model_us: out.model_us,
            },
        );
        let ready = match d.run.result(iteration, evaluation, wall) {
            Ok(ready) => ready,
            Err(e) => return self.end(Err(e.into())),
        };
        if ready.is_empty() {
            return;
        }
        let t_append = Instant::now();
        let events = ready.iter().cloned().map(Event::TrialEvaluated).collect();
        let fut = self
            .memory
            .send(Append(events))
            .into_actor(self)
            .map(move |res, act, ctx| {
                let append_us = micros(t_append.elapsed());
                let durable_us = match res {
                    Ok(Ok(done)) => micros(done.durable),
                    Ok(Err(e)) => return act.end(Err(e.into())),
                    Err(_) => return act.end(Err(DriveError::MemoryGone)),
                };
                if let Err(e) = act.commit(&ready, append_us, durable_us) {
                    return act.end(Err(e));
                }
                act.pump(ctx);
            });
        ctx.wait(fut);
    }

    /// Tells the engine the durable trial events and records where their time went.
    fn commit(
        &mut self,
        events: &[TrialEvaluated],
        append_us: u64,
        durable_us: u64,
    ) -> Result<(), DriveError> {
        let d = self.driving.as_mut().ok_or(DriveError::Gone)?;
        for event in events {
            let _trial = tracing::info_span!(
                parent: &d.span,
                "trial",
                iteration = event.iteration,
                phase = event.phase.name()
            )
            .entered();
            let t_tell = Instant::now();
            d.run.commit(event)?;
            let a = d.answered.remove(&event.iteration).unwrap_or(Answered {
                wall_us: 0,
                robot_us: 0,
                model_us: 0,
            });
            let model_us = a.model_us + micros(t_tell.elapsed());
            tracing::debug!(
                iteration = event.iteration,
                wall_us = a.wall_us,
                robot_us = a.robot_us,
                append_us,
                model_us,
                "trial told"
            );
            d.timing.robot_us.push(a.robot_us);
            d.timing.model_us.push(model_us);
            d.timing
                .overhead_us
                .push(a.wall_us.saturating_sub(a.robot_us) + append_us);
            d.timing.durable_us.push(durable_us);
            (d.progress)(&d.run.status());
        }
        Ok(())
    }

    fn finish(&mut self, ctx: &mut Context<Self>, finished: engram_events::RunFinished) {
        let fut = self
            .memory
            .send(Append(vec![Event::RunFinished(finished.clone())]))
            .into_actor(self)
            .map(move |res, act, _| match res {
                Ok(Ok(_)) => act.end(Ok(Ending::Finished(finished))),
                Ok(Err(e)) => act.end(Err(e.into())),
                Err(_) => act.end(Err(DriveError::MemoryGone)),
            });
        ctx.wait(fut);
    }
}

impl Handler<Drive> for OptimizerActor {
    type Result = ResponseFuture<Result<RunReport, DriveError>>;

    fn handle(&mut self, msg: Drive, ctx: &mut Self::Context) -> Self::Result {
        if let Some(d) = &self.driving {
            let busy = d.run.started().run;
            return Box::pin(async move { Err(DriveError::Busy(busy)) });
        }
        let dim = msg.started.space.dim();
        if dim > engram_bus::payload::MAX_PARAMS {
            return Box::pin(async move { Err(DriveError::TooManyParams(dim)) });
        }
        let run = match Run::resume(msg.started, &msg.trials, self.settings.limits) {
            Ok(r) => r,
            Err(e) => return Box::pin(async move { Err(e.into()) }),
        };
        let (tx, rx) = oneshot::channel();
        tracing::info!(
            run = run.started().run,
            object = run.started().object.as_str(),
            resumed_at = run.status().told,
            "driving run"
        );
        self.driving = Some(Driving {
            run,
            attempts: msg.attempts,
            progress: msg.progress,
            span: msg.span,
            out: BTreeMap::new(),
            answered: BTreeMap::new(),
            timing: Timing::default(),
            reply: tx,
        });
        self.pump(ctx);
        Box::pin(async move { rx.await.unwrap_or(Err(DriveError::Gone)) })
    }
}

impl Handler<Answer> for OptimizerActor {
    type Result = ();

    fn handle(&mut self, Answer(r): Answer, ctx: &mut Self::Context) {
        let ours = self.driving.as_ref().is_some_and(|d| {
            r.request == self.me && d.run.started().run == r.run && d.out.contains_key(&r.iteration)
        });
        if !ours {
            tracing::debug!(
                run = r.run,
                iteration = r.iteration,
                "ignoring an answer nobody waits for"
            );
            return;
        }
        self.answered(ctx, r.iteration, r.evaluation(), r.robot_us);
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
    let me = requester_id();
    engram_actor_kit::start_with_ports(
        arbiter,
        move |ctx: &mut Context<OptimizerActor>| {
            // Only answers to this actor's requests reach its mailbox (several optimizers
            // share a process and the bus): the mailbox is never filled by others' answers.
            ctx.set_mailbox_capacity(MAILBOX_CAPACITY);
            let to_me = Forward::new(ctx.address(), "answer");
            Ports::open::<TrialResult>(
                "engram-optimizer",
                Topic::TrialRequest,
                Topic::TrialResult,
                move |_, r| r.request != me || to_me.send(Answer(*r)),
            )
        },
        move |ports| OptimizerActor {
            me,
            memory,
            settings,
            driving: None,
            ports,
        },
    )
}
