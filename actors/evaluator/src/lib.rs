//! The evaluator actor: listens on `engram/trial/request`, has the robot grasp K times
//! with the requested parameters, and publishes the score on `engram/trial/result`.
//!
//! It can run in the process of `engram life` or alone (`engram actor evaluator`, e.g.
//! on the robot's own computer); the optimizer finds it through the bus either way.
//! A request that does not make sense (wrong dimension, values outside [0, 1], an
//! unreadable object name) is answered with a failed result naming the problem.

use std::time::Instant;

use actix::prelude::*;
use engram_actor_kit::Forward;
use engram_bus::payload::MAX_PARAMS;
use engram_bus::{Bus, BusError, Publisher, Subscription, Topic, TrialRequest, TrialResult};
use engram_events::ParamSpace;
use engram_robot_actor::{Evaluation, Grasp, Grasped, RobotActor};

/// The evaluator actor.
pub struct EvaluatorActor {
    robot: Addr<RobotActor>,
    space: ParamSpace,
    // Dropped in this order: the subscription thread, the publisher, its node.
    _requests: Option<Subscription>,
    results: Option<(Publisher<TrialResult>, Bus)>,
}

impl EvaluatorActor {
    fn publish(&self, result: TrialResult) {
        match &self.results {
            Some((p, _)) => {
                if let Err(e) = p.send(result) {
                    tracing::error!("publishing the result of trial {}: {e}", result.iteration);
                }
            }
            None => tracing::error!("no publisher for trial results"),
        }
    }
}

/// Most grasp attempts one request may ask for: a count from shared memory is capped
/// before anything is allocated for it.
pub const ATTEMPTS_MAX: u32 = 1000;

/// A request taken from the bus.
#[derive(Debug, Clone, Copy, Message)]
#[rtype(result = "()")]
pub struct Trial(pub TrialRequest);

/// Checks a request from shared memory; on success, the grasp job it asks for.
pub fn to_grasp(r: &TrialRequest, space: &ParamSpace) -> Result<Grasp, String> {
    let object = r
        .object
        .get()
        .filter(|s| !s.is_empty())
        .ok_or("the request's object name is empty or not UTF-8")?;
    let dim = r.dim as usize;
    if dim != space.params.len() || dim > MAX_PARAMS {
        return Err(format!(
            "the request has {dim} parameters; this evaluator's space has {}",
            space.params.len()
        ));
    }
    let unit = &r.unit_params[..dim];
    if let Some((i, u)) = unit
        .iter()
        .enumerate()
        .find(|(_, u)| !(u.is_finite() && (0.0..=1.0).contains(*u)))
    {
        return Err(format!(
            "parameter {} ({}) is {u}, outside [0, 1]",
            i, space.params[i].name
        ));
    }
    if r.attempts == 0 || r.attempts > ATTEMPTS_MAX {
        return Err(format!(
            "the request asks for {} attempts (1..={ATTEMPTS_MAX})",
            r.attempts
        ));
    }
    Ok(Grasp {
        object: object.to_string(),
        run: r.run,
        trial: r.iteration,
        unit_params: unit.to_vec(),
        params: space.to_physical(unit),
        attempts: r.attempts,
        seed: r.seed,
    })
}

fn failed(r: &TrialRequest, why: &str, wall_us: u64) -> TrialResult {
    TrialResult::answer(r, &Evaluation::failed(why), wall_us, 0)
}

impl Actor for EvaluatorActor {
    type Context = Context<Self>;
}

impl Handler<Trial> for EvaluatorActor {
    type Result = ResponseActFuture<Self, ()>;

    fn handle(&mut self, Trial(r): Trial, _ctx: &mut Self::Context) -> Self::Result {
        let t = Instant::now();
        let span = tracing::info_span!("trial", run = r.run, iteration = r.iteration);
        let grasp = match to_grasp(&r, &self.space) {
            Ok(g) => g,
            Err(why) => {
                tracing::warn!(parent: &span, "refused request: {why}");
                self.publish(failed(&r, &why, t.elapsed().as_micros() as u64));
                return Box::pin(actix::fut::ready(()));
            }
        };
        Box::pin(self.robot.send(grasp).into_actor(self).map(move |res, act, _| {
            let wall_us = micros(t.elapsed());
            let result = match res {
                Ok(Grasped {
                    evaluation,
                    robot_time,
                }) => TrialResult::answer(&r, &evaluation, wall_us, micros(robot_time)),
                Err(e) => failed(&r, &format!("the robot is gone: {e}"), wall_us),
            };
            tracing::debug!(parent: &span, score = result.score, status = result.status, "evaluated");
            act.publish(result);
        }))
    }
}

fn micros(d: std::time::Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

/// Starts an evaluator driving `robot` (see `engram_robot_actor::start`: as many robots
/// as trials are evaluated at once) on `arbiter`; `node_name` names the evaluator on
/// the bus. Returns once it is listening.
pub fn start(
    robot: Addr<RobotActor>,
    space: ParamSpace,
    node_name: &str,
    arbiter: &ArbiterHandle,
) -> Result<Addr<EvaluatorActor>, BusError> {
    let name = node_name.to_string();
    let addr = engram_actor_kit::start_with_ports(
        arbiter,
        move |ctx: &mut Context<EvaluatorActor>| {
            // The ports are made here, on the actor's thread.
            let bus = Bus::join(&name)?;
            let p = bus.publisher::<TrialResult>(Topic::TrialResult)?;
            let to_me = Forward::new(ctx.address(), "trial request");
            let sub = engram_bus::subscribe::<TrialRequest>(
                &format!("{name}-requests"),
                Topic::TrialRequest,
                move |_, r| to_me.send(Trial(*r)),
            )?;
            Ok((p, bus, sub))
        },
        move |ports| {
            let (requests, results) = match ports {
                Some((p, bus, sub)) => (Some(sub), Some((p, bus))),
                None => (None, None),
            };
            EvaluatorActor {
                robot,
                space,
                _requests: requests,
                results,
            }
        },
    )?;
    tracing::info!(
        "evaluator {node_name} is listening on {}",
        Topic::TrialRequest.service()
    );
    Ok(addr)
}
