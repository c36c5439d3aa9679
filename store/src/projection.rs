//! Projections: pure folds over the log, persisted as snapshots with their position.

use bincode::{Decode, Encode};
use engram_events::Record;

/// A read model derived from the log by folding events in sequence order.
///
/// `apply` must be a pure function of the state and the event, so that rebuilding from
/// seq 0 gives exactly the state reached by incremental application.
pub trait Projection: Default + Clone + PartialEq + Encode + Decode<()> {
    /// Name of the projection; its sled tree is `projection/<NAME>`.
    const NAME: &'static str;
    /// Version of the snapshot layout; a snapshot of another version is rebuilt.
    const VERSION: u32;

    /// Folds one record (its seq, its origin if another cell recorded it, the event)
    /// into the state.
    fn apply(&mut self, record: &Record);
}

/// A projection together with the seq of the next event it has not yet applied.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Caught<P> {
    /// The folded state.
    pub state: P,
    /// First seq not yet applied (0 for an empty projection).
    pub next_seq: u64,
}

const SNAPSHOT_CONFIG: bincode::config::Configuration = bincode::config::standard();

impl<P: Projection> Caught<P> {
    /// Applies the record unless it was applied already.
    pub(crate) fn offer(&mut self, record: &Record) {
        if record.seq >= self.next_seq {
            self.state.apply(record);
            self.next_seq = record.seq + 1;
        }
    }

    /// Snapshot bytes: layout version, next seq, then the state.
    pub(crate) fn to_snapshot(&self) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(&P::VERSION.to_le_bytes());
        out.extend_from_slice(&self.next_seq.to_le_bytes());
        // Encoding plain in-memory data into a Vec cannot fail.
        let state = bincode::encode_to_vec(&self.state, SNAPSHOT_CONFIG).unwrap_or_default();
        out.extend_from_slice(&state);
        out
    }

    /// Reads a snapshot; `None` if it is of another version or unreadable, in which
    /// case the projection is rebuilt from the log (snapshots are only a cache).
    pub(crate) fn from_snapshot(bytes: &[u8]) -> Option<Self> {
        if bytes.len() < 12 || bytes[..4] != P::VERSION.to_le_bytes() {
            return None;
        }
        let mut seq = [0u8; 8];
        seq.copy_from_slice(&bytes[4..12]);
        let (state, used) = bincode::decode_from_slice(&bytes[12..], SNAPSHOT_CONFIG).ok()?;
        (used == bytes.len() - 12).then_some(Caught {
            state,
            next_seq: u64::from_le_bytes(seq),
        })
    }
}
