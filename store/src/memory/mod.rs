//! The robot's three memories, each a [`Projection`](crate::Projection) of the log.

mod episodic;
mod procedural;
mod semantic;

pub use episodic::{EpisodicMemory, EpisodicRun};
pub use procedural::{ProceduralEntry, ProceduralMemory};
pub use semantic::{SemanticEntry, SemanticMemory, StoredEmbedding};

use crate::projection::Caught;

/// The three memories, each with its own position in the log.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Memories {
    pub(crate) episodic: Caught<EpisodicMemory>,
    pub(crate) procedural: Caught<ProceduralMemory>,
    pub(crate) semantic: Caught<SemanticMemory>,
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

    /// The first seq that not every memory has applied.
    pub(crate) fn min_next_seq(&self) -> u64 {
        self.episodic
            .next_seq
            .min(self.procedural.next_seq)
            .min(self.semantic.next_seq)
    }

    pub(crate) fn offer(&mut self, seq: u64, event: &engram_events::Event) {
        self.episodic.offer(seq, event);
        self.procedural.offer(seq, event);
        self.semantic.offer(seq, event);
    }
}
