//! What every actor shell shares, written once.
//!
//! - [`start_with_ports`]: an actor whose iceoryx2 ports must be made on its own thread
//!   (they are not `Send`) is started on its arbiter, makes its ports there, and the
//!   caller learns whether they came up before using the actor.
//! - [`Forward`]: a bus subscription's callback that hands each sample to the actor's
//!   bounded mailbox with `try_send` — a full mailbox drops the sample with a warning
//!   (the log, not the bus, is the record), a stopped actor ends the subscription.
#![deny(missing_docs)]

use actix::dev::ToEnvelope;
use actix::prelude::*;
use engram_bus::port::{Receive, Subscribable};
use engram_bus::{Bus, BusError, Publisher, Subscription, Topic};

/// Starts `A` on `arbiter`: `ports` makes its bus ports on the actor's thread, `build`
/// makes the actor from them (`None` when they failed; the actor is then stopped at
/// once). Returns the address once the ports are up, or the error that stopped them.
pub fn start_with_ports<A, P>(
    arbiter: &ArbiterHandle,
    ports: impl FnOnce(&mut Context<A>) -> Result<P, BusError> + Send + 'static,
    build: impl FnOnce(Option<P>) -> A + Send + 'static,
) -> Result<Addr<A>, BusError>
where
    A: Actor<Context = Context<A>>,
{
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let addr = A::start_in_arbiter(arbiter, move |ctx| match ports(ctx) {
        Ok(p) => {
            let _ = ready_tx.send(Ok(()));
            build(Some(p))
        }
        Err(e) => {
            let _ = ready_tx.send(Err(e));
            ctx.stop();
            build(None)
        }
    });
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(addr),
        Ok(Err(e)) => Err(e),
        Err(_) => Err(BusError::Thread(std::any::type_name::<A>().into())),
    }
}

/// The ports of an actor that hears one topic and answers on another. Dropped in field
/// order: the subscription's thread first, then the publisher, then their node.
pub struct Ports<T: std::fmt::Debug + engram_bus::ZeroCopySend + Copy + 'static> {
    /// What the actor hears.
    pub subscription: Subscription,
    /// Where it answers.
    pub publisher: Publisher<T>,
    /// The node both belong to.
    pub bus: Bus,
}

impl<T: std::fmt::Debug + engram_bus::ZeroCopySend + Copy + 'static> Ports<T> {
    /// Joins the bus as `node`, publishes `T` on `answers`, and subscribes `handle` to
    /// the `P` samples of `hears` (in a thread of its own, as node `node-listen`).
    pub fn open<P: Subscribable>(
        node: &str,
        answers: Topic,
        hears: Topic,
        handle: impl FnMut(&<P::Port as Receive>::Header, &<P::Port as Receive>::Payload) -> bool
            + Send
            + 'static,
    ) -> Result<Ports<T>, BusError> {
        let bus = Bus::join(node)?;
        let publisher = bus.publisher::<T>(answers)?;
        let subscription = engram_bus::subscribe::<P>(&format!("{node}-listen"), hears, handle)?;
        Ok(Ports {
            subscription,
            publisher,
            bus,
        })
    }
}

/// Hands messages from a bus subscription's thread to an actor's bounded mailbox.
pub struct Forward<A: Actor> {
    addr: Addr<A>,
    what: &'static str,
}

impl<A: Actor> Forward<A> {
    /// Forwards to `addr`; `what` names the samples in warnings (e.g. "answer").
    pub fn new(addr: Addr<A>, what: &'static str) -> Forward<A> {
        Forward { addr, what }
    }

    /// Sends `m` without waiting. Returns whether the subscription should go on:
    /// `false` once the actor has stopped.
    pub fn send<M>(&self, m: M) -> bool
    where
        M: Message + Send + 'static,
        M::Result: Send,
        A: Handler<M>,
        A::Context: ToEnvelope<A, M>,
    {
        match self.addr.try_send(m) {
            Ok(()) => true,
            Err(SendError::Full(_)) => {
                tracing::warn!(
                    "{} mailbox full: {} dropped",
                    std::any::type_name::<A>(),
                    self.what
                );
                true
            }
            Err(SendError::Closed(_)) => false,
        }
    }
}

/// A duration in whole µs, saturating (timings reported by the actors).
pub fn micros(d: std::time::Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}
