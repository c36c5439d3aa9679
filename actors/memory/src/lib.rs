//! The memory actor: the only writer of the event log.
//!
//! Every other actor hands it events ([`Append`]); it appends them, flushes, and only
//! then answers and announces [`engram_bus::Committed`] on `engram/memory/committed`.
//! Reads of the episodic, procedural and semantic memories go through it too ([`Read`]),
//! so the store has one owner. Anyone who missed an announcement (the bus drops the
//! oldest samples of a slow subscriber) catches up with [`Read`] and
//! `Store::read_from(seq)`.
#![deny(missing_docs)]

use std::ops::Range;

use actix::prelude::*;
use engram_bus::{Bus, Committed, Publisher, Topic};
use engram_events::Event;
use engram_store::{Store, StoreError};

/// The memory actor.
pub struct MemoryActor {
    store: Store,
    announce: bool,
    // The publisher and the node it belongs to (dropped in this order).
    committed: Option<(Publisher<Committed>, Bus)>,
}

impl MemoryActor {
    /// An actor owning `store`. With `announce`, it publishes every commit on the bus.
    pub fn new(store: Store, announce: bool) -> MemoryActor {
        MemoryActor {
            store,
            announce,
            committed: None,
        }
    }
}

impl Actor for MemoryActor {
    type Context = Context<Self>;

    fn started(&mut self, _ctx: &mut Self::Context) {
        if !self.announce {
            return;
        }
        // The publisher is made here, on the actor's own thread (iceoryx2 ports stay on
        // the thread that made them).
        match Bus::join("engram-memory").and_then(|bus| {
            let p = bus.publisher::<Committed>(Topic::MemoryCommitted)?;
            Ok((p, bus))
        }) {
            Ok(p) => self.committed = Some(p),
            Err(e) => tracing::warn!("memory actor: commits will not be announced: {e}"),
        }
    }
}

/// Appends events atomically (one flush) and answers with their sequence numbers.
#[derive(Debug, Message)]
#[rtype(result = "Result<Appended, StoreError>")]
pub struct Append(pub Vec<Event>);

/// What an append did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Appended {
    /// The events' sequence numbers.
    pub seqs: Range<u64>,
    /// How long the store took to make them durable (encode, write, flush).
    pub durable: std::time::Duration,
}

impl Handler<Append> for MemoryActor {
    type Result = Result<Appended, StoreError>;

    fn handle(&mut self, msg: Append, _ctx: &mut Self::Context) -> Self::Result {
        let _span = tracing::trace_span!("append", events = msg.0.len()).entered();
        let t = std::time::Instant::now();
        let seqs = self.store.append_batch(&msg.0)?;
        let durable = t.elapsed();
        tracing::debug!(
            events = msg.0.len(),
            durable_us = durable.as_micros() as u64,
            "appended and flushed"
        );
        if let (Some((p, _)), Some(last)) = (&self.committed, msg.0.last()) {
            let c = Committed {
                first: seqs.start,
                last: seqs.end.saturating_sub(1),
                tag: u32::from(last.event_type().tag()),
                events: msg.0.len() as u32,
            };
            if let Err(e) = p.send(c) {
                tracing::warn!("announcing commit {}: {e}", c.last);
            }
        }
        Ok(Appended { seqs, durable })
    }
}

/// Runs a read-only query against the store (its memories, its records).
pub struct Read<R: Send + 'static>(Box<dyn FnOnce(&Store) -> R + Send>);

impl<R: Send + 'static> Read<R> {
    /// A query.
    pub fn new(f: impl FnOnce(&Store) -> R + Send + 'static) -> Read<R> {
        Read(Box::new(f))
    }
}

impl<R: Send + 'static> Message for Read<R> {
    type Result = R;
}

impl<R: Send + 'static> Handler<Read<R>> for MemoryActor {
    type Result = MessageResult<Read<R>>;

    fn handle(&mut self, msg: Read<R>, _ctx: &mut Self::Context) -> Self::Result {
        MessageResult((msg.0)(&self.store))
    }
}

/// Starts the memory actor on `arbiter` (give it one of its own: flushes block).
pub fn start(store: Store, announce: bool, arbiter: &ArbiterHandle) -> Addr<MemoryActor> {
    MemoryActor::start_in_arbiter(arbiter, move |_| MemoryActor::new(store, announce))
}
