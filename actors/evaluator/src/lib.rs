//! The evaluator actor: listens on `engram/trial/request`, has the robot grasp K times
//! with the requested parameters, and publishes the score on `engram/trial/result`.
//!
//! It can run in the process of `engram life` or alone (`engram actor evaluator`, e.g.
//! on the robot's own computer); the optimizer finds it through the bus either way.
//! A request that does not make sense (wrong dimension, values outside [0, 1], an
//! unreadable object name) is answered with a failed result naming the problem.
#![deny(missing_docs)]

use std::time::Instant;

use actix::prelude::*;
use engram_actor_kit::{micros, Forward, Ports};
use engram_bus::payload::MAX_PARAMS;
use engram_bus::{BusError, Topic, TrialRequest, TrialResult};
use engram_events::ParamSpace;
use engram_robot_actor::{Evaluation, Grasp, Grasped, RobotActor};

/// The evaluator actor.
pub struct EvaluatorActor {
    robot: Addr<RobotActor>,
    space: ParamSpace,
    // Dropped in this order: the subscription thread, the publisher, its node.
    ports: Option<Ports<TrialResult>>,
}

impl EvaluatorActor {
    fn publish(&self, result: TrialResult) {
        match &self.ports {
            Some(ports) => {
                if let Err(e) = ports.publisher.send(result) {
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

/// Why a trial request from the bus was refused (answered as a failed trial).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestRefused {
    /// The object's name is unusable.
    #[error("the request's object name is empty or not UTF-8")]
    BadObject,
    /// The request is in another space.
    #[error("the request has {got} parameters; this evaluator's space has {expected}")]
    WrongDimension {
        /// Parameters in the request.
        got: usize,
        /// Parameters of this evaluator's space.
        expected: usize,
    },
    /// A parameter is outside the unit cube.
    #[error("parameter {index} ({name}) is {value}, outside [0, 1]")]
    OutOfRange {
        /// Its position.
        index: usize,
        /// Its name.
        name: String,
        /// Its value.
        value: f64,
    },
    /// The attempt count is 0 or beyond [`ATTEMPTS_MAX`].
    #[error("the request asks for {0} attempts (1..={ATTEMPTS_MAX})")]
    Attempts(u32),
}

/// Checks a request from shared memory; on success, the grasp job it asks for.
pub fn to_grasp(r: &TrialRequest, space: &ParamSpace) -> Result<Grasp, RequestRefused> {
    let object = r
        .object
        .get()
        .filter(|s| !s.is_empty())
        .ok_or(RequestRefused::BadObject)?;
    let dim = r.dim as usize;
    if dim != space.params.len() || dim > MAX_PARAMS {
        return Err(RequestRefused::WrongDimension {
            got: dim,
            expected: space.params.len(),
        });
    }
    let unit = &r.unit_params[..dim];
    if let Some((index, value)) = unit
        .iter()
        .enumerate()
        .find(|(_, u)| !(u.is_finite() && (0.0..=1.0).contains(*u)))
    {
        return Err(RequestRefused::OutOfRange {
            index,
            name: space.params[index].name.clone(),
            value: *value,
        });
    }
    if r.attempts == 0 || r.attempts > ATTEMPTS_MAX {
        return Err(RequestRefused::Attempts(r.attempts));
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
                self.publish(failed(&r, &why.to_string(), micros(t.elapsed())));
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
            // The ports are made here, on the actor's thread. Room in the mailbox for
            // every trial out at once from every optimizer of a busy host.
            ctx.set_mailbox_capacity(1024);
            let to_me = Forward::new(ctx.address(), "trial request");
            Ports::open::<TrialRequest>(
                &name,
                Topic::TrialResult,
                Topic::TrialRequest,
                move |_, r| to_me.send(Trial(*r)),
            )
        },
        move |ports| EvaluatorActor {
            robot,
            space,
            ports,
        },
    )?;
    tracing::info!(
        "evaluator {node_name} is listening on {}",
        Topic::TrialRequest.service()
    );
    Ok(addr)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(attempts: u32) -> TrialRequest {
        TrialRequest {
            dim: 2,
            attempts,
            object: engram_bus::Text::new("peg"),
            ..TrialRequest::default()
        }
    }

    fn space() -> ParamSpace {
        let p = |name: &str| engram_events::ParamSpec {
            name: name.into(),
            low: 0.0,
            high: 1.0,
            unit: String::new(),
        };
        ParamSpace {
            params: vec![p("a"), p("b")],
        }
    }

    #[test]
    fn a_huge_attempt_count_from_the_bus_is_refused_before_any_allocation() {
        // Regression: a TrialRequest with attempts near u32::MAX allocated them up
        // front and aborted `engram life` and `engram actor evaluator`.
        assert_eq!(
            to_grasp(&request(u32::MAX), &space()).err(),
            Some(RequestRefused::Attempts(u32::MAX))
        );
        assert_eq!(
            to_grasp(&request(0), &space()).err(),
            Some(RequestRefused::Attempts(0))
        );
        assert!(to_grasp(&request(15), &space()).is_ok());
    }

    #[test]
    fn requests_out_of_the_space_are_named() {
        let mut r = request(15);
        r.dim = 3;
        assert!(matches!(
            to_grasp(&r, &space()),
            Err(RequestRefused::WrongDimension {
                got: 3,
                expected: 2
            })
        ));
        let mut r = request(15);
        r.unit_params[1] = 1.5;
        assert!(matches!(
            to_grasp(&r, &space()),
            Err(RequestRefused::OutOfRange { index: 1, .. })
        ));
    }
}
