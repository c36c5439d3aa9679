//! Registering an object in the semantic memory: the events that say so, and whether a
//! registration is new, already known, or would silently replace another shape.
//!
//! Pure: the similarity actor and `engram similarity add` both go through it, so a part
//! is registered the same way whoever registers it.

use engram_events::{cloud_digest, EmbeddingComputed, Event, ObjectObserved, ObjectSource};
use engram_similarity::cloud::{self, CloudError};
use engram_similarity::compare::{Comparer, CLOUD_POINTS};
use engram_store::SemanticMemory;

/// Why an object could not be registered or compared.
#[derive(Debug, thiserror::Error)]
pub enum SimilarityError {
    /// The cloud is unusable.
    #[error(transparent)]
    Cloud(#[from] CloudError),
    /// The log refused a read or an append.
    #[error("memory: {0}")]
    Store(#[from] engram_store::StoreError),
    /// The memory actor stopped.
    #[error("the memory actor is gone")]
    MemoryGone,
    /// The object has no cloud to compare.
    #[error("{0} has no usable cloud in the semantic memory")]
    NoCloud(String),
    /// The name is taken by another shape that this source may not replace.
    #[error("the name {object:?} is taken by another shape ({existing}); a cloud from {incoming} does not replace it — choose another name")]
    NameTaken {
        /// The name.
        object: String,
        /// Where the known shape came from.
        existing: String,
        /// Where the new one comes from.
        incoming: String,
    },
}

/// At most `max` admissions in any `window`: how many clouds from the bus may be
/// registered, so a flood of clouds cannot grow the log (or the memory) without bound.
#[derive(Debug, Clone)]
pub struct RateLimit {
    window: std::time::Duration,
    max: usize,
    recent: std::collections::VecDeque<std::time::Instant>,
}

impl RateLimit {
    /// At most `max` per `window`.
    pub fn new(max: usize, window: std::time::Duration) -> RateLimit {
        RateLimit {
            window,
            max,
            recent: std::collections::VecDeque::with_capacity(max),
        }
    }

    /// Whether one more may be admitted at `now` (and, if so, counts it).
    pub fn admit(&mut self, now: std::time::Instant) -> bool {
        while self
            .recent
            .front()
            .is_some_and(|t| now.duration_since(*t) >= self.window)
        {
            self.recent.pop_front();
        }
        if self.recent.len() >= self.max {
            return false;
        }
        self.recent.push_back(now);
        true
    }
}

/// What registering `object` with a cloud of digest `digest` from `source` amounts to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Decision {
    /// The object is new, or its owner replaces its own shape: append the events.
    Append,
    /// The semantic memory already holds this very cloud for it: nothing to do.
    Known,
}

fn describe(source: &ObjectSource) -> String {
    match source {
        ObjectSource::Catalogue => "the catalogue".into(),
        ObjectSource::File { path } => format!("the file {path}"),
        ObjectSource::Vision { publisher } => format!("the bus ({publisher})"),
    }
}

/// Decides a registration against the semantic memory: the same cloud again is known;
/// a catalogue part is replaced by nothing but the catalogue; a cloud from the bus never
/// replaces a known shape (anyone on the bus can pick a name); a user's file replaces a
/// user's file.
pub fn decide(
    semantic: &SemanticMemory,
    object: &str,
    digest: u64,
    source: &ObjectSource,
) -> Result<Decision, SimilarityError> {
    let Some(known) = semantic.object(object) else {
        return Ok(Decision::Append);
    };
    if known.cloud_digest == Some(digest) {
        return Ok(Decision::Known);
    }
    let existing = known.source.clone();
    let may_replace = match (&existing, source) {
        (Some(ObjectSource::Catalogue), ObjectSource::Catalogue) => true,
        (Some(ObjectSource::Catalogue), _) => false,
        (_, ObjectSource::Vision { .. }) => false,
        _ => true,
    };
    if may_replace {
        Ok(Decision::Append)
    } else {
        Err(SimilarityError::NameTaken {
            object: object.to_string(),
            existing: existing.as_ref().map_or("unknown".into(), describe),
            incoming: describe(source),
        })
    }
}

/// The events that register `object` with the cloud `raw` and its size in metres (if
/// known; see `cloud::size`): its prepared cloud (`ObjectObserved`) and, when the
/// comparer embeds, its embedding.
pub fn events(
    comparer: &Comparer,
    object: &str,
    raw: &[[f32; 3]],
    size_m: Option<f32>,
    source: ObjectSource,
) -> Result<Vec<Event>, SimilarityError> {
    let prepared = cloud::prepare(raw, CLOUD_POINTS, 0)?;
    let mut events = vec![Event::ObjectObserved(ObjectObserved {
        object: object.to_string(),
        source,
        cloud_digest: cloud_digest(&prepared),
        cloud: prepared.clone(),
        size_m,
    })];
    if let Some(vector) = comparer.embedding(&prepared) {
        events.push(Event::EmbeddingComputed(EmbeddingComputed {
            object: object.to_string(),
            model_id: comparer.model_id().to_string(),
            vector,
        }));
    }
    Ok(events)
}

/// The digest and source of a registration's `ObjectObserved`.
pub fn identity(events: &[Event]) -> Option<(u64, &ObjectSource)> {
    match events.first() {
        Some(Event::ObjectObserved(o)) => Some((o.cloud_digest, &o.source)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn the_rate_limit_admits_max_per_window_and_recovers() {
        let mut limit = RateLimit::new(3, Duration::from_secs(60));
        let t0 = Instant::now();
        assert!((0..3).all(|i| limit.admit(t0 + Duration::from_millis(i))));
        assert!(!limit.admit(t0 + Duration::from_secs(1)));
        assert!(limit.admit(t0 + Duration::from_secs(61)));
    }
}
