//! Joining the bus, publishing, and subscriptions.
//!
//! iceoryx2's `ipc` ports are not `Send`: a [`Publisher`] stays on the thread that made
//! it (an actor makes its publishers when it starts), and every [`Subscription`] owns a
//! thread with its own node, subscriber and wake-up listener, and hands each sample to
//! a callback (an actor forwards it to its mailbox). One receive path serves every
//! topic: [`Receive`] says how a port yields a sample's header and payload, fixed-size
//! values and point-cloud slices alike.

use std::fmt::Debug;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use crate::error::BusError;
use crate::payload::{CloudHeader, Point};
use crate::topic::Topic;

type Ipc = ipc::Service;

/// How long a subscription sleeps between checks when nobody wakes it (a publisher
/// that does not notify, such as a minimal external process, is seen this late).
pub const POLL: Duration = Duration::from_millis(20);

/// This thread's presence on the bus: an iceoryx2 node.
pub struct Bus {
    node: Node<Ipc>,
}

impl Debug for Bus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bus")
            .field("node", self.node.name())
            .finish()
    }
}

fn port_error<E: Debug>(
    port: &'static str,
    service: impl AsRef<str>,
) -> impl FnOnce(E) -> BusError {
    let service = service.as_ref().to_string();
    move |e| BusError::Port {
        port,
        service,
        why: format!("{e:?}"),
    }
}

fn service_error<E: Debug>(service: impl AsRef<str>) -> impl FnOnce(E) -> BusError {
    let service = service.as_ref().to_string();
    move |e| BusError::Service {
        service,
        why: format!("{e:?}"),
    }
}

fn service_name(name: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(name).map_err(service_error(name))
}

impl Bus {
    /// Joins the bus as the node `name` (e.g. `"engram-memory"`). Resources left behind
    /// by dead processes are removed first ([`crate::cleanup`]).
    pub fn join(name: &str) -> Result<Bus, BusError> {
        crate::cleanup::once();
        let node_name = NodeName::new(name).map_err(|e| BusError::Node(format!("{e:?}")))?;
        let node = NodeBuilder::new()
            .config(crate::domain::config())
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| BusError::Node(format!("{e:?}")))?;
        Ok(Bus { node })
    }

    fn wake(
        &self,
        topic: Topic,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, BusError> {
        let name = topic.wake_service();
        self.node
            .service_builder(&service_name(&name)?)
            .event()
            .open_or_create()
            .map_err(service_error(name))
    }

    fn notifier(&self, topic: Topic) -> Result<Notifier<Ipc>, BusError> {
        self.wake(topic)?
            .notifier_builder()
            .create()
            .map_err(port_error("notifier", topic.wake_service()))
    }

    fn listener(&self, topic: Topic) -> Result<Listener<Ipc>, BusError> {
        self.wake(topic)?
            .listener_builder()
            .create()
            .map_err(port_error("listener", topic.wake_service()))
    }

    fn fixed_service<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: Topic,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>, BusError>
    {
        self.node
            .service_builder(&service_name(topic.service())?)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(topic.buffer())
            .open_or_create()
            .map_err(service_error(topic.service()))
    }

    fn cloud_service(
        &self,
        topic: Topic,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [Point], CloudHeader>,
        BusError,
    > {
        self.node
            .service_builder(&service_name(topic.service())?)
            .publish_subscribe::<[Point]>()
            .user_header::<CloudHeader>()
            .open_or_create()
            .map_err(service_error(topic.service()))
    }

    /// A publisher of fixed-size samples on `topic`.
    pub fn publisher<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: Topic,
    ) -> Result<Publisher<T>, BusError> {
        let port = self
            .fixed_service::<T>(topic)?
            .publisher_builder()
            .create()
            .map_err(port_error("publisher", topic.service()))?;
        Ok(Publisher {
            port,
            notifier: self.notifier(topic)?,
            topic,
        })
    }

    /// A publisher of point clouds on `engram/vision/cloud`, sized for `max_points`
    /// at first and growing (power of two) when a bigger cloud comes.
    pub fn cloud_publisher(&self, max_points: usize) -> Result<CloudPublisher, BusError> {
        let topic = Topic::VisionCloud;
        let port = self
            .cloud_service(topic)?
            .publisher_builder()
            .initial_max_slice_len(max_points.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(port_error("publisher", topic.service()))?;
        Ok(CloudPublisher {
            port,
            notifier: self.notifier(topic)?,
        })
    }
}

/// A subscriber port of one topic, whatever its payload: how to take the next sample
/// and lend its header and payload, in place, to a reader.
pub trait Receive {
    /// The header.
    type Header: ?Sized;
    /// The payload as a reader sees it.
    type Payload: ?Sized;
    /// Takes the next sample, if any, and gives it to `read`.
    fn receive_with<R>(
        &self,
        read: impl FnOnce(&Self::Header, &Self::Payload) -> R,
    ) -> Result<Option<R>, String>;
}

type FixedSubscriber<T> = iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>;
type CloudSubscriber = iceoryx2::port::subscriber::Subscriber<Ipc, [Point], CloudHeader>;

impl<T: Debug + ZeroCopySend + Copy + 'static> Receive for FixedSubscriber<T> {
    type Header = ();
    type Payload = T;
    fn receive_with<R>(&self, read: impl FnOnce(&(), &T) -> R) -> Result<Option<R>, String> {
        match self.receive() {
            Ok(Some(sample)) => Ok(Some(read(&(), sample.payload()))),
            Ok(None) => Ok(None),
            Err(e) => Err(format!("{e:?}")),
        }
    }
}

impl Receive for CloudSubscriber {
    type Header = CloudHeader;
    type Payload = [[f32; 3]];
    fn receive_with<R>(
        &self,
        read: impl FnOnce(&CloudHeader, &[[f32; 3]]) -> R,
    ) -> Result<Option<R>, String> {
        match self.receive() {
            Ok(Some(sample)) => Ok(Some(read(
                sample.user_header(),
                as_triples(sample.payload()),
            ))),
            Ok(None) => Ok(None),
            Err(e) => Err(format!("{e:?}")),
        }
    }
}

/// The subscriber port of a topic's payload type (see [`Bus::inbox`]).
pub trait Subscribable: Send + 'static {
    /// The port.
    type Port: Receive;
    /// Makes the port on `bus`.
    fn port(bus: &Bus, topic: Topic) -> Result<Self::Port, BusError>;
}

impl<T: Debug + ZeroCopySend + Copy + Send + 'static> Subscribable for T {
    type Port = FixedSubscriber<T>;
    fn port(bus: &Bus, topic: Topic) -> Result<Self::Port, BusError> {
        bus.fixed_service::<T>(topic)?
            .subscriber_builder()
            .create()
            .map_err(port_error("subscriber", topic.service()))
    }
}

/// The payload type of `engram/vision/cloud`: a slice of [`Point`]s with a
/// [`CloudHeader`], read as coordinate triples.
#[derive(Debug, Clone, Copy)]
pub struct Clouds;

impl Subscribable for Clouds {
    type Port = CloudSubscriber;
    fn port(bus: &Bus, topic: Topic) -> Result<Self::Port, BusError> {
        bus.cloud_service(topic)?
            .subscriber_builder()
            .create()
            .map_err(port_error("subscriber", topic.service()))
    }
}

impl Bus {
    /// A blocking inbox of `P` samples on `topic` (`P` a fixed-size payload type, or
    /// [`Clouds`]), for code that is not an actor (command-line tools, tests,
    /// benchmarks).
    pub fn inbox<P: Subscribable>(&self, topic: Topic) -> Result<Inbox<P>, BusError> {
        Ok(Inbox {
            port: P::port(self, topic)?,
            listener: self.listener(topic)?,
            topic,
        })
    }
}

/// Receives samples of one topic, blocking with a timeout.
pub struct Inbox<P: Subscribable> {
    port: P::Port,
    listener: Listener<Ipc>,
    topic: Topic,
}

impl<P: Subscribable> Inbox<P> {
    /// Waits up to `timeout` for a sample and lends `read` its header and payload where
    /// they lie in shared memory; `None` when none came.
    pub fn next_with<R>(
        &self,
        timeout: Duration,
        read: impl FnOnce(&<P::Port as Receive>::Header, &<P::Port as Receive>::Payload) -> R,
    ) -> Result<Option<R>, BusError> {
        let deadline = std::time::Instant::now() + timeout;
        let mut read = Some(read);
        loop {
            let got = self
                .port
                .receive_with(|h, p| read.take().map(|f| f(h, p)))
                .map_err(|why| BusError::Io {
                    op: "receive",
                    service: self.topic.service().into(),
                    why,
                })?;
            if let Some(r) = got.flatten() {
                return Ok(Some(r));
            }
            let now = std::time::Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            if let Err(e) = self.listener.timed_wait(|_| {}, (deadline - now).min(POLL)) {
                return Err(BusError::Io {
                    op: "wait",
                    service: self.topic.wake_service(),
                    why: format!("{e:?}"),
                });
            }
        }
    }
}

impl<T: Debug + ZeroCopySend + Copy + Send + 'static> Inbox<T> {
    /// The next sample, waiting up to `timeout`; `None` when none came.
    pub fn next(&self, timeout: Duration) -> Result<Option<T>, BusError> {
        self.next_with(timeout, |_, v| *v)
    }
}

/// Sends fixed-size samples of `T` on one topic, and wakes its subscribers.
pub struct Publisher<T: Debug + ZeroCopySend + Copy + 'static> {
    port: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    topic: Topic,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Publisher<T> {
    /// Writes `value` into a loaned sample, sends it, and wakes the subscribers.
    /// Returns how many subscribers received it.
    pub fn send(&self, value: T) -> Result<usize, BusError> {
        let io = |op, e: &dyn Debug| BusError::Io {
            op,
            service: self.topic.service().into(),
            why: format!("{e:?}"),
        };
        let sample = self.port.loan_uninit().map_err(|e| io("loan", &e))?;
        let n = sample
            .write_payload(value)
            .send()
            .map_err(|e| io("send", &e))?;
        self.notifier.notify().map_err(|e| io("notify", &e))?;
        Ok(n)
    }
}

/// Sends point clouds, written once straight into shared memory.
pub struct CloudPublisher {
    port: iceoryx2::port::publisher::Publisher<Ipc, [Point], CloudHeader>,
    notifier: Notifier<Ipc>,
}

impl CloudPublisher {
    /// Loans room for `len` points, lets `fill` write them in place and return the
    /// header, and sends the cloud. Returns how many subscribers received it.
    pub fn send_with(
        &self,
        len: usize,
        fill: impl FnOnce(&mut [MaybeUninit<Point>]) -> CloudHeader,
    ) -> Result<usize, BusError> {
        let io = |op, e: &dyn Debug| BusError::Io {
            op,
            service: Topic::VisionCloud.service().into(),
            why: format!("{e:?}"),
        };
        let mut sample = self
            .port
            .loan_slice_uninit(len)
            .map_err(|e| io("loan", &e))?;
        let header = fill(sample.payload_mut());
        *sample.user_header_mut() = header;
        // SAFETY: `fill` is required to initialise every element; the callers in this
        // workspace write all `len` points (see `send`).
        let sample = unsafe { sample.assume_init() };
        let n = sample.send().map_err(|e| io("send", &e))?;
        self.notifier.notify().map_err(|e| io("notify", &e))?;
        Ok(n)
    }

    /// Sends `points` as the cloud of `name`, frame `frame`.
    pub fn send(&self, frame: u64, name: &str, points: &[[f32; 3]]) -> Result<usize, BusError> {
        self.send_with(points.len(), |slots| {
            for (slot, p) in slots.iter_mut().zip(points) {
                slot.write(Point {
                    x: p[0],
                    y: p[1],
                    z: p[2],
                });
            }
            CloudHeader::new(frame, points.len(), name)
        })
    }
}

/// A running subscription: a thread that waits on the bus and forwards to a mailbox.
/// Dropping it stops the thread.
pub struct Subscription {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    topic: Topic,
}

impl Debug for Subscription {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Subscription")
            .field("topic", &self.topic.service())
            .finish()
    }
}

impl Drop for Subscription {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn spawn_port_thread<S>(
    topic: Topic,
    node_name: String,
    setup: impl FnOnce(&Bus) -> Result<S, BusError> + Send + 'static,
    mut drain: impl FnMut(&S) -> bool + Send + 'static,
) -> Result<Subscription, BusError> {
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = mpsc::channel::<Result<(), BusError>>();
    let stop_in = stop.clone();
    let thread = std::thread::Builder::new()
        .name(format!("bus:{}", topic.service()))
        .spawn(move || {
            let ports = Bus::join(&node_name).and_then(|bus| {
                let listener = bus.listener(topic)?;
                let state = setup(&bus)?;
                Ok((bus, listener, state))
            });
            let (_bus, listener, state) = match ports {
                Ok(p) => {
                    let _ = ready_tx.send(Ok(()));
                    p
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            while !stop_in.load(Ordering::SeqCst) {
                if !drain(&state) {
                    break;
                }
                if let Err(e) = listener.timed_wait(|_| {}, POLL) {
                    tracing::warn!(topic = topic.service(), "waiting on the bus failed: {e:?}");
                    std::thread::sleep(POLL);
                }
            }
        })
        .map_err(|_| BusError::Thread(topic.service().into()))?;
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(Subscription {
            stop,
            thread: Some(thread),
            topic,
        }),
        Ok(Err(e)) => {
            let _ = thread.join();
            Err(e)
        }
        Err(_) => Err(BusError::Thread(topic.service().into())),
    }
}

/// Subscribes to `P` samples on `topic` (`P` a fixed-size payload type, or [`Clouds`]):
/// `handle` sees each sample's header and payload in place, in the subscription's
/// thread, and returns `false` to end the subscription (e.g. when the actor it feeds
/// has stopped). The subscription also ends when it is dropped.
pub fn subscribe<P: Subscribable>(
    node_name: &str,
    topic: Topic,
    mut handle: impl FnMut(&<P::Port as Receive>::Header, &<P::Port as Receive>::Payload) -> bool
        + Send
        + 'static,
) -> Result<Subscription, BusError> {
    spawn_port_thread(
        topic,
        node_name.to_string(),
        move |bus| P::port(bus, topic),
        move |sub: &P::Port| loop {
            match sub.receive_with(&mut handle) {
                Ok(Some(true)) => {}
                Ok(Some(false)) => return false,
                Ok(None) => return true,
                Err(e) => {
                    tracing::warn!(topic = topic.service(), "receive failed: {e}");
                    return true;
                }
            }
        },
    )
}

/// Views a slice of [`Point`]s as coordinate triples, without copying.
pub fn as_triples(points: &[Point]) -> &[[f32; 3]] {
    // SAFETY: `Point` is `#[repr(C)]` with three `f32` fields: size 12, alignment 4, no
    // padding, exactly the layout of `[f32; 3]`.
    unsafe { std::slice::from_raw_parts(points.as_ptr().cast::<[f32; 3]>(), points.len()) }
}
