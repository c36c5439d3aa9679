//! The robot's three memories, each a [`Projection`](crate::Projection) of the log.

mod episodic;
mod procedural;
mod semantic;

pub use episodic::{EpisodicMemory, EpisodicRun};
pub use procedural::{ProceduralEntry, ProceduralMemory};
pub use semantic::{SemanticEntry, SemanticMemory, StoredEmbedding};

use crate::projection::Caught;
use crate::replication::ReplicationLedger;

/// The three memories, each with its own position in the log.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Memories {
    pub(crate) episodic: Caught<EpisodicMemory>,
    pub(crate) procedural: Caught<ProceduralMemory>,
    pub(crate) semantic: Caught<SemanticMemory>,
    pub(crate) replication: Caught<ReplicationLedger>,
}

impl Memories {
    /// Every trial, by object and run (as an index into the log).
    pub fn episodic(&self) -> &EpisodicMemory {
        &self.episodic.state
    }

    /// The best parameter set of every finished run, by object, ranked.
    pub fn procedural(&self) -> &ProceduralMemory {
        &self.procedural.state
    }

    /// Objects with their point clouds and embeddings.
    pub fn semantic(&self) -> &SemanticMemory {
        &self.semantic.state
    }

    /// What this log holds of every other cell's records (the fleet's bookkeeping).
    pub fn replication(&self) -> &ReplicationLedger {
        &self.replication.state
    }

    /// The first seq that not every memory has applied.
    pub(crate) fn min_next_seq(&self) -> u64 {
        self.episodic
            .next_seq
            .min(self.procedural.next_seq)
            .min(self.semantic.next_seq)
            .min(self.replication.next_seq)
    }

    pub(crate) fn offer(&mut self, record: &engram_events::Record) {
        self.episodic.offer(record);
        self.procedural.offer(record);
        self.semantic.offer(record);
        self.replication.offer(record);
    }
}
