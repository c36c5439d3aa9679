//! The replicator: a cell's two directions of traffic with the fleet's stream.
//!
//! * **Publisher** — follows this cell's log and publishes each of its own records
//!   (never the fleet's) on the cell's subject, pipelined, each with its message id.
//!   Its position is derived from the stream itself (the last record on the cell's
//!   subject), so after any failure it resumes exactly where the stream stopped, and
//!   a record published twice is stored once (JetStream's de-duplication) or refused
//!   by the receivers (their ledgers).
//! * **Receiver** — reads the fleet's subjects through this cell's durable consumer,
//!   checks every message ([`crate::wire::incoming`]), appends the other cells' records
//!   to the log in one flush per batch ([`Store::append_replicated`]: each exactly once,
//!   in origin order, gap-checked), and only then acknowledges each message. A cell
//!   killed between the append and the ack gets them again and skips them as
//!   duplicates; a record that arrives before its predecessor (a redelivery overtaken
//!   by newer records) waits unacknowledged for its turn.
//!
//! Both run on one thread with its own small tokio runtime, apart from the actor
//! system; a server that is down is retried for ever, while the cell goes on learning
//! into its log.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use async_nats::jetstream::{self, consumer, stream};
use engram_store::{Replicated, ReplicatedAppend, Store, StoreError};
use futures_util::{FutureExt, StreamExt};

use crate::config::FleetConfig;
use crate::error::{nats, FleetError};
use crate::wire::{self, Incoming, PublishRefusal};

/// Records per publish pipeline and per received batch.
const BATCH: usize = 1000;
/// How long a failed connection or request waits before it is tried again.
const RETRY: Duration = Duration::from_millis(250);
/// How long a received message may stay unacknowledged before it is redelivered.
const ACK_WAIT: Duration = Duration::from_secs(5);
/// Deliveries after which a record whose predecessor never came (refused, or lost by
/// the stream) is accepted with a hole in its cell's chain, so one bad record cannot
/// stop a cell's receiving for good.
const HOLE_AFTER_DELIVERIES: i64 = 5;

/// Counters of a replicator, shared with whoever watches it.
#[derive(Debug, Default)]
pub struct Stats {
    published: AtomicU64,
    published_next: AtomicU64,
    published_caught_up: AtomicBool,
    received: AtomicU64,
    duplicates: AtomicU64,
    refused: AtomicU64,
    too_large: AtomicU64,
    gaps: AtomicU64,
    holes: AtomicU64,
    receiver_idle: AtomicBool,
    consumer_pending: AtomicU64,
    sync_checks: AtomicU64,
    connected: AtomicBool,
    last_error: Mutex<Option<String>>,
}

/// A copy of a replicator's counters at one moment.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StatsSnapshot {
    /// Own records the stream acknowledged in this session.
    pub published: u64,
    /// The first seq of this log the publisher has not yet dealt with.
    pub published_next: u64,
    /// The publisher had dealt with every record of the log when last checked.
    pub published_caught_up: bool,
    /// Other cells' records appended to the log.
    pub received: u64,
    /// Received records the log held already (redeliveries, retries).
    pub duplicates: u64,
    /// Messages refused by [`wire::incoming`] (malformed, oversized, lying).
    pub refused: u64,
    /// Own records too large to publish (left out; the chain of predecessors skips them).
    pub too_large: u64,
    /// Received records whose predecessor was missing (held back and redelivered).
    pub gaps: u64,
    /// Records accepted with a hole before them: their predecessor did not come in
    /// five deliveries of theirs (it was refused, or the stream lost it).
    pub holes: u64,
    /// The receiver's last wait for messages found none.
    pub receiver_idle: bool,
    /// Messages the consumer had not delivered or not seen acknowledged, when the
    /// receiver was last idle (0: this cell has read everything on the stream).
    pub consumer_pending: u64,
    /// The client was connected when last used.
    pub connected: bool,
    /// The last error met (they are retried), if any.
    pub last_error: Option<String>,
}

impl Stats {
    /// The counters now.
    pub fn snapshot(&self) -> StatsSnapshot {
        let get = |a: &AtomicU64| a.load(Ordering::Acquire);
        StatsSnapshot {
            published: get(&self.published),
            published_next: get(&self.published_next),
            published_caught_up: self.published_caught_up.load(Ordering::Acquire),
            received: get(&self.received),
            duplicates: get(&self.duplicates),
            refused: get(&self.refused),
            too_large: get(&self.too_large),
            gaps: get(&self.gaps),
            holes: get(&self.holes),
            receiver_idle: self.receiver_idle.load(Ordering::Acquire),
            consumer_pending: get(&self.consumer_pending),
            connected: self.connected.load(Ordering::Acquire),
            last_error: self
                .last_error
                .lock()
                .map(|e| e.clone())
                .unwrap_or_default(),
        }
    }

    fn error(&self, e: &FleetError) {
        tracing::warn!("fleet: {e} (retrying)");
        self.connected.store(false, Ordering::Release);
        // Whatever was known of the receiver's progress is stale now.
        self.receiver_idle.store(false, Ordering::Release);
        self.consumer_pending.store(u64::MAX, Ordering::Release);
        if let Ok(mut last) = self.last_error.lock() {
            *last = Some(e.to_string());
        }
    }
}

/// A running replicator; stops when dropped or [`Replicator::stop`]ped.
pub struct Replicator {
    stop: Arc<AtomicBool>,
    stats: Arc<Stats>,
    thread: Option<std::thread::JoinHandle<Result<(), FleetError>>>,
}

impl std::fmt::Debug for Replicator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Replicator")
            .field("stats", &self.stats.snapshot())
            .finish()
    }
}

impl Replicator {
    /// Starts replicating `store` with the fleet `config` names. Returns at once: the
    /// connection is made (and remade) in the background.
    pub fn start(config: FleetConfig, store: Store) -> Result<Replicator, FleetError> {
        config.validate()?;
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(Stats::default());
        let (s, st) = (stop.clone(), stats.clone());
        let thread = std::thread::Builder::new()
            .name(format!("fleet-{}", config.cell))
            .spawn(move || {
                let runtime = tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                    .map_err(|e| FleetError::Io(format!("starting the fleet runtime: {e}")))?;
                runtime.block_on(run(config, store, s, st))
            })
            .map_err(|e| FleetError::Io(format!("starting the fleet thread: {e}")))?;
        Ok(Replicator {
            stop,
            stats,
            thread: Some(thread),
        })
    }

    /// The counters now.
    pub fn stats(&self) -> StatsSnapshot {
        self.stats.snapshot()
    }

    /// Whether the replication thread has ended (only by an error of the log).
    pub fn is_finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    /// Waits until every own record of the log is published and the receiver found
    /// nothing more to read, or `timeout` passes; `true` if in sync.
    pub fn wait_in_sync(&self, store: &Store, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        // Only checks of the receiver made after this call began count: an earlier one
        // may predate records published since.
        let first_check = self.stats.sync_checks.load(Ordering::Acquire) + 2;
        loop {
            let s = self.stats();
            let end = store.next_seq();
            if self.stats.sync_checks.load(Ordering::Acquire) >= first_check
                && s.connected
                && s.published_caught_up
                && s.published_next >= end
                && s.receiver_idle
                && s.consumer_pending == 0
            {
                return true;
            }
            if Instant::now() >= deadline || self.is_finished() {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Stops replicating and returns the final counters, or the error that ended it.
    pub fn stop(mut self) -> Result<StatsSnapshot, FleetError> {
        self.stop.store(true, Ordering::Release);
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(result)) => result.map(|()| self.stats.snapshot()),
            Some(Err(_)) => Err(FleetError::Panicked),
            None => Ok(self.stats.snapshot()),
        }
    }
}

impl Drop for Replicator {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Connects to the fleet's servers with the cell's credentials and TLS roots. Without
/// `retry`, fails at once if no server answers (for the command line's checks).
pub async fn connect(config: &FleetConfig, retry: bool) -> Result<async_nats::Client, FleetError> {
    let mut options = async_nats::ConnectOptions::new()
        .name(format!("engram-{}", config.cell))
        .connection_timeout(Duration::from_secs(2))
        .max_reconnects(None::<usize>);
    if retry {
        options = options.retry_on_initial_connect();
    }
    if let Some(creds) = &config.creds {
        options = options
            .credentials_file(creds)
            .await
            .map_err(|e| FleetError::Config(format!("--creds {}: {e}", creds.display())))?;
    }
    if let Some(ca) = &config.tls_ca {
        if !ca.is_file() {
            return Err(FleetError::Config(format!(
                "--tls-ca {}: no such file",
                ca.display()
            )));
        }
        options = options.add_root_certificates(ca.clone()).require_tls(true);
    }
    let urls: Vec<String> = config.url.split(',').map(|u| u.trim().to_owned()).collect();
    let addrs: Vec<async_nats::ServerAddr> = urls
        .iter()
        .map(|u| {
            u.parse()
                .map_err(|e| FleetError::Config(format!("--url {u}: {e}")))
        })
        .collect::<Result<_, _>>()?;
    options
        .connect(addrs)
        .await
        .map_err(|e| nats(&format!("connecting to {}", config.url), e))
}

/// The fleet's stream, created if it does not exist yet.
pub async fn ensure_stream(
    js: &jetstream::Context,
    config: &FleetConfig,
) -> Result<stream::Stream, FleetError> {
    js.get_or_create_stream(stream::Config {
        name: config.stream(),
        subjects: vec![wire::events_wildcard(&config.fleet)],
        storage: stream::StorageType::File,
        num_replicas: config.replicas,
        duplicate_window: Duration::from_secs(120),
        max_message_size: 1 << 20,
        ..Default::default()
    })
    .await
    .map_err(|e| nats(&format!("opening stream {}", config.stream()), e))
}

/// The seq (in its own log) of the last record `cell` has on the stream.
pub async fn last_on_stream(
    stream: &stream::Stream,
    fleet: &str,
    cell: &str,
) -> Result<Option<u64>, FleetError> {
    match stream
        .get_last_raw_message_by_subject(&wire::events_subject(fleet, cell))
        .await
    {
        Ok(msg) => {
            let seq = msg
                .headers
                .get(wire::HEADER_SEQ)
                .and_then(|v| v.as_str().parse().ok());
            match seq {
                Some(seq) => Ok(Some(seq)),
                None => Err(FleetError::Nats(format!(
                    "the last message of cell {cell} on the stream has no valid {} header",
                    wire::HEADER_SEQ
                ))),
            }
        }
        Err(e) if e.kind() == stream::LastRawMessageErrorKind::NoMessageFound => Ok(None),
        Err(e) => Err(nats("reading the stream's last record", e)),
    }
}

async fn run(
    config: FleetConfig,
    store: Store,
    stop: Arc<AtomicBool>,
    stats: Arc<Stats>,
) -> Result<(), FleetError> {
    let client = connect(&config, true).await?;
    let js = jetstream::new(client);
    let publisher = publish(&config, &store, &js, &stop, &stats);
    let receiver = receive(&config, &store, &js, &stop, &stats);
    let (p, r) = tokio::join!(publisher, receiver);
    p.and(r)
}

async fn nap(stop: &AtomicBool, d: Duration) {
    let end = Instant::now() + d;
    while !stop.load(Ordering::Acquire) && Instant::now() < end {
        tokio::time::sleep(Duration::from_millis(20).min(d)).await;
    }
}

/// Runs `attempt` until it succeeds, noting each failure and waiting [`RETRY`] after
/// it; `None` once stopped.
async fn retrying<T, F, Fut>(stop: &AtomicBool, stats: &Stats, mut attempt: F) -> Option<T>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Result<T, FleetError>>,
{
    while !stop.load(Ordering::Acquire) {
        match attempt().await {
            Ok(value) => {
                stats.connected.store(true, Ordering::Release);
                return Some(value);
            }
            Err(e) => {
                stats.error(&e);
                nap(stop, RETRY).await;
            }
        }
    }
    None
}

/// The publisher; returns only when stopped or when the log fails.
async fn publish(
    config: &FleetConfig,
    store: &Store,
    js: &jetstream::Context,
    stop: &AtomicBool,
    stats: &Stats,
) -> Result<(), FleetError> {
    let subject = config.own_subject();
    while !stop.load(Ordering::Acquire) {
        let position = retrying(stop, stats, || async {
            let stream = ensure_stream(js, config).await?;
            last_on_stream(&stream, &config.fleet, &config.cell).await
        });
        let Some(mut prev) = position.await else {
            break;
        };
        // The stream's last record of this cell must be one this log holds: else
        // another data directory publishes under this name (or this log is an old copy).
        let own_last = store.with_memories(|m| m.replication().own_last())?;
        if let Some(p) = prev.filter(|p| own_last.is_none_or(|o| *p > o)) {
            return Err(FleetError::Config(format!(
                "the stream holds records of cell {} up to seq {p}, but this log's own records end at {own_last:?}: another data directory uses this cell name, or this log is an older copy; give it another name (`engram fleet leave`, then `join --cell NEW`)",
                config.cell
            )));
        }
        let mut next = prev.map_or(0, |p| p + 1);
        stats.published_next.store(next, Ordering::Release);
        while !stop.load(Ordering::Acquire) {
            let end = store.next_seq();
            if next >= end {
                stats.published_caught_up.store(true, Ordering::Release);
                let s = store.clone();
                let _ = tokio::task::spawn_blocking(move || {
                    s.wait_past(next, Duration::from_millis(100))
                })
                .await;
                continue;
            }
            stats.published_caught_up.store(false, Ordering::Release);
            // Each publish in flight with the predecessor it names; after a failure the
            // publisher goes on from the first one the stream did not acknowledge (a
            // later one it did store is de-duplicated by its message id).
            let mut pending = VecDeque::new();
            let mut failed: Option<(u64, Option<u64>)> = None;
            let mut scanned = next;
            for record in store.read_range(next..end.min(next + BATCH as u64)) {
                let record = record?;
                if record.origin.is_some() {
                    scanned = record.seq + 1;
                    continue;
                }
                let out = match wire::outgoing(&config.fleet, &config.cell, &record, prev) {
                    Ok(out) => out,
                    Err(PublishRefusal::TooLarge { seq, len }) => {
                        tracing::warn!(
                            "fleet: record {seq} ({len} bytes) is too large to publish; left out"
                        );
                        stats.too_large.fetch_add(1, Ordering::AcqRel);
                        scanned = record.seq + 1;
                        continue;
                    }
                    Err(e) => return Err(FleetError::Nats(format!("publishing: {e}"))),
                };
                let mut headers = async_nats::HeaderMap::new();
                for (name, value) in &out.headers {
                    headers.insert(*name, value.as_str());
                }
                let message = jetstream::message::PublishMessage::build()
                    .payload(bytes::Bytes::from(out.payload))
                    .message_id(&out.id)
                    .headers(headers);
                match js.send_publish(subject.clone(), message).await {
                    Ok(ack) => pending.push_back((record.seq, prev, ack)),
                    Err(e) => {
                        stats.error(&nats("publishing", e));
                        failed = Some((record.seq, prev));
                        break;
                    }
                }
                prev = Some(record.seq);
                scanned = record.seq + 1;
            }
            for (seq, its_prev, ack) in pending {
                if let Err(e) = ack.await {
                    stats.error(&nats(&format!("publishing record {seq}"), e));
                    failed = Some((seq, its_prev));
                    break;
                }
                stats.published.fetch_add(1, Ordering::AcqRel);
                stats.connected.store(true, Ordering::Release);
            }
            match failed {
                Some((seq, its_prev)) => {
                    (next, prev) = (seq, its_prev);
                    nap(stop, RETRY).await;
                }
                None => next = scanned,
            }
            stats.published_next.store(next, Ordering::Release);
        }
    }
    Ok(())
}

/// The receiver; returns only when stopped or when the log fails.
async fn receive(
    config: &FleetConfig,
    store: &Store,
    js: &jetstream::Context,
    stop: &AtomicBool,
    stats: &Stats,
) -> Result<(), FleetError> {
    while !stop.load(Ordering::Acquire) {
        let opened = retrying(stop, stats, || async {
            let stream = ensure_stream(js, config).await?;
            let consumer: consumer::PullConsumer = stream
                .get_or_create_consumer(
                    &config.consumer(),
                    consumer::pull::Config {
                        durable_name: Some(config.consumer()),
                        ack_policy: consumer::AckPolicy::Explicit,
                        deliver_policy: consumer::DeliverPolicy::All,
                        ack_wait: ACK_WAIT,
                        max_ack_pending: 10 * BATCH as i64,
                        filter_subject: wire::events_wildcard(&config.fleet),
                        ..Default::default()
                    },
                )
                .await
                .map_err(|e| nats(&format!("opening consumer {}", config.consumer()), e))?;
            let messages = consumer
                .stream()
                .max_messages_per_batch(BATCH)
                .max_bytes_per_batch(8 << 20)
                .heartbeat(Duration::from_millis(500))
                .expires(Duration::from_secs(1))
                .messages()
                .await
                .map_err(|e| nats("reading the stream", e))?;
            Ok::<_, FleetError>((stream, consumer, messages))
        });
        let Some((stream, consumer, mut messages)) = opened.await else {
            break;
        };
        let mut stalled_since: Option<Instant> = None;
        while !stop.load(Ordering::Acquire) {
            let first = match tokio::time::timeout(Duration::from_millis(100), messages.next())
                .await
            {
                Err(_) => {
                    // Idle: ask the server what is still undelivered or unacknowledged.
                    match consumer.get_info().await {
                        Ok(info) => {
                            stats.connected.store(true, Ordering::Release);
                            // Records wait on the server but none come (the
                            // consumer's leader moved, a pull was lost): read anew.
                            if info.num_pending == 0 {
                                stalled_since = None;
                            } else if stalled_since.get_or_insert_with(Instant::now).elapsed()
                                > Duration::from_secs(1)
                            {
                                tracing::info!(
                                    "fleet: {} records wait undelivered; reading anew",
                                    info.num_pending
                                );
                                break;
                            }
                            // In sync only when everything the stream holds is
                            // acknowledged here (a leader change can report stale
                            // pending counts; the ack floor against the stream's
                            // last sequence cannot be fooled that way).
                            let pending = match stream.get_info().await {
                                Ok(s)
                                    if info.ack_floor.stream_sequence >= s.state.last_sequence =>
                                {
                                    0
                                }
                                Ok(_) => (info.num_pending + info.num_ack_pending as u64).max(1),
                                Err(e) => {
                                    stats.error(&nats("reading the stream's state", e));
                                    continue;
                                }
                            };
                            stats.consumer_pending.store(pending, Ordering::Release);
                            stats.receiver_idle.store(true, Ordering::Release);
                            stats.sync_checks.fetch_add(1, Ordering::AcqRel);
                        }
                        Err(e) => stats.error(&nats("reading the consumer's state", e)),
                    }
                    continue;
                }
                Ok(None) => break,
                Ok(Some(Err(e))) => {
                    stats.error(&nats("receiving", e));
                    nap(stop, RETRY).await;
                    break;
                }
                Ok(Some(Ok(m))) => m,
            };
            stats.receiver_idle.store(false, Ordering::Release);
            stalled_since = None;
            stats.consumer_pending.store(u64::MAX, Ordering::Release);
            let mut batch = vec![first];
            while batch.len() < BATCH {
                match messages.next().now_or_never() {
                    Some(Some(Ok(m))) => batch.push(m),
                    _ => break,
                }
            }
            if !take(config, store, stats, &batch).await? {
                nap(stop, RETRY).await;
                break;
            }
        }
    }
    Ok(())
}

/// Checks and appends one batch, then acknowledges what it holds now. A record whose
/// predecessor has not arrived (delivered out of order after a redelivery) is left
/// unacknowledged: it comes again after the ack wait, when it fits. `false` if an ack
/// failed (the connection is remade).
async fn take(
    config: &FleetConfig,
    store: &Store,
    stats: &Stats,
    batch: &[jetstream::Message],
) -> Result<bool, FleetError> {
    let mut done: Vec<usize> = Vec::with_capacity(batch.len());
    let mut records: Vec<(usize, Replicated)> = Vec::with_capacity(batch.len());
    for (i, m) in batch.iter().enumerate() {
        let header = |name: &str| {
            m.headers
                .as_ref()
                .and_then(|h| h.get(name))
                .map(|v| v.as_str())
        };
        match wire::incoming(&config.fleet, &config.cell, &m.subject, header, &m.payload) {
            Ok(Incoming::Own) => done.push(i),
            Ok(Incoming::Record(r)) => records.push((i, *r)),
            Err(why) => {
                let at = m.info().map(|i| i.stream_sequence).unwrap_or(0);
                tracing::warn!("fleet: refused message {at} on {}: {why}", m.subject);
                stats.refused.fetch_add(1, Ordering::AcqRel);
                done.push(i);
            }
        }
    }
    // Redeliveries can arrive after later records: put each cell's records in order.
    records.sort_by(|a, b| {
        (&a.1.origin.cell, a.1.origin.seq).cmp(&(&b.1.origin.cell, b.1.origin.seq))
    });
    let all: Vec<Replicated> = records.iter().map(|(_, r)| r.clone()).collect();
    let count = |a: &ReplicatedAppend| {
        stats
            .received
            .fetch_add(a.seqs.end - a.seqs.start, Ordering::AcqRel);
        stats.duplicates.fetch_add(a.duplicates, Ordering::AcqRel);
    };
    match store.append_replicated(&all) {
        Ok(a) => {
            count(&a);
            done.extend(records.iter().map(|(i, _)| *i));
        }
        Err(StoreError::OriginGap { .. }) => {
            // One by one: keep every record that fits, leave the rest for redelivery.
            for (i, r) in &records {
                match store.append_replicated(std::slice::from_ref(r)) {
                    Ok(a) => {
                        count(&a);
                        done.push(*i);
                    }
                    Err(StoreError::OriginGap { cell, held, prev }) => {
                        let deliveries = batch[*i].info().map_or(0, |info| info.delivered);
                        if deliveries < HOLE_AFTER_DELIVERIES {
                            tracing::debug!(
                                "fleet: {cell} record after {prev:?} waits for those after {held:?}"
                            );
                            stats.gaps.fetch_add(1, Ordering::AcqRel);
                            continue;
                        }
                        tracing::warn!(
                            "fleet: records of {cell} after {held:?} up to {prev:?} never came ({deliveries} deliveries of the next): accepted with a hole"
                        );
                        let mut r = r.clone();
                        r.prev = held;
                        let a = store.append_replicated(std::slice::from_ref(&r))?;
                        count(&a);
                        stats.holes.fetch_add(1, Ordering::AcqRel);
                        done.push(*i);
                    }
                    Err(e) => return Err(e.into()),
                }
            }
        }
        Err(e) => return Err(e.into()),
    }
    done.sort_unstable();
    for i in done {
        if let Err(e) = batch[i].ack().await {
            stats.error(&nats("acknowledging", e));
            return Ok(false);
        }
    }
    Ok(true)
}
