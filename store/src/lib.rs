//! Engram's long-term memory: an append-only event log and the projections folded from it.
//!
//! The [`Store`] is the only truth. A single writer appends [`Event`]s under big-endian
//! u64 sequence numbers 0, 1, 2, …, each a checksummed envelope (see `engram-events`), and
//! acknowledges an append only after sled has flushed it; [`Store::append_batch`] commits
//! many events with one flush. Readers replay the log in order ([`Store::read_from`]) or
//! follow it live ([`Store::subscribe`]); [`Store::verify`] checks every record and names
//! the first bad one by seq.
//!
//! The robot's three memories are [`Projection`]s — pure folds over the events:
//! [`EpisodicMemory`] (every trial, by object and run), [`ProceduralMemory`] (the best
//! parameters of each finished run, ranked per object) and [`SemanticMemory`] (objects,
//! clouds, embeddings). Each is persisted as a snapshot with the seq it has reached in its
//! own sled tree and caught up from the log on open and before every query, so rebuilding
//! from seq 0 always gives the same state. [`jsonl`] exports the log as JSON lines and
//! imports it back.
//!
//! ```
//! use engram_events::{Event, EmbeddingComputed};
//! use engram_store::Store;
//!
//! let dir = tempfile::tempdir()?;
//! let store = Store::open(dir.path())?;
//! for (object, x) in [("washer", 1.0), ("peg", 2.0), ("washer", 3.0)] {
//!     store.append(&Event::EmbeddingComputed(EmbeddingComputed {
//!         object: object.into(),
//!         model_id: "demo".into(),
//!         vector: vec![x],
//!     }))?;
//! }
//! let seqs: Vec<u64> = store.read_from(0).map(|r| r.map(|r| r.seq)).collect::<Result<_, _>>()?;
//! assert_eq!(seqs, [0, 1, 2]);
//! let latest = store.with_memories(|m| m.semantic().object("washer").unwrap().embeddings["demo"].vector.clone())?;
//! assert_eq!(latest, [3.0]);
//! assert!(store.verify()?.is_ok());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod acked;
mod error;
pub mod jsonl;
mod log;
mod memory;
mod projection;
mod replication;
pub mod salvage;
pub mod snapshot;
mod verify;

pub use engram_events::{Event, Record};
pub use error::StoreError;
pub use log::{Clock, LogIter, Store, StoreBuilder, Subscription};
pub use memory::{
    EpisodicMemory, EpisodicRun, Memories, ProceduralEntry, ProceduralMemory, SemanticEntry,
    SemanticMemory, StoredEmbedding,
};
pub use projection::{Caught, Projection};
pub use replication::{OriginProgress, Replicated, ReplicatedAppend, ReplicationLedger};
pub use verify::VerifyReport;
