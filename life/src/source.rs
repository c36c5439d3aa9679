//! Which known part lends its parameters to a new one.

use engram_events::{
    Event, PriorPoint, SpaceDigest, TransferPrior, TransferredPoint, PRIOR_POINTS_MAX,
};
use engram_similarity_actor::{Nearest, Rank};
use engram_store::{ProceduralEntry, ProceduralMemory, Store, StoreError};

use crate::error::LifeError;
use crate::plan::{Arm, SourceChoice};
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
    /// The trials of the same runs as a prior for the new run's model, when asked for.
    pub prior: Option<TransferPrior>,
}

/// The finished runs of `object` on `space` that may lend, best first: every run, or
/// only those of arm `from_arm`.
pub fn lending<'a>(
    procedural: &'a ProceduralMemory,
    object: &str,
    space: SpaceDigest,
    from_arm: Option<&'a str>,
) -> impl Iterator<Item = &'a ProceduralEntry> {
    procedural
        .ranked_in(object, space)
        .filter(move |e| lends_to(from_arm, &e.arm))
}

/// Whether a run of arm `arm` lends to an arm that draws only on `from_arm`'s runs (or,
/// with `None`, on every finished run).
fn lends_to(from_arm: Option<&str>, arm: &str) -> bool {
    from_arm.is_none_or(|a| a == arm)
}

impl Arm {
    /// Whether a run of this arm on `part` may take its sets (and prior) from a finished
    /// run of arm `arm` on `object` in the same space: what [`transfer_source`] draws on,
    /// for a check that the two share what they must (`engram experiment`'s engines).
    pub fn draws_on(&self, part: &str, object: &str, arm: &str) -> bool {
        self.transfer_count > 0
            && self.source.rank().is_some()
            && object != part
            && lends_to(self.from_arm.as_deref(), arm)
    }
}

/// The parts other than `part` with finished runs on `space` (of arm `from_arm`, when
/// given): the candidates.
pub fn candidates(
    procedural: &ProceduralMemory,
    part: &str,
    space: SpaceDigest,
    from_arm: Option<&str>,
) -> Vec<String> {
    procedural
        .objects()
        .keys()
        .filter(|name| name.as_str() != part)
        .filter(|name| lending(procedural, name, space, from_arm).next().is_some())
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
        prior: None,
    }
}

/// The similarity weight of a source at `distance` when the least similar candidate is
/// at `farthest`: 1 − distance / farthest, in \[0, 1\] — the most similar a part can be
/// counts fully, the least similar known part not at all. 1 when there is nothing to
/// compare with (one candidate, or distances unknown).
pub fn similarity_weight(distance: f32, farthest: f32) -> f64 {
    if distance.is_finite() && farthest.is_finite() && farthest > 0.0 {
        (1.0 - f64::from(distance) / f64::from(farthest)).clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// The distance of the least similar candidate `farthest` for [`similarity_weight`], or NaN
/// (nothing to compare with: weight 1) when it is the `source` itself — the only
/// candidate, as for a life's second part.
fn farthest_other(source: &str, farthest: Option<(String, f32)>) -> f32 {
    match farthest {
        Some((object, distance)) if object != source => distance,
        _ => f32::NAN,
    }
}

/// Every scored trial of the runs behind `entries` (own runs and other cells'), as
/// points of the source's space, at most [`PRIOR_POINTS_MAX`], best run first.
pub fn source_trials(
    store: &Store,
    entries: &[ProceduralEntry],
) -> Result<Vec<PriorPoint>, StoreError> {
    let seqs: Vec<u64> = store.with_memories(|m| {
        let episodic = m.episodic();
        entries
            .iter()
            .filter_map(|e| match &e.cell {
                None => episodic.run(e.run),
                Some(cell) => episodic.foreign_runs().get(&(cell.clone(), e.run)),
            })
            .flat_map(|r| r.trial_seqs.iter().copied())
            .collect()
    })?;
    let mut points = Vec::with_capacity(seqs.len().min(PRIOR_POINTS_MAX));
    for seq in seqs {
        if points.len() == PRIOR_POINTS_MAX {
            break;
        }
        if let Some(record) = store.get(seq)? {
            if let Event::TrialEvaluated(t) = record.event {
                if let Some(score) = t.score.filter(|s| s.is_finite()) {
                    points.push(PriorPoint {
                        unit_params: t.unit_params,
                        score,
                    });
                }
            }
        }
    }
    Ok(points)
}

impl SourceChoice {
    /// How the similarity actor ranks the source; `None` for random points.
    pub fn rank(self) -> Option<Rank> {
        match self {
            SourceChoice::Nearest => Some(Rank::Nearest),
            SourceChoice::Farthest => Some(Rank::Farthest),
            SourceChoice::Random => None,
        }
    }
}

/// For a run of `arm` on `part`: the most (`Rank::Nearest`) or least (`Rank::Farthest`)
/// similar other part with finished runs on `space`, and its `arm.transfer_count` best
/// parameter sets (one per run); with `arm.prior`, those runs' trials too, weighted by
/// similarity. Only runs of `arm.from_arm` lend, when given. `None` when no part
/// qualifies.
pub async fn transfer_source(
    actors: &Actors,
    part: &str,
    space: SpaceDigest,
    rank: Rank,
    arm: &Arm,
) -> Result<Option<Source>, LifeError> {
    let (count, from_arm) = (arm.transfer_count, arm.from_arm.as_deref());
    let procedural = actors
        .read(|s| s.with_memories(|m| m.procedural().clone()))
        .await?;
    let among = candidates(&procedural, part, space, from_arm);
    if among.is_empty() {
        return Ok(None);
    }
    let similarity = actors
        .similarity
        .as_ref()
        .ok_or(LifeError::ActorGone("similarity"))?;
    let ask = |rank: Rank| {
        similarity.send(Nearest {
            object: part.to_string(),
            among: Some(among.clone()),
            rank,
        })
    };
    type Answer = Result<Option<(String, f32)>, engram_similarity_actor::SimilarityError>;
    let found = |answer: Result<Answer, actix::MailboxError>| {
        answer
            .map_err(|_| LifeError::ActorGone("similarity"))?
            .map_err(|source| LifeError::Similarity {
                what: format!("finding the part most similar to {part}"),
                source,
            })
    };
    let Some((object, distance)) = found(ask(rank).await)? else {
        return Ok(None);
    };
    let entries: Vec<ProceduralEntry> = lending(&procedural, &object, space, from_arm)
        .take(count)
        .cloned()
        .collect();
    let points = entries
        .iter()
        .map(|e| TransferredPoint {
            from_object: object.clone(),
            from_run: e.run,
            unit_params: e.best_unit_params.clone(),
            final_mean: e.final_mean,
        })
        .collect();
    let prior = if arm.prior {
        let farthest = farthest_other(&object, found(ask(Rank::Farthest).await)?);
        let trials = actors.read(move |s| source_trials(s, &entries)).await?;
        Some(TransferPrior {
            from_object: object.clone(),
            similarity_weight: similarity_weight(distance, farthest),
            points: trials,
        })
    } else {
        None
    };
    Ok(Some(Source {
        object,
        distance,
        points,
        prior,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lone_candidate_counts_fully_and_the_farthest_other_part_sets_the_scale() {
        // The only candidate is both the nearest and the farthest: nothing to compare.
        let alone = farthest_other("peg", Some(("peg".into(), 54.7)));
        assert_eq!(similarity_weight(54.7, alone), 1.0);
        assert_eq!(similarity_weight(54.7, farthest_other("peg", None)), 1.0);
        let other = farthest_other("peg-xl", Some(("hex-nut".into(), 50.0)));
        assert_eq!(other, 50.0);
        assert!((similarity_weight(2.5, other) - 0.95).abs() < 1e-6);
    }

    /// A procedural memory of finished runs (part, arm, final score) on `space`.
    fn memory(runs: &[(&str, &str, f64)], space: &engram_events::ParamSpace) -> ProceduralMemory {
        use engram_events::{Budget, Direction, InfillKind, KernelKind, Record, RunFinished};
        use engram_events::{RunStarted, Termination};
        use engram_store::Projection;
        let mut m = ProceduralMemory::default();
        for (run, (part, arm, score)) in runs.iter().enumerate() {
            let run = run as u64;
            let started = RunStarted {
                run,
                object: part.to_string(),
                space: space.clone(),
                budget: Budget::PAPER,
                seed: run,
                beta: 0.7,
                infill: InfillKind::Eqi,
                kernel: KernelKind::Matern32,
                direction: Direction::Maximize,
                parallel: 1,
                transferred: vec![],
                arm: arm.to_string(),
                heap_seed: run,
                prior: None,
                transferred_first: false,
                engine: None,
            };
            let finished = RunFinished {
                run,
                object: part.to_string(),
                best_unit_params: vec![0.5],
                best_params: vec![0.5],
                predicted: None,
                final_scores: vec![*score],
                termination: Termination::Completed,
            };
            for (i, event) in [Event::RunStarted(started), Event::RunFinished(finished)]
                .into_iter()
                .enumerate()
            {
                m.apply(&Record {
                    seq: 2 * run + i as u64,
                    recorded_at_us: 0,
                    origin: None,
                    event,
                });
            }
        }
        m
    }

    #[test]
    fn an_arm_that_learns_from_cold_runs_ignores_what_other_arms_added() {
        let space = engram_events::ParamSpace {
            params: vec![engram_events::ParamSpec {
                name: "x".into(),
                low: 0.0,
                high: 1.0,
                unit: String::new(),
            }],
        };
        let m = memory(
            &[
                ("peg", "cold", 40.0),
                ("peg", "transfer-3", 90.0),
                ("peg", "cold", 50.0),
                ("washer", "transfer-3", 70.0),
            ],
            &space,
        );
        let d = space.digest();
        let all: Vec<f64> = lending(&m, "peg", d, None).map(|e| e.final_mean).collect();
        assert_eq!(all, [90.0, 50.0, 40.0]);
        let cold: Vec<f64> = lending(&m, "peg", d, Some("cold"))
            .map(|e| e.final_mean)
            .collect();
        assert_eq!(cold, [50.0, 40.0]);
        assert_eq!(candidates(&m, "box", d, None), ["peg", "washer"]);
        assert_eq!(candidates(&m, "box", d, Some("cold")), ["peg"]);
    }

    #[test]
    fn the_similarity_weight_runs_from_the_nearest_to_the_farthest() {
        assert_eq!(similarity_weight(0.0, 10.0), 1.0);
        assert!((similarity_weight(2.5, 10.0) - 0.75).abs() < 1e-9);
        assert_eq!(similarity_weight(10.0, 10.0), 0.0);
        assert_eq!(similarity_weight(3.0, f32::NAN), 1.0);
        assert_eq!(similarity_weight(3.0, 0.0), 1.0);
    }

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
