//! The append-only event log: single writer, flushed acknowledgements, ordered replay.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use engram_events::{envelope, Event, Origin, Record, RunId, RunStarted, TrialEvaluated};

use crate::acked::Acked;
use crate::error::StoreError;
use crate::memory::Memories;
use crate::projection::{Caught, Projection};
use crate::replication::{Replicated, ReplicatedAppend};

/// Name of the sled tree holding the log.
const LOG_TREE: &str = "log";
/// The sled database lives in this folder of the data directory.
const DB_DIR: &str = "store";
/// The acknowledged high-water mark (see `acked`), beside the database.
const ACKED_FILE: &str = "acked";
/// Most events in one block (one sled key).
const BLOCK_EVENTS_MAX: usize = 1024;
/// A block is closed once it holds this many bytes (a larger single event is its own block).
const BLOCK_BYTES_MAX: usize = 1 << 20;

/// A clock giving µs since the Unix epoch; injectable for reproducible logs.
pub type Clock = fn() -> u64;

fn system_clock() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// How to open a [`Store`]. Built once, then used by [`StoreBuilder::open`].
#[must_use]
#[derive(Debug, Clone)]
pub struct StoreBuilder {
    dir: PathBuf,
    clock: Clock,
    cache_bytes: u64,
    catch_up: bool,
    lock_wait: Duration,
}

impl StoreBuilder {
    /// How long `open` retries while the directory is locked (default 1 s): covers a
    /// store of this process that is still closing; another process's lock outlasts it.
    pub fn lock_wait(mut self, wait: Duration) -> Self {
        self.lock_wait = wait;
        self
    }

    /// Sets the clock that stamps `recorded_at` (default: the system clock).
    pub fn clock(mut self, clock: Clock) -> Self {
        self.clock = clock;
        self
    }

    /// Sets sled's page cache size in bytes (default 64 MiB).
    pub fn cache_bytes(mut self, bytes: u64) -> Self {
        self.cache_bytes = bytes;
        self
    }

    /// Whether `open` brings the memories up to date, reading every record they have
    /// not applied yet (default `true`). `verify` opens without, so that it can report
    /// a corrupt record instead of failing to open.
    pub fn catch_up(mut self, yes: bool) -> Self {
        self.catch_up = yes;
        self
    }

    /// Opens (creating if needed) the store in the data directory.
    ///
    /// Fails with [`StoreError::Locked`] if another process holds it.
    pub fn open(self) -> Result<Store, StoreError> {
        let path = self.dir.join(DB_DIR);
        // A store dropped a moment ago in this process may still hold the file lock
        // while sled's flusher thread winds down: retry briefly before calling it taken.
        let deadline = Instant::now() + self.lock_wait;
        let db = loop {
            let opened = sled::Config::new()
                .path(&path)
                .cache_capacity(self.cache_bytes)
                .open();
            match opened {
                Ok(db) => break db,
                Err(sled::Error::Io(ref io))
                    if io.to_string().contains("could not acquire lock") =>
                {
                    if Instant::now() >= deadline {
                        return Err(StoreError::Locked { path });
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
                Err(other) => return Err(StoreError::Db(other)),
            }
        };
        let log = db.open_tree(LOG_TREE)?;
        let mut writer = Writer {
            next_seq: 0,
            poisoned: None,
        };
        if let Some((key, block)) = log.last()? {
            match seq_of(&key) {
                Some(start) => {
                    let (count, problem) = scan_block(start, &block);
                    writer.next_seq = start + count;
                    writer.poisoned =
                        problem.map(|(seq, e)| format!("the last record, {seq}, is corrupt: {e}"));
                }
                None => writer.poisoned = Some("the last log key is malformed".into()),
            }
        }
        let (mut acked, mark) = Acked::open(&self.dir.join(ACKED_FILE))?;
        let lost = match mark {
            Some(acknowledged) if acknowledged > writer.next_seq => Some(acknowledged),
            // New, from before the mark existed, or a flushed batch whose mark was not
            // yet written when the process died: the log is the truth.
            _ => {
                acked.advance(writer.next_seq)?;
                None
            }
        };
        if let Some(acknowledged) = lost {
            let e = StoreError::Lost {
                acknowledged,
                found: writer.next_seq,
                lost: acknowledged - writer.next_seq,
            };
            // Opened to read (verify, export): reading may go on, but appending would
            // hand out lost seqs again. Opened to work: refuse.
            if self.catch_up {
                return Err(e);
            }
            writer.poisoned = Some(e.to_string());
        }
        let memories = Memories {
            episodic: load_snapshot(&db)?,
            procedural: load_snapshot(&db)?,
            semantic: load_snapshot(&db)?,
            replication: load_snapshot(&db)?,
        };
        let store = Store {
            inner: Arc::new(Inner {
                path,
                committed: Mutex::new(writer.next_seq),
                writer: Mutex::new(writer),
                wake: Condvar::new(),
                memories: Mutex::new(memories),
                clock: self.clock,
                acked: Mutex::new(acked),
                lost,
                log,
                db,
            }),
        };
        if self.catch_up {
            store.catch_up()?;
        }
        Ok(store)
    }
}

struct Writer {
    next_seq: u64,
    poisoned: Option<String>,
}

struct Inner {
    path: PathBuf,
    /// The acknowledged high-water mark, advanced after every flush.
    acked: Mutex<Acked>,
    /// The mark found at open when it is beyond the log's end (records lost).
    lost: Option<u64>,
    db: sled::Db,
    log: sled::Tree,
    writer: Mutex<Writer>,
    /// Number of records flushed and acknowledged (= the next seq readers may see).
    committed: Mutex<u64>,
    wake: Condvar,
    memories: Mutex<Memories>,
    clock: Clock,
}

/// The event log of one data directory, and the memories projected from it.
///
/// Cheap to clone (a handle); one process at a time may open a data directory. Appends
/// are serialised through a single writer that assigns sequence numbers 0, 1, 2, … and
/// returns only after the record is flushed to disk.
#[derive(Clone)]
pub struct Store {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Store")
            .field("path", &self.inner.path)
            .field("next_seq", &self.next_seq())
            .finish()
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic while holding a lock leaves plain data behind; the writer's own failure
    // state is tracked explicitly in `Writer::poisoned`.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn seq_of(key: &[u8]) -> Option<u64> {
    <[u8; 8]>::try_from(key).ok().map(u64::from_be_bytes)
}

fn snapshot_tree<P: Projection>() -> String {
    format!("projection/{}", P::NAME)
}

fn load_snapshot<P: Projection>(db: &sled::Db) -> Result<Caught<P>, StoreError> {
    let tree = db.open_tree(snapshot_tree::<P>())?;
    Ok(tree
        .get("snapshot")?
        .and_then(|bytes| Caught::from_snapshot(&bytes))
        .unwrap_or_default())
}

impl Store {
    /// Opens the store in `data_dir` with default settings.
    pub fn open(data_dir: impl AsRef<Path>) -> Result<Store, StoreError> {
        Store::builder(data_dir).open()
    }

    /// A builder for a store in `data_dir`.
    pub fn builder(data_dir: impl AsRef<Path>) -> StoreBuilder {
        StoreBuilder {
            dir: data_dir.as_ref().to_path_buf(),
            clock: system_clock,
            cache_bytes: 64 << 20,
            catch_up: true,
            lock_wait: Duration::from_secs(1),
        }
    }

    /// The sled directory.
    pub fn path(&self) -> &Path {
        &self.inner.path
    }

    /// The seq the next appended event will get (= number of records).
    pub fn next_seq(&self) -> u64 {
        *lock(&self.inner.committed)
    }

    /// Appends one event, flushes, and returns its seq once it is durable.
    pub fn append(&self, event: &Event) -> Result<u64, StoreError> {
        let at = (self.inner.clock)();
        self.append_stamped(std::slice::from_ref(&(at, event)))
            .map(|range| range.start)
    }

    /// Appends events atomically with one flush; returns their seqs once durable.
    pub fn append_batch(&self, events: &[Event]) -> Result<Range<u64>, StoreError> {
        let at = (self.inner.clock)();
        let stamped: Vec<(u64, &Event)> = events.iter().map(|e| (at, e)).collect();
        self.append_stamped(&stamped)
    }

    /// Appends events with the `recorded_at` times given (import keeps the originals).
    pub fn append_stamped(&self, events: &[(u64, &Event)]) -> Result<Range<u64>, StoreError> {
        let records: Vec<(u64, Option<&Origin>, &Event)> =
            events.iter().map(|(at, e)| (*at, None, *e)).collect();
        self.append_records(&records)
    }

    /// Appends records that other cells of the fleet recorded first, atomically with
    /// one flush, keeping their origins. Each enters the log exactly once: a record of
    /// an origin seq this log holds already is skipped (counted as a duplicate), and
    /// one whose predecessor is not the last record of its cell held here is refused
    /// ([`StoreError::OriginGap`]) with nothing appended. Their `recorded_at` here is
    /// the time of this append; the origin keeps the time the origin recorded them.
    pub fn append_replicated(
        &self,
        records: &[Replicated],
    ) -> Result<ReplicatedAppend, StoreError> {
        // The memories' lock serialises replicated appends, so the check of each
        // origin's position and the append that moves it cannot interleave with another.
        let mut memories = lock(&self.inner.memories);
        self.catch_up_ledger(&mut memories)?;
        let mut held: std::collections::BTreeMap<&str, Option<u64>> = Default::default();
        let mut fresh = Vec::with_capacity(records.len());
        let mut duplicates = 0;
        for r in records {
            let last = held.entry(r.origin.cell.as_str()).or_insert_with(|| {
                memories
                    .replication()
                    .cell(&r.origin.cell)
                    .map(|p| p.last_seq)
            });
            if last.is_some_and(|l| r.origin.seq <= l) {
                duplicates += 1;
                continue;
            }
            if r.prev != *last || r.prev.is_some_and(|p| p >= r.origin.seq) {
                return Err(StoreError::OriginGap {
                    cell: r.origin.cell.clone(),
                    held: *last,
                    prev: r.prev,
                });
            }
            *last = Some(r.origin.seq);
            fresh.push(r);
        }
        let at = (self.inner.clock)();
        let batch: Vec<(u64, Option<&Origin>, &Event)> = fresh
            .iter()
            .map(|r| (at, Some(&r.origin), &r.event))
            .collect();
        let seqs = self.append_records(&batch)?;
        self.catch_up_ledger(&mut memories)?;
        Ok(ReplicatedAppend { seqs, duplicates })
    }

    /// Brings only the replication ledger to the end of the log (the memories follow
    /// lazily, at their next query: re-persisting them on every replicated batch would
    /// make a long catch-up quadratic).
    fn catch_up_ledger(&self, memories: &mut Memories) -> Result<(), StoreError> {
        for record in self.read_from(memories.replication.next_seq) {
            memories.replication.offer(&record?);
        }
        Ok(())
    }

    pub(crate) fn append_records(
        &self,
        events: &[(u64, Option<&Origin>, &Event)],
    ) -> Result<Range<u64>, StoreError> {
        if events.is_empty() {
            let next = lock(&self.inner.writer).next_seq;
            return Ok(next..next);
        }
        let mut writer = lock(&self.inner.writer);
        if let Some(why) = &writer.poisoned {
            return Err(StoreError::Poisoned(why.clone()));
        }
        let first = writer.next_seq;
        // Encode (and so validate) everything before writing anything; pack the records
        // back to back into blocks, each stored under the seq of its first record.
        let mut batch = sled::Batch::default();
        let mut block = Vec::new();
        let (mut block_start, mut block_len) = (first, 0usize);
        for (i, (at, origin, event)) in events.iter().enumerate() {
            let seq = first + i as u64;
            let bytes = match origin {
                None => envelope::encode(seq, *at, event)?,
                Some(origin) => envelope::encode_replicated(seq, *at, origin, event)?,
            };
            if block_len > 0
                && (block_len == BLOCK_EVENTS_MAX || block.len() + bytes.len() > BLOCK_BYTES_MAX)
            {
                batch.insert(&block_start.to_be_bytes(), std::mem::take(&mut block));
                (block_start, block_len) = (seq, 0);
            }
            block.extend_from_slice(&bytes);
            block_len += 1;
        }
        if block_len > 0 {
            batch.insert(&block_start.to_be_bytes(), block);
        }
        let end = first + events.len() as u64;
        // Paired with the gap check of every read: seqs are assigned contiguously here.
        assert_eq!(
            writer.next_seq, first,
            "the writer's next seq moved under its lock"
        );
        let written = self
            .inner
            .log
            .apply_batch(batch)
            .and_then(|()| self.inner.db.flush().map(|_| ()));
        if let Err(e) = written {
            writer.poisoned = Some(format!("append of seq {first}..{end} failed: {e}"));
            return Err(StoreError::Db(e));
        }
        if let Err(e) = lock(&self.inner.acked).advance(end) {
            writer.poisoned = Some(format!("append of seq {first}..{end} failed: {e}"));
            return Err(e);
        }
        writer.next_seq = end;
        let mut committed = lock(&self.inner.committed);
        assert!(*committed <= end, "committed seq went backwards");
        *committed = end;
        drop(committed);
        self.inner.wake.notify_all();
        Ok(first..end)
    }

    /// The record at `seq`, if it exists.
    pub fn get(&self, seq: u64) -> Result<Option<Record>, StoreError> {
        self.read_range(seq..seq.saturating_add(1))
            .next()
            .transpose()
    }

    /// Records from `from` on, in order. Iteration stops after the first error
    /// (a corrupt record or a gap), which it yields.
    pub fn read_from(&self, from: u64) -> LogIter {
        self.read_range(from..u64::MAX)
    }

    /// Records with seq in `range`, in order (see [`Store::read_from`]).
    pub fn read_range(&self, range: Range<u64>) -> LogIter {
        let end = range.end.min(self.next_seq());
        let log = &self.inner.log;
        // Start at the block that holds `range.start`, if one does.
        let first_block = match log.range(..=range.start.to_be_bytes()).next_back() {
            Some(Ok((key, _))) => key.to_vec(),
            _ => range.start.to_be_bytes().to_vec(),
        };
        LogIter {
            blocks: log.range(first_block..),
            block: None,
            expected: range.start,
            end,
            first_block: true,
            failed: false,
        }
    }

    /// Waits until the log's next seq is past `next` (a record at `next` exists) or
    /// `timeout` passes; returns the next seq then.
    pub fn wait_past(&self, next: u64, timeout: Duration) -> u64 {
        let deadline = Instant::now() + timeout;
        let inner = &self.inner;
        let mut committed = lock(&inner.committed);
        while *committed <= next {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            committed = inner
                .wake
                .wait_timeout(committed, left)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        *committed
    }

    /// A live cursor over records from `from` on, that waits for new appends.
    pub fn subscribe(&self, from: u64) -> Subscription {
        Subscription {
            store: self.clone(),
            next: from,
            buffered: Default::default(),
        }
    }

    /// Checks every record: key shape, gap-free sequence from 0, checksum, decoding and
    /// validity. Reports the first bad record; does not stop at the first I/O error.
    /// A log holding fewer records than were acknowledged is reported as
    /// [`StoreError::Lost`].
    pub fn verify(&self) -> Result<crate::VerifyReport, StoreError> {
        let mut report = crate::verify::verify(self.read_from(0))?;
        if let Some(acknowledged) = self.inner.lost {
            if report.first_problem.is_none() && report.good_records < acknowledged {
                report.first_problem = Some(StoreError::Lost {
                    acknowledged,
                    found: report.good_records,
                    lost: acknowledged - report.good_records,
                });
            }
        }
        Ok(report)
    }

    /// Brings every memory up to the end of the log and persists those that moved.
    pub fn catch_up(&self) -> Result<(), StoreError> {
        let mut memories = lock(&self.inner.memories);
        self.catch_up_locked(&mut memories)
    }

    fn catch_up_locked(&self, memories: &mut Memories) -> Result<(), StoreError> {
        let before = memories.positions();
        for record in self.read_from(memories.min_next_seq()) {
            let record = record?;
            memories.offer(&record);
        }
        if memories.positions() != before {
            self.persist(memories)?;
        }
        Ok(())
    }

    fn persist(&self, m: &Memories) -> Result<(), StoreError> {
        self.put_snapshot(&m.episodic)?;
        self.put_snapshot(&m.procedural)?;
        self.put_snapshot(&m.semantic)?;
        self.put_snapshot(&m.replication)?;
        Ok(())
    }

    fn put_snapshot<P: Projection>(&self, caught: &Caught<P>) -> Result<(), StoreError> {
        let tree = self.inner.db.open_tree(snapshot_tree::<P>())?;
        tree.insert("snapshot", caught.to_snapshot())?;
        Ok(())
    }

    /// Runs `f` on the memories, caught up to the end of the log.
    pub fn with_memories<T>(&self, f: impl FnOnce(&Memories) -> T) -> Result<T, StoreError> {
        let mut memories = lock(&self.inner.memories);
        self.catch_up_locked(&mut memories)?;
        Ok(f(&memories))
    }

    /// Discards every memory and folds them again from seq 0, then persists them.
    pub fn rebuild_memories(&self) -> Result<(), StoreError> {
        let mut memories = lock(&self.inner.memories);
        *memories = Memories::default();
        self.catch_up_locked(&mut memories)
    }

    /// A copy of the memories as they are now (for comparisons and tests).
    pub fn memories(&self) -> Result<Memories, StoreError> {
        self.with_memories(Memories::clone)
    }

    /// The `RunStarted` of this cell's run `run`, resolved from the episodic index; `None`
    /// for a run the log has not seen start.
    pub fn run_started(&self, run: RunId) -> Result<Option<RunStarted>, StoreError> {
        let seq = self.with_memories(|m| m.episodic().run(run).and_then(|r| r.started_seq))?;
        match seq {
            Some(seq) => self.run_started_at(seq),
            None => Ok(None),
        }
    }

    /// The `RunStarted` at `seq` (an episodic run's `started_seq`, this cell's or one
    /// replicated from another); `None` where the record there is something else.
    pub fn run_started_at(&self, seq: u64) -> Result<Option<RunStarted>, StoreError> {
        Ok(match self.get(seq)? {
            Some(Record {
                event: Event::RunStarted(started),
                ..
            }) => Some(started),
            _ => None,
        })
    }

    /// The trials of `run`, in log order, resolved from the episodic index.
    pub fn trials(&self, run: RunId) -> Result<Vec<(u64, TrialEvaluated)>, StoreError> {
        let seqs = self.with_memories(|m| {
            m.episodic()
                .run(run)
                .map(|r| r.trial_seqs.clone())
                .unwrap_or_default()
        })?;
        let mut trials = Vec::with_capacity(seqs.len());
        for seq in seqs {
            if let Some(Record {
                event: Event::TrialEvaluated(t),
                ..
            }) = self.get(seq)?
            {
                trials.push((seq, t));
            }
        }
        Ok(trials)
    }

    /// Flushes pending projection snapshots (appends are always flushed already).
    pub fn flush(&self) -> Result<(), StoreError> {
        self.inner.db.flush()?;
        Ok(())
    }
}

impl Memories {
    fn positions(&self) -> [u64; 4] {
        [
            self.episodic.next_seq,
            self.procedural.next_seq,
            self.semantic.next_seq,
            self.replication.next_seq,
        ]
    }
}

/// Counts the well-formed records of a block; returns the seq and error of the first bad one.
fn scan_block(start: u64, block: &[u8]) -> (u64, Option<(u64, engram_events::DecodeError)>) {
    let (mut offset, mut seq) = (0, start);
    while offset < block.len() {
        let checked = envelope::record_len(&block[offset..])
            .and_then(|len| envelope::decode(seq, &block[offset..offset + len]).map(|_| len));
        match checked {
            Ok(len) => offset += len,
            Err(e) => return (seq - start + 1, Some((seq, e))),
        }
        seq += 1;
    }
    (seq - start, None)
}

struct Block {
    next_seq: u64,
    bytes: sled::IVec,
    offset: usize,
}

/// Ordered records of the log; see [`Store::read_from`].
pub struct LogIter {
    blocks: sled::Iter,
    block: Option<Block>,
    expected: u64,
    end: u64,
    first_block: bool,
    failed: bool,
}

impl LogIter {
    fn next_block(&mut self) -> Result<bool, StoreError> {
        let Some(item) = self.blocks.next() else {
            return Ok(false);
        };
        let (key, bytes) = item?;
        let start = seq_of(&key).ok_or(StoreError::BadKey {
            after: self.expected.checked_sub(1),
            len: key.len(),
        })?;
        let first = std::mem::replace(&mut self.first_block, false);
        if start > self.expected || (start < self.expected && !first) {
            return Err(StoreError::Gap {
                expected: self.expected,
                found: start,
            });
        }
        self.block = Some(Block {
            next_seq: start,
            bytes,
            offset: 0,
        });
        Ok(true)
    }

    fn next_record(&mut self) -> Result<Option<Record>, StoreError> {
        loop {
            if self.expected >= self.end {
                return Ok(None);
            }
            let Some(block) = self.block.as_mut().filter(|b| b.offset < b.bytes.len()) else {
                if self.next_block()? {
                    continue;
                }
                return Ok(None);
            };
            let seq = block.next_seq;
            let rest = &block.bytes[block.offset..];
            let corrupt = |source| StoreError::Corrupt { seq, source };
            let len = envelope::record_len(rest).map_err(corrupt)?;
            let bytes = &rest[..len];
            block.offset += len;
            block.next_seq += 1;
            if seq < self.expected {
                continue; // before the start of the range
            }
            self.expected = seq + 1;
            return envelope::decode(seq, bytes).map(Some).map_err(corrupt);
        }
    }
}

impl Iterator for LogIter {
    type Item = Result<Record, StoreError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        let result = self.next_record().transpose()?;
        self.failed = result.is_err();
        Some(result)
    }
}

/// A live cursor on the log: yields each committed record once, in order, and waits for
/// more. Only flushed records are ever visible to it.
pub struct Subscription {
    store: Store,
    next: u64,
    buffered: std::collections::VecDeque<Record>,
}

/// Most records a subscription reads ahead in one go.
const SUBSCRIPTION_READ_AHEAD_MAX: u64 = 4096;

impl Subscription {
    /// The seq of the next record this cursor will yield.
    pub fn position(&self) -> u64 {
        self.next
    }

    /// The next record if one is committed already, without waiting.
    pub fn poll(&mut self) -> Result<Option<Record>, StoreError> {
        if self.buffered.is_empty() {
            let end = self
                .store
                .next_seq()
                .min(self.next + SUBSCRIPTION_READ_AHEAD_MAX);
            for record in self.store.read_range(self.next..end) {
                self.buffered.push_back(record?);
            }
        }
        let record = self.buffered.pop_front();
        if let Some(r) = &record {
            self.next = r.seq + 1;
        }
        Ok(record)
    }

    /// The next record, waiting up to `timeout` for it to be committed.
    pub fn wait(&mut self, timeout: Duration) -> Result<Option<Record>, StoreError> {
        if let Some(record) = self.poll()? {
            return Ok(Some(record));
        }
        let deadline = Instant::now() + timeout;
        {
            let inner = &self.store.inner;
            let mut committed = lock(&inner.committed);
            while *committed <= self.next {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    return Ok(None);
                }
                committed = inner
                    .wake
                    .wait_timeout(committed, left)
                    .unwrap_or_else(|e| e.into_inner())
                    .0;
            }
        }
        self.poll()
    }
}
