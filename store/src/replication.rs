//! The replication ledger: how far this log holds each other cell's records.
//!
//! A projection like the memories, folded from the records' origins, so that it is
//! never a second copy of state: what this cell has received from cell `c` is exactly
//! the records of origin `c` in its log.

use std::collections::BTreeMap;

use bincode::{Decode, Encode};
use engram_events::{Event, Origin, Record};

use crate::projection::Projection;

/// What this log holds of one other cell's records.
#[derive(Debug, Clone, PartialEq, Eq, Default, Encode, Decode)]
pub struct OriginProgress {
    /// The seq, in that cell's log, of the last of its records here.
    pub last_seq: u64,
    /// How many of its records are here.
    pub count: u64,
    /// The seq in this log of that last record.
    pub local_seq: u64,
    /// When that cell recorded it, µs since the Unix epoch.
    pub recorded_at_us: u64,
}

/// Per other cell, the progress of its records in this log; and this cell's own count.
#[derive(Debug, Clone, PartialEq, Default, Encode, Decode)]
pub struct ReplicationLedger {
    cells: BTreeMap<String, OriginProgress>,
    own_count: u64,
    own_last: Option<u64>,
}

impl ReplicationLedger {
    /// Progress per other cell, by name.
    pub fn cells(&self) -> &BTreeMap<String, OriginProgress> {
        &self.cells
    }

    /// The progress of `cell`'s records, if any are here.
    pub fn cell(&self, cell: &str) -> Option<&OriginProgress> {
        self.cells.get(cell)
    }

    /// How many records this cell recorded itself.
    pub fn own_count(&self) -> u64 {
        self.own_count
    }

    /// The seq of this cell's last own record.
    pub fn own_last(&self) -> Option<u64> {
        self.own_last
    }
}

impl Projection for ReplicationLedger {
    const NAME: &'static str = "replication";
    const VERSION: u32 = 1;

    fn apply(&mut self, record: &Record) {
        match &record.origin {
            None => {
                self.own_count += 1;
                self.own_last = Some(record.seq);
            }
            Some(origin) => {
                let p = self.cells.entry(origin.cell.clone()).or_default();
                p.last_seq = origin.seq;
                p.count += 1;
                p.local_seq = record.seq;
                p.recorded_at_us = origin.recorded_at_us;
            }
        }
    }
}

/// One record of another cell, as received: its origin, the seq of that cell's record
/// before it (`None` for its first), and the event.
///
/// `prev` is what makes a gap visible: a cell's own records are not contiguous in its
/// log (the fleet's records sit between them), so each names its predecessor.
#[derive(Debug, Clone, PartialEq)]
pub struct Replicated {
    /// Where it was first recorded.
    pub origin: Origin,
    /// The seq of the origin's record before it, if any.
    pub prev: Option<u64>,
    /// The event.
    pub event: Event,
}

/// What an append of replicated records did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplicatedAppend {
    /// The seqs the new records got here (empty if all were duplicates).
    pub seqs: std::ops::Range<u64>,
    /// Records skipped because this log holds them already.
    pub duplicates: u64,
}
