//! The store's error type.

use std::path::PathBuf;

use engram_events::{DecodeError, EncodeError};

/// Everything that can go wrong in the store. Each variant says what and where.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// Another process (or another handle in this one) has the data directory open.
    #[error("the event log at {path} is in use by another process (only one writer may open it)")]
    Locked {
        /// The store directory.
        path: PathBuf,
    },
    /// The event was refused before it was written; nothing was appended.
    #[error("event refused: {0}")]
    Refused(#[from] EncodeError),
    /// A stored record failed its checks.
    #[error("record {seq} is corrupt: {source}")]
    Corrupt {
        /// The record's sequence number.
        seq: u64,
        /// What failed.
        #[source]
        source: DecodeError,
    },
    /// A key in the log is not an 8-byte sequence number.
    #[error("log key after seq {after:?} is {len} bytes, not an 8-byte sequence number")]
    BadKey {
        /// The last good seq before it.
        after: Option<u64>,
        /// The key's length.
        len: usize,
    },
    /// Sequence numbers are not contiguous.
    #[error("sequence gap: expected record {expected}, found {found}")]
    Gap {
        /// The seq that should come next.
        expected: u64,
        /// The seq found instead.
        found: u64,
    },
    /// The log holds fewer records than were acknowledged: sled's recovery dropped
    /// acknowledged events (a damaged file). Nothing is appended until this is dealt
    /// with (`engram verify`, `engram export --salvage`).
    #[error("{lost} acknowledged records are missing: the log was acknowledged up to seq {acknowledged} but holds only {found} records (the database files are damaged; see `engram verify`)")]
    Lost {
        /// How many records had been acknowledged.
        acknowledged: u64,
        /// How many the log holds.
        found: u64,
        /// The difference.
        lost: u64,
    },
    /// A write failed earlier and the writer refuses to go on (reopen the store).
    #[error("the writer stopped after an earlier failure: {0}")]
    Poisoned(String),
    /// The underlying database failed.
    #[error("database: {0}")]
    Db(#[from] sled::Error),
    /// A file could not be read or written.
    #[error("{context}: {source}")]
    Io {
        /// What was being done.
        context: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A replicated record does not follow the last record of its cell held here:
    /// some of that cell's records are missing before it. Nothing was appended.
    #[error("records of cell {cell:?} are missing: this log holds its records up to seq {held:?}, the one received follows seq {prev:?}")]
    OriginGap {
        /// The origin cell.
        cell: String,
        /// The seq of its last record held here.
        held: Option<u64>,
        /// The seq the received record names as its predecessor.
        prev: Option<u64>,
    },
    /// A line of a JSON-lines file is not a valid event record; nothing was imported.
    #[error("line {line}: {reason}")]
    BadLine {
        /// 1-based line number.
        line: u64,
        /// What is wrong with it.
        reason: String,
    },
}
