//! Which known part lends its parameters to a new one.

use engram_events::{SpaceDigest, TransferredPoint};
use engram_similarity_actor::Nearest;
use engram_store::ProceduralMemory;

use crate::error::LifeError;
use crate::system::Actors;

/// The part a new run transfers from.
#[derive(Debug, Clone, PartialEq)]
pub struct Source {
    /// The most similar known part.
    pub object: String,
    /// Its distance to the new part (by the similarity actor's method).
    pub distance: f32,
    /// The parameter sets taken, best run first.
    pub points: Vec<TransferredPoint>,
}

/// The parts other than `part` with finished runs on `space`: the candidates.
pub fn candidates(procedural: &ProceduralMemory, part: &str, space: SpaceDigest) -> Vec<String> {
    procedural
        .objects()
        .keys()
        .filter(|name| name.as_str() != part)
        .filter(|name| procedural.ranked_in(name, space).next().is_some())
        .cloned()
        .collect()
}

/// The most similar other part with finished runs on `space`, and its `count` best
/// parameter sets (one per run); `None` when no part qualifies.
pub async fn transfer_source(
    actors: &Actors,
    part: &str,
    count: usize,
    space: SpaceDigest,
) -> Result<Option<Source>, LifeError> {
    let procedural = actors
        .read(|s| s.with_memories(|m| m.procedural().clone()))
        .await?;
    let among = candidates(&procedural, part, space);
    if among.is_empty() {
        return Ok(None);
    }
    let similarity = actors
        .similarity
        .as_ref()
        .ok_or(LifeError::ActorGone("similarity"))?;
    let nearest = similarity
        .send(Nearest {
            object: part.to_string(),
            among: Some(among),
        })
        .await
        .map_err(|_| LifeError::ActorGone("similarity"))?
        .map_err(|source| LifeError::Similarity {
            what: format!("finding the part most similar to {part}"),
            source,
        })?;
    Ok(nearest.map(|(object, distance)| {
        let points = procedural
            .ranked_in(&object, space)
            .take(count)
            .map(|e| TransferredPoint {
                from_object: object.clone(),
                from_run: e.run,
                unit_params: e.best_unit_params.clone(),
                final_mean: e.final_mean,
            })
            .collect();
        Source {
            object,
            distance,
            points,
        }
    }))
}
