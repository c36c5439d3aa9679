//! Which known part lends its parameters to a new one.

use engram_events::{SpaceDigest, TransferredPoint};
use engram_similarity_actor::{Nearest, Rank};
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

/// The name random control points are recorded under as their source.
pub const RANDOM_SOURCE: &str = "random-control";

/// `count` random points of the `dim`-cube, seeded by the run (a negative control arm).
pub fn random_points(dim: usize, count: usize, run_seed: u64) -> Source {
    let mut rng = engram_rng::Rng::stream(run_seed, engram_rng::Purpose::RandomControl, 0);
    Source {
        object: RANDOM_SOURCE.into(),
        distance: f32::NAN,
        points: (0..count)
            .map(|_| TransferredPoint {
                from_object: RANDOM_SOURCE.into(),
                from_run: engram_events::RUN_ID_MAX,
                unit_params: (0..dim).map(|_| rng.uniform()).collect(),
                final_mean: 0.0,
            })
            .collect(),
    }
}

/// The most (`Rank::Nearest`) or least (`Rank::Farthest`) similar other part with
/// finished runs on `space`, and its `count` best parameter sets (one per run); `None`
/// when no part qualifies.
pub async fn transfer_source(
    actors: &Actors,
    part: &str,
    count: usize,
    space: SpaceDigest,
    rank: Rank,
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
            rank,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_control_points_are_seeded_by_the_run_and_in_the_cube() {
        let a = random_points(9, 3, 42);
        assert_eq!(a.points, random_points(9, 3, 42).points);
        assert_ne!(a.points, random_points(9, 3, 43).points);
        assert_eq!(a.points.len(), 3);
        assert!(a
            .points
            .iter()
            .all(|p| p.unit_params.len() == 9
                && p.unit_params.iter().all(|u| (0.0..1.0).contains(u))));
        assert_eq!(a.object, RANDOM_SOURCE);
    }
}
