//! The actor system of one process, started and stopped as one.

use std::ops::Range;

use actix::prelude::*;
use engram_evaluator_actor::EvaluatorActor;
use engram_events::{Event, ParamSpace};
use engram_memory_actor::{Append, MemoryActor, Read};
use engram_optimizer_actor::{OptimizerActor, OptimizerSettings};
use engram_robot_actor::{Backend, Robots};
use engram_similarity::compare::Comparer;
use engram_similarity_actor::{Listen, SimilarityActor};
use engram_store::{Store, StoreError};

use crate::error::LifeError;

/// The in-process evaluator: its robots' backend, how many robots (trials evaluated at
/// once), and the space its requests must be in.
#[derive(Debug, Clone)]
pub struct LocalEvaluator {
    /// Where grasps are carried out.
    pub backend: Backend,
    /// Robots, each with its own backend (e.g. its own child process).
    pub robots: usize,
    /// The parameter space requests are checked against.
    pub space: ParamSpace,
}

/// Which actors a process runs besides memory and optimizer.
pub struct SystemConfig {
    /// The log; the memory actor becomes its single writer.
    pub store: Store,
    /// The similarity actor's comparer and where it listens (`None`: no similarity
    /// actor, e.g. `engram optimize`).
    pub similarity: Option<(Comparer, Listen)>,
    /// An evaluator in this process (`None`: one runs elsewhere on the bus).
    pub evaluator: Option<LocalEvaluator>,
    /// The optimizer actors' settings.
    pub optimizer: OptimizerSettings,
    /// Optimizer actors, each driving one run at a time (at least one): how many runs
    /// a life drives at once.
    pub optimizers: usize,
}

/// The actors of one process, each on its own thread, and how to stop them.
pub struct Actors {
    /// The log's single writer.
    pub memory: Addr<MemoryActor>,
    /// Registers parts and names the nearest known one, when there is one.
    pub similarity: Option<Addr<SimilarityActor>>,
    /// Drive runs over the bus, one run each at a time.
    pub optimizers: Vec<Addr<OptimizerActor>>,
    /// The in-process evaluator, when there is one.
    pub evaluator: Option<Addr<EvaluatorActor>>,
    robots: Option<Robots>,
    arbiters: Vec<Arbiter>,
}

impl Actors {
    /// Starts the actors `config` asks for, each on an arbiter of its own. Must be
    /// called inside an actix system.
    pub fn start(config: SystemConfig) -> Result<Actors, LifeError> {
        let n_optimizers = config.optimizers.max(1);
        // memory, similarity, evaluator, then one per optimizer (proposals take ms).
        let arbiters: Vec<Arbiter> = (0..3 + n_optimizers).map(|_| Arbiter::new()).collect();
        let memory = engram_memory_actor::start(config.store, true, &arbiters[0].handle());
        let similarity = match config.similarity {
            Some((comparer, listen)) => Some(
                engram_similarity_actor::start(
                    comparer,
                    memory.clone(),
                    listen,
                    &arbiters[1].handle(),
                )
                .map_err(|source| LifeError::Start {
                    actor: "similarity",
                    source,
                })?,
            ),
            None => None,
        };
        let optimizers = (0..n_optimizers)
            .map(|i| {
                engram_optimizer_actor::start(
                    memory.clone(),
                    config.optimizer.clone(),
                    &arbiters[3 + i].handle(),
                )
                .map_err(|source| LifeError::Start {
                    actor: "optimizer",
                    source,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let (evaluator, robots) = match config.evaluator {
            Some(e) => {
                let robots = engram_robot_actor::start(e.backend, e.robots);
                let evaluator = engram_evaluator_actor::start(
                    robots.addr.clone(),
                    e.space,
                    "engram-evaluator",
                    &arbiters[2].handle(),
                )
                .map_err(|source| LifeError::Start {
                    actor: "evaluator",
                    source,
                })?;
                (Some(evaluator), Some(robots))
            }
            None => (None, None),
        };
        Ok(Actors {
            memory,
            similarity,
            optimizers,
            evaluator,
            robots,
            arbiters,
        })
    }

    /// The first optimizer actor (the one a single run uses).
    pub fn optimizer(&self) -> &Addr<OptimizerActor> {
        &self.optimizers[0]
    }

    /// Runs a read-only query on the store through the memory actor.
    pub async fn read<T: Send + 'static>(
        &self,
        f: impl FnOnce(&Store) -> Result<T, StoreError> + Send + 'static,
    ) -> Result<T, LifeError> {
        Ok(self
            .memory
            .send(Read::new(f))
            .await
            .map_err(|_| LifeError::ActorGone("memory"))??)
    }

    /// Appends events through the memory actor; returns their seqs.
    pub async fn append(&self, events: Vec<Event>) -> Result<Range<u64>, LifeError> {
        Ok(self
            .memory
            .send(Append(events))
            .await
            .map_err(|_| LifeError::ActorGone("memory"))??
            .seqs)
    }

    /// Stops every actor and waits for their threads (ports are released, the store
    /// is closed, the robots' child processes have ended). Run it in the actix system
    /// that started them (`system.block_on(actors.stop())`).
    pub async fn stop(self) {
        let Actors {
            memory,
            similarity,
            optimizers,
            evaluator,
            robots,
            arbiters,
        } = self;
        drop((memory, similarity, optimizers, evaluator));
        for a in &arbiters {
            a.stop();
        }
        for a in arbiters {
            let _ = a.join();
        }
        if let Some(robots) = robots {
            if !robots.stop(engram_robot_actor::STOP_TIMEOUT).await {
                tracing::warn!("a robot did not stop in time");
            }
        }
    }
}
