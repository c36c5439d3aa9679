//! Semantic memory: what things look like — objects, their clouds and embeddings.

use std::collections::BTreeMap;

use bincode::{Decode, Encode};
use engram_events::{Event, ObjectSource, Record};

use crate::projection::Projection;

/// An embedding of an object by one model.
#[derive(Debug, Clone, PartialEq, Encode, Decode)]
pub struct StoredEmbedding {
    /// The feature vector.
    pub vector: Vec<f32>,
    /// Seq of the `EmbeddingComputed` event.
    pub seq: u64,
    /// The fleet's cell that computed it (`None`: this cell).
    pub cell: Option<String>,
}

/// What the robot knows about one object's shape.
#[derive(Debug, Clone, PartialEq, Default, Encode, Decode)]
pub struct SemanticEntry {
    /// Where the latest cloud came from (`None` if only embeddings were recorded).
    pub source: Option<ObjectSource>,
    /// The latest observed cloud (may be empty when only its digest was recorded).
    pub cloud: Vec<[f32; 3]>,
    /// Digest of the latest cloud.
    pub cloud_digest: Option<u64>,
    /// The part's size from the latest `ObjectObserved`, m (`None`: unknown).
    pub size_m: Option<f32>,
    /// Seq of the latest `ObjectObserved`.
    pub observed_seq: Option<u64>,
    /// The fleet's cell that made that observation (`None`: this cell). A cell's own
    /// observation of a part is never replaced by another cell's: two cells that know
    /// the same part by different clouds each keep their own, and a part only another
    /// cell has seen is known by that cell's cloud.
    pub observed_by: Option<String>,
    /// Latest embedding per model id.
    pub embeddings: BTreeMap<String, StoredEmbedding>,
}

/// Every object the robot has seen, by name.
#[derive(Debug, Clone, PartialEq, Default, Encode, Decode)]
pub struct SemanticMemory {
    objects: BTreeMap<String, SemanticEntry>,
}

impl SemanticMemory {
    /// All objects, by name.
    pub fn objects(&self) -> &BTreeMap<String, SemanticEntry> {
        &self.objects
    }

    /// One object.
    pub fn object(&self, name: &str) -> Option<&SemanticEntry> {
        self.objects.get(name)
    }

    /// Every object embedded by `model_id`, with its vector.
    pub fn embeddings<'a>(
        &'a self,
        model_id: &'a str,
    ) -> impl Iterator<Item = (&'a str, &'a [f32])> {
        self.objects.iter().filter_map(move |(name, entry)| {
            entry
                .embeddings
                .get(model_id)
                .map(|e| (name.as_str(), e.vector.as_slice()))
        })
    }
}

impl Projection for SemanticMemory {
    const NAME: &'static str = "semantic";
    const VERSION: u32 = 3;

    fn apply(&mut self, record: &Record) {
        let seq = record.seq;
        let cell = record.origin.as_ref().map(|o| o.cell.clone());
        match &record.event {
            Event::ObjectObserved(e) => {
                let entry = self.objects.entry(e.object.clone()).or_default();
                if cell.is_some() && entry.observed_seq.is_some() && entry.observed_by.is_none() {
                    return;
                }
                entry.observed_by = cell;
                entry.source = Some(e.source.clone());
                entry.cloud = e.cloud.clone();
                entry.cloud_digest = Some(e.cloud_digest);
                entry.size_m = e.size_m;
                entry.observed_seq = Some(seq);
            }
            Event::EmbeddingComputed(e) => {
                let entry = self.objects.entry(e.object.clone()).or_default();
                let own = entry
                    .embeddings
                    .get(&e.model_id)
                    .is_some_and(|x| x.cell.is_none());
                if cell.is_some() && own {
                    return;
                }
                entry.embeddings.insert(
                    e.model_id.clone(),
                    StoredEmbedding {
                        vector: e.vector.clone(),
                        seq,
                        cell,
                    },
                );
            }
            Event::RunStarted(_) | Event::TrialEvaluated(_) | Event::RunFinished(_) => {}
        }
    }
}
