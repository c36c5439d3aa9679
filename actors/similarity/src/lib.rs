//! The similarity actor: registers objects in the semantic memory and names the most
//! similar known object.
//!
//! Clouds come as messages ([`Observe`]) or through shared memory on
//! `engram/vision/cloud`, from a camera or an external vision process. A cloud from the
//! bus is checked where it lies (length, limits, finite coordinates), prepared straight
//! from shared memory, registered (`ObjectObserved` + `EmbeddingComputed`, through the
//! memory actor), compared with every other known object, and answered on
//! `engram/similarity/nearest`. A bad cloud is refused with a logged reason and an
//! answer saying why; the actor keeps running.
#![deny(missing_docs)]

use std::ops::Range;

use actix::prelude::*;
use engram_actor_kit::{Forward, Ports};
use engram_bus::payload::CloudHeader;
use engram_bus::{BusError, NearestAnswer, Text, Topic};
use engram_events::{Event, ObjectSource};
use engram_memory_actor::{Append, MemoryActor, Read};
use engram_store::SemanticMemory;

use engram_similarity::cloud;

pub mod cloud_check;
pub mod registration;
pub use cloud_check::{check, CloudLimits, CloudRejected};
use engram_similarity::compare::{with_size, Comparer, Descriptor, CLOUD_POINTS};
pub use registration::{Decision, SimilarityError};

/// Most clouds from the bus registered per minute (a flood is refused, by name).
pub const BUS_REGISTRATIONS_PER_MINUTE: usize = 120;

/// The similarity actor.
pub struct SimilarityActor {
    comparer: Comparer,
    /// Registrations of clouds from the bus, rate-limited.
    bus_limit: registration::RateLimit,
    memory: Addr<MemoryActor>,
    // Dropped in this order: the clouds' thread, the publisher, its node.
    ports: Option<Ports<NearestAnswer>>,
}

impl Actor for SimilarityActor {
    type Context = Context<Self>;
}

/// Register `object` with this cloud (raw or prepared) unless the semantic memory
/// already holds the same cloud for it. Answers with the events' seqs (`None`: known).
#[derive(Debug, Message)]
#[rtype(result = "Result<Option<Range<u64>>, SimilarityError>")]
pub struct Observe {
    /// The object's name.
    pub object: String,
    /// Its cloud.
    pub cloud: Vec<[f32; 3]>,
    /// Its size in metres (`cloud::size` of the cloud in metres), `None` if unknown.
    pub size_m: Option<f32>,
    /// Where it came from.
    pub source: ObjectSource,
}

/// The known object most similar to `object` (itself excluded), among `among` if given.
#[derive(Debug, Message)]
#[rtype(result = "Result<Option<(String, f32)>, SimilarityError>")]
pub struct Nearest {
    /// The object (must be in the semantic memory).
    pub object: String,
    /// Only these candidates, if given.
    pub among: Option<Vec<String>>,
    /// The most similar candidate, or (a negative control) the least similar.
    pub rank: Rank,
}

/// Which end of the similarity ranking a [`Nearest`] query wants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Rank {
    /// The most similar known object (the paper's transfer source).
    #[default]
    Nearest,
    /// The least similar one: a negative control for transfer experiments.
    Farthest,
}

/// A cloud taken from the bus, checked and prepared, or refused.
#[derive(Debug, Message)]
#[rtype(result = "()")]
pub enum FromBus {
    /// Accepted.
    Cloud {
        /// The sender's frame.
        frame: u64,
        /// The object's name.
        object: String,
        /// Points received.
        received: usize,
        /// The prepared cloud (normalised, resampled).
        prepared: Vec<[f32; 3]>,
        /// The cloud's size before normalisation, m.
        size_m: Option<f32>,
    },
    /// Refused.
    Refused {
        /// The sender's frame.
        frame: u64,
        /// The object's name, if readable.
        object: Option<String>,
        /// Why.
        reason: String,
    },
}

impl SimilarityActor {
    fn nearest_in(
        &self,
        semantic: &SemanticMemory,
        object: &str,
        among: Option<&[String]>,
        rank: Rank,
    ) -> Result<Option<(String, f32)>, SimilarityError> {
        nearest(&self.comparer, semantic, object, among, rank)
    }

    /// Answers `frame` with a refusal saying why.
    fn refuse(&self, frame: u64, object: &str, reason: &str) {
        self.answer(NearestAnswer {
            frame,
            status: NearestAnswer::REJECTED,
            distance: f32::NAN,
            object: Text::new(object),
            reason: Text::new(reason),
            ..NearestAnswer::default()
        });
    }

    fn answer(&self, a: NearestAnswer) {
        if let Some(ports) = &self.ports {
            if let Err(e) = ports.publisher.send(a) {
                tracing::warn!("publishing the answer to frame {}: {e}", a.frame);
            }
        }
    }
}

/// The descriptor of a semantic entry: its stored embedding when this comparer's model
/// made one, else described afresh from its cloud.
fn describe(comparer: &Comparer, semantic: &SemanticMemory, name: &str) -> Option<Descriptor> {
    let e = semantic.object(name)?;
    if let Some(stored) = e.embeddings.get(comparer.model_id()) {
        return Some(Descriptor::Vector(stored.vector.clone()));
    }
    if e.cloud.len() < cloud::CLOUD_POINTS_MIN {
        return None;
    }
    comparer.describe(&e.cloud).ok()
}

/// The known object most (or, for a negative control, least) similar to `object`, among
/// `among` if given: shape distance by `comparer`, plus the size term of
/// [`with_size`] where both sizes are known. Pure: the semantic memory in, a name out.
pub fn nearest(
    comparer: &Comparer,
    semantic: &SemanticMemory,
    object: &str,
    among: Option<&[String]>,
    rank: Rank,
) -> Result<Option<(String, f32)>, SimilarityError> {
    let mine = describe(comparer, semantic, object)
        .ok_or_else(|| SimilarityError::NoCloud(object.to_string()))?;
    let size = |name: &str| semantic.object(name).and_then(|e| e.size_m);
    let mut best: Option<(String, f32)> = None;
    for name in semantic.objects().keys() {
        if name == object || among.is_some_and(|a| !a.contains(name)) {
            continue;
        }
        let Some(theirs) = describe(comparer, semantic, name) else {
            continue;
        };
        let d = with_size(comparer.distance(&mine, &theirs), size(object), size(name));
        let better = |bd: f32| match rank {
            Rank::Nearest => d < bd,
            Rank::Farthest => d > bd,
        };
        if best.as_ref().is_none_or(|(_, bd)| better(*bd)) {
            best = Some((name.clone(), d));
        }
    }
    Ok(best)
}

fn semantic(
    memory: &Addr<MemoryActor>,
) -> impl std::future::Future<Output = Result<SemanticMemory, SimilarityError>> {
    let read = memory.send(Read::new(|store| {
        store.with_memories(|m| m.semantic().clone())
    }));
    async move {
        match read.await {
            Ok(r) => Ok(r?),
            Err(_) => Err(SimilarityError::MemoryGone),
        }
    }
}

/// Appends `events` (a registration) unless the semantic memory already holds the same
/// cloud for the object, or refuses a name that the source may not take over.
async fn register(
    memory: Addr<MemoryActor>,
    object: String,
    events: Vec<Event>,
) -> Result<Option<Range<u64>>, SimilarityError> {
    let known = semantic(&memory).await?;
    if let Some((digest, source)) = registration::identity(&events) {
        if registration::decide(&known, &object, digest, source)? == Decision::Known {
            return Ok(None);
        }
    }
    match memory.send(Append(events)).await {
        Ok(r) => Ok(Some(r?.seqs)),
        Err(_) => Err(SimilarityError::MemoryGone),
    }
}

impl Handler<Observe> for SimilarityActor {
    type Result = ResponseFuture<Result<Option<Range<u64>>, SimilarityError>>;

    fn handle(&mut self, msg: Observe, _ctx: &mut Self::Context) -> Self::Result {
        let events = registration::events(
            &self.comparer,
            &msg.object,
            &msg.cloud,
            msg.size_m,
            msg.source,
        );
        let memory = self.memory.clone();
        Box::pin(async move { register(memory, msg.object, events?).await })
    }
}

impl Handler<Nearest> for SimilarityActor {
    type Result = ResponseActFuture<Self, Result<Option<(String, f32)>, SimilarityError>>;

    fn handle(&mut self, msg: Nearest, _ctx: &mut Self::Context) -> Self::Result {
        Box::pin(
            semantic(&self.memory)
                .into_actor(self)
                .map(move |s, act, _| {
                    act.nearest_in(&s?, &msg.object, msg.among.as_deref(), msg.rank)
                }),
        )
    }
}

impl Handler<FromBus> for SimilarityActor {
    type Result = ResponseActFuture<Self, ()>;

    fn handle(&mut self, msg: FromBus, _ctx: &mut Self::Context) -> Self::Result {
        let (frame, object, received, prepared, size_m) = match msg {
            FromBus::Refused {
                frame,
                object,
                reason,
            } => {
                tracing::warn!(
                    frame,
                    object = object.as_deref().unwrap_or("?"),
                    "refused a cloud from {}: {reason}",
                    Topic::VisionCloud.service()
                );
                self.refuse(frame, object.as_deref().unwrap_or(""), &reason);
                return Box::pin(actix::fut::ready(()));
            }
            FromBus::Cloud {
                frame,
                object,
                received,
                prepared,
                size_m,
            } => (frame, object, received, prepared, size_m),
        };
        if !self.bus_limit.admit(std::time::Instant::now()) {
            let reason = format!(
                "more than {BUS_REGISTRATIONS_PER_MINUTE} clouds a minute from the bus: refused"
            );
            tracing::warn!(frame, object = object.as_str(), "{reason}");
            self.refuse(frame, &object, &reason);
            return Box::pin(actix::fut::ready(()));
        }
        let source = ObjectSource::Vision {
            publisher: Topic::VisionCloud.service().to_string(),
        };
        let events = registration::events(&self.comparer, &object, &prepared, size_m, source);
        let memory = self.memory.clone();
        let name = object.clone();
        let work = async move {
            let seqs = register(memory.clone(), name, events?).await?;
            let s = semantic(&memory).await?;
            Ok::<_, SimilarityError>((seqs, s))
        };
        Box::pin(work.into_actor(self).map(move |res, act, _| {
            let answer = res.and_then(|(seqs, s)| {
                let nearest = act.nearest_in(&s, &object, None, Rank::Nearest)?;
                Ok((seqs, nearest))
            });
            match answer {
                Ok((seqs, nearest)) => {
                    let registered_seq = seqs.map_or(0, |r| r.end.saturating_sub(1));
                    let (near, d) = nearest.clone().unwrap_or((String::new(), f32::NAN));
                    tracing::info!(
                        frame,
                        object = object.as_str(),
                        points = received,
                        nearest = near.as_str(),
                        distance = d,
                        "registered a cloud from the bus"
                    );
                    act.answer(NearestAnswer {
                        frame,
                        registered_seq,
                        distance: d,
                        status: NearestAnswer::OK,
                        object: Text::new(&object),
                        nearest: Text::new(&near),
                        reason: Text::default(),
                    });
                }
                Err(reason) => {
                    tracing::warn!(
                        frame,
                        object = object.as_str(),
                        "could not register a cloud: {reason}"
                    );
                    act.refuse(frame, &object, &reason.to_string());
                }
            }
        }))
    }
}

/// Where the similarity actor listens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Listen {
    /// Messages only.
    Messages,
    /// Messages, and clouds on `engram/vision/cloud` within these limits.
    Bus(CloudLimits),
}

/// Starts the similarity actor on `arbiter`. Returns once its ports are up.
pub fn start(
    comparer: Comparer,
    memory: Addr<MemoryActor>,
    listen: Listen,
    arbiter: &ArbiterHandle,
) -> Result<Addr<SimilarityActor>, BusError> {
    engram_actor_kit::start_with_ports(
        arbiter,
        move |ctx: &mut Context<SimilarityActor>| {
            let Listen::Bus(limits) = listen else {
                return Ok(None);
            };
            let to_me = Forward::new(ctx.address(), "cloud");
            Ports::open::<engram_bus::Clouds>(
                "engram-similarity",
                Topic::SimilarityNearest,
                Topic::VisionCloud,
                move |header, points| to_me.send(from_bus(header, points, limits)),
            )
            .map(Some)
        },
        move |ports| SimilarityActor {
            comparer,
            bus_limit: registration::RateLimit::new(
                BUS_REGISTRATIONS_PER_MINUTE,
                std::time::Duration::from_secs(60),
            ),
            memory,
            ports: ports.flatten(),
        },
    )
}

/// A cloud from shared memory, checked where it lies and prepared straight from it (the
/// only copy is the resampled cloud), or refused with the reason.
fn from_bus(header: &CloudHeader, points: &[[f32; 3]], limits: CloudLimits) -> FromBus {
    let frame = header.frame;
    let refused = |reason: String| FromBus::Refused {
        frame,
        object: header.name().map(str::to_string),
        reason,
    };
    let object = match check(header, points, limits) {
        Ok(o) => o.to_string(),
        Err(e) => return refused(e.to_string()),
    };
    match cloud::prepare(points, CLOUD_POINTS, 0) {
        Ok(prepared) => FromBus::Cloud {
            frame,
            object,
            received: points.len(),
            prepared,
            // The bus carries clouds in metres.
            size_m: cloud::size(points),
        },
        Err(e) => refused(e.to_string()),
    }
}
